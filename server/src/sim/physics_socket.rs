//! The physics socket: "how an entity interacts" — its body (a character ellipsoid, a moving
//! world mesh, a projectile, a trigger volume, or a point attached to its parent), orientation and
//! the thesis's socket operations.
//!
//! Owns `PhysicsSocket` and `Body`. The per-tick update over all sockets is the physics module's
//! (`physics_module.rs`); the socket methods here act on one entity.

use glam::{DMat4, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use super::physics::character::{CharacterConfig, CharacterState, move_character};
use super::physics::scene::{CollisionScene, MoverShape, QueryScratch};
use super::physics::triangle::{Ray, Triangle};
use super::physics::volumes::{BoundingVolume, Ellipsoid, Sphere};

/// What the body is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Body {
    /// A walking ellipsoid moved by collide-and-slide.
    Character {
        config: CharacterConfig,
        state: CharacterState,
    },
    /// A moving world mesh that carries and crushes (the elevator platform).
    Mover { shape: MoverShape },
    /// A small sphere moved by swept collision.
    Projectile {
        radius: f64,
        position: DVec3,
        velocity: DVec3,
    },
    /// An axis-aligned volume that only reports who is inside.
    Trigger { centre: DVec3, half_extents: DVec3 },
    /// A point that follows the parent entity at a fixed offset in the parent's frame.
    Attached { offset: DVec3, position: DVec3 },
}

/// Relative or world-axis movement for `PhysicsSocket::move_by`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Movement {
    Forward,
    Back,
    StrafeRight,
    StrafeLeft,
    /// Along a world axis: 0 = x, 1 = y, 2 = z.
    WorldAxis(u8),
}

/// Commands a logic socket gives its physics socket.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum PhysicsCommand {
    /// Adds to the velocity (a jump, a knock-back).
    Impulse(DVec3),
    /// Replaces the horizontal velocity (the character's walking speed this tick).
    SetHorizontalVelocity(DVec3),
    /// Replaces the whole velocity.
    SetVelocity(DVec3),
    /// Moves the body without collision (a respawn).
    Teleport(DVec3),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhysicsSocket {
    pub body: Body,
    /// Heading around +Y in radians; 0 looks along +Z, positive turns toward +X.
    pub yaw: f64,
    /// Up/down look angle in radians, within ±89°.
    pub pitch: f64,
}

/// Largest look pitch, just short of straight up/down.
pub const MAX_PITCH: f64 = 89.0 * std::f64::consts::PI / 180.0;

impl PhysicsSocket {
    pub fn new(body: Body) -> Self {
        Self {
            body,
            yaw: 0.0,
            pitch: 0.0,
        }
    }

    /// The body's reference point: ellipsoid centre, mover translation, projectile or trigger
    /// centre, attached point.
    pub fn position(&self) -> DVec3 {
        match &self.body {
            Body::Character { state, .. } => state.position,
            Body::Mover { shape } => shape.offset,
            Body::Projectile { position, .. } => *position,
            Body::Trigger { centre, .. } => *centre,
            Body::Attached { position, .. } => *position,
        }
    }

    pub fn set_position(&mut self, p: DVec3) {
        match &mut self.body {
            Body::Character { state, .. } => state.position = p,
            Body::Mover { shape } => shape.offset = p,
            Body::Projectile { position, .. } => *position = p,
            Body::Trigger { centre, .. } => *centre = p,
            Body::Attached { position, .. } => *position = p,
        }
    }

    pub fn velocity(&self) -> DVec3 {
        match &self.body {
            Body::Character { state, .. } => state.velocity,
            Body::Mover { shape } => shape.velocity,
            Body::Projectile { velocity, .. } => *velocity,
            Body::Trigger { .. } | Body::Attached { .. } => DVec3::ZERO,
        }
    }

    pub fn angle(&self) -> (f64, f64) {
        (self.yaw, self.pitch)
    }

    /// Sets the look angles; yaw is wrapped to (−π, π], pitch clamped to ±89°.
    pub fn set_angle(&mut self, yaw: f64, pitch: f64) {
        if yaw.is_finite() {
            self.yaw = (yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
        }
        if pitch.is_finite() {
            self.pitch = pitch.clamp(-MAX_PITCH, MAX_PITCH);
        }
    }

    /// Unit vector the body looks along.
    pub fn look_direction(&self) -> DVec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        DVec3::new(sy * cp, sp, cy * cp)
    }

    /// Horizontal forward and right vectors of the heading.
    pub fn heading_axes(&self) -> (DVec3, DVec3) {
        let (sy, cy) = self.yaw.sin_cos();
        (DVec3::new(sy, 0.0, cy), DVec3::new(cy, 0.0, -sy))
    }

    /// World transform: translation to `position()`, rotation by the heading.
    pub fn matrix(&self) -> DMat4 {
        DMat4::from_rotation_translation(DQuat::from_rotation_y(self.yaw), self.position())
    }

