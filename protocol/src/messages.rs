//! Control messages of the wire protocol: ALPN and version, one message enum per direction on
//! the reliable control stream (`ClientMsg`, `ServerMsg`) and on datagrams (`ClientDatagram`,
//! server datagrams tagged by `ServerDatagramKind`), each with a `verify(phase)` check, postcard
//! encoding with length-prefixed framing for streams, typed decode errors and the size limits.
//!
//! No I/O and no game rules: this names what may be said, the server decides what it means.
//! `PROTOCOL.md` next to this crate is the prose specification. Decoding never panics on peer
//! bytes: every failure is a `DecodeError`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::EntityId;

/// TLS ALPN identifier. It never changes between versions, so a version mismatch is reported
/// in-band with a clear reason instead of as an opaque TLS alert.
pub const ALPN: &[u8] = b"deferred-engine";
/// Version of everything in this crate that goes on the wire (messages and snapshot codec).
pub const PROTOCOL_VERSION: u32 = 4;
/// Longest `ServerMsg::Notice` text, bytes.
pub const MAX_NOTICE_LEN: usize = 512;
/// Default UDP port of the dedicated server.
pub const DEFAULT_PORT: u16 = 4433;

/// Largest framed message a client may send on the control stream (payload bytes).
pub const MAX_CLIENT_MESSAGE: usize = 1024;
/// Largest framed message the server sends on the control stream (payload bytes).
pub const MAX_SERVER_MESSAGE: usize = 16 * 1024;
/// Largest datagram a client may send.
pub const MAX_CLIENT_DATAGRAM: usize = 512;
/// Most input frames one input datagram carries (the newest plus the ones before it).
pub const MAX_INPUT_FRAMES: usize = 8;
/// Input frames a client repeats by default (one lost datagram loses nothing, three in a row
/// lose nothing either).
pub const INPUT_REDUNDANCY: usize = 4;
/// Most commands in one input frame.
pub const MAX_COMMANDS_PER_FRAME: usize = 8;
/// Longest player name (bytes of UTF-8).
pub const MAX_NAME_LEN: usize = 32;
/// Longest entity name the server sends in a spawn (bytes of UTF-8).
pub const MAX_ENTITY_NAME_LEN: usize = 64;
/// Most scoreboard rows in one match-state message.
pub const MAX_SCORE_ROWS: usize = 256;
/// Bytes of the length prefix in front of every stream message.
pub const FRAME_PREFIX: usize = 4;

/// Where a connection is in its life; decides which messages are legal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Phase {
    /// Transport up, `Hello` / `Welcome` not yet exchanged.
    Handshake,
    /// Joined: inputs, acks, snapshots and world messages flow.
    InGame,
    /// One side said goodbye; only `Bye` is still legal.
    Closing,
}

/// Why a connection ended or was refused. Sent in `Bye` / `Refused` and as the QUIC application
/// close code (`code()`) with `to_string()` as the close reason, so even a peer that cannot
/// decode our messages can show it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum DisconnectReason {
    /// The player quit.
    ClientQuit,
    /// The server is shutting down (restart: reconnecting later may work).
    ServerShutdown,
    /// Every player slot is taken.
    ServerFull { max_clients: u32 },
    /// The two sides speak different protocol versions.
    VersionMismatch { server: u32, client: u32 },
    /// Nothing was heard for the idle timeout.
    IdleTimeout,
    /// The handshake was not completed in time.
    HandshakeTimeout,
    /// The peer sent something malformed or illegal in its phase.
    ProtocolViolation { detail: String },
    /// An operator removed the client.
    Kicked { detail: String },
    /// The server switched to another map: reconnect to play on it (clients do so on their own).
    MapChange { map: String },
}

impl DisconnectReason {
    /// QUIC application error code for this reason (0 is a normal close).
    pub fn code(&self) -> u32 {
        match self {
            DisconnectReason::ClientQuit => 0,
            DisconnectReason::ServerShutdown => 1,
            DisconnectReason::ServerFull { .. } => 2,
            DisconnectReason::VersionMismatch { .. } => 3,
            DisconnectReason::IdleTimeout => 4,
            DisconnectReason::HandshakeTimeout => 5,
            DisconnectReason::ProtocolViolation { .. } => 6,
            DisconnectReason::Kicked { .. } => 7,
            DisconnectReason::MapChange { .. } => 8,
        }
    }

    /// Should a client try again later on its own?
    pub fn retryable(&self) -> bool {
        matches!(
            self,
            DisconnectReason::ServerShutdown
                | DisconnectReason::ServerFull { .. }
                | DisconnectReason::IdleTimeout
                | DisconnectReason::HandshakeTimeout
                | DisconnectReason::MapChange { .. }
        )
    }

