//! Merging a capture's light frames with `core::hdr`: master darks built from its dark frames
//! and matched per light frame (exact or scaled), RAW brackets weighted by the camera's noise
//! model, 8-bit brackets through a response curve recovered from the bracket itself; radiance
//! in W m⁻² sr⁻¹ where the camera knows its radiometric scale. Shared by captures and
//! `lumitexel hdr`.

use lumitexel_core::hdr::dark::{DarkMatch, DarkMatchKind as CoreMatchKind, MasterDark};
use lumitexel_core::hdr::dark_library::{DarkLibrary, DarkTolerance};
use lumitexel_core::hdr::merge::{
    DEFAULT_HIGH, DEFAULT_LOW, RawExposure, RawMergeOptions, merge_raw,
};
use lumitexel_core::hdr::merge_curve::{CurveMergeOptions, DEFAULT_LOW_BYTES, merge_curve};
use lumitexel_core::hdr::merged::{MergedHdr, SATURATED, UNEXPOSED};
use lumitexel_core::hdr::noise::SensorNoise;
use lumitexel_core::hdr::response::ResponseCurve;
use lumitexel_core::hdr::response::debevec::{DebevecOptions, debevec_malik};
use lumitexel_core::hdr::response::samples::SampleOptions;
use lumitexel_core::hdr::{ExposureFrame, FrameValues, HdrError};
use lumitexel_drivers::{Frame, FrameData};
use lumitexel_protocol::{DarkMatchKind, DarkUse, MergeRecord, RadianceUnits, SensorNoiseModel};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Different exposures an 8-bit bracket needs for its response to be recovered from it.
pub const MIN_CURVE_EXPOSURES: usize = 3;
/// Pixels sampled per channel for the response recovery, and its smoothness λ.
pub const CURVE_SAMPLES: usize = 10_000;
pub const CURVE_SMOOTHNESS: f64 = 200.0;
const CURVE_SEED: u64 = 0x6c75_6d69;
/// RMS noise of an 8-bit value before rounding, byte levels.
pub const BYTE_NOISE: f64 = 0.5;
/// Noise model of a camera that states none: a gain of 1 e⁻/DN and 4 e⁻ read noise make
/// shot noise dominate early, so weights lean towards longer exposures, as they should.
pub const DEFAULT_NOISE: SensorNoise = SensorNoise {
    electrons_per_dn_iso100: 1.0,
    read_noise_e: 4.0,
    dark_current_e_s: 0.0,
};
/// Darks within 1 % of a frame's exposure and 3 °C of its temperature count as taken with it.
pub const DARK_TOLERANCE: DarkTolerance = DarkTolerance {
    exposure_rel: 0.01,
    temperature_c: 3.0,
};
/// Dark frames whose temperatures differ by less than this go into one master, °C.
const DARK_GROUP_C: f64 = 0.5;

/// Why a capture's frames cannot be merged.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MergeError {
    #[error(
        "hdr of rgb8 frames recovers the response curve from the bracket and needs at least {MIN_CURVE_EXPOSURES} different exposures, got {0}"
    )]
    TooFewExposures(usize),
    #[error(
        "light frame {index} is {got}, frame {first} is {expected}; merge one format at a time"
    )]
    MixedFormats {
        index: u32,
        first: u32,
        got: &'static str,
        expected: &'static str,
    },
    #[error(transparent)]
    Core(#[from] HdrError),
}

/// One frame of the capture, by its index in the record.
#[derive(Debug, Clone, Copy)]
pub struct Shot<'a> {
    pub index: u32,
    pub frame: ExposureFrame<'a>,
}

/// A merge and what the record says of it (`response` left for the caller to store).
pub struct Merged {
    pub hdr: MergedHdr,
    pub curve: Option<ResponseCurve>,
    pub record: MergeRecord,
}

/// `response.json`: ln exposure of every byte value per channel (byte 128 ↦ 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseFile {
    pub reference_byte: u8,
    /// `[channel][byte]`, natural log of the exposure · ISO/100 giving that byte.
    pub log_exposure: Vec<Vec<f64>>,
}

