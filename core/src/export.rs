//! Writing a mesh with its ground-truth material maps so other tools can use the same objects.
//!
//! Beside `<stem>.obj` (with `<stem>.mtl`) or a binary `<stem>.ply` go four RGB f32 EXR maps
//! over the UV atlas and `<stem>_materials.json`, which describes the materials and the layout:
//! - `<stem>_rho_d.exr`: `rho_d` (diffuse BRDF value, albedo/π) of red, green, blue;
//! - `<stem>_lobe.exr`: `C_xy, C_z, N` of the first lobe of the green channel;
//! - `<stem>_normal.exr`: true unit normal in object coordinates, x y z;
//! - `<stem>_material.exr`: material index in all three channels.
//!
//! Texel (x, y) (row y from the top) is centred at u = (x + ½)/size, v = 1 − (y + ½)/size.
//! Texels within `DILATE_TEXELS` of a chart copy a neighbour's values; texels farther from every
//! chart are 0, with material −1.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use nalgebra::Point2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::brdf::Lafortune;
use crate::geometry::Mesh;
use crate::linear_image::LinearImage;
use crate::objects::BuiltinObject;

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("{path}: unknown mesh format (use .obj or .ply)")]
    UnknownFormat { path: String },
    #[error("texture size {size} is outside 1..={MAX_TEXTURE_SIZE}")]
    TextureSize { size: u32 },
    #[error("object {object} has no texture coordinates to lay its maps over")]
    NoTextureCoordinates { object: String },
}

/// Largest texture side accepted (a 4096² export holds about 1 GB in memory).
pub const MAX_TEXTURE_SIZE: u32 = 4096;
/// How far (texels) the maps are extended past the chart borders, against bleeding when filtered.
pub const DILATE_TEXELS: usize = 2;
/// Material index written where no chart is.
pub const NO_MATERIAL: f32 = -1.0;

/// `<stem>_materials.json`: the object's materials and how its files are laid out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialsFile {
    pub object: String,
    /// File name of the mesh, beside this file.
    pub mesh: String,
    pub units: String,
    pub texture_size: u32,
    /// How a texel maps to texture coordinates.
    pub uv_convention: String,
    pub maps: Vec<MapFile>,
    pub materials: Vec<MaterialEntry>,
}

/// One EXR map and what its channels hold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapFile {
    pub file: String,
    pub quantity: String,
    /// Meaning of the R, G and B channels.
    pub channels: [String; 3],
    /// Value of texels outside every chart.
    pub empty: [f32; 3],
}

/// One material of the object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialEntry {
    pub index: usize,
    pub name: String,
    /// Diffuse BRDF value (albedo/π) of red, green, blue.
    pub rho_d: [f64; 3],
    /// The lobes of the red, green and blue channel.
    pub lobes: [Vec<LobeEntry>; 3],
}

/// A Lafortune lobe `max(0, cxy (lx vx + ly vy) + cz lz vz)^n`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LobeEntry {
    pub cxy: f64,
    pub cz: f64,
    pub n: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Format {
    Obj,
    Ply,
}

/// What one texel of the four maps holds.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Texel {
    rho_d: [f32; 3],
    lobe: [f32; 3],
    normal: [f32; 3],
    material: f32,
}

/// Picks the three channels of one map from a texel.
type TexelChannels = fn(&Texel) -> [f32; 3];

impl Texel {
    const EMPTY: Texel = Texel {
        rho_d: [0.0; 3],
        lobe: [0.0; 3],
        normal: [0.0; 3],
        material: NO_MATERIAL,
    };
}

fn file_error(path: &Path, error: impl std::fmt::Display) -> ExportError {
    ExportError::File {
        path: path.display().to_string(),
        message: error.to_string(),
    }
}

