//! `lumitexel reconstruct INPUT --out DIR`: the material model from registered views (a views
//! manifest, a registered capture folder, or a folder of them); writes `DIR/model/` and
//! `DIR/report.json`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use lumitexel_core::atlas::{AtlasOptions, build};
use lumitexel_core::linear_image::LinearImage;
use lumitexel_core::material::{write_gltf, write_model};
use lumitexel_core::reconstruct::bench::HeldoutImage;
use lumitexel_core::reconstruct::report::Report;
use lumitexel_core::reconstruct::{ReconstructOptions, Reconstruction, bench, reconstruct};

use crate::cli::progress::Bar;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A views manifest (JSON), a registered capture folder, or a folder of capture folders
    pub input: PathBuf,
    /// Output folder: gets `model/` and `report.json`
    #[arg(long)]
    pub out: PathBuf,
    /// Atlas side, texels
    #[arg(long, default_value_t = 512)]
    pub atlas: u32,
    /// Materials to split into (default: chosen by the split criterion)
    #[arg(long)]
    pub materials: Option<usize>,
    /// Skip the normal fit
    #[arg(long)]
    pub no_normals: bool,
    /// Seed of the clustering's random subset
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The pipeline's options from the flags both `reconstruct` and `bench reconstruct` take.
pub fn options(
    atlas: u32,
    materials: Option<usize>,
    no_normals: bool,
    seed: u64,
) -> ReconstructOptions {
    ReconstructOptions {
        atlas_size: atlas,
        materials,
        normals: !no_normals,
        seed,
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (mesh, views) = lumitexel_daemon::reconstruct_input::views_from_folder(&args.input)?;
    let options = options(args.atlas, args.materials, args.no_normals, args.seed);
    let atlas = build(&mesh, options.atlas_size, &AtlasOptions::default())
        .with_context(|| format!("texture atlas of the mesh of {}", args.input.display()))?;
    let bar = Bar::new();
    let started = std::time::Instant::now();
    let (reconstruction, lumitexels, figures) = reconstruct(atlas, &views, &options, &bar)?;
    bar.0.finish_and_clear();
    let name = args
        .input
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut report = bench::report(&name, views.len(), &reconstruction, &lumitexels, &figures);
    report
        .timings_s
        .insert("total".into(), started.elapsed().as_secs_f64());
    write_outputs(&args.out, &reconstruction, &report, &[])?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

/// Write `out/model/` (its `model.json` last), the glTF export into it, the held-out
/// comparisons into `out/heldout/`, then `out/report.json` through a temporary name: a folder
/// without report.json is not a finished reconstruction.
pub fn write_outputs(
    out: &Path,
    reconstruction: &Reconstruction,
    report: &Report,
    heldout: &[HeldoutImage],
) -> anyhow::Result<()> {
    let report_path = out.join("report.json");
    if report_path.exists() {
        std::fs::remove_file(&report_path).with_context(|| format!("{}", report_path.display()))?;
    }
    let model_dir = out.join("model");
    write_model(&model_dir, &reconstruction.atlas, &reconstruction.model)
        .with_context(|| format!("writing {}", model_dir.display()))?;
    write_gltf(&model_dir, &reconstruction.atlas, &reconstruction.model)
        .with_context(|| format!("writing the glTF export into {}", model_dir.display()))?;
    write_heldout(&out.join("heldout"), heldout)?;
    let temporary = out.join("report.json.partial");
    std::fs::write(&temporary, serde_json::to_vec_pretty(report)?)
        .with_context(|| format!("{}", temporary.display()))?;
    std::fs::File::open(&temporary)?.sync_all()?;
    std::fs::rename(&temporary, &report_path)
        .with_context(|| format!("{}", report_path.display()))?;
    Ok(())
}

/// Per held-out view, `NAME-truth.png`, `NAME-relit.png` and `NAME-error.png` (|relit − truth|),
/// all three at one exposure: the truth's 99th-percentile object value maps to white.
fn write_heldout(dir: &Path, heldout: &[HeldoutImage]) -> anyhow::Result<()> {
    if heldout.is_empty() {
        return Ok(());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    for image in heldout {
        let scale = 1.0 / percentile_of_lit(&image.truth, 0.99).max(1e-12);
        let mut error = image.truth.clone();
        for (e, r) in error.pixels.iter_mut().zip(&image.relit.pixels) {
            for c in 0..3 {
                e[c] = (r[c] - e[c]).abs();
            }
        }
        for (suffix, picture) in [
            ("truth", &image.truth),
            ("relit", &image.relit),
            ("error", &error),
        ] {
            let path = dir.join(format!("{}-{suffix}.png", image.name));
            picture.write_preview_png(&path, scale)?;
        }
    }
    Ok(())
}

/// The `q` quantile of the brightest channel over pixels that are not black.
fn percentile_of_lit(image: &LinearImage, q: f64) -> f32 {
    let mut values: Vec<f32> = image
        .pixels
        .iter()
        .map(|p| p[0].max(p[1]).max(p[2]))
        .filter(|v| *v > 0.0)
        .collect();
    if values.is_empty() {
        return 1.0;
    }
    let k = ((values.len() - 1) as f64 * q) as usize;
    *values.select_nth_unstable_by(k, f32::total_cmp).1
}
