//! The dedicated server as an operated process (`server` with no subcommand): resolves the
//! configuration, restores the last good checkpoint on `--resume`, starts the QUIC server with
//! the operations hook in its tick loop, prints the one ready line, serves `/metrics`,
//! `/healthz` and `/readyz` on loopback, reads admin commands from stdin, turns SIGTERM / Ctrl-C
//! into the shutdown countdown (a second signal stops at once), writes periodic and final
//! checkpoints on a writer thread, and talks to the Agones SDK when asked to.
//!
//! This is a shell: it reads the process clock ([`uptime`]), stdin, signals and files. The
//! decisions it takes each tick live in [`OpsHook`], driven with time passed in.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use engine_content::MapData;
use engine_protocol::messages::DisconnectReason;
use tracing::{error, info, warn};

use super::agones::link::AgonesLink;
use super::agones::players::{self, Capacities, PlayerDiff, SidecarOp};
use super::agones::watch::{self, MapChoice, MatchRequest};
use super::agones::wire::{GameServer, GsState};
use super::agones::{AgonesSdk, TIMEOUT as AGONES_TIMEOUT};
use super::checkpoint::CheckpointStore;
use super::config::{ConfigFlags, LogFormat, Orchestrator, ServerConfig};
use super::console::{self, AdminCommand, HELP};
use super::metrics::Metrics;
use super::shutdown::Countdown;
use super::soak_check::SoakCheck;
use crate::net::host::{ConnId, Host, HostConfig};
use crate::net::run::{LoopConfig, LoopHook, RunningServer, ServerOptions};
use crate::net::session::SessionConfig;
use crate::net::tls::{CertSource, rendezvous_dir};
use crate::replication::ReplicationConfig;
use engine_sim::events::Event;
use engine_sim::world::WorldConfig;

/// Checkpoints kept in the state directory.
pub const CHECKPOINTS_KEPT: usize = 5;
/// How often the hook refreshes the metrics gauges and per-client traffic.
const METRICS_PERIOD: Duration = Duration::from_secs(1);

/// Flags of the serving command besides the configuration keys.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RunFlags {
    #[command(flatten)]
    pub config: ConfigFlags,
    /// Continue from the newest good checkpoint in the state directory (corrupt or truncated
    /// ones are reported and skipped).
    #[arg(long)]
    pub resume: bool,
    /// Stop after this many ticks (runs until shut down when omitted).
    #[arg(long)]
    pub ticks: Option<u64>,
    /// Step as fast as possible instead of in real time (profiling).
    #[arg(long)]
    pub fast: bool,
    /// Most ticks run back to back to catch up after a stall; older backlog is dropped.
    #[arg(long, default_value_t = 5)]
    pub max_catch_up: u32,
    /// Do not write the fingerprint file local clients find the server by.
    #[arg(long)]
    pub no_advertise: bool,
    /// Record a demo of the whole run to this new file (the console's `record stop` ends it;
    /// `record start` begins another).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// With --soak-invariants: at this tick lift the first player out of the map with the
    /// kill height disabled, so the checks must report it (tests the soak pipeline end to end).
    #[arg(long, value_name = "TICK")]
    pub plant_fault: Option<u64>,
}

/// Time since the process's first call: the one clock the metrics, the health verdict and the
/// HTTP endpoint share.
#[allow(
    clippy::disallowed_methods,
    reason = "the operations shell reads the process clock"
)]
pub fn uptime() -> Duration {
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed()
}

/// Installs the `tracing` subscriber: text (ANSI on a terminal) or JSON lines on stderr, the
/// level from `RUST_LOG` (`default_level` when unset).
pub fn init_logging(format: LogFormat, default_level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    let builder = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(filter);
    let _ = match format {
        LogFormat::Text => builder
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .try_init(),
        LogFormat::Json => builder.json().with_ansi(false).try_init(),
    };
}

/// Loads the configured map (the embedded default arena when none).
pub fn load_map(path: Option<&Path>) -> Result<MapData> {
    match path {
        Some(p) => {
            engine_content::load_map_file(p).with_context(|| format!("loading map {}", p.display()))
        }
        None => Ok(engine_content::default_map()),
    }
}

/// The world and host settings a configuration describes.
pub fn world_and_host(config: &ServerConfig) -> (WorldConfig, HostConfig) {
    let world = WorldConfig {
        tick_rate: config.tick_rate,
        seed: config.seed,
        max_unlag_ms: f64::from(config.max_unlag_ms),
        ..WorldConfig::default()
    };
    let host = HostConfig {
        max_clients: config.max_players,
        max_spectators: config.max_spectators,
        session: SessionConfig {
            idle_timeout: Duration::from_secs(u64::from(config.idle_timeout_s)),
            max_message: config.max_message_bytes as usize,
            ..SessionConfig::default()
        },
        limits: config.net_limits(),
        replication: ReplicationConfig {
            snapshot_rate: config.snapshot_rate,
            bytes_per_second: config.bandwidth_cap,
            ..ReplicationConfig::default()
        },
        bots: config.bots,
        bot_seed: config.seed,
        sim_threads: config.sim_thread_count(),
        ..HostConfig::default()
    };
    (world, host)
}

