//! The reconstruction pipeline: lumitexels → clustering → projection → normals → clustering and
//! projection again about the fitted normals → model, timing every stage and measuring the RMS
//! of the seed's Table 6.2 after each.

use std::collections::{BTreeMap, VecDeque};
use std::time::Instant;

use nalgebra::Vector3;

use crate::atlas::Atlas;
use crate::brdf::Lafortune;
use crate::cluster::spatial::settle_ambiguous;
use crate::cluster::{ClusterOptions, Clustering, cluster};
use crate::fit::fit_brdf;
use crate::lumitexel::{AssembleOptions, Lumitexels, assemble};
use crate::material::{ClusterBasis, MaterialModel};
use crate::projection::normals::{NormalOptions, fit_normals};
use crate::projection::{BasisOptions, TexelProjection, bases, project_all};
use crate::reconstruct::{Progress, ReconstructOptions, Reconstruction, View};

/// Why a reconstruction could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReconstructError {
    #[error("no view measured any texel: check the poses, the light and the masks")]
    NoSamples,
    #[error("no views given")]
    NoViews,
    #[error("{views} views exceed the most a reconstruction takes ({max})")]
    TooManyViews { views: usize, max: usize },
}

/// RMS errors of Table 6.2: relative, √(Σ(r − r̂)² / Σ r²) over every sample and channel.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct StageRms {
    pub single: f64,
    pub clusters: f64,
    pub projected: f64,
    /// After principal function analysis; always `None`: the refinement is not implemented.
    pub pfa: Option<f64>,
    /// After the normal fit; `None` where it did not run.
    pub normals: Option<f64>,
}

/// Figures of one reconstruction for report.json.
#[derive(Debug, Clone, PartialEq)]
pub struct Figures {
    pub timings_s: BTreeMap<&'static str, f64>,
    pub rms: StageRms,
    pub lumitexels: usize,
    pub samples: usize,
    pub fits: Vec<crate::fit::BrdfFit>,
    pub chi2_history: Vec<f64>,
    /// Per lumitexel: its samples could not choose its cluster (it took a neighbour's).
    pub ambiguous: Vec<bool>,
}

/// Relative RMS of `predict` against the samples of all lumitexels.
pub fn relative_rms(
    lumitexels: &Lumitexels,
    predict: impl Fn(usize, usize) -> [f64; 3] + Sync,
) -> f64 {
    use rayon::prelude::*;
    let (err, sum) = (0..lumitexels.len())
        .into_par_iter()
        .map(|i| {
            let mut acc = (0.0, 0.0);
            for s in lumitexels.samples(i) {
                let p = predict(i, s);
                for (&reflectance, predicted) in lumitexels.reflectance[s].iter().zip(p) {
                    let r = f64::from(reflectance);
                    acc.0 += (r - predicted).powi(2);
                    acc.1 += r * r;
                }
            }
            acc
        })
        .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    (err / sum.max(1e-300)).sqrt()
}

/// Reflectance `f·l_z` of sample `s` under `brdf` about `normal`.
pub fn predicted(
    lumitexels: &Lumitexels,
    s: usize,
    brdf: &Lafortune,
    normal: &Vector3<f64>,
) -> [f64; 3] {
    let l = Vector3::from(lumitexels.to_light[s]).cast::<f64>();
    let v = Vector3::from(lumitexels.to_viewer[s]).cast::<f64>();
    let lz = l.dot(normal).max(0.0);
    brdf.eval_world(&l, &v, normal).map(|f| f * lz)
}

/// Reflectance of sample `s` under a weighted basis.
fn predicted_weighted(
    lumitexels: &Lumitexels,
    s: usize,
    basis: &[Lafortune],
    weights: &[f64],
    normal: &Vector3<f64>,
) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (brdf, &t) in basis.iter().zip(weights) {
        if t != 0.0 {
            let p = predicted(lumitexels, s, brdf, normal);
            (0..3).for_each(|c| out[c] += t * p[c]);
        }
    }
    out
}

struct Timer(Instant);

impl Timer {
    fn lap(&mut self, timings: &mut BTreeMap<&'static str, f64>, stage: &'static str) {
        *timings.entry(stage).or_default() += self.0.elapsed().as_secs_f64();
        self.0 = Instant::now();
    }
}

/// Most views one reconstruction takes (sample view indices are 16-bit).
pub const MAX_VIEWS: usize = u16::MAX as usize;

/// Reconstruct the material model of `atlas`'s mesh from `views`.
pub fn reconstruct(
    atlas: Atlas,
    views: &[View],
    options: &ReconstructOptions,
    progress: &dyn Progress,
) -> Result<(Reconstruction, Lumitexels, Figures), ReconstructError> {
    if views.is_empty() {
        return Err(ReconstructError::NoViews);
    }
    if views.len() > MAX_VIEWS {
        return Err(ReconstructError::TooManyViews {
            views: views.len(),
            max: MAX_VIEWS,
        });
    }
    let started = Instant::now();
    let lumitexels = assemble(&atlas, views, &AssembleOptions::default(), progress);
    let resampling = started.elapsed().as_secs_f64();
    if lumitexels.is_empty() {
        return Err(ReconstructError::NoSamples);
    }
    let (reconstruction, lumitexels, mut figures) = fit_model(atlas, lumitexels, options, progress);
    figures.timings_s.insert("resampling", resampling);
    Ok((reconstruction, lumitexels, figures))
}

