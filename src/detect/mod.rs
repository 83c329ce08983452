//! Finding the easy feature points on a head by geometric rules (paper §2): top of head,
//! nose tip, chin, the left and right extremes of the skull and the back of the head.
//!
//! The rules work on a mesh in the head frame (+Y up, +Z front) and measure everything
//! in units of the skull's breadth `B`, found from the top down, so they hold at any
//! resolution, in any unit, with holes at the eyes and mouth, an open neck, or a bust
//! and shoulders below the neck. A mesh that does not look like a head in the frame is
//! refused with the reason.

use glam::DVec3;

use crate::mesh::{Aabb, TriMesh, cast_ray};

/// Why a mesh was not accepted as a head.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// No protrusion at the front where a nose should be: the frame is probably wrong.
    #[error(
        "no nose found at the front: the point furthest forward at face height sticks out only {protrusion:.3} skull-breadths past the cheeks (a head has about 0.15); is the mesh's front axis right (--front), and its up axis (--up)?"
    )]
    NoNose { protrusion: f64 },
    /// The top region is not dome-shaped the way a skull is.
    #[error("the mesh does not look like a head with its top up: {0}; check --up")]
    NotAHead(String),
}

/// The six detected points (frame coordinates, exact surface points) and the
/// measurements behind them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadPoints {
    pub top_of_head: DVec3,
    pub nose_tip: DVec3,
    pub chin: DVec3,
    pub left_extreme: DVec3,
    pub right_extreme: DVec3,
    pub back_of_head: DVec3,
    /// Skull breadth B (frame units): the widest the head is near its top.
    pub breadth: f64,
    /// The mesh vertex nearest each point, in the order above.
    pub vertices: [u32; 6],
    /// Points the mesh does not have (a face-only or front-half scan), in the order
    /// above: [`detect_head_points_partial`] took them from its fallback.
    pub missing: [bool; 6],
}

/// The order of [`HeadPoints::vertices`], as rig detector names.
pub const DETECTED: [crate::rig::Detector; 6] = {
    use crate::rig::Detector::*;
    [
        TopOfHead,
        NoseTip,
        Chin,
        LeftExtreme,
        RightExtreme,
        BackOfHead,
    ]
};

impl HeadPoints {
    /// The point for a detector.
    pub fn point(&self, d: crate::rig::Detector) -> DVec3 {
        use crate::rig::Detector::*;
        match d {
            TopOfHead => self.top_of_head,
            NoseTip => self.nose_tip,
            Chin => self.chin,
            LeftExtreme => self.left_extreme,
            RightExtreme => self.right_extreme,
            BackOfHead => self.back_of_head,
        }
    }

    /// The vertex for a detector.
    pub fn vertex(&self, d: crate::rig::Detector) -> u32 {
        self.vertices[DETECTED
            .iter()
            .position(|x| *x == d)
            .expect("every detector is listed")]
    }
}

/// The used vertices of `mesh` with their indices.
fn used_vertices(mesh: &TriMesh) -> Vec<(u32, DVec3)> {
    let used = mesh.referenced_vertices();
    mesh.positions
        .iter()
        .enumerate()
        .filter(|(i, _)| used[*i])
        .map(|(i, p)| (i as u32, *p))
        .collect()
}

/// Skull breadth: the widest horizontal x-extent of thin slices within 0.55 breadths of
/// the top (a fixed point, started from the top quarter of the mesh): the parietal
/// width, above the ears, so ears, shoulders and a bust below do not count.
fn skull_breadth(vs: &[(u32, DVec3)], top: f64, height: f64) -> f64 {
    let width_between = |lo: f64| {
        let slices = 60;
        let step = (top - lo) / slices as f64;
        (0..slices)
            .map(|k| {
                let (a, b) = (top - (k + 1) as f64 * step, top - k as f64 * step);
                let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
                for (_, p) in vs.iter().filter(|(_, p)| p.y >= a && p.y < b) {
                    mn = mn.min(p.x);
                    mx = mx.max(p.x);
                }
                if mx > mn { mx - mn } else { 0.0 }
            })
            .fold(0.0, f64::max)
    };
    let mut b = width_between(top - 0.25 * height);
    for _ in 0..4 {
        b = width_between(top - 0.55 * b);
    }
    b
}

