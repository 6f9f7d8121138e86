//! The world's floor (issue 15): a body that falls below the map's kill height dies of it
//! ("fell out of the world"), rests on the kill plane while dead and respawns as any death
//! does; a projectile that leaves the world is removed; a map may set its own kill height.
//! Outcomes asserted: events, causes, positions, counters.

use engine_protocol::EntityId;
use engine_protocol::messages::DeathCause;
use engine_sim::command::{Command, Input};
use engine_sim::events::Event;
use engine_sim::logic::{Query, Value, WeaponKind};
use engine_sim::physics_socket::PhysicsCommand;
use engine_sim::world::{World, WorldConfig};
use glam::DVec3;

fn world() -> World {
    World::new(
        engine_content::default_map_ref(),
        WorldConfig {
            soldiers: false,
            respawn_delay_s: 1.0,
            ..WorldConfig::default()
        },
    )
    .expect("arena loads")
}

fn position(w: &World, id: EntityId) -> DVec3 {
    w.position(id).expect("a body")
}

fn teleport(w: &mut World, id: EntityId, to: DVec3) {
    let p = w.scene_mut().get_mut(id).unwrap().physics.as_mut().unwrap();
    p.action(PhysicsCommand::Teleport(to));
}

fn alive(w: &World, id: EntityId) -> bool {
    w.player_status(id).expect("a player").alive
}

fn step(w: &mut World, inputs: &[Input], log: &mut Vec<(u64, Event)>) {
    let tick = w.tick() + 1;
    log.extend(w.step(tick, inputs).into_iter().map(|e| (tick, e)));
}

#[test]
fn a_fall_out_of_the_world_kills_rests_on_the_kill_plane_and_respawns() {
    let mut w = world();
    let kill = w.kill_height();
    assert!(kill < -1.0, "the arena's floor is at 0: {kill}");
    let p = w.add_player(0);
    let mut log = Vec::new();
    step(&mut w, &[], &mut log);
    // Outside the arena's walls, over nothing.
    teleport(&mut w, p, DVec3::new(60.0, 5.0, 60.0));
    let mut died_at = None;
    for _ in 0..600 {
        let above = position(&w, p).y;
        step(&mut w, &[], &mut log);
        if died_at.is_none() && !alive(&w, p) {
            died_at = Some(w.tick());
            // It died on the tick it crossed the kill height, not before.
            assert!(
                above >= kill && position(&w, p).y < kill + 1e-9,
                "{above} -> kill {kill}"
            );
        }
        if died_at.is_some() {
            break;
        }
    }
    let died_at = died_at.expect("the fall killed it");
    let causes: Vec<_> = log
        .iter()
        .filter_map(|(t, e)| match e {
            Event::Died {
                victim,
                killer,
                cause,
            } if *victim == p => Some((*t, *killer, *cause)),
            _ => None,
        })
        .collect();
    assert_eq!(causes, vec![(died_at, None, DeathCause::FellOutOfWorld)]);
    assert_eq!(w.stats().fell_out_of_world, 1);
    // Dead, it rests on the kill plane instead of falling forever.
    for _ in 0..30 {
        step(&mut w, &[], &mut log);
        assert!(!alive(&w, p));
        assert!(
            (position(&w, p).y - kill).abs() < 1e-9,
            "{}",
            position(&w, p)
        );
    }
    // Respawned like any death, on a spawn point inside the arena, counted as a death.
    for _ in 0..120 {
        step(&mut w, &[], &mut log);
    }
    assert!(alive(&w, p));
    let back = position(&w, p);
    assert!(
        back.y > 0.0 && back.x.abs() < 40.0 && back.z.abs() < 40.0,
        "{back}"
    );
    assert!(
        log.iter()
            .any(|(_, e)| matches!(e, Event::Respawned { entity, .. } if *entity == p))
    );
    let deaths = w
        .scene()
        .get(p)
        .unwrap()
        .logic
        .as_ref()
        .unwrap()
        .get_value(Query::Deaths, 0);
    assert_eq!(deaths, Value::Int(1));
    assert_eq!(w.stats().fell_out_of_world, 1, "one fall, one death");
}

#[test]
fn a_projectile_that_leaves_the_world_is_removed_without_exploding() {
    let mut w = world();
    let p = w.add_player(0);
    w.set_weapon(
        p,
        WeaponKind::Launcher {
            speed: 40.0,
            damage: 50.0,
            radius: 3.0,
        },
        10,
        0.5,
    );
    let mut log = Vec::new();
    step(&mut w, &[], &mut log);
    // High over the void outside the arena, firing straight down.
    teleport(&mut w, p, DVec3::new(60.0, 200.0, 60.0));
    let fire = |c| Input {
        client: 0,
        entity: p,
        command: c,
    };
    step(
        &mut w,
        &[
            fire(Command::Look {
                yaw: 0.0,
                pitch: -1.55,
            }),
            fire(Command::Fire),
        ],
        &mut log,
    );
    let rocket = log
        .iter()
        .find_map(|(_, e)| match e {
            Event::Spawned { entity } if *entity != p => Some(*entity),
            _ => None,
        })
        .expect("a rocket");
    // Fired 200 m up so the shooter is still far above when it fires; the rocket is brought
    // down to 10 m, 0.5 s from the kill height at 40 m/s and well inside its 5 s lifetime.
    teleport(&mut w, rocket, DVec3::new(60.0, 10.0, 60.0));
    for _ in 0..120 {
        step(&mut w, &[], &mut log);
    }
    assert!(w.scene().get(rocket).is_none(), "the rocket is gone");
    assert!(
        log.iter()
            .any(|(_, e)| matches!(e, Event::Despawned { entity } if *entity == rocket))
    );
    assert!(
        !log.iter()
            .any(|(_, e)| matches!(e, Event::Exploded { projectile, .. } if *projectile == rocket)),
        "it left the world: nothing to explode against"
    );
    assert_eq!(w.stats().projectiles_lost, 1);
}

#[test]
fn a_map_sets_its_own_kill_height_and_it_is_saved_with_the_state() {
    let mut map = engine_content::default_map();
    map.kill_height = Some(-2.5);
    let mut w = World::new(&map, WorldConfig::default()).unwrap();
    assert_eq!(w.kill_height(), -2.5);
    let p = w.add_player(0);
    let mut log = Vec::new();
    step(&mut w, &[], &mut log);
    teleport(&mut w, p, DVec3::new(60.0, 0.0, 60.0));
    for _ in 0..60 {
        step(&mut w, &[], &mut log);
    }
    // From 0 m it falls 2.5 m in about 0.7 s: dead well within a second.
    assert!(!alive(&w, p));
    // Saved with the state: a restored world keeps it (the soak's fault injection moves it).
    w.set_kill_height(-7.0);
    let back = World::load_state(&map, WorldConfig::default(), &w.save_state()).unwrap();
    assert_eq!(back.kill_height(), -7.0);
}
