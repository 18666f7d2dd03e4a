//! `lumitexel bench plan`: the planners side by side on a built-in object whose materials are
//! known (the estimate each view updates is the truth): the objective and fully measured texels
//! after each view, and pictures; writes `DIR/plan.json` and PNGs.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use lumitexel_core::atlas::{AtlasOptions, build};
use lumitexel_core::kinematics::Kinematics;
use lumitexel_core::planner::pictures::{
    SERIES_COLOURS, log_norm_range, objective_chart, painted_views, uncertainty_atlas,
};
use lumitexel_core::planner::{
    PlanRun, Planner, PlanningState, RunLimits, SearchOptions, Workspace, plan_run, truth_params,
};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use serde::Serialize;

use crate::cli::progress::Bar;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Built-in object: sphere5, figurine or tile
    #[arg(long, default_value = "sphere5")]
    pub object: String,
    /// Planners to compare: uncertainty, uniform, random, expert, or all
    #[arg(long, default_value = "all")]
    pub planner: String,
    /// View budget
    #[arg(long, default_value_t = 20)]
    pub views: usize,
    /// Planning atlas side, texels
    #[arg(long, default_value_t = 128)]
    pub atlas: u32,
    /// Stop when a view gains no rank and shrinks the measured texels' ‖CoV‖ by less than this
    /// share (0: use the whole budget)
    #[arg(long, default_value_t = 0.0)]
    pub threshold: f64,
    /// Camera elevation range, degrees above the turntable plane
    #[arg(long, num_args = 2, default_values_t = [-10.0, 70.0])]
    pub camera_elevation: Vec<f64>,
    /// Lamp elevation range, degrees
    #[arg(long, num_args = 2, default_values_t = [0.0, 80.0])]
    pub light_elevation: Vec<f64>,
    /// Smallest camera–lamp angle seen from the object, degrees
    #[arg(long, default_value_t = 10.0)]
    pub min_separation: f64,
    /// Directions of the discrete search (camera and lamp each)
    #[arg(long, default_value_t = 24)]
    pub directions: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Serialize)]
struct PlannerResult {
    planner: &'static str,
    #[serde(flatten)]
    run: PlanRun,
    /// Mean seconds to propose and add one view.
    seconds_per_view: f64,
    /// Colour of this planner's line in objective.png (RGB).
    colour: [u8; 3],
}

#[derive(Debug, Serialize)]
struct Output {
    object: String,
    atlas_size: u32,
    texels: usize,
    workspace: WorkspaceOut,
    planners: Vec<PlannerResult>,
}

#[derive(Debug, Serialize)]
struct WorkspaceOut {
    camera_elevation_deg: (f64, f64),
    light_elevation_deg: (f64, f64),
    camera_distance_m: f64,
    light_distance_m: f64,
    min_separation_deg: f64,
}

fn write_png(path: &Path, picture: &image::RgbImage) -> anyhow::Result<()> {
    picture
        .save(path)
        .with_context(|| format!("{}", path.display()))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let object = crate::cli::bench_reconstruct::builtin_object(&args.object)?;
    let planners: Vec<Planner> = if args.planner == "all" {
        Planner::ALL.to_vec()
    } else {
        vec![
            args.planner
                .parse()
                .map_err(|e: String| anyhow::anyhow!("--planner {e}"))?,
        ]
    };
    let atlas = build(&object.mesh, args.atlas, &AtlasOptions::default())
        .context("planning atlas of the object")?;
    let params = truth_params(&atlas, &object);
    let bounds = object.mesh.bounds();
    let radius = 0.5 * bounds.size().norm();
    let workspace = Workspace {
        kinematics: Kinematics::manual(
            bounds.centre(),
            (
                4.0 * radius,
                (args.camera_elevation[0], args.camera_elevation[1]),
            ),
            (
                3.5 * radius,
                (args.light_elevation[0], args.light_elevation[1]),
            ),
        ),
        min_separation_deg: args.min_separation,
        lamp_bar: None,
    };
    let options = SearchOptions {
        directions: args.directions,
        ..SearchOptions::default()
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}", args.out.display()))?;
    let texels = atlas.texels.len();
    let bar = Bar::new();
    let mut results = Vec::new();
    let mut states = Vec::new();
    for (k, planner) in planners.iter().enumerate() {
        let mut state = PlanningState::new(atlas.clone(), params.clone());
        let mut rng = Pcg64::seed_from_u64(args.seed);
        let started = Instant::now();
        let limits = RunLimits {
            workspace: workspace.clone(),
            search: options,
            budget: args.views,
            threshold: args.threshold,
        };
        let run = plan_run(&mut state, *planner, &limits, &mut rng, &bar);
        let seconds_per_view = started.elapsed().as_secs_f64() / run.views.len().max(1) as f64;
        results.push(PlannerResult {
            planner: planner.name(),
            run,
            seconds_per_view,
            colour: SERIES_COLOURS[k % SERIES_COLOURS.len()],
        });
        states.push(state);
    }
    bar.0.finish_and_clear();
    // One colour scale over every planner's pictures.
    let range = states
        .iter()
        .map(log_norm_range)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, b| {
            (a.0.min(b.0), a.1.max(b.1))
        });
    let directions = [
        Vector3::new(1.0, 0.0, 0.3),
        Vector3::new(-0.5, 0.87, 0.3),
        Vector3::new(-0.5, -0.87, 0.3),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(0.3, 0.0, -1.0),
    ];
    for (planner, state) in planners.iter().zip(&states) {
        let scale = (512 / args.atlas).max(1);
        write_png(
            &args.out.join(format!("uncertainty-{}.png", planner.name())),
            &uncertainty_atlas(state, range, scale),
        )?;
        write_png(
            &args.out.join(format!("painted-{}.png", planner.name())),
            &painted_views(state, range, &directions, 240),
        )?;
    }
    let series: Vec<Vec<f64>> = results.iter().map(|r| r.run.objective.clone()).collect();
    write_png(
        &args.out.join("objective.png"),
        &objective_chart(&series, 640, 400),
    )?;
    let output = Output {
        object: args.object.clone(),
        atlas_size: args.atlas,
        texels,
        workspace: WorkspaceOut {
            camera_elevation_deg: workspace.camera_elevation_deg(),
            light_elevation_deg: workspace.light_elevation_deg(),
            camera_distance_m: workspace.kinematics.camera.distance_m,
            light_distance_m: workspace.kinematics.lamp.distance_m,
            min_separation_deg: workspace.min_separation_deg,
        },
        planners: results,
    };
    let json = serde_json::to_string_pretty(&output)?;
    std::fs::write(args.out.join("plan.json"), &json)?;
    println!("{json}");
    Ok(())
}
