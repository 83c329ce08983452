//! What a fit computes once per prototype and once per target, before the GA.

use std::path::Path;
use std::sync::Arc;

use glam::DVec3;

use super::{FitError, FitParams};
use crate::detect::{HeadPoints, detect_head_points};
use crate::mesh::{HeadFrame, TriMesh};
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
    /// # Errors
    /// [`FitError::Mesh`] for an unusable mesh, [`FitError::Detect`] when it does not
    /// look like a head in the stated frame.
    pub fn new(target: &TriMesh, params: &FitParams) -> Result<PreparedTarget, FitError> {
        target.check(Path::new("target"))?;
        let frame = HeadFrame::fit(target, params.target_convention, Path::new("target"))?;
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
