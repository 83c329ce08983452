//! Muscles and expressions on the built-in head (exactly mirror-symmetric, landmarks
//! known): what each moves and which way, symmetry, the jaw, and muscles carried to a
//! fitted face.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use facemorph::muscle::{MuscleError, deform, expression, linear_displacement};
use facemorph::rig::prototype::{BuiltinHead, builtin_head, builtin_prototype};
use facemorph::rig::{Muscle, Prototype};
use glam::DVec3;

fn case() -> &'static (Prototype, &'static BuiltinHead) {
    static CASE: OnceLock<(Prototype, &'static BuiltinHead)> = OnceLock::new();
    CASE.get_or_init(|| (builtin_prototype(), builtin_head()))
}

fn pose(name: &str, intensity: f64) -> Vec<DVec3> {
    let (p, _) = case();
    let e = expression(&p.rig, name).unwrap();
    deform(&p.mesh.positions, &p.rig, &e.contractions, intensity).unwrap()
}

fn one(name: &str, k: f64) -> BTreeMap<String, f64> {
    [(name.to_string(), k)].into_iter().collect()
}

/// Landmark `l`'s position in `positions`.
fn lm(positions: &[DVec3], l: usize) -> DVec3 {
    positions[case().1.landmarks[l] as usize]
}

#[test]
fn the_standard_set_is_placed_with_six_expressions_and_a_blink() {
    let (p, _) = case();
    for m in [
        "zygomatic_major",
        "zygomatic_minor",
        "levator_labii_superioris",
        "levator_labii_alaeque_nasi",
        "depressor_anguli_oris",
        "depressor_labii_inferioris",
        "mentalis",
        "risorius",
        "frontalis_inner",
        "frontalis_outer",
        "corrugator",
        "orbicularis_oculi",
    ] {
        for side in ["left", "right"] {
            let name = format!("{m}_{side}");
            assert!(p.rig.muscles.iter().any(|x| x.name() == name), "{name}");
        }
    }
    assert!(p.rig.muscles.iter().any(|x| x.name() == "orbicularis_oris"));
    let names: Vec<&str> = p.rig.expressions.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "happiness",
            "sadness",
            "surprise",
            "fear",
            "anger",
            "disgust",
            "blink"
        ]
    );
}

#[test]
fn zero_contraction_changes_nothing() {
    let (p, _) = case();
    let e = expression(&p.rig, "fear").unwrap();
    let out = deform(&p.mesh.positions, &p.rig, &e.contractions, 0.0).unwrap();
    assert_eq!(out, p.mesh.positions);
    let zero: BTreeMap<String, f64> = e.contractions.keys().map(|k| (k.clone(), 0.0)).collect();
    assert_eq!(
        deform(&p.mesh.positions, &p.rig, &zero, 1.0).unwrap(),
        p.mesh.positions
    );
}

#[test]
fn a_linear_muscle_moves_only_its_zone_and_towards_its_attachment() {
    let (p, _) = case();
    let Some(Muscle::Linear {
        attachment,
        falloff_end,
        ..
    }) = p
        .rig
        .muscles
        .iter()
        .find(|m| m.name() == "zygomatic_major_left")
    else {
        panic!("no zygomatic_major_left");
    };
    let a = DVec3::from_array(*attachment);
    let out = deform(
        &p.mesh.positions,
        &p.rig,
        &one("zygomatic_major_left", 1.0),
        1.0,
    )
    .unwrap();
    let mut moved = 0;
    for (v, (o, r)) in out.iter().zip(&p.mesh.positions).enumerate() {
        let d = *o - *r;
        if d == DVec3::ZERO {
            continue;
        }
        moved += 1;
        assert!(
            r.distance(a) < *falloff_end,
            "vertex {v} outside the zone moved"
        );
        assert!(
            d.dot(a - *r) > 0.0,
            "vertex {v} moved away from the attachment"
        );
        assert!(o.distance(a) < r.distance(a), "vertex {v}");
    }
    assert!(moved > 20, "only {moved} vertices moved");
    // The mouth corner is among them, by more than 2 mm.
    let c = lm(&out, 54) - lm(&p.mesh.positions, 54);
    assert!(c.length() > 0.2, "corner moved {c}");
    // The free function agrees with the rig's use of it.
    assert_eq!(
        linear_displacement(a + DVec3::X, a, a + DVec3::Y, 40.0, 1.0, 2.0, 1.0),
        DVec3::ZERO
    );
}

