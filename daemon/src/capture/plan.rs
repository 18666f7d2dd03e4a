//! Checking a capture request against the rig and the camera's capabilities, before any
//! device is told anything; defaults filled in.

use std::sync::Arc;

use lumitexel_protocol::{
    CameraCapabilities, Capabilities, CaptureRequest, DarkLibraryMode, PixelFormat,
};

use super::CaptureError;
use super::bracket::{DEFAULT_EV_STEP, MAX_EV_STEP};
use super::hdr::{MIN_CURVE_EXPOSURES, MergeError};
use crate::actor::DeviceHandle;
use crate::rig::Rig;
use lumitexel_protocol::ErrorCode;
pub use lumitexel_protocol::{MAX_DARKS, MAX_EXPOSURES};

/// Relative difference between asked and read-back exposure that counts as not applied.
pub const EXPOSURE_TOLERANCE: f64 = 0.01;

fn invalid(
    field: impl Into<String>,
    code: lumitexel_protocol::ErrorCode,
    message: impl Into<String>,
) -> CaptureError {
    CaptureError::Invalid {
        field: field.into(),
        code,
        message: message.into(),
    }
}

/// A checked request: everything the run needs, with defaults filled in.
#[derive(Clone)]
pub struct Plan {
    pub camera: Arc<DeviceHandle>,
    pub capabilities: CameraCapabilities,
    pub exposures_s: Vec<f64>,
    pub iso: u32,
    pub format: PixelFormat,
    pub darks: u32,
    pub dark_library: DarkLibraryMode,
    pub hdr: bool,
    /// Exposures come from metering frames (`exposures_s` is filled in by the run).
    pub auto_bracket: bool,
    /// Spacing of an automatic bracket, stops.
    pub ev_step: f64,
    /// The camera cannot cover its own lens: a person is asked to cap it for the darks.
    pub darks_by_hand: bool,
}

impl Plan {
    /// Frames the capture takes at most (fewer where the dark library has the darks).
    pub fn frame_count(&self) -> u32 {
        (self.exposures_s.len() as u32) * (1 + self.darks)
    }

    /// Whether the camera's dark library serves this capture: darks asked, RAW frames, not `off`.
    pub fn uses_dark_library(&self) -> bool {
        self.darks > 0
            && self.format == PixelFormat::RawLinear
            && self.dark_library != DarkLibraryMode::Off
    }
}