/// Builds the host: from the newest good checkpoint with `resume` (reporting the rejected
/// ones), otherwise fresh. Returns the host and a line saying where it started from.
pub fn build_host(
    map: &MapData,
    world: WorldConfig,
    host: HostConfig,
    store: &CheckpointStore,
    resume: bool,
) -> Result<(Host, String)> {
    if !resume {
        return Ok((Host::new(map, world, host)?, "fresh world".into()));
    }
    let (found, rejected) = store.latest_good()?;
    for r in &rejected {
        warn!(path = %r.path.display(), reason = %r.reason, "checkpoint rejected");
        eprintln!(
            "checkpoint {} rejected: {}; trying the previous one",
            r.path.display(),
            r.reason
        );
    }
    let Some(ckpt) = found else {
        warn!(dir = %store.dir().display(), "no usable checkpoint; starting a fresh world");
        return Ok((
            Host::new(map, world, host)?,
            "fresh world (no usable checkpoint)".into(),
        ));
    };
    if ckpt.map_digest != map.digest_hex() {
        bail!(
            "checkpoint {} was written for another map (digest {}), not {} ({}); pass the same \
             --map or start without --resume",
            ckpt.path.display(),
            ckpt.map_digest,
            map.source,
            map.digest_hex()
        );
    }
    let h = Host::resume(map, world, host, &ckpt.state)
        .with_context(|| format!("restoring checkpoint {}", ckpt.path.display()))?;
    Ok((
        h,
        format!(
            "resumed from checkpoint tick {} ({})",
            ckpt.tick,
            ckpt.path.display()
        ),
    ))
}

/// Something for the tick loop from the shell.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Control {
    /// A console line.
    Line(String),
    /// SIGTERM or Ctrl-C (the name, for the reason).
    Signal(&'static str),
    /// The Agones watch reported the GameServer.
    GameServer(GameServer),
}

/// The tick loop's side of the Agones integration: what it tells the sidecar writer
/// ([`players::run_writer`]) and what it reads of the link.
#[derive(Debug)]
pub struct AgonesPort {
    pub link: Arc<AgonesLink>,
    pub ops: tokio::sync::mpsc::UnboundedSender<SidecarOp>,
    /// Where an allocation's `deferred-engine/map` file is looked up.
    pub maps_dir: PathBuf,
}

/// The hook's Agones state.
#[derive(Debug)]
struct AgonesSide {
    port: AgonesPort,
    /// The state last seen on the watch.
    state: Option<GsState>,
    players: PlayerDiff,
    ids: Vec<u32>,
    sessions: Option<u32>,
    out: Vec<SidecarOp>,
}

impl AgonesSide {
    fn send(&self, op: SidecarOp) {
        if self.port.ops.send(op).is_err() {
            warn!("the Agones sidecar writer is gone; update dropped");
        }
    }

    /// Diffs the players in the game against the last call and queues the changes.
    fn track(&mut self, host: &Host) {
        host.player_ids(&mut self.ids);
        self.players.update(&self.ids, &mut self.out);
        let sessions = (host.players() + host.spectators()) as u32;
        let mut ops = std::mem::take(&mut self.out);
        for op in ops.drain(..) {
            self.send(op);
        }
        self.out = ops;
        if self.sessions != Some(sessions) {
            self.sessions = Some(sessions);
            self.send(SidecarOp::Sessions(sessions));
        }
    }
}

/// A checkpoint to write (world payload for `tick` on map `digest`).
#[derive(Debug)]
pub struct CheckpointJob {
    pub tick: u64,
    pub digest: String,
    pub state: Vec<u8>,
}

/// Writes checkpoints off the tick thread. Returns the job sender and the thread (it ends when
/// every sender is gone and the queue is written).
pub fn checkpoint_writer(
    store: CheckpointStore,
    metrics: Arc<Metrics>,
) -> (Sender<CheckpointJob>, std::thread::JoinHandle<()>) {
    let (tx, rx) = std::sync::mpsc::channel::<CheckpointJob>();
    let thread = std::thread::Builder::new()
        .name("checkpoint".into())
        .spawn(move || {
            for job in rx {
                match store.write(job.tick, &job.digest, &job.state) {
                    Ok(path) => {
                        metrics
                            .checkpoints_written
                            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        info!(tick = job.tick, path = %path.display(), bytes = job.state.len(), "checkpoint written");
                    }
                    Err(e) => {
                        metrics
                            .checkpoint_failures
                            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        error!(tick = job.tick, error = %e, "checkpoint failed");
                    }
                }
            }
        })
        .expect("spawning the checkpoint thread");
    (tx, thread)
}

