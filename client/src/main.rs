//! `client`: the rendering client. With no arguments it opens the game window and joins the
//! server on this machine (its certificate found automatically); `--connect host:port
//! --cert-hash <sha256>` joins a remote one. `client --headless --connect …` plays offscreen and
//! writes a screenshot; `client --headless …` without `--connect` renders a map to a PNG (the
//! frame or one debug view); `client --demo FILE` plays a recorded demo in the window, and
//! `client --headless --demo FILE --at TICK --screenshot out.png` renders one moment of it;
//! `client inspect-map [FILE]` loads a map exactly as the client will and prints what it
//! contains, or the loader's error.

use std::net::{SocketAddr, ToSocketAddrs as _};
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, Parser, Subcommand};
use engine_client::app::{config, demo, game::GameOptions, headless_live, window};
use engine_client::headless::{self, HeadlessOptions};
use engine_client::render::Backend;
use engine_protocol::messages::Fingerprint;

#[derive(Debug, Parser)]
#[command(name = "client", about = "Rendering client for the deferred engine")]
struct Args {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    play: PlayArgs,
    #[command(flatten)]
    headless: HeadlessArgs,
    /// GPU API: auto, vulkan, gl (OpenGL 3.3 / GLES 3), metal or dx12; overrides WGPU_BACKEND
    /// and `graphics.backend` in the settings file.
    #[arg(long, value_name = "vulkan|gl|auto", value_parser = parse_backend, global = true)]
    backend: Option<Backend>,
}

fn parse_backend(text: &str) -> Result<Backend, String> {
    Backend::parse(text)
        .ok_or_else(|| format!("{text:?} is not one of auto, vulkan, gl, metal, dx12"))
}

#[derive(Debug, ClapArgs)]
struct PlayArgs {
    /// Server to join, HOST:PORT (default: the server on this machine, 127.0.0.1:4433).
    #[arg(long, value_name = "HOST:PORT")]
    connect: Option<String>,
    /// SHA-256 of the server's certificate (the server prints it); found automatically for a
    /// server on this machine.
    #[arg(long, value_name = "SHA256")]
    cert_hash: Option<Fingerprint>,
    /// Player name (overrides the settings file).
    #[arg(long)]
    name: Option<String>,
    /// Settings file (default: client.toml in the user's config directory, created on first run).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Where F12 saves screenshots.
    #[arg(long, value_name = "DIR")]
    screenshot_dir: Option<PathBuf>,
    /// Leave the game after this many seconds (scripted runs).
    #[arg(long)]
    seconds: Option<f64>,
    /// Vsync on or off (overrides the settings file).
    #[arg(long, value_name = "on|off")]
    vsync: Option<OnOff>,
    /// Start fullscreen.
    #[arg(long)]
    fullscreen: bool,
    /// Do not reconnect when the connection drops.
    #[arg(long)]
    no_reconnect: bool,
    /// Do not predict the own player: draw it where the server's snapshots put it (for
    /// comparison; overrides `net.predict` in the settings file).
    #[arg(long)]
    no_predict: bool,
    /// Join as a spectator: no body, the camera follows any player (Tab) or flies (F); on the
    /// server's spectator slots (`max_spectators`).
    #[arg(long)]
    spectate: bool,
    /// Play a demo file (recorded by `server --record` or the console's `record start`)
    /// instead of joining a server.
    #[arg(long, value_name = "FILE", conflicts_with = "connect")]
    demo: Option<PathBuf>,
    /// With `--headless --demo`: the tick to show (the demo's first when omitted).
    #[arg(long, value_name = "TICK", requires = "demo")]
    at: Option<u32>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum OnOff {
    On,
    Off,
}

#[derive(Debug, ClapArgs)]
struct HeadlessArgs {
    /// Render offscreen (no window) and write a screenshot.
    #[arg(long)]
    headless: bool,
    /// Map file (.glb or .gltf): offscreen, the map to render (the embedded default arena when
    /// omitted); when joining, a local copy of the server's map (its SHA-256 must match).
    #[arg(long)]
    map: Option<PathBuf>,
    /// Camera as x,y,z,yaw,pitch (metres, degrees; yaw 0 looks along +Z, 90 along +X);
    /// offscreen maps default to 0,1.7,-20,0,0, demos follow the marked body (or a player).
    #[arg(long)]
    camera: Option<String>,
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
        None if args.headless.headless => {
            // Offscreen runs read no settings file: the flag, else WGPU_BACKEND, else auto.
            let backend = Backend::resolve(args.backend, Backend::Auto);
            if args.play.demo.is_some() {
                run_headless_demo(&args.play, &args.headless, backend)?;
            } else if args.play.connect.is_some() {
                run_headless_live(&args.play, &args.headless, backend)?;
            } else {
                run_headless(&args.headless, backend)?;
            }
        }
        None => run_window(&args.play, &args.headless, args.backend)?,
    }
    Ok(())
}

fn resolve_server(connect: Option<&str>) -> Result<SocketAddr> {
    let text = connect.unwrap_or("127.0.0.1:4433");
    text.to_socket_addrs()
        .with_context(|| format!("--connect {text}: not HOST:PORT or the host is unknown"))?
        .next()
        .with_context(|| format!("--connect {text}: the host has no address"))
}

