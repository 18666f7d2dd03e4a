//! The pose search (seed section 5.5): automatic start over 3×4×4 orientations or a start from
//! the commanded pose, simplex runs repeated until they find the same minimum twice, coarse then
//! fine resolution, and the field-of-view line search with depth compensation (section 5.5.3).

use std::f64::consts::PI;
use std::time::Instant;

use nalgebra::{
    DMatrix, DVector, Isometry3, Point2, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use rand::SeedableRng;
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::camera::{Camera, Intrinsics};
use crate::registration::error::RegistrationError;
use crate::registration::raster::{Coverage, RasterScratch, SilhouetteMesh};
use crate::registration::silhouette::Silhouette;
use crate::registration::similarity::{SimilarityScratch, Target};
use crate::registration::simplex::{SimplexOptions, minimise};

/// Where the search begins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// Search 48 orientations and refine the five best (seed section 5.5.2).
    Automatic,
    /// Start from the pose the rig commanded (world = mesh coordinates).
    Commanded(Camera),
}

/// Which start a registration used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartKind {
    Automatic,
    Commanded,
}

/// How to register.
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrationOptions {
    /// Width in pixels of the coarse level (the seed used two resolutions).
    pub coarse_width: u32,
    /// Samples per pixel along each axis of the silhouette rasteriser.
    pub supersampling: u32,
    /// Gaussian blur of the blurred-silhouette measure, in pixels of each level.
    pub blur_sigma_px: f64,
    /// Fit the field of view too, as a seventh least-squares parameter; otherwise it stays the
    /// one of the intrinsics. Off by default: silhouettes barely constrain it (ARCHITECTURE.md).
    pub fit_fov: bool,
    /// With `fit_fov`, first the seed's line search over the field of view (section 5.5.3).
    /// Off by default: it wandered further from the truth than the joint fit alone.
    pub fov_line_search: bool,
    /// Seed of the annealing steps: same inputs and seed, same result.
    pub seed: u64,
    /// Orientations of the automatic start kept for refinement.
    pub keep_best: usize,
}

/// The registered camera and how much to trust it.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Mesh coordinates to camera (x_cam = R·x + t) and the intrinsics with the fitted field of view.
    pub camera: Camera,
    /// Mean distance between the two outlines, full-resolution pixels: XOR area / outline length.
    pub residual_px: f64,
    /// 0..1; below 0.5 the pose should not be trusted (residual too large, silhouette cut off).
    pub confidence: f64,
    pub evaluations: usize,
    pub start: StartKind,
    pub seconds: f64,
    pub warnings: Vec<String>,
}

impl Default for RegistrationOptions {
    fn default() -> Self {
        Self {
            coarse_width: 250,
            supersampling: 2,
            blur_sigma_px: 1.0,
            fit_fov: false,
            fov_line_search: false,
            seed: 1,
            keep_best: 5,
        }
    }
}

/// Residual (px) up to which a registration is fully trusted; confidence falls off beyond.
const TRUSTED_RESIDUAL_PX: f64 = 0.6;
/// Residual scale (px) of the confidence's fall-off.
const RESIDUAL_FALLOFF_PX: f64 = 0.4;
/// Vertex-clustering cell of the coarse levels' meshes, in pixels of the level.
const LOD_CELL_PX: f64 = 1.0;
/// Pixels the least-squares region extends beyond both silhouettes, for the perturbed poses.
const LEAST_SQUARES_MARGIN_PX: usize = 3;
/// Damping increases tried per least-squares iteration before giving up.
const LEAST_SQUARES_TRIES: usize = 5;
/// Least-squares iterations at each finer level.
const LEAST_SQUARES_ITERATIONS: usize = 6;
/// Relative gain below which the least squares have converged.
const LEAST_SQUARES_TOLERANCE: f64 = 1e-4;
/// First step of the field-of-view search and the step it stops at, relative to the field of view.
const FOV_SEARCH_START: f64 = 0.02;
const FOV_SEARCH_END: f64 = 1e-3;
/// How far from the intrinsics' field of view its fit and search may go, relative.
const FOV_SEARCH_RANGE: f64 = 0.05;
/// Least-squares iterations that fit the field of view with the pose at the finest level.
const FOV_LEAST_SQUARES_ITERATIONS: usize = 12;
/// Relative gain of the measure that a field-of-view step must bring to be kept: smaller gains
/// are within what re-fitting the pose changes by itself.
const FOV_SIGNIFICANT_GAIN: f64 = 0.01;
/// Confidence cap when the photo's silhouette touches the image border.
const CUT_OFF_CONFIDENCE: f64 = 0.25;
/// Further starts tried, in order of their coarse fit, while the fit stays untrusted.
const FALLBACK_STARTS: usize = 12;