/// A short, bounded label for a disconnect reason (the metrics' `reason` label).
pub fn reason_label(reason: &DisconnectReason) -> &'static str {
    match reason {
        DisconnectReason::ClientQuit => "client_quit",
        DisconnectReason::ServerShutdown => "server_shutdown",
        DisconnectReason::ServerFull { .. } => "server_full",
        DisconnectReason::VersionMismatch { .. } => "version_mismatch",
        DisconnectReason::IdleTimeout => "idle_timeout",
        DisconnectReason::HandshakeTimeout => "handshake_timeout",
        DisconnectReason::ProtocolViolation { .. } => "protocol_violation",
        DisconnectReason::Kicked { .. } => "kicked",
        DisconnectReason::MapChange { .. } => "map_change",
        DisconnectReason::SpectatorsFull { .. } => "spectators_full",
    }
}

/// The operations side of the tick loop: console commands, the shutdown countdown,
/// checkpoints and metrics. Replies to the console go to `reply`.
pub struct OpsHook {
    metrics: Arc<Metrics>,
    controls: Receiver<Control>,
    reply: Box<dyn FnMut(&str) + Send>,
    countdown: Option<Countdown>,
    countdown_s: u32,
    checkpoints: Sender<CheckpointJob>,
    checkpoint_every: Option<Duration>,
    last_checkpoint: Duration,
    last_metrics: Option<Duration>,
    /// Per connection: (client, bytes in, bytes out) as last reported.
    traffic: BTreeMap<ConnId, (u32, u64, u64)>,
    /// Process clock (uptime) for the metrics; the loop's clock drives the rest.
    clock: fn() -> Duration,
    started: Duration,
    /// Where `record start` without a file puts demos.
    demo_dir: PathBuf,
    /// A recording to start on the first pass (`--record`).
    record_at_start: Option<PathBuf>,
    agones: Option<AgonesSide>,
    /// The soak invariants, when the server runs them.
    soak: Option<SoakCheck>,
}

impl std::fmt::Debug for OpsHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpsHook")
            .field("countdown", &self.countdown)
            .field("checkpoint_every", &self.checkpoint_every)
            .finish_non_exhaustive()
    }
}

impl OpsHook {
    pub fn new(
        config: &ServerConfig,
        metrics: Arc<Metrics>,
        controls: Receiver<Control>,
        checkpoints: Sender<CheckpointJob>,
        reply: Box<dyn FnMut(&str) + Send>,
        clock: fn() -> Duration,
    ) -> Self {
        Self {
            metrics,
            controls,
            reply,
            countdown: None,
            countdown_s: config.shutdown_countdown_s,
            checkpoints,
            checkpoint_every: (config.checkpoint_interval_s > 0)
                .then(|| Duration::from_secs(u64::from(config.checkpoint_interval_s))),
            last_checkpoint: Duration::ZERO,
            last_metrics: None,
            traffic: BTreeMap::new(),
            clock,
            started: clock(),
            demo_dir: config.state_dir.join("demos"),
            record_at_start: None,
            soak: None,
            agones: None,
        }
    }

    /// Runs under Agones: tracks players, reads the watch's updates, drains through the SDK.
    pub fn agones(mut self, port: AgonesPort) -> Self {
        self.agones = Some(AgonesSide {
            port,
            state: None,
            players: PlayerDiff::default(),
            ids: Vec::new(),
            sessions: None,
            out: Vec::new(),
        });
        self
    }

    /// A GameServer update from the watch: logs state changes, applies an allocation's match
    /// settings on entering Allocated, and drains on Shutdown.
    fn game_server(&mut self, host: &mut Host, now: Duration, gs: GameServer) {
        let Some(side) = self.agones.as_mut() else {
            return;
        };
        let previous = side.state.replace(gs.state);
        if previous == Some(gs.state) {
            return;
        }
        info!(
            gameserver = %gs.name,
            from = previous.map_or("none", GsState::name),
            to = %gs.state_name,
            "Agones: GameServer state changed"
        );
        match gs.state {
            GsState::Allocated => {
                let maps_dir = side.port.maps_dir.clone();
                self.apply_allocation(host, now, &gs, &maps_dir);
            }
            GsState::Shutdown if self.countdown.is_none() => {
                let seconds = self.countdown_s;
                self.start_countdown(host, now, seconds, "Agones Shutdown".into());
            }
            _ => {}
        }
    }

