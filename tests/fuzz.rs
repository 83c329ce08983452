//! Deterministic mutation fuzzing of the mesh readers (OBJ, PLY, STL) and the rig JSON parser: valid
//! inputs mutated byte by byte and line by line (and by numbers swapped for extreme
//! ones), every one parsed. None may panic or take long; each is either accepted as a
//! mesh that passes its checks or refused with an error that names the file (and, for
//! OBJ coordinates, the line). `FACEMORPH_FUZZ_CASES=N` sets the number of inputs per
//! parser (the suite runs 20000 OBJ and 2000 rig inputs; the README's million-input
//! run is this test in release with N = 1000000).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::time::{Duration, Instant};

use facemorph::mesh::{LoadOptions, parse_mesh, parse_obj};
use facemorph::rig::Rig;
use facemorph::rig::prototype::builtin_prototype;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A unit octahedron with a comment, a texture coordinate, normals, a quad and a
/// negative index: every kind of line the reader meets.
const OCTAHEDRON: &str = "# octahedron
v 1 0 0
v -1 0 0
v 0 1 0
v 0 -1 0
v 0 0 1
v 0 0 -1
vt 0.5 0.5
vn 0 0 1
f 1 3 5
f 3 2 5
f 2 4 5
f 4 1 5
f 3 1 6
f 2 3 6
f 4 2 6
f 1//1 4//1 -1//1
";

const PIECES: &[&str] = &[
    "0",
    "1",
    "-",
    ".",
    "e",
    "E",
    " ",
    "\n",
    "v",
    "f",
    "/",
    "#",
    "nan",
    "inf",
    "-1",
    "1e308",
    "-1e308",
    "1e13",
    "9999999999",
    "\t",
    "\r\n",
    "0x1",
    "\"",
    "{",
    "}",
    "[",
    "]",
    ",",
    ":",
];

