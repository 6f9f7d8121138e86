//! The map entities a converted real map brings (issue 15), on the default arena, which has one
//! of each: the pit's kill volume, the jump pad onto the balcony, the teleporter pair and the
//! pickups. Outcomes asserted: deaths and their cause, landing points at three tick rates,
//! positions, facings and velocities after a teleport, health, ammunition and armour, what
//! clients are shown (the render socket), and who wins a pickup two bodies touch at once.

use engine_content::{EntityKind, EntityMarker, MapData, Transform};
use engine_protocol::EntityId;
use engine_protocol::messages::{AnimationKind, DeathCause};
use engine_sim::command::{Command, Input};
use engine_sim::events::Event;
use engine_sim::logic::{LogicSocket, PickupItem, Query, Value};
use engine_sim::physics::character::{CharacterConfig, CharacterState};
use engine_sim::physics_socket::{Body, PhysicsCommand};
use engine_sim::world::{World, WorldConfig};
use glam::DVec3;

fn world_at(tick_rate: u32) -> World {
    World::new(
        engine_content::default_map_ref(),
        WorldConfig {
            tick_rate,
            soldiers: false,
            respawn_delay_s: 1.0,
            ..WorldConfig::default()
        },
    )
    .expect("arena loads")
}

fn world() -> World {
    world_at(60)
}

fn lift() -> DVec3 {
    DVec3::new(0.0, CharacterConfig::default().centre_above_feet(), 0.0)
}

/// Puts the body's feet at `feet`, standing still.
fn stand(w: &mut World, id: EntityId, feet: DVec3) {
    let p = w.scene_mut().get_mut(id).unwrap().physics.as_mut().unwrap();
    p.action(PhysicsCommand::Teleport(feet + lift()));
}

fn body(w: &World, id: EntityId) -> CharacterState {
    match &w.scene().get(id).unwrap().physics.as_ref().unwrap().body {
        Body::Character { state, .. } => *state,
        other => panic!("not a character: {other:?}"),
    }
}

fn step(w: &mut World) -> Vec<Event> {
    let t = w.tick() + 1;
    w.step(t, &[])
}

/// Steps up to `ticks` ticks until `who` dies: the tick, the killer and the cause.
fn step_until_death(
    w: &mut World,
    who: EntityId,
    ticks: u32,
) -> Option<(u64, Option<EntityId>, DeathCause)> {
    for _ in 0..ticks {
        for e in step(w) {
            if let Event::Died {
                victim,
                killer,
                cause,
            } = e
                && victim == who
            {
                return Some((w.tick(), killer, cause));
            }
        }
    }
    None
}

fn named(w: &World, name: &str) -> EntityId {
    w.scene()
        .iter()
        .find(|e| e.name == name)
        .unwrap_or_else(|| panic!("no entity {name}"))
        .id
}

fn get(w: &World, id: EntityId, q: Query) -> f64 {
    w.scene()
        .get(id)
        .unwrap()
        .logic
        .as_ref()
        .unwrap()
        .get_value(q, 0)
        .as_f64()
        .unwrap()
}

fn set(w: &mut World, id: EntityId, q: Query, v: f64) {
    let logic = w.scene_mut().get_mut(id).unwrap().logic.as_mut().unwrap();
    assert!(logic.set_value(q, Value::Float(v), 0));
}

fn weapon(w: &World, player: EntityId) -> EntityId {
    match w.scene().get(player).unwrap().logic.as_ref() {
        Some(LogicSocket::Player(p)) => p.weapon.unwrap(),
        _ => panic!("not a player"),
    }
}

fn animation(w: &World, id: EntityId) -> (AnimationKind, u64) {
    let r = w.scene().get(id).unwrap().render.unwrap();
    (r.animation, r.animation_start)
}

/// The feet of a marker of the default map.
fn marker_feet(name: &str) -> DVec3 {
    let m = engine_content::default_map_ref()
        .entities
        .iter()
        .find(|m| m.name == name)
        .unwrap_or_else(|| panic!("no marker {name}"));
    DVec3::from(m.transform.translation.map(f64::from))
}

