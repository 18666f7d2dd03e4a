//! Projection of every lumitexel into its cluster's basis of BRDFs (seed section 6.7): one set
//! of non-negative weights shared by R, G and B, with the weights' covariance as the texel's
//! uncertainty; and the per-texel normal fit (section 6.8, `normals.rs`).

pub mod normals;

use nalgebra::{DMatrix, DVector, SymmetricEigen, Vector3};
use rayon::prelude::*;

use crate::atlas::Atlas;
use crate::brdf::Lafortune;
use crate::fit::{BrdfFit, nnls};
use crate::lumitexel::Lumitexels;

/// Relative tolerance on the eigenvalues of AᵀWA below which a direction counts as unmeasured.
pub const RANK_TOLERANCE: f64 = 1e-6;

/// How to build the bases.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasisOptions {
    /// Spatially neighbouring clusters whose BRDFs join a cluster's basis.
    pub neighbours: usize,
    /// Relative change of ρ_d and N in the two perturbed copies of the cluster's BRDF.
    pub perturbation: f64,
}

impl Default for BasisOptions {
    fn default() -> Self {
        Self {
            neighbours: 2,
            perturbation: 0.1,
        }
    }
}

/// One lumitexel's projection.
#[derive(Debug, Clone, PartialEq)]
pub struct TexelProjection {
    pub weights: Vec<f64>,
    /// Weighted squared residual left.
    pub chi2: f64,
    /// Rank of AᵀWA (with `RANK_TOLERANCE`).
    pub rank: u8,
    /// log10 of the Frobenius norm of the weights' covariance (AᵀWA)⁺; +inf without samples.
    pub log_covariance_norm: f64,
}

/// `brdf` with ρ_d and every exponent scaled by `factor`.
fn perturbed(brdf: &Lafortune, factor: f64) -> Lafortune {
    let mut out = brdf.clone();
    for channel in &mut out.channels {
        channel.rho_d *= factor;
        for lobe in &mut channel.lobes {
            lobe.n *= factor;
        }
    }
    out
}

/// Clusters adjacent in the atlas, with how many texel edges they share.
fn adjacency(
    atlas: &Atlas,
    lumitexels: &Lumitexels,
    assignment: &[u32],
    clusters: usize,
) -> Vec<Vec<usize>> {
    let size = atlas.size as usize;
    let mut cell = vec![u32::MAX; size * size];
    for (i, &texel) in lumitexels.texel.iter().enumerate() {
        let t = &atlas.texels[texel as usize];
        cell[t.y as usize * size + t.x as usize] = assignment[i];
    }
    let mut shared = vec![vec![0usize; clusters]; clusters];
    for y in 0..size {
        for x in 0..size {
            let a = cell[y * size + x];
            if a == u32::MAX {
                continue;
            }
            for (nx, ny) in [(x + 1, y), (x, y + 1)] {
                if nx < size && ny < size {
                    let b = cell[ny * size + nx];
                    if b != u32::MAX && b != a {
                        shared[a as usize][b as usize] += 1;
                        shared[b as usize][a as usize] += 1;
                    }
                }
            }
        }
    }
    shared
}

/// Each cluster's basis (6.7.1): its BRDF, its most adjacent clusters' BRDFs, and two copies
/// with ρ_d and N raised and lowered.
pub fn bases(
    atlas: &Atlas,
    lumitexels: &Lumitexels,
    assignment: &[u32],
    fits: &[BrdfFit],
    options: &BasisOptions,
) -> Vec<Vec<Lafortune>> {
    let shared = adjacency(atlas, lumitexels, assignment, fits.len());
    (0..fits.len())
        .map(|j| {
            let mut basis = vec![fits[j].brdf.clone()];
            let mut order: Vec<usize> = (0..fits.len())
                .filter(|&k| k != j && shared[j][k] > 0)
                .collect();
            order.sort_by(|&a, &b| shared[j][b].cmp(&shared[j][a]));
            basis.extend(
                order
                    .iter()
                    .take(options.neighbours)
                    .map(|&k| fits[k].brdf.clone()),
            );
            basis.push(perturbed(&fits[j].brdf, 1.0 + options.perturbation));
            basis.push(perturbed(&fits[j].brdf, 1.0 - options.perturbation));
            basis
        })
        .collect()
}

