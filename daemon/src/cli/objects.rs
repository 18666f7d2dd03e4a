//! `lumitexel objects`: the built-in objects, and exporting one with its ground-truth material maps.

use std::path::PathBuf;

use anyhow::Context;
use lumitexel_core::objects::{BUILTIN_NAMES, builtin};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Print the names of the built-in objects
    List,
    /// Write an object's mesh (.obj or .ply) and its material maps beside it
    Export {
        /// Built-in object name (see `lumitexel objects list`)
        name: String,
        /// Mesh file to write; the extension chooses the format
        file: PathBuf,
        /// Width and height of the material maps in texels (at most core's export limit)
        #[arg(long, value_name = "N", default_value_t = 1024)]
        texture_size: u32,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::List => {
            for name in BUILTIN_NAMES {
                println!("{name}");
            }
        }
        Command::Export {
            name,
            file,
            texture_size,
        } => {
            let object = builtin(&name).with_context(|| {
                format!(
                    "unknown object `{name}`; built-in objects: {}",
                    BUILTIN_NAMES.join(", ")
                )
            })?;
            let written = lumitexel_core::export::export_object(&object, &file, texture_size)
                .with_context(|| format!("exporting `{name}`"))?;
            for path in written {
                println!("{}", path.display());
            }
        }
    }
    Ok(())
}
