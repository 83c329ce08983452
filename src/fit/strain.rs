//! The template's expression chosen by the strain its registration leaves in the lower
//! face. A closed, neutral template registered onto a smile, or onto an open mouth
//! whose opening the scan has filled (no rim for [`super::pose`] to measure), must
//! stretch its lips and chin to follow: the registration reaches the surface all the
//! same, but its edges there change length far more than an identity's do. Where they
//! do, the template is posed with each of a few of the rig's expressions, registered
//! again, and the pose whose registration stretches the lower face least is kept if it
//! stretches it much less (docs/dense-stage.md, "Session 25"). A smile too slight to
//! stretch it past the line still lifts the mouth's corners against the upper lip, which
//! a target with a mouth rim of its own shows ([`super::pose::corners_raised`]; "Session
//! 26").

use std::collections::BTreeMap;

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{FitError, PreparedPrototype};
use crate::dense::{DenseError, DenseResult, SurfaceMatcher};
use crate::mesh::TriMesh;
use crate::rig::TagKind;

/// The rig's regions that make the lower face.
const LOWER_FACE: [&str; 3] = ["upper_lip", "lower_lip", "jaw"];

/// A closed template's registration with less lower-face strain than this is kept as
/// it is, with no pose tried (each costs a registration). On the ten held-out tune
/// draws (170 heads) the smiles measured 0.013–0.019, 24 other heads over 0.0125 (the
/// wide identities, a few noisy or tilted ones; the open mouths, which the jaw's rule
/// poses first, 0.015–0.062), the rest 0.001–0.0125; ICT heads with the jaw open 0.6
/// and the mouth's opening filled 0.016–0.056 (jaw tag).
pub const STRAIN_TRIGGER: f64 = 0.0125;

/// A posed template's registration replaces the closed one's where its lower-face
/// strain is under this share of the closed one's: the tune smiles' smiling template
/// 0.36–0.86 of the closed one's (9 of 10 under 0.8), the other heads' 0.61 and 0.73 at
/// the lowest (two heads, 0.08 mm worse each), then 0.88 and over.
pub const STRAIN_RATIO: f64 = 0.8;

/// A target whose mouth's corners sit this much higher against its upper lip than the
/// prototype's ([`super::pose::corners_raised`], a share of the mouth's width) is
/// smiling, whatever the strain. Measured on the first registrations of the ten held-out
/// tune draws: the smiles 0.078–0.102, the other 150 heads with a mouth rim of their own
/// (the open jaws aside, which the jaw's rule poses first) up to 0.055 (wide identities;
/// σ = 1 identities up to 0.038); the line lies midway. A smile told this way keeps the
/// smiling template unless it stretches the lower face more than the closed one.
pub const CORNERS_RAISED: f64 = 0.065;

/// A pose of the template to try.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// One of the rig's expressions, or `jaw` (its jaw tag).
    pub name: &'static str,
    pub contraction: f64,
    /// Tried only where the target has no mouth rim of its own: where it has one, the
    /// jaw's rule ([`super::jaw_pose`]) measures the opening on it.
    pub rimless_only: bool,
}

/// The poses tried: a smile, and an open jaw for a mouth whose opening the scan filled.
pub const POSES: [Pose; 2] = [
    Pose {
        name: "happiness",
        contraction: 0.8,
        rimless_only: false,
    },
    Pose {
        name: "jaw",
        contraction: 0.3,
        rimless_only: true,
    },
];

/// Why poses of the template were tried (the lower face stretched, the mouth's corners
/// raised, or the smile asked for), and which was kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TemplateChoice {
    /// The closed template's registration's lower-face strain ([`region_strain`]).
    pub closed_strain: f64,
    /// How much higher the target's mouth corners sit than the prototype's
    /// ([`super::pose::corners_raised`]); `None` where the target has no open mouth rim.
    #[serde(default)]
    pub corners_raised: Option<f64>,
    /// Each pose tried (`name=contraction`) and its registration's strain.
    pub tried: Vec<(String, f64)>,
    /// The pose kept, where one was.
    pub chosen: Option<String>,
    /// Whether the smile was asked for (`--pose-template smile`), not told.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub asked: bool,
}

