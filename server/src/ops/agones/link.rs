//! What the server knows of its Agones sidecar, shared (`Arc`) between the SDK client's
//! tasks, the tick thread's hook and the metrics endpoint: the GameServer state the watch last
//! reported, when the sidecar last answered (so the health loop can call it unreachable), and
//! the counters of the watch and the player tracking. Atomics only; time is passed in.

use std::fmt::Write;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering::Relaxed};
use std::time::Duration;

use super::wire::GsState;

/// Shared Agones status. Created when the server runs under Agones.
#[derive(Debug)]
pub struct AgonesLink {
    /// Index into [`GsState::ALL`]; `NO_STATE` before the watch said anything, `UNKNOWN`
    /// for a state this server does not know.
    state: AtomicU8,
    /// Time (since start) of the sidecar's last answer, any status.
    last_answer_ns: AtomicU64,
    /// The health loop's verdict: the sidecar answered within the health period.
    up: AtomicBool,
    /// Health pings are being sent (the tick loop and the sidecar are both fine).
    healthy: AtomicBool,
    pub watch_messages: AtomicU64,
    pub watch_malformed: AtomicU64,
    pub watch_reconnects: AtomicU64,
    pub requests_failed: AtomicU64,
    pub list_syncs: AtomicU64,
    pub list_values: AtomicU64,
    pub list_in_sync: AtomicBool,
    pub list_capacity: AtomicU64,
}

const NO_STATE: u8 = u8::MAX;
const UNKNOWN: u8 = u8::MAX - 1;

impl AgonesLink {
    /// A link whose sidecar counts as last heard from at `now` (the start).
    pub fn new(now: Duration) -> Self {
        Self {
            state: AtomicU8::new(NO_STATE),
            last_answer_ns: AtomicU64::new(now.as_nanos() as u64),
            up: AtomicBool::new(true),
            healthy: AtomicBool::new(false),
            watch_messages: AtomicU64::new(0),
            watch_malformed: AtomicU64::new(0),
            watch_reconnects: AtomicU64::new(0),
            requests_failed: AtomicU64::new(0),
            list_syncs: AtomicU64::new(0),
            list_values: AtomicU64::new(0),
            list_in_sync: AtomicBool::new(false),
            list_capacity: AtomicU64::new(0),
        }
    }

    /// The sidecar answered at `now`.
    pub fn answered(&self, now: Duration) {
        self.last_answer_ns
            .fetch_max(now.as_nanos() as u64, Relaxed);
    }

    /// How long since the sidecar last answered.
    pub fn silent_for(&self, now: Duration) -> Duration {
        now.saturating_sub(Duration::from_nanos(self.last_answer_ns.load(Relaxed)))
    }

    pub fn set_up(&self, up: bool) -> bool {
        self.up.swap(up, Relaxed)
    }

    pub fn up(&self) -> bool {
        self.up.load(Relaxed)
    }

    pub fn set_healthy(&self, healthy: bool) {
        self.healthy.store(healthy, Relaxed);
    }

    /// Stores the state the watch reported; returns the previous one.
    pub fn set_state(&self, state: GsState) -> Option<GsState> {
        let i = GsState::ALL
            .iter()
            .position(|(s, _)| *s == state)
            .map_or(UNKNOWN, |i| i as u8);
        Self::decode(self.state.swap(i, Relaxed))
    }

    pub fn state(&self) -> Option<GsState> {
        Self::decode(self.state.load(Relaxed))
    }

    fn decode(i: u8) -> Option<GsState> {
        match i {
            NO_STATE => None,
            UNKNOWN => Some(GsState::Unknown),
            i => GsState::ALL.get(usize::from(i)).map(|(s, _)| *s),
        }
    }

    /// The `status` console's Agones part.
    pub fn status_line(&self, now: Duration) -> String {
        let mut s = format!(
            "agones {}",
            self.state().map_or("(no state yet)", GsState::name)
        );
        if self.up() {
            s.push_str(", sidecar up");
        } else {
            let _ = write!(
                s,
                ", sidecar UNREACHABLE for {:.0} s: unhealthy",
                self.silent_for(now).as_secs_f64()
            );
        }
        let _ = write!(
            s,
            ", players list {}/{} {}",
            self.list_values.load(Relaxed),
            self.list_capacity.load(Relaxed),
            if self.list_in_sync.load(Relaxed) {
                "in sync"
            } else {
                "out of sync"
            }
        );
        s
    }

