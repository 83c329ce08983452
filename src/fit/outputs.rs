//! What a fit writes (DESIGN §5): `morphed.obj` (target's own coordinates, prototype
//! vertex order), `feature_points.json`, `rig.json` (the rig carried to the morphed
//! face), `report.json` and `convergence.csv`.

use std::collections::BTreeMap;
use std::path::Path;

use glam::DVec3;
use serde::Serialize;

use super::{FitParams, FitResult, PreparedPrototype, PreparedTarget, Start};
use crate::detect::DETECTED;
use crate::ga::{GenerationStats, StopReason};
use crate::mesh::{HeadFrame, ObjLayout, write_prototype_obj};
use crate::rig::detector_name;
use crate::rig::{Muscle, Rig};

/// Carries the prototype's rig to the morphed face: same vertices, feature points and
/// regions; tag pivots and muscle points mapped by `map_frame` (the fit's map from the
/// prototype's frame to the target's: the RBF networks, or the dense stage's field) into
/// the target's own coordinates; distances scaled by the map's local scale; blinks'
/// turns measured again on `morphed` (the final mesh, the target's coordinates).
pub fn transfer_rig(
    proto: &PreparedPrototype,
    tgt: &PreparedTarget,
    params: &FitParams,
    map_frame: &dyn Fn(DVec3) -> DVec3,
    morphed: &[DVec3],
) -> Rig {
    let to_proto_frame = proto.frame.to_frame;
    let from_target_frame = tgt.frame.to_frame.inverse();
    let map = |p: [f64; 3]| -> DVec3 {
        let q = to_proto_frame.apply(DVec3::from_array(p));
        from_target_frame.apply(map_frame(q))
    };
    // Local scale at a point: how much a small step in prototype units grows.
    let eps = 1e-3;
    let local_scale = |p: [f64; 3]| -> f64 {
        let base = map(p);
        [DVec3::X, DVec3::Y, DVec3::Z]
            .iter()
            .map(|d| {
                let q = DVec3::from_array(p) + *d * eps;
                map(q.to_array()).distance(base) / eps
            })
            .sum::<f64>()
            / 3.0
    };
    let mut rig = proto.prototype.rig.clone();
    rig.mesh = "morphed.obj".into();
    rig.frame = params.target_convention;
    // A turned target's rig records the whole turn the fit found (the upright turn and
    // the overlay's correction of it, up to 10° on ICT heads): its muscles then act in
    // the head's own frame, as on an upright target.
    rig.frame_turn = params.target_turn.map(|t| crate::mesh::UprightTurn {
        rotation: params.target_convention.rotation().transpose() * tgt.frame.to_frame.rotation,
        ..t
    });
    for t in &mut rig.tags {
        let o = map(t.pivot.origin);
        let tip =
            DVec3::from_array(t.pivot.origin) + DVec3::from_array(t.pivot.axis).normalize() * eps;
        let axis = (map(tip.to_array()) - o).normalize();
        t.pivot.origin = o.to_array();
        t.pivot.axis = axis.to_array();
    }
    for m in &mut rig.muscles {
        match m {
            Muscle::Linear {
                attachment,
                insertion,
                falloff_start,
                falloff_end,
                ..
            } => {
                let s = local_scale(*attachment);
                *attachment = map(*attachment).to_array();
                *insertion = map(*insertion).to_array();
                *falloff_start *= s;
                *falloff_end *= s;
            }
            Muscle::Sphincter {
                center,
                semi_axes,
                depth,
                ..
            } => {
                let s = local_scale(*center);
                *center = map(*center).to_array();
                semi_axes[0] *= s;
                semi_axes[1] *= s;
                *depth *= s;
            }
        }
    }
    crate::rig::remeasure_blinks(&mut rig, morphed);
    rig
}

