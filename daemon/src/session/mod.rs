//! Acquisition sessions (seed sections 7.3 and 7.8): calibrate, then per view plan → place the
//! axes → capture (bracket, darks, HDR, registration) → resample into the planning atlas →
//! update, until the stopping rule says stop; then reconstruct the model. Every step is
//! journalled before the next begins, so a session cut off anywhere resumes from its folder
//! with no view lost or taken twice. `lumitexel acquire` runs it in-process.

pub mod by_hand;
pub mod estimate;
mod fault;
mod finish;
pub mod folder;
pub mod journal;
mod lamp;
pub mod light_fix;
pub mod options;
mod place;
pub mod service;
mod shot;
mod step;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use lumitexel_core::geometry::Mesh;
use lumitexel_core::kinematics::Directions;
use lumitexel_core::planner::search::{propose, should_stop};
use lumitexel_core::planner::{Planner, SearchOptions, Workspace};
use lumitexel_core::reconstruct::ReconstructOptions;
use lumitexel_protocol::CaptureRecord;
use rand::SeedableRng;
use rand_pcg::Pcg64;

pub use finish::SessionReport;
pub use folder::{FolderError, Manifest, SessionFolder};
pub use options::SessionOptions;
pub use step::{Observer, Step, describe};

use crate::capture::CaptureError;
use crate::motion::MotionError;
use crate::rig::Rig;
use estimate::Estimate;
use folder::{CapturedView, PlannedView};
use journal::Entry;

/// Why a session stopped short of its model; each names the view and device at fault.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error(transparent)]
    Folder(#[from] FolderError),
    #[error(transparent)]
    Journal(#[from] journal::JournalError),
    #[error("options: {field}: {message}")]
    Options {
        field: &'static str,
        message: String,
    },
    #[error("calibrating: {0}")]
    Calibrating(MotionError),
    #[error("view {view}: {error}")]
    Placing { view: u32, error: MotionError },
    #[error("view {view}: {message}")]
    Lamp { view: u32, message: String },
    #[error("view {view}: {error}")]
    Capture { view: u32, error: CaptureError },
    #[error("view {view}: {message}")]
    Measuring { view: u32, message: String },
    /// A journalled view's files cannot be read back (a folder gone, a failing disk).
    #[error("view {view}: {message}")]
    Unreadable { view: u32, message: String },
    #[error("reconstructing: {0}")]
    Reconstructing(String),
    /// A person did not confirm a placement (declined, or nobody answered in time).
    #[error("view {view}: {message}")]
    Operator { view: u32, message: String },
    /// A pause or abort was asked for while a placement prompt waited.
    #[error("interrupted while waiting for the operator")]
    Interrupted,
}

/// Retries of a view whose placing or capture failed on a device, after waits of 1, 2, 4 s.
pub const RETRIES: u32 = 3;
const FIRST_BACKOFF: std::time::Duration = std::time::Duration::from_secs(1);

/// Asks a running session to pause or abort between steps.
#[derive(Debug, Default)]
pub struct Control {
    pause: AtomicBool,
    abort: AtomicBool,
}

impl Control {
    /// Stop before the next step; the folder stays resumable.
    pub fn pause(&self) {
        self.pause.store(true, Ordering::SeqCst);
    }

    /// End the session before its next step; it is not resumed.
    pub fn abort(&self) {
        self.abort.store(true, Ordering::SeqCst);
    }
}

/// How a run of a session ended.
#[derive(Debug)]
pub enum Outcome {
    /// The model and report.json are written.
    Done(Box<SessionReport>),
    /// Stopped between steps, asked to (`fault: None`) or by a fault retries did not mend; a
    /// later run goes on.
    Paused { fault: Option<String> },
    /// Aborted; the journal says so and no later run goes on.
    Aborted,
}

/// Mean outline distance (px) above which a registration is taken for a wrong pose, not
/// noise: its view is kept on disk but not measured.
pub const MAX_RESIDUAL_PX: f64 = 2.0;

/// Whether the capture's registration found a pose to measure with.
fn trusted(record: &CaptureRecord) -> bool {
    let Some(registration) = &record.registration else {
        return false;
    };
    registration.error.is_none()
        && registration.file.is_some()
        && registration
            .result
            .as_ref()
            .is_some_and(|r| r.residual <= MAX_RESIDUAL_PX)
}

/// Seed of view `view`'s random choices: the same for a view however often it is resumed.
fn view_seed(seed: u64, view: u32) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ u64::from(view)
}

