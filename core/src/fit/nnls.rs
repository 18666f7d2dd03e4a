//! Lawson–Hanson non-negative least squares, min ‖A t − y‖² subject to t ≥ 0, for the few
//! basis weights of a texel (seed section 6.7), on the normal equations AᵀA and Aᵀy.

use nalgebra::{DMatrix, DVector};

/// A solution and the χ² it leaves.
#[derive(Debug, Clone, PartialEq)]
pub struct Nnls {
    pub weights: DVector<f64>,
    /// ‖A t − y‖² = yᵀy − 2 tᵀAᵀy + tᵀAᵀA t.
    pub residual: f64,
}

/// Solve from the normal equations `ata` = AᵀA, `aty` = Aᵀy and `yty` = yᵀy.
pub fn nnls(ata: &DMatrix<f64>, aty: &DVector<f64>, yty: f64) -> Nnls {
    let m = aty.len();
    let mut t = DVector::zeros(m);
    let mut passive = vec![false; m];
    let tolerance = 1e-12 * ata.diagonal().amax().max(1e-300);
    for _ in 0..3 * m + 3 {
        let gradient = aty - ata * &t;
        let candidate = (0..m)
            .filter(|&k| !passive[k] && gradient[k] > tolerance)
            .max_by(|&a, &b| gradient[a].total_cmp(&gradient[b]));
        let Some(k) = candidate else { break };
        passive[k] = true;
        loop {
            let z = solve_passive(ata, aty, &passive);
            if (0..m).all(|k| !passive[k] || z[k] > 0.0) {
                t = z;
                break;
            }
            // Step towards z as far as feasibility allows, then drop the weights that hit 0.
            let alpha = (0..m)
                .filter(|&k| passive[k] && z[k] <= 0.0)
                .map(|k| t[k] / (t[k] - z[k]))
                .fold(1.0f64, f64::min);
            t += alpha * (&z - &t);
            for k in 0..m {
                if passive[k] && t[k] <= 1e-15 {
                    passive[k] = false;
                    t[k] = 0.0;
                }
            }
            if !passive.iter().any(|&p| p) {
                break;
            }
        }
    }
    let residual = (yty - 2.0 * t.dot(aty) + (ata * &t).dot(&t)).max(0.0);
    Nnls {
        weights: t,
        residual,
    }
}

/// Unconstrained least squares over the passive set (others 0), through a Cholesky factor with
/// a tiny ridge so collinear bases still give an answer.
fn solve_passive(ata: &DMatrix<f64>, aty: &DVector<f64>, passive: &[bool]) -> DVector<f64> {
    let index: Vec<usize> = (0..passive.len()).filter(|&k| passive[k]).collect();
    let n = index.len();
    let mut sub = DMatrix::from_fn(n, n, |i, j| ata[(index[i], index[j])]);
    let ridge = 1e-12 * sub.diagonal().amax().max(1e-300);
    for i in 0..n {
        sub[(i, i)] += ridge;
    }
    let rhs = DVector::from_fn(n, |i, _| aty[index[i]]);
    let z = sub
        .cholesky()
        .map(|c| c.solve(&rhs))
        .unwrap_or_else(|| DVector::zeros(n));
    let mut full = DVector::zeros(passive.len());
    for (i, &k) in index.iter().enumerate() {
        full[k] = z[i];
    }
    full
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    use super::*;

    fn solve(a: &DMatrix<f64>, y: &DVector<f64>) -> Nnls {
        nnls(&(a.transpose() * a), &(a.transpose() * y), y.dot(y))
    }

    #[test]
    fn recovers_non_negative_weights_exactly() {
        let mut rng = Pcg64::seed_from_u64(4);
        let a = DMatrix::from_fn(30, 4, |_, _| rng.random_range(0.0..1.0));
        let t = DVector::from_vec(vec![0.5, 0.0, 1.5, 0.25]);
        let got = solve(&a, &(&a * &t));
        assert!((&got.weights - &t).amax() < 1e-9, "{:?}", got.weights);
        assert!(got.residual < 1e-12);
    }

    /// Against brute force over every active set: the best feasible unconstrained solution.
    #[test]
    fn matches_brute_force_when_the_unconstrained_optimum_is_negative() {
        let mut rng = Pcg64::seed_from_u64(8);
        for _ in 0..200 {
            let a = DMatrix::from_fn(12, 4, |_, _| rng.random_range(-1.0..1.0));
            let y = DVector::from_fn(12, |_, _| rng.random_range(-1.0..1.0));
            let got = solve(&a, &y);
            assert!(got.weights.iter().all(|&w| w >= 0.0));
            let mut best = y.dot(&y);
            for mask in 1u32..16 {
                let cols: Vec<usize> = (0..4).filter(|k| mask >> k & 1 == 1).collect();
                let sub = DMatrix::from_fn(12, cols.len(), |i, j| a[(i, cols[j])]);
                let Some(z) = (sub.transpose() * &sub)
                    .cholesky()
                    .map(|c| c.solve(&(sub.transpose() * &y)))
                else {
                    continue;
                };
                if z.iter().all(|&v| v >= 0.0) {
                    best = best.min((&sub * z - &y).norm_squared());
                }
            }
            assert!(got.residual <= best + 1e-9, "{} vs {best}", got.residual);
        }
    }
}
