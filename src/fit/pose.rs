//! The prototype's jaw opened to the target's mouth before the dense stage. The dense
//! stage's stiffness prices every departure from the template's own shape, so a
//! closed-mouth template registered onto an open mouth spreads the opening over the
//! whole lower face (the jaw-open tune heads' lower lips 4 mm off). Where the first
//! registration (or the target's own mouth rim) finds the lips apart, the template is
//! posed with the rig's jaw by a share of that opening and registered again
//! (docs/dense-stage.md, "Session 24").

use std::collections::BTreeMap;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::PreparedPrototype;
use crate::dense::{RimLoop, SurfaceMatcher, longest_chord};
use crate::mesh::TriMesh;
use crate::rig::Rig;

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
    /// The lips' opening (a share of the mouth's width, the distance between its
    /// corners) in the first registration or on the target's own mouth rim, whichever
    /// is the wider, and in the prototype.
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

/// How high the two sides of the loop `points` (in loop order) lie between the corners
/// `a` and `b` (a mouth's lips): each side's mean height, along `up` made square to the
/// chord, over the middle half of the chord, as a share of the chord's length; the
/// higher side first. The sides part at the loop's points nearest the corners. `None`
/// where a side has no point there.
pub fn lip_heights(points: &[DVec3], a: DVec3, b: DVec3, up: DVec3) -> Option<[f64; 2]> {
    let ([upper, lower], length) = side_heights(points, a, b, up)?;
    Some([upper / length, lower / length])
}

/// How far apart the two sides of the loop `points` are between the corners `a` and `b`:
/// the upper side's [`lip_heights`] over the lower's.
pub fn opening(points: &[DVec3], a: DVec3, b: DVec3, up: DVec3) -> Option<f64> {
    let ([upper, lower], length) = side_heights(points, a, b, up)?;
    Some((upper - lower) / length)
}

/// [`lip_heights`] in the loop's units, and the chord's length.
fn side_heights(points: &[DVec3], a: DVec3, b: DVec3, up: DVec3) -> Option<([f64; 2], f64)> {
    let chord = b - a;
    let length2 = chord.length_squared();
    if points.len() < 3 || length2.is_nan() || length2 <= 0.0 {
        return None;
    }
    let across = up - chord * up.dot(chord) / length2;
    if across.length_squared() <= 1e-12 * up.length_squared() {
        return None;
    }
    let across = across.normalize();
    let nearest = |c: DVec3| {
        (0..points.len()).min_by(|&i, &j| points[i].distance(c).total_cmp(&points[j].distance(c)))
    };
    let (i, j) = (nearest(a)?, nearest(b)?);
    let n = points.len();
    let side = |from: usize, to: usize| {
        let (mut sum, mut count) = (0.0, 0usize);
        let mut k = (from + 1) % n;
        while k != to {
            let p = points[k];
            if (0.25..=0.75).contains(&((p - a).dot(chord) / length2)) {
                sum += (p - a).dot(across);
                count += 1;
            }
            k = (k + 1) % n;
        }
        (count > 0).then(|| sum / count as f64)
    };
    let (x, y) = (side(i, j)?, side(j, i)?);
    Some(([x.max(y), x.min(y)], length2.sqrt()))
}

/// The lips' opening of `positions` (the prototype's vertex order): how far apart the
/// lip slit's two rims are between the rig's mouth corners ([`opening`]). `None` where
/// the prototype has no lip slit or mouth corners.
pub fn lip_opening(proto: &PreparedPrototype, positions: &[DVec3]) -> Option<f64> {
    let [a, b] = mouth_corners(&proto.prototype.rig, positions)?;
    opening(&slit_at(proto, positions), a, b, DVec3::Y)
}

/// The lip slit's vertices, in loop order, at `positions`.
fn slit_at(proto: &PreparedPrototype, positions: &[DVec3]) -> Vec<DVec3> {
    proto
        .lip_loop
        .iter()
        .map(|&v| positions[v as usize])
        .collect()
}

