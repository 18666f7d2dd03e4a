//! Levenberg–Marquardt over fx, fy, cx, cy, k1, k2, p1, p2 (and k3 when asked) and every view's
//! pose, minimising the corners' reprojection error; rotations are updated by axis-angle steps
//! applied on the left, with analytic derivatives throughout.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix2x3, Matrix3, Point2, Point3, SMatrix, Translation3,
    UnitQuaternion, Vector2, Vector3,
};

use crate::camera::{Distortion, Intrinsics};
use crate::lens::zhang::InitialGuess;
use crate::lens::{Calibration, IntrinsicsStdDev, LensError};

/// Which parameters the refinement estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineConfig {
    /// Estimate the sixth-order radial k3; otherwise it stays at zero (wise for modest lenses,
    /// where k2 and k3 trade against each other).
    pub estimate_k3: bool,
}

const MAX_ITERATIONS: usize = 200;
const INITIAL_DAMPING: f64 = 1e-3;
const MAX_DAMPING: f64 = 1e12;
/// Stop once an accepted step lowers the cost by less than this fraction.
const CONVERGED: f64 = 1e-14;
/// Intrinsic parameters in order: fx, fy, cx, cy, k1, k2, p1, p2, k3.
const INTRINSICS: usize = 9;
const POSE: usize = 6;

/// The parameters being estimated.
#[derive(Debug, Clone)]
struct State {
    intrinsics: [f64; INTRINSICS],
    rotations: Vec<UnitQuaternion<f64>>,
    translations: Vec<Vector3<f64>>,
}

/// The problem: board points, each view's detected corners, which intrinsics are free.
struct Problem<'a> {
    object: &'a [Point3<f64>],
    views: &'a [Vec<Point2<f64>>],
    free: Vec<usize>,
}

/// Refine `initial` against the views' corners (in the order of `object`).
pub fn refine(
    object: &[Point3<f64>],
    views: &[Vec<Point2<f64>>],
    initial: InitialGuess,
    config: &RefineConfig,
) -> Result<Calibration, LensError> {
    let (width, height) = (initial.intrinsics.width, initial.intrinsics.height);
    let free_count = if config.estimate_k3 { 9 } else { 8 };
    let problem = Problem {
        object,
        views,
        free: (0..free_count).collect(),
    };
    let k = initial.intrinsics;
    let d = k.distortion;
    let mut state = State {
        intrinsics: [k.fx, k.fy, k.cx, k.cy, d.k1, d.k2, d.p1, d.p2, d.k3],
        rotations: initial.board_to_camera.iter().map(|p| p.rotation).collect(),
        translations: initial
            .board_to_camera
            .iter()
            .map(|p| p.translation.vector)
            .collect(),
    };
    let (mut residuals, mut jacobian) = problem.evaluate(&state, true);
    let mut jacobian = jacobian.take().expect("asked for");
    let mut cost = residuals.norm_squared();
    let mut damping = INITIAL_DAMPING;
    for _ in 0..MAX_ITERATIONS {
        let normal = jacobian.tr_mul(&jacobian);
        let gradient = jacobian.tr_mul(&residuals);
        let mut accepted = None;
        while damping < MAX_DAMPING {
            let mut damped = normal.clone();
            for k in 0..damped.nrows() {
                damped[(k, k)] += damping * normal[(k, k)].max(1e-12);
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&-&gradient)) else {
                damping *= 10.0;
                continue;
            };
            let candidate = problem.step(&state, &step);
            let (r, _) = problem.evaluate(&candidate, false);
            let candidate_cost = r.norm_squared();
            if candidate_cost < cost {
                accepted = Some((candidate, candidate_cost));
                damping = (damping * 0.3).max(1e-15);
                break;
            }
            damping *= 10.0;
        }
        let Some((candidate, candidate_cost)) = accepted else {
            break;
        };
        let improvement = (cost - candidate_cost) / cost.max(1e-300);
        state = candidate;
        cost = candidate_cost;
        let (r, j) = problem.evaluate(&state, true);
        residuals = r;
        jacobian = j.expect("asked for");
        if improvement < CONVERGED {
            break;
        }
    }
    Ok(problem.result(&state, &residuals, &jacobian, width, height))
}

