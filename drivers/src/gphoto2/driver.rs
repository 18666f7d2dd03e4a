//! The libgphoto2 camera: detection, settings through configuration widgets (read back after
//! every change), capture and download (timed or bulb), the camera's events, JPEG decoding
//! into frames, and `reset` by re-opening the camera. Every libgphoto2 call is waited for
//! with a deadline.

use std::future::Future;
use std::pin::pin;
use std::sync::Arc;
use std::task::{Context as TaskContext, Poll, Wake, Waker};
use std::time::{Duration, Instant};

use ::gphoto2 as gp;
use gp::camera::CameraEvent;
use gp::list::CameraDescriptor;
use gp::widget::{RadioWidget, ToggleWidget};
use lumitexel_protocol::{
    CameraCapabilities, Capabilities, DeviceKind, FrameSettings, PixelFormat,
};

use super::shutter::{ExposurePlan, ShutterChoices, parse_shutter};
use super::usb_reset;
use super::{CaptureTarget, DRIVER_NAME, Gphoto2Config};
use crate::{
    Camera, Device, DeviceError, DeviceErrorKind, DeviceInfo, DownloadedFile, ExposureSettings,
    Frame, FrameData,
};

/// Longest a settings read or write may take.
const COMMAND_TIMEOUT: Duration = Duration::from_secs(10);
/// Longest a bulb exposure is offered, seconds.
const BULB_MAX_S: f64 = 3600.0;
/// Time a camera takes to come back on the bus after a USB port reset.
const USB_RE_ENUMERATION: Duration = Duration::from_millis(1500);
/// Events drained after a capture before the camera counts as idle.
const MAX_EVENTS_AFTER_CAPTURE: usize = 32;
/// How long each of those waits for one more event.
const EVENT_POLL: Duration = Duration::from_millis(100);

const SHUTTER_KEYS: &[&str] = &["shutterspeed", "shutterspeed2"];
const ISO_KEYS: &[&str] = &["iso", "isospeed"];
const APERTURE_KEYS: &[&str] = &["aperture", "f-number"];
const FORMAT_KEYS: &[&str] = &["imageformat", "imagequality"];
const TARGET_KEYS: &[&str] = &["capturetarget"];
const SIZE_KEYS: &[&str] = &["imagesize"];
const BULB_KEY: &str = "bulb";

/// A camera libgphoto2 detected: its model and port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DetectedCamera {
    pub model: String,
    pub port: String,
}

/// The cameras libgphoto2 detects now.
pub fn detect() -> Result<Vec<DetectedCamera>, DeviceError> {
    let context = gp::Context::new().map_err(|e| device_error("gphoto2", "context", e))?;
    Ok(list(&context, "gphoto2")?
        .into_iter()
        .map(|d| DetectedCamera {
            model: d.model,
            port: d.port,
        })
        .collect())
}

fn list(context: &gp::Context, id: &str) -> Result<Vec<CameraDescriptor>, DeviceError> {
    Ok(within(
        id,
        "detecting cameras",
        context.list_cameras(),
        COMMAND_TIMEOUT,
    )?
    .collect())
}

/// A libgphoto2 error as a device error of `id` while doing `what`.
pub fn device_error(id: &str, what: &str, error: gp::Error) -> DeviceError {
    use gp::error::ErrorKind as K;
    let kind = match error.kind() {
        K::CameraBusy => DeviceErrorKind::Busy,
        K::Timeout => DeviceErrorKind::Timeout,
        K::Io
        | K::IoRead
        | K::IoWrite
        | K::IoUpdate
        | K::IoUsbClaim
        | K::IoUsbClearHalt
        | K::IoLock
        | K::IoSerialSpeed => DeviceErrorKind::Protocol,
        K::IoUsbFind | K::UnknownPort | K::ModelNotFound => DeviceErrorKind::Disconnected,
        K::BadParameters | K::FixedLimitExceeded => DeviceErrorKind::OutOfRange,
        K::NotSupported => DeviceErrorKind::Unsupported,
        K::CorruptedData => DeviceErrorKind::Corrupted,
        K::CameraError | K::NoSpace => DeviceErrorKind::Fault,
        _ => DeviceErrorKind::Other,
    };
    DeviceError::new(kind, id, format!("{what}: libgphoto2: {error}")).with_source(error)
}

