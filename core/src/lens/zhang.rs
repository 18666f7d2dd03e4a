//! Zhang's closed form (1999): a homography per view by the normalised DLT, the pinhole from
//! the image of the absolute conic (zero skew imposed), and each view's pose from its homography.
//! Distortion is ignored here; `refine` estimates it.

use nalgebra::{
    DMatrix, Isometry3, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};

use crate::camera::{Distortion, Intrinsics};
use crate::lens::LensError;

/// Views calibration needs at least.
pub const MIN_VIEWS: usize = 3;

/// The starting point for refinement: a distortion-free pinhole and each view's board pose.
#[derive(Debug, Clone, PartialEq)]
pub struct InitialGuess {
    pub intrinsics: Intrinsics,
    pub board_to_camera: Vec<Isometry3<f64>>,
}

/// The pinhole and poses that Zhang's closed form gives for each view's corners (in the order
/// of `object`, a planar board at z = 0) on `width`×`height` images.
pub fn initial_guess(
    object: &[Point3<f64>],
    views: &[Vec<Point2<f64>>],
    width: u32,
    height: u32,
) -> Result<InitialGuess, LensError> {
    if views.len() < MIN_VIEWS {
        return Err(LensError::TooFewViews {
            got: views.len(),
            needed: MIN_VIEWS,
        });
    }
    let plane: Vec<Point2<f64>> = object.iter().map(|p| Point2::new(p.x, p.y)).collect();
    let homographies = views
        .iter()
        .enumerate()
        .map(|(view, image)| {
            if image.len() != plane.len() {
                return Err(LensError::CornerCount {
                    view,
                    got: image.len(),
                    expected: plane.len(),
                });
            }
            homography(&plane, image).ok_or(LensError::Degenerate {
                view,
                what: "its corners fit no homography (collinear or repeated)",
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let intrinsics = closed_form(&homographies, width, height)
        .or_else(|_| centred_principal_point(&homographies, width, height))?;
    let board_to_camera = homographies
        .iter()
        .enumerate()
        .map(|(view, h)| {
            pose_from_homography(&intrinsics, h).ok_or(LensError::Degenerate {
                view,
                what: "its homography gives no pose",
            })
        })
        .collect::<Result<_, _>>()?;
    Ok(InitialGuess {
        intrinsics,
        board_to_camera,
    })
}

/// The homography H with image ~ H·(X, Y, 1) by the DLT on normalised coordinates; None when
/// fewer than four points or degenerate.
pub fn homography(plane: &[Point2<f64>], image: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    if plane.len() < 4 || plane.len() != image.len() {
        return None;
    }
    let (t_plane, t_image) = (normaliser(plane)?, normaliser(image)?);
    let mut a = DMatrix::zeros(2 * plane.len(), 9);
    for (k, (p, q)) in plane.iter().zip(image).enumerate() {
        let x = t_plane * p.to_homogeneous();
        let u = t_image * q.to_homogeneous();
        let (x, y, u, v) = (x.x, x.y, u.x, u.y);
        let rows = [
            [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
        ];
        for (r, row) in rows.iter().enumerate() {
            for (c, value) in row.iter().enumerate() {
                a[(2 * k + r, c)] = *value;
            }
        }
    }
    let h = null_vector(a)?;
    let normalised = Matrix3::from_row_slice(h.as_slice());
    let h = t_image.try_inverse()? * normalised * t_plane;
    let scale = h[(2, 2)];
    (scale.abs() > 1e-300).then(|| h / scale)
}

/// The unit right singular vector of the smallest singular value.
fn null_vector(a: DMatrix<f64>) -> Option<nalgebra::DVector<f64>> {
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let smallest = svd.singular_values.argmin().0;
    Some(v_t.row(smallest).transpose())
}

/// The similarity moving `points` to their centroid with mean distance √2 (Hartley).
fn normaliser(points: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    let n = points.len() as f64;
    let centroid = points
        .iter()
        .map(|p| p.coords)
        .sum::<nalgebra::Vector2<f64>>()
        / n;
    let spread = points
        .iter()
        .map(|p| (p.coords - centroid).norm())
        .sum::<f64>()
        / n;
    (spread > 0.0).then(|| {
        let s = std::f64::consts::SQRT_2 / spread;
        Matrix3::new(
            s,
            0.0,
            -s * centroid.x,
            0.0,
            s,
            -s * centroid.y,
            0.0,
            0.0,
            1.0,
        )
    })
}

/// Pixel coordinates scaled about the image centre, so the conic's entries are of one size.
fn pixel_normaliser(width: u32, height: u32) -> Matrix3<f64> {
    let s = 2.0 / f64::from(width + height);
    let (cx, cy) = (0.5 * f64::from(width), 0.5 * f64::from(height));
    Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0)
}

/// A distortion-free pinhole from its normalised-pixel camera matrix.
fn from_normalised(k: &Matrix3<f64>, width: u32, height: u32) -> Option<Intrinsics> {
    let k = pixel_normaliser(width, height).try_inverse()? * k;
    let intrinsics = Intrinsics {
        width,
        height,
        fx: k[(0, 0)],
        fy: k[(1, 1)],
        cx: k[(0, 2)],
        cy: k[(1, 2)],
        distortion: Distortion::default(),
    };
    let inside = |c: f64, size: u32| c > 0.0 && c < f64::from(size);
    (intrinsics.fx > 0.0
        && intrinsics.fy > 0.0
        && inside(intrinsics.cx, width)
        && inside(intrinsics.cy, height))
    .then_some(intrinsics)
}

/// Zhang's closed form: B = K⁻ᵀK⁻¹ from h1ᵀBh2 = 0 and h1ᵀBh1 = h2ᵀBh2 per view, plus B12 = 0.
fn closed_form(
    homographies: &[Matrix3<f64>],
    width: u32,
    height: u32,
) -> Result<Intrinsics, LensError> {
    let n = pixel_normaliser(width, height);
    let mut rows: Vec<[f64; 6]> = Vec::with_capacity(2 * homographies.len() + 1);
    for h in homographies {
        let h = n * h;
        let v = |i: usize, j: usize| {
            let (a, b) = (h.column(i), h.column(j));
            [
                a[0] * b[0],
                a[0] * b[1] + a[1] * b[0],
                a[1] * b[1],
                a[2] * b[0] + a[0] * b[2],
                a[2] * b[1] + a[1] * b[2],
                a[2] * b[2],
            ]
        };
        let (v12, v11, v22) = (v(0, 1), v(0, 0), v(1, 1));
        rows.push(v12);
        rows.push(std::array::from_fn(|k| v11[k] - v22[k]));
    }
    rows.push([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    let mut v = DMatrix::zeros(rows.len(), 6);
    for (r, row) in rows.iter().enumerate() {
        let norm = row.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-300);
        for (c, value) in row.iter().enumerate() {
            v[(r, c)] = value / norm;
        }
    }
    let failed = |what| LensError::ClosedForm { what };
    let b = null_vector(v).ok_or(failed("no image of the absolute conic"))?;
    let b = if b[0] < 0.0 { -b } else { b };
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    let det = b11 * b22 - b12 * b12;
    if !(b11 > 0.0 && det > 0.0) {
        return Err(failed("the absolute conic's image is not an ellipse"));
    }
    let v0 = (b12 * b13 - b11 * b23) / det;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    if lambda <= 0.0 {
        return Err(failed("the absolute conic's image is not an ellipse"));
    }
    let alpha = (lambda / b11).sqrt();
    let beta = (lambda * b11 / det).sqrt();
    let u0 = -b13 * alpha * alpha / lambda;
    let k = Matrix3::new(alpha, 0.0, u0, 0.0, beta, v0, 0.0, 0.0, 1.0);
    from_normalised(&k, width, height).ok_or(failed("its principal point lies off the image"))
}

/// The fallback when the closed form fails: principal point at the image centre, fx and fy
/// from the same two constraints per view by least squares.
fn centred_principal_point(
    homographies: &[Matrix3<f64>],
    width: u32,
    height: u32,
) -> Result<Intrinsics, LensError> {
    let n = pixel_normaliser(width, height);
    let mut a = DMatrix::zeros(2 * homographies.len(), 2);
    let mut rhs = nalgebra::DVector::zeros(2 * homographies.len());
    for (k, h) in homographies.iter().enumerate() {
        let h = n * h;
        let (h1, h2) = (h.column(0), h.column(1));
        let rows = [
            ([h1[0] * h2[0], h1[1] * h2[1]], -h1[2] * h2[2]),
            (
                [h1[0] * h1[0] - h2[0] * h2[0], h1[1] * h1[1] - h2[1] * h2[1]],
                -(h1[2] * h1[2] - h2[2] * h2[2]),
            ),
        ];
        for (r, (row, value)) in rows.iter().enumerate() {
            let norm = (row[0] * row[0] + row[1] * row[1]).sqrt().max(1e-300);
            a[(2 * k + r, 0)] = row[0] / norm;
            a[(2 * k + r, 1)] = row[1] / norm;
            rhs[2 * k + r] = value / norm;
        }
    }
    let failed = LensError::ClosedForm {
        what: "no focal length fits with the principal point at the centre",
    };
    let solution = a
        .svd(true, true)
        .solve(&rhs, 1e-12)
        .map_err(|_| failed.clone())?;
    if !(solution[0] > 0.0 && solution[1] > 0.0) {
        return Err(failed);
    }
    let k = Matrix3::new(
        1.0 / solution[0].sqrt(),
        0.0,
        0.0,
        0.0,
        1.0 / solution[1].sqrt(),
        0.0,
        0.0,
        0.0,
        1.0,
    );
    from_normalised(&k, width, height).ok_or(failed)
}

/// The board's pose from K⁻¹H = λ[r1 r2 t], with the board in front of the camera and R the
/// nearest rotation.
pub fn pose_from_homography(k: &Intrinsics, h: &Matrix3<f64>) -> Option<Isometry3<f64>> {
    let camera = Matrix3::new(k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0);
    let m = camera.try_inverse()? * h;
    let scale = 2.0 / (m.column(0).norm() + m.column(1).norm());
    let scale = if m[(2, 2)] < 0.0 { -scale } else { scale };
    let (r1, r2) = (m.column(0) * scale, m.column(1) * scale);
    let r = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let svd = r.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut nearest = u * v_t;
    if nearest.determinant() < 0.0 {
        let flip = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        nearest = u * flip * v_t;
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(nearest));
    Some(Isometry3::from_parts(
        Translation3::from(m.column(2) * scale),
        rotation,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A board's corners, the poses it is seen from, and its corners' pixels in each.
    type Views = (Vec<Point3<f64>>, Vec<Isometry3<f64>>, Vec<Vec<Point2<f64>>>);

    /// Distortion-free projections of a 9×6 grid seen from four known poses.
    fn views(k: &Intrinsics) -> Views {
        let object: Vec<Point3<f64>> = (1..=6)
            .flat_map(|j| {
                (1..=9).map(move |i| Point3::new(0.03 * f64::from(i), 0.03 * f64::from(j), 0.0))
            })
            .collect();
        let poses: Vec<Isometry3<f64>> = [
            (Vector3::new(-0.15, -0.1, 0.5), Vector3::new(3.0, 0.3, 0.1)),
            (
                Vector3::new(-0.12, -0.08, 0.45),
                Vector3::new(2.6, -0.4, 0.0),
            ),
            (
                Vector3::new(-0.1, -0.12, 0.55),
                Vector3::new(3.1, 0.0, -0.6),
            ),
            (Vector3::new(-0.14, -0.05, 0.5), Vector3::new(2.9, 0.5, 0.4)),
        ]
        .iter()
        .map(|(t, axis_angle)| Isometry3::new(*t, *axis_angle))
        .collect();
        let images = poses
            .iter()
            .map(|pose| {
                object
                    .iter()
                    .map(|p| k.project(&(pose * p)).expect("in front"))
                    .collect()
            })
            .collect();
        (object, poses, images)
    }

    fn pinhole() -> Intrinsics {
        Intrinsics {
            width: 1000,
            height: 660,
            fx: 1100.0,
            fy: 1096.0,
            cx: 507.0,
            cy: 322.0,
            distortion: Distortion::default(),
        }
    }

    #[test]
    fn homography_maps_the_board_onto_its_image() {
        let k = pinhole();
        let (object, _, images) = views(&k);
        let plane: Vec<Point2<f64>> = object.iter().map(|p| Point2::new(p.x, p.y)).collect();
        let h = homography(&plane, &images[0]).expect("homography");
        for (p, q) in plane.iter().zip(&images[0]) {
            let mapped = Point2::from_homogeneous(h * p.to_homogeneous()).unwrap();
            assert!((mapped - q).norm() < 1e-8, "{mapped} vs {q}");
        }
        assert_eq!(homography(&plane[..3], &images[0][..3]), None);
    }

    #[test]
    fn closed_form_recovers_a_distortion_free_pinhole_and_poses() {
        let k = pinhole();
        let (object, poses, images) = views(&k);
        let guess = initial_guess(&object, &images, k.width, k.height).expect("closed form");
        let got = guess.intrinsics;
        for (name, a, b) in [
            ("fx", got.fx, k.fx),
            ("fy", got.fy, k.fy),
            ("cx", got.cx, k.cx),
            ("cy", got.cy, k.cy),
        ] {
            assert!((a - b).abs() < 1e-6, "{name}: {a} vs {b}");
        }
        for (got, truth) in guess.board_to_camera.iter().zip(&poses) {
            assert!((got.translation.vector - truth.translation.vector).norm() < 1e-9);
            assert!(got.rotation.angle_to(&truth.rotation) < 1e-9);
        }
    }

    #[test]
    fn too_few_or_short_views_are_refused() {
        let k = pinhole();
        let (object, _, mut images) = views(&k);
        assert_eq!(
            initial_guess(&object, &images[..2], k.width, k.height),
            Err(LensError::TooFewViews { got: 2, needed: 3 })
        );
        images[1].pop();
        assert_eq!(
            initial_guess(&object, &images, k.width, k.height),
            Err(LensError::CornerCount {
                view: 1,
                got: 53,
                expected: 54
            })
        );
    }
}