    /// The allocation's metadata that configures the match (see [`watch`] for the keys).
    fn apply_allocation(
        &mut self,
        host: &mut Host,
        now: Duration,
        gs: &GameServer,
        maps_dir: &Path,
    ) {
        let request = MatchRequest::from_game_server(gs);
        for why in &request.ignored {
            warn!("allocation metadata ignored: {why}");
        }
        let Some(choice) = request.map else {
            info!("allocated; no map requested, staying on {}", host.map().0);
            return;
        };
        let loaded = match &choice {
            MapChoice::Default => Ok(engine_content::default_map()),
            MapChoice::File(name) => engine_content::load_map_file(&maps_dir.join(name))
                .map_err(|e| format!("cannot load {}: {e}", maps_dir.join(name).display())),
        };
        let map = match loaded {
            Ok(map) => map,
            Err(e) => {
                warn!(
                    key = watch::MAP_KEY,
                    "allocation asked for a map: {e}; staying on {}",
                    host.map().0
                );
                return;
            }
        };
        if map.digest_hex() == host.map().1 {
            info!(map = %map.source, "allocated for the map already loaded");
            return;
        }
        match host.switch_map(&map, now) {
            Ok(()) => {
                info!(map = %map.source, "allocated: switched to the requested map");
                if let Some(soak) = self.soak.as_mut() {
                    soak.switched_to(&map);
                }
            }
            Err(e) => {
                warn!(map = %map.source, "allocation's map cannot be played: {e}; staying on {}", host.map().0)
            }
        }
    }

    /// Records a demo to `path` from the first tick on (`--record`).
    /// Runs the soak invariants on every tick (`--soak-invariants`).
    pub fn soak(mut self, map: &MapData, plant_fault: Option<u64>) -> Self {
        self.soak = Some(SoakCheck::new(map, plant_fault));
        self
    }

    pub fn record_at_start(mut self, path: Option<PathBuf>) -> Self {
        self.record_at_start = path;
        self
    }

    /// Starts a demo recording to `path` (a new file in the demo directory when `None`).
    fn start_recording(
        &mut self,
        host: &mut Host,
        path: Option<PathBuf>,
    ) -> Result<PathBuf, String> {
        if let Some((label, _)) = host.recording() {
            return Err(format!("already recording {label} (`record stop` first)"));
        }
        let path = match path {
            Some(p) => p,
            None => {
                std::fs::create_dir_all(&self.demo_dir).map_err(|e| {
                    format!(
                        "cannot create the demo directory {}: {e}",
                        self.demo_dir.display()
                    )
                })?;
                crate::net::demo_file::default_name(&self.demo_dir, host.tick())
            }
        };
        let file = crate::net::demo_file::DemoFile::create(&path)?;
        let note = format!(
            "recorded by engine-server {} from tick {}",
            env!("CARGO_PKG_VERSION"),
            host.tick()
        );
        host.start_recording(Box::new(file), &path.display().to_string(), None, note, 0)?;
        Ok(path)
    }

    fn say(&mut self, text: &str) {
        (self.reply)(text);
    }

    fn checkpoint(&mut self, host: &Host) -> u64 {
        let tick = host.tick();
        let job = CheckpointJob {
            tick,
            digest: host.map().1.to_string(),
            state: host.save_state(),
        };
        if self.checkpoints.send(job).is_err() {
            warn!("checkpoint writer is gone; checkpoint skipped");
        }
        tick
    }

    /// Drain: the players are told (the countdown), no one new is admitted (`/readyz` 503,
    /// the host refuses joins, Agones' `accepting` label goes false); the final checkpoint and
    /// `Shutdown` follow when the countdown ends.
    fn start_countdown(&mut self, host: &mut Host, now: Duration, seconds: u32, reason: String) {
        info!(seconds, reason = %reason, "shutdown countdown started; no longer accepting joins");
        self.metrics.set_shutting_down(true);
        host.set_accepting(false);
        if let Some(side) = &self.agones {
            side.send(SidecarOp::Accepting(false));
        }
        let mut c = Countdown::new(now, seconds, reason);
        if let Some(msg) = c.poll(now) {
            host.notice(now, &msg);
        }
        self.countdown = Some(c);
    }

