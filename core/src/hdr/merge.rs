//! Merging a bracket of RAW-like linear frames into radiance and its variance: per value the
//! inverse-variance-weighted mean of (DN − black − dark)/(exposure · ISO/100) over the frames,
//! weights exactly zero at and near saturation and near black (user need 10). Streams over rows
//! in parallel; beyond the two output images it allocates O(width) per thread.

use super::dark::DarkMatch;
use super::error::{HdrError, check_parameter};
use super::frames::{ExposureFrame, check_frames, u16_values};
use super::merged::{Fallback, MergedHdr, flag, merge_rows};
use super::noise::{QUANTISATION_DN2, SensorNoise};

/// Values at or above this fraction of white − black (above black) carry no weight.
pub const DEFAULT_HIGH: f64 = 0.92;
/// Values at or below this fraction of white − black (above black) carry no weight.
pub const DEFAULT_LOW: f64 = 0.002;

/// Settings of a RAW merge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawMergeOptions {
    pub noise: SensorNoise,
    /// Saturation threshold as a fraction of white − black, in (low, 1]; values at white never
    /// count whatever this is.
    pub high: f64,
    /// Under-exposure threshold as a fraction of white − black, in [0, high).
    pub low: f64,
}

/// One RAW frame of a bracket and the master dark matched to it, if any. Without one the
/// noise model's mean dark current is subtracted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawExposure<'a> {
    pub frame: ExposureFrame<'a>,
    pub dark: Option<DarkMatch<'a>>,
}

/// Per-frame constants of the inner loops.
struct Plan<'a> {
    values: &'a [u16],
    /// A value counts when lo < value < hi.
    lo: i32,
    hi: i32,
    /// Black level plus the model dark signal (frames without a master), DN.
    offset: f32,
    /// 1 / (exposure · ISO/100).
    inv_factor: f32,
    /// Variance of this frame's radiance estimate: alpha · radiance + beta (+ dark terms).
    alpha: f32,
    beta: f32,
    dark: Option<DarkPlan<'a>>,
}

/// A master dark in a frame's units: variance gains shot · signal + spread · master variance.
struct DarkPlan<'a> {
    signal: &'a [f32],
    variance: &'a [f32],
    scale: f32,
    shot: f32,
    spread: f32,
}

impl Plan<'_> {
    /// This frame's radiance estimate at value `i`.
    fn estimate(&self, i: usize) -> f32 {
        let dark = self.dark.as_ref().map_or(0.0, |d| d.scale * d.signal[i]);
        (f32::from(self.values[i]) - self.offset - dark) * self.inv_factor
    }

    /// Variance of `estimate(i)` for a true radiance `radiance`.
    fn variance(&self, radiance: f32, i: usize) -> f32 {
        let dark = self.dark.as_ref().map_or(0.0, |d| {
            d.shot * d.signal[i].max(0.0) + d.spread * d.variance[i]
        });
        self.alpha * radiance.max(0.0) + self.beta + dark
    }
}

/// Row scratch: first-pass radiance, sum of weights, sum of weighted estimates.
struct Scratch {
    first: Vec<f32>,
    weights: Vec<f32>,
    weighted: Vec<f32>,
}

