//! Rendered ground truth for light calibration: the bar before a camera under a ring flash and
//! under a lamp, with sensor noise; and the benchmark that calibrates random lamps with it.

use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::camera::{Camera, Distortion, Intrinsics};
use crate::light::psf::{HighlightRendering, render_highlights};
use crate::light::{BarSpec, CalibrationOptions, LightError, calibrate};
use crate::linear_image::LinearImage;
use crate::render::props::{Prop, STEEL_REFLECTANCE};
use crate::render::scene::{Background, PointLight, Scene};

/// Angle between a lamp's direction from the bar and the bar's axis below which a neighbouring
/// sphere can hide a highlight: random lamps keep at least this far from the axis.
const MIN_AXIS_ANGLE_DEG: f64 = 50.0;
/// Pixels brighter than this fraction of a mirrored emitter's radiance are rendered as highlights.
const BRIGHT_FRACTION: f64 = 0.02;
/// Lamps calibrated against each flash image of the benchmark.
pub const LAMPS_PER_VIEW: usize = 5;
/// Mixes the row into the noise seed, so rows draw independent noise in parallel.
const NOISE_ROW_KEY: u64 = 0x9e37_79b9_7f4a_7c15;
/// Random lamps lie within this angle of the direction from the bar to the camera.
const MAX_LAMP_ANGLE_DEG: f64 = 60.0;

/// Sensor noise of a rendered image, relative to the brightest radiance it can hold (the
/// highlights): read noise `read`, and shot noise of relative size `shot` at that radiance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    pub read: f64,
    pub shot: f64,
}

/// The bar before a camera, black felt behind, plus whatever else `scene` holds.
#[derive(Clone)]
pub struct BarScene {
    pub camera: Camera,
    pub bar: BarSpec,
    /// Centre of sphere 0, world coordinates.
    pub start: Point3<f64>,
    /// Unit direction from one centre to the next, world coordinates.
    pub axis: Vector3<f64>,
    /// The bar's spheres and any other props or object.
    pub scene: Scene,
    /// Emitter radii of the ring flash and of the lamp, m.
    pub flash_radius: f64,
    pub lamp_radius: f64,
    /// Radiant intensity of both lights, W/sr.
    pub intensity: f64,
    /// Samples per pixel along each axis outside highlights.
    pub samples_per_axis: u32,
    /// Standard deviation of the lens's point-spread function, px.
    pub psf_sigma_px: f64,
    /// Samples per pixel along each axis inside highlights (see `psf`).
    pub highlight_samples: u32,
    pub noise: SensorNoise,
}

/// One calibrated random lamp: how far it was, how far off its estimate, how long it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightBenchResult {
    /// Distance of the lamp from the bar's centre, m.
    pub lamp_distance_m: f64,
    pub position_error_m: f64,
    /// `position_error_m / lamp_distance_m`.
    pub position_error_rel: f64,
    pub confidence: f64,
    /// Time to calibrate from the two images (detection and fits, not rendering), s.
    pub seconds: f64,
}

