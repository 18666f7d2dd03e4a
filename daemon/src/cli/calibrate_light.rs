//! `lumitexel calibrate-light`: the lamp's position from two images of the mirror-sphere bar,
//! one lit by the ring flash on the camera and one by the lamp (seed section 6.3); prints JSON.

use std::path::{Path, PathBuf};

use anyhow::Context;
use lumitexel_core::camera_file::IntrinsicsFile;
use lumitexel_core::light::{BarSpec, CalibrationOptions, PixelRect, calibrate};
use lumitexel_core::linear_image::LinearImage;
use nalgebra::Point3;
use serde::Serialize;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Image of the bar lit by the ring flash on the camera (.exr, or .png: 16-bit linear, 8-bit sRGB)
    #[arg(long, value_name = "FILE")]
    pub flash: PathBuf,
    /// Image of the bar lit by the lamp, same camera and pose
    #[arg(long, value_name = "FILE")]
    pub lamp: PathBuf,
    /// Camera intrinsics, JSON: {"width","height","fx","fy","cx","cy","distortion":{"k1","k2","p1","p2","k3"}}
    #[arg(long, value_name = "FILE")]
    pub intrinsics: PathBuf,
    /// Distance between neighbouring sphere centres, metres (default: the built-in rig's bar)
    #[arg(long, value_name = "M", default_value_t = 0.022)]
    pub spacing: f64,
    /// Radius of the spheres, metres (default: the built-in rig's bar)
    #[arg(long, value_name = "M", default_value_t = 0.01)]
    pub radius: f64,
    /// Pixels of the flash image the bar is in, x0,y0,x1,y1 (ends excluded); default all
    #[arg(long, value_name = "X0,Y0,X1,Y1", value_parser = parse_region)]
    pub region: Option<PixelRect>,
    /// Where the ring flash is in camera coordinates, metres; default the centre of projection
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_point, allow_hyphen_values = true)]
    pub flash_position: Option<Point3<f64>>,
}

/// What the command prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The lamp in camera coordinates (x right, y down, z forward), metres.
    pub position_camera: [f64; 3],
    /// The six sphere centres in camera coordinates, metres, in the bar's order.
    pub sphere_centres: Vec<[f64; 3]>,
    /// RMS distance of the reflected rays from the lamp, metres.
    pub residual: f64,
    /// 0..1; low when the highlights do not agree with one bar and one lamp.
    pub confidence: f64,
    pub reprojection_rms_px: Reprojection,
    pub flash_highlights: Vec<[f64; 2]>,
    /// Per sphere; null where the sphere showed no single highlight (`lamp_missing` says why).
    pub lamp_highlights: Vec<Option<[f64; 2]>>,
    pub lamp_missing: Vec<String>,
}

/// RMS distance of predicted from measured highlights, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reprojection {
    pub flash: f64,
    pub lamp: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let report = calibrate_files(&args)?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

/// Read the three files and calibrate.
pub fn calibrate_files(args: &Args) -> anyhow::Result<Report> {
    let intrinsics = IntrinsicsFile::read(&args.intrinsics)?;
    let read = |path: &Path| {
        LinearImage::read(path).with_context(|| format!("reading {}", path.display()))
    };
    let (flash, lamp) = (read(&args.flash)?, read(&args.lamp)?);
    let bar = BarSpec {
        spacing: args.spacing,
        radius: args.radius,
    };
    let options = CalibrationOptions {
        region: args.region,
        flash_position: args.flash_position.unwrap_or_else(Point3::origin),
        world_to_camera: None,
    };
    let fit = calibrate(&flash, &lamp, &intrinsics, &bar, &options)?;
    let pixels =
        |h: &[lumitexel_core::light::Highlight]| h.iter().map(|h| [h.pixel.x, h.pixel.y]).collect();
    Ok(Report {
        position_camera: fit.lamp.position_camera.coords.into(),
        sphere_centres: fit.bar.centres().iter().map(|c| c.coords.into()).collect(),
        residual: fit.lamp.residual_m,
        confidence: fit.lamp.confidence,
        reprojection_rms_px: Reprojection {
            flash: fit.bar.reprojection_rms_px,
            lamp: fit.lamp.reprojection_rms_px,
        },
        flash_highlights: pixels(&fit.flash_highlights),
        lamp_highlights: fit
            .lamp_highlights
            .iter()
            .map(|h| h.map(|h| [h.pixel.x, h.pixel.y]))
            .collect(),
        lamp_missing: fit.lamp_missing.iter().map(|e| e.to_string()).collect(),
    })
}

