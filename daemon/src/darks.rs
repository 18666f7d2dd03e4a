//! A camera's dark library on disk: master darks as EXR files beside `index.json`, which holds
//! the settings each was taken at and its SHA-256. Masters are found for a light frame's
//! settings, loaded only when their checksum matches, and replaced when stale. A damaged index or
//! file is logged and passed over, never an error: the darks are simply taken again.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Duration;

use lumitexel_core::hdr::dark::{DarkMatchKind, DarkStatistic as CoreStatistic, MasterDark};
use lumitexel_core::hdr::dark_file::DarkLayers;
use lumitexel_core::hdr::dark_library::{DarkChoice, DarkKey, DarkTolerance};
use lumitexel_drivers::{DeviceInfo, Frame};
use lumitexel_protocol::{DarkMaster, DarkStatistic, PixelFormat};
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;

use crate::storage::{self, StorageError, io, sha256_hex, valid_name};

/// Name of the index in a library folder.
pub const INDEX_FILE: &str = "index.json";
const INDEX_VERSION: u32 = 1;

/// When a stored master still stands for a light frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DarkPolicy {
    /// Exposure tolerance of an exact match and temperature tolerance of any match.
    pub tolerance: DarkTolerance,
    /// Masters older than this are not used and are dropped at the next write.
    pub max_age: Duration,
}

/// Darks within 1 % of a frame's exposure and 3 °C of its temperature, at most a week old.
pub const DEFAULT_POLICY: DarkPolicy = DarkPolicy {
    tolerance: crate::capture::hdr::DARK_TOLERANCE,
    max_age: Duration::from_secs(7 * 24 * 3600),
};

/// The settings of a light frame a master must share, besides exposure and temperature.
#[derive(Debug, Clone, PartialEq)]
pub struct DarkSettings {
    pub camera_model: String,
    pub camera_driver: String,
    pub width: u32,
    pub height: u32,
    pub format: PixelFormat,
    pub bit_depth: u32,
    pub iso: u32,
    pub black_level: f64,
    pub white_level: f64,
}

impl DarkSettings {
    pub fn of(camera: &DeviceInfo, frame: &Frame) -> Self {
        let s = &frame.settings;
        Self {
            camera_model: camera.model.clone(),
            camera_driver: camera.driver.clone(),
            width: frame.width,
            height: frame.height,
            format: s.format,
            bit_depth: s.bit_depth,
            iso: s.iso,
            black_level: s.black_level,
            white_level: s.white_level,
        }
    }
}

/// `index.json`: the masters, and the SHA-256 of their JSON text as written, so that an edited
/// or truncated index is recognised.
#[derive(Serialize, Deserialize)]
struct IndexFile<'a> {
    version: u32,
    masters_sha256: String,
    #[serde(borrow)]
    masters: &'a RawValue,
}

/// One camera's library: its folder and the masters its index lists.
#[derive(Debug)]
pub struct DarkStore {
    folder: PathBuf,
    policy: DarkPolicy,
    masters: Vec<DarkMaster>,
    notes: Vec<String>,
}

impl DarkStore {
    /// Open (and create) the library in `folder`; no index is an empty library, and an
    /// unreadable one is logged, noted and treated as empty (the next write replaces it).
    pub fn open(folder: &Path, policy: DarkPolicy) -> Result<Self, StorageError> {
        fs::create_dir_all(folder).map_err(io(folder))?;
        let mut store = Self {
            folder: folder.to_path_buf(),
            policy,
            masters: Vec::new(),
            notes: Vec::new(),
        };
        let path = folder.join(INDEX_FILE);
        match fs::read(&path) {
            Ok(bytes) => match parse_index(&bytes) {
                Ok(masters) => {
                    for master in masters {
                        match check_entry(&master) {
                            Ok(()) => store.masters.push(master),
                            Err(why) => store.warn(format!(
                                "{}: master `{}` ignored: {why}",
                                path.display(),
                                master.id
                            )),
                        }
                    }
                }
                Err(why) => store.warn(format!(
                    "{}: index ignored, its darks will be taken again: {why}",
                    path.display()
                )),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => store.warn(format!("{}: index unreadable: {e}", path.display())),
        }
        Ok(store)
    }

    pub fn policy(&self) -> DarkPolicy {
        self.policy
    }

    pub fn folder(&self) -> &Path {
        &self.folder
    }

    pub fn masters(&self) -> &[DarkMaster] {
        &self.masters
    }

    /// What was passed over or went wrong since the last call.
    pub fn take_notes(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notes)
    }