/// Wakes the thread that waits for a task.
struct Unpark(std::thread::Thread);

impl Wake for Unpark {
    fn wake(self: Arc<Self>) {
        self.0.unpark();
    }
}

/// Wait for a libgphoto2 task at most `timeout`; past it the task is asked to cancel and the
/// answer is a `Timeout` error.
fn within<T: Send + 'static>(
    id: &str,
    what: &str,
    task: gp::task::Task<gp::Result<T>>,
    timeout: Duration,
) -> Result<T, DeviceError> {
    let deadline = Instant::now() + timeout;
    let waker = Waker::from(Arc::new(Unpark(std::thread::current())));
    let mut cx = TaskContext::from_waker(&waker);
    let mut task = pin!(task);
    loop {
        if let Poll::Ready(result) = task.as_mut().poll(&mut cx) {
            return result.map_err(|e| device_error(id, what, e));
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            task.cancel();
            return Err(DeviceError::new(
                DeviceErrorKind::Timeout,
                id,
                format!(
                    "{what}: no answer from the camera within {:.1} s",
                    timeout.as_secs_f64()
                ),
            ));
        }
        // Wakes are not guaranteed to arrive if the task finished before the waker was set.
        std::thread::park_timeout(left.min(Duration::from_millis(20)));
    }
}

/// The JPEG and RAW choices of the camera's image-format setting.
#[derive(Debug, Clone, Default, PartialEq)]
struct FormatChoices {
    key: Option<String>,
    jpeg: Option<String>,
}

impl FormatChoices {
    /// The best JPEG-only choice: fine and large before others, never RAW + JPEG.
    fn from_choices(key: String, choices: &[String]) -> Self {
        let score = |c: &str| {
            let l = c.to_ascii_lowercase();
            let jpeg = (l.contains("jpeg") || l.contains("jpg") || l.contains("fine"))
                && !l.contains("raw")
                && !l.contains("nef");
            jpeg.then(|| {
                u32::from(l.contains("fine")) * 2
                    + u32::from(l.contains("large") || l.starts_with('l'))
            })
        };
        let jpeg = choices
            .iter()
            .filter_map(|c| score(c).map(|s| (s, c)))
            .max_by_key(|(s, _)| *s)
            .map(|(_, c)| c.clone());
        Self {
            key: Some(key),
            jpeg,
        }
    }
}

/// What the camera offers, read from its widgets when opened.
#[derive(Debug, Clone, PartialEq)]
struct Offer {
    shutter_key: String,
    shutter: ShutterChoices,
    /// ISO widget and its numeric choices; None: no ISO control.
    iso: Option<(String, Vec<(String, u32)>)>,
    format: FormatChoices,
    bulb_release: bool,
    size: (u32, u32),
}

/// The settings in effect after the last `configure`.
#[derive(Debug, Clone, PartialEq)]
struct Applied {
    asked: ExposureSettings,
    plan: ExposurePlan,
    settings: FrameSettings,
}

/// A camera opened through libgphoto2.
pub struct Gphoto2Camera {
    info: DeviceInfo,
    config: Gphoto2Config,
    context: gp::Context,
    descriptor: CameraDescriptor,
    /// None once a reset failed to re-open it.
    camera: Option<gp::Camera>,
    offer: Offer,
    applied: Option<Applied>,
    sequence: u64,
}