/// Write the mesh to `path` (.obj or .ply) and its material maps beside it; returns every file written.
pub fn export_object(
    object: &BuiltinObject,
    path: &Path,
    texture_size: u32,
) -> Result<Vec<PathBuf>, ExportError> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let format = match extension.as_deref() {
        Some("obj") => Format::Obj,
        Some("ply") => Format::Ply,
        _ => {
            return Err(ExportError::UnknownFormat {
                path: path.display().to_string(),
            });
        }
    };
    if !(1..=MAX_TEXTURE_SIZE).contains(&texture_size) {
        return Err(ExportError::TextureSize { size: texture_size });
    }
    if object.mesh.uvs.len() != object.mesh.positions.len() {
        return Err(ExportError::NoTextureCoordinates {
            object: object.name.to_string(),
        });
    }
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .ok_or_else(|| file_error(path, "file name is not valid UTF-8"))?
        .to_string();
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    if !dir.as_os_str().is_empty() {
        std::fs::create_dir_all(&dir).map_err(|e| file_error(&dir, e))?;
    }
    let beside = |suffix: &str| dir.join(format!("{stem}{suffix}"));
    let names = MapNames {
        rho_d: format!("{stem}_rho_d.exr"),
        lobe: format!("{stem}_lobe.exr"),
        normal: format!("{stem}_normal.exr"),
        material: format!("{stem}_material.exr"),
    };
    let mesh_name = path
        .file_name()
        .and_then(|s| s.to_str())
        .unwrap_or_default()
        .to_string();

    let mut written = Vec::new();
    match format {
        Format::Obj => {
            let mtl_name = format!("{stem}.mtl");
            write_obj(&object.mesh, object.name, path, &mtl_name, &stem)?;
            written.push(path.to_path_buf());
            write_mtl(&beside(".mtl"), &stem, &names.rho_d)?;
            written.push(beside(".mtl"));
        }
        Format::Ply => {
            write_ply(&object.mesh, object.name, path, &names.rho_d)?;
            written.push(path.to_path_buf());
        }
    }

    let texels = bake(object, texture_size);
    let maps: [(&String, TexelChannels); 4] = [
        (&names.rho_d, |t| t.rho_d),
        (&names.lobe, |t| t.lobe),
        (&names.normal, |t| t.normal),
        (&names.material, |t| [t.material; 3]),
    ];
    for (name, channel) in maps {
        let image = LinearImage {
            width: texture_size,
            height: texture_size,
            pixels: texels.iter().map(channel).collect(),
        };
        let file = dir.join(name);
        image.write_exr(&file).map_err(|e| file_error(&file, e))?;
        written.push(file);
    }

    let description = describe(object, &mesh_name, texture_size, &names);
    let json_path = beside("_materials.json");
    let json = serde_json::to_string_pretty(&description).map_err(|e| file_error(&json_path, e))?;
    std::fs::write(&json_path, json + "\n").map_err(|e| file_error(&json_path, e))?;
    written.push(json_path);
    Ok(written)
}

struct MapNames {
    rho_d: String,
    lobe: String,
    normal: String,
    material: String,
}

fn describe(
    object: &BuiltinObject,
    mesh_name: &str,
    texture_size: u32,
    names: &MapNames,
) -> MaterialsFile {
    let map = |file: &str, quantity: &str, channels: [&str; 3], empty: [f32; 3]| MapFile {
        file: file.to_string(),
        quantity: quantity.to_string(),
        channels: channels.map(str::to_string),
        empty,
    };
    MaterialsFile {
        object: object.name.to_string(),
        mesh: mesh_name.to_string(),
        units: "metres, object coordinates, z up, resting on z = 0".to_string(),
        texture_size,
        uv_convention: "texel (x, y), row y from the top, is centred at u = (x + 0.5) / size, v = 1 - (y + 0.5) / size"
            .to_string(),
        maps: vec![
            map(&names.rho_d, "diffuse BRDF value rho_d = albedo / pi (1/sr)", ["red", "green", "blue"], [0.0; 3]),
            map(&names.lobe, "first Lafortune lobe of the green channel", ["cxy", "cz", "n"], [0.0; 3]),
            map(&names.normal, "true unit normal in object coordinates", ["x", "y", "z"], [0.0; 3]),
            map(&names.material, "material index into materials", ["index", "index", "index"], [NO_MATERIAL; 3]),
        ],
        materials: object.materials.iter().enumerate().map(|(index, (name, brdf))| material_entry(index, name, brdf)).collect(),
    }
}

