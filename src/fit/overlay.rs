//! Laying a target over the prototype: the similarity (turn, place, size) that brings the
//! prototype's head band onto the target. It becomes the target's frame, so it must be a
//! function of the target's surface alone: a moved, turned or rescaled copy of a target
//! has to land where the target lands, to rounding, or the GA sees a different problem
//! and ends like a run with another seed.

use glam::DVec3;
use rayon::prelude::*;

use crate::detect::HeadPoints;
use crate::mesh::{PointIndex, Similarity, TriMesh, rotation_from_vector};

/// Most rounds of the matching stage; it usually reaches its cycle in tens.
const MATCH_ROUNDS: usize = 200;

/// Rounds without a smaller step after which the matching stage stops.
const MATCH_STALL: usize = 15;

/// Prototype vertices matched (about; every k-th of the band).
const SAMPLES: usize = 3000;

/// Scale of the Cauchy weights, skull breadths of the prototype.
const SIGMA: f64 = 0.03;

/// Most rounds of the settling stage; it usually converges in under 30.
const SETTLE_ROUNDS: usize = 100;

/// Radius of the settling stage's smooth surface, in median target edge lengths.
const SETTLE_RADIUS_EDGES: f64 = 2.0;

/// The settling stage stops when no point moves by more than this, in breadths.
const SETTLE_TOLERANCE: f64 = 1e-11;

/// The similarity taking the prototype's head band (between its chin and top; `points`
/// are the prototype's) onto `target`, from the identity, in two stages.
///
/// 1. **Matching**: robust point-to-plane ICP. Each round matches about 3000 prototype
///    vertices to their nearest target samples (vertices and triangle centroids, with
///    their normals), weights each match by 1/(1 + (d/σ)²) with σ = 0.03 breadths, and
///    takes the Gauss–Newton step of the similarity that shrinks the weighted distances
///    to the samples' tangent planes. Matches to the nearest sample are piecewise
///    constant, so this ends in a cycle of steps of about 1e-4 breadths, not at a point.
///    Where that pose explains the target badly (a face-only scan, which the frame
///    sizes by its height and so brings in too large), the stage is run again from the
///    prototype enlarged as though the scan were part of a head, and the pose that
///    explains it much better is kept ([`larger_head_if_better`]).
/// 2. **Settling**: the same steps against a smooth surface, the implicit moving
///    least-squares surface of the target samples (Kolluri 2008) with a radius of two
///    median edges. Its residuals are smooth functions of the pose, so the steps
///    converge to a fixed point, to 1e-11 breadths, that does not depend on where the
///    matching stage stopped in its cycle.
///
/// Measured on the ICT heads turned by 10° about an oblique axis, the pose of each copy
/// against the original's: point-to-point ICP with the worst fifth trimmed, stopped at
/// a small step, ended up to 2.4° apart; point-to-plane with trimming up to 0.8°; with
/// smooth weights instead of trimming 0.001–0.06°, which still let the GA part; exact
/// closest points on the triangles, with or without a line search, 0.004–0.2°. The
/// settling stage is what brings the copies together to rounding.
pub(super) fn align_to_prototype(
    target: &TriMesh,
    proto: &TriMesh,
    points: &HeadPoints,
) -> Similarity {
    let b = points.breadth;
    let sample = band_sample(proto, points);
    let surface = SurfaceSamples::new(target);
    let s = match_stage(Similarity::IDENTITY, &sample, &surface, b, f64::INFINITY);
    let (s, _) = larger_head_if_better(s, target, proto, points, &sample, &surface, true);
    settle_stage(s, &sample, &surface, b)
}

/// How badly the prototype explains `target` once laid over it by the matching stage
/// (the settling stage moves the pose by far less than a misfit can tell): the mean
/// Cauchy loss of [`misfit`]. Compares ways of framing one target. With
/// `partial_starts`, as the overlay does, a badly explained target is tried again from
/// the prototype enlarged as though the target were part of a head (a face scan needs
/// them); without, from the frame's guess alone (three matching stages fewer for a way
/// that fits badly).
pub(super) fn placement_misfit(
    target: &TriMesh,
    proto: &TriMesh,
    points: &HeadPoints,
    partial_starts: bool,
) -> f64 {
    let b = points.breadth;
    let sample = band_sample(proto, points);
    let surface = SurfaceSamples::new(target);
    let s = match_stage(Similarity::IDENTITY, &sample, &surface, b, f64::INFINITY);
    larger_head_if_better(s, target, proto, points, &sample, &surface, partial_starts).1
}

