//! Character-controller scenarios on the default arena: flat ground, corners, stairs, ramps, the
//! thin slab and wall, the narrow corridor, far from the origin, step-size invariance, determinism
//! and bad input. Coordinates come from the arena layout contract in assets/README.md.

mod common;

use common::{Mesh, Rng};
use engine_sim::physics::character::{
    CharacterConfig, CharacterState, MoveError, MoveReport, move_character,
};
use engine_sim::physics::collision_scene::{CollisionScene, QueryScratch};
use engine_sim::physics::triangle::Ray;
use glam::DVec3;

const G: f64 = 9.81;

struct Sim<'a> {
    scene: CollisionScene<'a>,
    cfg: CharacterConfig,
    scratch: QueryScratch,
}

impl<'a> Sim<'a> {
    fn new(mesh: &'a Mesh) -> Self {
        Self {
            scene: CollisionScene::world_only(&mesh.octree),
            cfg: CharacterConfig::default(),
            scratch: QueryScratch::default(),
        }
    }

    /// A character whose feet are at `feet`, settled onto the ground.
    fn spawn(&mut self, feet: DVec3) -> CharacterState {
        let mut s = CharacterState::new(feet + DVec3::new(0.0, self.cfg.radii.y + 0.01, 0.0));
        for _ in 0..30 {
            self.step(&mut s, DVec3::ZERO, 1.0 / 60.0);
        }
        assert!(s.grounded, "spawn at {feet:?} did not land: {s:?}");
        s
    }

    /// One tick with horizontal wish velocity `wish`.
    fn step(&mut self, s: &mut CharacterState, wish: DVec3, dt: f64) -> MoveReport {
        s.velocity.x = wish.x;
        s.velocity.z = wish.z;
        let before = s.position;
        let r = move_character(&self.scene, &self.cfg, s, dt, G, &mut self.scratch)
            .expect("valid move");
        let clearance = self
            .scene
            .clearance(s.position, self.cfg.radii, &mut self.scratch);
        assert!(
            clearance >= 1.0 - 1e-4,
            "inside geometry: clearance {clearance} at {:?} (from {before:?})",
            s.position
        );
        let d = s.position - before;
        if d.length() > 0.0 {
            assert!(
                self.scene
                    .world
                    .cast_ray(&Ray::new(before, d, 1.0))
                    .is_none(),
                "tunnelled from {before:?} to {:?}",
                s.position
            );
        }
        r
    }

    fn feet(&self, s: &CharacterState) -> DVec3 {
        s.position - DVec3::new(0.0, self.cfg.radii.y, 0.0)
    }
}

#[test]
fn flat_floor_height_is_constant_over_ten_seconds_of_walking() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let centre = DVec3::new(22.0, 0.0, -8.0);
    let start = centre + DVec3::new(6.0, 0.0, 0.0);
    let mut s = sim.spawn(start);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut travelled, mut farthest) = (0.0f64, 0.0f64);
    for tick in 0..600 {
        let a = tick as f64 / 60.0 * 5.0 / 6.0; // 5 m/s around a 6 m circle
        let wish = DVec3::new(-a.sin(), 0.0, a.cos()) * 5.0;
        let before = s.position;
        sim.step(&mut s, wish, 1.0 / 60.0);
        assert!(s.grounded, "lost the ground at tick {tick}");
        lo = lo.min(s.position.y);
        hi = hi.max(s.position.y);
        travelled += (s.position - before).with_y(0.0).length();
        farthest = farthest.max((s.position - start).with_y(0.0).length());
    }
    assert!(
        hi - lo <= 1e-4 * sim.cfg.radii.y,
        "height varied by {}",
        hi - lo
    );
    // Ten seconds at 5 m/s is 50 m of path; around the circle it gets a diameter (12 m) away.
    assert!(travelled > 45.0, "it walked only {travelled:.2} m");
    assert!(
        farthest > 10.0,
        "it stayed within {farthest:.2} m of the start"
    );
}

#[test]
fn walking_into_the_90_degree_corner_comes_to_rest() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let mut s = sim.spawn(DVec3::new(-27.0, 0.0, 23.0));
    let wish = DVec3::new(-1.0, 0.0, -1.0).normalize() * 5.0;
    let mut last = Vec::new();
    for _ in 0..180 {
        sim.step(&mut s, wish, 1.0 / 60.0);
        last.push(s.position);
    }
    let tail = &last[last.len() - 60..];
    for p in tail {
        assert!(
            (*p - tail[0]).length() < 1e-9,
            "jitter: {p:?} vs {:?}",
            tail[0]
        );
    }
    let r = sim.cfg.radii.x;
    assert!(
        (s.position.x - (-30.0 + r)).abs() < 5e-3,
        "{:?}",
        s.position
    );
    assert!((s.position.z - (20.0 + r)).abs() < 5e-3, "{:?}", s.position);
}

