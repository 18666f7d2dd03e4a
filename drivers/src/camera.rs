//! Cameras: set exposure (read back), capture one frame, capture a dark frame.

use lumitexel_protocol::{CameraCapabilities, FrameSettings, PixelFormat};

use crate::{Device, DeviceError};

/// Settings asked of a camera for the next frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExposureSettings {
    pub exposure_s: f64,
    pub iso: u32,
    pub format: PixelFormat,
}

/// Pixel values as delivered, row-major, interleaved RGB.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameData {
    /// Linear sensor values in 16-bit words (RAW-like).
    U16(Vec<u16>),
    /// 8-bit values through the camera's response curve.
    U8(Vec<u8>),
}

/// One frame and the settings the camera really used.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub data: FrameData,
    pub settings: FrameSettings,
    /// Counter the camera increments per frame; gaps mean lost frames.
    pub sequence: u64,
    /// Noise-free radiance (W m⁻² sr⁻¹, RGB interleaved) the sensor received, where the
    /// device knows it (simulated cameras): ground truth for tests and `truth.exr`.
    pub reference_radiance: Option<Vec<f32>>,
    /// The file as the camera wrote it (JPEG, RAW), for cameras that deliver files; stored
    /// beside the frame unchanged.
    pub original: Option<DownloadedFile>,
}

/// A file downloaded from a camera, with the name the camera gave it.
#[derive(Debug, Clone, PartialEq)]
pub struct DownloadedFile {
    pub name: String,
    pub data: Vec<u8>,
}

impl Frame {
    /// Value of channel `c` at pixel (x, y) as f64.
    pub fn value(&self, x: u32, y: u32, c: usize) -> f64 {
        let i = (y as usize * self.width as usize + x as usize) * 3 + c;
        match &self.data {
            FrameData::U16(v) => f64::from(v[i]),
            FrameData::U8(v) => f64::from(v[i]),
        }
    }

    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// A camera that can be remote controlled.
pub trait Camera: Device {
    fn camera_capabilities(&self) -> CameraCapabilities;
    /// Apply settings and return them as read back from the camera.
    fn configure(&mut self, settings: &ExposureSettings) -> Result<FrameSettings, DeviceError>;
    /// Expose and download one frame with the configured settings.
    fn capture(&mut self) -> Result<Frame, DeviceError>;
    /// `capture`, ending the exposure early (`Cancelled`) once `interrupted` says so (an
    /// e-stop); a driver that cannot end one early takes the whole frame, as this default does.
    fn capture_interruptible(
        &mut self,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<Frame, DeviceError> {
        let _ = interrupted;
        self.capture()
    }
    /// Expose one frame with the lens capped (or shutter closed) with the configured settings.
    fn capture_dark(&mut self) -> Result<Frame, DeviceError>;
    /// Bring a wedged camera back (re-open it, reset its port) keeping its settings; drivers
    /// that cannot answer `Unsupported`, and `recovery::Recovering` then gives up at once.
    fn reset(&mut self) -> Result<(), DeviceError> {
        Err(DeviceError::unsupported(
            &self.info().id,
            "this camera's driver cannot reset it",
        ))
    }
}
