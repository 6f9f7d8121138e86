//! Scenery the server benches share: the procedural terrain as a map, and standing spots on a
//! world's ground.

use engine_content::{Aabb, EntityKind, EntityMarker, MapData, Transform, TriMesh};
use engine_sim::physics::collision_scene::{CollisionScene, QueryScratch};
use engine_sim::physics::terrain::procedural_terrain;
use engine_sim::physics::triangle::Ray;
use engine_sim::world::World;
use glam::DVec3;

#[allow(clippy::print_stdout, reason = "a bench binary reports on stdout")]
pub fn result(name: &str, value: f64) {
    println!("RESULT {name} {value:.4}");
}

/// The procedural terrain of `size_cells` × `size_cells` 1 m cells as a map with one spawn.
pub fn terrain_map(size_cells: usize) -> MapData {
    let (positions, indices) = procedural_terrain(size_cells, 1.0, [0.0, 0.0], 5);
    let bounds = Aabb::from_points(positions.iter().copied()).expect("non-empty terrain");
    // The spawn stands on the terrain at the centre (a floating spawn is refused at load).
    let ground = positions
        .iter()
        .filter(|p| p[0].abs() <= 1.0 && p[2].abs() <= 1.0)
        .map(|p| p[1])
        .fold(f32::NEG_INFINITY, f32::max);
    MapData {
        source: format!("terrain-{size_cells}"),
        digest: [0; 32],
        world: TriMesh { positions, indices },
        features: Vec::new(),
        entities: vec![EntityMarker {
            name: "spawn".into(),
            kind: EntityKind::PlayerSpawn,
            transform: Transform {
                translation: [0.0, ground, 0.0],
                ..Transform::IDENTITY
            },
            mesh: None,
        }],
        lights: Vec::new(),
        bounds,
        kill_height: None,
    }
}

/// Ground points on a grid over `[lo, hi]` (x, z) where a standing character is clear of
/// geometry by 10 cm, at most `n`.
pub fn clear_spots(
    world: &World,
    lo: [f64; 2],
    hi: [f64; 2],
    spacing: f64,
    n: usize,
) -> Vec<DVec3> {
    let scene = CollisionScene::world_only(world.octree());
    let mut scratch = QueryScratch::default();
    let radii = DVec3::new(0.4, 0.9, 0.4);
    let mut out = Vec::new();
    let mut z = lo[1];
    while z <= hi[1] && out.len() < n {
        let mut x = lo[0];
        while x <= hi[0] && out.len() < n {
            if let Some(h) =
                world
                    .octree()
                    .cast_ray(&Ray::new(DVec3::new(x, 80.0, z), -DVec3::Y, 300.0))
                && h.normal.y > 0.8
            {
                let centre = h.point + DVec3::new(0.0, 1.05, 0.0);
                if scene.clearance(centre, radii + DVec3::splat(0.1), &mut scratch) > 1.0 + 1e-3 {
                    out.push(h.point);
                }
            }
            x += spacing;
        }
        z += spacing;
    }
    out
}
