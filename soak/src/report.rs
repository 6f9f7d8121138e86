//! The soak run's results: what was measured, the thresholds it is judged against, the
//! verdict, a human summary and the JSON report. Pure data and arithmetic; the runner fills it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::expect::ExpectCounts;
use crate::invariants::Violation;
use crate::remote::ServerVerdict;

/// Pass/fail limits. Defaults are CI's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// Tick p99 at most this share of the tick budget.
    pub tick_p99_share: f64,
    /// Longest tick at most this share of the budget.
    pub tick_max_share: f64,
    /// Resident memory growth after warm-up, as a share of the post-warm-up start.
    pub memory_growth: f64,
    /// Per-client outbound bytes/s (p99 over clients) at most this share of the cap.
    pub outbound_share: f64,
    /// Invariant violations allowed.
    pub violations: usize,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            tick_p99_share: 0.5,
            tick_max_share: 1.0,
            memory_growth: 0.05,
            outbound_share: 1.0,
            violations: 0,
        }
    }
}

/// `p`-th percentile (0..=100) by nearest rank; 0 for no samples.
pub fn percentile(samples: &[f64], p: f64) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let mut sorted = samples.to_vec();
    sorted.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// (slope in bytes per minute, growth as a share of the first value) of the samples at or
/// after `warmup_s`, by least squares.
fn fit_growth(samples: &[(f64, u64)], warmup_s: f64) -> (f64, f64) {
    let after: Vec<(f64, f64)> = samples
        .iter()
        .filter(|(t, _)| *t >= warmup_s)
        .map(|&(t, b)| (t, b as f64))
        .collect();
    let s = slope(&after);
    let growth = match (after.first(), after.last()) {
        (Some(&(t0, b0)), Some(&(t1, _))) if b0 > 0.0 && t1 > t0 => s * (t1 - t0) / b0,
        _ => 0.0,
    };
    (s * 60.0, growth)
}

/// Least-squares slope of `(x, y)` points; 0 with fewer than two.
pub fn slope(points: &[(f64, f64)]) -> f64 {
    if points.len() < 2 {
        return 0.0;
    }
    let n = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (num, den) = points.iter().fold((0.0, 0.0), |(num, den), &(x, y)| {
        (num + (x - mx) * (y - my), den + (x - mx) * (x - mx))
    });
    if den == 0.0 { 0.0 } else { num / den }
}

/// Resident set size of this process, bytes (Linux `/proc/self/status`), if known.
pub fn resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// CPU time the hypervisor took from this machine's virtual CPUs so far, all CPUs together
/// (Linux `/proc/stat` steal, in milliseconds), if known. A tick thread loses that time while
/// its own CPU clock keeps running.
pub fn host_steal_ms() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    let jiffies: f64 = line.split_whitespace().nth(8)?.parse().ok()?;
    // USER_HZ is 100 on Linux.
    Some(jiffies * 10.0)
}

/// How many of the slowest judged ticks a report names.
pub const SLOWEST_KEPT: usize = 5;

/// One of the slowest ticks of a run (by the tick thread's CPU time, steal excluded), and what
/// happened in it, so an outlier can be traced to its cause.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SlowTick {
    pub tick: u64,
    /// The tick thread's CPU time for the tick and the network work after it.
    pub cpu_ms: f64,
    /// The tick's wall time, and its split: session deadlines, inputs and the world's step;
    /// snapshots and events out.
    pub wall_ms: f64,
    pub simulate_ms: f64,
    pub replicate_ms: f64,
    /// Players who joined and left (including leaves by churn), and map changes, since the
    /// previous tick.
    pub joins: u64,
    pub leaves: u64,
    pub map_changes: u64,
    /// A snapshot tick (replication ran).
    pub snapshot: bool,
    /// World events of the tick.
    pub events: u64,
    pub players: u64,
}

/// One judged threshold: what was measured, the limit, the verdict, and the failure's words.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub name: String,
    pub measured: String,
    pub limit: String,
    pub passed: bool,
    pub failure: String,
}

