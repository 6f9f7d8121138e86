//! Physics invariants a soak run checks after every tick, on the authoritative world: every
//! character's state is finite, no character is inside geometry beyond the skin, none stays
//! alive below the map's kill height (a fall out of the world must end in a death within a few
//! ticks; such falls are counted, not violations), none stays alive outside the map's
//! horizontal bounds longer or farther than a fall from the map could carry it (see
//! [`Violation::OutOfBounds`]), none is stuck for more than two seconds on walkable ground
//! while it is alive, asks to move and nothing blocks it, and no character's centre crossed
//! static geometry between two ticks (tunnelling, e.g. through the 1 cm slab). Deterministic:
//! the checker's own state is saved in reproduction files so a replay flags the same violation
//! on the same tick.

use std::collections::BTreeMap;

use engine_protocol::EntityId;
use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::command::{Command, Input};
use crate::events::Event;
use crate::logic::{Query, Value};
use crate::movement;
use crate::physics::collision_scene::{
    BodyObstacle, BodyShape, CollisionScene, MoverShape, QueryScratch,
};
use crate::physics::triangle::Ray;
use crate::physics_socket::Body;
use crate::world::World;
use engine_protocol::messages::DeathCause;

use super::expect::{BodyView, Expectations, Registration};

/// Thresholds; the defaults are what CI's soak enforces.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InvariantConfig {
    /// Smallest allowed e-space clearance (1 = touching); below it a body is inside geometry
    /// beyond the controller's skin.
    pub min_clearance: f64,
    /// How long a living body may stay below the map's kill height before it is a violation
    /// (the world kills it on the tick it crosses; this allows for the death to arrive).
    pub kill_grace_seconds: f64,
    /// Seconds without progress that count as stuck.
    pub stuck_seconds: f64,
    /// Progress below this many metres over `stuck_seconds` is none.
    pub stuck_distance: f64,
    /// How far (metres) the map's horizontal bounds are grown before a body's centre counts as
    /// outside them: a body standing on an outer edge, its 0.4 m radius over the drop, or
    /// pushed a little past it, is still on the map. Falls do not need the margin (the
    /// out-of-bounds rule gives a fall its time and room, [`Violation::OutOfBounds`]).
    pub bounds_margin: f64,
}

impl Default for InvariantConfig {
    fn default() -> Self {
        Self {
            min_clearance: 0.99,
            kill_grace_seconds: 0.1,
            stuck_seconds: 2.0,
            stuck_distance: 0.01,
            bounds_margin: 2.0,
        }
    }
}

/// One broken invariant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Violation {
    NonFinite {
        tick: u64,
        entity: EntityId,
    },
    Penetration {
        tick: u64,
        entity: EntityId,
        clearance: f64,
        position: DVec3,
    },
    BelowMap {
        tick: u64,
        entity: EntityId,
        y: f64,
    },
    Stuck {
        tick: u64,
        entity: EntityId,
        position: DVec3,
        seconds: f64,
    },
    Tunnel {
        tick: u64,
        entity: EntityId,
        from: DVec3,
        to: DVec3,
    },
    /// A living body outside the map's horizontal bounds (the XZ box of `MapData::bounds` —
    /// static triangles, entity markers and their meshes — and of every mover where it is now,
    /// grown by [`InvariantConfig::bounds_margin`]) that a fall from the map does not explain.
    /// Out there no static geometry holds a body up, so it is falling, and the world must kill
    /// it at the kill height. From the body's first tick outside (its height `y` and vertical
    /// speed `vy` then), with the world's gravity `g`, jump speed, run speed and air control:
    ///
    /// - **too long** (`far: false`): alive outside for longer than its fall to the map's kill
    ///   height can take, plus `kill_grace_seconds`: the fall from `max(y, top of the map + its
    ///   half height)` starting upward at `max(vy, 0) + jump speed` (one more jump than its state
    ///   shows, as off another falling body). `limit` is that time in seconds.
    /// - **too far** (`far: true`): farther beyond the bounds than that fall can carry it,
    ///   `v0·T + ½·a·T² + 1 m` for the fall's time `T` (the limit above), where `a` is what air
    ///   control adds to horizontal speed per second (air acceleration × run speed) and `v0` is
    ///   the larger of its horizontal speed on its first tick outside and the fastest a body can
    ///   leave the map: `√(run² + 2·g·h)`, a run plus a slide down the map's whole height `h`.
    ///   Explosions only damage; nothing else pushes a body sideways out there. `limit` is that
    ///   distance in metres.
    ///
    /// A body that walks or jumps off an outer edge dies at the kill height within both limits;
    /// one that comes back inside the bounds (air control onto a platform) ends its stretch. A
    /// dead body is not judged. Reported once per stretch.
    OutOfBounds {
        tick: u64,
        entity: EntityId,
        position: DVec3,
        /// Metres beyond the grown bounds.
        beyond: f64,
        /// Seconds alive outside so far.
        seconds: f64,
        far: bool,
        limit: f64,
    },
    /// A bot script's `expect` line that did not hold (`crate::expect`): the script's file and
    /// line, the line, why it failed, and the bot's body on the tick it failed.
    Expectation {
        tick: u64,
        entity: EntityId,
        source: String,
        line: u32,
        text: String,
        reason: String,
        body: BodyView,
    },
}

