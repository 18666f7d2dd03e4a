//! A capture's darks and its camera's dark library: once the light frames are in, which of
//! their exposures a stored master covers (exact, or a longer one scaled down) and which still
//! need dark frames; then masters of the darks taken, added to the library. RAW frames only.

use std::path::Path;

use lumitexel_core::hdr::dark::DarkMatchKind as CoreMatchKind;
use lumitexel_drivers::{DeviceInfo, Frame};
use lumitexel_protocol::{
    DarkLibraryMode, DarkLibraryRecord, DarkMatchKind, DarkOrigin, LibraryDark, LibraryDarkUse,
};

use super::CaptureError;
use super::hdr::{self, Masters, MergeError};
use crate::darks::{DarkPolicy, DarkSettings, DarkStore};

/// What a light frame needs of the library.
#[derive(Debug, Clone)]
pub struct Light {
    pub index: u32,
    pub exposure_s: f64,
    pub temperature_c: Option<f64>,
    pub settings: DarkSettings,
}

impl Light {
    pub fn of(camera: &DeviceInfo, index: u32, frame: &Frame) -> Self {
        Self {
            index,
            exposure_s: frame.settings.exposure_s,
            temperature_c: frame.settings.temperature_c,
            settings: DarkSettings::of(camera, frame),
        }
    }
}

/// The library's answer for a capture's light frames.
pub struct LibraryPlan {
    store: DarkStore,
    mode: DarkLibraryMode,
    lights: Vec<Light>,
    /// Masters found, loaded and checked.
    reused: Vec<(
        lumitexel_protocol::DarkMaster,
        lumitexel_core::hdr::dark::MasterDark,
    )>,
    /// Exposures no stored master covers, in the order of the light frames: take darks there.
    pub missing: Vec<f64>,
}

/// Look every light frame up in the library in `folder` (`reuse`), or mark every exposure
/// missing (`refresh`).
pub fn plan(
    folder: &Path,
    policy: DarkPolicy,
    mode: DarkLibraryMode,
    frames_per_master: u32,
    lights: Vec<Light>,
    now_unix_s: u64,
) -> Result<LibraryPlan, CaptureError> {
    let mut store = DarkStore::open(folder, policy)?;
    let mut reused: Vec<(lumitexel_protocol::DarkMaster, _)> = Vec::new();
    let mut missing: Vec<f64> = Vec::new();
    for light in &lights {
        let found = match mode {
            DarkLibraryMode::Reuse => find(
                &mut store,
                light,
                frames_per_master as usize,
                now_unix_s,
                &mut reused,
            ),
            DarkLibraryMode::Refresh | DarkLibraryMode::Off => false,
        };
        if !found && !missing.iter().any(|&e| same_exposure(e, light.exposure_s)) {
            missing.push(light.exposure_s);
        }
    }
    Ok(LibraryPlan {
        store,
        mode,
        lights,
        reused,
        missing,
    })
}

/// Whether a stored master serves `light`, loading it into `reused` the first time.
fn find(
    store: &mut DarkStore,
    light: &Light,
    frames: usize,
    now_unix_s: u64,
    reused: &mut Vec<(
        lumitexel_protocol::DarkMaster,
        lumitexel_core::hdr::dark::MasterDark,
    )>,
) -> bool {
    // A master whose file turns out damaged is dropped by `load`; look again without it.
    while let Some((entry, _)) = store.find(
        &light.settings,
        light.exposure_s,
        light.temperature_c,
        frames,
        now_unix_s,
    ) {
        if reused.iter().any(|(m, _)| m.id == entry.id) {
            return true;
        }
        if let Some(master) = store.load(&entry) {
            reused.push((entry, master));
            return true;
        }
    }
    false
}

/// Masters a capture made: their files are in the library folder, but its index lists them
/// only once `admit` runs, after the capture's record is written; dropped unadmitted (the
/// capture failed), their files go again.
pub struct Pending {
    folder: std::path::PathBuf,
    policy: DarkPolicy,
    entries: Vec<lumitexel_protocol::DarkMaster>,
    now_unix_s: u64,
}

/// One admission at a time per daemon: each reads the index afresh, so none is lost.
static ADMITTING: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl Pending {
    /// Put the masters in the library's index (as it is on disk now), for later captures.
    pub fn admit(mut self) -> Result<(), CaptureError> {
        let entries = std::mem::take(&mut self.entries);
        if entries.is_empty() {
            return Ok(());
        }
        let _one_at_a_time = crate::actor::lock(&ADMITTING);
        let mut store = DarkStore::open(&self.folder, self.policy)?;
        store.admit(entries, self.now_unix_s)?;
        Ok(())
    }
}

impl Drop for Pending {
    fn drop(&mut self) {
        for entry in &self.entries {
            let path = self.folder.join(&entry.file);
            if let Err(e) = std::fs::remove_file(&path) {
                tracing::warn!(
                    "cannot remove the unadmitted master {}: {e}",
                    path.display()
                );
            }
        }
    }
}

/// Masters of the darks taken at the missing exposures, staged in the library (see `Pending`);
/// then every master the light frames use, for the merge and the record (`folder` as the
/// record shows it).
pub fn finish(
    plan: LibraryPlan,
    darks: &[(u32, Frame)],
    folder: String,
    now_unix_s: u64,
) -> Result<(DarkLibraryRecord, Masters, Pending), CaptureError> {
    let LibraryPlan {
        mut store,
        mode,
        lights,
        reused,
        ..
    } = plan;
    let mut masters = Masters::new();
    let mut listed = Vec::new();
    for (entry, master) in reused {
        masters.insert(master, Some(entry.id.clone()));
        listed.push(LibraryDark {
            origin: DarkOrigin::Reused,
            master: entry,
        });
    }
    let made = hdr::master_darks(&hdr::shots(darks))
        .map_err(|e| CaptureError::Hdr(MergeError::from(e)))?;
    let mut staged = Vec::new();
    for master in made {
        let Some(light) = lights.first() else { break };
        let entry = store.stage(&master, &light.settings, now_unix_s)?;
        staged.push(entry.clone());
        masters.insert(master, Some(entry.id.clone()));
        listed.push(LibraryDark {
            origin: DarkOrigin::Taken,
            master: entry,
        });
    }
    let mut uses = Vec::new();
    for light in &lights {
        if let Ok(choice) =
            masters
                .library
                .choose(light.exposure_s, light.settings.iso, light.temperature_c)
        {
            uses.push(LibraryDarkUse {
                frame: light.index,
                master: listed[choice.index].master.id.clone(),
                kind: match choice.kind {
                    CoreMatchKind::Exact => DarkMatchKind::Exact,
                    CoreMatchKind::Scaled => DarkMatchKind::Scaled,
                },
                scale: choice.scale,
            });
        }
    }
    let record = DarkLibraryRecord {
        folder,
        mode,
        masters: listed,
        uses,
        notes: store.take_notes(),
    };
    let pending = Pending {
        folder: store.folder().to_path_buf(),
        policy: store.policy(),
        entries: staged,
        now_unix_s,
    };
    Ok((record, masters, pending))
}

fn same_exposure(a: f64, b: f64) -> bool {
    (a / b - 1.0).abs() <= 1e-6
}
