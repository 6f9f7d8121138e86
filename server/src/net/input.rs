//! Validation of one client's input datagrams before anything reaches the simulation: the
//! datagram rate (at most `rate_factor` × the tick rate, excess dropped and counted), the
//! sequence window (each frame applied at most once, frames too old dropped), and the values
//! (finite, clamped). Clients send intents — move, look, jump, fire, use, respawn — never
//! positions, so the worst a client can do is what a player could do.
//!
//! The frames then go to the simulation one per tick, oldest first (a jitter buffer): one input
//! frame is one tick of the player, exactly as the client's predictor steps it. A backlog
//! beyond `max_backlog` frames is caught up by applying the excess in one tick; a tick with no
//! frame steps the player on its held intent (counted as starved).
//!
//! Deterministic: time is passed in. Output is the sim's `Command`s in sequence order, each
//! frame led by `Command::View` (the tick the client was showing, for lag compensation).

use std::collections::BTreeMap;
use std::time::Duration;

use engine_protocol::messages::{ClientCommand, InputPacket};

use engine_sim::command::{Command, ViewTime};
use engine_sim::world::input::sanitize;

/// Limits for one client.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputLimits {
    pub tick_rate: u32,
    /// Datagrams (and new frames) per second allowed, as a multiple of the tick rate.
    pub rate_factor: f64,
    /// Burst allowance, seconds' worth of the allowed rate.
    pub burst_s: f64,
    /// Frames older than the newest seen by more than this are dropped as stale.
    pub seq_window: u32,
    /// Frames queued but not yet applied; beyond this the oldest are dropped.
    pub max_queued: usize,
    /// Frames the jitter buffer may hold after a tick; more are applied at once to catch up.
    pub max_backlog: usize,
}

impl InputLimits {
    pub fn new(tick_rate: u32) -> Self {
        Self {
            tick_rate,
            rate_factor: 2.0,
            burst_s: 0.25,
            seq_window: 64,
            max_queued: 2 * tick_rate.max(1) as usize,
            // 100 ms of frames, at least 3.
            max_backlog: (tick_rate as usize).div_ceil(10).max(3),
        }
    }

    /// Most input datagrams per second (announced in `Welcome`).
    pub fn max_rate(&self) -> u32 {
        (self.tick_rate as f64 * self.rate_factor).round() as u32
    }
}

/// What the validator dropped, clamped or applied.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputStats {
    pub datagrams: u64,
    /// Datagrams over the rate limit (dropped unread).
    pub rate_limited: u64,
    /// New frames over the frame rate limit.
    pub frames_rate_limited: u64,
    /// Frames accepted (each sequence number once).
    pub frames_accepted: u64,
    /// Repeats of frames already accepted (the redundancy working as intended).
    pub frames_duplicate: u64,
    /// Frames older than the sequence window.
    pub frames_stale: u64,
    /// Frames dropped because the queue was full.
    pub frames_overflow: u64,
    /// Sequence numbers skipped (frames never received, even through the repeats).
    pub frames_missing: u64,
    /// Frames that arrived after a newer one had been applied (dropped: their intent is stale).
    pub frames_late: u64,
    /// Frames applied in a tick besides its own, to bring the backlog down to `max_backlog`.
    pub frames_caught_up: u64,
    /// Ticks the player was stepped with no frame to apply (after its first).
    pub ticks_starved: u64,
    pub commands: u64,
    pub commands_non_finite: u64,
    pub commands_clamped: u64,
}

/// One client's input pipeline.
#[derive(Debug, Clone)]
pub struct InputValidator {
    limits: InputLimits,
    tokens: f64,
    frame_tokens: f64,
    refilled_at: Option<Duration>,
    /// Newest sequence number accepted.
    newest: Option<u32>,
    /// Bit i set: `newest - i` was accepted (i < 64).
    seen: u64,
    /// Accepted frames waiting for the next tick, by sequence number.
    queue: BTreeMap<u32, Vec<Command>>,
    /// Highest sequence number handed to the simulation.
    applied: Option<u32>,
    /// Ticks since `applied` was applied with nothing newer to apply.
    age: u16,
    stats: InputStats,
}

