//! Merging a stored capture folder again, without the rig: light and dark frames decoded from
//! their PNGs, with the exposure times, ISO and levels their records hold, and the dark library
//! masters the capture used (`lumitexel hdr`).

use std::path::{Path, PathBuf};

use lumitexel_core::hdr::{ExposureFrame, FrameValues};
use lumitexel_protocol::{
    CaptureRecord, DarkLibraryRecord, FrameRecord, FrameRole, MergeRecord, PixelFormat,
};

use super::hdr::{self, MergeError, Shot};
use crate::darks::{DEFAULT_POLICY, DarkStore, INDEX_FILE};
use crate::storage::RECORD_FILE;

/// Why a folder cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    #[error("cannot read {path}: {message}")]
    Read { path: String, message: String },
    #[error("{path}: {message}")]
    Record { path: String, message: String },
    #[error("{path}: frame {index} is {width}×{height} {kind}, its record says {expected}")]
    Frame {
        path: String,
        index: u32,
        width: u32,
        height: u32,
        kind: &'static str,
        expected: String,
    },
    #[error("{path}: no light frames to merge")]
    NoLights { path: String },
    #[error(transparent)]
    Merge(#[from] MergeError),
    #[error("cannot write {path}: {message}")]
    Write { path: String, message: String },
}

/// Decoded values of one frame.
enum Values {
    U16(Vec<u16>),
    U8(Vec<u8>),
}

/// A frame's PNG decoded: size and values.
struct Decoded {
    width: u32,
    height: u32,
    values: Values,
}

/// Merge the light frames of the capture in `dir` (with its darks) into `out`, by default
/// `DIR/merged.exr`; returns the path written and what the merge did.
pub fn merge_folder(
    dir: &Path,
    out: Option<&Path>,
) -> Result<(PathBuf, MergeRecord), OfflineError> {
    let record_path = dir.join(RECORD_FILE);
    let text = std::fs::read(&record_path).map_err(|e| OfflineError::Read {
        path: record_path.display().to_string(),
        message: e.to_string(),
    })?;
    let record: CaptureRecord =
        serde_json::from_slice(&text).map_err(|e| OfflineError::Record {
            path: record_path.display().to_string(),
            message: e.to_string(),
        })?;
    let decoded: Vec<(&FrameRecord, Decoded)> = record
        .frames
        .iter()
        .map(|f| Ok((f, decode(dir, f)?)))
        .collect::<Result<_, OfflineError>>()?;
    let shots = |role: FrameRole| -> Vec<Shot<'_>> {
        decoded
            .iter()
            .filter(|(f, _)| f.role == role)
            .map(|(f, d)| Shot {
                index: f.index,
                frame: ExposureFrame {
                    width: d.width,
                    height: d.height,
                    values: match &d.values {
                        Values::U16(v) => FrameValues::U16(v),
                        Values::U8(v) => FrameValues::U8(v),
                    },
                    exposure_s: f.settings.exposure_s,
                    iso: f.settings.iso,
                    black_level: f.settings.black_level,
                    white_level: f.settings.white_level,
                    temperature_c: f.settings.temperature_c,
                },
            })
            .collect()
    };
    let lights = shots(FrameRole::Light);
    if lights.is_empty() {
        return Err(OfflineError::NoLights {
            path: dir.display().to_string(),
        });
    }
    let (library, notes) = match &record.dark_library {
        Some(used) => library_masters(dir, used),
        None => (None, Vec::new()),
    };
    let masters = match library {
        Some(masters) => Some(masters),
        None => hdr::Masters::of_frames(&shots(FrameRole::Dark)).map_err(MergeError::from)?,
    };
    let mut merged = hdr::merge(&lights, masters.as_ref(), record.noise.as_ref())?;
    merged.record.notes.extend(notes);
    let out = out.map_or_else(|| dir.join("merged.exr"), Path::to_path_buf);
    merged
        .hdr
        .write_exr(&out)
        .map_err(|e| OfflineError::Write {
            path: out.display().to_string(),
            message: e.to_string(),
        })?;
    Ok((out, merged.record))
}

/// The dark library masters a capture used, from the library beside it (`<data>/<folder>`,
/// the capture being `<data>/captures/<id>`), each matching the checksum the record holds;
/// `None` and why when any is missing, and the capture's own dark frames serve instead.
fn library_masters(dir: &Path, used: &DarkLibraryRecord) -> (Option<hdr::Masters>, Vec<String>) {
    let folder = dir
        .parent()
        .and_then(Path::parent)
        .map(|data| data.join(&used.folder))
        .filter(|f| f.join(INDEX_FILE).is_file());
    let Some(folder) = folder else {
        return (
            None,
            vec![format!(
                "dark library `{}` not found beside the capture; its own dark frames subtracted",
                used.folder
            )],
        );
    };
    let mut store = match DarkStore::open(&folder, DEFAULT_POLICY) {
        Ok(store) => store,
        Err(e) => return (None, vec![e.to_string()]),
    };
    let mut masters = hdr::Masters::new();
    for wanted in &used.masters {
        let entry = store
            .masters()
            .iter()
            .find(|m| m.id == wanted.master.id && m.sha256 == wanted.master.sha256)
            .cloned();
        match entry.and_then(|e| store.load(&e)) {
            Some(master) => masters.insert(master, Some(wanted.master.id.clone())),
            None => {
                let mut notes = store.take_notes();
                notes.push(format!(
                    "master dark `{}` is no longer in `{}`; the capture's own dark frames subtracted",
                    wanted.master.id, used.folder
                ));
                return (None, notes);
            }
        }
    }
    (Some(masters), store.take_notes())
}

/// A frame's PNG as the values the camera delivered, checked against its record's format.
fn decode(dir: &Path, frame: &FrameRecord) -> Result<Decoded, OfflineError> {
    let path = dir.join(&frame.image.name);
    let image = image::open(&path).map_err(|e| OfflineError::Read {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    let (width, height) = (image.width(), image.height());
    let mismatch = |kind: &'static str| OfflineError::Frame {
        path: path.display().to_string(),
        index: frame.index,
        width,
        height,
        kind,
        expected: format!("{:?}", frame.settings.format),
    };
    let values = match (image, frame.settings.format) {
        (image::DynamicImage::ImageRgb16(i), PixelFormat::RawLinear) => Values::U16(i.into_raw()),
        (image::DynamicImage::ImageRgb8(i), PixelFormat::Rgb8) => Values::U8(i.into_raw()),
        (image::DynamicImage::ImageRgb16(_), _) => return Err(mismatch("16-bit")),
        (image::DynamicImage::ImageRgb8(_), _) => return Err(mismatch("8-bit")),
        _ => return Err(mismatch("not RGB")),
    };
    Ok(Decoded {
        width,
        height,
        values,
    })
}
