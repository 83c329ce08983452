//! OBJ reading and writing: round trips, triangulation, welding and every error.

use std::path::Path;

use facemorph::mesh::{
    LoadOptions, Mended, MeshError, TriMesh, load_obj, mend, parse_obj, write_obj,
};
use facemorph::rig::prototype::builtin_head;
use glam::DVec3;

use crate::support::{ict_dir, octahedron, temp_file};

fn parse(text: &str) -> Result<TriMesh, MeshError> {
    parse_obj(text, Path::new("test.obj"), &LoadOptions::default()).map(|(m, _)| m)
}

fn round_trip(mesh: &TriMesh) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.obj");
    write_obj(&path, mesh, &["round trip"]).unwrap();
    let (back, report) = load_obj(&path, &LoadOptions::default()).unwrap();
    assert_eq!(report.welded_vertices, 0);
    assert_eq!(back.positions.len(), mesh.positions.len());
    for (i, (a, b)) in mesh.positions.iter().zip(&back.positions).enumerate() {
        assert_eq!(
            a.to_array().map(f64::to_bits),
            b.to_array().map(f64::to_bits),
            "vertex {i} changed"
        );
    }
    assert_eq!(back.triangles, mesh.triangles);
}

#[test]
fn round_trip_keeps_positions_bits_and_order() {
    round_trip(&builtin_head().mesh);
}

#[test]
fn round_trip_of_the_ict_prototype_keeps_its_vertex_order() {
    let Some(dir) = ict_dir() else { return };
    let (mesh, _) = load_obj(&dir.join("prototype_5k.obj"), &LoadOptions::default()).unwrap();
    // The landmark table's positions must sit on the vertices it names: that only
    // holds if the file's vertex order survived loading.
    let lm = std::fs::read_to_string(dir.join("landmarks68.csv")).unwrap();
    for line in lm.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let v: usize = f[3].parse().unwrap();
        let p = DVec3::new(
            f[4].parse().unwrap(),
            f[5].parse().unwrap(),
            f[6].parse().unwrap(),
        );
        assert!(
            mesh.positions[v].distance(p) < 0.03,
            "landmark {} is not at vertex {v}",
            f[0]
        );
    }
    round_trip(&mesh);
}

#[test]
fn vertex_order_is_the_files_even_when_faces_use_vertices_out_of_order() {
    // tobj numbers vertices by first use; the file's own order must win.
    let m = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 4 3 2\nf 2 3 1\n").unwrap();
    assert_eq!(m.positions[0], DVec3::ZERO);
    assert_eq!(m.positions[3], DVec3::new(1.0, 1.0, 0.0));
    assert_eq!(m.triangles, vec![[3, 2, 1], [1, 2, 0]]);
}

#[test]
fn polygons_are_triangulated() {
    // A quad and a pentagon sharing an edge, with texture and normal indices.
    let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\nv 1.5 2 0\n\
                vt 0 0\nvn 0 0 1\n\
                f 1/1/1 2/1/1 3/1/1 4/1/1\nf 2//1 5//1 6//1 7//1 3//1\n";
    let (m, report) = parse_obj(text, Path::new("poly.obj"), &LoadOptions::default()).unwrap();
    assert_eq!(m.triangle_count(), 2 + 3);
    assert_eq!(report.polygons_triangulated, 2);
    // Every triangle keeps the polygons' counter-clockwise winding (+z normal).
    for t in 0..m.triangle_count() {
        assert!(m.triangle_normal(t).z > 0.0, "triangle {t} flipped");
    }
    assert!((m.area() - (1.0 + 1.0 + 0.5)).abs() < 1e-12);
}

#[test]
fn negative_indices_refer_back_from_the_current_vertex() {
    let m = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n").unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
}

