//! The client's side of one connection as a state machine, without sockets: sends `Hello`,
//! takes `Welcome` / `Refused`, applies world messages (spawns, despawns, events, match state),
//! assembles snapshot datagrams into frames (acknowledging each complete one), holds back any
//! frame naming an entity whose spawn has not arrived yet, keeps the server clock and the
//! interpolation buffer, and sends inputs as datagrams carrying the last few frames.
//!
//! `handle_*` for input, `poll_*` for output, time passed in. Every rejected thing is counted in
//! `ClientStats`; peer bytes never panic.

use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

use engine_protocol::EntityId;
use engine_protocol::messages::{
    ClientCommand, ClientDatagram, ClientMsg, DespawnReason, DisconnectReason, EntityKind,
    FrameReader, GameEvent, INPUT_REDUNDANCY, InputFrame, InputPacket, MAX_CLIENT_MESSAGE,
    MAX_SERVER_MESSAGE, MatchInfo, ModelKind, OwnState, PROTOCOL_VERSION, Phase, PlayerStatus,
    ServerDatagram, ServerMsg, Welcome, encode_frame,
};
use engine_protocol::snapshot::{AssemblerStats, CodecConfig, Frame, FrameAssembler};
use glam::Vec3;

use super::clock::ServerClock;
use super::interp::{InterpConfig, InterpolatedEntity, Interpolator};

/// Client session settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionConfig {
    pub name: String,
    /// Protocol version claimed in `Hello` (`PROTOCOL_VERSION`; other values exist to test how
    /// servers treat old and new clients).
    pub version: u32,
    /// Input frames per datagram (the newest plus repeats).
    pub input_redundancy: usize,
    pub ping_interval: Duration,
    pub handshake_timeout: Duration,
    pub idle_timeout: Duration,
    /// Frames waiting for a spawn; beyond this the oldest is dropped.
    pub max_pending_frames: usize,
    pub interp: InterpConfig,
    /// Emit `ClientEvent::Frame` for every applied frame (bots and tests record them).
    pub emit_frames: bool,
    /// Join as a spectator (`Spectate` instead of `Hello`): no body; report the camera with
    /// `send_camera`.
    pub spectate: bool,
    /// Demo playback: the player sets the render tick (`entities_at`), so arriving data never
    /// retires entities by the clock's estimate.
    pub playback: bool,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            name: "player".into(),
            version: PROTOCOL_VERSION,
            input_redundancy: INPUT_REDUNDANCY,
            ping_interval: Duration::from_millis(500),
            handshake_timeout: Duration::from_secs(5),
            idle_timeout: Duration::from_secs(10),
            max_pending_frames: 16,
            interp: InterpConfig::default(),
            emit_frames: false,
            spectate: false,
            playback: false,
        }
    }
}

/// What happened, for the application.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientEvent {
    Joined(Welcome),
    Spawned {
        tick: u32,
        entity: EntityId,
        kind: EntityKind,
        model: ModelKind,
        name: String,
    },
    Despawned {
        tick: u32,
        entity: EntityId,
        reason: DespawnReason,
    },
    Game {
        tick: u32,
        event: GameEvent,
    },
    Match {
        tick: u32,
        info: MatchInfo,
    },
    /// A text message from the server (operator `say`, shutdown countdown).
    Notice {
        tick: u32,
        text: String,
    },
    /// The player's own health and ammunition changed.
    Status {
        tick: u32,
        status: PlayerStatus,
    },
    /// A frame entered the interpolation buffer (only with `emit_frames`).
    Frame(Frame),
    /// The session ended (refused, goodbye, timeout, transport loss).
    Closed {
        reason: DisconnectReason,
        by_peer: bool,
    },
}

/// Counters of what the client received, dropped and sent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ClientStats {
    pub messages: u64,
    /// Camera datagrams sent (spectators).
    pub cameras: u64,
    pub messages_rejected: u64,
    pub datagrams: u64,
    /// Datagrams with an unknown first byte or a bad pong.
    pub datagrams_malformed: u64,
    /// Datagrams that arrived before the welcome (or after the close): dropped.
    pub datagrams_out_of_phase: u64,
    /// Snapshot datagrams the assembler rejected (see `assembler` for the reasons).
    pub snapshot_errors: u64,
    pub frames_completed: u64,
    pub frames_applied: u64,
    /// Frames that had to wait for a spawn message.
    pub frames_held: u64,
    /// Held frames dropped (too many waiting).
    pub frames_dropped: u64,
    pub acks: u64,
    pub inputs: u64,
    pub pings: u64,
    pub pongs: u64,
    /// The player's own exact state (prediction): taken, and dropped (not finite, too many
    /// movers, another entity, or older than one already taken).
    pub own_states: u64,
    pub own_states_dropped: u64,
    pub assembler: AssemblerStats,
}

