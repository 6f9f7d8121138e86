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

/// A map shaped like the detailed third-party maps players bring (issue 16, part 4): an
/// 80 m × 80 m floor tessellated into 0.4 m cells, finely tessellated pipes lying across it,
/// columns, arches to walk under and flights of stairs, about 220 000 triangles in all, and
/// only 10 spawn points.
#[allow(
    dead_code,
    reason = "the tick bench's; the net bench shares this module"
)]
pub fn detailed_map() -> MapData {
    let mut m = TriMesh::default();
    let quad = |m: &mut TriMesh, q: [[f32; 3]; 4]| {
        let i = m.positions.len() as u32;
        m.positions.extend(q);
        m.indices.extend([[i, i + 1, i + 2], [i, i + 2, i + 3]]);
    };
    // The floor: 200 × 200 cells of 0.4 m.
    let cell = 0.4f32;
    for i in 0..200 {
        for j in 0..200 {
            let (x, z) = (-40.0 + i as f32 * cell, -40.0 + j as f32 * cell);
            quad(
                &mut m,
                [
                    [x, 0.0, z],
                    [x, 0.0, z + cell],
                    [x + cell, 0.0, z + cell],
                    [x + cell, 0.0, z],
                ],
            );
        }
    }
    // A tube of `segments` around a path of `rings + 1` points (`at(k)`, with the tube's two
    // cross-section axes).
    let tube = |m: &mut TriMesh,
                radius: f32,
                segments: usize,
                rings: usize,
                at: &dyn Fn(usize) -> ([f32; 3], [f32; 3], [f32; 3])| {
        let base = m.positions.len() as u32;
        for k in 0..=rings {
            let (c, u, v) = at(k);
            for s in 0..segments {
                let a = std::f32::consts::TAU * s as f32 / segments as f32;
                let (sin, cos) = a.sin_cos();
                m.positions.push(std::array::from_fn(|d| {
                    c[d] + radius * (cos * u[d] + sin * v[d])
                }));
            }
        }
        let seg = segments as u32;
        for k in 0..rings as u32 {
            for s in 0..seg {
                let (a, b) = (base + k * seg + s, base + k * seg + (s + 1) % seg);
                let (c, d) = (a + seg, b + seg);
                m.indices.extend([[a, b, d], [a, d, c]]);
            }
        }
    };
    // Ten pipes of 0.2 m radius lying along x (a body steps over them).
    for p in 0..10 {
        let z = -36.0 + 8.0 * p as f32;
        tube(&mut m, 0.2, 24, 80, &|k| {
            (
                [-30.0 + 60.0 * k as f32 / 80.0, 0.2, z],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            )
        });
    }
    // Forty columns, 0.5 m radius, 4 m tall.
    for c in 0..40 {
        let (x, z) = (
            -35.0 + 10.0 * (c % 8) as f32,
            -32.0 + 16.0 * (c / 8) as f32 + 4.0,
        );
        tube(&mut m, 0.5, 48, 20, &|k| {
            (
                [x, 4.0 * k as f32 / 20.0, z],
                [1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0],
            )
        });
    }
    // Twelve arches: half tori of 3 m radius and a 0.3 m tube, standing on the floor.
    for a in 0..12 {
        let (x, z) = (-30.0 + 12.0 * (a % 6) as f32, -20.0 + 40.0 * (a / 6) as f32);
        tube(&mut m, 0.3, 16, 48, &|k| {
            let t = std::f32::consts::PI * k as f32 / 48.0;
            let (sin, cos) = t.sin_cos();
            (
                [x + 3.0 * cos, 3.0 * sin, z],
                [cos, sin, 0.0],
                [0.0, 0.0, 1.0],
            )
        });
    }
    // Eight flights of 16 steps, 0.2 m high and 0.3 m deep, 2 m wide, each a closed box.
    for f in 0..8 {
        let (x0, z0) = (-38.0 + 10.0 * f as f32, 37.0);
        for s in 0..16 {
            let (lo, hi) = (
                [x0, 0.0, z0 - 0.3 * (s + 1) as f32],
                [x0 + 2.0, 0.2 * (s + 1) as f32, z0 - 0.3 * s as f32],
            );
            let [a, b, c] = lo;
            let [d, e, g] = hi;
            quad(&mut m, [[a, e, c], [a, e, g], [d, e, g], [d, e, c]]);
            quad(&mut m, [[a, b, c], [d, b, c], [d, e, c], [a, e, c]]);
            quad(&mut m, [[a, b, g], [a, e, g], [d, e, g], [d, b, g]]);
            quad(&mut m, [[a, b, c], [a, e, c], [a, e, g], [a, b, g]]);
            quad(&mut m, [[d, b, c], [d, b, g], [d, e, g], [d, e, c]]);
        }
    }
    let bounds = Aabb::from_points(m.positions.iter().copied()).expect("non-empty map");
    let entities = (0..10)
        .map(|k| EntityMarker {
            name: format!("spawn_{k}"),
            kind: EntityKind::PlayerSpawn,
            transform: Transform {
                translation: [
                    -30.0 + 15.0 * (k % 5) as f32,
                    0.0,
                    -24.0 + 48.0 * (k / 5) as f32,
                ],
                ..Transform::IDENTITY
            },
            mesh: None,
        })
        .collect();
    MapData {
        source: "detailed".into(),
        digest: [3; 32],
        world: m,
        features: Vec::new(),
        entities,
        lights: Vec::new(),
        bounds,
        kill_height: None,
    }
}
