//! The GPU population evaluator against the CPU one, on lavapipe in CI: populations
//! drawn fresh each run (the seed is printed), outputs poisoned before each dispatch,
//! P = 1, 63, 64, 1000 and a P that is split into chunks, both variants; oversize
//! requests and a lost device are reported clearly.

use std::sync::{Arc, OnceLock};

use facemorph::bench::BenchCase;
use facemorph::eval::{CpuEvaluator, Evaluator};
use facemorph::gpu::{
    GpuContext, GpuError, GpuEvaluator, GpuEvaluatorOptions, GpuVariant, PopulationKernels,
};
use facemorph::mesh::Similarity;
use facemorph::rig::prototype::builtin_prototype;
use facemorph::synthetic::{Warp, synthetic_target};
use glam::DVec3;
use rand::{Rng, SeedableRng};

use crate::support::gpu_or_skip;

/// The built-in prototype set up on the demo's synthetic target, as `fit` sets it up
/// (the case `facemorph bench` measures).
pub fn case() -> &'static BenchCase {
    static CASE: OnceLock<BenchCase> = OnceLock::new();
    CASE.get_or_init(|| BenchCase::builtin().unwrap())
}

/// `n` candidates as the GA makes them: each free point somewhere in its cube around
/// the initial guess, projected onto the target.
pub fn population(rng: &mut impl Rng, n: usize) -> Vec<Vec<DVec3>> {
    case().population(n, rng)
}

fn cpu() -> CpuEvaluator {
    let c = case();
    CpuEvaluator::new(
        c.space.reduced.clone(),
        c.proto.triangles.clone(),
        c.target.setup.clone(),
    )
}

pub fn gpu(ctx: &Arc<GpuContext>, options: GpuEvaluatorOptions) -> Result<GpuEvaluator, GpuError> {
    gpu_with(ctx, Arc::new(PopulationKernels::new(ctx)?), options)
}

fn gpu_with(
    ctx: &Arc<GpuContext>,
    kernels: Arc<PopulationKernels>,
    options: GpuEvaluatorOptions,
) -> Result<GpuEvaluator, GpuError> {
    let c = case();
    GpuEvaluator::new(
        ctx.clone(),
        kernels,
        &c.space.reduced,
        &c.proto.triangles,
        &c.target.setup,
        options,
    )
}

/// Largest relative difference, asserted below `tol` on every candidate but at most
/// one per call, which may differ by one sample's worth: a ray passing within f32
/// rounding of an open boundary edge (the lip slit, the neck) can find the surface in
/// one precision and miss it in the other (exactly one penalty apart; seen about once
/// in ten runs of this file), or differ by under 5% without being a penalty apart: a
/// random candidate that folds the morph can give a plane's cut curve a low point
/// within f32 rounding of a sample height, which the ray then touches in one precision
/// and passes under in the other, so the sample's outermost crossing is another one
/// (traced in session 12, seed 2292326108236124595 in the chunked test: candidate 72,
/// plane 15, the lowest height, 5.7e-7 below the curve's low point, r 5.97 on the GPU
/// and 5.46 in f64, E 1.4% apart; fits do not fold like that). How far apart that
/// leaves E depends on how far the other crossing lies: seed 6739094198142105447 in
/// the chunked test put candidate 193 9.3% apart (GPU 92.91, CPU 84.97; CI, session
/// 25), so the one odd candidate may be up to a quarter apart; a wrong kernel or chunk
/// is off on many candidates, or by orders of magnitude (17169 against 132, session 13).
fn assert_agree(gpu: &[f64], cpu: &[f64], tol: f64, what: &str) -> f64 {
    assert_eq!(gpu.len(), cpu.len(), "{what}");
    let penalty = case().target.setup.penalty;
    let mut worst: f64 = 0.0;
    let mut odd = 0;
    for (i, (g, c)) in gpu.iter().zip(cpu).enumerate() {
        let rel = (g - c).abs() / c.abs().max(1e-12);
        let flipped = ((g - c).abs() - penalty).abs() / c.abs().max(1e-12) <= tol;
        if rel > tol && (flipped || rel < 0.25) {
            odd += 1;
            eprintln!(
                "{what}: candidate {i}: one sample apart (GPU {g}, CPU {c}, relative {rel:.2e})"
            );
            continue;
        }
        assert!(
            rel <= tol,
            "{what}: candidate {i}: GPU {g} CPU {c} (relative {rel:.2e})"
        );
        worst = worst.max(rel);
    }
    assert!(odd <= 1, "{what}: {odd} candidates with a sample apart");
    worst
}

