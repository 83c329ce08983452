//! Closest points on the target's triangles (parry's BVH), with the matches that would
//! pull a vertex the wrong way rejected: at the target's boundaries and holes, where the
//! normals disagree, and where the target is far. And the nearest point of the target's
//! rims, for the prototype's own rims (mouth, eyes, neck).

use std::path::{Path, PathBuf};

use glam::DVec3;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::{PointQuery, PointQueryWithLocation};
use parry3d_f64::shape::{TriMesh as PTriMesh, TrianglePointLocation};

use super::rims::RimLoop;
use crate::mesh::{MeshError, MeshTopology, NO_TRIANGLE, PointIndex, TriMesh};

/// No open edge: a rim search's `near` before it has found one.
pub const NO_EDGE: u32 = u32::MAX;

/// A trusted match of one prototype vertex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// The closest point of the target.
    pub point: DVec3,
    /// The target's unit normal there (its triangle's).
    pub normal: DVec3,
    /// The target's vertex normals interpolated there: continuous across its edges, so
    /// a plane through the match does not flip as the match crosses one.
    pub smooth_normal: DVec3,
    /// Distance from the vertex to `point`.
    pub distance: f64,
}

/// The target surface, ready for closest-point queries.
pub struct SurfaceMatcher {
    bvh: PTriMesh,
    triangles: Vec<[u32; 3]>,
    normals: Vec<DVec3>,
    vertex_normals: Vec<DVec3>,
    /// Per target vertex: on an open edge. Per triangle: which sides are open (bit i
    /// for side i, v_i to v_(i+1), parry's edge order AB, BC, CA). Looked up for every
    /// match, so flat arrays rather than hashed sets (hashing was 7% of the stage).
    boundary_vertex: Vec<bool>,
    open_sides: Vec<u8>,
    /// The target's vertices off its boundary, with unit normals: the samples the
    /// backward matches start from.
    samples: Vec<(DVec3, DVec3)>,
    /// The target's open edges (end points, and the unit direction in which the
    /// surface ends there), and points along them bucketed for the nearest-rim query.
    rim: Vec<(DVec3, DVec3, DVec3)>,
    /// The span (bounding-box diagonal) of each open edge's boundary loop: a
    /// prototype's eye or mouth rim belongs on a rim of its own size, not on a scan's
    /// small hole.
    rim_span: Vec<f64>,
    rim_grid: Option<PointIndex>,
    rim_owner: Vec<u32>,
    /// How far a point of an open edge can lie from the nearest of the points the
    /// rim grid holds for it: an eighth of the longest open edge.
    rim_point_gap: f64,
    /// The target's boundary loops, whose corners the prototype's rims' corners take.
    rim_loops: Vec<RimLoop>,
}

impl std::fmt::Debug for SurfaceMatcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SurfaceMatcher")
            .field("triangles", &self.triangles.len())
            .field(
                "boundary_vertices",
                &self.boundary_vertex.iter().filter(|&&b| b).count(),
            )
            .finish()
    }
}

/// The unit direction, in the plane of triangle (a, b, c), perpendicular to its edge ab
/// and away from c: where the surface ends at a rim.
pub(crate) fn outward(a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let ab = (b - a).normalize_or_zero();
    let away = 0.5 * (a + b) - c;
    (away - ab * away.dot(ab)).normalize_or_zero()
}

/// The open edges of a mesh as (smaller vertex, larger vertex, the third vertex of
/// their one triangle), from its topology.
pub(crate) fn open_edges(topology: &MeshTopology, triangles: &[[u32; 3]]) -> Vec<(u32, u32, u32)> {
    (topology.edges.iter().zip(&topology.edge_triangles))
        .filter(|(_, t)| t[1] == NO_TRIANGLE)
        .map(|(&[a, b], t)| {
            let tri = triangles[t[0] as usize];
            let c = tri.into_iter().find(|&v| v != a && v != b).unwrap_or(a);
            (a, b, c)
        })
        .collect()
}

