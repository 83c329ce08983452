//! Scoring a fit against ground truth (DESIGN §6): per-vertex correspondence error
//! (mean and 95th percentile, face part and whole head), landmark error, and the
//! surface distance from the morphed face to the target.

use glam::DVec3;
use serde::Serialize;

use crate::mesh::TriMesh;

/// Scores of one morphed face, in the target's units (multiply by `unit_to_mm`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Score {
    pub face_mean: f64,
    pub face_p95: f64,
    pub all_mean: f64,
    pub all_p95: f64,
    pub landmark_mean: Option<f64>,
    /// Mean distance from each morphed vertex to the nearest point of the target.
    pub surface_mean: f64,
}

fn mean_p95(mut v: Vec<f64>) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (mean, v[((v.len() - 1) as f64 * 0.95).round() as usize])
}

/// Scores `morphed` (prototype order) against `truth` (where each vertex belongs);
/// `face` marks the face part; `landmarks` are vertices for the landmark error;
/// `target` gives the surface distance.
pub fn score(
    morphed: &[DVec3],
    truth: &[DVec3],
    face: &[bool],
    landmarks: Option<&[u32]>,
    target: &TriMesh,
) -> Score {
    let err: Vec<f64> = morphed
        .iter()
        .zip(truth)
        .map(|(a, b)| a.distance(*b))
        .collect();
    let (face_mean, face_p95) = mean_p95(
        err.iter()
            .zip(face)
            .filter(|(_, f)| **f)
            .map(|(e, _)| *e)
            .collect(),
    );
    let (all_mean, all_p95) = mean_p95(err.clone());
    let landmark_mean =
        landmarks.map(|l| l.iter().map(|&v| err[v as usize]).sum::<f64>() / l.len() as f64);
    let surface_mean =
        surface_distances(morphed, target).iter().sum::<f64>() / morphed.len() as f64;
    Score {
        face_mean,
        face_p95,
        all_mean,
        all_p95,
        landmark_mean,
        surface_mean,
    }
}

/// The error of one set of vertices split by whether the target shows where they belong:
/// a partial scan's fit is judged on what the scan covers, and what it lacks follows
/// the prototype's shape.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Coverage {
    /// Vertices of the set whose true place lies within the tolerance of the target.
    pub covered: usize,
    /// Vertices in the set.
    pub total: usize,
    /// Mean error over the covered ones (NaN where there are none).
    pub covered_mean: f64,
    /// Mean error over the others (NaN where there are none).
    pub uncovered_mean: f64,
}

/// [`Coverage`] of the vertices `set` marks: covered where `truth_to_target` (each
/// true position's distance to the target's surface, [`surface_distances`]) is within
/// `within`.
pub fn coverage(
    morphed: &[DVec3],
    truth: &[DVec3],
    set: &[bool],
    truth_to_target: &[f64],
    within: f64,
) -> Coverage {
    let (mut sums, mut counts) = ([0.0; 2], [0usize; 2]);
    for i in (0..morphed.len()).filter(|&i| set[i]) {
        let k = usize::from(truth_to_target[i] > within);
        sums[k] += morphed[i].distance(truth[i]);
        counts[k] += 1;
    }
    let mean = |k: usize| {
        if counts[k] == 0 {
            f64::NAN
        } else {
            sums[k] / counts[k] as f64
        }
    };
    Coverage {
        covered: counts[0],
        total: counts[0] + counts[1],
        covered_mean: mean(0),
        uncovered_mean: mean(1),
    }
}

/// Mean correspondence error per rig region (face, scalp, back of head, neck, ears, …):
/// where on the head the error is.
pub fn region_errors(
    morphed: &[DVec3],
    truth: &[DVec3],
    rig: &crate::rig::Rig,
) -> Vec<(String, f64)> {
    rig.regions
        .iter()
        .filter(|r| !r.vertices.is_empty())
        .map(|r| {
            let sum: f64 = r
                .vertices
                .iter()
                .map(|&v| morphed[v as usize].distance(truth[v as usize]))
                .sum();
            (r.name.clone(), sum / r.vertices.len() as f64)
        })
        .collect()
}

/// Distance from each of `points` to the nearest point of `target` (parry's BVH: a
/// brute force over a 1.4M-triangle scan took minutes).
pub fn surface_distances(points: &[DVec3], target: &TriMesh) -> Vec<f64> {
    use rayon::prelude::*;
    if target.triangle_count() == 0 {
        return vec![f64::INFINITY; points.len()];
    }
    match crate::dense::SurfaceMatcher::new(target) {
        Ok(matcher) => points
            .par_iter()
            .map(|p| matcher.closest(*p).0.distance)
            .collect(),
        // Not edge-manifold: the brute force still answers.
        Err(_) => points
            .par_iter()
            .map(|p| distance_to_mesh(*p, target))
            .collect(),
    }
}

