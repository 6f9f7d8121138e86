//! Character and prop models: `player.glb` (low-poly humanoid, 1.8 m, feet at the origin,
//! facing +Z, rigidly skinned to a 7-joint rig with six keyframe animations), `projectile.glb`
//! (0.3 m tracer along +Z), `elevator_platform.glb` (the same 1.8 × 0.2 × 1.8 box as the
//! arena's elevator, top at y = 0), and the map entities' looks,
//! drawn at their marker: `jump_pad.glb` (a 1.6 m glowing disc on the floor), `teleporter.glb`
//! (a 2 m ring of glowing segments on the floor) and the pickups, centred on the marker
//! (`pickup_health.glb` a cross, `pickup_ammo.glb` a box of rounds, `pickup_armour.glb` a
//! breastplate).

use anyhow::Result;

use super::glb::{AnimChannel, GltfBuilder, Influences, Keyframes, NodeSpec};
use super::materials::{GLOW, METAL, MaterialDef, PANEL_EMISSIVE, SUIT, add_materials};
use super::math::{V3, cos, deg, sin_cos};
use super::mesh::Mesh;

/// Models use a finer UV scale than the map: one texture repeat per metre.
const MODEL_UV_METRES: f64 = 1.0;

/// Player height in metres.
pub const PLAYER_HEIGHT: f64 = 1.8;

/// The player's skin joints, in skin order (joint index = position; in `player.glb` joint `j`
/// is also node `j`): name, parent joint, translation from the parent at rest (no rotation or
/// scale). World positions: hips (0, 0.85, 0), spine (0, 1, 0), head at the neck (0, 1.45, 0),
/// shoulders (∓0.315, 1.42, 0), hips joints of the legs (∓0.115, 0.85, 0).
pub const PLAYER_JOINTS: [(&str, Option<usize>, V3); 7] = [
    ("hips", None, [0.0, 0.85, 0.0]),
    ("spine", Some(HIPS), [0.0, 0.15, 0.0]),
    ("head", Some(SPINE), [0.0, 0.45, 0.0]),
    ("arm_l", Some(SPINE), [-0.315, 0.42, 0.0]),
    ("arm_r", Some(SPINE), [0.315, 0.42, 0.0]),
    ("leg_l", Some(HIPS), [-0.115, 0.0, 0.0]),
    ("leg_r", Some(HIPS), [0.115, 0.0, 0.0]),
];
pub const HIPS: usize = 0;
pub const SPINE: usize = 1;
pub const HEAD: usize = 2;
pub const ARM_L: usize = 3;
pub const ARM_R: usize = 4;
pub const LEG_L: usize = 5;
pub const LEG_R: usize = 6;

/// The player's boxes (min corner, max corner) and the joint each one follows.
const PLAYER_PARTS: [(V3, V3, usize); 8] = [
    ([-0.2, 0.0, -0.1], [-0.03, 0.85, 0.1], LEG_L), // left leg
    ([0.03, 0.0, -0.1], [0.2, 0.85, 0.1], LEG_R),   // right leg
    ([-0.25, 0.85, -0.13], [0.25, 1.45, 0.13], SPINE), // torso
    ([-0.37, 0.8, -0.07], [-0.26, 1.42, 0.07], ARM_L), // left arm
    ([0.26, 0.8, -0.07], [0.37, 1.42, 0.07], ARM_R), // right arm
    ([-0.06, 1.45, -0.06], [0.06, 1.52, 0.06], HEAD), // neck
    ([-0.12, 1.52, -0.12], [0.12, PLAYER_HEIGHT, 0.13], HEAD), // head
    ([-0.09, 1.62, 0.13], [0.09, 1.7, 0.15], HEAD), // visor, on the facing (+Z) side
];

pub fn player_mesh() -> Mesh {
    player_skinned_mesh().0
}

/// The player mesh and, for each vertex, the joint of the body part it belongs to.
pub fn player_skinned_mesh() -> (Mesh, Vec<u8>) {
    let mut m = Mesh::new(MODEL_UV_METRES);
    let mut joint_of_vertex = Vec::new();
    for (lo, hi, joint) in PLAYER_PARTS {
        m.cuboid(lo, hi);
        joint_of_vertex.resize(m.vertex_count(), joint as u8);
    }
    (m, joint_of_vertex)
}

/// Each player joint's world translation at rest, summed in f32 from the parents down as a
/// reader composing the stored (f32) node translations does.
pub fn player_joint_world() -> [[f32; 3]; 7] {
    let mut world = [[0.0f32; 3]; 7];
    for (j, (_, parent, local)) in PLAYER_JOINTS.iter().enumerate() {
        let base = parent.map_or([0.0; 3], |p| world[p]);
        world[j] = std::array::from_fn(|k| base[k] + local[k] as f32);
    }
    world
}

