//! Radiance per pixel under point lights with inverse-square fall-off, cosine and hard shadows.

use crate::camera::Camera;
use crate::geometry::Ray;
use crate::linear_image::LinearImage;
use crate::render::scene::{PointLight, Scene};

/// How to render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    pub shadows: bool,
    /// Samples per pixel along each axis (1: the pixel centre; n: n×n stratified).
    pub samples_per_axis: u32,
}

/// Radiance (W m⁻² sr⁻¹, RGB) seen through every pixel of `camera`; data-parallel over rows.
pub fn render(scene: &Scene, camera: &Camera, lights: &[PointLight], options: &RenderOptions) -> LinearImage {
    let _ = (scene, camera, lights, options);
    todo!()
}

/// Radiance arriving along one ray (towards its origin).
pub fn trace(scene: &Scene, ray: &Ray, lights: &[PointLight], options: &RenderOptions) -> [f64; 3] {
    let _ = (scene, ray, lights, options);
    todo!()
}