#[test]
fn happiness_raises_and_widens_the_mouth_corners_and_sadness_lowers_them() {
    let (p, _) = case();
    let rest = &p.mesh.positions;
    let happy = pose("happiness", 1.0);
    let sad = pose("sadness", 1.0);
    let width = |q: &[DVec3]| lm(q, 54).x - lm(q, 48).x;
    for corner in [48, 54] {
        let up = lm(&happy, corner).y - lm(rest, corner).y;
        assert!(up > 0.15, "happiness: corner {corner} rose by {up}");
        let down = lm(&sad, corner).y - lm(rest, corner).y;
        assert!(down < -0.1, "sadness: corner {corner} moved by {down}");
    }
    assert!(
        width(&happy) > width(rest) + 0.1,
        "{} vs {}",
        width(&happy),
        width(rest)
    );
    // Half the intensity, a smaller smile.
    let half = pose("happiness", 0.5);
    assert!(lm(&half, 54).y - lm(rest, 54).y < lm(&happy, 54).y - lm(rest, 54).y);
}

#[test]
fn paired_muscles_give_mirror_symmetric_expressions_on_a_symmetric_head() {
    let (p, head) = case();
    let rest = &p.mesh.positions;
    for name in [
        "happiness",
        "sadness",
        "surprise",
        "fear",
        "anger",
        "disgust",
    ] {
        let out = pose(name, 1.0);
        let mut worst: f64 = 0.0;
        for v in 0..rest.len() {
            let d = out[v] - rest[v];
            let w = head.mirror[v] as usize;
            let dm = out[w] - rest[w];
            worst = worst.max((d - DVec3::new(-dm.x, dm.y, dm.z)).length());
        }
        assert!(worst < 1e-9, "{name}: mirror mismatch {worst}");
    }
}

#[test]
fn opening_the_jaw_parts_the_lips_and_lowers_the_chin() {
    let (p, _) = case();
    let rest = &p.mesh.positions;
    let out = deform(rest, &p.rig, &one("jaw", 1.0), 1.0).unwrap();
    let gap = |q: &[DVec3]| lm(q, 62).y - lm(q, 66).y;
    assert!(
        gap(&out) > gap(rest) + 0.5,
        "{} vs {}",
        gap(&out),
        gap(rest)
    );
    assert!(lm(&out, 8).y < lm(rest, 8).y - 1.0, "chin");
    // The upper lip and the eyes stay.
    for l in [51, 36, 45] {
        assert!(
            lm(&out, l).distance(lm(rest, l)) < 0.05,
            "landmark {l} moved"
        );
    }
}

/// How far (degrees, about `rig`'s blink tag's pivot) the upper lid's edge is from the
/// lower lid's, in `q`, for the eye on `side`.
fn lid_gap(q: &[DVec3], rig: &facemorph::rig::Rig, side: &str) -> f64 {
    let tag = rig.tags.iter().find(|t| t.name == format!("blink_{side}"));
    let (up, down) = if side == "left" {
        ([43, 44], [47, 46])
    } else {
        ([38, 37], [40, 41])
    };
    facemorph::muscle::closing_deg(
        &up.map(|l| lm(q, l)),
        &down.map(|l| lm(q, l)),
        &tag.expect("a blink tag").pivot,
    )
}