impl Gphoto2Camera {
    /// Detect, pick (by `model` and `port`) and open the camera, then apply the configured
    /// capture target and aperture.
    pub fn open(id: &str, config: Gphoto2Config) -> Result<Self, DeviceError> {
        let context = gp::Context::new().map_err(|e| device_error(id, "context", e))?;
        let descriptor = choose(id, &config, &list(&context, id)?)?;
        let camera = within(
            id,
            &format!("opening {} on {}", descriptor.model, descriptor.port),
            context.get_camera(&descriptor),
            COMMAND_TIMEOUT,
        )?;
        let offer = read_offer(id, &camera, &config)?;
        let info = DeviceInfo {
            id: id.to_owned(),
            kind: DeviceKind::Camera,
            driver: DRIVER_NAME.to_owned(),
            model: format!("{} on {}", descriptor.model, descriptor.port),
        };
        let mut this = Self {
            info,
            config,
            context,
            descriptor,
            camera: Some(camera),
            offer,
            applied: None,
            sequence: 0,
        };
        this.apply_fixed_settings()?;
        tracing::info!(camera = %this.info.id, model = %this.info.model, "gphoto2 camera opened");
        Ok(this)
    }

    /// The camera's model and port, as detected.
    pub fn descriptor(&self) -> DetectedCamera {
        DetectedCamera {
            model: self.descriptor.model.clone(),
            port: self.descriptor.port.clone(),
        }
    }

    fn camera(&self) -> Result<&gp::Camera, DeviceError> {
        self.camera.as_ref().ok_or_else(|| {
            DeviceError::new(
                DeviceErrorKind::Disconnected,
                &self.info.id,
                format!(
                    "{} could not be re-opened after a reset; check its cable and power",
                    self.descriptor.model
                ),
            )
        })
    }

    /// Capture target and aperture from the options (at open and after a reset).
    fn apply_fixed_settings(&mut self) -> Result<(), DeviceError> {
        let id = self.info.id.clone();
        let camera = self.camera()?;
        if let Some((key, widget)) = radio(camera, TARGET_KEYS) {
            let wanted = match self.config.capture_target {
                CaptureTarget::Ram => "ram",
                CaptureTarget::Card => "card",
            };
            let choices: Vec<String> = widget.choices_iter().collect();
            match choices
                .iter()
                .find(|c| c.to_ascii_lowercase().contains(wanted))
            {
                Some(choice) => {
                    set_radio(&id, camera, &key, &widget, choice)?;
                }
                None => {
                    tracing::warn!(camera = %id, "capture target `{wanted}` not among {choices:?}")
                }
            }
        }
        if let Some(f) = self.config.aperture {
            let (key, widget) = radio(camera, APERTURE_KEYS).ok_or_else(|| {
                DeviceError::unsupported(
                    &id,
                    "option `aperture`: the camera has no aperture setting (a manual lens?)",
                )
            })?;
            let choices: Vec<String> = widget.choices_iter().collect();
            let nearest = choices
                .iter()
                .filter_map(|c| parse_f_number(c).map(|n| (c, n)))
                .min_by(|a, b| (a.1 / f).ln().abs().total_cmp(&(b.1 / f).ln().abs()))
                .ok_or_else(|| {
                    DeviceError::out_of_range(
                        &id,
                        format!("option `aperture`: no f-number among {choices:?}"),
                    )
                })?;
            let back = set_radio(&id, camera, &key, &widget, nearest.0)?;
            tracing::info!(camera = %id, "aperture set to {back} (asked f/{f})");
        }
        Ok(())
    }

    fn set_shutter(&self, plan: &ExposurePlan) -> Result<f64, DeviceError> {
        let camera = self.camera()?;
        let id = &self.info.id;
        let (key, widget) = radio(camera, &[self.offer.shutter_key.as_str()]).ok_or_else(|| {
            DeviceError::new(
                DeviceErrorKind::Protocol,
                id,
                "the shutter-speed setting vanished",
            )
        })?;
        let back = set_radio(id, camera, &key, &widget, plan.choice())?;
        match parse_shutter(&back) {
            Some(super::shutter::Shutter::Timed(s)) => Ok(s),
            Some(super::shutter::Shutter::Bulb) if matches!(plan, ExposurePlan::Bulb { .. }) => {
                Ok(plan.seconds())
            }
            _ => Err(DeviceError::new(
                DeviceErrorKind::Protocol,
                id,
                format!(
                    "shutter speed read back as `{back}` after setting `{}`",
                    plan.choice()
                ),
            )),
        }
    }

