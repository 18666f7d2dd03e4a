//! Reconstruction of the material model from registered HDR views (seed chapter 6): atlas →
//! lumitexels → clustering → projection → normals, with the figures of report.json.

pub mod bench;
pub mod manifest;
mod pipeline;
pub mod report;
pub mod simulated;

use nalgebra::Point3;

use crate::atlas::Atlas;
use crate::camera::Camera;
use crate::linear_image::LinearImage;
use crate::material::MaterialModel;

pub use pipeline::{
    Figures, ReconstructError, StageRms, fit_model, predicted, reconstruct, relative_rms,
};

/// One registered view: the camera in object coordinates, the point light, the measurement.
#[derive(Debug, Clone)]
pub struct View {
    pub name: String,
    /// Intrinsics with distortion and the object-to-camera pose (OpenCV's convention).
    pub camera: Camera,
    /// Point light position in object coordinates (m).
    pub light_position: Point3<f64>,
    /// Radiant intensity of the light per RGB channel (W/sr, or the units the radiance is in
    /// times m²: only the ratio radiance/intensity matters).
    pub light_intensity: [f64; 3],
    /// Linear radiance (W m⁻² sr⁻¹), the camera's size.
    pub radiance: LinearImage,
    /// Variance of `radiance` per pixel and channel; `None`: estimated from the radiance.
    pub variance: Option<LinearImage>,
    /// Pixels to use (row by row, the camera's size); `None`: all.
    pub mask: Option<Vec<bool>>,
}

/// How to reconstruct.
#[derive(Debug, Clone, PartialEq)]
pub struct ReconstructOptions {
    /// Atlas side in texels.
    pub atlas_size: u32,
    /// Number of materials to split into; `None`: chosen by the split criterion.
    pub materials: Option<usize>,
    /// Fit per-texel normals (seed section 6.8).
    pub normals: bool,
    /// Seed of the random choices (lumitexel subsets for the clustering).
    pub seed: u64,
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        Self {
            atlas_size: 512,
            materials: None,
            normals: true,
            seed: 1,
        }
    }
}

/// Receives the progress of long stages (a CLI bar, API events).
pub trait Progress: Sync {
    /// A stage begins with `total` steps.
    fn stage(&self, name: &str, total: u64);
    /// `steps` more steps of the current stage are done.
    fn advance(&self, steps: u64);
}

/// Progress that goes nowhere.
pub struct NoProgress;

impl Progress for NoProgress {
    fn stage(&self, _name: &str, _total: u64) {}
    fn advance(&self, _steps: u64) {}
}

/// What a reconstruction gives: the atlas (with the mesh it lays out) and the model.
#[derive(Debug, Clone)]
pub struct Reconstruction {
    pub atlas: Atlas,
    pub model: MaterialModel,
}
