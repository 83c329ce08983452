//! The dense stage (optimal-step NICP after the GA) on the built-in head and synthetic
//! targets with known ground truth: it beats the GA's RBF morph and the overlaid
//! prototype on a warped, remeshed target and on the same target with holes, a
//! front-half target leaves the uncovered back following the prototype's shape
//! smoothly, a face-only target is laid at its size, a widened mouth's rim is followed out to its corners, a part of the target
//! out of reach makes the stage run again pulled by it, a speckled target is matched
//! smoothed and fits closer for it, an ear moved away from where the overlay leaves it
//! is found and followed, a part of the target far off does not drag the stiff steps,
//! an open mouth is registered from the prototype with its jaw open, the prototype's
//! rims match the surface where a scan filled the target's, and the rig follows the
//! final mesh.

use facemorph::dense::{DenseParams, SurfaceMatcher, register_nicp};
use facemorph::eval::Backend;
use facemorph::fit::{Dense, FitResult, fit};
use facemorph::mesh::TriMesh;
use facemorph::score::{distance_to_mesh, score};
use glam::DVec3;

use crate::support::warped_case as case;
use crate::support::{compact, grid, searching};

/// `mesh` without the triangles that touch any vertex within `radius` of one of
/// `centres` (holes in a scan), unreferenced vertices dropped.
fn with_holes(mesh: &TriMesh, centres: &[DVec3], radius: f64) -> TriMesh {
    let gone: Vec<bool> = (mesh.positions.iter())
        .map(|p| centres.iter().any(|c| c.distance(*p) < radius))
        .collect();
    let kept: Vec<[u32; 3]> = (mesh.triangles.iter())
        .filter(|t| !t.iter().any(|&v| gone[v as usize]))
        .copied()
        .collect();
    compact(mesh, kept)
}

/// The triangles of `mesh` wholly within the front `share` of its box's depth, and the
/// cut's z: a front-half scan at a half, a face-only one (no top, sides or back of the
/// head) at a quarter.
fn front_part(mesh: &TriMesh, share: f64) -> (TriMesh, f64) {
    let b = mesh.bbox();
    let cut = b.max.z - share * (b.max.z - b.min.z);
    let kept: Vec<[u32; 3]> = (mesh.triangles.iter())
        .filter(|tri| tri.iter().all(|&v| mesh.positions[v as usize].z > cut))
        .copied()
        .collect();
    (compact(mesh, kept), cut)
}

/// A fit whose GA searches from the overlay, so that its morph is the paper's result
/// (the dense stage does not depend on where the GA starts).
fn fit_case(target: &TriMesh, seed: u64) -> FitResult {
    let (p, _) = case();
    fit(p, target, &searching(seed), &Backend::Cpu, &mut |_| {}).unwrap()
}

#[test]
fn the_dense_stage_beats_the_ga_morph_and_the_overlay_on_a_warped_remeshed_target() {
    let (p, t) = case();
    let r = fit_case(&t.mesh, 8);
    assert!(
        !r.dense_steps.is_empty(),
        "the dense stage is on by default"
    );
    assert!(
        r.jaw.is_none(),
        "a closed mouth opened the jaw: {:?}",
        r.jaw
    );
    let face = p.rig.region_mask("face").unwrap();
    let lm = p.rig.landmarks68.as_deref();
    let s = |m: &[DVec3]| score(m, &t.ground_truth, &face, lm, &t.mesh);
    let (dense, ga, overlay) = (
        s(&r.morphed.positions),
        s(&r.ga_morph),
        s(&r.placed_prototype),
    );
    eprintln!(
        "face mean: dense {:.3} cm, GA morph {:.3}, overlay {:.3}; whole {:.3} / {:.3} / {:.3}; surface {:.3}",
        dense.face_mean,
        ga.face_mean,
        overlay.face_mean,
        dense.all_mean,
        ga.all_mean,
        overlay.all_mean,
        dense.surface_mean
    );
    assert!(
        dense.face_mean < 0.7 * ga.face_mean && dense.face_mean < 0.7 * overlay.face_mean,
        "face: dense {} vs GA {} and overlay {}",
        dense.face_mean,
        ga.face_mean,
        overlay.face_mean
    );
    assert!(dense.all_mean < ga.all_mean && dense.all_p95 < ga.all_p95);
    // On the surface: well under a millimetre from the target on average.
    assert!(
        dense.surface_mean < 0.05,
        "surface {} cm",
        dense.surface_mean
    );
    // `none` is the paper's result: the GA's morph, bit for bit.
    let mut paper = searching(8);
    paper.dense = Dense::None;
    let plain = fit(p, &t.mesh, &paper, &Backend::Cpu, &mut |_| {}).unwrap();
    assert!(plain.dense_steps.is_empty());
    assert_eq!(plain.morphed.positions, r.ga_morph);
}

#[test]
fn holes_in_the_target_are_not_matched_and_the_fit_stays_close() {
    let (p, t) = case();
    // Twelve holes of 6 mm radius spread over the face and the skull.
    let centres: Vec<DVec3> = (0..12)
        .map(|k| t.mesh.positions[(k * 997 + 131) % t.mesh.positions.len()])
        .collect();
    let holed = with_holes(&t.mesh, &centres, 0.6);
    assert!(holed.triangle_count() < t.mesh.triangle_count() - 50);
    let whole = fit_case(&t.mesh, 9);
    let r = fit_case(&holed, 9);
    let face = p.rig.region_mask("face").unwrap();
    let s = |m: &[DVec3], mesh: &TriMesh| score(m, &t.ground_truth, &face, None, mesh);
    let (a, b) = (
        s(&whole.morphed.positions, &t.mesh),
        s(&r.morphed.positions, &holed),
    );
    let ga = s(&r.ga_morph, &holed);
    eprintln!(
        "face: whole target {:.3} cm, holed {:.3}, the holed fit's GA morph {:.3}",
        a.face_mean, b.face_mean, ga.face_mean
    );
    assert!(b.face_mean < 0.7 * ga.face_mean);
    assert!(
        b.face_mean < 1.3 * a.face_mean,
        "holed {} vs whole {}",
        b.face_mean,
        a.face_mean
    );
    // No vertex was dragged into a hole's rim: every vertex near a hole's centre stays
    // near where it belongs (within 3 mm), not pulled to the rim 6 mm away.
    for c in &centres {
        for (i, g) in t.ground_truth.iter().enumerate() {
            if g.distance(*c) < 0.3 {
                let e = r.morphed.positions[i].distance(*g);
                assert!(e < 0.3, "vertex {i} near a hole is {e} cm off");
            }
        }
    }
}

