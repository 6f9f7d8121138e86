//! Physics invariants a soak run checks after every tick, on the authoritative world: every
//! character's state is finite, no character is inside geometry beyond the skin, none stays
//! alive below the map's kill height (a fall out of the world must end in a death within a few
//! ticks; such falls are counted, not violations), none is stuck for more than two seconds on walkable ground while it
//! is alive, asks to move and nothing blocks it, and no character's centre crossed static geometry
//! between two ticks (tunnelling, e.g. through the 1 cm slab). Deterministic: the checker's own
//! state is saved in reproduction files so a replay flags the same violation on the same tick.

use std::collections::BTreeMap;

use engine_protocol::EntityId;
use glam::DVec3;
use serde::{Deserialize, Serialize};

use engine_protocol::messages::DeathCause;
use engine_sim::command::{Command, Input};
use engine_sim::events::Event;
use engine_sim::logic::{Query, Value};
use engine_sim::physics::collision_scene::{
    BodyObstacle, BodyShape, CollisionScene, MoverShape, QueryScratch,
};
use engine_sim::physics::triangle::Ray;
use engine_sim::physics_socket::Body;
use engine_sim::world::World;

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
}

impl Default for InvariantConfig {
    fn default() -> Self {
        Self {
            min_clearance: 0.99,
            kill_grace_seconds: 0.1,
            stuck_seconds: 2.0,
            stuck_distance: 0.01,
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
}

impl Violation {
    pub fn tick(&self) -> u64 {
        match self {
            Violation::NonFinite { tick, .. }
            | Violation::Penetration { tick, .. }
            | Violation::BelowMap { tick, .. }
            | Violation::Stuck { tick, .. }
            | Violation::Tunnel { tick, .. } => *tick,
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
}

/// The fault `soak run --plant-fault` and the tests plant to check the violation pipeline:
/// `victim` is lifted 50 m up outside the arena and the world stops killing at the bottom of
/// the map (a world bug), so the body falls forever, alive, which [`InvariantChecker`] (holding
/// the map's kill height) must report seconds later. False when `victim` is not a character.
pub fn plant_fall_fault(world: &mut World, victim: EntityId) -> bool {
    let Some(Body::Character { state, .. }) = world
        .scene_mut()
        .get_mut(victim)
        .and_then(|e| e.physics.as_mut())
        .map(|p| &mut p.body)
    else {
        return false;
    };
    state.position = PLANTED_AT;
    state.velocity = DVec3::ZERO;
    world.set_kill_height(f64::NEG_INFINITY);
    true
}

/// Where [`plant_fall_fault`] puts its victim.
pub const PLANTED_AT: DVec3 = DVec3::new(60.0, 50.0, 60.0);

/// Checks the invariants tick after tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InvariantChecker {
    pub config: InvariantConfig,
    /// The map's kill height (`MapData::kill_height`, not the world's: a world that stopped
    /// killing is what this catches).
    kill_height: f64,
    tracks: BTreeMap<EntityId, Track>,
    /// Character states checked so far.
    pub checks: u64,
    /// Deaths by falling out of the world (legitimate: counted, not violations).
    pub falls: u64,
}

impl InvariantChecker {
    pub fn new(config: InvariantConfig, map: &engine_content::MapData) -> Self {
        Self {
            config,
            kill_height: map.kill_height(),
            tracks: BTreeMap::new(),
            checks: 0,
            falls: 0,
        }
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
        self.falls += events
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    Event::Died {
                        cause: DeathCause::FellOutOfWorld,
                        ..
                    }
                )
            })
            .count() as u64;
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
        let movers: Vec<MoverShape> = world
            .scene()
            .iter()
            .filter_map(|e| match e.physics.as_ref().map(|p| &p.body) {
                Some(Body::Mover { shape }) => Some(shape.clone()),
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
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine_sim::bots::WanderBot;
    use engine_sim::logic::LogicSocket;
    use engine_sim::world::WorldConfig;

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
