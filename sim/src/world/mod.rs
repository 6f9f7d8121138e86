//! The core: the scene, the physics and logic modules, the tick counter and the random numbers,
//! stepped by `World::step(tick, inputs) -> events`, plus save / load of the whole state.
//!
//! Order of one tick: apply the queued commands (`input`: validated once — the sender must
//! control the entity, values must be finite, amounts are clamped) → logic update of every
//! entity in id order → `effects` → `physics` update (movers, characters, projectiles, attached
//! points, trigger volumes' occupancy) → the kill height (`bounds`) → the `touch` of every
//! volume with someone inside (triggers, hurt, jump pads, teleporters, pickups; in id order) →
//! effects → lag history. No clock and no I/O: the result depends only on the
//! state and the inputs. `populate` brings a map's entity markers to life and adds characters.

mod bounds;
mod effects;
pub mod input;
mod physics;
mod populate;
pub mod spawns;

use std::collections::BTreeMap;

use engine_content::MapData;
use engine_protocol::EntityId;
use engine_protocol::messages::PlayerStatus;
use glam::DVec3;
use serde::{Deserialize, Serialize};

pub use crate::config::WorldConfig;
pub use crate::error::WorldError;
pub use crate::map::EntityProblem;

use crate::command::{ClientId, Input};
use crate::events::Event;
use crate::index::CharacterIndex;
use crate::lagcomp::LagHistory;
use crate::logic::{Effect, LogicContext, LogicSocket};
use crate::physics::collision_scene::{MoveTris, QueryScratch};
use crate::physics::octree::PhysicsOctree;
use crate::rng::SimRng;
use crate::scene::Scene;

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
    /// Living characters that fell below the kill height (and died of it), and projectiles
    /// removed there.
    pub fell_out_of_world: u64,
    pub projectiles_lost: u64,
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
    /// Below this height (world Y) a body has fallen out of the world (`MapData::kill_height`).
    kill_height: f64,
}

#[derive(Debug)]
pub struct World {
    pub config: WorldConfig,
    octree: PhysicsOctree,
    /// Player spawn points: feet position (on their ground) and heading.
    spawns: Vec<(DVec3, f64)>,
    /// The map's spawn points that cannot hold a player, left out of `spawns`.
    spawn_problems: Vec<spawns::SpawnProblem>,
    entity_problems: Vec<EntityProblem>,
    state: State,
    scratch: QueryScratch,
    broadphase: crate::physics::broadphase::Broadphase,
    /// The broadphase's neighbour lists (`near`, each character's range of it), kept between
    /// ticks so they are not reallocated.
    near_lists: (Vec<u32>, Vec<std::ops::Range<usize>>),
    /// The world triangles each character's last moves kept for its next ones, by slot index
    /// (see [`MoveTris`]: what a move does never depends on them, so they are not state). Each
    /// behind its own lock, which only the thread moving that character takes, so the moves
    /// reach them in place on any thread.
    move_tris: Vec<std::sync::Mutex<MoveTris>>,
    /// What each soldier sees this tick, looked at before the logic phase (`look_around`).
    sensed: Vec<(EntityId, crate::logic::soldier::Sight)>,
    /// Where the characters are, as of `index_characters` (the start of the tick, after the
    /// physics, or the first spawn search after the scene was handed out).
    characters: CharacterIndex,
    /// The scene may have changed under the index (`scene_mut`, `load_state`): rebuild it
    /// before a spawn search reads it.
    characters_stale: bool,
    /// How many times the character index was rebuilt: what was read from it is still what it
    /// says while this has not changed.
    index_epoch: u64,
    /// Bodies placed since the index was built (joins, respawns, teleports) and their centres,
    /// so a spawn search sees them without rebuilding the index.
    placed: Vec<(EntityId, DVec3)>,
    /// The characters on a fine grid for the spawn search, built on its first search after
    /// `index_characters`.
    occupancy: Option<populate::Occupancy>,
    near: Vec<EntityId>,
    /// Threads the physics may spread the characters' moves over (`None`: the caller's
    /// thread). Not state: the result is the same on any number of threads.
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
}

