//! The simulated camera: renders the world from its true pose, then exposes the radiance on the
//! simulated sensor. No simulated time passes during an exposure; the frame sees the world at
//! the instant `capture` is called.
//!
//! Options (defaults): `width` (1024), `height` (768), `fov_deg` (horizontal, 30), `bit_depth`
//! (14, or 12), `iso_values` ([100, 200, 400, 800, 1600]), `exposure_min_s` (1/8000),
//! `exposure_max_s` (30), `exposure_steps` ("continuous", or "third_stops": 2^(k/3) s up to
//! 30 s, longer times in bulb mode), `bulb` (true), `supersampling` (1: samples per pixel along
//! each axis), `seed` (the world's), `temperature_c` (25), `faults` (see `faults`), `lens_cap`
//! (true: the camera covers its own lens for darks; false: like a DSLR it cannot, and a frame
//! is dark only while the world's lens cap is on, see `World::cover_lens`).
//! The camera starts at 1/60 s (snapped into range), ISO = the first of `iso_values`, RAW.

use std::sync::Arc;

use lumitexel_core::camera::Intrinsics;
use lumitexel_core::light::psf::{HighlightRendering, render_highlights};
use lumitexel_core::linear_image::LinearImage;
use lumitexel_core::render::props::{Prop, STEEL_REFLECTANCE};
use lumitexel_core::render::renderer::{RenderOptions, render};
use lumitexel_core::render::scene::PointLight;
use lumitexel_drivers::{
    Camera, Device, DeviceError, DeviceInfo, ExposureSettings, FaultInjection, Frame,
};
use lumitexel_protocol::{
    CameraCapabilities, Capabilities, DeviceKind, FrameSettings, PixelFormat, SensorNoiseModel,
};
use toml::Table;

use crate::config::{OptionError, Options};
use crate::faults::{FaultConfig, FaultHandle, corrupt_frame};
use crate::sensor::{READ_NOISE_E, SENSITIVITY, Sensor, SensorConfig};
use crate::world::{SharedWorld, lock};

/// Longest timed (non-bulb) exposure step of `third_stops` cameras, seconds.
pub const LONGEST_STEP_S: f64 = 30.0;

/// Lens blur of highlights, standard deviation in pixels.
const LENS_BLUR_PX: f64 = 0.8;
/// Fine samples per pixel along each axis inside highlights.
const HIGHLIGHT_SAMPLES: u32 = 16;
/// Share of a mirrored emitter's radiance above which a pixel is part of its highlight.
const HIGHLIGHT_FRACTION: f64 = 0.02;

