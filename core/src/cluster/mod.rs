//! Split–recluster–fit clustering of lumitexels into materials (seed section 6.6).
//!
//! The clustering runs on a subset of lumitexels chosen half at random and half by how likely
//! they are to hold a highlight (6.6.1); the cluster with the largest excess χ² is split along
//! the principal axis of the lumitexels' scatter in parameter space (eq. 6.6), the two halves
//! reclustered and refitted until their sizes settle (6.6.3), then every lumitexel of the subset
//! goes to its best cluster (eq. 6.7) until less than 0.5 % move. Without a material count,
//! splitting stops when no split of the three worst clusters lowers the total χ² by at least
//! `min_gain` (those splits are undone). A χ² per sample near 1 is no reason to stop: the misfit of a merged pair of
//! materials sits in the few highlight samples, which the many diffuse ones average away.

pub mod spatial;
mod split;

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::fit::{BrdfFit, FitSample, fit_brdf, sample_chi2};
use crate::lumitexel::Lumitexels;
use crate::reconstruct::Progress;

/// How to cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterOptions {
    /// Clusters wanted; `None`: split while it pays (see the module documentation).
    pub materials: Option<usize>,
    /// Most clusters without a material count.
    pub max_clusters: usize,
    /// Lumitexels in the clustering subset.
    pub subset: usize,
    /// Fraction of the subset chosen for likely highlights.
    pub highlight_fraction: f64,
    /// Smallest relative χ² decrease a split must bring without a material count.
    pub min_gain: f64,
    /// Most lumitexels of one cluster in its final fit.
    pub final_fit_lumitexels: usize,
    pub seed: u64,
}

impl Default for ClusterOptions {
    fn default() -> Self {
        Self {
            materials: None,
            max_clusters: 12,
            subset: 6000,
            highlight_fraction: 0.5,
            min_gain: 0.15,
            final_fit_lumitexels: 60_000,
            seed: 1,
        }
    }
}

/// Clusters tried, in order of excess χ², before splitting stops: the worst-fitted cluster is
/// not always the one that holds two materials (a mixed cluster of few lumitexels can have less
/// excess than a large one with a detailed surface).
const SPLIT_TRIES: usize = 3;

/// The materials found: a fit per cluster and each lumitexel's cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct Clustering {
    pub fits: Vec<BrdfFit>,
    /// Per lumitexel (all of them): index into `fits`.
    pub assignment: Vec<u32>,
    /// The one BRDF fitted to the whole subset before any split.
    pub single: BrdfFit,
    /// χ² per sample and channel of the subset after each accepted split (first: one cluster).
    pub chi2_history: Vec<f64>,
}

/// Samples of a set of lumitexels, flattened, with each lumitexel's range.
pub(crate) struct SampleSet {
    pub samples: Vec<FitSample>,
    pub start: Vec<usize>,
}

impl SampleSet {
    pub fn of(lumitexels: &Lumitexels, members: &[usize]) -> Self {
        let mut samples = Vec::new();
        let mut start = vec![0];
        for &i in members {
            lumitexels.fit_samples_into(i, &mut samples);
            start.push(samples.len());
        }
        Self { samples, start }
    }

    pub fn len(&self) -> usize {
        self.start.len() - 1
    }

    pub fn of_lumitexel(&self, k: usize) -> &[FitSample] {
        &self.samples[self.start[k]..self.start[k + 1]]
    }

    /// Samples of the listed lumitexels (indices into this set).
    pub fn gather(&self, members: &[usize]) -> Vec<FitSample> {
        members
            .iter()
            .flat_map(|&k| self.of_lumitexel(k).iter().copied())
            .collect()
    }
}

/// Mean χ² per sample of `samples` under `fit` (eq. 6.3 with inverse-variance weights).
pub fn lumitexel_error(fit: &BrdfFit, samples: &[FitSample]) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let params = fit.channels.map(|c| c.params);
    samples.iter().map(|s| sample_chi2(&params, s)).sum::<f64>() / samples.len() as f64
}

/// Index of the fit with the least error on `samples`.
pub fn best_cluster(fits: &[BrdfFit], samples: &[FitSample]) -> u32 {
    let mut best = (f64::INFINITY, 0);
    for (j, fit) in fits.iter().enumerate() {
        let e = lumitexel_error(fit, samples);
        if e < best.0 {
            best = (e, j);
        }
    }
    best.1 as u32
}

/// Highlight score: how bright a broad synthetic lobe (cos¹⁶ of the angle to the mirror
/// direction) gets in the lumitexel's best sample.
fn highlight_score(lumitexels: &Lumitexels, i: usize) -> f64 {
    lumitexels
        .fit_samples(i)
        .iter()
        .map(|s| f64::from(s.b - s.a).max(0.0).powi(16))
        .fold(0.0, f64::max)
}

/// The clustering subset: half random, half weighted towards highlights (weighted sampling
/// without replacement by keys u^(1/score)).
fn choose_subset(lumitexels: &Lumitexels, options: &ClusterOptions) -> Vec<usize> {
    let n = lumitexels.len();
    if n <= options.subset {
        return (0..n).collect();
    }
    let mut rng = Pcg64::seed_from_u64(options.seed);
    let by_highlight = (options.subset as f64 * options.highlight_fraction) as usize;
    let scores: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| highlight_score(lumitexels, i))
        .collect();
    let mut keyed: Vec<(f64, usize)> = scores
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            let u: f64 = rng.random_range(1e-12..1.0);
            (u.powf(1.0 / s.max(1e-9)), i)
        })
        .collect();
    keyed.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut chosen: Vec<usize> = keyed[..by_highlight].iter().map(|k| k.1).collect();
    let mut rest: Vec<usize> = keyed[by_highlight..].iter().map(|k| k.1).collect();
    rest.shuffle(&mut rng);
    chosen.extend(rest.into_iter().take(options.subset - by_highlight));
    chosen.sort_unstable();
    chosen
}

