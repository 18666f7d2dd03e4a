//! One concrete device error: a kind generic code can act on, the device, and the driver's cause.

use std::fmt;

/// What went wrong, coarse enough for generic code to decide (retry, pause, tell the user).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DeviceErrorKind {
    Timeout,
    Disconnected,
    Busy,
    OutOfRange,
    Unsupported,
    NotHomed,
    Alarm,
    Protocol,
    PermissionDenied,
    /// The device reported a fault of its own; the message carries its words.
    Fault,
    /// A frame or reply arrived but its content is unusable.
    Corrupted,
    /// The person asked to do it (manual placement) declined.
    Cancelled,
    Other,
}

impl DeviceErrorKind {
    /// Stable snake_case code used in API errors and events.
    pub fn code(self) -> &'static str {
        self.error_code().as_str()
    }

    /// The kind as an API error code.
    pub fn error_code(self) -> lumitexel_protocol::ErrorCode {
        use lumitexel_protocol::ErrorCode;
        match self {
            Self::Timeout => ErrorCode::Timeout,
            Self::Disconnected => ErrorCode::Disconnected,
            Self::Busy => ErrorCode::Busy,
            Self::OutOfRange => ErrorCode::OutOfRange,
            Self::Unsupported => ErrorCode::Unsupported,
            Self::NotHomed => ErrorCode::NotHomed,
            Self::Alarm => ErrorCode::Alarm,
            Self::Protocol => ErrorCode::Protocol,
            Self::PermissionDenied => ErrorCode::PermissionDenied,
            Self::Fault => ErrorCode::DeviceFault,
            Self::Corrupted => ErrorCode::Corrupted,
            Self::Cancelled => ErrorCode::Cancelled,
            Self::Other => ErrorCode::DeviceError,
        }
    }
}

/// A device failure naming the device, with the driver's own error as the source.
#[derive(Debug, thiserror::Error)]
pub struct DeviceError {
    pub kind: DeviceErrorKind,
    pub device: String,
    pub message: String,
    #[source]
    pub source: Option<Box<dyn std::error::Error + Send + Sync>>,
}

impl fmt::Display for DeviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.device, self.message)
    }
}

impl DeviceError {
    pub fn new(
        kind: DeviceErrorKind,
        device: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self {
            kind,
            device: device.into(),
            message: message.into(),
            source: None,
        }
    }

    /// Attach the driver's own error as the cause.
    pub fn with_source(mut self, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        self.source = Some(Box::new(source));
        self
    }

    pub fn kind(&self) -> DeviceErrorKind {
        self.kind
    }

    pub fn out_of_range(device: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(DeviceErrorKind::OutOfRange, device, message)
    }

    pub fn unsupported(device: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(DeviceErrorKind::Unsupported, device, message)
    }
}