/// Time spent per stage, seconds.
#[derive(Debug, Default)]
struct Timings {
    /// Moving nothing: the bracket, darks and HDR merge.
    capture: f64,
    registration: f64,
    /// Moving the axes (or waiting for the operator).
    placing: f64,
    planning: f64,
    resampling: f64,
}

/// Run (or resume) the session in `folder` on `rig` until its model and report are written.
/// Runs its computation in place on the runtime's thread: call it on a multi-threaded
/// runtime.
pub async fn run(
    rig: Arc<Rig>,
    mut folder: SessionFolder,
    observer: &dyn Observer,
    control: &Control,
) -> Result<Outcome, SessionError> {
    if folder.done.aborted {
        return Ok(Outcome::Aborted);
    }
    let started = Instant::now();
    let options = folder.manifest.options.clone();
    let planner: Planner = options
        .planner
        .parse()
        .map_err(|message| SessionError::Options {
            field: "planner",
            message,
        })?;
    let mesh = session_mesh(&options)?;
    // Homing again on every start: a restarted controller may have lost its positions.
    observer.step(&Step::Calibrating);
    let homed = match place::calibrate(&rig).await {
        Ok(homed) => homed,
        Err(e) => return fault::halt(e, &rig),
    };
    if !folder.done.calibrated {
        folder.journal.append(Entry::Calibrated { homed })?;
        folder.done.calibrated = true;
    }
    let camera = rig.only_camera().map_err(|message| SessionError::Options {
        field: "camera",
        message,
    })?;
    let kinematics = place::within_travel(&rig, &camera, &mesh).ok_or(SessionError::Options {
        field: "kinematics",
        message: "the rig file does not say where its axes put camera and lamp: set [kinematics] with camera_distance_m".into(),
    })?;
    let mut workspace = Workspace {
        kinematics: kinematics.clone(),
        min_separation_deg: options.min_separation_deg,
        lamp_bar: None,
    };
    let hands = by_hand::ByHand::new(
        &rig,
        &folder.path,
        &kinematics,
        &camera,
        &mesh,
        (options.manual, options.simulated_operator, options.seed),
    )?;
    let mut timings = Timings::default();
    let mut estimate = Estimate::new(
        &mesh,
        options.planning_atlas,
        ReconstructOptions {
            atlas_size: options.planning_atlas,
            materials: options.materials,
            normals: false,
            seed: options.seed,
        },
    )
    .map_err(|e| SessionError::Options {
        field: "mesh",
        message: e.to_string(),
    })?;
    if !folder.done.captured.is_empty() {
        observer.step(&Step::Resuming {
            views: folder.done.captured.len(),
        });
        for captured in folder.done.captured.clone() {
            keep_lamp_in_view_of_bar(&mut workspace, &rig, hands.as_ref(), &captured);
            let view = measured_view(&folder, &captured)?;
            tokio::task::block_in_place(|| estimate.add(view.as_ref()));
        }
    }
    'views: while folder.done.stopped.is_none() {
        if control.abort.load(Ordering::SeqCst) {
            folder.journal.append(Entry::Aborted)?;
            return Ok(Outcome::Aborted);
        }
        if control.pause.swap(false, Ordering::SeqCst) {
            return Ok(Outcome::Paused { fault: None });
        }
        let index = folder.done.captured.len() as u32;
        let planning = Instant::now();
        let planned = match folder.done.planned.clone() {
            Some(planned) => planned,
            None => {
                observer.step(&Step::Planning {
                    view: index,
                    budget: options.views,
                });
                let planned = tokio::task::block_in_place(|| {
                    plan(&estimate, planner, &workspace, &options, index)
                })?;
                folder.journal.append(Entry::Planned(planned.clone()))?;
                folder.done.planned = Some(planned.clone());
                planned
            }
        };
        timings.planning += planning.elapsed().as_secs_f64();
        let mut attempt = 0;
        let record = loop {
            let shot = shot::Shot {
                rig: &rig,
                folder: &folder,
                kinematics: &kinematics,
                camera: &camera,
                options: &options,
                hands: hands.as_ref(),
                control,
            };
            match shot.take(&planned, &mut timings, observer).await {
                Ok(records) => break records,
                // The loop's head pauses or aborts.
                Err(SessionError::Interrupted) => continue 'views,
                Err(e) if e.kind(&rig) == fault::FaultKind::Retry && attempt < RETRIES => {
                    let wait = FIRST_BACKOFF * 2u32.pow(attempt);
                    attempt += 1;
                    tracing::warn!(view = index, attempt, "{e}; trying again in {wait:?}");
                    observer.step(&Step::Retrying {
                        view: index,
                        attempt,
                        error: e.to_string(),
                    });
                    tokio::time::sleep(wait).await;
                }
                Err(e) => return fault::halt(e, &rig),
            }
        };
        let (silhouette, record) = record;
        let registering = silhouette
            .registration
            .as_ref()
            .and_then(|r| r.result.as_ref())
            .map_or(0.0, |r| r.seconds);
        timings.registration += registering;
        timings.capture -= registering;
        let registered = trusted(&silhouette);
        let view_folder = format!("{}/{}", crate::storage::VIEWS_FOLDER, record.id);
        let silhouette_folder = format!("{}/{}", folder::SILHOUETTES_FOLDER, silhouette.id);
        let lamp = lamp::of_view(
            (&rig, &kinematics, hands.as_ref()),
            &folder,
            (index, &silhouette, &record),
            (&silhouette_folder, &view_folder),
        )?;
        let captured = CapturedView {
            view: index,
            folder: view_folder,
            light_position_m: lamp.position_m,
            light_intensity_w_sr: lamp.intensity_w_sr,
            silhouette: Some(silhouette_folder),
            registered,
            light_fix: lamp.fix,
            light_sigma_m: Some(lamp.sigma_m),
            bar_m: lamp.bar_m,
            truth: rig
                .simulated_world()
                .and_then(|world| view_truth(world, &rig, &camera)),
        };
        folder
            .journal
            .append(Entry::Captured(Box::new(captured.clone())))?;
        folder.done.planned = None;
        folder.done.captured.push(captured.clone());
        keep_lamp_in_view_of_bar(&mut workspace, &rig, hands.as_ref(), &captured);
        let resampling = Instant::now();
        let view = measured_view(&folder, &captured)?;
        let before = (
            estimate.state.log_covariance_norms(),
            estimate.state.rank_sum(),
        );
        let refitted = tokio::task::block_in_place(|| estimate.add(view.as_ref()));
        let after = (
            estimate.state.log_covariance_norms(),
            estimate.state.rank_sum(),
        );
        timings.resampling += resampling.elapsed().as_secs_f64();
        let pictures = folder.path.join(estimate::PICTURES_FOLDER);
        if let Err(e) = estimate.write_pictures(&pictures) {
            tracing::warn!("the session's pictures: {e}");
        }
        // The measured view holds the HDR already; an unregistered one is read for its picture.
        let written = match &view {
            Some(measured) => write_last_view(&measured.radiance, &pictures),
            None => lumitexel_core::linear_image::LinearImage::read_exr(
                &folder.path.join(&captured.folder).join("hdr.exr"),
            )
            .map_err(|e| e.to_string())
            .and_then(|hdr| write_last_view(&hdr, &pictures)),
        };
        if let Err(e) = written {
            tracing::warn!("the last view's picture: {e}");
        }
        let coverage = estimate
            .coverage
            .last()
            .copied()
            .unwrap_or(estimate::Coverage {
                imaged_fraction: 0.0,
                full_rank_fraction: 0.0,
            });
        observer.step(&Step::Measured {
            view: index,
            objective: estimate.state.objective(),
            full_rank_fraction: coverage.full_rank_fraction,
            registered: captured.registered,
        });
        let views = folder.done.captured.len();
        // Across a refit the Hessians are about another estimate: only the budget stops.
        let threshold = if refitted { 0.0 } else { options.threshold };
        if let Some(reason) = should_stop(
            (&before.0, before.1),
            (&after.0, after.1),
            views,
            options.views,
            threshold,
        ) {
            let reason = serde_json::to_value(reason)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default();
            observer.step(&Step::Stopped {
                views: views as u32,
                reason: reason.clone(),
            });
            folder.journal.append(Entry::Stopped {
                views: views as u32,
                reason: reason.clone(),
            })?;
            folder.done.stopped = Some(reason);
        }
    }
    observer.step(&Step::Reconstructing);
    let report = finish::reconstruct(&folder, &mesh, &estimate, &timings, started, observer)?;
    folder.journal.append(Entry::Reconstructed)?;
    observer.step(&Step::Done);
    Ok(Outcome::Done(Box::new(report)))
}