#[derive(Debug, Clone, PartialEq)]
struct Known {
    kind: EntityKind,
    model: ModelKind,
    name: String,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Handshake { since: Duration },
    InGame,
    Closed,
}

/// Fallback codec settings before the welcome names the real ones.
fn placeholder_codec() -> CodecConfig {
    CodecConfig::new(Vec3::splat(-1.0), Vec3::splat(1.0), 60)
}

#[derive(Debug)]
pub struct ClientSession {
    config: SessionConfig,
    state: State,
    reader: FrameReader,
    stream_out: Vec<u8>,
    datagrams_out: VecDeque<Vec<u8>>,
    events: VecDeque<ClientEvent>,
    close: Option<DisconnectReason>,
    close_polled: bool,
    welcome: Option<Welcome>,
    codec: CodecConfig,
    assembler: FrameAssembler,
    known: BTreeMap<EntityId, Known>,
    held: VecDeque<Frame>,
    clock: ServerClock,
    interp: Interpolator,
    match_info: Option<MatchInfo>,
    input_seq: u32,
    recent_inputs: VecDeque<InputFrame>,
    /// The newest own state not yet taken, and the tick of the newest ever taken.
    own: Option<OwnState>,
    own_tick: Option<u32>,
    last_heard: Duration,
    next_ping: Duration,
    nonce: u32,
    stats: ClientStats,
}

impl ClientSession {
    /// A new session; `Hello` is queued at once.
    pub fn new(now: Duration, config: SessionConfig) -> Self {
        let mut s = Self {
            interp: Interpolator::new(config.interp, 60),
            state: State::Handshake { since: now },
            reader: FrameReader::new(MAX_SERVER_MESSAGE),
            stream_out: Vec::new(),
            datagrams_out: VecDeque::new(),
            events: VecDeque::new(),
            close: None,
            close_polled: false,
            welcome: None,
            codec: placeholder_codec(),
            assembler: FrameAssembler::new(32),
            known: BTreeMap::new(),
            held: VecDeque::new(),
            clock: ServerClock::new(60),
            match_info: None,
            input_seq: 0,
            recent_inputs: VecDeque::new(),
            own: None,
            own_tick: None,
            last_heard: now,
            next_ping: now,
            nonce: 0,
            stats: ClientStats::default(),
            config,
        };
        let (version, name) = (s.config.version, s.config.name.clone());
        let hello = if s.config.spectate {
            ClientMsg::Spectate { version, name }
        } else {
            ClientMsg::Hello { version, name }
        };
        let _ = encode_frame(&hello, MAX_CLIENT_MESSAGE, &mut s.stream_out);
        s
    }

    pub fn phase(&self) -> Phase {
        match self.state {
            State::Handshake { .. } => Phase::Handshake,
            State::InGame => Phase::InGame,
            State::Closed => Phase::Closing,
        }
    }

    pub fn is_closed(&self) -> bool {
        self.state == State::Closed
    }

    pub fn welcome(&self) -> Option<&Welcome> {
        self.welcome.as_ref()
    }

    /// The entity this client controls.
    pub fn player(&self) -> Option<EntityId> {
        self.welcome.as_ref().map(|w| w.player)
    }

    pub fn close_reason(&self) -> Option<&DisconnectReason> {
        self.close.as_ref()
    }

    pub fn stats(&self) -> ClientStats {
        ClientStats {
            assembler: self.assembler.stats(),
            ..self.stats
        }
    }

    pub fn clock(&self) -> &ServerClock {
        &self.clock
    }

    pub fn codec(&self) -> &CodecConfig {
        &self.codec
    }

    pub fn match_info(&self) -> Option<&MatchInfo> {
        self.match_info.as_ref()
    }

