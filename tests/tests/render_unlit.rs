//! A map with geometry and no lights (issue 18 part 5): it gets the documented default — a
//! hemisphere ambient and a sun — so surfaces facing different ways keep a visible contrast,
//! where before the frame was one flat grey shaded only by SSAO. Its scene extras can turn the
//! sun off and flatten the ambient, which brings the flat look back (the same frame as before
//! the default existed). The frame is also held to a golden (`UPDATE_GOLDENS=1` rewrites it),
//! on Vulkan and on GL (`common/golden.rs`).

use engine_client::headless::HeadlessRenderer;
use engine_client::render::{Backend, Camera};
use engine_client::scene;
use glam::{Vec3, Vec4};

#[path = "common/golden.rs"]
mod golden;

const W: u32 = 320;
const H: u32 = 180;

/// A 40 m floor and a 2 m cube on it, counter-clockwise outward (the loader makes flat
/// normals), no lights; `scene_extras` is the scene's `extras` JSON.
fn unlit_map(scene_extras: &str) -> Vec<u8> {
    let mut p: Vec<[f32; 3]> = vec![
        [-20.0, 0.0, -20.0],
        [20.0, 0.0, -20.0],
        [20.0, 0.0, 20.0],
        [-20.0, 0.0, 20.0],
    ];
    let mut idx: Vec<u16> = vec![0, 2, 1, 0, 3, 2];
    let c = |x: f32, y: f32, z: f32| [x, y, z];
    let cube = [
        c(-1.0, 0.0, -1.0),
        c(1.0, 0.0, -1.0),
        c(1.0, 2.0, -1.0),
        c(-1.0, 2.0, -1.0),
        c(-1.0, 0.0, 1.0),
        c(1.0, 0.0, 1.0),
        c(1.0, 2.0, 1.0),
        c(-1.0, 2.0, 1.0),
    ];
    let faces: [[u16; 4]; 5] = [
        [0, 3, 2, 1], // -z
        [1, 2, 6, 5], // +x
        [5, 6, 7, 4], // +z
        [4, 7, 3, 0], // -x
        [3, 7, 6, 2], // +y
    ];
    for f in faces {
        let base = p.len() as u16;
        for &v in &f {
            p.push(cube[v as usize]);
        }
        idx.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
    }
    let mut buf = Vec::new();
    for v in &p {
        for x in v {
            buf.extend(x.to_le_bytes());
        }
    }
    let pos_len = buf.len();
    for i in &idx {
        buf.extend(i.to_le_bytes());
    }
    while buf.len() % 4 != 0 {
        buf.push(0);
    }
    let (lo, hi) = ([-20.0, 0.0, -20.0], [20.0, 2.0, 20.0]);
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0],"extras":{scene_extras}}}],
        "nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":{n},"type":"VEC3","min":{lo:?},"max":{hi:?}}},
                     {{"bufferView":1,"componentType":5123,"count":{m},"type":"SCALAR"}}],
        "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{il}}}],
        "buffers":[{{"byteLength":{bl},"uri":"data:application/octet-stream;base64,{b64}"}}]}}"#,
        n = p.len(),
        m = idx.len(),
        il = idx.len() * 2,
        bl = buf.len(),
        b64 = engine_tests::base64(&buf),
    )
    .into_bytes()
}

fn camera() -> Camera {
    let eye = Vec3::new(4.0, 3.0, -5.0);
    let d = Vec3::new(0.0, 1.0, 0.0) - eye;
    Camera::new(eye, d.x.atan2(d.z), d.y.atan2(d.x.hypot(d.z)))
}

/// Mean sRGB luma (0..1) of a 7x7 patch around where `world` is drawn.
fn luma_at(img: &image::RgbaImage, cam: &Camera, world: Vec3) -> f32 {
    let clip = cam.projection(W as f32 / H as f32) * cam.view() * Vec4::from((world, 1.0));
    let ndc = clip.truncate() / clip.w;
    let (px, py) = (
        ((ndc.x * 0.5 + 0.5) * W as f32) as i32,
        ((0.5 - ndc.y * 0.5) * H as f32) as i32,
    );
    let mut sum = 0.0;
    let mut n = 0.0;
    for y in py - 3..=py + 3 {
        for x in px - 3..=px + 3 {
            let p = img.get_pixel(x as u32, y as u32);
            sum += (0.2126 * f32::from(p[0]) + 0.7152 * f32::from(p[1]) + 0.0722 * f32::from(p[2]))
                / 255.0;
            n += 1.0;
        }
    }
    sum / n
}

/// Lumas of the cube's top, its -z face and its +x face.
fn faces(extras: &str, backend: Backend) -> ([f32; 3], image::RgbaImage) {
    let scene = scene::load_scene_bytes("unlit.gltf", &unlit_map(extras)).expect("the map loads");
    let mut r = HeadlessRenderer::new(scene, backend, W, H).expect("a renderer");
    let cam = camera();
    let img = r.render(cam, 2, None).expect("a frame");
    let points = [
        Vec3::new(0.2, 2.0, -0.2),
        Vec3::new(0.0, 1.0, -1.0),
        Vec3::new(1.0, 1.0, 0.0),
    ];
    (points.map(|p| luma_at(&img, &cam, p)), img)
}

fn spread(l: &[f32]) -> f32 {
    let max = l.iter().copied().fold(f32::MIN, f32::max);
    let min = l.iter().copied().fold(f32::MAX, f32::min);
    max - min
}

fn unlit_map_keeps_contrast(backend: Backend) {
    let (lit, img) = faces("{}", backend);
    let (flat, _) = faces(
        r#"{"sun": false, "ambient_sky": [0.1, 0.11, 0.13], "ambient_ground": [0.1, 0.11, 0.13]}"#,
        backend,
    );
    eprintln!("{backend}: default environment: {lit:?}; flat, no sun: {flat:?}");
    // Every pair of the cube's faces differs by a visible step with the default.
    for i in 0..3 {
        for j in i + 1..3 {
            assert!(
                (lit[i] - lit[j]).abs() > 0.04,
                "faces {i} and {j} look alike: {lit:?}"
            );
        }
    }
    assert!(
        spread(&lit) > 3.0 * spread(&flat).max(0.01),
        "{lit:?} vs {flat:?}"
    );
    // The golden of the default look.
    let rgb = image::DynamicImage::ImageRgba8(img).to_rgb8();
    match golden::check("unlit_map_final", &rgb, backend) {
        Ok((mean, p99)) => eprintln!("golden on {backend}: FLIP mean {mean:.5}, p99 {p99:.5}"),
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn a_map_without_lights_keeps_contrast_between_its_faces() {
    unlit_map_keeps_contrast(Backend::Vulkan);
}

#[test]
fn a_map_without_lights_keeps_contrast_between_its_faces_gl() {
    unlit_map_keeps_contrast(Backend::Gl);
}

#[test]
fn bad_environment_extras_are_errors_naming_the_key() {
    let e = scene::load_scene_bytes("unlit.gltf", &unlit_map(r#"{"sun": {"intensity": -1}}"#))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unlit.gltf") && e.contains("sun.intensity"),
        "{e}"
    );
}
