//! Radiance per pixel under point lights with inverse-square fall-off, cosine and hard shadows.
//!
//! Camera rays see the object, the props and the background; point lights themselves are only
//! seen in mirror spheres, as small spheres of radiance I/(π r²). Mirrors reflect one bounce:
//! a mirror seen in a mirror is black.

use nalgebra::{Point2, Point3, Vector3};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::geometry::{Ray, SurfacePoint};
use crate::linear_image::LinearImage;
use crate::render::props::{PropHit, PropSurface, sphere_hit};
use crate::render::scene::{PointLight, Scene, SceneObject};

/// How to render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    pub shadows: bool,
    /// Samples per pixel along each axis (1: the pixel centre; n: n×n stratified).
    pub samples_per_axis: u32,
}

/// Smallest offset of a ray leaving a surface, in metres (props are analytic, in f64).
const MIN_EPSILON: f64 = 1e-9;

/// Radiance (W m⁻² sr⁻¹, RGB) seen through every pixel of `camera`; data-parallel over rows.
/// With n samples per axis, each pixel averages the centres of an n×n grid of sub-pixel cells.
pub fn render(
    scene: &Scene,
    camera: &Camera,
    lights: &[PointLight],
    options: &RenderOptions,
) -> LinearImage {
    let (width, height) = (camera.intrinsics.width, camera.intrinsics.height);
    let mut image = LinearImage::new(width, height);
    if width == 0 || height == 0 {
        return image;
    }
    let n = options.samples_per_axis.max(1);
    let offsets: Vec<f64> = (0..n)
        .map(|k| (f64::from(k) + 0.5) / f64::from(n) - 0.5)
        .collect();
    let weight = 1.0 / (f64::from(n) * f64::from(n));
    image
        .pixels
        .par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, pixel) in row.iter_mut().enumerate() {
                let mut sum = [0.0; 3];
                for dy in &offsets {
                    for dx in &offsets {
                        let ray = camera.ray(&Point2::new(x as f64 + dx, y as f64 + dy));
                        let radiance = trace(scene, &ray, lights, options);
                        (0..3).for_each(|c| sum[c] += radiance[c]);
                    }
                }
                *pixel = sum.map(|s| (s * weight) as f32);
            }
        });
    image
}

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

struct Tracer<'a> {
    scene: &'a Scene,
    lights: &'a [PointLight],
    options: &'a RenderOptions,
}

