//! The session's end: the model reconstructed from every registered view, scored against the
//! truth and held-out renderings when the object is a simulated built-in one, and report.json
//! written last with the session's own figures (planner, stop, coverage and objective per view,
//! time per stage).

use std::time::Instant;

use lumitexel_core::atlas::{AtlasOptions, build};
use lumitexel_core::geometry::Mesh;
use lumitexel_core::reconstruct::ReconstructOptions;
use lumitexel_core::reconstruct::bench::{self, heldout_against_truth, heldout_views};
use lumitexel_core::reconstruct::report::Report;
use lumitexel_core::reconstruct::simulated::{Placement, SimulatedViews};
use serde::Serialize;

use super::estimate::Estimate;
use super::folder::SessionFolder;
use super::{Observer, SessionError, Timings};

/// Held-out renderings' size, pixels.
const HELDOUT_SIZE: (u32, u32) = (512, 384);
/// Offset of the held-out poses' seed from the session's.
const HELDOUT_SEED_OFFSET: u64 = 7919;

/// report.json of a session: the reconstruction's report and the session's figures.
#[derive(Debug, Serialize)]
pub struct SessionReport {
    #[serde(flatten)]
    pub model: Report,
    pub planner: String,
    /// Why no more views were taken.
    pub stop: Option<String>,
    pub views_captured: usize,
    pub views_registered: usize,
    /// Per view, of the planning atlas's texels.
    pub coverage: CoverageSeries,
    /// The planner's objective (eq. 7.7) after each view.
    pub objective: Vec<f64>,
}

#[derive(Debug, Serialize)]
pub struct CoverageSeries {
    pub imaged_fraction: Vec<f64>,
    pub full_rank_fraction: Vec<f64>,
}

/// Reconstruct from the folder's registered views and write `model/` and `report.json`.
pub(super) fn reconstruct(
    folder: &SessionFolder,
    mesh: &Mesh,
    estimate: &Estimate,
    timings: &Timings,
    started: Instant,
    observer: &dyn Observer,
) -> Result<SessionReport, SessionError> {
    let failed = |e: String| SessionError::Reconstructing(e);
    let options = &folder.manifest.options;
    // The views the journal (already replayed) records as registered, read once more from disk.
    let views = folder
        .done
        .captured
        .iter()
        .filter(|v| v.registered)
        .map(|v| crate::reconstruct_input::session_view(&folder.path, v))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| failed(e.to_string()))?;
    let atlas = build(mesh, options.model_atlas, &AtlasOptions::default())
        .map_err(|e| failed(format!("model atlas: {e}")))?;
    let reconstruct_options = ReconstructOptions {
        atlas_size: options.model_atlas,
        materials: options.materials,
        normals: options.normals,
        seed: options.seed,
    };
    let progress = observer.progress();
    let (reconstruction, lumitexels, figures) = tokio::task::block_in_place(|| {
        lumitexel_core::reconstruct::reconstruct(atlas, &views, &reconstruct_options, progress)
    })
    .map_err(|e| failed(e.to_string()))?;
    let name = options.object.clone().unwrap_or_else(|| {
        options
            .mesh
            .as_deref()
            .and_then(|m| std::path::Path::new(m).file_stem())
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    });
    let mut model = bench::report(&name, views.len(), &reconstruction, &lumitexels, &figures);
    let mut heldout_images = Vec::new();
    let simulated = options
        .object
        .as_deref()
        .filter(|_| options.mesh.is_none())
        .and_then(lumitexel_core::objects::builtin);
    if let Some(object) = simulated {
        bench::add_truth(&mut model, &reconstruction, &lumitexels, &figures, &object);
        let setup = SimulatedViews {
            views: options.heldout,
            width: HELDOUT_SIZE.0,
            height: HELDOUT_SIZE.1,
            noise: 0.0,
            placement: Placement::AllAround,
            seed: options.seed.wrapping_add(HELDOUT_SEED_OFFSET),
        };
        let heldout = heldout_views(&object, &setup);
        let (figure, images) = heldout_against_truth(&reconstruction, &object, &heldout);
        model.heldout = figure;
        heldout_images = images;
        if let Some(truth) = model.truth.as_mut() {
            let registered = folder.done.captured.iter().filter(|v| v.registered);
            let errors: Vec<PoseErrors> = registered
                .zip(&views)
                .filter_map(|(captured, view)| {
                    let centre = lumitexel_simulator::arm_centre(Some(mesh));
                    pose_errors(view, &captured.truth?, &centre)
                })
                .collect();
            let p95 = |pick: fn(&PoseErrors) -> f64| {
                percentile_95(errors.iter().map(pick).collect::<Vec<_>>())
            };
            truth.rotation_error_deg_p95 = p95(|e| e.rotation_deg);
            truth.translation_error_rel_p95 = p95(|e| e.translation_rel);
            truth.light_position_error_rel_p95 = p95(|e| e.light_rel);
        }
    }
    let resampling = model.timings_s.get("resampling").copied().unwrap_or(0.0);
    for (stage, seconds) in [
        ("capture", timings.capture),
        ("registration", timings.registration),
        ("placing", timings.placing),
        ("planning", timings.planning),
        ("resampling", resampling + timings.resampling),
        ("total", started.elapsed().as_secs_f64()),
    ] {
        model.timings_s.insert(stage.into(), seconds);
    }
    let report = SessionReport {
        model,
        planner: options.planner.clone(),
        stop: folder.done.stopped.clone(),
        views_captured: folder.done.captured.len(),
        views_registered: views.len(),
        coverage: CoverageSeries {
            imaged_fraction: estimate
                .coverage
                .iter()
                .map(|c| c.imaged_fraction)
                .collect(),
            full_rank_fraction: estimate
                .coverage
                .iter()
                .map(|c| c.full_rank_fraction)
                .collect(),
        },
        objective: estimate.objective.clone(),
    };
    crate::model_output::write_outputs(&folder.path, &reconstruction, &report, &heldout_images)
        .map_err(|e| failed(format!("{e:#}")))?;
    Ok(report)
}

/// One view's registration and light against the simulator's truth.
struct PoseErrors {
    rotation_deg: f64,
    translation_rel: f64,
    light_rel: f64,
}

fn pose_errors(
    view: &lumitexel_core::reconstruct::View,
    truth: &super::journal::ViewTruth,
    centre: &nalgebra::Point3<f64>,
) -> Option<PoseErrors> {
    use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_fn(|i, j| truth.r[i][j]));
    let registered = view.camera.world_to_camera;
    let rotation_deg = (registered.rotation.to_rotation_matrix().inverse() * rotation)
        .angle()
        .to_degrees();
    let t_true = Vector3::from(truth.t);
    let translation_rel =
        (registered.translation.vector - t_true).norm() / t_true.norm().max(1e-12);
    let light_true = Point3::from(truth.light_position_m);
    let light_rel =
        (view.light_position - light_true).norm() / (light_true - centre).norm().max(1e-12);
    [rotation_deg, translation_rel, light_rel]
        .iter()
        .all(|v| v.is_finite())
        .then_some(PoseErrors {
            rotation_deg,
            translation_rel,
            light_rel,
        })
}

/// The 95th percentile (nearest rank) of `values`; `None` when empty.
fn percentile_95(mut values: Vec<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let rank = ((0.95 * values.len() as f64).ceil() as usize).clamp(1, values.len());
    Some(values[rank - 1])
}
