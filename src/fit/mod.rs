//! The whole fit (DESIGN §2): frame both heads, detect the easy points on the target,
//! guess the rest with an RBF trained on the detected pairs, search them with the GA,
//! morph, register the prototype densely onto the target (the dense stage; the GA's
//! points as landmarks only when `--landmark-weight` asks), and carry the rig over.
//!
//! Everything the GA needs is computed once before its loop: the prototype's morph
//! operator ([`PreparedPrototype`], reusable across targets), and the target's samples
//! and range image ([`PreparedTarget`]).

mod eyes;
mod mirror;
mod orient;
mod outputs;
mod overlay;
mod pose;
mod prepare;
mod reach;
mod strain;

pub use eyes::{
    BLINK_TRIED, EyesPose, GAP_RATIO, GAP_TRIGGER, LOWER_LID_STRAIN, MOVED_AWAY, eye_gaps,
    moved_away, with_blinks,
};
pub use mirror::{MirrorMap, Mirrored, complete_by_mirror};
pub use orient::{ORIENT_MARGIN, choose_axes};
pub use outputs::{FitReport, write_outputs};
pub use pose::{
    JAW_MIN, JAW_SHARE, JawPose, LIPS_APART, corners_raised, jaw_contractions, jaw_pose,
    lip_heights, lip_opening, posed_template,
};
pub use prepare::{PreparedPrototype, PreparedTarget};
pub use reach::{REACH_RETRY, REACH_RETRY_PULL, REACH_TOLERANCE, REACH_WARNING, Reach, reach};
pub use strain::{
    CORNERS_RAISED, POSES, Pose, RegionEdges, STRAIN_RATIO, STRAIN_TRIGGER, TemplateChoice,
    lower_face_edges, pose_contractions, posed, posed_by, region_edges, region_strain,
};

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::dense::{
    DenseError, DenseParams, DenseResult, DisplacementField, EarPose, EarReport, ReachPulls,
    StepStats, out_of_reach_pull, place_ear, register_nicp,
};
use crate::detect::DetectError;
use crate::eval::{Backend, CpuEvaluator, EvalError, Evaluator};
use crate::ga::{
    Codec, GaParams, GaProblem, GaResult, GenerationStats, PolishParams, PolishResult, Projection,
    polish, run_ga,
};
use crate::mesh::{AxisConvention, MeshError, TriMesh, UprightTurn};
use crate::rbf::{RbfError, RbfNetwork, RbfOptions};
use crate::rig::{Prototype, Rig};
use crate::sampling::SamplingParams;

/// Moving the morphed vertices onto the target after the GA (beyond the paper).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Refine {
    /// The paper's result: the RBF morph as it is.
    None,
    /// Cylindrical projection of every vertex onto the target where it has surface and
    /// the move is small (Noh and Neumann).
    Cylindrical,
}

/// The dense stage after the GA (DESIGN §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Dense {
    /// The paper's result: the RBF morph from the GA's points.
    None,
    /// Optimal-step non-rigid ICP of the overlaid prototype onto the target
    /// ([`crate::dense`]; the GA's points are landmarks only with a landmark weight).
    #[default]
    Nicp,
}

/// Where the GA starts the feature points it searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// `dense` where the dense stage runs without the GA's points as landmarks;
    /// otherwise whichever of `overlay` and `detected` has the lower E.
    #[default]
    Auto,
    /// The prototype's own points, projected onto the target it is laid over (the
    /// frame's ICP overlay): better where the heads differ little (the ICT heads).
    Overlay,
    /// The paper's §2: an RBF trained on the detected pairs sends them to the target,
    /// then they are projected onto it.
    Detected,
    /// Where the dense stage (run first) puts every feature point, the detected ones
    /// too: the whole surface places them better than the detectors' extremes.
    Dense,
}

/// How the GA runs from its start: how long, how hard its points are held to where
/// they start, and whether its candidates are projected onto the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaPlan {
    pub generations: usize,
    /// Rounds of compass search after the GA.
    pub polish: usize,
    /// See [`FitParams::anchor`].
    pub anchor: f64,
    pub projection: Projection,
}

impl GaPlan {
    /// From the dense stage's points, which start near the answer (held-out tune set,
    /// docs/ga-stage.md): 10 generations kept the points and the GA's morph where 20
    /// put them; a firmer anchor kept the points nearer the registration's (which E
    /// cannot tell from points slid along the surface); and no projection, since the
    /// points lie on the target already and the range image's projection moves those
    /// where a ray from the axis meets the surface twice (under the nose and the chin:
    /// it raised the start's E 300-fold on the built-in head).
    pub const REFINE: GaPlan = GaPlan {
        generations: 10,
        polish: 5,
        anchor: 2.0,
        projection: Projection::None,
    };
    /// From the overlay or the detected pairs: the search of docs/ga-stage.md, "The
    /// fit's budget".
    pub const SEARCH: GaPlan = GaPlan {
        generations: 50,
        polish: 10,
        anchor: 0.5,
        projection: Projection::Evaluate,
    };
}

/// The most past solves `--anderson` combines: more buys no fewer iterations (depths 2,
/// 3, 4 and 6 took 76 iterations a fit on 34 tune heads) and costs a product per vertex
/// each.
const MAX_ANDERSON: usize = 8;

/// Radius over which the rig's points blend the dense stage's vertex displacements,
/// skull breadths (about 1.5 cm on an adult head; muscle attachments lie up to about
/// 1 cm under the skin).
const RIG_FIELD_RADIUS: f64 = 0.1;

