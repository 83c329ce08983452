//! The real `facemorph` executable, run in its own temporary folder.

use std::process::Command;

use crate::support::ict_dir;

fn facemorph(args: &[&str], dir: &std::path::Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_facemorph"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run facemorph");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `fit`'s options for a quick fit: no dense stage, the CPU evaluator, a tiny GA; from
/// the third on, the same with the dense stage on.
const QUICK_FIT: [&str; 10] = [
    "--dense",
    "none",
    "--backend",
    "cpu",
    "--population",
    "8",
    "--generations",
    "2",
    "--polish",
    "1",
];

/// The JSON file at `path`, parsed.
fn read_json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn prototype_then_inspect_reports_the_builtin_head() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, err) = facemorph(&["prototype", "--out", "p"], dir.path());
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("prototype.rig.json"), "{out}");
    let (code, out, err) = facemorph(&["inspect", "p/prototype.obj"], dir.path());
    assert_eq!(code, 0, "{err}");
    let head = facemorph::rig::prototype::builtin_head();
    assert!(
        out.contains(&format!("vertices     {}", head.mesh.vertex_count())),
        "{out}"
    );
    assert!(
        out.contains(&format!("triangles    {}", head.mesh.triangle_count())),
        "{out}"
    );
    assert!(out.contains("boundaries   2 loops"), "{out}");
    assert!(out.contains("up +y, front +z"), "{out}");
    // How each cue decided: the built-in head's neck is open at the bottom.
    assert!(
        out.contains("cues") && out.contains("bottom by neck opening"),
        "{out}"
    );
    // JSON output parses and agrees.
    let (_, json, _) = facemorph(&["inspect", "p/prototype.obj", "--json"], dir.path());
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["triangles"], head.mesh.triangle_count());
    assert_eq!(v["boundary_loops"].as_array().unwrap().len(), 2);
}

#[test]
fn exit_codes_are_zero_one_and_two() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, _) = facemorph(&["--help"], dir.path());
    assert_eq!(code, 0);
    assert!(out.contains("inspect") && out.contains("prototype") && out.contains("rig"));
    let (code, out, _) = facemorph(&["rig", "--help"], dir.path());
    assert_eq!(code, 0);
    assert!(out.contains("--vertex-column") && out.contains("--landmarks"));
    let (code, _, err) = facemorph(&["inspect"], dir.path());
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = facemorph(&["frobnicate"], dir.path());
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = facemorph(&["inspect", "missing.obj"], dir.path());
    assert_eq!(code, 1);
    assert!(
        err.contains("missing.obj") && err.contains("No such file"),
        "{err}"
    );
    let (code, _, err) = facemorph(&["inspect", "x.obj", "--up", "+q"], dir.path());
    assert_eq!(code, 1);
    assert!(err.contains("--up") && err.contains("'+q'"), "{err}");
}

