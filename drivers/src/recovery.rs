//! Wedge recovery for any camera: a command that answers busy (or garbles a transfer) is
//! retried after a growing wait and a `Camera::reset`, a bounded number of times within a time
//! budget, so a camera that wedges after hundreds of captures ("PTP Device Busy") comes back
//! without restarting the daemon. Driver-independent: the daemon wraps every camera in it.

use std::time::{Duration, Instant};

use lumitexel_protocol::{CameraCapabilities, Capabilities, FrameSettings};

use crate::{
    Camera, Device, DeviceError, DeviceErrorKind, DeviceInfo, ExposureSettings, FaultInjection,
    Frame,
};

/// How hard to try before reporting a wedged camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryPolicy {
    /// Resets at most per command; 0 turns recovery off.
    pub resets: u32,
    /// Wait before the first reset; each further one waits twice as long.
    pub backoff: Duration,
    /// Longest one command may spend waiting and resetting; keep it below the actor's timeout.
    pub budget: Duration,
}

impl RecoveryPolicy {
    pub const DEFAULT_RESETS: u32 = 3;
    pub const DEFAULT_BACKOFF: Duration = Duration::from_millis(500);

    /// The default resets and backoff within `budget`.
    pub fn within(budget: Duration) -> Self {
        Self {
            resets: Self::DEFAULT_RESETS,
            backoff: Self::DEFAULT_BACKOFF,
            budget,
        }
    }

    /// Whether an error of this kind is worth a reset: busy answers and failed transfers.
    /// Timeouts, disconnects and refusals are not (the actor and the capture handle them).
    pub fn is_wedge(kind: DeviceErrorKind) -> bool {
        matches!(kind, DeviceErrorKind::Busy | DeviceErrorKind::Protocol)
    }

    /// The wait before each reset: backoff, 2·backoff, 4·backoff…, at most `resets` of them,
    /// ending before their sum would pass the budget.
    pub fn waits(&self) -> Vec<Duration> {
        let mut waits = Vec::new();
        let mut total = Duration::ZERO;
        let mut wait = self.backoff;
        for _ in 0..self.resets {
            total = total.saturating_add(wait);
            if total > self.budget {
                break;
            }
            waits.push(wait);
            wait = wait.saturating_mul(2);
        }
        waits
    }
}

/// A camera whose wedges are retried and reset per its `RecoveryPolicy`.
pub struct Recovering {
    inner: Box<dyn Camera>,
    policy: RecoveryPolicy,
}

impl Recovering {
    pub fn new(inner: Box<dyn Camera>, policy: RecoveryPolicy) -> Self {
        Self { inner, policy }
    }

    pub fn policy(&self) -> RecoveryPolicy {
        self.policy
    }

    /// Run `op`, resetting and retrying while it fails with a wedge and the policy allows.
    fn run<T>(
        &mut self,
        command: &str,
        mut op: impl FnMut(&mut dyn Camera) -> Result<T, DeviceError>,
    ) -> Result<T, DeviceError> {
        let start = Instant::now();
        let mut waits = self.policy.waits().into_iter();
        let mut resets = 0u32;
        loop {
            let error = match op(self.inner.as_mut()) {
                Ok(value) => {
                    if resets > 0 {
                        tracing::info!(device = %self.inner.info().id, command, resets, "camera recovered");
                    }
                    return Ok(value);
                }
                Err(e) if !RecoveryPolicy::is_wedge(e.kind) => return Err(e),
                Err(e) => e,
            };
            // Resets take time of their own: the budget counts what really passed.
            let Some(wait) = waits
                .next()
                .filter(|w| start.elapsed() + *w <= self.policy.budget)
            else {
                return Err(self.gave_up(command, error, resets, start));
            };
            tracing::warn!(
                device = %self.inner.info().id,
                command,
                code = error.kind.code(),
                "camera wedged ({}); resetting it in {:.2} s",
                error.message,
                wait.as_secs_f64()
            );
            std::thread::sleep(wait);
            match self.inner.reset() {
                Ok(()) => {}
                Err(e) if e.kind == DeviceErrorKind::Unsupported => {
                    tracing::debug!(device = %self.inner.info().id, "no reset: {}", e.message);
                    return Err(error);
                }
                Err(e) => {
                    tracing::warn!(device = %self.inner.info().id, "reset failed: {}", e.message);
                }
            }
            resets += 1;
        }
    }

    fn gave_up(
        &self,
        command: &str,
        error: DeviceError,
        resets: u32,
        start: Instant,
    ) -> DeviceError {
        if resets == 0 {
            return error;
        }
        DeviceError::new(
            error.kind,
            &self.inner.info().id,
            format!(
                "`{command}`: {}; still failing after {resets} resets over {:.1} s",
                error.message,
                start.elapsed().as_secs_f64()
            ),
        )
        .with_source(error)
    }
}

impl Device for Recovering {
    fn info(&self) -> &DeviceInfo {
        self.inner.info()
    }

    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }

    fn ping(&mut self) -> Result<(), DeviceError> {
        self.run("ping", |c| c.ping())
    }

    fn as_fault_injection(&mut self) -> Option<&mut dyn FaultInjection> {
        self.inner.as_fault_injection()
    }
}

impl Camera for Recovering {
    fn camera_capabilities(&self) -> CameraCapabilities {
        self.inner.camera_capabilities()
    }

    fn configure(&mut self, settings: &ExposureSettings) -> Result<FrameSettings, DeviceError> {
        self.run("configure", |c| c.configure(settings))
    }

    fn capture(&mut self) -> Result<Frame, DeviceError> {
        self.run("capture", |c| c.capture())
    }

    fn capture_interruptible(
        &mut self,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<Frame, DeviceError> {
        // A retry after an interruption would start a fresh exposure: none is started.
        self.run("capture", |c| {
            if interrupted() {
                return Err(DeviceError::new(
                    DeviceErrorKind::Cancelled,
                    &c.info().id,
                    "interrupted before the exposure",
                ));
            }
            c.capture_interruptible(interrupted)
        })
    }

    fn capture_dark(&mut self) -> Result<Frame, DeviceError> {
        self.run("capture_dark", |c| c.capture_dark())
    }

    fn reset(&mut self) -> Result<(), DeviceError> {
        self.inner.reset()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waits_double_and_stop_within_the_budget() {
        let ms = Duration::from_millis;
        let policy = RecoveryPolicy {
            resets: 5,
            backoff: ms(100),
            budget: ms(1000),
        };
        assert_eq!(policy.waits(), [ms(100), ms(200), ms(400)]);
        let few = RecoveryPolicy {
            resets: 2,
            ..policy
        };
        assert_eq!(few.waits(), [ms(100), ms(200)]);
        let off = RecoveryPolicy {
            resets: 0,
            ..policy
        };
        assert!(off.waits().is_empty());
    }

    #[test]
    fn only_busy_and_failed_transfers_are_wedges() {
        assert!(RecoveryPolicy::is_wedge(DeviceErrorKind::Busy));
        assert!(RecoveryPolicy::is_wedge(DeviceErrorKind::Protocol));
        for kind in [
            DeviceErrorKind::Timeout,
            DeviceErrorKind::Disconnected,
            DeviceErrorKind::OutOfRange,
            DeviceErrorKind::Corrupted,
        ] {
            assert!(!RecoveryPolicy::is_wedge(kind), "{kind:?}");
        }
    }
}