/// Centre (x, z) of the bounding box of the vertices within `half` of height `y`.
fn slice_center(vs: &[(u32, DVec3)], y: f64, half: f64) -> (f64, f64) {
    let slice: Vec<DVec3> = vs
        .iter()
        .map(|v| v.1)
        .filter(|p| (p.y - y).abs() < half)
        .collect();
    match Aabb::from_points(&slice) {
        Some(b) => (b.center().x, b.center().z),
        None => (0.0, 0.0),
    }
}

/// Finds the six easy points on `mesh` (in the head frame).
///
/// # Errors
/// [`DetectError`] when the mesh does not look like a head in the frame.
pub fn detect_head_points(mesh: &TriMesh) -> Result<HeadPoints, DetectError> {
    detect(mesh, None, NOSE_MIN, false)
}

/// As [`detect_head_points`], for a scan that may cover only part of the head: where a
/// ray from the skull's centre finds no surface (the back of a front-half scan, the
/// top or sides of a face-only one), the point is taken from `fallback` (the
/// prototype's point, where the prototype laid over the target has it) and marked in
/// [`HeadPoints::missing`]. The nose and chin must be there. `lined_up`: the mesh has
/// been laid over the prototype (turned by under 45°), so the frame is known to be
/// near the prototype's and a flatter nose is accepted ([`NOSE_MIN_LINED_UP`]).
///
/// # Errors
/// [`DetectError`] when the mesh does not look like a head's front in the frame.
pub fn detect_head_points_partial(
    mesh: &TriMesh,
    fallback: &HeadPoints,
    lined_up: bool,
) -> Result<HeadPoints, DetectError> {
    let min_nose = if lined_up {
        NOSE_MIN_LINED_UP
    } else {
        NOSE_MIN
    };
    detect(mesh, Some(fallback), min_nose, lined_up)
}

/// How far the nose tip must stick out past the cheeks (skull breadths) for a mesh to
/// count as a head facing +Z. Heads measured 0.14–0.24 (ICT's, the built-in head 0.20,
/// Demosthenes 0.19); turned backwards the back of the built-in head gave 0.095 and
/// Demosthenes' 0.010, so this catches many wrong frames but not all (one ICT head's
/// back gave 0.125).
const NOSE_MIN: f64 = 0.1;

/// The same once the mesh has been laid over the prototype: the widest identities have
/// flat noses between full cheeks (one σ = 1.8 ICT head measured 0.071 and was refused
/// as "no nose" at [`NOSE_MIN`]).
const NOSE_MIN_LINED_UP: f64 = 0.05;

