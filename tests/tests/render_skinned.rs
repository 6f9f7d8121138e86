//! Skinned, keyframe-animated characters (issue 18 part 1): the built-in player model is posed
//! on the GPU by its joint palette from the replicated animation (kind and start tick), the
//! same pose at the same tick on every run, blended after a change; the skinned motion reaches
//! the velocity buffer (so motion blur sees it); it renders on Vulkan and on GL.
//! The world view, the renderer and the arena are the real client's.

use std::collections::BTreeMap;

use engine_client::app::world::{AnimClock, PLAYER_HALF_HEIGHT, WorldView};
use engine_client::net::InterpolatedEntity;
use engine_client::render::{Backend, Camera, DebugView, Features, FrameEnv, Renderer};
use engine_client::scene::{self, BuiltinModel};
use engine_protocol::EntityId;
use engine_protocol::messages::{AnimationKind, EntityKind, ModelKind};
use glam::{Mat4, Quat, Vec3};

#[path = "common/golden.rs"]
mod golden;

const W: u32 = 256;
const H: u32 = 192;
const RATE: f64 = 60.0;

/// The player stands 4 m in front of the camera (looking along +Z), facing it.
fn player(animation: AnimationKind, start: u32) -> InterpolatedEntity {
    InterpolatedEntity {
        id: EntityId {
            index: 7,
            generation: 0,
        },
        kind: EntityKind::Player,
        model: ModelKind::Player,
        position: Vec3::new(0.0, PLAYER_HALF_HEIGHT, -16.0),
        rotation: Quat::from_rotation_y(std::f32::consts::PI),
        velocity: Vec3::ZERO,
        animation: animation as u8,
        animation_start: start,
        extrapolating: false,
        stale: false,
    }
}

fn camera() -> Camera {
    Camera::new(Vec3::new(0.0, 1.2, -20.0), 0.0, 0.0)
}

struct Scene {
    renderer: Renderer,
    world: WorldView,
}

impl Scene {
    fn new(backend: Backend) -> Self {
        let renderer = Renderer::new_headless(backend, W, H).expect("a headless adapter");
        assert_eq!(renderer.gpu.backend(), Some(backend));
        let map = scene::default_map_scene().expect("the arena");
        let world = WorldView::new(&renderer, map).expect("the world view");
        Self { renderer, world }
    }

    /// Builds and renders `entities` at `tick`; reads back `view` (the frame when `None`).
    fn frame(
        &mut self,
        entities: &[InterpolatedEntity],
        tick: f64,
        view: Option<DebugView>,
    ) -> image::RgbaImage {
        let names = BTreeMap::new();
        let cam = camera();
        let clock = AnimClock {
            tick,
            tick_rate: RATE,
        };
        self.world
            .build(entities, &names, None, cam.position, clock);
        let env = FrameEnv {
            ambient: self.world.map.environment.sky,
            ambient_ground: self.world.map.environment.ground,
            ..FrameEnv::default()
        };
        let desc = self
            .world
            .frame_desc(cam, env, None, view, Features::default());
        self.renderer.render(&desc).expect("a frame");
        self.renderer.read_output().expect("readback")
    }
}

/// Per pixel of the box around the player (the middle of the frame), the RGB differences
/// between `a` and `b`.
fn player_box<'i>(
    a: &'i image::RgbaImage,
    b: &'i image::RgbaImage,
) -> impl Iterator<Item = [u8; 3]> + 'i {
    (H / 6..H * 5 / 6)
        .flat_map(|y| (W * 3 / 8..W * 5 / 8).map(move |x| (x, y)))
        .map(|(x, y)| {
            let (p, q) = (a.get_pixel(x, y), b.get_pixel(x, y));
            [0, 1, 2].map(|c| p[c].abs_diff(q[c]))
        })
}

