//! Capture requests and the records stored with every capture.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::PixelFormat;

/// Most exposures one capture takes.
pub const MAX_EXPOSURES: usize = 64;
/// Most dark frames per exposure.
pub const MAX_DARKS: u32 = 16;

/// Body of `POST /api/v1/captures`. The exposures and ISO must also lie within the camera's
/// capabilities (`GET /api/v1/devices/{id}`): `exposure_min_s`..`exposure_max_s`, `iso_values`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"camera": "camera", "exposures_s": [0.004, 0.016], "darks": 1, "hdr": true}))]
pub struct CaptureRequest {
    /// Id of the camera device.
    pub camera: String,
    /// Exposure times in seconds, one frame each; required unless `auto_bracket`.
    #[serde(default)]
    #[schema(max_items = 64)]
    pub exposures_s: Vec<f64>,
    /// Let the camera choose a bracket from a metering frame.
    #[serde(default)]
    pub auto_bracket: bool,
    /// One of the camera's `iso_values`; 100 (or its lowest) when absent. `200.0` reads as 200.
    #[serde(default, deserialize_with = "crate::whole::optional_u32")]
    #[schema(minimum = 1, maximum = 409600)]
    pub iso: Option<u32>,
    /// Dark frames per exposure time, taken with the lens capped.
    #[serde(default)]
    #[schema(minimum = 0, maximum = 16)]
    pub darks: u32,
    /// What `darks` do with the camera's dark library (RAW frames only); `reuse` when absent.
    #[serde(default)]
    pub dark_library: crate::DarkLibraryMode,
    /// Merge the frames into a linear HDR image (`hdr.exr`).
    #[serde(default)]
    pub hdr: bool,
    #[serde(default)]
    pub format: Option<PixelFormat>,
    /// Spacing of an automatic bracket in stops (EV); 2 when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 3.0)]
    pub ev_step: Option<f64>,
    /// Register the capture to the object's mesh by its silhouette in the HDR (implies `hdr`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub register: Option<RegisterRequest>,
}

/// What `register` of a capture request names: the mesh, the intrinsics and the start.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RegisterRequest {
    /// The object's mesh (.obj or .ply, metres) on the daemon's machine; a simulated camera
    /// defaults to the simulated object's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh: Option<String>,
    /// Intrinsics JSON (as `lumitexel calibrate-lens` writes) on the daemon's machine; else the
    /// camera's configured `intrinsics` file, else the simulated camera's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intrinsics: Option<String>,
    /// Where the pose search begins; when absent, `commanded` where the rig can tell where the
    /// camera should stand (simulated rigs), else `auto`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<RegistrationStart>,
}

/// Where a registration's pose search began.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RegistrationStart {
    /// The automatic search over 48 orientations.
    Auto,
    /// The pose the rig's axis positions call for.
    Commanded,
}

/// A registered camera in OpenCV's convention (x_cam = R·x_mesh + t, metres, +z forward, y
/// down), as `lumitexel register` prints it and `registration.json` stores it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RegistrationResult {
    /// Rotation, rows.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    pub t: [f64; 3],
    /// Focal lengths and principal point, pixels.
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub fov_x_deg: f64,
    /// Mean distance between the photo's and the mesh's outlines, pixels.
    pub residual: f64,
    /// 0..1; below 0.5 the pose should not be trusted.
    pub confidence: f64,
    pub start: RegistrationStart,
    /// Time the search took.
    pub seconds: f64,
    pub evaluations: usize,
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// A camera pose in OpenCV's convention (x_cam = R·x_mesh + t, metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CameraPose {
    /// Rotation, rows.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    pub t: [f64; 3],
}

/// The registration of a capture: its inputs, and its result or why there is none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CaptureRegistration {
    /// The mesh used: its path, or `simulated object <name>`.
    pub mesh: String,
    /// Where the intrinsics came from: a path, or `simulated camera <id>`.
    pub intrinsics: String,
    /// The pose the rig's axis positions call for, where the search started from it: how far
    /// `result` lies from it is how far the rig stood from where it was told to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub commanded: Option<CameraPose>,
    /// `registration.json`, holding `result`; absent when the registration failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<StoredFile>,
    /// The pose found, however good (see its `confidence`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub result: Option<RegistrationResult>,
    /// Why no pose was found (no silhouette in the HDR, a mesh the search cannot use); the
    /// frames and the HDR are stored regardless.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<RegistrationFailure>,
}

