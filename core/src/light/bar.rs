//! The bar's pose from the ring-flash highlights (seed eqs. 6.1–6.2): centres p_i = p_0 + i·d
//! on the rays through the highlights, |d| the known spacing.
//!
//! A flash on the centre of projection is seen where the sphere's normal points back at the
//! camera, so its highlight is the image of the centre itself; a flash elsewhere is handled by
//! predicting the specular point of each sphere, which needs the radius.

use nalgebra::{DMatrix, DVector, Point2, Point3, SymmetricEigen, Vector3};

use crate::camera::Intrinsics;
use crate::light::mirror::specular_point;
use crate::light::solve::levenberg_marquardt;
use crate::light::{BAR_SPHERES, BarSpec, Disc, LightError};

/// Outlines searched for lamp highlights: the projected radius times this, plus a margin.
const OUTLINE_SCALE: f64 = 1.25;
const OUTLINE_MARGIN_PX: f64 = 2.0;

/// The bar in camera coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct BarFit {
    /// Centre of sphere 0.
    pub start: Point3<f64>,
    /// From one centre to the next; its length is the spacing.
    pub step: Vector3<f64>,
    pub radius: f64,
    /// Root mean square distance of the predicted flash highlights from the measured ones, px.
    pub reprojection_rms_px: f64,
}

impl BarFit {
    /// The six centres in camera coordinates.
    pub fn centres(&self) -> Vec<Point3<f64>> {
        (0..BAR_SPHERES)
            .map(|i| self.start + self.step * i as f64)
            .collect()
    }

    /// Where to look for each sphere's highlights: a disc a little larger than its outline.
    pub fn outlines(&self, intrinsics: &Intrinsics) -> Vec<Disc> {
        let focal = intrinsics.fx.max(intrinsics.fy);
        self.centres()
            .iter()
            .filter_map(|c| {
                let centre = intrinsics.project(c)?;
                let tangent = self.radius
                    / (c.coords.norm_squared() - self.radius.powi(2))
                        .max(0.0)
                        .sqrt();
                Some(Disc {
                    centre,
                    radius: OUTLINE_SCALE * focal * tangent + OUTLINE_MARGIN_PX,
                })
            })
            .collect()
    }
}

/// Triangulate the bar from its six flash highlights (ordered along it) lit by a flash at
/// `flash` in camera coordinates: a linear solution refined by Levenberg–Marquardt on the
/// highlights' reprojection error.
pub fn triangulate_bar(
    intrinsics: &Intrinsics,
    highlights: &[Point2<f64>],
    bar: &BarSpec,
    flash: &Point3<f64>,
) -> Result<BarFit, LightError> {
    bar.validate()?;
    if highlights.len() != BAR_SPHERES {
        return Err(LightError::TooFewHighlights {
            shot: crate::light::Shot::Flash,
            found: highlights.len(),
        });
    }
    let rays: Vec<Vector3<f64>> = highlights.iter().map(|p| intrinsics.unproject(p)).collect();
    let (start, step) = linear_bar(&rays, bar.spacing)?;
    let axis = step.normalize();
    let e1 = axis.cross(&pick_perpendicular(&axis)).normalize();
    let e2 = axis.cross(&e1);
    let direction = |p: &DVector<f64>| (axis + e1 * p[3] + e2 * p[4]).normalize() * bar.spacing;
    let origin = Point3::origin();
    let residuals = |p: &DVector<f64>| {
        let (p0, d) = (Point3::new(p[0], p[1], p[2]), direction(p));
        let mut r = DVector::zeros(2 * BAR_SPHERES);
        for (i, measured) in highlights.iter().enumerate() {
            let x = specular_point(&(p0 + d * i as f64), bar.radius, &origin, flash)?;
            let predicted = intrinsics.project(&x)?;
            r[2 * i] = predicted.x - measured.x;
            r[2 * i + 1] = predicted.y - measured.y;
        }
        Some(r)
    };
    let distance = start.coords.norm();
    let fit = levenberg_marquardt(
        DVector::from_vec(vec![start.x, start.y, start.z, 0.0, 0.0]),
        &DVector::from_vec(vec![distance, distance, distance, 1.0, 1.0]),
        residuals,
    )
    .ok_or(LightError::Degenerate {
        what: "bar",
        reason: "the linear solution puts spheres behind the camera",
    })?;
    let p = &fit.parameters;
    Ok(BarFit {
        start: Point3::new(p[0], p[1], p[2]),
        step: direction(p),
        radius: bar.radius,
        reprojection_rms_px: (fit.residuals.norm_squared() / BAR_SPHERES as f64).sqrt(),
    })
}

/// Depths n_i and step d solving n_i·r_i = n_0·r_0 + i·d in least squares (the smallest
/// eigenvector of the normal matrix), scaled so |d| = spacing; returns (p_0, d).
fn linear_bar(
    rays: &[Vector3<f64>],
    spacing: f64,
) -> Result<(Point3<f64>, Vector3<f64>), LightError> {
    let n = rays.len();
    let mut a = DMatrix::zeros(3 * (n - 1), n + 3);
    for i in 1..n {
        for c in 0..3 {
            let row = 3 * (i - 1) + c;
            a[(row, i)] = rays[i][c];
            a[(row, 0)] = -rays[0][c];
            a[(row, n + c)] = -(i as f64);
        }
    }
    let eigen = SymmetricEigen::new(a.transpose() * &a);
    let smallest = eigen.eigenvalues.imin();
    let z = eigen.eigenvectors.column(smallest);
    let d = Vector3::new(z[n], z[n + 1], z[n + 2]);
    let sign = if z.rows(0, n).sum() < 0.0 { -1.0 } else { 1.0 };
    let scale = sign * spacing / d.norm();
    if !scale.is_finite() || (0..n).any(|i| z[i] * sign <= 0.0) {
        return Err(LightError::Degenerate {
            what: "bar",
            reason: "the highlights do not fit evenly spaced spheres in front of the camera",
        });
    }
    Ok((Point3::from(rays[0] * (z[0] * scale)), d * scale))
}

