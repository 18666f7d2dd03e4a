//! Merging a bracket of 8-bit frames through a recovered response curve: each byte linearised,
//! divided by exposure · ISO/100, and averaged with inverse-variance weights from the curve's
//! slope (rounding plus a stated byte noise), exactly zero at and near saturation and near black.
//! No dark subtraction: 8-bit values are not linear in the dark signal.

use super::error::{HdrError, check_parameter};
use super::frames::{ExposureFrame, check_frames, u8_values};
use super::merged::{Fallback, MergedHdr, flag, merge_rows};
use super::response::ResponseCurve;

/// Bytes at or below this fraction of the range carry no weight.
pub const DEFAULT_LOW_BYTES: f64 = 0.02;

/// Settings of an 8-bit merge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveMergeOptions {
    /// Saturation threshold as a fraction of white − black, in (low, 1]; bytes at white never
    /// count.
    pub high: f64,
    /// Under-exposure threshold as a fraction of white − black, in [0, high).
    pub low: f64,
    /// RMS noise of a byte before rounding, in byte levels (rounding adds 1/12).
    pub byte_noise: f64,
}

/// Per-frame constants: which bytes count (lo < z < hi), and exposure · ISO/100.
struct Plan<'a> {
    values: &'a [u8],
    lo: u8,
    hi: u8,
    factor: f32,
}

