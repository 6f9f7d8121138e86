//! Clock sync: the client's estimate of the server's tick, from snapshot arrivals and ping/pong
//! round trips, and the arrival jitter the interpolation delay adapts to.
//!
//! Snapshot arrivals give, for each complete frame, `tick − arrival × rate`; the largest value
//! over a two-second window belongs to the least-delayed arrival, so `data_tick(now)` is the
//! tick the freshest data would have if it travelled at the best latency seen. How much later
//! than that each frame arrived is the jitter sample. Pongs give the round-trip time, and with
//! it `server_tick(now)`, the server's tick right now. The estimate slews smoothly and snaps
//! only on a large error. Time is passed in.

use std::collections::VecDeque;
use std::time::Duration;

use engine_protocol::messages::Pong;

/// Samples kept for the jitter percentile.
const JITTER_SAMPLES: usize = 64;
/// Window of arrivals the best-latency offset is taken over.
const WINDOW: Duration = Duration::from_secs(2);

#[derive(Debug, Clone)]
pub struct ServerClock {
    rate: f64,
    /// `data_tick(now) = now_s × rate + offset`.
    offset: Option<f64>,
    arrivals: VecDeque<(Duration, f64)>,
    jitter: VecDeque<f64>,
    /// Smoothed round trip.
    rtt: Option<Duration>,
    /// One-way latency in ticks estimated from pongs (`server_tick − data_tick`).
    lead: f64,
}

impl ServerClock {
    pub fn new(tick_rate: u32) -> Self {
        Self {
            rate: tick_rate.max(1) as f64,
            offset: None,
            arrivals: VecDeque::new(),
            jitter: VecDeque::new(),
            rtt: None,
            lead: 0.0,
        }
    }

    pub fn tick_rate(&self) -> f64 {
        self.rate
    }

    /// Whether any snapshot arrived yet.
    pub fn is_synced(&self) -> bool {
        self.offset.is_some()
    }

    /// A complete snapshot of `tick` arrived at `now`.
    pub fn on_snapshot(&mut self, now: Duration, tick: u32) {
        let raw = tick as f64 - now.as_secs_f64() * self.rate;
        while self
            .arrivals
            .front()
            .is_some_and(|&(t, _)| t + WINDOW < now)
        {
            self.arrivals.pop_front();
        }
        self.arrivals.push_back((now, raw));
        let best = self
            .arrivals
            .iter()
            .map(|&(_, r)| r)
            .fold(f64::NEG_INFINITY, f64::max);
        let offset = match self.offset {
            // Large error (first sample, a server restart, a long stall): snap.
            None => best,
            Some(o) if (best - o).abs() > 0.25 * self.rate => best,
            // Otherwise slew: a tenth of the error per snapshot.
            Some(o) => o + (best - o) * 0.1,
        };
        self.offset = Some(offset);
        self.jitter.push_back(((best - raw) / self.rate).max(0.0));
        if self.jitter.len() > JITTER_SAMPLES {
            self.jitter.pop_front();
        }
    }

    /// A pong arrived at `now`.
    pub fn on_pong(&mut self, now: Duration, pong: &Pong) {
        let sent = Duration::from_micros(pong.client_time_us);
        if pong.client_time_us == 0 || sent > now {
            return;
        }
        let rtt = now - sent;
        self.rtt = Some(match self.rtt {
            None => rtt,
            Some(s) => s.mul_f64(0.875) + rtt.mul_f64(0.125),
        });
        if let Some(data) = self.data_tick(now) {
            let at_server = pong.server_tick as f64
                + pong.since_tick_us as f64 * 1e-6 * self.rate
                + rtt.as_secs_f64() * 0.5 * self.rate;
            let lead = (at_server - data).max(0.0);
            self.lead = if self.lead == 0.0 {
                lead
            } else {
                self.lead * 0.9 + lead * 0.1
            };
        }
    }

    /// The tick of the freshest data at best latency, fractional.
    pub fn data_tick(&self, now: Duration) -> Option<f64> {
        self.offset.map(|o| now.as_secs_f64() * self.rate + o)
    }

    /// The server's current tick, fractional (data tick plus one-way latency).
    pub fn server_tick(&self, now: Duration) -> Option<f64> {
        self.data_tick(now).map(|d| d + self.lead)
    }

    /// Smoothed round-trip time from pongs.
    pub fn rtt(&self) -> Option<Duration> {
        self.rtt
    }

    /// 95th percentile of how late snapshots arrive relative to the best latency.
    pub fn jitter_p95(&self) -> Duration {
        if self.jitter.is_empty() {
            return Duration::ZERO;
        }
        let mut v: Vec<f64> = self.jitter.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        let i = ((v.len() - 1) as f64 * 0.95).round() as usize;
        Duration::from_secs_f64(v[i].clamp(0.0, 10.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_the_best_latency_and_measures_jitter() {
        let mut c = ServerClock::new(60);
        // Snapshots every 2 ticks (30 Hz), sent at tick/60 s, arriving after 20 ms plus a
        // jitter of 0 or 15 ms alternately.
        for k in 0..120u32 {
            let tick = 100 + 2 * k;
            let sent = tick as f64 / 60.0 - 100.0 / 60.0;
            let jitter = if k % 2 == 0 { 0.0 } else { 0.015 };
            let now = Duration::from_secs_f64(sent + 0.020 + jitter);
            c.on_snapshot(now, tick);
        }
        // At the arrival time of an on-time frame, the data tick is that frame's tick.
        let now = Duration::from_secs_f64((338.0 - 100.0) / 60.0 + 0.020);
        let d = c.data_tick(now).unwrap();
        assert!((d - 338.0).abs() < 0.05, "{d}");
        let j = c.jitter_p95().as_secs_f64();
        assert!((j - 0.015).abs() < 0.002, "{j}");
    }

    #[test]
    fn pong_adds_the_one_way_latency() {
        let mut c = ServerClock::new(60);
        // Data arrives 50 ms after it is made: one-way 50 ms; RTT 100 ms.
        for k in 0..30u32 {
            let tick = 2 * k;
            c.on_snapshot(Duration::from_secs_f64(tick as f64 / 60.0 + 0.05), tick);
        }
        let sent = Duration::from_millis(1000);
        let now = Duration::from_millis(1100);
        // Clocks aligned: the ping reaches the server at 1.05 s = tick 63.
        c.on_pong(
            now,
            &Pong {
                nonce: 1,
                client_time_us: sent.as_micros() as u64,
                server_tick: 63,
                since_tick_us: 0,
            },
        );
        // The freshest data at 1.1 s was made at 1.05 s; the server itself is at tick 66.
        assert!((c.data_tick(now).unwrap() - 63.0).abs() < 0.05);
        let s = c.server_tick(now).unwrap();
        assert!((s - 66.0).abs() < 0.1, "{s}");
        assert_eq!(c.rtt(), Some(Duration::from_millis(100)));
    }
}
