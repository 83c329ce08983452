//! The parts of the target the template does not reach, and the pulls they make
//! ([`super::DenseParams::reach_weight`]). The dense stage's matches run from the
//! template to the target, so a protrusion of the target that no template vertex
//! reaches (the ears of a head much wider than the prototype, laid 2–3 cm forward by
//! the overlay) pulls nothing back otherwise: its template part settles on the skin
//! beside it.

use glam::DVec3;
use rayon::prelude::*;

use crate::mesh::TriMesh;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::PointQueryWithLocation;
use parry3d_f64::shape::TriMesh as PTriMesh;

/// A part of the target farther than this (breadths) from the template's surface is
/// not reached; the fit's reach (`src/fit/reach.rs`) uses the same tolerance.
pub const UNREACHED_TOLERANCE: f64 = 0.02;

/// Target samples [`UnreachedSamples`] tests, at most (every k-th of a finer target).
const MAX_UNREACHED_SAMPLES: usize = 30_000;

/// The target samples that may pull, each with the template point it was last found
/// nearest (triangle, barycentric weights), kept from one iteration to the next.
///
/// The template moves little between iterations, and most of the target stays
/// reached: the distance from a sample to where its old nearest point now lies bounds
/// its distance to the surface from above, so a sample whose bound is within the
/// tolerance is still reached and needs no search. Only the others are searched for
/// (on `tune/identity_05` about one in twelve), which took the search from a third of
/// the dense stage's time to a few per cent; the pulls are the same to the bit.
pub struct UnreachedSamples {
    samples: Vec<(DVec3, DVec3)>,
    last: Vec<Option<(u32, [f64; 3])>>,
}

impl UnreachedSamples {
    /// Every k-th of the target's `samples` (position, normal), at most
    /// [`MAX_UNREACHED_SAMPLES`], none searched yet.
    pub fn new(samples: &[(DVec3, DVec3)]) -> UnreachedSamples {
        let step = samples.len().div_ceil(MAX_UNREACHED_SAMPLES).max(1);
        let samples: Vec<(DVec3, DVec3)> = samples.iter().step_by(step).copied().collect();
        let last = vec![None; samples.len()];
        UnreachedSamples { samples, last }
    }

    /// The pulls of the samples the template does not reach, as (vertex, target point,
    /// weight). Each sample farther than `tolerance` from the template's surface
    /// (within `max_distance`) pulls the corners of the template's nearest triangle by
    /// their barycentric weights, those whose normals agree within `max_angle` and
    /// that are not on the template's boundary; its weight rises from 0 at the
    /// tolerance to 1 at twice it. Both keep the pulls continuous as the template
    /// moves: a pull that stopped at the tolerance, or went to the nearest vertex,
    /// would switch on and off or jump between vertices, and the steps would not
    /// settle. A vertex pulled by several samples takes their weighted mean at their
    /// mean weight, so the target's density does not weigh in.
    pub fn pulls(
        &mut self,
        template: &TriMesh,
        normals: &[DVec3],
        template_boundary: &[bool],
        tolerance: f64,
        max_distance: f64,
        max_angle: f64,
    ) -> Vec<(usize, DVec3, f64)> {
        let positions = &template.positions;
        let on_surface = |(t, w): (u32, [f64; 3])| {
            let [a, b, c] = template.triangles[t as usize].map(|v| positions[v as usize]);
            w[0] * a + w[1] * b + w[2] * c
        };
        // Those not known to be reached, by the bound above.
        let open: Vec<usize> = (0..self.samples.len())
            .filter(|&s| match self.last[s] {
                Some(near) => self.samples[s].0.distance(on_surface(near)) > tolerance,
                None => true,
            })
            .collect();
        if open.is_empty() {
            return Vec::new();
        }
        let vertices: Vec<PVec> = positions.iter().map(|p| PVec::new(p.x, p.y, p.z)).collect();
        let Ok(surface) = PTriMesh::new(vertices, template.triangles.clone()) else {
            return Vec::new();
        };
        let found: Vec<(usize, u32, DVec3, f64)> = open
            .par_iter()
            .filter_map(|&s| {
                let p = self.samples[s].0;
                let (proj, (t, _)) = surface.project_local_point_and_get_location_with_max_dist(
                    PVec::new(p.x, p.y, p.z),
                    false,
                    max_distance,
                )?;
                let q = DVec3::new(proj.point.x, proj.point.y, proj.point.z);
                Some((s, t, q, p.distance(q)))
            })
            .collect();
        let cos = max_angle.cos();
        let mut sum = vec![(DVec3::ZERO, 0.0, 0usize); positions.len()];
        for &(s, t, q, d) in &found {
            let tri = template.triangles[t as usize];
            let [a, b, c] = tri.map(|v| positions[v as usize]);
            let w = super::matching::barycentric(q, a, b, c);
            self.last[s] = Some((t, on_triangle(w)));
            let ramp = (d / tolerance - 1.0).min(1.0);
            if ramp <= 0.0 || d > max_distance {
                continue;
            }
            let (p, n) = self.samples[s];
            for k in 0..3 {
                let (i, w) = (tri[k] as usize, ramp * w[k]);
                if w > 0.0 && !template_boundary[i] && normals[i].dot(n) >= cos {
                    sum[i].0 += w * p;
                    sum[i].1 += w;
                    sum[i].2 += 1;
                }
            }
        }
        // A vertex takes its samples' weighted mean, at their mean weight.
        (sum.into_iter().enumerate())
            .filter(|(_, (_, w, _))| *w > 0.0)
            .map(|(i, (s, w, k))| (i, s / w, w / k as f64))
            .collect()
    }
}

