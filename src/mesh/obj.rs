//! OBJ input (through tobj) and output.
//!
//! tobj numbers vertices in order of first use per object, which would change a
//! prototype's identity. So the file's own `v` list is read first, in file order, and
//! every vertex tobj returns is mapped back to it by its exact coordinates. Vertices the
//! file repeats (exporters split vertices along UV or normal seams) are welded to the
//! first copy; the order of the remaining vertices is the file's order.

use rustc_hash::FxHashMap as HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::trimesh::coordinate_error;
use super::{MeshError, MeshFormat, ObjLayout, TriMesh};

/// How to read an OBJ file.
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// Weld vertices with bit-identical coordinates into the first of them (default on).
    /// Off keeps every `v` line as a vertex (indices stay the file's own); faces then
    /// use the first copy and the later copies are unreferenced.
    pub weld: bool,
    /// Mend what makes the mesh no surface instead of refusing it ([`super::mend`]),
    /// and leave out the vertices no triangle uses: for targets, which are only matched
    /// against (default off: a prototype's rig names its vertices and triangles, and
    /// its faults are refused by name).
    pub mend: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            weld: true,
            mend: false,
        }
    }
}

impl LoadOptions {
    /// A target's: welded and mended.
    pub fn target() -> LoadOptions {
        LoadOptions {
            weld: true,
            mend: true,
        }
    }
}

/// What loading did to the file's data, for `inspect` and for logs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadReport {
    /// `v` lines in the file.
    pub file_vertices: usize,
    /// Vertices dropped because an earlier vertex had the same coordinates.
    pub welded_vertices: usize,
    /// Faces with more than three corners, split into triangles.
    pub polygons_triangulated: usize,
    /// Vertices that no triangle uses (kept, so indices stay as in the file).
    pub unreferenced_vertices: usize,
    /// Triangles of zero area (collinear corners); kept.
    pub zero_area_triangles: usize,
    /// Triangles dropped because they repeat another's corners ([`drop_repeated_triangles`]).
    pub repeated_triangles: usize,
    /// What mending changed, where [`LoadOptions::mend`] asked for it.
    pub mended: super::Mended,
}

/// Reads and checks an OBJ mesh.
///
/// # Errors
/// A [`MeshError`] for a missing file, malformed text, an empty mesh, no triangles,
/// non-finite coordinates, out-of-range indices, degenerate triangles, or non-manifold
/// or inconsistently wound edges.
pub fn load_obj(path: &Path, options: &LoadOptions) -> Result<(TriMesh, LoadReport), MeshError> {
    parse_obj(&read_text(path)?, path, options)
}

/// [`load_obj`], with the file's layout: what writing a moved copy of it as the same
/// file needs ([`ObjLayout`], for a prototype).
///
/// # Errors
/// As [`load_obj`].
pub fn load_obj_with_layout(
    path: &Path,
    options: &LoadOptions,
) -> Result<(TriMesh, LoadReport, ObjLayout), MeshError> {
    let text = read_text(path)?;
    // A layout is a prototype's: its lines name the file's vertices, so nothing is mended
    // or left out.
    let options = LoadOptions {
        mend: false,
        ..options.clone()
    };
    let (mesh, report, vertex_of_line) = parse(&text, path, &options)?;
    let layout = ObjLayout::new(&text, &vertex_of_line, path);
    Ok((mesh, report, layout))
}

/// The file's text, refused where it is another mesh format or binary.
fn read_text(path: &Path) -> Result<String, MeshError> {
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    text_of(bytes, path)
}

/// A file's `bytes` as OBJ text, refused where they are another mesh format or binary.
pub(super) fn text_of(bytes: Vec<u8>, path: &Path) -> Result<String, MeshError> {
    let format = match MeshFormat::sniff(&bytes[..bytes.len().min(512)], bytes.len() as u64) {
        MeshFormat::Obj => None,
        MeshFormat::Ply => Some("a PLY file"),
        MeshFormat::Stl => Some("an STL file"),
        MeshFormat::Other(format) => Some(format),
    };
    if let Some(format) = format {
        return Err(MeshError::NotObj {
            path: path.to_path_buf(),
            format,
        });
    }
    // A byte no text has (in a binary STL's header and floats): not an OBJ.
    if bytes.iter().take(4096).any(|&b| b == 0) {
        return Err(MeshError::NotObj {
            path: path.to_path_buf(),
            format: "a binary file (a binary STL, say; an OBJ is text)",
        });
    }
    Ok(match String::from_utf8(bytes) {
        Ok(text) => text,
        // Text in another encoding (a Latin-1 comment or name): what an OBJ's
        // geometry says is ASCII, so the rest may be read loosely.
        Err(e) => String::from_utf8_lossy(e.as_bytes()).into_owned(),
    })
}

