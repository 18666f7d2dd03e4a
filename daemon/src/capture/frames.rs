//! Taking a capture's frames: metering for an automatic bracket, then every light and dark
//! frame, each configured, exposed (through the handle, so an e-stop refuses it), verified,
//! retaken once when it came out wrong, stored and announced.

use std::sync::Arc;
use std::time::Duration;

use lumitexel_drivers::{DeviceError, DeviceErrorKind, ExposureSettings, Frame, Operator};
use lumitexel_protocol::{
    CameraStatus, DarkLibraryRecord, DeviceState, DeviceStatus, Event, FrameRecord, FrameRole,
    FrameSettings, PixelFormat,
};
use tokio::sync::broadcast;

use super::lens_by_hand::{self, Lens};
use super::{
    CaptureError, Control, Library, Plan, blocking, bracket, darks, hdr, plan, unix_now, verify,
};
use crate::actor::{self, CommandError, DeviceHandle, Exposure};
use crate::storage::{self, CaptureDir, StorageError};

/// Frames kept for the merge, by index in the capture.
pub(super) type Kept = Vec<(u32, Frame)>;

/// What `take_frames` took: records, frames kept for the merge, and the library's masters.
pub(super) struct Shots {
    pub records: Vec<FrameRecord>,
    pub lights: Kept,
    pub darks: Kept,
    pub library: Option<(DarkLibraryRecord, hdr::Masters, darks::Pending)>,
}

/// Take and store the frames in order: lights, then darks at the exposures the dark library
/// does not cover (all of them without it); hands back the frames the merge needs and the
/// library's masters.
pub(super) async fn take_frames(
    plan: &Plan,
    dir: &CaptureDir,
    events: &broadcast::Sender<Event>,
    library: &Library,
    operator: Arc<dyn Operator>,
    (estops, control): (u64, &Control),
) -> Result<Shots, CaptureError> {
    let mut shots = Shots {
        records: Vec::with_capacity(plan.frame_count() as usize),
        lights: Vec::new(),
        darks: Vec::new(),
        library: None,
    };
    let mut counter = Counter {
        next: 0,
        of: plan.frame_count(),
        sequence: None,
        estops,
        control,
    };
    control.note(0, counter.of);
    let mut seen = Vec::new();
    // By exposure, the most signal a dark capped by hand may show (from the light frames).
    let mut dark_limits = Vec::new();
    for &exposure_s in &plan.exposures_s {
        let (index, frame) = shoot(
            plan,
            dir,
            events,
            &mut counter,
            exposure_s,
            FrameRole::Light,
            &mut shots.records,
        )
        .await?;
        if plan.uses_dark_library() {
            seen.push(darks::Light::of(&plan.camera.info(), index, &frame));
        }
        if plan.darks_by_hand {
            dark_limits.push((exposure_s, verify::dark_limit(&frame, read_noise_dn(plan))));
        }
        if plan.hdr {
            shots.lights.push((index, frame));
        }
    }
    let looked_up = if plan.uses_dark_library() {
        let (folder, policy, mode, n) = (
            library.folder.clone(),
            library.policy,
            plan.dark_library,
            plan.darks,
        );
        Some(blocking(move || darks::plan(&folder, policy, mode, n, seen, unix_now())).await?)
    } else {
        None
    };
    let dark_exposures = looked_up
        .as_ref()
        .map_or_else(|| plan.exposures_s.clone(), |p| p.missing.clone());
    let planned = counter.of;
    counter.of = counter.next + dark_exposures.len() as u32 * plan.darks;
    counter.control.note(counter.next, counter.of);
    if counter.of < planned {
        tracing::info!(
            capture = %dir.id,
            frames = counter.of,
            exposures_from_library = (planned - counter.of) / plan.darks.max(1),
            "the dark library covers some exposures: fewer dark frames to take"
        );
    }
    let dark_count = dark_exposures.len() * plan.darks as usize;
    let by_hand = plan.darks_by_hand && dark_count > 0;
    let camera_id = plan.camera.id().to_string();
    if by_hand {
        let operator = operator.clone();
        lens_by_hand::ask(operator, &camera_id, &dir.id, Lens::Cover, dark_count).await?;
    }
    let taken = async {
        for exposure_s in dark_exposures {
            for _ in 0..plan.darks {
                let (index, frame) = shoot(
                    plan,
                    dir,
                    events,
                    &mut counter,
                    exposure_s,
                    FrameRole::Dark,
                    &mut shots.records,
                )
                .await?;
                if by_hand {
                    let limit = dark_limits
                        .iter()
                        .find(|(e, _)| plan::close(*e, exposure_s))
                        .map_or(f64::INFINITY, |(_, limit)| *limit);
                    verify::check_dark_signal(&frame, limit).map_err(|message| {
                        CaptureError::LensUncovered {
                            camera: camera_id.clone(),
                            message: format!("{message}; is the lens really covered?"),
                        }
                    })?;
                }
                if plan.hdr || looked_up.is_some() {
                    shots.darks.push((index, frame));
                }
            }
        }
        Ok::<(), CaptureError>(())
    }
    .await;
    // Whatever became of the darks, the cap comes off again before the next capture.
    if by_hand
        && let Err(e) =
            lens_by_hand::ask(operator, &camera_id, &dir.id, Lens::Uncover, dark_count).await
    {
        tracing::warn!(camera = %camera_id, "the lens may still be covered: {e}");
    }
    taken?;
    if let Some(looked_up) = looked_up {
        let darks = std::mem::take(&mut shots.darks);
        let shown = library.shown.clone();
        shots.library =
            Some(blocking(move || darks::finish(looked_up, &darks, shown, unix_now())).await?);
    }
    Ok(shots)
}

