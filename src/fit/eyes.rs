//! The prototype's eyes shut to the target's before the dense stage registers again. The
//! dense stage prices every departure from the template's shape, so an open-eyed
//! template registered onto shut eyes stretches its upper lids down over the eyeballs
//! only part of the way (on the eyes-shut tune heads the upper lids ended 2.1–5.5 mm
//! off, open eyes' 0.7–1.3), and leaves the target's lids in front of its eyes
//! unreached. Where the registration and the target lie apart around an eye, the
//! template is posed with that eye's blink and the target registered again; an eye's
//! blink is kept where it brings the two surfaces nearer there (docs/dense-stage.md,
//! "Session 34"). Neither the eye's opening in the first registration nor its lids'
//! strain tells a shut eye from an identity's narrow one on the tune heads; the gap
//! does, both ways: an open template leaves a shut lid unreached, a shut one covers an
//! open eye where the target has none.

use std::collections::BTreeMap;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::strain::{posed, region_edges, region_strain};
use super::{FitError, PreparedPrototype};
use crate::dense::{DenseError, DenseResult, SurfaceMatcher};
use crate::mesh::TriMesh;
use crate::rig::{EYES, Rig, TagKind};

/// An eye whose registration and target lie further apart than this around it (the
/// two ways' mean gaps added, a share of the eye's width, [`eye_gaps`]) is tried shut.
/// Each try costs a registration: at this line 45 of the 52 shut or closing eyes of the
/// eyes-shut tune heads were tried and 17 eyes of 68 held-out tune heads (at 0.015: 51
/// and 32, the same eyes kept shut but three with gaps of 0.015–0.016).
pub const GAP_TRIGGER: f64 = 0.02;

/// The blink an eye tried shut is posed with: the rig's blink turns the lid rigidly, a
/// real lid unfolds from its crease, so part of the turn and the registration's own
/// stretch fit best. Upper lids of the eyes-shut tune heads' shut or closing eyes (2.80
/// mm from the open template): blinks of 0.35, 0.5, 0.65, 0.8 gave 1.94, 1.95, 2.18,
/// 2.58 mm on every eye, 2.00, 1.85, 1.91, 2.11 kept as [`GAP_RATIO`] keeps them; the
/// eyes shut all the way did best at 0.5, and 1 was worse than 0.8.
pub const BLINK_TRIED: f64 = 0.5;

/// An eye's blink is kept where its gap from the shut template is under this share of
/// the open one's: of the eyes-shut tune heads' fits, 42 of 52 shut or closing eyes and
/// none of 20 open ones, whose shares were 0.93 and over.
pub const GAP_RATIO: f64 = 0.85;

/// An eye's blink is not kept where the shut template's registration strains that eye's
/// lower lid ([`region_strain`]) over this: closing the gap, it can drag the lower lid
/// along the surface. On the eyes-shut tune heads (`benches/eyes_shut.py`) the lower
/// lids dragged by over a millimetre were strained 0.095–0.23, those left alone up to
/// 0.056.
pub const LOWER_LID_STRAIN: f64 = 0.08;

/// The shut template's registration is kept only where it moved the rest of the head
/// (its vertices over 1.5 eye widths from both eyes) by under this share of the eyes'
/// width on average ([`moved_away`]): a blink changes the eyes, and a registration that
/// lands elsewhere away from them has found another fit of a part the target leaves
/// open. On the tune heads a front half's back moved 0.04 of the width that way (its
/// face 3.22 → 3.59 mm), the heads whose eyes alone changed 0.004 at most.
pub const MOVED_AWAY: f64 = 0.01;

/// How far around an eye its gap is measured: within this share of the eye's width of
/// the middle of its corners.
const AROUND_EYE: f64 = 0.4;

/// How the template's eyes were shut for a target whose eyes lay apart from the
/// first registration, and what was kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EyesPose {
    /// Each eye's gap ([`eye_gaps`], the subject's left eye, then right) in the
    /// registration from the open template.
    pub open_gaps: [f64; 2],
    /// The blink each eye was tried with (0: not tried), its gap then, and the strain
    /// of its lower lid ([`LOWER_LID_STRAIN`]).
    pub tried: [f64; 2],
    pub shut_gaps: [f64; 2],
    pub shut_lower_strain: [f64; 2],
    /// How far the shut template's registration moved the rest of the head
    /// ([`moved_away`]).
    pub moved_away: f64,
    /// The blink each eye's template has in the registration kept.
    pub kept: [f64; 2],
}

