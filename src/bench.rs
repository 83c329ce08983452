//! `facemorph bench`: candidates evaluated per second for a range of population sizes,
//! on the CPU and GPU evaluators in one run, each GPU evaluation split into its stages;
//! beside them the floor per candidate (flops of the morph and of the scatter, bytes of
//! the morphed vertices) over the device's own FMA rate, measured in the same run, so
//! each kernel's fraction of its floor shows, and the CPU's floor over the rate of
//! faer's GEMM on the morph's shape on all cores, measured in the same run; and the
//! share of a GA generation spent outside GPU work. Medians over repeats, since shared
//! machines are noisy.

use std::sync::Arc;
use std::time::Instant;

use glam::DVec3;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::eval::{CHUNK, CpuEvaluator, EvalError, Evaluator};
use crate::fit::{FitError, FitParams, PreparedPrototype, PreparedTarget, SearchSpace};
use crate::ga::{GaParams, GaProblem, run_ga};
use crate::gpu::{
    GpuContext, GpuEvaluator, GpuEvaluatorOptions, GpuVariant, PopulationKernels, StageTimes,
    measure_fma_rate,
};
use crate::mesh::{Similarity, TriMesh};
use crate::rig::Prototype;
use crate::sampling::ScatterWork;

/// One (prototype, target) set up as `fit` sets it up.
pub struct BenchCase {
    pub name: String,
    pub proto: PreparedPrototype,
    pub target: PreparedTarget,
    pub space: SearchSpace,
    pub params: FitParams,
}

impl BenchCase {
    /// `prototype` onto `target` with `params`.
    ///
    /// # Errors
    /// As the fit's preparation.
    pub fn new(
        name: &str,
        prototype: &Prototype,
        target: &TriMesh,
        params: FitParams,
    ) -> Result<BenchCase, FitError> {
        let proto = PreparedPrototype::new(prototype, params.rbf)?;
        let target = PreparedTarget::new(target, &params, &proto.framed, &proto.points)?;
        let space = SearchSpace::new(&proto, &target, &params, None)?;
        Ok(BenchCase {
            name: name.to_string(),
            proto,
            target,
            space,
            params,
        })
    }

    /// The built-in prototype onto the demo's synthetic target.
    ///
    /// # Errors
    /// As [`BenchCase::new`] (not expected for the built-in data).
    pub fn builtin() -> Result<BenchCase, FitError> {
        let p = crate::rig::prototype::builtin_prototype();
        let t = crate::synthetic::synthetic_target(
            &p.mesh,
            &crate::synthetic::Warp::default(),
            &Similarity::IDENTITY,
        );
        BenchCase::new(
            "built-in onto the demo target",
            &p,
            &t.mesh,
            FitParams::default(),
        )
    }

    /// `n` candidates as the GA makes them: every free point somewhere in its cube
    /// around the initial guess, projected onto the target.
    pub fn population(&self, n: usize, rng: &mut impl Rng) -> Vec<Vec<DVec3>> {
        let side = self.params.ga.cube * self.target.points.breadth;
        (0..n)
            .map(|_| {
                self.space
                    .free_initial
                    .iter()
                    .map(|p| {
                        let d = DVec3::new(
                            rng.random_range(-0.5..0.5),
                            rng.random_range(-0.5..0.5),
                            rng.random_range(-0.5..0.5),
                        );
                        self.target.range.project(*p + side * d)
                    })
                    .collect()
            })
            .collect()
    }

    fn cpu_evaluator(&self) -> CpuEvaluator {
        CpuEvaluator::new(
            self.space.reduced.clone(),
            self.proto.triangles.clone(),
            self.target.setup.clone(),
        )
    }
}