/// About [`SAMPLES`] of the prototype's vertices between its chin and top: what the
/// matching stage matches.
fn band_sample(proto: &TriMesh, points: &HeadPoints) -> Vec<DVec3> {
    let b = points.breadth;
    let band: Vec<DVec3> = (proto.positions.iter())
        .copied()
        .filter(|p| p.y > points.chin.y - 0.05 * b && p.y < points.top_of_head.y - 0.05 * b)
        .collect();
    let step = (band.len() / SAMPLES).max(1);
    band.into_iter().step_by(step).collect()
}

/// How much of a head a scan may cover, as the share of the head's height its own
/// height is: the frame sizes every mesh by its height, so a face-only scan comes in too
/// large by the inverse. The matching stage is tried again with the prototype enlarged
/// by each inverse, its nose tip on the scan's front-most point. The whole height (1.0)
/// is for a scan that lacks one side: sized right, but its box's centre, where the
/// frame puts it, is off the midplane (40% of the width gone: no pose found from there,
/// 3.37 mm face from the nose-tip start).
const PARTIAL_HEIGHTS: [f64; 4] = [1.0, 0.8, 0.62, 0.5];

/// How far (skull breadths) the extra starts look for a match, and the misfit counts a
/// distance: a match farther than this weighs under 4% of a close one.
const PARTIAL_REACH: f64 = 0.15;

/// The first pose's misfit above which the other starts are tried. A whole head, a
/// front half or a face cut to a third of its depth, laid by the first start, measured
/// 0.22–0.57 (the tune draws: 16 heads of one, the front halves of eight); the face cut
/// to a quarter 3.2, and 0.17 from the enlarged starts; the Demosthenes bust, whose
/// shoulders no head has, 1.7 from every start.
const PARTIAL_MISFIT: f64 = 1.0;

/// How much better (lower) another start's misfit must be than the first's to replace
/// it: a whole head keeps its first pose, so a moved or turned copy keeps landing where
/// the original does.
const START_MARGIN: f64 = 0.5;

/// The pose `first` (the matching stage from the frame's guess), with its [`misfit`],
/// or, with `partial_starts` and where the target is explained much better so, the
/// matching stage from the prototype enlarged as though the target were part of a head
/// ([`PARTIAL_HEIGHTS`]). A face-only scan framed by its
/// height is 1.6 times too large for the prototype, and the matching stage from there
/// ends in a wrong pose (the tune draw's face crop, to a quarter of the depth: 64 mm
/// off where the same scan given the right size starts within reach).
fn larger_head_if_better(
    first: Similarity,
    target: &TriMesh,
    proto: &TriMesh,
    points: &HeadPoints,
    sample: &[DVec3],
    surface: &SurfaceSamples,
    partial_starts: bool,
) -> (Similarity, f64) {
    let b = points.breadth;
    let prototype = SurfaceSamples::new(proto);
    let step = (target.positions.len() / SAMPLES).max(1);
    let scan: Vec<DVec3> = target.positions.iter().copied().step_by(step).collect();
    let first_misfit = misfit(&first, &scan, &prototype, b);
    let Some(front) = (target.positions.iter())
        .copied()
        .max_by(|a, c| a.z.total_cmp(&c.z))
    else {
        return (first, first_misfit);
    };
    if !partial_starts || first_misfit <= PARTIAL_MISFIT {
        return (first, first_misfit);
    }
    let mut best = (first, first_misfit);
    for share in PARTIAL_HEIGHTS {
        let k = 1.0 / share;
        let start = Similarity {
            rotation: glam::DMat3::IDENTITY,
            scale: k,
            translation: front - k * points.nose_tip,
        };
        let s = match_stage(start, sample, surface, b, PARTIAL_REACH * b);
        let m = misfit(&s, &scan, &prototype, b);
        if m < best.1 {
            best = (s, m);
        }
    }
    if best.1 < START_MARGIN * first_misfit {
        best
    } else {
        (first, first_misfit)
    }
}