/// Cluster, project and fit normals to assembled lumitexels (every stage after resampling).
pub fn fit_model(
    atlas: Atlas,
    mut lumitexels: Lumitexels,
    options: &ReconstructOptions,
    progress: &dyn Progress,
) -> (Reconstruction, Lumitexels, Figures) {
    let mut timings = BTreeMap::new();
    let mut timer = Timer(Instant::now());
    let cluster_options = ClusterOptions {
        materials: options.materials,
        seed: options.seed,
        ..ClusterOptions::default()
    };
    let (mut clustering, mut ambiguous) =
        cluster_settled(&atlas, &lumitexels, &cluster_options, progress);
    timer.lap(&mut timings, "clustering");
    let mesh_normals: Vec<Vector3<f64>> =
        lumitexels.normal.iter().map(|n| n.cast::<f64>()).collect();
    let mut rms = StageRms {
        single: relative_rms(&lumitexels, |i, s| {
            predicted(&lumitexels, s, &clustering.single.brdf, &mesh_normals[i])
        }),
        clusters: relative_rms(&lumitexels, |i, s| {
            predicted(
                &lumitexels,
                s,
                &clustering.fits[clustering.assignment[i] as usize].brdf,
                &mesh_normals[i],
            )
        }),
        ..StageRms::default()
    };
    timer.lap(&mut timings, "clustering");
    progress.stage("projection", 1);
    let basis_options = BasisOptions::default();
    let mut projected = project_clusters(
        &atlas,
        &lumitexels,
        &clustering,
        &mesh_normals,
        &basis_options,
    );
    rms.projected = projected.rms;
    progress.advance(1);
    timer.lap(&mut timings, "projection");
    let mut normals = mesh_normals.clone();
    if options.normals {
        progress.stage("normals", 1);
        normals = fit_normals(
            &lumitexels,
            &mesh_normals,
            &clustering.assignment,
            &projected.bases,
            &NormalOptions::default(),
        );
        progress.advance(1);
        lumitexels.normal = normals.iter().map(|n| n.cast::<f32>()).collect();
        // The clusters refitted about the new normals, with their bases rebuilt…
        let refitted = Clustering {
            fits: refit(&lumitexels, &clustering, &cluster_options),
            ..clustering.clone()
        };
        let kept = project_clusters(&atlas, &lumitexels, &refitted, &normals, &basis_options);
        // …or clusters found again about them, whichever fits better.
        let (again, again_ambiguous) =
            cluster_settled(&atlas, &lumitexels, &cluster_options, progress);
        progress.stage("reprojection", 1);
        let again_projected =
            project_clusters(&atlas, &lumitexels, &again, &normals, &basis_options);
        // More clusters must earn their place as a split does: by `min_gain` of the RMS.
        let margin = 1.0 + cluster_options.min_gain;
        let (again_rms, kept_rms) = (again_projected.rms, kept.rms);
        let again_better = match again.fits.len().cmp(&refitted.fits.len()) {
            std::cmp::Ordering::Less => again_rms < kept_rms * margin,
            std::cmp::Ordering::Equal => again_rms < kept_rms,
            std::cmp::Ordering::Greater => again_rms * margin < kept_rms,
        };
        if again_better {
            (clustering, ambiguous, projected) = (again, again_ambiguous, again_projected);
        } else {
            (clustering, projected) = (refitted, kept);
        }
        rms.normals = Some(projected.rms);
        progress.advance(1);
        timer.lap(&mut timings, "normals");
    }
    let model = build_model(
        &atlas,
        &lumitexels,
        &clustering.assignment,
        &projected.bases,
        &projected.projections,
        &normals,
    );
    let figures = Figures {
        timings_s: timings,
        rms,
        lumitexels: lumitexels.len(),
        samples: lumitexels.sample_count(),
        fits: clustering.fits.clone(),
        chi2_history: clustering.chi2_history.clone(),
        ambiguous,
    };
    (Reconstruction { atlas, model }, lumitexels, figures)
}

fn weighted_rms(
    lumitexels: &Lumitexels,
    projections: &[TexelProjection],
    assignment: &[u32],
    bases: &[Vec<Lafortune>],
    normals: &[Vector3<f64>],
) -> f64 {
    relative_rms(lumitexels, |i, s| {
        predicted_weighted(
            lumitexels,
            s,
            &bases[assignment[i] as usize],
            &projections[i].weights,
            &normals[i],
        )
    })
}

