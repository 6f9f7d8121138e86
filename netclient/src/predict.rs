//! Client-side prediction of the own player, with reconciliation: every input frame the client
//! sends is stepped at once with the simulation's own movement step (`engine_sim::movement`), so
//! a key press reaches the screen on the next command tick instead of after a round trip. When
//! the server's exact state for the player arrives (`OwnState`), the predictor rewinds to it,
//! drops the frames the server has applied and replays the rest. A correction (the replayed
//! present differs from what was drawn) is hidden by a visual offset that decays linearly to
//! zero over `smoothing`, or snapped when it is large (a respawn, a teleport).
//!
//! Movers near the player are stepped with the elevator's own kinematics from their exact
//! replicated state, so a rider moves with its platform; other characters are obstacles at
//! their interpolated positions (they are not predicted). Sans-I/O and deterministic: time and
//! the other characters are passed in.
//!
//! [`CommandClock`] paces the frames: one per server tick, slowed or hurried by a few percent
//! when the server reports its input queue running long or dry.

use std::collections::VecDeque;
use std::time::Duration;

use engine_content::MapData;
use engine_protocol::EntityId;
use engine_protocol::messages::{ClientCommand, MovementParams, OwnState, Welcome};
use engine_sim::command::Command;
use engine_sim::logic::elevator::ElevatorLogic;
use engine_sim::map::{Aim, AimedVolume, MapElevator, aimed_volumes, elevators, static_world};
use engine_sim::movement::{self, MoveIntent, MoveTuning};
use engine_sim::physics::character::{CharacterConfig, CharacterState};
use engine_sim::physics::collision_scene::{
    BodyObstacle, BodyShape, CollisionScene, MoverShape, Obstacle, QueryScratch,
};
use engine_sim::physics::movers::MovableBody;
use engine_sim::physics::octree::PhysicsOctree;
use engine_sim::physics::volumes::box_touches;
use engine_sim::world::WorldConfig;
use engine_sim::world::input::sanitize;
use glam::DVec3;
use thiserror::Error;

/// Prediction settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictConfig {
    /// A correction is hidden by an offset that decays to zero over this time (Quake III: 100 ms).
    pub smoothing: Duration,
    /// A correction larger than this (metres) is shown at once: a respawn or a teleport.
    pub snap_distance: f64,
    /// Input frames kept for replay (at least a second's worth at the tick rate).
    pub max_inputs: usize,
}

impl Default for PredictConfig {
    fn default() -> Self {
        Self {
            smoothing: Duration::from_millis(100),
            snap_distance: 2.0,
            max_inputs: 256,
        }
    }
}

#[derive(Debug, Error)]
pub enum PredictError {
    #[error("the map's physics cannot be built: {0}")]
    Map(String),
    #[error("the server's movement constants are not usable ({0:?})")]
    Params(Box<MovementParams>),
}

/// Counters and the latest figures, for the debug overlay and the tests.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PredictStats {
    /// Input frames predicted when sent.
    pub frames: u64,
    /// Authoritative states taken.
    pub states: u64,
    /// Authoritative states for a frame the client predicted (`input_age` 0): checked.
    pub checked: u64,
    /// Distance between the predicted and the authoritative position at the last checked
    /// state, and the largest so far (metres).
    pub last_error: f64,
    pub max_error: f64,
    /// Checked states whose error was above 1 mm.
    pub mispredictions: u64,
    /// States for a frame the server applied on another tick than predicted (not checked).
    pub slips: u64,
    /// States after which the replayed present moved by more than 0.1 mm (smoothed or snapped).
    pub corrections: u64,
    pub snaps: u64,
    /// Ticks replayed in all, and by the last reconciliation.
    pub replayed: u64,
    pub last_replayed: u32,
    /// States older than one already taken, or for another entity: ignored.
    pub stale_states: u64,
    /// Ticks the server stepped the player without a frame (from the last state).
    pub server_starved: u32,
}

