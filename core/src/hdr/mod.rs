//! Measurements from the camera: exposure frames, master darks and hot pixels, response curves of
//! 8-bit frames, the HDR merge with its per-pixel variance, and gray-card calibration (seed 4.6,
//! 4.7, 6.2). Inputs are plain borrowed slices; outputs are linear f32 images.

pub mod calibration;
pub mod dark;
pub mod dark_file;
pub mod dark_library;
pub mod error;
pub mod frames;
pub mod merge;
pub mod merge_curve;
pub mod merged;
pub mod noise;
pub mod response;
#[cfg(test)]
mod test_sensor;

pub use error::HdrError;
pub use frames::{ExposureFrame, FrameValues};
