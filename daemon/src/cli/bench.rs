//! `lumitexel bench registration`: simulated views of `figurine` at random known poses,
//! registered from the automatic start and from a commanded pose 5° off, random lamps located
//! with the sphere bar, and a checkerboard lens calibration; prints JSON.

use std::path::PathBuf;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use lumitexel_core::camera::{Camera, Intrinsics};
use lumitexel_core::lens::simulated::calibrate_rendered_boards;
use lumitexel_core::light::simulated::calibrate_random_lamps;
use lumitexel_core::objects;
use lumitexel_core::registration::simulated::{PoseErrors, ViewRange, silhouette_photo};
use lumitexel_core::registration::{
    Registration, RegistrationOptions, Silhouette, SilhouetteMesh, Start, register,
};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use serde::Serialize;

use lumitexel_protocol::RegistrationStart;

use lumitexel_daemon::camera_files::start_of;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub bench: Bench,
}

#[derive(Debug, clap::Subcommand)]
pub enum Bench {
    /// Register simulated views of figurine at random known poses
    Registration(RegistrationArgs),
    /// Reconstruct the material model of a built-in object from simulated views
    Reconstruct(crate::cli::bench_reconstruct::Args),
    /// Cluster, project and fit normals to a million synthetic lumitexels, timed
    Lumitexels(crate::cli::bench_lumitexels::Args),
    /// Compare the view planners on a built-in object with known materials
    Plan(crate::cli::bench_plan::Args),
}

