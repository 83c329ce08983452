//! The ears placed before the registration. An ear stands off the head, so the closest
//! points that the dense stage follows hold the prototype's ear wherever the overlay
//! left it: where the target's ear lies a centimetre or more away (a head much wider or
//! longer than the prototype), the prototype's skin is laid over the target's ear and
//! its own ear is flattened beside it. A rigid fit of the prototype's patch around the
//! ear, started from a grid of offsets, finds the target's ear by its shape, and the
//! dense stage's stiff steps pull the patch towards that pose
//! ([`super::DenseParams::ear_weight`]).

use glam::{DMat3, DVec3};
use rayon::prelude::*;
use serde::Serialize;

use super::SurfaceMatcher;
use crate::mesh::{TriMesh, rotation_from_vector};

/// Radius of the patch around the ear's feature point, skull breadths (about 33 mm on a
/// 15 cm skull: the ear and the skin around it).
pub const EAR_PATCH_RADIUS: f64 = 0.22;

/// A pose has found an ear where its patch costs at most this ([`EarPose::cost`]: its
/// vertices about 1.75 sigmas, 5 mm, off on average; the held-out tune heads' ears cost
/// 0.04–1.2, front halves cut through the ears 1.55–1.82)...
pub const EAR_MAX_COST: f64 = 1.4;

/// ...its matches pin it along the surface at least this well ([`EarPose::stability`]:
/// the tune heads' ears 0.14–0.53; a front half's patch, slid onto the smooth skin in
/// front of the cut, 0.002–0.086)...
pub const EAR_MIN_STABILITY: f64 = 0.12;

/// ...and it moves the ear by at most this, skull breadths (the starts reach 0.17 on
/// the diagonal; the tune heads' ears moved up to 0.2).
pub const EAR_MAX_MOVE: f64 = 0.25;

/// Spacing of the starting offsets along up and front, skull breadths.
const START_STEP: f64 = 0.06;

/// Offsets each way from the overlay's place: (2k+1)² starts, ±0.12 breadths.
const START_REACH: i32 = 2;

/// Most rounds of the rigid fit from each start.
const ROUNDS: usize = 15;

/// Every this many of the patch's vertices are fitted (all of them are pulled).
const FIT_EVERY: usize = 2;

/// The rigid fit stops when a step moves no patch point farther than this, skull
/// breadths (15 µm on a 15 cm skull).
const SETTLED: f64 = 1e-4;

/// Scale of the Cauchy weights and of the cost, skull breadths.
const SIGMA: f64 = 0.02;

/// Matches whose normals differ by more than this are not used (radians, 60°).
const MAX_ANGLE: f64 = std::f64::consts::FRAC_PI_3;

/// Matches farther than this are not looked for, skull breadths: four sigmas, where a
/// match would cost what a miss does.
const SEARCH: f64 = 4.0 * SIGMA;

/// An ear's patch and the rigid pose of it that fits the target best.
#[derive(Debug, Clone)]
pub struct EarPose {
    /// The patch's template vertices.
    pub vertices: Vec<usize>,
    /// Where the pose puts each of them.
    pub positions: Vec<DVec3>,
    /// Mean Cauchy loss of the patch's vertices in that pose, log(1 + (d/σ)²) with σ
    /// 0.02 breadths, a vertex without a trusted match (off the target, on its
    /// boundary, its normal turned away) as four sigmas off: lower fits better.
    pub cost: f64,
    /// The same fitted from the overlay's place, without an offset.
    pub cost_unmoved: f64,
    /// How far the pose moves the ear's feature point.
    pub moved: f64,
    /// How well the pose is pinned along the surface: the smallest eigenvalue of the
    /// matched normals' weighted second moment over the largest (0 for a patch that
    /// could slide along a plane or a cylinder at no cost, up to 1/2 for normals that
    /// span every direction, as an ear's do).
    pub stability: f64,
    /// Whether the pose found an ear on the target ([`EAR_MAX_COST`],
    /// [`EAR_MIN_STABILITY`], [`EAR_MAX_MOVE`]): where not, the target lacks it (a
    /// front half, an ear under hair) and the dense stage is not pulled.
    pub found: bool,
}