fn detect(
    mesh: &TriMesh,
    fallback: Option<&HeadPoints>,
    min_nose: f64,
    lined_up: bool,
) -> Result<HeadPoints, DetectError> {
    let vs = used_vertices(mesh);
    let bbox = mesh.bbox();
    let pick = |what: &str, filter: &dyn Fn(DVec3) -> bool, key: &dyn Fn(DVec3) -> f64| {
        vs.iter()
            .filter(|(_, p)| filter(*p))
            .max_by(|a, b| key(a.1).total_cmp(&key(b.1)))
            .copied()
            .ok_or_else(|| DetectError::NotAHead(format!("no vertex where the {what} should be")))
    };
    let (_, top) = pick("top of the head", &|_| true, &|p| p.y)?;
    let b = skull_breadth(&vs, top.y, bbox.size().y);
    if b.is_nan() || b <= 0.05 * bbox.size().y {
        return Err(DetectError::NotAHead(format!(
            "the part near the top is only {b:.3} wide for a height of {:.3}",
            bbox.size().y
        )));
    }
    // The head's vertical axis, from the skull's extent half a breadth below the top.
    let (x_mid, z_mid) = slice_center(&vs, top.y - 0.45 * b, 0.1 * b);
    // Laid over the prototype, the head's midplane is the prototype's, x = 0; the
    // slice's centre is off it on a scan that lacks one side.
    let x_mid = if lined_up { 0.0 } else { x_mid };
    let (nose_i, nose) = pick(
        "nose tip",
        &|p| p.y < top.y - 0.45 * b && p.y > top.y - 1.25 * b && (p.x - x_mid).abs() < 0.2 * b,
        &|p| p.z,
    )?;
    // A nose sticks out past the cheeks at its own height.
    // Each cheek's front-most point a quarter breadth to the side; their mean, so a
    // turned head (one cheek forward, one back) still measures its nose.
    let cheek = |side: f64| {
        vs.iter()
            .map(|v| v.1)
            .filter(|p| {
                (p.y - nose.y).abs() < 0.04 * b
                    && (side * (p.x - nose.x) - 0.25 * b).abs() < 0.05 * b
            })
            .map(|p| p.z)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let cheeks = 0.5 * (cheek(1.0) + cheek(-1.0));
    let protrusion = (nose.z - cheeks) / b;
    if protrusion.is_nan() || protrusion <= min_nose {
        return Err(DetectError::NoNose {
            protrusion: if protrusion.is_finite() {
                protrusion
            } else {
                0.0
            },
        });
    }
    if nose.z < z_mid {
        return Err(DetectError::NoNose { protrusion: 0.0 });
    }
    let (beta_s, beta_c) = 35f64.to_radians().sin_cos();
    let (chin_i, chin) = pick(
        "chin",
        &|p| p.y < nose.y - 0.2 * b && p.y > nose.y - 0.75 * b && (p.x - x_mid).abs() < 0.12 * b,
        &|p| p.z * beta_c - p.y * beta_s,
    )?;
    // Flat parts of the skull have no extreme point worth the name (the highest vertex
    // of a flat crown wanders by centimetres between heads), so the top, the sides and
    // the back are where rays from the skull's centre meet the surface.
    let center_y = top.y - 0.35 * b;
    let (cx, cz) = slice_center(&vs, center_y, 0.05 * b);
    let center = DVec3::new(cx, center_y, cz);
    let mut missing = [false; 6];
    let mut ray = |slot: usize, what: &str, origin: DVec3, dir: DVec3| {
        if let Some(h) = cast_ray(mesh, origin, dir) {
            return Ok((h.nearest_corner(mesh), h.point));
        }
        match fallback {
            Some(f) => {
                missing[slot] = true;
                let p = f.point(DETECTED[slot]);
                let nearest = vs
                    .iter()
                    .min_by(|a, b| a.1.distance(p).total_cmp(&b.1.distance(p)))
                    .map_or(0, |v| v.0);
                Ok((nearest, p))
            }
            None => Err(DetectError::NotAHead(format!(
                "a ray from the skull's centre {origin:.3} along {dir} finds no {what}"
            ))),
        }
    };
    let (top_i, top) = ray(0, "top of the head", center, DVec3::Y)?;
    let (left_i, left) = ray(3, "left side", center, DVec3::X)?;
    let (right_i, right) = ray(4, "right side", center, DVec3::NEG_X)?;
    let back_origin = DVec3::new(center.x, top.y - 0.45 * b, center.z);
    let (back_i, back) = ray(5, "back of the head", back_origin, DVec3::NEG_Z)?;
    Ok(HeadPoints {
        missing,
        top_of_head: top,
        nose_tip: nose,
        chin,
        left_extreme: left,
        right_extreme: right,
        back_of_head: back,
        breadth: b,
        vertices: [top_i, nose_i, chin_i, left_i, right_i, back_i],
    })
}
