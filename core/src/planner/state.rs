//! The planning state: a coarse atlas whose texels carry the current BRDF estimate and their
//! accumulated Hessians, updated from captured views and asked what a proposed view would add
//! (seed sections 7.6–7.7), by ray casts from each texel to the camera and the lamp instead of
//! rendering images.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::atlas::Atlas;
use crate::geometry::{Ray, RayCaster};
use crate::lumitexel::Lumitexels;
use crate::planner::hessian::{CUT_OFF_DEG, LobeParams, TexelHessian, Uncertainty, uncertainty};

/// A camera and lamp position in object coordinates (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewPose {
    pub camera: Point3<f64>,
    pub light: Point3<f64>,
}

/// Per texel of the planning atlas: the estimate and what the views so far measured of it.
pub struct PlanningState {
    pub atlas: Atlas,
    caster: RayCaster,
    /// Per texel: the current one-lobe monochrome estimate.
    pub params: Vec<LobeParams>,
    /// Per texel: the accumulated Hessian.
    hessians: Vec<TexelHessian>,
    /// Per texel: the uncertainty of its Hessian, kept in step with it so that gains, the
    /// objective and the pictures need no eigen-decomposition of texels a view did not change.
    uncertainties: Vec<Uncertainty>,
    /// Texels by position, for resampling captured lumitexels.
    grid: TexelGrid,
}

/// Local frame of a unit normal: (tangent, bitangent, normal).
fn frame(normal: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if normal.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let t = normal.cross(&helper).normalize();
    (t, normal.cross(&t))
}

impl PlanningState {
    /// A state with nothing measured, each texel starting from `params[t]`.
    pub fn new(atlas: Atlas, params: Vec<LobeParams>) -> Self {
        assert_eq!(params.len(), atlas.texels.len(), "one estimate per texel");
        let caster = RayCaster::new(&atlas.mesh);
        let hessians = vec![TexelHessian::default(); params.len()];
        let uncertainties = vec![uncertainty(&TexelHessian::default()); params.len()];
        let grid = TexelGrid::new(&atlas);
        Self {
            atlas,
            caster,
            params,
            hessians,
            uncertainties,
            grid,
        }
    }

    /// The object's ray caster (its own frame).
    pub fn caster(&self) -> &RayCaster {
        &self.caster
    }

    /// Per texel: its accumulated Hessian.
    pub fn hessians(&self) -> &[TexelHessian] {
        &self.hessians
    }

    /// Per texel: its Hessian's uncertainty.
    pub fn uncertainties(&self) -> &[Uncertainty] {
        &self.uncertainties
    }

    fn set(&mut self, t: usize, hessian: TexelHessian) {
        self.hessians[t] = hessian;
        self.uncertainties[t] = uncertainty(&hessian);
    }

    /// Whether `target` is seen from texel `t` (within the cut-off and unoccluded).
    fn sees(&self, t: usize, target: &Point3<f64>) -> Option<Vector3<f64>> {
        let texel = &self.atlas.texels[t];
        let offset = target - texel.position;
        let distance = offset.norm();
        let direction = offset / distance;
        if direction.dot(&texel.normal) < CUT_OFF_DEG.to_radians().cos() {
            return None;
        }
        let epsilon = self.caster.epsilon();
        let origin = texel.position + texel.normal * epsilon;
        let blocked = self
            .caster
            .occluded(&Ray::new(origin, direction), distance - 2.0 * epsilon);
        (!blocked).then_some(direction)
    }

