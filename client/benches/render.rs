//! The deferred renderer's benchmark, all in one run at 640×360 on the default adapter
//! (lavapipe in CI), timed with GPU timestamp queries. Prints `RESULT <name> <value>` lines:
//!
//! - the light pass against a naive forward pass (every light per fragment) over the same
//!   scene and camera at 64 point lights (goal: ratio ≤ 0.20);
//! - light-pass time at 16/32/64/128 lights of a fixed radius (goal: each doubling doubles the
//!   time within ±25 %) with the G-buffer time flat (±10 %);
//! - per-pass times as multiples of one fullscreen composite pass (the material pass): SSAO +
//!   filter ≤ 1.5, bloom ≤ 1.2, motion blur ≤ 1.5, the whole frame with 16 lights ≤ 10;
//! - the whole frame with every feature and 16 lights (goal ≤ 60 ms on lavapipe);
//! - light-pass draw calls (goal ≤ 3 + shadowed spots);
//! - CPU time to encode a frame with 1 000 objects and 256 lights (goal ≤ 1 ms).
//!
//! The machine is usually shared, so configurations are interleaved: the light counts (and the
//! forward baseline) run round-robin, one frame each per round, and every ratio is taken per
//! round (or per frame) between samples measured moments apart, then the median over the
//! rounds is reported with its interquartile spread. The G-buffer times come from the same
//! interleaved frames as the light times.
//!
//! `--frames N` sets the timed rounds / frames per measurement (default 31, at least 30 is
//! what the goals are judged on); `--frame-only` skips the light-scaling and forward rounds;
//! `--presets` times each graphics preset at 1280×720; `--skinning` times skinned characters
//! against the same characters drawn rigid (GPU cost per 1 000 skinned vertices and per
//! character, and the CPU cost of posing one).
//!
//! `--backend vulkan|gl|auto` (default auto: `WGPU_BACKEND`, else the best adapter) picks the
//! GPU API. Every `RESULT` name gets the backend's suffix except Vulkan's, whose names are the
//! ones the bench goals judge: `frame_wall_ms_16_lights` on Vulkan, `frame_wall_ms_16_lights_gl`
//! on GL.

use std::collections::BTreeMap;
use std::sync::OnceLock;
use std::time::Instant;

use engine_client::render::{
    Backend, Camera, DrawCmd, Features, FrameDesc, FrameEnv, GpuScene, ObjectTransform, Renderer,
};
use engine_client::scene::{self, Light, LightKind, RenderScene};
use glam::{Mat4, Vec3};

const WIDTH: u32 = 640;
const HEIGHT: u32 = 360;
const WARMUP: usize = 3;

/// The suffix every `RESULT` name of this run gets (see the module doc).
static SUFFIX: OnceLock<String> = OnceLock::new();

fn sfx() -> &'static str {
    SUFFIX.get().map_or("", String::as_str)
}
/// Light-scaling configurations, run round-robin.
const LIGHT_COUNTS: [usize; 4] = [16, 32, 64, 128];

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

/// `n` point lights of radius 5 m, 0.8 m over the floor, on a jittered grid inside the part of
/// the arena floor the top-down camera sees (±25 m × ±12 m: every light's volume fully on
/// screen, so each doubling doubles the lit screen area).
fn grid_lights(n: usize) -> Vec<Light> {
    let (half_x, half_z) = (25.0f32, 12.0f32);
    let cols = ((n as f32 * half_x / half_z).sqrt().ceil() as usize).max(1);
    let rows = n.div_ceil(cols);
    (0..n)
        .map(|i| {
            let (gx, gz) = ((i % cols) as f32, (i / cols) as f32);
            let jitter = ((i * 7919) % 13) as f32 / 13.0 - 0.5;
            Light {
                name: format!("bench_{i}"),
                kind: LightKind::Point,
                color: [1.0, 0.9, 0.8],
                intensity: 20.0,
                range: Some(5.0),
                position: [
                    -half_x + (gx + 0.5) * (2.0 * half_x / cols as f32) + jitter * 0.5,
                    0.8,
                    -half_z + (gz + 0.5) * (2.0 * half_z / rows as f32) - jitter * 0.5,
                ],
                direction: [0.0, -1.0, 0.0],
            }
        })
        .collect()
}

