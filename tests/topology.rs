//! Edge and triangle adjacency, boundary loops and components on meshes whose answer
//! is known by hand.

use std::path::Path;

use facemorph::mesh::{MeshTopology, TriMesh};
use glam::DVec3;

/// An n×n grid of unit quads in the z = 0 plane, counter-clockwise seen from +z.
fn grid(n: u32) -> TriMesh {
    crate::support::grid(n, n, |i, j| DVec3::new(i as f64, j as f64, 0.0))
}

use crate::support::octahedron;

fn topo(m: &TriMesh) -> MeshTopology {
    m.check(Path::new("known")).expect("a valid mesh")
}

#[test]
fn grid_has_one_boundary_loop_in_winding_order() {
    let m = grid(3);
    let t = topo(&m);
    assert_eq!(t.edges.len(), 12 + 12 + 9);
    assert_eq!(t.boundary_loops.len(), 1);
    let lp = &t.boundary_loops[0];
    assert_eq!(lp.len(), 12);
    assert_eq!(t.boundary_edge_count(), 12);
    // Every boundary vertex is on the square's rim, and consecutive ones are a unit apart.
    for (k, &v) in lp.iter().enumerate() {
        let p = m.positions[v as usize];
        assert!(
            p.x == 0.0 || p.x == 3.0 || p.y == 0.0 || p.y == 3.0,
            "{p} is not on the rim"
        );
        let q = m.positions[lp[(k + 1) % lp.len()] as usize];
        assert!((p.distance(q) - 1.0).abs() < 1e-12);
    }
    // Counter-clockwise seen from +z, like the triangles: positive signed area.
    let area: f64 = (0..lp.len())
        .map(|k| {
            let (a, b) = (
                m.positions[lp[k] as usize],
                m.positions[lp[(k + 1) % lp.len()] as usize],
            );
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        / 2.0;
    assert!((area - 9.0).abs() < 1e-12, "loop area {area}");
    assert_eq!(t.components, 1);
    assert_eq!(t.euler_characteristic(&m), 1);
}

#[test]
fn triangle_neighbours_are_symmetric_and_counted() {
    let m = grid(3);
    let t = topo(&m);
    let mut interior = 0;
    for (a, n) in t.triangle_neighbours.iter().enumerate() {
        let real: Vec<u32> = n.iter().copied().filter(|&x| x != u32::MAX).collect();
        for &b in &real {
            assert!(
                t.triangle_neighbours[b as usize].contains(&(a as u32)),
                "{a} -> {b} not mutual"
            );
        }
        if real.len() == 3 {
            interior += 1;
        }
    }
    // 18 triangles; 12 rim edges touch 10 triangles (the two corner triangles cut by
    // the diagonals each hold two rim edges).
    assert_eq!(interior, 18 - 10);
    // Vertex → triangle lists: the centre-ish vertex (1,1) has 6 triangles.
    assert_eq!(t.vertex_triangles(5).len(), 6);
    assert_eq!(t.vertex_triangles(0).len(), 2);
}

#[test]
fn closed_octahedron_has_no_boundary() {
    let m = octahedron();
    let t = topo(&m);
    assert!(t.is_closed());
    assert_eq!(t.edges.len(), 12);
    assert_eq!(t.euler_characteristic(&m), 2);
    assert!(
        t.triangle_neighbours
            .iter()
            .all(|n| n.iter().all(|&x| x != u32::MAX))
    );
    assert!(
        m.signed_volume() > 0.0,
        "outward winding encloses positive volume"
    );
}

#[test]
fn a_removed_face_leaves_one_loop_and_a_split_mesh_two_components() {
    let mut m = octahedron();
    m.triangles.remove(0);
    let t = topo(&m);
    assert_eq!(t.boundary_loops.len(), 1);
    let mut lp = t.boundary_loops[0].clone();
    lp.sort_unstable();
    assert_eq!(lp, vec![0, 2, 4]);

    let two = TriMesh::new(
        vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::Y,
            DVec3::Z,
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(0.0, 1.0, 1.0),
        ],
        vec![[0, 1, 2], [3, 4, 5]],
    );
    assert_eq!(topo(&two).components, 2);
    assert_eq!(topo(&two).boundary_loops.len(), 2);
}

#[test]
fn the_lowest_loop_of_an_open_tube_is_its_bottom_rim() {
    // A square tube from y = 0 to y = 2, open at both ends, with a hole-free wall: two
    // loops, the one at y = 0 the lowest (a neck's, in a head frame).
    let ring =
        |y: f64| [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(x, z)| DVec3::new(x, y, z));
    let positions: Vec<DVec3> = ring(0.0).into_iter().chain(ring(2.0)).collect();
    let mut triangles = Vec::new();
    for i in 0..4u32 {
        let (a, b) = (i, (i + 1) % 4);
        triangles.push([a, b, b + 4]);
        triangles.push([a, b + 4, a + 4]);
    }
    let mesh = TriMesh::new(positions, triangles);
    let t = topo(&mesh);
    assert_eq!(t.boundary_loops.len(), 2);
    let k = t.lowest_loop(&mesh.positions).unwrap();
    assert!(
        t.boundary_loops[k].iter().all(|&v| v < 4),
        "{:?}",
        t.boundary_loops[k]
    );
    // Turned upside down, the other loop is the lowest.
    let flipped: Vec<DVec3> = mesh
        .positions
        .iter()
        .map(|p| DVec3::new(p.x, -p.y, p.z))
        .collect();
    let k = t.lowest_loop(&flipped).unwrap();
    assert!(
        t.boundary_loops[k].iter().all(|&v| v >= 4),
        "{:?}",
        t.boundary_loops[k]
    );
    assert_eq!(topo(&grid(1)).lowest_loop(&grid(1).positions), Some(0));
    assert_eq!(
        topo(&octahedron()).lowest_loop(&octahedron().positions),
        None
    );
}

#[test]
fn a_surface_wound_inward_is_told_from_one_wound_outward_whole_or_cut() {
    // The octahedron is wound outward; the built-in head, open at the neck, too; so are
    // its front half and its face (the front quarter of its depth), and each reversed
    // faces inward.
    let head = &facemorph::rig::prototype::builtin_head().mesh;
    let b = head.bbox();
    let front = |share: f64| {
        let cut = b.max.z - share * (b.max.z - b.min.z);
        let kept = (head.triangles.iter())
            .filter(|t| t.iter().all(|&v| head.positions[v as usize].z > cut))
            .copied()
            .collect();
        TriMesh::new(head.positions.clone(), kept)
    };
    for (name, m) in [
        ("octahedron", octahedron()),
        ("head", head.clone()),
        ("front half", front(0.5)),
        ("face", front(0.25)),
    ] {
        assert!(!m.faces_inward(), "{name} faces out");
        assert!(m.flipped().faces_inward(), "{name} reversed faces in");
    }
    assert!(
        !grid(3).faces_inward() && !grid(3).flipped().faces_inward(),
        "a flat sheet has no inside"
    );
}