impl ResponseFile {
    pub fn of(curve: &ResponseCurve) -> Self {
        Self {
            reference_byte: lumitexel_core::hdr::response::REFERENCE_BYTE,
            log_exposure: curve.table().iter().map(|c| c.to_vec()).collect(),
        }
    }
}

/// A driver frame as core sees it, with the settings the camera really used.
pub fn exposure_frame(frame: &Frame) -> ExposureFrame<'_> {
    let values = match &frame.data {
        FrameData::U16(v) => FrameValues::U16(v),
        FrameData::U8(v) => FrameValues::U8(v),
    };
    ExposureFrame {
        width: frame.width,
        height: frame.height,
        values,
        exposure_s: frame.settings.exposure_s,
        iso: frame.settings.iso,
        black_level: frame.settings.black_level,
        white_level: frame.settings.white_level,
        temperature_c: frame.settings.temperature_c,
    }
}

/// Shots of frames kept by their index in the capture.
pub fn shots(frames: &[(u32, Frame)]) -> Vec<Shot<'_>> {
    frames
        .iter()
        .map(|(index, f)| Shot {
            index: *index,
            frame: exposure_frame(f),
        })
        .collect()
}

/// Master darks for a merge; `ids[i]` names `library.masters()[i]` in a dark library when it
/// came from one.
pub struct Masters {
    pub library: DarkLibrary,
    pub ids: Vec<Option<String>>,
}

impl Masters {
    pub fn new() -> Self {
        Self {
            library: DarkLibrary::new(DARK_TOLERANCE).expect("the tolerance constants are valid"),
            ids: Vec::new(),
        }
    }

    pub fn insert(&mut self, master: MasterDark, id: Option<String>) {
        self.library.insert(master);
        self.ids.push(id);
    }

