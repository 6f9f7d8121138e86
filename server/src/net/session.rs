//! One client connection as a state machine: handshake → in game → closing → closed. Input
//! arrives through `handle_*` (stream bytes, datagrams, timeouts, the transport going away),
//! output leaves through `poll_*` (stream bytes to write, datagrams, the close to perform, the
//! next deadline, events for the host). Time is passed in; there are no sockets here, so the
//! whole life of a session is testable in memory.
//!
//! The session checks framing, decoding, `verify(phase)` and the protocol version; what a
//! message means for the game (admission, inputs, acks) is the host's business, reached
//! through `SessionEvent`s. Every dropped or rejected thing is counted in `SessionStats`.

use std::collections::VecDeque;
use std::time::Duration;

use engine_protocol::messages::{
    ClientDatagram, ClientMsg, DisconnectReason, FrameReader, MAX_CLIENT_MESSAGE,
    MAX_SERVER_MESSAGE, PROTOCOL_VERSION, Phase, ServerMsg, Welcome, encode_frame,
    peek_hello_version,
};

/// Timeouts of a session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionConfig {
    /// `Hello` must arrive (and be answered) within this.
    pub handshake_timeout: Duration,
    /// Close when nothing at all was heard for this long.
    pub idle_timeout: Duration,
    /// Send a keep-alive datagram when nothing was sent for this long.
    pub keep_alive: Duration,
    /// How long a closing session waits for its goodbye to be delivered.
    pub close_linger: Duration,
    /// Unwritten control-stream bytes beyond which the client is too slow and is dropped.
    pub max_stream_backlog: usize,
    /// Longest control-stream message accepted (payload bytes, at most `MAX_CLIENT_MESSAGE`).
    pub max_message: usize,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            handshake_timeout: Duration::from_secs(5),
            idle_timeout: Duration::from_secs(10),
            keep_alive: Duration::from_secs(1),
            close_linger: Duration::from_millis(500),
            max_stream_backlog: 1 << 20,
            max_message: MAX_CLIENT_MESSAGE,
        }
    }
}

/// What the host must decide or act on.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionEvent {
    /// A `Hello` (or, `spectate`, a `Spectate`) with our version: accept (`Session::accept`)
    /// or refuse (`Session::refuse`).
    JoinRequest { name: String, spectate: bool },
    /// A verified in-game datagram.
    Datagram(ClientDatagram),
    /// The session ended; the host removes the player. `by_peer` tells who ended it.
    Closed {
        reason: DisconnectReason,
        by_peer: bool,
    },
}

/// Counters of everything a session dropped or rejected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SessionStats {
    pub stream_bytes_in: u64,
    pub stream_bytes_out: u64,
    pub messages_in: u64,
    pub messages_out: u64,
    pub datagrams_in: u64,
    pub datagram_bytes_in: u64,
    pub datagrams_out: u64,
    pub datagram_bytes_out: u64,
    /// Datagrams that did not decode or were too large.
    pub datagrams_malformed: u64,
    /// Datagrams legal in no phase we were in (before the handshake, while closing).
    pub datagrams_wrong_phase: u64,
    /// Messages that failed `verify` (the session closes on the first one).
    pub messages_rejected: u64,
    /// Messages the host tried to send that were too large (a server bug; not sent).
    pub messages_unsendable: u64,
    /// Control-stream bytes that arrived after the session began closing (not buffered).
    pub stream_bytes_ignored: u64,
    pub keep_alives: u64,
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Handshake { since: Duration, asked: bool },
    InGame,
    Closing { since: Duration },
    Closed,
}

/// A client connection's protocol state.
#[derive(Debug)]
pub struct Session {
    state: State,
    config: SessionConfig,
    reader: FrameReader,
    stream_out: Vec<u8>,
    datagrams_out: VecDeque<Vec<u8>>,
    events: VecDeque<SessionEvent>,
    close: Option<DisconnectReason>,
    close_polled: bool,
    last_heard: Duration,
    last_sent: Duration,
    name: String,
    stats: SessionStats,
}

impl Session {
    pub fn new(now: Duration, config: SessionConfig) -> Self {
        Self {
            state: State::Handshake {
                since: now,
                asked: false,
            },
            config,
            reader: FrameReader::new(config.max_message.min(MAX_CLIENT_MESSAGE)),
            stream_out: Vec::new(),
            datagrams_out: VecDeque::new(),
            events: VecDeque::new(),
            close: None,
            close_polled: false,
            last_heard: now,
            last_sent: now,
            name: String::new(),
            stats: SessionStats::default(),
        }
    }

