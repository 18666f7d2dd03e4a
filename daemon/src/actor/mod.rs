//! One thread per device, fed by a channel: every command is a closure run on the device, awaited
//! with a timeout; a timeout or a panic marks the device faulted and never blocks anyone else.
//! Commands that start motion or light check the rig's e-stop latch on the device thread.

use std::panic::{self, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, mpsc};
use std::time::Duration;

use lumitexel_drivers::{
    AnyDevice, Axis, Camera, DeviceError, DeviceErrorKind, DeviceInfo, FaultClearer, Lamp,
};
use lumitexel_protocol::{
    AxisStatus, Capabilities, DeviceDescription, DeviceKind, DeviceState, DeviceStatus, Event,
    SensorNoiseModel,
};
use tokio::sync::{OwnedMutexGuard, broadcast, oneshot};

mod commands;
mod reconnect;

pub use commands::{AxisCommands, CameraCommands, CommandError, Commands, Exposure, LampCommands};
pub use reconnect::Opener;
use reconnect::{Opened, with_noise};

use crate::latch::EstopLatch;

type Job = Box<dyn FnOnce(&mut AnyDevice) + Send>;

/// Exclusive use of a device for a long operation (a capture, a move until it settles).
pub type Claim = OwnedMutexGuard<()>;

/// Whether a command that reaches the device after its caller gave up still runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum IfLate {
    Skip,
    Run,
}

/// What the actor last saw of its device.
#[derive(Debug, Clone)]
struct Seen {
    state: DeviceState,
    status: Option<DeviceStatus>,
    fault: Option<String>,
    /// The fault is one the device's own status reports (an alarm), cleared by a status
    /// without it rather than by the next command that works.
    fault_in_status: bool,
}

/// The daemon's handle on one device: send commands, read the last known state.
pub struct DeviceHandle {
    /// Id, kind and driver as configured; the model is in `opened`.
    info: DeviceInfo,
    /// The device now behind the handle; it changes when the device is reopened.
    opened: Mutex<Opened>,
    /// Opens the device again (after a disconnect, or when it could not be opened at start).
    opener: Option<Opener>,
    /// The configuration's noise model for a camera, kept across reopening.
    noise: Option<SensorNoiseModel>,
    timeout: Duration,
    jobs: mpsc::Sender<Job>,
    seen: Mutex<Seen>,
    events: broadcast::Sender<Event>,
    /// Held by long operations (a capture, a move until it settles) so that two clients
    /// cannot drive one device at once; stop and e-stop never take it.
    operation: Arc<tokio::sync::Mutex<()>>,
    /// The rig's planners, one per controller that several axes share.
    planners: Option<Arc<Planners>>,
    latch: Arc<EstopLatch>,
    /// How long a command may wait for a person, for devices a person operates.
    operator_wait: Option<Duration>,
    /// Clears injected faults without the device thread (which a stall may hold).
    fault_clearer: Option<Arc<dyn FaultClearer>>,
    /// Faults were injected and not cleared since: failures are logged as expected ones.
    injected: AtomicBool,
    /// Moves and homings being watched to rest (`Settling` marks).
    settling: Arc<AtomicUsize>,
}

/// Held while a move or homing of an axis is watched to rest; see `DeviceHandle::is_settling`.
pub struct Settling(Arc<AtomicUsize>);