/// A unit vector not parallel to `v`.
fn pick_perpendicular(v: &Vector3<f64>) -> Vector3<f64> {
    if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::camera::Distortion;

    /// A 1000×660 camera of 35° with barrel distortion and a bar 0.8 m before it, turned and
    /// tilted: spheres of 2 cm, 6 cm apart.
    pub(crate) fn camera_and_bar() -> (Intrinsics, BarFit) {
        let intrinsics = Intrinsics {
            distortion: Distortion {
                k1: -0.03,
                p1: 1e-3,
                ..Distortion::default()
            },
            ..Intrinsics::from_fov(1000, 660, 35f64.to_radians())
        };
        let bar = BarFit {
            start: Point3::new(-0.16, 0.03, 0.8),
            step: Vector3::new(0.9, 0.1, 0.3).normalize() * 0.06,
            radius: 0.02,
            reprojection_rms_px: 0.0,
        };
        (intrinsics, bar)
    }

    const SPEC: BarSpec = BarSpec {
        spacing: 0.06,
        radius: 0.02,
    };

    fn check(fit: &BarFit, truth: &BarFit, tolerance: f64) {
        for (got, want) in fit.centres().iter().zip(truth.centres()) {
            assert!((got - want).norm() < tolerance, "{got} vs {want}");
        }
    }

    #[test]
    fn flash_highlights_at_the_centres_give_the_bar_back() {
        let (intrinsics, truth) = camera_and_bar();
        let pixels: Vec<Point2<f64>> = truth
            .centres()
            .iter()
            .map(|c| intrinsics.project(c).unwrap())
            .collect();
        let fit = triangulate_bar(&intrinsics, &pixels, &SPEC, &Point3::origin()).unwrap();
        check(&fit, &truth, 1e-9);
        assert!(fit.reprojection_rms_px < 1e-9);
        assert!(((fit.step.norm() - 0.06) / 0.06).abs() < 1e-12);
        // A tenth of a pixel on one highlight moves the centres by well under a millimetre.
        let mut nudged = pixels.clone();
        nudged[2].x += 0.1;
        let fit = triangulate_bar(&intrinsics, &nudged, &SPEC, &Point3::origin()).unwrap();
        check(&fit, &truth, 1e-3);
        assert!(fit.reprojection_rms_px > 0.01);
    }

    /// A flash beside the lens makes highlights off the centres' images; modelled through the
    /// specular points the bar comes back exactly, taken for a flash on the lens it does not.
    #[test]
    fn a_flash_off_the_centre_of_projection_is_modelled() {
        let (intrinsics, truth) = camera_and_bar();
        let flash = Point3::new(0.0, -0.08, 0.05);
        let pixels: Vec<Point2<f64>> = truth
            .centres()
            .iter()
            .map(|c| {
                let x = specular_point(c, truth.radius, &Point3::origin(), &flash).unwrap();
                intrinsics.project(&x).unwrap()
            })
            .collect();
        check(
            &triangulate_bar(&intrinsics, &pixels, &SPEC, &flash).unwrap(),
            &truth,
            1e-9,
        );
        let naive = triangulate_bar(&intrinsics, &pixels, &SPEC, &Point3::origin()).unwrap();
        let off = (naive.start - truth.start).norm();
        assert!(off > 5e-4, "{off}");
    }

    #[test]
    fn bad_bars_and_highlight_counts_are_refused_and_bad_fits_reported() {
        let (intrinsics, truth) = camera_and_bar();
        let pixels: Vec<Point2<f64>> = truth
            .centres()
            .iter()
            .map(|c| intrinsics.project(c).unwrap())
            .collect();
        let origin = Point3::origin();
        let bad = |spacing, radius| {
            triangulate_bar(&intrinsics, &pixels, &BarSpec { spacing, radius }, &origin)
                .unwrap_err()
        };
        assert_eq!(
            bad(-0.06, 0.02),
            LightError::InvalidBar {
                field: "spacing",
                value: -0.06
            }
        );
        assert!(matches!(
            bad(0.06, f64::NAN),
            LightError::InvalidBar {
                field: "radius",
                ..
            }
        ));
        assert!(bad(0.03, 0.02).to_string().contains("sphere diameter"));
        let err = triangulate_bar(&intrinsics, &pixels[..4], &SPEC, &origin).unwrap_err();
        assert!(
            matches!(err, LightError::TooFewHighlights { found: 4, .. }),
            "{err}"
        );
        // Highlights out of order fit no bar: the fit says so.
        let mut swapped = pixels.clone();
        swapped.swap(1, 2);
        let fit = triangulate_bar(&intrinsics, &swapped, &SPEC, &origin).unwrap();
        assert!(fit.reprojection_rms_px > 1.0, "{fit:?}");
    }
}
