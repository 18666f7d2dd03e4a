//! The lamp from its highlights (seed section 6.3): each highlight's camera ray is reflected off
//! its sphere, the lamp is the point nearest all six reflected rays, refined so the highlights
//! it predicts land where they were seen.

use nalgebra::{DVector, Isometry3, Matrix3, Point2, Point3, SymmetricEigen, Vector3};

use crate::camera::Intrinsics;
use crate::geometry::Ray;
use crate::light::mirror::{reflect, specular_point};
use crate::light::solve::{difference_jacobian, levenberg_marquardt};
use crate::light::{BAR_SPHERES, BarFit, LightError, Shot};

/// Reprojection error (RMS over one image's highlights) at which confidence falls to e^-½, px.
const CONFIDENCE_RMS_PX: f64 = 0.25;
/// Smallest eigenvalue of Σ(I − w·wᵀ) below which the reflected rays count as parallel.
const MIN_SPREAD: f64 = 1e-9;

/// Where the lamp is and how well its rays agree.
#[derive(Debug, Clone, PartialEq)]
pub struct LampFit {
    pub position_camera: Point3<f64>,
    /// In world coordinates, where the camera's pose was given.
    pub position_world: Option<Point3<f64>>,
    /// Root mean square distance of the reflected rays from the position, m.
    pub residual_m: f64,
    /// Root mean square distance of the predicted highlights from the measured ones, px.
    pub reprojection_rms_px: f64,
    /// exp(−½·(r / 0.25 px)²), r the larger reprojection RMS of the bar's and the lamp's fit:
    /// near 1 for a consistent fit, near 0 for a bad one.
    pub confidence: f64,
    /// Covariance of `position_camera`, m², from the fit's Jacobian and the highlights' scatter
    /// (at least `MIN_HIGHLIGHT_SIGMA_PX`): large along the rays when they are near parallel,
    /// as they are for a lamp far from a short bar.
    pub covariance_camera: Matrix3<f64>,
}

/// Smallest standard deviation assumed of a highlight's centroid, px (sampling, blur).
pub const MIN_HIGHLIGHT_SIGMA_PX: f64 = 0.01;

/// Fewest spheres whose highlights locate the lamp: three rays leave three degrees of freedom
/// to check them by.
pub const MIN_LAMP_SPHERES: usize = 3;

/// Locate the lamp from its highlights on the six spheres of `bar` (in the bar's order).
pub fn locate_lamp(
    intrinsics: &Intrinsics,
    bar: &BarFit,
    highlights: &[Point2<f64>],
    world_to_camera: Option<&Isometry3<f64>>,
) -> Result<LampFit, LightError> {
    if highlights.len() != BAR_SPHERES {
        return Err(LightError::TooFewHighlights {
            shot: Shot::Lamp,
            found: highlights.len(),
        });
    }
    let seen: Vec<(usize, Point2<f64>)> = highlights.iter().copied().enumerate().collect();
    locate_lamp_from(intrinsics, bar, &seen, world_to_camera)
}

