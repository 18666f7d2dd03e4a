//! The model folder (`<session>/model/`), written by `write_model` and read by `read_model`:
//! - `cluster.exr`: the texel's cluster index in R, G and B, −1 where no texel; not dilated, as
//!   it says which cells are texels;
//! - `weights_<k>.exr` for k in 0..⌈max_basis/3⌉: the texel's weights 3k, 3k+1, 3k+2 over its
//!   cluster's basis in R, G, B (0 past `max_basis`);
//! - `normal.exr`: unit normal in object coordinates, x y z;
//! - `diffuse.exr`: the diffuse albedo π·Σ_k t_k ρ_d,k in R, G, B: the object's colour from all
//!   views, without highlights or shading;
//! - `uncertainty.exr`: R covariance rank, G log10 of the Frobenius norm of the weights'
//!   covariance (`UNMEASURED_LOG_NORM` = 1e30 where unmeasured: finite, so filters survive it),
//!   B reflectance samples (exact below 2²⁴);
//! - `basis.json`: per cluster its name and basis BRDFs (Lafortune, per channel `rho_d` and lobes);
//! - `mesh.obj`: the atlas's mesh with its texture coordinates, object coordinates in metres;
//! - `model.json`: the manifest (every file, atlas size, texel, cluster and basis counts).
//!
//! All maps are RGB f32 EXR of the atlas's side; texel (x, y), row 0 at the top, is centred at
//! u = (x + ½)/size, v = 1 − (y + ½)/size. Maps but `cluster.exr` copy a neighbour's values up to
//! `DILATE_TEXELS` past the charts, against bleeding when filtered; farther away they hold 0.
//!
//! Crash safety: writing first deletes `model.json`, then writes each file under a temporary
//! name (`.partial-<name>`), fsyncs it and renames it into place, `model.json` last, then fsyncs
//! the folder. A folder holds a complete model exactly when it holds `model.json`.

use std::fs::File;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::atlas::Atlas;
use crate::atlas::raster::dilate_cells;
use crate::brdf::{Lafortune, LafortuneChannel, Lobe};
use crate::export::{DILATE_TEXELS, LobeEntry};
use crate::geometry::Mesh;
use crate::linear_image::LinearImage;
use crate::material::{ClusterBasis, MaterialModel, ModelError};

/// The manifest, written last: its presence marks a complete folder.
pub const MODEL_JSON: &str = "model.json";
/// Stored in `uncertainty.exr`'s G channel where the covariance norm is +∞ (unmeasured).
pub const UNMEASURED_LOG_NORM: f32 = 1e30;
const CLUSTER: &str = "cluster.exr";
const NORMAL: &str = "normal.exr";
const DIFFUSE: &str = "diffuse.exr";
const UNCERTAINTY: &str = "uncertainty.exr";
const BASIS: &str = "basis.json";
const MESH: &str = "mesh.obj";
const FORMAT: &str = "lumitexel-model";
const VERSION: u32 = 1;
const TEXEL_CONVENTION: &str =
    "texel (x, y), row 0 at the top, is centred at u = (x + 0.5) / size, v = 1 - (y + 0.5) / size";

/// A model read back from its folder: the atlas's texels are not stored, only its mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredModel {
    /// Texels row by row, as the atlas orders them.
    pub model: MaterialModel,
    pub mesh: Mesh,
}

/// `model.json`.
#[derive(Debug, Serialize, Deserialize)]
struct Manifest {
    format: String,
    version: u32,
    atlas_size: u32,
    texel_count: usize,
    cluster_count: usize,
    max_basis: usize,
    texel_convention: String,
    files: Vec<FileEntry>,
}

#[derive(Debug, Serialize, Deserialize)]
struct FileEntry {
    file: String,
    contents: String,
}

/// `basis.json`.
#[derive(Debug, Serialize, Deserialize)]
struct BasisFile {
    units: String,
    brdf: String,
    texel_convention: String,
    clusters: Vec<ClusterEntry>,
}

#[derive(Debug, Serialize, Deserialize)]
struct ClusterEntry {
    name: String,
    basis: Vec<BrdfEntry>,
}

