//! Rigging by rule: feature points, regions, tags, muscles and expressions placed on any
//! head mesh from its 68 iBUG landmarks. The built-in prototype and a user's own
//! prototype go through these same rules (DESIGN §5).
//!
//! Everything is measured in the head frame's orientation (+Y up, +Z front) and in
//! units of the landmarks' own scale `s` (outer eye-corner distance / 9, about 1 cm on
//! an adult), so the rules hold for any units. Face points come from the landmarks;
//! points over the scalp, ears, under the chin and on the neck are placed by rays from
//! inside the head, because an RBF driven by face points alone extrapolates badly there.

use glam::DVec3;

use super::format::{Detector, FeaturePoint, Muscle, Pivot, Region, Rig, Tag, TagKind};
use super::landmarks::LANDMARK_COUNT;
use super::muscle_rules::standard_muscles;
use super::{RIG_FORMAT, RIG_VERSION, RigError};
use crate::detect::{DETECTED, detect_head_points};
use crate::mesh::{AxisConvention, Similarity, TriMesh, UprightTurn, cast_ray};

/// Options for [`rig_from_landmarks`].
#[derive(Debug, Clone, Default)]
pub struct RigOptions {
    /// Which of the mesh's own axes are up and front.
    pub convention: AxisConvention,
    /// Where the mesh is turned any way in its file: the turn applied before
    /// `convention` ([`crate::mesh::upright_turn`]).
    pub turn: Option<UprightTurn>,
}

/// Landmarks that become feature points, with their names; the GA searches for them.
/// The nose tip and the chin are not among them: they are found by the same detector
/// on the prototype as on the target, so both sides of the pair mean the same point.
const LANDMARK_FEATURES: [(usize, &str); 26] = [
    (0, "jaw_00"),
    (2, "jaw_02"),
    (4, "jaw_04"),
    (6, "jaw_06"),
    (10, "jaw_10"),
    (12, "jaw_12"),
    (14, "jaw_14"),
    (16, "jaw_16"),
    (17, "right_brow_outer"),
    (19, "right_brow_mid"),
    (21, "right_brow_inner"),
    (22, "left_brow_inner"),
    (24, "left_brow_mid"),
    (26, "left_brow_outer"),
    (27, "nasion"),
    (31, "right_nose_wing"),
    (33, "subnasale"),
    (35, "left_nose_wing"),
    (36, "right_eye_outer"),
    (39, "right_eye_inner"),
    (42, "left_eye_inner"),
    (45, "left_eye_outer"),
    (48, "right_mouth_corner"),
    (51, "upper_lip_top"),
    (54, "left_mouth_corner"),
    (57, "lower_lip_bottom"),
];

/// Head points cast from the head centre: (name, azimuth from front towards +x,
/// elevation above the eye line), degrees.
const HEAD_RAYS: [(&str, f64, f64); 10] = [
    ("forehead_center", 0.0, 45.0),
    ("forehead_left", 28.0, 38.0),
    ("forehead_right", -28.0, 38.0),
    ("temple_left", 62.0, 18.0),
    ("temple_right", -62.0, 18.0),
    ("cheek_left", 38.0, -22.0),
    ("cheek_right", -38.0, -22.0),
    ("crown_back", 180.0, 50.0),
    ("occiput", 180.0, -12.0),
    ("crown_top_back", 180.0, 75.0),
];

/// The frame-oriented measurements every rule uses.
struct Measure<'a> {
    /// The mesh rotated into the frame's orientation (not scaled or moved).
    mesh: TriMesh,
    used: Vec<bool>,
    lm: &'a [u32; LANDMARK_COUNT],
    /// Landmark-based scale, ≈ 1 cm on an adult head.
    s: f64,
    mid_x: f64,
    eye_y: f64,
    brow_y: f64,
    top_y: f64,
    /// A point inside the head at eye level, half-way between nasion and back of head.
    center: DVec3,
}

