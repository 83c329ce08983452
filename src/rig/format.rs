//! The rig sidecar format (JSON, serde) and its validation, and [`Prototype`]: a rig
//! together with its mesh.
//!
//! ```json
//! { "format": "facemorph-rig", "version": 2, "mesh": "prototype.obj",
//!   "vertex_count": 2665, "triangle_count": 5250, "frame": {"up": "+y", "front": "+z"},
//!   "landmarks68": [..68 vertex indices..],
//!   "feature_points": [{"name": "nose_tip", "vertex": 123, "detect": "nose_tip"}, ..],
//!   "regions": [{"name": "upper_lip", "vertices": [..]}, ..],
//!   "tags": [{"name": "jaw", "kind": "jaw", "vertices": [..], "weights": [..],
//!             "pivot": {"origin": [x,y,z], "axis": [x,y,z]}}, ..],
//!   "muscles": [..], "expressions": [..] }
//! ```

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::RigError;
use glam::{DMat3, DVec3};

use crate::mesh::{
    AxisConvention, LoadOptions, ObjLayout, TriMesh, UprightTurn, load_obj_with_layout,
    write_prototype_obj,
};

/// The `format` value every rig file carries.
pub const RIG_FORMAT: &str = "facemorph-rig";
/// The version of the format this crate writes. Version 2 added blink tags and a tag's
/// `max_deg`; this crate reads version 1 as well, which has neither.
pub const RIG_VERSION: u32 = 2;
/// The oldest version this crate reads.
pub const RIG_VERSION_OLDEST: u32 = 1;

/// What to say of a rig whose version this build does not read.
fn too_new() -> String {
    format!(
        "this build reads versions {RIG_VERSION_OLDEST} to {RIG_VERSION}: a newer facemorph \
         wrote it (update), or `facemorph rig` makes the rig again"
    )
}

/// A prototype's rig: everything about the prototype besides its mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rig {
    pub format: String,
    pub version: u32,
    /// The mesh file, relative to the rig file's folder.
    pub mesh: String,
    pub vertex_count: usize,
    pub triangle_count: usize,
    /// Which of the mesh's own axes are up and front.
    pub frame: AxisConvention,
    /// Where the mesh is turned any way in its file (the fit of a target that was): the
    /// turn applied before `frame`, which is then the turned mesh's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_turn: Option<UprightTurn>,
    /// The 68 iBUG/Multi-PIE landmarks as vertex indices, when the rig was made from them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub landmarks68: Option<Vec<u32>>,
    /// Centres of the RBF networks (paper §3): pairs with the target's feature points.
    pub feature_points: Vec<FeaturePoint>,
    pub regions: Vec<Region>,
    pub tags: Vec<Tag>,
    #[serde(default)]
    pub muscles: Vec<Muscle>,
    #[serde(default)]
    pub expressions: Vec<Expression>,
}

/// A feature point of the prototype (a vertex), and whether the fitter finds it on the
/// target by a geometric rule (paper §2) or leaves it to the GA.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeaturePoint {
    pub name: String,
    pub vertex: u32,
    /// `null` for a point the GA searches for.
    #[serde(default)]
    pub detect: Option<Detector>,
}

/// The geometric rules that find a feature point on a target directly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Detector {
    /// Highest point of the head.
    TopOfHead,
    /// Front-most point of the face.
    NoseTip,
    /// Lowest front point of the face.
    Chin,
    /// Extreme of the skull towards +x (the subject's left).
    LeftExtreme,
    /// Extreme of the skull towards −x (the subject's right).
    RightExtreme,
    /// Rear-most point of the skull.
    BackOfHead,
}

/// A named set of vertices (lips, eyelids, neck, back of head, …).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    pub name: String,
    pub vertices: Vec<u32>,
}

/// What a tag's rotation animates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TagKind {
    /// The lower jaw, rotating about the axis through both jaw joints.
    Jaw,
    /// An upper eyelid, rotating about the eyeball's horizontal axis.
    EyelidUpper,
    /// A lower eyelid.
    EyelidLower,
    /// An upper eyelid closing: the same lid turned down about the eyeball's axis by the
    /// tag's `max_deg`, the turn that lays the lid's edge on the lower lid's.
    Blink,
}

/// A rotation axis: a point on it and its direction, in prototype mesh coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pivot {
    pub origin: [f64; 3],
    pub axis: [f64; 3],
}

/// Vertices that rotate rigidly about a pivot, each with a weight in [0, 1] so the
/// rotation fades out at the tag's border.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tag {
    pub name: String,
    pub kind: TagKind,
    pub vertices: Vec<u32>,
    pub weights: Vec<f64>,
    pub pivot: Pivot,
    /// The turn at full contraction, degrees, where the kind's own does not fit: a
    /// blink's, measured on the face it closes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_deg: Option<f64>,
}

