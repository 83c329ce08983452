//! Heads turned any way in their file. The axis cues ([`super::axes`]) take up and front
//! from the file's axes and allow a tilt of 20°; a scan can come in at any angle. So a
//! mesh is first turned upright by its own axes: its longest principal axis (a head and
//! neck is tallest along up: 1.6–1.9 times the next on the ICT heads, within 7° of up on
//! every held-out head but one cut above the neck, 21°) and, about it, the normal of the
//! plane it is most mirror-symmetric across (its width). Which end is up and which side
//! is the front are left to the cues, as for any file.

use glam::{DMat3, DVec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::TriMesh;
use super::axes::{Mirror, Samples};

/// A mesh whose own axes lie within this of the file's is left as it is: the cues
/// allow 20° of tilt, and the held-out heads, whose tilts reach 10°, have their own axes
/// within 9.5° of the file's (21.5° for a head cut above the neck, whose longest axis is
/// barely its height).
pub const UPRIGHT_ABOVE_DEG: f64 = 15.0;

/// Planes tried about the longest axis for the mirror plane (3° apart over a half turn;
/// the cues then search 20° about the one found, 5° apart).
const MIRROR_STEPS: usize = 60;

/// The turn that brings a mesh's own axes onto the file's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UprightTurn {
    /// Rows: the mesh's width, longest and third axes (so they become x, y and z).
    #[serde(with = "super::frame::mat3_rows")]
    pub rotation: DMat3,
    /// The largest angle between one of the mesh's axes and the nearest of the file's.
    pub off_axes_deg: f64,
}

/// The turn that stands `mesh` upright in its file's axes, or `None` where its own axes
/// are within [`UPRIGHT_ABOVE_DEG`] of them already (or it has no area).
pub fn upright_turn(mesh: &TriMesh) -> Option<UprightTurn> {
    let samples = Samples::new(mesh);
    if samples.area <= 0.0 {
        return None;
    }
    let longest = samples.extents().max_element();
    let up = longest_axis(&samples)?;
    let mirror = Mirror::new(&samples, mesh, longest);
    let (a, b) = up.any_orthonormal_pair();
    let width = (0..MIRROR_STEPS)
        .into_par_iter()
        .map(|k| {
            let t = std::f64::consts::PI * k as f64 / MIRROR_STEPS as f64;
            let n = t.cos() * a + t.sin() * b;
            (mirror.asymmetry(n), n)
        })
        .min_by(|x, y| x.0.total_cmp(&y.0))?
        .1;
    let third = width.cross(up);
    let off_axes_deg = [width, up, third]
        .iter()
        .map(|v| v.abs().max_element().clamp(0.0, 1.0).acos().to_degrees())
        .fold(0.0, f64::max);
    (off_axes_deg > UPRIGHT_ABOVE_DEG).then(|| UprightTurn {
        rotation: DMat3::from_cols(width, up, third).transpose(),
        off_axes_deg,
    })
}

/// The surface's principal axis of largest spread (area-weighted, about its centroid).
fn longest_axis(samples: &Samples) -> Option<DVec3> {
    let centre = (samples.points.iter().zip(&samples.weights))
        .map(|(p, w)| *p * *w)
        .sum::<DVec3>()
        / samples.area;
    let mut c = nalgebra::Matrix3::<f64>::zeros();
    for (p, w) in samples.points.iter().zip(&samples.weights) {
        let d = nalgebra::Vector3::new(p.x - centre.x, p.y - centre.y, p.z - centre.z);
        c += *w * d * d.transpose();
    }
    let eigen = nalgebra::SymmetricEigen::new(c);
    let k = eigen.eigenvalues.imax();
    let v = eigen.eigenvectors.column(k);
    let axis = DVec3::new(v[0], v[1], v[2]);
    axis.is_finite().then(|| axis.normalize())
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use glam::DQuat;

    use super::*;
    use crate::mesh::resolve_axes;
    use crate::mesh::{Similarity, TriMesh};
    use crate::rig::prototype::builtin_head;

    fn turned(mesh: &TriMesh, q: DQuat) -> TriMesh {
        mesh.transformed(&Similarity {
            rotation: DMat3::from_quat(q),
            scale: 1.0,
            translation: DVec3::new(3.0, -1.0, 2.0),
        })
    }

    fn angle_deg(a: DVec3, b: DVec3) -> f64 {
        a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()
    }

    #[test]
    fn a_head_upright_or_tilted_a_little_is_left_as_it_is() {
        let head = &builtin_head().mesh;
        assert_eq!(upright_turn(head), None);
        let tilted = turned(
            head,
            DQuat::from_axis_angle(DVec3::new(1.0, 0.0, 1.0).normalize(), 0.17),
        );
        assert_eq!(
            upright_turn(&tilted),
            None,
            "a 10° tilt is the cues' to handle"
        );
    }

    #[test]
    fn a_head_turned_any_way_is_stood_upright_and_its_axes_then_found() {
        // The built-in head is +Y up, +Z front; turned by each of these, then stood
        // upright and its axes found, the whole turn back must be the inverse.
        let turns = [
            (DVec3::new(1.0, 2.0, 3.0), 70.0),
            (DVec3::new(-2.0, 0.5, 1.0), 135.0),
            (DVec3::new(0.0, 0.0, 1.0), 55.0),
            (DVec3::new(0.3, 1.0, 0.0), 45.0),
            (DVec3::new(1.0, -1.0, 0.2), 170.0),
        ];
        let head = &builtin_head().mesh;
        for (axis, deg) in turns {
            let q = DQuat::from_axis_angle(axis.normalize(), f64::to_radians(deg));
            let mesh = turned(head, q);
            let turn = upright_turn(&mesh).unwrap_or_else(|| panic!("{axis} {deg}°: not turned"));
            assert!(turn.off_axes_deg > UPRIGHT_ABOVE_DEG);
            let upright = mesh.transformed(&Similarity {
                rotation: turn.rotation,
                ..Similarity::IDENTITY
            });
            let found = resolve_axes(&upright, None, None, Path::new("turned.obj"))
                .unwrap_or_else(|e| panic!("{axis} {deg}°: {e}"));
            // Mesh coordinates to the frame: the convention after the turn; a head
            // direction d is q·d in the mesh.
            let back = found.convention().rotation() * turn.rotation * DMat3::from_quat(q);
            let (up, front) = (back * DVec3::Y, back * DVec3::Z);
            assert!(angle_deg(up, DVec3::Y) < 12.0, "{axis} {deg}°: up at {up}");
            assert!(
                angle_deg(front, DVec3::Z) < 12.0,
                "{axis} {deg}°: front at {front}"
            );
        }
    }
}
