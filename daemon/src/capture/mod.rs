//! A capture outside a session: check the request against the camera, then per exposure set,
//! read back, expose, verify and store each frame before the next; darks; check the rig stood
//! still; optional HDR merge and registration; the record last. The API and `lumitexel capture`
//! both run this.

pub mod bracket;
pub mod darks;
mod frames;
pub mod hdr;
pub mod lens_by_hand;
pub mod offline;
pub mod plan;
pub mod register;
#[cfg(test)]
mod safety_tests;
pub mod verify;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use lumitexel_core::linear_image::LinearImage;
use lumitexel_drivers::{DeviceError, Frame};
use lumitexel_protocol::{
    CaptureRecord, CaptureRequest, DarkLibraryRecord, DeviceKind, DeviceState, Event, FrameRecord,
    IncompleteState, MergeRecord, PixelFormat, StoredFile,
};

use crate::actor::{self, DeviceHandle};
use crate::darks::DarkPolicy;
use crate::latch::LATCHED_MESSAGE;
use crate::rig::{Rig, RigError};
use crate::storage::{self, CaptureDir, Storage, StorageError};

pub use plan::{EXPOSURE_TOLERANCE, MAX_DARKS, MAX_EXPOSURES, Plan, plan};

/// Why a capture was refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The request is wrong; nothing was done. `code` is `out_of_range` or `invalid`.
    #[error("{field}: {message}")]
    Invalid {
        field: String,
        code: lumitexel_protocol::ErrorCode,
        message: String,
    },
    #[error(transparent)]
    UnknownDevice(RigError),
    #[error("device `{device}` is a {kind}, not a camera")]
    NotACamera { device: String, kind: DeviceKind },
    #[error("camera `{camera}` is busy with another capture; wait for it to finish")]
    Busy { camera: String },
    #[error(
        "device `{device}` is busy with a move or another capture; a capture on `{capture_camera}` needs the whole rig to stand still"
    )]
    DeviceBusy {
        capture_camera: String,
        device: String,
    },
    /// Refused before anything was taken.
    #[error("camera `{camera}`: {LATCHED_MESSAGE}")]
    Estopped { camera: String },
    /// Ended by an e-stop (or a cancel); the frames taken stay in the folder, marked aborted.
    #[error("capture `{capture}` aborted by {reason}; its folder is kept and listed as incomplete")]
    Aborted { capture: String, reason: String },
    #[error(transparent)]
    Device(DeviceError),
    /// A dark frame of a camera capped by hand is not dark: the cap is not on.
    #[error("camera `{camera}`: {message}")]
    LensUncovered { camera: String, message: String },
    /// A frame still came out wrong after one retake.
    #[error("camera `{camera}`: {message} (after one retake)")]
    Verify { camera: String, message: String },
    /// Axes or lamps changed while the frames were taken; the frames stay on disk, unlisted.
    #[error(
        "capture `{capture}`: the rig changed while it was taken ({changes}); its frames stay in its folder but it is not listed; take it again"
    )]
    RigChanged { capture: String, changes: String },
    #[error(transparent)]
    Storage(#[from] StorageError),
    #[error(transparent)]
    Hdr(hdr::MergeError),
    #[error("internal error: {0}")]
    Internal(String),
}

/// Check the request, then take, verify and store every frame; the record is written last.
/// Darks go through the camera's dark library in the data directory (`darks/<camera>/`).
pub async fn run(
    rig: Arc<Rig>,
    storage: Arc<Storage>,
    request: CaptureRequest,
) -> Result<CaptureRecord, CaptureError> {
    let folder = storage.darks_folder(&request.camera);
    run_with_library(rig, storage, request, folder).await
}

/// `run` with the camera's dark library in `library` (a session keeps its own).
pub async fn run_with_library(
    rig: Arc<Rig>,
    storage: Arc<Storage>,
    request: CaptureRequest,
    library: PathBuf,
) -> Result<CaptureRecord, CaptureError> {
    begin(rig, storage, request, library)
        .await?
        .finish(Arc::default())
        .await
}

/// Progress of a capture that others can read, and its cancel switch.
#[derive(Debug, Default)]
pub struct Control {
    frames_done: AtomicU32,
    frames_total: AtomicU32,
    cancelled: AtomicBool,
}

impl Control {
    /// No frame stored yet of `total`.
    pub fn with_total(total: u32) -> Self {
        let control = Self::default();
        control.note(0, total);
        control
    }

    /// Frames stored so far and the total now known (darks the library covers drop out).
    pub fn progress(&self) -> (u32, u32) {
        (
            self.frames_done.load(Ordering::SeqCst),
            self.frames_total.load(Ordering::SeqCst),
        )
    }

