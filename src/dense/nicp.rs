//! Optimal-step non-rigid ICP (Amberg, Romdhani, Vetter 2007): for each stiffness of a
//! schedule from stiff to soft, match every template vertex to the target, solve for
//! the per-vertex affine transforms, and repeat until the vertices stop moving.

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::anderson::Anderson;
use super::matching::{NO_EDGE, SurfaceMatcher, loop_spans, on_open_edges, open_edges, outward};
use super::system::{Pull, SolveState, StiffnessSystem, SystemError};
use super::unreached::{UNREACHED_TOLERANCE, UnreachedSamples};
use std::path::Path;

use crate::mesh::{MeshTopology, NO_TRIANGLE, TriMesh};

/// The dense stage's schedule and match rules. Lengths are in skull breadths, so they
/// hold in any units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DenseParams {
    /// Stiffness α of the first (stiffest) step, with coordinates in breadths.
    pub stiffness_start: f64,
    /// Stiffness α of the last (softest) step.
    pub stiffness_end: f64,
    /// Steps from start to end, spaced geometrically.
    pub steps: usize,
    /// Most iterations (match, solve) per step.
    pub iterations: usize,
    /// A step ends when all but 1% of the vertices move by less than this (breadths):
    /// a vertex whose match flips between two sides of a crease or two rims every
    /// iteration would otherwise hold every step to its last iteration.
    pub tolerance: f64,
    /// Weight β of the landmarks (the GA's feature points) at the first step; it falls
    /// in proportion to α, so the data decides at the end.
    pub landmark_weight: f64,
    /// Matches farther than this are not trusted at the first step (breadths)...
    pub max_distance: f64,
    /// ...and at the last: the limit shrinks with the stiffness, so the stiff steps can
    /// reach parts of the target far from the overlay and the soft ones trust only
    /// close matches.
    pub max_distance_end: f64,
    /// Matches whose normals differ by more than this are not trusted (degrees).
    pub max_angle_deg: f64,
    /// Weight of the backward matches (each target vertex pulling the nearest template
    /// vertex, which reaches protrusions such as ears that forward matches slide off),
    /// relative to the forward ones in total; 0 = forward matches only.
    pub backward_weight: f64,
    /// Match the prototype's own rims (mouth, eyes; not the neck) to the target's
    /// nearest rim that runs out the same way, instead of its surface (where their
    /// closest points would lie on the rim and be rejected, leaving the mouth corners to
    /// the stiffness). A rim vertex with no target rim near (a scan that filled the eyes
    /// or the mouth) matches the surface as any other vertex does.
    #[serde(default)]
    pub rims: bool,
    /// With `rims`, pin the two corners of each of the prototype's rims (the ends of its
    /// longest chord) to the corners of the target's rim nearest it, of its size, and
    /// lay the lips' slit along the target's whole: the nearest-rim matches alone
    /// cannot stretch a rim, so a smile's mouth would stay short of its corners. A
    /// target rim that is no affine image of the prototype's (a scan's hole joined to
    /// it) is matched point by point as before (`src/dense/rims.rs`).
    #[serde(default)]
    pub rim_corners: bool,
    /// Weight of the translation part in the stiffness (Amberg's γ): how much a
    /// difference between neighbouring vertices' translations costs against the same
    /// difference in their linear parts.
    pub gamma: f64,
    /// Share of the surface matches' pull that is point-to-plane (along the target's
    /// normal, free to slide along the surface); the rest is point-to-point, which
    /// anchors the vertex tangentially where it is. 0 = point-to-point only, solved for
    /// x, y and z apart; above 0 the three are coupled, and solved by conjugate
    /// gradients.
    #[serde(default)]
    pub plane_share: f64,
    /// Weight of the shape prior: each matched vertex's transform pays this times the
    /// square of how far its linear part is from the identity, so the template keeps
    /// its local shape, as overlaid, where the surface says nothing about sliding (a
    /// neck, a scalp: plane pulls cost nothing along them and the stiffness only
    /// prices differences between neighbours, so a smooth region could stretch and
    /// slide as a whole for free). 0 = Amberg's method as published.
    #[serde(default)]
    pub shape_weight: f64,
    /// The prior fades in over this distance (breadths, along the template's edges)
    /// from the nearest vertex without a trusted match, so that the transforms at the
    /// edge of what the target covers still carry the fit on into what it lacks (the
    /// back of a front-half scan).
    #[serde(default)]
    pub shape_fade: f64,
    /// Weight of the pulls from the parts of the target the template does not reach
    /// ([`super::UNREACHED_TOLERANCE`]), at the first step; it falls in proportion to
    /// the stiffness. Used as [`DenseParams::reach_pulls`] says.
    #[serde(default)]
    pub reach_weight: f64,
    /// When the reach pulls are used: a run of this stage uses them with `Always`
    /// only; `Auto` is the fit's (`crate::fit`): it runs the stage without them, and
    /// again with them where that run reaches too little of the target.
    #[serde(default)]
    pub reach_pulls: ReachPulls,
    /// When the matches are taken on the target smoothed ([`crate::mesh::taubin_smoothed`]).
    #[serde(default)]
    pub smooth_target: SmoothTarget,
    /// Weight of the pulls of each ear's patch towards the rigid pose in which it
    /// finds the target's ear ([`super::place_ear`]), at the first step; it falls in
    /// proportion to the stiffness, as the landmarks' does. 0 = off.
    #[serde(default)]
    pub ear_weight: f64,
    /// Scale ν of the Welsch weights on the surface matches at the first step (skull
    /// breadths): a match `d` away pulls with weight exp(−d²/2ν²), so the stiff steps,
    /// nearly one affine map, follow what most of the template agrees on and not a
    /// part of it far off (a front-half scan's full throat, which an affine map
    /// follows by flattening the whole head). 0 = every trusted match pulls fully.
    #[serde(default)]
    pub robust_scale: f64,
    /// ν at the last step; the steps between are spaced geometrically, as the
    /// stiffness is (Yao et al. 2020 shrink it the same way).
    #[serde(default)]
    pub robust_scale_end: f64,
    /// Anderson acceleration within each step ([`super::anderson`]): the next
    /// positions are the combination of the last this-many-plus-one solves' answers
    /// whose residuals cancel best; 0 = each answer as it is (Amberg's iteration).
    #[serde(default)]
    pub anderson: usize,
}

