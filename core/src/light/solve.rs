//! Levenberg–Marquardt for the small fits of light calibration (a handful of parameters, a
//! dozen residuals), with a central-difference Jacobian.

use nalgebra::{DMatrix, DVector};

/// Iterations at most; the fits here converge in well under 20.
const MAX_ITERATIONS: usize = 100;
/// Relative decrease of the cost below which the fit has converged.
const COST_TOLERANCE: f64 = 1e-15;
/// Relative step of the difference quotients.
const DIFFERENCE_STEP: f64 = 1e-7;

/// A converged least-squares fit.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LeastSquares {
    pub parameters: DVector<f64>,
    pub residuals: DVector<f64>,
}

/// Minimise |r(x)|² from `start`; `scale` is each parameter's typical size (for the
/// difference steps). `residuals` answers None where the model is undefined; None overall when
/// it is undefined at the start.
pub(crate) fn levenberg_marquardt(
    start: DVector<f64>,
    scale: &DVector<f64>,
    residuals: impl Fn(&DVector<f64>) -> Option<DVector<f64>>,
) -> Option<LeastSquares> {
    let mut x = start;
    let mut r = residuals(&x)?;
    let mut jacobian = difference_jacobian(&x, &r, scale, &residuals)?;
    let mut lambda = 1e-3;
    for _ in 0..MAX_ITERATIONS {
        let cost = r.norm_squared();
        let normal = jacobian.transpose() * &jacobian;
        let gradient = jacobian.transpose() * &r;
        let mut damped = normal.clone();
        for k in 0..damped.nrows() {
            damped[(k, k)] += lambda * normal[(k, k)].max(1e-30);
        }
        let Some(step) = damped.cholesky().map(|c| c.solve(&-&gradient)) else {
            lambda *= 10.0;
            continue;
        };
        let candidate = &x + &step;
        match residuals(&candidate) {
            Some(rc) if rc.norm_squared() < cost => {
                let decrease = (cost - rc.norm_squared()) / cost.max(f64::MIN_POSITIVE);
                x = candidate;
                r = rc;
                jacobian = difference_jacobian(&x, &r, scale, &residuals)?;
                lambda = (lambda * 0.1).max(1e-12);
                if decrease < COST_TOLERANCE {
                    break;
                }
            }
            _ => {
                lambda *= 10.0;
                if lambda > 1e12 {
                    break;
                }
            }
        }
    }
    Some(LeastSquares {
        parameters: x,
        residuals: r,
    })
}

/// Central differences, falling back to a one-sided step where the model ends on one side.
pub(crate) fn difference_jacobian(
    x: &DVector<f64>,
    r: &DVector<f64>,
    scale: &DVector<f64>,
    residuals: &impl Fn(&DVector<f64>) -> Option<DVector<f64>>,
) -> Option<DMatrix<f64>> {
    let mut jacobian = DMatrix::zeros(r.len(), x.len());
    for j in 0..x.len() {
        let h = DIFFERENCE_STEP * x[j].abs().max(scale[j]);
        let shifted = |delta: f64| {
            let mut y = x.clone();
            y[j] += delta;
            residuals(&y)
        };
        let column = match (shifted(h), shifted(-h)) {
            (Some(plus), Some(minus)) => (plus - minus) / (2.0 * h),
            (Some(plus), None) => (plus - r) / h,
            (None, Some(minus)) => (r - minus) / h,
            (None, None) => return None,
        };
        jacobian.set_column(j, &column);
    }
    Some(jacobian)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_an_exponential_decay_from_a_poor_start() {
        let (a, k) = (2.5, 0.7);
        let t: Vec<f64> = (0..12).map(|i| f64::from(i) * 0.4).collect();
        let model = |p: &DVector<f64>| {
            Some(DVector::from_iterator(
                t.len(),
                t.iter()
                    .map(|&t| p[0] * (-p[1] * t).exp() - a * (-k * t).exp()),
            ))
        };
        let fit = levenberg_marquardt(
            DVector::from_vec(vec![1.0, 2.0]),
            &DVector::from_vec(vec![1.0, 1.0]),
            model,
        )
        .unwrap();
        assert!((fit.parameters[0] - a).abs() < 1e-9, "{}", fit.parameters);
        assert!((fit.parameters[1] - k).abs() < 1e-9, "{}", fit.parameters);
        assert!(fit.residuals.norm() < 1e-10);
    }
}