#[test]
fn on_a_front_half_target_the_back_follows_the_prototype_smoothly() {
    let (p, t) = case();
    let (front, mid) = front_part(&t.mesh, 0.5);
    let breadth = p.mesh.bbox().size().x;
    // True landmarks on the covered part, so the test is about the dense stage alone.
    let landmarks: Vec<(usize, DVec3)> = (p.rig.feature_points.iter())
        .map(|f| f.vertex as usize)
        .filter(|&v| t.ground_truth[v].z > mid)
        .map(|v| (v, t.ground_truth[v]))
        .collect();
    let matcher = SurfaceMatcher::new(&front).unwrap();
    let r = register_nicp(
        &p.mesh,
        &[],
        &matcher,
        &landmarks,
        &[],
        breadth,
        &DenseParams::default(),
    )
    .unwrap();
    let err = |i: usize| r.positions[i].distance(t.ground_truth[i]);
    let start = |i: usize| p.mesh.positions[i].distance(t.ground_truth[i]);
    let covered: Vec<usize> = (0..p.mesh.positions.len())
        .filter(|&i| t.ground_truth[i].z > mid + 0.1 * breadth)
        .collect();
    let mean = |f: &dyn Fn(usize) -> f64| {
        covered.iter().map(|&i| f(i)).sum::<f64>() / covered.len() as f64
    };
    eprintln!(
        "covered part: {:.3} cm from {:.3}",
        mean(&err),
        mean(&start)
    );
    assert!(mean(&err) < 0.3 * mean(&start) && mean(&err) < 0.2);
    // Where nothing is matched the stiffness carries the vertices: neighbouring
    // displacements differ little, and nothing is flung away.
    let d: Vec<DVec3> = (r.positions.iter().zip(&p.mesh.positions))
        .map(|(a, b)| *a - *b)
        .collect();
    let mut worst: f64 = 0.0;
    for tri in &p.mesh.triangles {
        for k in 0..3 {
            let (a, b) = (tri[k] as usize, tri[(k + 1) % 3] as usize);
            worst =
                worst.max(d[a].distance(d[b]) / p.mesh.positions[a].distance(p.mesh.positions[b]));
        }
    }
    assert!(worst < 1.5, "an edge stretched by {worst}");
    let far = d.iter().map(|v| v.length()).fold(0.0, f64::max);
    assert!(far < 0.2 * breadth, "a vertex moved {far} cm");
}

/// A head (`mesh`, rigged by `rig`) with its mouth widened as in a smile: within a
/// mouth's width of the mouth, x is stretched away from the mouth's middle by up to
/// 30%, fading as a Gaussian. Returns the target and each vertex's true place (the
/// same vertices).
fn smiling(mesh: &TriMesh, rig: &facemorph::rig::Rig) -> (TriMesh, Vec<DVec3>) {
    let corner = |name: &str| mesh.positions[rig.feature_point(name).unwrap().vertex as usize];
    let (l, r) = (corner("left_mouth_corner"), corner("right_mouth_corner"));
    let (middle, half) = (0.5 * (l + r), 0.5 * l.distance(r));
    let truth: Vec<DVec3> = (mesh.positions.iter())
        .map(|&q| {
            let w = (-(q - middle).length_squared() / (2.0 * half * half)).exp();
            q + DVec3::X * (0.3 * w * (q.x - middle.x))
        })
        .collect();
    (TriMesh::new(truth.clone(), mesh.triangles.clone()), truth)
}

#[test]
fn a_widened_mouths_rim_is_followed_out_to_its_corners() {
    let p = facemorph::rig::prototype::builtin_prototype();
    let prepared =
        facemorph::fit::PreparedPrototype::new(&p, facemorph::rbf::RbfOptions::default()).unwrap();
    // In the head frame, where the dense stage works.
    let template = &prepared.framed;
    let slit: Vec<usize> = (0..template.positions.len())
        .filter(|&v| prepared.lip_slit.get(v) == Some(&true))
        .collect();
    assert!(
        slit.len() >= 8,
        "the built-in head's lip slit has {} vertices",
        slit.len()
    );
    let (target, truth) = smiling(template, &p.rig);
    let matcher = SurfaceMatcher::new(&target).unwrap();
    let breadth = template.bbox().size().x;
    let fit = |rim_corners: bool| {
        let params = DenseParams {
            rim_corners,
            ..DenseParams::default()
        };
        register_nicp(
            template,
            &prepared.lip_slit,
            &matcher,
            &[],
            &[],
            breadth,
            &params,
        )
        .unwrap()
    };
    let error = |r: &facemorph::dense::DenseResult, vs: &[usize]| {
        vs.iter()
            .map(|&v| r.positions[v].distance(truth[v]))
            .sum::<f64>()
            / vs.len() as f64
    };
    let (laid, nearest) = (fit(true), fit(false));
    // The slit's two ends: its vertices farthest left and right.
    let by_x = |a: &&usize, b: &&usize| {
        template.positions[**a]
            .x
            .total_cmp(&template.positions[**b].x)
    };
    let ends = [
        *slit.iter().min_by(by_x).unwrap(),
        *slit.iter().max_by(by_x).unwrap(),
    ];
    let start: f64 = ends
        .iter()
        .map(|&v| template.positions[v].distance(truth[v]))
        .sum::<f64>()
        / 2.0;
    eprintln!(
        "lip slit: {:.3} cm laid, {:.3} nearest; its ends {:.3} laid, {:.3} nearest, from {:.3}",
        error(&laid, &slit),
        error(&nearest, &slit),
        error(&laid, &ends),
        error(&nearest, &ends),
        start
    );
    assert!(start > 0.2, "the warp moved the corners only {start} cm");
    // Laid by its corners, the rim reaches them; matched to the nearest rim point it
    // stays short of them (the fault this guards against).
    assert!(error(&laid, &ends) < 0.25 * start);
    assert!(error(&laid, &ends) < 0.5 * error(&nearest, &ends));
    assert!(error(&laid, &slit) < error(&nearest, &slit));
}

#[test]
fn the_rig_follows_the_final_mesh() {
    let (p, t) = case();
    let r = fit_case(&t.mesh, 10);
    let morphed = &r.morphed;
    // Each linear muscle's insertion lies on the skin in the prototype; on the fit it
    // lies as near the morphed skin (the dense stage's mesh, not the RBF morph).
    for (m0, m1) in p.rig.muscles.iter().zip(&r.rig.muscles) {
        if let (
            facemorph::rig::Muscle::Linear { insertion: a, .. },
            facemorph::rig::Muscle::Linear { insertion: b, .. },
        ) = (m0, m1)
        {
            let d0 = distance_to_mesh(DVec3::from_array(*a), &p.mesh);
            let d1 = distance_to_mesh(DVec3::from_array(*b), morphed);
            assert!(
                d1 < d0 + 0.1,
                "insertion {d0} cm from the prototype's skin, {d1} from the fit's"
            );
        }
    }
    // Every expression poses the fitted face: finite, and moving it.
    for e in &r.rig.expressions {
        let posed =
            facemorph::muscle::deform(&morphed.positions, &r.rig, &e.contractions, 1.0).unwrap();
        assert!(posed.iter().all(|q| q.is_finite()));
        let moved = posed
            .iter()
            .zip(&morphed.positions)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        assert!(moved > 0.1, "{}: the face moves at most {moved} cm", e.name);
    }
}

#[test]
fn a_front_half_target_fits_and_the_report_names_what_it_lacks() {
    let (p, t) = case();
    let (front, _) = front_part(&t.mesh, 0.5);
    let r = fit_case(&front, 6);
    let whole = fit_case(&t.mesh, 6);
    assert!(
        r.target_points.missing[5],
        "the back of the head is missing"
    );
    let report = facemorph::fit::FitReport::new(&r, &searching(6), "built-in", "front half");
    assert_eq!(report.not_found, vec!["back_of_head".to_string()]);
    // The front half is cut through the ears: their patches find nothing to hold to.
    assert!(
        report.ears.len() == 2 && report.ears.iter().all(|e| !e.used),
        "{:?}",
        report.ears
    );
    let face = p.rig.region_mask("face").unwrap();
    let (a, c) = (
        score(
            &whole.morphed.positions,
            &t.ground_truth,
            &face,
            None,
            &t.mesh,
        )
        .face_mean,
        score(&r.morphed.positions, &t.ground_truth, &face, None, &front).face_mean,
    );
    let overlay = score(&r.placed_prototype, &t.ground_truth, &face, None, &front).face_mean;
    eprintln!("face: front half {c:.3} cm, whole target {a:.3}, front half overlay {overlay:.3}");
    // Measured: 1.07 mm on the front half, 0.67 on the whole target, 3.79 overlaid.
    assert!(
        c < 0.35 * overlay && c < 2.0 * a,
        "front half {c} vs whole {a}, overlay {overlay}"
    );
}

