//! The error body every failing API call answers with.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// `{ "error": { "code": "...", "message": "..." } }`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

/// Machine-readable code plus a message naming the field or device at fault.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct ErrorDetail {
    pub code: ErrorCode,
    pub message: String,
    /// The request field that was wrong, where one was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// The device that failed, where one did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
}

/// Every code an error body can carry: one closed list, so a client can match on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// A malformed body, query or path; `field` names it.
    BadRequest,
    /// No token, or the wrong one.
    Unauthorized,
    NotFound,
    MethodNotAllowed,
    PayloadTooLarge,
    UnsupportedMediaType,
    RangeNotSatisfiable,
    /// A request value that makes no sense; `field` names it.
    Invalid,
    /// A value outside what the device or the daemon accepts; `field` names it.
    OutOfRange,
    /// The device is of another kind than the call needs.
    WrongKind,
    /// The device is held by another move or capture.
    Busy,
    /// The emergency stop is latched.
    Estopped,
    /// A capture ended by an e-stop or a cancel.
    Aborted,
    /// The rig moved or changed while a capture was taken.
    RigChanged,
    /// A dark frame taken by hand was not dark.
    LensUncovered,
    /// Frames still came out wrong after a retake.
    VerifyFailed,
    /// Only incomplete capture folders are removed.
    Complete,
    /// The capture has ended already.
    NotRunning,
    /// An axis stopped before it arrived.
    Interrupted,
    /// A capture without an image to preview.
    NoPreview,
    // The device error kinds:
    Timeout,
    Disconnected,
    Unsupported,
    NotHomed,
    Alarm,
    Protocol,
    PermissionDenied,
    DeviceFault,
    Corrupted,
    Cancelled,
    DeviceError,
    /// A bug in the daemon; the message says where.
    Internal,
}

impl ErrorCode {
    /// The code as it appears in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorCode::BadRequest => "bad_request",
            ErrorCode::Unauthorized => "unauthorized",
            ErrorCode::NotFound => "not_found",
            ErrorCode::MethodNotAllowed => "method_not_allowed",
            ErrorCode::PayloadTooLarge => "payload_too_large",
            ErrorCode::UnsupportedMediaType => "unsupported_media_type",
            ErrorCode::RangeNotSatisfiable => "range_not_satisfiable",
            ErrorCode::Invalid => "invalid",
            ErrorCode::OutOfRange => "out_of_range",
            ErrorCode::WrongKind => "wrong_kind",
            ErrorCode::Busy => "busy",
            ErrorCode::Estopped => "estopped",
            ErrorCode::Aborted => "aborted",
            ErrorCode::RigChanged => "rig_changed",
            ErrorCode::LensUncovered => "lens_uncovered",
            ErrorCode::VerifyFailed => "verify_failed",
            ErrorCode::Complete => "complete",
            ErrorCode::NotRunning => "not_running",
            ErrorCode::Interrupted => "interrupted",
            ErrorCode::NoPreview => "no_preview",
            ErrorCode::Timeout => "timeout",
            ErrorCode::Disconnected => "disconnected",
            ErrorCode::Unsupported => "unsupported",
            ErrorCode::NotHomed => "not_homed",
            ErrorCode::Alarm => "alarm",
            ErrorCode::Protocol => "protocol",
            ErrorCode::PermissionDenied => "permission_denied",
            ErrorCode::DeviceFault => "device_fault",
            ErrorCode::Corrupted => "corrupted",
            ErrorCode::Cancelled => "cancelled",
            ErrorCode::DeviceError => "device_error",
            ErrorCode::Internal => "internal",
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::ErrorCode;

    #[test]
    fn events_and_rig_answers_carry_only_known_codes() {
        let event = |code: &str| {
            serde_json::from_str::<crate::Event>(&format!(
                r#"{{"type":"device_error","device":"arm","code":"{code}","message":"m"}}"#
            ))
        };
        assert!(matches!(
            event("timeout").unwrap(),
            crate::Event::DeviceError {
                code: ErrorCode::Timeout,
                ..
            }
        ));
        assert!(event("made_up").is_err());
        let failure = r#"{"device":"arm","code":"made_up","message":"m"}"#;
        assert!(serde_json::from_str::<crate::DeviceFailure>(failure).is_err());
    }

    #[test]
    fn codes_read_as_they_serialise() {
        for code in [
            ErrorCode::BadRequest,
            ErrorCode::DeviceFault,
            ErrorCode::RigChanged,
        ] {
            let json = serde_json::to_value(code).unwrap();
            assert_eq!(json, code.as_str());
            assert_eq!(serde_json::from_value::<ErrorCode>(json).unwrap(), code);
        }
    }
}
