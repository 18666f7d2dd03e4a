//! Calibration against the renderer as ground truth: checkerboard views rendered through a
//! known distorting lens, with sensor noise, calibrated and compared with the truth.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::camera::{Camera, Distortion, Intrinsics};
use crate::lens::detect::detect_corners;
use crate::lens::refine::RefineConfig;
use crate::lens::{Board, Calibration, LensError, calibrate};
use crate::linear_image::LinearImage;
use crate::render::props::Prop;
use crate::render::renderer::{RenderOptions, render};
use crate::render::scene::{Background, PointLight, Scene};

/// Albedo of the dark and light squares and of the white margin around them.
const DARK: f64 = 0.05;
const LIGHT: f64 = 0.8;
/// The margin sits this far behind the board so the two never tie.
const MARGIN_OFFSET: f64 = 5e-4;
/// The lamp beside the camera, camera coordinates (metres).
const LAMP: [f64; 3] = [0.15, -0.2, 0.0];
/// Pixels the board's outer squares keep from the image edge.
const FRAME_MARGIN_PX: f64 = 6.0;
/// Quantile of the lit pixels taken as the light level for the noise.
const LIGHT_QUANTILE: f64 = 0.9;
/// Pixels traced beyond the margin's outline.
const CROP_PAD_PX: f64 = 3.0;

/// A simulated calibration shoot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardShoot {
    /// The true lens.
    pub intrinsics: Intrinsics,
    pub board: Board,
    /// How many of the standard board placements to render (at most `PLACEMENTS.len()`).
    pub views: usize,
    pub samples_per_axis: u32,
    /// Gaussian noise per channel, standard deviation as a fraction of the light squares' level.
    pub noise: f64,
    pub seed: u64,
    pub refine: RefineConfig,
}

/// How well a simulated shoot recovered the lens.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedLensReport {
    pub views: usize,
    /// RMS reprojection error of the calibration, pixels.
    pub reprojection_px: f64,
    /// |k − k_true| / |k_true| for k1 and k2.
    pub k1_relative_error: f64,
    pub k2_relative_error: f64,
    /// Largest error of the displacement distortion causes across the image, over the largest
    /// true displacement.
    pub distortion_field_relative_error: f64,
    /// Largest error of the tangential (p1, p2) part of the displacement, over the largest
    /// true displacement.
    pub tangential_field_relative_error: f64,
    /// Estimated minus true, pixels.
    pub fx_error_px: f64,
    pub fy_error_px: f64,
    pub cx_error_px: f64,
    pub cy_error_px: f64,
    pub truth: Intrinsics,
    pub calibration: Calibration,
}

/// A board placement: tilts about the camera's x and y axes and roll (radians), the board
/// centre's offset from the image centre as a fraction of the half-size, and the fraction of
/// the image width the board spans.
struct Placement {
    tilt_x: f64,
    tilt_y: f64,
    roll: f64,
    offset: (f64, f64),
    fill: f64,
}

const fn placement(degrees: [f64; 3], offset: (f64, f64), fill: f64) -> Placement {
    Placement {
        tilt_x: degrees[0] * PI / 180.0,
        tilt_y: degrees[1] * PI / 180.0,
        roll: degrees[2] * PI / 180.0,
        offset,
        fill,
    }
}

/// Fronto-parallel, tilted both ways about both axes, pushed into the corners; every one rolled
/// so no edge runs along the pixel grid, where the renderer's fixed sub-pixel samples would
/// quantise its position.
const PLACEMENTS: [Placement; 12] = [
    placement([0.0, 0.0, 22.0], (0.0, 0.0), 0.85),
    placement([35.0, 0.0, 20.0], (0.0, 0.0), 0.85),
    placement([-35.0, 0.0, -22.0], (0.0, 0.0), 0.85),
    placement([0.0, 35.0, 24.0], (0.0, 0.0), 0.8),
    placement([0.0, -35.0, -20.0], (0.0, 0.0), 0.8),
    placement([15.0, 15.0, 25.0], (-0.55, -0.55), 0.5),
    placement([-15.0, 15.0, -22.0], (-0.55, 0.55), 0.5),
    placement([15.0, -15.0, -24.0], (0.55, -0.55), 0.5),
    placement([-15.0, -15.0, 21.0], (0.55, 0.55), 0.5),
    placement([10.0, 25.0, -23.0], (-0.6, 0.0), 0.5),
    placement([-10.0, -25.0, 22.0], (0.6, 0.0), 0.5),
    placement([25.0, 10.0, 35.0], (0.0, -0.6), 0.5),
];

