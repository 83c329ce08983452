//! The raw command-line flags, as clap sees them.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::dense::{DenseParams, ReachPulls, SmoothTarget};
use crate::fit::FitParams;
use crate::ga::GaParams;
use crate::rbf::RbfOptions;
use crate::sampling::SamplingParams;

/// The RBF morph's variants, as a flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RbfVariant {
    Positions,
    Displacement,
    Affine,
    AffineDisplacement,
}

impl RbfVariant {
    pub fn of(o: &RbfOptions) -> RbfVariant {
        match (o.affine, o.displacement) {
            (false, false) => RbfVariant::Positions,
            (false, true) => RbfVariant::Displacement,
            (true, false) => RbfVariant::Affine,
            (true, true) => RbfVariant::AffineDisplacement,
        }
    }

    /// (affine, displacement).
    pub fn flags(self) -> (bool, bool) {
        match self {
            RbfVariant::Positions => (false, false),
            RbfVariant::Displacement => (false, true),
            RbfVariant::Affine => (true, false),
            RbfVariant::AffineDisplacement => (true, true),
        }
    }
}

/// Fits a rigged prototype head onto any target head automatically, so facial
/// animation made for the prototype works on the target (Bui et al., "Automatic face
/// morphing for transferring facial animation").
#[derive(Debug, Parser)]
#[command(name = "facemorph", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print a mesh's vertices, triangles, boundary loops, bounding box and the head
    /// frame it would be fitted in.
    Inspect(InspectArgs),
    /// Write the built-in prototype head (OBJ + rig) into a folder.
    Prototype(PrototypeArgs),
    /// Make a rig for a prototype mesh from its 68 iBUG landmarks.
    Rig(RigArgs),
    /// Fit the prototype onto a target head: lay it over the target, register it
    /// densely (non-rigid ICP), refine the feature points with the GA, carry the rig
    /// over, and write morphed.obj, feature_points.json, rig.json, report.json and
    /// convergence.csv.
    Fit(FitArgs),
    /// Fit the built-in prototype onto a built-in synthetic target (the prototype
    /// remeshed and warped by a known deformation) and print how close it got.
    Demo(DemoArgs),
    /// Score a morphed face against ground truth: correspondence error (face and
    /// whole head, mean and 95th percentile, per rig region, and of a partial target
    /// the part it covers and the rest), landmark error and surface distance.
    Score(ScoreArgs),
    /// Report the GPU adapter and check a GPU kernel against the CPU.
    Gpu,
    /// Pose a rigged face: apply an expression (one of the rig's, or a JSON file of
    /// muscle and tag contractions) and write the mesh; or write the face with every
    /// expression as a glTF morph target (--gltf); or play a clip of keyframes made for
    /// the prototype (--clip) into the glTF as an animation or as one OBJ a frame.
    Animate(AnimateArgs),
    /// Draw meshes to one PNG on the GPU (lavapipe works): each in front, three-quarter
    /// and side views, side by side, flat or smooth shaded, a rig's feature points as
    /// red dots.
    Render(RenderArgs),
    /// Fit many targets with one prototype: one output folder per target, resumable
    /// (finished targets are skipped; each folder appears whole or not at all), a bad
    /// target recorded and the rest fitted, `--shard I/N` for N machines or an array
    /// job, and a summary as JSON lines.
    Batch(BatchArgs),
    /// Study the GA on one target: every combination of population sizes, seeds,
    /// projection modes and any GA option given as a list (`--vary`) at an equal
    /// budget (generations, evaluations or wall time);
    /// writes runs.csv and plots (convergence per run, final E against population).
    Sweep(SweepArgs),
    /// Measure evaluation speed: candidates per second for several population sizes
    /// on the CPU and GPU evaluators in one run, each GPU evaluation split into its
    /// stages, against each kernel's floor at the device's measured FMA rate; and the
    /// share of a GA generation spent outside GPU work. Medians over --repeats.
    Bench(BenchArgs),
}

