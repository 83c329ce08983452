//! What several commands share: reading the prototype, the search options as fit
//! parameters, the backend, a fit's outputs, and ground truth from a correspondence
//! table. It sits below the commands (`commands`, `batch`, `sweep`, `bench`), which
//! import from it and never the other way.

use std::borrow::Cow;
use std::path::Path;

use anyhow::{Context, Result, bail};
use glam::{DMat3, DVec3};

use super::args::{FrameArgs, SearchArgs};
use crate::dense::DenseParams;
use crate::eval::Backend;
use crate::fit::{FitParams, FitReport, FitResult, PreparedPrototype, write_outputs};
use crate::ga::GaParams;
use crate::gpu::{GpuContext, GpuEvaluatorOptions, GpuOptions};
use crate::mesh::{
    Axis, AxisConvention, LoadOptions, Similarity, StrayPieces, TriMesh, UprightTurn, load_mesh,
};
use crate::rbf::RbfOptions;
use crate::rig::Prototype;
use crate::rig::prototype::builtin_prototype;
use crate::sampling::SamplingParams;

/// The axes the --up and --front flags give (`None` for auto), checked before any file
/// is read.
pub(super) fn axis_flags(f: &FrameArgs) -> Result<(Option<Axis>, Option<Axis>)> {
    let axis = |s: &str, flag: &str| -> Result<Option<Axis>> {
        if s.trim().eq_ignore_ascii_case("auto") {
            Ok(None)
        } else {
            Ok(Some(s.parse().context(flag.to_string())?))
        }
    };
    Ok((axis(&f.up, "--up")?, axis(&f.front, "--front")?))
}

/// The axes the --up and --front flags give, and where one is `auto`, those found from
/// `mesh` (read from `path`).
pub(super) fn convention(
    f: &FrameArgs,
    mesh: &TriMesh,
    path: &Path,
) -> Result<crate::mesh::FoundAxes> {
    let (up, front) = axis_flags(f)?;
    let (mesh, turn) = upright(up, front, mesh);
    let mut found = crate::mesh::resolve_axes(&mesh, up, front, path)?;
    found.turn = turn;
    Ok(found)
}

/// `mesh` stood upright by its own axes where it is turned any way in its file
/// ([`crate::mesh::upright_turn`]) and neither axis is given (said on stderr), with the
/// turn; else `mesh` as it is.
fn upright(
    up: Option<Axis>,
    front: Option<Axis>,
    mesh: &TriMesh,
) -> (Cow<'_, TriMesh>, Option<UprightTurn>) {
    let turn = (up.is_none() && front.is_none())
        .then(|| crate::mesh::upright_turn(mesh))
        .flatten();
    let Some(t) = turn else {
        return (Cow::Borrowed(mesh), None);
    };
    eprintln!(
        "axes: the mesh's own axes are up to {:.0}° from its file's; turning it upright by them first",
        t.off_axes_deg
    );
    let rotation = Similarity {
        rotation: t.rotation,
        ..Similarity::IDENTITY
    };
    (Cow::Owned(mesh.transformed(&rotation)), turn)
}

/// The axes to fit `mesh` in: as [`convention`], except where the shape cues are unsure
/// (a head open at the crown as well as the neck, or without its neck): then the way up
/// in which the prototype, laid over the mesh, explains it far better
/// ([`crate::fit::choose_axes`]). `prototype` gives the prepared prototype, asked for
/// only then.
pub(super) fn fit_axes<'p>(
    f: &FrameArgs,
    mesh: &TriMesh,
    path: &Path,
    prototype: impl FnOnce() -> Result<Cow<'p, PreparedPrototype>>,
) -> Result<crate::mesh::FoundAxes> {
    let (up, front) = axis_flags(f)?;
    let (mesh, turn) = upright(up, front, mesh);
    let candidates = crate::mesh::axes_candidates(&mesh, up, front, path)?;
    let mut found = match candidates.found {
        Some(found) if candidates.others.is_empty() => found,
        _ => {
            eprintln!(
                "axes: {}; laying the prototype over the mesh each way (--up and --front skip this)",
                candidates.why
            );
            let prototype = prototype()?;
            crate::fit::choose_axes(&mesh, &prototype, candidates, path)?
        }
    };
    found.turn = turn;
    Ok(found)
}