#[test]
fn a_fall_into_the_pit_kills_and_the_body_respawns() {
    let mut w = world();
    let p = w.add_player(0);
    step(&mut w);
    // Over the middle of the pit, at floor height.
    stand(&mut w, p, DVec3::new(20.0, 0.3, -24.0));
    let (tick, killer, cause) =
        step_until_death(&mut w, p, 120).expect("the pit's kill volume kills");
    let y = body(&w, p).position.y;
    assert_eq!((killer, cause), (None, DeathCause::Hazard));
    // The volume starts 2 m under the floor: the body's bottom reaches it with its centre at
    // -1.1 m, well before the kill height.
    assert!(y < -1.0 && y > -2.0, "died at y {y}");
    assert!(y > w.kill_height());
    assert_eq!(w.stats().fell_out_of_world, 0, "the volume, not the void");
    // It respawns as any death does (1 s here), standing at a spawn point.
    let mut respawned = false;
    for _ in 0..120 {
        if step(&mut w)
            .iter()
            .any(|e| matches!(e, Event::Respawned { entity, .. } if *entity == p))
        {
            respawned = true;
            break;
        }
    }
    assert!(respawned);
    assert!(w.tick() - tick >= 60);
    let at = body(&w, p).position;
    assert!(at.y > 0.5 && at.y < 1.2 && (at.z + 5.0).abs() < 9.0, "{at}");
}

/// Stands a player on the jump pad and returns the feet where it first comes down, and the
/// tick it left.
fn jump_pad_landing(tick_rate: u32) -> (DVec3, u64) {
    let mut w = world_at(tick_rate);
    let p = w.add_player(0);
    step(&mut w);
    stand(
        &mut w,
        p,
        marker_feet("jump_pad_balcony") + DVec3::new(0.3, 0.0, 0.2),
    );
    let mut launched = None;
    for _ in 0..(4 * tick_rate) {
        let events = step(&mut w);
        if launched.is_none()
            && events
                .iter()
                .any(|e| matches!(e, Event::Launched { entity, .. } if *entity == p))
        {
            launched = Some(w.tick());
        }
        let s = body(&w, p);
        if let Some(t) = launched
            && w.tick() > t + 2
            && s.grounded
        {
            return (s.position - lift(), t);
        }
    }
    panic!("never came down at {tick_rate} Hz");
}

#[test]
fn the_jump_pad_lands_on_its_target_at_30_60_and_120_hz() {
    let target = marker_feet("jump_pad_balcony_target");
    let mut landings = Vec::new();
    for rate in [30, 60, 120] {
        let (feet, _) = jump_pad_landing(rate);
        let miss = (feet - target).length();
        assert!(
            miss < 0.5,
            "{rate} Hz: landed at {feet}, {miss:.3} m from the target {target}"
        );
        landings.push(feet);
    }
    // On the balcony, not somewhere under it.
    assert!(
        landings.iter().all(|f| (f.y - 4.0).abs() < 0.05),
        "{landings:?}"
    );
}

#[test]
fn the_jump_pad_shows_its_throw_and_a_dead_body_is_not_thrown() {
    let mut w = world();
    let pad = named(&w, "jump_pad_balcony");
    assert_eq!(animation(&w, pad), (AnimationKind::Idle, 0));
    let p = w.add_player(0);
    step(&mut w);
    let logic = w.scene_mut().get_mut(p).unwrap().logic.as_mut().unwrap();
    assert!(logic.set_value(Query::Health, Value::Float(0.0), 0));
    if let Some(LogicSocket::Player(pl)) = w.scene_mut().get_mut(p).unwrap().logic.as_mut() {
        pl.vitals.alive = false;
        pl.vitals.respawn_at = Some(u64::MAX);
    }
    stand(&mut w, p, marker_feet("jump_pad_balcony"));
    for _ in 0..30 {
        step(&mut w);
    }
    assert!(body(&w, p).position.y < 1.0, "the dead stay down");
    assert_eq!(animation(&w, pad).0, AnimationKind::Idle);
    let q = w.add_player(1);
    stand(
        &mut w,
        q,
        marker_feet("jump_pad_balcony") + DVec3::new(0.0, 0.0, 0.5),
    );
    step(&mut w);
    assert_eq!(animation(&w, pad), (AnimationKind::Active, w.tick()));
    assert!(body(&w, q).velocity.y > 5.0);
}

