//! Scans as PLY and STL, which scanners and photogrammetry write as often as OBJ: read
//! with kept crates (ply-rs-bw, stl_io) into the same welded and checked mesh an OBJ
//! gives ([`load_mesh`]). A prototype stays an OBJ: its rig and its layout
//! ([`super::ObjLayout`]) are the OBJ's.

use std::path::Path;

use glam::DVec3;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{Property, PropertyAccess, PropertyAccessResult};

use super::obj::{checked_mesh, text_of, weld};
use super::{LoadOptions, LoadReport, MeshError, TriMesh, parse_obj};

/// What a mesh file is, from its first bytes and its length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    Obj,
    Ply,
    Stl,
    /// Read by no one here: named in the refusal ([`MeshError::NotObj`]).
    Other(&'static str),
}

impl MeshFormat {
    /// The format of a file that starts with `head` (its first 512 bytes or all of it)
    /// and is `len` bytes long. A binary STL is told by its length (84 bytes and 50 a
    /// triangle), since its 80-byte header may say anything, "solid" included.
    pub fn sniff(head: &[u8], len: u64) -> MeshFormat {
        let starts = |magic: &[u8]| {
            head.starts_with(magic)
                && head
                    .get(magic.len())
                    .is_none_or(|c| c.is_ascii_whitespace())
        };
        if head.len() >= 84 {
            let triangles = u32::from_le_bytes([head[80], head[81], head[82], head[83]]);
            if len == 84 + 50 * u64::from(triangles) && (triangles > 0 || len == 84) {
                return MeshFormat::Stl;
            }
        }
        if starts(b"ply") {
            MeshFormat::Ply
        } else if starts(b"solid") && head.windows(5).any(|w| w == b"facet") {
            MeshFormat::Stl
        } else if starts(b"OFF") || starts(b"COFF") || starts(b"NOFF") {
            MeshFormat::Other("an OFF file")
        } else if head.starts_with(b"glTF") {
            MeshFormat::Other("a binary glTF file (.glb)")
        } else {
            MeshFormat::Obj
        }
    }
}

/// Reads and checks a mesh file: OBJ ([`super::load_obj`]), PLY (ASCII or binary, the
/// `vertex` element's x, y, z and the `face` element's `vertex_indices`, polygons split
/// into fans) or STL (ASCII or binary), told apart by their content, not their names.
/// PLY and STL vertices are welded by exact coordinates as an OBJ's are (an STL repeats
/// each at every triangle).
///
/// # Errors
/// As [`super::load_obj`], and [`MeshError::Parse`] for a PLY or STL the crates cannot read.
pub fn load_mesh(path: &Path, options: &LoadOptions) -> Result<(TriMesh, LoadReport), MeshError> {
    let io = |source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    };
    parse_mesh(std::fs::read(path).map_err(io)?, path, options)
}

/// [`load_mesh`] of a file's `bytes`; `path` only names it in errors.
///
/// # Errors
/// As [`load_mesh`].
pub fn parse_mesh(
    bytes: Vec<u8>,
    path: &Path,
    options: &LoadOptions,
) -> Result<(TriMesh, LoadReport), MeshError> {
    let head = &bytes[..bytes.len().min(512)];
    match MeshFormat::sniff(head, bytes.len() as u64) {
        MeshFormat::Ply => read_ply(&bytes, path, options),
        MeshFormat::Stl => read_stl(&bytes, path, options),
        MeshFormat::Obj | MeshFormat::Other(_) => parse_obj(&text_of(bytes, path)?, path, options),
    }
}

fn parse_error(path: &Path, what: &str, e: impl std::fmt::Display) -> MeshError {
    MeshError::Parse {
        path: path.to_path_buf(),
        line: None,
        message: format!("{what}: {e}"),
    }
}

/// The file's vertices and faces (indices into them, any number of corners) welded,
/// triangulated as fans and checked.
fn assemble(
    file_positions: &[DVec3],
    faces: &[Vec<i64>],
    path: &Path,
    options: &LoadOptions,
) -> Result<(TriMesh, LoadReport), MeshError> {
    if file_positions.is_empty() {
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    }
    let welded = weld(file_positions, None, path, options)?;
    let vertex_of = &welded.vertex_of_file;
    let mut triangles = Vec::with_capacity(faces.len());
    let mut polygons = 0;
    for (f, face) in faces.iter().enumerate() {
        let corner = |i: i64| {
            (usize::try_from(i).ok())
                .and_then(|i| vertex_of.get(i).copied())
                .ok_or_else(|| MeshError::IndexOutOfRange {
                    path: path.to_path_buf(),
                    triangle: f,
                    index: i.unsigned_abs(),
                    vertices: file_positions.len(),
                })
        };
        if face.len() > 3 {
            polygons += 1;
        }
        for k in 1..face.len().saturating_sub(1) {
            triangles.push([corner(face[0])?, corner(face[k])?, corner(face[k + 1])?]);
        }
    }
    checked_mesh(
        welded.positions,
        triangles,
        (file_positions.len(), polygons),
        path,
        options,
    )
}