/// The predicted state after one input frame.
#[derive(Debug, Clone, PartialEq)]
struct Predicted {
    /// The server tick this frame is (or will be) applied on.
    tick: u64,
    character: CharacterState,
    yaw: f64,
    pitch: f64,
    intent: MoveIntent,
    alive: bool,
    ammo: u32,
    next_fire_tick: u64,
    fire_cooldown: u64,
    /// The movers stepped along (those the server described), by id.
    movers: Vec<(MoverShape, ElevatorLogic)>,
}

/// One predicted frame's cosmetic outcome.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameOutcome {
    /// The weapon fires this frame (the server will agree unless the state changes first):
    /// show the muzzle flash and play the shot now.
    pub fired: bool,
    pub jumped: bool,
}

/// The own player's predictor.
#[derive(Debug)]
pub struct Predictor {
    config: PredictConfig,
    world: PhysicsOctree,
    /// The map's elevators as built (shape and logic constants), by id.
    elevators: Vec<MapElevator>,
    /// The map's jump pads and teleporters, as the world builds them.
    volumes: Vec<AimedVolume>,
    tuning: MoveTuning,
    character: CharacterConfig,
    gravity: f64,
    dt: f64,
    entity: EntityId,
    scratch: QueryScratch,
    /// Frames sent and not known to be applied, oldest first, by sequence number.
    inputs: VecDeque<(u32, Vec<Command>)>,
    /// The predicted state after each of `inputs`, in the same order.
    history: VecDeque<(u32, Predicted)>,
    /// The newest authoritative state, as a starting point, and the frames it includes.
    base: Option<(Option<u32>, Predicted)>,
    /// The newest state taken (its tick).
    base_tick: Option<u32>,
    /// Drawn position = interpolated prediction + the correction offset, which decays linearly
    /// from `offset_start` to zero over `smoothing` (Quake III's `cg_errorDecay`).
    offset_start: DVec3,
    since_correction: Duration,
    previous: Option<Predicted>,
    stats: PredictStats,
}

fn v(a: [f64; 3]) -> DVec3 {
    DVec3::from_array(a)
}

impl Predictor {
    /// A predictor for the player of `welcome` on `map` (the map the client verified by digest).
    pub fn new(
        map: &MapData,
        welcome: &Welcome,
        config: PredictConfig,
    ) -> Result<Self, PredictError> {
        let p = welcome.movement;
        if !p.is_valid() || welcome.tick_rate == 0 {
            return Err(PredictError::Params(Box::new(p)));
        }
        let world_config = WorldConfig {
            tick_rate: welcome.tick_rate,
            gravity: p.gravity,
            ..WorldConfig::default()
        };
        let world = static_world(map).map_err(|e| PredictError::Map(e.to_string()))?;
        let elevators =
            elevators(map, &world_config).map_err(|e| PredictError::Map(e.to_string()))?;
        let (volumes, _left_out) = aimed_volumes(map);
        Ok(Self {
            config,
            world,
            elevators,
            volumes,
            tuning: MoveTuning {
                walk_speed: p.walk_speed,
                run_speed: p.run_speed,
                accel: p.accel,
                air_accel: p.air_accel,
                friction: p.friction,
                jump_speed: p.jump_speed,
            },
            character: CharacterConfig {
                radii: v(p.radii),
                max_slope_deg: p.max_slope_deg,
                edge_support: p.edge_support,
                skin: p.skin,
                snap_distance: p.snap_distance,
                max_slides: p.max_slides as usize,
            },
            gravity: p.gravity,
            dt: world_config.dt(),
            entity: welcome.player,
            scratch: QueryScratch::default(),
            inputs: VecDeque::new(),
            history: VecDeque::new(),
            base: None,
            base_tick: None,
            offset_start: DVec3::ZERO,
            since_correction: Duration::ZERO,
            previous: None,
            stats: PredictStats::default(),
        })
    }

    pub fn stats(&self) -> PredictStats {
        self.stats
    }

