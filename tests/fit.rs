//! The fitter end to end on synthetic targets with known ground truth: it beats its
//! own starting point, is reproducible from its seed, survives a change of frame and
//! units, and writes its outputs.

use facemorph::eval::Backend;
use facemorph::fit::{FitParams, FitResult, Start, fit, write_outputs};
use facemorph::ga::Projection;
use facemorph::mesh::{Axis, AxisConvention, Similarity};
use facemorph::rig::Prototype;
use facemorph::score::score;
use glam::DVec3;

use crate::support::warped_case as case;
use crate::support::{quick, searching};

fn face_mask(p: &Prototype) -> Vec<bool> {
    p.rig.region_mask("face").unwrap()
}

fn run(params: &FitParams) -> FitResult {
    let (p, t) = case();
    fit(p, &t.mesh, params, &Backend::Cpu, &mut |_| {}).unwrap()
}

#[test]
fn the_ga_beats_its_starting_point_and_the_unchanged_prototype() {
    let (p, t) = case();
    let r = run(&searching(7));
    let face = face_mask(p);
    let lm = p.rig.landmarks68.as_deref();
    let s = |m: &[DVec3]| score(m, &t.ground_truth, &face, lm, &t.mesh);
    // The GA's own result is its RBF morph (the dense stage after it is tested in
    // tests/dense.rs).
    let (ga, init, unchanged) = (s(&r.ga_morph), s(&r.initial_morph), s(&r.placed_prototype));
    eprintln!(
        "face mean: GA {:.3} cm, detected-only RBF {:.3}, unchanged {:.3}",
        ga.face_mean, init.face_mean, unchanged.face_mean
    );
    assert!(
        r.ga.best_error < 0.85 * r.ga.initial_error,
        "E {} -> {}",
        r.ga.initial_error,
        r.ga.best_error
    );
    // The paper's E alone falls further than the objective (which adds the anchor).
    assert!(
        r.error_e.1 < 0.7 * r.error_e.0,
        "E {} -> {}",
        r.error_e.0,
        r.error_e.1
    );
    // On this warped copy of the prototype the face mean of this small budget ties the
    // detected-only RBF (README: both about 2.8 mm); the landmarks and the whole head
    // are where the search shows, and the face beats the prototype laid over the
    // target.
    let (lg, li) = (ga.landmark_mean.unwrap(), init.landmark_mean.unwrap());
    assert!(
        lg < 0.95 * li && ga.all_mean < init.all_mean,
        "GA landmarks {lg} / all {} vs initial {li} / {}",
        ga.all_mean,
        init.all_mean
    );
    assert!(
        ga.face_mean < 0.9 * unchanged.face_mean,
        "GA {} vs unchanged {}",
        ga.face_mean,
        unchanged.face_mean
    );
    // E never gets worse from one generation to the next (elitism), nor in the polish,
    // which ran its rounds (quick() asks for 5) and is what the fit answers.
    assert!(r.ga.history.windows(2).all(|w| w[1].best <= w[0].best));
    assert!(r.polish.best_error <= r.ga.best_error);
    assert!(r.polish.rounds >= 1 && r.polish.evaluations > 0);
    let mut no_polish = searching(7);
    no_polish.polish = 0;
    let plain = run(&no_polish);
    assert_eq!(plain.ga.best_error.to_bits(), r.ga.best_error.to_bits());
    assert_eq!(plain.polish.evaluations, 0);
    // The mutation rate stays in the paper's range.
    assert!(
        r.ga.history
            .iter()
            .all(|g| (0.3..=0.5).contains(&g.mutation_rate))
    );
}

#[test]
fn the_same_seed_gives_the_same_fit_and_another_seed_another() {
    let a = run(&quick(11));
    let b = run(&quick(11));
    assert_eq!(a.ga.best_error.to_bits(), b.ga.best_error.to_bits());
    assert_eq!(a.morphed.positions, b.morphed.positions);
    assert_eq!(a.feature_points, b.feature_points);
    // Another seed: another search (from the overlay, where the GA moves every point).
    let a = run(&searching(11));
    let c = run(&searching(12));
    assert_ne!(a.ga.best_error.to_bits(), c.ga.best_error.to_bits());
}