#[test]
fn vertices_split_along_a_seam_are_welded_keeping_file_order() {
    // Two triangles of a square; the exporter repeated vertices 3 and 1 (as 5 and 6)
    // for the second triangle, as UV seams do.
    let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 9 9 9\nv 1 1 0\nv 0 0 0\nv 0 1 0\nf 1 2 3\nf 6 5 7\n";
    let (m, report) = parse_obj(text, Path::new("seam.obj"), &LoadOptions::default()).unwrap();
    assert_eq!(report.welded_vertices, 2);
    assert_eq!(m.vertex_count(), 5);
    // File order of the survivors: (0,0,0), (1,0,0), (1,1,0), (9,9,9), (0,1,0).
    assert_eq!(m.positions[3], DVec3::new(9.0, 9.0, 9.0));
    assert_eq!(m.positions[4], DVec3::new(0.0, 1.0, 0.0));
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 4]]);
    assert_eq!(report.unreferenced_vertices, 1);
    // The two triangles now share an edge: the square is one piece.
    let topo = m.check(Path::new("seam.obj")).unwrap();
    assert_eq!(topo.components, 1);
    assert_eq!(topo.boundary_loops.len(), 1);
    assert_eq!(topo.boundary_loops[0].len(), 4);

    // Without welding, indices stay the file's own.
    let (raw, _) = parse_obj(
        text,
        Path::new("seam.obj"),
        &LoadOptions {
            weld: false,
            ..LoadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(raw.vertex_count(), 7);
}

#[test]
fn a_w_coordinate_divides_the_position() {
    let m = parse("v 2 4 6 2\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    assert_eq!(m.positions[0], DVec3::new(1.0, 2.0, 3.0));
}

#[test]
fn vertex_colours_on_some_vertices_only_are_read_past() {
    // tobj refuses a file whose vertices carry colours on some lines and not others
    // ("face vertex color index out of bounds"); facemorph reads no colours.
    let m = parse("v 0 0 0 1 0 0\nv 1 0 0\nv 0 1 0 0 0 1\nf 1 2 3\n").unwrap();
    assert_eq!(m.positions[2], DVec3::new(0.0, 1.0, 0.0));
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
}

fn error_text(text: &str) -> String {
    parse(text)
        .expect_err("this input must be rejected")
        .to_string()
}

#[test]
fn a_missing_file_is_named() {
    let e = load_obj(Path::new("/no/such/head.obj"), &LoadOptions::default()).unwrap_err();
    assert!(matches!(e, MeshError::Io { .. }));
    assert!(e.to_string().contains("/no/such/head.obj"), "{e}");
}

#[test]
fn other_mesh_formats_are_named_for_what_they_are() {
    // A scan saved as PLY, STL, OFF or glTF read as OBJ would be "empty": each is
    // named, and a way to convert it given (`load_mesh` reads a target's PLY and STL).
    let dir = tempfile::tempdir().unwrap();
    let mut binary_stl = vec![0u8; 80];
    binary_stl.extend(1u32.to_le_bytes());
    binary_stl.extend([0u8; 50]);
    let cases: [(&str, Vec<u8>, &str); 7] = [
        (
            "scan.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n".to_vec(),
            "a PLY file",
        ),
        (
            "scan.stl",
            b"solid scan\n facet normal 0 0 1\n  outer loop\n".to_vec(),
            "an STL file",
        ),
        ("bin.stl", binary_stl, "an STL file"),
        ("blob.obj", b"v 0 0 0\n\x00\x01".to_vec(), "a binary file"),
        ("scan.off", b"OFF\n3 1 0\n0 0 0\n".to_vec(), "an OFF file"),
        ("scan.glb", b"glTF\x02\x00\x00\x00".to_vec(), "binary glTF"),
        // A PLY named .obj is still a PLY.
        (
            "renamed.obj",
            b"ply\r\nformat ascii 1.0\r\n".to_vec(),
            "a PLY file",
        ),
    ];
    for (name, bytes, says) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let e = load_obj(&path, &LoadOptions::default()).unwrap_err();
        assert!(matches!(e, MeshError::NotObj { .. }), "{name}: {e}");
        let text = e.to_string();
        assert!(text.contains(name) && text.contains(says), "{text}");
        assert!(
            text.contains("a prototype as OBJ") && text.contains("export"),
            "{text}"
        );
    }
    // An OBJ whose comment is Latin-1, not UTF-8, is still an OBJ.
    let (_d, path) = temp_file("x.obj", "");
    let mut latin1 = b"# caf\xe9 d\xe9j\xe0\n".to_vec();
    latin1.extend(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    std::fs::write(&path, latin1).unwrap();
    let (mesh, _) = load_obj(&path, &LoadOptions::default()).unwrap();
    assert_eq!((mesh.vertex_count(), mesh.triangle_count()), (3, 1));
}

#[test]
fn empty_and_faceless_files_are_rejected() {
    let (_d, path) = temp_file("empty.obj", "");
    let e = load_obj(&path, &LoadOptions::default()).unwrap_err();
    assert!(matches!(e, MeshError::Empty { .. }), "{e}");
    assert!(e.to_string().contains("empty.obj"));
    let e = error_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n");
    assert!(e.contains("3 vertices but no triangles"), "{e}");
}

#[test]
fn non_finite_coordinates_are_named() {
    let e = error_text("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n");
    assert!(
        e.contains("line 2") && e.contains("vertex 1") && e.contains("non-finite"),
        "{e}"
    );
    let e = error_text("v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n");
    assert!(e.contains("vertex 2"), "{e}");
}

#[test]
fn malformed_numbers_name_the_line() {
    let e = error_text("v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n");
    assert!(e.contains("line 2") && e.contains("'zero'"), "{e}");
}

#[test]
fn out_of_range_indices_are_named() {
    let e = error_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 7\n");
    assert!(
        e.contains("triangle 1") && e.contains("vertex 7") && e.contains("only 3 vertices"),
        "{e}"
    );
}

#[test]
fn degenerate_triangles_are_named() {
    let e = error_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 2\n");
    assert!(e.contains("triangle 1 is degenerate"), "{e}");
    // Welding can make one: say so.
    let e = error_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 0 0\nf 1 2 4\nf 1 2 3\n");
    assert!(e.contains("degenerate") && e.contains("welded"), "{e}");
}

#[test]
fn non_manifold_edges_are_named() {
    // Three triangles on the edge (1, 2) (0-based 0–1).
    let e = error_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n");
    assert!(
        e.contains("edge (0, 1)") && e.contains("non-manifold") && e.contains("3 triangles"),
        "{e}"
    );
}

#[test]
fn repeated_triangles_are_dropped_so_a_decimated_fold_loads() {
    // A square, and on its diagonal (0-based 0–2) a fold wound both ways to a fifth
    // vertex: five triangles on one edge would be refused as non-manifold.
    let square = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 0.1\nf 1 2 3\nf 1 3 4\n";
    let fold = format!("{square}f 1 3 5\nf 3 1 5\n");
    let (mesh, report) = parse_obj(&fold, Path::new("fold.obj"), &LoadOptions::default()).unwrap();
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(report.repeated_triangles, 2);
    assert_eq!(report.unreferenced_vertices, 1);
    // A copy wound the same way (or rotated) leaves one; with a third wound the other
    // way, one of the first two is left.
    let copies = format!("{square}f 2 3 1\nf 1 2 3\n");
    let (mesh, report) = parse_obj(&copies, Path::new("c.obj"), &LoadOptions::default()).unwrap();
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(report.repeated_triangles, 2);
    let (mesh, report) = parse_obj(
        &format!("{square}f 1 3 2\nf 2 3 1\n"),
        Path::new("c.obj"),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(report.repeated_triangles, 2);
    // The same triangles with nothing repeated are kept as they are.
    let (_, report) = parse_obj(square, Path::new("s.obj"), &LoadOptions::default()).unwrap();
    assert_eq!(report.repeated_triangles, 0);
}

#[test]
fn inconsistent_winding_is_named() {
    let e = error_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 3 4\n");
    assert!(e.contains("same direction") && e.contains("flipped"), "{e}");
}

/// `mesh`'s triangles, each rotated to start at its lowest corner (the winding kept), sorted.
fn triangle_set(mesh: &TriMesh) -> Vec<[u32; 3]> {
    let mut t: Vec<[u32; 3]> = (mesh.triangles.iter())
        .map(|t| {
            let mut t = *t;
            let m = (0..3).min_by_key(|&k| t[k]).unwrap();
            t.rotate_left(m);
            t
        })
        .collect();
    t.sort_unstable();
    t
}

#[test]
fn a_sound_mesh_is_not_mended() {
    let mesh = octahedron();
    let (mended, report) = mend(&mesh);
    assert_eq!(report, Mended::default());
    assert!(!report.any());
    assert_eq!(mended.triangles, mesh.triangles);
}

#[test]
fn a_target_that_is_no_surface_is_mended_back_into_one() {
    // The octahedron with a triangle using vertex 0 twice, a fin on edge (0, 2) standing
    // off both its faces (square to the face below it, [2, 0, 5]) and two facets turned
    // over: a prototype's reading refuses it, a target's mends it into the octahedron,
    // wound as made, without the fin's tip.
    let mut mesh = octahedron();
    let below = DVec3::new(1.0, 1.0, -1.0).normalize();
    mesh.positions
        .push(0.5 * (DVec3::X + DVec3::Y) + 0.3 * below);
    mesh.triangles.push([0, 2, 6]);
    mesh.triangles.push([0, 0, 2]);
    mesh.triangles[1] = [2, 4, 1];
    mesh.triangles[6] = [3, 5, 1];
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("broken.obj");
    write_obj(&path, &mesh, &[]).unwrap();
    assert!(load_obj(&path, &LoadOptions::default()).is_err());
    let (mended, report) = load_obj(&path, &LoadOptions::target()).unwrap();
    assert_eq!(
        report.mended,
        Mended {
            degenerate: 1,
            non_manifold: 1,
            flipped: 2
        }
    );
    assert_eq!(report.unreferenced_vertices, 1);
    assert_eq!(mended.positions, octahedron().positions);
    assert_eq!(triangle_set(&mended), triangle_set(&octahedron()));
}

#[test]
fn a_piece_wound_inwards_but_for_one_facet_turns_that_one() {
    // Every triangle but the first turned: the first turns to join the rest, inwards,
    // which a fit then takes reversed as a whole.
    let mut mesh = octahedron();
    for t in mesh.triangles.iter_mut().skip(1) {
        t.swap(1, 2);
    }
    let (mended, report) = mend(&mesh);
    assert_eq!(report.flipped, 1);
    assert_eq!(mended.triangles[0], [0, 4, 2]);
    mended.check(Path::new("inwards")).unwrap();
    assert!(mended.faces_inward());
}
