//! `facemorph sweep`: the GA studied on one target. Every (population, projection,
//! seed) runs at the same budget; all runs share the prepared prototype and target and
//! the evaluator backend (GPU device and kernels). Each run is a pure function of its
//! settings and seed, so a sweep is reproducible.

use std::fmt::Write as _;

use anyhow::{Context, Result};

use super::args::SweepArgs;
use super::commands::{
    convention, fit_params, load_prototype, open_backend, truth_from_correspondence,
};
use crate::fit::{PreparedPrototype, PreparedTarget, fit_prepared};
use crate::ga::Projection;
use crate::mesh::{LoadOptions, Similarity, load_obj};
use crate::render::{Curve, lines_plot};

pub fn sweep(a: &SweepArgs) -> Result<()> {
    let (proto, _) = load_prototype(a.prototype.as_deref())?;
    let (target, target_name) = match &a.target {
        Some(t) => (
            load_obj(t, &LoadOptions::default())
                .with_context(|| format!("reading target mesh {}", t.display()))?
                .0,
            t.display().to_string(),
        ),
        None => (
            crate::synthetic::synthetic_target(
                &proto.mesh,
                &crate::synthetic::Warp::default(),
                &Similarity::IDENTITY,
            )
            .mesh,
            "demo target".to_string(),
        ),
    };
    let truth = match &a.correspondence {
        Some(c) => Some(truth_from_correspondence(
            c,
            &target,
            proto.mesh.vertex_count(),
        )?),
        None => None,
    };
    let face = proto.rig.region_mask("face");
    let base = fit_params(&a.search, convention(&a.frame)?);
    let prepared = PreparedPrototype::new(&proto, base.rbf)?;
    let tgt = PreparedTarget::new(&target, &base, &prepared.framed, &prepared.points)?;
    let backend = open_backend(&a.search)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut csv = String::from(
        "population,projection,seed,generations,evaluations,seconds,initial_e,final_e,face_mean_mm\n",
    );
    let mut runs = Vec::new();
    let total = a.populations.len() * a.projections.len() * a.seeds.len();
    for &pop in &a.populations {
        for &projection in &a.projections {
            for &seed in &a.seeds {
                let mut params = base;
                params.ga.population = pop;
                params.ga.projection = projection;
                params.ga.seed = seed;
                if let Some(e) = a.evaluations {
                    params.ga.generations = e.div_ceil(pop.max(1)).max(1);
                    params.ga.stagnation = usize::MAX;
                }
                if let Some(s) = a.seconds {
                    params.ga.time_limit = Some(s);
                    params.ga.generations = usize::MAX / 2;
                    params.ga.stagnation = usize::MAX;
                }
                let t = std::time::Instant::now();
                let r = fit_prepared(&prepared, &tgt, &params, &backend, &mut |_| {})?;
                let secs = t.elapsed().as_secs_f64();
                let face_mm = match (&truth, &face) {
                    (Some(gt), Some(f)) => {
                        let s = crate::score::score(&r.morphed.positions, gt, f, None, &target);
                        format!("{:.4}", 10.0 * s.face_mean)
                    }
                    _ => String::new(),
                };
                let proj = format!("{projection:?}").to_lowercase();
                writeln!(
                    csv,
                    "{pop},{proj},{seed},{},{},{secs:.3},{},{},{face_mm}",
                    r.ga.history.len().saturating_sub(1),
                    r.ga.evaluations,
                    r.error_e.0,
                    r.error_e.1
                )?;
                eprintln!(
                    "[{}/{total}] P={pop} {proj} seed {seed}: E {:.4} after {} evaluations, {secs:.1} s",
                    runs.len() + 1,
                    r.error_e.1,
                    r.ga.evaluations
                );
                runs.push((pop, projection, seed, r.ga.history.clone(), r.error_e.1));
            }
        }
    }
    std::fs::write(a.out.join("runs.csv"), csv)?;
    let color = |p: Projection| match p {
        Projection::Replace => (200, 40, 40),
        Projection::Evaluate => (40, 60, 200),
        Projection::None => (60, 60, 60),
    };
    // Fig. 7 across runs: best objective against evaluations.
    let curves: Vec<Curve> = runs
        .iter()
        .map(|(pop, proj, seed, hist, _)| Curve {
            label: if *seed == a.seeds[0] && *pop == a.populations[0] {
                format!("{proj:?}").to_lowercase()
            } else {
                String::new()
            },
            color: color(*proj),
            points: hist
                .iter()
                .map(|g| (g.evaluations as f64, g.best))
                .collect(),
        })
        .collect();
    lines_plot(
        &curves,
        &format!("best objective, every run ({target_name})"),
        "evaluations",
        "best objective",
        720,
        440,
    )
    .map_err(anyhow::Error::msg)?
    .save(a.out.join("convergence.png"))?;
    // Final E against population: mean over seeds, and the lowest and highest.
    let mut finals = Vec::new();
    for &proj in &a.projections {
        let stats: Vec<(f64, f64, f64, f64)> = a
            .populations
            .iter()
            .map(|&p| {
                let e: Vec<f64> = runs
                    .iter()
                    .filter(|r| r.0 == p && r.1 == proj)
                    .map(|r| r.4)
                    .collect();
                let mean = e.iter().sum::<f64>() / e.len() as f64;
                let (lo, hi) = e
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(l, h), x| (l.min(*x), h.max(*x)));
                (p as f64, mean, lo, hi)
            })
            .collect();
        let name = format!("{proj:?}").to_lowercase();
        for (which, pick, label) in [
            (
                0,
                (|s: &(f64, f64, f64, f64)| s.1) as fn(&(f64, f64, f64, f64)) -> f64,
                format!("{name}: mean over seeds"),
            ),
            (1, |s| s.2, String::new()),
            (2, |s| s.3, String::new()),
        ] {
            let c = color(proj);
            let c = if which == 0 {
                c
            } else {
                (c.0 / 2 + 110, c.1 / 2 + 110, c.2 / 2 + 110)
            };
            finals.push(Curve {
                label,
                color: c,
                points: stats.iter().map(|s| (s.0, pick(s))).collect(),
            });
        }
    }
    lines_plot(
        &finals,
        "final E against population (light: lowest and highest seed)",
        "population",
        "final E",
        720,
        440,
    )
    .map_err(anyhow::Error::msg)?
    .save(a.out.join("final_e.png"))?;
    println!(
        "sweep: {} runs on {target_name}; runs.csv, convergence.png and final_e.png in {}",
        runs.len(),
        a.out.display()
    );
    Ok(())
}
