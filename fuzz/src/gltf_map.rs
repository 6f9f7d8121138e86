//! The glTF map loader: bytes (GLB, or JSON glTF with data: URIs) → `load_map_bytes`, and a map
//! that loads with a player spawn → `World::new` (the physics octree over its triangles, its
//! entities brought to life) and a few ticks with a player in it.
//! Asserted: no panic; a loaded map keeps the loader's promises (every index in range, every
//! position, transform and light finite, feature ranges inside the world's triangles); the
//! world built from it stays finite.

use engine_content::{MapData, TriMesh, load_map_bytes};
use engine_sim::world::{World, WorldConfig};

use crate::sim_input::check_world;

fn check_mesh(mesh: &TriMesh, what: &str) {
    let n = mesh.positions.len();
    for t in &mesh.indices {
        assert!(
            t.iter().all(|&i| (i as usize) < n),
            "{what}: index out of range in {t:?} ({n} positions)"
        );
    }
    for p in &mesh.positions {
        assert!(
            p.iter().all(|v| v.is_finite()),
            "{what}: non-finite position {p:?}"
        );
    }
}

/// The promises `load_map_bytes` makes about a map it returns.
pub fn check_map(map: &MapData) {
    check_mesh(&map.world, "world");
    for f in &map.features {
        assert!(
            f.triangles.start <= f.triangles.end && f.triangles.end <= map.world.indices.len(),
            "feature '{}' names triangles {:?} of {}",
            f.name,
            f.triangles,
            map.world.indices.len()
        );
    }
    for e in &map.entities {
        let t = &e.transform;
        assert!(
            t.translation
                .iter()
                .chain(&t.rotation)
                .chain(&t.scale)
                .all(|v| v.is_finite()),
            "marker '{}': non-finite transform {t:?}",
            e.name
        );
        if let Some(mesh) = &e.mesh {
            check_mesh(mesh, &e.name);
        }
    }
    for l in &map.lights {
        assert!(
            l.position
                .iter()
                .chain(&l.direction)
                .chain(&l.color)
                .all(|v| v.is_finite())
                && l.intensity.is_finite(),
            "light '{}' is not finite: {l:?}",
            l.name
        );
    }
}

pub fn run(data: &[u8]) {
    let Ok(map) = load_map_bytes("fuzz.glb", data) else {
        return;
    };
    check_map(&map);
    let config = WorldConfig {
        soldiers: true,
        ..WorldConfig::default()
    };
    let Ok(mut world) = World::new(&map, config) else {
        return;
    };
    world.add_player(0);
    for _ in 0..3 {
        world.step(world.tick() + 1, &[]);
        check_world(&world);
    }
}