/// The evaluator backend `s` asks for; a fall-back to the CPU is said on stderr.
pub(super) fn open_backend(s: &SearchArgs) -> Result<Backend> {
    let options = GpuEvaluatorOptions {
        variant: s.gpu_variant,
        ..Default::default()
    };
    let (backend, note) = Backend::open(s.backend, &GpuOptions::default(), options)
        .context("opening the GPU backend (--backend cpu evaluates on the CPU)")?;
    if let Some(note) = note {
        eprintln!("{note}");
    }
    Ok(backend)
}

/// The fit's parameters from the command line, checked before any work.
pub(super) fn fit_params(s: &SearchArgs, convention: AxisConvention) -> Result<FitParams> {
    if s.projection.len() > 1 {
        bail!("--projection takes one mode here; a list of modes is for `facemorph sweep`");
    }
    let d = FitParams::default();
    let mut p = FitParams {
        target_convention: convention,
        rbf: RbfOptions {
            lambda: s.lambda,
            affine: s.rbf.flags().0,
            displacement: s.rbf.flags().1,
        },
        sampling: SamplingParams {
            planes: s.planes,
            heights: s.heights,
            alpha_max_deg: s.alpha_max,
            ..d.sampling
        },
        ga: GaParams {
            population: s.population,
            stagnation: s.stagnation,
            time_limit: s.time_limit,
            bits: s.bits,
            cube: s.cube,
            selection: s.selection,
            seed: s.seed,
            ..d.ga
        },
        refine: s.refine,
        start: s.start,
        dense: s.dense,
        open_jaw: s.open_jaw,
        pose_template: s.pose_template,
        eyes_shut: s.eyes_shut,
        mirror_missing: s.mirror_missing,
        dense_params: DenseParams {
            stiffness_start: s.stiffness_start,
            stiffness_end: s.stiffness_end,
            steps: s.dense_steps,
            landmark_weight: s.landmark_weight,
            max_distance: s.match_distance,
            max_distance_end: s.match_distance_end,
            backward_weight: s.backward_weight,
            rims: s.rims,
            rim_corners: s.rim_corners,
            iterations: s.dense_iterations,
            plane_share: s.plane_share,
            max_angle_deg: s.match_angle,
            gamma: s.translation_weight,
            shape_weight: s.shape_weight,
            shape_fade: s.shape_fade,
            reach_weight: s.reach_weight,
            reach_pulls: s.reach_pulls,
            smooth_target: s.smooth_target,
            ear_weight: s.ear_weight,
            robust_scale: s.robust_scale,
            robust_scale_end: s.robust_scale_end,
            anderson: s.anderson,
            ..d.dense_params
        },
        ..d
    };
    // The GA's plan suits where it starts (the paper's start under its preset), unless
    // given; the preset then fixes the polish and the anchor (none).
    let paper = s.preset == Some(super::args::Preset::Paper);
    let plan = if paper { p.paper_method() } else { p }.default_plan();
    p = p.with_plan(crate::fit::GaPlan {
        generations: s.generations.unwrap_or(plan.generations),
        polish: s.polish.unwrap_or(plan.polish),
        anchor: s.anchor.unwrap_or(plan.anchor),
        projection: s.projection.first().copied().unwrap_or(plan.projection),
    });
    if paper {
        p = p.paper_method();
    }
    p.check()?;
    Ok(p)
}

/// A target as `fit` sees it, and what reading it left out.
pub(super) struct LoadedTarget {
    /// Without its stray pieces, unless they were kept.
    pub mesh: TriMesh,
    pub stray: Option<StrayPieces>,
    /// The file's mesh as read, where stray pieces were left out.
    as_read: Option<TriMesh>,
    /// What mending changed in it ([`crate::mesh::mend`]).
    pub mended: crate::mesh::Mended,
    /// The file's triangles that reading dropped (repeated ones, and mending's).
    dropped: usize,
    path: std::path::PathBuf,
}

