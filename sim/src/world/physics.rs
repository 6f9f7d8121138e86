//! The physics module: updates every physics socket once per tick. Movers first (carrying and
//! pushing characters; a squeezed rider stops the mover and takes crush damage), then characters
//! (collide-and-slide against the world, the movers and nearby characters found through the
//! broadphase; characters that can touch this tick form groups, moved in slot order within a
//! group and group by group in parallel on the world's pool, with the same result on any
//! number of threads), projectiles (swept, so they cannot tunnel; an impact explodes them), attached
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
        // One pass over the scene sorts out the bodies this update moves, each list in slot
        // order (a body's kind does not change during the update).
        let (mut mover_ids, mut character_ids, mut projectiles, mut attached, mut triggers) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for e in self.state.scene.iter() {
            let Some(p) = &e.physics else { continue };
            match (&p.body, &e.logic) {
                (Body::Mover { .. }, _) => mover_ids.push(e.id),
                (Body::Character { .. }, _) if e.kind.descriptor().character => {
                    character_ids.push(e.id)
                }
                (Body::Projectile { .. }, Some(LogicSocket::Projectile(_))) => {
                    projectiles.push(e.id)
                }
                (Body::Attached { .. }, _) if e.parent.is_some() => attached.push(e.id),
                (Body::Trigger { .. }, _) => triggers.push(e.id),
                _ => {}
            }
        }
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

        // Characters, against the world, the movers and living neighbours. A move never reaches
        // beyond a box around its start (the radii with skin, the tick's travel after gravity,
        // and below it the ground snap); two characters whose boxes do not
        // overlap cannot touch this tick. Characters linked by overlapping boxes form a group;
        // each group moves on its own, its members one by one in slot order against the others
        // as they are by then — exactly what moving everyone in slot order gives, since nothing
        // outside a group can touch it. Groups run in parallel on the world's pool, and the
        // result is the same on any number of threads.
        let gravity = self.config.gravity;
        let n = character_ids.len();
        let parallel = self.pool_for(n, 512);
        // Each character's body and life, and the box its move stays in (on the pool for a
        // crowd: reads only, collected in order).
        let scene = &self.state.scene;
        let body_of = |&id: &EntityId| -> (Option<MovingBody>, (DVec3, DVec3)) {
            let e = scene.get(id);
            match e.and_then(|e| e.physics.as_ref()).map(|p| &p.body) {
                Some(Body::Character { config, state }) => {
                    let travel = (state.velocity.length() + gravity.abs() * dt) * dt + 0.01;
                    let half = config.radii * (1.0 + 4.0 * config.skin)
                        + DVec3::new(travel, travel + config.snap_distance, travel);
                    let alive = e.is_some_and(super::effects::alive);
                    (Some((*config, *state, alive)), (state.position, half))
                }
                _ => (None, (DVec3::splat(f64::NAN), DVec3::ZERO)),
            }
        };
        let (bodies, boxes): (Vec<_>, Vec<_>) = match &parallel {
            Some(pool) => pool.install(|| {
                character_ids
                    .par_iter()
                    .with_min_len(256)
                    .map(body_of)
                    .unzip()
            }),
            None => character_ids.iter().map(body_of).unzip(),
        };
        // Who each character can touch (ascending), and the groups they link into. Columns of
        // a few metres keep a dense crowd's candidates few.
        let (mut near, mut near_of) = std::mem::take(&mut self.near_lists);
        match parallel {
            Some(pool) => pool.install(|| {
                self.broadphase.build(&boxes, 2.5, true);
                self.broadphase.neighbours(true, &mut near, &mut near_of);
            }),
            None => {
                self.broadphase.build(&boxes, 2.5, false);
                self.broadphase.neighbours(false, &mut near, &mut near_of);
            }
        }
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for i in 0..n {
            for &j in near[near_of[i].clone()].iter().filter(|&&j| j as usize > i) {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j as usize));
                parent[a.max(b)] = a.min(b);
            }
        }
        // The groups as one list of members (each group's ascending, groups in order of their
        // lowest member) and where each starts: two passes, no list per group.
        let mut group_of = vec![u32::MAX; n];
        let mut starts: Vec<usize> = vec![0];
        for i in (0..n).filter(|&i| bodies[i].is_some()) {
            let r = root(&mut parent, i);
            if group_of[r] == u32::MAX {
                group_of[r] = (starts.len() - 1) as u32;
                starts.push(0);
            }
            starts[group_of[r] as usize + 1] += 1;
        }
        let groups = starts.len() - 1;
        for g in 0..groups {
            starts[g + 1] += starts[g];
        }
        let mut fill = starts[..groups].to_vec();
        let mut members = vec![0usize; starts[groups]];
        for i in (0..n).filter(|&i| bodies[i].is_some()) {
            let g = group_of[root(&mut parent, i)] as usize;
            members[fill[g]] = i;
            fill[g] += 1;
        }
        // Each member's state, in the members' order (a group's members are one run of it);
        // its kept triangles (`MoveTris`) stay by slot, each taken by the one move that uses it.
        let slots = character_ids
            .iter()
            .map(|id| id.index as usize + 1)
            .max()
            .unwrap_or(0);
        if slots > self.move_tris.len() {
            self.move_tris.resize_with(slots, Default::default);
        }
        let mut states: Vec<CharacterState> = members
            .iter()
            .map(|&i| {
                bodies[i]
                    .as_ref()
                    .map(|b| b.1)
                    .unwrap_or_else(|| unreachable!())
            })
            .collect();
        let world = &self.octree;
        let kept = &self.move_tris;
        let movers = &shapes;
        let (char_ids, bodies, near_list, near_range) = (&character_ids, &bodies, &near, &near_of);
        let (members, starts) = (&members, &starts);
        // One group: its members in slot order, each against the living members it can touch,
        // as they are by then; `states` is the group's run.
        let move_group = |buffers: &mut GroupScratch, g: usize, states: &mut [CharacterState]| {
            let members = &members[starts[g]..starts[g + 1]];
            for (k, &i) in members.iter().enumerate() {
                buffers.obstacles.clear();
                for &j in &near_list[near_range[i].clone()] {
                    let j = j as usize;
                    let Some((config, _, true)) = &bodies[j] else {
                        continue;
                    };
                    let at = members.binary_search(&j).map_or_else(
                        |_| unreachable!("a neighbour is in the group"),
                        |m| states[m].position,
                    );
                    buffers.obstacles.push(BodyObstacle {
                        id: char_ids[j].index,
                        shape: BodyShape::Ellipsoid {
                            radii: config.radii,
                        },
                        centre: at,
                    });
                }
                let scene = CollisionScene {
                    world,
                    movers,
                    bodies: &buffers.obstacles,
                    ignore_body: Some(char_ids[i].index),
                    ignore_mover: None,
                };
                let config = bodies[i]
                    .as_ref()
                    .map(|b| b.0)
                    .unwrap_or_else(|| unreachable!());
                let query = &mut buffers.query;
                let mut carry = kept[char_ids[i].index as usize]
                    .lock()
                    .unwrap_or_else(|e| e.into_inner());
                std::mem::swap(&mut query.carry, &mut carry);
                crate::movement::walk(&config, &mut states[k], &scene, dt, gravity, query);
                std::mem::swap(&mut query.carry, &mut carry);
            }
        };
        // Groups `range`, whose members' run starts `states`.
        let move_groups = |buffers: &mut GroupScratch,
                           range: std::ops::Range<usize>,
                           mut states: &mut [CharacterState]| {
            for g in range {
                let size = starts[g + 1] - starts[g];
                let (s, rest_s) = std::mem::take(&mut states).split_at_mut(size);
                move_group(buffers, g, s);
                states = rest_s;
            }
        };
        // Each member is in one group, and each group's members only read one another, so the
        // groups can move in any order: on the pool, in runs of consecutive groups of about
        // equal size (some 32 per thread, so that the last ones leave a thread little idle time),
        // each run on its thread's buffers.
        match self.pool_for(groups, 1) {
            Some(pool) => {
                let per = (members.len() / (pool.current_num_threads() * 32)).max(64);
                let mut runs = Vec::new();
                let mut rest_s = states.as_mut_slice();
                let mut g0 = 0;
                while g0 < groups {
                    let mut g1 = g0 + 1;
                    while g1 < groups && starts[g1] - starts[g0] < per {
                        g1 += 1;
                    }
                    let size = starts[g1] - starts[g0];
                    let (s, after_s) = std::mem::take(&mut rest_s).split_at_mut(size);
                    runs.push((g0..g1, s));
                    rest_s = after_s;
                    g0 = g1;
                }
                // Each thread starts on its own share of the runs, the same share every tick, so
                // a character's data tends to stay in one core's caches; a thread done with its
                // share takes the runs left in the others', from their ends. Each run is moved
                // once, by whichever thread takes it.
                let runs: Vec<std::sync::Mutex<Option<_>>> = runs
                    .into_iter()
                    .map(|r| std::sync::Mutex::new(Some(r)))
                    .collect();
                let threads = pool.current_num_threads();
                let take = |r: usize| {
                    let run = runs[r].lock().unwrap_or_else(|e| e.into_inner()).take();
                    if let Some((range, s)) = run {
                        MOVE_BUFFERS.with_borrow_mut(|buffers| move_groups(buffers, range, s));
                    }
                };
                pool.broadcast(|ctx| {
                    let n = runs.len();
                    let t = ctx.index();
                    (t * n / threads..(t + 1) * n / threads).for_each(take);
                    (0..n).rev().for_each(take);
                });
            }
            _ => {
                let mut buffers = GroupScratch {
                    query: std::mem::take(&mut self.scratch),
                    obstacles: Vec::new(),
                };
                move_groups(&mut buffers, 0..groups, &mut states);
                self.scratch = std::mem::take(&mut buffers.query);
            }
        }
        self.near_lists = (near, near_of);
        // Everyone has moved: the new states go into the scene, and the index files them where
        // they are now (the projectiles below and the effects after the physics read it), in
        // slot order as `Scene::characters` lists them. Every character is a member (a body
        // that is not a character is not one).
        let mut member_of = vec![u32::MAX; n];
        for (k, &i) in members.iter().enumerate() {
            member_of[i] = k as u32;
        }
        // Character `i`'s entity takes its new state and gives its sphere.
        let place = |(i, e): (usize, &mut Option<&mut crate::scene::Entity>)| {
            let to = states.get(member_of[i] as usize)?;
            let e = e.as_deref_mut()?;
            let Some(Body::Character { config, state }) = e.physics.as_mut().map(|p| &mut p.body)
            else {
                return None;
            };
            *state = *to;
            Some((e.id, to.position, config.radii.max_element()))
        };
        let pool = self.pool_for(n, 2048);
        let mut each = self.state.scene.get_each_mut(&character_ids);
        let spheres: Vec<(EntityId, DVec3, f64)> = match pool {
            Some(pool) => pool.install(|| {
                each.par_iter_mut()
                    .enumerate()
                    .with_min_len(256)
                    .filter_map(place)
                    .collect()
            }),
            None => each.iter_mut().enumerate().filter_map(place).collect(),
        };
        self.index_character_spheres(&spheres);

        // Projectiles, against the world, the movers and the living characters that can be on
        // their path: those the index (just rebuilt) files within reach of the sphere around
        // the sweep, in slot order. A hit needs the projectile's centre within the body's
        // largest radius plus its own of the body's centre, so no body that could be hit is
        // left out, and the result is the sweep over every living character, without visiting
        // each of them per projectile.
        // Each projectile moves on its own body against what the characters' moves left, so on
        // the pool the obstacles are gathered and the sweeps run in parallel (each on its own
        // entity), and the explosions are asked for in slot order, as one by one.
        let (world, movers) = (&self.octree, &shapes);
        let sweep = |p: &mut crate::physics_socket::PhysicsSocket,
                     (owner, nearby): &(Option<u32>, Vec<BodyObstacle>),
                     scratch: &mut QueryScratch| {
            let scene = CollisionScene {
                world,
                movers,
                bodies: nearby,
                ignore_body: *owner,
                ignore_mover: None,
            };
            let hit = p.update(dt, 0.0, &scene, scratch);
            hit.map(|_| p.position())
        };
        let mut exploded: Vec<(EntityId, DVec3)> = Vec::new();
        match self.pool_for(projectiles.len(), 128) {
            Some(pool) => {
                let (scene, characters) = (&self.state.scene, &self.characters);
                let obstacles: Vec<Option<(Option<u32>, Vec<BodyObstacle>)>> = pool.install(|| {
                    projectiles
                        .par_iter()
                        .map_init(Vec::new, |found, &id| {
                            let mut nearby = Vec::new();
                            let owner =
                                projectile_obstacles(scene, characters, dt, id, found, &mut nearby);
                            owner.map(|owner| (owner, nearby))
                        })
                        .collect()
                });
                let mut each = self.state.scene.get_each_mut(&projectiles);
                exploded = pool.install(|| {
                    each.par_iter_mut()
                        .zip(&obstacles)
                        .filter_map(|(e, o)| {
                            let (e, o) = (e.as_deref_mut()?, o.as_ref()?);
                            let p = e.physics.as_mut()?;
                            let at = MOVE_BUFFERS.with_borrow_mut(|b| sweep(p, o, &mut b.query))?;
                            Some((e.id, at))
                        })
                        .collect()
                });
            }
            None => {
                let mut found = std::mem::take(&mut self.near);
                let mut obstacles = (None, Vec::new());
                for &id in &projectiles {
                    let (scene, characters) = (&self.state.scene, &self.characters);
                    let Some(owner) = projectile_obstacles(
                        scene,
                        characters,
                        dt,
                        id,
                        &mut found,
                        &mut obstacles.1,
                    ) else {
                        continue;
                    };
                    obstacles.0 = owner;
                    if let Some(p) = self
                        .state
                        .scene
                        .get_mut(id)
                        .and_then(|e| e.physics.as_mut())
                        && let Some(at) = sweep(p, &obstacles, &mut self.scratch)
                    {
                        exploded.push((id, at));
                    }
                }
                self.near = found;
            }
        }
        // Explode at the projectile's centre on contact, just off the surface, so the surface it
        // hit does not shield what is in front of it.
        effects.extend(
            exploded
                .into_iter()
                .map(|(projectile, point)| Effect::Explode { projectile, point }),
        );

        // Attached points follow their parent. Where no attached point hangs from another, the
        // loop changes nothing it reads, so on the pool the positions are computed in parallel
        // (each noting whether its parent is itself attached) and each written into its own
        // entity in parallel, as the loop would; if one is, the loop runs as it is.
        let follow = |scene: &crate::scene::Scene, id: EntityId| -> Option<(DVec3, bool)> {
            let e = scene.get(id)?;
            let (Some(parent), Some(Body::Attached { offset, .. })) =
                (e.parent, e.physics.as_ref().map(|p| &p.body))
            else {
                return None;
            };
            let pp = scene.get(parent)?.physics.as_ref()?;
            let (fwd, right) = pp.heading_axes();
            let at = pp.position() + right * offset.x + DVec3::Y * offset.y + fwd * offset.z;
            Some((at, matches!(pp.body, Body::Attached { .. })))
        };
        let written = self.pool_for(attached.len(), 512).is_some_and(|pool| {
            let scene = &self.state.scene;
            let at: Vec<Option<(DVec3, bool)>> = pool.install(|| {
                attached
                    .par_iter()
                    .with_min_len(256)
                    .map(|&id| follow(scene, id))
                    .collect()
            });
            if at.iter().flatten().any(|&(_, chained)| chained) {
                return false;
            }
            let mut each = self.state.scene.get_each_mut(&attached);
            if attached.len() <= 2048 {
                for (e, at) in each.iter_mut().zip(&at) {
                    if let (Some(e), Some((to, _))) = (e, at)
                        && let Some(p) = e.physics.as_mut()
                    {
                        p.set_position(*to);
                    }
                }
                return true;
            }
            pool.install(|| {
                each.par_iter_mut()
                    .with_min_len(256)
                    .zip(&at)
                    .for_each(|(e, at)| {
                        if let (Some(e), Some((to, _))) = (e, at)
                            && let Some(p) = e.physics.as_mut()
                        {
                            p.set_position(*to);
                        }
                    })
            });
            true
        });
        for &id in attached.iter().filter(|_| !written) {
            if let Some((at, _)) = follow(&self.state.scene, id)
                && let Some(p) = self
                    .state
                    .scene
                    .get_mut(id)
                    .and_then(|e| e.physics.as_mut())
            {
                p.set_position(at);
            }
        }

        // Trigger volumes: who is inside (ellipsoid box overlaps the volume), enter / exit.
        if triggers.is_empty() {
            return Vec::new();
        }
        let occupants: Vec<(EntityId, DVec3, DVec3)> = character_ids
            .iter()
            .filter(|&&id| self.is_alive(id))
            .filter_map(|&id| match self.body(id) {
                Some(Body::Character { config, state }) => Some((id, state.position, config.radii)),
                _ => None,
            })
            .collect();
        let mut touched = Vec::new();
        for &id in &triggers {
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

/// The living characters projectile `id` can meet this tick, as obstacles in slot order (into
/// `nearby`): those the index files within reach of the sphere around its sweep. Returns the
/// body its owner has (which it passes through), or `None` if `id` is not a projectile.
fn projectile_obstacles(
    scene: &crate::scene::Scene,
    characters: &crate::index::CharacterIndex,
    dt: f64,
    id: EntityId,
    found: &mut Vec<EntityId>,
    nearby: &mut Vec<BodyObstacle>,
) -> Option<Option<u32>> {
    let e = scene.get(id)?;
    let (
        Some(Body::Projectile {
            radius,
            position,
            velocity,
        }),
        Some(LogicSocket::Projectile(p)),
    ) = (e.physics.as_ref().map(|p| &p.body), e.logic.as_ref())
    else {
        return None;
    };
    let disp = *velocity * dt;
    characters.within(*position + disp * 0.5, disp.length() * 0.5 + *radius, found);
    found.sort_unstable();
    nearby.clear();
    nearby.extend(found.iter().filter_map(|&c| {
        let e = scene.get(c).filter(|e| super::effects::alive(e))?;
        match &e.physics.as_ref()?.body {
            Body::Character { config, state } => Some(BodyObstacle {
                id: c.index,
                shape: BodyShape::Ellipsoid {
                    radii: config.radii,
                },
                centre: state.position,
            }),
            _ => None,
        }
    }));
    Some(p.owner.map(|o| o.index))
}

/// A character as the move reads it: its shape, its state and whether it is alive.
type MovingBody = (CharacterConfig, CharacterState, bool);

/// A thread's buffers for moving groups of characters.
#[derive(Default)]
struct GroupScratch {
    query: QueryScratch,
    obstacles: Vec<BodyObstacle>,
}

thread_local! {
    /// The pool threads' buffers for the moves, kept from tick to tick (what they hold between
    /// two moves never changes a move).
    static MOVE_BUFFERS: std::cell::RefCell<GroupScratch> =
        std::cell::RefCell::new(GroupScratch::default());
}
