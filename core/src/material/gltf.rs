//! glTF 2.0 export of the model for other tools: `model.gltf`, `model.bin` and three PNG textures
//! over the atlas (`model_base_color.png`, `model_metallic_roughness.png`, `model_normal.png`).
//!
//! The fit in metallic-roughness terms, per texel with weights t_k over its cluster's basis:
//! - base colour = π·Σ_k t_k ρ_d,k per channel (the diffuse albedo), clamped to 1, sRGB PNG;
//! - metallic = 0;
//! - roughness: the lobes' exponents averaged (over basis BRDFs by t_k, over channels and lobes
//!   by the lobe's albedo at normal incidence, C_z^N·2π/(N+2)) into an effective Phong exponent
//!   N, then the Blinn-Phong↔GGX relation α = √(2/(N+2)), roughness = √α; 1 without lobes;
//! - the specular albedo is left out (no KHR_materials_specular: glTF's F0 = 0.04 applies);
//! - normal: the model's normal in the tangent frame of the exported per-vertex tangents (per
//!   triangle from the texture coordinates, summed per vertex and orthogonalised; the bitangent
//!   cross(N, T)·w points along increasing v, up in the image), linear PNG.
//!
//! Positions in metres, rotated −90° about x from our +z up to glTF's +y up, (x, y, z) →
//! (x, z, −y); texture coordinates (u, 1 − v), as glTF's v runs down the image. Texels are
//! dilated past the charts like the model maps. Files are written as in the model folder.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use image::ImageEncoder;
use nalgebra::Vector3;
use serde_json::{Value, json};

use crate::atlas::Atlas;
use crate::export::DILATE_TEXELS;
use crate::geometry::Mesh;
use crate::linear_image::LinearImage;
use crate::material::files::{cell_sources, plane, sync_dir, write_file};
use crate::material::{MaterialModel, ModelError};

const GLTF: &str = "model.gltf";
const BIN: &str = "model.bin";
const TEXTURES: [&str; 3] = [
    "model_base_color.png",
    "model_metallic_roughness.png",
    "model_normal.png",
];
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;

/// Write the glTF export of the model into `dir` (see the module docs); returns `model.gltf`'s path.
pub fn write_gltf(dir: &Path, atlas: &Atlas, model: &MaterialModel) -> Result<PathBuf, ModelError> {
    let mesh = &atlas.mesh;
    if model.texel_count() != atlas.texels.len() || mesh.uvs.len() != mesh.positions.len() {
        let message = format!(
            "{} texels for {} atlas texels, {} texture coordinates for {} vertices",
            model.texel_count(),
            atlas.texels.len(),
            mesh.uvs.len(),
            mesh.positions.len()
        );
        return Err(ModelError::Mismatch { message });
    }
    std::fs::create_dir_all(dir).map_err(|e| ModelError::file(dir, e))?;
    let tangents = vertex_tangents(mesh);
    let sources = cell_sources(atlas.size, &model.cells, DILATE_TEXELS);
    let base_color = plane(atlas.size, &sources, [0.0; 3], |t| model.diffuse_albedo(t));
    let metallic_roughness = plane(atlas.size, &sources, [1.0, 1.0, 0.0], |t| {
        [1.0, roughness(model, t) as f32, 0.0]
    });
    let normal = plane(atlas.size, &sources, [0.5, 0.5, 1.0], |t| {
        tangent_normal(atlas, model, &tangents, t).map(|c| 0.5 * c + 0.5)
    });
    let pngs = [
        base_color.preview_png(1.0).map_err(|e| e.to_string()),
        linear_png(&metallic_roughness),
        linear_png(&normal),
    ];
    for (name, png) in TEXTURES.iter().zip(pngs) {
        let png = png.map_err(|e| ModelError::file(&dir.join(name), e))?;
        write_file(dir, name, |path| {
            std::fs::write(path, png).map_err(|e| e.to_string())
        })?;
    }
    let (bin, views, accessors) = buffer(mesh, &tangents);
    let document = document(bin.len(), views, accessors);
    write_file(dir, BIN, |path| {
        std::fs::write(path, bin).map_err(|e| e.to_string())
    })?;
    let text = serde_json::to_string_pretty(&document)
        .map_err(|e| ModelError::file(&dir.join(GLTF), e))?;
    let path = write_file(dir, GLTF, |path| {
        std::fs::write(path, text).map_err(|e| e.to_string())
    })?;
    sync_dir(dir)?;
    Ok(path)
}

