//! The "void" map (issue 15): a procedural map over nothing, for soaking the map's outer edges
//! and its kill height. A 4 × 4 grid of platforms at different heights with gaps of several
//! metres between them, some only 2 cm thick, walkable ramps (some narrow bridges) over the
//! gaps between some neighbours, thin stepping stones in a few gaps, and a player spawn on
//! every other platform. Nothing closes it in: no walls, no floor under it, every outer
//! platform edge drops into the void, so a wandering body walks off edges, falls, leaves the
//! map's horizontal bounds and dies at the kill height (the default: 10 m under the lowest
//! triangle). Deterministic: the same map, triangle for triangle, on every call.
//!
//! The map never exists as a file: `soak run --map generated:void` (and `soak replay --map
//! generated:void`) build it with [`void_map`]; its digest is a hash of its content.

use crate::rng::SimRng;
use engine_content::{Aabb, EntityKind, EntityMarker, MapData, Transform, TriMesh};

/// The name `--map` takes for this map, and its `MapData::source`.
pub const VOID_MAP_NAME: &str = "generated:void";

/// Platforms per side of the grid, and the distance between neighbouring platform centres.
const GRID: usize = 4;
const PITCH: f64 = 14.0;
/// Thickness of a thin platform or stepping stone (the arena's thinnest slab is 1 cm).
pub const THIN: f64 = 0.02;
/// The steepest ramp built between two platforms (a body stands on up to 45°).
const MAX_RAMP_DEG: f64 = 30.0;
const SEED: u64 = 0x5015_0015;

/// One platform of the grid: its centre, half extents (x, z), top height and thickness.
#[derive(Debug, Clone, Copy)]
struct Platform {
    x: f64,
    z: f64,
    hx: f64,
    hz: f64,
    top: f64,
    thickness: f64,
}

/// The void map (see the module documentation).
pub fn void_map() -> MapData {
    let mut rng = SimRng::new(SEED);
    let mut world = TriMesh::default();
    let mut entities = Vec::new();
    let thicker = [0.3, 1.0, 2.5];
    let centre = |k: usize| (k as f64 - (GRID as f64 - 1.0) / 2.0) * PITCH;
    let mut grid = Vec::new();
    for i in 0..GRID {
        let mut column = Vec::new();
        for j in 0..GRID {
            let p = Platform {
                x: centre(i) + rng.range(-1.0, 1.0),
                z: centre(j) + rng.range(-1.0, 1.0),
                hx: rng.range(2.5, 4.5),
                hz: rng.range(2.5, 4.5),
                // Tops from 0 to 6 m, in half metres.
                top: rng.range(0.0, 13.0).floor() * 0.5,
                // Every third platform thin, the others from a slab to a block.
                thickness: if (i * GRID + j).is_multiple_of(3) {
                    THIN
                } else {
                    thicker[(rng.next_u64() % 3) as usize]
                },
            };
            let (x0, x1, z0, z1) = (p.x - p.hx, p.x + p.hx, p.z - p.hz, p.z + p.hz);
            slab(
                &mut world,
                [
                    [x0, p.top, z0],
                    [x0, p.top, z1],
                    [x1, p.top, z1],
                    [x1, p.top, z0],
                ],
                p.thickness,
            );
            if (i + j).is_multiple_of(2) {
                entities.push(EntityMarker {
                    name: format!("spawn_{i}_{j}"),
                    kind: EntityKind::PlayerSpawn,
                    transform: Transform {
                        translation: [p.x as f32, p.top as f32, p.z as f32],
                        ..Transform::IDENTITY
                    },
                    mesh: None,
                });
            }
            column.push(p);
        }
        grid.push(column);
    }
    // Over the gap to each neighbour (+x and +z): a ramp when the climb is walkable and the
    // dice say so, else now and then a stepping stone in the middle of the gap.
    for i in 0..GRID {
        for j in 0..GRID {
            let a = grid[i][j];
            for (ni, nj) in [(i + 1, j), (i, j + 1)] {
                if ni >= GRID || nj >= GRID {
                    continue;
                }
                let b = grid[ni][nj];
                let along_x = ni > i;
                // The facing edges, and the overlap of the two platforms across the gap.
                let (from, to, lo, hi) = if along_x {
                    (
                        a.x + a.hx,
                        b.x - b.hx,
                        (a.z - a.hz).max(b.z - b.hz),
                        (a.z + a.hz).min(b.z + b.hz),
                    )
                } else {
                    (
                        a.z + a.hz,
                        b.z - b.hz,
                        (a.x - a.hx).max(b.x - b.hx),
                        (a.x + a.hx).min(b.x + b.hx),
                    )
                };
                let roll = rng.f64();
                let width = rng.range(1.2, 3.0);
                let walkable =
                    (b.top - a.top).abs() / (to - from) <= MAX_RAMP_DEG.to_radians().tan();
                if walkable && roll < 0.55 && hi - lo > width + 0.5 {
                    let mid = rng.range(lo + width / 2.0, hi - width / 2.0);
                    let (w0, w1) = (mid - width / 2.0, mid + width / 2.0);
                    // Corners counter-clockwise seen from above.
                    let corners = if along_x {
                        [
                            [from, a.top, w0],
                            [from, a.top, w1],
                            [to, b.top, w1],
                            [to, b.top, w0],
                        ]
                    } else {
                        [
                            [w0, a.top, from],
                            [w0, b.top, to],
                            [w1, b.top, to],
                            [w1, a.top, from],
                        ]
                    };
                    slab(&mut world, corners, 0.15);
                } else if roll > 0.75 {
                    let (c, m) = ((from + to) / 2.0, (lo + hi) / 2.0);
                    let (cx, cz) = if along_x { (c, m) } else { (m, c) };
                    let y = (a.top + b.top) / 2.0 - 0.5;
                    slab(
                        &mut world,
                        [
                            [cx - 0.8, y, cz - 0.8],
                            [cx - 0.8, y, cz + 0.8],
                            [cx + 0.8, y, cz + 0.8],
                            [cx + 0.8, y, cz - 0.8],
                        ],
                        THIN,
                    );
                }
            }
        }
    }
    let points = world
        .positions
        .iter()
        .copied()
        .chain(entities.iter().map(|e| e.transform.translation));
    let bounds = Aabb::from_points(points).expect("the grid has triangles");
    let mut map = MapData {
        source: VOID_MAP_NAME.into(),
        digest: [0; 32],
        world,
        features: Vec::new(),
        entities,
        lights: Vec::new(),
        bounds,
        kill_height: None,
    };
    map.digest = content_digest(&map);
    map
}

