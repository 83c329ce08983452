//! Meshes the built-in head's distance field as a radial graph about a centre inside
//! the head: every vertex is the outermost surface point in its direction (θ azimuth
//! from +Z towards +X, φ polar angle from +Y). A radial graph cannot intersect itself,
//! and the grid gives exact mirror symmetry and a known place for every landmark.
//!
//! The grid: a pole at the top of the head, rings of `columns` vertices (denser at the
//! front), rows denser over the face, a slit along one row between the lips (the
//! two lips get separate vertices, a fraction of a millimetre apart, so the jaw can
//! open later) and an open ring where the neck is cut.

use glam::DVec3;

use super::shape::head_sdf;

/// Parameters of the radial grid. `Default` gives the built-in head (about 5.4k
/// triangles).
#[derive(Debug, Clone)]
pub struct GridParams {
    /// Vertices per ring; even, so the grid is mirror-symmetric about x = 0.
    pub columns: usize,
    /// Rings from just below the pole down to the under-chin (θ-independent φ).
    pub head_rows: usize,
    /// Rings from the under-chin down to the neck cut.
    pub neck_rows: usize,
    /// The centre rays start from, inside the head (cm).
    pub center: DVec3,
    /// Height of the neck cut (cm).
    pub neck_cut_y: f64,
    /// Polar angle of the last head ring (radians).
    pub phi_low: f64,
    /// Ratio of column spacing at the back to that at the front, via a sine warp.
    pub front_density: f64,
}

impl Default for GridParams {
    fn default() -> Self {
        GridParams {
            columns: 72,
            head_rows: 32,
            neck_rows: 6,
            center: DVec3::new(0.0, -4.0, 1.5),
            neck_cut_y: -18.5,
            phi_low: 142f64.to_radians(),
            front_density: 0.6,
        }
    }
}

/// Where the grid puts a node before it is turned into a position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Node {
    pub theta: f64,
    pub phi: f64,
}

/// Unit direction of (θ, φ).
pub fn direction(theta: f64, phi: f64) -> DVec3 {
    DVec3::new(phi.sin() * theta.sin(), phi.cos(), phi.sin() * theta.cos())
}

/// (θ, φ) of the direction from `center` to `p`; θ in (−π, π].
pub fn angles_of(center: DVec3, p: DVec3) -> Node {
    let d = (p - center).normalize();
    Node {
        theta: d.x.atan2(d.z),
        phi: d.y.clamp(-1.0, 1.0).acos(),
    }
}

/// The outermost point where the ray from `center` in direction `d` leaves the head,
/// or `None` when it never leaves within 30 cm (straight down the open neck).
pub fn cast_to_surface(center: DVec3, d: DVec3) -> Option<DVec3> {
    const STEP: f64 = 0.04;
    const MAX: f64 = 30.0;
    let f = |r: f64| head_sdf(center + r * d);
    // The ray's samples r_0 = 0, r_k+1 = r_k + STEP up to the first at or past MAX. The
    // last exit is the last k with r_k inside and r_k+1 not: walked from the far end
    // inwards, the first inside sample, so the samples beyond the skin are never
    // evaluated (the same answer as walking outwards, bit for bit, in 3/5 of the time).
    let mut rs = vec![0.0];
    let mut r: f64 = 0.0;
    while r < MAX {
        r += STEP;
        rs.push(r);
    }
    if f(r) < 0.0 {
        return None;
    }
    let k = (0..rs.len() - 1).rev().find(|&k| f(rs[k]) < 0.0)?;
    let (mut lo, mut hi) = (rs[k], rs[k + 1]);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(center + 0.5 * (lo + hi) * d)
}

/// Column azimuths: θ_c for c in 0..n, θ_0 = 0 (front midline), θ_{n/2} = π, and
/// θ_{n−c} = −θ_c, spaced `(1−β)` : `(1+β)` front to back.
pub fn column_angles(n: usize, beta: f64) -> Vec<f64> {
    (0..n)
        .map(|c| {
            let u = c as f64 / n as f64;
            let t = 2.0 * std::f64::consts::PI * u - beta * (2.0 * std::f64::consts::PI * u).sin();
            if t > std::f64::consts::PI {
                t - 2.0 * std::f64::consts::PI
            } else {
                t
            }
        })
        .collect()
}

/// `count` values in (a, b] spaced inversely to `density`: values a + …, ending at b.
pub fn warp(count: usize, a: f64, b: f64, density: impl Fn(f64) -> f64) -> Vec<f64> {
    const SAMPLES: usize = 4000;
    let mut cdf = vec![0.0; SAMPLES + 1];
    for i in 0..SAMPLES {
        let x = a + (b - a) * (i as f64 + 0.5) / SAMPLES as f64;
        cdf[i + 1] = cdf[i] + density(x);
    }
    let total = cdf[SAMPLES];
    (1..=count)
        .map(|k| {
            let target = total * k as f64 / count as f64;
            let i = cdf.partition_point(|&c| c < target).clamp(1, SAMPLES);
            let frac = (target - cdf[i - 1]) / (cdf[i] - cdf[i - 1]);
            a + (b - a) * ((i - 1) as f64 + frac) / SAMPLES as f64
        })
        .collect()
}

/// Polar angle at which the neck surface reaches `cut_y` in azimuth θ.
pub fn neck_cut_phi(center: DVec3, theta: f64, phi_low: f64, cut_y: f64) -> f64 {
    let y_at = |phi: f64| {
        cast_to_surface(center, direction(theta, phi)).map_or(f64::NEG_INFINITY, |p| p.y)
    };
    let (mut lo, mut hi) = (phi_low, std::f64::consts::PI - 1e-3);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if y_at(mid) > cut_y {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warp_is_increasing_ends_at_b_and_denser_where_asked() {
        let v = warp(20, 0.0, 1.0, |x| if x < 0.5 { 3.0 } else { 1.0 });
        assert_eq!(v.len(), 20);
        assert!((v[19] - 1.0).abs() < 1e-9);
        assert!(v.windows(2).all(|w| w[1] > w[0]));
        // Three quarters of the mass lies below 0.5: 15 of 20 values.
        assert_eq!(v.iter().filter(|&&x| x < 0.5 - 1e-9).count(), 14);
        assert!((v[14] - 0.5).abs() < 1e-3);
    }

    #[test]
    fn columns_are_mirror_symmetric_and_denser_at_the_front() {
        let t = column_angles(72, 0.6);
        assert_eq!(t[0], 0.0);
        assert!((t[36].abs() - std::f64::consts::PI).abs() < 1e-12);
        for c in 1..36 {
            assert!((t[c] + t[72 - c]).abs() < 1e-12, "column {c}");
        }
        assert!(t[1] - t[0] < 0.5 * (t[36].abs() - t[35]));
    }

    #[test]
    fn direction_and_angles_invert_each_other() {
        let c = DVec3::new(0.3, -1.0, 2.0);
        for (theta, phi) in [(0.2, 1.0), (-2.5, 0.3), (1.4, 2.9)] {
            let n = angles_of(c, c + 3.0 * direction(theta, phi));
            assert!((n.theta - theta).abs() < 1e-12 && (n.phi - phi).abs() < 1e-12);
        }
    }
}
