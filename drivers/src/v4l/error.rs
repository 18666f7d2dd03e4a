//! V4L2 failures as device errors, with advice.

use super::convert::ConvertError;
use super::transport::V4lError;
use crate::{DeviceError, DeviceErrorKind};

/// `e` as a device error of `device`, with `e` as the source.
pub fn device_error(device: &str, e: V4lError) -> DeviceError {
    let (kind, advice) = match &e {
        V4lError::Timeout(_) => (
            DeviceErrorKind::Timeout,
            Some("check the cable; a long exposure needs a longer frame_timeout_s"),
        ),
        V4lError::NoControl(_) | V4lError::NoFormat(_) => (
            DeviceErrorKind::Unsupported,
            Some("`v4l2-ctl --all --list-formats-ext` shows what the camera offers"),
        ),
        V4lError::Disconnected(_) => (
            DeviceErrorKind::Disconnected,
            Some("check the cable, then reopen the device"),
        ),
        V4lError::PermissionDenied(_) => (
            DeviceErrorKind::PermissionDenied,
            Some("add the user to the `video` group"),
        ),
        V4lError::Busy(_) => (
            DeviceErrorKind::Busy,
            Some("another program streams from the camera"),
        ),
        V4lError::Call { .. } => (DeviceErrorKind::Other, None),
    };
    let message = match advice {
        Some(advice) => format!("{e}; {advice}"),
        None => e.to_string(),
    };
    DeviceError::new(kind, device, message).with_source(e)
}

/// A frame that does not convert: corrupted.
pub fn convert_error(device: &str, e: ConvertError) -> DeviceError {
    DeviceError::new(DeviceErrorKind::Corrupted, device, e.to_string()).with_source(e)
}
