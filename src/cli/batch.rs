//! `facemorph batch`: many targets, one prototype. The prototype is prepared and the
//! evaluator backend (GPU device and kernels) opened once for all targets. Each target's
//! outputs are written into `NAME.partial/` and renamed to `NAME/` when complete, so a
//! killed run leaves only whole folders (and a `.partial` that the next run redoes);
//! targets whose folder exists are skipped. A target is fitted only under its claim
//! (`crate::batch::claim`), so runs sharing a folder never fit one target twice.
//! `--jobs` workers (the machine's cores by default) take the targets in manifest order
//! and fit them side by side: a fit's solves run on one core.

use std::borrow::Cow;
use std::io::Write;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use serde_json::json;

use super::args::{BatchArgs, FrameArgs, Prefetch};
use super::shared::{
    BUILTIN_NOTE, FitNames, LoadedTarget, fit_axes, fit_params, load_prototype, load_target,
    open_backend, truth_from_correspondence, write_fit,
};
use crate::batch::{ClaimOutcome, Entry, claim, parse_shard, read_targets, shard};
use crate::eval::Backend;
use crate::fit::{FitParams, PreparedPrototype, PreparedTarget, fit_prepared};
use crate::mesh::{AxisConvention, FoundAxes};
use crate::rig::Prototype;

pub fn batch(a: &BatchArgs) -> Result<()> {
    let entries = read_targets(&a.targets)?;
    let (i, n) = match &a.shard {
        Some(s) => parse_shard(s)?,
        None => (0, 1),
    };
    let mine = shard(entries.len(), i, n);
    let (proto, proto_name) = load_prototype(a.prototype.as_deref())?;
    // Each target's axes are resolved when it is read ([`prepare`]).
    let base_params = fit_params(&a.search, AxisConvention::default())?;
    let prepared = PreparedPrototype::new(&proto, base_params.rbf)?;
    let backend = open_backend(&a.search)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let summary_path = a.out.join(match &a.shard {
        Some(_) => format!("summary-{i}-of-{n}.jsonl"),
        None => "summary.jsonl".into(),
    });
    let mut summary = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&summary_path)
        .with_context(|| format!("opening {}", summary_path.display()))?;
    let start = Instant::now();
    let mut skipped = 0;
    // The entries left to fit, in order; finished ones are skipped (resuming).
    let mut todo = Vec::new();
    for (k, &idx) in mine.iter().enumerate() {
        let name = entries[idx]
            .name
            .clone()
            .expect("read_targets names every entry");
        if a.out.join(&name).exists() {
            skipped += 1;
            eprintln!("[{}/{}] {name}: done before, skipped", k + 1, mine.len());
            append_line(
                &mut summary,
                &json!({"name": name, "target": entries[idx].target, "status": "skipped", "reason": "done before"}),
            )
            .with_context(|| format!("writing {}", summary_path.display()))?;
        } else {
            todo.push((k, idx, name));
        }
    }
    let jobs = a
        .jobs
        .map_or_else(
            || std::thread::available_parallelism().map_or(1, |n| n.get()),
            |j| j.get(),
        )
        .clamp(1, todo.len().max(1));
    let prefetch = match a.prefetch {
        Prefetch::On => true,
        Prefetch::Off => false,
        // One fit at a time leaves a core idle, where the next target's preparation
        // fits (benches/ict_batch.sh, two cores: 1.27-1.29 s a target against
        // 1.37-1.40); fits side by side use the cores already.
        Prefetch::Auto => jobs == 1,
    };
    let run = Run {
        a,
        entries: &entries,
        todo: &todo,
        share: mine.len(),
        proto: &proto,
        proto_name: &proto_name,
        prepared: &prepared,
        base_params: &base_params,
        backend: &backend,
        summary: Mutex::new(summary),
        summary_path: &summary_path,
        next: AtomicUsize::new(0),
        stop: AtomicBool::new(false),
        done: AtomicUsize::new(0),
        skipped: AtomicUsize::new(skipped),
        failed: AtomicUsize::new(0),
    };
    std::thread::scope(|scope| -> Result<()> {
        let workers: Vec<_> = (0..jobs)
            .map(|_| scope.spawn(|| run.work(scope, prefetch)))
            .collect();
        // Every worker is joined; the first error (a summary that cannot be written)
        // is the run's.
        let results: Vec<Result<()>> = (workers.into_iter())
            .map(|w| {
                w.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a batch worker panicked")))
            })
            .collect();
        results.into_iter().collect()
    })?;
    let (done, skipped, failed) = (
        run.done.into_inner(),
        run.skipped.into_inner(),
        run.failed.into_inner(),
    );
    println!(
        "batch: {} of {} targets in this share: {done} fitted, {skipped} skipped (done before or by another run), {failed} failed, in {:.1} s; summary in {}",
        mine.len(),
        entries.len(),
        start.elapsed().as_secs_f64(),
        summary_path.display()
    );
    if a.prototype.is_none() {
        eprintln!("{BUILTIN_NOTE}");
    }
    if failed > 0 {
        anyhow::bail!(
            "{failed} of {} targets failed (their errors are in {})",
            mine.len(),
            summary_path.display()
        );
    }
    Ok(())
}

