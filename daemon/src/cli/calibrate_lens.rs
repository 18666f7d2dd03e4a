//! `lumitexel calibrate-lens`: the lens's intrinsics from checkerboard images (seed section 4.5),
//! or an OpenCV calibration file converted; prints the intrinsics file (`--intrinsics FILE` of
//! other commands), with the reprojection error and the views used when calibrating.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use lumitexel_core::lens::detect::detect_corners;
use lumitexel_core::lens::opencv_file::parse_opencv_calibration;
use lumitexel_core::lens::refine::RefineConfig;
use lumitexel_core::lens::{Board, calibrate};
use lumitexel_core::linear_image::LinearImage;
use serde::Serialize;

use lumitexel_core::camera_file::IntrinsicsFile;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Squares across and down the board, e.g. 10x7
    #[arg(long, value_name = "COLSxROWS", value_parser = parse_board, required_unless_present = "import")]
    pub board: Option<(u32, u32)>,
    /// Side of one square, metres
    #[arg(long, value_name = "METRES", required_unless_present = "import")]
    pub square: Option<f64>,
    /// Also estimate the sixth-order radial term k3 (for wide-angle lenses)
    #[arg(long)]
    pub estimate_k3: bool,
    /// Convert an OpenCV calibration file (FileStorage YAML or JSON) instead of calibrating
    #[arg(long, value_name = "FILE", conflicts_with_all = ["board", "square", "estimate_k3", "images"])]
    pub import: Option<PathBuf>,
    /// Images of the board (PNG 8- or 16-bit, or EXR), at least three, all the same size
    #[arg(value_name = "IMAGE", required_unless_present = "import")]
    pub images: Vec<PathBuf>,
}

/// What `calibrate-lens` prints after calibrating.
#[derive(Debug, Serialize)]
pub struct Report {
    #[serde(flatten)]
    pub intrinsics: IntrinsicsFile,
    /// RMS distance between the detected corners and the calibrated model's, pixels.
    pub reprojection_px: f64,
    /// Images whose board was found and used.
    pub views: usize,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let json = match &args.import {
        Some(path) => serde_json::to_string_pretty(&import(path)?)?,
        None => serde_json::to_string_pretty(&calibrate_images(&args)?)?,
    };
    println!("{json}");
    Ok(())
}

/// "10x7" as (10, 7).
fn parse_board(text: &str) -> Result<(u32, u32), String> {
    let (columns, rows) = text
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("expected COLSxROWS such as 10x7, got `{text}`"))?;
    let number = |s: &str| {
        s.trim()
            .parse::<u32>()
            .map_err(|e| format!("`{s}` in `{text}`: {e}"))
    };
    Ok((number(columns)?, number(rows)?))
}

/// An OpenCV calibration file as our intrinsics.
fn import(path: &Path) -> anyhow::Result<IntrinsicsFile> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let intrinsics =
        parse_opencv_calibration(&text).with_context(|| format!("reading {}", path.display()))?;
    Ok(IntrinsicsFile::from(&intrinsics))
}

/// Detect the board in every image (skipping, with a warning, those where it is not whole)
/// and calibrate from the rest.
fn calibrate_images(args: &Args) -> anyhow::Result<Report> {
    let (Some((columns, rows)), Some(square)) = (args.board, args.square) else {
        bail!("--board and --square are needed to calibrate");
    };
    let board = Board::new(columns, rows, square).context("--board/--square")?;
    let mut size = None;
    let mut views = Vec::new();
    for path in &args.images {
        let image = read_image(path)?;
        let this = (image.width, image.height);
        match size {
            None => size = Some(this),
            Some(first) if first != this => bail!(
                "{} is {}×{}, the first image is {}×{}: calibrate one camera setting at a time",
                path.display(),
                this.0,
                this.1,
                first.0,
                first.1
            ),
            Some(_) => {}
        }
        match detect_corners(&image, &board) {
            Ok(corners) => views.push(corners),
            Err(error) => tracing::warn!(image = %path.display(), "skipped: {error}"),
        }
    }
    let (width, height) = size.context("no images given")?;
    let config = RefineConfig {
        estimate_k3: args.estimate_k3,
    };
    let calibration = calibrate(&board, &views, width, height, &config).with_context(|| {
        format!(
            "calibrating from {} of {} images",
            views.len(),
            args.images.len()
        )
    })?;
    Ok(Report {
        intrinsics: IntrinsicsFile::from(&calibration.intrinsics),
        reprojection_px: calibration.rms_px,
        views: views.len(),
    })
}

/// A linear image from EXR, or from PNG: 16-bit taken as linear, 8-bit decoded from sRGB.
fn read_image(path: &Path) -> anyhow::Result<LinearImage> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match extension.as_deref() {
        Some("exr") => Ok(LinearImage::read_exr(path)?),
        Some("png") => {
            let image =
                image::open(path).with_context(|| format!("cannot read {}", path.display()))?;
            let eight_bit = image.color().bytes_per_pixel() == image.color().channel_count();
            let rgb = image.to_rgb32f();
            let decode = |v: f32| if eight_bit { srgb_to_linear(v) } else { v };
            Ok(LinearImage {
                width: rgb.width(),
                height: rgb.height(),
                pixels: rgb.pixels().map(|p| p.0.map(decode)).collect(),
            })
        }
        _ => bail!("{}: expected a .png or .exr image", path.display()),
    }
}

