//! Effects: what logic updates ask the world to do to other entities, applied in order after
//! each phase: damage (and kill credit), firing (hitscan, rewound to the shooter's view within
//! `max_unlag_ms`, or a launched projectile), use, respawn, explosions, the match restart, and
//! what the map's volumes do: a jump pad's throw, a teleporter's send (never into the world or
//! another body) and a pickup's gift.

use engine_protocol::EntityId;
use glam::DVec3;

use super::World;
use crate::command::{Command, ViewTime};
use crate::events::Event;
use crate::lagcomp::rewind_time;
use crate::logic::{Behaviour, Effect, LogicSocket, PickupItem, ProjectileLogic, WeaponKind};
use crate::physics::triangle::Ray;
use crate::physics_socket::{Body, PhysicsCommand, PhysicsSocket};
use crate::scene::Entity;

/// What a shot's ray meets that no effect changes ([`World::shot_path`]): the distance to the
/// static world's nearest hit (infinite if none) and the characters along the ray up to it.
struct ShotPath {
    wall: f64,
    near: Vec<EntityId>,
    /// The range it was cast to, and the index's epoch it was read at.
    range: f64,
    epoch: u64,
}

/// A shot's unit direction, if its origin and direction can make one.
fn aim(origin: DVec3, direction: DVec3) -> Option<DVec3> {
    (origin.is_finite() && direction.is_finite() && direction.length_squared() >= 1e-12)
        .then(|| direction.normalize())
}

/// Whether the entity is a living player or soldier.
pub(super) fn alive(e: &Entity) -> bool {
    match e.logic.as_ref() {
        Some(LogicSocket::Player(p)) => p.vitals.alive,
        Some(LogicSocket::Soldier(s)) => s.vitals.alive,
        _ => false,
    }
}

impl World {
    fn command(
        &mut self,
        target: EntityId,
        command: Command,
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) {
        self.with_logic(target, effects, events, |logic, ctx| {
            logic.action(command, ctx);
        });
    }

    pub(super) fn is_alive(&self, id: EntityId) -> bool {
        self.state.scene.get(id).is_some_and(alive)
    }

    /// Applies queued effects in order (effects may queue more; bounded so a feedback loop cannot
    /// hang the tick).
    pub(super) fn apply_effects(&mut self, effects: &mut Vec<Effect>, events: &mut Vec<Event>) {
        let mut rounds = 0;
        while !effects.is_empty() && rounds < 8 {
            rounds += 1;
            let batch = std::mem::take(effects);
            let mut paths = self.shot_paths(&batch);
            for (k, effect) in batch.into_iter().enumerate() {
                match effect {
                    Effect::Damage {
                        target,
                        amount,
                        source,
                    } => self.damage(target, amount, source, effects, events),
                    Effect::Fire {
                        weapon,
                        shooter,
                        origin,
                        direction,
                        view,
                    } => {
                        let path = paths.get_mut(k).and_then(Option::take);
                        let shot = (origin, direction, view, path);
                        self.fire(weapon, shooter, shot, effects, events)
                    }
                    Effect::Use { user } => self.use_nearby(user, effects, events),
                    Effect::Command { target, command } => {
                        self.command(target, command, effects, events)
                    }
                    Effect::Respawn { entity } => self.respawn(entity, events),
                    Effect::Explode { projectile, point } => {
                        self.explode(projectile, point, effects, events)
                    }
                    Effect::RestartMatch => self.restart_match(events),
                    Effect::Launch {
                        target,
                        velocity,
                        pad: _,
                    } => self.launch(target, velocity),
                    Effect::Teleport {
                        target,
                        feet,
                        yaw,
                        velocity,
                        teleporter,
                    } => self.teleport(target, feet, yaw, velocity, teleporter, events),
                    Effect::Give {
                        target,
                        item,
                        amount,
                        pickup,
                    } => self.give(target, item, amount, pickup, events),
                }
            }
        }
        if !effects.is_empty() {
            self.state.stats.effects_dropped += effects.len() as u64;
            effects.clear();
        }
    }

