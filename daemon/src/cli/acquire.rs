//! `lumitexel acquire`: a whole acquisition session in-process: plan a view, move the rig,
//! capture, register, update, until the planner says stop; then the model. Progress bars on
//! the terminal; the session folder in `--out`. `--resume DIR` goes on with a session that was
//! cut off.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use lumitexel_core::reconstruct::Progress;
use lumitexel_daemon::config::{self, RigConfig};
use lumitexel_daemon::session::{
    self, Manifest, Observer, Outcome, SessionFolder, SessionOptions, Step,
};
use tokio::sync::broadcast;

use super::progress::Bar;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig configuration (TOML); without it, the built-in simulated turntable rig
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Built-in object to put on the simulated turntable (`lumitexel objects`)
    #[arg(long, value_name = "NAME", conflicts_with = "mesh")]
    pub object: Option<String>,
    /// Mesh of the object on a real rig (.obj or .ply, metres)
    #[arg(long, value_name = "FILE")]
    pub mesh: Option<PathBuf>,
    /// Who chooses the views: uncertainty, uniform, random or expert
    #[arg(long, value_name = "P", default_value = "uncertainty")]
    pub planner: String,
    /// View budget
    #[arg(long, value_name = "N", default_value_t = SessionOptions::default().views)]
    pub views: usize,
    /// Stop before the budget when a view gains no rank and shrinks the measured texels' ‖CoV‖
    /// by less than this share (0: use the whole budget)
    #[arg(long, value_name = "SHARE", default_value_t = 0.0)]
    pub threshold: f64,
    /// Seed of the planner (and of the simulated rig's noise): same seed, same session
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// Planning atlas side, texels
    #[arg(long, value_name = "N", default_value_t = SessionOptions::default().planning_atlas)]
    pub planning_atlas: u32,
    /// Model atlas side, texels
    #[arg(long, value_name = "N", default_value_t = SessionOptions::default().model_atlas)]
    pub model_atlas: u32,
    /// Materials to split into (default: chosen by the split criterion)
    #[arg(long, value_name = "N")]
    pub materials: Option<usize>,
    /// A person places camera and lamp for every view; on the simulated rig a simulated person
    /// does, with errors of up to ±5° and ±10 % of the distance (on a real rig, run the session
    /// under `lumitexel serve` and confirm each placement on the dashboard)
    #[arg(long)]
    pub manual: bool,
    /// Dark frames per exposure
    #[arg(long, value_name = "N", default_value_t = SessionOptions::default().darks)]
    pub darks: u32,
    /// Simulated objects: noise-free views held out to score the model
    #[arg(long, value_name = "N", default_value_t = SessionOptions::default().heldout)]
    pub heldout: usize,
    /// Session folder (created; must not hold a session)
    #[arg(long, value_name = "DIR", default_value = "lumitexel-session")]
    pub out: PathBuf,
    /// Go on with the session in DIR (cut off by a crash or a fault); other options are its own
    #[arg(long, value_name = "DIR", conflicts_with = "out")]
    pub resume: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (folder, config) = match &args.resume {
        Some(dir) => resume(dir)?,
        None => create(&args)?,
    };
    let path = folder.path.clone();
    let outcome = super::runtime()?.block_on(async {
        let (events, _) = broadcast::channel(1024);
        let rig = super::open_rig(&config, events).await?;
        let observer = Bars::new(folder.manifest.options.views);
        let control = session::Control::default();
        let outcome = session::run(rig, folder, &observer, &control).await;
        observer.finish();
        anyhow::Ok(outcome?)
    })?;
    match outcome {
        Outcome::Done(report) => {
            eprintln!(
                "{} views ({} registered), stopped: {}; model in {}",
                report.views_captured,
                report.views_registered,
                report.stop.as_deref().unwrap_or("-"),
                path.join("model").display()
            );
            println!("{}", path.display());
            Ok(())
        }
        Outcome::Paused { fault } => bail!(
            "the session paused: {}; go on with `lumitexel acquire --resume {}`",
            fault.as_deref().unwrap_or("asked to"),
            path.display()
        ),
        Outcome::Aborted => bail!("the session in {} was aborted", path.display()),
    }
}