/// Everything a fit can be told; `Default` is `facemorph fit` without options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitParams {
    /// The target's own axes (the turned target's, where `target_turn` is given).
    pub target_convention: AxisConvention,
    /// Where the target is turned any way in its file: the turn that stands it upright
    /// first ([`crate::mesh::upright_turn`]).
    #[serde(default)]
    pub target_turn: Option<UprightTurn>,
    pub rbf: RbfOptions,
    /// The network that makes the initial guess from the detected pairs.
    pub initial_rbf: RbfOptions,
    pub sampling: SamplingParams,
    pub ga: GaParams,
    pub refine: Refine,
    /// Largest refinement move, skull breadths.
    pub refine_max: f64,
    /// Let the GA move every non-detected point, also those outside the sampled band
    /// (which E cannot see).
    pub search_all: bool,
    /// Pull of each searched point towards its initial guess: moving every point by
    /// a distance d costs as much as a radial gap of `anchor`·d on every sample.
    pub anchor: f64,
    /// Rounds of compass search after the GA ([`crate::ga::polish`]); 0 = the GA's
    /// answer as it is.
    #[serde(default)]
    pub polish: usize,
    /// Where the searched points start.
    #[serde(default)]
    pub start: Start,
    /// The dense stage after the GA.
    #[serde(default)]
    pub dense: Dense,
    #[serde(default)]
    pub dense_params: DenseParams,
    /// Whether the dense stage opens the template's jaw where the target's mouth is open.
    #[serde(default)]
    pub open_jaw: OpenJaw,
    /// Whether the dense stage poses the template where a smile or a filled open mouth
    /// shows.
    #[serde(default)]
    pub pose_template: PoseTemplate,
    /// Whether the dense stage shuts the template's eyes where the target's are shut.
    #[serde(default)]
    pub eyes_shut: EyesShut,
    /// The gap around an eye over which [`EyesShut::Auto`] tries it shut ([`eye_gaps`],
    /// a share of the eye's width).
    #[serde(default = "default_eyes_gap")]
    pub eyes_gap: f64,
    /// Whether what a one-sided scan lacks is taken from the side it has ([`mirror`]).
    #[serde(default)]
    pub mirror_missing: MirrorMissing,
}

fn default_eyes_gap() -> f64 {
    GAP_TRIGGER
}

/// Whether the dense stage registers again from the prototype with an eye shut by its
/// rig's blink, where the registration and the target lie apart around that eye
/// ([`eye_gaps`]), keeping the eye shut where that closes the gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum EyesShut {
    /// Where the gap around an eye is over 0.02 of its width: that eye's blink at 0.5,
    /// kept where the gap falls under 0.85 of the open one's and the lower lid is not
    /// dragged; on the eyes-shut tune heads the upper lids went from 2.66 to 1.82 mm
    /// (docs/dense-stage.md, "Session 34")
    #[default]
    Auto,
    /// The template's eyes as the prototype has them
    Never,
}

/// Whether the dense stage registers again from the prototype posed with the rig's
/// expressions ([`strain::POSES`]) where the closed template's registration stretched
/// the lower face ([`strain::STRAIN_TRIGGER`]) or the target's mouth corners are raised
/// ([`strain::CORNERS_RAISED`]), keeping the pose that stretches it least.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum PoseTemplate {
    /// Where the closed template's lower-face strain is over 0.0125 and a pose's under 0.8
    /// of it, or the target's mouth corners sit over 0.065 of its width higher than the
    /// prototype's and the smile's strain is under the closed one's: on the held-out tune
    /// heads' smiles the face error went from 1.81 to 1.64 mm (docs/dense-stage.md,
    /// "Sessions 25 and 26")
    #[default]
    Auto,
    /// The template as the prototype has it (or as the jaw's rule opened it)
    Never,
    /// The prototype smiling (its rig's `happiness` at 0.8), whatever the measures say,
    /// where the jaw's rule did not open it: for a smile the measures miss (a closed mouth
    /// smiling slightly)
    Smile,
}

/// Whether the dense stage registers again from the prototype with its jaw open, where
/// its first registration finds the target's lips apart ([`jaw_pose`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum OpenJaw {
    /// Where the lips are apart by more than a tenth of the mouth's width beyond the
    /// prototype's: on the held-out tune heads with the jaw open 0.6 the face error went
    /// from 1.97 to 1.64 mm, the lower lip from 4.2 to 2.4 (docs/dense-stage.md,
    /// "Session 24")
    #[default]
    Auto,
    /// The template's mouth as the prototype has it
    Never,
}

impl Default for FitParams {
    fn default() -> Self {
        FitParams {
            target_convention: AxisConvention::default(),
            target_turn: None,
            // Measured (examples/02_rbf_oracle on the ICT heads): with the true feature
            // points, displacements give the smallest error, face and whole head.
            rbf: RbfOptions {
                displacement: true,
                ..RbfOptions::default()
            },
            // Six detected points carry little shape; an affine term lets them carry
            // the head's size and proportions.
            initial_rbf: RbfOptions {
                lambda: 1e-6,
                affine: true,
                displacement: false,
            },
            sampling: SamplingParams::default(),
            ga: GaParams {
                generations: GaPlan::REFINE.generations,
                projection: GaPlan::REFINE.projection,
                ..GaParams::default()
            },
            refine: Refine::None,
            refine_max: 0.03,
            search_all: false,
            anchor: GaPlan::REFINE.anchor,
            polish: GaPlan::REFINE.polish,
            start: Start::Auto,
            dense: Dense::Nicp,
            dense_params: DenseParams::default(),
            open_jaw: OpenJaw::Auto,
            pose_template: PoseTemplate::Auto,
            eyes_shut: EyesShut::Auto,
            eyes_gap: GAP_TRIGGER,
            mirror_missing: MirrorMissing::Auto,
        }
    }
}

/// When the dense stage's fit takes what a one-sided scan lacks from the mirror image
/// of the side it has ([`mirror::complete_by_mirror`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum MirrorMissing {
    /// Where over 150 prototype vertices lie 0.1 breadths or more from the scan and their
    /// mirror partners on it, and the fit is mirror-symmetric about a plane where the
    /// scan has both sides: a head without 40% of one side went from 3.86 to 2.66 mm
    /// (docs/dense-stage.md, "Session 30"); no held-out head has such a gap
    #[default]
    Auto,
    /// The part the scan lacks as the dense stage carried the fit into it
    Never,
}

impl FitParams {
    /// These parameters with the paper's method as published in place of what this
    /// crate adds (`--preset paper`): RBF of positions, no anchor, no polish, the start
    /// from the detected pairs, roulette selection, no refinement.
    /// The GA's generations and projection stay as they are (`with_plan(GaPlan::SEARCH)`
    /// gives the search's).
    pub fn paper_method(mut self) -> FitParams {
        self.rbf.affine = false;
        self.rbf.displacement = false;
        self.anchor = 0.0;
        self.polish = 0;
        self.start = Start::Detected;
        self.ga.selection = crate::ga::Selection::Roulette;
        self.refine = Refine::None;
        self.dense = Dense::None;
        self
    }

    /// Whether the GA starts from the dense stage's points: `--start dense`, or `auto`
    /// where the dense stage runs first (on, without the GA's points as landmarks).
    pub fn starts_dense(&self) -> bool {
        self.start == Start::Dense || (self.start == Start::Auto && self.dense_needs_no_ga())
    }