/// One basis BRDF: `rho_d` and lobes of red, green, blue.
#[derive(Debug, Serialize, Deserialize)]
struct BrdfEntry {
    rho_d: [f64; 3],
    lobes: [Vec<LobeEntry>; 3],
}

/// File name of the weights of basis BRDFs 3k..3k+3.
fn weights_name(k: usize) -> String {
    format!("weights_{k}.exr")
}

/// Write the model folder `dir` (see the module docs); returns the files written, `model.json` last.
pub fn write_model(
    dir: &Path,
    atlas: &Atlas,
    model: &MaterialModel,
) -> Result<Vec<PathBuf>, ModelError> {
    check_fits(atlas, model)?;
    std::fs::create_dir_all(dir).map_err(|e| ModelError::file(dir, e))?;
    let marker = dir.join(MODEL_JSON);
    if marker.exists() {
        std::fs::remove_file(&marker).map_err(|e| ModelError::file(&marker, e))?;
        sync_dir(dir)?;
    }
    let exact = cell_sources(atlas.size, &model.cells, 0);
    let dilated = cell_sources(atlas.size, &model.cells, DILATE_TEXELS);
    let exr = |name: &str, image: LinearImage| {
        write_file(dir, name, |path| {
            image.write_exr(path).map_err(|e| e.to_string())
        })
    };
    let mut written = Vec::new();
    let mut entries = Vec::new();
    let mut note = |path: PathBuf, contents: String| {
        entries.push(FileEntry {
            file: file_name(&path),
            contents,
        });
        written.push(path);
    };
    let cluster = plane(atlas.size, &exact, [-1.0; 3], |t| {
        [model.cluster[t] as f32; 3]
    });
    note(
        exr(CLUSTER, cluster)?,
        "cluster index in R, G, B; -1: no texel".into(),
    );
    for k in 0..model.max_basis.div_ceil(3) {
        let weights = plane(atlas.size, &dilated, [0.0; 3], |t| {
            let w = model.texel_weights(t);
            [0, 1, 2].map(|c| w.get(3 * k + c).copied().unwrap_or(0.0))
        });
        let contents = format!("weights {}, {}, {} in R, G, B", 3 * k, 3 * k + 1, 3 * k + 2);
        note(exr(&weights_name(k), weights)?, contents);
    }
    let normal = plane(atlas.size, &dilated, [0.0; 3], |t| model.normals[t].into());
    note(
        exr(NORMAL, normal)?,
        "unit normal, object coordinates x, y, z".into(),
    );
    let diffuse = plane(atlas.size, &dilated, [0.0; 3], |t| model.diffuse_albedo(t));
    note(
        exr(DIFFUSE, diffuse)?,
        "diffuse albedo (pi times the weighted rho_d) in R, G, B".into(),
    );
    let uncertainty = plane(atlas.size, &dilated, [0.0; 3], |t| {
        let log_norm = model.log_covariance_norm[t];
        [
            f32::from(model.covariance_rank[t]),
            if log_norm.is_finite() {
                log_norm
            } else {
                UNMEASURED_LOG_NORM
            },
            model.samples[t] as f32,
        ]
    });
    let contents = format!(
        "R covariance rank, G log10 covariance Frobenius norm ({UNMEASURED_LOG_NORM:e}: unmeasured), B samples"
    );
    note(exr(UNCERTAINTY, uncertainty)?, contents);
    let basis = basis_file(&model.clusters);
    note(
        write_json(dir, BASIS, &basis)?,
        "basis BRDFs per cluster".into(),
    );
    let mesh = write_file(dir, MESH, |path| {
        atlas.mesh.save(path).map_err(|e| e.to_string())
    })?;
    note(
        mesh,
        "mesh with the atlas's texture coordinates, metres".into(),
    );
    let manifest = Manifest {
        format: FORMAT.into(),
        version: VERSION,
        atlas_size: atlas.size,
        texel_count: model.texel_count(),
        cluster_count: model.clusters.len(),
        max_basis: model.max_basis,
        texel_convention: TEXEL_CONVENTION.into(),
        files: entries,
    };
    written.push(write_json(dir, MODEL_JSON, &manifest)?);
    sync_dir(dir)?;
    Ok(written)
}

