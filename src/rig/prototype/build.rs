//! Assembles the built-in head from the radial grid: nodes, the lip slit, landmark
//! placement, positions and triangles.

use std::sync::OnceLock;

use glam::DVec3;
use rayon::prelude::*;

use super::mesher::{
    GridParams, Node, angles_of, cast_to_surface, column_angles, direction, neck_cut_phi, warp,
};
use super::shape::head_sdf;
use crate::mesh::TriMesh;
use crate::rig::landmarks::IBUG_MIRROR;

/// The built-in head mesh with what its construction knows.
#[derive(Debug, Clone)]
pub struct BuiltinHead {
    pub mesh: TriMesh,
    /// Vertex of each of the 68 iBUG landmarks.
    pub landmarks: [u32; 68],
    /// For each vertex, its mirror image across x = 0.
    pub mirror: Vec<u32>,
    /// Boundary loop around the neck opening (vertex indices, any rotation).
    pub neck_loop: Vec<u32>,
    /// Boundary loop of the slit between the lips.
    pub mouth_loop: Vec<u32>,
    /// The point inside the head the radial grid was cast from; every triangle faces
    /// away from it.
    pub center: DVec3,
}

/// The built-in head, built once per process.
pub fn builtin_head() -> &'static BuiltinHead {
    static HEAD: OnceLock<BuiltinHead> = OnceLock::new();
    HEAD.get_or_init(|| BuiltinHead::build(&GridParams::default()))
}

/// The point on the head seen from straight in front at (x, y): the first surface
/// crossing of the ray from z = +25 towards −Z.
fn front_point(x: f64, y: f64) -> DVec3 {
    let mut z = 25.0;
    while head_sdf(DVec3::new(x, y, z)) > 0.0 {
        z -= 0.02;
        assert!(z > -25.0, "front ray at ({x}, {y}) missed the head");
    }
    let (mut lo, mut hi) = (z, z + 0.02);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if head_sdf(DVec3::new(x, y, mid)) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    DVec3::new(x, y, 0.5 * (lo + hi))
}

/// [`front_point`] on the midline at heights `y0 + 0.01 i` for i in 0..=count, in order
/// (each is a ray of its own, so they are cast side by side).
fn scan_front(y0: f64, count: usize) -> Vec<DVec3> {
    (0..=count)
        .into_par_iter()
        .map(|i| front_point(0.0, y0 + 0.01 * i as f64))
        .collect()
}

/// Where a landmark is aimed: a point seen from the front at (x, y), or for the jaw
/// contour (which lies on the cheek's silhouette) a rough 3D point whose direction from
/// the centre is used.
enum Aim {
    Front(f64, f64),
    /// The front-most point of the midline.
    FrontMost,
    Toward(f64, f64, f64),
}

/// Aims for the landmarks on the midline and the subject's left (+x); the right side
/// is their mirror image. The inner-lip points (60–67) and the outer mouth corners (48,
/// 54) sit on the lip slit and are placed with it.
fn left_landmark_aims() -> Vec<(usize, Aim)> {
    use Aim::*;
    vec![
        // Jaw contour, ear to chin.
        (16, Toward(7.2, 0.2, 3.4)),
        (15, Toward(7.1, -1.9, 3.9)),
        (14, Toward(6.8, -3.9, 4.6)),
        (13, Toward(6.3, -5.8, 5.4)),
        (12, Toward(5.5, -7.8, 6.3)),
        (11, Toward(4.3, -9.4, 7.4)),
        (10, Toward(3.0, -10.3, 8.4)),
        (9, Toward(1.5, -10.8, 9.2)),
        (8, Toward(0.0, -11.0, 9.6)),
        // Left brow, inner to outer.
        (22, Front(1.15, 2.3)),
        (23, Front(2.35, 2.65)),
        (24, Front(3.65, 2.75)),
        (25, Front(4.8, 2.45)),
        (26, Front(5.7, 1.7)),
        // Nose bridge to tip, and the base.
        (27, Front(0.0, 0.35)),
        (28, Front(0.0, -0.75)),
        (29, Front(0.0, -1.85)),
        (30, FrontMost),
        (33, Front(0.0, -4.4)),
        (34, Front(0.6, -4.3)),
        (35, Front(1.25, -4.2)),
        // Left eye: inner corner, upper lid, outer corner, lower lid.
        (42, Front(1.85, -0.05)),
        (43, Front(2.7, 0.4)),
        (44, Front(3.75, 0.38)),
        (45, Front(4.45, 0.0)),
        (46, Front(3.75, -0.35)),
        (47, Front(2.7, -0.38)),
        // Outer lip, upper then lower (the corner 54 goes with the slit).
        (51, Front(0.0, -5.85)),
        (52, Front(0.73, -5.8)),
        (53, Front(1.7, -6.15)),
        (55, Front(1.8, -7.4)),
        (56, Front(1.0, -7.75)),
        (57, Front(0.0, -7.85)),
    ]
}