/// A PLY vertex: its x, y, z (any numeric type), every other property left alone.
#[derive(Default)]
struct PlyVertex([f64; 3]);

impl PropertyAccess for PlyVertex {
    fn new() -> Self {
        PlyVertex::default()
    }

    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let axis = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return PropertyAccessResult::Ignored,
        };
        self.0[axis] = match property {
            Property::Float(v) => f64::from(v),
            Property::Double(v) => v,
            Property::Char(v) => f64::from(v),
            Property::UChar(v) => f64::from(v),
            Property::Short(v) => f64::from(v),
            Property::UShort(v) => f64::from(v),
            Property::Int(v) => f64::from(v),
            Property::UInt(v) => f64::from(v),
            _ => return PropertyAccessResult::UnsupportedType,
        };
        PropertyAccessResult::Set
    }
}

/// A PLY face: its corners' vertex indices (`vertex_indices`, or `vertex_index` as some
/// writers name it), any integer type.
#[derive(Default)]
struct PlyFace(Vec<i64>);

impl PropertyAccess for PlyFace {
    fn new() -> Self {
        PlyFace::default()
    }

    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        if name != "vertex_indices" && name != "vertex_index" {
            return PropertyAccessResult::Ignored;
        }
        self.0 = match property {
            Property::ListChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListInt(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUInt(v) => v.into_iter().map(i64::from).collect(),
            _ => return PropertyAccessResult::UnsupportedType,
        };
        PropertyAccessResult::Set
    }
}

/// Any other PLY element (edges, materials, a camera), read past.
struct PlySkipped;

impl PropertyAccess for PlySkipped {
    fn new() -> Self {
        PlySkipped
    }
}

fn read_ply(
    bytes: &[u8],
    path: &Path,
    options: &LoadOptions,
) -> Result<(TriMesh, LoadReport), MeshError> {
    let mut reader = Reader::new(std::io::BufReader::new(bytes));
    let vertex_parser = Parser::<PlyVertex>::new();
    let face_parser = Parser::<PlyFace>::new();
    let skip_parser = Parser::<PlySkipped>::new();
    let header = (vertex_parser.read_header(&mut reader))
        .map_err(|e| parse_error(path, "a PLY header facemorph cannot read", e))?;
    let (mut vertices, mut faces) = (Vec::new(), Vec::new());
    // The elements in the order the header gives, as the payload holds them.
    for element in header.elements.values() {
        let what = format!("the PLY's '{}' element", element.name);
        match element.name.as_str() {
            "vertex" => {
                vertices = (vertex_parser.read_payload_for_element(&mut reader, element, &header))
                    .map_err(|e| parse_error(path, &what, e))?;
            }
            "face" => {
                faces = (face_parser.read_payload_for_element(&mut reader, element, &header))
                    .map_err(|e| parse_error(path, &what, e))?;
            }
            _ => {
                (skip_parser.read_payload_for_element(&mut reader, element, &header))
                    .map_err(|e| parse_error(path, &what, e))?;
            }
        }
    }
    let positions: Vec<DVec3> = vertices.iter().map(|v| DVec3::from_array(v.0)).collect();
    let faces: Vec<Vec<i64>> = faces.into_iter().map(|f| f.0).collect();
    assemble(&positions, &faces, path, options)
}