#[test]
fn a_face_only_target_is_laid_at_its_size_and_fits() {
    // The frame sizes a mesh by its height, so a face cut to a quarter of the head's
    // depth (about 60% of its height) comes in too large; the overlay must find its size.
    let (p, t) = case();
    let (face_scan, _) = front_part(&t.mesh, 0.25);
    let r = fit_case(&face_scan, 6);
    let whole = fit_case(&t.mesh, 6);
    let face = p.rig.region_mask("face").unwrap();
    let s = |m: &[DVec3], on: &TriMesh| score(m, &t.ground_truth, &face, None, on).face_mean;
    let (c, a) = (
        s(&r.morphed.positions, &face_scan),
        s(&whole.morphed.positions, &t.mesh),
    );
    let overlay = s(&r.placed_prototype, &face_scan);
    let size = r.target_frame.to_frame.scale / whole.target_frame.to_frame.scale;
    eprintln!(
        "face: face-only {c:.3} cm, whole target {a:.3}, face-only overlay {overlay:.3}; frame scale against the whole's {size:.3}"
    );
    // Measured: 1.26 mm on the face, 0.58 on the whole target, 4.04 overlaid, sized 1.049
    // times the whole; laid from the frame's size alone (before the enlarged starts),
    // 60.7 mm, sized 6.7 times.
    assert!(
        (size - 1.0).abs() < 0.1,
        "the face is sized {size} times the head"
    );
    assert!(
        c < 3.0 * a && c < 0.5 * overlay,
        "face-only {c} vs whole {a}, overlay {overlay}"
    );
}

#[test]
fn from_the_dense_start_the_detected_points_sit_where_the_registration_puts_them() {
    // The detectors' rules pick a different spot of a smooth crown or cheek on each
    // head; the registration places the prototype's own spot. Truth: the warp of the
    // prototype's detected point.
    use facemorph::detect::DETECTED;
    let (p, t) = case();
    let r = fit(
        p,
        &t.mesh,
        &crate::support::quick(3),
        &Backend::Cpu,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(r.start, facemorph::fit::Start::Dense);
    let warp = facemorph::synthetic::Warp::default();
    for (k, f) in p.rig.feature_points.iter().enumerate() {
        let Some(d) = f.detect else { continue };
        let i = DETECTED.iter().position(|&x| x == d).unwrap();
        let e = r.feature_points[k].distance(warp.apply(r.prototype_detected[i]));
        eprintln!("{d:?}: {e:.3} cm from where it belongs");
        // Measured: the top of the head 1.76 mm (2.83 taken along the range image's
        // level rays, as until session 14), the others 0.55–1.11.
        let bar = if d == facemorph::rig::Detector::TopOfHead {
            0.22
        } else {
            0.15
        };
        assert!(e < bar, "{d:?} is {e} cm from where it belongs");
    }
}

/// A closed box of side `side` centred at `centre`, each face a grid of n × n squares.
fn cube(centre: DVec3, side: f64, n: u32) -> TriMesh {
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    // Each face: its normal axis and sign; u × v points out.
    for (axis, sign) in [
        (0, 1.0),
        (0, -1.0),
        (1, 1.0),
        (1, -1.0),
        (2, 1.0),
        (2, -1.0),
    ] {
        let (mut u, mut v, mut w) = (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
        w[axis] = sign;
        u[(axis + 1) % 3] = 1.0;
        v[(axis + 2) % 3] = sign;
        let base = positions.len() as u32;
        for j in 0..=n {
            for i in 0..=n {
                let (a, b) = (i as f64 / n as f64 - 0.5, j as f64 / n as f64 - 0.5);
                positions.push(centre + side * (0.5 * w + a * u + b * v));
            }
        }
        let at = |i: u32, j: u32| base + j * (n + 1) + i;
        for j in 0..n {
            for i in 0..n {
                triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
    }
    // The faces' shared edges and corners as one vertex each (a closed surface).
    let mut map = Vec::with_capacity(positions.len());
    let mut unique: Vec<DVec3> = Vec::new();
    for p in &positions {
        let k = (unique.iter()).position(|q| q.distance(*p) < 1e-9 * side);
        map.push(k.unwrap_or_else(|| {
            unique.push(*p);
            unique.len() - 1
        }) as u32);
    }
    let triangles = triangles
        .iter()
        .map(|t| t.map(|v| map[v as usize]))
        .collect();
    TriMesh::new(unique, triangles)
}

#[test]
fn a_part_of_the_target_out_of_reach_makes_the_dense_stage_run_again_pulled_by_it() {
    use facemorph::dense::ReachPulls;
    use facemorph::fit::{REACH_RETRY, REACH_TOLERANCE};
    // The warped head with a slab beside it, a few per cent of its area, that no
    // prototype vertex reaches, its outer face facing out as the head's side does: the
    // first run reaches too little of the target, and `Auto` runs the stage again with
    // the reach pulls.
    let (p, t) = case();
    let b = t.mesh.bbox();
    let width = b.max.x - b.min.x;
    let side = 0.3 * width;
    let mut target = t.mesh.clone();
    let centre = DVec3::new(
        b.max.x + 0.03 * width,
        b.center().y + 0.1 * width,
        b.center().z,
    );
    let mut block = cube(centre, side, 8);
    for q in &mut block.positions {
        q.x = centre.x + 0.05 * (q.x - centre.x);
    }
    let base = target.positions.len() as u32;
    target.positions.extend(&block.positions);
    (target.triangles).extend(block.triangles.iter().map(|t| t.map(|v| v + base)));
    let with = |pulls: ReachPulls| {
        let mut params = searching(8);
        params.dense_params.reach_pulls = pulls;
        fit(p, &target, &params, &Backend::Cpu, &mut |_| {}).unwrap()
    };
    let (auto, never) = (with(ReachPulls::Auto), with(ReachPulls::Never));
    assert!(never.reach_retry.is_none());
    let retry = auto
        .reach_retry
        .expect("the slab leaves the first run short of the target");
    // The first run is the run without the pulls, measured as the fit measures it.
    let measured = |r: &FitResult| {
        let fitted = TriMesh::new(r.morphed.positions.clone(), p.mesh.triangles.clone());
        let tolerance = REACH_TOLERANCE * r.target_points.breadth / r.target_frame.to_frame.scale;
        facemorph::fit::reach(&fitted, &target, tolerance).unwrap()
    };
    let reached = |r: &FitResult| measured(r).within;
    assert!(retry.first < REACH_RETRY, "{retry:?}");
    assert!(
        (retry.first - reached(&never)).abs() < 1e-9,
        "{retry:?} {}",
        never.reach.within
    );
    // The pulls reach more of the slab, and the fit keeps that run.
    assert!(retry.kept && retry.second > retry.first, "{retry:?}");
    assert!(
        (auto.reach.within - retry.second).abs() < 1e-9,
        "{retry:?} {:?}",
        auto.reach
    );
    // The reach the report gives (the dense stage's own measure of the run it kept) is
    // the fitted mesh's, measured afresh in the target's units.
    for r in [&auto, &never] {
        let fresh = measured(r);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-9);
        assert!(
            close(r.reach.within, fresh.within)
                && close(r.reach.p99, fresh.p99)
                && close(r.reach.farthest, fresh.farthest),
            "{:?} against {fresh:?}",
            r.reach
        );
    }
}

#[test]
fn a_target_wound_inward_fits_as_the_same_target_wound_outward() {
    // Its normals reversed, every match's normals would disagree with the prototype's;
    // the fit takes the triangles reversed and says so.
    let (_, t) = case();
    let out = fit_case(&t.mesh, 8);
    let inward = fit_case(&t.mesh.flipped(), 8);
    assert!(inward.target_inside_out && !out.target_inside_out);
    let gap = (out.morphed.positions.iter().zip(&inward.morphed.positions))
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(gap < 1e-9, "{gap}");
}

/// `mesh` with every triangle split into four at its edges' midpoints: the same surface,
/// with edges half as long.
fn subdivided(mesh: &TriMesh) -> TriMesh {
    let mut positions = mesh.positions.clone();
    let mut midpoints = std::collections::HashMap::new();
    let mut mid = |a: u32, b: u32| {
        *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
            positions.push(0.5 * (mesh.positions[a as usize] + mesh.positions[b as usize]));
            positions.len() as u32 - 1
        })
    };
    let triangles = (mesh.triangles.iter())
        .flat_map(|&[a, b, c]| {
            let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
            [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
        })
        .collect();
    TriMesh::new(positions, triangles)
}

#[test]
fn a_speckled_target_is_matched_smoothed_and_fits_closer_than_as_it_is() {
    use facemorph::dense::SmoothTarget;
    use rand::{Rng, SeedableRng};
    // A scan, denser than the built-in target, and its speckle: every vertex moved along
    // each axis by up to 0.23 of the mean edge (σ 0.13 of it, as 0.4 mm is of the
    // held-out noise heads' 3 mm edges).
    let (p, t) = case();
    let dense = subdivided(&t.mesh);
    let edge = {
        let m = &dense;
        let sides = m
            .triangles
            .iter()
            .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)]);
        let lengths: Vec<f64> = sides
            .map(|(a, b)| m.positions[a as usize].distance(m.positions[b as usize]))
            .collect();
        lengths.iter().sum::<f64>() / lengths.len() as f64
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(19);
    let mut noisy = dense.clone();
    for q in &mut noisy.positions {
        *q += DVec3::from_array([0; 3].map(|_| rng.random_range(-0.23..0.23) * edge));
    }
    let params = |smooth_target| {
        let mut s = searching(8);
        s.dense_params = DenseParams {
            smooth_target,
            ..s.dense_params
        };
        s
    };
    let fit_with =
        |mesh: &TriMesh, s| fit(p, mesh, &params(s), &Backend::Cpu, &mut |_| {}).unwrap();
    let clean = fit_with(&dense, SmoothTarget::Auto);
    let auto = fit_with(&noisy, SmoothTarget::Auto);
    let kept = fit_with(&noisy, SmoothTarget::Never);
    let (r_clean, r_noisy) = (
        clean.target_roughness.unwrap(),
        auto.target_roughness.unwrap(),
    );
    assert!(
        r_clean < facemorph::mesh::ROUGH_ABOVE && r_noisy > facemorph::mesh::ROUGH_ABOVE,
        "roughness clean {r_clean}, speckled {r_noisy}"
    );
    assert!(!clean.target_smoothed && auto.target_smoothed && !kept.target_smoothed);
    let face = p.rig.region_mask("face").unwrap();
    let s = |r: &FitResult, mesh: &TriMesh| {
        score(&r.morphed.positions, &t.ground_truth, &face, None, mesh).face_mean
    };
    let (c, a, k) = (s(&clean, &dense), s(&auto, &noisy), s(&kept, &noisy));
    eprintln!(
        "edges {edge:.3} cm; face: clean {c:.4} cm, speckled and smoothed {a:.4}, speckled as it is {k:.4}"
    );
    // It takes off at least a quarter of what the speckle costs (0.45 when written).
    assert!(
        a < k - 0.25 * (k - c),
        "smoothed {a} against as it is {k}, clean {c}"
    );
}