fn game_options(
    play: &PlayArgs,
    map: Option<PathBuf>,
    name: String,
    predict: bool,
) -> Result<GameOptions> {
    if let Some(s) = play.seconds
        && !(s.is_finite() && s > 0.0)
    {
        bail!("--seconds must be a positive number, got {s}");
    }
    Ok(GameOptions {
        server: resolve_server(play.connect.as_deref())?,
        fingerprint: play.cert_hash,
        name,
        map,
        reconnect: !play.no_reconnect,
        predict: predict && !play.no_predict && !play.spectate,
        spectate: play.spectate,
    })
}

fn default_screenshot_dir() -> PathBuf {
    std::env::var_os("XDG_PICTURES_DIR")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join("Pictures")))
        .map_or_else(
            || PathBuf::from("screenshots"),
            |p| p.join("deferred-engine"),
        )
}

fn run_window(play: &PlayArgs, h: &HeadlessArgs, backend: Option<Backend>) -> Result<()> {
    let loaded = config::load(play.config.as_deref());
    let warning = loaded
        .error
        .as_ref()
        .map(|e| format!("{e}; using the default settings"));
    if let Some(w) = &warning {
        tracing::warn!("{w}");
        #[allow(
            clippy::print_stderr,
            reason = "the player must see why the settings are off"
        )]
        {
            eprintln!("client: {w}");
        }
    }
    if loaded.created
        && let Some(p) = &loaded.path
    {
        tracing::info!(path = %p.display(), "wrote the default settings");
    }
    let mut cfg = loaded.config;
    if let Some(v) = play.vsync {
        cfg.vsync = v == OnOff::On;
    }
    cfg.fullscreen |= play.fullscreen;
    cfg.backend = Backend::resolve(backend, cfg.backend);
    let name = play.name.clone().unwrap_or_else(|| cfg.name.clone());
    let options = window::WindowOptions {
        game: game_options(play, h.map.clone(), name, cfg.predict)?,
        config: cfg,
        screenshot_dir: play
            .screenshot_dir
            .clone()
            .unwrap_or_else(default_screenshot_dir),
        seconds: play.seconds,
        warning,
        demo: play.demo.clone(),
    };
    let report = window::run(options)?;
    tracing::info!(?report, "window closed");
    Ok(())
}

fn run_headless_live(play: &PlayArgs, h: &HeadlessArgs, backend: Backend) -> Result<()> {
    let Some(screenshot) = h.screenshot.clone() else {
        bail!("--headless --connect needs --screenshot FILE.png");
    };
    let name = play.name.clone().unwrap_or_else(|| "headless".into());
    let options = headless_live::LiveOptions {
        game: game_options(play, h.map.clone(), name, true)?,
        size: headless::parse_size(&h.size)?,
        frames: h.frames,
        screenshot,
        timeout: Duration::from_secs_f64(play.seconds.unwrap_or(15.0)),
        backend,
    };
    let report = headless_live::run(&options).context("headless game")?;
    #[allow(clippy::print_stdout, reason = "the summary is this command's output")]
    {
        println!(
            "rendered {} frames in game, {} entities in view, eye {:?}, wrote {}",
            report.frames_in_game,
            report.entities,
            report.eye,
            options.screenshot.display()
        );
    }
    Ok(())
}

/// The offscreen map render's camera when none is given.
const DEFAULT_CAMERA: &str = "0,1.7,-20,0,0";

fn run_headless_demo(play: &PlayArgs, h: &HeadlessArgs, backend: Backend) -> Result<()> {
    let (Some(file), Some(screenshot)) = (play.demo.clone(), h.screenshot.clone()) else {
        bail!("--headless --demo FILE needs --screenshot FILE.png");
    };
    let shot = demo::DemoShot {
        demo: file,
        map: h.map.clone(),
        at: play.at,
        camera: h
            .camera
            .as_deref()
            .map(headless::parse_camera)
            .transpose()?,
        size: headless::parse_size(&h.size)?,
        screenshot,
        backend,
    };
    let report = demo::screenshot(&shot)?;
    #[allow(clippy::print_stdout, reason = "the summary is this command's output")]
    {
        println!(
            "demo tick {:.0}: {} entities, camera {:?}, marked {:?} at {:?}, wrote {}",
            report.tick,
            report.entities,
            report.camera.position,
            report.marked,
            report.marked_at,
            shot.screenshot.display()
        );
    }
    Ok(())
}

fn run_headless(a: &HeadlessArgs, backend: Backend) -> Result<()> {
    let Some(screenshot) = a.screenshot.clone() else {
        bail!("--headless needs --screenshot FILE.png");
    };
    let options = HeadlessOptions {
        map: a.map.clone(),
        camera: headless::parse_camera(a.camera.as_deref().unwrap_or(DEFAULT_CAMERA))?,
        size: headless::parse_size(&a.size)?,
        frames: a.frames,
        screenshot,
        debug_view: a
            .debug_view
            .as_deref()
            .map(headless::parse_debug_view)
            .transpose()?,
        backend,
    };
    let stats = headless::run(&options).context("headless render")?;
    tracing::info!(?stats, path = %options.screenshot.display(), "frame written");
    Ok(())
}
