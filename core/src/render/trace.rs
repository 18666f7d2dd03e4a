//! Following one ray: the nearest surface it meets (object or prop), the lights it sees after a
//! mirror, and the radiance coming back along it.

use crate::geometry::{Ray, SurfacePoint};
use crate::render::props::{PropHit, sphere_hit};
use crate::render::renderer::RenderOptions;
use crate::render::scene::{PointLight, Scene, SceneObject};

/// Smallest offset of a ray leaving a surface, in metres (props are analytic, in f64).
const MIN_EPSILON: f64 = 1e-9;

/// Radiance arriving along one ray (towards its origin).
pub fn trace(scene: &Scene, ray: &Ray, lights: &[PointLight], options: &RenderOptions) -> [f64; 3] {
    match ray.direction.try_normalize(0.0) {
        Some(direction) => Tracer {
            scene,
            lights,
            options,
        }
        .radiance(&Ray::new(ray.origin, direction), false),
        None => [0.0; 3],
    }
}

/// What a ray met first.
enum Surface<'a> {
    /// The object; the point is in object coordinates.
    Object(&'a SceneObject, SurfacePoint),
    Prop(PropHit),
}

/// A scene under its lights, as every ray of one render sees it.
pub(super) struct Tracer<'a> {
    pub(super) scene: &'a Scene,
    pub(super) lights: &'a [PointLight],
    pub(super) options: &'a RenderOptions,
}

impl Tracer<'_> {
    /// Radiance along a unit-direction ray; `reflected` rays come off a mirror and see lights.
    pub(super) fn radiance(&self, ray: &Ray, reflected: bool) -> [f64; 3] {
        let hit = self.nearest(ray, f64::INFINITY);
        if reflected {
            let t_max = hit.as_ref().map_or(f64::INFINITY, |(t, _)| *t);
            if let Some(light) = self.light_seen(ray, t_max) {
                let area = std::f64::consts::PI * light.radius * light.radius;
                return light.intensity.map(|i| i / area);
            }
        }
        match hit {
            None => self.scene.background.radiance(),
            Some((_, Surface::Object(object, point))) => {
                self.shade_object(object, &point, &-ray.direction)
            }
            Some((_, Surface::Prop(hit))) => self.shade_prop(&hit, ray, reflected),
        }
    }

    /// The nearest surface with t in (0, t_max], and its t.
    fn nearest(&self, ray: &Ray, t_max: f64) -> Option<(f64, Surface<'_>)> {
        let mut best: Option<(f64, Surface)> = None;
        if let Some(object) = &self.scene.object {
            let local = to_object(object, ray);
            if let Some(hit) = object.caster.closest_hit(&local, t_max) {
                best = Some((
                    hit.t,
                    Surface::Object(
                        object,
                        object.mesh.surface_point(hit.triangle, hit.barycentric),
                    ),
                ));
            }
        }
        for prop in &self.scene.props {
            let limit = best.as_ref().map_or(t_max, |(t, _)| *t);
            if let Some(hit) = prop.intersect(ray, 0.0, limit) {
                best = Some((hit.t, Surface::Prop(hit)));
            }
        }
        best
    }

    /// The nearest light whose sphere the ray meets before `t_max`.
    fn light_seen(&self, ray: &Ray, t_max: f64) -> Option<&PointLight> {
        self.lights
            .iter()
            .filter(|l| l.radius > 0.0)
            .filter_map(|l| sphere_hit(&l.position, l.radius, ray, 0.0, t_max).map(|t| (t, l)))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, l)| l)
    }

    /// How far a ray leaving a surface starts from it, against hitting that surface again.
    pub(super) fn epsilon(&self) -> f64 {
        self.scene
            .object
            .as_ref()
            .map_or(MIN_EPSILON, |o| o.caster.epsilon().max(MIN_EPSILON))
    }
}