#[test]
fn walking_into_the_30_degree_corner_comes_to_rest() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let mut s = sim.spawn(DVec3::new(-15.0, 0.0, 24.5));
    let mut last = Vec::new();
    for _ in 0..240 {
        sim.step(&mut s, DVec3::new(0.3, 0.0, -5.0), 1.0 / 60.0);
        last.push(s.position);
    }
    let tail = &last[last.len() - 60..];
    for p in tail {
        assert!(
            (*p - tail[0]).length() < 1e-9,
            "jitter: {p:?} vs {:?}",
            tail[0]
        );
    }
    // Wedged between both faces: a 0.4 m radius fits no closer than r / sin(15°) from the apex.
    let apex = DVec3::new(-15.0, s.position.y, 20.0);
    assert!(
        (s.position - apex).length() > 0.4 / 15f64.to_radians().sin() - 0.05,
        "{:?}",
        s.position
    );
}

fn climb_stairs(hz: f64) {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let mut s = sim.spawn(DVec3::new(11.0, 0.0, 11.75));
    let dt = 1.0 / hz;
    let mut prev = s.position.y;
    let mut reached = None;
    for tick in 0..(8.0 * hz) as usize {
        sim.step(&mut s, DVec3::new(3.0, 0.0, 0.0), dt);
        assert!(
            s.position.y >= prev - 1e-9,
            "{hz} Hz: height dropped from {prev} to {} at tick {tick}",
            s.position.y
        );
        prev = s.position.y;
        if s.position.x > 18.0 {
            reached = Some(tick);
            break;
        }
    }
    assert!(
        reached.is_some(),
        "{hz} Hz: did not reach the top, stopped at {:?}",
        s.position
    );
    assert!(
        (sim.feet(&s).y - 4.0).abs() < 0.01,
        "{hz} Hz: feet at {:?}",
        sim.feet(&s)
    );
}

#[test]
fn stairs_are_climbed_monotonically_at_60_hz() {
    climb_stairs(60.0);
}

#[test]
fn stairs_are_climbed_monotonically_at_120_hz() {
    climb_stairs(120.0);
}

#[test]
fn stairs_are_climbed_monotonically_at_240_hz() {
    climb_stairs(240.0);
}

#[test]
fn walking_down_the_30_degree_ramp_keeps_ground_grip_every_step() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let top_z = -30.0 + 3.0 / 30f64.to_radians().tan();
    let mut s = sim.spawn(DVec3::new(-24.0, 3.0, top_z + 1.5));
    assert!(sim.feet(&s).y > 2.99);
    let mut ticks_on_ramp = 0;
    while s.position.z > -31.0 {
        let r = sim.step(&mut s, DVec3::new(0.0, 0.0, -5.0), 1.0 / 60.0);
        assert!(
            s.grounded && r.result.ground_grip,
            "lost grip at {:?}",
            s.position
        );
        if s.position.z < top_z && s.position.z > -30.0 {
            ticks_on_ramp += 1;
        }
    }
    assert!(ticks_on_ramp > 30, "{ticks_on_ramp}");
    assert!(sim.feet(&s).y.abs() < 0.01);
}

fn try_ramp(angle: f64) -> f64 {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let x = [(-30.0, 15.0), (-24.0, 30.0), (-18.0, 45.0), (-12.0, 60.0)]
        .iter()
        .find(|r| r.1 == angle)
        .unwrap()
        .0;
    let mut s = sim.spawn(DVec3::new(x, 0.0, -33.0));
    let mut highest = f64::NEG_INFINITY;
    for _ in 0..600 {
        sim.step(&mut s, DVec3::new(0.0, 0.0, 4.0), 1.0 / 60.0);
        highest = highest.max(sim.feet(&s).y);
    }
    highest
}

#[test]
fn ramps_up_to_the_slope_limit_are_walkable_and_steeper_ones_are_not() {
    for angle in [15.0, 30.0, 45.0] {
        let h = try_ramp(angle);
        assert!((h - 3.0).abs() < 0.01, "{angle}°: reached only {h} m");
    }
    let h = try_ramp(60.0);
    assert!(h < 0.6, "60° ramp was climbed to {h} m");
}

