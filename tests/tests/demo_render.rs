//! A soak reproduction turned into a demo (`soak replay FILE --demo OUT`) renders, headless, a
//! frame of the violation's tick in which the marked body is in view and lit by its highlight
//! (issue 17). Rendered on lavapipe like every other rendering test.

use engine_client::app::demo::{DemoShot, screenshot};
use engine_protocol::demo::Demo;
use engine_sim::bots::WanderBot;
use engine_sim::events::Event;
use engine_sim::world::{World, WorldConfig};
use engine_soak::invariants::{InvariantChecker, InvariantConfig, PLANTED_AT, plant_fall_fault};
use engine_soak::repro::{Recorder, replay_to_demo};

/// A reproduction of a planted fall out of the arena (the soak's own planted fault).
fn planted_repro() -> engine_soak::repro::Repro {
    let map = engine_content::default_map();
    let mut world = World::new(&map, WorldConfig::default()).unwrap();
    let mut bots: Vec<WanderBot> = (0..4)
        .map(|c| WanderBot::new(c, world.add_player(c), 7 + u64::from(c)))
        .collect();
    let mut checker = InvariantChecker::new(InvariantConfig::default(), &map);
    let mut recorder = Recorder::new(&map, &world, &checker, 120);
    let victim = world.controlled_by(1).unwrap();
    let mut inputs = Vec::new();
    for _ in 0..1200 {
        inputs.clear();
        for b in &mut bots {
            b.inputs(&mut inputs);
        }
        let tick = world.tick() + 1;
        let mut events = world.step(tick, &inputs);
        if tick == 100 {
            assert!(plant_fall_fault(&mut world, victim));
            events.push(Event::Respawned {
                entity: victim,
                position: PLANTED_AT,
            });
        }
        let found = checker.check(&world, tick, &inputs, &events);
        recorder.record(tick, &inputs, &[], &world, &checker);
        if let Some(v) = found.into_iter().next() {
            return recorder.repro(v);
        }
    }
    panic!("the planted fault is found");
}

#[derive(Debug, Default)]
struct FileSink(std::path::PathBuf, Vec<u8>);

impl engine_server::replication::demo::DemoSink for FileSink {
    fn write(&mut self, bytes: Vec<u8>) -> Result<(), String> {
        self.1.extend_from_slice(&bytes);
        Ok(())
    }
    fn finish(&mut self) -> Result<(), String> {
        std::fs::write(&self.0, &self.1).map_err(|e| e.to_string())
    }
}

#[test]
fn a_soak_failure_renders_with_its_body_in_view() {
    let repro = planted_repro();
    let dir = std::env::temp_dir().join(format!("demo-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("violation.edemo");
    let map = engine_content::default_map();
    let (outcome, _) = replay_to_demo(
        &map,
        &repro,
        Box::new(FileSink(file.clone(), Vec::new())),
        "violation.edemo",
    )
    .unwrap();
    assert!(outcome.reproduced);
    let demo = Demo::parse(&std::fs::read(&file).unwrap()).unwrap();
    let at = repro.violation.tick() as u32;
    assert_eq!(demo.span().unwrap().1, at);

    let shot = DemoShot {
        demo: file.clone(),
        map: None,
        at: Some(at),
        camera: None,
        size: (320, 180),
        screenshot: dir.join("violation.png"),
        backend: engine_client::render::Backend::Auto,
    };
    let report = screenshot(&shot).unwrap();
    assert_eq!(report.tick, f64::from(at));
    assert_eq!(report.marked, Some(repro.violation.entity()));
    let body = report.marked_at.expect("the marked body is drawn");
    // In view: in front of the camera, inside the frame.
    let cam = report.camera;
    let clip = cam.projection(320.0 / 180.0) * cam.view() * body.extend(1.0);
    assert!(clip.w > 0.0, "the body is in front of the camera");
    let ndc = clip.truncate() / clip.w;
    assert!(ndc.x.abs() < 0.8 && ndc.y.abs() < 0.8, "on screen at {ndc}");
    // And lit red by its highlight around where it is drawn.
    let img = image::open(&shot.screenshot).unwrap().to_rgb8();
    let (px, py) = (
        ((ndc.x * 0.5 + 0.5) * 320.0) as i32,
        ((0.5 - ndc.y * 0.5) * 180.0) as i32,
    );
    let mut red = 0;
    for y in (py - 25).max(0)..(py + 25).min(180) {
        for x in (px - 25).max(0)..(px + 25).min(320) {
            let p = img.get_pixel(x as u32, y as u32).0;
            let [r, g, b] = p.map(f32::from);
            if r > 50.0 && r > 1.8 * g && r > 1.8 * b {
                red += 1;
            }
        }
    }
    assert!(
        red >= 150,
        "only {red} highlight pixels around the body at ({px}, {py}); see {}",
        shot.screenshot.display()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
