//! Automatic bracketing: metering frames (shortened while the highlight saturates, lengthened
//! while the frame is black), then exposure times `ev_step` stops apart from one that keeps the
//! brightest object value at `TARGET_HIGH` of the range to one that lifts the dimmest to `TARGET_LOW`, so that
//! every object value is well exposed in some frame; within the camera's exposure range.

use lumitexel_drivers::{Frame, FrameData};
use lumitexel_protocol::{BracketRecord, CameraCapabilities, PixelFormat};

use super::plan::MAX_EXPOSURES;

/// Spacing of a bracket in stops when the request names none.
pub const DEFAULT_EV_STEP: f64 = 2.0;
/// Widest spacing that leaves no gap between the well-exposed bands of neighbouring frames
/// (`HIGH`/`LOW` = 8 = 3 stops).
pub const MAX_EV_STEP: f64 = 3.0;
/// A value is well exposed between these fractions of the range above black.
pub const LOW: f64 = 0.1;
pub const HIGH: f64 = 0.8;
/// The shortest frame puts the brightest metered value here, a margin under `HIGH` for noise
/// and metering error.
pub const TARGET_HIGH: f64 = 0.7;
/// The longest frame lifts the dimmest metered value at least here, a margin over `LOW`.
pub const TARGET_LOW: f64 = 0.125;
/// A value at or above this fraction of the range is taken as saturated.
pub const SATURATED: f64 = 0.92;
/// A frame whose brightest object value stays below this fraction is black: meter longer.
pub const BLACK: f64 = LOW;
/// Factor between successive metering frames.
pub const METER_FACTOR: f64 = 16.0;
/// Most metering frames one capture takes.
pub const MAX_METERING: usize = 8;
/// First metering exposure, clamped to the camera's range.
pub const FIRST_METERING_S: f64 = 1.0 / 30.0;
/// Object values lie this many noise σ above black in the longest metering frame.
pub const FLOOR_SIGMAS: f64 = 5.0;

/// One metering frame: values as fractions of the range above black (8-bit values through a
/// γ 2.2 guess), and the noise σ in the same units.
pub struct Metered {
    pub exposure_s: f64,
    pub width: usize,
    pub height: usize,
    pub values: Vec<f64>,
    pub sigma: f64,
    /// ISO-100 DN of one unit of `values`.
    pub dn_iso100: f64,
}

impl Metered {
    /// A frame's values normalised; `sigma_dn` is the read noise in the frame's DN.
    pub fn of(frame: &Frame, sigma_dn: f64) -> Self {
        let s = &frame.settings;
        let span = (s.white_level - s.black_level).max(1.0);
        let values = match &frame.data {
            FrameData::U16(v) => v
                .iter()
                .map(|&v| (f64::from(v) - s.black_level) / span)
                .collect(),
            FrameData::U8(v) => v
                .iter()
                .map(|&v| (f64::from(v) / 255.0).powf(2.2))
                .collect(),
        };
        let sigma = match s.format {
            PixelFormat::RawLinear => sigma_dn / span,
            PixelFormat::Rgb8 => 1.0 / 255.0,
        };
        Self {
            exposure_s: s.exposure_s,
            width: frame.width as usize,
            height: frame.height as usize,
            values,
            sigma,
            dn_iso100: span * 100.0 / f64::from(s.iso.max(1)),
        }
    }

    /// Whether value `i` (pixel · 3 + channel) has a 4-neighbour of the same channel at least a
    /// quarter as bright: hot pixels and single-value noise spikes stand alone.
    fn supported(&self, i: usize) -> bool {
        let (p, c) = (i / 3, i % 3);
        let (x, y) = (p % self.width, p / self.width);
        let v = self.values[i];
        let at = |x: usize, y: usize| self.values[(y * self.width + x) * 3 + c];
        (x > 0 && at(x - 1, y) >= v / 4.0)
            || (x + 1 < self.width && at(x + 1, y) >= v / 4.0)
            || (y > 0 && at(x, y - 1) >= v / 4.0)
            || (y + 1 < self.height && at(x, y + 1) >= v / 4.0)
    }

    /// Brightest value: a highlight may be a single pixel, and hot pixels stay far from
    /// saturation in the short frames that decide the shortest exposure.
    fn brightest(&self) -> f64 {
        self.values.iter().copied().fold(0.0, f64::max)
    }
}

