//! Which of a mesh's coordinate axes are up and front, found from its shape when the
//! user does not say (DESIGN §3 "Frame"): a head is tallest along up, its neck is
//! open at the bottom (or, closed, the bottom is the wider end), it is mirror-symmetric
//! left to right, and the nose is a small peak at the front where the back of the head
//! is a broad dome (or a cut's rim, on a front-half scan).

use std::path::Path;

use glam::DVec3;
use serde::Serialize;

use super::{Axis, AxisConvention, MeshError, MeshTopology, PointIndex, TriMesh};

/// The convention a mesh is taken in, and how it was found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FoundAxes {
    pub up: Axis,
    pub front: Axis,
    /// `given` (both flags), `detected`, or which one was given.
    pub how: String,
    /// The cues' values, where any axis was detected.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub evidence: Option<AxesEvidence>,
    /// Where the cues were unsure: each convention tried, with how badly the prototype
    /// laid over the mesh that way explains it (`fit::choose_axes`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub trials: Vec<AxesTrial>,
    /// Where the mesh is turned any way in its file: the turn that stood it upright
    /// first; `up` and `front` are then the turned mesh's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub turn: Option<super::UprightTurn>,
}

/// One convention tried for a mesh whose axes the shape cues left open, and the misfit
/// of the prototype laid over the mesh in it (the mean Cauchy loss of the mesh's points
/// against the prototype's surface: 0.2–0.6 on a head the right way up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxesTrial {
    pub up: Axis,
    pub front: Axis,
    pub misfit: f64,
}

impl FoundAxes {
    pub fn convention(&self) -> AxisConvention {
        AxisConvention {
            up: self.up,
            front: self.front,
        }
    }

    /// The rotation taking the mesh's coordinates to the frame's axes: the turn, where
    /// there is one, then the convention.
    pub fn rotation(&self) -> glam::DMat3 {
        self.convention().rotation_after(self.turn)
    }
}

/// What each cue measured: the winner's value against the runner-up's (each must win
/// by its margin, or the axes are unclear).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxesEvidence {
    /// Height over the next longest extent.
    pub height_ratio: f64,
    /// Which end is the bottom: `neck opening` (the boundary's opening at each end, its
    /// length times its narrower spread across the height) or `wider end` (spread of
    /// the surface at each end), and the ratio.
    pub bottom_by: String,
    pub bottom_ratio: f64,
    /// Mirror asymmetry across the depth axis over that across the width axis.
    pub symmetry_ratio: f64,
    /// Which side is the back: `cut rim` or `broad dome` (area near each extreme of
    /// depth, in the upper part), and the ratio.
    pub back_by: String,
    pub back_ratio: f64,
}

/// Margins each cue must win by. On the built-in head, the ICT prototype and head, the 8
/// ICT targets, the 144 held-out heads (nine front-half scans, noise with holes,
/// remeshes, tilts among them) and the Demosthenes bust, the closest calls were: height
/// 1.32, neck opening 8.8 (a front half; the others have no boundary at the top; by the
/// boundary's length alone 1.42, under the margin),
/// symmetry 1.52 (a remesh), broad dome 3.40 (Demosthenes), cut rim (the front
/// halves) no boundary on the face side.
const HEIGHT_MARGIN: f64 = 1.15;
/// The neck's margin is wide because a face-only scan's rim can make an opening at
/// either end: the built-in head's front quarter measured 1.66 the wrong way round, the
/// tune draws' face scans 1.94 and 29.9 the right way.
const BOUNDARY_MARGIN: f64 = 3.0;
const SPREAD_MARGIN: f64 = 1.08;
const SYMMETRY_MARGIN: f64 = 1.3;
const CUT_MARGIN: f64 = 3.0;
const DOME_MARGIN: f64 = 2.0;

/// How far a head may be turned or tilted from its file's axes for the symmetry cue.
const TILT_DEG: f64 = 20.0;

/// A boundary loop counts for the neck and cut cues only when at least this long (in
/// the mesh's longest extent): the holes of a scan do not.
const SIGNIFICANT_LOOP: f64 = 0.25;

/// A bottom found by openings at both ends that win by less than this is checked by
/// laying the prototype over the mesh both ways up (`fit::choose_axes`): a scan open at
/// the crown as well as at the neck (hair not captured) has an opening at the top that
/// can outweigh the neck's (a crown cut 8% down the head won by 3.6, the wrong way up,
/// and the fit ended 140 mm off). The front halves' cut rims, the only other openings
/// at a top, lose by 8.6–27 and are checked too: a check only changes the answer where
/// the prototype fits the other way up much better.
const OPENINGS_CHECK: f64 = 100.0;

