//! Input-to-screen latency over loopback QUIC through the soak's impairment relay: a real server
//! (in process, real QUIC on 127.0.0.1), the relay adding half the round trip each way, and the
//! real client game loop rendering headless. A key goes down (forward, then back, so the player
//! stays near its spawn); the latency is from the key press to the end (GPU finished) of the
//! first frame whose camera moved.
//!
//! Every configuration runs in the same process, one after the other on the same server:
//! predicted at 0, 100 and 200 ms RTT, and unpredicted (`--no-predict`) at 100 ms.
//!
//! Goals (the prediction issue): predicted latency ≤ one server tick + one frame at every RTT
//! (independent of the RTT); the unpredicted latency near RTT + interpolation delay + tick +
//! frame; reconciliation (rewind and replay) ≤ 0.5 ms per frame at 200 ms RTT. The frame time
//! of the goal is measured in the same run but not on the frames under test: on the frames
//! each trial renders while the player stands still before its key press (so a slow frame
//! under test cannot loosen its own goal); the interpolation delay is the session's own.
//! Prints `RESULT` lines.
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
use engine_protocol::messages::Fingerprint;
use engine_server::net::host::HostConfig;
use engine_server::net::run::{LoopConfig, RunningServer, ServerOptions};
use engine_server::net::tls::CertSource;
use engine_sim::world::WorldConfig;
use engine_soak::impair::{self, Impairment};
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

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v
}

/// One configuration's measurements.
struct Measured {
    latencies: Vec<f64>,
    /// Frames between the key press and the frame that showed it.
    frame_ms: Vec<f64>,
    /// Frames of the player standing still before each press.
    still_ms: Vec<f64>,
    delays: Vec<f64>,
    rtt_ms: Option<f64>,
    replay_ms_per_frame: f64,
    /// Whether the camera was drawn from the prediction.
    predicted: bool,
}

