//! Trapezoidal motion profiles of the rig's joints, and the clock they are evaluated against
//! (real time, or advanced by hand so tests are deterministic and never sleep).

use std::time::{Duration, Instant};

/// Where a joint is and how fast it goes at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionState {
    pub position: f64,
    pub velocity: f64,
    pub moving: bool,
}

/// A stretch of constant acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Phase {
    duration: f64,
    acceleration: f64,
}

/// A planned motion: from a start state at `start_time` (clock seconds), through phases of
/// constant acceleration, to rest at `end`.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    start_time: f64,
    start: f64,
    start_velocity: f64,
    phases: Vec<Phase>,
    end: f64,
}

impl Profile {
    /// Standing still at `position`.
    pub fn at_rest(position: f64, time: f64) -> Self {
        Self {
            start_time: time,
            start: position,
            start_velocity: 0.0,
            phases: Vec::new(),
            end: position,
        }
    }

    /// From `state` at `time` to rest at `target`, cruising at most at `speed` and accelerating
    /// at `acceleration` (both > 0): brakes first if moving away or too fast to stop in time.
    pub fn to_target(
        state: MotionState,
        time: f64,
        target: f64,
        speed: f64,
        acceleration: f64,
    ) -> Self {
        let (p0, v0, a) = (state.position, state.velocity, acceleration);
        let distance = target - p0;
        let direction = if distance != 0.0 {
            distance.signum()
        } else {
            -v0.signum()
        };
        let toward = v0 * direction;
        let stopping = toward.max(0.0).powi(2) / (2.0 * a);
        let mut phases = Vec::new();
        let mut position = p0;
        let mut velocity = v0;
        if toward < 0.0 || stopping > distance.abs() * (1.0 + 1e-12) + 1e-15 {
            let t = v0.abs() / a;
            phases.push(Phase {
                duration: t,
                acceleration: -v0.signum() * a,
            });
            position += v0 * t / 2.0;
            velocity = 0.0;
        }
        let remaining = target - position;
        let direction = if remaining != 0.0 {
            remaining.signum()
        } else {
            1.0
        };
        for (duration, accel) in cruise_phases(remaining.abs(), velocity * direction, speed, a) {
            if duration > 0.0 {
                phases.push(Phase {
                    duration,
                    acceleration: accel * direction,
                });
            }
        }
        Self {
            start_time: time,
            start: p0,
            start_velocity: v0,
            phases,
            end: target,
        }
    }

    /// Decelerate from `state` at `time` to rest.
    pub fn stop(state: MotionState, time: f64, acceleration: f64) -> Self {
        let v0 = state.velocity;
        let t = v0.abs() / acceleration;
        let phases = if t > 0.0 {
            vec![Phase {
                duration: t,
                acceleration: -v0.signum() * acceleration,
            }]
        } else {
            Vec::new()
        };
        let end = state.position + v0 * t / 2.0;
        Self {
            start_time: time,
            start: state.position,
            start_velocity: v0,
            phases,
            end,
        }
    }

    /// The state at clock time `time`.
    pub fn state_at(&self, time: f64) -> MotionState {
        let mut t = (time - self.start_time).max(0.0);
        let (mut p, mut v) = (self.start, self.start_velocity);
        for phase in &self.phases {
            if t < phase.duration {
                let position = p + v * t + 0.5 * phase.acceleration * t * t;
                return MotionState {
                    position,
                    velocity: v + phase.acceleration * t,
                    moving: true,
                };
            }
            p += v * phase.duration + 0.5 * phase.acceleration * phase.duration * phase.duration;
            v += phase.acceleration * phase.duration;
            t -= phase.duration;
        }
        MotionState {
            position: self.end,
            velocity: 0.0,
            moving: false,
        }
    }

    /// Clock time at which the motion ends.
    pub fn end_time(&self) -> f64 {
        self.start_time + self.phases.iter().map(|p| p.duration).sum::<f64>()
    }

    /// Where the motion comes to rest.
    pub fn end(&self) -> f64 {
        self.end
    }

    /// Where the motion started.
    pub fn start(&self) -> f64 {
        self.start
    }
}

/// Phases (duration, acceleration toward the target) covering `distance` ≥ 0 from speed
/// `u` ≥ 0 toward the target, with stopping distance u²/2a ≤ `distance`.
fn cruise_phases(distance: f64, u: f64, vmax: f64, a: f64) -> [(f64, f64); 3] {
    if u <= vmax {
        let peak = vmax.min((a * distance + u * u / 2.0).sqrt());
        let accel_distance = (peak * peak - u * u) / (2.0 * a);
        let brake_distance = peak * peak / (2.0 * a);
        let cruise = (distance - accel_distance - brake_distance).max(0.0);
        let cruise_time = if peak > 0.0 { cruise / peak } else { 0.0 };
        [((peak - u) / a, a), (cruise_time, 0.0), (peak / a, -a)]
    } else {
        let slow_distance = (u * u - vmax * vmax) / (2.0 * a);
        let brake_distance = vmax * vmax / (2.0 * a);
        let cruise = (distance - slow_distance - brake_distance).max(0.0);
        [((u - vmax) / a, -a), (cruise / vmax, 0.0), (vmax / a, -a)]
    }
}

