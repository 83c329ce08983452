//! Cylindrical projection onto the target (paper §5, Noh and Neumann): a point moves
//! along the horizontal ray from the vertical axis through it to the target's outermost
//! surface. The target is fixed for a whole fit, so its cylindrical range image is
//! scattered once on a fine grid (0.5° × 1/400 of its height by default) and each
//! projection is a bilinear look-up: O(1) per point where exact ray casting would cost
//! a search per point, for every candidate of every generation. The grid error is below
//! a tenth of a millimetre on a head.

use glam::DVec3;

use super::{MISSING, SampleGrid};

/// A target's outermost radius around a vertical axis, on a grid of angles (full turn)
/// and heights.
#[derive(Debug, Clone)]
pub struct RangeImage {
    grid: SampleGrid,
    radii: Vec<f64>,
}

impl RangeImage {
    /// Scatters the surface onto `angles` × `rows` cells around the axis at
    /// (`axis_x`, `axis_z`), covering heights `y_range`.
    pub fn new(
        positions: &[DVec3],
        triangles: &[[u32; 3]],
        axis_x: f64,
        axis_z: f64,
        y_range: (f64, f64),
        angles: usize,
        rows: usize,
    ) -> RangeImage {
        let a: Vec<f64> = (0..angles)
            .map(|i| -std::f64::consts::PI + 2.0 * std::f64::consts::PI * i as f64 / angles as f64)
            .collect();
        let h: Vec<f64> = (0..rows)
            .map(|j| y_range.0 + (y_range.1 - y_range.0) * j as f64 / (rows - 1).max(1) as f64)
            .collect();
        let grid = SampleGrid::new(axis_x, axis_z, a, h);
        let radii = grid.scatter(positions, triangles);
        RangeImage { grid, radii }
    }

    /// The outermost radius at angle `theta` (radians from +Z towards +X) and height
    /// `y`, interpolated; `None` where the target has no surface (a hole) or outside
    /// the image.
    pub fn radius(&self, theta: f64, y: f64) -> Option<f64> {
        let na = self.grid.angles.len();
        let nh = self.grid.heights.len();
        let (y0, y1) = (self.grid.heights[0], self.grid.heights[nh - 1]);
        if !(y >= y0 && y <= y1) || nh < 2 {
            return None;
        }
        let fa = (theta + std::f64::consts::PI) / (2.0 * std::f64::consts::PI) * na as f64;
        let fa = fa.rem_euclid(na as f64);
        let fh = (y - y0) / (y1 - y0) * (nh - 1) as f64;
        let (ia, ih) = (fa.floor() as usize % na, (fh.floor() as usize).min(nh - 2));
        let (ta, th) = (fa - fa.floor(), fh - ih as f64);
        let at = |a: usize, h: usize| self.radii[(a % na) * nh + h];
        let cells = [
            (ia, ih, (1.0 - ta) * (1.0 - th)),
            (ia + 1, ih, ta * (1.0 - th)),
            (ia, ih + 1, (1.0 - ta) * th),
            (ia + 1, ih + 1, ta * th),
        ];
        let (mut sum, mut wsum) = (0.0, 0.0);
        for (a, h, w) in cells {
            let r = at(a, h);
            if r > MISSING && w > 0.0 {
                sum += w * r;
                wsum += w;
            }
        }
        // Interpolate only among present cells, and only if most of the weight is there.
        if wsum > 0.5 { Some(sum / wsum) } else { None }
    }

    /// Cylindrical projection of `p` onto the target; `p` itself where the target has
    /// no surface there.
    pub fn project(&self, p: DVec3) -> DVec3 {
        let (dx, dz) = (p.x - self.grid.axis_x, p.z - self.grid.axis_z);
        let theta = dx.atan2(dz);
        match self.radius(theta, p.y) {
            Some(r) => DVec3::new(
                self.grid.axis_x + r * theta.sin(),
                p.y,
                self.grid.axis_z + r * theta.cos(),
            ),
            None => p,
        }
    }
}