/// One batch run's shared state: what every worker reads, the queue of targets left
/// (`next` into `todo`), the summary they append to, and the counts.
struct Run<'r> {
    a: &'r BatchArgs,
    entries: &'r [Entry],
    /// (position in this share, index into `entries`, name), in manifest order.
    todo: &'r [(usize, usize, String)],
    share: usize,
    proto: &'r Prototype,
    proto_name: &'r str,
    prepared: &'r PreparedPrototype,
    base_params: &'r FitParams,
    backend: &'r Backend,
    summary: Mutex<std::fs::File>,
    summary_path: &'r Path,
    next: AtomicUsize,
    /// Set where a worker failed to write the summary: the others take no new target.
    stop: AtomicBool,
    done: AtomicUsize,
    skipped: AtomicUsize,
    failed: AtomicUsize,
}

impl<'r> Run<'r> {
    /// The next target left, in manifest order, unless the run stopped.
    fn take(&self) -> Option<usize> {
        if self.stop.load(Ordering::Relaxed) {
            return None;
        }
        let pos = self.next.fetch_add(1, Ordering::Relaxed);
        (pos < self.todo.len()).then_some(pos)
    }

    fn prepare(&self, pos: usize) -> Result<Ready> {
        let e = &self.entries[self.todo[pos].1];
        prepare(self.a, e, self.prepared, self.base_params)
    }

    /// One worker: takes targets until none is left, each prepared (the next one on a
    /// thread of its own beside the fit, with `prefetch`), claimed, fitted and
    /// recorded.
    fn work<'s>(&'s self, scope: &'s std::thread::Scope<'s, '_>, prefetch: bool) -> Result<()> {
        let mut ahead: Option<(usize, std::thread::ScopedJoinHandle<'s, Result<Ready>>)> = None;
        loop {
            let t = Instant::now();
            let (pos, ready) = match ahead.take() {
                Some((pos, h)) => (
                    pos,
                    h.join()
                        .unwrap_or_else(|_| Err(anyhow::anyhow!("preparing the target panicked"))),
                ),
                None => match self.take() {
                    Some(pos) => (pos, self.prepare(pos)),
                    None => return Ok(()),
                },
            };
            if prefetch && let Some(next) = self.take() {
                ahead = Some((next, scope.spawn(move || self.prepare(next))));
            }
            if let Err(err) = self.fit_entry(pos, ready, t) {
                self.stop.store(true, Ordering::Relaxed);
                return Err(err);
            }
        }
    }

    /// Appends one line to the summary.
    fn record(&self, line: &serde_json::Value) -> Result<()> {
        let mut summary = self.summary.lock().unwrap_or_else(|p| p.into_inner());
        append_line(&mut summary, line)
            .with_context(|| format!("writing {}", self.summary_path.display()))
    }

