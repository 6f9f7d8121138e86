//! Operational metrics: counters, gauges and the tick-time histogram the server loop and the
//! net shell update (the shell's limit rejections, UDP and handshake counters are read from its
//! shared `EndpointStats`), rendered in the Prometheus text format, and the health and readiness
//! verdicts behind `/healthz` and `/readyz` (see [`super::http`]). Time is passed in as the
//! duration since the server started; nothing here reads a clock.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use super::agones::link::AgonesLink;
use super::soak_check::SoakVerdict;
use crate::net::endpoint::EndpointStats;

/// Upper bounds of the tick-time histogram buckets, seconds.
pub const TICK_BUCKETS: [f64; 11] = [
    0.000_25, 0.000_5, 0.001, 0.002, 0.004, 0.008, 0.016, 0.033, 0.066, 0.133, 0.5,
];
/// Ticks the health verdict looks back over.
const HEALTH_WINDOW: usize = 64;
/// Unhealthy when more than this share of the window went over budget.
const HEALTH_OVER_BUDGET_SHARE: f64 = 0.10;
/// Unhealthy when no tick finished for this long.
pub const STALL_LIMIT: Duration = Duration::from_secs(2);

/// Traffic of one client.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ClientTraffic {
    pub bytes_in: u64,
    pub bytes_out: u64,
}

#[derive(Debug)]
struct TickWindow {
    over: [bool; HEALTH_WINDOW],
    next: usize,
    filled: usize,
}

/// Everything the server exports. Shared (`Arc`) between the tick loop, the net shell and the
/// HTTP endpoint.
#[derive(Debug)]
pub struct Metrics {
    tick_budget: Duration,
    buckets: [AtomicU64; TICK_BUCKETS.len()],
    tick_count: AtomicU64,
    tick_sum_ns: AtomicU64,
    tick_max_ns: AtomicU64,
    ticks_over_budget: AtomicU64,
    last_tick_end_ns: AtomicU64,
    window: Mutex<TickWindow>,
    pub players: AtomicU64,
    pub entities: AtomicU64,
    pub inputs_dropped: AtomicU64,
    pub connections_refused: AtomicU64,
    pub checkpoints_written: AtomicU64,
    pub checkpoint_failures: AtomicU64,
    /// Lag compensation: hitscan shots resolved at a past tick, the ticks they rewound in all,
    /// and those that wanted more than `max_unlag_ms`.
    pub lagcomp_shots: AtomicU64,
    pub lagcomp_rewind_ticks: AtomicU64,
    pub lagcomp_capped: AtomicU64,
    /// Characters that fell out of the world (below the map's kill height) and died of it.
    pub fell_out_of_world: AtomicU64,
    /// Spectators watching, and those refused because the spectator slots were full.
    pub spectators: AtomicU64,
    pub spectators_refused: AtomicU64,
    /// Demo recordings started and those a failing sink stopped; 1 while one records, and the
    /// bytes written by the current (or last) one.
    pub recordings: AtomicU64,
    pub recordings_failed: AtomicU64,
    pub recording_active: AtomicU64,
    pub recording_bytes: AtomicU64,
    ready: AtomicBool,
    shutting_down: AtomicBool,
    clients: Mutex<BTreeMap<u32, ClientTraffic>>,
    disconnects: Mutex<BTreeMap<String, u64>>,
    endpoint: OnceLock<Arc<EndpointStats>>,
    agones: OnceLock<Arc<AgonesLink>>,
    /// The soak invariants' verdict, when the server runs them (`--soak-invariants`).
    soak: Mutex<Option<SoakVerdict>>,
}