    /// Executes one console command; `true` stops the server now.
    fn execute(&mut self, host: &mut Host, now: Duration, command: AdminCommand) -> bool {
        match command {
            AdminCommand::Help => self.say(HELP),
            AdminCommand::Status => {
                let text = self.status(host);
                self.say(&text);
            }
            AdminCommand::Kick { client, reason } => match host.conn_of(client) {
                Some(conn) => {
                    host.kick(conn, now, &reason);
                    info!(client, reason = %reason, "kicked by the operator");
                    self.say(&format!("kicked client {client}: {reason}"));
                }
                None => self.say(&format!("no client {client} (see `status` for the ids)")),
            },
            AdminCommand::Say(text) => {
                let n = host.notice(now, &text);
                info!(text = %text, players = n, "operator message");
                self.say(&format!("said to {n} players: {text}"));
            }
            AdminCommand::Map(path) => match engine_content::load_map_file(&path) {
                Ok(map) => match host.switch_map(&map, now) {
                    Ok(()) => {
                        info!(map = %map.source, "map switched; clients reconnect to it");
                        if let Some(soak) = self.soak.as_mut() {
                            soak.switched_to(&map);
                        }
                        self.say(&format!(
                            "switched to {} ({} triangles); players are reconnecting",
                            map.source,
                            map.world.triangle_count()
                        ));
                    }
                    Err(e) => self.say(&format!(
                        "map {} loads but cannot be played: {e}; staying on {}",
                        path.display(),
                        host.map().0
                    )),
                },
                Err(e) => self.say(&format!(
                    "cannot load map {}: {e}; staying on {}",
                    path.display(),
                    host.map().0
                )),
            },
            AdminCommand::Checkpoint => {
                let tick = self.checkpoint(host);
                self.last_checkpoint = now;
                self.say(&format!("checkpoint of tick {tick} queued"));
            }
            AdminCommand::Shutdown { seconds, reason } => {
                if self.countdown.is_some() {
                    self.say("a shutdown is already counting down (`shutdown cancel` stops it)");
                } else {
                    let seconds = seconds.unwrap_or(self.countdown_s);
                    let reason = reason.unwrap_or_else(|| "operator shutdown".into());
                    self.say(&format!("shutting down in {seconds} s: {reason}"));
                    self.start_countdown(host, now, seconds, reason);
                    return self.countdown.as_ref().is_some_and(|c| c.due(now));
                }
            }
            AdminCommand::RecordStart(path) => match self.start_recording(host, path) {
                Ok(path) => self.say(&format!("recording a demo to {}", path.display())),
                Err(e) => self.say(&format!("not recording: {e}")),
            },
            AdminCommand::RecordStop => match host.stop_recording() {
                Some(s) => {
                    info!(demo = %s.label, records = s.stats.records, bytes = s.stats.bytes, "demo recording stopped");
                    let tail = s
                        .failure
                        .map(|f| format!(" (but: {f})"))
                        .unwrap_or_default();
                    self.say(&format!(
                        "stopped recording {}: {} records, {} keyframes, {} bytes{tail}",
                        s.label, s.stats.records, s.stats.keyframes, s.stats.bytes
                    ));
                }
                None => self.say("not recording"),
            },
            AdminCommand::RecordStatus => match host.recording() {
                Some((label, st)) => self.say(&format!(
                    "recording {label}: {} records, {} keyframes, {} bytes",
                    st.records, st.keyframes, st.bytes
                )),
                None => self.say("not recording (`record start [file]`)"),
            },
            AdminCommand::Reserve(seconds) => match &self.agones {
                Some(side) => {
                    side.send(SidecarOp::Reserve(seconds));
                    let how = if seconds == 0 {
                        "until `unreserve` or an allocation".to_string()
                    } else {
                        format!("for {seconds} s")
                    };
                    self.say(&format!("asking Agones to reserve this server {how}"));
                }
                None => self.say("not running under Agones (`orchestrator = \"agones\"`)"),
            },
            AdminCommand::Unreserve => match &self.agones {
                Some(side) => {
                    side.send(SidecarOp::Ready);
                    self.say("asking Agones to mark this server Ready again");
                }
                None => self.say("not running under Agones (`orchestrator = \"agones\"`)"),
            },
            AdminCommand::ShutdownCancel => {
                if self.countdown.take().is_some() {
                    self.metrics.set_shutting_down(false);
                    host.set_accepting(true);
                    if let Some(side) = &self.agones {
                        side.send(SidecarOp::Accepting(true));
                    }
                    host.notice(now, "server shutdown cancelled");
                    info!("shutdown cancelled");
                    self.say("shutdown cancelled");
                } else {
                    self.say("no shutdown pending");
                }
            }
        }
        false
    }

    fn status(&self, host: &Host) -> String {
        use std::fmt::Write;
        let (ticks, mean, max) = self.metrics.tick_summary();
        let up = (self.clock)().saturating_sub(self.started);
        let mut s = format!(
            "tick {} | uptime {:.0} s | map {} | {} players (max {}) | {} entities | tick mean {:.2} ms, max {:.2} ms over {} ticks",
            host.tick(),
            up.as_secs_f64(),
            host.map().0,
            host.players(),
            host.config().max_clients,
            host.world().scene().len(),
            mean.as_secs_f64() * 1e3,
            max.as_secs_f64() * 1e3,
            ticks,
        );
        if let Some(c) = &self.countdown {
            let _ = write!(s, " | shutting down: {}", c.reason);
        }
        if let Some(side) = &self.agones {
            let _ = write!(s, " | {}", side.port.link.status_line((self.clock)()));
        }
        if let Some(soak) = &self.soak {
            let _ = write!(s, " | {}", soak.verdict().status_line());
        }
        for c in host.clients() {
            let _ = write!(
                s,
                "\n  client {} {:?} conn {} {:?}: in {} B, out {} B",
                c.client.map_or("-".to_string(), |id| id.to_string()),
                c.name,
                c.conn,
                c.phase,
                c.session.stream_bytes_in + c.session.datagram_bytes_in,
                c.session.stream_bytes_out + c.session.datagram_bytes_out,
            );
        }
        s
    }

