//! Per-texel normals fitted together with the basis weights (seed section 6.8): Gauss–Newton
//! on two tangent-plane offsets of the mesh normal, the weights solved again by non-negative
//! least squares at every evaluation (variable projection).

use nalgebra::{Matrix2, Vector2, Vector3};
use rayon::prelude::*;

use crate::brdf::Lafortune;
use crate::fit::nnls;
use crate::lumitexel::Lumitexels;
use crate::projection::{normal_equations, with_prior};

/// How to fit normals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalOptions {
    /// Fewest samples a texel needs for its normal to be fitted (the mesh normal stays otherwise).
    pub min_samples: usize,
    /// Largest angle of the fitted normal from the mesh normal, radians.
    pub max_tilt: f64,
    pub iterations: usize,
    /// Least drop in χ² for a tilt to be kept: the tilt adds two parameters, so 5.99 is the
    /// 95 % point of χ²₂ (a likelihood-ratio test); a smaller gain is noise being fitted.
    pub min_chi2_gain: f64,
}

impl Default for NormalOptions {
    fn default() -> Self {
        Self {
            min_samples: 4,
            max_tilt: 35f64.to_radians(),
            iterations: 6,
            min_chi2_gain: 5.99,
        }
    }
}

/// Two unit tangents perpendicular to `n`.
pub fn tangents(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if n.x.abs() < 0.6 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let t = n.cross(&helper).normalize();
    (t, n.cross(&t))
}

fn tilted(n0: &Vector3<f64>, t: &(Vector3<f64>, Vector3<f64>), p: &Vector2<f64>) -> Vector3<f64> {
    (n0 + t.0 * p.x + t.1 * p.y).normalize()
}

/// χ² after projection with the normal tilted by `p`.
fn chi2_at(lumitexels: &Lumitexels, i: usize, normal: &Vector3<f64>, basis: &[Lafortune]) -> f64 {
    let (ata, aty, yty) = with_prior(normal_equations(lumitexels, i, normal, basis));
    nnls(&ata, &aty, yty).residual
}

/// The fitted normal of lumitexel `i` starting from `n0`.
pub fn fit_normal(
    lumitexels: &Lumitexels,
    i: usize,
    n0: &Vector3<f64>,
    basis: &[Lafortune],
    options: &NormalOptions,
) -> Vector3<f64> {
    if lumitexels.samples(i).len() < options.min_samples {
        return *n0;
    }
    let frame = tangents(n0);
    let limit = options.max_tilt.tan();
    let mut p = Vector2::zeros();
    let start = chi2_at(lumitexels, i, n0, basis);
    let mut chi2 = start;
    let mut lambda = 1e-2;
    let h = 2e-3;
    for _ in 0..options.iterations {
        // Gradient and Hessian of χ²(p) by central differences (χ² is smooth in the tilt).
        let f = |q: Vector2<f64>| chi2_at(lumitexels, i, &tilted(n0, &frame, &q), basis);
        let (ex, ey) = (Vector2::new(h, 0.0), Vector2::new(0.0, h));
        let (fxp, fxm, fyp, fym) = (f(p + ex), f(p - ex), f(p + ey), f(p - ey));
        let fpp = f(p + ex + ey);
        let g = Vector2::new(fxp - fxm, fyp - fym) / (2.0 * h);
        let hxx = (fxp - 2.0 * chi2 + fxm) / (h * h);
        let hyy = (fyp - 2.0 * chi2 + fym) / (h * h);
        let hxy = (fpp - fxp - fyp + chi2) / (h * h);
        let mut accepted = false;
        for _ in 0..6 {
            let hessian = Matrix2::new(
                hxx.abs() * (1.0 + lambda),
                hxy,
                hxy,
                hyy.abs() * (1.0 + lambda),
            );
            let Some(step) = hessian.try_inverse().map(|inv| -(inv * g)) else {
                break;
            };
            let mut trial = p + step;
            if trial.norm() > limit {
                trial *= limit / trial.norm();
            }
            let value = f(trial);
            if value < chi2 {
                p = trial;
                chi2 = value;
                lambda = (lambda * 0.3).max(1e-4);
                accepted = true;
                break;
            }
            lambda *= 8.0;
        }
        if !accepted || g.norm() * h < 1e-9 * chi2.max(1e-300) {
            break;
        }
    }
    if start - chi2 < options.min_chi2_gain {
        return *n0;
    }
    tilted(n0, &frame, &p)
}

/// Fit the normal of every lumitexel from `normals` in its cluster's basis.
pub fn fit_normals(
    lumitexels: &Lumitexels,
    normals: &[Vector3<f64>],
    assignment: &[u32],
    bases: &[Vec<Lafortune>],
    options: &NormalOptions,
) -> Vec<Vector3<f64>> {
    (0..lumitexels.len())
        .into_par_iter()
        .map(|i| {
            fit_normal(
                lumitexels,
                i,
                &normals[i],
                &bases[assignment[i] as usize],
                options,
            )
        })
        .collect()
}
