//! The generated `player.glb` read back by the engine's own glTF reader: its skin, its joints
//! and its six animations, sampled into joint matrices as the renderer will.

use engine_content::gltf_reader::animation::{self, Clip, Skeleton, Skin};
use engine_content::gltf_reader::{GltfFile, open_gltf_bytes};
use glam::{Mat4, Vec3};
use serde_json::Value;

const JOINTS: [&str; 7] = ["hips", "spine", "head", "arm_l", "arm_r", "leg_l", "leg_r"];
const CLIPS: [(&str, f32); 6] = [
    ("idle", 2.0),
    ("walk", 1.0),
    ("run", 0.6),
    ("jump", 0.8),
    ("fire", 0.3),
    ("die", 1.2),
];

fn player_glb() -> Vec<u8> {
    xtask::assets::models::build()
        .expect("models build")
        .into_iter()
        .find(|(stem, _)| *stem == "player")
        .expect("player.glb is generated")
        .1
}

struct Rig {
    file: GltfFile,
    skeleton: Skeleton,
    skin: Skin,
    clips: Vec<Clip>,
}

fn rig() -> Rig {
    let file = open_gltf_bytes("player.glb", &player_glb()).expect("player.glb opens");
    let skeleton = Skeleton::new(&file.document).expect("hierarchy");
    let mut skins = animation::read_skins(&file.document, &file.buffers).expect("skins");
    let clips = animation::read_animations(&file.document, &file.buffers).expect("animations");
    assert_eq!(skins.len(), 1);
    Rig {
        skin: skins.remove(0),
        file,
        skeleton,
        clips,
    }
}

impl Rig {
    fn clip(&self, name: &str) -> &Clip {
        self.clips
            .iter()
            .find(|c| c.name == name)
            .unwrap_or_else(|| panic!("no clip {name}"))
    }

    fn matrices(&self, clip: Option<&str>, t: f32) -> Vec<Mat4> {
        let pose = self.skeleton.pose(clip.map(|c| self.clip(c)), t);
        self.skeleton.joint_matrices(&self.skin, &pose)
    }

    /// The JSON chunk of the GLB.
    fn json(&self) -> Value {
        let glb = player_glb();
        let len = u32::from_le_bytes([glb[12], glb[13], glb[14], glb[15]]) as usize;
        serde_json::from_slice(&glb[20..20 + len]).expect("JSON chunk")
    }
}

#[test]
fn the_player_has_a_seven_joint_rig_bound_at_rest() {
    let rig = rig();
    let doc = &rig.file.document;
    assert_eq!(rig.skin.name, "player_rig");
    let names: Vec<&str> = rig
        .skin
        .joints
        .iter()
        .map(|&j| doc.nodes().nth(j).and_then(|n| n.name()).expect("named"))
        .collect();
    assert_eq!(names, JOINTS);
    // Parents: hips a root; spine and the legs under the hips; head and arms under the spine.
    let j = &rig.skin.joints;
    let parent = |k: usize| rig.skeleton.parents[j[k]];
    assert_eq!(parent(0), None);
    for (k, p) in [(1, 0), (2, 1), (3, 1), (4, 1), (5, 0), (6, 0)] {
        assert_eq!(parent(k), Some(j[p]), "{}", JOINTS[k]);
    }
    // Translation only at rest, at the advertised world positions.
    let world = rig.skeleton.world(&rig.skeleton.rest);
    let expected = [
        [0.0, 0.85, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 1.45, 0.0],
        [-0.315, 1.42, 0.0],
        [0.315, 1.42, 0.0],
        [-0.115, 0.85, 0.0],
        [0.115, 0.85, 0.0],
    ];
    for (k, e) in expected.iter().enumerate() {
        let rest = rig.skeleton.rest[j[k]];
        assert_eq!(rest.rotation, glam::Quat::IDENTITY, "{}", JOINTS[k]);
        assert_eq!(rest.scale, Vec3::ONE, "{}", JOINTS[k]);
        let p = world[j[k]].w_axis.truncate();
        assert!(p.abs_diff_eq(Vec3::from(*e), 1e-6), "{}: {p}", JOINTS[k]);
    }
    // The bind pose is the rest pose: every joint matrix is the identity.
    for (k, m) in rig.matrices(None, 0.0).iter().enumerate() {
        assert!(m.abs_diff_eq(Mat4::IDENTITY, 1e-5), "{}: {m}", JOINTS[k]);
    }
    // Scene roots: the hips and the mesh node `player`, skinned by skin 0, identity transform.
    let roots: Vec<&str> = doc
        .default_scene()
        .expect("a scene")
        .nodes()
        .filter_map(|n| n.name())
        .collect();
    assert_eq!(roots, ["hips", "player"]);
    let player = doc
        .nodes()
        .find(|n| n.name() == Some("player"))
        .expect("player node");
    assert_eq!(player.skin().map(|s| s.index()), Some(0));
    assert!(player.mesh().is_some());
    assert_eq!(
        player.transform().matrix(),
        Mat4::IDENTITY.to_cols_array_2d()
    );
}

