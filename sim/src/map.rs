//! The simulation's pieces built from a map, the same way on both sides: the static world in the
//! physics octree and the elevators (platform mover + logic, in map order). The server's world
//! is populated from them; the client's predictor builds its collision view from them after
//! checking the map's digest.

use engine_content::{EntityKind, MapData};
use glam::{DQuat, DVec3};

use crate::config::WorldConfig;
use crate::error::WorldError;
use crate::logic::ElevatorLogic;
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

/// A map's `f32` vector in the simulation's `f64`.
pub(crate) fn v3(a: [f32; 3]) -> DVec3 {
    DVec3::from(a.map(f64::from))
}