/// `mesh` with a knob raised along its normals around `centre` (a Gaussian of height
/// `height`, radius `radius`): an ear that stands off the head, as a real one does.
fn with_knob(mesh: &TriMesh, centre: DVec3, height: f64, radius: f64) -> TriMesh {
    let normals = mesh.vertex_normals();
    let positions = (mesh.positions.iter().zip(&normals))
        .map(|(&q, &n)| {
            q + n * height * (-q.distance_squared(centre) / (2.0 * radius * radius)).exp()
        })
        .collect();
    TriMesh::new(positions, mesh.triangles.clone())
}

#[test]
fn an_ear_far_from_where_the_overlay_leaves_it_is_found_and_followed() {
    // The built-in head's ears are low bumps; here both heads get a knob at the left
    // ear that stands off the head, and the target's, with the skin around it, is
    // moved up by a tenth of the head's width (rigidly within 0.12 widths of the ear,
    // fading out by 0.2). The ear's pose finds it there and the right ear where it
    // was, and the fit's ear lands closer to the target's than without the pose.
    let (p, t) = case();
    let ear = (p.rig.feature_points.iter())
        .find(|f| f.name == "ear_left")
        .expect("the built-in rig names its ears")
        .vertex as usize;
    let b = t.mesh.bbox();
    let width = b.max.x - b.min.x;
    let (height, radius) = (0.12 * width, 0.05 * width);
    let mut proto = p.clone();
    proto.mesh = with_knob(&p.mesh, p.mesh.positions[ear], height, radius);
    let knobbed = with_knob(&t.mesh, t.ground_truth[ear], height, radius);
    // Where the knob's top is on the target: its vertex farthest from the unknobbed.
    let top = (0..knobbed.positions.len())
        .max_by(|&a, &b| {
            let d = |i: usize| knobbed.positions[i].distance(t.mesh.positions[i]);
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    let centre = t.ground_truth[ear];
    let shift = DVec3::new(0.0, 0.1 * width, 0.0);
    let moved = |q: DVec3| {
        let d = q.distance(centre) / width;
        let s = ((d - 0.12) / 0.08).clamp(0.0, 1.0);
        q + (1.0 - s * s * (3.0 - 2.0 * s)) * shift
    };
    let target = TriMesh::new(
        knobbed.positions.iter().map(|&q| moved(q)).collect(),
        knobbed.triangles.clone(),
    );
    let truth = moved(knobbed.positions[top]);
    let with = |ear_weight: f64| {
        let mut params = searching(8);
        params.dense_params.ear_weight = ear_weight;
        fit(&proto, &target, &params, &Backend::Cpu, &mut |_| {}).unwrap()
    };
    let (on, off) = (with(DenseParams::default().ear_weight), with(0.0));
    assert!(off.ears.is_empty());
    let left = (on.ears.iter())
        .find(|e| e.name == "ear_left")
        .expect("the left ear is placed");
    assert!(left.used, "{left:?}");
    assert!(
        (left.moved - 0.1 * width).abs() < 0.03 * width,
        "the ear's pose moved it {} (the ear moved {})",
        left.moved,
        0.1 * width
    );
    let right = (on.ears.iter())
        .find(|e| e.name == "ear_right")
        .expect("the right ear is placed");
    assert!(right.moved < 0.03 * width, "{right:?}");
    let (e_on, e_off) = (
        on.morphed.positions[ear].distance(truth) / width,
        off.morphed.positions[ear].distance(truth) / width,
    );
    // Measured: 0.0326 against 0.0341. A smooth knob is followed without the pose too;
    // an ICT head's ear, folded, is flattened beside the target's (docs/dense-stage.md,
    // "Session 20"), which this head cannot show.
    assert!(
        e_on < e_off,
        "the knob's top: {e_on:.4} widths off with the ear's pose, {e_off:.4} without"
    );
}

/// A sheet of squares `1/n` wide over x from `x0` to `x1` and y from 0 to 1, at height
/// `z`.
fn sheet((x0, x1): (f64, f64), n: u32, z: f64) -> TriMesh {
    let cols = ((x1 - x0) * n as f64).round() as u32;
    grid(cols, n, |i, j| {
        DVec3::new(
            x0 + (x1 - x0) * i as f64 / cols as f64,
            j as f64 / n as f64,
            z,
        )
    })
}

#[test]
fn the_stiff_step_follows_what_most_of_the_template_agrees_on() {
    // A flat template over a target whose last fifth stands 0.08 breadths off: one
    // stiff step (nearly one affine map) tilts the whole sheet towards that fifth by
    // least squares; with the Welsch weights (ν = 0.03 breadths: a match 0.08 off
    // weighs 0.03) the far matches count for next to nothing, and the rest stays on its
    // plane. The front-half scan this is for: docs/dense-stage.md, "Session 21".
    let template = sheet((0.0, 1.0), 20, 0.0);
    let (near, far) = (sheet((0.0, 0.8), 20, 0.0), sheet((0.8, 1.0), 20, 0.08));
    let k = near.positions.len() as u32;
    let target = TriMesh::new(
        [near.positions.as_slice(), &far.positions].concat(),
        (near.triangles.iter().copied())
            .chain(far.triangles.iter().map(|t| t.map(|v| v + k)))
            .collect(),
    );
    let matcher = SurfaceMatcher::new(&target).unwrap();
    let stiff = DenseParams {
        stiffness_start: 6.3,
        stiffness_end: 6.3,
        steps: 1,
        rims: false,
        ..DenseParams::default()
    };
    let drift = |params: &DenseParams| {
        let r = register_nicp(&template, &[], &matcher, &[], &[], 1.0, params).unwrap();
        let near: Vec<f64> = (template.positions.iter().zip(&r.positions))
            .filter(|(p, _)| p.x < 0.5)
            .map(|(_, q)| q.z.abs())
            .collect();
        near.iter().sum::<f64>() / near.len() as f64
    };
    let robust = drift(&stiff);
    let plain = drift(&DenseParams {
        robust_scale: 0.0,
        robust_scale_end: 0.0,
        ..stiff
    });
    eprintln!("the near part's drift: {robust:.5} with the Welsch weights, {plain:.5} without");
    assert!(
        plain > 2e-3,
        "without the weights the far fifth pulls the sheet ({plain})"
    );
    assert!(
        robust < 0.1 * plain,
        "with them it stays ({robust} against {plain})"
    );
}

#[test]
fn anderson_acceleration_reaches_the_same_fit_in_fewer_iterations() {
    // Each step's iteration (match, solve) is a fixed-point map of the positions; the
    // accelerated one combines the last solves' answers. On the warped target it
    // should stop sooner, at a fit as close to the truth.
    let (p, t) = case();
    let with = |anderson: usize| {
        let mut s = searching(8);
        s.dense_params = DenseParams {
            anderson,
            ..s.dense_params
        };
        fit(p, &t.mesh, &s, &Backend::Cpu, &mut |_| {}).unwrap()
    };
    let (plain, fast) = (with(0), with(DenseParams::default().anderson));
    let iterations = |r: &FitResult| r.dense_steps.iter().map(|s| s.iterations).sum::<usize>();
    let face = p.rig.region_mask("face").unwrap();
    let error = |r: &FitResult| {
        score(&r.morphed.positions, &t.ground_truth, &face, None, &t.mesh).face_mean
    };
    let (ip, ia, ep, ea) = (
        iterations(&plain),
        iterations(&fast),
        error(&plain),
        error(&fast),
    );
    eprintln!("iterations {ip} plain, {ia} accelerated; face {ep:.4} cm against {ea:.4}");
    assert!(
        (ia as f64) < 0.9 * ip as f64,
        "{ia} iterations against {ip}"
    );
    assert!(ea < 1.05 * ep, "accelerated face {ea} cm against {ep}");
}

#[test]
fn an_open_mouth_is_registered_from_the_prototype_with_its_jaw_open() {
    use facemorph::fit::OpenJaw;
    use facemorph::synthetic::Warp;
    use std::collections::BTreeMap;
    let p = facemorph::rig::prototype::builtin_prototype();
    // The built-in head with its jaw open, warped: the truth is every vertex's place.
    let jaw = p
        .rig
        .tags
        .iter()
        .find(|t| t.name == "jaw")
        .expect("a jaw tag");
    let open = facemorph::muscle::deform(
        &p.mesh.positions,
        &p.rig,
        &BTreeMap::from([(jaw.name.clone(), 0.8)]),
        1.0,
    )
    .unwrap();
    let warp = Warp::default();
    let truth: Vec<DVec3> = open.iter().map(|&q| warp.apply(q)).collect();
    let target = TriMesh::new(truth.clone(), p.mesh.triangles.clone());
    let fit_with = |open_jaw: OpenJaw| {
        let params = facemorph::fit::FitParams {
            open_jaw,
            ..crate::support::quick(3)
        };
        fit(&p, &target, &params, &Backend::Cpu, &mut |_| {}).unwrap()
    };
    let (posed, closed) = (fit_with(OpenJaw::Auto), fit_with(OpenJaw::Never));
    let pose = posed.jaw.expect("the open mouth was found");
    assert!(closed.jaw.is_none());
    assert!(
        pose.opening > pose.prototype_opening + facemorph::fit::LIPS_APART,
        "{pose:?}"
    );
    assert!(pose.jaw > 0.1 && pose.jaw < 0.8, "{pose:?}");
    // The lower face (the jaw tag's vertices) and the whole head, cm.
    let error = |r: &FitResult, vs: &[usize]| {
        vs.iter()
            .map(|&v| r.morphed.positions[v].distance(truth[v]))
            .sum::<f64>()
            / vs.len() as f64
    };
    let lower: Vec<usize> = jaw.vertices.iter().map(|&v| v as usize).collect();
    let all: Vec<usize> = (0..truth.len()).collect();
    let (lp, lc) = (error(&posed, &lower), error(&closed, &lower));
    let (ap, ac) = (error(&posed, &all), error(&closed, &all));
    eprintln!(
        "open mouth: lower face {lp:.3} cm posed, {lc:.3} closed; whole {ap:.3} / {ac:.3}; jaw {:.2}",
        pose.jaw
    );
    assert!(lp < 0.8 * lc, "lower face: posed {lp} vs closed {lc}");
    assert!(ap < ac, "whole head: posed {ap} vs closed {ac}");
}

/// The boundary loops of `mesh`, the lowest (by its vertices' mean height) first: a
/// head's neck, then its mouth, then its eyes.
fn loops_lowest_first(mesh: &TriMesh) -> Vec<Vec<u32>> {
    let topology = facemorph::mesh::MeshTopology::build(mesh, std::path::Path::new("m")).unwrap();
    let height = |l: &Vec<u32>| {
        l.iter().map(|&v| mesh.positions[v as usize].y).sum::<f64>() / l.len() as f64
    };
    let mut loops = topology.boundary_loops;
    loops.sort_by(|a, b| height(a).total_cmp(&height(b)));
    loops
}

/// `target` with the boundary loops `pick` chooses (from [`loops_lowest_first`]) each
/// closed by a fan to its centre set back into the head (along −z) by `setback` times
/// its mean radius, as a scan's hole filling closes an eye or a mouth.
fn filled(target: &TriMesh, setback: f64, pick: impl Fn(&[Vec<u32>]) -> Vec<Vec<u32>>) -> TriMesh {
    let (mut positions, mut triangles) = (target.positions.clone(), target.triangles.clone());
    let centre = |l: &Vec<u32>| {
        l.iter()
            .map(|&v| target.positions[v as usize])
            .sum::<DVec3>()
            / l.len() as f64
    };
    let loops = loops_lowest_first(target);
    for hole in pick(&loops) {
        let c = centre(&hole);
        let radius = (hole.iter())
            .map(|&v| target.positions[v as usize].distance(c))
            .sum::<f64>()
            / hole.len() as f64;
        positions.push(c - DVec3::Z * setback * radius);
        let hub = (positions.len() - 1) as u32;
        let holds = |a: u32, b: u32| {
            (target.triangles.iter()).any(|t| (0..3).any(|i| t[i] == a && t[(i + 1) % 3] == b))
        };
        for k in 0..hole.len() {
            let (a, b) = (hole[k], hole[(k + 1) % hole.len()]);
            triangles.push(if holds(a, b) {
                [b, a, hub]
            } else {
                [a, b, hub]
            });
        }
    }
    TriMesh::new(positions, triangles)
}

/// ICT's prototype rigged from its landmarks, and ICT's neutral head with the named
/// expression shapes added at their weights: the head (its vertices, triangles) and
/// where each prototype vertex belongs on it.
fn ict_expression_case(
    dir: &std::path::Path,
    weights: &[(&str, f64)],
) -> (facemorph::rig::Prototype, TriMesh, Vec<DVec3>) {
    use facemorph::mesh::{LoadOptions, load_obj};
    use facemorph::rig::{RigOptions, read_landmarks_csv, rig_from_landmarks};
    let (mesh, _) = load_obj(&dir.join("prototype_5k.obj"), &LoadOptions::default()).unwrap();
    let lm = read_landmarks_csv(&dir.join("landmarks68.csv"), "prototype_vertex").unwrap();
    let rig = rig_from_landmarks(&mesh, &lm, &RigOptions::default(), "prototype_5k.obj").unwrap();
    let (mut head, _) = load_obj(&dir.join("head_neutral.obj"), &LoadOptions::default()).unwrap();
    let modes: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("modes.json")).unwrap()).unwrap();
    let names: Vec<String> =
        serde_json::from_value(modes["expression_modes"]["names"].clone()).unwrap();
    let bytes = std::fs::read(dir.join("expression_modes.f32")).unwrap();
    let n = head.positions.len();
    for &(name, w) in weights {
        let m = names
            .iter()
            .position(|x| x == name)
            .expect("an ICT expression");
        for (v, q) in head.positions.iter_mut().enumerate() {
            for (k, c) in [&mut q.x, &mut q.y, &mut q.z].into_iter().enumerate() {
                let at = 4 * ((m * n + v) * 3 + k);
                *c += w * f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as f64;
            }
        }
    }
    let csv = std::fs::read_to_string(dir.join("prototype_5k_correspondence.csv")).unwrap();
    let truth = (csv.lines().skip(1))
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            let t = head.triangles[f[1] as usize];
            (0..3)
                .map(|i| f[2 + i] * head.positions[t[i] as usize])
                .sum()
        })
        .collect();
    (
        facemorph::rig::Prototype {
            mesh,
            rig,
            layout: None,
        },
        head,
        truth,
    )
}