    /// Best-effort reconstruction from a QUIC close (code + reason text) when no `Bye` arrived.
    pub fn from_close(code: u64, reason: &str) -> Self {
        match code {
            0 => DisconnectReason::ClientQuit,
            1 => DisconnectReason::ServerShutdown,
            2 => DisconnectReason::ServerFull { max_clients: 0 },
            3 => DisconnectReason::VersionMismatch {
                server: 0,
                client: PROTOCOL_VERSION,
            },
            4 => DisconnectReason::IdleTimeout,
            5 => DisconnectReason::HandshakeTimeout,
            7 => DisconnectReason::Kicked {
                detail: reason.to_string(),
            },
            8 => DisconnectReason::MapChange {
                map: reason.to_string(),
            },
            _ => DisconnectReason::ProtocolViolation {
                detail: reason.to_string(),
            },
        }
    }
}

impl std::fmt::Display for DisconnectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DisconnectReason::ClientQuit => write!(f, "client quit"),
            DisconnectReason::ServerShutdown => write!(f, "server shutting down"),
            DisconnectReason::ServerFull { max_clients } => {
                write!(f, "server full ({max_clients} players); try again later")
            }
            DisconnectReason::VersionMismatch { server, client } => write!(
                f,
                "protocol version mismatch: server speaks version {server}, client version \
                 {client}; use a client and server built from the same release"
            ),
            DisconnectReason::IdleTimeout => write!(f, "nothing heard from the peer: timed out"),
            DisconnectReason::HandshakeTimeout => write!(f, "handshake not completed in time"),
            DisconnectReason::ProtocolViolation { detail } => {
                write!(f, "protocol violation: {detail}")
            }
            DisconnectReason::Kicked { detail } => write!(f, "kicked: {detail}"),
            DisconnectReason::MapChange { map } => {
                write!(f, "server changed map to {map}; reconnect to play on it")
            }
        }
    }
}

/// A message in the wrong phase or with out-of-range contents.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum VerifyError {
    #[error("{message} is not allowed in phase {phase:?}")]
    WrongPhase { message: &'static str, phase: Phase },
    #[error("{what} is {len}, the limit is {max}")]
    TooLong {
        what: &'static str,
        len: usize,
        max: usize,
    },
    #[error("{0}")]
    Invalid(&'static str),
}

/// A decode failure; never a panic.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    #[error("message of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: usize, max: usize },
    #[error("empty message")]
    Empty,
    #[error("malformed message: {0}")]
    Malformed(String),
    #[error("{0} unread bytes after the message")]
    Trailing(usize),
    #[error("unknown server datagram kind {0}")]
    UnknownDatagramKind(u8),
}

impl From<postcard::Error> for DecodeError {
    fn from(e: postcard::Error) -> Self {
        DecodeError::Malformed(e.to_string())
    }
}

/// An encode failure (a message over its limit: a bug on the sending side, reported, not sent).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EncodeError {
    #[error("message of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: usize, max: usize },
    #[error("cannot encode: {0}")]
    Serialize(String),
}

impl From<postcard::Error> for EncodeError {
    fn from(e: postcard::Error) -> Self {
        EncodeError::Serialize(e.to_string())
    }
}

/// A command a client may send for the entity it controls. Mirrors the server's logic
/// `Command` without the server-internal variants (damage, elevator calls): those cannot even be
/// expressed by a client.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ClientCommand {
    /// Movement intent in [−1, 1] along the heading and to the right; `run` picks run speed.
    Move {
        forward: f32,
        strafe: f32,
        run: bool,
    },
    /// Absolute look angles, radians.
    Look {
        yaw: f32,
        pitch: f32,
    },
    Jump,
    Fire,
    Use,
    Respawn,
}

/// The commands of one client tick. The server applies one frame per tick, in sequence order
/// (version 4), so a client predicting one tick per frame steps exactly as the server does.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InputFrame {
    pub commands: Vec<ClientCommand>,
    /// The tick the client was showing (its interpolated render time) when it sampled this
    /// frame: whole ticks, then 1/256ths. The server resolves this frame's hitscan shots against
    /// the world as it was then (lag compensation, capped). Added in version 4.
    pub render_tick: u32,
    pub render_frac: u8,
}

impl InputFrame {
    /// A frame of `commands` sampled while showing tick `render_tick + render_frac / 256`.
    pub fn new(commands: Vec<ClientCommand>, render_time_ticks: f64) -> Self {
        let t = if render_time_ticks.is_finite() {
            render_time_ticks.clamp(0.0, u32::MAX as f64)
        } else {
            0.0
        };
        let whole = t.floor();
        Self {
            commands,
            render_tick: whole as u32,
            render_frac: ((t - whole) * 256.0).floor().clamp(0.0, 255.0) as u8,
        }
    }

    /// The render time in ticks.
    pub fn render_time(&self) -> f64 {
        self.render_tick as f64 + self.render_frac as f64 / 256.0
    }
}

/// One input datagram: frames `seq, seq-1, ...` (newest first). The server applies each sequence
/// number at most once, so repeats cost bandwidth, never double moves.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InputPacket {
    /// Sequence number of `frames[0]`; frame `i` has sequence `seq - i`.
    pub seq: u32,
    pub frames: Vec<InputFrame>,
}