/// The axes a fit should consider for a mesh: what the shape cues found, and where they
/// are unsure, the other conventions they could not rule out, for a prototype laid over
/// the mesh to decide between ([`axes_candidates`]).
#[derive(Debug, Clone)]
pub struct AxesCandidates {
    /// The cues' answer ([`resolve_axes`]), where they gave one.
    pub found: Option<FoundAxes>,
    /// The conventions the cues could not rule out, each found as for a given up.
    pub others: Vec<FoundAxes>,
    /// Why the others are considered (the unsure cue), or why the cues refused.
    pub why: String,
    /// The flags' axes, for [`every_way_up`] where the others all fit badly.
    pub up: Option<Axis>,
    pub front: Option<Axis>,
    /// The others are the cues' up with either sign of their depth axis: the cues found
    /// all but which end of the depth is the face (a head bowed on its neck has its
    /// forehead where the nose would be), so two ways are tried before every way up.
    pub front_sign_only: bool,
}

/// The conventions to consider for `mesh` (`up` and `front` where given): the cues'
/// answer alone where they are sure; with the other way up as well where the bottom was
/// told by openings at both ends; where only the front's sign was unclear, the cues' up
/// with either sign of their depth axis; and where another cue refused, every up the
/// flags allow whose front the cues then find (a head without its neck is about as tall
/// as it is deep, so its height is unclear, but each up given, its front is not).
///
/// # Errors
/// As [`resolve_axes`], where no convention is left to consider.
pub fn axes_candidates(
    mesh: &TriMesh,
    up: Option<Axis>,
    front: Option<Axis>,
    source: &Path,
) -> Result<AxesCandidates, MeshError> {
    match resolve_cues(mesh, up, front, source) {
        Ok(found) => {
            let open_both = (found.evidence.as_ref())
                .filter(|e| e.bottom_by == "neck opening" && e.bottom_ratio < OPENINGS_CHECK)
                .map(|e| e.bottom_ratio);
            let Some(ratio) = open_both else {
                return Ok(AxesCandidates {
                    found: Some(found),
                    others: Vec::new(),
                    why: String::new(),
                    up,
                    front,
                    front_sign_only: false,
                });
            };
            let flipped = opposite(found.up);
            let others = resolve_axes(mesh, Some(flipped), front, source)
                .ok()
                .into_iter()
                .collect();
            Ok(AxesCandidates {
                found: Some(found),
                others,
                why: format!(
                    "both of its ends are open (the bottom's opening {ratio:.1} times the top's)"
                ),
                up,
                front,
                front_sign_only: false,
            })
        }
        Err(CuesStopped {
            error: MeshError::AxesUnclear { path, why },
            front_unsigned,
        }) => {
            let (others, front_sign_only) = match front_unsigned {
                Some((u, depth)) => (vec![given(u, depth)?, given(u, opposite(depth))?], true),
                None => (every_way_up(mesh, up, front, source), false),
            };
            if others.is_empty() {
                return Err(MeshError::AxesUnclear { path, why });
            }
            Ok(AxesCandidates {
                found: None,
                others,
                why,
                up,
                front,
                front_sign_only,
            })
        }
        Err(stopped) => Err(stopped.error),
    }
}

/// Where the shape cues stopped short ([`detect_cues`]): their refusal, and, where only
/// the front's sign was left open, the up they found and the depth axis (positive).
struct CuesStopped {
    error: MeshError,
    front_unsigned: Option<(Axis, Axis)>,
}

impl From<MeshError> for CuesStopped {
    fn from(error: MeshError) -> Self {
        Self {
            error,
            front_unsigned: None,
        }
    }
}

/// Every up the flags allow, each with the front the cues find for it, or where they
/// cannot, every front across it (a head without its neck has its nose below the upper
/// part the front's cues look at).
pub fn every_way_up(
    mesh: &TriMesh,
    up: Option<Axis>,
    front: Option<Axis>,
    source: &Path,
) -> Vec<FoundAxes> {
    let mut all = Vec::new();
    let ups = (Axis::ALL.into_iter())
        .filter(|&u| up.is_none_or(|g| g == u))
        .filter(|&u| front.is_none_or(|f| index_of(f) != index_of(u)));
    for u in ups {
        match resolve_axes(mesh, Some(u), front, source) {
            Ok(found) => all.push(found),
            Err(MeshError::AxesUnclear { .. }) if front.is_none() => {
                all.extend(every_way(Some(u), None));
            }
            Err(_) => {}
        }
    }
    all
}

/// Every convention the flags allow (`up` and `front` where given), as given ones, with
/// no cue asked.
pub fn every_way(up: Option<Axis>, front: Option<Axis>) -> Vec<FoundAxes> {
    (Axis::ALL.into_iter().filter(|&u| up.is_none_or(|g| g == u)))
        .flat_map(|u| {
            (Axis::ALL
                .into_iter()
                .filter(|&f| front.is_none_or(|g| g == f)))
            .filter_map(move |f| given(u, f).ok())
        })
        .collect()
}