    /// The stored master for a light frame of `settings` at `exposure_s` and `temperature_c`,
    /// made from at least `frames` frames and younger than the policy's limit: one taken at
    /// the exposure, else a longer one scaled down (scaling up would magnify its noise).
    pub fn find(
        &mut self,
        settings: &DarkSettings,
        exposure_s: f64,
        temperature_c: Option<f64>,
        frames: usize,
        now_unix_s: u64,
    ) -> Option<(DarkMaster, DarkChoice)> {
        let mut usable = Vec::new();
        let mut passed = Vec::new();
        for master in &self.masters {
            match self.unusable(master, settings, frames, now_unix_s) {
                None => usable.push(master),
                Some(why) if master.iso == settings.iso => {
                    passed.push(format!("master `{}` not used: {why}", master.id));
                }
                Some(_) => {}
            }
        }
        for note in passed {
            if !self.notes.contains(&note) {
                tracing::info!(folder = %self.folder.display(), "{note}");
                self.notes.push(note);
            }
        }
        let keys = usable.iter().map(|m| DarkKey {
            exposure_s: m.exposure_s,
            iso: m.iso,
            temperature_c: m.temperature_c,
        });
        let choice = match self.policy.tolerance.select(
            keys,
            exposure_s,
            settings.iso,
            temperature_c,
        ) {
            Ok(choice) => choice,
            Err(_) => {
                if let (Some(t), false) = (temperature_c, usable.is_empty()) {
                    let note = format!(
                        "no master at iso {} within {} °C of the frames' {t} °C (masters at {})",
                        settings.iso,
                        self.policy.tolerance.temperature_c,
                        describe_temperatures(&usable)
                    );
                    if !self.notes.contains(&note) {
                        tracing::info!(folder = %self.folder.display(), "{note}");
                        self.notes.push(note);
                    }
                }
                return None;
            }
        };
        let reusable = choice.kind == DarkMatchKind::Exact || choice.scale < 1.0;
        reusable.then(|| (usable[choice.index].clone(), choice))
    }

    /// Why `master` cannot serve frames of `settings` needing `frames` frames, if it cannot.
    fn unusable(
        &self,
        master: &DarkMaster,
        settings: &DarkSettings,
        frames: usize,
        now_unix_s: u64,
    ) -> Option<String> {
        let s = settings;
        let m = master;
        if (&m.camera_model, &m.camera_driver) != (&s.camera_model, &s.camera_driver) {
            return Some(format!(
                "taken with {} ({}), the camera is {} ({})",
                m.camera_model, m.camera_driver, s.camera_model, s.camera_driver
            ));
        }
        if (m.width, m.height) != (s.width, s.height) {
            return Some(format!(
                "{}×{}, the frames are {}×{}",
                m.width, m.height, s.width, s.height
            ));
        }
        if (m.format, m.bit_depth) != (s.format, s.bit_depth) {
            return Some(format!(
                "{:?} {}-bit, the frames are {:?} {}-bit",
                m.format, m.bit_depth, s.format, s.bit_depth
            ));
        }
        if m.iso != s.iso {
            return Some(format!("iso {}, the frames are iso {}", m.iso, s.iso));
        }
        if (m.black_level, m.white_level) != (s.black_level, s.white_level) {
            return Some(format!(
                "levels {}–{}, the frames' are {}–{}",
                m.black_level, m.white_level, s.black_level, s.white_level
            ));
        }
        let age = now_unix_s.saturating_sub(m.created_unix_s);
        if age > self.policy.max_age.as_secs() {
            return Some(format!(
                "{age} s old, older than {} s",
                self.policy.max_age.as_secs()
            ));
        }
        if m.frame_count < frames {
            return Some(format!(
                "made from {} frames, {frames} asked",
                m.frame_count
            ));
        }
        None
    }

    /// The master's images, after its file's size and SHA-256 match the index; a missing or
    /// damaged file is logged, noted and dropped from the library.
    pub fn load(&mut self, master: &DarkMaster) -> Option<MasterDark> {
        let path = self.folder.join(&master.file);
        let layers = fs::read(&path)
            .map_err(|e| e.to_string())
            .and_then(|bytes| {
                let sha256 = sha256_hex(&bytes);
                if bytes.len() as u64 != master.bytes || sha256 != master.sha256 {
                    return Err(format!(
                        "{} bytes with SHA-256 {sha256}, the index says {} bytes with {}",
                        bytes.len(),
                        master.bytes,
                        master.sha256
                    ));
                }
                DarkLayers::from_exr_bytes(&bytes, &path).map_err(|e| e.to_string())
            })
            .and_then(|l| {
                if (l.width, l.height) == (master.width, master.height) {
                    Ok(l)
                } else {
                    Err(format!(
                        "{}×{}, the index says {}×{}",
                        l.width, l.height, master.width, master.height
                    ))
                }
            });
        match layers {
            Ok(layers) => Some(MasterDark {
                width: layers.width,
                height: layers.height,
                exposure_s: master.exposure_s,
                iso: master.iso,
                temperature_c: master.temperature_c,
                frame_count: master.frame_count,
                signal: layers.signal,
                variance: layers.variance,
                noise_sigma: master.noise_sigma,
            }),
            Err(why) => {
                self.warn(format!(
                    "{}: master `{}` ignored, its darks will be taken again: {why}",
                    path.display(),
                    master.id
                ));
                self.masters.retain(|m| m.id != master.id);
                None
            }
        }
    }