/// Per vertex of a mesh with `vertex_count` vertices: whether it lies on one of its
/// `open` edges ([`open_edges`]).
pub(crate) fn on_open_edges(vertex_count: usize, open: &[(u32, u32, u32)]) -> Vec<bool> {
    let mut on = vec![false; vertex_count];
    for &(a, b, _) in open {
        on[a as usize] = true;
        on[b as usize] = true;
    }
    on
}

/// For each vertex, the span (bounding-box diagonal) of the boundary loop it lies on;
/// 0 off the boundary.
pub(crate) fn loop_spans(topology: &MeshTopology, positions: &[DVec3]) -> Vec<f64> {
    let mut spans = vec![0.0; positions.len()];
    for l in &topology.boundary_loops {
        let span = crate::mesh::Aabb::from_points(l.iter().map(|&v| &positions[v as usize]))
            .map_or(0.0, |b| b.diagonal());
        for &v in l {
            spans[v as usize] = span;
        }
    }
    spans
}

/// The barycentric coordinates of `q` (in the plane of a, b, c) in triangle (a, b, c);
/// (1, 0, 0) for a degenerate triangle.
pub fn barycentric(q: DVec3, a: DVec3, b: DVec3, c: DVec3) -> [f64; 3] {
    let (e0, e1, eq) = (b - a, c - a, q - a);
    let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (d20, d21) = (eq.dot(e0), eq.dot(e1));
    let det = d00 * d11 - d01 * d01;
    if det <= 1e-300 {
        return [1.0, 0.0, 0.0];
    }
    let v = (d11 * d20 - d01 * d21) / det;
    let w = (d00 * d21 - d01 * d20) / det;
    [1.0 - v - w, v, w]
}

impl SurfaceMatcher {
    /// Indexes `target` (its degenerate triangles are never matched).
    ///
    /// # Errors
    /// [`MeshError`] when `target` is not an edge-manifold, consistently wound mesh
    /// (a mesh that passed [`TriMesh::check`] is), or has no triangles.
    pub fn new(target: &TriMesh) -> Result<SurfaceMatcher, MeshError> {
        Self::with_topology(target, &MeshTopology::build(target, Path::new("target"))?)
    }

