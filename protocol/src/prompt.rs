//! Operator prompts: what a person is asked to do (manual placement, later a session's
//! confirmations), and their answer.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A prompt waiting for a person, as `GET /api/v1/prompts` lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Prompt {
    /// Unique while the daemon runs; answer at `POST /api/v1/prompts/{id}`.
    pub id: String,
    /// What to do, for a person: units named, angles in degrees, lengths in millimetres.
    pub message: String,
    /// Device the prompt stands in for, where one does.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
    /// Target the device would have moved to, radians or metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<f64>,
    /// Session that asked, where one did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub session: Option<String>,
    /// A session's view placement: where camera and lamp go, and the two previews.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub placement: Option<PromptPlacement>,
    /// When the prompt opened, milliseconds since the Unix epoch.
    pub created_unix_ms: u64,
    /// How long it waits for an answer before the command fails with `timeout`, seconds.
    pub timeout_s: f64,
}

/// Where a manual session asks a person to put camera and lamp for a view (seed section 7.8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PromptPlacement {
    /// The session's view this placement is for (0-based).
    pub view: u32,
    /// `silhouette` (camera to its place, lamp beside it) or `view` (lamp to its place).
    pub step: String,
    /// Where the camera goes; absent: leave it where it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<Spherical>,
    /// Where the lamp goes; absent: leave it where it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lamp: Option<Spherical>,
    /// The rig's axes at the placement, radians or metres, by device id.
    pub axes: std::collections::BTreeMap<String, f64>,
    /// Preview rendered from the proposed camera (PNG, a path under the API).
    pub camera_preview: String,
    /// Preview rendered from the proposed light: what the lamp will light (PNG).
    pub light_preview: String,
}

/// A position about the object's centre in the object's frame (azimuth from its +x towards
/// +y, elevation above its base plane).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Spherical {
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
    pub distance_m: f64,
}

/// Body of `POST /api/v1/prompts/{id}`: `{ "done": true }` (optionally with
/// `reported_position`) or `{ "cancel": true }`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PromptAnswer {
    /// Done as asked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub done: Option<bool>,
    /// Where the person measured the device, radians or metres; the target when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reported_position: Option<f64>,
    /// Declined: the command that asked fails with `cancelled`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cancel: Option<bool>,
}

/// How a prompt ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PromptOutcome {
    Done,
    Cancelled,
    /// Nobody answered within its timeout.
    TimedOut,
    /// The command that asked no longer needs it (the move was stopped).
    Withdrawn,
}

/// A prompt that ended: the answer of `POST /api/v1/prompts/{id}` and the `prompt_closed` event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PromptClosed {
    pub id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub session: Option<String>,
    pub outcome: PromptOutcome,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reported_position: Option<f64>,
}
