//! Gameplay events a tick produces, in the order they happened. They are the world's only output
//! besides its state: the network layer turns them into reliable messages stamped with the tick.

use engine_protocol::EntityId;
use engine_protocol::messages::{DeathCause, ElevatorPhase};
use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::command::Command;
use engine_content::PickupItem;

/// Why a client's command was not applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RejectReason {
    /// The sender does not control the entity it addressed.
    NotOwner,
    /// The entity does not exist (any more).
    NoSuchEntity,
    /// A value was NaN or infinite.
    NonFinite,
    /// The entity's logic does not take this command.
    Unsupported,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Event {
    Spawned {
        entity: EntityId,
    },
    Despawned {
        entity: EntityId,
    },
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
        position: DVec3,
    },
    Fired {
        shooter: EntityId,
        weapon: EntityId,
    },
    /// A hitscan shot; `target` is the entity hit, if any (else the world or nothing).
    Hit {
        shooter: EntityId,
        target: Option<EntityId>,
        point: Option<DVec3>,
    },
    Exploded {
        projectile: EntityId,
        point: DVec3,
    },
    TriggerEnter {
        trigger: EntityId,
        entity: EntityId,
    },
    TriggerExit {
        trigger: EntityId,
        entity: EntityId,
    },
    Elevator {
        elevator: EntityId,
        state: ElevatorPhase,
        floor: u32,
    },
    /// A mover stopped rather than squeeze `rider` into geometry.
    Crushed {
        mover: EntityId,
        rider: EntityId,
    },
    MatchOver {
        winner: Option<EntityId>,
        frags: u32,
    },
    MatchRestarted,
    /// A jump pad threw `entity` (when it stepped on).
    Launched {
        pad: EntityId,
        entity: EntityId,
    },
    /// A teleporter moved `entity`'s centre from `from` to `to`, facing `yaw`.
    Teleported {
        teleporter: EntityId,
        entity: EntityId,
        from: DVec3,
        to: DVec3,
        yaw: f64,
    },
    /// `entity` took `amount` of `item` from `pickup`.
    PickedUp {
        pickup: EntityId,
        entity: EntityId,
        item: PickupItem,
        amount: f32,
    },
    CommandRejected {
        entity: EntityId,
        command: Command,
        reason: RejectReason,
    },
}