/// A closed slab under the quad `top` (corners counter-clockwise seen from above), `thickness`
/// deep, its faces pointing out: 8 vertices (the top's, then the bottom's), 12 triangles.
fn slab(m: &mut TriMesh, top: [[f64; 3]; 4], thickness: f64) {
    let i = m.positions.len() as u32;
    let f32s = |p: [f64; 3]| p.map(|v| v as f32);
    m.positions.extend(top.map(f32s));
    m.positions
        .extend(top.map(|[x, y, z]| f32s([x, y - thickness, z])));
    let t = |k: u32| i + k % 4;
    let b = |k: u32| i + 4 + k % 4;
    m.indices.extend([[t(0), t(1), t(2)], [t(0), t(2), t(3)]]);
    m.indices.extend([[b(0), b(2), b(1)], [b(0), b(3), b(2)]]);
    for k in 0..4 {
        m.indices
            .extend([[t(k), b(k), b(k + 1)], [t(k), b(k + 1), t(k + 1)]]);
    }
}

/// 32 bytes naming the map's content (FNV-1a 64 over its postcard encoding, four ways): a
/// generated map has no file to hash, and a reproduction file refuses a map whose digest
/// differs.
fn content_digest(map: &MapData) -> [u8; 32] {
    let bytes = postcard::to_allocvec(&(&map.world, &map.entities, &map.kill_height))
        .expect("plain data serialises");
    let mut out = [0u8; 32];
    for (k, chunk) in out.chunks_mut(8).enumerate() {
        let h = bytes.iter().fold(
            0xcbf2_9ce4_8422_2325u64 ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3),
        );
        chunk.copy_from_slice(&h.to_le_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{World, WorldConfig};

    #[test]
    fn the_void_map_is_deterministic_open_and_every_spawn_is_usable() {
        let map = void_map();
        assert_eq!(map, void_map(), "same map every call");
        let world = World::new(&map, WorldConfig::default()).expect("the void map plays");
        assert!(
            world.spawn_problems().is_empty(),
            "every spawn stands on a platform: {:?}",
            world.spawn_problems()
        );
        assert_eq!(map.entities.len(), GRID * GRID / 2);
        // Several heights; the 16 platforms and, over the gaps, ramps and stones.
        let tops: std::collections::BTreeSet<i64> = map
            .entities
            .iter()
            .map(|e| (e.transform.translation[1] * 2.0) as i64)
            .collect();
        assert!(tops.len() >= 3, "spawn heights {tops:?}");
        let slabs = map.world.triangle_count() / 12;
        assert!(slabs >= GRID * GRID + 6, "{slabs} slabs");
        // Thin ones: a slab's top and bottom 2 cm apart.
        let thin = (0..slabs)
            .filter(|k| {
                let top = map.world.positions[k * 8];
                let bottom = map.world.positions[k * 8 + 4];
                (f64::from(top[1] - bottom[1]) - THIN).abs() < 1e-4
            })
            .count();
        assert!(thin >= 5, "{thin} thin slabs");
        // Nothing above the highest top (no walls, no roof); nothing under the map but the
        // kill height, 10 m under its lowest triangle.
        let b = map.world.bounds().unwrap();
        assert!(b.max[1] <= 6.0 + 1e-6 && b.min[1] >= -2.5 - 1e-6, "{b:?}");
        assert!((map.kill_height() - (f64::from(b.min[1]) - 10.0)).abs() < 1e-4);
    }
}
