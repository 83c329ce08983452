//! Step 3: do the transferred muscles move a fitted face the way the real face moves?
//! Poses the morphed face of a `facemorph fit` onto an ICT identity target with our
//! expressions and compares the landmarks' motion, by direction, with the target posed
//! by ICT's own expression shapes (ARKit blendshapes): happiness against
//! mouthSmile_L + mouthSmile_R, sadness against mouthFrown_L/R + browInnerUp_L/R, the
//! jaw tag against jawOpen, and both blinks against eyeBlink_L + eyeBlink_R. Prints the
//! mean cosine per landmark group, and how far ours move against ICT's. Writes the
//! target with its eyes closed by ICT (`FIT_DIR/ict_eyeBlink.obj`), so that
//! `facemorph score` can set our blink beside ICT's vertex by vertex.
//!
//! `cargo run --release --example 03_ict_expressions -- FIT_DIR ICT_DIR identity_00`
//! where FIT_DIR holds `rig.json` and `morphed.obj` from
//! `facemorph fit --prototype ICT_RIG --target ICT_DIR/targets/identity_00.obj --out FIT_DIR`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, ensure};
use facemorph::mesh::{LoadOptions, load_obj};
use facemorph::muscle::{deform, expression};
use facemorph::rig::Prototype;
use glam::DVec3;

/// Landmarks that move less than this (cm) on either face are left out.
const MIN_MOTION: f64 = 0.03;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    ensure!(
        args.len() == 3,
        "usage: 03_ict_expressions FIT_DIR ICT_DIR TARGET_NAME"
    );
    let (fit_dir, ict) = (PathBuf::from(&args[0]), PathBuf::from(&args[1]));
    let fitted = Prototype::load(&fit_dir.join("rig.json"))?;
    let (target, _) = load_obj(
        &ict.join("targets").join(format!("{}.obj", args[2])),
        &LoadOptions::default(),
    )?;
    let modes: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ict.join("modes.json"))?)?;
    let names: Vec<String> = modes["expression_modes"]["names"]
        .as_array()
        .context("modes.json: expression_modes.names")?
        .iter()
        .map(|v| v.as_str().unwrap_or_default().to_string())
        .collect();
    let raw = std::fs::read(ict.join("expression_modes.f32"))?;
    let nv = target.vertex_count();
    ensure!(
        raw.len() == names.len() * nv * 12,
        "expression_modes.f32 has the wrong size"
    );
    let delta = |name: &str, v: usize| -> DVec3 {
        let m = names
            .iter()
            .position(|n| n == name)
            .expect("an ICT expression");
        let at = |c: usize| {
            let i = ((m * nv + v) * 3 + c) * 4;
            f32::from_le_bytes(raw[i..i + 4].try_into().expect("4 bytes")) as f64
        };
        DVec3::new(at(0), at(1), at(2))
    };
    // Landmark → (group, target vertex, prototype vertex).
    let mut landmarks = Vec::new();
    for rec in csv::Reader::from_path(ict.join("landmarks68.csv"))?.records() {
        let r = rec?;
        landmarks.push((
            r[1].to_string(),
            r[2].parse::<usize>()?,
            r[3].parse::<usize>()?,
        ));
    }
    let closed = facemorph::mesh::TriMesh::new(
        (0..nv)
            .map(|v| target.positions[v] + delta("eyeBlink_L", v) + delta("eyeBlink_R", v))
            .collect(),
        target.triangles.clone(),
    );
    let closed_path = fit_dir.join("ict_eyeBlink.obj");
    facemorph::mesh::write_obj(
        &closed_path,
        &closed,
        &[&format!(
            "{} with ICT's eyeBlink_L and eyeBlink_R at 1",
            args[2]
        )],
    )?;
    println!("wrote {}", closed_path.display());
    let rest = &fitted.mesh.positions;
    let jaw: BTreeMap<String, f64> = [("jaw".to_string(), 1.0)].into_iter().collect();
    let blink: BTreeMap<String, f64> = [
        ("blink_left".to_string(), 1.0),
        ("blink_right".to_string(), 1.0),
    ]
    .into_iter()
    .collect();
    let cases: [(&str, BTreeMap<String, f64>, &[&str]); 4] = [
        (
            "happiness vs mouthSmile_L+R",
            expression(&fitted.rig, "happiness")?.contractions.clone(),
            &["mouthSmile_L", "mouthSmile_R"],
        ),
        (
            "sadness vs mouthFrown_L+R, browInnerUp_L+R",
            expression(&fitted.rig, "sadness")?.contractions.clone(),
            &[
                "mouthFrown_L",
                "mouthFrown_R",
                "browInnerUp_L",
                "browInnerUp_R",
            ],
        ),
        ("jaw vs jawOpen", jaw, &["jawOpen"]),
        (
            "blinks vs eyeBlink_L+R",
            blink,
            &["eyeBlink_L", "eyeBlink_R"],
        ),
    ];
    for (title, contractions, ict_shapes) in cases {
        let posed = deform(rest, &fitted.rig, &contractions, 1.0)?;
        let mut groups: BTreeMap<&str, Vec<(f64, f64)>> = BTreeMap::new();
        for (group, tv, pv) in &landmarks {
            let ours = posed[*pv] - rest[*pv];
            let theirs: DVec3 = ict_shapes.iter().map(|s| delta(s, *tv)).sum();
            if ours.length() < MIN_MOTION || theirs.length() < MIN_MOTION {
                continue;
            }
            groups.entry(group).or_default().push((
                ours.dot(theirs) / (ours.length() * theirs.length()),
                ours.length() / theirs.length(),
            ));
        }
        println!("{title}:");
        for (g, c) in &groups {
            let mean = c.iter().map(|x| x.0).sum::<f64>() / c.len() as f64;
            let worst = c.iter().map(|x| x.0).fold(f64::INFINITY, f64::min);
            let ratio = c.iter().map(|x| x.1).sum::<f64>() / c.len() as f64;
            println!(
                "  {g:<10} {n:>2} landmarks moving on both: mean cosine {mean:.2}, lowest {worst:.2}, \
                 ours moving {ratio:.2} times as far",
                n = c.len()
            );
        }
    }
    Ok(())
}
