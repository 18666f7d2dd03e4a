//! Shading the calibration props: Lambertian cards and boards lit directly, mirror spheres
//! reflecting one bounce.

use crate::geometry::Ray;
use crate::render::props::{PropHit, PropSurface};
use crate::render::trace::Tracer;

impl Tracer<'_> {
    /// Radiance leaving a prop towards the ray's origin; a mirror seen in a mirror is black.
    pub(super) fn shade_prop(&self, hit: &PropHit, ray: &Ray, reflected: bool) -> [f64; 3] {
        let (position, normal) = (hit.position, hit.normal);
        match hit.surface {
            PropSurface::Lambertian { albedo } => {
                let f = albedo / std::f64::consts::PI;
                self.direct(&position, &normal, &normal, &-ray.direction, |_| [f; 3])
            }
            PropSurface::Mirror { reflectance } => {
                if reflected {
                    return [0.0; 3];
                }
                let d = ray.direction;
                let mirrored = Ray::new(
                    position + normal * self.epsilon(),
                    d - normal * (2.0 * d.dot(&normal)),
                );
                self.radiance(&mirrored, true).map(|l| l * reflectance)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use nalgebra::{Isometry3, Point3, Vector3};

    use crate::geometry::Ray;
    use crate::render::fixtures::{SHADOWS, close, light};
    use crate::render::props::Prop;
    use crate::render::renderer::trace;
    use crate::render::scene::{Background, Scene};

    #[test]
    fn mirrors_reflect_lit_props_and_the_backdrop() {
        let card = Prop::GrayCard {
            card_to_world: Isometry3::translation(0.0, 0.0, 1.0)
                * Isometry3::rotation(Vector3::x() * PI),
            width: 0.4,
            height: 0.4,
            albedo: 0.18,
        };
        let sphere = Prop::MirrorSphere {
            centre: Point3::origin(),
            radius: 0.1,
            reflectance: 0.5,
        };
        let backdrop = [0.25, 0.5, 1.0];
        let scene = Scene {
            object: None,
            props: vec![card, sphere],
            background: Background::LitBackdrop { radiance: backdrop },
        };
        let lamp = light([0.0, 0.3, 0.5], 1.0);
        // Straight down onto the sphere's top: reflected up to the card's centre (facing down).
        let ray = Ray::new(Point3::new(0.0, 0.0, 0.5), -Vector3::z());
        let d = lamp.position - Point3::new(0.0, 0.0, 1.0);
        let on_card = 0.18 / PI * (-d.z / d.norm()) / d.norm_squared();
        assert!(close(
            trace(&scene, &ray, &[lamp], &SHADOWS),
            [0.5 * on_card; 3],
            1e-9
        ));
        // A ray missing everything sees the backdrop, also in the mirror.
        assert_eq!(
            trace(
                &scene,
                &Ray::new(Point3::new(3.0, 0.0, 0.0), Vector3::x()),
                &[lamp],
                &SHADOWS
            ),
            backdrop
        );
        let side = Ray::new(Point3::new(0.0, -1.0, 0.0), Vector3::y());
        assert!(close(
            trace(&scene, &side, &[lamp], &SHADOWS),
            backdrop.map(|b| 0.5 * b),
            1e-12
        ));
    }

    #[test]
    fn checkerboard_squares_are_lambertian() {
        let board = Prop::Checkerboard {
            board_to_world: Isometry3::identity(),
            columns: 2,
            rows: 2,
            square: 0.1,
            dark: 0.1,
            light: 0.9,
        };
        let scene = Scene {
            object: None,
            props: vec![board],
            background: Background::BlackFelt,
        };
        let lamp = light([0.1, 0.1, 0.5], 1.0);
        for (x, albedo) in [(0.05, 0.1), (0.15, 0.9)] {
            let p = Point3::new(x, 0.05, 0.0);
            let d = lamp.position - p;
            let expected = albedo / PI * (d.z / d.norm()) / d.norm_squared();
            let got = trace(
                &scene,
                &Ray::new(Point3::new(x, 0.05, 1.0), -Vector3::z()),
                &[lamp],
                &SHADOWS,
            );
            assert!(close(got, [expected; 3], 1e-12), "{got:?} vs {expected}");
        }
        // Seen from behind, a board is black.
        let below = trace(
            &scene,
            &Ray::new(Point3::new(0.05, 0.05, -1.0), Vector3::z()),
            &[lamp],
            &SHADOWS,
        );
        assert_eq!(below, [0.0; 3]);
    }
}