/// The lens the acceptance figures are measured on: 1000×660, k1 −0.12, k2 0.05,
/// p1 0.001, p2 −0.0015, principal point off-centre.
pub fn standard_lens() -> Intrinsics {
    Intrinsics {
        width: 1000,
        height: 660,
        fx: 1100.0,
        fy: 1097.0,
        cx: 503.2,
        cy: 327.6,
        distortion: Distortion {
            k1: -0.12,
            k2: 0.05,
            p1: 0.001,
            p2: -0.0015,
            k3: 0.0,
        },
    }
}

/// The standard shoot: 12 views of a 12×9 board of 20 mm squares through `standard_lens`,
/// 3×3 samples per pixel, noise 0.5 % of the light level; k3 held at zero, since with k3 free
/// k2 and k3 trade against each other while the displacement field stays the same.
pub fn standard_shoot(seed: u64) -> BoardShoot {
    BoardShoot {
        intrinsics: standard_lens(),
        board: Board {
            columns: 12,
            rows: 9,
            square: 0.02,
        },
        views: PLACEMENTS.len(),
        samples_per_axis: 3,
        noise: 0.005,
        seed,
        refine: RefineConfig { estimate_k3: false },
    }
}

/// Render, detect and calibrate the standard shoot, and compare with the truth.
pub fn calibrate_rendered_boards(seed: u64) -> Result<SimulatedLensReport, LensError> {
    calibrate_shoot(&standard_shoot(seed))
}

/// Render, detect and calibrate `shoot`, and compare with the truth.
pub fn calibrate_shoot(shoot: &BoardShoot) -> Result<SimulatedLensReport, LensError> {
    let k = shoot.intrinsics;
    let corners = render_views(shoot)
        .iter()
        .map(|image| detect_corners(image, &shoot.board))
        .collect::<Result<Vec<_>, _>>()?;
    let calibration = calibrate(&shoot.board, &corners, k.width, k.height, &shoot.refine)?;
    Ok(compare(&k, calibration))
}

/// How far `calibration` is from the true lens `truth`.
pub fn compare(truth: &Intrinsics, calibration: Calibration) -> SimulatedLensReport {
    let (k, got) = (truth, calibration.intrinsics);
    let relative = |a: f64, b: f64| (a - b).abs() / b.abs();
    let tangential = |i: &Intrinsics| Intrinsics {
        distortion: Distortion {
            k1: 0.0,
            k2: 0.0,
            k3: 0.0,
            ..i.distortion
        },
        ..*i
    };
    let largest = max_displacement(k);
    SimulatedLensReport {
        views: calibration.board_to_camera.len(),
        reprojection_px: calibration.rms_px,
        k1_relative_error: relative(got.distortion.k1, k.distortion.k1),
        k2_relative_error: relative(got.distortion.k2, k.distortion.k2),
        distortion_field_relative_error: max_displacement_difference(&got, k) / largest,
        tangential_field_relative_error: max_displacement_difference(
            &tangential(&got),
            &tangential(k),
        ) / largest,
        fx_error_px: got.fx - k.fx,
        fy_error_px: got.fy - k.fy,
        cx_error_px: got.cx - k.cx,
        cy_error_px: got.cy - k.cy,
        truth: *k,
        calibration,
    }
}

/// Each view of `shoot` rendered through its true lens, with its noise.
pub fn render_views(shoot: &BoardShoot) -> Vec<LinearImage> {
    board_poses(shoot)
        .iter()
        .enumerate()
        .map(|(view, pose)| render_view(shoot, pose, view as u64))
        .collect()
}

/// Where each view puts the board (board to camera), sized and moved to stay in the frame.
pub fn board_poses(shoot: &BoardShoot) -> Vec<Isometry3<f64>> {
    PLACEMENTS
        .iter()
        .take(shoot.views)
        .map(|placement| fit_in_frame(shoot, placement))
        .collect()
}

