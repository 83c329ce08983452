//! The rig format's validation, and rigging from landmarks on the built-in head and on
//! the ICT prototype: every feature point, region and tag on the side it belongs.

use std::path::Path;

use facemorph::mesh::{LoadOptions, TriMesh, load_obj};
use facemorph::rig::prototype::builtin_prototype;
use facemorph::rig::{
    Detector, Prototype, Rig, RigError, RigOptions, read_landmarks_csv, rig_from_landmarks,
};
use glam::DVec3;

use crate::support::{ict_dir, temp_file};

fn rig_json() -> serde_json::Value {
    serde_json::to_value(builtin_prototype().rig).unwrap()
}

fn parse_err(v: &serde_json::Value) -> String {
    Rig::parse(&v.to_string(), Path::new("bad.rig.json"))
        .expect_err("must be rejected")
        .to_string()
}

#[test]
fn the_builtin_rig_survives_a_save_and_load_with_its_mesh() {
    let proto = builtin_prototype();
    let dir = tempfile::tempdir().unwrap();
    let path = proto.save(dir.path(), "head").unwrap();
    let back = Prototype::load(&path).unwrap();
    assert_eq!(back.rig.mesh, "head.obj");
    assert_eq!(back.rig.feature_points, proto.rig.feature_points);
    assert_eq!(back.rig.tags, proto.rig.tags);
    assert_eq!(back.mesh, proto.mesh);
}

#[test]
fn a_bad_vertex_index_is_rejected_naming_the_field_and_value() {
    let mut v = rig_json();
    v["feature_points"][2]["vertex"] = 999_999.into();
    let e = parse_err(&v);
    assert!(
        e.contains("feature_points[2].vertex")
            && e.contains("999999")
            && e.contains("out of range"),
        "{e}"
    );

    let mut v = rig_json();
    v["regions"][1]["vertices"][0] = 123_456.into();
    let e = parse_err(&v);
    assert!(e.contains("regions[1].vertices[0]"), "{e}");

    let mut v = rig_json();
    v["landmarks68"][67] = 50_000.into();
    assert!(parse_err(&v).contains("landmarks68[67]"));
}

#[test]
fn a_mesh_given_as_the_rig_is_told_apart_from_a_broken_rig() {
    let mesh = "# a prototype's mesh\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let e = Rig::parse(mesh, Path::new("head.obj"))
        .expect_err("an OBJ is no rig")
        .to_string();
    assert!(
        e.starts_with("head.obj: not a rig (JSON)") && e.contains("facemorph rig --mesh"),
        "{e}"
    );
    // A rig whose JSON is broken keeps serde's message alone, with where it broke.
    let text = rig_json().to_string();
    let e = Rig::parse(&text[..text.len() / 2], Path::new("cut.rig.json"))
        .expect_err("half a rig")
        .to_string();
    assert!(
        e.starts_with("cut.rig.json: ") && e.contains("line 1") && !e.contains("not a rig"),
        "{e}"
    );
}

#[test]
fn a_missing_or_unknown_field_is_named() {
    let mut v = rig_json();
    v["feature_points"][0]
        .as_object_mut()
        .unwrap()
        .remove("vertex");
    let e = parse_err(&v);
    assert!(e.contains("missing field `vertex`"), "{e}");

    let mut v = rig_json();
    v.as_object_mut().unwrap().remove("feature_points");
    assert!(parse_err(&v).contains("missing field `feature_points`"));

    let mut v = rig_json();
    v["tags"][0]["pivit"] = serde_json::json!({});
    let e = parse_err(&v);
    assert!(e.contains("unknown field `pivit`"), "{e}");
}

