//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};

use facemorph::gpu::{AdapterChoice, GpuContext, GpuOptions};

/// `true` under CI (`CI=true`), where skipping is not allowed.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// The ICT FaceKit data beside the checkout, or `None` (with a note) on a machine
/// without `../shared`. Under CI the data must be there.
pub fn ict_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/ict-facekit");
    if dir.join("prototype_5k.obj").exists() {
        Some(dir)
    } else if in_ci() {
        panic!(
            "CI=true but the shared data is missing at {}",
            dir.display()
        );
    } else {
        eprintln!(
            "skipped: this test needs ../shared/data/ict-facekit, which this machine does not have"
        );
        None
    }
}

/// A fresh device, preferring the CPU adapter (lavapipe) so results match CI. Without
/// an adapter the test is skipped with the reason, except under CI where it fails.
pub fn gpu_or_skip() -> Option<GpuContext> {
    let opts = GpuOptions {
        adapter: AdapterChoice::PreferCpu,
        ..GpuOptions::default()
    };
    match GpuContext::new(&opts) {
        Ok(ctx) => Some(ctx),
        Err(e) if in_ci() => panic!("CI=true and no GPU adapter: {e}"),
        Err(e) => {
            eprintln!("skipped: no GPU adapter on this machine ({e})");
            None
        }
    }
}

/// Writes `text` to `name` in a fresh temporary folder; returns (folder, path).
pub fn temp_file(name: &str, text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    std::fs::write(&path, text).expect("write temp file");
    (dir, path)
}

/// A small fit budget so the suite stays quick; the defaults are measured in README.
pub fn quick(seed: u64) -> facemorph::fit::FitParams {
    use facemorph::fit::FitParams;
    use facemorph::ga::GaParams;
    use facemorph::sampling::SamplingParams;
    let d = FitParams::default();
    FitParams {
        sampling: SamplingParams {
            planes: 24,
            heights: 36,
            ..d.sampling
        },
        ga: GaParams {
            population: 48,
            generations: 40,
            seed,
            ..d.ga
        },
        // A few rounds, so the polish runs in every fit without dominating the budget.
        polish: 5,
        ..d
    }
}

/// [`quick`] with the GA searching from the paper's start (the RBF of the detected
/// pairs, the lower-E start on this case) with the search's anchor, not refining the
/// dense stage's points: the paper's search, which the GA's own tests and the dense
/// stage's comparisons are about.
pub fn searching(seed: u64) -> facemorph::fit::FitParams {
    use facemorph::fit::{FitParams, GaPlan, Start};
    use facemorph::ga::GaParams;
    let q = quick(seed);
    FitParams {
        start: Start::Detected,
        anchor: GaPlan::SEARCH.anchor,
        ga: GaParams {
            projection: GaPlan::SEARCH.projection,
            ..q.ga
        },
        ..q
    }
}

/// The built-in prototype and the demo's target (the head remeshed and warped by the
/// default warp, in the frame), built once per test binary.
pub fn warped_case() -> &'static (
    facemorph::rig::Prototype,
    facemorph::synthetic::SyntheticTarget,
) {
    use facemorph::synthetic::{Warp, synthetic_target};
    static CASE: std::sync::OnceLock<(
        facemorph::rig::Prototype,
        facemorph::synthetic::SyntheticTarget,
    )> = std::sync::OnceLock::new();
    CASE.get_or_init(|| {
        let p = facemorph::rig::prototype::builtin_prototype();
        let t = synthetic_target(
            &p.mesh,
            &Warp::default(),
            &facemorph::mesh::Similarity::IDENTITY,
        );
        (p, t)
    })
}

/// The Khronos glTF validator (npm's `gltf-validator`, which `.ci/run` installs into
/// `target/gltf-validator`, or the `node_modules` folder `GLTF_VALIDATOR_MODULES`
/// names) as a command that takes a `.glb` path; `None` with a note where node or the
/// package is missing, except under CI, where it must be there.
pub fn gltf_validator() -> Option<std::process::Command> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let modules = std::env::var_os("GLTF_VALIDATOR_MODULES")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target/gltf-validator/node_modules"));
    let script = root.join("tests/support/gltf_validate.js");
    let found = modules.join("gltf-validator").exists()
        && std::process::Command::new("node")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
    if !found {
        let why = format!(
            "no node or no gltf-validator in {} (npm install --prefix target/gltf-validator gltf-validator)",
            modules.display()
        );
        assert!(!in_ci(), "CI=true but the glTF validator is missing: {why}");
        eprintln!("skipped: {why}");
        return None;
    }
    let mut cmd = std::process::Command::new("node");
    cmd.env("NODE_PATH", modules).arg(script);
    Some(cmd)
}

/// `mesh` with only `triangles` (of its own), unreferenced vertices dropped: a cut or
/// holed scan.
pub fn compact(
    mesh: &facemorph::mesh::TriMesh,
    triangles: Vec<[u32; 3]>,
) -> facemorph::mesh::TriMesh {
    let mut map = vec![u32::MAX; mesh.positions.len()];
    let mut positions = Vec::new();
    let triangles = triangles
        .iter()
        .map(|t| {
            t.map(|v| {
                if map[v as usize] == u32::MAX {
                    map[v as usize] = positions.len() as u32;
                    positions.push(mesh.positions[v as usize]);
                }
                map[v as usize]
            })
        })
        .collect();
    facemorph::mesh::TriMesh::new(positions, triangles)
}

/// The unit octahedron, its triangles wound outward.
pub fn octahedron() -> facemorph::mesh::TriMesh {
    let p = vec![
        glam::DVec3::X,
        glam::DVec3::NEG_X,
        glam::DVec3::Y,
        glam::DVec3::NEG_Y,
        glam::DVec3::Z,
        glam::DVec3::NEG_Z,
    ];
    let t = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    facemorph::mesh::TriMesh::new(p, t)
}

/// A grid of `cols` × `rows` cells, two triangles each, counter-clockwise seen from +z
/// where `place` keeps the grid's layout; vertex `j·(cols + 1) + i` at `place(i, j)`.
pub fn grid(
    cols: u32,
    rows: u32,
    place: impl Fn(u32, u32) -> glam::DVec3,
) -> facemorph::mesh::TriMesh {
    let positions = (0..=rows)
        .flat_map(|j| (0..=cols).map(move |i| (i, j)))
        .map(|(i, j)| place(i, j))
        .collect();
    let at = |i: u32, j: u32| j * (cols + 1) + i;
    let mut triangles = Vec::new();
    for j in 0..rows {
        for i in 0..cols {
            triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    facemorph::mesh::TriMesh::new(positions, triangles)
}
