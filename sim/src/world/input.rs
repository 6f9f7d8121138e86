//! The one check of what a client sends before any logic sees it: the sender must control the
//! entity, values must be finite, movement is clamped to [−1, 1], yaw wrapped to [−π, π] and
//! pitch clamped to ±90° (the player narrows it to ±89°), and commands only the world may give
//! (damage, elevator calls) are refused. The world takes every `Input` through [`validate`]; the
//! server's network layer and the client's predictor take wire commands through [`sanitize`],
//! which is the same check. Applying it twice changes nothing, so a command the network layer
//! already checked reaches the logic exactly as the predictor replays it.

use engine_protocol::messages::ClientCommand;

use super::World;
use crate::command::{Command, Input};
use crate::events::{Event, RejectReason};
use crate::logic::{Effect, LocalContext};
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
    /// order as one by one.
    pub(super) fn apply_inputs(
        &mut self,
        inputs: &[Input],
        effects: &mut Vec<Effect>,
        events: &mut Vec<Event>,
    ) {
        let mut rest = inputs;
        while let Some(first) = rest.first() {
            let run = rest
                .iter()
                .take_while(|i| i.client == first.client && i.entity == first.entity)
                .count();
            let (now, later) = rest.split_at(run);
            self.apply_run(now, effects, events);
            rest = later;
        }
    }

    /// Inputs from one sender to one entity.
    fn apply_run(&mut self, run: &[Input], effects: &mut Vec<Effect>, events: &mut Vec<Event>) {
        let first = run[0];
        let owner = self.state.controllers.get(&first.client) == Some(&first.entity);
        if !owner || !self.state.scene.contains(first.entity) {
            let reason = if owner || !self.state.scene.contains(first.entity) {
                RejectReason::NoSuchEntity
            } else {
                RejectReason::NotOwner
            };
            for input in run {
                self.reject(input, reason, events);
            }
            return;
        }
        // Rejections are written where they fall, between the logic's own events; the
        // counters are added up after.
        let mut outcome = [0u64; 4];
        let (mut applied, mut clamped_n) = (0u64, 0u64);
        let (tick, dt) = (self.state.tick, self.config.dt());
        for (k, input) in run.iter().enumerate() {
            let (command, clamped) = match validate(input.command) {
                Ok(checked) => checked,
                Err(reason) => {
                    refuse(input, reason, &mut outcome, events);
                    continue;
                }
            };
            clamped_n += clamped as u64;
            // A local type (a player) takes a client's command on its own sockets, in place;
            // one that needs the whole context (or another type's logic) goes through
            // `with_logic`; an entity without logic takes none.
            let mut taken = match self.state.scene.get_mut(first.entity) {
                Some(Entity {
                    id,
                    logic: Some(logic),
                    physics,
                    render,
                    ..
                }) if logic.entity_type().descriptor().local => logic.action_local(
                    command,
                    &mut LocalContext {
                        tick,
                        dt,
                        me: *id,
                        physics: physics.as_mut(),
                        render: render.as_mut(),
                        rng: &mut self.state.rng.fork(super::rng_key(tick, *id, 1 + k as u64)),
                        effects,
                        events,
                        sensed: &[],
                    },
                ),
                _ => None,
            };
            if taken.is_none() {
                self.with_logic(first.entity, effects, events, |logic, ctx| {
                    taken = Some(logic.action(command, ctx));
                });
            }
            if taken == Some(true) {
                applied += 1;
            } else {
                refuse(input, RejectReason::Unsupported, &mut outcome, events);
            }
        }
        let s = &mut self.state.stats;
        s.commands_applied += applied;
        s.commands_clamped += clamped_n;
        s.rejected_not_owner += outcome[RejectReason::NotOwner as usize];
        s.rejected_no_entity += outcome[RejectReason::NoSuchEntity as usize];
        s.rejected_non_finite += outcome[RejectReason::NonFinite as usize];
        s.rejected_unsupported += outcome[RejectReason::Unsupported as usize];
    }
}

/// Writes an input's refusal and counts it by reason.
fn refuse(input: &Input, reason: RejectReason, outcome: &mut [u64; 4], events: &mut Vec<Event>) {
    outcome[reason as usize] += 1;
    events.push(Event::CommandRejected {
        entity: input.entity,
        command: input.command,
        reason,
    });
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
