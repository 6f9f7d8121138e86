//! Transparent (glTF `BLEND`) surfaces through the forward pass, and `MASK` alpha testing in
//! the G-buffer, on lavapipe (or any adapter wgpu finds). A 50 % blue glass pane in front of a
//! lit wall tints the wall by exactly the over operator (checked in the HDR frame against the
//! pane rendered alone over nothing), leaves a bright object behind it visible and its depth
//! in the depth buffer, does not reach the G-buffer (albedo debug view unchanged); two
//! overlapping panes blend back to front whatever order they are submitted in; a pane 2 cm in
//! front of the wall fades by the soft-fade ramp; a MASK quad below its cutoff is discarded
//! and one above it is drawn. Set `FORWARD_DUMP=dir` to write the frames as PNGs.

use engine_client::render::gpu_scene::{DrawCmd, GpuScene, upload_mesh, upload_scene};
use engine_client::render::passes::forward::DEFAULT_SOFT_FADE;
use engine_client::render::readback::read_f32;
use engine_client::render::{Camera, DebugView, Features, FrameDesc, FrameEnv, Renderer};
use engine_client::scene::{AlphaMode, Light, LightKind, Material, Vertex};
use glam::{Vec3, Vec4};

const W: u32 = 192;
const H: u32 = 108;

/// Adds a quad `corner + s·u + t·w` (s, t in 0..1) as its own mesh data.
fn quad(corner: Vec3, u: Vec3, w: Vec3) -> (Vec<Vertex>, Vec<u32>) {
    let n = u.cross(w).normalize();
    let t = u.normalize();
    let v = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
        .into_iter()
        .map(|(s, r)| Vertex {
            position: (corner + u * s + w * r).to_array(),
            normal: n.to_array(),
            tangent: [t.x, t.y, t.z, 1.0],
            uv: [s, r],
        })
        .collect();
    (v, vec![0, 1, 2, 0, 2, 3])
}

/// A quad facing the camera (normal −z) at depth `z`, spanning `x0..x1` × `y0..y1`.
fn facing(z: f32, (x0, x1): (f32, f32), (y0, y1): (f32, f32)) -> (Vec<Vertex>, Vec<u32>) {
    quad(
        Vec3::new(x0, y0, z),
        Vec3::Y * (y1 - y0),
        Vec3::X * (x1 - x0),
    )
}

fn material(name: &str, color: [f32; 4], alpha_mode: AlphaMode) -> Material {
    Material {
        name: name.into(),
        diffuse_color: color,
        specular: 0.0,
        alpha_mode,
        double_sided: true,
        ..Material::default_material()
    }
}

// Meshes (and draws) of the test scene.
const WALL: u32 = 0;
const OBJECT: u32 = 1;
const PANE_A: u32 = 2;
const PANE_B: u32 = 3;
const MASK_LOW: u32 = 4;
const MASK_HIGH: u32 = 5;
const PANE_NEAR_WALL: u32 = 6;
/// Opacity of both panes.
const ALPHA: f32 = 0.5;

struct Rig {
    renderer: Renderer,
    scene: GpuScene,
    counts: Vec<u32>,
    lights: Vec<Light>,
}

fn rig() -> Rig {
    let renderer = Renderer::new_headless(engine_client::render::Backend::Auto, W, H)
        .expect("a wgpu adapter (lavapipe) is required");
    let meshes = [
        facing(10.0, (-9.0, 9.0), (-6.0, 6.0)),
        // The bright object, behind pane A.
        facing(8.0, (1.5, 3.5), (-1.0, 1.0)),
        // Pane A (blue) covers |x/z| < 0.6, |y/z| < 0.3; pane B (red) -0.6 < x/z < 0.
        facing(5.0, (-3.0, 3.0), (-1.5, 1.5)),
        facing(4.0, (-2.4, 0.0), (-1.0, 1.0)),
        // MASK quads below the panes: y/z in -0.43..-0.33.
        facing(6.0, (-1.0, 1.0), (-2.6, -2.0)),
        facing(6.0, (2.0, 4.0), (-2.6, -2.0)),
        // Blue glass 2 cm in front of the wall.
        facing(9.98, (-3.0, 3.0), (-1.5, 1.5)),
    ];
    let counts = meshes.iter().map(|m| m.1.len() as u32).collect();
    let gpu_meshes = meshes
        .iter()
        .map(|(v, i)| upload_mesh(&renderer.gpu.device, "forward test", v, i))
        .collect();
    let mut object = material("object", [1.0; 4], AlphaMode::Opaque);
    object.emissive = [1.0, 1.0, 1.0];
    let materials = [
        material("wall", [0.8, 0.8, 0.8, 1.0], AlphaMode::Opaque),
        object,
        material("blue glass", [0.0, 0.0, 1.0, ALPHA], AlphaMode::Blend),
        material("red glass", [1.0, 0.0, 0.0, ALPHA], AlphaMode::Blend),
        material(
            "mask low",
            [0.0, 1.0, 0.0, 0.3],
            AlphaMode::Mask { cutoff: 0.5 },
        ),
        material(
            "mask high",
            [0.0, 1.0, 0.0, 0.8],
            AlphaMode::Mask { cutoff: 0.5 },
        ),
        material("blue glass 2", [0.0, 0.0, 1.0, ALPHA], AlphaMode::Blend),
    ];
    let scene = upload_scene(
        &renderer.gpu.device,
        &renderer.gpu.queue,
        &renderer.gbuffer.material_layout,
        gpu_meshes,
        &[],
        &materials,
    );
    let lights = vec![Light {
        name: "sun".into(),
        kind: LightKind::Directional,
        color: [1.0, 1.0, 1.0],
        intensity: 1.0,
        range: None,
        position: [0.0; 3],
        direction: [0.0, 0.0, 1.0],
    }];
    Rig {
        renderer,
        scene,
        counts,
        lights,
    }
}

