//! The fitted face for other tools: one glTF 2.0 binary (`.glb`) holding the face as a
//! mesh with normals and every rig expression (and, if asked, every muscle and tag at
//! full contraction) as a named morph target, so it animates in any glTF viewer or DCC
//! tool (Blender, Unity, Unreal, three.js) without facemorph; and, where a [`Clip`] is
//! given, its keyframes as an animation of the targets' weights.
//!
//! A viewer blends targets linearly. That is exact for the muscles, whose displacements
//! are linear in their contractions and add up, and a chord for the jaw, eyelid and blink
//! tags, which turn their vertices: a vertex at distance r from a tag's axis, turned by θ
//! at full contraction, passes r·(1 − cos θ/2) inside its arc at half (1.5 mm at a chin
//! 10 cm from the jaw's axis, θ = 20°). `animate --frames` writes the exact poses.
//!
//! The vertices stay in the rig's own coordinates and units, so base + a target's deltas
//! are exactly what `animate` writes (to f32 rounding); the node carries the rotation to
//! glTF's axes (+Y up, +Z front: the head frame's) and the scale to metres.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use glam::{DMat3, DQuat, DVec3};
use gltf::json;
use json::validation::{Checked, USize64};

use crate::mesh::{ObjLayout, TexturedCorners, TriMesh};
use crate::muscle::{Channel, Clip, MuscleError, deform};
use crate::rig::Rig;

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Pose(#[from] MuscleError),
    #[error("the mesh has no triangles: nothing to export")]
    Empty,
    #[error(
        "'{0}' is not a unit: give m, cm, mm, in, or the length of one mesh unit in metres (a number > 0)"
    )]
    BadUnits(String),
    #[error("writing {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("encoding the glTF: {0}")]
    Encode(String),
}

/// The length of one mesh unit: given, or guessed from the head's height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Units {
    /// Guess from the mesh's extent along its up axis ([`guess_units`]).
    Guess,
    /// Metres per mesh unit.
    Metres(f64),
}

impl FromStr for Units {
    type Err = ExportError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let m = match s.trim().to_ascii_lowercase().as_str() {
            "auto" | "guess" => return Ok(Units::Guess),
            "m" => 1.0,
            "cm" => 0.01,
            "mm" => 0.001,
            "in" | "inch" => 0.0254,
            other => match other.parse::<f64>() {
                Ok(v) if v.is_finite() && v > 0.0 => v,
                _ => return Err(ExportError::BadUnits(s.to_string())),
            },
        };
        Ok(Units::Metres(m))
    }
}

impl fmt::Display for Units {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Units::Guess => f.write_str("auto"),
            Units::Metres(m) => write!(f, "{m}"),
        }
    }
}

/// Height of a head and neck in metres: what a mesh's extent along up is compared with
/// to guess its units. A face-only scan (about 0.2 m) or a bust (0.4 m) still lands on
/// the right unit, since the candidates are a factor of 10 apart.
const HEAD_HEIGHT_M: f64 = 0.25;

/// The unit (m, cm or mm) whose head height is nearest, on a log scale, to this mesh's
/// extent along `up`, and its name.
pub fn guess_units(mesh: &TriMesh, up: DVec3) -> (f64, &'static str) {
    let (lo, hi) = mesh
        .positions
        .iter()
        .map(|p| p.dot(up))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), h| {
            (a.min(h), b.max(h))
        });
    let height = (hi - lo).max(f64::MIN_POSITIVE);
    let raw = HEAD_HEIGHT_M / height;
    [(1.0, "m"), (0.01, "cm"), (0.001, "mm")]
        .into_iter()
        .min_by(|a, b| {
            let d = |u: f64| (raw / u).ln().abs();
            d(a.0).total_cmp(&d(b.0))
        })
        .expect("three units")
}

/// One morph target: its name in the file, what it poses (an expression, or one muscle
/// or tag at full contraction) and the posed positions.
#[derive(Debug, Clone)]
pub struct MorphTarget {
    pub label: String,
    pub source: Channel,
    pub positions: Vec<DVec3>,
}

/// A clip as glTF keyframes of the morph targets' weights, linearly interpolated.
#[derive(Debug, Clone)]
pub struct WeightTrack {
    pub name: String,
    pub times: Vec<f32>,
    /// Key by key, one weight per morph target (glTF's layout).
    pub weights: Vec<f32>,
    /// The farthest a vertex of a viewer's linear blend lies from the exact pose over
    /// the keys (mesh units), and the key where it does.
    pub blend_error: (f64, usize),
}