/// `report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    pub facemorph_version: String,
    pub prototype: String,
    pub target: String,
    pub seed: u64,
    pub params: FitParams,
    pub evaluator: String,
    pub target_frame: HeadFrame,
    /// The target's triangles faced into its surface (wound the other way round), so
    /// the fit used them reversed.
    pub target_inside_out: bool,
    /// How rough the target is for its shape (`facemorph inspect` prints it; a fit
    /// smooths a target above 8 for the dense stage's matches), and whether it did.
    pub target_roughness: Option<f64>,
    pub target_smoothed: bool,
    /// Detected points on the target, its own coordinates.
    pub detected: BTreeMap<String, [f64; 3]>,
    /// The same detectors' points on the prototype, its own coordinates (where each
    /// target point belongs, to score them).
    pub prototype_detected: BTreeMap<String, [f64; 3]>,
    /// Detected points the target does not have (a partial scan): taken from the
    /// prototype laid over it.
    pub not_found: Vec<String>,
    pub skull_breadth_frame_units: f64,
    /// Where the GA started: `dense`, `overlay` or `detected` (what `--start auto`
    /// picked).
    pub start: Start,
    /// The paper's E of the initial guess and of the answer.
    pub initial_e: f64,
    pub final_e: f64,
    /// The GA's objective (E plus the anchor term) at the start and the end (after the
    /// polish), and where the GA itself left it.
    pub initial_objective: f64,
    pub final_objective: f64,
    pub ga_objective: f64,
    /// The GA and the polish found nothing better than the start, which is the answer.
    pub kept_start: bool,
    pub generations: usize,
    /// Every candidate evaluated, the GA's and the polish's.
    pub evaluations: usize,
    pub polish_rounds: usize,
    pub polish_evaluations: usize,
    /// Names of the feature points the GA searched.
    pub searched: Vec<String>,
    pub stop: StopReason,
    pub timings_s: BTreeMap<String, f64>,
    pub history: Vec<GenerationStats>,
    /// What each stiffness step of the dense stage did (empty without it).
    pub dense_steps: Vec<crate::dense::StepStats>,
    /// How much of the target the fit reaches: the share of its area within
    /// `tolerance` of the fit, and how far the rest lies (the target's units).
    pub reach: super::Reach,
    /// Where the dense stage ran again with the reach pulls, what each run reached.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reach_retry: Option<super::ReachRetry>,
    /// Where the dense stage found the mouth open: the lips' opening (a share of the
    /// mouth's width) in its first registration or on the target's own mouth rim,
    /// whichever is the wider, and in the prototype, and the jaw contraction the
    /// template was posed with for the registration kept.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jaw: Option<super::JawPose>,
    /// Where poses of the prototype were tried (the closed template's registration
    /// stretched the lips and chin, the target's mouth corners are raised, or the smile
    /// was asked for): that strain, the corners' rise, each pose registered from and its
    /// strain, and the pose kept.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub template: Option<super::TemplateChoice>,
    /// Where the dense stage found the registration apart from the target around an eye:
    /// each eye's gap open and shut, the blinks tried, the lower lids' strain and the
    /// rest of the head's move from the shut template, and the blinks kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eyes: Option<super::EyesPose>,
    /// Where the scan lacked part of one side and the fit took it from the other: how
    /// many vertices moved (and wholly), and how symmetric the fit was where the scan
    /// has both sides.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mirrored: Option<super::Mirrored>,
    /// What the dense stage found of each ear: the rigid pose's cost (lower fits
    /// better; above 1.4 no ear was found), the same without an offset, how far it
    /// moved the ear (the target's units), and whether the stage was pulled there.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub ears: Vec<crate::dense::EarReport>,
    /// The target's up and front axes and how they were found (given or detected, with
    /// the cues), where the caller knows.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_axes: Option<crate::mesh::FoundAxes>,
    /// The target's stray pieces, left out of the fit (`facemorph fit` reads targets
    /// without them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_stray_pieces: Option<crate::mesh::StrayPieces>,
    /// What mending changed to make the target a surface (degenerate triangles and
    /// non-manifold edges' extra ones dropped, triangles turned to agree with their
    /// neighbours), where it changed anything.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_mended: Option<crate::mesh::Mended>,
}