/// Drops triangles that repeat another's three corners, keeping file order: of copies
/// wound the same way one stays; a pair wound both ways goes whole. Such a pair is a fold
/// of no area that decimation leaves (quadric simplification of an ICT head to 6k
/// triangles made one); it shares its edges with the surface around it, so the mesh would
/// be refused as non-manifold, while without it the surface is the same.
fn drop_repeated_triangles(triangles: Vec<[u32; 3]>) -> Vec<[u32; 3]> {
    // The corners sorted, and whether sorting took an odd permutation (the other winding).
    let key = |t: &[u32; 3]| {
        let mut s = *t;
        s.sort_unstable();
        let rotations = [[t[0], t[1], t[2]], [t[1], t[2], t[0]], [t[2], t[0], t[1]]];
        (s, !rotations.contains(&s))
    };
    // Most files repeat none: the corner sets sorted side by side say so without a map
    // entry per triangle (half a second on a 1.4M-triangle scan).
    let mut sets: Vec<[u32; 3]> = triangles.iter().map(|t| key(t).0).collect();
    rayon::slice::ParallelSliceMut::par_sort_unstable(&mut sets[..]);
    if sets.windows(2).all(|w| w[0] != w[1]) {
        return triangles;
    }
    // Per set of corners: the triangles wound each way, in file order.
    let mut seen: HashMap<[u32; 3], [Vec<usize>; 2]> = HashMap::default();
    for (i, t) in triangles.iter().enumerate() {
        let (s, flipped) = key(t);
        seen.entry(s).or_default()[usize::from(flipped)].push(i);
    }
    if seen.len() == triangles.len() {
        return triangles;
    }
    let mut keep = vec![false; triangles.len()];
    for [ways, back] in seen.values() {
        // Opposite windings cancel pairwise; of what is left, the first copy stays.
        let (more, fewer) = if ways.len() >= back.len() {
            (ways, back)
        } else {
            (back, ways)
        };
        if more.len() > fewer.len() {
            keep[more[0]] = true;
        }
    }
    triangles
        .into_iter()
        .zip(keep)
        .filter_map(|(t, k)| k.then_some(t))
        .collect()
}

/// Parses OBJ text; `path` only names the source in errors.
///
/// # Errors
/// As [`load_obj`].
pub fn parse_obj(
    text: &str,
    path: &Path,
    options: &LoadOptions,
) -> Result<(TriMesh, LoadReport), MeshError> {
    parse(text, path, options).map(|(mesh, report, _)| (mesh, report))
}

/// [`parse_obj`], with the mesh vertex each `v` line was read into.
fn parse(
    text: &str,
    path: &Path,
    options: &LoadOptions,
) -> Result<(TriMesh, LoadReport, Vec<u32>), MeshError> {
    let scan = scan_file(text, path)?;
    if scan.positions.is_empty() {
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    }

    let Welded {
        positions,
        vertex_of_file: vertex_of_line,
        first_index,
    } = weld(&scan.positions, Some(&scan.lines), path, options)?;

    let load = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // Only positions and faces go to tobj: facemorph reads no texture coordinates,
    // normals or materials, and tobj 4.0 overflows on a vt/vn index far out of range
    // (a panic in debug builds; found by tests/fuzz.rs).
    let geometry = geometry_only(text);
    let mut reader = std::io::BufReader::new(geometry.as_bytes());
    let (models, _materials) =
        tobj::load_obj_buf(&mut reader, &load, |_| Err(tobj::LoadError::OpenFileFailed))
            .map_err(|e| tobj_error(e, text, path, scan.positions.len()))?;

    let mut triangles = Vec::new();
    for model in &models {
        let m = &model.mesh;
        // Map tobj's per-object vertex numbering back to ours by exact coordinates.
        let map: Vec<u32> = m
            .positions
            .chunks_exact(3)
            .map(|c| {
                let p = DVec3::new(c[0], c[1], c[2]);
                first_index
                    .get(&position_key(&p))
                    .copied()
                    .ok_or_else(|| MeshError::Parse {
                        path: path.to_path_buf(),
                        line: None,
                        message: format!("a face vertex at {p} matches no 'v' line"),
                    })
            })
            .collect::<Result<_, _>>()?;
        for t in m.indices.chunks_exact(3) {
            triangles.push([map[t[0] as usize], map[t[1] as usize], map[t[2] as usize]]);
        }
    }

    let (mesh, report) = checked_mesh(
        positions,
        triangles,
        (scan.positions.len(), scan.polygons),
        path,
        options,
    )?;
    Ok((mesh, report, vertex_of_line))
}

