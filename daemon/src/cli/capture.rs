//! `lumitexel capture`: place axes and lamp, then take one capture in-process with the same
//! code as `POST /api/v1/captures`, showing a progress bar and asking the operator's prompts
//! (manual devices, a lens to cap by hand) on the terminal; prints the capture folder.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lumitexel_daemon::prompts::PromptQueue;
use lumitexel_daemon::{Rig, Storage, config, motion};
use lumitexel_protocol::{
    AxisMotion, CaptureRequest, DarkLibraryMode, DeviceStatus, Event, PixelFormat, RegisterRequest,
};
use tokio::sync::broadcast;

use super::terminal_prompts::TerminalPrompts;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LampSwitch {
    On,
    Off,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Linear 16-bit sensor values
    Raw,
    /// 8-bit values through the camera's response curve
    Rgb8,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DarkLibrary {
    /// Use stored master darks that match; take and store the missing ones
    Reuse,
    /// Take every dark again and replace the stored masters
    Refresh,
    /// Take the darks for this capture only
    Off,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig configuration (TOML); without it, the built-in simulated turntable rig
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Data directory; the capture goes to DIR/captures/<id>/
    #[arg(long, value_name = "DIR", default_value = "lumitexel-data")]
    pub data: PathBuf,
    /// Camera id (default: the rig's only camera)
    #[arg(long, value_name = "ID")]
    pub camera: Option<String>,
    /// Exposure time in seconds; repeat for a bracket
    #[arg(
        long = "exposure",
        value_name = "S",
        required_unless_present = "auto_bracket",
        allow_negative_numbers = true
    )]
    pub exposures_s: Vec<f64>,
    /// Choose the bracket from a metering frame instead of --exposure
    #[arg(long, conflicts_with = "exposures_s")]
    pub auto_bracket: bool,
    /// Spacing of the automatic bracket, stops (default 2)
    #[arg(long, value_name = "EV", requires = "auto_bracket")]
    pub ev_step: Option<f64>,
    /// ISO (default: 100 where offered)
    #[arg(long, value_name = "N")]
    pub iso: Option<u32>,
    /// Dark frames per exposure
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub darks: u32,
    /// What --darks do with the camera's dark library in DIR/darks/<camera>/ (RAW frames)
    #[arg(long, value_name = "reuse|refresh|off", default_value = "reuse")]
    pub dark_library: DarkLibrary,
    /// Pixel format of the frames (default: the camera's own, RAW where offered)
    #[arg(long, value_name = "raw|rgb8")]
    pub format: Option<Format>,
    /// Merge the bracket into hdr.exr
    #[arg(long)]
    pub hdr: bool,
    /// Move an axis first: degrees for rotary axes, metres for linear ones; repeatable
    #[arg(long = "move", value_name = "AXIS=VALUE")]
    pub moves: Vec<String>,
    /// Switch every lamp on (at its last intensity) or off first
    #[arg(long, value_name = "on|off")]
    pub lamp: Option<LampSwitch>,
    /// Register the HDR's silhouette to the mesh (implies --hdr); writes registration.json
    #[arg(long)]
    pub register: bool,
    /// Mesh to register to (.obj or .ply); the simulated camera defaults to its object
    #[arg(long, value_name = "FILE", requires = "register")]
    pub mesh: Option<PathBuf>,
    /// Intrinsics JSON for the registration; else the camera's configured or simulated ones
    #[arg(long, value_name = "FILE", requires = "register")]
    pub intrinsics: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = config::load(args.config.as_deref())?;
    let storage = Arc::new(Storage::open(&args.data)?);
    let record = super::runtime()?.block_on(async {
        let (events, _) = broadcast::channel(1024);
        let rig = super::open_rig(&config, events.clone()).await?;
        let progress = tokio::spawn(follow(events.subscribe(), rig.prompts().clone()));
        for spec in &args.moves {
            place(&rig, spec).await?;
        }
        if let Some(switch) = args.lamp {
            for lamp in rig.devices().iter().filter_map(|d| d.lamp().ok()) {
                let intensity = match lamp.last_status() {
                    Some(DeviceStatus::Lamp(s)) if s.intensity > 0.0 => s.intensity,
                    _ => 1.0,
                };
                lamp.lamp_set(switch == LampSwitch::On, intensity).await?;
            }
        }
        let camera = match &args.camera {
            Some(id) => id.clone(),
            None => rig
                .only_camera()
                .map_err(|e| anyhow::anyhow!("{e}; choose one with --camera"))?,
        };
        let request = CaptureRequest {
            camera,
            exposures_s: args.exposures_s.clone(),
            auto_bracket: args.auto_bracket,
            iso: args.iso,
            darks: args.darks,
            dark_library: match args.dark_library {
                DarkLibrary::Reuse => DarkLibraryMode::Reuse,
                DarkLibrary::Refresh => DarkLibraryMode::Refresh,
                DarkLibrary::Off => DarkLibraryMode::Off,
            },
            hdr: args.hdr,
            format: args.format.map(|f| match f {
                Format::Raw => PixelFormat::RawLinear,
                Format::Rgb8 => PixelFormat::Rgb8,
            }),
            ev_step: args.ev_step,
            register: args.register.then(|| RegisterRequest {
                mesh: args.mesh.as_ref().map(|p| p.display().to_string()),
                intrinsics: args.intrinsics.as_ref().map(|p| p.display().to_string()),
                start: None,
            }),
        };
        let result = lumitexel_daemon::capture::run(rig.clone(), storage.clone(), request).await;
        progress.abort();
        anyhow::Ok(result?)
    })?;
    let folder = storage.root().join("captures").join(&record.id);
    println!("{}", folder.display());
    Ok(())
}