impl Violation {
    pub fn tick(&self) -> u64 {
        match self {
            Violation::NonFinite { tick, .. }
            | Violation::Penetration { tick, .. }
            | Violation::BelowMap { tick, .. }
            | Violation::Stuck { tick, .. }
            | Violation::Tunnel { tick, .. }
            | Violation::OutOfBounds { tick, .. }
            | Violation::Expectation { tick, .. } => *tick,
        }
    }

    /// The body the violation is about.
    pub fn entity(&self) -> EntityId {
        match self {
            Violation::NonFinite { entity, .. }
            | Violation::Penetration { entity, .. }
            | Violation::BelowMap { entity, .. }
            | Violation::Stuck { entity, .. }
            | Violation::Tunnel { entity, .. }
            | Violation::OutOfBounds { entity, .. }
            | Violation::Expectation { entity, .. } => *entity,
        }
    }

    /// Short name of the invariant, for reports.
    pub fn kind(&self) -> &'static str {
        match self {
            Violation::NonFinite { .. } => "non_finite",
            Violation::Penetration { .. } => "penetration",
            Violation::BelowMap { .. } => "below_map",
            Violation::Stuck { .. } => "stuck",
            Violation::Tunnel { .. } => "tunnel",
            Violation::OutOfBounds { .. } => "out_of_bounds",
            Violation::Expectation { .. } => "expectation",
        }
    }
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Violation::NonFinite { tick, entity } => {
                write!(f, "tick {tick}: {entity} has a non-finite state")
            }
            Violation::Penetration {
                tick,
                entity,
                clearance,
                position,
            } => write!(
                f,
                "tick {tick}: {entity} at {position:.3} is inside geometry (e-space clearance {clearance:.4})"
            ),
            Violation::BelowMap { tick, entity, y } => write!(
                f,
                "tick {tick}: {entity} fell below the map (y = {y:.2}, under the kill height) and did not die"
            ),
            Violation::Stuck {
                tick,
                entity,
                position,
                seconds,
            } => write!(
                f,
                "tick {tick}: {entity} stuck at {position:.3} for {seconds:.1} s on walkable ground with a free way ahead"
            ),
            Violation::Tunnel {
                tick,
                entity,
                from,
                to,
            } => write!(
                f,
                "tick {tick}: {entity} crossed static geometry moving from {from:.3} to {to:.3}"
            ),
            Violation::OutOfBounds {
                tick,
                entity,
                position,
                beyond,
                seconds,
                far: true,
                limit,
            } => write!(
                f,
                "tick {tick}: {entity} at {position:.2} is {beyond:.1} m outside the map's bounds \
                 {seconds:.2} s after it was first seen out there, farther than its fall could \
                 carry it ({limit:.1} m)"
            ),
            Violation::OutOfBounds {
                tick,
                entity,
                position,
                beyond,
                seconds,
                far: false,
                limit,
            } => write!(
                f,
                "tick {tick}: {entity} at {position:.2} is still alive outside the map's bounds \
                 ({beyond:.1} m out) after {seconds:.2} s, longer than its fall to the kill \
                 height takes ({limit:.2} s)"
            ),
            Violation::Expectation {
                tick,
                entity,
                source,
                line,
                text,
                reason,
                body,
            } => write!(
                f,
                "tick {tick}: {entity} failed `{text}` ({source}:{line}): {reason}; it was at \
                 {:.2} (feet {:.2} m), velocity {:.2}, {}, health {:.0}{}",
                body.centre,
                body.feet,
                body.velocity,
                if body.grounded {
                    "on the ground"
                } else {
                    "in the air"
                },
                body.health,
                if body.alive { "" } else { ", dead" },
            ),
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Track {
    position: DVec3,
    /// Where it was when it last made progress, and on which tick.
    anchor: DVec3,
    anchor_tick: u64,
    /// Last movement intent (forward, strafe) and heading from its inputs.
    intent: (f32, f32),
    yaw: f32,
    reported_stuck: bool,
    /// Checked at least once (inputs alone create a track too).
    seen: bool,
    /// The first tick of the current stretch alive below the kill height, and whether that
    /// stretch was reported.
    below_since: Option<u64>,
    reported_below: bool,
    /// The current stretch alive outside the map's horizontal bounds, and whether it was
    /// reported.
    outside: Option<Outside>,
    reported_outside: bool,
}

/// A stretch of ticks a living body spends outside the map's horizontal bounds: when it
/// began, how many ticks its fall may take and how far beyond the bounds it may carry the body
/// ([`Violation::OutOfBounds`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Outside {
    since: u64,
    allowed_ticks: u64,
    reach: f64,
}

