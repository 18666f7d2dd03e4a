//! Choosing the next view (seed section 7.5.1): camera and lamp directions sampled on a sphere
//! under a fresh random rotation each view, the best pair refined by the downhill simplex, all
//! within the workspace; the baselines a person would otherwise use; and the stopping rule.

use std::f64::consts::PI;

use nalgebra::{DVector, Point3, Rotation3, Unit, Vector3};
use rand::{Rng, RngExt};

use crate::geometry::Ray;
use crate::kinematics::{Angle, Directions, Kinematics};
use crate::light::BarPlace;
use crate::planner::state::{PlanningState, ViewPose};
use crate::reconstruct::Progress;
use crate::registration::simplex::{SimplexOptions, minimise};

/// Where camera and lamp may go: the rig's kinematics (axis ranges, fixed angles, mount
/// distances; manual axes are ranges a person may be asked to reach) and the smallest
/// camera–lamp angle seen from the object (section 7.6.2). Its centre is in the planning
/// atlas's (the object's) coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Workspace {
    pub kinematics: Kinematics,
    pub min_separation_deg: f64,
    /// A bar of mirror spheres that must show the lamp, where the lamp is found from it.
    pub lamp_bar: Option<LampBar>,
}

/// A bar the lamp is located from (a person's lamp in a manual session): where it stands in the
/// rig's frame (the object's at turntable 0), and how far (σ, m) from where it is asked a lamp
/// may land. The uncertainty planner proposes no view whose lamp it could not locate there.
#[derive(Debug, Clone, PartialEq)]
pub struct LampBar {
    pub bar: BarPlace,
    pub lamp_sigma_m: f64,
}

/// A view as the four angles the search moves: camera azimuth and elevation, lamp azimuth and
/// elevation, radians, in the object's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewAngles {
    pub camera: (f64, f64),
    pub light: (f64, f64),
}

fn direction(azimuth: f64, elevation: f64) -> Vector3<f64> {
    Vector3::new(
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    )
}

fn angles_of(d: &Vector3<f64>) -> (f64, f64) {
    (d.y.atan2(d.x), d.z.clamp(-1.0, 1.0).asin())
}

/// The range of elevations (degrees) an angle of a mount takes.
fn angle_range(angle: &Angle) -> (f64, f64) {
    match angle {
        Angle::Fixed(v) => (*v, *v),
        Angle::Axis {
            zero_deg,
            sign,
            range_deg: (lo, hi),
            ..
        } => {
            let (a, b) = (zero_deg + sign * lo, zero_deg + sign * hi);
            (a.min(b), a.max(b))
        }
    }
}

impl ViewAngles {
    fn directions(&self) -> Directions {
        let deg = |(a, e): (f64, f64)| (a.to_degrees(), e.to_degrees());
        Directions {
            camera: deg(self.camera),
            lamp: deg(self.light),
        }
    }

    fn of(directions: &Directions) -> Self {
        let rad = |(a, e): (f64, f64)| (a.to_radians(), e.to_radians());
        Self {
            camera: rad(directions.camera),
            light: rad(directions.lamp),
        }
    }
}

impl Workspace {
    /// Camera elevations the rig can give, degrees.
    pub fn camera_elevation_deg(&self) -> (f64, f64) {
        angle_range(&self.kinematics.camera.elevation)
    }

    /// Lamp elevations the rig can give, degrees.
    pub fn light_elevation_deg(&self) -> (f64, f64) {
        angle_range(&self.kinematics.lamp.elevation)
    }

    /// The view nearest to `angles` that the rig reaches.
    pub fn reach(&self, angles: &ViewAngles) -> ViewAngles {
        ViewAngles::of(&self.kinematics.nearest_reachable(&angles.directions()))
    }

    /// Camera and lamp positions of `angles` (object frame).
    pub fn pose(&self, angles: &ViewAngles) -> ViewPose {
        let k = &self.kinematics;
        ViewPose {
            camera: k.centre + direction(angles.camera.0, angles.camera.1) * k.camera.distance_m,
            light: k.centre + direction(angles.light.0, angles.light.1) * k.lamp.distance_m,
        }
    }

