//! Per-texel Hessians of the one-lobe monochrome Lafortune model (seed eq. A.1) and their
//! uncertainty (sections 7.4–7.6).
//!
//! The model is `f = ρ_d + (C_xy (l_x v_x + l_y v_y) + C_z l_z v_z)^N` in the texel's local
//! frame, β = (ρ_d, C_xy, C_z, N). Each sample adds `w · g gᵀ` with g = ∂f/∂β and w its weight
//! (inverse variance times the cosine weights of section 7.6.2), so a texel's matrix is the
//! Gauss–Newton normal matrix `JᵀWJ` of every sample so far, and its pseudo-inverse the
//! parameters' covariance. The seed's Appendix A writes ∂f/∂N with an extra factor N; the
//! derivative of x^N by N is x^N ln x, used here. Memory per texel is ten numbers, whatever
//! the number of views.

use nalgebra::{Matrix4, SymmetricEigen, Vector3, Vector4};

/// Parameters of the one-lobe monochrome Lafortune model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LobeParams {
    pub rho_d: f64,
    pub cxy: f64,
    pub cz: f64,
    pub n: f64,
}

impl LobeParams {
    pub fn as_vector(&self) -> Vector4<f64> {
        Vector4::new(self.rho_d, self.cxy, self.cz, self.n)
    }

    fn base(&self, l: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
        self.cxy * (l.x * v.x + l.y * v.y) + self.cz * l.z * v.z
    }

    /// BRDF value for local-frame unit directions to the light and the viewer (z = normal).
    pub fn eval(&self, l: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
        let base = self.base(l, v);
        self.rho_d + if base > 0.0 { base.powf(self.n) } else { 0.0 }
    }

    /// ∂f/∂β at (l, v); the lobe's three entries are 0 where the lobe is.
    pub fn gradient(&self, l: &Vector3<f64>, v: &Vector3<f64>) -> Vector4<f64> {
        let base = self.base(l, v);
        if base <= 0.0 {
            return Vector4::new(1.0, 0.0, 0.0, 0.0);
        }
        let power = base.powf(self.n);
        let d = self.n * power / base;
        Vector4::new(
            1.0,
            d * (l.x * v.x + l.y * v.y),
            d * l.z * v.z,
            power * base.ln(),
        )
    }
}

/// Largest angle (degrees) between the normal and the light or the viewer of a sample that
/// counts (section 7.6.2).
pub const CUT_OFF_DEG: f64 = 80.0;

/// Weight of a sample by its angles: cos θ_l · cos θ_v, 0 beyond `CUT_OFF_DEG` (section 7.6.2).
pub fn cosine_weight(l: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
    let limit = CUT_OFF_DEG.to_radians().cos();
    if l.z < limit || v.z < limit {
        0.0
    } else {
        l.z * v.z
    }
}

/// One texel's accumulated Hessian `Σ w g gᵀ` (its upper triangle) and sample count.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TexelHessian {
    upper: [f64; 10],
    pub samples: u32,
}

/// Index of (i, j), i ≤ j, in the upper triangle.
const fn slot(i: usize, j: usize) -> usize {
    i * 4 - i * (i + 1) / 2 + j
}

impl TexelHessian {
    /// Add one sample seen from `v` under `l` (local frame) with inverse variance `inverse_variance`;
    /// the cosine weights apply, so samples past the cut-off add nothing.
    pub fn add(
        &mut self,
        params: &LobeParams,
        l: &Vector3<f64>,
        v: &Vector3<f64>,
        inverse_variance: f64,
    ) {
        let w = inverse_variance * cosine_weight(l, v);
        if w.is_nan() || w <= 0.0 {
            return;
        }
        let g = params.gradient(l, v);
        for i in 0..4 {
            for j in i..4 {
                self.upper[slot(i, j)] += w * g[i] * g[j];
            }
        }
        self.samples += 1;
    }

    /// The sum of two texels' (or two views') matrices.
    pub fn merged(&self, other: &TexelHessian) -> TexelHessian {
        let mut out = *self;
        (0..10).for_each(|k| out.upper[k] += other.upper[k]);
        out.samples += other.samples;
        out
    }