/// Mean distance of `positions` from `truth` over the rig's lips and jaw regions.
fn lower_face_error(p: &facemorph::rig::Prototype, positions: &[DVec3], truth: &[DVec3]) -> f64 {
    regions_error(p, positions, truth, &["upper_lip", "lower_lip", "jaw"])
}

/// Mean distance of `positions` from `truth` over the vertices of the rig's regions
/// `names` (each vertex once).
fn regions_error(
    p: &facemorph::rig::Prototype,
    positions: &[DVec3],
    truth: &[DVec3],
    names: &[&str],
) -> f64 {
    let mut vs: Vec<usize> = (p.rig.regions.iter())
        .filter(|r| names.contains(&r.name.as_str()))
        .flat_map(|r| r.vertices.iter().map(|&v| v as usize))
        .collect();
    vs.sort_unstable();
    vs.dedup();
    vs.iter()
        .map(|&v| positions[v].distance(truth[v]))
        .sum::<f64>()
        / vs.len() as f64
}

/// `target` fitted quickly with `pose_template`.
fn fit_with(
    p: &facemorph::rig::Prototype,
    target: &TriMesh,
    pose_template: facemorph::fit::PoseTemplate,
) -> FitResult {
    let params = facemorph::fit::FitParams {
        pose_template,
        ..crate::support::quick(3)
    };
    fit(p, target, &params, &Backend::Cpu, &mut |_| {}).unwrap()
}

