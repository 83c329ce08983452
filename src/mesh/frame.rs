//! The head frame (paper Fig. 2, DESIGN §3): +Y up, +Z out of the face, +X the
//! subject's left. A mesh in another convention (Z-up scans, millimetres, off-centre)
//! is brought in by a recorded similarity transform and taken back out on output, so
//! results come back in the user's own coordinates and units.

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use super::{MeshError, TriMesh};

/// Height of a head in frame units once normalised: the extent along up of the whole
/// mesh. About a real head-and-neck in centimetres, so frame units read as cm.
pub const REFERENCE_HEIGHT: f64 = 25.0;

/// A signed coordinate axis of the mesh's own coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Axis {
    #[serde(rename = "+x")]
    PosX,
    #[serde(rename = "-x")]
    NegX,
    #[serde(rename = "+y")]
    PosY,
    #[serde(rename = "-y")]
    NegY,
    #[serde(rename = "+z")]
    PosZ,
    #[serde(rename = "-z")]
    NegZ,
}

impl Axis {
    /// Every signed axis.
    pub const ALL: [Axis; 6] = [
        Axis::PosX,
        Axis::NegX,
        Axis::PosY,
        Axis::NegY,
        Axis::PosZ,
        Axis::NegZ,
    ];

    /// The unit vector of this axis.
    pub fn vector(self) -> DVec3 {
        match self {
            Axis::PosX => DVec3::X,
            Axis::NegX => DVec3::NEG_X,
            Axis::PosY => DVec3::Y,
            Axis::NegY => DVec3::NEG_Y,
            Axis::PosZ => DVec3::Z,
            Axis::NegZ => DVec3::NEG_Z,
        }
    }
}

impl FromStr for Axis {
    type Err = MeshError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s.trim().to_ascii_lowercase().as_str() {
            "+x" | "x" => Axis::PosX,
            "-x" => Axis::NegX,
            "+y" | "y" => Axis::PosY,
            "-y" => Axis::NegY,
            "+z" | "z" => Axis::PosZ,
            "-z" => Axis::NegZ,
            _ => return Err(MeshError::UnknownAxis(s.to_string())),
        })
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Axis::PosX => "+x",
            Axis::NegX => "-x",
            Axis::PosY => "+y",
            Axis::NegY => "-y",
            Axis::PosZ => "+z",
            Axis::NegZ => "-z",
        })
    }
}

/// Which of the mesh's own axes point up (top of the head) and to the front (out of
/// the face).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AxisConvention {
    pub up: Axis,
    pub front: Axis,
}

impl Default for AxisConvention {
    /// The frame's own convention: +Y up, +Z front.
    fn default() -> Self {
        AxisConvention {
            up: Axis::PosY,
            front: Axis::PosZ,
        }
    }
}

impl AxisConvention {
    /// # Errors
    /// [`MeshError::AxesNotPerpendicular`] when up and front share a coordinate.
    pub fn new(up: Axis, front: Axis) -> Result<Self, MeshError> {
        if up.vector().dot(front.vector()) != 0.0 {
            return Err(MeshError::AxesNotPerpendicular {
                up: up.to_string(),
                front: front.to_string(),
            });
        }
        Ok(AxisConvention { up, front })
    }

    /// The rotation taking the mesh's coordinates to the frame's: up → +Y, front → +Z,
    /// up × front → +X. Always a proper rotation (determinant +1).
    pub fn rotation(&self) -> DMat3 {
        let (u, f) = (self.up.vector(), self.front.vector());
        DMat3::from_cols(u.cross(f), u, f).transpose()
    }

    /// The rotation taking a mesh first turned by `turn` (stood upright,
    /// [`super::upright_turn`]), whose convention this is once turned, to the frame's
    /// axes: the turn, then [`AxisConvention::rotation`].
    pub fn rotation_after(&self, turn: Option<super::UprightTurn>) -> DMat3 {
        turn.map_or(self.rotation(), |t| self.rotation() * t.rotation)
    }
}

/// p ↦ scale · rotation · p + translation, with positive scale.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Similarity {
    /// Row-major 3×3 rotation.
    #[serde(with = "mat3_rows")]
    pub rotation: DMat3,
    pub scale: f64,
    pub translation: DVec3,
}

