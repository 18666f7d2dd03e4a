//! Simulated silhouette photos of a built-in object at random known poses, for tests and the
//! registration benchmark: black felt, a ring flash at the camera plus a lamp, sensor noise.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Point3, Rotation3, Vector3};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Normal};

use crate::camera::{Camera, Intrinsics};
use crate::linear_image::LinearImage;
use crate::objects::BuiltinObject;
use crate::render::renderer::{RenderOptions, render};
use crate::render::scene::PointLight;

/// Where random views come from: a rig's range of camera placements around the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewRange {
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view range, radians.
    pub fov_x: (f64, f64),
    /// Camera elevation above the object's equator, radians.
    pub elevation: (f64, f64),
    /// Fraction of the image height the object's bounding sphere spans.
    pub fill: (f64, f64),
    /// Largest roll of the camera about its axis, radians.
    pub max_roll: f64,
    /// Largest offset of the aim point from the centre of gravity, fraction of the object radius.
    pub max_aim_offset: f64,
}

impl ViewRange {
    /// The set-up: 1000×660 images, camera anywhere around at −10°..60° elevation.
    pub fn standard() -> Self {
        Self {
            width: 1000,
            height: 660,
            fov_x: (25f64.to_radians(), 45f64.to_radians()),
            elevation: (-10f64.to_radians(), 60f64.to_radians()),
            fill: (0.6, 0.85),
            max_roll: 10f64.to_radians(),
            max_aim_offset: 0.15,
        }
    }

    /// A random camera looking at an object of bounding radius `radius` about `centre`.
    pub fn random_camera(&self, centre: &Point3<f64>, radius: f64, rng: &mut dyn Rng) -> Camera {
        let fov_x = rng.random_range(self.fov_x.0..=self.fov_x.1);
        let intrinsics = Intrinsics::from_fov(self.width, self.height, fov_x);
        let fill = rng.random_range(self.fill.0..=self.fill.1);
        let half_height = 0.5 * fill * f64::from(self.height);
        let distance = radius * intrinsics.fy / half_height;
        let azimuth = rng.random_range(0.0..2.0 * PI);
        let elevation = rng.random_range(self.elevation.0..=self.elevation.1);
        let direction = Vector3::new(
            elevation.cos() * azimuth.cos(),
            elevation.cos() * azimuth.sin(),
            elevation.sin(),
        );
        let offset = Vector3::new(
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
        ) * (self.max_aim_offset * radius);
        let target = centre + offset;
        let eye = centre + direction * distance;
        let upright = Camera::look_at(intrinsics, &eye, &target, &Vector3::z());
        let roll = Rotation3::from_axis_angle(
            &Vector3::z_axis(),
            rng.random_range(-self.max_roll..=self.max_roll),
        );
        let roll = Isometry3::from_parts(
            nalgebra::Translation3::identity(),
            nalgebra::UnitQuaternion::from_rotation_matrix(&roll),
        );
        Camera {
            intrinsics,
            world_to_camera: roll * upright.world_to_camera,
        }
    }
}

/// Noise floor of a simulated HDR measurement, relative to the median object radiance: a bracket
/// measures dark pixels in its long exposures, so dim rims stay far above the floor.
pub const HDR_NOISE_FLOOR: f64 = 1e-3;

/// An HDR photo of `object` through `camera` on black felt, lit by a ring flash and `lamp`.
/// Gaussian noise of variance α·L + floor², with α set so the relative noise at the median object
/// radiance is `noise` and the floor `HDR_NOISE_FLOOR` of that median. Pixels are sampled at
/// their centres, as the simulated camera does by default (`supersampling = 1`).
pub fn silhouette_photo(
    object: &BuiltinObject,
    camera: &Camera,
    lamp: &Point3<f64>,
    noise: f64,
    rng: &mut dyn Rng,
) -> LinearImage {
    let scene = object.scene();
    let lights = [
        PointLight {
            position: camera.position(),
            intensity: [2.0; 3],
            radius: 0.01,
        },
        PointLight {
            position: *lamp,
            intensity: [10.0; 3],
            radius: 0.02,
        },
    ];
    let options = RenderOptions {
        shadows: true,
        samples_per_axis: 1,
    };
    let mut image = render(&scene, camera, &lights, &options);
    add_hdr_noise(&mut image, noise, rng);
    image
}

