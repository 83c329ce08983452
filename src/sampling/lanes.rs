//! The scatter of [`LANES`] surfaces that share one mesh, in lock-step: the candidates of
//! a population all have the prototype's triangles, so each triangle's indices are read
//! once for all of them, and every step of [`SampleGrid::scatter_into`] (the wedge cull,
//! the plane cut, the crossings with the sample heights) runs on the lanes side by side
//! with selects instead of branches. The scalar scatter's cost was branches that no
//! predictor can learn (which planes, which edges, how many heights) at about 20 ns a
//! step; here a step costs about the same for eight surfaces.
//!
//! Every lane computes exactly what the scalar scatter computes for its surface, in the
//! same order and with the same operations, so the samples are bit-identical (tested in
//! `tests/sampling.rs`). The lock-step loops are plain arrays that the compiler turns
//! into vector code; [`SampleGrid::scatter_lanes`] picks AVX-512 or AVX2 at run time
//! where the processor has it.

use std::f64::consts::{FRAC_PI_2, PI};

use super::MISSING;
use super::grid::{SampleGrid, WEDGE_MARGIN, triangle_planes};

/// Surfaces scattered together.
pub const LANES: usize = 8;

/// One value per lane.
pub type Lanes = [f64; LANES];

/// A vertex of [`LANES`] surfaces: its positions (x, y, z lanes).
pub type VertexLanes = [Lanes; 3];

/// Per-vertex buffers of [`SampleGrid::scatter_lanes`], kept between calls so an
/// evaluator allocates once: each vertex's position from the axis, its angle about it,
/// and the planes its wedge starts and ends at (the scalar scatter's per-vertex work),
/// flat (vertex × lane) so that each step is one long loop the compiler vectorises.
#[derive(Debug, Clone, Default)]
pub struct LaneScratch {
    dx: Vec<f64>,
    dz: Vec<f64>,
    theta: Vec<f64>,
    start: Vec<u32>,
    end: Vec<u32>,
}

