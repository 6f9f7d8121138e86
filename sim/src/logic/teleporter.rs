//! Teleporter (`trigger_teleport` → its destination): a living body inside the volume is moved
//! to stand on the destination facing the destination's heading. With `keep_speed` its velocity
//! turns as the teleporter's facing turns into the destination's; otherwise it arrives standing
//! still. Where it is put is the world's rule (`Effect::Teleport`): on the destination, or the
//! nearest free spot around it, never inside the world or another body.

use engine_protocol::EntityId;
use glam::{DQuat, DVec3};
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor, Effect, LogicContext};
use crate::physics::character::CharacterState;
use crate::physics_socket::Body;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeleporterLogic {
    /// Where the body's feet arrive (world space).
    pub destination: DVec3,
    /// The heading it arrives with.
    pub yaw: f64,
    pub keep_speed: bool,
    /// The destination's heading minus the teleporter's: how a kept velocity turns.
    pub turn: f64,
}

impl TeleporterLogic {
    /// Where a body arriving with `velocity` is sent: its feet, its heading and its new
    /// velocity (before the world's check that the spot is free).
    pub fn arrival(&self, velocity: DVec3) -> (DVec3, f64, DVec3) {
        let velocity = if self.keep_speed {
            DQuat::from_rotation_y(self.turn) * velocity
        } else {
            DVec3::ZERO
        };
        (self.destination, self.yaw, velocity)
    }
}

/// What a send does to the body: its centre at `centre`, moving at `velocity`, off the ground
/// (the world and the client's prediction both apply it).
pub fn apply_send(state: &mut CharacterState, centre: DVec3, velocity: DVec3) {
    state.position = centre;
    state.velocity = velocity;
    state.grounded = false;
    state.ground = None;
}

impl Behaviour for TeleporterLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "teleporter",
        replicated: Some(engine_protocol::messages::EntityKind::Teleporter),
        model: Some(engine_protocol::messages::ModelKind::Teleporter),
        character: false,
        updates: false,
        local: false,
        usable: false,
    };

    fn touch(&mut self, entered: &[EntityId], ctx: &mut LogicContext<'_>) {
        let Some(Body::Trigger { inside, .. }) = ctx.physics.as_deref().map(|p| &p.body) else {
            return;
        };
        for &who in inside {
            let Some(body) = ctx.scene.physics(who) else {
                continue;
            };
            let (feet, yaw, velocity) = self.arrival(body.velocity());
            ctx.effects.push(Effect::Teleport {
                target: who,
                feet,
                yaw,
                velocity,
                teleporter: ctx.me,
            });
        }
        super::show_active(entered, ctx);
    }
}
