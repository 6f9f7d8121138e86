//! The light and G-buffer passes against the analytic model (`render::shading`) on a synthetic
//! scene: the light buffer equals a brute-force loop over every light for every pixel; the
//! falloff is exactly zero at the radius and matches the formula at half radius; a directional
//! light on a plane gives N·L; the phong-packed byte round-trips through the G-buffer; a shadowed
//! spot light darkens what an occluder hides; no adapter gives a clear error.

use std::sync::{Mutex, OnceLock};

use engine_client::render::gpu_scene::{DrawCmd, GpuScene, upload_mesh, upload_scene};
use engine_client::render::readback::read_f32;
use engine_client::render::shading::{
    Falloff, Surface, light_contribution, oct_decode, pack_phong, unpack_phong,
};
use engine_client::render::{
    Camera, Features, FrameDesc, FrameEnv, Gpu, LightSet, RenderError, Renderer,
};
use engine_client::scene::{Light, LightKind, Material, Vertex};
use glam::{Mat4, Vec2, Vec3};

const W: u32 = 192;
const H: u32 = 108;

fn renderer() -> &'static Mutex<Renderer> {
    static R: OnceLock<Mutex<Renderer>> = OnceLock::new();
    R.get_or_init(|| {
        Mutex::new(
            Renderer::new_headless(engine_client::render::Backend::Auto, W, H)
                .expect("a headless adapter"),
        )
    })
}

fn no_post() -> Features {
    Features {
        shadows: false,
        ssao: false,
        bloom: false,
        motion_blur: false,
        dof: false,
        skybox: false,
        particles: false,
        edge_aa: false,
    }
}

/// Adds a quad `corner + s·u + t·v` (s, t in 0..1), counter-clockwise around `u × v`.
fn quad(v: &mut Vec<Vertex>, i: &mut Vec<u32>, corner: Vec3, u: Vec3, w: Vec3) {
    let n = u.cross(w).normalize();
    let t = u.normalize();
    let base = v.len() as u32;
    for (s, r) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
        let p = corner + u * s + w * r;
        v.push(Vertex {
            position: p.to_array(),
            normal: n.to_array(),
            tangent: [t.x, t.y, t.z, 1.0],
            uv: [s, r],
        });
    }
    i.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
}

/// An axis-aligned box with outward faces.
fn cuboid(v: &mut Vec<Vertex>, i: &mut Vec<u32>, min: Vec3, max: Vec3) {
    let d = max - min;
    let (x, y, z) = (Vec3::X * d.x, Vec3::Y * d.y, Vec3::Z * d.z);
    quad(v, i, min, z, x); // bottom (-y)... u × v = z × x = +y, flip below
    let top = min + y;
    let last = i.len() - 6;
    // The bottom quad faces +y as built; reverse it to face down.
    i[last..].reverse();
    quad(v, i, top, z, x);
    quad(v, i, min, x, y); // -z face: x × y = +z, reverse
    let last = i.len() - 6;
    i[last..].reverse();
    quad(v, i, min + z, x, y);
    quad(v, i, min, y, z); // -x face: y × z = +x, reverse
    let last = i.len() - 6;
    i[last..].reverse();
    quad(v, i, min + x, y, z);
}

struct TestScene {
    gpu: GpuScene,
    draws: Vec<DrawCmd>,
}

/// A 40 m floor at y = 0 and, with `boxes`, three boxes; one material.
fn scene(r: &Renderer, boxes: bool, material: Material) -> TestScene {
    let (mut v, mut i) = (Vec::new(), Vec::new());
    quad(
        &mut v,
        &mut i,
        Vec3::new(-20.0, 0.0, -20.0),
        Vec3::Z * 40.0,
        Vec3::X * 40.0,
    );
    if boxes {
        cuboid(
            &mut v,
            &mut i,
            Vec3::new(-4.0, 0.0, 2.0),
            Vec3::new(-2.0, 3.0, 4.0),
        );
        cuboid(
            &mut v,
            &mut i,
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(2.0, 1.0, 0.0),
        );
        cuboid(
            &mut v,
            &mut i,
            Vec3::new(3.0, 0.0, 5.0),
            Vec3::new(6.0, 2.0, 6.0),
        );
    }
    let mesh = upload_mesh(&r.gpu.device, "test", &v, &i);
    let count = mesh.index_count;
    let gpu = upload_scene(
        &r.gpu.device,
        &r.gpu.queue,
        &r.gbuffer.material_layout,
        vec![mesh],
        &[],
        &[material],
    );
    TestScene {
        gpu,
        draws: vec![DrawCmd {
            mesh: 0,
            material: 0,
            first_index: 0,
            index_count: count,
            object: 0,
        }],
    }
}

