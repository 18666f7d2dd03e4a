//! Texels their own samples cannot place: where the best and second-best clusters explain a
//! lumitexel's samples within `AMBIGUOUS_CHI2` of each other (no highlight seen, say), the
//! texel takes the cluster of the nearest decisive texel of its chart when that cluster is
//! itself within `AMBIGUOUS_CHI2` of the best; materials come in patches, and a lumitexel that
//! missed the highlight says nothing against its neighbours'.

use std::collections::VecDeque;

use rayon::prelude::*;

use crate::atlas::Atlas;
use crate::fit::BrdfFit;
use crate::lumitexel::Lumitexels;

use super::lumitexel_error;

/// Total χ² by which a lumitexel's best cluster must beat every other for the lumitexel to
/// decide its own material (a likelihood ratio of e² ≈ 7.4).
pub const AMBIGUOUS_CHI2: f64 = 4.0;

/// Total χ² of lumitexel `i`'s samples under `fit`.
fn total_chi2(lumitexels: &Lumitexels, i: usize, fit: &BrdfFit) -> f64 {
    let samples = lumitexels.fit_samples(i);
    lumitexel_error(fit, &samples) * samples.len() as f64
}

/// Gap in total χ² between lumitexel `i`'s assigned cluster and the best other one.
fn decision_margin(lumitexels: &Lumitexels, i: usize, fits: &[BrdfFit], assigned: u32) -> f64 {
    let own = total_chi2(lumitexels, i, &fits[assigned as usize]);
    fits.iter()
        .enumerate()
        .filter(|&(j, _)| j != assigned as usize)
        .map(|(_, fit)| total_chi2(lumitexels, i, fit) - own)
        .fold(f64::INFINITY, f64::min)
}

/// Give ambiguous lumitexels the cluster of their nearest decisive neighbour (breadth-first over
/// atlas cells, within charts); returns, per lumitexel, whether it was ambiguous.
pub fn settle_ambiguous(
    atlas: &Atlas,
    lumitexels: &Lumitexels,
    fits: &[BrdfFit],
    assignment: &mut [u32],
) -> Vec<bool> {
    let ambiguous: Vec<bool> = (0..lumitexels.len())
        .into_par_iter()
        .map(|i| {
            fits.len() > 1 && decision_margin(lumitexels, i, fits, assignment[i]) < AMBIGUOUS_CHI2
        })
        .collect();
    let mut lumitexel_of = vec![u32::MAX; atlas.texels.len()];
    for (i, &t) in lumitexels.texel.iter().enumerate() {
        lumitexel_of[t as usize] = i as u32;
    }
    // The label each atlas texel carries; decisive lumitexels seed the search.
    let mut label = vec![u32::MAX; atlas.texels.len()];
    let mut queue = VecDeque::new();
    for (i, &t) in lumitexels.texel.iter().enumerate() {
        if !ambiguous[i] {
            label[t as usize] = assignment[i];
            queue.push_back(t as usize);
        }
    }
    while let Some(t) = queue.pop_front() {
        let texel = &atlas.texels[t];
        let (x, y) = (texel.x, texel.y);
        for (nx, ny) in [
            (x.wrapping_sub(1), y),
            (x + 1, y),
            (x, y.wrapping_sub(1)),
            (x, y + 1),
        ] {
            let Some(n) = atlas.texel_at(nx, ny) else {
                continue;
            };
            if label[n] != u32::MAX {
                continue;
            }
            let arriving = label[t];
            label[n] = match lumitexel_of[n] {
                u32::MAX => arriving,
                i => {
                    let i = i as usize;
                    let best = assignment[i];
                    let excess = total_chi2(lumitexels, i, &fits[arriving as usize])
                        - total_chi2(lumitexels, i, &fits[best as usize]);
                    if excess < AMBIGUOUS_CHI2 {
                        assignment[i] = arriving;
                    }
                    assignment[i]
                }
            };
            queue.push_back(n);
        }
    }
    ambiguous
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atlas::{AtlasOptions, build};
    use crate::fit::fit_brdf;
    use crate::lumitexel::RawSample;
    use crate::objects::builtin;
    use crate::reconstruct::bench::synthetic_lumitexels;

    /// On sphere5 with few samples per texel, texels that saw no highlight join their patch's
    /// material: the share of texels assigned their true material rises well above chance.
    #[test]
    fn ambiguous_texels_join_their_patch() {
        let object = builtin("sphere5").unwrap();
        let atlas = build(&object.mesh, 64, &AtlasOptions::default()).unwrap();
        // Six samples per texel, two near the mirror direction; most texels lose those two.
        let all = synthetic_lumitexels(&object, &atlas, atlas.texels.len(), 6, 0.01, 4);
        let mut lumitexels = Lumitexels::default();
        lumitexels.start.push(0);
        for i in 0..all.len() {
            let kept: Vec<RawSample> = all
                .samples(i)
                .filter(|&s| all.texel[i].is_multiple_of(7) || !all.view[s].is_multiple_of(3))
                .map(|s| RawSample {
                    view: all.view[s],
                    to_light: all.to_light[s],
                    to_viewer: all.to_viewer[s],
                    reflectance: all.reflectance[s],
                    variance: all.variance[s],
                })
                .collect();
            lumitexels.push(all.texel[i], all.normal[i], &kept);
        }
        // The five true materials, fitted each to its own texels.
        let truth: Vec<usize> = lumitexels
            .texel
            .iter()
            .map(|&t| {
                let texel = &atlas.texels[t as usize];
                object
                    .brdf
                    .material_at(&atlas.mesh.surface_point(texel.triangle, texel.barycentric))
            })
            .collect();
        let fits: Vec<BrdfFit> = (0..5)
            .map(|m| {
                let mut samples = Vec::new();
                (0..lumitexels.len())
                    .filter(|&i| truth[i] == m)
                    .for_each(|i| lumitexels.fit_samples_into(i, &mut samples));
                fit_brdf(&samples, None)
            })
            .collect();
        let mut assignment = super::super::assign_all(&lumitexels, &fits);
        let correct = |a: &[u32]| {
            a.iter()
                .zip(&truth)
                .filter(|(a, t)| **a as usize == **t)
                .count() as f64
                / a.len() as f64
        };
        let before = correct(&assignment);
        let ambiguous = settle_ambiguous(&atlas, &lumitexels, &fits, &mut assignment);
        let after = correct(&assignment);
        let share = ambiguous.iter().filter(|a| **a).count() as f64 / ambiguous.len() as f64;
        assert!(share > 0.2 && share < 0.95, "ambiguous share {share}");
        assert!(
            after > before + 0.1 && after > 0.8,
            "correct before {before:.3}, after {after:.3}"
        );
    }
}
