//! Errors for reading, writing and checking meshes.

use std::path::PathBuf;

/// Why a mesh could not be read, written or used. Each message names the file, vertex,
/// triangle or edge at fault, so the user can find it in their own tools.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be opened or read: check the path and permissions.
    #[error("cannot read mesh {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file could not be written: check that the folder exists and is writable.
    #[error("cannot write mesh {path}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The OBJ text is malformed; `line` is 1-based where known.
    #[error("{path}: malformed OBJ{}: {message}", line.map(|l| format!(" at line {l}")).unwrap_or_default())]
    Parse {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },
    /// The file is another mesh format (its first bytes say which), or not text at all.
    #[error(
        "{path}: this is {format}, and facemorph reads a target as OBJ, PLY or STL and a prototype as OBJ: convert it first (in Blender or MeshLab, or `python3 -c \"import trimesh; trimesh.load('IN').export('OUT.obj')\"`)"
    )]
    NotObj { path: PathBuf, format: &'static str },
    /// The file holds no vertices at all (an empty or non-OBJ file).
    #[error("{path}: the mesh is empty (no vertices)")]
    Empty { path: PathBuf },
    /// Vertices but no faces: a point cloud cannot be fitted.
    #[error("{path}: the mesh has {vertices} vertices but no triangles")]
    NoTriangles { path: PathBuf, vertices: usize },
    /// A coordinate is NaN or infinite.
    #[error("{path}{}: vertex {vertex} has a non-finite coordinate ({x}, {y}, {z})", at_line(.line))]
    NonFinite {
        path: PathBuf,
        /// The file's line, when the mesh came from a file.
        line: Option<usize>,
        vertex: usize,
        x: f64,
        y: f64,
        z: f64,
    },
    /// A coordinate is finite but so large that distances between vertices overflow
    /// (f64 squares, the GPU's f32).
    #[error(
        "{path}{}: vertex {vertex} has a coordinate of {value:e}, beyond ±{limit:e} (its distances would overflow; is this a mesh, in a sane unit?)",
        at_line(.line),
        limit = crate::mesh::MAX_COORDINATE
    )]
    HugeCoordinate {
        path: PathBuf,
        line: Option<usize>,
        vertex: usize,
        value: f64,
    },
    /// A face refers to a vertex that does not exist.
    #[error(
        "{path}: triangle {triangle} refers to vertex {index}, but there are only {vertices} vertices"
    )]
    IndexOutOfRange {
        path: PathBuf,
        triangle: usize,
        index: u64,
        vertices: usize,
    },
    /// A triangle uses the same vertex twice, so one of its edges has zero length.
    #[error(
        "{path}: triangle {triangle} is degenerate: it has vertices {a}, {b}, {c} (a repeated vertex gives a zero-length edge){hint}"
    )]
    DegenerateTriangle {
        path: PathBuf,
        triangle: usize,
        a: u32,
        b: u32,
        c: u32,
        hint: String,
    },
    /// More than two triangles share an edge: the surface is not a 2-manifold there.
    #[error(
        "{path}: edge ({a}, {b}) at ({x:.4}, {y:.4}, {z:.4}) is non-manifold: it is shared by {count} triangles ({triangles:?}); at most 2 are allowed"
    )]
    NonManifoldEdge {
        path: PathBuf,
        a: u32,
        b: u32,
        x: f64,
        y: f64,
        z: f64,
        count: usize,
        triangles: Vec<u32>,
    },
    /// Two triangles run along a shared edge in the same direction: their windings
    /// disagree (one is flipped), so the surface has no consistent outside.
    #[error(
        "{path}: edge ({a}, {b}) is traversed in the same direction by triangles {t0} and {t1}: their winding is inconsistent (one of them is flipped)"
    )]
    InconsistentWinding {
        path: PathBuf,
        a: u32,
        b: u32,
        t0: u32,
        t1: u32,
    },
    /// An axis name given by the user is not one of ±x, ±y, ±z.
    #[error("unknown axis '{0}': use one of +x, -x, +y, -y, +z, -z")]
    UnknownAxis(String),
    /// With no `--up`/`--front`, the mesh's shape did not tell its axes apart.
    #[error(
        "{path}: cannot tell which way the head is turned from the mesh's shape ({why}); give its axes with --up and --front (a Z-up scan facing -Y: --up +z --front -y)"
    )]
    AxesUnclear { path: PathBuf, why: String },
    /// The up and front axes must be perpendicular.
    #[error("the up axis {up} and the front axis {front} are not perpendicular")]
    AxesNotPerpendicular { up: String, front: String },
    /// The mesh has no extent along the up axis, so it cannot be scaled to a head.
    #[error(
        "{path}: the mesh is flat along the up axis (height {height}); cannot scale it to a head"
    )]
    Flat { path: PathBuf, height: f64 },
}

/// ", line N" for an error with a line, nothing without.
fn at_line(line: &Option<usize>) -> String {
    line.map_or(String::new(), |l| format!(", line {l}"))
}
