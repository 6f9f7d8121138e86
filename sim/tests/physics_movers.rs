//! Moving world entities and entity–entity contact: a platform carries its rider, pushes a body in
//! its way, and is blocked (reporting the rider crushed) rather than squeezing anyone into the
//! ceiling; characters collide with each other through the broadphase.

use engine_sim::physics::character::{CharacterConfig, CharacterState, move_character};
use engine_sim::physics::collision_scene::{
    BodyObstacle, BodyShape, CollisionScene, MoverShape, Obstacle, QueryScratch, box_triangles,
};
use engine_sim::physics::movers::{MovableBody, MoverStep, push_mover};
use engine_sim::physics::octree::{OctreeConfig, PhysicsOctree};
use glam::DVec3;

/// A floor and, optionally, a ceiling slab at `ceiling` over x, z ∈ [−3, 3].
fn room(ceiling: Option<f64>) -> PhysicsOctree {
    let mut boxes = vec![(DVec3::new(-20.0, -0.5, -20.0), DVec3::new(20.0, 0.0, 20.0))];
    if let Some(y) = ceiling {
        boxes.push((DVec3::new(-3.0, y, -3.0), DVec3::new(3.0, y + 0.3, 3.0)));
    }
    let mut p = Vec::new();
    let mut idx = Vec::new();
    for (lo, hi) in boxes {
        for t in box_triangles(lo, hi) {
            let b = p.len() as u32;
            for v in [t.a, t.b, t.c] {
                p.push(v.as_vec3().to_array());
            }
            idx.push([b, b + 1, b + 2]);
        }
    }
    PhysicsOctree::build(&p, &idx, OctreeConfig::default()).unwrap()
}

fn platform(y_top: f64) -> MoverShape {
    MoverShape::from_box(
        0,
        DVec3::new(-0.9, -0.2, -0.9),
        DVec3::new(0.9, 0.0, 0.9),
        DVec3::new(0.0, y_top, 0.0),
    )
}

/// One 60 Hz tick of platform 0 moving vertically at `speed` m/s.
fn lift(
    world: &PhysicsOctree,
    movers: &mut [MoverShape],
    bodies: &mut [MovableBody],
    speed: f64,
    scratch: &mut QueryScratch,
) -> MoverStep {
    push_mover(
        world,
        movers,
        0,
        DVec3::new(0.0, speed / 60.0, 0.0),
        bodies,
        1e-3,
        scratch,
    )
}

/// Lets a character settle on whatever is below, colliding with the movers too.
fn settle(world: &PhysicsOctree, movers: &[MoverShape], state: &mut CharacterState) {
    let cfg = CharacterConfig::default();
    let scene = CollisionScene {
        world,
        movers,
        bodies: &[],
        ignore_body: None,
        ignore_mover: None,
    };
    let mut scratch = QueryScratch::default();
    for _ in 0..60 {
        move_character(&scene, &cfg, state, 1.0 / 60.0, 9.81, &mut scratch).unwrap();
    }
}

fn clearance(world: &PhysicsOctree, movers: &[MoverShape], s: &CharacterState) -> f64 {
    let scene = CollisionScene {
        world,
        movers,
        bodies: &[],
        ignore_body: None,
        ignore_mover: None,
    };
    scene.clearance(
        s.position,
        CharacterConfig::default().radii,
        &mut QueryScratch::default(),
    )
}

#[test]
fn platform_carries_its_rider_up_and_down() {
    let world = room(None);
    let mut movers = vec![platform(0.5)];
    let mut state = CharacterState::new(DVec3::new(0.2, 2.0, 0.1));
    settle(&world, &movers, &mut state);
    assert_eq!(
        state.ground,
        Some(Obstacle::Mover(0)),
        "standing on the platform"
    );
    let rest = state.position.y - 0.5;
    let mut bodies = vec![MovableBody {
        id: 7,
        radii: CharacterConfig::default().radii,
        state,
    }];
    let mut scratch = QueryScratch::default();
    for _ in 0..120 {
        let step = lift(&world, &mut movers, &mut bodies, 2.0, &mut scratch);
        assert_eq!(step.fraction, 1.0);
        assert_eq!(step.carried, vec![7]);
        assert!(step.crushed.is_empty());
    }
    let top = movers[0].offset.y;
    assert!((top - 4.5).abs() < 1e-9, "platform at {top}");
    assert!(
        (bodies[0].state.position.y - (top + rest)).abs() < 1e-9,
        "rider kept its height above the platform"
    );
    for _ in 0..60 {
        lift(&world, &mut movers, &mut bodies, -2.0, &mut scratch);
    }
    assert!((bodies[0].state.position.y - (movers[0].offset.y + rest)).abs() < 1e-9);
    assert!(clearance(&world, &movers, &bodies[0].state) >= 1.0 - 1e-4);
}

