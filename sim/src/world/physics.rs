//! The physics module: updates every physics socket once per tick. Movers first (carrying and
//! pushing characters; a squeezed rider stops the mover and takes crush damage), then characters
//! (collide-and-slide against the world, the movers and nearby characters found through the
//! broadphase), projectiles (swept, so they cannot tunnel; an impact explodes them), attached
//! points (children follow their parent), and trigger volumes (who is inside; enter / exit
//! events).

use engine_protocol::EntityId;
use glam::DVec3;

use super::World;
use crate::events::Event;
use crate::logic::{Effect, LogicSocket};
use crate::movement::{Crush, step_movers};
use rayon::prelude::*;

use crate::physics::character::{CharacterConfig, CharacterState};
use crate::physics::collision_scene::{
    BodyObstacle, BodyShape, CollisionScene, MoverShape, QueryScratch,
};
use crate::physics::movers::MovableBody;
use crate::physics::volumes::box_touches;
use crate::physics_socket::Body;

impl World {
    fn body(&self, id: EntityId) -> Option<&Body> {
        self.state
            .scene
            .get(id)
            .and_then(|e| e.physics.as_ref())
            .map(|p| &p.body)
    }

    fn body_mut(&mut self, id: EntityId) -> Option<&mut Body> {
        self.state
            .scene
            .get_mut(id)
            .and_then(|e| e.physics.as_mut())
            .map(|p| &mut p.body)
    }

