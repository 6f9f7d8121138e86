//! The soak runner behind `soak run` and `soak replay`: an in-process server on
//! `127.0.0.1:0` (optionally behind the impairment relay), N headless bots over real loopback
//! QUIC driven by bot scripts (with churn), the invariant checker on every tick inside the
//! server's tick loop ([`SoakHook`]), the reproduction recorder, a live progress line, and the
//! final [`SoakReport`] judged against the thresholds.
//!
//! This is a shell: it reads the clock, stderr's terminal status and files.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use engine_content::MapData;
use engine_netclient::bot::{Bot, BotConfig, BotDriver, BotScript, Drive, SharedDriver};
use engine_netclient::net::ConnectConfig;
use engine_protocol::EntityId;
use engine_protocol::messages::{DisconnectReason, Fingerprint};
use tracing::{info, warn};

use crate::expect::{
    BodyView, Condition, EventKind, ExpectCounts, Expectation, Expectations, Registration,
};
use crate::impair::{self, Impairment};
use crate::invariants::{
    InvariantChecker, InvariantConfig, PLANTED_AT, Violation, plant_fall_fault,
};
use crate::log::{LogLine, LogWriter};
use crate::remote::Scrape;
use crate::report::{
    SERIES_WINDOW_S, SLOWEST_KEPT, SeriesPoint, SlowTick, SoakReport, Thresholds, TickWindow,
    assemble_series, host_steal_ms, percentile, resident_bytes,
};
use crate::repro::{Recorder, Repro, replay};
use crate::script::{self, Observed, Script, ScriptRunner};
use crate::void_map::{VOID_MAP_NAME, void_map};
use engine_server::net::host::{ConnId, Host, HostConfig};
use engine_server::net::limits::NetLimits;
use engine_server::net::run::{LoopConfig, LoopHook, RunningServer, ServerOptions};
use engine_server::net::slow_ticks::SlowTicks;
use engine_server::net::tls::CertSource;
use engine_server::replication::ReplicationConfig;
use engine_sim::events::Event;
use engine_sim::rng::SimRng;
use engine_sim::world::WorldConfig;

/// Most violations kept in the report (the count goes on).
const MAX_VIOLATIONS_KEPT: usize = 100;

/// `HOST:PORT`, `http://HOST:PORT` or `http://HOST:PORT/metrics`.
fn metrics_addr_arg(s: &str) -> Result<SocketAddr, String> {
    let bare = s.strip_prefix("http://").unwrap_or(s);
    let bare = bare
        .strip_suffix("/metrics")
        .unwrap_or(bare)
        .trim_end_matches('/');
    use std::net::ToSocketAddrs;
    bare.to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .ok_or_else(|| format!("`{s}` is not HOST:PORT or http://HOST:PORT"))
}

fn duration_arg(s: &str) -> Result<Duration, String> {
    script::parse_duration(s).map(Duration::from_secs_f64)
}

/// `soak run` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct SoakArgs {
    /// Headless bots (real QUIC clients).
    #[arg(long, default_value_t = 8)]
    pub bots: u32,
    /// The server's player slots (default: one per bot and 8 spare). Fewer than `--bots` is an
    /// overload soak: the extra bots are refused (`ServerFull`) and keep retrying with backoff,
    /// churn frees slots for them, and the run fails if the server ever admits more.
    #[arg(long)]
    pub max_players: Option<u32>,
    /// Aim the bots at a server that is already running (HOST:PORT) instead of an in-process
    /// one; needs --cert-hash and --target-metrics. The server's side of the verdict (tick
    /// times, heap, and its invariants when it runs --soak-invariants) comes from its metrics.
    #[arg(long, value_name = "HOST:PORT")]
    pub target: Option<SocketAddr>,
    /// The target's certificate SHA-256 (the server prints it).
    #[arg(long, value_name = "SHA256")]
    pub cert_hash: Option<Fingerprint>,
    /// The target's metrics endpoint (its `metrics_addr`, as HOST:PORT or the
    /// `http://HOST:PORT` its ready line prints), scraped every 5 s window.
    #[arg(long, value_name = "HOST:PORT", value_parser = metrics_addr_arg)]
    pub target_metrics: Option<SocketAddr>,
    /// How long to run: 90s, 2m, 3h.
    #[arg(long, default_value = "60s", value_parser = duration_arg)]
    pub duration: Duration,
    /// Bot script (assets/soak/README.md); every bot runs it. Default: the shipped scripts,
    /// bot i running script i mod count.
    #[arg(long, value_name = "FILE")]
    pub script: Option<PathBuf>,
    /// Seed of the scripts' random choices and of the impairment (bot i uses seed + i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Added one-way latency per direction, milliseconds.
    #[arg(long, default_value_t = 0.0)]
    pub latency: f64,
    /// Latency spread (±), milliseconds.
    #[arg(long, default_value_t = 0.0)]
    pub jitter: f64,
    /// Datagram loss probability per direction (0.02 = 2 %).
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Share of the bots that leave and rejoin per minute (0.1 = 10 %), on top of the scripts'
    /// own `leave` steps.
    #[arg(long, default_value_t = 0.0)]
    pub churn: f64,
    /// Measurements before this are not judged (default: a quarter of the run, at most 30 s).
    #[arg(long, value_parser = duration_arg)]
    pub warmup: Option<Duration>,
    /// Map file; the default arena when omitted; `generated:void` for the generated void map
    /// (platforms over nothing, `engine_soak::void_map`).
    #[arg(long)]
    pub map: Option<PathBuf>,
    #[arg(long, default_value_t = 60)]
    pub tick_rate: u32,
    #[arg(long, default_value_t = 30)]
    pub snapshot_rate: u32,
    /// Per-client outbound cap, bytes per second.
    #[arg(long, default_value_t = 64 * 1024)]
    pub bandwidth_cap: u32,
    /// Write the JSON report here.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Write the report as one self-contained HTML page here (plots over time, thresholds,
    /// violations; readable offline).
    #[arg(long, value_name = "FILE")]
    pub report_html: Option<PathBuf>,
    /// Where reproduction files (and the server's certificate) go.
    #[arg(long, default_value = "soak-out")]
    pub out_dir: PathBuf,
    /// The rolling log: a JSON line every 5 s window, each violation, and the final report,
    /// flushed as written, so a killed soak leaves its data (`soak resume-report` rebuilds
    /// the report from it). Default: `<out-dir>/soak-log.jsonl`.
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// Threshold: tick p99 as a share of the tick budget.
    #[arg(long, default_value_t = Thresholds::default().tick_p99_share)]
    pub max_tick_p99: f64,
    /// Threshold: longest tick as a share of the budget.
    #[arg(long, default_value_t = Thresholds::default().tick_max_share)]
    pub max_tick: f64,
    /// Threshold: memory growth after warm-up (0.05 = 5 %), of the live heap when the binary
    /// counts allocations (`soak` does), else of resident memory.
    #[arg(long, default_value_t = Thresholds::default().memory_growth)]
    pub max_memory_growth: f64,
    /// Threshold: per-client outbound p99 as a share of the cap.
    #[arg(long, default_value_t = Thresholds::default().outbound_share)]
    pub max_outbound: f64,
    /// Threshold: invariant violations allowed.
    #[arg(long, default_value_t = Thresholds::default().violations)]
    pub max_violations: usize,
    /// Self-test of the violation pipeline: at this tick, lift one bot's character 50 m up
    /// outside the arena and disable the world's kill height, so it falls below the map alive,
    /// which must be caught and reproduced.
    #[arg(long, value_name = "TICK")]
    pub plant_fault: Option<u64>,
}

