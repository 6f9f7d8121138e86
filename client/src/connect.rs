//! `client connect`: joins a server as a player from the terminal, with no window — it keeps
//! the session alive, follows reconnects, and prints one status line a second (connection,
//! server tick, entities in view, round trip, interpolation delay, snapshot rate, loss) plus the
//! game's messages, until `--seconds` pass or Ctrl-C, then leaves cleanly. The windowed client
//! builds on the same `NetClient`.

use std::net::SocketAddr;
use std::time::Duration;

use engine_protocol::messages::{ClientCommand, Fingerprint, GameEvent};

use crate::net::{ClientEvent, ConnectConfig, ConnectionStatus, InterpolatedEntity, NetClient};

/// Flags of `client connect`.
#[derive(Debug, Clone, clap::Args)]
pub struct ConnectArgs {
    /// Server address.
    #[arg(default_value = "127.0.0.1:4433")]
    pub server: SocketAddr,
    /// SHA-256 fingerprint the server printed; found automatically for a server on this machine.
    #[arg(long)]
    pub fingerprint: Option<Fingerprint>,
    /// Player name.
    #[arg(long, default_value = "player")]
    pub name: String,
    /// Leave after this many seconds (plays until Ctrl-C when omitted).
    #[arg(long)]
    pub seconds: Option<f64>,
}

#[derive(Debug, thiserror::Error)]
pub enum ConnectCliError {
    #[error("cannot start the network runtime: {0}")]
    Runtime(std::io::Error),
    #[error(transparent)]
    Connect(#[from] crate::net::ConnectError),
    #[error("--seconds must be a positive number, got {0}")]
    Seconds(f64),
}

/// One status line.
fn status_line(client: &NetClient, view: &[InterpolatedEntity], frames_per_s: f64) -> String {
    let now = client.now();
    let (tick, rtt, delay, loss) = client.with_session(|s| {
        let stats = s.stats();
        let loss = stats.assembler.abandoned as f64
            / (stats.assembler.frames + stats.assembler.abandoned).max(1) as f64;
        (
            s.clock().server_tick(now),
            s.clock().rtt(),
            s.interpolation_delay(),
            loss,
        )
    });
    let stale = view.iter().filter(|e| e.stale).count();
    let state = match client.status() {
        ConnectionStatus::Connecting { attempt } => format!("connecting (attempt {attempt})"),
        ConnectionStatus::Connected => "in game".to_string(),
        ConnectionStatus::Reconnecting {
            attempt,
            delay,
            last,
        } => {
            format!(
                "reconnecting in {:.1} s (attempt {attempt}; {last})",
                delay.as_secs_f64()
            )
        }
        ConnectionStatus::Closed { reason } => format!("closed: {reason}"),
    };
    format!(
        "{state} | tick {} | {} entities ({stale} stale) | rtt {} | interp {:.0} ms | {frames_per_s:.0} snapshots/s | lost {:.1}%",
        tick.map_or("-".into(), |t| format!("{t:.0}")),
        view.len(),
        rtt.map_or("-".into(), |r| format!("{:.1} ms", r.as_secs_f64() * 1e3)),
        delay.as_secs_f64() * 1e3,
        loss * 100.0
    )
}

fn describe(event: &ClientEvent) -> Option<String> {
    match event {
        ClientEvent::Joined(w) => Some(format!(
            "joined as client {} (player {}), map {}, {} Hz ticks, {} Hz snapshots",
            w.client, w.player, w.map, w.tick_rate, w.snapshot_rate
        )),
        // Kills, respawns, the match and rejected commands; shots and hits would flood it.
        ClientEvent::Game { tick, event } => match event {
            GameEvent::Died { .. }
            | GameEvent::Respawned { .. }
            | GameEvent::Crushed { .. }
            | GameEvent::MatchOver { .. }
            | GameEvent::MatchRestarted
            | GameEvent::Rejected { .. } => Some(format!("tick {tick}: {event:?}")),
            _ => None,
        },
        ClientEvent::Match { info, .. } => Some(match info.winner {
            Some(winner) => format!("match over: {winner} wins"),
            None => format!(
                "match: {} players, first to {} frags",
                info.scores.len(),
                info.frag_limit
            ),
        }),
        ClientEvent::Closed { reason, by_peer } => Some(if *by_peer {
            format!("server closed the session: {reason}")
        } else {
            format!("session ended: {reason}")
        }),
        _ => None,
    }
}

/// Runs `client connect`; `out` receives the lines to print.
pub fn run(args: &ConnectArgs, mut out: impl FnMut(&str)) -> Result<(), ConnectCliError> {
    if let Some(s) = args.seconds
        && !(s.is_finite() && s > 0.0)
    {
        return Err(ConnectCliError::Seconds(s));
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(ConnectCliError::Runtime)?;
    runtime.block_on(async {
        let mut config = ConnectConfig::new(args.server);
        config.fingerprint = args.fingerprint;
        config.session.name = args.name.clone();
        let mut client = NetClient::start(config)?;
        let deadline = args.seconds.map(Duration::from_secs_f64);
        let mut view = Vec::new();
        let mut ticker = tokio::time::interval(Duration::from_millis(16));
        let mut last_report = Duration::ZERO;
        let mut frames_at_report = 0u64;
        let ctrl_c = tokio::signal::ctrl_c();
        tokio::pin!(ctrl_c);
        loop {
            tokio::select! {
                _ = &mut ctrl_c => break,
                _ = ticker.tick() => {}
            }
            // No movement without a window: an empty intent keeps the input stream alive.
            client.send_input(&[ClientCommand::Move {
                forward: 0.0,
                strafe: 0.0,
                run: false,
            }]);
            for event in client.take_events() {
                if let Some(line) = describe(&event) {
                    out(&line);
                }
            }
            let now = client.now();
            if now >= last_report + Duration::from_secs(1) {
                client.entities(&mut view);
                let frames = client.with_session(|s| s.stats().assembler.frames);
                let rate = (frames - frames_at_report) as f64 / (now - last_report).as_secs_f64();
                out(&status_line(&client, &view, rate));
                last_report = now;
                frames_at_report = frames;
            }
            if matches!(client.status(), ConnectionStatus::Closed { .. })
                || deadline.is_some_and(|d| now >= d)
            {
                break;
            }
        }
        client.close().await;
        for event in client.take_events() {
            if let Some(line) = describe(&event) {
                out(&line);
            }
        }
        Ok(())
    })
}