    fn refresh_metrics(&mut self, host: &mut Host) {
        use std::sync::atomic::Ordering::Relaxed;
        let m = &self.metrics;
        if let Some(soak) = &self.soak {
            m.set_soak(soak.verdict().clone());
        }
        m.players.store(host.players() as u64, Relaxed);
        m.entities.store(host.world().scene().len() as u64, Relaxed);
        let w = host.world().stats();
        m.lagcomp_shots.store(w.lagcomp_shots, Relaxed);
        m.lagcomp_rewind_ticks
            .store(w.lagcomp_rewind_ticks, Relaxed);
        m.lagcomp_capped.store(w.lagcomp_capped, Relaxed);
        m.fell_out_of_world.store(w.fell_out_of_world, Relaxed);
        let stats = host.stats();
        m.connections_refused
            .store(stats.refused_full + stats.refused_version, Relaxed);
        m.spectators.store(host.spectators() as u64, Relaxed);
        m.spectators_refused
            .store(stats.refused_spectators_full, Relaxed);
        m.recordings.store(stats.recordings, Relaxed);
        m.recordings_failed.store(stats.recordings_failed, Relaxed);
        match host.recording() {
            Some((_, r)) => {
                m.recording_active.store(1, Relaxed);
                m.recording_bytes.store(r.bytes, Relaxed);
            }
            None => m.recording_active.store(0, Relaxed),
        }
        let mut dropped = stats.inputs_dropped_departed;
        let mut seen = BTreeMap::new();
        for c in host.clients() {
            let i = c.input;
            dropped += i.rate_limited + i.frames_rate_limited + i.frames_overflow;
            let Some(client) = c.client else { continue };
            let bytes_in = c.session.stream_bytes_in + c.session.datagram_bytes_in;
            let bytes_out = c.session.stream_bytes_out + c.session.datagram_bytes_out;
            let (_, was_in, was_out) = self.traffic.get(&c.conn).copied().unwrap_or((client, 0, 0));
            m.client_traffic(
                client,
                bytes_in.saturating_sub(was_in),
                bytes_out.saturating_sub(was_out),
            );
            seen.insert(c.conn, (client, bytes_in, bytes_out));
        }
        m.inputs_dropped.store(dropped, Relaxed);
        self.traffic = seen;
        for d in host.take_departures() {
            m.client_left(d.client, reason_label(&d.reason));
        }
    }
}

impl LoopHook for OpsHook {
    fn after_tick(&mut self, host: &mut Host, events: &[Event], took: Duration, _now: Duration) {
        self.metrics.record_tick(took, (self.clock)());
        if let Some(soak) = self.soak.as_mut() {
            soak.after_tick(host, events);
        }
    }

    fn poll(&mut self, host: &mut Host, now: Duration) -> bool {
        if let Some(path) = self.record_at_start.take() {
            match self.start_recording(host, Some(path)) {
                Ok(path) => info!(demo = %path.display(), "recording a demo"),
                Err(e) => error!("--record: {e}"),
            }
        }
        if let Some(s) = host.take_ended_recording()
            && let Some(why) = &s.failure
        {
            self.say(&format!(
                "demo recording {} stopped after {} records: {why}",
                s.label, s.stats.records
            ));
        }
        while let Ok(control) = self.controls.try_recv() {
            match control {
                Control::Line(line) => match console::parse(&line) {
                    Ok(Some(command)) => {
                        if self.execute(host, now, command) {
                            return true;
                        }
                    }
                    Ok(None) => {}
                    Err(help) => self.say(&help),
                },
                Control::GameServer(gs) => self.game_server(host, now, gs),
                Control::Signal(name) => {
                    if self.countdown.is_some() {
                        info!(signal = name, "second signal: stopping now");
                        return true;
                    }
                    let reason = format!("server stopping ({name})");
                    let seconds = self.countdown_s;
                    self.start_countdown(host, now, seconds, reason);
                }
            }
        }
        if let Some(side) = self.agones.as_mut() {
            side.track(host);
        }
        if let Some(c) = self.countdown.as_mut() {
            if let Some(msg) = c.poll(now) {
                info!("{msg}");
                host.notice(now, &msg);
            }
            if c.due(now) {
                return true;
            }
        }
        if let Some(every) = self.checkpoint_every
            && now.saturating_sub(self.last_checkpoint) >= every
        {
            self.checkpoint(host);
            self.last_checkpoint = now;
        }
        if self
            .last_metrics
            .is_none_or(|t| now.saturating_sub(t) >= METRICS_PERIOD)
        {
            self.refresh_metrics(host);
            self.last_metrics = Some(now);
        }
        false
    }

    fn before_shutdown(&mut self, host: &mut Host, now: Duration) {
        self.metrics.set_shutting_down(true);
        let reason = self
            .countdown
            .as_ref()
            .map_or("server stopping".to_string(), |c| c.reason.clone());
        if self.countdown.is_none() {
            host.notice(now, &format!("server shutting down now: {reason}"));
        }
        host.set_accepting(false);
        let tick = self.checkpoint(host);
        info!(tick, "final checkpoint queued");
        // Everyone is being disconnected: the players list empties before `Shutdown`.
        if let Some(side) = self.agones.as_mut() {
            side.players.update(&[], &mut side.out);
            let ops = std::mem::take(&mut side.out);
            for op in ops {
                side.send(op);
            }
            side.send(SidecarOp::Sessions(0));
        }
        self.refresh_metrics(host);
    }
}