/// A start pose of the automatic search; `refined` once it had its full coarse refinement.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    pose: Pose,
    refined: bool,
}

/// Rotation about the object's centre of gravity, its position in camera coordinates, field of view.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pose {
    rotation: Rotation3<f64>,
    t: Vector3<f64>,
    fov_x: f64,
}

/// One resolution of the photo's silhouette.
struct Level {
    target: Target,
    factor: f64,
    /// The mesh at this level's detail: simplified where pixels are coarse.
    mesh: SilhouetteMesh,
}

/// Per-thread buffers.
#[derive(Default)]
struct Scratch {
    raster: RasterScratch,
    coverage: Coverage,
    similarity: SimilarityScratch,
}

/// The photo, the mesh and the fixed intrinsics: everything an evaluation needs.
struct Problem<'a> {
    mesh: &'a SilhouetteMesh,
    /// Full-resolution intrinsics; the field of view of a pose replaces theirs.
    intrinsics: Intrinsics,
    levels: Vec<Level>,
    supersampling: u32,
}

/// Evaluations of each simplex run and most runs of a refinement.
#[derive(Debug, Clone, Copy)]
struct Budget {
    run_evaluations: usize,
    runs: usize,
}

/// Simplex steps of one refinement: rotation (rad) and translation (fraction of the distance).
#[derive(Debug, Clone, Copy)]
struct Steps {
    rotation: f64,
    translation: f64,
}

impl Pose {
    fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.t),
            UnitQuaternion::from_rotation_matrix(&self.rotation),
        )
    }

    /// `x` = (ω, Δt / distance[, s]): a rotation about camera axes through the object's centre,
    /// and optionally the focal length scaled by 1 + s with the object moved as far away, so
    /// that its image keeps its size and only the perspective changes.
    fn perturbed(&self, x: &DVector<f64>) -> Pose {
        let omega = Vector3::new(x[0], x[1], x[2]);
        let distance = self.t.norm();
        let t = self.t + Vector3::new(x[3], x[4], x[5]) * distance;
        let (t, fov_x) = match x.get(6) {
            Some(&s) => (
                t * (1.0 + s),
                2.0 * ((0.5 * self.fov_x).tan() / (1.0 + s)).atan(),
            ),
            None => (t, self.fov_x),
        };
        Pose {
            rotation: Rotation3::new(omega) * self.rotation,
            t,
            fov_x,
        }
    }

    fn camera(&self, mesh: &SilhouetteMesh, intrinsics: &Intrinsics) -> Camera {
        let g = mesh.centre_of_gravity.coords;
        Camera {
            intrinsics: intrinsics.with_fov_x(self.fov_x),
            world_to_camera: Isometry3::from_parts(
                Translation3::from(self.t - self.rotation * g),
                UnitQuaternion::from_rotation_matrix(&self.rotation),
            ),
        }
    }

    fn from_camera(camera: &Camera, mesh: &SilhouetteMesh) -> Pose {
        let rotation = camera.world_to_camera.rotation.to_rotation_matrix();
        Pose {
            rotation,
            t: (camera.world_to_camera * mesh.centre_of_gravity).coords,
            fov_x: camera.intrinsics.fov_x(),
        }
    }
}

/// Intrinsics of a level `factor` times coarser, keeping pixel centres at integer coordinates.
fn scaled_intrinsics(intrinsics: &Intrinsics, factor: f64, width: u32, height: u32) -> Intrinsics {
    Intrinsics {
        width,
        height,
        fx: intrinsics.fx / factor,
        fy: intrinsics.fy / factor,
        cx: (intrinsics.cx + 0.5) / factor - 0.5,
        cy: (intrinsics.cy + 0.5) / factor - 0.5,
        distortion: intrinsics.distortion,
    }
}