    pub fn matrix(&self) -> Matrix4<f64> {
        Matrix4::from_fn(|i, j| self.upper[slot(i.min(j), i.max(j))])
    }
}

/// Eigenvalues of a Hessian at most this fraction of its largest count as zero.
pub const RANK_TOLERANCE: f64 = 1e-9;
/// The seed's stand-in for an infinite covariance (section 7.5).
pub const INFINITE: f64 = 1e9;

/// A texel's uncertainty: the rank of its Hessian and the Frobenius norm of the pseudo-inverse
/// over the measured directions; `score` orders any two texels or two moments of one texel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uncertainty {
    pub rank: u8,
    pub covariance_norm: f64,
    /// `covariance_norm` at full rank; below it (4 − k)·`INFINITE` plus the norm so far (capped
    /// at half of `INFINITE`), so each rank gained outweighs any shrinking at one rank, and every
    /// rank gained counts the same. This is the seed's F(k ≤ L) = Inf − σ_k, written as a value
    /// whose decrease is the gain. The seed's other choice, 10^(L−k)·(Inf − σ_k), favours low ranks
    /// so strongly that on sphere5 (64² atlas, 12 views) no texel reached full rank, while
    /// random views gave 109 texels full rank.
    pub score: f64,
}

/// Rank and covariance norm of `hessian`.
pub fn uncertainty(hessian: &TexelHessian) -> Uncertainty {
    let eigen = SymmetricEigen::new(hessian.matrix());
    let largest = eigen.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b));
    let kept: Vec<f64> = if largest > 0.0 && largest.is_finite() {
        eigen
            .eigenvalues
            .iter()
            .copied()
            .filter(|&e| e > RANK_TOLERANCE * largest)
            .collect()
    } else {
        Vec::new()
    };
    let rank = kept.len() as u8;
    let covariance_norm = if kept.is_empty() {
        f64::INFINITY
    } else {
        kept.iter().map(|e| 1.0 / (e * e)).sum::<f64>().sqrt()
    };
    let score = if rank == 4 {
        covariance_norm
    } else {
        let finite = if covariance_norm.is_finite() {
            covariance_norm.min(0.5 * INFINITE)
        } else {
            0.0
        };
        f64::from(4 - rank) * INFINITE + finite
    };
    Uncertainty {
        rank,
        covariance_norm,
        score,
    }
}

