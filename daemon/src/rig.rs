//! The opened rig: every configured device on its own actor, looked up by id, plus the
//! rig-wide commands (status refresh, snapshot for capture records, emergency stop and its
//! latch).

use std::sync::Arc;
use std::time::Duration;

use lumitexel_drivers::manual::ManualFactory;
use lumitexel_drivers::{AnyDevice, DeviceError, Recovering, Registry};
use lumitexel_protocol::{
    DeviceFailure, DeviceKind, DeviceStatus, EstopResponse, Event, RigDeviceState,
};
use lumitexel_simulator::{SharedWorld, SimFactory};
use tokio::sync::broadcast;
use tokio::task::JoinSet;

use crate::actor::{Commands, DeviceHandle, Opener, Planners};
use crate::capture::register::RigRegistration;
use crate::config::{Kinematics, RigConfig};
use crate::darks::DarkPolicy;
use crate::latch::EstopLatch;
use crate::prompts::PromptQueue;

/// Longest the e-stop waits for each device; one that does not answer by then is reported,
/// and its stop still runs when it answers again.
pub const ESTOP_TIMEOUT: Duration = Duration::from_secs(2);

/// Why the rig could not be opened or a device not found.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    #[error("simulation: {0}")]
    Simulation(String),
    #[error("cannot open device `{id}`")]
    Open {
        id: String,
        #[source]
        source: DeviceError,
    },
    #[error("device `{id}`: cannot start its thread")]
    Thread {
        id: String,
        #[source]
        source: std::io::Error,
    },
    #[error("no device `{id}`; devices: {known}")]
    UnknownDevice { id: String, known: String },
    #[error(
        "session `{session}` owns the rig; pause or abort it (POST /api/v1/sessions/{session}/pause) to command devices; the e-stop always works"
    )]
    Owned { session: String },
    #[error(
        "client `{client}` holds the rig's control lease ({expires_in_s:.0} s left unless renewed); wait for it to lapse or be released"
    )]
    Leased { client: String, expires_in_s: f64 },
}

impl RigError {
    /// The device the error is about, where there is one.
    pub fn device(&self) -> Option<&str> {
        match self {
            RigError::Open { id, .. }
            | RigError::Thread { id, .. }
            | RigError::UnknownDevice { id, .. } => Some(id),
            RigError::Simulation(_) | RigError::Owned { .. } | RigError::Leased { .. } => None,
        }
    }
}

/// All devices of a rig, each behind its actor.
pub struct Rig {
    name: String,
    devices: Vec<Arc<DeviceHandle>>,
    kinematics: Kinematics,
    events: broadcast::Sender<Event>,
    latch: Arc<EstopLatch>,
    dark_policy: DarkPolicy,
    /// Prompts of the devices a person operates (`driver = "manual"`).
    prompts: Arc<PromptQueue>,
    /// Mesh, intrinsics and arm geometry the configuration gives registrations.
    registration: RigRegistration,
    /// The session that owns the rig, or the client leasing it.
    authority: Arc<crate::authority::Authority>,
    /// The simulated world its `sim` devices act on, where they do (a simulated person
    /// answering a manual session's prompts acts on it too).
    world: Option<SharedWorld>,
    /// The ring flash and mirror-sphere bar, where the rig has them.
    light_calibration: Option<crate::config::rig::LightCalibrationConfig>,
}

pub use crate::authority::Ownership;

impl Rig {
    /// Open every configured device with `registry` (plus the `manual` driver, whose prompts
    /// go to the rig's queue) and start its actor.
    pub fn open(
        config: &RigConfig,
        registry: Registry,
        events: broadcast::Sender<Event>,
    ) -> Result<Self, RigError> {
        Self::open_devices(config, Arc::new(registry), events, IfUnopened::Fail).map(|(rig, _)| rig)
    }

    /// Open every configured device that can be opened; those that cannot are left out and
    /// returned with their errors (`lumitexel conform` reports them and checks the rest).
    pub fn open_available(
        config: &RigConfig,
        events: broadcast::Sender<Event>,
    ) -> Result<(Self, Vec<RigError>), RigError> {
        Self::open_configured_devices(config, events, IfUnopened::Skip)
    }

