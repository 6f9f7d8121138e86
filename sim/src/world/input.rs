//! The one check of what a client sends before any logic sees it: the sender must control the
//! entity, values must be finite, movement is clamped to [−1, 1], yaw wrapped to [−π, π] and
//! pitch clamped to ±90° (the player narrows it to ±89°), and commands only the world may give
//! (damage, elevator calls) are refused. The world takes every `Input` through [`validate`]; the
//! server's network layer and the client's predictor take wire commands through [`sanitize`],
//! which is the same check. Applying it twice changes nothing, so a command the network layer
//! already checked reaches the logic exactly as the predictor replays it.

use engine_protocol::EntityId;
use engine_protocol::messages::ClientCommand;

use super::World;
use crate::command::{Command, Input};
use crate::events::{Event, RejectReason};
use crate::logic::{Effect, LocalContext, LogicSocket};
use crate::scene::Entity;

/// A command as the simulation takes it from a client, and whether a value was clamped; or why
/// it is refused (`NonFinite`, or `Unsupported` for the world's own damage and elevator calls).
pub fn validate(command: Command) -> Result<(Command, bool), RejectReason> {
    use std::f32::consts::{FRAC_PI_2, PI, TAU};
    let mut clamped = false;
    let mut clamp = |v: f32, lo: f32, hi: f32| {
        if v < lo || v > hi {
            clamped = true;
        }
        v.clamp(lo, hi)
    };
    let out = match command {
        Command::Move {
            forward,
            strafe,
            run,
        } => {
            if !(forward.is_finite() && strafe.is_finite()) {
                return Err(RejectReason::NonFinite);
            }
            Command::Move {
                forward: clamp(forward, -1.0, 1.0),
                strafe: clamp(strafe, -1.0, 1.0),
                run,
            }
        }
        Command::Look { yaw, pitch } => {
            if !(yaw.is_finite() && pitch.is_finite()) {
                return Err(RejectReason::NonFinite);
            }
            // Only out-of-range yaws are wrapped, so a checked command passes unchanged.
            let yaw = if (-PI..=PI).contains(&yaw) {
                yaw
            } else {
                (yaw + PI).rem_euclid(TAU) - PI
            };
            Command::Look {
                yaw,
                pitch: clamp(pitch, -FRAC_PI_2, FRAC_PI_2),
            }
        }
        // Clients may not deal damage, kill or call elevators remotely; those come from the world.
        Command::Damage { .. } | Command::Kill { .. } | Command::Call { .. } => {
            return Err(RejectReason::Unsupported);
        }
        c
        @ (Command::Jump | Command::Fire | Command::Use | Command::Respawn | Command::View(_)) => c,
    };
    Ok((out, clamped))
}

/// A wire command as the simulation takes it: [`validate`] of its `Command`.
pub fn sanitize(c: ClientCommand) -> Result<(Command, bool), RejectReason> {
    validate(match c {
        ClientCommand::Move {
            forward,
            strafe,
            run,
        } => Command::Move {
            forward,
            strafe,
            run,
        },
        ClientCommand::Look { yaw, pitch } => Command::Look { yaw, pitch },
        ClientCommand::Jump => Command::Jump,
        ClientCommand::Fire => Command::Fire,
        ClientCommand::Use => Command::Use,
        ClientCommand::Respawn => Command::Respawn,
    })
}

impl World {
    fn reject(&mut self, input: &Input, reason: RejectReason, events: &mut Vec<Event>) {
        let s = &mut self.state.stats;
        match reason {
            RejectReason::NotOwner => s.rejected_not_owner += 1,
            RejectReason::NoSuchEntity => s.rejected_no_entity += 1,
            RejectReason::NonFinite => s.rejected_non_finite += 1,
            RejectReason::Unsupported => s.rejected_unsupported += 1,
        }
        events.push(Event::CommandRejected {
            entity: input.entity,
            command: input.command,
            reason,
        });
    }

