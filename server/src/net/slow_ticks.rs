//! The slowest ticks, named: what the tick loop logs so an operator can trace a slow tick to
//! its cause. Each tick is noted with its number, its wall time split into simulation and
//! replication, and what happened since the previous one (joins, leaves, map changes, whether
//! snapshots went out, the world's events); the loop keeps the slowest of each report period
//! and warns at once, at most once a second, of a tick over twice its budget. Sans-I/O: the
//! loop passes the times in.

use std::time::Duration;

use super::host::HostStats;

/// One tick and what happened in it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickNote {
    pub tick: u64,
    pub took: Duration,
    /// Session deadlines, inputs and the world's step; the rest of `took` is replication.
    pub simulate: Duration,
    pub joins: u64,
    pub leaves: u64,
    pub map_changes: u64,
    pub snapshot: bool,
    pub events: usize,
    pub players: usize,
}

impl TickNote {
    pub fn replicate(&self) -> Duration {
        self.took.saturating_sub(self.simulate)
    }
}

/// Notes ticks against the host's counters and keeps the slowest of the period.
#[derive(Debug, Clone, Default)]
pub struct SlowTicks {
    counters: [u64; 4],
    slowest: Option<TickNote>,
    /// When the last warning went out (the loop's time), if one did.
    last_warning: Option<Duration>,
}

/// A tick over this many budgets is warned of at once.
const WARN_OVER_BUDGETS: u32 = 2;
/// At most one such warning per this long.
const WARN_EVERY: Duration = Duration::from_secs(1);

impl SlowTicks {
    /// The host's counters before the first tick (joins before it are not the tick's).
    pub fn new(stats: &HostStats) -> Self {
        Self {
            counters: Self::counters(stats),
            ..Self::default()
        }
    }

    fn counters(s: &HostStats) -> [u64; 4] {
        [s.joins, s.leaves, s.map_changes, s.snapshot_ticks]
    }

    /// What happened in the tick that just ran: `stats` are the host's counters after it, so
    /// the joins, leaves, map changes and snapshot are those since the previous note.
    pub fn note(
        &mut self,
        tick: u64,
        took: Duration,
        simulate: Duration,
        stats: &HostStats,
        events: usize,
        players: usize,
    ) -> TickNote {
        let after = Self::counters(stats);
        let d: Vec<u64> = after
            .iter()
            .zip(self.counters)
            .map(|(a, b)| a.saturating_sub(b))
            .collect();
        self.counters = after;
        TickNote {
            tick,
            took,
            simulate,
            joins: d[0],
            leaves: d[1],
            map_changes: d[2],
            snapshot: d[3] > 0,
            events,
            players,
        }
    }

    /// Notes the tick that just ran (`note`) and keeps it if it is the period's slowest.
    /// Returns the note when it should be warned of now (over `WARN_OVER_BUDGETS` budgets, and
    /// no warning in the last `WARN_EVERY`).
    #[allow(clippy::too_many_arguments, reason = "one tick's facts, each named")]
    pub fn record(
        &mut self,
        tick: u64,
        took: Duration,
        simulate: Duration,
        stats: &HostStats,
        events: usize,
        players: usize,
        budget: Duration,
        now: Duration,
    ) -> Option<TickNote> {
        let note = self.note(tick, took, simulate, stats, events, players);
        if self.slowest.is_none_or(|s| took > s.took) {
            self.slowest = Some(note);
        }
        let over = took > budget * WARN_OVER_BUDGETS;
        let quiet = self
            .last_warning
            .is_none_or(|at| now.saturating_sub(at) >= WARN_EVERY);
        (over && quiet).then(|| {
            self.last_warning = Some(now);
            note
        })
    }

    /// The slowest tick since the last `take_slowest`, and a new period.
    pub fn take_slowest(&mut self) -> Option<TickNote> {
        self.slowest.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    fn stats(joins: u64, leaves: u64, snapshots: u64) -> HostStats {
        HostStats {
            joins,
            leaves,
            snapshot_ticks: snapshots,
            ..HostStats::default()
        }
    }

    #[test]
    fn the_slowest_tick_of_a_period_is_named_with_what_happened_in_it() {
        let budget = Duration::from_micros(16_667);
        let mut s = SlowTicks::new(&stats(3, 0, 0));
        assert_eq!(
            s.record(10, 2 * MS, MS, &stats(3, 0, 1), 0, 3, budget, MS),
            None
        );
        // Two joins and a leave before tick 11, which is the slow one.
        s.record(11, 9 * MS, 7 * MS, &stats(5, 1, 1), 4, 4, budget, 2 * MS);
        s.record(12, 3 * MS, 2 * MS, &stats(5, 1, 2), 0, 4, budget, 3 * MS);
        let slow = s.take_slowest().expect("a slowest tick");
        assert_eq!(
            (
                slow.tick,
                slow.joins,
                slow.leaves,
                slow.snapshot,
                slow.events
            ),
            (11, 2, 1, false, 4)
        );
        assert_eq!((slow.simulate, slow.replicate()), (7 * MS, 2 * MS));
        assert_eq!(s.take_slowest(), None, "a new period starts empty");
    }

    #[test]
    fn a_tick_over_twice_its_budget_is_warned_of_at_most_once_a_second() {
        let budget = 10 * MS;
        let mut s = SlowTicks::new(&HostStats::default());
        let st = HostStats::default();
        assert_eq!(s.record(1, 19 * MS, 19 * MS, &st, 0, 0, budget, MS), None);
        let w = s.record(2, 25 * MS, 20 * MS, &st, 0, 0, budget, 2 * MS);
        assert_eq!(w.map(|n| n.tick), Some(2));
        assert_eq!(
            s.record(3, 30 * MS, 20 * MS, &st, 0, 0, budget, 500 * MS),
            None
        );
        let w = s.record(4, 30 * MS, 20 * MS, &st, 0, 0, budget, 1100 * MS);
        assert_eq!(w.map(|n| n.tick), Some(4));
        assert_eq!(
            s.take_slowest().map(|n| n.tick),
            Some(3),
            "the first of the slowest"
        );
    }
}