    /// The sample view `pose` gives texel `t`: local-frame directions to the lamp and camera.
    fn sample(&self, t: usize, pose: &ViewPose) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let v = self.sees(t, &pose.camera)?;
        let l = self.sees(t, &pose.light)?;
        let n = self.atlas.texels[t].normal;
        let (tangent, bitangent) = frame(&n);
        let local = |d: &Vector3<f64>| Vector3::new(d.dot(&tangent), d.dot(&bitangent), d.dot(&n));
        Some((local(&l), local(&v)))
    }

    /// Each texel's Hessian after a view at `pose` would be added (those it reaches only).
    fn updated(&self, pose: &ViewPose) -> Vec<(usize, TexelHessian)> {
        (0..self.params.len())
            .into_par_iter()
            .filter_map(|t| {
                let (l, v) = self.sample(t, pose)?;
                let mut h = self.hessians[t];
                h.add(&self.params[t], &l, &v, 1.0);
                (h.samples > self.hessians[t].samples).then_some((t, h))
            })
            .collect()
    }

    /// Expected decrease of the objective (eq. 7.5 summed over texels as in eq. 7.7) if a view
    /// at `pose` were captured.
    pub fn gain(&self, pose: &ViewPose) -> f64 {
        self.updated(pose)
            .par_iter()
            .map(|(t, h)| self.uncertainties[*t].score - uncertainty(h).score)
            .sum()
    }

    /// Add a captured view at `pose`; returns how many texels it measured.
    pub fn add_view(&mut self, pose: &ViewPose) -> usize {
        let updated = self.updated(pose);
        for (t, h) in &updated {
            self.set(*t, *h);
        }
        updated.len()
    }

    /// The objective: the sum over texels of their uncertainty scores (eq. 7.7, rank-aware).
    pub fn objective(&self) -> f64 {
        self.uncertainties.iter().map(|u| u.score).sum()
    }

    /// Texels whose Hessian has full rank (all four parameters measured).
    pub fn full_rank_texels(&self) -> usize {
        self.uncertainties.iter().filter(|u| u.rank == 4).count()
    }

    /// Sum over texels of their Hessians' ranks.
    pub fn rank_sum(&self) -> u64 {
        self.uncertainties.iter().map(|u| u64::from(u.rank)).sum()
    }

    /// log10 ‖CoV‖ per texel (+inf below full rank): the map a person reads (Fig. 7.6).
    pub fn log_covariance_norms(&self) -> Vec<f64> {
        self.uncertainties
            .iter()
            .map(|u| {
                if u.rank == 4 {
                    u.covariance_norm.log10()
                } else {
                    f64::INFINITY
                }
            })
            .collect()
    }
}

/// An atlas's texels by position: a hash grid of cell `cell` metres.
pub(crate) struct TexelGrid {
    cell: f64,
    cells: std::collections::HashMap<[i64; 3], Vec<usize>>,
}

impl TexelGrid {
    pub(crate) fn new(atlas: &Atlas) -> Self {
        let bounds = atlas.mesh.bounds();
        let area_per_texel = bounds.size().norm_squared() / atlas.texels.len().max(1) as f64;
        let cell = area_per_texel.sqrt().max(1e-6);
        let mut cells: std::collections::HashMap<[i64; 3], Vec<usize>> = Default::default();
        for (t, texel) in atlas.texels.iter().enumerate() {
            cells
                .entry(Self::key(cell, &texel.position))
                .or_default()
                .push(t);
        }
        Self { cell, cells }
    }

    fn key(cell: f64, p: &Point3<f64>) -> [i64; 3] {
        [p.x, p.y, p.z].map(|v| (v / cell).floor() as i64)
    }

    /// The nearest texel facing within 60° of `normal`, searching the 27 cells around `p`.
    pub(crate) fn nearest(
        &self,
        atlas: &Atlas,
        p: &Point3<f64>,
        normal: &Vector3<f64>,
    ) -> Option<usize> {
        let [x, y, z] = Self::key(self.cell, p);
        let mut best: Option<(f64, usize)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = self.cells.get(&[x + dx, y + dy, z + dz]) else {
                        continue;
                    };
                    for &t in list {
                        let texel = &atlas.texels[t];
                        if texel.normal.dot(normal) < 0.5 {
                            continue;
                        }
                        let d = (texel.position - p).norm_squared();
                        if best.is_none_or(|(b, _)| d < b) {
                            best = Some((d, t));
                        }
                    }
                }
            }
        }
        best.map(|(_, t)| t)
    }
}