/// How long one point of the time series covers (seconds).
pub const SERIES_WINDOW_S: f64 = 5.0;

/// One [`SERIES_WINDOW_S`] window of the run: tick times of the ticks that ended in it, and
/// the state sampled at its end.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SeriesPoint {
    /// End of the window, seconds since the start.
    pub t: f64,
    /// Ticks that ended in the window and their wall time (ms): median, 99th percentile, max.
    pub ticks: u32,
    pub tick_p50_ms: f64,
    pub tick_p99_ms: f64,
    pub tick_max_ms: f64,
    pub heap_bytes: u64,
    pub rss_bytes: u64,
    /// Mean outbound bytes per second per client over the window's traffic samples.
    pub out_bytes_per_s: f64,
    /// Round-trip times the bots measured at the window's end: median and max.
    pub rtt_ms_p50: f64,
    pub rtt_ms_max: f64,
    /// Connections made and dropped (every reason) by the bots in the window.
    pub connects: u64,
    pub disconnects: u64,
    pub players: u64,
    /// Invariant violations found in the window.
    pub violations: u64,
}

/// The ticks that ended in one series window.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TickWindow {
    pub ticks: u32,
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
    pub violations: u64,
}

impl TickWindow {
    pub fn of(ms: &[f32], violations: u64) -> Self {
        let v: Vec<f64> = ms.iter().map(|&x| f64::from(x)).collect();
        Self {
            ticks: v.len() as u32,
            p50: percentile(&v, 50.0),
            p99: percentile(&v, 99.0),
            max: v.iter().copied().fold(0.0, f64::max),
            violations,
        }
    }
}

/// One point per sampled window: the sampler's state, the tick loop's times and violations of
/// the same window, the connections and drops since the previous point.
pub fn assemble_series(
    samples: &[(u64, SeriesPoint, u64, u64)],
    ticks: &BTreeMap<u64, TickWindow>,
) -> Vec<SeriesPoint> {
    let mut out = Vec::with_capacity(samples.len());
    let (mut conns_before, mut drops_before) = (0u64, 0u64);
    let mut ticks_before = 0u64;
    for (window, point, conns, drops) in samples {
        // Tick windows between the previous point and this one (the sampler may skip one).
        let span: Vec<&TickWindow> = ticks
            .range(ticks_before..=*window)
            .map(|(_, w)| w)
            .collect();
        ticks_before = window + 1;
        let n: u32 = span.iter().map(|w| w.ticks).sum();
        let weighted = |f: fn(&TickWindow) -> f64| {
            span.iter().map(|w| f(w) * f64::from(w.ticks)).sum::<f64>() / f64::from(n.max(1))
        };
        out.push(SeriesPoint {
            ticks: n,
            tick_p50_ms: weighted(|w| w.p50),
            tick_p99_ms: span.iter().map(|w| w.p99).fold(0.0, f64::max),
            tick_max_ms: span.iter().map(|w| w.max).fold(0.0, f64::max),
            violations: span.iter().map(|w| w.violations).sum(),
            connects: conns.saturating_sub(conns_before),
            disconnects: drops.saturating_sub(drops_before),
            ..point.clone()
        });
        conns_before = *conns;
        drops_before = *drops;
    }
    out
}