    fn set_iso(&self, iso: u32) -> Result<u32, DeviceError> {
        let id = &self.info.id;
        let Some((key, choices)) = &self.offer.iso else {
            return if iso == self.config.iso {
                Ok(iso)
            } else {
                Err(DeviceError::out_of_range(
                    id,
                    format!(
                        "iso {iso}: the camera has no ISO setting; option `iso` says it works at {}",
                        self.config.iso
                    ),
                ))
            };
        };
        let (choice, _) = choices.iter().find(|(_, v)| *v == iso).ok_or_else(|| {
            let offered: Vec<String> = choices.iter().map(|(_, v)| v.to_string()).collect();
            DeviceError::out_of_range(
                id,
                format!(
                    "iso {iso} not offered; camera offers {}",
                    offered.join(", ")
                ),
            )
        })?;
        let camera = self.camera()?;
        let (key, widget) = radio(camera, &[key.as_str()]).ok_or_else(|| {
            DeviceError::new(DeviceErrorKind::Protocol, id, "the ISO setting vanished")
        })?;
        let back = set_radio(id, camera, &key, &widget, choice)?;
        back.trim().parse().map_err(|_| {
            DeviceError::new(
                DeviceErrorKind::Protocol,
                id,
                format!("ISO read back as `{back}` after setting `{choice}`"),
            )
        })
    }

    fn set_format(&self, format: PixelFormat) -> Result<(), DeviceError> {
        let id = &self.info.id;
        if format != PixelFormat::Rgb8 {
            return Err(DeviceError::unsupported(
                id,
                "format raw_linear: this driver delivers JPEG frames (rgb8); RAW files are not decoded yet",
            ));
        }
        if let (Some(key), Some(jpeg)) = (&self.offer.format.key, &self.offer.format.jpeg) {
            let camera = self.camera()?;
            if let Some((key, widget)) = radio(camera, &[key.as_str()]) {
                set_radio(id, camera, &key, &widget, jpeg)?;
            }
        }
        Ok(())
    }

    /// Take the exposure and return where the camera put the file.
    fn expose(&self, plan: &ExposurePlan) -> Result<(String, String), DeviceError> {
        let camera = self.camera()?;
        let id = &self.info.id;
        match plan {
            ExposurePlan::Timed { seconds, .. } => {
                let timeout = Duration::from_secs_f64(*seconds) + self.config.event_timeout;
                let path = within(id, "capture", camera.capture_image(), timeout)?;
                Ok((path.folder().into_owned(), path.name().into_owned()))
            }
            ExposurePlan::Bulb { seconds, .. } => {
                let bulb = |on: bool| -> Result<(), DeviceError> {
                    let widget = within(
                        id,
                        "reading the bulb release",
                        camera.config_key::<ToggleWidget>(BULB_KEY),
                        COMMAND_TIMEOUT,
                    )?;
                    widget.set_toggled(on);
                    within(
                        id,
                        "bulb release",
                        camera.set_config(&widget),
                        COMMAND_TIMEOUT,
                    )
                };
                bulb(true)?;
                std::thread::sleep(Duration::from_secs_f64(*seconds));
                bulb(false)?;
                self.wait_for_file()
            }
        }
    }

