//! Moving, homing and stopping an axis through its actor: check the target against the
//! limits before anything moves, start, then settle in a task of its own that polls until the
//! axis stands still, so a move goes on being watched when nobody waits for it.

use std::sync::Arc;
use std::time::Duration;

use lumitexel_drivers::DeviceError;
use lumitexel_protocol::{
    AxisCapabilities, AxisMotion, AxisStatus, Capabilities, ErrorCode, Event,
};
use tokio::task::JoinHandle;
use tokio::time::{Instant, MissedTickBehavior};

use crate::actor::{Claim, CommandError, DeviceHandle, is_failure};
use crate::latch::LATCHED_MESSAGE;

/// How often a move in progress is polled.
pub const POLL_INTERVAL: Duration = Duration::from_millis(20);
/// Added to the computed travel time before a move counts as stuck.
const MARGIN: Duration = Duration::from_secs(5);
/// Standard deviations of repeatability an axis may stand off its target and still count as arrived.
const REPEATABILITY_SIGMAS: f64 = 3.0;
/// Fraction of the travel an axis may stand off its target beyond its repeatability.
const TRAVEL_MARGIN: f64 = 1e-4;

/// Why a motion command was refused or did not finish.
#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    #[error("position {} outside the travel of `{device}`: {}", show(*position, limits.motion), travel(limits))]
    OutOfRange {
        device: String,
        position: f64,
        limits: AxisCapabilities,
    },
    #[error("device `{device}` is a {kind}, not an axis")]
    NotAnAxis {
        device: String,
        kind: lumitexel_protocol::DeviceKind,
    },
    #[error("axis `{device}` is busy with another move or a capture; stop it or wait for it")]
    Busy { device: String },
    #[error("axis `{device}`: {LATCHED_MESSAGE}")]
    Estopped { device: String },
    #[error("axis `{device}` was still moving after {waited_s:.1} s, at {}; it was told to stop", show(*position, *motion))]
    Stuck {
        device: String,
        waited_s: f64,
        position: f64,
        motion: AxisMotion,
    },
    #[error("axis `{device}` stopped at {} short of its target {}; it was stopped or blocked", show(*position, *motion), show(*target, *motion))]
    Interrupted {
        device: String,
        target: f64,
        position: f64,
        motion: AxisMotion,
    },
    #[error("axis `{device}` stopped at {} before it was homed; it was stopped or blocked", show(*position, *motion))]
    HomingInterrupted {
        device: String,
        position: f64,
        motion: AxisMotion,
    },
    #[error("internal error: {0}")]
    Internal(String),
    #[error(transparent)]
    Device(#[from] DeviceError),
}

impl MotionError {
    /// Stable code of the error, as in API error bodies and events.
    pub fn code(&self) -> ErrorCode {
        match self {
            MotionError::OutOfRange { .. } => ErrorCode::OutOfRange,
            MotionError::NotAnAxis { .. } => ErrorCode::WrongKind,
            MotionError::Busy { .. } => ErrorCode::Busy,
            MotionError::Estopped { .. } => ErrorCode::Estopped,
            MotionError::Stuck { .. } => ErrorCode::Timeout,
            MotionError::Interrupted { .. } | MotionError::HomingInterrupted { .. } => {
                ErrorCode::Interrupted
            }
            MotionError::Internal(_) => ErrorCode::Internal,
            MotionError::Device(e) => e.kind.error_code(),
        }
    }
}

impl From<CommandError> for MotionError {
    fn from(e: CommandError) -> Self {
        match e {
            CommandError::Estopped { device } => MotionError::Estopped { device },
            CommandError::Device(e) => MotionError::Device(e),
        }
    }
}

/// The limits of `device`, or `NotAnAxis`.
pub fn axis_limits(device: &DeviceHandle) -> Result<AxisCapabilities, MotionError> {
    match device.capabilities() {
        Capabilities::Axis(limits) => Ok(limits),
        _ => Err(MotionError::NotAnAxis {
            device: device.id().to_string(),
            kind: device.kind(),
        }),
    }
}

