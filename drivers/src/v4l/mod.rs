//! V4L2 (UVC) cameras: manual exposure in 100 µs units read back as set, gain standing for
//! ISO through a configured table, YUYV/MJPEG/GREY/Y16 frames converted to RGB, mmap
//! streaming, and after every exposure change the frames still exposed the old way discarded
//! (see `settle`). The driver logic is built in every build; only the kernel calls
//! (`kernel.rs`) need the `v4l` feature.

mod config;
pub mod convert;
mod error;
mod factory;
#[cfg(feature = "v4l")]
mod kernel;
pub mod settle;
pub mod transport;

use lumitexel_protocol::{
    CameraCapabilities, Capabilities, DeviceKind, FrameSettings, PixelFormat,
};

use crate::{Camera, Device, DeviceError, DeviceErrorKind, DeviceInfo, ExposureSettings, Frame};
use settle::{Settler, Verdict};
use transport::{
    Control, ControlRange, EXPOSURE_MANUAL, EXPOSURE_UNIT_S, FourCc, StreamFormat, V4lDevice,
};

pub use config::V4lCameraConfig;
pub use error::device_error;
pub use factory::{DRIVER_NAME, V4lFactory};
#[cfg(feature = "v4l")]
pub use kernel::KernelV4l;

/// The frame format a pixel format delivers.
fn pixel_format(fourcc: FourCc) -> (PixelFormat, u32) {
    match fourcc {
        FourCc::Y16 => (PixelFormat::RawLinear, 16),
        _ => (PixelFormat::Rgb8, 8),
    }
}

/// The level of the last frame returned and the exposure (units) and gain it was taken at.
#[derive(Debug, Clone, Copy)]
struct Reference {
    level: f64,
    units: i64,
    gain: Option<i64>,
}

/// One V4L2 capture device.
pub struct V4lCamera<D: V4lDevice = Box<dyn V4lDevice>> {
    info: DeviceInfo,
    config: V4lCameraConfig,
    device: D,
    format: StreamFormat,
    exposure_range: ControlRange,
    /// Exposure and gain as read back.
    units: i64,
    gain: Option<i64>,
    streaming: bool,
    reference: Option<Reference>,
    pending: Option<Settler>,
    last_sequence: Option<u32>,
}

impl<D: V4lDevice> V4lCamera<D> {
    /// Open camera `id`: set the format, switch auto exposure off (before touching exposure:
    /// UVC cameras ignore the exposure while auto is on) and read exposure and gain back.
    pub fn open(id: &str, config: V4lCameraConfig, mut device: D) -> Result<Self, DeviceError> {
        let fail = |e| device_error(id, e);
        let format = device
            .set_format(config.format, config.width, config.height)
            .map_err(fail)?;
        if format.fourcc != config.format {
            return Err(DeviceError::unsupported(
                id,
                format!(
                    "camera offers {} instead of {}; set `format` to one it has",
                    format.fourcc.name(),
                    config.format.name()
                ),
            ));
        }
        if (format.width, format.height) != (config.width, config.height) {
            tracing::warn!(
                device = id,
                asked = ?(config.width, config.height),
                got = ?(format.width, format.height),
                "camera chose another frame size"
            );
        }
        device
            .set_control(Control::ExposureAuto, EXPOSURE_MANUAL)
            .map_err(fail)?;
        let auto = device.get_control(Control::ExposureAuto).map_err(fail)?;
        if auto != EXPOSURE_MANUAL {
            return Err(DeviceError::unsupported(
                id,
                format!("camera keeps exposure_auto at {auto} after being set to manual (1)"),
            ));
        }
        let exposure_range = device
            .control_range(Control::ExposureAbsolute)
            .map_err(fail)?;
        let units = device
            .get_control(Control::ExposureAbsolute)
            .map_err(fail)?;
        let gain = if config.iso_gain.is_empty() {
            None
        } else {
            Some(device.get_control(Control::Gain).map_err(fail)?)
        };
        let info = DeviceInfo {
            id: id.to_owned(),
            kind: DeviceKind::Camera,
            driver: DRIVER_NAME.to_owned(),
            model: format!("{} on {}", device.describe(), config.device),
        };
        tracing::info!(device = id, model = %info.model, ?format, "V4L2 camera opened");
        Ok(Self {
            info,
            config,
            device,
            format,
            exposure_range,
            units,
            gain,
            streaming: false,
            reference: None,
            pending: None,
            last_sequence: None,
        })
    }

    fn fail(&self, e: transport::V4lError) -> DeviceError {
        device_error(&self.info.id, e)
    }

    fn iso(&self) -> u32 {
        match self.gain {
            Some(gain) => self
                .config
                .iso_gain
                .iter()
                .min_by_key(|(_, g)| (g - gain).abs())
                .map_or(100, |(iso, _)| *iso),
            None => 100,
        }
    }

    fn settings(&self) -> FrameSettings {
        let (format, bit_depth) = pixel_format(self.format.fourcc);
        FrameSettings {
            exposure_s: self.units as f64 * EXPOSURE_UNIT_S,
            iso: self.iso(),
            format,
            bit_depth,
            black_level: 0.0,
            white_level: f64::from((1u32 << bit_depth) - 1),
            temperature_c: None,
            lens_capped: false,
        }
    }

    /// Set `control` to `value` and return what the camera reads back.
    fn apply(&mut self, control: Control, value: i64) -> Result<i64, DeviceError> {
        self.device
            .set_control(control, value)
            .map_err(|e| self.fail(e))?;
        let read = self.device.get_control(control).map_err(|e| self.fail(e))?;
        if read != value {
            tracing::warn!(device = %self.info.id, control = control.name(), value, read, "camera clamped a control");
        }
        Ok(read)
    }