/// Both axes as given.
fn given(up: Axis, front: Axis) -> Result<FoundAxes, MeshError> {
    AxisConvention::new(up, front)?;
    Ok(FoundAxes {
        up,
        front,
        how: "given".into(),
        evidence: None,
        trials: Vec::new(),
        turn: None,
    })
}

/// The axis pointing the other way.
fn opposite(a: Axis) -> Axis {
    let k = index_of(a);
    axis_of(k, a.vector()[k] < 0.0)
}

/// `up` and `front` where given, the rest detected from `mesh` ([`detect_axes`]).
///
/// # Errors
/// [`MeshError::AxesNotPerpendicular`] for given axes that share a coordinate,
/// [`MeshError::AxesUnclear`] when a needed cue is not decisive, and the topology's
/// errors for a mesh that is not a surface.
pub fn resolve_axes(
    mesh: &TriMesh,
    up: Option<Axis>,
    front: Option<Axis>,
    source: &Path,
) -> Result<FoundAxes, MeshError> {
    resolve_cues(mesh, up, front, source).map_err(|s| s.error)
}

/// [`resolve_axes`], saying where the cues stopped.
fn resolve_cues(
    mesh: &TriMesh,
    up: Option<Axis>,
    front: Option<Axis>,
    source: &Path,
) -> Result<FoundAxes, CuesStopped> {
    if let (Some(up), Some(front)) = (up, front) {
        return Ok(given(up, front)?);
    }
    let (found, evidence) = detect_cues(mesh, up, front, source)?;
    let how = match (up, front) {
        (Some(_), None) => "up given, front detected",
        (None, Some(_)) => "front given, up detected",
        _ => "detected",
    };
    Ok(FoundAxes {
        up: found.up,
        front: found.front,
        how: how.into(),
        evidence: Some(evidence),
        trials: Vec::new(),
        turn: None,
    })
}

/// The mesh's up and front axes from its shape, keeping `up` or `front` where given.
///
/// # Errors
/// As [`resolve_axes`].
pub fn detect_axes(
    mesh: &TriMesh,
    up: Option<Axis>,
    front: Option<Axis>,
    source: &Path,
) -> Result<(AxisConvention, AxesEvidence), MeshError> {
    detect_cues(mesh, up, front, source).map_err(|s| s.error)
}

