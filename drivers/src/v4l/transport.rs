//! The seam at the V4L2 boundary: the few calls the driver makes (controls, format, mmap
//! streaming, a frame with a timeout). The kernel one is behind the `v4l` feature; tests plug
//! in a replay of a recorded camera.

use std::time::Duration;

/// The UVC controls the driver uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Control {
    /// `V4L2_CID_EXPOSURE_AUTO` (menu: 1 manual, 3 aperture priority).
    ExposureAuto,
    /// `V4L2_CID_EXPOSURE_ABSOLUTE`, in 100 µs units.
    ExposureAbsolute,
    /// `V4L2_CID_GAIN`, in the camera's own units.
    Gain,
}

/// `V4L2_EXPOSURE_MANUAL`.
pub const EXPOSURE_MANUAL: i64 = 1;
/// Seconds per unit of `V4L2_CID_EXPOSURE_ABSOLUTE`.
pub const EXPOSURE_UNIT_S: f64 = 100e-6;

impl Control {
    pub const ALL: [Self; 3] = [Self::ExposureAuto, Self::ExposureAbsolute, Self::Gain];

    /// The V4L2 control id.
    pub fn cid(self) -> u32 {
        match self {
            Self::ExposureAuto => 0x009a_0901,
            Self::ExposureAbsolute => 0x009a_0902,
            Self::Gain => 0x0098_0913,
        }
    }

    /// The name `v4l2-ctl` prints.
    pub fn name(self) -> &'static str {
        match self {
            Self::ExposureAuto => "exposure_auto",
            Self::ExposureAbsolute => "exposure_absolute",
            Self::Gain => "gain",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// What `VIDIOC_QUERYCTRL` says of a control.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlRange {
    pub min: i64,
    pub max: i64,
    pub step: i64,
    pub default: i64,
}

impl ControlRange {
    /// `value` clamped into the range and onto its steps.
    pub fn snap(&self, value: i64) -> i64 {
        let step = self.step.max(1);
        let clamped = value.clamp(self.min, self.max);
        let snapped = self.min + ((clamped - self.min) + step / 2) / step * step;
        snapped.min(self.max)
    }
}

/// Pixel formats the driver converts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FourCc {
    /// 4:2:2 packed Y U Y V, 8 bits.
    Yuyv,
    /// Motion JPEG: one JPEG per frame.
    Mjpeg,
    /// 8-bit greyscale.
    Grey,
    /// 16-bit little-endian greyscale.
    Y16,
}

impl FourCc {
    pub fn code(self) -> [u8; 4] {
        match self {
            Self::Yuyv => *b"YUYV",
            Self::Mjpeg => *b"MJPG",
            Self::Grey => *b"GREY",
            Self::Y16 => *b"Y16 ",
        }
    }

    pub fn from_code(code: [u8; 4]) -> Option<Self> {
        [Self::Yuyv, Self::Mjpeg, Self::Grey, Self::Y16]
            .into_iter()
            .find(|f| f.code() == code)
    }

    /// The name in options and sequence files (`yuyv`, `mjpeg`, `grey`, `y16`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Yuyv => "yuyv",
            Self::Mjpeg => "mjpeg",
            Self::Grey => "grey",
            Self::Y16 => "y16",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        [Self::Yuyv, Self::Mjpeg, Self::Grey, Self::Y16]
            .into_iter()
            .find(|f| f.name() == name.to_ascii_lowercase())
    }
}

/// The format the device agreed to (`VIDIOC_S_FMT` may change size and stride).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamFormat {
    pub fourcc: FourCc,
    pub width: u32,
    pub height: u32,
    /// Bytes per line (0 for compressed formats).
    pub stride: u32,
}

/// One dequeued buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawFrame {
    /// The bytes used, no padding.
    pub data: Vec<u8>,
    /// The driver's frame counter; gaps are frames the camera dropped.
    pub sequence: u32,
}

/// A failure of a V4L2 call.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum V4lError {
    #[error("no frame within {0:?}")]
    Timeout(Duration),
    #[error("camera has no control `{0}`")]
    NoControl(&'static str),
    #[error("camera cannot deliver {0}")]
    NoFormat(String),
    #[error("device gone: {0}")]
    Disconnected(String),
    #[error("permission denied: {0}")]
    PermissionDenied(String),
    #[error("device busy: {0}")]
    Busy(String),
    #[error("{call}: {message}")]
    Call { call: &'static str, message: String },
}

/// The V4L2 calls of one capture device.
pub trait V4lDevice: Send {
    /// Card, driver and bus as `VIDIOC_QUERYCAP` names them.
    fn describe(&self) -> String;
    fn control_range(&mut self, control: Control) -> Result<ControlRange, V4lError>;
    fn set_control(&mut self, control: Control, value: i64) -> Result<(), V4lError>;
    fn get_control(&mut self, control: Control) -> Result<i64, V4lError>;
    fn set_format(
        &mut self,
        fourcc: FourCc,
        width: u32,
        height: u32,
    ) -> Result<StreamFormat, V4lError>;
    /// Map `buffers` buffers and start streaming.
    fn start_stream(&mut self, buffers: u32) -> Result<(), V4lError>;
    /// The next filled buffer, waiting at most `timeout`.
    fn next_frame(&mut self, timeout: Duration) -> Result<RawFrame, V4lError>;
}

impl V4lDevice for Box<dyn V4lDevice> {
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn control_range(&mut self, control: Control) -> Result<ControlRange, V4lError> {
        (**self).control_range(control)
    }
    fn set_control(&mut self, control: Control, value: i64) -> Result<(), V4lError> {
        (**self).set_control(control, value)
    }
    fn get_control(&mut self, control: Control) -> Result<i64, V4lError> {
        (**self).get_control(control)
    }
    fn set_format(
        &mut self,
        fourcc: FourCc,
        width: u32,
        height: u32,
    ) -> Result<StreamFormat, V4lError> {
        (**self).set_format(fourcc, width, height)
    }
    fn start_stream(&mut self, buffers: u32) -> Result<(), V4lError> {
        (**self).start_stream(buffers)
    }
    fn next_frame(&mut self, timeout: Duration) -> Result<RawFrame, V4lError> {
        (**self).next_frame(timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snap_clamps_and_rounds_to_steps() {
        let r = ControlRange {
            min: 3,
            max: 2047,
            step: 2,
            default: 166,
        };
        assert_eq!(
            (r.snap(0), r.snap(5000), r.snap(4), r.snap(6)),
            (3, 2047, 5, 7)
        );
        assert_eq!(FourCc::from_code(*b"MJPG"), Some(FourCc::Mjpeg));
        assert_eq!(FourCc::from_name("Y16"), Some(FourCc::Y16));
    }
}
