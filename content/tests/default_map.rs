//! The embedded default arena: it parses, has the contract entities, lights and named features,
//! and its geometry is where the contract says (checked numerically with rays, vertical probes,
//! enclosed volumes and clearances).

mod common;

use common::{V, cast, f64s, heights_at, point_triangle_distance, signed_volume};
use engine_content::{
    DEFAULT_MAP_GLB, DEFAULT_MAP_NAME, EntityKind, LightKind, MapData, default_map,
    default_map_ref, load_map_bytes, load_map_file,
};

fn map() -> &'static MapData {
    default_map_ref()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn ramp_len(angle_deg: f64) -> f64 {
    3.0 / angle_deg.to_radians().tan()
}

/// (name, min, max) of every contract feature.
fn contract_bounds() -> Vec<(String, V, V)> {
    let mut v: Vec<(String, V, V)> = [
        ("floor", [-40.0, -0.5, -40.0], [40.0, 0.0, 40.0]),
        ("wall_north", [-40.0, 0.0, 39.0], [40.0, 6.0, 40.0]),
        ("wall_south", [-40.0, 0.0, -40.0], [40.0, 6.0, -39.0]),
        ("wall_east", [39.0, 0.0, -40.0], [40.0, 6.0, 40.0]),
        ("wall_west", [-40.0, 0.0, -40.0], [-39.0, 6.0, 40.0]),
        ("building_wall_south", [10.0, 0.0, 10.0], [30.0, 8.0, 10.3]),
        ("building_wall_north", [10.0, 0.0, 24.7], [30.0, 8.0, 25.0]),
        ("building_wall_west", [10.0, 0.0, 10.3], [10.3, 8.0, 24.7]),
        ("building_wall_east", [29.7, 0.0, 10.3], [30.0, 8.0, 24.7]),
        ("building_floor2", [10.3, 3.7, 10.3], [29.7, 4.0, 24.7]),
        (
            "roof_sloped",
            [10.0, 8.0, 10.0],
            [30.0, 8.0 + 7.5 * 25f64.to_radians().tan(), 25.0],
        ),
        ("stairs", [12.0, 0.0, 11.0], [16.8, 4.0, 12.5]),
        ("elevator_shaft", [25.8, 0.0, 19.8], [28.2, 8.0, 22.2]),
        ("corner_90", [-30.5, 0.0, 19.5], [-24.0, 3.0, 26.0]),
        ("corridor_narrow", [-0.8, 0.0, 30.0], [0.8, 3.0, 34.0]),
        ("slab_thin", [-5.0, 2.99, -25.0], [5.0, 3.0, -15.0]),
        ("wall_thin", [5.0, 0.0, -10.0], [5.01, 4.0, 0.0]),
    ]
    .into_iter()
    .map(|(n, a, b)| (n.to_owned(), a, b))
    .collect();
    for (name, cx, angle) in [
        ("ramp_15", -30.0, 15.0),
        ("ramp_30", -24.0, 30.0),
        ("ramp_45", -18.0, 45.0),
        ("ramp_60", -12.0, 60.0),
    ] {
        let zt = -30.0 + ramp_len(angle);
        v.push((name.into(), [cx - 1.5, 0.0, -30.0], [cx + 1.5, 3.0, zt]));
        v.push((
            format!("{name}_top"),
            [cx - 1.5, 0.0, zt],
            [cx + 1.5, 3.0, zt + 3.0],
        ));
    }
    for i in 0..6 {
        let x = -10.0 + 4.0 * f64::from(i);
        v.push((
            format!("pillar_{i}"),
            [x - 0.5, 0.0, 4.5],
            [x + 0.5, 6.0, 5.5],
        ));
    }
    let (s, c) = 15f64.to_radians().sin_cos();
    let half_w = 6.0 * s + 0.5 * c;
    v.push((
        "corner_30".into(),
        [-15.0 - half_w, 0.0, 20.0 - 0.5 / s],
        [-15.0 + half_w, 3.0, 20.0 + 6.0 * c],
    ));
    v
}

