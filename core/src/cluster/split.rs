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
use crate::fit::lafortune_fit::{MIN_EXPONENT, channel_from};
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

/// Fits of the darker and the brighter half of `members` (by mean reflectance per unit
/// cosine, all channels), each from the linear start.
fn brightness_pair(set: &SampleSet, members: &[usize]) -> Option<(BrdfFit, BrdfFit)> {
    let brightness = |k: usize| {
        let s = set.of_lumitexel(k);
        let (r, lz) = s.iter().fold((0.0, 0.0), |(r, lz), x| {
            (
                r + f64::from(x.r[0] + x.r[1] + x.r[2]),
                lz + 3.0 * f64::from(x.lz),
            )
        });
        if lz > 0.0 { r / lz } else { 0.0 }
    };
    let mut order: Vec<(f64, usize)> = members.iter().map(|&k| (brightness(k), k)).collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let half = order.len() / 2;
    if half == 0 {
        return None;
    }
    let ids = |part: &[(f64, usize)]| part.iter().map(|p| p.1).collect::<Vec<_>>();
    let (dark, bright) = (ids(&order[..half]), ids(&order[half..]));
    Some((
        fit_brdf(&set.gather(&dark), None),
        fit_brdf(&set.gather(&bright), None),
    ))
}

/// Reassign `members` between `a` and `b` and refit both until stable (at most
/// `RECLUSTER_ROUNDS`); `None` when one side ends empty.
fn recluster_pair(
    mut a: BrdfFit,
    mut b: BrdfFit,
    set: &SampleSet,
    members: &[usize],
) -> Option<(BrdfFit, BrdfFit, Vec<bool>)> {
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
    Some((a, b, side))
}

/// χ² of `members` under the fit of their side.
fn pair_chi2(
    (a, b, side): &(BrdfFit, BrdfFit, Vec<bool>),
    set: &SampleSet,
    members: &[usize],
) -> f64 {
    members
        .iter()
        .zip(side)
        .map(|(&k, &to_a)| {
            let s = set.of_lumitexel(k);
            lumitexel_error(if to_a { a } else { b }, s) * s.len() as f64
        })
        .sum()
}

/// Whether `fit` ended at its bounds in some channel: a dead lobe (N at its floor, or ρ_d at 0
/// beside a lobe standing in for it), as one BRDF for several materials can end.
fn dead(fit: &BrdfFit) -> bool {
    fit.channels
        .iter()
        .any(|c| c.params[3] <= MIN_EXPONENT * (1.0 + 1e-6) || c.params[0] <= 0.0)
}

/// Split cluster `j`, recluster the halves, then all clusters; `None` when it does not split.
/// The halves start from the split direction of eq. 6.6; where the cluster's fit is dead
/// (`dead`) that direction has nothing to split along, so they also start from fits of the
/// darker and the brighter half of its lumitexels, whose brightness still tells materials
/// apart, and the pair with the lower χ² is kept.
pub(crate) fn split_cluster(state: &State, set: &SampleSet, j: usize) -> Option<State> {
    let members = state.members(j);
    let by_direction = split_pair(&state.fits[j], set, &members)
        .and_then(|(a, b)| recluster_pair(a, b, set, &members));
    let by_brightness = dead(&state.fits[j])
        .then(|| brightness_pair(set, &members))
        .flatten()
        .and_then(|(a, b)| recluster_pair(a, b, set, &members));
    let (a, b, side) = [by_direction, by_brightness]
        .into_iter()
        .flatten()
        .min_by(|x, y| pair_chi2(x, set, &members).total_cmp(&pair_chi2(y, set, &members)))?;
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

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64;

    use super::*;
    use crate::brdf::{Lafortune, LafortuneChannel, Lobe};
    use crate::lumitexel::{Lumitexels, RawSample};

    /// 40 lumitexels of a dark and 40 of a bright glossy material (the same lobe), 12 noisy
    /// samples each; the first 40 are the dark ones.
    fn dark_and_bright() -> Lumitexels {
        let material = |rho_d: f64| Lafortune {
            channels: std::array::from_fn(|_| LafortuneChannel {
                rho_d,
                lobes: vec![Lobe {
                    cxy: -1.0,
                    cz: 1.0,
                    n: 20.0,
                }],
            }),
        };
        let mut rng = Pcg64::seed_from_u64(3);
        let direction = |rng: &mut Pcg64| {
            let (phi, z) = (
                rng.random_range(0.0f64..std::f64::consts::TAU),
                rng.random_range(0.2f64..1.0),
            );
            let r = (1.0 - z * z).sqrt();
            Vector3::new(r * phi.cos(), r * phi.sin(), z)
        };
        let mut lumitexels = Lumitexels::default();
        for texel in 0..80u32 {
            let brdf = material(if texel < 40 { 0.03 } else { 0.15 });
            let samples: Vec<RawSample> = (0..12u16)
                .map(|view| {
                    let (l, v) = (direction(&mut rng), direction(&mut rng));
                    let f = brdf.eval(&l, &v);
                    let mut reflectance = [0.0f32; 3];
                    let mut variance = [0.0f32; 3];
                    for c in 0..3 {
                        let truth = f[c] * l.z;
                        let sigma = 0.02 * truth + 1e-4;
                        let noise = Normal::new(0.0, sigma).unwrap().sample(&mut rng);
                        reflectance[c] = (truth + noise) as f32;
                        variance[c] = (sigma * sigma) as f32;
                    }
                    RawSample {
                        view,
                        to_light: l.cast::<f32>().into(),
                        to_viewer: v.cast::<f32>().into(),
                        reflectance,
                        variance,
                    }
                })
                .collect();
            lumitexels.push(texel, Vector3::z(), &samples);
        }
        lumitexels
    }

    /// From a dead one-BRDF fit (ρ_d = 0, a broad lobe at the exponent's floor), the cluster
    /// still splits into the two materials: the brightness halves give the pair.
    #[test]
    fn a_dead_fit_still_splits_by_brightness() {
        let lumitexels = dark_and_bright();
        let members: Vec<usize> = (0..80).collect();
        let set = SampleSet::of(&lumitexels, &members);
        let (dark, bright) = brightness_pair(&set, &members).unwrap();
        let rho = |f: &BrdfFit| f.channels[1].params[0];
        // A highlight makes some dark lumitexels look bright: the halves are not pure, but
        // ordered, and reclustering sorts them out.
        assert!(
            rho(&dark) < 0.5 * rho(&bright),
            "{} {}",
            rho(&dark),
            rho(&bright)
        );

        let mut dead = fit_brdf(&set.samples, None);
        for c in 0..3 {
            dead.channels[c].params = nalgebra::Vector4::new(0.0, -2.3, 0.24, 0.5);
            dead.brdf.channels[c] = channel_from(&dead.channels[c].params);
        }
        let state = State {
            fits: vec![dead],
            assignment: vec![0; 80],
        };
        let split = split_cluster(&state, &set, 0).expect("the dead fit splits");
        assert_eq!(split.fits.len(), 2);
        let first = split.assignment[0];
        let pure = (0..80).all(|k| (split.assignment[k] == first) == (k < 40));
        assert!(pure, "{:?}", split.assignment);
    }
}