    /// Whether the dense stage runs and needs nothing from the GA (no landmark weight):
    /// then it can run first, or beside the GA.
    fn dense_needs_no_ga(&self) -> bool {
        self.dense == Dense::Nicp && self.dense_params.landmark_weight == 0.0
    }

    /// The plan that suits where the GA starts: [`GaPlan::REFINE`] from the dense
    /// stage's points, [`GaPlan::SEARCH`] otherwise.
    pub fn default_plan(&self) -> GaPlan {
        if self.starts_dense() {
            GaPlan::REFINE
        } else {
            GaPlan::SEARCH
        }
    }

    /// These parameters with the GA's generations, polish, anchor and projection from
    /// `plan`.
    pub fn with_plan(mut self, plan: GaPlan) -> FitParams {
        self.ga.generations = plan.generations;
        self.ga.projection = plan.projection;
        self.polish = plan.polish;
        self.anchor = plan.anchor;
        self
    }

    /// Every option inside the range it works in.
    ///
    /// # Errors
    /// [`FitError::BadParameter`] naming the first option that is not.
    pub fn check(&self) -> Result<(), FitError> {
        let g = &self.ga;
        let s = &self.sampling;
        let d = &self.dense_params;
        let fine = |x: f64| x.is_finite();
        let positive = |x: f64| fine(x) && x > 0.0;
        let at_least_0 = |x: f64| fine(x) && x >= 0.0;
        let rules = [
            (
                self.start != Start::Dense || self.dense_needs_no_ga(),
                "--start",
                "dense".to_string(),
                "used with the dense stage on (--dense nicp) and --landmark-weight 0",
            ),
            (
                g.population >= 2,
                "--population",
                g.population.to_string(),
                "at least 2",
            ),
            (
                g.generations >= 1,
                "--generations",
                g.generations.to_string(),
                "at least 1",
            ),
            (
                (1..=30).contains(&g.bits),
                "--bits",
                g.bits.to_string(),
                "from 1 to 30",
            ),
            (
                fine(g.cube) && g.cube > 0.0,
                "--cube",
                g.cube.to_string(),
                "a positive number",
            ),
            (
                (0.0..=1.0).contains(&g.mutation_min)
                    && (g.mutation_min..=1.0).contains(&g.mutation_max),
                "mutation rates",
                format!("[{}, {}]", g.mutation_min, g.mutation_max),
                "0 <= min <= max <= 1",
            ),
            (
                fine(g.mutation_step) && g.mutation_step >= 0.0,
                "mutation step",
                g.mutation_step.to_string(),
                "0 or more",
            ),
            (
                (0.0..=1.0).contains(&g.crossover_rate),
                "crossover rate",
                g.crossover_rate.to_string(),
                "from 0 to 1",
            ),
            (
                fine(g.flips_per_mutation) && g.flips_per_mutation > 0.0,
                "flips per mutation",
                g.flips_per_mutation.to_string(),
                "a positive number",
            ),
            (
                g.time_limit.is_none_or(|t| fine(t) && t >= 0.0),
                "--time-limit",
                g.time_limit.map_or_else(String::new, |t| t.to_string()),
                "0 seconds or more",
            ),
            (
                fine(self.anchor) && self.anchor >= 0.0,
                "--anchor",
                self.anchor.to_string(),
                "0 or more",
            ),
            (
                fine(self.rbf.lambda) && self.rbf.lambda >= 0.0,
                "--lambda",
                self.rbf.lambda.to_string(),
                "0 or more",
            ),
            (
                s.planes >= 1,
                "--planes",
                s.planes.to_string(),
                "at least 1",
            ),
            (
                s.heights >= 1,
                "--heights",
                s.heights.to_string(),
                "at least 1",
            ),
            (
                fine(s.alpha_max_deg) && s.alpha_max_deg > 0.0 && s.alpha_max_deg <= 180.0,
                "--alpha-max",
                s.alpha_max_deg.to_string(),
                "in (0, 180] degrees",
            ),
            (
                positive(d.stiffness_start) && positive(d.stiffness_end),
                "--stiffness-start / --stiffness-end",
                format!("{} / {}", d.stiffness_start, d.stiffness_end),
                "positive numbers",
            ),
            (
                d.steps >= 1 && d.iterations >= 1,
                "--dense-steps / --dense-iterations",
                format!("{} / {}", d.steps, d.iterations),
                "at least 1",
            ),
            (
                positive(d.max_distance) && positive(d.max_distance_end),
                "--match-distance / --match-distance-end",
                format!("{} / {}", d.max_distance, d.max_distance_end),
                "positive numbers (skull breadths)",
            ),
            (
                fine(d.max_angle_deg) && d.max_angle_deg > 0.0 && d.max_angle_deg <= 180.0,
                "--match-angle",
                d.max_angle_deg.to_string(),
                "in (0, 180] degrees",
            ),
            (
                (0.0..=1.0).contains(&d.plane_share),
                "--plane-share",
                d.plane_share.to_string(),
                "from 0 to 1",
            ),
            (
                positive(d.gamma),
                "--translation-weight",
                d.gamma.to_string(),
                "a positive number",
            ),
            (
                at_least_0(d.robust_scale)
                    && at_least_0(d.robust_scale_end)
                    && ((d.robust_scale > 0.0) == (d.robust_scale_end > 0.0)),
                "--robust-scale / --robust-scale-end",
                format!("{} / {}", d.robust_scale, d.robust_scale_end),
                "both 0 (off) or both positive",
            ),
            (
                d.anderson <= MAX_ANDERSON,
                "--anderson",
                d.anderson.to_string(),
                "from 0 (off) to 8 past solves",
            ),
            (
                at_least_0(d.shape_weight) && at_least_0(d.shape_fade),
                "--shape-weight / --shape-fade",
                format!("{} / {}", d.shape_weight, d.shape_fade),
                "0 or more",
            ),
            (
                at_least_0(d.landmark_weight)
                    && at_least_0(d.backward_weight)
                    && at_least_0(d.reach_weight)
                    && at_least_0(d.ear_weight),
                "--landmark-weight / --backward-weight / --reach-weight / --ear-weight",
                format!(
                    "{} / {} / {} / {}",
                    d.landmark_weight, d.backward_weight, d.reach_weight, d.ear_weight
                ),
                "0 or more",
            ),
        ];
        match rules.into_iter().find(|r| !r.0) {
            Some((_, name, value, want)) => Err(FitError::BadParameter(format!(
                "{name} = {value}: must be {want}"
            ))),
            None => Ok(()),
        }
    }
}