impl SampleGrid {
    /// [`SampleGrid::scatter_into`] of [`LANES`] surfaces with the vertex positions
    /// `vertices` (lane l of each is surface l) and the same `triangles`, into `out`
    /// (#planes × #heights, each sample's lanes together; reset first).
    pub fn scatter_lanes(
        &self,
        vertices: &[VertexLanes],
        triangles: &[[u32; 3]],
        out: &mut [Lanes],
        scratch: &mut LaneScratch,
    ) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the processor has AVX-512F (checked just above).
                return unsafe { self.scatter_lanes_avx512(vertices, triangles, out, scratch) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the processor has AVX2 (checked just above).
                return unsafe { self.scatter_lanes_avx2(vertices, triangles, out, scratch) };
            }
        }
        self.scatter_lanes_body(vertices, triangles, out, scratch)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn scatter_lanes_avx512(
        &self,
        vertices: &[VertexLanes],
        triangles: &[[u32; 3]],
        out: &mut [Lanes],
        scratch: &mut LaneScratch,
    ) {
        self.scatter_lanes_body(vertices, triangles, out, scratch)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn scatter_lanes_avx2(
        &self,
        vertices: &[VertexLanes],
        triangles: &[[u32; 3]],
        out: &mut [Lanes],
        scratch: &mut LaneScratch,
    ) {
        self.scatter_lanes_body(vertices, triangles, out, scratch)
    }

    /// The lock-step scatter; inlined into each of the target-feature versions above.
    #[inline(always)]
    fn scatter_lanes_body(
        &self,
        vertices: &[VertexLanes],
        triangles: &[[u32; 3]],
        out: &mut [Lanes],
        scratch: &mut LaneScratch,
    ) {
        assert_eq!(out.len(), self.len(), "one output slot per sample");
        out.fill([MISSING; LANES]);
        let (y_lo, y_hi) = match (self.heights.first(), self.heights.last()) {
            (Some(a), Some(b)) => (*a, *b),
            _ => return,
        };
        let planes = self.angles.len() as u32;
        let n = self.heights.len();
        self.wedges_lanes(vertices, scratch);
        let (theta, _) = scratch.theta.as_chunks::<LANES>();
        let (starts, _) = scratch.start.as_chunks::<LANES>();
        let (ends, _) = scratch.end.as_chunks::<LANES>();
        for t in triangles {
            let [a, b, c] = t.map(|v| v as usize);
            let (ta, tb, tc) = (&theta[a], &theta[b], &theta[c]);
            let tri = [&vertices[a], &vertices[b], &vertices[c]];
            // Each lane's plane range, as the scalar scatter finds it (empty where the
            // triangle is outside the band of heights); then the range of all lanes.
            let mut start = [u32::MAX; LANES];
            let mut end = [0u32; LANES];
            for l in 0..LANES {
                let (s, e) = if self.ascending {
                    let lo = min2(min2(ta[l], tb[l]), tc[l]);
                    let hi = max2(max2(ta[l], tb[l]), tc[l]);
                    if hi - lo > PI {
                        // Round the back or about the axis: rare, done apart.
                        triangle_planes(
                            [ta[l], tb[l], tc[l]],
                            [starts[a][l], starts[b][l], starts[c][l]],
                            [ends[a][l], ends[b][l], ends[c][l]],
                            planes,
                        )
                    } else {
                        (
                            starts[a][l].min(starts[b][l]).min(starts[c][l]),
                            ends[a][l].max(ends[b][l]).max(ends[c][l]),
                        )
                    }
                } else {
                    (0, planes)
                };
                let ys = [tri[0][1][l], tri[1][1][l], tri[2][1][l]];
                let ymin = min2(min2(ys[0], ys[1]), ys[2]);
                let ymax = max2(max2(ys[0], ys[1]), ys[2]);
                let inside = !(ymax < y_lo || ymin > y_hi) && s < e;
                start[l] = if inside { s } else { u32::MAX };
                end[l] = if inside { e } else { 0 };
            }
            let first = start.iter().copied().min().unwrap_or(u32::MAX);
            let last = end.iter().copied().max().unwrap_or(0);
            for i in first..last {
                self.cut_and_add_lanes(i as usize, tri, *t, &start, &end, n, out);
            }
        }
    }

    /// Each vertex's angle about the axis on each lane and its wedge's planes, as
    /// [`SampleGrid::scatter_into`] finds them, into `scratch`.
    #[inline(always)]
    fn wedges_lanes(&self, vertices: &[VertexLanes], scratch: &mut LaneScratch) {
        let len = vertices.len() * LANES;
        for buf in [&mut scratch.dx, &mut scratch.dz, &mut scratch.theta] {
            buf.resize(len, 0.0);
        }
        scratch.start.resize(len, 0);
        scratch.end.resize(len, self.angles.len() as u32);
        let (dx, _) = scratch.dx.as_chunks_mut::<LANES>();
        let (dz, _) = scratch.dz.as_chunks_mut::<LANES>();
        for ((v, dx), dz) in vertices.iter().zip(dx).zip(dz) {
            for l in 0..LANES {
                dx[l] = v[0][l] - self.axis_x;
                dz[l] = v[2][l] - self.axis_z;
            }
        }
        for ((t, &x), &z) in scratch.theta.iter_mut().zip(&scratch.dx).zip(&scratch.dz) {
            *t = fast_atan2_branchless(x, z);
        }
        if self.ascending {
            self.count_below::<false>(&scratch.theta, -WEDGE_MARGIN, &mut scratch.start);
            self.count_below::<true>(&scratch.theta, WEDGE_MARGIN, &mut scratch.end);
        }
    }

    /// How many planes' angles are below each `x + offset` (`INCLUSIVE`: at or
    /// below), as [`SampleGrid::wedge`] counts them. On evenly spaced planes the count
    /// is arithmetic, `x`'s position in units of the spacing (no reads of the angles,
    /// which as gathers cost more than the rest of the per-vertex work): it can differ
    /// from the search's only for an `x` within rounding of a plane, and `x` is a
    /// vertex's angle widened by [`WEDGE_MARGIN`], five times the angle's own error, so
    /// such a plane meets nothing in front of the axis and the samples are the same.
    #[inline(always)]
    fn count_below<const INCLUSIVE: bool>(&self, xs: &[f64], offset: f64, out: &mut [u32]) {
        let n = self.angles.len();
        if !self.even {
            for (k, &x) in out.iter_mut().zip(xs) {
                let x = x + offset;
                let count = if INCLUSIVE {
                    self.angles.partition_point(|&a| a <= x)
                } else {
                    self.angles.partition_point(|&a| a < x)
                };
                *k = count as u32;
            }
            return;
        }
        let (a0, per, top) = (self.angles[0], self.per_spacing, n as f64);
        for (k, &x) in out.iter_mut().zip(xs) {
            // Planes i with a0 + i·s < x: i < g; with a0 + i·s ≤ x: i ≤ g.
            let g = (x + offset - a0) * per;
            let count = if INCLUSIVE { g.floor() + 1.0 } else { g.ceil() };
            *k = count.clamp(0.0, top) as u32;
        }
    }

    /// Plane `i` against one triangle on every lane whose range holds it: the cut
    /// ([`SampleGrid::cut`]) and its crossings with the heights
    /// ([`SampleGrid::add_segment`]), lane by lane the same arithmetic.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn cut_and_add_lanes(
        &self,
        i: usize,
        tri: [&VertexLanes; 3],
        ids: [u32; 3],
        start: &[u32; LANES],
        end: &[u32; LANES],
        n: usize,
        out: &mut [Lanes],
    ) {
        let (s, c) = self.sin_cos[i];
        let mut f = [[0.0; LANES]; 3];
        for (k, p) in tri.iter().enumerate() {
            for l in 0..LANES {
                f[k][l] = (p[0][l] - self.axis_x) * c - (p[2][l] - self.axis_z) * s;
            }
        }
        // Which edges cross, and each edge's crossing from its lower-indexed vertex.
        let mut cuts = [false; LANES];
        let mut crosses = [[false; LANES]; 3];
        let mut point = [[[0.0; LANES]; 3]; 3];
        for e in 0..3 {
            let (a, b) = (e, (e + 1) % 3);
            let (a, b) = if ids[a] < ids[b] { (a, b) } else { (b, a) };
            for l in 0..LANES {
                let (pa, pb) = (f[a][l] >= 0.0, f[b][l] >= 0.0);
                crosses[e][l] = pa != pb;
                let t = f[a][l] / (f[a][l] - f[b][l]);
                for k in 0..3 {
                    point[e][k][l] = tri[a][k][l] + t * (tri[b][k][l] - tri[a][k][l]);
                }
            }
        }
        let iu = i as u32;
        for l in 0..LANES {
            cuts[l] = (crosses[0][l] || crosses[1][l]) && start[l] <= iu && iu < end[l];
        }
        if !cuts.iter().any(|&x| x) {
            return;
        }
        // The segment's ends: the first and second crossing edge, in edge order.
        let mut q0 = [[0.0; LANES]; 3];
        let mut q1 = [[0.0; LANES]; 3];
        for l in 0..LANES {
            let (e0, e1) = if crosses[0][l] {
                (0, if crosses[1][l] { 1 } else { 2 })
            } else {
                (1, 2)
            };
            for k in 0..3 {
                q0[k][l] = select3(e0, point[0][k][l], point[1][k][l], point[2][k][l]);
                q1[k][l] = select3(e1, point[0][k][l], point[1][k][l], point[2][k][l]);
            }
        }
        // The crossings with the heights, over the union of the lanes' height ranges.
        let d = self.direction(i);
        let radius = |x: f64, z: f64| (x - self.axis_x) * d.x + (z - self.axis_z) * d.z;
        // One range for all lanes, from the lowest low end to the highest high end of
        // the cutting lanes: only a cull, the test on each height decides.
        let mut lo = [0.0; LANES];
        let mut hi = [0.0; LANES];
        let mut lowest = [f64::INFINITY; LANES];
        let mut highest = [f64::NEG_INFINITY; LANES];
        for l in 0..LANES {
            lo[l] = min2(q0[1][l], q1[1][l]);
            hi[l] = max2(q0[1][l], q1[1][l]);
            lowest[l] = if cuts[l] { lo[l] } else { f64::INFINITY };
            highest[l] = if cuts[l] { hi[l] } else { f64::NEG_INFINITY };
        }
        let lowest = lowest.into_iter().fold(f64::INFINITY, min2);
        let highest = highest.into_iter().fold(f64::NEG_INFINITY, max2);
        let heights = self.heights_within(lowest, highest);
        for j in heights {
            let y = self.heights[j];
            let slot = &mut out[i * n + j];
            for l in 0..LANES {
                let flat = max2(radius(q0[0][l], q0[2][l]), radius(q1[0][l], q1[2][l]));
                let t = (y - q0[1][l]) / (q1[1][l] - q0[1][l]);
                let along = radius(
                    q0[0][l] + t * (q1[0][l] - q0[0][l]),
                    q0[2][l] + t * (q1[2][l] - q0[2][l]),
                );
                let r = if hi[l] == lo[l] { flat } else { along };
                let keep = cuts[l] && y >= lo[l] && y <= hi[l] && r > 0.0 && r > slot[l];
                slot[l] = if keep { r } else { slot[l] };
            }
        }
    }
}

