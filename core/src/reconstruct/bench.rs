//! The simulated reconstruction benchmark: render views of a built-in object at known poses,
//! reconstruct from all but the held-out ones, and score the model against the truth.

use std::time::Instant;

use nalgebra::Vector3;

use crate::atlas::{Atlas, AtlasOptions, build};
use crate::fit::BrdfFit;
use crate::linear_image::LinearImage;
use crate::lumitexel::Lumitexels;
use crate::material::{ClusterBasis, MaterialModel};
use crate::objects::BuiltinObject;
use crate::reconstruct::report::{ClusterReport, Heldout, Report, Truth};
use crate::reconstruct::simulated::{SimulatedView, SimulatedViews};
use crate::reconstruct::{
    Figures, Progress, ReconstructError, ReconstructOptions, Reconstruction, View, reconstruct,
};

/// Why the benchmark failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Reconstruct(#[from] ReconstructError),
    #[error(transparent)]
    Atlas(#[from] crate::atlas::AtlasError),
}

/// A held-out view: its noise-free rendering and the model relit through its camera.
pub struct HeldoutImage {
    pub name: String,
    pub truth: LinearImage,
    pub relit: LinearImage,
}

/// What a benchmark run gives: the reconstruction, its report and the held-out comparisons.
pub struct BenchRun {
    pub reconstruction: Reconstruction,
    pub report: Report,
    pub heldout: Vec<HeldoutImage>,
}

/// Render `setup.views + heldout` views, reconstruct from the first `setup.views`, score.
pub fn run(
    object: &BuiltinObject,
    setup: &SimulatedViews,
    heldout: usize,
    options: &ReconstructOptions,
    progress: &dyn Progress,
) -> Result<BenchRun, BenchError> {
    let started = Instant::now();
    let total = SimulatedViews {
        views: setup.views + heldout,
        ..*setup
    };
    progress.stage("rendering", 1);
    let mut rendered = total.render(object);
    progress.advance(1);
    let render_seconds = started.elapsed().as_secs_f64();
    let kept = rendered.split_off(setup.views);
    let views: Vec<View> = rendered.into_iter().map(|v| v.view).collect();
    let heldout_views: Vec<View> = kept.into_iter().map(noise_free).collect();
    let mut run = reconstruct_simulated(object, &views, &heldout_views, options, progress)?;
    run.report
        .timings_s
        .insert("rendering".into(), render_seconds);
    run.report
        .timings_s
        .insert("total".into(), started.elapsed().as_secs_f64());
    Ok(run)
}

/// Reconstruct `object` from `views` and report it against the truth, scored on
/// `heldout_views` (noise-free).
fn reconstruct_simulated(
    object: &BuiltinObject,
    views: &[View],
    heldout_views: &[View],
    options: &ReconstructOptions,
    progress: &dyn Progress,
) -> Result<BenchRun, BenchError> {
    let atlas = build(&object.mesh, options.atlas_size, &AtlasOptions::default())?;
    let (reconstruction, lumitexels, figures) = reconstruct(atlas, views, options, progress)?;
    let (heldout, images) = heldout_against_truth(&reconstruction, object, heldout_views);
    let mut report = report(
        object.name,
        views.len(),
        &reconstruction,
        &lumitexels,
        &figures,
    );
    report.heldout = heldout;
    add_truth(&mut report, &reconstruction, &lumitexels, &figures, object);
    Ok(BenchRun {
        reconstruction,
        report,
        heldout: images,
    })
}

/// `heldout` (views whose radiance is noise-free) scored against `reconstruction`, with the
/// floor the truth itself reaches on the same atlas; `None` without views.
pub fn heldout_against_truth(
    reconstruction: &Reconstruction,
    object: &BuiltinObject,
    heldout: &[View],
) -> (Option<Heldout>, Vec<HeldoutImage>) {
    if heldout.is_empty() {
        return (None, Vec::new());
    }
    let (mut figure, images) = heldout_rms(reconstruction, heldout);
    let floor = Reconstruction {
        model: truth_at_texels(&reconstruction.atlas, object),
        atlas: reconstruction.atlas.clone(),
    };
    figure.atlas_floor_relative_rms = Some(heldout_rms(&floor, heldout).0.relative_rms);
    (Some(figure), images)
}

/// Noise-free views of `object` placed as `setup` places them, to hold out.
pub fn heldout_views(object: &BuiltinObject, setup: &SimulatedViews) -> Vec<View> {
    setup.render(object).into_iter().map(noise_free).collect()
}