fn measure(
    server: SocketAddr,
    fingerprint: Fingerprint,
    predict: bool,
    trials: usize,
    size: (u32, u32),
) -> anyhow::Result<Measured> {
    let mut g = HeadlessGame::connect(
        GameOptions {
            server,
            fingerprint: Some(fingerprint),
            name: "latency".into(),
            map: None,
            reconnect: false,
            predict,
            spectate: false,
        },
        engine_client::render::Backend::Auto,
        size,
    )?;
    let first = g.until_in_game(Duration::from_secs(30))?;
    anyhow::ensure!(first.in_game, "not in game: {:?}", g.game.screen());
    let mut latencies = Vec::new();
    let mut frame_ms = Vec::new();
    let mut still_ms = Vec::new();
    let mut delays = Vec::new();
    let keys = [KeyCode::KeyW, KeyCode::KeyS];
    let (mut replay_ns, mut replay_frames) = (0u64, 0u64);
    for trial in 0..trials + 2 {
        // Stand still until the drawn eye has not changed for 0.5 s.
        let mut still_since = Instant::now();
        let mut eye = None;
        let settle = Instant::now();
        loop {
            let t = Instant::now();
            let r = g.frame()?;
            g.renderer.gpu.wait_idle()?;
            if trial >= 2 {
                still_ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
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
        let (ns0, frames0) = (g.game.counters.reconcile_ns, g.game.counters.frames);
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
        // Keep walking a little, so the replay cost is measured while moving.
        for _ in 0..10 {
            g.frame()?;
        }
        g.game.input.button(key, false);
        g.game.input_changed();
        let delay = g.game.net().with_session(|s| s.interpolation_delay());
        // The first two trials warm up (shader compilation, clock sync).
        if trial >= 2 {
            latencies.push(latency.as_secs_f64() * 1e3);
            delays.push(delay.as_secs_f64() * 1e3);
            replay_ns += g.game.counters.reconcile_ns - ns0;
            replay_frames += g.game.counters.frames - frames0;
        }
    }
    let rtt_ms = g
        .game
        .net()
        .with_session(|s| s.clock().rtt())
        .map(|r| r.as_secs_f64() * 1e3);
    let predicted = g.game.predicting();
    g.game.close();
    Ok(Measured {
        latencies: sorted(latencies),
        frame_ms: sorted(frame_ms),
        still_ms: sorted(still_ms),
        delays: sorted(delays),
        rtt_ms,
        replay_ms_per_frame: replay_ns as f64 / 1e6 / replay_frames.max(1) as f64,
        predicted,
    })
}

fn main() -> anyhow::Result<()> {
    let trials: usize = arg("--trials").map_or(Ok(10), |s| s.parse())?;
    let size = arg("--size").map_or(Ok((320, 180)), |s| {
        engine_client::headless::parse_size(&s).map_err(anyhow::Error::from)
    })?;
    let dir = std::env::temp_dir().join(format!("input-latency-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let map = engine_content::default_map();
    let world = WorldConfig {
        soldiers: false,
        ..WorldConfig::default()
    };
    let tick_rate = world.tick_rate;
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
    let relays = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    let configs = [
        ("predicted_ms_rtt0", 0u64, true),
        ("predicted_ms_rtt100", 100, true),
        ("predicted_ms_rtt200", 200, true),
        ("unpredicted_ms_rtt100", 100, false),
    ];
    let mut results = Vec::new();
    for (i, &(name, rtt, predict)) in configs.iter().enumerate() {
        let relay = relays.block_on(impair::start(
            server.addr(),
            Impairment {
                latency: Duration::from_millis(rtt / 2),
                jitter: Duration::ZERO,
                loss: 0.0,
                seed: 2011 + i as u64,
            },
        ))?;
        let m = measure(relay.addr, server.fingerprint(), predict, trials, size)?;
        anyhow::ensure!(
            m.predicted == predict,
            "{name}: the camera was {}drawn from the prediction",
            if m.predicted { "" } else { "not " }
        );
        println!(
            "{name}: median {:.1} ms (p10 {:.1}, p90 {:.1}), frame {:.1} ms, interpolation delay \
             {:.1} ms, measured RTT {}, reconcile {:.3} ms/frame",
            percentile(&m.latencies, 0.5),
            percentile(&m.latencies, 0.1),
            percentile(&m.latencies, 0.9),
            percentile(&m.frame_ms, 0.5),
            percentile(&m.delays, 0.5),
            m.rtt_ms.map_or("-".into(), |r| format!("{r:.1} ms")),
            m.replay_ms_per_frame
        );
        results.push((name, rtt, m));
        drop(relay);
    }
    server.shutdown();
    let _ = std::fs::remove_dir_all(&dir);

    let tick_ms = 1e3 / f64::from(tick_rate);
    let predicted_frames: Vec<f64> = sorted(
        results
            .iter()
            .filter(|r| r.2.predicted)
            .flat_map(|r| r.2.frame_ms.iter().copied())
            .collect(),
    );
    let still: Vec<f64> = sorted(
        results
            .iter()
            .filter(|r| r.2.predicted)
            .flat_map(|r| r.2.still_ms.iter().copied())
            .collect(),
    );
    let frame = percentile(&still, 0.5);
    let goal = tick_ms + frame;
    println!(
        "tick {tick_ms:.1} ms, median frame {frame:.1} ms standing still ({} frames; {:.1} ms \
         in the predicted trials), {}x{}",
        still.len(),
        percentile(&predicted_frames, 0.5),
        size.0,
        size.1
    );
    println!("RESULT frame_ms_standing_still {frame:.2}");
    for (name, rtt, m) in &results {
        let median = percentile(&m.latencies, 0.5);
        let verdict = if m.predicted {
            format!(
                "goal <= tick + frame = {goal:.1}: {}",
                if median <= goal { "met" } else { "missed" }
            )
        } else {
            let expected = *rtt as f64 + percentile(&m.delays, 0.5) + tick_ms + frame;
            format!("RTT + delay + tick + frame = {expected:.1}")
        };
        println!(
            "RESULT input_to_screen_{name} {median:.1} ({} trials; {verdict})",
            m.latencies.len()
        );
    }
    println!("RESULT input_to_screen_goal_ms {goal:.1}");
    if let Some((_, _, m)) = results.iter().find(|r| r.0 == "predicted_ms_rtt200") {
        println!(
            "RESULT prediction_replay_ms_per_frame_rtt200 {:.4} (goal <= 0.5: {})",
            m.replay_ms_per_frame,
            if m.replay_ms_per_frame <= 0.5 {
                "met"
            } else {
                "missed"
            }
        );
    }
    Ok(())
}
