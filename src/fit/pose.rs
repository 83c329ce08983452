//! The prototype's jaw opened to the target's mouth before the dense stage. The dense
//! stage's stiffness prices every departure from the template's own shape, so a
//! closed-mouth template registered onto an open mouth spreads the opening over the
//! whole lower face (the jaw-open tune heads' chins and cheeks 2–4 mm off). Where the
//! first registration finds the lips apart, the template is posed with the rig's jaw
//! by a share of that opening and registered again (docs/dense-stage.md, "Session 24").

use std::collections::BTreeMap;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::PreparedPrototype;
use crate::mesh::TriMesh;
use crate::rig::TagKind;

/// Lips this much further apart than the prototype's (a share of the mouth's width)
/// are the identity's, not an open jaw: the closed-mouth tune heads' lips measured up
/// to 0.09 further apart than the prototype's (wide identities), those with the jaw
/// open 0.3 by 0.14–0.23 and 0.6 by 0.35–0.38.
pub const LIPS_APART: f64 = 0.1;

/// The share of the opening beyond [`LIPS_APART`] that the template's jaw takes: the
/// rig's jaw turns the lower face rigidly about its pivot, while a real mouth opens
/// with the skin stretching, so a template opened all the way overshoots. Chosen on
/// the held-out tune heads (docs/dense-stage.md, "Session 24").
pub const JAW_SHARE: f64 = 0.45;

/// Below this jaw contraction (of the rig's full turn, [`crate::muscle::JAW_MAX_DEG`])
/// the template stays as it is: a second registration costs a dense stage's time.
pub const JAW_MIN: f64 = 0.02;

/// How a mouth that the first registration found open was met.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JawPose {
    /// The lips' opening in the first registration and in the prototype, as a share of
    /// the mouth's width (the distance between its corners).
    pub opening: f64,
    pub prototype_opening: f64,
    /// The rig's jaw contraction the template was posed with (0..1).
    pub jaw: f64,
}

impl std::fmt::Display for JawPose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the mouth is open (lips {:.2} of its width apart, the prototype's {:.2}): registered again with the template's jaw at {:.2}",
            self.opening, self.prototype_opening, self.jaw
        )
    }
}

/// The lips' opening of `positions` (the prototype's vertex order): the mean height of
/// the lip slit's upper rim above its lower one over the middle half of the mouth
/// ([`super::prepare::LipRims`]), as a share of the distance between the mouth corners. `None` where the
/// prototype has no lip slit or mouth corners.
pub fn lip_opening(proto: &PreparedPrototype, positions: &[DVec3]) -> Option<f64> {
    let rims = proto.lip_rims.as_ref()?;
    let [left, right] = rims.corners.map(|v| positions[v as usize]);
    let chord = right - left;
    let width = chord.length();
    if width.is_nan() || width <= 0.0 {
        return None;
    }
    // Heights along the frame's up across the chord between the corners.
    let up = (DVec3::Y - chord * DVec3::Y.dot(chord) / chord.length_squared()).normalize();
    let height = |vs: &[u32]| {
        vs.iter()
            .map(|&v| (positions[v as usize] - left).dot(up))
            .sum::<f64>()
            / vs.len() as f64
    };
    Some((height(&rims.upper) - height(&rims.lower)) / width)
}

/// The name of the rig's jaw tag, if it has one.
fn jaw_tag(proto: &PreparedPrototype) -> Option<&str> {
    (proto.prototype.rig.tags.iter())
        .find(|t| t.kind == TagKind::Jaw)
        .map(|t| t.name.as_str())
}

/// The prototype's framed mesh with the rig's jaw at `jaw` (0..1).
pub fn posed_template(proto: &PreparedPrototype, jaw: f64) -> Option<TriMesh> {
    let name = jaw_tag(proto)?;
    let contractions = BTreeMap::from([(name.to_string(), jaw.clamp(0.0, 1.0))]);
    let posed = crate::muscle::deform(
        &proto.prototype.mesh.positions,
        &proto.prototype.rig,
        &contractions,
        1.0,
    )
    .ok()?;
    let mesh = TriMesh::new(posed, proto.prototype.mesh.triangles.clone());
    Some(proto.frame.to_frame_mesh(&mesh))
}

