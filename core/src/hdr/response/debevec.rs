//! Debevec–Malik response recovery: the least-squares fit of g(z) = ln E + ln t over a pixel
//! sample, hat-weighted, with a smoothness term λ·w(z)·g''(z) and g(128) = 0. The per-pixel
//! log radiances are eliminated exactly (Schur complement), leaving a 256×256 SPD system.

use nalgebra::{DMatrix, DVector};

use super::samples::{Observations, SampleOptions, observe};
use super::{REFERENCE_BYTE, ResponseCurve, hat};
use crate::hdr::error::{HdrError, check_parameter};
use crate::hdr::frames::ExposureFrame;

/// Settings of a Debevec–Malik recovery.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DebevecOptions {
    pub samples: SampleOptions,
    /// λ, the weight of the smoothness rows against the data rows.
    pub smoothness: f64,
}

/// Recover the response of each channel of an 8-bit bracket.
pub fn debevec_malik(
    frames: &[ExposureFrame<'_>],
    options: &DebevecOptions,
) -> Result<ResponseCurve, HdrError> {
    check_parameter("smoothness", options.smoothness, "a positive number", |v| {
        v > 0.0
    })?;
    let observations = observe(frames, &options.samples)?;
    let mut table = [[0.0; 256]; 3];
    for (t, o) in table.iter_mut().zip(&observations) {
        *t = solve_channel(o, options.smoothness)?;
    }
    ResponseCurve::from_log_exposure(table)
}

/// g for one channel. Rows: w(z)·(g(z) − ln E_i) = w(z)·ln t_j per observation,
/// λ·w(z)·(g(z−1) − 2g(z) + g(z+1)) = 0 for z = 1..254, and g(128) = 0.
fn solve_channel(o: &Observations, lambda: f64) -> Result<[f64; 256], HdrError> {
    let mut m = DMatrix::<f64>::zeros(256, 256);
    let mut rhs = DVector::<f64>::zeros(256);
    let log_t: Vec<f64> = o.factor.iter().map(|g| g.ln()).collect();
    let mut b: Vec<(usize, f64)> = Vec::with_capacity(o.frames);
    for s in 0..o.samples() {
        // Normal equations of this sample's rows: the g block, the g–ln E column b, the ln E
        // diagonal d and right-hand sides; then eliminate ln E: M −= b bᵀ/d, r −= b r_E/d.
        b.clear();
        let (mut d, mut r_e) = (0.0, 0.0);
        for (&z, &lt) in o.of(s).iter().zip(&log_t) {
            let w2 = hat(z).powi(2);
            if w2 == 0.0 {
                continue;
            }
            let z = usize::from(z);
            m[(z, z)] += w2;
            rhs[z] += w2 * lt;
            d += w2;
            r_e -= w2 * lt;
            match b.iter_mut().find(|e| e.0 == z) {
                Some(e) => e.1 -= w2,
                None => b.push((z, -w2)),
            }
        }
        if d == 0.0 {
            continue;
        }
        for &(zi, bi) in &b {
            for &(zk, bk) in &b {
                m[(zi, zk)] -= bi * bk / d;
            }
            rhs[zi] -= bi * r_e / d;
        }
    }
    for z in 1..255u8 {
        let w = lambda * hat(z);
        let k = usize::from(z);
        for (i, ci) in [(k - 1, 1.0), (k, -2.0), (k + 1, 1.0)] {
            for (j, cj) in [(k - 1, 1.0), (k, -2.0), (k + 1, 1.0)] {
                m[(i, j)] += w * w * ci * cj;
            }
        }
    }
    let r = usize::from(REFERENCE_BYTE);
    m[(r, r)] += 1.0;
    let g = match m.clone().cholesky() {
        Some(cholesky) => cholesky.solve(&rhs),
        None => m.lu().solve(&rhs).ok_or(HdrError::Parameter {
            name: "response system rank",
            value: 0.0,
            expected: "full: bracket too narrow or sample too small",
        })?,
    };
    let mut out = [0.0; 256];
    for (o, v) in out.iter_mut().zip(g.iter()) {
        *o = v - g[r];
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hdr::response::check::{bracket, frames, worst_difference, worst_error};

    fn options(seed: u64) -> DebevecOptions {
        DebevecOptions {
            samples: SampleOptions {
                count: 10_000,
                seed,
            },
            smoothness: 200.0,
        }
    }

    #[test]
    fn recovers_the_simulator_curve_within_2_percent() {
        let (exposures, data) = bracket();
        let frames = frames(&exposures, &data);
        let curve = debevec_malik(&frames, &options(1)).unwrap();
        let error = worst_error(&curve);
        assert!(error < 0.02, "worst error over the middle 80 %: {error}");
        assert!(curve.log_exposure(1, REFERENCE_BYTE).abs() < 1e-12);
    }

    #[test]
    fn result_barely_depends_on_the_sample() {
        let (exposures, data) = bracket();
        let frames = frames(&exposures, &data);
        let a = debevec_malik(&frames, &options(1)).unwrap();
        let b = debevec_malik(&frames, &options(2)).unwrap();
        let difference = worst_difference(&a, &b);
        assert!(difference < 0.01, "two samples differ by {difference}");
    }

    #[test]
    fn one_exposure_is_not_enough() {
        let (exposures, data) = bracket();
        let frames = frames(&exposures[..1], &data[..1]);
        assert_eq!(
            debevec_malik(&frames, &options(1)),
            Err(HdrError::TooFewExposures(1))
        );
    }
}
