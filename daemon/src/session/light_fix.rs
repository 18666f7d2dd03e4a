//! Where a person really put the lamp (seed section 6.3): the silhouette, lit by the ring
//! flash on the lens, shows the mirror-sphere bar's highlights that place the bar; the view,
//! lit by the lamp, shows the lamp's highlights on the same spheres, whose reflected rays meet
//! at the lamp. The silhouette's registration takes it into the object's frame, and masks the
//! object out of both images first (its own highlights would pass for the bar's). A short bar
//! fixes the lamp's direction far better than its distance: the fit's covariance says by how
//! much, and the position is fused with where the person was asked to put the lamp.

use std::path::Path;

use lumitexel_core::camera::{Camera, Intrinsics};
use lumitexel_core::geometry::RayCaster;
use lumitexel_core::light::{BarPlace, BarSpec, CalibrationOptions, calibrate_lamp, find_bar};
use lumitexel_core::linear_image::LinearImage;
use lumitexel_protocol::CaptureRecord;
use nalgebra::{
    Isometry3, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Below this confidence a light calibration is not used: the lamp is taken where the person
/// was asked to put it.
pub const MIN_CONFIDENCE: f64 = 0.1;

/// How far from where they were asked a person puts a lamp, σ as a share of its distance from
/// the object's centre (±5° on each of three joints, ±10 % of the distance, uniform).
pub const HAND_SIGMA: f64 = 0.08;

/// σ of the silhouette registration's rotation about the object, degrees (its p95 error on
/// the simulated rigs is 0.08–0.28°, BENCHMARKS.md): it turns the lamp found in the camera's
/// frame about the object with the camera.
pub const REGISTRATION_SIGMA_DEG: f64 = 0.1;

/// Covariance of a point at `offset` from a centre that turns about it by σ `sigma_rad` in
/// any direction: (|offset|·σ)² across the offset, nothing along it.
pub fn angular_covariance(offset: &Vector3<f64>, sigma_rad: f64) -> Matrix3<f64> {
    let distance = offset.norm();
    if distance == 0.0 {
        return Matrix3::zeros();
    }
    let u = offset / distance;
    (distance * sigma_rad).powi(2) * (Matrix3::identity() - u * u.transpose())
}

/// Largest squared Mahalanobis distance (3 degrees of freedom) between the lamp found from the
/// bar and where it was asked to go: beyond it one of them is wrong (a stray highlight taken for
/// the lamp's, a person who put the lamp elsewhere), and the fix is not used. χ²₃ exceeds 25
/// with probability 1.4·10⁻⁵.
pub const MAX_DISAGREEMENT_CHI2: f64 = 25.0;

/// How well the lamp was found, as the journal records it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LightFix {
    /// Spheres of the bar whose highlights located the lamp (at least 3 of 6).
    #[serde(default = "all_spheres")]
    pub spheres: usize,
    /// RMS distance of the reflected rays from the lamp, m.
    pub residual_m: f64,
    /// RMS distance of the predicted from the found highlights, px.
    pub reprojection_rms_px: f64,
    /// 0..1 (near 1: bar and lamp agree with the highlights).
    pub confidence: f64,
    /// σ of the light position used along the object's x, y, z, m (the fit, with the
    /// registration's rotation, fused with where the person was asked to put the lamp).
    pub sigma_m: [f64; 3],
}

fn all_spheres() -> usize {
    lumitexel_core::light::BAR_SPHERES
}

/// Pixels beyond the registered object's outline that are masked out with it (registration
/// error and blur), as a share of the image width.
const MASK_MARGIN: f64 = 0.01;

/// The lamp of the view in `view_folder` in the object's frame (m), from the flash-lit
/// silhouette in `silhouette_folder` and its registration `silhouette`, fused with `asked`
/// (where the lamp was asked to go; object frame, m) of σ `asked_sigma_m` (m, along x, y, z);
/// `object` is the session's mesh in its own frame, `centre` the point it turns about;
/// `to_rig` takes a point of the object's frame to the rig's at this view.
pub fn locate(
    silhouette: (&Path, &CaptureRecord),
    view_folder: &Path,
    object: (&Intrinsics, &RayCaster),
    bar: &BarSpec,
    asked: ([f64; 3], [f64; 3], Point3<f64>),
    to_rig: &dyn Fn(&Point3<f64>) -> Option<Point3<f64>>,
) -> Located {
    let mut bar_m = None;
    let lamp = locate_lamp(silhouette, view_folder, object, bar, asked, &mut |found| {
        let centres = &found.centres;
        let end = |c: &Point3<f64>| to_rig(c).map(|p| p.coords.into());
        let (first, last) = (centres.first().and_then(end), centres.last().and_then(end));
        bar_m = first.zip(last).map(|(a, b)| [a, b]);
    });
    Located { bar_m, lamp }
}

