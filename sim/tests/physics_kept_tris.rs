//! A character's move keeps the world triangles around it for its next moves (`MoveTris`),
//! and what a move does must never depend on that list: bodies moved with their own kept
//! lists, with a fresh scratch for every move, and with one scratch passed from body to body
//! (each move starting from the list another body left) end every tick bit for bit the same.
//! The bodies start anywhere, embedded in walls and floors included, so depenetration pushes
//! them far, across the box their move's list holds.

mod common;

use common::{Mesh, Rng};
use engine_sim::physics::character::{CharacterConfig, CharacterState, move_character};
use engine_sim::physics::collision_scene::{CollisionScene, MoveTris, QueryScratch};
use glam::DVec3;

const BODIES: usize = 24;
const TICKS: usize = 240;

/// Triangles at random in a box, of every size, half of them long slivers, either winding:
/// thin walls, overhangs and wedges that are nothing like a level.
fn soup() -> Mesh {
    let mut rng = Rng::new(77);
    let (lo, hi) = (DVec3::new(-12.0, -2.0, -12.0), DVec3::new(12.0, 6.0, 12.0));
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    for k in 0..1500u32 {
        let centre = rng.point_in(lo, hi);
        let size = rng.range(0.05, 3.0);
        let corners: [DVec3; 3] = if k % 2 == 0 {
            std::array::from_fn(|_| centre + rng.unit_vector() * size)
        } else {
            // A sliver: long and a few centimetres wide, across the box diagonally, so its
            // bounds reach far beyond where it is.
            let along = rng.unit_vector() * 4.0 * size;
            let side = rng.unit_vector() * 0.03;
            [centre - along, centre + along, centre + side]
        };
        positions.extend(corners.map(|c| c.as_vec3().to_array()));
        indices.push([3 * k, 3 * k + 1, 3 * k + 2]);
    }
    // A floor under it all, so the bodies have somewhere to land.
    let n = positions.len() as u32;
    positions.extend([
        [-14.0, -2.5, -14.0],
        [14.0, -2.5, -14.0],
        [14.0, -2.5, 14.0],
        [-14.0, -2.5, 14.0],
    ]);
    indices.extend([[n, n + 2, n + 1], [n, n + 3, n + 2]]);
    Mesh::new("soup", positions, indices)
}

/// Thin diagonal walls closer together than a body is wide, either winding, over a floor: a
/// body embedded between them is pushed from one into the next, far from where it started.
fn comb() -> Mesh {
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    let mut quad = |q: [[f32; 3]; 4], flip: bool| {
        let i = positions.len() as u32;
        positions.extend(q);
        if flip {
            indices.extend([[i, i + 2, i + 1], [i, i + 3, i + 2]]);
        } else {
            indices.extend([[i, i + 1, i + 2], [i, i + 2, i + 3]]);
        }
    };
    // The walls run diagonally, so each one's bounds take in its neighbours: a list that
    // holds a box also holds walls well outside it.
    let at = |u: f32, v: f32, y: f32| {
        let h = std::f32::consts::FRAC_1_SQRT_2;
        [(u - v) * h, y, (u + v) * h]
    };
    for k in 0..24 {
        let u = -6.0 + 0.5 * k as f32;
        // Each wall a little taller than the last and shifted along, so their ends differ.
        let (v0, v1, top) = (
            -6.0 + 0.1 * k as f32,
            6.0 - 0.07 * k as f32,
            1.0 + 0.1 * k as f32,
        );
        quad(
            [
                at(u, v0, 0.0),
                at(u, v1, 0.0),
                at(u, v1, top),
                at(u, v0, top),
            ],
            k % 2 == 0,
        );
    }
    quad(
        [
            [-8.0, 0.0, -8.0],
            [-8.0, 0.0, 8.0],
            [8.0, 0.0, 8.0],
            [8.0, 0.0, -8.0],
        ],
        false,
    );
    Mesh::new("comb", positions, indices)
}

/// How each body's scratch space is kept from one move to the next.
#[derive(Clone, Copy, Debug)]
enum Keep {
    /// Each body its own scratch, so its moves reuse its own kept list.
    Own,
    /// A new scratch for every move, with no margin: every move walks its own box.
    Fresh,
    /// One scratch for everyone, with a 3 m margin: each move starts from the list the
    /// previous body left, and lists many triangles outside its box.
    Shared,
}