impl BarScene {
    /// A bar of 2 cm spheres 6 cm apart, 0.7–0.9 m from a 1000×660 camera of 35° field of view
    /// with slight barrel distortion, seen from 10–30° above and within ±15° of face-on.
    pub fn random(rng: &mut Pcg64) -> BarScene {
        let bar = BarSpec {
            spacing: 0.06,
            radius: 0.02,
        };
        let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
        let yaw = uniform(-15.0, 15.0).to_radians();
        let tilt = uniform(-3.0, 3.0).to_radians();
        let axis = Vector3::new(yaw.sin() * tilt.cos(), yaw.cos() * tilt.cos(), tilt.sin());
        let centre = Point3::new(uniform(-0.02, 0.02), uniform(-0.02, 0.02), 0.05);
        let start = centre - axis * (2.5 * bar.spacing);
        let (distance, azimuth, elevation) = (
            uniform(0.7, 0.9),
            uniform(-15.0, 15.0).to_radians(),
            uniform(10.0, 30.0).to_radians(),
        );
        let eye = centre
            + distance
                * Vector3::new(
                    elevation.cos() * azimuth.cos(),
                    elevation.cos() * azimuth.sin(),
                    elevation.sin(),
                );
        let target = centre + Vector3::new(0.0, uniform(-0.03, 0.03), uniform(-0.03, 0.03));
        let intrinsics = Intrinsics {
            distortion: Distortion {
                k1: -0.03,
                ..Distortion::default()
            },
            ..Intrinsics::from_fov(1000, 660, 35f64.to_radians())
        };
        let camera = Camera::look_at(intrinsics, &eye, &target, &Vector3::z());
        BarScene {
            camera,
            bar,
            start,
            axis,
            scene: Scene {
                object: None,
                props: Prop::mirror_sphere_bar(&start, &axis, bar.spacing, bar.radius),
                background: Background::BlackFelt,
            },
            flash_radius: 0.05,
            lamp_radius: 0.06,
            intensity: 20.0,
            samples_per_axis: 2,
            psf_sigma_px: 0.8,
            highlight_samples: 32,
            noise: SensorNoise {
                read: 5e-5,
                shot: 2e-3,
            },
        }
    }

    /// The spheres' centres, world coordinates.
    pub fn centres(&self) -> Vec<Point3<f64>> {
        (0..crate::light::BAR_SPHERES)
            .map(|i| self.start + self.axis * (self.bar.spacing * i as f64))
            .collect()
    }

    /// Midpoint of the bar, world coordinates.
    pub fn centre(&self) -> Point3<f64> {
        self.start + self.axis * (2.5 * self.bar.spacing)
    }

    /// The ring flash: a small emitter on the camera's centre of projection.
    pub fn flash(&self) -> PointLight {
        PointLight {
            position: self.camera.position(),
            intensity: [self.intensity; 3],
            radius: self.flash_radius,
        }
    }

    /// The lamp at `position` (world coordinates).
    pub fn lamp(&self, position: Point3<f64>) -> PointLight {
        PointLight {
            position,
            intensity: [self.intensity; 3],
            radius: self.lamp_radius,
        }
    }

    /// A random lamp 1–2 m from the bar on the camera's side, clear of the bar's axis.
    pub fn random_lamp(&self, rng: &mut Pcg64) -> Point3<f64> {
        let towards_camera = (self.camera.position() - self.centre()).normalize();
        let min_cos = MAX_LAMP_ANGLE_DEG.to_radians().cos();
        loop {
            let d = Vector3::new(
                2.0 * rng.random::<f64>() - 1.0,
                2.0 * rng.random::<f64>() - 1.0,
                2.0 * rng.random::<f64>() - 1.0,
            );
            let Some(d) = d.try_normalize(1e-6).filter(|_| d.norm() <= 1.0) else {
                continue;
            };
            let clear = d.dot(&self.axis).abs() < MIN_AXIS_ANGLE_DEG.to_radians().cos();
            if d.dot(&towards_camera) >= min_cos && clear && d.z > 0.0 {
                return self.centre() + d * (1.0 + rng.random::<f64>());
            }
        }
    }

    /// The image under `light`, with sensor noise drawn from `noise_seed`.
    pub fn render(&self, light: &PointLight, noise_seed: u64) -> LinearImage {
        let full = STEEL_REFLECTANCE * self.intensity
            / (std::f64::consts::PI * light.radius * light.radius);
        let how = HighlightRendering {
            samples_per_axis: self.samples_per_axis,
            bright: BRIGHT_FRACTION * full,
            sigma_px: self.psf_sigma_px,
            fine: self.highlight_samples,
        };
        let mut image = render_highlights(&self.scene, &self.camera, &[*light], &how);
        let (floor, slope) = (
            (full * self.noise.read).powi(2),
            self.noise.shot.powi(2) * full,
        );
        image
            .pixels
            .par_chunks_mut(self.camera.intrinsics.width as usize)
            .enumerate()
            .for_each(|(row, pixels)| {
                let mut rng =
                    Pcg64::seed_from_u64(noise_seed ^ (row as u64).wrapping_mul(NOISE_ROW_KEY));
                for pixel in pixels {
                    for c in pixel.iter_mut() {
                        let sigma = (floor + slope * f64::from(*c).max(0.0)).sqrt();
                        *c = (f64::from(*c) + sigma * normal(&mut rng)) as f32;
                    }
                }
            });
        image
    }

