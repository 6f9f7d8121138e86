//! Character and prop models: `player.glb` (low-poly humanoid, 1.8 m, feet at the origin,
//! facing +Z), `projectile.glb` (0.3 m tracer along +Z), `elevator_platform.glb` (the same
//! 1.8 × 0.2 × 1.8 box as the arena's elevator, top at y = 0), and the map entities' looks,
//! drawn at their marker: `jump_pad.glb` (a 1.6 m glowing disc on the floor), `teleporter.glb`
//! (a 2 m ring of glowing segments on the floor) and the pickups, centred on the marker
//! (`pickup_health.glb` a cross, `pickup_ammo.glb` a box of rounds, `pickup_armour.glb` a
//! breastplate).

use anyhow::Result;

use super::glb::{GltfBuilder, NodeSpec};
use super::materials::{GLOW, METAL, MaterialDef, PANEL_EMISSIVE, SUIT, add_materials};
use super::math::{V3, deg, sin_cos};
use super::mesh::Mesh;

/// Models use a finer UV scale than the map: one texture repeat per metre.
const MODEL_UV_METRES: f64 = 1.0;

/// Player height in metres.
pub const PLAYER_HEIGHT: f64 = 1.8;

pub fn player_mesh() -> Mesh {
    let mut m = Mesh::new(MODEL_UV_METRES);
    let parts: [(V3, V3); 8] = [
        ([-0.2, 0.0, -0.1], [-0.03, 0.85, 0.1]),    // left leg
        ([0.03, 0.0, -0.1], [0.2, 0.85, 0.1]),      // right leg
        ([-0.25, 0.85, -0.13], [0.25, 1.45, 0.13]), // torso
        ([-0.37, 0.8, -0.07], [-0.26, 1.42, 0.07]), // left arm
        ([0.26, 0.8, -0.07], [0.37, 1.42, 0.07]),   // right arm
        ([-0.06, 1.45, -0.06], [0.06, 1.52, 0.06]), // neck
        ([-0.12, 1.52, -0.12], [0.12, PLAYER_HEIGHT, 0.13]), // head
        ([-0.09, 1.62, 0.13], [0.09, 1.7, 0.15]),   // visor, on the facing (+Z) side
    ];
    for (lo, hi) in parts {
        m.cuboid(lo, hi);
    }
    m
}

pub fn projectile_mesh() -> Mesh {
    let mut m = Mesh::new(MODEL_UV_METRES);
    let ring = |z: f64| -> Vec<V3> {
        (0..6)
            .map(|k| {
                let (s, c) = sin_cos(deg(60.0 * f64::from(k)));
                [0.035 * c, 0.035 * s, z]
            })
            .collect()
    };
    let (back, front) = (ring(-0.1), ring(0.08));
    let (tail, tip) = ([0.0, 0.0, -0.15], [0.0, 0.0, 0.15]);
    let mut faces: Vec<Vec<V3>> = Vec::new();
    for k in 0..6 {
        let n = (k + 1) % 6;
        faces.push(vec![back[k], back[n], front[n], front[k]]);
        faces.push(vec![front[k], front[n], tip]);
        faces.push(vec![back[k], back[n], tail]);
    }
    m.convex_solid(&faces);
    m
}

pub fn platform_mesh() -> Mesh {
    let mut m = Mesh::new(MODEL_UV_METRES);
    m.cuboid([-0.9, -0.2, -0.9], [0.9, 0.0, 0.9]);
    m
}

/// A regular octagon of radius `r` (corners), counter-clockwise seen from above.
fn octagon(r: f64) -> Vec<[f64; 2]> {
    (0..8)
        .map(|k| {
            let (s, c) = sin_cos(deg(45.0 * f64::from(k) + 22.5));
            [r * c, -r * s]
        })
        .collect()
}

pub fn jump_pad_mesh() -> Mesh {
    let mut m = Mesh::new(MODEL_UV_METRES);
    m.prism(&octagon(0.8), 0.0, 0.08);
    m
}

pub fn teleporter_mesh() -> Mesh {
    let mut m = Mesh::new(MODEL_UV_METRES);
    for k in 0..8 {
        let (s, c) = sin_cos(deg(45.0 * f64::from(k)));
        let (x, z) = (0.9 * c, 0.9 * s);
        m.cuboid([x - 0.15, 0.0, z - 0.15], [x + 0.15, 0.12, z + 0.15]);
    }
    m
}