/// glTF's frame (+y up) from ours (+z up): −90° about x.
fn y_up(v: Vector3<f64>) -> [f32; 3] {
    [v.x, v.z, -v.y].map(|c| c as f32)
}

/// The binary buffer and its buffer views and accessors: positions, normals, tangents, texture
/// coordinates (accessors 0 to 3) and triangle indices (accessor 4).
fn buffer(mesh: &Mesh, tangents: &[[f64; 4]]) -> (Vec<u8>, Vec<Value>, Vec<Value>) {
    let positions: Vec<[f32; 3]> = mesh
        .positions
        .iter()
        .map(|p| y_up(p.coords.cast()))
        .collect();
    let normals: Vec<[f32; 3]> = (0..mesh.positions.len())
        .map(|v| y_up(vertex_frame(mesh, tangents, v).0))
        .collect();
    let tangents: Vec<[f32; 4]> = (0..mesh.positions.len())
        .map(|v| {
            let (_, t, w) = vertex_frame(mesh, tangents, v);
            let [x, y, z] = y_up(t);
            [x, y, z, w as f32]
        })
        .collect();
    let uvs: Vec<[f32; 2]> = mesh.uvs.iter().map(|uv| [uv.x, 1.0 - uv.y]).collect();
    let (mut min, mut max) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in &positions {
        (0..3).for_each(|c| (min[c], max[c]) = (min[c].min(p[c]), max[c].max(p[c])));
    }
    let mut bin = Vec::new();
    let (mut views, mut accessors) = (Vec::new(), Vec::new());
    let mut add = |bytes: Vec<u8>, target: u32, mut accessor: Value| {
        accessor["bufferView"] = json!(views.len());
        views.push(json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len(), "target": target }));
        accessors.push(accessor);
        bin.extend(bytes);
    };
    let n = positions.len();
    let accessor = |kind: &str| json!({ "componentType": FLOAT, "count": n, "type": kind });
    let mut position = accessor("VEC3");
    (position["min"], position["max"]) = (json!(min), json!(max));
    add(bytes(&positions), ARRAY_BUFFER, position);
    add(bytes(&normals), ARRAY_BUFFER, accessor("VEC3"));
    add(bytes(&tangents), ARRAY_BUFFER, accessor("VEC4"));
    add(bytes(&uvs), ARRAY_BUFFER, accessor("VEC2"));
    let indices: Vec<[u32; 3]> = mesh.triangles.clone();
    let count = 3 * indices.len();
    add(
        indices
            .iter()
            .flatten()
            .flat_map(|i| i.to_le_bytes())
            .collect(),
        ELEMENT_ARRAY_BUFFER,
        json!({ "componentType": UNSIGNED_INT, "count": count, "type": "SCALAR" }),
    );
    (bin, views, accessors)
}

/// Little-endian bytes of f32 vectors.
fn bytes<const N: usize>(values: &[[f32; N]]) -> Vec<u8> {
    values
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect()
}

/// The glTF JSON: one scene, one node, one mesh with one material.
fn document(bin_length: usize, views: Vec<Value>, accessors: Vec<Value>) -> Value {
    let texture = |k: usize| json!({ "index": k });
    json!({
        "asset": { "version": "2.0", "generator": "lumitexel" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "mesh": 0, "name": "object" }],
        "meshes": [{ "name": "object", "primitives": [{
            "attributes": { "POSITION": 0, "NORMAL": 1, "TANGENT": 2, "TEXCOORD_0": 3 },
            "indices": 4, "material": 0, "mode": 4 }] }],
        "materials": [{
            "name": "lumitexel fit",
            "pbrMetallicRoughness": {
                "baseColorTexture": texture(0),
                "metallicRoughnessTexture": texture(1),
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0
            },
            "normalTexture": texture(2)
        }],
        "textures": (0..TEXTURES.len()).map(|k| json!({ "sampler": 0, "source": k })).collect::<Vec<_>>(),
        "images": TEXTURES.iter().map(|uri| json!({ "uri": uri, "mimeType": "image/png" })).collect::<Vec<_>>(),
        "samplers": [{ "magFilter": 9729, "minFilter": 9987, "wrapS": 33071, "wrapT": 33071 }],
        "buffers": [{ "uri": BIN, "byteLength": bin_length }],
        "bufferViews": views,
        "accessors": accessors
    })
}

