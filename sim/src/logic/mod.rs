//! Logic sockets: "what an entity does". One behaviour per file (player, soldier, elevator,
//! weapon, projectile, game rule, trigger, and the map's volumes: hurt, jump pad, teleporter,
//! pickup), each implementing [`Behaviour`] with the thesis's operations — `get_value(query,
//! index)`, `set_value(query, value, index)`, `action(command, param)`, `update()`, and
//! `touch(entered)` for an entity whose physics socket is a trigger volume — and its
//! [`Descriptor`] (type name, replicated kind, model, whether it
//! is a character, updates every tick, can be used). The one `behaviours!` list generates
//! `EntityType`, the `LogicSocket` enum over them and its dispatch.
//!
//! A logic update sees its own render and physics sockets mutably and the rest of the scene
//! read-only; whatever it does to other entities (damage, firing, calling an elevator, spawning)
//! it asks for as an `Effect`, which the world applies after every logic update of the tick, in
//! order. So the update order of entities can never let one read another's half-updated state.

pub mod elevator;
pub mod hurt;
pub mod jump_pad;
pub mod pickup;
pub mod player;
pub mod projectile;
pub mod rules;
pub mod soldier;
pub mod teleporter;
pub mod trigger;
pub mod vitals;
pub mod weapon;

use engine_protocol::EntityId;
use engine_protocol::messages::{ElevatorPhase, EntityKind, ModelKind};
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
pub use engine_content::PickupItem;
pub use hurt::HurtLogic;
pub use jump_pad::JumpPadLogic;
pub use pickup::PickupLogic;
pub use player::PlayerLogic;
pub use projectile::ProjectileLogic;
pub use rules::{GameRuleLogic, MatchState};
pub use soldier::SoldierLogic;
pub use teleporter::TeleporterLogic;
pub use trigger::TriggerLogic;
pub use vitals::Vitals;
pub use weapon::{WeaponKind, WeaponLogic};

/// Logical properties `get_value` / `set_value` can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Query {
    Health,
    Alive,
    Ammo,
    MaxHealth,
    Armour,
    MaxArmour,
    MaxAmmo,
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
    /// Throw `target` with this velocity (a jump pad): it leaves the ground.
    Launch {
        target: EntityId,
        velocity: DVec3,
        pad: EntityId,
    },
    /// Move `target` to stand at `feet` (or the nearest free spot around it) facing `yaw`, with
    /// `velocity` (a teleporter). Not done while no free spot is near: it tries again next tick.
    Teleport {
        target: EntityId,
        feet: DVec3,
        yaw: f64,
        velocity: DVec3,
        teleporter: EntityId,
    },
    /// Give `target` `amount` of `item` (a pickup, which checked it can use it).
    Give {
        target: EntityId,
        item: PickupItem,
        amount: f32,
        pickup: EntityId,
    },
}

/// What a logic update may read of the other entities: their logic and physics sockets. The
/// scene implements it; the logic never names the scene (which holds the logic sockets).
pub trait SceneView: std::fmt::Debug + Sync {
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
    /// Downward acceleration, m/s² (`WorldConfig::gravity`).
    pub gravity: f64,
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
    /// What the soldiers see this tick, by soldier (ascending), looked at before the logic
    /// ran (`World::look_around`); empty outside the logic phase.
    pub sensed: &'a [(EntityId, soldier::Sight)],
}

/// What a local update ([`Descriptor::local`]) may look at or ask for: its own entity, the
/// clock, its own random numbers and what the soldiers saw, nothing else of the world.
#[derive(Debug)]
pub struct LocalContext<'a> {
    pub tick: u64,
    pub dt: f64,
    pub me: EntityId,
    pub physics: Option<&'a mut PhysicsSocket>,
    pub render: Option<&'a mut RenderSocket>,
    /// This call's random numbers: in the logic phase a stream of the entity's own for the
    /// tick (`SimRng::fork`), so updates on any thread draw the same.
    pub rng: &'a mut SimRng,
    pub effects: &'a mut Vec<Effect>,
    pub events: &'a mut Vec<Event>,
    /// [`LogicContext::sensed`].
    pub sensed: &'a [(EntityId, soldier::Sight)],
}