    /// Whether the view is one to propose: camera and lamp far enough apart (section 7.6.2), and
    /// where the lamp is found from a bar, a lamp the bar can locate (its spheres neither hidden
    /// nor shadowed by each other or by the object, `state`'s mesh).
    fn allowed(&self, state: &PlanningState, angles: &ViewAngles) -> bool {
        let pose = self.pose(angles);
        let c = &self.kinematics.centre;
        let separated = (pose.camera - c).angle(&(pose.light - c))
            >= self.min_separation_deg.to_radians() - 1e-9;
        separated
            && self.lamp_bar.as_ref().is_none_or(|b| {
                let turn = self.kinematics.turn_for(&angles.directions()).to_radians();
                let bar = b.bar.turned(c, -turn);
                let object = |from: &Point3<f64>, to: &Point3<f64>| {
                    let d = to - from;
                    let length = d.norm();
                    length > 0.0
                        && state
                            .caster()
                            .occluded(&Ray::new(*from, d / length), length)
                };
                bar.locates((&pose.camera, &pose.light), b.lamp_sigma_m, &object)
            })
    }
}

/// Which planner proposes the views.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Planner {
    /// The uncertainty planner of chapter 7.
    Uncertainty,
    /// Cameras on a golden-angle spiral over the workspace, each lamp 45° beside its camera.
    Uniform,
    /// Camera and lamp anywhere in the workspace, at random.
    Random,
    /// A person's habit: the front half only, the lamp 20–30° beside the camera.
    Expert,
}

impl Planner {
    pub const ALL: [Planner; 4] = [
        Planner::Uncertainty,
        Planner::Uniform,
        Planner::Random,
        Planner::Expert,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            Self::Uncertainty => "uncertainty",
            Self::Uniform => "uniform",
            Self::Random => "random",
            Self::Expert => "expert",
        }
    }
}

impl std::str::FromStr for Planner {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "uncertainty" => Ok(Self::Uncertainty),
            "uniform" => Ok(Self::Uniform),
            "random" => Ok(Self::Random),
            "expert" => Ok(Self::Expert),
            other => Err(format!(
                "{other}: not a planner (uncertainty, uniform, random, expert)"
            )),
        }
    }
}

/// How hard the uncertainty planner searches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchOptions {
    /// Directions on the sphere for the discrete search (camera and lamp each).
    pub directions: usize,
    /// Objective evaluations of the simplex refinement.
    pub refine_evaluations: usize,
}

impl Default for SearchOptions {
    fn default() -> Self {
        Self {
            directions: 24,
            refine_evaluations: 60,
        }
    }
}