/// Per vertex: the tangent dP/du and bitangent dP/dv summed over its triangles (x, y, z) and the
/// handedness w = ±1 of (T, B) about the vertex normal.
fn vertex_tangents(mesh: &Mesh) -> Vec<[f64; 4]> {
    let mut t = vec![Vector3::<f64>::zeros(); mesh.positions.len()];
    let mut b = t.clone();
    for tri in &mesh.triangles {
        let [p0, p1, p2] = tri.map(|i| mesh.positions[i as usize].cast::<f64>());
        let [u0, u1, u2] = tri.map(|i| mesh.uvs[i as usize].cast::<f64>());
        let (e1, e2, d1, d2) = (p1 - p0, p2 - p0, u1 - u0, u2 - u0);
        let det = d1.x * d2.y - d2.x * d1.y;
        if det.abs() < 1e-20 {
            continue;
        }
        let dp_du = (e1 * d2.y - e2 * d1.y) / det;
        let dp_dv = (e2 * d1.x - e1 * d2.x) / det;
        for &i in tri {
            t[i as usize] += dp_du;
            b[i as usize] += dp_dv;
        }
    }
    t.iter()
        .zip(&b)
        .zip(&mesh.normals)
        .map(|((t, b), n)| {
            let w = if n.cast::<f64>().cross(t).dot(b) < 0.0 {
                -1.0
            } else {
                1.0
            };
            [t.x, t.y, t.z, w]
        })
        .collect()
}

/// Unit normal, unit tangent orthogonal to it, and handedness of vertex `v`.
fn vertex_frame(mesh: &Mesh, tangents: &[[f64; 4]], v: usize) -> (Vector3<f64>, Vector3<f64>, f64) {
    let [x, y, z, w] = tangents[v];
    let normal = mesh.normals[v]
        .cast::<f64>()
        .try_normalize(1e-12)
        .unwrap_or_else(Vector3::z);
    (normal, orthogonal(&normal, Vector3::new(x, y, z)), w)
}

/// `t` made unit and orthogonal to unit `n`; any perpendicular where `t` is (nearly) along `n`.
fn orthogonal(n: &Vector3<f64>, t: Vector3<f64>) -> Vector3<f64> {
    (t - n * n.dot(&t))
        .try_normalize(1e-12)
        .or_else(|| n.cross(&Vector3::x()).try_normalize(1e-6))
        .unwrap_or_else(|| n.cross(&Vector3::y()).normalize())
}

/// The texel's model normal in the tangent frame interpolated at its surface point: x along T,
/// y along B = N×T·w, z along N.
fn tangent_normal(
    atlas: &Atlas,
    model: &MaterialModel,
    tangents: &[[f64; 4]],
    texel: usize,
) -> [f32; 3] {
    let at = &atlas.texels[texel];
    let corners = atlas.mesh.triangles[at.triangle as usize];
    let [b1, b2] = at.barycentric;
    let (mut n, mut t) = (Vector3::zeros(), Vector3::zeros());
    for (&v, weight) in corners.iter().zip([1.0 - b1 - b2, b1, b2]) {
        let (vn, vt, _) = vertex_frame(&atlas.mesh, tangents, v as usize);
        (n, t) = (n + weight * vn, t + weight * vt);
    }
    let n = n.try_normalize(1e-12).unwrap_or(at.normal);
    let t = orthogonal(&n, t);
    let b = n.cross(&t) * tangents[corners[0] as usize][3];
    let m = model.normals[texel].cast::<f64>();
    let local = Vector3::new(m.dot(&t), m.dot(&b), m.dot(&n))
        .try_normalize(1e-12)
        .unwrap_or_else(Vector3::z);
    [local.x, local.y, local.z].map(|c| c as f32)
}

