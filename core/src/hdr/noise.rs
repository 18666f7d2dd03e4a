//! The sensor's noise model (shot noise from the signal in electrons, read noise, dark current,
//! quantisation) that gives the merge its inverse-variance weights, and its estimate from pairs of
//! flat frames (the photon-transfer line).

use rayon::prelude::*;

use super::error::{HdrError, check_parameter};
use super::frames::{ExposureFrame, check_frames, u16_values};

/// Variance of rounding to whole DN, DN².
pub const QUANTISATION_DN2: f64 = 1.0 / 12.0;

/// Noise parameters of a RAW sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    /// Electrons per DN at ISO 100; it scales with 100/ISO.
    pub electrons_per_dn_iso100: f64,
    /// Read noise, electrons RMS.
    pub read_noise_e: f64,
    /// Mean dark current of ordinary pixels, e⁻/s: subtracted, and counted as shot noise, in
    /// frames merged without a master dark. Zero where unknown.
    pub dark_current_e_s: f64,
}

impl SensorNoise {
    pub fn validate(&self) -> Result<(), HdrError> {
        check_parameter(
            "electrons per dn at iso 100",
            self.electrons_per_dn_iso100,
            "a positive number",
            |v| v > 0.0,
        )?;
        check_parameter(
            "read noise (e⁻)",
            self.read_noise_e,
            "zero or more",
            |v| v >= 0.0,
        )?;
        check_parameter(
            "dark current (e⁻/s)",
            self.dark_current_e_s,
            "zero or more",
            |v| v >= 0.0,
        )
    }

    /// Electrons per DN at `iso`.
    pub fn electrons_per_dn(&self, iso: u32) -> f64 {
        self.electrons_per_dn_iso100 * 100.0 / f64::from(iso.max(1))
    }

    /// Variance (DN²) of one raw value whose mean lies `signal_dn` above black (light and dark
    /// signal together) at `iso`.
    pub fn variance_dn(&self, signal_dn: f64, iso: u32) -> f64 {
        let g = self.electrons_per_dn(iso);
        signal_dn.max(0.0) / g + (self.read_noise_e / g).powi(2) + QUANTISATION_DN2
    }
}

/// Most values one statistic of a flat pair looks at (an even stride over the frame).
const FLAT_SAMPLES: usize = 1 << 20;

/// Estimate the gain and read noise from pairs of frames taken with equal settings of a flat,
/// evenly lit target (and optionally a capped pair): per pair, the mean signal above black
/// against half the variance of the difference, fitted by a line whose slope is 1/gain and
/// whose intercept is (read noise/gain)² + 1/12. Needs at least two signal levels and one ISO;
/// the dark current is left at zero.
pub fn estimate_noise(
    pairs: &[(ExposureFrame<'_>, ExposureFrame<'_>)],
) -> Result<SensorNoise, HdrError> {
    let first = pairs.first().ok_or(HdrError::Empty)?;
    let iso = first.0.iso;
    let mut points = Vec::with_capacity(pairs.len() * 3);
    for (k, (a, b)) in pairs.iter().enumerate() {
        check_frames(&[*a, *b])?;
        let (va, vb) = (u16_values(a, 2 * k)?, u16_values(b, 2 * k + 1)?);
        for frame in [a, b] {
            check_parameter(
                "iso of flat pair",
                f64::from(frame.iso),
                "the same iso in every pair",
                |v| v == f64::from(iso),
            )?;
        }
        let stride = (va.len() / 3 / FLAT_SAMPLES).max(1);
        for c in 0..3 {
            let indices = (0..va.len() / 3).step_by(stride).map(|p| p * 3 + c);
            let mut means: Vec<f64> = indices
                .clone()
                .map(|i| {
                    (f64::from(va[i]) - a.black_level + f64::from(vb[i]) - b.black_level) / 2.0
                })
                .collect();
            let differences: Vec<f64> = indices
                .map(|i| f64::from(va[i]) - f64::from(vb[i]))
                .collect();
            let signal = median(&mut means);
            points.push((signal, clipped_variance(&differences) / 2.0));
        }
    }
    // Weighted by 1/variance²: each point's variance is known to the same relative precision.
    let weights: Vec<f64> = points.iter().map(|p| 1.0 / p.1.max(1e-6).powi(2)).collect();
    let total: f64 = weights.iter().sum();
    let mean_x = points
        .iter()
        .zip(&weights)
        .map(|(p, w)| w * p.0)
        .sum::<f64>()
        / total;
    let mean_y = points
        .iter()
        .zip(&weights)
        .map(|(p, w)| w * p.1)
        .sum::<f64>()
        / total;
    let sxx: f64 = points
        .iter()
        .zip(&weights)
        .map(|(p, w)| w * (p.0 - mean_x).powi(2))
        .sum();
    let sxy: f64 = points
        .iter()
        .zip(&weights)
        .map(|(p, w)| w * (p.0 - mean_x) * (p.1 - mean_y))
        .sum();
    let spread = points.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max)
        - points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    check_parameter(
        "spread of flat-pair signals (dn)",
        spread,
        "pairs at two or more different signal levels",
        |v| v > 1.0,
    )?;
    let slope = sxy / sxx;
    check_parameter(
        "photon-transfer slope (1/dn)",
        slope,
        "positive: brighter flats must be noisier",
        |v| v > 0.0,
    )?;
    let gain = 1.0 / slope;
    let read_dn2 = (mean_y - slope * mean_x - QUANTISATION_DN2).max(0.0);
    Ok(SensorNoise {
        electrons_per_dn_iso100: gain * f64::from(iso) / 100.0,
        read_noise_e: read_dn2.sqrt() * gain,
        dark_current_e_s: 0.0,
    })
}

