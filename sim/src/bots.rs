//! Local bots: deterministic input scripts that drive players through the same commands a client
//! sends (move, look, jump, fire, use). Used by the headless server to bring the map to life, by
//! the benchmarks, and by tests that need a reproducible scripted run.

use engine_protocol::EntityId;

use crate::command::Command;
use crate::command::{ClientId, Input};
use crate::rng::SimRng;

/// A bot that wanders: holds a random heading and speed for a while, looks around, sometimes
/// jumps, fires and presses use.
#[derive(Debug, Clone)]
pub struct WanderBot {
    pub client: ClientId,
    pub entity: EntityId,
    rng: SimRng,
    yaw: f32,
    forward: f32,
    strafe: f32,
    run: bool,
    hold: u32,
}

impl WanderBot {
    pub fn new(client: ClientId, entity: EntityId, seed: u64) -> Self {
        Self {
            client,
            entity,
            rng: SimRng::new(seed),
            yaw: 0.0,
            forward: 0.0,
            strafe: 0.0,
            run: false,
            hold: 0,
        }
    }

    /// This tick's commands.
    pub fn inputs(&mut self, out: &mut Vec<Input>) {
        if self.hold == 0 {
            self.hold = 30 + (self.rng.next_u64() % 120) as u32;
            self.yaw = self.rng.range(-std::f64::consts::PI, std::f64::consts::PI) as f32;
            self.forward = self.rng.range(-0.3, 1.0) as f32;
            self.strafe = self.rng.range(-0.5, 0.5) as f32;
            self.run = self.rng.f64() < 0.3;
        }
        self.hold -= 1;
        self.yaw += 0.01;
        let mut push = |command| {
            out.push(Input {
                client: self.client,
                entity: self.entity,
                command,
            })
        };
        push(Command::Look {
            yaw: self.yaw,
            pitch: 0.0,
        });
        push(Command::Move {
            forward: self.forward,
            strafe: self.strafe,
            run: self.run,
        });
        let r = self.rng.f64();
        if r < 0.01 {
            push(Command::Jump);
        } else if r < 0.03 {
            push(Command::Fire);
        } else if r < 0.035 {
            push(Command::Use);
        }
        if self.rng.f64() < 0.01 {
            push(Command::Respawn);
        }
    }
}