    /// Wait for the camera's file-added event (after a bulb exposure).
    fn wait_for_file(&self) -> Result<(String, String), DeviceError> {
        let camera = self.camera()?;
        let id = &self.info.id;
        let deadline = Instant::now() + self.config.event_timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(DeviceError::new(
                    DeviceErrorKind::Timeout,
                    id,
                    format!(
                        "no new file from the camera within {:.1} s of the bulb exposure",
                        self.config.event_timeout.as_secs_f64()
                    ),
                ));
            }
            let event = within(
                id,
                "waiting for the camera",
                camera.wait_event(left),
                left + COMMAND_TIMEOUT,
            )?;
            match event {
                CameraEvent::NewFile(path) => {
                    return Ok((path.folder().into_owned(), path.name().into_owned()));
                }
                other => {
                    tracing::debug!(camera = %id, "event while waiting for the file: {other:?}")
                }
            }
        }
    }

    /// Read the camera's pending events until it has none, so the next command finds it idle.
    fn drain_events(&self) -> Result<(), DeviceError> {
        let camera = self.camera()?;
        for _ in 0..MAX_EVENTS_AFTER_CAPTURE {
            let event = within(
                &self.info.id,
                "reading the camera's events",
                camera.wait_event(EVENT_POLL),
                EVENT_POLL + COMMAND_TIMEOUT,
            )?;
            match event {
                CameraEvent::Timeout => return Ok(()),
                other => tracing::debug!(camera = %self.info.id, "event after capture: {other:?}"),
            }
        }
        Ok(())
    }

    fn download(&self, folder: &str, name: &str) -> Result<DownloadedFile, DeviceError> {
        let camera = self.camera()?;
        let id = &self.info.id;
        let what = format!("downloading {folder}/{name}");
        let file = within(
            id,
            &what,
            camera.fs().download(folder, name),
            COMMAND_TIMEOUT,
        )?;
        let data = within(id, &what, file.get_data(&self.context), COMMAND_TIMEOUT)?;
        let delete =
            self.config.capture_target == CaptureTarget::Card && !self.config.keep_on_camera;
        if delete
            && let Err(e) = within(
                id,
                "deleting",
                camera.fs().delete_file(folder, name),
                COMMAND_TIMEOUT,
            )
        {
            tracing::warn!(camera = %id, "{folder}/{name} stays on the card: {}", e.message);
        }
        Ok(DownloadedFile {
            name: name.to_owned(),
            data: data.into_vec(),
        })
    }
}

/// Pick the detected camera the options name (first one otherwise).
fn choose(
    id: &str,
    config: &Gphoto2Config,
    detected: &[CameraDescriptor],
) -> Result<CameraDescriptor, DeviceError> {
    let fits = |d: &&CameraDescriptor| {
        config.port.as_deref().is_none_or(|p| d.port == p)
            && config
                .model
                .as_deref()
                .is_none_or(|m| d.model == m || d.model.to_lowercase().contains(&m.to_lowercase()))
    };
    detected.iter().find(fits).cloned().ok_or_else(|| {
        let seen: Vec<String> = detected
            .iter()
            .map(|d| format!("{} on {}", d.model, d.port))
            .collect();
        DeviceError::new(
            DeviceErrorKind::Disconnected,
            id,
            format!(
                "no camera detected{}{}; detected: {} (is it on, in PTP mode, and not claimed by another program?)",
                config.model.as_deref().map(|m| format!(" of model `{m}`")).unwrap_or_default(),
                config.port.as_deref().map(|p| format!(" on port `{p}`")).unwrap_or_default(),
                if seen.is_empty() { "none".to_owned() } else { seen.join(", ") }
            ),
        )
    })
}

/// The first of `keys` the camera has as a radio or menu widget.
fn radio(camera: &gp::Camera, keys: &[&str]) -> Option<(String, RadioWidget)> {
    keys.iter().find_map(|key| {
        within(
            "gphoto2",
            key,
            camera.config_key::<RadioWidget>(key),
            COMMAND_TIMEOUT,
        )
        .ok()
        .map(|w| ((*key).to_owned(), w))
    })
}

/// Set a radio widget to `choice` and read the camera's value back.
fn set_radio(
    id: &str,
    camera: &gp::Camera,
    key: &str,
    widget: &RadioWidget,
    choice: &str,
) -> Result<String, DeviceError> {
    widget
        .set_choice(choice)
        .map_err(|e| device_error(id, &format!("setting {key}"), e))?;
    within(
        id,
        &format!("setting {key} to {choice}"),
        camera.set_config(widget),
        COMMAND_TIMEOUT,
    )?;
    let back = within(
        id,
        &format!("reading {key} back"),
        camera.config_key::<RadioWidget>(key),
        COMMAND_TIMEOUT,
    )?;
    Ok(back.choice())
}

