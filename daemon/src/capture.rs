//! A capture outside a session: check the request against the camera, then per exposure set,
//! read back, expose, verify and store each frame before the next; darks; optional HDR merge;
//! the record last. The API and `lumitexel capture` both run this.

use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use lumitexel_drivers::{DeviceError, DeviceErrorKind, ExposureSettings, Frame, FrameData};
use lumitexel_protocol::{
    CameraCapabilities, CameraStatus, CaptureRecord, CaptureRequest, DeviceState, DeviceStatus,
    Event, FrameRecord, FrameRole, FrameSettings, PixelFormat, StoredFile,
};

use crate::actor::DeviceHandle;
use crate::hdr::{self, HdrError};
use crate::rig::{Rig, RigError};
use crate::storage::{self, CaptureDir, Storage, StorageError};

/// Most exposures one capture may ask for.
pub const MAX_EXPOSURES: usize = 64;
/// Most dark frames per exposure.
pub const MAX_DARKS: u32 = 16;
/// Relative difference between asked and read-back exposure that counts as not applied.
pub const EXPOSURE_TOLERANCE: f64 = 0.01;

/// Why a capture was refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The request is wrong; nothing was done. `code` is `out_of_range` or `invalid`.
    #[error("{field}: {message}")]
    Invalid {
        field: String,
        code: &'static str,
        message: String,
    },
    #[error(transparent)]
    UnknownDevice(RigError),
    #[error("device `{device}` is a {kind}, not a camera")]
    NotACamera { device: String, kind: &'static str },
    #[error("camera `{camera}` is busy with another capture; wait for it to finish")]
    Busy { camera: String },
    #[error(transparent)]
    Device(DeviceError),
    /// A frame still came out wrong after one retake.
    #[error("camera `{camera}`: {message} (after one retake)")]
    Verify { camera: String, message: String },
    #[error(transparent)]
    Storage(#[from] StorageError),
    #[error(transparent)]
    Hdr(HdrError),
    #[error("internal error: {0}")]
    Internal(String),
}

fn invalid(
    field: impl Into<String>,
    code: &'static str,
    message: impl Into<String>,
) -> CaptureError {
    CaptureError::Invalid {
        field: field.into(),
        code,
        message: message.into(),
    }
}

/// A checked request: everything the run needs, with defaults filled in.
pub struct Plan {
    pub camera: Arc<DeviceHandle>,
    pub capabilities: CameraCapabilities,
    pub exposures_s: Vec<f64>,
    pub iso: u32,
    pub format: PixelFormat,
    pub darks: u32,
    pub hdr: bool,
}

impl Plan {
    pub fn frame_count(&self) -> u32 {
        (self.exposures_s.len() as u32) * (1 + self.darks)
    }
}

/// Check `request` against the rig and the camera's capabilities; touches no device.
pub fn plan(rig: &Rig, request: &CaptureRequest) -> Result<Plan, CaptureError> {
    let camera = rig
        .device(&request.camera)
        .map_err(CaptureError::UnknownDevice)?
        .clone();
    let capabilities = match camera.capabilities() {
        lumitexel_protocol::Capabilities::Camera(c) => c.clone(),
        lumitexel_protocol::Capabilities::Axis(_) => {
            return Err(CaptureError::NotACamera {
                device: request.camera.clone(),
                kind: "axis",
            });
        }
        lumitexel_protocol::Capabilities::Lamp(_) => {
            return Err(CaptureError::NotACamera {
                device: request.camera.clone(),
                kind: "lamp",
            });
        }
    };
    let id = &request.camera;
    if request.auto_bracket {
        return Err(invalid(
            "auto_bracket",
            "invalid",
            "automatic bracketing is not supported yet; list exposures_s",
        ));
    }
    if request.exposures_s.is_empty() {
        return Err(invalid(
            "exposures_s",
            "invalid",
            "give at least one exposure time in seconds",
        ));
    }
    if request.exposures_s.len() > MAX_EXPOSURES {
        return Err(invalid(
            "exposures_s",
            "out_of_range",
            format!(
                "{} exposures asked, at most {MAX_EXPOSURES} per capture",
                request.exposures_s.len()
            ),
        ));
    }
    for (i, &e) in request.exposures_s.iter().enumerate() {
        check_exposure(id, &capabilities, e)
            .map_err(|m| invalid(format!("exposures_s[{i}]"), "out_of_range", m))?;
    }
    if request.iso == Some(0) {
        return Err(invalid(
            "iso",
            "out_of_range",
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
                "out_of_range",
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
                "invalid",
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
            "out_of_range",
            format!(
                "{} dark frames asked, at most {MAX_DARKS} per exposure",
                request.darks
            ),
        ));
    }
    if request.darks > 0 && !capabilities.lens_cap {
        return Err(invalid(
            "darks",
            "invalid",
            format!(
                "camera `{id}` cannot cover its lens; cap it by hand and take the darks as light frames"
            ),
        ));
    }
    if request.hdr && format != PixelFormat::RawLinear {
        return Err(invalid("hdr", "invalid", HdrError::NonLinear.to_string()));
    }
    Ok(Plan {
        camera,
        capabilities,
        exposures_s: request.exposures_s.clone(),
        iso,
        format,
        darks: request.darks,
        hdr: request.hdr,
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

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= EXPOSURE_TOLERANCE * b.abs()
}

/// Check the request, then take, verify and store every frame; the record is written last.
pub async fn run(
    rig: Arc<Rig>,
    storage: Arc<Storage>,
    request: CaptureRequest,
) -> Result<CaptureRecord, CaptureError> {
    let plan = plan(&rig, &request)?;
    let camera = plan.camera.clone();
    let _claim = camera.try_claim().ok_or_else(|| CaptureError::Busy {
        camera: camera.id().to_string(),
    })?;
    let started = SystemTime::now();
    let rig_state = rig.snapshot().await;
    let dir = blocking({
        let storage = storage.clone();
        move || storage.new_capture(started).map_err(CaptureError::from)
    })
    .await?;
    let events = rig.events();
    let _ = events.send(Event::CaptureStarted {
        capture: dir.id.clone(),
        camera: camera.id().to_string(),
        frames: plan.frame_count(),
    });
    tracing::info!(capture = %dir.id, camera = camera.id(), frames = plan.frame_count(), "capture started");
    camera.observe(DeviceState::Busy, None);
    let result = take_all(&plan, &dir, events).await;
    if camera.state() == DeviceState::Busy {
        camera.observe(DeviceState::Idle, None);
    }
    let (frames, hdr, truth) = match result {
        Ok(taken) => taken,
        Err(e) => {
            let _ = events.send(Event::CaptureFailed {
                capture: dir.id.clone(),
                message: e.to_string(),
            });
            return Err(e);
        }
    };
    let resolved = CaptureRequest {
        iso: Some(plan.iso),
        format: Some(plan.format),
        ..request
    };
    let record = CaptureRecord {
        id: dir.id.clone(),
        camera: camera.id().to_string(),
        started_unix_s: started
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default()
            .as_secs_f64(),
        request: resolved,
        frames,
        hdr,
        truth,
        rig: rig_state,
    };
    let written = blocking({
        let (dir, record) = (dir.clone(), record.clone());
        move || dir.write_record(&record).map_err(CaptureError::from)
    })
    .await;
    if let Err(e) = written {
        let _ = events.send(Event::CaptureFailed {
            capture: dir.id.clone(),
            message: e.to_string(),
        });
        return Err(e);
    }
    let _ = events.send(Event::CaptureDone {
        capture: dir.id.clone(),
    });
    tracing::info!(capture = %dir.id, "capture done");
    Ok(record)
}

type Taken = (Vec<FrameRecord>, Option<StoredFile>, Option<StoredFile>);

async fn take_all(
    plan: &Plan,
    dir: &CaptureDir,
    events: &tokio::sync::broadcast::Sender<Event>,
) -> Result<Taken, CaptureError> {
    let of = plan.frame_count();
    let mut records = Vec::with_capacity(of as usize);
    let mut lights = Vec::new();
    let mut sequence = None;
    let shots = plan
        .exposures_s
        .iter()
        .map(|&e| (e, FrameRole::Light))
        .chain(
            plan.exposures_s
                .iter()
                .flat_map(|&e| (0..plan.darks).map(move |_| (e, FrameRole::Dark))),
        );
    for (index, (exposure_s, role)) in shots.enumerate() {
        let index = index as u32;
        let frame = take(plan, exposure_s, role, sequence).await?;
        sequence = Some(frame.sequence);
        let (record, frame) = blocking({
            let dir = dir.clone();
            move || store_frame(&dir, index, role, frame)
        })
        .await?;
        note_frame(&plan.camera, &record.settings);
        let _ = events.send(Event::FrameStored {
            capture: dir.id.clone(),
            index,
            of,
        });
        records.push(record);
        if plan.hdr && role == FrameRole::Light {
            lights.push(frame);
        }
    }
    if !plan.hdr {
        return Ok((records, None, None));
    }
    let dir = dir.clone();
    blocking(move || {
        let merged = hdr::merge(&lights.iter().collect::<Vec<_>>()).map_err(CaptureError::Hdr)?;
        if merged.saturated > 0 || merged.unexposed > 0 {
            tracing::warn!(
                capture = %dir.id,
                saturated = merged.saturated,
                unexposed = merged.unexposed,
                "some channels were saturated or too dark in every frame of the bracket"
            );
        }
        let hdr = dir.write_exr("hdr.exr", &merged.image)?;
        let truth = match lights.first() {
            Some(Frame {
                reference_radiance: Some(r),
                width,
                height,
                ..
            }) => Some(dir.write_exr("truth.exr", &storage::rgb_image(*width, *height, r))?),
            _ => None,
        };
        Ok((records, Some(hdr), truth))
    })
    .await
}

/// Why one attempt at a frame did not give a usable frame.
enum Attempt {
    /// Worth one retake: a setting that did not take, a damaged frame.
    Retake(String),
    /// Worth one retake too, but the device's own error is what the user sees if it persists.
    RetakeDevice(DeviceError),
    Fail(CaptureError),
}

/// One frame, retaken once when it comes out wrong.
async fn take(
    plan: &Plan,
    exposure_s: f64,
    role: FrameRole,
    after: Option<u64>,
) -> Result<Frame, CaptureError> {
    let camera = plan.camera.id().to_string();
    match take_once(plan, exposure_s, role, after).await {
        Ok(frame) => return Ok(frame),
        Err(Attempt::Fail(e)) => return Err(e),
        Err(Attempt::Retake(reason)) => {
            tracing::warn!(camera = %camera, "retaking a frame: {reason}");
        }
        Err(Attempt::RetakeDevice(error)) => {
            tracing::warn!(camera = %camera, "retaking a frame: {error}");
        }
    }
    match take_once(plan, exposure_s, role, after).await {
        Ok(frame) => Ok(frame),
        Err(Attempt::Fail(e)) => Err(e),
        Err(Attempt::RetakeDevice(error)) => Err(CaptureError::Device(error)),
        Err(Attempt::Retake(message)) => Err(CaptureError::Verify { camera, message }),
    }
}

async fn take_once(
    plan: &Plan,
    exposure_s: f64,
    role: FrameRole,
    after: Option<u64>,
) -> Result<Frame, Attempt> {
    let camera = &plan.camera;
    let asked = ExposureSettings {
        exposure_s,
        iso: plan.iso,
        format: plan.format,
    };
    let read_back = camera
        .with_camera("configure", camera.timeout(), move |c| c.configure(&asked))
        .await
        .map_err(device_attempt)?;
    check_settings("read back", &asked, &read_back).map_err(Attempt::Retake)?;
    let timeout = Duration::from_secs_f64(exposure_s) + camera.timeout();
    let frame = match role {
        FrameRole::Light => {
            camera
                .with_camera("capture", timeout, |c| c.capture())
                .await
        }
        FrameRole::Dark => {
            camera
                .with_camera("capture_dark", timeout, |c| c.capture_dark())
                .await
        }
    }
    .map_err(device_attempt)?;
    check_frame(&plan.capabilities, &asked, role, after, &frame).map_err(Attempt::Retake)?;
    Ok(frame)
}

fn device_attempt(error: DeviceError) -> Attempt {
    match error.kind {
        DeviceErrorKind::Busy | DeviceErrorKind::Timeout | DeviceErrorKind::Corrupted => {
            Attempt::RetakeDevice(error)
        }
        _ => Attempt::Fail(CaptureError::Device(error)),
    }
}

fn check_settings(what: &str, asked: &ExposureSettings, got: &FrameSettings) -> Result<(), String> {
    if !close(got.exposure_s, asked.exposure_s) {
        return Err(format!(
            "exposure {what} as {} s, asked for {} s",
            got.exposure_s, asked.exposure_s
        ));
    }
    if got.iso != asked.iso {
        return Err(format!(
            "iso {what} as {}, asked for {}",
            got.iso, asked.iso
        ));
    }
    if got.format != asked.format {
        return Err(format!(
            "format {what} as {:?}, asked for {:?}",
            got.format, asked.format
        ));
    }
    Ok(())
}

/// Size, sequence, settings in the frame's metadata, and values within the sensor's range.
fn check_frame(
    caps: &CameraCapabilities,
    asked: &ExposureSettings,
    role: FrameRole,
    after: Option<u64>,
    frame: &Frame,
) -> Result<(), String> {
    if (frame.width, frame.height) != (caps.width, caps.height) {
        return Err(format!(
            "frame is {}×{}, the camera delivers {}×{}",
            frame.width, frame.height, caps.width, caps.height
        ));
    }
    let expected = frame.pixel_count() * 3;
    let (len, linear) = match &frame.data {
        FrameData::U16(v) => (v.len(), true),
        FrameData::U8(v) => (v.len(), false),
    };
    if len != expected {
        return Err(format!("frame holds {len} values, {expected} expected"));
    }
    if linear != (asked.format == PixelFormat::RawLinear) {
        return Err(format!(
            "frame data does not match the {:?} format asked for",
            asked.format
        ));
    }
    if let FrameData::U16(values) = &frame.data {
        let bits = frame.settings.bit_depth.clamp(1, 16);
        let max = ((1u32 << bits) - 1) as u16;
        if let Some(v) = values.iter().find(|&&v| v > max) {
            return Err(format!("frame value {v} exceeds the {bits}-bit range"));
        }
    }
    if let Some(previous) = after.filter(|&p| frame.sequence <= p) {
        return Err(format!(
            "frame sequence {} does not follow {previous}; a stale frame",
            frame.sequence
        ));
    }
    check_settings("in the frame", asked, &frame.settings)?;
    if role == FrameRole::Dark && !frame.settings.lens_capped {
        return Err("dark frame taken with the lens uncovered".to_string());
    }
    if let Some(r) = &frame.reference_radiance
        && r.len() != expected
    {
        return Err(format!(
            "reference radiance holds {} values, {expected} expected",
            r.len()
        ));
    }
    Ok(())
}

/// Write the PNG, the EXR and the truth (when known) of one frame; hands the frame back.
fn store_frame(
    dir: &CaptureDir,
    index: u32,
    role: FrameRole,
    frame: Frame,
) -> Result<(FrameRecord, Frame), CaptureError> {
    let stem = match role {
        FrameRole::Light => format!("frame_{index:03}"),
        FrameRole::Dark => format!("dark_{index:03}"),
    };
    let png = storage::frame_png(&frame).map_err(|message| StorageError::Encode {
        path: dir.path.join(format!("{stem}.png")).display().to_string(),
        message,
    })?;
    let image = dir.write(&format!("{stem}.png"), &png)?;
    let exr = dir.write_exr(&format!("{stem}.exr"), &storage::frame_linear(&frame))?;
    let truth = match (&frame.reference_radiance, role) {
        (Some(r), FrameRole::Light) => Some(dir.write_exr(
            &format!("truth_{index:03}.exr"),
            &storage::rgb_image(frame.width, frame.height, r),
        )?),
        _ => None,
    };
    let record = FrameRecord {
        index,
        role,
        settings: frame.settings.clone(),
        image,
        exr,
        truth,
        sequence: frame.sequence,
    };
    Ok((record, frame))
}

/// Count the frame in the camera's status and note its temperature.
fn note_frame(camera: &DeviceHandle, settings: &FrameSettings) {
    let captures = match camera.last_status() {
        Some(DeviceStatus::Camera(s)) => s.captures + 1,
        _ => 1,
    };
    let status = CameraStatus {
        captures,
        temperature_c: settings.temperature_c,
    };
    camera.observe(DeviceState::Busy, Some(DeviceStatus::Camera(status)));
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, CaptureError> + Send + 'static,
) -> Result<T, CaptureError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| CaptureError::Internal(format!("storage task: {e}")))?
}
