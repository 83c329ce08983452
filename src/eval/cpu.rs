//! The CPU evaluator: morph a chunk of candidates at once, as one matrix product of the
//! reduced operator with their stacked free points (faer's GEMM), then scatter the
//! chunk's morphed triangles onto the sampling grid in lock-step and compare with the
//! target's samples; chunks in parallel on all cores (rayon), with per-thread buffers.

use std::sync::Arc;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, Par};
use glam::DVec3;
use rayon::prelude::*;

use super::{EvalError, Evaluator, check_population};
use crate::rbf::ReducedMorph;
use crate::sampling::{
    LANES, LaneScratch, Lanes, SamplingSetup, ScatterScratch, VertexLanes, sample_error_lanes,
};

/// Everything fixed for one (prototype, target): the reduced morph, the prototype's
/// triangles and the sampling set-up with the target's samples.
#[derive(Debug, Clone)]
pub struct CpuEvaluator {
    morph: Arc<ReducedMorph>,
    /// The reduced operator as a #V × #free column-major matrix, for the GEMM, in
    /// f32 like everything the lock-step scatter reads.
    operator: Arc<Mat<f32>>,
    /// The morph's base positions in f32.
    base: Arc<Vec<[f32; 3]>>,
    triangles: Arc<Vec<[u32; 3]>>,
    setup: Arc<SamplingSetup>,
}

/// Candidates morphed by one product and scattered together, one per lane of the
/// lock-step scatter ([`crate::sampling::SampleGrid::scatter_lanes`]): 16 candidates'
/// free points make a 48 × #free factor, wide enough for the GEMM's kernels, and their
/// morphed vertices (48 f32 each, 510 KB on an ICT prototype) stay in a core's cache
/// for the scatter.
pub(crate) const CHUNK: usize = LANES;

/// One thread's buffers: the chunk's free points (a row per coordinate and lane,
/// 3·[`CHUNK`] × #free), its morphed vertices as lanes (what the product writes:
/// each vertex's 48 values are one column), their samples and the scatter's scratch.
struct ChunkBuffers {
    free: Mat<f32>,
    vertices: Vec<VertexLanes>,
    samples: Vec<Lanes>,
    scratch: LaneScratch,
}

impl CpuEvaluator {
    pub fn new(
        morph: Arc<ReducedMorph>,
        triangles: Arc<Vec<[u32; 3]>>,
        setup: Arc<SamplingSetup>,
    ) -> CpuEvaluator {
        let k = morph.free.len();
        let operator = Arc::new(Mat::from_fn(morph.vertices, k, |v, c| {
            morph.m[v * k + c] as f32
        }));
        let base = Arc::new(morph.base.iter().map(|p| p.as_vec3().to_array()).collect());
        CpuEvaluator {
            morph,
            operator,
            base,
            triangles,
            setup,
        }
    }

    /// The reduced operator as the GEMM multiplies it (#V × #free).
    pub(crate) fn operator(&self) -> &Mat<f32> {
        &self.operator
    }

    /// E of each candidate of `chunk` (at most [`CHUNK`]): their morphs as one product,
    /// M·Y, then base + their columns as vertex lanes, scattered together. A short
    /// chunk fills its spare lanes with its first candidate.
    fn errors_of_chunk(&self, chunk: &[Vec<DVec3>], b: &mut ChunkBuffers) -> Vec<f64> {
        for c in 0..CHUNK {
            let cand = chunk.get(c).unwrap_or(&chunk[0]);
            for (j, p) in cand.iter().enumerate() {
                b.free[(c, j)] = p.x as f32;
                b.free[(CHUNK + c, j)] = p.y as f32;
                b.free[(2 * CHUNK + c, j)] = p.z as f32;
            }
        }
        // base + Y·Mᵀ, written straight into the vertex lanes: the base first, then
        // the product added on.
        for (lanes, q) in b.vertices.iter_mut().zip(self.base.iter()) {
            *lanes = q.map(|x| [x; LANES]);
        }
        let nv = b.vertices.len();
        let flat = b.vertices.as_flattened_mut().as_flattened_mut();
        matmul(
            MatMut::from_column_major_slice_mut(flat, 3 * CHUNK, nv),
            Accum::Add,
            b.free.as_ref(),
            self.operator.transpose(),
            1.0,
            Par::Seq,
        );
        let grid = &self.setup.grid;
        grid.scatter_lanes(&b.vertices, &self.triangles, &mut b.samples, &mut b.scratch);
        let e = sample_error_lanes(&self.setup.target, &b.samples, self.setup.penalty);
        e[..chunk.len()].to_vec()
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
                    free: Mat::zeros(3 * CHUNK, k),
                    vertices: vec![[[0.0; LANES]; 3]; nv],
                    samples: vec![[0.0; LANES]; ns],
                    scratch: LaneScratch::default(),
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