#[derive(Debug, Args)]
pub struct BatchArgs {
    /// Prototype rig; the built-in head when omitted.
    #[arg(long)]
    pub prototype: Option<PathBuf>,
    /// A folder of OBJ, PLY and STL files, or a manifest: CSV with a header (`target`, and any of
    /// `name`, `up`, `front`, `seed`, `correspondence`) or JSON lines (one object with
    /// those keys per line). Relative paths are relative to the manifest.
    #[arg(long)]
    pub targets: PathBuf,
    /// Output folder: DIR/NAME/ per target and DIR/summary.jsonl (or
    /// summary-I-of-N.jsonl with --shard).
    #[arg(long)]
    pub out: PathBuf,
    /// Fit each target with its stray pieces (see `fit --keep-stray-pieces`).
    #[arg(long)]
    pub keep_stray_pieces: bool,
    /// Take share I of N (0 <= I < N): every N-th target from the I-th, in manifest
    /// order. With Slurm: --shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT.
    #[arg(long)]
    pub shard: Option<String>,
    /// Prepare each target (read, frame, align, detect, sample) on a second thread
    /// while the one before it is fitted, on the core a fit leaves idle; `auto` (the
    /// default) does so where targets are fitted one at a time (`--jobs 1`): on two
    /// cores 1.27-1.29 s a target against 1.37-1.40 (benches/ict_batch.sh).
    #[arg(long, value_enum, default_value = "auto")]
    pub prefetch: Prefetch,
    /// Targets fitted at once [default: the machine's cores, at most the targets left].
    /// A fit's solves run on one core, so one at a time leaves the others idle: on two
    /// cores, 2 at a time took the 8 ICT targets from 1.37-1.40 to 0.95-1.02 s each
    /// (benches/ict_batch.sh), the same fits. Their summary lines come in the order
    /// they finish; each job holds its target in memory, so lower it for very large
    /// scans on a small machine.
    #[arg(long, value_parser = at_least_one)]
    pub jobs: Option<std::num::NonZeroUsize>,
    /// Axes of targets whose manifest entry does not say.
    #[command(flatten)]
    pub frame: FrameArgs,
    #[command(flatten)]
    pub search: SearchArgs,
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Prototype rig; the built-in head when omitted.
    #[arg(long)]
    pub prototype: Option<PathBuf>,
    /// The target head (OBJ, PLY or STL); the demo's synthetic target when omitted.
    #[arg(long)]
    pub target: Option<PathBuf>,
    /// Ground truth for --target as an ICT-style correspondence CSV: runs.csv then has
    /// each run's face correspondence error.
    #[arg(long)]
    pub correspondence: Option<PathBuf>,
    /// Population sizes, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "16,64,256")]
    pub populations: Vec<usize>,
    /// Seeds, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub seeds: Vec<u64>,
    /// Equal budget of evaluations: each run gets evaluations / population generations.
    /// Without it the budget is --time-limit seconds per run if given, else
    /// --generations; runs never stop on stagnation (unless `--vary stagnation=...`).
    /// The projection modes are
    /// --projection as a comma-separated list (default: replace,evaluate).
    #[arg(long, conflicts_with = "time_limit")]
    pub evaluations: Option<usize>,
    /// Also vary a GA option over a list, e.g. `--vary bits=6,8,10 --vary
    /// selection=roulette,tournament` (repeat for more): every combination runs.
    /// Options: bits, cube, selection, crossover-points, crossover-rate, mutation-min,
    /// mutation-max, mutation-step, flips, elitism, stagnation, anchor, polish. A sweep
    /// runs the GA alone (polish 0 unless `--vary polish=...` says otherwise; no dense
    /// stage).
    #[arg(long, value_name = "OPTION=V1,V2,...")]
    pub vary: Vec<String>,
    /// Output folder: runs.csv, convergence.png, final_e.png.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub frame: FrameArgs,
    #[command(flatten)]
    pub search: SearchArgs,
}

/// Whether `batch` prepares the next target while fitting the current one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Prefetch {
    Auto,
    On,
    Off,
}

/// A named set of search options.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Preset {
    /// The paper's method as published.
    Paper,
}