impl BuiltinHead {
    /// Builds the head on the grid `p`.
    pub fn build(p: &GridParams) -> BuiltinHead {
        let n = p.columns;
        assert!(n.is_multiple_of(4), "columns must be a multiple of 4");
        let half = n / 2;
        let c0 = p.center;
        let thetas = column_angles(n, p.front_density);

        // Rows of the head part, denser over the face band.
        let face_phi = 1.66;
        let mut head_phis = warp(p.head_rows, 0.0, p.phi_low, |phi| {
            1.0 + 2.5 * (-((phi - face_phi) / 0.65).powi(2)).exp()
        });

        // The mouth line: the deepest point of the groove between the lips on the
        // midline, and its row.
        let stomion = scan_front(-7.2, 80)
            .into_iter()
            .min_by(|a, b| a.z.total_cmp(&b.z))
            .expect("non-empty scan");
        let phi_mouth = angles_of(c0, stomion).phi;
        let row_mouth = nearest(&head_phis, phi_mouth);
        head_phis[row_mouth] = phi_mouth;
        let corner = angles_of(c0, front_point(2.25, stomion.y + 0.05));
        let col_corner = nearest(&thetas[..half], corner.theta);

        // Nodes for columns 0..=half (x >= 0); the rest mirror them.
        // Ring r (0-based below the pole) of column c.
        let rings = p.head_rows + p.neck_rows;
        let mut nodes = vec![
            vec![
                Node {
                    theta: 0.0,
                    phi: 0.0
                };
                half + 1
            ];
            rings
        ];
        let column_theta = |c: usize| {
            if c == half {
                std::f64::consts::PI
            } else {
                thetas[c % n].abs()
            }
        };
        // Each column's neck cut is 60 casts: found for all columns at once.
        let phi_cuts: Vec<f64> = (0..=half)
            .into_par_iter()
            .map(|c| neck_cut_phi(c0, column_theta(c), p.phi_low, p.neck_cut_y))
            .collect();
        for (c, &phi_cut) in phi_cuts.iter().enumerate() {
            let theta = column_theta(c);
            for r in 0..rings {
                let phi = if r < p.head_rows {
                    head_phis[r]
                } else {
                    let k = (r + 1 - p.head_rows) as f64 / p.neck_rows as f64;
                    p.phi_low + (phi_cut - p.phi_low) * k
                };
                nodes[r][c] = Node { theta, phi };
            }
        }
        nodes[row_mouth][col_corner].theta = corner.theta;

        // Landmarks: nudge the nearest node onto each aim, at most 0.45 of a cell.
        let mut marks: Vec<(usize, usize, usize)> = Vec::new(); // (landmark, ring, column)
        for (lm, aim) in left_landmark_aims() {
            let target = match aim {
                Aim::Front(x, y) => angles_of(c0, front_point(x, y)),
                Aim::FrontMost => angles_of(
                    c0,
                    scan_front(-6.0, 400)
                        .into_iter()
                        .max_by(|a, b| a.z.total_cmp(&b.z))
                        .expect("non-empty scan"),
                ),
                Aim::Toward(x, y, z) => angles_of(c0, DVec3::new(x, y, z)),
            };
            let c = nearest(
                &thetas[..=half].iter().map(|t| t.abs()).collect::<Vec<_>>(),
                target.theta,
            );
            let r = nearest(&head_phis, target.phi);
            assert!(r != row_mouth, "landmark {lm} would land on the lip slit");
            let node = &mut nodes[r][c];
            if c != 0 && c != half {
                node.theta = clamp_toward(node.theta, target.theta, cell(&thetas, c));
            }
            node.phi = clamp_toward(node.phi, target.phi, cell(&head_phis, r));
            marks.push((lm, r, c));
        }

        // Vertex numbering: pole, then each ring in column order; on the mouth ring the
        // lower-lip copies of the slit's interior nodes follow the ring.
        let col = |c: isize| c.rem_euclid(n as isize) as usize;
        let slit: Vec<usize> = (-(col_corner as isize) + 1..col_corner as isize)
            .map(col)
            .collect();
        let mut index = vec![vec![0u32; n]; rings];
        let mut lower = vec![u32::MAX; n];
        let mut nodes_out = vec![(
            Node {
                theta: 0.0,
                phi: 0.0,
            },
            0.0f64,
        )]; // (node, lip offset sign)
        for (r, ring_index) in index.iter_mut().enumerate() {
            for (c, slot) in ring_index.iter_mut().enumerate() {
                *slot = nodes_out.len() as u32;
                nodes_out.push((
                    mirrored(&nodes[r], c, n),
                    if r == row_mouth && slit.contains(&c) {
                        -1.0
                    } else {
                        0.0
                    },
                ));
            }
            if r == row_mouth {
                for &c in &slit {
                    lower[c] = nodes_out.len() as u32;
                    nodes_out.push((mirrored(&nodes[r], c, n), 1.0));
                }
            }
        }

        // Positions. The lips part by a gap that closes towards the corners.
        let gap = 0.03; // cm on each side of the mouth line
        let positions: Vec<DVec3> = nodes_out
            .par_iter()
            .map(|(node, side)| {
                let mut phi = node.phi;
                if *side != 0.0 {
                    let k = 1.0 - (node.theta / corner.theta).powi(2);
                    phi += side * gap * k.max(0.0) / (stomion - c0).length();
                }
                let mut q = cast_to_surface(c0, direction(node.theta, phi)).unwrap_or_else(|| {
                    panic!(
                        "grid direction θ={:.4} φ={:.4} misses the head",
                        node.theta, phi
                    )
                });
                if node.theta == 0.0 || node.theta.abs() == std::f64::consts::PI {
                    q.x = 0.0;
                }
                q
            })
            .collect();

        // Triangles: the pole fan, then quads split along mirrored diagonals.
        let mut triangles = Vec::with_capacity(2 * n * rings);
        for c in 0..n {
            triangles.push([0, index[0][c], index[0][(c + 1) % n]]);
        }
        for r in 0..rings - 1 {
            for c in 0..n {
                let c1 = (c + 1) % n;
                let below = |cc: usize| {
                    if r == row_mouth && lower[cc] != u32::MAX {
                        lower[cc]
                    } else {
                        index[r][cc]
                    }
                };
                let (a, b) = (below(c), below(c1));
                let (d, e) = (index[r + 1][c], index[r + 1][c1]);
                if c < half {
                    triangles.push([a, d, b]);
                    triangles.push([b, d, e]);
                } else {
                    triangles.push([a, d, e]);
                    triangles.push([a, e, b]);
                }
            }
        }

        // Mirror map: column c ↔ n − c; the slit copies likewise.
        let mut mirror = vec![0u32; positions.len()];
        for r in 0..rings {
            for c in 0..n {
                mirror[index[r][c] as usize] = index[r][col(-(c as isize))];
            }
        }
        for &c in &slit {
            mirror[lower[c] as usize] = lower[col(-(c as isize))];
        }

        // Landmarks: the aimed ones, their mirrors, and those on the slit.
        let mut landmarks = [u32::MAX; 68];
        for &(lm, r, c) in &marks {
            landmarks[lm] = index[r][c];
        }
        let slit_col = |x: f64| {
            let t = angles_of(c0, front_point(x, stomion.y)).theta;
            let c = nearest(&thetas[..half], t);
            assert!(
                c > 0 && c < col_corner,
                "inner-lip point at x = {x} must lie inside the slit"
            );
            c
        };
        let c_inner = slit_col(1.0);
        landmarks[64] = index[row_mouth][col_corner];
        landmarks[54] = index[row_mouth][col_corner + 1];
        landmarks[62] = index[row_mouth][0];
        landmarks[63] = index[row_mouth][c_inner];
        landmarks[66] = lower[0];
        landmarks[65] = lower[c_inner];
        for (a, b) in IBUG_MIRROR {
            for (from, to) in [(a, b), (b, a)] {
                if landmarks[from] != u32::MAX && landmarks[to] == u32::MAX {
                    landmarks[to] = mirror[landmarks[from] as usize];
                }
            }
        }
        assert!(
            landmarks.iter().all(|&v| v != u32::MAX),
            "every landmark placed"
        );
        for a in 0..68 {
            for b in a + 1..68 {
                assert_ne!(
                    landmarks[a], landmarks[b],
                    "landmarks {a} and {b} fall on one vertex"
                );
            }
        }

        let neck_loop = (0..n).map(|c| index[rings - 1][c]).collect();
        let mut mouth_loop = vec![index[row_mouth][col(-(col_corner as isize))]];
        mouth_loop.extend(slit.iter().map(|&c| index[row_mouth][c]));
        mouth_loop.push(index[row_mouth][col_corner]);
        mouth_loop.extend(slit.iter().rev().map(|&c| lower[c]));

        BuiltinHead {
            mesh: TriMesh::new(positions, triangles),
            landmarks,
            mirror,
            neck_loop,
            mouth_loop,
            center: c0,
        }
    }
}

/// The node of column `c` (0..n) of a ring stored for columns 0..=n/2.
fn mirrored(ring: &[Node], c: usize, n: usize) -> Node {
    if c <= n / 2 {
        ring[c]
    } else {
        let m = ring[n - c];
        Node {
            theta: -m.theta,
            phi: m.phi,
        }
    }
}

/// Index of the value nearest `x`.
fn nearest(values: &[f64], x: f64) -> usize {
    (0..values.len())
        .min_by(|&a, &b| (values[a] - x).abs().total_cmp(&(values[b] - x).abs()))
        .expect("non-empty")
}

/// Half-width of the cell around `values[i]`: the smaller gap to a neighbour.
fn cell(values: &[f64], i: usize) -> f64 {
    let prev = if i > 0 {
        values[i] - values[i - 1]
    } else {
        f64::INFINITY
    };
    let next = if i + 1 < values.len() {
        values[i + 1] - values[i]
    } else {
        f64::INFINITY
    };
    prev.abs().min(next.abs())
}

/// Moves `from` towards `to` by at most 0.45 × `cell`.
fn clamp_toward(from: f64, to: f64, cell: f64) -> f64 {
    let lim = 0.45 * cell;
    from + (to - from).clamp(-lim, lim)
}