    /// Entities the server told us about, with their kind, model and name.
    pub fn known(&self) -> impl Iterator<Item = (EntityId, EntityKind, ModelKind, &str)> {
        self.known
            .iter()
            .map(|(&id, k)| (id, k.kind, k.model, k.name.as_str()))
    }

    /// Entities in the interpolation buffer (known ones, and despawned ones the render tick
    /// has not passed yet).
    pub fn tracked(&self) -> usize {
        self.interp.len()
    }

    /// The newest complete frame (decoded, possibly not yet applied).
    pub fn latest_frame(&self) -> Option<&Frame> {
        self.assembler.latest()
    }

    fn snapshot_interval_s(&self) -> f64 {
        let rate = self.welcome.as_ref().map_or(30, |w| w.snapshot_rate).max(1);
        1.0 / rate as f64
    }

    /// Interpolation delay: 2 × snapshot interval + p95 arrival jitter, at most 3 intervals.
    pub fn interpolation_delay(&self) -> Duration {
        let interval = self.snapshot_interval_s();
        let d = 2.0 * interval + self.clock.jitter_p95().as_secs_f64();
        Duration::from_secs_f64(d.min(3.0 * interval))
    }

    /// The tick being drawn at `now` (fractional), once snapshots arrive.
    pub fn render_tick(&self, now: Duration) -> Option<f64> {
        let delay = self.interpolation_delay().as_secs_f64() * self.clock.tick_rate();
        self.clock.data_tick(now).map(|t| t - delay)
    }

    /// Every entity as it should be drawn at `now`; the tick drawn (none before snapshots).
    pub fn entities(&mut self, now: Duration, out: &mut Vec<InterpolatedEntity>) -> Option<f64> {
        out.clear();
        let rt = self.render_tick(now)?;
        self.interp.retire(rt);
        self.interp.sample_all(rt, out);
        Some(rt)
    }

    /// Every entity as it was at `render_tick` (demo playback, which sets the tick itself).
    pub fn entities_at(&mut self, render_tick: f64, out: &mut Vec<InterpolatedEntity>) {
        out.clear();
        self.interp.retire(render_tick);
        self.interp.sample_all(render_tick, out);
    }

    /// One entity as it was at `render_tick`.
    pub fn entity_at(&self, render_tick: f64, id: EntityId) -> Option<InterpolatedEntity> {
        self.interp.sample(id, render_tick)
    }

    /// One entity as drawn at `now`.
    pub fn entity(&self, now: Duration, id: EntityId) -> Option<InterpolatedEntity> {
        self.interp.sample(id, self.render_tick(now)?)
    }

    /// Bytes from the server's control stream.
    pub fn handle_stream(&mut self, now: Duration, bytes: &[u8]) {
        if self.state == State::Closed {
            return;
        }
        self.last_heard = now;
        self.reader.push(bytes);
        loop {
            if self.state == State::Closed {
                return;
            }
            match self.reader.next_message::<ServerMsg>() {
                Ok(Some(m)) => self.handle_message(now, m),
                Ok(None) => return,
                Err(e) => {
                    self.stats.messages_rejected += 1;
                    return self.fail(format!("server control stream: {e}"));
                }
            }
        }
    }

    fn fail(&mut self, detail: String) {
        self.close_with(DisconnectReason::ProtocolViolation { detail }, false, true);
    }

    fn close_with(&mut self, reason: DisconnectReason, by_peer: bool, say_bye: bool) {
        if self.state == State::Closed {
            return;
        }
        if say_bye {
            let bye = ClientMsg::Bye {
                reason: reason.clone(),
            };
            let _ = encode_frame(&bye, MAX_CLIENT_MESSAGE, &mut self.stream_out);
        }
        self.state = State::Closed;
        self.close = Some(reason.clone());
        self.events
            .push_back(ClientEvent::Closed { reason, by_peer });
    }