/// A view `render` draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RenderView {
    Front,
    ThreeQuarter,
    Side,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The meshes (OBJ, PLY or STL), drawn left to right, each in every view.
    #[arg(required = true)]
    pub meshes: Vec<PathBuf>,
    /// The PNG to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Views, comma-separated, left to right.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "front,three-quarter,side"
    )]
    pub views: Vec<RenderView>,
    #[arg(long, value_enum, default_value_t = crate::render::Shading::Smooth)]
    pub shading: crate::render::Shading,
    /// Width and height of each view, pixels.
    #[arg(long, default_value_t = 512)]
    pub size: u32,
    /// A rig for the meshes (same vertex count): its feature points are drawn as dots.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    #[command(flatten)]
    pub frame: FrameArgs,
}

/// What a `.glb` holds beyond the face and its expressions.
#[derive(Debug, Clone, Args)]
pub struct GltfArgs {
    /// In the `.glb`, also one morph target per muscle and tag at full contraction.
    #[arg(long)]
    pub gltf_muscles: bool,
    /// The length of one mesh unit for the `.glb` (glTF is in metres): m, cm, mm, in,
    /// a number of metres, or auto (guessed from the head's height and recorded in the
    /// file).
    #[arg(long, default_value = "auto")]
    pub gltf_units: crate::export::Units,
}

#[derive(Debug, Args)]
#[command(group = clap::ArgGroup::new("clip_output").args(["gltf", "frames"]).multiple(true))]
pub struct AnimateArgs {
    /// The rig (JSON sidecar naming its mesh): a prototype's, or the `rig.json` that
    /// `fit` writes beside `morphed.obj`.
    #[arg(long)]
    pub rig: std::path::PathBuf,
    /// An expression of the rig (happiness, sadness, surprise, fear, anger, disgust, blink for
    /// rigs made from landmarks), or a JSON file
    /// `{"name": "...", "contractions": {"zygomatic_major_left": 0.8, "jaw": 0.3}}`
    /// (muscle or tag name -> contraction in 0..1). Needed unless --gltf or --clip is
    /// given.
    #[arg(long, required_unless_present_any = ["gltf", "clip"], requires = "out")]
    pub expression: Option<String>,
    /// Scales every contraction, 0..1.
    #[arg(long, default_value_t = 1.0)]
    pub intensity: f64,
    /// The posed mesh (OBJ, the rig's vertex order).
    #[arg(long, requires = "expression")]
    pub out: Option<std::path::PathBuf>,
    /// Write the rig's face as glTF 2.0 (`.glb`) with every expression as a named morph
    /// target, instead of (or beside) one posed OBJ; with --clip, the clip too, as an
    /// animation of the targets' weights.
    #[arg(long)]
    pub gltf: Option<std::path::PathBuf>,
    /// An animation clip, CSV: a header `time,<name>,<name>,...` naming the rig's
    /// expressions (weights), muscles or tags (contractions), then one keyframe a line
    /// (seconds, then each column's value in 0..1). A clip made for the prototype plays on
    /// every face fitted from it. Written into --gltf (a viewer blends linearly: exact for
    /// the muscles, a chord for the jaw's and eyelids' turns) and/or --frames.
    #[arg(long, requires = "clip_output")]
    pub clip: Option<std::path::PathBuf>,
    /// With --clip: a folder for one posed OBJ per keyframe (`frame_0000.obj`, ...),
    /// each posed exactly.
    #[arg(long, requires = "clip")]
    pub frames: Option<std::path::PathBuf>,
    /// With --frames: one OBJ every 1/FPS seconds from 0 to the clip's last key instead
    /// of one per key, the columns interpolated linearly between keys (as a glTF viewer
    /// does) and each frame posed exactly.
    #[arg(long, requires = "frames")]
    pub fps: Option<f64>,
    #[command(flatten)]
    pub gltf_options: GltfArgs,
}

/// A count of 1 or more, refused in words a user can act on.
fn at_least_one(s: &str) -> Result<std::num::NonZeroUsize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) => std::num::NonZeroUsize::new(n)
            .ok_or_else(|| "it must be at least 1 (leave it out to use every core)".into()),
        Err(_) => Err(format!("'{s}' is not a whole number of 1 or more")),
    }
}