/// [`detect_axes`], saying where the cues stopped.
fn detect_cues(
    mesh: &TriMesh,
    up: Option<Axis>,
    front: Option<Axis>,
    source: &Path,
) -> Result<(AxisConvention, AxesEvidence), CuesStopped> {
    let unclear = |why: String| {
        CuesStopped::from(MeshError::AxesUnclear {
            path: source.to_path_buf(),
            why,
        })
    };
    let topology = MeshTopology::build(mesh, source)?;
    let samples = Samples::new(mesh);
    if samples.area <= 0.0 {
        return Err(unclear("the mesh has no area".into()));
    }
    let extent = samples.extents();
    let longest = extent.max_element();
    if longest <= 0.0 {
        // A triangle or two: the area-weighted range of their centres is a point.
        return Err(unclear(format!(
            "its {} triangle(s) span no extent to tell a height from; a head has thousands",
            mesh.triangles.len()
        )));
    }
    // The boundary edges (their two ends) of the loops long enough to count.
    let edges: Vec<(DVec3, DVec3)> = (topology.boundary_loops.iter())
        .map(|l| loop_edges(mesh, l).collect::<Vec<_>>())
        .filter(|e| {
            e.iter().map(|(a, b)| a.distance(*b)).sum::<f64>() >= SIGNIFICANT_LOOP * longest
        })
        .flatten()
        .collect();
    // The up axis: given (either sign), the one perpendicular to a given front, or the
    // longest extent.
    let (up_index, height_ratio) = match (up, front) {
        (Some(u), _) => (index_of(u), f64::NAN),
        (None, given_front) => {
            let mut order: Vec<usize> = (0..3)
                .filter(|&k| given_front.is_none_or(|f| index_of(f) != k))
                .collect();
            order.sort_by(|&a, &b| extent[b].total_cmp(&extent[a]));
            let ratio = extent[order[0]] / extent[order[1]].max(f64::MIN_POSITIVE);
            if ratio < HEIGHT_MARGIN {
                return Err(unclear(format!(
                    "its two longest extents are within {:.0}% of each other, so neither is clearly its height",
                    (ratio - 1.0) * 100.0
                )));
            }
            (order[0], ratio)
        }
    };
    let height_axis = unit(up_index);
    // Up's sign: the neck's opening (boundary edges) is at the bottom; a closed mesh's
    // bottom (neck, bust) is wider than the crown.
    let (up_axis, bottom_by, bottom_ratio) = match up {
        Some(u) => (u, "given".to_string(), f64::NAN),
        None => {
            let (lo, hi) = samples.range(height_axis);
            let h = hi - lo;
            let across = others_of(up_index).map(unit);
            let (mut at_lo, mut at_hi) = (Opening::default(), Opening::default());
            for &(pa, pb) in &edges {
                let mid = 0.5 * (pa + pb);
                let t = (mid.dot(height_axis) - lo) / h;
                let end = match t {
                    t if t < 0.15 => &mut at_lo,
                    t if t > 0.85 => &mut at_hi,
                    _ => continue,
                };
                end.add([mid.dot(across[0]), mid.dot(across[1])], pa.distance(pb));
            }
            let (length, at_lo, at_hi) = (at_lo.length + at_hi.length, at_lo.size(), at_hi.size());
            let (positive, by, ratio) = if length > 0.1 * longest {
                let ratio = at_lo.max(at_hi) / at_lo.min(at_hi).max(f64::MIN_POSITIVE);
                if ratio < BOUNDARY_MARGIN {
                    // An open mesh whose boundary marks neither end as the neck: a
                    // face-only scan, whose rim runs round the face. Its ends' widths say
                    // nothing (a forehead is wider than a chin, a neck than a crown): on
                    // the tune draws' face scans the wider end was the chin on two of
                    // eight.
                    return Err(unclear(format!(
                        "its boundary (a face-only scan's rim?) marks neither end as the neck: its openings at the two ends are within a factor {ratio:.2} of each other"
                    )));
                }
                (at_lo > at_hi, "neck opening", ratio)
            } else {
                let s_lo = samples.spread(height_axis, lo, lo + 0.08 * h);
                let s_hi = samples.spread(height_axis, hi - 0.08 * h, hi);
                let ratio = s_lo.max(s_hi) / s_lo.min(s_hi).max(f64::MIN_POSITIVE);
                if ratio < SPREAD_MARGIN {
                    return Err(unclear(format!(
                        "no neck opening at one end, and its two ends are within {:.0}% of each other in width, so which is the top is not clear",
                        (ratio - 1.0) * 100.0
                    )));
                }
                (s_lo > s_hi, "wider end", ratio)
            };
            (
                axis_of(up_index, positive),
                by.to_string(),
                f64::min(ratio, 1e9),
            )
        }
    };
    let up_v = up_axis.vector();
    // Of the other two coordinates, the width is the one the head is mirror-symmetric
    // across; the other is depth.
    let others = others_of(up_index);
    let (depth_index, symmetry_ratio) = match front {
        Some(f) => (index_of(f), f64::NAN),
        None => {
            let mirror = Mirror::new(&samples, mesh, longest);
            let a = mirror.least_asymmetry(unit(others[0]));
            let b = mirror.least_asymmetry(unit(others[1]));
            let ratio = a.max(b) / a.min(b).max(1e-12 * longest);
            if ratio < SYMMETRY_MARGIN {
                return Err(unclear(format!(
                    "it is about as mirror-symmetric across {} as across {}, so its left-right axis is not clear",
                    axis_of(others[0], true),
                    axis_of(others[1], true)
                )));
            }
            (if a > b { others[0] } else { others[1] }, ratio)
        }
    };
    // Front's sign, in the upper half of the head: a cut's rim marks the back of a
    // front-half scan; otherwise the back of the head is a broad dome where the nose
    // is a small peak.
    let (front_axis, back_by, back_ratio) = match front {
        Some(f) => (f, "given".to_string(), f64::NAN),
        None => {
            let depth = unit(depth_index);
            let (lo_h, hi_h) = samples.range(up_v);
            let upper = |p: DVec3| p.dot(up_v) > lo_h + 0.55 * (hi_h - lo_h);
            let (lo, hi) = samples.extremes_where(depth, upper);
            let d = hi - lo;
            let (mut cut_lo, mut cut_hi) = (0.0, 0.0);
            for &(pa, pb) in &edges {
                let mid = 0.5 * (pa + pb);
                if !upper(mid) {
                    continue;
                }
                let t = (mid.dot(depth) - lo) / d;
                if t < 0.05 {
                    cut_lo += pa.distance(pb);
                } else if t > 0.95 {
                    cut_hi += pa.distance(pb);
                }
            }
            let (positive, by, ratio) = if cut_lo.max(cut_hi) > 0.1 * longest
                && cut_lo.max(cut_hi) >= CUT_MARGIN * cut_lo.min(cut_hi)
            {
                (
                    cut_lo > cut_hi,
                    "cut rim",
                    cut_lo.max(cut_hi) / cut_lo.min(cut_hi).max(f64::MIN_POSITIVE),
                )
            } else {
                let near_lo = samples.area_where(|p| upper(p) && p.dot(depth) < lo + 0.015 * d);
                let near_hi = samples.area_where(|p| upper(p) && p.dot(depth) > hi - 0.015 * d);
                let ratio = near_lo.max(near_hi) / near_lo.min(near_hi).max(f64::MIN_POSITIVE);
                if ratio < DOME_MARGIN {
                    return Err(CuesStopped {
                        error: unclear(format!(
                            "the ends of {} look alike (areas near them within a factor {ratio:.2}), so which is the face is not clear",
                            axis_of(depth_index, true)
                        ))
                        .error,
                        front_unsigned: Some((up_axis, axis_of(depth_index, true))),
                    });
                }
                (near_lo > near_hi, "broad dome", ratio)
            };
            (
                axis_of(depth_index, positive),
                by.to_string(),
                f64::min(ratio, 1e9),
            )
        }
    };
    let convention = AxisConvention::new(up_axis, front_axis)?;
    Ok((
        convention,
        AxesEvidence {
            height_ratio,
            bottom_by,
            bottom_ratio,
            symmetry_ratio,
            back_by,
            back_ratio,
        },
    ))
}

