//! The fixed set of commands a device handle offers, by kind (`CameraCommands`, `AxisCommands`,
//! `LampCommands`: a move needs axis commands, taken once from a handle of that kind, so no
//! move reaches a camera by accident); nothing outside the actor runs a closure on a device. Starting a move, homing, switching a lamp on and exposing check the rig's
//! e-stop latch on the device thread, so an e-stop sent before the command reached the device
//! always wins, and no caller (API, capture, conform, session) can forget the check.

use std::sync::atomic::Ordering;
use std::time::Duration;

use lumitexel_drivers::{Axis, DeviceError, DeviceErrorKind, ExposureSettings, Frame};
use lumitexel_protocol::{
    AxisStatus, DeviceKind, DeviceState, DeviceStatus, FaultRequest, FrameSettings, LampStatus,
};

use super::{DeviceHandle, on_axis, on_lamp};
use crate::latch::LATCHED_MESSAGE;

/// Why a command that starts motion or light did not run.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    #[error("device `{device}`: {LATCHED_MESSAGE}")]
    Estopped { device: String },
    #[error(transparent)]
    Device(#[from] DeviceError),
}

fn no_fault_injection(id: &str) -> DeviceError {
    DeviceError::unsupported(
        id,
        "this device has no fault injection (only simulated devices and emulators do)",
    )
}

/// Which exposure a camera takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exposure {
    /// An ordinary frame (also a dark taken with the lens capped by hand).
    Light,
    /// A dark frame with the camera's own shutter or cover closed.
    Dark,
}

impl DeviceHandle {
    /// Ask the device whether it answers.
    pub async fn ping(&self) -> Result<(), DeviceError> {
        self.call("ping", self.timeout, |d| d.ping()).await
    }

    /// Inject a fault into a simulated device; `Unsupported` for real ones.
    pub async fn inject_fault(&self, fault: FaultRequest) -> Result<(), DeviceError> {
        self.injected.store(true, Ordering::SeqCst);
        let id = self.info.id.clone();
        self.call("inject_fault", self.timeout, move |d| {
            match d.as_fault_injection() {
                Some(faults) => faults.inject(&fault),
                None => Err(no_fault_injection(&id)),
            }
        })
        .await
    }

    /// Clear injected faults: first without the device thread, which a stall may hold (ending
    /// the stall), then on it, even if late.
    pub async fn clear_faults(&self) -> Result<(), DeviceError> {
        // The device's own clearer reaches it even when a stand-in now answers for it (it was
        // unplugged); the stand-in's refusal then means nothing.
        let cleared_now = self.clear_faults_now();
        let id = self.info.id.clone();
        let cleared = self
            .call_even_late("clear_faults", self.timeout, move |d| {
                match d.as_fault_injection() {
                    Some(faults) => {
                        faults.clear_faults();
                        Ok(())
                    }
                    None => Err(no_fault_injection(&id)),
                }
            })
            .await;
        let cleared = match cleared {
            Err(e) if cleared_now && e.kind == DeviceErrorKind::Unsupported => Ok(()),
            other => other,
        };
        if cleared.is_ok() {
            self.injected.store(false, Ordering::SeqCst);
        }
        cleared
    }

    /// This device's camera commands; `Unsupported` when it is not a camera.
    pub fn camera(&self) -> Result<CameraCommands<'_>, DeviceError> {
        self.of_kind(DeviceKind::Camera).map(CameraCommands)
    }

    /// This device's axis commands; `Unsupported` when it is not an axis.
    pub fn axis(&self) -> Result<AxisCommands<'_>, DeviceError> {
        self.of_kind(DeviceKind::Axis).map(AxisCommands)
    }

    /// This device's lamp commands; `Unsupported` when it is not a lamp.
    pub fn lamp(&self) -> Result<LampCommands<'_>, DeviceError> {
        self.of_kind(DeviceKind::Lamp).map(LampCommands)
    }

    /// This device's commands, by its kind.
    pub fn commands(&self) -> Commands<'_> {
        match self.info.kind {
            DeviceKind::Camera => Commands::Camera(CameraCommands(self)),
            DeviceKind::Axis => Commands::Axis(AxisCommands(self)),
            DeviceKind::Lamp => Commands::Lamp(LampCommands(self)),
        }
    }

    fn of_kind(&self, kind: DeviceKind) -> Result<&Self, DeviceError> {
        if self.info.kind == kind {
            Ok(self)
        } else {
            Err(DeviceError::unsupported(
                &self.info.id,
                format!("this is {}, not {}", article(self.info.kind), article(kind)),
            ))
        }
    }
}