/// Messages a client sends on its control stream.
///
/// Compatibility: `Hello` is variant 0 and its first field is the version, in every version of
/// the protocol (see `peek_hello_version`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ClientMsg {
    Hello { version: u32, name: String },
    Bye { reason: DisconnectReason },
}

impl ClientMsg {
    pub fn verify(&self, phase: Phase) -> Result<(), VerifyError> {
        match self {
            ClientMsg::Hello { name, .. } => {
                if phase != Phase::Handshake {
                    return Err(VerifyError::WrongPhase {
                        message: "Hello",
                        phase,
                    });
                }
                check_name(name, "player name", MAX_NAME_LEN)
            }
            ClientMsg::Bye { .. } => Ok(()),
        }
    }
}

/// Messages a client sends as datagrams.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ClientDatagram {
    Input(InputPacket),
    /// The client has the complete snapshot of `tick`: the server may delta against it.
    Ack {
        tick: u32,
    },
    /// Clock sync and round-trip measurement; answered by a `Pong` datagram.
    Ping {
        nonce: u32,
        client_time_us: u64,
    },
}

impl ClientDatagram {
    pub fn verify(&self, phase: Phase) -> Result<(), VerifyError> {
        if phase != Phase::InGame {
            return Err(VerifyError::WrongPhase {
                message: "datagram",
                phase,
            });
        }
        if let ClientDatagram::Input(p) = self {
            if p.frames.is_empty() {
                return Err(VerifyError::Invalid("input datagram without frames"));
            }
            if p.frames.len() > MAX_INPUT_FRAMES {
                return Err(VerifyError::TooLong {
                    what: "input frames",
                    len: p.frames.len(),
                    max: MAX_INPUT_FRAMES,
                });
            }
            if let Some(f) = p
                .frames
                .iter()
                .find(|f| f.commands.len() > MAX_COMMANDS_PER_FRAME)
            {
                return Err(VerifyError::TooLong {
                    what: "commands in one frame",
                    len: f.commands.len(),
                    max: MAX_COMMANDS_PER_FRAME,
                });
            }
        }
        Ok(())
    }

    /// Encodes a datagram (no length prefix: a datagram is one message).
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        let bytes = postcard::to_allocvec(self)?;
        if bytes.len() > MAX_CLIENT_DATAGRAM {
            return Err(EncodeError::TooLarge {
                len: bytes.len(),
                max: MAX_CLIENT_DATAGRAM,
            });
        }
        Ok(bytes)
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        if bytes.len() > MAX_CLIENT_DATAGRAM {
            return Err(DecodeError::TooLarge {
                len: bytes.len(),
                max: MAX_CLIENT_DATAGRAM,
            });
        }
        decode_exact(bytes)
    }
}

/// What kind of entity a spawn describes (what the client shows and how it treats it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EntityKind {
    Player,
    Soldier,
    Elevator,
    Projectile,
}

/// Models a client knows how to draw (the server's render-socket `ModelId`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ModelKind {
    Player,
    Soldier,
    Projectile,
    ElevatorPlatform,
}

/// Animations, in the order of the `animation` index in snapshot entity states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum AnimationKind {
    Idle = 0,
    Walk = 1,
    Run = 2,
    Jump = 3,
    Fire = 4,
    Die = 5,
}

impl AnimationKind {
    /// The animation for a snapshot's `animation` index; `None` for an index this version does
    /// not know (draw it as idle).
    pub fn from_index(i: u8) -> Option<Self> {
        Some(match i {
            0 => AnimationKind::Idle,
            1 => AnimationKind::Walk,
            2 => AnimationKind::Run,
            3 => AnimationKind::Jump,
            4 => AnimationKind::Fire,
            5 => AnimationKind::Die,
            _ => return None,
        })
    }
}

/// Why an entity went away for this client.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DespawnReason {
    /// Removed from the world.
    Removed,
    /// Left this client's area of interest (it may come back with a new `Spawn`).
    OutOfView,
}

/// Elevator phases (the server's elevator state).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ElevatorPhase {
    Open,
    Closed,
    Closing,
    Moving,
    Waiting,
}

/// Why a command of this client was not applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RejectCode {
    NotOwner,
    NoSuchEntity,
    NonFinite,
    Unsupported,
}

/// Gameplay events, as the client hears them. Positions are world metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum GameEvent {
    Damaged {
        target: EntityId,
        amount: f32,
        source: Option<EntityId>,
        health: f32,
    },
    Died {
        victim: EntityId,
        killer: Option<EntityId>,
    },
    Respawned {
        entity: EntityId,
        position: [f32; 3],
    },
    Fired {
        shooter: EntityId,
        weapon: EntityId,
    },
    Hit {
        shooter: EntityId,
        target: Option<EntityId>,
        point: Option<[f32; 3]>,
    },
    Exploded {
        projectile: EntityId,
        point: [f32; 3],
    },
    Elevator {
        elevator: EntityId,
        phase: ElevatorPhase,
        floor: u32,
    },
    Crushed {
        mover: EntityId,
        rider: EntityId,
    },
    MatchOver {
        winner: Option<EntityId>,
        frags: u32,
    },
    MatchRestarted,
    /// One of this client's commands was rejected.
    Rejected {
        entity: EntityId,
        reason: RejectCode,
    },
}

