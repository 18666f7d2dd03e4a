//! The session's steps as they begin, in words for a person, and who hears of them.

use lumitexel_core::reconstruct::Progress;

use super::RETRIES;

/// A step of the session, as it begins; for progress bars and events.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    Calibrating,
    /// Views measured so far, before each is re-read on resume.
    Resuming {
        views: usize,
    },
    Planning {
        view: u32,
        budget: usize,
    },
    Placing {
        view: u32,
        camera_deg: (f64, f64),
        lamp_deg: (f64, f64),
    },
    /// Waiting for a person to place camera or lamp (manual sessions).
    Asking {
        view: u32,
        message: String,
    },
    Capturing {
        view: u32,
    },
    /// The view failed on a device and is tried again.
    Retrying {
        view: u32,
        attempt: u32,
        error: String,
    },
    /// View measured: the objective and coverage after it.
    Measured {
        view: u32,
        objective: f64,
        full_rank_fraction: f64,
        registered: bool,
    },
    Stopped {
        views: u32,
        reason: String,
    },
    Reconstructing,
    Done,
}

/// A step in words, for a person.
pub fn describe(step: &Step) -> String {
    match step {
        Step::Calibrating => "calibrating: homing the axes".to_owned(),
        Step::Resuming { views } => format!("resuming after {views} views"),
        Step::Planning { view, .. } => format!("view {view}: planning"),
        Step::Placing {
            view,
            camera_deg,
            lamp_deg,
        } => format!(
            "view {view}: camera to azimuth {:.0}°, elevation {:.0}°; lamp to {:.0}°, {:.0}°",
            camera_deg.0, camera_deg.1, lamp_deg.0, lamp_deg.1
        ),
        Step::Asking { message, .. } => format!("waiting for the operator: {message}"),
        Step::Capturing { view } => format!("view {view}: capturing"),
        Step::Retrying { view, attempt, .. } => {
            format!("view {view}: trying again ({attempt} of {RETRIES})")
        }
        Step::Measured {
            view,
            full_rank_fraction,
            registered,
            ..
        } => format!(
            "view {view}: {}{:.0} % of the surface fully measured",
            if *registered { "" } else { "not registered; " },
            100.0 * full_rank_fraction
        ),
        Step::Stopped { views, reason } => format!("stopped after {views} views: {reason}"),
        Step::Reconstructing => "reconstructing the model".to_owned(),
        Step::Done => "done".to_owned(),
    }
}

/// Receives the session's steps and the reconstruction's progress.
pub trait Observer: Sync {
    fn step(&self, step: &Step);
    /// Where the reconstruction's long stages report.
    fn progress(&self) -> &dyn Progress;
}