/// Reject `position` unless the axis accepts it (the drivers' own check), naming the field.
/// A device that is not open fails `disconnected` first: it has no travel to check against.
pub fn check_position(device: &DeviceHandle, position: f64) -> Result<(), MotionError> {
    if let Some(reason) = device.not_open() {
        return Err(MotionError::Device(DeviceError::new(
            lumitexel_drivers::DeviceErrorKind::Disconnected,
            device.id(),
            format!("not open: {reason}; the daemon retries it"),
        )));
    }
    let limits = axis_limits(device)?;
    lumitexel_drivers::axis::check_target(device.id(), &limits, position).map_err(|_| {
        MotionError::OutOfRange {
            device: device.id().to_string(),
            position,
            limits,
        }
    })
}

/// How far from its target an axis may stand and still count as arrived.
pub fn arrival_tolerance(limits: &AxisCapabilities) -> f64 {
    let travel = limits.max - limits.min;
    let travel = if travel.is_finite() {
        travel.abs()
    } else {
        1.0
    };
    REPEATABILITY_SIGMAS * limits.repeatability.max(0.0) + TRAVEL_MARGIN * travel
}

/// What settling waits for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Goal {
    /// Standing at this position, within the arrival tolerance.
    At(f64),
    /// Standing and homed.
    Homed,
    /// Standing anywhere.
    Still,
}

/// Move to `position`; with `wait`, answer once the axis stands still. Nothing moves when the
/// target is out of range, the e-stop is latched or another operation holds the axis; once
/// started, a task holding the axis settles it whether or not anyone waits.
pub async fn move_to(
    device: &Arc<DeviceHandle>,
    position: f64,
    wait: bool,
) -> Result<AxisStatus, MotionError> {
    check_position(device, position)?;
    let limits = axis_limits(device)?;
    let claim = claim(device)?;
    // The budget counts from the start of this move, not from the wait behind another.
    let turn = device.planner_turn().await;
    let start = device.axis()?.axis_status().await?;
    start_or_stop(device, device.axis()?.start_move(position).await).await?;
    let budget = match device.operator_wait() {
        Some(person) => person + MARGIN,
        None => travel_time(&limits, (position - start.position).abs()) * 2 + MARGIN,
    };
    let held = [Some(claim), turn].into_iter().flatten().collect();
    let settling = spawn_settle(device, held, budget, Goal::At(position));
    answer(device, settling, wait).await
}

/// A start that failed on the device (not a refusal) may still have reached it, as a command
/// whose reply was lost: the axis is told to stop before the failure is returned.
async fn start_or_stop(
    device: &DeviceHandle,
    started: Result<(), CommandError>,
) -> Result<(), MotionError> {
    if let Err(CommandError::Device(e)) = &started
        && is_failure(e.kind)
    {
        stop_after_failure(device).await;
    }
    Ok(started?)
}

/// Stop an axis whose move failed, so nothing goes on moving unwatched; a stop that fails too
/// is logged, the first failure is what the caller hears of.
async fn stop_after_failure(device: &DeviceHandle) {
    let stopped = match device.axis() {
        Ok(axis) => axis.stop_axis().await,
        Err(e) => Err(e),
    };
    if let Err(e) = stopped {
        tracing::warn!(device = %device.id(), "stop after a failed move: {e}");
    }
}

/// Home the axis; with `wait`, answer once it is homed and stands still.
pub async fn home(device: &Arc<DeviceHandle>, wait: bool) -> Result<AxisStatus, MotionError> {
    let limits = axis_limits(device)?;
    let claim = claim(device)?;
    let turn = device.planner_turn().await;
    start_or_stop(device, device.axis()?.start_home().await).await?;
    let budget = travel_time(&limits, limits.max - limits.min) * 2 + MARGIN;
    let held = [Some(claim), turn].into_iter().flatten().collect();
    let settling = spawn_settle(device, held, budget, Goal::Homed);
    answer(device, settling, wait).await
}

