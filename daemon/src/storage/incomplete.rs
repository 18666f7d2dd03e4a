//! Capture folders that are not (yet) complete captures: the `incomplete.json` marker written
//! when a folder is made, the register of folders this daemon is writing now, and the listing
//! and removal of everything else that lacks a record (a kill, a crash, a copied folder).

use std::collections::HashSet;
use std::fs;
use std::path::Path;
use std::sync::{Arc, Mutex};

use lumitexel_protocol::{
    CaptureRecord, IncompleteCapture, IncompleteFile, IncompleteMarker, IncompleteState,
};

use super::{RECORD_FILE, StorageError, io, sync_dir, valid_name, write_durably};
use crate::actor::lock;

/// Name of the marker inside a capture folder that has no complete record.
pub const INCOMPLETE_FILE: &str = "incomplete.json";

/// Ids of the capture folders this daemon is writing now.
#[derive(Debug, Default)]
pub(super) struct Active(Mutex<HashSet<String>>);

/// Holds one folder in the register while any clone of its `CaptureDir` lives.
#[derive(Debug)]
pub(super) struct ActiveToken {
    active: Arc<Active>,
    id: String,
}

impl Active {
    /// Make the folder `path` and register it as `id`, both under the register's lock.
    pub(super) fn create(self: &Arc<Self>, path: &Path, id: &str) -> std::io::Result<ActiveToken> {
        let mut active = lock(&self.0);
        fs::create_dir(path)?;
        active.insert(id.to_string());
        Ok(ActiveToken {
            active: self.clone(),
            id: id.to_string(),
        })
    }

    pub(super) fn contains(&self, id: &str) -> bool {
        lock(&self.0).contains(id)
    }
}

impl Drop for ActiveToken {
    fn drop(&mut self) {
        lock(&self.active.0).remove(&self.id);
    }
}

/// Write (or replace) the marker of the folder `dir`.
pub(super) fn write_marker(dir: &Path, marker: &IncompleteMarker) -> Result<(), StorageError> {
    let json = serde_json::to_vec_pretty(marker).map_err(|e| StorageError::Encode {
        path: dir.join(INCOMPLETE_FILE).display().to_string(),
        message: e.to_string(),
    })?;
    write_durably(dir, INCOMPLETE_FILE, &json).map(|_| ())
}

/// Remove the marker once the record stands beside it.
pub(super) fn remove_marker(dir: &Path) -> Result<(), StorageError> {
    let path = dir.join(INCOMPLETE_FILE);
    match fs::remove_file(&path) {
        Ok(()) => sync_dir(dir),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io(&path)(e)),
    }
}

/// Why the folder `id` is not a complete capture, or None when it is one: its record is
/// there, reads, and names this folder.
pub(super) fn why_incomplete(captures: &Path, id: &str) -> Option<String> {
    let path = captures.join(id).join(RECORD_FILE);
    let bytes = match fs::read(&path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Some("no record (capture.json)".into());
        }
        Err(e) => return Some(format!("record unreadable: {e}")),
    };
    match serde_json::from_slice::<CaptureRecord>(&bytes) {
        Err(e) => Some(format!("record unreadable: {e}")),
        Ok(record) if record.id != id => Some(format!(
            "its record is that of capture `{}` (a copied folder?)",
            record.id
        )),
        Ok(_) => None,
    }
}

/// Every folder under `captures` that is not a complete capture, oldest first.
pub(super) fn list(
    captures: &Path,
    active: &Active,
) -> Result<Vec<IncompleteCapture>, StorageError> {
    let mut ids: Vec<String> = fs::read_dir(captures)
        .map_err(io(captures))?
        .filter_map(|entry| {
            let entry = entry.ok()?;
            entry.file_type().ok()?.is_dir().then_some(())?;
            entry.file_name().into_string().ok()
        })
        .filter(|id| valid_name(id))
        .collect();
    ids.sort();
    let mut found = Vec::new();
    for id in ids {
        let Some(why) = why_incomplete(captures, &id) else {
            continue;
        };
        found.push(describe(captures, &id, why, active.contains(&id))?);
    }
    Ok(found)
}

/// What is in the incomplete folder `id` and why it is incomplete.
pub(super) fn describe(
    captures: &Path,
    id: &str,
    why: String,
    running: bool,
) -> Result<IncompleteCapture, StorageError> {
    let dir = captures.join(id);
    let marker: Option<IncompleteMarker> = fs::read(dir.join(INCOMPLETE_FILE))
        .ok()
        .and_then(|bytes| serde_json::from_slice(&bytes).ok());
    let (state, reason) = match (&marker, running) {
        (_, true) => (IncompleteState::Running, None),
        (Some(m), false) if m.state == IncompleteState::Running => (
            IncompleteState::Interrupted,
            Some("the daemon stopped before the capture finished".to_string()),
        ),
        (Some(m), false) => (m.state, m.reason.clone()),
        (None, false) => (IncompleteState::Damaged, Some(why)),
    };
    let mut files: Vec<IncompleteFile> = fs::read_dir(&dir)
        .map_err(io(&dir))?
        .filter_map(|entry| {
            let entry = entry.ok()?;
            let name = entry.file_name().into_string().ok()?;
            let meta = entry.metadata().ok()?;
            meta.is_file().then(|| IncompleteFile {
                partial: name.starts_with(".part-"),
                bytes: meta.len(),
                name,
            })
        })
        .collect();
    files.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(IncompleteCapture {
        id: id.to_string(),
        state,
        camera: marker.as_ref().map(|m| m.camera.clone()),
        started_unix_s: marker.as_ref().map(|m| m.started_unix_s),
        reason,
        bytes: files.iter().map(|f| f.bytes).sum(),
        files,
    })
}

/// Delete the incomplete folder `id`; a complete capture or one being written is refused.
pub(super) fn remove(captures: &Path, active: &Active, id: &str) -> Result<(), StorageError> {
    if !valid_name(id) {
        return Err(StorageError::BadName {
            name: id.to_string(),
        });
    }
    let dir = captures.join(id);
    match fs::symlink_metadata(&dir) {
        Ok(meta) if meta.is_dir() => {}
        _ => return Err(StorageError::NoCapture { id: id.to_string() }),
    }
    let running = lock(&active.0);
    if running.contains(id) {
        return Err(StorageError::Running { id: id.to_string() });
    }
    if why_incomplete(captures, id).is_none() {
        return Err(StorageError::Complete { id: id.to_string() });
    }
    fs::remove_dir_all(&dir).map_err(io(&dir))?;
    drop(running);
    sync_dir(captures)?;
    tracing::info!(capture = %id, "incomplete capture folder removed");
    Ok(())
}