/// One scoreboard row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScoreRow {
    pub entity: EntityId,
    pub frags: u32,
    pub deaths: u32,
}

/// The match as a whole.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MatchInfo {
    /// `None` while playing; the tick the next match starts on when over.
    pub restart_at: Option<u32>,
    pub winner: Option<EntityId>,
    pub frag_limit: u32,
    /// Rows sorted by frags (descending), then entity.
    pub scores: Vec<ScoreRow>,
}

/// What the server tells a client it accepted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    pub version: u32,
    /// This connection's client id on the server.
    pub client: u32,
    /// The entity this client controls.
    pub player: EntityId,
    pub tick_rate: u32,
    pub snapshot_rate: u32,
    /// The server's tick when it accepted.
    pub tick: u32,
    /// Map file name and the SHA-256 of its bytes (hex): the client must load the same map.
    pub map: String,
    pub map_digest: String,
    /// Bounds the snapshot codec quantises positions in.
    pub bounds_min: [f32; 3],
    pub bounds_max: [f32; 3],
    /// Most input datagrams per second the server accepts from this client.
    pub max_input_rate: u32,
    /// The player's movement constants, so the client predicts with the server's values.
    /// Added in version 4.
    pub movement: MovementParams,
}

/// The constants of the shared movement step (`engine-sim`'s `movement`): gravity, the
/// player's tuning and its character controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MovementParams {
    pub gravity: f64,
    pub walk_speed: f64,
    pub run_speed: f64,
    pub accel: f64,
    pub air_accel: f64,
    pub friction: f64,
    pub jump_speed: f64,
    pub radii: [f64; 3],
    pub max_slope_deg: f64,
    pub edge_support: f64,
    pub skin: f64,
    pub snap_distance: f64,
    pub max_slides: u32,
    /// Eyes above the ellipsoid centre.
    pub eye_height: f64,
}

impl MovementParams {
    /// Whether every value is one a client may predict with (finite, radii and speeds positive,
    /// slides bounded).
    pub fn is_valid(&self) -> bool {
        let finite = [
            self.gravity,
            self.walk_speed,
            self.run_speed,
            self.accel,
            self.air_accel,
            self.friction,
            self.jump_speed,
            self.max_slope_deg,
            self.edge_support,
            self.skin,
            self.snap_distance,
            self.eye_height,
        ]
        .iter()
        .chain(&self.radii)
        .all(|v| v.is_finite());
        finite
            && self.radii.iter().all(|&r| r > 0.0 && r < 100.0)
            && self.walk_speed >= 0.0
            && self.run_speed >= 0.0
            && (1..=16).contains(&self.max_slides)
    }
}

/// Messages the server sends on the control stream. World messages carry the tick they belong
/// to; a client applies them on its timeline at that tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ServerMsg {
    Welcome(Welcome),
    Refused {
        reason: DisconnectReason,
    },
    /// The entity became known to this client (it joined the world or came into view). A
    /// snapshot naming an entity always follows its spawn on this stream.
    Spawn {
        tick: u32,
        entity: EntityId,
        kind: EntityKind,
        model: ModelKind,
        name: String,
    },
    Despawn {
        tick: u32,
        entity: EntityId,
        reason: DespawnReason,
    },
    Event {
        tick: u32,
        event: GameEvent,
    },
    Match {
        tick: u32,
        info: MatchInfo,
    },
    Bye {
        reason: DisconnectReason,
    },
    /// A text message from the server to every player: operator announcements (`say`) and
    /// the shutdown countdown ("server shutting down in 5 s: <reason>").
    Notice {
        tick: u32,
        text: String,
    },
    /// The receiving player's own vitals and weapon, for the HUD: sent when they change (at
    /// most once per snapshot). Added in version 3.
    Status {
        tick: u32,
        status: PlayerStatus,
    },
}

/// What a player knows of itself that the snapshots do not carry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlayerStatus {
    pub health: f32,
    pub max_health: f32,
    pub ammo: u32,
    pub max_ammo: u32,
    pub alive: bool,
}

impl PlayerStatus {
    /// Finite, `0 <= health <= max_health <= 1e6`, `ammo <= max_ammo`.
    pub fn is_valid(&self) -> bool {
        self.health.is_finite()
            && self.max_health.is_finite()
            && self.health >= 0.0
            && self.health <= self.max_health
            && self.max_health <= 1e6
            && self.ammo <= self.max_ammo
    }
}