#[test]
fn bad_values_are_explained() {
    let mut v = rig_json();
    v["tags"][0]["weights"][0] = 1.5.into();
    assert!(parse_err(&v).contains("tags[0].weights[0]"));

    let mut v = rig_json();
    v["tags"][0]["weights"].as_array_mut().unwrap().pop();
    assert!(parse_err(&v).contains("one per vertex"));

    let mut v = rig_json();
    v["feature_points"][1]["name"] = v["feature_points"][0]["name"].clone();
    assert!(parse_err(&v).contains("unique"));

    let mut v = rig_json();
    v["frame"]["front"] = "-y".into();
    assert!(parse_err(&v).contains("not perpendicular"));

    let mut v = rig_json();
    v["format"] = "something-else".into();
    assert!(parse_err(&v).contains("format"));

    // Version 1 (before blinks) still reads; a version this build does not know is
    // refused with what to do.
    let mut v = rig_json();
    assert_eq!(v["version"], 2);
    v["version"] = 1.into();
    v["tags"]
        .as_array_mut()
        .unwrap()
        .retain(|t| t["kind"] != "blink");
    v["expressions"]
        .as_array_mut()
        .unwrap()
        .retain(|e| e["name"] != "blink");
    let old = Rig::parse(&v.to_string(), Path::new("v1.rig.json")).unwrap();
    assert_eq!(old.tags.len(), 5);
    for version in [0, 3] {
        let mut v = rig_json();
        v["version"] = version.into();
        let e = parse_err(&v);
        assert!(e.contains("reads versions 1 to 2"), "{version}: {e}");
    }
    // A newer rig with a kind of tag this build does not know: said by its version.
    let mut v = rig_json();
    v["version"] = 3.into();
    v["tags"][0]["kind"] = "wink".into();
    let e = parse_err(&v);
    assert!(
        e.contains("version") && e.contains("a newer facemorph"),
        "{e}"
    );

    // A blink needs its closing turn, and a turn lies in (0, 90] degrees.
    let mut v = rig_json();
    let blink = (v["tags"].as_array().unwrap().iter())
        .position(|t| t["kind"] == "blink")
        .expect("a blink tag");
    v["tags"][blink].as_object_mut().unwrap().remove("max_deg");
    let e = parse_err(&v);
    assert!(
        e.contains(&format!("tags[{blink}].max_deg")) && e.contains("closes"),
        "{e}"
    );
    for bad in [0.0, -5.0, 120.0] {
        let mut v = rig_json();
        v["tags"][0]["max_deg"] = bad.into();
        let e = parse_err(&v);
        assert!(
            e.contains("tags[0].max_deg") && e.contains("(0, 90]"),
            "{bad}: {e}"
        );
    }
}