    fn damage(
        &mut self,
        target: EntityId,
        amount: f32,
        source: Option<EntityId>,
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) {
        let was_alive = self.is_alive(target);
        self.command(target, Command::Damage { amount, source }, effects, events);
        if was_alive && !self.is_alive(target) {
            // Credit the kill to the player behind the source (a weapon's or projectile's owner).
            let killer = source.map(|s| self.owner_of(s));
            if let Some(k) = killer
                && k != target
                && let Some(Entity {
                    logic: Some(LogicSocket::Player(p)),
                    ..
                }) = self.state.scene.get_mut(k)
            {
                p.frags += 1;
            }
        }
    }

    /// The entity responsible for `id`: a weapon's or projectile's owner, else itself.
    fn owner_of(&self, id: EntityId) -> EntityId {
        match self.state.scene.get(id).and_then(|e| e.logic.as_ref()) {
            Some(LogicSocket::Weapon(w)) => w.owner.unwrap_or(id),
            Some(LogicSocket::Projectile(p)) => p.owner.unwrap_or(id),
            _ => id,
        }
    }

    /// The paths of a batch's hitscan shots, by position in the batch, cast at once on the
    /// world's pool when there are enough of them (else empty: each shot casts its own). A
    /// path reads only the static world and the character index, so it is what the shot would
    /// cast when its turn comes unless an earlier effect rebuilt the index (a respawn's spawn
    /// search may), which the shot sees by the index's epoch and casts again. A shot whose
    /// weapon cannot fire by then (an earlier shot of the batch took its last round) leaves
    /// its path unused.
    fn shot_paths(&self, batch: &[Effect]) -> Vec<Option<ShotPath>> {
        const AT_LEAST: usize = 64;
        let Some(pool) = self.pool_for(batch.len(), AT_LEAST) else {
            return Vec::new();
        };
        let tick = self.state.tick;
        let shots: Vec<(usize, DVec3, DVec3, f64)> = batch
            .iter()
            .enumerate()
            .filter_map(|(k, e)| {
                let Effect::Fire {
                    weapon,
                    origin,
                    direction,
                    ..
                } = e
                else {
                    return None;
                };
                let dir = aim(*origin, *direction)?;
                match self.state.scene.get(*weapon)?.logic.as_ref()? {
                    LogicSocket::Weapon(w) if w.can_fire(tick) => match w.kind {
                        WeaponKind::Hitscan { range, .. } => Some((k, *origin, dir, range)),
                        WeaponKind::Launcher { .. } => None,
                    },
                    _ => None,
                }
            })
            .collect();
        if shots.len() <= AT_LEAST {
            return Vec::new();
        }
        use rayon::prelude::*;
        let cast: Vec<(usize, ShotPath)> = pool.install(|| {
            shots
                .par_iter()
                .map(|&(k, origin, dir, range)| (k, self.shot_path(origin, dir, range)))
                .collect()
        });
        let mut paths: Vec<Option<ShotPath>> = Vec::new();
        paths.resize_with(batch.len(), || None);
        for (k, path) in cast {
            paths[k] = Some(path);
        }
        paths
    }

    /// What a shot's ray meets that no effect changes: the static world's nearest hit, and
    /// the characters the index files along the ray up to it.
    fn shot_path(&self, origin: DVec3, dir: DVec3, range: f64) -> ShotPath {
        let ray = Ray::new(origin, dir, range);
        let wall = self.octree.cast_ray(&ray).map_or(f64::INFINITY, |h| h.t);
        let mut near = Vec::new();
        self.characters
            .along_ray(origin, dir, wall.min(range), &mut near);
        ShotPath {
            wall,
            near,
            range,
            epoch: self.index_epoch,
        }
    }