    fn handle_message(&mut self, now: Duration, m: ServerMsg) {
        self.stats.messages += 1;
        if let Err(e) = m.verify(self.phase()) {
            self.stats.messages_rejected += 1;
            return self.fail(e.to_string());
        }
        match m {
            ServerMsg::Welcome(w) => {
                self.codec = CodecConfig::new(
                    Vec3::from_array(w.bounds_min),
                    Vec3::from_array(w.bounds_max),
                    w.tick_rate,
                );
                self.clock = ServerClock::new(w.tick_rate);
                self.interp = Interpolator::new(self.config.interp, w.tick_rate);
                self.state = State::InGame;
                self.next_ping = now;
                self.welcome = Some(w.clone());
                self.events.push_back(ClientEvent::Joined(w));
            }
            ServerMsg::Refused { reason } | ServerMsg::Bye { reason } => {
                self.close_with(reason, true, false);
            }
            ServerMsg::Spawn {
                tick,
                entity,
                kind,
                model,
                name,
            } => {
                self.interp.spawn(entity, kind, model);
                self.known.insert(
                    entity,
                    Known {
                        kind,
                        model,
                        name: name.clone(),
                    },
                );
                self.events.push_back(ClientEvent::Spawned {
                    tick,
                    entity,
                    kind,
                    model,
                    name,
                });
                self.release_held();
            }
            ServerMsg::Despawn {
                tick,
                entity,
                reason,
            } => {
                self.known.remove(&entity);
                self.interp.despawn(entity, tick);
                self.events.push_back(ClientEvent::Despawned {
                    tick,
                    entity,
                    reason,
                });
            }
            ServerMsg::Event { tick, event } => {
                self.events.push_back(ClientEvent::Game { tick, event });
            }
            ServerMsg::Match { tick, info } => {
                self.match_info = Some(info.clone());
                self.events.push_back(ClientEvent::Match { tick, info });
            }
            ServerMsg::Notice { tick, text } => {
                self.events.push_back(ClientEvent::Notice { tick, text });
            }
            ServerMsg::Status { tick, status } => {
                self.events.push_back(ClientEvent::Status { tick, status });
            }
        }
    }

    /// Whether every entity of `frame` has been spawned (known or still retiring).
    fn spawned(&self, frame: &Frame) -> bool {
        frame
            .entities
            .iter()
            .all(|e| self.known.contains_key(&e.id) || self.interp.contains(e.id))
    }

    fn apply(&mut self, frame: Frame) {
        self.interp.push_frame(&frame);
        self.stats.frames_applied += 1;
        if self.config.emit_frames {
            self.events.push_back(ClientEvent::Frame(frame));
        }
    }

    fn release_held(&mut self) {
        while let Some(f) = self.held.front() {
            if !self.spawned(f) {
                return;
            }
            if let Some(f) = self.held.pop_front() {
                self.apply(f);
            }
        }
    }

    /// A datagram from the server.
    pub fn handle_datagram(&mut self, now: Duration, bytes: &[u8]) {
        self.stats.datagrams += 1;
        if self.state != State::InGame {
            self.stats.datagrams_out_of_phase += 1;
            return;
        }
        self.last_heard = now;
        match ServerDatagram::decode(bytes) {
            Ok(ServerDatagram::Pong(p)) => {
                self.stats.pongs += 1;
                self.clock.on_pong(now, &p);
            }
            Ok(ServerDatagram::Snapshot(d)) => {
                let frame = match self.assembler.push(&self.codec, d) {
                    Ok(Some(f)) => f.clone(),
                    Ok(None) => return,
                    Err(_) => {
                        self.stats.snapshot_errors += 1;
                        return;
                    }
                };
                self.stats.frames_completed += 1;
                self.clock.on_snapshot(now, frame.tick);
                // Acknowledge at once: the server may delta against it even before we apply it.
                if let Ok(ack) = (ClientDatagram::Ack { tick: frame.tick }).encode() {
                    self.stats.acks += 1;
                    self.datagrams_out.push_back(ack);
                }
                if self.held.is_empty() && self.spawned(&frame) {
                    self.apply(frame);
                } else {
                    self.stats.frames_held += 1;
                    self.held.push_back(frame);
                    if self.held.len() > self.config.max_pending_frames {
                        self.held.pop_front();
                        self.stats.frames_dropped += 1;
                    }
                    self.release_held();
                }
                // Forget despawned entities the render tick has passed here too, not only when
                // the view is drawn: a headless client never calls `entities`, and the sample
                // buffers of every projectile it saw would pile up.
                if !self.config.playback
                    && let Some(rt) = self.render_tick(now)
                {
                    self.interp.retire(rt);
                }
            }
            Ok(ServerDatagram::Own(own)) => {
                let newer = self
                    .own_tick
                    .is_none_or(|t| own.tick.wrapping_sub(t) as i32 > 0);
                if own.verify().is_ok() && Some(own.entity) == self.player() && newer {
                    self.stats.own_states += 1;
                    self.own_tick = Some(own.tick);
                    self.own = Some(*own);
                } else {
                    self.stats.own_states_dropped += 1;
                }
            }
            Err(_) => self.stats.datagrams_malformed += 1,
        }
    }