    /// As [`SurfaceMatcher::new`], with `target`'s topology already built (its
    /// triangles' adjacency: a scan of millions of triangles takes a while to build).
    ///
    /// # Errors
    /// [`MeshError::NoTriangles`] when `target` has none.
    pub fn with_topology(
        target: &TriMesh,
        topology: &MeshTopology,
    ) -> Result<SurfaceMatcher, MeshError> {
        let vertices: Vec<PVec> = target
            .positions
            .iter()
            .map(|p| PVec::new(p.x, p.y, p.z))
            .collect();
        let bvh = PTriMesh::new(vertices, target.triangles.clone()).map_err(|_| {
            MeshError::NoTriangles {
                path: PathBuf::from("target"),
                vertices: target.vertex_count(),
            }
        })?;
        // Open edges are the boundary (holes, cuts, the neck).
        let open = open_edges(topology, &target.triangles);
        let boundary_vertex = on_open_edges(target.vertex_count(), &open);
        let open_sides: Vec<u8> = (topology.triangle_edges.iter())
            .map(|sides| {
                (0..3)
                    .filter(|&i| topology.edge_triangles[sides[i] as usize][1] == NO_TRIANGLE)
                    .fold(0u8, |bits, i| bits | (1 << i))
            })
            .collect();
        let normals = (0..target.triangle_count())
            .map(|t| target.triangle_normal(t).normalize_or_zero())
            .collect();
        let referenced = target.referenced_vertices();
        let vertex_normals = target.vertex_normals();
        let samples = (target
            .positions
            .iter()
            .zip(vertex_normals.iter().copied())
            .enumerate())
        .filter(|&(i, _)| referenced[i] && !boundary_vertex[i])
        .map(|(_, (p, n))| (*p, n))
        .collect();
        // Rim samples: four pieces of every open edge, each knowing its edge, and the
        // edge's outward direction (in the surface, away from its triangle).
        let rim: Vec<(DVec3, DVec3, DVec3)> = open
            .iter()
            .map(|&(a, b, c)| {
                let [pa, pb, pc] = [a, b, c].map(|v| target.positions[v as usize]);
                (pa, pb, outward(pa, pb, pc))
            })
            .collect();
        let loop_span = loop_spans(topology, &target.positions);
        let rim_span: Vec<f64> = open
            .iter()
            .map(|&(a, _, _)| loop_span[a as usize])
            .collect();
        let mut rim_points = Vec::with_capacity(5 * rim.len());
        let mut rim_owner = Vec::with_capacity(5 * rim.len());
        for (e, (a, b, _)) in rim.iter().enumerate() {
            for k in 0..=4 {
                rim_points.push(a.lerp(*b, k as f64 / 4.0));
                rim_owner.push(e as u32);
            }
        }
        let rim_point_gap = rim
            .iter()
            .map(|(a, b, _)| a.distance(*b))
            .fold(0.0, f64::max)
            / 8.0;
        let rim_grid = (!rim_points.is_empty()).then(|| {
            // A rim query looks within the match limit (0.15 breadths by default, about
            // a twelfth of a head's diagonal): cells of a sixteenth keep it to 125
            // cells. Cells of a hundredth made it visit 4913, and the rims' queries
            // were a tenth of a fit's time.
            let cell = target.bbox().diagonal() / 16.0;
            PointIndex::new(rim_points, cell.max(1e-12))
        });
        let rim_loops = (topology.boundary_loops.iter())
            .filter_map(|l| RimLoop::new(l.iter().map(|&v| target.positions[v as usize]).collect()))
            .collect();
        Ok(SurfaceMatcher {
            rim_loops,
            rim,
            rim_span,
            rim_grid,
            rim_owner,
            rim_point_gap,
            samples,
            bvh,
            triangles: target.triangles.clone(),
            normals,
            vertex_normals,
            boundary_vertex,
            open_sides,
        })
    }

    /// The closest point of the target to `p`, and whether it lies on the target's
    /// boundary (an open edge or a vertex of one).
    pub fn closest(&self, p: DVec3) -> (Match, bool) {
        let found = self
            .bvh
            .project_local_point_and_get_location(PVec::new(p.x, p.y, p.z), false);
        self.located(p, found)
    }

    /// [`SurfaceMatcher::closest`] if it lies within `max_distance` (the search then
    /// skips every part of the target farther than that), searched only as far as
    /// triangle `near` (a triangle of the target, or [`NO_TRIANGLE`] for none) lies
    /// from `p`: the closest point can be no farther, so the search skips all but the
    /// few parts of the target nearer than it. Between two iterations of the dense stage a vertex moves
    /// little, so its last match's triangle bounds its next search tightly. Returns
    /// the triangle too, the next search's `near`.
    pub fn closest_within_near(
        &self,
        p: DVec3,
        max_distance: f64,
        near: u32,
    ) -> Option<(Match, bool, u32)> {
        let q = PVec::new(p.x, p.y, p.z);
        let search = |d| (self.bvh).project_local_point_and_get_location_with_max_dist(q, false, d);
        let bound = if near == NO_TRIANGLE {
            max_distance
        } else {
            let [a, b, c] = self.triangles[near as usize].map(|v| self.bvh.vertices()[v as usize]);
            let on = parry3d_f64::shape::Triangle::new(a, b, c).project_local_point(q, false);
            // A hair beyond, so that rounding cannot rule out the triangle itself.
            max_distance.min((on.point - q).length() * (1.0 + 1e-9) + 1e-12)
        };
        // Nothing nearer than the bound (rounding in parry's own distance): the full
        // search. Any bound is safe so: below the answer it finds nothing, above it,
        // the answer.
        let found = search(bound).or_else(|| {
            (bound < max_distance)
                .then(|| search(max_distance))
                .flatten()
        })?;
        let t = found.1.0;
        let (m, on_boundary) = self.located(p, found);
        Some((m, on_boundary, t))
    }