fn material_entry(index: usize, name: &str, brdf: &Lafortune) -> MaterialEntry {
    MaterialEntry {
        index,
        name: name.to_string(),
        rho_d: brdf.rho_d(),
        lobes: brdf.channels.each_ref().map(|c| {
            c.lobes
                .iter()
                .map(|l| LobeEntry {
                    cxy: l.cxy,
                    cz: l.cz,
                    n: l.n,
                })
                .collect()
        }),
    }
}

/// Pixel coordinates (texel centres at integers) of texture coordinates `uv`.
fn uv_to_texel(uv: &Point2<f32>, size: u32) -> Point2<f64> {
    let s = f64::from(size);
    Point2::new(f64::from(uv.x) * s - 0.5, (1.0 - f64::from(uv.y)) * s - 0.5)
}

/// For every texel, the triangle and barycentric weights of the surface point at its centre.
fn rasterise(mesh: &Mesh, size: u32) -> Vec<Option<(u32, [f64; 2])>> {
    let n = size as usize;
    let mut cover = vec![None; n * n];
    for (t, triangle) in mesh.triangles.iter().enumerate() {
        let [a, b, c] = triangle.map(|i| uv_to_texel(&mesh.uvs[i as usize], size));
        let area = (b - a).perp(&(c - a));
        if area.abs() < 1e-12 {
            continue;
        }
        let lo = a.inf(&b).inf(&c);
        let hi = a.sup(&b).sup(&c);
        let (x0, x1) = (
            lo.x.ceil().max(0.0) as usize,
            (hi.x.floor().max(-1.0) + 1.0) as usize,
        );
        let (y0, y1) = (
            lo.y.ceil().max(0.0) as usize,
            (hi.y.floor().max(-1.0) + 1.0) as usize,
        );
        for y in y0..y1.min(n) {
            for x in x0..x1.min(n) {
                let q = Point2::new(x as f64, y as f64);
                let w1 = (q - a).perp(&(c - a)) / area;
                let w2 = (b - a).perp(&(q - a)) / area;
                let eps = -1e-9;
                if w1 >= eps && w2 >= eps && 1.0 - w1 - w2 >= eps {
                    cover[y * n + x] = Some((t as u32, [w1.clamp(0.0, 1.0), w2.clamp(0.0, 1.0)]));
                }
            }
        }
    }
    cover
}

/// Evaluate the ground truth at every covered texel (in parallel) and dilate past the charts.
fn bake(object: &BuiltinObject, size: u32) -> Vec<Texel> {
    let cover = rasterise(&object.mesh, size);
    let mut texels: Vec<Texel> = cover
        .par_iter()
        .map(|sample| match sample {
            None => Texel::EMPTY,
            Some((triangle, barycentric)) => {
                let point = object.mesh.surface_point(*triangle, *barycentric);
                let brdf = object.brdf.brdf_at(&point);
                let normal = object.brdf.normal_at(&point);
                let lobe = brdf.channels[1]
                    .lobes
                    .first()
                    .map(|l| [l.cxy, l.cz, l.n])
                    .unwrap_or([0.0; 3]);
                Texel {
                    rho_d: brdf.rho_d().map(|v| v as f32),
                    lobe: lobe.map(|v| v as f32),
                    normal: [normal.x, normal.y, normal.z].map(|v| v as f32),
                    material: object.brdf.material_at(&point) as f32,
                }
            }
        })
        .collect();
    let mut filled: Vec<bool> = cover.iter().map(Option::is_some).collect();
    dilate(&mut texels, &mut filled, size as usize, DILATE_TEXELS);
    texels
}

