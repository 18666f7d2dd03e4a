//! Geometric lens calibration and rectification (seed section 4.5): checkerboard corners,
//! Zhang's closed form refined by Levenberg–Marquardt, OpenCV calibration files, undistortion.

pub mod detect;
pub mod opencv_file;
pub mod plane;
pub mod rectify;
pub mod refine;
pub mod simulated;
pub mod zhang;

use nalgebra::{Isometry3, Point2, Point3};

use crate::camera::Intrinsics;

/// A printed checkerboard: `columns`×`rows` squares of side `square` metres, square (0, 0) dark
/// at the board origin, as `render::props::Prop::Checkerboard` draws it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    pub columns: u32,
    pub rows: u32,
    pub square: f64,
}

/// Why a board could not be found or a calibration could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LensError {
    #[error("board of {columns}×{rows} squares is too small: it needs at least 3×3 squares")]
    BoardTooSmall { columns: u32, rows: u32 },
    #[error("square size {square} m must be positive")]
    SquareSize { square: f64 },
    #[error(
        "found {found} of the board's {expected} inner corners: keep the whole board in view, \
         sharp and lit"
    )]
    BoardIncomplete { found: usize, expected: usize },
    #[error(
        "corners found form a {got_columns}×{got_rows} grid, not the board's {columns}×{rows} \
         inner corners: check --board"
    )]
    BoardLayout {
        columns: u32,
        rows: u32,
        got_columns: u32,
        got_rows: u32,
    },
    #[error("board is seen mirrored or from behind: its printed face must face the camera")]
    Mirrored,
    #[error("view {view} has {got} corners, the board has {expected}")]
    CornerCount {
        view: usize,
        got: usize,
        expected: usize,
    },
    #[error("{got} usable views, calibration needs at least {needed}: add views at other tilts")]
    TooFewViews { got: usize, needed: usize },
    #[error("view {view}: {what}")]
    Degenerate { view: usize, what: &'static str },
    #[error("no pinhole fits the views: {what}; tilt the board more between views")]
    ClosedForm { what: &'static str },
    #[error("image is {got_width}×{got_height}, the intrinsics are for {width}×{height}")]
    ImageSize {
        width: u32,
        height: u32,
        got_width: u32,
        got_height: u32,
    },
}

/// The result of a calibration: intrinsics, each view's board pose and the fit's quality.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub intrinsics: Intrinsics,
    /// Board coordinates to camera coordinates, one per view.
    pub board_to_camera: Vec<Isometry3<f64>>,
    /// Root-mean-square distance (pixels) between detected and reprojected corners.
    pub rms_px: f64,
    /// Root-mean-square reprojection error per view, pixels.
    pub view_rms_px: Vec<f64>,
    /// One-sigma standard deviations from the fit's covariance, in `Intrinsics`' units.
    pub std_dev: IntrinsicsStdDev,
}

/// Standard deviations of the estimated intrinsics; zero for a parameter held fixed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntrinsicsStdDev {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Board {
    /// A board, checked: at least 3×3 squares and a positive square size.
    pub fn new(columns: u32, rows: u32, square: f64) -> Result<Self, LensError> {
        if columns < 3 || rows < 3 {
            return Err(LensError::BoardTooSmall { columns, rows });
        }
        if !(square > 0.0 && square.is_finite()) {
            return Err(LensError::SquareSize { square });
        }
        Ok(Self {
            columns,
            rows,
            square,
        })
    }

    /// Inner corners along the board's x and y axes.
    pub fn inner_corners(&self) -> (u32, u32) {
        (self.columns - 1, self.rows - 1)
    }

    /// The inner corners in board coordinates, row-major: index j·(columns − 1) + i is the
    /// corner at ((i + 1)·square, (j + 1)·square, 0).
    pub fn object_points(&self) -> Vec<Point3<f64>> {
        let (nx, ny) = self.inner_corners();
        (1..=ny)
            .flat_map(|j| {
                (1..=nx).map(move |i| {
                    Point3::new(f64::from(i) * self.square, f64::from(j) * self.square, 0.0)
                })
            })
            .collect()
    }
}

