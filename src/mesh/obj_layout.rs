//! A prototype's OBJ file as its author laid it out, so that a morphed or posed copy is
//! written as the same file with its vertices moved.
//!
//! A pipeline built on a prototype reads its file: blendshapes and skin weights by `v`
//! line, textures by `vt`, materials by group. Reading welds the `v` lines an exporter
//! split along UV seams and triangulates polygons, which is what fitting needs; writing
//! the fitted mesh as those welded triangles would hand the pipeline a different mesh.
//! So every line but the `v` lines' coordinates is kept: the same `v` lines in the same
//! order (a welded copy at its vertex's place), the texture coordinates, groups,
//! objects, smoothing groups, materials and polygons. Normals (`vn`) are left out and
//! the faces' references to them dropped, since they would be the prototype's; every
//! viewer computes them.

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::MeshError;

/// The line after which a copy holds the prototype's file.
const MARKER: &str = "# the prototype's own file from here, its vertices moved\n";

/// The lines of an OBJ file, less the `v` lines' coordinates ([`ObjLayout::write`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjLayout {
    lines: Vec<Line>,
    /// The mesh vertex the file's `v` lines were read into, the largest plus one.
    vertices: usize,
}

#[derive(Debug, Clone, PartialEq)]
enum Line {
    /// A `v` line: the mesh vertex it was read into (welded copies share one) and what
    /// followed its coordinates that is kept (a vertex colour), with its space.
    Vertex { vertex: u32, colour: String },
    /// Any other line, as it is written out.
    Text(String),
}

impl ObjLayout {
    /// The layout of OBJ `text`, whose `k`-th `v` line was read into mesh vertex
    /// `vertex_of_line[k]`; `source` is the file, whose folder `mtllib` names are
    /// relative to.
    pub(super) fn new(text: &str, vertex_of_line: &[u32], source: &Path) -> ObjLayout {
        let folder = source.parent().unwrap_or(Path::new(""));
        let mut vertex_lines = vertex_of_line.iter();
        let mut lines = Vec::new();
        // A copy facemorph wrote: its own header goes, so copies of copies do not pile
        // headers up.
        let body = match text.find(MARKER) {
            Some(at) => &text[at + MARKER.len()..],
            None => text,
        };
        for line in body.lines() {
            let mut words = line.split_whitespace();
            match words.next() {
                Some("v") => {
                    let Some(&vertex) = vertex_lines.next() else {
                        continue;
                    };
                    // x y z r g b: the colour stays; x y z w: w was divided out.
                    let values: Vec<&str> = words.collect();
                    let colour = if values.len() == 6 {
                        format!(" {}", values[3..].join(" "))
                    } else {
                        String::new()
                    };
                    lines.push(Line::Vertex { vertex, colour });
                }
                Some("vn") => {}
                Some("f") => {
                    let corners: Vec<&str> = words.map(without_normal).collect();
                    lines.push(Line::Text(format!("f {}", corners.join(" "))));
                }
                Some("mtllib") => {
                    lines.push(Line::Text(mtllib_from(folder, words.collect(), line)));
                }
                _ => lines.push(Line::Text(line.to_string())),
            }
        }
        ObjLayout {
            lines,
            vertices: vertex_of_line
                .iter()
                .map(|&v| v as usize + 1)
                .max()
                .unwrap_or(0),
        }
    }

    /// The `v` lines of the file.
    pub fn vertex_lines(&self) -> usize {
        (self.lines.iter())
            .filter(|l| matches!(l, Line::Vertex { .. }))
            .count()
    }

    /// Writes the file with its `v` lines at `positions` (indexed as the mesh the
    /// layout was read with), after `header` as comments.
    ///
    /// # Errors
    /// [`MeshError::Write`] when the file cannot be written, or when `positions` has
    /// fewer vertices than the layout names (a mesh other than the one it was read
    /// with).
    pub fn write(
        &self,
        path: &Path,
        positions: &[DVec3],
        header: &[&str],
    ) -> Result<(), MeshError> {
        let err = |source| MeshError::Write {
            path: PathBuf::from(path),
            source,
        };
        if positions.len() < self.vertices {
            return Err(err(std::io::Error::other(format!(
                "the prototype's OBJ layout names {} vertices, the mesh to write has {}",
                self.vertices,
                positions.len()
            ))));
        }
        let file = std::fs::File::create(path).map_err(err)?;
        let mut w = std::io::BufWriter::new(file);
        self.write_to(&mut w, positions, header).map_err(err)?;
        w.flush().map_err(err)
    }