impl std::fmt::Display for EyesPose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let eye = |i: usize| {
            let side = ["left", "right"][i];
            if self.tried[i] == 0.0 {
                format!("{side} {:.3}", self.open_gaps[i])
            } else {
                format!(
                    "{side} {:.3} open, {:.3} shut by {:.2} (its lower lid's strain {:.3})",
                    self.open_gaps[i], self.shut_gaps[i], self.tried[i], self.shut_lower_strain[i]
                )
            }
        };
        write!(
            f,
            "the target and the registration apart around the eyes ({}, {} of their widths): ",
            eye(0),
            eye(1)
        )?;
        match self.kept {
            [0.0, 0.0] => write!(f, "the open template kept"),
            [l, 0.0] => write!(f, "the left eye shut by {l:.2}"),
            [0.0, r] => write!(f, "the right eye shut by {r:.2}"),
            [l, r] => write!(f, "both eyes shut, by {l:.2} and {r:.2}"),
        }
    }
}

/// The middle of the eye `ids` (one of [`EYES`]) and its width, its corners at
/// `positions` through the rig's 68 landmarks `lm`; `None` for an index out of range.
fn eye_middle(lm: &[u32], positions: &[DVec3], ids: &[usize; 6]) -> Option<(DVec3, f64)> {
    let corner = |i: usize| positions.get(*lm.get(ids[i])? as usize).copied();
    let (a, b) = (corner(0)?, corner(3)?);
    Some((0.5 * (a + b), a.distance(b)))
}

/// The rig's blink tag of each eye (the one whose pivot lies nearest the eye's
/// corners at the rig's rest positions `rest`), by name; `None` for an eye without one.
fn blink_tags(rig: &Rig, rest: &[DVec3]) -> [Option<String>; 2] {
    let Some(lm) = rig.landmarks68.as_ref() else {
        return [None, None];
    };
    let tags: Vec<_> = rig
        .tags
        .iter()
        .filter(|t| t.kind == TagKind::Blink)
        .collect();
    let mut out = [None, None];
    for (o, (_, ids)) in out.iter_mut().zip(EYES.iter()) {
        let Some((c, _)) = eye_middle(lm, rest, ids) else {
            continue;
        };
        *o = (tags.iter())
            .min_by(|a, b| {
                let d = |t: &&&crate::rig::Tag| DVec3::from_array(t.pivot.origin).distance(c);
                d(a).total_cmp(&d(b))
            })
            .map(|t| t.name.clone());
    }
    if out[0].is_some() && out[0] == out[1] {
        // One blink tag for two eyes: the rig's own affair, not an eye each.
        return [None, None];
    }
    out
}

/// `base` (the template's contractions) with each eye's blink `blink` added (the
/// subject's left eye, then right; 0 for none); `None` where the rig has no blink for
/// an eye asked to shut.
pub fn with_blinks(
    proto: &PreparedPrototype,
    base: &BTreeMap<String, f64>,
    blink: [f64; 2],
) -> Option<BTreeMap<String, f64>> {
    let tags = blink_tags(&proto.prototype.rig, &proto.prototype.mesh.positions);
    let mut contractions = base.clone();
    for (b, tag) in blink.iter().zip(&tags) {
        if *b > 0.0 {
            let c = contractions.entry(tag.clone()?).or_insert(0.0);
            *c = (*c + b).min(1.0);
        }
    }
    Some(contractions)
}