fn camera() -> Camera {
    Camera::new(Vec3::new(0.0, 7.0, -13.0), 0.0, -30f32.to_radians())
}

fn render(r: &mut Renderer, s: &TestScene, lights: &[Light], features: Features) {
    let desc = FrameDesc {
        camera: camera(),
        env: FrameEnv::default(),
        scene: &s.gpu,
        octree: None,
        draws: &s.draws,
        objects: &[],
        joints: &[],
        lights,
        hud: None,
        debug_view: None,
        features,
    };
    r.render(&desc).expect("frame");
}

fn point(pos: Vec3, radius: f32, color: Vec3) -> Light {
    Light {
        name: "p".into(),
        kind: LightKind::Point,
        color: color.to_array(),
        intensity: 1.0,
        range: Some(radius),
        position: pos.to_array(),
        direction: [0.0, -1.0, 0.0],
    }
}

fn spot(pos: Vec3, dir: Vec3, radius: f32, color: Vec3) -> Light {
    Light {
        name: "s".into(),
        kind: LightKind::Spot {
            inner_cone: 0.3,
            outer_cone: 0.6,
        },
        color: color.to_array(),
        intensity: 1.0,
        range: Some(radius),
        position: pos.to_array(),
        direction: dir.normalize().to_array(),
    }
}

fn directional(dir: Vec3, color: Vec3) -> Light {
    Light {
        name: "d".into(),
        kind: LightKind::Directional,
        color: color.to_array(),
        intensity: 1.0,
        range: None,
        position: [0.0; 3],
        direction: dir.normalize().to_array(),
    }
}

/// What the GPU wrote: per pixel the reconstructed surface (None for sky) and the light value.
struct Readback {
    surfaces: Vec<Option<Surface>>,
    light: Vec<[f32; 4]>,
    material: Vec<f32>,
}

fn read(r: &Renderer) -> Readback {
    let t = &r.targets;
    let (depth, _) = read_f32(&r.gpu, &t.gbuffer.depth.texture).unwrap();
    let (normals, _) = read_f32(&r.gpu, &t.gbuffer.normals.texture).unwrap();
    let (material, _) = read_f32(&r.gpu, &t.gbuffer.material.texture).unwrap();
    let (light, _) = read_f32(&r.gpu, &t.light.texture).unwrap();
    let u = r.uniforms();
    let mut surfaces = Vec::new();
    for y in 0..H as usize {
        for x in 0..W as usize {
            let k = y * W as usize + x;
            if depth[k] >= 1.0 {
                surfaces.push(None);
                continue;
            }
            let uv = [(x as f32 + 0.5) / W as f32, (y as f32 + 0.5) / H as f32];
            let (specular, exponent_index) = unpack_phong((material[k] * 255.0).round() as u8);
            surfaces.push(Some(Surface {
                position: u.view_position(uv, depth[k]),
                normal: oct_decode(Vec2::new(normals[k * 4], normals[k * 4 + 1])),
                specular,
                exponent_index,
            }));
        }
    }
    Readback {
        surfaces,
        light: light
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect(),
        material,
    }
}

struct Lcg(u64);
impl Lcg {
    fn f(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f()
    }
}

fn shiny() -> Material {
    Material {
        specular: 0.9,
        exponent_index: 1,
        ..Material::default_material()
    }
}