    /// Resolves a shot `(origin, direction, view, its path if cast already)`: hitscan finds the
    /// nearest hit over the world and every living body (as they were at the shooter's `view`,
    /// within `max_unlag_ms`); a launcher spawns a projectile.
    fn fire(
        &mut self,
        weapon: EntityId,
        shooter: EntityId,
        (origin, direction, view, path): (DVec3, DVec3, Option<ViewTime>, Option<ShotPath>),
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) {
        let Some(dir) = aim(origin, direction) else {
            return;
        };
        let tick = self.state.tick;
        let kind = match self
            .state
            .scene
            .get_mut(weapon)
            .and_then(|e| e.logic.as_mut())
        {
            Some(LogicSocket::Weapon(w)) => {
                if !w.try_fire(tick) {
                    return;
                }
                w.kind
            }
            _ => return,
        };
        events.push(Event::Fired { shooter, weapon });
        match kind {
            WeaponKind::Hitscan { damage, range } => {
                let path = path
                    .filter(|p| p.epoch == self.index_epoch && p.range == range)
                    .unwrap_or_else(|| self.shot_path(origin, dir, range));
                let (target, point) = match view {
                    Some(v) => self.hitscan_at(v, shooter, origin, dir, range, path),
                    None => self.hitscan(shooter, origin, dir, range, path),
                };
                events.push(Event::Hit {
                    shooter,
                    target,
                    point,
                });
                if let Some(t) = target {
                    effects.push(Effect::Damage {
                        target: t,
                        amount: damage,
                        source: Some(weapon),
                    });
                }
            }
            WeaponKind::Launcher {
                speed,
                damage,
                radius,
            } => {
                let expires_at = tick + self.config.ticks(5.0);
                let logic = ProjectileLogic {
                    owner: Some(shooter),
                    damage,
                    radius,
                    expires_at,
                };
                let id = self.state.scene.spawn(|id| {
                    Entity::new(id, ProjectileLogic::DESCRIPTOR.name, logic).with_physics(
                        PhysicsSocket::new(Body::Projectile {
                            radius: 0.1,
                            position: origin,
                            velocity: dir * speed,
                        }),
                    )
                });
                events.push(Event::Spawned { entity: id });
            }
        }
    }

    /// Nearest hit of a ray over the static world and every living character except `ignore`:
    /// the entity hit (if an entity is nearest) and the hit point (if anything was hit), from
    /// the ray's `path` ([`Self::shot_path`]).
    fn hitscan(
        &self,
        ignore: EntityId,
        origin: DVec3,
        dir: DVec3,
        range: f64,
        path: ShotPath,
    ) -> (Option<EntityId>, Option<DVec3>) {
        let ray = Ray::new(origin, dir, range);
        let mut best_t = path.wall;
        let mut best = None;
        for &id in &path.near {
            if id == ignore || !self.is_alive(id) {
                continue;
            }
            if let Some(t) = self
                .state
                .scene
                .get(id)
                .and_then(|e| e.physics.as_ref())
                .and_then(|p| p.cast_ray(&ray))
                && t < best_t
            {
                best_t = t;
                best = Some(id);
            }
        }
        (best, best_t.is_finite().then(|| ray.at(best_t)))
    }

    /// Hitscan as the shooter saw it: the characters where they were at `view` (interpolated
    /// between recorded ticks), rewound at most `max_unlag_ms`; the static world is the same
    /// at every tick. A view at or after the present, or with lag compensation off, is the
    /// present's hitscan. A target dead at the rewound tick, or dead now, is not hit.
    fn hitscan_at(
        &mut self,
        view: ViewTime,
        ignore: EntityId,
        origin: DVec3,
        dir: DVec3,
        range: f64,
        path: ShotPath,
    ) -> (Option<EntityId>, Option<DVec3>) {
        // During this tick's effects the characters stand where the last tick left them.
        let present = self.state.tick.saturating_sub(1);
        let max_ticks = self.config.max_unlag_ms / 1e3 * self.config.tick_rate as f64;
        let wanted = view.ticks();
        let Some(at) =
            rewind_time(wanted, present, max_ticks).filter(|_| self.state.lag.capacity() > 0)
        else {
            return self.hitscan(ignore, origin, dir, range, path);
        };
        let s = &mut self.state.stats;
        s.lagcomp_shots += 1;
        s.lagcomp_rewind_ticks += (present as f64 - at).round() as u64;
        if wanted < at {
            s.lagcomp_capped += 1;
        }
        let ray = Ray::new(origin, dir, range);
        let wall = path.wall;
        let scene = &self.state.scene;
        let alive_now = |id: EntityId| scene.get(id).is_some_and(alive);
        let hit = self
            .state
            .lag
            .cast(at, &ray, wall.min(range), ignore, alive_now);
        match hit {
            Some(h) => (Some(h.target), Some(ray.at(h.t))),
            None => (None, wall.is_finite().then(|| ray.at(wall))),
        }
    }

