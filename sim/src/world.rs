//! The core: the scene, the physics and logic modules, the tick counter and the random numbers,
//! stepped by `World::step(tick, inputs) -> events`, plus save / load of the whole state.
//!
//! Order of one tick: apply the queued commands (validated: the sender must control the entity,
//! values must be finite, amounts are clamped) → logic update of every entity in id order →
//! effects → physics update (movers, characters, projectiles, attached points, triggers) →
//! effects → events. No clock and no I/O: the result depends only on the state and the inputs.

use std::collections::BTreeMap;

use engine_content::{EntityKind, MapData};
use engine_protocol::EntityId;
use engine_protocol::messages::PlayerStatus;
use glam::{DQuat, DVec3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::events::{Event, RejectReason};
use super::index::CharacterIndex;
use super::lagcomp::{LagHistory, rewind_time};
use super::logic::{
    Command, Effect, GameRuleLogic, LogicContext, LogicSocket, PlayerLogic, ProjectileLogic,
    SoldierLogic, TriggerLogic, ViewTime, WeaponKind, WeaponLogic,
};
use super::physics::character::{CharacterConfig, CharacterState};
use super::physics::octree::{OctreeError, PhysicsOctree};
use super::physics::scene::{CollisionScene, QueryScratch};
use super::physics::triangle::Ray;
use super::physics_socket::{Body, PhysicsSocket};
use super::render_socket::{ModelId, RenderSocket};
use super::rng::SimRng;
use super::scene::{Entity, EntityType, Scene};

// The physics module's per-tick update lives beside the core it updates.
#[path = "physics_module.rs"]
mod physics_module;

/// A connected client (or a local bot) that may control one entity.
pub type ClientId = u32;

/// One command from a client for an entity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Input {
    pub client: ClientId,
    pub entity: EntityId,
    pub command: Command,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldConfig {
    pub tick_rate: u32,
    pub gravity: f64,
    pub frag_limit: u32,
    /// Match length; 0 for none.
    pub time_limit_s: f64,
    pub restart_delay_s: f64,
    pub respawn_delay_s: f64,
    /// Spawn the map's soldiers.
    pub soldiers: bool,
    pub seed: u64,
    /// Lag compensation: how far back (ms) a client's hitscan shot may be resolved, at the
    /// render time its input frame names; 0 turns it off (shots resolve on the present).
    pub max_unlag_ms: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            tick_rate: 60,
            gravity: 9.81,
            frag_limit: 20,
            time_limit_s: 600.0,
            restart_delay_s: 5.0,
            respawn_delay_s: 2.0,
            soldiers: true,
            seed: 2011,
            max_unlag_ms: 250.0,
        }
    }
}

impl WorldConfig {
    pub fn dt(&self) -> f64 {
        1.0 / self.tick_rate as f64
    }

    pub fn ticks(&self, seconds: f64) -> u64 {
        (seconds * self.tick_rate as f64).round().max(0.0) as u64
    }

    /// Ticks of hit volumes the lag compensation keeps: at least one second, and the cap.
    fn lag_history_ticks(&self) -> usize {
        if self.max_unlag_ms <= 0.0 {
            return 0;
        }
        let cap = (self.max_unlag_ms / 1e3 * self.tick_rate as f64).ceil() as usize + 2;
        cap.max(self.tick_rate as usize)
    }
}

#[derive(Debug, Error)]
pub enum WorldError {
    #[error("map {map}: {source}")]
    Octree { map: String, source: OctreeError },
    #[error(
        "map {map}: no player spawn (expected at least one node with extras {{\"entity\": \"player_spawn\"}})"
    )]
    NoSpawns { map: String },
    #[error("map {map}: elevator '{name}' has no platform mesh")]
    MoverWithoutMesh { map: String, name: String },
    #[error("tick rate must be within 1..=1000, got {0}")]
    TickRate(u32),
    #[error("saved state is not readable: {0}")]
    Decode(String),
    #[error("saved state belongs to map {saved}, not {loaded}")]
    WrongMap { saved: String, loaded: String },
}