/// Read the model folder `dir`; refuses one without `model.json` as incomplete.
pub fn read_model(dir: &Path) -> Result<StoredModel, ModelError> {
    let manifest_path = dir.join(MODEL_JSON);
    if !manifest_path.is_file() {
        return Err(ModelError::Incomplete {
            dir: dir.display().to_string(),
        });
    }
    let manifest: Manifest = read_json(&manifest_path)?;
    if manifest.format != FORMAT || manifest.version != VERSION {
        let message = format!(
            "format {} version {}, expected {FORMAT} version {VERSION}",
            manifest.format, manifest.version
        );
        return Err(ModelError::file(&manifest_path, message));
    }
    let size = manifest.atlas_size;
    let image = |name: &str| -> Result<(PathBuf, LinearImage), ModelError> {
        let path = dir.join(name);
        let image = LinearImage::read_exr(&path).map_err(|e| ModelError::file(&path, e))?;
        if (image.width, image.height) != (size, size) {
            let message = format!("{}×{}, expected {size}×{size}", image.width, image.height);
            return Err(ModelError::file(&path, message));
        }
        Ok((path, image))
    };
    let (cluster_path, cluster_map) = image(CLUSTER)?;
    let mut cells = Vec::new();
    let mut cluster = Vec::new();
    for (k, pixel) in cluster_map.pixels.iter().enumerate() {
        let c = pixel[0];
        if c < 0.0 {
            continue;
        }
        if c.fract() != 0.0 || c as usize >= manifest.cluster_count {
            let message = format!(
                "texel {k} names cluster {c}, not one of {}",
                manifest.cluster_count
            );
            return Err(ModelError::file(&cluster_path, message));
        }
        cells.push(k);
        cluster.push(c as u32);
    }
    if cells.len() != manifest.texel_count {
        let message = format!(
            "{} texels, {MODEL_JSON} says {}",
            cells.len(),
            manifest.texel_count
        );
        return Err(ModelError::file(&cluster_path, message));
    }
    let mut weights = vec![0.0; cells.len() * manifest.max_basis];
    for k in 0..manifest.max_basis.div_ceil(3) {
        let (_, map) = image(&weights_name(k))?;
        for (t, &cell) in cells.iter().enumerate() {
            for (c, &w) in map.pixels[cell].iter().enumerate() {
                if 3 * k + c < manifest.max_basis {
                    weights[t * manifest.max_basis + 3 * k + c] = w;
                }
            }
        }
    }
    let (_, normal) = image(NORMAL)?;
    let (_, uncertainty) = image(UNCERTAINTY)?;
    let at = |map: &LinearImage| cells.iter().map(|&c| map.pixels[c]).collect::<Vec<_>>();
    let uncertainty = at(&uncertainty);
    let basis_path = dir.join(BASIS);
    let basis: BasisFile = read_json(&basis_path)?;
    if basis.clusters.len() != manifest.cluster_count {
        let message = format!(
            "{} clusters, {MODEL_JSON} says {}",
            basis.clusters.len(),
            manifest.cluster_count
        );
        return Err(ModelError::file(&basis_path, message));
    }
    let mesh_path = dir.join(MESH);
    let mesh = Mesh::load(&mesh_path).map_err(|e| ModelError::file(&mesh_path, e))?;
    let model = MaterialModel {
        atlas_size: size,
        clusters: basis
            .clusters
            .into_iter()
            .map(ClusterEntry::into_basis)
            .collect(),
        max_basis: manifest.max_basis,
        cells: cells
            .iter()
            .map(|&c| [c as u32 % size, c as u32 / size])
            .collect(),
        cluster,
        weights,
        normals: at(&normal).into_iter().map(Into::into).collect(),
        samples: uncertainty.iter().map(|u| u[2] as u32).collect(),
        covariance_rank: uncertainty.iter().map(|u| u[0] as u8).collect(),
        log_covariance_norm: uncertainty
            .iter()
            .map(|u| {
                if u[1] >= UNMEASURED_LOG_NORM {
                    f32::INFINITY
                } else {
                    u[1]
                }
            })
            .collect(),
    };
    Ok(StoredModel { model, mesh })
}