    /// The ellipsoid or sphere the body presents to other bodies and rays, if it is solid.
    pub fn volume(&self) -> Option<Ellipsoid> {
        match &self.body {
            Body::Character { config, state } => Some(Ellipsoid::new(state.position, config.radii)),
            Body::Projectile {
                radius, position, ..
            } => Some(Ellipsoid::new(*position, DVec3::splat(*radius))),
            _ => None,
        }
    }

    /// Moves the body by `amount` metres in a direction relative to its heading or along a world
    /// axis; characters slide along what they touch, other bodies translate.
    pub fn move_by(
        &mut self,
        movement: Movement,
        amount: f64,
        scene: &CollisionScene<'_>,
        scratch: &mut QueryScratch,
    ) {
        if !amount.is_finite() {
            return;
        }
        let (fwd, right) = self.heading_axes();
        let dir = match movement {
            Movement::Forward => fwd,
            Movement::Back => -fwd,
            Movement::StrafeRight => right,
            Movement::StrafeLeft => -right,
            Movement::WorldAxis(a) => [DVec3::X, DVec3::Y, DVec3::Z][(a as usize).min(2)],
        };
        let disp = dir * amount;
        match &mut self.body {
            Body::Character { config, state } => {
                // One collide-and-slide step carrying exactly `disp`, without gravity.
                let saved = state.velocity;
                let was_grounded = state.grounded;
                state.velocity = disp;
                state.grounded = false;
                let _ = move_character(scene, config, state, 1.0, 0.0, scratch);
                state.velocity = saved;
                state.grounded = state.grounded || was_grounded;
            }
            _ => {
                let p = self.position() + disp;
                self.set_position(p);
            }
        }
    }

    /// Triangles of the body's own mesh within the ellipsoid's bounds (movers only: other bodies
    /// are volumes, and the static world answers through the physics octree).
    pub fn get_tris(&self, ellipsoid: &Ellipsoid, out: &mut Vec<Triangle>) {
        if let Body::Mover { shape } = &self.body {
            let (lo, hi) = (
                ellipsoid.centre - ellipsoid.radii,
                ellipsoid.centre + ellipsoid.radii,
            );
            for t in &shape.tris {
                let w = Triangle::new(t.a + shape.offset, t.b + shape.offset, t.c + shape.offset);
                if !(w.min().cmpgt(hi).any() || w.max().cmplt(lo).any()) {
                    out.push(w);
                }
            }
        }
    }

    /// Nearest hit of the ray on this body (its volume, or a mover's mesh): distance in
    /// multiples of `ray.dir`.
    pub fn cast_ray(&self, ray: &Ray) -> Option<f64> {
        match &self.body {
            Body::Mover { shape } => shape
                .tris
                .iter()
                .filter_map(|t| {
                    let o = ray.origin - shape.offset;
                    super::physics::triangle::ray_triangle(o, ray.dir, ray.max_t, t.a, t.b, t.c)
                })
                .min_by(f64::total_cmp),
            Body::Projectile {
                radius, position, ..
            } => Sphere::new(*position, *radius)
                .ray_intersection(ray)
                .map(|h| h.t),
            _ => self
                .volume()
                .and_then(|v| v.ray_intersection(ray))
                .map(|h| h.t),
        }
    }

    /// Applies a command from the logic socket. Non-finite vectors are ignored.
    pub fn action(&mut self, command: PhysicsCommand) {
        let finite = match command {
            PhysicsCommand::Impulse(v)
            | PhysicsCommand::SetHorizontalVelocity(v)
            | PhysicsCommand::SetVelocity(v)
            | PhysicsCommand::Teleport(v) => v.is_finite(),
        };
        if !finite {
            return;
        }
        match (&mut self.body, command) {
            (Body::Character { state, .. }, PhysicsCommand::Impulse(v)) => {
                state.velocity += v;
                if v.y > 0.0 {
                    state.grounded = false;
                }
            }
            (Body::Character { state, .. }, PhysicsCommand::SetHorizontalVelocity(v)) => {
                state.velocity.x = v.x;
                state.velocity.z = v.z;
            }
            (Body::Character { state, .. }, PhysicsCommand::SetVelocity(v)) => state.velocity = v,
            (Body::Character { state, .. }, PhysicsCommand::Teleport(p)) => {
                state.position = p;
                state.velocity = DVec3::ZERO;
                state.grounded = false;
                state.ground = None;
            }
            (
                Body::Mover { shape },
                PhysicsCommand::SetVelocity(v) | PhysicsCommand::SetHorizontalVelocity(v),
            ) => shape.velocity = v,
            (Body::Projectile { velocity, .. }, PhysicsCommand::SetVelocity(v)) => *velocity = v,
            (Body::Projectile { velocity, .. }, PhysicsCommand::Impulse(v)) => *velocity += v,
            (_, PhysicsCommand::Teleport(p)) => self.set_position(p),
            _ => {}
        }
    }
}