/// Median of `values` (reorders them); 0 for none.
pub(crate) fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let (len, mid) = (values.len(), values.len() / 2);
    let (below, m, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    let m = *m;
    if len % 2 == 1 {
        m
    } else {
        let lower = below.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lower + m) / 2.0
    }
}

/// Sample variance after dropping values more than 5 robust σ (plus 1 DN) from the median: hot
/// pixels and defects stay out, quantised noise keeps its full width.
pub(crate) fn clipped_variance(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    let centre = median(&mut sorted);
    let mut deviations: Vec<f64> = values.par_iter().map(|v| (v - centre).abs()).collect();
    let limit = 5.0 * (1.4826 * median(&mut deviations) + 1.0);
    let kept: Vec<f64> = values
        .iter()
        .copied()
        .filter(|v| (v - centre).abs() <= limit)
        .collect();
    let n = kept.len() as f64;
    let mean = kept.iter().sum::<f64>() / n;
    kept.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hdr::test_sensor::{RawSensor, flat_scene};

    #[test]
    fn variance_model_adds_shot_read_and_quantisation() {
        let noise = SensorNoise {
            electrons_per_dn_iso100: 2.0,
            read_noise_e: 4.0,
            dark_current_e_s: 0.0,
        };
        // ISO 400: 0.5 e⁻/DN; 100 DN hold 50 e⁻: 50/0.25 + 16/0.25 + 1/12 DN².
        let expected = 200.0 + 64.0 + 1.0 / 12.0;
        assert!((noise.variance_dn(100.0, 400) - expected).abs() < 1e-12);
        assert!(
            SensorNoise {
                read_noise_e: -1.0,
                ..noise
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn flat_pairs_recover_gain_and_read_noise() {
        let sensor = RawSensor::new(96, 96, 7);
        let mut frames = Vec::new();
        for (k, level) in [0.0, 2_000.0, 15_000.0, 50_000.0].into_iter().enumerate() {
            let scene = flat_scene(96, 96, level);
            frames.push((
                sensor.expose(&scene, 0.1, 200, 2 * k as u64),
                sensor.expose(&scene, 0.1, 200, 2 * k as u64 + 1),
            ));
        }
        let pairs: Vec<_> = frames
            .iter()
            .map(|(a, b)| (sensor.frame(a, 0.1, 200), sensor.frame(b, 0.1, 200)))
            .collect();
        let noise = estimate_noise(&pairs).unwrap();
        let gain = noise.electrons_per_dn_iso100 / sensor.noise.electrons_per_dn_iso100;
        // 3 · 9216 values per level: each variance is known to ~1.5 %.
        assert!((gain - 1.0).abs() < 0.02, "gain ratio {gain}");
        let read = noise.read_noise_e / sensor.noise.read_noise_e;
        assert!((read - 1.0).abs() < 0.15, "read noise ratio {read}");
        assert!(estimate_noise(&pairs[1..2]).is_err());
    }
}
