//! The CPU evaluator: per candidate, morph the prototype with the reduced operator,
//! scatter the morphed triangles onto the sampling grid and compare with the target's
//! samples; candidates in parallel on all cores (rayon), with per-thread buffers.

use std::sync::Arc;

use glam::DVec3;
use rayon::prelude::*;

use super::{EvalError, Evaluator, check_population};
use crate::rbf::ReducedMorph;
use crate::sampling::{SamplingSetup, ScatterScratch};

/// Everything fixed for one (prototype, target): the reduced morph, the prototype's
/// triangles and the sampling set-up with the target's samples.
#[derive(Debug, Clone)]
pub struct CpuEvaluator {
    morph: Arc<ReducedMorph>,
    triangles: Arc<Vec<[u32; 3]>>,
    setup: Arc<SamplingSetup>,
}

impl CpuEvaluator {
    pub fn new(
        morph: Arc<ReducedMorph>,
        triangles: Arc<Vec<[u32; 3]>>,
        setup: Arc<SamplingSetup>,
    ) -> CpuEvaluator {
        CpuEvaluator {
            morph,
            triangles,
            setup,
        }
    }

    /// E of one candidate, with caller buffers (#V positions, grid samples, the
    /// scatter's scratch).
    pub fn error_of(
        &self,
        free: &[DVec3],
        positions: &mut [DVec3],
        samples: &mut [f64],
        scratch: &mut ScatterScratch,
    ) -> f64 {
        self.morph.apply_into(free, positions);
        self.setup
            .grid
            .scatter_into(positions, &self.triangles, samples, scratch);
        self.setup.error(samples)
    }
}

impl Evaluator for CpuEvaluator {
    fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError> {
        check_population(population, self.morph.free.len())?;
        let nv = self.morph.vertices;
        let ns = self.setup.grid.len();
        Ok(population
            .par_iter()
            .map_init(
                || {
                    (
                        vec![DVec3::ZERO; nv],
                        vec![0.0; ns],
                        ScatterScratch::default(),
                    )
                },
                |(pos, samples, scratch), cand| self.error_of(cand, pos, samples, scratch),
            )
            .collect())
    }

    fn describe(&self) -> String {
        format!("cpu, {} threads", rayon::current_num_threads())
    }
}