impl Measure<'_> {
    fn p(&self, landmark: usize) -> DVec3 {
        self.mesh.positions[self.lm[landmark] as usize]
    }

    /// Used vertices as (index, position).
    fn vertices(&self) -> impl Iterator<Item = (u32, DVec3)> + '_ {
        self.mesh
            .positions
            .iter()
            .enumerate()
            .filter(|(i, _)| self.used[*i])
            .map(|(i, p)| (i as u32, *p))
    }

    /// The vertex nearest where the ray from `origin` along `dir` first meets the mesh.
    fn ray(&self, what: &str, origin: DVec3, dir: DVec3) -> Result<u32, RigError> {
        cast_ray(&self.mesh, origin, dir)
            .map(|h| h.nearest_corner(&self.mesh))
            .ok_or_else(|| {
                RigError::Rule(format!(
                    "the ray for {what} from {origin:.2} along {dir:.2} misses the mesh"
                ))
            })
    }
}

/// The feature point name of each detector.
pub fn detector_name(d: Detector) -> &'static str {
    match d {
        Detector::TopOfHead => "top_of_head",
        Detector::NoseTip => "nose_tip",
        Detector::Chin => "chin",
        Detector::LeftExtreme => "left_extreme",
        Detector::RightExtreme => "right_extreme",
        Detector::BackOfHead => "back_of_head",
    }
}

/// Unit direction from azimuth (from +Z towards +X) and elevation, degrees.
fn dir_deg(azimuth: f64, elevation: f64) -> DVec3 {
    let (a, e) = (azimuth.to_radians(), elevation.to_radians());
    DVec3::new(e.cos() * a.sin(), e.sin(), e.cos() * a.cos())
}