#[test]
fn a_blink_lays_each_upper_lid_on_the_lower_one_and_half_a_blink_goes_halfway() {
    let (p, head) = case();
    let rest = &p.mesh.positions;
    for side in ["left", "right"] {
        let name = format!("blink_{side}");
        let tag = p.rig.tags.iter().find(|t| t.name == name).unwrap();
        let open = lid_gap(rest, &p.rig, side);
        assert!(open > 10.0 && open < 60.0, "{side} eye open by {open}°");
        assert!((tag.max_deg.unwrap() - open).abs() < 1e-9);
        for (k, left) in [(1.0, 0.0), (0.5, 0.5)] {
            let out = deform(rest, &p.rig, &one(&name, k), 1.0).unwrap();
            let gap = lid_gap(&out, &p.rig, side);
            assert!(
                (gap - left * open).abs() < 0.01 * open,
                "{name} at {k}: the lids {gap}° apart, from {open}°"
            );
            // The lower lid and the other eye stay; the upper lid's edge goes down.
            let other = if side == "left" { 38 } else { 43 };
            let (edge, lower) = if side == "left" { (43, 47) } else { (38, 40) };
            assert_eq!(lm(&out, lower), lm(rest, lower));
            assert_eq!(lm(&out, other), lm(rest, other));
            assert!(lm(&out, edge).y < lm(rest, edge).y - 0.1 * k);
        }
    }
    // Both eyes closed: a mirror image of itself.
    let both: BTreeMap<String, f64> =
        [("blink_left".to_string(), 1.0), ("blink_right".into(), 1.0)]
            .into_iter()
            .collect();
    let out = deform(rest, &p.rig, &both, 1.0).unwrap();
    let worst = (0..rest.len())
        .map(|v| {
            let (d, w) = (out[v] - rest[v], head.mirror[v] as usize);
            let dm = out[w] - rest[w];
            (d - DVec3::new(-dm.x, dm.y, dm.z)).length()
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "blink: mirror mismatch {worst}");
}

#[test]
fn bad_contractions_are_refused_by_name() {
    let (p, _) = case();
    let rest = &p.mesh.positions;
    let e = deform(rest, &p.rig, &one("buccinator", 0.5), 1.0).unwrap_err();
    assert!(
        matches!(e, MuscleError::Unknown(ref n, _) if n == "buccinator"),
        "{e}"
    );
    let e = deform(rest, &p.rig, &one("jaw", f64::NAN), 1.0).unwrap_err();
    assert!(
        e.to_string().contains("jaw") && e.to_string().contains("[0, 1]"),
        "{e}"
    );
    let e = deform(&rest[..10], &p.rig, &one("jaw", 0.5), 1.0).unwrap_err();
    assert!(matches!(e, MuscleError::WrongMesh { .. }), "{e}");
    assert!(expression(&p.rig, "boredom").is_err());
}

#[test]
fn muscles_carried_to_a_fitted_face_move_the_landmarks_the_same_way() {
    use facemorph::eval::Backend;
    use facemorph::fit::{FitParams, fit};
    use facemorph::ga::GaParams;
    use facemorph::mesh::Similarity;
    use facemorph::synthetic::{Warp, synthetic_target};
    let (p, _) = case();
    let t = synthetic_target(&p.mesh, &Warp::default(), &Similarity::IDENTITY);
    let d = FitParams::default();
    let params = FitParams {
        ga: GaParams {
            population: 32,
            generations: 20,
            ..d.ga
        },
        ..d
    };
    let r = fit(p, &t.mesh, &params, &Backend::Cpu, &mut |_| {}).unwrap();
    let morphed = &r.morphed.positions;
    // A blink closes the fitted eyes too: its turn is measured again on the fitted face.
    for side in ["left", "right"] {
        let name = format!("blink_{side}");
        let open = lid_gap(morphed, &r.rig, side);
        let tag = r.rig.tags.iter().find(|t| t.name == name).unwrap();
        assert!((tag.max_deg.unwrap() - open).abs() < 1e-9);
        let closed = deform(morphed, &r.rig, &one(&name, 1.0), 1.0).unwrap();
        let gap = lid_gap(&closed, &r.rig, side);
        assert!(
            gap < 0.01 * open,
            "{name} on the fit: {gap}° of {open}° left"
        );
    }
    for name in ["happiness", "sadness", "surprise", "disgust"] {
        let e = expression(&p.rig, name).unwrap();
        let on_proto = deform(&p.mesh.positions, &p.rig, &e.contractions, 1.0).unwrap();
        let on_fit = deform(morphed, &r.rig, &e.contractions, 1.0).unwrap();
        let mut checked = 0;
        for l in 0..68 {
            // Landmarks that move by over 1 mm: at a zone's rim the two faces may
            // differ in whether a landmark is just inside.
            let a = lm(&on_proto, l) - lm(&p.mesh.positions, l);
            if a.length() < 0.1 {
                continue;
            }
            let b = lm(&on_fit, l) - lm(morphed, l);
            let cos = a.dot(b) / (a.length() * b.length()).max(1e-12);
            assert!(
                cos > 0.9,
                "{name}: landmark {l}: cosine {cos:.3} ({a} vs {b})"
            );
            checked += 1;
        }
        eprintln!("{name}: {checked} landmarks checked");
        assert!(checked >= 2, "{name}: only {checked} landmarks move");
    }
}