    /// Store `master`, made now from frames of `settings`, and admit it at once (tests, tools).
    pub fn add(
        &mut self,
        master: &MasterDark,
        settings: &DarkSettings,
        now_unix_s: u64,
    ) -> Result<DarkMaster, StorageError> {
        let entry = self.stage(master, settings, now_unix_s)?;
        self.admit(vec![entry.clone()], now_unix_s)?;
        Ok(entry)
    }

    /// Write `master`'s EXR into the folder without listing it: nothing finds or reuses it
    /// until `admit` puts it in the index (after its capture is complete).
    pub fn stage(
        &mut self,
        master: &MasterDark,
        settings: &DarkSettings,
        now_unix_s: u64,
    ) -> Result<DarkMaster, StorageError> {
        let id = self.new_id(master, now_unix_s);
        let file = format!("{id}.exr");
        let (bytes, sha256) = storage::write_durably_with(&self.folder, &file, |path| {
            master.write_exr(path).map_err(|e| e.to_string())
        })?;
        Ok(DarkMaster {
            id,
            file,
            bytes,
            sha256,
            camera_model: settings.camera_model.clone(),
            camera_driver: settings.camera_driver.clone(),
            width: master.width,
            height: master.height,
            format: settings.format,
            bit_depth: settings.bit_depth,
            exposure_s: master.exposure_s,
            iso: master.iso,
            temperature_c: master.temperature_c,
            black_level: settings.black_level,
            white_level: settings.white_level,
            frame_count: master.frame_count,
            statistic: match CoreStatistic::for_frames(master.frame_count) {
                CoreStatistic::Median => DarkStatistic::Median,
                CoreStatistic::ClippedMean => DarkStatistic::ClippedMean,
            },
            noise_sigma: master.noise_sigma,
            created_unix_s: now_unix_s,
        })
    }

    /// List the staged `entries` in the index, without the masters they replace (same exposure
    /// and ISO) and those that can serve no frame any more (another camera or size, too old);
    /// then those masters' files go.
    pub fn admit(&mut self, entries: Vec<DarkMaster>, now_unix_s: u64) -> Result<(), StorageError> {
        let exact = self.policy.tolerance.exposure_rel;
        let max_age = self.policy.max_age.as_secs();
        let mut gone = Vec::new();
        for entry in &entries {
            let (out, kept): (Vec<DarkMaster>, Vec<DarkMaster>) = std::mem::take(&mut self.masters)
                .into_iter()
                .partition(|m| {
                    let replaced = m.iso == entry.iso
                        && (m.exposure_s / entry.exposure_s - 1.0).abs() <= exact;
                    let dead = (&m.camera_model, &m.camera_driver, m.width, m.height)
                        != (
                            &entry.camera_model,
                            &entry.camera_driver,
                            entry.width,
                            entry.height,
                        )
                        || now_unix_s.saturating_sub(m.created_unix_s) > max_age;
                    replaced || dead
                });
            self.masters = kept;
            gone.extend(out.into_iter().map(|m| (m, entry.id.clone())));
        }
        self.masters.extend(entries);
        self.write_index()?;
        for (old, new) in gone {
            tracing::info!(folder = %self.folder.display(), master = %old.id, replaced_by = %new, "master dark dropped");
            if let Err(e) = fs::remove_file(self.folder.join(&old.file)) {
                tracing::warn!(folder = %self.folder.display(), "cannot remove {}: {e}", old.file);
            }
        }
        Ok(())
    }

