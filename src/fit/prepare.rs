//! What a fit computes once per prototype and once per target, before the GA.

use std::path::Path;
use std::sync::Arc;

use glam::DVec3;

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
        target.check(Path::new("target"))?;
        let mut frame = HeadFrame::fit(target, params.target_convention, Path::new("target"))?;
        let mut framed = frame.to_frame_mesh(target);
        // Line the target up with the prototype: a trimmed similarity ICP of the
        // prototype's head band onto the target says how the target is turned.
        for _ in 0..4 {
            let turn = align_to_prototype(&framed, reference_mesh, reference);
            let angle =
                ((turn.rotation.x_axis.x + turn.rotation.y_axis.y + turn.rotation.z_axis.z - 1.0)
                    / 2.0)
                    .clamp(-1.0, 1.0)
                    .acos();
            // Go on until it settles (each round recovers part of a large turn); a turn
            // of more than 45° means the frame flags are wrong, not a tilt. Lining up
            // helps untilted heads too: on the ICT targets a 10° tilted copy first fitted
            // better than the original, because only the copy was turned.
            if angle < 0.2f64.to_radians() || angle > 45f64.to_radians() {
                break;
            }
            let c = framed.bbox().center();
            let undo = Similarity {
                rotation: turn.rotation.transpose(),
                scale: 1.0,
                translation: c - turn.rotation.transpose() * c,
            };
            frame.to_frame = undo.after(&frame.to_frame);
            framed = frame.to_frame_mesh(target);
        }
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

/// The similarity taking the prototype's head band (between its chin and top) onto the
/// target, by trimmed ICP from the identity: up to 60 rounds, each matching 800
/// prototype vertices to their nearest target surface samples and dropping the worst
/// fifth, until no point moves by more than 1e-5 breadths.
fn align_to_prototype(target: &TriMesh, proto: &TriMesh, points: &HeadPoints) -> Similarity {
    let b = points.breadth;
    let band: Vec<DVec3> = proto
        .positions
        .iter()
        .copied()
        .filter(|p| p.y > points.chin.y - 0.05 * b && p.y < points.top_of_head.y - 0.05 * b)
        .collect();
    let step = (band.len() / 800).max(1);
    let sample: Vec<DVec3> = band.into_iter().step_by(step).collect();
    // The target's surface as its vertices and triangle centroids.
    let mut surface = target.positions.clone();
    surface.extend((0..target.triangle_count()).map(|t| {
        let [a, bb, c] = target.corners(t);
        (a + bb + c) / 3.0
    }));
    let grid = PointGrid::new(surface, 0.05 * b);
    let mut s = Similarity::IDENTITY;
    for _ in 0..60 {
        let mut pairs: Vec<(f64, DVec3, DVec3)> = sample
            .iter()
            .filter_map(|p| {
                let m = s.apply(*p);
                grid.nearest(m).map(|q| (m.distance(q), *p, q))
            })
            .collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        pairs.truncate(pairs.len() * 4 / 5);
        let from: Vec<DVec3> = pairs.iter().map(|x| x.1).collect();
        let to: Vec<DVec3> = pairs.iter().map(|x| x.2).collect();
        let Some(next) = Similarity::fit_pairs(&from, &to) else {
            break;
        };
        let moved = sample
            .iter()
            .map(|p| next.apply(*p).distance(s.apply(*p)))
            .fold(0.0, f64::max);
        s = next;
        if moved < 1e-5 * b {
            break;
        }
    }
    s
}
