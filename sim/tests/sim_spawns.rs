//! Spawn validation on a foreign map (issue 15): spawns with no room for a body (under a slab
//! too low to stand under), floating in the air or on ground too steep to stand on are
//! reported with the map, the node and the position and left out; the map still loads with the
//! rest. A spawn marked a little off its floor is moved onto it, one overlapping a wall is moved
//! beside it, and a map whose every spawn is bad is refused with the reasons. Players only ever
//! appear at the good spawns.

use engine_content::{Aabb, EntityKind, EntityMarker, MapData, Transform, TriMesh};
use engine_sim::physics_socket::PhysicsCommand;
use engine_sim::world::spawns::SpawnFault;
use engine_sim::world::{World, WorldConfig, WorldError};
use glam::DVec3;

/// Adds the quad `a b c d` (both windings: a foreign map may use either).
fn quad(m: &mut TriMesh, [a, b, c, d]: [[f32; 3]; 4]) {
    let i = m.positions.len() as u32;
    m.positions.extend([a, b, c, d]);
    m.indices.extend([[i, i + 1, i + 2], [i, i + 2, i + 3]]);
}

/// A closed box from `lo` to `hi`.
fn solid(m: &mut TriMesh, lo: [f32; 3], hi: [f32; 3]) {
    let [x0, y0, z0] = lo;
    let [x1, y1, z1] = hi;
    quad(m, [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]]);
    quad(m, [[x0, y1, z0], [x0, y1, z1], [x1, y1, z1], [x1, y1, z0]]);
    quad(m, [[x0, y0, z0], [x0, y1, z0], [x1, y1, z0], [x1, y0, z0]]);
    quad(m, [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]]);
    quad(m, [[x0, y0, z0], [x0, y0, z1], [x0, y1, z1], [x0, y1, z0]]);
    quad(m, [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]]);
}

fn spawn(name: &str, at: [f32; 3]) -> EntityMarker {
    EntityMarker {
        name: name.into(),
        kind: EntityKind::PlayerSpawn,
        transform: Transform {
            translation: at,
            ..Transform::IDENTITY
        },
        mesh: None,
    }
}

/// A 20 m floor at y = 0 with a 0.3 m wall on it, a 4 m slab 1.2 m over it (a crawlspace, too
/// low to stand in), and far from them a 70° slope over nothing.
fn foreign_map(spawns: Vec<EntityMarker>) -> MapData {
    let mut world = TriMesh::default();
    quad(
        &mut world,
        [
            [-10.0, 0.0, -10.0],
            [10.0, 0.0, -10.0],
            [10.0, 0.0, 10.0],
            [-10.0, 0.0, 10.0],
        ],
    );
    solid(&mut world, [2.0, 0.0, -2.0], [2.3, 3.0, 2.0]);
    solid(&mut world, [-8.0, 1.2, 4.0], [-4.0, 1.5, 8.0]);
    // Rises 2.75 m per metre (70°) over x in [40, 44].
    quad(
        &mut world,
        [
            [40.0, 0.0, -3.0],
            [40.0, 0.0, 3.0],
            [44.0, 11.0, 3.0],
            [44.0, 11.0, -3.0],
        ],
    );
    let bounds = Aabb::from_points(world.positions.iter().copied()).unwrap();
    MapData {
        source: "foreign.glb".into(),
        digest: [7; 32],
        world,
        features: Vec::new(),
        entities: spawns,
        lights: Vec::new(),
        bounds,
        kill_height: None,
    }
}

#[test]
fn bad_spawns_are_reported_and_left_out_and_the_map_loads_with_the_rest() {
    let map = foreign_map(vec![
        spawn("good", [-5.0, 0.3, -5.0]),
        spawn("crawlspace", [-6.0, 0.0, 6.0]),
        spawn("in_the_air", [-5.0, 20.0, 5.0]),
        spawn("on_the_cliff", [42.0, 5.5, 0.0]),
    ]);
    let mut world = World::new(&map, WorldConfig::default()).expect("the map loads");
    let problems: Vec<(String, SpawnFault)> = world
        .spawn_problems()
        .iter()
        .map(|p| (p.node.clone(), p.problem))
        .collect();
    assert_eq!(
        problems,
        vec![
            ("crawlspace".to_string(), SpawnFault::NoRoom),
            ("in_the_air".to_string(), SpawnFault::NoGround),
            ("on_the_cliff".to_string(), SpawnFault::TooSteep),
        ]
    );
    let text = world.spawn_problems()[0].to_string();
    assert!(
        text.contains("foreign.glb")
            && text.contains("crawlspace")
            && text.contains("(-6.00, 0.00, 6.00)"),
        "{text}"
    );
    // Every player appears at the good spawn (or beside it when it is taken), feet on the
    // floor: the marker 0.3 m above it was moved down.
    for c in 0..4 {
        let id = world.add_player(c);
        let p = position(&world, id);
        let feet = p - DVec3::new(0.0, 0.9, 0.0);
        assert!(
            (feet.x + 5.0).abs() < 8.0 && (feet.z + 5.0).abs() < 8.0 && feet.y.abs() < 0.05,
            "player {c} appeared at {p}"
        );
    }
    let p0 = position(&world, world.controlled_by(0).unwrap());
    assert!(
        (p0.x + 5.0).abs() < 1e-9 && (p0.z + 5.0).abs() < 1e-9 && (p0.y - 0.9).abs() < 0.05,
        "{p0}"
    );
}