/// Frame numbering of a capture: the next index, the total so far known, the last sequence;
/// and where others read the progress and may cancel.
struct Counter<'c> {
    next: u32,
    of: u32,
    sequence: Option<u64>,
    /// The e-stop count when the capture began.
    estops: u64,
    control: &'c Control,
}

/// Whether the capture may take its next frame: no e-stop since it began (even one released
/// since) and no cancel.
fn go_on(plan: &Plan, capture: &str, estops: u64, control: &Control) -> Result<(), CaptureError> {
    let reason = if plan.camera.latch().trips() != estops {
        "an emergency stop"
    } else if control.is_cancelled() {
        "a cancel request"
    } else {
        return Ok(());
    };
    Err(CaptureError::Aborted {
        capture: capture.to_string(),
        reason: reason.into(),
    })
}

/// Take, store and announce the next frame; its record goes to `records`.
async fn shoot(
    plan: &Plan,
    dir: &CaptureDir,
    events: &broadcast::Sender<Event>,
    counter: &mut Counter<'_>,
    exposure_s: f64,
    role: FrameRole,
    records: &mut Vec<FrameRecord>,
) -> Result<(u32, Frame), CaptureError> {
    go_on(plan, &dir.id, counter.estops, counter.control)?;
    let index = counter.next;
    let (frame, retakes) = take(plan, &dir.id, exposure_s, role, counter.sequence).await?;
    counter.sequence = Some(frame.sequence);
    let (record, frame) = blocking({
        let dir = dir.clone();
        move || store_frame(&dir, index, role, retakes, frame)
    })
    .await?;
    note_frame(&plan.camera, &record.settings);
    let _ = events.send(Event::FrameStored {
        capture: dir.id.clone(),
        index,
        of: counter.of,
    });
    records.push(record);
    counter.next += 1;
    counter.control.note(counter.next, counter.of);
    Ok((index, frame))
}

/// Metering frames (RAW where the camera offers it, not stored), then the bracket they call
/// for; 8-bit HDR brackets get at least the exposures a response recovery needs.
pub(super) async fn meter(
    plan: &Plan,
    capture: &str,
    estops: u64,
    control: &Control,
) -> Result<lumitexel_protocol::BracketRecord, CaptureError> {
    let caps = &plan.capabilities;
    let format = if caps.formats.is_empty() || caps.formats.contains(&PixelFormat::RawLinear) {
        PixelFormat::RawLinear
    } else {
        plan.format
    };
    let metering = Plan {
        format,
        darks: 0,
        ..plan.clone()
    };
    let sigma_dn = read_noise_dn(plan);
    let mut frames = Vec::new();
    let mut sequence = None;
    while let Some(exposure_s) = bracket::next_metering(&frames, caps) {
        go_on(plan, capture, estops, control)?;
        let (frame, _) = take(&metering, capture, exposure_s, FrameRole::Light, sequence).await?;
        sequence = Some(frame.sequence);
        frames.push(bracket::Metered::of(&frame, sigma_dn));
    }
    let mut chosen = bracket::choose(&frames, plan.ev_step, caps);
    if plan.hdr && plan.format == PixelFormat::Rgb8 {
        bracket::widen(&mut chosen, hdr::MIN_CURVE_EXPOSURES, caps);
    }
    Ok(chosen)
}

