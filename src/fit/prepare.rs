//! What a fit computes once per prototype and once per target, before the GA.

use std::path::Path;
use std::sync::Arc;

use glam::{DMat3, DVec3};

use super::{FitError, FitParams};
use crate::detect::{HeadPoints, detect_head_points};
use crate::mesh::{HeadFrame, PointGrid, Similarity, TriMesh};
use crate::rbf::{MorphOperator, RbfNetwork, RbfOptions};
use crate::rig::Prototype;
use crate::sampling::{RangeImage, SamplingSetup};

/// The prototype in its head frame with its RBF networks and morph operator.
#[derive(Debug, Clone)]
pub struct PreparedPrototype {
    pub prototype: Prototype,
    pub frame: HeadFrame,
    pub framed: TriMesh,
    /// Feature points (#K, rig order), prototype frame: the RBF centres.
    pub centers: Vec<DVec3>,
    pub network: RbfNetwork,
    pub operator: MorphOperator,
    pub triangles: Arc<Vec<[u32; 3]>>,
    /// The detector's points on the prototype (its frame): targets are turned to match.
    pub points: HeadPoints,
}

impl PreparedPrototype {
    /// # Errors
    /// [`FitError::Mesh`] for an unusable mesh, [`FitError::Rbf`] for coincident
    /// feature points.
    pub fn new(prototype: &Prototype, rbf: RbfOptions) -> Result<PreparedPrototype, FitError> {
        let frame = HeadFrame::fit(&prototype.mesh, prototype.rig.frame, Path::new("prototype"))?;
        let framed = frame.to_frame_mesh(&prototype.mesh);
        // Detected points are centred where the detector finds them on the prototype
        // (the same rule as on the target), not at the nearest vertex the rig names.
        let detected = detect_head_points(&framed).map_err(FitError::PrototypeDetect)?;
        let centers: Vec<DVec3> = prototype
            .rig
            .feature_points
            .iter()
            .map(|f| {
                f.detect
                    .map_or(framed.positions[f.vertex as usize], |d| detected.point(d))
            })
            .collect();
        let network = RbfNetwork::new(&centers, rbf)?;
        let operator = MorphOperator::new(&network, &framed.positions);
        Ok(PreparedPrototype {
            points: detected,
            prototype: prototype.clone(),
            frame,
            triangles: Arc::new(framed.triangles.clone()),
            framed,
            centers,
            network,
            operator,
        })
    }
}

/// The target in its head frame, its detected points, its samples and its cylindrical
/// range image.
#[derive(Debug, Clone)]
pub struct PreparedTarget {
    pub frame: HeadFrame,
    pub framed: TriMesh,
    pub points: HeadPoints,
    pub setup: Arc<SamplingSetup>,
    pub range: RangeImage,
}

impl PreparedTarget {
    /// Frames the target, then turns the frame so the target lines up with the framed
    /// prototype (`reference_mesh`, its detected points `reference`): every head, tilted
    /// or not, is sampled the way the prototype is.
    ///
    /// # Errors
    /// [`FitError::Mesh`] for an unusable mesh, [`FitError::Detect`] when it does not
    /// look like a head in the stated frame.
    pub fn new(
        target: &TriMesh,
        params: &FitParams,
        reference_mesh: &TriMesh,
        reference: &HeadPoints,
    ) -> Result<PreparedTarget, FitError> {
        params.check()?;
        target.check(Path::new("target"))?;
        let mut frame = HeadFrame::fit(target, params.target_convention, Path::new("target"))?;
        // Lay the target over the prototype: a trimmed similarity ICP of the prototype's
        // head band onto the target, run to its fixed point, says how the target is
        // turned, placed and sized. The frame then depends on the target's surface
        // alone, not on its bounding box, so a moved, turned or rescaled copy of a
        // target lands where the target itself lands (a bounding-box frame put a 10°
        // turned ICT copy 2% larger and 0.5 units off). Lining up helps untilted heads
        // too: a tilted copy first fitted better than the original, because only the
        // copy was turned.
        let overlay = align_to_prototype(&frame.to_frame_mesh(target), reference_mesh, reference);
        let r = overlay.rotation;
        let angle = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos();
        // A turn of more than 45° means the frame flags are wrong, not a tilt: the
        // detector then says what it does not find.
        if angle < 45f64.to_radians() && overlay.scale.is_finite() && overlay.scale > 0.0 {
            frame.to_frame = overlay.inverse().after(&frame.to_frame);
        }
        let framed = frame.to_frame_mesh(target);
        let points = detect_head_points(&framed)?;
        let setup = SamplingSetup::new(&points, params.sampling, |g| {
            g.scatter(&framed.positions, &framed.triangles)
        });
        let b = framed.bbox();
        let range = RangeImage::new(
            &framed.positions,
            &framed.triangles,
            points.top_of_head.x,
            points.top_of_head.z,
            (b.min.y, b.max.y),
            720,
            400,
        );
        Ok(PreparedTarget {
            frame,
            framed,
            points,
            setup: Arc::new(setup),
            range,
        })
    }
}

