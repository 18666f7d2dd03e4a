//! Shading a surface point by direct light: Σ f·I·cosθ/d² over the lights it sees, with hard
//! shadows cast by the object and the props.

use nalgebra::{Point3, Vector3};

use crate::geometry::{Ray, SurfacePoint};
use crate::render::scene::SceneObject;
use crate::render::trace::{Tracer, to_object};

impl Tracer<'_> {
    /// Radiance leaving the object's point (object coordinates) towards the viewer (world).
    pub(super) fn shade_object(
        &self,
        object: &SceneObject,
        point: &SurfacePoint,
        to_viewer: &Vector3<f64>,
    ) -> [f64; 3] {
        let rotation = object.object_to_world.rotation;
        let brdf = object.brdf.brdf_at(point);
        let position = object.object_to_world * point.position;
        let geometric = rotation * point.geometric_normal;
        let shading = rotation * object.brdf.normal_at(point);
        let normal = if shading.dot(to_viewer) > 0.0 {
            shading
        } else {
            geometric
        };
        self.direct(&position, &geometric, &normal, to_viewer, |l| {
            brdf.eval_world(l, to_viewer, &normal)
        })
    }

    /// Σ f·I·cosθ/d² over the unshadowed lights above the shading normal; 0 for a viewer below it.
    pub(super) fn direct(
        &self,
        position: &Point3<f64>,
        geometric: &Vector3<f64>,
        normal: &Vector3<f64>,
        to_viewer: &Vector3<f64>,
        brdf: impl Fn(&Vector3<f64>) -> [f64; 3],
    ) -> [f64; 3] {
        let mut sum = [0.0; 3];
        if normal.dot(to_viewer) <= 0.0 {
            return sum;
        }
        for light in self.lights {
            let offset = light.position - position;
            let d2 = offset.norm_squared();
            if d2 <= 0.0 || !d2.is_finite() {
                continue;
            }
            let distance = d2.sqrt();
            let to_light = offset / distance;
            let cos = normal.dot(&to_light);
            if cos <= 0.0
                || (self.options.shadows && self.shadowed(position, geometric, &to_light, distance))
            {
                continue;
            }
            let f = brdf(&to_light);
            (0..3).for_each(|c| sum[c] += f[c] * light.intensity[c] * cos / d2);
        }
        sum
    }

    /// Whether the object or a prop lies between the surface point and a light `distance` away.
    fn shadowed(
        &self,
        position: &Point3<f64>,
        geometric: &Vector3<f64>,
        to_light: &Vector3<f64>,
        distance: f64,
    ) -> bool {
        // Leave the surface on the light's side of its plane.
        let side = if geometric.dot(to_light) >= 0.0 {
            1.0
        } else {
            -1.0
        };
        let epsilon = self.epsilon();
        let ray = Ray::new(position + geometric * (side * epsilon), *to_light);
        let t_max = distance - 2.0 * epsilon;
        let by_object = self
            .scene
            .object
            .as_ref()
            .is_some_and(|o| o.caster.occluded(&to_object(o, &ray), t_max));
        by_object
            || self
                .scene
                .props
                .iter()
                .any(|p| p.intersect(&ray, 0.0, t_max).is_some())
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use nalgebra::{Isometry3, Point3, Vector3};

    use std::sync::Arc;

    use nalgebra::Point2;

    use crate::camera::{Camera, Intrinsics};
    use crate::geometry::{Mesh, Ray};
    use crate::objects::builtin;
    use crate::objects::figurine::STONE;
    use crate::render::fixtures::{ALBEDO, SHADOWS, close, light, object, square, uv_sphere};
    use crate::render::props::{Prop, sphere_hit};
    use crate::render::renderer::{RenderOptions, render, trace};
    use crate::render::scene::{Background, PointLight, Scene, SceneObject};

    #[test]
    fn lambertian_sphere_matches_the_analytic_point_light_radiance() {
        let (centre, r) = (Point3::new(0.0, 0.0, 0.1), 0.1);
        let mesh = uv_sphere([0.0, 0.0, 0.1], 0.1, 192, 96);
        // The turntable rotation must not matter for a sphere on the axis.
        let scene = Scene {
            object: Some(object(mesh, Isometry3::rotation(Vector3::z() * 0.7))),
            props: vec![],
            background: Background::BlackFelt,
        };
        let lamp = light([0.3, -0.4, 0.6], 2.0);
        let eye = Point3::new(0.8, 0.1, 0.3);
        let mut checked = 0;
        for i in -6..=6 {
            for j in -6..=6 {
                let target = centre + Vector3::new(0.0, f64::from(i), f64::from(j)) * 0.014;
                let ray = Ray::new(eye, (target - eye).normalize());
                let got = trace(&scene, &ray, &[lamp], &SHADOWS);
                // Independent: analytic sphere intersection and L = rho/π · I cosθ / d².
                let Some(t) = sphere_hit(&centre, r, &ray, 0.0, f64::INFINITY) else {
                    continue;
                };
                let p = ray.at(t);
                let n = (p - centre) / r;
                let to_light = lamp.position - p;
                let cos = n.dot(&to_light.normalize());
                if n.dot(&-ray.direction) < 0.5 || cos < 0.2 {
                    continue;
                }
                let expected = ALBEDO.map(|rho| rho / PI * 2.0 * cos / to_light.norm_squared());
                assert!(
                    close(got, expected, 2e-3),
                    "pixel ({i}, {j}): {got:?} vs {expected:?}"
                );
                checked += 1;
            }
        }
        assert!(checked > 40, "only {checked} points checked");
        // Points facing away from the light are black.
        let back = Ray::new(Point3::new(-0.8, 0.3, 0.0), Vector3::new(1.0, -0.3, 0.1));
        assert_eq!(trace(&scene, &back, &[lamp], &SHADOWS), [0.0; 3]);
    }

    #[test]
    fn blockers_between_light_and_surface_cast_hard_shadows() {
        // Object: a floor square and, above it, a small plate; turned 90° by the turntable.
        let (mut positions, mut triangles) = square(0.2, 0.0);
        let (plate, plate_triangles) = square(0.02, 0.05);
        positions.extend(plate.iter().map(|p| p + Vector3::new(0.1, 0.0, 0.0)));
        triangles.extend(plate_triangles.iter().map(|t| t.map(|i| i + 4)));
        let turn = Isometry3::rotation(Vector3::z() * (PI / 2.0));
        let sphere = Prop::MirrorSphere {
            centre: Point3::new(-0.1, 0.0, 0.05),
            radius: 0.02,
            reflectance: 0.6,
        };
        let scene = Scene {
            object: Some(object(Mesh::new(positions, triangles).unwrap(), turn)),
            props: vec![sphere],
            background: Background::BlackFelt,
        };
        let lamp = light([0.0, 0.0, 1.0], 1.0);
        let down = |x: f64, y: f64| Ray::new(Point3::new(x, y, 0.01), -Vector3::z());
        let no_shadows = RenderOptions {
            shadows: false,
            ..SHADOWS
        };
        // The plate sits at world (0, 0.1) after the turn; its shadow falls just beside it (the
        // camera ray starts below the plate); the sphere's shadow is under the sphere.
        for (x, y) in [(0.0, 0.105), (-0.1, 0.0)] {
            let p = Point3::new(x, y, 0.0);
            assert_eq!(
                trace(&scene, &down(x, y), &[lamp], &SHADOWS),
                [0.0; 3],
                "at {p:?}"
            );
            let d = lamp.position - p;
            let expected = ALBEDO.map(|rho| rho / PI * (d.z / d.norm()) / d.norm_squared());
            assert!(close(
                trace(&scene, &down(x, y), &[lamp], &no_shadows),
                expected,
                1e-9
            ));
        }
        // In the open: lit, exactly.
        let expected = ALBEDO.map(|rho| rho / PI / 1.0);
        assert!(close(
            trace(&scene, &down(0.0, 0.0), &[lamp], &SHADOWS),
            expected,
            1e-9
        ));
        // Where the plate would be without the turn: lit.
        assert!(trace(&scene, &down(0.1, 0.0), &[lamp], &SHADOWS)[0] > 0.0);
    }

    /// Issue: the figurine must show "concavities and self-shadowing". Under a lamp low to one
    /// side, over 2 % of the visible points facing the lamp (geometric and true normal) lie in
    /// shadows the figurine casts on itself, also off its base, and the render is black exactly
    /// there (measured: 14–36 % for these lamps).
    #[test]
    fn figurine_casts_shadows_on_itself_under_a_low_side_lamp() {
        let figurine = builtin("figurine").expect("figurine");
        let object = SceneObject::new(
            Arc::new(figurine.mesh.clone()),
            figurine.brdf.clone(),
            Isometry3::identity(),
        );
        let caster = object.caster.clone();
        let scene = Scene {
            object: Some(object),
            props: vec![],
            background: Background::BlackFelt,
        };
        let centre = figurine.mesh.bounds().centre();
        let elevation = 20f64.to_radians();
        let eye = centre + 0.8 * Vector3::new(elevation.cos(), 0.0, elevation.sin());
        let size = 160;
        let camera = Camera::look_at(
            Intrinsics::from_fov(size, size, 18f64.to_radians()),
            &eye,
            &centre,
            &Vector3::z(),
        );
        let unshadowed = RenderOptions {
            shadows: false,
            ..SHADOWS
        };
        for (azimuth_deg, elevation_deg) in [
            (90.0, 15.0),
            (-90.0, 15.0),
            (60.0, 8.0),
            (-130.0, 10.0),
            (150.0, 20.0),
        ] {
            let (azimuth, elevation) =
                (f64::to_radians(azimuth_deg), f64::to_radians(elevation_deg));
            let lamp = PointLight {
                position: centre
                    + 1.2
                        * Vector3::new(
                            elevation.cos() * azimuth.cos(),
                            elevation.cos() * azimuth.sin(),
                            elevation.sin(),
                        ),
                intensity: [1.0; 3],
                radius: 0.01,
            };
            let image = render(&scene, &camera, &[lamp], &SHADOWS);
            let unshadowed_image = render(&scene, &camera, &[lamp], &unshadowed);
            // Points facing the lamp; of those, in cast shadow; of those, off the base.
            let (mut facing, mut shadowed, mut above_base) = (0, 0, 0);
            for y in 0..size {
                for x in 0..size {
                    let ray = camera.ray(&Point2::new(f64::from(x), f64::from(y)));
                    let Some(hit) = caster.closest_hit(&ray, f64::INFINITY) else {
                        continue;
                    };
                    let point = figurine.mesh.surface_point(hit.triangle, hit.barycentric);
                    let (geometric, normal) =
                        (point.geometric_normal, figurine.brdf.normal_at(&point));
                    let to_viewer = -ray.direction.normalize();
                    let offset = lamp.position - point.position;
                    let to_light = offset.normalize();
                    let faces = |v: &Vector3<f64>| geometric.dot(v) > 0.0 && normal.dot(v) > 0.0;
                    if !faces(&to_viewer) || !faces(&to_light) {
                        continue;
                    }
                    facing += 1;
                    let epsilon = caster.epsilon();
                    let towards_light = Ray::new(point.position + geometric * epsilon, to_light);
                    let occluded = caster.occluded(&towards_light, offset.norm() - 2.0 * epsilon);
                    let lit = image.get(x, y).iter().any(|&l| l > 0.0);
                    let lit_without_shadows = unshadowed_image.get(x, y).iter().all(|&l| l > 0.0);
                    assert!(lit_without_shadows, "pixel ({x}, {y}) faces the lamp");
                    assert_eq!(lit, !occluded, "pixel ({x}, {y}), lamp at {azimuth_deg}°");
                    shadowed += usize::from(occluded);
                    above_base +=
                        usize::from(occluded && figurine.brdf.material_at(&point) != STONE);
                }
            }
            let fraction = shadowed as f64 / facing as f64;
            let above = above_base as f64 / facing as f64;
            assert!(facing > 2000, "{facing} visible points face the lamp");
            assert!(
                fraction > 0.02 && above > 0.015,
                "lamp at azimuth {azimuth_deg}°, elevation {elevation_deg}°: of {facing} visible \
                 points facing it, {shadowed} are in cast shadow, {above_base} of them off the base"
            );
        }
    }
}
