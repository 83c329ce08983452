//! Muscles (paper §6, ref. [12]; DESIGN §3 "Muscles"): a rig's contractions turned into
//! vertex positions. Waters' linear muscles pull the skin in a cone around their axis
//! towards the bone attachment; the elliptical sphincter squeezes the mouth towards its
//! centre line; the jaw and eyelid tags rotate their vertices about their pivots. Every
//! displacement is computed from the rest shape and added, so the result does not depend
//! on the order of the muscles, and a mirror-symmetric rig gives mirror-symmetric
//! faces.

pub mod clip;

use std::collections::BTreeMap;

use glam::{DMat3, DQuat, DVec3};

use crate::rig::{Expression, Muscle, Pivot, Rig, Tag, TagKind};

pub use clip::{Channel, Clip, ClipError};

/// Jaw rotation at full contraction, degrees (a wide-open mouth).
pub const JAW_MAX_DEG: f64 = 20.0;
/// Eyelid rotation at full contraction, degrees; positive contractions raise the lid.
pub const EYELID_MAX_DEG: f64 = 15.0;
/// How far the sphincter draws the lips towards its centre line at full contraction,
/// as a fraction of their offset.
const SPHINCTER_SQUEEZE: f64 = 0.45;
/// How far it pushes the lips forward at full contraction, in semi-heights.
const SPHINCTER_PUCKER: f64 = 0.35;

/// Why a set of contractions could not be applied.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MuscleError {
    #[error("no muscle or tag is named '{0}' in the rig (it has: {1})")]
    Unknown(String, String),
    #[error("the contraction of '{name}' is {value}: it must be a number in [0, 1]")]
    OutOfRange { name: String, value: f64 },
    #[error("the rig has {rig} vertices but the mesh {mesh}")]
    WrongMesh { rig: usize, mesh: usize },
    #[error("no expression is named '{0}' in the rig (it has: {1})")]
    UnknownExpression(String, String),
}

/// Waters' linear muscle at contraction `k`: the displacement of `v`.
///
/// A vertex at distance d from the attachment and angle α from the muscle's axis moves
/// by −k·(cos α / cos θ − 1)·R(d)·(v − attachment) when α < θ and d < end, with
/// R(d) = 1 below `start` and cos(90°·(d − start)/(end − start)) up to `end`.
pub fn linear_displacement(
    v: DVec3,
    attachment: DVec3,
    insertion: DVec3,
    zone_angle_deg: f64,
    start: f64,
    end: f64,
    k: f64,
) -> DVec3 {
    let p = v - attachment;
    let d = p.length();
    if d >= end || d == 0.0 {
        return DVec3::ZERO;
    }
    let axis = (insertion - attachment).normalize();
    let cos_a = p.dot(axis) / d;
    let cos_t = zone_angle_deg.to_radians().cos();
    if cos_a <= cos_t {
        return DVec3::ZERO;
    }
    let r = if d <= start {
        1.0
    } else {
        (std::f64::consts::FRAC_PI_2 * (d - start) / (end - start)).cos()
    };
    -k * (cos_a / cos_t - 1.0) * r * p
}

/// The elliptical sphincter at contraction `k`, in the head frame (`to_frame` rotates
/// mesh coordinates into it): lips inside the ellipse and in front of the plane `depth`
/// behind its centre are drawn towards the centre line and pushed forward, most at the
/// centre and not at all at the rim.
fn sphincter_displacement(
    v: DVec3,
    center: DVec3,
    semi_axes: [f64; 2],
    depth: f64,
    to_frame: DMat3,
    k: f64,
) -> DVec3 {
    let q = to_frame * (v - center);
    if q.z < -depth {
        return DVec3::ZERO;
    }
    let r2 = (q.x / semi_axes[0]).powi(2) + (q.y / semi_axes[1]).powi(2);
    if r2 >= 1.0 {
        return DVec3::ZERO;
    }
    let f = (std::f64::consts::FRAC_PI_2 * r2.sqrt()).cos();
    let local = DVec3::new(
        -SPHINCTER_SQUEEZE * k * f * q.x,
        -SPHINCTER_SQUEEZE * k * f * q.y,
        SPHINCTER_PUCKER * k * f * semi_axes[1],
    );
    to_frame.transpose() * local
}

/// The rotation angle of tag `t` at contraction `k`, signed so that a positive
/// contraction opens the jaw (the chin goes down), raises an eyelid and closes a blink.
fn tag_angle(t: &Tag, axis: DVec3, to_frame: DMat3, k: f64) -> f64 {
    let kind = t.kind;
    let max = t
        .max_deg
        .unwrap_or(match kind {
            TagKind::Jaw => JAW_MAX_DEG,
            TagKind::EyelidUpper | TagKind::EyelidLower => EYELID_MAX_DEG,
            TagKind::Blink => 0.0,
        })
        .to_radians();
    // A point in front of the pivot: which way does a positive turn move it?
    let front = to_frame.transpose() * DVec3::Z;
    let up = to_frame.transpose() * DVec3::Y;
    let probe = front - up * 0.25;
    let moved = DQuat::from_axis_angle(axis, 0.1) * probe;
    let rises = (moved - probe).dot(up) > 0.0;
    let wanted_up = !matches!(kind, TagKind::Jaw | TagKind::Blink);
    let sign = if rises == wanted_up { 1.0 } else { -1.0 };
    sign * k * max
}