/// E of each lane's samples (`morphed`, each sample's lanes together) against the
/// target's: [`super::sample_error`] term by term, summed in the same order.
pub fn sample_error_lanes(target: &[f64], morphed: &[Lanes], penalty: f64) -> Lanes {
    let mut e = [0.0; LANES];
    for (&t, m) in target.iter().zip(morphed) {
        for l in 0..LANES {
            let term = match (t > MISSING, m[l] > MISSING) {
                (true, true) => (m[l] - t) * (m[l] - t),
                (false, false) => 0.0,
                _ => penalty,
            };
            e[l] += term;
        }
    }
    e
}

/// `a.min(b)` for numbers (the same value but for the sign of a zero, which no test
/// here tells apart), as a compare and a select that vectorise.
#[inline(always)]
fn min2(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// `a.max(b)` for numbers, as [`min2`].
#[inline(always)]
fn max2(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

#[inline(always)]
fn select3(k: usize, a: f64, b: f64, c: f64) -> f64 {
    if k == 0 {
        a
    } else if k == 1 {
        b
    } else {
        c
    }
}

/// [`super::fast_atan2`] with its branches as selects, so a loop over lanes vectorises;
/// the same operations, so the same bits.
#[inline(always)]
fn fast_atan2_branchless(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    let t = num / den;
    let t2 = t * t;
    let mut a = t
        * (0.999_866_0
            + t2 * (-0.330_299_5 + t2 * (0.180_141_0 + t2 * (-0.085_133_0 + t2 * 0.020_835_1))));
    a = if swap { FRAC_PI_2 - a } else { a };
    a = if x < 0.0 { PI - a } else { a };
    a = if y < 0.0 { -a } else { a };
    if den == 0.0 { 0.0 } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::grid::fast_atan2;

    #[test]
    fn the_branchless_atan2_is_the_branchy_one_to_the_bit() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        let specials = [0.0, -0.0, 1.0, -1.0, 1e-300];
        for _ in 0..100_000 {
            let (y, x) = (next(), next());
            assert_eq!(
                fast_atan2(y, x).to_bits(),
                fast_atan2_branchless(y, x).to_bits()
            );
        }
        for y in specials {
            for x in specials {
                assert_eq!(
                    fast_atan2(y, x).to_bits(),
                    fast_atan2_branchless(y, x).to_bits(),
                    "({y}, {x})"
                );
            }
        }
    }
}