    /// Applies client inputs in order: a sender must control the entity, a command must pass
    /// [`validate`] and the entity's logic must take it. A run of inputs from one sender to one
    /// entity is checked and handed to the logic in one visit (nothing between two of them
    /// can change who controls the entity, or take it away), with the same events in the same
    /// order as one by one. On the world's pool, when every run is either refused or a
    /// player's own, the players take their runs in parallel (`apply_runs_on`).
    pub(super) fn apply_inputs(
        &mut self,
        inputs: &[Input],
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) {
        let mut runs = Vec::new();
        let mut rest = inputs;
        while let Some(first) = rest.first() {
            let run = rest
                .iter()
                .take_while(|i| i.client == first.client && i.entity == first.entity)
                .count();
            let (now, later) = rest.split_at(run);
            runs.push(now);
            rest = later;
        }
        // Below a few thousand runs the hand-offs cost more than the runs.
        if let Some(pool) = self.pool_for(runs.len(), 2048)
            && self.apply_runs_on(&pool, &runs, effects, events)
        {
            return;
        }
        for run in runs {
            self.apply_run(run, effects, events);
        }
    }

    /// Why a run is refused whole (its sender does not control the entity, or there is no such
    /// entity), if it is.
    fn refused(&self, run: &[Input]) -> Option<RejectReason> {
        let first = run[0];
        let owner = self.state.controllers.get(&first.client) == Some(&first.entity);
        self.refusal(first.entity, owner)
    }

    /// [`Self::refused`] for a run to `entity` whose sender does or does not control it.
    fn refusal(&self, entity: EntityId, owner: bool) -> Option<RejectReason> {
        match (owner, self.state.scene.contains(entity)) {
            (true, true) => None,
            (false, true) => Some(RejectReason::NotOwner),
            (_, false) => Some(RejectReason::NoSuchEntity),
        }
    }

    /// Inputs from one sender to one entity.
    fn apply_run(&mut self, run: &[Input], effects: &mut Vec<Effect>, events: &mut Vec<Event>) {
        if let Some(reason) = self.refused(run) {
            for input in run {
                self.reject(input, reason, events);
            }
            return;
        }
        // Rejections are written where they fall, between the logic's own events; the
        // counters are added up after.
        let mut count = RunCount::default();
        let (tick, dt) = (self.state.tick, self.config.dt());
        for (k, input) in run.iter().enumerate() {
            let Some(command) = count.checked(input, events) else {
                continue;
            };
            // A local type (a player) takes a client's command on its own sockets, in place;
            // one that needs the whole context (or another type's logic) goes through
            // `with_logic`; an entity without logic takes none.
            let rng = &self.state.rng;
            let mut taken = self
                .state
                .scene
                .get_mut(input.entity)
                .and_then(|e| take_locally(e, command, (tick, dt, k), rng, effects, events));
            if taken.is_none() {
                self.with_logic(input.entity, effects, events, |logic, ctx| {
                    taken = Some(logic.action(command, ctx));
                });
            }
            count.taken(input, taken == Some(true), events);
        }
        count.add_to(&mut self.state.stats);
    }