/// Stop the axis where it is, whoever moves it; with `wait`, answer once it stands still.
pub async fn stop(device: &Arc<DeviceHandle>, wait: bool) -> Result<AxisStatus, MotionError> {
    let limits = axis_limits(device)?;
    // A move's task holds the axis and lets it go once it sees the stop; any other holder (a
    // capture) is not waited for.
    let was_moving = device.is_settling();
    device.axis()?.stop_axis().await?;
    let braking = travel_time(&limits, 0.0) * 2 + MARGIN;
    // A move being stopped holds the axis, and its task watches it already.
    let claim = device.try_claim();
    let held = claim.is_none() && was_moving;
    let settling = spawn_settle(device, claim.into_iter().collect(), braking, Goal::Still);
    let status = answer(device, settling, wait).await?;
    if wait && held {
        // Give the stopped move's task the poll it needs to see the stop and let the axis go,
        // so that a command right after this answer does not find the axis busy.
        drop(
            device
                .claim_within(POLL_INTERVAL * 4 + device.timeout())
                .await,
        );
    }
    Ok(status)
}

fn claim(device: &DeviceHandle) -> Result<Claim, MotionError> {
    device.try_claim().ok_or_else(|| MotionError::Busy {
        device: device.id().to_string(),
    })
}

/// With `wait`, the settled status; without, the status right after the start.
async fn answer(
    device: &DeviceHandle,
    settling: JoinHandle<Result<AxisStatus, MotionError>>,
    wait: bool,
) -> Result<AxisStatus, MotionError> {
    if wait {
        settling
            .await
            .map_err(|e| MotionError::Internal(format!("settling task: {e}")))?
    } else {
        Ok(device.axis()?.axis_status().await?)
    }
}

/// Settle the axis in a task of its own, holding `held` (the axis, its controller's planner)
/// until it stands; a move that ends stuck or short of its goal is announced as a
/// `device_error` event.
fn spawn_settle(
    device: &Arc<DeviceHandle>,
    held: Vec<Claim>,
    budget: Duration,
    goal: Goal,
) -> JoinHandle<Result<AxisStatus, MotionError>> {
    let device = device.clone();
    let mark = (goal != Goal::Still).then(|| device.mark_settling());
    tokio::spawn(async move {
        let _held = (held, mark);
        let result = settle(&device, budget, goal).await;
        if let Err(e) = &result
            && !matches!(e, MotionError::Device(_))
        {
            let _ = device.events().send(Event::DeviceError {
                device: device.id().to_string(),
                code: e.code(),
                message: e.to_string(),
            });
        }
        result
    })
}

/// Poll until the axis stands still, then check it reached `goal`; past `budget`, stop it and fail.
async fn settle(
    device: &DeviceHandle,
    budget: Duration,
    goal: Goal,
) -> Result<AxisStatus, MotionError> {
    let limits = axis_limits(device)?;
    let started = Instant::now();
    let mut ticks = tokio::time::interval(POLL_INTERVAL);
    ticks.set_missed_tick_behavior(MissedTickBehavior::Delay);
    loop {
        ticks.tick().await;
        let status = match device.axis()?.axis_status().await {
            Ok(status) => status,
            Err(e) => {
                stop_after_failure(device).await;
                return Err(e.into());
            }
        };
        if !status.moving {
            return reached(device.id(), &limits, goal, status);
        }
        if started.elapsed() > budget {
            device.axis()?.stop_axis().await?;
            return Err(MotionError::Stuck {
                device: device.id().to_string(),
                waited_s: started.elapsed().as_secs_f64(),
                position: status.position,
                motion: limits.motion,
            });
        }
    }
}

/// The standing axis's status if it is where `goal` wanted it, else why not.
fn reached(
    device: &str,
    limits: &AxisCapabilities,
    goal: Goal,
    status: AxisStatus,
) -> Result<AxisStatus, MotionError> {
    match goal {
        Goal::At(target) if (status.position - target).abs() > arrival_tolerance(limits) => {
            Err(MotionError::Interrupted {
                device: device.to_string(),
                target,
                position: status.position,
                motion: limits.motion,
            })
        }
        Goal::Homed if !status.homed => Err(MotionError::HomingInterrupted {
            device: device.to_string(),
            position: status.position,
            motion: limits.motion,
        }),
        _ => Ok(status),
    }
}