/// Why a fit failed.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("the target is not a head in the stated frame")]
    Detect(#[from] DetectError),
    #[error("the prototype is not a head in its rig's frame")]
    PrototypeDetect(#[source] DetectError),
    #[error(transparent)]
    Rbf(#[from] RbfError),
    #[error(transparent)]
    Eval(#[from] EvalError),
    #[error("the dense stage failed")]
    Dense(#[from] DenseError),
    #[error("{0}")]
    BadParameter(String),
    #[error(
        "the prototype's rig has no feature point with a detector; the fit needs the detected points (top of head, nose tip, …)"
    )]
    NoDetectedPoints,
}

/// The dense stage's run as the fit made it: the result, its wall time, and the second
/// run with the reach pulls where there was one.
struct DenseRun {
    result: DenseResult,
    seconds: f64,
    retry: Option<ReachRetry>,
    ears: Vec<EarReport>,
    /// Of `seconds`, the time [`place_ears`] took.
    ears_seconds: f64,
    /// How much of the target `result` reaches, where the reach retry measured it (in
    /// frame units): the fit's own reach when nothing moves the mesh after.
    reach: Option<Reach>,
    /// Where the first registration or the target's own mouth rim found the mouth
    /// open: how the template's jaw was opened for the registration kept.
    jaw: Option<JawPose>,
    /// Where poses of the template were tried ([`strain::try_poses`]): why, and the one kept.
    template: Option<strain::TemplateChoice>,
    /// Where the registration lay apart from the target around an eye: the blinks tried
    /// and kept ([`eyes::try_shut`]).
    eyes: Option<EyesPose>,
}

/// One registration of the dense stage and its reach retry.
struct Registration {
    result: DenseResult,
    retry: Option<ReachRetry>,
    reach: Option<Reach>,
}

/// The ears' poses on the target ([`crate::dense::place_ear`]) around the rig's
/// feature points `ear_left` and `ear_right` (any the rig has), those that found an
/// ear to pull the dense stage towards, and what each found; none without
/// [`DenseParams::ear_weight`].
fn place_ears(
    proto: &PreparedPrototype,
    tgt: &PreparedTarget,
    dense: &DenseParams,
) -> (Vec<EarPose>, Vec<EarReport>) {
    if dense.ear_weight <= 0.0 {
        return (Vec::new(), Vec::new());
    }
    let normals = proto.framed.vertex_normals();
    let to_target_units = 1.0 / tgt.frame.to_frame.scale;
    let mut used = Vec::new();
    let mut reports = Vec::new();
    for f in (proto.prototype.rig.feature_points.iter())
        .filter(|f| EAR_POINTS.contains(&f.name.as_str()))
    {
        let Some(pose) = place_ear(
            &proto.framed,
            &normals,
            f.vertex as usize,
            &tgt.matcher,
            tgt.points.breadth,
        ) else {
            continue;
        };
        reports.push(EarReport {
            name: f.name.clone(),
            cost: pose.cost,
            cost_unmoved: pose.cost_unmoved,
            moved: pose.moved * to_target_units,
            stability: pose.stability,
            used: pose.found,
        });
        if pose.found {
            used.push(pose);
        }
    }
    (used, reports)
}

/// The rig's feature points that [`place_ears`] places the ears around.
pub const EAR_POINTS: [&str; 2] = ["ear_left", "ear_right"];

/// The dense stage's second run, with the reach pulls ([`ReachPulls::Auto`]): the share
/// of the target each run reached, and whether the second's result was kept (it
/// reached more).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReachRetry {
    pub first: f64,
    pub second: f64,
    pub kept: bool,
}

impl std::fmt::Display for ReachRetry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the dense stage reached {:.1}% of the target, under {:.0}%, so it ran again pulled by the rest: {:.1}%, {}",
            100.0 * self.first,
            100.0 * REACH_RETRY,
            100.0 * self.second,
            if self.kept { "kept" } else { "not kept" }
        )
    }
}

/// The result of a fit, in the target's frame and in its own coordinates.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// Morphed prototype in the target's own coordinates and units, prototype order:
    /// the dense stage's result, or the GA's RBF morph without it.
    pub morphed: TriMesh,
    /// The RBF morph of the GA's points (the paper's result), target's own coordinates.
    pub ga_morph: Vec<DVec3>,
    /// What each step of the dense stage did (empty without it).
    pub dense_steps: Vec<StepStats>,
    /// Target feature points (#K, rig order), target's own coordinates.
    pub feature_points: Vec<DVec3>,
    /// The same in the target's frame.
    pub feature_points_frame: Vec<DVec3>,
    /// The initial guess (#K, target frame), before the GA.
    pub initial_points_frame: Vec<DVec3>,
    /// Which start the initial guess is (what `--start auto` picked).
    pub start: Start,
    /// Feature points the GA searched (rig indices).
    pub searched: Vec<usize>,
    /// The RBF morph of the initial guess (target's own coordinates): the baseline
    /// "RBF from the detected points only".
    pub initial_morph: Vec<DVec3>,
    /// The prototype as framed, placed in the target's coordinates: the baseline
    /// "prototype unchanged".
    pub placed_prototype: Vec<DVec3>,
    /// The prototype moved by the similarity that best maps its detected points onto
    /// the target's: the baseline "similarity from detected points only".
    pub similarity_prototype: Vec<DVec3>,
    pub ga: GaResult,
    /// The compass search after the GA: its answer is the fit's, unless `kept_start`.
    pub polish: PolishResult,
    /// The start's objective was no worse than the GA's and the polish's answer, so
    /// the start is the answer.
    pub kept_start: bool,
    /// The paper's E (without the anchor) of the initial guess and of the answer.
    pub error_e: (f64, f64),
    /// How the target was framed, and the points detected on it (frame coordinates).
    pub target_frame: crate::mesh::HeadFrame,
    /// The target's triangles faced into its surface and were fitted reversed.
    pub target_inside_out: bool,
    /// How rough the target is for its shape, and whether the dense stage matched it
    /// smoothed ([`crate::dense::SmoothTarget`]).
    pub target_roughness: Option<f64>,
    pub target_smoothed: bool,
    pub target_points: crate::detect::HeadPoints,
    /// The detectors' points on the prototype, its own coordinates: the RBF centres of
    /// the detected feature points (between vertices), where their target points belong.
    pub prototype_detected: Vec<DVec3>,
    /// The transferred rig for the morphed face.
    pub rig: Rig,
    /// How much of the target the fit reaches (the target's units).
    pub reach: Reach,
    /// Where the dense stage ran again with the reach pulls ([`ReachPulls::Auto`]).
    pub reach_retry: Option<ReachRetry>,
    /// Where the dense stage found the target's mouth open and registered again from
    /// the prototype with its jaw open ([`OpenJaw::Auto`]).
    pub jaw: Option<JawPose>,
    /// Where poses of the template were tried (the lower face stretched or the mouth's
    /// corners raised, [`PoseTemplate::Auto`]; or [`PoseTemplate::Smile`]): the poses
    /// registered from and the one kept.
    pub template: Option<strain::TemplateChoice>,
    /// Where the registration lay apart from the target around an eye
    /// ([`EyesShut::Auto`]): the gaps, the blinks tried and those kept.
    pub eyes: Option<EyesPose>,
    /// What a one-sided scan lacked, taken from the side it has (`None`: nothing moved).
    pub mirrored: Option<mirror::Mirrored>,
    /// What the dense stage found of each ear ([`crate::dense::place_ear`]; empty
    /// without the dense stage or `ear_weight`).
    pub ears: Vec<EarReport>,
    /// Wall time of each stage, seconds.
    pub timings: Vec<(String, f64)>,
    pub evaluator: String,
}

