//! Radiance per pixel under point lights with inverse-square fall-off, cosine and hard shadows.
//!
//! Camera rays see the object, the props and the background; point lights themselves are only
//! seen in mirror spheres, as small spheres of radiance I/(π r²). Mirrors reflect one bounce:
//! a mirror seen in a mirror is black. Following a ray is `trace.rs`; shading the object is
//! `shading.rs`, the props `prop_shading.rs`.

use nalgebra::Point2;
use rayon::prelude::*;

use crate::camera::Camera;
use crate::linear_image::LinearImage;
use crate::render::scene::{PointLight, Scene};

pub use crate::render::trace::trace;

/// How to render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    pub shadows: bool,
    /// Samples per pixel along each axis (1: the pixel centre; n: n×n stratified).
    pub samples_per_axis: u32,
}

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

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Point3, Vector3};

    use super::*;
    use crate::camera::Intrinsics;
    use crate::geometry::Mesh;
    use crate::render::fixtures::{close, light, object, square};
    use crate::render::scene::Background;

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
