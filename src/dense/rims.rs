//! Where a prototype's mouth or eye rim must lie along the target's: its corners, and
//! for the lips' slit every vertex.
//!
//! Matching each rim vertex to the nearest point of the target's rim cannot stretch a
//! rim: on a smile every prototype lip vertex finds the piece of the target's lip
//! nearest it, and none is pulled out to the corners the lips were stretched to (the
//! tune smiles' mouth corners ended 3–9 mm inside the target's). A mouth or an eye has
//! two corners, the ends of its longest chord, and two lips or lids between them. The
//! corners go to the target rim's corners. The lips' slit is laid whole: a vertex a
//! fraction t of the way along its lip, corner to corner (along the chord), goes a
//! fraction t along the target's, as lips keep their shares when they stretch. The
//! eyes' other vertices still take the rim nearest them: eyelids do not keep their
//! shares from head to head, and laid whole they lost on the tune heads
//! (docs/dense-stage.md, session 13). A target rim that a scan's hole has joined has
//! false corners; laid along, it is no affine image of the prototype's rim
//! ([`misfit`]), and gets no pins.

use glam::{DMat3, DVec3};

/// A closed polyline (a boundary loop, in loop order) and its two corners.
#[derive(Debug, Clone)]
pub struct RimLoop {
    pub points: Vec<DVec3>,
    /// The ends of the loop's longest chord, as indices into `points`.
    pub corners: [usize; 2],
    /// The diagonal of the loop's bounding box.
    pub span: f64,
    min: DVec3,
    max: DVec3,
}

impl RimLoop {
    /// `None` for a loop of fewer than three points.
    pub fn new(points: Vec<DVec3>) -> Option<RimLoop> {
        if points.len() < 3 {
            return None;
        }
        let min = points.iter().fold(DVec3::INFINITY, |m, p| m.min(*p));
        let max = points.iter().fold(DVec3::NEG_INFINITY, |m, p| m.max(*p));
        Some(RimLoop {
            span: min.distance(max),
            corners: longest_chord(&points),
            points,
            min,
            max,
        })
    }

    /// The distance from `p` to the loop's bounding box (0 inside).
    pub fn box_distance(&self, p: DVec3) -> f64 {
        (p.clamp(self.min, self.max) - p).length()
    }

    /// The mean distance from `points` to the loop's nearest vertices.
    pub fn mean_distance(&self, points: &[DVec3]) -> f64 {
        let nearest = |p: &DVec3| {
            (self.points.iter())
                .map(|q| p.distance_squared(*q))
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        };
        points.iter().map(nearest).sum::<f64>() / points.len().max(1) as f64
    }
}