/// Which evaluators `bench` measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BenchBackends {
    Both,
    Cpu,
    Gpu,
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Prototype rig; the built-in head when omitted.
    #[arg(long)]
    pub prototype: Option<PathBuf>,
    /// Target head (OBJ, PLY or STL); the demo's synthetic target when omitted.
    #[arg(long)]
    pub target: Option<PathBuf>,
    #[command(flatten)]
    pub frame: FrameArgs,
    /// Population sizes, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "16,64,256,1024,4096,16384"
    )]
    pub populations: Vec<usize>,
    /// Timed evaluations per size (after one warm-up); the median is reported.
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Seed of the random populations.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, value_enum, default_value_t = BenchBackends::Both)]
    pub backend: BenchBackends,
    /// GPU variants to measure, comma-separated (the first also runs the GA).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "separate,fused"
    )]
    pub variants: Vec<crate::gpu::GpuVariant>,
    /// Population of the GA run whose time outside GPU work is reported (0: skip).
    #[arg(long, default_value_t = 1024)]
    pub ga_population: usize,
    /// Generations of that GA run.
    #[arg(long, default_value_t = 10)]
    pub ga_generations: usize,
    /// Also write the full report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct ScoreArgs {
    /// The morphed face (OBJ in the prototype's vertex order), e.g. DIR/morphed.obj.
    #[arg(long)]
    pub morphed: PathBuf,
    /// The target it was fitted to (for the surface distance, and with
    /// --correspondence for the ground truth).
    #[arg(long)]
    pub target: PathBuf,
    /// Ground truth as an OBJ in the prototype's vertex order (where each vertex belongs).
    #[arg(long, conflicts_with = "correspondence")]
    pub ground_truth: Option<PathBuf>,
    /// Ground truth as a correspondence CSV (ICT FaceKit style: prototype_vertex,
    /// head_triangle, b0, b1, b2) over the triangles of --truth-mesh.
    #[arg(long)]
    pub correspondence: Option<PathBuf>,
    /// The mesh whose triangles --correspondence indexes, in the target's coordinates
    /// (the target before it was remeshed, holed or cut). --target when omitted.
    #[arg(long, requires = "correspondence")]
    pub truth_mesh: Option<PathBuf>,
    /// Also score the face part of the truth mesh: the prototype vertices whose
    /// correspondence triangle has all three corners below this vertex index (ICT
    /// FaceKit: 9409, its face area; wider than the rig's `face` region).
    #[arg(long, requires = "correspondence", value_name = "N")]
    pub face_part_vertices: Option<u32>,
    /// The prototype's rig: its `face` region and landmarks select what is scored.
    /// The built-in head when omitted.
    #[arg(long)]
    pub prototype: Option<PathBuf>,
    /// Multiply distances by this to get millimetres (10 for centimetres).
    #[arg(long, default_value_t = 10.0)]
    pub mm_per_unit: f64,
    /// Keep the target's stray pieces (specks of debris apart from the head) in the
    /// surface and reach figures; by default they are left out, as `fit` leaves them.
    #[arg(long)]
    pub keep_stray_pieces: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// Options of the search, shared by `fit` and `demo`.
