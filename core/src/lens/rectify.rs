//! Rectification: an image taken through a distorting lens resampled (bilinear) as the same
//! pinhole without distortion, so later stages can assume a perspective projection.

use rayon::prelude::*;

use crate::camera::{Distortion, Intrinsics};
use crate::lens::LensError;
use crate::lens::plane::bilinear_taps;
use crate::linear_image::LinearImage;

/// The image as the pinhole with the same fx, fy, cx, cy and no distortion would see it, and
/// those intrinsics; pixels whose source lies outside the image are black.
pub fn rectify(
    image: &LinearImage,
    intrinsics: &Intrinsics,
) -> Result<(LinearImage, Intrinsics), LensError> {
    let k = intrinsics;
    if (image.width, image.height) != (k.width, k.height) {
        return Err(LensError::ImageSize {
            width: k.width,
            height: k.height,
            got_width: image.width,
            got_height: image.height,
        });
    }
    let pinhole = Intrinsics {
        distortion: Distortion::default(),
        ..*k
    };
    let mut out = LinearImage::new(k.width, k.height);
    if k.width == 0 {
        return Ok((out, pinhole));
    }
    out.pixels
        .par_chunks_mut(k.width as usize)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, pixel) in row.iter_mut().enumerate() {
                let (xd, yd) = k.distort((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy);
                let taps = bilinear_taps(k.width, k.height, k.fx * xd + k.cx, k.fy * yd + k.cy);
                *pixel = taps.map_or([0.0; 3], |taps| {
                    std::array::from_fn(|c| {
                        taps.iter()
                            .map(|&(i, w)| f64::from(image.pixels[i][c]) * w)
                            .sum::<f64>() as f32
                    })
                });
            }
        });
    Ok((out, pinhole))
}

#[cfg(test)]
mod tests {
    use nalgebra::Point2;

    use super::*;
    use crate::lens::Board;
    use crate::lens::detect::detect_corners;
    use crate::lens::refine::RefineConfig;
    use crate::lens::simulated::{BoardShoot, board_poses, render_view, standard_lens};

    #[test]
    fn rectified_corners_fall_where_the_pinhole_projects_them() {
        let shoot = BoardShoot {
            intrinsics: Intrinsics {
                width: 480,
                height: 320,
                fx: 520.0,
                fy: 519.0,
                cx: 241.3,
                cy: 158.6,
                ..standard_lens()
            },
            board: Board::new(10, 7, 0.025).unwrap(),
            views: 12,
            samples_per_axis: 3,
            noise: 0.0,
            seed: 0,
            refine: RefineConfig { estimate_k3: false },
        };
        // A view reaching into the image corner, where distortion moves corners most.
        let pose = board_poses(&shoot)[5];
        let image = render_view(&shoot, &pose, 0);
        let (rectified, pinhole) = rectify(&image, &shoot.intrinsics).unwrap();
        assert!(pinhole.distortion.is_zero());
        assert_eq!((pinhole.fx, pinhole.cy), (520.0, 158.6));
        let project = |k: &Intrinsics| -> Vec<Point2<f64>> {
            shoot
                .board
                .object_points()
                .iter()
                .map(|p| k.project(&(pose * p)).expect("in front"))
                .collect()
        };
        let found = detect_corners(&rectified, &shoot.board).expect("whole board");
        let worst = |expected: &[Point2<f64>]| {
            found
                .iter()
                .zip(expected)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max)
        };
        let rectified_error = worst(&project(&pinhole));
        assert!(rectified_error < 0.12, "{rectified_error}");
        // The distorted positions are far off: rectification did move them.
        assert!(worst(&project(&shoot.intrinsics)) > 2.0);
    }

    #[test]
    fn a_mismatched_image_is_refused() {
        let k = Intrinsics::from_fov(40, 30, 1.0);
        assert_eq!(
            rectify(&LinearImage::new(30, 40), &k).map(|_| ()),
            Err(LensError::ImageSize {
                width: 40,
                height: 30,
                got_width: 30,
                got_height: 40
            })
        );
    }
}