/// The board's outline (board coordinates, metres), `steps` points per side, from `inset`
/// beyond its squares (negative: inside).
fn outline(board: &Board, inset: f64, steps: u32) -> Vec<Point3<f64>> {
    let (w, h) = (
        f64::from(board.columns) * board.square,
        f64::from(board.rows) * board.square,
    );
    (0..steps)
        .flat_map(|s| {
            let f = f64::from(s) / f64::from(steps);
            [(f * w, 0.0), (w, f * h), (w - f * w, h), (0.0, h - f * h)]
        })
        .map(|(x, y)| {
            Point3::new(
                x - inset + 2.0 * inset * x / w,
                y - inset + 2.0 * inset * y / h,
                0.0,
            )
        })
        .collect()
}

/// The placement's pose, pulled back until the board's outer squares are all inside the image.
fn fit_in_frame(shoot: &BoardShoot, placement: &Placement) -> Isometry3<f64> {
    let k = shoot.intrinsics;
    let b = shoot.board;
    let centre_on_board = Vector3::new(
        0.5 * f64::from(b.columns) * b.square,
        0.5 * f64::from(b.rows) * b.square,
        0.0,
    );
    let facing = Rotation3::from_axis_angle(&Vector3::x_axis(), PI);
    let rotation = Rotation3::from_axis_angle(&Vector3::z_axis(), placement.roll)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), placement.tilt_y)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), placement.tilt_x)
        * facing;
    let edge = outline(&b, 0.0, 8);
    let inside = |p: Point2<f64>| {
        p.x >= FRAME_MARGIN_PX
            && p.y >= FRAME_MARGIN_PX
            && p.x <= f64::from(k.width) - 1.0 - FRAME_MARGIN_PX
            && p.y <= f64::from(k.height) - 1.0 - FRAME_MARGIN_PX
    };
    let mut distance = k.fx * 2.0 * centre_on_board.x / (placement.fill * f64::from(k.width));
    loop {
        let centre = Vector3::new(
            placement.offset.0 * 0.5 * f64::from(k.width) / k.fx * distance,
            placement.offset.1 * 0.5 * f64::from(k.height) / k.fy * distance,
            distance,
        );
        let pose = Isometry3::from_parts(
            Translation3::from(centre - rotation * centre_on_board),
            UnitQuaternion::from_rotation_matrix(&rotation),
        );
        if edge
            .iter()
            .all(|p| k.project(&(pose * p)).is_some_and(inside))
        {
            return pose;
        }
        distance *= 1.03;
    }
}

/// One view with its noise: the board on a white margin over black felt, lit by the lamp
/// beside the camera. Only the pixels around the margin are traced; the rest is black felt.
pub fn render_view(shoot: &BoardShoot, board_to_camera: &Isometry3<f64>, view: u64) -> LinearImage {
    let b = shoot.board;
    let k = shoot.intrinsics;
    let size = (
        f64::from(b.columns) * b.square,
        f64::from(b.rows) * b.square,
    );
    let margin = Prop::GrayCard {
        card_to_world: board_to_camera
            * Isometry3::translation(0.5 * size.0, 0.5 * size.1, -MARGIN_OFFSET),
        width: size.0 + 2.0 * b.square,
        height: size.1 + 2.0 * b.square,
        albedo: LIGHT,
    };
    let board = Prop::Checkerboard {
        board_to_world: *board_to_camera,
        columns: b.columns,
        rows: b.rows,
        square: b.square,
        dark: DARK,
        light: LIGHT,
    };
    let scene = Scene {
        object: None,
        props: vec![board, margin],
        background: Background::BlackFelt,
    };
    let lamp = Point3::from(LAMP);
    let centre = board_to_camera * Point3::new(0.5 * size.0, 0.5 * size.1, 0.0);
    let light = PointLight {
        position: lamp,
        // About unit radiance on the light squares.
        intensity: [PI / LIGHT * (centre - lamp).norm_squared(); 3],
        radius: 0.01,
    };
    let (x0, y0, x1, y1) = footprint(&k, board_to_camera, &b);
    let crop = Camera {
        intrinsics: Intrinsics {
            width: x1 - x0,
            height: y1 - y0,
            cx: k.cx - f64::from(x0),
            cy: k.cy - f64::from(y0),
            ..k
        },
        world_to_camera: Isometry3::identity(),
    };
    let options = RenderOptions {
        shadows: false,
        samples_per_axis: shoot.samples_per_axis,
    };
    let part = render(&scene, &crop, &[light], &options);
    let mut image = LinearImage::new(k.width, k.height);
    for (row, pixels) in part.pixels.chunks(part.width.max(1) as usize).enumerate() {
        let start = (y0 as usize + row) * k.width as usize + x0 as usize;
        image.pixels[start..start + pixels.len()].copy_from_slice(pixels);
    }
    add_noise(&mut image, shoot.noise, shoot.seed, view);
    image
}

