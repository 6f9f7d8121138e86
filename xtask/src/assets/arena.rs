//! The default arena `assets/maps/arena.glb`: the static layout (floor, walls, ramps, building
//! with stairs, upper floor, shaft and roof, pillars, corners, corridor, thin test objects,
//! emissive panels, a pit open to the void with a balcony over it), the entity markers
//! (spawns, soldiers, the elevator and its triggers, the pit's kill volume, a jump pad, a
//! teleporter pair, pickups) and the lights. The named nodes and their world-space
//! geometry are a contract that the physics tests rely on; see `assets/README.md`.

use anyhow::Result;
use serde_json::{Value, json};

use super::glb::{GltfBuilder, NodeSpec, num, nums64};
use super::materials::{
    BRICK, CONCRETE, METAL, MaterialDef, PANEL_EMISSIVE, ROOF_TILES, TextureFile, UV_METRES,
    add_materials,
};
use super::math::{V3, aim_minus_z, deg, sin_cos, sub, tan, yaw_towards};
use super::mesh::Mesh;

/// Materials of the arena, in glTF material order.
pub const MATERIALS: [MaterialDef; 5] = [CONCRETE, BRICK, METAL, PANEL_EMISSIVE, ROOF_TILES];

/// Index into [`MATERIALS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mat {
    Concrete = 0,
    Brick = 1,
    Metal = 2,
    Panel = 3,
    Roof = 4,
}

impl Mat {
    pub fn def(self) -> MaterialDef {
        MATERIALS[self as usize]
    }
}

/// A named static node: one primitive per part, vertices in world space unless `translation`
/// places them.
#[derive(Debug)]
pub struct Piece {
    pub name: String,
    pub parts: Vec<(Mesh, Mat)>,
    pub translation: Option<V3>,
}

