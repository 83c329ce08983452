//! The built-in prototype head, made entirely by this crate's code: an adult mannequin
//! head of about 5.4k triangles, closed except for the neck opening and a slit between
//! the lips, exactly mirror-symmetric, with its 68 iBUG landmarks known by
//! construction. It is the default prototype everywhere; [`builtin_prototype`] rigs it
//! through the same rules a user's own prototype goes through.

mod build;
mod mesher;
mod shape;

pub use build::{BuiltinHead, builtin_head};
pub use mesher::{GridParams, Node, angles_of, cast_to_surface, direction};
pub use shape::head_sdf;

use super::{Prototype, RigOptions, rig_from_landmarks};

/// The built-in head rigged from its landmarks by [`rig_from_landmarks`] with default
/// options; the mesh is referred to as `prototype.obj`.
pub fn builtin_prototype() -> Prototype {
    let head = builtin_head();
    let rig = rig_from_landmarks(
        &head.mesh,
        &head.landmarks,
        &RigOptions::default(),
        "prototype.obj",
    )
    .expect("the built-in head rigs by construction");
    Prototype {
        mesh: head.mesh.clone(),
        rig,
        layout: None,
    }
}