/// Makes a rig for `mesh` from the vertices of its 68 iBUG landmarks. `mesh_name` is
/// stored as the rig's mesh file.
///
/// # Errors
/// [`RigError::Invalid`] for a landmark vertex out of range, and [`RigError::Rule`]
/// when a rule cannot place a point (the mesh is not a head in the stated frame).
pub fn rig_from_landmarks(
    mesh: &TriMesh,
    landmarks: &[u32; LANDMARK_COUNT],
    options: &RigOptions,
    mesh_name: &str,
) -> Result<Rig, RigError> {
    for (i, &v) in landmarks.iter().enumerate() {
        if v as usize >= mesh.vertex_count() {
            return Err(RigError::Invalid {
                path: "landmarks".into(),
                field: format!("landmark {i}"),
                value: v.to_string(),
                problem: format!(
                    "vertex index out of range (the mesh has {} vertices)",
                    mesh.vertex_count()
                ),
            });
        }
    }
    let rot = Similarity {
        rotation: options.convention.rotation_after(options.turn),
        ..Similarity::IDENTITY
    };
    let framed = mesh.transformed(&rot);
    let used = framed.referenced_vertices();
    let mut m = Measure {
        used,
        lm: landmarks,
        s: 1.0,
        mid_x: 0.0,
        eye_y: 0.0,
        brow_y: 0.0,
        top_y: 0.0,
        center: DVec3::ZERO,
        mesh: framed,
    };
    m.s = m.p(45).distance(m.p(36)) / 9.0;
    if m.s.is_nan() || m.s <= 0.0 {
        return Err(RigError::Rule(
            "the outer eye corners (36, 45) coincide".into(),
        ));
    }
    if m.p(45).x <= m.p(36).x {
        return Err(RigError::Rule(format!(
            "landmark 45 (left outer eye corner) is not on the +x side of landmark 36: the mesh is mirrored or the frame (up {}, front {}) is wrong",
            options.convention.up, options.convention.front
        )));
    }
    m.mid_x = [8, 27, 30, 33, 51, 57]
        .iter()
        .map(|&i| m.p(i).x)
        .sum::<f64>()
        / 6.0;
    m.eye_y = [36, 39, 42, 45].iter().map(|&i| m.p(i).y).sum::<f64>() / 4.0;
    m.brow_y = (17..=26).map(|i| m.p(i).y).sum::<f64>() / 10.0;
    let detected = detect_head_points(&m.mesh)
        .map_err(|e| RigError::Rule(format!("the mesh is not a head in the stated frame: {e}")))?;
    m.top_y = detected.top_of_head.y;
    let back_z = detected.back_of_head.z;
    m.center = DVec3::new(m.mid_x, m.eye_y, 0.5 * (m.p(27).z + back_z));

    let mut points: Vec<FeaturePoint> = Vec::new();
    let mut push = |name: &str, vertex: u32, detect: Option<Detector>| {
        points.push(FeaturePoint {
            name: name.into(),
            vertex,
            detect,
        })
    };
    for d in DETECTED {
        push(detector_name(d), detected.vertex(d), Some(d));
    }
    for (l, name) in LANDMARK_FEATURES {
        push(name, landmarks[l], None);
    }
    for (name, az, el) in HEAD_RAYS {
        push(name, m.ray(name, m.center, dir_deg(az, el))?, None);
    }
    // Ears: from the side of the head at about nose height, behind the jaw's top.
    let ear_y = 0.5 * (m.eye_y + m.p(33).y);
    for (name, side, l) in [("ear_left", 1.0, 16), ("ear_right", -1.0, 0)] {
        let origin = DVec3::new(m.mid_x, ear_y, m.p(l).z - 2.5 * m.s);
        push(name, m.ray(name, origin, DVec3::new(side, 0.0, 0.0))?, None);
    }
    // Under the chin: straight down from inside the jaw, behind the chin.
    let chin = m.p(8);
    let under = DVec3::new(m.mid_x, chin.y + 1.0 * m.s, chin.z - 2.5 * m.s);
    push(
        "under_chin",
        m.ray("under_chin", under, DVec3::NEG_Y)?,
        None,
    );
    // Neck: four rays from the neck's axis, below the chin.
    let neck_y = chin.y - 0.35 * (m.eye_y - chin.y);
    let ring: Vec<DVec3> = m
        .vertices()
        .filter(|(_, p)| (p.y - neck_y).abs() < 0.5 * m.s)
        .map(|(_, p)| p)
        .collect();
    if ring.is_empty() {
        return Err(RigError::Rule(format!(
            "no neck below the chin: no vertex at height {neck_y:.2} (the chin is at {:.2})",
            chin.y
        )));
    }
    let neck_c = ring.iter().sum::<DVec3>() / ring.len() as f64;
    let neck_c = DVec3::new(m.mid_x, neck_y, neck_c.z);
    for (name, d) in [
        ("neck_front", DVec3::Z),
        ("neck_back", DVec3::NEG_Z),
        ("neck_left", DVec3::X),
        ("neck_right", DVec3::NEG_X),
    ] {
        push(name, m.ray(name, neck_c, d)?, None);
    }
    // Two rules may pick the same vertex on a coarse mesh: keep the first.
    let mut seen = std::collections::HashSet::new();
    points.retain(|f| seen.insert(f.vertex));

    let (regions, tags) = place_regions_and_tags(&m, neck_y);
    let (muscles, expressions) = standard_muscles(&|l| m.p(l), m.s);
    let rig = Rig {
        format: RIG_FORMAT.into(),
        version: RIG_VERSION,
        mesh: mesh_name.into(),
        vertex_count: mesh.vertex_count(),
        triangle_count: mesh.triangle_count(),
        frame: options.convention,
        frame_turn: options.turn,
        landmarks68: Some(landmarks.to_vec()),
        feature_points: points,
        regions,
        tags,
        muscles,
        expressions,
    };
    // Tag pivots and muscles were computed in the frame's orientation: take them back.
    let back_rot = rot.inverse();
    let back = |p: &mut [f64; 3]| *p = back_rot.apply(DVec3::from_array(*p)).to_array();
    let mut rig = rig;
    for mu in &mut rig.muscles {
        match mu {
            Muscle::Linear {
                attachment,
                insertion,
                ..
            } => {
                back(attachment);
                back(insertion);
            }
            Muscle::Sphincter { center, .. } => back(center),
        }
    }
    let rig = Rig {
        tags: rig
            .tags
            .into_iter()
            .map(|mut t| {
                t.pivot.origin = back_rot.apply(DVec3::from_array(t.pivot.origin)).to_array();
                t.pivot.axis = back_rot
                    .apply_direction(DVec3::from_array(t.pivot.axis))
                    .to_array();
                t
            })
            .collect(),
        ..rig
    };
    rig.validate(std::path::Path::new(mesh_name))?;
    Ok(rig)
}

