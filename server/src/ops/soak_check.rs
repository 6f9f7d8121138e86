//! The server's soak mode (`--soak-invariants`, or `soak_invariants = true` in server.toml):
//! the soak harness's per-tick physics invariants (`engine_sim::check::invariants`) run on the
//! authoritative world of a dedicated server, so bots aimed at it from another machine (`soak
//! run --target`) get the server's own verdict. Violations are counted by kind in `/metrics`
//! (`engine_soak_violations_total{kind}`, the first ones as `engine_soak_violation_info`) and
//! shown in the console's `status`; `--plant-fault TICK` lifts the first player out of the map
//! at that tick with the kill height disabled, as the soak's own flag does, to test the whole
//! pipeline. The checks cost a clearance query and a probe per character per tick: a soak
//! target's mode, not production's.

use std::collections::BTreeMap;
use std::fmt::Write;

use engine_content::MapData;
use engine_sim::check::invariants::{
    InvariantChecker, InvariantConfig, PLANTED_AT, Violation, plant_fall_fault,
};
use engine_sim::events::Event;
use tracing::{info, warn};

use crate::net::host::Host;

/// The first violations kept for `/metrics` and `status`.
pub const FIRST_KEPT: usize = 8;

/// What the checks found so far.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SoakVerdict {
    /// Character states checked.
    pub checks: u64,
    /// Violations by invariant (`below_map`, `stuck`, …).
    pub by_kind: BTreeMap<&'static str, u64>,
    /// The first violations: (tick, kind, what happened).
    pub first: Vec<(u64, &'static str, String)>,
    /// Deaths by falling out of the world (legitimate, counted).
    pub falls: u64,
    /// The planted fault's victim and tick, once planted.
    pub planted: Option<u64>,
}

impl SoakVerdict {
    pub fn violations(&self) -> u64 {
        self.by_kind.values().sum()
    }

    /// The Prometheus lines.
    pub fn render(&self, out: &mut String) {
        let _ = writeln!(
            out,
            "# HELP engine_soak_invariant_checks_total Character states the soak invariants \
             checked (server --soak-invariants)."
        );
        let _ = writeln!(out, "# TYPE engine_soak_invariant_checks_total counter");
        let _ = writeln!(out, "engine_soak_invariant_checks_total {}", self.checks);
        let _ = writeln!(
            out,
            "# HELP engine_soak_violations_total Soak invariant violations on the authoritative \
             world, by invariant."
        );
        let _ = writeln!(out, "# TYPE engine_soak_violations_total counter");
        let _ = writeln!(out, "engine_soak_violations_total {}", self.violations());
        for (kind, n) in &self.by_kind {
            let _ = writeln!(out, "engine_soak_violations_total{{kind=\"{kind}\"}} {n}");
        }
        let _ = writeln!(
            out,
            "# HELP engine_soak_violation_info The first soak invariant violations (1 each)."
        );
        let _ = writeln!(out, "# TYPE engine_soak_violation_info gauge");
        for (tick, kind, text) in &self.first {
            let _ = writeln!(
                out,
                "engine_soak_violation_info{{tick=\"{tick}\",kind=\"{kind}\",text=\"{}\"}} 1",
                label_value(text)
            );
        }
        let _ = writeln!(
            out,
            "# HELP engine_soak_falls_total Deaths by falling out of the world (not violations)."
        );
        let _ = writeln!(out, "# TYPE engine_soak_falls_total counter");
        let _ = writeln!(out, "engine_soak_falls_total {}", self.falls);
    }

    /// The console's `status` part.
    pub fn status_line(&self) -> String {
        let mut s = format!(
            "soak invariants: {} checks, {} violations",
            self.checks,
            self.violations()
        );
        if let Some((tick, _, text)) = self.first.first() {
            let _ = write!(s, " (first on tick {tick}: {text})");
        }
        s
    }
}

