//! Player spawn points, validated when the map loads (issue 15): a foreign map's spawn may sit
//! inside a wall, float in the air or stand on a slope too steep to stand on. Each spawn needs
//! a free spot for the player's ellipsoid within [`SEARCH_RADIUS`] of its marker, on walkable
//! static ground; its feet move to that spot. A spawn with none is reported ([`SpawnProblem`]:
//! map, node, position, why) and left out, and the map still loads with the rest; a map left
//! with no spawn at all is refused. Choosing among the spawns when a player joins or respawns
//! is `World::free_spawn` (populate.rs).
//!
//! "Room" means the body touches no triangle: a marker deep inside a solid whose inside is
//! large enough to hold a body (a thick pillar with its faces kept) is not recognised, since
//! telling inside from outside needs closed meshes or consistent winding, which foreign maps
//! do not promise.

use engine_content::{EntityKind, MapData};
use glam::DVec3;

use super::yaw_of;
use crate::map::v3;
use crate::physics::character::CharacterConfig;
use crate::physics::collision_scene::{CollisionScene, QueryScratch};
use crate::physics::octree::PhysicsOctree;
use crate::physics::triangle::Ray;

/// How far from its marker a spawn's feet may be moved to find room (metres).
pub const SEARCH_RADIUS: f64 = 1.0;
/// How far above and below the marker the ground is looked for (metres).
const GROUND_ABOVE: f64 = 0.5;
const GROUND_BELOW: f64 = 2.0;

/// A spawn point that cannot hold a player.
#[derive(Debug, Clone, PartialEq)]
pub struct SpawnProblem {
    pub map: String,
    /// The spawn marker's node name.
    pub node: String,
    /// The marker's feet position.
    pub position: DVec3,
    pub problem: SpawnFault,
}

/// Why a spawn was left out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpawnFault {
    /// No static ground within reach under it (it floats over a void).
    NoGround,
    /// Ground under it, but all of it steeper than a player can stand on.
    TooSteep,
    /// Ground under it, but no room for the player's body anywhere near (inside a wall,
    /// under a low ceiling).
    NoRoom,
}

impl std::fmt::Display for SpawnProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let why = match self.problem {
            SpawnFault::NoGround => "no ground under it (it floats)",
            SpawnFault::TooSteep => "the ground under it is too steep to stand on",
            SpawnFault::NoRoom => "no room for a player there (inside geometry?)",
        };
        let p = self.position;
        write!(
            f,
            "map {}: spawn '{}' at ({:.2}, {:.2}, {:.2}): {why}; left out",
            self.map, self.node, p.x, p.y, p.z
        )
    }
}

/// The map's usable spawns (feet on their ground, heading) and the problems of the others, in
/// marker order.
pub(super) fn validate(
    map: &MapData,
    octree: &PhysicsOctree,
) -> (Vec<(DVec3, f64)>, Vec<SpawnProblem>) {
    let config = CharacterConfig::default();
    let scene = CollisionScene::world_only(octree);
    let mut scratch = QueryScratch::default();
    let mut spawns = Vec::new();
    let mut problems = Vec::new();
    for marker in map
        .entities
        .iter()
        .filter(|e| matches!(e.kind, EntityKind::PlayerSpawn))
    {
        let feet = v3(marker.transform.translation);
        match place(feet, octree, &scene, &config, &mut scratch) {
            Ok(spot) => spawns.push((spot, yaw_of(marker.transform.rotation))),
            Err(problem) => problems.push(SpawnProblem {
                map: map.source.clone(),
                node: marker.name.clone(),
                position: feet,
                problem,
            }),
        }
    }
    (spawns, problems)
}

/// The nearest spot to `feet` (the marker itself first, then rings around it) where a player
/// stands on walkable static ground with room for its body; else the worst thing found.
fn place(
    feet: DVec3,
    octree: &PhysicsOctree,
    scene: &CollisionScene<'_>,
    config: &CharacterConfig,
    scratch: &mut QueryScratch,
) -> Result<DVec3, SpawnFault> {
    let lift = DVec3::new(0.0, config.centre_above_feet(), 0.0);
    let walkable = config.max_slope_deg.to_radians().cos();
    let mut fault = SpawnFault::NoGround;
    let rings = (SEARCH_RADIUS / 0.25).round() as u32;
    let offsets = std::iter::once(DVec3::ZERO).chain((1..=rings).flat_map(|ring| {
        (0..8).map(move |k| {
            let (sin, cos) = (f64::from(k) * std::f64::consts::FRAC_PI_4).sin_cos();
            DVec3::new(cos, 0.0, sin) * (0.25 * f64::from(ring))
        })
    }));
    for offset in offsets {
        let top = feet + offset + DVec3::Y * GROUND_ABOVE;
        let down = Ray::new(top, DVec3::NEG_Y, GROUND_ABOVE + GROUND_BELOW);
        let Some(hit) = octree.cast_ray(&down) else {
            continue;
        };
        if hit.normal.y < walkable {
            fault = fault.max_with(SpawnFault::TooSteep);
            continue;
        }
        let ground = hit.point;
        if scene.clearance(ground + lift, config.radii, scratch) < 1.0 + config.skin {
            fault = fault.max_with(SpawnFault::NoRoom);
            continue;
        }
        return Ok(ground);
    }
    Err(fault)
}

impl SpawnFault {
    /// The more telling of two faults: no room (ground was there) over too steep over none.
    fn max_with(self, other: SpawnFault) -> SpawnFault {
        let rank = |f: SpawnFault| match f {
            SpawnFault::NoGround => 0,
            SpawnFault::TooSteep => 1,
            SpawnFault::NoRoom => 2,
        };
        if rank(other) > rank(self) {
            other
        } else {
            self
        }
    }
}