    /// Ask the capture to stop before its next frame; it ends `aborted`.
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::SeqCst);
    }

    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::SeqCst)
    }

    fn note(&self, done: u32, total: u32) {
        self.frames_done.store(done, Ordering::SeqCst);
        self.frames_total.store(total, Ordering::SeqCst);
    }
}

/// Check the request, claim the rig and make the folder: everything that can refuse a capture
/// before anything is taken. The frames follow in `Started::finish`.
pub async fn begin(
    rig: Arc<Rig>,
    storage: Arc<Storage>,
    request: CaptureRequest,
    library: PathBuf,
) -> Result<Started, CaptureError> {
    let library = Library {
        shown: library
            .strip_prefix(storage.root())
            .unwrap_or(&library)
            .display()
            .to_string(),
        folder: library,
        policy: rig.dark_policy(),
    };
    let plan = plan(&rig, &request)?;
    let registration = match request.register.clone() {
        Some(asked) => {
            let (rig, id) = (rig.clone(), request.camera.clone());
            let size = (plan.capabilities.width, plan.capabilities.height);
            Some(blocking(move || register::prepare(rig.registration(), &id, size, &asked)).await?)
        }
        None => None,
    };
    let camera = plan.camera.clone();
    // The count first: an e-stop after this read ends the capture at its next frame.
    let estops = rig.latch().trips();
    if rig.latch().is_latched() {
        return Err(CaptureError::Estopped {
            camera: camera.id().to_string(),
        });
    }
    let claims = claim_rig(&rig, &camera)?;
    let started = SystemTime::now();
    let rig_state = rig.snapshot().await;
    let dir = blocking({
        let (storage, id) = (storage.clone(), camera.id().to_string());
        move || {
            storage
                .new_capture(started, &id)
                .map_err(CaptureError::from)
        }
    })
    .await?;
    Ok(Started {
        rig,
        plan,
        dir,
        rig_state,
        estops,
        library,
        registration,
        started,
        request,
        claims,
    })
}

/// A capture whose folder exists: everything from the bracket to the record.
pub struct Started {
    rig: Arc<Rig>,
    plan: Plan,
    dir: CaptureDir,
    rig_state: Vec<lumitexel_protocol::RigDeviceState>,
    estops: u64,
    library: Library,
    registration: Option<register::Prepared>,
    started: SystemTime,
    request: CaptureRequest,
    claims: Vec<actor::Claim>,
}

impl Started {
    /// The capture's id (its folder's name).
    pub fn id(&self) -> &str {
        &self.dir.id
    }

    pub fn camera(&self) -> &str {
        self.plan.camera.id()
    }

    pub fn started_unix_s(&self) -> f64 {
        unix_seconds(self.started)
    }

    /// Frames the plan takes (an automatic bracket's are known only once metered).
    pub fn frame_count(&self) -> u32 {
        self.plan.frame_count()
    }

    /// Take the frames, register, write the record; on failure mark the folder as ended.
    /// `control` shows the progress and may cancel between frames.
    pub async fn finish(self, control: Arc<Control>) -> Result<CaptureRecord, CaptureError> {
        let events = self.rig.events().clone();
        let dir = self.dir.clone();
        match self.complete(&control).await {
            Ok(record) => {
                let _ = events.send(Event::CaptureDone {
                    capture: dir.id.clone(),
                });
                tracing::info!(capture = %dir.id, "capture done");
                Ok(record)
            }
            Err(e) => {
                let state = match e {
                    CaptureError::Aborted { .. } => IncompleteState::Aborted,
                    _ => IncompleteState::Failed,
                };
                let message = e.to_string();
                tracing::warn!(capture = %dir.id, "capture ended without a record: {message}");
                let marked = blocking({
                    let (dir, message) = (dir.clone(), message.clone());
                    move || dir.mark_ended(state, &message).map_err(CaptureError::from)
                })
                .await;
                if let Err(mark) = marked {
                    tracing::warn!(capture = %dir.id, "cannot mark the folder as ended: {mark}");
                }
                let _ = events.send(Event::CaptureFailed {
                    capture: dir.id.clone(),
                    message,
                });
                Err(e)
            }
        }
    }
}

/// The camera, then every axis and lamp: a capture depends on where they all stand, so while
/// it is taken nobody else may move or switch them (stop and e-stop still may).
fn claim_rig(rig: &Rig, camera: &Arc<DeviceHandle>) -> Result<Vec<actor::Claim>, CaptureError> {
    let mut claims = vec![camera.try_claim().ok_or_else(|| CaptureError::Busy {
        camera: camera.id().to_string(),
    })?];
    for device in rig.devices() {
        if device.kind() == DeviceKind::Camera {
            continue;
        }
        claims.push(device.try_claim().ok_or_else(|| CaptureError::DeviceBusy {
            capture_camera: camera.id().to_string(),
            device: device.id().to_string(),
        })?);
    }
    Ok(claims)
}

