//! Golden images of the default arena: the final frame and every debug view from fixed cameras,
//! on Vulkan (lavapipe) and on GL (Mesa's llvmpipe through EGL), each compared with NVIDIA FLIP
//! against the same golden within its backend's tolerance (`common/golden.rs`).
//! `UPDATE_GOLDENS=1 cargo test -p engine-tests --test render_golden` rewrites `tests/goldens/`
//! from the Vulkan renders; a failing comparison writes the render and its FLIP error map next
//! to the test's temporary directory.

use std::sync::{Mutex, OnceLock};

use engine_client::headless::{HeadlessRenderer, parse_camera};
use engine_client::render::{Backend, DebugView};

#[path = "common/golden.rs"]
mod golden;

const W: u32 = 320;
const H: u32 = 180;

/// The arena on `backend`, opened once per test binary; asserts the adapter really is that
/// backend (no silent fallback to another).
fn renderer(backend: Backend) -> &'static Mutex<HeadlessRenderer> {
    static VULKAN: OnceLock<Mutex<HeadlessRenderer>> = OnceLock::new();
    static GL: OnceLock<Mutex<HeadlessRenderer>> = OnceLock::new();
    let cell = if backend == Backend::Gl { &GL } else { &VULKAN };
    cell.get_or_init(|| {
        let r = HeadlessRenderer::for_map(None, backend, W, H)
            .unwrap_or_else(|e| panic!("headless renderer on {backend}: {e}"));
        assert_eq!(
            r.renderer.gpu.backend(),
            Some(backend),
            "{:?}",
            r.renderer.gpu.info
        );
        Mutex::new(r)
    })
}

/// Renders `camera` on `backend` as the final frame and as every debug view and checks each
/// against its golden.
fn check_camera(backend: Backend, name: &str, camera: &str) {
    let camera = parse_camera(camera).unwrap();
    let mut r = renderer(backend).lock().unwrap_or_else(|e| e.into_inner());
    let views = std::iter::once(None).chain(DebugView::ALL.into_iter().map(Some));
    let mut failures = Vec::new();
    for view in views {
        let label = view.map_or("final", DebugView::name);
        // The velocity view from a camera that turned since the previous frame.
        let image = if view == Some(DebugView::Velocity) {
            let mut from = camera;
            from.yaw -= 0.5f32.to_radians();
            r.render_moving(from, camera, view).expect("render")
        } else {
            r.render(camera, 1, view).expect("render")
        };
        let rgb = image::DynamicImage::ImageRgba8(image).to_rgb8();
        match golden::check(&format!("{name}_{label}"), &rgb, backend) {
            Ok((mean, p99)) => {
                eprintln!("{name} {label} on {backend}: FLIP mean {mean:.5}, p99 {p99:.5}")
            }
            Err(e) => failures.push(e),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// One test per camera and backend.
macro_rules! goldens {
    ($($vulkan:ident, $gl:ident: $name:literal at $camera:literal;)*) => {$(
        #[test]
        fn $vulkan() {
            check_camera(Backend::Vulkan, $name, $camera);
        }

        #[test]
        fn $gl() {
            check_camera(Backend::Gl, $name, $camera);
        }
    )*};
}

goldens! {
    golden_spawn_under_the_slab, golden_spawn_under_the_slab_gl: "spawn" at "0,1.7,-20,0,0";
    golden_building_door_spot, golden_building_door_spot_gl: "door" at "20,2.0,1,0,8";
    golden_building_ground_floor, golden_building_ground_floor_gl: "inside" at "12,1.7,12.5,55,-5";
    golden_ramps_overview, golden_ramps_overview_gl: "ramps" at "-8,7,-8,-135,-22";
}

#[test]
fn flip_detects_a_changed_image() {
    // The comparison itself must be able to fail: a frame against a shifted copy of itself.
    let camera = parse_camera("0,1.7,-20,0,0").unwrap();
    let mut r = renderer(Backend::Vulkan)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    let a = image::DynamicImage::ImageRgba8(r.render(camera, 1, None).unwrap()).to_rgb8();
    let b = image::imageops::crop_imm(&a, 4, 0, W - 4, H).to_image();
    let a = image::imageops::crop_imm(&a, 0, 0, W - 4, H).to_image();
    let (mean_same, _, _) = golden::flip(&a, &a);
    let (mean, p99, _) = golden::flip(&a, &b);
    assert!(mean_same < 1e-6);
    // Beyond even the loosest backend's tolerance.
    let loose = golden::Tolerance::loosest();
    assert!(mean > loose.mean && p99 > loose.p99, "{mean} {p99}");
}
