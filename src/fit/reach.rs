//! How much of the target the fit reaches: the share of the target's surface that lies
//! within a tolerance of the fitted head, and how far the rest lies. The dense stage
//! measures distances from the prototype's vertices to the target, so a part of the
//! target that no prototype vertex reaches (the ears of a head much wider than the
//! prototype, left where the overlay put them; a bust's shoulders; hair) is invisible
//! to it. Measured the other way, from the target, it shows.

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dense::SurfaceMatcher;
use crate::mesh::{MeshError, NO_TRIANGLE, TriMesh};

/// A part of the target counts as reached within this many skull breadths of the fit
/// (3 mm on a 15 cm skull), the tolerance beyond which `--reach-weight` pulls. On the
/// held-out tune heads, fitted whole heads left 0–1.5% of their target beyond it; the
/// wide heads whose ears the fit missed (face error 3–6 mm) 3.4–6%
/// (docs/dense-stage.md, "Session 15").
pub const REACH_TOLERANCE: f64 = crate::dense::UNREACHED_TOLERANCE;

/// Below this share reached, the dense stage runs again with the reach pulls
/// ([`crate::dense::ReachPulls::Auto`]). Chosen on the held-out tune heads
/// (docs/dense-stage.md, "Session 16"): of the 85 heads of draws 4–8, the 16 that
/// reached less than 98% took 92% of what the pulls gained (wide heads' ears), the
/// other 69 moved by 0.01 mm on average.
pub const REACH_RETRY: f64 = 0.98;

/// ...and only where what it misses would pull the fit at least this hard
/// ([`crate::dense::out_of_reach_pull`]: the pulls' weights per prototype vertex, 0.001
/// about three of the ICT prototype's vertices pulled in full). On the same tune heads
/// the 13 fits that ran twice without it split cleanly: the six whose misses pulled at
/// 0.0013 or more (wide heads: 0.0013–0.0072) took the face error down by 0.13–2.7 mm,
/// the seven at 0.0009 or less changed it by −0.01 to +0.04 mm for a fit's time again.
pub const REACH_RETRY_PULL: f64 = 0.001;

/// Below this share reached, the fit says which parts may be unfitted.
pub const REACH_WARNING: f64 = 0.97;

/// What [`reach`] measured. Lengths are in the target's own units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reach {
    /// Share of the target's area within `tolerance` of the fit.
    pub within: f64,
    /// What counts as reached ([`REACH_TOLERANCE`] skull breadths in a fit).
    pub tolerance: f64,
    /// The distance from the fit that 99% of the target's area lies within.
    pub p99: f64,
    /// The farthest any part of the target lies from the fit.
    pub farthest: f64,
}

impl std::fmt::Display for Reach {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.1}% of the target lies within {:.3} of the fit; 99% within {:.3}, the farthest part {:.3} away (the target's units)",
            100.0 * self.within,
            self.tolerance,
            self.p99,
            self.farthest
        )?;
        if self.within < REACH_WARNING {
            write!(
                f,
                ": the rest is not fitted (a part no head has, such as shoulders or hair, or one the fit missed, such as the ears of a head much wider than the prototype; below 98% the dense stage runs again pulled by what it misses, and --reach-pulls always pulls from the start)"
            )?;
        }
        Ok(())
    }
}

/// How much of `target` the surface `fit` reaches within `tolerance` (a fit uses
/// [`REACH_TOLERANCE`] skull breadths): each target triangle, weighted by its area,
/// counts at the distance from its centroid to the closest point of `fit`.
///
/// # Errors
/// [`MeshError`] when `fit` is not a surface (no triangles, not edge-manifold).
pub fn reach(fit: &TriMesh, target: &TriMesh, tolerance: f64) -> Result<Reach, MeshError> {
    let matcher = SurfaceMatcher::new(fit)?;
    // Neighbouring triangles mostly follow each other in a mesh's order, so the last
    // centroid's closest triangle bounds the next one's search.
    let mut samples: Vec<(f64, f64)> = (0..target.triangle_count())
        .into_par_iter()
        .map_init(
            || NO_TRIANGLE,
            |near, t| {
                let [a, b, c] = target.corners(t);
                let area = 0.5 * (b - a).cross(c - a).length();
                let centroid: DVec3 = (a + b + c) / 3.0;
                let (m, _, found) = matcher
                    .closest_within_near(centroid, f64::INFINITY, *near)
                    .expect("an unbounded search finds the closest point");
                *near = found;
                (m.distance, area)
            },
        )
        .collect();
    let total: f64 = samples.iter().map(|s| s.1).sum();
    if total <= 0.0 || !total.is_finite() {
        return Ok(Reach {
            within: 1.0,
            tolerance,
            p99: 0.0,
            farthest: 0.0,
        });
    }
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let within = ((samples.iter())
        .filter(|s| s.0 <= tolerance)
        .map(|s| s.1)
        .sum::<f64>()
        / total)
        .min(1.0);
    let mut below = 0.0;
    let p99 = (samples.iter())
        .find(|s| {
            below += s.1;
            below >= 0.99 * total
        })
        .map_or(0.0, |s| s.0);
    Ok(Reach {
        within,
        tolerance,
        p99,
        farthest: samples.last().map_or(0.0, |s| s.0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::prototype::builtin_prototype;

    #[test]
    fn a_target_the_fit_covers_is_reached_everywhere() {
        let head = builtin_prototype().mesh;
        let breadth = head.bbox().size().x;
        let r = reach(&head, &head, REACH_TOLERANCE * breadth).unwrap();
        assert_eq!(r.within, 1.0);
        assert!(r.farthest < 1e-9 * breadth, "{r:?}");
    }

    #[test]
    fn a_part_of_the_target_away_from_the_fit_is_counted_at_its_area_and_distance() {
        // The target is the head and a copy of it two breadths away: half its area is
        // unreached, and that half lies between one and three breadths off.
        let head = builtin_prototype().mesh;
        let breadth = head.bbox().size().x;
        let shift = DVec3::new(2.0 * breadth, 0.0, 0.0);
        let n = head.vertex_count() as u32;
        let mut positions = head.positions.clone();
        positions.extend(head.positions.iter().map(|p| *p + shift));
        let mut triangles = head.triangles.clone();
        triangles.extend(head.triangles.iter().map(|t| t.map(|v| v + n)));
        let target = TriMesh::new(positions, triangles);
        let r = reach(&head, &target, REACH_TOLERANCE * breadth).unwrap();
        assert!((r.within - 0.5).abs() < 1e-9, "{r:?}");
        assert!(r.p99 > breadth && r.farthest < 3.0 * breadth, "{r:?}");
        assert!((r.tolerance - REACH_TOLERANCE * breadth).abs() < 1e-12);
        assert!(r.to_string().contains("the rest is not fitted"), "{r}");
        let whole = reach(&head, &head, REACH_TOLERANCE * breadth).unwrap();
        assert!(
            whole.to_string().starts_with("100.0% of the target"),
            "{whole}"
        );
        assert!(!whole.to_string().contains("not fitted"), "{whole}");
    }
}
