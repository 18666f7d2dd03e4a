//! `lumitexel bench lumitexels`: the fitting stages (clustering, projection, normals) on a
//! million synthetic lumitexels of `sphere5`, timed per stage with the peak memory; prints JSON.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use lumitexel_core::atlas::{AtlasOptions, build};
use lumitexel_core::objects;
use lumitexel_core::reconstruct::bench::synthetic_lumitexels;
use lumitexel_core::reconstruct::{ReconstructOptions, fit_model};
use serde::Serialize;

use crate::cli::progress::Bar;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Lumitexels
    #[arg(long, default_value_t = 1_000_000)]
    pub count: usize,
    /// Samples drawn per lumitexel (those past 80° are dropped)
    #[arg(long, default_value_t = 7)]
    pub samples: usize,
    /// Relative σ of the noise
    #[arg(long, default_value_t = 0.02)]
    pub noise: f64,
    /// Materials (default: chosen by the split criterion)
    #[arg(long)]
    pub materials: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write the JSON here
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Serialize)]
struct Output {
    lumitexels: usize,
    samples: usize,
    atlas_size: u32,
    clusters: usize,
    timings_s: BTreeMap<String, f64>,
    /// Peak resident memory of the process (VmHWM), GB.
    peak_memory_gb: Option<f64>,
    threads: usize,
}

/// Peak resident set size of this process in bytes (Linux `/proc/self/status`).
fn peak_rss() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let object = objects::builtin("sphere5").context("sphere5 is built in")?;
    // sphere5's charts cover about 78 % of its atlas: the smallest power-of-two-ish side that
    // holds `count` texels.
    let mut size = 256;
    let atlas = loop {
        let atlas = build(&object.mesh, size, &AtlasOptions::default())?;
        if atlas.texels.len() >= args.count || size >= 8192 {
            break atlas;
        }
        size = (size as f64 * 1.25) as u32;
    };
    let started = Instant::now();
    let lumitexels = synthetic_lumitexels(
        &object,
        &atlas,
        args.count,
        args.samples,
        args.noise,
        args.seed,
    );
    let generation = started.elapsed().as_secs_f64();
    let options = ReconstructOptions {
        atlas_size: atlas.size,
        materials: args.materials,
        seed: args.seed,
        ..ReconstructOptions::default()
    };
    let bar = Bar::new();
    let (_, lumitexels, figures) = fit_model(atlas, lumitexels, &options, &bar);
    bar.0.finish_and_clear();
    let mut timings_s: BTreeMap<String, f64> = figures
        .timings_s
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
    timings_s.insert("generation".into(), generation);
    let fitting: f64 = ["clustering", "projection", "normals"]
        .iter()
        .filter_map(|k| figures.timings_s.get(k))
        .sum();
    timings_s.insert("clustering_projection_normals".into(), fitting);
    let output = Output {
        lumitexels: lumitexels.len(),
        samples: lumitexels.sample_count(),
        atlas_size: options.atlas_size,
        clusters: figures.fits.len(),
        timings_s,
        peak_memory_gb: peak_rss().map(|b| b as f64 / 1e9),
        threads: rayon::current_num_threads(),
    };
    let json = serde_json::to_string_pretty(&output)?;
    if let Some(out) = &args.out {
        std::fs::write(out, &json).with_context(|| format!("--out {}", out.display()))?;
    }
    println!("{json}");
    Ok(())
}