/// An entity marker node.
#[derive(Debug)]
pub struct EntitySpec {
    pub name: String,
    pub translation: V3,
    pub rotation: Option<[f64; 4]>,
    pub extras: Value,
    pub mesh: Option<(Mesh, Mat)>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LightType {
    Directional,
    Point { range: f64 },
    Spot { range: f64, inner: f64, outer: f64 },
}

#[derive(Debug, Clone)]
pub struct LightSpec {
    pub name: String,
    pub ty: LightType,
    pub color: [f64; 3],
    pub intensity: f64,
    pub position: V3,
    /// Where the light shines (directional and spot).
    pub direction: Option<V3>,
}

/// The whole arena before encoding.
#[derive(Debug)]
pub struct Layout {
    pub pieces: Vec<Piece>,
    pub entities: Vec<EntitySpec>,
    pub lights: Vec<LightSpec>,
}

/// Ramp names, centre x and slope angle in degrees.
pub const RAMPS: [(&str, f64, f64); 4] = [
    ("ramp_15", -30.0, 15.0),
    ("ramp_30", -24.0, 30.0),
    ("ramp_45", -18.0, 45.0),
    ("ramp_60", -12.0, 60.0),
];
pub const RAMP_START_Z: f64 = -30.0;
pub const RAMP_HEIGHT: f64 = 3.0;
pub const ROOF_PITCH_DEG: f64 = 25.0;
pub const SPAWN_CENTRE: V3 = [0.0, 0.0, -5.0];
pub const SPAWN_RADIUS: f64 = 8.0;
pub const ELEVATOR_AT: V3 = [27.0, 0.0, 21.0];

fn piece(name: &str, parts: Vec<(Mesh, Mat)>) -> Piece {
    Piece {
        name: name.to_owned(),
        parts,
        translation: None,
    }
}

fn boxes(boxes: &[(V3, V3)]) -> Mesh {
    let mut m = Mesh::new(UV_METRES);
    for &(lo, hi) in boxes {
        m.cuboid(lo, hi);
    }
    m
}

fn one_box(name: &str, lo: V3, hi: V3, mat: Mat) -> Piece {
    piece(name, vec![(boxes(&[(lo, hi)]), mat)])
}

/// Floor top y = 0, bottom y = -0.5, in 4 m cells (smaller triangles for the octrees), open
/// over the pit.
fn floor() -> Piece {
    let cuts: Vec<f64> = (0..=20).map(|i| -40.0 + 4.0 * f64::from(i)).collect();
    let mut m = Mesh::new(UV_METRES);
    m.grid_slab(&cuts, &cuts, -0.5, 0.0, &|i, j| {
        let (x, z) = (cuts[i], cuts[j]);
        !((PIT_MIN[0]..PIT_MAX[0]).contains(&x) && (PIT_MIN[1]..PIT_MAX[1]).contains(&z))
    });
    piece("floor", vec![(m, Mat::Concrete)])
}

/// The pit in the floor (x, z): 8 × 8 m, open below; a kill volume fills it under the floor.
pub const PIT_MIN: [f64; 2] = [16.0, -28.0];
pub const PIT_MAX: [f64; 2] = [24.0, -20.0];
/// How deep the pit's walls go; nothing is under them.
pub const PIT_DEPTH: f64 = 8.0;
/// The balcony: a slab whose top is at y = 4, over the west half of the pit, its east edge
/// open over the void.
pub const BALCONY_MIN: V3 = [12.0, 3.8, -28.0];
pub const BALCONY_MAX: V3 = [20.0, 4.0, -20.0];
/// Where the jump pad throws a body: feet on the balcony.
pub const JUMP_PAD_AT: V3 = [21.0, 0.0, -14.0];
pub const JUMP_PAD_TARGET: V3 = [14.5, 4.0, -24.0];

/// The pit's walls (from the floor down to `PIT_DEPTH`, no bottom) and the balcony.
fn pit_and_balcony(out: &mut Vec<Piece>) {
    let ([x0, z0], [x1, z1], t, y) = (PIT_MIN, PIT_MAX, 0.3, -PIT_DEPTH);
    out.push(piece(
        "pit_walls",
        vec![(
            boxes(&[
                ([x0, y, z0], [x0 + t, 0.0, z1]),
                ([x1 - t, y, z0], [x1, 0.0, z1]),
                ([x0 + t, y, z0], [x1 - t, 0.0, z0 + t]),
                ([x0 + t, y, z1 - t], [x1 - t, 0.0, z1]),
            ]),
            Mat::Concrete,
        )],
    ));
    out.push(one_box("balcony", BALCONY_MIN, BALCONY_MAX, Mat::Metal));
}

/// Top edge z of a ramp.
pub fn ramp_top_z(angle_deg: f64) -> f64 {
    RAMP_START_Z + RAMP_HEIGHT / tan(deg(angle_deg))
}

fn ramps(out: &mut Vec<Piece>) {
    for (name, cx, angle) in RAMPS {
        let (x0, x1, z0, h) = (cx - 1.5, cx + 1.5, RAMP_START_Z, RAMP_HEIGHT);
        let zt = ramp_top_z(angle);
        let mut m = Mesh::new(UV_METRES);
        m.convex_solid(&[
            vec![[x0, 0.0, z0], [x1, 0.0, z0], [x1, 0.0, zt], [x0, 0.0, zt]],
            vec![[x0, 0.0, z0], [x1, 0.0, z0], [x1, h, zt], [x0, h, zt]],
            vec![[x0, 0.0, zt], [x1, 0.0, zt], [x1, h, zt], [x0, h, zt]],
            vec![[x0, 0.0, z0], [x0, 0.0, zt], [x0, h, zt]],
            vec![[x1, 0.0, z0], [x1, 0.0, zt], [x1, h, zt]],
        ]);
        out.push(piece(name, vec![(m, Mat::Concrete)]));
        out.push(one_box(
            &format!("{name}_top"),
            [x0, 0.0, zt],
            [x1, h, zt + 3.0],
            Mat::Metal,
        ));
    }
}

fn building(out: &mut Vec<Piece>) {
    let (t, h) = (0.3, 8.0);
    out.push(piece(
        "building_wall_south",
        vec![(
            boxes(&[
                ([10.0, 0.0, 10.0], [19.0, h, 10.0 + t]),
                ([21.0, 0.0, 10.0], [30.0, h, 10.0 + t]),
                ([19.0, 2.5, 10.0], [21.0, h, 10.0 + t]),
            ]),
            Mat::Brick,
        )],
    ));
    out.push(one_box(
        "building_wall_north",
        [10.0, 0.0, 25.0 - t],
        [30.0, h, 25.0],
        Mat::Brick,
    ));
    out.push(one_box(
        "building_wall_west",
        [10.0, 0.0, 10.0 + t],
        [10.0 + t, h, 25.0 - t],
        Mat::Brick,
    ));
    out.push(one_box(
        "building_wall_east",
        [30.0 - t, 0.0, 10.0 + t],
        [30.0, h, 25.0 - t],
        Mat::Brick,
    ));

    // Upper floor: interior footprint minus the stairwell and the shaft interior.
    let xs = [10.3, 12.0, 16.8, 26.0, 28.0, 29.7];
    let zs = [10.3, 11.0, 12.5, 20.0, 22.0, 24.7];
    let mut slab = Mesh::new(UV_METRES);
    slab.grid_slab(&xs, &zs, 3.7, 4.0, &|i, j| {
        !((i, j) == (1, 1) || (i, j) == (3, 3))
    });
    out.push(piece("building_floor2", vec![(slab, Mat::Concrete)]));

    let mut stairs = Mesh::new(UV_METRES);
    stairs.staircase(12.0, 11.0, 12.5, 16, 0.25, 0.3);
    out.push(piece("stairs", vec![(stairs, Mat::Metal)]));

    out.push(piece(
        "elevator_shaft",
        vec![(
            boxes(&[
                ([25.8, 0.0, 19.8], [28.2, h, 20.0]),
                ([25.8, 0.0, 22.0], [28.2, h, 22.2]),
                ([28.0, 0.0, 20.0], [28.2, h, 22.0]),
                ([25.8, 2.5, 20.0], [26.0, 4.0, 22.0]),
                ([25.8, 6.5, 20.0], [26.0, h, 22.0]),
            ]),
            Mat::Metal,
        )],
    ));

    // Gable roof: ridge along x at the middle of the 15 m span.
    let ridge = h + 7.5 * tan(deg(ROOF_PITCH_DEG));
    let inside = [20.0, h + 1.0, 17.5];
    let mut tiles = Mesh::new(UV_METRES);
    tiles.face_away_from(
        &[
            [10.0, h, 10.0],
            [30.0, h, 10.0],
            [30.0, ridge, 17.5],
            [10.0, ridge, 17.5],
        ],
        inside,
    );
    tiles.face_away_from(
        &[
            [10.0, h, 25.0],
            [30.0, h, 25.0],
            [30.0, ridge, 17.5],
            [10.0, ridge, 17.5],
        ],
        inside,
    );
    let mut gables = Mesh::new(UV_METRES);
    gables.face_away_from(
        &[[10.0, h, 10.0], [10.0, h, 25.0], [10.0, ridge, 17.5]],
        inside,
    );
    gables.face_away_from(
        &[[30.0, h, 10.0], [30.0, h, 25.0], [30.0, ridge, 17.5]],
        inside,
    );
    let mut ceiling = Mesh::new(UV_METRES);
    ceiling.face_away_from(
        &[
            [10.0, h, 10.0],
            [30.0, h, 10.0],
            [30.0, h, 25.0],
            [10.0, h, 25.0],
        ],
        inside,
    );
    out.push(piece(
        "roof_sloped",
        vec![
            (tiles, Mat::Roof),
            (gables, Mat::Brick),
            (ceiling, Mat::Concrete),
        ],
    ));
}

fn pillars(out: &mut Vec<Piece>) {
    let ring: Vec<[f64; 2]> = (0..12)
        .map(|k| {
            let (s, c) = sin_cos(deg(30.0 * f64::from(k)));
            [0.5 * c, 0.5 * s]
        })
        .collect();
    for i in 0..6 {
        let mut m = Mesh::new(UV_METRES);
        m.prism(&ring, 0.0, 6.0);
        out.push(Piece {
            name: format!("pillar_{i}"),
            parts: vec![(m, Mat::Concrete)],
            translation: Some([-10.0 + 4.0 * f64::from(i), 0.0, 5.0]),
        });
    }
}

fn corners_and_tests(out: &mut Vec<Piece>) {
    out.push(piece(
        "corner_90",
        vec![(
            boxes(&[
                ([-30.5, 0.0, 19.5], [-24.0, 3.0, 20.0]),
                ([-30.5, 0.0, 20.0], [-30.0, 3.0, 26.0]),
            ]),
            Mat::Brick,
        )],
    ));

    // Inner faces from the apex along (±sin 15°, 0, cos 15°); mitred at x = -15 behind it.
    let (s, c) = sin_cos(deg(15.0));
    let (ax, az) = (-15.0, 20.0);
    let end = [ax + 6.0 * s, az + 6.0 * c];
    let out_dir = [c, -s];
    let end_out = [end[0] + 0.5 * out_dir[0], end[1] + 0.5 * out_dir[1]];
    let mitre = [ax, az - 0.5 / s];
    let right = [[ax, az], end, end_out, mitre];
    let left = right.map(|[x, z]| [2.0 * ax - x, z]);
    let mut m = Mesh::new(UV_METRES);
    m.prism(&right, 0.0, 3.0);
    m.prism(&left, 0.0, 3.0);
    out.push(piece("corner_30", vec![(m, Mat::Brick)]));

    out.push(piece(
        "corridor_narrow",
        vec![(
            boxes(&[
                ([-0.8, 0.0, 30.0], [-0.3, 3.0, 34.0]),
                ([0.3, 0.0, 30.0], [0.8, 3.0, 34.0]),
            ]),
            Mat::Brick,
        )],
    ));
    out.push(one_box(
        "slab_thin",
        [-5.0, 2.99, -25.0],
        [5.0, 3.0, -15.0],
        Mat::Metal,
    ));
    out.push(one_box(
        "wall_thin",
        [5.0, 0.0, -10.0],
        [5.01, 4.0, 0.0],
        Mat::Metal,
    ));
}

/// Emissive panels 5 cm proud of walls, above head height.
fn panels(out: &mut Vec<Piece>) {
    let specs: [(V3, V3); 7] = [
        ([-21.0, 3.0, 38.95], [-19.0, 3.5, 39.0]),
        ([19.0, 3.0, 38.95], [21.0, 3.5, 39.0]),
        ([-39.0, 3.0, -1.0], [-38.95, 3.5, 1.0]),
        ([38.95, 3.0, -21.0], [39.0, 3.5, -19.0]),
        ([-1.0, 3.0, -39.0], [1.0, 3.5, -38.95]),
        ([10.3, 6.0, 18.0], [10.35, 6.5, 20.0]),
        ([15.0, 2.5, 24.65], [17.0, 3.0, 24.7]),
    ];
    for (i, (lo, hi)) in specs.into_iter().enumerate() {
        out.push(one_box(&format!("panel_{i}"), lo, hi, Mat::Panel));
    }
}

fn waypoints_json(points: &[V3]) -> Value {
    Value::Array(points.iter().map(|p| nums64(p)).collect())
}

/// Soldier patrol loops on open floor.
pub const SOLDIER_ROUTES: [[V3; 4]; 4] = [
    [
        [-20.0, 0.0, 28.0],
        [-8.0, 0.0, 28.0],
        [-8.0, 0.0, 34.0],
        [-20.0, 0.0, 34.0],
    ],
    [
        [33.0, 0.0, -10.0],
        [33.0, 0.0, 30.0],
        [36.0, 0.0, 30.0],
        [36.0, 0.0, -10.0],
    ],
    [
        [-20.0, 0.0, -35.0],
        [20.0, 0.0, -35.0],
        [20.0, 0.0, -32.5],
        [-20.0, 0.0, -32.5],
    ],
    [
        [12.0, 0.0, -12.0],
        [28.0, 0.0, -12.0],
        [28.0, 0.0, 4.0],
        [12.0, 0.0, 4.0],
    ],
];

fn entities() -> Vec<EntitySpec> {
    let mut out = Vec::new();
    for k in 0..8 {
        let (s, c) = sin_cos(deg(22.5 + 45.0 * f64::from(k)));
        let p = [
            SPAWN_CENTRE[0] + SPAWN_RADIUS * s,
            0.0,
            SPAWN_CENTRE[2] + SPAWN_RADIUS * c,
        ];
        out.push(EntitySpec {
            name: format!("spawn_player_{k}"),
            translation: p,
            rotation: Some(yaw_towards(sub(SPAWN_CENTRE, p))),
            extras: json!({"entity": "player_spawn"}),
            mesh: None,
        });
    }
    for (i, route) in SOLDIER_ROUTES.iter().enumerate() {
        out.push(EntitySpec {
            name: format!("soldier_{i}"),
            translation: route[0],
            rotation: Some(yaw_towards(sub(route[1], route[0]))),
            extras: json!({"entity": "soldier_spawn", "waypoints": waypoints_json(route)}),
            mesh: None,
        });
    }
    let mut platform = Mesh::new(UV_METRES);
    platform.cuboid([-0.9, -0.2, -0.9], [0.9, 0.0, 0.9]);
    out.push(EntitySpec {
        name: "elevator".into(),
        translation: ELEVATOR_AT,
        rotation: None,
        extras: json!({
            "entity": "elevator", "floors": [num(0.0), num(4.0)], "wait": num(2.0),
            "speed": num(2.0), "door_timeout": num(3.0)
        }),
        mesh: Some((platform, Mat::Metal)),
    });
    for (floor, y) in [(0u32, 1.0), (1, 5.0)] {
        out.push(EntitySpec {
            name: format!("trigger_elevator_{floor}"),
            translation: [25.2, y, 21.0],
            rotation: None,
            extras: json!({
                "entity": "trigger", "half_extents": nums64(&[0.6, 1.0, 0.8]),
                "target": "elevator", "action": "call", "floor": floor
            }),
            mesh: None,
        });
    }
    map_features(&mut out);
    out.push(EntitySpec {
        name: "trigger_arena_centre".into(),
        translation: [0.0, 1.0, 0.0],
        rotation: None,
        extras: json!({"entity": "trigger", "half_extents": nums64(&[2.0, 1.0, 2.0])}),
        mesh: None,
    });
    out
}

/// A marker without a mesh.
fn marker(name: &str, translation: V3, rotation: Option<[f64; 4]>, extras: Value) -> EntitySpec {
    EntitySpec {
        name: name.into(),
        translation,
        rotation,
        extras,
        mesh: None,
    }
}

/// The map entities a converted real map brings: the pit's kill volume, the jump pad onto the
/// balcony, a teleporter pair (one keeping speed, one not) and health, ammo and armour pickups.
fn map_features(out: &mut Vec<EntitySpec>) {
    let [x0, z0] = PIT_MIN;
    let [x1, z1] = PIT_MAX;
    out.push(marker(
        "pit_kill",
        [(x0 + x1) / 2.0, -5.0, (z0 + z1) / 2.0],
        None,
        json!({"entity": "hurt", "kill": true,
               "half_extents": nums64(&[(x1 - x0) / 2.0, 3.0, (z1 - z0) / 2.0])}),
    ));
    out.push(marker(
        "jump_pad_balcony",
        JUMP_PAD_AT,
        None,
        json!({"entity": "jump_pad", "target": "jump_pad_balcony_target", "apex": num(1.5),
               "half_extents": nums64(&[0.8, 0.5, 0.8])}),
    ));
    out.push(marker(
        "jump_pad_balcony_target",
        JUMP_PAD_TARGET,
        None,
        json!({"entity": "target"}),
    ));
    // Teleporter A (keeps speed) sends to the south-east corner facing west; B (stops) sends
    // back north of A facing north.
    for (name, at, dest, facing, keep) in [
        (
            "teleporter_a",
            [31.0, 0.0, -18.0],
            [35.0, 0.0, -30.0],
            [-1.0, 0.0, 0.0],
            true,
        ),
        (
            "teleporter_b",
            [28.0, 0.0, -32.0],
            [31.0, 0.0, -23.0],
            [0.0, 0.0, 1.0],
            false,
        ),
    ] {
        let dest_name = format!("{name}_destination");
        out.push(marker(
            name,
            at,
            None,
            json!({"entity": "teleporter", "target": dest_name, "keep_speed": keep,
                   "half_extents": nums64(&[0.8, 0.5, 0.8])}),
        ));
        out.push(marker(
            &dest_name,
            dest,
            Some(yaw_towards(facing)),
            json!({"entity": "target"}),
        ));
    }
    for (name, at, item, amount, respawn) in [
        (
            "pickup_health_balcony",
            [13.5, 4.5, -26.5],
            "health",
            50.0,
            30.0,
        ),
        (
            "pickup_health_floor",
            [24.0, 0.5, -15.0],
            "health",
            25.0,
            20.0,
        ),
        ("pickup_ammo_floor", [10.0, 0.5, -20.0], "ammo", 25.0, 20.0),
        (
            "pickup_armour_corner",
            [36.0, 0.5, -36.0],
            "armour",
            50.0,
            30.0,
        ),
    ] {
        out.push(marker(
            name,
            at,
            None,
            json!({"entity": "pickup", "item": item, "amount": num(amount),
                   "respawn": num(respawn)}),
        ));
    }
}

fn lights() -> Vec<LightSpec> {
    const WARM: [f64; 3] = [1.0, 0.86, 0.7];
    const COOL: [f64; 3] = [0.7, 0.82, 1.0];
    const RED: [f64; 3] = [1.0, 0.35, 0.3];
    const GREEN: [f64; 3] = [0.45, 1.0, 0.5];
    const AMBER: [f64; 3] = [1.0, 0.65, 0.25];
    const CYAN: [f64; 3] = [0.35, 0.9, 1.0];
    const MAGENTA: [f64; 3] = [1.0, 0.4, 0.9];
    let mut out = vec![LightSpec {
        name: "light_sun".into(),
        ty: LightType::Directional,
        color: [1.0, 0.96, 0.88],
        intensity: 2.5,
        position: [0.0, 30.0, 0.0],
        direction: Some([0.35, -1.0, 0.25]),
    }];
    let mut point = |name: String, position: V3, color: [f64; 3], range: f64| {
        out.push(LightSpec {
            name,
            ty: LightType::Point { range },
            color,
            intensity: 40.0,
            position,
            direction: None,
        });
    };
    let ground: [(V3, [f64; 3]); 6] = [
        ([14.0, 3.4, 16.0], WARM),
        ([20.0, 3.4, 13.0], WARM),
        ([20.0, 3.4, 20.0], AMBER),
        ([24.0, 3.4, 16.0], WARM),
        ([16.0, 3.4, 22.0], COOL),
        ([24.0, 3.4, 23.0], CYAN),
    ];
    for (i, (p, c)) in ground.into_iter().enumerate() {
        point(format!("light_building_ground_{i}"), p, c, 8.0);
    }
    let upper: [(V3, [f64; 3]); 6] = [
        ([14.0, 7.4, 14.0], WARM),
        ([20.0, 7.4, 14.0], COOL),
        ([26.0, 7.4, 14.0], WARM),
        ([14.0, 7.4, 21.0], MAGENTA),
        ([20.0, 7.4, 21.0], WARM),
        ([24.0, 7.4, 23.0], GREEN),
    ];
    for (i, (p, c)) in upper.into_iter().enumerate() {
        point(format!("light_building_upper_{i}"), p, c, 8.0);
    }
    let walls: [(V3, [f64; 3]); 10] = [
        ([-25.0, 5.0, 38.0], WARM),
        ([0.0, 5.0, 38.0], CYAN),
        ([25.0, 5.0, 38.0], WARM),
        ([-25.0, 5.0, -38.0], RED),
        ([0.0, 5.0, -38.0], WARM),
        ([25.0, 5.0, -38.0], GREEN),
        ([38.0, 5.0, -20.0], AMBER),
        ([38.0, 5.0, 5.0], COOL),
        ([-38.0, 5.0, -10.0], MAGENTA),
        ([-38.0, 5.0, 10.0], WARM),
    ];
    for (i, (p, c)) in walls.into_iter().enumerate() {
        point(format!("light_wall_{i}"), p, c, 12.0);
    }
    for (i, (_, cx, angle)) in RAMPS.iter().enumerate() {
        let colours = [RED, AMBER, GREEN, CYAN];
        let z = 0.5 * (RAMP_START_Z + ramp_top_z(*angle));
        point(format!("light_ramp_{i}"), [*cx, 6.0, z], colours[i], 10.0);
    }
    point("light_corner_90".into(), [-27.0, 2.5, 23.0], AMBER, 6.0);
    point("light_corner_30".into(), [-15.0, 2.5, 23.5], COOL, 6.0);
    let mut spot = |name: &str, position: V3, direction: V3, color: [f64; 3], range: f64| {
        out.push(LightSpec {
            name: name.into(),
            ty: LightType::Spot {
                range,
                inner: 0.35,
                outer: 0.6,
            },
            color,
            intensity: 120.0,
            position,
            direction: Some(direction),
        });
    };
    spot(
        "light_spot_door",
        [20.0, 4.5, 8.5],
        [0.0, -1.0, -0.3],
        WARM,
        10.0,
    );
    spot(
        "light_spot_corridor",
        [0.0, 5.5, 32.0],
        [0.0, -1.0, 0.0],
        COOL,
        9.0,
    );
    spot(
        "light_spot_slab",
        [0.0, 7.0, -20.0],
        [0.0, -1.0, 0.0],
        WARM,
        10.0,
    );
    spot(
        "light_spot_ramps",
        [-21.0, 9.0, -33.0],
        [0.0, -1.0, 0.5],
        WARM,
        12.0,
    );
    out
}

/// The arena before encoding.
pub fn layout() -> Layout {
    let mut pieces = vec![floor()];
    for (name, lo, hi) in [
        ("wall_north", [-40.0, 0.0, 39.0], [40.0, 6.0, 40.0]),
        ("wall_south", [-40.0, 0.0, -40.0], [40.0, 6.0, -39.0]),
        ("wall_east", [39.0, 0.0, -40.0], [40.0, 6.0, 40.0]),
        ("wall_west", [-40.0, 0.0, -40.0], [-39.0, 6.0, 40.0]),
    ] {
        pieces.push(one_box(name, lo, hi, Mat::Brick));
    }
    ramps(&mut pieces);
    building(&mut pieces);
    pillars(&mut pieces);
    corners_and_tests(&mut pieces);
    panels(&mut pieces);
    pit_and_balcony(&mut pieces);
    Layout {
        pieces,
        entities: entities(),
        lights: lights(),
    }
}

fn light_json(l: &LightSpec) -> Value {
    let mut v =
        json!({"name": l.name, "color": nums64(&l.color), "intensity": num(l.intensity as f32)});
    match l.ty {
        LightType::Directional => v["type"] = json!("directional"),
        LightType::Point { range } => {
            v["type"] = json!("point");
            v["range"] = num(range as f32);
        }
        LightType::Spot {
            range,
            inner,
            outer,
        } => {
            v["type"] = json!("spot");
            v["range"] = num(range as f32);
            v["spot"] =
                json!({"innerConeAngle": num(inner as f32), "outerConeAngle": num(outer as f32)});
        }
    }
    v
}

/// The GLB bytes and the textures embedded in it.
pub fn build() -> Result<(Vec<u8>, Vec<TextureFile>)> {
    let layout = layout();
    let mut b = GltfBuilder::new();
    let (mats, textures) = add_materials(&mut b, &MATERIALS)?;
    for p in &layout.pieces {
        let prims: Vec<(&Mesh, usize)> = p
            .parts
            .iter()
            .map(|(m, mat)| (m, mats[*mat as usize]))
            .collect();
        let mesh = b.mesh(&p.name, &prims);
        let n = b.node(NodeSpec {
            name: p.name.clone(),
            mesh: Some(mesh),
            translation: p.translation,
            ..NodeSpec::default()
        });
        b.root(n);
    }
    for e in &layout.entities {
        let mesh = e
            .mesh
            .as_ref()
            .map(|(m, mat)| b.mesh(&e.name, &[(m, mats[*mat as usize])]));
        let n = b.node(NodeSpec {
            name: e.name.clone(),
            mesh,
            translation: Some(e.translation),
            rotation: e.rotation,
            extras: Some(e.extras.clone()),
            ..NodeSpec::default()
        });
        b.root(n);
    }
    for l in &layout.lights {
        let light = b.light(light_json(l));
        let n = b.node(NodeSpec {
            name: l.name.clone(),
            translation: Some(l.position),
            rotation: l.direction.map(aim_minus_z),
            light: Some(light),
            ..NodeSpec::default()
        });
        b.root(n);
    }
    Ok((b.finish("arena"), textures))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assets::mesh::assert_consistent;

    #[test]
    fn every_mesh_is_consistent_and_encloses_positive_volume() {
        let layout = layout();
        for p in &layout.pieces {
            for (m, _) in &p.parts {
                assert_consistent(m);
            }
            if p.name != "roof_sloped" {
                let v: f64 = p.parts.iter().map(|(m, _)| m.signed_volume()).sum();
                assert!(v > 0.0, "{}: volume {v}", p.name);
            }
        }
        let roof = layout
            .pieces
            .iter()
            .find(|p| p.name == "roof_sloped")
            .expect("roof");
        let v: f64 = roof.parts.iter().map(|(m, _)| m.signed_volume()).sum();
        let expected = 20.0 * 0.5 * 15.0 * 7.5 * tan(deg(ROOF_PITCH_DEG));
        assert!((v - expected).abs() < 1e-2, "roof {v} vs {expected}");
    }

    #[test]
    fn counts_match_the_brief() {
        let layout = layout();
        let lights = |f: fn(&LightType) -> bool| layout.lights.iter().filter(|l| f(&l.ty)).count();
        assert_eq!(lights(|t| matches!(t, LightType::Directional)), 1);
        assert!(lights(|t| matches!(t, LightType::Point { .. })) >= 24);
        assert!(lights(|t| matches!(t, LightType::Spot { .. })) >= 3);
        for l in &layout.lights {
            if let LightType::Point { range } = l.ty {
                assert!((6.0..=12.0).contains(&range), "{}", l.name);
            }
            if let Some(d) = l.direction {
                assert!(d[1] < 0.0, "{} points down", l.name);
            }
        }
    }
}