/// Merge 8-bit frames of one scene into radiance (curve exposure per second at ISO 100) and its
/// variance. Values no frame measures are flagged as in the RAW merge.
pub fn merge_curve(
    frames: &[ExposureFrame<'_>],
    curve: &ResponseCurve,
    options: &CurveMergeOptions,
) -> Result<MergedHdr, HdrError> {
    check_parameter("high threshold", options.high, "in (0, 1]", |v| {
        v > 0.0 && v <= 1.0
    })?;
    check_parameter("low threshold", options.low, "in [0, high)", |v| {
        v >= 0.0 && v < options.high
    })?;
    check_parameter("byte noise", options.byte_noise, "zero or more", |v| {
        v >= 0.0
    })?;
    let (width, height) = check_frames(frames)?;
    let mut plans = Vec::with_capacity(frames.len());
    for (index, frame) in frames.iter().enumerate() {
        let values = u8_values(frame, index)?;
        let (black, white) = (frame.black_level, frame.white_level.min(255.0));
        let range = white - black;
        plans.push(Plan {
            values,
            lo: (black + options.low * range).floor().clamp(0.0, 255.0) as u8,
            hi: (black + options.high * range)
                .ceil()
                .min(white)
                .clamp(0.0, 255.0) as u8,
            factor: frame.exposure_factor() as f32,
        });
    }
    plans.sort_by(|a, b| a.factor.total_cmp(&b.factor));
    let linear: [[f32; 256]; 3] =
        std::array::from_fn(|c| std::array::from_fn(|z| curve.linearise(c, z as u8) as f32));
    // 1 / variance of the linearised byte: (slope² · (byte noise² + 1/12))⁻¹.
    let noise2 = options.byte_noise.powi(2) + 1.0 / 12.0;
    let precision: [[f32; 256]; 3] = std::array::from_fn(|c| {
        std::array::from_fn(|z| {
            let x = |k: usize| curve.linearise(c, k as u8);
            let slope = (x((z + 1).min(255)) - x(z.saturating_sub(1)))
                / ((z + 1).min(255) - z.saturating_sub(1)) as f64;
            let slope = slope.max(1e-3 * x(z));
            (1.0 / (slope * slope * noise2)) as f32
        })
    });
    // Per frame, channel and byte: the estimate x/t has variance 1/(precision · t²); its
    // weight and weight · estimate, both 0 where the byte does not count.
    let terms: Vec<[[[f32; 2]; 256]; 3]> = plans
        .iter()
        .map(|p| {
            std::array::from_fn(|c| {
                std::array::from_fn(|z| {
                    if z > usize::from(p.lo) && z < usize::from(p.hi) {
                        let w = precision[c][z] * p.factor * p.factor;
                        [w, w * linear[c][z] / p.factor]
                    } else {
                        [0.0, 0.0]
                    }
                })
            })
        })
        .collect();
    let n = width as usize * 3;
    Ok(merge_rows(
        width,
        height,
        || Vec::with_capacity(plans.len()),
        |rows: &mut Vec<&[u8]>, y, radiance, variance, flags| {
            let start = y * n;
            rows.clear();
            rows.extend(plans.iter().map(|p| &p.values[start..start + n]));
            let mut counts = (0, 0);
            for (j, (r, v)) in radiance.iter_mut().zip(variance.iter_mut()).enumerate() {
                let c = j % 3;
                let (mut w_sum, mut we_sum) = (0.0f32, 0.0f32);
                for (row, t) in rows.iter().zip(&terms) {
                    let [w, we] = t[c][usize::from(row[j])];
                    w_sum += w;
                    we_sum += we;
                }
                if w_sum > 0.0 {
                    *r = we_sum / w_sum;
                    *v = 1.0 / w_sum;
                    continue;
                }
                let estimate = |k: usize| {
                    let z = usize::from(rows[k][j]);
                    let t = plans[k].factor;
                    (linear[c][z] / t, 1.0 / (precision[c][z] * t * t))
                };
                let (value, value_variance, fallback) =
                    match (0..plans.len()).rposition(|k| rows[k][j] < plans[k].hi) {
                        Some(k) => {
                            let (x, var) = estimate(k);
                            (x, var, Fallback::Unexposed)
                        }
                        None => (estimate(0).0, f32::INFINITY, Fallback::Saturated),
                    };
                *r = value;
                *v = value_variance;
                flag(flags, j, fallback, &mut counts);
            }
            counts
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hdr::response::REFERENCE_BYTE;
    use crate::hdr::test_sensor::{byte_frame, expose_bytes, inverse_curve, log_scene};

    /// The true curve as a table, normalised to exposure 1 at byte 128.
    fn true_curve() -> ResponseCurve {
        let reference = inverse_curve(f64::from(REFERENCE_BYTE) / 255.0).ln();
        let table = std::array::from_fn(|_| {
            std::array::from_fn(|z| inverse_curve((z as f64).max(0.25) / 255.0).ln() - reference)
        });
        ResponseCurve::from_log_exposure(table).unwrap()
    }

    fn options() -> CurveMergeOptions {
        CurveMergeOptions {
            high: 0.92,
            low: DEFAULT_LOW_BYTES,
            byte_noise: 0.5,
        }
    }

    #[test]
    fn bracket_through_the_curve_recovers_radiance() {
        let scene = log_scene(64, 64, 0.5, 50.0, 8);
        let exposures: Vec<f64> = (0..7).map(|k| 0.01 * 2f64.powi(k)).collect();
        let data: Vec<Vec<u8>> = exposures
            .iter()
            .enumerate()
            .map(|(k, &t)| expose_bytes(&scene, t, 50 + k as u64))
            .collect();
        let frames: Vec<_> = data
            .iter()
            .zip(&exposures)
            .map(|(d, &t)| byte_frame(64, 64, d, t))
            .collect();
        let merged = merge_curve(&frames, &true_curve(), &options()).unwrap();
        assert_eq!((merged.saturated, merged.unexposed), (0, 0));
        // Curve units: exposure 1 at byte 128, i.e. x(128/255) in normalised exposure.
        let unit = inverse_curve(f64::from(REFERENCE_BYTE) / 255.0);
        let mut errors: Vec<f64> = merged
            .radiance
            .pixels
            .as_flattened()
            .iter()
            .zip(&scene)
            .map(|(&r, &truth)| (f64::from(r) * unit / truth - 1.0).abs())
            .collect();
        errors.sort_by(f64::total_cmp);
        let median = errors[errors.len() / 2];
        let p99 = errors[errors.len() * 99 / 100];
        assert!(median < 0.01, "median relative error {median}");
        assert!(p99 < 0.05, "99th percentile {p99}");
    }

    #[test]
    fn saturated_bytes_carry_no_weight() {
        // Bytes from 235 (0.92 of the range, rounded up) carry no weight: replacing one by 255
        // changes nothing. Pixel 1 is saturated (green) and under-exposed (blue) in both frames.
        let short = [141u8, 141, 141, 141, 255, 2];
        let mut long = [200u8, 200, 200, 245, 255, 5];
        let merge = |long: &[u8]| {
            let frames = [byte_frame(2, 1, &short, 0.1), byte_frame(2, 1, long, 1.0)];
            merge_curve(&frames, &true_curve(), &options()).unwrap()
        };
        let before = merge(&long);
        long[3] = 255;
        assert_eq!(merge(&long), before);
        let only_short =
            merge_curve(&[byte_frame(2, 1, &short, 0.1)], &true_curve(), &options()).unwrap();
        assert_eq!(
            before.radiance.get(1, 0)[0],
            only_short.radiance.get(1, 0)[0]
        );
        assert!(before.is_saturated(1, 0, 1) && before.is_unexposed(1, 0, 2));
        assert!(!before.is_saturated(1, 0, 0) && !before.is_unexposed(0, 0, 0));
        assert_eq!((before.saturated, before.unexposed), (1, 1));
        // The saturated value is the short frame's reading, a lower bound.
        let bound = true_curve().linearise(1, 255) / 0.1;
        assert!((f64::from(before.radiance.get(1, 0)[1]) / bound - 1.0).abs() < 1e-6);
    }

    #[test]
    fn raw_frames_are_refused() {
        let raw = [0u16; 6];
        let mut frame = byte_frame(2, 1, &[0; 6], 1.0);
        frame.values = crate::hdr::FrameValues::U16(&raw);
        assert!(matches!(
            merge_curve(&[frame], &true_curve(), &options()),
            Err(HdrError::Format { index: 0, .. })
        ));
    }
}
