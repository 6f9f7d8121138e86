//! Bringing a map to life and adding characters: the map's elevators, triggers, soldiers and the
//! game rule; players and soldiers with their weapons; free spawn spots (never inside another
//! body or a wall).

use std::collections::BTreeMap;

use engine_content::{EntityKind, MapData};
use engine_protocol::EntityId;
use glam::DVec3;

use super::{World, WorldError, yaw_of};
use crate::command::ClientId;
use crate::command::Command;
use crate::logic::{
    Behaviour, GameRuleLogic, LogicSocket, PlayerLogic, SoldierLogic, TriggerLogic, WeaponKind,
    WeaponLogic,
};
use crate::map::v3;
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
                        inside: Vec::new(),
                    };
                    self.state.scene.spawn(|id| {
                        Entity::new(id, marker.name.clone(), logic).with_physics(
                            PhysicsSocket::new(Body::Trigger {
                                centre,
                                half_extents: v3(*half_extents),
                            }),
                        )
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

    /// Where a joining or respawning player appears: the next spawn point in rotation whose spot
    /// no other character occupies; when every spawn point is taken (more players than spawns),
    /// the first free spot on rings 1.2 m apart around them that is clear of the world and has
    /// ground under it. Bodies never appear inside each other or inside walls.
    pub(super) fn free_spawn(&mut self, exclude: Option<EntityId>) -> (DVec3, f64) {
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
        feet: DVec3,
        yaw: f64,
        logic: impl Behaviour,
    ) -> EntityId {
        let config = CharacterConfig::default();
        let centre = feet + DVec3::new(0.0, config.radii.y * (1.0 + config.skin) + 1e-3, 0.0);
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