/// Counters of what the world did with its input.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct WorldStats {
    pub commands_applied: u64,
    pub commands_clamped: u64,
    pub rejected_not_owner: u64,
    pub rejected_no_entity: u64,
    pub rejected_non_finite: u64,
    pub rejected_unsupported: u64,
    /// Effects still queued after the bounded number of rounds in one tick (a feedback loop
    /// between entities); they are dropped, and counted here.
    pub effects_dropped: u64,
    /// Hitscan shots resolved at a past tick (lag compensation), the ticks they rewound in all,
    /// and how many wanted more than `max_unlag_ms` (rewound that far only).
    pub lagcomp_shots: u64,
    pub lagcomp_rewind_ticks: u64,
    pub lagcomp_capped: u64,
}

/// Everything that changes while the world runs; saved and restored whole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct State {
    map_digest: String,
    tick: u64,
    scene: Scene,
    rng: SimRng,
    controllers: BTreeMap<ClientId, EntityId>,
    next_spawn: usize,
    rule: Option<EntityId>,
    /// Elevators and triggers: what `use` can reach (fixed once the map is populated).
    usables: Vec<EntityId>,
    stats: WorldStats,
    /// Characters' hit volumes of the recent ticks (lag compensation).
    lag: LagHistory,
}

#[derive(Debug)]
pub struct World {
    pub config: WorldConfig,
    octree: PhysicsOctree,
    /// Player spawn points: feet position and heading.
    spawns: Vec<(DVec3, f64)>,
    state: State,
    scratch: QueryScratch,
    broadphase: super::physics::broadphase::Broadphase,
    characters: CharacterIndex,
    near: Vec<EntityId>,
}

/// Height of the eyes above the ellipsoid centre.
pub const EYE_HEIGHT: f64 = 0.7;

pub(crate) fn v3(a: [f32; 3]) -> DVec3 {
    DVec3::from(a.map(f64::from))
}

fn yaw_of(rotation: [f32; 4]) -> f64 {
    let q = DQuat::from_array(rotation.map(f64::from));
    let f = q * DVec3::Z;
    f.x.atan2(f.z)
}

impl World {
    /// Loads the map's static world into the physics octree and brings its entity markers to
    /// life: elevators, triggers, soldiers (when enabled) and the game rule.
    pub fn new(map: &MapData, config: WorldConfig) -> Result<Self, WorldError> {
        if !(1..=1000).contains(&config.tick_rate) {
            return Err(WorldError::TickRate(config.tick_rate));
        }
        let octree = crate::map::static_world(map)?;
        let spawns: Vec<(DVec3, f64)> = map
            .entities
            .iter()
            .filter(|e| matches!(e.kind, EntityKind::PlayerSpawn))
            .map(|e| (v3(e.transform.translation), yaw_of(e.transform.rotation)))
            .collect();
        if spawns.is_empty() {
            return Err(WorldError::NoSpawns {
                map: map.source.clone(),
            });
        }
        let mut world = Self {
            octree,
            spawns,
            state: State {
                map_digest: map.digest_hex(),
                tick: 0,
                scene: Scene::new(),
                rng: SimRng::new(config.seed),
                controllers: BTreeMap::new(),
                next_spawn: 0,
                rule: None,
                usables: Vec::new(),
                stats: WorldStats::default(),
                lag: LagHistory::new(config.lag_history_ticks()),
            },
            scratch: QueryScratch::default(),
            broadphase: Default::default(),
            characters: CharacterIndex::default(),
            near: Vec::new(),
            config,
        };
        world.populate(map)?;
        Ok(world)
    }

