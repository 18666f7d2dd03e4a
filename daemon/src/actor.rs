//! One thread per device, fed by a channel: every command is a closure run on the device, awaited
//! with a timeout; a timeout or a panic marks the device faulted and never blocks anyone else.

use std::panic::{self, AssertUnwindSafe};
use std::sync::{Mutex, MutexGuard, mpsc};
use std::time::Duration;

use lumitexel_drivers::{AnyDevice, Axis, Camera, DeviceError, DeviceErrorKind, DeviceInfo, Lamp};
use lumitexel_protocol::{
    AxisStatus, Capabilities, DeviceDescription, DeviceKind, DeviceState, DeviceStatus, Event,
    LampStatus,
};
use tokio::sync::{broadcast, oneshot};

type Job = Box<dyn FnOnce(&mut AnyDevice) + Send>;

/// What the actor last saw of its device.
#[derive(Debug, Clone)]
struct Seen {
    state: DeviceState,
    status: Option<DeviceStatus>,
    fault: Option<String>,
}

/// The daemon's handle on one device: send commands, read the last known state.
pub struct DeviceHandle {
    info: DeviceInfo,
    capabilities: Capabilities,
    timeout: Duration,
    jobs: mpsc::Sender<Job>,
    seen: Mutex<Seen>,
    events: broadcast::Sender<Event>,
    /// Held by long operations (a capture, a move awaited to its end) so that two clients
    /// cannot drive one device at once; stop and e-stop never take it.
    operation: tokio::sync::Mutex<()>,
}

impl DeviceHandle {
    /// Move `device` onto its own thread; `timeout` bounds every command (cameras: beyond the exposure).
    pub fn spawn(
        device: AnyDevice,
        timeout: Duration,
        events: broadcast::Sender<Event>,
    ) -> std::io::Result<Self> {
        let (info, capabilities) = match &device {
            AnyDevice::Camera(d) => (d.info().clone(), d.capabilities()),
            AnyDevice::Axis(d) => (d.info().clone(), d.capabilities()),
            AnyDevice::Lamp(d) => (d.info().clone(), d.capabilities()),
        };
        let (jobs, queue) = mpsc::channel::<Job>();
        let mut device = device;
        std::thread::Builder::new()
            .name(format!("device-{}", info.id))
            .spawn(move || {
                while let Ok(job) = queue.recv() {
                    job(&mut device);
                }
            })?;
        Ok(Self {
            info,
            capabilities,
            timeout,
            jobs,
            seen: Mutex::new(Seen {
                state: DeviceState::Idle,
                status: None,
                fault: None,
            }),
            events,
            operation: tokio::sync::Mutex::new(()),
        })
    }

    pub fn id(&self) -> &str {
        &self.info.id
    }

    pub fn kind(&self) -> DeviceKind {
        self.info.kind
    }

    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    pub fn capabilities(&self) -> &Capabilities {
        &self.capabilities
    }

    /// The per-command timeout (for cameras, the margin beyond the exposure).
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    pub fn state(&self) -> DeviceState {
        self.seen().state
    }

    pub fn last_status(&self) -> Option<DeviceStatus> {
        self.seen().status.clone()
    }

    /// The device as `GET /api/v1/devices` shows it.
    pub fn describe(&self) -> DeviceDescription {
        let seen = self.seen();
        DeviceDescription {
            id: self.info.id.clone(),
            kind: self.info.kind,
            driver: self.info.driver.clone(),
            state: seen.state,
            capabilities: self.capabilities.clone(),
            status: seen.status.clone(),
            fault: if seen.state == DeviceState::Faulted {
                seen.fault.clone()
            } else {
                None
            },
        }
    }

