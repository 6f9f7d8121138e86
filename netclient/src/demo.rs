//! Demo playback without rendering: a parsed demo (`engine_protocol::demo`) fed, record by
//! record, into the same [`ClientSession`] a live game uses — its control-stream parser, frame
//! assembler, held frames and interpolation buffer — while the player, not a server clock,
//! decides the tick being shown. Pause, speed (0.25× to 4×), seeking to any tick (from the
//! keyframe at or before it, played forward), stepping by keyframes.
//!
//! Deterministic: time is passed in (`advance`); seeking to a tick gives the same entities as
//! playing to it from the start.

use std::collections::VecDeque;
use std::time::Duration;

use engine_protocol::EntityId;
use engine_protocol::demo::{Demo, DemoHeader, DemoRecord, NOBODY};
use engine_protocol::messages::{MAX_SERVER_MESSAGE, ServerMsg, encode_frame};

use crate::net::interp::InterpolatedEntity;
use crate::net::session::{ClientEvent, ClientSession, SessionConfig};

/// Session events kept for `poll_event`; older ones are dropped when nobody asks.
const MAX_EVENTS: usize = 4096;

/// Slowest and fastest playback.
pub const MIN_SPEED: f64 = 0.25;
pub const MAX_SPEED: f64 = 4.0;

/// Why a demo cannot be played at all.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlayError {
    #[error("the demo has no records (nothing was recorded, or its first record is damaged)")]
    Empty,
    #[error("the demo has no keyframe to start from")]
    NoKeyframe,
    #[error(
        "the demo was recorded with protocol version {found}; this client plays version {expected}"
    )]
    Version { found: u32, expected: u32 },
    #[error("the demo's header does not describe a playable world: {0}")]
    BadHeader(String),
}

/// A demo being played.
#[derive(Debug)]
pub struct DemoPlayer {
    demo: Demo,
    session: ClientSession,
    /// The next record to feed.
    next: usize,
    /// The tick shown (fractional between snapshots).
    tick: f64,
    speed: f64,
    paused: bool,
    /// Records fed ahead of the shown tick, in ticks (one snapshot interval: interpolation
    /// needs the snapshot after the tick shown).
    lead: f64,
    tick_rate: f64,
    events: VecDeque<ClientEvent>,
}

impl DemoPlayer {
    /// Starts at the first record, paused at neither end: playing at 1×.
    pub fn new(demo: Demo) -> Result<Self, PlayError> {
        let w = &demo.header.welcome;
        if w.version != engine_protocol::messages::PROTOCOL_VERSION {
            return Err(PlayError::Version {
                found: w.version,
                expected: engine_protocol::messages::PROTOCOL_VERSION,
            });
        }
        ServerMsg::Welcome(w.clone())
            .verify(engine_protocol::messages::Phase::Handshake)
            .map_err(|e| PlayError::BadHeader(e.to_string()))?;
        let first = demo.records.first().ok_or(PlayError::Empty)?.tick;
        if demo.keyframe_for(first).is_none() {
            return Err(PlayError::NoKeyframe);
        }
        let tick_rate = f64::from(w.tick_rate.max(1));
        let lead = f64::from(w.tick_rate.max(1)) / f64::from(w.snapshot_rate.max(1));
        let mut p = Self {
            session: ClientSession::new(Duration::ZERO, Self::config()),
            demo,
            next: 0,
            tick: f64::from(first),
            speed: 1.0,
            paused: false,
            lead,
            tick_rate,
            events: VecDeque::new(),
        };
        p.restart_at(f64::from(first));
        Ok(p)
    }

    fn config() -> SessionConfig {
        SessionConfig {
            name: "demo".into(),
            playback: true,
            // Playback never waits on a spawn that is not coming: the stream is complete.
            max_pending_frames: 64,
            ..SessionConfig::default()
        }
    }

    pub fn header(&self) -> &DemoHeader {
        &self.demo.header
    }

    pub fn demo(&self) -> &Demo {
        &self.demo
    }

    /// The session the records are fed to (known entities and names, the match state).
    pub fn session(&self) -> &ClientSession {
        &self.session
    }

    /// The body the demo is about, if one is marked.
    pub fn marked(&self) -> Option<EntityId> {
        self.demo.header.marked.filter(|&m| m != NOBODY)
    }

    /// The first and last recorded ticks.
    pub fn span(&self) -> (u32, u32) {
        self.demo.span().unwrap_or((0, 0))
    }

    /// The tick shown.
    pub fn tick(&self) -> f64 {
        self.tick
    }

    pub fn speed(&self) -> f64 {
        self.speed
    }

    pub fn paused(&self) -> bool {
        self.paused
    }

    /// Whether playback has reached the last record.
    pub fn at_end(&self) -> bool {
        self.tick >= f64::from(self.span().1)
    }