impl ServerMsg {
    pub fn verify(&self, phase: Phase) -> Result<(), VerifyError> {
        let in_phase = |message, want: Phase| {
            if phase == want {
                Ok(())
            } else {
                Err(VerifyError::WrongPhase { message, phase })
            }
        };
        match self {
            ServerMsg::Welcome(w) => {
                in_phase("Welcome", Phase::Handshake)?;
                let finite = w
                    .bounds_min
                    .iter()
                    .chain(&w.bounds_max)
                    .all(|v| v.is_finite());
                let ordered = (0..3).all(|i| w.bounds_min[i] < w.bounds_max[i]);
                if !(finite && ordered) {
                    return Err(VerifyError::Invalid(
                        "Welcome with empty or non-finite bounds",
                    ));
                }
                if w.tick_rate == 0 || w.snapshot_rate == 0 || w.snapshot_rate > w.tick_rate {
                    return Err(VerifyError::Invalid("Welcome with impossible rates"));
                }
                Ok(())
            }
            ServerMsg::Refused { .. } => in_phase("Refused", Phase::Handshake),
            ServerMsg::Spawn { name, .. } => {
                in_phase("Spawn", Phase::InGame)?;
                check_name(name, "entity name", MAX_ENTITY_NAME_LEN)
            }
            ServerMsg::Despawn { .. } => in_phase("Despawn", Phase::InGame),
            ServerMsg::Event { .. } => in_phase("Event", Phase::InGame),
            ServerMsg::Match { info, .. } => {
                in_phase("Match", Phase::InGame)?;
                if info.scores.len() > MAX_SCORE_ROWS {
                    return Err(VerifyError::TooLong {
                        what: "scoreboard rows",
                        len: info.scores.len(),
                        max: MAX_SCORE_ROWS,
                    });
                }
                Ok(())
            }
            ServerMsg::Bye { .. } => Ok(()),
            ServerMsg::Notice { text, .. } => {
                in_phase("Notice", Phase::InGame)?;
                if text.len() > MAX_NOTICE_LEN {
                    return Err(VerifyError::TooLong {
                        what: "notice",
                        len: text.len(),
                        max: MAX_NOTICE_LEN,
                    });
                }
                Ok(())
            }
            ServerMsg::Status { status, .. } => {
                in_phase("Status", Phase::InGame)?;
                if !status.is_valid() {
                    return Err(VerifyError::Invalid(
                        "Status with non-finite or out-of-range values",
                    ));
                }
                Ok(())
            }
        }
    }
}

fn check_name(name: &str, what: &'static str, max: usize) -> Result<(), VerifyError> {
    if name.len() > max {
        return Err(VerifyError::TooLong {
            what,
            len: name.len(),
            max,
        });
    }
    if name.chars().any(char::is_control) {
        return Err(VerifyError::Invalid("name contains control characters"));
    }
    Ok(())
}

/// First byte of a `Pong` datagram. Server datagrams are told apart by their first byte: the
/// snapshot codec's `SNAPSHOT_TAG` (0xD5) starts a snapshot part, `PONG_TAG` a pong.
pub const PONG_TAG: u8 = 0x01;

/// First byte of an `OwnState` datagram (version 4).
pub const OWN_STATE_TAG: u8 = 0x02;

/// A server datagram, classified by its first byte.
#[derive(Debug, Clone, PartialEq)]
pub enum ServerDatagram<'a> {
    /// A snapshot part: the whole datagram, tag included, for the snapshot codec.
    Snapshot(&'a [u8]),
    Pong(Pong),
    /// The receiving player's own movement state.
    Own(Box<OwnState>),
}

impl<'a> ServerDatagram<'a> {
    pub fn decode(bytes: &'a [u8]) -> Result<Self, DecodeError> {
        match bytes.first() {
            None => Err(DecodeError::Empty),
            Some(&crate::snapshot::SNAPSHOT_TAG) => Ok(ServerDatagram::Snapshot(bytes)),
            Some(&PONG_TAG) => Ok(ServerDatagram::Pong(decode_exact(&bytes[1..])?)),
            Some(&OWN_STATE_TAG) => Ok(ServerDatagram::Own(Box::new(decode_exact(&bytes[1..])?))),
            Some(&k) => Err(DecodeError::UnknownDatagramKind(k)),
        }
    }
}

/// Most movers an `OwnState` describes (the nearest to the player).
pub const MAX_OWN_MOVERS: usize = 8;

/// What the player stands on, as the server's character controller names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GroundContact {
    /// A static triangle of the map, by index.
    World(u32),
    /// A mover (elevator platform), by its index in map order.
    Mover(u32),
    /// Another character, by entity slot index.
    Body(u32),
}

/// A mover near the player, exactly as the server has it at the `OwnState`'s tick: enough to
/// step it forward with the same kinematics (`ElevatorLogic::kinematics`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MoverSync {
    /// Index of the elevator in map order (the map's platform mesh gives its shape).
    pub id: u32,
    pub offset: [f64; 3],
    pub velocity: [f64; 3],
    pub phase: ElevatorPhase,
    pub floor: u32,
    pub target: Option<u32>,
    /// Tick at which the current timed phase ends.
    pub until: u32,
}