/// Refuse a model whose texels, clusters or weights do not fit the atlas.
fn check_fits(atlas: &Atlas, model: &MaterialModel) -> Result<(), ModelError> {
    let n = model.texel_count();
    let mismatch = |message: String| Err(ModelError::Mismatch { message });
    if model.atlas_size != atlas.size {
        return mismatch(format!(
            "model atlas size {} but atlas size {}",
            model.atlas_size, atlas.size
        ));
    }
    let lengths = [
        model.cells.len(),
        model.normals.len(),
        model.samples.len(),
        model.covariance_rank.len(),
        model.log_covariance_norm.len(),
        atlas.texels.len(),
    ];
    if lengths.iter().any(|&l| l != n) || model.weights.len() != n * model.max_basis {
        return mismatch(format!(
            "{n} texels but per-texel lengths {lengths:?} and {} weights",
            model.weights.len()
        ));
    }
    if let Some(c) = model
        .cells
        .iter()
        .find(|c| c[0] >= atlas.size || c[1] >= atlas.size)
    {
        return mismatch(format!("cell {c:?} outside the {0}×{0} atlas", atlas.size));
    }
    if let Some(c) = model
        .cluster
        .iter()
        .find(|&&c| c as usize >= model.clusters.len())
    {
        return mismatch(format!("cluster {c} of {}", model.clusters.len()));
    }
    if let Some(c) = model
        .clusters
        .iter()
        .find(|c| c.basis.len() > model.max_basis)
    {
        return mismatch(format!(
            "cluster {} has {} basis BRDFs, max_basis {}",
            c.name,
            c.basis.len(),
            model.max_basis
        ));
    }
    Ok(())
}

/// For every cell of a `size`² atlas, row by row, the texel whose values it holds: its own, or
/// after `rings` rings of dilation a neighbour's.
pub(crate) fn cell_sources(size: u32, cells: &[[u32; 2]], rings: usize) -> Vec<Option<u32>> {
    let n = size as usize;
    let mut sources = vec![None; n * n];
    for (t, [x, y]) in cells.iter().enumerate() {
        sources[*y as usize * n + *x as usize] = Some(t as u32);
    }
    dilate_cells(&mut sources, n, None, rings as u32);
    sources
}

/// A `size`² image holding `value(texel)` where a cell has a source texel, `empty` elsewhere.
pub(crate) fn plane(
    size: u32,
    sources: &[Option<u32>],
    empty: [f32; 3],
    value: impl Fn(usize) -> [f32; 3],
) -> LinearImage {
    let mut image = LinearImage::new(size, size);
    for (pixel, source) in image.pixels.iter_mut().zip(sources) {
        *pixel = source.map_or(empty, |t| value(t as usize));
    }
    image
}