#[test]
fn default_map_parses_and_matches_the_embedded_bytes() {
    let m = default_map();
    assert_eq!(m.source, DEFAULT_MAP_NAME);
    assert_eq!(&m, map());
    let again = load_map_bytes(DEFAULT_MAP_NAME, DEFAULT_MAP_GLB).expect("embedded map parses");
    assert_eq!(again, m);
    // The committed file on disk is the same map.
    let path =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("../assets/maps/arena.glb");
    let from_file = load_map_file(&path).expect("assets/maps/arena.glb loads");
    assert_eq!(from_file.digest, m.digest);
    assert_eq!(from_file.world, m.world);
    assert_eq!(m.digest_hex().len(), 64);
    assert!(
        m.world.triangle_count() > 500,
        "{} triangles",
        m.world.triangle_count()
    );
    assert!(
        m.world
            .indices
            .iter()
            .flatten()
            .all(|&i| (i as usize) < m.world.positions.len())
    );
    for k in 0..3 {
        assert!(m.bounds.min[k] <= -39.9 || k == 1, "{:?}", m.bounds);
        assert!(m.bounds.max[k] >= 10.0, "{:?}", m.bounds);
    }
}

#[test]
fn entities_match_the_contract() {
    let m = map();
    let spawns: Vec<_> = m
        .entities_of(|k| matches!(k, EntityKind::PlayerSpawn))
        .collect();
    assert!(spawns.len() >= 8, "{} spawns", spawns.len());
    for i in 0..8 {
        assert!(
            m.entity(&format!("spawn_player_{i}")).is_some(),
            "spawn_player_{i}"
        );
    }
    let soldiers: Vec<_> = m.entities_tagged("soldier_spawn").collect();
    assert!(soldiers.len() >= 4);
    for s in &soldiers {
        let EntityKind::SoldierSpawn { waypoints } = &s.kind else {
            unreachable!()
        };
        assert!(waypoints.len() >= 2, "{}", s.name);
        assert!(
            waypoints.iter().all(|w| w[1] == 0.0),
            "{} waypoints on the floor",
            s.name
        );
        assert_eq!(
            s.transform.translation, waypoints[0],
            "{} starts at its first waypoint",
            s.name
        );
    }
    let elevators: Vec<_> = m.entities_tagged("elevator").collect();
    assert_eq!(elevators.len(), 1);
    let e = elevators[0];
    assert_eq!(e.name, "elevator");
    assert_eq!(
        e.kind,
        EntityKind::Elevator {
            floors: vec![0.0, 4.0],
            wait_s: 2.0,
            speed: 2.0,
            door_timeout_s: 3.0
        }
    );
    assert_eq!(e.transform.translation, [27.0, 0.0, 21.0]);
    assert_eq!(e.transform.rotation, [0.0, 0.0, 0.0, 1.0]);
    let mesh = e.mesh.as_ref().expect("elevator mesh");
    let b = mesh.bounds().expect("elevator triangles");
    assert_eq!((b.min, b.max), ([-0.9, -0.2, -0.9], [0.9, 0.0, 0.9]));
    assert_eq!(mesh.triangle_count(), 12);
    assert!(close(
        signed_volume(mesh.triangles()),
        1.8 * 0.2 * 1.8,
        1e-5
    ));

    let triggers: Vec<_> = m.entities_tagged("trigger").collect();
    assert!(triggers.len() >= 3);
    for (name, pos, floor) in [
        ("trigger_elevator_0", [25.2, 1.0, 21.0], 0),
        ("trigger_elevator_1", [25.2, 5.0, 21.0], 1),
    ] {
        let t = m.entity(name).expect(name);
        assert_eq!(t.transform.translation, pos);
        assert_eq!(
            t.kind,
            EntityKind::Trigger {
                half_extents: [0.6, 1.0, 0.8],
                target: Some("elevator".into()),
                action: Some("call".into()),
                floor: Some(floor)
            }
        );
    }
    let centre = m.entity("trigger_arena_centre").expect("centre trigger");
    assert_eq!(centre.transform.translation, [0.0, 1.0, 0.0]);
    assert_eq!(
        centre.kind,
        EntityKind::Trigger {
            half_extents: [2.0, 1.0, 2.0],
            target: None,
            action: None,
            floor: None
        }
    );
    // Entities are not world geometry: nothing static at the elevator's resting box.
    let above = heights_at(&m.world, 27.0, 21.0);
    assert!(
        above.iter().all(|h| *h <= 0.0 + 1e-6 || *h >= 8.0 - 1e-6),
        "{above:?}"
    );
}

