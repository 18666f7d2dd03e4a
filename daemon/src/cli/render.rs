//! `lumitexel render MODEL_DIR`: relight a reconstructed model through a camera under a point
//! light; writes a linear EXR and a PNG preview beside it.

use std::path::PathBuf;

use anyhow::Context;
use lumitexel_core::atlas::{AtlasOptions, build};
use lumitexel_core::camera::Camera;
use lumitexel_core::geometry::RayCaster;
use lumitexel_core::material::{read_model, relight};
use nalgebra::Point3;

use lumitexel_core::camera_file::{IntrinsicsFile, PoseFile};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A model folder written by `reconstruct` or `bench reconstruct` (`DIR/model`)
    pub model: PathBuf,
    /// Intrinsics file (JSON, pixels; see the README)
    #[arg(long)]
    pub intrinsics: PathBuf,
    /// Pose file (JSON: object-to-camera rotation and translation in metres, OpenCV's convention)
    #[arg(long)]
    pub pose: PathBuf,
    /// Point light position in object coordinates, metres: X,Y,Z
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        required = true
    )]
    pub light: Vec<f64>,
    /// Radiant intensity of the light, W/sr
    #[arg(long, default_value_t = 8.0)]
    pub intensity: f64,
    /// No shadows
    #[arg(long)]
    pub no_shadows: bool,
    /// Output EXR (a PNG preview is written beside it)
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let stored = read_model(&args.model).with_context(|| format!("{}", args.model.display()))?;
    let intrinsics = IntrinsicsFile::read(&args.intrinsics)?;
    let pose = PoseFile::read(&args.pose)?;
    let [x, y, z] = args.light[..] else {
        anyhow::bail!("--light takes three numbers X,Y,Z in metres");
    };
    let atlas = build(
        &stored.mesh,
        stored.model.atlas_size,
        &AtlasOptions::default(),
    )
    .context("the model's atlas")?;
    anyhow::ensure!(
        atlas.texels.len() == stored.model.texel_count(),
        "{}: the model has {} texels but its mesh lays out {}",
        args.model.display(),
        stored.model.texel_count(),
        atlas.texels.len()
    );
    let caster = RayCaster::new(&atlas.mesh);
    let camera = Camera {
        intrinsics,
        world_to_camera: pose,
    };
    let image = relight(
        &atlas,
        &stored.model,
        &caster,
        &camera,
        Point3::new(x, y, z),
        [args.intensity; 3],
        !args.no_shadows,
    );
    image
        .write_exr(&args.out)
        .with_context(|| format!("--out {}", args.out.display()))?;
    let preview = args.out.with_extension("png");
    image
        .write_preview_png(&preview, image.auto_exposure_scale(0.99))
        .with_context(|| format!("{}", preview.display()))?;
    println!("wrote {} and {}", args.out.display(), preview.display());
    Ok(())
}