    /// Returns the trigger volumes with someone inside, each with who entered this tick (their
    /// logic's `touch` runs after the kill height).
    pub(super) fn physics_update(
        &mut self,
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) -> Vec<(EntityId, Vec<EntityId>)> {
        let dt = self.config.dt();
        let ids = self.state.scene.ids();

        // Movers.
        let mover_ids: Vec<EntityId> = ids
            .iter()
            .copied()
            .filter(|&id| matches!(self.body(id), Some(Body::Mover { .. })))
            .collect();
        let character_ids: Vec<EntityId> = ids
            .iter()
            .copied()
            .filter(|&id| {
                self.state.scene.get(id).is_some_and(|e| {
                    e.kind.descriptor().character
                        && matches!(
                            e.physics.as_ref().map(|p| &p.body),
                            Some(Body::Character { .. })
                        )
                })
            })
            .collect();
        let mut shapes: Vec<MoverShape> = mover_ids
            .iter()
            .filter_map(|&id| match self.body(id) {
                Some(Body::Mover { shape }) => Some(shape.clone()),
                _ => None,
            })
            .collect();
        // The characters as the movers see them, only on ticks when something moves.
        if shapes.iter().any(|s| s.velocity != DVec3::ZERO) {
            let mut bodies: Vec<MovableBody> = character_ids
                .iter()
                .filter_map(|&id| match self.body(id) {
                    Some(Body::Character { config, state }) => Some(MovableBody {
                        id: id.index,
                        radii: config.radii,
                        state: *state,
                    }),
                    _ => None,
                })
                .collect();
            let crushed = step_movers(
                &self.octree,
                &mut shapes,
                &mut bodies,
                dt,
                &mut self.scratch,
            );
            // `bodies` was built from `character_ids` in order, one for one.
            for (id, b) in character_ids.iter().zip(&bodies) {
                if let Some(Body::Character { state, .. }) = self.body_mut(*id) {
                    state.position = b.state.position;
                }
            }
            for Crush { mover, body } in crushed {
                let mover = mover_ids[mover];
                if let Some(&rider) = character_ids.iter().find(|c| c.index == body) {
                    events.push(Event::Crushed { mover, rider });
                    let per_s = match self.state.scene.get(mover).and_then(|e| e.logic.as_ref()) {
                        Some(LogicSocket::Elevator(l)) => l.crush_damage_per_s,
                        _ => 0.0,
                    };
                    effects.push(Effect::Damage {
                        target: rider,
                        amount: per_s * dt as f32,
                        source: Some(mover),
                    });
                }
            }
        }
        for (id, shape) in mover_ids.iter().zip(&shapes) {
            if let Some(Body::Mover { shape: s }) = self.body_mut(*id) {
                s.offset = shape.offset;
            }
        }

        // Characters, against the world, the movers and living neighbours.
        let spheres: Vec<(DVec3, f64)> = character_ids
            .iter()
            .map(|&id| match self.body(id) {
                Some(Body::Character { config, state }) => (
                    state.position,
                    config.radii.max_element() + state.velocity.length() * dt,
                ),
                _ => (DVec3::splat(f64::NAN), 0.0),
            })
            .collect();
        // Crowds are dense: cells of a few metres keep the spheres per cell few.
        self.broadphase.build(&spheres, 2.5);
        // A character with no other character within reach moves against the world and the
        // movers alone: a pure function of its own state, run in parallel on the world's pool.
        // The others move after them, one by one in slot order, against their neighbours as
        // they are by then. Reach is symmetric (sphere against sphere), so no lone mover is
        // anyone's neighbour, and the result is the same as moving everyone in slot order, on
        // any number of threads.
        let mut neighbours = Vec::new();
        // The crowded characters, each with the range of its candidates in `near`.
        let mut crowded: Vec<(usize, std::ops::Range<usize>)> = Vec::new();
        let mut near: Vec<u32> = Vec::new();
        let mut alone = Vec::new();
        for (i, &(centre, reach)) in spheres.iter().enumerate() {
            self.broadphase.query_sphere(centre, reach, &mut neighbours);
            if neighbours.iter().any(|&j| j as usize != i) {
                let start = near.len();
                near.extend_from_slice(&neighbours);
                crowded.push((i, start..near.len()));
            } else {
                alone.push(i);
            }
        }
        let gravity = self.config.gravity;
        let lone: Vec<(usize, CharacterConfig, CharacterState)> = alone
            .iter()
            .filter_map(|&i| match self.body(character_ids[i]) {
                Some(Body::Character { config, state }) => Some((i, *config, *state)),
                _ => None,
            })
            .collect();
        let world = &self.octree;
        let movers = &shapes;
        let char_ids = &character_ids;
        let step =
            |scratch: &mut QueryScratch,
             (i, config, mut state): (usize, CharacterConfig, CharacterState)| {
                let scene = CollisionScene {
                    world,
                    movers,
                    bodies: &[],
                    ignore_body: Some(char_ids[i].index),
                    ignore_mover: None,
                };
                crate::movement::walk(&config, &mut state, &scene, dt, gravity, scratch);
                (i, state)
            };
        let moved: Vec<(usize, CharacterState)> = match &self.pool {
            Some(pool) if pool.current_num_threads() > 1 && lone.len() > 1 => pool.install(|| {
                lone.into_par_iter()
                    .with_min_len(32)
                    .map_init(QueryScratch::default, step)
                    .collect()
            }),
            _ => lone
                .into_iter()
                .map(|l| step(&mut self.scratch, l))
                .collect(),
        };
        for (i, state) in moved {
            if let Some(Body::Character { state: s, .. }) = self.body_mut(character_ids[i]) {
                *s = state;
            }
        }
        let mut obstacles = Vec::new();
        for (i, candidates) in crowded {
            let id = character_ids[i];
            obstacles.clear();
            for &j in &near[candidates] {
                let other = character_ids[j as usize];
                if other == id || !self.is_alive(other) {
                    continue;
                }
                if let Some(Body::Character { config, state }) = self.body(other) {
                    obstacles.push(BodyObstacle {
                        id: other.index,
                        shape: BodyShape::Ellipsoid {
                            radii: config.radii,
                        },
                        centre: state.position,
                    });
                }
            }
            let Some(e) = self.state.scene.get_mut(id) else {
                continue;
            };
            let Some(physics) = e.physics.as_mut() else {
                continue;
            };
            let scene = CollisionScene {
                world: &self.octree,
                movers: &shapes,
                bodies: &obstacles,
                ignore_body: Some(id.index),
                ignore_mover: None,
            };
            physics.update(dt, gravity, &scene, &mut self.scratch);
        }

        // Projectiles (against the world, the movers and every living character; the obstacle
        // list is only built when something is in flight).
        let any_projectile = ids
            .iter()
            .any(|&id| matches!(self.body(id), Some(Body::Projectile { .. })));
        let living: Vec<BodyObstacle> = if !any_projectile {
            Vec::new()
        } else {
            character_ids
                .iter()
                .filter(|&&id| self.is_alive(id))
                .filter_map(|&id| match self.body(id) {
                    Some(Body::Character { config, state }) => Some(BodyObstacle {
                        id: id.index,
                        shape: BodyShape::Ellipsoid {
                            radii: config.radii,
                        },
                        centre: state.position,
                    }),
                    _ => None,
                })
                .collect()
        };
        for &id in ids.iter().filter(|_| any_projectile) {
            let Some(e) = self.state.scene.get(id) else {
                continue;
            };
            let (Some(Body::Projectile { .. }), Some(LogicSocket::Projectile(p))) =
                (e.physics.as_ref().map(|p| &p.body), e.logic.as_ref())
            else {
                continue;
            };
            let owner = p.owner.map(|o| o.index);
            let scene = CollisionScene {
                world: &self.octree,
                movers: &shapes,
                bodies: &living,
                ignore_body: owner,
                ignore_mover: None,
            };
            let Some(physics) = self
                .state
                .scene
                .get_mut(id)
                .and_then(|e| e.physics.as_mut())
            else {
                continue;
            };
            let hit = physics.update(dt, 0.0, &scene, &mut self.scratch);
            let new_pos = physics.position();
            if hit.is_some() {
                // Explode at the projectile's centre on contact, just off the surface, so the
                // surface it hit does not shield what is in front of it.
                effects.push(Effect::Explode {
                    projectile: id,
                    point: new_pos,
                });
            }
        }

        // Attached points follow their parent.
        for &id in &ids {
            let Some(e) = self.state.scene.get(id) else {
                continue;
            };
            let (Some(parent), Some(Body::Attached { offset, .. })) =
                (e.parent, e.physics.as_ref().map(|p| &p.body))
            else {
                continue;
            };
            let offset = *offset;
            let Some(pp) = self
                .state
                .scene
                .get(parent)
                .and_then(|p| p.physics.as_ref())
            else {
                continue;
            };
            let (fwd, right) = pp.heading_axes();
            let at = pp.position() + right * offset.x + DVec3::Y * offset.y + fwd * offset.z;
            if let Some(p) = self
                .state
                .scene
                .get_mut(id)
                .and_then(|e| e.physics.as_mut())
            {
                p.set_position(at);
            }
        }

        // Trigger volumes: who is inside (ellipsoid box overlaps the volume), enter / exit.
        let occupants: Vec<(EntityId, DVec3, DVec3)> = character_ids
            .iter()
            .filter(|&&id| self.is_alive(id))
            .filter_map(|&id| match self.body(id) {
                Some(Body::Character { config, state }) => Some((id, state.position, config.radii)),
                _ => None,
            })
            .collect();
        let mut touched = Vec::new();
        for &id in &ids {
            let Some(Body::Trigger {
                centre,
                half_extents,
                inside: was_inside,
            }) = self.body_mut(id)
            else {
                continue;
            };
            let inside: Vec<EntityId> = occupants
                .iter()
                .filter(|(_, c, r)| box_touches(*centre, *half_extents, *c, *r))
                .map(|o| o.0)
                .collect();
            let entered: Vec<EntityId> = inside
                .iter()
                .copied()
                .filter(|who| !was_inside.contains(who))
                .collect();
            for &entity in &entered {
                events.push(Event::TriggerEnter {
                    trigger: id,
                    entity,
                });
            }
            for &entity in was_inside.iter().filter(|who| !inside.contains(who)) {
                events.push(Event::TriggerExit {
                    trigger: id,
                    entity,
                });
            }
            if !inside.is_empty() {
                touched.push((id, entered));
            }
            *was_inside = inside;
        }
        touched
    }
}