/// How far to open the template's jaw for a target whose first registration is
/// `registered`: [`JAW_SHARE`] of the contraction at which the template's lips would
/// open as much further than [`LIPS_APART`] (the rig's jaw at full contraction taken as
/// opening them in proportion); `None` where that is under [`JAW_MIN`] or the rig has
/// no jaw, lip slit or mouth corners.
pub fn jaw_pose(proto: &PreparedPrototype, registered: &[DVec3]) -> Option<JawPose> {
    let prototype_opening = lip_opening(proto, &proto.framed.positions)?;
    let opening = lip_opening(proto, registered)?;
    let full = lip_opening(proto, &posed_template(proto, 1.0)?.positions)?;
    let per_unit = full - prototype_opening;
    if per_unit.is_nan() || per_unit <= 0.0 {
        return None;
    }
    let beyond = (opening - prototype_opening - LIPS_APART).max(0.0);
    let jaw = (JAW_SHARE * beyond / per_unit).clamp(0.0, 1.0);
    (jaw >= JAW_MIN).then_some(JawPose {
        opening,
        prototype_opening,
        jaw,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Similarity;
    use crate::rbf::RbfOptions;
    use crate::rig::prototype::builtin_prototype;

    fn prepared() -> PreparedPrototype {
        PreparedPrototype::new(&builtin_prototype(), RbfOptions::default()).unwrap()
    }

    #[test]
    fn the_lips_part_as_the_jaw_opens_whatever_the_size_and_place() {
        let proto = prepared();
        let closed = lip_opening(&proto, &proto.framed.positions).unwrap();
        let mut last = closed;
        for jaw in [0.2, 0.4, 0.8] {
            let open = lip_opening(&proto, &posed_template(&proto, jaw).unwrap().positions);
            let open = open.unwrap();
            assert!(open > last + 0.02, "jaw {jaw}: {open} after {last}");
            last = open;
        }
        // A share of the mouth's width: the same on the mesh scaled and moved.
        let moved = Similarity {
            rotation: glam::DMat3::IDENTITY,
            scale: 2.5,
            translation: DVec3::new(3.0, -1.0, 7.0),
        };
        let posed = posed_template(&proto, 0.8).unwrap();
        let there: Vec<DVec3> = posed.positions.iter().map(|&p| moved.apply(p)).collect();
        let a = lip_opening(&proto, &posed.positions).unwrap();
        let b = lip_opening(&proto, &there).unwrap();
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }

    #[test]
    fn only_lips_well_apart_open_the_template() {
        let proto = prepared();
        assert_eq!(jaw_pose(&proto, &proto.framed.positions), None);
        // Lips apart by under LIPS_APART more than the prototype's: an identity's.
        let slightly = posed_template(&proto, 0.1).unwrap();
        let o = lip_opening(&proto, &slightly.positions).unwrap();
        let o0 = lip_opening(&proto, &proto.framed.positions).unwrap();
        assert!(o - o0 < LIPS_APART, "jaw 0.1 parts the lips by {}", o - o0);
        assert_eq!(jaw_pose(&proto, &slightly.positions), None);
        // Wide open: a share of the way, below the jaw that opened them.
        let wide = posed_template(&proto, 0.9).unwrap();
        let pose = jaw_pose(&proto, &wide.positions).expect("an open mouth");
        assert!(
            pose.jaw > JAW_MIN && pose.jaw < JAW_SHARE * 0.9 + 1e-9,
            "{pose:?}"
        );
        assert!((pose.prototype_opening - o0).abs() < 1e-12);
    }

    #[test]
    fn a_rig_without_a_jaw_leaves_the_template_closed() {
        let mut p = builtin_prototype();
        p.rig.tags.retain(|t| t.kind != TagKind::Jaw);
        let proto = PreparedPrototype::new(&p, RbfOptions::default()).unwrap();
        let open = posed_template(&prepared(), 0.9).unwrap();
        assert!(posed_template(&proto, 0.5).is_none());
        assert_eq!(jaw_pose(&proto, &open.positions), None);
    }
}