/// sRGB code value (0..1) to linear (IEC 61966-2-1).
fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use lumitexel_core::camera::Intrinsics;
    use lumitexel_core::lens::simulated::{BoardShoot, render_views, standard_lens};

    use super::*;

    fn args(images: Vec<PathBuf>) -> Args {
        Args {
            board: Some((10, 7)),
            square: Some(0.025),
            estimate_k3: false,
            import: None,
            images,
        }
    }

    /// 16-bit linear PNG of `image` scaled so its brightest value is near full scale.
    fn write_png16(image: &LinearImage, path: &Path) {
        let peak = image
            .pixels
            .iter()
            .flat_map(|p| p.iter().copied())
            .fold(0.0f32, f32::max);
        let data: Vec<u16> = image
            .pixels
            .iter()
            .flat_map(|p| p.map(|v| (v / peak * 60000.0).clamp(0.0, 65535.0).round() as u16))
            .collect();
        image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(image.width, image.height, data)
            .unwrap()
            .save(path)
            .unwrap();
    }

    #[test]
    fn calibrates_rendered_boards_from_png_and_exr_files() {
        let truth = Intrinsics {
            width: 640,
            height: 422,
            fx: 704.0,
            fy: 702.0,
            cx: 322.1,
            cy: 209.7,
            ..standard_lens()
        };
        let shoot = BoardShoot {
            intrinsics: truth,
            board: Board::new(10, 7, 0.025).unwrap(),
            views: 12,
            samples_per_axis: 2,
            noise: 0.005,
            seed: 9,
            refine: RefineConfig { estimate_k3: false },
        };
        let dir = tempfile::tempdir().unwrap();
        let mut paths = Vec::new();
        for (view, image) in render_views(&shoot).iter().enumerate() {
            let path = if view % 2 == 0 {
                let path = dir.path().join(format!("view{view}.png"));
                write_png16(image, &path);
                path
            } else {
                let path = dir.path().join(format!("view{view}.exr"));
                image.write_exr(&path).unwrap();
                path
            };
            paths.push(path);
        }
        // A frame without the board is skipped, not fatal.
        let empty = dir.path().join("empty.exr");
        LinearImage::new(640, 422).write_exr(&empty).unwrap();
        paths.push(empty);
        let report = calibrate_images(&args(paths)).expect("calibrates");
        assert_eq!(report.views, 12);
        assert!(report.reprojection_px < 0.1, "{report:?}");
        let got = Intrinsics::from(report.intrinsics.clone());
        assert_eq!((got.width, got.height), (640, 422));
        for (name, a, b) in [
            ("fx", got.fx, truth.fx),
            ("fy", got.fy, truth.fy),
            ("cx", got.cx, truth.cx),
            ("cy", got.cy, truth.cy),
        ] {
            assert!((a - b).abs() < 1.0, "{name}: {a} vs {b}");
        }
        let (d, t) = (got.distortion, truth.distortion);
        assert!((d.k1 - t.k1).abs() < 0.02 * t.k1.abs(), "k1 {}", d.k1);
        let printed: serde_json::Value = serde_json::to_value(&report).unwrap();
        for key in [
            "width",
            "height",
            "fx",
            "fy",
            "cx",
            "cy",
            "reprojection_px",
            "views",
        ] {
            assert!(printed.get(key).is_some(), "{key} missing from {printed}");
        }
        for key in ["k1", "k2", "p1", "p2", "k3"] {
            assert!(
                printed["distortion"].get(key).is_some(),
                "{key} missing from {printed}"
            );
        }
        // What it prints reads back as an intrinsics file.
        let back: IntrinsicsFile = serde_json::from_value(printed).unwrap();
        assert_eq!(back, report.intrinsics);
    }

    #[test]
    fn too_few_boards_and_mixed_sizes_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.exr"), dir.path().join("b.exr"));
        LinearImage::new(64, 48).write_exr(&a).unwrap();
        LinearImage::new(48, 64).write_exr(&b).unwrap();
        let error = calibrate_images(&args(vec![a.clone(), a.clone(), a.clone()])).unwrap_err();
        assert!(format!("{error:#}").contains("0 usable views"), "{error:#}");
        let error = calibrate_images(&args(vec![a, b])).unwrap_err();
        assert!(format!("{error:#}").contains("b.exr is 48×64"), "{error:#}");
    }

    #[test]
    fn imports_an_opencv_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("camera.yaml");
        std::fs::write(
            &path,
            "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 800., 0., 319.5, 0., 801., 239.5, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.1, 0.02, 0.001, 0.002, 0.003 ]\n",
        )
        .unwrap();
        let got = serde_json::to_value(import(&path).unwrap()).unwrap();
        assert_eq!(
            got,
            serde_json::json!({
                "width": 640, "height": 480, "fx": 800.0, "fy": 801.0, "cx": 319.5, "cy": 239.5,
                "distortion": {"k1": -0.1, "k2": 0.02, "p1": 0.001, "p2": 0.002, "k3": 0.003}
            })
        );
        std::fs::write(&path, "%YAML:1.0\nimage_width: 640\n").unwrap();
        let error = import(&path).unwrap_err();
        assert!(
            format!("{error:#}").contains("missing key `image_height`"),
            "{error:#}"
        );
    }

    #[test]
    fn board_sizes_parse() {
        assert_eq!(parse_board("10x7"), Ok((10, 7)));
        assert_eq!(parse_board("9X6"), Ok((9, 6)));
        assert!(parse_board("10-7").unwrap_err().contains("COLSxROWS"));
        assert!(parse_board("10xa").is_err());
    }
}