/// Strength of the prior that pulls a texel's weights towards its cluster's own BRDF (weight 1
/// on `basis[0]`, 0 on the rest): this fraction of the information the texel's samples give
/// along the basis BRDF they see best. Where the samples decide the weights it changes them by
/// about this fraction of their σ; where they cannot tell the basis BRDFs apart (a highlight no
/// sample of the texel saw), the texel keeps its cluster's lobe instead of an arbitrary mix
/// that differs from texel to texel under any other light; and a basis BRDF its samples barely
/// see (only a lobe's tail) cannot take a weight of thousands that relights as a blaze.
pub const WEIGHT_PRIOR: f64 = 0.05;

/// Normal equations `(AᵀWA, AᵀWy, yᵀWy)` with the prior `WEIGHT_PRIOR` added (its term is in
/// the residual yᵀy − 2tᵀAᵀy + tᵀAᵀAt).
pub(crate) fn with_prior(
    (mut ata, mut aty, mut yty): (DMatrix<f64>, DVector<f64>, f64),
) -> (DMatrix<f64>, DVector<f64>, f64) {
    let best_seen = (0..aty.len()).fold(0.0f64, |m, k| m.max(ata[(k, k)]));
    let lambda = WEIGHT_PRIOR * best_seen;
    for k in 0..aty.len() {
        ata[(k, k)] += lambda;
        if k == 0 {
            aty[0] += lambda;
            yty += lambda;
        }
    }
    (ata, aty, yty)
}

/// Normal equations of lumitexel `i`'s samples about `normal` over `basis`.
pub(crate) fn normal_equations(
    lumitexels: &Lumitexels,
    i: usize,
    normal: &Vector3<f64>,
    basis: &[Lafortune],
) -> (DMatrix<f64>, DVector<f64>, f64) {
    let m = basis.len();
    let mut ata = DMatrix::zeros(m, m);
    let mut aty = DVector::zeros(m);
    let mut yty = 0.0;
    let mut row = vec![[0.0f64; 3]; m];
    for s in lumitexels.samples(i) {
        let l = Vector3::from(lumitexels.to_light[s]).cast::<f64>();
        let v = Vector3::from(lumitexels.to_viewer[s]).cast::<f64>();
        let lz = l.dot(normal);
        for (k, brdf) in basis.iter().enumerate() {
            row[k] = brdf.eval_world(&l, &v, normal).map(|f| f * lz.max(0.0));
        }
        for (c, &variance) in lumitexels.variance[s].iter().enumerate() {
            let var = f64::from(variance);
            if var.is_nan() || var <= 0.0 {
                continue;
            }
            let w = 1.0 / var;
            let r = f64::from(lumitexels.reflectance[s][c]);
            yty += w * r * r;
            for k in 0..m {
                aty[k] += w * row[k][c] * r;
                for q in k..m {
                    ata[(k, q)] += w * row[k][c] * row[q][c];
                }
            }
        }
    }
    for k in 0..m {
        for q in 0..k {
            ata[(k, q)] = ata[(q, k)];
        }
    }
    (ata, aty, yty)
}

/// Rank and log10 Frobenius norm of the pseudo-inverse of a symmetric PSD matrix.
pub fn covariance_summary(ata: &DMatrix<f64>) -> (u8, f64) {
    let eigen = SymmetricEigen::new(ata.clone());
    let largest = eigen.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b));
    if largest.is_nan() || largest <= 0.0 {
        return (0, f64::INFINITY);
    }
    let kept: Vec<f64> = eigen
        .eigenvalues
        .iter()
        .copied()
        .filter(|&e| e > RANK_TOLERANCE * largest)
        .collect();
    let norm = kept.iter().map(|e| 1.0 / (e * e)).sum::<f64>().sqrt();
    (kept.len() as u8, norm.log10())
}

/// Project lumitexel `i` about `normal` into `basis`.
pub fn project_one(
    lumitexels: &Lumitexels,
    i: usize,
    normal: &Vector3<f64>,
    basis: &[Lafortune],
) -> TexelProjection {
    let equations = normal_equations(lumitexels, i, normal, basis);
    let (rank, log_covariance_norm) = covariance_summary(&equations.0);
    let (ata, aty, yty) = with_prior(equations);
    let solution = nnls(&ata, &aty, yty);
    TexelProjection {
        weights: solution.weights.iter().copied().collect(),
        chi2: solution.residual,
        rank,
        log_covariance_norm,
    }
}