#[test]
fn a_rig_whose_mesh_does_not_match_is_rejected() {
    let proto = builtin_prototype();
    let dir = tempfile::tempdir().unwrap();
    let path = proto.save(dir.path(), "head").unwrap();
    // Replace the mesh by a different one.
    std::fs::write(
        dir.path().join("head.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    let e = Prototype::load(&path).unwrap_err().to_string();
    assert!(e.contains("vertex_count") && e.contains("has 3"), "{e}");
    std::fs::remove_file(dir.path().join("head.obj")).unwrap();
    let e = Prototype::load(&path).unwrap_err();
    assert!(matches!(e, RigError::Mesh { .. }), "{e}");
}

#[test]
fn landmark_tables_are_checked() {
    let (_d, p) = temp_file("lm.csv", "landmark,vertex\n0,1\n0,2\n");
    let e = read_landmarks_csv(&p, "vertex").unwrap_err().to_string();
    assert!(e.contains("landmark 0 appears twice"), "{e}");
    let (_d, p) = temp_file("lm.csv", "landmark,vertex\n0,1\n");
    assert!(
        read_landmarks_csv(&p, "vertex")
            .unwrap_err()
            .to_string()
            .contains("landmark 1 is missing")
    );
    let (_d, p) = temp_file("lm.csv", "landmark,vtx\n0,1\n");
    let e = read_landmarks_csv(&p, "vertex").unwrap_err().to_string();
    assert!(e.contains("no column 'vertex'") && e.contains("vtx"), "{e}");
    let (_d, p) = temp_file("lm.csv", "landmark,vertex\n0,x\n");
    assert!(
        read_landmarks_csv(&p, "vertex")
            .unwrap_err()
            .to_string()
            .contains("line 2")
    );
}

/// Checks that a rig made from landmarks puts everything where a head has it.
fn check_sides(mesh: &TriMesh, rig: &Rig) {
    let pos = |name: &str| {
        let f = rig
            .feature_point(name)
            .unwrap_or_else(|| panic!("no feature point {name}"));
        mesh.positions[f.vertex as usize]
    };
    let b = mesh.bbox();
    let height = b.size().y;
    let mid_x = pos("nose_tip").x;
    // Left (+x) and right.
    for (l, r) in [
        ("left_mouth_corner", "right_mouth_corner"),
        ("left_eye_outer", "right_eye_outer"),
        ("left_eye_inner", "right_eye_inner"),
        ("left_brow_outer", "right_brow_outer"),
        ("left_nose_wing", "right_nose_wing"),
        ("jaw_16", "jaw_00"),
        ("temple_left", "temple_right"),
        ("cheek_left", "cheek_right"),
        ("ear_left", "ear_right"),
        ("neck_left", "neck_right"),
        ("left_extreme", "right_extreme"),
        ("forehead_left", "forehead_right"),
    ] {
        assert!(
            pos(l).x > mid_x && pos(r).x < mid_x,
            "{l} {} / {r} {}",
            pos(l),
            pos(r)
        );
    }
    // The nose tip is the front-most feature point, the top of head the highest.
    let zs: Vec<(String, DVec3)> = rig
        .feature_points
        .iter()
        .map(|f| (f.name.clone(), mesh.positions[f.vertex as usize]))
        .collect();
    let front = zs.iter().max_by(|a, b| a.1.z.total_cmp(&b.1.z)).unwrap();
    assert_eq!(front.0, "nose_tip");
    // The top of head is where the skull's vertical axis leaves it: at most a few
    // percent of the height below the highest feature point.
    let top = zs.iter().max_by(|a, b| a.1.y.total_cmp(&b.1.y)).unwrap();
    assert!(
        top.1.y - pos("top_of_head").y < 0.03 * height,
        "top of head {} vs highest {} {}",
        pos("top_of_head"),
        top.0,
        top.1
    );
    let back = zs.iter().min_by(|a, b| a.1.z.total_cmp(&b.1.z)).unwrap();
    assert!(
        back.0 == "back_of_head" || back.0 == "occiput",
        "rear-most is {}",
        back.0
    );
    // Vertical order down the face.
    let order = [
        "top_of_head",
        "forehead_center",
        "nasion",
        "nose_tip",
        "subnasale",
        "upper_lip_top",
        "lower_lip_bottom",
        "chin",
        "under_chin",
        "neck_front",
    ];
    for w in order.windows(2) {
        assert!(
            pos(w[0]).y > pos(w[1]).y,
            "{} ({}) should be above {} ({})",
            w[0],
            pos(w[0]),
            w[1],
            pos(w[1])
        );
    }
    // Eye line about half-way between top of head and chin (adult proportions).
    let eye_y = 0.5 * (pos("left_eye_outer").y + pos("right_eye_outer").y);
    let half = 0.5 * (pos("top_of_head").y + pos("chin").y);
    assert!(
        (eye_y - half).abs() < 0.05 * height,
        "eye line {eye_y} vs half-way {half}"
    );
    // Back-of-head and neck points are behind the face.
    for n in ["crown_back", "occiput", "neck_back"] {
        assert!(
            pos(n).z < pos("ear_left").z,
            "{n} should be behind the ears"
        );
    }
    // Exactly the paper's detectable points are detected.
    let detected: Vec<Detector> = rig.feature_points.iter().filter_map(|f| f.detect).collect();
    assert_eq!(detected.len(), 6);

    // Regions and tags.
    let mean = |vs: &[u32]| {
        vs.iter()
            .map(|&v| mesh.positions[v as usize])
            .sum::<DVec3>()
            / vs.len() as f64
    };
    let region = |n: &str| {
        rig.region(n)
            .unwrap_or_else(|| panic!("no region {n}"))
            .vertices
            .clone()
    };
    let (upper, lower) = (region("upper_lip"), region("lower_lip"));
    assert!(!upper.is_empty() && !lower.is_empty());
    assert!(mean(&upper).y > mean(&lower).y);
    assert!(
        upper.iter().all(|v| !lower.contains(v)),
        "the lips share vertices"
    );
    let jaw = rig.tags.iter().find(|t| t.name == "jaw").unwrap();
    for v in &lower {
        let k = jaw
            .vertices
            .iter()
            .position(|x| x == v)
            .unwrap_or_else(|| panic!("lower-lip vertex {v} not in the jaw"));
        assert!(
            jaw.weights[k] > 0.3,
            "lower-lip vertex {v} barely moves with the jaw"
        );
    }
    assert!(
        upper.iter().all(|v| !jaw.vertices.contains(v)),
        "the upper lip must not move with the jaw"
    );
    let pivot = DVec3::from_array(jaw.pivot.origin);
    assert!(
        pivot.z < pos("nose_tip").z && pivot.y > pos("chin").y && pivot.y < eye_y,
        "jaw pivot {pivot}"
    );
    for (side, sign) in [("left", 1.0), ("right", -1.0)] {
        for lid in ["upper_eyelid", "lower_eyelid"] {
            let t = rig
                .tags
                .iter()
                .find(|t| t.name == format!("{lid}_{side}"))
                .unwrap();
            assert!(!t.vertices.is_empty(), "{lid}_{side} is empty");
            assert!(
                (mean(&t.vertices).x - mid_x) * sign > 0.0,
                "{lid}_{side} on the wrong side"
            );
        }
        let up = mean(&region(&format!("upper_eyelid_{side}")));
        let down = mean(&region(&format!("lower_eyelid_{side}")));
        assert!(up.y > down.y);
    }
    let neck = mean(&region("neck"));
    assert!(neck.y < pos("chin").y);
    assert!(mean(&region("back_of_head")).z < mean(&region("face")).z);
    assert!(mean(&region("left_ear")).x > mid_x && mean(&region("right_ear")).x < mid_x);
}

#[test]
fn the_builtin_rig_puts_everything_on_the_expected_side() {
    let p = builtin_prototype();
    check_sides(&p.mesh, &p.rig);
}

#[test]
fn the_ict_prototype_rigs_from_its_landmarks() {
    let Some(dir) = ict_dir() else { return };
    let (mesh, _) = load_obj(&dir.join("prototype_5k.obj"), &LoadOptions::default()).unwrap();
    let lm = read_landmarks_csv(&dir.join("landmarks68.csv"), "prototype_vertex").unwrap();
    let rig = rig_from_landmarks(&mesh, &lm, &RigOptions::default(), "prototype_5k.obj").unwrap();
    check_sides(&mesh, &rig);
}

#[test]
fn rigging_a_mirrored_head_is_refused_with_the_reason() {
    let p = builtin_prototype();
    let lm: [u32; 68] = p.rig.landmarks68.clone().unwrap().try_into().unwrap();
    let mut mirrored = p.mesh.clone();
    for q in &mut mirrored.positions {
        q.x = -q.x;
    }
    for t in &mut mirrored.triangles {
        t.swap(1, 2);
    }
    let e = rig_from_landmarks(&mirrored, &lm, &RigOptions::default(), "m.obj")
        .unwrap_err()
        .to_string();
    assert!(e.contains("mirrored"), "{e}");
    let mut bad = lm;
    bad[5] = 1_000_000;
    let e = rig_from_landmarks(&p.mesh, &bad, &RigOptions::default(), "m.obj")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("landmark 5") && e.contains("out of range"),
        "{e}"
    );
}

#[test]
fn a_z_up_prototype_rigs_to_the_same_vertices_with_its_convention() {
    use facemorph::mesh::{Axis, AxisConvention, Similarity};
    let p = builtin_prototype();
    let lm: [u32; 68] = p.rig.landmarks68.clone().unwrap().try_into().unwrap();
    let conv = AxisConvention::new(Axis::PosZ, Axis::NegY).unwrap();
    let to_scan = Similarity {
        rotation: conv.rotation().transpose(),
        scale: 10.0,
        translation: DVec3::new(3.0, 4.0, 5.0),
    };
    let scan = p.mesh.transformed(&to_scan);
    let rig = rig_from_landmarks(
        &scan,
        &lm,
        &RigOptions {
            convention: conv,
            turn: None,
        },
        "scan.obj",
    )
    .unwrap();
    assert_eq!(rig.frame, conv);
    assert_eq!(rig.feature_points, p.rig.feature_points);
    // Region rules compare positions with thresholds, so rounding in other units may
    // move a vertex that sits exactly on a border; no more than that.
    for (a, b) in rig.regions.iter().zip(&p.rig.regions) {
        assert_eq!(a.name, b.name);
        let differ = a
            .vertices
            .iter()
            .filter(|v| !b.vertices.contains(v))
            .count()
            + b.vertices
                .iter()
                .filter(|v| !a.vertices.contains(v))
                .count();
        assert!(
            differ <= 1 + b.vertices.len() / 100,
            "region {} differs by {differ} vertices",
            a.name
        );
    }
    // Pivots are stored in the mesh's own coordinates: the scan's pivot is the
    // original's carried by the same similarity.
    let jaw = |r: &Rig| r.tags.iter().find(|t| t.name == "jaw").unwrap().pivot;
    let (a, b) = (jaw(&rig), jaw(&p.rig));
    assert!(
        (to_scan.apply(DVec3::from_array(b.origin)) - DVec3::from_array(a.origin)).length() < 1e-6
    );
    assert!(
        (DVec3::from_array(a.axis) - to_scan.rotation * DVec3::from_array(b.axis)).length() < 1e-9
    );
}