#[test]
fn every_vertex_follows_the_joint_of_its_body_part_at_unchanged_positions() {
    let rig = rig();
    let json = rig.json();
    let primitives = json["meshes"][0]["primitives"]
        .as_array()
        .expect("primitives");
    assert_eq!(primitives.len(), 1, "one material, one primitive");
    let attr = &primitives[0]["attributes"];
    let accessor = |name: &str| &json["accessors"][attr[name].as_u64().expect(name) as usize];
    assert_eq!(accessor("JOINTS_0")["componentType"], 5121);
    assert_eq!(accessor("JOINTS_0")["type"], "VEC4");
    assert_eq!(accessor("WEIGHTS_0")["componentType"], 5126);
    assert_eq!(accessor("WEIGHTS_0")["type"], "VEC4");

    let mesh = xtask::assets::models::player_mesh();
    let prim = rig
        .file
        .document
        .meshes()
        .next()
        .expect("a mesh")
        .primitives()
        .next()
        .expect("a primitive");
    let reader = prim.reader(|b| rig.file.buffers.get(b.index()).map(Vec::as_slice));
    let positions: Vec<[f32; 3]> = reader.read_positions().expect("POSITION").collect();
    let joints: Vec<[u16; 4]> = reader
        .read_joints(0)
        .expect("JOINTS_0")
        .into_u16()
        .collect();
    let weights: Vec<[f32; 4]> = reader
        .read_weights(0)
        .expect("WEIGHTS_0")
        .into_f32()
        .collect();
    assert_eq!(positions, mesh.positions, "bind-pose geometry as before");
    assert_eq!(joints.len(), positions.len());
    assert_eq!(weights.len(), positions.len());
    for (i, ((p, j), w)) in positions.iter().zip(&joints).zip(&weights).enumerate() {
        assert_eq!(*w, [1.0, 0.0, 0.0, 0.0], "vertex {i}");
        assert_eq!(j[1..], [0, 0, 0], "vertex {i}");
        // Where each joint's boxes are: legs under the hips, the torso, the arms at the sides,
        // neck, head and visor above the shoulders.
        let ok = match j[0] {
            0 => false,
            1 => p[1] >= 0.85 && p[1] <= 1.45 && p[0].abs() <= 0.25,
            2 => p[1] >= 1.45,
            3 => p[0] <= -0.26 && p[1] >= 0.8,
            4 => p[0] >= 0.26 && p[1] >= 0.8,
            5 => p[0] < 0.0 && p[1] <= 0.85,
            6 => p[0] > 0.0 && p[1] <= 0.85,
            _ => false,
        };
        assert!(ok, "vertex {i} at {p:?} bound to joint {}", j[0]);
    }
    for k in 1..7 {
        assert!(
            joints.iter().any(|j| j[0] == k),
            "joint {k} moves something"
        );
    }
}

