//! `lumitexel register`: find the camera of one photo from its silhouette and the mesh; prints
//! the pose as JSON in OpenCV's convention with its residual and confidence.

use std::path::PathBuf;

use anyhow::Context;
use lumitexel_core::camera::{Camera, Intrinsics};
use lumitexel_core::camera_file::{IntrinsicsFile, PoseFile};
use lumitexel_core::geometry::Mesh;
use lumitexel_core::linear_image::LinearImage;
use lumitexel_core::registration::{
    Registration, RegistrationOptions, Silhouette, SilhouetteMesh, Start, register,
};
use lumitexel_daemon::camera_files::registration_result;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The object's mesh (.obj or .ply, metres)
    #[arg(long, value_name = "FILE")]
    pub mesh: PathBuf,
    /// Photo of the object in front of a dark background (.exr or .png)
    #[arg(long, value_name = "FILE")]
    pub image: PathBuf,
    /// A ready silhouette mask instead of segmenting the photo (bright = object)
    #[arg(long, value_name = "FILE")]
    pub silhouette: Option<PathBuf>,
    /// Pixels to leave out of the comparison (bright = ignore): the support, clamps
    #[arg(long, value_name = "FILE")]
    pub ignore: Option<PathBuf>,
    /// Intrinsics JSON (from `lumitexel calibrate-lens`); else a centred pinhole of --fov-deg
    #[arg(long, value_name = "FILE")]
    pub intrinsics: Option<PathBuf>,
    /// Horizontal field of view when no intrinsics file is given, degrees
    #[arg(long, default_value_t = 30.0)]
    pub fov_deg: f64,
    /// Search the field of view as well (weakly constrained by silhouettes)
    #[arg(long)]
    pub fit_fov: bool,
    /// With --fit-fov, first the seed's line search over the field of view (section 5.5.3)
    #[arg(long, requires = "fit_fov")]
    pub fov_line_search: bool,
    /// Start from this pose (JSON with R and t) instead of the automatic search
    #[arg(long, value_name = "POSE.json")]
    pub start: Option<PathBuf>,
    /// Seed of the search's random steps
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let result = register_files(&args)?;
    for warning in &result.warnings {
        tracing::warn!("{warning}");
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&registration_result(&result))?
    );
    Ok(())
}

/// Read the inputs named by `args` and register.
pub fn register_files(args: &Args) -> anyhow::Result<Registration> {
    let mesh = Mesh::load(&args.mesh).with_context(|| format!("--mesh {}", args.mesh.display()))?;
    let photo = LinearImage::read(&args.image).with_context(|| "--image")?;
    let silhouette = match &args.silhouette {
        Some(path) => Silhouette::from_mask(&LinearImage::read(path).context("--silhouette")?),
        None => Silhouette::segment(&photo),
    }
    .context("--image: no usable silhouette")?;
    let silhouette = match &args.ignore {
        Some(path) => silhouette
            .with_ignore_mask(&LinearImage::read(path).context("--ignore")?)
            .context("--ignore")?,
        None => silhouette,
    };
    let intrinsics = match &args.intrinsics {
        Some(path) => IntrinsicsFile::read(path).context("--intrinsics")?,
        None => {
            anyhow::ensure!(
                args.fov_deg > 1.0 && args.fov_deg < 170.0,
                "--fov-deg {} is outside 1..170",
                args.fov_deg
            );
            Intrinsics::from_fov(photo.width, photo.height, args.fov_deg.to_radians())
        }
    };
    let start = match &args.start {
        Some(path) => Start::Commanded(Camera {
            intrinsics,
            world_to_camera: PoseFile::read(path).context("--start")?,
        }),
        None => Start::Automatic,
    };
    let options = RegistrationOptions {
        fit_fov: args.fit_fov,
        fov_line_search: args.fov_line_search,
        seed: args.seed,
        ..RegistrationOptions::default()
    };
    let silhouette_mesh = SilhouetteMesh::new(&mesh);
    Ok(register(
        &silhouette_mesh,
        &silhouette,
        &intrinsics,
        &start,
        &options,
    )?)
}