/// Locate the lamp from the highlights of some of `bar`'s spheres, `(sphere, pixel)`: at least
/// `MIN_LAMP_SPHERES` of them (a sphere the object shadows or hides, or whose highlight sits
/// on its rim, is left out); the covariance grows as spheres are left out.
pub fn locate_lamp_from(
    intrinsics: &Intrinsics,
    bar: &BarFit,
    seen: &[(usize, Point2<f64>)],
    world_to_camera: Option<&Isometry3<f64>>,
) -> Result<LampFit, LightError> {
    let all_centres = bar.centres();
    if seen.len() < MIN_LAMP_SPHERES || seen.iter().any(|(k, _)| *k >= all_centres.len()) {
        return Err(LightError::TooFewHighlights {
            shot: Shot::Lamp,
            found: seen.len(),
        });
    }
    let centres: Vec<Point3<f64>> = seen.iter().map(|(k, _)| all_centres[*k]).collect();
    let highlights: Vec<Point2<f64>> = seen.iter().map(|(_, p)| *p).collect();
    let count = highlights.len();
    let origin = Point3::origin();
    let rays = seen
        .iter()
        .zip(&centres)
        .map(|((sphere, pixel), centre)| {
            reflect(
                &Ray::new(origin, intrinsics.unproject(pixel)),
                centre,
                bar.radius,
            )
            .map(|r| Ray::new(r.point, r.direction))
            .ok_or(LightError::OffSphere {
                shot: Shot::Lamp,
                sphere: *sphere,
                u: pixel.x,
                v: pixel.y,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let closest = nearest_to_rays(&rays)?;
    let residuals = |p: &DVector<f64>| {
        let lamp = Point3::new(p[0], p[1], p[2]);
        let mut r = DVector::zeros(2 * count);
        for (i, (measured, centre)) in highlights.iter().zip(&centres).enumerate() {
            let predicted =
                intrinsics.project(&specular_point(centre, bar.radius, &origin, &lamp)?)?;
            r[2 * i] = predicted.x - measured.x;
            r[2 * i + 1] = predicted.y - measured.y;
        }
        Some(r)
    };
    let distance = closest.coords.norm();
    let scale = DVector::from_element(3, distance);
    let fit = levenberg_marquardt(
        DVector::from_column_slice(closest.coords.as_slice()),
        &scale,
        residuals,
    )
    .ok_or(LightError::Degenerate {
        what: "lamp",
        reason: "the reflected rays meet inside a sphere",
    })?;
    let position = Point3::new(fit.parameters[0], fit.parameters[1], fit.parameters[2]);
    let reprojection_rms_px = (fit.residuals.norm_squared() / count as f64).sqrt();
    let worse = bar.reprojection_rms_px.max(reprojection_rms_px);
    // The highlights' scatter from the residuals over dof − 2, not dof: its inverse is then
    // unbiased, so errors measured in the covariance average χ² 3 even from three spheres
    // (dof 3), where dividing by dof would average 9.
    let dof = (2 * count - 3) as f64;
    let sigma2 = (fit.residuals.norm_squared() / (dof - 2.0)).max(MIN_HIGHLIGHT_SIGMA_PX.powi(2));
    let covariance_camera =
        difference_jacobian(&fit.parameters, &fit.residuals, &scale, &residuals)
            .and_then(|j| {
                let jtj = j.transpose() * j;
                Matrix3::from_fn(|r, c| jtj[(r, c)]).try_inverse()
            })
            .map_or(Matrix3::from_diagonal_element(f64::INFINITY), |inverse| {
                inverse * sigma2
            });
    Ok(LampFit {
        position_camera: position,
        position_world: world_to_camera.map(|pose| pose.inverse_transform_point(&position)),
        residual_m: ray_rms(&rays, &position),
        reprojection_rms_px,
        confidence: (-0.5 * (worse / CONFIDENCE_RMS_PX).powi(2)).exp(),
        covariance_camera,
    })
}

/// The point nearest to all rays (as lines) in least squares: Σ(I − w·wᵀ)(x − o) = 0.
pub fn nearest_to_rays(rays: &[Ray]) -> Result<Point3<f64>, LightError> {
    let (mut a, mut b) = (Matrix3::zeros(), Vector3::zeros());
    for ray in rays {
        let w = ray.direction.normalize();
        let projector = Matrix3::identity() - w * w.transpose();
        a += projector;
        b += projector * ray.origin.coords;
    }
    let spread = SymmetricEigen::new(a).eigenvalues.min();
    let degenerate = LightError::Degenerate {
        what: "lamp",
        reason: "the reflected rays are parallel",
    };
    if rays.len() < 2 || spread < MIN_SPREAD {
        return Err(degenerate);
    }
    a.try_inverse()
        .map(|inverse| Point3::from(inverse * b))
        .ok_or(degenerate)
}

/// Root mean square distance of the rays (as lines) from `point`.
fn ray_rms(rays: &[Ray], point: &Point3<f64>) -> f64 {
    let sum: f64 = rays
        .iter()
        .map(|r| {
            (point - r.origin)
                .cross(&r.direction.normalize())
                .norm_squared()
        })
        .sum();
    (sum / rays.len().max(1) as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector2};

    use super::*;
    use crate::light::bar::tests::camera_and_bar;

    /// The highlights of a lamp at `lamp` (camera coordinates), exactly.
    fn highlights(intrinsics: &Intrinsics, bar: &BarFit, lamp: &Point3<f64>) -> Vec<Point2<f64>> {
        bar.centres()
            .iter()
            .map(|c| {
                let x = specular_point(c, bar.radius, &Point3::origin(), lamp).unwrap();
                intrinsics.project(&x).unwrap()
            })
            .collect()
    }

    #[test]
    fn exact_highlights_give_the_lamp_back_in_camera_and_world_coordinates() {
        let (intrinsics, bar) = camera_and_bar();
        let pose = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.9),
            UnitQuaternion::from_euler_angles(0.3, -0.5, 1.2),
        );
        for lamp in [
            Point3::new(0.9, -0.6, 0.2),
            Point3::new(-0.7, -1.1, -0.4),
            Point3::new(0.1, 0.3, -0.8),
        ] {
            let fit = locate_lamp(
                &intrinsics,
                &bar,
                &highlights(&intrinsics, &bar, &lamp),
                Some(&pose),
            )
            .unwrap();
            assert!(
                (fit.position_camera - lamp).norm() < 1e-7,
                "{} vs {lamp}",
                fit.position_camera
            );
            let world = pose.inverse_transform_point(&lamp);
            assert!((fit.position_world.unwrap() - world).norm() < 1e-7);
            assert!(
                fit.residual_m < 1e-6 && fit.reprojection_rms_px < 1e-6,
                "{fit:?}"
            );
            assert!(fit.confidence > 0.999_999);
        }
        let fit = locate_lamp(
            &intrinsics,
            &bar,
            &highlights(&intrinsics, &bar, &Point3::new(0.5, -0.5, 0.0)),
            None,
        )
        .unwrap();
        assert_eq!(fit.position_world, None);
    }

    /// Highlights with Gaussian noise of 0.2 px: the lamp's errors measured in its covariance
    /// are χ² with 3 degrees of freedom (mean 3), near and far lamps alike, although a far
    /// lamp's error along its rays is many times its error across them.
    #[test]
    fn the_lamp_covariance_predicts_its_errors() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let (intrinsics, bar) = camera_and_bar();
        let noise = Normal::new(0.0, 0.2).unwrap();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let mut chi2 = Vec::new();
        let mut along_over_across = Vec::new();
        for k in 0..300 {
            let lamp = if k % 2 == 0 {
                Point3::new(0.9, -0.6, 0.2)
            } else {
                Point3::new(2.4, -1.8, 0.6)
            };
            let pixels: Vec<Point2<f64>> = highlights(&intrinsics, &bar, &lamp)
                .into_iter()
                .map(|p| p + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng)))
                .collect();
            let Ok(fit) = locate_lamp(&intrinsics, &bar, &pixels, None) else {
                continue;
            };
            let error = fit.position_camera - lamp;
            let inverse = fit.covariance_camera.try_inverse().unwrap();
            chi2.push((error.transpose() * inverse * error)[0]);
            let eigen = SymmetricEigen::new(fit.covariance_camera).eigenvalues;
            along_over_across.push((eigen.max() / eigen.min()).sqrt());
        }
        assert!(chi2.len() > 280, "{} fits", chi2.len());
        let mean = chi2.iter().sum::<f64>() / chi2.len() as f64;
        assert!((2.2..4.0).contains(&mean), "mean χ² {mean}, expected 3");
        let spread = along_over_across.iter().fold(0.0f64, |a, &b| a.max(b));
        assert!(spread > 3.0, "σ along the rays / across: {spread}");
    }

    /// Three of the six spheres (0.2 px noise): the covariance still predicts the errors (mean
    /// χ² near 3) and is wider than six spheres'; fewer than three are refused.
    #[test]
    fn three_spheres_locate_the_lamp_less_surely() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let (intrinsics, bar) = camera_and_bar();
        let noise = Normal::new(0.0, 0.2).unwrap();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let lamp = Point3::new(0.9, -0.6, 0.2);
        let exact = highlights(&intrinsics, &bar, &lamp);
        let all = locate_lamp(&intrinsics, &bar, &exact, None).unwrap();
        let mut chi2 = Vec::new();
        for _ in 0..300 {
            let seen: Vec<(usize, Point2<f64>)> = [0, 2, 5]
                .iter()
                .map(|&k| {
                    let jitter = Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng));
                    (k, exact[k] + jitter)
                })
                .collect();
            let fit = locate_lamp_from(&intrinsics, &bar, &seen, None).unwrap();
            let error = fit.position_camera - lamp;
            chi2.push(
                (error.transpose() * fit.covariance_camera.try_inverse().unwrap() * error)[0],
            );
            assert!(fit.covariance_camera.trace() > all.covariance_camera.trace());
        }
        let mean = chi2.iter().sum::<f64>() / chi2.len() as f64;
        assert!((2.0..4.5).contains(&mean), "mean χ² {mean}, expected 3");
        let two = [(1, exact[1]), (4, exact[4])];
        assert!(matches!(
            locate_lamp_from(&intrinsics, &bar, &two, None).unwrap_err(),
            LightError::TooFewHighlights { found: 2, .. }
        ));
    }

    #[test]
    fn a_misplaced_highlight_gives_a_bad_fit_and_low_confidence() {
        let (intrinsics, bar) = camera_and_bar();
        let lamp = Point3::new(0.9, -0.6, 0.2);
        let mut pixels = highlights(&intrinsics, &bar, &lamp);
        pixels[4].y += 2.0;
        let fit = locate_lamp(&intrinsics, &bar, &pixels, None).unwrap();
        assert!(
            fit.reprojection_rms_px > 0.3 && fit.residual_m > 1e-3,
            "{fit:?}"
        );
        assert!(fit.confidence < 0.05, "{fit:?}");
        // So does a poor bar fit, with perfect lamp highlights.
        let poor = BarFit {
            reprojection_rms_px: 1.0,
            ..bar.clone()
        };
        let fit = locate_lamp(
            &intrinsics,
            &poor,
            &highlights(&intrinsics, &bar, &lamp),
            None,
        )
        .unwrap();
        assert!(fit.confidence < 0.05, "{fit:?}");
    }

    #[test]
    fn highlights_off_the_spheres_and_parallel_rays_are_refused() {
        let (intrinsics, bar) = camera_and_bar();
        let mut pixels = highlights(&intrinsics, &bar, &Point3::new(0.9, -0.6, 0.2));
        pixels[2].x += 100.0;
        assert!(matches!(
            locate_lamp(&intrinsics, &bar, &pixels, None).unwrap_err(),
            LightError::OffSphere { sphere: 2, .. }
        ));
        assert!(matches!(
            locate_lamp(&intrinsics, &bar, &pixels[..5], None).unwrap_err(),
            LightError::TooFewHighlights {
                shot: Shot::Lamp,
                found: 5
            }
        ));
        let parallel: Vec<Ray> = (0..6)
            .map(|i| {
                Ray::new(
                    Point3::new(f64::from(i), 0.0, 0.0),
                    Vector3::new(0.0, 1.0, 1.0),
                )
            })
            .collect();
        assert!(matches!(
            nearest_to_rays(&parallel).unwrap_err(),
            LightError::Degenerate { .. }
        ));
        let through = Point3::new(0.3, -0.2, 1.5);
        let rays: Vec<Ray> = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.2], [0.3, -0.4, 1.0]]
            .into_iter()
            .map(|d| {
                let d = Vector3::from(d);
                Ray::new(through - d * 2.0, d)
            })
            .collect();
        assert!((nearest_to_rays(&rays).unwrap() - through).norm() < 1e-12);
    }
}