/// Why one attempt at a frame did not give a usable frame.
enum Attempt {
    /// Worth one retake: a setting that did not take, a damaged frame.
    Retake(String),
    /// Worth one retake too, but the device's own error is what the user sees if it persists.
    RetakeDevice(DeviceError),
    Fail(CaptureError),
}

/// The camera's RAW read noise at the plan's ISO, DN: from its noise model, else a typical floor.
fn read_noise_dn(plan: &Plan) -> f64 {
    match &plan.capabilities.noise {
        Some(n) if n.electrons_per_dn_iso100 > 0.0 => {
            n.read_noise_e / (n.electrons_per_dn_iso100 * 100.0 / f64::from(plan.iso.max(1)))
        }
        _ => verify::MIN_READ_NOISE_DN,
    }
}

/// One frame, retaken once when it comes out wrong; with the number of retakes.
async fn take(
    plan: &Plan,
    capture: &str,
    exposure_s: f64,
    role: FrameRole,
    after: Option<u64>,
) -> Result<(Frame, u32), CaptureError> {
    let camera = plan.camera.id().to_string();
    match take_once(plan, capture, exposure_s, role, after).await {
        Ok(frame) => return Ok((frame, 0)),
        Err(Attempt::Fail(e)) => return Err(e),
        Err(Attempt::Retake(reason)) => {
            tracing::warn!(camera = %camera, "retaking a frame: {reason}");
        }
        // The actor has logged a failing device already.
        Err(Attempt::RetakeDevice(error)) if actor::is_failure(error.kind) => {
            tracing::info!(camera = %camera, code = error.kind.code(), "retaking a frame");
        }
        Err(Attempt::RetakeDevice(error)) => {
            tracing::warn!(camera = %camera, "retaking a frame: {error}");
        }
    }
    match take_once(plan, capture, exposure_s, role, after).await {
        Ok(frame) => Ok((frame, 1)),
        Err(Attempt::Fail(e)) => Err(e),
        Err(Attempt::RetakeDevice(error)) => Err(CaptureError::Device(error)),
        Err(Attempt::Retake(message)) => Err(CaptureError::Verify { camera, message }),
    }
}

async fn take_once(
    plan: &Plan,
    capture: &str,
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
        .camera()
        .map_err(device_attempt)?
        .configure(asked)
        .await
        .map_err(device_attempt)?;
    verify::check_settings("read back", &asked, &read_back).map_err(Attempt::Retake)?;
    let timeout = Duration::from_secs_f64(exposure_s) + camera.timeout();
    // A dark of a camera that cannot cover its lens is an ordinary frame, the lens capped by hand.
    let by_hand = role == FrameRole::Dark && plan.darks_by_hand;
    let exposure = if role == FrameRole::Dark && !by_hand {
        Exposure::Dark
    } else {
        Exposure::Light
    };
    let mut frame = camera
        .camera()
        .map_err(device_attempt)?
        .expose(exposure, timeout)
        .await
        .map_err(|e| match e {
            CommandError::Estopped { .. } => Attempt::Fail(CaptureError::Aborted {
                capture: capture.to_string(),
                reason: "an emergency stop".into(),
            }),
            CommandError::Device(e) => device_attempt(e),
        })?;
    if by_hand {
        // The person said so; `take_frames` checks the frame against the lights.
        frame.settings.lens_capped = true;
    }
    verify::check_frame(&plan.capabilities, &asked, role, after, &frame)
        .map_err(Attempt::Retake)?;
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

/// Write the PNG, the linear EXR (RAW frames only) and the truth (when known) of one frame;
/// hands the frame back.
fn store_frame(
    dir: &CaptureDir,
    index: u32,
    role: FrameRole,
    retakes: u32,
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
    let exr = match frame.settings.format {
        PixelFormat::RawLinear => {
            Some(dir.write_exr(&format!("{stem}.exr"), &storage::frame_linear(&frame))?)
        }
        PixelFormat::Rgb8 => None,
    };
    let truth = match (&frame.reference_radiance, role) {
        (Some(r), FrameRole::Light) => Some(dir.write_exr(
            &format!("truth_{index:03}.exr"),
            &storage::rgb_image(frame.width, frame.height, r),
        )?),
        _ => None,
    };
    let original = match &frame.original {
        Some(file) => Some(dir.write(
            &format!("{stem}.{}", storage::file_extension(&file.name)),
            &file.data,
        )?),
        None => None,
    };
    let record = FrameRecord {
        index,
        role,
        settings: frame.settings.clone(),
        image,
        exr,
        truth,
        original,
        sequence: frame.sequence,
        retakes,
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