/// Everything a soak run measured.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SoakReport {
    pub bots: u32,
    pub scripts: Vec<String>,
    pub seed: u64,
    pub duration_s: f64,
    pub warmup_s: f64,
    pub tick_rate: u32,
    pub ticks: u64,
    pub tick_budget_ms: f64,
    pub tick_p50_ms: f64,
    pub tick_p99_ms: f64,
    pub tick_max_ms: f64,
    /// CPU time the tick thread spent per tick (its own work: wall time minus the time it was
    /// not running because the scheduler gave the core to another thread).
    pub tick_cpu_p99_ms: f64,
    pub tick_cpu_max_ms: f64,
    /// CPU time the hypervisor stole from the machine during the run (ms, all CPUs).
    pub host_steal_ms: Option<f64>,
    /// Ticks during which steal was observed: their CPU time is not judged (the thread's
    /// clock ran while its virtual CPU did not), only reported with its maximum.
    pub ticks_with_steal: u64,
    pub tick_cpu_max_with_steal_ms: f64,
    /// The judged ticks with the most CPU time, slowest first.
    pub slowest_ticks: Vec<SlowTick>,
    /// (seconds since start, resident bytes).
    pub memory_samples: Vec<(f64, u64)>,
    pub memory_slope_bytes_per_min: f64,
    /// Growth from the first to the last sample after warm-up (least-squares fit), as a share.
    pub memory_growth: f64,
    /// (seconds since start, live heap bytes), when the binary counts allocations.
    pub heap_samples: Vec<(f64, u64)>,
    pub heap_slope_bytes_per_min: f64,
    /// Live-heap growth after warm-up (least-squares fit), as a share.
    pub heap_growth: f64,
    pub bandwidth_cap: u32,
    pub client_out_bytes_per_s_p50: f64,
    pub client_out_bytes_per_s_p99: f64,
    pub rtt_ms_p50: f64,
    pub rtt_ms_p99: f64,
    pub latency_ms: f64,
    pub jitter_ms: f64,
    pub loss: f64,
    /// Datagrams the impairment relay dropped / forwarded.
    pub relay_dropped: u64,
    pub relay_forwarded: u64,
    pub connects: u64,
    pub disconnects: u64,
    pub unexpected_disconnects: u64,
    /// The server's player slots, the most players it had in game at once, the joins it
    /// refused as full, and the refusals the bots heard (an overload soak has more bots than
    /// slots).
    pub max_players: u32,
    pub players_max: u64,
    pub refused_full: u64,
    pub refusals_seen_by_bots: u64,
    pub inputs_sent: u64,
    pub inputs_dropped_by_server: u64,
    pub snapshots_received: u64,
    pub invariant_checks: u64,
    /// Deaths by falling out of the world: legitimate, counted (a body that stays alive below
    /// the kill height is a violation instead).
    pub falls_out_of_world: u64,
    /// Of those, the falls that ended outside the map's horizontal bounds (off an outer
    /// edge): legitimate too (a body out there alive for longer or farther than its fall
    /// explains is a violation, `out_of_bounds`).
    pub falls_outside_bounds: u64,
    /// The bot scripts' expectations: started, passed, failed (each failure is also a
    /// violation) and voided (the bot died, left, or another character touched it or something
    /// damaged it).
    #[serde(default)]
    pub expectations: ExpectCounts,
    /// The last voids' reasons.
    #[serde(default)]
    pub expectation_voids: Vec<String>,
    pub violations: Vec<Violation>,
    /// Where the reproduction of the first violation was written.
    pub repro_file: Option<String>,
    pub panics: u64,
    pub thresholds: Thresholds,
    /// Broken thresholds; empty when the run passed.
    pub failures: Vec<String>,
    /// The run over time, one point per [`SERIES_WINDOW_S`] (the HTML report's plots).
    #[serde(default)]
    pub series: Vec<SeriesPoint>,
    /// Set when the report was rebuilt from the rolling log of a run that never finished
    /// (killed, crashed): how far it got. Such a run fails.
    #[serde(default)]
    pub cut_short: Option<String>,
    /// A soak of a running server (`--target`): its address, the server's soak verdict from
    /// its metrics (`None` when it does not run `--soak-invariants`), and why its metrics could
    /// not all be read.
    #[serde(default)]
    pub target: Option<String>,
    #[serde(default)]
    pub server_verdict: Option<ServerVerdict>,
    #[serde(default)]
    pub target_unreachable: Option<String>,
    /// A remote soak's expectations that failed as the bots saw themselves (there is no
    /// reproduction: the authoritative world is the target's).
    #[serde(default)]
    pub client_expectation_failures: Vec<String>,
}

