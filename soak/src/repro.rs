//! Reproduction files: when a soak run breaks an invariant, it writes the world (and checker)
//! state from its last in-memory checkpoint plus every input since, so `soak replay <file>`
//! steps the same ticks and flags the same violation on the same tick. The file is postcard
//! with a magic and version in front.

use std::path::Path;

use std::time::Duration;

use engine_content::MapData;
use engine_server::net::host::{Host, HostConfig};
use engine_server::replication::demo::{DemoSink, RecorderStats};
use serde::{Deserialize, Serialize};

use crate::expect::Registration;
use crate::invariants::{InvariantChecker, Violation};
use engine_sim::command::Input;
use engine_sim::world::{World, WorldConfig, WorldError};

const MAGIC: &[u8; 8] = b"ENGREPRO";
/// 2: the checker tracks stretches outside the map's horizontal bounds. 3: bot scripts'
/// expectations (the checker's watches, and the registrations since the checkpoint).
const FORMAT: u32 = 3;

/// Everything needed to reproduce one violation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Repro {
    /// Map content digest (hex) and where it came from.
    pub map_digest: String,
    pub map_source: String,
    pub world_config: WorldConfig,
    /// The world and checker as they were after this tick.
    pub start_tick: u64,
    pub world_state: Vec<u8>,
    pub checker: InvariantChecker,
    /// Inputs of every tick after `start_tick` up to the violation's tick, in order.
    pub inputs: Vec<(u64, Vec<Input>)>,
    /// Bot scripts' expectations that started in those ticks (judged from their tick on).
    pub registrations: Vec<(u64, Registration)>,
    pub violation: Violation,
}

#[derive(Debug, thiserror::Error)]
pub enum ReproError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a reproduction file ({reason})")]
    Format { path: String, reason: String },
    #[error(
        "the reproduction is for map {wanted}, but {loaded} was loaded (pass --map with the map it names)"
    )]
    WrongMap { wanted: String, loaded: String },
    #[error("restoring the world: {0}")]
    World(#[from] WorldError),
    #[error("recording the demo: {0}")]
    Demo(String),
}