    /// Use: call the elevator whose platform or trigger the user stands in or next to.
    fn use_nearby(&mut self, user: EntityId, effects: &mut Vec<Effect>, events: &mut Vec<Event>) {
        let Some(at) = self
            .state
            .scene
            .get(user)
            .and_then(|e| e.physics.as_ref())
            .map(|p| p.position())
        else {
            return;
        };
        let reach = DVec3::new(1.5, 2.5, 1.5);
        let scene = &self.state.scene;
        let target = self
            .state
            .usables
            .iter()
            .filter_map(|&id| scene.get(id))
            .find_map(|e| match (e.physics.as_ref().map(|p| &p.body), &e.logic) {
                (Some(Body::Mover { shape }), Some(LogicSocket::Elevator(_))) => {
                    let b = shape.world_bounds();
                    let near = (at - (b.min - reach)).min_element() >= 0.0
                        && ((b.max + reach) - at).min_element() >= 0.0;
                    near.then_some(e.id)
                }
                (
                    Some(Body::Trigger {
                        centre,
                        half_extents,
                        ..
                    }),
                    Some(LogicSocket::Trigger(t)),
                ) => {
                    let inside = ((at - *centre).abs() - *half_extents).max_element() <= 0.0;
                    t.target.filter(|_| inside)
                }
                _ => None,
            });
        if let Some(t) = target {
            self.command(t, Command::Use, effects, events);
        }
    }

    fn respawn(&mut self, entity: EntityId, events: &mut Vec<Event>) {
        let (feet, yaw) = match self.state.scene.get(entity).and_then(|e| e.logic.as_ref()) {
            Some(LogicSocket::Player(_)) => self.free_spawn(Some(entity)),
            Some(LogicSocket::Soldier(s)) => (s.spawn, s.spawn_yaw),
            _ => return,
        };
        let Some(e) = self.state.scene.get_mut(entity) else {
            return;
        };
        let weapon = match &mut e.logic {
            Some(LogicSocket::Player(p)) => {
                p.vitals.revive();
                p.weapon
            }
            Some(LogicSocket::Soldier(s)) => {
                s.vitals.revive();
                s.next_waypoint = 0;
                s.weapon
            }
            _ => None,
        };
        let mut position = feet;
        if let Some(p) = e.physics.as_mut() {
            if let Body::Character { config, .. } = &p.body {
                position = feet + DVec3::new(0.0, config.centre_above_feet(), 0.0);
            }
            p.action(PhysicsCommand::Teleport(position));
            p.set_angle(yaw, 0.0);
            self.placed.push((entity, position));
        }
        if let Some(Entity {
            logic: Some(LogicSocket::Weapon(w)),
            ..
        }) = weapon.and_then(|w| self.state.scene.get_mut(w))
        {
            w.refill();
        }
        events.push(Event::Respawned { entity, position });
    }

    /// A jump pad's throw: the living body takes the velocity and leaves the ground.
    fn launch(&mut self, target: EntityId, velocity: DVec3) {
        if !(self.is_alive(target) && velocity.is_finite()) {
            return;
        }
        if let Some(Body::Character { state, .. }) = self
            .state
            .scene
            .get_mut(target)
            .and_then(|e| e.physics.as_mut())
            .map(|p| &mut p.body)
        {
            crate::logic::jump_pad::apply_throw(state, velocity);
        }
    }

    /// A teleporter's send: the living body stands at `feet` (or the nearest free spot around
    /// it) facing `yaw`, with `velocity`; when every spot is taken it stays, and the teleporter
    /// tries again next tick.
    fn teleport(
        &mut self,
        target: EntityId,
        feet: DVec3,
        yaw: f64,
        velocity: DVec3,
        teleporter: EntityId,
        events: &mut Vec<Event>,
    ) {
        if !(self.is_alive(target) && feet.is_finite() && velocity.is_finite()) {
            return;
        }
        let Some(spot) = self.free_spot_near(feet, Some(target)) else {
            return;
        };
        let Some(p) = self
            .state
            .scene
            .get_mut(target)
            .and_then(|e| e.physics.as_mut())
        else {
            return;
        };
        let Body::Character { config, state } = &mut p.body else {
            return;
        };
        let from = state.position;
        let to = spot + DVec3::new(0.0, config.centre_above_feet(), 0.0);
        crate::logic::teleporter::apply_send(state, to, velocity);
        let pitch = p.pitch;
        p.set_angle(yaw, pitch);
        self.placed.push((target, to));
        events.push(Event::Teleported {
            teleporter,
            entity: target,
            from,
            to,
            yaw: p.yaw,
        });
    }

