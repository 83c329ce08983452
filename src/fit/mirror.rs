//! The part of a one-sided scan it lacks, from the side it has.
//!
//! Where a scan misses one side of the head (taken from one side, or that side cut
//! away), the dense stage carries the fit on into it by the stiffness alone, which
//! knows nothing of its shape. A head is nearly mirror-symmetric, so where the scan
//! covers a prototype vertex's mirror partner but lies far from the vertex itself, the
//! fit takes the mirror image of the partner's fitted place, blended in with the
//! distance from the scan so the covered part and its edge stay as fitted. The mirror
//! plane is the fit's own, from the pairs the scan covers on both sides; where those
//! are too few or the fit is not symmetric about any plane, nothing is moved. A scan
//! that lacks a part on both sides (a front half, a face, a crown, a neck) moves
//! nothing either: there the partner is missing too.

use glam::DVec3;
use serde::Serialize;

use crate::dense::{SurfaceMatcher, barycentric};
use crate::mesh::{NO_TRIANGLE, TriMesh};

/// Within this of the scan (skull breadths) a vertex counts as covered and keeps its
/// fitted place...
pub const COVERED_WITHIN: f64 = 0.04;
/// ...and beyond this it takes its partner's mirror image wholly (between, blended).
pub const MIRRORED_BEYOND: f64 = 0.1;
/// Fewer vertices than this taken wholly: no one-sided gap, nothing moved (a wide
/// head's ear left beside the scan's is fitted by the dense stage's own means).
pub const MIN_MIRRORED: usize = 150;
/// The fit's covered pairs must lie this close (rms, breadths) to mirror images of
/// each other about the plane found, or the plane is not trusted: a whole ICT head's
/// fit measures 0.015 (the partners' own offsets from the exact images among it), a
/// head without 40% of one side 0.055, as the fit beside the cut is pulled askew.
pub const MAX_PLANE_RMS: f64 = 0.08;
/// A prototype vertex's mirror image lies this close to the prototype's surface
/// (breadths), or it has no partner.
pub const PARTNER_WITHIN: f64 = 0.03;

/// Where each prototype vertex's mirror image lies on the prototype's own surface (its
/// frame's x = 0 the mirror plane): a triangle's corners and their barycentric weights,
/// where the surface passes close enough. A point, not the nearest vertex, so that no two
/// vertices share an image (mirrored onto one vertex, they would weld into one).
#[derive(Debug, Clone)]
pub struct MirrorMap {
    partner: Vec<Option<([u32; 3], [f64; 3])>>,
}

impl MirrorMap {
    /// From the prototype (`mesh`, in its frame); an image farther than `tolerance`
    /// from the surface has no partner.
    pub fn new(mesh: &TriMesh, tolerance: f64) -> MirrorMap {
        let Ok(surface) = SurfaceMatcher::new(mesh) else {
            return MirrorMap {
                partner: vec![None; mesh.positions.len()],
            };
        };
        let partner = (mesh.positions.iter())
            .map(|p| {
                let image = DVec3::new(-p.x, p.y, p.z);
                let (m, _, t) = surface.closest_within_near(image, tolerance, NO_TRIANGLE)?;
                let corners = mesh.triangles[t as usize];
                let [a, b, c] = corners.map(|v| mesh.positions[v as usize]);
                Some((corners, barycentric(m.point, a, b, c)))
            })
            .collect();
        MirrorMap { partner }
    }

    /// Vertex `i`'s mirror image where the prototype's vertices lie at `at` (its fit):
    /// its partner's point, carried by the partner triangle's corners.
    pub fn image(&self, i: usize, at: &[DVec3]) -> Option<DVec3> {
        let (corners, w) = self.partner[i]?;
        Some((0..3).map(|k| w[k] * at[corners[k] as usize]).sum())
    }

    /// Vertices with a partner.
    pub fn paired(&self) -> usize {
        self.partner.iter().flatten().count()
    }
}

/// What mirroring did (`report.json`'s `mirrored`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Mirrored {
    /// Vertices moved towards their partner's mirror image, and of them those taken
    /// wholly.
    pub vertices: usize,
    pub wholly: usize,
    /// How far the covered pairs lie from mirror images of each other about the plane
    /// (rms, skull breadths).
    pub plane_rms: f64,
}