/// The edges of a closed loop of vertices, as their two ends' positions.
fn loop_edges<'a>(mesh: &'a TriMesh, l: &'a [u32]) -> impl Iterator<Item = (DVec3, DVec3)> + 'a {
    (0..l.len()).map(move |k| {
        let (a, b) = (l[k] as usize, l[(k + 1) % l.len()] as usize);
        (mesh.positions[a], mesh.positions[b])
    })
}

/// The boundary edges at one end of the head, and how much of an opening they make
/// there. A neck's opening is a ring (or, on a front-half scan, half a ring) round
/// the neck; a cut's rim over the crown lies in one upright plane, so seen from above it
/// is a line. So an end's opening is its boundary's length times its narrower spread
/// across the height: on the eight held-out front halves the neck's end wins by 8.6–27
/// times where the length alone won by 1.42–1.97 (and lost its margin on one).
#[derive(Default)]
struct Opening {
    length: f64,
    /// Length-weighted sums of the edges' midpoints across the height: 1, x, y, xx, xy, yy.
    sums: [f64; 6],
}

impl Opening {
    fn add(&mut self, [x, y]: [f64; 2], length: f64) {
        self.length += length;
        for (s, v) in self.sums.iter_mut().zip([1.0, x, y, x * x, x * y, y * y]) {
            *s += length * v;
        }
    }

    /// The length times the standard deviation along the midpoints' narrower principal
    /// axis; 0 with no edges.
    fn size(&self) -> f64 {
        let [w, x, y, xx, xy, yy] = self.sums;
        if w <= 0.0 {
            return 0.0;
        }
        let (mx, my) = (x / w, y / w);
        let (a, b, c) = (xx / w - mx * mx, xy / w - mx * my, yy / w - my * my);
        let least = 0.5 * (a + c) - (0.25 * (a - c) * (a - c) + b * b).sqrt();
        self.length * least.max(0.0).sqrt()
    }
}

/// The two coordinates other than `k`, in order.
fn others_of(k: usize) -> [usize; 2] {
    match k {
        0 => [1, 2],
        1 => [0, 2],
        _ => [0, 1],
    }
}

fn unit(k: usize) -> DVec3 {
    [DVec3::X, DVec3::Y, DVec3::Z][k]
}

fn index_of(a: Axis) -> usize {
    match a {
        Axis::PosX | Axis::NegX => 0,
        Axis::PosY | Axis::NegY => 1,
        Axis::PosZ | Axis::NegZ => 2,
    }
}

fn axis_of(k: usize, positive: bool) -> Axis {
    match (k, positive) {
        (0, true) => Axis::PosX,
        (0, false) => Axis::NegX,
        (1, true) => Axis::PosY,
        (1, false) => Axis::NegY,
        (2, true) => Axis::PosZ,
        _ => Axis::NegZ,
    }
}

/// The surface as triangle centroids weighted by area, so the cues do not depend on
/// how finely it is tessellated.
pub(super) struct Samples {
    pub(super) points: Vec<DVec3>,
    pub(super) weights: Vec<f64>,
    pub(super) area: f64,
}

