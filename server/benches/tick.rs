//! Simulation tick benchmark: `World::step` with many active entities (bot players, soldiers and
//! the projectiles they fire) on the default arena, and how the cost per entity grows with the
//! entity count (1 000, 4 000, 10 000) on a large procedural terrain; 1 000 players joining
//! through the arena's 8 spawn points (how far apart the spawn search puts them, what a join
//! costs, the crowd's tick against the spread-out one); 1 000 players on a detailed map (220 000
//! small triangles, 10 spawn points) against the arena's cost per character; what a join
//! into a full world costs;
//! on one thread and on the world's thread pool (every core: the bench does no networking),
//! measured on alternate ticks of the same world so both see the same work and the same
//! machine; and whether the worlds
//! agree bit for bit on 1, 2 and 8 threads. Prints `RESULT <name> <value>` lines.
//!
//! Run: `cargo bench -p engine-server --bench tick`; `-- --arena-only` measures just the arena,
//! `-- --detailed-only` just the detailed map, `-- --terrain-10k-only` just the 10 000
//! characters (60 ticks on one thread), small enough to profile, and `-- --speedup-only` just
//! the 10 000 characters' tick on one thread and on the pool, and the speedup.
#![allow(
    clippy::print_stdout,
    reason = "a bench binary prints its RESULT lines"
)]
#![allow(
    clippy::disallowed_methods,
    reason = "a benchmark times work with the clock"
)]

mod common;

use common::{clear_spots, detailed_map, result, terrain_map};

use std::sync::Arc;
use std::time::{Duration, Instant};

use engine_content::MapData;
use rayon::ThreadPool;

use engine_sim::bots::WanderBot;
use engine_sim::logic::{LogicSocket, WeaponKind};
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
            world.place_character(id, feet);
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

/// Tick times of one configuration.
#[derive(Default, Clone)]
struct Times(Vec<Duration>);

impl Times {
    fn mean(&self) -> Duration {
        self.0.iter().sum::<Duration>() / self.0.len().max(1) as u32
    }

    fn p99(&self) -> Duration {
        let mut t = self.0.clone();
        t.sort_unstable();
        t.get((t.len().max(1) - 1) * 99 / 100)
            .copied()
            .unwrap_or_default()
    }
}

/// `ticks` ticks after a warm-up, alternating the world between one thread (even ticks) and
/// `pool` (odd ticks; every tick on one thread without it): the two sets of tick times, and the
/// projectiles alive on average.
fn measure(s: &mut Setup, ticks: usize, pool: Option<&Arc<ThreadPool>>) -> (Times, Times, f64) {
    let mut inputs = Vec::new();
    let (mut one, mut many) = (Times::default(), Times::default());
    let mut projectiles = 0usize;
    for k in 0..(60 + ticks) {
        inputs.clear();
        for b in s.bots.iter_mut() {
            b.inputs(&mut inputs);
        }
        let parallel = pool.is_some() && k % 2 == 1;
        s.world.set_thread_pool(pool.filter(|_| parallel).cloned());
        let tick = s.world.tick() + 1;
        let t = Instant::now();
        s.world.step(tick, &inputs);
        let took = t.elapsed();
        if k >= 60 {
            if parallel { &mut many } else { &mut one }.0.push(took);
            projectiles += s
                .world
                .scene()
                .iter()
                .filter(|e| matches!(e.logic, Some(LogicSocket::Projectile(_))))
                .count();
        }
    }
    (one, many, projectiles as f64 / ticks as f64)
}

/// `n` characters on the terrain `map`, at the same density at every `n` (one per 3.9 m ×
/// 3.9 m): only the world grows.
fn on_terrain(map: &MapData, config: &WorldConfig, n: usize) -> Setup {
    let world = World::new(map, config.clone()).expect("terrain world");
    let half = (n as f64).sqrt() * 3.9 * 0.5 * 1.15;
    let spots = clear_spots(&world, [-half, -half], [half, half], 3.9, n);
    assert!(
        spots.len() >= n * 9 / 10,
        "only {} clear spots for {n}",
        spots.len()
    );
    populate(world, &spots[..n.min(spots.len())])
}