    /// Claim the device for a long operation, or None when another one holds it.
    pub fn try_claim(&self) -> Option<tokio::sync::MutexGuard<'_, ()>> {
        self.operation.try_lock().ok()
    }

    /// Run `f` on the device thread and wait at most `timeout` for its answer.
    pub async fn call<T: Send + 'static>(
        &self,
        command: &'static str,
        timeout: Duration,
        f: impl FnOnce(&mut AnyDevice) -> Result<T, DeviceError> + Send + 'static,
    ) -> Result<T, DeviceError> {
        let (reply, answer) = oneshot::channel();
        let job: Job = Box::new(move |device| {
            // A caller that gave up (timed out) must not have its command run late.
            if reply.is_closed() {
                return;
            }
            let result = panic::catch_unwind(AssertUnwindSafe(|| f(device))).map_err(panic_text);
            let _ = reply.send(result);
        });
        if self.jobs.send(job).is_err() {
            return Err(self.failed(DeviceError::new(
                DeviceErrorKind::Disconnected,
                &self.info.id,
                format!("the device thread has ended; `{command}` was not sent"),
            )));
        }
        match tokio::time::timeout(timeout, answer).await {
            Err(_) => Err(self.failed(DeviceError::new(
                DeviceErrorKind::Timeout,
                &self.info.id,
                format!(
                    "no answer to `{command}` within {:.1} s; the device is marked faulted and the next command retries it",
                    timeout.as_secs_f64()
                ),
            ))),
            Ok(Err(_)) => Err(self.failed(DeviceError::new(
                DeviceErrorKind::Disconnected,
                &self.info.id,
                format!("the device thread ended during `{command}`"),
            ))),
            Ok(Ok(Err(panic))) => Err(self.failed(DeviceError::new(
                DeviceErrorKind::Other,
                &self.info.id,
                format!("driver panicked during `{command}`: {panic}; the next command retries the device"),
            ))),
            Ok(Ok(Ok(Err(error)))) => Err(self.failed(error)),
            Ok(Ok(Ok(Ok(value)))) => {
                self.recovered();
                Ok(value)
            }
        }
    }

    /// Run `f` on the axis; `Unsupported` when this device is not an axis.
    pub async fn with_axis<T: Send + 'static>(
        &self,
        command: &'static str,
        f: impl FnOnce(&mut dyn Axis) -> Result<T, DeviceError> + Send + 'static,
    ) -> Result<T, DeviceError> {
        let id = self.info.id.clone();
        self.call(command, self.timeout, move |device| match device {
            AnyDevice::Axis(axis) => f(axis.as_mut()),
            _ => Err(DeviceError::unsupported(
                id,
                format!("`{command}` needs an axis"),
            )),
        })
        .await
    }

    /// Run `f` on the lamp; `Unsupported` when this device is not a lamp.
    pub async fn with_lamp<T: Send + 'static>(
        &self,
        command: &'static str,
        f: impl FnOnce(&mut dyn Lamp) -> Result<T, DeviceError> + Send + 'static,
    ) -> Result<T, DeviceError> {
        let id = self.info.id.clone();
        self.call(command, self.timeout, move |device| match device {
            AnyDevice::Lamp(lamp) => f(lamp.as_mut()),
            _ => Err(DeviceError::unsupported(
                id,
                format!("`{command}` needs a lamp"),
            )),
        })
        .await
    }

    /// Run `f` on the camera within `timeout`; `Unsupported` when this device is not a camera.
    pub async fn with_camera<T: Send + 'static>(
        &self,
        command: &'static str,
        timeout: Duration,
        f: impl FnOnce(&mut dyn Camera) -> Result<T, DeviceError> + Send + 'static,
    ) -> Result<T, DeviceError> {
        let id = self.info.id.clone();
        self.call(command, timeout, move |device| match device {
            AnyDevice::Camera(camera) => f(camera.as_mut()),
            _ => Err(DeviceError::unsupported(
                id,
                format!("`{command}` needs a camera"),
            )),
        })
        .await
    }

    /// Poll the axis and record what it reports (moving or idle).
    pub async fn axis_status(&self) -> Result<AxisStatus, DeviceError> {
        let status = self.with_axis("status", |axis| axis.status()).await?;
        self.observe_axis(&status);
        Ok(status)
    }

    /// Poll the lamp and record what it reports.
    pub async fn lamp_status(&self) -> Result<LampStatus, DeviceError> {
        let status = self.with_lamp("status", |lamp| lamp.status()).await?;
        self.observe(DeviceState::Idle, Some(DeviceStatus::Lamp(status.clone())));
        Ok(status)
    }

    /// Switch the lamp and record what it reports back.
    pub async fn lamp_set(&self, on: bool, intensity: f64) -> Result<LampStatus, DeviceError> {
        let status = self
            .with_lamp("set", move |lamp| lamp.set(on, intensity))
            .await?;
        self.observe(DeviceState::Idle, Some(DeviceStatus::Lamp(status.clone())));
        Ok(status)
    }

    /// Record an axis status: `moving` while it travels, `idle` once it stands.
    pub fn observe_axis(&self, status: &AxisStatus) {
        let state = if status.moving {
            DeviceState::Moving
        } else {
            DeviceState::Idle
        };
        self.observe(state, Some(DeviceStatus::Axis(status.clone())));
    }

    /// Record a new state (and status), announcing a change of state.
    pub fn observe(&self, state: DeviceState, status: Option<DeviceStatus>) {
        let changed = {
            let mut seen = self.seen();
            if status.is_some() {
                seen.status = status;
            }
            let changed = seen.state != state;
            seen.state = state;
            if state != DeviceState::Faulted {
                seen.fault = None;
            }
            changed.then(|| seen.status.clone())
        };
        if let Some(status) = changed {
            let _ = self.events.send(Event::DeviceState {
                device: self.info.id.clone(),
                state,
                status,
                message: None,
            });
        }
    }

    /// A command worked: a faulted or disconnected device is usable again.
    fn recovered(&self) {
        let state = self.state();
        if matches!(state, DeviceState::Faulted | DeviceState::Disconnected) {
            self.observe(DeviceState::Idle, None);
        }
    }

    /// Announce the error; faults and disconnects change the device state, refusals do not.
    fn failed(&self, error: DeviceError) -> DeviceError {
        let state = match error.kind {
            DeviceErrorKind::Disconnected => Some(DeviceState::Disconnected),
            DeviceErrorKind::OutOfRange
            | DeviceErrorKind::Unsupported
            | DeviceErrorKind::NotHomed
            | DeviceErrorKind::Busy
            | DeviceErrorKind::PermissionDenied
            | DeviceErrorKind::Corrupted => None,
            _ => Some(DeviceState::Faulted),
        };
        tracing::warn!(device = %self.info.id, code = error.kind.code(), "{}", error.message);
        let _ = self.events.send(Event::DeviceError {
            device: self.info.id.clone(),
            code: error.kind.code().to_string(),
            message: error.message.clone(),
        });
        if let Some(state) = state {
            let changed = {
                let mut seen = self.seen();
                let changed = seen.state != state;
                seen.state = state;
                seen.fault = Some(error.message.clone());
                changed.then(|| seen.status.clone())
            };
            if let Some(status) = changed {
                let _ = self.events.send(Event::DeviceState {
                    device: self.info.id.clone(),
                    state,
                    status,
                    message: Some(error.message.clone()),
                });
            }
        }
        error
    }

    fn seen(&self) -> MutexGuard<'_, Seen> {
        self.seen
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