impl LogicContext<'_> {
    /// This context narrowed to the entity's own sockets.
    pub fn local(&mut self) -> LocalContext<'_> {
        LocalContext {
            tick: self.tick,
            dt: self.dt,
            me: self.me,
            physics: self.physics.as_deref_mut(),
            render: self.render.as_deref_mut(),
            rng: self.rng,
            effects: self.effects,
            events: self.events,
            sensed: self.sensed,
        }
    }

    /// What this update can see without changing anything.
    pub fn senses(&self) -> Senses<'_> {
        Senses {
            scene: self.scene,
            world: self.world,
            characters: self.characters,
        }
    }

    /// Is the straight segment from `a` to `b` free of static geometry?
    pub fn line_of_sight(&self, a: DVec3, b: DVec3) -> bool {
        self.senses().line_of_sight(a, b)
    }
}

/// The read-only part of a logic context: the other entities, the static world and where the
/// characters are. Nothing in it can change, so sight for many entities can be looked at
/// together, on any number of threads.
#[derive(Debug, Clone, Copy)]
pub struct Senses<'a> {
    pub scene: &'a dyn SceneView,
    pub world: &'a PhysicsOctree,
    pub characters: &'a CharacterIndex,
}

impl Senses<'_> {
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

/// A jump pad or teleporter that acted on someone who came in this tick shows it: `Active`
/// from this tick (restarted every time, so clients pulse it from `animation_start`).
pub(crate) fn show_active(entered: &[EntityId], ctx: &mut LogicContext<'_>) {
    if !entered.is_empty()
        && let Some(r) = ctx.render.as_deref_mut()
    {
        r.animation = engine_protocol::messages::AnimationKind::Active;
        r.animation_start = ctx.tick;
    }
}

/// What an entity type declares about itself, once. The world, the replication and the tools
/// read it from here instead of listing types themselves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Descriptor {
    /// The type's name, as logs and tools show it.
    pub name: &'static str,
    /// What clients are told it is (spawn messages, snapshots); `None`: never replicated.
    pub replicated: Option<EntityKind>,
    /// The model it is drawn with (its render socket at spawn); `None`: not drawn.
    pub model: Option<ModelKind>,
    /// A character: indexed for sight, hitscan and explosions, and a body others collide with.
    pub character: bool,
    /// Its logic runs every tick; otherwise it only answers commands and queries.
    pub updates: bool,
    /// Its update reads and changes nothing but its own entity, and reads what the soldiers
    /// saw ([`Behaviour::update_local`] with a [`LocalContext`], never `update`), drawing
    /// random numbers from a stream of its own: those updates run on the world's pool, with
    /// their effects and events kept in update order. No other type's update reads what a
    /// local one changes (its own logic, body and render sockets), so they all see the same.
    pub local: bool,
    /// `use` can reach it (an elevator's platform, a trigger's volume).
    pub usable: bool,
}

/// A behaviour: the logic socket of one entity type and the thesis's operations on it. The
/// defaults are "no such property" and "does not take this command".
pub trait Behaviour: Into<LogicSocket> {
    const DESCRIPTOR: Descriptor;

    fn get_value(&self, _query: Query, _index: usize) -> Value {
        Value::None
    }

    /// Sets a logical property; false if there is no such property or the value has the wrong
    /// type.
    fn set_value(&mut self, _query: Query, _value: Value, _index: usize) -> bool {
        false
    }

    /// Applies a command; false if this behaviour does not take it.
    fn action(&mut self, _command: Command, _ctx: &mut LogicContext<'_>) -> bool {
        false
    }

    /// [`Self::action`] for a command that needs only the entity's own sockets, which a local
    /// type ([`Descriptor::local`]) takes in place, the rest of the scene untouched: `Some`
    /// with what `action` would return, or `None` when the command needs the whole context
    /// (it then goes to `action`).
    fn action_local(&mut self, _command: Command, _ctx: &mut LocalContext<'_>) -> Option<bool> {
        None
    }

    fn update(&mut self, _ctx: &mut LogicContext<'_>) {}

    /// The update of a type whose descriptor says `local`.
    fn update_local(&mut self, _ctx: &mut LocalContext<'_>) {}

    /// For an entity whose body is a trigger volume, after each physics update that found a
    /// living character inside it: `entered` are those that came in this tick (ascending); the
    /// whole occupancy is the volume's (`Body::Trigger::inside`, in `ctx.physics`).
    fn touch(&mut self, _entered: &[EntityId], _ctx: &mut LogicContext<'_>) {}
}

/// Generates, from the one list of behaviours below, the entity types, the logic socket over
/// them and its dispatch.
macro_rules! behaviours {
    ($($variant:ident($logic:ty),)*) => {
        /// What an entity is: one type per behaviour (its logic socket's variant).
        #[derive(
            Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize,
        )]
        pub enum EntityType {
            $($variant,)*
        }

        impl EntityType {
            /// Every entity type, in declaration order.
            pub const ALL: &[EntityType] = &[$(EntityType::$variant,)*];

            pub fn descriptor(self) -> &'static Descriptor {
                match self {
                    $(EntityType::$variant => &<$logic as Behaviour>::DESCRIPTOR,)*
                }
            }
        }

        /// An entity's logic socket: one of the behaviours.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub enum LogicSocket {
            $($variant($logic),)*
        }