fn position(world: &World, id: engine_protocol::EntityId) -> DVec3 {
    world.position(id).expect("a body")
}

#[test]
fn a_spawn_in_a_wall_moves_to_room_beside_it_and_a_map_of_bad_spawns_is_refused() {
    // In the middle of the 0.3 m wall: no room at the marker, room 0.75 m away on either side.
    let map = foreign_map(vec![spawn("in_the_wall", [2.15, 0.0, 0.0])]);
    let mut world = World::new(&map, WorldConfig::default()).expect("the map loads");
    assert!(
        world.spawn_problems().is_empty(),
        "{:?}",
        world.spawn_problems()
    );
    let id = world.add_player(0);
    let p = position(&world, id);
    assert!(
        (p.x < 2.0 - 0.4 || p.x > 2.3 + 0.4) && (p - DVec3::new(2.15, 0.9, 0.0)).length() < 1.1,
        "moved beside the wall, not into it: {p}"
    );
    let map = foreign_map(vec![
        spawn("crawlspace", [-6.0, 0.0, 6.0]),
        spawn("in_the_air", [0.0, 30.0, 0.0]),
    ]);
    match World::new(&map, WorldConfig::default()) {
        Err(WorldError::NoUsableSpawns { map, problems }) => {
            assert_eq!(map, "foreign.glb");
            assert_eq!(problems.len(), 2);
            assert!(
                problems[0].contains("crawlspace") && problems[1].contains("in_the_air"),
                "{problems:?}"
            );
        }
        other => panic!("expected NoUsableSpawns, got {:?}", other.err()),
    }
}

#[test]
fn the_arenas_spawns_are_all_usable() {
    let world = World::new(engine_content::default_map_ref(), WorldConfig::default()).unwrap();
    assert!(
        world.spawn_problems().is_empty(),
        "{:?}",
        world.spawn_problems()
    );
}

/// Two rooms with a solid wall between them: a spawn no enemy can see is preferred to the next
/// one in rotation, and when every free spawn is seen, rotation decides.
#[test]
fn a_player_spawns_out_of_sight_of_enemies_where_it_can() {
    let mut world_mesh = TriMesh::default();
    quad(
        &mut world_mesh,
        [
            [-20.0, 0.0, -10.0],
            [20.0, 0.0, -10.0],
            [20.0, 0.0, 10.0],
            [-20.0, 0.0, 10.0],
        ],
    );
    solid(&mut world_mesh, [-0.25, 0.0, -10.0], [0.25, 6.0, 10.0]);
    let bounds = Aabb::from_points(world_mesh.positions.iter().copied()).unwrap();
    let map = MapData {
        source: "two_rooms.glb".into(),
        digest: [9; 32],
        world: world_mesh,
        features: Vec::new(),
        entities: vec![
            spawn("west_0", [-10.0, 0.0, -5.0]),
            spawn("west_1", [-10.0, 0.0, 5.0]),
            spawn("east_0", [10.0, 0.0, 0.0]),
        ],
        lights: Vec::new(),
        bounds,
        kill_height: None,
    };
    let mut world = World::new(&map, WorldConfig::default()).expect("loads");
    let feet = |w: &World, id| position(w, id) - DVec3::new(0.0, 0.9, 0.0);
    // Alone: the first in rotation.
    let enemy = world.add_player(0);
    assert!((feet(&world, enemy) - DVec3::new(-10.0, 0.0, -5.0)).length() < 0.05);
    // The enemy in the middle of the west room sees both west spawns: the next player goes
    // east, although rotation would give it west_1.
    let p = world
        .scene_mut()
        .get_mut(enemy)
        .unwrap()
        .physics
        .as_mut()
        .unwrap();
    p.action(PhysicsCommand::Teleport(DVec3::new(-10.0, 0.902, 0.0)));
    let second = world.add_player(1);
    let at = feet(&world, second);
    assert!((at - DVec3::new(10.0, 0.0, 0.0)).length() < 0.05, "{at}");
    // Now every free spawn is in the west room, in sight: rotation goes on (west_0).
    let third = world.add_player(2);
    let at = feet(&world, third);
    assert!((at - DVec3::new(-10.0, 0.0, -5.0)).length() < 0.05, "{at}");
}

