//! Weighted Levenberg–Marquardt fit of `r = l_z·(ρ_d + (C_xy·a + C_z·b)^N)` per colour channel,
//! with a = l_x v_x + l_y v_y and b = l_z v_z in the sample's local frame (seed eq. 6.4, 6.3).
//!
//! Each sample is weighted by the inverse of its variance, so the returned covariance
//! `(JᵀWJ)⁻¹` is the parameters' covariance when the variances are right; it is inflated by the
//! reduced χ² where the model does not explain the data (χ²/dof > 1), never shrunk.
//! The start is found by linear least squares for (ρ_d, peak) over a ladder of exponents with a
//! mirror-shaped lobe (−C_xy = C_z), so no start needs to be given.

use nalgebra::{Matrix4, SymmetricEigen, Vector4};
use rayon::prelude::*;

use crate::brdf::{Lafortune, LafortuneChannel, Lobe};

/// One reflectance sample as a fit with a fixed normal sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitSample {
    /// `l_x v_x + l_y v_y` in the local frame.
    pub a: f32,
    /// `l_z v_z`.
    pub b: f32,
    /// `l_z`, the cosine the reflectance carries.
    pub lz: f32,
    /// Reflectance `L·d²/I` per channel (the BRDF times `l_z`).
    pub r: [f32; 3],
    /// Inverse variance of `r` per channel.
    pub w: [f32; 3],
}

/// One channel's fit: parameters (ρ_d, C_xy, C_z, N), their covariance and χ².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelFit {
    pub params: Vector4<f64>,
    pub covariance: Matrix4<f64>,
    pub chi2: f64,
}

/// A fitted RGB one-lobe Lafortune BRDF.
#[derive(Debug, Clone, PartialEq)]
pub struct BrdfFit {
    pub brdf: Lafortune,
    pub channels: [ChannelFit; 3],
    /// Number of samples fitted.
    pub samples: usize,
}

/// Exponents tried for the start.
const START_EXPONENTS: [f64; 12] = [
    1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 48.0, 64.0, 96.0, 128.0, 256.0, 512.0,
];
/// Bounds kept during the iteration.
pub(crate) const MIN_EXPONENT: f64 = 0.5;
const MAX_EXPONENT: f64 = 5000.0;
/// Largest albedo of a lobe, loose: 1 conserves energy for a Phong lobe.
const MAX_LOBE_ALBEDO: f64 = 4.0;
const MAX_ITERATIONS: usize = 60;
/// Below this many samples a sum runs on one thread.
const PARALLEL_ABOVE: usize = 8192;

impl BrdfFit {
    /// Parameters of all channels: `[ρ_d, C_xy, C_z, N]` of red, green, blue.
    pub fn parameter_vector(&self) -> [f64; 12] {
        let mut p = [0.0; 12];
        for (c, fit) in self.channels.iter().enumerate() {
            p[4 * c..4 * c + 4].copy_from_slice(fit.params.as_slice());
        }
        p
    }

    /// Total χ² of the fit.
    pub fn chi2(&self) -> f64 {
        self.channels.iter().map(|c| c.chi2).sum()
    }

    /// Standard deviation of parameter `k` (0 ρ_d, 1 C_xy, 2 C_z, 3 N) of channel `c`.
    pub fn sigma(&self, c: usize, k: usize) -> f64 {
        self.channels[c].covariance[(k, k)].max(0.0).sqrt()
    }
}

/// The channel's Lafortune parameters from (ρ_d, C_xy, C_z, N).
pub fn channel_from(params: &Vector4<f64>) -> LafortuneChannel {
    LafortuneChannel {
        rho_d: params[0],
        lobes: vec![Lobe {
            cxy: params[1],
            cz: params[2],
            n: params[3],
        }],
    }
}

/// Model value and Jacobian of one sample for one channel.
#[inline]
fn model(p: &Vector4<f64>, s: &FitSample) -> (f64, Vector4<f64>) {
    let (a, b, lz) = (f64::from(s.a), f64::from(s.b), f64::from(s.lz));
    let base = p[1] * a + p[2] * b;
    if base > 0.0 {
        let power = base.powf(p[3]);
        let d_base = p[3] * power / base;
        (
            lz * (p[0] + power),
            Vector4::new(lz, lz * d_base * a, lz * d_base * b, lz * power * base.ln()),
        )
    } else {
        (lz * p[0], Vector4::new(lz, 0.0, 0.0, 0.0))
    }
}