fn parse_region(text: &str) -> Result<PixelRect, String> {
    let v: Vec<u32> = text
        .split(',')
        .map(|s| s.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{text}`: {e}; expected x0,y0,x1,y1 in pixels"))?;
    match v[..] {
        [x0, y0, x1, y1] if x0 < x1 && y0 < y1 => Ok(PixelRect { x0, y0, x1, y1 }),
        _ => Err(format!(
            "`{text}`: expected x0,y0,x1,y1 with x0 < x1 and y0 < y1"
        )),
    }
}

fn parse_point(text: &str) -> Result<Point3<f64>, String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{text}`: {e}; expected x,y,z in metres"))?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Point3::new(x, y, z)),
        _ => Err(format!("`{text}`: expected three finite numbers x,y,z")),
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;
    use lumitexel_core::light::simulated::render_random_view;

    use super::*;
    use crate::cli::{Cli, Command};

    fn parse(args: &[&str]) -> Args {
        match Cli::try_parse_from([&["lumitexel", "calibrate-light"], args].concat()) {
            Ok(Cli {
                command: Command::CalibrateLight(args),
            }) => args,
            other => panic!("{other:?}"),
        }
    }

    /// A rendered view written as an EXR flash image, a 16-bit PNG lamp image and an intrinsics
    /// file: the printed lamp and centres are the rendered ones.
    #[test]
    fn rendered_files_give_the_lamp_and_the_centres() {
        let view = render_random_view(21);
        let dir = tempfile::tempdir().unwrap();
        let path = |name: &str| dir.path().join(name).display().to_string();
        view.flash.write_exr(Path::new(&path("flash.exr"))).unwrap();
        let peak = view
            .lit
            .pixels
            .iter()
            .flatten()
            .fold(0.0f32, |m, v| m.max(*v));
        let deep: Vec<u16> = view
            .lit
            .pixels
            .iter()
            .flatten()
            .map(|v| (v / peak * 65535.0).round().clamp(0.0, 65535.0) as u16)
            .collect();
        image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(view.lit.width, view.lit.height, deep)
            .unwrap()
            .save(path("lamp.png"))
            .unwrap();
        let i = view.scene.camera.intrinsics;
        let json = format!(
            r#"{{"width": {}, "height": {}, "fx": {}, "fy": {}, "cx": {}, "cy": {},
                "distortion": {{"k1": {}, "k2": 0, "p1": 0, "p2": 0, "k3": 0}}}}"#,
            i.width, i.height, i.fx, i.fy, i.cx, i.cy, i.distortion.k1
        );
        std::fs::write(path("intrinsics.json"), json).unwrap();
        let (spacing, radius) = (
            view.scene.bar.spacing.to_string(),
            view.scene.bar.radius.to_string(),
        );
        let args = parse(&[
            "--flash",
            &path("flash.exr"),
            "--lamp",
            &path("lamp.png"),
            "--intrinsics",
            &path("intrinsics.json"),
            "--spacing",
            &spacing,
            "--radius",
            &radius,
        ]);
        let report = calibrate_files(&args).unwrap();
        let to_camera = view.scene.camera.world_to_camera;
        let lamp = to_camera * view.lamp;
        let error = (Point3::from(report.position_camera) - lamp).norm();
        assert!(
            error < 0.005 * (view.lamp - view.scene.centre()).norm(),
            "{error} m: {report:?}"
        );
        for (got, want) in report.sphere_centres.iter().zip(view.scene.centres()) {
            assert!(
                (Point3::from(*got) - to_camera * want).norm() < 1e-4,
                "{got:?}"
            );
        }
        assert!(
            report.confidence > 0.9 && report.residual < 1e-3,
            "{report:?}"
        );
        let printed = serde_json::to_value(&report).unwrap();
        for key in [
            "position_camera",
            "sphere_centres",
            "residual",
            "confidence",
        ] {
            assert!(printed.get(key).is_some(), "{key} missing from {printed}");
        }
    }

    #[test]
    fn bad_inputs_name_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let intrinsics = dir.path().join("intrinsics.json");
        std::fs::write(
            &intrinsics,
            r#"{"width": 10, "height": 10, "fx": "wide", "fy": 1, "cx": 5, "cy": 5}"#,
        )
        .unwrap();
        let at = intrinsics.display().to_string();
        let args = parse(&["--flash", "f.exr", "--lamp", "l.exr", "--intrinsics", &at]);
        let err = format!("{:#}", calibrate_files(&args).unwrap_err());
        assert!(err.contains("fx"), "{err}");
        std::fs::write(
            &intrinsics,
            r#"{"width": 10, "height": 10, "fx": 0, "fy": 1, "cx": 5, "cy": 5}"#,
        )
        .unwrap();
        let err = format!("{:#}", calibrate_files(&args).unwrap_err());
        assert!(err.contains("fx must be a positive focal length"), "{err}");
        std::fs::write(
            &intrinsics,
            r#"{"width": 10, "height": 10, "fx": 9, "fy": 9, "cx": 5, "cy": 5}"#,
        )
        .unwrap();
        let err = format!("{:#}", calibrate_files(&args).unwrap_err());
        assert!(err.contains("f.exr"), "{err}");
        let parsed = parse(&[
            "--flash",
            "f",
            "--lamp",
            "l",
            "--intrinsics",
            "i",
            "--region",
            "10,20,300,200",
            "--flash-position",
            "0,-0.05,0.1",
        ]);
        assert_eq!(
            parsed.region,
            Some(PixelRect {
                x0: 10,
                y0: 20,
                x1: 300,
                y1: 200
            })
        );
        assert_eq!(parsed.flash_position, Some(Point3::new(0.0, -0.05, 0.1)));
        assert_eq!((parsed.spacing, parsed.radius), (0.022, 0.01));
        for bad in [
            ["--region", "10,20,5,200"],
            ["--region", "1,2,3"],
            ["--flash-position", "0,x,1"],
        ] {
            let all = [
                &[
                    "lumitexel",
                    "calibrate-light",
                    "--flash",
                    "f",
                    "--lamp",
                    "l",
                    "--intrinsics",
                    "i",
                ],
                &bad[..],
            ]
            .concat();
            assert!(Cli::try_parse_from(all).is_err(), "{bad:?}");
        }
    }
}