impl LoadedTarget {
    /// The file's own mesh, whose triangles a correspondence table names.
    ///
    /// # Errors
    /// Where reading dropped some of the file's triangles: the table's triangle indices
    /// would then name others.
    pub fn as_read(&self) -> Result<&TriMesh> {
        file_triangles_kept(self.dropped, &self.path)?;
        Ok(self.as_read.as_ref().unwrap_or(&self.mesh))
    }
}

/// Refuses a correspondence table for a target whose reading dropped `dropped` of its
/// triangles (at `path`), since the table names the file's triangles by index.
pub(super) fn file_triangles_kept(dropped: usize, path: &Path) -> Result<()> {
    if dropped > 0 {
        bail!(
            "{}: reading it dropped {dropped} of its triangles (repeated, degenerate or beyond two on an edge), so its triangles are no longer the file's, which a correspondence table names by index: mend the file itself to score against it",
            path.display()
        );
    }
    Ok(())
}

/// Reads a target mesh, without its stray pieces ([`crate::mesh::without_stray_pieces`])
/// unless `keep_stray` says, saying on stderr what loading dropped from it.
pub(super) fn load_target(path: &Path, keep_stray: bool) -> Result<LoadedTarget> {
    let (target, report) = load_mesh(path, &LoadOptions::target())
        .with_context(|| format!("reading target mesh {}", path.display()))?;
    let stray = if keep_stray {
        None
    } else {
        crate::mesh::without_stray_pieces(&target, path)?
    };
    let (mesh, stray, as_read) = match stray {
        Some((clean, stray)) => {
            eprintln!(
                "{}: {} stray pieces left out ({} triangles, {:.2}% of the area: each under {}% of the largest piece's, and apart from it)",
                path.display(),
                stray.pieces,
                stray.triangles,
                100.0 * stray.area_share,
                100.0 * crate::mesh::STRAY_PIECE_SHARE
            );
            (clean, Some(stray), Some(target))
        }
        None => (target, None, None),
    };
    let loaded = LoadedTarget {
        mesh,
        stray,
        as_read,
        mended: report.mended,
        dropped: report.repeated_triangles + report.mended.dropped(),
        path: path.to_path_buf(),
    };
    if report.repeated_triangles > 0 {
        eprintln!(
            "{}: dropped {} triangles that repeat another's corners (a copy, or a fold wound both ways)",
            path.display(),
            report.repeated_triangles
        );
    }
    if report.mended.any() {
        eprintln!(
            "{}: mended into a surface: {} (report.json's target_mended)",
            path.display(),
            report.mended
        );
    }
    Ok(loaded)
}

/// Said on stderr where a fit or a batch ran without `--prototype`: the built-in head is
/// a mannequin, and a first fit of a real scan onto it should not pass for what the tool
/// does with a real head's rig.
pub(super) const BUILTIN_NOTE: &str = "note: no --prototype, so this fitted the built-in head, a mannequin for trying the tool (on held-out heads its 68 landmarks land 4.7 mm from the truth, a real head's rig 1.5 mm: benches/builtin_prototype.py); for real work rig a real head (facemorph rig --mesh HEAD.obj --landmarks LANDMARKS.csv --out HEAD.rig.json) and fit with --prototype HEAD.rig.json";

pub(super) fn load_prototype(path: Option<&Path>) -> Result<(Prototype, String)> {
    Ok(match path {
        Some(p) => (
            Prototype::load(p).with_context(|| format!("loading prototype {}", p.display()))?,
            p.display().to_string(),
        ),
        None => (builtin_prototype(), "built-in".to_string()),
    })
}

/// With `--expressions`, the morphed face with each expression of its rig, as
/// `DIR/expressions/NAME.obj`.
pub(super) fn write_expressions(
    dir: &Path,
    result: &FitResult,
    layout: Option<&crate::mesh::ObjLayout>,
) -> Result<()> {
    let out = dir.join("expressions");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    for e in &result.rig.expressions {
        let posed =
            crate::muscle::deform(&result.morphed.positions, &result.rig, &e.contractions, 1.0)?;
        let mesh = crate::mesh::TriMesh::new(posed, result.morphed.triangles.clone());
        crate::mesh::write_prototype_obj(
            &out.join(format!("{}.obj", e.name)),
            &mesh,
            layout,
            &[&format!(
                "facemorph fit --expressions: the morphed face, {}",
                e.name
            )],
        )?;
    }
    Ok(())
}

