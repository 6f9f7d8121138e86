//! Input-to-screen latency over loopback: a real server (in process, real QUIC on 127.0.0.1)
//! and the real client game loop rendering headless. A key goes down (forward, then back, so
//! the player stays near its spawn); the client sends the input at once; the server applies it
//! on its next tick and streams the snapshot; the client interpolates and renders. The latency
//! is from the key press to the end (GPU finished) of the first frame whose camera moved.
//!
//! Goal (the client-app issue): ≤ one server tick + the interpolation delay + one frame, with
//! the frame time and delay measured in the same run. Prints `RESULT` lines.
//!
//! `cargo bench -p engine-client --bench input_latency [-- --trials N --size WxH]`
#![allow(
    clippy::print_stdout,
    clippy::disallowed_methods,
    reason = "a bench binary timing a real server prints its results"
)]

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use engine_client::app::game::GameOptions;
use engine_client::app::headless_live::HeadlessGame;
use engine_client::app::input::Binding;
use engine_server::net::host::HostConfig;
use engine_server::net::run::{LoopConfig, RunningServer, ServerOptions};
use engine_server::net::tls::CertSource;
use engine_sim::world::WorldConfig;
use winit::keyboard::KeyCode;

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn main() -> anyhow::Result<()> {
    let trials: usize = arg("--trials").map_or(Ok(12), |s| s.parse())?;
    let (w, h) = arg("--size").map_or(Ok((320, 180)), |s| {
        engine_client::headless::parse_size(&s).map_err(anyhow::Error::from)
    })?;
    let dir = std::env::temp_dir().join(format!("input-latency-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let map = engine_content::default_map();
    let world = WorldConfig {
        soldiers: false,
        ..WorldConfig::default()
    };
    let server = RunningServer::start(
        &map,
        world,
        ServerOptions {
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            cert: CertSource::SelfSigned {
                state_dir: dir.clone(),
            },
            rendezvous: Some(dir.join("rendezvous")),
            host: HostConfig::default(),
            run: LoopConfig::default(),
            io_threads: 1,
        },
    )?;
    let tick_rate = WorldConfig::default().tick_rate;
    let mut g = HeadlessGame::connect(
        GameOptions {
            server: server.addr(),
            fingerprint: Some(server.fingerprint()),
            name: "latency".into(),
            map: None,
            reconnect: false,
            predict: true,
        },
        (w, h),
    )?;
    let first = g.until_in_game(Duration::from_secs(30))?;
    anyhow::ensure!(first.in_game, "not in game: {:?}", g.game.screen());

    let mut latencies = Vec::new();
    let mut frame_ms = Vec::new();
    let mut delays = Vec::new();
    let keys = [KeyCode::KeyW, KeyCode::KeyS];
    for trial in 0..trials + 2 {
        // Stand still until the drawn eye has not changed for 0.5 s.
        let mut still_since = Instant::now();
        let mut eye = None;
        let settle = Instant::now();
        loop {
            let r = g.frame()?;
            g.renderer.gpu.wait_idle()?;
            if r.eye != eye {
                eye = r.eye;
                still_since = Instant::now();
            }
            if still_since.elapsed() >= Duration::from_millis(500) {
                break;
            }
            anyhow::ensure!(
                settle.elapsed() < Duration::from_secs(20),
                "the player never stood still"
            );
        }
        let rest = eye.ok_or_else(|| anyhow::anyhow!("no eye"))?;
        let key = Binding::Key(keys[trial % 2]);
        let pressed = Instant::now();
        g.game.input.button(key, true);
        g.game.input_changed();
        let mut frame_start = Instant::now();
        let latency = loop {
            let r = g.frame()?;
            g.renderer.gpu.wait_idle()?;
            if trial >= 2 {
                frame_ms.push(frame_start.elapsed().as_secs_f64() * 1e3);
            }
            frame_start = Instant::now();
            if r.eye.is_some_and(|e| e.distance(rest) > 1e-4) {
                break pressed.elapsed();
            }
            anyhow::ensure!(
                pressed.elapsed() < Duration::from_secs(5),
                "the view never moved"
            );
        };
        g.game.input.button(key, false);
        g.game.input_changed();
        let delay = g.game.net().with_session(|s| s.interpolation_delay());
        // The first two trials warm up (shader compilation, clock sync).
        if trial >= 2 {
            latencies.push(latency.as_secs_f64() * 1e3);
            delays.push(delay.as_secs_f64() * 1e3);
        }
    }
    g.game.close();
    server.shutdown();
    let _ = std::fs::remove_dir_all(&dir);

    let sort = |v: &mut Vec<f64>| v.sort_by(f64::total_cmp);
    sort(&mut latencies);
    sort(&mut frame_ms);
    sort(&mut delays);
    let tick_ms = 1e3 / f64::from(tick_rate);
    let frame = percentile(&frame_ms, 0.5);
    let delay = percentile(&delays, 0.5);
    let goal = tick_ms + delay + frame;
    let median = percentile(&latencies, 0.5);
    println!(
        "frames {w}x{h} on {}: median frame {frame:.1} ms; tick {tick_ms:.1} ms; interpolation delay {delay:.1} ms",
        g.renderer.gpu.info.name
    );
    println!(
        "RESULT input_to_screen_ms {median:.1} (p10 {:.1}, p90 {:.1}, {} trials; goal <= tick + delay + frame = {goal:.1}: {})",
        percentile(&latencies, 0.1),
        percentile(&latencies, 0.9),
        latencies.len(),
        if median <= goal { "met" } else { "missed" }
    );
    println!("RESULT input_to_screen_vs_goal {:.3}", median / goal);
    Ok(())
}