#[derive(Debug, clap::Args)]
pub struct RegistrationArgs {
    /// Number of random poses
    #[arg(long, default_value_t = 20)]
    pub poses: usize,
    /// Seed of poses, lamp positions and noise
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of random lamp positions located with the sphere bar
    #[arg(long, default_value_t = 10)]
    pub lamps: usize,
    /// Search the field of view too (seed section 5.5.3), from intrinsics off by --fov-error
    #[arg(long)]
    pub fit_fov: bool,
    /// With --fit-fov, first the seed's line search over the field of view (section 5.5.3)
    #[arg(long, requires = "fit_fov")]
    pub fov_line_search: bool,
    /// Relative error of the field of view the registration starts from, either sign at random
    #[arg(long, default_value_t = 0.0, value_name = "REL")]
    pub fov_error: f64,
    /// Also write the JSON here
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

/// Angle of the commanded start's error, as the "within 5°".
const COMMANDED_ERROR_DEG: f64 = 5.0;
/// Relative distance error of the commanded start.
const COMMANDED_DISTANCE_ERROR: f64 = 0.02;

#[derive(Debug, Serialize)]
struct PoseReport {
    rotation_error_deg: f64,
    translation_error_rel: f64,
    fov_error_rel: f64,
    seconds: f64,
    start: RegistrationStart,
    residual_px: f64,
    confidence: f64,
}

#[derive(Debug, Serialize)]
struct LightReport {
    position_error_rel: f64,
    lamp_distance_m: f64,
    confidence: f64,
    seconds: f64,
}

#[derive(Debug, Serialize)]
struct LensReport {
    reprojection_px: f64,
    views: usize,
    k1_error_rel: f64,
    k2_error_rel: f64,
    distortion_field_error_rel: f64,
}

#[derive(Debug, Serialize)]
struct RegistrationReport {
    image: [u32; 2],
    poses: Vec<PoseReport>,
    light: Vec<LightReport>,
    lens: LensReport,
    summary: Summary,
}

/// Counts against the bars: rotation ≤ 0.1°, translation ≤ 0.1 %, fov ≤ 0.2 %.
#[derive(Debug, Serialize)]
struct Summary {
    auto_within_bars: usize,
    commanded_within_bars: usize,
    poses: usize,
    auto_median_seconds: f64,
    commanded_median_seconds: f64,
    /// Lamps within 0.5 % of their distance.
    light_within_bar: usize,
    lamps: usize,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.bench {
        Bench::Registration(args) => {
            let report = registration(&args)?;
            let json = serde_json::to_string_pretty(&report)?;
            if let Some(out) = &args.out {
                std::fs::write(out, &json).with_context(|| format!("--out {}", out.display()))?;
            }
            println!("{json}");
            Ok(())
        }
        Bench::Reconstruct(args) => crate::cli::bench_reconstruct::run(args),
        Bench::Lumitexels(args) => crate::cli::bench_lumitexels::run(args),
        Bench::Plan(args) => crate::cli::bench_plan::run(args),
    }
}

fn registration(args: &RegistrationArgs) -> anyhow::Result<RegistrationReport> {
    let object = objects::builtin("figurine").context("the figurine is built in")?;
    let mesh = SilhouetteMesh::new(&object.mesh);
    let range = ViewRange::standard();
    let mut rng = Pcg64::seed_from_u64(args.seed);
    let bar = ProgressBar::new(args.poses as u64).with_style(
        ProgressStyle::with_template("{msg} {bar:30} {pos}/{len} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message("registering");
    let mut auto = Vec::new();
    let mut commanded = Vec::new();
    for index in 0..args.poses {
        let truth = range.random_camera(&mesh.centre_of_gravity, mesh.radius, &mut rng);
        let lamp = random_lamp(&truth, &mut rng);
        let photo = silhouette_photo(&object, &truth, &lamp, 0.01, &mut rng);
        let silhouette = Silhouette::segment(&photo).with_context(|| format!("pose {index}"))?;
        let options = RegistrationOptions {
            seed: args.seed.wrapping_add(index as u64),
            fit_fov: args.fit_fov,
            fov_line_search: args.fov_line_search,
            ..RegistrationOptions::default()
        };
        let intrinsics = off_by(&truth.intrinsics, args.fov_error, args.seed, index);
        let mut start = perturbed(&truth, &mesh.centre_of_gravity, &mut rng);
        start.intrinsics = intrinsics;
        for (start, out) in [
            (Start::Automatic, &mut auto),
            (Start::Commanded(start), &mut commanded),
        ] {
            let result = register(&mesh, &silhouette, &intrinsics, &start, &options)?;
            out.push(report(&result, &truth));
        }
        bar.inc(1);
    }
    let within = |reports: &[PoseReport]| {
        reports
            .iter()
            .filter(|r| {
                r.rotation_error_deg <= 0.1
                    && r.translation_error_rel <= 1e-3
                    && r.fov_error_rel <= 2e-3
            })
            .count()
    };
    bar.set_message("lamps");
    let light: Vec<LightReport> = calibrate_random_lamps(args.lamps, args.seed)
        .context("sphere-bar light calibration")?
        .into_iter()
        .map(|r| LightReport {
            position_error_rel: r.position_error_rel,
            lamp_distance_m: r.lamp_distance_m,
            confidence: r.confidence,
            seconds: r.seconds,
        })
        .collect();
    bar.set_message("lens");
    let lens = calibrate_rendered_boards(args.seed).context("checkerboard lens calibration")?;
    let lens = LensReport {
        reprojection_px: lens.reprojection_px,
        views: lens.views,
        k1_error_rel: lens.k1_relative_error,
        k2_error_rel: lens.k2_relative_error,
        distortion_field_error_rel: lens.distortion_field_relative_error,
    };
    let summary = Summary {
        auto_within_bars: within(&auto),
        commanded_within_bars: within(&commanded),
        poses: args.poses,
        auto_median_seconds: median(auto.iter().map(|r| r.seconds).collect()),
        commanded_median_seconds: median(commanded.iter().map(|r| r.seconds).collect()),
        light_within_bar: light
            .iter()
            .filter(|l| l.position_error_rel <= 5e-3)
            .count(),
        lamps: light.len(),
    };
    bar.finish_and_clear();
    auto.extend(commanded);
    Ok(RegistrationReport {
        image: [range.width, range.height],
        poses: auto,
        light,
        lens,
        summary,
    })
}

fn report(result: &Registration, truth: &Camera) -> PoseReport {
    let errors = PoseErrors::between(&result.camera, truth);
    PoseReport {
        rotation_error_deg: errors.rotation_deg,
        translation_error_rel: errors.translation_rel,
        fov_error_rel: errors.fov_rel,
        seconds: result.seconds,
        start: start_of(result.start),
        residual_px: result.residual_px,
        confidence: result.confidence,
    }
}

/// A lamp 1–2 m from the object, above the turntable, somewhere on the camera's side.
fn random_lamp(camera: &Camera, rng: &mut Pcg64) -> Point3<f64> {
    let towards_camera = (camera.position() - Point3::origin()).normalize();
    let sideways = Vector3::new(
        rng.random_range(-0.7..0.7),
        rng.random_range(-0.7..0.7),
        rng.random_range(0.2..0.9),
    );
    Point3::from((towards_camera + sideways).normalize() * rng.random_range(1.0..2.0))
}

/// The true camera turned by `COMMANDED_ERROR_DEG` about a random axis through the object's
/// centre and moved by `COMMANDED_DISTANCE_ERROR` of its distance: what a rig commands.
fn perturbed(truth: &Camera, centre: &Point3<f64>, rng: &mut Pcg64) -> Camera {
    let axis = Unit::new_normalize(Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    ));
    let turn = UnitQuaternion::from_axis_angle(&axis, COMMANDED_ERROR_DEG.to_radians());
    let centre_in_camera = truth.world_to_camera * centre;
    let moved = centre_in_camera.coords * (1.0 + COMMANDED_DISTANCE_ERROR);
    // x_cam = turn·R·(x − g) + moved.
    let rotation = turn * truth.world_to_camera.rotation;
    let translation = moved - rotation * centre.coords;
    Camera {
        intrinsics: truth.intrinsics,
        world_to_camera: Isometry3::from_parts(Translation3::from(translation), rotation),
    }
}

/// `intrinsics` with the field of view `error` off, its sign drawn from the pose's own stream so
/// that the poses stay those of a run without the error.
fn off_by(intrinsics: &Intrinsics, error: f64, seed: u64, index: usize) -> Intrinsics {
    if error == 0.0 {
        return *intrinsics;
    }
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x5eed_f0f0 ^ index as u64);
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    intrinsics.with_fov_x(intrinsics.fov_x() * (1.0 + sign * error))
}

fn median(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}
