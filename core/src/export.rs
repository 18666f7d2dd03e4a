//! Writing a mesh with its ground-truth material maps so other tools can use the same objects.

use std::path::{Path, PathBuf};

use crate::objects::BuiltinObject;

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("{path}: unknown mesh format (use .obj or .ply)")]
    UnknownFormat { path: String },
}

/// Write the mesh to `path` (.obj or .ply) and its material maps beside it; returns every file written.
pub fn export_object(object: &BuiltinObject, path: &Path, texture_size: u32) -> Result<Vec<PathBuf>, ExportError> {
    let _ = (object, path, texture_size);
    todo!()
}