    fn write_to(
        &self,
        w: &mut impl Write,
        positions: &[DVec3],
        header: &[&str],
    ) -> std::io::Result<()> {
        for h in header {
            writeln!(w, "# {h}")?;
        }
        // Its comments speak of the prototype, in its units.
        write!(w, "{MARKER}")?;
        for line in &self.lines {
            match line {
                Line::Vertex { vertex, colour } => {
                    let p = positions[*vertex as usize];
                    writeln!(w, "v {} {} {}{colour}", p.x, p.y, p.z)?;
                }
                Line::Text(text) => writeln!(w, "{text}")?,
            }
        }
        Ok(())
    }
}

/// The texture coordinates of a prototype's file per triangle corner
/// ([`ObjLayout::textured_corners`]): what a glTF needs, one vertex per distinct
/// (vertex, texture coordinate) pair, so a UV seam splits a vertex in two.
#[derive(Debug, Clone, PartialEq)]
pub struct TexturedCorners {
    /// Each glTF vertex: the mesh vertex it is and its (u, v) as the file gives them.
    pub corners: Vec<(u32, [f32; 2])>,
    /// The file's faces split into fans (as reading split them), over `corners`.
    pub triangles: Vec<[u32; 3]>,
}

impl ObjLayout {
    /// The file's texture coordinates per triangle corner, where it has them on every
    /// face; `None` for a file without them (or with faces that lack them).
    pub fn textured_corners(&self) -> Option<TexturedCorners> {
        let mut vertex_of_line: Vec<u32> = Vec::new();
        let mut uvs: Vec<[f32; 2]> = Vec::new();
        let mut corner_of = rustc_hash::FxHashMap::<(u32, usize), u32>::default();
        let mut corners = Vec::new();
        let mut triangles = Vec::new();
        for line in &self.lines {
            let text = match line {
                Line::Vertex { vertex, .. } => {
                    vertex_of_line.push(*vertex);
                    continue;
                }
                Line::Text(text) => text,
            };
            let mut words = text.split_whitespace();
            match words.next() {
                Some("vt") => {
                    let u = words.next()?.parse().ok()?;
                    let v = words.next().map_or(Some(0.0), |w| w.parse().ok())?;
                    uvs.push([u, v]);
                }
                Some("f") => {
                    let mut face = Vec::new();
                    for corner in words {
                        let mut parts = corner.split('/');
                        let v = resolve(parts.next()?, vertex_of_line.len())?;
                        let t = resolve(parts.next().filter(|t| !t.is_empty())?, uvs.len())?;
                        let key = (vertex_of_line[v], t);
                        let next = corners.len() as u32;
                        let c = *corner_of.entry(key).or_insert(next);
                        if c == next {
                            corners.push((key.0, uvs[t]));
                        }
                        face.push(c);
                    }
                    for k in 1..face.len().saturating_sub(1) {
                        triangles.push([face[0], face[k], face[k + 1]]);
                    }
                }
                _ => {}
            }
        }
        (!triangles.is_empty()).then_some(TexturedCorners { corners, triangles })
    }
}

/// An OBJ index (from 1, or negative from the end) among `count` so far, from 0.
fn resolve(index: &str, count: usize) -> Option<usize> {
    let i: i64 = index.parse().ok()?;
    let from_zero = if i < 0 { count as i64 + i } else { i - 1 };
    (0..count as i64)
        .contains(&from_zero)
        .then_some(from_zero as usize)
}

