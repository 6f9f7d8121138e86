//! Physics benchmark: swept-ellipsoid queries, character moves, rays, octree build and the entity
//! broadphase, on the default arena and a ~100k-triangle terrain, with parry3d-f64 doing the same
//! work in the same run as the baseline. Prints `RESULT <name> <value>` lines.
//!
//! Run: `cargo bench -p engine-sim --bench physics`. Single-threaded; each figure is the best
//! of several timed batches, and the sweeps and rays time ours and parry's batch by batch in
//! turn, so a slow minute of a shared machine slows both.
#![allow(
    clippy::print_stdout,
    reason = "a bench binary prints its RESULT lines"
)]
#![allow(
    clippy::disallowed_methods,
    reason = "a benchmark times work with the clock"
)]

use std::hint::black_box;
use std::time::{Duration, Instant};

use engine_sim::physics::broadphase::{Broadphase, boxes_touch};
use engine_sim::physics::character::{CharacterConfig, CharacterState, move_character};
use engine_sim::physics::collision_scene::{CollisionScene, QueryScratch};
use engine_sim::physics::octree::{OctreeConfig, PhysicsOctree};
use engine_sim::physics::terrain::{procedural_terrain, terrain_height};
use engine_sim::physics::triangle::Ray as OurRay;
use glam::DVec3;
use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::query::{Ray, RayCast, ShapeCastOptions, cast_shapes};
use parry3d_f64::shape::{Ball, TriMesh};

const RADII: DVec3 = DVec3::new(0.4, 0.9, 0.4);
const SEED: u64 = 11;