/// Project every lumitexel about `normals` (per lumitexel) into its cluster's basis.
pub fn project_all(
    lumitexels: &Lumitexels,
    normals: &[Vector3<f64>],
    assignment: &[u32],
    bases: &[Vec<Lafortune>],
) -> Vec<TexelProjection> {
    (0..lumitexels.len())
        .into_par_iter()
        .map(|i| project_one(lumitexels, i, &normals[i], &bases[assignment[i] as usize]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lumitexel::RawSample;
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64;

    /// A lumitexel of `brdf` about +z: `count` noisy samples, none within 30° of the mirror
    /// direction, so they cannot tell the basis's lobes apart.
    fn without_highlight(brdf: &Lafortune, count: usize, noise: f64, seed: u64) -> Lumitexels {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut samples = Vec::new();
        while samples.len() < count {
            let direction = |rng: &mut Pcg64| {
                let (phi, z) = (
                    rng.random_range(0.0f64..std::f64::consts::TAU),
                    rng.random_range(0.3f64..1.0),
                );
                let r = (1.0 - z * z).sqrt();
                Vector3::new(r * phi.cos(), r * phi.sin(), z)
            };
            let (l, v) = (direction(&mut rng), direction(&mut rng));
            let mirror = Vector3::new(-l.x, -l.y, l.z);
            if mirror.dot(&v) > 30f64.to_radians().cos() {
                continue;
            }
            let f = brdf.eval(&l, &v);
            let mut reflectance = [0.0f32; 3];
            let mut variance = [0.0f32; 3];
            for c in 0..3 {
                let truth = f[c] * l.z;
                let sigma = noise * truth;
                reflectance[c] = (truth + Normal::new(0.0, sigma).unwrap().sample(&mut rng)) as f32;
                variance[c] = (sigma * sigma) as f32;
            }
            samples.push(RawSample {
                view: samples.len() as u16,
                to_light: l.cast::<f32>().into(),
                to_viewer: v.cast::<f32>().into(),
                reflectance,
                variance,
            });
        }
        let mut lumitexels = Lumitexels::default();
        lumitexels.push(0, Vector3::z(), &samples);
        lumitexels
    }

    /// Unseen highlights keep the cluster's lobe: over many noisy texels that never saw their
    /// highlight, the projected BRDF in the mirror direction stays within 3 % of the truth.
    /// Samples that see a basis BRDF only faintly (1e-8 of the information of the other) and
    /// would give it a weight of 10⁴: the prior keeps it near 0.
    #[test]
    fn a_basis_brdf_the_samples_barely_see_gets_no_huge_weight() {
        let ata = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1e-8]);
        let aty = DVector::from_vec(vec![1.0, 1e-4]);
        let (ata, aty, yty) = with_prior((ata, aty, 1.0));
        let solution = nnls(&ata, &aty, yty);
        assert!(
            (solution.weights[0] - 1.0).abs() < 1e-6,
            "{:?}",
            solution.weights
        );
        assert!(solution.weights[1] < 0.01, "{:?}", solution.weights);
    }

    #[test]
    fn a_texel_that_missed_its_highlight_keeps_its_clusters_lobe() {
        let truth = Lafortune::grey_lobes([0.15, 0.3, 0.1], vec![Lafortune::phong_lobe(40.0)]);
        let basis = vec![
            truth.clone(),
            perturbed(&truth, 1.1),
            perturbed(&truth, 0.9),
        ];
        let (l, v) = (
            Vector3::new(0.5, 0.0, 0.866),
            Vector3::new(-0.5, 0.0, 0.866),
        );
        let peak = truth.eval(&l, &v)[1];
        let mut worst = 0.0f64;
        for seed in 0..40 {
            let lumitexels = without_highlight(&truth, 6, 0.02, seed);
            let projection = project_one(&lumitexels, 0, &Vector3::z(), &basis);
            let value: f64 = basis
                .iter()
                .zip(&projection.weights)
                .map(|(b, w)| w * b.eval(&l, &v)[1])
                .sum();
            worst = worst.max((value / peak - 1.0).abs());
        }
        assert!(worst < 0.03, "worst relative error at the peak {worst}");
    }
}