impl SoakArgs {
    fn thresholds(&self) -> Thresholds {
        Thresholds {
            tick_p99_share: self.max_tick_p99,
            tick_max_share: self.max_tick,
            memory_growth: self.max_memory_growth,
            outbound_share: self.max_outbound,
            violations: self.max_violations,
        }
    }

    fn validate(&self) -> Result<()> {
        if self.bots == 0 || self.bots > 1024 {
            bail!("--bots must be within 1..=1024, got {}", self.bots);
        }
        if self.duration < Duration::from_secs(1) {
            bail!("--duration must be at least 1 s");
        }
        for (name, v) in [("--latency", self.latency), ("--jitter", self.jitter)] {
            if !(v.is_finite() && (0.0..=10_000.0).contains(&v)) {
                bail!("{name} must be between 0 and 10000 ms, got {v}");
            }
        }
        if !(self.loss.is_finite() && (0.0..1.0).contains(&self.loss)) {
            bail!("--loss must be within [0, 1), got {}", self.loss);
        }
        if !(self.churn.is_finite() && (0.0..=60.0).contains(&self.churn)) {
            bail!(
                "--churn must be within [0, 60] (a share per minute), got {}",
                self.churn
            );
        }
        if !(1..=1000).contains(&self.tick_rate)
            || self.snapshot_rate == 0
            || self.snapshot_rate > self.tick_rate
        {
            bail!("--tick-rate must be within 1..=1000 and --snapshot-rate within 1..=tick rate");
        }
        if self.bandwidth_cap < 4096 {
            bail!("--bandwidth-cap must be at least 4096");
        }
        if self.target.is_some() {
            if self.cert_hash.is_none() || self.target_metrics.is_none() {
                bail!(
                    "--target needs --cert-hash (the server prints its certificate's SHA-256) and \
                     --target-metrics (its metrics_addr: the server's verdict comes from there)"
                );
            }
            if self.map.is_some() || self.plant_fault.is_some() {
                bail!(
                    "--map and --plant-fault are the in-process server's; a target runs its own map \
                     (server --map) and plants its own fault (server --soak-invariants --plant-fault)"
                );
            }
        } else if self.cert_hash.is_some() || self.target_metrics.is_some() {
            bail!("--cert-hash and --target-metrics go with --target");
        }
        Ok(())
    }
}

/// What the tick loop publishes for the progress line and the report.
#[derive(Debug, Default)]
struct Live {
    tick: u64,
    tick_p99_window_ms: f64,
    players: usize,
    /// The most players in game at once.
    players_max: usize,
    refused_full: u64,
    out_bytes_per_s: f64,
    /// Filled when the server stops.
    ticks_judged: Vec<f32>,
    cpu_judged: Vec<f32>,
    /// CPU times of ticks during which the hypervisor stole CPU from the machine.
    cpu_stolen: Vec<f32>,
    slowest: Vec<SlowTick>,
    traffic: Vec<f64>,
    violations: Vec<Violation>,
    violation_count: u64,
    repro_file: Option<PathBuf>,
    checks: u64,
    falls: u64,
    falls_outside_bounds: u64,
    expectations: ExpectCounts,
    expectation_voids: Vec<String>,
    /// Series windows closed and violations found since the main loop last took them (for
    /// the rolling log).
    closed_windows: Vec<(u64, TickWindow)>,
    new_violations: Vec<Violation>,
    inputs_dropped: u64,
    ticks: u64,
    /// Per series window (index): tick count, p50, p99, max (ms) and violations.
    tick_series: BTreeMap<u64, TickWindow>,
    /// Per-client outbound rates measured so far: their sum and count.
    traffic_sum: f64,
    traffic_count: u64,
}

/// The series window `t` falls in.
fn series_window(t: Duration) -> u64 {
    (t.as_secs_f64() / SERIES_WINDOW_S) as u64
}

/// Invariant checks, reproduction recording and measurements inside the tick loop.
struct SoakHook {
    map: MapData,
    checker: InvariantChecker,
    recorder: Recorder,
    membership: u64,
    recorder_interval: u64,
    warmup: Duration,
    durations: Vec<f32>,
    /// CPU time of the tick thread per tick after warm-up (ms), and the thread's CPU clock
    /// when the previous `after_tick` returned.
    cpu_durations: Vec<f32>,
    cpu_mark: Option<Duration>,
    /// Ticks whose interval saw hypervisor steal are kept apart: their CPU clock ran while
    /// the virtual CPU did not.
    cpu_stolen: Vec<f32>,
    steal_mark: Option<f64>,
    /// The last tick's CPU time, whether steal showed up in its interval, and what happened
    /// in it, until the next tick says whether steal was booked just after it.
    cpu_pending: Option<(f32, bool, SlowTick)>,
    /// The last tick's split (from `tick_split`), and what happened in each tick (the
    /// server's own notes).
    split: (Duration, Duration),
    notes: SlowTicks,
    /// The judged ticks with the most CPU time, slowest first.
    slowest: Vec<SlowTick>,
    window: Vec<f32>,
    last_publish: Duration,
    last_traffic: Duration,
    /// Per-client outbound rates are measured over windows this long.
    traffic_window: Duration,
    traffic_prev: std::collections::BTreeMap<ConnId, u64>,
    traffic: Vec<f64>,
    violations: Vec<Violation>,
    violation_count: u64,
    repro_file: Option<PathBuf>,
    out_dir: PathBuf,
    plant_fault: Option<u64>,
    /// Expectations the bots' scripts reached: (bot number, expectation).
    expectations: mpsc::Receiver<(u32, Expectation)>,
    /// Per bot: bumped when it died and its script did not expect it (the script restarts).
    restarts: Vec<Arc<AtomicU64>>,
    ticks: u64,
    live: Arc<Mutex<Live>>,
    /// Closed series windows, and the open one: its index, tick times and violations.
    series: BTreeMap<u64, TickWindow>,
    window_index: u64,
    window_ticks: Vec<f32>,
    window_violations: u64,
    /// Closed windows and violations not yet handed to the main loop's log.
    log_windows: Vec<(u64, TickWindow)>,
    log_violations: Vec<Violation>,
}

impl SoakHook {
    /// Files one tick's CPU time as judged, or apart when the hypervisor stole time in it.
    fn classify(&mut self, ms: f32, stolen: bool, note: SlowTick) {
        if stolen {
            self.cpu_stolen.push(ms);
        } else {
            self.cpu_durations.push(ms);
            let at = self.slowest.partition_point(|s| s.cpu_ms >= f64::from(ms));
            if at < SLOWEST_KEPT {
                self.slowest.insert(
                    at,
                    SlowTick {
                        cpu_ms: f64::from(ms),
                        ..note
                    },
                );
                self.slowest.truncate(SLOWEST_KEPT);
            }
        }
    }

    /// What happened in the tick that just ran, for the slowest-ticks list.
    fn note(&mut self, host: &Host, events: &[Event], took: Duration) -> SlowTick {
        let n = self.notes.note(
            host.tick(),
            took,
            self.split.0,
            &host.stats(),
            events.len(),
            host.players(),
        );
        SlowTick {
            tick: n.tick,
            cpu_ms: 0.0,
            wall_ms: n.took.as_secs_f64() * 1e3,
            simulate_ms: n.simulate.as_secs_f64() * 1e3,
            replicate_ms: self.split.1.as_secs_f64() * 1e3,
            joins: n.joins,
            leaves: n.leaves,
            map_changes: n.map_changes,
            snapshot: n.snapshot,
            events: n.events as u64,
            players: n.players as u64,
        }
    }