/// The bits of a position, for welding by exact coordinates.
fn position_key(p: &DVec3) -> [u64; 3] {
    [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]
}

/// A file's vertices, welded.
pub(super) struct Welded {
    /// The mesh's positions.
    pub positions: Vec<DVec3>,
    /// The mesh vertex each file vertex was read into.
    pub vertex_of_file: Vec<u32>,
    /// The mesh vertex at each coordinate triple (its bits).
    pub first_index: HashMap<[u64; 3], u32>,
}

/// A file's vertices checked (finite, within range; `lines` names each one's line where
/// the format has lines) and welded. With welding, later copies are dropped (file order
/// kept); without, every file vertex stays a vertex so indices are the file's own, and
/// faces use the first copy.
pub(super) fn weld(
    file_positions: &[DVec3],
    lines: Option<&[usize]>,
    path: &Path,
    options: &LoadOptions,
) -> Result<Welded, MeshError> {
    let mut first_index: HashMap<[u64; 3], u32> = HashMap::default();
    let mut positions = Vec::with_capacity(file_positions.len());
    let mut vertex_of_line = Vec::with_capacity(file_positions.len());
    for (i, p) in file_positions.iter().enumerate() {
        if let Some(e) = coordinate_error(*p, path, lines.map(|l| l[i]), i) {
            return Err(e);
        }
        let new = !first_index.contains_key(&position_key(p));
        if new || !options.weld {
            positions.push(*p);
        }
        if new {
            first_index.insert(position_key(p), (positions.len() - 1) as u32);
        }
        vertex_of_line.push(if options.weld {
            first_index[&position_key(p)]
        } else {
            (positions.len() - 1) as u32
        });
    }
    Ok(Welded {
        positions,
        vertex_of_file: vertex_of_line,
        first_index,
    })
}

/// The mesh of welded `positions` and `triangles`, with triangles that repeat another's
/// corners dropped, mended where `options` asks, and every check made, and what reading
/// it did; `file_vertices` and `polygons` are the file's counts.
pub(super) fn checked_mesh(
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    (file_vertices, polygons): (usize, usize),
    path: &Path,
    options: &LoadOptions,
) -> Result<(TriMesh, LoadReport), MeshError> {
    let before = triangles.len();
    let triangles = drop_repeated_triangles(triangles);
    let repeated = before - triangles.len();
    let mut mesh = TriMesh::new(positions, triangles);
    let mut mended = super::Mended::default();
    // A sound mesh is checked once; one the checks refuse for what mending mends is
    // mended and checked again.
    let mut checked = mesh.check(path);
    if options.mend
        && matches!(
            checked,
            Err(MeshError::DegenerateTriangle { .. }
                | MeshError::NonManifoldEdge { .. }
                | MeshError::InconsistentWinding { .. })
        )
    {
        (mesh, mended) = super::mend(&mesh);
        checked = mesh.check(path);
    }
    let welded = file_vertices - mesh.positions.len();
    // A degenerate triangle's error says whether welding made it.
    match checked {
        Err(MeshError::DegenerateTriangle {
            path,
            triangle,
            a,
            b,
            c,
            ..
        }) => {
            let hint = if welded > 0 {
                format!(
                    "; {welded} repeated vertices were welded, so two corners may have had the same coordinates in the file"
                )
            } else {
                String::new()
            };
            return Err(MeshError::DegenerateTriangle {
                path,
                triangle,
                a,
                b,
                c,
                hint,
            });
        }
        Err(e) => return Err(e),
        Ok(_) => {}
    }

    let used = mesh.referenced_vertices();
    let report = LoadReport {
        file_vertices,
        welded_vertices: welded,
        polygons_triangulated: polygons,
        unreferenced_vertices: used.iter().filter(|u| !**u).count(),
        zero_area_triangles: (0..mesh.triangle_count())
            .filter(|&t| mesh.triangle_normal(t).length_squared() == 0.0)
            .count(),
        repeated_triangles: repeated,
        mended,
    };
    // A target's vertices that no triangle uses (a scan's stray points, a fin's tip
    // mending dropped) are no part of its surface.
    let mesh = match options
        .mend
        .then(|| mesh.without_unused_vertices())
        .flatten()
    {
        Some(used) => used,
        None => mesh,
    };
    Ok((mesh, report))
}