    /// [`Self::apply_inputs`]'s runs on the pool: when every run is refused whole or goes to a
    /// player that no other run goes to, each player takes its run on its own sockets in
    /// parallel (a player takes every checked command there, and changes nothing else), and
    /// the runs' events, effects and counts go into the lists in run order: what one by one
    /// gives. Otherwise it changes nothing and returns false.
    fn apply_runs_on(
        &mut self,
        pool: &rayon::ThreadPool,
        runs: &[&[Input]],
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) -> bool {
        use rayon::prelude::*;
        // Whether each run's sender controls its entity: where the senders come in ascending
        // order (as a server hands them over), in one walk along the controllers.
        let ascending = runs.windows(2).all(|w| w[0][0].client <= w[1][0].client);
        let owners: Vec<bool> = if ascending {
            let mut controllers = self.state.controllers.iter().peekable();
            runs.iter()
                .map(|run| {
                    let Input { client, entity, .. } = run[0];
                    while controllers.next_if(|c| *c.0 < client).is_some() {}
                    controllers.peek() == Some(&(&client, &entity))
                })
                .collect()
        } else {
            Vec::new()
        };
        let this = &*self;
        // Each run's refusal, or `None` for a player's own; any other run stops this here.
        let kinds: Option<Vec<Option<RejectReason>>> = pool.install(|| {
            runs.par_iter()
                .enumerate()
                .with_min_len(256)
                .map(|(r, run)| {
                    let entity = run[0].entity;
                    let refused = match owners.get(r) {
                        Some(&owner) => this.refusal(entity, owner),
                        None => this.refused(run),
                    };
                    let logic = this.state.scene.get(entity).and_then(|e| e.logic.as_ref());
                    match (refused, logic) {
                        (Some(reason), _) => Some(Some(reason)),
                        (None, Some(LogicSocket::Player(_))) => Some(None),
                        (None, _) => None,
                    }
                })
                .collect()
        });
        let Some(kinds) = kinds else {
            return false;
        };
        // Each player's run, by slot; a player with two runs is applied one by one.
        let slots = runs.iter().map(|r| r[0].entity.index as usize + 1).max();
        let mut run_at = vec![u32::MAX; slots.unwrap_or(0)];
        for (r, run) in runs.iter().enumerate().filter(|(r, _)| kinds[*r].is_none()) {
            let at = &mut run_at[run[0].entity.index as usize];
            if *at != u32::MAX {
                return false;
            }
            *at = r as u32;
        }
        let (tick, dt) = (self.state.tick, self.config.dt());
        let (scene, rng) = (&mut self.state.scene, &self.state.rng);
        // Each player's run taken where it is; only the runs that wrote something are kept
        // (most write nothing), and the counts are summed.
        let (mut wrote, count) = pool.install(|| {
            scene
                .par_iter_mut()
                .filter_map(|e| {
                    let r = *run_at.get(e.id.index as usize)?;
                    let run = runs.get(r as usize).filter(|run| run[0].entity == e.id)?;
                    let mut out = RunOut::default();
                    for (k, input) in run.iter().enumerate() {
                        let Some(command) = out.count.checked(input, &mut out.events) else {
                            continue;
                        };
                        let call = (tick, dt, k);
                        let taken =
                            take_locally(e, command, call, rng, &mut out.effects, &mut out.events);
                        out.count.taken(input, taken == Some(true), &mut out.events);
                    }
                    Some((r, out))
                })
                .fold(
                    || (Vec::new(), RunCount::default()),
                    |(mut wrote, mut count), (r, out)| {
                        count.add(&out.count);
                        if !(out.effects.is_empty() && out.events.is_empty()) {
                            wrote.push((r, out.effects, out.events));
                        }
                        (wrote, count)
                    },
                )
                .reduce(
                    || (Vec::new(), RunCount::default()),
                    |(mut a, mut ca), (b, cb)| {
                        a.extend(b);
                        ca.add(&cb);
                        (a, ca)
                    },
                )
        });
        wrote.sort_unstable_by_key(|w| w.0);
        let mut wrote = wrote.into_iter().peekable();
        for (r, run) in runs.iter().enumerate() {
            if let Some(reason) = kinds[r] {
                for input in *run {
                    self.reject(input, reason, events);
                }
            } else if let Some((_, fx, ev)) = wrote.next_if(|w| w.0 as usize == r) {
                effects.extend(fx);
                events.extend(ev);
            }
        }
        count.add_to(&mut self.state.stats);
        true
    }
}

/// A command handed to a local type's logic on the entity's own sockets: `Some(taken)`, or
/// `None` when the entity is not of a local type or the command needs the whole context.
/// `call` is the tick, the tick's length and the command's place in its run (its random
/// stream's key).
fn take_locally(
    e: &mut Entity,
    command: Command,
    (tick, dt, k): (u64, f64, usize),
    rng: &crate::rng::SimRng,
    effects: &mut Vec<Effect>,
    events: &mut Vec<Event>,
) -> Option<bool> {
    let Entity {
        id,
        logic: Some(logic),
        physics,
        render,
        ..
    } = e
    else {
        return None;
    };
    if !logic.entity_type().descriptor().local {
        return None;
    }
    logic.action_local(
        command,
        &mut LocalContext {
            tick,
            dt,
            me: *id,
            physics: physics.as_mut(),
            render: render.as_mut(),
            rng: &mut rng.fork(super::rng_key(tick, *id, 1 + k as u64)),
            effects,
            events,
            sensed: &[],
        },
    )
}