/// `true` when (x, y) lies inside the polygon `poly` (even–odd rule).
fn inside_polygon(poly: &[(f64, f64)], x: f64, y: f64) -> bool {
    let mut inside = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let (xi, yi) = poly[i];
        let (xj, yj) = poly[j];
        if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Linear interpolation of y along a polyline of (x, y) points sorted by x, clamped.
fn polyline_y(line: &[(f64, f64)], x: f64) -> f64 {
    if x <= line[0].0 {
        return line[0].1;
    }
    for w in line.windows(2) {
        if x <= w[1].0 {
            let t = (x - w[0].0) / (w[1].0 - w[0].0);
            return w[0].1 + t * (w[1].1 - w[0].1);
        }
    }
    line[line.len() - 1].1
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Where an eyelid tag's weight fades from 1 to 0, as shares of its reach above the lid
/// line: raising the lid moves the skin up to the brow; a blink moves the lid's edge
/// and much less of the skin above it, which a real lid unfolds from its crease. The
/// blink's (0, 0.7) was chosen against ICT's eyeBlink on its neutral head (the upper
/// lids 2.1 and 2.3 mm from it, against 3.6 and 3.8 with the raise's fade; docs/muscles.md).
const RAISE_FADE: (f64, f64) = (0.3, 1.0);
const BLINK_FADE: (f64, f64) = (0.0, 0.7);

/// Each eye's iBUG landmarks, from its inner corner: the inner corner, the upper lid's
/// two, the outer corner, the lower lid's two (the subject's left eye, then right).
pub const EYES: [(&str, [usize; 6]); 2] = [
    ("left", [42, 43, 44, 45, 46, 47]),
    ("right", [39, 38, 37, 36, 41, 40]),
];

/// Measures each blink tag's closing turn again on `positions` (the face `rig` now
/// rigs, a fit's), from its eye's landmarks: a fitted eye opens wider or less than the
/// prototype's. The eye is the one whose corners lie nearest the tag's pivot. A rig
/// without landmarks keeps its turns.
pub fn remeasure_blinks(rig: &mut crate::rig::Rig, positions: &[DVec3]) {
    let Some(lm) = rig.landmarks68.clone() else {
        return;
    };
    let p = |l: usize| positions[lm[l] as usize];
    for t in rig.tags.iter_mut().filter(|t| t.kind == TagKind::Blink) {
        let origin = DVec3::from_array(t.pivot.origin);
        let Some((_, ids)) = EYES.iter().min_by(|a, b| {
            let d = |ids: &[usize; 6]| (0.5 * (p(ids[0]) + p(ids[3]))).distance(origin);
            d(&a.1).total_cmp(&d(&b.1))
        }) else {
            continue;
        };
        t.max_deg = Some(closing_turn(p, ids, &t.pivot));
    }
}

/// The turn about `pivot` that closes the eye `ids` (one of [`EYES`]), its landmark `l`
/// at `p(l)`: the upper lid's two landmarks onto the lower lid's, degrees.
fn closing_turn(p: impl Fn(usize) -> DVec3, ids: &[usize; 6], pivot: &Pivot) -> f64 {
    crate::muscle::closing_deg(&[p(ids[1]), p(ids[2])], &[p(ids[5]), p(ids[4])], pivot)
        .clamp(1.0, 90.0)
}

/// Regions (lips, eyelids, nose, brows, face, ears, scalp, back of head, neck) and tags
/// (jaw, eyelids, blinks), by the rules in the comments.
fn place_regions_and_tags(m: &Measure, neck_y: f64) -> (Vec<Region>, Vec<Tag>) {
    let s = m.s;
    let xy = |l: usize| (m.p(l).x, m.p(l).y);
    let normals = m.mesh.vertex_normals();
    let front_facing = |i: u32| normals[i as usize].z > 0.1;
    let verts: Vec<(u32, DVec3)> = m.vertices().collect();
    let select = |f: &dyn Fn(u32, DVec3) -> bool| -> Vec<u32> {
        verts
            .iter()
            .filter(|(i, p)| f(*i, *p))
            .map(|(i, _)| *i)
            .collect()
    };
    let face_z = m.p(0).z.min(m.p(16).z);

    // Mouth line: mid-points of the inner-lip pairs, corner to corner.
    let mouth_line: Vec<(f64, f64)> = [(60, 60), (61, 67), (62, 66), (63, 65), (64, 64)]
        .iter()
        .map(|&(a, b)| (0.5 * (m.p(a).x + m.p(b).x), 0.5 * (m.p(a).y + m.p(b).y)))
        .collect();
    let outer_lip: Vec<(f64, f64)> = (48..=59).map(xy).collect();
    let grow = |poly: &[(f64, f64)], by: f64| -> Vec<(f64, f64)> {
        let c = poly.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        let c = (c.0 / poly.len() as f64, c.1 / poly.len() as f64);
        poly.iter()
            .map(|p| (c.0 + (p.0 - c.0) * by, c.1 + (p.1 - c.1) * by))
            .collect()
    };
    let lips_area = grow(&outer_lip, 1.08);
    let in_lips =
        |i: u32, p: DVec3| front_facing(i) && p.z > face_z && inside_polygon(&lips_area, p.x, p.y);
    let upper_lip = select(&|i, p| in_lips(i, p) && p.y >= polyline_y(&mouth_line, p.x));
    let lower_lip = select(&|i, p| in_lips(i, p) && p.y < polyline_y(&mouth_line, p.x));

    // Eyes: the eye polygon split at the corner line, grown up (upper lid) or down.
    let eye = |ids: [usize; 6], up: bool, fade: (f64, f64)| -> (Vec<u32>, Vec<f64>) {
        let (c0, c1) = (m.p(ids[0]), m.p(ids[3]));
        let width = c0.distance(c1);
        let lid: Vec<usize> = if up {
            vec![ids[1], ids[2]]
        } else {
            vec![ids[5], ids[4]]
        };
        let reach = if up { 0.45 * width } else { -0.3 * width };
        let mut poly = vec![xy(ids[0])];
        poly.extend(lid.iter().map(|&l| xy(l)));
        poly.push(xy(ids[3]));
        poly.extend(lid.iter().rev().map(|&l| (m.p(l).x, m.p(l).y + reach)));
        let mut corner_line = vec![xy(ids[0]), xy(ids[3])];
        corner_line.sort_by(|a, b| a.0.total_cmp(&b.0));
        let lid_line: Vec<(f64, f64)> = {
            let mut l: Vec<(f64, f64)> = [ids[0], lid[0], lid[1], ids[3]]
                .iter()
                .map(|&i| xy(i))
                .collect();
            l.sort_by(|a, b| a.0.total_cmp(&b.0));
            l
        };
        let mut vs = Vec::new();
        let mut ws = Vec::new();
        for &(i, p) in &verts {
            if !(front_facing(i) && p.z > face_z) {
                continue;
            }
            let base = polyline_y(&corner_line, p.x);
            let on_side = if up { p.y >= base } else { p.y < base };
            if on_side
                && (inside_polygon(&poly, p.x, p.y) || {
                    let lid_y = polyline_y(&lid_line, p.x);
                    p.x > corner_line[0].0
                        && p.x < corner_line[1].0
                        && if up { p.y <= lid_y } else { p.y >= lid_y }
                })
            {
                let beyond = (p.y - polyline_y(&lid_line, p.x)) / reach; // 0 at the lid line, 1 at the reach
                vs.push(i);
                ws.push(1.0 - smoothstep(fade.0, fade.1, beyond.max(0.0)));
            }
        }
        (vs, ws)
    };
    let eye_pivot = |a: usize, b: usize| {
        let (p, q) = (m.p(a), m.p(b));
        Pivot {
            origin: (0.5 * (p + q) - DVec3::new(0.0, 0.0, 0.45 * p.distance(q))).to_array(),
            axis: (q - p).normalize().to_array(),
        }
    };
    let mut tags = Vec::new();
    let mut regions = Vec::new();
    for (side, ids) in EYES {
        for (up, kind, name) in [
            (true, TagKind::EyelidUpper, "upper_eyelid"),
            (false, TagKind::EyelidLower, "lower_eyelid"),
        ] {
            let (vs, ws) = eye(ids, up, RAISE_FADE);
            regions.push(Region {
                name: format!("{name}_{side}"),
                vertices: vs.clone(),
            });
            tags.push(Tag {
                name: format!("{name}_{side}"),
                kind,
                vertices: vs,
                weights: ws,
                pivot: eye_pivot(ids[0], ids[3]),
                max_deg: None,
            });
        }
        // A blink turns the upper lid down until its edge lies on the lower lid's, the
        // skin above it less the higher it is.
        let pivot = eye_pivot(ids[0], ids[3]);
        let (vertices, weights) = eye(ids, true, BLINK_FADE);
        tags.push(Tag {
            name: format!("blink_{side}"),
            kind: TagKind::Blink,
            vertices,
            weights,
            pivot,
            max_deg: Some(closing_turn(|l| m.p(l), &ids, &pivot)),
        });
    }

    // Jaw: below the mouth line, in front of the jaw joints, fading out towards the jaw
    // contour's sides and down the neck.
    // The jaw joints sit just in front of the ears, at about ear-canal height.
    let ear_y = 0.5 * (m.eye_y + m.p(33).y);
    let joint_z = m.p(0).z.min(m.p(16).z) - 0.5 * s;
    let joint_l = DVec3::new(m.p(16).x, ear_y, joint_z);
    let joint_r = DVec3::new(m.p(0).x, ear_y, joint_z);
    let corner_y = 0.5 * (m.p(60).y + m.p(64).y);
    let jaw_half = 0.5 * (m.p(12).x - m.p(4).x).abs();
    let chin = m.p(8);
    let (mut jaw_v, mut jaw_w) = (Vec::new(), Vec::new());
    for &(i, p) in &verts {
        if p.z < joint_l.z.min(joint_r.z) {
            continue;
        }
        let line = if p.x > mouth_line[0].0 && p.x < mouth_line[4].0 {
            polyline_y(&mouth_line, p.x)
        } else {
            corner_y
        };
        let below = line - p.y;
        if below <= 0.0 {
            continue;
        }
        let vertical = smoothstep(0.0, 0.8 * s, below);
        let lateral = 1.0 - smoothstep(0.55, 1.05, (p.x - m.mid_x).abs() / jaw_half);
        let neck = 1.0 - smoothstep(0.0, 3.0 * s, chin.y - p.y);
        let w = vertical * lateral * neck;
        // The lower lip itself moves fully with the jaw right down to the mouth line.
        let w = if lower_lip.binary_search(&i).is_ok() {
            w.max(lateral)
        } else {
            w
        };
        if w > 0.01 {
            jaw_v.push(i);
            jaw_w.push(w.min(1.0));
        }
    }
    tags.insert(
        0,
        Tag {
            name: "jaw".into(),
            kind: TagKind::Jaw,
            vertices: jaw_v.clone(),
            weights: jaw_w,
            pivot: Pivot {
                origin: (0.5 * (joint_l + joint_r)).to_array(),
                axis: (joint_l - joint_r).normalize().to_array(),
            },
            max_deg: None,
        },
    );

    let nose = select(&|i, p| {
        front_facing(i)
            && p.x > m.p(31).x - 0.4 * s
            && p.x < m.p(35).x + 0.4 * s
            && p.y < m.p(27).y
            && p.y > m.p(33).y - 0.2 * s
            && p.z > m.p(39).z.max(m.p(42).z)
    });
    let brow = |ids: std::ops::RangeInclusive<usize>| {
        let line: Vec<DVec3> = ids.map(|l| m.p(l)).collect();
        select(&|i, p| {
            front_facing(i)
                && line.windows(2).any(|w| {
                    let (a, b) = (w[0], w[1]);
                    let ab = b - a;
                    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
                    (p - (a + t * ab)).length() < 0.7 * s
                })
        })
    };
    let forehead_y = m.brow_y + 0.5 * (m.top_y - m.brow_y);
    let mut face_poly: Vec<(f64, f64)> = (0..=16).map(xy).collect();
    face_poly.push((m.p(16).x, forehead_y));
    face_poly.push((m.p(0).x, forehead_y));
    let face = select(&|_, p| p.z > face_z - 0.5 * s && inside_polygon(&face_poly, p.x, p.y));
    let ear_z = 0.5 * (m.p(0).z + m.p(16).z);
    let ear = |l: usize| {
        let e = m.p(l);
        select(&|_, p| {
            (p.x - m.mid_x).abs() > 0.9 * (e.x - m.mid_x).abs()
                && (p.x - m.mid_x).signum() == (e.x - m.mid_x).signum()
                && p.z < e.z - 0.5 * s
                && p.z > e.z - 4.5 * s
                && p.y > m.p(33).y - 1.5 * s
                && p.y < m.brow_y + 1.0 * s
        })
    };
    let back_of_head = select(&|_, p| p.z < ear_z - 2.0 * s && p.y > neck_y + 1.0 * s);
    let scalp = select(&|_, p| p.y > forehead_y || (p.z < ear_z - 2.0 * s && p.y > m.eye_y));
    let neck = select(&|_, p| p.y < chin.y - 0.5 * s && p.z < chin.z - 3.0 * s);

    regions.splice(
        0..0,
        [
            Region {
                name: "upper_lip".into(),
                vertices: upper_lip,
            },
            Region {
                name: "lower_lip".into(),
                vertices: lower_lip,
            },
            Region {
                name: "jaw".into(),
                vertices: jaw_v,
            },
        ],
    );
    for (name, vertices) in [
        ("nose", nose),
        ("left_brow", brow(22..=26)),
        ("right_brow", brow(17..=21)),
        ("face", face),
        ("left_ear", ear(16)),
        ("right_ear", ear(0)),
        ("scalp", scalp),
        ("back_of_head", back_of_head),
        ("neck", neck),
    ] {
        regions.push(Region {
            name: name.into(),
            vertices,
        });
    }
    (regions, tags)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_inclusion_and_polyline_interpolation() {
        let square = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)];
        assert!(inside_polygon(&square, 1.0, 1.0));
        assert!(!inside_polygon(&square, 3.0, 1.0));
        assert!(!inside_polygon(&square, 1.0, -0.1));
        let line = [(0.0, 0.0), (1.0, 2.0), (3.0, 2.0)];
        assert_eq!(polyline_y(&line, 0.5), 1.0);
        assert_eq!(polyline_y(&line, 2.0), 2.0);
        assert_eq!(polyline_y(&line, -5.0), 0.0);
        assert_eq!(polyline_y(&line, 9.0), 2.0);
    }

    #[test]
    fn ray_directions_follow_azimuth_and_elevation() {
        assert!((dir_deg(0.0, 0.0) - DVec3::Z).length() < 1e-12);
        assert!((dir_deg(90.0, 0.0) - DVec3::X).length() < 1e-12);
        assert!((dir_deg(0.0, 90.0) - DVec3::Y).length() < 1e-12);
    }
}