/// What goes into the `.glb`: the face at rest and its morph targets, in the rig's
/// coordinates, and an animation of their weights where one is added.
#[derive(Debug, Clone)]
pub struct FaceScene {
    pub name: String,
    pub mesh: TriMesh,
    pub targets: Vec<MorphTarget>,
    pub animation: Option<WeightTrack>,
    /// Rotation from the mesh's coordinates to glTF's (+Y up, +Z front).
    pub to_gltf: DMat3,
    /// Metres per mesh unit, and how it was found.
    pub metres_per_unit: f64,
    pub units_note: String,
    /// The prototype's texture coordinates, where its file has them: the glTF's
    /// vertices are then its (vertex, uv) pairs ([`TexturedCorners`]).
    pub uv: Option<TexturedCorners>,
}

impl FaceScene {
    /// `mesh` (the rig's mesh, at rest) with one morph target per expression of `rig`,
    /// and with `muscles` one per muscle and tag at full contraction; textured as the
    /// prototype's file is where `layout` has texture coordinates.
    ///
    /// # Errors
    /// [`ExportError::Pose`] when the rig does not fit the mesh or names a muscle it
    /// lacks; [`ExportError::Empty`] for a mesh without triangles.
    pub fn from_rig(
        name: &str,
        rig: &Rig,
        mesh: &TriMesh,
        layout: Option<&ObjLayout>,
        muscles: bool,
        units: Units,
    ) -> Result<FaceScene, ExportError> {
        if mesh.triangles.is_empty() {
            return Err(ExportError::Empty);
        }
        let rest = &mesh.positions;
        let mut targets = Vec::new();
        for e in &rig.expressions {
            targets.push(MorphTarget {
                label: e.name.clone(),
                source: Channel::Expression(e.name.clone()),
                positions: deform(rest, rig, &e.contractions, 1.0)?,
            });
        }
        if muscles {
            let names = (rig.muscles.iter().map(|m| m.name().to_string()))
                .chain(rig.tags.iter().map(|t| t.name.clone()));
            for n in names {
                targets.push(muscle_target(rig, rest, &targets, n)?);
            }
        }
        let to_gltf = rig.to_frame_rotation();
        let (metres_per_unit, units_note) = match units {
            Units::Metres(m) => (m, format!("given: {m} m per mesh unit")),
            Units::Guess => {
                let up = rig.up_vector();
                let (m, name) = guess_units(mesh, up);
                (
                    m,
                    format!("guessed from the head's height: {name} (override with --gltf-units)"),
                )
            }
        };
        Ok(FaceScene {
            name: name.to_string(),
            mesh: mesh.clone(),
            targets,
            animation: None,
            to_gltf,
            metres_per_unit,
            units_note,
            uv: layout.and_then(ObjLayout::textured_corners),
        })
    }

    /// Adds `clip` as the animation `name`: each key's weight for every target, each
    /// scaled by `intensity`, with a target added for each muscle or tag the clip drives
    /// by name where the scene has none.
    ///
    /// # Errors
    /// [`ExportError::Pose`] when the rig does not fit the mesh or lacks a muscle the
    /// clip names.
    pub fn animate(
        &mut self,
        rig: &Rig,
        clip: &Clip,
        intensity: f64,
        name: &str,
    ) -> Result<(), ExportError> {
        for channel in &clip.channels {
            if let Channel::Muscle(m) = channel
                && !self.targets.iter().any(|t| t.source == *channel)
            {
                let t = muscle_target(rig, &self.mesh.positions, &self.targets, m.clone())?;
                self.targets.push(t);
            }
        }
        let column: Vec<Option<usize>> = (self.targets.iter())
            .map(|t| clip.channels.iter().position(|c| *c == t.source))
            .collect();
        let weights: Vec<Vec<f64>> = (clip.values.iter())
            .map(|row| {
                column
                    .iter()
                    .map(|c| c.map_or(0.0, |c| row[c] * intensity))
                    .collect()
            })
            .collect();
        let rest = &self.mesh.positions;
        let mut blend_error = (0.0, 0);
        for (k, w) in weights.iter().enumerate() {
            let exact = deform(rest, rig, &clip.contractions(rig, k), intensity)?;
            for (v, want) in exact.iter().enumerate() {
                let mut q = rest[v];
                for (t, &wt) in self.targets.iter().zip(w) {
                    if wt != 0.0 {
                        q += (t.positions[v] - rest[v]) * wt;
                    }
                }
                let off = q.distance(*want);
                if off > blend_error.0 {
                    blend_error = (off, k);
                }
            }
        }
        self.animation = Some(WeightTrack {
            name: name.to_string(),
            times: clip.times.iter().map(|t| *t as f32).collect(),
            weights: weights.iter().flatten().map(|w| *w as f32).collect(),
            blend_error,
        });
        Ok(())
    }

