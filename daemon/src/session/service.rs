//! The daemon's sessions (`/api/v1/sessions`): each runs as a task from its folder under
//! `sessions/<id>/`, owning the rig while it runs, so devices refuse everyone else (except
//! the e-stop); pause, resume and abort act between steps; a restarted daemon goes on with
//! every session its folders show unfinished.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

use lumitexel_core::reconstruct::{NoProgress, Progress};
use lumitexel_protocol::{Event, SessionOptions, SessionState, SessionStatus};

use super::folder::{FolderError, Manifest, SessionFolder};
use super::{Control, Observer, Outcome, Step};
use crate::actor::lock;
use crate::rig::{Rig, RigError};

/// Why a session request was refused.
#[derive(Debug, thiserror::Error)]
pub enum SessionsError {
    #[error("no session `{id}`")]
    NotFound { id: String },
    #[error("{field}: {message}")]
    Invalid {
        field: &'static str,
        message: String,
    },
    #[error("session `{id}` is {state:?}; {message}")]
    State {
        id: String,
        state: SessionState,
        message: &'static str,
    },
    #[error(transparent)]
    Owned(#[from] RigError),
    #[error(transparent)]
    Folder(#[from] FolderError),
}

/// One session the daemon knows.
struct Entry {
    folder: PathBuf,
    status: Mutex<SessionStatus>,
    /// The running task's control; `None` while no task runs.
    control: Mutex<Option<Arc<Control>>>,
}

/// Every session of the data directory.
pub struct Sessions {
    root: PathBuf,
    /// The rig configuration (TOML) sessions record in `session.json`.
    config: String,
    entries: Mutex<BTreeMap<String, Arc<Entry>>>,
}

impl Sessions {
    /// Sessions under `root` (`DATA/sessions`), recording `config` as their rig's.
    pub fn new(root: PathBuf, config: String) -> Self {
        Self {
            root,
            config,
            entries: Mutex::default(),
        }
    }

    pub fn list(&self) -> Vec<SessionStatus> {
        lock(&self.entries)
            .values()
            .map(|e| lock(&e.status).clone())
            .collect()
    }

    pub fn get(&self, id: &str) -> Result<SessionStatus, SessionsError> {
        Ok(lock(&self.entry(id)?.status).clone())
    }

    fn entry(&self, id: &str) -> Result<Arc<Entry>, SessionsError> {
        lock(&self.entries)
            .get(id)
            .cloned()
            .ok_or_else(|| SessionsError::NotFound { id: id.to_owned() })
    }

    /// Check `options` against the rig, make the session's folder and start it.
    pub fn start(
        self: &Arc<Self>,
        rig: &Arc<Rig>,
        mut options: SessionOptions,
    ) -> Result<SessionStatus, SessionsError> {
        let invalid = |field, message: String| SessionsError::Invalid { field, message };
        super::options::check(&options)
            .and_then(|()| super::options::check_operator(&options, !rig.manual_axes().is_empty()))
            .map_err(|(field, message)| invalid(field, message))?;
        let simulated = rig.registration().simulated_object();
        match (&options.object, &options.mesh, simulated) {
            (Some(asked), None, Some(there)) if asked != there => {
                return Err(invalid(
                    "object",
                    format!(
                        "the simulated turntable holds `{there}`, not `{asked}`; set [simulation] object in the rig file"
                    ),
                ));
            }
            (Some(_), None, None) => {
                return Err(invalid(
                    "object",
                    "built-in objects are for the simulated rig; name the mesh file".into(),
                ));
            }
            (None, None, Some(there)) => options.object = Some(there.to_owned()),
            (None, None, None) => {
                return Err(invalid("mesh", "name the object's mesh file".into()));
            }
            _ => {}
        }
        rig.check_not_owned()?;
        let id = crate::storage::timestamp_id(SystemTime::now());
        let folder = self.root.join(&id);
        let manifest = Manifest {
            format: 1,
            rig: rig.name().to_owned(),
            config_file: None,
            config: self.config.clone(),
            options: options.clone(),
        };
        drop(SessionFolder::create(&folder, manifest)?);
        let entry = Arc::new(Entry {
            status: Mutex::new(SessionStatus {
                id: id.clone(),
                state: SessionState::Created,
                views_done: 0,
                views: options.views as u32,
                folder: folder.display().to_string(),
                step: None,
                fault: None,
            }),
            folder,
            control: Mutex::default(),
        });
        lock(&self.entries).insert(id.clone(), entry.clone());
        self.spawn(rig, &id, &entry)?;
        self.get(&id)
    }

    /// Pause the session before its next step.
    pub fn pause(&self, id: &str) -> Result<SessionStatus, SessionsError> {
        let entry = self.entry(id)?;
        match lock(&entry.control).as_ref() {
            Some(control) => control.pause(),
            None => return Err(self.not_running(id, &entry, "it is not running")),
        }
        self.get(id)
    }

    /// Go on with a paused session.
    pub fn resume(
        self: &Arc<Self>,
        rig: &Arc<Rig>,
        id: &str,
    ) -> Result<SessionStatus, SessionsError> {
        let entry = self.entry(id)?;
        let state = lock(&entry.status).state;
        if state != SessionState::Paused || lock(&entry.control).is_some() {
            return Err(self.not_running(id, &entry, "only a paused session resumes"));
        }
        self.spawn(rig, id, &entry)?;
        self.get(id)
    }

    /// End the session: a running one before its next step, a paused one at once.
    pub fn abort(&self, id: &str) -> Result<SessionStatus, SessionsError> {
        let entry = self.entry(id)?;
        if let Some(control) = lock(&entry.control).as_ref() {
            control.abort();
            return self.get(id);
        }
        let state = lock(&entry.status).state;
        if state != SessionState::Paused {
            return Err(self.not_running(id, &entry, "it has ended"));
        }
        let mut folder = SessionFolder::open(&entry.folder)?;
        folder
            .journal
            .append(super::journal::Entry::Aborted)
            .map_err(FolderError::from)?;
        let mut status = lock(&entry.status);
        status.state = SessionState::Failed;
        status.fault = Some("aborted".into());
        Ok(status.clone())
    }

    fn not_running(&self, id: &str, entry: &Entry, message: &'static str) -> SessionsError {
        SessionsError::State {
            id: id.to_owned(),
            state: lock(&entry.status).state,
            message,
        }
    }

    /// Every session folder under the root: finished ones listed, unfinished ones started
    /// again (the first takes the rig; the others wait paused).
    pub fn resume_unfinished(self: &Arc<Self>, rig: &Arc<Rig>) {
        let Ok(dirs) = std::fs::read_dir(&self.root) else {
            return;
        };
        let mut dirs: Vec<PathBuf> = dirs.flatten().map(|d| d.path()).collect();
        dirs.sort();
        for dir in dirs {
            let Some(id) = dir.file_name().map(|n| n.to_string_lossy().into_owned()) else {
                continue;
            };
            let folder = match SessionFolder::open(&dir) {
                Ok(folder) => folder,
                Err(e) => {
                    tracing::warn!(folder = %dir.display(), "not a session folder: {e}");
                    continue;
                }
            };
            let done = &folder.done;
            let state = if done.reconstructed {
                SessionState::Done
            } else if done.aborted {
                SessionState::Failed
            } else {
                SessionState::Paused
            };
            let entry = Arc::new(Entry {
                status: Mutex::new(SessionStatus {
                    id: id.clone(),
                    state,
                    views_done: done.captured.len() as u32,
                    views: folder.manifest.options.views as u32,
                    folder: dir.display().to_string(),
                    step: None,
                    fault: None,
                }),
                folder: dir.clone(),
                control: Mutex::default(),
            });
            drop(folder);
            lock(&self.entries).insert(id.clone(), entry.clone());
            if state == SessionState::Paused {
                match self.spawn(rig, &id, &entry) {
                    Ok(()) => tracing::info!(session = %id, "resuming an unfinished session"),
                    Err(e) => {
                        lock(&entry.status).fault = Some(format!("not resumed at start-up: {e}"));
                    }
                }
            }
        }
    }

    /// Run the session in a task of its own, owning the rig until it ends or pauses.
    fn spawn(
        self: &Arc<Self>,
        rig: &Arc<Rig>,
        id: &str,
        entry: &Arc<Entry>,
    ) -> Result<(), SessionsError> {
        let ownership = rig.take_ownership(id)?;
        let folder = SessionFolder::open(&entry.folder)?;
        let control = Arc::new(Control::default());
        *lock(&entry.control) = Some(control.clone());
        {
            let mut status = lock(&entry.status);
            status.state = SessionState::Running;
            status.fault = None;
        }
        let (rig, entry) = (rig.clone(), entry.clone());
        tokio::spawn(async move {
            let observer = EventObserver {
                entry: entry.clone(),
                events: rig.events().clone(),
            };
            let outcome = super::run(rig.clone(), folder, &observer, &control).await;
            drop(ownership);
            *lock(&entry.control) = None;
            {
                let mut status = lock(&entry.status);
                match outcome {
                    Ok(Outcome::Done(_)) => {
                        status.state = SessionState::Done;
                        status.step = None;
                    }
                    Ok(Outcome::Paused { fault }) => {
                        status.state = SessionState::Paused;
                        status.fault = fault;
                    }
                    Ok(Outcome::Aborted) => {
                        status.state = SessionState::Failed;
                        status.fault = Some("aborted".into());
                    }
                    Err(e) => {
                        tracing::error!(session = %status.id, "session failed: {e}");
                        status.state = SessionState::Failed;
                        status.fault = Some(e.to_string());
                    }
                }
            }
            observer.announce();
        });
        Ok(())
    }
}

/// A session's steps as its status and `session_changed` events.
struct EventObserver {
    entry: Arc<Entry>,
    events: tokio::sync::broadcast::Sender<Event>,
}

impl EventObserver {
    fn announce(&self) {
        let session = lock(&self.entry.status).clone();
        let _ = self.events.send(Event::SessionChanged { session });
    }
}

impl Observer for EventObserver {
    fn step(&self, step: &Step) {
        {
            let mut status = lock(&self.entry.status);
            status.state = match step {
                Step::Calibrating => SessionState::Calibrating,
                Step::Reconstructing => SessionState::Reconstructing,
                Step::Done => SessionState::Done,
                _ => SessionState::Running,
            };
            match step {
                Step::Resuming { views } => status.views_done = *views as u32,
                Step::Measured { view, .. } => status.views_done = view + 1,
                _ => {}
            }
            status.step = Some(super::describe(step));
        }
        self.announce();
    }

    fn progress(&self) -> &dyn Progress {
        &NoProgress
    }
}
