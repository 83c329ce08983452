//! Closest points on the target's triangles (parry's BVH), with the matches that would
//! pull a vertex the wrong way rejected: at the target's boundaries and holes, where the
//! normals disagree, and where the target is far.

use std::collections::HashSet;

use glam::DVec3;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::PointQueryWithLocation;
use parry3d_f64::shape::{TriMesh as PTriMesh, TrianglePointLocation};

use crate::mesh::TriMesh;

/// A trusted match of one prototype vertex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// The closest point of the target.
    pub point: DVec3,
    /// The target's unit normal there (its triangle's).
    pub normal: DVec3,
    /// Distance from the vertex to `point`.
    pub distance: f64,
}

/// The target surface, ready for closest-point queries.
pub struct SurfaceMatcher {
    bvh: PTriMesh,
    triangles: Vec<[u32; 3]>,
    normals: Vec<DVec3>,
    boundary_edges: HashSet<(u32, u32)>,
    boundary_vertices: HashSet<u32>,
    /// The target's vertices off its boundary, with unit normals: the samples the
    /// backward matches start from.
    samples: Vec<(DVec3, DVec3)>,
}

impl std::fmt::Debug for SurfaceMatcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SurfaceMatcher")
            .field("triangles", &self.triangles.len())
            .field("boundary_edges", &self.boundary_edges.len())
            .finish()
    }
}

fn edge(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

impl SurfaceMatcher {
    /// Indexes `target` (a checked mesh; its degenerate triangles are never matched).
    ///
    /// # Panics
    /// Never on a mesh that passed [`TriMesh::check`]; parry refuses only an empty one.
    pub fn new(target: &TriMesh) -> SurfaceMatcher {
        let vertices: Vec<PVec> = target
            .positions
            .iter()
            .map(|p| PVec::new(p.x, p.y, p.z))
            .collect();
        let bvh = PTriMesh::new(vertices, target.triangles.clone())
            .expect("a checked target mesh has triangles");
        // Undirected edges used once are the boundary (holes, cuts, the neck).
        let mut count: std::collections::HashMap<(u32, u32), u32> = Default::default();
        for t in &target.triangles {
            for k in 0..3 {
                *count.entry(edge(t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        let boundary_edges: HashSet<(u32, u32)> = count
            .into_iter()
            .filter(|&(_, c)| c == 1)
            .map(|(e, _)| e)
            .collect();
        let boundary_vertices: HashSet<u32> =
            boundary_edges.iter().flat_map(|&(a, b)| [a, b]).collect();
        let normals = (0..target.triangle_count())
            .map(|t| target.triangle_normal(t).normalize_or_zero())
            .collect();
        let referenced = target.referenced_vertices();
        let samples = (target
            .positions
            .iter()
            .zip(target.vertex_normals())
            .enumerate())
        .filter(|&(i, _)| referenced[i] && !boundary_vertices.contains(&(i as u32)))
        .map(|(_, (p, n))| (*p, n))
        .collect();
        SurfaceMatcher {
            samples,
            bvh,
            triangles: target.triangles.clone(),
            normals,
            boundary_edges,
            boundary_vertices,
        }
    }

    /// The closest point of the target to `p`, and whether it lies on the target's
    /// boundary (an open edge or a vertex of one).
    pub fn closest(&self, p: DVec3) -> (Match, bool) {
        let (proj, (t, loc)) = self
            .bvh
            .project_local_point_and_get_location(PVec::new(p.x, p.y, p.z), false);
        let q = DVec3::new(proj.point.x, proj.point.y, proj.point.z);
        let tri = self.triangles[t as usize];
        let on_boundary = match loc {
            TrianglePointLocation::OnVertex(i) => self.boundary_vertices.contains(&tri[i as usize]),
            // parry's edges: 0 = AB, 1 = BC, 2 = AC.
            TrianglePointLocation::OnEdge(i, _) => {
                let (a, b) = match i {
                    0 => (tri[0], tri[1]),
                    1 => (tri[1], tri[2]),
                    _ => (tri[0], tri[2]),
                };
                self.boundary_edges.contains(&edge(a, b))
            }
            _ => false,
        };
        (
            Match {
                point: q,
                normal: self.normals[t as usize],
                distance: p.distance(q),
            },
            on_boundary,
        )
    }

    /// The target's vertices off its boundary, with their unit normals.
    pub fn samples(&self) -> &[(DVec3, DVec3)] {
        &self.samples
    }

    /// The match of a vertex at `p` with unit normal `n`, or `None` where it is not to be
    /// trusted: on the target's boundary, farther than `max_distance`, or with normals
    /// more than `max_angle` (radians) apart.
    pub fn trusted(&self, p: DVec3, n: DVec3, max_distance: f64, max_angle: f64) -> Option<Match> {
        let (m, on_boundary) = self.closest(p);
        let agree = n.dot(m.normal) >= max_angle.cos();
        (!on_boundary && m.distance <= max_distance && agree).then_some(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two triangles making the unit square in z = 0, normal +z.
    fn square() -> TriMesh {
        TriMesh::new(
            vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(1.0, 1.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    #[test]
    fn closest_points_and_rejections() {
        let m = SurfaceMatcher::new(&square());
        // Inside: the foot of the perpendicular.
        let (c, b) = m.closest(DVec3::new(0.3, 0.6, 0.5));
        assert!((c.point - DVec3::new(0.3, 0.6, 0.0)).length() < 1e-12);
        assert!((c.distance - 0.5).abs() < 1e-12 && !b);
        // On the inner diagonal (shared edge): not a boundary.
        let (_, b) = m.closest(DVec3::new(0.5, 0.5, 0.2));
        assert!(!b);
        // Beyond the square's edge: clamped onto the boundary, so rejected.
        let (c, b) = m.closest(DVec3::new(1.5, 0.5, 0.1));
        assert!((c.point - DVec3::new(1.0, 0.5, 0.0)).length() < 1e-12 && b);
        let n = DVec3::Z;
        assert!(m.trusted(DVec3::new(1.5, 0.5, 0.1), n, 10.0, 1.0).is_none());
        assert!(m.trusted(DVec3::new(0.5, 0.4, 0.1), n, 10.0, 1.0).is_some());
        // Too far, or facing away.
        assert!(m.trusted(DVec3::new(0.5, 0.4, 0.1), n, 0.05, 1.0).is_none());
        assert!(
            m.trusted(DVec3::new(0.5, 0.4, 0.1), -n, 10.0, 1.0)
                .is_none()
        );
        assert!(
            m.trusted(DVec3::new(0.5, 0.4, 0.1), DVec3::X, 10.0, 1.0)
                .is_none()
        );
    }
}