impl Problem<'_> {
    fn level_intrinsics(&self, level: usize, fov_x: f64) -> Intrinsics {
        let level = &self.levels[level];
        scaled_intrinsics(
            &self.intrinsics.with_fov_x(fov_x),
            level.factor,
            level.target.width(),
            level.target.height(),
        )
    }

    /// Render the pose's silhouette at `level` into the scratch coverage.
    fn rasterise(&self, level: usize, pose: &Pose, scratch: &mut Scratch) {
        let intrinsics = self.level_intrinsics(level, pose.fov_x);
        self.levels[level].mesh.rasterise(
            &pose.isometry(),
            &intrinsics,
            self.supersampling,
            &mut scratch.raster,
            &mut scratch.coverage,
        );
    }

    /// The blurred-silhouette measure; infinite for poses with the object at the camera.
    fn objective(&self, level: usize, pose: &Pose, scratch: &mut Scratch) -> f64 {
        if pose.t.z < 1.05 * self.mesh.radius || !pose.fov_x.is_finite() || pose.fov_x <= 0.0 {
            return f64::INFINITY;
        }
        self.rasterise(level, pose, scratch);
        self.levels[level]
            .target
            .compare(&scratch.coverage, &mut scratch.similarity)
            .blurred
    }

    /// One simplex run over rotation and translation at a fixed field of view.
    fn refine(
        &self,
        level: usize,
        pose: &Pose,
        steps: Steps,
        max_evaluations: usize,
        rng: &mut Pcg64,
        scratch: &mut Scratch,
    ) -> (Pose, f64, usize) {
        let mut f = |x: &DVector<f64>| self.objective(level, &pose.perturbed(x), scratch);
        let step = DVector::from_vec(vec![
            steps.rotation,
            steps.rotation,
            steps.rotation,
            steps.translation,
            steps.translation,
            steps.translation,
        ]);
        let options = SimplexOptions {
            max_evaluations,
            relative_tolerance: 1e-5,
            ..SimplexOptions::default()
        };
        let result = minimise(&mut f, &DVector::zeros(6), &step, &options, rng);
        (pose.perturbed(&result.x), result.value, result.evaluations)
    }

    /// Simplex runs, each from the last minimum with halved steps, until the same minimum is
    /// found twice (seed section 5.5.1) or `max_runs` ran.
    fn refine_until_repeated(
        &self,
        level: usize,
        pose: &Pose,
        mut steps: Steps,
        budget: Budget,
        rng: &mut Pcg64,
        scratch: &mut Scratch,
    ) -> (Pose, f64, usize) {
        let (mut best, mut value, mut evaluations) =
            self.refine(level, pose, steps, budget.run_evaluations, rng, scratch);
        for _ in 1..budget.runs {
            steps.rotation *= 0.5;
            steps.translation *= 0.5;
            let (next, next_value, used) =
                self.refine(level, &best, steps, budget.run_evaluations, rng, scratch);
            evaluations += used;
            let same = next_value >= value * (1.0 - 1e-3);
            if next_value < value {
                (best, value) = (next, next_value);
            }
            if same {
                break;
            }
        }
        (best, value, evaluations)
    }

    /// Levenberg–Marquardt on the blurred difference image (the residual vector of the blurred
    /// measure), its Jacobian by central differences of steps that move the outline by half a
    /// pixel: far fewer evaluations than the simplex for the last sub-pixel. With `fit_fov` the
    /// field of view is a seventh parameter, kept within `FOV_SEARCH_RANGE` of the intrinsics'.
    fn least_squares(
        &self,
        level: usize,
        pose: &Pose,
        iterations: usize,
        fit_fov: bool,
        scratch: &mut Scratch,
    ) -> (Pose, f64, usize) {
        let target = &self.levels[level].target;
        let parameters = if fit_fov { 7 } else { 6 };
        let mut best = *pose;
        let mut value = self.objective(level, &best, scratch);
        let mut evaluations = 1;
        let mut damping = 1e-3;
        for _ in 0..iterations {
            let intrinsics = self.level_intrinsics(level, best.fov_x);
            let distance = best.t.norm();
            let radius_px = intrinsics.fx * self.mesh.radius / distance;
            let h_rotation = 0.5 / radius_px;
            let h_lateral = 0.5 / intrinsics.fx;
            // A focal change s with the distance scaled alike moves the outline by about
            // s · radius_px · radius / distance (the perspective's share).
            let h_focal = (0.5 * distance / (radius_px * self.mesh.radius)).min(0.02);
            let steps = [
                h_rotation, h_rotation, h_rotation, h_lateral, h_lateral, h_rotation, h_focal,
            ];
            self.rasterise(level, &best, scratch);
            let region = target.region(&scratch.coverage, LEAST_SQUARES_MARGIN_PX);
            target.blurred_difference(&scratch.coverage, &region, &mut scratch.similarity);
            let residual = scratch.similarity.blurred.clone();
            let mut jacobian: Vec<Vec<f32>> = Vec::with_capacity(parameters);
            for (i, &h) in steps.iter().enumerate().take(parameters) {
                let mut column = Vec::new();
                for sign in [1.0, -1.0] {
                    let mut x = DVector::zeros(parameters);
                    x[i] = sign * h;
                    self.rasterise(level, &best.perturbed(&x), scratch);
                    target.blurred_difference(&scratch.coverage, &region, &mut scratch.similarity);
                    if sign > 0.0 {
                        column = scratch.similarity.blurred.clone();
                    } else {
                        let scale = (0.5 / h) as f32;
                        column
                            .iter_mut()
                            .zip(&scratch.similarity.blurred)
                            .for_each(|(c, &m)| *c = (*c - m) * scale);
                    }
                }
                jacobian.push(column);
            }
            evaluations += 2 * parameters;
            let dot = |a: &[f32], b: &[f32]| {
                a.iter()
                    .zip(b)
                    .map(|(&p, &q)| f64::from(p) * f64::from(q))
                    .sum::<f64>()
            };
            let normal = DMatrix::from_fn(parameters, parameters, |a, b| {
                dot(&jacobian[a], &jacobian[b])
            });
            let gradient = DVector::from_fn(parameters, |a, _| dot(&jacobian[a], &residual));
            let mut accepted = false;
            for _ in 0..LEAST_SQUARES_TRIES {
                let mut damped = normal.clone();
                for d in 0..parameters {
                    damped[(d, d)] += damping * normal[(d, d)].max(1e-12);
                }
                let Some(step) = damped.cholesky().map(|c| c.solve(&(-&gradient))) else {
                    damping *= 10.0;
                    continue;
                };
                let trial = best.perturbed(&step);
                let trial_value = if self.fov_within_range(&trial) {
                    self.objective(level, &trial, scratch)
                } else {
                    f64::INFINITY
                };
                evaluations += 1;
                if trial_value < value {
                    let gain = (value - trial_value) / value.max(1e-12);
                    (best, value) = (trial, trial_value);
                    damping = (damping / 3.0).max(1e-6);
                    accepted = gain > LEAST_SQUARES_TOLERANCE;
                    break;
                }
                damping *= 4.0;
            }
            if !accepted {
                break;
            }
        }
        (best, value, evaluations)
    }

    /// Whether the pose's field of view is within `FOV_SEARCH_RANGE` of the intrinsics'.
    fn fov_within_range(&self, pose: &Pose) -> bool {
        (pose.fov_x / self.intrinsics.fov_x() - 1.0).abs() <= FOV_SEARCH_RANGE
    }

    /// Distance and lateral offset that give `rotation` the photo's silhouette area and centroid.
    fn place(&self, rotation: Rotation3<f64>, fov_x: f64, scratch: &mut Scratch) -> Pose {
        let level = 0;
        let photo = &self.levels[level].target.silhouette;
        let photo_area = photo.area();
        let (pu, pv) = photo.centroid();
        let intrinsics = self.level_intrinsics(level, fov_x);
        let ray = intrinsics.unproject(&Point2::new(pu, pv));
        // A bounding sphere of radius r at distance d covers π (f r / d)² pixels.
        let mut distance = (intrinsics.fx * self.mesh.radius * (PI / photo_area.max(1.0)).sqrt())
            .max(2.0 * self.mesh.radius);
        let mut pose = Pose {
            rotation,
            t: ray / ray.z * distance,
            fov_x,
        };
        for _ in 0..3 {
            self.rasterise(level, &pose, scratch);
            let coverage = &scratch.coverage;
            let model = Silhouette {
                width: coverage.width,
                height: coverage.height,
                coverage: coverage.values.clone(),
                ignore: None,
            };
            let area = model.area();
            if area <= 0.0 {
                break;
            }
            distance *= (area / photo_area).sqrt();
            let (mu, mv) = model.centroid();
            let shift = Vector3::new((pu - mu) / intrinsics.fx, (pv - mv) / intrinsics.fy, 0.0);
            pose.t = (pose.t / pose.t.z + shift) * distance;
        }
        pose
    }

    /// The seed's 3×4×4 orientations, each placed, refined briefly at the coarse level.
    /// The finer levels by least squares (the seed ran the simplex twice per level; this
    /// converges in a few iterations), the field of view if asked, and the final outline
    /// residual in full-resolution pixels: XOR area / `outline`.
    fn finish(
        &self,
        start: &Pose,
        outline: f64,
        options: &RegistrationOptions,
        rng: &mut Pcg64,
        scratch: &mut Scratch,
    ) -> (Pose, f64, usize) {
        let finest = self.levels.len() - 1;
        let mut pose = *start;
        let mut evaluations = 0;
        for level in 1..=finest {
            let (refined, _, used) =
                self.least_squares(level, &pose, LEAST_SQUARES_ITERATIONS, false, scratch);
            pose = refined;
            evaluations += used;
        }
        if options.fit_fov {
            if options.fov_line_search {
                // The search re-fits the pose at every step: a level below the finest keeps it cheap.
                let level = finest.saturating_sub(1);
                let value = self.objective(level, &pose, scratch);
                let used;
                (pose, _, used) = self.search_fov(level, &pose, value, rng, scratch);
                evaluations += used;
            }
            let (fitted, _, used) =
                self.least_squares(finest, &pose, FOV_LEAST_SQUARES_ITERATIONS, true, scratch);
            pose = fitted;
            evaluations += used;
        }
        self.rasterise(finest, &pose, scratch);
        let score = self.levels[finest]
            .target
            .compare(&scratch.coverage, &mut scratch.similarity);
        (pose, score.xor / outline, evaluations)
    }

    /// The 48 orientations placed and briefly refined at the coarse level; the best `keep`
    /// refined until their minimum repeats. Returns those in order, then the rest unrefined.
    fn automatic_start(&self, fov_x: f64, keep: usize, seed: u64) -> (Vec<Candidate>, usize) {
        let orientations: Vec<Rotation3<f64>> = (0..3)
            .flat_map(|i| (0..4).flat_map(move |j| (0..4).map(move |k| (i, j, k))))
            .map(|(i, j, k)| {
                let roll = f64::from(i) * 2.0 * PI / 3.0;
                let pitch = (f64::from(j) - 1.5) * PI / 4.0;
                let yaw = f64::from(k) * PI / 2.0;
                Rotation3::from_euler_angles(roll, pitch, yaw)
            })
            .collect();
        let steps = Steps {
            rotation: 0.35,
            translation: 0.03,
        };
        let mut results: Vec<(Pose, f64, usize)> = orientations
            .par_iter()
            .enumerate()
            .map_init(Scratch::default, |scratch, (index, &rotation)| {
                let mut rng = Pcg64::seed_from_u64(seed ^ ((index as u64 + 1) * 0x9e37_79b9));
                let placed = self.place(rotation, fov_x, scratch);
                self.refine(0, &placed, steps, 40, &mut rng, scratch)
            })
            .collect();
        let evaluations = results.iter().map(|r| r.2).sum::<usize>() + 3 * results.len();
        results.sort_by(|a, b| a.1.total_cmp(&b.1));
        let rest: Vec<Candidate> = results
            .split_off(keep.max(1).min(results.len()))
            .into_iter()
            .map(|(pose, _, _)| Candidate {
                pose,
                refined: false,
            })
            .collect();
        let refined: Vec<(Pose, f64, usize)> = results
            .par_iter()
            .enumerate()
            .map_init(Scratch::default, |scratch, (index, (pose, _, _))| {
                let mut rng = Pcg64::seed_from_u64(seed ^ ((index as u64 + 101) * 0x9e37_79b9));
                self.refine_candidate(pose, &mut rng, scratch)
            })
            .collect();
        let evaluations = evaluations + refined.iter().map(|r| r.2).sum::<usize>();
        let mut refined: Vec<(Pose, f64)> = refined.into_iter().map(|(p, v, _)| (p, v)).collect();
        refined.sort_by(|a, b| a.1.total_cmp(&b.1));
        let candidates = refined
            .into_iter()
            .map(|(pose, _)| Candidate {
                pose,
                refined: true,
            })
            .chain(rest)
            .collect();
        (candidates, evaluations)
    }

    /// A coarse-level refinement as the best orientations of the automatic start get.
    fn refine_candidate(
        &self,
        pose: &Pose,
        rng: &mut Pcg64,
        scratch: &mut Scratch,
    ) -> (Pose, f64, usize) {
        let steps = Steps {
            rotation: 0.35,
            translation: 0.03,
        };
        let budget = Budget {
            run_evaluations: 150,
            runs: 3,
        };
        self.refine_until_repeated(0, pose, steps, budget, rng, scratch)
    }

    /// Seed section 5.5.3: step the field of view, scale the translation so that the object keeps
    /// its size, re-fit the pose briefly, keep improvements, halve the step when none.
    fn search_fov(
        &self,
        level: usize,
        pose: &Pose,
        value: f64,
        rng: &mut Pcg64,
        scratch: &mut Scratch,
    ) -> (Pose, f64, usize) {
        let (mut best, mut best_value) = (*pose, value);
        let mut step = FOV_SEARCH_START * pose.fov_x;
        let mut evaluations = 0;
        let steps = Steps {
            rotation: 0.002,
            translation: 0.002,
        };
        while step > FOV_SEARCH_END * pose.fov_x {
            let mut improved = false;
            for direction in [1.0, -1.0] {
                let fov_x = best.fov_x + direction * step;
                let focal_ratio = (0.5 * best.fov_x).tan() / (0.5 * fov_x).tan();
                let trial = Pose {
                    t: best.t * focal_ratio,
                    fov_x,
                    ..best
                };
                let (fitted, fitted_value, used) =
                    self.refine(level, &trial, steps, 50, rng, scratch);
                evaluations += used;
                if self.fov_within_range(&trial)
                    && fitted_value < best_value * (1.0 - FOV_SIGNIFICANT_GAIN)
                {
                    (best, best_value) = (fitted, fitted_value);
                    improved = true;
                    break;
                }
            }
            if !improved {
                step *= 0.5;
            }
        }
        (best, best_value, evaluations)
    }
}

