//! Cross-checks the swept-ellipsoid and ray queries against parry3d-f64 on the default arena and
//! the ~100k-triangle procedural terrain: an ellipsoid sweep must equal a unit-ball sweep against
//! the mesh scaled by 1/radii, and rays must find the same nearest hit.

mod common;

use common::{Mesh, Rng, oracle};
use engine_sim::physics::collision_scene::{CollisionScene, QueryScratch};
use engine_sim::physics::terrain::terrain_height;
use engine_sim::physics::triangle::Ray;
use glam::DVec3;

const RADII: [DVec3; 3] = [
    DVec3::new(0.4, 0.9, 0.4),
    DVec3::new(0.5, 0.5, 0.5),
    DVec3::new(1.1, 0.35, 0.7),
];

#[derive(Default, Debug)]
struct Tally {
    sweeps: usize,
    hits: usize,
    skipped_embedded: usize,
    disagreements: usize,
    worst_early: f64,
    worst_distance_error: f64,
}

/// Runs `n` sweeps whose start points come from `start`, checking every invariant against parry.
fn check_sweeps(
    mesh: &Mesh,
    n: usize,
    seed: u64,
    start: impl Fn(&mut Rng, DVec3) -> DVec3,
) -> Tally {
    let scene = CollisionScene::world_only(&mesh.octree);
    let mut scratch = QueryScratch::default();
    let mut rng = Rng::new(seed);
    let mut tally = Tally::default();
    for (k, radii) in RADII.iter().copied().enumerate() {
        let parry_mesh = oracle::scaled_trimesh(mesh, radii);
        let count = if k == 0 { n / 2 } else { n / 4 };
        let mut done = 0;
        while done < count {
            let centre = start(&mut rng, radii);
            if scene.clearance(centre, radii, &mut scratch) < 1.0 + 1e-9 {
                tally.skipped_embedded += 1;
                continue;
            }
            let mut dir = rng.unit_vector();
            if rng.f64() < 0.5 {
                dir.y = -dir.y.abs();
            }
            let disp = dir * rng.range(0.01, 3.0);
            done += 1;
            tally.sweeps += 1;
            let ours = scene.sweep(centre, radii, disp, &mut scratch);
            let theirs = oracle::ball_toi(&parry_mesh, centre / radii, disp / radii);
            match (ours, theirs) {
                (Some(c), Some(t_parry)) => {
                    tally.hits += 1;
                    assert!(!c.hit.embedded, "{}: start was checked clear", mesh.name);
                    let early = t_parry - c.hit.t;
                    tally.worst_early = tally.worst_early.max(early);
                    assert!(
                        c.hit.t >= t_parry - 1e-4,
                        "{}: our toi {} is earlier than parry's {} (centre {centre:?}, disp {disp:?}, radii {radii:?})",
                        mesh.name,
                        c.hit.t,
                        t_parry
                    );
                    // A late hit is a tunnel: passing through the first surface and touching one
                    // behind it would still show the contact distance of 1 checked below.
                    assert!(
                        c.hit.t <= t_parry + 1e-4,
                        "{}: our toi {} is later than parry's {} (centre {centre:?}, disp {disp:?}, radii {radii:?})",
                        mesh.name,
                        c.hit.t,
                        t_parry
                    );
                    let at = centre + disp * c.hit.t;
                    let d = scene.clearance(at, radii, &mut scratch);
                    tally.worst_distance_error = tally.worst_distance_error.max((d - 1.0).abs());
                    assert!(
                        (d - 1.0).abs() <= 1e-4,
                        "{}: e-space distance at our contact is {d} (centre {centre:?}, disp {disp:?}, radii {radii:?})",
                        mesh.name
                    );
                }
                (None, None) => {}
                (ours, theirs) => {
                    tally.disagreements += 1;
                    // Only grazing contacts may disagree: the path comes within 1e-3 of touching.
                    let t = theirs.or(ours.map(|c| c.hit.t)).unwrap_or(1.0);
                    let d = scene.clearance(centre + disp * t, radii, &mut scratch);
                    assert!(
                        (d - 1.0).abs() < 1e-3,
                        "{}: non-grazing disagreement ours={ours:?} parry={theirs:?} distance {d} (centre {centre:?}, disp {disp:?}, radii {radii:?})",
                        mesh.name
                    );
                }
            }
        }
    }
    tally
}