fn read_offer(id: &str, camera: &gp::Camera, config: &Gphoto2Config) -> Result<Offer, DeviceError> {
    let (shutter_key, widget) = radio(camera, SHUTTER_KEYS).ok_or_else(|| {
        DeviceError::unsupported(
            id,
            "the camera has no shutter-speed setting (is it in manual mode?)",
        )
    })?;
    let choices: Vec<String> = widget.choices_iter().collect();
    let shutter = ShutterChoices::parse(choices.iter().map(String::as_str));
    if shutter.timed.is_empty() {
        return Err(DeviceError::unsupported(
            id,
            format!("no timed shutter speed among {choices:?}; set the mode dial to M"),
        ));
    }
    let iso = radio(camera, ISO_KEYS).map(|(key, w)| {
        let mut values: Vec<(String, u32)> = w
            .choices_iter()
            .filter_map(|c| c.trim().parse().ok().map(|v| (c, v)))
            .collect();
        values.sort_by_key(|(_, v)| *v);
        (key, values)
    });
    let format = radio(camera, FORMAT_KEYS)
        .map(|(key, w)| FormatChoices::from_choices(key, &w.choices_iter().collect::<Vec<_>>()))
        .unwrap_or_default();
    let bulb_release = within(
        id,
        BULB_KEY,
        camera.config_key::<ToggleWidget>(BULB_KEY),
        COMMAND_TIMEOUT,
    )
    .is_ok();
    let size = config
        .size
        .or_else(|| radio(camera, SIZE_KEYS).and_then(|(_, w)| parse_size(&w.choice())))
        .unwrap_or_else(|| {
            tracing::warn!(camera = %id, "frame size unknown: set options `width` and `height`");
            (0, 0)
        });
    Ok(Offer {
        shutter_key,
        shutter,
        iso,
        format,
        bulb_release,
        size,
    })
}

/// "6000x4000" as (6000, 4000).
fn parse_size(text: &str) -> Option<(u32, u32)> {
    let (w, h) = text.split_once(['x', 'X', '×'])?;
    Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
}

/// "f/8", "f/5.6" or "8" as the f-number.
fn parse_f_number(text: &str) -> Option<f64> {
    let t = text.trim();
    let t = t
        .strip_prefix("f/")
        .or_else(|| t.strip_prefix("F/"))
        .unwrap_or(t);
    t.parse().ok().filter(|f: &f64| *f > 0.0)
}

/// Decode a downloaded JPEG into an 8-bit RGB frame's size and data.
fn decode_jpeg(id: &str, file: &DownloadedFile) -> Result<(u32, u32, Vec<u8>), DeviceError> {
    let format = image::guess_format(&file.data).ok();
    if format != Some(image::ImageFormat::Jpeg) {
        return Err(DeviceError::unsupported(
            id,
            format!(
                "downloaded {} is not a JPEG ({format:?}); set the camera's image format to JPEG",
                file.name
            ),
        ));
    }
    let image = image::load_from_memory_with_format(&file.data, image::ImageFormat::Jpeg)
        .map_err(|e| {
            DeviceError::new(
                DeviceErrorKind::Corrupted,
                id,
                format!("downloaded {} does not decode: {e}", file.name),
            )
        })?
        .to_rgb8();
    Ok((image.width(), image.height(), image.into_raw()))
}

impl Device for Gphoto2Camera {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities::Camera(self.camera_capabilities())
    }

    fn ping(&mut self) -> Result<(), DeviceError> {
        let camera = self.camera()?;
        within(
            &self.info.id,
            "ping",
            camera.config_key::<RadioWidget>(&self.offer.shutter_key),
            COMMAND_TIMEOUT,
        )
        .map(drop)
    }
}