#[test]
fn lights_match_the_contract() {
    let m = map();
    let count = |f: fn(&LightKind) -> bool| m.lights.iter().filter(|l| f(&l.kind)).count();
    assert_eq!(count(|k| matches!(k, LightKind::Directional)), 1);
    assert!(count(|k| matches!(k, LightKind::Point)) >= 24);
    assert!(count(|k| matches!(k, LightKind::Spot { .. })) >= 3);
    for l in &m.lights {
        assert!(l.name.starts_with("light_"), "{}", l.name);
        let d = f64s(l.direction);
        assert!(close(
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt(),
            1.0,
            1e-5
        ));
        assert!(l.intensity > 0.0 && l.color.iter().all(|c| (0.0..=1.0).contains(c)));
        match l.kind {
            LightKind::Point => {
                let r = l.range.expect("point lights have a range");
                assert!((6.0..=12.0).contains(&r), "{} range {r}", l.name);
                assert!(m.bounds.contains_point(l.position), "{}", l.name);
            }
            LightKind::Spot {
                inner_cone,
                outer_cone,
            } => {
                assert!(0.0 < inner_cone && inner_cone < outer_cone && outer_cone < 1.58);
                assert!(l.direction[1] < -0.8, "{} points down-ish", l.name);
            }
            LightKind::Directional => {
                assert_eq!(l.name, "light_sun");
                assert!(l.direction[1] < -0.5 && l.direction[0].abs() + l.direction[2].abs() > 0.2);
            }
        }
    }
    // Both building storeys are lit.
    let inside = |lo: f32, hi: f32| {
        m.lights.iter().any(|l| {
            let p = l.position;
            (10.3..29.7).contains(&p[0]) && (10.3..24.7).contains(&p[2]) && (lo..hi).contains(&p[1])
        })
    };
    assert!(inside(0.0, 3.7) && inside(4.0, 8.0));
}

#[test]
fn every_contract_feature_has_the_contract_bounds() {
    let m = map();
    for (name, lo, hi) in contract_bounds() {
        let f = m
            .feature(&name)
            .unwrap_or_else(|| panic!("feature {name} missing"));
        for k in 0..3 {
            let (a, b) = (f64::from(f.bounds.min[k]), f64::from(f.bounds.max[k]));
            assert!(
                close(a, lo[k], 1e-4) && close(b, hi[k], 1e-4),
                "{name} axis {k}: [{a}, {b}] vs [{}, {}]",
                lo[k],
                hi[k]
            );
        }
        assert!(!f.triangles.is_empty(), "{name}");
    }
    let slab = m.feature("slab_thin").expect("slab_thin").bounds;
    assert!(close(f64::from(slab.size()[1]), 0.01, 1e-4));
    let wall = m.feature("wall_thin").expect("wall_thin").bounds;
    assert!(close(f64::from(wall.size()[0]), 0.01, 1e-4));
    // Feature triangle ranges tile the world without overlap, in order.
    let mut next = 0;
    for f in &m.features {
        assert_eq!(f.triangles.start, next, "{}", f.name);
        next = f.triangles.end;
    }
    assert_eq!(next, m.world.triangle_count());
}

