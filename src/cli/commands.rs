//! One function per subcommand: check the flags, call the library, print the result.

use std::borrow::Cow;
use std::path::Path;

use anyhow::{Context, Result, bail};
use glam::DVec3;

use super::args::{
    AnimateArgs, Cli, Command, DemoArgs, FitArgs, InspectArgs, PrototypeArgs, RenderArgs,
    RenderView, RigArgs, ScoreArgs,
};
use super::shared::{
    BUILTIN_NOTE, FitNames, LoadedTarget, WrittenGlb, axis_flags, convention, correspondence_table,
    fit_axes, fit_params, load_prototype, load_target, open_backend, write_fit, write_glb,
};
use crate::fit::{PreparedPrototype, fit};
use crate::ga::GenerationStats;
use crate::gpu::{GpuContext, GpuOptions, transform_points};
use crate::mesh::{
    Axis, AxisConvention, HeadFrame, LoadOptions, MeshError, Similarity, load_mesh, load_obj,
};
use crate::rig::Prototype;
use crate::rig::prototype::builtin_prototype;
use crate::rig::{RigOptions, read_landmarks_csv, rig_from_landmarks};

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Inspect(a) => inspect(&a),
        Command::Prototype(a) => prototype(&a),
        Command::Rig(a) => rig(&a),
        Command::Fit(a) => fit_command(&a),
        Command::Demo(a) => demo(&a),
        Command::Score(a) => score_command(&a),
        Command::Gpu => gpu(),
        Command::Bench(a) => super::bench::bench(&a),
        Command::Animate(a) => animate(&a),
        Command::Render(a) => render(&a),
        Command::Batch(a) => super::batch::batch(&a),
        Command::Sweep(a) => super::sweep::sweep(&a),
    }
}

fn fmt_v(v: DVec3) -> String {
    format!("({:.4}, {:.4}, {:.4})", v.x, v.y, v.z)
}

