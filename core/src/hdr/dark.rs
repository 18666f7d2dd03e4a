//! Master darks (seed 4.6): a robust per-value statistic of N capped frames of one exposure, ISO
//! and temperature, with a per-value noise estimate; the hot pixels it reveals; its match to a
//! light frame (exact, or scaled by exposure time since dark current grows with it); subtraction.

use rayon::prelude::*;

use super::error::{HdrError, check_parameter};
use super::frames::{ExposureFrame, check_frames, u16_values};
use super::noise::{clipped_variance, median};

/// Up to this many frames the master is the per-value median; above it a sigma-clipped mean.
pub const MEDIAN_MAX_FRAMES: usize = 5;
/// Values further than this many robust σ from the median are dropped from the clipped mean.
pub const CLIP_SIGMA: f64 = 3.0;
/// Most values a frame-wide statistic looks at (an even stride over the frame).
const FRAME_SAMPLES: usize = 1 << 20;

/// Variance of the median of n normal values over that of their mean, n ≤ 5 (1 for n ≤ 2).
const MEDIAN_EFFICIENCY: [f64; 6] = [1.0, 1.0, 1.0, 1.35, 1.19, 1.43];

/// The dark signal of one (exposure, ISO, temperature), in DN above black.
#[derive(Debug, Clone, PartialEq)]
pub struct MasterDark {
    pub width: u32,
    pub height: u32,
    pub exposure_s: f64,
    pub iso: u32,
    /// Mean of the frames' temperatures, where they report one.
    pub temperature_c: Option<f64>,
    pub frame_count: usize,
    /// Dark signal above black per value (pixel · 3 + channel), DN.
    pub signal: Vec<f32>,
    /// Variance of `signal` as an estimate of the true dark signal, DN².
    pub variance: Vec<f32>,
    /// σ of one dark frame's noise per channel, DN, hot values left out: the scale hot pixels
    /// are judged on. With one frame it is the spread over the frame.
    pub noise_sigma: [f64; 3],
}

/// How a master combines its frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DarkStatistic {
    /// Per-value median (up to `MEDIAN_MAX_FRAMES` frames).
    Median,
    /// Mean of the values within `CLIP_SIGMA` robust σ of the median.
    ClippedMean,
}

impl DarkStatistic {
    /// The statistic `MasterDark::from_frames` uses for `frames` frames.
    pub fn for_frames(frames: usize) -> Self {
        if frames <= MEDIAN_MAX_FRAMES {
            Self::Median
        } else {
            Self::ClippedMean
        }
    }
}

/// A value whose dark signal stands out from its channel's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HotPixel {
    pub x: u32,
    pub y: u32,
    pub channel: usize,
    /// Dark signal above the channel's median, DN.
    pub excess_dn: f64,
}

