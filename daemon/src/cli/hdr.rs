//! `lumitexel hdr DIR`: merge a stored capture folder again from its frames and record
//! (darks included); prints the file written.

use std::path::PathBuf;

use lumitexel_daemon::capture::offline;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Capture folder (holds capture.json and the frames' PNGs)
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// Output EXR (radiance and a "variance" layer); default DIR/merged.exr
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (out, record) = offline::merge_folder(&args.dir, args.out.as_deref())?;
    for note in &record.notes {
        tracing::info!("{note}");
    }
    if record.saturated > 0 || record.unexposed > 0 {
        tracing::warn!(
            saturated = record.saturated,
            unexposed = record.unexposed,
            "some channels were saturated or too dark in every frame"
        );
    }
    println!("{}", out.display());
    Ok(())
}