    /// Open the rig for serving: a device that cannot be opened keeps its place, `disconnected`
    /// with the reason, until [`spawn_reconnector`](Self::spawn_reconnector) or a request
    /// opens it; also returns their errors.
    pub fn open_serving(
        config: &RigConfig,
        events: broadcast::Sender<Event>,
    ) -> Result<(Self, Vec<RigError>), RigError> {
        Self::open_configured_devices(config, events, IfUnopened::StandIn)
    }

    fn open_configured_devices(
        config: &RigConfig,
        events: broadcast::Sender<Event>,
        unopened: IfUnopened,
    ) -> Result<(Self, Vec<RigError>), RigError> {
        let (registry, world) = configured_registry(config)?;
        let (mut rig, failures) = Self::open_devices(config, Arc::new(registry), events, unopened)?;
        rig.world = world;
        Ok((rig, failures))
    }

    fn open_devices(
        config: &RigConfig,
        registry: Arc<Registry>,
        events: broadcast::Sender<Event>,
        unopened: IfUnopened,
    ) -> Result<(Self, Vec<RigError>), RigError> {
        let mut failures = Vec::new();
        let latch = Arc::new(EstopLatch::new());
        let prompts = Arc::new(PromptQueue::new(events.clone()));
        let manual = Arc::new(ManualFactory::new(prompts.operator(None)));
        let mut devices = Vec::with_capacity(config.devices.len());
        let planners = Arc::new(Planners::default());
        for device in &config.devices {
            let id = device.spec.id.clone();
            let opener = opener(&registry, &manual, device);
            let handle = opener()
                .map_err(|source| RigError::Open {
                    id: id.clone(),
                    source,
                })
                .and_then(|opened| {
                    DeviceHandle::spawn(opened, device.timeout, events.clone(), latch.clone())
                        .map_err(|source| RigError::Thread {
                            id: id.clone(),
                            source,
                        })
                });
            let mut handle = match (handle, unopened) {
                (Ok(handle), _) => handle,
                (Err(e), IfUnopened::Fail) => return Err(e),
                (Err(e), IfUnopened::Skip) => {
                    failures.push(e);
                    continue;
                }
                (Err(e), IfUnopened::StandIn) => {
                    let reason = match &e {
                        RigError::Open { source, .. } => source.message.clone(),
                        other => other.to_string(),
                    };
                    tracing::warn!(device = %id, "not open, retried while serving: {reason}");
                    let spec = &device.spec;
                    let settings = (device.timeout, events.clone());
                    let handle = DeviceHandle::unopened(
                        &id,
                        spec.kind,
                        &spec.driver,
                        &reason,
                        settings,
                        latch.clone(),
                    )
                    .map_err(|source| RigError::Thread {
                        id: id.clone(),
                        source,
                    })?;
                    failures.push(e);
                    handle
                }
            };
            if device.spec.driver != "manual" {
                handle.set_opener(opener);
            }
            if let Some(noise) = device.noise {
                handle.set_camera_noise(noise);
            }
            handle.share_planners(planners.clone());
            devices.push(Arc::new(handle));
        }
        let rig = Self {
            name: config.name.clone(),
            devices,
            kinematics: config.kinematics.clone(),
            events,
            latch,
            dark_policy: config.darks,
            prompts,
            registration: RigRegistration::of_config(config),
            authority: Arc::default(),
            world: None,
            light_calibration: config.light_calibration.clone(),
        };
        Ok((rig, failures))
    }

    /// Open the rig with the drivers its configuration names; `driver = "sim"` devices act on
    /// a world made from its `[simulation]` table, and drivers with an emulated backend (`tic`
    /// with `usb = "emulator"`) can open it.
    pub fn open_configured(
        config: &RigConfig,
        events: broadcast::Sender<Event>,
    ) -> Result<Self, RigError> {
        Self::open_with_world(config, events).map(|(rig, _)| rig)
    }

    /// The one composition of a rig from its configuration, which `serve`, the CLI and the
    /// end-to-end tests all use; also hands back the simulated world (when devices use it) so
    /// that tests can read its ground truth.
    pub fn open_with_world(
        config: &RigConfig,
        events: broadcast::Sender<Event>,
    ) -> Result<(Self, Option<SharedWorld>), RigError> {
        let (registry, world) = configured_registry(config)?;
        let mut rig = Self::open(config, registry, events)?;
        rig.world = world.clone();
        Ok((rig, world))
    }

