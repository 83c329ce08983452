//! The standard muscle set and the six basic expressions, placed by rule from the 68
//! iBUG landmarks (DESIGN §3 "Muscles"). Positions are in the head frame's orientation
//! (+X the subject's left, +Y up, +Z front) and in units of the landmark scale `s`
//! (≈ 1 cm); the caller turns them back into mesh coordinates.
//!
//! Each linear muscle runs from a bone attachment, placed behind the skin at the bone the
//! anatomy names, to a skin insertion at a landmark; its zone is a cone of half-angle
//! 30–40° reaching 1.3 times the muscle's length, at full strength out to half of it.
//! Expressions are FACS action units (Ekman): happiness 6+12, sadness 1+4+15, surprise
//! 1+2+5+26, fear 1+2+4+5+7+20+26, anger 4+5+7+23, disgust 9+15+16.

use std::collections::BTreeMap;

use glam::DVec3;

use super::format::{Expression, Muscle};

/// Fraction of a muscle's length where its fall-off starts and ends.
const FALLOFF: (f64, f64) = (0.5, 1.3);

/// The landmark pairs (subject's left, right) the rules use.
const EYE_OUTER: (usize, usize) = (45, 36);
const EYE_INNER: (usize, usize) = (42, 39);
const LID_LOWER_INNER: (usize, usize) = (47, 40);
const BROW_INNER: (usize, usize) = (22, 21);
const BROW_INNER_MID: (usize, usize) = (23, 20);
const BROW_OUTER: (usize, usize) = (26, 17);
const NOSE_WING: (usize, usize) = (35, 31);
const MOUTH_CORNER: (usize, usize) = (54, 48);
const UPPER_LIP_SIDE: (usize, usize) = (53, 49);
const UPPER_LIP_INNER: (usize, usize) = (52, 50);
const LOWER_LIP_SIDE: (usize, usize) = (55, 59);
const JAW_LOW: (usize, usize) = (10, 6);
const JAW_CHIN: (usize, usize) = (9, 7);
const NASION: usize = 27;
const CHIN: usize = 8;
const LOWER_LIP_BOTTOM: usize = 57;
const UPPER_LIP_TOP: usize = 51;

/// The muscles and expressions for a head whose landmark `l` is at `p(l)` (frame
/// orientation) with landmark scale `s`.
pub(super) fn standard_muscles(
    p: &dyn Fn(usize) -> DVec3,
    s: f64,
) -> (Vec<Muscle>, Vec<Expression>) {
    let mut muscles = Vec::new();
    let mut linear = |name: String, attachment: DVec3, insertion: DVec3, angle: f64| {
        let len = attachment.distance(insertion);
        muscles.push(Muscle::Linear {
            name,
            attachment: attachment.to_array(),
            insertion: insertion.to_array(),
            zone_angle_deg: angle,
            falloff_start: FALLOFF.0 * len,
            falloff_end: FALLOFF.1 * len,
        });
    };
    for (side, sigma) in [("left", 1.0), ("right", -1.0)] {
        let pick = |pair: (usize, usize)| p(if sigma > 0.0 { pair.0 } else { pair.1 });
        // An offset in s units, x mirrored to the side.
        let off = |x: f64, y: f64, z: f64| DVec3::new(sigma * x, y, z) * s;
        let corner = pick(MOUTH_CORNER);
        // AU12: from the cheekbone below and beside the eye to the mouth corner.
        linear(
            format!("zygomatic_major_{side}"),
            pick(EYE_OUTER) + off(0.7, -1.5, -0.8),
            corner,
            40.0,
        );
        linear(
            format!("zygomatic_minor_{side}"),
            pick(EYE_OUTER) + off(-0.5, -2.0, -0.6),
            pick(UPPER_LIP_SIDE),
            35.0,
        );
        linear(
            format!("levator_labii_superioris_{side}"),
            pick(LID_LOWER_INNER) + off(0.0, -0.8, -0.4),
            pick(UPPER_LIP_INNER),
            35.0,
        );
        // AU9: the nose wing up towards the inner eye corner.
        linear(
            format!("levator_labii_alaeque_nasi_{side}"),
            pick(EYE_INNER) + off(-0.3, 0.2, -0.4),
            pick(NOSE_WING),
            30.0,
        );
        // AU15: the mouth corner down towards the jaw line.
        linear(
            format!("depressor_anguli_oris_{side}"),
            pick(JAW_LOW) + off(0.0, 0.5, -0.4),
            corner,
            40.0,
        );
        // AU16: the lower lip down.
        linear(
            format!("depressor_labii_inferioris_{side}"),
            pick(JAW_CHIN) + off(0.0, 0.7, -0.4),
            pick(LOWER_LIP_SIDE),
            35.0,
        );
        // AU17: the chin pad up towards the bone under the lower lip.
        linear(
            format!("mentalis_{side}"),
            p(LOWER_LIP_BOTTOM) + off(0.5, -0.8, -0.6),
            p(CHIN) + off(0.5, 1.2, 0.0),
            35.0,
        );
        // AU20: the mouth corner straight out towards the side of the face.
        linear(
            format!("risorius_{side}"),
            corner + off(4.0, 0.3, -1.0),
            corner,
            30.0,
        );
        // AU1 and AU2: the brows up towards the scalp.
        linear(
            format!("frontalis_inner_{side}"),
            pick(BROW_INNER) + off(0.0, 4.0, -0.4),
            pick(BROW_INNER),
            40.0,
        );
        linear(
            format!("frontalis_outer_{side}"),
            pick(BROW_OUTER) + off(-0.3, 4.0, -0.6),
            pick(BROW_OUTER),
            40.0,
        );
        // AU4: the inner brow in and down towards the nose bridge.
        linear(
            format!("corrugator_{side}"),
            p(NASION) + off(0.4, 0.5, -0.5),
            pick(BROW_INNER_MID),
            35.0,
        );
        // AU6: the cheek up towards the outer eye corner.
        linear(
            format!("orbicularis_oculi_{side}"),
            pick(EYE_OUTER) + off(-0.8, 0.2, -0.4),
            pick(EYE_OUTER) + off(-0.5, -1.8, 0.0),
            40.0,
        );
    }
    // AU23: the lips drawn together and forward.
    let (l, r) = (p(MOUTH_CORNER.0), p(MOUTH_CORNER.1));
    let (top, bottom) = (p(UPPER_LIP_TOP), p(LOWER_LIP_BOTTOM));
    let center = (l + r + top + bottom) / 4.0;
    muscles.push(Muscle::Sphincter {
        name: "orbicularis_oris".into(),
        center: (center + DVec3::new(0.0, 0.0, -0.8 * s)).to_array(),
        semi_axes: [
            0.5 * l.distance(r) * 1.35,
            0.5 * (top.y - bottom.y).abs() * 1.6,
        ],
        depth: 1.5 * s,
    });
    (muscles, standard_expressions())
}