    /// The next frame converted, with its level.
    fn next(&mut self) -> Result<(Frame, f64), DeviceError> {
        let raw = self
            .device
            .next_frame(self.config.frame_timeout)
            .map_err(|e| self.fail(e))?;
        if let Some(last) = self.last_sequence
            && raw.sequence > last.wrapping_add(1)
        {
            tracing::debug!(device = %self.info.id, dropped = raw.sequence - last - 1, "camera dropped frames");
        }
        self.last_sequence = Some(raw.sequence);
        let data = convert::to_frame_data(&self.format, &raw.data)
            .map_err(|e| error::convert_error(&self.info.id, e))?;
        let level = convert::mean_level(&data);
        let frame = Frame {
            width: self.format.width,
            height: self.format.height,
            data,
            settings: self.settings(),
            sequence: u64::from(raw.sequence),
            reference_radiance: None,
            original: None,
        };
        Ok((frame, level))
    }
}

impl<D: V4lDevice> Device for V4lCamera<D> {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities::Camera(self.camera_capabilities())
    }
}

impl<D: V4lDevice> Camera for V4lCamera<D> {
    fn camera_capabilities(&self) -> CameraCapabilities {
        let (format, bit_depth) = pixel_format(self.format.fourcc);
        CameraCapabilities {
            width: self.format.width,
            height: self.format.height,
            exposure_min_s: self.exposure_range.min.max(1) as f64 * EXPOSURE_UNIT_S,
            exposure_max_s: self.exposure_range.max as f64 * EXPOSURE_UNIT_S,
            exposure_steps_s: Vec::new(),
            bulb: false,
            iso_values: self.config.iso_values(),
            formats: vec![format],
            bit_depth,
            lens_cap: false,
            noise: None,
        }
    }

    fn configure(&mut self, settings: &ExposureSettings) -> Result<FrameSettings, DeviceError> {
        let id = self.info.id.clone();
        let (format, _) = pixel_format(self.format.fourcc);
        if settings.format != format {
            return Err(DeviceError::unsupported(
                &id,
                format!(
                    "format {:?} asked; the camera streams {} which gives {format:?}",
                    settings.format,
                    self.format.fourcc.name()
                ),
            ));
        }
        let gain = if self.config.iso_gain.is_empty() {
            (settings.iso != 100).then_some(()).map_or(Ok(None), |_| {
                Err(DeviceError::out_of_range(
                    &id,
                    format!(
                        "iso {} not offered; iso_values: 100 (no gain_values set)",
                        settings.iso
                    ),
                ))
            })?
        } else {
            let found = self
                .config
                .iso_gain
                .iter()
                .find(|(iso, _)| *iso == settings.iso);
            match found {
                Some((_, g)) => Some(*g),
                None => {
                    return Err(DeviceError::out_of_range(
                        &id,
                        format!(
                            "iso {} not offered; iso_values: {:?}",
                            settings.iso,
                            self.config.iso_values()
                        ),
                    ));
                }
            }
        };
        let units = (settings.exposure_s / EXPOSURE_UNIT_S).round();
        let range = self.exposure_range;
        if !units.is_finite() || units < range.min as f64 || units > range.max as f64 {
            return Err(DeviceError::out_of_range(
                &id,
                format!(
                    "exposure {} s outside the camera's range [{}, {}] s",
                    settings.exposure_s,
                    range.min as f64 * EXPOSURE_UNIT_S,
                    range.max as f64 * EXPOSURE_UNIT_S
                ),
            ));
        }
        let units = range.snap(units as i64);
        let before = (self.units, self.gain);
        if units != self.units {
            self.units = self.apply(Control::ExposureAbsolute, units)?;
        }
        if let Some(g) = gain
            && Some(g) != self.gain
        {
            self.gain = Some(self.apply(Control::Gain, g)?);
        }
        if (self.units, self.gain) != before {
            let reference = self
                .reference
                .filter(|r| r.gain == self.gain && r.units > 0)
                .map(|r| (r.level, self.units as f64 / r.units as f64));
            self.pending = Some(Settler::new(
                self.config.settle,
                reference.map(|(level, _)| level),
                reference.map_or(1.0, |(_, ratio)| ratio),
            ));
        }
        Ok(self.settings())
    }

    fn capture(&mut self) -> Result<Frame, DeviceError> {
        if !self.streaming {
            self.device
                .start_stream(self.config.buffers)
                .map_err(|e| self.fail(e))?;
            self.streaming = true;
        }
        let mut previous: Option<(Frame, f64)> = None;
        let (frame, level) = loop {
            let (frame, level) = self.next()?;
            let Some(settler) = self.pending.as_mut() else {
                break (frame, level);
            };
            match settler.judge(level) {
                Verdict::Discard => previous = Some((frame, level)),
                Verdict::AcceptThis => break (frame, level),
                Verdict::AcceptPrevious => break previous.take().unwrap_or((frame, level)),
                Verdict::GiveUp => {
                    self.pending = None;
                    return Err(DeviceError::new(
                        DeviceErrorKind::Timeout,
                        &self.info.id,
                        format!(
                            "exposure change to {} s not seen in frame brightness within {} frames; \
                             the scene changed or the camera ignores exposure_absolute",
                            self.units as f64 * EXPOSURE_UNIT_S,
                            self.config.settle.max_frames
                        ),
                    ));
                }
            }
        };
        self.pending = None;
        self.reference = Some(Reference {
            level,
            units: self.units,
            gain: self.gain,
        });
        Ok(frame)
    }

    fn capture_dark(&mut self) -> Result<Frame, DeviceError> {
        Err(DeviceError::unsupported(
            &self.info.id,
            "a UVC camera has no shutter; cap the lens and capture ordinary frames",
        ))
    }
}