/// Mean absolute RGB difference over the player's box.
fn player_box_diff(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    let (sum, n) = player_box(a, b).fold((0.0, 0.0), |(s, n), d| {
        (s + d.iter().map(|&v| f64::from(v)).sum::<f64>(), n + 3.0)
    });
    sum / n
}

/// Pixels of the player's box where `a` and `b` differ by more than 3 in some channel.
fn player_box_changed(a: &image::RgbaImage, b: &image::RgbaImage) -> usize {
    player_box(a, b)
        .filter(|d| d.iter().any(|&v| v > 3))
        .count()
}

/// The head joint's position in model space in the world's last palette.
fn head_height(world: &WorldView) -> f32 {
    // Joint 2 is the head (the rig contract of xtask's player model); the point is the top of
    // the neck at rest.
    let m = Mat4::from_cols_array_2d(&world.joints()[2]);
    m.transform_point3(Vec3::new(0.0, 1.5, 0.0)).y
}

#[test]
fn the_player_model_is_skinned_with_its_six_clips() {
    let model = BuiltinModel::Player.load().expect("the player model");
    let anim = model.animation.expect("a skinned model");
    assert_eq!(anim.skins.len(), 1);
    assert_eq!(anim.skins[0].joints.len(), 7);
    for name in ["idle", "walk", "run", "jump", "fire", "die"] {
        assert!(anim.clip(name).is_some(), "no clip {name}");
    }
    assert_eq!(
        model.static_mesh.skin.len(),
        model.static_mesh.vertices.len(),
        "every vertex has a skin entry"
    );
    assert!(
        model
            .static_mesh
            .skin
            .iter()
            .all(|s| (s.weights.iter().sum::<f32>() - 1.0).abs() < 1e-5),
        "every vertex is bound"
    );
}

fn walking_legs_move(backend: Backend) {
    let mut s = Scene::new(backend);
    let walk = [player(AnimationKind::Walk, 0)];
    // A quarter stride apart (walk is one second a stride): the legs are in other places.
    let a = s.frame(&walk, 600.0, Some(DebugView::Albedo));
    let b = s.frame(&walk, 615.0, Some(DebugView::Albedo));
    let moved = player_box_diff(&a, &b);
    let changed = player_box_changed(&a, &b);
    // The same tick again, after other frames: the same pose, exactly.
    let _ = s.frame(&walk, 603.0, Some(DebugView::Albedo));
    let again = s.frame(&walk, 600.0, Some(DebugView::Albedo));
    assert_eq!(
        player_box_diff(&a, &again),
        0.0,
        "{backend}: a tick has one pose"
    );
    eprintln!(
        "{backend}: a quarter stride changes {changed} pixels of the player's box (mean {moved:.2})"
    );
    assert!(
        changed >= 100,
        "{backend}: the legs did not move ({changed} px)"
    );
    assert_eq!(
        s.world.objects()[1].skin[1],
        7,
        "the player's object names 7 joints"
    );
    assert_eq!(
        s.world.joints().len(),
        14,
        "this frame's palette and last frame's"
    );
}

#[test]
fn a_walking_player_moves_its_legs_and_one_tick_has_one_pose() {
    walking_legs_move(Backend::Vulkan);
}

#[test]
fn a_walking_player_moves_its_legs_on_gl() {
    walking_legs_move(Backend::Gl);
}

#[test]
fn skinned_motion_reaches_the_velocity_buffer() {
    let mut s = Scene::new(Backend::Vulkan);
    let walk = [player(AnimationKind::Walk, 0)];
    // Standing still in place but walking: the previous frame was one tick earlier, or the
    // same tick (no motion at all).
    let _ = s.frame(&walk, 606.0, Some(DebugView::Velocity));
    let moving = s.frame(&walk, 607.0, Some(DebugView::Velocity));
    let _ = s.frame(&walk, 607.0, Some(DebugView::Velocity));
    let still = s.frame(&walk, 607.0, Some(DebugView::Velocity));
    let changed = player_box_changed(&moving, &still);
    eprintln!("velocity view: walking vs frozen differ in {changed} pixels of the player's box");
    // Without the skinned motion both views are the same image (nothing else moves).
    assert!(
        changed >= 30,
        "the skinned motion is not in the velocity buffer ({changed} px)"
    );
    if std::env::var_os("SKINNED_SHOTS").is_some() {
        moving.save("/tmp/skinned_velocity.png").unwrap();
        s.frame(&walk, 615.0, None)
            .save("/tmp/skinned_walk.png")
            .unwrap();
    }
}

