//! Triangle meshes: the data type, OBJ input and output, topology, ray casting and the
//! head frame every face is brought into (DESIGN §3 "Frame", §5).

mod axes;
mod error;
mod frame;
mod mend;
mod nearest;
mod obj;
mod obj_layout;
mod pieces;
mod raycast;
mod scans;
mod smoothing;
mod topology;
mod trimesh;
mod upright;

pub use axes::{
    AxesCandidates, AxesEvidence, AxesTrial, FoundAxes, axes_candidates, detect_axes, every_way,
    every_way_up, resolve_axes,
};
pub use error::MeshError;
pub use frame::{
    Axis, AxisConvention, HeadFrame, REFERENCE_HEIGHT, Similarity, rotation_from_vector,
};
pub use mend::{Mended, mend};
pub use nearest::PointIndex;
pub use obj::{
    LoadOptions, LoadReport, load_obj, load_obj_with_layout, parse_obj, write_obj, write_obj_to,
};
pub use obj_layout::{ObjLayout, TexturedCorners, write_prototype_obj};
pub use pieces::{STRAY_PIECE_SHARE, StrayPieces, without_stray_pieces};
pub use raycast::{RayHit, cast_ray};
pub use scans::{MeshFormat, load_mesh, parse_mesh};
pub use smoothing::{ROUGH_ABOVE, SMOOTHING_ROUNDS, roughness, taubin_smoothed};
pub use topology::{MeshTopology, NO_TRIANGLE};
pub use trimesh::{Aabb, MAX_COORDINATE, TriMesh};
#[cfg(test)]
pub(crate) use trimesh::{ellipse, grid_mesh};
pub use upright::{UPRIGHT_ABOVE_DEG, UprightTurn, upright_turn};
