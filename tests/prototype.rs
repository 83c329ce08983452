//! The built-in head: a closed 2-manifold but for the neck and the lips, exactly
//! mirror-symmetric, free of self-intersections, with adult proportions and its
//! landmarks where their names say.

use std::collections::HashSet;
use std::path::Path;

use facemorph::rig::IBUG_MIRROR;
use facemorph::rig::prototype::builtin_head;
use glam::DVec3;

#[test]
fn it_is_a_two_manifold_open_only_at_the_neck_and_between_the_lips() {
    let head = builtin_head();
    let m = &head.mesh;
    assert!(
        (4000..=6000).contains(&m.triangle_count()),
        "{} triangles",
        m.triangle_count()
    );
    let topo = m
        .check(Path::new("builtin"))
        .expect("manifold and consistently wound");
    assert_eq!(topo.components, 1);
    assert_eq!(
        topo.boundary_loops.len(),
        2,
        "loops: {:?}",
        topo.boundary_loops.iter().map(Vec::len).collect::<Vec<_>>()
    );
    let sorted = |l: &[u32]| {
        let mut v = l.to_vec();
        v.sort_unstable();
        v
    };
    let found: HashSet<Vec<u32>> = topo.boundary_loops.iter().map(|l| sorted(l)).collect();
    let declared: HashSet<Vec<u32>> = [sorted(&head.neck_loop), sorted(&head.mouth_loop)]
        .into_iter()
        .collect();
    assert_eq!(
        found, declared,
        "boundary loops are not the declared neck and mouth openings"
    );
    // Each declared loop is a cycle of boundary edges in the order given.
    for lp in [&head.neck_loop, &head.mouth_loop] {
        for k in 0..lp.len() {
            let (a, b) = (
                lp[k].min(lp[(k + 1) % lp.len()]),
                lp[k].max(lp[(k + 1) % lp.len()]),
            );
            let e = topo
                .edges
                .iter()
                .position(|e| *e == [a, b])
                .expect("consecutive loop vertices share an edge");
            assert_eq!(
                topo.edge_triangles[e][1],
                u32::MAX,
                "edge ({a}, {b}) is not on the boundary"
            );
        }
    }
    // Sphere with two holes.
    assert_eq!(topo.euler_characteristic(m), 0);
    // Outward winding: the volume closed off by the openings is positive.
    assert!(m.signed_volume() > 0.0);
    // The neck opening is at the bottom, the slit between the lips.
    let neck_y: f64 = head
        .neck_loop
        .iter()
        .map(|&v| m.positions[v as usize].y)
        .sum::<f64>()
        / head.neck_loop.len() as f64;
    assert!((neck_y - m.bbox().min.y).abs() < 1e-9);
    let lips = |l: usize| m.positions[head.landmarks[l] as usize];
    for &v in &head.mouth_loop {
        let p = m.positions[v as usize];
        assert!(
            p.x.abs() <= lips(64).x.abs() + 1e-9 && (p.y - lips(62).y).abs() < 0.2,
            "slit vertex {v} at {p}"
        );
    }
}

#[test]
fn it_is_exactly_mirror_symmetric() {
    let head = builtin_head();
    let m = &head.mesh;
    for (i, &j) in head.mirror.iter().enumerate() {
        let (p, q) = (m.positions[i], m.positions[j as usize]);
        assert_eq!(
            (p.x, p.y, p.z),
            (-q.x, q.y, q.z),
            "vertex {i} and its mirror {j}"
        );
        assert_eq!(
            head.mirror[j as usize] as usize, i,
            "mirror is not an involution at {i}"
        );
    }
    let key = |t: [u32; 3]| {
        let mut k = t;
        k.sort_unstable();
        k
    };
    let tris: HashSet<[u32; 3]> = m.triangles.iter().map(|&t| key(t)).collect();
    for t in &m.triangles {
        assert!(
            tris.contains(&key(t.map(|v| head.mirror[v as usize]))),
            "triangle {t:?} has no mirror image"
        );
    }
    for (a, b) in IBUG_MIRROR {
        assert_eq!(
            head.mirror[head.landmarks[a] as usize], head.landmarks[b],
            "landmarks {a} and {b}"
        );
    }
}

