//! Response curves of 8-bit frames (seed 4.7.1): the log exposure of every byte value per
//! channel, and their recovery from a bracket by Debevec–Malik or Robertson, both on a
//! deterministic pixel sample spread over the intensity range.

pub mod debevec;
pub mod robertson;
pub mod samples;

use super::error::HdrError;

/// Byte whose exposure is 1 (log exposure 0): fixes the scale a bracket leaves free.
pub const REFERENCE_BYTE: u8 = 128;

/// Log exposure g(z) = ln X per byte value z and channel, with g(`REFERENCE_BYTE`) = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseCurve {
    log_exposure: [[f64; 256]; 3],
}

impl ResponseCurve {
    /// A curve from its table; every value must be finite.
    pub fn from_log_exposure(log_exposure: [[f64; 256]; 3]) -> Result<Self, HdrError> {
        for (channel, table) in log_exposure.iter().enumerate() {
            if let Some(&value) = table.iter().find(|v| !v.is_finite()) {
                return Err(HdrError::Parameter {
                    name: [
                        "log exposure of red",
                        "log exposure of green",
                        "log exposure of blue",
                    ][channel],
                    value,
                    expected: "finite",
                });
            }
        }
        Ok(Self { log_exposure })
    }

    /// The table: `[channel][byte]`.
    pub fn table(&self) -> &[[f64; 256]; 3] {
        &self.log_exposure
    }

    /// g(byte) of `channel`.
    pub fn log_exposure(&self, channel: usize, byte: u8) -> f64 {
        self.log_exposure[channel][usize::from(byte)]
    }

    /// Relative exposure (radiance · exposure time, 1 at `REFERENCE_BYTE`) of `byte` in `channel`.
    pub fn linearise(&self, channel: usize, byte: u8) -> f64 {
        self.log_exposure(channel, byte).exp()
    }
}

/// Debevec and Malik's hat weight of a byte: min(z, 255 − z), zero at both ends.
pub fn hat(z: u8) -> f64 {
    f64::from(z.min(255 - z))
}

#[cfg(test)]
pub(crate) mod check {
    use super::ResponseCurve;
    use crate::hdr::test_sensor::{byte_frame, expose_bytes, inverse_curve, log_scene};

    /// First and last byte of the middle 80 % of the range.
    pub const MIDDLE: (u8, u8) = (26, 229);

    /// Largest relative error of `curve` against the true inverse over `MIDDLE`, per channel,
    /// after the best common scale (a bracket fixes the curve only up to one).
    pub fn worst_error(curve: &ResponseCurve) -> f64 {
        let mut worst = 0.0f64;
        for c in 0..3 {
            let bytes = MIDDLE.0..=MIDDLE.1;
            let log_ratio =
                |z: u8| curve.log_exposure(c, z) - inverse_curve(f64::from(z) / 255.0).ln();
            let scale = bytes.clone().map(log_ratio).sum::<f64>() / bytes.clone().count() as f64;
            for z in bytes {
                worst = worst.max((log_ratio(z) - scale).exp_m1().abs());
            }
        }
        worst
    }

    /// Largest relative difference of two curves over `MIDDLE`.
    pub fn worst_difference(a: &ResponseCurve, b: &ResponseCurve) -> f64 {
        let mut worst = 0.0f64;
        for c in 0..3 {
            for z in MIDDLE.0..=MIDDLE.1 {
                worst = worst.max((a.log_exposure(c, z) - b.log_exposure(c, z)).exp_m1().abs());
            }
        }
        worst
    }

    /// A 256×256 bracket of 7 exposures one stop apart (0.01–0.64 s) of a scene log-uniform over
    /// 0.001–60 per second (normalised exposure), with sensor noise and rounding.
    pub fn bracket() -> (Vec<f64>, Vec<Vec<u8>>) {
        let scene = log_scene(256, 256, 1.0e-3, 60.0, 21);
        let data = exposures()
            .iter()
            .enumerate()
            .map(|(k, &t)| expose_bytes(&scene, t, 100 + k as u64))
            .collect();
        (exposures(), data)
    }

    pub fn exposures() -> Vec<f64> {
        (0..7).map(|k| 0.01 * 2f64.powi(k)).collect()
    }

    pub fn frames<'a>(
        exposures: &[f64],
        data: &'a [Vec<u8>],
    ) -> Vec<crate::hdr::ExposureFrame<'a>> {
        data.iter()
            .zip(exposures)
            .map(|(d, &t)| byte_frame(256, 256, d, t))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linearise_is_exp_of_the_table() {
        let mut table = [[0.0; 256]; 3];
        for (c, t) in table.iter_mut().enumerate() {
            for (z, g) in t.iter_mut().enumerate() {
                *g = (z as f64 - 128.0) / 40.0 + c as f64;
            }
        }
        let curve = ResponseCurve::from_log_exposure(table).unwrap();
        assert!((curve.linearise(2, 168) - (3.0f64).exp()).abs() < 1e-12);
        assert_eq!(hat(0), 0.0);
        assert_eq!(hat(255), 0.0);
        assert_eq!(hat(127), 127.0);
        table[1][7] = f64::NAN;
        assert!(
            ResponseCurve::from_log_exposure(table)
                .unwrap_err()
                .to_string()
                .starts_with("log exposure of green NaN")
        );
    }
}