/// Each cluster's BRDF fitted again to (up to a bound of) its lumitexels about their normals.
fn refit(
    lumitexels: &Lumitexels,
    clustering: &Clustering,
    options: &ClusterOptions,
) -> Vec<crate::fit::BrdfFit> {
    (0..clustering.fits.len())
        .map(|j| {
            let members: Vec<usize> = (0..lumitexels.len())
                .filter(|&i| clustering.assignment[i] as usize == j)
                .collect();
            let step = (members.len() / options.final_fit_lumitexels.max(1)).max(1);
            let members: Vec<usize> = members.into_iter().step_by(step).collect();
            let mut samples = Vec::new();
            members
                .iter()
                .for_each(|&i| lumitexels.fit_samples_into(i, &mut samples));
            if samples.is_empty() {
                clustering.fits[j].clone()
            } else {
                fit_brdf(&samples, Some(&clustering.fits[j]))
            }
        })
        .collect()
}

/// Each cluster's basis, the texels' weights over it, and the RMS they leave.
struct Projected {
    bases: Vec<Vec<Lafortune>>,
    projections: Vec<TexelProjection>,
    rms: f64,
}

/// Build the bases of `clustering` and project every lumitexel about `normals`.
fn project_clusters(
    atlas: &Atlas,
    lumitexels: &Lumitexels,
    clustering: &Clustering,
    normals: &[Vector3<f64>],
    options: &BasisOptions,
) -> Projected {
    let assignment = &clustering.assignment;
    let bases = bases(atlas, lumitexels, assignment, &clustering.fits, options);
    let projections = project_all(lumitexels, normals, assignment, &bases);
    let rms = weighted_rms(lumitexels, &projections, assignment, &bases, normals);
    Projected {
        bases,
        projections,
        rms,
    }
}

/// Clusters, with the ambiguous lumitexels given their neighbours' cluster (and flagged).
fn cluster_settled(
    atlas: &Atlas,
    lumitexels: &Lumitexels,
    options: &ClusterOptions,
    progress: &dyn Progress,
) -> (Clustering, Vec<bool>) {
    let mut clustering = cluster(lumitexels, options, progress);
    let ambiguous = settle_ambiguous(
        atlas,
        lumitexels,
        &clustering.fits,
        &mut clustering.assignment,
    );
    (clustering, ambiguous)
}

/// The model over every atlas texel: measured texels from their projection, the others take
/// the cluster of the nearest measured texel with weight 1 on its BRDF.
fn build_model(
    atlas: &Atlas,
    lumitexels: &Lumitexels,
    assignment: &[u32],
    bases: &[Vec<Lafortune>],
    projections: &[TexelProjection],
    normals: &[Vector3<f64>],
) -> MaterialModel {
    let texels = atlas.texels.len();
    let max_basis = bases.iter().map(Vec::len).max().unwrap_or(1);
    let mut model = MaterialModel {
        atlas_size: atlas.size,
        clusters: bases
            .iter()
            .enumerate()
            .map(|(j, basis)| ClusterBasis {
                name: format!("cluster-{j}"),
                basis: basis.clone(),
            })
            .collect(),
        max_basis,
        cells: atlas.texels.iter().map(|t| [t.x, t.y]).collect(),
        cluster: vec![u32::MAX; texels],
        weights: vec![0.0; texels * max_basis],
        normals: atlas
            .texels
            .iter()
            .map(|t| t.normal.cast::<f32>())
            .collect(),
        samples: vec![0; texels],
        covariance_rank: vec![0; texels],
        log_covariance_norm: vec![f32::INFINITY; texels],
    };
    for (i, &texel) in lumitexels.texel.iter().enumerate() {
        let t = texel as usize;
        model.cluster[t] = assignment[i];
        for (k, &w) in projections[i].weights.iter().enumerate() {
            model.weights[t * max_basis + k] = w as f32;
        }
        model.normals[t] = normals[i].cast::<f32>();
        model.samples[t] = lumitexels.samples(i).len() as u32;
        model.covariance_rank[t] = projections[i].rank;
        model.log_covariance_norm[t] = projections[i].log_covariance_norm as f32;
    }
    fill_unmeasured(atlas, &mut model);
    model
}

/// Breadth-first from the measured texels over atlas neighbours; texels no chart path reaches
/// take cluster 0.
fn fill_unmeasured(atlas: &Atlas, model: &mut MaterialModel) {
    let mut queue: VecDeque<usize> = (0..model.cluster.len())
        .filter(|&t| model.cluster[t] != u32::MAX)
        .collect();
    while let Some(t) = queue.pop_front() {
        let [x, y] = model.cells[t];
        let neighbours = [
            (x.wrapping_sub(1), y),
            (x + 1, y),
            (x, y.wrapping_sub(1)),
            (x, y + 1),
        ];
        for (nx, ny) in neighbours {
            if let Some(n) = atlas.texel_at(nx, ny)
                && model.cluster[n] == u32::MAX
            {
                model.cluster[n] = model.cluster[t];
                queue.push_back(n);
            }
        }
    }
    for t in 0..model.cluster.len() {
        if model.samples[t] == 0 {
            if model.cluster[t] == u32::MAX {
                model.cluster[t] = 0;
            }
            model.weights[t * model.max_basis] = 1.0;
        }
    }
}
