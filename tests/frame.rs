//! The head frame: a head in another convention and unit comes back to the frame, and
//! frame results go back to its own coordinates.

use std::path::Path;

use facemorph::mesh::{Axis, AxisConvention, HeadFrame, REFERENCE_HEIGHT, Similarity};
use facemorph::rig::prototype::builtin_head;
use glam::{DMat3, DVec3};

#[test]
fn a_z_up_millimetre_head_comes_back_to_the_frame_and_returns_to_its_own_coordinates() {
    let head = &builtin_head().mesh;
    let reference = HeadFrame::fit(head, AxisConvention::default(), Path::new("builtin")).unwrap();
    let framed = reference.to_frame_mesh(head);

    // The same head as a Z-up scanner in millimetres would give it: up = +z, front = -y,
    // ×10, moved off-centre.
    let scan_conv = AxisConvention::new(Axis::PosZ, Axis::NegY).unwrap();
    let to_scan = Similarity {
        rotation: scan_conv.rotation().transpose(),
        scale: 10.0,
        translation: DVec3::new(120.0, -45.0, 800.0),
    };
    let scan = head.transformed(&to_scan);
    // Sanity: in the scan, the top of the head is along +z and the face along −y.
    let top = head.positions.iter().map(|p| p.y).fold(f64::MIN, f64::max);
    let top_scan = scan.positions.iter().map(|p| p.z).fold(f64::MIN, f64::max);
    assert!((top_scan - (10.0 * top + 800.0)).abs() < 1e-9);

    let frame = HeadFrame::fit(&scan, scan_conv, Path::new("scan")).unwrap();
    let scan_framed = frame.to_frame_mesh(&scan);
    let worst = framed
        .positions
        .iter()
        .zip(&scan_framed.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-9,
        "framed scan differs from the framed head by {worst}"
    );
    assert!((scan_framed.bbox().size().y - REFERENCE_HEIGHT).abs() < 1e-9);
    assert!((frame.to_frame.scale * 10.0 - reference.to_frame.scale).abs() < 1e-12);

    let back = frame.from_frame_mesh(&scan_framed);
    let worst = back
        .positions
        .iter()
        .zip(&scan.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-9 * 1000.0,
        "round trip to scan coordinates is off by {worst} mm"
    );
}

#[test]
fn every_convention_is_a_proper_rotation_taking_up_and_front_home() {
    let axes = Axis::ALL;
    let mut count = 0;
    for up in axes {
        for front in axes {
            let Ok(c) = AxisConvention::new(up, front) else {
                assert_eq!(up.vector().dot(front.vector()).abs(), 1.0);
                continue;
            };
            let r: DMat3 = c.rotation();
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            assert!((r * up.vector() - DVec3::Y).length() < 1e-12);
            assert!((r * front.vector() - DVec3::Z).length() < 1e-12);
            count += 1;
        }
    }
    assert_eq!(count, 24);
}

#[test]
fn similarity_inverse_and_composition_agree() {
    let s = Similarity {
        rotation: AxisConvention::new(Axis::NegX, Axis::PosY)
            .unwrap()
            .rotation(),
        scale: 0.001,
        translation: DVec3::new(1.0, 2.0, 3.0),
    };
    let p = DVec3::new(-3.5, 7.25, 0.125);
    assert!((s.inverse().apply(s.apply(p)) - p).length() < 1e-12);
    assert!((s.after(&s.inverse()).apply(p) - p).length() < 1e-12);
    let two = s.after(&s);
    assert!((two.apply(p) - s.apply(s.apply(p))).length() < 1e-12);
}

#[test]
fn axis_names_parse_and_bad_ones_are_explained() {
    assert_eq!("-Z".parse::<Axis>().unwrap(), Axis::NegZ);
    assert_eq!("y".parse::<Axis>().unwrap(), Axis::PosY);
    let e = "up".parse::<Axis>().unwrap_err().to_string();
    assert!(e.contains("'up'") && e.contains("+x"), "{e}");
    let e = AxisConvention::new(Axis::PosY, Axis::NegY)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not perpendicular"), "{e}");
}