fn read_stl(
    bytes: &[u8],
    path: &Path,
    options: &LoadOptions,
) -> Result<(TriMesh, LoadReport), MeshError> {
    let mut cursor = std::io::Cursor::new(bytes);
    let stl = stl_io::read_stl(&mut cursor)
        .map_err(|e| parse_error(path, "an STL facemorph cannot read", e))?;
    let positions: Vec<DVec3> = (stl.vertices.iter())
        .map(|v| DVec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
        .collect();
    let faces: Vec<Vec<i64>> = (stl.faces.iter())
        .map(|f| f.vertices.iter().map(|&i| i as i64).collect())
        .collect();
    assemble(&positions, &faces, path, options)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::load_obj;

    /// Two triangles of a unit square, as `load_obj` reads them.
    fn square_obj() -> TriMesh {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("square.obj");
        std::fs::write(&path, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
        load_obj(&path, &LoadOptions::default()).unwrap().0
    }

    fn read(name: &str, bytes: &[u8]) -> Result<(TriMesh, LoadReport), MeshError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        load_mesh(&path, &LoadOptions::default())
    }

    #[test]
    fn an_ascii_ply_with_extra_properties_and_elements_reads_as_the_obj_does() {
        let ply = "ply\nformat ascii 1.0\ncomment a scan\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nelement edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 255\n0 1 0 9 9 9\n4 0 1 2 3\n0 2\n";
        let (mesh, report) = read("square.ply", ply.as_bytes()).unwrap();
        let obj = square_obj();
        assert_eq!(mesh.positions, obj.positions);
        assert_eq!(mesh.triangles, obj.triangles);
        assert_eq!(report.polygons_triangulated, 1);
    }

    #[test]
    fn a_binary_ply_reads_in_double_precision() {
        let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar uint vertex_index\nend_header\n".to_vec();
        let corners = [[0.1, 0.2, 0.3], [1.0, 0.0, 0.0], [0.0, 1.0, 1e-9]];
        for c in corners {
            for x in c {
                ply.extend_from_slice(&f64::to_le_bytes(x));
            }
        }
        ply.push(3);
        for i in [0u32, 1, 2] {
            ply.extend_from_slice(&i.to_le_bytes());
        }
        let (mesh, _) = read("t.ply", &ply).unwrap();
        assert_eq!(mesh.positions[0], DVec3::new(0.1, 0.2, 0.3));
        assert_eq!(mesh.positions[2].z, 1e-9);
        assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
    }

    #[test]
    fn stl_ascii_and_binary_weld_into_the_obj_mesh() {
        let obj = square_obj();
        let mut ascii = String::from("solid square\n");
        let mut binary = vec![b' '; 80];
        // A binary header that says "solid" too, as some exporters write it.
        binary[..5].copy_from_slice(b"solid");
        binary.extend_from_slice(&(obj.triangles.len() as u32).to_le_bytes());
        for t in &obj.triangles {
            ascii += "facet normal 0 0 1\nouter loop\n";
            binary.extend_from_slice(&[0u8; 12]);
            for &v in t {
                let p = obj.positions[v as usize];
                ascii += &format!("vertex {} {} {}\n", p.x, p.y, p.z);
                for x in [p.x, p.y, p.z] {
                    binary.extend_from_slice(&(x as f32).to_le_bytes());
                }
            }
            ascii += "endloop\nendfacet\n";
            binary.extend_from_slice(&[0u8; 2]);
        }
        ascii += "endsolid square\n";
        for (name, bytes) in [("a.stl", ascii.as_bytes()), ("b.stl", &binary[..])] {
            let (mesh, report) = read(name, bytes).unwrap();
            assert_eq!(mesh.positions.len(), 4, "{name}: welded");
            assert_eq!(report.file_vertices, 4, "{name}");
            // The same surface: each triangle's corners at the OBJ's, in its order.
            for (t, u) in mesh.triangles.iter().zip(&obj.triangles) {
                for (a, b) in t.iter().zip(u) {
                    assert_eq!(
                        mesh.positions[*a as usize], obj.positions[*b as usize],
                        "{name}"
                    );
                }
            }
        }
    }

    #[test]
    fn broken_scans_are_refused_with_the_reason() {
        let bad_index = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n";
        let e = read("i.ply", bad_index.as_bytes()).unwrap_err();
        assert!(
            matches!(
                e,
                MeshError::IndexOutOfRange {
                    index: 7,
                    vertices: 3,
                    ..
                }
            ),
            "{e}"
        );
        let cut = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0\n";
        let e = read("c.ply", cut.as_bytes()).unwrap_err();
        assert!(e.to_string().contains("'vertex' element"), "{e}");
        let points = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n";
        let e = read("p.ply", points.as_bytes()).unwrap_err();
        assert!(
            matches!(e, MeshError::NoTriangles { vertices: 1, .. }),
            "{e}"
        );
        let nan = "solid n\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex nan 1 0\nendloop\nendfacet\nendsolid n\n";
        let e = read("n.stl", nan.as_bytes()).unwrap_err();
        assert!(
            matches!(e, MeshError::NonFinite { .. } | MeshError::Parse { .. }),
            "{e}"
        );
        let e = read("o.off", b"OFF\n3 1 0\n").unwrap_err();
        assert!(e.to_string().contains("an OFF file"), "{e}");
    }
}
