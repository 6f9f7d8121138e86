//! Elevator logic: moves its platform between floors when called (a trigger volume or a use
//! command), waits there, closes its doors after a timeout, and when a rider would be squeezed the
//! platform stops (the physics module blocks it) and the rider takes crush damage.

use engine_protocol::messages::ElevatorPhase;
use engine_protocol::messages::{EntityKind, ModelKind};
use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor, LogicContext, Query, Value};
use crate::command::Command;
use crate::events::Event;
use crate::physics_socket::PhysicsCommand;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ElevatorLogic {
    /// Platform heights (its top surface), bottom first.
    pub floors: Vec<f64>,
    pub floor: usize,
    pub target: Option<usize>,
    /// What it is doing (the wire's phase: open, closed, closing, moving, waiting).
    pub state: ElevatorPhase,
    /// Tick at which the current timed state ends.
    pub until: u64,
    pub speed: f64,
    pub wait_ticks: u64,
    pub door_timeout_ticks: u64,
    pub close_ticks: u64,
    /// Damage per second to a rider being squeezed.
    pub crush_damage_per_s: f32,
}

impl ElevatorLogic {
    pub fn new(
        floors: Vec<f64>,
        speed: f64,
        wait_ticks: u64,
        door_timeout_ticks: u64,
        close_ticks: u64,
    ) -> Self {
        Self {
            floors,
            floor: 0,
            target: None,
            state: ElevatorPhase::Open,
            until: door_timeout_ticks,
            speed,
            wait_ticks,
            door_timeout_ticks,
            close_ticks,
            crush_damage_per_s: 60.0,
        }
    }

    fn emit(&self, ctx: &mut LogicContext<'_>) {
        ctx.events.push(Event::Elevator {
            elevator: ctx.me,
            state: self.state,
            floor: self.floor as u32,
        });
    }

    /// The platform's timed states and motion for `tick`, given its current height `y`: advances
    /// the state machine and returns the velocity to give the platform (while moving, and zero
    /// on arrival) and whether the state changed. A pure function of the replicated elevator
    /// state, so the client predicts a rider with it.
    pub fn kinematics(&mut self, tick: u64, dt: f64, y: f64) -> Motion {
        let mut motion = Motion {
            velocity: None,
            changed: false,
        };
        match self.state {
            ElevatorPhase::Open if tick >= self.until => {
                self.state = ElevatorPhase::Closed;
                motion.changed = true;
            }
            ElevatorPhase::Closing if tick >= self.until => {
                self.state = ElevatorPhase::Moving;
                motion.changed = true;
            }
            ElevatorPhase::Moving => {
                let Some(target) = self.target else {
                    self.state = ElevatorPhase::Closed;
                    return motion;
                };
                let goal = self.floors[target];
                let left = goal - y;
                if left.abs() < 1e-9 {
                    motion.velocity = Some(DVec3::ZERO);
                    self.floor = target;
                    self.target = None;
                    self.state = ElevatorPhase::Waiting;
                    self.until = tick + self.wait_ticks;
                    motion.changed = true;
                } else {
                    // Arrive exactly: never overshoot the floor in the last step.
                    let v = left.signum() * self.speed.min(left.abs() / dt);
                    motion.velocity = Some(DVec3::new(0.0, v, 0.0));
                }
            }
            ElevatorPhase::Waiting if tick >= self.until => {
                self.state = ElevatorPhase::Open;
                self.until = tick + self.door_timeout_ticks;
                motion.changed = true;
            }
            _ => {}
        }
        motion
    }
}

/// What [`ElevatorLogic::kinematics`] decided for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Velocity to give the platform this tick, if it changes.
    pub velocity: Option<DVec3>,
    /// The state changed (the world reports it as an event).
    pub changed: bool,
}

impl Behaviour for ElevatorLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "elevator",
        replicated: Some(EntityKind::Elevator),
        model: Some(ModelKind::ElevatorPlatform),
        character: false,
        updates: true,
        local: false,
        usable: true,
    };

    fn get_value(&self, q: Query, _index: usize) -> Value {
        match q {
            Query::ElevatorFloor => Value::Int(self.floor as i64),
            Query::ElevatorState => Value::Elevator(self.state),
            _ => Value::None,
        }
    }

    fn action(&mut self, command: Command, ctx: &mut LogicContext<'_>) -> bool {
        let floor = match command {
            Command::Call { floor } => floor as usize,
            // Use toggles between the two ends (the platform's own button).
            Command::Use => {
                if self.floor + 1 < self.floors.len() {
                    self.floor + 1
                } else {
                    0
                }
            }
            _ => return false,
        };
        if floor >= self.floors.len()
            || matches!(self.state, ElevatorPhase::Moving | ElevatorPhase::Closing)
        {
            return true;
        }
        if floor == self.floor {
            if self.state == ElevatorPhase::Closed {
                self.state = ElevatorPhase::Open;
                self.until = ctx.tick + self.door_timeout_ticks;
                self.emit(ctx);
            }
            return true;
        }
        self.target = Some(floor);
        self.state = ElevatorPhase::Closing;
        self.until = ctx.tick + self.close_ticks;
        self.emit(ctx);
        true
    }

    fn update(&mut self, ctx: &mut LogicContext<'_>) {
        let Some(phys) = ctx.physics.as_deref_mut() else {
            return;
        };
        let motion = self.kinematics(ctx.tick, ctx.dt, phys.position().y);
        if let Some(v) = motion.velocity {
            phys.action(PhysicsCommand::SetVelocity(v));
        }
        if motion.changed {
            self.emit(ctx);
        }
    }
}
