//! `client`: the rendering client. Until the renderer lands it offers `client inspect-map
//! [FILE]`, which loads a map exactly as the client will (the embedded default when no file is
//! given) and prints what it contains, or the loader's error.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "client", about = "Rendering client for the deferred engine")]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Load a map (.glb, or .gltf with its buffers) and print its contents.
    InspectMap {
        /// Map file; the embedded default arena when omitted.
        file: Option<std::path::PathBuf>,
    },
}

fn main() -> Result<()> {
    let args = Args::parse();
    match args.command {
        Command::InspectMap { file } => {
            let map = match file {
                Some(path) => engine_content::load_map_file(&path)
                    .with_context(|| format!("loading {}", path.display()))?,
                None => engine_content::default_map(),
            };
            #[allow(clippy::print_stdout, reason = "the report is this command's output")]
            {
                print!("{}", engine_client::map_report(&map));
            }
        }
    }
    Ok(())
}