/// What a run's commands did: taken, clamped, refused by reason.
#[derive(Debug, Default)]
struct RunCount {
    applied: u64,
    clamped: u64,
    refused: [u64; 4],
}

impl RunCount {
    /// The input's command as [`validate`] lets it through, or its refusal written and counted.
    fn checked(&mut self, input: &Input, events: &mut Vec<Event>) -> Option<Command> {
        match validate(input.command) {
            Ok((command, clamped)) => {
                self.clamped += clamped as u64;
                Some(command)
            }
            Err(reason) => {
                self.refuse(input, reason, events);
                None
            }
        }
    }

    /// Counts a checked command the logic took, or writes its refusal.
    fn taken(&mut self, input: &Input, taken: bool, events: &mut Vec<Event>) {
        if taken {
            self.applied += 1;
        } else {
            self.refuse(input, RejectReason::Unsupported, events);
        }
    }

    /// Writes an input's refusal and counts it by reason.
    fn refuse(&mut self, input: &Input, reason: RejectReason, events: &mut Vec<Event>) {
        self.refused[reason as usize] += 1;
        events.push(Event::CommandRejected {
            entity: input.entity,
            command: input.command,
            reason,
        });
    }

    fn add(&mut self, other: &RunCount) {
        self.applied += other.applied;
        self.clamped += other.clamped;
        for (a, b) in self.refused.iter_mut().zip(other.refused) {
            *a += b;
        }
    }

    fn add_to(&self, s: &mut super::WorldStats) {
        s.commands_applied += self.applied;
        s.commands_clamped += self.clamped;
        s.rejected_not_owner += self.refused[RejectReason::NotOwner as usize];
        s.rejected_no_entity += self.refused[RejectReason::NoSuchEntity as usize];
        s.rejected_non_finite += self.refused[RejectReason::NonFinite as usize];
        s.rejected_unsupported += self.refused[RejectReason::Unsupported as usize];
    }
}

/// One player's run taken on the pool: its events and effects, in order, and its counts.
#[derive(Debug, Default)]
struct RunOut {
    effects: Vec<Effect>,
    events: Vec<Event>,
    count: RunCount,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sanitize_clamps_wraps_and_rejects() {
        let (c, clamped) = sanitize(ClientCommand::Move {
            forward: 3.0,
            strafe: -0.5,
            run: true,
        })
        .unwrap();
        assert!(clamped);
        assert_eq!(
            c,
            Command::Move {
                forward: 1.0,
                strafe: -0.5,
                run: true
            }
        );
        let (c, _) = sanitize(ClientCommand::Look {
            yaw: 7.0,
            pitch: 0.1,
        })
        .unwrap();
        let Command::Look { yaw, .. } = c else {
            panic!("{c:?}")
        };
        assert!((yaw - (7.0 - std::f32::consts::TAU)).abs() < 1e-5, "{yaw}");
        assert_eq!(
            sanitize(ClientCommand::Move {
                forward: f32::NAN,
                strafe: 0.0,
                run: false
            }),
            Err(RejectReason::NonFinite)
        );
    }

    #[test]
    fn validate_is_idempotent_and_refuses_world_commands() {
        for yaw in [
            -7.0f32,
            -std::f32::consts::PI,
            -1.0,
            0.0,
            3.0,
            std::f32::consts::PI,
            9.5,
        ] {
            let once = validate(Command::Look { yaw, pitch: 2.0 }).unwrap().0;
            let Command::Look { yaw: y, pitch } = once else {
                panic!("{once:?}")
            };
            assert!(y.abs() <= std::f32::consts::PI && pitch == std::f32::consts::FRAC_PI_2);
            assert_eq!(
                validate(once),
                Ok((once, false)),
                "a checked command passes unchanged"
            );
        }
        for c in [
            Command::Damage {
                amount: 5.0,
                source: None,
            },
            Command::Call { floor: 1 },
            Command::Kill {
                cause: engine_protocol::messages::DeathCause::FellOutOfWorld,
            },
        ] {
            assert_eq!(validate(c), Err(RejectReason::Unsupported));
        }
    }
}
