//! The scatter of [`LANES`] surfaces that share one mesh, in lock-step: the candidates of
//! a population all have the prototype's triangles, so each triangle's indices are read
//! once for all of them, and every step of [`SampleGrid::scatter_into`] (the wedge cull,
//! the plane cut, the crossings with the sample heights) runs on the lanes side by side
//! with selects instead of branches. The scalar scatter's cost was branches that no
//! predictor can learn (which planes, which edges, how many heights) at about 20 ns a
//! step; here a step costs about the same for sixteen surfaces.
//!
//! Every lane computes what the scalar scatter computes for its surface, in f32 (twice
//! the lanes per register): the samples agree with the f64 scalar scatter's to f32's
//! precision, and E with the f64 reference within 1e-4 relative (both tested). The
//! portable loops are plain arrays the compiler turns into vector code (compiled for
//! AVX2 where the processor has it); where it has AVX-512, the plane work runs as
//! intrinsics that give the portable version's samples to the bit (tested).

use std::f32::consts::{FRAC_PI_2, PI};

use super::MISSING;
use super::grid::{SampleGrid, WEDGE_MARGIN, triangle_planes};

/// Surfaces scattered together.
pub const LANES: usize = 16;

/// One value per lane.
pub type Lanes = [f32; LANES];

/// A vertex of [`LANES`] surfaces: its positions (x, y, z lanes).
pub type VertexLanes = [Lanes; 3];

/// Per-vertex buffers of [`SampleGrid::scatter_lanes`], kept between calls so an
/// evaluator allocates once: each vertex's position from the axis, its angle about it,
/// and the planes its wedge starts and ends at (the scalar scatter's per-vertex work),
/// flat (vertex × lane) so that each step is one long loop the compiler vectorises.
#[derive(Debug, Clone, Default)]
pub struct LaneScratch {
    dx: Vec<f32>,
    dz: Vec<f32>,
    theta: Vec<f32>,
    start: Vec<u32>,
    end: Vec<u32>,
}

/// One call of [`SampleGrid::scatter_lanes`], passed whole to its processor-specific
/// versions.
struct Job<'a> {
    vertices: &'a [VertexLanes],
    triangles: &'a [[u32; 3]],
    out: &'a mut [Lanes],
    scratch: &'a mut LaneScratch,
}

/// One plane against one triangle on all lanes: the plane, the triangle's corners and
/// vertex indices, and each lane's range of planes (empty where the lane skips it).
#[derive(Clone, Copy)]
struct PlaneCut<'a> {
    g: &'a GridF32,
    i: usize,
    tri: [&'a VertexLanes; 3],
    ids: [u32; 3],
    start: &'a [u32; LANES],
    end: &'a [u32; LANES],
}

/// The grid's constants in f32, as the lock-step scatter reads them; made with the
/// grid.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct GridF32 {
    axis: (f32, f32),
    /// (sin, cos) of each plane's angle.
    sin_cos: Vec<(f32, f32)>,
    heights: Vec<f32>,
}