/// The rigid pose of `template`'s patch around vertex `centre` (within
/// [`EAR_PATCH_RADIUS`] breadths) that fits the target behind `matcher` best, of those
/// reached from a grid of starting offsets along the frame's up (+Y) and front (+Z);
/// `None` for a patch of fewer than six vertices.
pub fn place_ear(
    template: &TriMesh,
    normals: &[DVec3],
    centre: usize,
    matcher: &SurfaceMatcher,
    breadth: f64,
) -> Option<EarPose> {
    let c = template.positions[centre];
    let vertices: Vec<usize> = (0..template.positions.len())
        .filter(|&i| template.positions[i].distance(c) < EAR_PATCH_RADIUS * breadth)
        .collect();
    if vertices.len() < 6 {
        return None;
    }
    let fitted: Vec<usize> = vertices.iter().copied().step_by(FIT_EVERY).collect();
    let patch = Patch {
        points: fitted.iter().map(|&i| template.positions[i]).collect(),
        normals: fitted.iter().map(|&i| normals[i]).collect(),
        centre: c,
        matcher,
        breadth,
    };
    let fit_from = |offset: DVec3| {
        let mut pose = Pose {
            turn: DMat3::IDENTITY,
            shift: offset,
        };
        for _ in 0..ROUNDS {
            let Some(next) = patch.step(pose) else { break };
            let settled = patch.largest_move(pose, next) < SETTLED * breadth;
            pose = next;
            if settled {
                break;
            }
        }
        (patch.cost(pose), pose)
    };
    let offsets: Vec<DVec3> = (-START_REACH..=START_REACH)
        .flat_map(|dy| (-START_REACH..=START_REACH).map(move |dz| (dy, dz)))
        .map(|(dy, dz)| DVec3::new(0.0, dy as f64, dz as f64) * START_STEP * breadth)
        .collect();
    let fits: Vec<(f64, Pose)> = offsets.par_iter().map(|&o| fit_from(o)).collect();
    let unmoved = fits[offsets.len() / 2].0;
    // The first of the lowest, so that ties go the same way on every run.
    let (cost, pose) = fits
        .into_iter()
        .reduce(|best, f| if f.0 < best.0 { f } else { best })?;
    let stability = patch.stability(pose);
    // The centre only shifts: the turn is about it.
    let moved = pose.shift.length();
    Some(EarPose {
        positions: (vertices.iter())
            .map(|&i| pose.place(c, template.positions[i]))
            .collect(),
        stability,
        found: cost <= EAR_MAX_COST
            && stability >= EAR_MIN_STABILITY
            && moved <= EAR_MAX_MOVE * breadth,
        vertices,
        cost,
        cost_unmoved: unmoved,
        moved,
    })
}

/// What `report.json` says of one ear.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EarReport {
    /// The feature point it was placed around (`ear_left`, `ear_right`).
    pub name: String,
    /// [`EarPose::cost`] and [`EarPose::cost_unmoved`].
    pub cost: f64,
    pub cost_unmoved: f64,
    /// How far the pose moved it, in the target's units.
    pub moved: f64,
    /// [`EarPose::stability`].
    pub stability: f64,
    /// Whether the dense stage was pulled towards it ([`EarPose::found`]).
    pub used: bool,
}

/// A rigid pose of a patch: turned about its centre c, then shifted.
#[derive(Debug, Clone, Copy)]
struct Pose {
    turn: DMat3,
    shift: DVec3,
}

impl Pose {
    /// Where the pose puts `p` of a patch centred at `c`.
    fn place(&self, c: DVec3, p: DVec3) -> DVec3 {
        c + self.turn * (p - c) + self.shift
    }
}

/// A patch in the rigid fit: its template points and normals, rotated about `centre`.
struct Patch<'a> {
    points: Vec<DVec3>,
    normals: Vec<DVec3>,
    centre: DVec3,
    matcher: &'a SurfaceMatcher,
    breadth: f64,
}