/// glTF roughness of the texel's effective Phong exponent (see the module docs).
fn roughness(model: &MaterialModel, texel: usize) -> f64 {
    let basis = &model.clusters[model.cluster[texel] as usize].basis;
    let (mut weighted, mut total) = (0.0, 0.0);
    for (brdf, &t) in basis.iter().zip(model.texel_weights(texel)) {
        for lobe in brdf.channels.iter().flat_map(|c| &c.lobes) {
            let albedo = f64::from(t) * lobe.cz.max(0.0).powf(lobe.n) * 2.0 * PI / (lobe.n + 2.0);
            if albedo.is_finite() && albedo > 0.0 {
                (weighted, total) = (weighted + albedo * lobe.n, total + albedo);
            }
        }
    }
    if total <= 0.0 {
        return 1.0;
    }
    let n = weighted / total;
    (2.0 / (n + 2.0)).sqrt().sqrt()
}

/// An 8-bit RGB PNG of values in 0..1, stored linearly (data, not colour).
fn linear_png(image: &LinearImage) -> Result<Vec<u8>, String> {
    let bytes: Vec<u8> = image
        .pixels
        .iter()
        .flat_map(|p| p.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8))
        .collect();
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(
            &bytes,
            image.width,
            image.height,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| format!("cannot encode PNG: {e}"))?;
    Ok(png)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::fixtures::sphere5_model;
    use crate::objects::sphere5::{EXPONENTS, RHO_D};

    #[test]
    fn gltf_textures_hold_the_approximation() {
        let (_, atlas, model) = sphere5_model(64, 2);
        let dir = tempfile::tempdir().expect("temp dir");
        write_gltf(dir.path(), &atlas, &model).expect("written");
        let read = |k: usize| {
            image::open(dir.path().join(TEXTURES[k]))
                .unwrap()
                .into_rgb8()
        };
        let (base, mr, normal) = (read(0), read(1), read(2));
        let base_linear = LinearImage::read_png(&dir.path().join(TEXTURES[0])).unwrap();
        for (t, [x, y]) in model.cells.iter().enumerate().step_by(7) {
            let albedo = base_linear.get(*x, *y);
            for c in 0..3 {
                assert!(
                    (f64::from(albedo[c]) - PI * RHO_D[c]).abs() < 0.01,
                    "{albedo:?}"
                );
            }
            let n = EXPONENTS[model.cluster[t] as usize];
            let expected = (2.0 / (n + 2.0)).sqrt().sqrt() * 255.0;
            assert!((f64::from(mr.get_pixel(*x, *y)[1]) - expected).abs() <= 1.0);
            assert_eq!(mr.get_pixel(*x, *y)[2], 0, "metallic");
            // The model's normals are the mesh's: (0, 0, 1) in the tangent frame.
            let [nx, ny, nz] = normal.get_pixel(*x, *y).0;
            assert!(
                nx.abs_diff(128) <= 1 && ny.abs_diff(128) <= 1 && nz >= 254,
                "{nx} {ny} {nz}"
            );
        }
        assert_eq!(base.dimensions(), (64, 64));
    }

    /// Runs the Khronos glTF validator when `LUMITEXEL_GLTF_VALIDATOR` names its npm package
    /// (`.ci/gltf-validator.sh` installs it); required where `CI=true`.
    #[test]
    fn gltf_export_passes_the_khronos_validator() {
        let (_, atlas, model) = sphere5_model(64, 2);
        let dir = tempfile::tempdir().expect("temp dir");
        let path = write_gltf(dir.path(), &atlas, &model).expect("written");
        let Some(validator) = std::env::var_os("LUMITEXEL_GLTF_VALIDATOR") else {
            let ci = std::env::var("CI").is_ok_and(|v| v == "true");
            assert!(
                !ci,
                "CI=true but LUMITEXEL_GLTF_VALIDATOR is unset: run .ci/gltf-validator.sh"
            );
            eprintln!("notice: LUMITEXEL_GLTF_VALIDATOR unset, glTF export not validated");
            return;
        };
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/gltf_validate.js");
        let output = std::process::Command::new("node")
            .arg(&script)
            .arg(&validator)
            .arg(&path)
            .output()
            .expect("node runs");
        let report = String::from_utf8_lossy(&output.stdout);
        let errors = String::from_utf8_lossy(&output.stderr);
        assert!(
            output.status.success(),
            "validator failed:\n{report}\n{errors}"
        );
        eprintln!("{report}");
    }
}
