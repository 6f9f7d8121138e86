//! Golden images of the default arena: the final frame and every debug view from fixed cameras,
//! compared with NVIDIA FLIP (mean ≤ 0.002, 99th percentile ≤ 0.05). `UPDATE_GOLDENS=1 cargo
//! test -p engine-tests --test render_golden` rewrites `tests/goldens/`; a failing comparison
//! writes the rendered image and the FLIP error map next to the test's temporary directory.

use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

use engine_client::headless::{HeadlessRenderer, parse_camera};
use engine_client::render::DebugView;

const W: u32 = 320;
const H: u32 = 180;
const MEAN_LIMIT: f32 = 0.002;
const P99_LIMIT: f32 = 0.05;

fn renderer() -> &'static Mutex<HeadlessRenderer> {
    static R: OnceLock<Mutex<HeadlessRenderer>> = OnceLock::new();
    R.get_or_init(|| {
        Mutex::new(HeadlessRenderer::for_map(None, W, H).expect("headless renderer on the arena"))
    })
}

fn goldens_dir() -> PathBuf {
    // Run-time first: a binary built from another checkout sharing the target dir (CI) must
    // compare against this tree's goldens.
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("goldens")
}

fn updating() -> bool {
    std::env::var("UPDATE_GOLDENS").is_ok_and(|v| v == "1")
}

/// FLIP mean and 99th percentile of `test` against `reference`.
fn flip(
    reference: &image::RgbImage,
    test: &image::RgbImage,
) -> (f32, f32, nv_flip::FlipImageFloat) {
    let r = nv_flip::FlipImageRgb8::with_data(reference.width(), reference.height(), reference);
    let t = nv_flip::FlipImageRgb8::with_data(test.width(), test.height(), test);
    let error = nv_flip::flip(r, t, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let mut pool = nv_flip::FlipPool::from_image(&error);
    (pool.mean(), pool.get_percentile(0.99, false), error)
}

/// Renders `camera` as the final frame and as every debug view and checks each against its
/// golden.
fn check_camera(name: &str, camera: &str) {
    let camera = parse_camera(camera).unwrap();
    let mut r = renderer().lock().unwrap_or_else(|e| e.into_inner());
    let views = std::iter::once(None).chain(DebugView::ALL.into_iter().map(Some));
    let mut failures = Vec::new();
    for view in views {
        let label = view.map_or("final", DebugView::name);
        let file = goldens_dir().join(format!("{name}_{label}.png"));
        // The velocity view from a camera that turned since the previous frame.
        let image = if view == Some(DebugView::Velocity) {
            let mut from = camera;
            from.yaw -= 0.5f32.to_radians();
            r.render_moving(from, camera, view).expect("render")
        } else {
            r.render(camera, 1, view).expect("render")
        };
        let rgb = image::DynamicImage::ImageRgba8(image).to_rgb8();
        if updating() {
            std::fs::create_dir_all(goldens_dir()).unwrap();
            rgb.save(&file).unwrap();
            continue;
        }
        let reference = image::open(&file)
            .unwrap_or_else(|e| {
                panic!(
                    "{}: {e} (run with UPDATE_GOLDENS=1 to create it)",
                    file.display()
                )
            })
            .to_rgb8();
        assert_eq!(
            reference.dimensions(),
            rgb.dimensions(),
            "{}",
            file.display()
        );
        let (mean, p99, error) = flip(&reference, &rgb);
        if mean > MEAN_LIMIT || p99 > P99_LIMIT {
            let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("render_golden");
            std::fs::create_dir_all(&out).unwrap();
            rgb.save(out.join(format!("{name}_{label}.png"))).unwrap();
            let map = error.apply_color_lut(&nv_flip::magma_lut());
            let map = image::RgbImage::from_raw(map.width(), map.height(), map.to_vec()).unwrap();
            map.save(out.join(format!("{name}_{label}_flip.png")))
                .unwrap();
            failures.push(format!(
                "{name} {label}: FLIP mean {mean:.5} (≤ {MEAN_LIMIT}), p99 {p99:.5} (≤ {P99_LIMIT}); \
                 output in {}",
                out.display()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn golden_spawn_under_the_slab() {
    check_camera("spawn", "0,1.7,-20,0,0");
}

#[test]
fn golden_building_door_spot() {
    check_camera("door", "20,2.0,1,0,8");
}

#[test]
fn golden_building_ground_floor() {
    check_camera("inside", "12,1.7,12.5,55,-5");
}

#[test]
fn golden_ramps_overview() {
    check_camera("ramps", "-8,7,-8,-135,-22");
}

#[test]
fn flip_detects_a_changed_image() {
    // The comparison itself must be able to fail: a frame against a shifted copy of itself.
    let camera = parse_camera("0,1.7,-20,0,0").unwrap();
    let mut r = renderer().lock().unwrap_or_else(|e| e.into_inner());
    let a = image::DynamicImage::ImageRgba8(r.render(camera, 1, None).unwrap()).to_rgb8();
    let b = image::imageops::crop_imm(&a, 4, 0, W - 4, H).to_image();
    let a = image::imageops::crop_imm(&a, 0, 0, W - 4, H).to_image();
    let (mean_same, _, _) = flip(&a, &a);
    let (mean, p99, _) = flip(&a, &b);
    assert!(mean_same < 1e-6);
    assert!(mean > MEAN_LIMIT && p99 > P99_LIMIT, "{mean} {p99}");
}
