//! The shutdown countdown (SIGTERM, Ctrl-C, or `shutdown` on the console): announces the time
//! left to every client at a falling schedule (every 10 s, then 5, 3, 2, 1), can be cancelled,
//! and says when it is due. Pure: time is passed in.

use std::time::Duration;

/// Announcement points, seconds before the end (plus every multiple of 10 above them).
const MARKS: [u64; 5] = [5, 3, 2, 1, 0];

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Countdown {
    deadline: Duration,
    pub reason: String,
    /// Seconds-left value last announced.
    announced: Option<u64>,
}

impl Countdown {
    /// A countdown of `seconds` starting at `now`.
    pub fn new(now: Duration, seconds: u32, reason: impl Into<String>) -> Self {
        Self {
            deadline: now + Duration::from_secs(u64::from(seconds)),
            reason: reason.into(),
            announced: None,
        }
    }

    pub fn remaining(&self, now: Duration) -> Duration {
        self.deadline.saturating_sub(now)
    }

    pub fn due(&self, now: Duration) -> bool {
        now >= self.deadline
    }

    /// The message to broadcast now, if this is an announcement point not yet announced.
    pub fn poll(&mut self, now: Duration) -> Option<String> {
        let left = self.remaining(now);
        // Round up: 4.2 s left announces "5 s" until it drops to 4.
        let secs = left.as_secs() + u64::from(left.subsec_nanos() > 0);
        let mark = if self.announced.is_none() || (secs > 5 && secs.is_multiple_of(10)) {
            Some(secs)
        } else {
            MARKS.iter().copied().find(|&m| m == secs)
        };
        let mark = mark.filter(|&m| self.announced.is_none_or(|a| m < a))?;
        self.announced = Some(mark);
        Some(if mark == 0 {
            format!("server shutting down now: {}", self.reason)
        } else {
            format!("server shutting down in {mark} s: {}", self.reason)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn announces_on_a_falling_schedule_then_is_due() {
        let start = Duration::from_secs(100);
        let mut c = Countdown::new(start, 12, "maintenance");
        let mut said = Vec::new();
        let mut t = start;
        while !c.due(t) {
            if let Some(m) = c.poll(t) {
                said.push(m);
            }
            t += Duration::from_millis(100);
        }
        if let Some(m) = c.poll(t) {
            said.push(m);
        }
        let secs: Vec<&str> = said
            .iter()
            .map(|s| s.split(' ').nth(4).unwrap_or("now:"))
            .collect();
        assert_eq!(
            secs,
            ["12", "10", "5", "3", "2", "1", "maintenance"],
            "{said:?}"
        );
        assert!(said[0].ends_with("maintenance"));
        assert_eq!(
            Countdown::new(start, 0, "x").poll(start).unwrap(),
            "server shutting down now: x"
        );
    }
}