impl InputValidator {
    pub fn new(limits: InputLimits) -> Self {
        let burst = limits.max_rate() as f64 * limits.burst_s;
        Self {
            limits,
            tokens: burst.max(4.0),
            frame_tokens: burst.max(4.0) + limits.seq_window as f64,
            refilled_at: None,
            newest: None,
            seen: 0,
            queue: BTreeMap::new(),
            applied: None,
            age: 0,
            stats: InputStats::default(),
        }
    }

    pub fn stats(&self) -> InputStats {
        self.stats
    }

    fn refill(&mut self, now: Duration) {
        let rate = self.limits.max_rate() as f64;
        let cap = (rate * self.limits.burst_s).max(4.0);
        if let Some(at) = self.refilled_at {
            let dt = now.saturating_sub(at).as_secs_f64();
            self.tokens = (self.tokens + dt * rate).min(cap);
            self.frame_tokens =
                (self.frame_tokens + dt * rate).min(cap + self.limits.seq_window as f64);
        }
        self.refilled_at = Some(now);
    }

    /// Takes one input datagram.
    pub fn handle_packet(&mut self, now: Duration, packet: &InputPacket) {
        self.stats.datagrams += 1;
        self.refill(now);
        if self.tokens < 1.0 {
            self.stats.rate_limited += 1;
            return;
        }
        self.tokens -= 1.0;
        // Oldest first, so an in-order stream is accepted in order.
        for (i, frame) in packet.frames.iter().enumerate().rev() {
            let seq = packet.seq.wrapping_sub(i as u32);
            if !self.mark_seen(seq) {
                continue;
            }
            if self.applied.is_some_and(|a| !is_newer(seq, a)) {
                self.stats.frames_late += 1;
                continue;
            }
            if self.frame_tokens < 1.0 {
                self.stats.frames_rate_limited += 1;
                continue;
            }
            self.frame_tokens -= 1.0;
            let view = Command::View(ViewTime {
                tick: frame.render_tick,
                frac: frame.render_frac,
            });
            let commands = std::iter::once(view)
                .chain(frame.commands.iter().filter_map(|c| self.validate(*c)))
                .collect();
            self.stats.frames_accepted += 1;
            self.queue.insert(seq, commands);
            if self.queue.len() > self.limits.max_queued
                && let Some((&oldest, _)) = self.queue.iter().next()
            {
                self.queue.remove(&oldest);
                self.stats.frames_overflow += 1;
            }
        }
    }

    /// Records `seq` as seen; false if it is a duplicate or too old.
    fn mark_seen(&mut self, seq: u32) -> bool {
        let Some(newest) = self.newest else {
            self.newest = Some(seq);
            self.seen = 1;
            return true;
        };
        if is_newer(seq, newest) {
            let ahead = seq.wrapping_sub(newest);
            if ahead > 1 {
                // Gaps may still be filled by later repeats; counted when they fall out.
                self.stats.frames_missing += self.unseen_dropping_out(ahead);
            }
            self.seen = if ahead >= 64 { 0 } else { self.seen << ahead };
            self.seen |= 1;
            self.newest = Some(seq);
            return true;
        }
        let behind = newest.wrapping_sub(seq);
        if behind >= self.limits.seq_window.min(64) {
            self.stats.frames_stale += 1;
            return false;
        }
        let bit = 1u64 << behind;
        if self.seen & bit != 0 {
            self.stats.frames_duplicate += 1;
            return false;
        }
        self.seen |= bit;
        true
    }

