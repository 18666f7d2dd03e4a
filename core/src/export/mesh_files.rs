//! Writing the exported mesh: OBJ with its MTL, or binary PLY, naming the rho_d map as texture.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::geometry::Mesh;

/// An OBJ file of object `name` that uses `material` from the MTL file `mtl_name`.
pub(crate) fn write_obj(
    mesh: &Mesh,
    name: &str,
    path: &Path,
    mtl_name: &str,
    material: &str,
) -> std::io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    writeln!(
        w,
        "# lumitexel built-in object {name}: metres, z up, resting on z = 0"
    )?;
    writeln!(w, "mtllib {mtl_name}")?;
    writeln!(w, "o {name}")?;
    for p in &mesh.positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for uv in &mesh.uvs {
        writeln!(w, "vt {} {}", uv.x, uv.y)?;
    }
    for n in &mesh.normals {
        writeln!(w, "vn {} {} {}", n.x, n.y, n.z)?;
    }
    writeln!(w, "usemtl {material}")?;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        writeln!(w, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}")?;
    }
    w.flush()
}

/// An MTL file whose one material has the rho_d map as diffuse texture.
pub(crate) fn write_mtl(path: &Path, material: &str, rho_d_map: &str) -> std::io::Result<()> {
    let text = format!(
        "# map_Kd holds rho_d = albedo / pi as linear RGB (multiply by pi for the albedo);\n\
         # the specular lobes are in the EXR maps and the _materials.json beside this file\n\
         newmtl {material}\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd {rho_d_map}\n"
    );
    std::fs::write(path, text)
}

/// A binary little-endian PLY file with positions, normals and texture coordinates `s`, `t`.
pub(crate) fn write_ply(
    mesh: &Mesh,
    name: &str,
    path: &Path,
    texture: &str,
) -> std::io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\n\
         comment lumitexel built-in object {name}: metres, z up, resting on z = 0\n\
         comment TextureFile {texture}\n\
         element vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         property float s\nproperty float t\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    )?;
    for ((p, n), uv) in mesh.positions.iter().zip(&mesh.normals).zip(&mesh.uvs) {
        for value in [p.x, p.y, p.z, n.x, n.y, n.z, uv.x, uv.y] {
            w.write_all(&value.to_le_bytes())?;
        }
    }
    for t in &mesh.triangles {
        w.write_all(&[3u8])?;
        for i in t {
            let index = i32::try_from(*i).map_err(std::io::Error::other)?;
            w.write_all(&index.to_le_bytes())?;
        }
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::builtin;

    #[test]
    fn obj_and_mtl_parse_with_every_corner_attribute() {
        let dir = tempfile::tempdir().expect("temp dir");
        let object = builtin("tile").expect("tile");
        let path = dir.path().join("tile.obj");
        write_obj(&object.mesh, "tile", &path, "tile.mtl", "tile").unwrap();
        write_mtl(&dir.path().join("tile.mtl"), "tile", "tile_rho_d.exr").unwrap();
        let (models, materials) = tobj::load_obj(
            &path,
            &tobj::LoadOptions {
                triangulate: true,
                single_index: true,
                ..Default::default()
            },
        )
        .expect("obj parses");
        let mesh = &models[0].mesh;
        assert_eq!(mesh.indices.len(), 3 * object.mesh.triangles.len());
        assert_eq!(mesh.texcoords.len(), 2 * object.mesh.positions.len());
        assert_eq!(mesh.normals.len(), 3 * object.mesh.positions.len());
        let materials = materials.expect("mtl parses");
        assert_eq!(
            materials[0].diffuse_texture.as_deref(),
            Some("tile_rho_d.exr")
        );
    }

    #[test]
    fn ply_parses_with_every_vertex_property() {
        let dir = tempfile::tempdir().expect("temp dir");
        let object = builtin("figurine").expect("figurine");
        let path = dir.path().join("fig.ply");
        write_ply(&object.mesh, "figurine", &path, "fig_rho_d.exr").unwrap();
        let parser = ply_rs_bw::parser::Parser::<ply_rs_bw::ply::DefaultElement>::new();
        let ply = parser
            .read_ply(&mut std::io::BufReader::new(File::open(&path).unwrap()))
            .expect("ply parses");
        let vertices = &ply.payload["vertex"];
        assert_eq!(vertices.len(), object.mesh.positions.len());
        assert_eq!(ply.payload["face"].len(), object.mesh.triangles.len());
        let v = &vertices[123];
        assert_eq!(
            v["s"],
            ply_rs_bw::ply::Property::Float(object.mesh.uvs[123].x)
        );
        assert_eq!(
            v["z"],
            ply_rs_bw::ply::Property::Float(object.mesh.positions[123].z)
        );
        assert!(
            ply.header
                .comments
                .iter()
                .any(|c| c == "TextureFile fig_rho_d.exr")
        );
    }
}