/// Median and interquartile range of some samples.
#[derive(Debug, Clone, Copy)]
struct Stats {
    median: f64,
    p25: f64,
    p75: f64,
}

impl Stats {
    fn of(samples: &[f64]) -> Self {
        let mut v: Vec<f64> = samples.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Self {
                median: 0.0,
                p25: 0.0,
                p75: 0.0,
            };
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Self {
            median: at(0.5),
            p25: at(0.25),
            p75: at(0.75),
        }
    }

    /// `(IQR / median)` as a percentage: the run's spread.
    fn spread_pct(&self) -> f64 {
        (self.p75 - self.p25) / self.median.max(1e-9) * 100.0
    }

    fn describe(&self) -> String {
        format!(
            "[p25 {:.3}, p75 {:.3}, spread {:.1} %]",
            self.p25,
            self.p75,
            self.spread_pct()
        )
    }
}

/// The arena, on the CPU and on the GPU.
struct Scene {
    arena: RenderScene,
    gpu: GpuScene,
}

impl Scene {
    fn desc<'a>(
        &'a self,
        camera: Camera,
        lights: &'a [Light],
        features: Features,
    ) -> FrameDesc<'a> {
        FrameDesc {
            camera,
            env: FrameEnv::default(),
            scene: &self.gpu,
            octree: Some(&self.arena.static_octree),
            draws: &[],
            objects: &[],
            joints: &[],
            lights,
            hud: None,
            debug_view: None,
            features,
        }
    }
}

/// GPU milliseconds per pass label of one frame (labels used twice are summed) and its wall
/// time (submit to completion).
fn frame_times(
    renderer: &mut Renderer,
    desc: &FrameDesc,
    forward: bool,
) -> (BTreeMap<&'static str, f64>, f64) {
    let start = Instant::now();
    if forward {
        renderer.render_forward_baseline(desc);
    } else if let Err(e) = renderer.render(desc) {
        panic!("frame failed: {e}");
    }
    let times = renderer.pass_times();
    let wall = start.elapsed().as_secs_f64() * 1e3;
    let mut frame: BTreeMap<&'static str, f64> = BTreeMap::new();
    for (label, ms) in times {
        *frame.entry(label).or_default() += ms;
    }
    (frame, wall)
}

/// The summed GPU time of passes `labels` in one frame's timings. A label the frame did not
/// time (a pass renamed or not run) stops the bench: counted as 0 ms it would "meet" any goal.
fn get(times: &BTreeMap<&'static str, f64>, labels: &[&str]) -> f64 {
    labels
        .iter()
        .map(|l| {
            times.get(l).copied().unwrap_or_else(|| {
                panic!(
                    "no GPU time for pass '{l}' in this frame (timed: {:?})",
                    times.keys().collect::<Vec<_>>()
                )
            })
        })
        .sum()
}

fn verdict(ok: bool) -> &'static str {
    if ok { "met" } else { "MISSED" }
}

