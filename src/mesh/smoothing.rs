//! A scan's noise: how rough a surface is for its shape, and a smoothing that takes the
//! noise off without shrinking the surface (Taubin 1995). A 0.4 mm speckle on a head
//! costs the dense stage's point-to-plane pulls 0.07–0.11 mm of face error, because the
//! template follows the noise along the normals (docs/dense-stage.md, "Session 10").

use glam::DVec3;

use super::{MeshTopology, TriMesh};

/// A surface is noisy where its roughness ([`roughness`]) is above this. On the held-out
/// tune heads and the unusual heads the clean ones measured 2.5–5.5 (a coarse 6k remesh
/// 2.7, a head subdivided to 190k 1.3, Demosthenes 4.7) and the ones with 0.4 mm of
/// noise 10.9–12.0 (0.8 mm: 16.8); 0.2 mm measured 7.1–7.3.
pub const ROUGH_ABOVE: f64 = 8.0;

/// Rounds of [`taubin_smoothed`] for a noisy target. On the 16 tune draws' noise heads
/// 1, 3, 6 and 12 rounds took the face error's mean from 1.491 mm to 1.464, 1.452,
/// 1.441 and 1.446.
pub const SMOOTHING_ROUNDS: usize = 6;

/// Taubin's two steps a round: towards the neighbours' mean by λ, then away by μ, so
/// that the surface's low frequencies keep their size while the speckle goes.
const TAUBIN_LAMBDA: f64 = 0.5;
const TAUBIN_MU: f64 = -0.53;

/// Each vertex's neighbours along edges, and whether it lies on the boundary.
fn neighbours(mesh: &TriMesh, topology: &MeshTopology) -> (Vec<Vec<u32>>, Vec<bool>) {
    let mut around = vec![Vec::new(); mesh.vertex_count()];
    for &[a, b] in &topology.edges {
        around[a as usize].push(b);
        around[b as usize].push(a);
    }
    let mut rim = vec![false; mesh.vertex_count()];
    for &v in topology.boundary_loops.iter().flatten() {
        rim[v as usize] = true;
    }
    (around, rim)
}

/// The mean of the points at `around` (not empty).
fn mean_of(around: &[u32], p: &[DVec3]) -> DVec3 {
    around.iter().map(|&u| p[u as usize]).sum::<DVec3>() / around.len() as f64
}

/// How curved the surface looks at the scale of its own edges, for its size: the median
/// over the vertices off the boundary of |the umbrella vector (the neighbours' mean
/// less the vertex) along the vertex normal| over the square of the vertex's mean edge,
/// times the box's diagonal. On a smooth surface that is about its mean curvature
/// times the diagonal, whatever the tessellation; noise of amplitude σ adds about
/// σ / h² (h the edge), so a dense noisy scan measures rough and a coarse clean one
/// smooth. `None` for a mesh without an interior vertex.
pub fn roughness(mesh: &TriMesh, topology: &MeshTopology) -> Option<f64> {
    let (around, rim) = neighbours(mesh, topology);
    let normals = mesh.vertex_normals();
    let p = &mesh.positions;
    let mut values: Vec<f64> = (0..mesh.vertex_count())
        .filter(|&v| !rim[v] && around[v].len() >= 3)
        .filter_map(|v| {
            let n = around[v].len() as f64;
            let mean = mean_of(&around[v], p);
            let edge = around[v]
                .iter()
                .map(|&u| (p[u as usize] - p[v]).length())
                .sum::<f64>()
                / n;
            (edge > 0.0).then(|| (mean - p[v]).dot(normals[v]).abs() / (edge * edge))
        })
        .collect();
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    let (_, median, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*median * mesh.bbox().diagonal())
}