#[test]
fn light_volumes_equal_a_brute_force_loop_over_all_lights() {
    let mut r = renderer().lock().unwrap_or_else(|e| e.into_inner());
    let s = scene(&r, true, shiny());
    let mut rng = Lcg(7);
    let mut lights = Vec::new();
    for _ in 0..24 {
        let p = Vec3::new(
            rng.range(-12.0, 12.0),
            rng.range(0.3, 4.0),
            rng.range(-8.0, 14.0),
        );
        let c = Vec3::new(
            rng.range(0.1, 0.6),
            rng.range(0.1, 0.6),
            rng.range(0.1, 0.6),
        );
        lights.push(point(p, rng.range(2.0, 7.0), c));
    }
    // One light around the camera: its sphere contains the eye.
    lights.push(point(Vec3::new(0.5, 6.5, -12.0), 9.0, Vec3::splat(0.4)));
    for _ in 0..8 {
        let p = Vec3::new(
            rng.range(-10.0, 10.0),
            rng.range(3.0, 6.0),
            rng.range(-6.0, 12.0),
        );
        let d = Vec3::new(rng.range(-0.5, 0.5), -1.0, rng.range(-0.5, 0.5));
        lights.push(spot(
            p,
            d,
            rng.range(5.0, 9.0),
            Vec3::splat(rng.range(0.2, 0.8)),
        ));
    }
    lights.push(directional(
        Vec3::new(0.3, -1.0, 0.4),
        Vec3::new(0.3, 0.28, 0.25),
    ));
    render(&mut r, &s, &lights, no_post());
    assert_eq!(
        r.light.draw_calls(),
        3,
        "points, spots and directionals: one draw each"
    );
    let g = read(&r);
    // Every light, culled or not, converted for the same view.
    let all = LightSet::build(
        lights.iter(),
        r.uniforms().view_matrix(),
        camera().position,
        false,
    );
    let (mut worst, mut lit, mut covered) = (0.0f32, 0, 0);
    for (k, s) in g.surfaces.iter().enumerate() {
        let Some(s) = s else {
            assert_eq!(g.light[k], [0.0; 4], "sky pixel {k} was lit");
            continue;
        };
        covered += 1;
        let mut want = [0.0f32; 4];
        for l in &all.view_lights {
            let c = light_contribution(s, l);
            for ch in 0..4 {
                want[ch] += c[ch];
            }
        }
        if want[0] + want[1] + want[2] > 0.01 {
            lit += 1;
        }
        for ch in 0..4 {
            let err = (g.light[k][ch] - want[ch]).abs() / want[ch].abs().max(1.0);
            worst = worst.max(err);
            assert!(
                err <= 1.0 / 255.0,
                "pixel {} {} channel {ch}: gpu {:?} cpu {want:?}",
                k % W as usize,
                k / W as usize,
                g.light[k]
            );
        }
    }
    assert!(
        covered > (W * H / 2) as usize && lit > (W * H / 4) as usize,
        "{covered} {lit}"
    );
    eprintln!("max relative error {worst:.5} over {covered} pixels ({lit} lit)");
}

#[test]
fn falloff_is_zero_at_the_radius_and_matches_the_formula_at_half_radius() {
    let mut r = renderer().lock().unwrap_or_else(|e| e.into_inner());
    let s = scene(&r, false, Material::default_material());
    let (pos, radius) = (Vec3::new(0.0, 1.0, -2.0), 6.0);
    let c = Vec3::new(1.0, 0.5, 0.25);
    render(&mut r, &s, &[point(pos, radius, c)], no_post());
    let g = read(&r);
    let view = r.uniforms().view_matrix();
    let inv = view.inverse();
    let f = Falloff::for_radius(radius);
    let (mut outside, mut half) = (0, 0);
    for (k, s) in g.surfaces.iter().enumerate() {
        let Some(s) = s else { continue };
        let world = inv.transform_point3(s.position);
        let d = world.distance(pos);
        if d >= radius {
            outside += 1;
            assert_eq!(g.light[k], [0.0; 4], "lit beyond the radius at d = {d}");
        } else if (d - radius * 0.5).abs() < 0.05 {
            half += 1;
            let ndl = (pos - world).normalize().y;
            let want = c * ndl * f.attenuation(d);
            for ch in 0..3 {
                assert!(
                    (g.light[k][ch] - want[ch]).abs() <= 1.0 / 255.0,
                    "d = {d}: {} vs {}",
                    g.light[k][ch],
                    want[ch]
                );
            }
        }
    }
    assert!(outside > 1000 && half > 20, "{outside} {half}");
    // The formula itself: ((w − d²)/w) / (kc + kq d²) with w = r².
    let d = radius * 0.5;
    let expected = (1.0 - 0.25) / (1.0 + f.kq * d * d);
    assert!((f.attenuation(d) - expected).abs() < 1e-6);
    assert_eq!(f.attenuation(radius), 0.0);
}