/// `text` with only its `v`, `f`, `o` and `g` lines, each vertex cut to its
/// coordinates and each face corner to its vertex index (`7/3/2` → `7`); every other
/// line blank, so line numbers hold.
fn geometry_only(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("o" | "g") => out.push_str(line),
            // x y z, or x y z w: a colour after x y z (on some vertices and not others,
            // which tobj refuses) is not geometry.
            Some("v") => {
                let values: Vec<&str> = words.collect();
                let kept = if values.len() == 4 {
                    4
                } else {
                    values.len().min(3)
                };
                out.push('v');
                for v in &values[..kept] {
                    out.push(' ');
                    out.push_str(v);
                }
            }
            Some("f") => {
                out.push('f');
                for w in words {
                    out.push(' ');
                    out.push_str(w.split('/').next().unwrap_or(""));
                }
            }
            _ => {}
        }
        out.push('\n');
    }
    out
}

struct FileScan {
    positions: Vec<DVec3>,
    /// The line (from 1) of each position.
    lines: Vec<usize>,
    polygons: usize,
}

/// Reads the `v` lines in file order (exactly as tobj parses them: an optional fourth
/// value is a w that divides x, y, z; three more are a colour) and counts polygons.
fn scan_file(text: &str, path: &Path) -> Result<FileScan, MeshError> {
    let mut positions = Vec::new();
    let mut lines = Vec::new();
    let mut polygons = 0;
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let vals: Vec<&str> = words.collect();
                let num = |s: &str| {
                    s.parse::<f64>().map_err(|_| MeshError::Parse {
                        path: path.to_path_buf(),
                        line: Some(n + 1),
                        message: format!("'{s}' is not a number in vertex line '{line}'"),
                    })
                };
                if vals.len() < 3 {
                    return Err(MeshError::Parse {
                        path: path.to_path_buf(),
                        line: Some(n + 1),
                        message: format!("a vertex needs three coordinates: '{line}'"),
                    });
                }
                let mut p = DVec3::new(num(vals[0])?, num(vals[1])?, num(vals[2])?);
                if vals.len() == 4 {
                    p /= num(vals[3])?;
                }
                positions.push(p);
                lines.push(n + 1);
            }
            Some("f") if words.count() > 3 => polygons += 1,
            _ => {}
        }
    }
    Ok(FileScan {
        positions,
        lines,
        polygons,
    })
}

/// Turns a tobj error into one that names the line, finding the first face that
/// refers past the vertex list when that is the problem.
fn tobj_error(e: tobj::LoadError, text: &str, path: &Path, vertices: usize) -> MeshError {
    if e == tobj::LoadError::FaceVertexOutOfBounds || e == tobj::LoadError::FaceParseError {
        let mut seen_v = 0usize;
        let mut face = 0usize;
        for (n, line) in text.lines().enumerate() {
            let mut words = line.split_whitespace();
            match words.next() {
                Some("v") => seen_v += 1,
                Some("f") => {
                    for w in words {
                        let first = w.split('/').next().unwrap_or("");
                        match first.parse::<i64>() {
                            Ok(i) => {
                                let resolved = if i < 0 { seen_v as i64 + i } else { i - 1 };
                                if i == 0 || resolved < 0 || resolved as usize >= vertices {
                                    return MeshError::IndexOutOfRange {
                                        path: path.to_path_buf(),
                                        triangle: face,
                                        index: i.unsigned_abs(),
                                        vertices,
                                    };
                                }
                            }
                            Err(_) => {
                                return MeshError::Parse {
                                    path: path.to_path_buf(),
                                    line: Some(n + 1),
                                    message: format!("bad face index '{w}' in '{line}'"),
                                };
                            }
                        }
                    }
                    face += 1;
                }
                _ => {}
            }
        }
    }
    MeshError::Parse {
        path: path.to_path_buf(),
        line: None,
        message: e.to_string(),
    }
}

/// Writes `mesh` as OBJ, with `header` lines as comments. Coordinates are written in
/// Rust's shortest round-trip form, so reading the file back gives the same bits.
///
/// # Errors
/// [`MeshError::Write`] when the file cannot be created or written.
pub fn write_obj(path: &Path, mesh: &TriMesh, header: &[&str]) -> Result<(), MeshError> {
    let err = |source| MeshError::Write {
        path: PathBuf::from(path),
        source,
    };
    let file = std::fs::File::create(path).map_err(err)?;
    let mut w = std::io::BufWriter::new(file);
    write_obj_to(&mut w, mesh, header).map_err(err)?;
    w.flush().map_err(err)
}

/// Writes `mesh` as OBJ text to any writer.
///
/// # Errors
/// The writer's I/O error.
pub fn write_obj_to(w: &mut impl Write, mesh: &TriMesh, header: &[&str]) -> std::io::Result<()> {
    for h in header {
        writeln!(w, "# {h}")?;
    }
    for p in &mesh.positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for t in &mesh.triangles {
        writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
    }
    Ok(())
}