impl Problem<'_> {
    fn parameter_count(&self) -> usize {
        self.free.len() + POSE * self.views.len()
    }

    /// Residuals (projected minus detected, x then y per corner) and, when asked, their Jacobian.
    fn evaluate(&self, state: &State, with_jacobian: bool) -> (DVector<f64>, Option<DMatrix<f64>>) {
        let rows = 2 * self.object.len() * self.views.len();
        let mut residuals = DVector::zeros(rows);
        let mut jacobian = with_jacobian.then(|| DMatrix::zeros(rows, self.parameter_count()));
        for (view, corners) in self.views.iter().enumerate() {
            let (rotation, t) = (&state.rotations[view], &state.translations[view]);
            for (k, (point, corner)) in self.object.iter().zip(corners).enumerate() {
                let row = 2 * (view * self.object.len() + k);
                let Some(projection) = project(&state.intrinsics, rotation, t, point) else {
                    residuals[row] = f64::INFINITY;
                    continue;
                };
                let r = projection.pixel - corner.coords;
                residuals[row] = r.x;
                residuals[row + 1] = r.y;
                if let Some(j) = jacobian.as_mut() {
                    for (column, &parameter) in self.free.iter().enumerate() {
                        j[(row, column)] = projection.by_intrinsics[(0, parameter)];
                        j[(row + 1, column)] = projection.by_intrinsics[(1, parameter)];
                    }
                    let offset = self.free.len() + POSE * view;
                    j.view_mut((row, offset), (2, POSE))
                        .copy_from(&projection.by_pose);
                }
            }
        }
        (residuals, jacobian)
    }

    /// The state moved by `step`: intrinsics added, rotations turned by exp([δω]×) on the left.
    fn step(&self, state: &State, step: &DVector<f64>) -> State {
        let mut next = state.clone();
        for (column, &parameter) in self.free.iter().enumerate() {
            next.intrinsics[parameter] += step[column];
        }
        for view in 0..self.views.len() {
            let offset = self.free.len() + POSE * view;
            let omega = Vector3::new(step[offset], step[offset + 1], step[offset + 2]);
            next.rotations[view] = UnitQuaternion::from_scaled_axis(omega) * state.rotations[view];
            next.translations[view] +=
                Vector3::new(step[offset + 3], step[offset + 4], step[offset + 5]);
        }
        next
    }

    /// The calibration at `state`, with standard deviations from σ²(JᵀJ)⁻¹.
    fn result(
        &self,
        state: &State,
        residuals: &DVector<f64>,
        jacobian: &DMatrix<f64>,
        width: u32,
        height: u32,
    ) -> Calibration {
        let points = self.object.len();
        let cost = residuals.norm_squared();
        let dof = (residuals.len() as f64 - self.parameter_count() as f64).max(1.0);
        let covariance = jacobian
            .tr_mul(jacobian)
            .cholesky()
            .map(|c| c.inverse() * (cost / dof));
        let mut sd = [0.0; INTRINSICS];
        if let Some(covariance) = covariance {
            for (column, &parameter) in self.free.iter().enumerate() {
                sd[parameter] = covariance[(column, column)].max(0.0).sqrt();
            }
        }
        let view_rms_px = (0..self.views.len())
            .map(|view| {
                let part = residuals.rows(2 * points * view, 2 * points);
                (part.norm_squared() / points as f64).sqrt()
            })
            .collect();
        let p = state.intrinsics;
        Calibration {
            intrinsics: intrinsics_of(&p, width, height),
            board_to_camera: state
                .rotations
                .iter()
                .zip(&state.translations)
                .map(|(r, t)| Isometry3::from_parts(Translation3::from(*t), *r))
                .collect(),
            rms_px: (cost / (points * self.views.len()) as f64).sqrt(),
            view_rms_px,
            std_dev: IntrinsicsStdDev {
                fx: sd[0],
                fy: sd[1],
                cx: sd[2],
                cy: sd[3],
                k1: sd[4],
                k2: sd[5],
                p1: sd[6],
                p2: sd[7],
                k3: sd[8],
            },
        }
    }
}

fn intrinsics_of(p: &[f64; INTRINSICS], width: u32, height: u32) -> Intrinsics {
    Intrinsics {
        width,
        height,
        fx: p[0],
        fy: p[1],
        cx: p[2],
        cy: p[3],
        distortion: Distortion {
            k1: p[4],
            k2: p[5],
            p1: p[6],
            p2: p[7],
            k3: p[8],
        },
    }
}

/// A board point's pixel and its derivatives.
struct Projection {
    pixel: Vector2<f64>,
    /// By fx, fy, cx, cy, k1, k2, p1, p2, k3.
    by_intrinsics: SMatrix<f64, 2, INTRINSICS>,
    /// By the left rotation step δω, then the translation.
    by_pose: SMatrix<f64, 2, POSE>,
}