#[test]
fn the_pose_follows_the_replicated_animation_and_blends_on_a_change() {
    let mut s = Scene::new(Backend::Vulkan);
    // Standing: the head is where the rest pose puts it.
    let _ = s.frame(&[player(AnimationKind::Idle, 0)], 100.0, None);
    let standing = head_height(&s.world);
    assert!(standing > 1.3, "{standing}");
    // Died at tick 200: 0.1 s later the fall is blending in, at 2 s the body lies on the floor.
    let _ = s.frame(&[player(AnimationKind::Die, 200)], 206.0, None);
    let blending = head_height(&s.world);
    let _ = s.frame(&[player(AnimationKind::Die, 200)], 320.0, None);
    let down = head_height(&s.world);
    eprintln!("head: standing {standing:.3}, 0.1 s into dying {blending:.3}, dead {down:.3}");
    assert!(down < 0.6, "the dead body's head is at {down}");
    assert!(
        blending < standing && blending > down,
        "no blend: {standing} → {blending} → {down}"
    );
    // Another client (its own renderer and world) with the same replicated animation at the
    // same tick has bitwise the same joint matrices.
    let mut t = Scene::new(Backend::Vulkan);
    let _ = t.frame(&[player(AnimationKind::Die, 200)], 320.0, None);
    let bits = |w: &WorldView| -> Vec<u32> {
        w.joints()[..7]
            .iter()
            .flatten()
            .flatten()
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(&t.world), bits(&s.world));
}

/// Goldens of the running player at three ticks of its cycle and in the middle of a jump, on
/// both backends against the same images (`UPDATE_GOLDENS=1` rewrites them from Vulkan).
fn animated_goldens(backend: Backend) {
    let mut s = Scene::new(backend);
    let shots = [
        // The run cycle is 0.6 s (36 ticks): 0.4 s (legs ±30°), 0 s (passing), 0.1 s (∓30°).
        ("run_a", AnimationKind::Run, 0, 600.0),
        ("run_b", AnimationKind::Run, 0, 612.0),
        ("run_c", AnimationKind::Run, 0, 618.0),
        ("jump_mid", AnimationKind::Jump, 600, 624.0),
    ];
    let mut failures = Vec::new();
    for (name, kind, start, tick) in shots {
        let body = [player(kind, start)];
        // The frame before at the same tick: no motion blur from the previous frame.
        let _ = s.frame(&body, tick, None);
        let img = s.frame(&body, tick, None);
        let rgb = image::DynamicImage::ImageRgba8(img).to_rgb8();
        match golden::check(&format!("skinned_{name}"), &rgb, backend) {
            Ok((mean, p99)) => eprintln!("{name} on {backend}: FLIP mean {mean:.5}, p99 {p99:.5}"),
            Err(e) => failures.push(e),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // The three run goldens are three different poses.
    let files: Vec<Vec<u8>> = ["run_a", "run_b", "run_c"]
        .iter()
        .map(|n| std::fs::read(golden::goldens_dir().join(format!("skinned_{n}.png"))).unwrap())
        .collect();
    assert!(files[0] != files[1] && files[1] != files[2] && files[0] != files[2]);
}

#[test]
fn goldens_of_a_running_and_jumping_player() {
    animated_goldens(Backend::Vulkan);
}

#[test]
fn goldens_of_a_running_and_jumping_player_on_gl() {
    animated_goldens(Backend::Gl);
}