    /// The character's radii (for drawing or colliding with others like it).
    pub fn radii(&self) -> DVec3 {
        self.character.radii
    }

    /// Whether an authoritative state has arrived (until then nothing is predicted).
    pub fn is_ready(&self) -> bool {
        self.base.is_some()
    }

    /// The newest predicted state (after the last frame sent).
    fn current(&self) -> Option<&Predicted> {
        self.history
            .back()
            .map(|(_, p)| p)
            .or(self.base.as_ref().map(|(_, p)| p))
    }

    /// Whether the predicted player is alive.
    pub fn alive(&self) -> bool {
        self.current().is_some_and(|p| p.alive)
    }

    /// The predicted ellipsoid centre after the last frame (no smoothing).
    pub fn position(&self) -> Option<DVec3> {
        self.current().map(|p| p.character.position)
    }

    /// The predicted state after frame `seq`, if it is still kept.
    pub fn predicted_at(&self, seq: u32) -> Option<DVec3> {
        self.predicted(seq).map(|p| p.character.position)
    }

    fn predicted(&self, seq: u32) -> Option<&Predicted> {
        self.history.iter().find(|(s, _)| *s == seq).map(|(_, p)| p)
    }

    /// Where to draw the player: `alpha` of the way from the state before the last frame to the
    /// state after it, plus the decaying correction offset.
    pub fn display_position(&self, alpha: f64) -> Option<DVec3> {
        let now = self.current()?.character.position;
        let before = self.previous.as_ref().map_or(now, |p| p.character.position);
        Some(before.lerp(now, alpha.clamp(0.0, 1.0)) + self.offset())
    }

    /// The correction still being hidden (metres).
    pub fn offset(&self) -> DVec3 {
        let smoothing = self.config.smoothing.as_secs_f64();
        if smoothing <= 0.0 {
            return DVec3::ZERO;
        }
        let left = 1.0 - self.since_correction.as_secs_f64() / smoothing;
        self.offset_start * left.max(0.0)
    }

    /// Lets `elapsed` of the correction's smoothing pass.
    pub fn decay(&mut self, elapsed: Duration) {
        self.since_correction += elapsed;
    }

    /// A frame was sent as sequence number `seq`: predicts it at once against `others` (the
    /// other characters where they are drawn). Frames before the first authoritative state are
    /// kept and replayed once it arrives.
    pub fn on_input(
        &mut self,
        seq: u32,
        commands: &[ClientCommand],
        others: &[BodyObstacle],
    ) -> FrameOutcome {
        let commands: Vec<Command> = commands
            .iter()
            .filter_map(|c| sanitize(*c).ok().map(|(c, _)| c))
            .collect();
        self.inputs.push_back((seq, commands));
        while self.inputs.len() > self.config.max_inputs.max(1) {
            self.inputs.pop_front();
        }
        self.stats.frames += 1;
        let Some(mut state) = self.current().cloned() else {
            return FrameOutcome::default();
        };
        self.previous = Some(state.clone());
        let outcome = self.step(&mut state, self.inputs.len() - 1, others);
        self.history.push_back((seq, state));
        while self.history.len() > self.inputs.len() {
            self.history.pop_front();
        }
        outcome
    }