/// Fits `prototype` onto `target` with the CPU evaluator.
///
/// # Errors
/// [`FitError`] when either mesh is unusable or not a head, or the RBF system fails.
pub fn fit(
    prototype: &Prototype,
    target: &TriMesh,
    params: &FitParams,
    backend: &Backend,
    on_generation: &mut dyn FnMut(&GenerationStats),
) -> Result<FitResult, FitError> {
    let t0 = Instant::now();
    let proto = PreparedPrototype::new(prototype, params.rbf)?;
    let t_proto = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let tgt = PreparedTarget::new(target, params, &proto.framed, &proto.points)?;
    let t_target = t1.elapsed().as_secs_f64();
    let mut result = fit_prepared(&proto, &tgt, params, backend, on_generation)?;
    result
        .timings
        .insert(0, ("prepare_target".into(), t_target));
    result
        .timings
        .insert(0, ("prepare_prototype".into(), t_proto));
    Ok(result)
}

/// What the GA searches on one (prototype, target): the feature points held fixed (the
/// detected pairs, then the points E cannot see), the initial guess of every feature
/// point, and the morph as a function of the free points.
#[derive(Debug, Clone)]
pub struct SearchSpace {
    /// (feature point, position in the target frame); the first `detected` are the
    /// detected points.
    pub fixed: Vec<(usize, DVec3)>,
    pub detected: usize,
    /// The detected pairs as the detectors found them (target frame).
    pub pairs: Vec<(usize, DVec3)>,
    /// Initial guess of every feature point (where the GA starts), target frame.
    pub initial: Vec<DVec3>,
    /// Which start `initial` is: never [`Start::Auto`] (which picks one of the others).
    pub start: Start,
    /// Every feature point as the RBF trained on the detected pairs places it (paper
    /// §2), projected: the baseline "RBF from the detected points only".
    pub detected_only: Vec<DVec3>,
    pub reduced: Arc<crate::rbf::ReducedMorph>,
    /// Initial guess of the free points, in `reduced.free` order.
    pub free_initial: Vec<DVec3>,
}

/// How near the target (skull breadths) a detected point the dense registration
/// placed must be for it to be taken onto the target (`SearchSpace::new`).
const SNAP_DISTANCE: f64 = 0.02;