        $(impl From<$logic> for LogicSocket {
            fn from(logic: $logic) -> Self {
                LogicSocket::$variant(logic)
            }
        })*

        impl LogicSocket {
            pub fn entity_type(&self) -> EntityType {
                match self {
                    $(LogicSocket::$variant(_) => EntityType::$variant,)*
                }
            }

            pub fn get_value(&self, query: Query, index: usize) -> Value {
                match self {
                    $(LogicSocket::$variant(l) => l.get_value(query, index),)*
                }
            }

            /// Sets a logical property; returns false if this socket has no such property or
            /// the value has the wrong type.
            pub fn set_value(&mut self, query: Query, value: Value, index: usize) -> bool {
                match self {
                    $(LogicSocket::$variant(l) => l.set_value(query, value, index),)*
                }
            }

            /// Applies a command; returns false if this socket does not understand it.
            pub fn action(&mut self, command: Command, ctx: &mut LogicContext<'_>) -> bool {
                match self {
                    $(LogicSocket::$variant(l) => l.action(command, ctx),)*
                }
            }

            /// A command on the entity's own sockets (see [`Behaviour::action_local`]); `None`
            /// for a command that needs the whole context.
            pub fn action_local(
                &mut self,
                command: Command,
                ctx: &mut LocalContext<'_>,
            ) -> Option<bool> {
                match self {
                    $(LogicSocket::$variant(l) => l.action_local(command, ctx),)*
                }
            }

            /// The per-tick update (a local type's `update_local`, on its own sockets).
            pub fn update(&mut self, ctx: &mut LogicContext<'_>) {
                match self {
                    $(LogicSocket::$variant(l) => {
                        if <$logic as Behaviour>::DESCRIPTOR.local {
                            l.update_local(&mut ctx.local())
                        } else {
                            l.update(ctx)
                        }
                    })*
                }
            }

            /// The update of a local type ([`Descriptor::local`]); nothing for the others.
            pub fn update_local(&mut self, ctx: &mut LocalContext<'_>) {
                match self {
                    $(LogicSocket::$variant(l) => {
                        if <$logic as Behaviour>::DESCRIPTOR.local {
                            l.update_local(ctx)
                        }
                    })*
                }
            }

            pub fn touch(&mut self, entered: &[EntityId], ctx: &mut LogicContext<'_>) {
                match self {
                    $(LogicSocket::$variant(l) => l.touch(entered, ctx),)*
                }
            }
        }
    };
}

// The behaviours: adding an entity type is its file above plus one line here.
behaviours! {
    Player(PlayerLogic),
    Soldier(SoldierLogic),
    Elevator(ElevatorLogic),
    Weapon(WeaponLogic),
    Projectile(ProjectileLogic),
    GameRule(GameRuleLogic),
    Trigger(TriggerLogic),
    Hurt(HurtLogic),
    JumpPad(JumpPadLogic),
    Teleporter(TeleporterLogic),
    Pickup(PickupLogic),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_entity_type_declares_itself_consistently() {
        let mut names = std::collections::BTreeSet::new();
        for &t in EntityType::ALL {
            let d = t.descriptor();
            assert!(names.insert(d.name), "two types are called {}", d.name);
            assert_eq!(
                d.replicated.is_some(),
                d.model.is_some(),
                "{}: a replicated type is drawn, and only those",
                d.name
            );
            assert!(!(d.character && d.usable), "{}", d.name);
        }
        assert_eq!(EntityType::ALL.len(), 11);
        let e = EntityType::Elevator.descriptor();
        assert_eq!(
            (e.replicated, e.model, e.usable),
            (
                Some(EntityKind::Elevator),
                Some(ModelKind::ElevatorPlatform),
                true
            )
        );
        assert!(EntityType::Soldier.descriptor().character);
        assert!(
            !EntityType::Weapon.descriptor().updates && !EntityType::Trigger.descriptor().updates
        );
        let socket: LogicSocket = TriggerLogic {
            target: None,
            on_enter: None,
        }
        .into();
        assert_eq!(socket.entity_type(), EntityType::Trigger);
    }
}