/// How badly the pose `s` (prototype onto target) explains the target: the mean Cauchy
/// loss, ln(1 + (d/σ)²), of the distances from the target's points `scan`, taken into
/// the prototype's frame, to the prototype's nearest sample. A scan covers part of a
/// head at most, so at the right pose nearly all of it lies on the prototype.
fn misfit(s: &Similarity, scan: &[DVec3], prototype: &SurfaceSamples, b: f64) -> f64 {
    let back = s.inverse();
    let sigma = SIGMA * b;
    let reach = PARTIAL_REACH * b;
    // In parallel, summed in order, so the same scan gives the same misfit to the bit.
    let losses: Vec<f64> = (scan.par_iter())
        .map(|t| {
            let p = back.apply(*t);
            // Beyond the reach every point costs the same.
            let d = (prototype.grid.nearest_index_within(p, reach))
                .map_or(reach, |i| p.distance(prototype.points[i]));
            let r = d / sigma;
            (1.0 + r * r).ln()
        })
        .collect();
    losses.iter().sum::<f64>() / scan.len().max(1) as f64
}

/// A target's vertices and triangle centroids with their unit normals, bucketed.
struct SurfaceSamples {
    points: Vec<DVec3>,
    normals: Vec<DVec3>,
    grid: PointIndex,
    median_edge: f64,
}

impl SurfaceSamples {
    fn new(target: &TriMesh) -> SurfaceSamples {
        let mut points = target.positions.clone();
        let mut normals = target.vertex_normals();
        let mut edges = Vec::with_capacity(3 * target.triangle_count());
        for t in 0..target.triangle_count() {
            let [a, b, c] = target.corners(t);
            points.push((a + b + c) / 3.0);
            normals.push(target.triangle_normal(t).normalize_or_zero());
            edges.extend([a.distance(b), b.distance(c), c.distance(a)]);
        }
        let median_edge = if edges.is_empty() {
            0.0
        } else {
            let mid = edges.len() / 2;
            *edges.select_nth_unstable_by(mid, f64::total_cmp).1
        };
        // Cells of the settling radius keep its queries to 27 cells whatever the mesh
        // (a coarse box once took minutes) and to the few points near (cells of a
        // twentieth of a breadth, kept while the grid also searched for the nearest
        // point, held thousands on a 1.4M-triangle scan: its fit spent 48% of 22 s in
        // these queries, and takes 14 s now). The nearest point comes from the tree,
        // whatever the cell.
        let cell = (SETTLE_RADIUS_EDGES * median_edge).max(1e-12);
        SurfaceSamples {
            grid: PointIndex::new(points.clone(), cell),
            points,
            normals,
            median_edge,
        }
    }

    /// The implicit MLS surface at `x` with radius `h`: (total weight, signed distance,
    /// mean normal), or `None` where no sample is within `h`. Weights (1 − r²/h²)⁴ are
    /// C³ and vanish at `h`, so all three are smooth functions of `x`.
    fn imls(&self, x: DVec3, h: f64) -> Option<(f64, f64, DVec3)> {
        let (mut w, mut f, mut n) = (0.0, 0.0, DVec3::ZERO);
        self.grid.for_each_within(x, h, |i, d2| {
            let phi = (1.0 - d2 / (h * h)).powi(4);
            w += phi;
            f += phi * self.normals[i].dot(x - self.points[i]);
            n += phi * self.normals[i];
        });
        (w > 0.0).then(|| (w, f / w, n / w))
    }
}

/// A point-to-plane match: weight, the prototype point where the pose puts it, the
/// plane's normal, the signed distance to the plane.
type Row = (f64, DVec3, DVec3, f64);

/// The matching stage from `start`, matching only within `reach` (the extra starts'
/// [`PARTIAL_REACH`]: a sample farther from the target weighs under 4% of a close one,
/// and the search for it is what costs; the first start's is unbounded).
fn match_stage(
    start: Similarity,
    sample: &[DVec3],
    surface: &SurfaceSamples,
    b: f64,
    reach: f64,
) -> Similarity {
    let sigma = SIGMA * b;
    let mut s = start;
    let (mut smallest, mut since_smallest) = (f64::INFINITY, 0);
    for _ in 0..MATCH_ROUNDS {
        // In parallel, collected in order: the step sums the rows in the same order
        // whatever the threads, so the pose is the same to the bit.
        let rows: Vec<Row> = sample
            .par_iter()
            .filter_map(|p| {
                let m = s.apply(*p);
                surface.grid.nearest_index_within(m, reach).map(|i| {
                    let (q, n) = (surface.points[i], surface.normals[i]);
                    (cauchy(m.distance(q) / sigma), m, n, (m - q).dot(n))
                })
            })
            .collect();
        let Some(next) = gauss_newton_step(&rows).map(|inc| inc.after(&s)) else {
            break;
        };
        // A start far from the target (a partial scan's guesses) may run away.
        if !(next.scale > 0.2 * start.scale && next.scale < 5.0 * start.scale) {
            break;
        }
        let moved = s.largest_move(&next, sample);
        s = next;
        if moved.is_nan() || moved < 1e-9 * b {
            break;
        }
        // Matches that flip between neighbouring samples make a cycle of small steps:
        // stop when the step has not shrunk for a while.
        if moved < smallest {
            smallest = moved;
            since_smallest = 0;
        } else {
            since_smallest += 1;
            if since_smallest >= MATCH_STALL {
                break;
            }
        }
    }
    s
}