/// Time a trapezoidal move over `distance` takes at the axis's speed (its `speed` where it
/// moves slower than `max_speed`), including the time to brake.
fn travel_time(limits: &AxisCapabilities, distance: f64) -> Duration {
    let speed = limits
        .speed
        .filter(|s| s.is_finite() && *s > 0.0)
        .map_or(limits.max_speed, |s| s.min(limits.max_speed));
    let (v, a) = (speed, limits.acceleration);
    if !(v.is_finite() && v > 0.0 && a.is_finite() && a > 0.0) {
        return Duration::from_secs(120);
    }
    let ramp = v * v / a;
    let cruise = if distance >= ramp {
        distance / v + v / a
    } else {
        2.0 * (distance / a).sqrt()
    };
    Duration::from_secs_f64((cruise + v / a).min(3600.0))
}

fn show(value: f64, motion: AxisMotion) -> String {
    match motion {
        AxisMotion::Rotary => format!("{value} rad ({:.2}°)", value.to_degrees()),
        AxisMotion::Linear => format!("{value} m"),
    }
}

fn travel(limits: &AxisCapabilities) -> String {
    match limits.motion {
        AxisMotion::Rotary => format!(
            "[{}, {}] rad ({:.1}°..{:.1}°)",
            limits.min,
            limits.max,
            limits.min.to_degrees(),
            limits.max.to_degrees()
        ),
        AxisMotion::Linear => format!("[{}, {}] m", limits.min, limits.max),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fake;

    #[tokio::test]
    async fn move_waits_until_the_axis_arrives() {
        let (state, world, _dir) = fake::state(None);
        let arm = state.rig.device("arm").unwrap();
        let status = move_to(arm, 0.9, true).await.unwrap();
        assert_eq!(status.position, 0.9);
        assert!(!status.moving);
        assert_eq!(world.knobs().moves_started["arm"], 1);
    }

    #[tokio::test]
    async fn out_of_range_moves_nothing_and_names_the_limits() {
        let (state, world, _dir) = fake::state(None);
        let arm = state.rig.device("arm").unwrap();
        let err = move_to(arm, 1.5, true).await.unwrap_err();
        assert_eq!(
            err.to_string(),
            "position 1.5 rad (85.94°) outside the travel of `arm`: [0, 1] rad (0.0°..57.3°)"
        );
        assert!(matches!(
            move_to(arm, f64::NAN, false).await,
            Err(MotionError::OutOfRange { .. })
        ));
        assert!(world.knobs().moves_started.is_empty());
    }

    #[tokio::test]
    async fn a_claimed_axis_refuses_a_second_mover_but_not_stop() {
        let (state, _world, _dir) = fake::state(None);
        let arm = state.rig.device("arm").unwrap();
        let claim = arm.try_claim().unwrap();
        assert!(matches!(
            move_to(arm, 0.5, false).await,
            Err(MotionError::Busy { .. })
        ));
        assert!(matches!(
            home(arm, false).await,
            Err(MotionError::Busy { .. })
        ));
        // The holder here stands still (a capture): stop answers without waiting for it.
        let stopping = std::time::Instant::now();
        assert!(!stop(arm, true).await.unwrap().moving);
        assert!(
            stopping.elapsed() < arm.timeout() / 2,
            "stop waited {:?} for a claim no move holds",
            stopping.elapsed()
        );
        drop(claim);
        assert!(home(arm, true).await.unwrap().homed);
    }

    #[tokio::test]
    async fn an_axis_halted_short_of_its_target_is_interrupted() {
        let (state, world, _dir) = fake::state(None);
        let mut events = state.events.subscribe();
        let arm = state.rig.device("arm").unwrap();
        world.knobs().halt_after.insert("arm".into(), 2);
        let err = move_to(arm, 1.0, true).await.unwrap_err();
        assert!(
            matches!(
                err,
                MotionError::Interrupted {
                    target: 1.0,
                    position: 0.5,
                    ..
                }
            ),
            "{err:?}"
        );
        assert_eq!(
            err.to_string(),
            "axis `arm` stopped at 0.5 rad (28.65°) short of its target 1 rad (57.30°); it was stopped or blocked"
        );
        let announced = std::iter::from_fn(|| events.try_recv().ok()).any(|e| {
            matches!(e, Event::DeviceError { ref device, ref code, .. } if device == "arm" && *code == ErrorCode::Interrupted)
        });
        assert!(announced, "the interruption goes out as an event");
        assert!(arm.try_claim().is_some(), "the axis is free again");
    }

    #[tokio::test]
    async fn an_arrival_within_the_repeatability_counts() {
        let limits = AxisCapabilities {
            motion: AxisMotion::Linear,
            min: 0.0,
            max: 1.0,
            max_speed: 1.0,
            acceleration: 1.0,
            homing: false,
            repeatability: 1e-3,
            speed: None,
            controller: None,
        };
        let at = |position| AxisStatus {
            position,
            target: None,
            moving: false,
            homed: false,
            fault: None,
        };
        let tolerance = arrival_tolerance(&limits);
        assert!((tolerance - (3e-3 + 1e-4)).abs() < 1e-12);
        assert!(reached("x", &limits, Goal::At(0.5), at(0.5 + 0.9 * tolerance)).is_ok());
        assert!(reached("x", &limits, Goal::At(0.5), at(0.5 - 1.1 * tolerance)).is_err());
        assert!(reached("x", &limits, Goal::Still, at(0.9)).is_ok());
    }

    #[tokio::test]
    async fn a_move_nobody_waits_for_is_settled_by_its_own_task() {
        let (state, _world, _dir) = fake::state(None);
        let mut events = state.events.subscribe();
        let arm = state.rig.device("arm").unwrap();
        let started = move_to(arm, 1.0, false).await.unwrap();
        assert!(started.moving);
        assert!(
            arm.try_claim().is_none(),
            "the settling task holds the axis"
        );
        // Nobody polls from here on but the task: it must bring the state back to idle.
        let idle = tokio::time::timeout(Duration::from_secs(30), async {
            let mut moved = false;
            loop {
                if let Ok(Event::DeviceState {
                    ref device,
                    state,
                    status: Some(lumitexel_protocol::DeviceStatus::Axis(ref s)),
                    ..
                }) = events.recv().await
                    && device == "arm"
                {
                    match state {
                        lumitexel_protocol::DeviceState::Moving => moved = true,
                        lumitexel_protocol::DeviceState::Idle if moved => return s.position,
                        _ => {}
                    }
                }
            }
        })
        .await
        .expect("the move was watched to its end");
        assert_eq!(idle, 1.0);
        assert_eq!(arm.state(), lumitexel_protocol::DeviceState::Idle);
        let free = arm.claim_within(Duration::from_secs(5)).await;
        assert!(free.is_some(), "the task let the axis go");
    }

    #[test]
    fn travel_time_is_trapezoidal() {
        let limits = AxisCapabilities {
            motion: AxisMotion::Rotary,
            min: 0.0,
            max: 10.0,
            max_speed: 2.0,
            acceleration: 1.0,
            homing: false,
            repeatability: 0.0,
            speed: None,
            controller: None,
        };
        // 8 units: 2 s ramp up (2 units), 2 s cruise (4 units), 2 s ramp down, plus 2 s braking reserve.
        assert!((travel_time(&limits, 8.0).as_secs_f64() - 8.0).abs() < 1e-9);
        // 1 unit never reaches full speed: 2·sqrt(1/1) = 2 s, plus 2 s.
        assert!((travel_time(&limits, 1.0).as_secs_f64() - 4.0).abs() < 1e-9);
        // A driver moving at half speed: 8 units take 1 s up, 7 s cruise, 1 s down, 1 s reserve.
        let slower = AxisCapabilities {
            speed: Some(1.0),
            ..limits.clone()
        };
        assert!((travel_time(&slower, 8.0).as_secs_f64() - 10.0).abs() < 1e-9);
        // A stated speed above the maximum does not shorten the budget.
        let faster = AxisCapabilities {
            speed: Some(5.0),
            ..limits
        };
        assert!((travel_time(&faster, 8.0).as_secs_f64() - 8.0).abs() < 1e-9);
    }
}