/// Merge RAW frames of one scene into radiance (ISO-100 DN per second above black) and its
/// variance. A first pass takes each value from the longest exposure that counts; the weights
/// are the inverse variances of the noise model at that radiance, so they do not follow each
/// frame's own noise. Values no frame measures are flagged and filled from the shortest
/// exposure (saturated everywhere) or the longest unsaturated one (under-exposed everywhere).
pub fn merge_raw(
    exposures: &[RawExposure<'_>],
    options: &RawMergeOptions,
) -> Result<MergedHdr, HdrError> {
    options.noise.validate()?;
    check_parameter("high threshold", options.high, "in (0, 1]", |v| {
        v > 0.0 && v <= 1.0
    })?;
    check_parameter("low threshold", options.low, "in [0, high)", |v| {
        v >= 0.0 && v < options.high
    })?;
    let frames: Vec<ExposureFrame<'_>> = exposures.iter().map(|e| e.frame).collect();
    let (width, height) = check_frames(&frames)?;
    let mut plans = Vec::with_capacity(exposures.len());
    for (index, exposure) in exposures.iter().enumerate() {
        let frame = &exposure.frame;
        let values = u16_values(frame, index)?;
        if let Some(dark) = &exposure.dark {
            dark.check(frame, index)?;
        }
        plans.push((
            frame.exposure_factor(),
            plan(frame, values, exposure.dark, options),
        ));
    }
    plans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let plans: Vec<Plan<'_>> = plans.into_iter().map(|(_, p)| p).collect();
    let n = width as usize * 3;
    Ok(merge_rows(
        width,
        height,
        || Scratch {
            first: vec![0.0; n],
            weights: vec![0.0; n],
            weighted: vec![0.0; n],
        },
        |scratch, y, radiance, variance, flags| {
            merge_row(&plans, y * n, scratch, radiance, variance, flags)
        },
    ))
}

fn plan<'a>(
    frame: &ExposureFrame<'a>,
    values: &'a [u16],
    dark: Option<DarkMatch<'a>>,
    options: &RawMergeOptions,
) -> Plan<'a> {
    let (black, white) = (frame.black_level, frame.white_level);
    let range = white - black;
    let hi = (black + options.high * range).ceil().min(white);
    let lo = (black + options.low * range).floor();
    let c = frame.exposure_factor();
    let g = options.noise.electrons_per_dn(frame.iso);
    let read_dn2 = (options.noise.read_noise_e / g).powi(2) + QUANTISATION_DN2;
    let (model_dark_dn, dark) = match dark {
        Some(d) => (
            0.0,
            Some(DarkPlan {
                signal: &d.master.signal,
                variance: &d.master.variance,
                scale: d.scale as f32,
                shot: (d.scale / (g * c * c)) as f32,
                spread: (d.scale * d.scale / (c * c)) as f32,
            }),
        ),
        None => (options.noise.dark_current_e_s * frame.exposure_s / g, None),
    };
    Plan {
        values,
        lo: lo.clamp(-1.0, 65_535.0) as i32,
        hi: hi.clamp(0.0, 65_536.0) as i32,
        offset: (black + model_dark_dn) as f32,
        inv_factor: (1.0 / c) as f32,
        alpha: (1.0 / (g * c)) as f32,
        beta: ((read_dn2 + model_dark_dn / g) / (c * c)) as f32,
        dark,
    }
}