    /// Claims, fits and records the target at `pos` (`ready`: read and prepared, or
    /// why not), its time counted from `t`. Errs only where the summary cannot be
    /// written; a target that fails is recorded as failed.
    fn fit_entry(&self, pos: usize, ready: Result<Ready>, t: Instant) -> Result<()> {
        let (k, idx, name) = &self.todo[pos];
        let (a, e) = (self.a, &self.entries[*idx]);
        let progress = format!("[{}/{}] {name}", k + 1, self.share);
        // Claimed only now, so runs sharing the folder interleave target by target.
        // The folder is looked for after the claim: a run that finished the target
        // renamed it into place before it let the claim go.
        let held = match claim(&a.out, name) {
            Ok(ClaimOutcome::Claimed { .. }) if a.out.join(name).exists() => {
                Err("done before (by another run)".to_string())
            }
            Ok(ClaimOutcome::Claimed { claim, recovered }) => {
                if let Some(dead) = recovered {
                    eprintln!("{progress}: taking over the claim of a run that is gone ({dead})");
                }
                Ok(claim)
            }
            Ok(ClaimOutcome::Held(who)) => Err(format!("being fitted by another run ({who})")),
            Err(err) => {
                self.failed.fetch_add(1, Ordering::Relaxed);
                let err = format!("claiming {}: {err}", a.out.join(name).display());
                eprintln!("{progress}: failed: {err}");
                return self.record(
                    &json!({"name": name, "target": e.target, "status": "error", "error": err}),
                );
            }
        };
        let claim = match held {
            Ok(claim) => claim,
            Err(reason) => {
                self.skipped.fetch_add(1, Ordering::Relaxed);
                eprintln!("{progress}: {reason}, skipped");
                return self.record(
                    &json!({"name": name, "target": e.target, "status": "skipped", "reason": reason}),
                );
            }
        };
        let fitted = ready.and_then(|r| {
            fit_one(
                a,
                e,
                name,
                r,
                self.proto,
                self.proto_name,
                self.prepared,
                self.backend,
            )
        });
        drop(claim);
        let line = match fitted {
            Ok(mut fields) => {
                self.done.fetch_add(1, Ordering::Relaxed);
                fields["seconds"] = json!(t.elapsed().as_secs_f64());
                eprintln!("{progress}: fitted in {:.1} s", t.elapsed().as_secs_f64());
                fields
            }
            Err(err) => {
                self.failed.fetch_add(1, Ordering::Relaxed);
                eprintln!("{progress}: failed: {err:#}");
                json!({"name": name, "target": e.target, "status": "error", "error": format!("{err:#}")})
            }
        };
        self.record(&line)
    }
}