/// Pixel bounds [x0, x1) × [y0, y1) holding the board and its margin (the whole image when
/// part of it is behind the camera).
fn footprint(
    k: &Intrinsics,
    board_to_camera: &Isometry3<f64>,
    board: &Board,
) -> (u32, u32, u32, u32) {
    let pixels: Option<Vec<Point2<f64>>> = outline(board, board.square, 32)
        .iter()
        .map(|p| k.project(&(board_to_camera * p)))
        .collect();
    let Some(pixels) = pixels else {
        return (0, 0, k.width, k.height);
    };
    let bound = |f: fn(&Point2<f64>) -> f64, size: u32| {
        let values = pixels.iter().map(f);
        let lo = values.clone().fold(f64::INFINITY, f64::min) - CROP_PAD_PX;
        let hi = values.fold(f64::NEG_INFINITY, f64::max) + CROP_PAD_PX;
        let clamp = |v: f64| v.clamp(0.0, f64::from(size)) as u32;
        (clamp(lo.floor()), clamp(hi.ceil()))
    };
    let ((x0, x1), (y0, y1)) = (bound(|p| p.x, k.width), bound(|p| p.y, k.height));
    (x0, y0, x1.max(x0), y1.max(y0))
}

/// Gaussian noise of `fraction` of the light level per channel, keyed on (seed, view, row);
/// the light level is a high quantile of the lit pixels' green.
fn add_noise(image: &mut LinearImage, fraction: f64, seed: u64, view: u64) {
    let mut lit: Vec<f32> = image
        .pixels
        .iter()
        .map(|p| p[1])
        .filter(|g| *g > 0.0)
        .collect();
    if fraction <= 0.0 || lit.is_empty() {
        return;
    }
    let k = ((lit.len() - 1) as f64 * LIGHT_QUANTILE) as usize;
    let (_, level, _) = lit.select_nth_unstable_by(k, f32::total_cmp);
    let sigma = fraction * f64::from(*level);
    image
        .pixels
        .par_chunks_mut(image.width as usize)
        .enumerate()
        .for_each(|(row, pixels)| {
            let key = seed
                .wrapping_mul(0x9e37_79b9_7f4a_7c15)
                .wrapping_add(view << 32)
                .wrapping_add(row as u64);
            let mut rng = Pcg64::seed_from_u64(key);
            for pixel in pixels {
                for c in pixel.iter_mut() {
                    let n: f64 = StandardNormal.sample(&mut rng);
                    *c += (sigma * n) as f32;
                }
            }
        });
}

/// Pixel displacement distortion causes at the undistorted image position `p`.
fn displacement(k: &Intrinsics, p: Point2<f64>) -> nalgebra::Vector2<f64> {
    let (xd, yd) = k.distort((p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy);
    Point2::new(k.fx * xd + k.cx, k.fy * yd + k.cy) - p
}

/// Image positions every 10 pixels, edges included.
fn image_grid(k: &Intrinsics) -> impl Iterator<Item = Point2<f64>> + '_ {
    let steps = |size: u32| (0..=size / 10).map(move |s| f64::from((10 * s).min(size - 1)));
    steps(k.height).flat_map(move |y| steps(k.width).map(move |x| Point2::new(x, y)))
}

fn max_displacement(k: &Intrinsics) -> f64 {
    image_grid(k)
        .map(|p| displacement(k, p).norm())
        .fold(0.0, f64::max)
}