impl Repro {
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&FORMAT.to_le_bytes());
        bytes.extend(postcard::to_allocvec(self).expect("plain data serialises"));
        bytes
    }

    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, ReproError> {
        let fail = |reason: String| ReproError::Format {
            path: path.to_string(),
            reason,
        };
        if bytes.len() < 12 || &bytes[..8] != MAGIC {
            return Err(fail("missing ENGREPRO header".into()));
        }
        let format = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if format != FORMAT {
            return Err(fail(format!("format {format}, this server reads {FORMAT}")));
        }
        postcard::from_bytes(&bytes[12..]).map_err(|e| fail(e.to_string()))
    }

    pub fn write(&self, path: &Path) -> Result<(), ReproError> {
        std::fs::write(path, self.to_bytes()).map_err(|source| ReproError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// Starts the expectations registered on `tick`, as the soak did on that tick.
    fn register(&self, checker: &mut InvariantChecker, world: &World, tick: u64) {
        for (_, r) in self.registrations.iter().filter(|(t, _)| *t == tick) {
            checker.expect(world, tick, r.clone());
        }
    }

    pub fn read(path: &Path) -> Result<Self, ReproError> {
        let bytes = std::fs::read(path).map_err(|source| ReproError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOutcome {
    /// Every violation seen, in order.
    pub violations: Vec<Violation>,
    /// Whether the recorded violation was seen again, identically.
    pub reproduced: bool,
    pub ticks: u64,
}

/// Restores the world and checker and steps the recorded inputs, checking every tick.
pub fn replay(map: &MapData, repro: &Repro) -> Result<ReplayOutcome, ReproError> {
    if map.digest_hex() != repro.map_digest {
        return Err(ReproError::WrongMap {
            wanted: format!("{} ({})", repro.map_source, repro.map_digest),
            loaded: format!("{} ({})", map.source, map.digest_hex()),
        });
    }
    let mut world = World::load_state(map, repro.world_config.clone(), &repro.world_state)?;
    let mut checker = repro.checker.clone();
    let mut violations = Vec::new();
    let mut ticks = 0;
    for (tick, inputs) in &repro.inputs {
        let events = world.step(*tick, inputs);
        repro.register(&mut checker, &world, *tick);
        violations.extend(checker.check(&world, *tick, inputs, &events));
        ticks += 1;
    }
    let reproduced = violations.contains(&repro.violation);
    Ok(ReplayOutcome {
        violations,
        reproduced,
        ticks,
    })
}

/// [`replay`], recorded as a demo into `sink` (the violating body marked), so an engineer
/// can watch the failure in the client (`client --demo`). The world runs inside a server host
/// for the recording, with the reproduction's inputs, exactly the ticks `replay` steps.
pub fn replay_to_demo(
    map: &MapData,
    repro: &Repro,
    sink: Box<dyn DemoSink>,
    label: &str,
) -> Result<(ReplayOutcome, RecorderStats), ReproError> {
    if map.digest_hex() != repro.map_digest {
        return Err(ReproError::WrongMap {
            wanted: format!("{} ({})", repro.map_source, repro.map_digest),
            loaded: format!("{} ({})", map.source, map.digest_hex()),
        });
    }
    let world = World::load_state(map, repro.world_config.clone(), &repro.world_state)?;
    let tick_rate = world.config.tick_rate.max(1);
    let mut host = Host::with_world(world, map, HostConfig::default());
    let note = format!(
        "soak reproduction from tick {}: {}",
        repro.start_tick, repro.violation
    );
    host.start_recording(sink, label, Some(repro.violation.entity()), note, 0)
        .map_err(ReproError::Demo)?;
    let mut checker = repro.checker.clone();
    let mut violations = Vec::new();
    let mut ticks = 0;
    for (tick, inputs) in &repro.inputs {
        let now = Duration::from_secs_f64(*tick as f64 / f64::from(tick_rate));
        let events = host.step_with_inputs(*tick, inputs, now);
        repro.register(&mut checker, host.world(), *tick);
        violations.extend(checker.check(host.world(), *tick, inputs, &events));
        ticks += 1;
    }
    // The violation's tick is in the demo even when it was not a snapshot tick.
    let last = repro.inputs.last().map_or(0, |(t, _)| *t);
    host.snapshot_now(Duration::from_secs_f64(last as f64 / f64::from(tick_rate)));
    let failed = host.take_ended_recording().and_then(|s| s.failure);
    let summary = host.stop_recording();
    if let Some(why) = failed.or_else(|| summary.as_ref().and_then(|s| s.failure.clone())) {
        return Err(ReproError::Demo(why));
    }
    let reproduced = violations.contains(&repro.violation);
    Ok((
        ReplayOutcome {
            violations,
            reproduced,
            ticks,
        },
        summary.map(|s| s.stats).unwrap_or_default(),
    ))
}

/// Keeps what a reproduction needs while a soak runs: an in-memory checkpoint every
/// `interval` ticks and the inputs since. Memory stays bounded by one interval of inputs.
#[derive(Debug)]
pub struct Recorder {
    interval: u64,
    map_digest: String,
    map_source: String,
    world_config: WorldConfig,
    start_tick: u64,
    world_state: Vec<u8>,
    checker: InvariantChecker,
    inputs: Vec<(u64, Vec<Input>)>,
    registrations: Vec<(u64, Registration)>,
    /// The previous checkpoint, kept so a violation right after a checkpoint still has history
    /// behind it (the stuck check needs two seconds).
    previous: Option<Snapshot>,
}

/// A checkpoint and the inputs and registrations after it.
#[derive(Debug)]
struct Snapshot {
    tick: u64,
    world_state: Vec<u8>,
    checker: InvariantChecker,
    inputs: Vec<(u64, Vec<Input>)>,
    registrations: Vec<(u64, Registration)>,
}

impl Recorder {
    /// Starts from the world and checker as they are now.
    pub fn new(map: &MapData, world: &World, checker: &InvariantChecker, interval: u64) -> Self {
        Self {
            interval: interval.max(1),
            map_digest: map.digest_hex(),
            map_source: map.source.clone(),
            world_config: world.config.clone(),
            start_tick: world.tick(),
            world_state: world.save_state(),
            checker: checker.clone(),
            inputs: Vec::new(),
            registrations: Vec::new(),
            previous: None,
        }
    }

    /// Records a tick's inputs and the expectations registered on it; call after checking
    /// it, passing the world and checker as they are after the tick.
    pub fn record(
        &mut self,
        tick: u64,
        inputs: &[Input],
        registrations: &[Registration],
        world: &World,
        checker: &InvariantChecker,
    ) {
        self.inputs.push((tick, inputs.to_vec()));
        self.registrations
            .extend(registrations.iter().map(|r| (tick, r.clone())));
        if tick - self.start_tick >= self.interval {
            let old = Snapshot {
                tick: self.start_tick,
                world_state: std::mem::replace(&mut self.world_state, world.save_state()),
                checker: std::mem::replace(&mut self.checker, checker.clone()),
                inputs: std::mem::take(&mut self.inputs),
                registrations: std::mem::take(&mut self.registrations),
            };
            self.previous = Some(old);
            self.start_tick = tick;
        }
    }

    /// The reproduction of a violation seen on the last recorded tick.
    pub fn repro(&self, violation: Violation) -> Repro {
        let (start_tick, world_state, checker, inputs, registrations) = match &self.previous {
            Some(p) => {
                let mut inputs = p.inputs.clone();
                inputs.extend(self.inputs.iter().cloned());
                let mut registrations = p.registrations.clone();
                registrations.extend(self.registrations.iter().cloned());
                (
                    p.tick,
                    p.world_state.clone(),
                    p.checker.clone(),
                    inputs,
                    registrations,
                )
            }
            None => (
                self.start_tick,
                self.world_state.clone(),
                self.checker.clone(),
                self.inputs.clone(),
                self.registrations.clone(),
            ),
        };
        Repro {
            map_digest: self.map_digest.clone(),
            map_source: self.map_source.clone(),
            world_config: self.world_config.clone(),
            start_tick,
            world_state,
            checker,
            inputs,
            registrations,
            violation,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::invariants::{InvariantConfig, plant_fall_fault};
    use engine_sim::bots::WanderBot;
    use engine_sim::events::Event;

    #[test]
    fn a_recorded_violation_replays_on_the_same_tick() {
        let map = engine_content::default_map();
        let mut world = World::new(&map, WorldConfig::default()).unwrap();
        let mut bots: Vec<WanderBot> = (0..4)
            .map(|c| WanderBot::new(c, world.add_player(c), 99 + u64::from(c)))
            .collect();
        let mut checker = InvariantChecker::new(InvariantConfig::default(), &map);
        let mut recorder = Recorder::new(&map, &world, &checker, 120);
        let victim = world.controlled_by(2).unwrap();
        let mut inputs = Vec::new();
        let mut seen = None;
        for _ in 0..900 {
            inputs.clear();
            for b in &mut bots {
                b.inputs(&mut inputs);
            }
            let tick = world.tick() + 1;
            let events = world.step(tick, &inputs);
            // Plant a fault that plays out deterministically later: at tick 100 one character
            // is moved outside the arena, 50 m up, with the world's kill height disabled, and
            // falls past the map's kill height alive seconds later, after the recorder's
            // checkpoints.
            let mut events = events;
            if tick == 100 {
                assert!(plant_fall_fault(&mut world, victim));
                // Told to the checker as the teleport it is, as `soak run` does.
                events.push(Event::Respawned {
                    entity: victim,
                    position: crate::invariants::PLANTED_AT,
                });
            }
            let found = checker.check(&world, tick, &inputs, &events);
            recorder.record(tick, &inputs, &[], &world, &checker);
            if let Some(v) = found.into_iter().next() {
                seen = Some(v);
                break;
            }
        }
        let violation = seen.expect("the planted fault is found");
        assert!(
            matches!(violation, Violation::BelowMap { entity, .. } if entity == victim),
            "{violation:?}"
        );
        let at = violation.tick();
        assert!(at > 240, "the fall takes seconds; found at {at}");
        let repro = recorder.repro(violation.clone());
        assert!(
            repro.start_tick > 100 && repro.start_tick < at,
            "start {}",
            repro.start_tick
        );
        let bytes = repro.to_bytes();
        let back = Repro::from_bytes(&bytes, "mem").unwrap();
        assert_eq!(back, repro);
        let outcome = replay(&map, &back).unwrap();
        assert!(outcome.reproduced, "{:?}", outcome.violations);
        assert_eq!(outcome.violations.first(), Some(&violation));
        assert_eq!(outcome.ticks, at - repro.start_tick);
        // A tampered repro (different inputs) does not claim a reproduction it did not see.
        let mut tampered = back.clone();
        tampered.violation = Violation::NonFinite {
            tick: at,
            entity: victim,
        };
        assert!(!replay(&map, &tampered).unwrap().reproduced);
        assert!(Repro::from_bytes(&bytes[..20], "mem").is_err());

        // As a demo: the same replay, every tick up to the violation's recorded, the body
        // marked, and where the demo shows it at the end is where the world had it.
        let sink = engine_server::replication::demo::MemorySink::default();
        let bytes = sink.bytes();
        let (again, stats) = replay_to_demo(&map, &back, Box::new(sink), "mem").unwrap();
        assert_eq!(again, outcome);
        let demo = engine_protocol::demo::Demo::parse(&bytes.lock().unwrap()).unwrap();
        assert_eq!(demo.damage, None);
        assert_eq!(stats.records as usize, demo.records.len());
        assert_eq!(demo.header.marked, Some(victim));
        assert!(demo.header.note.contains("below"), "{}", demo.header.note);
        assert_eq!(
            demo.span().unwrap().1 as u64,
            at,
            "the violation's tick is in it"
        );
        assert!(u64::from(demo.span().unwrap().0) <= repro.start_tick + 2);
        let mut world =
            World::load_state(&map, back.world_config.clone(), &back.world_state).unwrap();
        for (tick, inputs) in &back.inputs {
            world.step(*tick, inputs);
        }
        let truth = world
            .scene()
            .get(victim)
            .unwrap()
            .physics
            .as_ref()
            .unwrap()
            .position();
        let mut player = engine_netclient::demo::DemoPlayer::new(demo).unwrap();
        player.seek(at as f64);
        let shown = player
            .entity(victim)
            .expect("the marked body is in the demo");
        let d = (shown.position.as_dvec3() - truth).abs().max_element();
        assert!(d < 0.01, "shown {} vs {truth}", shown.position);
    }
}