    /// A pickup's gift: health and armour up to their maxima, rounds up to a full magazine.
    fn give(
        &mut self,
        target: EntityId,
        item: PickupItem,
        amount: f32,
        pickup: EntityId,
        events: &mut Vec<Event>,
    ) {
        let added = match item {
            PickupItem::Health | PickupItem::Armour => {
                match self
                    .state
                    .scene
                    .get_mut(target)
                    .and_then(|e| e.logic.as_mut())
                {
                    Some(LogicSocket::Player(p)) => p.vitals.give(item, amount),
                    Some(LogicSocket::Soldier(s)) => s.vitals.give(item, amount),
                    _ => 0.0,
                }
            }
            PickupItem::Ammo => {
                let weapon = match self.state.scene.get(target).and_then(|e| e.logic.as_ref()) {
                    Some(LogicSocket::Player(p)) if p.vitals.alive => p.weapon,
                    Some(LogicSocket::Soldier(s)) if s.vitals.alive => s.weapon,
                    _ => None,
                };
                match weapon
                    .and_then(|w| self.state.scene.get_mut(w))
                    .and_then(|e| e.logic.as_mut())
                {
                    Some(LogicSocket::Weapon(w)) => w.give(amount.round().max(0.0) as u32) as f32,
                    _ => 0.0,
                }
            }
        };
        events.push(Event::PickedUp {
            pickup,
            entity: target,
            item,
            amount: added,
        });
    }

    /// Radius damage around `point` (linear fall-off, walls shield), then the projectile goes.
    fn explode(
        &mut self,
        projectile: EntityId,
        point: DVec3,
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) {
        let Some(Entity {
            logic: Some(LogicSocket::Projectile(p)),
            ..
        }) = self.state.scene.get(projectile)
        else {
            return;
        };
        let (damage, radius) = (p.damage, p.radius);
        events.push(Event::Exploded { projectile, point });
        let mut victims = Vec::new();
        let mut near = std::mem::take(&mut self.near);
        self.characters.within(point, radius, &mut near);
        for &id in &near {
            let Some(e) = self.state.scene.get(id) else {
                continue;
            };
            let Some(phys) = &e.physics else { continue };
            let d = phys.position().distance(point);
            if d >= radius {
                continue;
            }
            let to = phys.position() - point;
            let shielded = to.length() > 1e-6
                && self
                    .octree
                    .cast_ray(&Ray::new(point, to / to.length(), to.length()))
                    .is_some();
            if !shielded {
                victims.push((e.id, damage * (1.0 - (d / radius) as f32)));
            }
        }
        self.near = near;
        for (target, amount) in victims {
            if amount > 0.0 {
                effects.push(Effect::Damage {
                    target,
                    amount,
                    source: Some(projectile),
                });
            }
        }
        // Credit survives the projectile: resolve damage now, before it is despawned.
        self.apply_effects(effects, events);
        for id in self.state.scene.despawn(projectile) {
            events.push(Event::Despawned { entity: id });
        }
    }

    fn restart_match(&mut self, events: &mut Vec<Event>) {
        let players: Vec<EntityId> = self
            .state
            .scene
            .iter()
            .filter(|e| matches!(e.logic, Some(LogicSocket::Player(_))))
            .map(|e| e.id)
            .collect();
        for id in &players {
            if let Some(Entity {
                logic: Some(LogicSocket::Player(p)),
                ..
            }) = self.state.scene.get_mut(*id)
            {
                p.frags = 0;
                p.deaths = 0;
            }
            self.respawn(*id, events);
        }
        events.push(Event::MatchRestarted);
    }
}