/// When the dense stage matches the template to the target's surface smoothed, so that
/// it does not follow a scan's speckle along the normals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum SmoothTarget {
    /// Where the target is rough for its shape (its roughness above 8, as a scan with
    /// 0.4 mm of speckle on a head is): the face error went down by 0.05 mm on such
    /// heads
    // `crate::mesh::ROUGH_ABOVE`. On the 16 held-out tune draws' noise heads the face
    // error's mean went from 1.491 to 1.441 mm, 15 better; clean heads are left as they
    // are (smoothed too, a 6k remesh lost 0.03–0.05 mm; docs/dense-stage.md, "Session
    // 19").
    #[default]
    Auto,
    /// Always, however smooth the target (a coarse clean mesh loses a little)
    Always,
    /// Never: the target's surface as it is
    Never,
}

impl SmoothTarget {
    /// Whether a target of this [`crate::mesh::roughness`] is smoothed.
    pub fn applies(self, roughness: Option<f64>) -> bool {
        match self {
            SmoothTarget::Auto => roughness.is_some_and(|r| r > crate::mesh::ROUGH_ABOVE),
            SmoothTarget::Always => true,
            SmoothTarget::Never => false,
        }
    }
}

/// When the dense stage pulls towards the parts of the target it does not reach
/// ([`DenseParams::reach_weight`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ReachPulls {
    /// Without them first; again with them where that run reaches less than 98% of
    /// the target and what it misses would pull (a wide head's ears, left on the skin
    /// beside the target's; not a neck beyond the prototype's edge), keeping the run
    /// that reaches more
    // The 98% is `crate::fit::REACH_RETRY`, the pull `crate::fit::REACH_RETRY_PULL`.
    // On the held-out tune heads the pulls took the wide heads' face error down by up
    // to 2.7 mm, and cost every fit a third more time where they ran from the start
    // (docs/dense-stage.md, "Session 16").
    #[default]
    Auto,
    /// From the first run
    Always,
    /// Never: the template is pulled by its own matches alone
    Never,
}

