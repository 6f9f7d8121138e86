//! One player's game, whatever shows it: the connection ([`NetClient`] on its own runtime), the
//! map the server names (loaded on join, reloaded when the server changes maps), the input
//! sent once per server tick ([`CommandClock`]), the own player predicted from it
//! ([`Predictor`]: the camera moves on the next tick, not a round trip later; `--no-predict`
//! draws the interpolated entity instead), the other entities, lights and effects, and the HUD
//! or the screen of the connection's state.
//! The window (`app::window`) and the headless live mode (`app::headless_live`) both drive it a
//! frame at a time with [`GameClient::frame`], then present or read back the renderer's output.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use engine_netclient::predict::{self, CommandClock, PredictConfig, PredictStats, Predictor};
use engine_protocol::EntityId;
use engine_protocol::messages::{
    AnimationKind, ClientCommand, DeathCause, DisconnectReason, EntityKind, Fingerprint, GameEvent,
};
use engine_sim::physics::collision_scene::BodyObstacle;
use glam::Vec3;

use super::hud::{self, DebugStats, HudState, PredictionLine, Screen};
use super::input::{InputState, yaw_of};
use super::watch::{WatchCamera, watchable};
use super::world::{EYE_HEIGHT, WorldView, resolve_map};
use crate::net::{ClientEvent, ConnectConfig, ConnectionStatus, InterpolatedEntity, NetClient};
use crate::render::{Camera, Features, FrameEnv, FrameStats, HudLayer, RenderError, Renderer};

/// Behind the connection-state screens.
const SCREEN_BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.02,
    g: 0.025,
    b: 0.035,
    a: 1.0,
};

/// How to join.
#[derive(Debug, Clone, PartialEq)]
pub struct GameOptions {
    pub server: SocketAddr,
    /// The certificate's SHA-256; found in the local rendezvous file when `None`.
    pub fingerprint: Option<Fingerprint>,
    pub name: String,
    /// A local copy of the server's map (its digest must match).
    pub map: Option<PathBuf>,
    /// Reconnect with backoff when the connection drops.
    pub reconnect: bool,
    /// Predict the own player (client-side prediction with reconciliation).
    pub predict: bool,
    /// Join as a spectator: no body; the camera follows any player or flies (`app::watch`).
    pub spectate: bool,
}

/// What went wrong before the game could start.
#[derive(Debug, thiserror::Error)]
pub enum GameError {
    #[error("cannot start the network runtime: {0}")]
    Runtime(std::io::Error),
    #[error(transparent)]
    Connect(#[from] crate::net::ConnectError),
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// What one frame did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameReport {
    pub in_game: bool,
    /// The camera position drawn (the player's eye), when in game.
    pub eye: Option<Vec3>,
    pub stats: FrameStats,
    pub entities: usize,
}

/// Counters over the whole session.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GameCounters {
    pub frames: u64,
    pub input_frames: u64,
    pub fire_commands: u64,
    /// Shots the prediction showed at once (muzzle flash, recoil, the fire-sound hook).
    pub predicted_shots: u64,
    /// Authoritative states reconciled, and the wall time spent rewinding and replaying them.
    pub reconciles: u64,
    pub reconcile_ns: u64,
    pub map_loads: u64,
}

/// A sound the game asks for: the hook an audio layer plays from (`GameClient::take_cues`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SoundCue {
    /// The player's own shot, at once (predicted).
    OwnShot,
    /// The player's own jump, at once (predicted).
    OwnJump,
}

/// Cues kept for an audio layer that has not taken them (older ones are dropped).
const MAX_CUES: usize = 64;