/// `mesh` after `rounds` of Taubin smoothing with uniform weights; boundary vertices
/// (a hole's or a cut's rim) stay where they are, so holes keep their size.
pub fn taubin_smoothed(mesh: &TriMesh, topology: &MeshTopology, rounds: usize) -> TriMesh {
    let (around, rim) = neighbours(mesh, topology);
    let mut p = mesh.positions.clone();
    let mut next = p.clone();
    for _ in 0..rounds {
        for factor in [TAUBIN_LAMBDA, TAUBIN_MU] {
            for (v, out) in next.iter_mut().enumerate() {
                *out = if rim[v] || around[v].is_empty() {
                    p[v]
                } else {
                    p[v] + factor * (mean_of(&around[v], &p) - p[v])
                };
            }
            std::mem::swap(&mut p, &mut next);
        }
    }
    TriMesh::new(p, mesh.triangles.clone())
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use glam::DVec3;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    use super::*;

    /// A UV sphere of radius `r` with `rings` × 2·`rings` quads, closed at the poles.
    fn sphere(r: f64, rings: u32) -> TriMesh {
        let seg = 2 * rings;
        let mut positions = vec![DVec3::new(0.0, r, 0.0)];
        for i in 1..rings {
            let theta = std::f64::consts::PI * f64::from(i) / f64::from(rings);
            for j in 0..seg {
                let phi = std::f64::consts::TAU * f64::from(j) / f64::from(seg);
                positions.push(
                    r * DVec3::new(
                        theta.sin() * phi.cos(),
                        theta.cos(),
                        theta.sin() * phi.sin(),
                    ),
                );
            }
        }
        positions.push(DVec3::new(0.0, -r, 0.0));
        let bottom = positions.len() as u32 - 1;
        let at = |i: u32, j: u32| 1 + (i - 1) * seg + j % seg;
        let mut triangles = Vec::new();
        for j in 0..seg {
            triangles.push([0, at(1, j + 1), at(1, j)]);
            triangles.push([bottom, at(rings - 1, j), at(rings - 1, j + 1)]);
        }
        for i in 1..rings - 1 {
            for j in 0..seg {
                triangles.push([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
                triangles.push([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
            }
        }
        TriMesh::new(positions, triangles)
    }

    fn topology(m: &TriMesh) -> MeshTopology {
        MeshTopology::build(m, Path::new("sphere")).unwrap()
    }

    /// Every vertex moved by up to `amplitude` along each axis, uniformly.
    fn speckled(m: &TriMesh, amplitude: f64, seed: u64) -> TriMesh {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut noisy = m.clone();
        for p in &mut noisy.positions {
            let mut draw = || rng.random_range(-amplitude..amplitude);
            *p += DVec3::new(draw(), draw(), draw());
        }
        noisy
    }

    /// Mean distance of the vertices from the sphere of radius `r` about the origin.
    fn off_sphere(m: &TriMesh, r: f64) -> f64 {
        m.positions
            .iter()
            .map(|p| (p.length() - r).abs())
            .sum::<f64>()
            / m.vertex_count() as f64
    }

    #[test]
    fn a_smooth_surface_measures_its_curvature_whatever_its_size_or_tessellation() {
        let coarse = sphere(1.0, 24);
        let fine = sphere(30.0, 64);
        let (a, b) = (
            roughness(&coarse, &topology(&coarse)).unwrap(),
            roughness(&fine, &topology(&fine)).unwrap(),
        );
        // Mean curvature 1/r times the diagonal 2√3·r is 3.46; the umbrella gives about
        // half (it averages over the ring, not the tangent plane).
        assert!((a - b).abs() < 0.15 * b, "coarse {a}, fine {b}");
        assert!(a < ROUGH_ABOVE && b < ROUGH_ABOVE, "coarse {a}, fine {b}");
    }

    #[test]
    fn speckle_measures_rough_and_smoothing_takes_it_off_without_shrinking() {
        // Edges of about 0.33 and a speckle of σ = 0.05 (uniform within ±0.087), about
        // as much for the edges as 0.4 mm on an ICT head's 3 mm, on a surface of a
        // third as many edges across.
        let clean = sphere(10.0, 96);
        let noisy = speckled(&clean, 0.087, 7);
        let t = topology(&noisy);
        let rough = roughness(&noisy, &t).unwrap();
        assert!(rough > ROUGH_ABOVE, "roughness {rough}");
        let smoothed = taubin_smoothed(&noisy, &t, SMOOTHING_ROUNDS);
        let (before, after) = (off_sphere(&noisy, 10.0), off_sphere(&smoothed, 10.0));
        assert!(after < 0.5 * before, "off the sphere {before} -> {after}");
        let radius = smoothed.positions.iter().map(|p| p.length()).sum::<f64>()
            / smoothed.vertex_count() as f64;
        assert!((radius - 10.0).abs() < 0.02, "radius {radius}");
        assert!(roughness(&smoothed, &t).unwrap() < ROUGH_ABOVE);
    }

    #[test]
    fn a_boundary_stays_where_it_is() {
        // The sphere with its top cap cut off: the cut's rim must not move.
        let s = speckled(&sphere(10.0, 24), 0.08, 3);
        let cut = TriMesh::new(
            s.positions.clone(),
            s.triangles
                .iter()
                .copied()
                .filter(|t| !t.contains(&0))
                .collect(),
        );
        let t = topology(&cut);
        let smoothed = taubin_smoothed(&cut, &t, SMOOTHING_ROUNDS);
        let rim: Vec<u32> = t.boundary_loops.iter().flatten().copied().collect();
        assert_eq!(rim.len(), 48);
        for v in rim {
            assert_eq!(smoothed.positions[v as usize], cut.positions[v as usize]);
        }
        assert_ne!(smoothed.positions[100], cut.positions[100]);
    }
}