    /// The ring flash and mirror-sphere bar of `[light_calibration]`, where the rig has them.
    pub fn light_calibration(&self) -> Option<&crate::config::rig::LightCalibrationConfig> {
        self.light_calibration.as_ref()
    }

    /// The simulated world the rig's `sim` devices act on, where they do.
    pub fn simulated_world(&self) -> Option<&SharedWorld> {
        self.world.as_ref()
    }

    /// Check every device's driver and options without opening anything; the devices at
    /// fault, each with its error (a driver not built in names its cargo feature).
    pub fn check_configured(config: &RigConfig) -> Result<Vec<DeviceError>, RigError> {
        let (registry, _) = configured_registry(config)?;
        let (events, _) = broadcast::channel(1);
        let manual = ManualFactory::new(Arc::new(PromptQueue::new(events)).operator(None));
        Ok(config
            .devices
            .iter()
            .filter_map(|d| registry.check_with(&d.spec, &[&manual]).err())
            .collect())
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn devices(&self) -> &[Arc<DeviceHandle>] {
        &self.devices
    }

    pub fn kinematics(&self) -> &Kinematics {
        &self.kinematics
    }

    pub fn events(&self) -> &broadcast::Sender<Event> {
        &self.events
    }

    pub fn latch(&self) -> &Arc<EstopLatch> {
        &self.latch
    }

    /// The prompts a person answers for the rig's manual devices.
    pub fn prompts(&self) -> &Arc<PromptQueue> {
        &self.prompts
    }

    /// When stored master darks still stand for a frame (the configuration's `[darks]`).
    pub fn dark_policy(&self) -> DarkPolicy {
        self.dark_policy
    }

    /// What the configuration gives the registration of captures.
    pub fn registration(&self) -> &RigRegistration {
        &self.registration
    }

    /// The id of the rig's only camera, or why there is none to choose.
    pub fn only_camera(&self) -> Result<String, String> {
        let cameras: Vec<&str> = self
            .devices
            .iter()
            .filter(|d| d.kind() == DeviceKind::Camera)
            .map(|d| d.id())
            .collect();
        match cameras.as_slice() {
            [one] => Ok(one.to_string()),
            [] => Err("the rig has no camera".into()),
            many => Err(format!("the rig has several cameras ({})", many.join(", "))),
        }
    }

    /// Take the rig for session `session`, refused while another session or a lease holds it.
    pub fn take_ownership(&self, session: &str) -> Result<Ownership, RigError> {
        self.authority.own(session)
    }

    /// Refuse a command from outside the session or lease that holds the rig, if one does;
    /// `lease` is the id the command carries.
    pub fn check_control(&self, lease: Option<&str>) -> Result<(), RigError> {
        self.authority.check(lease)
    }

    /// Refuse a command while anything holds the rig (a command that carries no lease).
    pub fn check_not_owned(&self) -> Result<(), RigError> {
        self.check_control(None)
    }

    /// Control leases of the rig.
    pub fn authority(&self) -> &crate::authority::Authority {
        &self.authority
    }

    /// The axes a person moves (`driver = "manual"`).
    pub fn manual_axes(&self) -> Vec<&str> {
        self.devices
            .iter()
            .filter(|d| {
                d.kind() == DeviceKind::Axis && d.driver() == lumitexel_drivers::manual::DRIVER_NAME
            })
            .map(|d| d.id())
            .collect()
    }

    /// The device with that id, or an error listing the ids there are.
    pub fn device(&self, id: &str) -> Result<&Arc<DeviceHandle>, RigError> {
        self.devices
            .iter()
            .find(|d| d.id() == id)
            .ok_or_else(|| RigError::UnknownDevice {
                id: id.to_string(),
                known: self
                    .devices
                    .iter()
                    .map(|d| d.id())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Poll every axis and lamp once so their status is known; failures are reported as events.
    pub async fn refresh(&self) {
        let _ = self.poll_all().await;
    }

    /// Axis positions and lamp settings now, for the record of a capture; devices that do not
    /// answer are left out (their error went out as an event).
    pub async fn snapshot(&self) -> Vec<RigDeviceState> {
        self.poll_all().await
    }

    async fn poll_all(&self) -> Vec<RigDeviceState> {
        let mut tasks = JoinSet::new();
        for (order, device) in self.devices.iter().enumerate() {
            let device = device.clone();
            tasks.spawn(async move {
                let status = match device.commands() {
                    Commands::Axis(axis) => axis.axis_status().await.ok().map(DeviceStatus::Axis),
                    Commands::Lamp(lamp) => lamp.lamp_status().await.ok().map(DeviceStatus::Lamp),
                    Commands::Camera(_) => None,
                };
                (
                    order,
                    status.map(|status| RigDeviceState {
                        device: device.id().to_string(),
                        status,
                    }),
                )
            });
        }
        let mut states: Vec<(usize, RigDeviceState)> = tasks
            .join_all()
            .await
            .into_iter()
            .filter_map(|(order, state)| state.map(|s| (order, s)))
            .collect();
        states.sort_by_key(|(order, _)| *order);
        states.into_iter().map(|(_, s)| s).collect()
    }

    /// Latch the e-stop, then stop every axis and switch every lamp off (at its intensity) at
    /// once, each on its own actor and within `ESTOP_TIMEOUT`, so a device busy with something
    /// long (or hung) delays nobody else; those that do not answer are listed.
    pub async fn emergency_stop(&self, reason: &str) -> EstopResponse {
        self.latch.trip();
        tracing::warn!(reason, "emergency stop");
        let _ = self.events.send(Event::EmergencyStop {
            reason: reason.to_string(),
        });
        let mut tasks = JoinSet::new();
        for device in self
            .devices
            .iter()
            .filter(|d| d.kind() != DeviceKind::Camera)
        {
            let device = device.clone();
            tasks.spawn(async move {
                let timeout = ESTOP_TIMEOUT.min(device.timeout());
                let result = match device.commands() {
                    Commands::Axis(axis) => axis.stop_axis_now(timeout).await.map(|_| ()),
                    Commands::Lamp(lamp) => lamp.lamp_off_now(timeout).await.map(|_| ()),
                    Commands::Camera(_) => Ok(()),
                };
                (device.id().to_string(), result)
            });
        }
        let mut response = EstopResponse {
            stopped: Vec::new(),
            errors: Vec::new(),
        };
        for (id, result) in tasks.join_all().await {
            match result {
                Ok(()) => response.stopped.push(id),
                Err(e) => response.errors.push(DeviceFailure {
                    device: id,
                    code: e.kind.error_code(),
                    message: e.to_string(),
                }),
            }
        }
        response.stopped.sort();
        response.errors.sort_by(|a, b| a.device.cmp(&b.device));
        response
    }

    /// Release the e-stop latch; true when it was latched (and the release was announced).
    pub fn reset_estop(&self) -> bool {
        let released = self.latch.reset();
        if released {
            tracing::info!("emergency stop released");
            let _ = self.events.send(Event::EmergencyStopReset);
        }
        released
    }
}

/// What opening a rig does with a device that cannot be opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum IfUnopened {
    Fail,
    Skip,
    /// Keep its place with a stand-in that fails `disconnected` until it is reopened.
    StandIn,
}

/// Opens `device` as configured: its driver (or the rig's `manual` one), wrapped in its
/// camera recovery policy where it has one.
fn opener(
    registry: &Arc<Registry>,
    manual: &Arc<ManualFactory>,
    device: &crate::config::rig::DeviceConfig,
) -> Opener {
    let (registry, manual) = (registry.clone(), manual.clone());
    let (spec, recovery) = (device.spec.clone(), device.recovery);
    Arc::new(move || {
        let opened = registry.open_with(&spec, &[manual.as_ref()])?;
        Ok(match (opened, recovery) {
            (AnyDevice::Camera(camera), Some(policy)) => {
                AnyDevice::Camera(Box::new(Recovering::new(camera, policy)))
            }
            (other, _) => other,
        })
    })
}

/// The built-in drivers, plus the simulator's on a world from `[simulation]` where devices
/// use it (and that world).
fn configured_registry(config: &RigConfig) -> Result<(Registry, Option<SharedWorld>), RigError> {
    let mut registry = Registry::with_builtin_drivers();
    for factory in lumitexel_simulator::emulator_factories() {
        registry.replace(factory);
    }
    if !config.uses_simulator() {
        return Ok((registry, None));
    }
    let world = lumitexel_simulator::World::new(config.simulation.clone())
        .map_err(|e| RigError::Simulation(e.to_string()))?
        .shared();
    registry.add(Box::new(SimFactory::new(world.clone())));
    Ok((registry, Some(world)))
}

#[cfg(test)]
mod tests {
    use lumitexel_protocol::{DeviceState, Event, LampStatus};

    use crate::fake;

    #[tokio::test]
    async fn emergency_stop_reaches_every_axis_and_lamp_while_one_hangs() {
        let (state, world, _dir) = fake::state(None);
        let rig = &state.rig;
        rig.device("lamp")
            .unwrap()
            .lamp()
            .unwrap()
            .lamp_set(true, 0.8)
            .await
            .unwrap();
        let turntable = rig.device("turntable").unwrap();
        turntable.axis().unwrap().start_move(2.0).await.unwrap();
        world.stall("arm");
        let response = rig.emergency_stop("test").await;
        world.release("arm");
        assert_eq!(response.stopped, ["lamp", "turntable"]);
        assert_eq!(response.errors.len(), 1);
        assert_eq!(response.errors[0].device, "arm");
        assert_eq!(
            response.errors[0].code,
            lumitexel_protocol::ErrorCode::Timeout
        );
        let lamp = rig
            .device("lamp")
            .unwrap()
            .lamp()
            .unwrap()
            .lamp_status()
            .await
            .unwrap();
        assert_eq!(
            lamp,
            LampStatus {
                on: false,
                intensity: 0.8
            },
            "off at the intensity it had, so switching on again restores it"
        );
        let status = turntable.axis().unwrap().axis_status().await.unwrap();
        assert!(!status.moving);
        assert!(
            status.position < 2.0,
            "stopped short of the target, at {}",
            status.position
        );
        assert_eq!(turntable.state(), DeviceState::Idle);
    }

    #[tokio::test]
    async fn emergency_stop_waits_at_most_two_seconds_for_a_hung_device() {
        let (state, world, _dir) = fake::state(None);
        let lamp = state.rig.device("lamp").unwrap();
        assert_eq!(lamp.timeout(), crate::config::rig::DEFAULT_AXIS_TIMEOUT);
        world.stall("lamp");
        let response = state.rig.emergency_stop("test").await;
        world.release("lamp");
        assert_eq!(response.stopped, ["arm", "turntable"]);
        assert_eq!(response.errors.len(), 1);
        let failure = &response.errors[0];
        assert_eq!(
            (failure.device.as_str(), failure.code.as_str()),
            ("lamp", "timeout")
        );
        assert!(
            failure.message.contains("within 2.0 s"),
            "{}",
            failure.message
        );
    }

    #[tokio::test]
    async fn the_emergency_stop_latches_until_reset_and_both_are_announced() {
        let (state, world, _dir) = fake::state(None);
        let mut events = state.events.subscribe();
        let arm = state.rig.device("arm").unwrap();
        state.rig.emergency_stop("test").await;
        let refused = crate::motion::move_to(arm, 0.5, true).await.unwrap_err();
        assert!(
            matches!(refused, crate::motion::MotionError::Estopped { .. }),
            "{refused:?}"
        );
        assert!(matches!(
            crate::motion::home(arm, true).await,
            Err(crate::motion::MotionError::Estopped { .. })
        ));
        assert!(world.knobs().moves_started.is_empty());
        assert!(state.rig.reset_estop());
        assert!(!state.rig.reset_estop(), "nothing left to release");
        assert_eq!(
            crate::motion::move_to(arm, 0.5, true)
                .await
                .unwrap()
                .position,
            0.5
        );
        let seen: Vec<Event> = std::iter::from_fn(|| events.try_recv().ok()).collect();
        let stops = seen
            .iter()
            .filter(|e| matches!(e, Event::EmergencyStop { .. }))
            .count();
        let resets = seen
            .iter()
            .filter(|e| matches!(e, Event::EmergencyStopReset))
            .count();
        assert_eq!((stops, resets), (1, 1));
    }

    #[tokio::test]
    async fn unknown_devices_are_named_with_the_known_ones() {
        let (state, _world, _dir) = fake::state(None);
        let err = state.rig.device("nope").err().unwrap().to_string();
        assert_eq!(
            err,
            "no device `nope`; devices: arm, camera, lamp, turntable"
        );
    }
}