#[derive(Debug, Clone, Args)]
pub struct SearchArgs {
    /// Candidates per generation.
    #[arg(long, default_value_t = GaParams::default().population)]
    pub population: usize,
    /// Most generations [default: 10 from the dense stage's points (the default
    /// start), 50 from `--start overlay|detected` or with `--dense none`].
    #[arg(long)]
    pub generations: Option<usize>,
    /// Stop after this many generations without improvement.
    #[arg(long, default_value_t = GaParams::default().stagnation)]
    pub stagnation: usize,
    /// Stop after this many seconds of search.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Bits per coordinate of a feature point (the paper finds 5–10 best).
    #[arg(long, default_value_t = GaParams::default().bits)]
    pub bits: usize,
    /// Side of the search cube around each initial point, in skull breadths.
    #[arg(long, default_value_t = GaParams::default().cube)]
    pub cube: f64,
    /// Parent selection.
    #[arg(long, value_enum, default_value_t = GaParams::default().selection)]
    pub selection: crate::ga::Selection,
    /// Projection onto the target: replace solutions by their projections (fast, gets
    /// stuck), use them only to evaluate (slower, better), or none [default: none from
    /// the dense stage's points, which lie on the target already; evaluate otherwise].
    /// `sweep` takes a comma-separated list and runs every mode (default: both).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub projection: Vec<crate::ga::Projection>,
    /// Sampling planes over the front of the head.
    #[arg(long, default_value_t = SamplingParams::default().planes)]
    pub planes: usize,
    /// The planes span ±this many degrees from the face's midline (90: the front half,
    /// as in the paper; 180: all round the head).
    #[arg(long, default_value_t = SamplingParams::default().alpha_max_deg)]
    pub alpha_max: f64,
    /// Sample heights per plane.
    #[arg(long, default_value_t = SamplingParams::default().heights)]
    pub heights: usize,
    /// After the GA, move morphed vertices onto the target where it has surface.
    #[arg(long, value_enum, default_value_t = FitParams::default().refine)]
    pub refine: crate::fit::Refine,
    /// Ridge weight of the RBF morph (relative to the mean squared basis value).
    #[arg(long, default_value_t = FitParams::default().rbf.lambda)]
    pub lambda: f64,
    /// RBF variant: the paper's (positions), displacements from the prototype (the
    /// default: measured best), or either with an affine term.
    #[arg(long, value_enum, default_value_t = RbfVariant::of(&FitParams::default().rbf))]
    pub rbf: RbfVariant,
    /// Pull of each searched point towards its initial guess (0 = the paper's E alone):
    /// moving every point by d costs as much as a gap of ANCHOR·d on every sample
    /// [default: 2 from the dense stage's points, 0.5 otherwise].
    #[arg(long)]
    pub anchor: Option<f64>,
    /// Where the GA starts the points: where the dense stage put them (dense; what
    /// auto picks when the dense stage runs without --landmark-weight), the prototype's
    /// own points on the target it is laid over (overlay), or the paper's RBF from the
    /// detected pairs (detected); auto otherwise takes whichever of the last two has
    /// the lower E.
    #[arg(long, value_enum, default_value_t = FitParams::default().start)]
    pub start: crate::fit::Start,
    /// The dense stage after the GA: optimal-step non-rigid ICP of the prototype as
    /// overlaid onto the target (nicp; the GA's points as landmarks with
    /// --landmark-weight), or
    /// the GA's RBF morph as it is (none: the paper's result, also written as
    /// ga_morph.obj beside every fit).
    #[arg(long, value_enum, default_value_t = FitParams::default().dense)]
    pub dense: crate::fit::Dense,
    /// Dense stage: stiffness of its first step (coordinates in skull breadths); the
    /// steps are spaced geometrically down to --stiffness-end.
    #[arg(long, default_value_t = DenseParams::default().stiffness_start)]
    pub stiffness_start: f64,
    /// Dense stage: stiffness of its last step.
    #[arg(long, default_value_t = DenseParams::default().stiffness_end)]
    pub stiffness_end: f64,
    /// Dense stage: number of stiffness steps.
    #[arg(long, default_value_t = DenseParams::default().steps)]
    pub dense_steps: usize,
    /// Dense stage: weight of the GA's points as landmarks at the first step (it falls
    /// with the stiffness; 0 = no landmarks).
    #[arg(long, default_value_t = DenseParams::default().landmark_weight)]
    pub landmark_weight: f64,
    /// Dense stage: matches farther than this (skull breadths) are not trusted at the
    /// first step; the limit shrinks geometrically to --match-distance-end.
    #[arg(long, default_value_t = DenseParams::default().max_distance)]
    pub match_distance: f64,
    /// Dense stage: the match limit at the last step (skull breadths).
    #[arg(long, default_value_t = DenseParams::default().max_distance_end)]
    pub match_distance_end: f64,
    /// Dense stage: weight of the backward matches (each target vertex pulling the
    /// nearest prototype vertex), relative to the forward ones; 0 = forward only.
    #[arg(long, default_value_t = DenseParams::default().backward_weight)]
    pub backward_weight: f64,
    /// Dense stage: match the prototype's rims (mouth, eyes; not the neck) to the
    /// target's nearest rim that runs out the same way (`--rims false`: to its surface,
    /// like every other vertex).
    #[arg(long, default_value_t = DenseParams::default().rims, action = clap::ArgAction::Set)]
    pub rims: bool,
    /// Dense stage: with --rims, pin the two corners of each of the prototype's rims
    /// (mouth, eyes) to the corners of the target's rim and lay the lips' slit along the
    /// target's, so that a stretched mouth (a smile) is followed out to its corners; a
    /// target rim that a scan's hole has joined is left to the nearest-rim matches
    /// (`false`: every rim vertex to the nearest rim point, as for scans with holes at
    /// the mouth or the eyes).
    #[arg(long, default_value_t = DenseParams::default().rim_corners, action = clap::ArgAction::Set)]
    pub rim_corners: bool,
    /// Dense stage: most iterations (match, solve) per stiffness step.
    #[arg(long, default_value_t = DenseParams::default().iterations)]
    pub dense_iterations: usize,
    /// Dense stage: share of each surface match's pull that is point-to-plane (free to
    /// slide along the target), the rest point-to-point; 0 = point-to-point only.
    #[arg(long, default_value_t = DenseParams::default().plane_share)]
    pub plane_share: f64,
    /// Dense stage: matches whose normals differ by more than this (degrees) are not
    /// trusted.
    #[arg(long, default_value_t = DenseParams::default().max_angle_deg)]
    pub match_angle: f64,
    /// Dense stage: weight of the translation part in the stiffness (Amberg's γ): how
    /// much neighbouring vertices' translations may differ against their linear parts
    /// (coordinates in skull breadths).
    #[arg(long, default_value_t = DenseParams::default().gamma)]
    pub translation_weight: f64,
    /// Dense stage: weight of the shape prior, which keeps each matched vertex's local
    /// shape near the prototype's as overlaid where the surface says nothing about
    /// sliding (a neck, a scalp); 0 = Amberg's method as published.
    #[arg(long, default_value_t = DenseParams::default().shape_weight)]
    pub shape_weight: f64,
    /// Dense stage: the shape prior fades in over this distance (skull breadths, along
    /// the prototype's edges) from the vertices without a trusted match, so the fit
    /// carries on into the parts a partial scan lacks.
    #[arg(long, default_value_t = DenseParams::default().shape_fade)]
    pub shape_fade: f64,
    /// Dense stage: weight of the pulls from the parts of the target the prototype does
    /// not reach (farther than 2% of a skull breadth from it, as a protruding ear of a
    /// head much wider than the prototype), at the first step, falling with the
    /// stiffness; 0 = off.
    #[arg(long, default_value_t = DenseParams::default().reach_weight)]
    pub reach_weight: f64,
    /// Dense stage: scale of the Welsch weights on the surface matches at the first
    /// step (skull breadths): a match d away pulls with weight exp(−d²/2ν²), so the
    /// stiff steps follow what most of the prototype agrees on, not a part far off;
    /// 0 = every trusted match pulls fully.
    #[arg(long, default_value_t = DenseParams::default().robust_scale)]
    pub robust_scale: f64,
    /// Dense stage: the Welsch scale at the last step (the steps between spaced
    /// geometrically).
    #[arg(long, default_value_t = DenseParams::default().robust_scale_end)]
    pub robust_scale_end: f64,
    /// Dense stage: Anderson acceleration of each step's iteration, the number of past
    /// solves combined (0 = off: each solve's answer as it is). Fewer iterations to the
    /// same fit
    #[arg(long, default_value_t = DenseParams::default().anderson)]
    pub anderson: usize,
    /// Dense stage: whether it registers again from the prototype with its jaw open where
    /// the first registration finds the target's lips apart (an open mouth); auto: where
    /// they are apart by over a tenth of the mouth's width more than the prototype's
    #[arg(long, value_enum, default_value_t = crate::fit::OpenJaw::default())]
    pub open_jaw: crate::fit::OpenJaw,
    /// Dense stage: whether, where the closed template's registration stretches the lips
    /// and chin far more than an identity's does, or the target's mouth has its corners
    /// raised, it registers again from the prototype smiling and with its jaw open, and
    /// keeps the one that stretches them least (a smile, an open mouth the scan has filled);
    /// smile: always from the prototype smiling, for a smile the measures miss
    #[arg(long, value_enum, default_value_t = crate::fit::PoseTemplate::default())]
    pub pose_template: crate::fit::PoseTemplate,
    /// Dense stage: whether, where the registration and the target lie apart around an
    /// eye (as where the target's eyes are shut and the prototype's open), it registers
    /// again from the prototype with that eye shut by its rig's blink, keeping the eye
    /// shut where that brings the two together; auto: where the gap is over 0.02 of the
    /// eye's width, the blink at 0.5
    #[arg(long, value_enum, default_value_t = crate::fit::EyesShut::default())]
    pub eyes_shut: crate::fit::EyesShut,
    /// Dense stage: whether what a scan lacks on one side is taken from the mirror image
    /// of the other side's fit (a scan taken from one side); auto: where over 150
    /// vertices lie far from the scan and their mirror partners on it
    #[arg(long, value_enum, default_value_t = crate::fit::MirrorMissing::default())]
    pub mirror_missing: crate::fit::MirrorMissing,
    /// Dense stage: when the reach pulls are used
    #[arg(long, value_enum, default_value_t = DenseParams::default().reach_pulls)]
    pub reach_pulls: ReachPulls,
    /// Dense stage: when it matches the prototype to the target smoothed (a few rounds
    /// of Taubin smoothing, the rims kept), so that the fit does not follow a scan's
    /// speckle; auto: where the target is rough for its shape (`facemorph inspect`
    /// prints its roughness; above 8)
    #[arg(long, value_enum, default_value_t = DenseParams::default().smooth_target)]
    pub smooth_target: SmoothTarget,
    /// Dense stage: weight of the pulls towards where each ear was found (a rigid fit
    /// of the prototype's patch around its `ear_left` / `ear_right` point, started
    /// from offsets up to 18 mm each way, so that an ear far from where the overlay
    /// left it is not flattened beside the target's), at the first step, falling with
    /// the stiffness; report.json's `ears` says what was found; 0 = off
    #[arg(long, default_value_t = DenseParams::default().ear_weight)]
    pub ear_weight: f64,
    /// `paper`: the paper's method as published, overriding the options it fixes:
    /// RBF of positions (--rbf positions), no anchor (--anchor 0), no polish
    /// (--polish 0), start from the detected pairs (--start detected), roulette
    /// selection, no refinement, no dense stage (--dense none).
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// Rounds of compass search after the GA (0 = the GA's answer as it is): every
    /// searched point tried a step each way along each axis, the step halved when none
    /// helps. It lowers the objective by 0.4–11% on the ICT heads and removes the
    /// worst fits; the spread between seeds stays [default: 5 from the dense stage's
    /// points, 10 otherwise].
    #[arg(long)]
    pub polish: Option<usize>,
    /// Seed of every random choice; the report records it.
    #[arg(long, default_value_t = GaParams::default().seed)]
    pub seed: u64,
    /// What evaluates each generation: the GPU (WGSL compute shaders; any Vulkan,
    /// Metal or DX12 adapter, lavapipe included), the CPU (all cores), or auto: the
    /// GPU when an adapter opens, else the CPU with a note saying why.
    /// FACEMORPH_ADAPTER picks the adapter (cpu, or part of its name).
    #[arg(long, value_enum, default_value_t = crate::eval::BackendChoice::Auto)]
    pub backend: crate::eval::BackendChoice,
    /// Also write the morphed face with each of the rig's expressions, as
    /// `expressions/NAME.obj` in the output folder.
    #[arg(long)]
    pub expressions: bool,
    /// Also draw the figures into the output folder (needs a GPU adapter; lavapipe
    /// works): `points.png` (prototype with its feature points | target with the found
    /// ones), `views.png` (morphed | target, three views each), `expressions.png` (the
    /// morphed face and its expressions) and `convergence.png` (best and mean E).
    #[arg(long)]
    pub render: bool,
    /// Also write `morphed.glb` (glTF 2.0): the morphed face with normals and each
    /// expression as a named morph target, for Blender, Unity, Unreal or three.js.
    #[arg(long)]
    pub gltf: bool,
    #[command(flatten)]
    pub gltf_options: GltfArgs,
    /// GPU kernels: a morph kernel then the scatter, or the scatter morphing each
    /// triangle's corners itself (see `facemorph bench`).
    #[arg(long, value_enum, default_value_t = crate::gpu::GpuVariant::default())]
    pub gpu_variant: crate::gpu::GpuVariant,
}