use crate::map::yaw_of;

impl World {
    /// Loads the map's static world into the physics octree and brings its entity markers to
    /// life: elevators, triggers, soldiers (when enabled) and the game rule.
    pub fn new(map: &MapData, config: WorldConfig) -> Result<Self, WorldError> {
        if !(1..=1000).contains(&config.tick_rate) {
            return Err(WorldError::TickRate(config.tick_rate));
        }
        let octree = crate::map::static_world(map)?;
        let (spawns, spawn_problems) = spawns::validate(map, &octree);
        if spawns.is_empty() {
            if spawn_problems.is_empty() {
                return Err(WorldError::NoSpawns {
                    map: map.source.clone(),
                });
            }
            return Err(WorldError::NoUsableSpawns {
                map: map.source.clone(),
                problems: spawn_problems.iter().map(ToString::to_string).collect(),
            });
        }
        let mut world = Self {
            octree,
            spawns,
            spawn_problems,
            entity_problems: Vec::new(),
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
                kill_height: map.kill_height(),
            },
            scratch: QueryScratch::default(),
            broadphase: Default::default(),
            near_lists: Default::default(),
            move_tris: Vec::new(),
            sensed: Vec::new(),
            characters: CharacterIndex::default(),
            characters_stale: true,
            index_epoch: 0,
            placed: Vec::new(),
            occupancy: None,
            near: Vec::new(),
            pool: None,
            config,
        };
        world.populate(map)?;
        Ok(world)
    }

    pub fn tick(&self) -> u64 {
        self.state.tick
    }

    /// Lets the tick's large phases (soldier sight, the local logic updates, the character
    /// moves, the index) run on `pool`'s threads (the caller builds it: the simulation starts
    /// no threads of its own). Every tick's result is bit for bit the same
    /// as on one thread.
    pub fn set_thread_pool(&mut self, pool: Option<std::sync::Arc<rayon::ThreadPool>>) {
        self.pool = pool;
    }

    /// The world's pool for a job of `size` items, when it has more than one thread and the
    /// job is larger than `min` (below that the pool's hand-off costs more than it saves): the
    /// one rule for whether a phase runs on the pool. The result is the same either way.
    pub(super) fn pool_for(
        &self,
        size: usize,
        min: usize,
    ) -> Option<std::sync::Arc<rayon::ThreadPool>> {
        self.pool
            .as_ref()
            .filter(|p| p.current_num_threads() > 1 && size > min)
            .cloned()
    }

    /// The pool set by [`World::set_thread_pool`].
    pub fn thread_pool(&self) -> Option<&std::sync::Arc<rayon::ThreadPool>> {
        self.pool.as_ref()
    }

    pub fn scene(&self) -> &Scene {
        &self.state.scene
    }

    /// Mutable scene access for tools and tests that set up situations; gameplay goes through
    /// `step`.
    /// The scene to change directly (tools, tests, benches); the spawn search re-reads it.
    pub fn scene_mut(&mut self) -> &mut Scene {
        self.characters_stale = true;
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

    /// Where an entity's physics body is (a character's centre); `None` without one.
    pub fn position(&self, id: EntityId) -> Option<DVec3> {
        Some(self.state.scene.get(id)?.physics.as_ref()?.position())
    }

    /// Stands a character with its feet at `feet` (tools, benches, an operator's command): its
    /// centre goes its body's height above them and its velocity is kept. Returns whether `id`
    /// is a character and `feet` is finite.
    pub fn place_character(&mut self, id: EntityId, feet: DVec3) -> bool {
        let Some(p) = self
            .state
            .scene
            .get_mut(id)
            .and_then(|e| e.physics.as_mut())
        else {
            return false;
        };
        let crate::physics_socket::Body::Character { config, .. } = &p.body else {
            return false;
        };
        let centre = feet + DVec3::new(0.0, config.centre_above_feet(), 0.0);
        if !centre.is_finite() {
            return false;
        }
        p.action(crate::physics_socket::PhysicsCommand::Teleport(centre));
        self.placed.push((id, centre));
        true
    }

    /// Below this height (world Y, metres) a body has fallen out of the world: a character
    /// dies of it, a projectile is removed.
    pub fn kill_height(&self) -> f64 {
        self.state.kill_height
    }

    /// Moves the kill height (saved with the state). The map sets it; the soak's fault
    /// injection lowers it out of reach to check that a body falling forever is caught.
    pub fn set_kill_height(&mut self, height: f64) {
        self.state.kill_height = height;
    }

    /// The map's spawn points left out at load, and why (operators should hear of them).
    pub fn spawn_problems(&self) -> &[spawns::SpawnProblem] {
        &self.spawn_problems
    }

    /// The map's entities left out at load, and why.
    pub fn entity_problems(&self) -> &[EntityProblem] {
        &self.entity_problems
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
        let max_armour = p.vitals.max_armour.max(0.0);
        Some(PlayerStatus {
            health: p.vitals.health.clamp(0.0, max_health),
            max_health,
            ammo: ammo.min(max_ammo),
            max_ammo,
            alive: p.vitals.alive,
            armour: p.vitals.armour.clamp(0.0, max_armour),
            max_armour,
        })
    }

    /// Advances the world to `tick` (normally `self.tick() + 1`) with `inputs`.
    pub fn step(&mut self, tick: u64, inputs: &[Input]) -> Vec<Event> {
        self.state.tick = tick;
        let mut events = Vec::new();
        let mut effects = Vec::new();
        self.freshen_index();
        self.apply_inputs(inputs, &mut effects, &mut events);
        self.look_around();
        self.update_logic(&mut effects, &mut events);
        self.sensed.clear();
        self.apply_effects(&mut effects, &mut events);
        let touched = self.physics_update(&mut effects, &mut events);
        self.enforce_kill_height(&mut effects, &mut events);
        for (volume, entered) in touched {
            self.with_logic(volume, &mut effects, &mut events, |logic, ctx| {
                logic.touch(&entered, ctx)
            });
        }
        self.freshen_index();
        self.apply_effects(&mut effects, &mut events);
        self.state.lag.record(tick, &self.state.scene);
        events
    }

    /// Rebuilds the character index unless it already holds every character where it is: it
    /// is rebuilt right after the characters move, and whatever places a body since (a join,
    /// a respawn, a teleport, the kill plane) is listed in `placed`; `scene_mut` marks it stale.
    /// A few bodies placed that the index already holds are filed again where they are now
    /// (`CharacterIndex::refile`: the index a rebuild would give, without visiting everyone).
    pub(super) fn freshen_index(&mut self) {
        if self.placed.is_empty() && !self.characters_stale {
            return;
        }
        if !self.characters_stale && self.placed.len() <= REFILE_AT_MOST {
            let scene = &self.state.scene;
            let mut moved: Vec<(EntityId, DVec3, f64)> = Vec::with_capacity(self.placed.len());
            let all_characters = self.placed.iter().all(|&(id, _)| {
                let body = scene
                    .get(id)
                    .filter(|e| e.kind.descriptor().character)
                    .and_then(|e| e.physics.as_ref());
                match body.map(|p| &p.body) {
                    Some(crate::physics_socket::Body::Character { config, state }) => {
                        moved.push((id, state.position, config.radii.max_element()));
                        true
                    }
                    _ => false,
                }
            });
            moved.sort_unstable_by_key(|m| m.0);
            moved.dedup_by_key(|m| m.0);
            if all_characters && self.characters.refile(&moved) {
                self.indexed();
                return;
            }
        }
        self.index_characters();
    }

    /// Files every character's position in the index, which then holds the whole scene.
    pub(super) fn index_characters(&mut self) {
        let pool = self.pool_for(self.state.scene.len(), 4096);
        let (scene, index) = (&self.state.scene, &mut self.characters);
        match pool {
            Some(pool) => pool.install(|| index.rebuild_on(scene.characters(), true)),
            None => index.rebuild(scene.characters()),
        }
        self.indexed();
    }

    /// [`Self::index_characters`] from every character of the scene as `(id, centre, largest
    /// radius)`, in slot order (`Scene::characters`'s order, so the same index).
    pub(super) fn index_character_spheres(&mut self, spheres: &[(EntityId, DVec3, f64)]) {
        let pool = self.pool_for(spheres.len(), 4096);
        let index = &mut self.characters;
        match pool {
            Some(pool) => pool.install(|| index.rebuild_spheres(spheres.iter().copied(), true)),
            None => index.rebuild_spheres(spheres.iter().copied(), false),
        }
        self.indexed();
    }

    fn indexed(&mut self) {
        self.index_epoch += 1;
        self.characters_stale = false;
        self.placed.clear();
        self.occupancy = None;
    }

    /// Looks, for every living soldier, at what it sees this tick (rays through the octree, the
    /// costly part of its update), on the world's pool when it has one. Only reads: nothing the
    /// logic phase changes before a soldier's update (its own body, the players' bodies and
    /// lives, the character index) is changed by another entity's update, since those act
    /// through effects applied after the phase, so the soldier's update finds exactly what it
    /// would have seen itself, on any number of threads.
    fn look_around(&mut self) {
        use crate::logic::Senses;
        let scene = &self.state.scene;
        let soldiers: Vec<EntityId> = scene
            .iter()
            .filter(|e| {
                e.physics.is_some()
                    && matches!(&e.logic, Some(LogicSocket::Soldier(s)) if s.vitals.alive)
            })
            .map(|e| e.id)
            .collect();
        let senses = Senses {
            scene,
            world: &self.octree,
            characters: &self.characters,
        };
        let tick = self.state.tick;
        let look = |&id: &EntityId| {
            let sight = scene.get(id).and_then(|e| match (&e.logic, &e.physics) {
                (Some(LogicSocket::Soldier(s)), Some(p)) => s.look(id, tick, p, &senses),
                _ => None,
            });
            (id, sight)
        };
        self.sensed.clear();
        match self.pool_for(soldiers.len(), 16) {
            Some(pool) => {
                use rayon::prelude::*;
                let sensed = &mut self.sensed;
                pool.install(|| {
                    soldiers
                        .par_iter()
                        .with_min_len(8)
                        .map(look)
                        .collect_into_vec(sensed)
                });
            }
            _ => self.sensed.extend(soldiers.iter().map(look)),
        }
    }

    /// The logic phase: the update of every entity whose type updates (not weapons or
    /// triggers), as if one by one in slot order. An update changes only its own entity (the
    /// rest acts through effects, applied after the phase), so who updates is known before
    /// the first one runs. The local types' updates (`Descriptor::local`: the players, the
    /// projectiles) run first, each on its own sockets, on the world's pool when it has one;
    /// their effects and events are kept with their slot and go into the lists in slot order
    /// among those of the other updates, which run after them one by one and may read the
    /// scene. None of those reads what a local update changes, so every update sees what it
    /// would in slot order, and the lists are the same, on any number of threads.
    fn update_logic(&mut self, effects: &mut Vec<Effect>, events: &mut Vec<Event>) {
        use crate::logic::LocalContext;
        use crate::scene::Entity;
        let local_type = |l: &LogicSocket| l.entity_type().descriptor().local;
        let others: Vec<EntityId> = self
            .state
            .scene
            .iter()
            .filter(|e| {
                e.kind.descriptor().updates && e.logic.as_ref().is_some_and(|l| !local_type(l))
            })
            .map(|e| e.id)
            .collect();
        /// One task's local updates: what they asked for, by slot, and the lists an update
        /// writes into.
        #[derive(Default)]
        struct Local {
            effects: Vec<(u32, Effect)>,
            events: Vec<(u32, Event)>,
            fx: Vec<Effect>,
            ev: Vec<Event>,
        }
        let (tick, dt) = (self.state.tick, self.config.dt());
        let (rng, sensed) = (&self.state.rng, &self.sensed);
        let run = |out: &mut Local, e: &mut Entity| {
            let Entity {
                id,
                kind,
                logic: Some(logic),
                physics,
                render,
                ..
            } = e
            else {
                return;
            };
            if !(kind.descriptor().updates && local_type(logic)) {
                return;
            }
            let mut rng = rng.fork(rng_key(tick, *id, 0));
            logic.update_local(&mut LocalContext {
                tick,
                dt,
                me: *id,
                physics: physics.as_mut(),
                render: render.as_mut(),
                rng: &mut rng,
                effects: &mut out.fx,
                events: &mut out.ev,
                sensed,
            });
            let slot = id.index;
            out.effects.extend(out.fx.drain(..).map(|f| (slot, f)));
            out.events.extend(out.ev.drain(..).map(|v| (slot, v)));
        };
        let pool = self.pool_for(self.state.scene.len(), 512);
        let scene = &mut self.state.scene;
        let done: Vec<Local> = match pool {
            Some(pool) => {
                use rayon::prelude::*;
                pool.install(|| {
                    scene
                        .par_iter_mut()
                        .fold(Local::default, |mut out, e| {
                            run(&mut out, e);
                            out
                        })
                        .collect()
                })
            }
            _ => {
                let mut out = Local::default();
                scene.iter_mut().for_each(|e| run(&mut out, e));
                vec![out]
            }
        };
        let (mut fx, mut ev): (Vec<_>, Vec<_>) = (Vec::new(), Vec::new());
        for d in done {
            fx.extend(d.effects);
            ev.extend(d.events);
        }
        // Slot order (stable: one update's own effects keep their order).
        fx.sort_by_key(|f| f.0);
        ev.sort_by_key(|v| v.0);
        let (mut fx, mut ev) = (fx.into_iter().peekable(), ev.into_iter().peekable());
        for id in others {
            while let Some((_, f)) = fx.next_if(|f| f.0 < id.index) {
                effects.push(f);
            }
            while let Some((_, v)) = ev.next_if(|v| v.0 < id.index) {
                events.push(v);
            }
            self.with_logic(id, effects, events, |logic, ctx| logic.update(ctx));
        }
        effects.extend(fx.map(|f| f.1));
        events.extend(ev.map(|v| v.1));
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
                gravity: self.config.gravity,
                me: id,
                physics: physics.as_mut(),
                render: render.as_mut(),
                scene: &self.state.scene,
                world: &self.octree,
                rng: &mut self.state.rng,
                characters: &self.characters,
                effects,
                events,
                sensed: &self.sensed,
            };
            f(&mut logic, &mut ctx);
        }
        if let Some(e) = self.state.scene.get_mut(id) {
            e.logic = Some(logic);
            e.physics = physics;
            e.render = render;
        }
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
        world.replace_state(state);
        Ok(world)
    }

    /// Replaces this world's state with `bytes` from `save_state` of a world of the same map,
    /// keeping the static world (octree, spawn points, map entities) already built: a reset
    /// costs the decode, not the map load. Nothing of the previous state survives it (the
    /// caches that follow the state are dropped), so the world then runs exactly as one
    /// loaded from `bytes`.
    pub fn restore_state(&mut self, bytes: &[u8]) -> Result<(), WorldError> {
        let state: State =
            postcard::from_bytes(bytes).map_err(|e| WorldError::Decode(e.to_string()))?;
        if state.map_digest != self.state.map_digest {
            return Err(WorldError::WrongMap {
                saved: state.map_digest,
                loaded: self.state.map_digest.clone(),
            });
        }
        self.replace_state(state);
        Ok(())
    }

    fn replace_state(&mut self, state: State) {
        self.state = state;
        self.characters_stale = true;
        self.placed.clear();
        self.occupancy = None;
        self.sensed.clear();
        self.scratch.forget();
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

/// The key of an entity's random stream for one call in `tick` (`SimRng::fork` of the world's
/// generator): `call` 0 is its update, 1 + k the k-th command of a run handed to it.
pub(super) fn rng_key(tick: u64, id: EntityId, call: u64) -> [u64; 3] {
    [
        tick,
        (u64::from(id.index) << 32) | u64::from(id.generation),
        call,
    ]
}

/// Bodies placed since the index was built that [`World::freshen_index`] files again (each
/// looked up in the scene); beyond, it rebuilds the index.
const REFILE_AT_MOST: usize = 2048;