fn features() -> Features {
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

/// One frame's readbacks.
struct Frame {
    hdr: Vec<f32>,
    depth: Vec<f32>,
    albedo: Vec<f32>,
    output: image::RgbaImage,
}

impl Frame {
    fn hdr(&self, (x, y): (u32, u32)) -> Vec4 {
        let i = ((y * W + x) * 4) as usize;
        Vec4::from_slice(&self.hdr[i..i + 4])
    }

    fn albedo(&self, (x, y): (u32, u32)) -> Vec4 {
        let i = ((y * W + x) * 4) as usize;
        Vec4::from_slice(&self.albedo[i..i + 4])
    }

    fn depth(&self, (x, y): (u32, u32)) -> f32 {
        self.depth[(y * W + x) as usize]
    }
}

impl Rig {
    fn render(&mut self, name: &str, meshes: &[u32], debug_view: Option<DebugView>) -> Frame {
        let draws: Vec<DrawCmd> = meshes
            .iter()
            .map(|&m| DrawCmd {
                mesh: m,
                material: m,
                first_index: 0,
                index_count: self.counts[m as usize],
                object: 0,
            })
            .collect();
        let desc = FrameDesc {
            camera: Camera::new(Vec3::ZERO, 0.0, 0.0),
            env: FrameEnv::default(),
            scene: &self.scene,
            octree: None,
            draws: &draws,
            objects: &[],
            joints: &[],
            lights: &self.lights,
            hud: None,
            debug_view,
            features: features(),
        };
        self.renderer.reset_history();
        self.renderer.render(&desc).expect("frame renders");
        let g = &self.renderer.gpu;
        let t = &self.renderer.targets;
        let output = self.renderer.read_output().expect("readback");
        if let Ok(dir) = std::env::var("FORWARD_DUMP") {
            let _ = output.save(format!("{dir}/{name}.png"));
        }
        Frame {
            hdr: read_f32(g, &t.hdr[0].texture).expect("hdr").0,
            depth: read_f32(g, &t.gbuffer.depth.texture).expect("depth").0,
            albedo: read_f32(g, &t.gbuffer.albedo.texture).expect("albedo").0,
            output,
        }
    }

    /// The pixel the view ray through `(x/z, y/z)` hits.
    fn pixel(&self, rx: f32, ry: f32) -> (u32, u32) {
        let clip = self.renderer.uniforms().view_proj_matrix() * Vec4::new(rx, ry, 1.0, 1.0);
        let ndc = clip.truncate() / clip.w;
        let x = (ndc.x * 0.5 + 0.5) * W as f32;
        let y = (0.5 - ndc.y * 0.5) * H as f32;
        (x as u32, y as u32)
    }
}

fn assert_close(what: &str, got: Vec4, want: Vec4) {
    let d = (got - want).truncate().abs();
    let tol = 0.01 + 0.02 * want.truncate().abs();
    assert!(d.cmple(tol).all(), "{what}: got {got:?}, expected {want:?}");
}

#[test]
fn transparent_panes_blend_forward_and_mask_is_alpha_tested() {
    let mut rig = rig();
    let all_opaque = [WALL, OBJECT, MASK_LOW, MASK_HIGH];
    let base = rig.render("base", &all_opaque, None);
    let p_wall = rig.pixel(-0.75, 0.35);
    let p_a = rig.pixel(0.1, 0.05);
    let p_obj = rig.pixel(0.3, 0.0);
    let p_ab = rig.pixel(-0.3, 0.0);
    let p_mask_low = rig.pixel(0.0, -0.38);
    let p_mask_high = rig.pixel(0.5, -0.38);

    let wall = base.hdr(p_a);
    let object = base.hdr(p_obj);
    assert!(wall.x > 0.3, "the wall is lit: {wall:?}");
    assert!(object.x > 2.0 * wall.x, "the object is bright: {object:?}");
    assert_close("same wall everywhere", base.hdr(p_wall), wall);

    // MASK: opacity 0.3 < cutoff 0.5 discarded (the wall's albedo shows), 0.8 drawn.
    let low = base.albedo(p_mask_low);
    let high = base.albedo(p_mask_high);
    let wall_albedo = base.albedo(p_a);
    assert!(wall_albedo.x > 0.5, "{wall_albedo:?}");
    assert_eq!(low, wall_albedo, "masked-out quad is not in the G-buffer");
    assert!(
        high.x < 0.02 && high.y > 0.98,
        "quad above the cutoff is drawn: {high:?}"
    );

    // Each pane alone over nothing: its own premultiplied contribution (background 0).
    let empty = rig.render("empty", &[], None);
    let background = empty.hdr(p_a);
    assert!(background.truncate().length() < 1e-3, "{background:?}");
    let a_alone = rig.render("a_alone", &[PANE_A], None);
    let b_alone = rig.render("b_alone", &[PANE_B], None);
    let term_a = a_alone.hdr(p_a);
    let term_b = b_alone.hdr(p_ab);
    assert!(term_a.z > 0.05 && term_a.x < 1e-3, "blue pane: {term_a:?}");
    assert!(term_b.x > 0.05 && term_b.z < 1e-3, "red pane: {term_b:?}");
    assert_close("pane A is uniform", a_alone.hdr(p_ab), term_a);
    let k = 1.0 - ALPHA;

    // Both panes, submitted front (B) before back (A): sorted back to front anyway.
    let mut scene = vec![WALL, OBJECT, PANE_B, PANE_A];
    let front_first = rig.render("panes_b_then_a", &scene, None);
    // (a) The wall behind A is tinted: exactly A over the wall.
    assert_close("A over the wall", front_first.hdr(p_a), term_a + k * wall);
    // (b) The object behind A is still there (A wrote no depth).
    assert_close(
        "A over the object",
        front_first.hdr(p_obj),
        term_a + k * object,
    );
    assert_eq!(front_first.depth(p_obj), base.depth(p_obj));
    assert_eq!(front_first.depth(p_ab), base.depth(p_ab));
    // (d) B over (A over the wall), not A over (B over the wall).
    let over = term_b + k * (term_a + k * wall);
    let wrong = term_a + k * (term_b + k * wall);
    assert!((over - wrong).truncate().abs().max_element() > 0.05);
    assert_close("B over A over the wall", front_first.hdr(p_ab), over);
    scene.swap(2, 3);
    let back_first = rig.render("panes_a_then_b", &scene, None);
    assert_close(
        "submission order does not matter",
        back_first.hdr(p_ab),
        front_first.hdr(p_ab),
    );

    // (a) in the final frame: between the wall-only colour and pure blue.
    let plain = base.output.get_pixel(p_a.0, p_a.1).0;
    let tinted = front_first.output.get_pixel(p_a.0, p_a.1).0;
    assert!(
        tinted[0] < plain[0] && tinted[1] < plain[1] && tinted[0] > 20 && tinted[1] > 20,
        "wall still shows through, darker in red and green: {plain:?} → {tinted:?}"
    );
    assert!(
        tinted[2] > tinted[0] + 20,
        "tinted blue: {plain:?} → {tinted:?}"
    );
    let outside = front_first.output.get_pixel(p_wall.0, p_wall.1).0;
    assert_eq!(
        outside,
        base.output.get_pixel(p_wall.0, p_wall.1).0,
        "no tint outside the panes"
    );

    // (c) The G-buffer albedo debug view does not show the panes.
    let albedo_base = rig.render("albedo_base", &[WALL, OBJECT], Some(DebugView::Albedo));
    let albedo_panes = rig.render(
        "albedo_panes",
        &[WALL, OBJECT, PANE_A, PANE_B],
        Some(DebugView::Albedo),
    );
    let differing = albedo_base
        .output
        .pixels()
        .zip(albedo_panes.output.pixels())
        .filter(|(p, q)| p.0 != q.0)
        .count();
    assert_eq!(differing, 0, "panes changed the albedo debug view");

    // Soft fade: 2 cm in front of the wall the pane's opacity is 0.5 × 0.02 / fade distance;
    // blue glass adds no red, so red keeps (1 − opacity) of the wall.
    let near = rig.render("pane_near_wall", &[WALL, PANE_NEAR_WALL], None);
    let opacity = ALPHA * (0.02 / DEFAULT_SOFT_FADE).min(1.0);
    let red = near.hdr(p_a).x / wall.x;
    assert!(
        (red - (1.0 - opacity)).abs() < 0.05,
        "soft fade: red kept {red}, expected {}",
        1.0 - opacity
    );
    let far_red = front_first.hdr(p_a).x / wall.x;
    assert!((far_red - k).abs() < 0.02, "{far_red}");
}
