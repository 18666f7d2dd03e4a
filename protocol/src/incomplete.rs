//! Where a capture stands: the job `POST /api/v1/captures` starts, and the folders without a
//! complete record (`GET /api/v1/captures/incomplete`, `incomplete.json` in such a folder).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Where an unfinished capture stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum IncompleteState {
    /// Being taken by this daemon now.
    Running,
    /// Ended by an e-stop or a cancel; its frames are kept.
    Aborted,
    /// Ended by an error; the reason says which.
    Failed,
    /// Begun by a daemon that stopped (killed, crashed, power lost) before it finished.
    Interrupted,
    /// A folder whose record is missing, unreadable or names another capture (a copied folder).
    Damaged,
}

/// `incomplete.json`: written when a capture folder is made, rewritten when the capture
/// fails or is aborted, removed once the record is in place.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IncompleteMarker {
    pub state: IncompleteState,
    /// Camera id of the capture.
    pub camera: String,
    pub started_unix_s: f64,
    /// Why it ended (failed, aborted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// One file in an incomplete folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IncompleteFile {
    pub name: String,
    pub bytes: u64,
    /// A temporary file (`.part-*`) whose write never finished.
    pub partial: bool,
}

/// A capture folder that is not a complete capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IncompleteCapture {
    /// Folder name under `captures/`.
    pub id: String,
    pub state: IncompleteState,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub started_unix_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    pub files: Vec<IncompleteFile>,
    /// Total size of the files, bytes.
    pub bytes: u64,
}

/// Where a capture stands, as `GET /api/v1/captures/{id}` shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum CaptureState {
    Running,
    /// The record is written; `record` holds it.
    Complete,
    Aborted,
    Failed,
    Interrupted,
    Damaged,
}

/// A capture as a job: what `POST /api/v1/captures` answers (202) and `GET .../{id}` shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CaptureJob {
    pub id: String,
    pub state: CaptureState,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub started_unix_s: Option<f64>,
    /// Frames stored so far (known while this daemon runs the capture, and once complete).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames_done: Option<u32>,
    /// Frames the capture takes, as now known (darks the library covers drop out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames_total: Option<u32>,
    /// Why it ended without a record.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<crate::ErrorDetail>,
    /// The record, once complete.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record: Option<crate::CaptureRecord>,
}
