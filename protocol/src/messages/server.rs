//! Server → client messages: what a spawn, event and match state say (`EntityKind`,
//! `ModelKind`, `GameEvent`, ...), the `Welcome`, the control stream's `ServerMsg` with its
//! `verify(phase)`, and the datagrams told apart by their first byte (`Pong`, `OwnState`; the
//! snapshot parts belong to the snapshot codec).

use serde::{Deserialize, Serialize};

use super::framing::decode_exact;
use super::{
    DecodeError, DisconnectReason, EncodeError, MAX_ENTITY_NAME_LEN, MAX_NOTICE_LEN,
    MAX_SCORE_ROWS, Phase, VerifyError, check_name,
};
use crate::EntityId;

/// What kind of entity a spawn describes (what the client shows and how it treats it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EntityKind {
    Player,
    Soldier,
    Elevator,
    Projectile,
    /// A map's jump pad, teleporter, pickup (drawn; their animation says what they do).
    JumpPad,
    Teleporter,
    Pickup,
}

/// Models a client knows how to draw (what the sim's render socket names; an entity type's
/// model comes from its behaviour's `Descriptor`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ModelKind {
    Player,
    Soldier,
    Projectile,
    ElevatorPlatform,
    JumpPad,
    Teleporter,
    PickupHealth,
    PickupAmmo,
    PickupArmour,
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
    /// A pickup that was taken and is not back yet (not drawn), since `animation_start`.
    Hidden = 6,
    /// A jump pad or teleporter that last threw or sent a body at `animation_start`.
    Active = 7,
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
            6 => AnimationKind::Hidden,
            7 => AnimationKind::Active,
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

/// Why something died.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DeathCause {
    /// Its health ran out (the killer, if any, dealt the last hit).
    Damage,
    /// It fell below the map's kill height (out of the world).
    FellOutOfWorld,
    /// A hazard of the map killed it (a hurt volume: a pit, lava).
    Hazard,
}

impl DeathCause {
    /// How a kill feed says it: "<victim> <phrase>".
    pub fn phrase(self) -> &'static str {
        match self {
            DeathCause::Damage => "died",
            DeathCause::FellOutOfWorld => "fell out of the world",
            DeathCause::Hazard => "was killed by the map",
        }
    }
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
        cause: DeathCause,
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
    /// A jump pad threw `entity`.
    Launched {
        pad: EntityId,
        entity: EntityId,
    },
    /// A teleporter moved `entity` from `from` to `to` (its centre), now facing `yaw`: the
    /// client turns its own view there and does not smooth the jump.
    Teleported {
        teleporter: EntityId,
        entity: EntityId,
        from: [f32; 3],
        to: [f32; 3],
        yaw: f32,
    },
    /// `entity` took `amount` of `item` from `pickup`.
    PickedUp {
        pickup: EntityId,
        entity: EntityId,
        item: PickupItem,
        amount: f32,
    },
}

/// What a pickup gives (the map's `"item"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PickupItem {
    Health,
    Ammo,
    Armour,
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
    /// The entity this client controls (`EntityId::NOBODY` for a spectator).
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
    /// Added in version 6.
    pub armour: f32,
    pub max_armour: f32,
}

impl PlayerStatus {
    /// Finite, `0 <= health <= max_health <= 1e6`, the same for armour, `ammo <= max_ammo`.
    pub fn is_valid(&self) -> bool {
        let in_range = |v: f32, max: f32| {
            v.is_finite() && max.is_finite() && v >= 0.0 && v <= max && max <= 1e6
        };
        in_range(self.health, self.max_health)
            && in_range(self.armour, self.max_armour)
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
            ServerMsg::Event { event, .. } => {
                in_phase("Event", Phase::InGame)?;
                let finite = match event {
                    GameEvent::Teleported { from, to, yaw, .. } => {
                        from.iter().chain(to).all(|v| v.is_finite()) && yaw.is_finite()
                    }
                    GameEvent::PickedUp { amount, .. } => amount.is_finite() && *amount >= 0.0,
                    _ => true,
                };
                if !finite {
                    return Err(VerifyError::Invalid("Event with a non-finite value"));
                }
                Ok(())
            }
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

#[cfg(test)]
mod tests {
    use crate::messages::*;

    #[test]
    fn status_is_checked_for_phase_and_range() {
        let ok = PlayerStatus {
            health: 40.0,
            max_health: 100.0,
            ammo: 3,
            max_ammo: 50,
            alive: true,
            armour: 20.0,
            max_armour: 100.0,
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
            PlayerStatus {
                armour: 100.5,
                ..ok
            },
            PlayerStatus {
                armour: f32::NAN,
                ..ok
            },
        ] {
            assert!(msg(bad).verify(Phase::InGame).is_err(), "{bad:?}");
        }
        let bytes = postcard::to_allocvec(&msg(ok)).unwrap();
        assert_eq!(postcard::from_bytes::<ServerMsg>(&bytes).unwrap(), msg(ok));
    }
}
