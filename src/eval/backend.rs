//! Which evaluator a fit uses. Opened once and shared by every fit of a run, so the
//! GPU device and its compiled kernels are made once.

use std::sync::{Arc, OnceLock};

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
    /// report says which, at what rates), or the CPU alone where the GA is too short
    /// to repay a race (under 16 generations, as from the dense stage's points); with
    /// no adapter, the CPU.
    #[default]
    Auto,
    Gpu,
    Cpu,
}

/// The shortest GA that races a software adapter against the CPU evaluator (auto).
/// The race evaluates its first [`super::race::RACE_ROUNDS`] generations on both, the
/// adapter's first with its set-up; lavapipe, on the same cores, has reached 0.7× the
/// CPU evaluator here (docs/gpu-evaluator.md), so a short GA cannot win back what
/// racing costs. The default GA from the dense stage's points runs 10; the search from
/// the overlay 50.
pub const RACE_MIN_GENERATIONS: usize = 16;

/// The CPU evaluator where auto chose it without a race, saying why.
struct Unraced {
    cpu: CpuEvaluator,
    why: String,
}

impl Evaluator for Unraced {
    fn evaluate(&mut self, population: &[Vec<glam::DVec3>]) -> Result<Vec<f64>, EvalError> {
        self.cpu.evaluate(population)
    }

    fn describe(&self) -> String {
        format!("{} ({})", self.cpu.describe(), self.why)
    }
}

/// An opened evaluator backend.
pub enum Backend {
    Cpu,
    Gpu {
        ctx: Arc<GpuContext>,
        /// Compiled for the first GPU evaluator, so a run that auto gives the CPU (a
        /// short GA on lavapipe) does not compile them.
        kernels: OnceLock<Arc<PopulationKernels>>,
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
            let race = choice == BackendChoice::Auto && ctx.is_cpu();
            let kernels = OnceLock::new();
            // On a hardware adapter (or when asked for) the kernels are compiled now,
            // so a kernel that does not build is reported before any fit starts.
            if !race {
                let _ = kernels.set(Arc::new(PopulationKernels::new(&ctx)?));
            }
            Ok(Backend::Gpu {
                race,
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

    /// The evaluator of one fit whose GA runs `generations` generations. On a software
    /// adapter (auto), a GA shorter than [`RACE_MIN_GENERATIONS`] gets the CPU evaluator
    /// without a race, which it could not repay.
    ///
    /// # Errors
    /// GPU errors (a candidate too large for the device, a lost device).
    pub fn evaluator(
        &self,
        morph: Arc<ReducedMorph>,
        triangles: Arc<Vec<[u32; 3]>>,
        setup: Arc<SamplingSetup>,
        generations: usize,
    ) -> Result<Box<dyn Evaluator>, EvalError> {
        Ok(match self {
            Backend::Cpu => Box::new(CpuEvaluator::new(morph, triangles, setup)),
            Backend::Gpu {
                ctx, race: true, ..
            } if generations < RACE_MIN_GENERATIONS => Box::new(Unraced {
                cpu: CpuEvaluator::new(morph, triangles, setup),
                why: format!(
                    "auto: {} is a software adapter, and a GA of {generations} generations \
                         is too short to repay a race",
                    ctx.describe()
                ),
            }),
            Backend::Gpu {
                ctx,
                kernels,
                options,
                race,
            } => {
                // Not compiled yet only under auto on a software adapter, where a
                // kernel that does not build leaves the fit to the CPU, as auto does
                // when no adapter opens.
                let kernels = match kernels.get() {
                    Some(k) => k.clone(),
                    None => match PopulationKernels::new(ctx) {
                        Ok(k) => kernels.get_or_init(|| Arc::new(k)).clone(),
                        Err(e) => {
                            return Ok(Box::new(Unraced {
                                cpu: CpuEvaluator::new(morph, triangles, setup),
                                why: format!("auto: the GPU kernels did not build: {e}"),
                            }));
                        }
                    },
                };
                let gpu = Box::new(GpuEvaluator::new(
                    ctx.clone(),
                    kernels,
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