impl TemplateChoice {
    /// Whether the mouth's corners say the target smiles ([`CORNERS_RAISED`]).
    pub fn corners_smile(&self) -> bool {
        self.corners_raised.is_some_and(|r| r > CORNERS_RAISED)
    }

    /// The share of the closed registration's strain a pose's must be under to be kept:
    /// any, for the smile asked for; the closed one's, for a smile the corners told;
    /// [`STRAIN_RATIO`] of it otherwise.
    fn keep_under(&self) -> f64 {
        if self.asked {
            f64::INFINITY
        } else if self.corners_smile() {
            1.0
        } else {
            STRAIN_RATIO
        }
    }
}

impl std::fmt::Display for TemplateChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let tried = (self.tried.iter())
            .map(|(p, s)| format!("{p} {s:.4}"))
            .collect::<Vec<_>>()
            .join(", ");
        if self.asked && self.tried.is_empty() {
            return write!(
                f,
                "the smile asked for, but the rig has no `happiness` expression: the closed one kept"
            );
        }
        if self.asked {
            write!(
                f,
                "the smile asked for (the lips and chin's strain {:.4} closed)",
                self.closed_strain
            )?;
        } else if let Some(raised) = self.corners_raised.filter(|_| self.corners_smile()) {
            write!(
                f,
                "the mouth's corners raised ({raised:.3} of its width over the prototype's), the lips and chin's strain {:.4}",
                self.closed_strain
            )?;
        } else {
            write!(
                f,
                "the lips and chin stretched (strain {:.4}, over {STRAIN_TRIGGER})",
                self.closed_strain
            )?;
        }
        write!(f, "; registered again from the prototype posed ({tried}): ")?;
        match &self.chosen {
            Some(p) => write!(f, "{p} kept"),
            None if self.corners_smile() => {
                write!(f, "it stretched them more, the closed one kept")
            }
            None => write!(
                f,
                "none stretched them under {STRAIN_RATIO} as much, the closed one kept"
            ),
        }
    }
}

/// What [`try_poses`] found: the strains, and the pose kept (its contractions and
/// mesh) with its registration's first run (without the reach pulls, which only the
/// pose kept needs).
pub(super) struct PoseTrials {
    pub choice: TemplateChoice,
    pub kept: Option<(BTreeMap<String, f64>, TriMesh, DenseResult)>,
}

/// Where the closed template's registration `registered` stretched the lower face over
/// [`STRAIN_TRIGGER`], or the target's mouth corners are raised over [`CORNERS_RAISED`]
/// (on the target behind `matcher`): each of [`POSES`] (the open jaw only where the
/// target has no mouth rim) registered by `run`, and the one whose strain is lowest kept
/// where it is under [`STRAIN_RATIO`] of the closed one's (under the closed one's where
/// the corners are raised). With `smile` asked for, the smiling pose alone, kept
/// whatever the signs and strains. `None` where nothing was tried: neither sign (nor the
/// smile asked for), or no lower face or smile in the rig.
pub(super) fn try_poses(
    proto: &PreparedPrototype,
    registered: &[DVec3],
    matcher: &SurfaceMatcher,
    smile: bool,
    run: impl Fn(&TriMesh) -> Result<DenseResult, DenseError> + Sync,
) -> Result<Option<PoseTrials>, FitError> {
    let Some(edges) = lower_face_edges(proto) else {
        return Ok(None);
    };
    let closed = region_strain(&edges, &proto.framed.positions, registered);
    let corners_raised = super::pose::corners_raised(proto, registered, matcher);
    let mut choice = TemplateChoice {
        closed_strain: closed,
        corners_raised,
        tried: Vec::new(),
        chosen: None,
        asked: smile,
    };
    if closed <= STRAIN_TRIGGER && !choice.corners_smile() && !smile {
        return Ok(None);
    }
    let rimless = super::pose::target_lip_opening(proto, registered, matcher).is_none();
    let rig = &proto.prototype.rig;
    let posed: Vec<(String, BTreeMap<String, f64>, TriMesh)> = (POSES.iter())
        .filter(|p| {
            if smile {
                p.name == "happiness"
            } else {
                rimless || !p.rimless_only
            }
        })
        .filter_map(|pose| {
            let label = format!("{}={}", pose.name, pose.contraction);
            let contractions = pose_contractions(rig, pose.name, pose.contraction)?;
            posed(proto, &contractions).map(|m| (label, contractions, m))
        })
        .collect();
    // The poses' registrations are independent and each solves on one thread, so they
    // run side by side, to the same answers (Demosthenes, whose filled mouth has both
    // tried: the two 5.95 -> 2.55 s, the fit 11.2 -> 8.8 s on two cores).
    let results: Vec<Result<DenseResult, DenseError>> =
        posed.par_iter().map(|(_, _, m)| run(m)).collect();
    let mut best = None;
    for ((label, contractions, mesh), result) in posed.into_iter().zip(results) {
        let result = result?;
        let s = region_strain(&edges, &mesh.positions, &result.positions);
        choice.tried.push((label.clone(), s));
        if best.as_ref().is_none_or(|b: &(f64, _, _, _, _)| s < b.0) {
            best = Some((s, label, contractions, mesh, result));
        }
    }
    let kept = match best {
        Some((s, label, contractions, mesh, result)) if s < choice.keep_under() * closed => {
            choice.chosen = Some(label);
            Some((contractions, mesh, result))
        }
        _ => None,
    };
    Ok(Some(PoseTrials { choice, kept }))
}