#[test]
fn features_are_closed_outward_solids_of_the_right_volume() {
    let m = map();
    let wedge = |a: f64| 0.5 * 3.0 * ramp_len(a) * 3.0;
    let pillar = 3.0 * 0.5 * 0.5 * 6.0;
    let mut expected: Vec<(String, f64)> = vec![
        // Open over the 8 × 8 m pit.
        ("floor".into(), (80.0 * 80.0 - 64.0) * 0.5),
        (
            "pit_walls".into(),
            2.0 * 0.3 * 8.0 * 8.0 + 2.0 * 7.4 * 0.3 * 8.0,
        ),
        ("balcony".into(), 8.0 * 0.2 * 8.0),
        ("wall_north".into(), 80.0 * 6.0),
        (
            "stairs".into(),
            (1..=16).map(|k| 0.3 * 1.5 * 0.25 * f64::from(k)).sum(),
        ),
        ("slab_thin".into(), 10.0 * 10.0 * 0.01),
        ("wall_thin".into(), 0.01 * 10.0 * 4.0),
        ("corridor_narrow".into(), 2.0 * 0.5 * 4.0 * 3.0),
        ("corner_90".into(), 6.5 * 0.5 * 3.0 + 0.5 * 6.0 * 3.0),
        (
            "elevator_shaft".into(),
            2.0 * 2.4 * 0.2 * 8.0 + 0.2 * 2.0 * 8.0 + 2.0 * 0.2 * 2.0 * 1.5,
        ),
        (
            "building_floor2".into(),
            (19.4 * 14.4 - 4.8 * 1.5 - 2.0 * 2.0) * 0.3,
        ),
        (
            "roof_sloped".into(),
            20.0 * 0.5 * 15.0 * 7.5 * 25f64.to_radians().tan(),
        ),
        ("building_wall_south".into(), (20.0 * 8.0 - 2.0 * 2.5) * 0.3),
    ];
    for (name, a) in [
        ("ramp_15", 15.0),
        ("ramp_30", 30.0),
        ("ramp_45", 45.0),
        ("ramp_60", 60.0),
    ] {
        expected.push((name.into(), wedge(a)));
        expected.push((format!("{name}_top"), 27.0));
    }
    for i in 0..6 {
        expected.push((format!("pillar_{i}"), pillar));
    }
    for (name, v) in expected {
        let f = m.feature(&name).expect(&name);
        let got = signed_volume(m.feature_triangles(f));
        assert!(
            close(got, v, v * 2e-4 + 1e-4),
            "{name}: volume {got} vs {v}"
        );
    }
    // Everything static faces outward.
    for f in &m.features {
        assert!(signed_volume(m.feature_triangles(f)) > 0.0, "{}", f.name);
    }
}

