//! What enters the simulation: a client's (or a local bot's) `Input` for one entity, and the
//! `Command`s logic sockets understand. Defined below the world, the logic and the events, which
//! all speak it, so none of them has to import another for it. Input from a client is checked
//! once, by `world::input::validate`, before any logic sees it.

use engine_protocol::EntityId;
use engine_protocol::messages::DeathCause;
use serde::{Deserialize, Serialize};

/// A connected client (or a local bot) that may control one entity.
pub type ClientId = u32;

/// One command from a client for an entity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Input {
    pub client: ClientId,
    pub entity: EntityId,
    pub command: Command,
}

/// Commands a logic socket understands (input arrives only as these).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Command {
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
    /// Take damage (`amount`, from `source`).
    Damage {
        amount: f32,
        source: Option<EntityId>,
    },
    /// Die at once, whatever the health, for `cause` (the world's rules: out of the world).
    Kill {
        cause: DeathCause,
    },
    /// Ask an elevator to go to a floor.
    Call {
        floor: u32,
    },
    /// The tick the client was showing when it sampled the frame this command leads (the
    /// server adds it from the frame's header); the frame's hitscan shots are resolved then.
    View(ViewTime),
}

/// A client's render time: whole ticks and 1/256ths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ViewTime {
    pub tick: u32,
    pub frac: u8,
}

impl ViewTime {
    /// In ticks.
    pub fn ticks(&self) -> f64 {
        self.tick as f64 + self.frac as f64 / 256.0
    }
}
