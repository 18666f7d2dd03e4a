//! Axis checks: capabilities, status, homing where supported, moves read back within the
//! arrival tolerance, targets beyond the travel refused by the driver without motion, stop,
//! and recovery from a homing cycle cut short (an alarm on GRBL).

use std::sync::Arc;
use std::time::{Duration, Instant};

use lumitexel_drivers::DeviceErrorKind;
use lumitexel_protocol::{AxisCapabilities, AxisMotion, AxisStatus};

use super::{Checks, status_in_words};
use crate::actor::{CommandError, DeviceHandle};
use crate::latch::LATCHED_MESSAGE;
use crate::motion::{self, arrival_tolerance, axis_limits};

/// How long a homing cycle runs before the interrupted-homing check stops it.
const HOMING_HEAD_START: Duration = Duration::from_millis(300);
/// Fraction of the travel the read-back moves go either side of its middle.
const MOVE_SPAN: f64 = 0.1;

pub(super) async fn check(device: &Arc<DeviceHandle>, checks: &mut Checks<'_>) {
    let limits = match axis_limits(device) {
        Ok(limits) => limits.clone(),
        Err(e) => return checks.record("capabilities", Err(e.to_string())),
    };
    checks.record("capabilities", capabilities(&limits));
    let tolerance = arrival_tolerance(&limits);
    let started = Instant::now();
    let status = match device.axis() {
        Ok(axis) => axis.axis_status().await,
        Err(e) => Err(e),
    };
    checks.record(
        "status",
        match &status {
            Ok(s) if !s.position.is_finite() => {
                Err(format!("position {} is not a number", s.position))
            }
            Ok(s) => Ok(format!(
                "at {} ({}), answered in {} ms",
                show(s.position, &limits),
                if s.homed { "homed" } else { "not homed" },
                started.elapsed().as_millis()
            )),
            Err(e) => Err(e.to_string()),
        },
    );
    if status.is_err() {
        return;
    }
    if limits.homing {
        checks.record("home", home(device, &limits).await);
    } else {
        checks.skip("home", "the axis has no homing");
    }
    let middle = 0.5 * (limits.min + limits.max);
    let span = MOVE_SPAN * (limits.max - limits.min);
    for (check, target) in [("move up", middle + span), ("move down", middle - span)] {
        checks.record(check, move_to(device, &limits, target, tolerance).await);
    }
    checks.record("limits", refuse_beyond(device, &limits, tolerance).await);
    checks.record("stop", stop(device, &limits).await);
    if limits.homing {
        checks.record(
            "homing interrupted",
            interrupted_homing(device, &limits).await,
        );
    } else {
        checks.skip("homing interrupted", "the axis has no homing");
    }
}

fn capabilities(l: &AxisCapabilities) -> Result<String, String> {
    let numbers = [l.min, l.max, l.max_speed, l.acceleration, l.repeatability];
    if numbers.iter().any(|x| !x.is_finite()) {
        return Err(format!("non-finite limits: {l:?}"));
    }
    if l.min >= l.max {
        return Err(format!("travel min {} is not below max {}", l.min, l.max));
    }
    if l.max_speed <= 0.0 || l.acceleration <= 0.0 {
        return Err(format!(
            "speed {} and acceleration {} must be positive",
            l.max_speed, l.acceleration
        ));
    }
    if l.repeatability < 0.0 {
        return Err(format!("repeatability {} is negative", l.repeatability));
    }
    Ok(format!(
        "{:?} {} to {}, {}/s{}",
        l.motion,
        show(l.min, l),
        show(l.max, l),
        show(l.max_speed, l),
        if l.homing { ", homing" } else { "" }
    ))
}

async fn home(device: &Arc<DeviceHandle>, limits: &AxisCapabilities) -> Result<String, String> {
    let status = motion::home(device, true)
        .await
        .map_err(|e| e.to_string())?;
    if status.homed && !status.moving {
        Ok(format!("homed at {}", show(status.position, limits)))
    } else {
        Err(format!("homing ended without `homed`: {status:?}"))
    }
}

async fn move_to(
    device: &Arc<DeviceHandle>,
    limits: &AxisCapabilities,
    target: f64,
    tolerance: f64,
) -> Result<String, String> {
    motion::move_to(device, target, true)
        .await
        .map_err(|e| e.to_string())?;
    // Read back on its own, as a caller would after the move.
    let status = status_in_words(device).await?;
    let error = (status.position - target).abs();
    let detail = format!(
        "to {}, read back {} (off by {}, tolerance {})",
        show(target, limits),
        show(status.position, limits),
        show(error, limits),
        show(tolerance, limits)
    );
    if status.moving || error > tolerance {
        Err(detail)
    } else {
        Ok(detail)
    }
}