#[test]
fn the_six_clips_have_their_names_and_durations() {
    let rig = rig();
    let got: Vec<(&str, f32)> = rig
        .clips
        .iter()
        .map(|c| (c.name.as_str(), c.duration))
        .collect();
    assert_eq!(got, CLIPS);
    for clip in &rig.clips {
        assert!(!clip.channels.is_empty(), "{}", clip.name);
        for ch in &clip.channels {
            assert_eq!(ch.interp, animation::Interp::Linear, "{}", clip.name);
            assert!(rig.skin.joints.contains(&ch.node), "{}", clip.name);
            if ch.target == animation::Target::Rotation {
                for q in &ch.values {
                    assert!((q.length() - 1.0).abs() < 1e-6, "{}: {q}", clip.name);
                }
            } else {
                assert_eq!(ch.target, animation::Target::Translation, "{}", clip.name);
                assert_eq!(ch.node, rig.skin.joints[0], "only the hips translate");
            }
        }
    }
}

#[test]
fn walking_swings_the_feet_in_opposite_directions() {
    let rig = rig();
    let m = rig.matrices(Some("walk"), 0.25);
    let left = m[5].transform_point3(Vec3::new(-0.115, 0.0, 0.0));
    let right = m[6].transform_point3(Vec3::new(0.115, 0.0, 0.0));
    assert!(left.z > 0.2, "the left foot steps forward (+Z): {left}");
    assert!(right.z < -0.2, "the right foot goes back: {right}");
    // The hips dip so both feet stay on the floor at full stride.
    assert!(
        left.y.abs() < 1e-3 && right.y.abs() < 1e-3,
        "{left} {right}"
    );
    let m = rig.matrices(Some("walk"), 0.75);
    let left = m[5].transform_point3(Vec3::new(-0.115, 0.0, 0.0));
    assert!(
        left.z < -0.2,
        "half a stride later the left foot is behind: {left}"
    );
}

#[test]
fn looping_clips_end_where_they_start() {
    let rig = rig();
    for name in ["idle", "walk", "run"] {
        let end = rig.clip(name).duration;
        let (a, b) = (rig.matrices(Some(name), 0.0), rig.matrices(Some(name), end));
        for (k, (a, b)) in a.iter().zip(&b).enumerate() {
            assert!(a.abs_diff_eq(*b, 1e-5), "{name}, {}: {a} vs {b}", JOINTS[k]);
        }
    }
}

#[test]
fn the_other_clips_reach_their_poses() {
    let rig = rig();
    let world = |clip: &str, t: f32| {
        let pose = rig.skeleton.pose(Some(rig.clip(clip)), t);
        rig.skeleton.world(&pose)
    };
    let j = &rig.skin.joints;
    // die: on its back, head low and behind where the hips were.
    let w = world("die", 1.2);
    let head = w[j[2]].w_axis.truncate();
    assert!(head.y < 0.5 && head.z < -0.4, "head at {head}");
    assert!(
        w[j[0]]
            .w_axis
            .truncate()
            .abs_diff_eq(Vec3::new(0.0, 0.15, 0.0), 1e-5)
    );
    // fire: the right arm points along +Z from 0.05 s to the end (a hand 0.6 m down the
    // hanging arm ends up in front of the shoulder), kicked up at 0.15 s.
    let m = rig.matrices(Some("fire"), 0.3);
    let hand = m[4].transform_point3(Vec3::new(0.315, 0.82, 0.0));
    assert!(
        hand.abs_diff_eq(Vec3::new(0.315, 1.42, 0.6), 1e-4),
        "{hand}"
    );
    let kicked = rig.matrices(Some("fire"), 0.15)[4].transform_point3(Vec3::new(0.315, 0.82, 0.0));
    assert!(kicked.y > hand.y + 0.05, "{kicked}");
    // jump: arms raised 60° up/forward from hanging, feet tucked forward, at the top.
    let m = rig.matrices(Some("jump"), 0.4);
    let hand = m[3].transform_point3(Vec3::new(-0.315, 0.82, 0.0));
    assert!(
        hand.abs_diff_eq(Vec3::new(-0.315, 1.12, 0.6 * 0.75f32.sqrt()), 1e-4),
        "{hand}"
    );
    let foot = m[5].transform_point3(Vec3::new(-0.115, 0.0, 0.0));
    assert!(foot.z > 0.3, "{foot}");
    // run: the spine leans forward (the head ahead of the hips) all the way through.
    for t in [0.0, 0.3, 0.6] {
        let w = world("run", t);
        assert!(w[j[2]].w_axis.z > 0.05, "t {t}");
    }
}