    /// The scene as `.glb` bytes.
    ///
    /// # Errors
    /// [`ExportError::Encode`] if the JSON cannot be written (it always can).
    pub fn to_glb(&self) -> Result<Vec<u8>, ExportError> {
        let mut b = GlbBuilder::default();
        let rest_normals = unit_normals(&self.mesh, self.to_gltf.transpose() * DVec3::Y);
        // Per glTF vertex: the mesh's own vertices, or its (vertex, uv) pairs.
        let expand = |v: &[DVec3]| -> Vec<DVec3> {
            match &self.uv {
                Some(uv) => uv.corners.iter().map(|&(i, _)| v[i as usize]).collect(),
                None => v.to_vec(),
            }
        };
        let indices: Vec<u32> = match &self.uv {
            Some(uv) => uv.triangles.iter().flatten().copied().collect(),
            None => self.mesh.triangles.iter().flatten().copied().collect(),
        };
        let idx = b.accessor(
            bytemuck::cast_slice(&indices),
            json::accessor::ComponentType::U32,
            json::accessor::Type::Scalar,
            indices.len(),
            None,
            Some(json::buffer::Target::ElementArrayBuffer),
        );
        let pos = b.vec3(&expand(&self.mesh.positions), true);
        let nrm = b.vec3(&expand(&rest_normals), false);
        // OBJ's v runs up from the image's bottom, glTF's down from its top.
        let tex = (self.uv.as_ref()).map(|uv| {
            let flat: Vec<f32> = (uv.corners.iter())
                .flat_map(|&(_, [u, v])| [u, 1.0 - v])
                .collect();
            b.accessor(
                bytemuck::cast_slice(&flat),
                json::accessor::ComponentType::F32,
                json::accessor::Type::Vec2,
                uv.corners.len(),
                None,
                Some(json::buffer::Target::ArrayBuffer),
            )
        });
        let mut targets = Vec::with_capacity(self.targets.len());
        for MorphTarget {
            positions: posed, ..
        } in &self.targets
        {
            let deltas: Vec<DVec3> = posed
                .iter()
                .zip(&self.mesh.positions)
                .map(|(p, q)| *p - *q)
                .collect();
            let posed_mesh = TriMesh::new(posed.clone(), self.mesh.triangles.clone());
            let posed_normals = unit_normals(&posed_mesh, self.to_gltf.transpose() * DVec3::Y);
            let normal_deltas: Vec<DVec3> = posed_normals
                .iter()
                .zip(&rest_normals)
                .map(|(p, q)| *p - *q)
                .collect();
            targets.push(json::mesh::MorphTarget {
                positions: Some(b.vec3(&expand(&deltas), true)),
                normals: Some(b.vec3(&expand(&normal_deltas), false)),
                tangents: None,
            });
        }
        let names: Vec<&str> = self.targets.iter().map(|t| t.label.as_str()).collect();
        let material = b.root.push(json::Material {
            name: Some("skin".into()),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_factor: json::material::PbrBaseColorFactor([0.80, 0.62, 0.52, 1.0]),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(0.6),
                ..Default::default()
            },
            double_sided: true,
            ..Default::default()
        });
        let primitive = json::mesh::Primitive {
            attributes: BTreeMap::from_iter(
                [
                    (Checked::Valid(json::mesh::Semantic::Positions), pos),
                    (Checked::Valid(json::mesh::Semantic::Normals), nrm),
                ]
                .into_iter()
                .chain(tex.map(|t| (Checked::Valid(json::mesh::Semantic::TexCoords(0)), t))),
            ),
            extensions: None,
            extras: None,
            indices: Some(idx),
            material: Some(material),
            mode: Checked::Valid(json::mesh::Mode::Triangles),
            targets: (!targets.is_empty()).then_some(targets),
        };
        let mesh = b.root.push(json::Mesh {
            extensions: None,
            extras: raw(&serde_json::json!({ "targetNames": names }))?,
            name: Some(self.name.clone()),
            primitives: vec![primitive],
            weights: (!self.targets.is_empty()).then(|| vec![0.0; self.targets.len()]),
        });
        let q = DQuat::from_mat3(&self.to_gltf).normalize().as_quat();
        let s = self.metres_per_unit as f32;
        let node = b.root.push(json::Node {
            mesh: Some(mesh),
            name: Some(self.name.clone()),
            rotation: Some(json::scene::UnitQuaternion([q.x, q.y, q.z, q.w])),
            scale: Some([s, s, s]),
            extras: raw(&serde_json::json!({
                "facemorph": {
                    "metres_per_unit": self.metres_per_unit,
                    "units": self.units_note,
                    "vertices_in": "the rig's own coordinates and units; this node turns them to glTF's axes and scales them to metres",
                }
            }))?,
            ..Default::default()
        });
        let scene = b.root.push(json::Scene {
            extensions: None,
            extras: None,
            name: Some(self.name.clone()),
            nodes: vec![node],
        });
        b.root.scene = Some(scene);
        if let Some(track) = &self.animation {
            b.animation(track, node);
        }
        b.finish()
    }

    /// Writes [`FaceScene::to_glb`] to `path`.
    ///
    /// # Errors
    /// [`ExportError::Write`] naming the file.
    pub fn write(&self, path: &Path) -> Result<(), ExportError> {
        let bytes = self.to_glb()?;
        std::fs::write(path, bytes).map_err(|source| ExportError::Write {
            path: path.display().to_string(),
            source,
        })
    }
}