/// Give each empty texel next to a filled one that neighbour's values, `rings` times.
fn dilate(texels: &mut [Texel], filled: &mut [bool], n: usize, rings: usize) {
    const NEIGHBOURS: [(isize, isize); 8] = [
        (-1, 0),
        (1, 0),
        (0, -1),
        (0, 1),
        (-1, -1),
        (1, -1),
        (-1, 1),
        (1, 1),
    ];
    for _ in 0..rings {
        let mut updates = Vec::new();
        for y in 0..n {
            for x in 0..n {
                if filled[y * n + x] {
                    continue;
                }
                let source = NEIGHBOURS.iter().find_map(|(dx, dy)| {
                    let (sx, sy) = (x.checked_add_signed(*dx)?, y.checked_add_signed(*dy)?);
                    (sx < n && sy < n && filled[sy * n + sx]).then_some(sy * n + sx)
                });
                if let Some(source) = source {
                    updates.push((y * n + x, source));
                }
            }
        }
        for (target, source) in updates {
            texels[target] = texels[source];
            filled[target] = true;
        }
    }
}

fn write_obj(
    mesh: &Mesh,
    name: &str,
    path: &Path,
    mtl_name: &str,
    material: &str,
) -> Result<(), ExportError> {
    let file = File::create(path).map_err(|e| file_error(path, e))?;
    let mut w = BufWriter::new(file);
    let result = (|| -> std::io::Result<()> {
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
    })();
    result.map_err(|e| file_error(path, e))
}

fn write_mtl(path: &Path, material: &str, rho_d_map: &str) -> Result<(), ExportError> {
    let text = format!(
        "# map_Kd holds rho_d = albedo / pi as linear RGB (multiply by pi for the albedo);\n\
         # the specular lobes are in the EXR maps and the _materials.json beside this file\n\
         newmtl {material}\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd {rho_d_map}\n"
    );
    std::fs::write(path, text).map_err(|e| file_error(path, e))
}

