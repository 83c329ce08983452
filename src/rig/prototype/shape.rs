//! The built-in head as a signed distance field: an adult head assembled from smooth
//! blends of ellipsoids and round cones, in centimetres, +Y up, +Z out of the face, the
//! eye line at y = 0. Proportions follow adult averages: eye line half-way between the
//! top of the head and the chin (both about 11 cm away), head breadth about 15.5 cm,
//! head length about 19.5 cm, a face in thirds (brow, nose base, chin).
//!
//! Mirror symmetry is exact: every paired feature is evaluated at |x|.

use glam::DVec3;

/// Polynomial smooth minimum (Quilez): a union of two fields with a blend of width `k`.
fn smooth_union(a: f64, b: f64, k: f64) -> f64 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// Smooth subtraction of `b` from `a`.
fn smooth_subtract(a: f64, b: f64, k: f64) -> f64 {
    -smooth_union(-a, b, k)
}

/// Approximate distance to an ellipsoid (Quilez's bound, exact on the axes).
fn ellipsoid(p: DVec3, center: DVec3, radii: DVec3) -> f64 {
    let q = p - center;
    let k0 = (q / radii).length();
    let k1 = (q / (radii * radii)).length();
    if k1 == 0.0 {
        return -radii.min_element();
    }
    k0 * (k0 - 1.0) / k1
}

/// Distance to a round cone: a capsule from `a` (radius `ra`) to `b` (radius `rb`).
fn round_cone(p: DVec3, a: DVec3, b: DVec3, ra: f64, rb: f64) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    (p - (a + t * ab)).length() - (ra + t * (rb - ra))
}

/// Distance to an infinite vertical elliptic cylinder whose axis passes through
/// `center_at(y)` at height y.
fn elliptic_cylinder_y(p: DVec3, center_at: impl Fn(f64) -> DVec3, rx: f64, rz: f64) -> f64 {
    let c = center_at(p.y);
    let q = DVec3::new((p.x - c.x) / rx, 0.0, (p.z - c.z) / rz);
    (q.length() - 1.0) * rx.min(rz)
}

/// The neck's axis: it leans forward going up, as a real neck does.
pub fn neck_center(y: f64) -> DVec3 {
    DVec3::new(0.0, y, -1.2 + 0.06 * (y + 12.0))
}

/// Signed distance (cm, negative inside) of the built-in head at `p`.
pub fn head_sdf(p: DVec3) -> f64 {
    let m = DVec3::new(p.x.abs(), p.y, p.z); // mirrored: paired features at +x
    let v = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);

    // Cranium and the mass of the face.
    let mut d = ellipsoid(p, v(0.0, 1.9, -0.2), v(7.7, 9.2, 9.3));
    d = smooth_union(d, ellipsoid(p, v(0.0, 0.6, 1.2), v(7.4, 6.0, 8.6)), 2.0);
    // Forehead: a broad, slightly flattened front.
    d = smooth_union(d, ellipsoid(p, v(0.0, 3.6, 4.2), v(6.2, 5.6, 5.6)), 1.5);
    // Upper face (maxilla) and cheeks.
    d = smooth_union(d, ellipsoid(p, v(0.0, -3.6, 4.4), v(5.9, 4.4, 5.3)), 1.8);
    // Mandible: a rounded wedge from the jaw angles to the chin.
    d = smooth_union(d, ellipsoid(p, v(0.0, -7.2, 3.6), v(5.4, 3.7, 5.3)), 1.6);
    d = smooth_union(
        d,
        round_cone(m, v(4.9, -5.6, 0.6), v(1.9, -9.9, 7.4), 1.35, 1.25),
        1.4,
    );
    // Chin.
    d = smooth_union(d, ellipsoid(p, v(0.0, -9.7, 7.7), v(2.2, 1.6, 1.6)), 1.0);
    // Cheekbones.
    d = smooth_union(d, ellipsoid(m, v(4.3, -1.9, 6.6), v(1.9, 1.3, 1.6)), 1.2);
    // Neck, blended generously into the jaw and the skull base; capped inside the head.
    let neck = elliptic_cylinder_y(p, neck_center, 5.3, 5.6).max(p.y + 2.0);
    d = smooth_union(d, neck, 3.0);

    // Brow ridge over the eyes, and the eye sockets under it.
    d = smooth_union(d, ellipsoid(m, v(2.7, 1.55, 8.15), v(2.5, 0.75, 1.05)), 0.9);
    d = smooth_union(d, ellipsoid(p, v(0.0, 1.2, 8.7), v(1.5, 1.0, 1.0)), 0.7);
    d = smooth_subtract(d, ellipsoid(m, v(3.3, 0.15, 9.75), v(1.6, 1.05, 1.0)), 0.6);
    // Eyeballs under closed lids.
    d = smooth_union(d, ellipsoid(m, v(3.2, 0.0, 7.85), v(1.3, 1.05, 1.2)), 0.25);

    // Nose: bridge, tip, wings (alae) and the base under the tip.
    d = smooth_union(
        d,
        round_cone(p, v(0.0, 0.7, 8.7), v(0.0, -2.7, 10.95), 0.8, 0.85),
        0.9,
    );
    d = smooth_union(
        d,
        ellipsoid(p, v(0.0, -2.95, 10.85), v(0.85, 0.85, 0.8)),
        0.35,
    );
    d = smooth_union(d, ellipsoid(m, v(1.2, -3.75, 9.6), v(0.68, 0.66, 0.8)), 0.7);
    d = smooth_union(
        d,
        ellipsoid(p, v(0.0, -3.95, 9.95), v(1.0, 0.45, 0.75)),
        0.3,
    );

    // Lips over the teeth: the muzzle, then upper and lower vermilion.
    d = smooth_union(d, ellipsoid(p, v(0.0, -6.4, 7.8), v(3.3, 2.4, 1.9)), 1.0);
    d = smooth_union(d, ellipsoid(p, v(0.0, -6.25, 9.35), v(2.45, 0.6, 0.8)), 0.4);
    d = smooth_union(d, ellipsoid(p, v(0.0, -7.3, 9.15), v(2.15, 0.62, 0.8)), 0.4);

    // Ears: flat lobes against the side of the head.
    d = smooth_union(d, ellipsoid(m, v(7.15, -1.0, -0.7), v(0.9, 2.8, 1.7)), 1.0);
    d
}
