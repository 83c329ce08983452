//! Errors for reading, checking and making rigs.

use std::path::PathBuf;

use crate::mesh::MeshError;

/// Why a rig could not be loaded, made or saved. Messages name the file, the field
/// (as a JSON path like `feature_points[3].vertex`) and the bad value.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    #[error("cannot read rig {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write {path}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The JSON does not parse or lacks a field; serde's message names the field.
    #[error("{path}: {message}")]
    Json { path: PathBuf, message: String },
    /// A field has a value the rig cannot use.
    #[error("{path}: {field} = {value}: {problem}")]
    Invalid {
        path: PathBuf,
        field: String,
        value: String,
        problem: String,
    },
    /// The rig's mesh could not be loaded.
    #[error("rig {rig}: its mesh")]
    Mesh {
        rig: PathBuf,
        #[source]
        source: MeshError,
    },
    /// The landmark table could not be read.
    #[error("{path}: {message}")]
    Landmarks { path: PathBuf, message: String },
    /// A rigging rule could not place something on this mesh.
    #[error("rigging: {0}")]
    Rule(String),
}