fn article(kind: DeviceKind) -> &'static str {
    match kind {
        DeviceKind::Camera => "a camera",
        DeviceKind::Axis => "an axis",
        DeviceKind::Lamp => "a lamp",
    }
}

/// A device's commands by its kind.
pub enum Commands<'a> {
    Camera(CameraCommands<'a>),
    Axis(AxisCommands<'a>),
    Lamp(LampCommands<'a>),
}

/// A camera's commands: exposing checks the e-stop latch on the device thread.
#[derive(Clone, Copy)]
pub struct CameraCommands<'a>(&'a DeviceHandle);

/// An axis's commands: starting a move or homing checks the e-stop latch on the device thread.
/// Only an axis has them; a handle of unknown kind moves nothing:
///
/// ```compile_fail
/// async fn nudge(device: &lumitexel_daemon::actor::DeviceHandle) {
///     let _ = device.start_move(1.0).await;
/// }
/// ```
///
/// ```no_run
/// async fn nudge(device: &lumitexel_daemon::actor::DeviceHandle) {
///     if let Ok(axis) = device.axis() {
///         let _ = axis.start_move(1.0).await;
///     }
/// }
/// ```
#[derive(Clone, Copy)]
pub struct AxisCommands<'a>(&'a DeviceHandle);

/// A lamp's commands: switching on checks the e-stop latch on the device thread.
#[derive(Clone, Copy)]
pub struct LampCommands<'a>(&'a DeviceHandle);

macro_rules! derefs_to_the_handle {
    ($($ty:ident),*) => {$(
        impl std::ops::Deref for $ty<'_> {
            type Target = DeviceHandle;
            fn deref(&self) -> &DeviceHandle {
                self.0
            }
        }
    )*};
}
derefs_to_the_handle!(CameraCommands, AxisCommands, LampCommands);

impl AxisCommands<'_> {
    /// Start a move to `target` unless the e-stop is latched.
    pub async fn start_move(&self, target: f64) -> Result<(), CommandError> {
        self.start_axis("start_move", move |axis| axis.start_move(target))
            .await
    }

    /// Start homing unless the e-stop is latched.
    pub async fn start_home(&self) -> Result<(), CommandError> {
        self.start_axis("home", |axis| axis.home()).await
    }

    /// Tell the axis to stop (always allowed).
    pub async fn stop_axis(&self) -> Result<(), DeviceError> {
        self.with_axis("stop", |axis| axis.stop()).await
    }

    /// Poll the axis and record what it reports (moving or idle).
    pub async fn axis_status(&self) -> Result<AxisStatus, DeviceError> {
        let status = self.with_axis("status", |axis| axis.status()).await?;
        self.observe_axis(&status);
        Ok(status)
    }

    /// Stop the axis within `timeout`, even if the command reaches a hung device late, and
    /// read where it is; for the e-stop.
    pub async fn stop_axis_now(&self, timeout: Duration) -> Result<AxisStatus, DeviceError> {
        let command = "stop";
        let status = self
            .call_even_late(
                command,
                timeout,
                on_axis(&self.info.id, command, |axis| {
                    axis.stop()?;
                    axis.status()
                }),
            )
            .await?;
        self.observe_axis(&status);
        Ok(status)
    }

    /// Start a move or homing (`f`) unless the e-stop is latched, checked on the device thread;
    /// an e-stop that trips while the driver call runs stops the axis again before answering.
    async fn start_axis(
        &self,
        command: &'static str,
        f: impl FnOnce(&mut dyn Axis) -> Result<(), DeviceError> + Send + 'static,
    ) -> Result<(), CommandError> {
        let latch = self.latch.clone();
        let started = self
            .with_axis(command, move |axis| {
                let trips = latch.trips();
                if latch.is_latched() {
                    return Ok(false);
                }
                f(axis)?;
                if latch.trips() != trips {
                    axis.stop()?;
                    return Ok(false);
                }
                Ok(true)
            })
            .await?;
        if started {
            Ok(())
        } else {
            Err(CommandError::Estopped {
                device: self.info.id.clone(),
            })
        }
    }
}