/// `count` directions spread evenly over the sphere (Fibonacci lattice), turned by `rotation`.
fn sphere_directions(count: usize, rotation: &Rotation3<f64>) -> Vec<Vector3<f64>> {
    let golden = PI * (3.0 - 5f64.sqrt());
    (0..count)
        .map(|k| {
            let z = 1.0 - 2.0 * (k as f64 + 0.5) / count as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = k as f64 * golden;
            rotation * Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

fn random_rotation(rng: &mut dyn Rng) -> Rotation3<f64> {
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let axis = Unit::try_new(axis, 1e-6).unwrap_or(Vector3::z_axis());
    Rotation3::from_axis_angle(&axis, rng.random_range(0.0..2.0 * PI))
}

fn random_in(range: (f64, f64), rng: &mut dyn Rng) -> f64 {
    // Uniform in area: sin(elevation) uniform.
    let (a, b) = (range.0.to_radians().sin(), range.1.to_radians().sin());
    rng.random_range(a.min(b)..=a.max(b)).asin()
}

/// The view `planner` proposes as view number `index` (0-based) of a session of `budget`;
/// always one the rig reaches (the baselines' wishes are moved to the nearest reachable view).
pub fn propose(
    planner: Planner,
    state: &PlanningState,
    workspace: &Workspace,
    options: &SearchOptions,
    index: usize,
    budget: usize,
    rng: &mut dyn Rng,
) -> ViewAngles {
    let (camera_range, light_range) = (
        workspace.camera_elevation_deg(),
        workspace.light_elevation_deg(),
    );
    let clamp_light = |e: f64| e.clamp(light_range.0.to_radians(), light_range.1.to_radians());
    let wish = match planner {
        Planner::Uncertainty => return best_view(state, workspace, options, rng),
        Planner::Uniform => {
            let golden = PI * (3.0 - 5f64.sqrt());
            let (lo, hi) = camera_range;
            let t = (index as f64 + 0.5) / budget.max(1) as f64;
            let elevation = (lo + (hi - lo) * t).to_radians();
            let azimuth = index as f64 * golden;
            ViewAngles {
                camera: (azimuth, elevation),
                light: (azimuth + PI / 4.0, clamp_light(elevation)),
            }
        }
        Planner::Random => {
            let mut last = None;
            for _ in 0..200 {
                let wish = ViewAngles {
                    camera: (rng.random_range(-PI..PI), random_in(camera_range, rng)),
                    light: (rng.random_range(-PI..PI), random_in(light_range, rng)),
                };
                let reached = workspace.reach(&wish);
                last = Some(reached);
                if workspace.allowed(state, &reached) {
                    break;
                }
            }
            return last.expect("at least one try");
        }
        Planner::Expert => {
            let azimuth = rng.random_range(-PI / 2.0..PI / 2.0);
            let (lo, hi) = camera_range;
            let elevation = rng.random_range(lo.max(0.0)..=hi.clamp(lo.max(0.0), 45.0));
            let offset = rng
                .random_range(20f64..30.0)
                .max(workspace.min_separation_deg);
            ViewAngles {
                camera: (azimuth, elevation.to_radians()),
                light: (
                    azimuth + offset.to_radians(),
                    clamp_light(elevation.to_radians()),
                ),
            }
        }
    };
    workspace.reach(&wish)
}

/// Gain of the reachable view nearest to `angles` (−1, below any real gain, where the workspace
/// does not allow it: camera and lamp too close, section 7.6.2, or a lamp the bar cannot
/// locate), and that view.
fn gain_of(state: &PlanningState, workspace: &Workspace, angles: &ViewAngles) -> (f64, ViewAngles) {
    let reached = workspace.reach(angles);
    let gain = if workspace.allowed(state, &reached) {
        state.gain(&workspace.pose(&reached))
    } else {
        -1.0
    };
    (gain, reached)
}

/// The uncertainty planner's view: the best pair of sphere directions (each moved to the
/// nearest view the rig reaches), refined by the downhill simplex over the four angles. Views
/// the workspace does not allow rank below every allowed one; only where no candidate is
/// allowed is one of them returned.
pub fn best_view(
    state: &PlanningState,
    workspace: &Workspace,
    options: &SearchOptions,
    rng: &mut dyn Rng,
) -> ViewAngles {
    let rotation = random_rotation(rng);
    let candidates: Vec<(f64, f64)> = sphere_directions(options.directions, &rotation)
        .iter()
        .map(angles_of)
        .collect();
    let mut best = (f64::NEG_INFINITY, None);
    for &camera in &candidates {
        for &light in &candidates {
            let (gain, reached) = gain_of(state, workspace, &ViewAngles { camera, light });
            if gain > best.0 {
                best = (gain, Some(reached));
            }
        }
    }
    let start = best.1.unwrap_or_else(|| {
        workspace.reach(&ViewAngles {
            camera: (0.0, 0.0),
            light: (PI / 2.0, 0.0),
        })
    });
    let x0 = DVector::from_vec(vec![
        start.camera.0,
        start.camera.1,
        start.light.0,
        start.light.1,
    ]);
    let step = 0.5 * (4.0 * PI / options.directions as f64).sqrt();
    let to_angles = |x: &DVector<f64>| ViewAngles {
        camera: (x[0], x[1]),
        light: (x[2], x[3]),
    };
    let mut objective = |x: &DVector<f64>| -gain_of(state, workspace, &to_angles(x)).0;
    let refined = minimise(
        &mut objective,
        &x0,
        &DVector::from_element(4, step),
        &SimplexOptions {
            max_evaluations: options.refine_evaluations,
            ..SimplexOptions::default()
        },
        rng,
    );
    if -refined.value > best.0 {
        workspace.reach(&to_angles(&refined.x))
    } else {
        start
    }
}

/// Why a session stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The last view raised no texel's rank and shrank the covariance of the texels already
    /// measured in full by less than the threshold's share.
    GainBelowThreshold,
    /// The view budget is spent.
    BudgetSpent,
}

/// The stopping rule (threshold 0: only the budget stops), from the per-texel log10 ‖CoV‖ (+inf below full rank) and rank sums
/// before and after the last view. Texels no view reaches (the underside on a turntable) would
/// dominate any sum of rank-aware scores for ever, so the rule reads ranks gained and the
/// relative shrinking of ‖CoV‖ over the texels that were already fully measured instead.
pub fn should_stop(
    before: (&[f64], u64),
    after: (&[f64], u64),
    views: usize,
    budget: usize,
    threshold: f64,
) -> Option<StopReason> {
    if views >= budget {
        return Some(StopReason::BudgetSpent);
    }
    if threshold <= 0.0 || after.1 > before.1 {
        return None;
    }
    let (mut old, mut new) = (0.0, 0.0);
    for (b, a) in before.0.iter().zip(after.0) {
        if b.is_finite() {
            old += 10f64.powf(*b);
            new += 10f64.powf(*a);
        }
    }
    (old > 0.0 && (old - new) < threshold * old).then_some(StopReason::GainBelowThreshold)
}

/// A planned acquisition run against a known truth: the views, the objective and fully
/// measured texels after each, and why it stopped.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlanRun {
    pub views: Vec<[f64; 4]>,
    pub objective: Vec<f64>,
    pub full_rank_texels: Vec<usize>,
    pub stop: StopReason,
}

/// What a planned run may do and when it stops.
#[derive(Debug, Clone, PartialEq)]
pub struct RunLimits {
    pub workspace: Workspace,
    pub search: SearchOptions,
    /// Most views.
    pub budget: usize,
    /// The stopping rule's threshold (0: use the whole budget).
    pub threshold: f64,
}

/// Plan and "capture" views one after another, each adding its samples to `state` (whose
/// estimate is the truth, or the current fit in a session), until the stopping rule says stop.
pub fn plan_run(
    state: &mut PlanningState,
    planner: Planner,
    limits: &RunLimits,
    rng: &mut dyn Rng,
    progress: &dyn Progress,
) -> PlanRun {
    let RunLimits {
        workspace,
        search: options,
        budget,
        threshold,
    } = limits;
    let (budget, threshold) = (*budget, *threshold);
    progress.stage(planner.name(), budget as u64);
    let mut run = PlanRun {
        views: Vec::new(),
        objective: Vec::new(),
        full_rank_texels: Vec::new(),
        stop: StopReason::BudgetSpent,
    };
    let mut before = (state.log_covariance_norms(), state.rank_sum());
    for index in 0..budget {
        let angles = propose(planner, state, workspace, options, index, budget, rng);
        state.add_view(&workspace.pose(&angles));
        run.views.push([
            angles.camera.0.to_degrees(),
            angles.camera.1.to_degrees(),
            angles.light.0.to_degrees(),
            angles.light.1.to_degrees(),
        ]);
        run.objective.push(state.objective());
        run.full_rank_texels.push(state.full_rank_texels());
        progress.advance(1);
        let after = (state.log_covariance_norms(), state.rank_sum());
        if let Some(reason) = should_stop(
            (&before.0, before.1),
            (&after.0, after.1),
            index + 1,
            budget,
            threshold,
        ) {
            run.stop = reason;
            break;
        }
        before = after;
    }
    run
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atlas::{AtlasOptions, build};
    use crate::light::BarPlace;
    use crate::objects::builtin;
    use crate::planner::truth_params;
    use crate::reconstruct::NoProgress;
    use nalgebra::Point3;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    /// sphere5's centre in its own coordinates.
    const CENTRE: Point3<f64> = Point3::new(0.0, 0.0, 0.1);

    fn manual(camera_elevation: (f64, f64), light_elevation: (f64, f64)) -> Workspace {
        Workspace {
            kinematics: Kinematics::manual(CENTRE, (0.6, camera_elevation), (0.5, light_elevation)),
            min_separation_deg: 10.0,
            lamp_bar: None,
        }
    }

    /// A turntable rig: the camera on a fixed arc at azimuth 0 moving in elevation, the lamp on
    /// an arm whose azimuth stops 30° short of straight behind.
    fn turntable() -> Workspace {
        let axis = |id: &str, range_deg| Angle::Axis {
            id: id.to_owned(),
            zero_deg: 0.0,
            sign: 1.0,
            range_deg,
        };
        Workspace {
            kinematics: Kinematics {
                centre: CENTRE,
                turntable: Some(crate::kinematics::Turntable {
                    id: "table".into(),
                    sign: 1.0,
                    range_deg: None,
                }),
                camera: crate::kinematics::Mount {
                    azimuth: Angle::Fixed(0.0),
                    elevation: axis("arc", (0.0, 60.0)),
                    distance_m: 0.6,
                },
                lamp: crate::kinematics::Mount {
                    azimuth: axis("lamp_az", (-150.0, 150.0)),
                    elevation: axis("lamp_el", (10.0, 70.0)),
                    distance_m: 0.5,
                },
            },
            min_separation_deg: 10.0,
            lamp_bar: None,
        }
    }
    const FAST: SearchOptions = SearchOptions {
        directions: 16,
        refine_evaluations: 30,
    };

    fn sphere5_state() -> PlanningState {
        let object = builtin("sphere5").unwrap();
        let atlas = build(&object.mesh, 24, &AtlasOptions::default()).unwrap();
        let params = truth_params(&atlas, &object);
        PlanningState::new(atlas, params)
    }

    fn run(planner: Planner, views: usize, seed: u64) -> PlanRun {
        let mut state = sphere5_state();
        let mut rng = Pcg64::seed_from_u64(seed);
        let limits = RunLimits {
            workspace: manual((-10.0, 70.0), (0.0, 80.0)),
            search: FAST,
            budget: views,
            threshold: 0.0,
        };
        plan_run(&mut state, planner, &limits, &mut rng, &NoProgress)
    }

    /// After the same number of views, the uncertainty planner leaves a lower objective (eq. 7.7,
    /// rank-aware) than a person's habit, random views and the uniform spiral, on two seeds.
    #[test]
    fn the_uncertainty_planner_leaves_less_uncertainty_than_the_baselines() {
        for seed in [1, 2] {
            let views = 6;
            let left = |p| *run(p, views, seed).objective.last().unwrap();
            let planned = left(Planner::Uncertainty);
            let others = [Planner::Expert, Planner::Random, Planner::Uniform].map(left);
            assert!(
                others.iter().all(|&o| planned < o),
                "seed {seed}: uncertainty {planned:e}, expert/random/uniform {others:?}"
            );
        }
    }

    /// No planner proposes a view the rig cannot reach, however much it would gain there: a
    /// narrow manual workspace and a turntable rig with a fixed camera arc; the axis positions
    /// of every proposal put camera and lamp where the planner said.
    #[test]
    fn proposals_stay_in_the_workspace() {
        let state = sphere5_state();
        let mut rng = Pcg64::seed_from_u64(5);
        for workspace in [manual((30.0, 40.0), (50.0, 60.0)), turntable()] {
            for planner in Planner::ALL {
                for index in 0..3 {
                    let angles = propose(planner, &state, &workspace, &FAST, index, 3, &mut rng);
                    let k = &workspace.kinematics;
                    let positions = k
                        .inverse(&angles.directions())
                        .unwrap_or_else(|e| panic!("{planner:?}: {angles:?}: {e}"));
                    let placed = k.forward(&positions).unwrap();
                    let pose = workspace.pose(&angles);
                    assert!(
                        (placed.camera - pose.camera).norm() < 1e-9
                            && (placed.lamp - pose.light).norm() < 1e-9,
                        "{planner:?}: {placed:?} vs {pose:?}"
                    );
                    assert!(
                        workspace.allowed(&state, &angles),
                        "{planner:?}: camera and lamp too close: {angles:?}"
                    );
                }
            }
        }
    }

    /// With a bar the lamp is found from (the simulator's: 1 cm spheres 2.2 cm apart beside the
    /// object, along −y of the rig), the uncertainty planner proposes only views whose lamp the
    /// bar can locate, 4 cm either side included, on a manual rig and on a turntable rig (whose
    /// bar turns against the object); a fair share of the workspace is ruled out.
    #[test]
    fn with_a_bar_the_planner_keeps_the_lamp_where_the_bar_can_locate_it() {
        let state = sphere5_state();
        let mut rng = Pcg64::seed_from_u64(8);
        let bar = LampBar {
            bar: BarPlace::between(
                [Point3::new(0.0, -0.2, 0.1), Point3::new(0.0, -0.31, 0.1)],
                0.01,
            ),
            lamp_sigma_m: 0.04,
        };
        for plain in [manual((0.0, 60.0), (0.0, 60.0)), turntable()] {
            let workspace = Workspace {
                lamp_bar: Some(bar.clone()),
                ..plain.clone()
            };
            let grid: Vec<ViewAngles> = (0..12)
                .flat_map(|c| (0..24).map(move |l| (c, l)))
                .map(|(c, l)| ViewAngles {
                    camera: ((30.0 * f64::from(c)).to_radians(), 0.2),
                    light: ((15.0 * f64::from(l)).to_radians(), 0.1),
                })
                .map(|a| workspace.reach(&a))
                .filter(|a| plain.allowed(&state, a))
                .collect();
            let ruled_out = grid
                .iter()
                .filter(|a| !workspace.allowed(&state, a))
                .count();
            let share = ruled_out as f64 / grid.len() as f64;
            assert!((0.02..0.6).contains(&share), "{share}");
            for index in 0..4 {
                let angles = propose(
                    Planner::Uncertainty,
                    &state,
                    &workspace,
                    &FAST,
                    index,
                    4,
                    &mut rng,
                );
                assert!(workspace.allowed(&state, &angles), "{angles:?}");
                // The same in the rig's frame, the bar where it stands (the object aside).
                let k = &workspace.kinematics;
                let positions = k.inverse(&angles.directions()).unwrap();
                let pose = workspace.pose(&angles);
                let in_rig = |p: &Point3<f64>| k.to_rig_frame(&positions, p).unwrap();
                let (camera, lamp) = (in_rig(&pose.camera), in_rig(&pose.light));
                assert!(
                    bar.bar.locates(
                        (&camera, &lamp),
                        bar.lamp_sigma_m,
                        &crate::light::shadowing::nothing
                    ),
                    "{angles:?}"
                );
            }
        }
        // A lamp beyond the object from the bar, high enough for the spheres not to shadow each
        // other: the object shadows the bar.
        let workspace = Workspace {
            lamp_bar: Some(bar.clone()),
            ..manual((0.0, 60.0), (0.0, 60.0))
        };
        let behind = ViewAngles {
            camera: (0.0, 10f64.to_radians()),
            light: (90f64.to_radians(), 40f64.to_radians()),
        };
        let nothing = &crate::light::shadowing::nothing;
        let pose = workspace.pose(&behind);
        let margin = bar.lamp_sigma_m;
        assert!(
            bar.bar
                .locates((&pose.camera, &pose.light), margin, nothing)
        );
        assert!(!workspace.allowed(&state, &behind));
    }

    /// The objective never rises over a run, and the run ends at its budget.
    #[test]
    fn the_objective_never_rises() {
        let run = run(Planner::Uncertainty, 5, 3);
        assert!(run.objective.windows(2).all(|w| w[1] <= w[0]), "{run:?}");
        assert_eq!((run.views.len(), run.stop), (5, StopReason::BudgetSpent));
    }

    /// The rule stops on a small shrinking of the fully measured texels' ‖CoV‖, not while ranks
    /// are gained, and ignores texels that stay unmeasured.
    #[test]
    fn the_stopping_rule_reads_ranks_and_the_measured_texels() {
        let inf = f64::INFINITY;
        let before = [0.0, 0.0, inf, inf];
        let shrunk = [-0.01, -0.01, inf, inf];
        assert_eq!(
            should_stop((&before, 8), (&shrunk, 8), 3, 10, 0.05),
            Some(StopReason::GainBelowThreshold)
        );
        assert_eq!(should_stop((&before, 8), (&shrunk, 9), 3, 10, 0.05), None);
        let halved = [-0.3, -0.3, inf, inf];
        assert_eq!(should_stop((&before, 8), (&halved, 8), 3, 10, 0.05), None);
        assert_eq!(
            should_stop((&before, 8), (&halved, 9), 10, 10, 0.05),
            Some(StopReason::BudgetSpent)
        );
        // Threshold 0 uses the whole budget, even when the measured texels' ‖CoV‖ grew.
        let grown = [0.1, 0.1, inf, inf];
        assert_eq!(should_stop((&before, 8), (&grown, 8), 3, 10, 0.0), None);
        assert_eq!(
            should_stop((&before, 8), (&grown, 8), 3, 10, 0.05),
            Some(StopReason::GainBelowThreshold)
        );
    }
}
