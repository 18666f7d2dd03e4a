//! Test-only devices (driver `fake`) with knobs to stall, panic or misreport, so the actor,
//! the API and storage can be tested without the simulator. Compiled only for tests.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use lumitexel_drivers::{
    AnyDevice, Axis, Camera, Device, DeviceError, DeviceErrorKind, DeviceInfo, DeviceSpec,
    DownloadedFile, DriverFactory, ExposureSettings, FaultInjection, Frame, FrameData, Lamp,
};
use lumitexel_protocol::{
    AxisCapabilities, AxisMotion, AxisStatus, CameraCapabilities, Capabilities, DeviceKind,
    FaultRequest, FrameSettings, LampCapabilities, LampStatus, PixelFormat,
};
use tokio::sync::broadcast;

use crate::api::AppState;
use crate::rig::Rig;
use crate::storage::Storage;

/// Frame size of the fake camera.
pub const WIDTH: u32 = 8;
pub const HEIGHT: u32 = 6;
pub const BLACK: f64 = 64.0;
pub const WHITE: f64 = 4095.0;
/// Sensor counts per unit radiance per second at ISO 100.
pub const GAIN: f64 = 4000.0;
/// How far the fake axis travels per status poll.
pub const STEP: f64 = 0.25;

/// The radiance the fake camera sees at pixel (x, y), channel c.
pub fn radiance(x: u32, y: u32, c: usize) -> f64 {
    0.05 * (1.0 + f64::from(x) + 2.0 * f64::from(y) + 3.0 * c as f64)
}

/// A rig of fake devices: camera `camera`, axes `turntable` (±2π) and `arm` (0..1), lamp `lamp`.
pub const FAKE_RIG_TOML: &str = r#"
[rig]
name = "fake rig"
[devices.camera]
kind = "camera"
driver = "fake"
timeout_s = 0.5
[devices.turntable]
kind = "axis"
driver = "fake"
min = -6.283185307179586
max = 6.283185307179586
timeout_s = 0.5
[devices.arm]
kind = "axis"
driver = "fake"
min = 0.0
max = 1.0
timeout_s = 0.5
[devices.lamp]
kind = "lamp"
driver = "fake"
[kinematics]
turntable = "turntable"
"#;

/// Knobs shared by the test and the fake devices.
#[derive(Default)]
pub struct Knobs {
    stalled: HashSet<String>,
    panic_next: HashSet<String>,
    /// Camera frames that still carry the previous exposure (a setting that did not take).
    pub stale_frames: u32,
    /// Camera read-backs that report a different exposure.
    pub wrong_read_back: u32,
    /// `start_move` calls per axis.
    pub moves_started: HashMap<String, u32>,
    /// Frames taken by the camera (lights and darks).
    pub frames_taken: u32,
    pub injected: Vec<(String, FaultRequest)>,
    /// Axis id → polls of a move after which it halts where it is (stopped by hand).
    pub halt_after: HashMap<String, u32>,
    /// With each camera frame, push this axis by this much (someone else moving the rig).
    pub nudge_on_frame: Option<(String, f64)>,
    /// Pushes not yet applied, by axis id.
    nudges: HashMap<String, f64>,
    /// Each light frame sees 10 % more radiance than the one before (a light drifting).
    pub drifting_light: bool,
    /// Each frame also comes as the camera's own file (`DSC_<sequence>.NEF`, a few bytes).
    pub original_files: bool,
    /// Light frames take their exposure time in real time, and end early when interrupted.
    pub real_time_exposures: bool,
    /// Commands now blocked by `stall`, by device id.
    blocked: HashMap<String, u32>,
}

/// Shared state of the fake devices.
#[derive(Default)]
pub struct FakeWorld {
    knobs: Mutex<Knobs>,
    wake: Condvar,
}

impl FakeWorld {
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    pub fn knobs(&self) -> MutexGuard<'_, Knobs> {
        crate::actor::lock(&self.knobs)
    }

    /// How many commands to `id` are blocked by `stall` now.
    pub fn blocked(&self, id: &str) -> u32 {
        self.knobs().blocked.get(id).copied().unwrap_or(0)
    }

    /// Every later command to `id` blocks until `release`.
    pub fn stall(&self, id: &str) {
        self.knobs().stalled.insert(id.into());
    }

    pub fn release(&self, id: &str) {
        self.knobs().stalled.remove(id);
        self.wake.notify_all();
    }

    /// The next command to `id` panics.
    pub fn panic_next(&self, id: &str) {
        self.knobs().panic_next.insert(id.into());
    }

    /// Called at the top of every fake command: block while stalled, panic when asked.
    fn enter(&self, id: &str) {
        let mut knobs = self.knobs();
        if knobs.stalled.contains(id) {
            *knobs.blocked.entry(id.into()).or_default() += 1;
            while knobs.stalled.contains(id) {
                let (guard, timeout) = self
                    .wake
                    .wait_timeout(knobs, Duration::from_secs(30))
                    .unwrap_or_else(|p| p.into_inner());
                knobs = guard;
                if timeout.timed_out() {
                    break;
                }
            }
            *knobs.blocked.entry(id.into()).or_default() -= 1;
        }
        if knobs.panic_next.remove(id) {
            drop(knobs);
            panic!("fake panic");
        }
    }
}