impl CameraCommands<'_> {
    /// Set the camera's exposure and read back what it took.
    pub async fn configure(
        &self,
        settings: ExposureSettings,
    ) -> Result<FrameSettings, DeviceError> {
        self.with_camera("configure", self.timeout, move |camera| {
            camera.configure(&settings)
        })
        .await
    }

    /// Take one frame within `timeout` unless the e-stop is latched (checked on the device
    /// thread); an e-stop during the exposure ends it where the driver can (a bulb exposure)
    /// and the frame is refused.
    pub async fn expose(
        &self,
        exposure: Exposure,
        timeout: Duration,
    ) -> Result<Frame, CommandError> {
        let latch = self.latch.clone();
        let command = match exposure {
            Exposure::Light => "capture",
            Exposure::Dark => "capture_dark",
        };
        let frame = self
            .with_camera(command, timeout, move |camera| {
                // The count first: a trip between the two reads is then seen afterwards.
                let trips = latch.trips();
                if latch.is_latched() {
                    return Ok(None);
                }
                let interrupted = || latch.trips() != trips;
                let frame = match exposure {
                    Exposure::Light => camera.capture_interruptible(&interrupted),
                    Exposure::Dark => camera.capture_dark(),
                };
                // An e-stop during the exposure: whatever the driver made of it is refused.
                if interrupted() {
                    return Ok(None);
                }
                frame.map(Some)
            })
            .await?;
        frame.ok_or_else(|| CommandError::Estopped {
            device: self.info.id.clone(),
        })
    }
}