/// Calibrate from each view's inner corners (in `Board::object_points` order) on images of
/// `width`×`height`: Zhang's closed form, then Levenberg–Marquardt over all parameters.
pub fn calibrate(
    board: &Board,
    views: &[Vec<Point2<f64>>],
    width: u32,
    height: u32,
    config: &refine::RefineConfig,
) -> Result<Calibration, LensError> {
    let object = board.object_points();
    let initial = zhang::initial_guess(&object, views, width, height)?;
    refine::refine(&object, views, initial, config)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64;

    use super::*;
    use crate::camera::Distortion;
    use crate::lens::refine::RefineConfig;
    use crate::lens::simulated::{board_poses, standard_shoot};

    #[test]
    fn boards_are_checked_and_list_corners_row_major() {
        assert_eq!(
            Board::new(2, 7, 0.02),
            Err(LensError::BoardTooSmall {
                columns: 2,
                rows: 7
            })
        );
        assert_eq!(
            Board::new(4, 3, 0.0),
            Err(LensError::SquareSize { square: 0.0 })
        );
        let points = Board::new(4, 3, 0.02).unwrap().object_points();
        assert_eq!(points.len(), 6);
        assert_eq!(points[0], Point3::new(0.02, 0.02, 0.0));
        assert_eq!(points[1], Point3::new(0.04, 0.02, 0.0));
        assert_eq!(points[3], Point3::new(0.02, 0.04, 0.0));
    }

    /// Exact projections of the standard placements through a lens with k3, plus 0.05 px of
    /// seeded noise: every parameter lands within four standard deviations.
    #[test]
    fn calibration_recovers_a_lens_from_noisy_corners() {
        let shoot = standard_shoot(0);
        let truth = Intrinsics {
            distortion: Distortion {
                k3: 0.03,
                ..shoot.intrinsics.distortion
            },
            ..shoot.intrinsics
        };
        let mut rng = Pcg64::seed_from_u64(11);
        let noise = Normal::new(0.0, 0.05).unwrap();
        let views: Vec<Vec<Point2<f64>>> = board_poses(&shoot)
            .iter()
            .map(|pose| {
                shoot
                    .board
                    .object_points()
                    .iter()
                    .map(|p| {
                        let pixel = truth.project(&(pose * p)).expect("in front");
                        pixel
                            + nalgebra::Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng))
                    })
                    .collect()
            })
            .collect();
        let config = RefineConfig { estimate_k3: true };
        let got = calibrate(&shoot.board, &views, truth.width, truth.height, &config).unwrap();
        assert!(
            (got.rms_px - 0.05 * 2f64.sqrt()).abs() < 0.01,
            "rms {}",
            got.rms_px
        );
        assert_eq!(got.view_rms_px.len(), 12);
        let (k, sd, d) = (got.intrinsics, got.std_dev, truth.distortion);
        for (name, error, sd) in [
            ("fx", k.fx - truth.fx, sd.fx),
            ("fy", k.fy - truth.fy, sd.fy),
            ("cx", k.cx - truth.cx, sd.cx),
            ("cy", k.cy - truth.cy, sd.cy),
            ("k1", k.distortion.k1 - d.k1, sd.k1),
            ("k2", k.distortion.k2 - d.k2, sd.k2),
            ("p1", k.distortion.p1 - d.p1, sd.p1),
            ("p2", k.distortion.p2 - d.p2, sd.p2),
            ("k3", k.distortion.k3 - d.k3, sd.k3),
        ] {
            assert!(
                sd > 0.0 && error.abs() < 4.0 * sd,
                "{name}: error {error}, σ {sd}"
            );
        }
        for (got, pose) in got.board_to_camera.iter().zip(board_poses(&shoot)) {
            assert!((got.translation.vector - pose.translation.vector).norm() < 1e-3);
            assert!(got.rotation.angle_to(&pose.rotation) < 1e-3);
        }
    }
}
