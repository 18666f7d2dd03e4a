//! OBJ files (read through tobj): one index per corner, polygons triangulated, materials ignored.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::Path;

use nalgebra::{Point2, Point3, Vector3};

use crate::geometry::mesh_io::{build_error, file_error};
use crate::geometry::{Mesh, MeshError};

pub(crate) fn load_obj(path: &Path) -> Result<Mesh, MeshError> {
    let file = File::open(path).map_err(|e| file_error(path, format!("cannot open: {e}")))?;
    // One index for position, normal and uv; polygons triangulated; points and lines dropped.
    let options = tobj::GPU_LOAD_OPTIONS;
    // Materials are not ours to read: answer every mtllib with "not loaded".
    let (models, _materials) = tobj::load_obj_buf(&mut BufReader::new(file), &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| file_error(path, format!("invalid OBJ: {e}")))?;
    let (mut positions, mut normals, mut uvs, mut triangles) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut all_normals = true;
    let mut all_uvs = true;
    for model in &models {
        let m = &model.mesh;
        let offset = positions.len() as u32;
        let count = m.positions.len() / 3;
        positions.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| Point3::new(p[0], p[1], p[2])),
        );
        all_normals &= m.normals.len() == 3 * count;
        normals.extend(
            m.normals
                .chunks_exact(3)
                .map(|n| Vector3::new(n[0], n[1], n[2])),
        );
        all_uvs &= m.texcoords.len() == 2 * count;
        uvs.extend(m.texcoords.chunks_exact(2).map(|t| Point2::new(t[0], t[1])));
        triangles.extend(
            m.indices
                .chunks_exact(3)
                .map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]),
        );
    }
    let mut mesh = Mesh::new(positions, triangles).map_err(|e| build_error(path, e))?;
    if all_normals {
        mesh = mesh
            .with_normals(normals)
            .map_err(|e| file_error(path, e))?;
    }
    if all_uvs {
        mesh = mesh.with_uvs(uvs).map_err(|e| file_error(path, e))?;
    }
    Ok(mesh)
}

pub(crate) fn save_obj(mesh: &Mesh, path: &Path) -> Result<(), MeshError> {
    let write = || -> std::io::Result<()> {
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(
            out,
            "# written by lumitexel: {} vertices, {} triangles",
            mesh.positions.len(),
            mesh.triangles.len()
        )?;
        for p in &mesh.positions {
            writeln!(out, "v {} {} {}", p.x, p.y, p.z)?;
        }
        for uv in &mesh.uvs {
            writeln!(out, "vt {} {}", uv.x, uv.y)?;
        }
        for n in &mesh.normals {
            writeln!(out, "vn {} {} {}", n.x, n.y, n.z)?;
        }
        let with_uvs = !mesh.uvs.is_empty();
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| i + 1);
            if with_uvs {
                writeln!(out, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}")?;
            } else {
                writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}")?;
            }
        }
        out.into_inner().map_err(|e| e.into_error())?.sync_all()
    };
    write().map_err(|e| file_error(path, format!("cannot write OBJ: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::mesh_io::tests::{assert_same_corners, textured_cube};

    #[test]
    fn obj_round_trip_keeps_corners_exactly() {
        let dir = tempfile::tempdir().unwrap();
        for mesh in [textured_cube(), Mesh::cube([0.0, 0.0, 0.0], 1.0)] {
            let path = dir.path().join("m.obj");
            save_obj(&mesh, &path).unwrap();
            let back = load_obj(&path).unwrap();
            assert_same_corners(&mesh, &back);
            assert_eq!(back.uvs.is_empty(), mesh.uvs.is_empty());
        }
    }

    #[test]
    fn invalid_obj_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let obj = dir.path().join("bad.obj");
        std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").unwrap();
        let err = load_obj(&obj).unwrap_err().to_string();
        assert!(
            err.starts_with(&obj.display().to_string()) && err.contains("invalid OBJ"),
            "{err}"
        );
        let empty = dir.path().join("empty.obj");
        std::fs::write(&empty, "v 0 0 0\n").unwrap();
        let err = load_obj(&empty).unwrap_err();
        assert!(matches!(err, MeshError::NoFaces { .. }), "{err}");
        assert!(err.to_string().starts_with(&empty.display().to_string()));
    }
}