/// `target` fitted with the template posed where its lower face stretched, and not.
fn fit_posed_and_closed(p: &facemorph::rig::Prototype, target: &TriMesh) -> (FitResult, FitResult) {
    use facemorph::fit::PoseTemplate;
    (
        fit_with(p, target, PoseTemplate::Auto),
        fit_with(p, target, PoseTemplate::Never),
    )
}

#[test]
fn a_smile_asked_for_is_registered_from_the_prototype_smiling_whatever_the_measures_say() {
    use facemorph::fit::PoseTemplate;
    // The built-in head smiling at half strength: under both of auto's signs.
    let p = facemorph::rig::prototype::builtin_prototype();
    let smile = (p.rig.expressions.iter())
        .find(|e| e.name == "happiness")
        .unwrap();
    let truth =
        facemorph::muscle::deform(&p.mesh.positions, &p.rig, &smile.contractions, 0.5).unwrap();
    let target = TriMesh::new(truth.clone(), p.mesh.triangles.clone());
    let told = fit_with(&p, &target, PoseTemplate::Auto);
    let asked = fit_with(&p, &target, PoseTemplate::Smile);
    assert!(told.template.is_none(), "{:?}", told.template);
    let choice = kept_the_smile(&p, &asked, &told, &truth, 1.0);
    assert!(choice.asked, "{choice:?}");
}

/// `smiling`'s pose trials tried the smiling prototype alone and kept it, and its lips
/// and jaw lie nearer `truth` than `other`'s, under `factor` of their error. The trials'
/// record.
fn kept_the_smile(
    p: &facemorph::rig::Prototype,
    smiling: &FitResult,
    other: &FitResult,
    truth: &[DVec3],
    factor: f64,
) -> facemorph::fit::TemplateChoice {
    let choice = smiling.template.clone().expect("a pose tried");
    assert_eq!(
        choice.chosen.as_deref(),
        Some("happiness=0.8"),
        "{choice:?}"
    );
    assert_eq!(choice.tried.len(), 1, "{choice:?}");
    let (ls, lo) = (
        lower_face_error(p, &smiling.morphed.positions, truth),
        lower_face_error(p, &other.morphed.positions, truth),
    );
    eprintln!("lower face {ls:.4} smiling, {lo:.4} not; {choice}");
    assert!(ls < factor * lo, "lower face: smiling {ls} vs {lo}");
    choice
}

/// ICT's neutral head with `smile` (blendshape weights), fitted with and without the
/// pose trials: the smiling prototype is kept, only it is tried (the head has its own
/// mouth rim), and it fits the lips and jaw better. The trials' record, for what told
/// the smile.
fn a_smile_is_registered_from_the_prototype_smiling(
    dir: &std::path::Path,
    smile: &[(&str, f64)],
) -> facemorph::fit::TemplateChoice {
    let (p, target, truth) = ict_expression_case(dir, smile);
    let (posed, closed) = fit_posed_and_closed(&p, &target);
    assert!(closed.template.is_none());
    kept_the_smile(&p, &posed, &closed, &truth, 0.85)
}

