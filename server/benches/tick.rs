//! Simulation tick benchmark: `World::step` with many active entities (bot players, soldiers and
//! the projectiles they fire) on the default arena, and how the cost per entity grows with the
//! entity count (1 000, 4 000, 10 000) on a large procedural terrain. Prints `RESULT <name>
//! <value>` lines; single-threaded.
//!
//! Run: `cargo bench -p engine-server --bench tick`; `-- --arena-only` measures just the arena
//! (60 ticks), small enough to profile under callgrind.
#![allow(
    clippy::print_stdout,
    reason = "a bench binary prints its RESULT lines"
)]
#![allow(
    clippy::disallowed_methods,
    reason = "a benchmark times work with the clock"
)]

mod common;

use common::{clear_spots, result, terrain_map};

use std::time::{Duration, Instant};

use engine_sim::bots::WanderBot;
use engine_sim::logic::{LogicSocket, WeaponKind};
use engine_sim::physics_socket::PhysicsCommand;
use engine_sim::world::{World, WorldConfig};
use glam::DVec3;

struct Setup {
    world: World,
    bots: Vec<WanderBot>,
    characters: usize,
}

/// 85 % bot players (one in ten with a rocket launcher), 15 % patrolling soldiers.
fn populate(mut world: World, spots: &[DVec3]) -> Setup {
    let mut bots = Vec::new();
    for (i, &feet) in spots.iter().enumerate() {
        if i % 20 < 3 {
            let wp = vec![
                feet + DVec3::new(3.0, 0.0, 0.0),
                feet + DVec3::new(-3.0, 0.0, 0.0),
            ];
            world.add_soldier(feet, (i as f64) * 0.7, wp);
        } else {
            let client = bots.len() as u32;
            let id = world.add_player(client);
            let p = world
                .scene_mut()
                .get_mut(id)
                .and_then(|e| e.physics.as_mut())
                .expect("player body");
            p.action(PhysicsCommand::Teleport(feet + DVec3::new(0.0, 0.92, 0.0)));
            if i % 10 == 0 {
                world.set_weapon(
                    id,
                    WeaponKind::Launcher {
                        speed: 40.0,
                        damage: 40.0,
                        radius: 3.0,
                    },
                    1000,
                    0.8,
                );
            }
            bots.push(WanderBot::new(client, id, 77 + i as u64));
        }
    }
    Setup {
        world,
        bots,
        characters: spots.len(),
    }
}

/// Mean and p99 tick time over `ticks` ticks after a warm-up, plus projectiles alive on average.
fn measure(s: &mut Setup, ticks: usize) -> (Duration, Duration, f64) {
    let mut inputs = Vec::new();
    let mut times = Vec::with_capacity(ticks);
    let mut projectiles = 0usize;
    for k in 0..(60 + ticks) {
        inputs.clear();
        for b in s.bots.iter_mut() {
            b.inputs(&mut inputs);
        }
        let tick = s.world.tick() + 1;
        let t = Instant::now();
        s.world.step(tick, &inputs);
        let took = t.elapsed();
        if k >= 60 {
            times.push(took);
            projectiles += s
                .world
                .scene()
                .iter()
                .filter(|e| matches!(e.logic, Some(LogicSocket::Projectile(_))))
                .count();
        }
    }
    let mean = times.iter().sum::<Duration>() / times.len() as u32;
    times.sort_unstable();
    let p99 = times[(times.len() - 1) * 99 / 100];
    (mean, p99, projectiles as f64 / ticks as f64)
}

fn main() {
    let config = WorldConfig {
        soldiers: false,
        frag_limit: 1_000_000,
        ..WorldConfig::default()
    };

    let arena = World::new(engine_content::default_map_ref(), config.clone()).expect("arena");
    let spots = clear_spots(&arena, [-38.0, -38.0], [38.0, 38.0], 2.2, 1000);
    let mut setup = populate(arena, &spots);
    let arena_only = std::env::args().any(|a| a == "--arena-only");
    let (mean, p99, proj) = measure(&mut setup, if arena_only { 60 } else { 300 });
    result("arena_characters", setup.characters as f64);
    result("arena_projectiles_alive_mean", proj);
    result("arena_active_entities", setup.characters as f64 + proj);
    result("arena_tick_ms_mean", mean.as_secs_f64() * 1e3);
    result("arena_tick_ms_p99", p99.as_secs_f64() * 1e3);

    if arena_only {
        return;
    }
    let map = terrain_map(420);
    let mut per_entity = Vec::new();
    for n in [1000usize, 4000, 10_000] {
        let world = World::new(&map, config.clone()).expect("terrain world");
        // Same density at every N (one character per 3.9 m × 3.9 m): only the world grows.
        let half = (n as f64).sqrt() * 3.9 * 0.5 * 1.15;
        let spots = clear_spots(&world, [-half, -half], [half, half], 3.9, n);
        assert!(
            spots.len() >= n * 9 / 10,
            "only {} clear spots for {n}",
            spots.len()
        );
        let mut setup = populate(world, &spots[..n.min(spots.len())]);
        let (mean, p99, proj) = measure(&mut setup, if n >= 10_000 { 60 } else { 150 });
        let active = setup.characters as f64 + proj;
        let us = mean.as_secs_f64() * 1e6 / active;
        per_entity.push(us);
        result(&format!("terrain_{n}_active_entities"), active);
        result(
            &format!("terrain_{n}_tick_ms_mean"),
            mean.as_secs_f64() * 1e3,
        );
        result(&format!("terrain_{n}_tick_ms_p99"), p99.as_secs_f64() * 1e3);
        result(&format!("terrain_{n}_us_per_entity"), us);
    }
    result(
        "per_entity_cost_ratio_10000_vs_1000",
        per_entity[2] / per_entity[0],
    );
}