    /// What the calibration is told: the camera's pose, a flash on its centre of projection.
    pub fn options(&self) -> CalibrationOptions {
        CalibrationOptions {
            region: None,
            flash_position: Point3::origin(),
            world_to_camera: Some(self.camera.world_to_camera),
        }
    }
}

/// One random view rendered: the bar and camera, the lamp (world coordinates), both images.
#[derive(Clone)]
pub struct RenderedView {
    pub scene: BarScene,
    pub lamp: Point3<f64>,
    pub flash: LinearImage,
    pub lit: LinearImage,
}

/// A random view (`BarScene::random`) and random lamp, rendered; fixed by `seed`.
pub fn render_random_view(seed: u64) -> RenderedView {
    let mut rng = Pcg64::seed_from_u64(seed);
    let scene = BarScene::random(&mut rng);
    let lamp = scene.random_lamp(&mut rng);
    let noise = seed.wrapping_mul(NOISE_ROW_KEY);
    RenderedView {
        flash: scene.render(&scene.flash(), noise),
        lit: scene.render(&scene.lamp(lamp), noise.wrapping_add(1)),
        scene,
        lamp,
    }
}

/// Calibrate `n` random lamps, `LAMPS_PER_VIEW` before each random bar and camera
/// (`BarScene::random`, one flash image per view), with sensor noise; fixed by `seed`.
pub fn calibrate_random_lamps(n: usize, seed: u64) -> Result<Vec<LightBenchResult>, LightError> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut results = Vec::with_capacity(n);
    let mut image_seed = seed.wrapping_mul(NOISE_ROW_KEY);
    let mut next_seed = || {
        image_seed = image_seed.wrapping_add(1);
        image_seed
    };
    while results.len() < n {
        let scene = BarScene::random(&mut rng);
        let flash = scene.render(&scene.flash(), next_seed());
        for _ in 0..LAMPS_PER_VIEW.min(n - results.len()) {
            let lamp = scene.random_lamp(&mut rng);
            let lit = scene.render(&scene.lamp(lamp), next_seed());
            let started = Instant::now();
            let fit = calibrate(
                &flash,
                &lit,
                &scene.camera.intrinsics,
                &scene.bar,
                &scene.options(),
            )?;
            let seconds = started.elapsed().as_secs_f64();
            let estimate = fit.lamp.position_world.expect("the pose was given");
            let lamp_distance_m = (lamp - scene.centre()).norm();
            let position_error_m = (estimate - lamp).norm();
            results.push(LightBenchResult {
                lamp_distance_m,
                position_error_m,
                position_error_rel: position_error_m / lamp_distance_m,
                confidence: fit.lamp.confidence,
                seconds,
            });
        }
    }
    Ok(results)
}

/// One standard normal draw (Box–Muller).
fn normal(rng: &mut Pcg64) -> f64 {
    let u = rng.random::<f64>().max(1e-300);
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_lamps_are_found_within_half_a_percent_of_their_distance() {
        let results = calibrate_random_lamps(10, 11).unwrap();
        assert_eq!(results.len(), 10);
        for r in &results {
            assert!((1.0..=2.0).contains(&r.lamp_distance_m), "{r:?}");
            assert!(r.position_error_rel <= 0.005, "{r:?}");
            assert!(r.confidence > 0.9, "{r:?}");
        }
    }
}
