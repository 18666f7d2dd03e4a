//! The libgphoto2 camera: detection, settings through configuration widgets (read back after
//! every change), capture and download (timed or bulb), the camera's events, decoding of the
//! downloaded JPEG or RAW file into a frame, and `reset` by re-opening the camera. Every
//! libgphoto2 call is waited for with a deadline.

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

use super::port::{port_after_reset, port_matches};
use super::shutter::{ExposurePlan, ShutterChoices, parse_shutter};
use super::usb_reset;
use super::{CaptureTarget, DRIVER_NAME, Gphoto2Config};
use crate::raw::{self, LinearRgb16, RawError};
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
    /// The best RAW-only choice ("RAW", "NEF (Raw)"), never RAW + JPEG.
    raw: Option<String>,
    /// The best JPEG-only choice: fine and large before others, never RAW + JPEG.
    jpeg: Option<String>,
}

/// Words of a choice that name a second file or a JPEG quality beside the RAW.
const SECOND_FILE: &[&str] = &[
    "+", "&", "jpeg", "jpg", "heif", "tiff", "fine", "normal", "basic",
];
/// Canon EOS JPEG sizes ("L" is large fine, "cL" large normal).
const CANON_JPEG_SIZES: &[&str] = &["l", "m", "s", "m1", "m2", "s1", "s2", "s3"];

impl FormatChoices {
    fn from_choices(key: String, choices: &[String]) -> Self {
        let best = |score: &dyn Fn(&str) -> Option<u32>| {
            choices
                .iter()
                .filter_map(|c| score(&c.trim().to_ascii_lowercase()).map(|s| (s, c)))
                .max_by_key(|(s, _)| *s)
                .map(|(_, c)| c.clone())
        };
        Self {
            key: Some(key),
            raw: best(&raw_score),
            jpeg: best(&jpeg_score),
        }
    }

    /// The formats the camera delivers: `only` where option `format` names one, else these
    /// choices', RAW first; JPEG where the camera has no such setting or no choice is known.
    fn formats(&self, only: Option<PixelFormat>) -> Vec<PixelFormat> {
        if let Some(only) = only {
            return vec![only];
        }
        let mut formats = Vec::new();
        if self.raw.is_some() {
            formats.push(PixelFormat::RawLinear);
        }
        if self.jpeg.is_some() {
            formats.push(PixelFormat::Rgb8);
        }
        if formats.is_empty() {
            formats.push(PixelFormat::Rgb8);
        }
        formats
    }

    /// The choice to set for `format`; None: nothing to set (no such setting).
    fn choice(&self, format: PixelFormat) -> Option<&str> {
        match format {
            PixelFormat::RawLinear => self.raw.as_deref(),
            PixelFormat::Rgb8 => self.jpeg.as_deref(),
        }
    }
}

/// How good a lower-case choice is as a RAW-only format; None when it is not one. Full-size
/// RAW before Canon's compressed cRAW; Canon's mRAW and sRAW are not Bayer mosaics.
fn raw_score(choice: &str) -> Option<u32> {
    let raw = choice.contains("raw") || choice.contains("nef");
    if !raw || SECOND_FILE.iter().any(|w| choice.contains(w)) {
        return None;
    }
    match choice {
        "mraw" | "sraw" => None,
        "craw" => Some(1),
        _ => Some(2),
    }
}

/// How good a lower-case choice is as a JPEG-only format; None when it is not one.
fn jpeg_score(choice: &str) -> Option<u32> {
    let canon_size = CANON_JPEG_SIZES.contains(&choice.strip_prefix('c').unwrap_or(choice));
    let jpeg = (choice.contains("jpeg") || choice.contains("jpg") || choice.contains("fine"))
        || canon_size;
    if !jpeg || choice.contains("raw") || choice.contains("nef") {
        return None;
    }
    let fine = choice.contains("fine") || (canon_size && !choice.starts_with('c'));
    let large = choice.contains("large") || choice.starts_with('l');
    Some(u32::from(fine) * 2 + u32::from(large))
}