/// The driver itself must refuse targets beyond either end, and nothing may move.
async fn refuse_beyond(
    device: &Arc<DeviceHandle>,
    limits: &AxisCapabilities,
    tolerance: f64,
) -> Result<String, String> {
    let before = status_in_words(device).await?;
    let beyond = 0.1 * (limits.max - limits.min);
    for target in [limits.max + beyond, limits.min - beyond] {
        match device
            .axis()
            .map_err(|e| e.to_string())?
            .start_move(target)
            .await
        {
            Err(CommandError::Device(e)) if e.kind == DeviceErrorKind::OutOfRange => {}
            Err(CommandError::Estopped { .. }) => {
                return Err(format!("{}: {LATCHED_MESSAGE}", show(target, limits)));
            }
            Err(CommandError::Device(e)) => {
                return Err(format!(
                    "{}: expected out_of_range, got {}: {e}",
                    show(target, limits),
                    e.kind.code()
                ));
            }
            Ok(()) => {
                let _ = motion::stop(device, true).await;
                return Err(format!(
                    "the driver accepted target {} beyond its travel",
                    show(target, limits)
                ));
            }
        }
    }
    let after = status_in_words(device).await?;
    if after.moving || (after.position - before.position).abs() > tolerance {
        return Err(format!(
            "refused, but the axis moved from {} to {}",
            show(before.position, limits),
            show(after.position, limits)
        ));
    }
    Ok(format!(
        "{} and {} refused (out_of_range), still at {}",
        show(limits.max + beyond, limits),
        show(limits.min - beyond, limits),
        show(after.position, limits)
    ))
}

/// Start a long move and stop it once it is under way: the axis must stand, short of the target.
async fn stop(device: &Arc<DeviceHandle>, limits: &AxisCapabilities) -> Result<String, String> {
    let start = status_in_words(device).await?;
    let margin = 0.05 * (limits.max - limits.min);
    let far = if start.position - limits.min > limits.max - start.position {
        limits.min + margin
    } else {
        limits.max - margin
    };
    motion::move_to(device, far, false)
        .await
        .map_err(|e| e.to_string())?;
    under_way(device, start.position, arrival_tolerance(limits)).await?;
    let stopped: AxisStatus = motion::stop(device, true)
        .await
        .map_err(|e| e.to_string())?;
    let again = status_in_words(device).await?;
    if stopped.moving || again.moving || again.position != stopped.position {
        return Err(format!(
            "still moving after stop: {} then {}",
            show(stopped.position, limits),
            show(again.position, limits)
        ));
    }
    let tolerance = arrival_tolerance(limits);
    if (again.position - far).abs() <= tolerance {
        return Err(format!(
            "the move to {} ended before the stop reached it",
            show(far, limits)
        ));
    }
    Ok(format!(
        "stopped at {} on the way from {} to {}",
        show(again.position, limits),
        show(start.position, limits),
        show(far, limits)
    ))
}

/// Stop a homing cycle under way (GRBL raises ALARM:6 for it), then home again: the axis must
/// come back homed, with no fault left.
async fn interrupted_homing(
    device: &Arc<DeviceHandle>,
    limits: &AxisCapabilities,
) -> Result<String, String> {
    // From the middle of the travel, so the cycle has a way to go whichever end home is at.
    let middle = 0.5 * (limits.min + limits.max);
    motion::move_to(device, middle, true)
        .await
        .map_err(|e| e.to_string())?;
    motion::home(device, false)
        .await
        .map_err(|e| e.to_string())?;
    // No position may come while homing (GRBL sends no report): give the cycle a moment.
    tokio::time::sleep(HOMING_HEAD_START).await;
    let stopped = motion::stop(device, true)
        .await
        .map_err(|e| e.to_string())?;
    let left = match &stopped.fault {
        Some(fault) => format!("left `{fault}`"),
        None if stopped.homed => "left homed (or homing ended before the stop)".to_owned(),
        None => "left unhomed".to_owned(),
    };
    let homed = motion::home(device, true)
        .await
        .map_err(|e| format!("{left}; homing again failed: {e}"))?;
    match (&homed.fault, homed.homed) {
        (None, true) => Ok(format!(
            "stopped at {}, {left}; homed again",
            show(stopped.position, limits)
        )),
        (fault, _) => Err(format!(
            "{left}; homing again ended with {fault:?}: {homed:?}"
        )),
    }
}

/// Poll until the axis has left `from` (or stands again), within the travel time's bound.
async fn under_way(device: &DeviceHandle, from: f64, tolerance: f64) -> Result<(), String> {
    let deadline = Instant::now() + device.timeout() + Duration::from_secs(5);
    let mut ticks = tokio::time::interval(motion::POLL_INTERVAL);
    loop {
        ticks.tick().await;
        let status = status_in_words(device).await?;
        if !status.moving || (status.position - from).abs() > tolerance {
            return Ok(());
        }
        if Instant::now() > deadline {
            return Err("the axis reports moving but has not left its position".into());
        }
    }
}

/// A position (or length, speed) of this axis as a person reads it.
fn show(value: f64, limits: &AxisCapabilities) -> String {
    match limits.motion {
        AxisMotion::Rotary => format!("{:.3}°", value.to_degrees()),
        AxisMotion::Linear => format!("{:.3} mm", value * 1e3),
    }
}
