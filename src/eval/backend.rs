//! Which evaluator a fit uses. Opened once and shared by every fit of a run, so the
//! GPU device and its compiled kernels are made once.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::{CpuEvaluator, EvalError, Evaluator, Race};
use crate::gpu::{
    GpuContext, GpuError, GpuEvaluator, GpuEvaluatorOptions, GpuOptions, PopulationKernels,
};
use crate::rbf::ReducedMorph;
use crate::sampling::SamplingSetup;

/// The `--backend` flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// The GPU when a hardware adapter opens; on a software one (lavapipe), each fit's
    /// first generations race the two evaluators and the faster does the rest (the
    /// report says which, at what rates); with no adapter, the CPU.
    #[default]
    Auto,
    Gpu,
    Cpu,
}

/// An opened evaluator backend.
pub enum Backend {
    Cpu,
    Gpu {
        ctx: Arc<GpuContext>,
        kernels: Arc<PopulationKernels>,
        options: GpuEvaluatorOptions,
        /// Auto on a software adapter: race it against the CPU evaluator.
        race: bool,
    },
}

impl Backend {
    /// Opens what `choice` asks for. With `Auto` and no usable adapter it falls back to
    /// the CPU and returns the reason as a note for the user.
    ///
    /// # Errors
    /// With `Gpu`, why no GPU could be opened.
    pub fn open(
        choice: BackendChoice,
        gpu: &GpuOptions,
        options: GpuEvaluatorOptions,
    ) -> Result<(Backend, Option<String>), GpuError> {
        let open = || -> Result<Backend, GpuError> {
            let ctx = Arc::new(GpuContext::new(gpu)?);
            let kernels = Arc::new(PopulationKernels::new(&ctx)?);
            Ok(Backend::Gpu {
                race: choice == BackendChoice::Auto && ctx.is_cpu(),
                ctx,
                kernels,
                options: options.clone(),
            })
        };
        match choice {
            BackendChoice::Cpu => Ok((Backend::Cpu, None)),
            BackendChoice::Gpu => Ok((open()?, None)),
            BackendChoice::Auto => match open() {
                Ok(b) => Ok((b, None)),
                Err(e) => Ok((Backend::Cpu, Some(format!("evaluating on the CPU: {e}")))),
            },
        }
    }

    /// The evaluator of one fit.
    ///
    /// # Errors
    /// GPU errors (a candidate too large for the device, a lost device).
    pub fn evaluator(
        &self,
        morph: Arc<ReducedMorph>,
        triangles: Arc<Vec<[u32; 3]>>,
        setup: Arc<SamplingSetup>,
    ) -> Result<Box<dyn Evaluator>, EvalError> {
        Ok(match self {
            Backend::Cpu => Box::new(CpuEvaluator::new(morph, triangles, setup)),
            Backend::Gpu {
                ctx,
                kernels,
                options,
                race,
            } => {
                let gpu = Box::new(GpuEvaluator::new(
                    ctx.clone(),
                    kernels.clone(),
                    &morph,
                    &triangles,
                    &setup,
                    options.clone(),
                )?);
                if *race {
                    let cpu = Box::new(CpuEvaluator::new(morph, triangles, setup));
                    Box::new(Race::new(cpu, gpu))
                } else {
                    gpu
                }
            }
        })
    }

    /// One line for reports: the CPU's threads, or the adapter with its driver.
    pub fn describe(&self) -> String {
        match self {
            Backend::Cpu => format!("cpu, {} threads", rayon::current_num_threads()),
            Backend::Gpu {
                ctx, options, race, ..
            } => {
                let race = if *race {
                    ", raced against the cpu per fit"
                } else {
                    ""
                };
                format!("gpu, {} ({}){race}", ctx.describe(), options.variant)
            }
        }
    }
}
