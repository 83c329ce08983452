//! What a fit computes once per prototype and once per target, before the GA.

use std::path::Path;
use std::sync::Arc;

use glam::DVec3;

use super::overlay::align_to_prototype;
use super::{FitError, FitParams};
use crate::dense::SurfaceMatcher;
use crate::detect::{HeadPoints, detect_head_points, detect_head_points_partial};
use crate::mesh::{HeadFrame, MeshTopology, SMOOTHING_ROUNDS, TriMesh, roughness, taubin_smoothed};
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
    /// The vertices of the rim between the lips (per vertex; empty when the prototype
    /// has no such rim): the dense stage lays it along the target's whole.
    pub lip_slit: Vec<bool>,
    /// The lip slit's vertices in loop order (empty where there is none).
    pub lip_loop: Vec<u32>,
    /// Each vertex's mirror image on the prototype, for a one-sided scan's missing side.
    pub mirror: super::MirrorMap,
}

impl PreparedPrototype {
    /// # Errors
    /// [`FitError::Mesh`] for an unusable mesh, [`FitError::Rbf`] for coincident
    /// feature points.
    pub fn new(prototype: &Prototype, rbf: RbfOptions) -> Result<PreparedPrototype, FitError> {
        let frame = HeadFrame::fit_turned(
            &prototype.mesh,
            prototype.rig.frame_turn,
            prototype.rig.frame,
            Path::new("prototype"),
        )?;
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
        let (lip_slit, lip_loop) = lip_slit(prototype, &framed)?;
        let mirror =
            super::MirrorMap::new(&framed, super::mirror::PARTNER_WITHIN * detected.breadth);
        Ok(PreparedPrototype {
            mirror,
            lip_slit,
            lip_loop,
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

/// The prototype's lip slit: the boundary loop whose centre lies nearest the middle of
/// the rig's mouth corners, within half their distance apart; per vertex (empty where
/// there is none, or the rig names no mouth corners), and its vertices in loop order.
fn lip_slit(prototype: &Prototype, framed: &TriMesh) -> Result<(Vec<bool>, Vec<u32>), FitError> {
    let Some([left, right]) = super::pose::mouth_corners(&prototype.rig, &framed.positions) else {
        return Ok((Vec::new(), Vec::new()));
    };
    let middle = 0.5 * (left + right);
    let topology = MeshTopology::build(framed, Path::new("prototype"))?;
    let centre = |l: &Vec<u32>| {
        l.iter()
            .map(|&v| framed.positions[v as usize])
            .sum::<DVec3>()
            / l.len().max(1) as f64
    };
    let slit = (topology.boundary_loops.iter())
        .map(|l| (l, centre(l).distance(middle)))
        .filter(|&(_, d)| d < 0.5 * left.distance(right))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    Ok(slit.map_or_else(
        || (Vec::new(), Vec::new()),
        |(l, _)| {
            let mut mask = vec![false; framed.positions.len()];
            for &v in l {
                mask[v as usize] = true;
            }
            (mask, l.clone())
        },
    ))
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
    /// Closest points on the framed target, for the dense stage.
    pub matcher: Arc<SurfaceMatcher>,
    /// The target's triangles faced into its surface, so `framed` has them reversed.
    pub inside_out: bool,
    /// How rough the target is for its shape ([`crate::mesh::roughness`]; `None`
    /// without an interior vertex), and whether the dense stage matches it smoothed.
    pub roughness: Option<f64>,
    pub smoothed: bool,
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
        let checked = target.check(Path::new("target"))?;
        // Normals facing in (an exporter's winding the other way round) would make the
        // dense stage reject every match whose normals disagree: a σ = 1 head fitted at
        // 6.6 mm inside out against 1.3 the right way out.
        let inside_out = target.faces_inward();
        let reversed;
        let target = if inside_out {
            reversed = target.flipped();
            &reversed
        } else {
            target
        };
        let mut frame = HeadFrame::fit_turned(
            target,
            params.target_turn,
            params.target_convention,
            Path::new("target"),
        )?;
        // Lay the target over the prototype (`overlay`): a robust similarity ICP of the
        // prototype's head band onto the target, settled on a smooth surface, says how
        // the target is turned, placed and sized. The frame then depends on the
        // target's surface alone, not on its bounding box, so a moved, turned or
        // rescaled copy of a target lands where the target itself lands (a
        // bounding-box frame put a 10° turned ICT copy 2% larger and 0.5 units off).
        // Lining up helps untilted heads too: a tilted copy first fitted better than
        // the original, because only the copy was turned.
        let overlay = align_to_prototype(&frame.to_frame_mesh(target), reference_mesh, reference);
        let r = overlay.rotation;
        let angle = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos();
        // A turn of more than 45° means the frame flags are wrong, not a tilt: the
        // detector then says what it does not find.
        let lined_up =
            angle < 45f64.to_radians() && overlay.scale.is_finite() && overlay.scale > 0.0;
        if lined_up {
            frame.to_frame = overlay.inverse().after(&frame.to_frame);
        }
        let framed = frame.to_frame_mesh(target);
        // A scan may cover part of the head: points it does not have come from the
        // prototype laid over it (the report names them).
        let points = detect_head_points_partial(&framed, reference, lined_up)?;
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
        // A speckled scan is matched smoothed (`SmoothTarget`); the GA's error and the
        // detector see it as it is, since they sample it across many triangles.
        // The adjacency depends on the triangles alone: the checked one serves unless
        // the triangles were turned round.
        let topology = if inside_out {
            MeshTopology::build(&framed, Path::new("target"))?
        } else {
            checked
        };
        let roughness = roughness(&framed, &topology);
        let smoothed = params.dense_params.smooth_target.applies(roughness);
        let matcher = if smoothed {
            let smooth = taubin_smoothed(&framed, &topology, SMOOTHING_ROUNDS);
            SurfaceMatcher::with_topology(&smooth, &topology)?
        } else {
            SurfaceMatcher::with_topology(&framed, &topology)?
        };
        Ok(PreparedTarget {
            inside_out,
            roughness,
            smoothed,
            matcher: Arc::new(matcher),
            frame,
            framed,
            points,
            setup: Arc::new(setup),
            range,
        })
    }
}

/// The built-in prototype prepared with the default RBF options, for the fit's tests.
#[cfg(test)]
pub(crate) fn builtin_prepared() -> PreparedPrototype {
    PreparedPrototype::new(
        &crate::rig::prototype::builtin_prototype(),
        RbfOptions::default(),
    )
    .unwrap()
}
