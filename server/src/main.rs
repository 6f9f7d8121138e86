//! `server`: the dedicated server binary. For now it loads a map (the embedded default arena, or
//! `--map <file>`), brings it to life (elevator, triggers, soldiers, game rule) with `--bots`
//! local bot players, runs the world at a fixed tick in real time with a bounded catch-up
//! accumulator, and logs tick-time statistics. The network shell arrives with the protocol issue.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use engine_content::MapData;
use engine_server::bots::WanderBot;
use engine_server::sim::events::Event;
use engine_server::sim::world::{World, WorldConfig};
use engine_server::tick::{FixedStep, TickStats};
use tracing::{info, warn};

#[derive(Debug, Parser)]
#[command(name = "server", about = "Authoritative headless simulation server")]
struct Args {
    /// Map file (.glb or .gltf); the embedded default arena when omitted.
    #[arg(long)]
    map: Option<std::path::PathBuf>,
    /// Simulation ticks per second.
    #[arg(long, default_value_t = 60)]
    tick_rate: u32,
    /// Stop after this many ticks (runs until Ctrl-C when omitted).
    #[arg(long)]
    ticks: Option<u64>,
    /// Step as fast as possible instead of in real time (for soak and profiling runs).
    #[arg(long)]
    fast: bool,
    /// Most ticks run back to back to catch up after a stall; older backlog is dropped.
    #[arg(long, default_value_t = 5)]
    max_catch_up: u32,
    /// Local bot players to spawn.
    #[arg(long, default_value_t = 8)]
    bots: u32,
    /// Seed for the world's and the bots' random numbers.
    #[arg(long, default_value_t = 2011)]
    seed: u64,
}

fn load_map(args: &Args) -> Result<MapData> {
    match &args.map {
        Some(path) => engine_content::load_map_file(path)
            .with_context(|| format!("loading map {}", path.display())),
        None => Ok(engine_content::default_map()),
    }
}

#[allow(
    clippy::disallowed_methods,
    reason = "the real-time loop is the one place that reads the clock"
)]
fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let args = Args::parse();
    if !(1..=1000).contains(&args.tick_rate) {
        bail!(
            "--tick-rate must be within 1..=1000, got {}",
            args.tick_rate
        );
    }
    let map = load_map(&args)?;
    let built = Instant::now();
    let config = WorldConfig {
        tick_rate: args.tick_rate,
        seed: args.seed,
        ..WorldConfig::default()
    };
    let mut world = World::new(&map, config)?;
    let stats = world.octree().stats();
    info!(map = %map.source, triangles = stats.triangles, nodes = stats.nodes, build_ms = built.elapsed().as_secs_f64() * 1e3, "world loaded");
    let mut bots: Vec<WanderBot> = (0..args.bots)
        .map(|c| {
            WanderBot::new(
                c,
                world.add_player(c),
                args.seed.wrapping_add(c as u64 * 7919),
            )
        })
        .collect();
    info!(
        bots = bots.len(),
        entities = world.scene().len(),
        tick_rate = args.tick_rate,
        "simulation ready"
    );
    let mut inputs = Vec::new();

    let dt = 1.0 / args.tick_rate as f64;
    let mut clock = FixedStep::new(Duration::from_secs_f64(dt), args.max_catch_up);
    let mut stats = TickStats::new(Duration::from_secs_f64(dt));
    let mut tick: u64 = 0;
    let start = Instant::now();
    let mut last_report = Instant::now();
    loop {
        let due = if args.fast {
            1
        } else {
            clock.advance(start.elapsed())
        };
        if clock.dropped() > 0 {
            warn!(
                dropped_ticks = clock.take_dropped(),
                "server stalled: backlog beyond the catch-up bound was dropped"
            );
        }
        for _ in 0..due {
            inputs.clear();
            for bot in bots.iter_mut() {
                bot.inputs(&mut inputs);
            }
            let began = Instant::now();
            let events = world.step(tick + 1, &inputs);
            stats.record(began.elapsed());
            for e in &events {
                match e {
                    Event::MatchOver { winner, frags } => info!(?winner, frags, "match over"),
                    Event::Died { victim, killer } => info!(%victim, ?killer, "died"),
                    _ => {}
                }
            }
            tick += 1;
            if args.ticks.is_some_and(|n| tick >= n) {
                let s = stats.summary();
                info!(
                    ticks = tick,
                    p50_us = s.p50_us,
                    p99_us = s.p99_us,
                    max_us = s.max_us,
                    over_budget = s.over_budget,
                    "finished"
                );
                return Ok(());
            }
        }
        if last_report.elapsed() >= Duration::from_secs(1) {
            let s = stats.summary();
            info!(
                tick,
                p50_us = s.p50_us,
                p99_us = s.p99_us,
                max_us = s.max_us,
                over_budget = s.over_budget,
                "tick statistics"
            );
            stats.reset_window();
            last_report = Instant::now();
        }
        if !args.fast {
            std::thread::sleep(clock.until_next(start.elapsed()));
        }
    }
}
