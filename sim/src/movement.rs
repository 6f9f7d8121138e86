//! The player's movement as plain functions over plain data, shared by the server (the player
//! logic and the physics module call them) and the client's predictor (which replays its own
//! inputs with them). Same code, `f64`, same order: on the same inputs and the same collision
//! view both sides agree bit for bit.
//!
//! One tick of a player, in the world's order:
//! 1. the tick's commands set the held intent ([`MoveIntent::apply`]; look angles through
//!    [`look_angles`]);
//! 2. the logic phase turns intent into velocity ([`steer`]: friction and acceleration on the
//!    ground, weak air control, the jump impulse);
//! 3. the physics phase moves the movers, which carry and push characters ([`step_movers`]),
//!    then the character by collide-and-slide ([`walk`]).
//!
//! Client commands are made safe for the simulation by `world::input::sanitize` (finite,
//! clamped, angles wrapped), on the server before they reach the world and on the client before
//! it predicts.

use engine_protocol::messages::MovementParams;
use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::config::WorldConfig;
use crate::physics::character::{CharacterConfig, CharacterState, move_character};
use crate::physics::collision_scene::{CollisionScene, MoverShape, QueryScratch};
use crate::physics::movers::{MovableBody, push_mover};
use crate::physics::octree::PhysicsOctree;

/// Height of the eyes above the ellipsoid centre.
pub const EYE_HEIGHT: f64 = 0.7;

/// Movement tuning (metres, seconds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MoveTuning {
    pub walk_speed: f64,
    pub run_speed: f64,
    /// Ground acceleration, in multiples of the wish speed per second.
    pub accel: f64,
    pub air_accel: f64,
    /// Ground friction (speed lost per second, proportional).
    pub friction: f64,
    pub jump_speed: f64,
}

impl Default for MoveTuning {
    fn default() -> Self {
        Self {
            walk_speed: 5.0,
            run_speed: 8.0,
            accel: 10.0,
            air_accel: 1.5,
            friction: 6.0,
            jump_speed: 5.0,
        }
    }
}

/// Largest look pitch, just short of straight up/down.
pub const MAX_PITCH: f64 = 89.0 * std::f64::consts::PI / 180.0;

/// Separation a mover keeps from the bodies it pushes.
pub const MOVER_SKIN: f64 = 1e-3;

/// What a player holds between commands: the last `Move` (a frame without one keeps it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MoveIntent {
    pub forward: f32,
    pub strafe: f32,
    pub run: bool,
}

impl MoveIntent {
    /// Takes a `Move` command's values (clamped to [−1, 1]).
    pub fn apply(&mut self, forward: f32, strafe: f32, run: bool) {
        self.forward = forward.clamp(-1.0, 1.0);
        self.strafe = strafe.clamp(-1.0, 1.0);
        self.run = run;
    }
}

/// New look angles from a `Look` command: yaw wrapped to (−π, π], pitch clamped to ±89°; a
/// non-finite value keeps the current one.
pub fn look_angles(current: (f64, f64), yaw: f64, pitch: f64) -> (f64, f64) {
    let yaw = if yaw.is_finite() {
        (yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    } else {
        current.0
    };
    let pitch = if pitch.is_finite() {
        pitch.clamp(-MAX_PITCH, MAX_PITCH)
    } else {
        current.1
    };
    (yaw, pitch)
}

/// Horizontal forward and right vectors of a heading (yaw 0 looks along +Z, positive turns
/// toward +X).
pub fn heading_axes(yaw: f64) -> (DVec3, DVec3) {
    let (sy, cy) = yaw.sin_cos();
    (DVec3::new(sy, 0.0, cy), DVec3::new(cy, 0.0, -sy))
}

/// What [`steer`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steer {
    /// The jump impulse was applied (a jump was asked for on the ground).
    pub jumped: bool,
    /// The new horizontal velocity.
    pub horizontal: DVec3,
}

/// The logic phase of a player's movement: accelerates the character toward the wish direction
/// of `intent` under `yaw` (friction on the ground, weak control in the air) and applies the jump
/// impulse when `jump` is asked for on the ground. Non-finite results are ignored, as the
/// physics socket's commands ignore them.
pub fn steer(
    state: &mut CharacterState,
    yaw: f64,
    intent: &MoveIntent,
    jump: bool,
    tuning: &MoveTuning,
    dt: f64,
) -> Steer {
    let (fwd, right) = heading_axes(yaw);
    let mut wish = fwd * intent.forward as f64 + right * intent.strafe as f64;
    if wish.length_squared() > 1.0 {
        wish = wish.normalize();
    }
    let speed = if intent.run {
        tuning.run_speed
    } else {
        tuning.walk_speed
    };
    let grounded = state.grounded;
    let v = state.velocity;
    let h = accelerate(DVec3::new(v.x, 0.0, v.z), wish, speed, grounded, tuning, dt);
    if h.is_finite() {
        state.velocity.x = h.x;
        state.velocity.z = h.z;
    }
    let jumped = jump && grounded;
    if jumped {
        let impulse = DVec3::new(0.0, tuning.jump_speed, 0.0);
        if impulse.is_finite() {
            state.velocity += impulse;
            if impulse.y > 0.0 {
                state.grounded = false;
            }
        }
    }
    Steer {
        jumped,
        horizontal: h,
    }
}