#[test]
fn an_ict_smile_is_registered_from_the_prototype_smiling() {
    let Some(dir) = crate::support::ict_dir() else {
        return;
    };
    let smile = [
        ("mouthSmile_L", 0.7),
        ("mouthSmile_R", 0.7),
        ("cheekSquint_L", 0.3),
        ("cheekSquint_R", 0.3),
    ];
    let choice = a_smile_is_registered_from_the_prototype_smiling(&dir, &smile);
    // Both signs: the lips and chin stretched, the mouth's corners raised on its rim.
    assert!(
        choice.closed_strain > facemorph::fit::STRAIN_TRIGGER,
        "{choice:?}"
    );
    assert!(choice.corners_smile(), "{choice:?}");
    // The neutral head itself: not stretched, nothing tried.
    let (p, neutral, _) = ict_expression_case(&dir, &[]);
    let (plain, _) = fit_posed_and_closed(&p, &neutral);
    assert!(plain.template.is_none(), "{:?}", plain.template);
}

#[test]
fn an_ict_smile_too_slight_to_stretch_the_lips_past_the_line_is_told_by_its_corners() {
    let Some(dir) = crate::support::ict_dir() else {
        return;
    };
    // ICT's smile alone at 0.6: the closed template reaches it with the lower face's
    // strain under the trigger, but the mouth's corners on its own rim are raised.
    let smile = [("mouthSmile_L", 0.6), ("mouthSmile_R", 0.6)];
    let choice = a_smile_is_registered_from_the_prototype_smiling(&dir, &smile);
    assert!(
        choice.closed_strain < facemorph::fit::STRAIN_TRIGGER,
        "{choice:?}"
    );
    assert!(choice.corners_smile(), "{choice:?}");
}

#[test]
fn an_ict_open_mouth_the_scan_filled_is_registered_with_the_jaw_open() {
    let Some(dir) = crate::support::ict_dir() else {
        return;
    };
    let (p, target, truth) = ict_expression_case(&dir, &[("jawOpen", 0.6)]);
    // The mouth's opening closed, as a scan's hole filling would close it: no rim for
    // the jaw's rule to measure. The neck's opening is the lowest, then the mouth's (the
    // eyes' are higher).
    let target = filled(&target, 0.3, |loops| vec![loops[1].clone()]);
    // Here the jaw's rule finds the opening on the first registration's own lips; the
    // strain's way is what catches it where that registration glues them to the fill
    // (docs/dense-stage.md, "Session 25"), so the jaw's rule is off for this test.
    let fit_with = |pose_template: facemorph::fit::PoseTemplate| {
        let params = facemorph::fit::FitParams {
            pose_template,
            open_jaw: facemorph::fit::OpenJaw::Never,
            ..crate::support::quick(3)
        };
        fit(&p, &target, &params, &Backend::Cpu, &mut |_| {}).unwrap()
    };
    let (posed, closed) = (
        fit_with(facemorph::fit::PoseTemplate::Auto),
        fit_with(facemorph::fit::PoseTemplate::Never),
    );
    let choice = posed.template.clone().expect("the lips and chin stretched");
    assert_eq!(choice.chosen.as_deref(), Some("jaw=0.3"), "{choice:?}");
    let (lp, lc) = (
        lower_face_error(&p, &posed.morphed.positions, &truth),
        lower_face_error(&p, &closed.morphed.positions, &truth),
    );
    eprintln!("filled open mouth: lower face {lp:.3} cm posed, {lc:.3} closed; {choice:?}");
    assert!(lp < 0.8 * lc, "lower face: posed {lp} vs closed {lc}");
}

#[test]
fn where_a_scan_filled_the_eyes_and_the_mouth_the_prototypes_rims_match_the_fill() {
    // The prototype's rims (its eyes' and mouth's holes) have no target rim to take
    // here: they match the surface as every other vertex does, instead of floating
    // wherever the stiffness leaves them (docs/dense-stage.md, session 27).
    let Some(dir) = crate::support::ict_dir() else {
        return;
    };
    let (p, target, truth) = ict_expression_case(&dir, &[("jawOpen", 0.6)]);
    // Every opening but the neck's (the lowest).
    let target = filled(&target, 0.3, |loops| loops[1..].to_vec());
    let r = fit_with(&p, &target, facemorph::fit::PoseTemplate::Auto);
    let region = |name: &str| regions_error(&p, &r.morphed.positions, &truth, &[name]);
    // The prototype's rims but the neck's (its lowest), and how far they end from the fill.
    let rims = loops_lowest_first(&p.mesh);
    let matcher = SurfaceMatcher::new(&target).unwrap();
    let on_rims: Vec<u32> = rims[1..].concat();
    let off = (on_rims.iter())
        .map(|&v| matcher.closest(r.morphed.positions[v as usize]).0.distance)
        .fold(0.0f64, f64::max);
    let (lower, upper) = (region("lower_lip"), region("upper_lip"));
    let lids = [
        "upper_eyelid_left",
        "lower_eyelid_left",
        "upper_eyelid_right",
        "lower_eyelid_right",
    ]
    .map(region);
    eprintln!(
        "filled holes: {} rim vertices at most {off:.4} cm off the fill; lips {upper:.3} / {lower:.3} cm, lids {lids:?}",
        on_rims.len()
    );
    assert!(off < 0.05, "a rim vertex {off} cm off the fill");
    assert!(lower < 0.4 && upper < 0.3, "lips {upper} / {lower} cm");
    assert!(lids.iter().all(|&e| e < 0.25), "lids {lids:?} cm");
}

#[test]
fn the_built_in_heads_lip_slit_lies_on_a_target_without_a_mouth_rim() {
    // The warped, remeshed built-in head with its lips' slit filled, as a scan's closed
    // lips are: the prototype's slit has no target rim to take, so it matches the
    // surface (docs/dense-stage.md, session 27).
    let (p, t) = case();
    let target = filled(&t.mesh, 0.0, |loops| loops[1..].to_vec());
    let topology =
        facemorph::mesh::MeshTopology::build(&target, std::path::Path::new("t")).unwrap();
    assert_eq!(topology.boundary_loops.len(), 1, "only the neck is open");
    let matcher = SurfaceMatcher::new(&target).unwrap();
    let r = fit_case(&target, 8);
    let slit = facemorph::fit::PreparedPrototype::new(p, Default::default())
        .unwrap()
        .lip_loop;
    assert!(slit.len() > 10, "the built-in head has a lip slit");
    let off = (slit.iter())
        .map(|&v| matcher.closest(r.morphed.positions[v as usize]).0.distance)
        .fold(0.0f64, f64::max);
    let wrong = (slit.iter())
        .map(|&v| r.morphed.positions[v as usize].distance(t.ground_truth[v as usize]))
        .sum::<f64>()
        / slit.len() as f64;
    eprintln!(
        "lip slit: {} vertices, at most {off:.4} off the target, {wrong:.4} from where they belong",
        slit.len()
    );
    assert!(off < 0.02, "a slit vertex {off} off the target");
}