    /// The server's exact state of the player: checks the frame it includes against what was
    /// predicted, rewinds to it and replays the frames it does not include yet.
    pub fn on_own_state(&mut self, own: &OwnState, others: &[BodyObstacle]) {
        if own.entity != self.entity || own.verify().is_err() {
            self.stats.stale_states += 1;
            return;
        }
        if self
            .base_tick
            .is_some_and(|t| own.tick.wrapping_sub(t) as i32 <= 0)
        {
            self.stats.stale_states += 1;
            return;
        }
        self.base_tick = Some(own.tick);
        self.stats.states += 1;
        self.stats.server_starved = own.input_starved;
        let drawn_before = self.current().map(|p| p.character.position);
        let auth = self.authoritative(own);
        // The check: what we predicted for the last frame the server applied, when the server
        // applied it on this very tick.
        if let Some(last) = own.last_input
            && own.input_age == 0
            && let Some(predicted) = self.predicted(last)
        {
            if predicted.tick == auth.tick {
                let error = predicted
                    .character
                    .position
                    .distance(auth.character.position);
                self.stats.checked += 1;
                self.stats.last_error = error;
                self.stats.max_error = self.stats.max_error.max(error);
                if error > 1e-3 {
                    self.stats.mispredictions += 1;
                }
            } else {
                // The server applied the frame on another tick than predicted (its queue ran
                // dry, or it caught up a backlog): the inputs' timing slipped, not the physics.
                self.stats.slips += 1;
            }
        }
        // Drop the frames the server has applied.
        if let Some(last) = own.last_input {
            while self
                .inputs
                .front()
                .is_some_and(|(s, _)| last.wrapping_sub(*s) as i32 >= 0)
            {
                self.inputs.pop_front();
            }
        }
        let was_alive = self.current().map(|p| p.alive);
        self.base = Some((own.last_input, auth.clone()));
        // Replay the rest.
        let mut state = auth;
        let mut replayed = Vec::with_capacity(self.inputs.len());
        let mut previous: Option<Predicted> = None;
        for i in 0..self.inputs.len() {
            previous = Some(state.clone());
            self.step(&mut state, i, others);
            replayed.push((self.inputs[i].0, state.clone()));
        }
        self.stats.last_replayed = replayed.len() as u32;
        self.stats.replayed += replayed.len() as u64;
        self.history = replayed.into();
        self.previous = previous.or_else(|| self.current().cloned());
        let drawn_after = self.current().map(|p| p.character.position);
        if let (Some(before), Some(after)) = (drawn_before, drawn_after) {
            let jump = before - after;
            let respawned = was_alive == Some(false) && self.alive();
            if jump.length() > 1e-4 {
                self.stats.corrections += 1;
                let offset = self.offset() + jump;
                if respawned || offset.length() > self.config.snap_distance {
                    // A respawn or a teleport: show it at once, with no slide across the map.
                    self.offset_start = DVec3::ZERO;
                    self.previous = self.current().cloned();
                    self.stats.snaps += 1;
                } else {
                    self.offset_start = offset;
                }
                self.since_correction = Duration::ZERO;
            }
        }
    }

    /// The predicted state an `OwnState` describes.
    fn authoritative(&self, own: &OwnState) -> Predicted {
        let movers = own
            .movers
            .iter()
            .filter_map(|m| {
                let e = self.elevators.get(m.id as usize)?;
                let mut shape = e.shape.clone();
                shape.offset = v(m.offset);
                shape.velocity = v(m.velocity);
                let mut logic = e.logic.clone();
                logic.state = m.phase;
                logic.floor = (m.floor as usize).min(logic.floors.len().saturating_sub(1));
                logic.target = m
                    .target
                    .map(|t| t as usize)
                    .filter(|&t| t < logic.floors.len());
                logic.until = u64::from(m.until);
                Some((shape, logic))
            })
            .collect();
        Predicted {
            tick: u64::from(own.tick),
            character: CharacterState {
                position: v(own.position),
                velocity: v(own.velocity),
                grounded: own.grounded,
                // Written by the controller, never read by it: not replicated.
                ground_normal: DVec3::Y,
                ground: own.ground.map(Obstacle::from_contact),
            },
            yaw: own.yaw,
            pitch: own.pitch,
            intent: MoveIntent {
                forward: own.forward,
                strafe: own.strafe,
                run: own.run,
            },
            alive: own.alive,
            ammo: own.ammo,
            next_fire_tick: u64::from(own.next_fire_tick),
            fire_cooldown: u64::from(own.fire_cooldown),
            movers,
        }
    }