/// Frames per second of the whole frame (wall time, CPU encode to GPU done) at 1280x720 for
/// each graphics preset, the presets interleaved frame by frame: `-- --presets`.
#[allow(
    clippy::print_stdout,
    reason = "bench results are this binary's output"
)]
fn presets(frames: usize, backend: Backend) -> Result<(), Box<dyn std::error::Error>> {
    let sfx = sfx();
    use engine_client::headless::HeadlessRenderer;
    use engine_client::render::Quality;
    let camera = engine_client::headless::parse_camera("0,1.7,-20,0,0")?;
    let mut runs = Vec::new();
    for q in Quality::ALL {
        let (w, h) = q.frame_size(1280, 720);
        let mut r = HeadlessRenderer::new(scene::default_map_scene()?, backend, w, h)?;
        r.features = q.features();
        r.render(camera, WARMUP as u32, None)?;
        runs.push((q, r, Vec::new()));
    }
    println!(
        "# presets at 1280x720 on {}",
        runs[0].1.renderer.gpu.info.name
    );
    for _ in 0..frames {
        for (_, r, times) in &mut runs {
            let t = Instant::now();
            r.render(camera, 1, None)?;
            times.push(t.elapsed().as_secs_f64());
        }
    }
    for (q, _, mut times) in runs {
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        println!(
            "RESULT preset_{}_fps_720p{sfx} {:.2}",
            q.name(),
            1.0 / median
        );
        println!(
            "RESULT preset_{}_frame_ms_720p{sfx} {:.1}",
            q.name(),
            median * 1e3
        );
    }
    Ok(())
}