impl Metrics {
    pub fn new(tick_budget: Duration) -> Self {
        Self {
            tick_budget,
            buckets: Default::default(),
            tick_count: AtomicU64::new(0),
            tick_sum_ns: AtomicU64::new(0),
            tick_max_ns: AtomicU64::new(0),
            ticks_over_budget: AtomicU64::new(0),
            last_tick_end_ns: AtomicU64::new(0),
            window: Mutex::new(TickWindow {
                over: [false; HEALTH_WINDOW],
                next: 0,
                filled: 0,
            }),
            players: AtomicU64::new(0),
            entities: AtomicU64::new(0),
            inputs_dropped: AtomicU64::new(0),
            connections_refused: AtomicU64::new(0),
            checkpoints_written: AtomicU64::new(0),
            checkpoint_failures: AtomicU64::new(0),
            lagcomp_shots: AtomicU64::new(0),
            lagcomp_rewind_ticks: AtomicU64::new(0),
            lagcomp_capped: AtomicU64::new(0),
            fell_out_of_world: AtomicU64::new(0),
            spectators: AtomicU64::new(0),
            spectators_refused: AtomicU64::new(0),
            recordings: AtomicU64::new(0),
            recordings_failed: AtomicU64::new(0),
            recording_active: AtomicU64::new(0),
            recording_bytes: AtomicU64::new(0),
            ready: AtomicBool::new(false),
            shutting_down: AtomicBool::new(false),
            clients: Mutex::new(BTreeMap::new()),
            disconnects: Mutex::new(BTreeMap::new()),
            endpoint: OnceLock::new(),
            agones: OnceLock::new(),
            soak: Mutex::new(None),
        }
    }

    pub fn tick_budget(&self) -> Duration {
        self.tick_budget
    }

    /// One tick took `took` and finished at `now` (since start).
    pub fn record_tick(&self, took: Duration, now: Duration) {
        let secs = took.as_secs_f64();
        for (bucket, &bound) in self.buckets.iter().zip(TICK_BUCKETS.iter()) {
            if secs <= bound {
                bucket.fetch_add(1, Ordering::Relaxed);
            }
        }
        let ns = took.as_nanos().min(u128::from(u64::MAX)) as u64;
        self.tick_count.fetch_add(1, Ordering::Relaxed);
        self.tick_sum_ns.fetch_add(ns, Ordering::Relaxed);
        self.tick_max_ns.fetch_max(ns, Ordering::Relaxed);
        let over = took > self.tick_budget;
        if over {
            self.ticks_over_budget.fetch_add(1, Ordering::Relaxed);
        }
        self.last_tick_end_ns
            .store(now.as_nanos() as u64, Ordering::Relaxed);
        let mut w = self.window.lock().unwrap_or_else(|p| p.into_inner());
        let slot = w.next;
        w.over[slot] = over;
        w.next = (slot + 1) % HEALTH_WINDOW;
        w.filled = (w.filled + 1).min(HEALTH_WINDOW);
    }

    /// The network shell's counters, rendered from then on (set once, when the server is up).
    pub fn set_endpoint(&self, stats: Arc<EndpointStats>) {
        let _ = self.endpoint.set(stats);
    }

    /// The Agones link's state and counters, rendered from then on (set once, under Agones).
    pub fn set_agones(&self, link: Arc<AgonesLink>) {
        let _ = self.agones.set(link);
    }

    pub fn set_soak(&self, verdict: SoakVerdict) {
        *self.soak.lock().unwrap_or_else(|p| p.into_inner()) = Some(verdict);
    }

    pub fn set_ready(&self, ready: bool) {
        self.ready.store(ready, Ordering::Relaxed);
    }

    pub fn set_shutting_down(&self, v: bool) {
        self.shutting_down.store(v, Ordering::Relaxed);
    }

    pub fn client_traffic(&self, client: u32, bytes_in: u64, bytes_out: u64) {
        let mut c = self.clients.lock().unwrap_or_else(|p| p.into_inner());
        let t = c.entry(client).or_default();
        t.bytes_in += bytes_in;
        t.bytes_out += bytes_out;
    }

    /// A client left: its traffic series is dropped (bounded label set) and the reason counted.
    pub fn client_left(&self, client: u32, reason: &str) {
        self.clients
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .remove(&client);
        let reason = label_value(reason);
        *self
            .disconnects
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .entry(reason)
            .or_default() += 1;
    }

    /// `Ok` when the tick loop is alive (a tick finished within [`STALL_LIMIT`]) and within
    /// budget (at most 10 % of the last 64 ticks over it); otherwise the reason.
    pub fn health(&self, now: Duration) -> Result<(), String> {
        let count = self.tick_count.load(Ordering::Relaxed);
        if count == 0 {
            return Err("no tick has run yet".into());
        }
        let last = Duration::from_nanos(self.last_tick_end_ns.load(Ordering::Relaxed));
        let since = now.saturating_sub(last);
        if since > STALL_LIMIT {
            return Err(format!(
                "tick loop stalled: last tick {:.1} s ago",
                since.as_secs_f64()
            ));
        }
        let w = self.window.lock().unwrap_or_else(|p| p.into_inner());
        let over = w.over[..w.filled].iter().filter(|&&o| o).count();
        if w.filled > 0 && over as f64 > HEALTH_OVER_BUDGET_SHARE * w.filled as f64 {
            return Err(format!(
                "{over} of the last {} ticks over the {:.1} ms budget",
                w.filled,
                self.tick_budget.as_secs_f64() * 1e3
            ));
        }
        Ok(())
    }