#[test]
fn from_the_dense_stages_points_the_ga_ends_nearer_the_truth_than_searching_and_never_above_its_start()
 {
    let (p, t) = case();
    let dense = run(&quick(13));
    let searched = run(&searching(13));
    assert_eq!(
        dense.start,
        Start::Dense,
        "auto starts from the dense stage"
    );
    assert_eq!(searched.start, Start::Detected);
    // The feature points at vertices (not the detected six, which are centred where
    // the detectors find them) against where those vertices belong.
    let error = |r: &FitResult| -> f64 {
        let at_vertices: Vec<f64> = (p.rig.feature_points.iter().zip(&r.feature_points))
            .filter(|(f, _)| f.detect.is_none())
            .map(|(f, y)| y.distance(t.ground_truth[f.vertex as usize]))
            .collect();
        at_vertices.iter().sum::<f64>() / at_vertices.len() as f64
    };
    let (from_dense, from_searched) = (error(&dense), error(&searched));
    eprintln!(
        "feature points: {from_dense:.3} cm from the dense start, {from_searched:.3} from the detected pairs"
    );
    assert!(
        from_dense < 0.7 * from_searched,
        "{from_dense} vs {from_searched}"
    );
    // The objective is E plus the anchor (0 at the start), and the answer is never
    // worse than the start by it, so E cannot end above the start's.
    assert!(
        dense.error_e.1 <= dense.error_e.0 * (1.0 + 1e-12),
        "E {} -> {}",
        dense.error_e.0,
        dense.error_e.1
    );
    assert!(dense.polish.best_error <= dense.ga.initial_error);
    // The dense stage is the same whichever start the GA takes.
    assert_eq!(dense.morphed.positions, searched.morphed.positions);
    // `--start dense` needs the dense stage first.
    let mut bad = quick(13);
    bad.start = Start::Dense;
    bad.dense = facemorph::fit::Dense::None;
    let err = bad.check().unwrap_err().to_string();
    assert!(err.contains("--start"), "{err}");
}

#[test]
fn a_z_up_millimetre_target_fits_alike_and_comes_back_in_its_own_units() {
    let (p, t) = case();
    let plain = run(&settled(5));
    let conv = AxisConvention::new(Axis::PosZ, Axis::NegY).unwrap();
    let place = Similarity {
        rotation: conv.rotation().transpose() * glam::DMat3::from_rotation_y(0.0),
        scale: 10.0,
        translation: DVec3::new(300.0, -120.0, 900.0),
    };
    let moved = t.mesh.transformed(&place);
    let params = FitParams {
        target_convention: conv,
        ..settled(5)
    };
    let r = fit(p, &moved, &params, &Backend::Cpu, &mut |_| {}).unwrap();
    let face = face_mask(p);
    let truth_moved: Vec<DVec3> = t.ground_truth.iter().map(|q| place.apply(*q)).collect();
    let s_plain = score(
        &plain.morphed.positions,
        &t.ground_truth,
        &face,
        None,
        &t.mesh,
    );
    let s_moved = score(&r.morphed.positions, &truth_moved, &face, None, &moved);
    // The frame takes the convention, the units and the place out, and the overlay
    // settles to the same pose: the same fit, to the dense stage's stop rather than to
    // rounding (a step ends once 99% of the vertices move by under its tolerance, so
    // starts a rounding apart end up to about that apart; at the default 2e-4 breadths
    // the fits with the shape prior ended 4e-3 units apart on a head 25
    // tall, so these fits run to 2e-6).
    let apart = (plain.morphed.positions.iter().zip(&r.morphed.positions))
        .map(|(a, b)| place.apply(*a).distance(*b) / 10.0)
        .fold(0.0, f64::max);
    assert!(apart < 2e-3, "the fits are {apart} units apart");
    // With the default stop and acceleration, as a user fits: alike to under half a
    // millimetre at any vertex and 0.1 on average (the head is 25 units tall). When
    // written, 0.044 and 0.0071 units; the plain iteration at the same stop 0.011 and
    // 0.0015 (an accelerated step's resting place follows the rounding further).
    let default_plain = run(&quick(5));
    let default_moved = fit(
        p,
        &moved,
        &FitParams {
            target_convention: conv,
            ..quick(5)
        },
        &Backend::Cpu,
        &mut |_| {},
    )
    .unwrap();
    let gaps: Vec<f64> = (default_plain.morphed.positions.iter())
        .zip(&default_moved.morphed.positions)
        .map(|(a, b)| place.apply(*a).distance(*b) / 10.0)
        .collect();
    let (most, mean) = (
        gaps.iter().copied().fold(0.0, f64::max),
        gaps.iter().sum::<f64>() / gaps.len() as f64,
    );
    eprintln!(
        "settled fits {apart:.2e} units apart; the default's {most:.2e}, {mean:.2e} on average"
    );
    assert!(
        most < 0.05 && mean < 0.01,
        "the default fits are {most} units apart ({mean} on average)"
    );
    let ratio = (s_moved.face_mean / 10.0) / s_plain.face_mean;
    assert!(
        (ratio - 1.0).abs() < 5e-3,
        "face error {} mm vs {} mm (ratio {ratio})",
        s_moved.face_mean,
        10.0 * s_plain.face_mean
    );
}