    /// The newest own state of the player since the last call (older ones are superseded).
    pub fn take_own_state(&mut self) -> Option<OwnState> {
        self.own.take()
    }

    /// Deadlines: handshake and idle timeouts, pings.
    pub fn handle_timeout(&mut self, now: Duration) {
        match self.state {
            State::Handshake { since } if now >= since + self.config.handshake_timeout => {
                self.close_with(DisconnectReason::HandshakeTimeout, false, true);
            }
            State::InGame if now >= self.last_heard + self.config.idle_timeout => {
                self.close_with(DisconnectReason::IdleTimeout, false, true);
            }
            State::InGame if now >= self.next_ping => {
                self.nonce = self.nonce.wrapping_add(1);
                let ping = ClientDatagram::Ping {
                    nonce: self.nonce,
                    client_time_us: now.as_micros().max(1) as u64,
                };
                if let Ok(b) = ping.encode() {
                    self.stats.pings += 1;
                    self.datagrams_out.push_back(b);
                }
                self.next_ping = now + self.config.ping_interval;
            }
            _ => {}
        }
    }

    pub fn poll_timeout(&self) -> Option<Duration> {
        match self.state {
            State::Handshake { since } => Some(since + self.config.handshake_timeout),
            State::InGame => Some((self.last_heard + self.config.idle_timeout).min(self.next_ping)),
            State::Closed => None,
        }
    }

    /// The transport went away.
    pub fn handle_transport_closed(&mut self, reason: DisconnectReason) {
        self.close_with(reason, true, false);
    }

    /// Sends one input frame (call once per server tick: the server applies one frame per
    /// tick) stamped with the tick drawn at `now`; the datagram also repeats the last few
    /// frames. Returns the frame's sequence number (`None` when not in game).
    pub fn send_input(&mut self, now: Duration, commands: &[ClientCommand]) -> Option<u32> {
        if self.state != State::InGame {
            return None;
        }
        let n = commands
            .len()
            .min(engine_protocol::messages::MAX_COMMANDS_PER_FRAME);
        self.input_seq = self.input_seq.wrapping_add(1);
        let render = self.render_tick(now).unwrap_or(0.0);
        self.recent_inputs
            .push_front(InputFrame::new(commands[..n].to_vec(), render));
        let keep = self
            .config
            .input_redundancy
            .clamp(1, engine_protocol::messages::MAX_INPUT_FRAMES);
        self.recent_inputs.truncate(keep);
        let mut frames: Vec<InputFrame> = self.recent_inputs.iter().cloned().collect();
        while !frames.is_empty() {
            let d = ClientDatagram::Input(InputPacket {
                seq: self.input_seq,
                frames: frames.clone(),
            });
            if let Ok(b) = d.encode() {
                self.stats.inputs += 1;
                self.datagrams_out.push_back(b);
                return Some(self.input_seq);
            }
            frames.pop();
        }
        Some(self.input_seq)
    }

    /// A spectator's camera (the centre of what the server sends it); call once per tick or
    /// so. Nothing when not in game, not spectating or not finite.
    pub fn send_camera(&mut self, position: Vec3) {
        if self.state != State::InGame || !self.config.spectate || !position.is_finite() {
            return;
        }
        let d = ClientDatagram::Camera {
            position: position.to_array(),
        };
        if let Ok(b) = d.encode() {
            self.stats.cameras += 1;
            self.datagrams_out.push_back(b);
        }
    }

    /// Whether this session joined as a spectator.
    pub fn spectating(&self) -> bool {
        self.config.spectate
    }

    /// Sequence number of the last input frame sent.
    pub fn input_seq(&self) -> u32 {
        self.input_seq
    }

    /// Leaves: `Bye` with the reason, then the transport should close.
    pub fn close(&mut self, reason: DisconnectReason) {
        self.close_with(reason, false, true);
    }

