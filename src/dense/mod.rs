//! The dense stage after the GA (DESIGN §2): optimal-step non-rigid ICP (Amberg,
//! Romdhani and Vetter 2007) of the prototype, as overlaid and undistorted, onto the
//! target, optionally pulled towards landmarks (the GA's feature points). The paper's
//! sparse points cannot carry every vertex's correspondence; this stage moves every
//! vertex onto the target while a stiffness term, loosened step by step, keeps
//! neighbouring transforms alike.

mod anderson;
mod ears;
mod field;
mod matching;
mod nicp;
mod rims;
mod system;
mod unreached;

pub use ears::{EAR_MAX_COST, EAR_PATCH_RADIUS, EarPose, EarReport, place_ear};
pub use field::DisplacementField;
pub use matching::{Match, SurfaceMatcher, barycentric};
pub use nicp::{
    DenseError, DenseParams, DenseResult, ReachPulls, SmoothTarget, StepStats, out_of_reach_pull,
    register_nicp,
};
pub use rims::{RimLoop, longest_chord};
pub use system::{Pull, SolveState, StiffnessSystem};
pub use unreached::UNREACHED_TOLERANCE;