impl Started {
    /// Take the frames holding the claims, register, write the record, then admit the masters.
    async fn complete(self, control: &Control) -> Result<CaptureRecord, CaptureError> {
        let Started {
            rig,
            mut plan,
            dir,
            rig_state,
            estops,
            library,
            registration,
            started,
            request,
            claims,
        } = self;
        let (rig, dir, library) = (rig.as_ref(), &dir, &library);
        let events = rig.events();
        let camera = plan.camera.clone();
        let bracket = if plan.auto_bracket {
            let chosen = frames::meter(&plan, &dir.id, estops, control).await?;
            tracing::info!(capture = %dir.id, exposures = ?chosen.exposures_s, "bracket chosen");
            plan.exposures_s = chosen.exposures_s.clone();
            Some(chosen)
        } else {
            None
        };
        let _ = events.send(Event::CaptureStarted {
            capture: dir.id.clone(),
            camera: camera.id().to_string(),
            frames: plan.frame_count(),
        });
        tracing::info!(capture = %dir.id, camera = camera.id(), frames_at_most = plan.frame_count(), "capture started");
        camera.observe(DeviceState::Busy, None);
        let result = take_all(rig, &plan, dir, &rig_state, estops, library, control).await;
        if camera.state() == DeviceState::Busy {
            camera.observe(DeviceState::Idle, None);
        }
        let Taken {
            frames,
            hdr,
            truth,
            merge,
            dark_library,
            pending_masters,
            radiance,
        } = result?;
        // The frames are taken: the rig is free for the next capture while this one registers.
        drop(claims);
        let registration = match (registration, radiance) {
            (Some(prepared), Some(radiance)) => {
                let _ = events.send(Event::CaptureRegistering {
                    capture: dir.id.clone(),
                });
                let (dir, rig_state) = (dir.clone(), rig_state.clone());
                Some(blocking(move || prepared.run(&dir, &radiance, &rig_state)).await?)
            }
            _ => None,
        };
        let resolved = CaptureRequest {
            iso: Some(plan.iso),
            format: Some(plan.format),
            hdr: plan.hdr,
            ..request
        };
        let record = CaptureRecord {
            id: dir.id.clone(),
            camera: camera.id().to_string(),
            started_unix_s: unix_seconds(started),
            request: resolved,
            frames,
            hdr,
            truth,
            merge,
            noise: plan.capabilities.noise,
            dark_library,
            bracket,
            registration,
            rig: rig_state,
        };
        let dir = dir.clone();
        blocking(move || {
            dir.write_record(&record)?;
            // Only a complete capture's masters enter the library.
            if let Some(pending) = pending_masters
                && let Err(e) = pending.admit()
            {
                tracing::warn!(capture = %dir.id, "the capture's master darks were not added to the library: {e}");
            }
            Ok(record)
        })
        .await
    }
}

/// Where the camera's dark library lies, how the record names it, and when its masters stand.
#[derive(Debug, Clone)]
struct Library {
    folder: PathBuf,
    shown: String,
    policy: DarkPolicy,
}

/// What `take_all` stored: frame records, the merge when asked for, the dark library's part.
struct Taken {
    frames: Vec<FrameRecord>,
    hdr: Option<StoredFile>,
    truth: Option<StoredFile>,
    merge: Option<MergeRecord>,
    dark_library: Option<DarkLibraryRecord>,
    /// Masters this capture made, admitted to the library once its record is written.
    pending_masters: Option<darks::Pending>,
    /// The merged radiance, for the registration.
    radiance: Option<LinearImage>,
}