/// What a view's images showed: where the bar stands and where the lamp was.
#[derive(Debug)]
pub struct Located {
    /// The bar's first and last sphere centres in the rig's frame (the object's at turntable 0),
    /// m; None where the flash image did not place the bar.
    pub bar_m: Option<[[f64; 3]; 2]>,
    /// The lamp (object frame, m) and how well it was found, or why it was not.
    pub lamp: Result<([f64; 3], LightFix), String>,
}

/// `locate`'s lamp; `bar_found` is told the bar's centres in the object's frame once the flash
/// image has placed it.
fn locate_lamp(
    (silhouette_folder, silhouette): (&Path, &CaptureRecord),
    view_folder: &Path,
    (intrinsics, object): (&Intrinsics, &RayCaster),
    bar: &BarSpec,
    (asked, asked_sigma_m, centre): ([f64; 3], [f64; 3], Point3<f64>),
    bar_found: &mut dyn FnMut(&BarPlace),
) -> Result<([f64; 3], LightFix), String> {
    let result = silhouette
        .registration
        .as_ref()
        .and_then(|r| r.result.as_ref())
        .ok_or("the silhouette has no registration to place the bar's camera")?;
    let read = |folder: &Path| {
        let path = folder.join("hdr.exr");
        LinearImage::read_exr(&path).map_err(|e| format!("{}: {e}", path.display()))
    };
    let (mut flash, mut lamp) = (read(silhouette_folder)?, read(view_folder)?);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_fn(|i, j| result.r[i][j]));
    let object_to_camera = Isometry3::from_parts(
        Translation3::from(Vector3::from(result.t)),
        UnitQuaternion::from_rotation_matrix(&rotation),
    );
    let camera = Camera {
        intrinsics: *intrinsics,
        world_to_camera: object_to_camera,
    };
    let margin = (MASK_MARGIN * f64::from(intrinsics.width)).ceil() as i64;
    for (x, y) in object_pixels(&camera, object, margin) {
        flash.set(x, y, [0.0; 3]);
        lamp.set(x, y, [0.0; 3]);
    }
    let options = CalibrationOptions {
        region: None,
        flash_position: Point3::origin(),
        world_to_camera: Some(object_to_camera),
    };
    let found = find_bar(&flash, intrinsics, bar, &options).map_err(|e| e.to_string())?;
    bar_found(&BarPlace {
        centres: found
            .bar
            .centres()
            .iter()
            .map(|c| object_to_camera.inverse_transform_point(c))
            .collect(),
        radius: found.bar.radius,
    });
    let fit = calibrate_lamp(found, &lamp, intrinsics, &options).map_err(|e| e.to_string())?;
    let measured = fit
        .lamp
        .position_world
        .unwrap_or_else(|| object_to_camera.inverse_transform_point(&fit.lamp.position_camera));
    let to_object = object_to_camera.rotation.to_rotation_matrix().inverse();
    let measured_covariance =
        to_object.matrix() * fit.lamp.covariance_camera * to_object.matrix().transpose()
            + angular_covariance(&(measured - centre), REGISTRATION_SIGMA_DEG.to_radians());
    if fit.lamp.confidence < MIN_CONFIDENCE {
        return Err(format!(
            "the highlights do not agree with one bar and one lamp (confidence {:.2}, {:.2} px)",
            fit.lamp.confidence, fit.lamp.reprojection_rms_px
        ));
    }
    let asked = Point3::from(asked);
    let asked_covariance = Matrix3::from_diagonal(&Vector3::from(asked_sigma_m.map(|s| s * s)));
    let disagreement = chi2_apart(
        (&measured, &measured_covariance),
        (&asked, &asked_covariance),
    );
    if disagreement > MAX_DISAGREEMENT_CHI2 {
        return Err(format!(
            "the lamp found from the bar is {:.0} mm from where it was asked to go, {:.1} σ: one \
             of them is wrong",
            1e3 * (measured - asked).norm(),
            disagreement.sqrt()
        ));
    }
    let (position, covariance) = fuse(
        (&measured, &measured_covariance),
        (&asked, &asked_covariance),
    );
    let fix = LightFix {
        spheres: fit.lamp_highlights.iter().flatten().count(),
        residual_m: fit.lamp.residual_m,
        reprojection_rms_px: fit.lamp.reprojection_rms_px,
        confidence: fit.lamp.confidence,
        sigma_m: std::array::from_fn(|k| covariance[(k, k)].max(0.0).sqrt()),
    };
    Ok((position.coords.into(), fix))
}

