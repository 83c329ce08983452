//! Detection of the easy feature points: where they should be on the built-in head and
//! the ICT heads, robust to units, tilt, a bust below the neck and resolution, and a
//! clear refusal for a mesh that is not a head in the frame.

use facemorph::detect::{DetectError, detect_head_points};
use facemorph::mesh::{LoadOptions, Similarity, TriMesh, load_obj};
use facemorph::rig::prototype::{BuiltinHead, GridParams, builtin_head};
use glam::{DMat3, DVec3};

use crate::support::ict_dir;

fn landmark(head: &BuiltinHead, i: usize) -> DVec3 {
    head.mesh.positions[head.landmarks[i] as usize]
}

#[test]
fn points_on_the_builtin_head_are_where_they_belong() {
    let head = builtin_head();
    let p = detect_head_points(&head.mesh).unwrap();
    assert_eq!(
        p.nose_tip,
        landmark(head, 30),
        "the nose tip is the front-most point"
    );
    assert!(
        p.chin.distance(landmark(head, 8)) < 1.0,
        "chin {} vs landmark 8 {}",
        p.chin,
        landmark(head, 8)
    );
    assert!(
        (14.0..16.5).contains(&p.breadth),
        "skull breadth {}",
        p.breadth
    );
    assert!(p.top_of_head.y > 10.5 && p.top_of_head.x.abs() < 1e-9);
    assert!(p.left_extreme.x > 7.0 && p.right_extreme.x < -7.0);
    assert!(
        (p.left_extreme.x + p.right_extreme.x).abs() < 1e-9,
        "mirror-symmetric head, symmetric extremes"
    );
    assert!(p.back_of_head.z < -8.5);
}

fn transformed(m: &TriMesh, s: &Similarity) -> TriMesh {
    m.transformed(s)
}

#[test]
fn detection_follows_the_head_through_units_tilt_resolution_and_a_bust() {
    let head = builtin_head();
    let base = detect_head_points(&head.mesh).unwrap();
    // Millimetres and moved: the same points, scaled.
    let s = Similarity {
        rotation: DMat3::IDENTITY,
        scale: 10.0,
        translation: DVec3::new(5.0, -30.0, 12.0),
    };
    let p = detect_head_points(&transformed(&head.mesh, &s)).unwrap();
    assert!(p.nose_tip.distance(s.apply(base.nose_tip)) < 1e-6);
    assert!((p.breadth - 10.0 * base.breadth).abs() < 1e-6);
    // A few degrees of tilt (pitch and roll): within a few millimetres.
    let tilt = Similarity {
        rotation: DMat3::from_rotation_x(4f64.to_radians())
            * DMat3::from_rotation_z(3f64.to_radians()),
        ..Similarity::IDENTITY
    };
    let p = detect_head_points(&transformed(&head.mesh, &tilt)).unwrap();
    for (a, b, what) in [
        (p.nose_tip, tilt.apply(base.nose_tip), "nose"),
        (p.chin, tilt.apply(base.chin), "chin"),
    ] {
        assert!(
            a.distance(b) < 0.5,
            "{what} moved {} cm under a 4° tilt",
            a.distance(b)
        );
    }
    // Another resolution: the head remeshed on a coarser grid.
    let coarse = BuiltinHead::build(&GridParams {
        columns: 48,
        head_rows: 26,
        ..GridParams::default()
    });
    let p = detect_head_points(&coarse.mesh).unwrap();
    assert!(
        p.nose_tip.distance(base.nose_tip) < 0.3 && p.chin.distance(base.chin) < 0.8,
        "{} {}",
        p.nose_tip,
        p.chin
    );
    // A bust: wide shoulders below the neck must not change the head's points.
    let mut bust = head.mesh.clone();
    let shoulders = coarse.mesh.transformed(&Similarity {
        rotation: DMat3::from_diagonal(DVec3::new(2.6, 0.6, 1.3)),
        scale: 1.0,
        translation: DVec3::new(0.0, -30.0, -1.0),
    });
    let off = bust.positions.len() as u32;
    bust.positions.extend(shoulders.positions);
    bust.triangles
        .extend(shoulders.triangles.iter().map(|t| t.map(|v| v + off)));
    let p = detect_head_points(&bust).unwrap();
    assert!(
        (p.breadth - base.breadth).abs() < 1e-9,
        "breadth {} vs {}",
        p.breadth,
        base.breadth
    );
    assert_eq!(p.nose_tip, base.nose_tip);
    assert_eq!(p.chin, base.chin);
}