#[test]
fn what_a_scan_lacks_on_one_side_is_taken_from_the_other() {
    // The warped target without the 40% of its width on its right (-x): the fit takes
    // the missing side from the mirror image of the side it has, and is nearer the truth
    // there than the stiffness alone carries it; what the scan covers stays as fitted.
    // A whole target moves nothing.
    use facemorph::fit::MirrorMissing;
    let (p, t) = case();
    let b = t.mesh.bbox();
    let cut = b.min.x + 0.4 * (b.max.x - b.min.x);
    let kept: Vec<[u32; 3]> = (t.mesh.triangles.iter())
        .filter(|tri| tri.iter().all(|&v| t.mesh.positions[v as usize].x > cut))
        .copied()
        .collect();
    let side = compact(&t.mesh, kept);
    let run = |target: &TriMesh, mirror: MirrorMissing| {
        let params = facemorph::fit::FitParams {
            mirror_missing: mirror,
            ..searching(6)
        };
        fit(p, target, &params, &Backend::Cpu, &mut |_| {}).unwrap()
    };
    let (mirrored, carried) = (
        run(&side, MirrorMissing::Auto),
        run(&side, MirrorMissing::Never),
    );
    let m = mirrored.mirrored.expect("the missing side is mirrored");
    assert!(carried.mirrored.is_none());
    let missing: Vec<bool> = t.ground_truth.iter().map(|q| q.x < cut - 0.5).collect();
    let error = |r: &FitResult, part: bool| {
        let e: Vec<f64> = (r.morphed.positions.iter().zip(&t.ground_truth))
            .zip(&missing)
            .filter(|(_, m)| **m == part)
            .map(|((a, b), _)| a.distance(*b))
            .collect();
        e.iter().sum::<f64>() / e.len() as f64
    };
    let (lacked, lacked_before) = (error(&mirrored, true), error(&carried, true));
    let (covered, covered_before) = (error(&mirrored, false), error(&carried, false));
    eprintln!(
        "{m:?}; the missing side {lacked_before:.3} -> {lacked:.3}, the covered part {covered_before:.3} -> {covered:.3} (units)"
    );
    assert!(m.wholly >= 150 && m.plane_rms < 0.08, "{m:?}");
    // No two vertices at one place: written and read back, they would weld into one.
    let places: std::collections::HashSet<[u64; 3]> = (mirrored.morphed.positions.iter())
        .map(|p| p.to_array().map(f64::to_bits))
        .collect();
    assert_eq!(places.len(), mirrored.morphed.positions.len());
    // Measured: the missing side 0.456 -> 0.376 units (a head 25 tall), the covered part
    // 0.132 -> 0.133; 944 of 1009 vertices taken wholly, the plane rms 0.030 breadths.
    assert!(
        lacked < 0.9 * lacked_before,
        "{lacked} against {lacked_before}"
    );
    assert!(
        (covered - covered_before).abs() < 0.05 * covered_before,
        "{covered} against {covered_before}"
    );
    assert!(
        run(&t.mesh, MirrorMissing::Auto).mirrored.is_none(),
        "a whole target"
    );
}

/// `target` fitted quickly with the eyes' rule `eyes_shut`, trying an eye shut over the
/// gap `gap`.
fn fit_eyes(
    p: &facemorph::rig::Prototype,
    target: &TriMesh,
    eyes_shut: facemorph::fit::EyesShut,
    gap: f64,
) -> FitResult {
    let params = facemorph::fit::FitParams {
        eyes_shut,
        eyes_gap: gap,
        ..crate::support::quick(3)
    };
    fit(p, target, &params, &Backend::Cpu, &mut |_| {}).unwrap()
}

/// Each eye's upper lid's error (left, right) of `r` against `truth`.
fn upper_lids_error(p: &facemorph::rig::Prototype, r: &FitResult, truth: &[DVec3]) -> [f64; 2] {
    ["upper_eyelid_left", "upper_eyelid_right"]
        .map(|n| regions_error(p, &r.morphed.positions, truth, &[n]))
}

#[test]
fn shut_eyes_are_registered_from_the_prototype_with_its_eyes_shut() {
    use facemorph::fit::EyesShut;
    use facemorph::synthetic::Warp;
    use std::collections::BTreeMap;
    // The built-in head's smooth eyes reach a shut target's nearer than ICT's do, so
    // its gap is under the default line, chosen on ICT heads: half of it here.
    const GAP: f64 = 0.5 * facemorph::fit::GAP_TRIGGER;
    let p = facemorph::rig::prototype::builtin_prototype();
    // The built-in head with both eyes shut, warped: the truth is every vertex's place.
    let shut = facemorph::muscle::deform(
        &p.mesh.positions,
        &p.rig,
        &BTreeMap::from([
            ("blink_left".to_string(), 1.0),
            ("blink_right".to_string(), 1.0),
        ]),
        1.0,
    )
    .unwrap();
    let warp = Warp::default();
    let truth: Vec<DVec3> = shut.iter().map(|&q| warp.apply(q)).collect();
    let target = TriMesh::new(truth.clone(), p.mesh.triangles.clone());
    let (posed, open) = (
        fit_eyes(&p, &target, EyesShut::Auto, GAP),
        fit_eyes(&p, &target, EyesShut::Never, GAP),
    );
    let eyes = posed.eyes.clone().expect("the eyes were tried shut");
    assert!(open.eyes.is_none());
    assert!(eyes.kept.iter().all(|&b| b > 0.0), "{eyes:?}");
    let (ep, eo) = (
        upper_lids_error(&p, &posed, &truth),
        upper_lids_error(&p, &open, &truth),
    );
    eprintln!("shut eyes: upper lids {ep:.3?} cm shut, {eo:.3?} open; {eyes}");
    for i in 0..2 {
        assert!(
            ep[i] < 0.8 * eo[i],
            "upper lid {i}: {} shut vs {} open",
            ep[i],
            eo[i]
        );
    }
    // The same head with its eyes open: nothing kept shut.
    let truth: Vec<DVec3> = p.mesh.positions.iter().map(|&q| warp.apply(q)).collect();
    let target = TriMesh::new(truth, p.mesh.triangles.clone());
    let plain = fit_eyes(&p, &target, EyesShut::Auto, GAP);
    assert!(
        plain.eyes.as_ref().is_none_or(|e| e.kept == [0.0; 2]),
        "{:?}",
        plain.eyes
    );
}

#[test]
fn an_ict_wink_is_registered_with_that_eye_shut_and_the_other_open() {
    use facemorph::fit::EyesShut;
    const GAP: f64 = facemorph::fit::GAP_TRIGGER;
    let Some(dir) = crate::support::ict_dir() else {
        return;
    };
    let (p, target, truth) = ict_expression_case(&dir, &[("eyeBlink_L", 1.0)]);
    let (posed, open) = (
        fit_eyes(&p, &target, EyesShut::Auto, GAP),
        fit_eyes(&p, &target, EyesShut::Never, GAP),
    );
    let eyes = posed.eyes.clone().expect("the left eye tried shut");
    let (ep, eo) = (
        upper_lids_error(&p, &posed, &truth),
        upper_lids_error(&p, &open, &truth),
    );
    eprintln!("ICT wink: upper lids {ep:.3?} cm, {eo:.3?} open; {eyes}");
    assert!(eyes.kept[0] > 0.0 && eyes.kept[1] == 0.0, "{eyes:?}");
    assert!(
        ep[0] < 0.8 * eo[0],
        "left upper lid: {} shut vs {} open",
        ep[0],
        eo[0]
    );
    assert!(
        ep[1] < 1.1 * eo[1],
        "right upper lid: {} vs {} open",
        ep[1],
        eo[1]
    );
    // ICT's neutral head: its eyes stay open.
    let (p, neutral, _) = ict_expression_case(&dir, &[]);
    let plain = fit_eyes(&p, &neutral, EyesShut::Auto, GAP);
    assert!(
        plain.eyes.as_ref().is_none_or(|e| e.kept == [0.0; 2]),
        "{:?}",
        plain.eyes
    );
}
