//! Axes a head's shape leaves open, chosen by laying the prototype over the head each
//! way (`choose_axes`): a head open at the crown as well as at the neck, one without its
//! neck, a face-only scan; each in other conventions than the frame's, and a whole head
//! costs no trial.

use std::path::Path;

use facemorph::fit::{PreparedPrototype, choose_axes};
use facemorph::mesh::{Axis, AxisConvention, FoundAxes, TriMesh, axes_candidates, resolve_axes};
use glam::DVec3;

use crate::support::{compact, warped_case as case};

/// The triangles of the warped target (frame: +Y up, +Z front) whose corners all pass
/// `keep`, given the target's box, as a mesh in `convention`.
fn cut(keep: impl Fn(DVec3, DVec3, DVec3) -> bool, convention: AxisConvention) -> TriMesh {
    let (_, t) = case();
    let m = &t.mesh;
    let b = m.bbox();
    let kept: Vec<[u32; 3]> = (m.triangles.iter())
        .filter(|tri| {
            tri.iter()
                .all(|&v| keep(m.positions[v as usize], b.min, b.max))
        })
        .copied()
        .collect();
    let c = compact(m, kept);
    let to_mesh = convention.rotation().transpose();
    TriMesh::new(
        c.positions.iter().map(|q| to_mesh * *q).collect(),
        c.triangles,
    )
}

fn chosen(mesh: &TriMesh) -> FoundAxes {
    let (p, _) = case();
    let path = Path::new("cut.obj");
    let candidates = axes_candidates(mesh, None, None, path).unwrap();
    let prepared = PreparedPrototype::new(p, Default::default()).unwrap();
    let found = choose_axes(mesh, &prepared, candidates, path).unwrap();
    eprintln!("{}: {:?}", found.how, found.trials);
    found
}

const CONVENTIONS: [AxisConvention; 2] = [
    AxisConvention {
        up: Axis::PosY,
        front: Axis::PosZ,
    },
    AxisConvention {
        up: Axis::NegZ,
        front: Axis::PosX,
    },
];

#[test]
fn a_head_open_at_the_crown_and_the_neck_is_fitted_the_right_way_up() {
    // Hair not captured: the top 12% of the head's height gone, so both ends are open.
    for c in CONVENTIONS {
        let mesh = cut(|p, lo, hi| p.y < hi.y - 0.12 * (hi.y - lo.y), c);
        let candidates = axes_candidates(&mesh, None, None, Path::new("cut.obj")).unwrap();
        assert!(
            !candidates.others.is_empty(),
            "the cues are unsure: {}",
            candidates.why
        );
        let found = chosen(&mesh);
        assert_eq!(found.convention(), c, "{}", found.how);
        let flipped = found
            .trials
            .iter()
            .find(|t| t.up != c.up && t.front == c.front);
        assert!(
            flipped.is_some(),
            "upside down was tried: {:?}",
            found.trials
        );
    }
}

#[test]
fn a_head_without_its_neck_is_fitted_the_right_way_up() {
    // Cut at 40% of the height: the rest is deeper than it is tall, so the shape cues
    // take its depth for its height, and the prototype laid over it must say which way
    // is up (it fits badly both ways along the depth, so every way is tried).
    for c in CONVENTIONS {
        let mesh = cut(|p, lo, hi| p.y > lo.y + 0.4 * (hi.y - lo.y), c);
        let cues = resolve_axes(&mesh, None, None, Path::new("cut.obj")).unwrap();
        assert_ne!(cues.up, c.up, "the cues alone get it wrong");
        let found = chosen(&mesh);
        assert_eq!(found.convention(), c, "{}", found.how);
        let (best, next) = best_two(&found);
        assert!(best < 0.5 * next, "misfits {best} and {next}");
    }
}

#[test]
fn a_face_only_scan_is_fitted_the_right_way_up_without_flags() {
    // The front quarter of the depth: its rim marks no neck.
    for c in CONVENTIONS {
        let mesh = cut(|p, lo, hi| p.z > hi.z - 0.25 * (hi.z - lo.z), c);
        assert!(resolve_axes(&mesh, None, None, Path::new("cut.obj")).is_err());
        let found = chosen(&mesh);
        assert_eq!(found.convention(), c, "{}", found.how);
    }
}

