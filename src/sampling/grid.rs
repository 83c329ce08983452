//! A grid of samples: half-planes through a vertical line, each at an angle α from the
//! YOZ plane, and sample heights. The sample at (plane i, height j) is the outermost
//! crossing of the horizontal ray from the line, at that height, in the half-plane's
//! direction d_i = (sin α_i, 0, cos α_i): because both faces are sampled on the same
//! rays, the distance between two samples is the difference of their radii (Noh and
//! Neumann's cylindrical projection).
//!
//! [`SampleGrid::scatter`] is the per-triangle algorithm of the GPU path: every triangle
//! a plane cuts adds the crossings of its cut segment with the sample heights, keeping
//! the largest radius per sample. Only the planes inside the triangle's angular wedge
//! are tried ([`SampleGrid::planes_meeting`]), one or two of the 36 on a head.

use super::lanes::GridF32;
use glam::DVec3;

/// Radius stored for a sample with no crossing: radii of real crossings are > 0.
pub const MISSING: f64 = 0.0;

/// Half-planes through the vertical line at (`axis_x`, ·, `axis_z`), and heights.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleGrid {
    pub axis_x: f64,
    pub axis_z: f64,
    /// Angle of each half-plane from +Z towards +X, radians.
    pub angles: Vec<f64>,
    /// Sample heights, ascending and evenly spaced.
    pub heights: Vec<f64>,
    /// (sin, cos) of each angle.
    pub(super) sin_cos: Vec<(f64, f64)>,
    /// Whether `angles` ascend, so the planes a triangle can meet form one index range.
    pub(super) ascending: bool,
    /// (#planes − 1) / (last angle − first): one over the mean spacing.
    pub(super) per_spacing: f64,
    /// Whether the angles ascend evenly (each within 1e-9 spacings of its place), so
    /// the planes below an angle can be counted by arithmetic.
    pub(super) even: bool,
    /// The axis, the planes' (sin, cos) and the heights in f32, for the lock-step
    /// scatter.
    pub(super) f32: GridF32,
}

impl SampleGrid {
    /// A grid of half-planes at `angles` (radians from +Z towards +X) through the
    /// vertical line at (`axis_x`, `axis_z`), sampled at evenly spaced `heights`.
    pub fn new(axis_x: f64, axis_z: f64, angles: Vec<f64>, heights: Vec<f64>) -> SampleGrid {
        let sin_cos: Vec<(f64, f64)> = angles.iter().map(|a| a.sin_cos()).collect();
        let ascending = angles.windows(2).all(|w| w[0] < w[1]);
        let per_spacing = match (angles.first(), angles.last()) {
            (Some(a), Some(b)) if ascending && angles.len() > 1 => {
                (angles.len() - 1) as f64 / (b - a)
            }
            _ => 0.0,
        };
        let even = per_spacing > 0.0
            && angles
                .iter()
                .enumerate()
                .all(|(i, a)| ((a - angles[0]) * per_spacing - i as f64).abs() < 1e-9);
        let f32 = GridF32::new((axis_x, axis_z), &sin_cos, &heights);
        SampleGrid {
            axis_x,
            axis_z,
            f32,
            even,
            angles,
            heights,
            sin_cos,
            ascending,
            per_spacing,
        }
    }