impl Drop for Settling {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

impl DeviceHandle {
    /// Move `device` onto its own thread; `timeout` bounds every command (cameras: beyond the
    /// exposure); `latch` is the rig's e-stop.
    pub fn spawn(
        device: AnyDevice,
        timeout: Duration,
        events: broadcast::Sender<Event>,
        latch: Arc<EstopLatch>,
    ) -> std::io::Result<Self> {
        let (info, capabilities, operator_wait) = match &device {
            AnyDevice::Camera(d) => (d.info().clone(), d.capabilities(), d.operator_wait()),
            AnyDevice::Axis(d) => (d.info().clone(), d.capabilities(), d.operator_wait()),
            AnyDevice::Lamp(d) => (d.info().clone(), d.capabilities(), d.operator_wait()),
        };
        let mut device = device;
        let fault_clearer = match &mut device {
            AnyDevice::Camera(d) => d.as_fault_injection().and_then(|f| f.fault_clearer()),
            AnyDevice::Axis(d) => d.as_fault_injection().and_then(|f| f.fault_clearer()),
            AnyDevice::Lamp(d) => d.as_fault_injection().and_then(|f| f.fault_clearer()),
        };
        let (jobs, queue) = mpsc::channel::<Job>();
        std::thread::Builder::new()
            .name(format!("device-{}", info.id))
            .spawn(move || {
                while let Ok(job) = queue.recv() {
                    job(&mut device);
                }
            })?;
        Ok(Self {
            opened: Mutex::new(Opened {
                model: info.model.clone(),
                capabilities,
                not_open: None,
            }),
            info,
            opener: None,
            noise: None,
            timeout,
            jobs,
            seen: Mutex::new(Seen {
                state: DeviceState::Idle,
                status: None,
                fault: None,
                fault_in_status: false,
            }),
            events,
            operation: Arc::new(tokio::sync::Mutex::new(())),
            planners: None,
            latch,
            operator_wait,
            fault_clearer,
            injected: AtomicBool::new(false),
            settling: Arc::new(AtomicUsize::new(0)),
        })
    }

    /// Clear injected faults at once, without the device thread, where the device allows it;
    /// ends a stall in progress. True when it did.
    pub fn clear_faults_now(&self) -> bool {
        self.fault_clearer
            .as_ref()
            .map(|c| c.clear_faults())
            .is_some()
    }

    pub fn id(&self) -> &str {
        &self.info.id
    }

    pub fn kind(&self) -> DeviceKind {
        self.info.kind
    }

    /// Identity of the device now open.
    pub fn info(&self) -> DeviceInfo {
        DeviceInfo {
            model: self.model(),
            ..self.info.clone()
        }
    }

    pub fn driver(&self) -> &str {
        &self.info.driver
    }

    /// Model and port as the device now open describes itself (empty while it is not open).
    pub fn model(&self) -> String {
        lock(&self.opened).model.clone()
    }

    /// What the device now open can do (nothing, while it is not open).
    pub fn capabilities(&self) -> Capabilities {
        lock(&self.opened).capabilities.clone()
    }

    /// State `noise` as a camera's noise model, in place of its driver's (configuration).
    pub fn set_camera_noise(&mut self, noise: SensorNoiseModel) {
        self.noise = Some(noise);
        with_noise(&mut lock(&self.opened).capabilities, self.noise);
    }

    /// The per-command timeout (for cameras, the margin beyond the exposure).
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// How long a command may wait for a person (devices placed or switched by hand).
    pub fn operator_wait(&self) -> Option<Duration> {
        self.operator_wait
    }

    pub fn latch(&self) -> &Arc<EstopLatch> {
        &self.latch
    }

    pub fn events(&self) -> &broadcast::Sender<Event> {
        &self.events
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
            model: self.model(),
            state: seen.state,
            capabilities: self.capabilities(),
            status: seen.status.clone(),
            fault: if matches!(seen.state, DeviceState::Faulted | DeviceState::Disconnected) {
                seen.fault.clone()
            } else {
                None
            },
        }
    }

    /// Take turns through `planners` with the other axes of the rig on one controller.
    pub fn share_planners(&mut self, planners: Arc<Planners>) {
        self.planners = Some(planners);
    }

    /// Wait until no other axis of this axis's controller (its capabilities' `controller`)
    /// moves, and hold the planner; None for devices that move on their own.
    pub async fn planner_turn(&self) -> Option<Claim> {
        let Capabilities::Axis(limits) = self.capabilities() else {
            return None;
        };
        let planner = self.planners.as_ref()?.of(&limits.controller?);
        Some(planner.lock_owned().await)
    }

    /// Mark a move or homing of this axis as being watched to rest, until the mark is dropped.
    pub fn mark_settling(&self) -> Settling {
        self.settling.fetch_add(1, Ordering::SeqCst);
        Settling(self.settling.clone())
    }

    /// Whether a move or homing of this axis is being watched to rest.
    pub fn is_settling(&self) -> bool {
        self.settling.load(Ordering::SeqCst) > 0
    }

    /// Claim the device for a long operation, or None when another one holds it.
    pub fn try_claim(&self) -> Option<Claim> {
        self.operation.clone().try_lock_owned().ok()
    }