/// The ray in the object's coordinates (same t: the transform is rigid).
pub(super) fn to_object(object: &SceneObject, ray: &Ray) -> Ray {
    let inverse = object.object_to_world.inverse();
    Ray::new(inverse * ray.origin, inverse.rotation * ray.direction)
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use nalgebra::{Isometry3, Point3, Vector3};

    use super::*;
    use crate::geometry::Mesh;
    use crate::render::fixtures::{SHADOWS, close, light, object, square};
    use crate::render::props::Prop;
    use crate::render::scene::Background;

    #[test]
    fn mirror_sphere_shows_the_light_where_the_reflection_predicts() {
        // Camera and light symmetric about the x-z plane: the highlight is at (R, 0, 0).
        let (radius, big) = (0.05, 1.5);
        let sphere = Prop::MirrorSphere {
            centre: Point3::origin(),
            radius,
            reflectance: 0.6,
        };
        let scene = Scene {
            object: None,
            props: vec![sphere],
            background: Background::BlackFelt,
        };
        let alpha = 0.4f64;
        let eye = Point3::new(big * alpha.cos(), big * alpha.sin(), 0.0);
        let lamp = PointLight {
            position: Point3::new(eye.x, -eye.y, 0.0),
            intensity: [3.0, 2.0, 1.0],
            radius: 0.005,
        };
        let toward = |p: Point3<f64>| Ray::new(eye, p - eye);
        let highlight = trace(
            &scene,
            &toward(Point3::new(radius, 0.0, 0.0)),
            &[lamp],
            &SHADOWS,
        );
        let area = PI * 0.005 * 0.005;
        assert!(
            close(
                highlight,
                [0.6 * 3.0 / area, 0.6 * 2.0 / area, 0.6 / area],
                1e-12
            ),
            "{highlight:?}"
        );
        // A few degrees around the sphere the reflection misses the light: black felt.
        for angle in [0.1f64, -0.1] {
            let off = Point3::new(radius * angle.cos(), 0.0, radius * angle.sin());
            assert_eq!(trace(&scene, &toward(off), &[lamp], &SHADOWS), [0.0; 3]);
        }
        // The camera never sees the light itself.
        assert_eq!(
            trace(
                &scene,
                &Ray::new(eye, lamp.position - eye),
                &[lamp],
                &SHADOWS
            ),
            [0.0; 3]
        );
    }

    #[test]
    fn rays_meet_the_nearest_of_object_and_props() {
        // A floor square of the object at z = 0, a gray card facing up at z = 0.1 over half of it.
        let (positions, triangles) = square(0.2, 0.0);
        let card = Prop::GrayCard {
            card_to_world: Isometry3::translation(0.1, 0.0, 0.1),
            width: 0.2,
            height: 0.4,
            albedo: 0.5,
        };
        let scene = Scene {
            object: Some(object(
                Mesh::new(positions, triangles).unwrap(),
                Isometry3::identity(),
            )),
            props: vec![card],
            background: Background::BlackFelt,
        };
        let lamp = light([0.0, 0.0, 1.0], 1.0);
        let down = |x: f64| Ray::new(Point3::new(x, 0.0, 0.5), -Vector3::z());
        let tracer = Tracer {
            scene: &scene,
            lights: &[lamp],
            options: &SHADOWS,
        };
        let seen = |x: f64| tracer.nearest(&down(x), f64::INFINITY);
        assert!(matches!(seen(-0.1), Some((t, Surface::Object(..))) if (t - 0.5).abs() < 1e-9));
        assert!(matches!(seen(0.1), Some((t, Surface::Prop(..))) if (t - 0.4).abs() < 1e-12));
        assert!(seen(0.5).is_none());
        // Only rays coming off a mirror see a light; a ray of zero length sees nothing.
        let at_lamp = Ray::new(Point3::new(0.0, 0.5, 1.0), -Vector3::y());
        assert!(tracer.light_seen(&at_lamp, f64::INFINITY).is_some());
        assert_eq!(trace(&scene, &at_lamp, &[lamp], &SHADOWS), [0.0; 3]);
        let card_lit = 0.5 / PI * (0.9 / 0.82f64.sqrt()) / 0.82;
        assert!(close(
            trace(&scene, &down(0.1), &[lamp], &SHADOWS),
            [card_lit; 3],
            1e-9
        ));
        let zero = Ray::new(Point3::new(0.0, 0.0, 0.5), Vector3::zeros());
        assert_eq!(trace(&scene, &zero, &[lamp], &SHADOWS), [0.0; 3]);
    }
}