    pub fn poll_stream(&mut self) -> Option<Vec<u8>> {
        (!self.stream_out.is_empty()).then(|| std::mem::take(&mut self.stream_out))
    }

    pub fn poll_datagram(&mut self) -> Option<Vec<u8>> {
        self.datagrams_out.pop_front()
    }

    pub fn poll_event(&mut self) -> Option<ClientEvent> {
        self.events.pop_front()
    }

    /// Once, after the session ended: the reason to close the transport with.
    pub fn poll_close(&mut self) -> Option<DisconnectReason> {
        if self.close_polled || self.state != State::Closed {
            return None;
        }
        self.close_polled = true;
        self.close.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine_protocol::snapshot::{EntityState, SnapshotEncoder};
    use glam::Quat;

    fn state(id: EntityId, x: f32) -> EntityState {
        EntityState {
            id,
            position: Vec3::new(x, 1.0, 0.0),
            rotation: Quat::IDENTITY,
            velocity: Vec3::ZERO,
            animation: 0,
            animation_start: 0,
        }
    }

    fn stream(s: &mut ClientSession, now: Duration, msg: &ServerMsg) {
        let mut bytes = Vec::new();
        encode_frame(msg, MAX_SERVER_MESSAGE, &mut bytes).unwrap();
        s.handle_stream(now, &bytes);
    }

    /// A headless session (nobody calls `entities`) still forgets despawned entities once the
    /// render tick passes their despawn: a long run full of short-lived projectiles keeps a
    /// bounded interpolation buffer.
    #[test]
    fn despawned_entities_are_retired_without_drawing() {
        let player = EntityId::new(1, 0);
        let welcome = Welcome {
            version: PROTOCOL_VERSION,
            client: 1,
            player,
            tick_rate: 60,
            snapshot_rate: 30,
            tick: 0,
            map: "arena".into(),
            map_digest: String::new(),
            bounds_min: [-64.0; 3],
            bounds_max: [64.0; 3],
            max_input_rate: 120,
            movement: engine_sim::movement::params(&engine_sim::world::WorldConfig::default()),
        };
        let codec = CodecConfig::new(
            Vec3::from_array(welcome.bounds_min),
            Vec3::from_array(welcome.bounds_max),
            60,
        );
        let mut s = ClientSession::new(Duration::ZERO, SessionConfig::default());
        stream(&mut s, Duration::ZERO, &ServerMsg::Welcome(welcome));
        let spawn = |tick, entity, kind, model| ServerMsg::Spawn {
            tick,
            entity,
            kind,
            model,
            name: String::new(),
        };
        stream(
            &mut s,
            Duration::ZERO,
            &spawn(0, player, EntityKind::Player, ModelKind::Player),
        );
        let mut encoder = SnapshotEncoder::new();
        let mut out = Vec::new();
        let mut most = 0;
        // 300 projectiles, one after another, each alive for 8 ticks: spawned, in three
        // snapshots, removed.
        for k in 0..300u32 {
            let shot = EntityId::new(2, k);
            let first = k * 12;
            let now = |tick: u32| Duration::from_secs_f64(f64::from(tick) / 60.0);
            stream(
                &mut s,
                now(first),
                &spawn(first, shot, EntityKind::Projectile, ModelKind::Projectile),
            );
            for step in 0..6 {
                let tick = first + 2 * step;
                let mut entities = vec![state(player, 0.0)];
                if step < 4 {
                    entities.push(state(shot, step as f32));
                }
                if step == 4 {
                    let despawn = ServerMsg::Despawn {
                        tick,
                        entity: shot,
                        reason: DespawnReason::Removed,
                    };
                    stream(&mut s, now(tick), &despawn);
                }
                out.clear();
                encoder
                    .encode(&codec, &Frame { tick, entities }, None, 1200, &mut out)
                    .unwrap();
                for d in &out {
                    s.handle_datagram(now(tick), d);
                }
                most = most.max(s.tracked());
            }
        }
        assert_eq!(s.stats().frames_applied, 1800);
        // The player and at most the current and the previous projectile.
        assert!(most <= 3, "{most} entities tracked at once");
        assert!(s.tracked() <= 2, "{} entities tracked", s.tracked());
        let end = Duration::from_secs_f64(3600.0 / 60.0);
        assert!(s.entity(end, player).is_some());
    }
}
