//! The planning state: a coarse atlas whose texels carry the current BRDF estimate and their
//! accumulated Hessians, updated from captured views and asked what a proposed view would add
//! (seed sections 7.6–7.7), by ray casts from each texel to the camera and the lamp instead of
//! rendering images.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::atlas::Atlas;
use crate::geometry::{Ray, RayCaster};
use crate::planner::hessian::{CUT_OFF_DEG, LobeParams, TexelHessian, uncertainty};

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
    pub hessians: Vec<TexelHessian>,
    /// Per texel: the current uncertainty score (kept so a gain needs no eigen-decomposition of
    /// the texels a view misses).
    scores: Vec<f64>,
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
        let scores = hessians.iter().map(|h| uncertainty(h).score).collect();
        Self {
            atlas,
            caster,
            params,
            hessians,
            scores,
        }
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
    /// at `pose` were captured; 0 where camera and lamp are closer than `min_separation_deg` seen
    /// from the object's centre (section 7.6.2).
    pub fn gain(&self, pose: &ViewPose, min_separation_deg: f64) -> f64 {
        let centre = self.atlas.mesh.bounds().centre();
        let (c, l) = (pose.camera - centre, pose.light - centre);
        if c.angle(&l) < min_separation_deg.to_radians() {
            return 0.0;
        }
        self.updated(pose)
            .par_iter()
            .map(|(t, h)| self.scores[*t] - uncertainty(h).score)
            .sum()
    }

    /// Add a captured view at `pose`; returns how many texels it measured.
    pub fn add_view(&mut self, pose: &ViewPose) -> usize {
        let updated = self.updated(pose);
        for (t, h) in &updated {
            self.hessians[*t] = *h;
            self.scores[*t] = uncertainty(h).score;
        }
        updated.len()
    }

    /// The objective: the sum over texels of their uncertainty scores (eq. 7.7, rank-aware).
    pub fn objective(&self) -> f64 {
        self.scores.iter().sum()
    }

    /// Texels whose Hessian has full rank (all four parameters measured).
    pub fn full_rank_texels(&self) -> usize {
        self.hessians
            .iter()
            .filter(|h| uncertainty(h).rank == 4)
            .count()
    }

    /// Sum over texels of their Hessians' ranks.
    pub fn rank_sum(&self) -> u64 {
        self.hessians
            .iter()
            .map(|h| u64::from(uncertainty(h).rank))
            .sum()
    }

    /// log10 ‖CoV‖ per texel (+inf below full rank): the map a person reads (Fig. 7.6).
    pub fn log_covariance_norms(&self) -> Vec<f64> {
        self.hessians
            .iter()
            .map(|h| {
                let u = uncertainty(h);
                if u.rank == 4 {
                    u.covariance_norm.log10()
                } else {
                    f64::INFINITY
                }
            })
            .collect()
    }
}