fn cases(default: usize) -> usize {
    std::env::var("FACEMORPH_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// One random edit of `text`: a byte replaced, a piece inserted, a span deleted, a line
/// duplicated or dropped.
fn mutate(text: &str, rng: &mut StdRng) -> String {
    let mut s = text.to_string();
    for _ in 0..rng.random_range(1..=4) {
        let bytes = s.len().max(1);
        let at = |rng: &mut StdRng, s: &str| {
            let mut i = rng.random_range(0..bytes.min(s.len() + 1));
            while !s.is_char_boundary(i) {
                i -= 1;
            }
            i
        };
        match rng.random_range(0..5) {
            0 | 1 => {
                let i = at(rng, &s);
                let piece = PIECES[rng.random_range(0..PIECES.len())];
                s.insert_str(i, piece);
            }
            2 => {
                let i = at(rng, &s);
                let mut j = (i + rng.random_range(1..8)).min(s.len());
                while !s.is_char_boundary(j) {
                    j -= 1;
                }
                s.replace_range(i..j, "");
            }
            _ => {
                let lines: Vec<&str> = s.lines().collect();
                if lines.is_empty() {
                    continue;
                }
                let k = rng.random_range(0..lines.len());
                let mut out: Vec<&str> = lines.clone();
                if rng.random_bool(0.5) {
                    out.insert(k, lines[k]);
                } else {
                    out.remove(k);
                }
                s = out.join("\n");
            }
        }
    }
    s
}

/// Parses every mutated input under catch_unwind; returns (accepted, refused, slowest).
fn fuzz(
    seed: u64,
    n: usize,
    base: &str,
    mut parse: impl FnMut(&str) -> Result<(), String>,
    name: &str,
) -> (usize, usize, Duration) {
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut ok, mut refused, mut slowest) = (0, 0, Duration::ZERO);
    for case in 0..n {
        let input = mutate(base, &mut rng);
        let start = Instant::now();
        let result = catch_unwind(AssertUnwindSafe(|| parse(&input)));
        slowest = slowest.max(start.elapsed());
        match result {
            Ok(Ok(())) => ok += 1,
            Ok(Err(message)) => {
                assert!(
                    message.contains(name),
                    "case {case}: the error does not name {name}: {message}\ninput:\n{input}"
                );
                refused += 1;
            }
            Err(_) => panic!("case {case} panicked; input:\n{input}"),
        }
    }
    (ok, refused, slowest)
}

#[test]
fn mutated_obj_files_are_read_or_refused_by_name_never_panic() {
    let path = Path::new("fuzz.obj");
    let n = cases(20_000);
    let (ok, refused, slowest) = fuzz(
        1,
        n,
        OCTAHEDRON,
        |text| {
            let (mesh, _) =
                parse_obj(text, path, &LoadOptions::default()).map_err(|e| e.to_string())?;
            // What the reader accepts, the checks take or refuse by name too.
            mesh.check(path).map(|_| ()).map_err(|e| e.to_string())
        },
        "fuzz.obj",
    );
    eprintln!("{n} OBJ inputs: {ok} read, {refused} refused, slowest {slowest:?}");
    assert!(
        ok > n / 50 && refused > n / 50,
        "{ok} read, {refused} refused"
    );
    assert!(slowest < Duration::from_secs(1), "slowest {slowest:?}");
}

/// The octahedron as an ASCII PLY (with a colour and an edge element) and an ASCII STL.
fn octahedron_ply_and_stl() -> (String, String) {
    let o = crate::support::octahedron();
    let mut ply = String::from(
        "ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 8\nproperty list uchar int vertex_indices\nelement edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n",
    );
    for p in &o.positions {
        ply += &format!("{} {} {} 200\n", p.x, p.y, p.z);
    }
    for t in &o.triangles {
        ply += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    ply += "0 1\n";
    let mut stl = String::from("solid octahedron\n");
    for t in &o.triangles {
        stl += "facet normal 0 0 1\nouter loop\n";
        for &k in t {
            let p = o.positions[k as usize];
            stl += &format!("vertex {} {} {}\n", p.x, p.y, p.z);
        }
        stl += "endloop\nendfacet\n";
    }
    stl += "endsolid octahedron\n";
    (ply, stl)
}

/// Reads `bytes` as a mesh file named `name`, and checks what it accepts.
fn read_mesh(bytes: Vec<u8>, name: &str) -> Result<(), String> {
    let path = Path::new(name);
    let (mesh, _) = parse_mesh(bytes, path, &LoadOptions::default()).map_err(|e| e.to_string())?;
    mesh.check(path).map(|_| ()).map_err(|e| e.to_string())
}

#[test]
fn mutated_ply_and_stl_files_are_read_or_refused_by_name_never_panic() {
    let (ply, stl) = octahedron_ply_and_stl();
    let n = cases(5_000);
    for (seed, base, name) in [(3, &ply, "fuzz.ply"), (4, &stl, "fuzz.stl")] {
        let (ok, refused, slowest) = fuzz(
            seed,
            n,
            base,
            |text| read_mesh(text.as_bytes().to_vec(), name),
            name,
        );
        eprintln!("{n} {name} inputs: {ok} read, {refused} refused, slowest {slowest:?}");
        // An ASCII STL's reader is strict: few mutations leave it readable (1.4%).
        assert!(
            ok > n / 200 && refused > n / 50,
            "{name}: {ok} read, {refused} refused"
        );
        assert!(
            slowest < Duration::from_secs(1),
            "{name}: slowest {slowest:?}"
        );
    }
    // Binary files: bytes flipped, cut short or run on, counts and list lengths among them.
    let mut binary_ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    for x in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        binary_ply.extend(x.to_le_bytes());
    }
    binary_ply.push(3);
    for i in [0i32, 1, 2] {
        binary_ply.extend(i.to_le_bytes());
    }
    let mut binary_stl = vec![b' '; 80];
    binary_stl.extend(1u32.to_le_bytes());
    binary_stl.extend([0u8; 12]);
    for x in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        binary_stl.extend(x.to_le_bytes());
    }
    binary_stl.extend([0u8; 2]);
    let mut rng = StdRng::seed_from_u64(5);
    for (base, name) in [(&binary_ply, "fuzz.ply"), (&binary_stl, "fuzz.stl")] {
        let (mut ok, mut refused) = (0, 0);
        for case in 0..n {
            let mut bytes = base.clone();
            for _ in 0..rng.random_range(1..=3) {
                let i = rng.random_range(0..bytes.len());
                match rng.random_range(0..4) {
                    0 => bytes[i] = rng.random(),
                    1 => bytes.truncate(i),
                    2 => bytes.insert(i, rng.random()),
                    _ => bytes[i] = [0x00, 0xff, 0x7f, 0x80][rng.random_range(0..4)],
                }
                if bytes.is_empty() {
                    bytes.push(b'p');
                }
            }
            let input = bytes.clone();
            match catch_unwind(AssertUnwindSafe(|| read_mesh(bytes, name))) {
                Ok(Ok(())) => ok += 1,
                Ok(Err(message)) => {
                    assert!(message.contains(name), "case {case}: {message}");
                    refused += 1;
                }
                Err(_) => panic!("{name} case {case} panicked; input {input:?}"),
            }
        }
        eprintln!("{n} binary {name} inputs: {ok} read, {refused} refused");
        assert!(refused > n / 50, "{name}: {ok} read, {refused} refused");
    }
}

#[test]
fn mutated_rig_files_are_read_or_refused_by_name_never_panic() {
    let rig = serde_json::to_string(&builtin_prototype().rig).unwrap();
    let path = Path::new("fuzz.rig.json");
    let n = cases(2_000);
    let (ok, refused, slowest) = fuzz(
        2,
        n,
        &rig,
        |text| {
            Rig::parse(text, path)
                .map(|_| ())
                .map_err(|e| e.to_string())
        },
        "fuzz.rig.json",
    );
    eprintln!("{n} rig inputs: {ok} read, {refused} refused, slowest {slowest:?}");
    assert!(refused > n / 10, "{ok} read, {refused} refused");
    assert!(slowest < Duration::from_secs(1), "slowest {slowest:?}");
}

#[test]
fn extreme_finite_coordinates_are_refused_with_their_line() {
    for value in ["1e308", "-4e15"] {
        let text = OCTAHEDRON.replace("v -1 0 0", &format!("v {value} 0 0"));
        let e = parse_obj(&text, Path::new("big.obj"), &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("big.obj, line 3") && e.contains("vertex 1") && e.contains("beyond"),
            "{value}: {e}"
        );
    }
    // A head in micrometres is far inside the limit.
    let text = OCTAHEDRON.replace("v -1 0 0", "v -250000 0 0");
    assert!(parse_obj(&text, Path::new("um.obj"), &LoadOptions::default()).is_ok());
}
