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
        let occupied = self.bodies_except(exclude);
        let eyes = self.living_eyes_except(exclude);
        let lift = DVec3::new(0.0, CharacterConfig::default().centre_above_feet(), 0.0);
        let n = self.spawns.len();
        let base = self.state.next_spawn;
        let free: Vec<usize> = (0..n)
            .map(|k| (base + k) % n)
            .filter(|&i| occupied.clear(self.spawns[i].0 + lift))
            .collect();
        // Sight is checked against the characters within `SPAWN_SIGHT_RANGE`, with at most
        // `SPAWN_SIGHT_RAYS` rays per choice: a join costs a bounded amount however full the
        // world is.
        let mut rays = 0;
        let unseen = free.iter().copied().find(|&i| {
            let eye = self.spawns[i].0 + lift + DVec3::new(0.0, EYE_HEIGHT, 0.0);
            eyes.iter()
                .filter(|e| e.distance_squared(eye) < SPAWN_SIGHT_RANGE * SPAWN_SIGHT_RANGE)
                .all(|&e| {
                    rays += 1;
                    rays <= SPAWN_SIGHT_RAYS && !self.sees(e, eye)
                })
        });
        if let Some(i) = unseen.or(free.first().copied()) {
            // The rotation goes on after the one taken.
            self.state.next_spawn = base + (i + n - base % n) % n + 1;
            return self.spawns[i];
        }
        self.state.next_spawn = base + 1;
        // Rings 1.2 m apart with a spot every metre or so, out to 36 m: a thousand players on
        // a handful of spawn points still stand apart. Bodies are checked first (on a grid:
        // cheap), the world only for spots no body takes.
        for ring in 1..=SPAWN_RINGS {
            for k in 0..n {
                let (feet, yaw) = self.spawns[(base + k) % n];
                for step in 0..8 * ring {
                    // A spot about every 0.94 m along the ring.
                    let spot = ring_spot(feet, ring, step, 8 * ring);
                    if self.stands_free(spot, &occupied) {
                        return (spot, yaw);
                    }
                }
            }
        }
        self.spawns[base % n]
    }

    /// The eyes of every living character but `exclude`.
    fn living_eyes_except(&self, exclude: Option<EntityId>) -> Vec<DVec3> {
        let ids: Vec<EntityId> = self
            .state
            .scene
            .characters()
            .map(|(id, _)| id)
            .filter(|&id| Some(id) != exclude && self.is_alive(id))
            .collect();
        ids.iter()
            .filter_map(|&id| self.position(id))
            .map(|c| c + DVec3::new(0.0, EYE_HEIGHT, 0.0))
            .collect()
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
        let occupied = self.bodies_except(exclude);
        if self.stands_free(feet, &occupied) {
            return Some(feet);
        }
        (1..=6)
            .flat_map(|ring| (0..8).map(move |step| ring_spot(feet, ring, step, 8)))
            .find(|&spot| self.stands_free(spot, &occupied))
    }

    /// Every character's centre but `exclude`'s.
    fn bodies_except(&self, exclude: Option<EntityId>) -> Occupancy {
        Occupancy::new(
            self.state
                .scene
                .iter()
                .filter(|e| Some(e.id) != exclude)
                .filter_map(|e| match e.physics.as_ref().map(|p| &p.body) {
                    Some(Body::Character { state, .. }) => Some(state.position),
                    _ => None,
                }),
        )
    }

    /// A standard body with its feet at `spot` would touch neither `occupied` nor the world, and
    /// has ground under it.
    fn stands_free(&mut self, spot: DVec3, occupied: &Occupancy) -> bool {
        let config = CharacterConfig::default();
        let centre = spot + DVec3::new(0.0, config.centre_above_feet(), 0.0);
        if !occupied.clear(centre) {
            return false;
        }
        let scene = CollisionScene::world_only(&self.octree);
        if scene.clearance(centre, config.radii, &mut self.scratch) < 1.0 + config.skin {
            return false;
        }
        let down = Ray::new(centre, DVec3::NEG_Y, config.radii.y + 0.3);
        self.octree.cast_ray(&down).is_some()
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
        self.state
            .scene
            .spawn(|id| Entity::new(id, name, logic).with_physics(physics))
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
fn clear_of_bodies(occupied: &[DVec3], centre: DVec3) -> bool {
    let radii = CharacterConfig::default().radii;
    let apart = 2.0 * radii.x + 0.2;
    occupied.iter().all(|p| {
        let d = *p - centre;
        d.x * d.x + d.z * d.z >= apart * apart || d.y.abs() >= 2.0 * radii.y + 0.2
    })
}

/// How many rings around the spawn points a join searches when they are all taken.
const SPAWN_RINGS: u32 = 30;

/// The characters' centres on a grid of cells as wide as two bodies side by side, so a spot is
/// checked against the few bodies near it, not every body in the world.
struct Occupancy {
    cells: std::collections::BTreeMap<(i64, i64), Vec<DVec3>>,
}

impl Occupancy {
    const CELL: f64 = 1.0;

    fn new(centres: impl Iterator<Item = DVec3>) -> Self {
        let mut cells: std::collections::BTreeMap<(i64, i64), Vec<DVec3>> = Default::default();
        for c in centres.filter(|c| c.is_finite()) {
            cells.entry(Self::cell(c)).or_default().push(c);
        }
        Self { cells }
    }

    fn cell(c: DVec3) -> (i64, i64) {
        (
            (c.x / Self::CELL).floor() as i64,
            (c.z / Self::CELL).floor() as i64,
        )
    }

    /// [`clear_of_bodies`] against the bodies in the cells around `centre` (the spacing it
    /// asks for is at most one cell).
    fn clear(&self, centre: DVec3) -> bool {
        if !centre.is_finite() {
            return false;
        }
        let (x, z) = Self::cell(centre);
        (-1..=1).all(|dx| {
            (-1..=1).all(|dz| {
                self.cells
                    .get(&(x + dx, z + dz))
                    .is_none_or(|near| clear_of_bodies(near, centre))
            })
        })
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
