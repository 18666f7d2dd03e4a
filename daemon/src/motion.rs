//! Moving, homing and stopping an axis through its actor: check the target against the
//! limits before anything moves, start, then poll until the axis stands still.

use std::time::Duration;

use lumitexel_drivers::DeviceError;
use lumitexel_protocol::{AxisCapabilities, AxisMotion, AxisStatus, Capabilities};
use tokio::time::{Instant, MissedTickBehavior};

use crate::actor::DeviceHandle;

/// How often a move in progress is polled.
pub const POLL_INTERVAL: Duration = Duration::from_millis(20);
/// Added to the computed travel time before a move counts as stuck.
const MARGIN: Duration = Duration::from_secs(5);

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
    NotAnAxis { device: String, kind: &'static str },
    #[error("axis `{device}` is busy with another move or a capture; stop it or wait for it")]
    Busy { device: String },
    #[error("axis `{device}` was still moving after {waited_s:.1} s, at {}; it was told to stop", show(*position, *motion))]
    Stuck {
        device: String,
        waited_s: f64,
        position: f64,
        motion: AxisMotion,
    },
    #[error(transparent)]
    Device(#[from] DeviceError),
}

/// The limits of `device`, or `NotAnAxis`.
pub fn axis_limits(device: &DeviceHandle) -> Result<&AxisCapabilities, MotionError> {
    match device.capabilities() {
        Capabilities::Axis(limits) => Ok(limits),
        other => Err(MotionError::NotAnAxis {
            device: device.id().to_string(),
            kind: kind_name(other),
        }),
    }
}

/// Reject `position` unless it is a finite value within the axis travel.
pub fn check_position(device: &DeviceHandle, position: f64) -> Result<(), MotionError> {
    let limits = axis_limits(device)?;
    if position.is_finite() && position >= limits.min && position <= limits.max {
        Ok(())
    } else {
        Err(MotionError::OutOfRange {
            device: device.id().to_string(),
            position,
            limits: limits.clone(),
        })
    }
}

/// Move to `position`; with `wait`, answer once the axis stands still. Nothing moves when the
/// target is out of range or another operation holds the axis.
pub async fn move_to(
    device: &DeviceHandle,
    position: f64,
    wait: bool,
) -> Result<AxisStatus, MotionError> {
    check_position(device, position)?;
    let limits = axis_limits(device)?.clone();
    let _claim = device.try_claim().ok_or_else(|| MotionError::Busy {
        device: device.id().to_string(),
    })?;
    let start = device.axis_status().await?;
    device
        .with_axis("start_move", move |axis| axis.start_move(position))
        .await?;
    let budget = travel_time(&limits, (position - start.position).abs()) * 2 + MARGIN;
    if wait {
        settle(device, budget, |_| true).await
    } else {
        Ok(device.axis_status().await?)
    }
}

/// Home the axis; with `wait`, answer once it is homed and stands still.
pub async fn home(device: &DeviceHandle, wait: bool) -> Result<AxisStatus, MotionError> {
    let limits = axis_limits(device)?.clone();
    let _claim = device.try_claim().ok_or_else(|| MotionError::Busy {
        device: device.id().to_string(),
    })?;
    device.with_axis("home", |axis| axis.home()).await?;
    let budget = travel_time(&limits, limits.max - limits.min) * 2 + MARGIN;
    if wait {
        settle(device, budget, |s| s.homed).await
    } else {
        Ok(device.axis_status().await?)
    }
}

/// Stop the axis where it is, whoever moves it; with `wait`, answer once it stands still.
pub async fn stop(device: &DeviceHandle, wait: bool) -> Result<AxisStatus, MotionError> {
    let limits = axis_limits(device)?.clone();
    device.with_axis("stop", |axis| axis.stop()).await?;
    let braking = travel_time(&limits, 0.0) * 2 + MARGIN;
    if wait {
        settle(device, braking, |_| true).await
    } else {
        Ok(device.axis_status().await?)
    }
}

/// Poll until the axis stands still and `done` holds; past `budget`, stop it and fail.
async fn settle(
    device: &DeviceHandle,
    budget: Duration,
    done: impl Fn(&AxisStatus) -> bool,
) -> Result<AxisStatus, MotionError> {
    let started = Instant::now();
    let mut ticks = tokio::time::interval(POLL_INTERVAL);
    ticks.set_missed_tick_behavior(MissedTickBehavior::Delay);
    loop {
        ticks.tick().await;
        let status = device.axis_status().await?;
        if !status.moving && done(&status) {
            return Ok(status);
        }
        if started.elapsed() > budget {
            let motion = axis_limits(device)?.motion;
            device.with_axis("stop", |axis| axis.stop()).await?;
            return Err(MotionError::Stuck {
                device: device.id().to_string(),
                waited_s: started.elapsed().as_secs_f64(),
                position: status.position,
                motion,
            });
        }
    }
}

/// Time a trapezoidal move over `distance` takes, including the time to brake from full speed.
fn travel_time(limits: &AxisCapabilities, distance: f64) -> Duration {
    let (v, a) = (limits.max_speed, limits.acceleration);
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

fn kind_name(capabilities: &Capabilities) -> &'static str {
    match capabilities {
        Capabilities::Camera(_) => "camera",
        Capabilities::Axis(_) => "axis",
        Capabilities::Lamp(_) => "lamp",
    }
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
        assert!(!stop(arm, true).await.unwrap().moving);
        drop(claim);
        assert!(home(arm, true).await.unwrap().homed);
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
        };
        // 8 units: 2 s ramp up (2 units), 2 s cruise (4 units), 2 s ramp down, plus 2 s braking reserve.
        assert!((travel_time(&limits, 8.0).as_secs_f64() - 8.0).abs() < 1e-9);
        // 1 unit never reaches full speed: 2·sqrt(1/1) = 2 s, plus 2 s.
        assert!((travel_time(&limits, 1.0).as_secs_f64() - 4.0).abs() < 1e-9);
    }
}