#[test]
fn a_z_up_scan_is_framed_with_the_up_and_front_flags() {
    let dir = tempfile::tempdir().unwrap();
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 4\nf 1 2 4\nf 2 3 4\nf 3 1 4\nf 1 3 2\n";
    std::fs::write(dir.path().join("t.obj"), obj).unwrap();
    let (code, out, err) = facemorph(
        &["inspect", "t.obj", "--up", "+z", "--front", "-y"],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    // Height along +z is 4, so the scale to the 25-unit frame is 6.25.
    assert!(
        out.contains("scale 6.250000 (height 4.0000 -> 25)"),
        "{out}"
    );
    assert!(out.contains("boundaries   none"), "{out}");
}

#[test]
fn rig_makes_a_sidecar_for_the_ict_prototype() {
    let Some(ict) = ict_dir() else { return };
    let dir = tempfile::tempdir().unwrap();
    let mesh = ict.join("prototype_5k.obj");
    let lm = ict.join("landmarks68.csv");
    let (code, out, err) = facemorph(
        &[
            "rig",
            "--mesh",
            mesh.to_str().unwrap(),
            "--landmarks",
            lm.to_str().unwrap(),
            "--vertex-column",
            "prototype_vertex",
            "--out",
            "r/ict.rig.json",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("6 detected"), "{out}");
    // The sidecar names its mesh relative to itself, so it loads from anywhere.
    let p = facemorph::rig::Prototype::load(&dir.path().join("r/ict.rig.json")).unwrap();
    assert_eq!(p.mesh.vertex_count(), 2665);
    // The default column name is wrong for this file: the error says which exist.
    let (code, _, err) = facemorph(
        &[
            "rig",
            "--mesh",
            mesh.to_str().unwrap(),
            "--landmarks",
            lm.to_str().unwrap(),
            "--out",
            "x.json",
        ],
        dir.path(),
    );
    assert_eq!(code, 1);
    assert!(
        err.contains("no column 'vertex'") && err.contains("prototype_vertex"),
        "{err}"
    );
}

#[test]
fn fit_writes_its_outputs_and_refuses_a_mesh_that_is_no_head() {
    use facemorph::mesh::{Similarity, TriMesh, write_obj};
    use facemorph::rig::prototype::builtin_prototype;
    use facemorph::synthetic::{Warp, synthetic_target};
    let dir = tempfile::tempdir().unwrap();
    let t = synthetic_target(
        &builtin_prototype().mesh,
        &Warp::default(),
        &Similarity::IDENTITY,
    );
    write_obj(&dir.path().join("t.obj"), &t.mesh, &[]).unwrap();
    let (code, out, err) = facemorph(
        &[
            "fit",
            "--target",
            "t.obj",
            "--out",
            "o",
            "--population",
            "16",
            "--generations",
            "3",
            "--planes",
            "12",
            "--heights",
            "12",
            "--seed",
            "9",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("fitted t.obj"), "{out}");
    // Without --prototype the fit says it used the mannequin, and how to rig a real head.
    assert!(
        err.contains("the built-in head, a mannequin") && err.contains("facemorph rig --mesh"),
        "{err}"
    );
    for f in [
        "morphed.obj",
        "feature_points.json",
        "rig.json",
        "report.json",
        "convergence.csv",
    ] {
        assert!(dir.path().join("o").join(f).exists(), "{f} missing");
    }
    let report = read_json(&dir.path().join("o/report.json"));
    assert_eq!(report["seed"], 9);
    assert_eq!(report["params"]["ga"]["population"], 16);
    assert_eq!(report["history"].as_array().unwrap().len(), 4);
    // Every step's seconds, those before the fit (reading, the axes) too: together
    // within the total, which also counts what lies between them.
    let secs = &report["timings_s"];
    let steps = [
        "read",
        "axes",
        "prepare_prototype",
        "prepare_target",
        "setup",
        "reach",
        "ga",
        "polish",
        "dense",
        "finish",
    ];
    let sum: f64 = (steps.iter())
        .map(|s| {
            secs[s]
                .as_f64()
                .unwrap_or_else(|| panic!("no timings_s.{s}: {secs}"))
        })
        .inspect(|&x| assert!(x >= 0.0, "{secs}"))
        .sum();
    assert!(secs["read"].as_f64().unwrap() > 0.0, "{secs}");
    assert!(sum <= secs["total"].as_f64().unwrap(), "{secs}");
    // The dense stage reaches the whole warped head, and says so.
    let within = report["reach"]["within"].as_f64().unwrap();
    assert!(within > 0.97 && within <= 1.0, "{}", report["reach"]);
    let reach_line = out.lines().find(|l| l.starts_with("reach: ")).unwrap();
    assert!(!reach_line.contains("not fitted"), "{reach_line}");

    // `score` against the truth: the fit's error, and the same reach measured in mm.
    let truth = TriMesh::new(t.ground_truth.clone(), builtin_prototype().mesh.triangles);
    write_obj(&dir.path().join("truth.obj"), &truth, &[]).unwrap();
    let score = |morphed: &str| {
        let (code, out, err) = facemorph(
            &[
                "score",
                "--morphed",
                morphed,
                "--target",
                "t.obj",
                "--ground-truth",
                "truth.obj",
                "--json",
            ],
            dir.path(),
        );
        assert_eq!(code, 0, "{err}");
        serde_json::from_str::<serde_json::Value>(&out).unwrap()
    };
    let fitted = score("o/morphed.obj");
    let placed = score("o/placed_prototype.obj");
    assert!(fitted["face_mean_mm"].as_f64().unwrap() < placed["face_mean_mm"].as_f64().unwrap());
    // The prototype as laid over the warped target misses more of it than the fit.
    let (fit_reach, placed_reach) = (
        fitted["reach_within_3mm"].as_f64().unwrap(),
        placed["reach_within_3mm"].as_f64().unwrap(),
    );
    assert!(
        fit_reach > placed_reach && fit_reach > 0.97,
        "{fit_reach} {placed_reach}"
    );

    std::fs::write(
        dir.path().join("box.obj"),
        "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
         f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 3 4 8\nf 3 8 7\nf 2 3 7\nf 2 7 6\nf 1 5 8\nf 1 8 4\n",
    )
    .unwrap();
    let (code, _, err) = facemorph(&["fit", "--target", "box.obj", "--out", "b"], dir.path());
    assert_eq!(code, 1);
    assert!(err.contains("box.obj") && err.contains("head"), "{err}");
}

#[test]
fn backend_gpu_and_cpu_are_recorded_in_the_report() {
    if crate::support::gpu_or_skip().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let run = |backend: &str| {
        let out = format!("o_{backend}");
        let (code, _, err) = facemorph(
            &[
                "demo",
                "--out",
                &out,
                "--backend",
                backend,
                "--population",
                "16",
                "--generations",
                "3",
                "--planes",
                "12",
                "--heights",
                "12",
            ],
            dir.path(),
        );
        assert_eq!(code, 0, "{err}");
        let report: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join(&out).join("report.json")).unwrap(),
        )
        .unwrap();
        report["evaluator"].as_str().unwrap().to_string()
    };
    let gpu = run("gpu");
    assert!(gpu.starts_with("gpu, ") && gpu.contains("driver"), "{gpu}");
    let cpu = run("cpu");
    assert!(cpu.starts_with("cpu, "), "{cpu}");
}

#[test]
fn bench_prints_every_backend_and_population_asked_for() {
    if crate::support::gpu_or_skip().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (code, out, err) = facemorph(
        &[
            "bench",
            "--populations",
            "8,40",
            "--repeats",
            "1",
            "--ga-population",
            "16",
            "--ga-generations",
            "2",
            "--json",
            "b.json",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    for backend in ["cpu", "gpu separate", "gpu fused"] {
        for p in [8, 40] {
            let row = format!("{backend:<14} {p:>6}");
            assert!(out.contains(&row), "no row '{row}' in\n{out}");
        }
    }
    assert!(
        out.contains("GFLOP/s") && out.contains("outside GPU work"),
        "{out}"
    );
    let report = read_json(&dir.path().join("b.json"));
    assert_eq!(report["rows"].as_array().unwrap().len(), 6);
    assert!(report["fma_flops_per_s"].as_f64().unwrap() > 1e8);
    // The CPU's floor is measured too, and every evaluator runs below its floor: the
    // floor counts flops alone, at a rate no kernel with branches and loads reaches.
    assert!(report["cpu_gemm_flops_per_s"].as_f64().unwrap() > 1e8);
    assert!(out.contains("cpu gemm"), "{out}");
    for row in report["rows"].as_array().unwrap() {
        let f = row["of_floor"].as_f64().unwrap();
        assert!(f > 0.0 && f < 1.0, "{row}");
    }
    // With the GPU alone, its errors are still checked against the CPU's (untimed).
    let (code, out, err) = facemorph(
        &[
            "bench",
            "--backend",
            "gpu",
            "--populations",
            "8",
            "--repeats",
            "1",
            "--ga-population",
            "0",
            "--json",
            "g.json",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    let report = read_json(&dir.path().join("g.json"));
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{out}");
    for row in rows {
        assert_eq!(
            row["agreement"]["beyond_tolerance"].as_u64(),
            Some(0),
            "{row}"
        );
        assert!(
            row["agreement"]["max_relative"].as_f64().unwrap() < 1e-3,
            "{row}"
        );
    }
}

#[test]
fn animate_poses_a_rig_and_fit_writes_its_expressions() {
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = facemorph(&["prototype", "--out", "p"], dir.path());
    assert_eq!(code, 0, "{err}");
    let (code, out, err) = facemorph(
        &[
            "animate",
            "--rig",
            "p/prototype.rig.json",
            "--expression",
            "surprise",
            "--intensity",
            "0.5",
            "--out",
            "s.obj",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("surprise at intensity 0.5"), "{out}");
    let (posed, _) = facemorph::mesh::load_obj(
        &dir.path().join("s.obj"),
        &facemorph::mesh::LoadOptions::default(),
    )
    .unwrap();
    let (rest, _) = facemorph::mesh::load_obj(
        &dir.path().join("p/prototype.obj"),
        &facemorph::mesh::LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(posed.triangles, rest.triangles);
    assert_ne!(posed.positions, rest.positions);
    // A custom set with a muscle the rig lacks is refused by name.
    std::fs::write(
        dir.path().join("x.json"),
        r#"{"name": "x", "contractions": {"buccinator_left": 0.5}}"#,
    )
    .unwrap();
    let (code, _, err) = facemorph(
        &[
            "animate",
            "--rig",
            "p/prototype.rig.json",
            "--expression",
            "x.json",
            "--out",
            "x.obj",
        ],
        dir.path(),
    );
    assert_eq!(code, 1);
    assert!(err.contains("buccinator_left"), "{err}");

    let (code, _, err) = facemorph(
        &[
            "demo",
            "--out",
            "d",
            "--backend",
            "cpu",
            "--population",
            "16",
            "--generations",
            "2",
            "--expressions",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    for e in [
        "happiness",
        "sadness",
        "surprise",
        "fear",
        "anger",
        "disgust",
        "blink",
    ] {
        assert!(
            dir.path().join(format!("d/expressions/{e}.obj")).exists(),
            "{e} missing"
        );
    }
}

#[test]
fn render_writes_every_mesh_in_every_view() {
    if crate::support::gpu_or_skip().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = facemorph(&["prototype", "--out", "p"], dir.path());
    assert_eq!(code, 0, "{err}");
    let (code, out, err) = facemorph(
        &[
            "render",
            "p/prototype.obj",
            "p/prototype.obj",
            "--rig",
            "p/prototype.rig.json",
            "--views",
            "front,side",
            "--size",
            "64",
            "--out",
            "v.png",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("2 mesh(es) x 2 view(s)"), "{out}");
    let img = image::open(dir.path().join("v.png")).unwrap();
    assert_eq!((img.width(), img.height()), (4 * 64, 64));
}

#[test]
fn demo_render_writes_the_five_figures() {
    if crate::support::gpu_or_skip().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = facemorph(
        &[
            "demo",
            "--out",
            "d",
            "--backend",
            "cpu",
            "--population",
            "16",
            "--generations",
            "3",
            "--render",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    for (name, w, h) in [
        ("points", 4 * 384, 384),
        ("views", 6 * 384, 384),
        ("expressions", 8 * 448, 448),
        ("error", 6 * 448 + 150, 448),
        ("convergence", 640, 400),
    ] {
        let img = image::open(dir.path().join(format!("d/{name}.png"))).unwrap();
        assert_eq!((img.width(), img.height()), (w, h), "{name}");
    }
    // The error map colours the morphed head (left) and not the target (right); the
    // expressions are framed on the face, which fills most of each view.
    let share = |name: &str, panel: u32, test: &dyn Fn([u8; 4]) -> bool| {
        let img = image::open(dir.path().join(format!("d/{name}.png")))
            .unwrap()
            .to_rgba8();
        let side = img.height();
        let (x0, n) = (panel * side, side * side);
        let hits = (0..side)
            .flat_map(|y| (0..side).map(move |x| (x0 + x, y)))
            .filter(|&(x, y)| test(img.get_pixel(x, y).0))
            .count();
        hits as f64 / n as f64
    };
    // Skin (and white, and grey) has red >= green >= blue; viridis, but for its yellow
    // end, does not.
    let colourful = |p: [u8; 4]| !(p[0] >= p[1] && p[1] >= p[2]);
    let background = |p: [u8; 4]| p[..3] == [255, 255, 255];
    assert!(
        share("error", 0, &colourful) > 0.05,
        "the morphed head is not coloured"
    );
    assert!(
        share("error", 3, &colourful) < 0.01,
        "the target is coloured"
    );
    let head = 1.0 - share("expressions", 0, &background);
    let whole = 1.0 - share("views", 0, &background);
    assert!(
        head > 0.5 && head > 1.5 * whole,
        "face fills {head} of its view, the head {whole}"
    );
}

/// Search options that make a batch's fits take a moment.
const QUICK_BATCH: [&str; 10] = [
    "--backend",
    "cpu",
    "--population",
    "12",
    "--generations",
    "2",
    "--planes",
    "12",
    "--heights",
    "12",
];

#[test]
fn batch_fits_a_manifest_resumes_and_shards() {
    use facemorph::mesh::{Similarity, write_obj};
    use facemorph::rig::prototype::builtin_prototype;
    use facemorph::synthetic::{Warp, synthetic_target};
    let dir = tempfile::tempdir().unwrap();
    let p = builtin_prototype();
    for (name, w) in [
        ("a", Warp::default()),
        (
            "b",
            Warp {
                jaw: 0.0,
                ..Warp::default()
            },
        ),
    ] {
        let t = synthetic_target(&p.mesh, &w, &Similarity::IDENTITY);
        write_obj(&dir.path().join(format!("{name}.obj")), &t.mesh, &[]).unwrap();
    }
    std::fs::write(
        dir.path().join("m.jsonl"),
        "{\"target\": \"a.obj\"}\n{\"target\": \"missing.obj\"}\n{\"target\": \"b.obj\", \"seed\": 5}\n",
    )
    .unwrap();
    let quick = QUICK_BATCH;
    // One target at a time unless asked: the summary's lines then come in manifest
    // order, which the checks below read.
    let run = |out: &str, extra: &[&str]| {
        let mut args = vec!["batch", "--targets", "m.jsonl", "--out", out];
        if !extra.contains(&"--jobs") {
            args.extend_from_slice(&["--jobs", "1"]);
        }
        args.extend_from_slice(extra);
        args.extend_from_slice(&quick);
        facemorph(&args, dir.path())
    };
    let lines = |path: &str| -> Vec<serde_json::Value> {
        std::fs::read_to_string(dir.path().join(path))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    // A failed target makes the exit status 1, with the count.
    let (code, out, err) = run("o", &[]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("1 of 3 targets failed"), "{err}");
    assert!(
        out.contains("2 fitted, 0 skipped (done before or by another run), 1 failed"),
        "{out}"
    );
    let s = lines("o/summary.jsonl");
    assert_eq!(s.len(), 3);
    assert_eq!(s[1]["status"], "error");
    assert!(
        s[1]["error"].as_str().unwrap().contains("missing.obj"),
        "{}",
        s[1]
    );
    assert_eq!(s[2]["status"], "ok");
    let report = read_json(&dir.path().join("o/b/report.json"));
    assert_eq!(report["seed"], 5);
    // The summary's reach is the report's, so a batch's missed parts show in one file.
    assert_eq!(s[2]["reach"], report["reach"]["within"]);
    assert_eq!(s[2]["reach_retry"], report["reach_retry"]);
    assert_eq!(s[2]["target_smoothed"], report["target_smoothed"]);
    assert_eq!(
        report["target_smoothed"], false,
        "a clean target is not smoothed"
    );

    // A killed run: b's folder never completed (a partial one is left), a's is whole.
    std::fs::remove_dir_all(dir.path().join("o/b")).unwrap();
    std::fs::create_dir_all(dir.path().join("o/b.partial")).unwrap();
    std::fs::write(dir.path().join("o/b.partial/morphed.obj"), "v 0 0 0\n").unwrap();
    let (code, out, err) = run("o", &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        out.contains("1 fitted, 1 skipped (done before or by another run), 1 failed"),
        "{out}"
    );
    assert!(dir.path().join("o/b/morphed.obj").exists());
    assert!(!dir.path().join("o/b.partial").exists());
    // The second run's lines: a skipped, missing failed, b fitted.
    let second: Vec<String> = lines("o/summary.jsonl")[3..]
        .iter()
        .map(|v| format!("{} {}", v["name"], v["status"]))
        .collect();
    assert_eq!(
        second,
        ["\"a\" \"skipped\"", "\"missing\" \"error\"", "\"b\" \"ok\""]
    );

    // Shards: each entry in exactly one share.
    for i in 0..2 {
        let (code, _, err) = run("s", &["--shard", &format!("{i}/2")]);
        assert_eq!(code == 1, err.contains("1 of"), "{err}");
    }
    let mut names: Vec<String> = (0..2)
        .flat_map(|i| lines(&format!("s/summary-{i}-of-2.jsonl")))
        .map(|v| v["name"].as_str().unwrap().to_string())
        .collect();
    names.sort();
    assert_eq!(names, ["a", "b", "missing"]);

    // Preparing each next target on a second thread (auto with one job, as above) or
    // not changes nothing but the timing.
    let (code, out, err) = run("p", &["--prefetch", "off"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        out.contains("2 fitted, 0 skipped (done before or by another run), 1 failed"),
        "{out}"
    );
    let status = |path: &str| -> Vec<String> {
        lines(path)
            .iter()
            .map(|v| format!("{} {}", v["name"], v["status"]))
            .collect()
    };
    assert_eq!(status("p/summary.jsonl"), status("o/summary.jsonl")[..3]);
    // Three targets fitted at once: the same fits and the same outcomes, the summary
    // in the order they finished.
    let (code, out, err) = run("j", &["--jobs", "3"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        out.contains("2 fitted, 0 skipped (done before or by another run), 1 failed"),
        "{out}"
    );
    let sorted = |path: &str| {
        let mut s = status(path);
        s.sort();
        s
    };
    assert_eq!(sorted("j/summary.jsonl"), sorted("p/summary.jsonl"));
    for name in ["a", "b"] {
        let read =
            |d: &str| std::fs::read(dir.path().join(format!("{d}/{name}/morphed.obj"))).unwrap();
        assert_eq!(read("p"), read("o"), "{name}");
        assert_eq!(read("j"), read("o"), "{name}");
    }
}

#[test]
fn two_batch_runs_on_one_folder_fit_every_target_once() {
    use facemorph::mesh::{Similarity, write_obj};
    use facemorph::rig::prototype::builtin_prototype;
    use facemorph::synthetic::{Warp, synthetic_target};
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    let p = builtin_prototype();
    std::fs::create_dir(dir.path().join("t")).unwrap();
    let names = ["a", "b", "c", "d", "e", "f"];
    for (k, name) in names.iter().enumerate() {
        let w = Warp {
            jaw: 0.1 * k as f64,
            ..Warp::default()
        };
        let t = synthetic_target(&p.mesh, &w, &Similarity::IDENTITY);
        write_obj(&dir.path().join(format!("t/{name}.obj")), &t.mesh, &[]).unwrap();
    }
    // A claim left by a run that was killed (its process is gone): recovered.
    std::fs::create_dir(dir.path().join("o")).unwrap();
    let host = facemorph::batch::this_host();
    std::fs::write(
        dir.path().join("o/c.claim"),
        format!("host={host} pid=4000000000\n"),
    )
    .unwrap();
    let spawn = || {
        Command::new(env!("CARGO_BIN_EXE_facemorph"))
            .args(["batch", "--targets", "t", "--out", "o", "--dense", "none"])
            .args(QUICK_BATCH)
            .current_dir(dir.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn(), spawn());
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let text = |o: &std::process::Output| {
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    };
    assert!(a.status.success(), "{}", text(&a));
    assert!(b.status.success(), "{}", text(&b));
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(dir.path().join("o/summary.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // One line per target and run; each target fitted exactly once, none failed.
    assert_eq!(lines.len(), 2 * names.len(), "{lines:?}");
    for name in names {
        let status: Vec<&str> = lines
            .iter()
            .filter(|v| v["name"] == name)
            .map(|v| v["status"].as_str().unwrap())
            .collect();
        assert_eq!(
            status.iter().filter(|s| **s == "ok").count(),
            1,
            "{name}: {status:?}"
        );
        assert_eq!(
            status.iter().filter(|s| **s == "skipped").count(),
            1,
            "{name}: {status:?}"
        );
        assert!(dir.path().join(format!("o/{name}/report.json")).exists());
    }
    // Nothing left behind: no partial folders, no claims.
    let left: Vec<String> = std::fs::read_dir(dir.path().join("o"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".partial") || n.contains(".claim"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn sweep_rows_match_the_settings_and_repeat_from_their_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let run = |out: &str| {
        let (code, _, err) = facemorph(
            &[
                "sweep",
                "--populations",
                "8,12",
                "--seeds",
                "3,4",
                "--projection",
                "replace,evaluate",
                "--evaluations",
                "48",
                "--backend",
                "cpu",
                "--planes",
                "12",
                "--heights",
                "12",
                "--out",
                out,
            ],
            dir.path(),
        );
        assert_eq!(code, 0, "{err}");
        std::fs::read_to_string(dir.path().join(out).join("runs.csv")).unwrap()
    };
    let a = run("s1");
    let rows: Vec<Vec<String>> = a
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    let mut settings: Vec<(String, String, String)> = rows
        .iter()
        .map(|r| (r[0].clone(), r[1].clone(), r[2].clone()))
        .collect();
    settings.sort();
    let mut want = Vec::new();
    for p in ["12", "8"] {
        for m in ["evaluate", "replace"] {
            for s in ["3", "4"] {
                want.push((p.to_string(), m.to_string(), s.to_string()));
            }
        }
    }
    assert_eq!(settings, want);
    // The evaluation budget: ceil(48 / P) generations after the first population.
    for r in &rows {
        let p: usize = r[0].parse().unwrap();
        assert_eq!(
            r[4].parse::<usize>().unwrap(),
            p + 48usize.div_ceil(p) * p,
            "{r:?}"
        );
    }
    for f in ["convergence.png", "final_e.png"] {
        assert!(dir.path().join("s1").join(f).exists(), "{f}");
    }
    // Same seeds, same results (everything but the seconds column).
    let strip = |t: &str| -> Vec<String> {
        t.lines()
            .map(|l| {
                let mut c: Vec<&str> = l.split(',').collect();
                c.remove(5);
                c.join(",")
            })
            .collect()
    };
    assert_eq!(strip(&a), strip(&run("s2")));
}

#[test]
fn sweep_varies_ga_options_given_as_lists_and_refuses_unknown_ones() {
    let dir = tempfile::tempdir().unwrap();
    let common = [
        "sweep",
        "--populations",
        "8",
        "--seeds",
        "5",
        "--projection",
        "evaluate",
        "--evaluations",
        "16",
        "--backend",
        "cpu",
        "--planes",
        "12",
        "--heights",
        "12",
    ];
    let mut args = common.to_vec();
    args.extend([
        "--vary",
        "bits=4,6",
        "--vary",
        "selection=roulette,tournament",
        "--out",
        "v",
    ]);
    let (code, _, err) = facemorph(&args, dir.path());
    assert_eq!(code, 0, "{err}");
    let csv = std::fs::read_to_string(dir.path().join("v/runs.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..5],
        ["population", "projection", "bits", "selection", "seed"]
    );
    let mut combos: Vec<(String, String)> = lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[2].to_string(), c[3].to_string())
        })
        .collect();
    combos.sort();
    assert_eq!(
        combos,
        [
            ("4", "roulette"),
            ("4", "tournament"),
            ("6", "roulette"),
            ("6", "tournament")
        ]
        .map(|(a, b)| (a.to_string(), b.to_string()))
    );
    // A budget of generations (no --evaluations): every run gets them all, none stops
    // on stagnation.
    let (code, _, err) = facemorph(
        &[
            "sweep",
            "--populations",
            "8",
            "--seeds",
            "1,2",
            "--projection",
            "replace",
            "--generations",
            "3",
            "--stagnation",
            "1",
            "--backend",
            "cpu",
            "--planes",
            "12",
            "--heights",
            "12",
            "--out",
            "g",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    let g = std::fs::read_to_string(dir.path().join("g/runs.csv")).unwrap();
    let rows: Vec<Vec<&str>> = g.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert_eq!((r[1], r[3], r[4]), ("replace", "3", "32"), "{r:?}");
    }
    let mut bad = common.to_vec();
    bad.extend(["--vary", "planes=12,24", "--out", "w"]);
    let (code, _, err) = facemorph(&bad, dir.path());
    assert_eq!(code, 1);
    assert!(
        err.contains("--vary planes: not an option a sweep can vary"),
        "{err}"
    );
    assert!(!dir.path().join("w/runs.csv").exists());
}

#[test]
fn an_option_out_of_its_range_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    for (flag, value, says) in [
        ("--bits", "0", "--bits = 0: must be from 1 to 30"),
        ("--population", "1", "--population = 1: must be at least 2"),
        ("--cube", "NaN", "--cube = NaN: must be a positive number"),
        (
            "--shape-fade",
            "NaN",
            "--shape-weight / --shape-fade = 0.0001 / NaN: must be 0 or more",
        ),
        (
            "--translation-weight",
            "NaN",
            "--translation-weight = NaN: must be a positive number",
        ),
        (
            "--reach-weight",
            "NaN",
            "--landmark-weight / --backward-weight / --reach-weight / --ear-weight = 0 / 0 / NaN / 1: must be 0 or more",
        ),
        (
            "--ear-weight",
            "NaN",
            "--landmark-weight / --backward-weight / --reach-weight / --ear-weight = 0 / 0 / 10 / NaN: must be 0 or more",
        ),
        (
            "--plane-share",
            "1.5",
            "--plane-share = 1.5: must be from 0 to 1",
        ),
        (
            "--robust-scale-end",
            "NaN",
            "--robust-scale / --robust-scale-end = 0.03 / NaN: must be both 0 (off) or both positive",
        ),
        (
            "--robust-scale",
            "0",
            "--robust-scale / --robust-scale-end = 0 / 0.03: must be both 0 (off) or both positive",
        ),
        (
            "--anderson",
            "9",
            "--anderson = 9: must be from 0 (off) to 8 past solves",
        ),
        (
            "--projection",
            "replace,evaluate",
            "--projection takes one mode here; a list of modes is for `facemorph sweep`",
        ),
    ] {
        let (code, _, err) = facemorph(
            &["demo", "--out", "d", "--backend", "cpu", flag, value],
            dir.path(),
        );
        assert_eq!(code, 1, "{flag} {value}: {err}");
        assert!(err.contains(says), "{flag} {value}: {err}");
    }
}

#[test]
fn preset_paper_sets_the_papers_choices_and_the_report_records_them() {
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = facemorph(
        &[
            "demo",
            "--out",
            "d",
            "--backend",
            "cpu",
            "--preset",
            "paper",
            "--population",
            "8",
            "--generations",
            "2",
            "--planes",
            "12",
            "--heights",
            "12",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    let r = read_json(&dir.path().join("d/report.json"));
    let p = &r["params"];
    assert_eq!(p["rbf"]["displacement"], false);
    assert_eq!(p["rbf"]["affine"], false);
    assert_eq!(p["anchor"], 0.0);
    assert_eq!(p["polish"], 0);
    assert_eq!(p["start"], "detected");
    assert_eq!(r["start"], "detected");
    assert_eq!(p["ga"]["selection"], "roulette");
    assert_eq!(r["polish_evaluations"], 0);
    assert_eq!(r["evaluations"], 8 * 3);
}

/// The positions and each morph target's absolute positions (base + deltas) of a `.glb`,
/// with the target names, read back with the gltf crate.
fn glb_shapes(path: &std::path::Path) -> (Vec<glam::DVec3>, Vec<(String, Vec<glam::DVec3>)>) {
    let g = gltf::Gltf::open(path).expect("a readable glb");
    let blob = g.blob.clone().expect("a BIN chunk");
    let mesh = g.meshes().next().expect("a mesh");
    let names: serde_json::Value =
        serde_json::from_str(mesh.extras().as_ref().expect("extras").get()).unwrap();
    let prim = mesh.primitives().next().expect("a primitive");
    let reader = prim.reader(|_| Some(&blob));
    let v = |p: [f32; 3]| glam::DVec3::from_array(p.map(f64::from));
    let base: Vec<glam::DVec3> = reader.read_positions().unwrap().map(v).collect();
    let targets = reader
        .read_morph_targets()
        .zip(names["targetNames"].as_array().unwrap())
        .map(|((d, _, _), name)| {
            let posed = base
                .iter()
                .zip(d.unwrap())
                .map(|(b, d)| *b + v(d))
                .collect();
            (name.as_str().unwrap().to_string(), posed)
        })
        .collect();
    (base, targets)
}

#[test]
fn fit_gltf_holds_what_animate_writes_a_clip_plays_on_it_and_both_pass_the_validator() {
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = facemorph(
        &[
            "demo",
            "--out",
            "d",
            "--backend",
            "cpu",
            "--population",
            "8",
            "--generations",
            "1",
            "--polish",
            "0",
            "--gltf",
            "--gltf-units",
            "cm",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    let glb = dir.path().join("d/morphed.glb");
    let (base, targets) = glb_shapes(&glb);
    let load = |p: &str| {
        facemorph::mesh::load_obj(&dir.path().join(p), &Default::default())
            .unwrap()
            .0
    };
    let morphed = load("d/morphed.obj");
    let tol = 1e-6 * morphed.bbox().diagonal();
    let close = |a: &[glam::DVec3], b: &[glam::DVec3]| {
        a.len() == b.len() && a.iter().zip(b).all(|(p, q)| p.distance(*q) <= tol)
    };
    assert!(close(&base, &morphed.positions), "base is not morphed.obj");
    let names: Vec<&str> = targets.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "happiness",
            "sadness",
            "surprise",
            "fear",
            "anger",
            "disgust",
            "blink"
        ]
    );
    for (name, posed) in &targets {
        let out = format!("{name}.obj");
        let (code, _, err) = facemorph(
            &[
                "animate",
                "--rig",
                "d/rig.json",
                "--expression",
                name,
                "--out",
                &out,
            ],
            dir.path(),
        );
        assert_eq!(code, 0, "{err}");
        let want = load(&out);
        assert!(
            close(posed, &want.positions),
            "{name} differs from animate's"
        );
        assert!(!close(posed, &base), "{name} does not move the face");
    }
    // The same rig through `animate --gltf`, with the muscles: a target per muscle and
    // tag besides, at the given scale.
    let (code, out, err) = facemorph(
        &[
            "animate",
            "--rig",
            "d/rig.json",
            "--gltf",
            "a.glb",
            "--gltf-muscles",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    let rig = facemorph::rig::Prototype::load(&dir.path().join("d/rig.json")).unwrap();
    let (_, all) = glb_shapes(&dir.path().join("a.glb"));
    let count = rig.rig.expressions.len() + rig.rig.muscles.len() + rig.rig.tags.len();
    assert_eq!(all.len(), count);
    assert!(out.contains(&format!("{count} morph targets")), "{out}");
    // Bad units are refused by name.
    let (code, _, err) = facemorph(
        &[
            "animate",
            "--rig",
            "d/rig.json",
            "--gltf",
            "b.glb",
            "--gltf-units",
            "furlong",
        ],
        dir.path(),
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("furlong"), "{err}");
    // A clip: at rest, happy, then the jaw and a muscle. Its frames are the poses
    // `animate` writes one by one, and the same clip plays on the prototype it was made for.
    let muscle = rig.rig.muscles[0].name();
    std::fs::write(
        dir.path().join("c.csv"),
        format!("time,happiness,jaw,{muscle}\n0,0,0,0\n0.5,1,0,0\n1.25,0,0.3,0.5\n"),
    )
    .unwrap();
    let clip = ["--clip", "c.csv", "--gltf", "c.glb", "--frames", "f"];
    let (code, out, err) = facemorph(
        &[&["animate", "--rig", "d/rig.json"], &clip[..]].concat(),
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("3 keyframes over 1.250 s") && out.contains("wrote 3 frames"),
        "{out}"
    );
    assert!(close(
        &load("f/frame_0000.obj").positions,
        &morphed.positions
    ));
    assert_eq!(
        load("f/frame_0001.obj").positions,
        load("happiness.obj").positions
    );
    let last = load("f/frame_0002.obj").positions;
    assert!(
        !close(&last, &morphed.positions),
        "the last key does not move the face"
    );
    // At 4 frames a second: 0, 0.25, ..., 1.25 s; the key at 0.5 s is happy, and 0.25 s
    // half way there, exactly as `animate` poses happiness at half intensity.
    let animate = |more: &[&str]| {
        facemorph(
            &[&["animate", "--rig", "d/rig.json"], more].concat(),
            dir.path(),
        )
    };
    let (code, out, err) = animate(&["--clip", "c.csv", "--frames", "g", "--fps", "4"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("wrote 6 frames") && out.contains("4 a second"),
        "{out}"
    );
    assert!(!dir.path().join("g/frame_0006.obj").exists());
    assert_eq!(
        load("g/frame_0002.obj").positions,
        load("happiness.obj").positions
    );
    let half = [
        "--expression",
        "happiness",
        "--intensity",
        "0.5",
        "--out",
        "h5.obj",
    ];
    assert_eq!(animate(&half).0, 0);
    assert_eq!(load("g/frame_0001.obj").positions, load("h5.obj").positions);
    // A rate that makes no frames is refused before anything is written.
    let bad = [
        "--clip", "c.csv", "--gltf", "z.glb", "--frames", "x", "--fps", "0",
    ];
    let (code, _, err) = animate(&bad);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("--fps 0"), "{err}");
    assert!(!dir.path().join("z.glb").exists() && !dir.path().join("x").exists());
    let g = gltf::Gltf::open(dir.path().join("c.glb")).unwrap();
    let anim = g.animations().next().expect("the clip as an animation");
    assert_eq!(anim.name(), Some("c"));
    let (code, _, err) = facemorph(&["prototype", "--out", "p"], dir.path());
    assert_eq!(code, 0, "{err}");
    let on_prototype = [
        "animate",
        "--rig",
        "p/prototype.rig.json",
        "--clip",
        "c.csv",
        "--frames",
        "pf",
    ];
    let (code, _, err) = facemorph(&on_prototype, dir.path());
    assert_eq!(code, 0, "{err}");
    assert!(dir.path().join("pf/frame_0002.obj").exists());
    // A column the rig lacks is refused by name, and nothing is written.
    std::fs::write(dir.path().join("bad.csv"), "time,smirk\n0,0\n").unwrap();
    let (code, _, err) = facemorph(
        &[
            "animate",
            "--rig",
            "d/rig.json",
            "--clip",
            "bad.csv",
            "--gltf",
            "bad.glb",
        ],
        dir.path(),
    );
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("'smirk' is neither") && err.contains("happiness"),
        "{err}"
    );
    assert!(!dir.path().join("bad.glb").exists());
    if let Some(mut validate) = crate::support::gltf_validator() {
        for f in [glb, dir.path().join("a.glb"), dir.path().join("c.glb")] {
            let run = validate.arg(&f).output().unwrap();
            let report = String::from_utf8_lossy(&run.stdout);
            assert!(run.status.success(), "{}: {report}", f.display());
            let issues: serde_json::Value = serde_json::from_str(&report).unwrap();
            assert_eq!(issues["numErrors"], 0, "{report}");
            assert_eq!(issues["numWarnings"], 0, "{report}");
            validate = crate::support::gltf_validator().unwrap();
        }
    }
}

#[test]
fn a_z_up_millimetre_head_fits_without_flags_exactly_like_with_them() {
    let dir = tempfile::tempdir().unwrap();
    // The demo's target (the built-in head remeshed and warped), Z up, facing -Y, in mm.
    let proto = facemorph::rig::prototype::builtin_prototype();
    let synth = facemorph::synthetic::synthetic_target(
        &proto.mesh,
        &facemorph::synthetic::Warp::default(),
        &facemorph::mesh::Similarity::IDENTITY,
    );
    let to_mesh = facemorph::mesh::AxisConvention::new(
        facemorph::mesh::Axis::PosZ,
        facemorph::mesh::Axis::NegY,
    )
    .unwrap()
    .rotation()
    .transpose();
    let z_up = facemorph::mesh::TriMesh::new(
        synth
            .mesh
            .positions
            .iter()
            .map(|p| to_mesh * *p * 10.0)
            .collect(),
        synth.mesh.triangles.clone(),
    );
    facemorph::mesh::write_obj(&dir.path().join("z.obj"), &z_up, &["z-up mm"]).unwrap();
    // With the dense stage: the whole fit's answer is compared.
    let quick = &QUICK_FIT[2..];
    let fit = |out: &str, flags: &[&str]| {
        let mut args = vec!["fit", "--target", "z.obj", "--out", out];
        args.extend(flags);
        args.extend(quick);
        let (code, _, err) = facemorph(&args, dir.path());
        assert_eq!(code, 0, "{err}");
        err
    };
    let err = fit("auto", &[]);
    assert!(err.contains("axes: up +z, front -y (detected"), "{err}");
    fit("given", &["--up", "+z", "--front", "-y"]);
    let read = |p: &str| std::fs::read(dir.path().join(p)).unwrap();
    assert_eq!(read("auto/morphed.obj"), read("given/morphed.obj"));
    let report = |p: &str| -> serde_json::Value {
        serde_json::from_slice(&read(&format!("{p}/report.json"))).unwrap()
    };
    let (auto, given) = (report("auto"), report("given"));
    assert_eq!(auto["target_axes"]["up"], "+z");
    assert_eq!(auto["target_axes"]["front"], "-y");
    assert_eq!(auto["target_axes"]["how"], "detected");
    assert!(
        auto["target_axes"]["evidence"]["symmetry_ratio"]
            .as_f64()
            .unwrap()
            > 1.3
    );
    assert_eq!(given["target_axes"]["how"], "given");
    assert_eq!(auto["final_e"], given["final_e"]);
}

#[test]
fn a_face_scan_fits_without_flags_where_inspect_names_the_way() {
    // The built-in warped head cut to the front quarter of its depth: its rim marks no
    // neck, so the cues alone (`inspect`) refuse and say that `fit` decides, and `fit`
    // lays the prototype over it each way, says so, and lists the ways in its report.
    let dir = tempfile::tempdir().unwrap();
    let (_, t) = crate::support::warped_case();
    let b = t.mesh.bbox();
    let cut = b.max.z - 0.25 * (b.max.z - b.min.z);
    let kept: Vec<[u32; 3]> = (t.mesh.triangles.iter())
        .filter(|tri| tri.iter().all(|&v| t.mesh.positions[v as usize].z > cut))
        .copied()
        .collect();
    let face = crate::support::compact(&t.mesh, kept);
    facemorph::mesh::write_obj(&dir.path().join("f.obj"), &face, &["face scan"]).unwrap();
    let (code, _, err) = facemorph(&["inspect", "f.obj"], dir.path());
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("--up and --front") && err.contains("`facemorph fit` decides"),
        "{err}"
    );
    let fit = [&["fit", "--target", "f.obj", "--out", "o"][..], &QUICK_FIT].concat();
    let (code, _, err) = facemorph(&fit, dir.path());
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("laying the prototype over the mesh each way"),
        "{err}"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("o/report.json")).unwrap()).unwrap();
    let axes = &report["target_axes"];
    assert_eq!(
        (axes["up"].as_str(), axes["front"].as_str()),
        (Some("+y"), Some("+z"))
    );
    assert!(
        axes["trials"].as_array().is_some_and(|t| t.len() >= 2),
        "{axes}"
    );
}

#[test]
fn a_head_turned_any_way_in_its_file_fits_as_it_does_upright() {
    // The built-in warped head, upright and turned two ways about oblique axes (and
    // moved): each turned fit, turned back, is the upright fit; their expressions agree
    // (the rig each writes records the turn, so its muscles act in the head's frame);
    // and the report says the mesh was stood upright.
    let dir = tempfile::tempdir().unwrap();
    let (_, t) = crate::support::warped_case();
    let place = |axis: glam::DVec3, deg: f64| facemorph::mesh::Similarity {
        rotation: glam::DMat3::from_quat(glam::DQuat::from_axis_angle(
            axis.normalize(),
            deg.to_radians(),
        )),
        scale: 1.0,
        translation: glam::DVec3::new(0.4, -0.2, 1.5),
    };
    let turns = [
        place(glam::DVec3::new(1.0, 2.0, 3.0), 70.0),
        place(glam::DVec3::new(-2.0, 1.0, 0.5), 125.0),
    ];
    let fit = |target: &str, mesh: &facemorph::mesh::TriMesh| {
        facemorph::mesh::write_obj(&dir.path().join(format!("{target}.obj")), mesh, &[target])
            .unwrap();
        let file = format!("{target}.obj");
        let head = ["fit", "--target", &file, "--out", target];
        let args = [&head[..], &QUICK_FIT, &["--expressions"]].concat();
        let (code, _, err) = facemorph(&args, dir.path());
        assert_eq!(code, 0, "{err}");
        err
    };
    fit("up", &t.mesh);
    for (k, turn) in turns.iter().enumerate() {
        let err = fit(&format!("turned{k}"), &t.mesh.transformed(turn));
        assert!(err.contains("turning it upright"), "{err}");
    }
    let read = |p: &str| {
        facemorph::mesh::load_obj(&dir.path().join(p), &Default::default())
            .unwrap()
            .0
    };
    let height = t.mesh.bbox().size().y;
    // The largest distance between `a`'s vertices, placed by `pa`, and `b`'s, by `pb`,
    // both taken back to the upright head's coordinates, in heights.
    let gap =
        |a: &str, pa: &facemorph::mesh::Similarity, b: &str, pb: &facemorph::mesh::Similarity| {
            let (u, v) = (read(a), read(b));
            (u.positions.iter().zip(&v.positions))
                .map(|(p, q)| pa.inverse().apply(*p).distance(pb.inverse().apply(*q)))
                .fold(0.0, f64::max)
                / height
        };
    let upright = facemorph::mesh::Similarity::IDENTITY;
    for (k, turn) in turns.iter().enumerate() {
        let g = gap(
            "up/morphed.obj",
            &upright,
            &format!("turned{k}/morphed.obj"),
            turn,
        );
        assert!(g < 1e-3, "turned{k}: {g} heights from the upright fit");
    }
    let names: Vec<String> = (std::fs::read_dir(dir.path().join("up/expressions")).unwrap())
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert!(names.len() >= 5, "{names:?}");
    for name in names {
        let e = |k: usize| format!("turned{k}/expressions/{name}");
        let g = gap(&e(0), &turns[0], &e(1), &turns[1]);
        assert!(g < 1e-3, "{name}: {g} heights apart");
    }
    for k in 0..2 {
        let json = |f: &str| -> serde_json::Value {
            serde_json::from_slice(
                &std::fs::read(dir.path().join(format!("turned{k}/{f}"))).unwrap(),
            )
            .unwrap()
        };
        let axes = &json("report.json")["target_axes"];
        let off = axes["turn"]["off_axes_deg"].as_f64();
        assert!(off.is_some_and(|d| d > 25.0), "{axes}");
        assert!(json("rig.json")["frame_turn"].is_object());
    }
}

#[test]
fn stray_pieces_of_a_target_are_left_out_and_the_fit_is_the_clean_targets() {
    // The built-in warped head with 30 specks of debris about it: the fit leaves
    // them out, says so in its report, and comes out as the clean head's fit;
    // `--keep-stray-pieces` keeps them.
    let dir = tempfile::tempdir().unwrap();
    let (_, t) = crate::support::warped_case();
    let mut positions = t.mesh.positions.clone();
    let mut triangles = t.mesh.triangles.clone();
    let b = t.mesh.bbox();
    for k in 0..30 {
        // About the head at 0.6 to 0.8 of its box's diagonal from its centre, off its
        // surface, in directions of a fixed low-discrepancy walk.
        let u = glam::DVec3::new(
            (k as f64 * 0.618_034).fract(),
            (k as f64 * 0.414_214).fract(),
            (k as f64 * 0.732_051).fract(),
        ) - glam::DVec3::splat(0.5);
        let r = (0.6 + 0.2 * (k as f64 * 0.5437).fract()) * b.diagonal();
        let o = b.center() + u.normalize() * r;
        let s = 0.01 * b.size().y;
        let n = positions.len() as u32;
        positions.extend([o, o + glam::DVec3::X * s, o + glam::DVec3::Y * s]);
        triangles.push([n, n + 1, n + 2]);
    }
    let dusty = facemorph::mesh::TriMesh::new(positions, triangles);
    facemorph::mesh::write_obj(&dir.path().join("clean.obj"), &t.mesh, &["clean"]).unwrap();
    facemorph::mesh::write_obj(&dir.path().join("dusty.obj"), &dusty, &["dusty"]).unwrap();
    let fit = |target: &str, extra: &[&str]| {
        let head = [
            "fit",
            "--target",
            target,
            "--out",
            &target[..target.len() - 4],
        ];
        let args = [&head[..], &QUICK_FIT, extra].concat();
        let (code, _, err) = facemorph(&args, dir.path());
        assert_eq!(code, 0, "{err}");
        err
    };
    fit("clean.obj", &[]);
    let err = fit("dusty.obj", &[]);
    assert!(err.contains("30 stray pieces left out"), "{err}");
    let read = |p: &str| {
        facemorph::mesh::load_obj(&dir.path().join(p), &Default::default())
            .unwrap()
            .0
    };
    let (clean, dusty_fit) = (read("clean/morphed.obj"), read("dusty/morphed.obj"));
    let gap = (clean.positions.iter().zip(&dusty_fit.positions))
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(gap < 1e-9 * b.size().y, "{gap}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("dusty/report.json")).unwrap())
            .unwrap();
    assert_eq!(
        report["target_stray_pieces"]["pieces"], 30,
        "{}",
        report["target_stray_pieces"]
    );
    // `score` leaves them out too: the dusty fit reaches as much of the dusty file as
    // the clean fit of the clean one; kept, the specks count as out of reach.
    let reach = |target: &str, morphed: &str, extra: &[&str]| {
        let args = [
            &["score", "--json", "--target", target, "--morphed", morphed][..],
            &["--ground-truth", "clean/morphed.obj"],
            extra,
        ]
        .concat();
        let (code, out, err) = facemorph(&args, dir.path());
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        (
            v["reach_within_3mm"].as_f64().unwrap(),
            v["target_stray_pieces"].clone(),
        )
    };
    let (clean_reach, none) = reach("clean.obj", "clean/morphed.obj", &[]);
    let (dusty_reach, pieces) = reach("dusty.obj", "dusty/morphed.obj", &[]);
    let (kept_reach, _) = reach("dusty.obj", "dusty/morphed.obj", &["--keep-stray-pieces"]);
    assert!(none.is_null() && pieces["pieces"] == 30, "{pieces}");
    assert!(
        (dusty_reach - clean_reach).abs() < 1e-9,
        "{dusty_reach} against {clean_reach}"
    );
    assert!(
        kept_reach < dusty_reach,
        "{kept_reach} against {dusty_reach}"
    );
    let (code, _, err) = facemorph(
        &[
            &["fit", "--target", "dusty.obj", "--out", "kept"][..],
            &QUICK_FIT,
            &["--keep-stray-pieces"],
        ]
        .concat(),
        dir.path(),
    );
    assert!(!err.contains("stray pieces left out"), "{err}");
    if code == 0 {
        let kept: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("kept/report.json")).unwrap())
                .unwrap();
        assert!(kept.get("target_stray_pieces").is_none());
    }
}

#[test]
fn score_splits_the_error_by_what_a_partial_target_covers() {
    // The built-in head as the truth, its front half as the target, and a "fit" off by
    // 0.05 units everywhere: `score` counts as covered exactly the vertices whose truth
    // lies within 2 mm of the half (brute force here), and both parts are 0.5 mm off.
    use facemorph::mesh::{TriMesh, write_obj};
    use facemorph::rig::prototype::builtin_prototype;
    use facemorph::score::distance_to_mesh;
    let dir = tempfile::tempdir().unwrap();
    let head = builtin_prototype().mesh;
    let b = head.bbox();
    let mid = 0.5 * (b.min.z + b.max.z);
    let front: Vec<[u32; 3]> = (head.triangles.iter())
        .filter(|t| t.iter().all(|&v| head.positions[v as usize].z > mid))
        .copied()
        .collect();
    let half = TriMesh::new(head.positions.clone(), front);
    let shift = glam::DVec3::new(0.05, 0.0, 0.0);
    let moved = TriMesh::new(
        head.positions.iter().map(|p| *p + shift).collect(),
        head.triangles.clone(),
    );
    write_obj(&dir.path().join("truth.obj"), &head, &[]).unwrap();
    write_obj(&dir.path().join("half.obj"), &half, &[]).unwrap();
    write_obj(&dir.path().join("m.obj"), &moved, &[]).unwrap();
    let score = |extra: &[&str]| {
        let args = [
            &[
                "score",
                "--morphed",
                "m.obj",
                "--target",
                "half.obj",
                "--ground-truth",
                "truth.obj",
            ],
            extra,
        ]
        .concat();
        let (code, out, err) = facemorph(&args, dir.path());
        assert_eq!(code, 0, "{err}");
        out
    };
    let s: serde_json::Value = serde_json::from_str(&score(&["--json"])).unwrap();
    let c = &s["all_coverage"];
    // 2 mm at the default 10 mm a unit.
    let want = (head.positions.iter())
        .filter(|p| distance_to_mesh(**p, &half) <= 0.2)
        .count();
    assert!(want > 1000 && want < head.vertex_count() - 300, "{want}");
    assert_eq!(c["covered"], want, "{c}");
    assert_eq!(c["total"], head.vertex_count(), "{c}");
    for k in ["covered_mean_mm", "uncovered_mean_mm"] {
        assert!((c[k].as_f64().unwrap() - 0.5).abs() < 1e-9, "{c}");
    }
    // Said in words too, where part of the head is not covered.
    let out = score(&[]);
    let line = format!(
        "whole head: the target covers {want} of {}",
        head.vertex_count()
    );
    assert!(out.contains(&line), "{out}");
}

#[test]
fn outputs_that_cannot_be_written_and_empty_batches_are_refused_before_any_work() {
    // `--out` naming a file: refused at once (not after the fit), the file untouched;
    // a batch folder with no OBJ in it says so.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("taken"), "mine").unwrap();
    let start = std::time::Instant::now();
    let (code, _, err) = facemorph(
        &["fit", "--target", "head.obj", "--out", "taken"],
        dir.path(),
    );
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("--out taken: a file is there, not a folder"),
        "{err}"
    );
    assert!(start.elapsed().as_secs_f64() < 5.0, "{:?}", start.elapsed());
    assert_eq!(
        std::fs::read_to_string(dir.path().join("taken")).unwrap(),
        "mine"
    );
    std::fs::create_dir(dir.path().join("none")).unwrap();
    std::fs::write(dir.path().join("none/notes.txt"), "no heads here").unwrap();
    let (code, _, err) = facemorph(&["batch", "--targets", "none", "--out", "b"], dir.path());
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("no targets: the folder holds no .obj, .ply or .stl files"),
        "{err}"
    );
    // No jobs at all, or a count that is no number, is refused with what to give.
    for (jobs, says) in [("0", "at least 1"), ("two", "'two' is not a whole number")] {
        let args = ["batch", "--targets", "none", "--out", "b", "--jobs", jobs];
        let (code, _, err) = facemorph(&args, dir.path());
        assert_eq!(code, 2, "{err}");
        assert!(err.contains(says) && err.contains("--jobs"), "{err}");
    }
    // A time limit that is not a number is named as the user wrote it.
    let (code, _, err) = facemorph(&["demo", "--out", "d", "--time-limit", "nan"], dir.path());
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("--time-limit = NaN: must be 0 seconds or more"),
        "{err}"
    );
}

#[test]
fn a_prototype_with_uvs_seams_and_quads_comes_back_as_its_own_file_moved() {
    // The built-in head as a user's prototype would come: texture coordinates on every
    // corner, a group and a material, two of its triangles as one quad, and one vertex
    // repeated along a UV seam. Every mesh the fit and `animate` write is that file with
    // its vertices moved: the same lines but the coordinates, the seam's copy at its
    // vertex's place.
    use facemorph::mesh::{LoadOptions, TriMesh, load_obj, write_obj};
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = facemorph(&["prototype", "--out", "p"], dir.path());
    assert_eq!(code, 0, "{err}");
    let plain = dir.path().join("p/prototype.obj");
    let (head, _) = load_obj(&plain, &LoadOptions::default()).unwrap();
    let n = head.vertex_count();
    let mut tris = head.triangles.clone();
    // The triangle across the first one's edge (c, a), turned to start at a: with the
    // first as (a, b, c), the quad (a, b, c, d) is split back into exactly those two.
    let [a, b, c] = tris[0];
    let k = (1..tris.len())
        .find(|&k| (0..3).any(|i| tris[k][i] == a && tris[k][(i + 1) % 3] == c))
        .unwrap();
    let t = tris.remove(k);
    let i = (0..3).find(|&i| t[i] == a).unwrap();
    assert_eq!(t[(i + 1) % 3], c);
    let d = t[(i + 2) % 3];
    let seam = (
        tris.iter().skip(1).position(|t| t.contains(&a)).unwrap() + 1,
        a,
    );
    let mut text = String::from("# a user's head\nmtllib head.mtl\n");
    for p in &head.positions {
        text += &format!("v {} {} {}\n", p.x, p.y, p.z);
    }
    let pa = head.positions[a as usize];
    text += &format!("v {} {} {}\n", pa.x, pa.y, pa.z);
    for (v, p) in head.positions.iter().enumerate() {
        text += &format!("vt {} {}\n", 0.5 + p.x / 40.0, v as f64 / n as f64);
    }
    text += "vt 0.25 0.75\ng head\nusemtl skin\ns 1\n";
    let corner = |v: u32, t: usize| format!("{}/{}", v + 1, t);
    text += &format!(
        "f {} {} {} {}\n",
        corner(a, a as usize + 1),
        corner(b, b as usize + 1),
        corner(c, c as usize + 1),
        corner(d, d as usize + 1)
    );
    for (j, t) in tris.iter().enumerate().skip(1) {
        let corners: Vec<String> = (t.iter())
            .map(|&v| {
                if (j, v) == seam {
                    format!("{}/{}", n + 1, n + 1)
                } else {
                    corner(v, v as usize + 1)
                }
            })
            .collect();
        text += &format!("f {}\n", corners.join(" "));
    }
    std::fs::write(&plain, &text).unwrap();
    // The target: the head larger and moved.
    let target = TriMesh::new(
        (head.positions.iter())
            .map(|p| *p * 1.05 + glam::DVec3::new(1.0, 2.0, 0.5))
            .collect(),
        head.triangles.clone(),
    );
    write_obj(&dir.path().join("t.obj"), &target, &[]).unwrap();
    let fit = [
        &[
            "fit",
            "--prototype",
            "p/prototype.rig.json",
            "--target",
            "t.obj",
            "--out",
            "o",
            "--expressions",
            "--gltf",
        ][..],
        &QUICK_FIT,
    ]
    .concat();
    let (code, _, err) = facemorph(&fit, dir.path());
    assert_eq!(code, 0, "{err}");
    // A prototype of one's own: no note about the mannequin.
    assert!(!err.contains("mannequin"), "{err}");
    let (code, _, err) = facemorph(
        &[
            "animate",
            "--rig",
            "o/rig.json",
            "--expression",
            "happiness",
            "--out",
            "h.obj",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    // Every line that is not a vertex or a comment, as in the prototype's file.
    let layout = |text: &str| -> Vec<String> {
        (text.lines())
            .filter(|l| !l.starts_with("v ") && !l.starts_with('#') && !l.starts_with("mtllib"))
            .map(str::to_string)
            .collect()
    };
    let vertices = |text: &str| -> Vec<String> {
        (text.lines())
            .filter(|l| l.starts_with("v "))
            .map(str::to_string)
            .collect()
    };
    let want = layout(&text);
    assert!(
        want.iter().any(|l| l.split_whitespace().count() == 5),
        "a quad"
    );
    for file in [
        "o/morphed.obj",
        "o/ga_morph.obj",
        "o/placed_prototype.obj",
        "o/expressions/happiness.obj",
        "h.obj",
    ] {
        let out = std::fs::read_to_string(dir.path().join(file)).unwrap();
        assert_eq!(layout(&out), want, "{file}");
        let v = vertices(&out);
        assert_eq!(v.len(), n + 1, "{file}");
        assert_eq!(v[n], v[a as usize], "{file}: the seam's copy");
        assert_ne!(v, vertices(&text), "{file}: moved");
        // Read back, it welds to the prototype's surface.
        let (mesh, _) = load_obj(&dir.path().join(file), &LoadOptions::default()).unwrap();
        assert_eq!(mesh.vertex_count(), n, "{file}");
    }
    // The fit's happiness and `animate`'s from the fit's own files agree.
    let read = |f: &str| {
        load_obj(&dir.path().join(f), &LoadOptions::default())
            .unwrap()
            .0
    };
    let (fitted, animated) = (read("o/expressions/happiness.obj"), read("h.obj"));
    let most = (fitted.positions.iter())
        .zip(&animated.positions)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f64::max);
    assert!(most < 1e-9, "{most}");
    assert_eq!(fitted.triangles, animated.triangles);
    // The glTF carries the file's texture coordinates: a vertex per (vertex, uv) pair,
    // one more than the mesh's (the seam's), each at its vertex's fitted place. Each
    // uv says its vertex here: v = k / n for vertex k, (0.25, 0.75) for the seam's copy.
    let glb = dir.path().join("o/morphed.glb");
    let g = gltf::Gltf::open(&glb).unwrap();
    let blob = g.blob.clone().unwrap();
    let prim = g.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|_| Some(&blob));
    let uv: Vec<[f32; 2]> = (reader.read_tex_coords(0))
        .expect("TEXCOORD_0")
        .into_f32()
        .collect();
    let at: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
    assert_eq!((uv.len(), at.len()), (n + 1, n + 1));
    let morphed = read("o/morphed.obj");
    for (t, p) in uv.iter().zip(&at) {
        // glTF's v runs down from the top, the file's up from the bottom.
        let v = if (t[0], 1.0 - t[1]) == (0.25, 0.75) {
            a as usize
        } else {
            ((1.0 - t[1]) * n as f32).round() as usize
        };
        let want = morphed.positions[v].as_vec3();
        assert!(
            glam::Vec3::from_array(*p).distance(want) < 1e-4,
            "{v}: {p:?} {want}"
        );
    }
    if let Some(validate) = crate::support::gltf_validator().as_mut() {
        let run = validate.arg(&glb).output().unwrap();
        let report = String::from_utf8_lossy(&run.stdout);
        let issues: serde_json::Value = serde_json::from_str(&report).unwrap();
        assert_eq!(issues["numErrors"], 0, "{report}");
        assert_eq!(issues["numWarnings"], 0, "{report}");
    }
}

/// The built-in head as a scan of it would come: 5% larger and moved.
fn builtin_head_as_scan() -> facemorph::mesh::TriMesh {
    let head = facemorph::rig::prototype::builtin_prototype().mesh;
    facemorph::mesh::TriMesh::new(
        (head.positions.iter())
            .map(|p| *p * 1.05 + glam::DVec3::new(0.5, -1.0, 0.25))
            .collect(),
        head.triangles,
    )
}

#[test]
fn a_target_as_ply_or_stl_fits_as_its_obj_does() {
    // The built-in head written as an ASCII PLY in double precision (the same bits as
    // its OBJ) and as a binary STL (f32, one triangle at a time): `inspect` reads the
    // same surface from each, and a fit onto the PLY is the fit onto the OBJ, byte for
    // byte; a folder of them is a batch of three.
    use facemorph::mesh::write_obj;
    let dir = tempfile::tempdir().unwrap();
    let target = builtin_head_as_scan();
    std::fs::create_dir(dir.path().join("scans")).unwrap();
    write_obj(&dir.path().join("scans/head.obj"), &target, &[]).unwrap();
    let mut ply = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        target.vertex_count(),
        target.triangle_count()
    );
    for p in &target.positions {
        ply += &format!("{} {} {}\n", p.x, p.y, p.z);
    }
    for t in &target.triangles {
        ply += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    std::fs::write(dir.path().join("scans/head.ply"), ply).unwrap();
    let mut stl = vec![0u8; 80];
    stl.extend((target.triangle_count() as u32).to_le_bytes());
    for t in &target.triangles {
        stl.extend([0u8; 12]);
        for &v in t {
            for x in target.positions[v as usize].to_array() {
                stl.extend((x as f32).to_le_bytes());
            }
        }
        stl.extend([0u8; 2]);
    }
    std::fs::write(dir.path().join("scans/head.stl"), stl).unwrap();
    let counts = |file: &str| {
        let (code, out, err) = facemorph(&["inspect", file], dir.path());
        assert_eq!(code, 0, "{file}: {err}");
        (out.lines())
            .filter(|l| {
                l.starts_with("vertices")
                    || l.starts_with("triangles")
                    || l.starts_with("boundaries")
            })
            .map(|l| l.split_whitespace().take(2).collect::<Vec<_>>().join(" "))
            .collect::<Vec<_>>()
    };
    let obj = counts("scans/head.obj");
    assert_eq!(obj.len(), 3, "{obj:?}");
    assert_eq!(counts("scans/head.ply"), obj);
    assert_eq!(counts("scans/head.stl"), obj, "the STL's corners welded");
    let fit = |file: &str, out: &str| {
        let args = [&["fit", "--target", file, "--out", out][..], &QUICK_FIT].concat();
        let (code, _, err) = facemorph(&args, dir.path());
        assert_eq!(code, 0, "{file}: {err}");
        std::fs::read(dir.path().join(out).join("morphed.obj")).unwrap()
    };
    assert_eq!(fit("scans/head.ply", "p"), fit("scans/head.obj", "o"));
    let (code, _, err) = facemorph(
        &[
            &["batch", "--targets", "scans", "--out", "b"][..],
            &QUICK_FIT,
        ]
        .concat(),
        dir.path(),
    );
    assert_eq!(code, 0, "{err}");
    for name in ["head", "head-2", "head-3"] {
        assert!(
            dir.path().join("b").join(name).join("morphed.obj").exists(),
            "{name}: {err}"
        );
    }
}

#[test]
fn a_target_that_is_no_surface_is_mended_and_fits_as_the_sound_one() {
    // The built-in head as a scan with three faults no surface has: a triangle using one
    // vertex twice, a fin (a third triangle on an edge) and five facets turned over.
    // `inspect` says what a fit mends (and, as a prototype is checked, refuses it); the
    // fit onto it is the fit onto the sound head, byte for byte, and says what it mended;
    // a correspondence table, which names the file's triangles, is refused on it.
    use facemorph::mesh::write_obj;
    let dir = tempfile::tempdir().unwrap();
    let sound = builtin_head_as_scan();
    let head = facemorph::rig::prototype::builtin_prototype().mesh;
    write_obj(&dir.path().join("sound.obj"), &sound, &[]).unwrap();
    let mut broken = sound.clone();
    let [a, b, c] = broken.triangles[100];
    let corners = broken.corners(100);
    let normal = (corners[1] - corners[0])
        .cross(corners[2] - corners[0])
        .normalize();
    // The fin's tip stands off the middle of edge (a, b), a millimetre out.
    let tip = 0.5 * (corners[0] + corners[1]) + 0.1 * normal;
    broken.positions.push(tip);
    let fin = (broken.positions.len() - 1) as u32;
    broken.triangles.push([a, b, fin]);
    broken.triangles.push([a, a, c]);
    for t in [7, 400, 1200, 2500, 4000] {
        broken.triangles[t].swap(1, 2);
    }
    write_obj(&dir.path().join("broken.obj"), &broken, &[]).unwrap();

    let (code, out, err) = facemorph(&["inspect", "broken.obj"], dir.path());
    assert_eq!(code, 0, "{err}");
    let mended = out.lines().find(|l| l.starts_with("mended")).expect(&out);
    for part in [
        "dropped 1 triangles that use a vertex twice",
        "dropped 1 triangles beyond the two an edge can have",
        "turned 5 triangles",
    ] {
        assert!(mended.contains(part), "{mended}");
    }
    let (code, _, err) = facemorph(&["inspect", "--no-mend", "broken.obj"], dir.path());
    assert_eq!(code, 1);
    assert!(err.contains("is degenerate"), "{err}");

    let fit = |file: &str, out: &str| {
        let args = [&["fit", "--target", file, "--out", out][..], &QUICK_FIT].concat();
        let (code, _, err) = facemorph(&args, dir.path());
        assert_eq!(code, 0, "{file}: {err}");
        let morphed = std::fs::read(dir.path().join(out).join("morphed.obj")).unwrap();
        let report: serde_json::Value = serde_json::from_slice(
            &std::fs::read(dir.path().join(out).join("report.json")).unwrap(),
        )
        .unwrap();
        (morphed, report, err)
    };
    let (want, clean, _) = fit("sound.obj", "s");
    let (got, report, err) = fit("broken.obj", "b");
    assert!(err.contains("mended into a surface"), "{err}");
    assert_eq!(
        report["target_mended"],
        serde_json::json!({"degenerate": 1, "non_manifold": 1, "flipped": 5})
    );
    assert!(clean.get("target_mended").is_none());
    assert!(got == want, "the mended scan fits differently");

    // Vertex v ↔ the first triangle that has it, all its weight on v.
    let mut csv = String::from("prototype_vertex,head_triangle,b0,b1,b2\n");
    for v in 0..head.vertex_count() as u32 {
        let (t, tri) = (head.triangles.iter().enumerate())
            .find(|(_, tri)| tri.contains(&v))
            .unwrap();
        let w = tri.map(|x| if x == v { 1 } else { 0 });
        csv += &format!("{v},{t},{},{},{}\n", w[0], w[1], w[2]);
    }
    std::fs::write(dir.path().join("truth.csv"), csv).unwrap();
    let score = |target: &str, out: &str| {
        let morphed = format!("{out}/morphed.obj");
        facemorph(
            &[
                "score",
                "--morphed",
                &morphed,
                "--target",
                target,
                "--correspondence",
                "truth.csv",
            ],
            dir.path(),
        )
    };
    let (code, _, err) = score("sound.obj", "s");
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = score("broken.obj", "b");
    assert_eq!(code, 1);
    assert!(
        err.contains("dropped 2 of its triangles") && err.contains("correspondence"),
        "{err}"
    );
}