/// Pixels where `camera` sees `object`, grown by `margin` pixels.
fn object_pixels(camera: &Camera, object: &RayCaster, margin: i64) -> Vec<(u32, u32)> {
    let (width, height) = (camera.intrinsics.width, camera.intrinsics.height);
    let seen: Vec<bool> = (0..height)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..width).map(move |x| {
                let ray = camera.ray(&Point2::new(f64::from(x) + 0.5, f64::from(y) + 0.5));
                object.occluded(&ray, f64::INFINITY)
            })
        })
        .collect();
    let at = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && x < i64::from(width)
            && y < i64::from(height)
            && seen[(y * i64::from(width) + x) as usize]
    };
    let mut pixels = Vec::new();
    for y in 0..i64::from(height) {
        for x in 0..i64::from(width) {
            let near = (-margin..=margin).any(|dy| {
                (-margin..=margin)
                    .any(|dx| dx * dx + dy * dy <= margin * margin && at(x + dx, y + dy))
            });
            if near {
                pixels.push((x as u32, y as u32));
            }
        }
    }
    pixels
}

/// Squared Mahalanobis distance between two estimates of one point under the sum of their
/// covariances; 0 where a covariance is not finite (an estimate that says nothing disagrees with
/// nothing), infinite where the sum cannot be inverted.
fn chi2_apart(
    (a, a_cov): (&Point3<f64>, &Matrix3<f64>),
    (b, b_cov): (&Point3<f64>, &Matrix3<f64>),
) -> f64 {
    if !a_cov.iter().chain(b_cov.iter()).all(|v| v.is_finite()) {
        return 0.0;
    }
    let d = a - b;
    (a_cov + b_cov)
        .try_inverse()
        .filter(|inverse| inverse.iter().all(|v| v.is_finite()))
        .map_or(f64::INFINITY, |inverse| (d.transpose() * inverse * d)[0])
}

/// Two estimates of one point combined by their inverse covariances; the second alone where
/// the first's covariance cannot be inverted.
fn fuse(
    (a, a_cov): (&Point3<f64>, &Matrix3<f64>),
    (b, b_cov): (&Point3<f64>, &Matrix3<f64>),
) -> (Point3<f64>, Matrix3<f64>) {
    if !a_cov.iter().all(|v| v.is_finite()) {
        return (*b, *b_cov);
    }
    let (Some(a_info), Some(b_info)) = (a_cov.try_inverse(), b_cov.try_inverse()) else {
        return (*b, *b_cov);
    };
    let Some(covariance) = (a_info + b_info).try_inverse() else {
        return (*b, *b_cov);
    };
    let position = covariance * (a_info * a.coords + b_info * b.coords);
    (Point3::from(position), covariance)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fusing_keeps_the_sharp_directions_of_each_estimate() {
        // Measured: sharp across (x, y), loose along z; asked: 0.1 m everywhere.
        let measured = Point3::new(0.0, 0.0, 2.0);
        let measured_cov = Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1.0));
        let asked = Point3::new(0.05, 0.05, 1.0);
        let asked_cov = Matrix3::from_diagonal_element(0.01);
        let (p, cov) = fuse((&measured, &measured_cov), (&asked, &asked_cov));
        assert!(p.x.abs() < 1e-3 && p.y.abs() < 1e-3, "{p}");
        assert!((p.z - 1.0).abs() < 0.02, "{p}");
        assert!(cov[(2, 2)] < 0.01 && cov[(0, 0)] < 1e-6);
        // Apart by 10 σ along x (σ² 0.01 + 0.01 m²): far past the gate; 1 σ is within it.
        let each = Matrix3::from_diagonal_element(0.01);
        let origin = Point3::origin();
        let far = Point3::new(10.0 * 0.02f64.sqrt(), 0.0, 0.0);
        let apart = chi2_apart((&far, &each), (&origin, &each));
        assert!(
            (apart - 100.0).abs() < 1e-9 && apart > MAX_DISAGREEMENT_CHI2,
            "{apart}"
        );
        let near = Point3::new(0.02f64.sqrt(), 0.0, 0.0);
        assert!(chi2_apart((&near, &each), (&origin, &each)) < MAX_DISAGREEMENT_CHI2);
        let unknown = Matrix3::from_diagonal_element(f64::INFINITY);
        assert_eq!(chi2_apart((&far, &unknown), (&origin, &each)), 0.0);
        // An infinite covariance leaves the asked position.
        let infinite = Matrix3::from_diagonal_element(f64::INFINITY);
        let (p, _) = fuse((&measured, &infinite), (&asked, &asked_cov));
        assert!((p - asked).norm() < 1e-9, "{p}");
    }
}