/// Every frame, then the check that the rig stood as in `before`, then the HDR merge.
async fn take_all(
    rig: &Rig,
    plan: &Plan,
    dir: &CaptureDir,
    before: &[lumitexel_protocol::RigDeviceState],
    estops: u64,
    library: &Library,
    control: &Control,
) -> Result<Taken, CaptureError> {
    let operator = rig.prompts().operator(None);
    let shots = frames::take_frames(
        plan,
        dir,
        rig.events(),
        library,
        operator,
        (estops, control),
    )
    .await?;
    if rig.latch().trips() != estops {
        return Err(CaptureError::Aborted {
            capture: dir.id.clone(),
            reason: "an emergency stop".into(),
        });
    }
    let after = rig.snapshot().await;
    let changes = verify::rig_changes(rig, before, &after);
    if !changes.is_empty() {
        return Err(CaptureError::RigChanged {
            capture: dir.id.clone(),
            changes: changes.join("; "),
        });
    }
    let frames::Shots {
        records: frames,
        lights,
        darks,
        library,
    } = shots;
    let (dark_library, masters, pending_masters) = match library {
        Some((record, masters, pending)) => (Some(record), Some(masters), Some(pending)),
        None => (None, None, None),
    };
    if !plan.hdr {
        return Ok(Taken {
            frames,
            hdr: None,
            truth: None,
            merge: None,
            dark_library,
            pending_masters,
            radiance: None,
        });
    }
    let dir = dir.clone();
    let noise = plan.capabilities.noise;
    let plan_format = plan.format;
    blocking(move || {
        let masters = match masters {
            Some(m) => Some(m),
            // 8-bit values are not linear in the dark signal: the darks are kept, not
            // subtracted, and the merge says so.
            None if plan_format == PixelFormat::Rgb8 => (!darks.is_empty()).then(hdr::Masters::new),
            None => hdr::Masters::of_frames(&hdr::shots(&darks))
                .map_err(|e| CaptureError::Hdr(e.into()))?,
        };
        let (hdr, truth, merge, radiance) = merge(&dir, &lights, masters.as_ref(), noise.as_ref())?;
        Ok(Taken {
            frames,
            hdr: Some(hdr),
            truth,
            merge: Some(merge),
            dark_library,
            pending_masters,
            radiance: Some(radiance),
        })
    })
    .await
}

fn unix_seconds(time: SystemTime) -> f64 {
    time.duration_since(UNIX_EPOCH)
        .unwrap_or_default()
        .as_secs_f64()
}

fn unix_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
        .as_secs()
}

/// What `merge` stored, and the merged radiance.
type Merged = (StoredFile, Option<StoredFile>, MergeRecord, LinearImage);

/// Write `hdr.exr` (with its variance layer), `response.json` for 8-bit brackets, and
/// `truth.exr` when every light frame saw the same known radiance.
fn merge(
    dir: &CaptureDir,
    lights: &[(u32, Frame)],
    masters: Option<&hdr::Masters>,
    noise: Option<&lumitexel_protocol::SensorNoiseModel>,
) -> Result<Merged, CaptureError> {
    let merged = hdr::merge(&hdr::shots(lights), masters, noise).map_err(CaptureError::Hdr)?;
    let mut record = merged.record;
    let truth = lights
        .first()
        .and_then(|(_, f)| f.reference_radiance.as_deref());
    let (saturated, unexposed) = hdr::object_fallbacks(&merged.hdr, truth);
    if saturated > 0 || unexposed > 0 {
        tracing::warn!(
            capture = %dir.id,
            saturated,
            unexposed,
            "some channels of the object were saturated or too dark in every frame of the bracket"
        );
    }
    let stored = dir.write_merged("hdr.exr", &merged.hdr)?;
    if let Some(curve) = &merged.curve {
        let json = serde_json::to_vec_pretty(&hdr::ResponseFile::of(curve)).map_err(|e| {
            StorageError::Encode {
                path: dir.path.join("response.json").display().to_string(),
                message: e.to_string(),
            }
        })?;
        record.response = Some(dir.write("response.json", &json)?);
    }
    let radiance = merged.hdr.radiance;
    let frames: Vec<&Frame> = lights.iter().map(|(_, f)| f).collect();
    let Some(first) = frames.first() else {
        return Ok((stored, None, record, radiance));
    };
    let steady = frames.iter().all(|f| verify::same_radiance(first, f));
    let truth = match &first.reference_radiance {
        Some(r) if steady => Some(dir.write_exr(
            "truth.exr",
            &storage::rgb_image(first.width, first.height, r),
        )?),
        Some(_) => {
            tracing::warn!(
                capture = %dir.id,
                "the light frames saw different radiance; truth.exr left out, each frame keeps its own"
            );
            None
        }
        None => None,
    };
    Ok((stored, truth, record, radiance))
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, CaptureError> + Send + 'static,
) -> Result<T, CaptureError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| CaptureError::Internal(format!("storage task: {e}")))?
}

#[cfg(test)]
mod tests {
    use axum::http::StatusCode;
    use lumitexel_core::linear_image::LinearImage;
    use lumitexel_protocol::{CaptureRecord, DarkMatchKind, DarkOrigin, Event, FrameRole};

    use crate::api::AppState;
    use crate::api::test_support::*;
    use crate::fake;

    async fn capture(state: &AppState, body: &str) -> CaptureRecord {
        let (status, record) = post(state, "/api/v1/captures?wait=true", body).await;
        assert_eq!(status, StatusCode::CREATED, "{record}");
        serde_json::from_value(record).unwrap()
    }