    fn populate(&mut self, map: &MapData) -> Result<(), WorldError> {
        let cfg = self.config.clone();
        let mut elevators: BTreeMap<String, EntityId> = BTreeMap::new();
        for e in crate::map::elevators(map, &cfg)? {
            let name = e.name.clone();
            let id = self.state.scene.spawn(|id| Entity {
                id,
                name: e.name,
                kind: EntityType::Elevator,
                parent: None,
                render: Some(RenderSocket::new(ModelId::ElevatorPlatform)),
                physics: Some(PhysicsSocket::new(Body::Mover { shape: e.shape })),
                logic: Some(LogicSocket::Elevator(e.logic)),
            });
            elevators.insert(name, id);
        }
        for marker in &map.entities {
            match &marker.kind {
                EntityKind::Trigger {
                    half_extents,
                    target,
                    action,
                    floor,
                } => {
                    let target_id = target.as_ref().and_then(|t| elevators.get(t).copied());
                    let on_enter = match (action.as_deref(), floor) {
                        (Some("call"), Some(f)) => Some(Command::Call { floor: *f }),
                        (Some("use"), _) => Some(Command::Use),
                        _ => None,
                    };
                    let centre = v3(marker.transform.translation);
                    self.state.scene.spawn(|id| Entity {
                        id,
                        name: marker.name.clone(),
                        kind: EntityType::Trigger,
                        parent: None,
                        render: None,
                        physics: Some(PhysicsSocket::new(Body::Trigger {
                            centre,
                            half_extents: v3(*half_extents),
                        })),
                        logic: Some(LogicSocket::Trigger(TriggerLogic {
                            target: target_id,
                            on_enter,
                            inside: Vec::new(),
                        })),
                    });
                }
                EntityKind::SoldierSpawn { waypoints } if cfg.soldiers => {
                    let feet = v3(marker.transform.translation);
                    let id = self.add_soldier(
                        feet,
                        yaw_of(marker.transform.rotation),
                        waypoints.iter().map(|w| v3(*w)).collect(),
                    );
                    if let Some(e) = self.state.scene.get_mut(id) {
                        e.name = marker.name.clone();
                    }
                }
                _ => {}
            }
        }
        self.state.usables = self
            .state
            .scene
            .iter()
            .filter(|e| matches!(e.kind, EntityType::Elevator | EntityType::Trigger))
            .map(|e| e.id)
            .collect();
        let rule = GameRuleLogic::new(
            cfg.frag_limit,
            cfg.ticks(cfg.time_limit_s),
            cfg.ticks(cfg.restart_delay_s),
        );
        self.state.rule = Some(self.state.scene.spawn(|id| Entity {
            id,
            name: "game_rule".into(),
            kind: EntityType::GameRule,
            parent: None,
            render: None,
            physics: None,
            logic: Some(LogicSocket::GameRule(rule)),
        }));
        Ok(())
    }

    /// Where a joining or respawning player appears: the next spawn point in rotation whose spot
    /// no other character occupies; when every spawn point is taken (more players than spawns),
    /// the first free spot on rings 1.2 m apart around them that is clear of the world and has
    /// ground under it. Bodies never appear inside each other or inside walls.
    fn free_spawn(&mut self, exclude: Option<EntityId>) -> (DVec3, f64) {
        let config = CharacterConfig::default();
        let lift = DVec3::new(0.0, config.radii.y * (1.0 + config.skin) + 1e-3, 0.0);
        let occupied: Vec<DVec3> = self
            .state
            .scene
            .iter()
            .filter(|e| Some(e.id) != exclude)
            .filter_map(|e| match e.physics.as_ref().map(|p| &p.body) {
                Some(Body::Character { state, .. }) => Some(state.position),
                _ => None,
            })
            .collect();
        let apart = 2.0 * config.radii.x + 0.2;
        let free_of_bodies = |centre: DVec3| {
            occupied.iter().all(|p| {
                let d = *p - centre;
                d.x * d.x + d.z * d.z >= apart * apart || d.y.abs() >= 2.0 * config.radii.y + 0.2
            })
        };
        let n = self.spawns.len();
        let base = self.state.next_spawn;
        for k in 0..n {
            let (feet, yaw) = self.spawns[(base + k) % n];
            if free_of_bodies(feet + lift) {
                self.state.next_spawn = base + k + 1;
                return (feet, yaw);
            }
        }
        self.state.next_spawn = base + 1;
        let scene = CollisionScene::world_only(&self.octree);
        for ring in 1..=6 {
            for k in 0..n {
                let (feet, yaw) = self.spawns[(base + k) % n];
                for step in 0..8 {
                    let (sin, cos) = (f64::from(step) * std::f64::consts::FRAC_PI_4).sin_cos();
                    let spot = feet + DVec3::new(cos, 0.0, sin) * (1.2 * f64::from(ring));
                    let centre = spot + lift;
                    if !free_of_bodies(centre)
                        || scene.clearance(centre, config.radii, &mut self.scratch)
                            < 1.0 + config.skin
                    {
                        continue;
                    }
                    let down = Ray::new(centre, DVec3::NEG_Y, config.radii.y + 0.3);
                    if self.octree.cast_ray(&down).is_some() {
                        return (spot, yaw);
                    }
                }
            }
        }
        self.spawns[base % n]
    }