    pub fn set_paused(&mut self, paused: bool) {
        self.paused = paused;
    }

    /// Playback speed, clamped to 0.25×–4× (a non-finite value is ignored).
    pub fn set_speed(&mut self, speed: f64) {
        if speed.is_finite() {
            self.speed = speed.clamp(MIN_SPEED, MAX_SPEED);
        }
    }

    /// Moves the shown tick on by `dt` of wall time at the current speed (nothing while
    /// paused), stopping at the last record.
    pub fn advance(&mut self, dt: Duration) {
        if self.paused {
            return;
        }
        let to = self.tick + dt.as_secs_f64() * self.tick_rate * self.speed;
        self.play_to(to);
    }

    /// Shows `tick` (clamped to the recording): forward within a keyframe interval plays on,
    /// anything else restarts from the keyframe at or before it.
    pub fn seek(&mut self, tick: f64) {
        if !tick.is_finite() {
            return;
        }
        let (first, last) = self.span();
        let tick = tick.clamp(f64::from(first), f64::from(last));
        let far = f64::from(self.demo.header.keyframe_every.max(1));
        if tick < self.tick || tick - self.tick > far {
            self.restart_at(tick);
        } else {
            self.play_to(tick);
        }
    }

    /// Seeks by `seconds` (negative: back).
    pub fn skip(&mut self, seconds: f64) {
        self.seek(self.tick + seconds * self.tick_rate);
    }

    /// Seeks to the next (`forward`) or previous keyframe.
    pub fn seek_keyframe(&mut self, forward: bool) {
        let now = self.tick;
        let ticks: Vec<u32> = self
            .demo
            .keyframes()
            .map(|i| self.demo.records[i].tick)
            .collect();
        let target = if forward {
            ticks.iter().copied().find(|&t| f64::from(t) > now + 0.5)
        } else {
            ticks
                .iter()
                .rev()
                .copied()
                .find(|&t| f64::from(t) < now - 0.5)
        };
        if let Some(t) = target {
            self.restart_at(f64::from(t));
        }
    }

    /// Every entity as it was at the shown tick.
    pub fn entities(&mut self, out: &mut Vec<InterpolatedEntity>) {
        self.session.entities_at(self.tick, out);
    }

    /// One entity as it was at the shown tick.
    pub fn entity(&self, id: EntityId) -> Option<InterpolatedEntity> {
        self.session.entity_at(self.tick, id)
    }

    /// Session events (spawns, game events, the match) as the records are fed.
    pub fn poll_event(&mut self) -> Option<ClientEvent> {
        self.events.pop_front()
    }

    /// A fresh session fed from the keyframe at or before `tick`, then played to `tick`.
    fn restart_at(&mut self, tick: f64) {
        let t = tick.max(0.0).min(f64::from(u32::MAX)) as u32;
        let Some(k) = self.demo.keyframe_for(t) else {
            return;
        };
        self.session = ClientSession::new(Duration::ZERO, Self::config());
        let mut welcome = Vec::new();
        let msg = ServerMsg::Welcome(self.demo.header.welcome.clone());
        if encode_frame(&msg, MAX_SERVER_MESSAGE, &mut welcome).is_ok() {
            self.session.handle_stream(Duration::ZERO, &welcome);
        }
        let start = self.demo.records[k].tick;
        let now = self.time_of(start);
        self.session
            .handle_stream(now, &self.demo.records[k].catalog);
        self.events.clear();
        self.feed(k, now);
        self.next = k + 1;
        self.tick = f64::from(start);
        self.play_to(tick);
    }

    /// Feeds every record up to `tick` plus the lead and shows `tick` (at most the last).
    fn play_to(&mut self, tick: f64) {
        let last = f64::from(self.span().1);
        self.tick = tick.min(last).max(self.tick);
        while let Some(r) = self.demo.records.get(self.next) {
            if f64::from(r.tick) > self.tick + self.lead {
                break;
            }
            let now = self.time_of(r.tick);
            self.feed(self.next, now);
            self.next += 1;
        }
    }

    fn time_of(&self, tick: u32) -> Duration {
        Duration::from_secs_f64(f64::from(tick) / self.tick_rate)
    }

    /// Feeds record `index` as if it arrived at `now`; drains what the session would send
    /// (acks: there is no server) and keeps its events.
    fn feed(&mut self, index: usize, now: Duration) {
        let record: &DemoRecord = &self.demo.records[index];
        self.session.handle_stream(now, &record.stream);
        for d in &record.datagrams {
            self.session.handle_datagram(now, d);
        }
        while self.session.poll_datagram().is_some() {}
        while self.session.poll_stream().is_some() {}
        while let Some(e) = self.session.poll_event() {
            if self.events.len() == MAX_EVENTS {
                self.events.pop_front();
            }
            self.events.push_back(e);
        }
    }
}