#[test]
fn both_projection_modes_and_no_projection_run_and_improve() {
    for projection in [Projection::Replace, Projection::Evaluate, Projection::None] {
        let mut params = searching(3);
        params.ga.projection = projection;
        params.ga.generations = 15;
        let r = run(&params);
        assert!(
            r.ga.best_error < r.ga.initial_error,
            "{projection:?}: E {} -> {}",
            r.ga.initial_error,
            r.ga.best_error
        );
    }
}

#[test]
fn outputs_are_written_and_the_rig_loads_with_the_morphed_face() {
    let (_, t) = case();
    let mut params = quick(2);
    params.ga.generations = 5;
    let r = run(&params);
    let dir = tempfile::tempdir().unwrap();
    let report = facemorph::fit::FitReport::new(&r, &params, "built-in", "synthetic");
    write_outputs(dir.path(), &r, &report, None).unwrap();
    for f in [
        "morphed.obj",
        "feature_points.json",
        "rig.json",
        "report.json",
        "convergence.csv",
        "initial_morph.obj",
        "ga_morph.obj",
        "placed_prototype.obj",
        "similarity_prototype.obj",
    ] {
        assert!(dir.path().join(f).exists(), "{f} missing");
    }
    let rig = Prototype::load(&dir.path().join("rig.json")).unwrap();
    assert_eq!(rig.mesh.positions.len(), r.morphed.positions.len());
    let csv = std::fs::read_to_string(dir.path().join("convergence.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + r.ga.history.len());
    let fp: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("feature_points.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(fp.as_object().unwrap().len(), rig.rig.feature_points.len());
    // The jaw pivot was carried into the target: between the ears, behind the face.
    let jaw = rig.rig.tags.iter().find(|t| t.name == "jaw").unwrap();
    let o = DVec3::from_array(jaw.pivot.origin);
    let b = t.mesh.bbox();
    assert!(
        o.x.abs() < 0.5 && o.y > b.min.y && o.y < b.max.y && o.z < 9.0,
        "jaw pivot at {o}"
    );
}

#[test]
fn a_target_tilted_by_ten_degrees_lands_where_the_plain_one_does_and_fits_alike() {
    let (p, t) = case();
    let plain = run(&settled(4));
    let tilt = Similarity {
        rotation: glam::DMat3::from_axis_angle(
            DVec3::new(1.0, 1.0, 0.3).normalize(),
            10f64.to_radians(),
        ),
        scale: 1.0,
        translation: DVec3::ZERO,
    };
    let tilted = t.mesh.transformed(&tilt);
    let r = fit(p, &tilted, &settled(4), &Backend::Cpu, &mut |_| {}).unwrap();
    // The frame undid the tilt: the tilted copy lands where the plain target lands,
    // turned, placed and sized alike, to rounding (the overlay settles on a smooth
    // surface to 1e-11 breadths).
    let copy = r.target_frame.to_frame.after(&tilt);
    let own = plain.target_frame.to_frame;
    // The angle of the rotation between the two, from |M − I| (an acos of the trace
    // cannot resolve angles under about 1e-6°).
    let m = copy.rotation * own.rotation.transpose() - glam::DMat3::IDENTITY;
    let residual =
        ((m.x_axis.length_squared() + m.y_axis.length_squared() + m.z_axis.length_squared()) / 2.0)
            .sqrt()
            .to_degrees();
    assert!(
        residual < 1e-6,
        "the tilt was undone to within {residual:.3e}°"
    );
    assert!(
        (copy.scale / own.scale - 1.0).abs() < 1e-9,
        "scale {} vs {}",
        copy.scale,
        own.scale
    );
    let p0 = t.mesh.positions[0];
    assert!(
        copy.apply(p0).distance(own.apply(p0)) < 1e-7,
        "a vertex lands {} frame units apart",
        copy.apply(p0).distance(own.apply(p0))
    );
    let face = face_mask(p);
    let truth: Vec<DVec3> = t.ground_truth.iter().map(|q| tilt.apply(*q)).collect();
    let a = score(
        &plain.morphed.positions,
        &t.ground_truth,
        &face,
        None,
        &t.mesh,
    )
    .face_mean;
    let b = score(&r.morphed.positions, &truth, &face, None, &tilted).face_mean;
    // So the GA sees the same problem and ends alike: a pose 0.01° off, as before the
    // settling, was enough for its tournaments to part and end 5% apart. With the lip
    // slit laid along the target's rim (session 13) the dense stage's settling parts at
    // rounding level from its fourth step (22 against 19 iterations) and the two end
    // 0.2% apart (0.0015 mm), so the bar is 0.5%.
    assert!((b / a - 1.0).abs() < 5e-3, "tilted {b} vs plain {a}");
}

#[test]
fn the_auto_start_is_the_lower_e_of_the_two_and_the_result_says_which() {
    // Without the dense stage first (here: without the dense stage), auto takes the
    // lower-E of the overlay and the detected pairs.
    let mut params = quick(1);
    params.dense = facemorph::fit::Dense::None;
    let auto = run(&params);
    assert_ne!(auto.start, Start::Auto);
    let other = if auto.start == Start::Overlay {
        Start::Detected
    } else {
        Start::Overlay
    };
    params.start = auto.start;
    let same = run(&params);
    assert_eq!(same.start, auto.start);
    assert_eq!(same.initial_points_frame, auto.initial_points_frame);
    params.start = other;
    let not_taken = run(&params);
    assert_eq!(not_taken.start, other);
    assert_ne!(not_taken.initial_points_frame, auto.initial_points_frame);
    assert!(
        auto.error_e.0 <= not_taken.error_e.0,
        "auto took E {} over {}",
        auto.error_e.0,
        not_taken.error_e.0
    );
}

/// [`quick`] with the dense stage run to a stop 100 times tighter than the default, for
/// tests that compare two fits of one surface placed two ways, and without Anderson
/// acceleration: its least-squares combinations carry a rounding apart further (the
/// z-up test's fits end 0.013 units apart with it, at this stop), so these test the
/// iteration itself; the z-up test also compares the default's two fits.
fn settled(seed: u64) -> facemorph::fit::FitParams {
    let q = quick(seed);
    facemorph::fit::FitParams {
        dense_params: facemorph::dense::DenseParams {
            tolerance: 2e-6,
            iterations: 200,
            anderson: 0,
            ..q.dense_params
        },
        ..q
    }
}
