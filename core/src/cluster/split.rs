//! Splitting one cluster in two (seed eq. 6.6) and reclustering the halves (section 6.6.3).
//!
//! The split direction is the principal axis of the sandwich covariance H⁻¹(Σᵢ gᵢgᵢᵀ)H⁻¹, with
//! gᵢ the χ² gradient of lumitexel i and H the fit's normal matrix, in parameters scaled by
//! their magnitude: the direction in which the cluster's lumitexels pull its fit apart. The
//! seed's fit covariance (JᵀWJ)⁻¹ measures how well the average is determined instead, whose
//! widest axis is where samples are scarce, not where materials differ.

use nalgebra::{SMatrix, SVector, SymmetricEigen};
use rayon::prelude::*;

use crate::cluster::{SampleSet, State, lumitexel_error};
use crate::fit::lafortune_fit::channel_from;
use crate::fit::{BrdfFit, FitSample, fit_brdf};

type Vector12 = SVector<f64, 12>;
type Matrix12 = SMatrix<f64, 12, 12>;

/// Most recluster–refit rounds after a split.
const RECLUSTER_ROUNDS: usize = 10;

/// Gradient of one lumitexel's χ² by the 12 parameters, and its Gauss–Newton normal matrix.
fn score(fit: &BrdfFit, samples: &[FitSample]) -> (Vector12, Matrix12) {
    let mut g = Vector12::zeros();
    let mut h = Matrix12::zeros();
    for s in samples {
        for c in 0..3 {
            let p = fit.channels[c].params;
            let (a, b, lz) = (f64::from(s.a), f64::from(s.b), f64::from(s.lz));
            let base = p[1] * a + p[2] * b;
            let (value, j) = if base > 0.0 {
                let power = base.powf(p[3]);
                let d = p[3] * power / base;
                (
                    lz * (p[0] + power),
                    [lz, lz * d * a, lz * d * b, lz * power * base.ln()],
                )
            } else {
                (lz * p[0], [lz, 0.0, 0.0, 0.0])
            };
            let w = f64::from(s.w[c]);
            let e = f64::from(s.r[c]) - value;
            for k in 0..4 {
                g[4 * c + k] += w * e * j[k];
                for m in 0..4 {
                    h[(4 * c + k, 4 * c + m)] += w * j[k] * j[m];
                }
            }
        }
    }
    (g, h)
}

fn with_offset(fit: &BrdfFit, offset: &Vector12) -> BrdfFit {
    let mut next = fit.clone();
    for c in 0..3 {
        let mut p = fit.channels[c].params;
        for k in 0..4 {
            p[k] += offset[4 * c + k];
        }
        p[0] = p[0].max(0.0);
        p[3] = p[3].max(0.5);
        next.channels[c].params = p;
        next.brdf.channels[c] = channel_from(&p);
    }
    next
}

/// The two BRDFs to split `fit` into, from its members' samples: β ± √(nλ)·e.
fn split_pair(fit: &BrdfFit, set: &SampleSet, members: &[usize]) -> Option<(BrdfFit, BrdfFit)> {
    let (spread, normal) = members
        .par_iter()
        .map(|&k| {
            let (g, h) = score(fit, set.of_lumitexel(k));
            (g * g.transpose(), h)
        })
        .reduce(
            || (Matrix12::zeros(), Matrix12::zeros()),
            |a, b| (a.0 + b.0, a.1 + b.1),
        );
    let beta = fit.parameter_vector();
    let scale = Vector12::from_fn(|k, _| beta[k].abs().max(if k % 4 == 3 { 1.0 } else { 1e-3 }));
    let inverse = normal.try_inverse().or_else(|| {
        let mut ridge = normal;
        (0..12).for_each(|k| ridge[(k, k)] += 1e-9 * normal[(k, k)].abs().max(1e-300));
        ridge.try_inverse()
    })?;
    let sandwich = inverse * spread * inverse;
    let scaled = Matrix12::from_fn(|i, j| sandwich[(i, j)] / (scale[i] * scale[j]));
    let eigen = SymmetricEigen::new(scaled);
    let (k, &lambda) = eigen
        .eigenvalues
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if lambda.is_nan() || lambda <= 0.0 {
        return None;
    }
    // Spread of single lumitexels is n times that of the mean; step one such σ, capped at 30 %.
    let step = (lambda * members.len() as f64).sqrt().min(0.3);
    let direction = eigen.eigenvectors.column(k).component_mul(&scale) * step;
    Some((with_offset(fit, &direction), with_offset(fit, &-direction)))
}

/// The clusters worth splitting, largest excess χ² (χ² − 3 per sample) first; clusters of
/// fewer than 20 lumitexels are left out.
pub(crate) fn split_order(state: &State, set: &SampleSet) -> Vec<usize> {
    let mut excess = vec![0.0; state.fits.len()];
    for k in 0..set.len() {
        let s = set.of_lumitexel(k);
        let j = state.assignment[k] as usize;
        excess[j] += lumitexel_error(&state.fits[j], s) * s.len() as f64 - 3.0 * s.len() as f64;
    }
    let mut order: Vec<usize> = (0..state.fits.len())
        .filter(|&j| state.members(j).len() >= 20)
        .collect();
    order.sort_by(|&a, &b| excess[b].total_cmp(&excess[a]));
    order
}

/// Split cluster `j`, recluster the halves, then all clusters; `None` when it does not split.
pub(crate) fn split_cluster(state: &State, set: &SampleSet, j: usize) -> Option<State> {
    let members = state.members(j);
    let (mut a, mut b) = split_pair(&state.fits[j], set, &members)?;
    let mut side: Vec<bool> = Vec::new();
    for _ in 0..RECLUSTER_ROUNDS {
        let next: Vec<bool> = members
            .par_iter()
            .map(|&k| {
                let s = set.of_lumitexel(k);
                lumitexel_error(&a, s) <= lumitexel_error(&b, s)
            })
            .collect();
        let pick = |to_a: bool| -> Vec<usize> {
            members
                .iter()
                .zip(&next)
                .filter(|(_, side)| **side == to_a)
                .map(|(k, _)| *k)
                .collect()
        };
        let (in_a, in_b) = (pick(true), pick(false));
        if in_a.is_empty() || in_b.is_empty() {
            break;
        }
        let stable = next == side;
        side = next;
        a = fit_brdf(&set.gather(&in_a), Some(&a));
        b = fit_brdf(&set.gather(&in_b), Some(&b));
        if stable {
            break;
        }
    }
    if side.iter().all(|&s| s) || side.iter().all(|&s| !s) || side.is_empty() {
        return None;
    }
    let mut next = State {
        fits: state.fits.clone(),
        assignment: state.assignment.clone(),
    };
    let new_index = next.fits.len() as u32;
    next.fits[j] = a;
    next.fits.push(b);
    for (&k, &to_a) in members.iter().zip(&side) {
        if !to_a {
            next.assignment[k] = new_index;
        }
    }
    next.global_recluster(set);
    Some(next)
}