/// Check `request` against the rig and the camera's capabilities; touches no device.
pub fn plan(rig: &Rig, request: &CaptureRequest) -> Result<Plan, CaptureError> {
    let camera = rig
        .device(&request.camera)
        .map_err(CaptureError::UnknownDevice)?
        .clone();
    let capabilities = match camera.capabilities() {
        Capabilities::Camera(c) => c.clone(),
        _ => {
            return Err(CaptureError::NotACamera {
                device: request.camera.clone(),
                kind: camera.kind(),
            });
        }
    };
    let id = &request.camera;
    if request.auto_bracket && !request.exposures_s.is_empty() {
        return Err(invalid(
            "auto_bracket",
            ErrorCode::Invalid,
            "give exposures_s or auto_bracket, not both",
        ));
    }
    let ev_step = match request.ev_step {
        Some(_) if !request.auto_bracket => {
            return Err(invalid(
                "ev_step",
                ErrorCode::Invalid,
                "ev_step spaces an automatic bracket; set auto_bracket too",
            ));
        }
        Some(ev) if !(ev > 0.0 && ev <= MAX_EV_STEP) => {
            return Err(invalid(
                "ev_step",
                ErrorCode::OutOfRange,
                format!(
                    "ev_step {ev} must lie in (0, {MAX_EV_STEP}] stops so that neighbouring frames overlap"
                ),
            ));
        }
        Some(ev) => ev,
        None => DEFAULT_EV_STEP,
    };
    if request.exposures_s.is_empty() && !request.auto_bracket {
        return Err(invalid(
            "exposures_s",
            ErrorCode::Invalid,
            "give at least one exposure time in seconds",
        ));
    }
    if request.exposures_s.len() > MAX_EXPOSURES {
        return Err(invalid(
            "exposures_s",
            ErrorCode::OutOfRange,
            format!(
                "{} exposures asked, at most {MAX_EXPOSURES} per capture",
                request.exposures_s.len()
            ),
        ));
    }
    for (i, &e) in request.exposures_s.iter().enumerate() {
        check_exposure(id, &capabilities, e)
            .map_err(|m| invalid(format!("exposures_s[{i}]"), ErrorCode::OutOfRange, m))?;
    }
    if request.iso == Some(0) {
        return Err(invalid(
            "iso",
            ErrorCode::OutOfRange,
            "iso 0: the gain must be positive",
        ));
    }
    let iso = match request.iso {
        Some(iso)
            if !capabilities.iso_values.is_empty() && !capabilities.iso_values.contains(&iso) =>
        {
            let offered: Vec<String> = capabilities.iso_values.iter().map(u32::to_string).collect();
            return Err(invalid(
                "iso",
                ErrorCode::OutOfRange,
                format!(
                    "iso {iso} is not offered by camera `{id}` ({})",
                    offered.join(", ")
                ),
            ));
        }
        Some(iso) => iso,
        None if capabilities.iso_values.is_empty() || capabilities.iso_values.contains(&100) => 100,
        None => capabilities.iso_values[0],
    };
    let format = match request.format {
        Some(f) if !capabilities.formats.is_empty() && !capabilities.formats.contains(&f) => {
            return Err(invalid(
                "format",
                ErrorCode::Invalid,
                format!("camera `{id}` does not deliver {f:?} frames"),
            ));
        }
        Some(f) => f,
        None if capabilities.formats.is_empty()
            || capabilities.formats.contains(&PixelFormat::RawLinear) =>
        {
            PixelFormat::RawLinear
        }
        None => capabilities.formats[0],
    };
    if request.darks > MAX_DARKS {
        return Err(invalid(
            "darks",
            ErrorCode::OutOfRange,
            format!(
                "{} dark frames asked, at most {MAX_DARKS} per exposure",
                request.darks
            ),
        ));
    }
    if request.hdr && format == PixelFormat::Rgb8 && !request.auto_bracket {
        let mut distinct = request.exposures_s.clone();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup_by(|a, b| close(*a, *b));
        if distinct.len() < MIN_CURVE_EXPOSURES {
            let e = MergeError::TooFewExposures(distinct.len());
            return Err(invalid("hdr", ErrorCode::Invalid, e.to_string()));
        }
    }
    let darks_by_hand = request.darks > 0 && !capabilities.lens_cap;
    Ok(Plan {
        camera,
        capabilities,
        exposures_s: request.exposures_s.clone(),
        iso,
        format,
        darks: request.darks,
        dark_library: request.dark_library,
        hdr: request.hdr || request.register.is_some(),
        auto_bracket: request.auto_bracket,
        ev_step,
        darks_by_hand,
    })
}

fn check_exposure(id: &str, caps: &CameraCapabilities, e: f64) -> Result<(), String> {
    if !(e.is_finite() && e > 0.0) {
        return Err(format!(
            "exposure {e} s must be a positive number of seconds"
        ));
    }
    if e < caps.exposure_min_s {
        return Err(format!(
            "exposure {e} s is below camera `{id}` minimum {} s",
            caps.exposure_min_s
        ));
    }
    if e > caps.exposure_max_s {
        return Err(format!(
            "exposure {e} s exceeds camera `{id}` maximum {} s",
            caps.exposure_max_s
        ));
    }
    let longest_step = caps.exposure_steps_s.iter().copied().fold(0.0, f64::max);
    if !caps.exposure_steps_s.is_empty() && (e <= longest_step || !caps.bulb) {
        let nearest = caps
            .exposure_steps_s
            .iter()
            .copied()
            .min_by(|a, b| (a - e).abs().total_cmp(&(b - e).abs()));
        if let Some(nearest) = nearest.filter(|n| !close(*n, e)) {
            return Err(format!(
                "exposure {e} s is not a setting of camera `{id}`; the nearest is {nearest} s"
            ));
        }
    }
    Ok(())
}

/// Whether `a` is `b` within `EXPOSURE_TOLERANCE`.
pub fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= EXPOSURE_TOLERANCE * b.abs()
}