impl GridF32 {
    pub(super) fn new(axis: (f64, f64), sin_cos: &[(f64, f64)], heights: &[f64]) -> GridF32 {
        GridF32 {
            axis: (axis.0 as f32, axis.1 as f32),
            sin_cos: sin_cos.iter().map(|&(s, c)| (s as f32, c as f32)).collect(),
            heights: heights.iter().map(|&y| y as f32).collect(),
        }
    }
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
        let job = Job {
            vertices,
            triangles,
            out,
            scratch,
        };
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the processor has AVX-512F (checked just above).
                return unsafe { self.scatter_lanes_avx512(job) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the processor has AVX2 (checked just above).
                return unsafe { self.scatter_lanes_avx2(job) };
            }
        }
        self.scatter_lanes_body::<false>(job)
    }

    /// [`SampleGrid::scatter_lanes`] without the processor-specific versions: what
    /// the tests hold the AVX-512 kernel to, bit for bit.
    #[doc(hidden)]
    pub fn scatter_lanes_portable(
        &self,
        vertices: &[VertexLanes],
        triangles: &[[u32; 3]],
        out: &mut [Lanes],
        scratch: &mut LaneScratch,
    ) {
        self.scatter_lanes_body::<false>(Job {
            vertices,
            triangles,
            out,
            scratch,
        })
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn scatter_lanes_avx512(&self, job: Job) {
        self.scatter_lanes_body::<true>(job)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn scatter_lanes_avx2(&self, job: Job) {
        self.scatter_lanes_body::<false>(job)
    }

    /// The lock-step scatter; inlined into each of the target-feature versions above.
    /// `AVX512`: the plane work by the AVX-512 kernel (only where the caller has
    /// checked the processor has it).
    #[inline(always)]
    fn scatter_lanes_body<const AVX512: bool>(&self, job: Job) {
        let Job {
            vertices,
            triangles,
            out,
            scratch,
        } = job;
        assert_eq!(out.len(), self.len(), "one output slot per sample");
        out.fill([MISSING as f32; LANES]);
        let (y_lo, y_hi) = match (self.heights.first(), self.heights.last()) {
            (Some(a), Some(b)) => (*a as f32, *b as f32),
            _ => return,
        };
        let planes = self.angles.len() as u32;
        self.wedges_lanes(vertices, scratch);
        let g = &self.f32;
        let (theta, _) = scratch.theta.as_chunks::<LANES>();
        let (starts, _) = scratch.start.as_chunks::<LANES>();
        let (ends, _) = scratch.end.as_chunks::<LANES>();
        for t in triangles {
            let [a, b, c] = t.map(|v| v as usize);
            let (ta, tb, tc) = (&theta[a], &theta[b], &theta[c]);
            let tri = [&vertices[a], &vertices[b], &vertices[c]];
            // Each lane's plane range, as the scalar scatter finds it (empty where the
            // triangle is outside the band of heights); then the range of all lanes.
            let mut start = [0u32; LANES];
            let mut end = [planes; LANES];
            let mut wraps = [false; LANES];
            if self.ascending {
                for l in 0..LANES {
                    let lo = min2(min2(ta[l], tb[l]), tc[l]);
                    let hi = max2(max2(ta[l], tb[l]), tc[l]);
                    wraps[l] = hi - lo > PI;
                    start[l] = starts[a][l].min(starts[b][l]).min(starts[c][l]);
                    end[l] = ends[a][l].max(ends[b][l]).max(ends[c][l]);
                }
                // Round the back or about the axis: rare, done apart.
                if wraps.iter().any(|&w| w) {
                    for l in (0..LANES).filter(|&l| wraps[l]) {
                        (start[l], end[l]) = triangle_planes(
                            [ta[l] as f64, tb[l] as f64, tc[l] as f64],
                            [starts[a][l], starts[b][l], starts[c][l]],
                            [ends[a][l], ends[b][l], ends[c][l]],
                            planes,
                        );
                    }
                }
            }
            for l in 0..LANES {
                let ys = [tri[0][1][l], tri[1][1][l], tri[2][1][l]];
                let ymin = min2(min2(ys[0], ys[1]), ys[2]);
                let ymax = max2(max2(ys[0], ys[1]), ys[2]);
                let inside = !(ymax < y_lo || ymin > y_hi) && start[l] < end[l];
                start[l] = if inside { start[l] } else { u32::MAX };
                end[l] = if inside { end[l] } else { 0 };
            }
            let first = start.iter().copied().min().unwrap_or(u32::MAX);
            let last = end.iter().copied().max().unwrap_or(0);
            for i in first..last {
                let cut = PlaneCut {
                    g,
                    i: i as usize,
                    tri,
                    ids: *t,
                    start: &start,
                    end: &end,
                };
                #[cfg(target_arch = "x86_64")]
                if AVX512 {
                    // SAFETY: only `scatter_lanes_avx512` asks for this kernel, and
                    // only after checking the processor has AVX-512F.
                    unsafe { avx512::cut_and_add(self, &cut, out) };
                    continue;
                }
                self.cut_and_add_lanes(&cut, out);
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
        let (ax, az) = self.f32.axis;
        for ((v, dx), dz) in vertices.iter().zip(dx).zip(dz) {
            for l in 0..LANES {
                dx[l] = v[0][l] - ax;
                dz[l] = v[2][l] - az;
            }
        }
        for ((t, &x), &z) in scratch.theta.iter_mut().zip(&scratch.dx).zip(&scratch.dz) {
            *t = fast_atan2_branchless(x, z);
        }
        if self.ascending {
            let margin = WEDGE_MARGIN as f32;
            self.count_below::<false>(&scratch.theta, -margin, &mut scratch.start);
            self.count_below::<true>(&scratch.theta, margin, &mut scratch.end);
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
    fn count_below<const INCLUSIVE: bool>(&self, xs: &[f32], offset: f32, out: &mut [u32]) {
        let n = self.angles.len();
        if !self.even {
            for (k, &x) in out.iter_mut().zip(xs) {
                let x = (x + offset) as f64;
                let count = if INCLUSIVE {
                    self.angles.partition_point(|&a| a <= x)
                } else {
                    self.angles.partition_point(|&a| a < x)
                };
                *k = count as u32;
            }
            return;
        }
        let (a0, per, top) = (self.angles[0] as f32, self.per_spacing as f32, n as f32);
        for (k, &x) in out.iter_mut().zip(xs) {
            // Planes i with a0 + i·s < x: i < g; with a0 + i·s ≤ x: i ≤ g.
            let g = (x + offset - a0) * per;
            let count = if INCLUSIVE { g.floor() + 1.0 } else { g.ceil() };
            // In [0, #planes], NaN (an angle of no number) to 0.
            let count = if count > 0.0 { count.min(top) } else { 0.0 };
            // SAFETY: `count` is a whole number in [0, #planes], so it fits an i32; a
            // checked (saturating) conversion does not vectorise, and this loop's
            // scalar conversions had cost more than the rest of the scatter's
            // per-vertex work.
            *k = unsafe { count.to_int_unchecked::<i32>() } as u32;
        }
    }

    /// Plane `i` against one triangle on every lane whose range holds it: the cut
    /// ([`SampleGrid::cut`]) and its crossings with the heights
    /// ([`SampleGrid::add_segment`]), lane by lane the same arithmetic in f32.
    #[inline(always)]
    fn cut_and_add_lanes(&self, cut: &PlaneCut, out: &mut [Lanes]) {
        let PlaneCut {
            g,
            i,
            tri,
            ids,
            start,
            end,
        } = *cut;
        let n = g.heights.len();
        let (s, c) = g.sin_cos[i];
        let (ax, az) = g.axis;
        let mut f = [[0.0; LANES]; 3];
        for (k, p) in tri.iter().enumerate() {
            for l in 0..LANES {
                f[k][l] = (p[0][l] - ax) * c - (p[2][l] - az) * s;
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
        // The segment's ends: the first and the second crossing edge in edge order,
        // so end 0 is edge 0 if it crosses, else edge 1, and end 1 is edge 1 if edges
        // 0 and 1 both cross, else edge 2 (as blends: an edge index per lane, or a
        // select the compiler turns into a choice of address, takes the lanes out of
        // the vector registers).
        let mut q0 = [[0.0; LANES]; 3];
        let mut q1 = [[0.0; LANES]; 3];
        for l in 0..LANES {
            let first = crosses[0][l];
            let second = crosses[0][l] && crosses[1][l];
            for k in 0..3 {
                q0[k][l] = blend(first, point[0][k][l], point[1][k][l]);
                q1[k][l] = blend(second, point[1][k][l], point[2][k][l]);
            }
        }
        // The crossings with the heights, over the union of the lanes' height ranges.
        // The plane's direction is (sin, 0, cos).
        let radius = |x: f32, z: f32| (x - ax) * s + (z - az) * c;
        // One range for all lanes, from the lowest low end to the highest high end of
        // the cutting lanes: only a cull, the test on each height decides.
        let mut lo = [0.0; LANES];
        let mut hi = [0.0; LANES];
        let mut lowest = [f32::INFINITY; LANES];
        let mut highest = [f32::NEG_INFINITY; LANES];
        for l in 0..LANES {
            lo[l] = min2(q0[1][l], q1[1][l]);
            hi[l] = max2(q0[1][l], q1[1][l]);
            lowest[l] = if cuts[l] { lo[l] } else { f32::INFINITY };
            highest[l] = if cuts[l] { hi[l] } else { f32::NEG_INFINITY };
        }
        let lowest = lowest.into_iter().fold(f32::INFINITY, min2);
        let highest = highest.into_iter().fold(f32::NEG_INFINITY, max2);
        let heights = self.heights_within(lowest as f64, highest as f64);
        for j in heights {
            let y = g.heights[j];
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

/// The plane work of the lock-step scatter ([`SampleGrid::cut_and_add_lanes`]) in
/// AVX-512 intrinsics, one register holding the 16 lanes: the compiler's own
/// vectorisation of the portable version kept falling back to scalar loops for its
/// selects. The same operations in the same order, so the samples are the portable
/// version's to the bit (tested).
#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    use super::{Lanes, PlaneCut};
    use crate::sampling::SampleGrid;

    #[target_feature(enable = "avx512f")]
    pub(super) fn cut_and_add(grid: &SampleGrid, cut: &PlaneCut, out: &mut [Lanes]) {
        let PlaneCut {
            g,
            i,
            tri,
            ids,
            start,
            end,
        } = *cut;
        let n = g.heights.len();
        // SAFETY (every load and store here): each pointer is to a whole [f32; 16] or
        // [u32; 16], and the unaligned forms are used.
        let load = |v: &Lanes| unsafe { _mm512_loadu_ps(v.as_ptr()) };
        let (s, c) = g.sin_cos[i];
        let (vs, vc) = (_mm512_set1_ps(s), _mm512_set1_ps(c));
        let (ax, az) = (_mm512_set1_ps(g.axis.0), _mm512_set1_ps(g.axis.1));
        let corner = tri.map(|p| [load(&p[0]), load(&p[1]), load(&p[2])]);
        let f = corner.map(|p| {
            _mm512_sub_ps(
                _mm512_mul_ps(_mm512_sub_ps(p[0], ax), vc),
                _mm512_mul_ps(_mm512_sub_ps(p[2], az), vs),
            )
        });
        let zero = _mm512_setzero_ps();
        let side = f.map(|f| _mm512_cmp_ps_mask::<_CMP_GE_OQ>(f, zero));
        let (c0, c1) = (side[0] ^ side[1], side[1] ^ side[2]);
        let iu = _mm512_set1_epi32(i as i32);
        // SAFETY: as above.
        let (vstart, vend) = unsafe {
            (
                _mm512_loadu_si512(start.as_ptr().cast()),
                _mm512_loadu_si512(end.as_ptr().cast()),
            )
        };
        let in_range = _mm512_cmp_epu32_mask::<_MM_CMPINT_LE>(vstart, iu)
            & _mm512_cmp_epu32_mask::<_MM_CMPINT_LT>(iu, vend);
        let cuts = (c0 | c1) & in_range;
        if cuts == 0 {
            return;
        }
        // Each edge's crossing from its lower-indexed vertex; the ends as in the
        // portable version: end 0 is edge 0 where it crosses, else edge 1; end 1 is
        // edge 1 where edges 0 and 1 both cross, else edge 2.
        let point = [0usize, 1, 2].map(|e| {
            let (a, b) = (e, (e + 1) % 3);
            let (a, b) = if ids[a] < ids[b] { (a, b) } else { (b, a) };
            let t = _mm512_div_ps(f[a], _mm512_sub_ps(f[a], f[b]));
            [0, 1, 2].map(|k| {
                let (pa, pb) = (corner[a][k], corner[b][k]);
                _mm512_add_ps(pa, _mm512_mul_ps(t, _mm512_sub_ps(pb, pa)))
            })
        });
        let q0 = [0, 1, 2].map(|k| _mm512_mask_blend_ps(c0, point[1][k], point[0][k]));
        let q1 = [0, 1, 2].map(|k| _mm512_mask_blend_ps(c0 & c1, point[2][k], point[1][k]));
        let lo = _mm512_min_ps(q0[1], q1[1]);
        let hi = _mm512_max_ps(q0[1], q1[1]);
        let lowest = _mm512_mask_reduce_min_ps(cuts, lo);
        let highest = _mm512_mask_reduce_max_ps(cuts, hi);
        let radius = |x: __m512, z: __m512| {
            _mm512_add_ps(
                _mm512_mul_ps(_mm512_sub_ps(x, ax), vs),
                _mm512_mul_ps(_mm512_sub_ps(z, az), vc),
            )
        };
        let flat = _mm512_max_ps(radius(q0[0], q0[2]), radius(q1[0], q1[2]));
        let level = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(hi, lo);
        let (dx, dy, dz) = (
            _mm512_sub_ps(q1[0], q0[0]),
            _mm512_sub_ps(q1[1], q0[1]),
            _mm512_sub_ps(q1[2], q0[2]),
        );
        for j in grid.heights_within(lowest as f64, highest as f64) {
            let y = _mm512_set1_ps(g.heights[j]);
            let slot = &mut out[i * n + j];
            // SAFETY: as above.
            let old = unsafe { _mm512_loadu_ps(slot.as_ptr()) };
            let t = _mm512_div_ps(_mm512_sub_ps(y, q0[1]), dy);
            let along = radius(
                _mm512_add_ps(q0[0], _mm512_mul_ps(t, dx)),
                _mm512_add_ps(q0[2], _mm512_mul_ps(t, dz)),
            );
            let r = _mm512_mask_blend_ps(level, along, flat);
            let keep = cuts
                & _mm512_cmp_ps_mask::<_CMP_GE_OQ>(y, lo)
                & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(y, hi)
                & _mm512_cmp_ps_mask::<_CMP_GT_OQ>(r, zero)
                & _mm512_cmp_ps_mask::<_CMP_GT_OQ>(r, old);
            // SAFETY: as above.
            unsafe { _mm512_mask_storeu_ps(slot.as_mut_ptr(), keep, r) };
        }
    }
}

/// E of each lane's samples (`morphed`, each sample's lanes together) against the
/// target's: [`super::sample_error`] term by term, summed in the same order.
pub fn sample_error_lanes(target: &[f64], morphed: &[Lanes], penalty: f64) -> [f64; LANES] {
    let mut e = [0.0; LANES];
    for (&t, m) in target.iter().zip(morphed) {
        for l in 0..LANES {
            let m = m[l] as f64;
            let term = match (t > MISSING, m > MISSING) {
                (true, true) => (m - t) * (m - t),
                (false, false) => 0.0,
                _ => penalty,
            };
            e[l] += term;
        }
    }
    e
}

/// `if take_a { a } else { b }` as bit operations, which the compiler keeps in vector
/// registers (a plain select of two array elements becomes a choice of address and a
/// scalar load per lane).
#[inline(always)]
fn blend(take_a: bool, a: f32, b: f32) -> f32 {
    let mask = (take_a as u32).wrapping_neg();
    f32::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// `a.min(b)` for numbers (the same value but for the sign of a zero, which no test
/// here tells apart), as a compare and a select that vectorise.
#[inline(always)]
fn min2(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// `a.max(b)` for numbers, as [`min2`].
#[inline(always)]
fn max2(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// [`super::fast_atan2`] with its branches as selects, so a loop over lanes vectorises;
/// the same operations, so the same bits.
#[inline(always)]
fn fast_atan2_branchless(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    let t = num / den;
    let t2 = t * t;
    // The f64 version's coefficients, rounded to f32.
    const C: [f32; 5] = [
        0.999_866_0_f64 as f32,
        -0.330_299_5_f64 as f32,
        0.180_141_0_f64 as f32,
        -0.085_133_0_f64 as f32,
        0.020_835_1_f64 as f32,
    ];
    let mut a = t * (C[0] + t2 * (C[1] + t2 * (C[2] + t2 * (C[3] + t2 * C[4]))));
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
    fn the_f32_atan2_is_within_the_wedge_margins_allowance_all_round() {
        // The wedge cull widens each angle by WEDGE_MARGIN (1e-4 rad), allowing for an
        // angle error under 2e-5 rad: the f32 version must keep inside it, at every
        // angle and over the radii of a head in mm, metres or the built-in units.
        let mut worst: f64 = 0.0;
        for i in 0..100_000 {
            let a = -std::f64::consts::PI + std::f64::consts::TAU * i as f64 / 100_000.0;
            for r in [1e-3, 1.0, 37.0, 250.0] {
                let (y, x) = ((r * a.sin()) as f32, (r * a.cos()) as f32);
                let exact = (y as f64).atan2(x as f64);
                let mut err = (fast_atan2_branchless(y, x) as f64 - exact).abs();
                // ±π are one angle.
                err = err.min((err - std::f64::consts::TAU).abs());
                worst = worst.max(err);
            }
        }
        assert!(worst < 2e-5, "worst error {worst}");
        assert_eq!(fast_atan2_branchless(0.0, 0.0), 0.0);
        // The scalar f64 version is the reference the samples are tested against.
        assert!((fast_atan2(0.3, -0.4) - fast_atan2_branchless(0.3, -0.4) as f64).abs() < 1e-6);
    }
}