    /// `Ok` once the server has bound its port and loaded its map, until it starts shutting
    /// down.
    pub fn readiness(&self) -> Result<(), String> {
        if self.shutting_down.load(Ordering::Relaxed) {
            return Err("shutting down".into());
        }
        if !self.ready.load(Ordering::Relaxed) {
            return Err("starting".into());
        }
        Ok(())
    }

    /// Tick statistics: (count, mean, max) of tick durations.
    pub fn tick_summary(&self) -> (u64, Duration, Duration) {
        let n = self.tick_count.load(Ordering::Relaxed);
        let sum = self.tick_sum_ns.load(Ordering::Relaxed);
        let max = self.tick_max_ns.load(Ordering::Relaxed);
        let mean = sum.checked_div(n).unwrap_or(0);
        (n, Duration::from_nanos(mean), Duration::from_nanos(max))
    }

    /// The Prometheus text exposition (format 0.0.4).
    pub fn render(&self) -> String {
        let mut out = String::new();
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let _ = writeln!(
            out,
            "# HELP engine_tick_seconds Duration of one simulation tick."
        );
        let _ = writeln!(out, "# TYPE engine_tick_seconds histogram");
        for (bucket, bound) in self.buckets.iter().zip(TICK_BUCKETS) {
            let _ = writeln!(
                out,
                "engine_tick_seconds_bucket{{le=\"{bound}\"}} {}",
                load(bucket)
            );
        }
        let count = load(&self.tick_count);
        let _ = writeln!(out, "engine_tick_seconds_bucket{{le=\"+Inf\"}} {count}");
        let _ = writeln!(
            out,
            "engine_tick_seconds_sum {}",
            load(&self.tick_sum_ns) as f64 * 1e-9
        );
        let _ = writeln!(out, "engine_tick_seconds_count {count}");
        let gauges: [(&str, &str, &str, u64); 20] = [
            (
                "engine_tick_max_seconds",
                "gauge",
                "Longest tick so far.",
                0,
            ),
            (
                "engine_tick_budget_seconds",
                "gauge",
                "Tick budget (1 / tick rate).",
                0,
            ),
            (
                "engine_ticks_over_budget_total",
                "counter",
                "Ticks that took longer than the budget.",
                load(&self.ticks_over_budget),
            ),
            (
                "engine_players",
                "gauge",
                "Connected players.",
                load(&self.players),
            ),
            (
                "engine_entities",
                "gauge",
                "Entities in the world.",
                load(&self.entities),
            ),
            (
                "engine_heap_bytes",
                "gauge",
                "Live heap bytes (allocated and not freed; 0 without the counting allocator).",
                crate::heap::live_bytes().unwrap_or(0),
            ),
            (
                "engine_inputs_dropped_total",
                "counter",
                "Client inputs dropped by validation or rate limits.",
                load(&self.inputs_dropped),
            ),
            (
                "engine_connections_refused_total",
                "counter",
                "Connections refused (full, version, limits).",
                load(&self.connections_refused),
            ),
            (
                "engine_checkpoints_written_total",
                "counter",
                "World checkpoints written.",
                load(&self.checkpoints_written),
            ),
            (
                "engine_checkpoint_failures_total",
                "counter",
                "World checkpoints that failed to write.",
                load(&self.checkpoint_failures),
            ),
            (
                "engine_lagcomp_shots_total",
                "counter",
                "Hitscan shots resolved at the tick their shooter saw (lag compensation).",
                load(&self.lagcomp_shots),
            ),
            (
                "engine_lagcomp_rewind_seconds_total",
                "counter",
                "Time the compensated shots were rewound, in all.",
                0,
            ),
            (
                "engine_lagcomp_capped_total",
                "counter",
                "Compensated shots that wanted more than max_unlag_ms (rewound that far only).",
                load(&self.lagcomp_capped),
            ),
            (
                "engine_fell_out_of_world_total",
                "counter",
                "Characters that fell below the map's kill height and died of it.",
                load(&self.fell_out_of_world),
            ),
            (
                "engine_spectators",
                "gauge",
                "Connected spectators.",
                load(&self.spectators),
            ),
            (
                "engine_spectators_refused_total",
                "counter",
                "Spectators refused because the spectator slots were full.",
                load(&self.spectators_refused),
            ),
            (
                "engine_recordings_total",
                "counter",
                "Demo recordings started.",
                load(&self.recordings),
            ),
            (
                "engine_recordings_failed_total",
                "counter",
                "Demo recordings stopped by a failing sink (disk full, too slow).",
                load(&self.recordings_failed),
            ),
            (
                "engine_recording_active",
                "gauge",
                "1 while a demo is being recorded.",
                load(&self.recording_active),
            ),
            (
                "engine_recording_bytes",
                "gauge",
                "Bytes of the demo being recorded (the last one once it ended).",
                load(&self.recording_bytes),
            ),
        ];
        for (name, kind, help, value) in gauges {
            let _ = writeln!(out, "# HELP {name} {help}");
            let _ = writeln!(out, "# TYPE {name} {kind}");
            match name {
                "engine_tick_max_seconds" => {
                    let _ = writeln!(out, "{name} {}", load(&self.tick_max_ns) as f64 * 1e-9);
                }
                "engine_lagcomp_rewind_seconds_total" => {
                    let ticks = load(&self.lagcomp_rewind_ticks) as f64;
                    let _ = writeln!(out, "{name} {}", ticks * self.tick_budget.as_secs_f64());
                }
                "engine_tick_budget_seconds" => {
                    let _ = writeln!(out, "{name} {}", self.tick_budget.as_secs_f64());
                }
                _ => {
                    let _ = writeln!(out, "{name} {value}");
                }
            }
        }
        let clients = self
            .clients
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        for (name, help, pick) in [
            (
                "engine_client_bytes_in_total",
                "Bytes received from a client.",
                0,
            ),
            (
                "engine_client_bytes_out_total",
                "Bytes sent to a client.",
                1,
            ),
        ] {
            let _ = writeln!(out, "# HELP {name} {help}");
            let _ = writeln!(out, "# TYPE {name} counter");
            for (id, t) in &clients {
                let v = if pick == 0 { t.bytes_in } else { t.bytes_out };
                let _ = writeln!(out, "{name}{{client=\"{id}\"}} {v}");
            }
        }
        let _ = writeln!(
            out,
            "# HELP engine_disconnects_total Clients that left, by reason."
        );
        let _ = writeln!(out, "# TYPE engine_disconnects_total counter");
        for (reason, n) in self
            .disconnects
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .iter()
        {
            let _ = writeln!(out, "engine_disconnects_total{{reason=\"{reason}\"}} {n}");
        }
        if let Some(e) = self.endpoint.get() {
            render_endpoint(&mut out, e);
        }
        if let Some(a) = self.agones.get() {
            a.render(&mut out);
        }
        if let Some(v) = &*self.soak.lock().unwrap_or_else(|p| p.into_inner()) {
            v.render(&mut out);
        }
        out
    }
}

