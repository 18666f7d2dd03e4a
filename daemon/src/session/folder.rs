//! A session folder: `session.json` written first (so a folder without it is no session),
//! then `journal.jsonl`, the views under `views/NNNN/`, the session's dark library under
//! `darks/`, and at the end `model/` and `report.json`. Opening one replays its journal into
//! what is done and what comes next.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use super::journal::{CapturedView, PlannedView};
use super::journal::{Entry, Journal, JournalError};
use super::options::SessionOptions;
use crate::storage::{self, Storage, StorageError};

/// A session folder's folder of silhouette captures.
pub const SILHOUETTES_FOLDER: &str = "silhouettes";

/// The session's manifest in its folder.
pub const MANIFEST_FILE: &str = "session.json";

/// What `session.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Format of the folder.
    pub format: u32,
    /// The rig's name.
    pub rig: String,
    /// The rig's configuration file (absolute), if it came from one; read again on resume.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config_file: Option<String>,
    /// The rig's configuration (TOML) as the session ran it.
    pub config: String,
    pub options: SessionOptions,
}

/// Why a session folder cannot be made or read.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    #[error(transparent)]
    Journal(#[from] JournalError),
    #[error(transparent)]
    Storage(#[from] StorageError),
    #[error("{path}: {message}")]
    Manifest { path: String, message: String },
    #[error(
        "{path} already holds a session; resume it (`lumitexel acquire --resume {path}`) or choose another folder"
    )]
    Exists { path: String },
    #[error("{path}: journal line {line}: {message}")]
    Out {
        path: String,
        line: usize,
        message: String,
    },
}

/// What the journal says is done.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Done {
    pub calibrated: bool,
    pub captured: Vec<CapturedView>,
    /// Planned, not captured: done again with the same positions.
    pub planned: Option<PlannedView>,
    pub stopped: Option<String>,
    pub reconstructed: bool,
    pub aborted: bool,
    /// Bytes of a torn last journal line that were cut off.
    pub torn_bytes: usize,
}

impl Done {
    /// Replay `entries` (the journal's, in order).
    fn replay(path: &Path, entries: Vec<Entry>) -> Result<Self, FolderError> {
        let mut done = Done::default();
        for (line, entry) in entries.into_iter().enumerate() {
            let out = |message: String| FolderError::Out {
                path: path.display().to_string(),
                line: line + 1,
                message,
            };
            match entry {
                Entry::Created { .. } => {}
                Entry::Calibrated { .. } => done.calibrated = true,
                Entry::Planned(planned) => {
                    if planned.view as usize != done.captured.len() {
                        return Err(out(format!(
                            "view {} planned after {} captured views",
                            planned.view,
                            done.captured.len()
                        )));
                    }
                    done.planned = Some(planned);
                }
                Entry::Captured(captured) => {
                    if done.planned.as_ref().map(|p| p.view) != Some(captured.view) {
                        return Err(out(format!(
                            "view {} captured without its plan",
                            captured.view
                        )));
                    }
                    if done.captured.iter().any(|c| c.folder == captured.folder) {
                        return Err(out(format!("{} is journalled twice", captured.folder)));
                    }
                    done.planned = None;
                    done.captured.push(*captured);
                }
                Entry::Stopped { reason, .. } => done.stopped = Some(reason),
                Entry::Reconstructed => done.reconstructed = true,
                Entry::Aborted => done.aborted = true,
            }
        }
        Ok(done)
    }
}

/// An open session folder: its manifest, its journal and its view storage.
pub struct SessionFolder {
    pub path: PathBuf,
    pub manifest: Manifest,
    pub journal: Journal,
    pub storage: std::sync::Arc<Storage>,
    /// The silhouette captures, `silhouettes/NNNN/`.
    pub silhouettes: std::sync::Arc<Storage>,
    pub done: Done,
}

impl SessionFolder {
    /// Make a new session in `path` (created; refused where a session is already there):
    /// `session.json` first, then the journal's first line.
    pub fn create(path: &Path, manifest: Manifest) -> Result<Self, FolderError> {
        if path.join(MANIFEST_FILE).exists() {
            return Err(FolderError::Exists {
                path: path.display().to_string(),
            });
        }
        std::fs::create_dir_all(path).map_err(storage::io(path))?;
        let json = serde_json::to_vec_pretty(&manifest).expect("manifests serialise");
        storage::write_durably(path, MANIFEST_FILE, &json)?;
        let mut folder = Self::open(path)?;
        folder.journal.append(Entry::Created {
            options: manifest.options,
            rig: manifest.rig,
        })?;
        Ok(folder)
    }

    /// Open the session in `path` and replay its journal.
    pub fn open(path: &Path) -> Result<Self, FolderError> {
        let manifest = read_manifest(path)?;
        let (journal, read) = Journal::open(path)?;
        let mut done = Done::replay(path, read.entries)?;
        done.torn_bytes = read.torn_bytes;
        let storage = std::sync::Arc::new(Storage::open_session(path, storage::VIEWS_FOLDER)?);
        let silhouettes = std::sync::Arc::new(Storage::open_session(path, SILHOUETTES_FOLDER)?);
        Ok(Self {
            path: path.to_path_buf(),
            manifest,
            journal,
            storage,
            silhouettes,
            done,
        })
    }

    /// Remove view and silhouette folders the journal does not record (captures cut off by a
    /// crash, marked incomplete or not), so the view is taken again under the same number.
    pub fn remove_unjournalled_views(&self) -> Result<Vec<String>, FolderError> {
        let mut removed = Vec::new();
        for store in [&self.storage, &self.silhouettes] {
            let dir = store.captures_folder();
            let Ok(entries) = std::fs::read_dir(dir) else {
                continue;
            };
            let parent = dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let before = removed.len();
            for entry in entries.flatten() {
                let name = entry.file_name().to_string_lossy().into_owned();
                let relative = format!("{parent}/{name}");
                let journalled = self.done.captured.iter().any(|c| {
                    c.folder == relative || c.silhouette.as_deref() == Some(relative.as_str())
                });
                if journalled {
                    continue;
                }
                let path = entry.path();
                std::fs::remove_dir_all(&path).map_err(storage::io(&path))?;
                tracing::warn!(folder = %path.display(), "removed a capture the journal does not record (cut off by a crash); it is taken again");
                removed.push(relative);
            }
            if removed.len() > before {
                storage::sync_dir(dir)?;
            }
        }
        Ok(removed)
    }
}

fn read_manifest(path: &Path) -> Result<Manifest, FolderError> {
    let file = path.join(MANIFEST_FILE);
    let error = |message: String| FolderError::Manifest {
        path: file.display().to_string(),
        message,
    };
    let bytes = std::fs::read(&file).map_err(|e| error(e.to_string()))?;
    serde_json::from_slice(&bytes).map_err(|e| error(e.to_string()))
}

/// The views a session folder's journal records as captured, read without changing the
/// folder (a torn last line is passed over).
pub fn captured_views(path: &Path) -> Result<Vec<CapturedView>, FolderError> {
    let text = std::fs::read(path.join(super::journal::FILE_NAME))
        .map_err(storage::io(&path.join(super::journal::FILE_NAME)))?;
    let entries = super::journal::parse_entries(path, &text)?;
    Ok(Done::replay(path, entries)?.captured)
}