impl SoakReport {
    /// Fills the slopes and growths of resident memory and the live heap from the samples
    /// after warm-up.
    pub fn fit_memory(&mut self) {
        (self.memory_slope_bytes_per_min, self.memory_growth) =
            fit_growth(&self.memory_samples, self.warmup_s);
        (self.heap_slope_bytes_per_min, self.heap_growth) =
            fit_growth(&self.heap_samples, self.warmup_s);
    }

    /// The growth the memory threshold judges: the live heap's when it was measured (a leak
    /// is something kept), else resident memory's.
    pub fn judged_memory_growth(&self) -> (f64, &'static str) {
        if self.heap_samples.len() >= 2 {
            (self.heap_growth, "live heap")
        } else {
            (self.memory_growth, "resident memory")
        }
    }

    /// Every threshold the run is judged on, measured against its limit under `t`.
    pub fn checks(&self, t: Thresholds) -> Vec<Check> {
        let mut c = Vec::new();
        let mut check = |name: &str, measured: String, limit: String, ok: bool, failure: String| {
            c.push(Check {
                name: name.to_string(),
                measured,
                limit,
                passed: ok,
                failure,
            });
        };
        if let Some(target) = &self.target {
            match &self.server_verdict {
                Some(v) => {
                    let first = v
                        .first
                        .first()
                        .map_or(String::new(), |(_, _, t)| format!(": {t}"));
                    check(
                        "server invariants",
                        format!("{} violations in {} checks", v.violations, v.checks),
                        "0".into(),
                        v.violations == 0,
                        format!(
                            "the target {target} broke {} invariants{first}",
                            v.violations
                        ),
                    );
                }
                None => check(
                    "server invariants",
                    "not run".into(),
                    "the target runs --soak-invariants".into(),
                    false,
                    format!(
                        "the target {target} reports no soak invariants (start it with \
                         --soak-invariants, and pass its metrics_addr as --target-metrics)"
                    ),
                ),
            }
            check(
                "expectations (as the bots saw themselves)",
                format!("{} failed", self.client_expectation_failures.len()),
                "0".into(),
                self.client_expectation_failures.is_empty(),
                format!(
                    "{} expectations failed: {}",
                    self.client_expectation_failures.len(),
                    self.client_expectation_failures
                        .first()
                        .cloned()
                        .unwrap_or_default()
                ),
            );
            if let Some(why) = &self.target_unreachable {
                check(
                    "target metrics",
                    why.clone(),
                    "every scrape answered".into(),
                    false,
                    format!("the target's metrics: {why}"),
                );
            }
        }
        if let Some(why) = &self.cut_short {
            check(
                "run completed",
                format!("{:.0} s", self.duration_s),
                "the planned duration, and a final report".into(),
                false,
                why.clone(),
            );
        }
        check(
            "panics",
            self.panics.to_string(),
            "0".into(),
            self.panics == 0,
            format!("{} panics", self.panics),
        );
        check(
            "ticks",
            self.ticks.to_string(),
            "at least 1".into(),
            self.ticks > 0,
            "no tick ran".into(),
        );
        let p99_limit = t.tick_p99_share * self.tick_budget_ms;
        check(
            "tick p99",
            format!("{:.2} ms", self.tick_p99_ms),
            format!(
                "{p99_limit:.2} ms ({:.0}% of the budget)",
                t.tick_p99_share * 100.0
            ),
            self.tick_p99_ms <= p99_limit,
            format!(
                "tick p99 {:.2} ms is above {:.0}% of the {:.2} ms budget",
                self.tick_p99_ms,
                t.tick_p99_share * 100.0,
                self.tick_budget_ms
            ),
        );
        // The longest tick is judged on the work the tick thread did (CPU time): on a shared
        // machine a wall-clock outlier can be the scheduler running the bots' threads instead.
        let longest = if self.tick_cpu_max_ms > 0.0 {
            self.tick_cpu_max_ms
        } else {
            self.tick_max_ms
        };
        let max_limit = t.tick_max_share * self.tick_budget_ms;
        check(
            "longest tick (CPU)",
            format!("{longest:.2} ms"),
            format!(
                "{max_limit:.2} ms ({:.0}% of the budget)",
                t.tick_max_share * 100.0
            ),
            longest <= max_limit,
            format!(
                "longest tick {:.2} ms is above {:.0}% of the {:.2} ms budget",
                longest,
                t.tick_max_share * 100.0,
                self.tick_budget_ms
            ),
        );
        let (growth, what) = self.judged_memory_growth();
        check(
            &format!("{what} growth after warm-up"),
            format!("{:.2}%", growth * 100.0),
            format!("{:.1}%", t.memory_growth * 100.0),
            growth <= t.memory_growth,
            format!(
                "{what} grew {:.1}% after warm-up (limit {:.1}%)",
                growth * 100.0,
                t.memory_growth * 100.0
            ),
        );
        let cap = f64::from(self.bandwidth_cap) * t.outbound_share;
        check(
            "per-client outbound p99",
            format!("{:.0} B/s", self.client_out_bytes_per_s_p99),
            format!("{cap:.0} B/s"),
            self.client_out_bytes_per_s_p99 <= cap,
            format!(
                "per-client outbound p99 {:.0} B/s is above {:.0} B/s",
                self.client_out_bytes_per_s_p99, cap
            ),
        );
        if self.max_players > 0 {
            check(
                "players in game at once",
                self.players_max.to_string(),
                self.max_players.to_string(),
                self.players_max <= u64::from(self.max_players),
                format!(
                    "{} players in game at once, over the {} slots",
                    self.players_max, self.max_players
                ),
            );
        }
        check(
            "invariant violations",
            self.violations.len().to_string(),
            t.violations.to_string(),
            self.violations.len() <= t.violations,
            format!("{} physics invariant violations", self.violations.len()),
        );
        c
    }