/// State of the clustering of the subset.
pub(crate) struct State {
    pub fits: Vec<BrdfFit>,
    /// Per subset lumitexel.
    pub assignment: Vec<u32>,
}

impl State {
    pub fn members(&self, j: usize) -> Vec<usize> {
        (0..self.assignment.len())
            .filter(|&k| self.assignment[k] as usize == j)
            .collect()
    }

    /// Total χ² of the subset under its clusters.
    pub fn chi2(&self, set: &SampleSet) -> f64 {
        (0..set.len())
            .into_par_iter()
            .map(|k| {
                let s = set.of_lumitexel(k);
                lumitexel_error(&self.fits[self.assignment[k] as usize], s) * s.len() as f64
            })
            .sum()
    }

    /// Reassign every subset lumitexel to its best cluster and refit, until < 0.5 % move.
    pub fn global_recluster(&mut self, set: &SampleSet) {
        for _ in 0..6 {
            let next: Vec<u32> = (0..set.len())
                .into_par_iter()
                .map(|k| best_cluster(&self.fits, set.of_lumitexel(k)))
                .collect();
            let moved = next
                .iter()
                .zip(&self.assignment)
                .filter(|(a, b)| a != b)
                .count();
            self.assignment = next;
            self.drop_empty();
            self.refit(set);
            if moved * 200 <= set.len() {
                break;
            }
        }
    }

    /// Remove clusters with no lumitexel, renumbering the assignment.
    fn drop_empty(&mut self) {
        let mut counts = vec![0usize; self.fits.len()];
        self.assignment
            .iter()
            .for_each(|&j| counts[j as usize] += 1);
        let mut renumber = vec![0u32; self.fits.len()];
        let mut kept = Vec::new();
        for (j, fit) in self.fits.drain(..).enumerate() {
            if counts[j] > 0 {
                renumber[j] = kept.len() as u32;
                kept.push(fit);
            }
        }
        self.fits = kept;
        self.assignment
            .iter_mut()
            .for_each(|j| *j = renumber[*j as usize]);
    }

    pub fn refit(&mut self, set: &SampleSet) {
        for j in 0..self.fits.len() {
            let samples = set.gather(&self.members(j));
            if !samples.is_empty() {
                self.fits[j] = fit_brdf(&samples, Some(&self.fits[j]));
            }
        }
    }
}

fn chi2_per_sample(state: &State, set: &SampleSet) -> f64 {
    state.chi2(set) / (3 * set.samples.len()).max(1) as f64
}

/// Cluster the lumitexels into materials.
pub fn cluster(
    lumitexels: &Lumitexels,
    options: &ClusterOptions,
    progress: &dyn Progress,
) -> Clustering {
    let subset = choose_subset(lumitexels, options);
    let set = SampleSet::of(lumitexels, &subset);
    let single = fit_brdf(&set.samples, None);
    let mut state = State {
        fits: vec![single.clone()],
        assignment: vec![0; set.len()],
    };
    let target = options.materials.unwrap_or(options.max_clusters).max(1);
    progress.stage("clustering", target as u64);
    progress.advance(1);
    let mut history = vec![chi2_per_sample(&state, &set)];
    while state.fits.len() < target {
        let before = state.chi2(&set);
        let accepted = split::split_order(&state, &set)
            .into_iter()
            .take(SPLIT_TRIES)
            .filter_map(|j| split::split_cluster(&state, &set, j))
            .map(|next| (next.chi2(&set), next))
            .find(|(after, _)| {
                options.materials.is_some() || before - after >= options.min_gain * before
            });
        let Some((after, next)) = accepted else {
            break;
        };
        state = next;
        history.push(after / (3 * set.samples.len()).max(1) as f64);
        progress.advance(1);
    }
    // Every lumitexel to its best cluster, then each cluster refitted on (up to a bound of) its
    // lumitexels.
    let assignment = assign_all(lumitexels, &state.fits);
    let mut rng = Pcg64::seed_from_u64(options.seed ^ 0x5eed);
    let fits = (0..state.fits.len())
        .map(|j| {
            let mut members: Vec<usize> = (0..lumitexels.len())
                .filter(|&i| assignment[i] as usize == j)
                .collect();
            members.shuffle(&mut rng);
            members.truncate(options.final_fit_lumitexels);
            let samples = SampleSet::of(lumitexels, &members).samples;
            if samples.is_empty() {
                state.fits[j].clone()
            } else {
                fit_brdf(&samples, Some(&state.fits[j]))
            }
        })
        .collect();
    Clustering {
        fits,
        assignment,
        single,
        chi2_history: history,
    }
}

/// Each lumitexel's best cluster (eq. 6.7) about its own normal.
pub fn assign_all(lumitexels: &Lumitexels, fits: &[BrdfFit]) -> Vec<u32> {
    (0..lumitexels.len())
        .into_par_iter()
        .map(|i| best_cluster(fits, &lumitexels.fit_samples(i)))
        .collect()
}