fn panic_text(payload: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::fake::{FakeWorld, fake_axis};

    fn handle(
        world: &Arc<FakeWorld>,
        timeout: Duration,
    ) -> (DeviceHandle, broadcast::Receiver<Event>) {
        let (events, rx) = broadcast::channel(64);
        let device = AnyDevice::Axis(Box::new(fake_axis("arm", world.clone(), -1.0, 1.0)));
        (DeviceHandle::spawn(device, timeout, events).unwrap(), rx)
    }

    fn drain(rx: &mut broadcast::Receiver<Event>) -> Vec<Event> {
        std::iter::from_fn(|| rx.try_recv().ok()).collect()
    }

    #[tokio::test]
    async fn a_stalled_command_times_out_marks_faulted_and_the_device_recovers() {
        let world = FakeWorld::new();
        let (axis, mut rx) = handle(&world, Duration::from_millis(100));
        world.stall("arm");
        let err = axis.axis_status().await.unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Timeout);
        assert!(err.message.contains("`status`"), "{}", err.message);
        assert_eq!(axis.state(), DeviceState::Faulted);
        assert!(axis.describe().fault.unwrap().contains("within 0.1 s"));
        let events = drain(&mut rx);
        assert!(matches!(&events[0], Event::DeviceError { code, .. } if code == "timeout"));
        assert!(matches!(
            &events[1],
            Event::DeviceState {
                state: DeviceState::Faulted,
                ..
            }
        ));

        world.release("arm");
        let status = axis.axis_status().await.unwrap();
        assert_eq!(status.position, 0.0);
        assert_eq!(axis.state(), DeviceState::Idle);
        assert!(axis.describe().fault.is_none());
        assert!(matches!(
            drain(&mut rx).last(),
            Some(Event::DeviceState {
                state: DeviceState::Idle,
                ..
            })
        ));
    }

    #[tokio::test]
    async fn a_panicking_driver_is_reported_and_the_thread_survives() {
        let world = FakeWorld::new();
        let (axis, _rx) = handle(&world, Duration::from_secs(5));
        world.panic_next("arm");
        let err = axis.axis_status().await.unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Other);
        assert!(
            err.message
                .contains("driver panicked during `status`: fake panic"),
            "{}",
            err.message
        );
        assert_eq!(axis.state(), DeviceState::Faulted);
        assert!(axis.axis_status().await.is_ok());
        assert_eq!(axis.state(), DeviceState::Idle);
    }

    #[tokio::test]
    async fn refusals_do_not_fault_the_device() {
        let world = FakeWorld::new();
        let (axis, _rx) = handle(&world, Duration::from_secs(5));
        let err = axis
            .with_axis("start_move", |a| a.start_move(3.0))
            .await
            .unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::OutOfRange);
        assert_eq!(axis.state(), DeviceState::Idle);
        let err = axis.lamp_status().await.unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Unsupported);
    }

    #[tokio::test]
    async fn moving_and_idle_states_follow_the_status() {
        let world = FakeWorld::new();
        let (axis, mut rx) = handle(&world, Duration::from_secs(5));
        axis.with_axis("start_move", |a| a.start_move(0.75))
            .await
            .unwrap();
        let mut polls = 0;
        while axis.axis_status().await.unwrap().moving {
            assert_eq!(axis.state(), DeviceState::Moving);
            polls += 1;
        }
        assert_eq!(polls, 2, "the fake travels 0.25 per poll");
        assert_eq!(axis.state(), DeviceState::Idle);
        let states: Vec<DeviceState> = drain(&mut rx)
            .into_iter()
            .filter_map(|e| match e {
                Event::DeviceState { state, .. } => Some(state),
                _ => None,
            })
            .collect();
        assert_eq!(states, [DeviceState::Moving, DeviceState::Idle]);
    }
}