/// With `--render`, the paper's figures for one fit (see `SearchArgs::render`).
pub(super) fn write_figures(
    dir: &Path,
    proto: &Prototype,
    target: &crate::mesh::TriMesh,
    result: &FitResult,
    params: &FitParams,
) -> Result<()> {
    use crate::render::{
        Camera, ErrorScale, FRONT, RenderOptions, Renderer, SIDE, THREE_QUARTER, convergence_plot,
        error_colors, error_legend, side_by_side,
    };
    let ctx = std::sync::Arc::new(
        GpuContext::new(&GpuOptions::default())
            .context("--render draws on a GPU adapter (lavapipe works)")?,
    );
    let renderer = Renderer::new(ctx)?;
    let opts = RenderOptions {
        width: 384,
        height: 384,
        ..Default::default()
    };
    let bg = opts.background;
    let turn = |rotation: DMat3| Similarity {
        rotation,
        ..Similarity::IDENTITY
    };
    let to_target = turn(params.target_convention.rotation_after(params.target_turn));
    let to_proto = turn(proto.rig.to_frame_rotation());
    let target_framed = target.transformed(&to_target);
    let morphed_framed = result.morphed.transformed(&to_target);
    let proto_framed = proto.mesh.transformed(&to_proto);
    let views =
        |mesh: &crate::mesh::TriMesh, points: &[DVec3], which: &[crate::render::ViewAngle]| {
            which
                .iter()
                .map(|&v| {
                    let cam = Camera::framing(&mesh.positions, v);
                    renderer.render(mesh, points, &cam, &opts)
                })
                .collect::<Result<Vec<_>, _>>()
        };
    let save = |img: image::RgbaImage, name: &str| -> Result<()> {
        let path = dir.join(name);
        img.save(&path)
            .with_context(|| format!("writing {}", path.display()))
    };
    // Fig. 8: the prototype with its feature points | the target with the found ones.
    let proto_points: Vec<DVec3> = proto
        .rig
        .feature_points
        .iter()
        .map(|f| proto_framed.positions[f.vertex as usize])
        .collect();
    let found: Vec<DVec3> = result
        .feature_points
        .iter()
        .map(|p| to_target.apply(*p))
        .collect();
    let mut fig8 = views(&proto_framed, &proto_points, &[FRONT, SIDE])?;
    fig8.extend(views(&target_framed, &found, &[FRONT, SIDE])?);
    save(side_by_side(&fig8, bg), "points.png")?;
    // Fig. 9/10: morphed | target.
    let three = [FRONT, THREE_QUARTER, SIDE];
    let mut fig9 = views(&morphed_framed, &[], &three)?;
    fig9.extend(views(&target_framed, &[], &three)?);
    save(side_by_side(&fig9, bg), "views.png")?;
    // Where the fit is off: the morphed head coloured by each vertex's distance to the
    // target's surface, in mm (the target's units guessed from its height), beside the
    // target.
    let up = to_target.rotation.transpose() * DVec3::Y;
    let metres = crate::export::guess_units(target, up).0;
    let off_mm: Vec<f64> = crate::score::surface_distances(&result.morphed.positions, target)
        .into_iter()
        .map(|d| d * metres * 1000.0)
        .collect();
    let scale = ErrorScale::for_errors(&off_mm);
    let colors = error_colors(&off_mm, scale);
    let big = RenderOptions {
        width: 448,
        height: 448,
        ..opts.clone()
    };
    let mut off = Vec::new();
    for &v in &three {
        let cam = Camera::framing(&morphed_framed.positions, v);
        off.push(renderer.render_colored(&morphed_framed, Some(&colors), &[], &cam, &big)?);
    }
    for &v in &three {
        let cam = Camera::framing(&target_framed.positions, v);
        off.push(renderer.render(&target_framed, &[], &cam, &big)?);
    }
    off.push(
        error_legend(big.height, scale, "to the target")
            .map_err(|e| anyhow::anyhow!("drawing the legend: {e}"))?,
    );
    save(side_by_side(&off, bg), "error.png")?;
    // Fig. 11: the morphed face and its expressions, framed on the face: the box of the
    // 68 landmarks (brows to chin), grown by a tenth (or the feature points' box).
    let face: Vec<usize> = match &result.rig.landmarks68 {
        Some(l) => l.iter().map(|&v| v as usize).collect(),
        None => (result.rig.feature_points.iter())
            .map(|f| f.vertex as usize)
            .collect(),
    };
    let framed_on_face = |mesh: &crate::mesh::TriMesh| -> Result<image::RgbaImage> {
        let b = crate::mesh::Aabb::from_points(face.iter().map(|&i| &mesh.positions[i]))
            .context("the rig names no face vertices to frame")?;
        // The face's height (brows to chin, about its width): its depth and the box's
        // diagonal would widen the view.
        let (c, half) = (b.center(), 0.6 * b.size().y * DVec3::Y);
        let cam = Camera::framing(&[c - half, c + half], FRONT);
        Ok(renderer.render(mesh, &[], &cam, &big)?)
    };
    let mut fig11 = vec![framed_on_face(&morphed_framed)?];
    for e in &result.rig.expressions {
        let posed =
            crate::muscle::deform(&result.morphed.positions, &result.rig, &e.contractions, 1.0)?;
        let mesh = crate::mesh::TriMesh::new(posed, result.morphed.triangles.clone())
            .transformed(&to_target);
        fig11.push(framed_on_face(&mesh)?);
    }
    save(side_by_side(&fig11, bg), "expressions.png")?;
    // Fig. 7: convergence.
    let plot = convergence_plot(&result.ga.history, "GA convergence", 640, 400)
        .map_err(|e| anyhow::anyhow!("drawing the convergence plot: {e}"))?;
    save(plot, "convergence.png")?;
    Ok(())
}