impl Samples {
    pub(super) fn new(mesh: &TriMesh) -> Samples {
        let mut points = Vec::with_capacity(mesh.triangles.len());
        let mut weights = Vec::with_capacity(mesh.triangles.len());
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
            points.push((a + b + c) / 3.0);
            weights.push(0.5 * (b - a).cross(c - a).length());
        }
        let area = weights.iter().sum();
        Samples {
            points,
            weights,
            area,
        }
    }

    /// The range of `axis` over the surface, from the 0.5th to the 99.5th percentile by
    /// area (a few stray triangles do not set it).
    fn range(&self, axis: DVec3) -> (f64, f64) {
        self.range_where(axis, |_| true)
    }

    fn range_where(&self, axis: DVec3, keep: impl Fn(DVec3) -> bool) -> (f64, f64) {
        let mut v: Vec<(f64, f64)> = (self.points.iter().zip(&self.weights))
            .filter(|(p, _)| keep(**p))
            .map(|(p, w)| (p.dot(axis), *w))
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        let total: f64 = v.iter().map(|x| x.1).sum();
        let at = |q: f64| {
            let mut acc = 0.0;
            for &(x, w) in &v {
                acc += w;
                if acc >= q * total {
                    return x;
                }
            }
            v.last().map_or(0.0, |x| x.0)
        };
        (at(0.005), at(0.995))
    }

    /// The least and greatest `axis` coordinate of the kept samples.
    fn extremes_where(&self, axis: DVec3, keep: impl Fn(DVec3) -> bool) -> (f64, f64) {
        (self.points.iter())
            .filter(|p| keep(**p))
            .map(|p| p.dot(axis))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            })
    }

    pub(super) fn extents(&self) -> DVec3 {
        DVec3::from_array(std::array::from_fn(|k| {
            let (lo, hi) = self.range(unit(k));
            hi - lo
        }))
    }

    fn area_where(&self, keep: impl Fn(DVec3) -> bool) -> f64 {
        (self.points.iter().zip(&self.weights))
            .filter(|(p, _)| keep(**p))
            .map(|(_, w)| w)
            .sum::<f64>()
            / self.area
    }

    /// The area-weighted spread (RMS distance from their centre, across `axis`) of the
    /// surface with `axis` coordinate in [lo, hi].
    fn spread(&self, axis: DVec3, lo: f64, hi: f64) -> f64 {
        let inside: Vec<(DVec3, f64)> = (self.points.iter().zip(&self.weights))
            .filter(|(p, _)| (lo..=hi).contains(&p.dot(axis)))
            .map(|(p, w)| (*p - axis * p.dot(axis), *w))
            .collect();
        let total: f64 = inside.iter().map(|x| x.1).sum();
        if total <= 0.0 {
            return 0.0;
        }
        let mean = inside.iter().map(|(p, w)| *p * *w).sum::<DVec3>() / total;
        (inside
            .iter()
            .map(|(p, w)| w * p.distance_squared(mean))
            .sum::<f64>()
            / total)
            .sqrt()
    }
}

/// What the mirror-symmetry test compares: at most 2000 of the mesh's vertices, to be
/// reflected, against the surface near at most 20000 (each set evenly taken), made once
/// for both candidate axes.
pub(super) struct Mirror {
    sub: Vec<DVec3>,
    grid: PointIndex,
    normals: Vec<DVec3>,
    /// The surface's area-weighted centroid, which a symmetric head's midplane passes
    /// through whatever its tessellation (the middle of the vertices' range was 3.4 mm
    /// off it on a decimated ICT head, whose every 13th vertex was taken, and made the
    /// midplane look asymmetric).
    centre: DVec3,
    /// A distance that only says "far" (a search farther is slow).
    cap: f64,
}

impl Mirror {
    pub(super) fn new(samples: &Samples, mesh: &TriMesh, scale: f64) -> Mirror {
        // Only the surface's own vertices: a file's unreferenced ones are no part of it.
        let referenced = mesh.referenced_vertices();
        let normals = mesh.vertex_normals();
        let used: Vec<usize> = (0..mesh.vertex_count())
            .filter(|&v| referenced[v])
            .collect();
        let every = |k: usize| (used.len() / k).max(1);
        let taken = |of: &[DVec3], k: usize| -> Vec<DVec3> {
            used.iter().step_by(every(k)).map(|&v| of[v]).collect()
        };
        let cap = scale / 20.0;
        // The reflected samples are measured against a denser set than their own:
        // against themselves, a reflected point finds its nearest sample about a
        // sample's spacing away even across the true midplane, and on a decimated
        // 55k-triangle ICT head (27k vertices, every 13th taken) that left the midplane
        // 0.64 units from symmetric against the depth's 0.71, too close to tell apart.
        Mirror {
            sub: taken(&mesh.positions, 2000),
            grid: PointIndex::new(taken(&mesh.positions, 20000), cap),
            normals: taken(&normals, 20000),
            centre: (samples.points.iter().zip(&samples.weights))
                .map(|(p, w)| *p * *w)
                .sum::<DVec3>()
                / samples.area.max(f64::MIN_POSITIVE),
            cap,
        }
    }

    /// How far the mesh is from its mirror image across the plane perpendicular to
    /// `normal` through the centroid: the median, over the reflected samples, of the
    /// distance to the surface near the nearest vertex of the denser set (along that
    /// vertex's normal, so that how the surface is tessellated does not count), each
    /// capped.
    pub(super) fn asymmetry(&self, normal: DVec3) -> f64 {
        let (cap, mid) = (self.cap, self.centre.dot(normal));
        let mut d: Vec<f64> = (self.sub.iter())
            .map(|p| {
                let r = *p - 2.0 * (p.dot(normal) - mid) * normal;
                // The nearest from the k-d tree: scanning the cells within the cap
                // looked at a few hundred points a query, and this test was a quarter
                // of a fit's time. Strictly within the cap, as that scan was.
                match (self.grid.nearest_index_within(r, cap))
                    .filter(|&i| self.grid.point(i).distance_squared(r) < cap * cap)
                {
                    Some(i) => (r - self.grid.point(i)).dot(self.normals[i]).abs().min(cap),
                    None => cap,
                }
            })
            .collect();
        let k = d.len() / 2;
        *d.select_nth_unstable_by(k, f64::total_cmp).1
    }