fn write_ply(mesh: &Mesh, name: &str, path: &Path, texture: &str) -> Result<(), ExportError> {
    let file = File::create(path).map_err(|e| file_error(path, e))?;
    let mut w = BufWriter::new(file);
    let result = (|| -> std::io::Result<()> {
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
    })();
    result.map_err(|e| file_error(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::builtin;

    fn check_maps_match_truth(object: &BuiltinObject, dir: &Path, stem: &str, size: u32) {
        let read = |suffix: &str| {
            LinearImage::read_exr(&dir.join(format!("{stem}{suffix}"))).expect("exr reads back")
        };
        let (rho_d, lobe, normal, material) = (
            read("_rho_d.exr"),
            read("_lobe.exr"),
            read("_normal.exr"),
            read("_material.exr"),
        );
        let cover = rasterise(&object.mesh, size);
        let mut checked = 0;
        for (k, sample) in cover.iter().enumerate().step_by(7) {
            let (x, y) = ((k % size as usize) as u32, (k / size as usize) as u32);
            let Some((triangle, barycentric)) = sample else {
                continue;
            };
            let point = object.mesh.surface_point(*triangle, *barycentric);
            let brdf = object.brdf.brdf_at(&point);
            let truth_normal = object.brdf.normal_at(&point);
            for c in 0..3 {
                assert!((f64::from(rho_d.get(x, y)[c]) - brdf.rho_d()[c]).abs() < 1e-6);
                assert!((f64::from(normal.get(x, y)[c]) - truth_normal[c]).abs() < 1e-6);
            }
            let l = brdf.channels[1].lobes[0];
            let stored = lobe.get(x, y).map(f64::from);
            assert!(
                (stored[0] - l.cxy).abs() < 1e-5
                    && (stored[1] - l.cz).abs() < 1e-5
                    && (stored[2] - l.n).abs() < 1e-4
            );
            assert_eq!(
                material.get(x, y)[0] as usize,
                object.brdf.material_at(&point)
            );
            // The texel centre's surface point has the texel's texture coordinates.
            let uv = point.uv.expect("uv");
            assert!((uv.x * f64::from(size) - 0.5 - f64::from(x)).abs() < 1e-3);
            assert!(((1.0 - uv.y) * f64::from(size) - 0.5 - f64::from(y)).abs() < 1e-3);
            checked += 1;
        }
        assert!(checked > 100, "{checked} texels checked");
    }

    #[test]
    fn obj_export_writes_mesh_mtl_maps_and_json() {
        let dir = tempfile::tempdir().expect("temp dir");
        let object = builtin("tile").expect("tile");
        let path = dir.path().join("tile.obj");
        let files = export_object(&object, &path, 128).expect("export");
        let names: Vec<String> = files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "tile.obj",
                "tile.mtl",
                "tile_rho_d.exr",
                "tile_lobe.exr",
                "tile_normal.exr",
                "tile_material.exr",
                "tile_materials.json"
            ]
        );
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
        let json: MaterialsFile = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("tile_materials.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(json.materials.len(), 2);
        assert_eq!(json.materials[1].name, object.materials[1].0);
        assert_eq!(
            json.materials[1].lobes[1][0].n,
            object.materials[1].1.channels[1].lobes[0].n
        );
        assert_eq!(json.maps[1].channels, ["cxy", "cz", "n"].map(String::from));
        check_maps_match_truth(&object, dir.path(), "tile", 128);
    }

    #[test]
    fn ply_export_of_the_figurine_reads_back() {
        let dir = tempfile::tempdir().expect("temp dir");
        let object = builtin("figurine").expect("figurine");
        let path = dir.path().join("fig.ply");
        let files = export_object(&object, &path, 256).expect("export");
        assert_eq!(files.len(), 6);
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
        check_maps_match_truth(&object, dir.path(), "fig", 256);
    }

    #[test]
    fn rasterised_atlas_covers_the_charts() {
        // sphere5's one chart is the whole square: every texel centre is on the surface, but for
        // the half of each pole quad whose triangle collapsed to a point.
        let sphere = builtin("sphere5").expect("sphere5");
        let cover = rasterise(&sphere.mesh, 64);
        let pole_row = 1.0 / 80.0;
        for (k, sample) in cover.iter().enumerate() {
            let v = 1.0 - ((k / 64) as f64 + 0.5) / 64.0;
            if v > pole_row && v < 1.0 - pole_row {
                assert!(sample.is_some(), "texel {k} (v = {v}) is not covered");
            }
        }
        // The tile's six charts cover part of the atlas, the gutters stay empty.
        let tile = builtin("tile").expect("tile");
        let cover = rasterise(&tile.mesh, 200);
        let covered = cover.iter().filter(|c| c.is_some()).count() as f64 / cover.len() as f64;
        assert!((0.2..0.95).contains(&covered), "covered {covered}");
        for (k, sample) in cover.iter().enumerate() {
            if let Some((t, [b1, b2])) = *sample {
                let tri = tile.mesh.triangles[t as usize]
                    .map(|i| uv_to_texel(&tile.mesh.uvs[i as usize], 200));
                let q = tri[0] + b1 * (tri[1] - tri[0]) + b2 * (tri[2] - tri[0]);
                assert!((q - Point2::new((k % 200) as f64, (k / 200) as f64)).norm() < 1e-6);
            }
        }
    }

    #[test]
    fn dilation_fills_only_near_the_charts() {
        let n = 9;
        let mut texels = vec![Texel::EMPTY; n * n];
        let mut filled = vec![false; n * n];
        let mark = Texel {
            material: 3.0,
            ..Texel::EMPTY
        };
        texels[4 * n + 4] = mark;
        filled[4 * n + 4] = true;
        dilate(&mut texels, &mut filled, n, 2);
        for y in 0..n {
            for x in 0..n {
                let near = x.abs_diff(4) <= 2 && y.abs_diff(4) <= 2;
                assert_eq!(texels[y * n + x].material == 3.0, near, "({x}, {y})");
            }
        }
    }

    #[test]
    fn bad_requests_are_refused_before_writing() {
        let dir = tempfile::tempdir().expect("temp dir");
        let object = builtin("tile").expect("tile");
        let err = export_object(&object, &dir.path().join("tile.stl"), 64).unwrap_err();
        assert!(matches!(err, ExportError::UnknownFormat { .. }), "{err}");
        let err = export_object(&object, &dir.path().join("tile.obj"), 0).unwrap_err();
        assert_eq!(err.to_string(), "texture size 0 is outside 1..=4096");
        let mut bare = object.clone();
        bare.mesh.uvs.clear();
        assert!(matches!(
            export_object(&bare, &dir.path().join("t.ply"), 8),
            Err(ExportError::NoTextureCoordinates { .. })
        ));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