fn settle_stage(
    start: Similarity,
    sample: &[DVec3],
    surface: &SurfaceSamples,
    b: f64,
) -> Similarity {
    let h = SETTLE_RADIUS_EDGES * surface.median_edge;
    if h.is_nan() || h <= 0.0 {
        return start;
    }
    // One reweighted Gauss–Newton step against the smooth surface.
    let step = |s: &Similarity| -> Option<Similarity> {
        // σ in the prototype's breadths whatever the target's units: the scale of the
        // pose converts it, so a rescaled copy settles where the original does.
        let sigma = SIGMA * b * s.scale;
        let rows: Vec<Row> = sample
            .par_iter()
            .filter_map(|p| {
                let m = s.apply(*p);
                // w/(w + 1) fades out a point as its last sample leaves the radius,
                // so points leaving the support do not make a jump.
                surface
                    .imls(m, h)
                    .map(|(w, f, n)| (w / (w + 1.0) * cauchy(f / sigma), m, n, f))
            })
            .collect();
        gauss_newton_step(&rows).map(|inc| inc.after(s))
    };
    // The steps alone converge linearly, at 0.6–0.9 per step on the ICT heads (the
    // weights move with the pose), so Anderson acceleration (Walker and Ni 2011) mixes
    // the last few steps; the stop still asks the plain step from the current pose.
    let coords = PoseCoords::new(start, b);
    let mut x = Vec7::zeros();
    let (mut dxs, mut dgs): (Vec<Vec7>, Vec<Vec7>) = (Vec::new(), Vec::new());
    let mut last: Option<(Vec7, Vec7)> = None;
    // Unconverged (not seen on a head), the answer is the step that moved least.
    let mut best = (f64::INFINITY, start);
    for _ in 0..SETTLE_ROUNDS {
        let s = coords.pose(&x);
        let Some(next) = step(&s) else {
            return start;
        };
        let moved = s.largest_move(&next, sample);
        if !moved.is_finite() {
            return start;
        }
        if moved < SETTLE_TOLERANCE * b * s.scale {
            return next;
        }
        if moved < best.0 {
            best = (moved, next);
        }
        let g = coords.of(&next) - x;
        if let Some((xl, gl)) = last {
            if g.norm() > 2.0 * gl.norm() {
                // The mix made things worse: start the history afresh.
                dxs.clear();
                dgs.clear();
            } else {
                dxs.push(x - xl);
                dgs.push(g - gl);
                if dxs.len() > ANDERSON_DEPTH {
                    dxs.remove(0);
                    dgs.remove(0);
                }
            }
        }
        last = Some((x, g));
        x += g;
        if !dgs.is_empty() {
            let dg = nalgebra::OMatrix::<f64, nalgebra::U7, nalgebra::Dyn>::from_columns(&dgs);
            let dx = nalgebra::OMatrix::<f64, nalgebra::U7, nalgebra::Dyn>::from_columns(&dxs);
            if let Ok(gamma) = dg.clone().svd(true, true).solve(&g, 1e-14 * g.norm()) {
                x -= (dx + dg) * gamma;
            }
        }
    }
    best.1
}

/// Steps Anderson acceleration remembers.
const ANDERSON_DEPTH: usize = 5;

type Vec7 = nalgebra::SVector<f64, 7>;

/// A pose as seven lengths relative to a base pose `base`: b·ln(scale), b·rotation
/// vector and translation of `pose ∘ base⁻¹`, so every coordinate has the same unit.
struct PoseCoords {
    base: Similarity,
    base_inverse: Similarity,
    b: f64,
}

impl PoseCoords {
    fn new(base: Similarity, b: f64) -> PoseCoords {
        PoseCoords {
            base_inverse: base.inverse(),
            base,
            b,
        }
    }

