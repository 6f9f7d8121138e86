//! `client`: the rendering client. `client --headless …` renders a map offscreen and writes a
//! PNG (the frame or one debug view); `client inspect-map [FILE]` loads a map exactly as the
//! client will and prints what it contains, or the loader's error.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, Parser, Subcommand};
use engine_client::headless::{self, HeadlessOptions};

#[derive(Debug, Parser)]
#[command(name = "client", about = "Rendering client for the deferred engine")]
struct Args {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    headless: HeadlessArgs,
}

#[derive(Debug, ClapArgs)]
struct HeadlessArgs {
    /// Render offscreen (no window) and write a screenshot.
    #[arg(long)]
    headless: bool,
    /// Map file (.glb or .gltf); the embedded default arena when omitted.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Camera as x,y,z,yaw,pitch (metres, degrees; yaw 0 looks along +Z, 90 along +X).
    #[arg(long, default_value = "0,1.7,-20,0,0")]
    camera: String,
    /// Frame size WIDTHxHEIGHT.
    #[arg(long, default_value = "640x360")]
    size: String,
    /// Frames to render before the screenshot.
    #[arg(long, default_value_t = 1)]
    frames: u32,
    /// Output PNG.
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Write this buffer instead of the frame: albedo, normals, depth, velocity, light, ssao,
    /// bloom.
    #[arg(long)]
    debug_view: Option<String>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Join a server as a player from the terminal (no window yet): prints the connection's
    /// status every second and the game's messages; Ctrl-C leaves cleanly.
    Connect(engine_client::connect::ConnectArgs),
    /// Run headless bots against a server and print what each received.
    Bot(engine_client::bot::BotArgs),
    /// Load a map (.glb, or .gltf with its buffers) and print its contents.
    InspectMap {
        /// Map file; the embedded default arena when omitted.
        file: Option<std::path::PathBuf>,
    },
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    match args.command {
        Some(Command::Connect(connect)) => {
            #[allow(
                clippy::print_stdout,
                reason = "status lines are this command's output"
            )]
            engine_client::connect::run(&connect, |line| println!("{line}"))?;
        }
        Some(Command::Bot(bot)) => {
            let lines = engine_client::bot::run_cli(&bot)?;
            #[allow(
                clippy::print_stdout,
                reason = "the summaries are this command's output"
            )]
            for line in lines {
                println!("{line}");
            }
        }
        Some(Command::InspectMap { file }) => {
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
        None if args.headless.headless => run_headless(&args.headless)?,
        None => bail!(
            "nothing to do: use `client --headless --screenshot out.png …` or `client inspect-map`"
        ),
    }
    Ok(())
}

fn run_headless(a: &HeadlessArgs) -> Result<()> {
    let Some(screenshot) = a.screenshot.clone() else {
        bail!("--headless needs --screenshot FILE.png");
    };
    let options = HeadlessOptions {
        map: a.map.clone(),
        camera: headless::parse_camera(&a.camera)?,
        size: headless::parse_size(&a.size)?,
        frames: a.frames,
        screenshot,
        debug_view: a
            .debug_view
            .as_deref()
            .map(headless::parse_debug_view)
            .transpose()?,
    };
    let stats = headless::run(&options).context("headless render")?;
    tracing::info!(?stats, path = %options.screenshot.display(), "frame written");
    Ok(())
}