/// The map's horizontal bounds as the checker holds them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Area {
    /// (x, z) of the corners.
    min: [f64; 2],
    max: [f64; 2],
    /// World Y of the top and the bottom of the map.
    top: f64,
    bottom: f64,
}

/// Metres `p` lies horizontally outside the rectangle `min..max` grown by `margin` (0 inside).
fn beyond_rect(min: [f64; 2], max: [f64; 2], margin: f64, p: DVec3) -> f64 {
    let dx = (min[0] - margin - p.x).max(p.x - max[0] - margin).max(0.0);
    let dz = (min[1] - margin - p.z).max(p.z - max[1] - margin).max(0.0);
    dx.hypot(dz)
}

/// Seconds a free fall under `g` from height `y`, starting upward at `vy`, takes to reach
/// `kill` (infinite without gravity).
fn fall_seconds(y: f64, vy: f64, kill: f64, g: f64) -> f64 {
    if g <= 0.0 || !g.is_finite() {
        return f64::INFINITY;
    }
    (vy + (vy * vy + 2.0 * g * (y - kill).max(0.0)).sqrt()) / g
}

/// The world's movement constants the out-of-bounds rule reasons with.
#[derive(Debug, Clone, Copy)]
struct Fall {
    gravity: f64,
    jump: f64,
    /// The fastest a body can leave the map horizontally (m/s).
    exit_speed: f64,
    /// The most air control adds to horizontal speed per second (m/s²).
    air: f64,
}

impl Fall {
    fn of(world: &World, area: &Area) -> Self {
        let p = movement::params(&world.config);
        let height = (area.top - area.bottom).max(0.0);
        Self {
            gravity: p.gravity,
            jump: p.jump_speed,
            exit_speed: (p.run_speed * p.run_speed + 2.0 * p.gravity.max(0.0) * height).sqrt(),
            air: p.air_accel * p.run_speed,
        }
    }
}

/// Slack on the reach of a fall (metres): a push from another body, the first tick's step.
const REACH_SLACK: f64 = 1.0;

/// The fault `soak run --plant-fault` and the tests plant to check the violation pipeline:
/// `victim` is lifted 50 m up outside the arena and the world stops killing at the bottom of
/// the map (a world bug), so the body falls forever, alive, which [`InvariantChecker`] (holding
/// the map's kill height) must report seconds later. False when `victim` is not a character.
pub fn plant_fall_fault(world: &mut World, victim: EntityId) -> bool {
    strand(world, victim, PLANTED_AT)
}

/// The planted faults' common part: `victim` is put at rest at `at` and the world stops
/// killing bodies that fall out of it. False when `victim` is not a character.
fn strand(world: &mut World, victim: EntityId, at: DVec3) -> bool {
    let Some(Body::Character { state, .. }) = world
        .scene_mut()
        .get_mut(victim)
        .and_then(|e| e.physics.as_mut())
        .map(|p| &mut p.body)
    else {
        return false;
    };
    state.position = at;
    state.velocity = DVec3::ZERO;
    world.set_kill_height(f64::NEG_INFINITY);
    true
}

/// Where [`plant_fall_fault`] puts its victim.
pub const PLANTED_AT: DVec3 = DVec3::new(60.0, 50.0, 60.0);

/// How far beyond the map's bounds [`plant_out_of_bounds_fault`] puts its victim (metres).
pub const FAR_OUT: f64 = 500.0;

/// The out-of-bounds fault the tests plant: `victim` is put [`FAR_OUT`] metres east of the
/// map's bounds (`MapData::bounds`), level with the top of the map, at rest, and the world
/// stops killing at the bottom of the map (a world bug), so it would fall forever out there.
/// No fall from the map reaches that far: [`InvariantChecker`] must report a
/// [`Violation::OutOfBounds`] on the first tick it sees it, long before the body falls below
/// the kill height. Returns where it was put (a teleport: tell the checker with a `Respawned`
/// event); `None` when `victim` is not a character.
pub fn plant_out_of_bounds_fault(
    world: &mut World,
    map: &engine_content::MapData,
    victim: EntityId,
) -> Option<DVec3> {
    let b = map.bounds;
    let at = DVec3::new(
        f64::from(b.max[0]) + FAR_OUT,
        f64::from(b.max[1]) + 1.0,
        f64::from(b.min[2] + b.max[2]) / 2.0,
    );
    strand(world, victim, at).then_some(at)
}

/// Checks the invariants tick after tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InvariantChecker {
    pub config: InvariantConfig,
    /// The map's kill height (`MapData::kill_height`, not the world's: a world that stopped
    /// killing is what this catches).
    kill_height: f64,
    /// The map's horizontal bounds, top and bottom (`MapData::bounds`).
    area: Area,
    tracks: BTreeMap<EntityId, Track>,
    /// Character states checked so far.
    pub checks: u64,
    /// Deaths by falling out of the world (legitimate: counted, not violations).
    pub falls: u64,
    /// Of those, the deaths outside the map's horizontal bounds (off an outer edge).
    pub falls_outside_bounds: u64,
    /// The bot scripts' expectations being judged, and how those that ended did.
    pub expectations: Expectations,
}