    /// The least [`Mirror::asymmetry`] over planes whose normal is within [`TILT_DEG`]
    /// of `axis` (5° apart), so a head turned or tilted in its file is still found
    /// symmetric about its own midplane.
    fn least_asymmetry(&self, axis: DVec3) -> f64 {
        use rayon::prelude::*;
        let (u, v) = axis.any_orthonormal_pair();
        let n = (TILT_DEG / 5.0).round() as i32;
        let tilts: Vec<(f64, f64)> = (-n..=n)
            .flat_map(|i| (-n..=n).map(move |j| ((5 * i) as f64, (5 * j) as f64)))
            .filter(|(a, b)| a.hypot(*b) <= TILT_DEG + 1e-9)
            .collect();
        // The planes apart on the cores: each is a search of its own.
        tilts
            .par_iter()
            .map(|&(a, b)| {
                let normal =
                    (axis + a.to_radians().tan() * u + b.to_radians().tan() * v).normalize();
                self.asymmetry(normal)
            })
            .reduce(|| f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::prototype::builtin_prototype;

    /// The built-in head (+Y up, +Z front) as a mesh in `convention`, scaled.
    fn head_in(convention: AxisConvention, scale: f64) -> TriMesh {
        let p = builtin_prototype().mesh;
        let to_mesh = convention.rotation().transpose();
        TriMesh::new(
            p.positions.iter().map(|q| to_mesh * *q * scale).collect(),
            p.triangles,
        )
    }

    #[test]
    fn every_convention_of_the_builtin_head_is_found_in_any_units() {
        let all = Axis::ALL;
        let mut tried = 0;
        for up in all {
            for front in all {
                let Ok(c) = AxisConvention::new(up, front) else {
                    continue;
                };
                for scale in [10.0, 0.01] {
                    let mesh = head_in(c, scale);
                    let (found, ev) = detect_axes(&mesh, None, None, Path::new("h")).unwrap();
                    assert_eq!(found, c, "scale {scale}: {ev:?}");
                    tried += 1;
                }
            }
        }
        assert_eq!(tried, 48);
    }

    #[test]
    fn a_lone_triangle_is_refused_for_its_size_not_for_a_ratio() {
        // Its one sample is a point, so every extent is 0: the refusal says so rather
        // than comparing two zero extents (it once read "within -100% of each other").
        let mesh = TriMesh::new(vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]);
        let err = detect_axes(&mesh, None, None, Path::new("t")).unwrap_err();
        let text = format!("{err}");
        assert!(text.contains("1 triangle(s) span no extent"), "{text}");
        assert!(!text.contains('%'), "{text}");
    }

    #[test]
    fn a_head_tessellated_finer_on_one_side_is_still_found_symmetric() {
        // Each triangle on the head's left split in three at its centroid, three times
        // over (the surface and its symmetry unchanged, 27 times the triangles there):
        // the left-right axis is found by the surface's symmetry, not the vertices'.
        let mut mesh = head_in(AxisConvention::new(Axis::PosY, Axis::PosZ).unwrap(), 10.0);
        for _ in 0..3 {
            let mut triangles = Vec::new();
            for t in &mesh.triangles {
                let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
                if (a + b + c).x > 0.0 {
                    let m = mesh.positions.len() as u32;
                    mesh.positions.push((a + b + c) / 3.0);
                    triangles.extend([[t[0], t[1], m], [t[1], t[2], m], [t[2], t[0], m]]);
                } else {
                    triangles.push(*t);
                }
            }
            mesh = TriMesh::new(mesh.positions.clone(), triangles);
        }
        let (found, ev) = detect_axes(&mesh, None, None, Path::new("h")).unwrap();
        assert_eq!(found, AxisConvention::new(Axis::PosY, Axis::PosZ).unwrap());
        // Well clear of the margin (1.3): 20 here. Measured, as until session 11, from
        // every k-th vertex to the others taken and through the middle of their range,
        // the left-right axis came out as the depth and the mesh was refused.
        assert!(
            ev.symmetry_ratio > 5.0,
            "symmetry ratio {}",
            ev.symmetry_ratio
        );
    }

    #[test]
    fn a_files_unreferenced_vertices_do_not_count_for_the_symmetry() {
        // A file may carry vertices no triangle uses (here 3000 of them, all off the
        // head's left): they are no part of the surface, so the mirror test must not
        // see them. The head's left is stretched 2% in height so that it is not exactly
        // symmetric (a median of exact zeros would hide any change).
        let mut head = head_in(AxisConvention::new(Axis::PosY, Axis::PosZ).unwrap(), 10.0);
        for p in &mut head.positions {
            if p.x > 0.0 {
                p.y *= 1.02;
            }
        }
        let mut padded = head.clone();
        padded.positions.extend(
            (0..3000).map(|i| DVec3::new(150.0 + f64::from(i % 30), f64::from(i / 30), 0.0)),
        );
        let asymmetry = |m: &TriMesh| {
            let longest = m.bbox().size().max_element();
            Mirror::new(&Samples::new(m), m, longest).asymmetry(DVec3::X)
        };
        let (plain, with) = (asymmetry(&head), asymmetry(&padded));
        assert!(plain > 0.0);
        assert_eq!(with, plain);
    }

    /// The built-in head (+Y up, +Z front) keeping only its triangles wholly in front
    /// of depth `z`, its vertices all kept.
    fn builtin_in_front_of(z: f64) -> TriMesh {
        let head = builtin_prototype().mesh;
        let kept: Vec<[u32; 3]> = (head.triangles.iter())
            .filter(|t| t.iter().all(|&v| head.positions[v as usize].z > z))
            .copied()
            .collect();
        TriMesh::new(head.positions, kept)
    }

    #[test]
    fn a_front_half_is_found_upright_in_every_convention() {
        // The front half keeps half the neck's opening at the bottom, and the cut's rim
        // runs over the crown at the top: by the boundary's length the two ends were
        // 1.14 apart here, by the opening's size 8.1 (the margin is 3).
        let all = Axis::ALL;
        let front_half = builtin_in_front_of(0.0);
        let mut least = f64::INFINITY;
        for up in all {
            for front in all {
                let Ok(c) = AxisConvention::new(up, front) else {
                    continue;
                };
                let to_mesh = c.rotation().transpose();
                let mesh = TriMesh::new(
                    (front_half.positions.iter())
                        .map(|q| to_mesh * *q * 10.0)
                        .collect(),
                    front_half.triangles.clone(),
                );
                let (found, ev) = detect_axes(&mesh, None, None, Path::new("h")).unwrap();
                assert_eq!(found, c, "{ev:?}");
                assert_eq!(
                    (ev.bottom_by.as_str(), ev.back_by.as_str()),
                    ("neck opening", "cut rim")
                );
                least = least.min(ev.bottom_ratio);
            }
        }
        assert!(least > 3.0, "the neck's end wins by only {least}");
    }

    #[test]
    fn a_face_only_scan_asks_for_its_up_axis_instead_of_guessing() {
        // The front quarter of the built-in head: its rim runs round the face and marks
        // no neck, and which end is wider says nothing about a mask.
        let b = builtin_prototype().mesh.bbox();
        let mesh = builtin_in_front_of(b.max.z - 0.25 * (b.max.z - b.min.z));
        let msg = detect_axes(&mesh, None, None, Path::new("face.obj"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("face.obj") && msg.contains("--up") && msg.contains("neck"),
            "{msg}"
        );
        // Given its up axis, its front is found.
        let f = resolve_axes(&mesh, Some(Axis::PosY), None, Path::new("face.obj")).unwrap();
        assert_eq!(f.front, Axis::PosZ);
    }

    #[test]
    fn a_given_axis_wins_and_the_other_is_found_around_it() {
        let c = AxisConvention::new(Axis::PosZ, Axis::NegY).unwrap();
        let mesh = head_in(c, 10.0);
        let f = resolve_axes(&mesh, Some(Axis::PosZ), None, Path::new("h")).unwrap();
        assert_eq!(
            (f.up, f.front, f.how.as_str()),
            (Axis::PosZ, Axis::NegY, "up given, front detected")
        );
        let f = resolve_axes(&mesh, None, Some(Axis::NegY), Path::new("h")).unwrap();
        assert_eq!((f.up, f.front), (Axis::PosZ, Axis::NegY));
        // Both given: taken as they are, even when wrong for the shape.
        let f = resolve_axes(&mesh, Some(Axis::PosY), Some(Axis::PosZ), Path::new("h")).unwrap();
        assert_eq!(
            (f.up, f.front, f.how.as_str(), f.evidence),
            (Axis::PosY, Axis::PosZ, "given", None)
        );
        let e = resolve_axes(&mesh, Some(Axis::PosY), Some(Axis::NegY), Path::new("h"));
        assert!(matches!(e, Err(MeshError::AxesNotPerpendicular { .. })));
    }

    #[test]
    fn a_shape_without_a_clear_height_asks_for_the_flags() {
        // A cube's extents are all alike.
        let v: Vec<DVec3> = (0..8)
            .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect();
        let t = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        let e = detect_axes(&TriMesh::new(v, t), None, None, Path::new("cube.obj")).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("cube.obj") && msg.contains("--up") && msg.contains("height"),
            "{msg}"
        );
    }
}