#[test]
fn the_teleporter_sends_to_its_destination_facing_its_heading() {
    let mut w = world();
    let p = w.add_player(0);
    step(&mut w);
    let dest = marker_feet("teleporter_b_destination");
    stand(&mut w, p, marker_feet("teleporter_b"));
    let events = step(&mut w);
    let sent = events.iter().find_map(|e| match e {
        Event::Teleported {
            entity, to, yaw, ..
        } if *entity == p => Some((*to, *yaw)),
        _ => None,
    });
    let (to, yaw) = sent.expect("teleported on the first tick inside");
    assert!((to - (dest + lift())).length() < 1e-9, "{to} vs {dest}");
    // The destination faces +Z: yaw 0; teleporter B stops the body.
    assert!(yaw.abs() < 1e-9, "{yaw}");
    let phys = w.scene().get(p).unwrap().physics.as_ref().unwrap();
    assert!(phys.yaw.abs() < 1e-9);
    assert_eq!(body(&w, p).velocity, DVec3::ZERO);
    // It stays there: the destination is outside every teleporter.
    for _ in 0..30 {
        step(&mut w);
    }
    let at = body(&w, p).position;
    assert!((at - to).length() < 0.05, "{at}");
}

#[test]
fn the_teleporter_never_puts_a_body_on_one_standing_at_the_destination() {
    let mut w = world();
    let a = w.add_player(0);
    let b = w.add_player(1);
    let c = w.add_player(2);
    step(&mut w);
    let dest = marker_feet("teleporter_b_destination");
    stand(&mut w, b, dest);
    step(&mut w);
    let b_before = body(&w, b).position;
    stand(&mut w, a, marker_feet("teleporter_b"));
    step(&mut w);
    // And a third right after, while both are there.
    stand(&mut w, c, marker_feet("teleporter_b"));
    step(&mut w);
    let radii = CharacterConfig::default().radii;
    let placed = [a, b, c].map(|id| body(&w, id).position);
    assert!(
        (placed[1] - b_before).length() < 0.05,
        "the one standing there stays"
    );
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let d = placed[i] - placed[j];
        let apart = DVec3::new(d.x, 0.0, d.z).length();
        assert!(
            apart >= 2.0 * radii.x,
            "bodies {i} and {j} overlap: {apart:.3} m apart"
        );
    }
    for (i, at) in placed.iter().enumerate() {
        // Near the destination, in the open, on the floor.
        assert!((*at - (dest + lift())).length() < 3.0, "{i}: {at}");
        assert!((at.y - lift().y).abs() < 0.05, "{i}: {at}");
    }
}