    fn spawn_character(
        &mut self,
        name: &str,
        kind: EntityType,
        model: ModelId,
        feet: DVec3,
        yaw: f64,
        logic: LogicSocket,
    ) -> EntityId {
        let config = CharacterConfig::default();
        let centre = feet + DVec3::new(0.0, config.radii.y * (1.0 + config.skin) + 1e-3, 0.0);
        let mut physics = PhysicsSocket::new(Body::Character {
            config,
            state: CharacterState::new(centre),
        });
        physics.set_angle(yaw, 0.0);
        self.state.scene.spawn(|id| Entity {
            id,
            name: name.to_string(),
            kind,
            parent: None,
            render: Some(RenderSocket::new(model)),
            physics: Some(physics),
            logic: Some(logic),
        })
    }

    fn spawn_weapon(
        &mut self,
        owner: EntityId,
        kind: WeaponKind,
        ammo: u32,
        cooldown_ticks: u64,
    ) -> EntityId {
        let mut logic = WeaponLogic::new(kind, ammo, cooldown_ticks);
        logic.owner = Some(owner);
        let at = self
            .state
            .scene
            .get(owner)
            .and_then(|e| e.physics.as_ref())
            .map_or(DVec3::ZERO, |p| p.position());
        self.state.scene.spawn(|id| Entity {
            id,
            name: "weapon".into(),
            kind: EntityType::Weapon,
            parent: Some(owner),
            render: None,
            physics: Some(PhysicsSocket::new(Body::Attached {
                offset: DVec3::new(0.25, 0.5, 0.3),
                position: at,
            })),
            logic: Some(LogicSocket::Weapon(logic)),
        })
    }

    /// Adds a player for `client` at the next spawn point (round robin) with a hitscan rifle.
    pub fn add_player(&mut self, client: ClientId) -> EntityId {
        if let Some(&id) = self.state.controllers.get(&client) {
            return id;
        }
        let (feet, yaw) = self.free_spawn(None);
        let logic = PlayerLogic::new(self.config.ticks(self.config.respawn_delay_s));
        let id = self.spawn_character(
            &format!("player_{client}"),
            EntityType::Player,
            ModelId::Player,
            feet,
            yaw,
            LogicSocket::Player(logic),
        );
        let weapon = self.spawn_weapon(
            id,
            WeaponKind::Hitscan {
                damage: 25.0,
                range: 200.0,
            },
            50,
            self.config.ticks(0.25),
        );
        if let Some(Entity {
            logic: Some(LogicSocket::Player(p)),
            ..
        }) = self.state.scene.get_mut(id)
        {
            p.weapon = Some(weapon);
        }
        self.state.controllers.insert(client, id);
        id
    }

    /// Adds a soldier standing at `feet` facing `yaw` that patrols `waypoints` (feet positions),
    /// with its hitscan rifle.
    pub fn add_soldier(&mut self, feet: DVec3, yaw: f64, waypoints: Vec<DVec3>) -> EntityId {
        let logic = SoldierLogic::new(
            feet,
            yaw,
            waypoints,
            self.config.ticks(self.config.respawn_delay_s * 2.0),
        );
        let id = self.spawn_character(
            "soldier",
            EntityType::Soldier,
            ModelId::Soldier,
            feet,
            yaw,
            LogicSocket::Soldier(logic),
        );
        let weapon = self.spawn_weapon(
            id,
            WeaponKind::Hitscan {
                damage: 8.0,
                range: 60.0,
            },
            1_000_000,
            self.config.ticks(0.6),
        );
        if let Some(Entity {
            logic: Some(LogicSocket::Soldier(s)),
            ..
        }) = self.state.scene.get_mut(id)
        {
            s.weapon = Some(weapon);
        }
        id
    }

    /// Removes the client's player (and its weapon).
    pub fn remove_player(&mut self, client: ClientId) -> Vec<EntityId> {
        match self.state.controllers.remove(&client) {
            Some(id) => self.state.scene.despawn(id),
            None => Vec::new(),
        }
    }

    /// Replaces what the entity's weapon fires (and refills it).
    pub fn set_weapon(&mut self, holder: EntityId, kind: WeaponKind, ammo: u32, cooldown_s: f64) {
        let weapon = match self.state.scene.get(holder).and_then(|e| e.logic.as_ref()) {
            Some(LogicSocket::Player(p)) => p.weapon,
            Some(LogicSocket::Soldier(s)) => s.weapon,
            _ => None,
        };
        let cooldown = self.config.ticks(cooldown_s);
        if let Some(Entity {
            logic: Some(LogicSocket::Weapon(w)),
            ..
        }) = weapon.and_then(|w| self.state.scene.get_mut(w))
        {
            *w = WeaponLogic {
                owner: w.owner,
                ..WeaponLogic::new(kind, ammo, cooldown)
            };
        }
    }