/// The object's mesh: the options' file, else the built-in object.
fn session_mesh(options: &SessionOptions) -> Result<Mesh, SessionError> {
    let error = |field, message: String| SessionError::Options { field, message };
    match (&options.mesh, &options.object) {
        (Some(path), _) => Mesh::load(std::path::Path::new(path))
            .map_err(|e| error("mesh", format!("{path}: {e}"))),
        (None, Some(name)) => lumitexel_core::objects::builtin(name)
            .map(|o| o.mesh)
            .ok_or_else(|| {
                error(
                    "object",
                    format!("no built-in object `{name}` (see `lumitexel objects`)"),
                )
            }),
        (None, None) => Err(error(
            "mesh",
            "name the object's mesh file (or a built-in object on the simulated rig)".into(),
        )),
    }
}

/// The view after `index` views: proposed by `planner` from the estimate, always one the rig
/// reaches, with the axis positions that give it.
fn plan(
    estimate: &Estimate,
    planner: Planner,
    workspace: &Workspace,
    options: &SessionOptions,
    index: u32,
) -> Result<PlannedView, SessionError> {
    let mut rng = Pcg64::seed_from_u64(view_seed(options.seed, index));
    let angles = propose(
        planner,
        &estimate.state,
        workspace,
        &SearchOptions::default(),
        index as usize,
        options.views,
        &mut rng,
    );
    let deg = |(a, e): (f64, f64)| (a.to_degrees(), e.to_degrees());
    let directions = Directions {
        camera: deg(angles.camera),
        lamp: deg(angles.light),
    };
    let positions =
        workspace
            .kinematics
            .inverse(&directions)
            .map_err(|e| SessionError::Measuring {
                view: index,
                message: format!("the planned view is out of reach: {e}"),
            })?;
    let predicted_gain = match planner {
        Planner::Uncertainty => estimate.state.gain(&workspace.pose(&angles)),
        _ => 0.0,
    };
    Ok(PlannedView {
        view: index,
        camera_deg: directions.camera,
        lamp_deg: directions.lamp,
        positions,
        predicted_gain,
    })
}