/// The next metering exposure, or `None` when the frames taken suffice (or the camera's range
/// is exhausted): shorter while even the shortest frame saturates, longer while the longest
/// is black.
pub fn next_metering(frames: &[Metered], caps: &CameraCapabilities) -> Option<f64> {
    if frames.len() >= MAX_METERING {
        return None;
    }
    if frames.is_empty() {
        return Some(snap_down(FIRST_METERING_S, caps));
    }
    let shortest = frames
        .iter()
        .min_by(|a, b| a.exposure_s.total_cmp(&b.exposure_s))?;
    let longest = frames
        .iter()
        .max_by(|a, b| a.exposure_s.total_cmp(&b.exposure_s))?;
    if shortest.brightest() >= SATURATED && shortest.exposure_s > caps.exposure_min_s * 1.001 {
        return Some(snap_down(shortest.exposure_s / METER_FACTOR, caps));
    }
    if longest.brightest() < BLACK && longest.exposure_s < caps.exposure_max_s * 0.999 {
        return Some(snap_up(longest.exposure_s * METER_FACTOR, caps));
    }
    None
}

/// The bracket for the metering frames: shortest first.
pub fn choose(frames: &[Metered], ev_step: f64, caps: &CameraCapabilities) -> BracketRecord {
    let mut notes = Vec::new();
    let metering_s: Vec<f64> = frames.iter().map(|f| f.exposure_s).collect();
    let by_time = |a: &&Metered, b: &&Metered| a.exposure_s.total_cmp(&b.exposure_s);
    let (Some(shortest), Some(longest)) =
        (frames.iter().min_by(by_time), frames.iter().max_by(by_time))
    else {
        return BracketRecord {
            metering_s,
            ev_step,
            exposures_s: vec![snap_down(FIRST_METERING_S, caps)],
            brightest_dn_s: 0.0,
            dimmest_dn_s: 0.0,
            notes: vec!["no metering frame".into()],
        };
    };
    // Fractions of the range per second.
    let brightest = shortest.brightest() / shortest.exposure_s;
    if shortest.brightest() >= SATURATED {
        notes.push(format!(
            "the brightest object value saturates even at {} s; it is clipped in every frame",
            shortest.exposure_s
        ));
    }
    let floor = FLOOR_SIGMAS * longest.sigma;
    let dimmest = (0..longest.values.len())
        .filter(|&i| {
            let v = longest.values[i];
            v > floor && v < SATURATED && longest.supported(i)
        })
        .map(|i| longest.values[i] / longest.exposure_s)
        .fold(f64::INFINITY, f64::min);
    let dimmest = if dimmest.is_finite() {
        dimmest
    } else {
        notes.push("no object value above the noise floor; one frame taken".into());
        brightest.max(f64::MIN_POSITIVE)
    };
    let brightest = brightest.max(dimmest);
    let step = 2f64.powf(ev_step);
    let mut exposures = vec![snap_down(
        TARGET_HIGH / brightest.max(f64::MIN_POSITIVE),
        caps,
    )];
    let needed = TARGET_LOW / dimmest;
    while let Some(&last) = exposures.last() {
        if last >= needed * 0.999 || exposures.len() >= MAX_EXPOSURES {
            break;
        }
        if last >= caps.exposure_max_s * 0.999 {
            notes.push(format!(
                "the dimmest object value needs {needed:.3} s, beyond camera maximum {} s",
                caps.exposure_max_s
            ));
            break;
        }
        let mut next = snap_down((last * step).min(needed.max(last * 1.01)), caps);
        if next <= last * 1.001 {
            next = snap_up(last * 1.01, caps);
        }
        if next <= last * 1.001 {
            break;
        }
        exposures.push(next);
    }
    BracketRecord {
        metering_s,
        ev_step,
        exposures_s: exposures,
        brightest_dn_s: brightest * shortest.dn_iso100,
        dimmest_dn_s: dimmest * longest.dn_iso100,
        notes,
    }
}

/// Add exposures `ev_step` apart, longer first then shorter, until the bracket has `count`
/// (or the camera's range is used up).
pub fn widen(record: &mut BracketRecord, count: usize, caps: &CameraCapabilities) {
    let step = 2f64.powf(record.ev_step);
    while record.exposures_s.len() < count {
        let (first, last) = match (record.exposures_s.first(), record.exposures_s.last()) {
            (Some(&f), Some(&l)) => (f, l),
            _ => return,
        };
        let longer = snap_up(last * step, caps);
        let shorter = snap_down(first / step, caps);
        if longer > last * 1.001 {
            record.exposures_s.push(longer);
        } else if shorter < first * 0.999 {
            record.exposures_s.insert(0, shorter);
        } else {
            record.notes.push(format!(
                "only {} exposures fit the camera's range",
                record.exposures_s.len()
            ));
            return;
        }
    }
}

/// The longest exposure the camera accepts at or below `t` (its minimum if none is).
pub fn snap_down(t: f64, caps: &CameraCapabilities) -> f64 {
    let t = t.clamp(caps.exposure_min_s, caps.exposure_max_s);
    let longest_step = caps.exposure_steps_s.iter().copied().fold(0.0, f64::max);
    if caps.exposure_steps_s.is_empty() || (caps.bulb && t > longest_step) {
        return t;
    }
    caps.exposure_steps_s
        .iter()
        .copied()
        .filter(|&s| s <= t * 1.001)
        .fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.max(s))))
        .unwrap_or(
            caps.exposure_steps_s
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min),
        )
}

