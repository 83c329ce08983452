//! The raw command-line flags, as clap sees them.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Fits a rigged prototype head onto any target head automatically, so facial
/// animation made for the prototype works on the target (Bui et al., "Automatic face
/// morphing for transferring facial animation").
#[derive(Debug, Parser)]
#[command(name = "facemorph", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print a mesh's vertices, triangles, boundary loops, bounding box and the head
    /// frame it would be fitted in.
    Inspect(InspectArgs),
    /// Write the built-in prototype head (OBJ + rig) into a folder.
    Prototype(PrototypeArgs),
    /// Make a rig for a prototype mesh from its 68 iBUG landmarks.
    Rig(RigArgs),
    /// Report the GPU adapter and check a GPU kernel against the CPU.
    Gpu,
}

/// How a mesh's axes are oriented; the head frame is +Y up, +Z out of the face.
#[derive(Debug, Clone, Args)]
pub struct FrameArgs {
    /// The mesh's up axis (top of the head): +x, -x, +y, -y, +z or -z. Z-up scans: +z.
    #[arg(long, default_value = "+y", allow_hyphen_values = true)]
    pub up: String,
    /// The mesh's front axis (out of the face), perpendicular to --up.
    #[arg(long, default_value = "+z", allow_hyphen_values = true)]
    pub front: String,
}

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The mesh (OBJ; polygons are triangulated).
    pub mesh: PathBuf,
    #[command(flatten)]
    pub frame: FrameArgs,
    /// Keep vertices that repeat an earlier vertex's coordinates instead of welding them.
    #[arg(long)]
    pub no_weld: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct PrototypeArgs {
    /// Folder to write `prototype.obj` and `prototype.rig.json` into (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// File name stem of the two files.
    #[arg(long, default_value = "prototype")]
    pub stem: String,
}

#[derive(Debug, Args)]
pub struct RigArgs {
    /// The prototype mesh (OBJ).
    #[arg(long)]
    pub mesh: PathBuf,
    /// CSV of the 68 iBUG landmarks: a header, a `landmark` column (0..67) and a vertex
    /// index column (0-based).
    #[arg(long)]
    pub landmarks: PathBuf,
    /// Name of the vertex index column in the landmark CSV.
    #[arg(long, default_value = "vertex")]
    pub vertex_column: String,
    #[command(flatten)]
    pub frame: FrameArgs,
    /// The rig file to write (JSON); it refers to the mesh by a path relative to itself.
    #[arg(long)]
    pub out: PathBuf,
}
