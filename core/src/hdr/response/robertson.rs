//! Robertson's iterative response recovery: alternate the irradiance of each sampled pixel given
//! the curve (a weighted fit over the frames) and the curve given the irradiances (per byte the
//! mean of E·t over its observations), normalising I(128) = 1 each round. The curve step is a
//! smoothing fit in log exposure: with exposures a fixed ratio apart, a ripple of that period in
//! log exposure fits the data equally well, and only a smoothness term pins it down.

use nalgebra::{DMatrix, DVector};

use super::samples::{Observations, SampleOptions, observe};
use super::{REFERENCE_BYTE, ResponseCurve, hat};
use crate::hdr::error::{HdrError, check_parameter};
use crate::hdr::frames::ExposureFrame;

/// Settings of a Robertson recovery.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobertsonOptions {
    pub samples: SampleOptions,
    /// Weight of the squared second differences of the log curve, per observation of a byte.
    pub smoothness: f64,
    pub max_iterations: usize,
    /// Stop when no byte's log exposure moves by more than this in a round.
    pub tolerance: f64,
}

/// Recover the response of each channel of an 8-bit bracket.
pub fn robertson(
    frames: &[ExposureFrame<'_>],
    options: &RobertsonOptions,
) -> Result<ResponseCurve, HdrError> {
    check_parameter("tolerance", options.tolerance, "a positive number", |v| {
        v > 0.0
    })?;
    check_parameter("smoothness", options.smoothness, "a positive number", |v| {
        v > 0.0
    })?;
    let observations = observe(frames, &options.samples)?;
    let mut table = [[0.0; 256]; 3];
    for (t, o) in table.iter_mut().zip(&observations) {
        *t = solve_channel(o, options)?;
    }
    ResponseCurve::from_log_exposure(table)
}

fn solve_channel(o: &Observations, options: &RobertsonOptions) -> Result<[f64; 256], HdrError> {
    // Samples with weight in some frame, and the observations per byte (0 and 255 carry none).
    let usable: Vec<usize> = (0..o.samples())
        .filter(|&s| o.of(s).iter().any(|&z| hat(z) > 0.0))
        .collect();
    let mut count = [0.0f64; 256];
    for &s in &usable {
        for &z in o.of(s) {
            if hat(z) > 0.0 {
                count[usize::from(z)] += 1.0;
            }
        }
    }
    let smoothing = CurveFit::new(&count, options.smoothness)?;
    // Start from a linear response, I(z) ∝ z (half a level at 0).
    let mut log_exposure: [f64; 256] =
        std::array::from_fn(|z| ((z as f64).max(0.5) / f64::from(REFERENCE_BYTE)).ln());
    let mut radiance = vec![0.0; o.samples()];
    for _ in 0..options.max_iterations {
        for &s in &usable {
            let (mut num, mut den) = (0.0, 0.0);
            for (&z, &t) in o.of(s).iter().zip(&o.factor) {
                let w = hat(z);
                num += w * t * log_exposure[usize::from(z)].exp();
                den += w * t * t;
            }
            radiance[s] = num / den;
        }
        let mut sum = [0.0; 256];
        for &s in &usable {
            for (&z, &t) in o.of(s).iter().zip(&o.factor) {
                if hat(z) > 0.0 {
                    sum[usize::from(z)] += radiance[s] * t;
                }
            }
        }
        let target: [f64; 256] = std::array::from_fn(|z| {
            if count[z] > 0.0 && sum[z] > 0.0 {
                (sum[z] / count[z]).ln()
            } else {
                0.0
            }
        });
        let fitted = smoothing.fit(&target);
        let reference = fitted[usize::from(REFERENCE_BYTE)];
        let next: [f64; 256] = std::array::from_fn(|z| fitted[z] - reference);
        let change = next
            .iter()
            .zip(&log_exposure)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        log_exposure = next;
        if change < options.tolerance {
            break;
        }
    }
    Ok(log_exposure)
}

/// The curve step's smoothing fit: minimise Σ n_z (h_z − a_z)² + μ Σ (h_{z−1} − 2h_z + h_{z+1})²
/// over h, with μ = smoothness · the mean count of the observed bytes. The matrix depends only
/// on the counts, so it is factored once.
struct CurveFit {
    count: [f64; 256],
    cholesky: nalgebra::Cholesky<f64, nalgebra::Dyn>,
}

impl CurveFit {
    fn new(count: &[f64; 256], smoothness: f64) -> Result<Self, HdrError> {
        let observed: Vec<f64> = count.iter().copied().filter(|&n| n > 0.0).collect();
        if observed.len() < 2 {
            return Err(HdrError::Parameter {
                name: "observed byte values",
                value: observed.len() as f64,
                expected: "at least 2: the sample holds no usable values",
            });
        }
        let mu = smoothness * observed.iter().sum::<f64>() / observed.len() as f64;
        let mut m = DMatrix::<f64>::from_diagonal(&DVector::from_row_slice(count));
        for k in 1..255 {
            let stencil = [(k - 1, 1.0), (k, -2.0), (k + 1, 1.0)];
            for (i, ci) in stencil {
                for (j, cj) in stencil {
                    m[(i, j)] += mu * ci * cj;
                }
            }
        }
        let cholesky = m.cholesky().ok_or(HdrError::Parameter {
            name: "observed byte values",
            value: observed.len() as f64,
            expected: "spread over the range",
        })?;
        Ok(Self {
            count: *count,
            cholesky,
        })
    }

    fn fit(&self, target: &[f64; 256]) -> [f64; 256] {
        let rhs = DVector::from_iterator(256, target.iter().zip(&self.count).map(|(a, n)| a * n));
        let h = self.cholesky.solve(&rhs);
        std::array::from_fn(|z| h[z])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hdr::response::check::{bracket, frames, worst_difference, worst_error};

    fn options(seed: u64) -> RobertsonOptions {
        RobertsonOptions {
            samples: SampleOptions {
                count: 10_000,
                seed,
            },
            smoothness: 50.0,
            max_iterations: 200,
            tolerance: 1e-6,
        }
    }

    #[test]
    fn recovers_the_simulator_curve_within_2_percent() {
        let (exposures, data) = bracket();
        let frames = frames(&exposures, &data);
        let curve = robertson(&frames, &options(1)).unwrap();
        let error = worst_error(&curve);
        assert!(error < 0.02, "worst error over the middle 80 %: {error}");
        assert!(curve.log_exposure(0, REFERENCE_BYTE).abs() < 1e-12);
    }

    #[test]
    fn result_barely_depends_on_the_sample() {
        let (exposures, data) = bracket();
        let frames = frames(&exposures, &data);
        let a = robertson(&frames, &options(1)).unwrap();
        let b = robertson(&frames, &options(2)).unwrap();
        let difference = worst_difference(&a, &b);
        assert!(difference < 0.01, "two samples differ by {difference}");
    }

    #[test]
    fn curve_step_fits_observed_bytes_and_bridges_gaps() {
        // Observations on two runs of bytes lying on one line: the fit is that line everywhere.
        let mut count = [0.0; 256];
        let mut target = [0.0; 256];
        for z in (10..=20).chain(100..=120) {
            count[z] = 30.0;
            target[z] = 0.05 * z as f64 - 3.0;
        }
        let fitted = CurveFit::new(&count, 50.0).unwrap().fit(&target);
        for (z, h) in fitted.iter().enumerate() {
            assert!((h - (0.05 * z as f64 - 3.0)).abs() < 1e-6, "byte {z}: {h}");
        }
        assert!(CurveFit::new(&[0.0; 256], 1.0).is_err());
    }
}