/// The receiving player's own movement state after the server stepped `tick`, at full
/// precision: what the client needs to rewind its prediction to the authoritative state and
/// replay the inputs the server has not applied yet. Sent as a datagram (`OWN_STATE_TAG` then
/// postcard) with every snapshot while the player exists. Added in version 4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OwnState {
    pub tick: u32,
    pub entity: EntityId,
    /// Highest input sequence number applied at or before `tick` (none before the first).
    pub last_input: Option<u32>,
    /// Ticks stepped since `last_input` was applied with no newer frame to apply (0: it was
    /// applied on `tick`).
    pub input_age: u16,
    /// Input frames waiting in the server's queue after `tick`.
    pub input_backlog: u16,
    /// Ticks this player was stepped without a frame since it joined (wrapping).
    pub input_starved: u32,
    pub alive: bool,
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub grounded: bool,
    pub ground: Option<GroundContact>,
    pub yaw: f64,
    pub pitch: f64,
    /// The held movement intent (the last `Move` applied).
    pub forward: f32,
    pub strafe: f32,
    pub run: bool,
    /// The weapon: rounds left, the first tick it may fire again and the ticks between shots.
    pub ammo: u32,
    pub next_fire_tick: u32,
    pub fire_cooldown: u32,
    pub movers: Vec<MoverSync>,
}

impl OwnState {
    /// The datagram: `OWN_STATE_TAG` then the postcard body.
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        let mut out = vec![OWN_STATE_TAG];
        out.extend(postcard::to_allocvec(self)?);
        Ok(out)
    }

    /// Whether the state is one a client may predict from: every number finite, at most
    /// `MAX_OWN_MOVERS` movers.
    pub fn verify(&self) -> Result<(), VerifyError> {
        let vectors = [self.position, self.velocity];
        let finite = vectors.iter().flatten().all(|v| v.is_finite())
            && self.yaw.is_finite()
            && self.pitch.is_finite()
            && self.forward.is_finite()
            && self.strafe.is_finite()
            && self
                .movers
                .iter()
                .all(|m| m.offset.iter().chain(&m.velocity).all(|v| v.is_finite()));
        if !finite {
            return Err(VerifyError::Invalid("own state with a non-finite value"));
        }
        if self.movers.len() > MAX_OWN_MOVERS {
            return Err(VerifyError::TooLong {
                what: "movers in own state",
                len: self.movers.len(),
                max: MAX_OWN_MOVERS,
            });
        }
        Ok(())
    }
}

/// Answer to a client's `Ping`: echoes its time, says where the server's clock stood.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pong {
    pub nonce: u32,
    pub client_time_us: u64,
    /// Last simulated tick when the pong was sent.
    pub server_tick: u32,
    /// Microseconds since that tick was due.
    pub since_tick_us: u32,
}

impl Pong {
    /// The datagram: `PONG_TAG` then the postcard body.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = vec![PONG_TAG];
        // A fixed-size struct of integers always serialises.
        out.extend(postcard::to_allocvec(self).unwrap_or_default());
        out
    }
}

fn decode_exact<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, DecodeError> {
    if bytes.is_empty() {
        return Err(DecodeError::Empty);
    }
    let (value, rest) = postcard::take_from_bytes(bytes)?;
    if !rest.is_empty() {
        return Err(DecodeError::Trailing(rest.len()));
    }
    Ok(value)
}

/// Appends `msg` to `out` as one stream frame: a 4-byte little-endian payload length, then the
/// postcard payload. Fails (writing nothing) if the payload exceeds `max`.
pub fn encode_frame<T: Serialize>(
    msg: &T,
    max: usize,
    out: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    let body = postcard::to_allocvec(msg)?;
    if body.len() > max {
        return Err(EncodeError::TooLarge {
            len: body.len(),
            max,
        });
    }
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
    Ok(())
}

/// The protocol version a client's first stream frame claims, read without decoding the rest
/// (so a newer client's `Hello` can still be refused with a clear reason). `None` if the bytes
/// do not start with a complete `Hello` prefix yet or are not a `Hello` at all.
pub fn peek_hello_version(stream: &[u8]) -> Option<u32> {
    let body = stream.get(FRAME_PREFIX..)?;
    let (&variant, rest) = body.split_first()?;
    if variant != 0 {
        return None;
    }
    let mut v: u64 = 0;
    for (i, &b) in rest.iter().take(5).enumerate() {
        v |= u64::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            return u32::try_from(v).ok();
        }
    }
    None
}

/// Reassembles stream frames from arbitrary chunks. Holds at most one frame (`max` + prefix)
/// of unread bytes; a declared length over `max` is an error before any of it is buffered.
#[derive(Debug, Clone)]
pub struct FrameReader {
    buf: Vec<u8>,
    start: usize,
    max: usize,
}