impl LampCommands<'_> {
    /// Poll the lamp and record what it reports.
    pub async fn lamp_status(&self) -> Result<LampStatus, DeviceError> {
        let status = self.with_lamp("status", |lamp| lamp.status()).await?;
        self.observe(DeviceState::Idle, Some(DeviceStatus::Lamp(status.clone())));
        Ok(status)
    }

    /// Switch the lamp and record what it reports back; switching on is refused while the
    /// e-stop is latched (checked on the device thread).
    pub async fn lamp_set(&self, on: bool, intensity: f64) -> Result<LampStatus, CommandError> {
        let latch = self.latch.clone();
        let command = "set";
        let timeout = self.timeout + self.operator_wait.unwrap_or_default();
        let status = self
            .call(
                command,
                timeout,
                on_lamp(&self.info.id, command, move |lamp| {
                    let trips = latch.trips();
                    if on && latch.is_latched() {
                        return Ok(None);
                    }
                    let status = lamp.set(on, intensity)?;
                    if on && latch.trips() != trips {
                        lamp.set(false, intensity)?;
                        return Ok(None);
                    }
                    Ok(Some(status))
                }),
            )
            .await?;
        let status = status.ok_or_else(|| CommandError::Estopped {
            device: self.info.id.clone(),
        })?;
        self.observe(DeviceState::Idle, Some(DeviceStatus::Lamp(status.clone())));
        Ok(status)
    }

    /// Switch the lamp off at its last intensity within `timeout`, even if the command reaches
    /// a hung device late; for the e-stop.
    pub async fn lamp_off_now(&self, timeout: Duration) -> Result<LampStatus, DeviceError> {
        let command = "set";
        let status = self
            .call_even_late(
                command,
                timeout,
                on_lamp(&self.info.id, command, |lamp| {
                    let intensity = lamp.status().map_or(1.0, |s| s.intensity);
                    lamp.set(false, intensity)
                }),
            )
            .await?;
        self.observe(DeviceState::Idle, Some(DeviceStatus::Lamp(status.clone())));
        Ok(status)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actor::tests::{handle, lamp_and_axis};
    use crate::fake::FakeWorld;
    use lumitexel_drivers::DeviceErrorKind;

    /// A 5 s exposure on a camera that can end one early: the e-stop 100 ms into it ends it
    /// within a few polls, refused as `estopped`, and no frame is counted.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn an_estop_ends_a_long_exposure_where_the_driver_can() {
        use crate::fake::FakeFactory;
        use lumitexel_drivers::{DeviceSpec, DriverFactory};
        use lumitexel_protocol::PixelFormat;
        let world = FakeWorld::new();
        world.knobs().real_time_exposures = true;
        let spec = DeviceSpec {
            id: "camera".into(),
            kind: DeviceKind::Camera,
            driver: "fake".into(),
            options: toml::Table::new(),
        };
        let device = FakeFactory(world.clone()).open(&spec).unwrap();
        let (events, _rx) = tokio::sync::broadcast::channel(16);
        let latch = std::sync::Arc::new(crate::latch::EstopLatch::new());
        let camera =
            DeviceHandle::spawn(device, Duration::from_secs(2), events, latch.clone()).unwrap();
        let settings = ExposureSettings {
            exposure_s: 5.0,
            iso: 100,
            format: PixelFormat::RawLinear,
        };
        camera.camera().unwrap().configure(settings).await.unwrap();
        let trip = tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(100)).await;
            latch.trip();
        });
        let started = std::time::Instant::now();
        let refused = camera
            .camera()
            .unwrap()
            .expose(Exposure::Light, Duration::from_secs(10))
            .await
            .unwrap_err();
        trip.await.unwrap();
        assert!(
            matches!(refused, CommandError::Estopped { .. }),
            "{refused:?}"
        );
        assert!(
            started.elapsed() < Duration::from_secs(1),
            "the exposure ran {:?} after the e-stop",
            started.elapsed()
        );
        assert_eq!(world.knobs().frames_taken, 0);
    }

    #[tokio::test]
    async fn a_latched_estop_refuses_moves_and_lamp_on_until_reset() {
        let world = FakeWorld::new();
        let (lamp, axis, _rx) = lamp_and_axis(&world);
        axis.latch().trip();
        let refused = axis
            .axis()
            .unwrap()
            .start_axis("start_move", |a| a.start_move(0.5))
            .await
            .unwrap_err();
        assert!(
            matches!(&refused, CommandError::Estopped { device } if device == "arm"),
            "{refused:?}"
        );
        assert_eq!(
            refused.to_string(),
            "device `arm`: emergency stop is latched; POST /api/v1/estop/reset to release"
        );
        assert!(matches!(
            lamp.lamp().unwrap().lamp_set(true, 1.0).await,
            Err(CommandError::Estopped { .. })
        ));
        assert!(
            !lamp.lamp().unwrap().lamp_set(false, 1.0).await.unwrap().on,
            "off is always allowed"
        );
        assert!(world.knobs().moves_started.is_empty());
        assert_eq!(axis.state(), DeviceState::Idle, "a refusal is no fault");
        axis.latch().reset();
        axis.axis()
            .unwrap()
            .start_axis("start_move", |a| a.start_move(0.5))
            .await
            .unwrap();
        assert!(lamp.lamp().unwrap().lamp_set(true, 1.0).await.unwrap().on);
    }

    #[tokio::test]
    async fn an_estop_while_a_move_is_being_started_stops_the_axis_again() {
        let world = FakeWorld::new();
        let (_lamp, axis, _rx) = lamp_and_axis(&world);
        world.stall("arm");
        let starting = tokio::spawn({
            let axis = axis.clone();
            async move {
                axis.axis()
                    .unwrap()
                    .start_axis("start_move", |a| a.start_move(0.75))
                    .await
            }
        });
        // The job passed the latch check and is inside the driver's start_move.
        while world.blocked("arm") == 0 {
            tokio::task::yield_now().await;
        }
        axis.latch().trip();
        world.release("arm");
        assert!(matches!(
            starting.await.unwrap(),
            Err(CommandError::Estopped { .. })
        ));
        let status = axis.axis().unwrap().axis_status().await.unwrap();
        assert_eq!(status.target, Some(status.position), "stopped again");
        assert!(!status.moving);
    }

    #[tokio::test]
    async fn an_urgent_stop_still_runs_when_a_hung_device_answers_late() {
        let world = FakeWorld::new();
        let (axis, _rx) = handle(&world, Duration::from_millis(100));
        axis.with_axis("start_move", |a| a.start_move(1.0))
            .await
            .unwrap();
        axis.axis().unwrap().axis_status().await.unwrap();
        world.stall("arm");
        // A poll hangs on the device thread; the stop queues behind it and its caller gives up.
        assert!(axis.axis().unwrap().axis_status().await.is_err());
        let err = axis
            .axis()
            .unwrap()
            .stop_axis_now(Duration::from_millis(100))
            .await
            .unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Timeout);
        world.release("arm");
        let status = axis.axis().unwrap().axis_status().await.unwrap();
        assert!(
            !status.moving && status.position < 1.0,
            "the stop ran once the device answered: {status:?}"
        );
    }

    #[tokio::test]
    async fn failures_of_injected_faults_are_logged_as_expected_not_as_warnings() {
        use crate::api::test_support::LogRecording;
        use lumitexel_protocol::FaultKind;
        let world = FakeWorld::new();
        let (axis, _rx) = handle(&world, Duration::from_millis(100));
        let log = LogRecording::start();
        axis.inject_fault(FaultRequest {
            fault: FaultKind::Timeout,
            count: Some(1),
            duration_s: None,
        })
        .await
        .unwrap();
        // The fake axis only records the injection; a stall stands in for its effect.
        world.stall("arm");
        assert_eq!(
            axis.axis().unwrap().axis_status().await.unwrap_err().kind,
            DeviceErrorKind::Timeout
        );
        world.release("arm");
        let lines = log.lines();
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with("INFO") && l.contains("expected, an injected fault")),
            "{lines:#?}"
        );
        assert!(!lines.iter().any(|l| l.starts_with("WARN")), "{lines:#?}");
        axis.clear_faults().await.unwrap();
        world.stall("arm");
        assert!(axis.axis().unwrap().axis_status().await.is_err());
        world.release("arm");
        assert!(
            log.lines()
                .iter()
                .any(|l| l.starts_with("WARN") && l.contains("arm")),
            "a real failure still warns: {:#?}",
            log.lines()
        );
    }
}