    pub fn phase(&self) -> Phase {
        match self.state {
            State::Handshake { .. } => Phase::Handshake,
            State::InGame => Phase::InGame,
            State::Closing { .. } | State::Closed => Phase::Closing,
        }
    }

    pub fn is_closed(&self) -> bool {
        self.state == State::Closed
    }

    /// The name the client gave in `Hello`.
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn stats(&self) -> SessionStats {
        self.stats
    }

    /// Why the session is closing or closed, if it is.
    pub fn close_reason(&self) -> Option<&DisconnectReason> {
        self.close.as_ref()
    }

    /// Bytes received on the client's control stream.
    pub fn handle_stream(&mut self, now: Duration, bytes: &[u8]) {
        self.stats.stream_bytes_in += bytes.len() as u64;
        if matches!(self.state, State::Closed | State::Closing { .. }) {
            // Nothing a closing client says matters; buffering it would let it grow the
            // reader without bound until the transport closes.
            self.stats.stream_bytes_ignored += bytes.len() as u64;
            return;
        }
        self.last_heard = now;
        self.reader.push(bytes);
        if let State::Handshake { asked: false, .. } = self.state
            && let Some(version) = peek_hello_version(self.reader.pending())
            && version != PROTOCOL_VERSION
        {
            return self.refuse(
                now,
                DisconnectReason::VersionMismatch {
                    server: PROTOCOL_VERSION,
                    client: version,
                },
            );
        }
        loop {
            if matches!(self.state, State::Closed | State::Closing { .. }) {
                return;
            }
            match self.reader.next_message::<ClientMsg>() {
                Ok(Some(msg)) => self.handle_message(now, msg),
                Ok(None) => return,
                Err(e) => {
                    self.stats.messages_rejected += 1;
                    return self.violation(now, format!("control stream: {e}"));
                }
            }
        }
    }

    fn handle_message(&mut self, now: Duration, msg: ClientMsg) {
        self.stats.messages_in += 1;
        let phase = match self.state {
            State::Handshake { asked: true, .. } => {
                // A second message before we answered the first: only Bye is legal.
                if !matches!(msg, ClientMsg::Bye { .. }) {
                    self.stats.messages_rejected += 1;
                    return self.violation(now, "message before the handshake answer".into());
                }
                Phase::Handshake
            }
            _ => self.phase(),
        };
        if let Err(e) = msg.verify(phase) {
            self.stats.messages_rejected += 1;
            return self.violation(now, e.to_string());
        }
        let spectate = matches!(msg, ClientMsg::Spectate { .. });
        match msg {
            ClientMsg::Hello { version, name } | ClientMsg::Spectate { version, name } => {
                if version != PROTOCOL_VERSION {
                    return self.refuse(
                        now,
                        DisconnectReason::VersionMismatch {
                            server: PROTOCOL_VERSION,
                            client: version,
                        },
                    );
                }
                if let State::Handshake { since, .. } = self.state {
                    self.state = State::Handshake { since, asked: true };
                }
                self.name = name.clone();
                self.events
                    .push_back(SessionEvent::JoinRequest { name, spectate });
            }
            ClientMsg::Bye { reason } => {
                self.state = State::Closed;
                self.close = Some(reason.clone());
                self.events.push_back(SessionEvent::Closed {
                    reason,
                    by_peer: true,
                });
            }
        }
    }

    /// A datagram from the client.
    pub fn handle_datagram(&mut self, now: Duration, bytes: &[u8]) {
        self.stats.datagrams_in += 1;
        self.stats.datagram_bytes_in += bytes.len() as u64;
        if self.state != State::InGame {
            self.stats.datagrams_wrong_phase += 1;
            return;
        }
        self.last_heard = now;
        match ClientDatagram::decode(bytes) {
            Ok(d) => match d.verify(Phase::InGame) {
                Ok(()) => self.events.push_back(SessionEvent::Datagram(d)),
                Err(_) => self.stats.datagrams_malformed += 1,
            },
            Err(_) => self.stats.datagrams_malformed += 1,
        }
    }

    /// The transport went away (connection lost or closed by the peer without a `Bye`).
    pub fn handle_transport_closed(&mut self, reason: DisconnectReason) {
        if self.state == State::Closed {
            return;
        }
        let by_peer = !matches!(self.state, State::Closing { .. });
        let reason = self.close.clone().filter(|_| !by_peer).unwrap_or(reason);
        self.state = State::Closed;
        self.close = Some(reason.clone());
        self.events
            .push_back(SessionEvent::Closed { reason, by_peer });
    }

