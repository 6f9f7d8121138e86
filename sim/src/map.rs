//! The simulation's pieces built from a map, the same way on both sides: the static world in the
//! physics octree, the elevators (platform mover + logic, in map order) and the volumes that
//! move a body (jump pads and teleporters, their targets resolved). The server's world is
//! populated from them; the client's predictor builds its collision view and predicts its
//! player's throws and teleports from them after checking the map's digest.

use engine_content::{EntityKind, EntityMarker, MapData};
use glam::{DQuat, DVec3};
use serde::{Deserialize, Serialize};

use crate::config::WorldConfig;
use crate::error::WorldError;
use crate::logic::{ElevatorLogic, JumpPadLogic, TeleporterLogic};
use crate::physics::character::CharacterConfig;
use crate::physics::collision_scene::MoverShape;
use crate::physics::octree::{OctreeConfig, PhysicsOctree};
use crate::physics::triangle::Triangle;

/// The map's static triangles in a physics octree.
pub fn static_world(map: &MapData) -> Result<PhysicsOctree, WorldError> {
    PhysicsOctree::build(
        &map.world.positions,
        &map.world.indices,
        OctreeConfig::default(),
    )
    .map_err(|source| WorldError::Octree {
        map: map.source.clone(),
        source,
    })
}

/// One elevator of a map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapElevator {
    pub name: String,
    /// The platform; its `id` is the elevator's index in map order.
    pub shape: MoverShape,
    pub logic: ElevatorLogic,
}

/// The map's elevators in map order, with their timings in ticks of `config`.
pub fn elevators(map: &MapData, config: &WorldConfig) -> Result<Vec<MapElevator>, WorldError> {
    let mut out = Vec::new();
    for marker in &map.entities {
        let EntityKind::Elevator {
            floors,
            wait_s,
            speed,
            door_timeout_s,
        } = &marker.kind
        else {
            continue;
        };
        let mesh = marker
            .mesh
            .as_ref()
            .ok_or_else(|| WorldError::MoverWithoutMesh {
                map: map.source.clone(),
                name: marker.name.clone(),
            })?;
        let rot = DQuat::from_array(marker.transform.rotation.map(f64::from));
        let scale = v3(marker.transform.scale);
        let tris = mesh
            .indices
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| rot * (v3(mesh.positions[i as usize]) * scale));
                Triangle::new(a, b, c)
            })
            .collect();
        let offset: DVec3 = v3(marker.transform.translation);
        let logic = ElevatorLogic::new(
            floors.iter().map(|&f| f as f64).collect(),
            *speed as f64,
            config.ticks(*wait_s as f64),
            config.ticks(*door_timeout_s as f64),
            config.ticks(0.5),
        );
        out.push(MapElevator {
            name: marker.name.clone(),
            shape: MoverShape::new(out.len() as u32, tris, offset),
            logic,
        });
    }
    Ok(out)
}

/// A map entity that cannot work and was left out (a jump pad or teleporter without its
/// target, a teleporter that would send bodies into another): operators should hear of it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EntityProblem {
    /// The marker node's name.
    pub node: String,
    pub problem: String,
}

impl EntityProblem {
    fn new(marker: &EntityMarker, problem: String) -> Self {
        Self {
            node: marker.name.clone(),
            problem: format!("{} {problem}", marker.kind.tag()),
        }
    }
}

impl std::fmt::Display for EntityProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "node '{}': {}", self.node, self.problem)
    }
}

/// What a volume of [`aimed_volumes`] does to a body inside it.
#[derive(Debug, Clone, PartialEq)]
pub enum Aim {
    JumpPad(JumpPadLogic),
    Teleporter(TeleporterLogic),
}

/// A jump pad or teleporter with its target resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct AimedVolume {
    pub name: String,
    pub centre: DVec3,
    pub half_extents: DVec3,
    pub aim: Aim,
}

/// The marker a jump pad or teleporter names: a `target` marker of that name, else any marker
/// of that name (a spawn point can be a destination).
fn find_target<'m>(map: &'m MapData, name: &str) -> Option<&'m EntityMarker> {
    let named = || map.entities.iter().filter(move |m| m.name == name);
    named()
        .find(|m| matches!(m.kind, EntityKind::Target))
        .or_else(|| named().next())
}

/// Heading about +Y of a rotation: 0 faces +Z, π/2 faces +X.
pub(crate) fn yaw_of(rotation: [f32; 4]) -> f64 {
    let q = DQuat::from_array(rotation.map(f64::from));
    let f = q * DVec3::Z;
    f.x.atan2(f.z)
}

/// The map's jump pads and teleporters, in map order, and the ones left out: a target no
/// marker names, or a teleporter whose arrival lies in a teleporter's volume (bodies would be
/// handed back and forth for ever).
pub fn aimed_volumes(map: &MapData) -> (Vec<AimedVolume>, Vec<EntityProblem>) {
    let mut volumes = Vec::new();
    let mut problems = Vec::new();
    for marker in &map.entities {
        let (half_extents, target, what) = match &marker.kind {
            EntityKind::JumpPad {
                half_extents,
                target,
                ..
            } => (half_extents, target, "to aim at"),
            EntityKind::Teleporter {
                half_extents,
                target,
                ..
            } => (half_extents, target, "to send bodies to"),
            _ => continue,
        };
        let Some(t) = find_target(map, target) else {
            problems.push(EntityProblem::new(
                marker,
                format!("no marker named '{target}' {what}"),
            ));
            continue;
        };
        let aim = match &marker.kind {
            EntityKind::JumpPad { apex, .. } => Aim::JumpPad(JumpPadLogic {
                target: v3(t.transform.translation),
                apex: f64::from(*apex),
            }),
            EntityKind::Teleporter { keep_speed, .. } => {
                let yaw = yaw_of(t.transform.rotation);
                Aim::Teleporter(TeleporterLogic {
                    destination: v3(t.transform.translation),
                    yaw,
                    keep_speed: *keep_speed,
                    turn: yaw - yaw_of(marker.transform.rotation),
                })
            }
            _ => continue,
        };
        volumes.push((
            marker,
            AimedVolume {
                name: marker.name.clone(),
                centre: v3(marker.transform.translation),
                half_extents: v3(*half_extents),
                aim,
            },
        ));
    }
    let body = CharacterConfig::default();
    let arrival =
        |t: &TeleporterLogic| t.destination + DVec3::new(0.0, body.centre_above_feet(), 0.0);
    let teleporters: Vec<(DVec3, DVec3)> = volumes
        .iter()
        .filter(|(_, v)| matches!(v.aim, Aim::Teleporter(_)))
        .map(|(_, v)| (v.centre, v.half_extents))
        .collect();
    let mut kept = Vec::new();
    for (marker, v) in volumes {
        if let Aim::Teleporter(t) = &v.aim
            && teleporters
                .iter()
                .any(|&(c, h)| crate::physics::volumes::box_touches(c, h, arrival(t), body.radii))
        {
            problems.push(EntityProblem::new(
                marker,
                "sends bodies into a teleporter: they would bounce between them".into(),
            ));
            continue;
        }
        kept.push(v);
    }
    (kept, problems)
}

/// A map's `f32` vector in the simulation's `f64`.
pub(crate) fn v3(a: [f32; 3]) -> DVec3 {
    DVec3::from(a.map(f64::from))
}