impl MasterDark {
    /// Combine dark frames of equal size, exposure and ISO: the per-value median for up to
    /// `MEDIAN_MAX_FRAMES` frames, else the mean of values within `CLIP_SIGMA` robust σ of it.
    pub fn from_frames(frames: &[ExposureFrame<'_>]) -> Result<Self, HdrError> {
        let (width, height) = check_frames(frames)?;
        let first = frames[0];
        let mut data = Vec::with_capacity(frames.len());
        for (index, frame) in frames.iter().enumerate() {
            if (frame.exposure_s / first.exposure_s - 1.0).abs() > 1e-6 || frame.iso != first.iso {
                return Err(HdrError::DarkSettings {
                    index,
                    exposure_s: frame.exposure_s,
                    iso: frame.iso,
                    first_exposure_s: first.exposure_s,
                    first_iso: first.iso,
                });
            }
            data.push((u16_values(frame, index)?, frame.black_level as f32));
        }
        let n = frames.len();
        let count = first.value_count();
        let row = width as usize * 3;
        let mut signal = vec![0f32; count];
        let mut variance = vec![0f32; count];
        signal
            .par_chunks_mut(row)
            .zip(variance.par_chunks_mut(row))
            .enumerate()
            .for_each_init(
                || Vec::with_capacity(n),
                |values, (y, (signal_row, variance_row))| {
                    for (x, (s, v)) in signal_row.iter_mut().zip(variance_row).enumerate() {
                        let i = y * row + x;
                        values.clear();
                        values.extend(data.iter().map(|(d, black)| f32::from(d[i]) - black));
                        (*s, *v) = robust_value(values);
                    }
                },
            );
        let temperatures: Vec<f64> = frames.iter().filter_map(|f| f.temperature_c).collect();
        let temperature_c = (!temperatures.is_empty())
            .then(|| temperatures.iter().sum::<f64>() / temperatures.len() as f64);
        let noise_sigma = std::array::from_fn(|c| {
            if n >= 2 {
                // One frame's variance from each estimate's; hot values (far above the median)
                // left out of the mean.
                let per_frame: Vec<f64> = channel_samples(&variance, c)
                    .into_iter()
                    .map(|v| v * n as f64 / efficiency(n))
                    .collect();
                let limit = 10.0 * median(&mut per_frame.clone()) + 1.0;
                let kept: Vec<f64> = per_frame.into_iter().filter(|&v| v <= limit).collect();
                (kept.iter().sum::<f64>() / kept.len().max(1) as f64).sqrt()
            } else {
                clipped_variance(&channel_samples(&signal, c)).sqrt()
            }
        });
        if n == 1 {
            variance
                .par_chunks_mut(3)
                .for_each(|p| p.copy_from_slice(&noise_sigma.map(|s| (s * s) as f32)));
        }
        Ok(Self {
            width,
            height,
            exposure_s: first.exposure_s,
            iso: first.iso,
            temperature_c,
            frame_count: n,
            signal,
            variance,
            noise_sigma,
        })
    }

    /// Values whose dark signal exceeds their channel's median by more than `k` · `noise_sigma`,
    /// row-major.
    pub fn hot_pixels(&self, k: f64) -> Vec<HotPixel> {
        let typical: [f64; 3] = std::array::from_fn(|c| {
            let mut v = channel_samples(&self.signal, c);
            median(&mut v)
        });
        let width = self.width as usize;
        self.signal
            .iter()
            .enumerate()
            .filter_map(|(i, &s)| {
                let channel = i % 3;
                let excess_dn = f64::from(s) - typical[channel];
                (excess_dn > k * self.noise_sigma[channel]).then(|| HotPixel {
                    x: (i / 3 % width) as u32,
                    y: (i / 3 / width) as u32,
                    channel,
                    excess_dn,
                })
            })
            .collect()
    }
}

/// Variance of the master's statistic over n frames, in units of one frame's variance over n.
fn efficiency(n: usize) -> f64 {
    MEDIAN_EFFICIENCY.get(n).copied().unwrap_or(1.0)
}

/// The robust value of one dark value's frames and the variance of that estimate: the median
/// (n ≤ `MEDIAN_MAX_FRAMES`) or the sigma-clipped mean; the variance is 0 for one frame.
/// Reorders `values`.
fn robust_value(values: &mut [f32]) -> (f32, f32) {
    let n = values.len();
    let variance_of = |v: &[f32]| -> f32 {
        if v.len() < 2 {
            return 0.0;
        }
        let mean = v.iter().sum::<f32>() / v.len() as f32;
        v.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / (v.len() - 1) as f32
    };
    values.sort_unstable_by(f32::total_cmp);
    let centre = if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    };
    if n <= MEDIAN_MAX_FRAMES {
        return (
            centre,
            variance_of(values) * efficiency(n) as f32 / n as f32,
        );
    }
    let mut deviations: Vec<f32> = values.iter().map(|v| (v - centre).abs()).collect();
    deviations.sort_unstable_by(f32::total_cmp);
    // A robust σ of at least 1 DN: quantised values of a quiet pixel often have a MAD of 0.
    let sigma = (1.4826 * deviations[n / 2]).max(1.0);
    let limit = CLIP_SIGMA as f32 * sigma + 0.5;
    let kept: Vec<f32> = values
        .iter()
        .copied()
        .filter(|v| (v - centre).abs() <= limit)
        .collect();
    let mean = kept.iter().sum::<f32>() / kept.len() as f32;
    (mean, variance_of(&kept) / kept.len() as f32)
}

/// Up to `FRAME_SAMPLES` values of channel `c`, evenly strided over the frame, as f64.
fn channel_samples(values: &[f32], c: usize) -> Vec<f64> {
    let pixels = values.len() / 3;
    let stride = (pixels / FRAME_SAMPLES).max(1);
    (0..pixels)
        .step_by(stride)
        .map(|p| f64::from(values[p * 3 + c]))
        .collect()
}

/// How a master dark was matched to a light frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DarkMatchKind {
    /// Taken at the frame's exposure, ISO and temperature.
    Exact,
    /// Taken at another exposure and scaled by the exposure ratio.
    Scaled,
}

/// A master dark as it applies to one light frame: its signal times `scale`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DarkMatch<'a> {
    pub master: &'a MasterDark,
    pub scale: f64,
    pub kind: DarkMatchKind,
}

impl<'a> DarkMatch<'a> {
    /// The master as it is, for a frame of its own exposure.
    pub fn exact(master: &'a MasterDark) -> Self {
        Self {
            master,
            scale: 1.0,
            kind: DarkMatchKind::Exact,
        }
    }

