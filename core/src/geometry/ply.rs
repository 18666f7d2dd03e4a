//! PLY files, ASCII and binary (ply-rs-bw): the vertex order is kept, polygons become fans, and
//! extra scalar vertex properties can be written and read as ground-truth attributes.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use nalgebra::{Point2, Point3, Vector3};
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    Addable, ElementDef, Encoding, Header, Property, PropertyAccess, PropertyAccessResult,
    PropertyDef, PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;

use crate::geometry::mesh_io::{build_error, file_error};
use crate::geometry::{Mesh, MeshError};

/// Payload encoding of a written PLY file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
}

/// Extra per-vertex float properties of a PLY file, by name, in file order.
pub type VertexAttributes = Vec<(String, Vec<f32>)>;

/// Vertex property names with a meaning of their own; never taken as extra attributes.
const KNOWN_VERTEX_PROPERTIES: [&str; 14] = [
    "x",
    "y",
    "z",
    "nx",
    "ny",
    "nz",
    "s",
    "t",
    "u",
    "v",
    "texture_u",
    "texture_v",
    "texture_s",
    "texture_t",
];

impl Mesh {
    /// Write a PLY file with positions, normals and, when present, texture coordinates `s`, `t`.
    pub fn save_ply(&self, path: &Path, encoding: PlyEncoding) -> Result<(), MeshError> {
        write_ply(self, path, encoding, &[])
    }
}

/// Write a binary PLY file with extra per-vertex float properties (ground-truth attributes).
pub fn save_ply_with_attributes(
    mesh: &Mesh,
    path: &Path,
    attributes: &[(&str, &[f32])],
) -> Result<(), MeshError> {
    write_ply(mesh, path, PlyEncoding::BinaryLittleEndian, attributes)
}

/// Read a PLY file and every scalar vertex property beyond position, normal and texture coordinates.
pub fn load_ply_with_attributes(path: &Path) -> Result<(Mesh, VertexAttributes), MeshError> {
    load_ply(path, true)
}

/// One PLY vertex as read; `EXTRAS` keeps unknown scalar properties in file order.
#[derive(Default)]
struct PlyVertex<const EXTRAS: bool> {
    position: [f32; 3],
    normal: [f32; 3],
    uv: [f32; 2],
    extras: Vec<f32>,
}

impl<const EXTRAS: bool> PropertyAccess for PlyVertex<EXTRAS> {
    fn new() -> Self {
        Self::default()
    }

    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let Some(value) = property.to_f32_lossy() else {
            return PropertyAccessResult::Ignored;
        };
        match name {
            "x" => self.position[0] = value,
            "y" => self.position[1] = value,
            "z" => self.position[2] = value,
            "nx" => self.normal[0] = value,
            "ny" => self.normal[1] = value,
            "nz" => self.normal[2] = value,
            "s" | "u" | "texture_u" | "texture_s" => self.uv[0] = value,
            "t" | "v" | "texture_v" | "texture_t" => self.uv[1] = value,
            _ if EXTRAS => self.extras.push(value),
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }
}

/// One PLY face: its vertex indices, or None when they are not non-negative integers.
#[derive(Default)]
struct PlyFace {
    indices: Option<Vec<u32>>,
}

impl PropertyAccess for PlyFace {
    fn new() -> Self {
        Self::default()
    }

    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        if name != "vertex_indices" && name != "vertex_index" {
            return PropertyAccessResult::Ignored;
        }
        self.indices = property.to_u32_list();
        PropertyAccessResult::Set
    }
}

/// An element we do not use, read and dropped.
struct Skip;

impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