/// The world's hash after `ticks` ticks with `threads` pool threads.
fn hash_after(map: &MapData, config: &WorldConfig, n: usize, threads: usize, ticks: u64) -> u64 {
    let mut s = on_terrain(map, config, n);
    s.world.set_thread_pool(Some(pool(threads)));
    let mut inputs = Vec::new();
    for _ in 0..ticks {
        inputs.clear();
        for b in s.bots.iter_mut() {
            b.inputs(&mut inputs);
        }
        let tick = s.world.tick() + 1;
        s.world.step(tick, &inputs);
    }
    s.world.state_hash()
}

/// Detailed geometry: 1 000 players joining a map of many small triangles (pipes, columns,
/// arches, stairs) through its 10 spawn points: the map's triangles and the mean tick (ms).
fn detailed(config: &WorldConfig, ticks: usize, pool: Option<&Arc<ThreadPool>>) -> (usize, f64) {
    let map = detailed_map();
    let mut world = World::new(&map, config.clone()).expect("detailed map");
    let bots: Vec<WanderBot> = (0..1000u32)
        .map(|c| WanderBot::new(c, world.add_player(c), 99 + u64::from(c)))
        .collect();
    let mut setup = Setup {
        world,
        bots,
        characters: 1000,
    };
    let (one, par, _) = measure(&mut setup, ticks, pool);
    let times = if pool.is_some() { par } else { one };
    (map.world.indices.len(), times.mean().as_secs_f64() * 1e3)
}

fn pool(threads: usize) -> Arc<ThreadPool> {
    Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool"),
    )
}

