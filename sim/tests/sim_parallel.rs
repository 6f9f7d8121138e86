//! The parallel tick (issue 16): characters with nobody within reach move on the world's
//! thread pool, the rest in slot order after them. The world after hundreds of ticks of 400
//! wandering, meeting, shooting characters must be the same bit for bit on the caller's thread
//! and on 1, 2 and 8 pool threads.

use std::sync::Arc;

use engine_sim::bots::WanderBot;
use engine_sim::physics_socket::PhysicsCommand;
use engine_sim::world::{World, WorldConfig};
use glam::DVec3;

/// 400 players on the arena: a loose grid (mostly alone) and a tight block (crowded); and
/// `soldiers` soldiers patrolling among them, on a grid of their own.
fn populated(soldiers: usize) -> (World, Vec<WanderBot>) {
    let mut world = World::new(
        engine_content::default_map_ref(),
        WorldConfig {
            soldiers: true,
            frag_limit: 1_000_000,
            ..WorldConfig::default()
        },
    )
    .expect("arena");
    let mut spots = Vec::new();
    for i in 0..15 {
        for j in 0..20 {
            spots.push(DVec3::new(
                -36.0 + 2.4 * f64::from(j),
                0.0,
                -36.0 + 2.4 * f64::from(i),
            ));
        }
    }
    for i in 0..10 {
        for j in 0..10 {
            spots.push(DVec3::new(
                -8.0 + 1.0 * f64::from(j),
                0.0,
                12.0 + 1.0 * f64::from(i),
            ));
        }
    }
    let mut bots = Vec::new();
    for (k, feet) in spots.into_iter().enumerate() {
        let id = world.add_player(k as u32);
        let p = world
            .scene_mut()
            .get_mut(id)
            .unwrap()
            .physics
            .as_mut()
            .unwrap();
        p.action(PhysicsCommand::Teleport(feet + DVec3::new(0.0, 0.92, 0.0)));
        bots.push(WanderBot::new(k as u32, id, 5 + k as u64));
    }
    for k in 0..soldiers {
        let feet = DVec3::new(
            -35.0 + 7.0 * (k % 10) as f64,
            0.0,
            -34.0 + 7.0 * (k / 10) as f64,
        );
        let patrol = vec![
            feet + DVec3::new(2.0, 0.0, 0.0),
            feet + DVec3::new(-2.0, 0.0, 0.0),
        ];
        world.add_soldier(feet, k as f64, patrol);
    }
    (world, bots)
}

/// Gives the world a pool of `threads` threads.
fn give_pool(world: &mut World, threads: usize) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    world.set_thread_pool(Some(Arc::new(pool)));
}

/// [`populated`] with no soldiers, given a pool of `threads` threads (none: the caller's), after
/// its first tick.
fn started(threads: Option<usize>) -> (World, Vec<WanderBot>) {
    let (mut world, bots) = populated(0);
    if let Some(n) = threads {
        give_pool(&mut world, n);
    }
    world.step(1, &[]);
    (world, bots)
}

/// The state hash every 50 ticks.
fn run(threads: Option<usize>, ticks: u64) -> Vec<u64> {
    run_with(threads, ticks, 0).0
}

/// The state hash every 50 ticks with `soldiers` more soldiers, and how many shots they fired.
fn run_with(threads: Option<usize>, ticks: u64, soldiers: usize) -> (Vec<u64>, usize) {
    let (mut world, mut bots) = populated(soldiers);
    let soldier_ids: Vec<_> = world
        .scene()
        .iter()
        .filter(|e| matches!(e.logic, Some(engine_sim::logic::LogicSocket::Soldier(_))))
        .map(|e| e.id)
        .collect();
    let mut shots = 0;
    if let Some(n) = threads {
        give_pool(&mut world, n);
    }
    let mut inputs = Vec::new();
    let mut hashes = Vec::new();
    for _ in 0..ticks {
        inputs.clear();
        for b in &mut bots {
            b.inputs(&mut inputs);
        }
        let t = world.tick() + 1;
        for e in world.step(t, &inputs) {
            if let engine_sim::events::Event::Fired { shooter, .. } = e
                && soldier_ids.contains(&shooter)
            {
                shots += 1;
            }
        }
        if t % 50 == 0 {
            hashes.push(world.state_hash());
        }
    }
    (hashes, shots)
}