/// The target for muscle or tag `name` at full contraction, labelled apart from an
/// expression of the same name among `targets`.
fn muscle_target(
    rig: &Rig,
    rest: &[DVec3],
    targets: &[MorphTarget],
    name: String,
) -> Result<MorphTarget, ExportError> {
    let one = BTreeMap::from([(name.clone(), 1.0)]);
    let label = if targets.iter().any(|t| t.label == name) {
        format!("{name} (muscle)")
    } else {
        name.clone()
    };
    Ok(MorphTarget {
        label,
        positions: deform(rest, rig, &one, 1.0)?,
        source: Channel::Muscle(name),
    })
}

/// Vertex normals of unit length (glTF requires it); `fallback` where a vertex is in no
/// triangle or its triangles cancel.
fn unit_normals(mesh: &TriMesh, fallback: DVec3) -> Vec<DVec3> {
    mesh.vertex_normals()
        .into_iter()
        .map(|n| {
            let n = n.normalize_or_zero();
            if n == DVec3::ZERO { fallback } else { n }
        })
        .collect()
}

fn raw(value: &serde_json::Value) -> Result<Option<Box<json::extras::RawValue>>, ExportError> {
    serde_json::value::to_raw_value(value)
        .map(Some)
        .map_err(|e| ExportError::Encode(e.to_string()))
}

/// The JSON and the one binary buffer as they are filled.
#[derive(Default)]
struct GlbBuilder {
    root: json::Root,
    bin: Vec<u8>,
}