/// The ends of the longest chord among `points`: exact for the few hundred points of a
/// mouth or an eye; for longer loops (a cut, a neck), two farthest-point sweeps, which
/// find the ends of a long loop.
pub fn longest_chord(points: &[DVec3]) -> [usize; 2] {
    let farthest = |from: DVec3| {
        (points.iter().enumerate())
            .map(|(i, p)| (i, p.distance_squared(from)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(0, |(i, _)| i)
    };
    if points.len() > 400 {
        let a = farthest(points[0]);
        return [a, farthest(points[a])];
    }
    let mut best = ([0, 0], -1.0);
    for (i, p) in points.iter().enumerate() {
        for (j, q) in points.iter().enumerate().skip(i + 1) {
            let d = p.distance_squared(*q);
            if d > best.1 {
                best = ([i, j], d);
            }
        }
    }
    best.0
}

/// The indices from `from` to `to` along a loop of `n` points, both included, going
/// forwards (`step` 1) or backwards (`step` n − 1).
fn chain(n: usize, from: usize, to: usize, step: usize) -> Vec<usize> {
    let mut out = vec![from];
    let mut i = from;
    while i != to {
        i = (i + step) % n;
        out.push(i);
    }
    out
}

/// How far along its side each chain point lies, 0 at the first corner to 1 at the
/// last: its projection on the chord between them, never falling back (a running
/// maximum), so that a detour (a scan's hole run into the rim) counts for nothing.
fn fractions(points: &[DVec3], chain: &[usize]) -> Vec<f64> {
    let (a, b) = (points[chain[0]], points[chain[chain.len() - 1]]);
    let ab = b - a;
    let length2 = ab.length_squared();
    if length2 <= 0.0 {
        let n = (chain.len() - 1).max(1) as f64;
        return (0..chain.len()).map(|k| k as f64 / n).collect();
    }
    let mut top = 0.0f64;
    (chain.iter())
        .map(|&i| {
            top = top.max(((points[i] - a).dot(ab) / length2).clamp(0.0, 1.0));
            top
        })
        .collect()
}

/// The point a fraction `t` of the way along `chain` (with its `fractions`).
fn at_fraction(points: &[DVec3], chain: &[usize], fractions: &[f64], t: f64) -> DVec3 {
    let k = fractions
        .partition_point(|&f| f < t)
        .clamp(1, chain.len() - 1);
    let (f0, f1) = (fractions[k - 1], fractions[k]);
    let u = if f1 > f0 {
        ((t - f0) / (f1 - f0)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    points[chain[k - 1]].lerp(points[chain[k]], u)
}

/// Where each point of a template rim (`template`, as it lies now, in loop order, with
/// its `corners`) belongs on `target`: the same fraction of the way along the matching
/// side, corner to corner, as along its side in the `rest` shape. The template's corners
/// take the target's nearer ones, and its two sides the pair of target sides that lies
/// nearer, so the loops' winding need not agree.
pub fn lay_along(
    template: &[DVec3],
    rest: &[DVec3],
    corners: [usize; 2],
    target: &RimLoop,
) -> Vec<DVec3> {
    let (n, m) = (template.len(), target.points.len());
    let q = &target.points;
    let [c0, c1] = corners;
    let [d0, d1] = target.corners;
    let straight = template[c0].distance(q[d0]) + template[c1].distance(q[d1]);
    let crossed = template[c0].distance(q[d1]) + template[c1].distance(q[d0]);
    let (e0, e1) = if straight <= crossed {
        (d0, d1)
    } else {
        (d1, d0)
    };
    let sides = [chain(n, c0, c1, 1), chain(n, c0, c1, n - 1)];
    let target_sides = [chain(m, e0, e1, 1), chain(m, e0, e1, m - 1)];
    let side_fractions = sides.clone().map(|c| fractions(rest, &c));
    let target_fractions = target_sides.clone().map(|c| fractions(q, &c));
    let laid = |pairing: [usize; 2]| {
        let mut out = vec![DVec3::ZERO; n];
        let mut cost = 0.0;
        for (s, side) in sides.iter().enumerate() {
            let t = pairing[s];
            for (k, &i) in side.iter().enumerate() {
                let p = at_fraction(
                    q,
                    &target_sides[t],
                    &target_fractions[t],
                    side_fractions[s][k],
                );
                cost += p.distance(template[i]);
                out[i] = p;
            }
        }
        (out, cost)
    };
    let (a, cost_a) = laid([0, 1]);
    let (b, cost_b) = laid([1, 0]);
    if cost_a <= cost_b { a } else { b }
}

/// How far each point of `laid` (a rim laid along a target's, by [`lay_along`]) is
/// from the best affine image of its point in `rest` (the same rim as overlaid), as a
/// share of the laid rim's longest chord. A rim that stretches or shears (a smile, an
/// eye of another shape) is an affine image of the prototype's to within a few per
/// cent; one laid along a rim that a scan's hole has joined is not, and the points laid
/// along the hole's edge are the farthest (docs/dense-stage.md, session 13).
pub fn affine_residuals(rest: &[DVec3], laid: &[DVec3]) -> Vec<f64> {
    let n = rest.len().min(laid.len());
    if n < 4 {
        return vec![f64::INFINITY; n];
    }
    let mean = |p: &[DVec3]| p[..n].iter().sum::<DVec3>() / n as f64;
    let (rc, lc) = (mean(rest), mean(laid));
    // A = (Σ l rᵀ)(Σ r rᵀ)⁻¹ over the centred points; a rim lies nearly in a plane, so
    // the second sum is ridged by a millionth of its trace.
    let (mut rr, mut lr) = (DMat3::ZERO, DMat3::ZERO);
    for (r, l) in rest[..n].iter().zip(&laid[..n]) {
        let (r, l) = (*r - rc, *l - lc);
        rr += outer(r, r);
        lr += outer(l, r);
    }
    let ridge = 1e-6 * (rr.x_axis.x + rr.y_axis.y + rr.z_axis.z);
    let a = lr * (rr + DMat3::from_diagonal(DVec3::splat(ridge.max(1e-300)))).inverse();
    let [i, j] = longest_chord(&laid[..n]);
    let chord = laid[i].distance(laid[j]).max(1e-300);
    (rest[..n].iter().zip(&laid[..n]))
        .map(|(r, l)| (a * (*r - rc) - (*l - lc)).length() / chord)
        .collect()
}

/// The root mean square of [`affine_residuals`]: how far a laid rim is, as a whole, from
/// an affine image of the prototype's.
pub fn misfit(residuals: &[f64]) -> f64 {
    if residuals.is_empty() {
        return f64::INFINITY;
    }
    (residuals.iter().map(|r| r * r).sum::<f64>() / residuals.len() as f64).sqrt()
}

/// The 3 × 3 matrix a bᵀ.
fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::ellipse;

    #[test]
    fn a_rims_corners_are_the_ends_of_its_longest_chord() {
        // A mouth 3 wide, starting off its corners: the corners are at x = ±1.5.
        let smile = RimLoop::new(ellipse(64, 1.5, 0.4, 1.0)).unwrap();
        let [a, b] = smile.corners.map(|i| smile.points[i]);
        assert!((a.x.abs() - 1.5).abs() < 2e-3 && (b.x.abs() - 1.5).abs() < 2e-3);
        assert!(a.x * b.x < 0.0 && a.y.abs() < 0.03 && b.y.abs() < 0.03);
        // A far loop is far from its box; a point inside the box is 0 from it.
        assert_eq!(smile.box_distance(DVec3::ZERO), 0.0);
        assert!((smile.box_distance(DVec3::new(0.0, 0.0, 2.0)) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn a_rim_is_laid_corner_to_corner_along_a_wider_one() {
        // A mouth 2 wide, and a smile 3 wide with four times the points, starting
        // elsewhere and wound the other way: the corners go to the corners and the top
        // of each lip to the top of the other's.
        let template = ellipse(16, 1.0, 0.3, 0.0);
        let mut wider = ellipse(64, 1.5, 0.4, 1.0);
        wider.reverse();
        let target = RimLoop::new(wider).unwrap();
        let corners = longest_chord(&template);
        let laid = lay_along(&template, &template, corners, &target);
        let at = |x: f64, y: f64| DVec3::new(x, y, 0.0);
        // Point 0 is the right corner (1, 0), point 8 the left.
        assert!(laid[0].distance(at(1.5, 0.0)) < 0.02, "{:?}", laid[0]);
        assert!(laid[8].distance(at(-1.5, 0.0)) < 0.02, "{:?}", laid[8]);
        // Point 4 is the top of the upper lip, point 12 the bottom of the lower one:
        // half way along the chord, as the target's tops are.
        assert!(laid[4].distance(at(0.0, 0.4)) < 0.02, "{:?}", laid[4]);
        assert!(laid[12].distance(at(0.0, -0.4)) < 0.02, "{:?}", laid[12]);
        // Every laid point is on the target's loop, and each lip stays on its side.
        for (k, p) in laid.iter().enumerate() {
            let r = (p.x / 1.5).powi(2) + (p.y / 0.4).powi(2);
            assert!((r - 1.0).abs() < 0.02, "point {k} off the target: {p:?}");
            assert!(
                template[k].y * p.y >= -1e-9,
                "point {k} crossed lips: {p:?}"
            );
        }
        // The shares come from the rest shape: the same template bunched to one side
        // is laid as it was.
        let bunched: Vec<DVec3> = template.iter().map(|p| at(0.5 * p.x - 0.4, p.y)).collect();
        let again = lay_along(&bunched, &template, corners, &target);
        for (a, b) in again.iter().zip(&laid) {
            assert!(a.distance(*b) < 1e-12);
        }
    }

    #[test]
    fn a_stretched_rim_fits_an_affine_image_and_one_joined_to_a_hole_does_not() {
        let mouth = ellipse(16, 1.0, 0.3, 0.0);
        let corners = longest_chord(&mouth);
        // Stretched, sheared, moved and with a little noise: within 3%.
        let smile: Vec<DVec3> = ellipse(64, 1.0, 0.3, 0.5)
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let wobble = 0.004 * ((k * 7 % 5) as f64 - 2.0);
                DVec3::new(1.4 * p.x + 0.2 * p.y + 3.0, p.y + wobble, 0.1 * p.x)
            })
            .collect();
        let target = RimLoop::new(smile).unwrap();
        let laid = lay_along(&mouth, &mouth, corners, &target);
        let residuals = affine_residuals(&mouth, &laid);
        let m = misfit(&residuals);
        assert!(m < 0.01, "a stretched rim misfits by {m}");
        assert!(residuals.iter().all(|&r| r < 0.02), "{residuals:?}");
        // The same rim with a round hole joined at one corner (its radius 0.3 of the
        // rim's half-width: a hole of radius 4 mm at the corner of an eye 26 mm wide):
        // the longest chord runs to the hole's far side, and the rim laid along it is
        // no affine image of the mouth.
        let mut joined: Vec<DVec3> = ellipse(64, 1.0, 0.3, 0.0)
            .into_iter()
            .filter(|p| p.x < 0.9)
            .collect();
        let start = joined.iter().position(|p| p.y < 0.0).unwrap();
        let lobe = (0..24).map(|k| {
            let t = std::f64::consts::PI * (0.6 - 1.2 * k as f64 / 23.0);
            DVec3::new(1.0 + 0.3 * t.cos(), 0.3 * t.sin(), 0.0)
        });
        joined.splice(start..start, lobe);
        let target = RimLoop::new(joined).unwrap();
        let laid = lay_along(&mouth, &mouth, corners, &target);
        let residuals = affine_residuals(&mouth, &laid);
        let m = misfit(&residuals);
        assert!(m > 0.03, "a rim joined to a hole misfits by only {m}");
        // Some of its points are farther than 5% from the best affine image (which
        // spreads the corner's error over the rim).
        assert!(residuals.iter().any(|&r| r > 0.05), "{residuals:?}");
    }

    #[test]
    fn the_longest_chord_of_a_long_loop_ends_at_its_tips() {
        // 1000 points (the sweeps' branch): the tips of a 10-by-1 ellipse.
        let points = ellipse(1000, 5.0, 0.5, 0.3);
        let [a, b] = longest_chord(&points);
        assert!((points[a].x.abs() - 5.0).abs() < 1e-3 && (points[b].x.abs() - 5.0).abs() < 1e-3);
        assert!(points[a].x * points[b].x < 0.0);
    }
}