    /// One tick of the player with frame `inputs[i]`, in the world's order: commands, logic
    /// (intent → velocity; the elevators' kinematics), movers, then the character.
    fn step(&mut self, s: &mut Predicted, i: usize, others: &[BodyObstacle]) -> FrameOutcome {
        s.tick += 1;
        let mut jump = false;
        let mut fire = false;
        for c in &self.inputs[i].1 {
            match *c {
                Command::Move {
                    forward,
                    strafe,
                    run,
                } => s.intent.apply(forward, strafe, run),
                Command::Look { yaw, pitch } => {
                    (s.yaw, s.pitch) =
                        movement::look_angles((s.yaw, s.pitch), yaw as f64, pitch as f64);
                }
                Command::Jump => jump = true,
                Command::Fire => fire = true,
                _ => {}
            }
        }
        let mut outcome = FrameOutcome::default();
        if s.alive {
            let steer = movement::steer(
                &mut s.character,
                s.yaw,
                &s.intent,
                jump,
                &self.tuning,
                self.dt,
            );
            outcome.jumped = steer.jumped;
            if fire && s.ammo > 0 && s.tick >= s.next_fire_tick {
                outcome.fired = true;
                s.ammo -= 1;
                s.next_fire_tick = s.tick + s.fire_cooldown;
            }
        } else {
            // A dead body stops (the world's `dead_update`) and falls.
            s.character.velocity.x = 0.0;
            s.character.velocity.z = 0.0;
        }
        let mut shapes: Vec<MoverShape> = Vec::with_capacity(s.movers.len());
        for (shape, logic) in &mut s.movers {
            let motion = logic.kinematics(s.tick, self.dt, shape.offset.y);
            if let Some(v) = motion.velocity.filter(|v| v.is_finite()) {
                shape.velocity = v;
            }
            shapes.push(shape.clone());
        }
        let mut me = [MovableBody {
            id: self.entity.index,
            radii: self.character.radii,
            state: s.character,
        }];
        if shapes.iter().any(|m| m.velocity != DVec3::ZERO) {
            movement::step_movers(
                &self.world,
                &mut shapes,
                &mut me,
                self.dt,
                &mut self.scratch,
            );
            s.character.position = me[0].state.position;
            for ((shape, _), moved) in s.movers.iter_mut().zip(&shapes) {
                shape.offset = moved.offset;
            }
        }
        let scene = CollisionScene {
            world: &self.world,
            movers: &shapes,
            bodies: others,
            ignore_body: Some(self.entity.index),
            ignore_mover: None,
        };
        movement::walk(
            &self.character,
            &mut s.character,
            &scene,
            self.dt,
            self.gravity,
            &mut self.scratch,
        );
        if s.alive {
            self.touch_volumes(s);
        }
        outcome
    }

    /// The world's trigger phase for the own player: a jump pad it touches throws it, a
    /// teleporter sends it (to the destination itself: the server moves it aside if another
    /// body stands there, and the correction shows it), with the same functions the world uses.
    fn touch_volumes(&self, s: &mut Predicted) {
        let (position, radii) = (s.character.position, self.character.radii);
        let mut throw = None;
        let mut send = None;
        for v in &self.volumes {
            if !box_touches(v.centre, v.half_extents, position, radii) {
                continue;
            }
            match &v.aim {
                Aim::JumpPad(pad) => {
                    throw = pad
                        .throw(&self.character, &s.character, self.gravity)
                        .or(throw);
                }
                Aim::Teleporter(t) => send = Some(t.arrival(s.character.velocity)),
            }
        }
        if let Some(velocity) = throw {
            engine_sim::logic::jump_pad::apply_throw(&mut s.character, velocity);
        }
        if let Some((feet, yaw, velocity)) = send {
            let centre = feet + DVec3::new(0.0, self.character.centre_above_feet(), 0.0);
            engine_sim::logic::teleporter::apply_send(&mut s.character, centre, velocity);
            (s.yaw, s.pitch) = movement::look_angles((s.yaw, s.pitch), yaw, s.pitch);
        }
    }
}