#[derive(Debug, Args)]
pub struct FitArgs {
    /// The target head: OBJ, PLY (ASCII or binary) or STL (ASCII or binary), told apart
    /// by content.
    #[arg(long)]
    pub target: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Prototype rig (JSON sidecar naming its mesh); the built-in head when omitted.
    #[arg(long)]
    pub prototype: Option<PathBuf>,
    #[command(flatten)]
    pub frame: FrameArgs,
    /// Fit the target with its stray pieces: edge-connected pieces under 5% of the
    /// largest's area and over 2% of the box's diagonal from the larger ones (debris,
    /// floaters) are otherwise left out, and report.json says how many.
    #[arg(long)]
    pub keep_stray_pieces: bool,
    #[command(flatten)]
    pub search: SearchArgs,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder (the synthetic target is written there too, as target.obj).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub search: SearchArgs,
}

/// How a mesh's axes are oriented; the head frame is +Y up, +Z out of the face.
#[derive(Debug, Clone, Args)]
pub struct FrameArgs {
    /// The mesh's up axis (top of the head): +x, -x, +y, -y, +z or -z (Z-up scans: +z),
    /// or auto: found from the mesh's shape (its height, the neck's opening at the
    /// bottom), said in report.json; where the shape does not tell (a face scan, a head
    /// without its neck or open at the crown), fit and batch lay the prototype over the
    /// mesh each way and take the one it fits far better, else refuse and ask for the
    /// flags.
    #[arg(long, default_value = "auto", allow_hyphen_values = true)]
    pub up: String,
    /// The mesh's front axis (out of the face), perpendicular to --up, or auto (its
    /// left-right mirror symmetry, the nose's side).
    #[arg(long, default_value = "auto", allow_hyphen_values = true)]
    pub front: String,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The mesh (OBJ, PLY or STL; polygons are triangulated).
    pub mesh: PathBuf,
    #[command(flatten)]
    pub frame: FrameArgs,
    /// Keep vertices that repeat an earlier vertex's coordinates instead of welding them.
    #[arg(long)]
    pub no_weld: bool,
    /// Check it as a prototype is checked: refuse a triangle using a vertex twice, an edge
    /// of three or more triangles and a triangle wound against its neighbours, which a fit
    /// mends in a target (and says so).
    #[arg(long)]
    pub no_mend: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct PrototypeArgs {
    /// Folder to write `prototype.obj` and `prototype.rig.json` into (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// File name stem of the two files.
    #[arg(long, default_value = "prototype")]
    pub stem: String,
}

#[derive(Debug, Args)]
pub struct RigArgs {
    /// The prototype mesh (OBJ).
    #[arg(long)]
    pub mesh: PathBuf,
    /// CSV of the 68 iBUG landmarks: a header, a `landmark` column (0..67) and a vertex
    /// index column (0-based).
    #[arg(long)]
    pub landmarks: PathBuf,
    /// Name of the vertex index column in the landmark CSV.
    #[arg(long, default_value = "vertex")]
    pub vertex_column: String,
    #[command(flatten)]
    pub frame: FrameArgs,
    /// The rig file to write (JSON); it refers to the mesh by a path relative to itself.
    #[arg(long)]
    pub out: PathBuf,
}