impl InvariantChecker {
    pub fn new(config: InvariantConfig, map: &engine_content::MapData) -> Self {
        let b = map.bounds;
        Self {
            config,
            kill_height: map.kill_height(),
            area: Area {
                min: [f64::from(b.min[0]), f64::from(b.min[2])],
                max: [f64::from(b.max[0]), f64::from(b.max[2])],
                top: f64::from(b.max[1]),
                bottom: f64::from(b.min[1]),
            },
            tracks: BTreeMap::new(),
            checks: 0,
            falls: 0,
            falls_outside_bounds: 0,
            expectations: Expectations::default(),
        }
    }

    /// Starts judging a bot script's expectation, on the world after `tick` (call before
    /// [`Self::check`] of the same tick; a replay does the same in the same order).
    pub fn expect(&mut self, world: &World, tick: u64, registration: Registration) {
        self.expectations.register(world, tick, registration);
    }

    /// Metres `p` lies outside the map's horizontal bounds grown by the margin, given the
    /// movers where they are now (0 when inside any of them).
    fn beyond_bounds(&self, movers: &[MoverShape], p: DVec3) -> f64 {
        let margin = self.config.bounds_margin;
        movers
            .iter()
            .map(|m| {
                let b = m.world_bounds();
                beyond_rect([b.min.x, b.min.z], [b.max.x, b.max.z], margin, p)
            })
            .fold(
                beyond_rect(self.area.min, self.area.max, margin, p),
                f64::min,
            )
    }