impl Default for DenseParams {
    fn default() -> Self {
        // Chosen on the held-out tune set (benches/heldout.py --set tune; the steps in
        // docs/dense-stage.md): softer ends and a wider match limit for the worst cases
        // (a wide head, the jaw open), no GA landmarks (they spoiled a front-half scan
        // and moved nothing else), the rims matched to rims, and iterations enough to
        // converge (10 -> 40 took the median face error from 1.81 to 1.65 mm and the
        // worst from 4.59 to 3.52). Then point-to-plane pulls at a share of 0.9 with a
        // step ending when 99% of the vertices settle: median 1.70 -> 1.61 mm, worst
        // 3.53 -> 2.59, mean 1.86 -> 1.73, in less time (shares 0.8 and 0.97: 1.62 and
        // 1.60, worst 3.62 and 2.62). With plane pulls 25 iterations a step are enough:
        // 40 -> 25 moved no tune head by more than 0.11 mm (worst 2.61 -> 2.59, mean
        // 1.727 -> 1.723) and took a fifth off the time; 15 cost a wide head 0.7 mm.
        // Then, on 48 tune heads (three draws, docs/dense-stage.md), starting at the
        // old schedule's fourth step (6.3, the same steps after it) moved one head's
        // face error by more than 0.1 mm (a jaw open, 2.42 -> 1.70; median 1.666 ->
        // 1.662, mean 1.843 -> 1.827) and took the dense stage's median from 2.53 to
        // 1.85 s: the three stiffest steps (50, 25, 12.6) barely moved the template.
        // Then γ = 2 (session 10, the same 48 heads): the prototype's vertices lie about
        // half a breadth from its centre, so a change of a vertex's linear part moves it
        // about half as far as the same change of its translation, and at γ = 1 the
        // stiffness let neighbours differ by translation (slide) at a quarter of the
        // cost of differing by shape. γ = 1, 2, 3, 5: face median 1.647, 1.639, 1.645,
        // 1.651, mean 1.824, 1.806, 1.799, 1.811, worst 4.233, 4.017, 4.075, 4.196.
        // Then the shape prior (session 11, the same heads): weight 1e-4 fading over
        // 0.6 breadths took the median 1.639 -> 1.619 and the mean 1.806 -> 1.777,
        // better on 25 heads and worse on 3 by more than 0.02 mm (docs/dense-stage.md).
        // Then the ears' pulls (session 20, the 16 draws' 32 wide heads): weight 1
        // falling with the stiffness took the face error's mean from 3.13 to 2.91 mm
        // and the worst from 5.76 to 4.48 (0.5: 3.06; 2: 2.92; falling with its square
        // 2.97, its square root 3.18), moving no other tune head by 0.02 mm but 4 better.
        // Then Welsch weights (session 21, 170 heads of ten draws): ν = 0.03 breadths at
        // every step took a front half that the stiff steps had flattened from 7.77 to
        // 3.5 mm and moved no other head by more than 0.12 mm but one better (0.05
        // falling to 0.02 did as well on the tune heads but kept an open jaw's lower lip
        // 15 mm off, against 7 without the weights and 8 with these).
        // Then Anderson acceleration (session 22, the same 170): combining the last 3
        // solves took the iterations from 93.1 to 70.3 a fit at the same accuracy (face
        // mean 1.864 -> 1.863 mm, worst 5.12 -> 5.09; 4 heads better and 7 worse by over
        // 0.02, all but a front half's +0.19 within 0.05); depths 2, 4 and 6 did the same.
        DenseParams {
            stiffness_start: 6.3,
            stiffness_end: 0.1,
            steps: 7,
            iterations: 25,
            tolerance: 2e-4,
            landmark_weight: 0.0,
            max_distance: 0.15,
            max_distance_end: 0.15,
            max_angle_deg: 60.0,
            backward_weight: 0.0,
            rims: true,
            rim_corners: true,
            gamma: 2.0,
            plane_share: 0.9,
            shape_weight: 1e-4,
            shape_fade: 0.6,
            reach_weight: 10.0,
            reach_pulls: ReachPulls::Auto,
            smooth_target: SmoothTarget::Auto,
            ear_weight: 1.0,
            robust_scale: 0.03,
            robust_scale_end: 0.03,
            anderson: 3,
        }
    }
}

impl DenseParams {
    /// The stiffness, the match distance and the Welsch scale (0 = none) of each
    /// step, stiff to soft.
    pub fn schedule(&self) -> Vec<(f64, f64, f64)> {
        let n = self.steps.max(1);
        let between = |a: f64, b: f64, t: f64| a * (b / a).powf(t);
        (0..n)
            .map(|s| {
                let t = if n == 1 {
                    1.0
                } else {
                    s as f64 / (n - 1) as f64
                };
                let robust = if self.robust_scale > 0.0 && self.robust_scale_end > 0.0 {
                    between(self.robust_scale, self.robust_scale_end, t)
                } else {
                    0.0
                };
                (
                    between(self.stiffness_start, self.stiffness_end, t),
                    between(self.max_distance, self.max_distance_end, t),
                    robust,
                )
            })
            .collect()
    }
}

