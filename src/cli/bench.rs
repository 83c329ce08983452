//! `facemorph bench`: runs [`crate::bench`] and prints its table.

use std::sync::Arc;

use anyhow::{Context, Result};

use super::args::{BenchArgs, BenchBackends};
use super::shared::{convention, load_prototype};
use crate::bench::{BenchCase, BenchOptions, BenchReport, run_bench};
use crate::fit::FitParams;
use crate::gpu::{GpuContext, GpuOptions};
use crate::mesh::{LoadOptions, load_mesh};

pub fn bench(a: &BenchArgs) -> Result<()> {
    let case = match (&a.target, &a.prototype) {
        (None, None) => BenchCase::builtin()?,
        (target, proto) => {
            let (p, p_name) = load_prototype(proto.as_deref())?;
            let Some(target) = target else {
                anyhow::bail!("--prototype needs a --target to fit it onto");
            };
            let (t, _) = load_mesh(target, &LoadOptions::target())
                .with_context(|| format!("reading target mesh {}", target.display()))?;
            let axes = convention(&a.frame, &t, target)?;
            let params = FitParams {
                target_convention: axes.convention(),
                target_turn: axes.turn,
                ..FitParams::default()
            };
            BenchCase::new(
                &format!("{p_name} onto {}", target.display()),
                &p,
                &t,
                params,
            )?
        }
    };
    let gpu = match a.backend {
        BenchBackends::Cpu => None,
        _ => Some(Arc::new(GpuContext::new(&GpuOptions::default()).context(
            "opening a GPU (--backend cpu measures the CPU alone)",
        )?)),
    };
    let opts = BenchOptions {
        populations: a.populations.clone(),
        repeats: a.repeats,
        seed: a.seed,
        cpu: a.backend != BenchBackends::Gpu,
        variants: a.variants.clone(),
        ga_population: a.ga_population,
        ga_generations: a.ga_generations,
    };
    let report = run_bench(&case, gpu, &opts, &mut |line| eprintln!("  {line}"))?;
    print_report(&report);
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

fn print_report(r: &BenchReport) {
    let f = &r.floor;
    println!("case     {}", r.case);
    println!(
        "size     {} vertices, {} triangles, {} free points, {} samples",
        f.vertices, f.triangles, f.free_points, f.samples
    );
    println!("cpu      {}", r.cpu);
    if let (Some(d), Some(rate)) = (&r.device, r.fma_flops_per_s) {
        println!("device   {d}");
        println!(
            "fma      {:.1} GFLOP/s measured (fma_probe.wgsl)",
            rate * 1e-9
        );
    }
    if let Some(rate) = r.cpu_gemm_flops_per_s {
        println!(
            "cpu gemm {:.1} GFLOP/s measured (faer's f32 matmul on the morph's shape, all cores): the CPU's floor",
            rate * 1e-9
        );
    }
    println!(
        "floor    per candidate: morph {:.0} kflop; scatter {:.0} kflop ({} triangles in band, {} plane tests, {} cuts, {} crossings); fused {:.0} kflop; morphed vertices {:.0} KB",
        f.morph_flops * 1e-3,
        f.scatter_flops * 1e-3,
        f.work.triangles_in_band,
        f.work.plane_tests,
        f.work.cuts,
        f.work.crossings,
        f.fused_scatter_flops * 1e-3,
        f.morphed_bytes * 1e-3
    );
    println!(
        "{:<14} {:>6} {:>11} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>7} {:>7} {:>9}",
        "backend",
        "P",
        "cand/s",
        "upload",
        "morph",
        "scatter",
        "reduce",
        "rest",
        "morph",
        "scatter",
        "all",
        "vs cpu E"
    );
    println!(
        "{:<14} {:>6} {:>11} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>7} {:>7} {:>9}",
        "", "", "", "ms", "ms", "ms", "ms", "ms", "%floor", "%floor", "%floor", "max rel"
    );
    let ms = |x: f64| format!("{:.2}", 1e3 * x);
    let pct = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{:.1}", 100.0 * v));
    for row in &r.rows {
        let (u, m, s, d, rest) = match &row.stages {
            Some(st) => (
                ms(st.upload),
                ms(st.morph),
                ms(st.scatter),
                ms(st.reduce),
                ms(st.readback),
            ),
            None => Default::default(),
        };
        let agree = row.agreement.map_or("-".to_string(), |a| {
            let over = if a.beyond_tolerance > 0 {
                format!(" ({} over)", a.beyond_tolerance)
            } else {
                String::new()
            };
            format!("{:.1e}{over}", a.max_relative)
        });
        println!(
            "{:<14} {:>6} {:>11.0} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>7} {:>7} {:>9}",
            row.backend,
            row.population,
            row.candidates_per_s,
            u,
            m,
            s,
            d,
            rest,
            pct(row.morph_of_floor),
            pct(row.scatter_of_floor),
            pct(row.of_floor),
            agree
        );
    }
    if let Some(g) = &r.ga {
        println!(
            "GA       P={} for {} generations: {:.2} s, of which {:.2} s in evaluate and {:.2} s in GPU kernels: {:.0}% outside GPU work ({:.0}% outside evaluate)",
            g.population,
            g.generations,
            g.total_s,
            g.evaluate_s,
            g.kernels_s,
            100.0 * g.outside_gpu_work,
            100.0 * g.outside_evaluate
        );
    }
    println!(
        "medians of {} repeats; seed {}",
        r.rows.first().map_or(0, |x| x.repeats),
        r.seed
    );
}
