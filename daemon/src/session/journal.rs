//! A session's `journal.jsonl`: one JSON object per line, appended and fsync'd before the step
//! it records is acknowledged, so a restarted daemon knows exactly what was done. A last line
//! without its newline or that does not parse is a torn write (power lost mid-line): it is cut
//! off and the step it recorded is done again. Any other line that does not parse is damage
//! the session refuses to guess past.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{Read as _, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use super::options::SessionOptions;

/// The journal's file name in a session folder.
pub const FILE_NAME: &str = "journal.jsonl";

/// One step of a session, as journalled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "step", rename_all = "snake_case")]
pub enum Entry {
    /// The session exists with these options.
    Created {
        options: SessionOptions,
        rig: String,
    },
    /// Axes homed and the session's dark library started.
    Calibrated { homed: Vec<String> },
    /// A view is planned (journalled before its axes move).
    Planned(PlannedView),
    /// A view is captured, its records written (journalled before it is measured).
    Captured(Box<CapturedView>),
    /// No more views, and why.
    Stopped { views: u32, reason: String },
    /// The model and report.json are written.
    Reconstructed,
    /// Aborted by the operator; not resumed.
    Aborted,
}

/// View `view` as planned: where camera and lamp go (object frame, degrees: azimuth,
/// elevation) and the axis positions (API units: radians, metres) that put them there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedView {
    pub view: u32,
    pub camera_deg: (f64, f64),
    pub lamp_deg: (f64, f64),
    pub positions: BTreeMap<String, f64>,
    /// The planner's predicted gain of this view (uncertainty planner; 0 for the others).
    pub predicted_gain: f64,
}

/// View `view` as captured: its folder and its silhouette's (relative to the session folder),
/// where the light stood (object frame, m) and its radiant intensity (W/sr).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CapturedView {
    pub view: u32,
    pub folder: String,
    pub light_position_m: [f64; 3],
    pub light_intensity_w_sr: [f64; 3],
    /// The silhouette capture (lamp beside the camera) the pose was registered from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub silhouette: Option<String>,
    /// Whether registration found the camera's pose; unregistered views are not used.
    pub registered: bool,
    /// Where the light position came from images (manual sessions with a ring flash and a
    /// mirror-sphere bar), how well it was found; absent: from the axes' positions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub light_fix: Option<super::light_fix::LightFix>,
    /// The bar of mirror spheres as this view's flash image placed it (manual sessions with a
    /// ring flash): its first and last sphere centres in the rig's frame (the object's at
    /// turntable 0), m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bar_m: Option<[[f64; 3]; 2]>,
    /// σ of `light_position_m` along the object's x, y, z, m: the light fit's, else where a
    /// person was asked to put the lamp, else the axes' repeatability.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub light_sigma_m: Option<[f64; 3]>,
    /// Simulated rigs only: where camera and lamp truly were, for report.json's `truth`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<ViewTruth>,
}

/// Where the simulator had camera and lamp during a view: the object-to-camera pose (OpenCV's
/// convention, m) and the lamp in object coordinates (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ViewTruth {
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    pub t: [f64; 3],
    pub light_position_m: [f64; 3],
}

impl CapturedView {
    /// The light as a view takes it.
    pub fn light(&self) -> (nalgebra::Point3<f64>, [f64; 3]) {
        (self.light_position_m.into(), self.light_intensity_w_sr)
    }
}

/// A journal line: the entry, its sequence number and when it was written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Line {
    pub seq: u64,
    pub unix_s: f64,
    #[serde(flatten)]
    pub entry: Entry,
}

/// Why the journal cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("{path}: {error}")]
    Io {
        path: String,
        #[source]
        error: std::io::Error,
    },
    #[error("{path}: line {line} is damaged ({message}); the session cannot tell what was done")]
    Damaged {
        path: String,
        line: usize,
        message: String,
    },
}

/// An open journal, appending.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
    next_seq: u64,
}

/// What reading a journal found.
#[derive(Debug)]
pub struct Replayed {
    pub entries: Vec<Entry>,
    /// Bytes of a torn last line that were cut off.
    pub torn_bytes: usize,
}

impl Journal {
    /// Open (creating) the journal in `folder`: read every entry, cut a torn last line off.
    pub fn open(folder: &Path) -> Result<(Self, Replayed), JournalError> {
        let path = folder.join(FILE_NAME);
        let io = |error| JournalError::Io {
            path: path.display().to_string(),
            error,
        };
        let mut file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .append(true)
            .open(&path)
            .map_err(io)?;
        let mut text = Vec::new();
        file.read_to_end(&mut text).map_err(io)?;
        let (lines, good_len) = parse(&path, &text)?;
        let torn_bytes = text.len() - good_len;
        if torn_bytes > 0 {
            tracing::warn!(
                journal = %path.display(),
                bytes = torn_bytes,
                "the journal's last line was torn (power lost while it was written); cut off, its step is done again"
            );
            file.set_len(good_len as u64).map_err(io)?;
            file.sync_all().map_err(io)?;
        }
        let next_seq = lines.last().map_or(0, |l| l.seq + 1);
        let read = Replayed {
            entries: lines.into_iter().map(|l| l.entry).collect(),
            torn_bytes,
        };
        Ok((
            Self {
                path,
                file,
                next_seq,
            },
            read,
        ))
    }