impl SearchSpace {
    /// The search of `proto` onto `tgt` under `params`.
    ///
    /// # Errors
    /// [`FitError::NoDetectedPoints`] when the rig has no detected points, and RBF
    /// errors.
    pub fn new(
        proto: &PreparedPrototype,
        tgt: &PreparedTarget,
        params: &FitParams,
        registered: Option<&[DVec3]>,
    ) -> Result<SearchSpace, FitError> {
        let rig = &proto.prototype.rig;
        // Where the dense registration puts each feature point: its vertex, or for a
        // detected point (centred where the detector finds it, between vertices) the
        // registration's displacement field there, taken to the target's closest point
        // where that is near (the field's nose tip is a little off a sharp surface).
        // Projected along the range image's rays instead (level from the axis), the
        // crown's point, where the surface is level too, slid 8.9 mm from where it
        // belongs on the tune draws' heads (6.6 at the median), against 3.6 (3.1) as the
        // field has it; to the closest point however far, the back's point of a
        // face-only scan went to the scan's rim.
        let dense_points: Option<Vec<DVec3>> = match (params.start, registered) {
            (Start::Auto | Start::Dense, Some(moved)) => {
                let field = DisplacementField::new(
                    &proto.framed.positions,
                    moved,
                    RIG_FIELD_RADIUS * tgt.points.breadth,
                );
                Some(
                    (rig.feature_points.iter().zip(&proto.centers))
                        .map(|(f, c)| match f.detect {
                            None => moved[f.vertex as usize],
                            Some(_) => {
                                let p = field.apply(*c);
                                let q = tgt.matcher.closest(p).0.point;
                                if p.distance(q) <= SNAP_DISTANCE * tgt.points.breadth {
                                    q
                                } else {
                                    p
                                }
                            }
                        })
                        .collect(),
                )
            }
            (Start::Dense, None) => {
                return Err(FitError::BadParameter(
                    "--start dense needs the dense stage's registration".into(),
                ));
            }
            _ => None,
        };
        // Detected pairs.
        let pairs: Vec<(usize, DVec3)> = rig
            .feature_points
            .iter()
            .enumerate()
            .filter_map(|(k, f)| f.detect.map(|d| (k, tgt.points.point(d))))
            .collect();
        if pairs.is_empty() {
            return Err(FitError::NoDetectedPoints);
        }
        let detected = pairs.len();
        // Initial guess (paper §2): an RBF trained on the detected pairs sends the other
        // prototype feature points to the target, then they are projected onto it.
        let det_centers: Vec<DVec3> = pairs.iter().map(|&(k, _)| proto.centers[k]).collect();
        let det_targets: Vec<DVec3> = pairs.iter().map(|&(_, y)| y).collect();
        let initial_net = RbfNetwork::new(&det_centers, params.initial_rbf)?;
        let guess = |k: usize, c: DVec3, overlay: bool| match pairs.iter().find(|f| f.0 == k) {
            Some(&(_, y)) => y,
            None if overlay => tgt.range.project(c),
            None => tgt.range.project(initial_net.map_point(c, &det_targets)),
        };
        let detected_only: Vec<DVec3> = (proto.centers.iter().enumerate())
            .map(|(k, c)| guess(k, *c, false))
            .collect();
        let overlay = || -> Vec<DVec3> {
            (proto.centers.iter().enumerate())
                .map(|(k, c)| guess(k, *c, true))
                .collect()
        };
        let (initial, start): (Vec<DVec3>, Start) = match (params.start, dense_points) {
            (Start::Detected, _) => (detected_only.clone(), Start::Detected),
            (Start::Overlay, _) => (overlay(), Start::Overlay),
            (_, Some(y)) => (y, Start::Dense),
            (Start::Auto | Start::Dense, None) => {
                // E of both starts, every non-detected point free: the lower one wins.
                let both = [overlay(), detected_only.clone()];
                let reduced = Arc::new(proto.operator.reduce(&pairs));
                let free =
                    |y: &[DVec3]| -> Vec<DVec3> { reduced.free.iter().map(|&k| y[k]).collect() };
                let e =
                    CpuEvaluator::new(reduced.clone(), proto.triangles.clone(), tgt.setup.clone())
                        .evaluate(&[free(&both[0]), free(&both[1])])?;
                let [over, det] = both;
                if e[0] <= e[1] {
                    (over, Start::Overlay)
                } else {
                    (det, Start::Detected)
                }
            }
        };
        // The GA searches the points E can see (in the sampled band, in front of the
        // axis); the others keep their projected initial guess, since E cannot tell
        // where they belong and a search would only let them drift.
        let grid = &tgt.setup.grid;
        let (y_lo, y_hi) = (grid.heights[0], *grid.heights.last().expect("heights"));
        let amax = params.sampling.alpha_max_deg.to_radians() + 1e-9;
        let visible = |p: DVec3| {
            p.y >= y_lo && p.y <= y_hi && (p.x - grid.axis_x).atan2(p.z - grid.axis_z).abs() <= amax
        };
        // From the dense start the detected points, too, are where the registration
        // put them: the whole surface places them better than the detectors' extremes.
        let mut fixed: Vec<(usize, DVec3)> = match start {
            Start::Dense => pairs.iter().map(|&(k, _)| (k, initial[k])).collect(),
            _ => pairs.clone(),
        };
        for (k, p) in initial.iter().enumerate() {
            if rig.feature_points[k].detect.is_none() && !(params.search_all || visible(*p)) {
                fixed.push((k, *p));
            }
        }
        let reduced = Arc::new(proto.operator.reduce(&fixed));
        let free_initial = reduced.free.iter().map(|&k| initial[k]).collect();
        Ok(SearchSpace {
            fixed,
            detected,
            pairs,
            initial,
            start,
            detected_only,
            reduced,
            free_initial,
        })
    }
}

