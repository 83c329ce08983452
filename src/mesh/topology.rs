//! Edge and triangle adjacency, boundary loops and connected components of a mesh.
//!
//! Built once per mesh; the paper's plane walk (§4) and the boundary checks of the
//! built-in head both read it.

use std::path::Path;

use glam::DVec3;

use super::{MeshError, TriMesh};

/// Marker for "no triangle on the other side of this edge" (a boundary edge).
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Adjacency of a checked, edge-manifold, consistently wound mesh.
#[derive(Debug, Clone)]
pub struct MeshTopology {
    /// Unique undirected edges as (smaller, larger) vertex index.
    pub edges: Vec<[u32; 2]>,
    /// For each edge, its one or two triangles (`NO_TRIANGLE` in the second slot on a
    /// boundary).
    pub edge_triangles: Vec<[u32; 2]>,
    /// For each triangle, the edge index of its sides (v0→v1, v1→v2, v2→v0).
    pub triangle_edges: Vec<[u32; 3]>,
    /// For each triangle, the triangle across each side, or `NO_TRIANGLE`.
    pub triangle_neighbours: Vec<[u32; 3]>,
    /// Boundary loops as vertex cycles, following the triangles' winding.
    pub boundary_loops: Vec<Vec<u32>>,
    /// Number of edge-connected pieces of the surface.
    pub components: usize,
    /// CSR offsets into `vertex_triangle_list` for each vertex (#V+1).
    vertex_triangle_offsets: Vec<u32>,
    vertex_triangle_list: Vec<u32>,
}

/// Every triangle's half-edges as (smaller vertex, larger vertex, triangle, corner),
/// sorted. Bucketed by the smaller vertex first (a counting sort), then each bucket of a
/// few sorted on its own: the same order as one sort of them all, which on a scan of
/// 1.4M triangles was the largest serial step of reading it, repeated by every check.
pub(super) fn sorted_half_edges(
    triangles: &[[u32; 3]],
    vertices: usize,
) -> Vec<(u32, u32, u32, u8)> {
    let mut start = vec![0usize; vertices + 1];
    for tri in triangles {
        for k in 0..3 {
            start[tri[k].min(tri[(k + 1) % 3]) as usize + 1] += 1;
        }
    }
    for v in 0..vertices {
        start[v + 1] += start[v];
    }
    let mut next = start.clone();
    let mut half = vec![(0u32, 0u32, 0u32, 0u8); 3 * triangles.len()];
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let lo = a.min(b) as usize;
            half[next[lo]] = (a.min(b), a.max(b), t as u32, k as u8);
            next[lo] += 1;
        }
    }
    for v in 0..vertices {
        half[start[v]..start[v + 1]].sort_unstable();
    }
    half
}

impl MeshTopology {
    /// For each triangle, which edge-connected piece of the surface it is on (a
    /// representative triangle's index, the same across the piece).
    pub fn triangle_pieces(&self) -> Vec<u32> {
        component_labels(self.triangle_neighbours.len(), &self.triangle_neighbours)
    }