/// A Prometheus label value: backslash, quote and newline escaped.
fn label_value(text: &str) -> String {
    text.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

/// The checker and its verdict, run after every tick.
#[derive(Debug)]
pub struct SoakCheck {
    checker: InvariantChecker,
    plant_at: Option<u64>,
    verdict: SoakVerdict,
}

impl SoakCheck {
    pub fn new(map: &MapData, plant_at: Option<u64>) -> Self {
        info!(plant_fault = ?plant_at, "soak invariants run on every tick");
        Self {
            checker: InvariantChecker::new(InvariantConfig::default(), map),
            plant_at,
            verdict: SoakVerdict::default(),
        }
    }

    /// After a map switch: the checks start over on the new map (the counts go on).
    pub fn switched_to(&mut self, map: &MapData) {
        self.checker = InvariantChecker::new(InvariantConfig::default(), map);
    }

    pub fn verdict(&self) -> &SoakVerdict {
        &self.verdict
    }

    /// Checks the world after the tick that just ran; returns the violations it found.
    pub fn after_tick(&mut self, host: &mut Host, events: &[Event]) -> Vec<Violation> {
        let tick = host.tick();
        let mut planted = Vec::new();
        if self.plant_at == Some(tick) {
            match host.clients().into_iter().find_map(|c| c.player) {
                Some(victim) if plant_fall_fault(host.world_mut(), victim) => {
                    warn!(%victim, tick, "--plant-fault: a player lifted out of the map, the kill height disabled");
                    self.verdict.planted = Some(tick);
                    // Told to the checker as the teleport it is.
                    planted.extend_from_slice(events);
                    planted.push(Event::Respawned {
                        entity: victim,
                        position: PLANTED_AT,
                    });
                }
                _ => warn!(tick, "--plant-fault: no player in game; nothing planted"),
            }
        }
        let events = if planted.is_empty() { events } else { &planted };
        let found = self
            .checker
            .check(host.world(), tick, host.last_inputs(), events);
        self.verdict.checks = self.checker.checks;
        self.verdict.falls = self.checker.falls;
        for v in &found {
            *self.verdict.by_kind.entry(v.kind()).or_default() += 1;
            if self.verdict.first.len() < FIRST_KEPT {
                warn!(violation = %v, "soak invariant broken");
                self.verdict.first.push((v.tick(), v.kind(), v.to_string()));
            }
        }
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::host::HostConfig;
    use engine_sim::world::{World, WorldConfig};

    #[test]
    fn a_planted_fault_is_counted_rendered_and_named_in_status() {
        let map = engine_content::default_map();
        let world = World::new(&map, WorldConfig::default()).unwrap();
        let mut host = Host::with_world(world, &map, HostConfig::default());
        let victim = host.world_mut().add_player(1);
        let mut soak = SoakCheck::new(&map, Some(5));
        // No network player: the plant finds nobody, the checks still run.
        for t in 1..=10u64 {
            let events = host.world_mut().step(t, &[]);
            soak.after_tick(&mut host, &events);
        }
        assert_eq!(soak.verdict().planted, None);
        assert!(soak.verdict().checks >= 10);
        // Planted by hand as the server would: lifted out of the map, it falls alive below it.
        assert!(plant_fall_fault(host.world_mut(), victim));
        let mut found = Vec::new();
        for t in 11..=600u64 {
            let mut events = host.world_mut().step(t, &[]);
            if t == 11 {
                events.push(Event::Respawned {
                    entity: victim,
                    position: PLANTED_AT,
                });
            }
            found.extend(soak.after_tick(&mut host, &events));
        }
        assert!(!found.is_empty(), "the fall below the map is found");
        let v = soak.verdict();
        assert_eq!(v.violations(), found.len() as u64);
        assert!(v.by_kind.contains_key("below_map"), "{:?}", v.by_kind);
        let mut text = String::new();
        v.render(&mut text);
        assert!(
            text.contains("engine_soak_violations_total{kind=\"below_map\"} 1"),
            "{text}"
        );
        assert!(
            text.contains("engine_soak_violation_info{tick=\""),
            "{text}"
        );
        assert!(soak.verdict().status_line().contains("fell below the map"));
        assert_eq!(label_value("a \"b\"\\\n"), "a \\\"b\\\"\\\\\\n");
    }
}