/// The fit on prepared inputs (what batch runs reuse).
///
/// # Errors
/// As [`fit`].
pub fn fit_prepared(
    proto: &PreparedPrototype,
    tgt: &PreparedTarget,
    params: &FitParams,
    backend: &Backend,
    on_generation: &mut dyn FnMut(&GenerationStats),
) -> Result<FitResult, FitError> {
    params.check()?;
    let t0 = Instant::now();
    let dense_stage = |landmarks: &[(usize, DVec3)]| -> Result<DenseRun, FitError> {
        let t = Instant::now();
        let (ears, ear_reports) = place_ears(proto, tgt, &params.dense_params);
        let ears_seconds = t.elapsed().as_secs_f64();
        // One registration of `template` (the prototype as framed, or posed), again
        // with the reach pulls where it reaches too little.
        let run = |template: &TriMesh, dense: &DenseParams| {
            register_nicp(
                template,
                &proto.lip_slit,
                &tgt.matcher,
                landmarks,
                &ears,
                tgt.points.breadth,
                dense,
            )
        };
        // A first run's `result` from `template`, run again with the reach pulls where
        // it reaches too little of the target (a pose tried is first run without them).
        let finish =
            |template: &TriMesh, mut result: DenseResult| -> Result<Registration, FitError> {
                let d = &params.dense_params;
                let mut retry = None;
                let mut reach_kept = None;
                // `Auto`: again with the reach pulls where this run reaches too little of the
                // target and what it misses would pull (REACH_RETRY, REACH_RETRY_PULL).
                if d.reach_pulls == ReachPulls::Auto && d.reach_weight > 0.0 {
                    let registered = |r: &DenseResult| {
                        TriMesh::new(r.positions.clone(), proto.framed.triangles.clone())
                    };
                    let tolerance = REACH_TOLERANCE * tgt.points.breadth;
                    let reached = |m: &TriMesh| reach(m, &tgt.framed, tolerance);
                    let fitted = registered(&result);
                    let first = reached(&fitted)?;
                    reach_kept = Some(first);
                    if first.within < REACH_RETRY
                        && out_of_reach_pull(&fitted, &tgt.matcher, tgt.points.breadth, d)?
                            >= REACH_RETRY_PULL
                    {
                        let pulled = run(
                            template,
                            &DenseParams {
                                reach_pulls: ReachPulls::Always,
                                ..*d
                            },
                        )?;
                        let second = reached(&registered(&pulled))?;
                        let kept = second.within > first.within;
                        if kept {
                            result = pulled;
                            reach_kept = Some(second);
                        }
                        retry = Some(ReachRetry {
                            first: first.within,
                            second: second.within,
                            kept,
                        });
                    }
                }
                Ok(Registration {
                    result,
                    retry,
                    reach: reach_kept,
                })
            };
        let register = |template: &TriMesh| finish(template, run(template, &params.dense_params)?);
        let mut registration = register(&proto.framed)?;
        // The template's contractions for the registration kept.
        let mut pose: BTreeMap<String, f64> = BTreeMap::new();
        // Where the lips came out apart, again from the template with its jaw open.
        let jaw = match params.open_jaw {
            OpenJaw::Auto => jaw_pose(proto, &registration.result.positions, &tgt.matcher),
            OpenJaw::Never => None,
        };
        let mut template = None;
        let opened = jaw.and_then(|j| {
            let c = jaw_contractions(proto, j.jaw)?;
            posed(proto, &c).map(|m| (c, m))
        });
        if let Some((c, posed)) = opened {
            registration = register(&posed)?;
            pose = c;
        } else if params.pose_template != PoseTemplate::Never {
            // Where the closed template stretched the lower face, from each pose too (or
            // from the smile as asked); the reach pulls, where they are needed, only for
            // the pose kept.
            let trials = strain::try_poses(
                proto,
                &registration.result.positions,
                &tgt.matcher,
                params.pose_template == PoseTemplate::Smile,
                |t| run(t, &params.dense_params),
            )?;
            if let Some(trials) = trials {
                if let Some((c, posed, result)) = trials.kept {
                    registration = finish(&posed, result)?;
                    pose = c;
                }
                template = Some(trials.choice);
            }
        }
        // Where the target and the registration lie apart around an eye, again from that
        // template with the eye shut; each eye's blink kept where it closes the gap.
        let mut eyes = None;
        if params.eyes_shut == EyesShut::Auto {
            let trial = eyes::try_shut(
                proto,
                &registration.result.positions,
                (&tgt.framed, &tgt.matcher),
                &pose,
                params.eyes_gap,
                |t| run(t, &params.dense_params),
            )?;
            if let Some(trial) = trial {
                if let Some((shut, result)) = trial.kept {
                    registration = finish(&shut, result)?;
                }
                eyes = Some(trial.pose);
            }
        }
        Ok(DenseRun {
            result: registration.result,
            seconds: t.elapsed().as_secs_f64(),
            retry: registration.retry,
            ears: ear_reports,
            ears_seconds,
            reach: registration.reach,
            jaw,
            template,
            eyes,
        })
    };
    // From `--start dense` the GA starts where the dense stage put the points, so the
    // dense stage comes first.
    let first = params
        .starts_dense()
        .then(|| dense_stage(&[]))
        .transpose()?;
    let space = SearchSpace::new(
        proto,
        tgt,
        params,
        first.as_ref().map(|r| r.result.positions.as_slice()),
    )?;
    let SearchSpace {
        pairs,
        initial,
        fixed: _,
        detected: _,
        start,
        detected_only,
        reduced,
        free_initial,
    } = space;
    let det_centers: Vec<DVec3> = pairs.iter().map(|&(k, _)| proto.centers[k]).collect();
    let det_targets: Vec<DVec3> = pairs.iter().map(|&(_, y)| y).collect();
    let t_setup = t0.elapsed().as_secs_f64() - first.as_ref().map_or(0.0, |r| r.seconds);

    // The dense stage starts from the prototype as overlaid; it needs the GA only for
    // its points as landmarks. Without them (the default) it runs on its own thread
    // beside the GA: its solves are single-threaded, so the two share the cores, and
    // on a GPU evaluator the CPU would otherwise idle during the GA.
    let (search, beside) = std::thread::scope(|scope| {
        let beside = (params.dense_needs_no_ga() && first.is_none())
            .then(|| scope.spawn(|| dense_stage(&[])));
        let search = search_points(
            proto,
            tgt,
            params,
            backend,
            &reduced,
            &free_initial,
            on_generation,
        );
        let beside = match beside {
            Some(h) => h
                .join()
                .expect("the dense stage's thread panicked")
                .map(Some),
            None => Ok(first),
        };
        Ok::<_, FitError>((search?, beside?))
    })?;
    let Search {
        ga,
        polished,
        kept_start,
        error_e,
        t_ga,
        t_polish,
        evaluator,
    } = search;

    let mut y = initial.clone();
    for (j, &k) in reduced.free.iter().enumerate() {
        y[k] = polished.best[j];
    }
    let ga_frame = proto.operator.apply(&y);
    let dense_run = match (params.dense, beside) {
        (Dense::None, _) => None,
        (Dense::Nicp, Some(r)) => Some(r),
        (Dense::Nicp, None) => {
            // The GA's points as landmarks on their rig vertices.
            let landmarks: Vec<(usize, DVec3)> = (proto.prototype.rig.feature_points.iter())
                .zip(&y)
                .map(|(f, p)| (f.vertex as usize, *p))
                .collect();
            Some(dense_stage(&landmarks)?)
        }
    };
    let jaw = dense_run.as_ref().and_then(|r| r.jaw);
    let template = dense_run.as_ref().and_then(|r| r.template.clone());
    let eyes = dense_run.as_ref().and_then(|r| r.eyes.clone());
    let (mut morphed_frame, dense_steps, t_dense, t_ears, reach_retry, ears, dense_reach) =
        match dense_run {
            None => (
                ga_frame.clone(),
                Vec::new(),
                0.0,
                0.0,
                None,
                Vec::new(),
                None,
            ),
            Some(r) => (
                r.result.positions,
                r.result.steps,
                r.seconds,
                r.ears_seconds,
                r.retry,
                r.ears,
                r.reach,
            ),
        };
    let t_finish = Instant::now();
    // A one-sided scan's missing side, from the side it has.
    let mirrored = if params.dense == Dense::Nicp && params.mirror_missing == MirrorMissing::Auto {
        mirror::complete_by_mirror(
            &mut morphed_frame,
            &proto.mirror,
            &tgt.matcher,
            tgt.points.breadth,
        )
    } else {
        None
    };
    if params.refine == Refine::Cylindrical {
        let limit = params.refine_max * tgt.points.breadth;
        for p in &mut morphed_frame {
            let q = tgt.range.project(*p);
            if q.distance(*p) <= limit {
                *p = q;
            }
        }
    }
    let t_reach = Instant::now();
    let reach = {
        // The dense stage measured its result's reach already, unless the refinement
        // moved it since (on a 1.4M-triangle scan a reach costs 0.35 s).
        let r = match (params.refine, dense_reach) {
            (Refine::None, Some(r)) => r,
            _ => {
                let fitted = TriMesh::new(
                    morphed_frame.clone(),
                    proto.prototype.mesh.triangles.clone(),
                );
                reach(&fitted, &tgt.framed, REACH_TOLERANCE * tgt.points.breadth)?
            }
        };
        // Frame units back to the target's.
        let k = 1.0 / tgt.frame.to_frame.scale;
        Reach {
            tolerance: r.tolerance * k,
            p99: r.p99 * k,
            farthest: r.farthest * k,
            ..r
        }
    };
    let t_reach = t_reach.elapsed().as_secs_f64();
    let back = tgt.frame.to_frame.inverse();
    let morphed = TriMesh::new(
        morphed_frame.iter().map(|p| back.apply(*p)).collect(),
        proto.prototype.mesh.triangles.clone(),
    );
    let feature_points = y.iter().map(|p| back.apply(*p)).collect();
    // The rig follows the final mesh: through the RBF network without the dense stage,
    // through the dense stage's displacement field with it.
    let rig = match params.dense {
        Dense::None => {
            let map = |q| proto.network.map_point(q, &y);
            outputs::transfer_rig(proto, tgt, params, &map, &morphed.positions)
        }
        Dense::Nicp => {
            let field = DisplacementField::new(
                &proto.framed.positions,
                &morphed_frame,
                RIG_FIELD_RADIUS * tgt.points.breadth,
            );
            outputs::transfer_rig(proto, tgt, params, &|q| field.apply(q), &morphed.positions)
        }
    };
    let ga_morph = ga_frame.iter().map(|p| back.apply(*p)).collect();
    let initial_morph = proto
        .operator
        .apply(&detected_only)
        .iter()
        .map(|p| back.apply(*p))
        .collect();
    let placed_prototype = proto
        .framed
        .positions
        .iter()
        .map(|p| back.apply(*p))
        .collect();
    let sim = crate::mesh::Similarity::fit_pairs(&det_centers, &det_targets)
        .unwrap_or(crate::mesh::Similarity::IDENTITY);
    let similarity_prototype = proto
        .framed
        .positions
        .iter()
        .map(|p| back.apply(sim.apply(*p)))
        .collect();
    let t_finish = t_finish.elapsed().as_secs_f64();
    Ok(FitResult {
        morphed,
        ga_morph,
        dense_steps,
        feature_points,
        feature_points_frame: y,
        initial_points_frame: initial,
        start,
        searched: reduced.free.clone(),
        initial_morph,
        placed_prototype,
        similarity_prototype,
        ga,
        polish: polished,
        kept_start,
        error_e,
        target_frame: tgt.frame,
        target_inside_out: tgt.inside_out,
        target_roughness: tgt.roughness,
        target_smoothed: tgt.smoothed,
        target_points: tgt.points,
        prototype_detected: {
            let back = proto.frame.to_frame.inverse();
            crate::detect::DETECTED
                .iter()
                .map(|&d| back.apply(proto.points.point(d)))
                .collect()
        },
        rig,
        reach,
        reach_retry,
        jaw,
        template,
        eyes,
        mirrored,
        ears,
        timings: vec![
            ("setup".into(), t_setup),
            ("reach".into(), t_reach),
            ("ga".into(), t_ga),
            ("polish".into(), t_polish),
            ("dense".into(), t_dense),
            ("dense_ears".into(), t_ears),
            ("finish".into(), t_finish),
        ],
        evaluator,
    })
}