/// A face corner without its normal: `7/3/2` → `7/3`, `7//2` → `7`.
fn without_normal(corner: &str) -> &str {
    let mut parts = corner.splitn(3, '/');
    let v = parts.next().unwrap_or("");
    match parts.next() {
        Some(t) if !t.is_empty() => &corner[..v.len() + 1 + t.len()],
        _ => v,
    }
}

/// A `mtllib` line naming its files from wherever the copy is written: each file that
/// exists beside the source by its absolute path (a name with a space in it could not
/// be written so, and stays as it was).
fn mtllib_from(folder: &Path, names: Vec<&str>, line: &str) -> String {
    let resolved: Option<Vec<String>> = (names.iter())
        .map(|n| {
            let p = std::fs::canonicalize(folder.join(n)).ok()?;
            let s = p.to_str()?.to_string();
            (!s.contains(char::is_whitespace)).then_some(s)
        })
        .collect();
    match resolved {
        Some(paths) if !paths.is_empty() => format!("mtllib {}", paths.join(" ")),
        _ => line.to_string(),
    }
}

/// Writes a mesh that has the prototype's vertices: as `layout` lays them out where
/// the prototype came from a file, else as the mesh's own triangles ([`super::write_obj`]).
///
/// # Errors
/// As [`ObjLayout::write`].
pub fn write_prototype_obj(
    path: &Path,
    mesh: &super::TriMesh,
    layout: Option<&ObjLayout>,
    header: &[&str],
) -> Result<(), MeshError> {
    match layout {
        Some(layout) => layout.write(path, &mesh.positions, header),
        None => super::write_obj(path, mesh, header),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{LoadOptions, LoadReport, TriMesh, load_obj, load_obj_with_layout};

    /// Two quads with texture coordinates, normals, a group, a material, a colour and
    /// a `v` line repeated along a UV seam (line 5 = line 2, used by the second quad).
    const QUADS: &str = "# two quads\nmtllib nowhere.mtl\nv 0 0 0\nv 1 0 0 0.5 0.5 0.5\nv 1 1 0\nv 0 1 0\nv 1 0 0 0.5 0.5 0.5\nv 2 0 0\nv 2 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\ng skin\nusemtl face\ns 1\nf 1/1/1 2/2/1 3/3/1 4/4/1\nf 5/1/1 6/2/1 7/3/1 3/4/1\n";

    /// [`QUADS`] read from a file in a folder of its own (kept while the folder is).
    fn quads() -> (tempfile::TempDir, TriMesh, LoadReport, ObjLayout) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("quads.obj");
        std::fs::write(&path, QUADS).unwrap();
        let (mesh, report, layout) = load_obj_with_layout(&path, &LoadOptions::default()).unwrap();
        (dir, mesh, report, layout)
    }

    fn written(layout: &ObjLayout, positions: &[DVec3]) -> String {
        let mut out = Vec::new();
        layout.write_to(&mut out, positions, &["moved"]).unwrap();
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn a_moved_copy_keeps_every_line_but_the_coordinates_and_normals() {
        let (dir, mesh, report, layout) = quads();
        assert_eq!(mesh.positions.len(), 6, "the seam's copy is welded");
        assert_eq!(report.welded_vertices, 1);
        assert_eq!(layout.vertex_lines(), 7);
        let moved: Vec<DVec3> = mesh
            .positions
            .iter()
            .map(|p| *p + DVec3::new(10.0, 0.0, 0.0))
            .collect();
        let text = written(&layout, &moved);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "# moved");
        assert_eq!(lines[2], "# two quads");
        // The material file does not exist, so its line stays as written.
        assert_eq!(lines[3], "mtllib nowhere.mtl");
        let v: Vec<&str> = lines
            .iter()
            .copied()
            .filter(|l| l.starts_with("v "))
            .collect();
        assert_eq!(
            v,
            [
                "v 10 0 0",
                "v 11 0 0 0.5 0.5 0.5",
                "v 11 1 0",
                "v 10 1 0",
                "v 11 0 0 0.5 0.5 0.5",
                "v 12 0 0",
                "v 12 1 0"
            ]
        );
        for kept in [
            "vt 1 1",
            "g skin",
            "usemtl face",
            "s 1",
            "f 1/1 2/2 3/3 4/4",
            "f 5/1 6/2 7/3 3/4",
        ] {
            assert!(lines.contains(&kept), "{kept} missing from\n{text}");
        }
        assert!(!text.contains("vn"), "{text}");
        // Read back, it is the same surface, moved.
        let back = dir.path().join("back.obj");
        std::fs::write(&back, &text).unwrap();
        let (again, _) = load_obj(&back, &LoadOptions::default()).unwrap();
        assert_eq!(again.triangles, mesh.triangles);
        assert_eq!(again.positions, moved);
    }

    #[test]
    fn a_copy_of_a_copy_has_one_header() {
        let (dir, mesh, _, layout) = quads();
        let copy = dir.path().join("copy.obj");
        layout.write(&copy, &mesh.positions, &["first"]).unwrap();
        let (_, _, again) = load_obj_with_layout(&copy, &LoadOptions::default()).unwrap();
        assert_eq!(again, layout);
        let text = written(&again, &mesh.positions);
        assert_eq!(text.matches(MARKER).count(), 1, "{text}");
        assert!(!text.contains("# first"), "{text}");
    }

    #[test]
    fn texture_coordinates_split_a_vertex_only_at_a_seam() {
        let (dir, mesh, _, layout) = quads();
        let t = layout.textured_corners().unwrap();
        // Eight (vertex, uv) pairs: vertex 1 with uv 2 and, through the seam's copy
        // (line 5), uv 1; vertex 2 with uv 3 and uv 4.
        let want: Vec<(u32, [f32; 2])> = vec![
            (0, [0.0, 0.0]),
            (1, [1.0, 0.0]),
            (2, [1.0, 1.0]),
            (3, [0.0, 1.0]),
            (1, [0.0, 0.0]),
            (4, [1.0, 0.0]),
            (5, [1.0, 1.0]),
            (2, [0.0, 1.0]),
        ];
        assert_eq!(t.corners, want);
        assert_eq!(
            t.triangles,
            vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]]
        );
        // The same surface as the welded mesh: each triangle's corners are its vertices.
        for (tri, m) in t.triangles.iter().zip(&mesh.triangles) {
            assert_eq!(tri.map(|c| t.corners[c as usize].0), *m);
        }
        // Without texture coordinates on every face, none.
        let plain = dir.path().join("plain.obj");
        std::fs::write(&plain, "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3\n").unwrap();
        let (_, _, layout) = load_obj_with_layout(&plain, &LoadOptions::default()).unwrap();
        assert!(layout.textured_corners().is_none());
    }

    #[test]
    fn corners_lose_only_their_normals() {
        assert_eq!(without_normal("7/3/2"), "7/3");
        assert_eq!(without_normal("7//2"), "7");
        assert_eq!(without_normal("7/3"), "7/3");
        assert_eq!(without_normal("-1/-1/-1"), "-1/-1");
        assert_eq!(without_normal("12"), "12");
    }

    #[test]
    fn an_existing_material_file_is_named_from_anywhere() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("skin.mtl"), "newmtl face\n").unwrap();
        let line = mtllib_from(dir.path(), vec!["skin.mtl"], "mtllib skin.mtl");
        let named = line.strip_prefix("mtllib ").unwrap();
        assert!(Path::new(named).is_absolute(), "{line}");
        assert_eq!(std::fs::read_to_string(named).unwrap(), "newmtl face\n");
        assert_eq!(
            mtllib_from(dir.path(), vec!["gone.mtl"], "mtllib gone.mtl"),
            "mtllib gone.mtl"
        );
    }

    #[test]
    fn a_mesh_smaller_than_the_layout_is_refused() {
        let (dir, _, _, layout) = quads();
        let e = layout
            .write(&dir.path().join("out.obj"), &[DVec3::ZERO; 3], &[])
            .unwrap_err();
        assert!(format!("{e:#}").contains("cannot write"), "{e}");
        assert!(
            std::error::Error::source(&e)
                .unwrap()
                .to_string()
                .contains("names 6 vertices"),
            "{e}"
        );
    }
}