/// The physics phase of a character: gravity and collide-and-slide against `scene`. A state that
/// turned non-finite (or a bad step) stops the character where it was.
pub fn walk(
    config: &CharacterConfig,
    state: &mut CharacterState,
    scene: &CollisionScene<'_>,
    dt: f64,
    gravity: f64,
    scratch: &mut QueryScratch,
) {
    if move_character(scene, config, state, dt, gravity, scratch).is_err() {
        state.velocity = DVec3::ZERO;
    }
}

/// A body squeezed by a mover this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crush {
    /// Index of the mover in the `movers` slice.
    pub mover: usize,
    /// The body's id.
    pub body: u32,
}

/// The movers' part of the physics phase: each mover in order moves by its velocity × `dt`,
/// carrying its riders and pushing the characters in its way (stopping short rather than
/// squeezing one into geometry). Only the characters' positions change. Returns who was
/// crushed, by mover.
pub fn step_movers(
    world: &PhysicsOctree,
    movers: &mut [MoverShape],
    characters: &mut [MovableBody],
    dt: f64,
    scratch: &mut QueryScratch,
) -> Vec<Crush> {
    let mut crushed = Vec::new();
    let mut bodies: Vec<MovableBody> = Vec::with_capacity(characters.len());
    for m in 0..movers.len() {
        let disp = movers[m].velocity * dt;
        if disp == DVec3::ZERO || !disp.is_finite() {
            continue;
        }
        bodies.clear();
        bodies.extend_from_slice(characters);
        let step = push_mover(world, movers, m, disp, &mut bodies, MOVER_SKIN, scratch);
        for (c, b) in characters.iter_mut().zip(&bodies) {
            c.state.position = b.state.position;
        }
        crushed.extend(step.crushed.iter().map(|&body| Crush { mover: m, body }));
    }
    crushed
}

/// The movement constants a world with `config` steps its players with (sent in `Welcome`, so
/// a client predicts with the server's values).
pub fn params(config: &WorldConfig) -> MovementParams {
    let t = MoveTuning::default();
    let c = CharacterConfig::default();
    MovementParams {
        gravity: config.gravity,
        walk_speed: t.walk_speed,
        run_speed: t.run_speed,
        accel: t.accel,
        air_accel: t.air_accel,
        friction: t.friction,
        jump_speed: t.jump_speed,
        radii: c.radii.to_array(),
        max_slope_deg: c.max_slope_deg,
        edge_support: c.edge_support,
        skin: c.skin,
        snap_distance: c.snap_distance,
        max_slides: c.max_slides as u32,
        eye_height: EYE_HEIGHT,
    }
}

/// Quake-style acceleration: friction on the ground, then accelerate toward `wish · speed`
/// without exceeding it along the wish direction; weak control in the air.
pub fn accelerate(
    v: DVec3,
    wish: DVec3,
    speed: f64,
    grounded: bool,
    t: &MoveTuning,
    dt: f64,
) -> DVec3 {
    let mut v = v;
    if grounded {
        let s = v.length();
        if s > 0.0 {
            let drop = s.max(1.0) * t.friction * dt;
            v *= ((s - drop).max(0.0)) / s;
        }
    }
    let wish_len = wish.length();
    if wish_len < 1e-9 {
        return v;
    }
    let dir = wish / wish_len;
    let target = speed * wish_len;
    let current = v.dot(dir);
    let add = target - current;
    if add <= 0.0 {
        return v;
    }
    let accel = if grounded { t.accel } else { t.air_accel };
    v + dir * (accel * target * dt).min(add)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_acceleration_reaches_and_holds_walk_speed() {
        let t = MoveTuning::default();
        let mut v = DVec3::ZERO;
        for _ in 0..60 {
            v = accelerate(v, DVec3::Z, t.walk_speed, true, &t, 1.0 / 60.0);
        }
        assert!((v.z - t.walk_speed).abs() < 0.6, "{v:?}");
        for _ in 0..60 {
            v = accelerate(v, DVec3::ZERO, t.walk_speed, true, &t, 1.0 / 60.0);
        }
        assert!(v.length() < 1e-9, "friction stops: {v:?}");
    }

    #[test]
    fn air_control_is_weak() {
        let t = MoveTuning::default();
        let v = accelerate(DVec3::ZERO, DVec3::X, t.walk_speed, false, &t, 1.0 / 60.0);
        let g = accelerate(DVec3::ZERO, DVec3::X, t.walk_speed, true, &t, 1.0 / 60.0);
        assert!(v.x > 0.0 && v.x < g.x / 4.0);
    }

    #[test]
    fn steer_jumps_only_on_the_ground() {
        let t = MoveTuning::default();
        let mut s = CharacterState::new(DVec3::ZERO);
        let intent = MoveIntent {
            forward: 1.0,
            ..Default::default()
        };
        let r = steer(&mut s, 0.0, &intent, true, &t, 1.0 / 60.0);
        assert!(!r.jumped && s.velocity.y == 0.0, "airborne: no jump");
        assert!(
            s.velocity.z > 0.0,
            "air control moves forward: {:?}",
            s.velocity
        );
        s.grounded = true;
        let r = steer(&mut s, 0.0, &intent, true, &t, 1.0 / 60.0);
        assert!(r.jumped && s.velocity.y == t.jump_speed && !s.grounded);
    }

    #[test]
    fn look_angles_wrap_clamp_and_keep_non_finite() {
        let (y, p) = look_angles((0.5, 0.1), 7.0, 5.0);
        assert!(y.abs() <= std::f64::consts::PI && p == MAX_PITCH);
        assert_eq!(look_angles((0.5, 0.1), f64::NAN, f64::INFINITY), (0.5, 0.1));
    }
}