/// A vector muscle (DESIGN §3 "Muscles"); positions in prototype mesh coordinates,
/// distances in mesh units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Muscle {
    /// Waters' linear muscle: pulls skin in a cone around the axis towards the bone
    /// attachment.
    Linear {
        name: String,
        attachment: [f64; 3],
        insertion: [f64; 3],
        /// Half-angle of the zone of influence, degrees, in (0, 90).
        zone_angle_deg: f64,
        falloff_start: f64,
        falloff_end: f64,
    },
    /// An elliptical sphincter (orbicularis oris) squeezing towards its centre.
    Sphincter {
        name: String,
        center: [f64; 3],
        /// Half-width (x) and half-height (y) of the ellipse.
        semi_axes: [f64; 2],
        /// Depth of the zone behind the centre along −front.
        depth: f64,
    },
}

impl Muscle {
    pub fn name(&self) -> &str {
        match self {
            Muscle::Linear { name, .. } | Muscle::Sphincter { name, .. } => name,
        }
    }
}

/// A facial expression: contraction (0..1) per muscle or tag name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expression {
    pub name: String,
    pub contractions: BTreeMap<String, f64>,
}

/// A rig together with the mesh it rigs.
#[derive(Debug, Clone, PartialEq)]
pub struct Prototype {
    pub mesh: TriMesh,
    pub rig: Rig,
    /// How the mesh's file lays it out, where it came from one: every mesh with the
    /// prototype's vertices (a fit, a pose) is written as that file with its vertices
    /// moved ([`ObjLayout`]).
    pub layout: Option<ObjLayout>,
}

impl Prototype {
    /// Reads a rig file and the mesh it names, and checks them against each other.
    ///
    /// # Errors
    /// [`RigError`] for an unreadable or malformed file, a missing field, a bad value
    /// (naming the field), or a mesh that does not match the rig.
    pub fn load(rig_path: &Path) -> Result<Prototype, RigError> {
        let rig = Rig::load(rig_path)?;
        let mesh_path = rig_path.parent().unwrap_or(Path::new(".")).join(&rig.mesh);
        let (mesh, _, layout) =
            load_obj_with_layout(&mesh_path, &LoadOptions::default()).map_err(|source| {
                RigError::Mesh {
                    rig: rig_path.to_path_buf(),
                    source,
                }
            })?;
        rig.check_against(&mesh, rig_path)?;
        Ok(Prototype {
            mesh,
            rig,
            layout: Some(layout),
        })
    }

    /// Writes `DIR/STEM.obj` and `DIR/STEM.rig.json` (the rig's `mesh` set to match)
    /// and returns the rig file's path.
    ///
    /// # Errors
    /// [`RigError::Write`] when a file cannot be written.
    pub fn save(&self, dir: &Path, stem: &str) -> Result<PathBuf, RigError> {
        std::fs::create_dir_all(dir).map_err(|source| RigError::Write {
            path: dir.to_path_buf(),
            source,
        })?;
        let obj = format!("{stem}.obj");
        write_prototype_obj(
            &dir.join(&obj),
            &self.mesh,
            self.layout.as_ref(),
            &["facemorph prototype mesh; rig in the .rig.json beside it"],
        )
        .map_err(|e| RigError::Write {
            path: dir.join(&obj),
            source: std::io::Error::other(e.to_string()),
        })?;
        let mut rig = self.rig.clone();
        rig.mesh = obj;
        let rig_path = dir.join(format!("{stem}.rig.json"));
        rig.save(&rig_path)?;
        Ok(rig_path)
    }
}

impl Rig {
    /// The rotation that takes the mesh's coordinates to the head frame's axes (+Y up,
    /// +Z front): `frame_turn`, then `frame`.
    pub fn to_frame_rotation(&self) -> DMat3 {
        self.frame.rotation_after(self.frame_turn)
    }

    /// The head's up direction in the mesh's coordinates.
    pub fn up_vector(&self) -> DVec3 {
        self.to_frame_rotation().transpose() * DVec3::Y
    }