impl Tracer<'_> {
    /// Radiance along a unit-direction ray; `reflected` rays come off a mirror and see lights.
    fn radiance(&self, ray: &Ray, reflected: bool) -> [f64; 3] {
        let hit = self.nearest(ray, f64::INFINITY);
        if reflected {
            let t_max = hit.as_ref().map_or(f64::INFINITY, |(t, _)| *t);
            if let Some(light) = self.light_seen(ray, t_max) {
                let area = std::f64::consts::PI * light.radius * light.radius;
                return light.intensity.map(|i| i / area);
            }
        }
        let Some((_, surface)) = hit else {
            return self.scene.background.radiance();
        };
        let to_viewer = -ray.direction;
        match surface {
            Surface::Object(object, point) => {
                let rotation = object.object_to_world.rotation;
                let brdf = object.brdf.brdf_at(&point);
                let normal = rotation * object.brdf.normal_at(&point);
                let position = object.object_to_world * point.position;
                let geometric = rotation * point.geometric_normal;
                self.direct(&position, &geometric, &normal, &to_viewer, |l| {
                    brdf.eval_world(l, &to_viewer, &normal)
                })
            }
            Surface::Prop(PropHit {
                position,
                normal,
                surface: PropSurface::Lambertian { albedo },
                ..
            }) => {
                let f = albedo / std::f64::consts::PI;
                self.direct(&position, &normal, &normal, &to_viewer, |_| [f; 3])
            }
            Surface::Prop(PropHit {
                position,
                normal,
                surface: PropSurface::Mirror { reflectance },
                ..
            }) => {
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

    /// Σ f·I·cosθ/d² over the unshadowed lights above the shading normal; 0 for a viewer below it.
    fn direct(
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

    fn epsilon(&self) -> f64 {
        self.scene
            .object
            .as_ref()
            .map_or(MIN_EPSILON, |o| o.caster.epsilon().max(MIN_EPSILON))
    }
}

/// The ray in the object's coordinates (same t: the transform is rigid).
fn to_object(object: &SceneObject, ray: &Ray) -> Ray {
    let inverse = object.object_to_world.inverse();
    Ray::new(inverse * ray.origin, inverse.rotation * ray.direction)
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;
    use std::sync::Arc;

    use nalgebra::{Isometry3, Point3, Vector3};

    use super::*;
    use crate::brdf::{Lafortune, LafortuneChannel, SpatialBrdf};
    use crate::camera::Intrinsics;
    use crate::geometry::Mesh;
    use crate::render::props::Prop;
    use crate::render::scene::Background;

    /// A uniform Lambertian surface of albedo `rho` per channel.
    struct Lambert([f64; 3]);

    impl SpatialBrdf for Lambert {
        fn brdf_at(&self, _point: &SurfacePoint) -> Lafortune {
            Lafortune {
                channels: self.0.map(|rho| LafortuneChannel {
                    rho_d: rho / PI,
                    lobes: vec![],
                }),
            }
        }
        fn material_at(&self, _point: &SurfacePoint) -> usize {
            0
        }
        fn material_names(&self) -> Vec<String> {
            vec!["lambert".into()]
        }
    }

    const ALBEDO: [f64; 3] = [0.8, 0.5, 0.2];
    const SHADOWS: RenderOptions = RenderOptions {
        shadows: true,
        samples_per_axis: 1,
    };

    fn object(mesh: Mesh, object_to_world: Isometry3<f64>) -> SceneObject {
        SceneObject::new(Arc::new(mesh), Arc::new(Lambert(ALBEDO)), object_to_world)
    }

    /// A latitude-longitude sphere of radius `r` about `centre`.
    fn uv_sphere(centre: [f32; 3], r: f32, slices: u32, stacks: u32) -> Mesh {
        let mut positions = vec![Point3::new(centre[0], centre[1], centre[2] + r)];
        for i in 1..stacks {
            let theta = PI * f64::from(i) / f64::from(stacks);
            for j in 0..slices {
                let phi = 2.0 * PI * f64::from(j) / f64::from(slices);
                let d = Vector3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                )
                .cast::<f32>();
                positions.push(Point3::from(centre) + d * r);
            }
        }
        positions.push(Point3::new(centre[0], centre[1], centre[2] - r));
        let ring = |i: u32, j: u32| 1 + (i - 1) * slices + j % slices;
        let south = positions.len() as u32 - 1;
        let mut triangles = Vec::new();
        for j in 0..slices {
            triangles.push([0, ring(1, j), ring(1, j + 1)]);
            triangles.push([south, ring(stacks - 1, j + 1), ring(stacks - 1, j)]);
            for i in 1..stacks - 1 {
                triangles.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
                triangles.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
            }
        }
        Mesh::new(positions, triangles).unwrap()
    }

    /// The square [-h, h]² at height z, facing +z.
    fn square(h: f32, z: f32) -> (Vec<Point3<f32>>, Vec<[u32; 3]>) {
        let p = vec![
            Point3::new(-h, -h, z),
            Point3::new(h, -h, z),
            Point3::new(h, h, z),
            Point3::new(-h, h, z),
        ];
        (p, vec![[0, 1, 2], [0, 2, 3]])
    }

    fn light(position: [f64; 3], intensity: f64) -> PointLight {
        PointLight {
            position: Point3::from(position),
            intensity: [intensity; 3],
            radius: 0.01,
        }
    }

    fn close(got: [f64; 3], expected: [f64; 3], relative: f64) -> bool {
        got.iter()
            .zip(&expected)
            .all(|(g, e)| (g - e).abs() <= relative * e.abs().max(1e-12))
    }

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

    #[test]
    fn render_averages_stratified_samples_of_trace() {
        let (positions, triangles) = square(0.05, 0.0);
        let scene = Scene {
            object: Some(object(
                Mesh::new(positions, triangles).unwrap(),
                Isometry3::identity(),
            )),
            props: vec![],
            background: Background::LitBackdrop {
                radiance: [0.01, 0.02, 0.03],
            },
        };
        let lamp = light([0.05, 0.05, 0.3], 0.5);
        let camera = Camera::look_at(
            Intrinsics::from_fov(40, 30, 0.5),
            &Point3::new(0.0, -0.2, 0.3),
            &Point3::origin(),
            &Vector3::z(),
        );
        let options = RenderOptions {
            shadows: true,
            samples_per_axis: 3,
        };
        let image = render(&scene, &camera, &[lamp], &options);
        assert_eq!(
            (image.width, image.height, image.pixels.len()),
            (40, 30, 1200)
        );
        for (x, y) in [(0u32, 0u32), (20, 15), (27, 9), (39, 29)] {
            let mut sum = [0.0; 3];
            for k in 0..9 {
                let (dx, dy) = (
                    f64::from(k % 3) / 3.0 - 1.0 / 3.0,
                    f64::from(k / 3) / 3.0 - 1.0 / 3.0,
                );
                let l = trace(
                    &scene,
                    &camera.ray(&Point2::new(f64::from(x) + dx, f64::from(y) + dy)),
                    &[lamp],
                    &options,
                );
                (0..3).for_each(|c| sum[c] += l[c] / 9.0);
            }
            let got = image.get(x, y).map(f64::from);
            assert!(
                close(got, sum, 1e-6),
                "pixel ({x}, {y}): {got:?} vs {sum:?}"
            );
        }
        // The corner sees the backdrop, the centre the lit square.
        assert_eq!(image.get(0, 0), [0.01, 0.02, 0.03]);
        assert!(image.get(20, 15)[0] > 0.1);
    }
}