impl Patch<'_> {
    /// Each point's place in `pose` (the turn about the centre, then the shift) and its
    /// trusted match there.
    fn matches(&self, pose: Pose) -> impl Iterator<Item = (DVec3, Option<super::Match>)> + '_ {
        (self.points.iter().zip(&self.normals)).map(move |(p, n)| {
            let q = pose.place(self.centre, *p);
            let m = (self.matcher).trusted(q, pose.turn * *n, SEARCH * self.breadth, MAX_ANGLE);
            (q, m)
        })
    }

    /// One Gauss–Newton step of the Cauchy-weighted point-to-plane fit of the pose.
    fn step(&self, pose: Pose) -> Option<Pose> {
        let mut ata = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        let mut atb = nalgebra::SVector::<f64, 6>::zeros();
        let mut used = 0;
        for (q, m) in self.matches(pose) {
            let Some(m) = m else { continue };
            let r = m.distance / (SIGMA * self.breadth);
            let w = 1.0 / (1.0 + r * r);
            let arm = (q - self.centre).cross(m.normal);
            let n = m.normal;
            let row = nalgebra::SVector::<f64, 6>::from([arm.x, arm.y, arm.z, n.x, n.y, n.z]);
            ata += w * row * row.transpose();
            atb += w * row * (m.point - q).dot(n);
            used += 1;
        }
        if used < 6 {
            return None;
        }
        let x = ata.cholesky()?.solve(&atb);
        let turn = rotation_from_vector(DVec3::new(x[0], x[1], x[2]));
        let t = DVec3::new(x[3], x[4], x[5]);
        // q' = c + turn (q - c) + t, with q = c + pose.turn (p - c) + pose.shift.
        Some(Pose {
            turn: turn * pose.turn,
            shift: turn * pose.shift + t,
        })
    }

    /// How far the farthest patch point lies between poses `a` and `b`.
    fn largest_move(&self, a: Pose, b: Pose) -> f64 {
        (self.points.iter())
            .map(|&p| a.place(self.centre, p).distance(b.place(self.centre, p)))
            .fold(0.0, f64::max)
    }

    /// [`EarPose::stability`] of `pose`.
    fn stability(&self, pose: Pose) -> f64 {
        let mut moment = nalgebra::Matrix3::<f64>::zeros();
        for (_, m) in self.matches(pose) {
            let Some(m) = m else { continue };
            let r = m.distance / (SIGMA * self.breadth);
            let n = nalgebra::Vector3::new(m.normal.x, m.normal.y, m.normal.z);
            moment += n * n.transpose() / (1.0 + r * r);
        }
        let e = moment.symmetric_eigenvalues();
        let (lo, hi) = (e.min(), e.max());
        if hi > 0.0 { lo / hi } else { 0.0 }
    }

    /// [`EarPose::cost`] of `pose`.
    fn cost(&self, pose: Pose) -> f64 {
        let miss = 17.0f64.ln();
        let total: f64 = self
            .matches(pose)
            .map(|(_, m)| match m {
                Some(m) => (1.0 + (m.distance / (SIGMA * self.breadth)).powi(2)).ln(),
                None => miss,
            })
            .sum();
        total / self.points.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square sheet in z = 0, side 2 (breadths), `n` cells a side, with an ear-like
    /// bump (a Gaussian of height 0.12, radius 0.05) centred at `bump`.
    fn sheet_with_bump(n: u32, bump: DVec3) -> TriMesh {
        crate::mesh::grid_mesh(n, |i, j| {
            let (x, y) = (
                -1.0 + 2.0 * i as f64 / n as f64,
                -1.0 + 2.0 * j as f64 / n as f64,
            );
            let r2 = (x - bump.x).powi(2) + (y - bump.y).powi(2);
            DVec3::new(x, y, 0.12 * (-r2 / (2.0 * 0.05f64.powi(2))).exp())
        })
    }

    /// The vertex of `mesh` nearest its bump's axis (x = y = 0).
    fn tip_of(mesh: &TriMesh) -> usize {
        (0..mesh.positions.len())
            .min_by(|&a, &b| {
                let d = |i: usize| mesh.positions[i].truncate().length();
                d(a).total_cmp(&d(b))
            })
            .unwrap()
    }

    #[test]
    fn a_bump_moved_beyond_the_matches_reach_is_found_by_its_shape() {
        // The template's bump at the origin, the target's 0.12 breadths up (+Y) and
        // remeshed: from the template's place the closest points hold the patch on the
        // flat sheet beside the target's bump; one of the offset starts finds it.
        let template = sheet_with_bump(80, DVec3::ZERO);
        let shift = DVec3::new(0.0, 0.12, 0.0);
        let target = sheet_with_bump(67, shift);
        let matcher = SurfaceMatcher::new(&target).unwrap();
        let normals = template.vertex_normals();
        let centre = tip_of(&template);
        let pose = place_ear(&template, &normals, centre, &matcher, 1.0).unwrap();
        assert!(pose.cost < pose.cost_unmoved, "{pose:?}");
        let tip = pose.vertices.iter().position(|&v| v == centre).unwrap();
        let found = pose.positions[tip];
        let wanted = template.positions[centre] + shift;
        assert!(
            found.distance(wanted) < 0.01,
            "the bump's tip went to {found}, not {wanted}"
        );
        assert!((pose.moved - shift.y).abs() < 0.01, "moved {}", pose.moved);
        // A bump already in place stays there.
        let still = place_ear(
            &template,
            &normals,
            centre,
            &SurfaceMatcher::new(&template).unwrap(),
            1.0,
        )
        .unwrap();
        assert!(still.moved < 1e-3, "moved {}", still.moved);
        // A target cut through the bump (a front half cut through the ears) has no
        // ear to find: half the patch lies off it.
        let half: Vec<[u32; 3]> = (target.triangles.iter())
            .filter(|t| t.iter().all(|&v| target.positions[v as usize].y < shift.y))
            .copied()
            .collect();
        let cut = SurfaceMatcher::new(&TriMesh::new(target.positions.clone(), half)).unwrap();
        let lost = place_ear(&template, &normals, centre, &cut, 1.0).unwrap();
        assert!(!lost.found, "{lost:?}");
    }
}