/// More players than spawn points (600 on the arena's 8): every one stands apart from the
/// others, on the ground, none over the pit.
#[test]
fn six_hundred_players_on_eight_spawn_points_stand_apart() {
    let mut world = World::new(
        engine_content::default_map_ref(),
        WorldConfig {
            soldiers: false,
            ..WorldConfig::default()
        },
    )
    .expect("arena");
    let ids: Vec<_> = (0..600).map(|c| world.add_player(c)).collect();
    let centres: Vec<DVec3> = ids.iter().map(|&id| position(&world, id)).collect();
    let mut closest = f64::INFINITY;
    for (i, a) in centres.iter().enumerate() {
        assert!(
            (a.y - 0.902).abs() < 0.01,
            "player {i} at {a}: not on the floor"
        );
        for b in &centres[i + 1..] {
            let d = *a - *b;
            closest = closest.min((d.x * d.x + d.z * d.z).sqrt());
        }
    }
    assert!(closest >= 0.99, "two players {closest:.3} m apart");
}

/// More players than spawn points on a hillside (a 20° slope, and a flight of 0.25 m stairs
/// across it): the rings around the two spawn points stand each player on the ground where it
/// is, not at the spawn point's height (inside the hill uphill, in the air downhill), apart
/// from the others.
#[test]
fn players_beyond_the_spawn_points_stand_on_a_hillside_apart() {
    let mut world = TriMesh::default();
    let rise = 20f32.to_radians().tan();
    quad(
        &mut world,
        [
            [-30.0, -30.0 * rise, -30.0],
            [-30.0, -30.0 * rise, 30.0],
            [30.0, 30.0 * rise, 30.0],
            [30.0, 30.0 * rise, -30.0],
        ],
    );
    // Stairs up the slope at z ∈ [12, 16]: 0.25 m steps, each as deep as the slope climbs.
    let run = 0.25 / rise;
    for k in -20..20 {
        let x0 = k as f32 * run;
        let top = (k + 1) as f32 * 0.25;
        solid(&mut world, [x0, top - 1.0, 12.0], [x0 + run, top, 16.0]);
    }
    let bounds = Aabb::from_points(world.positions.iter().copied()).unwrap();
    let map = MapData {
        source: "hillside.glb".into(),
        digest: [9; 32],
        world,
        features: Vec::new(),
        entities: vec![spawn("a", [0.0, 0.0, 0.0]), spawn("b", [0.0, 0.25, 14.0])],
        lights: Vec::new(),
        bounds,
        kill_height: None,
    };
    let mut world = World::new(
        &map,
        WorldConfig {
            soldiers: false,
            ..WorldConfig::default()
        },
    )
    .expect("hillside");
    let ids: Vec<_> = (0..150).map(|c| world.add_player(c)).collect();
    let centres: Vec<DVec3> = ids.iter().map(|&id| position(&world, id)).collect();
    let lift = engine_sim::physics::character::CharacterConfig::default().centre_above_feet();
    let mut heights = Vec::new();
    for (i, c) in centres.iter().enumerate() {
        let down = engine_sim::physics::triangle::Ray::new(*c, DVec3::NEG_Y, 3.0);
        let ground = world.octree().cast_ray(&down).map(|h| h.t);
        assert!(
            ground.is_some_and(|t| t > lift - 0.05 && t < lift + 0.05),
            "player {i} at {c}: ground {ground:?} below its centre, not its feet"
        );
        heights.push((c.y * 10.0).round() as i64);
        for (j, d) in centres[..i].iter().enumerate() {
            let h = *c - *d;
            assert!(
                (h.x * h.x + h.z * h.z).sqrt() >= 0.99 || h.y.abs() >= 2.0,
                "players {j} and {i} overlap at {d} and {c}"
            );
        }
    }
    heights.sort_unstable();
    heights.dedup();
    assert!(
        heights.len() >= 15,
        "the crowd spreads up and down the hill: {} heights",
        heights.len()
    );
}