/// Every body's state after each tick: `BODIES` bodies starting on random triangles (embedded
/// in them), with a wish velocity that changes every 30 ticks.
fn run(mesh: &Mesh, keep: Keep) -> Vec<Vec<CharacterState>> {
    let scene = CollisionScene::world_only(&mesh.octree);
    let cfg = CharacterConfig::default();
    let (lo, hi) = mesh.bounds();
    let mut rng = Rng::new(5);
    let place = |rng: &mut Rng| {
        // On a triangle, within half a metre of its centre: embedded in the floor or a wall.
        let t = mesh.tri((rng.f64() * mesh.indices.len() as f64) as usize % mesh.indices.len());
        let centre = (t[0] + t[1] + t[2]) / 3.0;
        CharacterState::new(centre + rng.unit_vector() * rng.range(0.0, 0.5))
    };
    let mut bodies: Vec<CharacterState> = (0..BODIES).map(|_| place(&mut rng)).collect();
    let mut own: Vec<QueryScratch> = vec![QueryScratch::default(); BODIES];
    let scratch_with = |margin| {
        let mut s = QueryScratch::default();
        s.carry = MoveTris::with_margin(margin);
        s
    };
    let mut shared = scratch_with(3.0);
    let mut ticks = Vec::new();
    for t in 0..TICKS {
        for (b, state) in bodies.iter_mut().enumerate() {
            if t % 30 == 0 {
                let dir = rng.unit_vector();
                let speed = rng.range(0.0, 9.0);
                state.velocity.x = dir.x * speed;
                state.velocity.z = dir.z * speed;
            }
            let mut fresh = scratch_with(0.0);
            let scratch = match keep {
                Keep::Own => &mut own[b],
                Keep::Fresh => &mut fresh,
                Keep::Shared => &mut shared,
            };
            // A body that fell out of the mesh's bounds, or every 60 ticks one of them, is put
            // back onto a triangle.
            if !(state.position.cmpge(lo - 20.0).all() && state.position.cmple(hi + 20.0).all())
                || (t % 60 == 59 && b % 4 == t / 60 % 4)
            {
                *state = place(&mut rng);
            }
            move_character(&scene, &cfg, state, 1.0 / 60.0, 9.81, scratch).expect("valid move");
        }
        ticks.push(bodies.clone());
    }
    ticks
}

/// The bits of what a move changes.
fn bits(s: &CharacterState) -> ([u64; 3], [u64; 3], bool) {
    (
        s.position.to_array().map(f64::to_bits),
        s.velocity.to_array().map(f64::to_bits),
        s.grounded,
    )
}

fn same_moves(mesh: &Mesh) {
    let own = run(mesh, Keep::Own);
    for keep in [Keep::Fresh, Keep::Shared] {
        let other = run(mesh, keep);
        for (t, (a, b)) in own.iter().zip(&other).enumerate() {
            for (k, (a, b)) in a.iter().zip(b).enumerate() {
                assert_eq!(
                    bits(a),
                    bits(b),
                    "{}: body {k} at tick {t} differs with {keep:?} scratch: {a:?} / {b:?}",
                    mesh.name
                );
            }
        }
    }
    // The bodies really moved, and some stand on something (the runs are not trivially equal).
    let last = own.last().expect("ticks");
    let first = &own[0];
    let moved = last
        .iter()
        .zip(first)
        .filter(|(a, b)| (a.position - b.position).length() > 1.0)
        .count();
    let grounded = last.iter().filter(|s| s.grounded).count();
    assert!(moved > BODIES / 2, "{}: {moved} bodies moved", mesh.name);
    assert!(grounded > 0, "{}: nobody on the ground", mesh.name);
}

#[test]
fn moves_do_not_depend_on_the_kept_triangles_in_the_arena() {
    same_moves(&common::arena());
}

#[test]
fn moves_do_not_depend_on_the_kept_triangles_on_a_triangle_soup() {
    same_moves(&soup());
}

#[test]
fn moves_do_not_depend_on_the_kept_triangles_between_close_thin_walls() {
    same_moves(&comb());
}

#[test]
fn moves_do_not_depend_on_the_kept_triangles_on_the_terrain() {
    same_moves(&common::terrain());
}
