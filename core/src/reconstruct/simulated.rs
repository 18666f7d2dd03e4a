//! Simulated views of a built-in object at known poses for the reconstruction benchmark and
//! tests: black felt, one point light, HDR-measurement noise with its variance layer, and the
//! noise-free radiance kept as truth.

use std::f64::consts::PI;

use nalgebra::{Point3, Vector3};
use rand::{Rng, RngExt, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::camera::{Camera, Intrinsics};
use crate::linear_image::LinearImage;
use crate::objects::BuiltinObject;
use crate::reconstruct::View;
use crate::registration::simulated::add_hdr_noise;
use crate::render::renderer::{RenderOptions, render};
use crate::render::scene::PointLight;

/// How the views are placed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Placement {
    /// Cameras spread over −10°..70° elevation all around, each with its own lamp 20°–70° away.
    AllAround,
    /// The seed's synthetic test (section 6.10): five viewing directions, random light
    /// directions, uniform relative noise of up to 5 %.
    SeedFiveViews,
}

/// A simulated acquisition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulatedViews {
    pub views: usize,
    pub width: u32,
    pub height: u32,
    /// Relative σ of the HDR noise at the median radiance (`AllAround`); the uniform noise's
    /// bound (`SeedFiveViews`).
    pub noise: f64,
    pub placement: Placement,
    pub seed: u64,
}

/// Radiant intensity of the simulated lamp, W/sr.
pub const LAMP_INTENSITY: f64 = 8.0;

/// One simulated view and its noise-free radiance.
pub struct SimulatedView {
    pub view: View,
    pub truth: LinearImage,
}

fn direction(azimuth: f64, elevation: f64) -> Vector3<f64> {
    Vector3::new(
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    )
}

/// A unit vector at angle `angle` from `axis`, in a random direction around it.
fn around(axis: &Vector3<f64>, angle: f64, rng: &mut dyn Rng) -> Vector3<f64> {
    let helper = if axis.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let t = axis.cross(&helper).normalize();
    let b = axis.cross(&t);
    let phi = rng.random_range(0.0..2.0 * PI);
    (axis * angle.cos() + (t * phi.cos() + b * phi.sin()) * angle.sin()).normalize()
}

impl SimulatedViews {
    /// Camera and light of view `k` about an object of bounding sphere (`centre`, `radius`).
    fn placement(
        &self,
        k: usize,
        centre: &Point3<f64>,
        radius: f64,
        rng: &mut dyn Rng,
    ) -> (Camera, Point3<f64>) {
        let fov = 30f64.to_radians();
        let intrinsics = Intrinsics::from_fov(self.width, self.height, fov);
        // The bounding sphere fills 80 % of the image height.
        let distance = radius * intrinsics.fy / (0.4 * f64::from(self.height));
        let (camera_dir, light_dir) = match self.placement {
            Placement::AllAround => {
                // Golden-angle spiral in azimuth, elevations stratified over −10°..70°.
                let golden = PI * (3.0 - 5f64.sqrt());
                let azimuth = k as f64 * golden + rng.random_range(0.0..0.3);
                let t = (k as f64 + rng.random_range(0.0..1.0)) / self.views as f64;
                let elevation = (-10.0 + 80.0 * t).to_radians();
                let camera = direction(azimuth, elevation);
                let light = around(&camera, rng.random_range(20f64..70.0).to_radians(), rng);
                (camera, light)
            }
            Placement::SeedFiveViews => {
                let azimuth = (k % 5) as f64 * 2.0 * PI / 5.0;
                let camera = direction(azimuth, 25f64.to_radians());
                let light = around(&camera, rng.random_range(5f64..75.0).to_radians(), rng);
                (camera, light)
            }
        };
        let eye = centre + camera_dir * distance;
        let camera = Camera::look_at(intrinsics, &eye, centre, &Vector3::z());
        (camera, centre + light_dir * distance)
    }

    /// Render the views of `object`; view `k` is reproducible from (seed, k).
    pub fn render(&self, object: &BuiltinObject) -> Vec<SimulatedView> {
        let scene = object.scene();
        let bounds = object.mesh.bounds();
        let (centre, radius) = (bounds.centre(), 0.5 * bounds.size().norm());
        let options = RenderOptions {
            shadows: true,
            samples_per_axis: 1,
        };
        (0..self.views)
            .into_par_iter()
            .map(|k| {
                let mut rng = Pcg64::seed_from_u64(
                    self.seed.wrapping_mul(0x9e37_79b9).wrapping_add(k as u64),
                );
                let (camera, light) = self.placement(k, &centre, radius, &mut rng);
                let lamp = PointLight {
                    position: light,
                    intensity: [LAMP_INTENSITY; 3],
                    radius: 0.01,
                };
                let truth = render(&scene, &camera, &[lamp], &options);
                let mut radiance = truth.clone();
                let variance = match self.placement {
                    Placement::AllAround => add_hdr_noise(&mut radiance, self.noise, &mut rng),
                    Placement::SeedFiveViews => uniform_noise(&mut radiance, self.noise, &mut rng),
                };
                SimulatedView {
                    view: View {
                        name: format!("view-{k:03}"),
                        camera,
                        light_position: light,
                        light_intensity: [LAMP_INTENSITY; 3],
                        radiance,
                        variance: Some(variance),
                        mask: None,
                    },
                    truth,
                }
            })
            .collect()
    }
}

/// Multiply every value by 1 + u, u uniform in ±`bound`; the variance is (bound·L)²/3, with a
/// tiny floor so unlit pixels keep a finite weight.
fn uniform_noise(image: &mut LinearImage, bound: f64, rng: &mut dyn Rng) -> LinearImage {
    let mut variance = LinearImage::new(image.width, image.height);
    for (pixel, var) in image.pixels.iter_mut().zip(&mut variance.pixels) {
        for (c, v) in pixel.iter_mut().zip(var.iter_mut()) {
            let truth = f64::from(*c);
            let u = if bound > 0.0 {
                rng.random_range(-bound..bound)
            } else {
                0.0
            };
            *c = (truth * (1.0 + u)) as f32;
            *v = ((bound * truth).powi(2) / 3.0 + 1e-12) as f32;
        }
    }
    variance
}