    /// The match made of parry's projection of `p` and its place on the triangle.
    fn located(
        &self,
        p: DVec3,
        (proj, (t, loc)): (
            parry3d_f64::query::PointProjection,
            (u32, TrianglePointLocation),
        ),
    ) -> (Match, bool) {
        let q = DVec3::new(proj.point.x, proj.point.y, proj.point.z);
        let tri = self.triangles[t as usize];
        let on_boundary = match loc {
            TrianglePointLocation::OnVertex(i) => self.boundary_vertex[tri[i as usize] as usize],
            // parry's edges: 0 = AB, 1 = BC, 2 = AC, the sides' order.
            TrianglePointLocation::OnEdge(i, _) => self.open_sides[t as usize] & (1 << i) != 0,
            _ => false,
        };
        let normal = self.normals[t as usize];
        let [a, b, c] = tri.map(|v| {
            let p = self.bvh.vertices()[v as usize];
            DVec3::new(p.x, p.y, p.z)
        });
        let w = barycentric(q, a, b, c);
        let smooth = (w[0] * self.vertex_normals[tri[0] as usize]
            + w[1] * self.vertex_normals[tri[1] as usize]
            + w[2] * self.vertex_normals[tri[2] as usize])
            .normalize_or(normal);
        (
            Match {
                point: q,
                normal,
                smooth_normal: smooth,
                distance: p.distance(q),
            },
            on_boundary,
        )
    }

    /// The point of the target's boundary (its holes' and cuts' rims) nearest `p`
    /// whose rim runs out the same way (`out`: the unit direction, in the surface, in
    /// which a prototype's rim vertex leaves its surface; within `max_angle`) and whose
    /// boundary loop spans at least `min_span`, if one lies within `max_distance`:
    /// where a prototype's own rim (the mouth, the eyes) belongs. The direction keeps an
    /// upper lip off a lower one; the span keeps an eye off a scan's hole beside it.
    ///
    /// The search goes only as far as open edge `near` (its index among the target's
    /// open edges, or [`NO_EDGE`]) bounds the answer, where that edge would qualify:
    /// the answer is the same, found among fewer of the rims' points. Returns the
    /// answer's edge too, the next search's `near`.
    pub fn nearest_rim(
        &self,
        p: DVec3,
        out: DVec3,
        max_distance: f64,
        max_angle: f64,
        min_span: f64,
        near: u32,
    ) -> (Option<Match>, u32) {
        let Some(grid) = self.rim_grid.as_ref() else {
            return (None, NO_EDGE);
        };
        let cos = max_angle.cos();
        let qualifies =
            |edge: usize| self.rim[edge].2.dot(out) >= cos && self.rim_span[edge] >= min_span;
        let on_edge = |edge: usize| {
            let (a, b, _) = self.rim[edge];
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.length_squared().max(1e-300)).clamp(0.0, 1.0);
            a + t * ab
        };
        // A qualifying edge one of whose points the full search would visit bounds the
        // answer's distance d; the answer's nearest point is then within d and an
        // eighth of its edge (points every quarter of an edge), so a search that far
        // visits it, and visits nothing the full search would not.
        let seen = |edge: usize| {
            let (a, b, _) = self.rim[edge];
            (0..=4).any(|k| p.distance(a.lerp(b, k as f64 / 4.0)) <= max_distance)
        };
        let radius = Some(near as usize)
            .filter(|&e| near != NO_EDGE && qualifies(e) && seen(e))
            .map_or(max_distance, |e| {
                max_distance.min(p.distance(on_edge(e)) + self.rim_point_gap + 1e-12)
            });
        let mut best: Option<(Match, u32)> = None;
        grid.for_each_within(p, radius, |i, _| {
            let edge = self.rim_owner[i] as usize;
            if !qualifies(edge) {
                return;
            }
            let q = on_edge(edge);
            let d = p.distance(q);
            if d <= max_distance && best.is_none_or(|(m, _)| d < m.distance) {
                let dir = self.rim[edge].2;
                best = Some((
                    Match {
                        point: q,
                        normal: dir,
                        smooth_normal: dir,
                        distance: d,
                    },
                    edge as u32,
                ));
            }
        });
        match best {
            Some((m, e)) => (Some(m), e),
            None => (None, NO_EDGE),
        }
    }

    /// The target's boundary loops (holes, cuts, the mouth, the eyes, the neck).
    pub(crate) fn rim_loops(&self) -> &[RimLoop] {
        &self.rim_loops
    }

    /// The target's vertices off its boundary, with their unit normals.
    pub fn samples(&self) -> &[(DVec3, DVec3)] {
        &self.samples
    }

    /// The match of a vertex at `p` with unit normal `n`, or `None` where it is not to be
    /// trusted: on the target's boundary, farther than `max_distance`, or with normals
    /// more than `max_angle` (radians) apart.
    pub fn trusted(&self, p: DVec3, n: DVec3, max_distance: f64, max_angle: f64) -> Option<Match> {
        self.trusted_near(p, n, max_distance, max_angle, NO_TRIANGLE)
            .0
    }

    /// [`SurfaceMatcher::trusted`], searched as [`SurfaceMatcher::closest_within_near`]
    /// searches from triangle `near`; also returns the closest point's triangle,
    /// trusted or not ([`NO_TRIANGLE`] where none lies within `max_distance`).
    pub fn trusted_near(
        &self,
        p: DVec3,
        n: DVec3,
        max_distance: f64,
        max_angle: f64,
        near: u32,
    ) -> (Option<Match>, u32) {
        let Some((m, on_boundary, t)) = self.closest_within_near(p, max_distance, near) else {
            return (None, NO_TRIANGLE);
        };
        let agree = n.dot(m.normal) >= max_angle.cos();
        (
            (!on_boundary && m.distance <= max_distance && agree).then_some(m),
            t,
        )
    }
}