    /// Builds the adjacency of `mesh`, whose indices must already be in range and whose
    /// triangles must not repeat a vertex ([`TriMesh::check`] calls this after those
    /// checks).
    ///
    /// # Errors
    /// [`MeshError::NonManifoldEdge`] when three or more triangles share an edge, and
    /// [`MeshError::InconsistentWinding`] when two run along it in the same direction.
    pub fn build(mesh: &TriMesh, source: &Path) -> Result<MeshTopology, MeshError> {
        let nt = mesh.triangles.len();
        let half = sorted_half_edges(&mesh.triangles, mesh.positions.len());

        let mut edges = Vec::new();
        let mut edge_triangles = Vec::new();
        let mut triangle_edges = vec![[0u32; 3]; nt];
        let mut triangle_neighbours = vec![[NO_TRIANGLE; 3]; nt];
        let mut boundary_half_edges: Vec<(u32, u32)> = Vec::new();

        let mut i = 0;
        while i < half.len() {
            let (lo, hi, _, _) = half[i];
            let mut j = i;
            while j < half.len() && half[j].0 == lo && half[j].1 == hi {
                j += 1;
            }
            let group = &half[i..j];
            let e = edges.len() as u32;
            if group.len() > 2 {
                let p = 0.5 * (mesh.positions[lo as usize] + mesh.positions[hi as usize]);
                return Err(MeshError::NonManifoldEdge {
                    path: source.to_path_buf(),
                    a: lo,
                    b: hi,
                    x: p.x,
                    y: p.y,
                    z: p.z,
                    count: group.len(),
                    triangles: group.iter().map(|h| h.2).collect(),
                });
            }
            let directed_from =
                |h: &(u32, u32, u32, u8)| mesh.triangles[h.2 as usize][h.3 as usize];
            if group.len() == 2 {
                let (h0, h1) = (group[0], group[1]);
                if directed_from(&h0) == directed_from(&h1) {
                    return Err(MeshError::InconsistentWinding {
                        path: source.to_path_buf(),
                        a: directed_from(&h0),
                        b: if directed_from(&h0) == lo { hi } else { lo },
                        t0: h0.2,
                        t1: h1.2,
                    });
                }
                triangle_neighbours[h0.2 as usize][h0.3 as usize] = h1.2;
                triangle_neighbours[h1.2 as usize][h1.3 as usize] = h0.2;
                edge_triangles.push([h0.2, h1.2]);
            } else {
                let h = group[0];
                let from = directed_from(&h);
                boundary_half_edges.push((from, if from == lo { hi } else { lo }));
                edge_triangles.push([h.2, NO_TRIANGLE]);
            }
            for h in group {
                triangle_edges[h.2 as usize][h.3 as usize] = e;
            }
            edges.push([lo, hi]);
            i = j;
        }

        let boundary_loops = trace_boundary_loops(&boundary_half_edges);
        let components = count_components(nt, &triangle_neighbours);

        let nv = mesh.positions.len();
        let mut counts = vec![0u32; nv + 1];
        for tri in &mesh.triangles {
            for &v in tri {
                counts[v as usize + 1] += 1;
            }
        }
        for v in 0..nv {
            counts[v + 1] += counts[v];
        }
        let mut fill = counts.clone();
        let mut list = vec![0u32; 3 * nt];
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for &v in tri {
                list[fill[v as usize] as usize] = t as u32;
                fill[v as usize] += 1;
            }
        }

        Ok(MeshTopology {
            edges,
            edge_triangles,
            triangle_edges,
            triangle_neighbours,
            boundary_loops,
            components,
            vertex_triangle_offsets: counts,
            vertex_triangle_list: list,
        })
    }

    /// The triangles that use vertex `v`.
    pub fn vertex_triangles(&self, v: u32) -> &[u32] {
        let (a, b) = (
            self.vertex_triangle_offsets[v as usize] as usize,
            self.vertex_triangle_offsets[v as usize + 1] as usize,
        );
        &self.vertex_triangle_list[a..b]
    }

    /// The index of the boundary loop lowest on average in y (`positions`, in a head
    /// frame with +Y up: the neck's), if there is a loop.
    pub fn lowest_loop(&self, positions: &[DVec3]) -> Option<usize> {
        let height = |l: &Vec<u32>| {
            l.iter().map(|&v| positions[v as usize].y).sum::<f64>() / l.len().max(1) as f64
        };
        (self.boundary_loops.iter().enumerate())
            .min_by(|a, b| height(a.1).total_cmp(&height(b.1)))
            .map(|(k, _)| k)
    }

    /// `true` when the surface has no boundary (every edge has two triangles).
    pub fn is_closed(&self) -> bool {
        self.boundary_loops.is_empty()
    }

    /// Number of boundary edges.
    pub fn boundary_edge_count(&self) -> usize {
        self.edge_triangles
            .iter()
            .filter(|t| t[1] == NO_TRIANGLE)
            .count()
    }

    /// The angle (degrees) between the normals of the two triangles on each interior
    /// edge, with the edge's index: 0 for flat, 180 for folded back. Zero-area triangles
    /// have no normal and are left out.
    pub fn dihedral_angles(&self, mesh: &TriMesh) -> Vec<(f64, usize)> {
        self.edge_triangles
            .iter()
            .enumerate()
            .filter(|(_, t)| t[1] != NO_TRIANGLE)
            .filter_map(|(e, t)| {
                let a = mesh.triangle_normal(t[0] as usize).try_normalize()?;
                let b = mesh.triangle_normal(t[1] as usize).try_normalize()?;
                Some((a.dot(b).clamp(-1.0, 1.0).acos().to_degrees(), e))
            })
            .collect()
    }

    /// Euler characteristic V − E + F over the vertices that triangles use.
    pub fn euler_characteristic(&self, mesh: &TriMesh) -> i64 {
        let used = mesh.referenced_vertices().iter().filter(|u| **u).count() as i64;
        used - self.edges.len() as i64 + mesh.triangles.len() as i64
    }
}