fn inspect(a: &InspectArgs) -> Result<()> {
    axis_flags(&a.frame)?;
    let (mesh, report) = load_mesh(
        &a.mesh,
        &LoadOptions {
            weld: !a.no_weld,
            mend: !a.no_mend,
        },
    )
    .with_context(|| format!("reading mesh {}", a.mesh.display()))?;
    let topo = mesh.check(&a.mesh)?;
    let axes = match convention(&a.frame, &mesh, &a.mesh) {
        // `inspect` runs the shape's cues alone; `fit` goes on where they stop.
        Err(e) if matches!(e.downcast_ref(), Some(MeshError::AxesUnclear { .. })) => {
            bail!(
                "{e}; `facemorph fit` decides such a mesh by laying the prototype over it each way"
            )
        }
        r => r?,
    };
    let conv = axes.convention();
    let frame = HeadFrame::fit_turned(&mesh, axes.turn, conv, &a.mesh)?;
    let b = mesh.bbox();
    let mut loops: Vec<usize> = topo.boundary_loops.iter().map(Vec::len).collect();
    let mut dihedral = topo.dihedral_angles(&mesh);
    dihedral.sort_by(|a, b| a.0.total_cmp(&b.0));
    let pct = |q: usize| {
        dihedral
            .get(dihedral.len().saturating_sub(1) * q / 100)
            .map_or(0.0, |d| d.0)
    };
    let sharpest = dihedral.last().map(|&(a, e)| {
        let [p, q] = topo.edges[e];
        (
            a,
            0.5 * (mesh.positions[p as usize] + mesh.positions[q as usize]),
        )
    });
    loops.sort_unstable_by(|x, y| y.cmp(x));
    let stray = crate::mesh::without_stray_pieces(&mesh, &a.mesh)?.map(|(_, s)| s);
    let inward = mesh.faces_inward();
    let rough = crate::mesh::roughness(&mesh, &topo);
    if a.json {
        let v = serde_json::json!({
            "mesh": a.mesh,
            "vertices": mesh.vertex_count(),
            "triangles": mesh.triangle_count(),
            "edges": topo.edges.len(),
            "components": topo.components,
            "stray_pieces": stray,
            "boundary_loops": loops,
            "euler_characteristic": topo.euler_characteristic(&mesh),
            "faces_inward": inward,
            "roughness": rough,
            "dihedral_deg": {"median": pct(50), "p95": pct(95), "max": sharpest.map(|s| s.0)},
            "bbox": {"min": b.min.to_array(), "max": b.max.to_array(), "size": b.size().to_array()},
            "load": {
                "file_vertices": report.file_vertices,
                "welded_vertices": report.welded_vertices,
                "unreferenced_vertices": report.unreferenced_vertices,
                "polygons_triangulated": report.polygons_triangulated,
                "zero_area_triangles": report.zero_area_triangles,
                "repeated_triangles": report.repeated_triangles,
                "mended": report.mended,
            },
            "frame": frame,
            "axes": axes,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    let t = frame.to_frame;
    println!("mesh         {}", a.mesh.display());
    println!(
        "vertices     {} (file {}, welded {}, unreferenced {})",
        mesh.vertex_count(),
        report.file_vertices,
        report.welded_vertices,
        report.unreferenced_vertices
    );
    println!(
        "triangles    {} (polygons triangulated {}, zero-area {}, repeated and dropped {})",
        mesh.triangle_count(),
        report.polygons_triangulated,
        report.zero_area_triangles,
        report.repeated_triangles
    );
    if report.mended.any() {
        println!(
            "mended       {} (as `fit` reads a target; the file fails the surface checks as it is)",
            report.mended
        );
    }
    println!("edges        {}", topo.edges.len());
    match stray {
        Some(s) => println!(
            "components   {} ({} stray: under {}% of the largest's area and apart from it, {} triangles; `fit` leaves them out)",
            topo.components,
            s.pieces,
            100.0 * crate::mesh::STRAY_PIECE_SHARE,
            s.triangles
        ),
        None => println!("components   {}", topo.components),
    }
    if loops.is_empty() {
        println!("boundaries   none (closed surface)");
    } else {
        let sizes: Vec<String> = loops.iter().map(|n| n.to_string()).collect();
        println!(
            "boundaries   {} loops, edges per loop: {}",
            loops.len(),
            sizes.join(", ")
        );
    }
    println!("euler        {}", topo.euler_characteristic(&mesh));
    if inward {
        println!(
            "facing       inward: the triangles are wound the other way round (a fit takes them reversed)"
        );
    }
    if let Some(r) = rough {
        let above = crate::mesh::ROUGH_ABOVE;
        if r > above {
            println!(
                "roughness    {r:.1}: speckled for its shape (above {above}; a fit matches it smoothed)"
            );
        } else {
            println!("roughness    {r:.1} (a fit smooths a target above {above})");
        }
    }
    if let Some((a, at)) = sharpest {
        println!(
            "dihedral     median {:.1}°, p95 {:.1}°, max {a:.1}° at {}",
            pct(50),
            pct(95),
            fmt_v(at)
        );
    }
    println!(
        "bbox         min {}  max {}  size {}",
        fmt_v(b.min),
        fmt_v(b.max),
        fmt_v(b.size())
    );
    if let Some(turn) = &axes.turn {
        println!(
            "turned       its own axes are up to {:.1}° from the file's, so it is stood upright by them first; up and front are the turned mesh's",
            turn.off_axes_deg
        );
    }
    println!(
        "frame        up {}, front {} ({}); scale {:.6} (height {:.4} -> {}), translation {}",
        conv.up,
        conv.front,
        axes.how,
        t.scale,
        crate::mesh::REFERENCE_HEIGHT / t.scale,
        crate::mesh::REFERENCE_HEIGHT,
        fmt_v(t.translation)
    );
    if let Some(e) = &axes.evidence {
        // Each detected cue's winner against its runner-up (NaN where the axis was
        // given), so a user can see how close a call was.
        let cue = |by: &str, r: f64| match (by, r) {
            (_, r) if r.is_nan() => "given".to_string(),
            ("", r) => format!("x{r:.2}"),
            (by, r) if r >= 1e9 => format!("by {by}, nothing at the other end"),
            (by, r) => format!("by {by} x{r:.2}"),
        };
        println!(
            "cues         height {}; bottom {}; left-right symmetry {}; back {}",
            cue("", e.height_ratio),
            cue(&e.bottom_by, e.bottom_ratio),
            cue("", e.symmetry_ratio),
            cue(&e.back_by, e.back_ratio)
        );
    }
    Ok(())
}

fn prototype(a: &PrototypeArgs) -> Result<()> {
    let proto = builtin_prototype();
    let rig_path = proto
        .save(&a.out, &a.stem)
        .with_context(|| format!("writing the prototype into {}", a.out.display()))?;
    let detected = proto
        .rig
        .feature_points
        .iter()
        .filter(|f| f.detect.is_some())
        .count();
    println!(
        "wrote {} ({} vertices, {} triangles) and {} ({} feature points, {} detected; {} regions; {} tags)",
        a.out.join(format!("{}.obj", a.stem)).display(),
        proto.mesh.vertex_count(),
        proto.mesh.triangle_count(),
        rig_path.display(),
        proto.rig.feature_points.len(),
        detected,
        proto.rig.regions.len(),
        proto.rig.tags.len()
    );
    Ok(())
}

fn rig(a: &RigArgs) -> Result<()> {
    axis_flags(&a.frame)?;
    let (mesh, _) = load_obj(&a.mesh, &LoadOptions::default())
        .with_context(|| format!("reading mesh {}", a.mesh.display()))?;
    let axes = convention(&a.frame, &mesh, &a.mesh)?;
    let landmarks = read_landmarks_csv(&a.landmarks, &a.vertex_column)?;
    let out_dir = a
        .out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let mesh_abs = a
        .mesh
        .canonicalize()
        .with_context(|| format!("resolving {}", a.mesh.display()))?;
    let dir_abs = out_dir.canonicalize()?;
    let rel = pathdiff::diff_paths(&mesh_abs, &dir_abs).unwrap_or(mesh_abs.clone());
    let Some(rel) = rel.to_str() else {
        bail!("the mesh path {} is not valid UTF-8", rel.display());
    };
    let rig = rig_from_landmarks(
        &mesh,
        &landmarks,
        &RigOptions {
            convention: axes.convention(),
            turn: axes.turn,
        },
        rel,
    )
    .with_context(|| {
        format!(
            "rigging {} from {}",
            a.mesh.display(),
            a.landmarks.display()
        )
    })?;
    rig.save(&a.out)?;
    let detected: Vec<&str> = rig
        .feature_points
        .iter()
        .filter(|f| f.detect.is_some())
        .map(|f| f.name.as_str())
        .collect();
    println!(
        "wrote {}: {} feature points ({} detected: {}), {} regions, {} tags",
        a.out.display(),
        rig.feature_points.len(),
        detected.len(),
        detected.join(", "),
        rig.regions.len(),
        rig.tags.len()
    );
    Ok(())
}

fn gpu() -> Result<()> {
    let ctx = GpuContext::new(&GpuOptions::default())?;
    println!("adapter      {}", ctx.describe());
    println!(
        "storage      {} MiB per binding",
        ctx.max_storage_binding() >> 20
    );
    let yes = |b: bool| if b { "yes" } else { "no" };
    println!(
        "features     timestamps {}, subgroups {} ({}–{} lanes)",
        yes(ctx.has_timestamps()),
        yes(ctx.has_subgroups(1)),
        ctx.info.subgroup_min_size,
        ctx.info.subgroup_max_size
    );
    let s = Similarity {
        rotation: AxisConvention::new(Axis::PosZ, Axis::NegY)?.rotation(),
        scale: 2.5,
        translation: DVec3::new(1.0, -2.0, 3.0),
    };
    let points: Vec<[f32; 3]> = (0..10_000)
        .map(|i| {
            let t = i as f32 * 0.01;
            [t.sin() * 10.0, t.cos() * 5.0, t]
        })
        .collect();
    let gpu = transform_points(&ctx, &points, &s)?;
    let worst = points
        .iter()
        .zip(&gpu)
        .map(|(p, g)| {
            let c = s.apply(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            (c - DVec3::new(g[0] as f64, g[1] as f64, g[2] as f64)).length()
        })
        .fold(0.0, f64::max);
    println!(
        "check        transform_points on {} points: max |GPU - CPU| = {worst:.2e}",
        points.len()
    );
    if worst > 1e-3 {
        bail!("the GPU result differs from the CPU by {worst}");
    }
    Ok(())
}

/// A progress bar on a terminal (generation, best E, mean E, elapsed); nothing when
/// stdout is not one.
fn progress(generations: usize) -> impl FnMut(&GenerationStats) {
    use std::io::IsTerminal;
    let bar = std::io::stdout().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(generations as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} gen {pos}/{len}  {msg}  [{elapsed}]")
                .expect("a valid template"),
        );
        b
    });
    move |g: &GenerationStats| {
        if let Some(b) = &bar {
            b.set_position(g.generation as u64);
            b.set_message(format!("best E {:.4}  mean E {:.4}", g.best, g.mean));
            if g.generation as u64 >= b.length().unwrap_or(0) {
                b.finish_and_clear();
            }
        }
    }
}

fn render(a: &RenderArgs) -> Result<()> {
    use crate::render::{Camera, RenderOptions, Renderer, side_by_side};
    let rig = match &a.rig {
        Some(r) => {
            Some(Prototype::load(r).with_context(|| format!("loading rig {}", r.display()))?)
        }
        None => None,
    };
    let ctx = std::sync::Arc::new(GpuContext::new(&GpuOptions::default())?);
    let renderer = Renderer::new(ctx)?;
    let opts = RenderOptions {
        width: a.size,
        height: a.size,
        shading: a.shading,
        ..Default::default()
    };
    let mut images = Vec::new();
    for path in &a.meshes {
        let (mesh, _) = load_mesh(path, &LoadOptions::target())
            .with_context(|| format!("reading mesh {}", path.display()))?;
        // Each mesh in its own axes (given, or found from its shape).
        let turn = Similarity {
            rotation: convention(&a.frame, &mesh, path)?.rotation(),
            ..Similarity::IDENTITY
        };
        let framed = mesh.transformed(&turn);
        let dots: Vec<DVec3> = match &rig {
            Some(p) if p.rig.vertex_count != mesh.vertex_count() => bail!(
                "the rig is for a mesh of {} vertices, {} has {}",
                p.rig.vertex_count,
                path.display(),
                mesh.vertex_count()
            ),
            Some(p) => p
                .rig
                .feature_points
                .iter()
                .map(|f| framed.positions[f.vertex as usize])
                .collect(),
            None => Vec::new(),
        };
        for v in &a.views {
            let view = match v {
                RenderView::Front => crate::render::FRONT,
                RenderView::ThreeQuarter => crate::render::THREE_QUARTER,
                RenderView::Side => crate::render::SIDE,
            };
            let cam = Camera::framing(&framed.positions, view);
            images.push(renderer.render(&framed, &dots, &cam, &opts)?);
        }
    }
    let out = side_by_side(&images, opts.background);
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    out.save(&a.out)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!(
        "wrote {}: {} mesh(es) x {} view(s), {}x{} each",
        a.out.display(),
        a.meshes.len(),
        a.views.len(),
        a.size,
        a.size
    );
    Ok(())
}

/// The expression `spec` names: one of the rig's, or a JSON file of contractions.
fn load_expression(rig: &crate::rig::Rig, spec: &str) -> Result<crate::rig::Expression> {
    if let Ok(e) = crate::muscle::expression(rig, spec) {
        return Ok(e.clone());
    }
    let path = Path::new(spec);
    if !path.exists() {
        let e = crate::muscle::expression(rig, spec).unwrap_err();
        bail!("{e}; nor is there a file named {spec}");
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| {
        format!(
            "reading {} as an expression ({{\"name\": ..., \"contractions\": {{muscle: 0..1}}}})",
            path.display()
        )
    })
}

fn animate(a: &AnimateArgs) -> Result<()> {
    let proto =
        Prototype::load(&a.rig).with_context(|| format!("loading rig {}", a.rig.display()))?;
    if !(0.0..=1.0).contains(&a.intensity) {
        bail!("--intensity is {}: it must lie in 0..1", a.intensity);
    }
    let clip = match &a.clip {
        Some(path) => {
            let clip = crate::muscle::Clip::read(path, &proto.rig)
                .with_context(|| format!("reading the clip {}", path.display()))?;
            let name = path
                .file_stem()
                .map_or("clip".into(), |s| s.to_string_lossy());
            Some((clip, name.into_owned()))
        }
        None => None,
    };
    // The frames' times, checked before anything is written.
    let frames = match (&clip, &a.frames) {
        (Some((c, _)), Some(dir)) => Some((dir, frame_times(c, a.fps)?)),
        _ => None,
    };
    if let Some(path) = &a.gltf {
        let name = a
            .rig
            .file_stem()
            .map_or("face".into(), |s| s.to_string_lossy());
        let WrittenGlb {
            targets,
            units,
            blend,
        } = write_glb(
            path,
            &name,
            (&proto.rig, &proto.mesh, proto.layout.as_ref()),
            &a.gltf_options,
            clip.as_ref().map(|(c, n)| (c, a.intensity, n.as_str())),
        )?;
        let animated = clip.as_ref().map_or(String::new(), |(c, n)| {
            format!(
                " and the clip '{n}' ({} keyframes over {:.3} s)",
                c.times.len(),
                c.duration()
            )
        });
        println!(
            "wrote {}: the face, {targets} morph targets{animated} ({units})",
            path.display()
        );
        if let (Some((most, mm, key)), Some((clip, _))) = (blend, &clip) {
            println!(
                "a viewer's linear blend of the clip lies within {most:.4} mesh units ({mm:.2} mm) \
                 of the exact pose at every key, the most at key {key} ({} s): blended, the jaw's \
                 and eyelids' turns take a chord; --frames writes the exact poses",
                clip.times[key]
            );
        }
    }
    if let (Some((clip, name)), Some((dir, times))) = (&clip, &frames) {
        write_frames(dir, &proto, (clip, name), times, a.fps, a.intensity)?;
    }
    let (Some(expression), Some(out)) = (&a.expression, &a.out) else {
        return Ok(());
    };
    let e = load_expression(&proto.rig, expression)?;
    let posed = crate::muscle::deform(
        &proto.mesh.positions,
        &proto.rig,
        &e.contractions,
        a.intensity,
    )
    .with_context(|| format!("posing {} with {}", a.rig.display(), e.name))?;
    let moved = posed
        .iter()
        .zip(&proto.mesh.positions)
        .filter(|(p, q)| p != q)
        .count();
    let most = posed
        .iter()
        .zip(&proto.mesh.positions)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f64::max);
    let mesh = crate::mesh::TriMesh::new(posed, proto.mesh.triangles.clone());
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    crate::mesh::write_prototype_obj(
        out,
        &mesh,
        proto.layout.as_ref(),
        &[&format!(
            "facemorph animate: {} at intensity {}",
            e.name, a.intensity
        )],
    )?;
    println!(
        "wrote {}: {} at intensity {} moved {moved} vertices, the most by {most:.4} (mesh units)",
        out.display(),
        e.name,
        a.intensity
    );
    Ok(())
}