    pub fn tick(&self) -> u64 {
        self.state.tick
    }

    pub fn scene(&self) -> &Scene {
        &self.state.scene
    }

    /// Mutable scene access for tools and tests that set up situations; gameplay goes through
    /// `step`.
    pub fn scene_mut(&mut self) -> &mut Scene {
        &mut self.state.scene
    }

    pub fn octree(&self) -> &PhysicsOctree {
        &self.octree
    }

    pub fn stats(&self) -> WorldStats {
        self.state.stats
    }

    pub fn controlled_by(&self, client: ClientId) -> Option<EntityId> {
        self.state.controllers.get(&client).copied()
    }

    pub fn rule(&self) -> Option<EntityId> {
        self.state.rule
    }

    /// A player's vitals and its weapon's ammunition, as its HUD shows them; `None` when
    /// `player` is not a player.
    pub fn player_status(&self, player: EntityId) -> Option<PlayerStatus> {
        let scene = &self.state.scene;
        let Some(LogicSocket::Player(p)) = scene.get(player)?.logic.as_ref() else {
            return None;
        };
        let (ammo, max_ammo) = p
            .weapon
            .and_then(|w| scene.get(w))
            .and_then(|w| match &w.logic {
                Some(LogicSocket::Weapon(w)) => Some((w.ammo, w.max_ammo)),
                _ => None,
            })
            .unwrap_or((0, 0));
        let max_health = p.vitals.max_health.max(0.0);
        Some(PlayerStatus {
            health: p.vitals.health.clamp(0.0, max_health),
            max_health,
            ammo: ammo.min(max_ammo),
            max_ammo,
            alive: p.vitals.alive,
        })
    }

    /// Advances the world to `tick` (normally `self.tick() + 1`) with `inputs`.
    pub fn step(&mut self, tick: u64, inputs: &[Input]) -> Vec<Event> {
        self.state.tick = tick;
        let mut events = Vec::new();
        let mut effects = Vec::new();
        self.characters.rebuild(&self.state.scene);
        for input in inputs {
            self.apply_input(input, &mut effects, &mut events);
        }
        for id in self.state.scene.ids() {
            // Weapons and triggers have no per-tick logic: skip moving their sockets around.
            let idle = matches!(
                self.state.scene.get(id).and_then(|e| e.logic.as_ref()),
                None | Some(LogicSocket::Weapon(_) | LogicSocket::Trigger(_))
            );
            if !idle {
                self.with_logic(id, &mut effects, &mut events, |logic, ctx| {
                    logic.update(ctx)
                });
            }
        }
        self.apply_effects(&mut effects, &mut events);
        self.physics_update(&mut effects, &mut events);
        self.characters.rebuild(&self.state.scene);
        self.apply_effects(&mut effects, &mut events);
        self.state.lag.record(tick, &self.state.scene);
        events
    }

    fn reject(&mut self, input: &Input, reason: RejectReason, events: &mut Vec<Event>) {
        let s = &mut self.state.stats;
        match reason {
            RejectReason::NotOwner => s.rejected_not_owner += 1,
            RejectReason::NoSuchEntity => s.rejected_no_entity += 1,
            RejectReason::NonFinite => s.rejected_non_finite += 1,
            RejectReason::Unsupported => s.rejected_unsupported += 1,
        }
        events.push(Event::CommandRejected {
            entity: input.entity,
            command: input.command,
            reason,
        });
    }