/// `AXIS=VALUE`: move the axis there and wait for it.
async fn place(rig: &Rig, spec: &str) -> anyhow::Result<()> {
    let (id, value) = spec
        .split_once('=')
        .with_context(|| format!("--move `{spec}`: write AXIS=VALUE"))?;
    let value: f64 = value
        .trim()
        .parse()
        .with_context(|| format!("--move `{spec}`: `{value}` is not a number"))?;
    let axis = rig.device(id.trim())?;
    let position = match motion::axis_limits(axis)?.motion {
        AxisMotion::Rotary => value.to_radians(),
        AxisMotion::Linear => value,
    };
    let status = motion::move_to(axis, position, true).await?;
    tracing::info!(axis = id, position = status.position, "placed");
    Ok(())
}

/// Show the capture's progress and put each operator prompt to the person at the terminal.
async fn follow(mut events: broadcast::Receiver<Event>, prompts: Arc<PromptQueue>) {
    let bar = ProgressBar::hidden();
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} capture {msg} [{bar:30}] {pos}/{len} frames ({elapsed})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let mut terminal = TerminalPrompts::default();
    let mut started = false;
    loop {
        let event = tokio::select! {
            line = terminal.next_line(), if terminal.waiting() => {
                terminal.answer(&prompts, line);
                None
            }
            event = events.recv() => Some(event),
        };
        match event {
            None => {}
            Some(Ok(Event::PromptOpened { prompt })) => {
                bar.set_draw_target(ProgressDrawTarget::hidden());
                terminal.opened(prompt);
            }
            Some(Ok(Event::PromptClosed { closed })) => terminal.closed(&closed),
            Some(Ok(Event::CaptureStarted {
                capture, frames, ..
            })) => {
                started = true;
                bar.set_length(u64::from(frames));
                bar.set_message(capture);
            }
            Some(Ok(Event::FrameStored { index, of, .. })) => {
                bar.set_length(u64::from(of));
                bar.set_position(u64::from(index) + 1);
            }
            Some(Ok(Event::CaptureRegistering { capture })) => {
                bar.set_message(format!("{capture}: registering to the mesh"));
                bar.enable_steady_tick(std::time::Duration::from_millis(200));
            }
            Some(Ok(Event::CaptureDone { .. }) | Ok(Event::CaptureFailed { .. })) => {
                bar.finish_and_clear();
                return;
            }
            Some(Ok(_) | Err(broadcast::error::RecvError::Lagged(_))) => {}
            Some(Err(broadcast::error::RecvError::Closed)) => return,
        }
        if started && !terminal.waiting() && bar.is_hidden() {
            bar.set_draw_target(ProgressDrawTarget::stderr());
        }
    }
}