    /// Claim the device once the operation holding it ends, or None after `timeout`.
    pub async fn claim_within(&self, timeout: Duration) -> Option<Claim> {
        tokio::time::timeout(timeout, self.operation.clone().lock_owned())
            .await
            .ok()
    }

    /// Run `f` on the device thread and wait at most `timeout` for its answer; a command that
    /// reaches the device after the caller gave up is dropped.
    async fn call<T: Send + 'static>(
        &self,
        command: &'static str,
        timeout: Duration,
        f: impl FnOnce(&mut AnyDevice) -> Result<T, DeviceError> + Send + 'static,
    ) -> Result<T, DeviceError> {
        self.send(command, timeout, IfLate::Skip, f).await
    }

    /// Like `call`, but the command runs even when it reaches the device late: stopping and
    /// clearing faults must still happen once a hung device answers again.
    async fn call_even_late<T: Send + 'static>(
        &self,
        command: &'static str,
        timeout: Duration,
        f: impl FnOnce(&mut AnyDevice) -> Result<T, DeviceError> + Send + 'static,
    ) -> Result<T, DeviceError> {
        self.send(command, timeout, IfLate::Run, f).await
    }

    async fn send<T: Send + 'static>(
        &self,
        command: &'static str,
        timeout: Duration,
        if_late: IfLate,
        f: impl FnOnce(&mut AnyDevice) -> Result<T, DeviceError> + Send + 'static,
    ) -> Result<T, DeviceError> {
        let (reply, answer) = oneshot::channel();
        let job: Job = Box::new(move |device| {
            // A caller that gave up (timed out) must not have its command run late.
            if if_late == IfLate::Skip && reply.is_closed() {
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
    async fn with_axis<T: Send + 'static>(
        &self,
        command: &'static str,
        f: impl FnOnce(&mut dyn Axis) -> Result<T, DeviceError> + Send + 'static,
    ) -> Result<T, DeviceError> {
        self.call(command, self.timeout, on_axis(&self.info.id, command, f))
            .await
    }

    /// Run `f` on the lamp; `Unsupported` when this device is not a lamp.
    async fn with_lamp<T: Send + 'static>(
        &self,
        command: &'static str,
        f: impl FnOnce(&mut dyn Lamp) -> Result<T, DeviceError> + Send + 'static,
    ) -> Result<T, DeviceError> {
        self.call(command, self.timeout, on_lamp(&self.info.id, command, f))
            .await
    }

    /// Run `f` on the camera within `timeout`; `Unsupported` when this device is not a camera.
    async fn with_camera<T: Send + 'static>(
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

    /// Record an axis status: `moving` while it travels, `faulted` while it stands with a
    /// fault its controller reports (an alarm, an open door), `idle` otherwise.
    pub fn observe_axis(&self, status: &AxisStatus) {
        let state = match &status.fault {
            _ if status.moving => DeviceState::Moving,
            Some(fault) => {
                let mut seen = self.seen();
                seen.fault = Some(fault.clone());
                seen.fault_in_status = true;
                DeviceState::Faulted
            }
            None => DeviceState::Idle,
        };
        self.observe(state, Some(DeviceStatus::Axis(status.clone())));
    }

    /// Record a new state (and status). A change of state is announced; so is a change of
    /// status at rest, but not while moving or busy, where it would be every poll or frame.
    pub fn observe(&self, state: DeviceState, status: Option<DeviceStatus>) {
        let announce = {
            let mut seen = self.seen();
            let state_changed = seen.state != state;
            let status_changed = status.is_some() && status != seen.status;
            if status.is_some() {
                seen.status = status;
            }
            seen.state = state;
            if state != DeviceState::Faulted {
                seen.fault = None;
                seen.fault_in_status = false;
            }
            let at_rest = !matches!(state, DeviceState::Moving | DeviceState::Busy);
            (state_changed || (status_changed && at_rest)).then(|| seen.status.clone())
        };
        if let Some(status) = announce {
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
        let (state, in_status) = {
            let seen = self.seen();
            (seen.state, seen.fault_in_status)
        };
        if matches!(state, DeviceState::Faulted | DeviceState::Disconnected) && !in_status {
            self.observe(DeviceState::Idle, None);
        }
    }

    /// Announce the error; failures change the device state and are logged here, once;
    /// refusals change nothing and are logged where they are handled.
    fn failed(&self, error: DeviceError) -> DeviceError {
        let state = match error.kind {
            DeviceErrorKind::Disconnected => Some(DeviceState::Disconnected),
            kind if is_failure(kind) => Some(DeviceState::Faulted),
            _ => None,
        };
        if state.is_some() {
            if self.injected.load(Ordering::SeqCst) {
                tracing::info!(device = %self.info.id, code = error.kind.code(), "expected, an injected fault: {}", error.message);
            } else {
                tracing::warn!(device = %self.info.id, code = error.kind.code(), "{}", error.message);
            }
        }
        let _ = self.events.send(Event::DeviceError {
            device: self.info.id.clone(),
            code: error.kind.error_code(),
            message: error.message.clone(),
        });
        if let Some(state) = state {
            let changed = {
                let mut seen = self.seen();
                let changed = seen.state != state;
                seen.state = state;
                seen.fault = Some(error.message.clone());
                seen.fault_in_status = false;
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
        lock(&self.seen)
    }
}

/// One lock per motion controller that several axes share, held by a move of any of them
/// until it settles, so that they move one at a time.
#[derive(Default)]
pub struct Planners(Mutex<std::collections::HashMap<String, Arc<tokio::sync::Mutex<()>>>>);

impl Planners {
    fn of(&self, controller: &str) -> Arc<tokio::sync::Mutex<()>> {
        lock(&self.0)
            .entry(controller.to_owned())
            .or_default()
            .clone()
    }
}

/// Whether an error of this kind is the device failing (faulted or disconnected, logged at
/// warn by the actor) rather than a refusal of the command (out of range, busy, ...).
pub fn is_failure(kind: DeviceErrorKind) -> bool {
    !matches!(
        kind,
        DeviceErrorKind::OutOfRange
            | DeviceErrorKind::Unsupported
            | DeviceErrorKind::NotHomed
            | DeviceErrorKind::Busy
            | DeviceErrorKind::PermissionDenied
            | DeviceErrorKind::Corrupted
            | DeviceErrorKind::Cancelled
    )
}

/// Lock a mutex even if a thread panicked while holding it: the data are plain state that a
/// panic leaves consistent enough to report.
pub(crate) fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn on_axis<T>(
    id: &str,
    command: &'static str,
    f: impl FnOnce(&mut dyn Axis) -> Result<T, DeviceError> + Send + 'static,
) -> impl FnOnce(&mut AnyDevice) -> Result<T, DeviceError> + Send + 'static {
    let id = id.to_string();
    move |device| match device {
        AnyDevice::Axis(axis) => f(axis.as_mut()),
        _ => Err(DeviceError::unsupported(
            id,
            format!("`{command}` needs an axis"),
        )),
    }
}

fn on_lamp<T>(
    id: &str,
    command: &'static str,
    f: impl FnOnce(&mut dyn Lamp) -> Result<T, DeviceError> + Send + 'static,
) -> impl FnOnce(&mut AnyDevice) -> Result<T, DeviceError> + Send + 'static {
    let id = id.to_string();
    move |device| match device {
        AnyDevice::Lamp(lamp) => f(lamp.as_mut()),
        _ => Err(DeviceError::unsupported(
            id,
            format!("`{command}` needs a lamp"),
        )),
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

    use lumitexel_drivers::{DeviceSpec, DriverFactory};

    use lumitexel_protocol::LampStatus;

    use super::*;
    use crate::fake::{FakeFactory, FakeWorld, fake_axis};

    pub(super) fn handle(
        world: &Arc<FakeWorld>,
        timeout: Duration,
    ) -> (DeviceHandle, broadcast::Receiver<Event>) {
        let (events, rx) = broadcast::channel(64);
        let device = AnyDevice::Axis(Box::new(fake_axis("arm", world.clone(), -1.0, 1.0)));
        let latch = Arc::new(EstopLatch::new());
        (
            DeviceHandle::spawn(device, timeout, events, latch).unwrap(),
            rx,
        )
    }

    /// A fake lamp and an axis sharing one e-stop latch.
    pub(super) fn lamp_and_axis(
        world: &Arc<FakeWorld>,
    ) -> (DeviceHandle, Arc<DeviceHandle>, broadcast::Receiver<Event>) {
        let (events, rx) = broadcast::channel(64);
        let latch = Arc::new(EstopLatch::new());
        let spec = DeviceSpec {
            id: "lamp".into(),
            kind: DeviceKind::Lamp,
            driver: "fake".into(),
            options: toml::Table::new(),
        };
        let lamp = FakeFactory(world.clone()).open(&spec).unwrap();
        let axis = AnyDevice::Axis(Box::new(fake_axis("arm", world.clone(), -1.0, 1.0)));
        let timeout = Duration::from_secs(5);
        (
            DeviceHandle::spawn(lamp, timeout, events.clone(), latch.clone()).unwrap(),
            Arc::new(DeviceHandle::spawn(axis, timeout, events, latch).unwrap()),
            rx,
        )
    }

    fn states(events: Vec<Event>) -> Vec<(DeviceState, Option<DeviceStatus>)> {
        events
            .into_iter()
            .filter_map(|e| match e {
                Event::DeviceState { state, status, .. } => Some((state, status)),
                _ => None,
            })
            .collect()
    }

    fn drain(rx: &mut broadcast::Receiver<Event>) -> Vec<Event> {
        std::iter::from_fn(|| rx.try_recv().ok()).collect()
    }

    #[tokio::test]
    async fn a_stalled_command_times_out_marks_faulted_and_the_device_recovers() {
        let world = FakeWorld::new();
        let (axis, mut rx) = handle(&world, Duration::from_millis(100));
        world.stall("arm");
        let err = axis.axis().unwrap().axis_status().await.unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Timeout);
        assert!(err.message.contains("`status`"), "{}", err.message);
        assert_eq!(axis.state(), DeviceState::Faulted);
        assert!(axis.describe().fault.unwrap().contains("within 0.1 s"));
        let events = drain(&mut rx);
        assert!(
            matches!(&events[0], Event::DeviceError { code, .. } if *code == lumitexel_protocol::ErrorCode::Timeout)
        );
        assert!(matches!(
            &events[1],
            Event::DeviceState {
                state: DeviceState::Faulted,
                ..
            }
        ));

        world.release("arm");
        let status = axis.axis().unwrap().axis_status().await.unwrap();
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
        let err = axis.axis().unwrap().axis_status().await.unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Other);
        assert!(
            err.message
                .contains("driver panicked during `status`: fake panic"),
            "{}",
            err.message
        );
        assert_eq!(axis.state(), DeviceState::Faulted);
        assert!(axis.axis().unwrap().axis_status().await.is_ok());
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
        let Err(err) = axis.lamp() else {
            panic!("an axis has no lamp commands");
        };
        assert_eq!(err.kind, DeviceErrorKind::Unsupported);
        assert_eq!(axis.state(), DeviceState::Idle);
    }

    #[tokio::test]
    async fn moving_and_idle_states_follow_the_status() {
        let world = FakeWorld::new();
        let (axis, mut rx) = handle(&world, Duration::from_secs(5));
        axis.with_axis("start_move", |a| a.start_move(0.75))
            .await
            .unwrap();
        let mut polls = 0;
        while axis.axis().unwrap().axis_status().await.unwrap().moving {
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

    #[tokio::test]
    async fn lamp_switches_are_announced_though_the_state_stays_idle() {
        let world = FakeWorld::new();
        let (lamp, _axis, mut rx) = lamp_and_axis(&world);
        lamp.lamp().unwrap().lamp_set(true, 0.5).await.unwrap();
        lamp.lamp().unwrap().lamp_status().await.unwrap();
        lamp.lamp().unwrap().lamp_set(false, 0.5).await.unwrap();
        let lamp_status = |on| Some(DeviceStatus::Lamp(LampStatus { on, intensity: 0.5 }));
        assert_eq!(
            states(drain(&mut rx)),
            [
                (DeviceState::Idle, lamp_status(true)),
                (DeviceState::Idle, lamp_status(false))
            ],
            "one event per switch, none for a poll that saw nothing new"
        );
    }
}