#[test]
fn a_teleporter_that_keeps_speed_turns_the_velocity_into_the_new_facing() {
    let mut w = world();
    let p = w.add_player(0);
    step(&mut w);
    // Coming at teleporter A from the south, moving north (+Z) at 6 m/s, in the air.
    let at = marker_feet("teleporter_a") + DVec3::new(0.0, 0.3, -0.2);
    stand(&mut w, p, at);
    let v_in = DVec3::new(0.0, 0.0, 6.0);
    let phys = w.scene_mut().get_mut(p).unwrap().physics.as_mut().unwrap();
    phys.action(PhysicsCommand::SetVelocity(v_in));
    let events = step(&mut w);
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::Teleported { entity, .. } if *entity == p))
    );
    let v = body(&w, p).velocity;
    let dir = DVec3::new(v.x, 0.0, v.z).normalize();
    // The destination faces -X: the body moves west, at the speed it came in with (one tick
    // of gravity aside).
    assert!((dir - DVec3::NEG_X).length() < 1e-6, "{v}");
    assert!(
        (DVec3::new(v.x, 0.0, v.z).length() - 6.0).abs() < 0.05,
        "{v}"
    );
    let yaw = w.scene().get(p).unwrap().physics.as_ref().unwrap().yaw;
    assert!((yaw + std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{yaw}");
}

#[test]
fn pickups_heal_refill_and_armour_and_come_back_on_time() {
    let mut w = world();
    let p = w.add_player(0);
    step(&mut w);
    let health = named(&w, "pickup_health_floor");
    let feet = marker_feet("pickup_health_floor") - DVec3::new(0.0, 0.5, 0.0);
    // At full health it is left alone.
    stand(&mut w, p, feet);
    step(&mut w);
    assert_eq!(animation(&w, health).0, AnimationKind::Idle);
    set(&mut w, p, Query::Health, 40.0);
    let events = step(&mut w);
    let taken_at = w.tick();
    assert_eq!(get(&w, p, Query::Health), 65.0);
    assert!(events.iter().any(|e| matches!(
        e,
        Event::PickedUp { pickup, entity, item: PickupItem::Health, amount }
            if *pickup == health && *entity == p && *amount == 25.0
    )));
    assert_eq!(animation(&w, health), (AnimationKind::Hidden, taken_at));
    // Gone for 20 s: standing in it heals nothing until then, and then it is taken again.
    let back = taken_at + 20 * 60;
    while w.tick() + 1 < back {
        step(&mut w);
        assert_eq!(get(&w, p, Query::Health), 65.0, "tick {}", w.tick());
    }
    step(&mut w);
    assert_eq!(w.tick(), back);
    assert_eq!(
        get(&w, p, Query::Health),
        90.0,
        "taken again the tick it is back"
    );
    assert_eq!(animation(&w, health), (AnimationKind::Hidden, back));

    // Ammunition up to a full magazine.
    let gun = weapon(&w, p);
    set(&mut w, gun, Query::Ammo, 10.0);
    stand(
        &mut w,
        p,
        marker_feet("pickup_ammo_floor") - DVec3::new(0.0, 0.5, 0.0),
    );
    step(&mut w);
    assert_eq!(get(&w, gun, Query::Ammo), 35.0);
    assert_eq!(w.player_status(p).unwrap().ammo, 35);

    // Armour, which then takes two thirds of a hit.
    stand(
        &mut w,
        p,
        marker_feet("pickup_armour_corner") - DVec3::new(0.0, 0.5, 0.0),
    );
    step(&mut w);
    assert_eq!(get(&w, p, Query::Armour), 50.0);
    set(&mut w, p, Query::Health, 100.0);
    // A rifle shot (25) from a second player 5 m west: armour takes 2/3 of it.
    let q = w.add_player(1);
    let corner = marker_feet("pickup_armour_corner") - DVec3::new(0.0, 0.5, 0.0);
    stand(&mut w, q, corner - DVec3::new(5.0, 0.0, 0.0));
    let aim = Command::Look {
        yaw: std::f32::consts::FRAC_PI_2,
        pitch: 0.0,
    };
    let t = w.tick() + 1;
    w.step(t, &[input(1, q, aim), input(1, q, Command::Fire)]);
    let (armour, health) = (get(&w, p, Query::Armour), get(&w, p, Query::Health));
    assert!(
        (armour - (50.0 - 25.0 * 2.0 / 3.0)).abs() < 1e-4,
        "armour {armour}"
    );
    assert!(
        (health - (100.0 - 25.0 / 3.0)).abs() < 1e-4,
        "health {health}"
    );
    let status = w.player_status(p).unwrap();
    assert_eq!(status.max_armour, 100.0);
    assert!((f64::from(status.armour) - armour).abs() < 1e-4);
}

fn input(client: u32, entity: EntityId, command: Command) -> Input {
    Input {
        client,
        entity,
        command,
    }
}

/// Two bodies in one pickup on the same tick, in the four arrangements: the nearer one takes
/// it; at equal distance, the lower entity id. Run twice, the worlds agree bit for bit.
#[test]
fn two_bodies_touching_one_pickup_in_a_tick_resolve_deterministically() {
    let centre = marker_feet("pickup_health_floor") - DVec3::new(0.0, 0.5, 0.0);
    let run = |offsets: [f64; 2]| {
        let mut w = world();
        let a = w.add_player(0);
        let b = w.add_player(1);
        step(&mut w);
        for (id, dx) in [(a, offsets[0]), (b, offsets[1])] {
            set(&mut w, id, Query::Health, 50.0);
            stand(&mut w, id, centre + DVec3::new(dx, 0.0, 0.0));
        }
        step(&mut w);
        let healed = [a, b].map(|id| get(&w, id, Query::Health) > 50.0);
        (healed, w.state_hash(), a.index < b.index)
    };
    // Equal distance: the lower id.
    let (healed, hash, a_first) = run([-0.45, 0.45]);
    assert!(a_first);
    assert_eq!(healed, [true, false]);
    assert_eq!(run([-0.45, 0.45]).1, hash, "the same world twice");
    // Nearer wins, whichever id it has.
    assert_eq!(run([-0.5, 0.4]).0, [false, true]);
    assert_eq!(run([0.4, -0.5]).0, [true, false]);
}

fn marker(name: &str, kind: EntityKind, at: [f32; 3]) -> EntityMarker {
    EntityMarker {
        name: name.into(),
        kind,
        transform: Transform {
            translation: at,
            ..Transform::IDENTITY
        },
        mesh: None,
    }
}

#[test]
fn map_entities_that_cannot_work_are_reported_and_left_out() {
    let mut map: MapData = engine_content::default_map_ref().clone();
    let volume = [0.8, 0.5, 0.8];
    map.entities.push(marker(
        "pad_to_nowhere",
        EntityKind::JumpPad {
            half_extents: volume,
            target: "nowhere".into(),
            apex: 1.0,
        },
        [0.0, 0.0, 20.0],
    ));
    map.entities.push(marker(
        "teleporter_to_nowhere",
        EntityKind::Teleporter {
            half_extents: volume,
            target: "nowhere".into(),
            keep_speed: false,
        },
        [4.0, 0.0, 20.0],
    ));
    // Sends bodies to a point inside itself: they would bounce for ever.
    map.entities.push(marker(
        "teleporter_loop",
        EntityKind::Teleporter {
            half_extents: volume,
            target: "teleporter_loop_dest".into(),
            keep_speed: false,
        },
        [-4.0, 0.0, 20.0],
    ));
    map.entities.push(marker(
        "teleporter_loop_dest",
        EntityKind::Target,
        [-4.2, 0.0, 20.0],
    ));
    let w = World::new(&map, WorldConfig::default()).expect("the map still loads");
    let problems: Vec<String> = w.entity_problems().iter().map(|p| p.to_string()).collect();
    assert_eq!(problems.len(), 3, "{problems:?}");
    for (node, needle) in [
        ("pad_to_nowhere", "'nowhere'"),
        ("teleporter_to_nowhere", "'nowhere'"),
        ("teleporter_loop", "into a teleporter"),
    ] {
        assert!(
            problems
                .iter()
                .any(|p| p.contains(&format!("'{node}'")) && p.contains(needle)),
            "{node}: {problems:?}"
        );
        assert!(w.scene().iter().all(|e| e.name != node), "{node} left out");
    }
    // The arena's own entities are all there.
    for name in [
        "jump_pad_balcony",
        "teleporter_a",
        "teleporter_b",
        "pit_kill",
    ] {
        assert!(w.scene().iter().any(|e| e.name == name), "{name}");
    }
    assert!(engine_content::default_map_ref().entities.len() + 4 == map.entities.len());
}

#[test]
fn a_hurt_volume_deals_its_damage_per_second_and_its_deaths_are_the_maps() {
    let mut map: MapData = engine_content::default_map_ref().clone();
    // Lava on open floor south of the spawns: 20 per second.
    map.entities.push(marker(
        "lava",
        EntityKind::Hurt {
            half_extents: [2.0, 0.5, 2.0],
            damage_per_s: 20.0,
            kill: false,
        },
        [-20.0, 0.0, -20.0],
    ));
    let mut w = World::new(
        &map,
        WorldConfig {
            soldiers: false,
            ..WorldConfig::default()
        },
    )
    .expect("loads");
    let p = w.add_player(0);
    step(&mut w);
    stand(&mut w, p, DVec3::new(-20.0, 0.0, -20.0));
    // One second inside: 20 points, a third of a point a tick.
    for _ in 0..60 {
        step(&mut w);
    }
    let health = get(&w, p, Query::Health);
    assert!((health - 80.0).abs() < 1e-3, "health {health}");
    // Out of it, nothing more.
    stand(&mut w, p, DVec3::new(-20.0, 0.0, -26.0));
    for _ in 0..30 {
        step(&mut w);
    }
    assert!((get(&w, p, Query::Health) - health).abs() < 1e-9);
    // Back in until it dies: four more seconds, a death of the map, no one credited.
    stand(&mut w, p, DVec3::new(-20.0, 0.0, -20.0));
    let back_in = w.tick();
    let (tick, killer, cause) = step_until_death(&mut w, p, 5 * 60).expect("the lava kills");
    assert_eq!((killer, cause), (None, DeathCause::Hazard));
    // 80 points at 1/3 a tick: 240 ticks.
    let took = tick - back_in;
    assert!(
        (239..=241).contains(&took),
        "died {took} ticks after going back in"
    );
    let frags = match w.scene().get(p).unwrap().logic.as_ref() {
        Some(LogicSocket::Player(pl)) => (pl.frags, pl.deaths),
        _ => unreachable!(),
    };
    assert_eq!(frags, (0, 1));
}