/// The six basic expressions as contractions of the standard muscles and tags, and a
/// blink (AU45, both eyes).
fn standard_expressions() -> Vec<Expression> {
    let both = |name: &str, c: f64| [(format!("{name}_left"), c), (format!("{name}_right"), c)];
    let make = |name: &str, parts: Vec<(String, f64)>| Expression {
        name: name.into(),
        contractions: parts.into_iter().collect::<BTreeMap<_, _>>(),
    };
    let flat = |groups: &[[(String, f64); 2]], single: &[(&str, f64)]| -> Vec<(String, f64)> {
        groups
            .iter()
            .flat_map(|g| g.iter().cloned())
            .chain(single.iter().map(|(n, c)| (n.to_string(), *c)))
            .collect()
    };
    vec![
        make(
            "happiness",
            flat(
                &[both("orbicularis_oculi", 0.4), both("zygomatic_major", 0.6)],
                &[],
            ),
        ),
        make(
            "sadness",
            flat(
                &[
                    both("frontalis_inner", 0.7),
                    both("corrugator", 0.5),
                    both("depressor_anguli_oris", 0.8),
                ],
                &[],
            ),
        ),
        make(
            "surprise",
            flat(
                &[
                    both("frontalis_inner", 0.8),
                    both("frontalis_outer", 0.8),
                    both("upper_eyelid", 0.7),
                ],
                &[("jaw", 0.5)],
            ),
        ),
        make(
            "fear",
            flat(
                &[
                    both("frontalis_inner", 0.7),
                    both("frontalis_outer", 0.5),
                    both("corrugator", 0.4),
                    both("upper_eyelid", 0.6),
                    both("lower_eyelid", 0.5),
                    both("risorius", 0.7),
                ],
                &[("jaw", 0.3)],
            ),
        ),
        make(
            "anger",
            flat(
                &[
                    both("corrugator", 0.9),
                    both("upper_eyelid", 0.5),
                    both("lower_eyelid", 0.6),
                ],
                &[("orbicularis_oris", 0.7)],
            ),
        ),
        make(
            "disgust",
            flat(
                &[
                    both("levator_labii_alaeque_nasi", 0.8),
                    both("depressor_anguli_oris", 0.5),
                    both("depressor_labii_inferioris", 0.6),
                ],
                &[],
            ),
        ),
        make("blink", flat(&[both("blink", 1.0)], &[])),
    ]
}