    /// The expectations the bots reached since the last tick, each with the bot's body (its
    /// connection is named `soak-<bot>-<script>`).
    fn registrations(&self, host: &Host) -> Vec<Registration> {
        let arrived: Vec<(u32, Expectation)> = self.expectations.try_iter().collect();
        if arrived.is_empty() {
            return Vec::new();
        }
        let clients = host.clients();
        arrived
            .into_iter()
            .map(|(bot, expectation)| Registration {
                bot,
                entity: clients
                    .iter()
                    .find(|c| bot_of(&c.name) == Some(bot))
                    .and_then(|c| c.player),
                expectation,
            })
            .collect()
    }

    /// Restarts the script of each bot that died in this tick with no `expect event died`
    /// running on it.
    fn restart_unexpected_deaths(&self, host: &Host, events: &[Event]) {
        let deaths: Vec<EntityId> = events
            .iter()
            .filter_map(|e| match e {
                Event::Died { victim, .. }
                    if !self.checker.expectations.expects(*victim, EventKind::Died) =>
                {
                    Some(*victim)
                }
                _ => None,
            })
            .collect();
        if deaths.is_empty() {
            return;
        }
        for c in host.clients() {
            let Some(bot) = bot_of(&c.name) else {
                continue;
            };
            if c.player.is_some_and(|p| deaths.contains(&p))
                && let Some(r) = self.restarts.get(bot as usize)
            {
                r.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    fn membership(host: &Host) -> u64 {
        let s = host.stats();
        s.joins + s.leaves + s.map_changes
    }

    /// Lifts a player; returns it (the move is a teleport, not motion).
    fn plant(&self, host: &mut Host) -> Option<EntityId> {
        let Some(victim) = host.clients().into_iter().find_map(|c| c.player) else {
            warn!("--plant-fault: no player in game yet; nothing planted");
            return None;
        };
        if plant_fall_fault(host.world_mut(), victim) {
            info!(%victim, "planted fault: character lifted outside the arena, kill height disabled");
            return Some(victim);
        }
        None
    }

    fn publish(&mut self, final_: bool, host: &Host) {
        let mut live = self.live.lock().unwrap_or_else(|p| p.into_inner());
        live.tick = host.tick();
        live.players = host.players();
        live.players_max = live.players_max.max(live.players);
        live.refused_full = host.stats().refused_full;
        let w: Vec<f64> = self.window.iter().map(|&v| f64::from(v)).collect();
        live.tick_p99_window_ms = percentile(&w, 99.0);
        live.checks = self.checker.checks;
        live.falls = self.checker.falls;
        live.falls_outside_bounds = self.checker.falls_outside_bounds;
        live.expectations = self.checker.expectations.counts;
        live.closed_windows.append(&mut self.log_windows);
        live.new_violations.append(&mut self.log_violations);
        live.expectation_voids
            .clone_from(&self.checker.expectations.recent_voids);
        live.violation_count = self.violation_count;
        live.repro_file.clone_from(&self.repro_file);
        live.ticks = self.ticks;
        if let Some(&last) = self.traffic.last() {
            live.out_bytes_per_s = last;
        }
        let seen = (live.traffic_count as usize).min(self.traffic.len());
        live.traffic_sum += self.traffic[seen..].iter().sum::<f64>();
        live.traffic_count = self.traffic.len() as u64;
        if final_ {
            live.ticks_judged.clone_from(&self.durations);
            live.cpu_judged.clone_from(&self.cpu_durations);
            live.cpu_stolen.clone_from(&self.cpu_stolen);
            live.slowest.clone_from(&self.slowest);
            live.traffic.clone_from(&self.traffic);
            live.violations.clone_from(&self.violations);
            live.tick_series.clone_from(&self.series);
            if !self.window_ticks.is_empty() {
                live.tick_series.insert(
                    self.window_index,
                    TickWindow::of(&self.window_ticks, self.window_violations),
                );
            }
            let stats = host.stats();
            live.inputs_dropped = stats.inputs_dropped_departed
                + host
                    .clients()
                    .iter()
                    .map(|c| {
                        c.input.rate_limited + c.input.frames_rate_limited + c.input.frames_overflow
                    })
                    .sum::<u64>();
        }
    }
}

impl LoopHook for SoakHook {
    fn tick_split(&mut self, simulate: Duration, replicate: Duration) {
        self.split = (simulate, replicate);
    }

    fn after_tick(&mut self, host: &mut Host, events: &[Event], took: Duration, now: Duration) {
        // The tick thread's CPU time since the last hook returned: the tick (and the network
        // work around it), without the hook's own checks and without time spent descheduled.
        let cpu = thread_cpu_time();
        let steal = host_steal_ms();
        let note = self.note(host, events, took);
        // The series window this tick ends in (violations found below are counted in it).
        let index = series_window(now);
        if index != self.window_index {
            if !self.window_ticks.is_empty() {
                let closed = TickWindow::of(&self.window_ticks, self.window_violations);
                self.series.insert(self.window_index, closed);
                self.log_windows.push((self.window_index, closed));
            }
            self.window_index = index;
            self.window_ticks.clear();
            self.window_violations = 0;
        }

        if let Some(mark) = self.cpu_mark
            && now >= self.warmup
        {
            let ms = (cpu.saturating_sub(mark).as_secs_f64() * 1e3) as f32;
            let stolen = steal.zip(self.steal_mark).is_some_and(|(s, m)| s > m);
            // The kernel books steal at its next timer tick, which may fall in the following
            // interval: a tick counts as stolen when steal showed up in its interval or the next.
            if let Some((previous, previous_stolen, previous_note)) =
                self.cpu_pending.replace((ms, stolen, note))
            {
                self.classify(previous, previous_stolen || stolen, previous_note);
            }
        }
        self.steal_mark = steal;
        let tick = host.tick();
        self.ticks += 1;
        let mut planted = Vec::new();
        if self.plant_fault == Some(tick)
            && let Some(victim) = self.plant(host)
        {
            // Checked as the teleport it is; the recording restarts after it (it is not an
            // input, so a replay could not redo it).
            planted.extend_from_slice(events);
            planted.push(Event::Respawned {
                entity: victim,
                position: PLANTED_AT,
            });
        }
        let events = if planted.is_empty() { events } else { &planted };
        self.restart_unexpected_deaths(host, events);
        let registrations = self.registrations(host);
        for r in &registrations {
            self.checker.expect(host.world(), tick, r.clone());
        }
        let found = self
            .checker
            .check(host.world(), tick, host.last_inputs(), events);
        // A voided expectation took away what the rest of its script assumed: start it over.
        for bot in self.checker.expectations.take_voided_bots() {
            if let Some(r) = self.restarts.get(bot as usize) {
                r.fetch_add(1, Ordering::Relaxed);
            }
        }
        let membership = Self::membership(host);
        if membership != self.membership || !planted.is_empty() {
            // Joins and leaves happen between ticks, outside the recorded inputs: restart the
            // recording from this tick's world so a reproduction never spans one.
            self.membership = membership;
            self.recorder = Recorder::new(
                &self.map,
                host.world(),
                &self.checker,
                self.recorder_interval,
            );
        } else {
            self.recorder.record(
                tick,
                host.last_inputs(),
                &registrations,
                host.world(),
                &self.checker,
            );
        }
        for v in found {
            self.violation_count += 1;
            self.window_violations += 1;
            if self.repro_file.is_none() {
                let repro = self.recorder.repro(v.clone());
                let path = self.out_dir.join(format!("violation-{tick}.repro"));
                match repro.write(&path) {
                    Ok(()) => {
                        warn!(violation = %v, file = %path.display(), "invariant broken; reproduction written");
                        self.repro_file = Some(path);
                    }
                    Err(e) => warn!(error = %e, "could not write the reproduction"),
                }
            }
            if self.violations.len() < MAX_VIOLATIONS_KEPT {
                self.log_violations.push(v.clone());
                self.violations.push(v);
            }
        }
        let ms = (took.as_secs_f64() * 1e3) as f32;
        self.window_ticks.push(ms);
        self.window.push(ms);
        if now >= self.warmup {
            self.durations.push(ms);
        }
        self.cpu_mark = Some(thread_cpu_time());
    }

    fn poll(&mut self, host: &mut Host, now: Duration) -> bool {
        if now.saturating_sub(self.last_traffic) >= self.traffic_window {
            let secs = now.saturating_sub(self.last_traffic).as_secs_f64();
            let mut next = std::collections::BTreeMap::new();
            for c in host.clients() {
                let out = c.session.stream_bytes_out + c.session.datagram_bytes_out;
                // Only connections that existed for the whole window give a rate.
                if let Some(&before) = self.traffic_prev.get(&c.conn)
                    && now >= self.warmup
                {
                    self.traffic.push(out.saturating_sub(before) as f64 / secs);
                }
                next.insert(c.conn, out);
            }
            self.traffic_prev = next;
            self.last_traffic = now;
        }
        if now.saturating_sub(self.last_publish) >= Duration::from_secs(1) {
            self.publish(false, host);
            self.window.clear();
            self.last_publish = now;
        }
        false
    }

    fn before_shutdown(&mut self, host: &mut Host, _now: Duration) {
        if let Some((ms, stolen, note)) = self.cpu_pending.take() {
            self.classify(ms, stolen, note);
        }
        self.publish(true, host);
    }
}

/// Expectations judged on what a bot sees of itself, for a remote soak (no authoritative world
/// beside the bots): its position, 100 ms or so behind the server's. What a position shows —
/// `near`, `height`, `moved` — is judged; `on_ground`, `health` and `event` are void.
struct ClientSide {
    expectations: Expectations,
    tick: u64,
    tick_rate: u32,
    last: Option<glam::DVec3>,
    verdict: Arc<Mutex<ClientVerdict>>,
}

/// One bot's client-side expectations: the counts and the failures, for the report.
#[derive(Debug, Default)]
struct ClientVerdict {
    counts: ExpectCounts,
    failures: Vec<String>,
}

/// The entity a bot's own body stands for in its client-side watches.
const SELF: EntityId = EntityId {
    index: u32::MAX,
    generation: 0,
};

impl ClientSide {
    /// Starts the expectations that arrived and judges the running ones on `own`; returns
    /// whether one was voided (the script starts over, as beside an in-process server).
    fn observe(&mut self, bot: u32, own: Option<glam::Vec3>, arrived: Vec<Expectation>) -> bool {
        self.tick += 1;
        let dt = 1.0 / f64::from(self.tick_rate.max(1));
        let body = own.map(|p| {
            let centre = p.as_dvec3();
            BodyView::seen(
                centre,
                self.last.map_or(glam::DVec3::ZERO, |l| (centre - l) / dt),
            )
        });
        self.last = body.map(|b| b.centre);
        for e in arrived {
            if matches!(
                e.condition,
                Condition::OnGround | Condition::HealthAbove(_) | Condition::Event(_)
            ) {
                let why = format!(
                    "{}:{} `{}`: a remote soak sees only the bot's position",
                    e.source, e.line, e.text
                );
                self.expectations.skip(why);
                continue;
            }
            let r = Registration {
                bot,
                entity: body.map(|_| SELF),
                expectation: e,
            };
            self.expectations
                .register_seen(self.tick, self.tick_rate, r, body);
        }
        let seen: Vec<(EntityId, BodyView)> = body.map(|b| (SELF, b)).into_iter().collect();
        let failures = self.expectations.judge(self.tick, dt, &seen, &[]);
        let voided = !self.expectations.take_voided_bots().is_empty();
        let mut v = self.verdict.lock().unwrap_or_else(|p| p.into_inner());
        v.counts = self.expectations.counts;
        for f in failures {
            v.failures.push(format!(
                "bot {bot} failed `{}` ({}:{}): {} (as it saw itself, at {:.2})",
                f.expectation.text,
                f.expectation.source,
                f.expectation.line,
                f.reason,
                f.body.centre
            ));
        }
        voided
    }
}

/// A soak bot's connection name, `soak-<bot>-<script>`: the tick loop finds a bot's body by it.
fn bot_name(bot: u32, script: &str) -> String {
    format!("soak-{bot}-{script}")
}

/// The bot number in a connection name from [`bot_name`].
fn bot_of(name: &str) -> Option<u32> {
    name.strip_prefix("soak-")?.split('-').next()?.parse().ok()
}

/// Feeds a bot its script's commands with churn on top.
struct SoakDriver {
    bot: u32,
    runner: ScriptRunner,
    /// Where the expectations the script reaches go (the tick loop judges them).
    expectations: mpsc::Sender<(u32, Expectation)>,
    /// Bumped by the tick loop when the bot died unexpectedly; the script restarts.
    restarts: Arc<AtomicU64>,
    restarts_seen: u64,
    /// A remote soak judges the expectations here, on what the bot sees.
    client: Option<ClientSide>,
    rng: SimRng,
    /// Probability per input frame of a churn leave.
    churn_per_frame: f64,
}

impl BotDriver for SoakDriver {
    fn next(&mut self, own: Option<glam::Vec3>) -> Drive {
        let restarts = self.restarts.load(Ordering::Relaxed);
        if restarts != self.restarts_seen {
            self.restarts_seen = restarts;
            self.runner.restart();
        }
        let action = self.runner.tick(own.map(|p| Observed { x: p.x, z: p.z }));
        match self.client.as_mut() {
            Some(client) => {
                if client.observe(self.bot, own, action.expectations) {
                    self.runner.restart();
                }
            }
            None => {
                for e in action.expectations {
                    // The receiver lives as long as the server; after it stops nothing is
                    // judged.
                    let _ = self.expectations.send((self.bot, e));
                }
            }
        }
        let mut leave_for = action.leave_for.map(Duration::from_secs_f64);
        if leave_for.is_none()
            && self.churn_per_frame > 0.0
            && self.rng.f64() < self.churn_per_frame
        {
            leave_for = Some(Duration::from_secs_f64(1.0 + 2.0 * self.rng.f64()));
        }
        Drive {
            commands: action.commands,
            leave_for,
        }
    }
}

static PANICS: AtomicU64 = AtomicU64::new(0);

fn count_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            PANICS.fetch_add(1, Ordering::SeqCst);
            previous(info);
        }));
    });
}