/// Project `point` through the pose and intrinsics; None behind the camera.
fn project(
    p: &[f64; INTRINSICS],
    rotation: &UnitQuaternion<f64>,
    t: &Vector3<f64>,
    point: &Point3<f64>,
) -> Option<Projection> {
    let (fx, fy) = (p[0], p[1]);
    let rotated = rotation * point.coords;
    let c = rotated + t;
    if c.z <= 0.0 {
        return None;
    }
    let (x, y) = (c.x / c.z, c.y / c.z);
    let distortion = Distortion {
        k1: p[4],
        k2: p[5],
        p1: p[6],
        p2: p[7],
        k3: p[8],
    };
    let (d, by_normalised) = distortion.apply_with_jacobian(x, y);
    let r2 = x * x + y * y;
    let (r4, r6) = (r2 * r2, r2 * r2 * r2);
    let by_distortion = SMatrix::<f64, 2, 5>::from_row_slice(&[
        x * r2,
        x * r4,
        2.0 * x * y,
        r2 + 2.0 * x * x,
        x * r6,
        y * r2,
        y * r4,
        r2 + 2.0 * y * y,
        2.0 * x * y,
        y * r6,
    ]);
    let focal = nalgebra::Matrix2::new(fx, 0.0, 0.0, fy);
    let mut by_intrinsics = SMatrix::<f64, 2, INTRINSICS>::zeros();
    by_intrinsics[(0, 0)] = d.x;
    by_intrinsics[(1, 1)] = d.y;
    by_intrinsics[(0, 2)] = 1.0;
    by_intrinsics[(1, 3)] = 1.0;
    by_intrinsics
        .fixed_view_mut::<2, 5>(0, 4)
        .copy_from(&(focal * by_distortion));
    let by_camera_point: Matrix2x3<f64> =
        focal * by_normalised * Matrix2x3::new(1.0 / c.z, 0.0, -x / c.z, 0.0, 1.0 / c.z, -y / c.z);
    let mut by_pose = SMatrix::<f64, 2, POSE>::zeros();
    // d(exp([δω]×)·R·X)/dδω = −[R·X]×.
    by_pose
        .fixed_view_mut::<2, 3>(0, 0)
        .copy_from(&(by_camera_point * -rotated.cross_matrix()));
    by_pose
        .fixed_view_mut::<2, 3>(0, 3)
        .copy_from(&(by_camera_point * Matrix3::identity()));
    Some(Projection {
        pixel: Vector2::new(fx * d.x + p[2], fy * d.y + p[3]),
        by_intrinsics,
        by_pose,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        let p = [
            1100.0, 1096.0, 507.0, 322.0, -0.12, 0.05, 0.001, -0.0015, 0.02,
        ];
        let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(2.9, 0.4, -0.3));
        let t = Vector3::new(-0.1, 0.05, 0.5);
        let point = Point3::new(0.21, 0.09, 0.0);
        let at = |p: &[f64; INTRINSICS], r: &UnitQuaternion<f64>, t: &Vector3<f64>| {
            project(p, r, t, &point).expect("in front").pixel
        };
        let base = project(&p, &rotation, &t, &point).expect("in front");
        let compare = |analytic: Vector2<f64>, numeric: Vector2<f64>, what: &str| {
            let scale = analytic.norm().max(1.0);
            assert!(
                (analytic - numeric).norm() < 1e-6 * scale,
                "{what}: {analytic} vs {numeric}"
            );
        };
        for k in 0..INTRINSICS {
            let h = 1e-6 * p[k].abs().max(1.0);
            let (mut plus, mut minus) = (p, p);
            plus[k] += h;
            minus[k] -= h;
            let numeric = (at(&plus, &rotation, &t) - at(&minus, &rotation, &t)) / (2.0 * h);
            compare(
                base.by_intrinsics.column(k).into(),
                numeric,
                &format!("intrinsic {k}"),
            );
        }
        for k in 0..POSE {
            let h = 1e-7;
            let mut delta = Vector3::zeros();
            delta[k % 3] = h;
            let numeric = if k < 3 {
                let turn = |d: Vector3<f64>| UnitQuaternion::from_scaled_axis(d) * rotation;
                (at(&p, &turn(delta), &t) - at(&p, &turn(-delta), &t)) / (2.0 * h)
            } else {
                (at(&p, &rotation, &(t + delta)) - at(&p, &rotation, &(t - delta))) / (2.0 * h)
            };
            compare(base.by_pose.column(k).into(), numeric, &format!("pose {k}"));
        }
    }
}
