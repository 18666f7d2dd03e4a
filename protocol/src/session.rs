//! Acquisition sessions: the options that start one (`lumitexel acquire`, `POST
//! /api/v1/sessions`, stored in `session.json`) and what `GET /api/v1/sessions/{id}` shows.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A session's settings. Angles in degrees, distances in metres, times in seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SessionOptions {
    /// Built-in object on the simulated rig (`lumitexel objects`); `None`: the rig's own.
    pub object: Option<String>,
    /// Mesh file (.obj or .ply, metres) of the object on a real rig.
    pub mesh: Option<String>,
    /// `uncertainty`, `uniform`, `random` or `expert`.
    pub planner: String,
    /// View budget.
    pub views: usize,
    /// Camera and lamp are placed by a person answering a prompt per placement.
    pub manual: bool,
    /// Simulated rig only: a simulated person answers the manual prompts, placing with errors
    /// of up to ±5° per joint and ±10 % of the distance.
    pub simulated_operator: bool,
    /// Seed of the planner's random choices (same seed, same session).
    pub seed: u64,
    /// Stop early when a view gains no rank and shrinks the measured texels' ‖CoV‖ by less than
    /// this share (0: use the whole budget).
    pub threshold: f64,
    /// Planning atlas side, texels.
    pub planning_atlas: u32,
    /// Model atlas side, texels.
    pub model_atlas: u32,
    /// Materials to split into (`None`: the split criterion chooses).
    pub materials: Option<usize>,
    /// Fit per-texel normals.
    pub normals: bool,
    /// Smallest camera–lamp angle seen from the object, degrees.
    pub min_separation_deg: f64,
    /// Dark frames per exposure (through the session's dark library).
    pub darks: u32,
    /// Simulated objects only: noise-free views rendered at random poses to score the model.
    pub heldout: usize,
}

impl Default for SessionOptions {
    fn default() -> Self {
        Self {
            object: None,
            mesh: None,
            planner: "uncertainty".into(),
            views: 12,
            manual: false,
            simulated_operator: false,
            seed: 1,
            threshold: 0.0,
            planning_atlas: 128,
            model_atlas: 256,
            materials: None,
            normals: true,
            min_separation_deg: 10.0,
            darks: 1,
            heldout: 4,
        }
    }
}

/// Where a session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SessionState {
    Created,
    Calibrating,
    Running,
    /// Stopped between steps (asked to, or by a fault it could not retry away); `resume`
    /// goes on.
    Paused,
    Reconstructing,
    Done,
    /// Aborted, or ended by an error resuming cannot mend.
    Failed,
}

/// A session as the API shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SessionStatus {
    pub id: String,
    pub state: SessionState,
    /// Views captured so far.
    pub views_done: u32,
    /// The view budget.
    pub views: u32,
    /// The session folder.
    pub folder: String,
    /// What it does now, for a person ("view 3: capturing").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<String>,
    /// Why it is paused or failed: the device or stage at fault and what to do.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<String>,
}