/// The shell's counters: one rejection family labelled by the limit, and the raw traffic.
fn render_endpoint(out: &mut String, e: &EndpointStats) {
    let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let _ = writeln!(
        out,
        "# HELP engine_limit_rejections_total Packets, handshakes and connections rejected by a \
         network limit, by limit."
    );
    let _ = writeln!(out, "# TYPE engine_limit_rejections_total counter");
    for (limit, n) in e.rejections() {
        let _ = writeln!(
            out,
            "engine_limit_rejections_total{{limit=\"{limit}\"}} {n}"
        );
    }
    for (name, kind, help, value) in [
        (
            "engine_udp_datagrams_received_total",
            "counter",
            "UDP datagrams the QUIC endpoint received (garbage included).",
            load(&e.udp_datagrams_in),
        ),
        (
            "engine_udp_bytes_received_total",
            "counter",
            "UDP bytes the QUIC endpoint received.",
            load(&e.udp_bytes_in),
        ),
        (
            "engine_handshakes_failed_total",
            "counter",
            "Handshakes started that did not reach a control stream (TLS, ALPN, timeout).",
            load(&e.handshakes_failed),
        ),
        (
            "engine_connections_open",
            "gauge",
            "Connections admitted and not yet ended (handshaking or playing).",
            load(&e.connections_open),
        ),
        (
            "engine_datagrams_unsent_total",
            "counter",
            "Server datagrams the transport could not send.",
            load(&e.datagrams_unsent),
        ),
    ] {
        let _ = writeln!(out, "# HELP {name} {help}");
        let _ = writeln!(out, "# TYPE {name} {kind}");
        let _ = writeln!(out, "{name} {value}");
    }
}