fn scripts(args: &SoakArgs) -> Result<Vec<Script>> {
    match &args.script {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading script {}", path.display()))?;
            if text.len() > script::MAX_SCRIPT_BYTES {
                bail!(
                    "{}: longer than {} bytes",
                    path.display(),
                    script::MAX_SCRIPT_BYTES
                );
            }
            Ok(vec![script::parse(&text, &path.display().to_string())?])
        }
        None => Ok(script::shipped()),
    }
}

/// Per-bot bookkeeping of the runner.
struct BotSlot {
    bot: Bot,
    frames_total: u64,
    frames_last: u64,
    connections_last: u32,
}

fn progress_line(elapsed: f64, total: f64, live: &Live, bots: u32, width: usize) -> String {
    let done = (elapsed / total).clamp(0.0, 1.0);
    let filled = (done * width as f64).round() as usize;
    format!(
        "[{}{}] {:>5.0}/{:.0} s  tick {}  p99 {:.2} ms  clients {}/{}  out {:.1} KB/s per client  violations {}",
        "#".repeat(filled),
        "-".repeat(width - filled),
        elapsed,
        total,
        live.tick,
        live.tick_p99_window_ms,
        live.players,
        bots,
        live.out_bytes_per_s / 1024.0,
        live.violation_count,
    )
}

