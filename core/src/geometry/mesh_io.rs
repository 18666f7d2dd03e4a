//! Reading and writing meshes, the format following the file extension: OBJ (`obj.rs`) and
//! PLY, ASCII and binary (`ply.rs`). PLY keeps the vertex order; OBJ reading numbers the
//! vertices in order of first use by a face. Normals in a file are kept, else computed.

use std::path::Path;

use crate::geometry::obj::{load_obj, save_obj};
use crate::geometry::ply::load_ply;
use crate::geometry::{Mesh, MeshError};

pub use crate::geometry::ply::{
    PlyEncoding, VertexAttributes, load_ply_with_attributes, save_ply_with_attributes,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Obj,
    Ply,
}

impl Mesh {
    /// Read a mesh from an `.obj` or `.ply` file (PLY in ASCII or binary).
    pub fn load(path: &Path) -> Result<Mesh, MeshError> {
        match format(path)? {
            Format::Obj => load_obj(path),
            Format::Ply => load_ply(path, false).map(|(mesh, _)| mesh),
        }
    }

    /// Write the mesh to an `.obj` or `.ply` file (binary little-endian PLY).
    pub fn save(&self, path: &Path) -> Result<(), MeshError> {
        match format(path)? {
            Format::Obj => save_obj(self, path),
            Format::Ply => self.save_ply(path, PlyEncoding::BinaryLittleEndian),
        }
    }
}

/// The error of a mesh file, naming its path.
pub(crate) fn file_error(path: &Path, message: impl std::fmt::Display) -> MeshError {
    MeshError::File {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

/// The error of building the mesh a file holds: no faces, or the error naming the path.
pub(crate) fn build_error(path: &Path, error: MeshError) -> MeshError {
    match error {
        MeshError::Empty => MeshError::NoFaces {
            path: path.display().to_string(),
        },
        e => file_error(path, e),
    }
}

fn format(path: &Path) -> Result<Format, MeshError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("obj") => Ok(Format::Obj),
        Some("ply") => Ok(Format::Ply),
        _ => Err(MeshError::UnknownFormat {
            path: path.display().to_string(),
        }),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use nalgebra::Point2;

    use super::*;

    /// A cube with texture coordinates (some outside [0, 1]).
    pub fn textured_cube() -> Mesh {
        let mut mesh = Mesh::cube([-0.1, 0.2, 0.0], 0.3);
        let uvs = mesh
            .positions
            .iter()
            .map(|p| Point2::new(p.x * 0.5 + 0.125, p.y * 0.25 - 0.3))
            .collect();
        mesh = mesh.with_uvs(uvs).unwrap();
        mesh
    }

    /// Same triangles with the same corner attributes, whatever the vertex numbering.
    pub fn assert_same_corners(a: &Mesh, b: &Mesh) {
        assert_eq!(a.triangles.len(), b.triangles.len());
        for (ta, tb) in a.triangles.iter().zip(&b.triangles) {
            for (&ia, &ib) in ta.iter().zip(tb) {
                let (ia, ib) = (ia as usize, ib as usize);
                assert_eq!(a.positions[ia], b.positions[ib]);
                assert_eq!(a.normals[ia], b.normals[ib]);
                assert_eq!(a.uvs.get(ia), b.uvs.get(ib));
            }
        }
    }

    #[test]
    fn the_extension_picks_the_format() {
        let dir = tempfile::tempdir().unwrap();
        let mesh = textured_cube();
        for name in ["m.obj", "m.PLY"] {
            let path = dir.path().join(name);
            mesh.save(&path).unwrap();
            assert_same_corners(&mesh, &Mesh::load(&path).unwrap());
        }
        let ply = std::fs::read(dir.path().join("m.PLY")).unwrap();
        assert!(ply.starts_with(b"ply\nformat binary_little_endian"));
        let obj = std::fs::read_to_string(dir.path().join("m.obj")).unwrap();
        assert!(obj.contains("\nv ") && obj.contains("\nf "));
    }

    #[test]
    fn bad_paths_give_errors_naming_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.ply");
        let err = Mesh::load(&missing).unwrap_err();
        assert!(
            matches!(err, MeshError::File { .. })
                && err.to_string().starts_with(&missing.display().to_string())
        );
        let err = Mesh::load(&dir.path().join("mesh.stl")).unwrap_err();
        assert!(matches!(err, MeshError::UnknownFormat { .. }));
        assert!(
            Mesh::cube([0.0; 3], 1.0)
                .save(&dir.path().join("mesh"))
                .is_err()
        );
    }
}
