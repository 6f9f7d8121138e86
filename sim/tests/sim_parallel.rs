//! The parallel tick (issue 16): characters with nobody within reach move on the world's
//! thread pool, the rest in slot order after them. The world after hundreds of ticks of 400
//! wandering, meeting, shooting characters must be the same bit for bit on the caller's thread
//! and on 1, 2 and 8 pool threads.

use std::sync::Arc;

use engine_sim::bots::WanderBot;
use engine_sim::physics_socket::PhysicsCommand;
use engine_sim::world::{World, WorldConfig};
use glam::DVec3;

/// 400 players on the arena: a loose grid (mostly alone) and a tight block (crowded).
fn populated() -> (World, Vec<WanderBot>) {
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
    (world, bots)
}

fn run(threads: Option<usize>, ticks: u64) -> Vec<u64> {
    let (mut world, mut bots) = populated();
    if let Some(n) = threads {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap();
        world.set_thread_pool(Some(Arc::new(pool)));
    }
    let mut inputs = Vec::new();
    let mut hashes = Vec::new();
    for _ in 0..ticks {
        inputs.clear();
        for b in &mut bots {
            b.inputs(&mut inputs);
        }
        let t = world.tick() + 1;
        world.step(t, &inputs);
        if t % 50 == 0 {
            hashes.push(world.state_hash());
        }
    }
    hashes
}

#[test]
fn the_world_is_the_same_on_any_number_of_threads() {
    let reference = run(None, 300);
    eprintln!("hashes {reference:x?}");
    for threads in [1, 2, 8] {
        assert_eq!(run(Some(threads), 300), reference, "{threads} threads");
    }
    // And the same as moving every character in slot order, as the tick did before it went
    // parallel: recorded with that code. A behaviour change elsewhere (the arena, the rules)
    // re-records it; a grouping that lets characters see each other out of order breaks it.
    assert_eq!(
        reference[0], 0xa8fb_aaf3_6132_f41e,
        "tick 50 differs from the slot-order result: {:#018x}",
        reference[0]
    );
}