/// Runs a soak and returns its judged report (the caller prints and exits).
#[allow(
    clippy::disallowed_methods,
    reason = "the soak runner is a real-time shell"
)]
pub fn soak(args: &SoakArgs) -> Result<SoakReport> {
    args.validate()?;
    count_panics();
    let map = load_map(args.map.as_deref())?;
    let scripts = scripts(args)?;
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("creating {}", args.out_dir.display()))?;
    let world = WorldConfig {
        tick_rate: args.tick_rate,
        seed: args.seed,
        ..WorldConfig::default()
    };
    let max_players = args.max_players.unwrap_or(args.bots + 8).max(1);
    let host_config = HostConfig {
        max_clients: max_players,
        replication: ReplicationConfig {
            snapshot_rate: args.snapshot_rate,
            bytes_per_second: args.bandwidth_cap,
            ..ReplicationConfig::default()
        },
        bots: 0,
        bot_seed: args.seed,
        // Every bot connects from 127.0.0.1: the per-address limits must admit them all.
        limits: NetLimits {
            max_connections_per_ip: args.bots + 8,
            handshakes_per_s: (args.bots * 2).max(64),
            handshakes_per_ip_per_s: (args.bots * 2).max(64),
            client_messages_per_s: (args.tick_rate * 4 + 64).max(400),
            ..NetLimits::default()
        },
        ..HostConfig::default()
    };
    let warmup = args
        .warmup
        .unwrap_or_else(|| (args.duration / 4).min(Duration::from_secs(30)));
    let live = Arc::new(Mutex::new(Live::default()));
    let (expect_tx, expect_rx) = mpsc::channel();
    let restarts: Vec<Arc<AtomicU64>> = (0..args.bots).map(|_| Arc::default()).collect();
    let (server, server_addr, fingerprint) = match (args.target, args.cert_hash) {
        (Some(target), Some(hash)) => (None, target, hash),
        _ => {
            let host = Host::new(&map, world, host_config.clone())?;
            let checker = InvariantChecker::new(InvariantConfig::default(), &map);
            let recorder_interval = u64::from(args.tick_rate);
            let hook = SoakHook {
                expectations: expect_rx,
                restarts: restarts.clone(),
                recorder: Recorder::new(&map, host.world(), &checker, recorder_interval),
                membership: 0,
                map: map.clone(),
                checker,
                recorder_interval,
                warmup,
                durations: Vec::new(),
                cpu_durations: Vec::new(),
                cpu_mark: None,
                cpu_stolen: Vec::new(),
                steal_mark: None,
                cpu_pending: None,
                split: (Duration::ZERO, Duration::ZERO),
                notes: SlowTicks::default(),
                slowest: Vec::new(),
                series: BTreeMap::new(),
                window_index: 0,
                window_ticks: Vec::new(),
                window_violations: 0,
                log_windows: Vec::new(),
                log_violations: Vec::new(),
                window: Vec::new(),
                last_publish: Duration::ZERO,
                last_traffic: Duration::ZERO,
                traffic_window: (args.duration / 8)
                    .clamp(Duration::from_secs(1), Duration::from_secs(5)),
                traffic_prev: Default::default(),
                traffic: Vec::new(),
                violations: Vec::new(),
                violation_count: 0,
                repro_file: None,
                out_dir: args.out_dir.clone(),
                plant_fault: args.plant_fault,
                ticks: 0,
                live: live.clone(),
            };
            let options = ServerOptions {
                bind: "127.0.0.1:0".parse().expect("literal"),
                cert: CertSource::SelfSigned {
                    state_dir: args.out_dir.join("state"),
                },
                rendezvous: None,
                host: host_config,
                run: LoopConfig::default(),
                io_threads: 1,
            };
            let server = RunningServer::start_with_hook(host, options, Box::new(hook))
                .context("starting the soak server")?;
            let fingerprint = server.fingerprint();
            let server_addr = server.addr();
            (Some(server), server_addr, fingerprint)
        }
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("soak-bots")
        .enable_all()
        .build()
        .context("starting the bots' runtime")?;
    let imp = Impairment {
        latency: Duration::from_secs_f64(args.latency / 1e3),
        jitter: Duration::from_secs_f64(args.jitter / 1e3),
        loss: args.loss,
        seed: args.seed,
    };
    let relay = if imp.is_none() {
        None
    } else {
        Some(
            runtime
                .block_on(impair::start(server_addr, imp))
                .context("starting the impairment relay")?,
        )
    };
    let target = relay.as_ref().map_or(server_addr, |r| r.addr);
    info!(%target, bots = args.bots, "soak: server up, starting bots");

    let churn_per_frame = args.churn / 60.0 / f64::from(args.tick_rate);
    let client_verdicts: Vec<Arc<Mutex<ClientVerdict>>> =
        (0..args.bots).map(|_| Arc::default()).collect();
    let assigned = script::assign(&scripts, args.bots);
    let mut slots = Vec::new();
    let start = Instant::now();
    let steal_at_start = host_steal_ms();
    {
        let _guard = runtime.enter();
        for i in 0..args.bots {
            let script = &scripts[assigned[i as usize]];
            let seed = args.seed.wrapping_add(u64::from(i));
            let driver = SoakDriver {
                bot: i,
                expectations: expect_tx.clone(),
                restarts: restarts[i as usize].clone(),
                restarts_seen: 0,
                client: args.target.map(|_| ClientSide {
                    expectations: Expectations::default(),
                    tick: 0,
                    tick_rate: args.tick_rate,
                    last: None,
                    verdict: client_verdicts[i as usize].clone(),
                }),
                runner: ScriptRunner::new(script, seed, args.tick_rate),
                rng: SimRng::new(seed ^ 0x005e_edc4_u64),
                churn_per_frame,
            };
            let mut connect = ConnectConfig::new(target);
            connect.fingerprint = Some(fingerprint);
            connect.session.name = bot_name(i, &script.name);
            connect.backoff.initial = Duration::from_millis(100);
            connect.backoff.max = Duration::from_secs(1);
            let mut config = BotConfig::new(connect, BotScript::Driven(SharedDriver::new(driver)));
            // The report needs only the bot's counters (inputs sent, connections, drops), not
            // its logs of spawns, events and match updates: keeping even a few dozen of each
            // per bot fills up over the run and reads as resident-memory growth.
            config.record_frames = false;
            config.max_records = 0;
            slots.push(BotSlot {
                bot: Bot::start(config)?,
                frames_total: 0,
                frames_last: 0,
                connections_last: 0,
            });
        }
    }

    let total = args.duration.as_secs_f64();
    let log_path = args
        .log
        .clone()
        .unwrap_or_else(|| args.out_dir.join("soak-log.jsonl"));
    let mut log = LogWriter::create(&log_path)
        .with_context(|| format!("creating the soak log {}", log_path.display()))?;
    log.write(&LogLine::Start {
        report: Box::new(SoakReport {
            bots: args.bots,
            scripts: run_names(&scripts, &assigned, args.script.is_some()),
            seed: args.seed,
            duration_s: total,
            warmup_s: warmup.as_secs_f64(),
            tick_rate: args.tick_rate,
            tick_budget_ms: 1e3 / f64::from(args.tick_rate),
            bandwidth_cap: args.bandwidth_cap,
            latency_ms: args.latency,
            jitter_ms: args.jitter,
            loss: args.loss,
            max_players,
            thresholds: args.thresholds(),
            ..SoakReport::default()
        }),
    });
    let tty = std::io::stderr().is_terminal();
    let mut memory = Vec::new();
    let mut heap = Vec::new();
    let mut rtts = Vec::new();
    // At each series window's end: (window, the state then, the bots' connections and drops
    // so far, their RTTs now).
    let mut samples: Vec<(u64, SeriesPoint, u64, u64)> = Vec::new();
    let mut traffic_seen = (0.0f64, 0u64);
    let mut last_line = Instant::now();
    let mut next_sample = Duration::ZERO;
    let mut remote = args.target_metrics.map(|addr| {
        let mut r = RemoteTarget::new(addr, warmup);
        r.scrape(u64::MAX);
        r
    });
    while start.elapsed() < args.duration {
        std::thread::sleep(Duration::from_millis(200));
        let elapsed = start.elapsed();
        if elapsed < next_sample {
            continue;
        }
        next_sample += Duration::from_secs(1);
        let window = series_window(elapsed);
        let closing = samples.last().is_none_or(|(w, ..)| *w < window);
        if let Some(remote) = remote.as_mut() {
            // The target's memory and tick times, from its metrics once per window.
            if closing && let Some(w) = remote.scrape(window) {
                if let Some(h) = remote.last.as_ref().and_then(|s| s.heap_bytes) {
                    heap.push((elapsed.as_secs_f64(), h));
                }
                log.write(&LogLine::Ticks { window, ticks: w });
            }
        } else {
            if let Some(rss) = resident_bytes() {
                memory.push((elapsed.as_secs_f64(), rss));
            }
            if let Some(live) = engine_server::heap::live_bytes() {
                heap.push((elapsed.as_secs_f64(), live));
            }
        }
        let mut rtt_now = Vec::new();
        let (mut conns_total, mut drops_total) = (0u64, 0u64);
        for s in &mut slots {
            let c = s.bot.client();
            let (frames, rtt) = c.with_session(|x| (x.stats().frames_applied, x.clock().rtt()));
            if closing {
                conns_total += u64::from(c.connections());
                drops_total += c.drops().len() as u64;
                if let Some(r) = rtt {
                    rtt_now.push(r.as_secs_f64() * 1e3);
                }
            }
            let conns = c.connections();
            if conns != s.connections_last {
                s.frames_total += s.frames_last;
                s.frames_last = 0;
                s.connections_last = conns;
            }
            s.frames_last = frames;
            if let Some(rtt) = rtt
                && elapsed >= warmup
            {
                rtts.push(rtt.as_secs_f64() * 1e3);
            }
        }
        if closing {
            let live_now = live.lock().unwrap_or_else(|p| p.into_inner());
            let (sum, count) = (live_now.traffic_sum, live_now.traffic_count);
            let out_bytes_per_s = if count > traffic_seen.1 {
                (sum - traffic_seen.0) / (count - traffic_seen.1) as f64
            } else {
                live_now.out_bytes_per_s
            };
            traffic_seen = (sum, count);
            let point = SeriesPoint {
                t: elapsed.as_secs_f64(),
                heap_bytes: heap.last().map_or(0, |h| h.1),
                rss_bytes: memory.last().map_or(0, |m| m.1),
                out_bytes_per_s,
                rtt_ms_p50: percentile(&rtt_now, 50.0),
                rtt_ms_max: rtt_now.iter().copied().fold(0.0, f64::max),
                players: remote
                    .as_ref()
                    .and_then(|r| r.last.as_ref()?.players)
                    .unwrap_or(live_now.players as u64),
                ..SeriesPoint::default()
            };
            drop(live_now);
            log.write(&LogLine::Sample {
                window,
                point: point.clone(),
                connects: conns_total,
                drops: drops_total,
            });
            samples.push((window, point, conns_total, drops_total));
        }
        drain_to_log(&live, &mut log);
        if server.as_ref().is_some_and(RunningServer::is_finished) {
            warn!("the server stopped during the soak");
            break;
        }
        let live_now = live.lock().unwrap_or_else(|p| p.into_inner());
        let line = progress_line(
            elapsed.as_secs_f64(),
            total,
            &live_now,
            max_players.min(args.bots),
            24,
        );
        drop(live_now);
        if tty {
            eprint!("\r{line}");
        } else if last_line.elapsed() >= Duration::from_secs(5) {
            eprintln!("{line}");
            last_line = Instant::now();
        }
    }
    if tty {
        eprintln!();
    }
    let measured = start.elapsed();

    // Bots leave first (their goodbyes are normal quits), then the server stops.
    let mut connects = 0u64;
    let mut disconnects = 0u64;
    let mut unexpected = 0u64;
    let mut refusals_seen = 0u64;
    let mut inputs_sent = 0u64;
    let mut snapshots = 0u64;
    let records = runtime.block_on(async {
        let mut handles = Vec::new();
        for s in slots {
            let c = s.bot.client();
            connects += u64::from(c.connections());
            for d in c.drops() {
                disconnects += 1;
                match d {
                    DisconnectReason::ClientQuit => {}
                    // Refused while the server was full: an overload soak's expected answer.
                    DisconnectReason::ServerFull { .. } => refusals_seen += 1,
                    _ => unexpected += 1,
                }
            }
            snapshots += s.frames_total + s.frames_last;
            handles.push(tokio::spawn(s.bot.stop()));
        }
        let mut records = Vec::new();
        for h in handles {
            if let Ok(r) = h.await {
                records.push(r);
            }
        }
        records
    });
    for r in &records {
        inputs_sent += r.inputs_sent;
    }
    let relay_stats = relay.as_ref().map(|r| {
        (
            r.stats.dropped.load(Ordering::Relaxed),
            r.stats.forwarded.load(Ordering::Relaxed),
        )
    });
    drop(relay);
    if let Some(server) = server {
        server.shutdown();
    }
    runtime.shutdown_timeout(Duration::from_millis(500));

    let live_handle = live;
    let live = live_handle.lock().unwrap_or_else(|p| p.into_inner());
    let ticks: Vec<f64> = live.ticks_judged.iter().map(|&v| f64::from(v)).collect();
    let cpu: Vec<f64> = live.cpu_judged.iter().map(|&v| f64::from(v)).collect();
    let budget_ms = 1e3 / f64::from(args.tick_rate);
    let mut report = SoakReport {
        bots: args.bots,
        scripts: run_names(&scripts, &assigned, args.script.is_some()),
        seed: args.seed,
        duration_s: measured.as_secs_f64(),
        warmup_s: warmup.as_secs_f64(),
        tick_rate: args.tick_rate,
        ticks: live.ticks,
        tick_budget_ms: budget_ms,
        tick_p50_ms: percentile(&ticks, 50.0),
        tick_p99_ms: percentile(&ticks, 99.0),
        tick_max_ms: ticks.iter().copied().fold(0.0, f64::max),
        tick_cpu_p99_ms: percentile(&cpu, 99.0),
        tick_cpu_max_ms: cpu.iter().copied().fold(0.0, f64::max),
        host_steal_ms: steal_at_start.zip(host_steal_ms()).map(|(a, b)| b - a),
        ticks_with_steal: live.cpu_stolen.len() as u64,
        slowest_ticks: live.slowest.clone(),
        tick_cpu_max_with_steal_ms: live
            .cpu_stolen
            .iter()
            .map(|&v| f64::from(v))
            .fold(0.0, f64::max),
        memory_samples: memory,
        heap_samples: heap,
        bandwidth_cap: args.bandwidth_cap,
        client_out_bytes_per_s_p50: percentile(&live.traffic, 50.0),
        client_out_bytes_per_s_p99: percentile(&live.traffic, 99.0),
        rtt_ms_p50: percentile(&rtts, 50.0),
        rtt_ms_p99: percentile(&rtts, 99.0),
        latency_ms: args.latency,
        jitter_ms: args.jitter,
        loss: args.loss,
        relay_dropped: relay_stats.map_or(0, |s| s.0),
        relay_forwarded: relay_stats.map_or(0, |s| s.1),
        connects,
        disconnects,
        unexpected_disconnects: unexpected,
        max_players,
        players_max: live.players_max as u64,
        refused_full: live.refused_full,
        refusals_seen_by_bots: refusals_seen,
        inputs_sent,
        inputs_dropped_by_server: live.inputs_dropped,
        snapshots_received: snapshots,
        invariant_checks: live.checks,
        falls_out_of_world: live.falls,
        falls_outside_bounds: live.falls_outside_bounds,
        expectations: live.expectations,
        expectation_voids: live.expectation_voids.clone(),
        violations: live.violations.clone(),
        repro_file: live.repro_file.as_ref().map(|p| p.display().to_string()),
        panics: PANICS.load(Ordering::SeqCst),
        ..SoakReport::default()
    };
    match remote.as_mut() {
        Some(remote) => {
            remote.scrape(u64::MAX);
            report.series = assemble_series(&samples, &remote.windows);
            remote.fill(&mut report, args.target);
            for v in &client_verdicts {
                let v = v.lock().unwrap_or_else(|p| p.into_inner());
                let c = &mut report.expectations;
                c.started += v.counts.started;
                c.passed += v.counts.passed;
                c.failed += v.counts.failed;
                c.voided += v.counts.voided;
                report
                    .client_expectation_failures
                    .extend(v.failures.iter().cloned());
            }
        }
        None => report.series = assemble_series(&samples, &live.tick_series),
    }
    report.fit_memory();
    report.evaluate(args.thresholds());
    drop(live);
    drain_to_log(&live_handle, &mut log);
    log.write(&LogLine::End {
        report: Box::new(report.clone()),
    });
    if let Some(path) = &args.report {
        std::fs::write(path, report.to_json())
            .with_context(|| format!("writing the report {}", path.display()))?;
    }
    if let Some(path) = &args.report_html {
        std::fs::write(path, crate::html::render(&report))
            .with_context(|| format!("writing the HTML report {}", path.display()))?;
    }
    Ok(report)
}