impl FrameReader {
    pub fn new(max: usize) -> Self {
        Self {
            buf: Vec::new(),
            start: 0,
            max,
        }
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Unread bytes (for peeking at the first frame before decoding it).
    pub fn pending(&self) -> &[u8] {
        &self.buf[self.start..]
    }

    /// The next complete message, `Ok(None)` if more bytes are needed. After an error the
    /// stream is unusable (framing is lost): close the connection.
    pub fn next_message<T: serde::de::DeserializeOwned>(
        &mut self,
    ) -> Result<Option<T>, DecodeError> {
        let pending = &self.buf[self.start..];
        let Some(prefix) = pending.get(..FRAME_PREFIX) else {
            return Ok(None);
        };
        let len = u32::from_le_bytes([prefix[0], prefix[1], prefix[2], prefix[3]]) as usize;
        if len > self.max {
            return Err(DecodeError::TooLarge { len, max: self.max });
        }
        let Some(body) = pending.get(FRAME_PREFIX..FRAME_PREFIX + len) else {
            return Ok(None);
        };
        let msg = decode_exact(body);
        self.start += FRAME_PREFIX + len;
        if self.start > 4096 && self.start * 2 > self.buf.len() {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        msg.map(Some)
    }
}

/// SHA-256 of a server's DER certificate: what a client pins.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Fingerprint(pub [u8; 32]);

impl Fingerprint {
    pub fn of_certificate(der: &[u8]) -> Self {
        use sha2::Digest;
        Self(sha2::Sha256::digest(der).into())
    }
}

impl std::fmt::Display for Fingerprint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

impl std::fmt::Debug for Fingerprint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Fingerprint({self})")
    }
}

/// A fingerprint string that is not 64 hex digits.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error(
    "fingerprint must be 64 hex digits (colons and spaces allowed), got {len} digits in {text:?}"
)]
pub struct FingerprintError {
    pub text: String,
    pub len: usize,
}

impl std::str::FromStr for Fingerprint {
    type Err = FingerprintError;

    /// Accepts `ab12...` and `AB:12:...` forms.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let digits: Vec<u8> = s
            .trim()
            .bytes()
            .filter(|b| !matches!(b, b':' | b' '))
            .collect();
        let err = || FingerprintError {
            text: s.chars().take(100).collect(),
            len: digits.len(),
        };
        if digits.len() != 64 {
            return Err(err());
        }
        let mut out = [0u8; 32];
        for (i, pair) in digits.chunks(2).enumerate() {
            let hex = std::str::from_utf8(pair).map_err(|_| err())?;
            out[i] = u8::from_str_radix(hex, 16).map_err(|_| err())?;
        }
        Ok(Self(out))
    }
}

/// Name of the file a server on this machine writes its fingerprint to, in the local
/// rendezvous directory (`$XDG_RUNTIME_DIR/deferred-engine/`, else
/// `<temp dir>/deferred-engine-<user>/`), so a client connecting to a local server finds it.
pub fn local_fingerprint_file_name(port: u16) -> String {
    format!("server-{port}.sha256")
}