    fn apply_input(&mut self, input: &Input, effects: &mut Vec<Effect>, events: &mut Vec<Event>) {
        if self.state.controllers.get(&input.client) != Some(&input.entity) {
            let reason = if self.state.scene.contains(input.entity) {
                RejectReason::NotOwner
            } else {
                RejectReason::NoSuchEntity
            };
            return self.reject(input, reason, events);
        }
        if !self.state.scene.contains(input.entity) {
            return self.reject(input, RejectReason::NoSuchEntity, events);
        }
        let mut command = input.command;
        match &mut command {
            Command::Move {
                forward, strafe, ..
            } => {
                if !(forward.is_finite() && strafe.is_finite()) {
                    return self.reject(input, RejectReason::NonFinite, events);
                }
                if forward.abs() > 1.0 || strafe.abs() > 1.0 {
                    *forward = forward.clamp(-1.0, 1.0);
                    *strafe = strafe.clamp(-1.0, 1.0);
                    self.state.stats.commands_clamped += 1;
                }
            }
            Command::Look { yaw, pitch } => {
                if !(yaw.is_finite() && pitch.is_finite()) {
                    return self.reject(input, RejectReason::NonFinite, events);
                }
            }
            // Clients may not deal damage or call elevators remotely; those come from the world.
            Command::Damage { .. } | Command::Call { .. } => {
                return self.reject(input, RejectReason::Unsupported, events);
            }
            Command::Jump | Command::Fire | Command::Use | Command::Respawn | Command::View(_) => {}
        }
        let mut accepted = false;
        self.with_logic(input.entity, effects, events, |logic, ctx| {
            accepted = logic.action(command, ctx)
        });
        if accepted {
            self.state.stats.commands_applied += 1;
        } else {
            self.reject(input, RejectReason::Unsupported, events);
        }
    }

    /// Runs `f` on the entity's logic socket with its own render and physics sockets taken out
    /// of the scene (so the rest of the scene can be read), then puts them back.
    pub(super) fn with_logic(
        &mut self,
        id: EntityId,
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
        f: impl FnOnce(&mut LogicSocket, &mut LogicContext<'_>),
    ) {
        let Some(e) = self.state.scene.get_mut(id) else {
            return;
        };
        let Some(mut logic) = e.logic.take() else {
            return;
        };
        let mut physics = e.physics.take();
        let mut render = e.render.take();
        {
            let mut ctx = LogicContext {
                tick: self.state.tick,
                dt: self.config.dt(),
                me: id,
                physics: physics.as_mut(),
                render: render.as_mut(),
                scene: &self.state.scene,
                world: &self.octree,
                rng: &mut self.state.rng,
                characters: &self.characters,
                effects,
                events,
            };
            f(&mut logic, &mut ctx);
        }
        if let Some(e) = self.state.scene.get_mut(id) {
            e.logic = Some(logic);
            e.physics = physics;
            e.render = render;
        }
    }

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

    fn is_alive(&self, id: EntityId) -> bool {
        match self.state.scene.get(id).and_then(|e| e.logic.as_ref()) {
            Some(LogicSocket::Player(p)) => p.vitals.alive,
            Some(LogicSocket::Soldier(s)) => s.vitals.alive,
            _ => false,
        }
    }

    /// Applies queued effects in order (effects may queue more; bounded so a feedback loop cannot
    /// hang the tick).
    fn apply_effects(&mut self, effects: &mut Vec<Effect>, events: &mut Vec<Event>) {
        let mut rounds = 0;
        while !effects.is_empty() && rounds < 8 {
            rounds += 1;
            let batch = std::mem::take(effects);
            for effect in batch {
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
                    } => self.fire(weapon, shooter, origin, direction, view, effects, events),
                    Effect::Use { user } => self.use_nearby(user, effects, events),
                    Effect::Command { target, command } => {
                        self.command(target, command, effects, events)
                    }
                    Effect::Respawn { entity } => self.respawn(entity, events),
                    Effect::Explode { projectile, point } => {
                        self.explode(projectile, point, effects, events)
                    }
                    Effect::RestartMatch => self.restart_match(events),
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

    /// Resolves a shot: hitscan finds the nearest hit over the world and every living body (as
    /// they were at the shooter's `view`, within `max_unlag_ms`); a launcher spawns a projectile.
    #[allow(
        clippy::too_many_arguments,
        reason = "one effect's fields, passed through"
    )]
    fn fire(
        &mut self,
        weapon: EntityId,
        shooter: EntityId,
        origin: DVec3,
        direction: DVec3,
        view: Option<ViewTime>,
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) {
        if !(origin.is_finite() && direction.is_finite()) || direction.length_squared() < 1e-12 {
            return;
        }
        let dir = direction.normalize();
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
                let (target, point) = match view {
                    Some(v) => self.hitscan_at(v, shooter, origin, dir, range),
                    None => self.hitscan(shooter, origin, dir, range),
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
                let id = self.state.scene.spawn(|id| Entity {
                    id,
                    name: "projectile".into(),
                    kind: EntityType::Projectile,
                    parent: None,
                    render: Some(RenderSocket::new(ModelId::Projectile)),
                    physics: Some(PhysicsSocket::new(Body::Projectile {
                        radius: 0.1,
                        position: origin,
                        velocity: dir * speed,
                    })),
                    logic: Some(LogicSocket::Projectile(ProjectileLogic {
                        owner: Some(shooter),
                        damage,
                        radius,
                        expires_at,
                    })),
                });
                events.push(Event::Spawned { entity: id });
            }
        }
    }