/// `rig`'s mouth corners (left, right) at `positions`; `None` where it names none.
pub(super) fn mouth_corners(rig: &Rig, positions: &[DVec3]) -> Option<[DVec3; 2]> {
    let corner = |name: &str| {
        rig.feature_point(name)
            .map(|f| positions[f.vertex as usize])
    };
    Some([corner("left_mouth_corner")?, corner("right_mouth_corner")?])
}

/// The target's own mouth rim, found from the first registration `registered`: the rim
/// whose centre lies nearest the registered slit's, within half the mouth's width, and
/// that reaches within a quarter of it of both registered corners.
fn target_mouth_rim<'m>(
    proto: &PreparedPrototype,
    registered: &[DVec3],
    matcher: &'m SurfaceMatcher,
) -> Option<(&'m RimLoop, [DVec3; 2])> {
    let [a, b] = mouth_corners(&proto.prototype.rig, registered)?;
    let slit = slit_at(proto, registered);
    let centre = |ps: &[DVec3]| ps.iter().sum::<DVec3>() / ps.len().max(1) as f64;
    let (c, width) = (centre(&slit), a.distance(b));
    let reaches = |ps: &[DVec3], q: DVec3| ps.iter().any(|p| p.distance(q) < 0.25 * width);
    (matcher.rim_loops().iter())
        .filter(|l| reaches(&l.points, a) && reaches(&l.points, b))
        .map(|l| (l, centre(&l.points).distance(c)))
        .filter(|&(_, d)| d < 0.5 * width)
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map(|(l, _)| (l, [a, b]))
}

/// The opening of the target's own mouth rim ([`target_mouth_rim`]), between the
/// corners of the first registration `registered`. A first registration can leave a
/// lower lip far below the upper one (a mouth wide open, its lip beyond the Welsch
/// scale): its own slit then measures too little.
pub fn target_lip_opening(
    proto: &PreparedPrototype,
    registered: &[DVec3],
    matcher: &SurfaceMatcher,
) -> Option<f64> {
    let (rim, [a, b]) = target_mouth_rim(proto, registered, matcher)?;
    opening(&rim.points, a, b, DVec3::Y)
}

/// How much lower the middle of the target's upper lip lies against its mouth's
/// corners than the prototype's does (a share of the mouth's width): a smile lifts the
/// corners towards the upper lip. Each mouth is measured on its own rim between its own
/// corners (the ends of the rim's longest chord): the target's mouth rim
/// ([`target_mouth_rim`]) and the prototype's lip slit. `None` where the target has no
/// mouth rim, or one under half as open as the prototype's (a rim a scan has closed to
/// a slit has its upper lip on the corners' chord whatever the corners do).
pub fn corners_raised(
    proto: &PreparedPrototype,
    registered: &[DVec3],
    matcher: &SurfaceMatcher,
) -> Option<f64> {
    let heights = |points: &[DVec3], corners: [usize; 2]| {
        lip_heights(points, points[corners[0]], points[corners[1]], DVec3::Y)
    };
    let (rim, _) = target_mouth_rim(proto, registered, matcher)?;
    let [upper, lower] = heights(&rim.points, rim.corners)?;
    let slit = slit_at(proto, &proto.framed.positions);
    let [own_upper, own_lower] = heights(&slit, longest_chord(&slit))?;
    (upper - lower >= 0.5 * (own_upper - own_lower)).then_some(own_upper - upper)
}

/// The contractions that open the rig's jaw to `jaw` (clamped to 0..1); `None` where
/// the rig has no jaw.
pub fn jaw_contractions(proto: &PreparedPrototype, jaw: f64) -> Option<BTreeMap<String, f64>> {
    super::strain::pose_contractions(&proto.prototype.rig, "jaw", jaw.clamp(0.0, 1.0))
}

/// The prototype's framed mesh with the rig's jaw at `jaw` (0..1).
pub fn posed_template(proto: &PreparedPrototype, jaw: f64) -> Option<TriMesh> {
    super::strain::posed(proto, &jaw_contractions(proto, jaw)?)
}