#[test]
fn stairs_ramps_and_floors_are_walkable_where_the_contract_says() {
    let m = map();
    let below = |x: f64, z: f64, ceiling: f64| {
        heights_at(&m.world, x, z)
            .into_iter()
            .filter(|h| *h < ceiling)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    for k in 0..16 {
        let x = 12.0 + 0.3 * f64::from(k) + 0.15;
        let top = below(x, 11.75, 7.9);
        assert!(close(top, 0.25 * f64::from(k + 1), 1e-5), "step {k}: {top}");
    }
    // The stairwell is open up to the roof; the upper floor is 4.0 beside it.
    let over_stairs = heights_at(&m.world, 14.0, 11.75);
    assert!(
        over_stairs.iter().all(|h| *h < 3.0 || *h > 7.99),
        "{over_stairs:?}"
    );
    assert!(close(below(17.0, 11.75, 7.9), 4.0, 1e-5));
    let solid = heights_at(&m.world, 20.0, 15.0);
    assert!(
        solid.iter().any(|h| close(*h, 3.7, 1e-5)) && solid.iter().any(|h| close(*h, 4.0, 1e-5))
    );
    // The shaft is open from the floor to the roof over the platform footprint.
    for (x, z) in [(26.15, 20.15), (27.0, 21.0), (27.85, 21.85)] {
        let h = heights_at(&m.world, x, z);
        assert!(
            h.iter().all(|h| *h <= 1e-6 || *h >= 8.0 - 1e-6),
            "shaft at ({x}, {z}): {h:?}"
        );
    }
    for (cx, angle) in [(-30.0, 15.0), (-24.0, 30.0), (-18.0, 45.0), (-12.0, 60.0)] {
        let len = ramp_len(angle);
        for f in [0.1, 0.5, 0.9] {
            let d = f * len;
            let top = below(cx, -30.0 + d, 10.0);
            assert!(
                close(top, d * angle.to_radians().tan(), 1e-4),
                "ramp {angle} at {d}: {top}"
            );
        }
        assert!(
            close(below(cx + 1.4, -30.0 + len + 1.5, 10.0), 3.0, 1e-5),
            "ramp {angle} platform"
        );
    }
    assert!(close(below(0.0, -20.0, 10.0), 3.0, 1e-5), "slab_thin top");
    assert!(
        heights_at(&m.world, 0.0, -20.0)
            .iter()
            .any(|h| close(*h, 2.99, 1e-5))
    );
}

#[test]
fn rays_meet_walls_where_the_contract_says() {
    let m = map();
    let hit = |o: V, d: V| cast(&m.world, o, d).unwrap_or(f64::INFINITY);
    // Through the building door to the inner face of the north wall.
    assert!(close(hit([20.0, 1.2, 5.0], [0.0, 0.0, 1.0]), 19.7, 1e-4));
    // Beside the door the south wall blocks; above the door the lintel does.
    assert!(close(hit([15.0, 1.2, 5.0], [0.0, 0.0, 1.0]), 5.0, 1e-4));
    assert!(close(hit([20.0, 3.0, 5.0], [0.0, 0.0, 1.0]), 5.0, 1e-4));
    // Through the 0.6 m corridor gap to the north wall; beside it the corridor wall.
    assert!(close(hit([0.0, 1.0, 28.0], [0.0, 0.0, 1.0]), 11.0, 1e-4));
    assert!(close(hit([-0.5, 1.0, 28.0], [0.0, 0.0, 1.0]), 2.0, 1e-4));
    assert!(close(hit([0.0, 1.0, 32.0], [1.0, 0.0, 0.0]), 0.3, 1e-4));
    // corner_90 inner faces.
    assert!(close(hit([-27.0, 1.0, 23.0], [0.0, 0.0, -1.0]), 3.0, 1e-4));
    assert!(close(hit([-27.0, 1.0, 23.0], [-1.0, 0.0, 0.0]), 3.0, 1e-4));
    // corner_30 inner faces at 15° either side of +z from the apex (-15, 20).
    let off = 3.0 * 15f64.to_radians().tan();
    assert!(close(hit([-15.0, 1.0, 23.0], [1.0, 0.0, 0.0]), off, 1e-4));
    assert!(close(hit([-15.0, 1.0, 23.0], [-1.0, 0.0, 0.0]), off, 1e-4));
    // wall_thin is hit from both sides.
    assert!(close(hit([3.0, 1.0, -5.0], [1.0, 0.0, 0.0]), 2.0, 1e-4));
    assert!(close(hit([7.0, 1.0, -5.0], [-1.0, 0.0, 0.0]), 1.99, 1e-4));
    // Shaft: open on the west at both storeys, closed between them.
    assert!(close(hit([24.0, 1.0, 21.0], [1.0, 0.0, 0.0]), 4.0, 1e-4));
    assert!(close(hit([24.0, 5.0, 21.0], [1.0, 0.0, 0.0]), 4.0, 1e-4));
    assert!(close(hit([24.0, 3.0, 21.0], [1.0, 0.0, 0.0]), 1.8, 1e-4));
}

/// Distance from the vertical segment y∈[0.1, height] at (x, z) to static geometry that is not
/// floor-level (sampled every 0.1 m).
fn clearance(m: &MapData, x: f64, z: f64, height: f64, reach: f64) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..m.world.triangle_count() {
        let t = common::tri(&m.world, i);
        if t.iter().all(|p| p[1] <= 1e-6) {
            continue;
        }
        let near = t.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min) <= x + reach
            && t.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max) >= x - reach
            && t.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min) <= z + reach
            && t.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max) >= z - reach;
        if !near {
            continue;
        }
        let mut y = 0.1;
        while y <= height + 1e-9 {
            best = best.min(point_triangle_distance([x, y, z], t));
            y += 0.1;
        }
    }
    best
}

