//! A grid of samples: half-planes through a vertical line, each at an angle α from the
//! YOZ plane, and sample heights. The sample at (plane i, height j) is the outermost
//! crossing of the horizontal ray from the line, at that height, in the half-plane's
//! direction d_i = (sin α_i, 0, cos α_i): because both faces are sampled on the same
//! rays, the distance between two samples is the difference of their radii (Noh and
//! Neumann's cylindrical projection).
//!
//! [`SampleGrid::scatter`] is the per-triangle algorithm of the GPU path: every triangle
//! a plane cuts adds the crossings of its cut segment with the sample heights, keeping
//! the largest radius per sample.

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
    sin_cos: Vec<(f64, f64)>,
}

impl SampleGrid {
    /// A grid of half-planes at `angles` (radians from +Z towards +X) through the
    /// vertical line at (`axis_x`, `axis_z`), sampled at evenly spaced `heights`.
    pub fn new(axis_x: f64, axis_z: f64, angles: Vec<f64>, heights: Vec<f64>) -> SampleGrid {
        let sin_cos = angles.iter().map(|a| a.sin_cos()).collect();
        SampleGrid {
            axis_x,
            axis_z,
            angles,
            heights,
            sin_cos,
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

    /// Signed distance of `p` from the full plane `i` (normal d_i × Y).
    fn side(&self, i: usize, p: DVec3) -> f64 {
        let (s, c) = self.sin_cos[i];
        (p.x - self.axis_x) * c - (p.z - self.axis_z) * s
    }

    /// Adds the crossings of segment q0–q1 (lying in plane `i`) with the sample heights
    /// to `out` (row i), keeping the outermost radius.
    pub fn add_segment(&self, i: usize, q0: DVec3, q1: DVec3, out: &mut [f64]) {
        let n = self.heights.len();
        if n == 0 {
            return;
        }
        let (lo, hi) = (q0.y.min(q1.y), q0.y.max(q1.y));
        let y0 = self.heights[0];
        let dy = if n > 1 { self.heights[1] - y0 } else { 1.0 };
        let j_lo = ((lo - y0) / dy).ceil().max(0.0) as usize;
        let j_hi = ((hi - y0) / dy).floor();
        if j_hi < 0.0 {
            return;
        }
        let j_hi = (j_hi as usize).min(n - 1);
        let d = self.direction(i);
        let radius = |q: DVec3| (q.x - self.axis_x) * d.x + (q.z - self.axis_z) * d.z;
        for j in j_lo..=j_hi {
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

    /// The segment where plane `i` cuts triangle (a, b, c), if it does. Corners on the
    /// plane count as on its positive side, so a cut is found exactly once.
    pub fn cut(&self, i: usize, tri: [DVec3; 3]) -> Option<(DVec3, DVec3)> {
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
                let t = f[a] / (f[a] - f[b]);
                ends[k] = tri[a] + t * (tri[b] - tri[a]);
                k += 1;
            }
        }
        Some((ends[0], ends[1]))
    }

    /// Samples of the surface (`positions`, `triangles`) by the per-triangle scatter:
    /// #planes × #heights radii, [`MISSING`] where a ray meets no surface in front of
    /// the line.
    pub fn scatter(&self, positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<f64> {
        let mut out = vec![MISSING; self.len()];
        self.scatter_into(positions, triangles, &mut out);
        out
    }

    /// [`SampleGrid::scatter`] into a caller's buffer (reset first).
    pub fn scatter_into(&self, positions: &[DVec3], triangles: &[[u32; 3]], out: &mut [f64]) {
        out.fill(MISSING);
        let (y_lo, y_hi) = match (self.heights.first(), self.heights.last()) {
            (Some(a), Some(b)) => (*a, *b),
            _ => return,
        };
        for t in triangles {
            let tri = t.map(|v| positions[v as usize]);
            let ymin = tri[0].y.min(tri[1].y).min(tri[2].y);
            let ymax = tri[0].y.max(tri[1].y).max(tri[2].y);
            if ymax < y_lo || ymin > y_hi {
                continue;
            }
            for i in 0..self.angles.len() {
                if let Some((q0, q1)) = self.cut(i, tri) {
                    self.add_segment(i, q0, q1, out);
                }
            }
        }
    }
}
