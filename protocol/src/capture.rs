//! Capture requests and the records stored with every capture.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::PixelFormat;

/// Body of `POST /api/v1/captures`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CaptureRequest {
    /// Id of the camera device.
    pub camera: String,
    /// Exposure times in seconds, one frame each.
    #[serde(default)]
    pub exposures_s: Vec<f64>,
    /// Let the camera choose a bracket from a metering frame.
    #[serde(default)]
    pub auto_bracket: bool,
    #[serde(default)]
    pub iso: Option<u32>,
    /// Dark frames per exposure time, taken with the lens capped.
    #[serde(default)]
    pub darks: u32,
    /// Merge the frames into a linear HDR image (`hdr.exr`).
    #[serde(default)]
    pub hdr: bool,
    #[serde(default)]
    pub format: Option<PixelFormat>,
}

/// Role of a frame within a capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrameRole {
    Light,
    Dark,
}

/// Settings a frame was really taken with, as read back from the device.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FrameSettings {
    pub exposure_s: f64,
    pub iso: u32,
    pub format: PixelFormat,
    pub bit_depth: u32,
    /// Sensor value of no light (RAW), in the frame's units.
    pub black_level: f64,
    /// Largest sensor value before saturation, in the frame's units.
    pub white_level: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature_c: Option<f64>,
    pub lens_capped: bool,
}

/// A file stored with a capture, with the checksum that travels with it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct StoredFile {
    /// Path relative to the capture folder.
    pub name: String,
    pub bytes: u64,
    pub sha256: String,
    /// Address to download it from (supports HTTP Range).
    pub url: String,
}

/// One frame of a capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FrameRecord {
    pub index: u32,
    pub role: FrameRole,
    pub settings: FrameSettings,
    /// The frame as a 16-bit PNG (RAW-like) or 8-bit PNG, exactly as the camera delivered it.
    pub image: StoredFile,
    /// The same values as linear f32, (value − black) / (white − black); RAW frames only,
    /// absent for `rgb8` frames, whose values pass through a non-linear response curve.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exr: Option<StoredFile>,
    /// Noise-free radiance the simulated sensor received (simulated cameras only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<StoredFile>,
    pub sequence: u64,
}

/// The record of a capture, stored as `capture.json` and returned by the API.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CaptureRecord {
    pub id: String,
    pub camera: String,
    /// Seconds since the Unix epoch when the capture started.
    pub started_unix_s: f64,
    pub request: CaptureRequest,
    pub frames: Vec<FrameRecord>,
    /// Merged linear radiance, when `hdr` was asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hdr: Option<StoredFile>,
    /// Noise-free radiance matching `hdr` (simulated cameras only), kept only when every light
    /// frame of the capture saw the same radiance; each frame's own truth is in its record.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<StoredFile>,
    /// Rig state at capture time: axis positions and lamp settings by device id.
    pub rig: Vec<RigDeviceState>,
}

/// Position of an axis or setting of a lamp when a capture was taken.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RigDeviceState {
    pub device: String,
    pub status: crate::DeviceStatus,
}