/// Merge the row whose first value is `start`; returns (saturated, unexposed) counts.
fn merge_row(
    plans: &[Plan<'_>],
    start: usize,
    scratch: &mut Scratch,
    radiance: &mut [f32],
    variance: &mut [f32],
    flags: &mut [u8],
) -> (usize, usize) {
    let n = radiance.len();
    let first = &mut scratch.first[..n];
    first.fill(0.0);
    // Shortest to longest: the longest exposure that counts has the last word.
    for p in plans {
        let values = &p.values[start..start + n];
        match &p.dark {
            None => {
                for (e, &v) in first.iter_mut().zip(values) {
                    let counts = (i32::from(v) > p.lo) & (i32::from(v) < p.hi);
                    let x = (f32::from(v) - p.offset) * p.inv_factor;
                    *e = if counts { x } else { *e };
                }
            }
            Some(d) => {
                let signal = &d.signal[start..start + n];
                for ((e, &v), &s) in first.iter_mut().zip(values).zip(signal) {
                    let counts = (i32::from(v) > p.lo) & (i32::from(v) < p.hi);
                    let x = (f32::from(v) - p.offset - d.scale * s) * p.inv_factor;
                    *e = if counts { x } else { *e };
                }
            }
        }
    }
    let weights = &mut scratch.weights[..n];
    let weighted = &mut scratch.weighted[..n];
    weights.fill(0.0);
    weighted.fill(0.0);
    for p in plans {
        let values = &p.values[start..start + n];
        match &p.dark {
            None => {
                for (((w_sum, we_sum), &e), &v) in weights
                    .iter_mut()
                    .zip(weighted.iter_mut())
                    .zip(&*first)
                    .zip(values)
                {
                    let counts = (i32::from(v) > p.lo) & (i32::from(v) < p.hi);
                    let w = 1.0 / (p.alpha * e.max(0.0) + p.beta);
                    let w = if counts { w } else { 0.0 };
                    *w_sum += w;
                    *we_sum += w * (f32::from(v) - p.offset) * p.inv_factor;
                }
            }
            Some(d) => {
                let signal = &d.signal[start..start + n];
                let dark_variance = &d.variance[start..start + n];
                for (((((w_sum, we_sum), &e), &v), &s), &dv) in weights
                    .iter_mut()
                    .zip(weighted.iter_mut())
                    .zip(&*first)
                    .zip(values)
                    .zip(signal)
                    .zip(dark_variance)
                {
                    let counts = (i32::from(v) > p.lo) & (i32::from(v) < p.hi);
                    let var = p.alpha * e.max(0.0) + p.beta + d.shot * s.max(0.0) + d.spread * dv;
                    let w = if counts { 1.0 / var } else { 0.0 };
                    *w_sum += w;
                    *we_sum += w * (f32::from(v) - p.offset - d.scale * s) * p.inv_factor;
                }
            }
        }
    }
    let mut counts = (0, 0);
    for (j, ((r, var), (&w, &we))) in radiance
        .iter_mut()
        .zip(variance.iter_mut())
        .zip(weights.iter().zip(weighted.iter()))
        .enumerate()
    {
        if w > 0.0 {
            *r = we / w;
            *var = 1.0 / w;
            continue;
        }
        let i = start + j;
        let unsaturated = plans.iter().rposition(|p| i32::from(p.values[i]) < p.hi);
        let (value, value_variance, fallback) = match unsaturated {
            Some(k) => {
                let x = plans[k].estimate(i);
                (x, plans[k].variance(x, i), Fallback::Unexposed)
            }
            None => (plans[0].estimate(i), f32::INFINITY, Fallback::Saturated),
        };
        *r = value;
        *var = value_variance;
        flag(flags, j, fallback, &mut counts);
    }
    counts
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    use super::*;
    use crate::hdr::dark::MasterDark;
    use crate::hdr::test_sensor::{RawSensor, flat_scene, log_scene, normal};

    fn options(sensor: &RawSensor) -> RawMergeOptions {
        RawMergeOptions {
            noise: sensor.noise,
            high: DEFAULT_HIGH,
            low: DEFAULT_LOW,
        }
    }

    /// Frames of `scene` at `exposures` (ISO 100), noise keyed by `sequence`.
    fn bracket(
        sensor: &RawSensor,
        scene: &[f64],
        exposures: &[f64],
        sequence: u64,
    ) -> Vec<Vec<u16>> {
        exposures
            .iter()
            .enumerate()
            .map(|(k, &t)| sensor.expose(scene, t, 100, sequence * 100 + k as u64))
            .collect()
    }

    fn raw<'a>(
        sensor: &RawSensor,
        data: &'a [Vec<u16>],
        exposures: &[f64],
    ) -> Vec<RawExposure<'a>> {
        data.iter()
            .zip(exposures)
            .map(|(d, &t)| RawExposure {
                frame: sensor.frame(d, t, 100),
                dark: None,
            })
            .collect()
    }

    /// Seven exposures two stops apart, 1/4000 s to 1.024 s: 4096× between the ends.
    fn exposures() -> Vec<f64> {
        (0..7).map(|k| 2.5e-4 * 4f64.powi(k)).collect()
    }

    #[test]
    fn scene_spanning_1e5_is_recovered_with_highlights_unclipped() {
        let sensor = RawSensor::new(64, 64, 11);
        // 400 to 4·10⁷ DN/s: 330 DN in the longest frame, 0.62 of the range in the shortest.
        let scene = log_scene(64, 64, 400.0, 4.0e7, 3);
        let t = exposures();
        let data = bracket(&sensor, &scene, &t, 1);
        let merged = merge_raw(&raw(&sensor, &data, &t), &options(&sensor)).unwrap();
        assert_eq!((merged.saturated, merged.unexposed), (0, 0));
        let values = merged.radiance.pixels.as_flattened();
        let floor = sensor.noise.read_noise_e / sensor.noise.electrons_per_dn_iso100 / 1.024;
        let mut errors: Vec<f64> = scene
            .iter()
            .enumerate()
            .filter(|&(i, &e)| e >= 10.0 * floor && sensor.dark_rate(i) < 1.0)
            .map(|(i, &e)| (f64::from(values[i]) / e - 1.0).abs())
            .collect();
        errors.sort_by(f64::total_cmp);
        let median = errors[errors.len() / 2];
        assert!(median <= 0.01, "median relative error {median}");
        // The brightest values are measured, not clipped at the shortest frame's saturation.
        let brightest = (0..scene.len())
            .max_by(|&a, &b| scene[a].total_cmp(&scene[b]))
            .unwrap();
        assert!((f64::from(values[brightest]) / scene[brightest] - 1.0).abs() < 0.01);
    }

    #[test]
    fn variance_layer_matches_the_spread_over_noise_realisations() {
        let (w, h) = (32u32, 16u32);
        let sensor = RawSensor::new(w, h, 12);
        // 16 levels, one per row pair, from 100 to 3·10⁷ DN/s: every frame hand-over is crossed.
        let mut scene = Vec::new();
        for y in 0..h {
            let level =
                100.0 * (3.0e5f64).powf(f64::from(y / 2) / 7.0) * (1.0 + f64::from(y % 2) * 0.37);
            scene.extend(std::iter::repeat_n(level, w as usize * 3));
        }
        let t = exposures();
        let runs = 200;
        let n = scene.len();
        let (mut sum, mut sum2, mut predicted) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for run in 0..runs {
            let data = bracket(&sensor, &scene, &t, run + 10);
            let merged = merge_raw(&raw(&sensor, &data, &t), &options(&sensor)).unwrap();
            let (r, v) = (
                merged.radiance.pixels.as_flattened(),
                merged.variance.pixels.as_flattened(),
            );
            for i in 0..n {
                sum[i] += f64::from(r[i]);
                sum2[i] += f64::from(r[i]).powi(2);
                predicted[i] += f64::from(v[i]) / runs as f64;
            }
        }
        for y in 0..h as usize {
            let (mut empirical, mut model) = (0.0, 0.0);
            for i in (y * w as usize * 3..(y + 1) * w as usize * 3)
                .filter(|&i| sensor.dark_rate(i) < 1.0)
            {
                let mean = sum[i] / runs as f64;
                empirical +=
                    (sum2[i] / runs as f64 - mean * mean) * runs as f64 / (runs - 1) as f64;
                model += predicted[i];
            }
            let ratio = empirical / model;
            assert!(
                (ratio - 1.0).abs() < 0.2,
                "row {y} ({} DN/s): empirical/model variance {ratio}",
                scene[y * w as usize * 3]
            );
        }
    }

    #[test]
    fn values_at_and_near_saturation_carry_no_weight() {
        let sensor = RawSensor::new(32, 32, 13);
        let scene = log_scene(32, 32, 1.0e4, 1.0e7, 4);
        let t = exposures();
        let data = bracket(&sensor, &scene, &t, 2);
        let reference = merge_raw(&raw(&sensor, &data, &t), &options(&sensor)).unwrap();
        // Anything at or above 0.92 of the range may be replaced by any other such value.
        let threshold = (sensor.black + 0.92 * (sensor.white - sensor.black)).ceil() as u16;
        let mut rng = Pcg64::seed_from_u64(9);
        let mut changed = 0;
        let scrambled: Vec<Vec<u16>> = data
            .iter()
            .map(|d| {
                d.iter()
                    .map(|&v| {
                        if v >= threshold {
                            changed += 1;
                            let span = f64::from(16_383 - threshold);
                            threshold + (normal(&mut rng).abs().min(3.0) / 3.0 * span) as u16
                        } else {
                            v
                        }
                    })
                    .collect()
            })
            .collect();
        assert!(changed > 1000);
        let merged = merge_raw(&raw(&sensor, &scrambled, &t), &options(&sensor)).unwrap();
        assert_eq!(merged, reference);
    }

    #[test]
    fn saturated_everywhere_is_flagged_with_a_lower_bound() {
        let sensor = RawSensor::new(8, 8, 14);
        let mut scene = flat_scene(8, 8, 2.0e3);
        scene[0..3].copy_from_slice(&[1.0e9; 3]);
        scene[3] = 0.5;
        let t = [0.01, 0.1];
        let data = bracket(&sensor, &scene, &t, 3);
        let merged = merge_raw(&raw(&sensor, &data, &t), &options(&sensor)).unwrap();
        assert!((0..3).all(|c| merged.is_saturated(0, 0, c)));
        assert!(merged.is_unexposed(1, 0, 0) && !merged.is_saturated(1, 0, 0));
        assert_eq!((merged.saturated, merged.unexposed), (3, 1));
        let bound = (sensor.white - sensor.black) / 0.01;
        let got = f64::from(merged.radiance.get(0, 0)[1]);
        assert!((got / bound - 1.0).abs() < 1e-3 && got < 1.0e9);
        assert_eq!(merged.variance.get(0, 0)[1], f32::INFINITY);
        assert!(merged.variance.get(1, 0)[0].is_finite());
        assert!((f64::from(merged.radiance.get(4, 4)[2]) / 2.0e3 - 1.0).abs() < 0.05);
    }

    #[test]
    fn matched_darks_remove_hot_pixels_from_the_merge() {
        let sensor = RawSensor::new(48, 32, 15);
        let scene = log_scene(48, 32, 50.0, 500.0, 5);
        let t = [1.0, 4.0];
        let darks: Vec<Vec<u16>> = (0..5).map(|k| sensor.dark(4.0, 100, 900 + k)).collect();
        let dark_frames: Vec<_> = darks.iter().map(|d| sensor.frame(d, 4.0, 100)).collect();
        let master = MasterDark::from_frames(&dark_frames).unwrap();
        let data = bracket(&sensor, &scene, &t, 4);
        let mut exposures = raw(&sensor, &data, &t);
        let without = merge_raw(&exposures, &options(&sensor)).unwrap();
        exposures[0].dark = Some(DarkMatch::scaled(&master, 1.0).unwrap());
        exposures[1].dark = Some(DarkMatch::exact(&master));
        let with = merge_raw(&exposures, &options(&sensor)).unwrap();
        let (a, b) = (
            without.radiance.pixels.as_flattened(),
            with.radiance.pixels.as_flattened(),
        );
        let v = with.variance.pixels.as_flattened();
        let mut worst = 0.0f64;
        for &(i, _) in &sensor.hot {
            // Uncorrected, a hot value reads 100–3000 e⁻/s too bright: 37 DN/s or more.
            assert!(f64::from(a[i]) - scene[i] > 30.0, "hot value {i} not hot");
            worst = worst.max((f64::from(b[i]) - scene[i]).abs() / f64::from(v[i]).sqrt());
        }
        assert!(worst < 4.5, "worst hot value after the dark {worst} σ");
        let small = MasterDark {
            width: 2,
            ..master.clone()
        };
        exposures[1].dark = Some(DarkMatch::exact(&small));
        assert!(matches!(
            merge_raw(&exposures, &options(&sensor)),
            Err(HdrError::DarkSize { index: 1, .. })
        ));
    }

    #[test]
    fn bad_brackets_are_refused() {
        let sensor = RawSensor::new(4, 4, 16);
        let data = bracket(&sensor, &flat_scene(4, 4, 10.0), &[1.0], 5);
        let exposures = raw(&sensor, &data, &[1.0]);
        assert_eq!(merge_raw(&[], &options(&sensor)), Err(HdrError::Empty));
        let bytes = [0u8; 48];
        let mut eight = exposures[0];
        eight.frame.values = crate::hdr::FrameValues::U8(&bytes);
        assert!(matches!(
            merge_raw(&[eight], &options(&sensor)),
            Err(HdrError::Format { .. })
        ));
        let bad = RawMergeOptions {
            high: 1.5,
            ..options(&sensor)
        };
        assert_eq!(
            merge_raw(&exposures, &bad).unwrap_err().to_string(),
            "high threshold 1.5 is out of range: in (0, 1]"
        );
    }
}