impl Similarity {
    pub const IDENTITY: Similarity = Similarity {
        rotation: DMat3::IDENTITY,
        scale: 1.0,
        translation: DVec3::ZERO,
    };

    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.scale * (self.rotation * p) + self.translation
    }

    /// `mesh` with every vertex mapped, its triangles as they are.
    pub fn apply_mesh(&self, mesh: &TriMesh) -> TriMesh {
        TriMesh::new(
            mesh.positions.iter().map(|&p| self.apply(p)).collect(),
            mesh.triangles.clone(),
        )
    }

    /// Maps a direction (no translation, no scale).
    pub fn apply_direction(&self, d: DVec3) -> DVec3 {
        self.rotation * d
    }

    pub fn inverse(&self) -> Similarity {
        let rt = self.rotation.transpose();
        Similarity {
            rotation: rt,
            scale: 1.0 / self.scale,
            translation: -(rt * self.translation) / self.scale,
        }
    }

    /// How far the farthest of `points` lies between its places under `self` and
    /// `other` (an iterative fit's step, to tell when it has settled).
    pub fn largest_move(&self, other: &Similarity, points: &[DVec3]) -> f64 {
        (points.iter())
            .map(|p| self.apply(*p).distance(other.apply(*p)))
            .fold(0.0, f64::max)
    }

    /// `self` after `first`: p ↦ self(first(p)).
    pub fn after(&self, first: &Similarity) -> Similarity {
        Similarity {
            rotation: self.rotation * first.rotation,
            scale: self.scale * first.scale,
            translation: self.apply(first.translation),
        }
    }

    /// The similarity that best maps `from` onto `to` in least squares (Umeyama 1991);
    /// `None` for fewer than three pairs or points that are all on one line.
    pub fn fit_pairs(from: &[DVec3], to: &[DVec3]) -> Option<Similarity> {
        let n = from.len().min(to.len());
        if n < 3 {
            return None;
        }
        let mf = from[..n].iter().sum::<DVec3>() / n as f64;
        let mt = to[..n].iter().sum::<DVec3>() / n as f64;
        let mut cov = nalgebra::Matrix3::<f64>::zeros();
        let mut var = 0.0;
        for (a, b) in from[..n].iter().zip(&to[..n]) {
            let (da, db) = (*a - mf, *b - mt);
            var += da.length_squared();
            cov += nalgebra::Vector3::new(db.x, db.y, db.z)
                * nalgebra::Vector3::new(da.x, da.y, da.z).transpose();
        }
        cov /= n as f64;
        var /= n as f64;
        let svd = cov.svd(true, true);
        let (u, vt) = (svd.u?, svd.v_t?);
        let mut d = nalgebra::Matrix3::<f64>::identity();
        if (u * vt).determinant() < 0.0 {
            d[(2, 2)] = -1.0;
        }
        let sv = svd.singular_values;
        if sv[1] <= 1e-12 * sv[0].max(1e-300) || var <= 0.0 {
            return None;
        }
        let r = u * d * vt;
        let scale = (sv[0] * d[(0, 0)] + sv[1] * d[(1, 1)] + sv[2] * d[(2, 2)]) / var;
        let rotation = DMat3::from_cols(
            DVec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
            DVec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
            DVec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
        );
        Some(Similarity {
            rotation,
            scale,
            translation: mt - scale * (rotation * mf),
        })
    }

    /// Row-major 3×4 matrix [s·R | t] as f32, the layout the GPU kernels take.
    pub fn to_rows_f32(&self) -> [[f32; 4]; 3] {
        let m = self.rotation.transpose(); // columns of the transpose are rows
        let rows = [m.x_axis, m.y_axis, m.z_axis];
        let t = self.translation;
        let tt = [t.x, t.y, t.z];
        std::array::from_fn(|i| {
            let r = rows[i] * self.scale;
            [r.x as f32, r.y as f32, r.z as f32, tt[i] as f32]
        })
    }
}

pub(crate) mod mat3_rows {
    use glam::{DMat3, DVec3};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(m: &DMat3, s: S) -> Result<S::Ok, S::Error> {
        let t = m.transpose();
        [
            t.x_axis.to_array(),
            t.y_axis.to_array(),
            t.z_axis.to_array(),
        ]
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DMat3, D::Error> {
        let rows = <[[f64; 3]; 3]>::deserialize(d)?;
        Ok(DMat3::from_cols(
            DVec3::from_array(rows[0]),
            DVec3::from_array(rows[1]),
            DVec3::from_array(rows[2]),
        )
        .transpose())
    }
}

/// The rotation by |ω| radians about ω (the identity for ω = 0).
pub fn rotation_from_vector(omega: DVec3) -> DMat3 {
    if omega.length() > 0.0 {
        DMat3::from_axis_angle(omega.normalize(), omega.length())
    } else {
        DMat3::IDENTITY
    }
}

/// How a mesh was brought into the head frame: the convention it came in and the
/// similarity applied. `to_frame.inverse()` takes frame results back to the mesh's
/// own coordinates and units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadFrame {
    pub convention: AxisConvention,
    pub to_frame: Similarity,
}