/// What one stiffness step did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepStats {
    pub stiffness: f64,
    pub iterations: usize,
    /// Fraction of vertices with a trusted match at the step's last iteration.
    pub trusted: f64,
    /// Mean distance of the trusted matches at the last iteration (target units of the
    /// frame).
    pub mean_distance: f64,
}

/// The registered template.
#[derive(Debug, Clone)]
pub struct DenseResult {
    /// Every template vertex's final position (#V, the caller's units).
    pub positions: Vec<DVec3>,
    pub steps: Vec<StepStats>,
}

/// Why the dense stage failed.
#[derive(Debug, thiserror::Error)]
pub enum DenseError {
    #[error(transparent)]
    System(#[from] SystemError),
    #[error(transparent)]
    Mesh(#[from] crate::mesh::MeshError),
    #[error("no prototype vertex has a trusted match on the target (is it overlaid?)")]
    NoMatches,
}

/// Registers `template` (its vertices where it starts, its triangles) onto the target
/// behind `matcher`, pulled towards `landmarks` (template vertex, target position).
/// `lip_slit` marks the vertices of the template's rim between its lips (per vertex;
/// empty for none): with [`DenseParams::rim_corners`] that rim is laid along the
/// target's whole, the others by their corners. `breadth` is the skull breadth in these
/// units: every length in `params` is a multiple of it.
///
/// # Errors
/// [`DenseError::NoMatches`] when no vertex finds a trusted match, and
/// [`DenseError::System`] when a solve fails.
pub fn register_nicp(
    template: &TriMesh,
    lip_slit: &[bool],
    matcher: &SurfaceMatcher,
    landmarks: &[(usize, DVec3)],
    ears: &[super::EarPose],
    breadth: f64,
    params: &DenseParams,
) -> Result<DenseResult, DenseError> {
    let center = template.bbox().center();
    let to_unit = |p: DVec3| (p - center) / breadth;
    let from_unit = |p: DVec3| center + p * breadth;
    let rest: Vec<DVec3> = template.positions.iter().map(|p| to_unit(*p)).collect();
    let topology = MeshTopology::build(template, Path::new("prototype"))?;
    let mut neighbours = vec![Vec::new(); rest.len()];
    for &[a, b] in &topology.edges {
        let length = rest[a as usize].distance(rest[b as usize]);
        neighbours[a as usize].push((b, length));
        neighbours[b as usize].push((a, length));
    }
    let system = StiffnessSystem::new(rest, &topology.edges)?;
    let open = open_edges(&topology, &template.triangles);
    let max_angle = params.max_angle_deg.to_radians();
    let unit_landmarks: Vec<(usize, DVec3)> =
        landmarks.iter().map(|&(i, y)| (i, to_unit(y))).collect();
    let unit_ears: Vec<(usize, DVec3)> = (ears.iter())
        .flat_map(|e| e.vertices.iter().zip(&e.positions))
        .map(|(&i, &y)| (i, to_unit(y)))
        .collect();
    let schedule = params.schedule();
    let template_boundary = on_open_edges(template.positions.len(), &open);
    let rims = if params.rims {
        rims_but_the_neck(&topology, &open, &template.positions)
    } else {
        Vec::new()
    };
    // A rim vertex matches only target rims whose loop spans at least half its own
    // loop's (an eye's rim is not a scan's hole of a few millimetres beside it).
    let min_rim_span: Vec<f64> = (loop_spans(&topology, &template.positions).iter())
        .map(|s| RIM_SPAN_SHARE * s)
        .collect();
    let template_rims = if params.rims && params.rim_corners {
        rim_loops_but_the_neck(&topology, &template.positions, lip_slit)
    } else {
        Vec::new()
    };
    // The template as it moves: its positions are replaced after each solve.
    let mut mesh = template.clone();
    let mut steps = Vec::with_capacity(schedule.len());
    let mut state = SolveState::default();
    // Each vertex's last closest triangle and rim edge, which bound its next search.
    let mut near = vec![(NO_TRIANGLE, NO_EDGE); template.positions.len()];
    let share = params.plane_share.clamp(0.0, 1.0);
    let pull_unreached = params.reach_pulls == ReachPulls::Always && params.reach_weight > 0.0;
    let mut unreached = UnreachedSamples::new(if pull_unreached {
        matcher.samples()
    } else {
        &[]
    });
    for &(alpha, max_distance, robust_scale) in &schedule {
        let max_distance = max_distance * breadth;
        let welsch = welsch_weight(robust_scale * breadth);
        let beta = params.landmark_weight * alpha / params.stiffness_start;
        let mut lm: Vec<(usize, DVec3, f64)> =
            unit_landmarks.iter().map(|&(i, y)| (i, y, beta)).collect();
        let ear_w = params.ear_weight * alpha / params.stiffness_start;
        if ear_w > 0.0 {
            lm.extend(unit_ears.iter().map(|&(i, y)| (i, y, ear_w)));
        }
        let mut stats = StepStats {
            stiffness: alpha,
            iterations: 0,
            trusted: 0.0,
            mean_distance: 0.0,
        };
        let mut accelerated = Anderson::new(params.anderson);
        for _ in 0..params.iterations.max(1) {
            let current = &mesh.positions;
            let normals = mesh.vertex_normals();
            let rim_out = rim_directions(current, &rims);
            let pinned = rim_targets(
                current,
                &template_rims,
                &min_rim_span,
                matcher,
                max_distance,
            );
            // Each vertex's match, and whether it lies on a target rim.
            let matches: Vec<(Option<super::Match>, bool)> = (current.par_iter())
                .zip(normals.par_iter())
                .zip(rim_out.par_iter().zip(min_rim_span.par_iter()))
                .zip(near.par_iter_mut())
                .enumerate()
                .map(|(i, (((p, n), (out, span)), near))| {
                    let surface = |near: &mut (u32, u32)| {
                        let (m, t) = matcher.trusted_near(*p, *n, max_distance, max_angle, near.0);
                        near.0 = t;
                        (m, false)
                    };
                    if let (Some(q), Some(out)) = (pinned.get(i).copied().flatten(), out) {
                        let pin = super::Match {
                            point: q,
                            normal: *out,
                            smooth_normal: *out,
                            distance: p.distance(q),
                        };
                        (Some(pin), true)
                    } else if let Some(out) = out {
                        let (m, e) =
                            (matcher).nearest_rim(*p, *out, max_distance, max_angle, *span, near.1);
                        near.1 = e;
                        match m {
                            Some(m) => (Some(m), true),
                            // No target rim here (a scan that filled the eyes or the
                            // mouth): the rim vertex matches the surface as any other
                            // does, rather than float (docs/dense-stage.md, session 27).
                            None => surface(near),
                        }
                    } else {
                        surface(near)
                    }
                })
                .collect();
            let trusted = matches.iter().filter(|m| m.0.is_some()).count();
            if trusted == 0 {
                return Err(DenseError::NoMatches);
            }
            let mut pulls: Vec<Pull> = (matches.iter())
                .map(|(m, on_rim)| match m {
                    None => Pull::point(DVec3::ZERO, 0.0),
                    // A rim point belongs on the target's rim, not anywhere on a plane.
                    Some(m) if *on_rim || share == 0.0 => Pull::point(to_unit(m.point), 1.0),
                    Some(m) => {
                        let w = welsch(m.distance);
                        Pull {
                            target: to_unit(m.point),
                            point_weight: (1.0 - share) * w,
                            normal: m.smooth_normal,
                            plane_weight: share * w,
                        }
                    }
                })
                .collect();
            if params.backward_weight > 0.0 {
                let found = backward_matches(
                    current,
                    &normals,
                    &template_boundary,
                    matcher.samples(),
                    max_distance,
                    max_angle,
                );
                // Forward and backward pulls add ([`Pull::add_point`]).
                let w = params.backward_weight * current.len() as f64 / found.len().max(1) as f64;
                for (i, t) in found {
                    pulls[i].add_point(to_unit(t), w);
                }
            }
            if pull_unreached {
                let w = params.reach_weight * alpha / params.stiffness_start;
                let found = unreached.pulls(
                    &mesh,
                    &normals,
                    &template_boundary,
                    UNREACHED_TOLERANCE * breadth,
                    max_distance,
                    max_angle,
                );
                for (i, t, share) in found {
                    pulls[i].add_point(to_unit(t), w * share);
                }
            }
            let shape = shape_weights(&pulls, &neighbours, params);
            let next: Vec<DVec3> = system
                .solve_with_prior(&pulls, alpha, params.gamma, &shape, &lm, &mut state)?
                .into_iter()
                .map(from_unit)
                .collect();
            let moved = settled_move(&next, current);
            stats.iterations += 1;
            stats.trusted = trusted as f64 / next.len() as f64;
            stats.mean_distance = matches
                .iter()
                .filter_map(|m| m.0)
                .map(|m| m.distance)
                .sum::<f64>()
                / trusted as f64;
            let converged = moved <= params.tolerance * breadth;
            if converged {
                mesh.positions = next;
                break;
            }
            mesh.positions = accelerated.next(current, next);
        }
        steps.push(stats);
    }
    Ok(DenseResult {
        positions: mesh.positions,
        steps,
    })
}

/// How hard the parts of the target out of reach of `template` (registered: its
/// triangles, its vertices where they ended) would pull it ([`UnreachedSamples`], at
/// the last step's match distance): the pulls' weights summed, per template vertex. A
/// fit that reaches too little of its target only for parts nothing would pull (a
/// longer neck than the template's, beyond its boundary; a part facing away) gains
/// nothing from the pulls (`crate::fit::REACH_RETRY_PULL`).
///
/// # Errors
/// [`DenseError::Mesh`] when `template` is not a manifold surface.
pub fn out_of_reach_pull(
    template: &TriMesh,
    matcher: &SurfaceMatcher,
    breadth: f64,
    params: &DenseParams,
) -> Result<f64, DenseError> {
    let topology = MeshTopology::build(template, Path::new("prototype"))?;
    let open = open_edges(&topology, &template.triangles);
    let boundary = on_open_edges(template.positions.len(), &open);
    let pulls = UnreachedSamples::new(matcher.samples()).pulls(
        template,
        &template.vertex_normals(),
        &boundary,
        UNREACHED_TOLERANCE * breadth,
        params.max_distance_end * breadth,
        params.max_angle_deg.to_radians(),
    );
    let total: f64 = pulls.iter().map(|p| p.2).sum();
    Ok(total / template.positions.len().max(1) as f64)
}

/// A prototype's rim vertex matches target rims whose boundary loop spans at least this
/// share of its own loop's span. Without it, on the tune set's noise-and-holes surface
/// the eyes' and mouth's rims took the rims of 6 mm holes nearby: the prototype's
/// vertices within 5 mm of its rims (away from the holes) went from 0.78 mm on the
/// clean surface to 1.82 with the holes.
const RIM_SPAN_SHARE: f64 = 0.5;

/// A target rim whose layout misfits the prototype's rim by more than this share of its
/// length ([`super::rims::misfit`]) gets no pins: on 20 tune heads the clean rims
/// misfit by 0.4–3.0% and the noisy ones by up to 3.9%, those a hole had joined by
/// 2.2–7.1% (the eyes' 4.5–7.1%).
const MAX_RIM_MISFIT: f64 = 0.03;

/// A laid rim point farther than this share of the rim's length from the rim's affine
/// image is not pinned: on the same tune heads no clean mouth's point was farther than
/// 3.8%, and every mouth a hole had joined had points 5.6–11.4% off.
const MAX_POINT_MISFIT: f64 = 0.05;

/// The shape prior's weight at each vertex: [`DenseParams::shape_weight`] times the
/// vertex's pull (none without a trusted match), faded in from the vertices without one.
fn shape_weights(pulls: &[Pull], neighbours: &[Vec<(u32, f64)>], params: &DenseParams) -> Vec<f64> {
    if params.shape_weight <= 0.0 {
        return Vec::new();
    }
    let pull = |p: &Pull| p.point_weight + p.plane_weight;
    let fade = params.shape_fade;
    let distance = if fade > 0.0 {
        let sources: Vec<bool> = pulls.iter().map(|p| pull(p) == 0.0).collect();
        distances_within(neighbours, &sources, fade)
    } else {
        vec![f64::INFINITY; pulls.len()]
    };
    (pulls.iter().zip(distance))
        .map(|(p, d)| {
            let faded = if fade > 0.0 { (d / fade).min(1.0) } else { 1.0 };
            params.shape_weight * pull(p) * faded
        })
        .collect()
}

/// Each vertex's distance along the edges (`neighbours`: vertex, length) from the
/// nearest `source`, where it is under `limit`; infinity elsewhere (Dijkstra).
fn distances_within(neighbours: &[Vec<(u32, f64)>], sources: &[bool], limit: f64) -> Vec<f64> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    // The heap orders distances by their bits: for finite numbers of one sign those
    // order as the numbers do.
    let key = |d: f64| d.to_bits();
    let mut distance = vec![f64::INFINITY; sources.len()];
    let mut heap = BinaryHeap::new();
    for (i, _) in sources.iter().enumerate().filter(|(_, s)| **s) {
        distance[i] = 0.0;
        heap.push(Reverse((key(0.0), i as u32)));
    }
    while let Some(Reverse((bits, v))) = heap.pop() {
        let d = f64::from_bits(bits);
        if d > distance[v as usize] {
            continue;
        }
        for &(u, length) in &neighbours[v as usize] {
            let e = d + length;
            if e < distance[u as usize] && e < limit {
                distance[u as usize] = e;
                heap.push(Reverse((key(e), u)));
            }
        }
    }
    distance
}

/// The Welsch weight exp(−d²/2ν²) of a match `d` away, for scale `nu` (the same units;
/// 0 = every match weighs 1).
fn welsch_weight(nu: f64) -> impl Fn(f64) -> f64 {
    move |d: f64| {
        if nu > 0.0 {
            (-0.5 * (d / nu).powi(2)).exp()
        } else {
            1.0
        }
    }
}

/// The move that all but 1% of the vertices stay under, from `before` to `after`.
fn settled_move(after: &[DVec3], before: &[DVec3]) -> f64 {
    let mut moves: Vec<f64> = after
        .iter()
        .zip(before)
        .map(|(a, b)| a.distance(*b))
        .collect();
    if moves.is_empty() {
        return 0.0;
    }
    let k = (moves.len() * 99 / 100).min(moves.len() - 1);
    *moves.select_nth_unstable_by(k, f64::total_cmp).1
}

/// For each target sample (position, normal), the nearest template vertex it may pull:
/// within `max_distance`, normals within `max_angle`, and not on the template's
/// boundary (where the template ends, the target may go on: a longer neck, shoulders).
fn backward_matches(
    template: &[DVec3],
    normals: &[DVec3],
    template_boundary: &[bool],
    samples: &[(DVec3, DVec3)],
    max_distance: f64,
    max_angle: f64,
) -> Vec<(usize, DVec3)> {
    let grid = crate::mesh::PointIndex::new(template.to_vec(), max_distance.max(1e-12));
    let cos = max_angle.cos();
    samples
        .par_iter()
        .filter_map(|&(p, n)| {
            let i = grid.nearest_index(p)?;
            let ok = !template_boundary[i]
                && template[i].distance(p) <= max_distance
                && normals[i].dot(n) >= cos;
            ok.then_some((i, p))
        })
        .collect()
}

/// A prototype rim (not the neck): its vertices in loop order, and its corners (the
/// ends of its longest chord as overlaid) as indices into them.
struct TemplateRim {
    vertices: Vec<u32>,
    corners: [usize; 2],
    /// Its vertices as overlaid, where each one's share of its side is measured.
    rest: Vec<DVec3>,
    /// Laid along the target's rim whole (the lips), or by its corners alone.
    whole: bool,
}

/// The boundary loops but the lowest (the neck; see [`rims_but_the_neck`]); those
/// mostly on the `lip_slit` are laid whole.
fn rim_loops_but_the_neck(
    topology: &MeshTopology,
    positions: &[DVec3],
    lip_slit: &[bool],
) -> Vec<TemplateRim> {
    let neck = topology.lowest_loop(positions);
    (topology.boundary_loops.iter().enumerate())
        .filter(|&(k, l)| Some(k) != neck && l.len() >= 3)
        .map(|(_, l)| {
            let points: Vec<DVec3> = l.iter().map(|&v| positions[v as usize]).collect();
            let on_lips = (l.iter())
                .filter(|&&v| lip_slit.get(v as usize) == Some(&true))
                .count();
            TemplateRim {
                vertices: l.clone(),
                corners: super::rims::longest_chord(&points),
                rest: points,
                whole: 2 * on_lips > l.len(),
            }
        })
        .collect()
}

/// Where the corners of each of `rims` belong, and every vertex of a rim laid whole: on
/// the target's rim nearest it (the mean distance of its vertices from that rim within
/// `max_distance`, the rim's span at least the rim's `min_span`; see [`super::rims`]);
/// `None` at every other vertex. Empty when there are no rims.
fn rim_targets(
    current: &[DVec3],
    rims: &[TemplateRim],
    min_span: &[f64],
    matcher: &SurfaceMatcher,
    max_distance: f64,
) -> Vec<Option<DVec3>> {
    if rims.is_empty() {
        return Vec::new();
    }
    let mut targets = vec![None; current.len()];
    for rim in rims {
        let points: Vec<DVec3> = rim.vertices.iter().map(|&v| current[v as usize]).collect();
        let centre = points.iter().sum::<DVec3>() / points.len() as f64;
        let span = min_span[rim.vertices[0] as usize];
        let nearest = (matcher.rim_loops().iter())
            .filter(|l| l.span >= span && l.box_distance(centre) <= max_distance)
            .map(|l| (l, l.mean_distance(&points)))
            .filter(|&(_, d)| d <= max_distance)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((target, _)) = nearest else {
            continue;
        };
        let on = super::rims::lay_along(&points, &rim.rest, rim.corners, target);
        let residuals = super::rims::affine_residuals(&rim.rest, &on);
        if super::rims::misfit(&residuals) > MAX_RIM_MISFIT {
            // Joined to a scan's hole (or no rim of this kind): its corners are not
            // the rim's, so it takes the nearest rim points like any other.
            continue;
        }
        // A point laid along a hole's edge that joins the rim between its corners is
        // far from the rim's affine image: it takes the nearest rim point.
        let kept = |k: usize| residuals[k] <= MAX_POINT_MISFIT;
        if rim.whole {
            for (k, (&v, q)) in rim.vertices.iter().zip(on).enumerate() {
                if kept(k) {
                    targets[v as usize] = Some(q);
                }
            }
        } else {
            for k in rim.corners.into_iter().filter(|&k| kept(k)) {
                targets[rim.vertices[k] as usize] = Some(on[k]);
            }
        }
    }
    targets
}

/// The open edges (as [`open_edges`] gives them) of every boundary loop but the lowest
/// (the neck: where a scan's neck ends is arbitrary, and a front-half scan's cut would
/// pull the back of the neck forward). `positions` are in the head frame (+Y up).
fn rims_but_the_neck(
    topology: &MeshTopology,
    open: &[(u32, u32, u32)],
    positions: &[DVec3],
) -> Vec<(u32, u32, u32)> {
    let neck: std::collections::HashSet<u32> = (topology.lowest_loop(positions))
        .map(|k| topology.boundary_loops[k].iter().copied().collect())
        .unwrap_or_default();
    open.iter()
        .filter(|(a, b, _)| !(neck.contains(a) && neck.contains(b)))
        .copied()
        .collect()
}

/// For each vertex on one of `rims` (open edges with their triangle's third vertex),
/// the unit direction in which the surface ends there (the mean outward direction of
/// its rim edges); `None` elsewhere.
fn rim_directions(positions: &[DVec3], rims: &[(u32, u32, u32)]) -> Vec<Option<DVec3>> {
    let mut out = vec![DVec3::ZERO; positions.len()];
    for &(a, b, c) in rims {
        let [pa, pb, pc] = [a, b, c].map(|v| positions[v as usize]);
        let d = outward(pa, pb, pc);
        out[a as usize] += d;
        out[b as usize] += d;
    }
    out.into_iter()
        .map(|d| (d != DVec3::ZERO).then(|| d.normalize_or_zero()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shape_prior_fades_in_along_the_edges_from_unmatched_vertices() {
        // A path of 8 vertices 0.1 apart, plus a branch: 3 —0.25— 8. Vertex 0 has no
        // trusted match; the prior (fade 0.35) is 0 there and rises with the distance
        // along the edges, the pull's weight scaling it.
        let mut neighbours = vec![Vec::new(); 9];
        let mut join = |a: u32, b: u32, l: f64| {
            neighbours[a as usize].push((b, l));
            neighbours[b as usize].push((a, l));
        };
        for i in 0..7 {
            join(i, i + 1, 0.1);
        }
        join(3, 8, 0.25);
        let pulls: Vec<Pull> = (0..9)
            .map(|i| {
                let w = match i {
                    0 => 0.0,
                    5 => 0.5,
                    _ => 1.0,
                };
                Pull::point(DVec3::ZERO, w)
            })
            .collect();
        let params = DenseParams {
            shape_weight: 2.0,
            shape_fade: 0.35,
            ..DenseParams::default()
        };
        let w = shape_weights(&pulls, &neighbours, &params);
        let want = [0.0, 0.1, 0.2, 0.3, 0.35, 0.35 * 0.5, 0.35, 0.35, 0.35].map(|d| 2.0 * d / 0.35);
        for (i, (got, want)) in w.iter().zip(want).enumerate() {
            assert!(
                (got - want).abs() < 1e-12,
                "vertex {i}: {got} against {want}"
            );
        }
        // Without a fade every matched vertex has the whole prior; with no weight, none.
        let flat = shape_weights(
            &pulls,
            &neighbours,
            &DenseParams {
                shape_fade: 0.0,
                ..params
            },
        );
        assert_eq!(flat, vec![0.0, 2.0, 2.0, 2.0, 2.0, 1.0, 2.0, 2.0, 2.0]);
        let none = shape_weights(
            &pulls,
            &neighbours,
            &DenseParams {
                shape_weight: 0.0,
                ..params
            },
        );
        assert!(none.is_empty());
    }
}