/// The work of one candidate, counted on the initial guess's morph.
///
/// Flop model (an FMA counts 2): morph 2·V·F·3; scatter 45 per triangle in the band
/// (three polynomial atan2), 15 per plane test (three side tests), 16 per cut (two edge
/// crossings), 14 per sample crossing (interpolation and radius); fused, each triangle
/// morphs three corners: 18·T·F more. Comparisons, atomics and index arithmetic are
/// free in this model, so the floor is optimistic: a kernel cannot reach it.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Floor {
    pub vertices: usize,
    pub triangles: usize,
    pub free_points: usize,
    pub samples: usize,
    pub work: ScatterWork,
    pub morph_flops: f64,
    pub scatter_flops: f64,
    pub fused_scatter_flops: f64,
    /// Morphed vertices written and the scatter's corner reads (16-byte vec4s); none
    /// when fused.
    pub morphed_bytes: f64,
}

impl Floor {
    pub fn of(case: &BenchCase) -> Floor {
        let r = &case.space.reduced;
        let (v, f) = (r.vertices, r.free.len());
        let t = case.proto.triangles.len();
        let mut positions = vec![DVec3::ZERO; v];
        r.apply_into(&case.space.free_initial, &mut positions);
        let work = case
            .target
            .setup
            .grid
            .scatter_work(&positions, &case.proto.triangles);
        let scatter = 45.0 * work.triangles_in_band as f64
            + 15.0 * work.plane_tests as f64
            + 16.0 * work.cuts as f64
            + 14.0 * work.crossings as f64;
        Floor {
            vertices: v,
            triangles: t,
            free_points: f,
            samples: case.target.setup.grid.len(),
            work,
            morph_flops: 6.0 * (v * f) as f64,
            scatter_flops: scatter,
            fused_scatter_flops: scatter + 18.0 * (t * f) as f64,
            morphed_bytes: 16.0 * (v + 3 * t) as f64,
        }
    }
}

/// One backend at one population size.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// "cpu", "gpu separate" or "gpu fused".
    pub backend: String,
    pub population: usize,
    pub repeats: usize,
    /// Median seconds per evaluation of the whole population.
    pub seconds: f64,
    pub candidates_per_s: f64,
    /// Median stage times (GPU only).
    pub stages: Option<StageTimes>,
    /// Floor time over measured time, per kernel (GPU only).
    pub morph_of_floor: Option<f64>,
    pub scatter_of_floor: Option<f64>,
    /// The whole candidate's floor (morph and scatter flops, fused for the fused
    /// kernel) at the evaluator's own rate (the device's FMA rate; on the CPU the GEMM
    /// rate), over the measured time per candidate.
    pub of_floor: Option<f64>,
    /// A GPU row's E against the CPU's on the same population (when the CPU ran).
    pub agreement: Option<Agreement>,
}

/// How far one evaluator's E is from the CPU's (f64, the reference) on one population.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Agreement {
    /// Largest |E − E_cpu| / E_cpu over the candidates.
    pub max_relative: f64,
    /// Candidates farther than [`AGREEMENT_TOLERANCE`] (a ray grazing an open boundary
    /// within f32 rounding can cost one sample's penalty; the tests allow one).
    pub beyond_tolerance: usize,
}

/// The relative gap the tests allow between GPU and CPU E.
pub const AGREEMENT_TOLERANCE: f64 = 1e-4;

impl Agreement {
    fn of(e: &[f64], reference: &[f64]) -> Agreement {
        let gaps = e
            .iter()
            .zip(reference)
            .map(|(a, b)| (a - b).abs() / b.abs().max(f64::MIN_POSITIVE));
        Agreement {
            max_relative: gaps.clone().fold(0.0, f64::max),
            beyond_tolerance: gaps
                .filter(|g| g.is_nan() || *g > AGREEMENT_TOLERANCE)
                .count(),
        }
    }
}