/// Opens `fake` devices sharing one `FakeWorld`.
pub struct FakeFactory(pub Arc<FakeWorld>);

impl DriverFactory for FakeFactory {
    fn name(&self) -> &str {
        "fake"
    }

    fn kinds(&self) -> &[DeviceKind] {
        &[DeviceKind::Camera, DeviceKind::Axis, DeviceKind::Lamp]
    }

    fn open(&self, spec: &DeviceSpec) -> Result<AnyDevice, DeviceError> {
        let number = |key: &str, default: f64| {
            spec.options
                .get(key)
                .and_then(|v| v.as_float())
                .unwrap_or(default)
        };
        Ok(match spec.kind {
            DeviceKind::Camera => {
                AnyDevice::Camera(Box::new(FakeCamera::new(&spec.id, self.0.clone())))
            }
            DeviceKind::Axis => AnyDevice::Axis(Box::new(fake_axis(
                &spec.id,
                self.0.clone(),
                number("min", -1.0),
                number("max", 1.0),
            ))),
            DeviceKind::Lamp => AnyDevice::Lamp(Box::new(FakeLamp {
                info: info(&spec.id, DeviceKind::Lamp),
                world: self.0.clone(),
                status: LampStatus {
                    on: false,
                    intensity: 1.0,
                },
            })),
        })
    }
}

fn info(id: &str, kind: DeviceKind) -> DeviceInfo {
    DeviceInfo {
        id: id.into(),
        kind,
        driver: "fake".into(),
        model: "fake".into(),
    }
}

/// An axis that travels `STEP` per status poll, deterministic and without time.
pub struct FakeAxis {
    info: DeviceInfo,
    world: Arc<FakeWorld>,
    limits: AxisCapabilities,
    position: f64,
    target: f64,
    homed: bool,
}

pub fn fake_axis(id: &str, world: Arc<FakeWorld>, min: f64, max: f64) -> FakeAxis {
    FakeAxis {
        info: info(id, DeviceKind::Axis),
        world,
        limits: AxisCapabilities {
            motion: AxisMotion::Rotary,
            min,
            max,
            max_speed: 1.0,
            acceleration: 2.0,
            homing: true,
            repeatability: 0.0,
            speed: None,
            controller: None,
        },
        position: 0.0,
        target: 0.0,
        homed: false,
    }
}

impl Device for FakeAxis {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }
    fn capabilities(&self) -> Capabilities {
        Capabilities::Axis(self.limits.clone())
    }
    fn as_fault_injection(&mut self) -> Option<&mut dyn FaultInjection> {
        Some(self)
    }
}

impl Axis for FakeAxis {
    fn start_move(&mut self, target: f64) -> Result<(), DeviceError> {
        self.world.enter(&self.info.id);
        lumitexel_drivers::axis::check_target(&self.info.id, &self.limits, target)?;
        *self
            .world
            .knobs()
            .moves_started
            .entry(self.info.id.clone())
            .or_default() += 1;
        self.target = target;
        Ok(())
    }
    fn status(&mut self) -> Result<AxisStatus, DeviceError> {
        self.world.enter(&self.info.id);
        {
            let mut knobs = self.world.knobs();
            if let Some(push) = knobs.nudges.remove(&self.info.id) {
                self.position += push;
                self.target += push;
            }
            if let Some(polls) = knobs.halt_after.get_mut(&self.info.id)
                && self.target != self.position
            {
                if *polls == 0 {
                    self.target = self.position;
                    knobs.halt_after.remove(&self.info.id);
                } else {
                    *polls -= 1;
                }
            }
        }
        let d = self.target - self.position;
        self.position = if d.abs() <= STEP {
            self.target
        } else {
            self.position + STEP * d.signum()
        };
        Ok(AxisStatus {
            position: self.position,
            target: Some(self.target),
            moving: self.position != self.target,
            homed: self.homed,
            fault: None,
        })
    }
    fn stop(&mut self) -> Result<(), DeviceError> {
        self.world.enter(&self.info.id);
        self.target = self.position;
        Ok(())
    }
    fn home(&mut self) -> Result<(), DeviceError> {
        self.world.enter(&self.info.id);
        self.target = 0.0;
        self.homed = true;
        Ok(())
    }
    fn limits(&self) -> AxisCapabilities {
        self.limits.clone()
    }
    fn set_speed(&mut self, speed: f64) -> Result<f64, DeviceError> {
        Ok(speed)
    }
}