struct Rng(u64);
impl Rng {
    fn f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }
    fn unit(&mut self) -> DVec3 {
        loop {
            let v = DVec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            if v.length_squared() > 1e-6 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

fn result(name: &str, value: f64) {
    println!("RESULT {name} {value:.4}");
}

/// Timed batches per throughput figure, the same for ours and parry's (best of them counts).
const BATCHES: usize = 5;
/// Timed builds per build-time figure, the same for ours and parry's.
const BUILD_BATCHES: usize = 3;

/// Best throughput (items per second) over `batches` runs of `f`, which processes `items` items.
fn throughput(items: usize, batches: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm caches
    let mut best = Duration::MAX;
    for _ in 0..batches {
        let t = Instant::now();
        f();
        best = best.min(t.elapsed());
    }
    items as f64 / best.as_secs_f64()
}

/// Best throughputs of `ours` and `theirs` (each processing `items` items) over `batches`
/// rounds that time one after the other, so a slow minute of the machine slows both and their
/// ratio holds.
fn throughputs(
    items: usize,
    batches: usize,
    mut ours: impl FnMut(),
    mut theirs: impl FnMut(),
) -> (f64, f64) {
    ours();
    theirs();
    let (mut a, mut b) = (Duration::MAX, Duration::MAX);
    for _ in 0..batches {
        let t = Instant::now();
        ours();
        a = a.min(t.elapsed());
        let t = Instant::now();
        theirs();
        b = b.min(t.elapsed());
    }
    (
        items as f64 / a.as_secs_f64(),
        items as f64 / b.as_secs_f64(),
    )
}

fn best_time(batches: usize, mut f: impl FnMut()) -> Duration {
    let mut best = Duration::MAX;
    for _ in 0..batches {
        let t = Instant::now();
        f();
        best = best.min(t.elapsed());
    }
    best
}

fn v(p: DVec3) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

fn parry_mesh(pos: &[[f32; 3]], idx: &[[u32; 3]], scale: DVec3) -> TriMesh {
    TriMesh::new(
        pos.iter()
            .map(|p| v(DVec3::from(p.map(f64::from)) / scale))
            .collect(),
        idx.to_vec(),
    )
    .expect("valid mesh")
}

struct Case {
    name: &'static str,
    pos: Vec<[f32; 3]>,
    idx: Vec<[u32; 3]>,
    octree: PhysicsOctree,
    /// Clear start centres near walkable surfaces.
    starts: Vec<DVec3>,
}

fn sample_starts(
    octree: &PhysicsOctree,
    n: usize,
    mut pick: impl FnMut(&mut Rng) -> DVec3,
) -> Vec<DVec3> {
    let scene = CollisionScene::world_only(octree);
    let mut scratch = QueryScratch::default();
    let mut rng = Rng(SEED);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let p = pick(&mut rng);
        if scene.clearance(p, RADII, &mut scratch) > 1.0 + 1e-6 {
            out.push(p);
        }
    }
    out
}

fn sweeps(case: &Case) {
    // Walking speed, one 60 Hz step: 5 m/s → 8.3 cm, in random horizontal-ish directions with gravity.
    let mut rng = Rng(SEED + 1);
    let disps: Vec<DVec3> = case
        .starts
        .iter()
        .map(|_| {
            let d = rng.unit();
            DVec3::new(d.x, 0.0, d.z).normalize_or(DVec3::X) * (5.0 / 60.0)
                + DVec3::new(0.0, -0.1635 / 60.0, 0.0)
        })
        .collect();
    let scene = CollisionScene::world_only(&case.octree);
    let mut scratch = QueryScratch::default();
    let mesh = parry_mesh(&case.pos, &case.idx, RADII);
    let ball = Ball::new(1.0);
    let opts = ShapeCastOptions {
        max_time_of_impact: 1.0,
        stop_at_penetration: true,
        ..Default::default()
    };
    let ours = || {
        for (s, d) in case.starts.iter().zip(&disps) {
            black_box(scene.sweep(*s, RADII, *d, &mut scratch));
        }
    };
    let theirs = || {
        for (s, d) in case.starts.iter().zip(&disps) {
            black_box(
                cast_shapes(
                    &Pose::from_translation(v(*s / RADII)),
                    v(*d / RADII),
                    &ball,
                    &Pose::IDENTITY,
                    Vector::ZERO,
                    &mesh,
                    opts,
                )
                .ok(),
            );
        }
    };
    let (ours, theirs) = throughputs(case.starts.len(), BATCHES, ours, theirs);
    result(&format!("{}_sweep_queries_per_s", case.name), ours);
    result(&format!("{}_parry_ball_cast_per_s", case.name), theirs);
    result(
        &format!("{}_sweep_ratio_vs_parry", case.name),
        ours / theirs,
    );
}

fn rays(case: &Case, long: bool) {
    let (lo, hi) = case.octree.root_bounds();
    let mut rng = Rng(SEED + 2);
    let n = 200_000;
    let rays: Vec<OurRay> = (0..n)
        .map(|i| {
            let o = case.starts[i % case.starts.len()];
            let d = rng.unit();
            let len = if long {
                (hi - lo).length()
            } else {
                rng.range(0.1, 4.0 * RADII.y)
            };
            OurRay::new(o, d, len)
        })
        .collect();
    let mesh = parry_mesh(&case.pos, &case.idx, DVec3::ONE);
    let (ours, theirs) = throughputs(
        n,
        BATCHES,
        || {
            for r in &rays {
                black_box(case.octree.cast_ray(r));
            }
        },
        || {
            for r in &rays {
                black_box(mesh.cast_ray(
                    &Pose::IDENTITY,
                    &Ray::new(v(r.origin), v(r.dir)),
                    r.max_t,
                    false,
                ));
            }
        },
    );
    let kind = if long { "long" } else { "short" };
    result(&format!("{}_{kind}_rays_per_s", case.name), ours);
    result(&format!("{}_parry_{kind}_rays_per_s", case.name), theirs);
    result(
        &format!("{}_{kind}_ray_ratio_vs_parry", case.name),
        ours / theirs,
    );
}

fn character_moves(case: &Case) {
    let cfg = CharacterConfig::default();
    let scene = CollisionScene::world_only(&case.octree);
    let mut scratch = QueryScratch::default();
    let mut rng = Rng(SEED + 3);
    let walkers = 256;
    let mut states: Vec<CharacterState> = case
        .starts
        .iter()
        .take(walkers)
        .map(|&p| CharacterState::new(p))
        .collect();
    let dirs: Vec<DVec3> = (0..walkers)
        .map(|_| {
            let d = rng.unit();
            DVec3::new(d.x, 0.0, d.z).normalize_or(DVec3::X) * 5.0
        })
        .collect();
    // Settle onto the ground first.
    for _ in 0..120 {
        for s in states.iter_mut() {
            let _ = move_character(&scene, &cfg, s, 1.0 / 60.0, 9.81, &mut scratch);
        }
    }
    let ticks = 60;
    let ours = throughput(walkers * ticks, BATCHES, || {
        for t in 0..ticks {
            for (i, s) in states.iter_mut().enumerate() {
                let d = if (t / 20 + i) % 2 == 0 {
                    dirs[i]
                } else {
                    -dirs[i]
                };
                s.velocity.x = d.x;
                s.velocity.z = d.z;
                black_box(move_character(&scene, &cfg, s, 1.0 / 60.0, 9.81, &mut scratch).ok());
            }
        }
    });
    result(&format!("{}_character_moves_per_s", case.name), ours);
}

fn build_and_memory() {
    let (pos, idx) = procedural_terrain(708, 0.5, [0.0, 0.0], SEED);
    let tris = idx.len();
    let mut stats = None;
    // The build on the machine's cores (a rayon pool, as the server gives it) and alone on this
    // thread, batch by batch in turn; both build the same tree.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");
    let (mut ours, mut alone) = (Duration::MAX, Duration::MAX);
    for _ in 0..BUILD_BATCHES {
        ours = ours.min(best_time(1, || {
            let t = pool.install(|| PhysicsOctree::build(&pos, &idx, OctreeConfig::default()));
            stats = Some(t.expect("valid").stats());
        }));
        alone = alone.min(best_time(1, || {
            black_box(PhysicsOctree::build(&pos, &idx, OctreeConfig::default()).expect("valid"));
        }));
    }
    // Parry gets its native f64 vertices ready-made: the timed part is its build (plus the copy
    // of its input it takes by value, as our build copies its input into its own storage).
    let points: Vec<_> = pos
        .iter()
        .map(|p| v(DVec3::from(p.map(f64::from))))
        .collect();
    let theirs = best_time(BUILD_BATCHES, || {
        black_box(TriMesh::new(points.clone(), idx.to_vec()).expect("valid mesh"));
    });
    let per_million = 1e6 / tris as f64;
    let stats = stats.expect("built");
    result(
        "octree_build_ms_per_million_tris",
        ours.as_secs_f64() * 1e3 * per_million,
    );
    result(
        "octree_build_ms_per_million_tris_1_thread",
        alone.as_secs_f64() * 1e3 * per_million,
    );
    result("octree_build_threads", threads as f64);
    result(
        "parry_trimesh_build_ms_per_million_tris",
        theirs.as_secs_f64() * 1e3 * per_million,
    );
    result(
        "octree_build_ratio_vs_parry",
        theirs.as_secs_f64() / ours.as_secs_f64(),
    );
    result(
        "octree_bytes_per_triangle",
        stats.bytes as f64 / tris as f64,
    );
    result(
        "octree_references_per_triangle",
        stats.references as f64 / tris as f64,
    );
}

fn broadphase() {
    let n = 10_000;
    let mut rng = Rng(SEED + 4);
    let mut boxes: Vec<(DVec3, DVec3)> = (0..n)
        .map(|_| {
            (
                DVec3::new(
                    rng.range(-150.0, 150.0),
                    rng.range(0.0, 10.0),
                    rng.range(-150.0, 150.0),
                ),
                DVec3::new(0.5, 1.0, 0.5),
            )
        })
        .collect();
    let vel: Vec<DVec3> = (0..n).map(|_| rng.unit() * 5.0).collect();
    let mut bp = Broadphase::new();
    let mut pairs = Vec::new();
    let steps = 50;
    let mut found = 0;
    let per_step = best_time(BUILD_BATCHES, || {
        for _ in 0..steps {
            for (b, v) in boxes.iter_mut().zip(&vel) {
                b.0 += *v / 60.0;
            }
            bp.build(&boxes, 2.5, false);
            bp.pairs(&mut pairs);
            found = pairs.len();
        }
    }) / steps as u32;
    let brute = best_time(BUILD_BATCHES, || {
        let mut c = 0usize;
        for i in 0..n {
            for j in i + 1..n {
                c += boxes_touch(boxes[i], boxes[j]) as usize;
            }
        }
        black_box(c);
    });
    result(
        "broadphase_10k_entities_ms_per_step",
        per_step.as_secs_f64() * 1e3,
    );
    result("broadphase_10k_pairs_found", found as f64);
    result("broadphase_all_pairs_ms", brute.as_secs_f64() * 1e3);
    result(
        "broadphase_ratio_vs_all_pairs",
        brute.as_secs_f64() / per_step.as_secs_f64(),
    );
}

fn main() {
    let (tpos, tidx) = procedural_terrain(224, 1.0, [0.0, 0.0], SEED);
    let toctree =
        PhysicsOctree::build(&tpos, &tidx, OctreeConfig::default()).expect("valid terrain");
    let tstarts = sample_starts(&toctree, 20_000, |rng| {
        let x = rng.range(-100.0, 100.0);
        let z = rng.range(-100.0, 100.0);
        DVec3::new(
            x,
            terrain_height(x, z, SEED) + RADII.y + rng.range(0.0, 0.3),
            z,
        )
    });
    let terrain = Case {
        name: "terrain",
        pos: tpos,
        idx: tidx,
        octree: toctree,
        starts: tstarts,
    };

    let map = engine_content::default_map();
    let aoctree = PhysicsOctree::build(
        &map.world.positions,
        &map.world.indices,
        OctreeConfig::default(),
    )
    .expect("valid arena");
    let astarts = {
        let scene = CollisionScene::world_only(&aoctree);
        sample_starts(&aoctree, 20_000, |rng| {
            // Drop a ray from above to find a floor, then stand just above it.
            loop {
                let x = rng.range(-38.0, 38.0);
                let z = rng.range(-38.0, 38.0);
                let top = DVec3::new(x, rng.range(1.0, 9.0), z);
                if let Some(h) = scene.world.cast_ray(&OurRay::new(top, -DVec3::Y, 20.0)) {
                    return h.point + DVec3::new(0.0, RADII.y + rng.range(0.002, 0.3), 0.0);
                }
            }
        })
    };
    let arena = Case {
        name: "arena",
        pos: map.world.positions.clone(),
        idx: map.world.indices.clone(),
        octree: aoctree,
        starts: astarts,
    };
    result("arena_triangles", arena.idx.len() as f64);
    result("terrain_triangles", terrain.idx.len() as f64);

    for case in [&terrain, &arena] {
        sweeps(case);
        rays(case, true);
        rays(case, false);
    }
    character_moves(&arena);
    character_moves(&terrain);
    build_and_memory();
    broadphase();
}