/// The last view's picture in the session folder's `plan/`, served with the others.
pub const LAST_VIEW_PICTURE: &str = "last_view.png";

/// A view's HDR `hdr`, tone-mapped (automatic exposure), as `dir`'s `last_view.png`.
fn write_last_view(
    hdr: &lumitexel_core::linear_image::LinearImage,
    dir: &std::path::Path,
) -> Result<(), String> {
    let part = dir.join(format!(".part-{LAST_VIEW_PICTURE}"));
    hdr.write_preview_png(&part, hdr.auto_exposure_scale(0.99))
        .map_err(|e| e.to_string())?;
    std::fs::rename(&part, dir.join(LAST_VIEW_PICTURE)).map_err(|e| e.to_string())
}

/// Where the simulated world has camera `camera` and the lamp now, in the object's frame.
fn view_truth(
    world: &lumitexel_simulator::SharedWorld,
    rig: &Rig,
    camera: &str,
) -> Option<journal::ViewTruth> {
    let intrinsics = rig.registration().intrinsics(camera)?;
    let world = lumitexel_simulator::world::lock(world);
    let pose = world.object_camera(&intrinsics).world_to_camera;
    let rotation = pose.rotation.to_rotation_matrix();
    let lamp = world
        .object_to_world()
        .inverse_transform_point(&world.lamp_position());
    Some(journal::ViewTruth {
        r: std::array::from_fn(|i| std::array::from_fn(|j| rotation[(i, j)])),
        t: pose.translation.vector.into(),
        light_position_m: lamp.coords.into(),
    })
}

/// Once a view's flash image placed the bar, the uncertainty planner keeps later views' lamps
/// where the bar can locate them (the bar stands still in the rig while a person moves things).
fn keep_lamp_in_view_of_bar(
    workspace: &mut Workspace,
    rig: &Rig,
    hands: Option<&by_hand::ByHand<'_>>,
    captured: &CapturedView,
) {
    if workspace.lamp_bar.is_none()
        && let Some(hands) = hands
    {
        workspace.lamp_bar =
            lamp::bar_for_planning((rig, &workspace.kinematics), captured, hands.free);
    }
}

/// A captured view as the reconstruction takes it (`None`: not registered, so unused).
fn measured_view(
    folder: &SessionFolder,
    captured: &CapturedView,
) -> Result<Option<lumitexel_core::reconstruct::View>, SessionError> {
    if !captured.registered {
        return Ok(None);
    }
    use crate::reconstruct_input::InputError;
    crate::reconstruct_input::session_view(&folder.path, captured)
        .map(Some)
        .map_err(|e| {
            let (view, message) = (captured.view, e.to_string());
            match e {
                InputError::File { .. } | InputError::NotFound { .. } => {
                    SessionError::Unreadable { view, message }
                }
                _ => SessionError::Measuring { view, message },
            }
        })
}