/// A rotation of `degrees` about +X as a unit quaternion `[x, y, z, w]`. Right-handed: a
/// negative angle swings a limb hanging down (-Y) forward, toward +Z, and tips +Y back
/// toward -Z.
fn rot_x(degrees: f64) -> [f32; 4] {
    let (s, c) = sin_cos(deg(degrees) / 2.0);
    [s as f32, 0.0, 0.0, c as f32]
}

/// A rotation channel on `joint` about +X, one angle (degrees) per key.
fn swing(joint: usize, times: &[f32], degrees: &[f64]) -> AnimChannel {
    AnimChannel {
        node: joint,
        times: times.to_vec(),
        values: Keyframes::Rotation(degrees.iter().map(|&d| rot_x(d)).collect()),
    }
}

/// A translation channel on the hips, one height (metres) per key.
fn hips_height(times: &[f32], heights: &[f64]) -> AnimChannel {
    AnimChannel {
        node: HIPS,
        times: times.to_vec(),
        values: Keyframes::Translation(heights.iter().map(|&y| [0.0, y as f32, 0.0]).collect()),
    }
}

fn negated(degrees: &[f64]) -> Vec<f64> {
    degrees.iter().map(|d| -d).collect()
}

/// One of the player's animations as `assets/README.md` describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClipInfo {
    /// The glTF animation name (the server's replicated animation kinds).
    pub name: &'static str,
    /// Looping clips end on exactly the values they start with.
    pub looping: bool,
    pub motion: &'static str,
}

/// The player's animations, in file order.
pub const PLAYER_CLIPS: [ClipInfo; 6] = [
    ClipInfo {
        name: "idle",
        looping: true,
        motion: "breathing: spine pitch ±2°, arms ±3° against it",
    },
    ClipInfo {
        name: "walk",
        looping: true,
        motion: "one stride: legs ±25° in opposite phase (left forward at 1/4), arms ±20° \
                 against the legs, hips dipping so both feet stay on the floor",
    },
    ClipInfo {
        name: "run",
        looping: true,
        motion: "one stride: legs ±45°, arms ±40°, spine leaning 10° forward throughout",
    },
    ClipInfo {
        name: "jump",
        looping: false,
        motion: "legs tucked 30° forward and arms raised 60° up/forward, held, then back",
    },
    ClipInfo {
        name: "fire",
        looping: false,
        motion: "right arm raised to point along +Z by 0.05 s, recoil kick at 0.15 s, held",
    },
    ClipInfo {
        name: "die",
        looping: false,
        motion: "falls on its back: hips drop from 0.85 m to 0.15 m and tip back 90° by 1 s, \
                 held",
    },
];