#[test]
fn falling_at_100_mps_onto_the_1cm_slab_does_not_tunnel() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    for hz in [60.0, 30.0] {
        let mut s = CharacterState::new(DVec3::new(0.0, 12.0, -20.0));
        s.velocity = DVec3::new(0.0, -100.0, 0.0);
        for _ in 0..60 {
            sim.step(&mut s, DVec3::ZERO, 1.0 / hz);
            assert!(
                s.position.y > 3.0,
                "{hz} Hz: fell through the slab to {:?}",
                s.position
            );
        }
        assert!(s.grounded && (sim.feet(&s).y - 3.0).abs() < 0.01, "{s:?}");
    }
    // Upward through it from below at the same speed.
    let mut s = CharacterState::new(DVec3::new(1.0, 1.0, -18.0));
    s.velocity = DVec3::new(0.0, 100.0, 0.0);
    for _ in 0..10 {
        sim.step(&mut s, DVec3::ZERO, 1.0 / 60.0);
        assert!(
            s.position.y < 2.99,
            "went up through the slab: {:?}",
            s.position
        );
    }
}

#[test]
fn running_at_100_mps_into_the_1cm_wall_does_not_tunnel() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    for z in [-9.0, -5.0, -1.0] {
        let mut s = sim.spawn(DVec3::new(-2.0, 0.0, z));
        for _ in 0..30 {
            sim.step(&mut s, DVec3::new(100.0, 0.0, 0.0), 1.0 / 60.0);
            assert!(s.position.x < 5.0, "passed the thin wall: {:?}", s.position);
        }
        assert!(
            (s.position.x - (5.0 - sim.cfg.radii.x)).abs() < 0.01,
            "{:?}",
            s.position
        );
    }
}

#[test]
fn the_corridor_narrower_than_a_player_cannot_be_entered() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let mut s = sim.spawn(DVec3::new(0.0, 0.0, 28.0));
    for _ in 0..240 {
        sim.step(&mut s, DVec3::new(0.0, 0.0, 5.0), 1.0 / 60.0);
    }
    assert!(
        s.position.z < 30.0,
        "entered the 0.6 m corridor: {:?}",
        s.position
    );
    // It walked up to the mouth and rests against it (standing still would stay at 28).
    assert!(
        s.position.z > 30.0 - sim.cfg.radii.z - 0.05,
        "never reached the corridor's mouth: {:?}",
        s.position
    );
}

/// The default arena's pit (x0, z0, x1, z1), grown by a body's radius: open to the void.
const ARENA_PIT: [f64; 4] = [15.6, -28.4, 24.4, -19.6];

/// Random walkers with random speeds (up to 100 m/s), jumps and direction changes.
fn random_walk(sim: &mut Sim, starts: &[DVec3], steps: usize, seed: u64, centre: DVec3) -> u64 {
    let mut rng = Rng::new(seed);
    let mut walkers: Vec<(CharacterState, DVec3)> = starts
        .iter()
        .map(|&p| (sim.spawn(p), DVec3::ZERO))
        .collect();
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let mut done = 0;
    while done < steps {
        for (k, (s, wish)) in walkers.iter_mut().enumerate() {
            if rng.f64() < 0.02 {
                let d = rng.unit_vector();
                let speed = if rng.f64() < 0.1 {
                    100.0
                } else {
                    rng.range(0.0, 8.0)
                };
                *wish = DVec3::new(d.x, 0.0, d.z).normalize_or_zero() * speed;
            }
            if s.grounded && rng.f64() < 0.01 {
                s.velocity.y = 5.0;
            }
            let r = sim.step(s, *wish, 1.0 / 60.0);
            let local = s.position - centre;
            assert!(
                local.x.abs() < 39.0 && local.z.abs() < 39.0,
                "left the walled arena: {s:?}"
            );
            let (vin, vout) = (r.velocity_in.length(), s.velocity.length());
            assert!(
                vout <= vin * (1.0 + 1e-6) + 1e-12,
                "slide sped up: {vin} → {vout}"
            );
            // The arena's pit is open below: only there may a walker go under the floor, and
            // one that fell past the pit's walls starts again where it began.
            let [x0, z0, x1, z1] = ARENA_PIT;
            let over_pit = local.x > x0 && local.x < x1 && local.z > z0 && local.z < z1;
            assert!(
                local.y > -1.0 || over_pit,
                "fell out of the map at {:?}",
                s.position
            );
            if local.y < -9.0 {
                *s = sim.spawn(starts[k]);
            }
            for v in [s.position, s.velocity] {
                for c in v.to_array() {
                    hash = (hash ^ c.to_bits()).wrapping_mul(0x100_0000_01b3);
                }
            }
            done += 1;
        }
    }
    hash
}

fn arena_starts(offset: DVec3) -> Vec<DVec3> {
    let map = engine_content::default_map();
    map.entities
        .iter()
        .filter(|e| matches!(e.kind, engine_content::EntityKind::PlayerSpawn))
        .map(|e| DVec3::from(e.transform.translation.map(f64::from)) + offset)
        .collect()
}

