//! Post-effect cost against one fullscreen composite pass (the material pass, which reads the
//! G-buffer, the light buffer and the SSAO map and writes the HDR frame), measured with GPU
//! timestamps in the same frames at 640×360 (lavapipe in CI). Goals: SSAO + filter ≤ 1.5×,
//! bloom ≤ 1.2×, motion blur ≤ 1.5× the composite. The camera turns every frame so motion
//! blur has work to do. Prints `RESULT <name> <value>` lines; `--frames N` sets the count.

use std::collections::BTreeMap;

use engine_client::render::{Camera, Features, FrameDesc, FrameEnv, GpuScene, Renderer};
use engine_client::scene;
use glam::Vec3;

const WIDTH: u32 = 640;
const HEIGHT: u32 = 360;

#[allow(
    clippy::print_stdout,
    reason = "bench results are this binary's output"
)]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut frames = 40usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--frames" {
            frames = args.next().and_then(|v| v.parse().ok()).unwrap_or(frames);
        }
    }
    let arena = scene::default_map_scene()?;
    let mut renderer = Renderer::new_headless(engine_client::render::Backend::Auto, WIDTH, HEIGHT)?;
    if !renderer.gpu.timestamps {
        println!(
            "RESULT post_effects_skipped 1 (adapter {} has no timestamp queries)",
            renderer.gpu.info.name
        );
        return Ok(());
    }
    renderer.set_profiling(true);
    let gpu_scene = GpuScene::from_render_scene(
        &renderer.gpu.device,
        &renderer.gpu.queue,
        &renderer.gbuffer.material_layout,
        &arena,
    );
    let warmup = 5;
    let mut sums: BTreeMap<&'static str, f64> = BTreeMap::new();
    for i in 0..frames + warmup {
        let t = i as f32;
        let camera = Camera::new(Vec3::new(12.0, 1.7, -12.0), -0.35 + 0.03 * t, 0.12);
        let desc = FrameDesc {
            camera,
            env: FrameEnv::default(),
            scene: &gpu_scene,
            octree: Some(&arena.static_octree),
            draws: &[],
            objects: &[],
            joints: &[],
            lights: &arena.lights,
            hud: None,
            debug_view: None,
            features: Features::default(),
        };
        renderer.render(&desc)?;
        let times = renderer.pass_times();
        if i >= warmup {
            for (label, ms) in times {
                *sums.entry(label).or_default() += ms;
            }
        }
    }
    let mean = |labels: &[&str]| -> f64 {
        labels
            .iter()
            .map(|l| sums.get(l).copied().unwrap_or(0.0))
            .sum::<f64>()
            / frames as f64
    };
    let composite = mean(&["material"]);
    let ssao = mean(&["ssao", "ssao blur h", "ssao blur v"]);
    let bloom = mean(&["bloom bright", "bloom blur h", "bloom blur v", "bloom add"]);
    let motion = mean(&["motion blur"]);
    let dof = mean(&["dof downsample", "dof blur h", "dof blur v", "dof"]);
    let sky = mean(&["skybox"]);
    let edge = mean(&["tonemap + edge aa"]);
    println!(
        "# adapter: {} ({:?}), {WIDTH}x{HEIGHT}, {frames} frames",
        renderer.gpu.info.name, renderer.gpu.info.backend
    );
    for (label, total) in &sums {
        println!("# pass {label:<16} {:.3} ms", total / frames as f64);
    }
    println!("RESULT composite_ms {composite:.4}");
    for (name, ms, goal) in [
        ("ssao", ssao, Some(1.5)),
        ("bloom", bloom, Some(1.2)),
        ("motion_blur", motion, Some(1.5)),
        ("dof", dof, None),
        ("skybox", sky, None),
        ("tonemap_edge_aa", edge, None),
    ] {
        println!("RESULT {name}_ms {ms:.4}");
        let ratio = ms / composite.max(1e-9);
        match goal {
            Some(g) => println!(
                "RESULT {name}_vs_composite {ratio:.3} (goal <= {g}: {})",
                if ratio <= g { "met" } else { "MISSED" }
            ),
            None => println!("RESULT {name}_vs_composite {ratio:.3}"),
        }
    }
    Ok(())
}