/// The names of the scripts the bots run, in the order bots took them.
fn run_names(scripts: &[Script], assigned: &[usize], given: bool) -> Vec<String> {
    if given {
        return scripts.iter().map(|s| s.name.clone()).collect();
    }
    let mut names: Vec<String> = Vec::new();
    for &i in assigned {
        if !names.contains(&scripts[i].name) {
            names.push(scripts[i].name.clone());
        }
    }
    names
}

/// Writes the series windows and violations the tick loop handed over since the last call.
fn drain_to_log(live: &Mutex<Live>, log: &mut LogWriter) {
    let (windows, violations) = {
        let mut l = live.lock().unwrap_or_else(|p| p.into_inner());
        (
            std::mem::take(&mut l.closed_windows),
            std::mem::take(&mut l.new_violations),
        )
    };
    for (window, ticks) in windows {
        log.write(&LogLine::Ticks { window, ticks });
    }
    for violation in violations {
        log.write(&LogLine::Violation { violation });
    }
}

/// The target's metrics over the run (`--target`): the first scrape, the last, and the tick
/// windows between scrapes.
struct RemoteTarget {
    addr: SocketAddr,
    warmup: Duration,
    started: Instant,
    first: Option<Scrape>,
    last: Option<Scrape>,
    /// The first scrape after warm-up (the judged ticks are those after it).
    judged_from: Option<Scrape>,
    windows: BTreeMap<u64, TickWindow>,
    failures: u64,
}