    /// The master scaled to `exposure_s`: dark current is proportional to exposure time.
    pub fn scaled(master: &'a MasterDark, exposure_s: f64) -> Result<Self, HdrError> {
        check_parameter("exposure (s)", exposure_s, "a positive number", |v| v > 0.0)?;
        Ok(Self {
            master,
            scale: exposure_s / master.exposure_s,
            kind: DarkMatchKind::Scaled,
        })
    }

    /// Dark signal of value `i` in the light frame, DN.
    pub fn signal_dn(&self, i: usize) -> f64 {
        self.scale * f64::from(self.master.signal[i])
    }

    /// Variance of `signal_dn(i)`, DN².
    pub fn variance_dn2(&self, i: usize) -> f64 {
        self.scale * self.scale * f64::from(self.master.variance[i])
    }

    /// `Err(DarkSize)` unless the master fits `frame`; `index` names the frame.
    pub fn check(&self, frame: &ExposureFrame<'_>, index: usize) -> Result<(), HdrError> {
        if (self.master.width, self.master.height) == (frame.width, frame.height) {
            Ok(())
        } else {
            Err(HdrError::DarkSize {
                index,
                width: self.master.width,
                height: self.master.height,
                frame_width: frame.width,
                frame_height: frame.height,
            })
        }
    }
}