impl FaultInjection for FakeAxis {
    fn inject(&mut self, fault: &FaultRequest) -> Result<(), DeviceError> {
        self.world
            .knobs()
            .injected
            .push((self.info.id.clone(), fault.clone()));
        Ok(())
    }
    fn clear_faults(&mut self) {
        self.world
            .knobs()
            .injected
            .retain(|(id, _)| id != &self.info.id);
    }
}

/// A lamp without fault injection.
pub struct FakeLamp {
    info: DeviceInfo,
    world: Arc<FakeWorld>,
    status: LampStatus,
}

impl Device for FakeLamp {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }
    fn capabilities(&self) -> Capabilities {
        Capabilities::Lamp(LampCapabilities {
            dimmable: true,
            intensity_w_sr: Some([10.0; 3]),
        })
    }
}

impl Lamp for FakeLamp {
    fn set(&mut self, on: bool, intensity: f64) -> Result<LampStatus, DeviceError> {
        self.world.enter(&self.info.id);
        self.status = LampStatus { on, intensity };
        Ok(self.status.clone())
    }
    fn status(&mut self) -> Result<LampStatus, DeviceError> {
        self.world.enter(&self.info.id);
        Ok(self.status.clone())
    }
}

/// A camera seeing `radiance`, with a linear sensor (`GAIN`, `BLACK`, `WHITE`) or an 8-bit curve.
pub struct FakeCamera {
    info: DeviceInfo,
    world: Arc<FakeWorld>,
    settings: Option<ExposureSettings>,
    previous: Option<ExposureSettings>,
    sequence: u64,
}

impl FakeCamera {
    pub fn new(id: &str, world: Arc<FakeWorld>) -> Self {
        Self {
            info: info(id, DeviceKind::Camera),
            world,
            settings: None,
            previous: None,
            sequence: 0,
        }
    }

    fn frame(&mut self, dark: bool) -> Result<Frame, DeviceError> {
        self.world.enter(&self.info.id);
        let mut settings = self.settings.ok_or_else(|| {
            DeviceError::new(
                DeviceErrorKind::Other,
                &self.info.id,
                "configure the camera first",
            )
        })?;
        let original = self.world.knobs().original_files.then(|| DownloadedFile {
            name: format!("DSC_{:04}.NEF", self.sequence + 1),
            data: format!("raw file {}", self.sequence + 1).into_bytes(),
        });
        let brightness = {
            let mut knobs = self.world.knobs();
            knobs.frames_taken += 1;
            if knobs.stale_frames > 0 {
                knobs.stale_frames -= 1;
                settings = self.previous.unwrap_or(settings);
            }
            if let Some((axis, push)) = knobs.nudge_on_frame.clone() {
                *knobs.nudges.entry(axis).or_default() += push;
            }
            if knobs.drifting_light {
                1.1f64.powi(knobs.frames_taken as i32)
            } else {
                1.0
            }
        };
        let scale = settings.exposure_s * f64::from(settings.iso) / 100.0;
        let mut raw = Vec::with_capacity((WIDTH * HEIGHT * 3) as usize);
        let mut truth = Vec::with_capacity(raw.capacity());
        for y in 0..HEIGHT {
            for x in 0..WIDTH {
                for c in 0..3 {
                    let l = if dark {
                        0.0
                    } else {
                        radiance(x, y, c) * brightness
                    };
                    truth.push(l as f32);
                    raw.push((BLACK + GAIN * l * scale).round().min(WHITE));
                }
            }
        }
        let (data, black, white) = match settings.format {
            PixelFormat::RawLinear => (
                FrameData::U16(raw.iter().map(|&v| v as u16).collect()),
                BLACK,
                WHITE,
            ),
            PixelFormat::Rgb8 => (
                FrameData::U8(
                    raw.iter()
                        .map(|&v| {
                            (255.0 * ((v - BLACK) / (WHITE - BLACK)).powf(1.0 / 2.2)).round() as u8
                        })
                        .collect(),
                ),
                0.0,
                255.0,
            ),
        };
        self.sequence += 1;
        Ok(Frame {
            width: WIDTH,
            height: HEIGHT,
            data,
            settings: FrameSettings {
                exposure_s: settings.exposure_s,
                iso: settings.iso,
                format: settings.format,
                bit_depth: if settings.format == PixelFormat::Rgb8 {
                    8
                } else {
                    12
                },
                black_level: black,
                white_level: white,
                temperature_c: Some(25.0),
                lens_capped: dark,
            },
            sequence: self.sequence,
            reference_radiance: (!dark).then_some(truth),
            original,
        })
    }
}