/// Where a GA's time goes with the GPU evaluator.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct GaShare {
    pub population: usize,
    pub generations: usize,
    pub total_s: f64,
    /// Inside `evaluate` (kernels, transfers, waits).
    pub evaluate_s: f64,
    /// Inside the kernels.
    pub kernels_s: f64,
    /// 1 − kernels / total: the GA's operators, the projection, uploads and waits.
    pub outside_gpu_work: f64,
    /// 1 − evaluate / total: the GA's operators and the projection alone.
    pub outside_evaluate: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub case: String,
    pub seed: u64,
    pub cpu: String,
    pub device: Option<String>,
    /// The device's f32 flop rate from `fma_probe.wgsl` (FMA = 2 flops).
    pub fma_flops_per_s: Option<f64>,
    /// faer's f32 GEMM rate on the morph's shape as the CPU evaluator runs it
    /// ([`cpu_gemm_rate`]): the CPU's floor (when the CPU ran).
    pub cpu_gemm_flops_per_s: Option<f64>,
    pub floor: Floor,
    pub rows: Vec<BenchRow>,
    pub ga: Option<GaShare>,
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub populations: Vec<usize>,
    pub repeats: usize,
    pub seed: u64,
    pub cpu: bool,
    pub variants: Vec<GpuVariant>,
    /// Population and generations of the GA whose host share is measured (0: none).
    pub ga_population: usize,
    pub ga_generations: usize,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            populations: vec![16, 64, 256, 1024, 4096, 16384],
            repeats: 5,
            seed: 1,
            cpu: true,
            variants: vec![GpuVariant::Separate, GpuVariant::Fused],
            ga_population: 1024,
            ga_generations: 10,
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn median_stages(v: &[StageTimes]) -> StageTimes {
    let m = |f: fn(&StageTimes) -> f64| median(v.iter().map(f).collect());
    StageTimes {
        upload: m(|s| s.upload),
        morph: m(|s| s.morph),
        scatter: m(|s| s.scatter),
        reduce: m(|s| s.reduce),
        readback: m(|s| s.readback),
        total: m(|s| s.total),
        chunks: v[0].chunks,
        timestamps: v[0].timestamps,
    }
}

/// Median seconds of `repeats` evaluations of `pop` after one warm-up, with the
/// evaluator's stage times when it profiles, and the warm-up's E.
fn time_evaluations<E: Evaluator>(
    ev: &mut E,
    pop: &[Vec<DVec3>],
    repeats: usize,
    profile: impl Fn(&E) -> Option<StageTimes>,
) -> Result<(f64, Option<StageTimes>, Vec<f64>), EvalError> {
    let errors = ev.evaluate(pop)?;
    let mut secs = Vec::with_capacity(repeats);
    let mut stages = Vec::new();
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        ev.evaluate(pop)?;
        secs.push(t.elapsed().as_secs_f64());
        stages.extend(profile(ev));
    }
    let stages = (!stages.is_empty()).then(|| median_stages(&stages));
    Ok((median(secs), stages, errors))
}

/// A GPU evaluator that adds up where its time went.
struct Tally {
    inner: GpuEvaluator,
    evaluate_s: f64,
    kernels_s: f64,
}

impl Evaluator for Tally {
    fn evaluate(&mut self, population: &[Vec<DVec3>]) -> Result<Vec<f64>, EvalError> {
        let t = Instant::now();
        let e = self.inner.evaluate(population)?;
        self.evaluate_s += t.elapsed().as_secs_f64();
        self.kernels_s += self.inner.last_profile().map_or(0.0, |p| p.kernels());
        Ok(e)
    }

    fn describe(&self) -> String {
        self.inner.describe()
    }
}