    /// Unseen sequence numbers that shifting the window by `ahead` pushes out (or skips).
    fn unseen_dropping_out(&self, ahead: u32) -> u64 {
        let window = self.limits.seq_window.min(64);
        if ahead >= window {
            let missing_in_window = (0..window).filter(|i| self.seen & (1 << i) == 0).count();
            return missing_in_window as u64 + (ahead - window) as u64;
        }
        ((window - ahead)..window)
            .filter(|i| self.seen & (1 << i) == 0)
            .count() as u64
    }

    fn validate(&mut self, c: ClientCommand) -> Option<Command> {
        self.stats.commands += 1;
        match sanitize(c) {
            Ok((command, clamped)) => {
                if clamped {
                    self.stats.commands_clamped += 1;
                }
                Some(command)
            }
            Err(_) => {
                self.stats.commands_non_finite += 1;
                None
            }
        }
    }

    /// This tick's frame: the oldest queued one (frames in between that never arrived are
    /// skipped), plus the oldest of a backlog beyond `max_backlog`, each frame's commands in
    /// order with its sequence number. Returns how many frames it applied (0: the player is
    /// stepped on its held intent).
    pub fn drain(&mut self, mut f: impl FnMut(u32, Command)) -> usize {
        let mut applied = 0;
        while let Some(seq) = self.oldest_queued() {
            let Some(commands) = self.queue.remove(&seq) else {
                break;
            };
            self.applied = Some(seq);
            for c in commands {
                f(seq, c);
            }
            applied += 1;
            if self.queue.len() <= self.limits.max_backlog {
                break;
            }
            self.stats.frames_caught_up += 1;
        }
        if applied > 0 {
            self.age = 0;
        } else if self.applied.is_some() {
            self.age = self.age.saturating_add(1);
            self.stats.ticks_starved += 1;
        }
        applied
    }

    /// The queued frame that comes first in serial order (the queue spans less than the
    /// window, so this is wrap-around safe).
    fn oldest_queued(&self) -> Option<u32> {
        let newest = self.newest?;
        self.queue
            .keys()
            .copied()
            .max_by_key(|&s| newest.wrapping_sub(s))
    }

    /// Frames waiting for later ticks.
    pub fn backlog(&self) -> usize {
        self.queue.len()
    }

    /// Ticks since the last applied frame was applied with no newer one to apply (0: this tick
    /// applied one).
    pub fn age(&self) -> u16 {
        self.age
    }

    /// Highest sequence number applied so far.
    pub fn applied(&self) -> Option<u32> {
        self.applied
    }
}