pub(crate) fn load_ply(path: &Path, extras: bool) -> Result<(Mesh, VertexAttributes), MeshError> {
    let file = File::open(path).map_err(|e| file_error(path, format!("cannot open: {e}")))?;
    let mut reader = Reader::new(BufReader::new(file));
    let invalid = |e: ply_rs_bw::parser::ParseError| file_error(path, format!("invalid PLY: {e}"));
    let header = Parser::<Skip>::new()
        .read_header(&mut reader)
        .map_err(invalid)?;
    let mut vertices = None;
    let mut faces = None;
    for (name, element) in &header.elements {
        match name.as_str() {
            "vertex" if extras => {
                let v = Parser::<PlyVertex<true>>::new().read_payload_for_element(
                    &mut reader,
                    element,
                    &header,
                );
                vertices = Some(v.map_err(invalid)?);
            }
            "vertex" => {
                let v = Parser::<PlyVertex<false>>::new().read_payload_for_element(
                    &mut reader,
                    element,
                    &header,
                );
                vertices = Some(
                    v.map_err(invalid)?
                        .into_iter()
                        .map(PlyVertex::<true>::from)
                        .collect(),
                );
            }
            "face" => {
                let f = Parser::<PlyFace>::new().read_payload_for_element(
                    &mut reader,
                    element,
                    &header,
                );
                faces = Some(f.map_err(invalid)?);
            }
            _ => {
                Parser::<Skip>::new()
                    .read_payload_for_element(&mut reader, element, &header)
                    .map_err(invalid)?;
            }
        }
    }
    let vertices: Vec<PlyVertex<true>> =
        vertices.ok_or_else(|| file_error(path, "no vertex element"))?;
    let faces = faces.ok_or_else(|| file_error(path, "no face element"))?;
    let vertex_def = &header.elements["vertex"];
    let has = |name: &str| vertex_def.properties.contains_key(name);
    for axis in ["x", "y", "z"] {
        if !has(axis) {
            return Err(file_error(
                path,
                format!("vertex element has no property {axis}"),
            ));
        }
    }
    let mut triangles = Vec::with_capacity(faces.len());
    for (i, face) in faces.iter().enumerate() {
        let indices = face.indices.as_deref().ok_or_else(|| {
            file_error(
                path,
                format!("face {i} has no list of non-negative integer vertex indices"),
            )
        })?;
        if indices.len() < 3 {
            return Err(file_error(
                path,
                format!("face {i} has {} vertices, at least 3 needed", indices.len()),
            ));
        }
        // Polygons become triangle fans.
        triangles.extend((1..indices.len() - 1).map(|k| [indices[0], indices[k], indices[k + 1]]));
    }
    let positions = vertices.iter().map(|v| Point3::from(v.position)).collect();
    let mut mesh = Mesh::new(positions, triangles).map_err(|e| build_error(path, e))?;
    if has("nx") && has("ny") && has("nz") {
        mesh = mesh
            .with_normals(vertices.iter().map(|v| Vector3::from(v.normal)).collect())
            .map_err(|e| file_error(path, e))?;
    }
    let uv_names = [
        ["s", "t"],
        ["u", "v"],
        ["texture_u", "texture_v"],
        ["texture_s", "texture_t"],
    ];
    if uv_names.iter().any(|[u, v]| has(u) && has(v)) {
        mesh = mesh
            .with_uvs(vertices.iter().map(|v| Point2::from(v.uv)).collect())
            .map_err(|e| file_error(path, e))?;
    }
    let names: Vec<&String> = vertex_def
        .properties
        .iter()
        .filter(|(name, def)| {
            matches!(def.data_type, PropertyType::Scalar(_))
                && !KNOWN_VERTEX_PROPERTIES.contains(&name.as_str())
        })
        .map(|(name, _)| name)
        .collect();
    let attributes = if extras {
        names
            .iter()
            .enumerate()
            .map(|(k, name)| {
                (
                    (*name).clone(),
                    vertices
                        .iter()
                        .map(|v| v.extras.get(k).copied().unwrap_or(0.0))
                        .collect(),
                )
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok((mesh, attributes))
}

impl From<PlyVertex<false>> for PlyVertex<true> {
    fn from(v: PlyVertex<false>) -> Self {
        PlyVertex {
            position: v.position,
            normal: v.normal,
            uv: v.uv,
            extras: Vec::new(),
        }
    }
}

/// One vertex to write: an index into the mesh and the extra attributes.
struct VertexRow<'a> {
    index: usize,
    mesh: Option<&'a Mesh>,
    attributes: &'a [(&'a str, &'a [f32])],
}

impl PropertyAccess for VertexRow<'_> {
    fn new() -> Self {
        VertexRow {
            index: 0,
            mesh: None,
            attributes: &[],
        }
    }

    fn get_float(&self, name: &str) -> Option<f32> {
        let mesh = self.mesh?;
        let i = self.index;
        match name {
            "x" => Some(mesh.positions[i].x),
            "y" => Some(mesh.positions[i].y),
            "z" => Some(mesh.positions[i].z),
            "nx" => Some(mesh.normals[i].x),
            "ny" => Some(mesh.normals[i].y),
            "nz" => Some(mesh.normals[i].z),
            "s" => mesh.uvs.get(i).map(|uv| uv.x),
            "t" => mesh.uvs.get(i).map(|uv| uv.y),
            _ => self
                .attributes
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, values)| values[i]),
        }
    }
}

