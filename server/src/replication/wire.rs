//! Sim-to-wire translation: the protocol's names for the simulation's events, an entity's
//! snapshot state and a name safe to send. (An entity type's replicated kind and model come from
//! its behaviour's `Descriptor`; the render socket already speaks the wire's model and animation
//! kinds.) Pure functions;
//! what a client hears and when is the replicator's business (`mod.rs`), not this file's.

use engine_protocol::EntityId;
use engine_protocol::messages::{
    GameEvent, MAX_ENTITY_NAME_LEN, PickupItem as WireItem, RejectCode,
};
use engine_protocol::snapshot::EntityState;
use glam::{Quat, Vec3};

use engine_sim::events::{Event, RejectReason};
use engine_sim::logic::PickupItem;
use engine_sim::physics_socket::{Body, PhysicsSocket};
use engine_sim::render_socket::RenderSocket;

/// The snapshot state (before quantisation) of an entity with render and physics sockets, at
/// `tick`.
pub fn entity_state(
    id: EntityId,
    render: &RenderSocket,
    physics: &PhysicsSocket,
    tick: u32,
) -> EntityState {
    let rotation = match physics.body {
        Body::Character { .. } => Quat::from_rotation_y(physics.yaw as f32),
        Body::Projectile { velocity, .. } if velocity.length_squared() > 1e-12 => {
            Quat::from_rotation_arc(Vec3::Z, velocity.as_vec3().normalize())
        }
        _ => Quat::IDENTITY,
    };
    EntityState {
        id,
        position: physics.position().as_vec3(),
        rotation,
        velocity: physics.velocity().as_vec3(),
        animation: render.animation as u8,
        animation_start: render.animation_start.min(tick as u64) as u32,
    }
}

/// A name safe to send: control characters replaced, at most `MAX_ENTITY_NAME_LEN` bytes.
pub fn wire_name(name: &str) -> String {
    let mut out = String::new();
    for c in name.chars() {
        let c = if c.is_control() { '?' } else { c };
        if out.len() + c.len_utf8() > MAX_ENTITY_NAME_LEN {
            break;
        }
        out.push(c);
    }
    out
}

fn f3(v: glam::DVec3) -> [f32; 3] {
    v.as_vec3().to_array()
}

/// The wire form of a world event, and the entities it is about (a client hears an event when
/// it knows one of them; `None` entities make it global).
pub fn wire_event(e: &Event) -> Option<(GameEvent, [Option<EntityId>; 2])> {
    Some(match *e {
        Event::Spawned { .. } | Event::Despawned { .. } => return None,
        Event::TriggerEnter { .. } | Event::TriggerExit { .. } => return None,
        Event::Damaged {
            target,
            amount,
            source,
            health,
        } => (
            GameEvent::Damaged {
                target,
                amount,
                source,
                health,
            },
            [Some(target), source],
        ),
        Event::Died {
            victim,
            killer,
            cause,
        } => (
            GameEvent::Died {
                victim,
                killer,
                cause,
            },
            [Some(victim), killer],
        ),
        Event::Respawned { entity, position } => (
            GameEvent::Respawned {
                entity,
                position: f3(position),
            },
            [Some(entity), None],
        ),
        Event::Fired { shooter, weapon } => {
            (GameEvent::Fired { shooter, weapon }, [Some(shooter), None])
        }
        Event::Hit {
            shooter,
            target,
            point,
        } => (
            GameEvent::Hit {
                shooter,
                target,
                point: point.map(f3),
            },
            [Some(shooter), target],
        ),
        Event::Exploded { projectile, point } => (
            GameEvent::Exploded {
                projectile,
                point: f3(point),
            },
            [Some(projectile), None],
        ),
        Event::Elevator {
            elevator,
            state,
            floor,
        } => (
            GameEvent::Elevator {
                elevator,
                phase: state,
                floor,
            },
            [Some(elevator), None],
        ),
        Event::Crushed { mover, rider } => (
            GameEvent::Crushed { mover, rider },
            [Some(mover), Some(rider)],
        ),
        Event::MatchOver { winner, frags } => (GameEvent::MatchOver { winner, frags }, [None; 2]),
        Event::MatchRestarted => (GameEvent::MatchRestarted, [None; 2]),
        Event::Launched { pad, entity } => (
            GameEvent::Launched { pad, entity },
            [Some(entity), Some(pad)],
        ),
        Event::Teleported {
            teleporter,
            entity,
            from,
            to,
            yaw,
        } => (
            GameEvent::Teleported {
                teleporter,
                entity,
                from: f3(from),
                to: f3(to),
                yaw: yaw as f32,
            },
            [Some(entity), Some(teleporter)],
        ),
        Event::PickedUp {
            pickup,
            entity,
            item,
            amount,
        } => (
            GameEvent::PickedUp {
                pickup,
                entity,
                item: match item {
                    PickupItem::Health => WireItem::Health,
                    PickupItem::Ammo => WireItem::Ammo,
                    PickupItem::Armour => WireItem::Armour,
                },
                amount,
            },
            [Some(entity), Some(pickup)],
        ),
        Event::CommandRejected { entity, reason, .. } => (
            GameEvent::Rejected {
                entity,
                reason: match reason {
                    RejectReason::NotOwner => RejectCode::NotOwner,
                    RejectReason::NoSuchEntity => RejectCode::NoSuchEntity,
                    RejectReason::NonFinite => RejectCode::NonFinite,
                    RejectReason::Unsupported => RejectCode::Unsupported,
                },
            },
            [Some(entity), None],
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine_protocol::messages::DeathCause;

    #[test]
    fn names_are_made_safe_to_send() {
        assert_eq!(wire_name("soldier\n1"), "soldier?1");
        let long = "é".repeat(100);
        let w = wire_name(&long);
        assert!(w.len() <= MAX_ENTITY_NAME_LEN && w.chars().all(|c| c == 'é'));
    }

    #[test]
    fn events_name_the_entities_they_concern() {
        let a = EntityId::new(1, 0);
        let b = EntityId::new(2, 0);
        let (e, about) = wire_event(&Event::Died {
            victim: a,
            killer: Some(b),
            cause: DeathCause::Damage,
        })
        .unwrap();
        assert_eq!(
            e,
            GameEvent::Died {
                victim: a,
                killer: Some(b),
                cause: DeathCause::Damage,
            }
        );
        assert_eq!(about, [Some(a), Some(b)]);
        assert!(wire_event(&Event::Spawned { entity: a }).is_none());
        let (_, global) = wire_event(&Event::MatchRestarted).unwrap();
        assert_eq!(global, [None, None]);
    }
}