fn check_rays(mesh: &Mesh, n: usize, seed: u64, origin: impl Fn(&mut Rng) -> DVec3) {
    let parry_mesh = oracle::trimesh(mesh);
    let mut rng = Rng::new(seed);
    let mut hits = 0;
    for _ in 0..n {
        let o = origin(&mut rng);
        let dir = rng.unit_vector();
        let max_t = if rng.f64() < 0.5 {
            500.0
        } else {
            rng.range(0.1, 4.0)
        };
        let ours = mesh.octree.cast_ray(&Ray::new(o, dir, max_t)).map(|h| h.t);
        let theirs = oracle::ray_toi(&parry_mesh, o, dir, max_t);
        match (ours, theirs) {
            (Some(a), Some(b)) => {
                hits += 1;
                assert!(
                    (a - b).abs() <= 1e-5 * b.max(1e-3),
                    "{}: ray t {a} vs parry {b} (o {o:?}, dir {dir:?})",
                    mesh.name
                );
            }
            (None, None) => {}
            other => panic!(
                "{}: ray hit/miss differs {other:?} (o {o:?}, dir {dir:?}, max_t {max_t})",
                mesh.name
            ),
        }
    }
    assert!(
        hits > n / 5,
        "{}: only {hits} of {n} rays hit: the test would prove little",
        mesh.name
    );
}

#[test]
fn sweeps_match_parry_on_the_arena() {
    let mesh = common::arena();
    let (lo, hi) = mesh.bounds();
    let tally = check_sweeps(&mesh, 10_000, 1, |rng, r| {
        rng.point_in(
            DVec3::new(lo.x + 1.0, r.y, lo.z + 1.0),
            DVec3::new(hi.x - 1.0, 9.0, hi.z - 1.0),
        )
    });
    eprintln!("arena sweeps: {tally:?}");
    assert!(tally.hits > tally.sweeps / 10, "{tally:?}");
    assert!(
        tally.disagreements as f64 <= 1e-4 * tally.sweeps as f64,
        "{tally:?}"
    );
}

#[test]
fn sweeps_match_parry_on_the_terrain() {
    let mesh = common::terrain();
    let tally = check_sweeps(&mesh, 10_000, 2, |rng, r| {
        let x = rng.range(-100.0, 100.0);
        let z = rng.range(-100.0, 100.0);
        DVec3::new(x, terrain_height(x, z, 11) + r.y + rng.range(-0.3, 1.5), z)
    });
    eprintln!("terrain sweeps: {tally:?}");
    assert!(tally.hits > tally.sweeps / 5, "{tally:?}");
    assert!(
        tally.disagreements as f64 <= 1e-4 * tally.sweeps as f64,
        "{tally:?}"
    );
}

#[test]
fn rays_match_parry_on_the_arena() {
    let mesh = common::arena();
    let (lo, hi) = mesh.bounds();
    check_rays(&mesh, 10_000, 3, |rng| rng.point_in(lo, hi));
}

#[test]
fn rays_match_parry_on_the_terrain() {
    let mesh = common::terrain();
    check_rays(&mesh, 10_000, 4, |rng| {
        let x = rng.range(-110.0, 110.0);
        let z = rng.range(-110.0, 110.0);
        DVec3::new(x, terrain_height(x, z, 11) + rng.range(0.01, 20.0), z)
    });
}

#[test]
fn axis_aligned_rays_along_octree_cell_planes_match_parry() {
    // Rays lying exactly in node split planes are the degenerate case of the slab tests
    // (0 · ∞); they must still find the same hit as parry.
    for mesh in [common::arena(), common::terrain()] {
        let parry_mesh = oracle::trimesh(&mesh);
        let (lo, hi) = mesh.octree.root_bounds();
        let size = hi.x - lo.x;
        let (mlo, mhi) = mesh.bounds();
        let mut hits = 0;
        for level in 1..6 {
            let cells = 1u32 << level;
            for i in 1..cells {
                for j in 1..cells {
                    let x = lo.x + size * i as f64 / cells as f64;
                    let z = lo.z + size * j as f64 / cells as f64;
                    if x <= mlo.x || x >= mhi.x || z <= mlo.z || z >= mhi.z {
                        continue;
                    }
                    for (o, dir) in [
                        (DVec3::new(x, mhi.y + 1.0, z), -DVec3::Y),
                        (
                            DVec3::new(mlo.x - 1.0, lo.y + size * i as f64 / cells as f64, z),
                            DVec3::X,
                        ),
                    ] {
                        let ours = mesh.octree.cast_ray(&Ray::new(o, dir, 1e4)).map(|h| h.t);
                        let theirs = oracle::ray_toi(&parry_mesh, o, dir, 1e4);
                        match (ours, theirs) {
                            (Some(a), Some(b)) => {
                                hits += 1;
                                assert!(
                                    (a - b).abs() <= 1e-5 * b.max(1e-3),
                                    "{}: {a} vs {b} from {o:?} along {dir:?}",
                                    mesh.name
                                );
                            }
                            (None, None) => {}
                            other => panic!("{}: {other:?} from {o:?} along {dir:?}", mesh.name),
                        }
                    }
                }
            }
        }
        assert!(hits > 100, "{}: {hits}", mesh.name);
    }
}