impl Camera for Gphoto2Camera {
    fn camera_capabilities(&self) -> CameraCapabilities {
        let offer = &self.offer;
        let bulb = self.config.bulb && offer.bulb_release && offer.shutter.bulb.is_some();
        let steps: Vec<f64> = offer.shutter.timed.iter().map(|c| c.1).collect();
        CameraCapabilities {
            width: offer.size.0,
            height: offer.size.1,
            exposure_min_s: steps.first().copied().unwrap_or(0.0),
            exposure_max_s: if bulb {
                BULB_MAX_S
            } else {
                steps.last().copied().unwrap_or(0.0)
            },
            exposure_steps_s: steps,
            bulb,
            iso_values: match &offer.iso {
                Some((_, values)) => values.iter().map(|(_, v)| *v).collect(),
                None => vec![self.config.iso],
            },
            formats: vec![PixelFormat::Rgb8],
            bit_depth: 8,
            lens_cap: false,
            noise: None,
        }
    }

    fn configure(&mut self, settings: &ExposureSettings) -> Result<FrameSettings, DeviceError> {
        let id = self.info.id.clone();
        let caps = self.camera_capabilities();
        let t = settings.exposure_s;
        if !(t.is_finite() && t > 0.0) {
            return Err(DeviceError::out_of_range(
                &id,
                format!("exposure {t} s must be a positive time"),
            ));
        }
        if t > caps.exposure_max_s * 2f64.powf(1.0 / 6.0) {
            return Err(DeviceError::out_of_range(
                &id,
                format!(
                    "exposure {t} s exceeds camera maximum {} s",
                    caps.exposure_max_s
                ),
            ));
        }
        if t < caps.exposure_min_s / 2f64.powf(1.0 / 6.0) {
            return Err(DeviceError::out_of_range(
                &id,
                format!(
                    "exposure {t} s is below camera minimum {} s",
                    caps.exposure_min_s
                ),
            ));
        }
        let plan =
            self.offer.shutter.plan(t, caps.bulb).ok_or_else(|| {
                DeviceError::unsupported(&id, "the camera offers no shutter speed")
            })?;
        self.set_format(settings.format)?;
        let iso = self.set_iso(settings.iso)?;
        let exposure_s = self.set_shutter(&plan)?;
        let frame_settings = FrameSettings {
            exposure_s,
            iso,
            format: PixelFormat::Rgb8,
            bit_depth: 8,
            black_level: 0.0,
            white_level: 255.0,
            temperature_c: None,
            lens_capped: false,
        };
        tracing::debug!(camera = %id, "configured {} ({exposure_s} s), ISO {iso}", plan.choice());
        self.applied = Some(Applied {
            asked: *settings,
            plan,
            settings: frame_settings.clone(),
        });
        Ok(frame_settings)
    }

    fn capture(&mut self) -> Result<Frame, DeviceError> {
        let id = self.info.id.clone();
        let applied = self.applied.clone().ok_or_else(|| {
            DeviceError::new(
                DeviceErrorKind::Other,
                &id,
                "configure the camera before capturing",
            )
        })?;
        let (folder, name) = self.expose(&applied.plan)?;
        let file = self.download(&folder, &name)?;
        self.drain_events()?;
        let (width, height, data) = decode_jpeg(&id, &file)?;
        let sequence = self.sequence;
        self.sequence += 1;
        tracing::debug!(camera = %id, file = %name, width, height, sequence, "frame downloaded");
        Ok(Frame {
            width,
            height,
            data: FrameData::U8(data),
            settings: applied.settings,
            sequence,
            reference_radiance: None,
            original: Some(file),
        })
    }

    fn capture_dark(&mut self) -> Result<Frame, DeviceError> {
        Err(DeviceError::unsupported(
            &self.info.id,
            "a gphoto2 camera cannot cover its own lens; cap it and capture lights as darks",
        ))
    }