/// Seconds since the world was made: real time, or manual time advanced by `advance`.
#[derive(Debug, Clone)]
pub struct Clock {
    /// `None` once the clock is manual.
    started: Option<Instant>,
    offset: Duration,
}

impl Clock {
    /// A clock running in real time from now.
    pub fn real() -> Self {
        Self {
            started: Some(Instant::now()),
            offset: Duration::ZERO,
        }
    }

    /// Seconds since the clock was made.
    pub fn now(&self) -> f64 {
        (self.offset + self.started.map_or(Duration::ZERO, |s| s.elapsed())).as_secs_f64()
    }

    /// Freeze real time here; from now on only `advance` moves the clock.
    pub fn set_manual(&mut self) {
        if let Some(started) = self.started.take() {
            self.offset += started.elapsed();
        }
    }

    pub fn is_manual(&self) -> bool {
        self.started.is_none()
    }

    /// Move the clock forward (also on a real clock, where it skips ahead).
    pub fn advance(&mut self, by: Duration) {
        self.offset += by;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REST: MotionState = MotionState {
        position: 0.0,
        velocity: 0.0,
        moving: false,
    };

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn long_move_is_a_trapezoid() {
        // 10 units at 2 u/s with 1 u/s²: 2 s up (2 u), 3 s cruise (6 u), 2 s down (2 u).
        let p = Profile::to_target(REST, 1.0, 10.0, 2.0, 1.0);
        assert!(close(p.end_time(), 8.0, 1e-12));
        assert!(close(p.state_at(2.0).position, 0.5, 1e-12));
        assert!(close(p.state_at(3.0).velocity, 2.0, 1e-12));
        assert!(close(p.state_at(4.5).position, 5.0, 1e-12));
        assert!(p.state_at(7.99).moving);
        let done = p.state_at(8.0);
        assert_eq!((done.position, done.moving), (10.0, false));
    }

    #[test]
    fn short_move_is_a_triangle() {
        // 1 unit with 1 u/s² never reaches 5 u/s: peak 1 u/s after 1 s, done after 2 s.
        let p = Profile::to_target(REST, 0.0, -1.0, 5.0, 1.0);
        assert!(close(p.end_time(), 2.0, 1e-12));
        assert!(close(p.state_at(1.0).velocity, -1.0, 1e-12));
        assert!(close(p.state_at(1.0).position, -0.5, 1e-12));
    }

    #[test]
    fn stop_decelerates_to_rest() {
        let moving = MotionState {
            position: 3.0,
            velocity: 2.0,
            moving: true,
        };
        let p = Profile::stop(moving, 0.0, 4.0);
        assert!(close(p.end_time(), 0.5, 1e-12));
        assert!(close(p.end(), 3.5, 1e-12));
        assert!(close(p.state_at(0.25).velocity, 1.0, 1e-12));
    }

    #[test]
    fn reversing_brakes_first_then_returns() {
        // Moving +2 u/s at 0, target -2: brake 2 s to +2, then 4 units back (triangle, 4 s).
        let moving = MotionState {
            position: 0.0,
            velocity: 2.0,
            moving: true,
        };
        let p = Profile::to_target(moving, 0.0, -2.0, 10.0, 1.0);
        assert!(close(p.state_at(2.0).position, 2.0, 1e-12));
        assert!(close(p.end_time(), 6.0, 1e-12));
        assert!(close(p.state_at(4.0).position, 0.0, 1e-12));
    }

    #[test]
    fn retarget_while_moving_keeps_velocity_continuous() {
        let first = Profile::to_target(REST, 0.0, 10.0, 2.0, 1.0);
        let mid = first.state_at(3.0);
        let second = Profile::to_target(mid, 3.0, 12.0, 1.0, 1.0);
        assert!(close(second.state_at(3.0).velocity, mid.velocity, 1e-12));
        assert!(close(second.state_at(4.0).velocity, 1.0, 1e-12));
        assert_eq!(second.state_at(100.0).position, 12.0);
    }

    #[test]
    fn manual_clock_only_moves_when_advanced() {
        let mut clock = Clock::real();
        clock.set_manual();
        let t0 = clock.now();
        assert_eq!(clock.now(), t0);
        clock.advance(Duration::from_millis(1500));
        assert!(close(clock.now() - t0, 1.5, 1e-9));
    }
}