/// χ² of one sample under a channel's parameters, summed over the three channels of `brdf`.
pub fn sample_chi2(params: &[Vector4<f64>; 3], s: &FitSample) -> f64 {
    (0..3)
        .map(|c| {
            let (value, _) = model(&params[c], s);
            let e = f64::from(s.r[c]) - value;
            f64::from(s.w[c]) * e * e
        })
        .sum()
}

#[derive(Clone, Copy)]
struct Normal {
    jtj: Matrix4<f64>,
    jtr: Vector4<f64>,
    chi2: f64,
}

impl Normal {
    fn zero() -> Self {
        Self {
            jtj: Matrix4::zeros(),
            jtr: Vector4::zeros(),
            chi2: 0.0,
        }
    }

    fn add(mut self, other: Self) -> Self {
        self.jtj += other.jtj;
        self.jtr += other.jtr;
        self.chi2 += other.chi2;
        self
    }
}

fn accumulate(samples: &[FitSample], c: usize, p: &Vector4<f64>) -> Normal {
    let fold = |mut acc: Normal, s: &FitSample| {
        let w = f64::from(s.w[c]);
        if w > 0.0 {
            let (value, j) = model(p, s);
            let e = f64::from(s.r[c]) - value;
            acc.jtj += w * j * j.transpose();
            acc.jtr += w * e * j;
            acc.chi2 += w * e * e;
        }
        acc
    };
    if samples.len() > PARALLEL_ABOVE {
        samples
            .par_iter()
            .fold(Normal::zero, fold)
            .reduce(Normal::zero, Normal::add)
    } else {
        samples.iter().fold(Normal::zero(), fold)
    }
}

fn chi2_of(samples: &[FitSample], c: usize, p: &Vector4<f64>) -> f64 {
    let one = |s: &FitSample| {
        let (value, _) = model(p, s);
        let e = f64::from(s.r[c]) - value;
        f64::from(s.w[c]) * e * e
    };
    if samples.len() > PARALLEL_ABOVE {
        samples.par_iter().map(one).sum()
    } else {
        samples.iter().map(one).sum()
    }
}

/// Weighted linear least squares of `r/l_z = ρ + k·m^N` (m = b − a, the cosine to the mirror
/// direction) per channel for each start exponent; the exponent with least χ² over all channels.
fn start(samples: &[FitSample]) -> [Vector4<f64>; 3] {
    let mut best = (f64::INFINITY, [Vector4::zeros(); 3]);
    for &n in &START_EXPONENTS {
        let mut total = 0.0;
        let mut params = [Vector4::zeros(); 3];
        for (c, param) in params.iter_mut().enumerate() {
            let (p, chi) = scaled_lobe(samples, c, -1.0, 1.0, n);
            total += chi;
            *param = p;
        }
        if total < best.0 {
            best = (total, params);
        }
    }
    best.1
}

/// Channel `c`'s best ρ_d and lobe amplitude for the lobe shape `(u·a + v·b)^N` (max(|u|, |v|)
/// = 1), by weighted linear least squares with both non-negative; the parameters and their χ².
fn scaled_lobe(samples: &[FitSample], c: usize, u: f64, v: f64, n: f64) -> (Vector4<f64>, f64) {
    // Normal equations of the 2×2 problem in (ρ, k), rows lz and lz·(u·a + v·b)^N.
    let (mut s11, mut s12, mut s22, mut t1, mut t2, mut rr) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for s in samples {
        let w = f64::from(s.w[c]);
        let (lz, r) = (f64::from(s.lz), f64::from(s.r[c]));
        let m = u * f64::from(s.a) + v * f64::from(s.b);
        let g = if m > 0.0 { lz * m.powf(n) } else { 0.0 };
        s11 += w * lz * lz;
        s12 += w * lz * g;
        s22 += w * g * g;
        t1 += w * lz * r;
        t2 += w * g * r;
        rr += w * r * r;
    }
    let det = s11 * s22 - s12 * s12;
    let (mut rho, mut k) = if det > 1e-12 * s11 * s22 && det > 0.0 {
        ((s22 * t1 - s12 * t2) / det, (s11 * t2 - s12 * t1) / det)
    } else {
        (t1 / s11.max(1e-300), 0.0)
    };
    if k < 0.0 || rho < 0.0 {
        // Either at its bound: the better of the two one-parameter fits.
        let rho_only = (t1 / s11.max(1e-300)).max(0.0);
        let k_only = (t2 / s22.max(1e-300)).max(0.0);
        let chi_rho = rr - 2.0 * rho_only * t1 + rho_only * rho_only * s11;
        let chi_k = rr - 2.0 * k_only * t2 + k_only * k_only * s22;
        (rho, k) = if chi_rho <= chi_k {
            (rho_only, 0.0)
        } else {
            (0.0, k_only)
        };
    }
    let chi = rr - 2.0 * (rho * t1 + k * t2) + rho * rho * s11 + 2.0 * rho * k * s12 + k * k * s22;
    // A lobe with (almost) no amplitude keeps a small one, so its derivatives are not all 0.
    let peak = k.max(1e-4 * rho.max(1e-6));
    let scale = peak.powf(1.0 / n);
    (Vector4::new(rho, u * scale, v * scale, n), chi)
}