    /// Close the camera (gp_camera_exit), detect it again (by port, else by model, as a USB
    /// reset may move it), re-open it, and apply the options and last settings again.
    fn reset(&mut self) -> Result<(), DeviceError> {
        let id = self.info.id.clone();
        tracing::warn!(camera = %id, model = %self.descriptor.model, "resetting the camera");
        self.camera = None;
        match usb_reset::reset_usb_port(&self.descriptor.port) {
            Ok(usb_reset::UsbReset::Done { bus, address }) => {
                tracing::info!(camera = %id, bus, address, "USB port reset");
                std::thread::sleep(USB_RE_ENUMERATION);
            }
            Ok(outcome) => {
                tracing::debug!(camera = %id, port = %self.descriptor.port, ?outcome, "no USB reset")
            }
            Err(e) => tracing::warn!(camera = %id, port = %self.descriptor.port, "{e}"),
        }
        let detected = list(&self.context, &id)?;
        let descriptor = detected
            .iter()
            .find(|d| d.port == self.descriptor.port && d.model == self.descriptor.model)
            .or_else(|| detected.iter().find(|d| d.model == self.descriptor.model))
            .cloned()
            .ok_or_else(|| {
                DeviceError::new(
                    DeviceErrorKind::Disconnected,
                    &id,
                    format!(
                        "{} is no longer detected after closing it",
                        self.descriptor.model
                    ),
                )
            })?;
        let camera = within(
            &id,
            "re-opening",
            self.context.get_camera(&descriptor),
            COMMAND_TIMEOUT,
        )?;
        self.camera = Some(camera);
        self.descriptor = descriptor;
        self.apply_fixed_settings()?;
        if let Some(applied) = self.applied.take() {
            self.configure(&applied.asked)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_f_numbers_and_formats_parse() {
        assert_eq!(parse_size("6000x4000"), Some((6000, 4000)));
        assert_eq!(parse_size("Large"), None);
        assert_eq!(parse_f_number("f/5.6"), Some(5.6));
        assert_eq!(parse_f_number("8"), Some(8.0));
        assert_eq!(parse_f_number("implicit auto"), None);
        let choices: Vec<String> = [
            "RAW",
            "RAW + Large Fine JPEG",
            "Large Normal JPEG",
            "Large Fine JPEG",
            "Small Fine JPEG",
        ]
        .map(String::from)
        .to_vec();
        let f = FormatChoices::from_choices("imageformat".into(), &choices);
        assert_eq!(f.jpeg.as_deref(), Some("Large Fine JPEG"));
    }

    #[test]
    fn libgphoto2_errors_map_to_device_error_kinds() {
        for (code, kind) in [
            (
                gp::libgphoto2_sys::GP_ERROR_CAMERA_BUSY,
                DeviceErrorKind::Busy,
            ),
            (
                gp::libgphoto2_sys::GP_ERROR_TIMEOUT,
                DeviceErrorKind::Timeout,
            ),
            (
                gp::libgphoto2_sys::GP_ERROR_IO_READ,
                DeviceErrorKind::Protocol,
            ),
            (
                gp::libgphoto2_sys::GP_ERROR_IO_USB_FIND,
                DeviceErrorKind::Disconnected,
            ),
            (
                gp::libgphoto2_sys::GP_ERROR_NOT_SUPPORTED,
                DeviceErrorKind::Unsupported,
            ),
            (
                gp::libgphoto2_sys::GP_ERROR_CORRUPTED_DATA,
                DeviceErrorKind::Corrupted,
            ),
            (
                gp::libgphoto2_sys::GP_ERROR_BAD_PARAMETERS,
                DeviceErrorKind::OutOfRange,
            ),
        ] {
            let e = device_error("dslr", "capture", gp::Error::new(code, None));
            assert_eq!((e.kind, e.device.as_str()), (kind, "dslr"), "code {code}");
            assert!(
                e.message.starts_with("capture: libgphoto2: "),
                "{}",
                e.message
            );
        }
    }
}