#[test]
fn a_head_in_the_wrong_frame_is_refused_with_the_reason() {
    let head = builtin_head();
    // Facing backwards (front axis wrong).
    let back = Similarity {
        rotation: DMat3::from_rotation_y(std::f64::consts::PI),
        ..Similarity::IDENTITY
    };
    let e = detect_head_points(&transformed(&head.mesh, &back)).unwrap_err();
    assert!(matches!(e, DetectError::NoNose { .. }), "{e}");
    assert!(e.to_string().contains("--front"), "{e}");
    // Upside down (up axis wrong).
    let flip = Similarity {
        rotation: DMat3::from_rotation_x(std::f64::consts::PI),
        ..Similarity::IDENTITY
    };
    let e = detect_head_points(&transformed(&head.mesh, &flip)).unwrap_err();
    assert!(
        e.to_string().contains("--up") || e.to_string().contains("--front"),
        "{e}"
    );
    // A box is no head.
    let cube = TriMesh::new(
        vec![
            DVec3::new(-1.0, -1.0, -1.0),
            DVec3::new(1.0, -1.0, -1.0),
            DVec3::new(1.0, 1.0, -1.0),
            DVec3::new(-1.0, 1.0, -1.0),
            DVec3::new(-1.0, -1.0, 1.0),
            DVec3::new(1.0, -1.0, 1.0),
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(-1.0, 1.0, 1.0),
        ],
        vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [2, 3, 7],
            [2, 7, 6],
            [1, 2, 6],
            [1, 6, 5],
            [0, 4, 7],
            [0, 7, 3],
        ],
    );
    assert!(detect_head_points(&cube).is_err());
}

#[test]
fn ict_heads_with_holes_and_shoulders_detect_consistently() {
    let Some(dir) = ict_dir() else { return };
    let lm = std::fs::read_to_string(dir.join("landmarks68.csv")).unwrap();
    let nose_head_vertex: usize = lm
        .lines()
        .nth(31)
        .unwrap()
        .split(',')
        .nth(2)
        .unwrap()
        .parse()
        .unwrap();
    for k in 0..8 {
        let (t, _) = load_obj(
            &dir.join(format!("targets/identity_0{k}.obj")),
            &LoadOptions::default(),
        )
        .unwrap();
        let p = detect_head_points(&t).unwrap();
        // The detected nose tip (the front-most point) is within 8 mm of the nose-tip
        // landmark (pronasale), which sits higher on a drooping tip.
        let truth = t.positions[nose_head_vertex];
        assert!(
            p.nose_tip.distance(truth) < 0.8,
            "identity_0{k}: nose tip {} vs {truth}",
            p.nose_tip
        );
        assert!(
            (13.0..19.0).contains(&p.breadth),
            "identity_0{k}: breadth {} cm",
            p.breadth
        );
    }
}

#[test]
fn a_flat_nose_is_refused_alone_and_accepted_once_laid_over_the_prototype() {
    use facemorph::detect::detect_head_points_partial;
    let head = builtin_head();
    let full = detect_head_points(&head.mesh).unwrap();
    // Squashed front to back: the nose sticks out 0.4 times as far (about 0.08
    // breadths), as on the widest ICT identities.
    let z_mid = head.mesh.bbox().center().z;
    let flat = TriMesh::new(
        (head.mesh.positions.iter())
            .map(|p| DVec3::new(p.x, p.y, z_mid + 0.4 * (p.z - z_mid)))
            .collect(),
        head.mesh.triangles.clone(),
    );
    let e = detect_head_points(&flat).unwrap_err();
    assert!(
        matches!(e, DetectError::NoNose { protrusion } if protrusion > 0.05),
        "{e}"
    );
    let e = detect_head_points_partial(&flat, &full, false).unwrap_err();
    assert!(matches!(e, DetectError::NoNose { .. }), "{e}");
    let p = detect_head_points_partial(&flat, &full, true).unwrap();
    assert_eq!(p.missing, [false; 6]);
    assert!(
        (p.nose_tip.x - full.nose_tip.x).abs() < 1e-9
            && (p.nose_tip.y - full.nose_tip.y).abs() < 1e-9
    );
}

#[test]
fn a_front_half_head_has_no_back_and_says_so() {
    use facemorph::detect::detect_head_points_partial;
    let head = builtin_head();
    let full = detect_head_points(&head.mesh).unwrap();
    assert_eq!(full.missing, [false; 6]);
    // The front half: triangles wholly in front of the box's middle.
    let b = head.mesh.bbox();
    let mid = 0.5 * (b.min.z + b.max.z);
    let front = TriMesh::new(
        head.mesh.positions.clone(),
        (head.mesh.triangles.iter())
            .filter(|t| t.iter().all(|&v| head.mesh.positions[v as usize].z > mid))
            .copied()
            .collect(),
    );
    let strict = detect_head_points(&front).unwrap_err().to_string();
    assert!(strict.contains("back of the head"), "{strict}");
    // With a fallback, the back comes from it and is marked; the rest is found as on
    // the whole head.
    let fallback = facemorph::detect::HeadPoints {
        back_of_head: DVec3::new(0.0, 1.0, -9.0),
        ..full
    };
    let p = detect_head_points_partial(&front, &fallback, true).unwrap();
    assert_eq!(p.missing, [false, false, false, false, false, true]);
    assert_eq!(p.back_of_head, fallback.back_of_head);
    assert_eq!(p.nose_tip, full.nose_tip);
    assert!(p.chin.distance(full.chin) < 1e-9);
    assert!(
        (p.breadth / full.breadth - 1.0).abs() < 0.05,
        "breadth {} vs {}",
        p.breadth,
        full.breadth
    );
}