/// A target read and prepared, with its parameters: what a fit needs besides the
/// prototype and the evaluator.
struct Ready {
    params: FitParams,
    target: LoadedTarget,
    axes: FoundAxes,
    prepared: PreparedTarget,
    /// The seconds reading it and finding its axes took ([`FitNames::before`]).
    before: Vec<(&'static str, f64)>,
}

/// Reads and prepares one entry (CPU work only: it may run beside another target's fit).
fn prepare(
    a: &BatchArgs,
    e: &Entry,
    prepared: &PreparedPrototype,
    base: &FitParams,
) -> Result<Ready> {
    let frame = FrameArgs {
        up: e.up.clone().unwrap_or_else(|| a.frame.up.clone()),
        front: e.front.clone().unwrap_or_else(|| a.frame.front.clone()),
    };
    let start = std::time::Instant::now();
    let target = load_target(&e.target, a.keep_stray_pieces)?;
    let t_read = start.elapsed().as_secs_f64();
    let axes = fit_axes(&frame, &target.mesh, &e.target, || {
        Ok(Cow::Borrowed(prepared))
    })?;
    let t_axes = start.elapsed().as_secs_f64() - t_read;
    let mut params = FitParams {
        target_convention: axes.convention(),
        target_turn: axes.turn,
        ..*base
    };
    if let Some(seed) = e.seed {
        params.ga.seed = seed;
    }
    let tgt = PreparedTarget::new(&target.mesh, &params, &prepared.framed, &prepared.points)
        .with_context(|| format!("preparing {}", e.target.display()))?;
    Ok(Ready {
        params,
        target,
        axes,
        prepared: tgt,
        before: vec![("read", t_read), ("axes", t_axes)],
    })
}

/// Fits one prepared entry into `out/NAME.partial` and renames it to `out/NAME`.
#[allow(clippy::too_many_arguments)]
fn fit_one(
    a: &BatchArgs,
    e: &Entry,
    name: &str,
    ready: Ready,
    proto: &Prototype,
    proto_name: &str,
    prepared: &PreparedPrototype,
    backend: &Backend,
) -> Result<serde_json::Value> {
    let Ready {
        params,
        target,
        axes,
        prepared: tgt,
        before,
    } = ready;
    let result = fit_prepared(prepared, &tgt, &params, backend, &mut |_| {})
        .with_context(|| format!("fitting {}", e.target.display()))?;
    // Under this run's claim, a partial folder is a dead run's: it is redone.
    let partial = a.out.join(format!("{name}.partial"));
    if partial.exists() {
        std::fs::remove_dir_all(&partial)
            .with_context(|| format!("removing {}", partial.display()))?;
    }
    let names = FitNames {
        prototype: proto_name,
        target: e.target.display().to_string(),
        axes: Some(axes),
        stray: target.stray,
        mended: target.mended,
        before,
    };
    let rep = write_fit(
        &partial,
        &a.search,
        (proto, &target.mesh),
        &result,
        &params,
        names,
        None,
    )?;
    let score = match &e.correspondence {
        Some(c) => {
            // The table names the file's triangles: where stray pieces were left out,
            // the file as read.
            let target = target.as_read()?;
            let truth = truth_from_correspondence(c, target, proto.mesh.vertex_count())?;
            let face = proto
                .rig
                .region_mask("face")
                .unwrap_or_else(|| vec![true; proto.mesh.vertex_count()]);
            let s = crate::score::score(
                &result.morphed.positions,
                &truth,
                &face,
                proto.rig.landmarks68.as_deref(),
                target,
            );
            Some(serde_json::to_value(s)?)
        }
        None => None,
    };
    let dir = a.out.join(name);
    rename_into_place(&partial, &dir)?;
    Ok(json!({
        "name": name,
        "target": e.target,
        "status": "ok",
        "initial_e": result.error_e.0,
        "final_e": result.error_e.1,
        "generations": rep.generations,
        "evaluator": result.evaluator,
        "reach": result.reach.within,
        // Whether the dense stage ran twice (it reached too little at first): the
        // heads whose fits to look at first.
        "reach_retry": result.reach_retry,
        // Registered again with the template's jaw open (the target's mouth was).
        "jaw": result.jaw,
        // Registered again from the prototype posed (a smile, a filled open mouth).
        "template": result.template,
        // Registered again from the prototype with its eyes shut (the target's were).
        "eyes": result.eyes,
        // Matched smoothed, being rough for its shape (a speckled scan).
        "target_smoothed": result.target_smoothed,
        // Mended into a surface (report.json's target_mended), where it was.
        "target_mended": rep.target_mended,
        "score": score,
    }))
}

/// Appends `line` and its newline to the summary in one write: two runs on one folder
/// append to the same file, and `writeln!` writes the text and the newline apart, so
/// another run's line could land between them (two records on one line; seen once in
/// CI's run of the two-runs test).
fn append_line(summary: &mut std::fs::File, line: &serde_json::Value) -> std::io::Result<()> {
    summary.write_all(format!("{line}\n").as_bytes())
}

fn rename_into_place(from: &Path, to: &Path) -> Result<()> {
    std::fs::rename(from, to)
        .with_context(|| format!("renaming {} to {}", from.display(), to.display()))
}
