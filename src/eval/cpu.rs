//! The CPU evaluator: morph a chunk of candidates at once, as one matrix product of the
//! reduced operator with their stacked free points (faer's GEMM), then per candidate
//! scatter the morphed triangles onto the sampling grid and compare with the target's
//! samples; chunks in parallel on all cores (rayon), with per-thread buffers.

use std::sync::Arc;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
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
    /// The reduced operator as a #V × #free column-major matrix, for the GEMM.
    operator: Arc<Mat<f64>>,
    triangles: Arc<Vec<[u32; 3]>>,
    setup: Arc<SamplingSetup>,
}

/// Candidates morphed by one product: 8 candidates make a #free × 24 right-hand side,
/// wide enough for the GEMM's kernels, and their #V × 24 positions (500 KB on an ICT
/// prototype) stay in a core's cache for the scatters that follow.
pub(crate) const CHUNK: usize = 8;

/// One thread's buffers: the stacked free points, the morphed positions of a chunk,
/// one candidate's positions and samples, and the scatter's scratch.
struct ChunkBuffers {
    free: Mat<f64>,
    morphed: Mat<f64>,
    positions: Vec<DVec3>,
    samples: Vec<f64>,
    scratch: ScatterScratch,
}

impl CpuEvaluator {
    pub fn new(
        morph: Arc<ReducedMorph>,
        triangles: Arc<Vec<[u32; 3]>>,
        setup: Arc<SamplingSetup>,
    ) -> CpuEvaluator {
        let k = morph.free.len();
        let operator = Arc::new(Mat::from_fn(morph.vertices, k, |v, c| morph.m[v * k + c]));
        CpuEvaluator {
            morph,
            operator,
            triangles,
            setup,
        }
    }

    /// The reduced operator as the GEMM multiplies it (#V × #free).
    pub(crate) fn operator(&self) -> &Mat<f64> {
        &self.operator
    }

    /// E of each candidate of `chunk` (at most [`CHUNK`]): their morphs as one product,
    /// M·Y, then per candidate base + its columns, scattered.
    fn errors_of_chunk(&self, chunk: &[Vec<DVec3>], b: &mut ChunkBuffers) -> Vec<f64> {
        let cols = 3 * chunk.len();
        for (c, cand) in chunk.iter().enumerate() {
            for (j, p) in cand.iter().enumerate() {
                b.free[(j, 3 * c)] = p.x;
                b.free[(j, 3 * c + 1)] = p.y;
                b.free[(j, 3 * c + 2)] = p.z;
            }
        }
        matmul(
            b.morphed.as_mut().subcols_mut(0, cols),
            Accum::Replace,
            self.operator.as_ref(),
            b.free.as_ref().subcols(0, cols),
            1.0,
            Par::Seq,
        );
        (0..chunk.len())
            .map(|c| {
                let (x, y, z) = (
                    b.morphed.col(3 * c),
                    b.morphed.col(3 * c + 1),
                    b.morphed.col(3 * c + 2),
                );
                for (v, (p, q)) in b.positions.iter_mut().zip(&self.morph.base).enumerate() {
                    *p = *q + DVec3::new(x[v], y[v], z[v]);
                }
                self.error_of_morphed(&b.positions, &mut b.samples, &mut b.scratch)
            })
            .collect()
    }

    /// E of one candidate, with caller buffers (#V positions, grid samples, the
    /// scatter's scratch), morphed alone by the operator's scalar loop: the reference
    /// the batched morph is tested against.
    pub fn error_of(
        &self,
        free: &[DVec3],
        positions: &mut [DVec3],
        samples: &mut [f64],
        scratch: &mut ScatterScratch,
    ) -> f64 {
        self.morph.apply_into(free, positions);
        self.error_of_morphed(positions, samples, scratch)
    }

    /// E of a morphed prototype: scatter its triangles, compare with the target's samples.
    fn error_of_morphed(
        &self,
        positions: &[DVec3],
        samples: &mut [f64],
        scratch: &mut ScatterScratch,
    ) -> f64 {
        self.setup
            .grid
            .scatter_into(positions, &self.triangles, samples, scratch);
        self.setup.error(samples)
    }
}

impl Evaluator for CpuEvaluator {
    fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError> {
        let k = self.morph.free.len();
        check_population(population, k)?;
        let nv = self.morph.vertices;
        let ns = self.setup.grid.len();
        let errors: Vec<Vec<f64>> = population
            .par_chunks(CHUNK)
            .map_init(
                || ChunkBuffers {
                    free: Mat::zeros(k, 3 * CHUNK),
                    morphed: Mat::zeros(nv, 3 * CHUNK),
                    positions: vec![DVec3::ZERO; nv],
                    samples: vec![0.0; ns],
                    scratch: ScatterScratch::default(),
                },
                |b, chunk| self.errors_of_chunk(chunk, b),
            )
            .collect();
        Ok(errors.into_iter().flatten().collect())
    }

    fn describe(&self) -> String {
        format!("cpu, {} threads", rayon::current_num_threads())
    }
}
