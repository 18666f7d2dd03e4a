//! Events streamed over the WebSocket at `/api/v1/events`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::{DeviceState, DeviceStatus, Prompt, PromptClosed};

/// An event the daemon sent lately, with when (`GET /api/v1/events/recent`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RecentEvent {
    /// Milliseconds since the Unix epoch when it was sent.
    pub unix_ms: u64,
    pub event: Event,
}

/// One event; `type` names the variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
    /// A device changed state (idle, moving, faulted, ...).
    DeviceState {
        device: String,
        state: DeviceState,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        status: Option<DeviceStatus>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        message: Option<String>,
    },
    /// A command to a device failed.
    DeviceError {
        device: String,
        code: crate::ErrorCode,
        message: String,
    },
    /// A capture began.
    CaptureStarted {
        capture: String,
        camera: String,
        /// Frames it takes at most: fewer where the dark library has the darks.
        frames: u32,
    },
    /// One frame of a capture is on disk.
    FrameStored {
        capture: String,
        index: u32,
        /// Frames the capture takes, as far as known (exact once its darks are planned).
        of: u32,
    },
    /// A capture's frames are taken and merged and its pose is being registered to the mesh
    /// (seconds of computation before `capture_done`).
    CaptureRegistering { capture: String },
    /// A capture is complete and its record stored.
    CaptureDone { capture: String },
    /// A capture failed; frames stored so far stay on disk.
    CaptureFailed { capture: String, message: String },
    /// Every axis was stopped and every lamp switched off; moves and lamp-on are refused
    /// until the stop is reset.
    EmergencyStop { reason: String },
    /// The latched emergency stop was released (`POST /api/v1/estop/reset`).
    EmergencyStopReset,
    /// A person is asked to do something (`GET /api/v1/prompts` lists what is open).
    PromptOpened { prompt: Prompt },
    /// A prompt was answered, cancelled, timed out or withdrawn.
    PromptClosed { closed: PromptClosed },
    /// A session changed state or began a step.
    SessionChanged { session: crate::SessionStatus },
}