/// Name of the rendezvous directory (see `local_fingerprint_file_name`).
pub const LOCAL_RENDEZVOUS_DIR: &str = "deferred-engine";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_roundtrip_across_arbitrary_chunks() {
        let msgs = vec![
            ClientMsg::Hello {
                version: PROTOCOL_VERSION,
                name: "ann".into(),
            },
            ClientMsg::Bye {
                reason: DisconnectReason::ClientQuit,
            },
        ];
        let mut bytes = Vec::new();
        for m in &msgs {
            encode_frame(m, MAX_CLIENT_MESSAGE, &mut bytes).unwrap();
        }
        for chunk in 1..bytes.len() {
            let mut r = FrameReader::new(MAX_CLIENT_MESSAGE);
            let mut got = Vec::new();
            for c in bytes.chunks(chunk) {
                r.push(c);
                while let Some(m) = r.next_message::<ClientMsg>().unwrap() {
                    got.push(m);
                }
            }
            assert_eq!(got, msgs, "chunk size {chunk}");
        }
    }

    #[test]
    fn oversized_and_garbage_frames_are_errors() {
        let mut r = FrameReader::new(16);
        r.push(&1000u32.to_le_bytes());
        assert_eq!(
            r.next_message::<ClientMsg>(),
            Err(DecodeError::TooLarge { len: 1000, max: 16 })
        );
        let mut r = FrameReader::new(16);
        r.push(&3u32.to_le_bytes());
        r.push(&[0xff, 0xff, 0xff]);
        assert!(matches!(
            r.next_message::<ClientMsg>(),
            Err(DecodeError::Malformed(_))
        ));
        let mut big = Vec::new();
        let long = ClientMsg::Hello {
            version: 1,
            name: "x".repeat(100),
        };
        assert!(encode_frame(&long, 16, &mut big).is_err());
        assert!(big.is_empty());
    }

    #[test]
    fn hello_version_is_readable_without_decoding_the_rest() {
        let mut bytes = Vec::new();
        let hello = ClientMsg::Hello {
            version: 300,
            name: "bob".into(),
        };
        encode_frame(&hello, MAX_CLIENT_MESSAGE, &mut bytes).unwrap();
        assert_eq!(peek_hello_version(&bytes), Some(300));
        assert_eq!(peek_hello_version(&bytes[..5]), None);
        let mut bye = Vec::new();
        let msg = ClientMsg::Bye {
            reason: DisconnectReason::ClientQuit,
        };
        encode_frame(&msg, MAX_CLIENT_MESSAGE, &mut bye).unwrap();
        assert_eq!(peek_hello_version(&bye), None);
    }

    #[test]
    fn verify_checks_phase_and_limits() {
        let hello = ClientMsg::Hello {
            version: 1,
            name: "ok".into(),
        };
        assert!(hello.verify(Phase::Handshake).is_ok());
        assert!(hello.verify(Phase::InGame).is_err());
        let bad = ClientMsg::Hello {
            version: 1,
            name: "a\u{7}".into(),
        };
        assert!(bad.verify(Phase::Handshake).is_err());
        let input = ClientDatagram::Input(InputPacket {
            seq: 9,
            frames: vec![InputFrame::default(); MAX_INPUT_FRAMES + 1],
        });
        assert!(input.verify(Phase::InGame).is_err());
        let ack = ClientDatagram::Ack { tick: 3 };
        assert!(ack.verify(Phase::Handshake).is_err());
        assert!(ack.verify(Phase::InGame).is_ok());
    }

    #[test]
    fn status_is_checked_for_phase_and_range() {
        let ok = PlayerStatus {
            health: 40.0,
            max_health: 100.0,
            ammo: 3,
            max_ammo: 50,
            alive: true,
        };
        let msg = |status| ServerMsg::Status { tick: 7, status };
        assert!(msg(ok).verify(Phase::InGame).is_ok());
        assert!(msg(ok).verify(Phase::Handshake).is_err());
        for bad in [
            PlayerStatus {
                health: f32::NAN,
                ..ok
            },
            PlayerStatus {
                health: 101.0,
                ..ok
            },
            PlayerStatus { health: -1.0, ..ok },
            PlayerStatus {
                max_health: f32::INFINITY,
                ..ok
            },
            PlayerStatus { ammo: 51, ..ok },
        ] {
            assert!(msg(bad).verify(Phase::InGame).is_err(), "{bad:?}");
        }
        let bytes = postcard::to_allocvec(&msg(ok)).unwrap();
        assert_eq!(postcard::from_bytes::<ServerMsg>(&bytes).unwrap(), msg(ok));
    }

    #[test]
    fn datagrams_roundtrip_and_reject_trailing_bytes() {
        let d = ClientDatagram::Input(InputPacket {
            seq: 77,
            frames: vec![
                InputFrame {
                    commands: vec![
                        ClientCommand::Move {
                            forward: 1.0,
                            strafe: -0.5,
                            run: true,
                        },
                        ClientCommand::Jump,
                    ],
                    ..Default::default()
                };
                INPUT_REDUNDANCY
            ],
        });
        let bytes = d.encode().unwrap();
        assert_eq!(ClientDatagram::decode(&bytes).unwrap(), d);
        let mut longer = bytes.clone();
        longer.push(0);
        assert_eq!(
            ClientDatagram::decode(&longer),
            Err(DecodeError::Trailing(1))
        );
        assert_eq!(ClientDatagram::decode(&[]), Err(DecodeError::Empty));
        let pong = Pong {
            nonce: 1,
            client_time_us: 2,
            server_tick: 3,
            since_tick_us: 4,
        };
        let encoded = pong.encode();
        assert_eq!(
            ServerDatagram::decode(&encoded),
            Ok(ServerDatagram::Pong(pong))
        );
        assert_eq!(
            ServerDatagram::decode(&[9, 1]),
            Err(DecodeError::UnknownDatagramKind(9))
        );
        let snap = [crate::snapshot::SNAPSHOT_TAG, 1, 2];
        assert_eq!(
            ServerDatagram::decode(&snap),
            Ok(ServerDatagram::Snapshot(&snap[..]))
        );
    }

    #[test]
    fn fingerprints_parse_in_both_spellings() {
        let f = Fingerprint::of_certificate(b"cert");
        let hex = f.to_string();
        assert_eq!(hex.len(), 64);
        assert_eq!(hex.parse::<Fingerprint>().unwrap(), f);
        let colons: Vec<String> = f.0.iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(colons.join(":").parse::<Fingerprint>().unwrap(), f);
        assert!("abc".parse::<Fingerprint>().is_err());
        assert!("zz".repeat(32).parse::<Fingerprint>().is_err());
    }

    #[test]
    fn every_byte_string_decodes_without_panicking() {
        let mut x = 0x1234_5678u32;
        for len in 0..64 {
            for _ in 0..200 {
                let bytes: Vec<u8> = (0..len)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 17;
                        x ^= x << 5;
                        x as u8
                    })
                    .collect();
                let _ = ClientDatagram::decode(&bytes);
                let mut r = FrameReader::new(MAX_SERVER_MESSAGE);
                r.push(&bytes);
                while let Ok(Some(_)) = r.next_message::<ServerMsg>() {}
            }
        }
    }
}
