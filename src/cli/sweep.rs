//! `facemorph sweep`: the GA studied on one target. Every (population, projection,
//! varied GA options, seed) runs at the same budget; all runs share the prepared
//! prototype and target and the evaluator backend (GPU device and kernels). Each run is
//! a pure function of its settings and seed, so a sweep is reproducible.

use std::fmt::Write as _;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;

use super::args::SweepArgs;
use super::shared::{
    convention, file_triangles_kept, fit_params, load_prototype, open_backend,
    truth_from_correspondence,
};
use crate::fit::{FitParams, PreparedPrototype, PreparedTarget, fit_prepared};
use crate::ga::{Projection, Selection};
use crate::mesh::{LoadOptions, Similarity, load_mesh};
use crate::render::{Curve, lines_plot};

/// Sets one option from its text, or says why the text is no value for it.
type Setter = fn(&mut FitParams, &str) -> Result<(), String>;

/// Parses `value` into `slot`.
fn parse_into<T: std::str::FromStr>(slot: &mut T, value: &str) -> Result<(), String>
where
    T::Err: std::fmt::Display,
{
    *slot = value.parse().map_err(|e: T::Err| e.to_string())?;
    Ok(())
}

/// The GA options `--vary` takes (the ones that need no new preparation of the heads),
/// by name, with how each is set: one table, so the names a sweep accepts and the
/// names its error lists cannot part.
const VARIABLE_OPTIONS: [(&str, Setter); 13] = [
    ("bits", |p, v| parse_into(&mut p.ga.bits, v)),
    ("cube", |p, v| parse_into(&mut p.ga.cube, v)),
    ("selection", |p, v| {
        p.ga.selection = Selection::from_str(v, true)?;
        Ok(())
    }),
    ("crossover-points", |p, v| {
        parse_into(&mut p.ga.crossover_points, v)
    }),
    ("crossover-rate", |p, v| {
        parse_into(&mut p.ga.crossover_rate, v)
    }),
    ("mutation-min", |p, v| parse_into(&mut p.ga.mutation_min, v)),
    ("mutation-max", |p, v| parse_into(&mut p.ga.mutation_max, v)),
    ("mutation-step", |p, v| {
        parse_into(&mut p.ga.mutation_step, v)
    }),
    ("flips", |p, v| parse_into(&mut p.ga.flips_per_mutation, v)),
    ("elitism", |p, v| parse_into(&mut p.ga.elitism, v)),
    ("stagnation", |p, v| parse_into(&mut p.ga.stagnation, v)),
    ("anchor", |p, v| parse_into(&mut p.anchor, v)),
    ("polish", |p, v| parse_into(&mut p.polish, v)),
];

/// Sets one GA option by its `--vary` name.
///
/// # Errors
/// An unknown option or a value that does not parse, named.
pub fn set_option(p: &mut FitParams, key: &str, value: &str) -> Result<()> {
    let Some((_, set)) = VARIABLE_OPTIONS.iter().find(|(name, _)| *name == key) else {
        let names: Vec<&str> = VARIABLE_OPTIONS.iter().map(|(name, _)| *name).collect();
        bail!(
            "--vary {key}: not an option a sweep can vary (it takes {})",
            names.join(", ")
        );
    };
    set(p, value.trim())
        .map_err(|e| anyhow::anyhow!("--vary {key}: {value:?} is not a valid value: {e}"))
}

/// `--vary` arguments as (option, values), checked against `base`.
fn parse_vary(vary: &[String], base: &FitParams) -> Result<Vec<(String, Vec<String>)>> {
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    for v in vary {
        let Some((key, values)) = v.split_once('=') else {
            bail!("--vary {v:?}: expected OPTION=V1,V2,... (e.g. bits=6,8,10)");
        };
        let key = key.trim().to_string();
        let values: Vec<String> = values
            .split(',')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect();
        if values.is_empty() {
            bail!("--vary {key}: no values");
        }
        if out.iter().any(|(k, _)| *k == key) {
            bail!("--vary {key} is given twice");
        }
        for value in &values {
            let mut p = *base;
            set_option(&mut p, &key, value)?;
            p.check()
                .map_err(|e| anyhow::anyhow!("--vary {key}={value}: {e}"))?;
        }
        out.push((key, values));
    }
    Ok(out)
}

/// Every combination of the varied values, in order (the last option fastest).
fn combinations(vary: &[(String, Vec<String>)]) -> Vec<Vec<(String, String)>> {
    vary.iter().fold(vec![Vec::new()], |acc, (key, values)| {
        acc.iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((key.clone(), v.clone()));
                    c
                })
            })
            .collect()
    })
}