    /// #planes × #heights.
    pub fn len(&self) -> usize {
        self.angles.len() * self.heights.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Direction of half-plane `i`.
    pub fn direction(&self, i: usize) -> DVec3 {
        let (s, c) = self.sin_cos[i];
        DVec3::new(s, 0.0, c)
    }

    /// How many planes' angles are below `x` (`angles.partition_point(|a| a < x)`).
    /// The grid's planes are evenly spaced, so the count is guessed from the spacing
    /// and corrected against the angles themselves: exact for any ascending angles,
    /// and a binary search's unpredictable branches cost a fifth of the scatter.
    #[inline(always)]
    fn planes_below(&self, x: f64) -> usize {
        let n = self.angles.len();
        if !self.ascending || n < 2 {
            return self.angles.partition_point(|&a| a < x);
        }
        let guess = (x - self.angles[0]) * self.per_spacing;
        let mut k = if guess <= 0.0 {
            0
        } else {
            (guess as usize).saturating_add(1).min(n)
        };
        while k > 0 && self.angles[k - 1] >= x {
            k -= 1;
        }
        while k < n && self.angles[k] < x {
            k += 1;
        }
        k
    }

    /// Signed distance of `p` from the full plane `i` (normal d_i × Y).
    #[inline(always)]
    fn side(&self, i: usize, p: DVec3) -> f64 {
        let (s, c) = self.sin_cos[i];
        (p.x - self.axis_x) * c - (p.z - self.axis_z) * s
    }

    /// Adds the crossings of segment q0–q1 (lying in plane `i`) with the sample heights
    /// to `out` (row i), keeping the outermost radius.
    #[inline(always)]
    pub fn add_segment(&self, i: usize, q0: DVec3, q1: DVec3, out: &mut [f64]) {
        let n = self.heights.len();
        if n == 0 {
            return;
        }
        let (lo, hi) = (q0.y.min(q1.y), q0.y.max(q1.y));
        let d = self.direction(i);
        let radius = |q: DVec3| (q.x - self.axis_x) * d.x + (q.z - self.axis_z) * d.z;
        for j in self.heights_within(lo, hi) {
            let y = self.heights[j];
            if y < lo || y > hi {
                continue;
            }
            let r = if hi == lo {
                radius(q0).max(radius(q1))
            } else {
                let t = (y - q0.y) / (q1.y - q0.y);
                radius(q0 + t * (q1 - q0))
            };
            let slot = &mut out[i * n + j];
            if r > 0.0 && r > *slot {
                *slot = r;
            }
        }
    }

    /// Indices of the sample heights that may lie in [lo, hi], one more each way than
    /// the arithmetic says: the callers' test on the height itself decides, so two
    /// segments sharing an end cannot both miss a height at it by rounding.
    #[inline(always)]
    pub(super) fn heights_within(&self, lo: f64, hi: f64) -> std::ops::Range<usize> {
        let n = self.heights.len();
        let y0 = self.heights[0];
        let dy = if n > 1 { self.heights[1] - y0 } else { 1.0 };
        // Integer floor and ceiling: f64::floor is a libm call on a baseline x86-64
        // build, and this runs for every cut of every candidate.
        let (a, b) = ((lo - y0) / dy, (hi - y0) / dy);
        let ceil = {
            let c = a as i64;
            if (c as f64) < a { c + 1 } else { c }
        };
        let floor = {
            let f = b as i64;
            if (f as f64) > b { f - 1 } else { f }
        };
        let j_lo = ceil.max(1) as usize - 1;
        let j_hi = floor + 1;
        if j_hi < 0 {
            return 0..0;
        }
        j_lo..((j_hi as usize).min(n - 1) + 1)
    }

    /// How much work [`SampleGrid::scatter`] does on a surface, counted the way it
    /// runs: what `bench` builds its flop floor from.
    pub fn scatter_work(&self, positions: &[DVec3], triangles: &[[u32; 3]]) -> ScatterWork {
        let mut w = ScatterWork::default();
        let (Some(&y_lo), Some(&y_hi)) = (self.heights.first(), self.heights.last()) else {
            return w;
        };
        for t in triangles {
            let tri = t.map(|v| positions[v as usize]);
            let ymin = tri[0].y.min(tri[1].y).min(tri[2].y);
            let ymax = tri[0].y.max(tri[1].y).max(tri[2].y);
            if ymax < y_lo || ymin > y_hi {
                continue;
            }
            w.triangles_in_band += 1;
            for i in self.planes_meeting(tri) {
                w.plane_tests += 1;
                if let Some((q0, q1)) = self.cut(i, tri, *t) {
                    w.cuts += 1;
                    let (lo, hi) = (q0.y.min(q1.y), q0.y.max(q1.y));
                    w.crossings += self
                        .heights_within(lo, hi)
                        .filter(|&j| (lo..=hi).contains(&self.heights[j]))
                        .count() as u64;
                }
            }
        }
        w
    }

    /// The segment where plane `i` cuts triangle (a, b, c) with vertex indices `ids`,
    /// if it does. Corners on the plane count as on its positive side, so a cut is
    /// found exactly once. Each edge's crossing is computed from its lower-indexed
    /// vertex, so the two triangles of an edge give bit-identical points and the cut
    /// curve has no cracks, in f64 here and in f32 on the GPU.
    #[inline(always)]
    pub fn cut(&self, i: usize, tri: [DVec3; 3], ids: [u32; 3]) -> Option<(DVec3, DVec3)> {
        let f = tri.map(|p| self.side(i, p));
        let pos = f.map(|v| v >= 0.0);
        if pos[0] == pos[1] && pos[1] == pos[2] {
            return None;
        }
        let mut ends = [DVec3::ZERO; 2];
        let mut k = 0;
        for e in 0..3 {
            let (a, b) = (e, (e + 1) % 3);
            if pos[a] != pos[b] {
                let (a, b) = if ids[a] < ids[b] { (a, b) } else { (b, a) };
                let t = f[a] / (f[a] - f[b]);
                ends[k] = tri[a] + t * (tri[b] - tri[a]);
                k += 1;
            }
        }
        Some((ends[0], ends[1]))
    }

    /// The planes whose front half can meet triangle `tri`: those with an angle inside
    /// the wedge from the axis that holds the triangle ([`triangle_planes`]). Only a
    /// cull: [`SampleGrid::cut`] still decides.
    pub fn planes_meeting(&self, tri: [DVec3; 3]) -> std::ops::Range<usize> {
        if !self.ascending {
            return 0..self.angles.len();
        }
        let theta = tri.map(|p| fast_atan2(p.x - self.axis_x, p.z - self.axis_z));
        let wedges = theta.map(|t| self.wedge(t, t));
        let (start, end) = triangle_planes(
            theta,
            wedges.clone().map(|w| w.start as u32),
            wedges.map(|w| w.end as u32),
            self.angles.len() as u32,
        );
        start as usize..end as usize
    }

    /// The planes (ascending angles) with an angle in [lo, hi] widened by the wedge
    /// margin: the first is counted by [`SampleGrid::planes_below`], the last found by
    /// a short scan from it (a wedge holds a plane or two, not a second search's worth).
    #[inline(always)]
    pub(super) fn wedge(&self, lo: f64, hi: f64) -> std::ops::Range<usize> {
        let start = self.planes_below(lo - WEDGE_MARGIN);
        let end = start
            + self.angles[start..]
                .iter()
                .take_while(|&&a| a <= hi + WEDGE_MARGIN)
                .count();
        start..end
    }

    /// Samples of the surface (`positions`, `triangles`) by the per-triangle scatter:
    /// #planes × #heights radii, [`MISSING`] where a ray meets no surface in front of
    /// the line.
    pub fn scatter(&self, positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<f64> {
        let mut out = vec![MISSING; self.len()];
        self.scatter_into(
            positions,
            triangles,
            &mut out,
            &mut ScatterScratch::default(),
        );
        out
    }

    /// [`SampleGrid::scatter`] into a caller's buffer (reset first), with `scratch`
    /// for the per-vertex angles (kept between calls, so an evaluator allocates once).
    ///
    /// Each vertex's angle about the axis, and the planes just below and above it, are
    /// found once (a vertex sits in about six triangles), and a triangle's planes are
    /// the range between its corners' (the searches are monotone, so this is exactly
    /// [`SampleGrid::planes_meeting`]).
    pub fn scatter_into(
        &self,
        positions: &[DVec3],
        triangles: &[[u32; 3]],
        out: &mut [f64],
        scratch: &mut ScatterScratch,
    ) {
        out.fill(MISSING);
        let (y_lo, y_hi) = match (self.heights.first(), self.heights.last()) {
            (Some(a), Some(b)) => (*a, *b),
            _ => return,
        };
        let planes = self.angles.len();
        scratch.wedges.clear();
        scratch.wedges.extend(positions.iter().map(|p| {
            let theta = fast_atan2(p.x - self.axis_x, p.z - self.axis_z);
            let w = self.wedge(theta, theta);
            (theta, w.start as u32, w.end as u32)
        }));
        let wedges = &scratch.wedges;
        for t in triangles {
            let [a, b, c] = t.map(|v| v as usize);
            // The planes first: most triangles lie between two planes and are done
            // without reading their corners.
            let range = if self.ascending {
                let w = [wedges[a], wedges[b], wedges[c]];
                let (start, end) = triangle_planes(
                    w.map(|w| w.0),
                    w.map(|w| w.1),
                    w.map(|w| w.2),
                    planes as u32,
                );
                start as usize..end as usize
            } else {
                0..planes
            };
            if range.is_empty() {
                continue;
            }
            let tri = [positions[a], positions[b], positions[c]];
            let ymin = tri[0].y.min(tri[1].y).min(tri[2].y);
            let ymax = tri[0].y.max(tri[1].y).max(tri[2].y);
            if ymax < y_lo || ymin > y_hi {
                continue;
            }
            for i in range {
                if let Some((q0, q1)) = self.cut(i, tri, *t) {
                    self.add_segment(i, q0, q1, out);
                }
            }
        }
    }
}

/// The planes (a range of indices into ascending angles) whose front halves can meet a
/// triangle whose corners have angles `theta` about the axis, each corner's wedge
/// being planes `start..end` ([`SampleGrid::wedge`] of its angle).
///
/// When the corners' angles span at most π the wedge between them is convex and
/// holds the whole triangle, so a plane outside it can only cut the triangle behind
/// the axis (r < 0, never kept): the planes from the lowest start to the highest end.
/// A wider span either wraps round the back (θ = ±π: one gap between the sorted
/// angles is over π, and the corners lie in the convex wedge through the back
/// across the other two gaps) or surrounds the axis (every gap under π: every plane).
/// Through the back, the wedge holds the planes at or below its low end and those at
/// or above its high end; on a head's front-facing planes both sets are empty, so the
/// triangles along the back seam, which used to try every plane, try none.
#[inline(always)]
pub(super) fn triangle_planes(
    theta: [f64; 3],
    start: [u32; 3],
    end: [u32; 3],
    planes: u32,
) -> (u32, u32) {
    let lo = theta[0].min(theta[1]).min(theta[2]);
    let hi = theta[0].max(theta[1]).max(theta[2]);
    if hi - lo <= std::f64::consts::PI {
        return (
            start[0].min(start[1]).min(start[2]),
            end[0].max(end[1]).max(end[2]),
        );
    }
    // Wedge bounds are monotone in the angle, so the corner with the middle angle
    // has the middle start and end.
    let mid = median3(theta);
    let (low_end, high_start) = if mid - lo > std::f64::consts::PI {
        // The lowest corner alone below the gap: the wedge runs from the middle
        // corner up through the back to the lowest.
        (end.into_iter().min().unwrap_or(0), median3(start))
    } else if hi - mid > std::f64::consts::PI {
        (median3(end), start.into_iter().max().unwrap_or(planes))
    } else {
        return (0, planes);
    };
    match (low_end == 0, high_start >= planes) {
        (true, true) => (0, 0),
        (true, false) => (high_start, planes),
        (false, true) => (0, low_end),
        (false, false) => (0, planes),
    }
}

/// The middle of three values.
#[inline(always)]
fn median3<T: PartialOrd + Copy>(v: [T; 3]) -> T {
    let [a, b, c] = v;
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    if c < lo {
        lo
    } else if c > hi {
        hi
    } else {
        c
    }
}

/// A vertex's angle about the axis and the planes its wedge test starts and ends at.
/// Kept by the caller of [`SampleGrid::scatter_into`] between calls.
#[derive(Debug, Clone, Default)]
pub struct ScatterScratch {
    wedges: Vec<(f64, u32, u32)>,
}

/// The margin of the wedge test: far above the error of [`fast_atan2`], far below any
/// plane spacing.
pub(super) const WEDGE_MARGIN: f64 = 1e-4;

/// Counts of the scatter's steps on one surface.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ScatterWork {
    /// Triangles inside the band of sample heights (the others are skipped at once).
    pub triangles_in_band: u64,
    /// (triangle, plane) pairs tested by the side test.
    pub plane_tests: u64,
    /// Pairs where the plane cuts the triangle.
    pub cuts: u64,
    /// Sample heights crossed by the cut segments.
    pub crossings: u64,
}

/// atan2(y, x) within 2e-5 rad (Abramowitz and Stegun 4.4.49 on [0, 1], folded to the
/// full circle): the scatter's cull calls it three times per triangle, where libm's
/// exact atan2 cost as much as the rest of the scatter.
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ay <= ax { (ay, ax) } else { (ax, ay) };
    if den == 0.0 {
        return 0.0;
    }
    let t = num / den;
    let t2 = t * t;
    let mut a = t
        * (0.999_866_0
            + t2 * (-0.330_299_5 + t2 * (0.180_141_0 + t2 * (-0.085_133_0 + t2 * 0.020_835_1))));
    if ay > ax {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 { -a } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_planes_below_an_angle_are_counted_as_a_search_counts_them() {
        // The guess from the mean spacing, corrected, must be the binary search's count
        // for evenly spaced planes, for uneven ones, and at and beyond the ends.
        let even: Vec<f64> = (0..36).map(|i| -1.5 + 3.0 * i as f64 / 35.0).collect();
        let uneven: Vec<f64> = (0..20).map(|i| -1.0 + 0.01 * (i * i) as f64).collect();
        for angles in [even, uneven, vec![0.3], vec![]] {
            let grid = SampleGrid::new(0.0, 0.0, angles.clone(), vec![0.0, 1.0]);
            let mut xs: Vec<f64> = (0..2000).map(|i| -4.0 + 8.0 * i as f64 / 1999.0).collect();
            xs.extend(angles.iter().copied());
            xs.extend(angles.iter().map(|a| a + 1e-15));
            for x in xs {
                assert_eq!(
                    grid.planes_below(x),
                    angles.partition_point(|&a| a < x),
                    "x = {x}, {} planes",
                    angles.len()
                );
            }
        }
    }

    #[test]
    fn fast_atan2_is_within_its_stated_error_all_round() {
        let mut worst: f64 = 0.0;
        for i in 0..100_000 {
            let a = -std::f64::consts::PI + 2.0 * std::f64::consts::PI * i as f64 / 100_000.0;
            for r in [1e-3, 1.0, 37.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                worst = worst.max((fast_atan2(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < 2e-5, "worst error {worst}");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }
}