/// The shortest exposure the camera accepts at or above `t` (its maximum if none is).
pub fn snap_up(t: f64, caps: &CameraCapabilities) -> f64 {
    let t = t.clamp(caps.exposure_min_s, caps.exposure_max_s);
    let longest_step = caps.exposure_steps_s.iter().copied().fold(0.0, f64::max);
    if caps.exposure_steps_s.is_empty() || (caps.bulb && t > longest_step) {
        return t;
    }
    caps.exposure_steps_s
        .iter()
        .copied()
        .filter(|&s| s >= t * 0.999)
        .fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.min(s))))
        .unwrap_or(if caps.bulb { t } else { longest_step })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn caps() -> CameraCapabilities {
        CameraCapabilities {
            width: 4,
            height: 1,
            exposure_min_s: 1e-4,
            exposure_max_s: 30.0,
            exposure_steps_s: Vec::new(),
            bulb: true,
            iso_values: vec![100],
            formats: vec![PixelFormat::RawLinear],
            bit_depth: 14,
            lens_cap: true,
            noise: None,
        }
    }

    /// A 4×1 frame of a scene whose values per second (fractions of the range) are `rates`,
    /// clipped at 1.
    fn metered(rates: &[f64; 4], exposure_s: f64) -> Metered {
        Metered {
            exposure_s,
            width: 4,
            height: 1,
            values: rates
                .iter()
                .flat_map(|&r| [(r * exposure_s).min(1.0); 3])
                .collect(),
            sigma: 1e-4,
            dn_iso100: 1.0,
        }
    }

    #[test]
    fn metering_shortens_while_saturated_and_stops_once_the_highlight_fits() {
        let rates = [100.0, 50.0, 1.0, 0.5];
        let caps = caps();
        let first = next_metering(&[], &caps).unwrap();
        assert_eq!(first, FIRST_METERING_S);
        // 100/s saturates at 1/30 s; 1/480 s reads 0.21.
        let frames = vec![metered(&rates, first)];
        let second = next_metering(&frames, &caps).unwrap();
        assert!((second - first / METER_FACTOR).abs() < 1e-12);
        let frames = vec![metered(&rates, first), metered(&rates, second)];
        assert_eq!(next_metering(&frames, &caps), None);
    }

    #[test]
    fn a_black_frame_is_metered_longer() {
        let frames = vec![metered(&[0.01; 4], FIRST_METERING_S)];
        let next = next_metering(&frames, &caps()).unwrap();
        assert!((next - FIRST_METERING_S * METER_FACTOR).abs() < 1e-12);
    }

    #[test]
    fn the_bracket_spans_the_brightest_to_the_dimmest_value_in_even_steps() {
        let rates = [100.0, 50.0, 1.0, 0.5];
        let frames = vec![metered(&rates, 1.0 / 30.0), metered(&rates, 1.0 / 480.0)];
        let chosen = choose(&frames, 2.0, &caps());
        let t = &chosen.exposures_s;
        assert!((t[0] - TARGET_HIGH / 100.0).abs() < 1e-12, "{t:?}");
        for w in t.windows(2) {
            assert!(w[1] / w[0] <= 4.0 + 1e-9 && w[1] > w[0], "{t:?}");
        }
        // Every rate is well exposed in some frame.
        for r in rates {
            assert!(
                t.iter().any(|&e| (LOW..=HIGH).contains(&(r * e))),
                "{r}: {t:?}"
            );
        }
        assert!((chosen.brightest_dn_s - 100.0).abs() < 1e-9);
        assert!((chosen.dimmest_dn_s - 0.5).abs() < 1e-9);
    }

    #[test]
    fn a_range_beyond_the_camera_is_noted_and_steps_are_respected() {
        let mut caps = caps();
        caps.exposure_max_s = 1.0;
        caps.bulb = false;
        caps.exposure_steps_s = (0..=13).map(|k| 2f64.powi(k - 13)).collect();
        let rates = [100.0, 50.0, 0.01, 0.01];
        let frames = vec![metered(&rates, 1.0), metered(&rates, 1.0 / 512.0)];
        let chosen = choose(&frames, 2.0, &caps);
        assert!(
            chosen
                .exposures_s
                .iter()
                .all(|t| caps.exposure_steps_s.contains(t)),
            "{:?}",
            chosen.exposures_s
        );
        assert_eq!(chosen.exposures_s.last(), Some(&1.0));
        assert!(
            chosen
                .notes
                .iter()
                .any(|n| n.contains("beyond camera maximum"))
        );
        let mut small = chosen.clone();
        small.exposures_s.truncate(1);
        widen(&mut small, 3, &caps);
        assert_eq!(small.exposures_s.len(), 3);
    }
}
