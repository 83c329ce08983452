//! One function per subcommand: check the flags, call the library, print the result.

use std::path::Path;

use anyhow::{Context, Result, bail};
use glam::DVec3;

use super::args::{Cli, Command, FrameArgs, InspectArgs, PrototypeArgs, RigArgs};
use crate::gpu::{GpuContext, GpuOptions, transform_points};
use crate::mesh::{Axis, AxisConvention, HeadFrame, LoadOptions, Similarity, load_obj};
use crate::rig::prototype::builtin_prototype;
use crate::rig::{RigOptions, read_landmarks_csv, rig_from_landmarks};

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Inspect(a) => inspect(&a),
        Command::Prototype(a) => prototype(&a),
        Command::Rig(a) => rig(&a),
        Command::Gpu => gpu(),
    }
}

fn convention(f: &FrameArgs) -> Result<AxisConvention> {
    let up: Axis = f.up.parse().context("--up")?;
    let front: Axis = f.front.parse().context("--front")?;
    Ok(AxisConvention::new(up, front)?)
}

fn fmt_v(v: DVec3) -> String {
    format!("({:.4}, {:.4}, {:.4})", v.x, v.y, v.z)
}

fn inspect(a: &InspectArgs) -> Result<()> {
    let conv = convention(&a.frame)?;
    let (mesh, report) = load_obj(&a.mesh, &LoadOptions { weld: !a.no_weld })
        .with_context(|| format!("reading mesh {}", a.mesh.display()))?;
    let topo = mesh.check(&a.mesh)?;
    let frame = HeadFrame::fit(&mesh, conv, &a.mesh)?;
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
    if a.json {
        let v = serde_json::json!({
            "mesh": a.mesh,
            "vertices": mesh.vertex_count(),
            "triangles": mesh.triangle_count(),
            "edges": topo.edges.len(),
            "components": topo.components,
            "boundary_loops": loops,
            "euler_characteristic": topo.euler_characteristic(&mesh),
            "dihedral_deg": {"median": pct(50), "p95": pct(95), "max": sharpest.map(|s| s.0)},
            "bbox": {"min": b.min.to_array(), "max": b.max.to_array(), "size": b.size().to_array()},
            "load": {
                "file_vertices": report.file_vertices,
                "welded_vertices": report.welded_vertices,
                "unreferenced_vertices": report.unreferenced_vertices,
                "polygons_triangulated": report.polygons_triangulated,
                "zero_area_triangles": report.zero_area_triangles,
            },
            "frame": frame,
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
        "triangles    {} (polygons triangulated {}, zero-area {})",
        mesh.triangle_count(),
        report.polygons_triangulated,
        report.zero_area_triangles
    );
    println!("edges        {}", topo.edges.len());
    println!("components   {}", topo.components);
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
    println!(
        "frame        up {}, front {}; scale {:.6} (height {:.4} -> {}), translation {}",
        conv.up,
        conv.front,
        t.scale,
        b.size().dot(conv.up.vector().abs()),
        crate::mesh::REFERENCE_HEIGHT,
        fmt_v(t.translation)
    );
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
    let conv = convention(&a.frame)?;
    let (mesh, _) = load_obj(&a.mesh, &LoadOptions::default())
        .with_context(|| format!("reading mesh {}", a.mesh.display()))?;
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
    let rig = rig_from_landmarks(&mesh, &landmarks, &RigOptions { convention: conv }, rel)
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