/// Signed solid angle of triangle (a, b, c) seen from the origin (Van Oosterom and
/// Strackee).
fn solid_angle(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * num.atan2(den)
}

#[test]
fn it_cannot_intersect_itself() {
    // Every triangle faces away from the grid's centre and together they cover the
    // sphere of directions at most once, so no two triangles overlap in direction and
    // none can cross another.
    let head = builtin_head();
    let m = &head.mesh;
    let mut total = 0.0;
    for t in 0..m.triangle_count() {
        let [a, b, c] = m.corners(t).map(|p| p - head.center);
        let w = solid_angle(a, b, c);
        assert!(w > 0.0, "triangle {t} faces the centre (solid angle {w})");
        total += w;
    }
    let sphere = 4.0 * std::f64::consts::PI;
    assert!(
        total < sphere,
        "directions covered {total} > 4π: some are covered twice"
    );
    // What is missing is the neck opening (the slit is thinner than a hair).
    assert!(total > 0.8 * sphere, "{total}");
}

#[test]
fn it_is_smooth() {
    let m = &builtin_head().mesh;
    let topo = m.check(Path::new("builtin")).unwrap();
    let mut angles: Vec<f64> = topo
        .dihedral_angles(m)
        .into_iter()
        .map(|(a, _)| a)
        .collect();
    angles.sort_by(f64::total_cmp);
    let p95 = angles[angles.len() * 95 / 100];
    let max = *angles.last().unwrap();
    assert!(
        p95 < 25.0,
        "95% of dihedral angles should be gentle; p95 = {p95:.1}°"
    );
    assert!(max < 75.0, "no creases: the sharpest edge bends {max:.1}°");
}

#[test]
fn it_has_adult_proportions_and_landmarks_where_they_belong() {
    let head = builtin_head();
    let m = &head.mesh;
    let l = |i: usize| m.positions[head.landmarks[i] as usize];
    let b = m.bbox();
    let top = b.max.y;
    let chin = l(8).y;
    let eye_y = (l(36).y + l(39).y + l(42).y + l(45).y) / 4.0;
    // Eye line half-way down the head (vertex to chin), ±3%.
    assert!(
        ((top - eye_y) / (top - chin) - 0.5).abs() < 0.03,
        "eye line at {eye_y}, top {top}, chin {chin}"
    );
    // Centimetre sizes of an adult: head height (vertex–menton) 21–25, breadth 14–16.5
    // (above the ears), length 18–21.
    let breadth = m
        .positions
        .iter()
        .filter(|p| p.y > eye_y + 1.5)
        .map(|p| 2.0 * p.x.abs())
        .fold(0.0, f64::max);
    let length = b.size().z - (l(30).z - l(27).z).max(0.0); // skull length, without the nose
    assert!(
        (21.0..=25.0).contains(&(top - chin)),
        "height {}",
        top - chin
    );
    assert!((14.0..=16.5).contains(&breadth), "breadth {breadth}");
    assert!((18.0..=21.0).contains(&length), "length {length}");
    // The nose tip is the front-most point of the whole head and sticks out past the lips.
    assert_eq!(
        m.positions.iter().map(|p| p.z).fold(f64::MIN, f64::max),
        l(30).z
    );
    assert!(
        l(30).z - l(51).z > 1.2,
        "nose protrudes {} cm past the upper lip",
        l(30).z - l(51).z
    );
    // Vertical order of the face.
    for (a, b) in [
        (27, 30),
        (30, 33),
        (33, 51),
        (51, 62),
        (66, 57),
        (57, 8),
        (19, 37),
        (37, 41),
    ] {
        assert!(l(a).y > l(b).y, "landmark {a} should be above {b}");
    }
    // Left side (+x) and outer before inner.
    assert!(
        l(45).x > l(42).x
            && l(42).x > 0.0
            && l(54).x > l(64).x
            && l(64).x > 0.0
            && l(16).x > l(12).x
    );
    // The lips part by less than a millimetre: inner-lip pairs are distinct but close.
    for (u, d) in [(61, 67), (62, 66), (63, 65)] {
        let gap = l(u).distance(l(d));
        assert!(
            gap > 0.0 && gap < 0.1,
            "inner lips {u}/{d} are {gap} cm apart"
        );
        assert!(l(u).y > l(d).y);
    }
}