    /// Nearest hit of a ray over the static world and every living character except `ignore`:
    /// the entity hit (if an entity is nearest) and the hit point (if anything was hit).
    pub fn hitscan(
        &mut self,
        ignore: EntityId,
        origin: DVec3,
        dir: DVec3,
        range: f64,
    ) -> (Option<EntityId>, Option<DVec3>) {
        let ray = Ray::new(origin, dir, range);
        let mut best_t = self.octree.cast_ray(&ray).map_or(f64::INFINITY, |h| h.t);
        let mut best = None;
        let mut near = std::mem::take(&mut self.near);
        self.characters
            .along_ray(origin, dir, best_t.min(range), &mut near);
        for &id in &near {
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
        self.near = near;
        (best, best_t.is_finite().then(|| ray.at(best_t)))
    }

    /// Hitscan as the shooter saw it: the characters where they were at `view` (interpolated
    /// between recorded ticks), rewound at most `max_unlag_ms`; the static world is the same
    /// at every tick. A view at or after the present, or with lag compensation off, is the
    /// present's hitscan. A target dead at the rewound tick, or dead now, is not hit.
    pub fn hitscan_at(
        &mut self,
        view: ViewTime,
        ignore: EntityId,
        origin: DVec3,
        dir: DVec3,
        range: f64,
    ) -> (Option<EntityId>, Option<DVec3>) {
        // During this tick's effects the characters stand where the last tick left them.
        let present = self.state.tick.saturating_sub(1);
        let max_ticks = self.config.max_unlag_ms / 1e3 * self.config.tick_rate as f64;
        let wanted = view.ticks();
        let Some(at) =
            rewind_time(wanted, present, max_ticks).filter(|_| self.state.lag.capacity() > 0)
        else {
            return self.hitscan(ignore, origin, dir, range);
        };
        let s = &mut self.state.stats;
        s.lagcomp_shots += 1;
        s.lagcomp_rewind_ticks += (present as f64 - at).round() as u64;
        if wanted < at {
            s.lagcomp_capped += 1;
        }
        let ray = Ray::new(origin, dir, range);
        let wall = self.octree.cast_ray(&ray).map_or(f64::INFINITY, |h| h.t);
        let scene = &self.state.scene;
        let alive_now = |id: EntityId| match scene.get(id).and_then(|e| e.logic.as_ref()) {
            Some(LogicSocket::Player(p)) => p.vitals.alive,
            Some(LogicSocket::Soldier(s)) => s.vitals.alive,
            _ => false,
        };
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
                position = feet + DVec3::new(0.0, config.radii.y * (1.0 + config.skin) + 1e-3, 0.0);
            }
            p.action(super::physics_socket::PhysicsCommand::Teleport(position));
            p.set_angle(yaw, 0.0);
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

    /// The whole world state as bytes (postcard); restoring it continues bit for bit.
    pub fn save_state(&self) -> Vec<u8> {
        postcard::to_allocvec(&self.state).expect("world state always serialises")
    }

    /// Rebuilds a world for `map` and replaces its state with `bytes` from `save_state`.
    pub fn load_state(
        map: &MapData,
        config: WorldConfig,
        bytes: &[u8],
    ) -> Result<Self, WorldError> {
        let state: State =
            postcard::from_bytes(bytes).map_err(|e| WorldError::Decode(e.to_string()))?;
        if state.map_digest != map.digest_hex() {
            return Err(WorldError::WrongMap {
                saved: state.map_digest,
                loaded: map.digest_hex(),
            });
        }
        let mut world = Self::new(map, config)?;
        world.state = state;
        Ok(world)
    }

    /// FNV-1a over the saved state: equal hashes mean equal worlds.
    pub fn state_hash(&self) -> u64 {
        self.save_state()
            .iter()
            .fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
                (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
            })
    }
}
