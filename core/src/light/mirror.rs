//! Optics of one mirror sphere: where a camera ray meets it, where it sends the ray, and the
//! specular point through which a light appears to a viewer.

use nalgebra::{Point3, Vector3};

use crate::geometry::Ray;
use crate::render::props::sphere_hit;

/// Bisection steps for the specular point: the bracket is at most π, so 60 halvings reach the
/// rounding of f64.
const BISECTION_STEPS: usize = 60;

/// A camera ray reflected off a sphere: the point it met and the direction it leaves in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reflection {
    pub point: Point3<f64>,
    /// Unit outward normal at `point`.
    pub normal: Vector3<f64>,
    /// Unit direction of the reflected ray.
    pub direction: Vector3<f64>,
}

/// The first reflection of `ray` off the sphere (`centre`, `radius`); None where it misses.
pub fn reflect(ray: &Ray, centre: &Point3<f64>, radius: f64) -> Option<Reflection> {
    let direction = ray.direction.try_normalize(0.0)?;
    let unit = Ray::new(ray.origin, direction);
    let t = sphere_hit(centre, radius, &unit, 0.0, f64::INFINITY)?;
    let point = unit.at(t);
    let normal = (point - centre).try_normalize(0.0)?;
    Some(Reflection {
        point,
        normal,
        direction: direction - normal * (2.0 * direction.dot(&normal)),
    })
}

/// The point on the sphere where `eye` sees `light` mirrored: its normal bisects the directions
/// to both. None when either is inside the sphere or the light is straight behind it.
pub fn specular_point(
    centre: &Point3<f64>,
    radius: f64,
    eye: &Point3<f64>,
    light: &Point3<f64>,
) -> Option<Point3<f64>> {
    let (to_eye, to_light) = (eye - centre, light - centre);
    if to_eye.norm() <= radius || to_light.norm() <= radius {
        return None;
    }
    let a = to_eye.normalize();
    let b = to_light.normalize();
    // The normal turns from `a` towards `b` in their plane; with both along one line it is `a`.
    let Some(e2) = (b - a * a.dot(&b)).try_normalize(1e-15) else {
        return (a.dot(&b) > 0.0).then(|| centre + a * radius);
    };
    let gamma = a.dot(&b).clamp(-1.0, 1.0).acos();
    if gamma >= std::f64::consts::PI - 1e-12 {
        return None;
    }
    let normal = |theta: f64| a * theta.cos() + e2 * theta.sin();
    // Positive while the normal is short of the bisector of the unit directions to eye and light.
    let side = |theta: f64| {
        let n = normal(theta);
        let x = centre + n * radius;
        let bisector = (eye - x).normalize() + (light - x).normalize();
        bisector.dot(&(e2 * theta.cos() - a * theta.sin()))
    };
    let (mut low, mut high) = (0.0, gamma);
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (low + high);
        if side(mid) > 0.0 {
            low = mid;
        } else {
            high = mid;
        }
    }
    Some(centre + normal(0.5 * (low + high)) * radius)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflection_off_the_specular_point_reaches_the_light() {
        let centre = Point3::new(0.05, -0.02, 0.8);
        let radius = 0.02;
        let eye = Point3::origin();
        for light in [
            Point3::new(1.0, -0.5, 0.3),
            Point3::new(-0.4, 0.9, -0.2),
            Point3::new(0.0, 0.0, -1.5),
            Point3::new(0.05, -0.02, -0.4),
        ] {
            let x = specular_point(&centre, radius, &eye, &light).unwrap();
            assert!(((x - centre).norm() - radius).abs() < 1e-15);
            let r = reflect(&Ray::new(eye, x - eye), &centre, radius).unwrap();
            assert!((r.point - x).norm() < 1e-12, "{} vs {x}", r.point);
            let miss = (light - r.point).cross(&r.direction).norm();
            assert!(miss < 1e-10, "reflected ray passes {miss} m from {light}");
            assert!((light - r.point).dot(&r.direction) > 0.0);
        }
        // A light at the eye is seen where the normal points at the eye.
        let x = specular_point(&centre, radius, &eye, &eye).unwrap();
        assert!((x - (centre - centre.coords.normalize() * radius)).norm() < 1e-15);
        // Straight behind the sphere, or inside it: not seen.
        let behind = centre + centre.coords.normalize();
        assert!(specular_point(&centre, radius, &eye, &behind).is_none());
        assert!(specular_point(&centre, radius, &eye, &(centre + Vector3::x() * 0.01)).is_none());
    }

    #[test]
    fn reflect_mirrors_about_the_normal_and_misses_beside_the_sphere() {
        let centre = Point3::new(0.0, 0.0, 2.0);
        let ray = Ray::new(Point3::origin(), Vector3::new(0.0, 0.3, 2.0));
        let r = reflect(&ray, &centre, 0.5).unwrap();
        let d = ray.direction.normalize();
        assert!((r.direction.dot(&r.normal) + d.dot(&r.normal)).abs() < 1e-15);
        assert!((r.direction.norm() - 1.0).abs() < 1e-15);
        assert!(r.normal.cross(&(r.direction - d)).norm() < 1e-12);
        assert!(
            reflect(
                &Ray::new(Point3::origin(), Vector3::new(0.0, 1.0, 2.0)),
                &centre,
                0.5
            )
            .is_none()
        );
    }
}