    /// Reads and checks a rig file on its own (indices against its `vertex_count`).
    ///
    /// # Errors
    /// As [`Prototype::load`], without the mesh checks.
    pub fn load(path: &Path) -> Result<Rig, RigError> {
        let text = std::fs::read_to_string(path).map_err(|source| RigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Rig::parse(&text, path)
    }

    /// Parses and checks rig JSON; `path` names the source in errors.
    ///
    /// # Errors
    /// As [`Rig::load`].
    pub fn parse(text: &str, path: &Path) -> Result<Rig, RigError> {
        let rig: Rig = serde_json::from_str(text).map_err(|e| {
            // A newer facemorph's rig fails on what that version added: said by its
            // version rather than by the first field this build does not know.
            #[derive(Deserialize)]
            struct Head {
                format: String,
                version: u32,
            }
            match serde_json::from_str::<Head>(text) {
                Ok(h) if h.format == RIG_FORMAT && h.version > RIG_VERSION => RigError::Invalid {
                    path: path.to_path_buf(),
                    field: "version".into(),
                    value: h.version.to_string(),
                    problem: too_new(),
                },
                _ => RigError::Json {
                    path: path.to_path_buf(),
                    message: if text.trim_start().starts_with('{') {
                        e.to_string()
                    } else {
                        // The likeliest mistake: the prototype's mesh given where its rig belongs.
                        format!(
                            "not a rig (JSON): {e}; a rig names its mesh and is made from it \
                             by `facemorph rig --mesh MESH.obj --landmarks LANDMARKS.csv --out \
                             RIG.json`"
                        )
                    },
                },
            }
        })?;
        rig.validate(path)?;
        Ok(rig)
    }

    /// Writes the rig as pretty JSON.
    ///
    /// # Errors
    /// [`RigError::Write`].
    pub fn save(&self, path: &Path) -> Result<(), RigError> {
        let text = serde_json::to_string_pretty(self).expect("a rig always serialises");
        std::fs::write(path, text + "\n").map_err(|source| RigError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The feature point named `name`.
    pub fn feature_point(&self, name: &str) -> Option<&FeaturePoint> {
        self.feature_points.iter().find(|f| f.name == name)
    }

    /// The region named `name`.
    pub fn region(&self, name: &str) -> Option<&Region> {
        self.regions.iter().find(|r| r.name == name)
    }

    /// `true` for each of the mesh's vertices in region `name`; `None` without it.
    pub fn region_mask(&self, name: &str) -> Option<Vec<bool>> {
        let mut mask = vec![false; self.vertex_count];
        for &v in &self.region(name)?.vertices {
            mask[v as usize] = true;
        }
        Some(mask)
    }

    /// Checks every field that does not need the mesh.
    ///
    /// # Errors
    /// [`RigError::Invalid`] naming the first bad field.
    pub fn validate(&self, path: &Path) -> Result<(), RigError> {
        let bad = |field: String, value: String, problem: &str| RigError::Invalid {
            path: path.to_path_buf(),
            field,
            value,
            problem: problem.to_string(),
        };
        if self.format != RIG_FORMAT {
            return Err(bad(
                "format".into(),
                format!("{:?}", self.format),
                "expected \"facemorph-rig\"",
            ));
        }
        if !(RIG_VERSION_OLDEST..=RIG_VERSION).contains(&self.version) {
            return Err(bad("version".into(), self.version.to_string(), &too_new()));
        }
        AxisConvention::new(self.frame.up, self.frame.front).map_err(|e| {
            bad(
                "frame".into(),
                format!("{}/{}", self.frame.up, self.frame.front),
                &e.to_string(),
            )
        })?;
        let nv = self.vertex_count;
        let check_vertex = |field: String, v: u32| {
            if (v as usize) < nv {
                Ok(())
            } else {
                Err(bad(
                    field,
                    v.to_string(),
                    &format!("vertex index out of range (the mesh has {nv} vertices)"),
                ))
            }
        };
        if let Some(lm) = &self.landmarks68 {
            if lm.len() != 68 {
                return Err(bad(
                    "landmarks68".into(),
                    format!("{} entries", lm.len()),
                    "expected 68",
                ));
            }
            for (i, &v) in lm.iter().enumerate() {
                check_vertex(format!("landmarks68[{i}]"), v)?;
            }
        }
        if self.feature_points.len() < 4 {
            return Err(bad(
                "feature_points".into(),
                format!("{} points", self.feature_points.len()),
                "an RBF morph needs at least 4 feature points",
            ));
        }
        let mut names = HashSet::new();
        let mut detectors = HashSet::new();
        for (i, f) in self.feature_points.iter().enumerate() {
            if f.name.is_empty() || !names.insert(f.name.as_str()) {
                return Err(bad(
                    format!("feature_points[{i}].name"),
                    format!("{:?}", f.name),
                    "names must be unique and non-empty",
                ));
            }
            check_vertex(format!("feature_points[{i}].vertex"), f.vertex)?;
            if let Some(d) = f.detect
                && !detectors.insert(d)
            {
                return Err(bad(
                    format!("feature_points[{i}].detect"),
                    format!("{d:?}"),
                    "each detector may be used once",
                ));
            }
        }
        let mut region_names = HashSet::new();
        for (i, r) in self.regions.iter().enumerate() {
            if r.name.is_empty() || !region_names.insert(r.name.as_str()) {
                return Err(bad(
                    format!("regions[{i}].name"),
                    format!("{:?}", r.name),
                    "names must be unique and non-empty",
                ));
            }
            for (j, &v) in r.vertices.iter().enumerate() {
                check_vertex(format!("regions[{i}].vertices[{j}]"), v)?;
            }
        }
        let mut tag_names = HashSet::new();
        for (i, t) in self.tags.iter().enumerate() {
            if t.name.is_empty() || !tag_names.insert(t.name.as_str()) {
                return Err(bad(
                    format!("tags[{i}].name"),
                    format!("{:?}", t.name),
                    "names must be unique and non-empty",
                ));
            }
            for (j, &v) in t.vertices.iter().enumerate() {
                check_vertex(format!("tags[{i}].vertices[{j}]"), v)?;
            }
            if t.weights.len() != t.vertices.len() {
                return Err(bad(
                    format!("tags[{i}].weights"),
                    format!("{} weights", t.weights.len()),
                    &format!("expected one per vertex ({})", t.vertices.len()),
                ));
            }
            if let Some((j, w)) = t
                .weights
                .iter()
                .enumerate()
                .find(|(_, w)| !(0.0..=1.0).contains(*w))
            {
                return Err(bad(
                    format!("tags[{i}].weights[{j}]"),
                    w.to_string(),
                    "weights lie in [0, 1]",
                ));
            }
            match t.max_deg {
                Some(d) if !(d > 0.0 && d <= 90.0) => {
                    return Err(bad(
                        format!("tags[{i}].max_deg"),
                        d.to_string(),
                        "a turn in (0, 90] degrees",
                    ));
                }
                None if t.kind == TagKind::Blink => {
                    return Err(bad(
                        format!("tags[{i}].max_deg"),
                        "none".into(),
                        "a blink needs the turn that closes its eye",
                    ));
                }
                _ => {}
            }
            let p = t.pivot;
            if !p.origin.iter().chain(&p.axis).all(|x| x.is_finite())
                || p.axis.iter().all(|&x| x == 0.0)
            {
                return Err(bad(
                    format!("tags[{i}].pivot"),
                    format!("{p:?}"),
                    "needs a finite origin and a non-zero finite axis",
                ));
            }
        }
        let mut muscle_names = HashSet::new();
        for (i, m) in self.muscles.iter().enumerate() {
            if m.name().is_empty() || !muscle_names.insert(m.name()) {
                return Err(bad(
                    format!("muscles[{i}].name"),
                    format!("{:?}", m.name()),
                    "names must be unique and non-empty",
                ));
            }
            let ok = match m {
                Muscle::Linear {
                    attachment,
                    insertion,
                    zone_angle_deg,
                    falloff_start,
                    falloff_end,
                    ..
                } => {
                    attachment.iter().chain(insertion).all(|x| x.is_finite())
                        && attachment != insertion
                        && *zone_angle_deg > 0.0
                        && *zone_angle_deg < 90.0
                        && *falloff_start >= 0.0
                        && falloff_end > falloff_start
                }
                Muscle::Sphincter {
                    center,
                    semi_axes,
                    depth,
                    ..
                } => {
                    center.iter().all(|x| x.is_finite())
                        && semi_axes.iter().all(|&a| a > 0.0)
                        && *depth > 0.0
                }
            };
            if !ok {
                return Err(bad(
                    format!("muscles[{i}]"),
                    m.name().to_string(),
                    "needs finite points, a zone angle in (0, 90) degrees and 0 <= falloff_start < falloff_end (sphincter: positive axes and depth)",
                ));
            }
        }
        for (i, e) in self.expressions.iter().enumerate() {
            for (k, c) in &e.contractions {
                if !muscle_names.contains(k.as_str()) && !tag_names.contains(k.as_str()) {
                    return Err(bad(
                        format!("expressions[{i}].contractions.{k}"),
                        c.to_string(),
                        "no muscle or tag has this name",
                    ));
                }
                if !c.is_finite() {
                    return Err(bad(
                        format!("expressions[{i}].contractions.{k}"),
                        c.to_string(),
                        "must be a finite number",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Checks the rig against the mesh it names.
    ///
    /// # Errors
    /// [`RigError::Invalid`] when the vertex or triangle count differs.
    pub fn check_against(&self, mesh: &TriMesh, path: &Path) -> Result<(), RigError> {
        for (field, want, got) in [
            ("vertex_count", self.vertex_count, mesh.vertex_count()),
            ("triangle_count", self.triangle_count, mesh.triangle_count()),
        ] {
            if want != got {
                return Err(RigError::Invalid {
                    path: path.to_path_buf(),
                    field: field.into(),
                    value: want.to_string(),
                    problem: format!("the mesh {} has {got}", self.mesh),
                });
            }
        }
        Ok(())
    }
}
