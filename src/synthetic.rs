//! Synthetic targets with known ground truth, for the demo and the tests (DESIGN §6):
//! the built-in head remeshed on another grid (another topology and resolution) and
//! warped by a known smooth deformation, so where each prototype vertex belongs on the
//! target is known exactly: at the warped position of its own position.

use glam::DVec3;

use crate::mesh::{Similarity, TriMesh};
use crate::rig::prototype::{BuiltinHead, GridParams};

/// A known smooth deformation of a head (centimetres, head frame): wider and slightly
/// shorter, a fuller lower face and a longer nose, the way two people differ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Warp {
    pub width: f64,
    pub height: f64,
    pub depth: f64,
    /// Forward bulge of the lower face (cm at its peak).
    pub jaw: f64,
    /// Forward growth of the nose (cm at the tip).
    pub nose: f64,
}

impl Default for Warp {
    fn default() -> Self {
        Warp {
            width: 1.07,
            height: 0.96,
            depth: 1.03,
            jaw: 0.5,
            nose: 0.35,
        }
    }
}

impl Warp {
    pub fn apply(&self, p: DVec3) -> DVec3 {
        let lower = (-((p.y + 8.0) / 3.5).powi(2)).exp() * (p.z / 9.0).clamp(0.0, 1.0);
        let nose = (-((p.y + 2.5) / 2.0).powi(2) - (p.x / 1.6).powi(2)).exp()
            * ((p.z - 8.0) / 3.0).clamp(0.0, 1.0);
        DVec3::new(
            p.x * self.width * (1.0 + 0.04 * lower),
            p.y * self.height,
            p.z * self.depth + self.jaw * lower + self.nose * nose,
        )
    }
}

/// A synthetic target and the ground truth of the built-in prototype on it.
#[derive(Debug, Clone)]
pub struct SyntheticTarget {
    /// The target mesh in its own coordinates (after `placement`).
    pub mesh: TriMesh,
    /// For each built-in prototype vertex, where it belongs on the target (same
    /// coordinates as `mesh`).
    pub ground_truth: Vec<DVec3>,
}

/// The built-in head remeshed on a coarser, differently warped grid, deformed by `warp`
/// and placed by `placement` (identity for the frame itself).
pub fn synthetic_target(
    prototype: &TriMesh,
    warp: &Warp,
    placement: &Similarity,
) -> SyntheticTarget {
    let grid = GridParams {
        columns: 64,
        head_rows: 36,
        neck_rows: 5,
        front_density: 0.45,
        ..GridParams::default()
    };
    let remeshed = BuiltinHead::build(&grid).mesh;
    let mesh = TriMesh::new(
        remeshed
            .positions
            .iter()
            .map(|p| placement.apply(warp.apply(*p)))
            .collect(),
        remeshed.triangles,
    );
    let ground_truth = prototype
        .positions
        .iter()
        .map(|p| placement.apply(warp.apply(*p)))
        .collect();
    SyntheticTarget { mesh, ground_truth }
}