/// Where a fit's prototype and target came from, for its report: their names (paths,
/// or "built-in") and how the target's axes were found.
pub(super) struct FitNames<'a> {
    pub prototype: &'a str,
    pub target: String,
    pub axes: Option<crate::mesh::FoundAxes>,
    /// What was left out of the target as stray pieces.
    pub stray: Option<StrayPieces>,
    /// What mending changed in the target.
    pub mended: crate::mesh::Mended,
    /// Seconds the command spent before the fit: reading the meshes (`read`) and
    /// laying the prototype over the target each way its shape leaves open (`axes`).
    pub before: Vec<(&'static str, f64)>,
}

/// Writes a fit's outputs into `out`, with its expressions and figures where `search`
/// asks; `names` are the prototype's and the target's for the report, whose total time
/// runs from `start` where one is given.
pub(super) fn write_fit(
    out: &Path,
    search: &SearchArgs,
    (proto, target): (&Prototype, &TriMesh),
    result: &FitResult,
    params: &FitParams,
    names: FitNames,
    start: Option<std::time::Instant>,
) -> Result<FitReport> {
    if result.target_inside_out {
        eprintln!(
            "{}: its triangles face into the surface (wound the other way round); the fit took them reversed",
            names.target
        );
    }
    if result.target_smoothed
        && let Some(r) = result.target_roughness
        && r > crate::mesh::ROUGH_ABOVE
    {
        eprintln!(
            "{}: rough for its shape (roughness {r:.1}, above {}): the dense stage matched it smoothed (--smooth-target never takes it as it is)",
            names.target,
            crate::mesh::ROUGH_ABOVE
        );
    }
    let mut rep = FitReport::new(result, params, names.prototype, &names.target);
    rep.target_axes = names.axes;
    rep.target_stray_pieces = names.stray;
    rep.target_mended = names.mended.any().then_some(names.mended);
    for (step, seconds) in names.before {
        rep.timings_s.insert(step.into(), seconds);
    }
    if let Some(start) = start {
        rep.timings_s
            .insert("total".into(), start.elapsed().as_secs_f64());
    }
    write_outputs(out, result, &rep, proto.layout.as_ref())?;
    if search.expressions {
        write_expressions(out, result, proto.layout.as_ref())?;
    }
    if search.render {
        write_figures(out, proto, target, result, params)?;
    }
    if search.gltf {
        write_glb(
            &out.join("morphed.glb"),
            "morphed",
            (&result.rig, &result.morphed, proto.layout.as_ref()),
            &search.gltf_options,
            None,
        )?;
    }
    Ok(rep)
}