#[test]
fn invariants_hold_over_100k_random_steps() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let starts = arena_starts(DVec3::ZERO);
    assert!(starts.len() >= 8);
    random_walk(&mut sim, &starts, 100_000, 42, DVec3::ZERO);
}

#[test]
fn no_penetration_4_km_and_25_km_from_the_origin() {
    for offset in [
        DVec3::new(4000.0, 0.0, -4000.0),
        DVec3::new(25_000.0, 100.0, 25_000.0),
    ] {
        let mesh = common::arena_at(offset);
        let mut sim = Sim::new(&mesh);
        random_walk(&mut sim, &arena_starts(offset), 20_000, 7, offset);
    }
}

#[test]
fn state_hash_over_10k_ticks_is_golden() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let starts = arena_starts(DVec3::ZERO);
    let hash = random_walk(&mut sim, &starts, 10_000 * starts.len(), 2011, DVec3::ZERO);
    let again = random_walk(&mut sim, &starts, 10_000 * starts.len(), 2011, DVec3::ZERO);
    assert_eq!(hash, again, "two identical runs differ");
    // Golden value from the committed implementation; a change here means behaviour changed.
    assert_eq!(hash, GOLDEN_HASH, "state hash changed: got {hash:#018x}");
}

// Re-recorded when the arena gained its pit and balcony (issue 15); the old map still gives the
// previous value, 0xb1af_b9aa_043c_00f0, with this code.
const GOLDEN_HASH: u64 = 0x1ea3_dacf_71bc_1788;

#[test]
fn ten_small_steps_match_one_big_step() {
    let mesh = common::arena();
    let run = |hz: f64| {
        let mut sim = Sim::new(&mesh);
        // Walk off the 3 m platform of the 15° ramp sideways: walk, fall, land, walk on.
        let mut s = sim.spawn(DVec3::new(
            -30.0,
            3.0,
            -30.0 + 3.0 / 15f64.to_radians().tan() + 1.5,
        ));
        let ticks = (2.0 * hz) as usize;
        for _ in 0..ticks {
            sim.step(&mut s, DVec3::new(4.0, 0.0, 0.0), 1.0 / hz);
        }
        s
    };
    let big = run(60.0);
    let small = run(600.0);
    assert!(big.grounded && small.grounded);
    // Stated tolerance: landing happens inside a step, so positions may differ by one big step's
    // worth of fall resolution: 2 cm.
    assert!(
        (big.position - small.position).length() < 0.02,
        "60 Hz {:?} vs 600 Hz {:?}",
        big.position,
        small.position
    );
}

#[test]
fn non_finite_input_is_rejected_before_any_query() {
    let mesh = common::arena();
    let mut sim = Sim::new(&mesh);
    let good = sim.spawn(DVec3::new(20.0, 0.0, -8.0));
    for bad in [
        DVec3::new(f64::NAN, 0.0, 0.0),
        DVec3::new(0.0, f64::INFINITY, 0.0),
    ] {
        let mut s = good;
        s.velocity = bad;
        let e = move_character(
            &sim.scene,
            &sim.cfg,
            &mut s,
            1.0 / 60.0,
            G,
            &mut sim.scratch,
        )
        .unwrap_err();
        assert!(matches!(e, MoveError::NonFiniteState { .. }));
        assert_eq!(s.position, good.position, "state untouched");
        let mut s = good;
        s.position = bad;
        assert!(
            move_character(
                &sim.scene,
                &sim.cfg,
                &mut s,
                1.0 / 60.0,
                G,
                &mut sim.scratch
            )
            .is_err()
        );
        assert!(
            sim.scene
                .sweep(bad, sim.cfg.radii, DVec3::X, &mut sim.scratch)
                .is_none()
        );
        assert!(
            sim.scene
                .sweep(good.position, sim.cfg.radii, bad, &mut sim.scratch)
                .is_none()
        );
        let mut out = Vec::new();
        assert_eq!(mesh.octree.get_tris(bad, bad, &mut out), 0);
        assert!(
            mesh.octree
                .cast_ray(&Ray::new(bad, DVec3::X, 10.0))
                .is_none()
        );
        assert!(
            mesh.octree
                .cast_ray(&Ray::new(good.position, bad, 10.0))
                .is_none()
        );
    }
    let mut s = good;
    assert!(matches!(
        move_character(&sim.scene, &sim.cfg, &mut s, f64::NAN, G, &mut sim.scratch),
        Err(MoveError::BadTimeStep(_))
    ));
}