/// Skinned characters against the same characters rigid: 64 walking players in an 8 × 8 grid
/// in front of the camera, drawn with their joint palettes, then with the same draws pointed at
/// a rigid copy of the player mesh; the geometry passes (depth pre-pass, G-buffer, shadows)
/// timed on the GPU, the two configurations interleaved frame by frame. Also the CPU time to
/// pose one character (its palette from its animation). `-- --skinning`.
#[allow(
    clippy::print_stdout,
    reason = "bench results are this binary's output"
)]
fn skinning(frames: usize, backend: Backend) -> Result<(), Box<dyn std::error::Error>> {
    use engine_client::app::world::{AnimClock, PLAYER_HALF_HEIGHT, WorldView};
    use engine_client::net::InterpolatedEntity;
    use engine_client::scene::BuiltinModel;
    use engine_client::scene::animator::{Playing, Rig};
    use engine_protocol::EntityId;
    use engine_protocol::messages::{AnimationKind, EntityKind, ModelKind};
    const N: u32 = 64;
    let sfx = sfx();
    let mut r = Renderer::new_headless(backend, WIDTH, HEIGHT)?;
    if !r.gpu.timestamps {
        println!("RESULT skinning_bench_skipped{sfx} 1 (no timestamp queries on this adapter)");
        return Ok(());
    }
    r.set_profiling(true);
    let mut world = WorldView::new(&r, scene::default_map_scene()?)?;
    let bodies: Vec<InterpolatedEntity> = (0..N)
        .map(|i| InterpolatedEntity {
            id: EntityId {
                index: 100 + i,
                generation: 0,
            },
            kind: EntityKind::Player,
            model: ModelKind::Player,
            position: Vec3::new(
                (i % 8) as f32 * 1.2 - 4.2,
                PLAYER_HALF_HEIGHT,
                -12.0 + (i / 8) as f32 * 1.5,
            ),
            rotation: glam::Quat::from_rotation_y(std::f32::consts::PI),
            velocity: Vec3::ZERO,
            animation: AnimationKind::Walk as u8,
            animation_start: i * 7,
            extrapolating: false,
            stale: false,
        })
        .collect();
    let model = BuiltinModel::Player.load()?;
    let vertices = model.static_mesh.vertices.len();
    let rigid = engine_client::render::gpu_scene::upload_mesh(
        &r.gpu.device,
        "player rigid",
        &model.static_mesh.vertices,
        &model.static_mesh.indices,
    );
    world.gpu.meshes.push(rigid);
    let rigid_mesh = (world.gpu.meshes.len() - 1) as u32;
    let camera = Camera::new(Vec3::new(0.0, 1.7, -20.0), 0.0, -5.0f32.to_radians());
    let names = BTreeMap::new();
    // A spot light so the shadow pass draws the characters too.
    let mut lights = world.map.lights.clone();
    lights.push(Light {
        name: "bench_spot".into(),
        kind: LightKind::Spot {
            inner_cone: 0.3,
            outer_cone: 0.6,
        },
        color: [1.0, 1.0, 1.0],
        intensity: 60.0,
        range: Some(25.0),
        position: [0.0, 8.0, -16.0],
        direction: [0.0, -0.8, 0.6],
    });
    let passes = ["gbuffer depth", "gbuffer", "shadow"];
    let (mut skinned_ms, mut rigid_ms) = (Vec::new(), Vec::new());
    let mut per_pass: BTreeMap<(&str, bool), Vec<f64>> = BTreeMap::new();
    for f in 0..frames + WARMUP {
        let clock = AnimClock {
            tick: 600.0 + f as f64,
            tick_rate: 60.0,
        };
        world.build(&bodies, &names, None, camera.position, clock);
        let draws = world.draws().to_vec();
        let objects = world.objects().to_vec();
        let rigid_draws: Vec<DrawCmd> = draws
            .iter()
            .map(|d| DrawCmd {
                mesh: rigid_mesh,
                ..*d
            })
            .collect();
        let rigid_objects: Vec<ObjectTransform> = objects
            .iter()
            .map(|o| ObjectTransform { skin: [0; 4], ..*o })
            .collect();
        for skinned in [true, false] {
            let features = Features {
                shadows: true,
                ..no_post()
            };
            let desc = FrameDesc {
                draws: if skinned { &draws } else { &rigid_draws },
                objects: if skinned { &objects } else { &rigid_objects },
                lights: &lights,
                ..world.frame_desc(camera, FrameEnv::default(), None, None, features)
            };
            let (t, _) = frame_times(&mut r, &desc, false);
            if f >= WARMUP {
                let ms = get(&t, &passes);
                for p in passes {
                    per_pass
                        .entry((p, skinned))
                        .or_default()
                        .push(get(&t, &[p]));
                }
                if skinned {
                    skinned_ms.push(ms);
                } else {
                    rigid_ms.push(ms);
                }
            }
        }
    }
    let diffs: Vec<f64> = skinned_ms
        .iter()
        .zip(&rigid_ms)
        .map(|(s, r)| s - r)
        .collect();
    let (s, rg, d) = (
        Stats::of(&skinned_ms),
        Stats::of(&rigid_ms),
        Stats::of(&diffs),
    );
    // Each character's vertices run the skinned vertex shader in the depth pre-pass, the
    // G-buffer pass and every shadow layer that draws it.
    let skinned_vertices = f64::from(N) * vertices as f64;
    println!(
        "# {N} characters of {vertices} vertices on {} ({:?})",
        r.gpu.info.name, r.gpu.info.backend
    );
    for ((pass, skinned), v) in &per_pass {
        let kind = if *skinned { "skinned" } else { "rigid" };
        println!("# {pass} ({kind}): {:.3} ms", Stats::of(v).median);
    }
    println!(
        "RESULT skinned_geometry_ms_64{sfx} {:.4} {}",
        s.median,
        s.describe()
    );
    println!(
        "RESULT rigid_geometry_ms_64{sfx} {:.4} {}",
        rg.median,
        rg.describe()
    );
    println!(
        "RESULT skinning_us_per_character{sfx} {:.3}",
        d.median * 1e3 / f64::from(N)
    );
    println!(
        "RESULT skinning_us_per_1000_vertices{sfx} {:.3}",
        d.median * 1e3 / (skinned_vertices / 1000.0)
    );
    // CPU: one character's palette from its animation (sampling, blending, joint matrices).
    let rig = Rig::new(model.animation.clone().ok_or("the player has no rig")?)
        .ok_or("the player has no skin")?;
    let mut out = Vec::new();
    let playing = Playing::new(AnimationKind::Run as u8, 0);
    let reps = 20_000u32;
    let start = Instant::now();
    for i in 0..reps {
        out.clear();
        rig.palette(&playing, 600.0 + f64::from(i) * 0.25, 60.0, &mut out);
        std::hint::black_box(&out);
    }
    println!(
        "RESULT pose_cpu_us_per_character{sfx} {:.3}",
        start.elapsed().as_secs_f64() * 1e6 / f64::from(reps)
    );
    Ok(())
}