/// Write `dir/name` crash-safely: `write` fills `.partial-<name>`, which is fsync'd and renamed.
pub(crate) fn write_file(
    dir: &Path,
    name: &str,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<PathBuf, ModelError> {
    let path = dir.join(name);
    let partial = dir.join(format!(".partial-{name}"));
    write(&partial).map_err(|e| ModelError::file(&path, e))?;
    File::open(&partial)
        .and_then(|f| f.sync_all())
        .and_then(|()| std::fs::rename(&partial, &path))
        .map_err(|e| ModelError::file(&path, e))?;
    Ok(path)
}

/// Write `value` as pretty JSON to `dir/name` crash-safely.
pub(crate) fn write_json(
    dir: &Path,
    name: &str,
    value: &impl Serialize,
) -> Result<PathBuf, ModelError> {
    let text =
        serde_json::to_string_pretty(value).map_err(|e| ModelError::file(&dir.join(name), e))?;
    write_file(dir, name, |path| {
        std::fs::write(path, text).map_err(|e| e.to_string())
    })
}

/// Make the renames in `dir` durable.
pub(crate) fn sync_dir(dir: &Path) -> Result<(), ModelError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| ModelError::file(dir, e))
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ModelError> {
    let text = std::fs::read_to_string(path).map_err(|e| ModelError::file(path, e))?;
    serde_json::from_str(&text).map_err(|e| ModelError::file(path, e))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn basis_file(clusters: &[ClusterBasis]) -> BasisFile {
    let brdf = |b: &Lafortune| BrdfEntry {
        rho_d: b.rho_d(),
        lobes: b.channels.each_ref().map(|c| {
            c.lobes
                .iter()
                .map(|l| LobeEntry {
                    cxy: l.cxy,
                    cz: l.cz,
                    n: l.n,
                })
                .collect()
        }),
    };
    BasisFile {
        units: "BRDF values in 1/sr; rho_d = albedo / pi; object coordinates in metres, z up".into(),
        brdf: "f = rho_d + sum over lobes of max(0, cxy (lx vx + ly vy) + cz lz vz)^n, per channel, local frame z = normal".into(),
        texel_convention: TEXEL_CONVENTION.into(),
        clusters: clusters
            .iter()
            .map(|c| ClusterEntry {
                name: c.name.clone(),
                basis: c.basis.iter().map(brdf).collect(),
            })
            .collect(),
    }
}

impl ClusterEntry {
    fn into_basis(self) -> ClusterBasis {
        let brdf = |b: BrdfEntry| Lafortune {
            channels: [0, 1, 2].map(|c| LafortuneChannel {
                rho_d: b.rho_d[c],
                lobes: b.lobes[c]
                    .iter()
                    .map(|l| Lobe {
                        cxy: l.cxy,
                        cz: l.cz,
                        n: l.n,
                    })
                    .collect(),
            }),
        };
        ClusterBasis {
            name: self.name,
            basis: self.basis.into_iter().map(brdf).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::fixtures::sphere5_model;

    fn written(size: u32, basis: usize) -> (tempfile::TempDir, Atlas, MaterialModel, Vec<PathBuf>) {
        let (_, atlas, mut model) = sphere5_model(size, basis);
        for (k, w) in model.weights.iter_mut().enumerate() {
            *w = (k as f32 * 0.37).sin().abs();
        }
        let dir = tempfile::tempdir().expect("temp dir");
        let files = write_model(&dir.path().join("model"), &atlas, &model).expect("written");
        (dir, atlas, model, files)
    }

    #[test]
    fn diffuse_map_is_the_true_albedo_of_each_texel() {
        let (object, atlas, model) = sphere5_model(48, 2);
        let dir = tempfile::tempdir().expect("temp dir");
        write_model(dir.path(), &atlas, &model).expect("written");
        let diffuse = LinearImage::read_exr(&dir.path().join(DIFFUSE)).unwrap();
        for texel in &atlas.texels {
            let point = object.mesh.surface_point(texel.triangle, texel.barycentric);
            let rho_d = object.brdf.brdf_at(&point).rho_d();
            let stored = diffuse.pixels[(texel.y * 48 + texel.x) as usize];
            for c in 0..3 {
                let albedo = std::f64::consts::PI * rho_d[c];
                assert!(
                    (f64::from(stored[c]) - albedo).abs() < 1e-6,
                    "{stored:?} {rho_d:?}"
                );
            }
        }
    }

    #[test]
    fn written_model_reads_back_exactly() {
        let (dir, atlas, model, _) = written(48, 4);
        let stored = read_model(&dir.path().join("model")).expect("read");
        assert!(stored.model == model, "the model read back differs");
        // The OBJ file keeps the triangles' corners (unreferenced vertices are dropped).
        assert_eq!(stored.mesh.triangles.len(), atlas.mesh.triangles.len());
        for (a, b) in stored.mesh.triangles.iter().zip(&atlas.mesh.triangles) {
            for (&i, &j) in a.iter().zip(b) {
                assert_eq!(
                    stored.mesh.positions[i as usize],
                    atlas.mesh.positions[j as usize]
                );
                assert_eq!(stored.mesh.uvs[i as usize], atlas.mesh.uvs[j as usize]);
            }
        }
    }

    #[test]
    fn written_files_are_listed_sized_and_marked_complete_last() {
        let (dir, _, model, files) = written(40, 4);
        let names: Vec<String> = files.iter().map(|f| file_name(f)).collect();
        let expected = [
            CLUSTER,
            "weights_0.exr",
            "weights_1.exr",
            NORMAL,
            DIFFUSE,
            UNCERTAINTY,
            BASIS,
            MESH,
            MODEL_JSON,
        ];
        assert_eq!(names, expected);
        let folder: Vec<_> = std::fs::read_dir(dir.path().join("model"))
            .unwrap()
            .collect();
        assert_eq!(folder.len(), expected.len(), "no partial files left");
        for name in expected.iter().filter(|n| n.ends_with(".exr")) {
            let image = LinearImage::read_exr(&dir.path().join("model").join(name)).unwrap();
            assert_eq!((image.width, image.height), (40, 40), "{name}");
        }
        let manifest: Manifest = read_json(files.last().unwrap()).unwrap();
        let listed: Vec<&str> = manifest.files.iter().map(|f| f.file.as_str()).collect();
        assert_eq!(listed, expected[..expected.len() - 1]);
        assert_eq!(
            (manifest.texel_count, manifest.cluster_count),
            (model.texel_count(), 5)
        );
        // Weights 6 and 7 do not exist: the last file's B channel is 0 everywhere.
        let weights_1 = LinearImage::read_exr(&files[2]).unwrap();
        assert!(weights_1.pixels.iter().all(|p| p[2] == 0.0));
    }

    #[test]
    fn maps_are_dilated_past_the_charts_but_cluster_marks_only_texels() {
        // Drop rows 20..26 of texels: rows 20, 21, 24, 25 are then dilated into, 22 and 23 not.
        let (_, mut atlas, mut model) = sphere5_model(48, 1);
        let keep: Vec<bool> = model
            .cells
            .iter()
            .map(|c| !(20..26).contains(&c[1]))
            .collect();
        fn kept<T>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = keep.iter();
            v.retain(|_| *k.next().unwrap());
        }
        kept(&mut atlas.texels, &keep);
        kept(&mut model.cells, &keep);
        kept(&mut model.cluster, &keep);
        kept(&mut model.weights, &keep);
        kept(&mut model.normals, &keep);
        kept(&mut model.samples, &keep);
        kept(&mut model.covariance_rank, &keep);
        kept(&mut model.log_covariance_norm, &keep);
        let dir = tempfile::tempdir().expect("temp dir");
        write_model(dir.path(), &atlas, &model).expect("written");
        let read = |name: &str| LinearImage::read_exr(&dir.path().join(name)).unwrap();
        let (cluster, normal) = (read(CLUSTER), read(NORMAL));
        let exact = cell_sources(48, &model.cells, 0);
        let dilated = cell_sources(48, &model.cells, DILATE_TEXELS);
        let (mut filled, mut empty) = (0, 0);
        for (k, (e, d)) in exact.iter().zip(&dilated).enumerate() {
            let texel = |t: &u32| *t as usize;
            match (e, d) {
                (None, Some(t)) => {
                    filled += 1;
                    assert_eq!(cluster.pixels[k], [-1.0; 3]);
                    assert_eq!(normal.pixels[k], <[f32; 3]>::from(model.normals[texel(t)]));
                }
                (None, None) => {
                    empty += 1;
                    assert_eq!((cluster.pixels[k], normal.pixels[k]), ([-1.0; 3], [0.0; 3]));
                }
                (Some(t), _) => {
                    assert_eq!(cluster.pixels[k], [model.cluster[texel(t)] as f32; 3]);
                }
            }
        }
        assert_eq!((filled, empty), (4 * 48, 2 * 48));
    }

    #[test]
    fn a_folder_without_model_json_is_refused_as_incomplete() {
        let (dir, _, _, files) = written(16, 1);
        std::fs::remove_file(files.last().unwrap()).unwrap();
        let error = read_model(&dir.path().join("model")).expect_err("incomplete");
        assert!(matches!(error, ModelError::Incomplete { .. }), "{error}");
        assert!(error.to_string().contains("no model.json"), "{error}");
    }

    #[test]
    fn a_model_that_does_not_fit_its_atlas_is_refused() {
        let (_, atlas, mut model) = sphere5_model(16, 1);
        model.cluster[3] = 9;
        let dir = tempfile::tempdir().expect("temp dir");
        let error = write_model(dir.path(), &atlas, &model).expect_err("cluster 9 of 5");
        assert!(error.to_string().contains("cluster 9 of 5"), "{error}");
    }
}
