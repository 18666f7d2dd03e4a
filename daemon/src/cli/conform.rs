//! `lumitexel conform`: open the rig in-process, run the conformance checks on every device
//! (or one), print a pass/fail table and fail when any check failed; a device that cannot be
//! opened fails its `open` check and the others are still checked.

use std::path::PathBuf;

use anyhow::bail;
use lumitexel_daemon::config;
use lumitexel_daemon::conform::{self, Outcome, Report};
use tokio::sync::broadcast;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig configuration (TOML); without it, the built-in simulated turntable rig
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Check only this device (its id in the configuration)
    #[arg(value_name = "DEVICE")]
    pub device: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = config::load(args.config.as_deref())?;
    let report = super::runtime()?.block_on(async {
        let (events, _) = broadcast::channel(256);
        let (rig, unopened) = super::open_available_rig(&config, events).await?;
        anyhow::Ok(conform::run(&rig, &unopened, args.device.as_deref()).await?)
    })?;
    print!("{}", table(&report));
    let (passed, failed, skipped) = (
        report.count(Outcome::Pass),
        report.count(Outcome::Fail),
        report.count(Outcome::Skip),
    );
    println!("{passed} passed, {failed} failed, {skipped} skipped");
    if failed > 0 {
        let names: Vec<String> = report
            .failures()
            .map(|c| format!("{} {}", c.device, c.check))
            .collect();
        bail!("{failed} conformance checks failed: {}", names.join(", "));
    }
    Ok(())
}

fn table(report: &Report) -> String {
    let rows: Vec<[String; 4]> = report
        .checks
        .iter()
        .map(|c| {
            [
                c.device.clone(),
                c.check.to_owned(),
                c.outcome.as_str().to_owned(),
                c.detail.clone(),
            ]
        })
        .collect();
    super::table::aligned(["DEVICE", "CHECK", "RESULT", "DETAIL"], &rows)
}