impl RemoteTarget {
    fn new(addr: SocketAddr, warmup: Duration) -> Self {
        Self {
            addr,
            warmup,
            started: Instant::now(),
            first: None,
            last: None,
            judged_from: None,
            windows: BTreeMap::new(),
            failures: 0,
        }
    }

    /// Scrapes the target; the ticks since the previous scrape become `window`'s (`u64::MAX`:
    /// none). Returns that window.
    #[allow(
        clippy::disallowed_methods,
        reason = "the soak runner is a real-time shell"
    )]
    fn scrape(&mut self, window: u64) -> Option<TickWindow> {
        let now = match crate::remote::fetch(self.addr, Duration::from_secs(2)) {
            Ok(s) => s,
            Err(e) => {
                self.failures += 1;
                warn!("{e}");
                return None;
            }
        };
        let ms = |s: Option<f64>| s.unwrap_or(0.0) * 1e3;
        let w = self.last.as_ref().map(|before| TickWindow {
            ticks: now.ticks.saturating_sub(before.ticks) as u32,
            p50: ms(now.tick_quantile_since(Some(before), 0.5)),
            p99: ms(now.tick_quantile_since(Some(before), 0.99)),
            max: ms(now.tick_quantile_since(Some(before), 1.0)),
            violations: now
                .soak
                .as_ref()
                .map_or(0, |v| v.violations)
                .saturating_sub(before.soak.as_ref().map_or(0, |v| v.violations)),
        });
        if self.judged_from.is_none() && self.started.elapsed() >= self.warmup {
            self.judged_from = Some(now.clone());
        }
        if self.first.is_none() {
            self.first = Some(now.clone());
        }
        self.last = Some(now);
        let w = w?;
        if window != u64::MAX {
            self.windows.insert(window, w);
        }
        Some(w)
    }

    /// The server's side of the report (`target` is its game address): its ticks over the
    /// run, their percentiles after warm-up, and its soak verdict.
    fn fill(&self, report: &mut SoakReport, target: Option<SocketAddr>) {
        report.target = target.map(|a| a.to_string());
        let (Some(first), Some(last)) = (&self.first, &self.last) else {
            report.target_unreachable = Some(format!(
                "no scrape of its metrics at {} answered",
                self.addr
            ));
            return;
        };
        let from = self.judged_from.as_ref().unwrap_or(first);
        report.ticks = last.ticks.saturating_sub(first.ticks);
        report.tick_budget_ms = if last.tick_budget_s > 0.0 {
            last.tick_budget_s * 1e3
        } else {
            report.tick_budget_ms
        };
        let ms = |q| last.tick_quantile_since(Some(from), q).unwrap_or(0.0) * 1e3;
        report.tick_p50_ms = ms(0.5);
        report.tick_p99_ms = ms(0.99);
        report.tick_max_ms = ms(1.0);
        report.server_verdict = last.soak.clone();
        if let Some(v) = &last.soak {
            report.invariant_checks = v.checks;
        }
        if self.failures > 0 {
            report.target_unreachable = Some(format!(
                "{} of the target's metrics scrapes failed",
                self.failures
            ));
        }
    }
}