fn max_displacement_difference(a: &Intrinsics, b: &Intrinsics) -> f64 {
    image_grid(b)
        .map(|p| (displacement(a, p) - displacement(b, p)).norm())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boards_stay_in_the_frame_and_cover_it() {
        let shoot = standard_shoot(1);
        let k = shoot.intrinsics;
        let poses = board_poses(&shoot);
        assert_eq!(poses.len(), 12);
        let mut quadrants = [false; 4];
        for pose in &poses {
            for p in shoot.board.object_points() {
                let pixel = k.project(&(pose * p)).expect("in front");
                assert!(pixel.x > 0.0 && pixel.y > 0.0);
                assert!(pixel.x < f64::from(k.width) - 1.0 && pixel.y < f64::from(k.height) - 1.0);
                // Corners within a fifth of the image size of each image corner.
                let (left, top) = (pixel.x < 200.0, pixel.y < 132.0);
                let (right, bottom) = (pixel.x > 800.0, pixel.y > 528.0);
                for (q, hit) in [
                    (0, left && top),
                    (1, right && top),
                    (2, left && bottom),
                    (3, right && bottom),
                ] {
                    quadrants[q] |= hit;
                }
            }
        }
        assert_eq!(quadrants, [true; 4]);
    }

    #[test]
    fn noise_has_the_asked_level_and_is_seeded() {
        let mut shoot = standard_shoot(5);
        shoot.samples_per_axis = 1;
        let pose = board_poses(&shoot)[0];
        let noisy = render_view(&shoot, &pose, 0);
        shoot.noise = 0.0;
        let clean = render_view(&shoot, &pose, 0);
        let background: Vec<f64> = clean
            .pixels
            .iter()
            .zip(&noisy.pixels)
            .filter(|(c, _)| c[1] == 0.0)
            .map(|(_, n)| f64::from(n[1]))
            .collect();
        let sigma =
            (background.iter().map(|v| v * v).sum::<f64>() / background.len() as f64).sqrt();
        let mut lit: Vec<f32> = clean
            .pixels
            .iter()
            .map(|p| p[1])
            .filter(|g| *g > 0.0)
            .collect();
        lit.sort_by(f32::total_cmp);
        let level = f64::from(lit[(lit.len() - 1) * 9 / 10]);
        assert!(
            (sigma / level - 0.005).abs() < 2e-4,
            "noise {} of the level",
            sigma / level
        );
        shoot.noise = 0.005;
        assert_eq!(render_view(&shoot, &pose, 0), noisy);
        assert_ne!(render_view(&shoot, &pose, 1), noisy);
    }

    /// The acceptance: reprojection at most 0.1 px on the simulated images, distortion
    /// within 2 % of the simulator's (k1, k2 and the displacement field; p1, p2 by their part of
    /// the field).
    #[test]
    fn standard_shoot_meets_the_acceptance_bounds() {
        let shoot = standard_shoot(1);
        let k = shoot.intrinsics;
        let corners: Vec<_> = render_views(&shoot)
            .iter()
            .map(|image| detect_corners(image, &shoot.board).expect("whole board"))
            .collect();
        let report = compare(
            &k,
            calibrate(&shoot.board, &corners, k.width, k.height, &shoot.refine)
                .expect("calibrates"),
        );
        assert_eq!(report.views, 12);
        assert!(report.reprojection_px <= 0.1, "{report:?}");
        assert!(report.k1_relative_error <= 0.02, "{report:?}");
        assert!(report.k2_relative_error <= 0.02, "{report:?}");
        assert!(report.distortion_field_relative_error <= 0.02, "{report:?}");
        assert!(report.tangential_field_relative_error <= 0.02, "{report:?}");
        for error in [
            report.fx_error_px,
            report.fy_error_px,
            report.cx_error_px,
            report.cy_error_px,
        ] {
            assert!(error.abs() < 0.5, "{report:?}");
        }
        // Each error lies within four of its estimated standard deviations.
        let (got, sd) = (report.calibration.intrinsics, report.calibration.std_dev);
        for (name, error, sd) in [
            ("fx", got.fx - k.fx, sd.fx),
            ("fy", got.fy - k.fy, sd.fy),
            ("cx", got.cx - k.cx, sd.cx),
            ("cy", got.cy - k.cy, sd.cy),
            ("k1", got.distortion.k1 - k.distortion.k1, sd.k1),
            ("k2", got.distortion.k2 - k.distortion.k2, sd.k2),
            ("p1", got.distortion.p1 - k.distortion.p1, sd.p1),
            ("p2", got.distortion.p2 - k.distortion.p2, sd.p2),
        ] {
            assert!(
                sd > 0.0 && error.abs() < 4.0 * sd,
                "{name}: error {error}, σ {sd}"
            );
        }
        assert_eq!(sd.k3, 0.0);
        // With k3 free, k2 and k3 trade against each other but the field stays within 2 %.
        let free = compare(
            &k,
            calibrate(
                &shoot.board,
                &corners,
                k.width,
                k.height,
                &RefineConfig { estimate_k3: true },
            )
            .expect("calibrates"),
        );
        assert!(free.distortion_field_relative_error <= 0.02, "{free:?}");
        assert!(free.calibration.std_dev.k2 > 3.0 * sd.k2, "{free:?}");
    }
}
