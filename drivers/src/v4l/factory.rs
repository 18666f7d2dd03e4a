//! The `v4l` driver factory. Without the `v4l` feature it refuses every device with an error
//! naming the feature.
//!
//! Options of a `v4l` camera: `device` (`/dev/video0`), `format` (`yuyv`, `mjpeg`, `grey` or
//! `y16`; default yuyv), `width` and `height` (640×480), `iso_values` ([100]) with
//! `gain_values` (the gain control value for each ISO; without it gain is left alone),
//! `buffers` (4 mmap buffers), `frame_timeout_s` (2), `settle_frames` (3: frames discarded
//! after a change brightness cannot confirm), `settle_min_frames` (0), `settle_max_frames`
//! (12: the bound), `settle_tolerance` (0.1: relative level scatter of one exposure).

use lumitexel_protocol::DeviceKind;

use crate::{AnyDevice, DeviceError, DeviceSpec, DriverFactory};

/// Driver name of V4L2 cameras in a rig configuration.
pub const DRIVER_NAME: &str = "v4l";

/// Opens V4L2 cameras (through the kernel with the `v4l` feature).
#[derive(Default)]
pub struct V4lFactory;

impl DriverFactory for V4lFactory {
    fn name(&self) -> &str {
        DRIVER_NAME
    }

    fn kinds(&self) -> &[DeviceKind] {
        &[DeviceKind::Camera]
    }

    #[cfg(feature = "v4l")]
    fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError> {
        let config = super::V4lCameraConfig::from_options(&spec.options)
            .map_err(|e| e.into_device_error(&spec.id))?;
        let device =
            super::KernelV4l::open(&config.device).map_err(|e| super::device_error(&spec.id, e))?;
        let camera = super::V4lCamera::open(
            &spec.id,
            config,
            Box::new(device) as Box<dyn super::transport::V4lDevice>,
        )?;
        Ok(AnyDevice::Camera(Box::new(camera)))
    }

    #[cfg(not(feature = "v4l"))]
    fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError> {
        super::V4lCameraConfig::from_options(&spec.options)
            .map_err(|e| e.into_device_error(&spec.id))?;
        Err(DeviceError::unsupported(
            &spec.id,
            "driver `v4l` needs the `v4l` feature: rebuild with `cargo build --features v4l` \
             (needs libclang-dev)",
        ))
    }
}