/// What [`write_glb`] wrote.
pub(super) struct WrittenGlb {
    /// How many morph targets.
    pub targets: usize,
    /// How its units were found.
    pub units: String,
    /// With a clip: how far a viewer's blend lies from the exact poses at most (mesh
    /// units, mm) and at which key.
    pub blend: Option<(f64, f64, usize)>,
}

/// Writes `mesh` with `rig`'s expressions (and muscles, where asked) as morph targets
/// to the `.glb` at `path`, with `clip` (at an intensity, by a name) as its animation
/// where given.
pub(super) fn write_glb(
    path: &Path,
    name: &str,
    (rig, mesh, layout): (&crate::rig::Rig, &TriMesh, Option<&crate::mesh::ObjLayout>),
    options: &super::args::GltfArgs,
    clip: Option<(&crate::muscle::Clip, f64, &str)>,
) -> Result<WrittenGlb> {
    let mut scene = crate::export::FaceScene::from_rig(
        name,
        rig,
        mesh,
        layout,
        options.gltf_muscles,
        options.gltf_units,
    )
    .with_context(|| format!("making the glTF scene for {}", path.display()))?;
    if let Some((clip, intensity, name)) = clip {
        scene
            .animate(rig, clip, intensity, name)
            .with_context(|| format!("animating {} with {name}", path.display()))?;
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    scene.write(path)?;
    let blend = (scene.animation.as_ref()).map(|t| {
        let (most, key) = t.blend_error;
        (most, most * scene.metres_per_unit * 1000.0, key)
    });
    Ok(WrittenGlb {
        targets: scene.targets.len(),
        units: scene.units_note,
        blend,
    })
}

/// Ground truth from an ICT-style correspondence table: prototype vertex i belongs at
/// b0·T[a] + b1·T[b] + b2·T[c] of target triangle t.
pub(super) fn truth_from_correspondence(
    path: &Path,
    target: &crate::mesh::TriMesh,
    vertices: usize,
) -> Result<Vec<DVec3>> {
    Ok(correspondence_table(path, target, vertices)?.0)
}

/// The ground truth of [`truth_from_correspondence`] and each prototype vertex's
/// triangle of `target`.
pub(super) fn correspondence_table(
    path: &Path,
    target: &crate::mesh::TriMesh,
    vertices: usize,
) -> Result<(Vec<DVec3>, Vec<usize>)> {
    let mut rdr =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = vec![DVec3::NAN; vertices];
    let mut triangle = vec![usize::MAX; vertices];
    for (row, rec) in rdr.records().enumerate() {
        let rec = rec?;
        let num = |i: usize| -> Result<f64> {
            rec.get(i)
                .and_then(|v| v.trim().parse().ok())
                .with_context(|| {
                    format!(
                        "{}: line {}: column {i} is not a number",
                        path.display(),
                        row + 2
                    )
                })
        };
        let v = num(0)? as usize;
        let t = num(1)? as usize;
        if v >= vertices || t >= target.triangle_count() {
            bail!(
                "{}: line {}: vertex {v} or triangle {t} out of range",
                path.display(),
                row + 2
            );
        }
        let [a, b, c] = target.corners(t);
        out[v] = num(2)? * a + num(3)? * b + num(4)? * c;
        triangle[v] = t;
    }
    if let Some(v) = out.iter().position(|p| p.is_nan()) {
        bail!("{}: no row for prototype vertex {v}", path.display());
    }
    Ok((out, triangle))
}