/// The prototype's edges (both ends' vertices), once each: those touching a region
/// (the lower face, the eyelids), and all of them.
#[derive(Debug, Clone)]
pub struct RegionEdges {
    pub region: Vec<[u32; 2]>,
    pub all: Vec<[u32; 2]>,
}

/// The prototype's [`RegionEdges`] of the lower face; `None` where the rig names no
/// lower-face region.
pub fn lower_face_edges(proto: &PreparedPrototype) -> Option<RegionEdges> {
    region_edges(proto, &LOWER_FACE)
}

/// The prototype's [`RegionEdges`] of the rig's regions `names`; `None` where the rig
/// names none of them.
pub fn region_edges(proto: &PreparedPrototype, names: &[&str]) -> Option<RegionEdges> {
    let rig = &proto.prototype.rig;
    let mut inside = vec![false; rig.vertex_count];
    let mut any = false;
    for r in rig
        .regions
        .iter()
        .filter(|r| names.contains(&r.name.as_str()))
    {
        for &v in &r.vertices {
            inside[v as usize] = true;
            any = true;
        }
    }
    if !any {
        return None;
    }
    let mut all: Vec<[u32; 2]> = (proto.framed.triangles.iter())
        .flat_map(|t| [[t[0], t[1]], [t[1], t[2]], [t[2], t[0]]])
        .map(|[a, b]| [a.min(b), a.max(b)])
        .collect();
    all.sort_unstable();
    all.dedup();
    let region = (all.iter().copied())
        .filter(|e| inside[e[0] as usize] || inside[e[1] as usize])
        .collect();
    Some(RegionEdges { region, all })
}

/// How much a registration `registered` stretched `template` in a region: the mean
/// over its edges of ln²(ℓ' / (s·ℓ)), ℓ an edge's length in the template and ℓ' in the
/// registration, s the median of ℓ'/ℓ over all edges (so the head's size does not
/// count). `edges` from [`region_edges`].
pub fn region_strain(edges: &RegionEdges, template: &[DVec3], registered: &[DVec3]) -> f64 {
    let ratio = |e: &[u32; 2]| {
        let (a, b) = (e[0] as usize, e[1] as usize);
        registered[a].distance(registered[b]) / template[a].distance(template[b]).max(1e-300)
    };
    let mut all: Vec<f64> = edges.all.iter().map(ratio).collect();
    let mid = all.len() / 2;
    let s = *all.select_nth_unstable_by(mid, f64::total_cmp).1;
    let sum: f64 = (edges.region.iter())
        .map(|e| (ratio(e) / s).ln().powi(2))
        .sum();
    sum / edges.region.len().max(1) as f64
}

