//! The paper's walk (§4, Fig. 4): from the top-of-head vertex, follow the intersection
//! curve of each sampling plane with the surface edge by edge, marking visited
//! triangles, so the cost is the length of the curve rather than the size of the mesh.
//! Where the curve runs into a hole (eyes, mouth, the open neck) the walk follows the
//! hole's boundary loop to where the plane leaves it and goes on from there, which is
//! what filling the hole would do, without filling it. This is the CPU reference the
//! per-triangle scatter is checked against.

use std::collections::HashMap;

use glam::DVec3;

use super::SampleGrid;
use crate::mesh::{MeshTopology, NO_TRIANGLE};

/// A mesh's adjacency prepared for walking; built once per mesh topology (all morphs of
/// the prototype share it).
#[derive(Debug, Clone)]
pub struct PlaneWalker {
    triangles: Vec<[u32; 3]>,
    neighbours: Vec<[u32; 3]>,
    triangle_edges: Vec<[u32; 3]>,
    edge_triangles: Vec<[u32; 2]>,
    vertex_triangles: Vec<Vec<u32>>,
    /// For a boundary edge: (loop, position) with the edge = (loop[p], loop[p + 1]).
    boundary_position: HashMap<u32, (usize, usize)>,
    /// The edge index of each step of each boundary loop.
    loop_edges: Vec<Vec<u32>>,
    loops: Vec<Vec<u32>>,
}

impl PlaneWalker {
    pub fn new(triangles: &[[u32; 3]], topo: &MeshTopology, vertex_count: usize) -> PlaneWalker {
        let edge_of: HashMap<[u32; 2], u32> = topo
            .edges
            .iter()
            .enumerate()
            .map(|(e, v)| (*v, e as u32))
            .collect();
        let mut boundary_position = HashMap::new();
        let mut loop_edges = Vec::new();
        for (l, lp) in topo.boundary_loops.iter().enumerate() {
            let mut es = Vec::with_capacity(lp.len());
            for p in 0..lp.len() {
                let (a, b) = (lp[p], lp[(p + 1) % lp.len()]);
                let e = edge_of[&[a.min(b), a.max(b)]];
                boundary_position.insert(e, (l, p));
                es.push(e);
            }
            loop_edges.push(es);
        }
        let vertex_triangles = (0..vertex_count as u32)
            .map(|v| topo.vertex_triangles(v).to_vec())
            .collect();
        PlaneWalker {
            triangles: triangles.to_vec(),
            neighbours: topo.triangle_neighbours.clone(),
            triangle_edges: topo.triangle_edges.clone(),
            edge_triangles: topo.edge_triangles.clone(),
            vertex_triangles,
            boundary_position,
            loop_edges,
            loops: topo.boundary_loops.clone(),
        }
    }

    /// Samples of the surface at `positions` (this walker's topology) on `grid`, walking
    /// each plane from `start` (the top-of-head vertex). Same layout as
    /// [`SampleGrid::scatter`].
    pub fn walk(&self, grid: &SampleGrid, positions: &[DVec3], start: u32) -> Vec<f64> {
        let mut out = vec![super::MISSING; grid.len()];
        let mut visited = vec![u32::MAX; self.triangles.len()];
        for i in 0..grid.angles.len() {
            self.walk_plane(grid, i, positions, start, &mut visited, &mut out);
        }
        out
    }

    fn walk_plane(
        &self,
        grid: &SampleGrid,
        i: usize,
        pos: &[DVec3],
        start: u32,
        visited: &mut [u32],
        out: &mut [f64],
    ) {
        let d = grid.direction(i);
        let radius = |q: DVec3| (q.x - grid.axis_x) * d.x + (q.z - grid.axis_z) * d.z;
        let corners = |t: u32| self.triangles[t as usize].map(|v| pos[v as usize]);
        let positive = |v: u32| {
            let p = pos[v as usize];
            let (s, c) = (d.x, d.z);
            (p.x - grid.axis_x) * c - (p.z - grid.axis_z) * s >= 0.0
        };
        let crosses = |e: u32, t: u32| {
            let tri = self.triangles[t as usize];
            let k = self.triangle_edges[t as usize]
                .iter()
                .position(|&x| x == e)
                .expect("edge of its triangle");
            positive(tri[k]) != positive(tri[(k + 1) % 3])
        };
        let stamp = i as u32;
        // Start in the front half: the cut triangle at the start vertex reaching furthest
        // forward.
        let Some((t0, _)) = self.vertex_triangles[start as usize]
            .iter()
            .filter_map(|&t| {
                grid.cut(i, corners(t), self.triangles[t as usize])
                    .map(|(a, b)| (t, radius(a).max(radius(b))))
            })
            .filter(|(_, r)| *r > 0.0)
            .max_by(|a, b| a.1.total_cmp(&b.1))
        else {
            return;
        };
        visited[t0 as usize] = stamp;
        if let Some((a, b)) = grid.cut(i, corners(t0), self.triangles[t0 as usize]) {
            grid.add_segment(i, a, b, out);
        }
        let exits: Vec<u32> = self.triangle_edges[t0 as usize]
            .iter()
            .copied()
            .filter(|&e| crosses(e, t0))
            .collect();
        for first_exit in exits {
            let (mut t, mut exit) = (t0, first_exit);
            loop {
                // Across the exit edge, or around a hole to where the plane leaves it.
                let k = self.triangle_edges[t as usize]
                    .iter()
                    .position(|&x| x == exit)
                    .expect("exit edge");
                let mut next = self.neighbours[t as usize][k];
                let mut entry = exit;
                if next == NO_TRIANGLE {
                    match self.across_hole(exit, &positive) {
                        Some(e) => {
                            entry = e;
                            next = self.edge_triangles[e as usize][0];
                        }
                        None => break,
                    }
                }
                if visited[next as usize] == stamp {
                    break;
                }
                visited[next as usize] = stamp;
                let Some((a, b)) = grid.cut(i, corners(next), self.triangles[next as usize]) else {
                    break;
                };
                if radius(a) <= 0.0 && radius(b) <= 0.0 {
                    break; // the curve has left the front half
                }
                grid.add_segment(i, a, b, out);
                let Some(e) = self.triangle_edges[next as usize]
                    .iter()
                    .copied()
                    .find(|&e| e != entry && crosses(e, next))
                else {
                    break;
                };
                t = next;
                exit = e;
            }
        }
    }

    /// From boundary edge `e`, the next boundary edge along its loop that the plane
    /// crosses.
    fn across_hole(&self, e: u32, positive: &dyn Fn(u32) -> bool) -> Option<u32> {
        let &(l, p) = self.boundary_position.get(&e)?;
        let lp = &self.loops[l];
        let n = lp.len();
        (1..n)
            .map(|s| (p + s) % n)
            .find(|&q| positive(lp[q]) != positive(lp[(q + 1) % n]))
            .map(|q| self.loop_edges[l][q])
    }
}