/// The covariance `H⁺` of a full-rank texel.
pub fn covariance(hessian: &TexelHessian) -> Option<Matrix4<f64>> {
    hessian.matrix().try_inverse()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64;

    const TRUTH: LobeParams = LobeParams {
        rho_d: 0.3,
        cxy: -0.8,
        cz: 0.8,
        n: 10.0,
    };

    fn direction(rng: &mut Pcg64) -> Vector3<f64> {
        let (phi, z) = (
            rng.random_range(0.0f64..std::f64::consts::TAU),
            rng.random_range(0.2f64..1.0),
        );
        let r = (1.0 - z * z).sqrt();
        Vector3::new(r * phi.cos(), r * phi.sin(), z)
    }

    /// Pairs of (l, v), every third near the mirror direction so the lobe is seen.
    fn pairs(count: usize, seed: u64) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let mut rng = Pcg64::seed_from_u64(seed);
        (0..count)
            .map(|k| {
                let l = direction(&mut rng);
                let v = if k % 3 == 0 {
                    let mirror = Vector3::new(-l.x, -l.y, l.z);
                    (mirror + 0.2 * direction(&mut rng)).normalize()
                } else {
                    direction(&mut rng)
                };
                (l, v)
            })
            .collect()
    }

    #[test]
    fn the_gradient_matches_finite_differences() {
        let (l, v) = (
            Vector3::new(0.3, 0.1, 0.95).normalize(),
            Vector3::new(-0.25, -0.1, 0.96).normalize(),
        );
        let g = TRUTH.gradient(&l, &v);
        let p = TRUTH.as_vector();
        for k in 0..4 {
            let h = 1e-6 * p[k].abs().max(1.0);
            let at = |x: f64| {
                let mut q = p;
                q[k] = x;
                LobeParams {
                    rho_d: q[0],
                    cxy: q[1],
                    cz: q[2],
                    n: q[3],
                }
                .eval(&l, &v)
            };
            let numeric = (at(p[k] + h) - at(p[k] - h)) / (2.0 * h);
            assert!(
                (numeric - g[k]).abs() <= 1e-6 * numeric.abs().max(1e-3),
                "∂f/∂β{k}: {} vs {numeric}",
                g[k]
            );
        }
    }

    /// Diffuse-only samples (far from the mirror direction) leave the lobe unmeasured: rank 1;
    /// highlight samples bring the rank to 4 (section 7.7, "highlights have to be observed").
    #[test]
    fn the_rank_grows_past_one_only_with_highlights() {
        let mut rng = Pcg64::seed_from_u64(3);
        let mut h = TexelHessian::default();
        let mut added = 0;
        while added < 30 {
            let (l, v) = (direction(&mut rng), direction(&mut rng));
            let base = TRUTH.cxy * (l.x * v.x + l.y * v.y) + TRUTH.cz * l.z * v.z;
            if base > 0.0 {
                continue;
            }
            h.add(&TRUTH, &l, &v, 1.0);
            added += 1;
        }
        let before = uncertainty(&h);
        assert_eq!(before.rank, 1);
        for (l, v) in pairs(30, 4).into_iter().step_by(3) {
            h.add(&TRUTH, &l, &v, 1.0);
        }
        let after = uncertainty(&h);
        assert_eq!(after.rank, 4);
        assert!(after.score < before.score / 1e3, "{before:?} → {after:?}");
    }

    /// Samples beyond 80° from the normal add nothing.
    #[test]
    fn grazing_samples_are_cut_off() {
        let mut h = TexelHessian::default();
        let grazing = Vector3::new(85f64.to_radians().sin(), 0.0, 85f64.to_radians().cos());
        h.add(&TRUTH, &grazing, &Vector3::z(), 1.0);
        assert_eq!(h.samples, 0);
        assert_eq!(uncertainty(&h).rank, 0);
        assert!(uncertainty(&h).covariance_norm.is_infinite());
    }

    /// The covariance predicts the fit: the Gauss–Newton fit of noisy samples, scattered over
    /// many noise draws, has errors whose ratio to the covariance's σ behaves like a unit normal.
    #[test]
    fn the_covariance_predicts_the_scatter_of_fitted_parameters() {
        let directions = pairs(90, 9);
        let sigma = 0.01;
        let mut hessian = TexelHessian::default();
        for (l, v) in &directions {
            // The fit below has no cosine weights; undo them so both see the same weights.
            hessian.add(&TRUTH, l, v, 1.0 / (sigma * sigma * cosine_weight(l, v)));
        }
        let covariance = covariance(&hessian).expect("full rank");
        let mut z: Vec<f64> = Vec::new();
        for seed in 0..60 {
            let mut rng = Pcg64::seed_from_u64(100 + seed);
            let noise = Normal::new(0.0, sigma).unwrap();
            let data: Vec<f64> = directions
                .iter()
                .map(|(l, v)| TRUTH.eval(l, v) + noise.sample(&mut rng))
                .collect();
            // Gauss–Newton from the truth: a few steps converge for this small noise.
            let mut p = TRUTH.as_vector();
            for _ in 0..8 {
                let params = LobeParams {
                    rho_d: p[0],
                    cxy: p[1],
                    cz: p[2],
                    n: p[3],
                };
                let (mut jtj, mut jtr) = (Matrix4::zeros(), Vector4::zeros());
                for ((l, v), y) in directions.iter().zip(&data) {
                    let g = params.gradient(l, v);
                    jtj += g * g.transpose();
                    jtr += g * (y - params.eval(l, v));
                }
                p += jtj.try_inverse().unwrap() * jtr;
            }
            let truth = TRUTH.as_vector();
            for k in 0..4 {
                z.push((p[k] - truth[k]) / covariance[(k, k)].sqrt());
            }
        }
        let mean = z.iter().sum::<f64>() / z.len() as f64;
        let var = z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / z.len() as f64;
        assert!(mean.abs() < 0.3, "mean of z {mean}");
        assert!((0.7..1.4).contains(&var), "variance of z {var}");
    }
}