/// The contractions (muscle or tag name → 0..1) that pose the rig with `name` at
/// `contraction`: `jaw` for the rig's jaw tag, else one of its expressions scaled to
/// that intensity; `None` where the rig has no such thing.
pub fn pose_contractions(
    rig: &crate::rig::Rig,
    name: &str,
    contraction: f64,
) -> Option<BTreeMap<String, f64>> {
    if name == "jaw" {
        let jaw = rig.tags.iter().find(|t| t.kind == TagKind::Jaw)?;
        return Some(BTreeMap::from([(jaw.name.clone(), contraction)]));
    }
    let e = rig.expressions.iter().find(|e| e.name == name)?;
    Some(
        (e.contractions.iter())
            .map(|(k, &c)| (k.clone(), c * contraction))
            .collect(),
    )
}

/// The prototype's framed mesh posed with `name` at `contraction` ([`pose_contractions`]);
/// `None` where the rig has no such thing.
pub fn posed_by(proto: &PreparedPrototype, name: &str, contraction: f64) -> Option<TriMesh> {
    posed(
        proto,
        &pose_contractions(&proto.prototype.rig, name, contraction)?,
    )
}

/// The prototype's framed mesh posed with `contractions`; `None` where the rig lacks a
/// name or a contraction is outside 0..1.
pub fn posed(proto: &PreparedPrototype, contractions: &BTreeMap<String, f64>) -> Option<TriMesh> {
    let rig = &proto.prototype.rig;
    let posed =
        crate::muscle::deform(&proto.prototype.mesh.positions, rig, contractions, 1.0).ok()?;
    let mesh = TriMesh::new(posed, proto.prototype.mesh.triangles.clone());
    Some(proto.frame.to_frame_mesh(&mesh))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::prepare::builtin_prepared as prepared;
    use crate::rbf::RbfOptions;
    use crate::rig::prototype::builtin_prototype;

    #[test]
    fn a_head_moved_turned_and_scaled_is_not_strained() {
        let proto = prepared();
        let edges = lower_face_edges(&proto).expect("the built-in rig has lips and a jaw");
        let p = &proto.framed.positions;
        assert_eq!(region_strain(&edges, p, p), 0.0);
        let s = crate::mesh::Similarity {
            rotation: glam::DMat3::from_rotation_y(0.7),
            scale: 3.5,
            translation: DVec3::new(1.0, -2.0, 40.0),
        };
        let moved: Vec<DVec3> = p.iter().map(|&q| s.apply(q)).collect();
        assert!(region_strain(&edges, p, &moved) < 1e-20);
    }

    #[test]
    fn a_pose_strains_the_lower_face_more_the_further_it_goes() {
        let proto = prepared();
        let edges = lower_face_edges(&proto).unwrap();
        let closed = &proto.framed.positions;
        let mut last = 0.0;
        for c in [0.3, 0.6, 1.0] {
            for name in ["happiness", "jaw"] {
                let posed = posed_by(&proto, name, c).unwrap();
                let s = region_strain(&edges, closed, &posed.positions);
                // Measured from the pose itself, the pose is unstrained.
                assert_eq!(
                    region_strain(&edges, &posed.positions, &posed.positions),
                    0.0
                );
                assert!(s > 0.0, "{name} {c}");
            }
            let s = region_strain(
                &edges,
                closed,
                &posed_by(&proto, "jaw", c).unwrap().positions,
            );
            assert!(s > last, "jaw {c}: {s} after {last}");
            last = s;
        }
        // At no contraction, the prototype as it is.
        let none = posed_by(&proto, "happiness", 0.0).unwrap();
        assert!(
            none.positions
                .iter()
                .zip(closed)
                .all(|(a, b)| a.distance(*b) < 1e-9)
        );
        assert!(posed_by(&proto, "no such expression", 0.5).is_none());
    }

    #[test]
    fn a_rig_without_lips_or_jaw_has_no_lower_face() {
        let mut p = builtin_prototype();
        p.rig
            .regions
            .retain(|r| !LOWER_FACE.contains(&r.name.as_str()));
        p.rig.tags.retain(|t| t.kind != TagKind::Jaw);
        let proto = PreparedPrototype::new(&p, RbfOptions::default()).unwrap();
        assert!(lower_face_edges(&proto).is_none());
        assert!(posed_by(&proto, "jaw", 0.5).is_none());
    }
}
