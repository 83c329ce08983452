//! Step 2: how good can the RBF morph be? Morphs a prototype with the *true* target
//! positions of its feature points (from ground truth) and scores the result, for each
//! RBF variant and ridge weight: the floor under any search for the feature points.
//!
//! `cargo run --release --example 02_rbf_oracle -- RIG.json TARGET.obj CORRESPONDENCE.csv`
//! (the ICT FaceKit files in ../shared/data/ict-facekit).

use std::path::PathBuf;

use facemorph::fit::{FitParams, PreparedPrototype, PreparedTarget};
use facemorph::mesh::{LoadOptions, load_obj};
use facemorph::rbf::RbfOptions;
use facemorph::rig::Prototype;
use glam::DVec3;

fn main() -> anyhow::Result<()> {
    let args: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    anyhow::ensure!(
        args.len() == 3,
        "usage: 02_rbf_oracle RIG.json TARGET.obj CORRESPONDENCE.csv"
    );
    let proto = Prototype::load(&args[0])?;
    let (target, _) = load_obj(&args[1], &LoadOptions::default())?;
    let mut truth = vec![DVec3::ZERO; proto.mesh.vertex_count()];
    for rec in csv::Reader::from_path(&args[2])?.records() {
        let r = rec?;
        let f = |i: usize| r[i].trim().parse::<f64>().unwrap();
        let [a, b, c] = target.corners(f(1) as usize);
        truth[f(0) as usize] = f(2) * a + f(3) * b + f(4) * c;
    }
    let params = FitParams::default();
    let prepared = PreparedPrototype::new(&proto, params.rbf)?;
    let tgt = PreparedTarget::new(&target, &params, &prepared.framed, &prepared.points)?;
    let to_frame = tgt.frame.to_frame;
    let back = to_frame.inverse();
    let face = proto.rig.region_mask("face").unwrap();
    let unchanged: Vec<DVec3> = prepared
        .framed
        .positions
        .iter()
        .map(|p| back.apply(*p))
        .collect();
    let s = facemorph::score::score(
        &unchanged,
        &truth,
        &face,
        proto.rig.landmarks68.as_deref(),
        &target,
    );
    println!(
        "prototype unchanged (framed): face mean {:.2} mm, all mean {:.2} mm",
        10.0 * s.face_mean,
        10.0 * s.all_mean
    );
    // How far each detected point is from where the prototype's point truly lies.
    for f in proto
        .rig
        .feature_points
        .iter()
        .filter(|f| f.detect.is_some())
    {
        let found = back.apply(tgt.points.point(f.detect.unwrap()));
        println!(
            "detected {:<14} off by {:.2} mm",
            f.name,
            10.0 * found.distance(truth[f.vertex as usize])
        );
    }
    for (name, o) in [
        (
            "positions",
            RbfOptions {
                lambda: 1e-6,
                affine: false,
                displacement: false,
            },
        ),
        (
            "positions λ=1e-3",
            RbfOptions {
                lambda: 1e-3,
                affine: false,
                displacement: false,
            },
        ),
        (
            "displacement",
            RbfOptions {
                lambda: 1e-6,
                affine: false,
                displacement: true,
            },
        ),
        (
            "affine",
            RbfOptions {
                lambda: 1e-6,
                affine: true,
                displacement: false,
            },
        ),
        (
            "affine+displacement",
            RbfOptions {
                lambda: 1e-6,
                affine: true,
                displacement: true,
            },
        ),
    ] {
        let p = PreparedPrototype::new(&proto, o)?;
        let y: Vec<DVec3> = proto
            .rig
            .feature_points
            .iter()
            .map(|f| to_frame.apply(truth[f.vertex as usize]))
            .collect();
        let m: Vec<DVec3> = p
            .operator
            .apply(&y)
            .iter()
            .map(|q| back.apply(*q))
            .collect();
        let s =
            facemorph::score::score(&m, &truth, &face, proto.rig.landmarks68.as_deref(), &target);
        println!(
            "oracle {name:<22} face mean {:.2} mm, p95 {:.2}; all mean {:.2} mm; landmarks {:.2} mm; surface {:.2} mm",
            10.0 * s.face_mean,
            10.0 * s.face_p95,
            10.0 * s.all_mean,
            10.0 * s.landmark_mean.unwrap_or(f64::NAN),
            10.0 * s.surface_mean
        );
    }
    Ok(())
}