    fn of(&self, pose: &Similarity) -> Vec7 {
        let d = pose.after(&self.base_inverse);
        // The rotation vector from the quaternion by atan2, which keeps its precision
        // for tiny angles (an acos of the scalar part would not).
        let q = glam::DQuat::from_mat3(&d.rotation);
        let (v, w) = (DVec3::new(q.x, q.y, q.z), q.w);
        let omega = if v.length() > 0.0 {
            v * (2.0 * v.length().atan2(w) / v.length())
        } else {
            DVec3::ZERO
        };
        let o = omega * self.b;
        let t = d.translation;
        Vec7::from([self.b * d.scale.ln(), o.x, o.y, o.z, t.x, t.y, t.z])
    }

    fn pose(&self, x: &Vec7) -> Similarity {
        Similarity {
            rotation: rotation_from_vector(DVec3::new(x[1], x[2], x[3]) / self.b),
            scale: (x[0] / self.b).exp(),
            translation: DVec3::new(x[4], x[5], x[6]),
        }
        .after(&self.base)
    }
}

fn cauchy(r: f64) -> f64 {
    1.0 / (1.0 + r * r)
}

/// The Gauss–Newton increment of a similarity (scale change, rotation vector,
/// translation, about the rows' weighted centroid) that shrinks the weighted
/// point-to-plane distances of `rows`; `None` when the rows do not fix it.
fn gauss_newton_step(rows: &[Row]) -> Option<Similarity> {
    if rows.len() < 7 {
        return None;
    }
    let wsum: f64 = rows.iter().map(|r| r.0).sum();
    let c = rows.iter().map(|r| r.0 * r.1).sum::<DVec3>() / wsum;
    let mut jtj = nalgebra::SMatrix::<f64, 7, 7>::zeros();
    let mut jtr = nalgebra::SVector::<f64, 7>::zeros();
    for &(w, m, n, dist) in rows {
        let d = m - c;
        let dn = d.cross(n);
        let j = nalgebra::SVector::<f64, 7>::from([d.dot(n), dn.x, dn.y, dn.z, n.x, n.y, n.z]);
        jtj += w * j * j.transpose();
        jtr += w * j * dist;
    }
    let x = jtj.cholesky()?.solve(&(-jtr));
    let rotation = rotation_from_vector(DVec3::new(x[1], x[2], x[3]));
    let scale = 1.0 + x[0];
    Some(Similarity {
        rotation,
        scale,
        translation: c + DVec3::new(x[4], x[5], x[6]) - scale * (rotation * c),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat square grid in z = 0, `n` × `n` cells of side 1, normals +z.
    fn plane(n: u32) -> TriMesh {
        crate::mesh::grid_mesh(n, |i, j| DVec3::new(i as f64, j as f64, 0.0))
    }

    #[test]
    fn the_smooth_surface_of_a_plane_is_the_plane() {
        let s = SurfaceSamples::new(&plane(10));
        assert!((s.median_edge - 1.0).abs() < 1e-12);
        for x in [DVec3::new(5.3, 4.1, 0.7), DVec3::new(2.0, 7.5, -0.2)] {
            let (w, f, n) = s.imls(x, 2.0).unwrap();
            assert!(w > 0.0);
            assert!((f - x.z).abs() < 1e-12, "f = {f} at {x}");
            assert!((n - DVec3::Z).length() < 1e-12);
        }
        assert!(s.imls(DVec3::new(5.0, 5.0, 3.0), 2.0).is_none());
    }

    #[test]
    fn pose_coordinates_go_there_and_back() {
        let base = Similarity {
            rotation: glam::DMat3::from_axis_angle(DVec3::new(0.3, 1.0, -0.2).normalize(), 0.4),
            scale: 1.7,
            translation: DVec3::new(1.0, -2.0, 0.5),
        };
        let c = PoseCoords::new(base, 12.0);
        assert!(c.of(&base).norm() < 1e-12);
        for x in [
            Vec7::from([0.3, -0.2, 0.1, 0.05, 1.0, 2.0, -3.0]),
            Vec7::from([0.0, 1e-9, 0.0, 0.0, 0.0, 0.0, 1e-9]),
        ] {
            let back = c.of(&c.pose(&x));
            assert!(
                (back - x).norm() < 1e-12 * (1.0 + x.norm()),
                "{x} -> {back}"
            );
        }
    }
}