/// What the camera offers, read from its widgets when opened.
#[derive(Debug, Clone, PartialEq)]
struct Offer {
    shutter_key: String,
    shutter: ShutterChoices,
    /// ISO widget and its numeric choices; None: no ISO control.
    iso: Option<(String, Vec<(String, u32)>)>,
    format: FormatChoices,
    /// What the camera delivers, RAW first where it offers both.
    formats: Vec<PixelFormat>,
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
    /// Levels of the last RAW file, for the settings of the next RAW frames.
    last_raw_levels: Option<Levels>,
}

/// Black and white levels of frames, and the bits the white level needs.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Levels {
    black: f64,
    white: f64,
    bit_depth: u32,
}

impl Gphoto2Camera {
    /// Levels of the next RAW frames: the last RAW file's, else the configured `bit_depth`'s.
    fn raw_levels(&self) -> Levels {
        self.last_raw_levels.unwrap_or(Levels {
            black: 0.0,
            white: f64::from((1u32 << self.config.bit_depth) - 1),
            bit_depth: self.config.bit_depth,
        })
    }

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
            last_raw_levels: None,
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

    /// Set the image-format choice for `format`, where the camera has the setting.
    fn set_format(&self, format: PixelFormat) -> Result<(), DeviceError> {
        let id = &self.info.id;
        if !self.offer.formats.contains(&format) {
            let why = match (self.config.format, &self.offer.format.key) {
                (Some(only), _) => {
                    format!(
                        "option `format` says it delivers {} only",
                        format_name(only)
                    )
                }
                (None, Some(key)) => format!(
                    "its `{key}` setting has no {}-only choice",
                    format_name(format)
                ),
                (None, None) => "it has no image-format setting, so it counts as delivering \
                    JPEG; set option `format = \"raw\"` if its body is set to RAW"
                    .to_owned(),
            };
            return Err(DeviceError::unsupported(
                id,
                format!("format {}: {why}", pixel_format_name(format)),
            ));
        }
        if let (Some(key), Some(choice)) =
            (&self.offer.format.key, self.offer.format.choice(format))
        {
            let camera = self.camera()?;
            if let Some((key, widget)) = radio(camera, &[key.as_str()]) {
                let back = set_radio(id, camera, &key, &widget, choice)?;
                if back != choice {
                    return Err(DeviceError::new(
                        DeviceErrorKind::Protocol,
                        id,
                        format!("{key} read back as `{back}` after setting `{choice}`"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Take the exposure and return where the camera put the file; a bulb exposure is closed
    /// early (`Cancelled`) once `interrupted` says so.
    fn expose(
        &self,
        plan: &ExposurePlan,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<(String, String), DeviceError> {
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
                let open = Duration::from_secs_f64(*seconds);
                let held = hold_open(open, interrupted);
                bulb(false)?;
                if held < open {
                    // The camera still writes what it took; it is not downloaded.
                    let _ = self.wait_for_file();
                    return Err(DeviceError::new(
                        DeviceErrorKind::Cancelled,
                        id,
                        format!(
                            "bulb exposure closed after {:.2} s of {:.2} s: interrupted",
                            held.as_secs_f64(),
                            open.as_secs_f64()
                        ),
                    ));
                }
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

/// Pick the detected camera the options name (first one otherwise): `port` as libgphoto2
/// means it (see [`port_matches`]), then `model` among the cameras on it.
fn choose(
    id: &str,
    config: &Gphoto2Config,
    detected: &[CameraDescriptor],
) -> Result<CameraDescriptor, DeviceError> {
    let fits = |d: &&CameraDescriptor| {
        config
            .port
            .as_deref()
            .is_none_or(|p| port_matches(p, &d.port))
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
    let formats = format.formats(config.format);
    tracing::debug!(camera = %id, ?format, ?formats, "image formats");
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
        formats,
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

/// Name of a pixel format as the API and configuration spell it.
fn pixel_format_name(format: PixelFormat) -> &'static str {
    match format {
        PixelFormat::RawLinear => "raw_linear",
        PixelFormat::Rgb8 => "rgb8",
    }
}

/// The camera file format behind a pixel format.
fn format_name(format: PixelFormat) -> &'static str {
    match format {
        PixelFormat::RawLinear => "RAW",
        PixelFormat::Rgb8 => "JPEG",
    }
}

/// A downloaded file decoded into frame data.
#[derive(Debug)]
enum Decoded {
    Jpeg {
        width: u32,
        height: u32,
        data: Vec<u8>,
    },
    Raw(LinearRgb16),
}

/// What a downloaded file holds, by its content: JPEGs start with their SOI marker; anything
/// else goes to the RAW decoder, which knows CR2, CR3, NEF, ARW, DNG and more by content too.
fn file_format(file: &DownloadedFile) -> PixelFormat {
    if file.data.starts_with(&[0xFF, 0xD8, 0xFF]) {
        PixelFormat::Rgb8
    } else {
        PixelFormat::RawLinear
    }
}

/// Decode `file`, which must hold the `asked` format; RAW frames are cut to `size` (centred),
/// or keep the sensor's active area where the size is unknown (0 × 0).
fn decode(
    id: &str,
    file: &DownloadedFile,
    asked: PixelFormat,
    size: (u32, u32),
) -> Result<Decoded, DeviceError> {
    let held = file_format(file);
    // Unsupported, not Protocol: resetting the camera would not change its image format.
    if held != asked {
        return Err(DeviceError::new(
            DeviceErrorKind::Unsupported,
            id,
            format!(
                "downloaded {} is a {} file, but {} frames were asked for; the camera's image \
                 format was changed on its body or did not take",
                file.name,
                format_name(held),
                pixel_format_name(asked)
            ),
        ));
    }
    match held {
        PixelFormat::Rgb8 => {
            let image = image::load_from_memory_with_format(&file.data, image::ImageFormat::Jpeg)
                .map_err(|e| {
                    DeviceError::new(
                        DeviceErrorKind::Corrupted,
                        id,
                        format!("downloaded {} does not decode: {e}", file.name),
                    )
                })?
                .to_rgb8();
            Ok(Decoded::Jpeg {
                width: image.width(),
                height: image.height(),
                data: image.into_raw(),
            })
        }
        PixelFormat::RawLinear => {
            let mosaic = raw::decode_downloaded(file).map_err(|e| {
                let kind = match e {
                    RawError::Unsupported { .. } => DeviceErrorKind::Unsupported,
                    RawError::Corrupt { .. } => DeviceErrorKind::Corrupted,
                };
                DeviceError::new(kind, id, format!("downloaded {e}")).with_source(e)
            })?;
            let size = match size {
                (0, _) | (_, 0) => (mosaic.width, mosaic.height),
                size => size,
            };
            mosaic.linear_rgb16(size).map(Decoded::Raw).ok_or_else(|| {
                DeviceError::new(
                    DeviceErrorKind::Unsupported,
                    id,
                    format!(
                        "downloaded {}: its RAW image ({}×{}) is smaller than the camera's \
                         frames ({}×{}); set options `width` and `height` to the RAW size",
                        file.name, mosaic.width, mosaic.height, size.0, size.1
                    ),
                )
            })
        }
    }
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

/// How often a bulb exposure looks whether it is to end early.
const BULB_POLL: Duration = Duration::from_millis(20);

/// Keep the shutter open for `open`, or until `interrupted` says so; how long it stayed open.
fn hold_open(open: Duration, interrupted: &dyn Fn() -> bool) -> Duration {
    let start = Instant::now();
    loop {
        let held = start.elapsed();
        if held >= open {
            return open;
        }
        if interrupted() {
            return held;
        }
        std::thread::sleep(BULB_POLL.min(open - held));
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
            formats: offer.formats.clone(),
            bit_depth: if offer.formats.contains(&PixelFormat::RawLinear) {
                self.raw_levels().bit_depth
            } else {
                8
            },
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
        let levels = match settings.format {
            PixelFormat::RawLinear => self.raw_levels(),
            PixelFormat::Rgb8 => Levels {
                black: 0.0,
                white: 255.0,
                bit_depth: 8,
            },
        };
        let frame_settings = FrameSettings {
            exposure_s,
            iso,
            format: settings.format,
            bit_depth: levels.bit_depth,
            black_level: levels.black,
            white_level: levels.white,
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
        self.capture_interruptible(&|| false)
    }

    fn capture_interruptible(
        &mut self,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<Frame, DeviceError> {
        let id = self.info.id.clone();
        let applied = self.applied.clone().ok_or_else(|| {
            DeviceError::new(
                DeviceErrorKind::Other,
                &id,
                "configure the camera before capturing",
            )
        })?;
        let (folder, name) = self.expose(&applied.plan, interrupted)?;
        let file = self.download(&folder, &name)?;
        self.drain_events()?;
        let mut settings = applied.settings;
        let (width, height, data) = match decode(&id, &file, settings.format, self.offer.size)? {
            Decoded::Jpeg {
                width,
                height,
                data,
            } => (width, height, FrameData::U8(data)),
            Decoded::Raw(rgb) => {
                let levels = Levels {
                    black: rgb.black,
                    white: rgb.white,
                    bit_depth: rgb.bit_depth,
                };
                if levels.bit_depth > self.config.bit_depth {
                    tracing::warn!(
                        camera = %id,
                        "{name} has {} significant bits; set option `bit_depth` to it",
                        levels.bit_depth
                    );
                }
                settings.black_level = levels.black;
                settings.white_level = levels.white;
                settings.bit_depth = levels.bit_depth;
                self.last_raw_levels = Some(levels);
                (rgb.width, rgb.height, FrameData::U16(rgb.data))
            }
        };
        let sequence = self.sequence;
        self.sequence += 1;
        tracing::debug!(camera = %id, file = %name, width, height, sequence, "frame downloaded");
        Ok(Frame {
            width,
            height,
            data,
            settings,
            sequence,
            reference_radiance: None,
            original: Some(file),
        })
    }

    fn capture_dark(&mut self) -> Result<Frame, DeviceError> {
        Err(DeviceError::unsupported(
            &self.info.id,
            "a gphoto2 camera cannot cover its own lens; the daemon asks a person to cap it",
        ))
    }

    /// Close the camera (gp_camera_exit), detect it again (its model on its port, else its
    /// model on the port a USB reset may have moved it to: the same bus, a new device number),
    /// re-open it, and apply the options and last settings again.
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
        let (model, port) = (&self.descriptor.model, &self.descriptor.port);
        let descriptor = detected
            .iter()
            .find(|d| d.model == *model && port_matches(port, &d.port))
            .or_else(|| {
                detected
                    .iter()
                    .find(|d| d.model == *model && port_after_reset(port, &d.port))
            })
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

    /// A bulb exposure ends within a poll of the interruption, and runs its full time without.
    #[test]
    fn a_bulb_exposure_is_closed_when_interrupted() {
        let open = Duration::from_secs(5);
        let start = Instant::now();
        let held = hold_open(open, &|| start.elapsed() > Duration::from_millis(100));
        assert!(held < Duration::from_millis(300), "held {held:?}");
        assert!(start.elapsed() < Duration::from_millis(300));
        assert_eq!(
            hold_open(Duration::from_millis(50), &|| false),
            Duration::from_millis(50)
        );
    }

    #[test]
    fn sizes_and_f_numbers_parse() {
        assert_eq!(parse_size("6000x4000"), Some((6000, 4000)));
        assert_eq!(parse_size("Large"), None);
        assert_eq!(parse_f_number("f/5.6"), Some(5.6));
        assert_eq!(parse_f_number("8"), Some(8.0));
        assert_eq!(parse_f_number("implicit auto"), None);
    }

    /// The RAW-only and JPEG-only choices picked from `choices`, and the formats offered.
    fn check_choices(choices: &[&str], raw: Option<&str>, jpeg: Option<&str>) {
        let list: Vec<String> = choices.iter().map(|c| c.to_string()).collect();
        let f = FormatChoices::from_choices("imageformat".into(), &list);
        assert_eq!(
            (f.raw.as_deref(), f.jpeg.as_deref()),
            (raw, jpeg),
            "{choices:?}"
        );
        let mut formats = Vec::new();
        formats.extend(raw.map(|_| PixelFormat::RawLinear));
        formats.extend(jpeg.map(|_| PixelFormat::Rgb8));
        if formats.is_empty() {
            formats.push(PixelFormat::Rgb8);
        }
        assert_eq!(f.formats(None), formats, "{choices:?}");
        // Option `format` keeps the camera to one format (an X-Trans body to JPEG).
        assert_eq!(f.formats(Some(PixelFormat::Rgb8)), [PixelFormat::Rgb8]);
    }

    #[test]
    fn raw_only_and_jpeg_only_choices_are_picked_from_what_cameras_report() {
        // Canon PowerShot / older EOS quality names.
        check_choices(
            &[
                "RAW + Large Fine JPEG",
                "Large Normal JPEG",
                "RAW",
                "Large Fine JPEG",
                "Small Fine JPEG",
            ],
            Some("RAW"),
            Some("Large Fine JPEG"),
        );
        // Canon EOS image formats: sizes, and RAW combinations joined with " + ".
        check_choices(
            &[
                "L", "cL", "M", "S1", "RAW + L", "mRAW", "sRAW", "cRAW", "RAW", "cRAW + L",
            ],
            Some("RAW"),
            Some("L"),
        );
        check_choices(
            &["cL", "mRAW", "cRAW", "cRAW + L"],
            Some("cRAW"),
            Some("cL"),
        );
        // Nikon image quality.
        check_choices(
            &[
                "JPEG Basic",
                "JPEG Normal",
                "JPEG Fine",
                "TIFF (RGB)",
                "NEF (Raw)",
                "NEF+Basic",
                "NEF+Fine",
            ],
            Some("NEF (Raw)"),
            Some("JPEG Fine"),
        );
        // Sony image quality, Fuji and Olympus image formats.
        check_choices(
            &[
                "Standard",
                "Fine",
                "Extra Fine",
                "RAW",
                "RAW+JPEG (Std)",
                "RAW+HEIF (Fine)",
            ],
            Some("RAW"),
            Some("Extra Fine"),
        );
        check_choices(
            &[
                "Fine",
                "Normal",
                "RAW",
                "RAW + JPEG Fine",
                "RAW + JPEG Normal",
            ],
            Some("RAW"),
            Some("Fine"),
        );
        check_choices(
            &["Large Fine JPEG", "Large Fine JPEG+RAW", "RAW"],
            Some("RAW"),
            Some("Large Fine JPEG"),
        );
        check_choices(
            &["RAW & JPEG", "RAW Only", "JPEG Only"],
            Some("RAW Only"),
            Some("JPEG Only"),
        );
        // Only combinations: no RAW-only choice, and JPEG stays.
        check_choices(&["NEF+Fine", "JPEG Fine"], None, Some("JPEG Fine"));
        // Nothing recognised: the option's format.
        check_choices(&["Mode 1", "Mode 2"], None, None);
        let none = FormatChoices::default();
        assert_eq!(none.formats(None), [PixelFormat::Rgb8]);
        assert_eq!(
            none.formats(Some(PixelFormat::RawLinear)),
            [PixelFormat::RawLinear]
        );
    }

    /// A small DNG and the sensor it was written from.
    fn test_dng() -> (crate::raw::tests::Sensor, DownloadedFile) {
        let sensor = crate::raw::tests::Sensor {
            width: 12,
            height: 10,
            pattern: "RGGB",
            black: [600; 4],
            white: 15000,
            active: None,
            planes: Some([[100, 30, 7], [400, 11, 50], [900, 3, 3]]),
        };
        let data = sensor.dng(false);
        (
            sensor,
            DownloadedFile {
                name: "DSC_0007.NEF".into(),
                data,
            },
        )
    }

    fn test_jpeg() -> DownloadedFile {
        let image =
            image::RgbImage::from_fn(8, 6, |x, y| image::Rgb([x as u8 * 20, y as u8 * 30, 99]));
        let mut data = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut data, 100)
            .encode_image(&image)
            .unwrap();
        DownloadedFile {
            name: "IMG_0001.JPG".into(),
            data,
        }
    }

    #[test]
    fn downloads_decode_by_their_content_into_the_format_asked() {
        let (sensor, dng) = test_dng();
        let Decoded::Raw(rgb) = decode("dslr", &dng, PixelFormat::RawLinear, (0, 0)).unwrap()
        else {
            panic!("a DNG decodes as RAW")
        };
        assert_eq!((rgb.width, rgb.height), (12, 10));
        assert_eq!((rgb.black, rgb.white, rgb.bit_depth), (600.0, 15000.0, 14));
        for (x, y) in [(0, 0), (5, 3), (11, 9)] {
            let got = rgb.data[(y * 12 + x) * 3 + sensor.color(x, y)];
            assert_eq!(got, sensor.dn(x, y), "photosite ({x}, {y})");
        }
        // Cut to the camera's frame size, centred at an even offset.
        let Decoded::Raw(cut) = decode("dslr", &dng, PixelFormat::RawLinear, (8, 6)).unwrap()
        else {
            panic!("RAW")
        };
        assert_eq!((cut.width, cut.height), (8, 6));
        assert_eq!(
            cut.data[..3],
            rgb.data[(2 * 12 + 2) * 3..(2 * 12 + 2) * 3 + 3]
        );
        let err = decode("dslr", &dng, PixelFormat::RawLinear, (14, 10)).unwrap_err();
        assert_eq!(
            (err.kind, err.device.as_str()),
            (DeviceErrorKind::Unsupported, "dslr")
        );
        assert!(
            err.message.contains("DSC_0007.NEF") && err.message.contains("12×10"),
            "{}",
            err.message
        );

        let jpeg = test_jpeg();
        let Decoded::Jpeg {
            width,
            height,
            data,
        } = decode("dslr", &jpeg, PixelFormat::Rgb8, (8, 6)).unwrap()
        else {
            panic!("a JPEG decodes as JPEG")
        };
        assert_eq!((width, height, data.len()), (8, 6, 8 * 6 * 3));
        assert!(
            data[(5 * 8 + 7) * 3].abs_diff(140) <= 4,
            "{}",
            data[(5 * 8 + 7) * 3]
        );

        // The other format than asked: a typed error naming the device and the file.
        for (file, asked, held) in [
            (&jpeg, PixelFormat::RawLinear, "JPEG"),
            (&dng, PixelFormat::Rgb8, "RAW"),
        ] {
            let err = decode("dslr", file, asked, (8, 6)).unwrap_err();
            assert_eq!(
                (err.kind, err.device.as_str()),
                (DeviceErrorKind::Unsupported, "dslr")
            );
            assert!(
                err.message.contains(&file.name) && err.message.contains(&format!("a {held} file")),
                "{}",
                err.message
            );
        }
        // Neither JPEG nor RAW: the RAW decoder's refusal, naming the file.
        let text = DownloadedFile {
            name: "NOTES.TXT".into(),
            data: b"no image".to_vec(),
        };
        let err = decode("dslr", &text, PixelFormat::RawLinear, (0, 0)).unwrap_err();
        assert_eq!(err.device, "dslr");
        assert!(err.message.contains("NOTES.TXT"), "{}", err.message);
        let mut cut = dng.clone();
        cut.data.truncate(cut.data.len() - 10);
        let err = decode("dslr", &cut, PixelFormat::RawLinear, (0, 0)).unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Corrupted, "{}", err.message);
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