/// A simulated view with its noise-free radiance as the measurement.
fn noise_free(v: SimulatedView) -> View {
    View {
        radiance: v.truth,
        variance: None,
        ..v.view
    }
}

/// Add the errors against `object`'s truth to `report`, and each cluster's true material.
pub fn add_truth(
    report: &mut Report,
    reconstruction: &Reconstruction,
    lumitexels: &Lumitexels,
    figures: &Figures,
    object: &BuiltinObject,
) {
    let (errors, clusters) = truth(reconstruction, lumitexels, &figures.ambiguous, object);
    report.truth = Some(errors);
    for (cluster, (material, purity)) in report.clusters.iter_mut().zip(clusters) {
        cluster.true_material = Some(material);
        cluster.purity = Some(purity);
    }
}

/// The report of a reconstruction, without truth or held-out figures.
pub fn report(
    object: &str,
    views: usize,
    reconstruction: &Reconstruction,
    lumitexels: &Lumitexels,
    figures: &Figures,
) -> Report {
    let model = &reconstruction.model;
    let mut counts = vec![0usize; model.clusters.len()];
    for t in 0..model.texel_count() {
        if model.samples[t] > 0 {
            counts[model.cluster[t] as usize] += 1;
        }
    }
    Report {
        object: object.to_string(),
        views,
        timings_s: figures
            .timings_s
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect(),
        rms: figures.rms,
        heldout: None,
        truth: None,
        atlas_size: reconstruction.atlas.size,
        lumitexels: lumitexels.len(),
        samples: lumitexels.sample_count(),
        samples_per_lumitexel: lumitexels.sample_count() as f64 / lumitexels.len().max(1) as f64,
        clusters: figures
            .fits
            .iter()
            .zip(&counts)
            .map(|(fit, &n)| cluster_report(fit, n))
            .collect(),
        chi2_history: figures.chi2_history.clone(),
        ambiguous_lumitexels: figures.ambiguous.iter().filter(|a| **a).count(),
    }
}

fn cluster_report(fit: &BrdfFit, lumitexels: usize) -> ClusterReport {
    ClusterReport {
        lumitexels,
        rho_d: [0, 1, 2].map(|c| fit.channels[c].params[0]),
        rho_d_sigma: [0, 1, 2].map(|c| fit.sigma(c, 0)),
        exponent: [0, 1, 2].map(|c| fit.channels[c].params[3]),
        exponent_sigma: [0, 1, 2].map(|c| fit.sigma(c, 3)),
        true_material: None,
        purity: None,
    }
}

/// The model relit through each held-out view's camera under its lamp (`relight`, shadows on)
/// against the view's noise-free rendering, over the pixels whose centre ray hits the mesh:
/// √(Σ(relit − truth)² / Σ truth²). Both images sample each pixel at its centre, so the figure
/// measures the model, not how an image samples a sharp highlight.
pub fn heldout_rms(
    reconstruction: &Reconstruction,
    views: &[View],
) -> (Heldout, Vec<HeldoutImage>) {
    use rayon::prelude::*;
    let atlas = &reconstruction.atlas;
    let caster = crate::geometry::RayCaster::new(&atlas.mesh);
    let (mut err, mut sum, mut pixels) = (0.0, 0.0, 0);
    let mut images = Vec::with_capacity(views.len());
    for view in views {
        let relit = crate::material::relight(
            atlas,
            &reconstruction.model,
            &caster,
            &view.camera,
            view.light_position,
            view.light_intensity,
            true,
        );
        let width = view.radiance.width as usize;
        let (e, s, n) = (0..view.radiance.pixels.len())
            .into_par_iter()
            .filter(|&k| {
                let pixel = nalgebra::Point2::new((k % width) as f64, (k / width) as f64);
                caster
                    .closest_hit(&view.camera.ray(&pixel), f64::INFINITY)
                    .is_some()
            })
            .map(|k| {
                let (truth, model) = (view.radiance.pixels[k], relit.pixels[k]);
                (0..3).fold((0.0, 0.0, 1usize), |acc, c| {
                    let (t, m) = (f64::from(truth[c]), f64::from(model[c]));
                    (acc.0 + (m - t).powi(2), acc.1 + t * t, 1)
                })
            })
            .reduce(|| (0.0, 0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));
        err += e;
        sum += s;
        pixels += n;
        images.push(HeldoutImage {
            name: view.name.clone(),
            truth: view.radiance.clone(),
            relit,
        });
    }
    let heldout = Heldout {
        views: views.len(),
        relative_rms: (err / sum.max(1e-300)).sqrt(),
        pixels,
        atlas_floor_relative_rms: None,
    };
    (heldout, images)
}