/// Runs the benchmark; `log` hears each finished measurement.
///
/// # Errors
/// Evaluator and device errors.
pub fn run_bench(
    case: &BenchCase,
    gpu: Option<Arc<GpuContext>>,
    opts: &BenchOptions,
    log: &mut dyn FnMut(&str),
) -> Result<BenchReport, EvalError> {
    let floor = Floor::of(case);
    let kernels = match &gpu {
        Some(ctx) => Some(Arc::new(PopulationKernels::new(ctx)?)),
        None => None,
    };
    let fma = match &gpu {
        Some(ctx) => {
            let rate = measure_fma_rate(ctx, 2048, 5)?;
            log(&format!("fma probe: {:.1} GFLOP/s", rate * 1e-9));
            Some(rate)
        }
        None => None,
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(opts.seed);
    let mut rows = Vec::new();
    let make_gpu = |variant| -> Result<GpuEvaluator, EvalError> {
        let (ctx, kernels) = (
            gpu.as_ref().expect("gpu"),
            kernels.as_ref().expect("kernels"),
        );
        Ok(GpuEvaluator::new(
            ctx.clone(),
            kernels.clone(),
            &case.space.reduced,
            &case.proto.triangles,
            &case.target.setup,
            GpuEvaluatorOptions {
                variant,
                profile: true,
                ..Default::default()
            },
        )?)
    };
    let mut gpus: Vec<GpuEvaluator> = match &gpu {
        Some(_) => opts
            .variants
            .iter()
            .map(|&v| make_gpu(v))
            .collect::<Result<_, _>>()?,
        None => Vec::new(),
    };
    let mut cpu = case.cpu_evaluator();
    let gemm = if opts.cpu {
        let rate = cpu_gemm_rate(&cpu, 1024, opts.repeats.max(3));
        log(&format!("cpu gemm: {:.1} GFLOP/s (faer, f32)", rate * 1e-9));
        Some(rate)
    } else {
        None
    };
    for &p in &opts.populations {
        let pop = case.population(p, &mut rng);
        let mut reference = None;
        if opts.cpu {
            let (s, _, e) = time_evaluations(&mut cpu, &pop, opts.repeats, |_| None)?;
            reference = Some(e);
            rows.push(BenchRow {
                backend: "cpu".into(),
                population: p,
                repeats: opts.repeats,
                seconds: s,
                candidates_per_s: p as f64 / s,
                stages: None,
                morph_of_floor: None,
                scatter_of_floor: None,
                of_floor: gemm
                    .map(|rate| (floor.morph_flops + floor.scatter_flops) / rate / (s / p as f64)),
                agreement: None,
            });
            log(&format!("cpu P={p}: {:.0} candidates/s", p as f64 / s));
        } else if !gpus.is_empty() {
            // Untimed, so every GPU figure is checked: a kernel that skips work looks
            // fast (a morph that left three candidates in four unmorphed measured 3.6×
            // faster on lavapipe in session 13).
            reference = Some(cpu.evaluate(&pop)?);
        }
        for ev in &mut gpus {
            let variant = ev.variant();
            let (s, stages, e) =
                time_evaluations(ev, &pop, opts.repeats, GpuEvaluator::last_profile)?;
            let agreement = reference.as_ref().map(|r| Agreement::of(&e, r));
            let stages = stages.expect("a profiling evaluator");
            let rate = fma.expect("fma rate");
            let per = |t: f64| t / p as f64;
            let (morph_of_floor, scatter_of_floor, whole) = match variant {
                GpuVariant::Separate => (
                    Some(floor.morph_flops / rate / per(stages.morph)),
                    Some(floor.scatter_flops / rate / per(stages.scatter)),
                    floor.morph_flops + floor.scatter_flops,
                ),
                GpuVariant::Fused => (
                    None,
                    Some(floor.fused_scatter_flops / rate / per(stages.scatter)),
                    floor.fused_scatter_flops,
                ),
            };
            rows.push(BenchRow {
                backend: format!("gpu {variant}"),
                population: p,
                repeats: opts.repeats,
                seconds: s,
                candidates_per_s: p as f64 / s,
                stages: Some(stages),
                morph_of_floor,
                scatter_of_floor,
                of_floor: Some(whole / rate / per(s)),
                agreement,
            });
            log(&format!(
                "gpu {variant} P={p}: {:.0} candidates/s",
                p as f64 / s
            ));
        }
    }
    let ga = match (&gpu, opts.ga_population > 0 && opts.ga_generations > 0) {
        (Some(_), true) => {
            let variant = opts.variants.first().copied().unwrap_or_default();
            let mut tally = Tally {
                inner: make_gpu(variant)?,
                evaluate_s: 0.0,
                kernels_s: 0.0,
            };
            let project = |q: DVec3| case.target.range.project(q);
            let problem = GaProblem {
                initial: case.space.free_initial.clone(),
                cube_side: case.params.ga.cube * case.target.points.breadth,
                project: &project,
            };
            let params = GaParams {
                population: opts.ga_population,
                generations: opts.ga_generations,
                stagnation: usize::MAX,
                seed: opts.seed,
                ..case.params.ga
            };
            let t = Instant::now();
            let r = run_ga(&problem, &params, &mut tally, &mut |_| {})?;
            let total = t.elapsed().as_secs_f64();
            let share = GaShare {
                population: opts.ga_population,
                generations: r.history.len().saturating_sub(1),
                total_s: total,
                evaluate_s: tally.evaluate_s,
                kernels_s: tally.kernels_s,
                outside_gpu_work: 1.0 - tally.kernels_s / total,
                outside_evaluate: 1.0 - tally.evaluate_s / total,
            };
            log(&format!(
                "GA at P={}: {:.0}% of the time outside GPU kernels",
                share.population,
                100.0 * share.outside_gpu_work
            ));
            Some(share)
        }
        _ => None,
    };
    Ok(BenchReport {
        case: case.name.clone(),
        seed: opts.seed,
        cpu: cpu.describe(),
        device: gpu.as_ref().map(|c| c.describe()),
        fma_flops_per_s: fma,
        cpu_gemm_flops_per_s: gemm,
        floor,
        rows,
        ga,
    })
}

/// faer's GEMM rate (flops/s, f32, all cores) on the morph's shape as `cpu` runs it:
/// chunks of [`CHUNK`] candidates' free points (3·CHUNK × #free) times the operator's
/// transpose (#free × #V), added onto a #V-column output, each product sequential, the
/// chunks on all cores; the median over `repeats` passes over `candidates` candidates.
pub fn cpu_gemm_rate(cpu: &CpuEvaluator, candidates: usize, repeats: usize) -> f64 {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, Mat, Par};
    use rayon::prelude::*;
    let a = cpu.operator();
    let (v, k, rows) = (a.nrows(), a.ncols(), 3 * CHUNK);
    let chunks = candidates.div_ceil(CHUNK).max(1);
    let b = Mat::from_fn(rows, k, |i, j| ((i * 31 + j * 17) % 97) as f32 / 97.0);
    let pass = || {
        (0..chunks).into_par_iter().for_each_init(
            || Mat::<f32>::zeros(rows, v),
            |c, _| {
                matmul(
                    c.as_mut(),
                    Accum::Add,
                    b.as_ref(),
                    a.transpose(),
                    1.0,
                    Par::Seq,
                );
                std::hint::black_box(&*c);
            },
        )
    };
    pass(); // a warm-up
    let secs: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let t = Instant::now();
            pass();
            t.elapsed().as_secs_f64()
        })
        .collect();
    2.0 * (v * k * rows * chunks) as f64 / median(secs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_counts_the_candidates_past_the_tolerance() {
        let cpu = [100.0, 200.0, 300.0, 400.0];
        let gpu = [100.0, 200.0 * (1.0 + 5e-5), 300.0 * (1.0 + 3e-4), f64::NAN];
        let a = Agreement::of(&gpu, &cpu);
        // One candidate over by 3e-4, one NaN (a gap that is no number is past it).
        assert_eq!(a.beyond_tolerance, 2);
        assert!((a.max_relative - 3e-4).abs() < 1e-9, "{}", a.max_relative);
        let same = Agreement::of(&cpu, &cpu);
        assert_eq!((same.beyond_tolerance, same.max_relative), (0, 0.0));
    }
}
