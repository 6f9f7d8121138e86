//! Jump pad (`trigger_push`): a living body inside the volume is thrown on the ballistic arc
//! that peaks `apex` metres above the higher of where it is and its target, and comes down with
//! its feet on the target. The velocity is computed from the body's own centre every tick it is
//! inside (the same arc, recomputed, so it does not matter where on the pad it stepped), and the
//! physics integrates gravity exactly, so the landing does not depend on the tick rate.

use engine_protocol::EntityId;
use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor, Effect, LogicContext};
use crate::events::Event;
use crate::physics::character::{CharacterConfig, CharacterState};
use crate::physics_socket::Body;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JumpPadLogic {
    /// Where the launched body's feet come down (world space).
    pub target: DVec3,
    /// The arc's peak above the higher of launch point and target, metres.
    pub apex: f64,
}

/// The launch velocity that carries a point from `from` through a peak `apex` above the higher
/// of `from` and `to`, down to `to`, under `gravity` (m/s², downward); `None` without gravity or
/// for non-finite input.
pub fn launch_velocity(from: DVec3, to: DVec3, apex: f64, gravity: f64) -> Option<DVec3> {
    if !(gravity > 0.0 && from.is_finite() && to.is_finite() && apex.is_finite()) {
        return None;
    }
    let peak = from.y.max(to.y) + apex.max(0.0);
    let rise = (peak - from.y).max(0.0);
    let fall = (peak - to.y).max(0.0);
    let up = (2.0 * gravity * rise).sqrt();
    let flight = up / gravity + (2.0 * fall / gravity).sqrt();
    let across = DVec3::new(to.x - from.x, 0.0, to.z - from.z);
    let horizontal = if flight > 1e-9 {
        across / flight
    } else {
        DVec3::ZERO
    };
    let v = DVec3::new(horizontal.x, up, horizontal.z);
    v.is_finite().then_some(v)
}

impl JumpPadLogic {
    /// The velocity the pad gives a body of `config` in `state` (its centre aimed at the centre
    /// of a body standing on the target), under `gravity`. The world's throw and the client's
    /// prediction of it.
    pub fn throw(
        &self,
        config: &CharacterConfig,
        state: &CharacterState,
        gravity: f64,
    ) -> Option<DVec3> {
        let to = self.target + DVec3::new(0.0, config.centre_above_feet(), 0.0);
        launch_velocity(state.position, to, self.apex, gravity)
    }
}

/// What a throw does to the body: the velocity, off the ground.
pub fn apply_throw(state: &mut CharacterState, velocity: DVec3) {
    state.velocity = velocity;
    state.grounded = false;
    state.ground = None;
}

impl Behaviour for JumpPadLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "jump_pad",
        replicated: Some(engine_protocol::messages::EntityKind::JumpPad),
        model: Some(engine_protocol::messages::ModelKind::JumpPad),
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
            let Some(Body::Character { config, state }) = ctx.scene.physics(who).map(|p| &p.body)
            else {
                continue;
            };
            if let Some(velocity) = self.throw(config, state, ctx.gravity) {
                ctx.effects.push(Effect::Launch {
                    target: who,
                    velocity,
                    pad: ctx.me,
                });
            }
        }
        for &who in entered {
            ctx.events.push(Event::Launched {
                pad: ctx.me,
                entity: who,
            });
        }
        super::show_active(entered, ctx);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arc_peaks_at_the_apex_and_lands_on_the_target() {
        let g = 9.81;
        let from = DVec3::new(0.0, 1.0, 0.0);
        let to = DVec3::new(6.0, 5.0, -3.0);
        let v = launch_velocity(from, to, 1.5, g).unwrap();
        // Peak: v.y² / 2g above the start, at the higher end plus the apex.
        assert!((from.y + v.y * v.y / (2.0 * g) - 6.5).abs() < 1e-9);
        // Landing: integrate the continuous arc to the time it comes back down to `to.y`.
        let t = (v.y + (v.y * v.y - 2.0 * g * (to.y - from.y)).sqrt()) / g;
        let at = from + v * t - DVec3::new(0.0, 0.5 * g * t * t, 0.0);
        assert!((at - to).length() < 1e-9, "{at}");
        assert_eq!(launch_velocity(from, to, 1.0, 0.0), None);
        assert_eq!(launch_velocity(DVec3::NAN, to, 1.0, g), None);
        let straight_up = launch_velocity(from, from, 2.0, g).unwrap();
        assert!(straight_up.x == 0.0 && straight_up.z == 0.0 && straight_up.y > 0.0);
    }
}
