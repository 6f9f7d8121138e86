//! Fixed-timestep bookkeeping for the real-time loop: how many ticks are due, with a bounded
//! catch-up so a stall never turns into a death spiral, and tick-time statistics.
//!
//! Owns `FixedStep` and `TickStats`. Time is passed in (elapsed since start), so both are testable
//! without a clock; only the binary reads the clock.

use std::time::Duration;

/// Fixed-step accumulator.
#[derive(Debug, Clone)]
pub struct FixedStep {
    step: Duration,
    max_catch_up: u32,
    /// Ticks already handed out (or dropped) since the start.
    done: u64,
    dropped: u64,
}

impl FixedStep {
    pub fn new(step: Duration, max_catch_up: u32) -> Self {
        Self {
            step,
            max_catch_up: max_catch_up.max(1),
            done: 0,
            dropped: 0,
        }
    }

    /// Ticks to run now, given the time since the start. More than `max_catch_up` due ticks are
    /// not run: the excess is dropped (counted in `dropped`) and the schedule moves on.
    pub fn advance(&mut self, elapsed: Duration) -> u32 {
        let due_total = (elapsed.as_nanos() / self.step.as_nanos().max(1)) as u64;
        let due = due_total.saturating_sub(self.done);
        if due > self.max_catch_up as u64 {
            self.dropped += due - self.max_catch_up as u64;
            self.done = due_total;
            return self.max_catch_up;
        }
        self.done = due_total;
        due as u32
    }

    /// Time until the next tick is due.
    pub fn until_next(&self, elapsed: Duration) -> Duration {
        let next = self.step * (self.done + 1) as u32;
        next.saturating_sub(elapsed)
    }

    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    pub fn take_dropped(&mut self) -> u64 {
        std::mem::take(&mut self.dropped)
    }
}

/// Tick durations over a reporting window.
#[derive(Debug, Clone)]
pub struct TickStats {
    budget: Duration,
    window: Vec<u32>,
}

/// Percentiles of a window, microseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickSummary {
    pub ticks: usize,
    pub p50_us: u32,
    pub p99_us: u32,
    pub max_us: u32,
    /// Ticks that took longer than the tick period.
    pub over_budget: usize,
}

impl TickStats {
    pub fn new(budget: Duration) -> Self {
        Self {
            budget,
            window: Vec::new(),
        }
    }

    pub fn record(&mut self, took: Duration) {
        self.window
            .push(took.as_micros().min(u32::MAX as u128) as u32);
    }

    pub fn reset_window(&mut self) {
        self.window.clear();
    }

    pub fn summary(&self) -> TickSummary {
        let mut v = self.window.clone();
        v.sort_unstable();
        let pick = |q: f64| {
            if v.is_empty() {
                0
            } else {
                v[((v.len() - 1) as f64 * q).round() as usize]
            }
        };
        let budget = self.budget.as_micros() as u32;
        TickSummary {
            ticks: v.len(),
            p50_us: pick(0.5),
            p99_us: pick(0.99),
            max_us: v.last().copied().unwrap_or(0),
            over_budget: v.iter().filter(|&&t| t > budget).count(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_due_ticks_and_bounds_catch_up() {
        let step = Duration::from_millis(10);
        let mut f = FixedStep::new(step, 5);
        assert_eq!(f.advance(Duration::from_millis(9)), 0);
        assert_eq!(f.advance(Duration::from_millis(31)), 3);
        assert_eq!(
            f.until_next(Duration::from_millis(31)),
            Duration::from_millis(9)
        );
        // A one-second stall: only 5 ticks run, the other 92 are dropped, not queued.
        assert_eq!(f.advance(Duration::from_millis(1001)), 5);
        assert_eq!(f.dropped(), 92);
        assert_eq!(f.advance(Duration::from_millis(1011)), 1);
    }

    #[test]
    fn percentiles() {
        let mut s = TickStats::new(Duration::from_micros(100));
        for us in 1..=100 {
            s.record(Duration::from_micros(us));
        }
        s.record(Duration::from_micros(5000));
        let m = s.summary();
        assert_eq!(m.ticks, 101);
        assert_eq!(m.p50_us, 51);
        assert_eq!(m.max_us, 5000);
        assert_eq!(m.over_budget, 1);
    }
}