    /// Deadlines: handshake timeout, idle timeout, keep-alive, close linger.
    pub fn handle_timeout(&mut self, now: Duration) {
        match self.state {
            State::Handshake { since, .. } if now >= since + self.config.handshake_timeout => {
                self.close(now, DisconnectReason::HandshakeTimeout);
            }
            State::InGame if now >= self.last_heard + self.config.idle_timeout => {
                self.close(now, DisconnectReason::IdleTimeout);
            }
            State::InGame if now >= self.last_sent + self.config.keep_alive => {
                self.stats.keep_alives += 1;
                // An empty pong: cheap, and the client treats it as "server alive".
                let pong = engine_protocol::messages::Pong {
                    nonce: 0,
                    client_time_us: 0,
                    server_tick: 0,
                    since_tick_us: 0,
                };
                self.send_datagram(now, pong.encode());
            }
            State::Closing { since } if now >= since + self.config.close_linger => {
                self.finish_close();
            }
            _ => {}
        }
        if self.state == State::InGame && self.stream_out.len() > self.config.max_stream_backlog {
            self.close(
                now,
                DisconnectReason::Kicked {
                    detail: "client does not read its control stream".into(),
                },
            );
        }
    }

    /// When `handle_timeout` next has something to do.
    pub fn poll_timeout(&self) -> Option<Duration> {
        match self.state {
            State::Handshake { since, .. } => Some(since + self.config.handshake_timeout),
            State::InGame => Some(
                (self.last_heard + self.config.idle_timeout)
                    .min(self.last_sent + self.config.keep_alive),
            ),
            State::Closing { since } => Some(since + self.config.close_linger),
            State::Closed => None,
        }
    }

    /// Accepts a pending join: sends `Welcome`, enters the game.
    pub fn accept(&mut self, now: Duration, welcome: Welcome) {
        if !matches!(self.state, State::Handshake { asked: true, .. }) {
            return;
        }
        self.state = State::InGame;
        self.write(now, &ServerMsg::Welcome(welcome));
    }

    /// Refuses a join (or ends the handshake): `Refused` then close with the same reason.
    pub fn refuse(&mut self, now: Duration, reason: DisconnectReason) {
        if !matches!(self.state, State::Handshake { .. }) {
            return self.close(now, reason);
        }
        self.write(
            now,
            &ServerMsg::Refused {
                reason: reason.clone(),
            },
        );
        self.begin_close(now, reason);
    }

    /// Ends the session: `Bye` with the reason, then the transport closes with it.
    pub fn close(&mut self, now: Duration, reason: DisconnectReason) {
        match self.state {
            State::Closing { .. } | State::Closed => {}
            State::Handshake { .. } => self.refuse(now, reason),
            State::InGame => {
                self.write(
                    now,
                    &ServerMsg::Bye {
                        reason: reason.clone(),
                    },
                );
                self.begin_close(now, reason);
            }
        }
    }

    fn violation(&mut self, now: Duration, detail: String) {
        self.close(now, DisconnectReason::ProtocolViolation { detail });
    }

    fn begin_close(&mut self, now: Duration, reason: DisconnectReason) {
        self.close = Some(reason);
        self.state = State::Closing { since: now };
    }

    fn finish_close(&mut self) {
        if self.state == State::Closed {
            return;
        }
        self.state = State::Closed;
        let reason = self
            .close
            .clone()
            .unwrap_or(DisconnectReason::ServerShutdown);
        self.events.push_back(SessionEvent::Closed {
            reason,
            by_peer: false,
        });
    }

    /// Queues a world message (spawn, despawn, event, match state) for an in-game client.
    /// Returns the bytes queued: 0 (counted) when the session is not in game or the message is
    /// too big.
    pub fn send(&mut self, now: Duration, msg: &ServerMsg) -> usize {
        if self.state != State::InGame {
            return 0;
        }
        self.write(now, msg)
    }

    fn write(&mut self, now: Duration, msg: &ServerMsg) -> usize {
        let before = self.stream_out.len();
        match encode_frame(msg, MAX_SERVER_MESSAGE, &mut self.stream_out) {
            Ok(()) => {
                let n = self.stream_out.len() - before;
                self.stats.messages_out += 1;
                self.stats.stream_bytes_out += n as u64;
                self.last_sent = now;
                n
            }
            Err(_) => {
                self.stats.messages_unsendable += 1;
                0
            }
        }
    }

    /// Queues `messages` stream frames encoded elsewhere (replication's `ClientOutput`) for an
    /// in-game client; `unsendable` messages were over the limit and left out.
    pub fn send_frames(&mut self, now: Duration, frames: &[u8], messages: u64, unsendable: u64) {
        if self.state != State::InGame {
            return;
        }
        self.stats.messages_unsendable += unsendable;
        if messages == 0 {
            return;
        }
        self.stream_out.extend_from_slice(frames);
        self.stats.messages_out += messages;
        self.stats.stream_bytes_out += frames.len() as u64;
        self.last_sent = now;
    }

