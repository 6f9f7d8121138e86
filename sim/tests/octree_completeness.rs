//! The physics octree's `get_tris` must return every triangle overlapping the query box (checked
//! against brute force with an exact f64 triangle–box test), never twice.

mod common;

use common::{Mesh, Rng, tri_overlaps_box};
use glam::DVec3;

fn check_completeness(mesh: &Mesh, n: usize, seed: u64) {
    let (lo, hi) = mesh.bounds();
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    let mut nonempty = 0;
    // Bucket triangles by a coarse grid so the brute force stays affordable.
    for _ in 0..n {
        let c = rng.point_in(lo, hi);
        let h = DVec3::new(
            rng.range(0.01, 3.0),
            rng.range(0.01, 3.0),
            rng.range(0.01, 3.0),
        );
        let (qlo, qhi) = (c - h, c + h);
        out.clear();
        mesh.octree.get_tris(qlo, qhi, &mut out);
        let mut sorted = out.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(
            sorted.len(),
            out.len(),
            "{}: duplicates returned",
            mesh.name
        );
        let want: Vec<u32> = (0..mesh.indices.len())
            .filter(|&i| tri_overlaps_box(mesh.tri(i), qlo, qhi))
            .map(|i| i as u32)
            .collect();
        if !want.is_empty() {
            nonempty += 1;
        }
        for w in &want {
            assert!(
                sorted.binary_search(w).is_ok(),
                "{}: triangle {w} overlaps box {qlo:?}..{qhi:?} but was not returned",
                mesh.name
            );
        }
    }
    assert!(
        nonempty > n / 10,
        "{}: only {nonempty} boxes touched anything",
        mesh.name
    );
}

#[test]
fn get_tris_is_complete_on_the_arena() {
    check_completeness(&common::arena(), 10_000, 10);
}

#[test]
fn get_tris_is_complete_on_a_terrain() {
    // The brute force is O(triangles) per box: use a 20k-triangle terrain for 10k boxes.
    let (p, i) = engine_sim::physics::terrain::procedural_terrain(100, 1.0, [0.0, 0.0], 5);
    check_completeness(&Mesh::new("terrain-20k", p, i), 10_000, 11);
}

#[test]
fn degenerate_and_duplicate_triangles_do_not_break_queries() {
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [2.0, 0.0, 0.0],
    ];
    // A real triangle, its duplicate, a zero-area sliver and a point triangle.
    let indices = vec![[0, 2, 1], [0, 2, 1], [0, 1, 3], [2, 2, 2]];
    let mesh = Mesh::new("degenerate", positions, indices);
    let mut out = Vec::new();
    mesh.octree
        .get_tris(DVec3::splat(-1.0), DVec3::splat(3.0), &mut out);
    assert_eq!(out, vec![0, 1, 2, 3]);
    let hit = mesh
        .octree
        .cast_ray(&engine_sim::physics::triangle::Ray::new(
            DVec3::new(0.2, 1.0, 0.2),
            -DVec3::Y,
            10.0,
        ))
        .unwrap();
    assert_eq!(hit.triangle, 0, "ties go to the lowest index");
    let scene = engine_sim::physics::collision_scene::CollisionScene::world_only(&mesh.octree);
    let mut scratch = Default::default();
    let c = scene
        .sweep(
            DVec3::new(0.3, 1.0, 0.3),
            DVec3::splat(0.5),
            DVec3::new(0.0, -1.0, 0.0),
            &mut scratch,
        )
        .unwrap();
    assert!((c.hit.t - 0.5).abs() < 1e-9, "{c:?}");
}
