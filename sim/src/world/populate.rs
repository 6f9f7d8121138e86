//! Bringing a map to life and adding characters: the map's elevators, triggers, hurt volumes,
//! jump pads, teleporters, pickups, soldiers and the game rule (a map entity that cannot work —
//! a jump pad or teleporter without its target — is reported and left out); players and soldiers with their weapons; free spawn spots (never inside another
//! body or a wall).

use std::collections::BTreeMap;

use engine_content::{EntityKind, EntityMarker, MapData, PickupItem};
use engine_protocol::EntityId;
use engine_protocol::messages::ModelKind;
use glam::DVec3;

use super::{World, WorldError, yaw_of};
use crate::command::ClientId;
use crate::command::Command;
use crate::logic::{
    Behaviour, GameRuleLogic, HurtLogic, LogicSocket, PickupLogic, PlayerLogic, SoldierLogic,
    TriggerLogic, WeaponKind, WeaponLogic,
};
use crate::map::{Aim, v3};
use crate::movement::EYE_HEIGHT;
use crate::physics::character::{CharacterConfig, CharacterState};
use crate::physics::collision_scene::CollisionScene;
use crate::physics::triangle::Ray;
use crate::physics_socket::{Body, PhysicsSocket};
use crate::scene::Entity;

impl World {
    pub(super) fn populate(&mut self, map: &MapData) -> Result<(), WorldError> {
        let cfg = self.config.clone();
        let mut elevators: BTreeMap<String, EntityId> = BTreeMap::new();
        for e in crate::map::elevators(map, &cfg)? {
            let name = e.name.clone();
            let id = self.state.scene.spawn(|id| {
                Entity::new(id, e.name, e.logic)
                    .with_physics(PhysicsSocket::new(Body::Mover { shape: e.shape }))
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
                    let logic = TriggerLogic {
                        target: target_id,
                        on_enter,
                    };
                    self.state.scene.spawn(|id| {
                        Entity::new(id, marker.name.clone(), logic).with_physics(
                            PhysicsSocket::new(Body::Trigger {
                                centre,
                                half_extents: v3(*half_extents),
                                inside: Vec::new(),
                            }),
                        )
                    });
                }
                EntityKind::Hurt {
                    half_extents,
                    damage_per_s,
                    kill,
                } => {
                    let logic = HurtLogic {
                        damage_per_s: *damage_per_s,
                        kill: *kill,
                    };
                    self.spawn_volume(marker, *half_extents, logic);
                }
                EntityKind::Pickup {
                    item,
                    amount,
                    respawn_s,
                    half_extents,
                } => {
                    let logic = PickupLogic {
                        item: *item,
                        amount: *amount,
                        respawn_ticks: cfg.ticks(f64::from(*respawn_s)),
                        available_at: 0,
                    };
                    let id = self.spawn_volume(marker, *half_extents, logic);
                    if let Some(r) = self.state.scene.get_mut(id).and_then(|e| e.render.as_mut()) {
                        r.model = pickup_model(*item);
                    }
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
        let (aimed, problems) = crate::map::aimed_volumes(map);
        self.entity_problems.extend(problems);
        for v in aimed {
            let body = Body::Trigger {
                centre: v.centre,
                half_extents: v.half_extents,
                inside: Vec::new(),
            };
            let physics = PhysicsSocket::new(body);
            match v.aim {
                Aim::JumpPad(logic) => self
                    .state
                    .scene
                    .spawn(|id| Entity::new(id, v.name, logic).with_physics(physics)),
                Aim::Teleporter(logic) => self
                    .state
                    .scene
                    .spawn(|id| Entity::new(id, v.name, logic).with_physics(physics)),
            };
        }
        self.state.usables = self
            .state
            .scene
            .iter()
            .filter(|e| e.kind.descriptor().usable)
            .map(|e| e.id)
            .collect();
        let rule = GameRuleLogic::new(
            cfg.frag_limit,
            cfg.ticks(cfg.time_limit_s),
            cfg.ticks(cfg.restart_delay_s),
        );
        self.state.rule = Some(
            self.state
                .scene
                .spawn(|id| Entity::new(id, GameRuleLogic::DESCRIPTOR.name, rule)),
        );
        Ok(())
    }

    /// An entity of the map whose physics socket is a trigger volume of `half_extents` around
    /// the marker.
    fn spawn_volume(
        &mut self,
        marker: &EntityMarker,
        half_extents: [f32; 3],
        logic: impl Behaviour,
    ) -> EntityId {
        let body = Body::Trigger {
            centre: v3(marker.transform.translation),
            half_extents: v3(half_extents),
            inside: Vec::new(),
        };
        self.state.scene.spawn(|id| {
            Entity::new(id, marker.name.clone(), logic).with_physics(PhysicsSocket::new(body))
        })
    }

    /// Where a joining or respawning player appears: the next spawn point in rotation whose spot
    /// no other character occupies and that no living character within 60 m can see (eye to
    /// eye, through the static world) — or, when every free spawn point is seen, the next free one; when
    /// every spawn point is taken (more players than spawns), the first free spot on rings
    /// 1.2 m apart around them that is clear of the world and has ground under it. Bodies never
    /// appear inside each other or inside walls.
    pub(super) fn free_spawn(&mut self, exclude: Option<EntityId>) -> (DVec3, f64) {
        self.freshen_characters();
        let mut near = std::mem::take(&mut self.near);
        let lift = DVec3::new(0.0, CharacterConfig::default().centre_above_feet(), 0.0);
        let n = self.spawns.len();
        let base = self.state.next_spawn;
        let free: Vec<usize> = (0..n)
            .map(|k| (base + k) % n)
            .filter(|&i| self.clear_of_characters(self.spawns[i].0 + lift, exclude, &mut near))
            .collect();
        // Sight is checked against the living characters within `SPAWN_SIGHT_RANGE` (in slot
        // order), with at most `SPAWN_SIGHT_RAYS` rays per choice: a join costs a bounded
        // amount however full the world is.
        let mut rays = 0;
        let mut eyes = Vec::new();
        let unseen = free.iter().copied().find(|&i| {
            let eye = self.spawns[i].0 + lift + DVec3::new(0.0, EYE_HEIGHT, 0.0);
            self.living_eyes_near(eye, exclude, &mut near, &mut eyes);
            eyes.iter().all(|&e| {
                rays += 1;
                rays <= SPAWN_SIGHT_RAYS && !self.sees(e, eye)
            })
        });
        if let Some(i) = unseen.or(free.first().copied()) {
            // The rotation goes on after the one taken.
            self.state.next_spawn = base + (i + n - base % n) % n + 1;
            self.near = near;
            return self.spawns[i];
        }
        self.state.next_spawn = base + 1;
        // Rings 1.2 m apart with a spot every metre or so, out to 36 m: a thousand players on
        // a handful of spawn points still stand apart. Bodies are checked first (in the
        // character index: cheap), the world only for spots no body takes.
        let mut found = None;
        'rings: for ring in 1..=SPAWN_RINGS {
            for k in 0..n {
                let (feet, yaw) = self.spawns[(base + k) % n];
                for step in 0..8 * ring {
                    // A spot about every 0.94 m along the ring.
                    let spot = ring_spot(feet, ring, step, 8 * ring);
                    if let Some(at) = self.stands_free(spot, exclude, &mut near) {
                        found = Some((at, yaw));
                        break 'rings;
                    }
                }
            }
        }
        self.near = near;
        found.unwrap_or(self.spawns[base % n])
    }

    /// Freshens the character index if the scene was handed out since it was built, or once
    /// enough bodies were placed since that checking each of them costs more than filing them
    /// again (a server filling up joins many players between ticks; a tick respawns many).
    fn freshen_characters(&mut self) {
        if self.characters_stale || self.placed.len() > PLACED_BEFORE_REINDEX {
            self.freshen_index();
        }
        if self.occupancy.is_none() {
            self.occupancy = Some(Occupancy::new(self.state.scene.characters()));
        }
    }

    /// The eyes of the living characters but `exclude` within `SPAWN_SIGHT_RANGE` of `eye`, in
    /// slot order, where they are now: those the index holds near it and those placed since.
    fn living_eyes_near(
        &self,
        eye: DVec3,
        exclude: Option<EntityId>,
        near: &mut Vec<EntityId>,
        eyes: &mut Vec<DVec3>,
    ) {
        // The index files a body by its centre; its eye is EYE_HEIGHT above.
        self.characters
            .within(eye, SPAWN_SIGHT_RANGE + EYE_HEIGHT, near);
        near.extend(self.placed.iter().map(|p| p.0));
        near.sort_unstable();
        near.dedup();
        eyes.clear();
        eyes.extend(
            near.iter()
                .filter(|&&id| Some(id) != exclude && self.is_alive(id))
                .filter_map(|&id| self.character_centre(id))
                .map(|c| c + DVec3::new(0.0, EYE_HEIGHT, 0.0))
                .filter(|e| e.distance_squared(eye) < SPAWN_SIGHT_RANGE * SPAWN_SIGHT_RANGE),
        );
    }

    /// The centre of a character's body, where it is now.
    fn character_centre(&self, id: EntityId) -> Option<DVec3> {
        match self.state.scene.get(id)?.physics.as_ref().map(|p| &p.body) {
            Some(Body::Character { state, .. }) => Some(state.position),
            _ => None,
        }
    }

    /// Nothing static between the two points.
    fn sees(&self, from: DVec3, to: DVec3) -> bool {
        let d = to - from;
        let len = d.length();
        len < 1e-9
            || self
                .octree
                .cast_ray(&Ray::new(from, d / len, len))
                .is_none()
    }

    /// A spot for a body's feet at `feet`, else the first free one on rings 1.2 m apart around
    /// it (out to 7.2 m): clear of the world, with ground under it, and no character other than
    /// `exclude` there. `None` when all of them are taken.
    pub(super) fn free_spot_near(
        &mut self,
        feet: DVec3,
        exclude: Option<EntityId>,
    ) -> Option<DVec3> {
        self.freshen_characters();
        let mut near = std::mem::take(&mut self.near);
        let spot = std::iter::once(feet)
            .chain((1..=6).flat_map(|ring| (0..8).map(move |step| ring_spot(feet, ring, step, 8))))
            .find_map(|spot| self.stands_free(spot, exclude, &mut near));
        self.near = near;
        spot
    }

    /// A standard body centred at `centre` would stay clear of every character but `exclude`
    /// ([`clear_of_bodies`]): those the occupancy grid holds near it and those placed since,
    /// where they are now. A body that left the spot since the index was built was placed elsewhere, so it
    /// is seen where it went.
    fn clear_of_characters(
        &self,
        centre: DVec3,
        exclude: Option<EntityId>,
        near: &mut Vec<EntityId>,
    ) -> bool {
        if !centre.is_finite() {
            return false;
        }
        near.clear();
        if let Some(occupancy) = &self.occupancy {
            occupancy.around(centre, near);
        }
        let indexed = near
            .iter()
            .filter(|&&id| Some(id) != exclude)
            .filter_map(|&id| self.character_centre(id));
        let placed = self
            .placed
            .iter()
            .filter(|p| Some(p.0) != exclude)
            .map(|p| p.1);
        clear_of_bodies(indexed.chain(placed), centre)
    }

    /// Where a standard body put at `spot` stands: its feet on the walkable ground within
    /// `GROUND_REACH` above or below the spot (ring spots around a spawn point on a slope or on
    /// stairs stand on the ground there, not at the spawn point's height), touching neither a
    /// character but `exclude` nor the world. `None` when it cannot.
    fn stands_free(
        &mut self,
        spot: DVec3,
        exclude: Option<EntityId>,
        near: &mut Vec<EntityId>,
    ) -> Option<DVec3> {
        let config = CharacterConfig::default();
        let lift = DVec3::new(0.0, config.centre_above_feet(), 0.0);
        // Bodies first (cheap), at the spot's own height; again at the ground's if it differs.
        if !self.clear_of_characters(spot + lift, exclude, near) {
            return None;
        }
        let feet = self.ground_under(spot, &config)?;
        if feet != spot && !self.clear_of_characters(feet + lift, exclude, near) {
            return None;
        }
        let scene = CollisionScene::world_only(&self.octree);
        (scene.clearance(feet + lift, config.radii, &mut self.scratch) >= 1.0 + config.skin)
            .then_some(feet)
    }

    /// Where a body of `config` put at `spot` rests on the first ground below
    /// `spot + GROUND_REACH` within twice that, if it is walkable, as the feet position its
    /// centre is `centre_above_feet` over: on flat ground within a millimetre of the spot's
    /// height, the spot itself; on a slope, as high over the ground as the ellipsoid stands
    /// tangent to it (higher than on flat ground).
    fn ground_under(&self, spot: DVec3, config: &CharacterConfig) -> Option<DVec3> {
        let from = spot + DVec3::new(0.0, GROUND_REACH, 0.0);
        let hit = self
            .octree
            .cast_ray(&Ray::new(from, DVec3::NEG_Y, 2.0 * GROUND_REACH))?;
        let n = hit.normal * hit.normal.y.signum();
        if n.y < config.max_slope_deg.to_radians().cos() {
            return None;
        }
        let y = from.y - hit.t;
        if n.y >= 1.0 - 1e-12 {
            return Some(if (y - spot.y).abs() < 1e-3 {
                spot
            } else {
                DVec3::new(spot.x, y, spot.z)
            });
        }
        // The ellipsoid's support along the normal over the normal's height gives the centre's
        // height over the ground point below it; skin and millimetre as on flat ground.
        let r = config.radii;
        let support = (r * n).length();
        let centre = y + support * (1.0 + config.skin) / n.y + 1e-3;
        Some(DVec3::new(
            spot.x,
            centre - config.centre_above_feet(),
            spot.z,
        ))
    }

    fn spawn_character(
        &mut self,
        name: &str,
        feet: DVec3,
        yaw: f64,
        logic: impl Behaviour,
    ) -> EntityId {
        let config = CharacterConfig::default();
        let centre = feet + DVec3::new(0.0, config.centre_above_feet(), 0.0);
        let mut physics = PhysicsSocket::new(Body::Character {
            config,
            state: CharacterState::new(centre),
        });
        physics.set_angle(yaw, 0.0);
        let id = self
            .state
            .scene
            .spawn(|id| Entity::new(id, name, logic).with_physics(physics));
        self.placed.push((id, centre));
        id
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
        self.state.scene.spawn(|id| {
            Entity::new(id, WeaponLogic::DESCRIPTOR.name, logic)
                .with_parent(owner)
                .with_physics(PhysicsSocket::new(Body::Attached {
                    offset: DVec3::new(0.25, 0.5, 0.3),
                    position: at,
                }))
        })
    }

    /// Adds a player for `client` at the next spawn point (round robin) with a hitscan rifle.
    pub fn add_player(&mut self, client: ClientId) -> EntityId {
        if let Some(&id) = self.state.controllers.get(&client) {
            return id;
        }
        let (feet, yaw) = self.free_spawn(None);
        let logic = PlayerLogic::new(self.config.ticks(self.config.respawn_delay_s));
        let id = self.spawn_character(&format!("player_{client}"), feet, yaw, logic);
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
        let id = self.spawn_character(SoldierLogic::DESCRIPTOR.name, feet, yaw, logic);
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
}

/// How far an enemy can see a spawn point (metres), and the most sight rays one spawn choice
/// casts (past it, the remaining spawn points count as seen).
const SPAWN_SIGHT_RANGE: f64 = 60.0;
const SPAWN_SIGHT_RAYS: usize = 256;

/// Whether a standard body centred at `centre` stays clear of the characters at `occupied`
/// (side by side with 0.2 m to spare, or stacked clear of each other).
fn clear_of_bodies(occupied: impl IntoIterator<Item = DVec3>, centre: DVec3) -> bool {
    let radii = CharacterConfig::default().radii;
    let apart = 2.0 * radii.x + 0.2;
    occupied.into_iter().all(|p| {
        let d = p - centre;
        d.x * d.x + d.z * d.z >= apart * apart || d.y.abs() >= 2.0 * radii.y + 0.2
    })
}

/// How far above or below a ring spot's height the spawn search looks for the ground (a
/// 45° slope rises 1.2 m from one ring to the next).
const GROUND_REACH: f64 = 1.5;

/// Bodies placed since the character index was built that a spawn search checks one by one
/// before it rebuilds the index.
const PLACED_BEFORE_REINDEX: usize = 32;

/// How many rings around the spawn points a join searches when they are all taken.
const SPAWN_RINGS: u32 = 30;

/// The characters on a grid of 1 m columns (as wide as two bodies side by side), for the spawn
/// search's spot checks: a spot is checked against the few bodies near it, not every body in
/// the world. Built on the first search after the character index, from the same scene.
#[derive(Debug, Clone, Default)]
pub(super) struct Occupancy {
    /// `(column, character)`, sorted: the character as its place in `ids` (slot order).
    entries: Vec<(u64, u32)>,
    ids: Vec<EntityId>,
}

impl Occupancy {
    const CELL: f64 = 1.0;

    fn new<'a>(characters: impl IntoIterator<Item = (EntityId, &'a Body)>) -> Self {
        let (mut entries, mut ids) = (Vec::new(), Vec::new());
        for (id, body) in characters {
            if let Body::Character { state, .. } = body
                && state.position.is_finite()
            {
                entries.push((Self::key(Self::column(state.position)), ids.len() as u32));
                ids.push(id);
            }
        }
        crate::column_sort::ColumnSort::default().sort(&mut entries, false);
        Self { entries, ids }
    }

    fn column(c: DVec3) -> (i64, i64) {
        (
            (c.x / Self::CELL).floor() as i64,
            (c.z / Self::CELL).floor() as i64,
        )
    }

    fn key((x, z): (i64, i64)) -> u64 {
        ((x as i32 as u32 as u64) << 32) | (z as i32 as u32 as u64)
    }

    fn extend_range(&self, lo: u64, hi: u64, out: &mut Vec<EntityId>) {
        let start = self.entries.partition_point(|e| e.0 < lo);
        out.extend(
            self.entries[start..]
                .iter()
                .take_while(|e| e.0 <= hi)
                .map(|e| self.ids[e.1 as usize]),
        );
    }

    /// The characters filed in the 3 × 3 columns around `centre` (every body
    /// [`clear_of_bodies`] can refuse: they stand within one column of it).
    fn around(&self, centre: DVec3, out: &mut Vec<EntityId>) {
        let (x, z) = Self::column(centre);
        for dx in -1..=1 {
            // Columns z − 1 ..= z + 1 of one x are adjacent keys: one range.
            let (lo, hi) = (Self::key((x + dx, z - 1)), Self::key((x + dx, z + 1)));
            if lo > hi {
                // z − 1 and z + 1 straddle the wrap of the low 32 bits: look at each.
                for dz in -1..=1 {
                    let k = Self::key((x + dx, z + dz));
                    self.extend_range(k, k, out);
                }
            } else {
                self.extend_range(lo, hi, out);
            }
        }
    }
}

/// The `step`-th of `per_ring` points evenly spaced on the ring `ring` × 1.2 m around `feet`.
fn ring_spot(feet: DVec3, ring: u32, step: u32, per_ring: u32) -> DVec3 {
    let angle = std::f64::consts::TAU * f64::from(step) / f64::from(per_ring);
    let (sin, cos) = angle.sin_cos();
    feet + DVec3::new(cos, 0.0, sin) * (1.2 * f64::from(ring))
}

/// The model a pickup of `item` is drawn with.
fn pickup_model(item: PickupItem) -> ModelKind {
    match item {
        PickupItem::Health => ModelKind::PickupHealth,
        PickupItem::Ammo => ModelKind::PickupAmmo,
        PickupItem::Armour => ModelKind::PickupArmour,
    }
}