#[test]
fn the_world_is_the_same_on_any_number_of_threads() {
    // Enough entities that the logic phase runs the players' updates on the pool (over 512).
    let entities = populated(0).0.scene().len();
    assert!(entities > 512, "{entities} entities");
    let reference = run(None, 300);
    eprintln!("hashes {reference:x?}");
    for threads in [1, 2, 8] {
        assert_eq!(run(Some(threads), 300), reference, "{threads} threads");
    }
    // And the same as moving every character in slot order, as the tick did before it went
    // parallel: recorded with that code. A behaviour change elsewhere (the arena, the rules)
    // re-records it; a grouping that lets characters see each other out of order breaks it.
    // Re-recorded when depenetration began gathering again around a body pushed out of the
    // box its triangles came from (before, such a push met only the triangles that happened
    // to share the box's octree leaves), and when each soldier began drawing its aim's
    // spread from a random stream of its own (its update moved onto the pool).
    assert_eq!(
        reference[0], 0x2bc9_4927_1cbb_1e16,
        "tick 50 differs from the slot-order result: {:#018x}",
        reference[0]
    );
}

/// Soldiers look around before the logic runs, all at once on the pool: 60 of them among the
/// players must see, turn and shoot the same on any number of threads, and as on the caller's.
#[test]
fn soldiers_see_the_same_on_any_number_of_threads() {
    let (reference, shots) = run_with(None, 200, 60);
    assert!(shots > 20, "the soldiers must fight: {shots} shots");
    for threads in [1, 2, 8] {
        let (hashes, n) = run_with(Some(threads), 200, 60);
        assert_eq!((hashes, n), (reference.clone(), shots), "{threads} threads");
    }
}

