//! Writing a mesh with its ground-truth material maps so other tools can use the same objects.
//!
//! Beside `<stem>.obj` (with `<stem>.mtl`) or a binary `<stem>.ply` go RGB f32 EXR maps over
//! the UV atlas and `<stem>_materials.json`, which describes the materials and the layout:
//! - `<stem>_rho_d.exr`: `rho_d` (diffuse BRDF value, albedo/π) of red, green, blue;
//! - `<stem>_lobe<k>_cxy.exr`, `<stem>_lobe<k>_cz.exr`, `<stem>_lobe<k>_n.exr`: `C_xy`, `C_z`
//!   and `N` of lobe k of red, green, blue, for k below the most lobes a channel of the object
//!   has (`lobes` in the JSON); a channel with fewer lobes holds 0 0 0 there;
//! - `<stem>_normal.exr`: true unit normal in object coordinates, x y z;
//! - `<stem>_material.exr`: material index in all three channels.
//!
//! Texel (x, y) (row y from the top) is centred at u = (x + ½)/size, v = 1 − (y + ½)/size.
//! Texels within `DILATE_TEXELS` of a chart copy a neighbour's values; texels farther from every
//! chart are 0, with material −1.

mod atlas;
mod layout;
mod mesh_files;

use std::path::{Path, PathBuf};

use crate::linear_image::LinearImage;
use crate::objects::BuiltinObject;

pub use atlas::DILATE_TEXELS;
pub use layout::{LobeEntry, MapFile, MaterialEntry, MaterialsFile, NO_MATERIAL};

use layout::MapKind;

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