    async fn inject(state: &AppState, body: &str) {
        let (status, answer) = post(state, "/api/v1/devices/camera/faults", body).await;
        assert_eq!(status, StatusCode::NO_CONTENT, "{answer}");
    }

    #[tokio::test]
    async fn a_corrupted_simulated_frame_is_retaken_once_then_fails_verification() {
        let (state, _dir) = fake::sim_state();
        // A dark scene at the highest gain: read noise ~18 DN around black 256, all accepted.
        let record = capture(
            &state,
            r#"{"camera": "camera", "exposures_s": [0.01], "iso": 1600, "darks": 1}"#,
        )
        .await;
        assert_eq!(record.frames.len(), 2);
        inject(&state, r#"{"fault": "corrupt_frame", "count": 1}"#).await;
        let retaken = capture(&state, r#"{"camera": "camera", "exposures_s": [0.01]}"#).await;
        assert_eq!(
            retaken.frames[0].sequence,
            record.frames[1].sequence + 2,
            "the corrupted frame was dropped and retaken"
        );
        inject(&state, r#"{"fault": "corrupt_frame", "count": 2}"#).await;
        let (status, body) = post(
            &state,
            "/api/v1/captures?wait=true",
            r#"{"camera": "camera", "exposures_s": [0.01]}"#,
        )
        .await;
        assert_eq!(status, StatusCode::BAD_GATEWAY, "{body}");
        assert_eq!(error_of(&body).0, "verify_failed");
        let message = body["error"]["message"].as_str().unwrap();
        assert!(
            message.contains("below the black level 256") && message.contains("after one retake"),
            "{message}"
        );
        let (_, listed) = get(&state, "/api/v1/captures").await;
        assert_eq!(
            listed.as_array().unwrap().len(),
            2,
            "the failed capture is not listed"
        );
    }

    /// (origin, master id) of each master a capture's library record lists.
    fn library_masters(record: &CaptureRecord) -> Vec<(DarkOrigin, String)> {
        let library = record.dark_library.as_ref().expect("a dark library record");
        library
            .masters
            .iter()
            .map(|m| (m.origin, m.master.id.clone()))
            .collect()
    }

    fn dark_frames(record: &CaptureRecord) -> usize {
        record
            .frames
            .iter()
            .filter(|f| f.role == FrameRole::Dark)
            .count()
    }

    #[tokio::test]
    async fn darks_are_taken_once_per_setting_and_then_reused_from_the_library() {
        let (state, _world, dir) = fake::state(None);
        let body = r#"{"camera": "camera", "exposures_s": [0.01, 0.1], "darks": 2, "hdr": true}"#;
        let first = capture(&state, body).await;
        assert_eq!(dark_frames(&first), 4);
        let taken = library_masters(&first);
        assert!(
            taken.iter().all(|(o, _)| *o == DarkOrigin::Taken),
            "{taken:?}"
        );
        let second = capture(&state, body).await;
        assert_eq!(second.frames.len(), 2, "no dark frames the second time");
        let reused: Vec<_> = taken
            .iter()
            .map(|(_, id)| (DarkOrigin::Reused, id.clone()))
            .collect();
        assert_eq!(library_masters(&second), reused);
        let library = second.dark_library.as_ref().unwrap();
        assert_eq!(library.folder, "darks/camera");
        let uses: Vec<_> = library
            .uses
            .iter()
            .map(|u| (u.frame, u.master.clone(), u.kind))
            .collect();
        assert_eq!(
            uses,
            [
                (0, taken[0].1.clone(), DarkMatchKind::Exact),
                (1, taken[1].1.clone(), DarkMatchKind::Exact)
            ]
        );
        // The merge subtracted the same masters, and gives the same radiance as with fresh darks.
        let merged: Vec<_> = second
            .merge
            .as_ref()
            .unwrap()
            .darks
            .iter()
            .map(|d| d.master.clone().unwrap())
            .collect();
        assert_eq!(merged, [taken[0].1.clone(), taken[1].1.clone()]);
        let read = |r: &CaptureRecord| {
            LinearImage::read_exr(&dir.path().join("captures").join(&r.id).join("hdr.exr")).unwrap()
        };
        assert_eq!(read(&first), read(&second));
        // A shorter exposure takes the longer master scaled down.
        let shorter = capture(
            &state,
            r#"{"camera": "camera", "exposures_s": [0.05], "darks": 2}"#,
        )
        .await;
        let uses = &shorter.dark_library.as_ref().unwrap().uses;
        assert_eq!(
            (shorter.frames.len(), uses[0].kind, uses[0].scale),
            (1, DarkMatchKind::Scaled, 0.5)
        );
        assert_eq!(uses[0].master, taken[1].1);
        // Another ISO needs darks of its own; `off` takes them without the library.
        let iso = capture(
            &state,
            r#"{"camera": "camera", "exposures_s": [0.1], "darks": 2, "iso": 200}"#,
        )
        .await;
        assert_eq!(dark_frames(&iso), 2);
        assert_eq!(library_masters(&iso)[0].0, DarkOrigin::Taken);
        let off = capture(&state, r#"{"camera": "camera", "exposures_s": [0.1], "darks": 2, "dark_library": "off", "hdr": true}"#).await;
        assert_eq!((dark_frames(&off), off.dark_library.is_none()), (2, true));
        // `refresh` takes them again and replaces the stored master.
        let refresh = capture(
            &state,
            r#"{"camera": "camera", "exposures_s": [0.1], "darks": 2, "dark_library": "refresh"}"#,
        )
        .await;
        assert_eq!(dark_frames(&refresh), 2);
        let stored = crate::darks::DarkStore::open(
            &dir.path().join("darks/camera"),
            crate::darks::DEFAULT_POLICY,
        )
        .unwrap();
        let mut ids: Vec<String> = stored.masters().iter().map(|m| m.id.clone()).collect();
        ids.sort();
        let mut expected = vec![
            taken[0].1.clone(),
            library_masters(&iso)[0].1.clone(),
            library_masters(&refresh)[0].1.clone(),
        ];
        expected.sort();
        assert_eq!(ids, expected, "the 0.1 s iso 100 master was replaced");
    }

    #[tokio::test]
    async fn an_offline_merge_subtracts_the_library_masters_the_capture_used() {
        let (state, _world, dir) = fake::state(None);
        let body = r#"{"camera": "camera", "exposures_s": [0.01, 0.1], "darks": 2, "hdr": true}"#;
        capture(&state, body).await;
        let reused = capture(&state, body).await;
        let folder = dir.path().join("captures").join(&reused.id);
        let (out, merge) = super::offline::merge_folder(&folder, None).unwrap();
        assert_eq!(merge.darks, reused.merge.as_ref().unwrap().darks);
        let read = |name: &str| LinearImage::read_exr(&folder.join(name)).unwrap();
        assert_eq!(
            read(out.file_name().unwrap().to_str().unwrap()),
            read("hdr.exr")
        );
        std::fs::remove_dir_all(dir.path().join("darks")).unwrap();
        let (_, merge) = super::offline::merge_folder(&folder, None).unwrap();
        assert!(merge.darks.is_empty());
        assert!(
            merge
                .notes
                .iter()
                .any(|n| n.contains("not found beside the capture")),
            "{:?}",
            merge.notes
        );
    }

    #[tokio::test]
    async fn a_tampered_dark_index_is_ignored_with_a_note_and_the_darks_taken_again() {
        let (state, _world, dir) = fake::state(None);
        let body = r#"{"camera": "camera", "exposures_s": [0.01], "darks": 1, "hdr": true}"#;
        capture(&state, body).await;
        let index = dir.path().join("darks/camera/index.json");
        let text = std::fs::read_to_string(&index).unwrap();
        std::fs::write(
            &index,
            text.replace("\"frame_count\": 1", "\"frame_count\": 16"),
        )
        .unwrap();
        let again = capture(&state, body).await;
        assert_eq!(dark_frames(&again), 1);
        let notes = &again.dark_library.as_ref().unwrap().notes;
        assert!(
            notes.iter().any(|n| n.contains("index ignored")),
            "{notes:?}"
        );
        assert_eq!(library_masters(&again)[0].0, DarkOrigin::Taken);
        assert!(again.merge.unwrap().darks[0].master.is_some());
    }

    #[tokio::test]
    async fn a_configured_noise_model_is_the_cameras_and_weights_the_merge() {
        let body = r#"{"camera": "camera", "exposures_s": [0.01, 0.1], "hdr": true}"#;
        let (state, _world, _dir) = fake::state(None);
        let plain = capture(&state, body).await;
        assert_eq!(plain.noise, None);
        let defaulted = |r: &CaptureRecord| {
            r.merge
                .as_ref()
                .unwrap()
                .notes
                .iter()
                .any(|n| n.contains("no noise model"))
        };
        assert!(defaulted(&plain));
        let rig = fake::FAKE_RIG_TOML.replacen(
            "timeout_s = 0.5\n",
            "timeout_s = 0.5\nnoise = { electrons_per_dn_iso100 = 2.0, read_noise_e = 1.5 }\n",
            1,
        );
        let (state, _world, _dir) = fake::state_of(&rig, None);
        let record = capture(&state, body).await;
        let noise = record.noise.expect("the configured model");
        assert_eq!(
            (noise.electrons_per_dn_iso100, noise.read_noise_e),
            (2.0, 1.5)
        );
        assert!(!defaulted(&record));
        let (_, devices) = get(&state, "/api/v1/devices").await;
        let camera = devices
            .as_array()
            .unwrap()
            .iter()
            .find(|d| d["id"] == "camera")
            .unwrap();
        assert_eq!(
            camera["capabilities"]["noise"]["read_noise_e"], 1.5,
            "{camera}"
        );
    }

    #[tokio::test]
    async fn a_corrupted_eight_bit_frame_is_caught_too() {
        let (state, _dir) = fake::sim_state();
        capture(
            &state,
            r#"{"camera": "camera", "exposures_s": [0.01], "format": "rgb8"}"#,
        )
        .await;
        inject(&state, r#"{"fault": "corrupt_frame", "count": 2}"#).await;
        let (status, body) = post(
            &state,
            "/api/v1/captures?wait=true",
            r#"{"camera": "camera", "exposures_s": [0.01], "format": "rgb8"}"#,
        )
        .await;
        assert_eq!(
            (status, error_of(&body).0.as_str()),
            (StatusCode::BAD_GATEWAY, "verify_failed")
        );
        assert!(
            body["error"]["message"]
                .as_str()
                .unwrap()
                .contains("alternates between dark and bright"),
            "{body}"
        );
    }

    #[tokio::test]
    async fn a_rig_that_changes_during_a_capture_fails_it_and_it_is_not_listed() {
        let (state, world, dir) = fake::state(None);
        let mut events = state.events.subscribe();
        world.knobs().nudge_on_frame = Some(("turntable".into(), 0.1));
        let (status, body) = post(
            &state,
            "/api/v1/captures?wait=true",
            r#"{"camera": "camera", "exposures_s": [0.01, 0.1]}"#,
        )
        .await;
        assert_eq!(
            (status, error_of(&body).0.as_str()),
            (StatusCode::CONFLICT, "rig_changed")
        );
        let message = body["error"]["message"].as_str().unwrap();
        assert!(
            message.contains("`turntable` moved from 0 to 0.2"),
            "{message}"
        );
        let (_, listed) = get(&state, "/api/v1/captures").await;
        assert_eq!(listed, serde_json::json!([]));
        let folders: Vec<_> = std::fs::read_dir(dir.path().join("captures"))
            .unwrap()
            .collect();
        assert_eq!(folders.len(), 1);
        let folder = folders[0].as_ref().unwrap().path();
        assert!(
            folder.join("frame_001.png").is_file(),
            "the frames stay on disk"
        );
        assert!(!folder.join("capture.json").exists());
        let failed = std::iter::from_fn(|| events.try_recv().ok())
            .any(|e| matches!(e, Event::CaptureFailed { ref message, .. } if message.contains("rig changed")));
        assert!(failed);
    }

    #[tokio::test]
    async fn truth_exr_is_kept_only_when_every_light_frame_saw_the_same_radiance() {
        let (state, world, _dir) = fake::state(None);
        world.knobs().drifting_light = true;
        let record = capture(
            &state,
            r#"{"camera": "camera", "exposures_s": [0.01, 0.1], "hdr": true}"#,
        )
        .await;
        assert!(record.hdr.is_some());
        assert!(record.truth.is_none(), "the light drifted between frames");
        assert!(
            record.frames.iter().all(|f| f.truth.is_some()),
            "each frame keeps its own"
        );
        world.knobs().drifting_light = false;
        let steady = capture(
            &state,
            r#"{"camera": "camera", "exposures_s": [0.01, 0.1], "hdr": true}"#,
        )
        .await;
        assert_eq!(steady.truth.unwrap().name, "truth.exr");
    }

    #[tokio::test]
    async fn eight_bit_frames_get_no_linear_exr() {
        let (state, _world, dir) = fake::state(None);
        let (status, body) = post(
            &state,
            "/api/v1/captures?wait=true",
            r#"{"camera": "camera", "exposures_s": [0.1], "format": "rgb8"}"#,
        )
        .await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        assert!(body["frames"][0].get("exr").is_none(), "{body}");
        let record: CaptureRecord = serde_json::from_value(body).unwrap();
        let names: Vec<&str> = crate::storage::stored_files(&record)
            .map(|f| f.name.as_str())
            .collect();
        assert_eq!(names, ["frame_000.png", "truth_000.exr"]);
        let folder = dir.path().join("captures").join(&record.id);
        assert!(!folder.join("frame_000.exr").exists());
    }

    #[tokio::test]
    async fn an_eight_bit_hdr_capture_with_darks_is_merged_and_says_the_darks_stay_apart() {
        let (state, _world, _dir) = fake::state(None);
        let (status, body) = post(
            &state,
            "/api/v1/captures?wait=true",
            r#"{"camera": "camera", "exposures_s": [0.01, 0.04, 0.16], "format": "rgb8", "darks": 1, "hdr": true}"#,
        )
        .await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        let record: CaptureRecord = serde_json::from_value(body).unwrap();
        assert!(record.hdr.is_some());
        assert_eq!(dark_frames(&record), 3);
        let notes = &record.merge.as_ref().unwrap().notes;
        assert!(
            notes
                .iter()
                .any(|n| n.contains("dark frames not subtracted")),
            "{notes:?}"
        );
    }

    #[tokio::test]
    async fn a_real_camera_registers_only_with_a_mesh_intrinsics_and_an_automatic_start() {
        let files = tempfile::tempdir().unwrap();
        let mesh = files.path().join("tetrahedron.obj");
        std::fs::write(
            &mesh,
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
        )
        .unwrap();
        let lens = files.path().join("lens.json");
        std::fs::write(
            &lens,
            r#"{"width": 8, "height": 6, "fx": 10, "fy": 10, "cx": 4, "cy": 3}"#,
        )
        .unwrap();
        let body = |register: serde_json::Value| {
            serde_json::json!({"camera": "camera", "exposures_s": [0.1], "register": register})
                .to_string()
        };
        let (state, _world, _dir) = fake::state(None);
        for (register, field) in [
            (serde_json::json!({}), "register.mesh"),
            (serde_json::json!({"mesh": mesh}), "register.intrinsics"),
            (
                serde_json::json!({"mesh": mesh, "intrinsics": lens, "start": "commanded"}),
                "register.start",
            ),
        ] {
            let (status, answer) =
                post(&state, "/api/v1/captures?wait=true", &body(register)).await;
            assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
            assert_eq!(error_of(&answer).1.as_deref(), Some(field), "{answer}");
        }
        // The camera's configured intrinsics serve when the request names none.
        let rig = fake::FAKE_RIG_TOML.replacen(
            "timeout_s = 0.5\n",
            &format!(
                "timeout_s = 0.5\nintrinsics = {:?}\n",
                lens.display().to_string()
            ),
            1,
        );
        let (state, _world, _dir) = fake::state_of(&rig, None);
        let record = capture(&state, &body(serde_json::json!({"mesh": mesh}))).await;
        let registration = record.registration.unwrap();
        assert_eq!(registration.intrinsics, lens.display().to_string());
        // The fake scene is a gradient with no dark background: stored as a failure, not raised.
        let error = registration.error.expect("no silhouette in the fake scene");
        assert_eq!(error.field, "hdr", "{error:?}");
        assert!(record.hdr.is_some() && !record.frames.is_empty());
    }

    #[tokio::test]
    async fn auto_bracket_requests_are_checked_naming_the_field() {
        let (state, _world, _dir) = fake::state(None);
        for (body, field, code) in [
            (
                r#"{"camera": "camera", "auto_bracket": true, "exposures_s": [0.1]}"#,
                "auto_bracket",
                "invalid",
            ),
            (
                r#"{"camera": "camera", "exposures_s": [0.1], "ev_step": 1}"#,
                "ev_step",
                "invalid",
            ),
            (
                r#"{"camera": "camera", "auto_bracket": true, "ev_step": 4}"#,
                "ev_step",
                "out_of_range",
            ),
        ] {
            let (status, answer) = post(&state, "/api/v1/captures?wait=true", body).await;
            assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {answer}");
            assert_eq!(
                error_of(&answer),
                (code.to_string(), Some(field.to_string())),
                "{body}"
            );
        }
    }

    #[tokio::test]
    async fn an_automatic_bracket_of_the_fake_scene_covers_its_radiance_range() {
        let (state, _world, _dir) = fake::state(None);
        let record = capture(
            &state,
            r#"{"camera": "camera", "auto_bracket": true, "ev_step": 1, "hdr": true}"#,
        )
        .await;
        let bracket = record.bracket.unwrap();
        assert_eq!(bracket.ev_step, 1.0);
        let times: Vec<f64> = record
            .frames
            .iter()
            .map(|f| f.settings.exposure_s)
            .collect();
        assert_eq!(times, bracket.exposures_s);
        // Fake radiance runs from 0.05 to 0.05·(1 + 7 + 10 + 6) = 1.2 per second · GAIN counts.
        let span = fake::WHITE - fake::BLACK;
        let (bright, dim) = (1.2 * fake::GAIN, 0.05 * fake::GAIN);
        assert!(bright * times[0] <= 0.8 * span, "{times:?}");
        assert!(dim * times[times.len() - 1] >= 0.1 * span, "{times:?}");
        let merge = record.merge.unwrap();
        assert_eq!((merge.saturated, merge.unexposed), (0, 0));
    }
}