    /// Checks the world after `tick` ran with `inputs` and produced `events`.
    pub fn check(
        &mut self,
        world: &World,
        tick: u64,
        inputs: &[Input],
        events: &[Event],
    ) -> Vec<Violation> {
        let mut out = Vec::new();
        for input in inputs {
            let t = self.tracks.entry(input.entity).or_default();
            match input.command {
                Command::Move {
                    forward, strafe, ..
                } => t.intent = (forward, strafe),
                Command::Look { yaw, .. } => t.yaw = yaw,
                _ => {}
            }
        }
        let movers: Vec<MoverShape> = world
            .scene()
            .iter()
            .filter_map(|e| match e.physics.as_ref().map(|p| &p.body) {
                Some(Body::Mover { shape }) => Some(shape.clone()),
                _ => None,
            })
            .collect();
        for e in events {
            if let Event::Died {
                victim,
                cause: DeathCause::FellOutOfWorld,
                ..
            } = e
            {
                self.falls += 1;
                if world
                    .position(*victim)
                    .is_some_and(|p| self.beyond_bounds(&movers, p) > 0.0)
                {
                    self.falls_outside_bounds += 1;
                }
            }
        }
        // Teleports are not motion: respawned and teleported entities start a fresh track.
        let teleported: Vec<EntityId> = events
            .iter()
            .filter_map(|e| match e {
                Event::Respawned { entity, .. }
                | Event::Spawned { entity }
                | Event::Teleported { entity, .. } => Some(*entity),
                _ => None,
            })
            .collect();
        let scene = CollisionScene {
            world: world.octree(),
            movers: &movers,
            bodies: &[],
            ignore_body: None,
            ignore_mover: None,
        };
        // Other characters block the way too (a crowd at a waypoint is not a stuck body).
        let bodies: Vec<BodyObstacle> = world
            .scene()
            .iter()
            .filter_map(|e| match e.physics.as_ref().map(|p| &p.body) {
                Some(Body::Character { config, state }) => Some(BodyObstacle {
                    id: e.id.index,
                    shape: BodyShape::Ellipsoid {
                        radii: config.radii,
                    },
                    centre: state.position,
                }),
                _ => None,
            })
            .collect();
        let mut scratch = QueryScratch::default();
        let kill_grace = world.config.ticks(self.config.kill_grace_seconds);
        let dt = world.config.dt();
        let stuck_ticks = world.config.ticks(self.config.stuck_seconds);
        let fall = Fall::of(world, &self.area);
        let mut present = Vec::new();
        for e in world.scene().iter() {
            let Some(physics) = e.physics.as_ref() else {
                continue;
            };
            let Body::Character { config, state } = &physics.body else {
                continue;
            };
            let id = e.id;
            present.push(id);
            self.checks += 1;
            let p = state.position;
            if !p.is_finite() || !state.velocity.is_finite() {
                out.push(Violation::NonFinite { tick, entity: id });
                continue;
            }
            let clearance = scene.clearance(p, config.radii, &mut scratch);
            if clearance < self.config.min_clearance {
                out.push(Violation::Penetration {
                    tick,
                    entity: id,
                    clearance,
                    position: p,
                });
            }
            let living =
                e.logic.as_ref().map(|l| l.get_value(Query::Alive, 0)) == Some(Value::Bool(true));
            let known = self.tracks.get(&id).is_some_and(|t| t.seen);
            let out_by = self.beyond_bounds(&movers, p);
            let (top, kill) = (self.area.top, self.kill_height);
            let t = self.tracks.entry(id).or_default();
            if living && p.y < self.kill_height {
                let since = *t.below_since.get_or_insert(tick);
                if tick - since >= kill_grace && !t.reported_below {
                    t.reported_below = true;
                    out.push(Violation::BelowMap {
                        tick,
                        entity: id,
                        y: p.y,
                    });
                }
            } else {
                t.below_since = None;
                t.reported_below = false;
            }
            // Outside the horizontal bounds: only a fall explains it (Violation::OutOfBounds).
            if teleported.contains(&id) {
                // A teleport starts a new stretch from where it put the body.
                t.outside = None;
                t.reported_outside = false;
            }
            if living && out_by > 0.0 {
                let s = *t.outside.get_or_insert_with(|| {
                    let standing = top + config.radii.y * (1.0 + config.skin);
                    let seconds = fall_seconds(
                        p.y.max(standing),
                        state.velocity.y.max(0.0) + fall.jump,
                        kill,
                        fall.gravity,
                    );
                    let allowed_ticks = if seconds.is_finite() {
                        // Rounded up, and the tick it crossed on counted too.
                        (seconds / dt).ceil() as u64 + kill_grace + 1
                    } else {
                        u64::MAX
                    };
                    let time = seconds + kill_grace as f64 * dt;
                    let v0 = DVec3::new(state.velocity.x, 0.0, state.velocity.z)
                        .length()
                        .max(fall.exit_speed);
                    Outside {
                        since: tick,
                        allowed_ticks,
                        reach: v0 * time + 0.5 * fall.air * time * time + REACH_SLACK,
                    }
                });
                // The tick it crossed on counts: it moved out during it.
                let seconds = (tick - s.since + 1) as f64 * dt;
                let far = out_by > s.reach;
                if !t.reported_outside && (far || tick - s.since >= s.allowed_ticks) {
                    t.reported_outside = true;
                    out.push(Violation::OutOfBounds {
                        tick,
                        entity: id,
                        position: p,
                        beyond: out_by,
                        seconds,
                        far,
                        limit: if far {
                            s.reach
                        } else {
                            s.allowed_ticks as f64 * dt
                        },
                    });
                }
            } else {
                t.outside = None;
                t.reported_outside = false;
            }
            if !known || teleported.contains(&id) {
                t.seen = true;
                t.position = p;
                t.anchor = p;
                t.anchor_tick = tick;
                t.reported_stuck = false;
                continue;
            }
            // Tunnelling: the centre's straight path between ticks must stay in free space.
            let step = p - t.position;
            let length = step.length();
            if length > 1e-9 {
                let ray = Ray::new(t.position, step / length, length);
                if world.octree().cast_ray(&ray).is_some() {
                    out.push(Violation::Tunnel {
                        tick,
                        entity: id,
                        from: t.position,
                        to: p,
                    });
                }
            }
            t.position = p;
            // Stuck: asks to move, stands on walkable ground, the way ahead is free, and has not
            // made progress for `stuck_seconds`. A dead player keeps its last intent, but its
            // logic does not move it until it respawns: it asks for nothing.
            let wants = living && (t.intent.0.abs() > 0.1 || t.intent.1.abs() > 0.1);
            if !wants || (p - t.anchor).length() > self.config.stuck_distance {
                t.anchor = p;
                t.anchor_tick = tick;
                t.reported_stuck = false;
                continue;
            }
            // It asks to move and does not. Only time spent on the ground with a free way ahead
            // counts: blocked by a wall, a mover or a crowd, or in the air, is not stuck.
            let (sin, cos) = f64::from(t.yaw).sin_cos();
            let forward = DVec3::new(sin, 0.0, cos);
            let right = DVec3::new(cos, 0.0, -sin);
            let dir = (forward * f64::from(t.intent.0) + right * f64::from(t.intent.1))
                .normalize_or_zero();
            let probe = dir * (0.25 + 6.0 * dt);
            // Lift the probe a little so a ramp or step under the feet does not count as
            // blocking; a wall still does.
            let lifted = p + DVec3::Y * 0.05;
            let ahead = CollisionScene {
                world: world.octree(),
                movers: &movers,
                bodies: &bodies,
                ignore_body: Some(id.index),
                ignore_mover: None,
            };
            let free = dir != DVec3::ZERO
                && ahead
                    .sweep(lifted, config.radii, probe, &mut scratch)
                    .is_none();
            if !free || !state.grounded {
                t.anchor = p;
                t.anchor_tick = tick;
                continue;
            }
            if tick - t.anchor_tick >= stuck_ticks && !t.reported_stuck {
                t.reported_stuck = true;
                out.push(Violation::Stuck {
                    tick,
                    entity: id,
                    position: p,
                    seconds: (tick - t.anchor_tick) as f64 * dt,
                });
            }
        }
        self.tracks.retain(|id, _| present.contains(id));
        out.extend(
            self.expectations
                .check(world, tick, events)
                .into_iter()
                .map(|f| Violation::Expectation {
                    tick,
                    entity: f.entity,
                    source: f.expectation.source,
                    line: f.expectation.line,
                    text: f.expectation.text,
                    reason: f.reason,
                    body: f.body,
                }),
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bots::WanderBot;
    use crate::logic::LogicSocket;
    use crate::world::WorldConfig;

    fn run(
        world: &mut World,
        checker: &mut InvariantChecker,
        bots: &mut [WanderBot],
        ticks: u64,
    ) -> Vec<Violation> {
        let mut found = Vec::new();
        let mut inputs = Vec::new();
        for _ in 0..ticks {
            inputs.clear();
            for b in bots.iter_mut() {
                b.inputs(&mut inputs);
            }
            let tick = world.tick() + 1;
            let events = world.step(tick, &inputs);
            found.extend(checker.check(world, tick, &inputs, &events));
        }
        found
    }

    fn position_of(world: &World, id: EntityId) -> DVec3 {
        world.position(id).expect("a body")
    }

    /// Client 0's input walking `id` forward.
    fn walk_forward(id: EntityId) -> [Input; 1] {
        [Input {
            client: 0,
            entity: id,
            command: Command::Move {
                forward: 1.0,
                strafe: 0.0,
                run: false,
            },
        }]
    }

    fn place(world: &mut World, id: EntityId, to: DVec3) {
        if let Some(Body::Character { state, .. }) = world
            .scene_mut()
            .get_mut(id)
            .and_then(|e| e.physics.as_mut())
            .map(|p| &mut p.body)
        {
            state.position = to;
            state.velocity = DVec3::ZERO;
        }
    }

    #[test]
    fn normal_play_breaks_nothing_and_planted_faults_are_caught() {
        let map = engine_content::default_map();
        let mut world = World::new(&map, WorldConfig::default()).unwrap();
        let mut bots: Vec<WanderBot> = (0..6)
            .map(|c| WanderBot::new(c, world.add_player(c), 7 + u64::from(c)))
            .collect();
        let mut checker = InvariantChecker::new(InvariantConfig::default(), &map);
        let clean = run(&mut world, &mut checker, &mut bots, 600);
        assert!(clean.is_empty(), "violations in normal play: {clean:?}");
        assert!(checker.checks >= 600 * 6);

        let victim = world.controlled_by(0).unwrap();
        // Half into the north wall (its face is at z = 39).
        // (Checked before the next step, whose depenetration would push it out.)
        place(&mut world, victim, DVec3::new(0.0, 0.95, 38.8));
        let found = checker.check(&world, world.tick(), &[], &[]);
        assert!(
            found
                .iter()
                .any(|v| matches!(v, Violation::Penetration { entity, .. } if *entity == victim)),
            "{found:?}"
        );

        // Through the 1 cm wall (x ∈ [5, 5.01], z ∈ [-10, 0]) in one tick.
        let other = world.controlled_by(1).unwrap();
        place(&mut world, other, DVec3::new(4.0, 0.95, -5.0));
        run(&mut world, &mut checker, &mut [], 1);
        place(&mut world, other, DVec3::new(6.0, 0.95, -5.0));
        let found = run(&mut world, &mut checker, &mut [], 1);
        assert!(
            found
                .iter()
                .any(|v| matches!(v, Violation::Tunnel { entity, .. } if *entity == other)),
            "{found:?}"
        );

        // Below the kill height: the world kills it on the tick, a legitimate fall.
        let kill = world.kill_height();
        let deep = DVec3::new(0.0, kill - 20.0, 0.0);
        // Told to the checker as the teleport it is (not motion through the floor).
        let moved = |entity| {
            [Event::Respawned {
                entity,
                position: deep,
            }]
        };
        place(&mut world, other, deep);
        checker.check(&world, world.tick(), &[], &moved(other));
        let found = run(&mut world, &mut checker, &mut [], 30);
        assert!(found.is_empty(), "{found:?}");
        assert_eq!(checker.falls, 1);
        assert_eq!(world.player_status(other).map(|s| s.alive), Some(false));
        // A world that no longer kills there: the body stays alive below the kill height.
        world.set_kill_height(f64::NEG_INFINITY);
        let victim2 = world.controlled_by(2).unwrap();
        place(&mut world, victim2, deep);
        checker.check(&world, world.tick(), &[], &moved(victim2));
        let found = run(&mut world, &mut checker, &mut [], 10);
        assert!(
            found
                .iter()
                .any(|v| matches!(v, Violation::BelowMap { entity, .. } if *entity == victim2)),
            "{found:?}"
        );
        world.set_kill_height(kill);

        // Non-finite.
        place(&mut world, other, DVec3::new(f64::NAN, 1.0, 0.0));
        let found = checker.check(&world, world.tick(), &[], &[]);
        assert!(
            found
                .iter()
                .any(|v| matches!(v, Violation::NonFinite { .. })),
            "{found:?}"
        );
    }

    /// Client `client`'s inputs running `id` along heading `yaw`, jumping whenever it can.
    fn run_and_jump(client: u32, id: EntityId, yaw: f32) -> [Input; 3] {
        let input = |command| Input {
            client,
            entity: id,
            command,
        };
        [
            input(Command::Look { yaw, pitch: 0.0 }),
            input(Command::Move {
                forward: 1.0,
                strafe: 0.0,
                run: true,
            }),
            input(Command::Jump),
        ]
    }

    /// Puts `id` at `to` as the teleport it is (the checker starts a fresh track).
    fn teleport(world: &mut World, checker: &mut InvariantChecker, id: EntityId, to: DVec3) {
        place(world, id, to);
        let moved = [Event::Respawned {
            entity: id,
            position: to,
        }];
        assert!(checker.check(world, world.tick(), &[], &moved).is_empty());
    }

    fn void_world(map: &engine_content::MapData) -> World {
        World::new(
            map,
            WorldConfig {
                soldiers: false,
                ..WorldConfig::default()
            },
        )
        .expect("the void map plays")
    }

    /// The legitimate case the out-of-bounds rule must allow, at its worst: a body runs off the
    /// highest platform on the void map's east edge, jumping as it leaves, falls through the
    /// void outside the map's bounds for about a second and a half and dies at the kill height
    /// (its limits there: 2.6 s and 80 m). Counted as a fall off an outer edge, not a
    /// violation.
    #[test]
    fn running_and_jumping_off_an_outer_edge_is_a_fall_not_out_of_bounds() {
        let map = crate::check::void_map::void_map();
        let mut world = void_world(&map);
        let id = world.add_player(0);
        let mut checker = InvariantChecker::new(InvariantConfig::default(), &map);
        // The highest of the spawns on the east column (nothing lies east of it).
        let east = map
            .entities
            .iter()
            .map(|e| DVec3::from(e.transform.translation.map(f64::from)))
            .filter(|p| p.x > f64::from(map.bounds.max[0]) - 10.0)
            .max_by(|a, b| a.y.total_cmp(&b.y))
            .expect("spawns on the east edge");
        teleport(&mut world, &mut checker, id, east + DVec3::Y * 0.95);
        let mut found = run(&mut world, &mut checker, &mut [], 30);
        let go = run_and_jump(0, id, std::f32::consts::FRAC_PI_2);
        let (mut outside, mut farthest) = (0, 0.0f64);
        for _ in 0..900 {
            let tick = world.tick() + 1;
            let events = world.step(tick, &go);
            found.extend(checker.check(&world, tick, &go, &events));
            let beyond = checker.beyond_bounds(&[], position_of(&world, id));
            if beyond > 0.0 && world.player_status(id).is_some_and(|s| s.alive) {
                outside += 1;
                farthest = farthest.max(beyond);
            }
            if checker.falls > 0 {
                break;
            }
        }
        assert!(found.is_empty(), "{found:?}");
        assert_eq!((checker.falls, checker.falls_outside_bounds), (1, 1));
        // It really was out there, alive, falling: over a second and metres past the margin.
        assert!(
            outside > 60 && farthest > 3.0,
            "{outside} ticks, {farthest:.1} m"
        );
    }

    /// Planted faults the out-of-bounds rule must catch on the void map, where no wall stops a
    /// body: one put far outside the bounds (no fall from the map reaches there) with the kill
    /// height disabled is reported at once, long before it could fall below the map; one held
    /// in the air just outside (a world whose gravity stopped acting out there) is reported
    /// once its fall should have ended, and not before.
    #[test]
    fn out_of_bounds_faults_are_caught() {
        let map = crate::check::void_map::void_map();
        let mut world = void_world(&map);
        let far = world.add_player(0);
        let held = world.add_player(1);
        let mut checker = InvariantChecker::new(InvariantConfig::default(), &map);
        let clean = run(&mut world, &mut checker, &mut [], 30);
        assert!(clean.is_empty(), "{clean:?}");

        let at = plant_out_of_bounds_fault(&mut world, &map, far).expect("a character");
        let planted = [Event::Respawned {
            entity: far,
            position: at,
        }];
        let found = checker.check(&world, world.tick(), &[], &planted);
        assert!(
            matches!(
                found.as_slice(),
                [Violation::OutOfBounds { entity, far: true, beyond, .. }]
                    if *entity == far && *beyond > FAR_OUT - 10.0
            ),
            "{found:?}"
        );
        assert_eq!(found[0].kind(), "out_of_bounds");
        let json = serde_json::to_string(&found[0]).unwrap();
        assert!(json.starts_with("{\"OutOfBounds\":"), "{json}");
        assert!(
            found[0]
                .to_string()
                .contains("farther than its fall could carry it")
        );
        // Reported once: it falls on, unreported, until the kill height is back.
        assert!(run(&mut world, &mut checker, &mut [], 30).is_empty());
        world.set_kill_height(map.kill_height());

        // Held 1 m outside the grown bounds, 1 m over the top of the map.
        let b = map.bounds;
        let spot = DVec3::new(
            f64::from(b.max[0]) + checker.config.bounds_margin + 1.0,
            f64::from(b.max[1]) + 1.0,
            f64::from(b.min[2] + b.max[2]) / 2.0,
        );
        teleport(&mut world, &mut checker, held, spot);
        let start = world.tick();
        let mut found = Vec::new();
        for _ in 0..600 {
            let tick = world.tick() + 1;
            let events = world.step(tick, &[]);
            place(&mut world, held, spot);
            found.extend(
                checker
                    .check(&world, tick, &[], &events)
                    .into_iter()
                    .filter(
                        |v| !matches!(v, Violation::OutOfBounds { entity, .. } if *entity == far),
                    ),
            );
        }
        let [
            Violation::OutOfBounds {
                entity,
                far: false,
                tick,
                limit,
                ..
            },
        ] = found.as_slice()
        else {
            panic!("{found:?}");
        };
        assert_eq!(*entity, held);
        // Not before a body dropped from there at rest would have reached the kill height,
        // and when the limit it reports ran out.
        let g = world.config.gravity;
        let drop = (2.0 * (spot.y - map.kill_height()) / g).sqrt();
        let waited = (tick - start) as f64 * world.config.dt();
        assert!(
            waited > drop && (waited - limit).abs() < 0.02,
            "{waited} s, drop {drop} s, limit {limit} s"
        );
        assert!(found[0].to_string().contains("longer than its fall"));
    }

    /// Sixteen wandering bots on the void map for a minute of game time, without the network
    /// (deterministic): they walk off inner and outer edges, and every fall is a death at the
    /// kill height, counted, with no violation.
    #[test]
    fn wandering_on_the_void_map_falls_off_edges_and_breaks_nothing() {
        let map = crate::check::void_map::void_map();
        let mut world = void_world(&map);
        let mut bots: Vec<WanderBot> = (0..16)
            .map(|c| WanderBot::new(c, world.add_player(c), 40 + u64::from(c)))
            .collect();
        let mut checker = InvariantChecker::new(InvariantConfig::default(), &map);
        let found = run(&mut world, &mut checker, &mut bots, 3600);
        assert!(found.is_empty(), "{found:?}");
        assert!(
            checker.falls_outside_bounds > 0 && checker.falls > checker.falls_outside_bounds,
            "falls {} ({} outside)",
            checker.falls,
            checker.falls_outside_bounds
        );
    }

    #[test]
    fn a_character_held_in_place_on_open_floor_is_stuck() {
        let map = engine_content::default_map();
        let mut world = World::new(&map, WorldConfig::default()).unwrap();
        let id = world.add_player(0);
        let mut checker = InvariantChecker::new(InvariantConfig::default(), &map);
        // Settle on the floor.
        for _ in 0..60 {
            let tick = world.tick() + 1;
            let events = world.step(tick, &[]);
            assert!(checker.check(&world, tick, &[], &events).is_empty());
        }
        let spot = DVec3::new(-2.0, 0.9, -8.0);
        place(&mut world, id, spot);
        let walk = walk_forward(id);
        let mut stuck = Vec::new();
        for _ in 0..200 {
            let tick = world.tick() + 1;
            let events = world.step(tick, &walk);
            // A controller bug that never lets it move: put it back every tick.
            let p = position_of(&world, id);
            place(&mut world, id, DVec3::new(spot.x, p.y, spot.z));
            stuck.extend(checker.check(&world, tick, &walk, &events));
        }
        assert_eq!(stuck.len(), 1, "{stuck:?}");
        assert!(matches!(stuck[0], Violation::Stuck { seconds, .. } if seconds >= 2.0));
    }

    /// A dead player keeps its last movement intent but its logic does not move it: lying
    /// where it fell until it respawns is not stuck. (The CI soak's bots fire at each other;
    /// one killed while walking was reported stuck on open floor.)
    #[test]
    fn a_dead_player_holding_its_intent_is_not_stuck() {
        let map = engine_content::default_map();
        let mut world = World::new(&map, WorldConfig::default()).unwrap();
        let id = world.add_player(0);
        let mut checker = InvariantChecker::new(InvariantConfig::default(), &map);
        let walk = walk_forward(id);
        let mut found = Vec::new();
        for _ in 0..60 {
            let tick = world.tick() + 1;
            let events = world.step(tick, &walk);
            found.extend(checker.check(&world, tick, &walk, &events));
        }
        let Some(LogicSocket::Player(p)) = world.scene_mut().get_mut(id).unwrap().logic.as_mut()
        else {
            panic!("not a player");
        };
        p.vitals.health = 0.0;
        p.vitals.alive = false;
        p.vitals.respawn_at = Some(u64::MAX);
        let before = position_of(&world, id);
        // Three seconds dead, the intent held (no new input is needed for that).
        for _ in 0..180 {
            let tick = world.tick() + 1;
            let events = world.step(tick, &[]);
            found.extend(checker.check(&world, tick, &[], &events));
        }
        let after = position_of(&world, id);
        assert!(
            (after - before).length() < 0.5,
            "the dead body should stay put, moved {before} -> {after}"
        );
        assert!(found.is_empty(), "{found:?}");
    }
}