/// Light signal of a RAW frame after dark subtraction: value − black − dark, DN per value.
pub fn subtract(frame: &ExposureFrame<'_>, dark: &DarkMatch<'_>) -> Result<Vec<f32>, HdrError> {
    frame.validate(0)?;
    dark.check(frame, 0)?;
    let values = u16_values(frame, 0)?;
    let (black, scale) = (frame.black_level as f32, dark.scale as f32);
    Ok(values
        .par_iter()
        .zip(&dark.master.signal)
        .map(|(&v, &d)| f32::from(v) - black - scale * d)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hdr::test_sensor::{RawSensor, flat_scene};

    const W: u32 = 96;
    const H: u32 = 64;

    fn master(sensor: &RawSensor, exposure_s: f64, n: usize, first_sequence: u64) -> MasterDark {
        let darks: Vec<Vec<u16>> = (0..n as u64)
            .map(|k| sensor.dark(exposure_s, 100, first_sequence + k))
            .collect();
        let frames: Vec<_> = darks
            .iter()
            .map(|d| sensor.frame(d, exposure_s, 100))
            .collect();
        MasterDark::from_frames(&frames).unwrap()
    }

    #[test]
    fn hot_pixels_are_found_and_only_they() {
        let sensor = RawSensor::new(W, H, 1);
        let m = master(&sensor, 2.0, 5, 100);
        let g = sensor.noise.electrons_per_dn(100);
        // One frame's dark noise: read noise and the shot noise of 1 e⁻, plus rounding.
        let sigma = ((9.0 + 1.0) / (g * g) + 1.0 / 12.0f64).sqrt();
        for c in 0..3 {
            assert!(
                (m.noise_sigma[c] / sigma - 1.0).abs() < 0.1,
                "σ {} vs {sigma}",
                m.noise_sigma[c]
            );
        }
        let found: Vec<usize> = m
            .hot_pixels(6.0)
            .iter()
            .map(|h| (h.y as usize * W as usize + h.x as usize) * 3 + h.channel)
            .collect();
        let truth: Vec<usize> = sensor.hot.iter().map(|h| h.0).collect();
        // The dimmest hot value holds 200 e⁻ = 73 DN at 2 s, far above 6σ ≈ 7 DN.
        assert_eq!(found, truth);
    }

    /// Σ error² / Σ stated variance over ordinary values, and the worst hot value's error in
    /// units of its model σ (`hot_sigma(index)`).
    fn error_ratios(
        sensor: &RawSensor,
        errors: impl Iterator<Item = (usize, f64, f64)>,
        hot_sigma: impl Fn(usize) -> f64,
    ) -> (f64, f64) {
        let (mut e2, mut v, mut worst) = (0.0, 0.0, 0.0f64);
        for (i, error, variance) in errors {
            if sensor.hot.binary_search_by_key(&i, |h| h.0).is_ok() {
                worst = worst.max(error.abs() / hot_sigma(i));
            } else {
                e2 += error * error;
                v += variance;
            }
        }
        (e2 / v, worst)
    }

    #[test]
    fn median_and_clipped_mean_estimate_the_dark_signal() {
        let sensor = RawSensor::new(W, H, 2);
        let g = sensor.noise.electrons_per_dn(100);
        for n in [1usize, 3, 5, 9] {
            let m = master(&sensor, 4.0, n, 10 * n as u64);
            assert_eq!(m.frame_count, n);
            let truth = |i: usize| sensor.dark_rate(i) * 4.0 / g;
            let (ratio, worst) = error_ratios(
                &sensor,
                m.signal
                    .iter()
                    .enumerate()
                    .map(|(i, &s)| (i, f64::from(s) - truth(i), f64::from(m.variance[i]))),
                |i| (sensor.noise.variance_dn(truth(i), 100) * efficiency(n) / n as f64).sqrt(),
            );
            // The variance layer describes the master's error; hot values obey their shot noise.
            assert!(
                (ratio - 1.0).abs() < 0.15,
                "n = {n}: error²/variance {ratio}"
            );
            assert!(worst < 5.0, "n = {n}: worst hot value {worst} σ");
        }
    }

    #[test]
    fn clipped_mean_drops_an_outlier_frame() {
        let sensor = RawSensor::new(W, H, 3);
        let mut darks: Vec<Vec<u16>> = (0..8).map(|k| sensor.dark(1.0, 100, k)).collect();
        // A cosmic-ray track in one frame.
        for v in &mut darks[3][300..330] {
            *v = 9000;
        }
        let frames: Vec<_> = darks.iter().map(|d| sensor.frame(d, 1.0, 100)).collect();
        let m = MasterDark::from_frames(&frames).unwrap();
        let g = sensor.noise.electrons_per_dn(100);
        for i in 300..330 {
            let truth = sensor.dark_rate(i) / g;
            assert!((f64::from(m.signal[i]) - truth).abs() < 4.0, "value {i}");
        }
    }

    #[test]
    fn subtraction_removes_hot_pixels_to_within_3_sigma() {
        let sensor = RawSensor::new(W, H, 4);
        let m = master(&sensor, 2.0, 5, 200);
        let scene = flat_scene(W, H, 400.0);
        let light = sensor.expose(&scene, 2.0, 100, 7);
        let frame = sensor.frame(&light, 2.0, 100);
        let cleaned = subtract(&frame, &DarkMatch::exact(&m)).unwrap();
        let g = sensor.noise.electrons_per_dn(100);
        let (mut within, mut worst) = (0, 0.0f64);
        for &(i, _) in &sensor.hot {
            let expected = 400.0 * 2.0 + sensor.noise.dark_current_e_s * 2.0 / g;
            let sigma = (sensor
                .noise
                .variance_dn(sensor.mean_dn(400.0, i, 2.0, 100), 100)
                + f64::from(m.variance[i]))
            .sqrt();
            let z = (f64::from(cleaned[i]) - expected).abs() / sigma;
            within += usize::from(z <= 3.0);
            worst = worst.max(z);
            // Before subtraction the hot value stands 200–6000 e⁻ above the light.
            let raw = f64::from(light[i]) - sensor.black - expected;
            assert!(raw > 3.0 * sigma);
        }
        assert!(within as f64 >= 0.98 * sensor.hot.len() as f64);
        assert!(worst < 4.5, "worst hot residual {worst} σ");
    }

    #[test]
    fn scaled_master_matches_a_true_dark_at_another_exposure() {
        let sensor = RawSensor::new(W, H, 5);
        let short = master(&sensor, 1.0, 9, 300);
        let long = master(&sensor, 4.0, 9, 400);
        let scaled = DarkMatch::scaled(&short, 4.0).unwrap();
        assert_eq!(scaled.kind, DarkMatchKind::Scaled);
        assert!((scaled.scale - 4.0).abs() < 1e-12);
        let g = sensor.noise.electrons_per_dn(100);
        let (ratio, worst) = error_ratios(
            &sensor,
            (0..long.signal.len()).map(|i| {
                (
                    i,
                    scaled.signal_dn(i) - f64::from(long.signal[i]),
                    scaled.variance_dn2(i) + f64::from(long.variance[i]),
                )
            }),
            |i| {
                let at = |t: f64| sensor.noise.variance_dn(sensor.dark_rate(i) * t / g, 100) / 9.0;
                (16.0 * at(1.0) + at(4.0)).sqrt()
            },
        );
        assert!((ratio - 1.0).abs() < 0.15, "error²/variance {ratio}");
        assert!(worst < 5.0, "worst hot value {worst} σ");
    }

    #[test]
    fn mismatched_darks_are_refused() {
        let sensor = RawSensor::new(W, H, 6);
        let (a, b) = (sensor.dark(1.0, 100, 0), sensor.dark(2.0, 100, 1));
        let err =
            MasterDark::from_frames(&[sensor.frame(&a, 1.0, 100), sensor.frame(&b, 2.0, 100)])
                .unwrap_err();
        assert_eq!(
            err.to_string(),
            "dark frame 1 was taken at 2 s, iso 100; frame 0 at 1 s, iso 100"
        );
        let m = master(&sensor, 1.0, 1, 5);
        let small = RawSensor::new(8, 8, 6);
        let light = small.dark(1.0, 100, 0);
        assert!(matches!(
            subtract(&small.frame(&light, 1.0, 100), &DarkMatch::exact(&m)),
            Err(HdrError::DarkSize { .. })
        ));
    }
}