/// The players' updates run on the pool, but what they ask for is applied in slot order: when
/// all 400 fire in one tick, the shots come out ascending by shooter, the same list on the
/// caller's thread and on 2 and 8 pool threads.
#[test]
fn the_players_shots_of_one_tick_are_applied_in_slot_order() {
    use engine_sim::command::{Command, Input};
    use engine_sim::events::Event;
    let shots = |threads: Option<usize>| {
        let (mut world, bots) = started(threads);
        // Every player fires on the same tick; the inputs come in reverse, so only the world's
        // own ordering can put the shots in slot order.
        let inputs: Vec<Input> = bots
            .iter()
            .rev()
            .enumerate()
            .map(|(k, b)| Input {
                client: (bots.len() - 1 - k) as u32,
                entity: b.entity,
                command: Command::Fire,
            })
            .collect();
        world
            .step(2, &inputs)
            .into_iter()
            .filter_map(|e| match e {
                Event::Fired { shooter, .. } => Some(shooter),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    let reference = shots(None);
    assert!(reference.len() > 300, "{} shots", reference.len());
    assert!(
        reference.windows(2).all(|w| w[0].index < w[1].index),
        "shots out of slot order"
    );
    for threads in [2, 8] {
        assert_eq!(shots(Some(threads)), reference, "{threads} threads");
    }
}

/// What client input gives is written in input order: 400 players' inputs in slot order and
/// in reverse, each a refused NaN move and a good one, among inputs from senders who control
/// nothing or name no entity (enough runs that the pool takes the players' runs in parallel),
/// give their refusals in input order, the same on the caller's thread and on 2 and 8 pool
/// threads.
#[test]
fn client_input_keeps_its_refusals_in_input_order_on_any_number_of_threads() {
    use engine_sim::command::{Command, Input};
    use engine_sim::events::{Event, RejectReason};
    let refusals = |threads: Option<usize>, reverse: bool| {
        let (mut world, bots) = started(threads);
        let mut inputs = Vec::new();
        // In slot order the senders come in ascending order (the others' inputs after the
        // players'), as a server hands them over; in reverse they are mixed.
        let mut order: Vec<(usize, _)> = bots.iter().enumerate().collect();
        if reverse {
            order.reverse();
        }
        let mut others = Vec::new();
        for (k, b) in order {
            let client = k as u32;
            let bad = Command::Move {
                forward: f32::NAN,
                strafe: 0.0,
                run: false,
            };
            let good = Command::Move {
                forward: 1.0,
                strafe: 0.0,
                run: false,
            };
            for command in [bad, good] {
                inputs.push(Input {
                    client,
                    entity: b.entity,
                    command,
                });
            }
            let to = if reverse { &mut inputs } else { &mut others };
            if k % 7 == 0 {
                // Someone else's player.
                to.push(Input {
                    client: 10_000 + client,
                    entity: b.entity,
                    command: good,
                });
            }
            // No such entity, from five senders (enough runs for the pool).
            for s in 0..5 {
                to.push(Input {
                    client: 20_000 + 5 * client + s,
                    entity: engine_protocol::EntityId {
                        index: 90_000 + client,
                        generation: 0,
                    },
                    command: good,
                });
            }
        }
        others.sort_by_key(|i| i.client);
        inputs.extend(others);
        let expected: Vec<(engine_protocol::EntityId, RejectReason)> = inputs
            .iter()
            .filter_map(|i| match i.command {
                Command::Move { forward, .. } if forward.is_nan() => {
                    Some((i.entity, RejectReason::NonFinite))
                }
                _ if i.client >= 20_000 => Some((i.entity, RejectReason::NoSuchEntity)),
                _ if i.client >= 10_000 => Some((i.entity, RejectReason::NotOwner)),
                _ => None,
            })
            .collect();
        let got: Vec<_> = world
            .step(2, &inputs)
            .into_iter()
            .filter_map(|e| match e {
                Event::CommandRejected { entity, reason, .. } => Some((entity, reason)),
                _ => None,
            })
            .collect();
        assert_eq!(
            got, expected,
            "refusals in input order ({threads:?} threads, reverse {reverse})"
        );
        (got, world.state_hash())
    };
    for reverse in [true, false] {
        let reference = refusals(None, reverse);
        for threads in [2, 8] {
            assert_eq!(
                refusals(Some(threads), reverse),
                reference,
                "{threads} threads"
            );
        }
    }
}

/// A volley: 160 rockets from 160 shooters closing on one player from all round, all bursting in
/// the same tick (enough that the pool sweeps them in parallel). Each burst can kill, and a
/// kill is credited to the first burst that deals it, so the bursts must go off in slot order:
/// who is killed by whom, and the world, are the same on the caller's thread and on 2 and 8
/// pool threads.
#[test]
fn a_volley_of_rockets_bursts_in_slot_order_on_any_number_of_threads() {
    use engine_sim::events::Event;
    use engine_sim::logic::{Behaviour, ProjectileLogic};
    use engine_sim::physics_socket::{Body, PhysicsSocket};
    use engine_sim::scene::Entity;
    let volley = |threads: Option<usize>| {
        let (mut world, bots) = started(threads);
        let target = world.position(bots[150].entity).expect("target");
        let expires_at = world.tick() + 600;
        for k in 0..160u32 {
            let a = f64::from(k) * std::f64::consts::TAU / 160.0;
            let out = DVec3::new(a.cos(), 0.0, a.sin());
            let logic = ProjectileLogic {
                owner: Some(bots[k as usize].entity),
                damage: 150.0,
                radius: 2.5,
                expires_at,
            };
            world.scene_mut().spawn(|id| {
                Entity::new(id, ProjectileLogic::DESCRIPTOR.name, logic).with_physics(
                    PhysicsSocket::new(Body::Projectile {
                        radius: 0.1,
                        position: target + out * 0.9,
                        velocity: -out * 40.0,
                    }),
                )
            });
        }
        let events = world.step(2, &[]);
        let bursts = events
            .iter()
            .filter(|e| matches!(e, Event::Exploded { .. }))
            .count();
        let deaths: Vec<_> = events
            .iter()
            .filter_map(|e| match e {
                Event::Died { victim, killer, .. } => Some((*victim, *killer)),
                _ => None,
            })
            .collect();
        (bursts, deaths, world.state_hash())
    };
    let (bursts, deaths, hash) = volley(None);
    assert!(bursts > 128, "the volley bursts in one tick: {bursts}");
    assert!(!deaths.is_empty(), "the volley kills");
    for threads in [2, 8] {
        assert_eq!(
            volley(Some(threads)),
            (bursts, deaths.clone(), hash),
            "{threads} threads"
        );
    }
}