/// A short label value: lower-case words joined by `_`, at most 48 characters, so reasons with
/// free text (or hostile text) cannot break the exposition or blow up the label set.
fn label_value(reason: &str) -> String {
    let mut s: String = reason
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .take(48)
        .collect();
    while s.contains("__") {
        s = s.replace("__", "_");
    }
    let s = s.trim_matches('_').to_string();
    if s.is_empty() { "unknown".into() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exposition_has_the_histogram_and_counters() {
        let m = Metrics::new(Duration::from_micros(16_667));
        m.record_tick(Duration::from_micros(800), Duration::from_secs(1));
        m.record_tick(Duration::from_millis(3), Duration::from_secs(2));
        m.players.store(2, Ordering::Relaxed);
        m.spectators.store(3, Ordering::Relaxed);
        m.recording_active.store(1, Ordering::Relaxed);
        m.lagcomp_shots.store(3, Ordering::Relaxed);
        m.lagcomp_rewind_ticks.store(30, Ordering::Relaxed);
        m.client_traffic(4, 100, 2000);
        m.client_left(9, "Idle timeout\"}\n");
        let text = m.render();
        assert!(
            text.contains("engine_tick_seconds_bucket{le=\"0.001\"} 1\n"),
            "{text}"
        );
        assert!(text.contains("engine_tick_seconds_bucket{le=\"0.004\"} 2\n"));
        assert!(text.contains("engine_tick_seconds_count 2\n"));
        assert!(text.contains("engine_players 2\n"));
        assert!(text.contains("engine_spectators 3\n"));
        assert!(text.contains("# TYPE engine_recordings_total counter\n"));
        assert!(text.contains("engine_recording_active 1\n"));
        assert!(text.contains("engine_lagcomp_shots_total 3\n"), "{text}");
        assert!(
            text.contains("engine_lagcomp_rewind_seconds_total 0.500"),
            "30 ticks at 60 Hz: {text}"
        );
        assert!(text.contains("engine_client_bytes_out_total{client=\"4\"} 2000\n"));
        assert!(
            text.contains("engine_disconnects_total{reason=\"idle_timeout\"} 1\n"),
            "{text}"
        );
        assert!(
            !text.contains("engine_limit_rejections_total"),
            "no shell yet"
        );
        let shell = Arc::new(EndpointStats::default());
        shell.handshakes_ignored_ip_rate.store(7, Ordering::Relaxed);
        shell.udp_datagrams_in.store(99, Ordering::Relaxed);
        m.set_endpoint(shell);
        let text = m.render();
        assert!(
            text.contains("engine_limit_rejections_total{limit=\"handshake_rate_per_ip\"} 7\n"),
            "{text}"
        );
        assert!(text.contains("engine_limit_rejections_total{limit=\"message_rate\"} 0\n"));
        assert!(text.contains("engine_udp_datagrams_received_total 99\n"));
    }

    #[test]
    fn health_follows_the_tick_loop() {
        let budget = Duration::from_millis(16);
        let m = Metrics::new(budget);
        assert!(m.health(Duration::ZERO).is_err(), "no ticks yet");
        for i in 0..64u64 {
            m.record_tick(Duration::from_millis(2), Duration::from_millis(16 * i));
        }
        assert_eq!(m.health(Duration::from_millis(16 * 64)), Ok(()));
        assert!(
            m.health(Duration::from_secs(10))
                .unwrap_err()
                .contains("stalled")
        );
        for i in 0..10u64 {
            m.record_tick(
                Duration::from_millis(40),
                Duration::from_millis(1100 + 16 * i),
            );
        }
        assert!(
            m.health(Duration::from_millis(1300))
                .unwrap_err()
                .contains("over the")
        );
        assert!(m.readiness().is_err());
        m.set_ready(true);
        assert_eq!(m.readiness(), Ok(()));
        m.set_shutting_down(true);
        assert!(m.readiness().is_err());
    }
}