/// Two triangles making the unit square in z = 0, normal +z (for the tests here and in
/// `nicp.rs`).
#[cfg(test)]
pub(super) fn unit_square() -> TriMesh {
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

#[cfg(test)]
mod tests {
    use super::*;

    use super::unit_square as square;

    #[test]
    fn searches_from_a_nearby_triangle_or_edge_find_what_full_searches_find() {
        use rand::{Rng, SeedableRng};
        // The built-in head: points scattered about its surface, each searched from no
        // triangle, from its neighbour's closest triangle (as the dense stage's next
        // iteration does), and from a triangle anywhere on the head; and the same for
        // its rims (mouth, eyes, neck) with the edge found last.
        let head = &crate::rig::prototype::builtin_head().mesh;
        let m = SurfaceMatcher::new(head).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let (mut near, mut edge) = (NO_TRIANGLE, NO_EDGE);
        let mut bounded = 0;
        for k in 0..4000 {
            let v = head.positions[rng.random_range(0..head.vertex_count())];
            let p = v + DVec3::from_array([0; 3].map(|_| rng.random_range(-0.4..0.4)));
            // The full search: the closest point anywhere, kept within the limit.
            let full = Some(m.closest(p)).filter(|(c, _)| c.distance <= 0.8);
            let anywhere = rng.random_range(0..head.triangle_count()) as u32;
            for from in [NO_TRIANGLE, near, anywhere] {
                let got = m.closest_within_near(p, 0.8, from);
                assert_eq!(
                    got.map(|g| (g.0, g.1)),
                    full,
                    "point {k} from triangle {from}"
                );
            }
            if let Some(g) = m.closest_within_near(p, 0.8, near) {
                bounded += usize::from(near != NO_TRIANGLE && g.0.distance < 0.8);
                near = g.2;
            }
            let out = DVec3::from_array([0; 3].map(|_| rng.random_range(-1.0..1.0))).normalize();
            let full = m.nearest_rim(p, out, 1.5, 1.2, 0.0, NO_EDGE).0;
            for from in [NO_EDGE, edge, rng.random_range(0..m.rim.len()) as u32] {
                let (got, _) = m.nearest_rim(p, out, 1.5, 1.2, 0.0, from);
                assert_eq!(got, full, "rim point {k} from edge {from}");
            }
            edge = m.nearest_rim(p, out, 1.5, 1.2, 0.0, edge).1;
        }
        assert!(bounded > 3000, "{bounded} searches bounded by a triangle");
    }

    #[test]
    fn closest_points_and_rejections() {
        let m = SurfaceMatcher::new(&square()).unwrap();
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

    #[test]
    fn smooth_normals_are_continuous_across_a_crease() {
        // A roof: two triangles folded 90° along x = 0. The triangles' normals jump at
        // the ridge; the interpolated ones turn smoothly and agree on it.
        let roof = TriMesh::new(
            vec![
                DVec3::new(-1.0, 0.0, -1.0),
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
                DVec3::new(1.0, 0.0, -1.0),
                DVec3::new(-1.0, 1.0, -1.0),
                DVec3::new(1.0, 1.0, -1.0),
            ],
            vec![[0, 1, 2], [0, 2, 4], [1, 3, 5], [1, 5, 2]],
        );
        let m = SurfaceMatcher::new(&roof).unwrap();
        let left = m.closest(DVec3::new(-0.01, 0.5, 0.5)).0;
        let right = m.closest(DVec3::new(0.01, 0.5, 0.5)).0;
        assert!(
            left.normal.dot(right.normal) < 0.1,
            "the faces' normals jump"
        );
        assert!(left.smooth_normal.distance(right.smooth_normal) < 0.05);
        // On the ridge both sides' vertex normals are +z (the mean of the two faces').
        assert!(left.smooth_normal.z > 0.99, "{}", left.smooth_normal);
        // Inside a triangle away from the ridge, still a unit vector tilted its way.
        let far = m.closest(DVec3::new(-0.8, 0.5, 0.0)).0;
        assert!((far.smooth_normal.length() - 1.0).abs() < 1e-12);
        assert!(far.smooth_normal.x < -0.2);
    }

    #[test]
    fn rims_match_rims_that_run_out_the_same_way() {
        let m = SurfaceMatcher::new(&square()).unwrap();
        // Near the right side, running out along +x: the right side's rim.
        let r = m
            .nearest_rim(DVec3::new(1.1, 0.3, 0.0), DVec3::X, 0.5, 0.5, 0.0, NO_EDGE)
            .0
            .unwrap();
        assert!((r.point - DVec3::new(1.0, 0.3, 0.0)).length() < 1e-12);
        assert!((r.normal - DVec3::X).length() < 1e-12);
        // Running out along −x, the right side does not match, and the left is too far.
        assert!(
            m.nearest_rim(DVec3::new(1.1, 0.3, 0.0), -DVec3::X, 0.5, 0.5, 0.0, NO_EDGE)
                .0
                .is_none()
        );
        // Near the bottom side running out along −y.
        let r = m
            .nearest_rim(
                DVec3::new(0.4, 0.05, 0.1),
                -DVec3::Y,
                0.5,
                0.5,
                0.0,
                NO_EDGE,
            )
            .0
            .unwrap();
        assert!((r.point - DVec3::new(0.4, 0.0, 0.0)).length() < 1e-12);
        // The square's one loop spans its diagonal, √2: a rim asking for a loop at least
        // that large still finds it, one asking for more (a hole too small for an eye's
        // rim, seen from the eye) does not.
        let near = |span: f64| {
            m.nearest_rim(
                DVec3::new(0.4, 0.05, 0.1),
                -DVec3::Y,
                0.5,
                0.5,
                span,
                NO_EDGE,
            )
            .0
        };
        assert!(near(1.4).is_some());
        assert!(near(1.5).is_none());
    }
}