    /// Judges the run; fills and returns `failures` (the failing [`SoakReport::checks`]).
    pub fn evaluate(&mut self, t: Thresholds) -> &[String] {
        self.thresholds = t;
        self.failures = self
            .checks(t)
            .into_iter()
            .filter(|c| !c.passed)
            .map(|c| c.failure)
            .collect();
        &self.failures
    }

    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("plain data serialises")
    }

    /// The end-of-run summary for people.
    pub fn summary(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let verdict = if self.passed() { "PASSED" } else { "FAILED" };
        let _ = writeln!(
            s,
            "soak {verdict}: {} bots for {:.0} s at {} Hz ({} ticks), scripts: {}",
            self.bots,
            self.duration_s,
            self.tick_rate,
            self.ticks,
            self.scripts.join(", ")
        );
        let _ = writeln!(
            s,
            "  tick      p50 {:.3} ms  p99 {:.3} ms  max {:.3} ms  (budget {:.2} ms)",
            self.tick_p50_ms, self.tick_p99_ms, self.tick_max_ms, self.tick_budget_ms
        );
        if self.tick_cpu_max_ms > 0.0 {
            let _ = writeln!(
                s,
                "  tick CPU  p99 {:.3} ms  max {:.3} ms  (the tick thread's own work)",
                self.tick_cpu_p99_ms, self.tick_cpu_max_ms
            );
        }
        for t in self.slowest_ticks.iter().take(3) {
            let _ = writeln!(
                s,
                "  slow tick #{}: CPU {:.3} ms, wall {:.3} ms (simulate {:.3}, replicate {:.3}{}); \
                 {} joins, {} leaves, {} map changes, {} events, {} players",
                t.tick,
                t.cpu_ms,
                t.wall_ms,
                t.simulate_ms,
                t.replicate_ms,
                if t.snapshot { ", a snapshot tick" } else { "" },
                t.joins,
                t.leaves,
                t.map_changes,
                t.events,
                t.players
            );
        }
        if let Some(steal) = self.host_steal_ms {
            let _ = writeln!(
                s,
                "  host      {steal:.0} ms of CPU stolen by the hypervisor during the run; {} ticks \
                 saw steal (CPU max {:.3} ms there, not judged)",
                self.ticks_with_steal, self.tick_cpu_max_with_steal_ms
            );
        }
        let last = self.memory_samples.last().map_or(0, |m| m.1);
        let _ = writeln!(
            s,
            "  memory    {:.1} MiB resident, {:+.1} KiB/min after warm-up ({:+.2}%)",
            last as f64 / (1024.0 * 1024.0),
            self.memory_slope_bytes_per_min / 1024.0,
            self.memory_growth * 100.0
        );
        if let Some(&(_, live)) = self.heap_samples.last() {
            let _ = writeln!(
                s,
                "  heap      {:.1} MiB live, {:+.1} KiB/min after warm-up ({:+.2}%)",
                live as f64 / (1024.0 * 1024.0),
                self.heap_slope_bytes_per_min / 1024.0,
                self.heap_growth * 100.0
            );
        }
        let _ = writeln!(
            s,
            "  traffic   per client out p50 {:.0} B/s  p99 {:.0} B/s  (cap {} B/s)",
            self.client_out_bytes_per_s_p50, self.client_out_bytes_per_s_p99, self.bandwidth_cap
        );
        let _ = writeln!(
            s,
            "  network   RTT p50 {:.1} ms  p99 {:.1} ms; impairment {:.0}±{:.0} ms, loss {:.1}% ({} of {} datagrams dropped)",
            self.rtt_ms_p50,
            self.rtt_ms_p99,
            self.latency_ms,
            self.jitter_ms,
            self.loss * 100.0,
            self.relay_dropped,
            self.relay_dropped + self.relay_forwarded
        );
        let _ = writeln!(
            s,
            "  clients   {} connects, {} disconnects ({} unexpected); {} inputs sent, {} dropped by the server; {} snapshots received",
            self.connects,
            self.disconnects,
            self.unexpected_disconnects,
            self.inputs_sent,
            self.inputs_dropped_by_server,
            self.snapshots_received
        );
        let _ = writeln!(
            s,
            "  admission {} slots, at most {} players at once; {} joins refused as full ({} heard by the bots)",
            self.max_players, self.players_max, self.refused_full, self.refusals_seen_by_bots
        );
        let _ = writeln!(
            s,
            "  physics   {} character checks, {} violations, {} falls out of the world ({} off \
             the map's outer edges)",
            self.invariant_checks,
            self.violations.len(),
            self.falls_out_of_world,
            self.falls_outside_bounds
        );
        let e = self.expectations;
        if e.started > 0 {
            let _ = writeln!(
                s,
                "  expect    {} expectations: {} passed, {} failed, {} void (died, left, \
                 touched by another body)",
                e.started, e.passed, e.failed, e.voided
            );
        }
        if let Some(v) = &self.server_verdict {
            let _ = writeln!(
                s,
                "  server    {}: {} invariant checks, {} violations{}",
                self.target.as_deref().unwrap_or("target"),
                v.checks,
                v.violations,
                if v.by_kind.is_empty() {
                    String::new()
                } else {
                    format!(" ({:?})", v.by_kind)
                }
            );
            for (_, _, text) in v.first.iter().take(5) {
                let _ = writeln!(s, "    {text}");
            }
        }
        for f in self.client_expectation_failures.iter().take(5) {
            let _ = writeln!(s, "    {f}");
        }
        for v in self.violations.iter().take(5) {
            let _ = writeln!(s, "    {v}");
        }
        if let Some(file) = &self.repro_file {
            let _ = writeln!(s, "  reproduce with: soak replay {file}");
        }
        for f in &self.failures {
            let _ = writeln!(s, "  FAIL: {f}");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), 50.0);
        assert_eq!(percentile(&v, 99.0), 99.0);
        assert_eq!(percentile(&v, 100.0), 100.0);
        assert_eq!(percentile(&[], 50.0), 0.0);
        assert!((slope(&[(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]) - 2.0).abs() < 1e-12);
        assert!(resident_bytes().is_some_and(|b| b > 1 << 20));
        assert!(host_steal_ms().is_some_and(|s| s >= 0.0));
    }

    #[test]
    fn thresholds_fail_the_run() {
        let mut r = SoakReport {
            ticks: 100,
            tick_budget_ms: 16.0,
            tick_p99_ms: 4.0,
            tick_max_ms: 10.0,
            bandwidth_cap: 65536,
            client_out_bytes_per_s_p99: 30_000.0,
            warmup_s: 10.0,
            memory_samples: vec![
                (5.0, 50 << 20),
                (10.0, 100 << 20),
                (20.0, 100 << 20),
                (30.0, 100 << 20),
            ],
            ..SoakReport::default()
        };
        r.fit_memory();
        assert!(r.memory_growth.abs() < 1e-9, "flat after warm-up");
        assert!(r.evaluate(Thresholds::default()).is_empty());
        r.tick_p99_ms = 9.0;
        r.memory_samples.push((40.0, 120 << 20));
        r.fit_memory();
        let failures = r.evaluate(Thresholds::default()).to_vec();
        assert_eq!(failures.len(), 2, "{failures:?}");
        assert!(r.summary().contains("FAILED"));
        assert!(r.to_json().contains("\"tick_p99_ms\": 9.0"));
        // Overload: more players in game than slots fails; refusals alone do not.
        r.tick_p99_ms = 4.0;
        r.memory_samples.pop();
        r.fit_memory();
        r.max_players = 16;
        r.players_max = 16;
        r.refused_full = 5000;
        assert!(r.evaluate(Thresholds::default()).is_empty());
        assert!(r.summary().contains("5000 joins refused as full"));
        r.players_max = 17;
        let failures = r.evaluate(Thresholds::default()).to_vec();
        assert_eq!(
            failures,
            vec!["17 players in game at once, over the 16 slots"]
        );
    }

    #[test]
    fn with_a_live_heap_memory_is_judged_on_it_and_the_longest_tick_on_cpu_time() {
        let mut r = SoakReport {
            ticks: 100,
            tick_budget_ms: 16.0,
            tick_p99_ms: 2.0,
            // A preempted tick: long on the wall clock, short on the CPU.
            tick_max_ms: 40.0,
            tick_cpu_max_ms: 3.0,
            bandwidth_cap: 65536,
            warmup_s: 10.0,
            // Resident memory steps up (allocator high-water), the live heap stays flat.
            memory_samples: vec![(10.0, 100 << 20), (20.0, 110 << 20), (30.0, 110 << 20)],
            heap_samples: vec![(10.0, 50 << 20), (20.0, 50 << 20), (30.0, 50 << 20)],
            ..SoakReport::default()
        };
        r.fit_memory();
        assert!(r.memory_growth > 0.05 && r.heap_growth.abs() < 1e-9);
        assert!(
            r.evaluate(Thresholds::default()).is_empty(),
            "{:?}",
            r.failures
        );
        // A leak in the heap fails, and so does a tick whose own work is over budget.
        r.heap_samples.push((40.0, 60 << 20));
        r.tick_cpu_max_ms = 20.0;
        r.fit_memory();
        let failures = r.evaluate(Thresholds::default()).to_vec();
        assert_eq!(failures.len(), 2, "{failures:?}");
        assert!(
            failures.iter().any(|f| f.contains("live heap grew")),
            "{failures:?}"
        );
        assert!(
            failures.iter().any(|f| f.contains("longest tick 20.00")),
            "{failures:?}"
        );
    }
}