/// What a run was, apart from its seed: the rows and curves that average over seeds.
#[derive(Debug, Clone, PartialEq)]
struct Setting {
    population: usize,
    projection: Projection,
    varied: Vec<(String, String)>,
}

impl Setting {
    /// The series a plot draws it in: the projection and the varied options.
    fn series(&self) -> String {
        let mut s = format!("{:?}", self.projection).to_lowercase();
        for (k, v) in &self.varied {
            write!(s, " {k}={v}").expect("writing to a String");
        }
        s
    }
}

/// Distinct colours for the plots' series, in order.
const PALETTE: [(u8, u8, u8); 8] = [
    (200, 40, 40),
    (40, 60, 200),
    (30, 150, 60),
    (200, 120, 20),
    (140, 50, 170),
    (20, 150, 160),
    (120, 90, 40),
    (90, 90, 90),
];

pub fn sweep(a: &SweepArgs) -> Result<()> {
    // The modes come from --projection as a list; fit_params takes one.
    let projections: Vec<Projection> = if a.search.projection.is_empty() {
        vec![Projection::Replace, Projection::Evaluate]
    } else {
        a.search.projection.clone()
    };
    let mut one_mode = a.search.clone();
    one_mode.projection.clear();
    // The GA alone (below): its budget is the search's, not the dense start's.
    one_mode.dense = crate::fit::Dense::None;
    let (proto, _) = load_prototype(a.prototype.as_deref())?;
    // The target, and the file's triangles its reading dropped.
    let (target, target_name, dropped) = match &a.target {
        Some(t) => {
            let (mesh, report) = load_mesh(t, &LoadOptions::target())
                .with_context(|| format!("reading target mesh {}", t.display()))?;
            let dropped = report.repeated_triangles + report.mended.dropped();
            (mesh, t.display().to_string(), dropped)
        }
        None => (
            crate::synthetic::synthetic_target(
                &proto.mesh,
                &crate::synthetic::Warp::default(),
                &Similarity::IDENTITY,
            )
            .mesh,
            "demo target".to_string(),
            0,
        ),
    };
    let axes = match &a.target {
        Some(t) => Some(convention(&a.frame, &target, t)?),
        None => None,
    };
    let conv = axes
        .as_ref()
        .map_or_else(Default::default, |x| x.convention());
    let mut base = fit_params(&one_mode, conv)?;
    base.target_turn = axes.and_then(|x| x.turn);
    // Equal budgets: no run stops early on stagnation.
    base.ga.stagnation = usize::MAX;
    // The GA alone, unless the polish is one of the varied options; no dense stage, so
    // the face error is the GA's morph's.
    base.polish = 0;
    base.dense = crate::fit::Dense::None;
    let vary = parse_vary(&a.vary, &base)?;
    if let (Some(t), Some(_)) = (&a.target, &a.correspondence) {
        file_triangles_kept(dropped, t)?;
    }
    let truth = match &a.correspondence {
        Some(c) => Some(truth_from_correspondence(
            c,
            &target,
            proto.mesh.vertex_count(),
        )?),
        None => None,
    };
    let face = proto.rig.region_mask("face");
    let settings: Vec<Setting> = a
        .populations
        .iter()
        .flat_map(|&population| {
            projections.iter().flat_map({
                let vary = &vary;
                move |&projection| {
                    combinations(vary).into_iter().map(move |varied| Setting {
                        population,
                        projection,
                        varied,
                    })
                }
            })
        })
        .collect();
    let prepared = PreparedPrototype::new(&proto, base.rbf)?;
    let tgt = PreparedTarget::new(&target, &base, &prepared.framed, &prepared.points)?;
    let backend = open_backend(&a.search)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut csv = String::from("population,projection");
    for (k, _) in &vary {
        write!(csv, ",{k}")?;
    }
    csv += ",seed,generations,evaluations,seconds,initial_e,final_e,face_mean_mm\n";
    let mut runs = Vec::new();
    let total = settings.len() * a.seeds.len();
    for setting in &settings {
        for &seed in &a.seeds {
            let mut params = base;
            for (k, v) in &setting.varied {
                set_option(&mut params, k, v)?;
            }
            let pop = setting.population;
            params.ga.population = pop;
            params.ga.projection = setting.projection;
            params.ga.seed = seed;
            if let Some(e) = a.evaluations {
                params.ga.generations = e.div_ceil(pop.max(1)).max(1);
            } else if params.ga.time_limit.is_some() {
                params.ga.generations = usize::MAX / 2;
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
            let proj = format!("{:?}", setting.projection).to_lowercase();
            write!(csv, "{pop},{proj}")?;
            for (_, v) in &setting.varied {
                write!(csv, ",{v}")?;
            }
            let evaluations = r.ga.evaluations + r.polish.evaluations;
            writeln!(
                csv,
                ",{seed},{},{evaluations},{secs:.3},{},{},{face_mm}",
                r.ga.history.len().saturating_sub(1),
                r.error_e.0,
                r.error_e.1
            )?;
            eprintln!(
                "[{}/{total}] P={pop} {} seed {seed}: E {:.4} after {evaluations} evaluations, {secs:.1} s",
                runs.len() + 1,
                setting.series(),
                r.error_e.1,
            );
            runs.push((setting.clone(), seed, r.ga.history.clone(), r.error_e.1));
        }
    }
    std::fs::write(a.out.join("runs.csv"), csv)?;
    // One colour per series (projection and varied options), in order of appearance.
    let mut series: Vec<String> = Vec::new();
    for s in &settings {
        if !series.contains(&s.series()) {
            series.push(s.series());
        }
    }
    let color = |name: &str| {
        let i = series.iter().position(|x| x == name).unwrap_or(0);
        PALETTE[i % PALETTE.len()]
    };
    // Fig. 7 across runs: best objective against evaluations.
    let mut labelled: Vec<String> = Vec::new();
    let curves: Vec<Curve> = runs
        .iter()
        .map(|(setting, _, hist, _)| Curve {
            label: if labelled.contains(&setting.series()) {
                String::new()
            } else {
                labelled.push(setting.series());
                setting.series()
            },
            color: color(&setting.series()),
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
    // Final E against population per series: mean over seeds, and the lowest and highest.
    let mut finals = Vec::new();
    for name in &series {
        let stats: Vec<(f64, f64, f64, f64)> = a
            .populations
            .iter()
            .map(|&p| {
                let e: Vec<f64> = runs
                    .iter()
                    .filter(|r| r.0.population == p && r.0.series() == *name)
                    .map(|r| r.3)
                    .collect();
                let mean = e.iter().sum::<f64>() / e.len() as f64;
                let (lo, hi) = e
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(l, h), x| (l.min(*x), h.max(*x)));
                (p as f64, mean, lo, hi)
            })
            .collect();
        let c = color(name);
        let light = (c.0 / 2 + 110, c.1 / 2 + 110, c.2 / 2 + 110);
        finals.push(Curve {
            label: format!("{name}: mean over seeds"),
            color: c,
            points: stats.iter().map(|s| (s.0, s.1)).collect(),
        });
        for pick in [
            |s: &(f64, f64, f64, f64)| s.2,
            |s: &(f64, f64, f64, f64)| s.3,
        ] {
            finals.push(Curve {
                label: String::new(),
                color: light,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vary_parses_sets_and_refuses_by_name() {
        let base = FitParams::default();
        let v = parse_vary(
            &[
                "bits=6, 8".to_string(),
                "selection=roulette,tournament".to_string(),
            ],
            &base,
        )
        .unwrap();
        let combos = combinations(&v);
        assert_eq!(combos.len(), 4);
        assert_eq!(
            combos[1],
            vec![
                ("bits".into(), "6".into()),
                ("selection".into(), "tournament".into())
            ]
        );
        let mut p = base;
        set_option(&mut p, "bits", "6").unwrap();
        set_option(&mut p, "selection", "roulette").unwrap();
        set_option(&mut p, "anchor", "0.25").unwrap();
        assert_eq!(
            (p.ga.bits, p.ga.selection, p.anchor),
            (6, Selection::Roulette, 0.25)
        );
        for (bad, says) in [
            ("planes=3", "not an option a sweep can vary"),
            ("bits=six", "\"six\" is not a valid value"),
            ("bits", "expected OPTION=V1,V2"),
            ("bits=", "no values"),
        ] {
            let e = parse_vary(&[bad.to_string()], &base)
                .unwrap_err()
                .to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
        let twice = parse_vary(&["bits=6".into(), "bits=8".into()], &base).unwrap_err();
        assert!(twice.to_string().contains("given twice"));
        assert_eq!(combinations(&[]), vec![Vec::<(String, String)>::new()]);
    }
}