    /// `<exposure>s-iso<iso>-<UTC time>`, with a suffix where that is taken.
    fn new_id(&self, master: &MasterDark, now_unix_s: u64) -> String {
        let time = std::time::UNIX_EPOCH + Duration::from_secs(now_unix_s);
        let base = format!(
            "{}s-iso{}-{}",
            master.exposure_s,
            master.iso,
            storage::timestamp_id(time)
        );
        let taken = |id: &str| {
            self.masters.iter().any(|m| m.id == id)
                || self.folder.join(format!("{id}.exr")).exists()
        };
        (1..)
            .map(|n| {
                if n == 1 {
                    base.clone()
                } else {
                    format!("{base}-{n}")
                }
            })
            .find(|id| !taken(id))
            .unwrap_or(base)
    }

    fn write_index(&self) -> Result<(), StorageError> {
        let path = self.folder.join(INDEX_FILE);
        let encode = |e: serde_json::Error| StorageError::Encode {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        let masters = serde_json::to_string_pretty(&self.masters).map_err(encode)?;
        let raw = RawValue::from_string(masters).map_err(encode)?;
        let index = IndexFile {
            version: INDEX_VERSION,
            masters_sha256: sha256_hex(raw.get().as_bytes()),
            masters: &raw,
        };
        let json = serde_json::to_vec_pretty(&index).map_err(encode)?;
        storage::write_durably(&self.folder, INDEX_FILE, &json).map(|_| ())
    }

    fn warn(&mut self, note: String) {
        tracing::warn!("{note}");
        self.notes.push(note);
    }
}

/// "24.9 °C, 31 °C" for the masters' temperatures ("unknown" where one reports none).
fn describe_temperatures(masters: &[&DarkMaster]) -> String {
    let mut seen: Vec<String> = Vec::new();
    for m in masters {
        let t = m
            .temperature_c
            .map_or_else(|| "unknown".to_string(), |t| format!("{t} °C"));
        if !seen.contains(&t) {
            seen.push(t);
        }
    }
    seen.join(", ")
}

/// The masters of an index file, or why it cannot be trusted.
fn parse_index(bytes: &[u8]) -> Result<Vec<DarkMaster>, String> {
    let index: IndexFile<'_> = serde_json::from_slice(bytes).map_err(|e| e.to_string())?;
    if index.version != INDEX_VERSION {
        return Err(format!(
            "version {}, this daemon reads version {INDEX_VERSION}",
            index.version
        ));
    }
    let sha256 = sha256_hex(index.masters.get().as_bytes());
    if sha256 != index.masters_sha256 {
        return Err(format!(
            "its masters hash to {sha256}, it says {}: the file was changed",
            index.masters_sha256
        ));
    }
    serde_json::from_str(index.masters.get()).map_err(|e| e.to_string())
}

/// Whether an index entry is one this daemon could have written.
fn check_entry(master: &DarkMaster) -> Result<(), String> {
    if !valid_name(&master.id) || master.file != format!("{}.exr", master.id) {
        return Err(format!("file `{}` is not `<id>.exr`", master.file));
    }
    if !(master.exposure_s.is_finite() && master.exposure_s > 0.0) || master.iso == 0 {
        return Err(format!(
            "exposure {} s, iso {}",
            master.exposure_s, master.iso
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOW: u64 = 1_700_000_000;

    fn settings() -> DarkSettings {
        DarkSettings {
            camera_model: "model".into(),
            camera_driver: "sim".into(),
            width: 4,
            height: 2,
            format: PixelFormat::RawLinear,
            bit_depth: 14,
            iso: 100,
            black_level: 256.0,
            white_level: 16383.0,
        }
    }

    fn master(exposure_s: f64, temperature_c: f64, level: f32) -> MasterDark {
        MasterDark {
            width: 4,
            height: 2,
            exposure_s,
            iso: 100,
            temperature_c: Some(temperature_c),
            frame_count: 4,
            signal: (0..24).map(|i| level + i as f32 * 0.25).collect(),
            variance: vec![0.5; 24],
            noise_sigma: [1.0, 1.1, 1.2],
        }
    }

    fn store(dir: &Path) -> DarkStore {
        DarkStore::open(dir, DEFAULT_POLICY).unwrap()
    }

    /// The id and kind of the master found for a frame at `exposure_s`, 25 °C, 4 frames.
    fn found(
        store: &mut DarkStore,
        settings: &DarkSettings,
        exposure_s: f64,
        now: u64,
    ) -> Option<(String, DarkMatchKind, f64)> {
        store
            .find(settings, exposure_s, Some(25.0), 4, now)
            .map(|(m, c)| (m.id, c.kind, c.scale))
    }

    #[test]
    fn a_stored_master_is_found_again_and_loads_as_it_was() {
        let dir = tempfile::tempdir().unwrap();
        let mut library = store(dir.path());
        let one = library
            .add(&master(1.0, 25.0, 10.0), &settings(), NOW)
            .unwrap();
        let four = library
            .add(&master(4.0, 25.5, 40.0), &settings(), NOW)
            .unwrap();
        assert_eq!(one.id, "1s-iso100-20231114-221320-000");
        assert_eq!(one.statistic, DarkStatistic::Median);
        let mut reopened = store(dir.path());
        assert_eq!(reopened.masters(), [one.clone(), four.clone()]);
        assert!(reopened.take_notes().is_empty());
        let s = settings();
        assert_eq!(
            found(&mut reopened, &s, 1.005, NOW),
            Some((one.id.clone(), DarkMatchKind::Exact, 1.0))
        );
        // Shorter than a master: the longer one scaled down; longer than every master: none.
        assert_eq!(
            found(&mut reopened, &s, 2.0, NOW),
            Some((four.id.clone(), DarkMatchKind::Scaled, 0.5))
        );
        assert_eq!(found(&mut reopened, &s, 8.0, NOW), None);
        assert_eq!(reopened.load(&four), Some(master(4.0, 25.5, 40.0)));
    }

    #[test]
    fn masters_of_other_settings_or_too_old_are_not_used_and_are_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let mut library = store(dir.path());
        let first = library
            .add(&master(1.0, 25.0, 10.0), &settings(), NOW)
            .unwrap();
        let later = NOW + 60;
        for (change, why) in [
            (
                DarkSettings {
                    camera_model: "other".into(),
                    ..settings()
                },
                "taken with model (sim)",
            ),
            (
                DarkSettings {
                    width: 8,
                    ..settings()
                },
                "4×2, the frames are 8×2",
            ),
            (
                DarkSettings {
                    black_level: 512.0,
                    ..settings()
                },
                "levels 256–16383",
            ),
        ] {
            assert_eq!(found(&mut library, &change, 1.0, later), None, "{why}");
            let notes = library.take_notes();
            assert!(notes.iter().any(|n| n.contains(why)), "{why}: {notes:?}");
        }
        let iso = DarkSettings {
            iso: 200,
            ..settings()
        };
        assert_eq!(found(&mut library, &iso, 1.0, later), None);
        let hot = library.find(&settings(), 1.0, Some(28.5), 4, later);
        assert!(hot.is_none(), "3.5 °C warmer than the master");
        assert!(
            library.take_notes().iter().any(|n| n
                == "no master at iso 100 within 3 °C of the frames' 28.5 °C (masters at 25 °C)"),
        );
        assert!(
            library
                .find(&settings(), 1.0, Some(27.5), 4, later)
                .is_some()
        );
        assert!(
            library
                .find(&settings(), 1.0, Some(25.0), 9, later)
                .is_none(),
            "fewer frames than asked"
        );
        let old = NOW + DEFAULT_POLICY.max_age.as_secs() + 1;
        assert_eq!(found(&mut library, &settings(), 1.0, old), None);
        assert!(library.take_notes().iter().any(|n| n.contains("old")));
        // A new master at the same exposure and ISO replaces the old one and its file.
        let second = library
            .add(&master(1.0, 30.0, 12.0), &settings(), later)
            .unwrap();
        assert_eq!(store(dir.path()).masters(), [second]);
        assert!(!dir.path().join(&first.file).exists());
    }

    #[test]
    fn a_damaged_index_or_file_is_noted_and_passed_over() {
        let dir = tempfile::tempdir().unwrap();
        let mut library = store(dir.path());
        let entry = library
            .add(&master(1.0, 25.0, 10.0), &settings(), NOW)
            .unwrap();
        let index = dir.path().join(INDEX_FILE);
        let text = fs::read_to_string(&index).unwrap();
        // An edited setting no longer matches the index's checksum.
        fs::write(&index, text.replace("\"iso\": 100", "\"iso\": 200")).unwrap();
        let mut edited = store(dir.path());
        assert!(edited.masters().is_empty());
        let notes = edited.take_notes();
        assert!(
            notes[0].contains("index ignored") && notes[0].contains("the file was changed"),
            "{notes:?}"
        );
        fs::write(&index, "{ not json").unwrap();
        assert!(store(dir.path()).masters().is_empty());
        // A damaged master file fails its checksum and leaves the library.
        fs::write(&index, &text).unwrap();
        let mut library = store(dir.path());
        let file = dir.path().join(&entry.file);
        let mut bytes = fs::read(&file).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0xff;
        fs::write(&file, bytes).unwrap();
        assert_eq!(library.load(&entry), None);
        assert!(library.masters().is_empty());
        assert!(library.take_notes()[0].contains("SHA-256"));
    }
}
