//! Captures started over the API run as jobs of their own: the request answers at once, and
//! `GET /api/v1/captures/{id}` reads the job's progress, then how it ended, while the daemon runs.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use lumitexel_protocol::{CaptureJob, CaptureRecord, CaptureState, ErrorDetail};

use crate::actor::lock;
use crate::capture::{Control, Started};

/// Ended jobs kept for reading back; older ones are forgotten (their folders stay).
const KEPT_ENDED: usize = 256;

/// How a job ended.
#[derive(Debug, Clone)]
enum Ended {
    Complete(Box<CaptureRecord>),
    Failed {
        state: CaptureState,
        error: ErrorDetail,
    },
}

/// One capture running (or run) as a job.
#[derive(Debug)]
pub struct Job {
    id: String,
    camera: String,
    started_unix_s: f64,
    control: Arc<Control>,
    ended: Mutex<Option<Ended>>,
}

impl Job {
    pub fn new(started: &Started) -> Self {
        Self {
            id: started.id().to_string(),
            camera: started.camera().to_string(),
            started_unix_s: started.started_unix_s(),
            control: Arc::new(Control::with_total(started.frame_count())),
            ended: Mutex::new(None),
        }
    }

    pub fn control(&self) -> &Arc<Control> {
        &self.control
    }

    pub fn is_running(&self) -> bool {
        lock(&self.ended).is_none()
    }

    pub fn complete(&self, record: CaptureRecord) {
        *lock(&self.ended) = Some(Ended::Complete(Box::new(record)));
    }

    /// Ended without a record: `aborted` (e-stop, cancel) or `failed`.
    pub fn fail(&self, aborted: bool, error: ErrorDetail) {
        let state = if aborted {
            CaptureState::Aborted
        } else {
            CaptureState::Failed
        };
        *lock(&self.ended) = Some(Ended::Failed { state, error });
    }

    pub fn view(&self) -> CaptureJob {
        let (done, total) = self.control.progress();
        let mut view = CaptureJob {
            id: self.id.clone(),
            state: CaptureState::Running,
            camera: Some(self.camera.clone()),
            started_unix_s: Some(self.started_unix_s),
            frames_done: Some(done),
            frames_total: Some(total),
            error: None,
            record: None,
        };
        match lock(&self.ended).clone() {
            None => {}
            Some(Ended::Complete(record)) => {
                view.state = CaptureState::Complete;
                view.record = Some(*record);
            }
            Some(Ended::Failed { state, error }) => {
                view.state = state;
                view.error = Some(error);
            }
        }
        view
    }
}

/// Fails its job if dropped while the job still runs (its task panicked or was dropped).
pub struct EndGuard(pub Arc<Job>);

impl Drop for EndGuard {
    fn drop(&mut self) {
        if self.0.is_running() {
            self.0.fail(
                false,
                ErrorDetail {
                    code: lumitexel_protocol::ErrorCode::Internal,
                    message: format!("capture `{}`: its task ended unexpectedly", self.0.id),
                    field: None,
                    device: None,
                },
            );
        }
    }
}

/// Every job of this daemon run, by capture id.
#[derive(Debug, Default)]
pub struct Jobs(Mutex<HashMap<String, Arc<Job>>>);

impl Jobs {
    pub fn insert(&self, job: Arc<Job>) {
        let mut jobs = lock(&self.0);
        let mut ended: Vec<String> = jobs
            .values()
            .filter(|j| !j.is_running())
            .map(|j| j.id.clone())
            .collect();
        if ended.len() > KEPT_ENDED {
            // Capture ids sort by their start time (suffixes only break ties within a millisecond).
            ended.sort();
            for id in &ended[..ended.len() - KEPT_ENDED] {
                jobs.remove(id);
            }
        }
        jobs.insert(job.id.clone(), job);
    }

    pub fn get(&self, id: &str) -> Option<Arc<Job>> {
        lock(&self.0).get(id).cloned()
    }
}