    /// The Prometheus families of the Agones integration.
    pub fn render(&self, out: &mut String) {
        let _ = writeln!(
            out,
            "# HELP engine_agones_state The GameServer state the Agones watch last reported (1 for the current one)."
        );
        let _ = writeln!(out, "# TYPE engine_agones_state gauge");
        let current = self.state();
        for (state, name) in GsState::ALL
            .iter()
            .copied()
            .chain([(GsState::Unknown, "Unknown")])
        {
            let _ = writeln!(
                out,
                "engine_agones_state{{state=\"{name}\"}} {}",
                u8::from(current == Some(state))
            );
        }
        let flag = |b: &AtomicBool| u64::from(b.load(Relaxed));
        let load = |a: &AtomicU64| a.load(Relaxed);
        for (name, kind, help, value) in [
            (
                "engine_agones_sidecar_up",
                "gauge",
                "1 while the Agones SDK sidecar answered within the health period.",
                flag(&self.up),
            ),
            (
                "engine_agones_healthy",
                "gauge",
                "1 while Health is being reported to Agones (tick loop and sidecar fine).",
                flag(&self.healthy),
            ),
            (
                "engine_agones_watch_messages_total",
                "counter",
                "GameServer updates received on the watch stream.",
                load(&self.watch_messages),
            ),
            (
                "engine_agones_watch_malformed_total",
                "counter",
                "Watch stream messages that could not be used (malformed JSON, wrong shape).",
                load(&self.watch_malformed),
            ),
            (
                "engine_agones_watch_reconnects_total",
                "counter",
                "Times the watch stream was opened again after it dropped or failed.",
                load(&self.watch_reconnects),
            ),
            (
                "engine_agones_requests_failed_total",
                "counter",
                "SDK requests that got no answer (sidecar unreachable, timeout).",
                load(&self.requests_failed),
            ),
            (
                "engine_agones_list_syncs_total",
                "counter",
                "Full re-syncs of the players list (at start and after a sidecar outage).",
                load(&self.list_syncs),
            ),
            (
                "engine_agones_players_listed",
                "gauge",
                "Player ids the server has put in the Agones players list.",
                load(&self.list_values),
            ),
            (
                "engine_agones_players_list_in_sync",
                "gauge",
                "1 while the Agones players list is known to match the server's players.",
                flag(&self.list_in_sync),
            ),
        ] {
            let _ = writeln!(out, "# HELP {name} {help}");
            let _ = writeln!(out, "# TYPE {name} {kind}");
            let _ = writeln!(out, "{name} {value}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_silence_and_exposition() {
        let link = AgonesLink::new(Duration::from_secs(1));
        assert_eq!(link.state(), None);
        assert_eq!(link.set_state(GsState::Ready), None);
        assert_eq!(link.set_state(GsState::Allocated), Some(GsState::Ready));
        assert_eq!(
            link.silent_for(Duration::from_secs(4)),
            Duration::from_secs(3)
        );
        link.answered(Duration::from_secs(3));
        link.answered(Duration::from_secs(2)); // late answers never move it back
        assert_eq!(
            link.silent_for(Duration::from_secs(4)),
            Duration::from_secs(1)
        );
        let mut text = String::new();
        link.render(&mut text);
        assert!(
            text.contains("engine_agones_state{state=\"Allocated\"} 1\n"),
            "{text}"
        );
        assert!(text.contains("engine_agones_state{state=\"Ready\"} 0\n"));
        assert!(text.contains("engine_agones_sidecar_up 1\n"));
        link.set_up(false);
        assert!(
            link.status_line(Duration::from_secs(9))
                .contains("UNREACHABLE for 6 s")
        );
        link.set_state(GsState::Unknown);
        assert_eq!(link.state(), Some(GsState::Unknown));
    }
}