/// The object's truth as a model on `atlas`: each texel its own one-BRDF cluster, the true BRDF
/// and true (detailed) normal at its centre.
pub fn truth_at_texels(atlas: &Atlas, object: &BuiltinObject) -> MaterialModel {
    let points: Vec<_> = atlas
        .texels
        .iter()
        .map(|t| atlas.mesh.surface_point(t.triangle, t.barycentric))
        .collect();
    let count = points.len();
    MaterialModel {
        atlas_size: atlas.size,
        clusters: points
            .iter()
            .enumerate()
            .map(|(k, p)| ClusterBasis {
                name: format!("texel-{k}"),
                basis: vec![object.brdf.brdf_at(p)],
            })
            .collect(),
        max_basis: 1,
        cells: atlas.texels.iter().map(|t| [t.x, t.y]).collect(),
        cluster: (0..count as u32).collect(),
        weights: vec![1.0; count],
        normals: points
            .iter()
            .map(|p| object.brdf.normal_at(p).cast::<f32>())
            .collect(),
        samples: vec![1; count],
        covariance_rank: vec![1; count],
        log_covariance_norm: vec![0.0; count],
    }
}

fn median(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let middle = values.len() / 2;
    *values.select_nth_unstable_by(middle, f64::total_cmp).1
}

/// Truth figures, and per cluster its majority true material and that material's share among
/// the cluster's decisive lumitexels (those whose own samples chose it).
pub fn truth(
    reconstruction: &Reconstruction,
    lumitexels: &Lumitexels,
    ambiguous: &[bool],
    object: &BuiltinObject,
) -> (Truth, Vec<(String, f64)>) {
    let atlas: &Atlas = &reconstruction.atlas;
    let model: &MaterialModel = &reconstruction.model;
    let names = object.brdf.material_names();
    let mut confusion = vec![vec![0usize; names.len()]; model.clusters.len()];
    let (mut kd, mut exponent, mut normal, mut mesh_normal) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (i, &ambiguous) in ambiguous.iter().enumerate() {
        let t = lumitexels.texel[i] as usize;
        let texel = &atlas.texels[t];
        let point = atlas.mesh.surface_point(texel.triangle, texel.barycentric);
        let true_brdf = object.brdf.brdf_at(&point);
        let j = model.cluster[t] as usize;
        if !ambiguous {
            confusion[j][object.brdf.material_at(&point)] += 1;
        }
        let basis = &model.clusters[j].basis;
        let weights = model.texel_weights(t);
        for c in 0..3 {
            let estimate: f64 = basis
                .iter()
                .zip(weights)
                .map(|(b, &w)| f64::from(w) * b.channels[c].rho_d)
                .sum();
            let expected = true_brdf.channels[c].rho_d;
            kd.push((estimate - expected).abs() / expected);
        }
        let green = &true_brdf.channels[1];
        if let (Some(lobe), Some(fitted)) =
            (green.lobes.first(), basis[0].channels[1].lobes.first())
        {
            let peak = (lobe.cz.abs().max(lobe.cxy.abs())).powf(lobe.n);
            if peak >= 0.1 * green.rho_d {
                exponent.push((fitted.n - lobe.n).abs() / lobe.n);
            }
        }
        if lumitexels.samples(i).len() >= 4 {
            let truth = object.brdf.normal_at(&point);
            let angle = |n: &Vector3<f64>| {
                n.normalize()
                    .dot(&truth)
                    .clamp(-1.0, 1.0)
                    .acos()
                    .to_degrees()
            };
            normal.push(angle(&model.normals[t].cast::<f64>()));
            mesh_normal.push(angle(&texel.normal));
        }
    }
    let mut used = vec![false; names.len()];
    let mut pure = 0;
    let mut majorities = Vec::new();
    let (mut cluster_kd, mut cluster_exponent) = (Vec::new(), Vec::new());
    for (j, row) in confusion.iter().enumerate() {
        let total: usize = row.iter().sum();
        let (best, &count) = row
            .iter()
            .enumerate()
            .max_by_key(|(_, c)| **c)
            .unwrap_or((0, &0));
        let share = count as f64 / total.max(1) as f64;
        if share >= 0.95 && !used[best] {
            used[best] = true;
            pure += 1;
        }
        majorities.push((names.get(best).cloned().unwrap_or_default(), share));
        let (Some((_, true_brdf)), Some(fitted)) =
            (object.materials.get(best), model.clusters[j].basis.first())
        else {
            continue;
        };
        if total == 0 {
            continue;
        }
        for c in 0..3 {
            let expected = true_brdf.channels[c].rho_d;
            cluster_kd.push((fitted.channels[c].rho_d - expected).abs() / expected);
        }
        if let (Some(lobe), Some(fit)) = (
            true_brdf.channels[1].lobes.first(),
            fitted.channels[1].lobes.first(),
        ) {
            cluster_exponent.push((fit.n - lobe.n).abs() / lobe.n);
        }
    }
    let normal_error_texels = normal.len();
    (
        Truth {
            kd_rel_error_median: median(cluster_kd),
            exponent_rel_error_median: median(cluster_exponent),
            texel_kd_rel_error_median: median(kd),
            texel_exponent_rel_error_median: median(exponent),
            normal_error_deg_median: median(normal),
            normal_error_texels,
            mesh_normal_error_deg_median: median(mesh_normal),
            pure_clusters: pure,
            true_materials: names.len(),
            rotation_error_deg_p95: None,
            translation_error_rel_p95: None,
            light_position_error_rel_p95: None,
        },
        majorities,
    )
}

