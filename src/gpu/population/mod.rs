//! The GPU population evaluator (DESIGN §4): the CPU runs the GA; `population.wgsl`
//! morphs every candidate, scatters its triangles onto the sampling grid and reduces
//! E, for a whole population per submit. Pipelines are compiled once per device
//! ([`PopulationKernels`], shared by every evaluator on it); the buffers of one
//! (prototype, target) are made once, and the per-candidate buffers once per chunk
//! size, then reused every generation. A population larger than one storage binding
//! allows is evaluated in chunks, transparently.
//!
//! By concern: [`kernels`] compiles the pipelines, [`resources`] makes the textures
//! and buffers (once per fit, once per chunk size), [`dispatch`] records and submits one
//! chunk's passes and reads its errors back; this file holds the types and the
//! [`Evaluator`] they make up.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};
use wgpu::util::DeviceExt;

use super::layout::{PopulationBlock, PopulationParams};
use super::{GpuContext, GpuError, shaders};
use crate::eval::{EvalError, Evaluator, check_population};
use crate::rbf::ReducedMorph;
use crate::sampling::SamplingSetup;

/// How the morph reaches the scatter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum GpuVariant {
    /// A morph kernel writes every morphed vertex; the scatter reads its corners back.
    #[default]
    Separate,
    /// Each triangle invocation morphs its own three corners: no morphed-vertex buffer,
    /// about six times the morph's flops (each vertex sits in about six triangles).
    Fused,
}

impl std::fmt::Display for GpuVariant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GpuVariant::Separate => "separate",
            GpuVariant::Fused => "fused",
        })
    }
}

/// Options of a [`GpuEvaluator`]; `Default` is what `fit` uses.
#[derive(Debug, Clone, Default)]
pub struct GpuEvaluatorOptions {
    pub variant: GpuVariant,
    /// Bytes one per-candidate buffer may hold (default: the adapter's storage-binding
    /// limit). Lower it to force chunking.
    pub binding_limit: Option<u64>,
    /// Fill the morphed-vertex and error buffers with NaN before every dispatch, so a
    /// kernel that skips an element cannot pass for a correct one (tests).
    pub poison: bool,
    /// Time every stage of every evaluation ([`GpuEvaluator::last_profile`]).
    pub profile: bool,
}

/// Where the time of one evaluation went, seconds. Kernel times come from timestamp
/// queries where the adapter has them, otherwise from wall time around a
/// synchronised submit per kernel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageTimes {
    /// Host: converting the candidates and writing them to the queue.
    pub upload: f64,
    pub morph: f64,
    pub scatter: f64,
    pub reduce: f64,
    /// Wall time not spent in the three kernels nor in the upload: clearing, copies,
    /// submission, mapping and reading back.
    pub readback: f64,
    pub total: f64,
    pub chunks: usize,
    pub timestamps: bool,
}

impl StageTimes {
    /// Seconds spent in the kernels.
    pub fn kernels(&self) -> f64 {
        self.morph + self.scatter + self.reduce
    }
}

mod dispatch;
mod kernels;
mod resources;

pub use kernels::PopulationKernels;
use resources::{ChunkBuffers, FixedResources};

const WORKGROUP: u32 = 64;
const MORPH_BLOCK: u32 = 8;
/// Lanes `morph_subgroups` needs in a subgroup.
const MIN_SUBGROUP: u32 = 8;
/// Texels per row of every texture (`TEXTURE_WIDTH` in the shader).
const TEXTURE_WIDTH: u32 = 4096;
/// vec4s in the shader's uniform arrays `y` and `planes` (64 KiB).
const UNIFORM_VEC4S: usize = 4096;

/// E for whole populations on a GPU; see the module doc.
pub struct GpuEvaluator {
    ctx: Arc<GpuContext>,
    kernels: Arc<PopulationKernels>,
    options: GpuEvaluatorOptions,
    params: PopulationParams,
    fixed: FixedResources,
    chunk: Option<ChunkBuffers>,
    /// Largest chunk the limits allow.
    max_chunk: usize,
    /// Candidates of one block: as many as one 64 KiB uniform window of free points
    /// holds, a multiple of 4, so every block starts on the 256-byte offset alignment.
    block: usize,
    last_profile: Option<StageTimes>,
}

impl GpuEvaluator {
    /// Candidates per submit: the population, or what the limits allow.
    pub fn max_chunk(&self) -> usize {
        self.max_chunk
    }

    /// The stage times of the last evaluation, when profiling.
    pub fn last_profile(&self) -> Option<StageTimes> {
        self.last_profile
    }

    pub fn variant(&self) -> GpuVariant {
        self.options.variant
    }
}

impl Evaluator for GpuEvaluator {
    fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError> {
        check_population(population, self.params.free as usize)?;
        let t = Instant::now();
        let mut out = Vec::with_capacity(population.len());
        let mut times = StageTimes::default();
        for chunk in population.chunks(self.max_chunk) {
            self.evaluate_chunk(chunk, &mut out, &mut times)?;
        }
        times.total = t.elapsed().as_secs_f64();
        if self.options.profile {
            self.last_profile = Some(times);
        }
        Ok(out)
    }

    fn describe(&self) -> String {
        let morph = match (self.options.variant, self.kernels.subgroups) {
            (GpuVariant::Separate, true) => ", subgroup morph",
            _ => "",
        };
        format!(
            "gpu, {} ({}{morph})",
            self.ctx.describe(),
            self.options.variant
        )
    }
}
