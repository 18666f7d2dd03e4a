//! Conformance checks of configured devices, real or simulated: capabilities, motion and read
//! back, limits, stop, switching, exposure read back against the frame's metadata, and the
//! error paths a driver lets us inject. They go through the same actors and motion code as the
//! API, so `lumitexel conform` (and later the daemon) checks what a session would use.

mod axis;
mod camera;
mod faults;
mod lamp;
mod light;
mod reconnect;

use std::sync::Arc;

use lumitexel_protocol::DeviceKind;

use crate::actor::DeviceHandle;
use crate::rig::{Rig, RigError};

/// How one check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Pass,
    Fail,
    /// Not run, with the reason in the detail; counts neither way.
    Skip,
}

impl Outcome {
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Pass => "pass",
            Outcome::Fail => "FAIL",
            Outcome::Skip => "skip",
        }
    }
}

/// One row of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckResult {
    pub device: String,
    pub check: &'static str,
    pub outcome: Outcome,
    pub detail: String,
}

/// Every check of a conformance run, in the order they ran.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    pub checks: Vec<CheckResult>,
}

impl Report {
    pub fn count(&self, outcome: Outcome) -> usize {
        self.checks.iter().filter(|c| c.outcome == outcome).count()
    }

    pub fn failures(&self) -> impl Iterator<Item = &CheckResult> {
        self.checks.iter().filter(|c| c.outcome == Outcome::Fail)
    }
}

/// Collects the checks of one device.
pub(crate) struct Checks<'a> {
    device: &'a str,
    results: Vec<CheckResult>,
}

impl<'a> Checks<'a> {
    fn new(device: &'a str) -> Self {
        Self {
            device,
            results: Vec::new(),
        }
    }

    /// Record `check` as passed (`Ok(detail)`) or failed (`Err(detail)`).
    pub(crate) fn record(&mut self, check: &'static str, result: Result<String, String>) {
        let (outcome, detail) = match result {
            Ok(detail) => (Outcome::Pass, detail),
            Err(detail) => (Outcome::Fail, detail),
        };
        self.push(check, outcome, detail);
    }

    pub(crate) fn skip(&mut self, check: &'static str, reason: impl Into<String>) {
        self.push(check, Outcome::Skip, reason.into());
    }

    fn push(&mut self, check: &'static str, outcome: Outcome, detail: String) {
        let level = if outcome == Outcome::Fail {
            tracing::Level::WARN
        } else {
            tracing::Level::DEBUG
        };
        if level == tracing::Level::WARN {
            tracing::warn!(
                device = self.device,
                check,
                "conformance check failed: {detail}"
            );
        } else {
            tracing::debug!(
                device = self.device,
                check,
                outcome = outcome.as_str(),
                "{detail}"
            );
        }
        self.results.push(CheckResult {
            device: self.device.to_owned(),
            check,
            outcome,
            detail,
        });
    }
}

/// Run every check on `only` (a device id) or on every device of the rig, one device at a
/// time; devices that could not be opened (`Rig::open_available`) fail their `open` check.
pub async fn run(rig: &Rig, unopened: &[RigError], only: Option<&str>) -> Result<Report, RigError> {
    let mut report = Report::default();
    for failure in unopened {
        let Some(device) = failure.device() else {
            continue;
        };
        if only.is_none_or(|id| id == device) {
            let mut checks = Checks::new(device);
            checks.record("open", Err(chain(failure)));
            report.checks.extend(checks.results);
        }
    }
    if only.is_some() && !report.checks.is_empty() {
        return Ok(report);
    }
    let devices: Vec<Arc<DeviceHandle>> = match only {
        Some(id) => vec![rig.device(id)?.clone()],
        None => rig.devices().to_vec(),
    };
    // The camera's light check switches the rig's lamps (those a driver switches).
    let lamps: Vec<Arc<DeviceHandle>> = rig
        .devices()
        .iter()
        .filter(|d| d.kind() == DeviceKind::Lamp && d.operator_wait().is_none())
        .cloned()
        .collect();
    for device in devices {
        report.checks.extend(check_device(&device, &lamps).await);
    }
    Ok(report)
}

/// The checks of one device; a camera's light frame is taken with `lamps` on.
pub async fn check_device(
    device: &Arc<DeviceHandle>,
    lamps: &[Arc<DeviceHandle>],
) -> Vec<CheckResult> {
    let mut checks = Checks::new(device.id());
    if device.operator_wait().is_some() {
        checks.record("capabilities", Ok(capabilities_summary(device)));
        checks.skip(
            "operator",
            "needs an operator: every command is a prompt a person answers (GET /api/v1/prompts); check it by hand",
        );
        return checks.results;
    }
    match device.kind() {
        DeviceKind::Axis => axis::check(device, &mut checks).await,
        DeviceKind::Lamp => lamp::check(device, &mut checks).await,
        DeviceKind::Camera => camera::check(device, lamps, &mut checks).await,
    }
    faults::check(device, &mut checks).await;
    reconnect::check(device, &mut checks).await;
    checks.results
}

/// An error and its direct cause on one line (a device error's message already carries its
/// driver's cause).
/// The axis's status, or what kept it, in words.
pub(crate) async fn status_in_words(
    device: &DeviceHandle,
) -> Result<lumitexel_protocol::AxisStatus, String> {
    match device.axis() {
        Ok(axis) => axis.axis_status().await.map_err(|e| e.to_string()),
        Err(e) => Err(e.to_string()),
    }
}

fn chain(error: &dyn std::error::Error) -> String {
    match error.source() {
        Some(cause) => format!("{error}: {cause}"),
        None => error.to_string(),
    }
}

fn capabilities_summary(device: &DeviceHandle) -> String {
    format!(
        "{} `{}`: {}",
        device.kind(),
        device.driver(),
        device.model()
    )
}

#[cfg(test)]
mod tests {
    use crate::fake;

    #[tokio::test]
    async fn with_the_estop_latched_conform_moves_nothing_lights_nothing_and_takes_no_frame() {
        let (state, world, _dir) = fake::state(None);
        state.rig.emergency_stop("test").await;
        let report = super::run(&state.rig, &[], None).await.unwrap();
        let knobs = world.knobs();
        assert!(knobs.moves_started.is_empty(), "{:?}", knobs.moves_started);
        assert_eq!(knobs.frames_taken, 0);
        drop(knobs);
        let lamp = state.rig.device("lamp").unwrap().last_status();
        assert!(
            !matches!(lamp, Some(lumitexel_protocol::DeviceStatus::Lamp(ref s)) if s.on),
            "{lamp:?}"
        );
        for check in ["move up", "capture", "on"] {
            let failed = report
                .failures()
                .find(|c| c.check == check)
                .unwrap_or_else(|| panic!("`{check}` did not fail: {:#?}", report.checks));
            assert!(
                failed.detail.contains("emergency stop is latched"),
                "{failed:?}"
            );
        }
    }
}
