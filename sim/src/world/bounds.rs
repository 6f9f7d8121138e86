//! The world's floor (issue 15): a character below the map's kill height has fallen out of the
//! world and dies (`DeathCause::FellOutOfWorld`); its body is held at the kill height until it
//! respawns, instead of falling forever. A projectile below the kill height can hit nothing
//! any more and is removed. Runs after the physics update, so a body dies on the tick it
//! crosses the kill height.

use engine_protocol::EntityId;
use engine_protocol::messages::DeathCause;
use glam::DVec3;

use super::World;
use crate::command::Command;
use crate::events::Event;
use crate::logic::{Effect, Query, Value};
use crate::physics_socket::Body;

impl World {
    pub(super) fn enforce_kill_height(
        &mut self,
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) {
        let kill = self.state.kill_height;
        let mut lost = Vec::new();
        for e in self.state.scene.iter_mut() {
            let Some(p) = e.physics.as_mut() else {
                continue;
            };
            let below = p.position().y < kill;
            if !below {
                continue;
            }
            match &mut p.body {
                Body::Character { state, .. } => {
                    let alive = e.logic.as_ref().map(|l| l.get_value(Query::Alive, 0));
                    if alive == Some(Value::Bool(true)) {
                        self.state.stats.fell_out_of_world += 1;
                        effects.push(Effect::Command {
                            target: e.id,
                            command: Command::Kill {
                                cause: DeathCause::FellOutOfWorld,
                            },
                        });
                    } else {
                        // Dead (or without vitals): rests on the kill plane until it respawns.
                        state.position.y = kill;
                        state.velocity = DVec3::ZERO;
                        self.placed.push((e.id, state.position));
                    }
                }
                Body::Projectile { .. } => lost.push(e.id),
                _ => {}
            }
        }
        for id in lost {
            self.remove_lost(id, events);
        }
    }

    fn remove_lost(&mut self, projectile: EntityId, events: &mut Vec<Event>) {
        self.state.stats.projectiles_lost += 1;
        for id in self.state.scene.despawn(projectile) {
            events.push(Event::Despawned { entity: id });
        }
    }
}