/// How far apart the target (`target`, its closest points `matcher`) and `registered`
/// lie around each eye (the subject's left eye, then right): the mean distance of the
/// target's vertices within [`AROUND_EYE`] of the eye's width from the middle of its
/// registered corners to the registration, plus the mean distance of the
/// registration's vertices there to the target, as a share of the eye's width. `None`
/// where the rig has no 68 landmarks.
pub fn eye_gaps(
    proto: &PreparedPrototype,
    registered: &[DVec3],
    target: &TriMesh,
    matcher: &SurfaceMatcher,
) -> Option<[f64; 2]> {
    let lm = proto.prototype.rig.landmarks68.as_ref()?;
    let mesh = TriMesh::new(registered.to_vec(), proto.framed.triangles.clone());
    let onto = SurfaceMatcher::new(&mesh).ok()?;
    let mut out = [0.0; 2];
    for (o, (_, ids)) in out.iter_mut().zip(EYES.iter()) {
        let (centre, width) = eye_middle(lm, registered, ids)?;
        if width.is_nan() || width <= 0.0 {
            return None;
        }
        let mean_gap = |points: &[DVec3], surface: &SurfaceMatcher| {
            let (sum, n) = (points.iter())
                .filter(|p| p.distance(centre) < AROUND_EYE * width)
                .fold((0.0, 0usize), |(s, n), &p| {
                    (s + surface.closest(p).0.distance, n + 1)
                });
            if n == 0 { 0.0 } else { sum / n as f64 }
        };
        *o = (mean_gap(&target.positions, &onto) + mean_gap(registered, matcher)) / width;
    }
    Some(out)
}

/// How far `shut` lies from `open` (two registrations, the prototype's vertex order)
/// away from the eyes: the mean distance between their vertices over 1.5 eye widths
/// from both eyes' middles (at `open`'s landmarks), as a share of the eyes' mean width.
/// `None` where the rig has no 68 landmarks.
pub fn moved_away(proto: &PreparedPrototype, open: &[DVec3], shut: &[DVec3]) -> Option<f64> {
    let lm = proto.prototype.rig.landmarks68.as_ref()?;
    let eyes = (EYES.iter())
        .map(|(_, ids)| eye_middle(lm, open, ids))
        .collect::<Option<Vec<_>>>()?;
    let width = eyes.iter().map(|e| e.1).sum::<f64>() / eyes.len() as f64;
    let (sum, n) = (open.iter().zip(shut))
        .filter(|(p, _)| eyes.iter().all(|(c, _)| p.distance(*c) > 1.5 * width))
        .fold((0.0, 0usize), |(s, n), (p, q)| (s + p.distance(*q), n + 1));
    (width > 0.0 && n > 0).then(|| sum / n as f64 / width)
}

/// What [`try_shut`] found: the gaps and blinks, and the shut template kept with its
/// registration's first run (without the reach pulls, which only the one kept needs).
pub(super) struct EyesTrial {
    pub pose: EyesPose,
    pub kept: Option<(TriMesh, DenseResult)>,
}