impl Device for FakeCamera {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }
    fn capabilities(&self) -> Capabilities {
        Capabilities::Camera(self.camera_capabilities())
    }
    fn as_fault_injection(&mut self) -> Option<&mut dyn FaultInjection> {
        Some(self)
    }
}

impl FaultInjection for FakeCamera {
    fn inject(&mut self, fault: &FaultRequest) -> Result<(), DeviceError> {
        self.world
            .knobs()
            .injected
            .push((self.info.id.clone(), fault.clone()));
        Ok(())
    }
    fn clear_faults(&mut self) {
        self.world
            .knobs()
            .injected
            .retain(|(id, _)| id != &self.info.id);
    }
}

impl Camera for FakeCamera {
    fn camera_capabilities(&self) -> CameraCapabilities {
        CameraCapabilities {
            width: WIDTH,
            height: HEIGHT,
            exposure_min_s: 1e-4,
            exposure_max_s: 30.0,
            exposure_steps_s: Vec::new(),
            bulb: true,
            iso_values: vec![100, 200, 400],
            formats: vec![PixelFormat::RawLinear, PixelFormat::Rgb8],
            bit_depth: 12,
            lens_cap: true,
            noise: None,
        }
    }
    fn configure(&mut self, settings: &ExposureSettings) -> Result<FrameSettings, DeviceError> {
        self.world.enter(&self.info.id);
        self.previous = self.settings.or(Some(*settings));
        self.settings = Some(*settings);
        let mut exposure_s = settings.exposure_s;
        {
            let mut knobs = self.world.knobs();
            if knobs.wrong_read_back > 0 {
                knobs.wrong_read_back -= 1;
                exposure_s *= 2.0;
            }
        }
        Ok(FrameSettings {
            exposure_s,
            iso: settings.iso,
            format: settings.format,
            bit_depth: 12,
            black_level: BLACK,
            white_level: WHITE,
            temperature_c: None,
            lens_capped: false,
        })
    }
    fn capture(&mut self) -> Result<Frame, DeviceError> {
        self.frame(false)
    }
    fn capture_interruptible(
        &mut self,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<Frame, DeviceError> {
        if self.world.knobs().real_time_exposures {
            let open =
                std::time::Duration::from_secs_f64(self.settings.map_or(0.0, |s| s.exposure_s));
            let start = std::time::Instant::now();
            while start.elapsed() < open {
                if interrupted() {
                    return Err(DeviceError::new(
                        DeviceErrorKind::Cancelled,
                        &self.info.id,
                        "exposure ended early",
                    ));
                }
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
        }
        self.frame(false)
    }
    fn capture_dark(&mut self) -> Result<Frame, DeviceError> {
        self.frame(true)
    }
}

/// An API state over the fake rig with its data in a fresh temporary folder.
pub fn state(token: Option<&str>) -> (AppState, Arc<FakeWorld>, tempfile::TempDir) {
    state_of(FAKE_RIG_TOML, token)
}

/// An API state over a rig of fake devices described by `toml`.
pub fn state_of(toml: &str, token: Option<&str>) -> (AppState, Arc<FakeWorld>, tempfile::TempDir) {
    let world = FakeWorld::new();
    let config = crate::config::parse(toml, "fake rig").unwrap();
    let mut registry = lumitexel_drivers::Registry::default();
    registry.add(Box::new(FakeFactory(world.clone())));
    let (events, _) = broadcast::channel(256);
    let rig = Rig::open(&config, registry, events).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let storage = Storage::open(dir.path()).unwrap();
    (
        AppState::new(Arc::new(rig), Arc::new(storage), token.map(str::to_string)),
        world,
        dir,
    )
}

/// A small simulated rig (empty turntable, black felt): camera `camera` (32×24, 14-bit, ISO 100
/// and 1600), axis `turntable`, lamp `lamp`; 0.5 s timeouts.
pub const SIM_RIG_TOML: &str = r#"
[rig]
name = "small simulated rig"
[simulation]
object = "none"
seed = 7
[devices.camera]
kind = "camera"
driver = "sim"
width = 32
height = 24
iso_values = [100, 1600]
timeout_s = 0.5
[devices.turntable]
kind = "axis"
driver = "sim"
joint = "turntable"
timeout_s = 0.5
[devices.lamp]
kind = "lamp"
driver = "sim"
timeout_s = 0.5
"#;

/// An API state over `SIM_RIG_TOML` opened as `lumitexel serve` opens it, data in a temporary folder.
pub fn sim_state() -> (AppState, tempfile::TempDir) {
    let config = crate::config::parse(SIM_RIG_TOML, "small simulated rig").unwrap();
    let (events, _) = broadcast::channel(256);
    let rig = Rig::open_configured(&config, events).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let storage = Storage::open(dir.path()).unwrap();
    (AppState::new(Arc::new(rig), Arc::new(storage), None), dir)
}