fn main() {
    let config = WorldConfig {
        soldiers: false,
        frag_limit: 1_000_000,
        ..WorldConfig::default()
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let many = pool(threads);
    result("sim_threads", threads as f64);

    let arena = World::new(engine_content::default_map_ref(), config.clone()).expect("arena");
    let spots = clear_spots(&arena, [-38.0, -38.0], [38.0, 38.0], 2.2, 1000);
    let mut setup = populate(arena, &spots);
    if std::env::args().any(|a| a == "--terrain-10k-only") {
        let mut setup = on_terrain(&terrain_map(420), &config, 10_000);
        let (one, _, _) = measure(&mut setup, 60, None);
        result("tick10k_ms_mean_1_thread", one.mean().as_secs_f64() * 1e3);
        return;
    }
    if std::env::args().any(|a| a == "--speedup-only") {
        let mut setup = on_terrain(&terrain_map(420), &config, 10_000);
        let (one, par, _) = measure(&mut setup, 120, Some(&many));
        result("tick10k_ms_mean", par.mean().as_secs_f64() * 1e3);
        result("tick10k_ms_mean_1_thread", one.mean().as_secs_f64() * 1e3);
        result(
            "parallel_speedup_10k",
            one.mean().as_secs_f64() / par.mean().as_secs_f64(),
        );
        return;
    }
    if std::env::args().any(|a| a == "--detailed-only") {
        let (_, ms) = detailed(&config, 60, None);
        result("detailed_map_tick_ms_mean_1_thread", ms);
        return;
    }
    let arena_only = std::env::args().any(|a| a == "--arena-only");
    let (one, par, proj) = measure(
        &mut setup,
        if arena_only { 60 } else { 300 },
        Some(&many).filter(|_| !arena_only),
    );
    let par = if arena_only { &one } else { &par };
    result("arena_characters", setup.characters as f64);
    result("arena_projectiles_alive_mean", proj);
    result("arena_active_entities", setup.characters as f64 + proj);
    result("arena_tick_ms_mean", par.mean().as_secs_f64() * 1e3);
    result("arena_tick_ms_p99", par.p99().as_secs_f64() * 1e3);
    if arena_only {
        return;
    }
    result(
        "arena_tick_ms_mean_1_thread",
        one.mean().as_secs_f64() * 1e3,
    );
    let spread_ms = par.mean().as_secs_f64() * 1e3;
    let arena_active = setup.characters as f64 + proj;

    // A crowd: 1 000 players joining through the arena's 8 spawn points, as a full server
    // fills up; the spawn search spreads them on rings around the points.
    let mut crowd = World::new(engine_content::default_map_ref(), config.clone()).expect("arena");
    let joined = Instant::now();
    let bots: Vec<WanderBot> = (0..1000u32)
        .map(|c| WanderBot::new(c, crowd.add_player(c), 4242 + u64::from(c)))
        .collect();
    let join_ms = joined.elapsed().as_secs_f64() * 1e3 / 1000.0;
    let centres: Vec<DVec3> = bots
        .iter()
        .filter_map(|b| crowd.position(b.entity))
        .collect();
    let mut closest = f64::INFINITY;
    for (i, a) in centres.iter().enumerate() {
        for b in &centres[i + 1..] {
            let d = *a - *b;
            if d.y.abs() < 1.8 {
                closest = closest.min((d.x * d.x + d.z * d.z).sqrt());
            }
        }
    }
    let mut setup = Setup {
        world: crowd,
        bots,
        characters: 1000,
    };
    let (_, crowd_par, _) = measure(&mut setup, 300, Some(&many));
    let crowd_ms = crowd_par.mean().as_secs_f64() * 1e3;
    result("crowd_1000_join_ms_mean", join_ms);
    result("crowd_1000_closest_m", closest);
    result("crowd_1000_tick_ms_mean", crowd_ms);
    result("crowd_vs_spread_ratio", crowd_ms / spread_ms);

    let (triangles, detailed_ms) = detailed(&config, 300, Some(&many));
    let arena_us = spread_ms * 1e3 / arena_active;
    let detailed_us = detailed_ms * 1e3 / 1000.0;
    result("detailed_map_triangles", triangles as f64);
    result("detailed_map_tick_ms_mean", detailed_ms);
    result("detailed_map_us_per_character", detailed_us);
    result("arena_us_per_character", arena_us);
    result(
        "detailed_vs_arena_per_character_ratio",
        detailed_us / arena_us,
    );
    let map = terrain_map(420);
    let mut per_entity = Vec::new();
    for n in [1000usize, 4000, 10_000] {
        let mut setup = on_terrain(&map, &config, n);
        let (one, par, proj) =
            measure(&mut setup, if n >= 10_000 { 120 } else { 300 }, Some(&many));
        let active = setup.characters as f64 + proj;
        let us = par.mean().as_secs_f64() * 1e6 / active;
        per_entity.push(us);
        result(&format!("terrain_{n}_active_entities"), active);
        result(
            &format!("terrain_{n}_tick_ms_mean"),
            par.mean().as_secs_f64() * 1e3,
        );
        result(
            &format!("terrain_{n}_tick_ms_p99"),
            par.p99().as_secs_f64() * 1e3,
        );
        result(&format!("terrain_{n}_us_per_entity"), us);
        // A join into the full world, a tick after the last one (as on a server): what the
        // spawn search costs must not grow with the world.
        let mut join = Duration::ZERO;
        for k in 0..20u32 {
            let tick = setup.world.tick() + 1;
            setup.world.step(tick, &[]);
            let t = Instant::now();
            setup.world.add_player(1_000_000 + k);
            join += t.elapsed();
        }
        result(
            &format!("terrain_{n}_join_ms_mean"),
            join.as_secs_f64() * 1e3 / 20.0,
        );
        if n == 10_000 {
            result("tick10k_ms_mean", par.mean().as_secs_f64() * 1e3);
            result("tick10k_ms_mean_1_thread", one.mean().as_secs_f64() * 1e3);
            result(
                "parallel_speedup_10k",
                one.mean().as_secs_f64() / par.mean().as_secs_f64(),
            );
        }
    }
    result(
        "per_entity_cost_ratio_10000_vs_1000",
        per_entity[2] / per_entity[0],
    );
    let hashes: Vec<u64> = [1, 2, 8]
        .iter()
        .map(|&t| hash_after(&map, &config, 4000, t, 30))
        .collect();
    result(
        "threads_hash_equal",
        f64::from(u8::from(hashes.iter().all(|&h| h == hashes[0]))),
    );
}