/// Channel `c` started from another channel's lobe shape and exponent, amplitudes refitted.
fn start_from_other(samples: &[FitSample], c: usize, other: &Vector4<f64>) -> Vector4<f64> {
    let size = other[1].abs().max(other[2].abs()).max(1e-300);
    scaled_lobe(samples, c, other[1] / size, other[2] / size, other[3]).0
}

/// Keep the parameters physical: ρ_d ≥ 0, N within its bounds, and the lobe's peak
/// max(|C_xy|, |C_z|)^N at most `MAX_LOBE_ALBEDO`·(N + 2)/2π, the peak of a Phong lobe of that
/// albedo (without it a lobe seen by few samples can run to values that overflow).
fn clamp(p: &mut Vector4<f64>) {
    p[0] = p[0].max(0.0);
    p[3] = p[3].clamp(MIN_EXPONENT, MAX_EXPONENT);
    let n = p[3];
    let limit = (MAX_LOBE_ALBEDO * (n + 2.0) / (2.0 * std::f64::consts::PI)).powf(1.0 / n);
    let size = p[1].abs().max(p[2].abs());
    if size > limit {
        p[1] *= limit / size;
        p[2] *= limit / size;
    }
}

/// Levenberg–Marquardt from `p` for channel `c`.
fn refine(samples: &[FitSample], c: usize, mut p: Vector4<f64>) -> ChannelFit {
    // A start LM cannot improve on is the result: it must be physical too.
    clamp(&mut p);
    let mut normal = accumulate(samples, c, &p);
    let mut lambda = 1e-3;
    for _ in 0..MAX_ITERATIONS {
        let mut damped = normal.jtj;
        for k in 0..4 {
            damped[(k, k)] += lambda * normal.jtj[(k, k)].max(1e-300);
        }
        let Some(step) = damped.cholesky().map(|ch| ch.solve(&normal.jtr)) else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
            continue;
        };
        let mut trial = p + step;
        clamp(&mut trial);
        let chi2 = chi2_of(samples, c, &trial);
        if chi2 < normal.chi2 {
            let gain = (normal.chi2 - chi2) / normal.chi2.max(1e-300);
            p = trial;
            normal = accumulate(samples, c, &p);
            lambda = (lambda / 3.0).max(1e-9);
            if gain < 1e-10 {
                break;
            }
        } else {
            lambda *= 4.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    let dof = samples
        .iter()
        .filter(|s| s.w[c] > 0.0)
        .count()
        .saturating_sub(4);
    let reduced = if dof > 0 {
        normal.chi2 / dof as f64
    } else {
        1.0
    };
    ChannelFit {
        params: p,
        covariance: pseudo_inverse(&normal.jtj) * reduced.max(1.0),
        chi2: normal.chi2,
    }
}

/// Moore–Penrose inverse of a symmetric positive semi-definite 4×4 matrix; eigenvalues below
/// 1e-12 of the largest are treated as zero (their directions get a huge variance instead).
pub fn pseudo_inverse(m: &Matrix4<f64>) -> Matrix4<f64> {
    let eigen = SymmetricEigen::new(*m);
    let largest = eigen.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b));
    let mut inverse = Matrix4::zeros();
    for k in 0..4 {
        let value = eigen.eigenvalues[k];
        let v = eigen.eigenvectors.column(k);
        let inv = if value > 1e-12 * largest && value > 0.0 {
            1.0 / value
        } else {
            1e30
        };
        inverse += inv * v * v.transpose();
    }
    inverse
}