impl FitReport {
    /// The report of `result`, fitted with `params`; `prototype` and `target` say
    /// where they came from (paths, or "built-in").
    pub fn new(result: &FitResult, params: &FitParams, prototype: &str, target: &str) -> FitReport {
        let back = result.target_frame.to_frame.inverse();
        let p = &result.target_points;
        let detected = DETECTED
            .iter()
            .map(|&d| {
                (
                    detector_name(d).to_string(),
                    back.apply(p.point(d)).to_array(),
                )
            })
            .collect();
        let not_found = (DETECTED.iter().zip(p.missing))
            .filter(|(_, m)| *m)
            .map(|(&d, _)| detector_name(d).to_string())
            .collect();
        let prototype_detected = (DETECTED.iter().zip(&result.prototype_detected))
            .map(|(&d, q)| (detector_name(d).to_string(), q.to_array()))
            .collect();
        FitReport {
            prototype_detected,
            not_found,
            facemorph_version: env!("CARGO_PKG_VERSION").into(),
            prototype: prototype.into(),
            target: target.into(),
            seed: params.ga.seed,
            params: *params,
            evaluator: result.evaluator.clone(),
            target_frame: result.target_frame,
            target_inside_out: result.target_inside_out,
            target_roughness: result.target_roughness,
            target_smoothed: result.target_smoothed,
            detected,
            skull_breadth_frame_units: p.breadth,
            start: result.start,
            initial_e: result.error_e.0,
            final_e: result.error_e.1,
            initial_objective: result.ga.initial_error,
            final_objective: result.polish.best_error,
            ga_objective: result.ga.best_error,
            kept_start: result.kept_start,
            polish_rounds: result.polish.rounds,
            polish_evaluations: result.polish.evaluations,
            generations: result.ga.history.len().saturating_sub(1),
            evaluations: result.ga.evaluations + result.polish.evaluations,
            searched: result
                .searched
                .iter()
                .map(|&k| result.rig.feature_points[k].name.clone())
                .collect(),
            stop: result.ga.stop,
            timings_s: result.timings.iter().cloned().collect(),
            history: result.ga.history.clone(),
            dense_steps: result.dense_steps.clone(),
            reach: result.reach,
            reach_retry: result.reach_retry,
            jaw: result.jaw,
            template: result.template.clone(),
            eyes: result.eyes.clone(),
            mirrored: result.mirrored,
            ears: result.ears.clone(),
            target_axes: None,
            target_stray_pieces: None,
            target_mended: None,
        }
    }
}

/// Writes the five outputs into `dir` (created if needed), each mesh laid out as the
/// prototype's file where `layout` gives it ([`ObjLayout`]).
///
/// # Errors
/// The I/O error, naming the file.
pub fn write_outputs(
    dir: &Path,
    result: &FitResult,
    report: &FitReport,
    layout: Option<&ObjLayout>,
) -> anyhow::Result<()> {
    use anyhow::Context;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_prototype_obj(
        &dir.join("morphed.obj"),
        &result.morphed,
        layout,
        &["facemorph: the prototype morphed onto the target, in the target's coordinates"],
    )?;
    let fp: BTreeMap<&str, [f64; 3]> = result
        .rig
        .feature_points
        .iter()
        .zip(&result.feature_points)
        .map(|(f, p)| (f.name.as_str(), p.to_array()))
        .collect();
    let write = |name: &str, text: String| {
        std::fs::write(dir.join(name), text)
            .with_context(|| format!("writing {}", dir.join(name).display()))
    };
    write(
        "feature_points.json",
        serde_json::to_string_pretty(&fp)? + "\n",
    )?;
    result.rig.save(&dir.join("rig.json"))?;
    write("report.json", serde_json::to_string_pretty(report)? + "\n")?;
    let mut csv =
        String::from("generation,best_error,mean_error,mutation_rate,evaluations,elapsed_s\n");
    for g in &result.ga.history {
        csv += &format!(
            "{},{},{},{},{},{:.4}\n",
            g.generation, g.best, g.mean, g.mutation_rate, g.evaluations, g.elapsed_s
        );
    }
    write("convergence.csv", csv)?;
    // The baselines the fit must beat, beside the answer.
    for (file, positions, what) in [
        (
            "ga_morph.obj",
            &result.ga_morph,
            "the RBF morph from the GA's feature points (the paper's result, before the dense stage)",
        ),
        (
            "initial_morph.obj",
            &result.initial_morph,
            "the RBF morph from the detected points only (the GA's starting point)",
        ),
        (
            "placed_prototype.obj",
            &result.placed_prototype,
            "the prototype unchanged, placed by the head frames only",
        ),
        (
            "similarity_prototype.obj",
            &result.similarity_prototype,
            "the prototype moved by the similarity fitted to the detected points",
        ),
    ] {
        let mesh = crate::mesh::TriMesh::new(positions.clone(), result.morphed.triangles.clone());
        write_prototype_obj(
            &dir.join(file),
            &mesh,
            layout,
            &[&format!("facemorph: {what}")],
        )?;
    }
    Ok(())
}