/// Add HDR-measurement noise to `image` in place: Gaussian of variance α·L + floor² per pixel
/// and channel, α set so the relative σ at the median object radiance (green channel, pixels
/// above 0) is `noise` and the floor `HDR_NOISE_FLOOR` of that median. Returns the variance
/// image; nothing changes (and the variance is 0) when `noise` is 0 or nothing is lit.
pub fn add_hdr_noise(image: &mut LinearImage, noise: f64, rng: &mut dyn Rng) -> LinearImage {
    let mut variance = LinearImage::new(image.width, image.height);
    let mut lit: Vec<f32> = image
        .pixels
        .iter()
        .map(|p| p[1])
        .filter(|&v| v > 0.0)
        .collect();
    if lit.is_empty() || noise <= 0.0 {
        return variance;
    }
    let middle = lit.len() / 2;
    let median = f64::from(*lit.select_nth_unstable_by(middle, f32::total_cmp).1);
    let floor = HDR_NOISE_FLOOR * median;
    let shot = ((noise * median).powi(2) - floor * floor).max(0.0) / median;
    for (pixel, var) in image.pixels.iter_mut().zip(&mut variance.pixels) {
        for (c, v) in pixel.iter_mut().zip(var.iter_mut()) {
            let sigma2 = shot * f64::from(c.max(0.0)) + floor * floor;
            if let Ok(normal) = Normal::new(0.0, sigma2.sqrt()) {
                *c += normal.sample(rng) as f32;
            }
            *v = sigma2 as f32;
        }
    }
    variance
}

/// How far a registered camera is from the true one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseErrors {
    /// Angle of R_est·R_trueᵀ, degrees.
    pub rotation_deg: f64,
    /// |t_est − t_true| / |t_true|: t is x_cam of the mesh origin, |t_true| the camera distance.
    pub translation_rel: f64,
    /// |fov_est − fov_true| / fov_true, horizontal.
    pub fov_rel: f64,
}

impl PoseErrors {
    pub fn between(estimated: &Camera, truth: &Camera) -> Self {
        let rotation =
            estimated.world_to_camera.rotation * truth.world_to_camera.rotation.inverse();
        let t_true = truth.world_to_camera.translation.vector;
        let t_est = estimated.world_to_camera.translation.vector;
        Self {
            rotation_deg: rotation.angle().to_degrees(),
            translation_rel: (t_est - t_true).norm() / t_true.norm(),
            fov_rel: (estimated.intrinsics.fov_x() - truth.intrinsics.fov_x()).abs()
                / truth.intrinsics.fov_x(),
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    use super::*;
    use crate::objects;
    use crate::registration::{Coverage, RasterScratch, SilhouetteMesh};

    /// Under the ring flash every pixel whose centre sees the object is lit, also at grazing
    /// rims where the interpolated, detail-mapped shading normal turns away from the camera.
    #[test]
    fn every_visible_pixel_of_the_figurine_is_lit_under_the_ring_flash() {
        let object = objects::builtin("figurine").unwrap();
        let mesh = SilhouetteMesh::new(&object.mesh);
        let mut rng = Pcg64::seed_from_u64(3);
        for _ in 0..3 {
            let camera =
                ViewRange::standard().random_camera(&mesh.centre_of_gravity, mesh.radius, &mut rng);
            let lamp = camera.position() + Vector3::new(0.0, 0.0, 5.0);
            let photo = silhouette_photo(&object, &camera, &lamp, 0.0, &mut rng);
            let rotation = camera.world_to_camera.rotation;
            let pose = Isometry3::from_parts(
                (camera.world_to_camera.translation.vector
                    + rotation * mesh.centre_of_gravity.coords)
                    .into(),
                rotation,
            );
            let mut hits = Coverage::default();
            mesh.rasterise(
                &pose,
                &camera.intrinsics,
                1,
                &mut RasterScratch::default(),
                &mut hits,
            );
            let seen: Vec<f32> = hits
                .values
                .iter()
                .zip(&photo.pixels)
                .filter(|(h, _)| **h > 0.5)
                .map(|(_, p)| p[1])
                .collect();
            let black = seen.iter().filter(|&&v| v <= 0.0).count();
            assert!(seen.len() > 20_000, "{}", seen.len());
            assert!(
                black * 5000 < seen.len(),
                "{black} of {} visible pixels are black",
                seen.len()
            );
        }
    }
}