#[test]
fn a_rider_that_would_be_squeezed_is_crushed_and_the_platform_stops() {
    let world = room(Some(3.5));
    let mut movers = vec![platform(0.5)];
    let mut state = CharacterState::new(DVec3::new(0.0, 2.0, 0.0));
    settle(&world, &movers, &mut state);
    let mut bodies = vec![MovableBody {
        id: 3,
        radii: CharacterConfig::default().radii,
        state,
    }];
    let mut scratch = QueryScratch::default();
    let mut crushed_ticks = 0;
    for _ in 0..120 {
        let step = lift(&world, &mut movers, &mut bodies, 2.0, &mut scratch);
        if !step.crushed.is_empty() {
            assert_eq!(step.crushed, vec![3]);
            assert!(step.blocked && step.fraction < 1.0);
            let (id, contact) = step.crush_contacts[0];
            assert_eq!(id, 3);
            assert!(contact.crushed && contact.occurred && contact.bounded[1]);
            assert!(
                contact.normal.y < -0.99,
                "pressed against the ceiling: {contact:?}"
            );
            crushed_ticks += 1;
        }
        // Never interpenetrating: the rider keeps clear of the ceiling and the platform.
        assert!(clearance(&world, &movers, &bodies[0].state) >= 1.0 - 1e-4);
    }
    assert!(
        crushed_ticks > 30,
        "the rider was crushed for {crushed_ticks} ticks"
    );
    // The platform stopped with the rider's 1.8 m between it and the 3.5 m ceiling.
    let top = movers[0].offset.y;
    assert!(
        top < 3.5 - 1.8 + 1e-3 && top > 3.5 - 1.8 - 0.01,
        "platform stopped at {top}"
    );
}

#[test]
fn a_descending_platform_pushes_a_body_below_and_is_blocked_by_the_floor() {
    let world = room(None);
    let mut movers = vec![platform(3.0)];
    let mut state = CharacterState::new(DVec3::new(0.0, 0.95, 0.0));
    settle(&world, &[], &mut state);
    let mut bodies = vec![MovableBody {
        id: 9,
        radii: CharacterConfig::default().radii,
        state,
    }];
    let mut scratch = QueryScratch::default();
    let mut crushed = false;
    for _ in 0..120 {
        let step = lift(&world, &mut movers, &mut bodies, -2.0, &mut scratch);
        crushed |= step.crushed == vec![9];
        assert!(clearance(&world, &movers, &bodies[0].state) >= 1.0 - 1e-4);
    }
    assert!(crushed);
    let bottom = movers[0].offset.y - 0.2;
    assert!(
        bottom > 1.8 - 0.01,
        "platform bottom at {bottom} would squeeze the body"
    );
}

#[test]
fn characters_do_not_walk_through_each_other() {
    use engine_sim::command::{Command, Input};
    use engine_sim::physics_socket::PhysicsCommand;
    use engine_sim::world::{World, WorldConfig};
    let mut world = World::new(
        engine_content::default_map_ref(),
        WorldConfig {
            soldiers: false,
            ..WorldConfig::default()
        },
    )
    .unwrap();
    let a = world.add_player(0);
    let b = world.add_player(1);
    for (id, x, yaw) in [
        (a, 17.0, std::f64::consts::FRAC_PI_2),
        (b, 27.0, -std::f64::consts::FRAC_PI_2),
    ] {
        let p = world
            .scene_mut()
            .get_mut(id)
            .unwrap()
            .physics
            .as_mut()
            .unwrap();
        p.action(PhysicsCommand::Teleport(DVec3::new(x, 0.91, -8.0)));
        p.set_angle(yaw, 0.0);
    }
    let walk = Command::Move {
        forward: 1.0,
        strafe: 0.0,
        run: false,
    };
    let mut gap = f64::INFINITY;
    for tick in 1..=240 {
        world.step(
            tick,
            &[
                Input {
                    client: 0,
                    entity: a,
                    command: walk,
                },
                Input {
                    client: 1,
                    entity: b,
                    command: walk,
                },
            ],
        );
        let pa = world
            .scene()
            .get(a)
            .unwrap()
            .physics
            .as_ref()
            .unwrap()
            .position();
        let pb = world
            .scene()
            .get(b)
            .unwrap()
            .physics
            .as_ref()
            .unwrap()
            .position();
        assert!(
            pb.x - pa.x > 0.8 - 0.01,
            "overlap at tick {tick}: {pa:?} {pb:?}"
        );
        gap = pb.x - pa.x;
    }
    // They started 10 m apart and walked toward each other for 4 s: they must end touching.
    assert!(gap < 0.8 + 0.1, "they never met: {gap:.2} m apart");
}

#[test]
fn a_character_collides_with_a_box_body() {
    let world = room(None);
    let crate_box = BodyObstacle {
        id: 5,
        shape: BodyShape::Box {
            half_extents: DVec3::splat(0.5),
        },
        centre: DVec3::new(2.0, 0.5, 0.0),
    };
    let bodies = [crate_box];
    let scene = CollisionScene {
        world: &world,
        movers: &[],
        bodies: &bodies,
        ignore_body: None,
        ignore_mover: None,
    };
    let cfg = CharacterConfig::default();
    let mut s = CharacterState::new(DVec3::new(0.0, 0.91, 0.0));
    let mut scratch = QueryScratch::default();
    for _ in 0..120 {
        s.velocity.x = 3.0;
        move_character(&scene, &cfg, &mut s, 1.0 / 60.0, 9.81, &mut scratch).unwrap();
    }
    assert!(
        (s.position.x - (1.5 - 0.4)).abs() < 0.01,
        "stopped at the crate face: {:?}",
        s.position
    );
}