/// Chains directed boundary half-edges (a→b) into closed vertex cycles. Where a vertex
/// has several outgoing boundary edges (two holes touching at a vertex) any order
/// still uses every edge exactly once.
fn trace_boundary_loops(half_edges: &[(u32, u32)]) -> Vec<Vec<u32>> {
    use std::collections::HashMap;
    let mut outgoing: HashMap<u32, Vec<u32>> = HashMap::new();
    for &(a, b) in half_edges {
        outgoing.entry(a).or_default().push(b);
    }
    // Deterministic start order: by smallest vertex.
    let mut starts: Vec<u32> = half_edges.iter().map(|h| h.0).collect();
    starts.sort_unstable();
    starts.dedup();
    let mut loops = Vec::new();
    for s in starts {
        while let Some(next) = outgoing.get_mut(&s).and_then(|v| v.pop()) {
            let mut cycle = vec![s];
            let mut cur = next;
            while cur != s {
                cycle.push(cur);
                match outgoing.get_mut(&cur).and_then(|v| v.pop()) {
                    Some(n) => cur = n,
                    None => break, // an open chain cannot happen on a consistent mesh
                }
            }
            loops.push(cycle);
        }
    }
    loops
}

/// Connected components of triangles across shared edges (union–find).
fn count_components(nt: usize, neighbours: &[[u32; 3]]) -> usize {
    let labels = component_labels(nt, neighbours);
    (0..nt).filter(|&t| labels[t] as usize == t).count()
}

/// For each triangle, a representative triangle of its edge-connected piece (the same
/// for every triangle of the piece, and a member of it).
fn component_labels(nt: usize, neighbours: &[[u32; 3]]) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..nt as u32).collect();
    fn root(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for (t, n) in neighbours.iter().enumerate() {
        for &o in n {
            if o != NO_TRIANGLE {
                let (a, b) = (root(&mut parent, t as u32), root(&mut parent, o));
                if a != b {
                    parent[a as usize] = b;
                }
            }
        }
    }
    (0..nt as u32).map(|t| root(&mut parent, t)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bucketed sort gives the order one sort of all half-edges gives, on triangles
    /// whose corners come in no particular order (a shuffled strip with its vertex
    /// numbers scrambled).
    #[test]
    fn bucketed_half_edges_are_in_the_order_of_one_sort() {
        let n = 400u32;
        let scramble = |v: u32| (v * 7919) % n;
        let mut triangles: Vec<[u32; 3]> = (0..n - 2)
            .map(|i| {
                let t = [scramble(i), scramble(i + 1), scramble(i + 2)];
                if i % 2 == 0 { t } else { [t[0], t[2], t[1]] }
            })
            .collect();
        triangles.reverse();
        triangles.swap(3, 250);
        let mut all: Vec<(u32, u32, u32, u8)> = (triangles.iter().enumerate())
            .flat_map(|(t, tri)| {
                (0..3).map(move |k| {
                    let (a, b) = (tri[k], tri[(k + 1) % 3]);
                    (a.min(b), a.max(b), t as u32, k as u8)
                })
            })
            .collect();
        all.sort_unstable();
        let bucketed = sorted_half_edges(&triangles, n as usize);
        assert_eq!(bucketed.len(), 3 * triangles.len());
        assert_eq!(bucketed, all);
    }
}