/// Largest texture side accepted (a 4096² export of a one-lobe object holds about 2 GB in memory).
pub const MAX_TEXTURE_SIZE: u32 = 4096;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Format {
    Obj,
    Ply,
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
    let mesh_name = path
        .file_name()
        .and_then(|s| s.to_str())
        .unwrap_or_default()
        .to_string();
    let maps = MapKind::all(layout::lobe_count(object));
    let rho_d_name = MapKind::RhoD.file_name(&stem);

    let mut written = Vec::new();
    match format {
        Format::Obj => {
            let mtl_name = format!("{stem}.mtl");
            mesh_files::write_obj(&object.mesh, object.name, path, &mtl_name, &stem)
                .map_err(|e| file_error(path, e))?;
            written.push(path.to_path_buf());
            let mtl_path = dir.join(&mtl_name);
            mesh_files::write_mtl(&mtl_path, &stem, &rho_d_name)
                .map_err(|e| file_error(&mtl_path, e))?;
            written.push(mtl_path);
        }
        Format::Ply => {
            mesh_files::write_ply(&object.mesh, object.name, path, &rho_d_name)
                .map_err(|e| file_error(path, e))?;
            written.push(path.to_path_buf());
        }
    }

    let planes = atlas::bake(object, texture_size, &maps);
    for (kind, pixels) in maps.iter().zip(planes) {
        let image = LinearImage {
            width: texture_size,
            height: texture_size,
            pixels,
        };
        let file = dir.join(kind.file_name(&stem));
        image.write_exr(&file).map_err(|e| file_error(&file, e))?;
        written.push(file);
    }

    let description = layout::describe(object, &mesh_name, &stem, texture_size, &maps);
    let json_path = dir.join(format!("{stem}_materials.json"));
    let json = serde_json::to_string_pretty(&description).map_err(|e| file_error(&json_path, e))?;
    std::fs::write(&json_path, json + "\n").map_err(|e| file_error(&json_path, e))?;
    written.push(json_path);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::SurfacePoint;
    use crate::objects::builtin;
    use crate::objects::figurine::BRASS;

    /// The maps of an export, read back, and the lobe count.
    struct Maps {
        rho_d: LinearImage,
        /// `[cxy, cz, n]` per lobe.
        lobes: Vec<[LinearImage; 3]>,
        normal: LinearImage,
        material: LinearImage,
    }

    fn read_maps(dir: &Path, stem: &str, lobes: usize) -> Maps {
        let read = |suffix: &str| {
            LinearImage::read_exr(&dir.join(format!("{stem}{suffix}"))).expect("exr reads back")
        };
        Maps {
            rho_d: read("_rho_d.exr"),
            lobes: (0..lobes)
                .map(|k| ["cxy", "cz", "n"].map(|p| read(&format!("_lobe{k}_{p}.exr"))))
                .collect(),
            normal: read("_normal.exr"),
            material: read("_material.exr"),
        }
    }

    /// Every lobe parameter of every channel at texel (x, y) equals the truth at `point`.
    fn check_lobes(object: &BuiltinObject, maps: &Maps, x: u32, y: u32, point: &SurfacePoint) {
        let brdf = object.brdf.brdf_at(point);
        for (k, [cxy, cz, n]) in maps.lobes.iter().enumerate() {
            for c in 0..3 {
                let l = brdf.channels[c].lobes[k];
                let stored = [cxy, cz, n].map(|m| f64::from(m.get(x, y)[c]));
                assert!(
                    (stored[0] - l.cxy).abs() < 1e-5 * l.cxy.abs().max(1.0)
                        && (stored[1] - l.cz).abs() < 1e-5 * l.cz.abs().max(1.0)
                        && (stored[2] - l.n).abs() < 1e-5 * l.n.max(1.0),
                    "texel ({x}, {y}) lobe {k} channel {c}: {stored:?} vs {l:?}"
                );
            }
        }
    }

    fn check_maps_match_truth(object: &BuiltinObject, maps: &Maps, size: u32) {
        let cover = crate::atlas::raster::rasterise(&object.mesh, size);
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
                assert!((f64::from(maps.rho_d.get(x, y)[c]) - brdf.rho_d()[c]).abs() < 1e-6);
                assert!((f64::from(maps.normal.get(x, y)[c]) - truth_normal[c]).abs() < 1e-6);
            }
            check_lobes(object, maps, x, y, &point);
            assert_eq!(
                maps.material.get(x, y)[0] as usize,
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

    fn file_names(files: &[PathBuf]) -> Vec<String> {
        files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect()
    }

    #[test]
    fn obj_export_writes_mesh_mtl_maps_and_json() {
        let dir = tempfile::tempdir().expect("temp dir");
        let object = builtin("tile").expect("tile");
        let path = dir.path().join("tile.obj");
        let files = export_object(&object, &path, 128).expect("export");
        assert_eq!(
            file_names(&files),
            [
                "tile.obj",
                "tile.mtl",
                "tile_rho_d.exr",
                "tile_lobe0_cxy.exr",
                "tile_lobe0_cz.exr",
                "tile_lobe0_n.exr",
                "tile_normal.exr",
                "tile_material.exr",
                "tile_materials.json"
            ]
        );
        assert!(files.iter().all(|f| f.is_file()));
        let (models, materials) =
            tobj::load_obj(&path, &tobj::GPU_LOAD_OPTIONS).expect("obj parses");
        assert_eq!(
            models[0].mesh.indices.len(),
            3 * object.mesh.triangles.len()
        );
        let materials = materials.expect("mtl parses");
        assert_eq!(
            materials[0].diffuse_texture.as_deref(),
            Some("tile_rho_d.exr")
        );
        let json: MaterialsFile = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("tile_materials.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(json.lobes, 1);
        assert_eq!(json.materials.len(), 2);
        assert_eq!(json.materials[1].name, object.materials[1].0);
        assert_eq!(
            json.materials[1].lobes[1][0].n,
            object.materials[1].1.channels[1].lobes[0].n
        );
        let listed: Vec<&str> = json.maps.iter().map(|m| m.file.as_str()).collect();
        assert_eq!(listed, file_names(&files)[2..8]);
        assert_eq!(
            json.maps[1].channels,
            ["red", "green", "blue"].map(String::from)
        );
        check_maps_match_truth(&object, &read_maps(dir.path(), "tile", 1), 128);
    }

    #[test]
    fn ply_export_of_the_figurine_reads_back() {
        let dir = tempfile::tempdir().expect("temp dir");
        let object = builtin("figurine").expect("figurine");
        let path = dir.path().join("fig.ply");
        let files = export_object(&object, &path, 256).expect("export");
        assert_eq!(files.len(), 8);
        let mesh = crate::geometry::Mesh::load(&path).expect("ply reads back");
        assert_eq!(mesh.positions, object.mesh.positions);
        assert_eq!(mesh.uvs, object.mesh.uvs);
        check_maps_match_truth(&object, &read_maps(dir.path(), "fig", 1), 256);
    }

    #[test]
    fn brass_texels_keep_each_channels_own_lobe() {
        let dir = tempfile::tempdir().expect("temp dir");
        let object = builtin("figurine").expect("figurine");
        let size = 128;
        export_object(&object, &dir.path().join("fig.obj"), size).expect("export");
        let maps = read_maps(dir.path(), "fig", 1);
        let cover = crate::atlas::raster::rasterise(&object.mesh, size);
        let mut brass = 0;
        for (k, sample) in cover.iter().enumerate() {
            let Some((triangle, barycentric)) = sample else {
                continue;
            };
            let point = object.mesh.surface_point(*triangle, *barycentric);
            if object.brdf.material_at(&point) != BRASS {
                continue;
            }
            let (x, y) = ((k % size as usize) as u32, (k / size as usize) as u32);
            assert_eq!(maps.material.get(x, y)[0], BRASS as f32);
            check_lobes(&object, &maps, x, y, &point);
            // Brass reflects red most: its lobes differ per channel, and so do the maps.
            let [cxy, cz, _] = &maps.lobes[0];
            let (r, g, b) = (cz.get(x, y)[0], cz.get(x, y)[1], cz.get(x, y)[2]);
            assert!(r > g + 1e-4 && g > b + 1e-4, "cz {r} {g} {b}");
            assert!(
                cxy.get(x, y)[0] < cxy.get(x, y)[2],
                "cxy is negative, larger in magnitude in red"
            );
            brass += 1;
        }
        assert!(brass > 50, "{brass} brass texels");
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