/// The times of `--frames`' frames: the keys', or every 1/`fps` seconds from 0 to the
/// last key.
fn frame_times(clip: &crate::muscle::Clip, fps: Option<f64>) -> Result<Vec<f64>> {
    /// More frames than a clip at 120 fps for half an hour is a slip of the rate.
    const MOST_FRAMES: f64 = 216_000.0;
    let Some(f) = fps else {
        return Ok(clip.times.clone());
    };
    let count = (clip.duration() * f + 1e-9).floor() + 1.0;
    if !(f.is_finite() && f > 0.0) || count > MOST_FRAMES {
        bail!(
            "--fps {f}: give a rate above 0 that makes at most {MOST_FRAMES} frames of the \
             clip's {} s",
            clip.duration()
        );
    }
    Ok((0..count as usize).map(|i| i as f64 / f).collect())
}

/// One OBJ in `dir` for each of `times` (`clip`'s keys, or a frame every 1/`fps`
/// seconds), each posed exactly by [`crate::muscle::deform`]; a progress bar on a
/// terminal.
fn write_frames(
    dir: &Path,
    proto: &Prototype,
    (clip, name): (&crate::muscle::Clip, &str),
    times: &[f64],
    fps: Option<f64>,
    intensity: f64,
) -> Result<()> {
    use std::io::IsTerminal;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let width = times.len().saturating_sub(1).to_string().len().max(4);
    let bar = std::io::stdout()
        .is_terminal()
        .then(|| indicatif::ProgressBar::new(times.len() as u64));
    for (k, time) in times.iter().enumerate() {
        if let Some(b) = &bar {
            b.set_position(k as u64);
        }
        let contractions = match fps {
            None => clip.contractions(&proto.rig, k),
            Some(_) => clip.contractions_of(&proto.rig, &clip.values_at(*time)),
        };
        let posed =
            crate::muscle::deform(&proto.mesh.positions, &proto.rig, &contractions, intensity)
                .with_context(|| format!("posing keyframe {k} of {name}"))?;
        let mesh = crate::mesh::TriMesh::new(posed, proto.mesh.triangles.clone());
        let path = dir.join(format!("frame_{k:0width$}.obj"));
        crate::mesh::write_prototype_obj(
            &path,
            &mesh,
            proto.layout.as_ref(),
            &[&format!(
                "facemorph animate: {name}, frame {k} at {time} s, intensity {intensity}"
            )],
        )?;
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let rate = fps.map_or("one a key".to_string(), |f| format!("{f} a second"));
    println!(
        "wrote {} frames of '{name}' ({rate}) to {} (frame_{:0width$}.obj ... frame_{:0width$}.obj)",
        times.len(),
        dir.display(),
        0,
        times.len() - 1
    );
    Ok(())
}

fn fit_command(a: &FitArgs) -> Result<()> {
    let start = std::time::Instant::now();
    axis_flags(&a.frame)?;
    // Said before the fit, not after it, when the outputs cannot be written.
    if a.out.exists() && !a.out.is_dir() {
        bail!(
            "--out {}: a file is there, not a folder (the outputs go into a folder, made where missing)",
            a.out.display()
        );
    }
    let (proto, proto_name) = load_prototype(a.prototype.as_deref())?;
    let LoadedTarget {
        mesh: target,
        stray,
        mended,
        ..
    } = load_target(&a.target, a.keep_stray_pieces)?;
    let t_read = start.elapsed().as_secs_f64();
    let axes = fit_axes(&a.frame, &target, &a.target, || {
        Ok(Cow::Owned(PreparedPrototype::new(
            &proto,
            Default::default(),
        )?))
    })?;
    let t_axes = start.elapsed().as_secs_f64() - t_read;
    if axes.how != "given" {
        eprintln!(
            "axes: up {}, front {} ({}; --up and --front fix them)",
            axes.up, axes.front, axes.how
        );
    }
    let mut params = fit_params(&a.search, axes.convention())?;
    params.target_turn = axes.turn;
    let backend = open_backend(&a.search)?;
    let result = fit(
        &proto,
        &target,
        &params,
        &backend,
        &mut progress(params.ga.generations),
    )
    .with_context(|| format!("fitting {}", a.target.display()))?;
    let names = FitNames {
        prototype: proto_name.as_str(),
        target: a.target.display().to_string(),
        axes: Some(axes),
        stray,
        mended,
        before: vec![("read", t_read), ("axes", t_axes)],
    };
    let rep = write_fit(
        &a.out,
        &a.search,
        (&proto, &target),
        &result,
        &params,
        names,
        Some(start),
    )?;
    println!(
        "fitted {} in {:.1} s: E {:.4} -> {:.4} after {} generations ({} evaluations, stopped on {:?}); outputs in {}",
        a.target.display(),
        start.elapsed().as_secs_f64(),
        result.error_e.0,
        result.error_e.1,
        rep.generations,
        result.ga.evaluations,
        result.ga.stop,
        a.out.display()
    );
    println!("reach: {}", result.reach);
    if let Some(retry) = result.reach_retry {
        println!("reach pulls: {retry}");
    }
    if let Some(jaw) = result.jaw {
        println!("jaw: {jaw}");
    }
    if let Some(template) = &result.template {
        println!("template: {template}");
    }
    if let Some(eyes) = &result.eyes {
        println!("eyes: {eyes}");
    }
    if let Some(m) = result.mirrored {
        println!(
            "mirrored: {} vertices the scan lacks on one side taken from the other's mirror image ({} wholly; the fit symmetric to {:.3} breadths rms where the scan has both sides; --mirror-missing never keeps them as fitted)",
            m.vertices, m.wholly, m.plane_rms
        );
    }
    if a.prototype.is_none() {
        eprintln!("{BUILTIN_NOTE}");
    }
    Ok(())
}

fn demo(a: &DemoArgs) -> Result<()> {
    use crate::synthetic::{Warp, synthetic_target};
    let start = std::time::Instant::now();
    let params = fit_params(&a.search, AxisConvention::default())?;
    let proto = builtin_prototype();
    let synth = synthetic_target(&proto.mesh, &Warp::default(), &Similarity::IDENTITY);
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    crate::mesh::write_obj(
        &a.out.join("target.obj"),
        &synth.mesh,
        &["facemorph demo target: the built-in head remeshed and warped"],
    )?;
    let backend = open_backend(&a.search)?;
    let result = fit(
        &proto,
        &synth.mesh,
        &params,
        &backend,
        &mut progress(params.ga.generations),
    )?;
    let names = FitNames {
        prototype: "built-in",
        target: "demo target (built-in head remeshed and warped)".into(),
        axes: None,
        stray: None,
        mended: crate::mesh::Mended::default(),
        before: Vec::new(),
    };
    let rep = write_fit(
        &a.out,
        &a.search,
        (&proto, &synth.mesh),
        &result,
        &params,
        names,
        Some(start),
    )?;
    let face = proto
        .rig
        .region_mask("face")
        .expect("the built-in rig has a face region");
    let lm = proto.rig.landmarks68.clone();
    let score = |m: &[DVec3]| {
        crate::score::score(m, &synth.ground_truth, &face, lm.as_deref(), &synth.mesh)
    };
    // Baselines: the prototype as framed, and the RBF from the detected points only.
    let unchanged = &result.placed_prototype;
    let detected_only = &result.initial_morph;
    println!(
        "demo: the built-in head fitted onto a remeshed, warped copy of itself ({} vertices); outputs in {}",
        synth.mesh.vertex_count(),
        a.out.display()
    );
    println!(
        "{:<28} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "correspondence error (mm)", "face mean", "face p95", "all mean", "landmarks", "surface"
    );
    let mut rows = vec![
        ("prototype unchanged", unchanged),
        ("RBF, detected points only", detected_only),
        ("GA fit (RBF of its points)", &result.ga_morph),
    ];
    if !result.dense_steps.is_empty() {
        rows.push(("dense stage (the answer)", &result.morphed.positions));
    }
    for (name, m) in rows {
        let s = score(m);
        println!(
            "{:<28} {:>10.2} {:>10.2} {:>10.2} {:>10.2} {:>10.2}",
            name,
            10.0 * s.face_mean,
            10.0 * s.face_p95,
            10.0 * s.all_mean,
            10.0 * s.landmark_mean.unwrap_or(f64::NAN),
            10.0 * s.surface_mean
        );
    }
    println!(
        "GA from {} points: E {:.4} -> {:.4} in {} generations{}; {:.1} s",
        serde_json::to_value(result.start)?.as_str().unwrap_or("?"),
        result.error_e.0,
        result.error_e.1,
        rep.generations,
        if result.kept_start {
            " (nothing better than the start)"
        } else {
            ""
        },
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `score`'s reach: the share of the target within this distance of the morphed face.
const REACH_MM: f64 = 3.0;
/// How near the target a vertex's true place must lie for `score` to count it covered:
/// over the held-out noise's 0.4 mm (five standard deviations), under a hole's radius.
const COVERED_MM: f64 = 2.0;

fn score_command(a: &ScoreArgs) -> Result<()> {
    let (proto, _) = load_prototype(a.prototype.as_deref())?;
    let (morphed, _) = load_mesh(
        &a.morphed,
        &LoadOptions {
            weld: false,
            ..LoadOptions::default()
        },
    )
    .with_context(|| format!("reading {}", a.morphed.display()))?;
    // The surface the fit saw: without stray pieces, unless kept.
    let loaded = load_target(&a.target, a.keep_stray_pieces)?;
    let target = &loaded.mesh;
    let n = proto.mesh.vertex_count();
    if morphed.vertex_count() != n {
        bail!(
            "{} has {} vertices but the prototype has {n}: it is not a morph of this prototype",
            a.morphed.display(),
            morphed.vertex_count()
        );
    }
    let mut face_part: Option<Vec<bool>> = None;
    let truth = match (&a.ground_truth, &a.correspondence) {
        (Some(g), None) => {
            let (gt, _) = load_mesh(
                g,
                &LoadOptions {
                    weld: false,
                    ..LoadOptions::default()
                },
            )
            .with_context(|| format!("reading {}", g.display()))?;
            if gt.vertex_count() != n {
                bail!(
                    "{} has {} vertices, the prototype {n}",
                    g.display(),
                    gt.vertex_count()
                );
            }
            gt.positions
        }
        (None, Some(c)) => {
            let truth_mesh = match &a.truth_mesh {
                Some(p) => {
                    load_mesh(
                        p,
                        &LoadOptions {
                            weld: false,
                            ..LoadOptions::default()
                        },
                    )
                    .with_context(|| format!("reading {}", p.display()))?
                    .0
                }
                // The correspondence indexes the file's own triangles.
                None => loaded.as_read()?.clone(),
            };
            let (truth, tri) = correspondence_table(c, &truth_mesh, n)?;
            if let Some(limit) = a.face_part_vertices {
                face_part = Some(
                    tri.iter()
                        .map(|&t| truth_mesh.triangles[t].iter().all(|&v| v < limit))
                        .collect(),
                );
            }
            truth
        }
        _ => bail!("give the ground truth with --ground-truth OBJ or --correspondence CSV"),
    };
    let face = proto
        .rig
        .region_mask("face")
        .context("the prototype rig has no face region")?;
    let s = crate::score::score(
        &morphed.positions,
        &truth,
        &face,
        proto.rig.landmarks68.as_deref(),
        target,
    );
    let regions = crate::score::region_errors(&morphed.positions, &truth, &proto.rig);
    let part = (face_part.as_ref())
        .map(|f| crate::score::score(&morphed.positions, &truth, f, None, target));
    let mm = |x: f64| x * a.mm_per_unit;
    // What the target covers: of a partial scan, the part it shows.
    let truth_to_target = crate::score::surface_distances(&truth, target);
    // Its means in mm.
    let coverage = |set: &[bool]| {
        let c = crate::score::coverage(
            &morphed.positions,
            &truth,
            set,
            &truth_to_target,
            COVERED_MM / a.mm_per_unit,
        );
        crate::score::Coverage {
            covered_mean: mm(c.covered_mean),
            uncovered_mean: mm(c.uncovered_mean),
            ..c
        }
    };
    let all_coverage = coverage(&vec![true; n]);
    let part_coverage = face_part.as_deref().map(coverage);
    let coverage_json = |c: &crate::score::Coverage| {
        serde_json::json!({"covered": c.covered, "total": c.total,
            "covered_mean_mm": c.covered_mean, "uncovered_mean_mm": c.uncovered_mean})
    };
    // How much of the target the morphed face reaches, within 3 mm.
    let reach = crate::fit::reach(&morphed, target, REACH_MM / a.mm_per_unit)
        .with_context(|| format!("{} is not a surface", a.morphed.display()))?;
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "face_mean_mm": mm(s.face_mean), "face_p95_mm": mm(s.face_p95),
                "all_mean_mm": mm(s.all_mean), "all_p95_mm": mm(s.all_p95),
                "landmark_mean_mm": s.landmark_mean.map(mm), "surface_mean_mm": mm(s.surface_mean),
                "face_part_mean_mm": part.map(|p| mm(p.face_mean)), "face_part_p95_mm": part.map(|p| mm(p.face_p95)),
                "region_mean_mm": regions.iter().map(|(n, e)| (n.clone(), serde_json::json!(mm(*e)))).collect::<serde_json::Map<_, _>>(),
                "reach_within_3mm": reach.within, "reach_p99_mm": mm(reach.p99),
                "covered_within_mm": COVERED_MM, "all_coverage": coverage_json(&all_coverage),
                "face_part_coverage": part_coverage.as_ref().map(coverage_json),
                "target_stray_pieces": loaded.stray,
            })
        );
    } else {
        println!(
            "face mean {:.2} mm, face p95 {:.2} mm, all mean {:.2} mm, all p95 {:.2} mm, landmarks {:.2} mm, surface {:.2} mm",
            mm(s.face_mean),
            mm(s.face_p95),
            mm(s.all_mean),
            mm(s.all_p95),
            s.landmark_mean.map_or(f64::NAN, mm),
            mm(s.surface_mean)
        );
        if let Some(p) = part {
            println!(
                "face part (first {} truth vertices) mean {:.2} mm, p95 {:.2} mm",
                a.face_part_vertices.unwrap_or_default(),
                mm(p.face_mean),
                mm(p.face_p95)
            );
        }
        for (what, c) in [
            ("face part", part_coverage.as_ref()),
            ("whole head", Some(&all_coverage)),
        ] {
            let Some(c) = c.filter(|c| c.covered != c.total) else {
                continue;
            };
            println!(
                "{what}: the target covers {} of {} vertices (their truth within {COVERED_MM} mm of it): those {:.2} mm, the rest {:.2} mm",
                c.covered, c.total, c.covered_mean, c.uncovered_mean
            );
        }
        let parts: Vec<String> = regions
            .iter()
            .map(|(n, e)| format!("{n} {:.2}", mm(*e)))
            .collect();
        println!("by region (mean mm): {}", parts.join(", "));
        println!(
            "reach: {:.1}% of the target within {REACH_MM} mm of the morphed face, 99% within {:.2} mm",
            100.0 * reach.within,
            mm(reach.p99)
        );
    }
    Ok(())
}