/// Barycentric weights clamped onto the triangle, so the point they make as the
/// template moves stays on its surface and the bound holds.
fn on_triangle(w: [f64; 3]) -> [f64; 3] {
    let w = w.map(|x| x.max(0.0));
    let sum = w[0] + w[1] + w[2];
    if sum > 0.0 {
        w.map(|x| x / sum)
    } else {
        [1.0, 0.0, 0.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_target_out_of_reach_pulls_and_it_pulls_its_nearest_triangles_corners() {
        // A unit square of two triangles in z = 0; target samples above it.
        let template = super::super::matching::unit_square();
        let up = DVec3::Z;
        let normals = vec![up; 4];
        let free = vec![false; 4];
        let tolerance = 0.02;
        let pulls = |samples: &[(DVec3, DVec3)]| {
            let mut p = UnreachedSamples::new(samples)
                .pulls(&template, &normals, &free, tolerance, 0.5, 1.0);
            p.sort_by_key(|x| x.0);
            p
        };
        // Within the tolerance: reached, no pull.
        assert!(pulls(&[(DVec3::new(0.6, 0.3, 0.019), up)]).is_empty());
        // Twice the tolerance and more: a full pull, shared by the corners of the
        // triangle below (0, 1, 2) by their barycentric weights, towards the sample.
        let far = DVec3::new(0.6, 0.3, 0.1);
        let p = pulls(&[(far, up)]);
        assert_eq!(p.iter().map(|x| x.0).collect::<Vec<_>>(), [0, 1, 2]);
        let weights: Vec<f64> = p.iter().map(|x| x.2).collect();
        for (w, want) in weights.iter().zip([0.4, 0.3, 0.3]) {
            assert!((w - want).abs() < 1e-12, "{weights:?}");
        }
        assert!(p.iter().all(|x| x.1 == far));
        // Halfway up the ramp: half the pull.
        let p = pulls(&[(DVec3::new(0.6, 0.3, 0.03), up)]);
        assert!(
            (p.iter().map(|x| x.2).sum::<f64>() - 0.5).abs() < 1e-9,
            "{p:?}"
        );
        // A sample facing away (a surface's other side) does not pull, nor one
        // beyond the match distance.
        assert!(pulls(&[(far, -up)]).is_empty());
        assert!(pulls(&[(DVec3::new(0.6, 0.3, 0.6), up)]).is_empty());
    }

    #[test]
    fn samples_kept_from_the_last_iteration_pull_as_a_fresh_search_does() {
        // A bumpy sheet of samples over the square, and the square moved up in small
        // steps, tilting: the kept samples skip the search where their old nearest
        // point bounds them within the tolerance, and must pull exactly as fresh ones.
        let mut template = super::super::matching::unit_square();
        let samples: Vec<(DVec3, DVec3)> = (0..400)
            .map(|k| {
                let (x, y) = ((k % 20) as f64 / 19.0, (k / 20) as f64 / 19.0);
                let z = 0.05 * (7.0 * x).sin() * (5.0 * y).cos();
                (DVec3::new(x, y, z), DVec3::Z)
            })
            .collect();
        let normals = vec![DVec3::Z; 4];
        let free = vec![false; 4];
        let mut kept = UnreachedSamples::new(&samples);
        let rest = template.positions.clone();
        let mut pulled = 0;
        for step in 0..12 {
            let lift = 0.004 * step as f64;
            for (p, r) in template.positions.iter_mut().zip(&rest) {
                *p = *r + DVec3::new(0.0, 0.0, lift * (1.0 + r.x));
            }
            let fresh =
                UnreachedSamples::new(&samples).pulls(&template, &normals, &free, 0.02, 0.5, 1.0);
            let again = kept.pulls(&template, &normals, &free, 0.02, 0.5, 1.0);
            assert_eq!(again, fresh, "step {step}");
            pulled += fresh.len();
        }
        assert!(pulled > 0, "the sheet must leave some samples out of reach");
    }
}