/// One triangle to write.
#[derive(Default)]
struct FaceRow([i32; 3]);

impl PropertyAccess for FaceRow {
    fn new() -> Self {
        Self::default()
    }

    fn get_list_int(&self, name: &str) -> Option<&[i32]> {
        (name == "vertex_indices").then_some(&self.0[..])
    }
}

fn write_ply(
    mesh: &Mesh,
    path: &Path,
    encoding: PlyEncoding,
    attributes: &[(&str, &[f32])],
) -> Result<(), MeshError> {
    let n = mesh.positions.len();
    for (name, values) in attributes {
        let valid = !name.is_empty() && name.chars().all(|c| c.is_ascii_graphic());
        if !valid || KNOWN_VERTEX_PROPERTIES.contains(name) {
            return Err(file_error(
                path,
                format!("attribute name {name:?} is not a free PLY property name"),
            ));
        }
        if values.len() != n {
            return Err(file_error(
                path,
                format!(
                    "attribute {name} has {} values, the mesh has {n} vertices",
                    values.len()
                ),
            ));
        }
    }
    if mesh.normals.len() != n || !(mesh.uvs.is_empty() || mesh.uvs.len() == n) {
        return Err(file_error(
            path,
            "normal or uv count does not match the vertex count",
        ));
    }
    let faces = mesh
        .triangles
        .iter()
        .map(|t| {
            Ok(FaceRow([
                i32::try_from(t[0])?,
                i32::try_from(t[1])?,
                i32::try_from(t[2])?,
            ]))
        })
        .collect::<Result<Vec<_>, std::num::TryFromIntError>>()
        .map_err(|_| file_error(path, "vertex index exceeds the PLY int range"))?;

    let mut header = Header::new();
    header.encoding = match encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
    };
    header.comments.push("written by lumitexel".to_string());
    let float =
        |name: &str| PropertyDef::new(name.to_string(), PropertyType::Scalar(ScalarType::Float));
    let mut vertex = ElementDef::new("vertex".to_string());
    vertex.count = n;
    let mut names = vec!["x", "y", "z", "nx", "ny", "nz"];
    if !mesh.uvs.is_empty() {
        names.extend(["s", "t"]);
    }
    names.extend(attributes.iter().map(|(name, _)| *name));
    for name in names {
        vertex.properties.add(float(name));
    }
    let mut face = ElementDef::new("face".to_string());
    face.count = faces.len();
    face.properties.add(PropertyDef::new(
        "vertex_indices".to_string(),
        PropertyType::List(ScalarType::UChar, ScalarType::Int),
    ));
    header.elements.add(vertex);
    header.elements.add(face);

    let rows: Vec<VertexRow> = (0..n)
        .map(|index| VertexRow {
            index,
            mesh: Some(mesh),
            attributes,
        })
        .collect();
    let write = || -> std::io::Result<()> {
        let mut out = BufWriter::new(File::create(path)?);
        let vertex_writer = Writer::<VertexRow>::new();
        vertex_writer.write_header(&mut out, &header)?;
        vertex_writer.write_payload_of_element(
            &mut out,
            &rows,
            &header.elements["vertex"],
            &header,
        )?;
        Writer::<FaceRow>::new().write_payload_of_element(
            &mut out,
            &faces,
            &header.elements["face"],
            &header,
        )?;
        out.into_inner().map_err(|e| e.into_error())?.sync_all()
    };
    write().map_err(|e| file_error(path, format!("cannot write PLY: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::mesh_io::tests::textured_cube;

    #[test]
    fn ply_round_trips_ascii_and_binary_exactly() {
        let dir = tempfile::tempdir().unwrap();
        for mesh in [textured_cube(), Mesh::cube([0.0, 0.0, 0.0], 1.0)] {
            for encoding in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian] {
                let path = dir.path().join("m.ply");
                mesh.save_ply(&path, encoding).unwrap();
                let text = std::fs::read(&path).unwrap();
                let expected = if encoding == PlyEncoding::Ascii {
                    "format ascii"
                } else {
                    "format binary_little_endian"
                };
                assert!(String::from_utf8_lossy(&text[..60]).contains(expected));
                assert_eq!(Mesh::load(&path).unwrap(), mesh);
            }
        }
    }

    #[test]
    fn ply_attributes_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("truth.ply");
        let mesh = textured_cube();
        let kd: Vec<f32> = (0..8).map(|i| i as f32 * 0.125).collect();
        let n: Vec<f32> = (0..8).map(|i| 40.0 + i as f32).collect();
        save_ply_with_attributes(&mesh, &path, &[("kd_r", &kd), ("exponent", &n)]).unwrap();
        let (back, attributes) = load_ply_with_attributes(&path).unwrap();
        assert_eq!(back, mesh);
        assert_eq!(
            attributes,
            vec![
                ("kd_r".to_string(), kd.clone()),
                ("exponent".to_string(), n)
            ]
        );
        let err = save_ply_with_attributes(&mesh, &path, &[("kd_r", &kd[..3])]).unwrap_err();
        assert!(
            err.to_string()
                .contains("attribute kd_r has 3 values, the mesh has 8 vertices"),
            "{err}"
        );
        assert!(save_ply_with_attributes(&mesh, &path, &[("x", &kd)]).is_err());
    }

    #[test]
    fn ply_from_other_tools_reads_quads_doubles_and_extra_elements() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("quad.ply");
        let text = "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 4\nproperty double x\n\
            property double y\nproperty double z\nproperty uchar red\nelement face 1\n\
            property list uchar uint vertex_index\nelement material 1\nproperty float shininess\nend_header\n\
            0 0 0 255\n1 0 0 0\n1 1 0 0\n0 1 0 0\n4 0 1 2 3\n12.5\n";
        std::fs::write(&path, text).unwrap();
        let mesh = Mesh::load(&path).unwrap();
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert!(
            mesh.normals
                .iter()
                .all(|n| (n - Vector3::z()).norm() < 1e-6)
        );
        assert!(mesh.uvs.is_empty());
        let (_, attributes) = load_ply_with_attributes(&path).unwrap();
        assert_eq!(
            attributes,
            vec![("red".to_string(), vec![255.0, 0.0, 0.0, 0.0])]
        );
    }

    #[test]
    fn bad_ply_files_give_errors_naming_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let bad_index = dir.path().join("bad.ply");
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
            element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n";
        std::fs::write(&bad_index, text).unwrap();
        let err = Mesh::load(&bad_index).unwrap_err().to_string();
        assert_eq!(
            err,
            format!(
                "{}: triangle 0 refers to vertex 7, but the mesh has 3 vertices",
                bad_index.display()
            )
        );

        let negative = dir.path().join("negative.ply");
        std::fs::write(&negative, text.replace("3 0 1 7", "3 0 1 -1")).unwrap();
        let err = Mesh::load(&negative).unwrap_err().to_string();
        assert!(
            err.contains("face 0 has no list of non-negative integer vertex indices"),
            "{err}"
        );

        let no_faces = dir.path().join("points.ply");
        std::fs::write(&no_faces, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n").unwrap();
        let err = Mesh::load(&no_faces).unwrap_err().to_string();
        assert!(err.ends_with("no face element"), "{err}");
    }
}