/// The other characters as obstacles for the predicted player: ellipsoids of `radii` at the
/// positions given (the interpolated view), leaving out `me`.
pub fn obstacles(
    me: EntityId,
    radii: DVec3,
    others: impl IntoIterator<Item = (EntityId, DVec3)>,
) -> Vec<BodyObstacle> {
    others
        .into_iter()
        .filter(|(id, p)| *id != me && p.is_finite())
        .map(|(id, centre)| BodyObstacle {
            id: id.index,
            shape: BodyShape::Ellipsoid { radii },
            centre,
        })
        .collect()
}

/// Paces input frames: one per server tick of local time, stretched or shrunk by up to a few
/// percent so the server's input queue stays short but never runs dry (Overwatch's command-rate
/// adjustment, simplified).
#[derive(Debug, Clone)]
pub struct CommandClock {
    tick: f64,
    /// Multiplier on the frame interval: > 1 slower, < 1 faster.
    dilation: f64,
    next: Option<Duration>,
    last: Option<Duration>,
    /// Feedback window: the smallest backlog seen and the starvation count at its start.
    window_start: Option<Duration>,
    min_backlog: u16,
    starved_at_start: Option<u32>,
    starved_now: u32,
}

/// Most frames one call to [`CommandClock::due`] releases (a stalled client catches up only
/// this far; the rest of the stall is skipped).
pub const MAX_FRAMES_PER_CALL: u32 = 4;

impl CommandClock {
    pub fn new(tick_rate: u32) -> Self {
        Self {
            tick: 1.0 / f64::from(tick_rate.max(1)),
            dilation: 1.0,
            next: None,
            last: None,
            window_start: None,
            min_backlog: u16::MAX,
            starved_at_start: None,
            starved_now: 0,
        }
    }

    fn interval(&self) -> Duration {
        Duration::from_secs_f64(self.tick * self.dilation)
    }

    /// How many frames are due at `now` (the first call releases one at once).
    pub fn due(&mut self, now: Duration) -> u32 {
        let Some(mut next) = self.next else {
            self.next = Some(now + self.interval());
            self.last = Some(now);
            return 1;
        };
        let mut n = 0;
        while next <= now && n < MAX_FRAMES_PER_CALL {
            self.last = Some(next);
            next += self.interval();
            n += 1;
        }
        if next <= now {
            // A long stall: skip ahead rather than flood the server.
            self.last = Some(now);
            next = now + self.interval();
        }
        self.next = Some(next);
        n
    }

    /// How far `now` is between the last frame and the next (0..1): the interpolation factor
    /// for drawing the predicted player.
    pub fn alpha(&self, now: Duration) -> f64 {
        match (self.last, self.next) {
            (Some(last), Some(next)) if next > last => (now.saturating_sub(last).as_secs_f64()
                / (next - last).as_secs_f64())
            .clamp(0.0, 1.0),
            _ => 1.0,
        }
    }

    /// The current interval multiplier.
    pub fn dilation(&self) -> f64 {
        self.dilation
    }

    /// The server's word on its input queue (from each `OwnState`): over half-second windows,
    /// a starved tick or a queue that ran empty hurries the frames by 3 %; a queue that never
    /// fell below 4 frames (more latency than jitter needs) slows them by 2 %; otherwise the
    /// pace returns to the tick rate.
    pub fn on_server_queue(&mut self, now: Duration, backlog: u16, starved: u32) {
        self.min_backlog = self.min_backlog.min(backlog);
        self.starved_now = starved;
        let start = *self.window_start.get_or_insert(now);
        let at_start = *self.starved_at_start.get_or_insert(starved);
        if now.saturating_sub(start) < Duration::from_millis(500) {
            return;
        }
        self.dilation = if self.starved_now.wrapping_sub(at_start) > 0 || self.min_backlog == 0 {
            0.97
        } else if self.min_backlog >= 4 && self.min_backlog != u16::MAX {
            1.02
        } else {
            1.0
        };
        self.window_start = Some(now);
        self.starved_at_start = Some(self.starved_now);
        self.min_backlog = u16::MAX;
    }
}