/// The one line printed when the server is up (stdout), key=value for scripts.
pub fn ready_line(
    addr: SocketAddr,
    map: &str,
    tick_rate: u32,
    fingerprint: &str,
    metrics: Option<SocketAddr>,
) -> String {
    format!(
        "ready addr={addr} map={map} tick_rate={tick_rate} fingerprint={fingerprint} metrics={}",
        metrics.map_or("off".to_string(), |m| format!("http://{m}"))
    )
}

#[allow(
    clippy::print_stdout,
    reason = "console replies go to the operator's terminal"
)]
fn print_reply(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{text}");
    let _ = out.flush();
}

/// Runs the dedicated server until it is shut down. Returns once the final checkpoint is on
/// disk and the clients have been told.
pub fn serve(flags: &RunFlags) -> Result<()> {
    let config = ServerConfig::resolve(&flags.config)?;
    init_logging(config.log_format, "info");
    serve_config(&config, flags)
}

/// [`serve`] with an already resolved configuration.
pub fn serve_config(config: &ServerConfig, flags: &RunFlags) -> Result<()> {
    let start = uptime();
    if let Some(p) = &flags.record
        && p.exists()
    {
        bail!(
            "--record {}: the file exists (a demo is never overwritten)",
            p.display()
        );
    }
    let map = load_map(config.map.as_deref())?;
    let (world, host_config) = world_and_host(config);
    let store = CheckpointStore::new(&config.state_dir, CHECKPOINTS_KEPT);
    let (host, origin) = build_host(&map, world, host_config.clone(), &store, flags.resume)?;
    info!("{origin}");
    let step = Duration::from_secs_f64(1.0 / f64::from(config.tick_rate));
    let metrics = Arc::new(Metrics::new(step));

    // Bind the metrics port before anything else so a taken port refuses to start.
    let metrics_listener = match config.metrics_addr {
        Some(addr) => {
            let l = std::net::TcpListener::bind(addr).with_context(|| {
                format!("invalid `metrics_addr`: cannot listen on {addr} (in use?)")
            })?;
            l.set_nonblocking(true)?;
            Some(l)
        }
        None => None,
    };
    let metrics_addr = match &metrics_listener {
        Some(l) => Some(l.local_addr()?),
        None => None,
    };

    let ops_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("ops")
        .enable_all()
        .build()
        .context("starting the operations runtime")?;
    let agones = match config.orchestrator {
        Orchestrator::Agones => Some(AgonesSdk::from_env(uptime).map_err(anyhow::Error::msg)?),
        Orchestrator::None => None,
    };
    let (sidecar_tx, sidecar_rx) = tokio::sync::mpsc::unbounded_channel();

    let (control_tx, control_rx) = std::sync::mpsc::channel();
    let (jobs, writer) = checkpoint_writer(store, metrics.clone());
    let hook = OpsHook::new(
        config,
        metrics.clone(),
        control_rx,
        jobs,
        Box::new(print_reply),
        uptime,
    )
    .record_at_start(flags.record.clone());
    let hook = if config.soak_invariants {
        hook.soak(&map, flags.plant_fault)
    } else {
        if flags.plant_fault.is_some() {
            bail!("--plant-fault needs --soak-invariants (nothing would check for it)");
        }
        hook
    };
    let hook = match &agones {
        Some(sdk) => {
            metrics.set_agones(sdk.link().clone());
            hook.agones(AgonesPort {
                link: sdk.link().clone(),
                ops: sidecar_tx.clone(),
                maps_dir: maps_dir(config.map.as_deref()),
            })
        }
        None => hook,
    };
    let cert = match (&config.cert_file, &config.key_file) {
        (Some(cert), Some(key)) => CertSource::Files {
            cert: cert.clone(),
            key: key.clone(),
        },
        _ => CertSource::SelfSigned {
            state_dir: config.state_dir.clone(),
        },
    };
    let options = ServerOptions {
        bind: config.bind,
        cert,
        rendezvous: (!flags.no_advertise).then(rendezvous_dir),
        host: host_config,
        run: LoopConfig {
            fast: flags.fast,
            max_catch_up: flags.max_catch_up,
            ticks: flags.ticks,
            report_every: Some(Duration::from_secs(10)),
        },
        io_threads: 1,
    };
    let server = RunningServer::start_with_hook(host, options, Box::new(hook))
        .context("starting the server")?;
    let addr = server.addr();
    metrics.set_endpoint(server.endpoint_stats_shared());

    if let Some(l) = metrics_listener {
        let m = metrics.clone();
        ops_rt.spawn(async move {
            match tokio::net::TcpListener::from_std(l) {
                Ok(l) => super::http::serve(l, m, uptime).await,
                Err(e) => error!(error = %e, "metrics endpoint failed"),
            }
        });
    }
    metrics.set_ready(true);
    let mut agones_tasks = Vec::new();
    if let Some(sdk) = &agones {
        ops_rt.block_on(async {
            match sdk.ready().await {
                Ok(()) => info!("Agones: Ready"),
                Err(e) => error!(error = %e, "Agones Ready failed"),
            }
        });
        agones_tasks.push(ops_rt.spawn(sdk.clone().health_loop(metrics.clone())));
        let capacities = Capacities {
            players: config.max_players,
            sessions: config.max_players + config.max_spectators,
        };
        ops_rt.spawn(players::run_writer(sdk.clone(), capacities, sidecar_rx));
        let tx = control_tx.clone();
        agones_tasks.push(ops_rt.spawn(watch::watch_loop(sdk.clone(), move |gs| {
            let _ = tx.send(Control::GameServer(gs));
        })));
    }
    print_reply(&ready_line(
        addr,
        &map.source,
        config.tick_rate,
        &server.fingerprint().to_string(),
        metrics_addr,
    ));
    let connect_to = if addr.ip().is_unspecified() {
        SocketAddr::from(([127, 0, 0, 1], addr.port()))
    } else {
        addr
    };
    info!(
        "connect with: client --connect {connect_to} --cert-hash {}",
        server.fingerprint()
    );
    info!(
        "started in {:.0} ms",
        (uptime().saturating_sub(start)).as_secs_f64() * 1e3
    );

    // Console: one thread reading stdin lines (EOF just ends the console: a server under a
    // supervisor has no terminal).
    {
        let tx = control_tx.clone();
        let _ = std::thread::Builder::new()
            .name("console".into())
            .spawn(move || {
                let stdin = std::io::stdin();
                let mut line = String::new();
                loop {
                    line.clear();
                    match stdin.read_line(&mut line) {
                        Ok(0) | Err(_) => break,
                        Ok(_) => {
                            if tx.send(Control::Line(line.clone())).is_err() {
                                break;
                            }
                        }
                    }
                }
            });
    }
    // Signals: the first starts the countdown, the second stops now.
    {
        let tx = control_tx.clone();
        ops_rt.spawn(async move {
            #[cfg(unix)]
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
            loop {
                #[cfg(unix)]
                let name = tokio::select! {
                    r = tokio::signal::ctrl_c() => { if r.is_err() { return; } "Ctrl-C" }
                    Some(()) = async { match term.as_mut() { Some(t) => t.recv().await, None => std::future::pending().await } } => "SIGTERM",
                };
                #[cfg(not(unix))]
                let name = {
                    if tokio::signal::ctrl_c().await.is_err() {
                        return;
                    }
                    "Ctrl-C"
                };
                info!(signal = name, "signal received");
                if tx.send(Control::Signal(name)).is_err() {
                    return;
                }
            }
        });
    }
    drop(control_tx);

    while !server.is_finished() {
        std::thread::sleep(Duration::from_millis(50));
    }
    server.wait();
    // The hook (and its job sender) went with the tick thread: the writer drains and ends.
    let _ = writer.join();
    let open = crate::net::demo_file::wait_for_writers(Duration::from_secs(10));
    if open > 0 {
        warn!(
            open,
            "demo files still closing at exit (the disk is slow); their tails may be cut"
        );
    }
    // Last: `Shutdown`, through the sidecar writer so that everything queued before it (the
    // drain label, the players leaving) reaches the sidecar first; the final checkpoint is on
    // disk by now (the writer thread was joined above).
    if agones.is_some() {
        // No Health and no watch after `Shutdown`.
        for task in agones_tasks {
            task.abort();
        }
        let (done_tx, done_rx) = tokio::sync::oneshot::channel();
        let sent = sidecar_tx.send(SidecarOp::Shutdown(done_tx)).is_ok();
        let result = ops_rt.block_on(async {
            if !sent {
                return Err("the sidecar writer is gone".to_string());
            }
            match tokio::time::timeout(AGONES_TIMEOUT * 4, done_rx).await {
                Ok(Ok(r)) => r,
                Ok(Err(_)) => Err("the sidecar writer is gone".to_string()),
                Err(_) => Err("the queue before it did not drain in time".to_string()),
            }
        });
        match result {
            Ok(()) => info!("Agones: Shutdown"),
            Err(e) => warn!(error = %e, "Agones Shutdown failed"),
        }
    }
    drop(sidecar_tx);
    ops_rt.shutdown_timeout(Duration::from_millis(200));
    info!("stopped");
    Ok(())
}

/// Where an allocation's map file is looked up: the folder of the configured map, else the
/// working directory.
pub fn maps_dir(map: Option<&Path>) -> PathBuf {
    map.and_then(Path::parent)
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// The state directory's checkpoint folder (for tools and tests).
pub fn checkpoint_dir(state_dir: &Path) -> PathBuf {
    CheckpointStore::new(state_dir, CHECKPOINTS_KEPT)
        .dir()
        .to_path_buf()
}