/// Distance from `p` to the nearest point of `mesh` (brute force: the reference
/// [`surface_distances`] is tested against).
pub fn distance_to_mesh(p: DVec3, mesh: &TriMesh) -> f64 {
    p.distance(closest_point_on_mesh(p, mesh))
}

/// The nearest point of `mesh` to `p` (brute force over triangles with a
/// bounding-sphere cut).
pub fn closest_point_on_mesh(p: DVec3, mesh: &TriMesh) -> DVec3 {
    let mut best = f64::INFINITY;
    let mut best_q = p;
    for t in 0..mesh.triangle_count() {
        let [a, b, c] = mesh.corners(t);
        let center = (a + b + c) / 3.0;
        let radius = center
            .distance(a)
            .max(center.distance(b))
            .max(center.distance(c));
        if p.distance(center) - radius >= best {
            continue;
        }
        let q = closest_point_on_triangle(p, a, b, c);
        let d = p.distance(q);
        if d < best {
            best = d;
            best_q = q;
        }
    }
    best_q
}

/// Distance from `p` to triangle (a, b, c).
pub fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    p.distance(closest_point_on_triangle(p, a, b, c))
}

/// The point of triangle (a, b, c) nearest `p` (Ericson, Real-Time Collision Detection
/// 5.1.5).
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return a + v * ab;
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return a + w * ac;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + w * (c - b);
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    a + ab * v + ac * w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surface_distances_agree_with_the_brute_force() {
        // A bumpy open sheet, and points on both sides of it and beyond its rim.
        let n = 12;
        let mut v = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (i as f64 * 0.3, j as f64 * 0.3);
                v.push(DVec3::new(x, y, 0.2 * (x * 1.7).sin() * (y * 1.3).cos()));
            }
        }
        let mut t = Vec::new();
        for j in 0..n as u32 - 1 {
            for i in 0..n as u32 - 1 {
                let a = j * n as u32 + i;
                t.push([a, a + 1, a + n as u32 + 1]);
                t.push([a, a + n as u32 + 1, a + n as u32]);
            }
        }
        let mesh = TriMesh::new(v, t);
        let points: Vec<DVec3> = (0..200)
            .map(|k| {
                let a = k as f64 * 0.618;
                DVec3::new(
                    4.0 * (a % 1.0) - 0.5,
                    4.0 * ((a * 7.3) % 1.0) - 0.5,
                    (a * 3.1).sin(),
                )
            })
            .collect();
        let fast = surface_distances(&points, &mesh);
        for (p, d) in points.iter().zip(&fast) {
            assert!((d - distance_to_mesh(*p, &mesh)).abs() < 1e-9, "{p}: {d}");
        }
    }

    #[test]
    fn coverage_splits_the_error_by_what_the_target_shows() {
        // Five vertices; the fifth outside the set. Errors 1, 2, 3, 4 (and 100);
        // the first and third truly lie on the target, the second just beyond the
        // tolerance, the fourth far off.
        let truth = vec![DVec3::ZERO; 5];
        let morphed: Vec<DVec3> = [1.0, 2.0, 3.0, 4.0, 100.0]
            .iter()
            .map(|&e| DVec3::new(e, 0.0, 0.0))
            .collect();
        let set = [true, true, true, true, false];
        let to_target = [0.0, 0.51, 0.5, 9.0, 0.0];
        let c = coverage(&morphed, &truth, &set, &to_target, 0.5);
        assert_eq!((c.covered, c.total), (2, 4));
        assert_eq!((c.covered_mean, c.uncovered_mean), (2.0, 3.0));
        // All covered: nothing to average over the rest.
        let c = coverage(&morphed, &truth, &set, &[0.0; 5], 0.5);
        assert_eq!((c.covered, c.total, c.covered_mean), (4, 4, 2.5));
        assert!(c.uncovered_mean.is_nan());
    }

    #[test]
    fn point_triangle_distance_in_every_region() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        assert_eq!(
            point_triangle_distance(DVec3::new(0.2, 0.2, 3.0), a, b, c),
            3.0
        );
        assert!(
            (point_triangle_distance(DVec3::new(-1.0, -1.0, 0.0), a, b, c) - 2f64.sqrt()).abs()
                < 1e-12
        );
        assert!((point_triangle_distance(DVec3::new(0.5, -2.0, 0.0), a, b, c) - 2.0).abs() < 1e-12);
        assert!(
            (point_triangle_distance(DVec3::new(1.0, 1.0, 0.0), a, b, c) - 0.5f64.sqrt()).abs()
                < 1e-12
        );
        assert!((point_triangle_distance(DVec3::new(3.0, 0.0, 0.0), a, b, c) - 2.0).abs() < 1e-12);
    }
}