/// The turn about `pivot` that takes the mean of `upper` (an upper lid's edge) onto
/// the mean of `lower` (the lower lid's), degrees: what closes an eye.
pub fn closing_deg(upper: &[DVec3], lower: &[DVec3], pivot: &Pivot) -> f64 {
    let axis = DVec3::from_array(pivot.axis).normalize();
    let origin = DVec3::from_array(pivot.origin);
    let across = |ps: &[DVec3]| {
        let p = ps.iter().copied().sum::<DVec3>() / ps.len().max(1) as f64 - origin;
        p - axis * p.dot(axis)
    };
    let (u, l) = (across(upper), across(lower));
    u.cross(l).dot(axis).atan2(u.dot(l)).abs().to_degrees()
}

/// The rest positions `rest` of `rig`'s mesh deformed by `contractions` (muscle or tag
/// name → 0..1), each scaled by `intensity`.
///
/// # Errors
/// [`MuscleError`] for a name the rig lacks, a contraction outside [0, 1] or not a
/// number, or a mesh of another size.
pub fn deform(
    rest: &[DVec3],
    rig: &Rig,
    contractions: &BTreeMap<String, f64>,
    intensity: f64,
) -> Result<Vec<DVec3>, MuscleError> {
    if rest.len() != rig.vertex_count {
        return Err(MuscleError::WrongMesh {
            rig: rig.vertex_count,
            mesh: rest.len(),
        });
    }
    for (name, &c) in contractions {
        let known = rig.muscles.iter().any(|m| m.name() == name)
            || rig.tags.iter().any(|t| &t.name == name);
        if !known {
            let names: Vec<&str> = rig
                .muscles
                .iter()
                .map(|m| m.name())
                .chain(rig.tags.iter().map(|t| t.name.as_str()))
                .collect();
            return Err(MuscleError::Unknown(name.clone(), names.join(", ")));
        }
        if !(0.0..=1.0).contains(&c) {
            return Err(MuscleError::OutOfRange {
                name: name.clone(),
                value: c,
            });
        }
    }
    if !(0.0..=1.0).contains(&intensity) {
        return Err(MuscleError::OutOfRange {
            name: "intensity".into(),
            value: intensity,
        });
    }
    let to_frame = rig.to_frame_rotation();
    let k_of = |name: &str| intensity * contractions.get(name).copied().unwrap_or(0.0);
    let mut out = rest.to_vec();
    for m in &rig.muscles {
        let k = k_of(m.name());
        if k == 0.0 {
            continue;
        }
        match m {
            Muscle::Linear {
                attachment,
                insertion,
                zone_angle_deg,
                falloff_start,
                falloff_end,
                ..
            } => {
                let (a, i) = (
                    DVec3::from_array(*attachment),
                    DVec3::from_array(*insertion),
                );
                for (o, v) in out.iter_mut().zip(rest) {
                    *o += linear_displacement(
                        *v,
                        a,
                        i,
                        *zone_angle_deg,
                        *falloff_start,
                        *falloff_end,
                        k,
                    );
                }
            }
            Muscle::Sphincter {
                center,
                semi_axes,
                depth,
                ..
            } => {
                let c = DVec3::from_array(*center);
                for (o, v) in out.iter_mut().zip(rest) {
                    *o += sphincter_displacement(*v, c, *semi_axes, *depth, to_frame, k);
                }
            }
        }
    }
    for t in &rig.tags {
        let k = k_of(&t.name);
        if k == 0.0 {
            continue;
        }
        let origin = DVec3::from_array(t.pivot.origin);
        let axis = DVec3::from_array(t.pivot.axis).normalize();
        let angle = tag_angle(t, axis, to_frame, k);
        for (&v, &w) in t.vertices.iter().zip(&t.weights) {
            let p = rest[v as usize] - origin;
            let turned = DQuat::from_axis_angle(axis, w * angle) * p;
            out[v as usize] += turned - p;
        }
    }
    Ok(out)
}

/// The rig's expression `name`.
///
/// # Errors
/// [`MuscleError::UnknownExpression`] naming the ones it has.
pub fn expression<'a>(rig: &'a Rig, name: &str) -> Result<&'a Expression, MuscleError> {
    rig.expressions
        .iter()
        .find(|e| e.name == name)
        .ok_or_else(|| {
            let names: Vec<&str> = rig.expressions.iter().map(|e| e.name.as_str()).collect();
            MuscleError::UnknownExpression(name.into(), names.join(", "))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_linear_muscle_pulls_inside_its_cone_only() {
        let a = DVec3::ZERO;
        let i = DVec3::new(0.0, 0.0, 4.0);
        // On the axis, inside the fall-off: pulled towards the attachment.
        let d = linear_displacement(DVec3::new(0.0, 0.0, 3.0), a, i, 40.0, 2.0, 6.0, 1.0);
        assert!(d.z < 0.0 && d.x == 0.0 && d.y == 0.0, "{d}");
        // Outside the cone, beyond the end, and at zero contraction: nothing.
        for v in [DVec3::new(3.0, 0.0, 1.0), DVec3::new(0.0, 0.0, 7.0)] {
            assert_eq!(
                linear_displacement(v, a, i, 40.0, 2.0, 6.0, 1.0),
                DVec3::ZERO
            );
        }
        let v = DVec3::new(0.3, 0.0, 3.0);
        assert_eq!(
            linear_displacement(v, a, i, 40.0, 2.0, 6.0, 0.0),
            DVec3::ZERO
        );
        // Never past the attachment.
        assert!(linear_displacement(v, a, i, 40.0, 2.0, 6.0, 1.0).length() < v.length());
    }
}