/// Serial-number comparison (RFC 1982 style): is `a` after `b`?
fn is_newer(a: u32, b: u32) -> bool {
    a != b && a.wrapping_sub(b) < (1 << 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine_protocol::messages::InputFrame;

    fn packet(seq: u32, n: usize) -> InputPacket {
        InputPacket {
            seq,
            frames: (0..n)
                .map(|i| InputFrame {
                    commands: vec![ClientCommand::Move {
                        forward: (seq - i as u32) as f32,
                        strafe: 0.0,
                        run: false,
                    }],
                    ..Default::default()
                })
                .collect(),
        }
    }

    /// Sequence numbers of the frames applied over the next `ticks` ticks.
    fn drained(v: &mut InputValidator, ticks: usize) -> Vec<u32> {
        let mut seqs = Vec::new();
        for _ in 0..ticks {
            v.drain(|s, c| {
                if !matches!(c, Command::View(_)) {
                    seqs.push(s)
                }
            });
        }
        seqs
    }

    #[test]
    fn repeats_fill_losses_and_apply_each_frame_once() {
        let mut v = InputValidator::new(InputLimits::new(60));
        let t = |i: u64| Duration::from_millis(i * 16);
        v.handle_packet(t(1), &packet(1, 1));
        // 2 and 3 lost; 4 carries 1..=4.
        v.handle_packet(t(4), &packet(4, 4));
        v.handle_packet(t(5), &packet(5, 4));
        assert_eq!(drained(&mut v, 1), vec![1], "one frame per tick");
        assert_eq!(drained(&mut v, 5), vec![2, 3, 4, 5]);
        assert_eq!((v.age(), v.stats().ticks_starved), (1, 1));
        assert_eq!(v.stats().frames_duplicate, 4);
        assert_eq!(v.stats().frames_missing, 0);
        // Reordered: 7 arrives before 6.
        v.handle_packet(t(7), &packet(7, 1));
        v.handle_packet(t(7), &packet(6, 1));
        assert_eq!(drained(&mut v, 2), vec![6, 7]);
        assert_eq!((v.applied(), v.age()), (Some(7), 0));
        // A frame older than one applied is late: dropped, not applied out of order.
        v.handle_packet(t(8), &packet(9, 1));
        assert_eq!(drained(&mut v, 1), vec![9]);
        v.handle_packet(t(8), &packet(8, 1));
        assert_eq!(drained(&mut v, 1), Vec::<u32>::new());
        assert_eq!(v.stats().frames_late, 1);
    }

    #[test]
    fn rate_limit_drops_and_counts_the_excess() {
        let limits = InputLimits::new(60);
        let mut v = InputValidator::new(limits);
        // 1000 datagrams in the same instant: only the burst passes.
        for s in 0..1000 {
            v.handle_packet(Duration::ZERO, &packet(s + 1, 1));
        }
        let burst = (limits.max_rate() as f64 * limits.burst_s) as u64;
        assert_eq!(v.stats().rate_limited, 1000 - burst);
        // One second later at twice the tick rate: all pass.
        let mut v = InputValidator::new(limits);
        for s in 0..240u64 {
            v.handle_packet(
                Duration::from_micros(s * 1_000_000 / 120),
                &packet(s as u32 + 1, 1),
            );
        }
        assert_eq!(v.stats().rate_limited, 0);
    }

    #[test]
    fn values_are_checked_and_clamped() {
        let mut v = InputValidator::new(InputLimits::new(60));
        let p = InputPacket {
            seq: 1,
            frames: vec![InputFrame {
                commands: vec![
                    ClientCommand::Move {
                        forward: f32::NAN,
                        strafe: 0.0,
                        run: false,
                    },
                    ClientCommand::Move {
                        forward: 50.0,
                        strafe: -3.0,
                        run: true,
                    },
                    ClientCommand::Look {
                        yaw: 7.0,
                        pitch: 4.0,
                    },
                    ClientCommand::Look {
                        yaw: f32::INFINITY,
                        pitch: 0.0,
                    },
                ],
                ..Default::default()
            }],
        };
        v.handle_packet(Duration::ZERO, &p);
        let mut got = Vec::new();
        v.drain(|_, c| got.push(c));
        assert_eq!(
            got.remove(0),
            Command::View(ViewTime { tick: 0, frac: 0 }),
            "each frame starts with its view time"
        );
        assert_eq!(got.len(), 2);
        assert_eq!(
            got[0],
            Command::Move {
                forward: 1.0,
                strafe: -1.0,
                run: true
            }
        );
        let Command::Look { yaw, pitch } = got[1] else {
            panic!("{got:?}")
        };
        assert!((yaw - (7.0 - std::f32::consts::TAU)).abs() < 1e-5);
        assert_eq!(pitch, std::f32::consts::FRAC_PI_2);
        let s = v.stats();
        assert_eq!((s.commands_non_finite, s.commands_clamped), (2, 2));
    }

    #[test]
    fn stale_and_skipped_frames_are_counted() {
        let mut v = InputValidator::new(InputLimits::new(60));
        v.handle_packet(Duration::ZERO, &packet(100, 1));
        v.handle_packet(Duration::ZERO, &packet(300, 1));
        assert_eq!(v.stats().frames_missing, 199);
        v.handle_packet(Duration::ZERO, &packet(101, 1));
        assert_eq!(v.stats().frames_stale, 1);
        assert_eq!(drained(&mut v, 2), vec![100, 300]);
    }
}
