//! Exact ray casting against a mesh (Möller–Trumbore), used by the rigging rules to put
//! feature points where a ray from outside meets the surface.

use glam::DVec3;

use super::TriMesh;

/// The nearest crossing of a ray with a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    pub triangle: usize,
    /// Distance along the (unit) ray direction.
    pub t: f64,
    pub point: DVec3,
    /// Barycentric weights of the triangle's three corners.
    pub barycentric: [f64; 3],
}

impl RayHit {
    /// The corner of the hit triangle with the largest weight: the vertex nearest the
    /// hit in the triangle's own terms.
    pub fn nearest_corner(&self, mesh: &TriMesh) -> u32 {
        let b = self.barycentric;
        let k = if b[0] >= b[1] && b[0] >= b[2] {
            0
        } else if b[1] >= b[2] {
            1
        } else {
            2
        };
        mesh.triangles[self.triangle][k]
    }
}

/// The first surface point hit by the ray `origin + t·dir`, t > 0, from either side of
/// the triangles. `dir` need not be unit length; `t` in the result is in units of
/// `|dir|`·t = distance.
pub fn cast_ray(mesh: &TriMesh, origin: DVec3, dir: DVec3) -> Option<RayHit> {
    let d = dir.normalize();
    let mut best: Option<RayHit> = None;
    for (t_idx, tri) in mesh.triangles.iter().enumerate() {
        let [a, b, c] = tri.map(|i| mesh.positions[i as usize]);
        let e1 = b - a;
        let e2 = c - a;
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-300 {
            continue;
        }
        let inv = 1.0 / det;
        let s = origin - a;
        let u = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&u) {
            continue;
        }
        let q = s.cross(e1);
        let v = d.dot(q) * inv;
        if v < 0.0 || u + v > 1.0 {
            continue;
        }
        let t = e2.dot(q) * inv;
        if t > 0.0 && best.is_none_or(|h| t < h.t) {
            best = Some(RayHit {
                triangle: t_idx,
                t,
                point: origin + t * d,
                barycentric: [1.0 - u - v, u, v],
            });
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hits_the_nearest_triangle_at_the_right_place() {
        let m = TriMesh::new(
            vec![
                DVec3::new(-1.0, -1.0, 0.0),
                DVec3::new(1.0, -1.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
                DVec3::new(-1.0, -1.0, 2.0),
                DVec3::new(1.0, -1.0, 2.0),
                DVec3::new(0.0, 1.0, 2.0),
            ],
            vec![[0, 1, 2], [3, 4, 5]],
        );
        let h = cast_ray(&m, DVec3::new(0.0, 0.0, 5.0), DVec3::new(0.0, 0.0, -2.0)).unwrap();
        assert_eq!(h.triangle, 1);
        assert!(
            (h.t - 3.0).abs() < 1e-12 && (h.point - DVec3::new(0.0, 0.0, 2.0)).length() < 1e-12
        );
        let b = h.barycentric;
        assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(h.nearest_corner(&m), 5);
        assert!(cast_ray(&m, DVec3::new(5.0, 0.0, 5.0), DVec3::NEG_Z).is_none());
        assert!(
            cast_ray(&m, DVec3::new(0.0, 0.0, 5.0), DVec3::Z).is_none(),
            "hits behind the origin do not count"
        );
    }
}
