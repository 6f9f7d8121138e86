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
use engine_protocol::messages::EntityKind;
use glam::Vec3;

use super::hud::{self, DemoLine};
use super::input::yaw_of;
use super::world::{EYE_HEIGHT, WorldView, resolve_map};
use crate::net::{ClientEvent, InterpolatedEntity};
use crate::render::{Camera, Features, FrameDesc, FrameEnv, FrameStats, HudLayer, Renderer};

/// Behind and above a followed body (metres).
const FOLLOW_BACK: f32 = 4.5;
const FOLLOW_UP: f32 = 1.6;
/// Free-fly speed (m/s).
const FLY_SPEED: f32 = 8.0;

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

/// Where the demo camera is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DemoCamera {
    /// Behind the entity, looking where it looks.
    Follow(EntityId),
    /// Flying freely.
    Free {
        position: Vec3,
        yaw: f32,
        pitch: f32,
    },
}

/// Keys held for free flight.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FlyKeys {
    pub forward: bool,
    pub back: bool,
    pub left: bool,
    pub right: bool,
    pub up: bool,
    pub down: bool,
}

/// A demo being shown.
#[derive(Debug)]
pub struct DemoViewer {
    pub player: DemoPlayer,
    world: WorldView,
    names: BTreeMap<EntityId, String>,
    view: Vec<InterpolatedEntity>,
    pub camera: DemoCamera,
    pub fly: FlyKeys,
    layer: HudLayer,
    env: FrameEnv,
    pub features: Features,
    pub debug: bool,
    source: PathBuf,
    /// The camera of the last frame (the free-fly camera starts there).
    last_camera: Camera,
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
        let start = Camera::new(Vec3::new(0.0, 10.0, -20.0), 0.0, -0.3);
        let mut v = Self {
            camera: DemoCamera::Free {
                position: start.position,
                yaw: start.yaw,
                pitch: start.pitch,
            },
            player,
            world,
            names: BTreeMap::new(),
            view: Vec::new(),
            fly: FlyKeys::default(),
            layer: HudLayer::new(),
            env: FrameEnv::default(),
            features: Features::default(),
            debug: false,
            source: path.to_path_buf(),
            last_camera: start,
        };
        v.take_events();
        v.follow_default();
        Ok(v)
    }

    /// Follows the marked body, or else the first player, when there is one.
    fn follow_default(&mut self) {
        let target = self
            .player
            .marked()
            .filter(|&m| self.player.entity(m).is_some())
            .or_else(|| self.players().first().copied());
        if let Some(t) = target {
            self.camera = DemoCamera::Follow(t);
        }
    }

    /// Players, then soldiers, present at the shown tick, by id.
    pub fn players(&self) -> Vec<EntityId> {
        let of = |k: EntityKind| {
            self.player
                .session()
                .known()
                .filter(move |(_, kind, _, _)| *kind == k)
                .map(|(id, ..)| id)
        };
        of(EntityKind::Player)
            .chain(of(EntityKind::Soldier))
            .collect()
    }

    /// Follows the next (`forward`) or previous player after the one followed.
    pub fn cycle_follow(&mut self, forward: bool) {
        let players = self.players();
        if players.is_empty() {
            return;
        }
        let current = match self.camera {
            DemoCamera::Follow(id) => players.iter().position(|&p| p == id),
            DemoCamera::Free { .. } => None,
        };
        let n = players.len();
        let next = match (current, forward) {
            (Some(i), true) => (i + 1) % n,
            (Some(i), false) => (i + n - 1) % n,
            (None, true) => 0,
            (None, false) => n - 1,
        };
        self.camera = DemoCamera::Follow(players[next]);
    }

    /// Switches between free flight (from where the camera is) and following.
    pub fn toggle_free(&mut self) {
        match self.camera {
            DemoCamera::Follow(_) => {
                let c = self.last_camera;
                self.camera = DemoCamera::Free {
                    position: c.position,
                    yaw: c.yaw,
                    pitch: c.pitch,
                };
            }
            DemoCamera::Free { .. } => {
                self.follow_default();
                if matches!(self.camera, DemoCamera::Free { .. }) {
                    self.cycle_follow(true);
                }
            }
        }
    }

    /// Mouse look in free flight (radians).
    pub fn look(&mut self, dyaw: f32, dpitch: f32) {
        if let DemoCamera::Free { yaw, pitch, .. } = &mut self.camera {
            *yaw += dyaw;
            *pitch = (*pitch + dpitch).clamp(-1.5, 1.5);
        }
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

    /// The camera at the shown tick.
    pub fn camera(&mut self, dt: f32) -> Camera {
        match &mut self.camera {
            DemoCamera::Follow(id) => {
                let id = *id;
                match self.view.iter().find(|e| e.id == id) {
                    Some(e) => {
                        let yaw = yaw_of(e.rotation);
                        let back = Vec3::new(yaw.sin(), 0.0, yaw.cos()) * FOLLOW_BACK;
                        let target = e.position + Vec3::Y * EYE_HEIGHT;
                        let eye = target - back + Vec3::Y * FOLLOW_UP;
                        let to = target - eye;
                        let pitch = to.y.atan2(Vec3::new(to.x, 0.0, to.z).length());
                        Camera::new(eye, yaw, pitch)
                    }
                    // Not there (dead, not yet spawned): hold the last view.
                    None => self.last_camera,
                }
            }
            DemoCamera::Free {
                position,
                yaw,
                pitch,
            } => {
                let c = Camera::new(*position, *yaw, *pitch);
                let f = c.forward();
                let right = Vec3::new(yaw.cos(), 0.0, -yaw.sin());
                let k = &self.fly;
                let axis = |a: bool, b: bool| f32::from(u8::from(a)) - f32::from(u8::from(b));
                let motion = f * axis(k.forward, k.back)
                    + right * axis(k.right, k.left)
                    + Vec3::Y * axis(k.up, k.down);
                *position += motion * FLY_SPEED * dt;
                Camera::new(*position, *yaw, *pitch)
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
        let camera = self.camera(dts);
        self.last_camera = camera;
        let marked = self.player.marked();
        let followed = match self.camera {
            DemoCamera::Follow(id) => Some(id),
            DemoCamera::Free { .. } => None,
        };
        self.world
            .build(&self.view, &self.names, None, camera.position);
        if let Some(m) = marked.and_then(|m| self.view.iter().find(|e| e.id == m)) {
            self.world.highlight(m.position, camera.position);
        }
        renderer.set_particles(self.world.particle_instances());
        let size = renderer.targets.size();
        self.layer.clear();
        let (first, last) = self.player.span();
        let keyframes: Vec<u32> = self
            .player
            .demo()
            .keyframes()
            .map(|i| self.player.demo().records[i].tick)
            .collect();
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
            keyframes,
            speed: self.player.speed(),
            paused: self.player.paused(),
            following: followed.map(name),
            marked: marked.map(name),
            entities: self.view.len(),
        };
        hud::demo(&mut self.layer, size, &line);
        self.env.time = self.player.tick() as f32 / line.tick_rate.max(1) as f32;
        let desc = FrameDesc {
            camera,
            env: self.env,
            scene: &self.world.gpu,
            octree: Some(&self.world.map.static_octree),
            draws: self.world.draws(),
            objects: self.world.objects(),
            lights: self.world.lights(),
            hud: Some(&self.layer),
            debug_view: None,
            features: self.features,
        };
        self.env.frame = self.env.frame.wrapping_add(1);
        Ok(renderer.render(&desc)?)
    }

    /// The entities drawn in the last frame.
    pub fn shown(&self) -> &[InterpolatedEntity] {
        &self.view
    }

    /// The camera of the last frame.
    pub fn last_camera(&self) -> Camera {
        self.last_camera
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
}

/// What a headless demo frame showed.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoShotReport {
    pub tick: f64,
    pub entities: usize,
    pub camera: Camera,
    pub marked: Option<EntityId>,
    /// Where the marked body was drawn, when it is there.
    pub marked_at: Option<Vec3>,
}

/// Renders the demo at one tick offscreen and writes the PNG.
pub fn screenshot(shot: &DemoShot) -> anyhow::Result<DemoShotReport> {
    let mut renderer = Renderer::new_headless(shot.size.0, shot.size.1)?;
    let mut v = DemoViewer::open(&shot.demo, shot.map.as_deref(), &renderer)?;
    if let Some(t) = shot.at {
        v.player.seek(f64::from(t));
    }
    v.player.set_paused(true);
    // Entities of the tick first, so the follow camera has its body.
    v.player.entities(&mut v.view);
    v.take_events();
    if let Some(c) = shot.camera {
        v.camera = DemoCamera::Free {
            position: c.position,
            yaw: c.yaw,
            pitch: c.pitch,
        };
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
        camera: v.last_camera,
        marked,
        marked_at: marked.and_then(|m| v.view.iter().find(|e| e.id == m).map(|e| e.position)),
    })
}