#[test]
fn a_directional_light_on_a_plane_gives_n_dot_l() {
    let mut r = renderer().lock().unwrap_or_else(|e| e.into_inner());
    let s = scene(
        &r,
        false,
        Material {
            specular: 0.0,
            ..Material::default_material()
        },
    );
    let dir = Vec3::new(0.4, -0.8, 0.3).normalize();
    render(&mut r, &s, &[directional(dir, Vec3::ONE)], no_post());
    let g = read(&r);
    let ndl = -dir.y;
    let mut n = 0;
    for (k, s) in g.surfaces.iter().enumerate() {
        if s.is_none() {
            continue;
        }
        n += 1;
        for ch in 0..3 {
            assert!(
                (g.light[k][ch] - ndl).abs() <= 1.0 / 255.0,
                "{:?} vs {ndl}",
                g.light[k]
            );
        }
        assert!(
            g.light[k][3].abs() <= 1.0 / 255.0,
            "no specular without specular intensity"
        );
    }
    assert!(n > (W * H / 2) as usize);
}

#[test]
fn phong_packing_round_trips_through_the_gbuffer() {
    let mut r = renderer().lock().unwrap_or_else(|e| e.into_inner());
    for (spec, index) in [(0.8f32, 3u8), (0.3, 0), (1.0, 2), (0.0, 1)] {
        let s = scene(
            &r,
            false,
            Material {
                specular: spec,
                exponent_index: index,
                ..Material::default_material()
            },
        );
        render(&mut r, &s, &[], no_post());
        let g = read(&r);
        // Without a detail map the modulation is neutral: the gloss G = 0.5.
        let gloss = 0.5f32;
        let want = pack_phong(spec * gloss, u32::from(index));
        let k = g.surfaces.iter().position(Option::is_some).unwrap();
        let byte = (g.material[k] * 255.0).round() as u8;
        assert_eq!(byte, want, "spec {spec} index {index}");
        assert_eq!(unpack_phong(byte).1, u32::from(index));
    }
}

#[test]
fn a_shadowed_spot_light_is_blocked_by_an_occluder() {
    let mut r = renderer().lock().unwrap_or_else(|e| e.into_inner());
    let s = scene(&r, true, Material::default_material());
    // From the left and above the 1 m box at x∈[1,2], z∈[-1,0]: its shadow falls on the floor
    // at x∈[2,3] (visible from the camera), while the floor in front of the box stays lit.
    let pos = Vec3::new(-1.0, 4.0, -0.5);
    let mut l = spot(pos, Vec3::new(2.5, 0.0, -0.5) - pos, 8.0, Vec3::ONE);
    l.intensity = 100.0;
    let lights = [l];
    let mut check = |shadows: bool| {
        let features = Features {
            shadows,
            ..no_post()
        };
        render(&mut r, &s, &lights, features);
        let g = read(&r);
        let inv = r.uniforms().view_matrix().inverse();
        let (mut shadowed, mut lit) = (Vec::new(), Vec::new());
        for (k, s) in g.surfaces.iter().enumerate() {
            let Some(s) = s else { continue };
            let p = inv.transform_point3(s.position);
            if p.y.abs() > 0.01 {
                continue;
            }
            if (2.2..2.8).contains(&p.x) && (-0.8..-0.2).contains(&p.z) {
                shadowed.push(g.light[k][0]);
            } else if (2.2..2.8).contains(&p.x) && (-2.0..-1.5).contains(&p.z) {
                lit.push(g.light[k][0]);
            }
        }
        assert!(
            shadowed.len() >= 8 && lit.len() >= 8,
            "{} {}",
            shadowed.len(),
            lit.len()
        );
        (shadowed, lit)
    };
    let (shadowed, lit) = check(true);
    for v in &shadowed {
        assert!(*v < 0.01, "shadowed floor lit: {v}");
    }
    for v in &lit {
        assert!(*v > 0.2, "floor in the cone dark: {v}");
    }
    // Without shadow maps the same floor is lit.
    let (unshadowed, _) = check(false);
    for v in &unshadowed {
        assert!(*v > 0.2, "floor without shadows dark: {v}");
    }
    assert_eq!(r.last_lights.shadow_view_proj.len(), 0);
}