/// The player's game.
#[derive(Debug)]
pub struct GameClient {
    // Field order is drop order: the connection goes before its runtime.
    net: NetClient,
    runtime: tokio::runtime::Runtime,
    options: GameOptions,
    pub input: InputState,
    world: Option<WorldView>,
    /// Why the map could not be shown: the session is over.
    fatal: Option<String>,
    pub hud: HudState,
    names: BTreeMap<EntityId, String>,
    view: Vec<InterpolatedEntity>,
    player: Option<EntityId>,
    /// The player entity the look angles were last taken from.
    look_from: Option<EntityId>,
    tick_rate: u32,
    /// Paces the input frames (one per server tick).
    clock: Option<CommandClock>,
    /// The own player's prediction, once the map is loaded (none with `--no-predict`).
    predictor: Option<Predictor>,
    /// The map's collision geometry, kept to rebuild the predictor on a rejoin.
    physics_map: Option<engine_content::MapData>,
    /// Visual recoil of predicted shots (radians of pitch, decaying).
    recoil: f32,
    /// Corrections per second for the overlay: (when counted, count then, rate).
    correction_meter: (Duration, u64, f64),
    /// Ticks replayed in the last frame.
    replayed_this_frame: u32,
    cues: std::collections::VecDeque<SoundCue>,
    last_frame: Option<Duration>,
    frame_times: std::collections::VecDeque<f64>,
    reconnect_since: Option<(u32, Duration)>,
    connect_since: Duration,
    snapshot_meter: (Duration, u64, f64),
    /// Per-pass GPU times for the overlay and when they were read: reading waits for the GPU,
    /// so it happens four times a second, not every frame.
    gpu_passes: (Duration, Vec<(&'static str, f64)>),
    /// The last frame was in game (transitions are logged).
    was_in_game: bool,
    pub debug: bool,
    pub features: Features,
    layer: HudLayer,
    env: FrameEnv,
    pub counters: GameCounters,
    /// A spectator's camera (`None` when playing).
    pub watch: Option<WatchCamera>,
    /// When the spectator's camera was last reported.
    camera_sent: Duration,
}

impl GameClient {
    /// Starts connecting.
    pub fn connect(options: GameOptions, input: InputState) -> Result<Self, GameError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("client-net")
            .enable_all()
            .build()
            .map_err(GameError::Runtime)?;
        let mut config = ConnectConfig::new(options.server);
        config.fingerprint = options.fingerprint;
        config.session.name = options.name.clone();
        config.reconnect = options.reconnect;
        config.session.spectate = options.spectate;
        let mut options = options;
        options.predict &= !options.spectate;
        let watch = options.spectate.then(WatchCamera::default);
        let net = {
            let _guard = runtime.enter();
            NetClient::start(config)?
        };
        Ok(Self {
            net,
            runtime,
            options,
            input,
            world: None,
            fatal: None,
            hud: HudState::default(),
            names: BTreeMap::new(),
            view: Vec::new(),
            player: None,
            look_from: None,
            tick_rate: 60,
            clock: None,
            predictor: None,
            physics_map: None,
            recoil: 0.0,
            correction_meter: (Duration::ZERO, 0, 0.0),
            replayed_this_frame: 0,
            cues: std::collections::VecDeque::new(),
            last_frame: None,
            frame_times: std::collections::VecDeque::new(),
            reconnect_since: None,
            connect_since: Duration::ZERO,
            snapshot_meter: (Duration::ZERO, 0, 0.0),
            gpu_passes: (Duration::ZERO, Vec::new()),
            was_in_game: false,
            debug: false,
            features: Features::default(),
            layer: HudLayer::new(),
            env: FrameEnv::default(),
            counters: GameCounters::default(),
            watch,
            camera_sent: Duration::ZERO,
        })
    }

    /// Whether this client watches as a spectator.
    pub fn spectating(&self) -> bool {
        self.watch.is_some()
    }

    /// Players, then soldiers, in view (a spectator cycles through them).
    pub fn watchable(&self) -> Vec<EntityId> {
        let known: Vec<_> = self.view.iter().map(|e| (e.id, e.kind)).collect();
        watchable(known.into_iter())
    }

    /// A spectator follows the next (`forward`) or previous player.
    pub fn cycle_follow(&mut self, forward: bool) {
        let players = self.watchable();
        if let Some(w) = &mut self.watch {
            w.cycle(&players, forward);
        }
    }

    /// A spectator switches between following and free flight.
    pub fn toggle_free(&mut self) {
        let players = self.watchable();
        if let Some(w) = &mut self.watch {
            w.toggle_free(None, &players);
        }
    }

    /// A spectator reports its camera to the server once per tick: what it is sent is what
    /// is around it.
    fn send_camera(&mut self, now: Duration) {
        let Some(w) = &self.watch else { return };
        let period = Duration::from_secs_f64(1.0 / f64::from(self.tick_rate.max(1)));
        if self.net.status() != ConnectionStatus::Connected
            || now.saturating_sub(self.camera_sent) < period
        {
            return;
        }
        self.camera_sent = now;
        self.net.send_camera(w.last().position);
    }

    /// The connection.
    pub fn net(&self) -> &NetClient {
        &self.net
    }

    /// Time since the client started (the connection's clock).
    pub fn now(&self) -> Duration {
        self.net.now()
    }

    /// The entity this client plays, once joined.
    pub fn player(&self) -> Option<EntityId> {
        self.player
    }

    /// The loaded world, once joined and the map is loaded.
    pub fn world(&self) -> Option<&WorldView> {
        self.world.as_ref()
    }

    /// The screen the connection's state calls for.
    pub fn screen(&self) -> Screen {
        if let Some(reason) = &self.fatal {
            return Screen::Disconnected {
                reason: reason.clone(),
            };
        }
        let now = self.now();
        match self.net.status() {
            ConnectionStatus::Connecting { attempt } => Screen::Connecting {
                server: self.options.server.to_string(),
                attempt,
                stage: 0,
                elapsed: now.saturating_sub(self.connect_since),
            },
            ConnectionStatus::Connected => {
                let map = self
                    .net
                    .with_session(|s| s.welcome().map(|w| w.map.clone()))
                    .unwrap_or_default();
                if self.world.is_none() {
                    Screen::Loading { map, stage: 2 }
                } else if self.watch.is_none() && self.player_entity().is_none() {
                    Screen::Loading { map, stage: 3 }
                } else {
                    Screen::InGame
                }
            }
            ConnectionStatus::Reconnecting {
                attempt,
                delay,
                last,
            } => {
                let since = self
                    .reconnect_since
                    .filter(|(a, _)| *a == attempt)
                    .map_or(now, |(_, t)| t);
                Screen::Reconnecting {
                    attempt,
                    remaining: delay.saturating_sub(now.saturating_sub(since)),
                    last,
                }
            }
            ConnectionStatus::Closed { reason } => Screen::Disconnected {
                reason: describe_reason(&reason),
            },
        }
    }

    fn player_entity(&self) -> Option<&InterpolatedEntity> {
        let id = self.player?;
        self.view.iter().find(|e| e.id == id)
    }

    fn name_of(&self, id: EntityId) -> String {
        if Some(id) == self.player {
            return "you".into();
        }
        self.names
            .get(&id)
            .cloned()
            .unwrap_or_else(|| format!("#{}", id.index))
    }

    fn handle_events(&mut self, now_s: f64) {
        for event in self.net.take_events() {
            match event {
                ClientEvent::Joined(w) => {
                    self.player = (w.player != EntityId::NOBODY).then_some(w.player);
                    self.look_from = None;
                    self.tick_rate = w.tick_rate.max(1);
                    // A new session: new sequence numbers, a new player entity.
                    self.clock = None;
                    self.predictor = None;
                    self.hud.health = self.player.map(|_| (100.0, 100.0));
                    self.hud.alive = true;
                    let reload = self
                        .world
                        .as_ref()
                        .is_none_or(|v| !v.digest_hex().eq_ignore_ascii_case(&w.map_digest));
                    if reload {
                        self.world = None;
                        self.physics_map = None;
                    }
                    self.hud
                        .push_message(now_s, format!("joined the game on {}", w.map));
                }
                ClientEvent::Spawned { entity, name, .. } => {
                    self.names.insert(entity, name);
                }
                ClientEvent::Despawned { entity, .. } => {
                    self.names.remove(&entity);
                }
                ClientEvent::Game { event, .. } => self.on_game_event(now_s, &event),
                ClientEvent::Match { info, .. } => {
                    self.hud.match_line = Some(match info.winner {
                        Some(w) => format!("{} won the match", self.name_of(w)),
                        None => {
                            let mine = self
                                .player
                                .and_then(|p| info.scores.iter().find(|r| r.entity == p))
                                .map_or(0, |r| r.frags);
                            let leader = info.scores.first().map_or(0, |r| r.frags);
                            format!(
                                "first to {} frags - you {mine}, leader {leader}",
                                info.frag_limit
                            )
                        }
                    });
                }
                ClientEvent::Notice { text, .. } => self.hud.push_message(now_s, text),
                ClientEvent::Status { status, .. } => {
                    self.hud.health = Some((status.health, status.max_health));
                    self.hud.armour = Some(status.armour);
                    self.hud.ammo = Some((status.ammo, status.max_ammo));
                    self.hud.alive = status.alive;
                }
                ClientEvent::Closed { reason, by_peer } => {
                    if by_peer {
                        self.hud
                            .push_message(now_s, format!("server: {}", describe_reason(&reason)));
                    }
                    self.player = None;
                }
                ClientEvent::Frame(_) => {}
            }
        }
    }

    fn on_game_event(&mut self, now_s: f64, event: &GameEvent) {
        let me = self.player;
        match event {
            GameEvent::Damaged { target, health, .. } if Some(*target) == me => {
                let max = self.hud.health.map_or(100.0, |(_, m)| m);
                self.hud.health = Some((*health, max));
            }
            GameEvent::Died {
                victim,
                killer,
                cause,
            } => {
                if Some(*victim) == me {
                    self.hud.alive = false;
                    self.hud.health = Some((0.0, self.hud.health.map_or(100.0, |(_, m)| m)));
                }
                let killer = (*killer).filter(|k| k != victim).map(|k| self.name_of(k));
                let text = death_line(&self.name_of(*victim), killer.as_deref(), *cause);
                self.hud.push_message(now_s, text);
            }
            GameEvent::Respawned { entity, .. } if Some(*entity) == me => {
                self.hud.alive = true;
                self.hud.health = Some((self.hud.health.map_or(100.0, |(_, m)| m), 100.0));
                self.look_from = None;
            }
            // The server turned the player to the destination's facing: the view follows
            // (the look angles are the client's, so the next commands carry it).
            GameEvent::Teleported { entity, yaw, .. } if Some(*entity) == me => {
                self.input.set_yaw(*yaw);
            }
            GameEvent::Crushed { rider, .. } => {
                let text = format!("{} was crushed", self.name_of(*rider));
                self.hud.push_message(now_s, text);
            }
            GameEvent::MatchOver { winner, frags } => {
                let text = match winner {
                    Some(w) => format!("match over: {} wins with {frags} frags", self.name_of(*w)),
                    None => "match over".into(),
                };
                self.hud.push_message(now_s, text);
            }
            GameEvent::MatchRestarted => self.hud.push_message(now_s, "new match".into()),
            _ => {}
        }
        // The prediction already showed the own shots.
        let shown = self.predicting()
            && matches!(event, GameEvent::Fired { shooter, .. } if Some(*shooter) == me);
        if let Some(world) = &mut self.world
            && !shown
        {
            let view = &self.view;
            world.on_event(event, |id| view.iter().find(|e| e.id == id).copied());
        }
    }

    /// The other characters where they are drawn, as obstacles for the predicted player (the
    /// dead are not solid).
    fn others(&self) -> Vec<BodyObstacle> {
        let (Some(me), Some(p)) = (self.player, self.predictor.as_ref()) else {
            return Vec::new();
        };
        let die = AnimationKind::Die as u8;
        predict::obstacles(
            me,
            p.radii(),
            self.view
                .iter()
                .filter(|e| matches!(e.kind, EntityKind::Player | EntityKind::Soldier))
                .filter(|e| e.animation != die && !e.stale)
                .map(|e| (e.id, e.position.as_dvec3())),
        )
    }

    /// Sends the input frames due (one per server tick) and predicts each one; takes the
    /// server's newest own state first, so the frames are predicted from the freshest base.
    fn send_input(&mut self, now: Duration) {
        if self.net.status() != ConnectionStatus::Connected || self.player.is_none() {
            return;
        }
        let others = if self.predictor.is_some() {
            self.others()
        } else {
            Vec::new()
        };
        if let Some(own) = self.net.take_own_state() {
            let clock = self
                .clock
                .get_or_insert_with(|| CommandClock::new(self.tick_rate));
            clock.on_server_queue(now, own.input_backlog, own.input_starved);
            if let Some(p) = &mut self.predictor {
                let before = p.stats().replayed;
                let started = std::time::Instant::now();
                p.on_own_state(&own, &others);
                self.counters.reconcile_ns += started.elapsed().as_nanos() as u64;
                self.counters.reconciles += 1;
                self.replayed_this_frame += (p.stats().replayed - before) as u32;
            }
        }
        let due = self
            .clock
            .get_or_insert_with(|| CommandClock::new(self.tick_rate))
            .due(now);
        for _ in 0..due {
            let commands = self.input.commands();
            self.counters.fire_commands += commands
                .iter()
                .filter(|c| matches!(c, ClientCommand::Fire))
                .count() as u64;
            let seq = self.net.send_input(&commands);
            self.counters.input_frames += 1;
            if let (Some(seq), Some(p)) = (seq, self.predictor.as_mut()) {
                let outcome = p.on_input(seq, &commands, &others);
                if outcome.fired {
                    self.predicted_shot();
                }
                if outcome.jumped {
                    self.cue(SoundCue::OwnJump);
                }
            }
        }
    }

    /// Cosmetic feedback of the player's own shot, at once: the muzzle flash and sparks, a
    /// kick of the view, and the fire-sound hook (counted). Damage and hits stay the server's.
    fn predicted_shot(&mut self) {
        self.counters.predicted_shots += 1;
        self.cue(SoundCue::OwnShot);
        self.recoil = (self.recoil + 0.035).min(0.12);
        if let (Some(world), Some(p)) = (self.world.as_mut(), self.predictor.as_ref())
            && let Some(at) = p.position()
        {
            let (sy, cy) = self.input.yaw.sin_cos();
            let (sp, cp) = self.input.pitch.sin_cos();
            let forward = Vec3::new(sy * cp, sp, cy * cp);
            world.own_shot(at.as_vec3() + Vec3::Y * EYE_HEIGHT, forward);
        }
    }

    fn cue(&mut self, cue: SoundCue) {
        if self.cues.len() >= MAX_CUES {
            self.cues.pop_front();
        }
        self.cues.push_back(cue);
    }

    /// The sounds asked for since the last call, oldest first.
    pub fn take_cues(&mut self) -> Vec<SoundCue> {
        self.cues.drain(..).collect()
    }

    /// Sends input now if a frame is due; call as soon as a key or button changes.
    pub fn input_changed(&mut self) {
        let now = self.now();
        self.send_input(now);
    }

    /// Whether the own player is drawn from the prediction.
    pub fn predicting(&self) -> bool {
        self.predictor
            .as_ref()
            .is_some_and(|p| p.is_ready() && p.alive())
    }

    /// The prediction's counters, when predicting.
    pub fn prediction_stats(&self) -> Option<PredictStats> {
        self.predictor.as_ref().map(Predictor::stats)
    }

    /// Runs one frame: network events, input, the world or the state screen, the HUD; renders
    /// into `renderer`'s output (present or read it back afterwards).
    pub fn frame(&mut self, renderer: &mut Renderer) -> Result<FrameReport, GameError> {
        let now = self.now();
        let now_s = now.as_secs_f64();
        let dt = self
            .last_frame
            .map_or(0.0, |t| now.saturating_sub(t).as_secs_f64());
        self.last_frame = Some(now);
        if dt > 0.0 {
            self.frame_times.push_back(dt);
            if self.frame_times.len() > 60 {
                self.frame_times.pop_front();
            }
        }
        self.counters.frames += 1;
        self.handle_events(now_s);
        self.hud.expire(now_s);
        match self.net.status() {
            ConnectionStatus::Reconnecting { attempt, .. }
                if self.reconnect_since.is_none_or(|(a, _)| a != attempt) =>
            {
                self.reconnect_since = Some((attempt, now));
            }
            ConnectionStatus::Connecting { .. } if self.reconnect_since.take().is_some() => {
                self.connect_since = now;
            }
            _ => {}
        }
        // Load the server's map after the loading screen has been shown once.
        if self.world.is_none()
            && self.fatal.is_none()
            && self.counters.frames > 1
            && self.net.status() == ConnectionStatus::Connected
            && let Some(w) = self.net.with_session(|s| s.welcome().cloned())
        {
            {
                match resolve_map(&w.map, &w.map_digest, self.options.map.as_deref())
                    .map_err(|e| e.to_string())
                    .and_then(|map| {
                        let view = WorldView::new(renderer, map.scene).map_err(|e| e.to_string());
                        view.map(|v| (v, map.physics))
                    }) {
                    Ok((world, physics)) => {
                        self.world = Some(world);
                        self.physics_map = Some(physics);
                        self.counters.map_loads += 1;
                    }
                    Err(reason) => {
                        tracing::error!(%reason, "cannot show the server's map");
                        self.fatal = Some(reason);
                        let net = &mut self.net;
                        self.runtime.block_on(net.close());
                    }
                }
            }
        }
        // The predictor for this session's player, once the map is there.
        if self.options.predict
            && self.predictor.is_none()
            && let Some(map) = &self.physics_map
            && let Some(w) = self.net.with_session(|s| s.welcome().cloned())
        {
            match Predictor::new(map, &w, PredictConfig::default()) {
                Ok(p) => self.predictor = Some(p),
                Err(e) => {
                    tracing::warn!(error = %e, "no prediction: the player is drawn from snapshots");
                    self.options.predict = false;
                }
            }
        }
        let render_tick = self.net.entities(&mut self.view);
        // Take the look angles from the player's entity when it (re)appears.
        if let Some(p) = self.player_entity().copied()
            && self.look_from != Some(p.id)
        {
            self.input.set_look(yaw_of(p.rotation), 0.0);
            self.look_from = Some(p.id);
        }
        self.replayed_this_frame = 0;
        self.send_input(now);
        self.send_camera(now);
        if let Some(p) = &mut self.predictor {
            p.decay(Duration::from_secs_f64(dt));
        }
        self.recoil *= (-dt as f32 / 0.08).exp();
        if let Some(world) = &mut self.world {
            world.advance(dt as f32);
        }
        let size = renderer.targets.size();
        self.layer.clear();
        let screen = self.screen();
        let mut report = FrameReport {
            entities: self.view.len(),
            ..Default::default()
        };
        let me = self.player_entity().copied();
        let debug = self.debug.then(|| self.debug_stats(renderer));
        let watching = self.watch.is_some();
        let in_game =
            screen == Screen::InGame && self.world.is_some() && (me.is_some() || watching);
        if in_game != self.was_in_game {
            self.was_in_game = in_game;
            if in_game {
                tracing::info!(server = %self.options.server, "in game");
            } else {
                tracing::info!(?screen, "left the game view");
            }
        }
        let (Screen::InGame, Some(world), true) = (&screen, self.world.as_mut(), in_game) else {
            hud::screen(&mut self.layer, size, &screen);
            renderer.render_overlay(&self.layer, SCREEN_BACKGROUND)?;
            return Ok(report);
        };
        let (camera, hide) = match (&mut self.watch, me) {
            (Some(w), _) => {
                let camera = w.camera(&self.view, dt as f32);
                let following = w.followed().map(|id| {
                    self.names
                        .get(&id)
                        .cloned()
                        .unwrap_or_else(|| format!("#{}", id.index))
                });
                self.hud.spectating = Some(format!(
                    "SPECTATING - {}  TAB next player  F free camera  WASD E Q fly",
                    following.map_or("free camera".to_string(), |n| format!("following {n}"))
                ));
                (camera, None)
            }
            (None, Some(me)) => {
                let predicted = self
                    .predictor
                    .as_ref()
                    .filter(|p| p.is_ready() && p.alive())
                    .zip(self.clock.as_ref())
                    .and_then(|(p, clock)| p.display_position(clock.alpha(now)));
                let body = predicted.map_or(me.position, |p| p.as_vec3());
                let eye = body + Vec3::Y * EYE_HEIGHT;
                let camera = Camera::new(eye, self.input.yaw, self.input.pitch + self.recoil);
                (camera, Some(me.id))
            }
            (None, None) => {
                hud::screen(&mut self.layer, size, &screen);
                renderer.render_overlay(&self.layer, SCREEN_BACKGROUND)?;
                return Ok(report);
            }
        };
        let eye = camera.position;
        hud::in_game(&mut self.layer, size, &self.hud, debug.as_ref());
        let clock = super::world::AnimClock {
            tick: render_tick.unwrap_or(0.0),
            tick_rate: f64::from(self.tick_rate.max(1)),
        };
        world.build(&self.view, &self.names, hide, eye, clock);
        renderer.set_particles(world.particle_instances());
        self.env.time = now_s as f32;
        self.env.ambient = world.map.environment.sky;
        self.env.ambient_ground = world.map.environment.ground;
        let desc = world.frame_desc(camera, self.env, Some(&self.layer), None, self.features);
        self.env.frame = self.env.frame.wrapping_add(1);
        report.stats = renderer.render(&desc)?;
        report.in_game = true;
        report.eye = Some(eye);
        Ok(report)
    }

    fn debug_stats(&mut self, renderer: &Renderer) -> DebugStats {
        let now = self.now();
        let mean = if self.frame_times.is_empty() {
            0.0
        } else {
            self.frame_times.iter().sum::<f64>() / self.frame_times.len() as f64
        };
        let (rtt, interp, loss, frames, tick) = self.net.with_session(|s| {
            let st = s.stats();
            let loss = st.assembler.abandoned as f64
                / (st.assembler.frames + st.assembler.abandoned).max(1) as f64;
            (
                s.clock().rtt(),
                s.interpolation_delay(),
                loss,
                st.assembler.frames,
                s.clock().server_tick(now),
            )
        });
        if self.gpu_passes.1.is_empty() || now >= self.gpu_passes.0 + Duration::from_millis(250) {
            self.gpu_passes = (now, renderer.pass_times());
        }
        let (at, count, rate) = self.snapshot_meter;
        if now >= at + Duration::from_secs(1) {
            let r = (frames.saturating_sub(count)) as f64 / (now - at).as_secs_f64();
            self.snapshot_meter = (now, frames, r);
        }
        DebugStats {
            fps: if mean > 0.0 { 1.0 / mean } else { 0.0 },
            frame_ms: mean * 1e3,
            gpu_passes: self.gpu_passes.1.clone(),
            ping_ms: rtt.map(|r| r.as_secs_f64() * 1e3),
            loss_percent: loss * 100.0,
            snapshots_per_s: if rate > 0.0 {
                rate
            } else {
                self.snapshot_meter.2
            },
            interp_ms: interp.as_secs_f64() * 1e3,
            entities: self.view.len(),
            stale: self.view.iter().filter(|e| e.stale).count(),
            particles: self.world.as_ref().map_or(0, |w| w.effect_counts().0),
            adapter: format!(
                "{} ({:?})",
                renderer.gpu.info.name, renderer.gpu.info.backend
            ),
            server_tick: tick,
            prediction: self.predictor.as_ref().map(|p| {
                let st = p.stats();
                let (at, count, rate) = self.correction_meter;
                let rate = if now >= at + Duration::from_secs(1) {
                    let r = st.corrections.saturating_sub(count) as f64 / (now - at).as_secs_f64();
                    self.correction_meter = (now, st.corrections, r);
                    r
                } else {
                    rate
                };
                PredictionLine {
                    error_mm: st.last_error * 1e3,
                    corrections_per_s: rate,
                    replayed: self.replayed_this_frame,
                    offset_mm: p.offset().length() * 1e3,
                }
            }),
        }
    }

    /// Leaves the game (the server logs `ClientQuit`) and waits up to a second for the goodbye.
    pub fn close(&mut self) {
        let net = &mut self.net;
        self.runtime.block_on(net.close());
    }
}

/// A disconnect reason as a sentence for the player.
pub fn describe_reason(reason: &DisconnectReason) -> String {
    match reason {
        DisconnectReason::ClientQuit => "you left the game".into(),
        other => other.to_string(),
    }
}

/// The kill feed's line for a death: a frag names its killer, anything else its cause.
fn death_line(victim: &str, killer: Option<&str>, cause: DeathCause) -> String {
    match (killer, cause) {
        (Some(k), DeathCause::Damage) => format!("{k} fragged {victim}"),
        _ => format!("{victim} {}", cause.phrase()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kill_feed_names_the_killer_or_the_cause() {
        assert_eq!(
            death_line("alice", Some("bob"), DeathCause::Damage),
            "bob fragged alice"
        );
        assert_eq!(death_line("alice", None, DeathCause::Damage), "alice died");
        assert_eq!(
            death_line("alice", None, DeathCause::FellOutOfWorld),
            "alice fell out of the world"
        );
        assert_eq!(
            death_line("alice", None, DeathCause::Hazard),
            "alice was killed by the map"
        );
    }
}