/// Where the registration `registered` (from the template posed with `base`) lies over
/// `line` apart from the target (`target`: its mesh and closest points) around an eye
/// ([`eye_gaps`]): that eye shut by [`BLINK_TRIED`] and registered by `run`, and its
/// blink kept where its gap falls under [`GAP_RATIO`] of the open one's, its lower
/// lid's strain stays under [`LOWER_LID_STRAIN`] and the rest of the head moved under
/// [`MOVED_AWAY`]. Where both eyes were tried and only one closed its gap, the template
/// with that one shut is registered again. `None` where no eye was tried.
pub(super) fn try_shut(
    proto: &PreparedPrototype,
    registered: &[DVec3],
    target: (&TriMesh, &SurfaceMatcher),
    base: &BTreeMap<String, f64>,
    line: f64,
    run: impl Fn(&TriMesh) -> Result<DenseResult, DenseError>,
) -> Result<Option<EyesTrial>, FitError> {
    let gaps = |r: &[DVec3]| eye_gaps(proto, r, target.0, target.1);
    let Some(open_gaps) = gaps(registered) else {
        return Ok(None);
    };
    let tried = open_gaps.map(|g| if g > line { BLINK_TRIED } else { 0.0 });
    // Nothing to try where no eye is apart, or the rig has no blink for one that is (a
    // rig from before blinks, version 1).
    if tried == [0.0; 2] || with_blinks(proto, base, tried).is_none() {
        return Ok(None);
    }
    let shut = |blink: [f64; 2]| -> Result<Option<(TriMesh, DenseResult)>, FitError> {
        let Some(m) = with_blinks(proto, base, blink).and_then(|c| posed(proto, &c)) else {
            return Ok(None);
        };
        let r = run(&m)?;
        Ok(Some((m, r)))
    };
    let mut pose = EyesPose {
        open_gaps,
        tried,
        shut_gaps: open_gaps,
        shut_lower_strain: [0.0; 2],
        moved_away: 0.0,
        kept: [0.0; 2],
    };
    let Some((mesh, result)) = shut(tried)? else {
        return Ok(Some(EyesTrial { pose, kept: None }));
    };
    // Which of the eyes `blink` shut in the registration `result` (from `mesh`) closed
    // their gaps without dragging their lower lids or moving the rest of the head, with
    // the gaps, strains and move.
    let lower_lids = EYES.map(|(side, _)| region_edges(proto, &[&format!("lower_eyelid_{side}")]));
    let judge = |blink: [f64; 2], mesh: &TriMesh, result: &DenseResult| {
        let shut_gaps = gaps(&result.positions).unwrap_or(open_gaps);
        let away = moved_away(proto, registered, &result.positions).unwrap_or(0.0);
        let mut strains = [0.0; 2];
        for ((s, edges), &b) in strains.iter_mut().zip(&lower_lids).zip(&blink) {
            if let Some(edges) = edges.as_ref().filter(|_| b > 0.0) {
                *s = region_strain(edges, &mesh.positions, &result.positions);
            }
        }
        let closer = [0, 1].map(|i| {
            let closer = blink[i] > 0.0
                && shut_gaps[i] < GAP_RATIO * open_gaps[i]
                && strains[i] < LOWER_LID_STRAIN
                && away < MOVED_AWAY;
            if closer { blink[i] } else { 0.0 }
        });
        (closer, shut_gaps, strains, away)
    };
    let (kept, shut_gaps, strains, away) = judge(tried, &mesh, &result);
    (pose.shut_gaps, pose.shut_lower_strain, pose.moved_away) = (shut_gaps, strains, away);
    let registration = if kept == tried {
        Some((mesh, result))
    } else if kept != [0.0; 2] {
        // One eye closer shut and the other not: from the template with that one shut,
        // kept where that eye still closes its gap.
        shut(kept)?.filter(|(m, r)| judge(kept, m, r).0 == kept)
    } else {
        None
    };
    if registration.is_some() {
        pose.kept = kept;
    }
    Ok(Some(EyesTrial {
        pose,
        kept: registration,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::prepare::builtin_prepared as prepared;
    use crate::mesh::Similarity;
    use crate::rbf::RbfOptions;
    use crate::rig::prototype::builtin_prototype;

    /// The prototype posed with each eye's blink `blink` (left, right), framed.
    fn blinked(proto: &PreparedPrototype, blink: [f64; 2]) -> TriMesh {
        posed(proto, &with_blinks(proto, &BTreeMap::new(), blink).unwrap()).unwrap()
    }

    #[test]
    fn each_eye_s_blink_is_its_own() {
        let proto = prepared();
        let rig = &proto.prototype.rig;
        let tags = blink_tags(rig, &proto.prototype.mesh.positions);
        assert_eq!(
            tags,
            [Some("blink_left".into()), Some("blink_right".into())]
        );
        // Added to the template's own contractions, at most 1.
        let base = BTreeMap::from([("blink_left".to_string(), 0.7), ("jaw".to_string(), 0.2)]);
        let c = with_blinks(&proto, &base, [0.5, 0.25]).unwrap();
        assert_eq!(c["blink_left"], 1.0);
        assert_eq!(c["blink_right"], 0.25);
        assert_eq!(c["jaw"], 0.2);
        // The left eye's blink moves the left eye's lid (the subject's left: +x).
        let lm = rig.landmarks68.as_ref().unwrap();
        let shut = blinked(&proto, [1.0, 0.0]);
        let moved = |l: usize| {
            shut.positions[lm[l] as usize].distance(proto.framed.positions[lm[l] as usize])
        };
        assert!(
            moved(43) > 0.1 * moved(42).max(1e-3) && moved(43) > 1e-3,
            "{}",
            moved(43)
        );
        assert!(moved(37) < 1e-12, "the right lid moved {}", moved(37));
        assert!(proto.framed.positions[lm[43] as usize].x > 0.0);
    }

    #[test]
    fn a_rig_without_blinks_has_no_eye_to_shut() {
        let mut p = builtin_prototype();
        p.rig.tags.retain(|t| t.kind != TagKind::Blink);
        let proto = PreparedPrototype::new(&p, RbfOptions::default()).unwrap();
        assert_eq!(with_blinks(&proto, &BTreeMap::new(), [0.5, 0.0]), None);
        assert!(with_blinks(&proto, &BTreeMap::new(), [0.0, 0.0]).is_some());
        // Nor is any tried: a rig from before blinks registers nothing again, however far
        // apart an eye lies.
        let wink = blinked(&prepared(), [1.0, 0.0]);
        let m = SurfaceMatcher::new(&wink).unwrap();
        let trial = try_shut(
            &proto,
            &proto.framed.positions,
            (&wink, &m),
            &BTreeMap::new(),
            0.0,
            |_| panic!("registered again"),
        );
        assert!(matches!(trial, Ok(None)));
        let mut p = builtin_prototype();
        p.rig.landmarks68 = None;
        let proto = PreparedPrototype::new(&p, RbfOptions::default()).unwrap();
        let m = SurfaceMatcher::new(&proto.framed).unwrap();
        assert_eq!(
            eye_gaps(&proto, &proto.framed.positions, &proto.framed, &m),
            None
        );
    }

    #[test]
    fn an_open_template_on_a_shut_eye_leaves_a_gap_there_and_only_there() {
        let proto = prepared();
        let gaps = |registered: &TriMesh, target: &TriMesh| {
            let m = SurfaceMatcher::new(target).unwrap();
            eye_gaps(&proto, &registered.positions, target, &m).unwrap()
        };
        let open = &proto.framed;
        let own = gaps(open, open);
        assert!(own.iter().all(|&g| g < 1e-9), "{own:?}");
        // The left eye shut on the target, the registration open: the left eye's gap
        // over the line, the right one's nothing.
        let wink = blinked(&proto, [1.0, 0.0]);
        let [l, r] = gaps(open, &wink);
        eprintln!("open on a wink: left {l:.4}, right {r:.4}");
        assert!(l > GAP_TRIGGER, "left {l}");
        assert!(r < 1e-9, "right {r}");
        // Half shut, less: the gap grows with the blink.
        let [h, _] = gaps(open, &blinked(&proto, [0.5, 0.0]));
        assert!(h > 0.2 * l && h < l, "half {h}, full {l}");
        // Both ways: a shut registration on an open eye leaves one too.
        let [s, _] = gaps(&wink, open);
        assert!(s > GAP_TRIGGER, "shut on open {s}");
        // A share of the eye's width: the same on both meshes moved and scaled.
        let moved = Similarity {
            rotation: glam::DMat3::from_rotation_y(0.3),
            scale: 2.5,
            translation: DVec3::new(3.0, -1.0, 7.0),
        };
        let [lf, _] = gaps(&moved.apply_mesh(open), &moved.apply_mesh(&wink));
        assert!((lf - l).abs() < 1e-6 * l, "{lf} vs {l}");
    }

    #[test]
    fn a_blink_moves_nothing_away_from_the_eyes_and_a_slide_does() {
        let proto = prepared();
        let open = &proto.framed.positions;
        assert_eq!(moved_away(&proto, open, open), Some(0.0));
        // Both eyes shut: only their lids move, all within 1.5 eye widths.
        let shut = blinked(&proto, [1.0, 1.0]);
        let away = moved_away(&proto, open, &shut.positions).unwrap();
        assert!(away < 1e-12, "{away}");
        // The whole head slid by a tenth of an eye's width: a tenth.
        let lm = proto.prototype.rig.landmarks68.as_ref().unwrap();
        let width = open[lm[42] as usize].distance(open[lm[45] as usize]);
        let slid: Vec<DVec3> = open
            .iter()
            .map(|&p| p + DVec3::new(0.0, 0.1 * width, 0.0))
            .collect();
        let away = moved_away(&proto, open, &slid).unwrap();
        assert!((away - 0.1).abs() < 0.01, "{away}");
        assert!(away > MOVED_AWAY);
    }
}