#[test]
fn a_turning_camera_gives_the_sky_its_rotation_velocity() {
    let mut r = renderer().lock().unwrap_or_else(|e| e.into_inner());
    let s = scene(&r, false, Material::default_material());
    // Looking up over the floor's far edge so the top of the frame is sky; turn 2° between
    // frames and pitch a little, so both velocity components are non-zero.
    let from = Camera::new(Vec3::new(0.0, 2.0, -13.0), 0.0, 0.15);
    let to = Camera::new(Vec3::new(0.0, 2.0, -13.0), 2f32.to_radians(), 0.17);
    let features = Features {
        skybox: true,
        ..no_post()
    };
    r.reset_history();
    for camera in [from, to] {
        let desc = FrameDesc {
            camera,
            env: FrameEnv::default(),
            scene: &s.gpu,
            octree: None,
            draws: &s.draws,
            objects: &[],
            joints: &[],
            lights: &[],
            hud: None,
            debug_view: None,
            features,
        };
        r.render(&desc).expect("frame");
    }
    let prev = Mat4::from_cols_array_2d(&r.uniforms().prev_view_proj);
    let cur_inv = r.uniforms().view_proj_matrix().inverse();
    let t = &r.targets;
    let (depth, _) = read_f32(&r.gpu, &t.gbuffer.depth.texture).unwrap();
    let (velocity, channels) = read_f32(&r.gpu, &t.gbuffer.velocity.texture).unwrap();
    let eye = to.position;
    let (mut sky, mut worst) = (0usize, 0.0f32);
    for y in 0..H as usize {
        for x in 0..W as usize {
            let k = y * W as usize + x;
            if depth[k] < 1.0 {
                continue;
            }
            sky += 1;
            let ndc = Vec2::new(
                (x as f32 + 0.5) / W as f32 * 2.0 - 1.0,
                1.0 - (y as f32 + 0.5) / H as f32 * 2.0,
            );
            let far = cur_inv.project_point3(ndc.extend(1.0));
            let p = prev * (far - eye).extend(0.0);
            let want = (ndc - p.truncate().truncate() / p.w) * Vec2::new(0.5, -0.5);
            let got = Vec2::new(velocity[k * channels], velocity[k * channels + 1]);
            // 2° of yaw at 80° horizontal FOV is about 2 % of the screen width.
            assert!(got.x.abs() > 0.005, "sky pixel ({x},{y}) not moving: {got}");
            worst = worst.max((got - want).length() / want.length());
        }
    }
    assert!(sky > (W * H / 8) as usize, "only {sky} sky pixels");
    assert!(worst < 0.02, "sky velocity off by {:.1} %", worst * 100.0);
}

#[test]
fn no_adapter_is_a_clear_error() {
    match Gpu::with_backends(wgpu_backend_none()) {
        Err(e @ RenderError::NoAdapter { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("no usable GPU adapter") && msg.contains("lavapipe"),
                "{msg}"
            );
        }
        Err(other) => panic!("unexpected error {other}"),
        Ok(gpu) => panic!("found an adapter on no backend: {:?}", gpu.info),
    }
}

/// A backend set with nothing behind it on this platform.
fn wgpu_backend_none() -> engine_client::render::gpu::Backends {
    engine_client::render::gpu::Backends::METAL
}