/// Fit one lobe per channel to `samples`; from the linear start unless `init` is given.
///
/// A channel whose lobe ends far from another channel's (exponents more than 10 % apart) is
/// refitted from that channel's lobe shape too, and the lower χ² is kept: one channel's LM can
/// settle with a dead lobe (never positive, N at its lower bound, ρ_d taking the mean) that its
/// neighbours' lobes show to be a local minimum.
pub fn fit_brdf(samples: &[FitSample], init: Option<&BrdfFit>) -> BrdfFit {
    let starts = init.map_or_else(|| start(samples), |fit| fit.channels.map(|c| c.params));
    let first: Vec<ChannelFit> = (0..3)
        .into_par_iter()
        .map(|c| refine(samples, c, starts[c]))
        .collect();
    let channels: Vec<ChannelFit> = (0..3)
        .into_par_iter()
        .map(|c| {
            let mut best = first[c];
            for other in &first {
                let (n, n_other) = (first[c].params[3], other.params[3]);
                if (n - n_other).abs() <= 0.1 * n.max(n_other) {
                    continue;
                }
                let retry = refine(samples, c, start_from_other(samples, c, &other.params));
                if retry.chi2 < best.chi2 {
                    best = retry;
                }
            }
            best
        })
        .collect();
    let channels = [channels[0], channels[1], channels[2]];
    BrdfFit {
        brdf: Lafortune {
            channels: channels.map(|c| channel_from(&c.params)),
        },
        channels,
        samples: samples.len(),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use nalgebra::Vector3;
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal as Gauss};
    use rand_pcg::Pcg64;

    use super::*;

    #[test]
    fn fits_stay_physical_and_finite() {
        let mut p = Vector4::new(-0.05, -1.4, 1.4, 9000.0);
        clamp(&mut p);
        assert_eq!((p[0], p[3]), (0.0, MAX_EXPONENT));
        let peak = p[1].abs().max(p[2].abs()).powf(p[3]);
        let bound = MAX_LOBE_ALBEDO * (p[3] + 2.0) / (2.0 * std::f64::consts::PI);
        assert!(
            peak.is_finite() && peak <= bound * (1.0 + 1e-9),
            "{peak} > {bound}"
        );
        // A physical lobe is left as it is.
        let mut q = Vector4::new(0.2, -0.9, 0.9, 30.0);
        clamp(&mut q);
        assert_eq!(q, Vector4::new(0.2, -0.9, 0.9, 30.0));
    }

    /// A start whose lobe no sample sees (LM has nothing to move it with) is still bounded: a
    /// channel restarted from a neighbour's lobe shape once kept C_xy = -85 at N = 2.9, and
    /// relit held-out views 40 times too bright.
    #[test]
    fn a_start_no_sample_sees_is_kept_physical() {
        // Dyadic values, exact in f32: the start already fits the data exactly (χ² = 0), so
        // LM accepts no step and the start itself is the result.
        let samples: Vec<FitSample> = (0..48)
            .map(|k| {
                let lz = 0.25 + 0.0625 * (k % 8) as f32;
                FitSample {
                    a: 0.375,
                    b: lz * 0.875,
                    lz,
                    r: [0.125 * lz; 3],
                    w: [1.0; 3],
                }
            })
            .collect();
        // C_xy·a + C_z·b < 0 for every sample: the lobe is zero where there are data.
        let start = Vector4::new(0.125, -85.0, 1.0, 2.87);
        let fit = refine(&samples, 0, start);
        let p = fit.params;
        let peak = p[1].abs().max(p[2].abs()).powf(p[3]);
        let bound = MAX_LOBE_ALBEDO * (p[3] + 2.0) / (2.0 * std::f64::consts::PI);
        assert!(peak <= bound * (1.0 + 1e-9), "{p:?}: peak {peak} > {bound}");
        assert!((p[0] - 0.125).abs() < 1e-3, "ρ_d {}", p[0]);
    }

    pub fn hemisphere(rng: &mut Pcg64) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(0.05..1.0),
            );
            if v.norm() <= 1.0 && v.norm() > 0.2 {
                return v.normalize();
            }
        }
    }

    /// Samples of `brdf` at random directions, a fraction near the mirror direction, with
    /// Gaussian noise of relative σ `noise` and their true inverse variances.
    pub fn synthetic(brdf: &Lafortune, count: usize, noise: f64, seed: u64) -> Vec<FitSample> {
        let mut rng = Pcg64::seed_from_u64(seed);
        (0..count)
            .map(|k| {
                let l = hemisphere(&mut rng);
                let v = if k % 3 == 0 {
                    let mirror = Vector3::new(-l.x, -l.y, l.z);
                    (mirror + 0.15 * hemisphere(&mut rng)).normalize()
                } else {
                    hemisphere(&mut rng)
                };
                let f = brdf.eval(&l, &v);
                let mut r = [0.0f32; 3];
                let mut w = [0.0f32; 3];
                for c in 0..3 {
                    let truth = f[c] * l.z;
                    let sigma = noise * truth + 1e-4;
                    r[c] = (truth + Gauss::new(0.0, sigma).unwrap().sample(&mut rng)) as f32;
                    w[c] = (1.0 / (sigma * sigma)) as f32;
                }
                FitSample {
                    a: (l.x * v.x + l.y * v.y) as f32,
                    b: (l.z * v.z) as f32,
                    lz: l.z as f32,
                    r,
                    w,
                }
            })
            .collect()
    }

    fn phong(rho: [f64; 3], n: f64) -> Lafortune {
        Lafortune::grey_lobes(rho, vec![Lafortune::phong_lobe(n)])
    }

    #[test]
    fn recovers_a_phong_material_from_noisy_samples_without_a_start() {
        for (seed, n) in [(1, 36.2), (2, 60.2), (3, 8.0)] {
            let truth = phong([0.15, 0.3, 0.1], n);
            let samples = synthetic(&truth, 4000, 0.01, seed);
            let fit = fit_brdf(&samples, None);
            for c in 0..3 {
                let p = fit.channels[c].params;
                let t = truth.channels[c].params();
                assert!((p[0] - t[0]).abs() / t[0] < 0.01, "ρ {p:?} vs {t:?}");
                assert!((p[3] - t[3]).abs() / t[3] < 0.02, "N {p:?} vs {t:?}");
            }
        }
    }

    /// A channel started where LM ends with a dead lobe (C_z < 0, N at its bound, ρ_d taking
    /// the mean) is brought to the truth by its neighbours' lobes.
    #[test]
    fn a_channel_with_a_dead_lobe_takes_its_neighbours_lobe() {
        let truth = phong([0.2, 0.2, 0.2], 40.0);
        let samples = synthetic(&truth, 1500, 0.01, 11);
        let good = fit_brdf(&samples, None);
        let mut stuck = good.clone();
        stuck.channels[0].params = Vector4::new(0.1, -1.0, 0.2, MIN_EXPONENT);
        let first = refine(&samples, 0, stuck.channels[0].params);
        assert!(
            first.params[3] < 1.0 && first.params[2] < 0.0,
            "LM alone leaves the minimum: {:?}",
            first.params
        );
        let fit = fit_brdf(&samples, Some(&stuck));
        let p = fit.channels[0].params;
        assert!((p[3] - 40.0).abs() < 1.0, "N {p:?}");
        assert!((p[0] - 0.2).abs() < 0.004, "ρ {p:?}");
    }

    /// Errors divided by the reported σ behave like a unit normal over many noisy fits.
    #[test]
    fn the_covariance_predicts_the_scatter_of_the_fitted_parameters() {
        let truth = phong([0.15, 0.3, 0.1], 42.2);
        let mut z = Vec::new();
        for seed in 0..40 {
            let fit = fit_brdf(&synthetic(&truth, 600, 0.02, 100 + seed), None);
            for c in 0..3 {
                let t = truth.channels[c].params();
                for k in [0, 3] {
                    z.push((fit.channels[c].params[k] - t[k]) / fit.sigma(c, k));
                }
            }
        }
        let mean_square = z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64;
        let within_2 = z.iter().filter(|v| v.abs() < 2.0).count() as f64 / z.len() as f64;
        assert!((0.6..1.6).contains(&mean_square), "mean z² {mean_square}");
        assert!(within_2 > 0.88, "{within_2} within 2σ");
    }

    #[test]
    fn a_lobe_never_seen_has_a_huge_variance_not_a_confident_value() {
        let truth = phong([0.2; 3], 100.0);
        // Only samples far from the mirror direction: the lobe is never lit.
        let samples: Vec<FitSample> = synthetic(&truth, 3000, 0.01, 9)
            .into_iter()
            .filter(|s| f64::from(s.b - s.a) < 0.5)
            .collect();
        let fit = fit_brdf(&samples, None);
        assert!((fit.channels[1].params[0] - 0.2).abs() < 0.005);
        assert!(
            fit.sigma(1, 3) > 10.0,
            "σ(N) {} for an unseen lobe",
            fit.sigma(1, 3)
        );
    }

    #[test]
    fn pseudo_inverse_inverts_full_rank_and_blows_up_null_directions() {
        let m = Matrix4::from_diagonal(&Vector4::new(4.0, 2.0, 1.0, 0.0));
        let p = pseudo_inverse(&m);
        assert!((p[(0, 0)] - 0.25).abs() < 1e-12 && (p[(2, 2)] - 1.0).abs() < 1e-12);
        assert!(p[(3, 3)] > 1e20);
    }
}