pub fn pickup_health_mesh() -> Mesh {
    let mut m = Mesh::new(MODEL_UV_METRES);
    m.cuboid([-0.25, -0.08, -0.08], [0.25, 0.08, 0.08]);
    m.cuboid([-0.08, -0.25, -0.08], [0.08, -0.08, 0.08]);
    m.cuboid([-0.08, 0.08, -0.08], [0.08, 0.25, 0.08]);
    m
}

pub fn pickup_ammo_mesh() -> Mesh {
    let mut m = Mesh::new(MODEL_UV_METRES);
    m.cuboid([-0.2, -0.15, -0.15], [0.2, 0.15, 0.15]);
    m
}

pub fn pickup_armour_mesh() -> Mesh {
    let mut m = Mesh::new(MODEL_UV_METRES);
    m.cuboid([-0.25, -0.3, -0.08], [0.25, 0.2, 0.08]);
    m.cuboid([-0.25, 0.2, -0.08], [-0.1, 0.3, 0.08]);
    m.cuboid([0.1, 0.2, -0.08], [0.25, 0.3, 0.08]);
    m
}

fn model(name: &str, mesh: &Mesh, material: MaterialDef) -> Result<Vec<u8>> {
    let mut b = GltfBuilder::new();
    let (mats, _) = add_materials(&mut b, &[material])?;
    let mesh = b.mesh(name, &[(mesh, mats[0])]);
    let n = b.node(NodeSpec {
        name: name.to_owned(),
        mesh: Some(mesh),
        ..NodeSpec::default()
    });
    b.root(n);
    Ok(b.finish(name))
}

/// (file stem, GLB bytes) of every model.
pub fn build() -> Result<Vec<(&'static str, Vec<u8>)>> {
    Ok(vec![
        ("player", model("player", &player_mesh(), SUIT)?),
        ("projectile", model("projectile", &projectile_mesh(), GLOW)?),
        (
            "elevator_platform",
            model("elevator_platform", &platform_mesh(), METAL)?,
        ),
        ("jump_pad", model("jump_pad", &jump_pad_mesh(), GLOW)?),
        (
            "teleporter",
            model("teleporter", &teleporter_mesh(), PANEL_EMISSIVE)?,
        ),
        (
            "pickup_health",
            model("pickup_health", &pickup_health_mesh(), GLOW)?,
        ),
        (
            "pickup_ammo",
            model("pickup_ammo", &pickup_ammo_mesh(), METAL)?,
        ),
        (
            "pickup_armour",
            model("pickup_armour", &pickup_armour_mesh(), PANEL_EMISSIVE)?,
        ),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assets::mesh::assert_consistent;

    #[test]
    fn models_have_the_advertised_sizes() {
        let (lo, hi) = player_mesh().bounds().expect("player");
        assert_eq!((lo[1], hi[1]), (0.0, 1.8));
        assert!(hi[2] > -lo[2], "the visor marks the +Z front");
        let (lo, hi) = projectile_mesh().bounds().expect("projectile");
        assert!((hi[2] - lo[2] - 0.3).abs() < 1e-6);
        let (lo, hi) = platform_mesh().bounds().expect("platform");
        assert_eq!((lo, hi), ([-0.9, -0.2, -0.9], [0.9, 0.0, 0.9]));
        let (lo, hi) = jump_pad_mesh().bounds().expect("pad");
        // An octagon 0.8 m to its corners: 1.48 m across its flats.
        let flats = 1.6 * deg(22.5).cos();
        assert!(lo[1] == 0.0 && hi[1] < 0.1 && (f64::from(hi[0] - lo[0]) - flats).abs() < 1e-3);
        for m in [
            player_mesh(),
            projectile_mesh(),
            platform_mesh(),
            jump_pad_mesh(),
            teleporter_mesh(),
            pickup_health_mesh(),
            pickup_ammo_mesh(),
            pickup_armour_mesh(),
        ] {
            assert_consistent(&m);
            assert!(m.signed_volume() > 0.0);
        }
    }
}