/// Most rounds of [`align_to_prototype`]; it usually reaches its fixed point in tens.
const ICP_ROUNDS: usize = 200;

/// Prototype vertices [`align_to_prototype`] matches (about; every k-th of the band).
const ICP_SAMPLES: usize = 3000;

/// Rounds without a smaller step after which [`align_to_prototype`] stops.
const ICP_STALL: usize = 15;

/// Scale of the Cauchy weights of [`align_to_prototype`], skull breadths.
const ICP_SIGMA: f64 = 0.03;

/// The similarity taking the prototype's head band (between its chin and top) onto the
/// target, by robust point-to-plane ICP from the identity: rounds that each match about
/// 3000 prototype vertices to their nearest target surface samples (vertices and
/// triangle centroids, with their normals), weight each match by 1/(1 + (d/σ)²) with σ
/// = 0.03 breadths, and take the Gauss–Newton step of the similarity (scale, rotation,
/// translation) that shrinks the weighted distances to the samples' tangent planes,
/// until no point moves by more than 1e-9 breadths or the steps stop shrinking.
///
/// Each choice here is what made a turned copy of a target land where the target
/// lands (measured on the ICT heads turned by 10°, the pose of the copy against the
/// original's): point-to-point ICP with the worst fifth trimmed, stopped at a small
/// step, ended up to 2.4° apart (it creeps, and stops wherever its matches settle);
/// point-to-plane with trimming, run to its fixed point, up to 0.8°; with smooth
/// weights instead of trimming (no set of matches that flips in and out), 0.001–0.06°.
fn align_to_prototype(target: &TriMesh, proto: &TriMesh, points: &HeadPoints) -> Similarity {
    let b = points.breadth;
    let band: Vec<DVec3> = proto
        .positions
        .iter()
        .copied()
        .filter(|p| p.y > points.chin.y - 0.05 * b && p.y < points.top_of_head.y - 0.05 * b)
        .collect();
    let step = (band.len() / ICP_SAMPLES).max(1);
    let sample: Vec<DVec3> = band.into_iter().step_by(step).collect();
    let mut surface = target.positions.clone();
    let mut normals = target.vertex_normals();
    for t in 0..target.triangle_count() {
        let [a, bb, c] = target.corners(t);
        surface.push((a + bb + c) / 3.0);
        normals.push(target.triangle_normal(t).normalize_or_zero());
    }
    let grid = PointGrid::new(surface.clone(), 0.05 * b);
    let mut s = Similarity::IDENTITY;
    let (mut smallest, mut since_smallest) = (f64::INFINITY, 0);
    for _ in 0..ICP_ROUNDS {
        let pairs: Vec<(f64, DVec3, DVec3, DVec3)> = sample
            .iter()
            .filter_map(|p| {
                let m = s.apply(*p);
                grid.nearest_index(m)
                    .map(|i| (m.distance(surface[i]), m, surface[i], normals[i]))
            })
            .collect();
        if pairs.len() < 7 {
            break;
        }
        let sigma = ICP_SIGMA * b;
        let weight = |d: f64| 1.0 / (1.0 + (d / sigma).powi(2));
        let wsum: f64 = pairs.iter().map(|x| weight(x.0)).sum();
        let c = pairs.iter().map(|x| weight(x.0) * x.1).sum::<DVec3>() / wsum;
        // Unknowns: scale change, rotation vector, translation, about the centroid.
        let mut jtj = nalgebra::SMatrix::<f64, 7, 7>::zeros();
        let mut jtr = nalgebra::SVector::<f64, 7>::zeros();
        for &(dist, m, q, n) in &pairs {
            let w = weight(dist);
            let d = m - c;
            let dn = d.cross(n);
            let j = nalgebra::SVector::<f64, 7>::from([d.dot(n), dn.x, dn.y, dn.z, n.x, n.y, n.z]);
            jtj += w * j * j.transpose();
            jtr += w * j * (m - q).dot(n);
        }
        let Some(x) = jtj.cholesky().map(|ch| ch.solve(&(-jtr))) else {
            break;
        };
        let omega = DVec3::new(x[1], x[2], x[3]);
        let rotation = if omega.length() > 0.0 {
            DMat3::from_axis_angle(omega.normalize(), omega.length())
        } else {
            DMat3::IDENTITY
        };
        let scale = 1.0 + x[0];
        let inc = Similarity {
            rotation,
            scale,
            translation: c + DVec3::new(x[4], x[5], x[6]) - scale * (rotation * c),
        };
        let next = inc.after(&s);
        let moved = sample
            .iter()
            .map(|p| next.apply(*p).distance(s.apply(*p)))
            .fold(0.0, f64::max);
        s = next;
        if moved.is_nan() || moved < 1e-9 * b {
            break;
        }
        // Matches that flip back and forth between neighbouring samples make a cycle
        // of small steps (about 1e-4 breadths) instead of a fixed point: stop when the
        // step has not shrunk for a while.
        if moved < smallest {
            smallest = moved;
            since_smallest = 0;
        } else {
            since_smallest += 1;
            if since_smallest >= ICP_STALL {
                break;
            }
        }
    }
    s
}