    /// Queues a datagram (snapshot part or pong) for an in-game client.
    pub fn send_datagram(&mut self, now: Duration, bytes: Vec<u8>) {
        if self.state != State::InGame {
            return;
        }
        self.stats.datagrams_out += 1;
        self.stats.datagram_bytes_out += bytes.len() as u64;
        self.last_sent = now;
        self.datagrams_out.push_back(bytes);
    }

    /// Bytes queued for the control stream (all of them; the caller writes them in order).
    pub fn poll_stream(&mut self) -> Option<Vec<u8>> {
        (!self.stream_out.is_empty()).then(|| std::mem::take(&mut self.stream_out))
    }

    pub fn poll_datagram(&mut self) -> Option<Vec<u8>> {
        self.datagrams_out.pop_front()
    }

    pub fn poll_event(&mut self) -> Option<SessionEvent> {
        self.events.pop_front()
    }

    /// Once, when the session is closing: the reason to close the transport with (after the
    /// stream bytes polled so far are written).
    pub fn poll_close(&mut self) -> Option<DisconnectReason> {
        if self.close_polled || !matches!(self.state, State::Closing { .. } | State::Closed) {
            return None;
        }
        self.close_polled = true;
        self.close.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine_protocol::EntityId;
    use engine_protocol::messages::{FrameReader, MAX_CLIENT_DATAGRAM};

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    fn hello(version: u32) -> Vec<u8> {
        let mut b = Vec::new();
        let msg = ClientMsg::Hello {
            version,
            name: "tester".into(),
        };
        encode_frame(&msg, MAX_CLIENT_MESSAGE, &mut b).unwrap();
        b
    }

    fn welcome() -> Welcome {
        Welcome {
            version: PROTOCOL_VERSION,
            client: 1,
            player: EntityId::new(3, 0),
            tick_rate: 60,
            snapshot_rate: 30,
            tick: 10,
            map: "arena.glb".into(),
            map_digest: "00".into(),
            bounds_min: [-1.0; 3],
            bounds_max: [1.0; 3],
            max_input_rate: 120,
            movement: engine_sim::movement::params(&engine_sim::world::WorldConfig::default()),
        }
    }

    fn server_msgs(s: &mut Session) -> Vec<ServerMsg> {
        let mut r = FrameReader::new(MAX_SERVER_MESSAGE);
        if let Some(b) = s.poll_stream() {
            r.push(&b);
        }
        std::iter::from_fn(|| r.next_message().unwrap()).collect()
    }

    #[test]
    fn handshake_then_game_then_clean_close() {
        let mut s = Session::new(ms(0), SessionConfig::default());
        let bytes = hello(PROTOCOL_VERSION);
        // Split mid-frame: nothing happens until the frame is complete.
        s.handle_stream(ms(1), &bytes[..3]);
        assert_eq!(s.poll_event(), None);
        s.handle_stream(ms(2), &bytes[3..]);
        assert_eq!(
            s.poll_event(),
            Some(SessionEvent::JoinRequest {
                name: "tester".into(),
                spectate: false,
            })
        );
        s.accept(ms(3), welcome());
        assert_eq!(s.phase(), Phase::InGame);
        assert!(matches!(server_msgs(&mut s)[..], [ServerMsg::Welcome(_)]));
        let ack = ClientDatagram::Ack { tick: 5 }.encode().unwrap();
        s.handle_datagram(ms(4), &ack);
        assert_eq!(
            s.poll_event(),
            Some(SessionEvent::Datagram(ClientDatagram::Ack { tick: 5 }))
        );
        s.close(ms(5), DisconnectReason::ServerShutdown);
        assert_eq!(
            server_msgs(&mut s),
            vec![ServerMsg::Bye {
                reason: DisconnectReason::ServerShutdown
            }]
        );
        assert_eq!(s.poll_close(), Some(DisconnectReason::ServerShutdown));
        assert_eq!(s.poll_close(), None);
        s.handle_timeout(ms(2000));
        assert_eq!(
            s.poll_event(),
            Some(SessionEvent::Closed {
                reason: DisconnectReason::ServerShutdown,
                by_peer: false
            })
        );
        assert!(s.is_closed());
    }

    #[test]
    fn version_mismatch_is_refused_with_both_versions() {
        let mut s = Session::new(ms(0), SessionConfig::default());
        s.handle_stream(ms(1), &hello(PROTOCOL_VERSION + 1));
        let want = DisconnectReason::VersionMismatch {
            server: PROTOCOL_VERSION,
            client: PROTOCOL_VERSION + 1,
        };
        assert_eq!(
            server_msgs(&mut s),
            vec![ServerMsg::Refused {
                reason: want.clone()
            }]
        );
        assert_eq!(s.poll_close(), Some(want.clone()));
        assert!(want.to_string().contains("version"));
        assert_eq!(s.poll_event(), None, "no join request for a wrong version");
    }

    #[test]
    fn timeouts_keep_alive_and_idle() {
        let cfg = SessionConfig::default();
        let mut s = Session::new(ms(0), cfg);
        s.handle_timeout(cfg.handshake_timeout + ms(1));
        assert_eq!(s.poll_close(), Some(DisconnectReason::HandshakeTimeout));

        let mut s = Session::new(ms(0), cfg);
        s.handle_stream(ms(1), &hello(PROTOCOL_VERSION));
        s.poll_event();
        s.accept(ms(1), welcome());
        s.poll_stream();
        let t = s.poll_timeout().unwrap();
        assert_eq!(t, ms(1) + cfg.keep_alive);
        s.handle_timeout(t);
        assert_eq!(s.stats().keep_alives, 1);
        assert!(s.poll_datagram().is_some());
        s.handle_timeout(ms(1) + cfg.idle_timeout);
        assert_eq!(s.poll_close(), Some(DisconnectReason::IdleTimeout));
    }

    #[test]
    fn peer_garbage_closes_with_a_violation_and_bad_datagrams_are_counted() {
        let mut s = Session::new(ms(0), SessionConfig::default());
        s.handle_datagram(ms(0), &[1, 2, 3]);
        assert_eq!(s.stats().datagrams_wrong_phase, 1);
        s.handle_stream(ms(1), &hello(PROTOCOL_VERSION));
        s.poll_event();
        s.accept(ms(1), welcome());
        s.handle_datagram(ms(2), &[0xff; 7]);
        s.handle_datagram(ms(2), &vec![0; MAX_CLIENT_DATAGRAM + 1]);
        assert_eq!(s.stats().datagrams_malformed, 2);
        // A second Hello in game fails verify(InGame).
        s.handle_stream(ms(3), &hello(PROTOCOL_VERSION));
        assert!(matches!(
            s.poll_close(),
            Some(DisconnectReason::ProtocolViolation { .. })
        ));
        assert_eq!(s.stats().messages_rejected, 1);
    }

    #[test]
    fn client_bye_closes_by_peer() {
        let mut s = Session::new(ms(0), SessionConfig::default());
        s.handle_stream(ms(1), &hello(PROTOCOL_VERSION));
        s.poll_event();
        s.accept(ms(1), welcome());
        let mut b = Vec::new();
        let bye = ClientMsg::Bye {
            reason: DisconnectReason::ClientQuit,
        };
        encode_frame(&bye, MAX_CLIENT_MESSAGE, &mut b).unwrap();
        s.handle_stream(ms(2), &b);
        assert_eq!(
            s.poll_event(),
            Some(SessionEvent::Closed {
                reason: DisconnectReason::ClientQuit,
                by_peer: true
            })
        );
    }

    #[test]
    fn a_closing_session_buffers_nothing_more_and_long_frames_are_refused() {
        let mut s = Session::new(ms(0), SessionConfig::default());
        s.handle_stream(ms(1), &hello(PROTOCOL_VERSION));
        s.poll_event();
        s.accept(ms(1), welcome());
        // A second Hello is a violation: the session starts closing.
        s.handle_stream(ms(2), &hello(PROTOCOL_VERSION));
        assert_eq!(s.phase(), Phase::Closing);
        // Whatever follows is counted, not buffered (it used to grow the reader until the
        // transport closed).
        for _ in 0..100 {
            s.handle_stream(ms(3), &[0x55; 1024]);
        }
        assert_eq!(s.reader.pending().len(), 0);
        assert_eq!(s.stats().stream_bytes_ignored, 100 * 1024);

        // A configured message limit below the protocol's: a longer declared length closes.
        let config = SessionConfig {
            max_message: 64,
            ..SessionConfig::default()
        };
        let mut s = Session::new(ms(0), config);
        let mut frame = 65u32.to_le_bytes().to_vec();
        frame.extend([1; 65]);
        s.handle_stream(ms(1), &frame);
        assert!(matches!(
            s.poll_close(),
            Some(DisconnectReason::ProtocolViolation { detail }) if detail.contains("exceeds")
        ));
        assert_eq!(s.stats().messages_rejected, 1);
    }
}