/// `soak resume-report` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct ResumeArgs {
    /// A soak's rolling log (`<out-dir>/soak-log.jsonl`, or `--log`).
    pub log: PathBuf,
    /// Write the rebuilt JSON report here.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Write the rebuilt report as one self-contained HTML page here.
    #[arg(long, value_name = "FILE")]
    pub report_html: Option<PathBuf>,
}

/// Rebuilds a soak's report from its rolling log (a run that was killed or crashed, or one
/// whose report was lost) and writes it where asked.
pub fn resume_report(args: &ResumeArgs) -> Result<crate::log::Rebuilt> {
    let text = std::fs::read_to_string(&args.log)
        .with_context(|| format!("reading the soak log {}", args.log.display()))?;
    let rebuilt =
        crate::log::rebuild(&text, &args.log.display().to_string()).map_err(anyhow::Error::msg)?;
    if !rebuilt.skipped_lines.is_empty() {
        warn!(lines = ?rebuilt.skipped_lines, "soak log lines that do not parse were skipped");
    }
    if let Some(path) = &args.report {
        std::fs::write(path, rebuilt.report.to_json())
            .with_context(|| format!("writing the report {}", path.display()))?;
    }
    if let Some(path) = &args.report_html {
        std::fs::write(path, crate::html::render(&rebuilt.report))
            .with_context(|| format!("writing the HTML report {}", path.display()))?;
    }
    Ok(rebuilt)
}

/// `soak replay` flags.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// A reproduction file written by `soak run` (violation-<tick>.repro).
    pub file: PathBuf,
    /// The map to replay on (a file, or `generated:void`). Without it, the map the
    /// reproduction names: the default arena or the void map when its digest or name says so,
    /// else the file at the path it was recorded from.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Also record the replayed ticks as a demo to this new file, the violating body marked
    /// (`client --demo FILE` shows it; `--headless --demo FILE --at TICK` renders a moment).
    #[arg(long, value_name = "OUT")]
    pub demo: Option<PathBuf>,
}

/// Replays a reproduction: returns the text to print and whether the recorded violation
/// reproduced.
pub fn replay_file(args: &ReplayArgs) -> Result<(String, bool)> {
    use std::fmt::Write;
    let repro = Repro::read(&args.file)?;
    let map = match args.map.as_deref() {
        Some(path) => load_map(Some(path))?,
        None => map_of(&repro)?,
    };
    let mut s = String::new();
    let outcome = match &args.demo {
        None => replay(&map, &repro)?,
        Some(out) => {
            let file =
                engine_server::net::demo_file::DemoFile::create(out).map_err(anyhow::Error::msg)?;
            let label = out.display().to_string();
            let (outcome, stats) =
                crate::repro::replay_to_demo(&map, &repro, Box::new(file), &label)?;
            if engine_server::net::demo_file::wait_for_writers(Duration::from_secs(30)) > 0 {
                anyhow::bail!("demo {label}: the disk did not take it within 30 s");
            }
            let _ = writeln!(
                s,
                "demo {label}: {} records, {} keyframes, {} bytes; marked body {} (client --demo {label})",
                stats.records,
                stats.keyframes,
                stats.bytes,
                repro.violation.entity()
            );
            outcome
        }
    };
    let _ = writeln!(
        s,
        "replayed {} ticks from tick {} on {} (recorded: {})",
        outcome.ticks, repro.start_tick, repro.map_source, repro.violation
    );
    for v in &outcome.violations {
        let _ = writeln!(s, "  {v}");
    }
    let _ = writeln!(
        s,
        "{}",
        if outcome.reproduced {
            "reproduced: the recorded violation happened again on the same tick"
        } else {
            "NOT reproduced"
        }
    );
    Ok((s, outcome.reproduced))
}

/// The map a reproduction was recorded on, found from what it names: the default arena when
/// the digest is the arena's, the generated void map by its name, else the file at the path it
/// was loaded from (its digest is checked by the replay). An error says what to pass when none
/// of them is there.
pub fn map_of(repro: &Repro) -> Result<MapData> {
    let arena = engine_content::default_map_ref();
    if repro.map_digest == arena.digest_hex() {
        return Ok(arena.clone());
    }
    if repro.map_source == VOID_MAP_NAME {
        return Ok(void_map());
    }
    let path = Path::new(&repro.map_source);
    if path.is_file() {
        return load_map(Some(path));
    }
    anyhow::bail!(
        "the reproduction was recorded on {} (digest {}), which is not the default arena and is \
         not at that path from here: pass --map with that file",
        repro.map_source,
        repro.map_digest
    )
}

/// The map `--map` names: a file, [`VOID_MAP_NAME`] for the generated void map, or the default
/// arena when omitted.
pub fn load_map(path: Option<&Path>) -> Result<MapData> {
    if path.is_some_and(|p| p == Path::new(VOID_MAP_NAME)) {
        return Ok(void_map());
    }
    engine_server::ops::serve::load_map(path)
}

/// The reproduction files in a directory, oldest tick first.
pub fn repro_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "repro"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// CPU time the calling thread has used.
fn thread_cpu_time() -> Duration {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    Duration::new(
        u64::try_from(t.tv_sec).unwrap_or(0),
        u32::try_from(t.tv_nsec).unwrap_or(0),
    )
}

#[cfg(test)]
mod replay_map_tests {
    use super::*;
    use crate::invariants::{InvariantChecker, InvariantConfig, Violation};
    use crate::repro::Recorder;
    use engine_sim::world::{World, WorldConfig};

    fn repro_on(map: &MapData) -> Repro {
        let world = World::new(map, WorldConfig::default()).expect("world");
        let checker = InvariantChecker::new(InvariantConfig::default(), map);
        Recorder::new(map, &world, &checker, 60).repro(Violation::NonFinite {
            tick: 0,
            entity: engine_protocol::EntityId {
                index: 0,
                generation: 0,
            },
        })
    }

    /// `soak replay` without `--map` finds the map the reproduction names: the arena by its
    /// digest, the void map by its name, a map file at its recorded path; else it says what to
    /// pass.
    #[test]
    fn the_replay_uses_the_map_the_reproduction_names() {
        let arena = engine_content::default_map_ref();
        assert_eq!(
            map_of(&repro_on(arena)).unwrap().digest_hex(),
            arena.digest_hex()
        );
        let void = void_map();
        assert_eq!(map_of(&repro_on(&void)).unwrap().source, VOID_MAP_NAME);
        // A map file: recorded with its path, found there.
        let dir = std::env::temp_dir().join(format!("replay-map-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("copy.glb");
        std::fs::write(&path, engine_content::DEFAULT_MAP_GLB).unwrap();
        let mut file_map = engine_content::load_map_file(&path).unwrap();
        file_map.digest[0] ^= 1; // as if another map: not found as the arena by its digest
        let repro = repro_on(&file_map);
        assert_eq!(map_of(&repro).unwrap().source, path.display().to_string());
        std::fs::remove_file(&path).unwrap();
        let e = map_of(&repro).unwrap_err().to_string();
        assert!(
            e.contains("pass --map") && e.contains(&repro.map_digest),
            "{e}"
        );
    }
}

#[cfg(test)]
mod bot_name_tests {
    use super::*;

    #[test]
    fn a_bot_is_found_by_its_connection_name_and_no_other() {
        assert_eq!(bot_of(&bot_name(7, "elevator rider")), Some(7));
        assert_eq!(bot_of(&bot_name(17, "a-b")), Some(17));
        assert_eq!(bot_of("soak-x-a"), None);
        assert_eq!(bot_of("player"), None);
        assert_ne!(bot_of(&bot_name(11, "s")), Some(1));
    }
}
