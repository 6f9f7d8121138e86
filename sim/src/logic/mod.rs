//! Logic sockets: "what an entity does". One behaviour per file (player, soldier, elevator,
//! weapon, projectile, game rule, trigger), one `LogicSocket` enum over them with the thesis's
//! operations: `get_value(query, index)`, `set_value(query, value, index)`, `action(command,
//! param)` and `update()`.
//!
//! A logic update sees its own render and physics sockets mutably and the rest of the scene
//! read-only; whatever it does to other entities (damage, firing, calling an elevator, spawning)
//! it asks for as an `Effect`, which the world applies after every logic update of the tick, in
//! order. So the update order of entities can never let one read another's half-updated state.

pub mod elevator;
pub mod player;
pub mod projectile;
pub mod rules;
pub mod soldier;
pub mod trigger;
pub mod vitals;
pub mod weapon;

use engine_protocol::EntityId;
use engine_protocol::messages::ElevatorPhase;
use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::command::{Command, ViewTime};
use super::events::Event;
use super::index::CharacterIndex;
use super::physics::octree::PhysicsOctree;
use super::physics_socket::PhysicsSocket;
use super::render_socket::RenderSocket;
use super::rng::SimRng;

pub use elevator::ElevatorLogic;
pub use player::{MoveTuning, PlayerLogic};
pub use projectile::ProjectileLogic;
pub use rules::{GameRuleLogic, MatchState};
pub use soldier::SoldierLogic;
pub use trigger::TriggerLogic;
pub use vitals::Vitals;
pub use weapon::{WeaponKind, WeaponLogic};

/// Logical properties `get_value` / `set_value` can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Query {
    Health,
    Alive,
    Ammo,
    /// Damage dealt by a weapon or projectile.
    Damage,
    Frags,
    Deaths,
    ElevatorFloor,
    ElevatorState,
    MatchState,
}

/// A logical value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Elevator(ElevatorPhase),
    Match(MatchState),
}

impl Value {
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Int(i) => Some(i as f64),
            Value::Float(f) => Some(f),
            _ => None,
        }
    }
}

/// What a logic update asks the world to do to other entities.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Effect {
    Damage {
        target: EntityId,
        amount: f32,
        source: Option<EntityId>,
    },
    /// Fire `weapon` held by `shooter` along `direction` from `origin`.
    Fire {
        weapon: EntityId,
        shooter: EntityId,
        origin: DVec3,
        direction: DVec3,
        /// What the shooter was seeing (a client's render time): hitscan is resolved against
        /// the characters as they were then. `None` resolves it on the present.
        view: Option<ViewTime>,
    },
    /// `user` pressed use.
    Use {
        user: EntityId,
    },
    /// Send a command to another entity's logic.
    Command {
        target: EntityId,
        command: Command,
    },
    Respawn {
        entity: EntityId,
    },
    Explode {
        projectile: EntityId,
        point: DVec3,
    },
    RestartMatch,
}

/// What a logic update may read of the other entities: their logic and physics sockets. The
/// scene implements it; the logic never names the scene (which holds the logic sockets).
pub trait SceneView: std::fmt::Debug {
    fn logic(&self, id: EntityId) -> Option<&LogicSocket>;
    fn physics(&self, id: EntityId) -> Option<&PhysicsSocket>;
    /// Every entity's logic socket, in update (slot) order.
    fn each_logic(&self, f: &mut dyn FnMut(EntityId, &LogicSocket));
}

/// Everything one logic update may look at or ask for.
#[derive(Debug)]
pub struct LogicContext<'a> {
    pub tick: u64,
    pub dt: f64,
    pub me: EntityId,
    /// This entity's own sockets (taken out of the scene for the update).
    pub physics: Option<&'a mut PhysicsSocket>,
    pub render: Option<&'a mut RenderSocket>,
    /// The rest of the scene, read-only.
    pub scene: &'a dyn SceneView,
    pub world: &'a PhysicsOctree,
    pub rng: &'a mut SimRng,
    /// Where the characters are (as of the start of this phase).
    pub characters: &'a CharacterIndex,
    pub effects: &'a mut Vec<Effect>,
    pub events: &'a mut Vec<Event>,
}

impl LogicContext<'_> {
    /// Is the straight segment from `a` to `b` free of static geometry?
    pub fn line_of_sight(&self, a: DVec3, b: DVec3) -> bool {
        let d = b - a;
        let len = d.length();
        if len < 1e-9 {
            return true;
        }
        let ray = super::physics::triangle::Ray::new(a, d / len, len);
        self.world.cast_ray(&ray).is_none()
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum LogicSocket {
    Player(PlayerLogic),
    Soldier(SoldierLogic),
    Elevator(ElevatorLogic),
    Weapon(WeaponLogic),
    Projectile(ProjectileLogic),
    GameRule(GameRuleLogic),
    Trigger(TriggerLogic),
}

impl LogicSocket {
    pub fn get_value(&self, query: Query, index: usize) -> Value {
        match self {
            LogicSocket::Player(l) => l.get_value(query),
            LogicSocket::Soldier(l) => l.get_value(query),
            LogicSocket::Elevator(l) => l.get_value(query, index),
            LogicSocket::Weapon(l) => l.get_value(query),
            LogicSocket::Projectile(l) => l.get_value(query),
            LogicSocket::GameRule(l) => l.get_value(query, index),
            LogicSocket::Trigger(_) => Value::None,
        }
    }

    /// Sets a logical property; returns false if this socket has no such property or the value
    /// has the wrong type.
    pub fn set_value(&mut self, query: Query, value: Value, index: usize) -> bool {
        match self {
            LogicSocket::Player(l) => l.set_value(query, value),
            LogicSocket::Soldier(l) => l.set_value(query, value),
            LogicSocket::Weapon(l) => l.set_value(query, value),
            LogicSocket::GameRule(l) => l.set_value(query, value, index),
            _ => false,
        }
    }

    /// Applies a command; returns false if this socket does not understand it.
    pub fn action(&mut self, command: Command, ctx: &mut LogicContext<'_>) -> bool {
        match self {
            LogicSocket::Player(l) => l.action(command, ctx),
            LogicSocket::Soldier(l) => l.action(command, ctx),
            LogicSocket::Elevator(l) => l.action(command, ctx),
            LogicSocket::Weapon(_) | LogicSocket::Trigger(_) | LogicSocket::GameRule(_) => false,
            LogicSocket::Projectile(_) => false,
        }
    }

    pub fn update(&mut self, ctx: &mut LogicContext<'_>) {
        match self {
            LogicSocket::Player(l) => l.update(ctx),
            LogicSocket::Soldier(l) => l.update(ctx),
            LogicSocket::Elevator(l) => l.update(ctx),
            LogicSocket::Weapon(_) | LogicSocket::Trigger(_) => {}
            LogicSocket::Projectile(l) => l.update(ctx),
            LogicSocket::GameRule(l) => l.update(ctx),
        }
    }
}