/// Lumitexels drawn from `object`'s truth at the first `count` texels of `atlas`: `samples`
/// random (light, view) pairs within 80° of the mesh normal, every third view near the light's
/// mirror direction so highlights are sampled, reflectance `f·l_z` about the true normal with
/// Gaussian noise of relative σ `noise` (and that variance), for benchmarks of the fitting
/// stages without rendering.
pub fn synthetic_lumitexels(
    object: &BuiltinObject,
    atlas: &Atlas,
    count: usize,
    samples: usize,
    noise: f64,
    seed: u64,
) -> Lumitexels {
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal};
    use rayon::prelude::*;

    let cos_max = 80f64.to_radians().cos();
    let per_texel: Vec<Vec<crate::lumitexel::RawSample>> = atlas
        .texels
        .par_iter()
        .take(count)
        .enumerate()
        .map(|(t, texel)| {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(
                seed ^ (t as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15),
            );
            let point = atlas.mesh.surface_point(texel.triangle, texel.barycentric);
            let brdf = object.brdf.brdf_at(&point);
            let truth = object.brdf.normal_at(&point);
            let n = texel.normal;
            let frame = crate::projection::normals::tangents(&n);
            let direction = |rng: &mut rand_pcg::Pcg64| loop {
                let z: f64 = rng.random_range(cos_max..1.0);
                let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let r = (1.0 - z * z).sqrt();
                let d = n * z + frame.0 * (r * phi.cos()) + frame.1 * (r * phi.sin());
                if d.dot(&truth) > 0.02 {
                    return d;
                }
            };
            (0..samples)
                .filter_map(|k| {
                    let l = direction(&mut rng);
                    let v = if k % 3 == 0 {
                        let mirror = 2.0 * l.dot(&truth) * truth - l;
                        let jitter = direction(&mut rng) * 0.2;
                        (mirror + jitter).normalize()
                    } else {
                        direction(&mut rng)
                    };
                    if v.dot(&n) < cos_max || v.dot(&truth) <= 0.0 {
                        return None;
                    }
                    let f = brdf.eval_world(&l, &v, &truth);
                    let lz = l.dot(&truth);
                    let mut reflectance = [0.0f32; 3];
                    let mut variance = [0.0f32; 3];
                    for c in 0..3 {
                        let r = f[c] * lz;
                        let sigma = noise * r + 1e-5;
                        reflectance[c] =
                            (r + Normal::new(0.0, sigma).ok()?.sample(&mut rng)) as f32;
                        variance[c] = (sigma * sigma) as f32;
                    }
                    Some(crate::lumitexel::RawSample {
                        view: (k % 16) as u16,
                        to_light: l.cast::<f32>().into(),
                        to_viewer: v.cast::<f32>().into(),
                        reflectance,
                        variance,
                    })
                })
                .collect()
        })
        .collect();
    let mut lumitexels = Lumitexels::default();
    lumitexels.start.push(0);
    for (t, samples) in per_texel.iter().enumerate() {
        if !samples.is_empty() {
            lumitexels.push(t as u32, atlas.texels[t].normal.cast::<f32>(), samples);
        }
    }
    lumitexels
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::builtin;
    use crate::reconstruct::NoProgress;
    use crate::reconstruct::simulated::Placement;

    fn small(object: &str, views: usize, seed: u64, placement: Placement, noise: f64) -> Report {
        let setup = SimulatedViews {
            views,
            width: 480,
            height: 360,
            noise,
            placement,
            seed,
        };
        let options = ReconstructOptions {
            atlas_size: 96,
            seed,
            ..ReconstructOptions::default()
        };
        run(&builtin(object).unwrap(), &setup, 2, &options, &NoProgress)
            .unwrap()
            .report
    }

    /// Something the mesh does not hold (a calibration bar, a clamp) hides a fifth of the object
    /// in two of the views: black pixels whose noise alone (variance 10⁻¹²) would weigh each ten
    /// million times a lit one and pull the fit to black. With the correspondence σ the texels'
    /// diffuse albedo stays within 2 % of the truth.
    #[test]
    fn an_occluder_the_mesh_does_not_hold_does_not_black_out_the_model() {
        let object = builtin("sphere5").unwrap();
        let setup = SimulatedViews {
            views: 12,
            width: 480,
            height: 360,
            noise: 0.01,
            placement: Placement::AllAround,
            seed: 4,
        };
        let mut views: Vec<View> = setup.render(&object).into_iter().map(|v| v.view).collect();
        for view in views.iter_mut().take(2) {
            let lit: Vec<usize> = (0..view.radiance.pixels.len())
                .filter(|&i| view.radiance.pixels[i][1] > 0.0)
                .collect();
            let (first, last) = (lit[0] / 480, lit[lit.len() - 1] / 480);
            let band = first + (last - first) * 2 / 5..first + (last - first) * 3 / 5;
            for &i in lit.iter().filter(|&&i| band.contains(&(i / 480))) {
                view.radiance.pixels[i] = [0.0; 3];
                view.variance.as_mut().unwrap().pixels[i] = [1e-12; 3];
            }
        }
        let options = ReconstructOptions {
            atlas_size: 96,
            seed: 4,
            ..ReconstructOptions::default()
        };
        let report = reconstruct_simulated(&object, &views, &[], &options, &NoProgress)
            .unwrap()
            .report;
        let truth = report.truth.unwrap();
        // Without it: the one-BRDF fit of all lumitexels predicted black (RMS 1.0), and the
        // clusters' diffuse albedo was 0 (error 1.0). The hidden texels seen only while hidden
        // still make a black cluster, and their outliers cost a split or two.
        assert!(report.rms.single < 0.95, "{:?}", report.rms);
        assert!(truth.kd_rel_error_median < 0.5, "{truth:?}");
        assert!(truth.texel_kd_rel_error_median < 0.02, "{truth:?}");
    }

    /// The seed's five-material sphere: five pure clusters, parameters close to the truth, and
    /// the RMS falling at every stage.
    #[test]
    fn sphere5_separates_its_five_materials_and_recovers_them() {
        let report = small("sphere5", 16, 3, Placement::AllAround, 0.01);
        let truth = report.truth.unwrap();
        assert_eq!(report.clusters.len(), 5, "{:#?}", report.clusters);
        let shares: Vec<_> = report
            .clusters
            .iter()
            .map(|c| (c.true_material.clone(), c.purity))
            .collect();
        // A different true material for each cluster, 90 % of its decisive texels (texels that
        // straddle two patches in the images make up most of the rest).
        let mut names: Vec<_> = shares.iter().map(|s| s.0.clone()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), 5, "{shares:?}");
        assert!(
            shares.iter().all(|s| s.1.unwrap() >= 0.9),
            "{shares:?} {truth:?}"
        );
        assert!(truth.kd_rel_error_median < 0.01, "{truth:?}");
        assert!(truth.exponent_rel_error_median < 0.005, "{truth:?}");
        assert!(truth.texel_kd_rel_error_median < 0.02, "{truth:?}");
        assert!(truth.texel_exponent_rel_error_median < 0.005, "{truth:?}");
        let rms = report.rms;
        assert!(
            rms.single > rms.clusters && rms.clusters >= rms.projected,
            "{rms:?}"
        );
        // Held-out highlights fall on texels no fitted view showed one on: their exponent is a guess.
        assert!(
            report.heldout.unwrap().relative_rms < 0.1,
            "{:?}",
            report.heldout
        );
        // Every cluster's exponent within 0.5 % of its true material's. Its σ covers the noise
        // only, and the images' sampling of the highlights leaves a bias of a few σ.
        for cluster in &report.clusters {
            let n: f64 = cluster.true_material.as_ref().unwrap()[6..]
                .parse()
                .unwrap();
            assert!((cluster.exponent[1] - n).abs() < 0.005 * n, "{cluster:?}");
        }
    }
}