#[test]
fn spawns_are_clear_and_face_the_centre() {
    let m = map();
    for s in m.entities_of(|k| matches!(k, EntityKind::PlayerSpawn)) {
        let p = f64s(s.transform.translation);
        assert_eq!(p[1], 0.0, "{} feet on the floor", s.name);
        let c = clearance(m, p[0], p[2], 1.8, 2.0);
        assert!(c >= 1.5, "{} only {c} m clear", s.name);
        let h = heights_at(&m.world, p[0], p[2]);
        assert!(h.iter().any(|h| h.abs() < 1e-6), "{} has floor", s.name);
        assert!(
            h.iter().all(|h| *h <= 1e-6 || *h > 2.5),
            "{} headroom {h:?}",
            s.name
        );
        let f = s.transform.forward();
        let to_centre = [0.0 - p[0], 0.0, -5.0 - p[2]];
        let n = (to_centre[0] * to_centre[0] + to_centre[2] * to_centre[2]).sqrt();
        let cos = (f64::from(f[0]) * to_centre[0] + f64::from(f[2]) * to_centre[2]) / n;
        assert!(
            cos > 0.999 && f[1].abs() < 1e-6,
            "{} faces the centre ({cos})",
            s.name
        );
    }
}

#[test]
fn soldier_patrols_cross_only_open_floor() {
    let m = map();
    for s in m.entities_tagged("soldier_spawn") {
        let EntityKind::SoldierSpawn { waypoints } = &s.kind else {
            unreachable!()
        };
        for (i, a) in waypoints.iter().enumerate() {
            let b = waypoints[(i + 1) % waypoints.len()];
            let (a, b) = (f64s(*a), f64s(b));
            let len = ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
            let steps = (len / 0.5).ceil() as u32;
            for k in 0..=steps {
                let t = f64::from(k) / f64::from(steps);
                let (x, z) = (a[0] + (b[0] - a[0]) * t, a[2] + (b[2] - a[2]) * t);
                let c = clearance(m, x, z, 1.8, 1.0);
                assert!(
                    c >= 0.75,
                    "{} leg {i} at ({x:.2}, {z:.2}): {c} m clear",
                    s.name
                );
                assert!(heights_at(&m.world, x, z).iter().any(|h| h.abs() < 1e-6));
            }
        }
    }
}

#[test]
fn models_parse_with_the_advertised_sizes() {
    let dir =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("../assets/models");
    for (file, height) in [
        ("player.glb", 1.8),
        ("projectile.glb", 0.07 * 60f64.to_radians().sin()),
        ("elevator_platform.glb", 0.2),
    ] {
        let m = load_map_file(&dir.join(file)).expect(file);
        let b = m.world.bounds().expect("triangles");
        assert!(
            close(f64::from(b.size()[1]), height, 1e-5),
            "{file}: {:?}",
            b
        );
        assert!(
            signed_volume(m.world.triangles()) > 0.0,
            "{file} faces outward"
        );
    }
    let player = load_map_file(&dir.join("player.glb")).expect("player");
    assert_eq!(
        player.world.bounds().expect("player").min[1],
        0.0,
        "feet at y = 0"
    );
    let proj = load_map_file(&dir.join("projectile.glb")).expect("projectile");
    assert!(close(
        f64::from(proj.world.bounds().expect("p").size()[2]),
        0.3,
        1e-5
    ));
}

#[test]
fn map_data_round_trips_through_serde() {
    let m = map();
    let text = serde_json::to_string(m).expect("serialise");
    let back: MapData = serde_json::from_str(&text).expect("deserialise");
    assert_eq!(&back, m);
}

#[test]
fn the_arenas_kill_height_is_ten_metres_under_its_lowest_geometry() {
    let m = map();
    assert_eq!(
        m.kill_height, None,
        "the arena sets none: the default applies"
    );
    // The bottom of the pit's walls, 8 m under the floor; the pit is open below.
    assert_eq!(m.world.bounds().expect("geometry").min[1], -8.0);
    assert_eq!(m.kill_height(), -18.0);
}