/// The rig as the session runs it: the simulated rig's object and seed from the options.
fn rig_config(mut config: RigConfig, options: &SessionOptions) -> RigConfig {
    if config.uses_simulator() {
        if let Some(object) = &options.object {
            config.simulation.object = Some(object.clone());
        }
        config.simulation.seed = options.seed;
    }
    config
}

fn create(args: &Args) -> anyhow::Result<(SessionFolder, RigConfig)> {
    let config = config::load(args.config.as_deref())?;
    let object = match (&args.object, &args.mesh) {
        (Some(name), _) => Some(name.clone()),
        (None, None) if config.uses_simulator() => config.simulation.object.clone(),
        _ => None,
    };
    let options = SessionOptions {
        object,
        mesh: args.mesh.as_ref().map(|m| absolute(m)),
        planner: args.planner.clone(),
        views: args.views,
        threshold: args.threshold,
        seed: args.seed,
        planning_atlas: args.planning_atlas,
        model_atlas: args.model_atlas,
        materials: args.materials,
        darks: args.darks,
        heldout: args.heldout,
        manual: args.manual,
        // On the simulated rig a simulated person answers what a person would be asked.
        simulated_operator: args.manual || !config.manual_axes().is_empty(),
        ..SessionOptions::default()
    };
    if !config.uses_simulator() {
        if args.manual {
            bail!(
                "--manual: on a real rig a person confirms each placement on the dashboard: start the session there (`lumitexel serve`, POST /api/v1/sessions with \"manual\": true)"
            );
        }
        if let Some(axis) = config.manual_axes().first() {
            bail!(
                "axis `{axis}` is placed by hand: a person confirms its placements on the dashboard; start the session there (`lumitexel serve`, POST /api/v1/sessions)"
            );
        }
    }
    let manual_axes = !config.manual_axes().is_empty();
    lumitexel_daemon::session::options::check(&options)
        .and_then(|()| lumitexel_daemon::session::options::check_operator(&options, manual_axes))
        .map_err(|(field, message)| anyhow::anyhow!("--{}: {message}", field.replace('_', "-")))?;
    let text = match &args.config {
        Some(path) => {
            std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?
        }
        None => lumitexel_daemon::DEFAULT_RIG_TOML.to_owned(),
    };
    let manifest = Manifest {
        format: 1,
        rig: config.name.clone(),
        config_file: args.config.as_ref().map(|p| absolute(p)),
        config: text,
        options: options.clone(),
    };
    let folder = SessionFolder::create(&args.out, manifest)?;
    Ok((folder, rig_config(config, &options)))
}

fn resume(dir: &Path) -> anyhow::Result<(SessionFolder, RigConfig)> {
    let folder = SessionFolder::open(dir)?;
    let manifest = &folder.manifest;
    let config = match &manifest.config_file {
        Some(file) if Path::new(file).is_file() => config::load(Some(Path::new(file)))?,
        _ => config::parse(&manifest.config, "the session's rig configuration")?,
    };
    let config = rig_config(config, &manifest.options);
    Ok((folder, config))
}

fn absolute(path: &Path) -> String {
    std::path::absolute(path)
        .unwrap_or_else(|_| path.to_path_buf())
        .display()
        .to_string()
}

/// Two bars: views of the session, and the current long stage (capture, reconstruction).
struct Bars {
    _multi: MultiProgress,
    views: ProgressBar,
    stage: Bar,
}

impl Bars {
    fn new(budget: usize) -> Self {
        let multi = MultiProgress::new();
        let views = multi.add(
            ProgressBar::new(budget as u64).with_style(
                ProgressStyle::with_template("{msg:>40} [{bar:30}] {pos}/{len} views [{elapsed}]")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            ),
        );
        let stage = Bar(multi.add(Bar::new().0));
        Self {
            _multi: multi,
            views,
            stage,
        }
    }

    fn finish(&self) {
        self.views.finish();
        self.stage.0.finish_and_clear();
    }
}

impl Observer for Bars {
    fn step(&self, step: &Step) {
        match step {
            Step::Resuming { views } => self.views.set_position(*views as u64),
            Step::Measured { view, .. } => self.views.set_position(u64::from(*view) + 1),
            Step::Retrying { view, error, .. } => {
                self.views.println(format!("view {view}: {error}"))
            }
            _ => {}
        }
        self.views.set_message(session::describe(step));
    }

    fn progress(&self) -> &dyn Progress {
        &self.stage
    }
}