impl HeadFrame {
    /// Frames `mesh`: rotates it by `convention`, scales it uniformly so its extent
    /// along up is [`REFERENCE_HEIGHT`], and centres its bounding box at the origin.
    ///
    /// The height rule suits a head with its neck; a bust or a scan with shoulders is
    /// scaled by its whole height, which later stages correct with detected features.
    ///
    /// # Errors
    /// [`MeshError::Flat`] when the mesh has no height along up.
    pub fn fit(
        mesh: &TriMesh,
        convention: AxisConvention,
        source: &Path,
    ) -> Result<Self, MeshError> {
        Self::fit_turned(mesh, None, convention, source)
    }

    /// As [`HeadFrame::fit`], for a mesh first turned by `turn` (a rotation: a head
    /// turned any way in its file, stood upright by [`super::upright_turn`]); the
    /// convention is the turned mesh's.
    ///
    /// # Errors
    /// As [`HeadFrame::fit`].
    pub fn fit_turned(
        mesh: &TriMesh,
        turn: Option<super::UprightTurn>,
        convention: AxisConvention,
        source: &Path,
    ) -> Result<Self, MeshError> {
        let rot = Similarity {
            rotation: convention.rotation_after(turn),
            ..Similarity::IDENTITY
        };
        let rotated = mesh.transformed(&rot);
        let b = rotated.bbox();
        let height = b.size().y;
        if !(height > 0.0 && height.is_finite()) {
            return Err(MeshError::Flat {
                path: source.to_path_buf(),
                height,
            });
        }
        let scale = REFERENCE_HEIGHT / height;
        let to_frame = Similarity {
            rotation: rot.rotation,
            scale,
            translation: -scale * b.center(),
        };
        Ok(HeadFrame {
            convention,
            to_frame,
        })
    }

    /// The mesh in frame coordinates.
    pub fn to_frame_mesh(&self, mesh: &TriMesh) -> TriMesh {
        mesh.transformed(&self.to_frame)
    }

    /// A frame mesh back in the original coordinates and units.
    pub fn from_frame_mesh(&self, mesh: &TriMesh) -> TriMesh {
        mesh.transformed(&self.to_frame.inverse())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gpu_rows_apply_the_same_map() {
        let s = Similarity {
            rotation: AxisConvention::new(Axis::PosZ, Axis::NegX)
                .unwrap()
                .rotation(),
            scale: 3.0,
            translation: DVec3::new(1.0, 2.0, 3.0),
        };
        let p = DVec3::new(0.5, -1.5, 2.0);
        let rows = s.to_rows_f32();
        let q = s.apply(p);
        for (i, r) in rows.iter().enumerate() {
            let v = r[0] as f64 * p.x + r[1] as f64 * p.y + r[2] as f64 * p.z + r[3] as f64;
            assert!((v - q[i]).abs() < 1e-5);
        }
    }

    #[test]
    fn fit_pairs_recovers_a_known_similarity() {
        let truth = Similarity {
            rotation: DMat3::from_rotation_y(0.4) * DMat3::from_rotation_x(-0.2),
            scale: 1.7,
            translation: DVec3::new(3.0, -1.0, 0.5),
        };
        let from = [
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.0, 2.0, 0.0),
            DVec3::new(0.3, 0.1, 1.5),
            DVec3::new(-1.0, 1.0, 1.0),
        ];
        let to: Vec<DVec3> = from.iter().map(|p| truth.apply(*p)).collect();
        let fit = Similarity::fit_pairs(&from, &to).unwrap();
        assert!((fit.scale - truth.scale).abs() < 1e-9);
        for p in from {
            assert!((fit.apply(p) - truth.apply(p)).length() < 1e-9);
        }
        assert!(Similarity::fit_pairs(&from[..2], &to[..2]).is_none());
    }

    #[test]
    fn similarity_serialises_row_major() {
        let s = Similarity {
            rotation: AxisConvention::new(Axis::PosZ, Axis::NegY)
                .unwrap()
                .rotation(),
            ..Similarity::IDENTITY
        };
        let v = serde_json::to_value(s).unwrap();
        // Row 1 of the rotation maps the mesh's up (+z) to frame +y.
        assert_eq!(v["rotation"][1], serde_json::json!([0.0, 0.0, 1.0]));
        let back: Similarity = serde_json::from_value(v).unwrap();
        assert_eq!(back, s);
    }
}
