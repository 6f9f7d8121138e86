//! Demo playback in the client (`client --demo FILE`, and `--headless --demo FILE --at TICK
//! --screenshot out.png` for one moment): a [`DemoPlayer`] (the live game's session and
//! interpolation, fed from the file) drawn by the same [`WorldView`] and renderer as a live
//! game, with the playback controls, a timeline on the HUD, a free-fly camera and a camera that
//! follows any player (the demo's marked body by default, highlighted).
//!
//! Controls (window): Space pause, `[` / `]` slower / faster (0.25×–4×), Left / Right ∓10 s,
//! PageUp / PageDown previous / next keyframe, Tab / Shift+Tab next / previous player to
//! follow, F free-fly (W A S D, E / Q up / down, click to capture the mouse and look), F3 overlay, F12 screenshot.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use engine_netclient::demo::DemoPlayer;
use engine_protocol::EntityId;
use engine_protocol::demo::Demo;

use super::hud::{self, DemoLine};
use super::watch::{WatchCamera, watchable};
use super::world::{WorldView, resolve_map};
use crate::net::{ClientEvent, InterpolatedEntity};
use crate::render::{Camera, Features, FrameEnv, FrameStats, HudLayer, Renderer};

/// Why a demo cannot be shown.
#[derive(Debug, thiserror::Error)]
pub enum DemoViewError {
    #[error("cannot read demo {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("demo {path}: {error}")]
    Format {
        path: PathBuf,
        error: engine_protocol::demo::DemoError,
    },
    #[error("demo {path}: {error}")]
    Play {
        path: PathBuf,
        error: engine_netclient::demo::PlayError,
    },
    #[error("demo {path}: cannot show its map {map}: {error}")]
    Map {
        path: PathBuf,
        map: String,
        error: String,
    },
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
}

/// Reads and parses a demo file; a damaged tail is logged (with its byte offset) and the good
/// records kept.
pub fn load_demo(path: &Path) -> Result<Demo, DemoViewError> {
    let bytes = std::fs::read(path).map_err(|error| DemoViewError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    let demo = Demo::parse(&bytes).map_err(|error| DemoViewError::Format {
        path: path.to_path_buf(),
        error,
    })?;
    if let Some(d) = &demo.damage {
        tracing::warn!(demo = %path.display(), "{d}; playing the {} good records before it", demo.records.len());
    }
    Ok(demo)
}

/// A demo being shown.
#[derive(Debug)]
pub struct DemoViewer {
    pub player: DemoPlayer,
    world: WorldView,
    names: BTreeMap<EntityId, String>,
    view: Vec<InterpolatedEntity>,
    pub camera: WatchCamera,
    layer: HudLayer,
    env: FrameEnv,
    pub features: Features,
    pub debug: bool,
    source: PathBuf,
    /// The keyframe ticks (the timeline's marks), read once.
    keyframe_ticks: Vec<u32>,
}

impl DemoViewer {
    /// Opens `path` and its map (`map`: a local copy when it is not the embedded arena).
    pub fn open(
        path: &Path,
        map: Option<&Path>,
        renderer: &Renderer,
    ) -> Result<Self, DemoViewError> {
        let demo = load_demo(path)?;
        let w = demo.header.welcome.clone();
        let resolved = resolve_map(&w.map, &w.map_digest, map).map_err(|e| DemoViewError::Map {
            path: path.to_path_buf(),
            map: w.map.clone(),
            error: e.to_string(),
        })?;
        let world = WorldView::new(renderer, resolved.scene).map_err(|e| DemoViewError::Map {
            path: path.to_path_buf(),
            map: w.map.clone(),
            error: e.to_string(),
        })?;
        let player = DemoPlayer::new(demo).map_err(|error| DemoViewError::Play {
            path: path.to_path_buf(),
            error,
        })?;
        let mut v = Self {
            camera: WatchCamera::default(),
            player,
            world,
            names: BTreeMap::new(),
            view: Vec::new(),
            layer: HudLayer::new(),
            env: FrameEnv::default(),
            features: Features::default(),
            debug: false,
            source: path.to_path_buf(),
            keyframe_ticks: Vec::new(),
        };
        v.keyframe_ticks = v
            .player
            .demo()
            .keyframes()
            .map(|i| v.player.demo().records[i].tick)
            .collect();
        v.take_events();
        v.follow_default();
        Ok(v)
    }

    /// The marked body when it is there, else the first player.
    fn default_target(&self) -> Option<EntityId> {
        self.player
            .marked()
            .filter(|&m| self.player.entity(m).is_some())
            .or_else(|| self.players().first().copied())
    }

    /// Follows the marked body, or else the first player, when there is one.
    fn follow_default(&mut self) {
        let t = self.default_target();
        self.camera.follow(t);
    }

    /// Players, then soldiers, present at the shown tick, by id.
    pub fn players(&self) -> Vec<EntityId> {
        let known: Vec<_> = self
            .player
            .session()
            .known()
            .map(|(id, kind, ..)| (id, kind))
            .collect();
        watchable(known.into_iter())
    }

    /// Follows the next (`forward`) or previous player after the one followed.
    pub fn cycle_follow(&mut self, forward: bool) {
        let players = self.players();
        self.camera.cycle(&players, forward);
    }

    /// Switches between free flight (from where the camera is) and following.
    pub fn toggle_free(&mut self) {
        let (t, players) = (self.default_target(), self.players());
        self.camera.toggle_free(t, &players);
    }

    /// Mouse look in free flight (radians).
    pub fn look(&mut self, dyaw: f32, dpitch: f32) {
        self.camera.look(dyaw, dpitch);
    }

    /// Keeps the names of spawned entities and plays the events' effects.
    fn take_events(&mut self) {
        while let Some(e) = self.player.poll_event() {
            match e {
                ClientEvent::Spawned { entity, name, .. } => {
                    self.names.insert(entity, name);
                }
                ClientEvent::Game { event, .. } => {
                    let view = &self.view;
                    self.world
                        .on_event(&event, |id| view.iter().find(|v| v.id == id).copied());
                }
                _ => {}
            }
        }
    }

    /// Advances playback by `dt` of wall time and renders the shown tick.
    pub fn frame(
        &mut self,
        renderer: &mut Renderer,
        dt: Duration,
    ) -> Result<FrameStats, DemoViewError> {
        self.player.advance(dt);
        self.player.entities(&mut self.view);
        self.take_events();
        let dts = dt.as_secs_f32();
        self.world
            .advance(dts * self.player.speed() as f32 * f32::from(u8::from(!self.player.paused())));
        let camera = self.camera.camera(&self.view, dts);
        let marked = self.player.marked();
        let followed = self.camera.followed();
        let clock = super::world::AnimClock {
            tick: self.player.tick(),
            tick_rate: f64::from(self.player.header().welcome.tick_rate.max(1)),
        };
        self.world
            .build(&self.view, &self.names, None, camera.position, clock);
        if let Some(m) = marked.and_then(|m| self.view.iter().find(|e| e.id == m)) {
            self.world.highlight(m.position, camera.position);
        }
        renderer.set_particles(self.world.particle_instances());
        let size = renderer.targets.size();
        self.layer.clear();
        let (first, last) = self.player.span();
        let name = |id: EntityId| {
            self.names
                .get(&id)
                .cloned()
                .unwrap_or_else(|| id.to_string())
        };
        let line = DemoLine {
            source: self.source.display().to_string(),
            tick: self.player.tick(),
            first,
            last,
            tick_rate: self.player.header().welcome.tick_rate,
            keyframes: &self.keyframe_ticks,
            speed: self.player.speed(),
            paused: self.player.paused(),
            following: followed.map(name),
            marked: marked.map(name),
            entities: self.view.len(),
        };
        hud::demo(&mut self.layer, size, &line);
        self.env.time = self.player.tick() as f32 / line.tick_rate.max(1) as f32;
        self.env.ambient = self.world.map.environment.sky;
        self.env.ambient_ground = self.world.map.environment.ground;
        let desc = self
            .world
            .frame_desc(camera, self.env, Some(&self.layer), None, self.features);
        self.env.frame = self.env.frame.wrapping_add(1);
        Ok(renderer.render(&desc)?)
    }

    /// The entities drawn in the last frame.
    pub fn shown(&self) -> &[InterpolatedEntity] {
        &self.view
    }

    /// The camera of the last frame.
    pub fn last_camera(&self) -> Camera {
        self.camera.last()
    }
}

/// One `client --headless --demo FILE` moment.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoShot {
    pub demo: PathBuf,
    pub map: Option<PathBuf>,
    /// The tick to show (the demo's first when `None`).
    pub at: Option<u32>,
    /// A fixed camera; following the marked body (or the first player) when `None`.
    pub camera: Option<Camera>,
    pub size: (u32, u32),
    pub screenshot: PathBuf,
    pub backend: crate::render::Backend,
}