/// A fresh seed each run (printed), or `FACEMORPH_TEST_SEED` to rerun one.
fn seeded() -> (u64, rand::rngs::StdRng) {
    let seed: u64 = std::env::var("FACEMORPH_TEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(rand::random);
    eprintln!("seed {seed}");
    (seed, rand::rngs::StdRng::seed_from_u64(seed))
}

#[test]
fn the_cpu_evaluators_batched_f32_errors_equal_the_f64_reference() {
    // 37 candidates: two chunks of the GEMM and a part chunk. The reference morphs each
    // alone in f64 with the operator's scalar loop and scatters it with the scalar
    // scatter (`error_of`); the evaluator does both in f32 for 16 at a time. E within
    // 1e-4 relative, as the GPU's (the same allowance for one grazing candidate).
    let (_, mut rng) = seeded();
    let pop = population(&mut rng, 37);
    let mut ev = cpu();
    let batched = ev.evaluate(&pop).unwrap();
    let c = case();
    let nv = c.space.reduced.vertices;
    let (mut pos, mut samples) = (vec![DVec3::ZERO; nv], vec![0.0; c.target.setup.grid.len()]);
    let mut scratch = facemorph::sampling::ScatterScratch::default();
    let alone: Vec<f64> = pop
        .iter()
        .map(|cand| ev.error_of(cand, &mut pos, &mut samples, &mut scratch))
        .collect();
    let worst = assert_agree(&batched, &alone, 1e-4, "cpu f32 against f64");
    eprintln!("worst relative gap {worst:.2e}");
}

#[test]
fn gpu_errors_equal_cpu_errors_on_fresh_populations() {
    let Some(ctx) = gpu_or_skip() else { return };
    let ctx = Arc::new(ctx);
    let (seed, mut rng) = seeded();
    let mut cpu = cpu();
    // Both morphs where the device has subgroups, and both variants.
    let plain = Arc::new(PopulationKernels::with_subgroups(&ctx, false).unwrap());
    let auto = Arc::new(PopulationKernels::new(&ctx).unwrap());
    let mut runs = vec![
        (plain.clone(), GpuVariant::Separate),
        (plain, GpuVariant::Fused),
    ];
    if auto.subgroups {
        runs.push((auto, GpuVariant::Separate));
    }
    for (kernels, variant) in runs {
        let sub = kernels.subgroups;
        let mut ev = gpu_with(
            &ctx,
            kernels,
            GpuEvaluatorOptions {
                variant,
                poison: true,
                ..Default::default()
            },
        )
        .unwrap();
        let variant = format!("{variant}{}", if sub { " (subgroups)" } else { "" });
        // Sizes in a changing order, so buffers made for one size serve the next.
        for n in [63usize, 1, 1000, 64] {
            let pop = population(&mut rng, n);
            let g = ev.evaluate(&pop).unwrap();
            let c = cpu.evaluate(&pop).unwrap();
            let worst = assert_agree(&g, &c, 1e-4, &format!("{variant} P={n} seed {seed}"));
            eprintln!("{variant} P={n}: worst relative difference {worst:.2e}");
            // The errors are real: candidates differ, and none is a penalty-only E.
            let spread = c.iter().cloned().fold(f64::MIN, f64::max)
                - c.iter().cloned().fold(f64::MAX, f64::min);
            assert!(n == 1 || spread > 0.0, "{variant} P={n}: all E equal");
        }
    }
}

#[test]
fn planes_all_round_the_head_agree_on_both_evaluators_and_the_reference() {
    // With planes at ±180° the triangles along the back seam meet planes on one side
    // of the seam or both: the cull's cases that front planes never reach. The CPU's
    // lock-step scatter and the WGSL scatter must both agree with the f64 reference
    // (whose cull `culling_planes_by_angle_changes_no_sample` holds to no cull at all,
    // on a full turn).
    let p = builtin_prototype();
    let t = synthetic_target(&p.mesh, &Warp::default(), &Similarity::IDENTITY);
    let mut params = facemorph::fit::FitParams::default();
    params.sampling.alpha_max_deg = 180.0;
    params.sampling.planes = 48;
    let case = BenchCase::new("all round", &p, &t.mesh, params).unwrap();
    let (_, mut rng) = seeded();
    let pop = case.population(40, &mut rng);
    let mut cpu = CpuEvaluator::new(
        case.space.reduced.clone(),
        case.proto.triangles.clone(),
        case.target.setup.clone(),
    );
    let nv = case.space.reduced.vertices;
    let (mut pos, mut samples) = (
        vec![DVec3::ZERO; nv],
        vec![0.0; case.target.setup.grid.len()],
    );
    let mut scratch = facemorph::sampling::ScatterScratch::default();
    let reference: Vec<f64> = pop
        .iter()
        .map(|c| cpu.error_of(c, &mut pos, &mut samples, &mut scratch))
        .collect();
    let lanes = cpu.evaluate(&pop).unwrap();
    assert_agree(&lanes, &reference, 1e-4, "cpu lanes, planes all round");
    let Some(ctx) = gpu_or_skip() else { return };
    let ctx = Arc::new(ctx);
    let mut gpu = GpuEvaluator::new(
        ctx.clone(),
        Arc::new(PopulationKernels::new(&ctx).unwrap()),
        &case.space.reduced,
        &case.proto.triangles,
        &case.target.setup,
        GpuEvaluatorOptions::default(),
    )
    .unwrap();
    let g = gpu.evaluate(&pop).unwrap();
    assert_agree(&g, &reference, 1e-4, "gpu, planes all round");
}

#[test]
fn a_population_larger_than_one_binding_is_evaluated_in_chunks() {
    let Some(ctx) = gpu_or_skip() else { return };
    let ctx = Arc::new(ctx);
    let (seed, mut rng) = seeded();
    let c = case();
    // Room for 96 candidates' morphed vertices per binding.
    let limit = 96 * c.proto.framed.positions.len() as u64 * 16;
    let mut ev = gpu(
        &ctx,
        GpuEvaluatorOptions {
            binding_limit: Some(limit),
            poison: true,
            profile: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(ev.max_chunk(), 96);
    let pop = population(&mut rng, 250);
    let g = ev.evaluate(&pop).unwrap();
    assert_eq!(ev.last_profile().unwrap().chunks, 3);
    let cpu = cpu().evaluate(&pop).unwrap();
    assert_agree(&g, &cpu, 1e-4, &format!("chunked, seed {seed}"));
}

#[test]
fn one_candidate_larger_than_a_binding_is_refused_clearly() {
    let Some(ctx) = gpu_or_skip() else { return };
    let ctx = Arc::new(ctx);
    let e = gpu(
        &ctx,
        GpuEvaluatorOptions {
            binding_limit: Some(1024),
            ..Default::default()
        },
    )
    .err()
    .expect("refused");
    assert!(matches!(e, GpuError::TooLarge { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("one candidate") && msg.contains("1024"),
        "{msg}"
    );
}

#[test]
fn a_lost_device_is_reported_as_lost() {
    let Some(ctx) = gpu_or_skip() else { return };
    let ctx = Arc::new(ctx);
    let (_, mut rng) = seeded();
    let mut ev = gpu(&ctx, GpuEvaluatorOptions::default()).unwrap();
    let pop = population(&mut rng, 8);
    assert_eq!(ev.evaluate(&pop).unwrap().len(), 8);
    ctx.device.destroy();
    let e = ev.evaluate(&pop).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("lost"), "{msg}");
}

#[test]
fn profiling_splits_the_time_into_stages() {
    let Some(ctx) = gpu_or_skip() else { return };
    let ctx = Arc::new(ctx);
    let (_, mut rng) = seeded();
    let mut ev = gpu(
        &ctx,
        GpuEvaluatorOptions {
            profile: true,
            ..Default::default()
        },
    )
    .unwrap();
    ev.evaluate(&population(&mut rng, 64)).unwrap();
    let t = ev.last_profile().unwrap();
    assert!(t.morph > 0.0 && t.scatter > 0.0 && t.reduce > 0.0, "{t:?}");
    assert!(t.kernels() + t.upload <= t.total * 1.05, "{t:?}");
}

#[test]
fn gpu_and_cpu_fits_with_one_seed_end_at_the_same_solution() {
    use facemorph::eval::Backend;
    use facemorph::fit::fit;
    let Some(ctx) = gpu_or_skip() else { return };
    let ctx = Arc::new(ctx);
    let p = builtin_prototype();
    let t = synthetic_target(&p.mesh, &Warp::default(), &Similarity::IDENTITY);
    let params = crate::support::quick(11);
    let gpu = Backend::Gpu {
        kernels: Arc::new(PopulationKernels::new(&ctx).unwrap()).into(),
        ctx,
        options: GpuEvaluatorOptions::default(),
        race: false,
    };
    let a = fit(&p, &t.mesh, &params, &Backend::Cpu, &mut |_| {}).unwrap();
    let b = fit(&p, &t.mesh, &params, &gpu, &mut |_| {}).unwrap();
    assert!(b.evaluator.starts_with("gpu"), "{}", b.evaluator);
    let same_points = a.ga.best == b.ga.best;
    let gap = (a.error_e.1 - b.error_e.1).abs() / a.error_e.1;
    eprintln!(
        "cpu E {} gpu E {} (relative gap {gap:.2e}); same best points: {same_points}; generations {} / {}",
        a.error_e.1,
        b.error_e.1,
        a.ga.history.len(),
        b.ga.history.len()
    );
    let worst =
        a.ga.best
            .iter()
            .zip(&b.ga.best)
            .map(|(x, y)| x.distance(*y))
            .fold(0.0, f64::max);
    eprintln!("largest difference of a best point: {worst}");
    // On lavapipe the f32 errors rank every tournament as the f64 ones do, so both
    // fits take the same path; where float order differs (another adapter) the bound
    // is 1% of E.
    assert!(
        same_points || gap < 0.01,
        "cpu and gpu fits ended apart: E gap {gap:.2e}, best points {worst} apart"
    );
}

#[test]
fn auto_on_a_software_adapter_races_the_two_evaluators_and_says_which_won() {
    use facemorph::eval::{Backend, BackendChoice};
    use facemorph::fit::fit;
    use facemorph::gpu::{AdapterChoice, GpuOptions};
    let Some(ctx) = gpu_or_skip() else { return };
    if !ctx.is_cpu() {
        eprintln!(
            "skipped: the adapter is hardware ({}): auto does not race",
            ctx.describe()
        );
        return;
    }
    let opts = GpuOptions {
        adapter: AdapterChoice::PreferCpu,
        ..GpuOptions::default()
    };
    let (auto, note) =
        Backend::open(BackendChoice::Auto, &opts, GpuEvaluatorOptions::default()).unwrap();
    assert!(note.is_none());
    assert!(
        auto.describe().contains("raced against the cpu"),
        "{}",
        auto.describe()
    );
    let p = builtin_prototype();
    let t = synthetic_target(&p.mesh, &Warp::default(), &Similarity::IDENTITY);
    let params = crate::support::quick(11);
    let raced = fit(&p, &t.mesh, &params, &auto, &mut |_| {}).unwrap();
    // The report names the winner first and both rates.
    let e = &raced.evaluator;
    assert!(
        e.contains("(auto: ") && e.contains("candidates/s against"),
        "{e}"
    );
    let cpu_won = e.starts_with("cpu");
    assert!(cpu_won || e.starts_with("gpu"), "{e}");
    // While racing the CPU answers, and after it the winner: with the CPU winning, the
    // fit is the CPU's bit for bit.
    if cpu_won {
        let cpu = fit(&p, &t.mesh, &params, &Backend::Cpu, &mut |_| {}).unwrap();
        assert_eq!(raced.ga.best, cpu.ga.best);
    }
    // A GA too short to repay a race gets the CPU evaluator without one, and says so.
    let mut short = params;
    short.ga.generations = facemorph::eval::RACE_MIN_GENERATIONS - 1;
    let unraced = fit(&p, &t.mesh, &short, &auto, &mut |_| {}).unwrap();
    let e = &unraced.evaluator;
    assert!(
        e.starts_with("cpu") && e.contains("too short to repay a race"),
        "{e}"
    );
    let cpu = fit(&p, &t.mesh, &short, &Backend::Cpu, &mut |_| {}).unwrap();
    assert_eq!(unraced.ga.best, cpu.ga.best);
}
