//! The physics socket: "how an entity interacts" — its body (a character ellipsoid, a moving
//! world mesh, a projectile, a trigger volume, or a point attached to its parent), orientation and
//! the thesis's socket operations.
//!
//! Owns `PhysicsSocket` and `Body`. The per-tick update over all sockets is the physics module's
//! (`world/physics.rs`); the socket methods here act on one entity.

use engine_protocol::EntityId;
use glam::{DMat4, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use super::physics::character::{CharacterConfig, CharacterState, move_character};
use super::physics::collision_scene::{CollisionScene, MoverShape, QueryScratch};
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
    /// An axis-aligned volume that only reports who is inside: the living characters whose
    /// ellipsoid's box overlaps it, ascending (kept by the physics module).
    Trigger {
        centre: DVec3,
        half_extents: DVec3,
        inside: Vec<EntityId>,
    },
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

pub use crate::movement::MAX_PITCH;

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
        (self.yaw, self.pitch) = crate::movement::look_angles((self.yaw, self.pitch), yaw, pitch);
    }

    /// Unit vector the body looks along.
    pub fn look_direction(&self) -> DVec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        DVec3::new(sy * cp, sp, cy * cp)
    }

    /// Horizontal forward and right vectors of the heading.
    pub fn heading_axes(&self) -> (DVec3, DVec3) {
        crate::movement::heading_axes(self.yaw)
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

    /// Integrates the body over `dt` and resolves its collisions with `scene` (the static world,
    /// the world entities that move and the object entities near it): a character walks by
    /// collide-and-slide under `gravity`, a projectile flies by a swept sphere and stops at what it
    /// hits (returned, so its logic can explode it). Movers are moved by the physics module, which
    /// sees their riders; triggers only observe. A character whose state turned non-finite is
    /// stopped where it was.
    pub fn update(
        &mut self,
        dt: f64,
        gravity: f64,
        scene: &CollisionScene<'_>,
        scratch: &mut QueryScratch,
    ) -> Option<super::physics::collision_scene::Contact> {
        match &mut self.body {
            Body::Character { config, state } => {
                crate::movement::walk(config, state, scene, dt, gravity, scratch);
                None
            }
            Body::Projectile {
                radius,
                position,
                velocity,
            } => {
                let disp = *velocity * dt;
                let hit = scene.sweep(*position, DVec3::splat(*radius), disp, scratch);
                *position += disp * hit.map_or(1.0, |c| c.hit.t);
                hit
            }
            Body::Mover { .. } | Body::Trigger { .. } | Body::Attached { .. } => None,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::collision_scene::box_triangles;
    use crate::physics::octree::{OctreeConfig, PhysicsOctree};

    fn floor() -> PhysicsOctree {
        let mut p = Vec::new();
        let mut idx = Vec::new();
        for t in box_triangles(DVec3::new(-20.0, -0.5, -20.0), DVec3::new(20.0, 0.0, 20.0)) {
            let b = p.len() as u32;
            for v in [t.a, t.b, t.c] {
                p.push(v.as_vec3().to_array());
            }
            idx.push([b, b + 1, b + 2]);
        }
        PhysicsOctree::build(&p, &idx, OctreeConfig::default()).unwrap()
    }

    fn character(at: DVec3) -> PhysicsSocket {
        PhysicsSocket::new(Body::Character {
            config: CharacterConfig::default(),
            state: CharacterState::new(at),
        })
    }

    #[test]
    fn heading_look_and_matrix_agree() {
        let mut s = character(DVec3::new(1.0, 1.0, 1.0));
        s.set_angle(std::f64::consts::FRAC_PI_2, 0.0);
        assert!((s.look_direction() - DVec3::X).length() < 1e-12);
        let (fwd, right) = s.heading_axes();
        assert!((fwd - DVec3::X).length() < 1e-12 && (right + DVec3::Z).length() < 1e-12);
        let m = s.matrix();
        assert!((m.transform_point3(DVec3::Z) - DVec3::new(2.0, 1.0, 1.0)).length() < 1e-12);
        s.set_angle(7.0, 5.0);
        assert!(s.yaw.abs() <= std::f64::consts::PI && s.pitch == MAX_PITCH);
        s.set_angle(f64::NAN, f64::NAN);
        assert!(
            s.yaw.is_finite() && s.pitch == MAX_PITCH,
            "non-finite angles are ignored"
        );
    }

    #[test]
    fn move_by_slides_characters_and_translates_others() {
        let world = floor();
        let scene = CollisionScene::world_only(&world);
        let mut scratch = QueryScratch::default();
        let mut s = character(DVec3::new(0.0, 0.91, 0.0));
        s.move_by(Movement::Forward, 2.0, &scene, &mut scratch);
        assert!(
            (s.position() - DVec3::new(0.0, 0.91, 2.0)).length() < 1e-6,
            "{:?}",
            s.position()
        );
        s.move_by(Movement::WorldAxis(1), -5.0, &scene, &mut scratch);
        assert!(
            s.position().y > 0.9,
            "stopped by the floor: {:?}",
            s.position()
        );
        let mut t = PhysicsSocket::new(Body::Trigger {
            centre: DVec3::ZERO,
            half_extents: DVec3::ONE,
            inside: Vec::new(),
        });
        t.move_by(Movement::StrafeRight, 3.0, &scene, &mut scratch);
        assert_eq!(t.position(), DVec3::new(3.0, 0.0, 0.0));
    }

    #[test]
    fn rays_tris_and_actions() {
        let s = character(DVec3::new(0.0, 1.0, 0.0));
        let t = s
            .cast_ray(&Ray::new(DVec3::new(0.0, 1.0, -5.0), DVec3::Z, 10.0))
            .unwrap();
        assert!((t - 4.6).abs() < 1e-9);
        let mover = PhysicsSocket::new(Body::Mover {
            shape: MoverShape::from_box(
                0,
                DVec3::new(-1.0, -0.2, -1.0),
                DVec3::new(1.0, 0.0, 1.0),
                DVec3::new(0.0, 3.0, 0.0),
            ),
        });
        let t = mover
            .cast_ray(&Ray::new(DVec3::new(0.0, 10.0, 0.0), -DVec3::Y, 20.0))
            .unwrap();
        assert!((t - 7.0).abs() < 1e-9);
        let mut tris = Vec::new();
        mover.get_tris(
            &Ellipsoid::new(DVec3::new(0.0, 3.5, 0.0), DVec3::splat(0.6)),
            &mut tris,
        );
        assert!(!tris.is_empty() && tris.iter().all(|t| t.max().y <= 3.0 + 1e-12));
        let mut c = character(DVec3::ZERO);
        c.action(PhysicsCommand::Impulse(DVec3::new(0.0, 5.0, 0.0)));
        c.action(PhysicsCommand::SetHorizontalVelocity(DVec3::new(
            1.0, 99.0, 2.0,
        )));
        assert_eq!(c.velocity(), DVec3::new(1.0, 5.0, 2.0));
        c.action(PhysicsCommand::Impulse(DVec3::splat(f64::NAN)));
        assert_eq!(
            c.velocity(),
            DVec3::new(1.0, 5.0, 2.0),
            "non-finite commands are ignored"
        );
    }
}