/// Register the photo's `silhouette` to `mesh`, starting from `start`, with `intrinsics` known
/// but for the field of view (their field of view is the starting value).
pub fn register(
    mesh: &SilhouetteMesh,
    silhouette: &Silhouette,
    intrinsics: &Intrinsics,
    start: &Start,
    options: &RegistrationOptions,
) -> Result<Registration, RegistrationError> {
    let begun = Instant::now();
    if (silhouette.width, silhouette.height) != (intrinsics.width, intrinsics.height) {
        return Err(RegistrationError::SizeMismatch {
            what: "the intrinsics",
            width: silhouette.width,
            height: silhouette.height,
            got_width: intrinsics.width,
            got_height: intrinsics.height,
        });
    }
    if options.blur_sigma_px.is_nan() || options.blur_sigma_px <= 0.0 {
        return Err(RegistrationError::InvalidParameter {
            field: "blur_sigma_px",
            message: format!("must be positive, got {}", options.blur_sigma_px),
        });
    }
    if mesh.radius <= 0.0 {
        return Err(RegistrationError::Mesh("the mesh has no extent".into()));
    }
    let coarse_factor = (f64::from(silhouette.width) / f64::from(options.coarse_width.max(16)))
        .round()
        .max(1.0) as u32;
    let mut factors = vec![coarse_factor];
    if coarse_factor >= 4 {
        factors.push(coarse_factor / 2);
    }
    if coarse_factor > 1 {
        factors.push(1);
    }
    // Metres per full-resolution pixel at the object, from the silhouette's size.
    let footprint = mesh.radius * (PI / silhouette.area().max(1.0)).sqrt();
    let levels = factors
        .iter()
        .map(|&factor| Level {
            target: Target::new(silhouette.downsampled(factor), options.blur_sigma_px),
            factor: f64::from(factor),
            mesh: if factor > 1 {
                mesh.simplified(LOD_CELL_PX * footprint * f64::from(factor))
            } else {
                mesh.clone()
            },
        })
        .collect::<Vec<_>>();
    let problem = Problem {
        mesh,
        intrinsics: *intrinsics,
        levels,
        supersampling: options.supersampling.max(1),
    };
    let mut rng = Pcg64::seed_from_u64(options.seed);
    let mut scratch = Scratch::default();
    let mut warnings = Vec::new();

    let (first, kind, mut evaluations, mut fallbacks) = match start {
        Start::Automatic => {
            let (candidates, evaluations) =
                problem.automatic_start(intrinsics.fov_x(), options.keep_best, options.seed);
            let mut candidates = candidates.into_iter();
            let first = candidates.next().ok_or_else(|| {
                RegistrationError::Mesh("no start orientation could be placed".into())
            })?;
            (
                first.pose,
                StartKind::Automatic,
                evaluations,
                candidates.collect(),
            )
        }
        Start::Commanded(camera) => {
            if (camera.intrinsics.width, camera.intrinsics.height)
                != (intrinsics.width, intrinsics.height)
            {
                return Err(RegistrationError::SizeMismatch {
                    what: "the commanded camera",
                    width: intrinsics.width,
                    height: intrinsics.height,
                    got_width: camera.intrinsics.width,
                    got_height: camera.intrinsics.height,
                });
            }
            let pose = Pose::from_camera(camera, mesh);
            // Steps of the size of a commanded pose's errors: 5° and 5 % (a manual placement may be
            // 10 % off); 2 % steps left some starts in a neighbouring basin.
            let steps = Steps {
                rotation: 0.1,
                translation: 0.05,
            };
            let (pose, _, used) = problem.refine_until_repeated(
                0,
                &pose,
                steps,
                Budget {
                    run_evaluations: 80,
                    runs: 2,
                },
                &mut rng,
                &mut scratch,
            );
            (pose, StartKind::Commanded, used, Vec::new())
        }
    };
    let outline = silhouette.outline_length().max(1) as f64;
    let (mut pose, mut residual_px, used) =
        problem.finish(&first, outline, options, &mut rng, &mut scratch);
    evaluations += used;
    // An untrusted fit sat in a wrong basin: try the other refined orientations, and after a
    // commanded start the automatic one, keeping the closest outline.
    if residual_px > TRUSTED_RESIDUAL_PX && kind == StartKind::Commanded {
        let (candidates, used) =
            problem.automatic_start(intrinsics.fov_x(), options.keep_best, options.seed);
        evaluations += used;
        fallbacks = candidates;
    }
    for candidate in fallbacks.into_iter().take(FALLBACK_STARTS) {
        if residual_px <= TRUSTED_RESIDUAL_PX {
            break;
        }
        let mut start = candidate.pose;
        if !candidate.refined {
            let used;
            (start, _, used) = problem.refine_candidate(&start, &mut rng, &mut scratch);
            evaluations += used;
        }
        let (refined, residual, used) =
            problem.finish(&start, outline, options, &mut rng, &mut scratch);
        evaluations += used;
        if residual < residual_px {
            (pose, residual_px) = (refined, residual);
        }
    }
    let mut confidence =
        (-((residual_px - TRUSTED_RESIDUAL_PX).max(0.0) / RESIDUAL_FALLOFF_PX)).exp();
    if residual_px > TRUSTED_RESIDUAL_PX {
        warnings.push(format!(
            "outlines differ by {residual_px:.2} px on average (trusted up to {TRUSTED_RESIDUAL_PX} px)"
        ));
    }
    let border = silhouette.border_fraction();
    if border > 0.0 {
        confidence = confidence.min(CUT_OFF_CONFIDENCE);
        warnings.push(format!(
            "the silhouette touches the image border ({:.1} % of it): the object is cut off",
            100.0 * border
        ));
    }
    Ok(Registration {
        camera: pose.camera(mesh, intrinsics),
        residual_px,
        confidence,
        evaluations,
        start: kind,
        seconds: begun.elapsed().as_secs_f64(),
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects;
    use crate::registration::simulated::{PoseErrors, ViewRange, silhouette_photo};
    use rand_pcg::Pcg64;

    /// A random view of `name` as the registration benchmark makes them, and its silhouette.
    fn view(
        name: &str,
        seed: u64,
        range: &ViewRange,
    ) -> (Camera, Result<Silhouette, RegistrationError>) {
        let object = objects::builtin(name).unwrap();
        let mesh = SilhouetteMesh::new(&object.mesh);
        let mut rng = Pcg64::seed_from_u64(seed);
        let camera = range.random_camera(&mesh.centre_of_gravity, mesh.radius, &mut rng);
        let lamp = camera.position() + Vector3::new(0.3, -0.2, 0.5);
        let photo = silhouette_photo(&object, &camera, &lamp, 0.01, &mut rng);
        (camera, Silhouette::segment(&photo))
    }

    fn figurine() -> SilhouetteMesh {
        SilhouetteMesh::new(&objects::builtin("figurine").unwrap().mesh)
    }

    #[test]
    fn automatic_start_recovers_a_random_pose() {
        let (truth, silhouette) = view("figurine", 1, &ViewRange::standard());
        let silhouette = silhouette.unwrap();
        let result = register(
            &figurine(),
            &silhouette,
            &truth.intrinsics,
            &Start::Automatic,
            &RegistrationOptions::default(),
        )
        .unwrap();
        let errors = PoseErrors::between(&result.camera, &truth);
        assert!(errors.rotation_deg < 0.2, "{errors:?}");
        assert!(errors.translation_rel < 0.003, "{errors:?}");
        assert!(errors.fov_rel < 0.005, "{errors:?}");
        assert!(result.confidence > 0.9, "{result:?}");
        assert_eq!(result.start, StartKind::Automatic);
    }

    #[test]
    fn commanded_start_five_degrees_off_converges() {
        let (truth, silhouette) = view("figurine", 2, &ViewRange::standard());
        let silhouette = silhouette.unwrap();
        let mesh = figurine();
        let tilt = Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(1.0, -2.0, 0.5)),
            5f64.to_radians(),
        );
        let g = mesh.centre_of_gravity.coords;
        let true_pose = Pose::from_camera(&truth, &mesh);
        let commanded = Pose {
            rotation: tilt * true_pose.rotation,
            t: true_pose.t * 1.02 + Vector3::new(0.01, -0.005, 0.0),
            ..true_pose
        }
        .camera(&mesh, &truth.intrinsics);
        assert!(
            (commanded.world_to_camera * nalgebra::Point3::from(g)
                - nalgebra::Point3::from(true_pose.t * 1.02 + Vector3::new(0.01, -0.005, 0.0)))
            .norm()
                < 1e-12
        );
        let before = PoseErrors::between(&commanded, &truth);
        assert!(before.rotation_deg > 4.9);
        let options = RegistrationOptions {
            fit_fov: false,
            ..RegistrationOptions::default()
        };
        let result = register(
            &mesh,
            &silhouette,
            &truth.intrinsics,
            &Start::Commanded(commanded),
            &options,
        )
        .unwrap();
        let errors = PoseErrors::between(&result.camera, &truth);
        assert!(errors.rotation_deg < 0.2, "{errors:?}");
        assert!(errors.translation_rel < 0.003, "{errors:?}");
        assert_eq!(result.start, StartKind::Commanded);
    }

    #[test]
    fn the_field_of_view_fit_moves_a_wrong_field_of_view_towards_the_truth() {
        let (truth, silhouette) = view("figurine", 1, &ViewRange::standard());
        let wrong = truth.intrinsics.with_fov_x(truth.intrinsics.fov_x() * 1.03);
        let options = RegistrationOptions {
            fit_fov: true,
            ..RegistrationOptions::default()
        };
        let result = register(
            &figurine(),
            &silhouette.unwrap(),
            &wrong,
            &Start::Automatic,
            &options,
        )
        .unwrap();
        let errors = PoseErrors::between(&result.camera, &truth);
        assert!(errors.fov_rel < 0.02, "{errors:?}");
        assert!(errors.rotation_deg < 0.2, "{errors:?}");
        assert!(result.confidence > 0.9, "{result:?}");
        // The seed's line search first: bounded to its range around the starting field of view.
        let options = RegistrationOptions {
            fov_line_search: true,
            ..options
        };
        let result = register(
            &figurine(),
            &view("figurine", 1, &ViewRange::standard()).1.unwrap(),
            &wrong,
            &Start::Automatic,
            &options,
        )
        .unwrap();
        let moved = result.camera.intrinsics.fov_x() / wrong.fov_x() - 1.0;
        assert!(moved.abs() <= FOV_SEARCH_RANGE + 1e-9, "{moved}");
        assert!(
            moved.abs() > 1e-4,
            "the search moved the field of view: {moved}"
        );
    }

    #[test]
    fn a_wrong_object_is_not_registered_with_confidence() {
        // Not sphere5: the figurine's round base seen from below has a sphere's silhouette.
        let (truth, silhouette) = view("tile", 3, &ViewRange::standard());
        let result = register(
            &figurine(),
            &silhouette.unwrap(),
            &truth.intrinsics,
            &Start::Automatic,
            &RegistrationOptions::default(),
        )
        .unwrap();
        assert!(result.confidence < 0.5, "{result:?}");
        assert!(result.residual_px > 1.0, "{result:?}");
        assert!(!result.warnings.is_empty());
    }

    #[test]
    fn a_cut_off_silhouette_has_low_confidence() {
        let close = ViewRange {
            fill: (1.3, 1.3),
            ..ViewRange::standard()
        };
        let (truth, silhouette) = view("figurine", 4, &close);
        let silhouette = silhouette.unwrap();
        assert!(silhouette.border_fraction() > 0.0);
        let options = RegistrationOptions {
            fit_fov: false,
            ..RegistrationOptions::default()
        };
        let result = register(
            &figurine(),
            &silhouette,
            &truth.intrinsics,
            &Start::Commanded(truth),
            &options,
        )
        .unwrap();
        assert!(result.confidence <= CUT_OFF_CONFIDENCE, "{result:?}");
        assert!(
            result.warnings.iter().any(|w| w.contains("border")),
            "{:?}",
            result.warnings
        );
    }

    #[test]
    fn mismatched_sizes_are_refused() {
        let (truth, silhouette) = view(
            "figurine",
            5,
            &ViewRange {
                width: 200,
                height: 132,
                ..ViewRange::standard()
            },
        );
        let wrong = Intrinsics::from_fov(201, 132, truth.intrinsics.fov_x());
        let error = register(
            &figurine(),
            &silhouette.unwrap(),
            &wrong,
            &Start::Automatic,
            &RegistrationOptions::default(),
        )
        .unwrap_err();
        assert!(
            matches!(
                error,
                RegistrationError::SizeMismatch {
                    what: "the intrinsics",
                    ..
                }
            ),
            "{error}"
        );
    }
}
