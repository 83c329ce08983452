//! The sampling set-up of one fit and the error E (DESIGN §3): planes through the
//! vertical line at the target's top of head spread evenly over the front, heights from
//! just below the chin to just below the top (no neck, no back of head), target samples
//! once, and E = Σ (r_m − r_t)² + a fixed penalty for a sample present on one face only.

use serde::{Deserialize, Serialize};

use super::{MISSING, SampleGrid};
use crate::detect::HeadPoints;

/// Sampling parameters; `Default` is what `fit` uses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SamplingParams {
    /// Number of planes m.
    pub planes: usize,
    /// Number of sample heights n.
    pub heights: usize,
    /// Planes span [−α_max, α_max] from the YOZ plane, degrees.
    pub alpha_max_deg: f64,
    /// Penalty for a sample present on one face only, as a distance in skull breadths
    /// (squared into E).
    pub penalty: f64,
    /// Top of the sampled band below the top of head, skull breadths.
    pub top_margin: f64,
    /// Bottom of the band below the chin, skull breadths.
    pub chin_margin: f64,
}

impl Default for SamplingParams {
    fn default() -> Self {
        SamplingParams {
            planes: 36,
            heights: 60,
            alpha_max_deg: 90.0,
            penalty: 0.2,
            top_margin: 0.05,
            chin_margin: 0.05,
        }
    }
}

/// The sampling grid of a fit with the target's samples and the penalty, made once.
#[derive(Debug, Clone)]
pub struct SamplingSetup {
    pub grid: SampleGrid,
    pub target: Vec<f64>,
    /// Penalty added to E per sample present on one face only (frame units²).
    pub penalty: f64,
    pub params: SamplingParams,
}

impl SamplingSetup {
    /// The grid for a target whose detected points are `points`; the target samples are
    /// filled in by `sample` (scatter or walk).
    pub fn new(
        points: &HeadPoints,
        params: SamplingParams,
        sample: impl FnOnce(&SampleGrid) -> Vec<f64>,
    ) -> SamplingSetup {
        let b = points.breadth;
        let m = params.planes.max(1);
        let amax = params.alpha_max_deg.to_radians();
        let angles = (0..m)
            .map(|i| {
                if m == 1 {
                    0.0
                } else {
                    -amax + 2.0 * amax * i as f64 / (m - 1) as f64
                }
            })
            .collect();
        let y_end = points.top_of_head.y - params.top_margin * b;
        let y_start = points.chin.y - params.chin_margin * b;
        let n = params.heights.max(1);
        let heights = (0..n)
            .map(|j| y_start + j as f64 * (y_end - y_start) / n as f64)
            .collect();
        let grid = SampleGrid::new(points.top_of_head.x, points.top_of_head.z, angles, heights);
        let target = sample(&grid);
        SamplingSetup {
            grid,
            target,
            penalty: (params.penalty * b).powi(2),
            params,
        }
    }

    /// E for a morphed face's samples.
    pub fn error(&self, morphed: &[f64]) -> f64 {
        sample_error(&self.target, morphed, self.penalty)
    }
}

/// E = Σ over samples present on both faces of (r_m − r_t)², plus `penalty` for each
/// sample present on one face only.
pub fn sample_error(target: &[f64], morphed: &[f64], penalty: f64) -> f64 {
    target
        .iter()
        .zip(morphed)
        .map(|(&t, &m)| match (t > MISSING, m > MISSING) {
            (true, true) => (m - t) * (m - t),
            (false, false) => 0.0,
            _ => penalty,
        })
        .sum()
}
