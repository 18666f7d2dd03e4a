//! What a failure calls for: a retry, a pause until the e-stop is released or the disk freed,
//! asking the person again, or an end.

use super::{Outcome, RETRIES, SessionError};
use crate::capture::CaptureError;
use crate::motion::MotionError;
use crate::rig::Rig;

/// What a failure calls for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum FaultKind {
    /// The e-stop is latched: pause until it is released.
    Estop,
    /// A device failed: try the view again, then pause.
    Retry,
    /// Writing or reading the folder back failed (disk full, permissions): pause at once.
    Pause,
    /// A person did not confirm: pause; resuming asks again.
    Operator,
    /// Nothing a retry or a resume mends.
    Fatal,
}

impl SessionError {
    pub(super) fn kind(&self, rig: &Rig) -> FaultKind {
        if rig.latch().is_latched() {
            return FaultKind::Estop;
        }
        match self {
            SessionError::Placing { error, .. } | SessionError::Calibrating(error) => match error {
                MotionError::Estopped { .. } => FaultKind::Estop,
                MotionError::OutOfRange { .. } | MotionError::NotAnAxis { .. } => FaultKind::Fatal,
                _ => FaultKind::Retry,
            },
            SessionError::Capture { error, .. } => match error {
                CaptureError::Estopped { .. } | CaptureError::Aborted { .. } => FaultKind::Estop,
                CaptureError::Storage(_) => FaultKind::Pause,
                CaptureError::Invalid { .. }
                | CaptureError::UnknownDevice(_)
                | CaptureError::NotACamera { .. } => FaultKind::Fatal,
                _ => FaultKind::Retry,
            },
            SessionError::Lamp { .. } => FaultKind::Retry,
            SessionError::Operator { .. } | SessionError::Interrupted => FaultKind::Operator,
            SessionError::Folder(_)
            | SessionError::Journal(_)
            | SessionError::Unreadable { .. } => FaultKind::Pause,
            _ => FaultKind::Fatal,
        }
    }
}

/// The pause a failure ends in, or the failure itself where no resume mends it.
pub(super) fn halt(error: SessionError, rig: &Rig) -> Result<Outcome, SessionError> {
    let fault = match error.kind(rig) {
        FaultKind::Estop => format!(
            "{error}; the e-stop is latched: release it (POST /api/v1/estop/reset) and resume"
        ),
        FaultKind::Retry => {
            format!("{error}; {RETRIES} retries did not help: check the device and resume")
        }
        FaultKind::Pause => {
            format!("{error}; free space or fix the folder's permissions and resume")
        }
        FaultKind::Operator => format!("{error}; resume to be asked again"),
        FaultKind::Fatal => return Err(error),
    };
    tracing::warn!("session paused: {fault}");
    Ok(Outcome::Paused { fault: Some(fault) })
}