/// The player's animations, in [`PLAYER_CLIPS`] order; channel nodes are joint indices. All
/// rotations are about X (negative = forward, see [`rot_x`]).
pub fn player_clips() -> Vec<(&'static str, Vec<AnimChannel>)> {
    // idle, 2 s: breathing, the spine pitching ±2° and the arms swinging ±3° against it.
    let idle_t = [0.0, 0.5, 1.0, 1.5, 2.0];
    let idle_arms = [0.0, -3.0, 0.0, 3.0, 0.0];
    let idle = vec![
        swing(SPINE, &idle_t, &[0.0, 2.0, 0.0, -2.0, 0.0]),
        swing(ARM_L, &idle_t, &idle_arms),
        swing(ARM_R, &idle_t, &idle_arms),
    ];
    // walk, one stride in 1 s: the left leg forward at 0.25 s and back at 0.75 s (±25°), the
    // right leg opposite, each arm against its leg (±20°); the hips dip by 0.85·(1 − cos 25°)
    // at full stride so both feet stay on the floor.
    let stride = |duration: f32| [0.0, 0.25, 0.5, 0.75, 1.0].map(|k: f32| k * duration);
    let walk_t = stride(1.0);
    let walk_legs = [0.0, -25.0, 0.0, 25.0, 0.0];
    let walk_arms = [0.0, 20.0, 0.0, -20.0, 0.0];
    let dip = 0.85 * cos(deg(25.0));
    let walk = vec![
        swing(LEG_L, &walk_t, &walk_legs),
        swing(LEG_R, &walk_t, &negated(&walk_legs)),
        swing(ARM_L, &walk_t, &walk_arms),
        swing(ARM_R, &walk_t, &negated(&walk_arms)),
        hips_height(&walk_t, &[0.85, dip, 0.85, dip, 0.85]),
    ];
    // run, one stride in 0.6 s: legs ±45°, arms ±40°, the spine leaning 10° forward throughout.
    let run_t = stride(0.6);
    let run_legs = [0.0, -45.0, 0.0, 45.0, 0.0];
    let run_arms = [0.0, 40.0, 0.0, -40.0, 0.0];
    let run = vec![
        swing(LEG_L, &run_t, &run_legs),
        swing(LEG_R, &run_t, &negated(&run_legs)),
        swing(ARM_L, &run_t, &run_arms),
        swing(ARM_R, &run_t, &negated(&run_arms)),
        swing(SPINE, &[0.0, 0.6], &[10.0, 10.0]),
    ];
    // jump, 0.8 s: legs tucked 30° forward and arms raised 60° up/forward by 0.2 s, held to
    // 0.6 s, then back.
    let jump_t = [0.0, 0.2, 0.6, 0.8];
    let jump_legs = [0.0, -30.0, -30.0, 0.0];
    let jump_arms = [0.0, -60.0, -60.0, 0.0];
    let jump = vec![
        swing(LEG_L, &jump_t, &jump_legs),
        swing(LEG_R, &jump_t, &jump_legs),
        swing(ARM_L, &jump_t, &jump_arms),
        swing(ARM_R, &jump_t, &jump_arms),
    ];
    // fire, 0.3 s: the right arm raised to point along +Z by 0.05 s, a 12° recoil kick
    // peaking at 0.15 s, settled by 0.22 s and held.
    let fire = vec![swing(
        ARM_R,
        &[0.0, 0.05, 0.12, 0.15, 0.22, 0.3],
        &[0.0, -90.0, -90.0, -102.0, -90.0, -90.0],
    )];
    // die, 1.2 s: the hips tip back 90° (onto the back) while dropping from 0.85 m to 0.15 m
    // (the torso's half depth over the floor), slowly at first (feet on the floor), down by
    // 1.0 s and held.
    let die_t = [0.0, 0.4, 1.0, 1.2];
    let die = vec![
        swing(HIPS, &die_t, &[0.0, -20.0, -90.0, -90.0]),
        hips_height(&die_t, &[0.85, 0.8, 0.15, 0.15]),
    ];
    let clips = vec![
        ("idle", idle),
        ("walk", walk),
        ("run", run),
        ("jump", jump),
        ("fire", fire),
        ("die", die),
    ];
    debug_assert!(clips.iter().map(|c| c.0).eq(PLAYER_CLIPS.map(|c| c.name)));
    clips
}

/// The player: the mesh rigidly skinned to [`PLAYER_JOINTS`] (skin `player_rig`, inverse bind
/// matrices the negated rest world translations), and [`player_clips`]. Scene roots: the hips
/// and the mesh node `player` (identity transform).
fn player_model() -> Result<Vec<u8>> {
    let mut b = GltfBuilder::new();
    let (mats, _) = add_materials(&mut b, &[SUIT])?;
    let (mesh, joint_of_vertex) = player_skinned_mesh();
    let mesh = b.skinned_mesh(
        "player",
        &[(&mesh, mats[0], &Influences::rigid(&joint_of_vertex))],
    );
    for (j, (name, _, local)) in PLAYER_JOINTS.iter().enumerate() {
        let children = (0..PLAYER_JOINTS.len())
            .filter(|&c| PLAYER_JOINTS[c].1 == Some(j))
            .collect();
        let node = b.node(NodeSpec {
            name: (*name).to_owned(),
            translation: Some(*local),
            children,
            ..NodeSpec::default()
        });
        assert_eq!(node, j, "joint j is node j");
    }
    let inverse_bind: Vec<[f32; 16]> = player_joint_world()
        .iter()
        .map(|t| {
            let mut m = [0.0; 16];
            for k in 0..4 {
                m[5 * k] = 1.0;
            }
            m[12..15].copy_from_slice(&t.map(|x| -x));
            m
        })
        .collect();
    let joints: Vec<usize> = (0..PLAYER_JOINTS.len()).collect();
    let skin = b.skin("player_rig", &joints, &inverse_bind);
    let player = b.node(NodeSpec {
        name: "player".to_owned(),
        mesh: Some(mesh),
        skin: Some(skin),
        ..NodeSpec::default()
    });
    b.root(HIPS);
    b.root(player);
    for (name, channels) in player_clips() {
        b.animation(name, &channels);
    }
    Ok(b.finish("player"))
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
        ("player", player_model()?),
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
