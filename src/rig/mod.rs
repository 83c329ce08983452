//! The prototype rig (DESIGN §5): a mesh plus a JSON sidecar with feature points,
//! regions, tags, muscles and expressions; rigging a mesh from its 68 landmarks by
//! rule; and the built-in prototype head.

mod error;
mod format;
pub mod landmarks;
mod muscle_rules;
pub mod prototype;
mod rules;

pub use error::RigError;
pub use format::{
    Detector, Expression, FeaturePoint, Muscle, Pivot, Prototype, RIG_FORMAT, RIG_VERSION, Region,
    Rig, Tag, TagKind,
};
pub use landmarks::{IBUG_MIRROR, read_landmarks_csv};
pub use rules::{EYES, RigOptions, detector_name, remeasure_blinks, rig_from_landmarks};