#[test]
fn a_front_half_is_checked_upside_down_and_kept_the_right_way_up() {
    // The cut's rim opens its top as the neck opens its bottom: the cues are right, and
    // the one other way tried (upside down) fits far worse.
    for c in CONVENTIONS {
        let mesh = cut(|p, lo, hi| p.z > 0.5 * (lo.z + hi.z), c);
        let candidates = axes_candidates(&mesh, None, None, Path::new("cut.obj")).unwrap();
        assert_eq!(candidates.found.as_ref().unwrap().convention(), c);
        assert_eq!(candidates.others.len(), 1, "{}", candidates.why);
        let found = chosen(&mesh);
        assert_eq!(found.convention(), c, "{}", found.how);
        assert_eq!(found.trials.len(), 2);
        assert!(found.trials[0].misfit < 0.5 * found.trials[1].misfit);
    }
}

#[test]
fn a_whole_head_is_not_laid_over_more_than_once() {
    let c = CONVENTIONS[1];
    let mesh = cut(|_, _, _| true, c);
    let candidates = axes_candidates(&mesh, None, None, Path::new("whole.obj")).unwrap();
    assert!(candidates.others.is_empty(), "{}", candidates.why);
    assert_eq!(candidates.found.unwrap().convention(), c);
}

/// The lowest two misfits among a choice's trials.
fn best_two(found: &FoundAxes) -> (f64, f64) {
    let mut m: Vec<f64> = found.trials.iter().map(|t| t.misfit).collect();
    m.sort_by(f64::total_cmp);
    (m[0], m[1])
}

#[test]
fn a_head_that_lacks_one_side_is_fitted_the_right_way_round() {
    // 40% of its width gone on one side: not mirror-symmetric about its midplane, so the
    // front cue is wrong, every way up with that front fits badly, and the other fronts
    // are tried too.
    for c in CONVENTIONS {
        let mesh = cut(|p, lo, hi| p.x > lo.x + 0.4 * (hi.x - lo.x), c);
        let found = chosen(&mesh);
        assert_eq!(found.convention(), c, "{}", found.how);
        // Taken over the cues' answer (the first trial) by the margin, after every front.
        let (best, cues) = (best_two(&found).0, found.trials[0]);
        assert_ne!(cues.front, c.front, "the cues alone get the front wrong");
        assert!(
            best < 0.5 * cues.misfit,
            "misfits {best} and {}",
            cues.misfit
        );
        assert!(found.trials.len() > 12, "{} ways tried", found.trials.len());
    }
}

#[test]
fn a_head_bowed_on_its_neck_tries_only_its_two_fronts() {
    // Bowed 15° (chin down) above the neck's top, blended to none at its foot: the
    // forehead then lies where the nose would, so the front's cue finds the two ends of
    // the depth alike, while the up's cues (the neck's opening) still hold. The two signs
    // of the depth are tried, not every way up (18 ways, 5 s a fit, before).
    for c in CONVENTIONS {
        let mesh = bowed(15.0, c);
        let candidates = axes_candidates(&mesh, None, None, Path::new("bowed.obj")).unwrap();
        assert!(
            candidates.found.is_none(),
            "the cues are unsure of the front"
        );
        assert!(candidates.front_sign_only, "{}", candidates.why);
        assert_eq!(candidates.others.len(), 2);
        assert!(candidates.others.iter().all(|o| o.up == c.up));
        let found = chosen(&mesh);
        assert_eq!(found.convention(), c, "{}", found.how);
        assert_eq!(found.trials.len(), 2, "{:?}", found.trials);
        let (best, next) = best_two(&found);
        assert!(best < 0.5 * next, "misfits {best} and {next}");
    }
}

/// The warped target bowed by `degrees` about the left-right axis through a pivot 40%
/// up its height, all of it above the pivot turned and none at its foot (smoothly
/// between), as a mesh in `convention`.
fn bowed(degrees: f64, convention: AxisConvention) -> TriMesh {
    let whole = cut(
        |_, _, _| true,
        AxisConvention::new(Axis::PosY, Axis::PosZ).unwrap(),
    );
    let b = whole.bbox();
    let h = b.max.y - b.min.y;
    let pivot = DVec3::new(0.0, b.min.y + 0.4 * h, 0.5 * (b.min.z + b.max.z));
    let (foot, top) = (b.min.y + 0.1 * h, pivot.y - 0.03 * h);
    let to_mesh = convention.rotation().transpose();
    let positions = (whole.positions.iter())
        .map(|&p| {
            let t = ((p.y - foot) / (top - foot)).clamp(0.0, 1.0);
            let turn =
                glam::DQuat::from_rotation_x((degrees * t * t * (3.0 - 2.0 * t)).to_radians());
            to_mesh * (pivot + turn * (p - pivot))
        })
        .collect();
    TriMesh::new(positions, whole.triangles.clone())
}