/// `fitted` (the framed fit, prototype order) with what the scan lacks on one side
/// taken from the other, as the module says; `None` where nothing was moved.
pub fn complete_by_mirror(
    fitted: &mut [DVec3],
    map: &MirrorMap,
    scan: &SurfaceMatcher,
    breadth: f64,
) -> Option<Mirrored> {
    let distance: Vec<f64> = (fitted.iter())
        .map(|p| scan.closest(*p).0.distance / breadth)
        .collect();
    let covered = |i: usize| distance[i] <= COVERED_WITHIN;
    let weight = |i: usize| {
        let t =
            ((distance[i] - COVERED_WITHIN) / (MIRRORED_BEYOND - COVERED_WITHIN)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    let partner_covered = |i: usize| {
        (map.partner[i]).is_some_and(|(corners, _)| corners.iter().all(|&v| covered(v as usize)))
    };
    let moved: Vec<(usize, f64)> = (0..fitted.len())
        .filter(|&i| partner_covered(i))
        .map(|i| (i, weight(i)))
        .filter(|&(_, w)| w > 0.0)
        .collect();
    let wholly = moved.iter().filter(|m| m.1 >= 1.0).count();
    if wholly < MIN_MIRRORED {
        return None;
    }
    let (normal, offset, rms) = mirror_plane(fitted, map, &partner_covered, &covered, breadth)?;
    if rms > MAX_PLANE_RMS {
        return None;
    }
    let reflect = |p: DVec3| reflected(p, normal, offset);
    // Every new place from the fit as it was (an image is carried by other vertices).
    let places: Vec<(usize, DVec3)> = (moved.iter())
        .filter_map(|&(i, w)| Some((i, fitted[i].lerp(reflect(map.image(i, fitted)?), w))))
        .collect();
    for (i, p) in places {
        fitted[i] = p;
    }
    Some(Mirrored {
        vertices: moved.len(),
        wholly,
        plane_rms: rms,
    })
}

/// The plane (unit normal, offset) about which the fit's covered pairs lie most
/// nearly mirror images of each other, and their rms distance from that (breadths):
/// the normal is the pairs' principal direction of difference, the offset their
/// midpoints' mean along it. `None` with too few pairs apart to tell a plane.
fn mirror_plane(
    fitted: &[DVec3],
    map: &MirrorMap,
    partner_covered: &dyn Fn(usize) -> bool,
    covered: &dyn Fn(usize) -> bool,
    breadth: f64,
) -> Option<(DVec3, f64, f64)> {
    let pairs: Vec<(DVec3, DVec3)> = (0..fitted.len())
        .filter(|&i| covered(i) && partner_covered(i))
        .filter_map(|i| Some((fitted[i], map.image(i, fitted)?)))
        .filter(|(a, b)| a.distance(*b) > 0.1 * breadth)
        .collect();
    if pairs.len() < 50 {
        return None;
    }
    let mut c = nalgebra::Matrix3::<f64>::zeros();
    for (a, b) in &pairs {
        let d = nalgebra::Vector3::new(a.x - b.x, a.y - b.y, a.z - b.z);
        c += d * d.transpose();
    }
    let eigen = nalgebra::SymmetricEigen::new(c);
    let k = eigen.eigenvalues.imax();
    let e = eigen.eigenvectors.column(k);
    let normal = DVec3::new(e[0], e[1], e[2]).normalize();
    let offset = pairs
        .iter()
        .map(|(a, b)| normal.dot(0.5 * (*a + *b)))
        .sum::<f64>()
        / pairs.len() as f64;
    let reflect = |p: DVec3| reflected(p, normal, offset);
    let squares: f64 = pairs
        .iter()
        .map(|(a, b)| a.distance_squared(reflect(*b)))
        .sum();
    Some((
        normal,
        offset,
        (squares / pairs.len() as f64).sqrt() / breadth,
    ))
}

/// `p` mirrored about the plane of unit `normal` at `offset` along it.
fn reflected(p: DVec3, normal: DVec3, offset: f64) -> DVec3 {
    p - 2.0 * (normal.dot(p) - offset) * normal
}