    /// Append `entry` and fsync it: once this returns, the step is on disk.
    pub fn append(&mut self, entry: Entry) -> Result<(), JournalError> {
        let line = Line {
            seq: self.next_seq,
            unix_s: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .unwrap_or_default()
                .as_secs_f64(),
            entry,
        };
        let mut bytes = serde_json::to_vec(&line).expect("journal entries serialise");
        bytes.push(b'\n');
        let io = |error| JournalError::Io {
            path: self.path.display().to_string(),
            error,
        };
        self.file.write_all(&bytes).map_err(io)?;
        self.file.sync_all().map_err(io)?;
        self.next_seq += 1;
        Ok(())
    }
}

/// The entries of a journal's `text` (from the journal of `folder`), a torn last line left out.
pub fn parse_entries(folder: &Path, text: &[u8]) -> Result<Vec<Entry>, JournalError> {
    let (lines, _) = parse(&folder.join(FILE_NAME), text)?;
    Ok(lines.into_iter().map(|l| l.entry).collect())
}

/// The complete lines of `text` and the length they take; a torn last line is left out.
fn parse(path: &Path, text: &[u8]) -> Result<(Vec<Line>, usize), JournalError> {
    let mut lines = Vec::new();
    let mut offset = 0;
    let pieces: Vec<&[u8]> = text.split_inclusive(|b| *b == b'\n').collect();
    for (index, piece) in pieces.iter().enumerate() {
        let last = index + 1 == pieces.len();
        // Only the last piece can lack its newline: a write cut off.
        if !piece.ends_with(b"\n") {
            break;
        }
        match serde_json::from_slice::<Line>(piece) {
            Ok(line) => lines.push(line),
            Err(_) if last => break,
            Err(e) => {
                return Err(JournalError::Damaged {
                    path: path.display().to_string(),
                    line: index + 1,
                    message: e.to_string(),
                });
            }
        }
        offset += piece.len();
    }
    Ok((lines, offset))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options() -> SessionOptions {
        SessionOptions::default()
    }

    #[test]
    fn entries_survive_reopening_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let (mut journal, read) = Journal::open(dir.path()).unwrap();
        assert!(read.entries.is_empty());
        journal
            .append(Entry::Created {
                options: options(),
                rig: "r".into(),
            })
            .unwrap();
        journal
            .append(Entry::Stopped {
                views: 0,
                reason: "budget_spent".into(),
            })
            .unwrap();
        drop(journal);
        let (mut journal, read) = Journal::open(dir.path()).unwrap();
        assert_eq!(read.entries.len(), 2);
        assert_eq!(read.torn_bytes, 0);
        journal.append(Entry::Reconstructed).unwrap();
        let text = std::fs::read_to_string(dir.path().join(FILE_NAME)).unwrap();
        let seqs: Vec<u64> = text
            .lines()
            .map(|l| serde_json::from_str::<Line>(l).unwrap().seq)
            .collect();
        assert_eq!(seqs, [0, 1, 2]);
    }

    #[test]
    fn a_torn_last_line_is_cut_off_and_the_rest_kept() {
        let dir = tempfile::tempdir().unwrap();
        let (mut journal, _) = Journal::open(dir.path()).unwrap();
        journal.append(Entry::Calibrated { homed: vec![] }).unwrap();
        drop(journal);
        let path = dir.path().join(FILE_NAME);
        let good = std::fs::metadata(&path).unwrap().len();
        // Power lost half-way through the next line.
        let mut file = OpenOptions::new().append(true).open(&path).unwrap();
        file.write_all(br#"{"seq":1,"unix_s":1.0,"step":"stop"#)
            .unwrap();
        drop(file);
        let (mut journal, read) = Journal::open(dir.path()).unwrap();
        assert_eq!(read.entries, [Entry::Calibrated { homed: vec![] }]);
        assert!(read.torn_bytes > 0);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), good);
        journal.append(Entry::Reconstructed).unwrap();
        let (_, read) = Journal::open(dir.path()).unwrap();
        assert_eq!(read.entries.len(), 2);
    }

    #[test]
    fn a_complete_last_line_that_does_not_parse_is_torn_but_a_damaged_middle_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let good = r#"{"seq":0,"unix_s":1.0,"step":"reconstructed"}"#;
        std::fs::write(&path, format!("{good}\n{{\"seq\":1,\"st\n")).unwrap();
        let (_, read) = Journal::open(dir.path()).unwrap();
        assert_eq!(read.entries, [Entry::Reconstructed]);
        std::fs::write(&path, format!("{good}\ngarbage\n{good}\n")).unwrap();
        let error = Journal::open(dir.path()).unwrap_err();
        assert!(
            matches!(error, JournalError::Damaged { line: 2, .. }),
            "{error}"
        );
    }
}