/// How far to open the template's jaw for a target whose first registration is
/// `registered` on the target behind `matcher`: [`JAW_SHARE`] of the contraction at
/// which the template's lips would open as much further than [`LIPS_APART`] as the
/// registration's or the target's own mouth rim's, whichever is the wider (the rig's
/// jaw at full contraction taken as opening them in proportion); `None` where that is
/// under [`JAW_MIN`] or the rig has no jaw or lip slit.
pub fn jaw_pose(
    proto: &PreparedPrototype,
    registered: &[DVec3],
    matcher: &SurfaceMatcher,
) -> Option<JawPose> {
    let prototype_opening = lip_opening(proto, &proto.framed.positions)?;
    let opening = lip_opening(proto, registered)?
        .max(target_lip_opening(proto, registered, matcher).unwrap_or(0.0));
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
    use crate::fit::prepare::builtin_prepared as prepared;
    use crate::mesh::Similarity;
    use crate::mesh::ellipse;
    use crate::rbf::RbfOptions;
    use crate::rig::TagKind;
    use crate::rig::prototype::builtin_prototype;

    #[test]
    fn a_mouth_opens_in_proportion_to_its_height_whichever_way_up_is_given() {
        let (a, b) = (DVec3::new(-2.0, 0.0, 0.0), DVec3::new(2.0, 0.0, 0.0));
        let at = |h: f64, up: DVec3| opening(&ellipse(64, 2.0, h, 0.0), a, b, up);
        // The middle half of each side, x within ±1 of ±2: y = h·√(1 − x²/4) there, a
        // mean of about 0.95 h; both sides, over the width 4.
        let o = at(0.5, DVec3::Y).unwrap();
        assert!((o - 2.0 * 0.95 * 0.5 / 4.0).abs() < 0.01, "{o}");
        assert!((at(1.0, DVec3::Y).unwrap() - 2.0 * o).abs() < 1e-9);
        assert!(at(0.0, DVec3::Y).unwrap().abs() < 1e-12);
        // Only the part of up across the chord counts; up along it says nothing.
        assert!((at(0.5, DVec3::new(0.6, 0.8, 0.0)).unwrap() - o).abs() < 1e-9);
        assert_eq!(at(0.5, DVec3::X), None);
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
        // Each registration here is the target itself.
        let pose = |m: &TriMesh| jaw_pose(&proto, &m.positions, &SurfaceMatcher::new(m).unwrap());
        assert_eq!(pose(&proto.framed), None);
        // Lips apart by under LIPS_APART more than the prototype's: an identity's.
        let slightly = posed_template(&proto, 0.1).unwrap();
        let o = lip_opening(&proto, &slightly.positions).unwrap();
        let o0 = lip_opening(&proto, &proto.framed.positions).unwrap();
        assert!(o - o0 < LIPS_APART, "jaw 0.1 parts the lips by {}", o - o0);
        assert_eq!(pose(&slightly), None);
        // Wide open: a share of the way, below the jaw that opened them.
        let wide = posed_template(&proto, 0.9).unwrap();
        let open = pose(&wide).expect("an open mouth");
        assert!(
            open.jaw > JAW_MIN && open.jaw < JAW_SHARE * 0.9 + 1e-9,
            "{open:?}"
        );
        assert!((open.prototype_opening - o0).abs() < 1e-12);
    }

    #[test]
    fn a_lower_lip_left_behind_is_caught_on_the_target_s_own_rim() {
        // The registration left the lips closed (the prototype as it is) on a target
        // whose mouth is wide open: its own slit says closed, the target's rim open.
        let proto = prepared();
        let wide = posed_template(&proto, 0.9).unwrap();
        let matcher = SurfaceMatcher::new(&wide).unwrap();
        let closed = &proto.framed.positions;
        let rim = target_lip_opening(&proto, closed, &matcher).expect("the target's mouth rim");
        let truth = lip_opening(&proto, &wide.positions).unwrap();
        assert!(
            (rim - truth).abs() < 0.02,
            "rim {rim} against the posed slit's {truth}"
        );
        let pose = jaw_pose(&proto, closed, &matcher).expect("an open mouth");
        assert!((pose.opening - rim).abs() < 1e-12, "{pose:?}");
        // On a closed target, nothing: the closed slit's rim is the prototype's.
        let own = SurfaceMatcher::new(&proto.framed).unwrap();
        assert_eq!(jaw_pose(&proto, closed, &own), None);
    }

    #[test]
    fn a_mouth_s_lips_are_measured_from_its_corners_chord() {
        let (a, b) = (DVec3::new(-2.0, 0.0, 0.0), DVec3::new(2.0, 0.0, 0.0));
        // An upper lip 0.5 high and a lower one 0.3 deep: 0.95 of each over the middle
        // half, as shares of the width 4; moved up, both the same against the chord.
        let mut mouth = ellipse(64, 2.0, 0.5, 0.0);
        for p in mouth.iter_mut().filter(|p| p.y < 0.0) {
            p.y *= 0.6;
        }
        let [upper, lower] = lip_heights(&mouth, a, b, DVec3::Y).unwrap();
        assert!((upper - 0.95 * 0.5 / 4.0).abs() < 0.01, "{upper}");
        assert!((lower + 0.95 * 0.3 / 4.0).abs() < 0.01, "{lower}");
        let up = DVec3::new(0.0, 1.0, 0.0);
        let lifted: Vec<DVec3> = mouth.iter().map(|&p| p + up).collect();
        let there = lip_heights(&lifted, a + up, b + up, DVec3::Y).unwrap();
        assert!((there[0] - upper).abs() < 1e-12 && (there[1] - lower).abs() < 1e-12);
        let o = opening(&mouth, a, b, DVec3::Y).unwrap();
        assert!((o - (upper - lower)).abs() < 1e-12);
    }

    #[test]
    fn a_smile_raises_the_mouth_s_corners_an_open_jaw_does_not() {
        let proto = prepared();
        // Each target's rim is found from the closed prototype as its registration.
        let closed = &proto.framed.positions;
        let raised = |m: &TriMesh| corners_raised(&proto, closed, &SurfaceMatcher::new(m).unwrap());
        let own = raised(&proto.framed).expect("the built-in head's mouth rim");
        assert!(own.abs() < 1e-9, "{own}");
        // The built-in rig's smile lifts the corners less than ICT's (its muscles' pull):
        // at full strength past the line, at half strength about half as far.
        let smiling = crate::fit::strain::posed_by(&proto, "happiness", 1.0).unwrap();
        let smile = raised(&smiling).unwrap();
        let half =
            raised(&crate::fit::strain::posed_by(&proto, "happiness", 0.5).unwrap()).unwrap();
        let open = raised(&posed_template(&proto, 0.3).unwrap());
        eprintln!("smile {smile}, half {half}, jaw 0.3 {open:?}");
        assert!(smile > crate::fit::strain::CORNERS_RAISED, "smile {smile}");
        assert!(
            half > 0.3 * smile && half < 0.7 * smile,
            "half {half}, full {smile}"
        );
        assert!(
            open.is_none_or(|r| r < 0.5 * crate::fit::strain::CORNERS_RAISED),
            "{open:?}"
        );
        // A share of the mouth's width: the same on the smile scaled and moved.
        let moved = Similarity {
            rotation: glam::DMat3::IDENTITY,
            scale: 2.5,
            translation: DVec3::new(3.0, -1.0, 7.0),
        };
        let there: Vec<DVec3> = closed.iter().map(|&p| moved.apply(p)).collect();
        let r = corners_raised(
            &proto,
            &there,
            &SurfaceMatcher::new(&moved.apply_mesh(&smiling)).unwrap(),
        )
        .unwrap();
        assert!((r - smile).abs() < 1e-9, "{r} vs {smile}");
    }

    #[test]
    fn a_rig_without_a_jaw_leaves_the_template_closed() {
        let mut p = builtin_prototype();
        p.rig.tags.retain(|t| t.kind != TagKind::Jaw);
        let proto = PreparedPrototype::new(&p, RbfOptions::default()).unwrap();
        let open = posed_template(&prepared(), 0.9).unwrap();
        assert!(posed_template(&proto, 0.5).is_none());
        let matcher = SurfaceMatcher::new(&open).unwrap();
        assert_eq!(jaw_pose(&proto, &open.positions, &matcher), None);
    }
}