/// The dimmest radiance a mirror sphere shows of the lamps that are on (W m⁻² sr⁻¹).
fn mirrored_radiance(lights: &[PointLight]) -> f64 {
    lights
        .iter()
        .map(|l| {
            let mean = l.intensity.iter().sum::<f64>() / 3.0;
            STEEL_REFLECTANCE * mean / (std::f64::consts::PI * l.radius * l.radius)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Which exposure times the camera accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExposureSteps {
    /// Any time in range.
    Continuous,
    /// Powers 2^(k/3) s (snapped to the nearest in stops); bulb beyond the longest step.
    ThirdStops,
}

/// A simulated camera's options.
#[derive(Debug, Clone, PartialEq)]
pub struct SimCameraConfig {
    pub width: u32,
    pub height: u32,
    pub fov_deg: f64,
    pub bit_depth: u32,
    pub iso_values: Vec<u32>,
    pub exposure_min_s: f64,
    pub exposure_max_s: f64,
    pub exposure_steps: ExposureSteps,
    pub bulb: bool,
    pub supersampling: u32,
    pub seed: Option<u64>,
    pub temperature_c: f64,
    pub faults: FaultConfig,
    /// The camera takes darks by itself (a shutter or cap it closes).
    pub lens_cap: bool,
}

impl SimCameraConfig {
    pub fn from_options(options: &Table) -> Result<Self, OptionError> {
        let mut o = Options::new(options, "sim camera options");
        let width = o.u32("width", 1024)?;
        let height = o.u32("height", 768)?;
        for (key, value) in [("width", width), ("height", height)] {
            if !(1..=16384).contains(&value) {
                return Err(o.invalid(key, format!("{value} outside 1..=16384 pixels")));
            }
        }
        let fov_deg = o.f64("fov_deg", 30.0)?;
        if !(fov_deg > 0.0 && fov_deg < 170.0) {
            return Err(o.invalid("fov_deg", format!("{fov_deg}° outside (0, 170)")));
        }
        let bit_depth = o.u32("bit_depth", 14)?;
        if bit_depth != 12 && bit_depth != 14 {
            return Err(o.invalid(
                "bit_depth",
                format!("{bit_depth} not supported; use 12 or 14"),
            ));
        }
        let iso_values = o.u32_list("iso_values", &[100, 200, 400, 800, 1600])?;
        if iso_values.is_empty() || iso_values.contains(&0) {
            return Err(o.invalid("iso_values", "needs at least one ISO value, all positive"));
        }
        let exposure_min_s = o.positive_f64("exposure_min_s", 1.0 / 8000.0)?;
        let exposure_max_s = o.positive_f64("exposure_max_s", 30.0)?;
        if exposure_max_s < exposure_min_s {
            return Err(o.invalid(
                "exposure_max_s",
                format!("{exposure_max_s} s is below exposure_min_s"),
            ));
        }
        let exposure_steps = match o.opt_str("exposure_steps")?.unwrap_or("continuous") {
            "continuous" => ExposureSteps::Continuous,
            "third_stops" => ExposureSteps::ThirdStops,
            other => {
                return Err(o.invalid(
                    "exposure_steps",
                    format!("`{other}`: use continuous or third_stops"),
                ));
            }
        };
        let bulb = o.bool("bulb", true)?;
        let supersampling = o.u32("supersampling", 1)?;
        if !(1..=8).contains(&supersampling) {
            return Err(o.invalid("supersampling", format!("{supersampling} outside 1..=8")));
        }
        let seed = o.opt_u64("seed")?;
        let temperature_c = o.f64("temperature_c", 25.0)?;
        let faults = FaultConfig::from_table(o.table("faults")?, "faults of a sim camera")?;
        let lens_cap = o.bool("lens_cap", true)?;
        o.finish()?;
        let config = Self {
            width,
            height,
            fov_deg,
            bit_depth,
            iso_values,
            exposure_min_s,
            exposure_max_s,
            exposure_steps,
            bulb,
            supersampling,
            seed,
            temperature_c,
            faults,
            lens_cap,
        };
        if config.exposure_steps == ExposureSteps::ThirdStops
            && config.exposure_steps_s().is_empty()
        {
            return Err(OptionError::Invalid {
                key: "exposure_steps".to_owned(),
                context: "sim camera options".to_owned(),
                message: "no third-stop time lies between exposure_min_s and exposure_max_s"
                    .to_owned(),
            });
        }
        Ok(config)
    }

    /// Centred principal point, square pixels, no distortion, horizontal field of view `fov_deg`.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_fov(self.width, self.height, self.fov_deg.to_radians())
    }

    /// Longest time the camera takes: `exposure_max_s`, or with steps and no bulb the longest
    /// step.
    pub fn longest_exposure_s(&self) -> f64 {
        match self.exposure_steps {
            ExposureSteps::ThirdStops if !self.bulb => self
                .exposure_steps_s()
                .last()
                .copied()
                .unwrap_or(self.exposure_max_s),
            _ => self.exposure_max_s,
        }
    }

    /// The timed exposure steps, seconds (empty when continuous).
    pub fn exposure_steps_s(&self) -> Vec<f64> {
        if self.exposure_steps == ExposureSteps::Continuous {
            return Vec::new();
        }
        let top = self.exposure_max_s.min(LONGEST_STEP_S);
        let first = (3.0 * self.exposure_min_s.log2() - 1e-9).ceil() as i32;
        let last = (3.0 * top.log2() + 1e-9).floor() as i32;
        (first..=last)
            .map(|k| 2f64.powf(f64::from(k) / 3.0))
            .collect()
    }

    /// The time the camera really uses for a requested time already in range.
    pub fn snap_exposure(&self, exposure_s: f64) -> f64 {
        let steps = self.exposure_steps_s();
        match steps.last() {
            None => exposure_s,
            Some(&longest) if self.bulb && exposure_s > longest => exposure_s,
            Some(_) => steps
                .iter()
                .copied()
                .min_by(|a, b| {
                    (a.log2() - exposure_s.log2())
                        .abs()
                        .total_cmp(&(b.log2() - exposure_s.log2()).abs())
                })
                .unwrap_or(exposure_s),
        }
    }
}

/// A camera looking at the shared world.
pub struct SimCamera {
    info: DeviceInfo,
    config: SimCameraConfig,
    sensor: Sensor,
    world: SharedWorld,
    faults: FaultHandle,
    /// Settings really in effect.
    applied: ExposureSettings,
    sequence: u64,
    /// The last radiance render and the rig state it shows: frames of a bracket reuse it.
    last_render: Option<(RenderKey, Arc<LinearImage>)>,
}

/// What a render depends on that can change between frames (object and props are fixed).
#[derive(Debug, Clone, PartialEq)]
struct RenderKey {
    camera: lumitexel_core::camera::Camera,
    lights: Vec<lumitexel_core::render::scene::PointLight>,
    object_to_world: nalgebra::Isometry3<f64>,
}

impl SimCamera {
    /// Open camera `id` on `world` with its options.
    pub fn open(id: &str, options: &Table, world: SharedWorld) -> Result<Self, DeviceError> {
        let config = SimCameraConfig::from_options(options).map_err(|e| e.into_device_error(id))?;
        let seed = config.seed.unwrap_or_else(|| lock(&world).seed());
        let sensor = Sensor::new(SensorConfig {
            width: config.width,
            height: config.height,
            bit_depth: config.bit_depth,
            seed,
            temperature_c: config.temperature_c,
        })
        .map_err(|e| DeviceError::out_of_range(id, e.to_string()).with_source(e))?;
        let exposure = config.snap_exposure(
            (1.0 / 60.0f64).clamp(config.exposure_min_s, config.longest_exposure_s()),
        );
        let applied = ExposureSettings {
            exposure_s: exposure,
            iso: config.iso_values[0],
            format: PixelFormat::RawLinear,
        };
        let info = DeviceInfo {
            id: id.to_owned(),
            kind: DeviceKind::Camera,
            driver: "sim".to_owned(),
            model: format!(
                "lumitexel simulated camera {}×{} {}-bit",
                config.width, config.height, config.bit_depth
            ),
        };
        let faults = FaultHandle::new(DeviceKind::Camera, config.faults.clone());
        Ok(Self {
            info,
            config,
            sensor,
            world,
            faults,
            applied,
            sequence: 0,
            last_render: None,
        })
    }

    pub fn config(&self) -> &SimCameraConfig {
        &self.config
    }

    pub fn sensor(&self) -> &Sensor {
        &self.sensor
    }

    /// The settings really in effect (which a stale exposure makes differ from the read-back).
    pub fn applied_settings(&self) -> ExposureSettings {
        self.applied
    }

    /// The handle tests inject faults through.
    pub fn fault_handle(&self) -> FaultHandle {
        self.faults.clone()
    }

    fn settings_of(&self, settings: &ExposureSettings) -> FrameSettings {
        let raw = settings.format == PixelFormat::RawLinear;
        FrameSettings {
            exposure_s: settings.exposure_s,
            iso: settings.iso,
            format: settings.format,
            bit_depth: if raw { self.config.bit_depth } else { 8 },
            black_level: if raw { self.sensor.black_level() } else { 0.0 },
            white_level: if raw {
                self.sensor.white_level()
            } else {
                255.0
            },
            temperature_c: Some(self.config.temperature_c),
            lens_capped: false,
        }
    }

    /// Radiance the sensor sees now, rendered only when the rig moved since the last frame.
    fn radiance(&mut self) -> Arc<LinearImage> {
        let intrinsics = self.config.intrinsics();
        let (scene, key) = {
            let world = lock(&self.world);
            let key = RenderKey {
                camera: world.camera(&intrinsics),
                lights: world.lights(),
                object_to_world: world.object_to_world(),
            };
            (world.scene(), key)
        };
        if let Some((cached, image)) = &self.last_render
            && *cached == key
        {
            return image.clone();
        }
        let image = Arc::new(if scene.props.iter().any(Prop::is_mirror) {
            // Lamps seen in mirror spheres are sub-pixel: rendered as a lens blurs them.
            let how = HighlightRendering {
                samples_per_axis: self.config.supersampling,
                bright: HIGHLIGHT_FRACTION * mirrored_radiance(&key.lights),
                sigma_px: LENS_BLUR_PX,
                fine: HIGHLIGHT_SAMPLES,
            };
            render_highlights(&scene, &key.camera, &key.lights, &how)
        } else {
            let options = RenderOptions {
                shadows: true,
                samples_per_axis: self.config.supersampling,
            };
            render(&scene, &key.camera, &key.lights, &options)
        });
        self.last_render = Some((key, image.clone()));
        image
    }

    /// Expose `radiance` (None: lens capped), number and maybe corrupt the frame.
    fn expose(&mut self, radiance: Option<&LinearImage>) -> Result<Frame, DeviceError> {
        let mut frame = self
            .sensor
            .expose(radiance, &self.applied, self.sequence)
            .map_err(|e| {
                DeviceError::new(
                    lumitexel_drivers::DeviceErrorKind::Other,
                    &self.info.id,
                    e.to_string(),
                )
            })?;
        self.sequence += 1;
        if self.faults.take_corrupt_frame() {
            corrupt_frame(&mut frame);
        }
        Ok(frame)
    }
}

impl Device for SimCamera {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities::Camera(self.camera_capabilities())
    }

    fn ping(&mut self) -> Result<(), DeviceError> {
        self.faults.before_command(&self.info.id)
    }

    fn as_fault_injection(&mut self) -> Option<&mut dyn FaultInjection> {
        Some(self)
    }
}

crate::faults::fault_injection_by_handle!(SimCamera);

impl Camera for SimCamera {
    fn camera_capabilities(&self) -> CameraCapabilities {
        CameraCapabilities {
            width: self.config.width,
            height: self.config.height,
            exposure_min_s: self.config.exposure_min_s,
            exposure_max_s: self.config.longest_exposure_s(),
            exposure_steps_s: self.config.exposure_steps_s(),
            bulb: self.config.bulb,
            iso_values: self.config.iso_values.clone(),
            formats: vec![PixelFormat::RawLinear, PixelFormat::Rgb8],
            bit_depth: self.config.bit_depth,
            lens_cap: self.config.lens_cap,
            noise: Some(SensorNoiseModel {
                electrons_per_dn_iso100: self.sensor.electrons_per_dn(100),
                read_noise_e: READ_NOISE_E,
                dark_current_e_s: self.sensor.dark_current_e_s(),
                sensitivity_e_per_radiance_s: Some(SENSITIVITY),
            }),
        }
    }

    fn configure(&mut self, settings: &ExposureSettings) -> Result<FrameSettings, DeviceError> {
        self.faults.before_command(&self.info.id)?;
        let (t, id) = (settings.exposure_s, &self.info.id);
        let longest = self.config.longest_exposure_s();
        if !(t.is_finite() && t > 0.0) {
            return Err(DeviceError::out_of_range(
                id,
                format!("exposure {t} s must be a positive time"),
            ));
        }
        if t > longest {
            return Err(DeviceError::out_of_range(
                id,
                format!("exposure {t} s exceeds camera maximum {longest} s"),
            ));
        }
        if t < self.config.exposure_min_s {
            return Err(DeviceError::out_of_range(
                id,
                format!(
                    "exposure {t} s is below camera minimum {} s",
                    self.config.exposure_min_s
                ),
            ));
        }
        if !self.config.iso_values.contains(&settings.iso) {
            let offered: Vec<String> = self.config.iso_values.iter().map(u32::to_string).collect();
            return Err(DeviceError::out_of_range(
                id,
                format!(
                    "iso {} not offered; camera offers {}",
                    settings.iso,
                    offered.join(", ")
                ),
            ));
        }
        let requested = ExposureSettings {
            exposure_s: self.config.snap_exposure(t),
            ..*settings
        };
        let stale = self.faults.take_stale_exposure();
        self.applied = ExposureSettings {
            exposure_s: if stale {
                self.applied.exposure_s
            } else {
                requested.exposure_s
            },
            ..requested
        };
        Ok(self.settings_of(&requested))
    }

    fn capture(&mut self) -> Result<Frame, DeviceError> {
        self.faults.before_command(&self.info.id)?;
        if lock(&self.world).lens_covered() {
            // Dark, but the camera cannot tell: only the person knows the cap is on.
            let mut frame = self.expose(None)?;
            frame.settings.lens_capped = false;
            return Ok(frame);
        }
        let radiance = self.radiance();
        self.expose(Some(&radiance))
    }

    fn capture_dark(&mut self) -> Result<Frame, DeviceError> {
        self.faults.before_command(&self.info.id)?;
        if !self.config.lens_cap {
            return Err(DeviceError::unsupported(
                &self.info.id,
                "this camera cannot cover its own lens (lens_cap = false)",
            ));
        }
        self.expose(None)
    }

    /// Re-opening a simulated camera keeps its settings and frame counter; it ends a wedge
    /// (one reset nearer) and fails while disconnected.
    fn reset(&mut self) -> Result<(), DeviceError> {
        self.faults.reset(&self.info.id)
    }
}

#[cfg(test)]
mod tests {
    use lumitexel_drivers::{DeviceErrorKind, FrameData};
    use lumitexel_protocol::FaultKind;
    use lumitexel_protocol::FaultRequest;

    use super::*;
    use crate::faults::corrupt_band;
    use crate::world::{Joint, World};

    fn world() -> SharedWorld {
        World::from_config(&toml::from_str("object = \"none\"\nseed = 5").unwrap())
            .unwrap()
            .shared()
    }

    fn camera(options: &str) -> SimCamera {
        SimCamera::open("cam", &toml::from_str(options).unwrap(), world()).unwrap()
    }

    fn raw(exposure_s: f64, iso: u32) -> ExposureSettings {
        ExposureSettings {
            exposure_s,
            iso,
            format: PixelFormat::RawLinear,
        }
    }

    #[test]
    fn configure_checks_range_and_iso() {
        let mut cam = camera("width = 32\nheight = 24");
        let err = cam.configure(&raw(40.0, 100)).unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::OutOfRange);
        assert_eq!(err.message, "exposure 40 s exceeds camera maximum 30 s");
        for bad in [0.0, -1.0, f64::NAN, 1e-6] {
            assert_eq!(
                cam.configure(&raw(bad, 100)).unwrap_err().kind,
                DeviceErrorKind::OutOfRange
            );
        }
        let err = cam.configure(&raw(0.01, 300)).unwrap_err();
        assert!(err.message.contains("iso 300"), "{}", err.message);
        let back = cam.configure(&raw(0.01, 400)).unwrap();
        assert_eq!(
            (back.exposure_s, back.iso, back.bit_depth, back.black_level),
            (0.01, 400, 14, 256.0)
        );
        assert_eq!(cam.applied_settings(), raw(0.01, 400));
    }

    #[test]
    fn third_stops_snap_and_bulb_takes_the_rest() {
        let mut cam =
            camera("width = 8\nheight = 8\nexposure_steps = \"third_stops\"\nexposure_max_s = 120");
        let steps = cam.camera_capabilities().exposure_steps_s;
        assert!((steps.last().unwrap() - 2f64.powf(14.0 / 3.0)).abs() < 1e-9); // 25.4 s ≤ 30 s
        assert!(steps[0] >= 1.0 / 8000.0 && steps[0] < 1.0 / 8000.0 * 2f64.powf(1.0 / 3.0));
        // 1/60 s lies between 2^-6 (1/64) and 2^(-17/3) (1/50.8): nearer 1/64 in stops.
        assert_eq!(
            cam.configure(&raw(1.0 / 60.0, 100)).unwrap().exposure_s,
            2f64.powi(-6)
        );
        assert_eq!(cam.configure(&raw(100.0, 100)).unwrap().exposure_s, 100.0);
        let no_bulb =
            camera("width = 8\nheight = 8\nexposure_steps = \"third_stops\"\nbulb = false");
        assert!(
            (no_bulb.camera_capabilities().exposure_max_s - 2f64.powf(14.0 / 3.0)).abs() < 1e-9
        );
    }

    #[test]
    fn dark_frames_count_and_report_settings() {
        let mut cam = camera("width = 16\nheight = 8\nbit_depth = 12\ntemperature_c = 31");
        cam.configure(&raw(2.0, 200)).unwrap();
        let a = cam.capture_dark().unwrap();
        let b = cam.capture_dark().unwrap();
        assert_eq!((a.sequence, b.sequence), (0, 1));
        assert_eq!(a.settings.exposure_s, 2.0);
        assert_eq!(
            (
                a.settings.iso,
                a.settings.bit_depth,
                a.settings.temperature_c
            ),
            (200, 12, Some(31.0))
        );
        assert!(a.settings.lens_capped && a.reference_radiance.is_none());
        assert_ne!(a.data, b.data);
    }

    #[test]
    fn stale_exposure_reads_back_the_request_but_frames_tell_the_truth() {
        let mut cam = camera("width = 8\nheight = 8\nfaults = { stale_exposure = 1 }");
        let back = cam.configure(&raw(0.01, 100)).unwrap();
        assert_eq!(back.exposure_s, 0.01, "read back as requested");
        assert_eq!(
            cam.capture_dark().unwrap().settings.exposure_s,
            1.0 / 60.0,
            "but the old time was kept"
        );
        cam.configure(&raw(0.5, 100)).unwrap();
        assert_eq!(cam.capture_dark().unwrap().settings.exposure_s, 0.5);
        cam.inject(&FaultRequest {
            fault: FaultKind::StaleExposure,
            count: None,
            duration_s: None,
        })
        .unwrap();
        let back = cam.configure(&raw(2.0, 100)).unwrap();
        assert_eq!(back.exposure_s, 2.0);
        assert_eq!(cam.capture_dark().unwrap().settings.exposure_s, 0.5);
    }

    #[test]
    fn corrupt_frames_carry_the_band_then_recover() {
        let mut cam = camera("width = 8\nheight = 16");
        cam.fault_handle()
            .inject(
                "cam",
                &FaultRequest {
                    fault: FaultKind::CorruptFrame,
                    count: Some(1),
                    duration_s: None,
                },
            )
            .unwrap();
        let bad = cam.capture_dark().unwrap();
        let (first, _) = corrupt_band(16);
        assert_eq!(bad.value(0, first, 0), 0.0);
        let good = cam.capture_dark().unwrap();
        let FrameData::U16(data) = &good.data else {
            panic!("raw frame expected")
        };
        assert!(
            data.iter().all(|&v| v > 200),
            "a clean dark frame never holds 0"
        );
    }

    #[test]
    fn command_faults_have_their_kinds() {
        let mut cam = camera("width = 8\nheight = 8\nfaults = { busy = 1, timeout = 1 }");
        assert_eq!(
            cam.capture_dark().unwrap_err().kind,
            DeviceErrorKind::Timeout
        );
        assert_eq!(
            cam.configure(&raw(0.01, 100)).unwrap_err().kind,
            DeviceErrorKind::Busy
        );
        cam.inject(&FaultRequest {
            fault: FaultKind::Disconnect,
            count: None,
            duration_s: None,
        })
        .unwrap();
        assert_eq!(
            cam.capture().unwrap_err().kind,
            DeviceErrorKind::Disconnected
        );
        cam.clear_faults();
        assert!(cam.capture_dark().is_ok());
    }

    #[test]
    fn capabilities_follow_the_options() {
        let cam = camera("width = 64\nheight = 48\niso_values = [100, 400]\nexposure_max_s = 8");
        let caps = cam.camera_capabilities();
        assert_eq!(
            (caps.width, caps.height, caps.exposure_max_s),
            (64, 48, 8.0)
        );
        assert_eq!(caps.iso_values, vec![100, 400]);
        assert!(caps.exposure_steps_s.is_empty() && caps.lens_cap);
        // 14 bits: 44 000 e⁻ over 16383 − 256 DN at ISO 100.
        let noise = caps.noise.unwrap();
        assert!((noise.electrons_per_dn_iso100 - 44_000.0 / 16_127.0).abs() < 1e-12);
        assert_eq!(noise.read_noise_e, READ_NOISE_E);
        assert_eq!(noise.sensitivity_e_per_radiance_s, Some(SENSITIVITY));
        assert_eq!(cam.applied_settings().exposure_s, 1.0 / 60.0);
        let err = SimCameraConfig::from_options(&toml::from_str("fov = 30").unwrap()).unwrap_err();
        assert_eq!(err.key(), "fov");
    }

    /// Needs the core merge (camera model, renderer).
    #[test]
    fn light_frame_of_an_empty_turntable_is_black_with_truth_attached() {
        let world = world();
        lock(&world).place(Joint::CameraElevation, 0.2);
        let mut cam = SimCamera::open(
            "cam",
            &toml::from_str("width = 32\nheight = 24").unwrap(),
            world,
        )
        .unwrap();
        cam.configure(&raw(0.01, 100)).unwrap();
        let frame = cam.capture().unwrap();
        let truth = frame
            .reference_radiance
            .as_ref()
            .expect("light frames carry their radiance");
        assert_eq!(truth.len(), 32 * 24 * 3);
        assert!(
            truth.iter().all(|&r| r == 0.0),
            "black felt and no object reflect nothing"
        );
        assert!(!frame.settings.lens_capped);
    }

    /// Needs the core merge (objects, camera model, renderer).
    #[test]
    fn light_frame_values_follow_the_sensor_prediction_of_their_truth() {
        let world = World::from_config(&toml::from_str("object = \"sphere5\"\nseed = 2").unwrap())
            .unwrap()
            .shared();
        {
            let mut w = lock(&world);
            w.place(Joint::LampAzimuth, 0.5);
            w.place(Joint::LampElevation, 0.4);
            w.set_lamp(true, 1.0);
        }
        let mut cam = SimCamera::open(
            "cam",
            &toml::from_str("width = 64\nheight = 48").unwrap(),
            world,
        )
        .unwrap();
        cam.configure(&raw(0.004, 100)).unwrap();
        let frame = cam.capture().unwrap();
        let truth = frame.reference_radiance.clone().unwrap();
        let sensor = cam.sensor();
        let hot: Vec<(u32, u32)> = sensor.hot_pixels().iter().map(|h| (h.x, h.y)).collect();
        let (mut sum, mut variance, mut lit, mut n) = (0.0, 0.0, 0, 0);
        for y in 0..48 {
            for x in 0..64 {
                if hot.contains(&(x, y)) {
                    continue;
                }
                for c in 0..3usize {
                    let radiance = f64::from(truth[((y * 64 + x) * 3) as usize + c]);
                    let predicted = sensor.predicted_dn(radiance, 0.004, 100);
                    if predicted >= sensor.white_level() - 1000.0 {
                        continue;
                    }
                    lit += usize::from(radiance > 0.0);
                    let gain = sensor.electrons_per_dn(100);
                    variance += ((predicted - 256.0) * gain + 9.0) / (gain * gain) + 1.0 / 12.0;
                    sum += frame.value(x, y, c) - predicted;
                    n += 1;
                }
            }
        }
        assert!(
            lit > 100,
            "the lit object fills part of the frame ({lit} lit samples)"
        );
        let bias = sum / n as f64;
        let standard_error = (variance / n as f64).sqrt() / (n as f64).sqrt();
        assert!(bias.abs() < 5.0 * standard_error + 0.05, "bias {bias} DN");
    }
}