/// What a headless demo frame showed.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoShotReport {
    pub tick: f64,
    pub entities: usize,
    pub camera: Camera,
    pub marked: Option<EntityId>,
    /// Where the marked body was drawn, when it is there.
    pub marked_at: Option<glam::Vec3>,
}

/// Renders the demo at one tick offscreen and writes the PNG.
pub fn screenshot(shot: &DemoShot) -> anyhow::Result<DemoShotReport> {
    let mut renderer = Renderer::new_headless(shot.backend, shot.size.0, shot.size.1)?;
    let mut v = DemoViewer::open(&shot.demo, shot.map.as_deref(), &renderer)?;
    if let Some(t) = shot.at {
        v.player.seek(f64::from(t));
    }
    v.player.set_paused(true);
    // Entities of the tick first, so the follow camera has its body.
    v.player.entities(&mut v.view);
    v.take_events();
    if let Some(c) = shot.camera {
        v.camera.place(c);
    } else {
        v.follow_default();
    }
    v.frame(&mut renderer, Duration::ZERO)?;
    renderer
        .read_output()?
        .save(&shot.screenshot)
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", shot.screenshot.display()))?;
    let marked = v.player.marked();
    Ok(DemoShotReport {
        tick: v.player.tick(),
        entities: v.view.len(),
        camera: v.camera.last(),
        marked,
        marked_at: marked.and_then(|m| v.view.iter().find(|e| e.id == m).map(|e| e.position)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_demo_files_are_errors_naming_the_file_and_the_byte() {
        let dir = std::env::temp_dir().join(format!("client-demo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = dir.join("missing.edemo");
        let e = load_demo(&missing).unwrap_err().to_string();
        assert!(e.contains("missing.edemo"), "{e}");
        let junk = dir.join("junk.edemo");
        std::fs::write(&junk, b"glTF this is not a demo").unwrap();
        let e = load_demo(&junk).unwrap_err().to_string();
        assert!(e.contains("junk.edemo") && e.contains("not a demo"), "{e}");
        let torn = dir.join("torn.edemo");
        std::fs::write(&torn, b"ENGDEMO\0\x01\0\0\0\x40\0\0\0\0\0\0\0abc").unwrap();
        let e = load_demo(&torn).unwrap_err().to_string();
        assert!(e.contains("torn.edemo") && e.contains("byte 12"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