/// A registration that found no pose.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct RegistrationFailure {
    /// `no_silhouette`, `invalid` or `internal`.
    pub code: String,
    /// The input at fault, such as `register.mesh` or `hdr`.
    pub field: String,
    pub message: String,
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
    /// The file as the camera wrote and delivered it (JPEG, RAW), for cameras that deliver
    /// files (gphoto2): `frame_NNN.<its extension>`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub original: Option<StoredFile>,
    pub sequence: u64,
    /// How many times the frame was taken again after coming out wrong (0 or 1).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub retakes: u32,
}

fn is_zero(n: &u32) -> bool {
    *n == 0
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
    /// How `hdr` was made: units, darks matched, channels no frame measured, response curve.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub merge: Option<MergeRecord>,
    /// The camera's noise model at capture time, when it states one; offline merges use it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<crate::SensorNoiseModel>,
    /// Master darks of the camera's dark library this capture reused or added.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dark_library: Option<crate::DarkLibraryRecord>,
    /// The bracket an automatic capture chose, and the metering that led to it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bracket: Option<BracketRecord>,
    /// The camera registered from the HDR's silhouette, when `register` was asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub registration: Option<CaptureRegistration>,
    /// Rig state at capture time: axis positions and lamp settings by device id.
    pub rig: Vec<RigDeviceState>,
}

/// Units of a merged HDR image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RadianceUnits {
    /// W m⁻² sr⁻¹, through the camera's radiometric calibration.
    RadianceWM2Sr,
    /// Sensor counts above black per second at ISO 100 (RAW frames, no calibration).
    DnPerSIso100,
    /// Exposure of the recovered response curve per second at ISO 100, byte 128 ↦ 1 (8-bit
    /// frames: the curve fixes the shape, not the scale).
    ResponseRelative,
}

/// How a master dark was matched to a light frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DarkMatchKind {
    /// Taken at the frame's exposure, ISO and temperature.
    Exact,
    /// Taken at another exposure and scaled by the exposure ratio.
    Scaled,
}

/// The master dark subtracted from one light frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DarkUse {
    /// Index of the light frame in the capture.
    pub frame: u32,
    pub kind: DarkMatchKind,
    /// Exposure of the master dark, seconds.
    pub dark_exposure_s: f64,
    /// Factor on the master's signal (1 for exact matches).
    pub scale: f64,
    /// Dark frames the master was made from.
    pub dark_frames: usize,
    /// Id of the master in the camera's dark library, when it came from there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub master: Option<String>,
}

/// How a capture's light frames were merged into `hdr.exr`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MergeRecord {
    pub units: RadianceUnits,
    /// Master darks used, one per light frame that had one.
    #[serde(default)]
    pub darks: Vec<DarkUse>,
    /// Channel values saturated in every frame (filled from the shortest exposure, a lower bound).
    pub saturated: usize,
    /// Channel values too dark in every frame (filled from the longest unsaturated exposure).
    pub unexposed: usize,
    /// The response curve recovered from an 8-bit bracket (`response.json`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub response: Option<StoredFile>,
    /// Anything the merge had to assume (a default noise model, frames without darks).
    #[serde(default)]
    pub notes: Vec<String>,
}

/// What automatic bracketing measured and chose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct BracketRecord {
    /// Metering exposures taken, in order, seconds.
    pub metering_s: Vec<f64>,
    /// Spacing asked for, stops.
    pub ev_step: f64,
    /// Exposure times chosen, shortest first, seconds.
    pub exposures_s: Vec<f64>,
    /// Brightest and dimmest object radiance the metering saw, ISO-100 DN per second.
    pub brightest_dn_s: f64,
    pub dimmest_dn_s: f64,
    /// Anything the choice could not satisfy (a range beyond the camera's exposures).
    #[serde(default)]
    pub notes: Vec<String>,
}

/// Position of an axis or setting of a lamp when a capture was taken.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RigDeviceState {
    pub device: String,
    pub status: crate::DeviceStatus,
}