#[allow(
    clippy::print_stdout,
    reason = "bench results are this binary's output"
)]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut frames = 31usize;
    let mut only_frame = false;
    let mut only_presets = false;
    let mut only_skinning = false;
    let mut backend = Backend::Auto;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--frames" {
            frames = args.next().and_then(|v| v.parse().ok()).unwrap_or(frames);
        } else if a == "--frame-only" {
            only_frame = true;
        } else if a == "--presets" {
            only_presets = true;
        } else if a == "--skinning" {
            only_skinning = true;
        } else if a == "--backend" {
            let name = args.next().unwrap_or_default();
            backend = Backend::parse(&name).ok_or_else(|| {
                format!("--backend {name:?}: not vulkan, gl, metal, dx12 or auto")
            })?;
        }
    }
    // The suffix names the backend actually opened.
    let probe = engine_client::render::Gpu::headless_on(backend)?;
    let opened = probe.backend().unwrap_or(Backend::Auto);
    drop(probe);
    let backend = if backend == Backend::Auto {
        opened
    } else {
        backend
    };
    let _ = SUFFIX.set(match opened {
        Backend::Vulkan | Backend::Auto => String::new(),
        other => format!("_{other}"),
    });
    let sfx = sfx();
    if only_presets {
        return presets(frames.min(15), backend);
    }
    if only_skinning {
        return skinning(frames, backend);
    }
    let arena = scene::default_map_scene()?;
    let mut renderer = Renderer::new_headless(backend, WIDTH, HEIGHT)?;
    println!(
        "# adapter: {} ({:?}), {WIDTH}x{HEIGHT}, {frames} frames per measurement",
        renderer.gpu.info.name, renderer.gpu.info.backend
    );
    if !renderer.gpu.timestamps {
        println!("RESULT render_bench_skipped{sfx} 1 (no timestamp queries on this adapter)");
        return Ok(());
    }
    renderer.set_profiling(true);
    let gpu = GpuScene::from_render_scene(
        &renderer.gpu.device,
        &renderer.gpu.queue,
        &renderer.gbuffer.material_layout,
        &arena,
    );
    let sc = Scene { arena, gpu };
    let r = &mut renderer;
    println!("# load average at start: {}", load_average());

    // 1–2. Light scaling and the forward baseline: top-down over the arena floor, where every
    // light covers the same screen area. One frame per configuration per round, round-robin.
    let top = Camera::new(Vec3::new(0.0, 36.0, 0.0), 0.0, -89.0f32.to_radians());
    let light_sets: Vec<Vec<Light>> = LIGHT_COUNTS.iter().map(|&n| grid_lights(n)).collect();
    let k = LIGHT_COUNTS.len();
    let mut light_ms = vec![Vec::new(); k];
    let mut gbuffer_ms = vec![Vec::new(); k];
    let mut forward_ms = Vec::new();
    let mut vs_forward = Vec::new();
    let scaling_rounds = if only_frame { 0 } else { frames + WARMUP };
    for round in 0..scaling_rounds {
        let mut row = Vec::with_capacity(k);
        for (c, lights) in light_sets.iter().enumerate() {
            let (t, _) = frame_times(r, &sc.desc(top, lights, no_post()), false);
            if round >= WARMUP {
                light_ms[c].push(get(&t, &["light"]));
                gbuffer_ms[c].push(get(&t, &["gbuffer depth", "gbuffer"]));
            }
            row.push(get(&t, &["light"]));
        }
        let (f, _) = frame_times(r, &sc.desc(top, &light_sets[2], no_post()), true);
        if round >= WARMUP {
            let fwd = get(&f, &["forward opaque"]);
            forward_ms.push(fwd);
            vs_forward.push(row[2] / fwd.max(1e-9));
        }
    }
    if !only_frame {
        for (c, n) in LIGHT_COUNTS.iter().enumerate() {
            let l = Stats::of(&light_ms[c]);
            let g = Stats::of(&gbuffer_ms[c]);
            println!(
                "RESULT light_pass_ms_{n}{sfx} {:.4} {}",
                l.median,
                l.describe()
            );
            println!(
                "RESULT gbuffer_ms_{n}{sfx} {:.4} {}",
                g.median,
                g.describe()
            );
        }
        let fwd = Stats::of(&forward_ms);
        println!(
            "RESULT forward_pass_ms_64{sfx} {:.4} {}",
            fwd.median,
            fwd.describe()
        );
        let ratio = Stats::of(&vs_forward);
        println!(
            "RESULT light_vs_forward_64{sfx} {:.4} {} (goal <= 0.20: {})",
            ratio.median,
            ratio.describe(),
            verdict(ratio.median <= 0.20)
        );
        // Per-round ratios: both samples of a ratio were taken moments apart.
        let paired = |a: &[f64], b: &[f64]| -> Stats {
            let v: Vec<f64> = a.iter().zip(b).map(|(x, y)| x / y.max(1e-9)).collect();
            Stats::of(&v)
        };
        for c in 1..k {
            let n = LIGHT_COUNTS[c];
            let s = paired(&light_ms[c], &light_ms[c - 1]);
            println!(
                "RESULT light_scaling_{}_to_{n}{sfx} {:.3} {} (goal 2 ± 25 %: {})",
                LIGHT_COUNTS[c - 1],
                s.median,
                s.describe(),
                verdict((1.5..=2.5).contains(&s.median))
            );
            let g = paired(&gbuffer_ms[c], &gbuffer_ms[0]);
            println!(
                "RESULT gbuffer_ratio_{n}_vs_16{sfx} {:.3} {} (goal 1 ± 10 %: {})",
                g.median,
                g.describe(),
                verdict((0.9..=1.1).contains(&g.median))
            );
        }
    }

    // 3–4. Every feature, the arena's own lights cut to 16 (the sun first), the camera turning
    // so motion blur has work to do. Ratios to the composite pass are taken per frame.
    let lights16: Vec<Light> = sc.arena.lights.iter().take(16).cloned().collect();
    let turning =
        |i: usize| Camera::new(Vec3::new(12.0, 1.7, -12.0), -0.35 + 0.03 * i as f32, 0.12);
    let mut per_pass: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
    let mut walls = Vec::new();
    let mut totals = Vec::new();
    let groups: [(&str, &[&str], f64); 3] = [
        ("ssao", &["ssao", "ssao blur h", "ssao blur v"], 1.5),
        (
            "bloom",
            &["bloom bright", "bloom blur h", "bloom blur v", "bloom add"],
            1.2,
        ),
        ("motion_blur", &["motion blur"], 1.5),
    ];
    let mut group_ratios = vec![Vec::new(); groups.len()];
    let mut frame_ratios = Vec::new();
    for i in 0..frames + WARMUP {
        let desc = sc.desc(turning(i), &lights16, Features::default());
        let (t, wall) = frame_times(r, &desc, false);
        if i < WARMUP {
            continue;
        }
        let composite = get(&t, &["material"]).max(1e-9);
        let total: f64 = t.values().sum();
        for (g, (_, labels, _)) in groups.iter().enumerate() {
            group_ratios[g].push(get(&t, labels) / composite);
        }
        frame_ratios.push(total / composite);
        totals.push(total);
        walls.push(wall);
        for (label, ms) in t {
            per_pass.entry(label).or_default().push(ms);
        }
    }
    for (label, v) in &per_pass {
        let st = Stats::of(v);
        println!("# pass {label:<16} {:.3} ms {}", st.median, st.describe());
    }
    let composite = Stats::of(per_pass.get("material").map_or(&[][..], |v| &v[..]));
    println!(
        "RESULT composite_ms{sfx} {:.4} {}",
        composite.median,
        composite.describe()
    );
    for ((name, _, goal), v) in groups.iter().zip(&group_ratios) {
        let st = Stats::of(v);
        println!(
            "RESULT {name}_vs_composite{sfx} {:.3} {} (goal <= {goal}: {})",
            st.median,
            st.describe(),
            verdict(st.median <= *goal)
        );
    }
    let fr = Stats::of(&frame_ratios);
    println!(
        "RESULT frame_vs_composite_16_lights{sfx} {:.3} {} (goal <= 10: {})",
        fr.median,
        fr.describe(),
        verdict(fr.median <= 10.0)
    );
    let total = Stats::of(&totals);
    println!(
        "RESULT frame_gpu_ms_16_lights{sfx} {:.3} {}",
        total.median,
        total.describe()
    );
    let wall = Stats::of(&walls);
    println!(
        "RESULT frame_wall_ms_16_lights{sfx} {:.3} {} (goal <= 60: {})",
        wall.median,
        wall.describe(),
        verdict(wall.median <= 60.0)
    );

    // 5. Light-pass draw calls with all the arena's lights (shadowed spots included).
    let spawn = Camera::new(Vec3::new(20.0, 3.0, -2.0), 0.0, -0.1);
    let all = sc.arena.lights.clone();
    let stats = r.render(&sc.desc(spawn, &all, Features::default()))?;
    let calls = r.light.draw_calls();
    let limit = 3 + stats.shadowed_spots;
    println!(
        "RESULT light_draw_calls{sfx} {calls} (lights {}, shadowed spots {}, goal <= {limit}: {})",
        stats.lights_visible,
        stats.shadowed_spots,
        verdict(calls <= limit)
    );

    // 6. CPU encode with 1 000 objects and 256 lights.
    let first = sc.arena.static_octree.draws()[0];
    let draws: Vec<DrawCmd> = (1..=1000u32)
        .map(|i| DrawCmd {
            mesh: 0,
            material: first.material,
            first_index: first.first_index,
            index_count: first.index_count.min(36),
            object: i,
        })
        .collect();
    let mut objects = vec![ObjectTransform::IDENTITY];
    objects.extend((0..1000).map(|i| {
        let m = Mat4::from_translation(Vec3::new(
            (i % 40) as f32 - 20.0,
            0.0,
            (i / 40) as f32 - 12.0,
        ));
        ObjectTransform::new(m, m)
    }));
    let mut many = grid_lights(256);
    for (i, l) in many.iter_mut().enumerate() {
        l.position[1] = 0.5 + (i % 5) as f32;
    }
    r.set_profiling(false);
    let mut samples = Vec::new();
    for i in 0..40 {
        let desc = FrameDesc {
            draws: &draws,
            objects: &objects,
            joints: &[],
            ..sc.desc(turning(i), &many, Features::default())
        };
        let start = Instant::now();
        let (commands, _) = r.encode(&desc);
        let elapsed = start.elapsed().as_secs_f64() * 1e3;
        r.gpu.queue.submit([commands]);
        r.gpu.wait_idle()?;
        if i >= 5 {
            samples.push(elapsed);
        }
    }
    samples.sort_by(f64::total_cmp);
    let median = samples[samples.len() / 2];
    println!(
        "RESULT encode_cpu_ms_1000_objects_256_lights{sfx} {median:.4} (goal <= 1: {})",
        verdict(median <= 1.0)
    );
    println!("# load average at end: {}", load_average());
    Ok(())
}

/// `/proc/loadavg` (the machine's load while this ran), or "unknown".
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.trim().to_owned())
        .unwrap_or_else(|_| "unknown".into())
}