    /// Masters of dark frames (see `master_darks`); `None` without frames.
    pub fn of_frames(darks: &[Shot<'_>]) -> Result<Option<Self>, HdrError> {
        if darks.is_empty() {
            return Ok(None);
        }
        let mut masters = Self::new();
        for master in master_darks(darks)? {
            masters.insert(master, None);
        }
        Ok(Some(masters))
    }
}

impl Default for Masters {
    fn default() -> Self {
        Self::new()
    }
}

/// One master per group of dark frames of the same exposure, ISO and temperature (within
/// `DARK_GROUP_C`).
pub fn master_darks(darks: &[Shot<'_>]) -> Result<Vec<MasterDark>, HdrError> {
    let mut groups: Vec<Vec<ExposureFrame<'_>>> = Vec::new();
    for shot in darks {
        let f = shot.frame;
        let same = |g: &Vec<ExposureFrame<'_>>| {
            let h = g[0];
            (h.exposure_s / f.exposure_s - 1.0).abs() <= 1e-6
                && h.iso == f.iso
                && match (h.temperature_c, f.temperature_c) {
                    (Some(a), Some(b)) => (a - b).abs() < DARK_GROUP_C,
                    (None, None) => true,
                    _ => false,
                }
        };
        match groups.iter_mut().find(|g| same(g)) {
            Some(g) => g.push(f),
            None => groups.push(vec![f]),
        }
    }
    groups.iter().map(|g| MasterDark::from_frames(g)).collect()
}

/// Merge `lights` (all RAW or all 8-bit), subtracting `masters` (RAW only).
pub fn merge(
    lights: &[Shot<'_>],
    masters: Option<&Masters>,
    noise: Option<&SensorNoiseModel>,
) -> Result<Merged, MergeError> {
    let first = lights.first().ok_or(HdrError::Empty)?;
    for shot in lights {
        let (got, expected) = (shot.frame.values.kind(), first.frame.values.kind());
        if got != expected {
            return Err(MergeError::MixedFormats {
                index: shot.index,
                first: first.index,
                got,
                expected,
            });
        }
    }
    match first.frame.values {
        FrameValues::U16(_) => merge_raw_shots(lights, masters, noise),
        FrameValues::U8(_) => merge_bytes(lights, masters.is_some()),
    }
}

fn merge_raw_shots(
    lights: &[Shot<'_>],
    masters: Option<&Masters>,
    model: Option<&SensorNoiseModel>,
) -> Result<Merged, MergeError> {
    let mut notes = Vec::new();
    let noise = match model {
        Some(m) => SensorNoise {
            electrons_per_dn_iso100: m.electrons_per_dn_iso100,
            read_noise_e: m.read_noise_e,
            dark_current_e_s: m.dark_current_e_s,
        },
        None => {
            notes.push(format!(
                "the camera states no noise model; weights assume {} e⁻/DN at iso 100 and {} e⁻ read noise",
                DEFAULT_NOISE.electrons_per_dn_iso100, DEFAULT_NOISE.read_noise_e
            ));
            DEFAULT_NOISE
        }
    };
    let mut exposures = Vec::with_capacity(lights.len());
    let mut uses = Vec::new();
    for shot in lights {
        let f = &shot.frame;
        let dark = match masters {
            Some(masters) => match masters.library.choose(f.exposure_s, f.iso, f.temperature_c) {
                Ok(choice) => {
                    let master = &masters.library.masters()[choice.index];
                    let m = match choice.kind {
                        CoreMatchKind::Exact => DarkMatch::exact(master),
                        CoreMatchKind::Scaled => DarkMatch::scaled(master, f.exposure_s)?,
                    };
                    Some((choice.index, m))
                }
                Err(HdrError::NoDark { .. }) => {
                    notes.push(format!(
                        "light frame {}: no master dark at iso {} near its temperature; the model's mean dark current subtracted",
                        shot.index, f.iso
                    ));
                    None
                }
                Err(e) => return Err(e.into()),
            },
            None => None,
        };
        if let (Some((index, m)), Some(masters)) = (&dark, masters) {
            uses.push(DarkUse {
                frame: shot.index,
                kind: match m.kind {
                    CoreMatchKind::Exact => DarkMatchKind::Exact,
                    CoreMatchKind::Scaled => DarkMatchKind::Scaled,
                },
                dark_exposure_s: m.master.exposure_s,
                scale: m.scale,
                dark_frames: m.master.frame_count,
                master: masters.ids[*index].clone(),
            });
        }
        exposures.push(RawExposure {
            frame: *f,
            dark: dark.map(|(_, m)| m),
        });
    }
    if masters.is_none() {
        notes.push("no dark frames; the model's mean dark current subtracted".to_string());
    }
    let options = RawMergeOptions {
        noise,
        high: DEFAULT_HIGH,
        low: DEFAULT_LOW,
    };
    let mut hdr = merge_raw(&exposures, &options)?;
    let units = match model.and_then(|m| m.sensitivity_e_per_radiance_s) {
        Some(sensitivity) if sensitivity > 0.0 => {
            scale(&mut hdr, noise.electrons_per_dn_iso100 / sensitivity);
            RadianceUnits::RadianceWM2Sr
        }
        _ => RadianceUnits::DnPerSIso100,
    };
    Ok(Merged {
        record: MergeRecord {
            units,
            darks: uses,
            saturated: hdr.saturated,
            unexposed: hdr.unexposed,
            response: None,
            notes,
        },
        hdr,
        curve: None,
    })
}

fn merge_bytes(lights: &[Shot<'_>], had_darks: bool) -> Result<Merged, MergeError> {
    let mut factors: Vec<f64> = lights.iter().map(|s| s.frame.exposure_factor()).collect();
    factors.sort_by(f64::total_cmp);
    factors.dedup_by(|a, b| (*a / *b - 1.0).abs() < 1e-3);
    if factors.len() < MIN_CURVE_EXPOSURES {
        return Err(MergeError::TooFewExposures(factors.len()));
    }
    let frames: Vec<ExposureFrame<'_>> = lights.iter().map(|s| s.frame).collect();
    let curve = debevec_malik(
        &frames,
        &DebevecOptions {
            samples: SampleOptions {
                count: CURVE_SAMPLES,
                seed: CURVE_SEED,
            },
            smoothness: CURVE_SMOOTHNESS,
        },
    )?;
    let hdr = merge_curve(
        &frames,
        &curve,
        &CurveMergeOptions {
            high: DEFAULT_HIGH,
            low: DEFAULT_LOW_BYTES,
            byte_noise: BYTE_NOISE,
        },
    )?;
    let mut notes = vec!["response curve recovered from the bracket (Debevec–Malik)".to_string()];
    if had_darks {
        notes.push(
            "dark frames not subtracted: 8-bit values are not linear in the dark signal".into(),
        );
    }
    Ok(Merged {
        record: MergeRecord {
            units: RadianceUnits::ResponseRelative,
            darks: Vec::new(),
            saturated: hdr.saturated,
            unexposed: hdr.unexposed,
            response: None,
            notes,
        },
        hdr,
        curve: Some(curve),
    })
}

/// Channel values saturated or too dark in every frame, counted only at pixels that see the
/// object: where `truth` (known radiance, simulated cameras) is positive, else where some
/// channel was measured, since a black background no frame lifts above the noise is no object.
pub fn object_fallbacks(hdr: &MergedHdr, truth: Option<&[f32]>) -> (usize, usize) {
    let all_unexposed = UNEXPOSED * 0b111;
    let count = |flags: u8, sees: bool| {
        if !sees {
            return (0, 0);
        }
        let of = |bit: u8| (0..3).filter(|c| flags & (bit << c) != 0).count();
        (of(SATURATED), of(UNEXPOSED))
    };
    let sum = |a: (usize, usize), b: (usize, usize)| (a.0 + b.0, a.1 + b.1);
    match truth {
        Some(truth) if truth.len() == hdr.flags.len() * 3 => hdr
            .flags
            .par_iter()
            .zip(truth.par_chunks_exact(3))
            .map(|(&f, t)| count(f, t.iter().any(|&v| v > 0.0)))
            .reduce(|| (0, 0), sum),
        _ => hdr
            .flags
            .par_iter()
            .map(|&f| count(f, f & all_unexposed != all_unexposed))
            .reduce(|| (0, 0), sum),
    }
}

/// Multiply radiance by `k` and variance by k².
fn scale(hdr: &mut MergedHdr, k: f64) {
    let (k, k2) = (k as f32, (k * k) as f32);
    for p in &mut hdr.radiance.pixels {
        p.iter_mut().for_each(|v| *v *= k);
    }
    for p in &mut hdr.variance.pixels {
        p.iter_mut().for_each(|v| *v *= k2);
    }
}

#[cfg(test)]
mod tests {
    use lumitexel_drivers::{Camera, ExposureSettings};
    use lumitexel_protocol::PixelFormat;

    use super::*;
    use crate::fake::{self, FakeCamera, FakeWorld};

    fn bracket(exposures: &[f64], format: PixelFormat, dark: bool) -> Vec<Frame> {
        let mut camera = FakeCamera::new("camera", FakeWorld::new());
        exposures
            .iter()
            .map(|&exposure_s| {
                camera
                    .configure(&ExposureSettings {
                        exposure_s,
                        iso: 100,
                        format,
                    })
                    .unwrap();
                if dark {
                    camera.capture_dark().unwrap()
                } else {
                    camera.capture().unwrap()
                }
            })
            .collect()
    }

    fn shots(frames: &[Frame], first: u32) -> Vec<Shot<'_>> {
        frames
            .iter()
            .enumerate()
            .map(|(i, f)| Shot {
                index: first + i as u32,
                frame: exposure_frame(f),
            })
            .collect()
    }

    #[test]
    fn a_raw_bracket_merges_to_the_radiance_the_fake_sensor_saw() {
        let lights = bracket(&[0.01, 0.1, 1.0], PixelFormat::RawLinear, false);
        let darks = bracket(&[0.01, 0.1], PixelFormat::RawLinear, true);
        let model = SensorNoiseModel {
            electrons_per_dn_iso100: 1.0,
            read_noise_e: 1.0,
            dark_current_e_s: 0.0,
            sensitivity_e_per_radiance_s: None,
        };
        let masters = Masters::of_frames(&shots(&darks, 3)).unwrap();
        let merged = merge(&shots(&lights, 0), masters.as_ref(), Some(&model)).unwrap();
        assert_eq!(merged.record.units, RadianceUnits::DnPerSIso100);
        let kinds: Vec<_> = merged
            .record
            .darks
            .iter()
            .map(|d| (d.frame, d.kind))
            .collect();
        // 1 s has no dark of its own: the 0.1 s master scaled up.
        assert_eq!(
            kinds,
            [
                (0, DarkMatchKind::Exact),
                (1, DarkMatchKind::Exact),
                (2, DarkMatchKind::Scaled)
            ]
        );
        assert_eq!((merged.record.saturated, merged.record.unexposed), (0, 0));
        for y in 0..fake::HEIGHT {
            for x in 0..fake::WIDTH {
                for c in 0..3 {
                    let got = f64::from(merged.hdr.radiance.get(x, y)[c]) / fake::GAIN;
                    let truth = fake::radiance(x, y, c);
                    assert!(
                        (got - truth).abs() <= 0.01 * truth,
                        "({x},{y},{c}): {got} vs {truth}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_known_sensitivity_gives_radiance_in_si_units_and_variance_scaled_by_its_square() {
        let lights = bracket(&[0.01, 0.1], PixelFormat::RawLinear, false);
        let mut model = SensorNoiseModel {
            electrons_per_dn_iso100: 2.0,
            read_noise_e: 1.0,
            dark_current_e_s: 0.0,
            sensitivity_e_per_radiance_s: None,
        };
        let counts = merge(&shots(&lights, 0), None, Some(&model)).unwrap();
        model.sensitivity_e_per_radiance_s = Some(4.0);
        let si = merge(&shots(&lights, 0), None, Some(&model)).unwrap();
        assert_eq!(si.record.units, RadianceUnits::RadianceWM2Sr);
        let (a, b) = (
            counts.hdr.radiance.get(3, 2)[1],
            si.hdr.radiance.get(3, 2)[1],
        );
        assert!((b - a * 0.5).abs() <= 1e-6 * a, "{a} {b}");
        let (va, vb) = (
            counts.hdr.variance.get(3, 2)[1],
            si.hdr.variance.get(3, 2)[1],
        );
        assert!((vb - va * 0.25).abs() <= 1e-6 * va, "{va} {vb}");
    }

    #[test]
    fn a_camera_without_noise_model_is_merged_with_the_default_and_says_so() {
        let lights = bracket(&[0.01, 0.1], PixelFormat::RawLinear, false);
        let merged = merge(&shots(&lights, 0), None, None).unwrap();
        assert!(
            merged
                .record
                .notes
                .iter()
                .any(|n| n.contains("no noise model"))
        );
    }

    #[test]
    fn only_pixels_that_see_the_object_count_as_unmeasured() {
        use lumitexel_core::linear_image::LinearImage;
        // A background pixel no frame measured, one with red saturated and blue too dark, one
        // with green too dark.
        let hdr = MergedHdr {
            radiance: LinearImage::new(3, 1),
            variance: LinearImage::new(3, 1),
            flags: vec![
                UNEXPOSED * 0b111,
                SATURATED | UNEXPOSED << 2,
                UNEXPOSED << 1,
            ],
            saturated: 1,
            unexposed: 5,
        };
        assert_eq!(object_fallbacks(&hdr, None), (1, 2));
        let truth = [0.0, 0.0, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(object_fallbacks(&hdr, Some(&truth)), (1, 1));
        // A dim object pixel no frame measured still counts when the truth shows it.
        let truth = [1e-6, 0.0, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(object_fallbacks(&hdr, Some(&truth)), (1, 4));
    }

    #[test]
    fn eight_bit_needs_three_exposures_and_formats_do_not_mix() {
        let bytes = bracket(&[0.01, 0.1], PixelFormat::Rgb8, false);
        assert_eq!(
            merge(&shots(&bytes, 0), None, None).err(),
            Some(MergeError::TooFewExposures(2))
        );
        let raw = bracket(&[0.01], PixelFormat::RawLinear, false);
        let mut mixed = shots(&raw, 0);
        mixed.extend(shots(&bytes, 1));
        assert!(matches!(
            merge(&mixed, None, None),
            Err(MergeError::MixedFormats { index: 1, .. })
        ));
    }
}