/// What the GA and the polish after it found, the paper's E before and after, their
/// times, and the evaluator they ran on.
struct Search {
    ga: GaResult,
    polished: PolishResult,
    /// Whether the start beat what the GA and the polish found (and is the answer).
    kept_start: bool,
    error_e: (f64, f64),
    t_ga: f64,
    t_polish: f64,
    evaluator: String,
}

/// The GA, then the polish, over the free points of `reduced` from `free_initial`.
fn search_points(
    proto: &PreparedPrototype,
    tgt: &PreparedTarget,
    params: &FitParams,
    backend: &Backend,
    reduced: &Arc<crate::rbf::ReducedMorph>,
    free_initial: &[DVec3],
    on_generation: &mut dyn FnMut(&GenerationStats),
) -> Result<Search, FitError> {
    let t1 = Instant::now();
    let samples = tgt.setup.grid.len() as f64;
    let searched = reduced.free.len().max(1) as f64;
    let mut evaluator: Box<dyn Evaluator> = Box::new(crate::eval::Anchored {
        inner: backend.evaluator(
            reduced.clone(),
            proto.triangles.clone(),
            tgt.setup.clone(),
            params.ga.generations,
        )?,
        anchor: free_initial.to_vec(),
        weight: params.anchor * params.anchor * samples / searched,
    });
    let project = |p: DVec3| tgt.range.project(p);
    let problem = GaProblem {
        initial: free_initial.to_vec(),
        cube_side: params.ga.cube * tgt.points.breadth,
        project: &project,
    };
    let ga = run_ga(&problem, &params.ga, evaluator.as_mut(), on_generation)?;
    let t_ga = t1.elapsed().as_secs_f64();
    let t_polish = Instant::now();
    let quantum = Codec {
        centers: Vec::new(),
        side: problem.cube_side,
        bits: params.ga.bits,
    }
    .quantum();
    let mut polished = polish(
        &problem,
        &PolishParams {
            rounds: params.polish,
            step: problem.cube_side / 16.0,
            min_step: 0.5 * quantum,
            cube_side: problem.cube_side,
            project: params.ga.projection != Projection::None,
            time_limit: params.ga.time_limit.map(|t| (t - t_ga).max(0.0)),
        },
        ga.best.clone(),
        ga.best_error,
        evaluator.as_mut(),
    )?;
    let t_polish = t_polish.elapsed().as_secs_f64();
    // The paper's E alone (the GA's objective adds the anchor), of the start and the end.
    let mut pure = CpuEvaluator::new(reduced.clone(), proto.triangles.clone(), tgt.setup.clone())
        .evaluate(&[free_initial.to_vec(), polished.best.clone()])?;
    // Where the GA projects its candidates onto the range image, it moves points that
    // lie on the surface where a ray from the axis meets it twice (under the nose and
    // the chin): from a start already on the surface (the dense stage's) such a search
    // can end worse than it began. Then the start is the answer. Its objective is its E
    // (the anchor is zero there).
    let kept_start = pure[0] <= polished.best_error;
    if kept_start {
        polished.best = free_initial.to_vec();
        polished.best_error = pure[0];
        pure[1] = pure[0];
    }
    Ok(Search {
        ga,
        polished,
        kept_start,
        error_e: (pure[0], pure[1]),
        t_ga,
        t_polish,
        evaluator: evaluator.describe(),
    })
}