impl PlanningState {
    /// Add what view `view` of `lumitexels` (on the fine atlas `fine`) measured: each sample
    /// goes to the nearest planning texel, about that texel's normal, weighted as a planned
    /// sample is (cosine weights, unit variance) and shared among the fine texels that fell on
    /// the same planning texel, so a captured view adds what its plan predicted. Time per view
    /// is that of its samples.
    pub fn add_measured(&mut self, fine: &Atlas, lumitexels: &Lumitexels, view: u16) {
        let mut per_texel: Vec<Vec<(Vector3<f64>, Vector3<f64>)>> =
            vec![Vec::new(); self.params.len()];
        for i in 0..lumitexels.len() {
            let fine_texel = &fine.texels[lumitexels.texel[i] as usize];
            let Some(t) = self
                .grid
                .nearest(&self.atlas, &fine_texel.position, &fine_texel.normal)
            else {
                continue;
            };
            for s in lumitexels.samples(i) {
                if lumitexels.view[s] != view {
                    continue;
                }
                let n = self.atlas.texels[t].normal;
                let (tangent, bitangent) = frame(&n);
                let local = |d: [f32; 3]| {
                    let d = Vector3::from(d).cast::<f64>();
                    Vector3::new(d.dot(&tangent), d.dot(&bitangent), d.dot(&n))
                };
                per_texel[t].push((
                    local(lumitexels.to_light[s]),
                    local(lumitexels.to_viewer[s]),
                ));
            }
        }
        for (t, samples) in per_texel.iter().enumerate() {
            if samples.is_empty() {
                continue;
            }
            let share = 1.0 / samples.len() as f64;
            let mut hessian = self.hessians[t];
            for (l, v) in samples {
                hessian.add(&self.params[t], l, v, share);
            }
            if hessian.samples > self.hessians[t].samples {
                self.set(t, hessian);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atlas::{AtlasOptions, build};
    use crate::lumitexel::{AssembleOptions, assemble};
    use crate::objects::builtin;
    use crate::planner::truth_params;
    use crate::reconstruct::NoProgress;
    use crate::reconstruct::simulated::{Placement, SimulatedViews};

    /// Planning from a model: each planning texel takes its nearest model texel's cluster lobe,
    /// which for a model of the truth's materials is the truth's.
    #[test]
    fn planning_texels_take_the_lobe_of_the_model_texel_beneath() {
        let (object, fine, model) = crate::material::fixtures::sphere5_model(48, 1);
        let coarse = build(&object.mesh, 16, &AtlasOptions::default()).unwrap();
        let fallback = LobeParams {
            rho_d: 0.0,
            cxy: 0.0,
            cz: 0.0,
            n: 1.0,
        };
        let params = crate::planner::model_params(&coarse, &fine, &model, fallback);
        let truth = truth_params(&coarse, &object);
        let agree = params.iter().zip(&truth).filter(|(p, t)| p == t).count();
        assert!(
            agree as f64 >= 0.9 * truth.len() as f64,
            "{agree} of {}",
            truth.len()
        );
    }

    /// What rendered views measure, resampled into the planning atlas, agrees with what their
    /// poses predicted: the same rank at most texels and objectives within a few per cent.
    #[test]
    fn measured_views_add_what_their_plan_predicted() {
        let object = builtin("sphere5").unwrap();
        let setup = SimulatedViews {
            views: 6,
            width: 240,
            height: 180,
            noise: 0.01,
            placement: Placement::AllAround,
            seed: 3,
        };
        let views: Vec<_> = setup.render(&object).into_iter().map(|v| v.view).collect();
        let fine = build(&object.mesh, 64, &AtlasOptions::default()).unwrap();
        let lumitexels = assemble(&fine, &views, &AssembleOptions::default(), &NoProgress);
        let coarse = build(&object.mesh, 16, &AtlasOptions::default()).unwrap();
        let params = truth_params(&coarse, &object);
        let mut measured = PlanningState::new(coarse.clone(), params.clone());
        let mut predicted = PlanningState::new(coarse, params);
        for (k, view) in views.iter().enumerate() {
            measured.add_measured(&fine, &lumitexels, k as u16);
            predicted.add_view(&ViewPose {
                camera: view.camera.position(),
                light: view.light_position,
            });
        }
        let ranks = |s: &PlanningState| -> Vec<u8> {
            s.hessians.iter().map(|h| uncertainty(h).rank).collect()
        };
        let (a, b) = (ranks(&measured), ranks(&predicted));
        let touched = a.iter().zip(&b).filter(|(x, y)| **x > 0 || **y > 0).count();
        let same = a
            .iter()
            .zip(&b)
            .filter(|(x, y)| (**x > 0 || **y > 0) && x == y)
            .count();
        let near = a
            .iter()
            .zip(&b)
            .filter(|(x, y)| (**x > 0 || **y > 0) && x.abs_diff(**y) <= 1)
            .count();
        let (om, op) = (measured.objective(), predicted.objective());
        eprintln!("same rank {same}, within one {near}, of {touched}; objective {om:e} vs {op:e}");
        // A planning texel's fine texels see it from slightly different directions, so the
        // measurement can be a rank richer than the prediction at its centre.
        assert!(touched > 50, "{touched}");
        assert!(
            same as f64 >= 0.7 * touched as f64,
            "same rank {same} of {touched}"
        );
        assert!(
            near as f64 >= 0.95 * touched as f64,
            "within one {near} of {touched}"
        );
        assert!((om - op).abs() <= 0.1 * op, "objective {om:e} vs {op:e}");
    }
}