impl GlbBuilder {
    /// Appends `bytes` as a buffer view with one accessor over it.
    fn accessor(
        &mut self,
        bytes: &[u8],
        component: json::accessor::ComponentType,
        kind: json::accessor::Type,
        count: usize,
        bounds: Option<([f32; 3], [f32; 3])>,
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::Accessor> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        let view = self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            extensions: None,
            extras: None,
            name: None,
            target: target.map(Checked::Valid),
        });
        let (min, max) = match bounds {
            Some((lo, hi)) => (Some(serde_json::json!(lo)), Some(serde_json::json!(hi))),
            None => (None, None),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Checked::Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: None,
            type_: Checked::Valid(kind),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// An f32 VEC3 accessor of `v`, with its bounds when `bounded` (POSITION needs them).
    fn vec3(&mut self, v: &[DVec3], bounded: bool) -> json::Index<json::Accessor> {
        let flat: Vec<f32> = v.iter().flat_map(|p| p.as_vec3().to_array()).collect();
        let bounds = bounded.then(|| {
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            for c in flat.chunks_exact(3) {
                for k in 0..3 {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            (lo, hi)
        });
        self.accessor(
            bytemuck::cast_slice(&flat),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Vec3,
            v.len(),
            bounds,
            Some(json::buffer::Target::ArrayBuffer),
        )
    }

    /// `track` as an animation of `node`'s morph weights: its times (with the bounds
    /// glTF asks of an animation's input) and its weights, linearly interpolated.
    fn animation(&mut self, track: &WeightTrack, node: json::Index<json::Node>) {
        let scalar = |b: &mut Self, v: &[f32], bounds: Option<(f32, f32)>| {
            let i = b.accessor(
                bytemuck::cast_slice(v),
                json::accessor::ComponentType::F32,
                json::accessor::Type::Scalar,
                v.len(),
                None,
                None,
            );
            if let Some((lo, hi)) = bounds {
                let a = &mut b.root.accessors[i.value()];
                a.min = Some(serde_json::json!([lo]));
                a.max = Some(serde_json::json!([hi]));
            }
            i
        };
        let first = track.times.first().copied().unwrap_or(0.0);
        let last = track.times.last().copied().unwrap_or(0.0);
        let input = scalar(self, &track.times, Some((first, last)));
        let output = scalar(self, &track.weights, None);
        let sampler = json::animation::Sampler {
            extensions: None,
            extras: None,
            input,
            interpolation: Checked::Valid(json::animation::Interpolation::Linear),
            output,
        };
        let channel = json::animation::Channel {
            sampler: json::Index::new(0),
            target: json::animation::Target {
                extensions: None,
                extras: None,
                node,
                path: Checked::Valid(json::animation::Property::MorphTargetWeights),
            },
            extensions: None,
            extras: None,
        };
        self.root.push(json::Animation {
            extensions: None,
            extras: None,
            channels: vec![channel],
            name: Some(track.name.clone()),
            samplers: vec![sampler],
        });
    }

    fn finish(mut self) -> Result<Vec<u8>, ExportError> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.root.buffers.push(json::Buffer {
            byte_length: USize64::from(self.bin.len()),
            extensions: None,
            extras: None,
            name: None,
            uri: None,
        });
        self.root.asset = json::Asset {
            generator: Some(format!("facemorph {}", env!("CARGO_PKG_VERSION"))),
            version: "2.0".into(),
            ..Default::default()
        };
        let mut text =
            json::serialize::to_vec(&self.root).map_err(|e| ExportError::Encode(e.to_string()))?;
        // The JSON chunk is padded with spaces, the binary one with zeros (glTF §4.4.3).
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let glb = gltf::binary::Glb {
            header: gltf::binary::Header {
                magic: *b"glTF",
                version: 2,
                length: 0,
            },
            json: text.into(),
            bin: Some(self.bin.into()),
        };
        glb.to_vec().map_err(|e| ExportError::Encode(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{Axis, AxisConvention};
    use crate::rig::prototype::builtin_prototype;

    /// What [`read_back`] reads: the document, the positions, each target's position
    /// deltas and the target names.
    type ReadBack = (gltf::Gltf, Vec<[f32; 3]>, Vec<Vec<[f32; 3]>>, Vec<String>);

    /// The positions, each target's position deltas and the target names read back
    /// from `bytes` with the gltf crate.
    fn read_back(bytes: &[u8]) -> ReadBack {
        let g = gltf::Gltf::from_slice(bytes).expect("a valid glb");
        let blob = g.blob.clone().expect("a BIN chunk");
        let mesh = g.meshes().next().expect("one mesh");
        let prim = mesh.primitives().next().expect("one primitive");
        let reader = prim.reader(|_| Some(&blob));
        let base: Vec<[f32; 3]> = reader.read_positions().expect("positions").collect();
        let deltas = reader
            .read_morph_targets()
            .map(|(p, _, _)| p.expect("target positions").collect())
            .collect();
        let extras: serde_json::Value =
            serde_json::from_str(mesh.extras().as_ref().expect("extras").get()).unwrap();
        let names = extras["targetNames"]
            .as_array()
            .expect("targetNames")
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect();
        (g, base, deltas, names)
    }

    #[test]
    fn base_plus_each_target_is_the_posed_face() {
        let p = builtin_prototype();
        let scene = FaceScene::from_rig("head", &p.rig, &p.mesh, None, true, Units::Guess).unwrap();
        let (g, base, deltas, names) = read_back(&scene.to_glb().unwrap());
        let expected: Vec<String> = (p.rig.expressions.iter().map(|e| e.name.clone()))
            .chain(p.rig.muscles.iter().map(|m| m.name().to_string()))
            .chain(p.rig.tags.iter().map(|t| t.name.clone()))
            .collect();
        assert_eq!(names, expected);
        assert_eq!(deltas.len(), names.len());
        let extent = p.mesh.bbox().diagonal();
        // f32 rounding of a coordinate and of a delta, relative to the head's size.
        let tol = 4.0 * f32::EPSILON as f64 * extent;
        for (v, q) in base.iter().zip(&p.mesh.positions) {
            assert!(DVec3::from_array(v.map(f64::from)).distance(*q) <= tol);
        }
        for (k, e) in p.rig.expressions.iter().enumerate() {
            let posed = deform(&p.mesh.positions, &p.rig, &e.contractions, 1.0).unwrap();
            let mut moved = 0;
            for ((b, d), want) in base.iter().zip(&deltas[k]).zip(&posed) {
                let got = DVec3::from_array(std::array::from_fn(|c| (b[c] + d[c]) as f64));
                assert!(got.distance(*want) <= tol, "{}: {got} vs {want}", e.name);
                moved += usize::from(d.iter().any(|x| *x != 0.0));
            }
            // The built-in head's lids are 4 vertices each; every other expression moves
            // dozens.
            assert!(moved >= 8, "{} moves {moved} vertices", e.name);
        }
        // Normals are unit length, as glTF requires.
        let blob = g.blob.clone().unwrap();
        let prim = g.meshes().next().unwrap().primitives().next().unwrap();
        let normals: Vec<[f32; 3]> = prim
            .reader(|_| Some(&blob))
            .read_normals()
            .unwrap()
            .collect();
        assert_eq!(normals.len(), p.mesh.positions.len());
        for n in normals {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            assert!((len - 1.0).abs() < 1e-5, "normal of length {len}");
        }
    }

    #[test]
    fn a_clip_animates_the_weights_exactly_for_muscles_and_along_a_chord_for_the_jaw() {
        let p = builtin_prototype();
        let rig = &p.rig;
        let happy = &rig.expressions[0].name;
        let muscle = rig.muscles[0].name();
        let text =
            format!("time,{happy},{muscle},jaw\n0,0,0,0\n0.4,1,0,0\n1,0.5,0.3,0\n2,0,0.2,0.5\n");
        let clip = Clip::parse(&text, rig).unwrap();
        let mut scene =
            FaceScene::from_rig("head", rig, &p.mesh, None, false, Units::Guess).unwrap();
        scene.animate(rig, &clip, 0.8, "talk").unwrap();
        let (said, at) = scene.animation.as_ref().unwrap().blend_error;
        // The expressions, then the muscle and the jaw the clip drives by name.
        assert_eq!(scene.targets.len(), rig.expressions.len() + 2);
        let (g, base, deltas, names) = read_back(&scene.to_glb().unwrap());
        assert_eq!(&names[names.len() - 2..], [muscle, "jaw"]);
        let blob = g.blob.clone().unwrap();
        let anim = g.animations().next().expect("an animation");
        assert_eq!(anim.name(), Some("talk"));
        let channel = anim.channels().next().unwrap();
        assert_eq!(channel.target().node().index(), 0);
        assert_eq!(
            channel.target().property(),
            gltf::animation::Property::MorphTargetWeights
        );
        assert_eq!(
            channel.sampler().interpolation(),
            gltf::animation::Interpolation::Linear
        );
        let reader = channel.reader(|_| Some(&blob));
        let times: Vec<f32> = reader.read_inputs().unwrap().collect();
        assert_eq!(times, [0.0, 0.4, 1.0, 2.0]);
        let Some(gltf::animation::util::ReadOutputs::MorphTargetWeights(w)) = reader.read_outputs()
        else {
            panic!("weights")
        };
        let weights: Vec<f32> = w.into_f32().collect();
        assert_eq!(weights.len(), times.len() * names.len());
        let tol = 8.0 * f32::EPSILON as f64 * p.mesh.bbox().diagonal();
        let jaw = rig.tags.iter().find(|t| t.name == "jaw").unwrap();
        let axis = DVec3::from_array(jaw.pivot.axis).normalize();
        let origin = DVec3::from_array(jaw.pivot.origin);
        for k in 0..times.len() {
            let w = &weights[k * names.len()..(k + 1) * names.len()];
            let exact = deform(&p.mesh.positions, rig, &clip.contractions(rig, k), 0.8).unwrap();
            let blended: Vec<DVec3> = (0..base.len())
                .map(|v| {
                    let mut q = DVec3::from_array(base[v].map(f64::from));
                    for (t, d) in deltas.iter().enumerate() {
                        q += DVec3::from_array(d[v].map(f64::from)) * f64::from(w[t]);
                    }
                    q
                })
                .collect();
            let off: Vec<f64> = blended
                .iter()
                .zip(&exact)
                .map(|(a, b)| a.distance(*b))
                .collect();
            let worst = off.iter().copied().fold(0.0, f64::max);
            if k < 3 {
                assert!(worst <= tol, "key {k}: the muscles' blend is {worst} off");
                continue;
            }
            // The jaw at 0.5 · 0.8: each vertex on the chord of its full turn θ, off the
            // arc by what the chord's geometry says, within f32 rounding.
            assert!(
                worst > 10.0 * tol,
                "the jaw's chord is not visible: {worst}"
            );
            let mut free = vec![true; base.len()];
            for (&v, &wt) in jaw.vertices.iter().zip(&jaw.weights) {
                let rel = p.mesh.positions[v as usize] - origin;
                let r = (rel - axis * rel.dot(axis)).length();
                let theta = wt * crate::muscle::JAW_MAX_DEG.to_radians();
                // The chord of the full turn at weight s against the arc's point at s·θ.
                let s = 0.5 * 0.8;
                let chord = r
                    * ((1.0 - s) * 1.0 + s * theta.cos() - (s * theta).cos())
                        .hypot(s * theta.sin() - (s * theta).sin());
                assert!(
                    (off[v as usize] - chord).abs() <= tol,
                    "vertex {v}: {} vs {chord}",
                    off[v as usize]
                );
                free[v as usize] = false;
            }
            assert!(off.iter().zip(&free).all(|(o, f)| !f || *o <= tol));
            // The blend error the scene reports is this key's worst.
            assert_eq!(at, 3);
            assert!((said - worst).abs() <= tol, "{said} vs {worst}");
        }
    }

    #[test]
    fn the_node_turns_the_rig_axes_to_gltf_and_scales_to_metres() {
        let p = builtin_prototype();
        let mut rig = p.rig.clone();
        rig.frame = AxisConvention::new(Axis::PosZ, Axis::NegY).unwrap();
        let scene =
            FaceScene::from_rig("z-up", &rig, &p.mesh, None, false, Units::Metres(0.001)).unwrap();
        let (g, _, deltas, _) = read_back(&scene.to_glb().unwrap());
        assert_eq!(deltas.len(), rig.expressions.len());
        let (_, r, s) = g.nodes().next().unwrap().transform().decomposed();
        assert_eq!(s, [0.001; 3]);
        let q = DQuat::from_xyzw(r[0] as f64, r[1] as f64, r[2] as f64, r[3] as f64);
        assert!((q * DVec3::Z).distance(DVec3::Y) < 1e-6, "up -> +Y");
        assert!((q * DVec3::NEG_Y).distance(DVec3::Z) < 1e-6, "front -> +Z");
    }

    #[test]
    fn units_are_guessed_from_the_head_height_or_given() {
        let p = builtin_prototype();
        let up = p.rig.frame.up.vector();
        let (native, _) = guess_units(&p.mesh, up);
        for (scale, times) in [(1.0, 1.0), (10.0, 0.1), (0.01, 100.0)] {
            let m = TriMesh::new(
                p.mesh.positions.iter().map(|q| *q * scale).collect(),
                p.mesh.triangles.clone(),
            );
            let (got, _) = guess_units(&m, up);
            assert!(
                (got / (native * times) - 1.0).abs() < 1e-12,
                "scale {scale}: {got}"
            );
        }
        assert_eq!("mm".parse::<Units>().unwrap(), Units::Metres(0.001));
        assert_eq!("0.5".parse::<Units>().unwrap(), Units::Metres(0.5));
        assert_eq!("auto".parse::<Units>().unwrap(), Units::Guess);
        for bad in ["feet", "-1", "0", "nan", "inf"] {
            let e = bad.parse::<Units>().unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
        let empty = TriMesh::new(p.mesh.positions.clone(), Vec::new());
        assert!(matches!(
            FaceScene::from_rig("e", &p.rig, &empty, None, false, Units::Guess),
            Err(ExportError::Empty)
        ));
    }
}
