//! Character movement: collide-and-slide of an ellipsoid with ground grip, edge support, creases
//! and a separation skin.
//!
//! Owns `move_character` (one tick: gravity, up to `max_slides` slide iterations, then a ground
//! pass that snaps to walkable ground within `snap_distance`) and `CharacterState`. Velocity in,
//! position and clipped velocity out; what the character *wants* to do (accelerate, jump) is the
//! logic socket's business. Invariants: the ellipsoid never ends a move closer than the skin to a
//! surface it touched, the outgoing velocity is never faster than the incoming one, and
//! non-finite input is rejected before any query.

use glam::DVec3;
use thiserror::Error;

use super::collision::CollisionResult;
use super::collision_scene::{CollisionScene, Contact, Obstacle, QueryScratch};
use super::sweep_sphere_triangle::Feature;

/// Tunables of the character controller.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CharacterConfig {
    /// Ellipsoid radii (metres); the standard player is 0.4 × 0.9 × 0.4.
    pub radii: DVec3,
    /// Steepest walkable face, degrees from horizontal.
    pub max_slope_deg: f64,
    /// Smallest e-space normal `y` at which an edge or vertex under the body carries it
    /// ("on edge"); 0.5 lets the rounded bottom roll over steps up to ~0.45 m for a 0.9 m radius.
    pub edge_support: f64,
    /// Separation kept along the contact normal, in e-space units.
    pub skin: f64,
    /// How far the ground pass reaches down to keep grip (walking down ramps and steps).
    pub snap_distance: f64,
    /// Slide iterations per move.
    pub max_slides: usize,
}

impl Default for CharacterConfig {
    fn default() -> Self {
        Self {
            radii: DVec3::new(0.4, 0.9, 0.4),
            max_slope_deg: 45.0,
            edge_support: 0.5,
            skin: 1e-3,
            snap_distance: 0.3,
            max_slides: 3,
        }
    }
}

impl CharacterConfig {
    /// Height of the ellipsoid's centre over the feet of a body standing on flat ground (its
    /// half height, the skin and a millimetre), for placing bodies by their feet.
    pub fn centre_above_feet(&self) -> f64 {
        self.radii.y * (1.0 + self.skin) + 1e-3
    }

    fn min_ground_y(&self) -> f64 {
        self.max_slope_deg.to_radians().cos() - 1e-9
    }

    /// Does this contact carry the body? Returns `(supports, on_edge)`.
    pub fn supports(&self, c: &Contact) -> (bool, bool) {
        if c.hit.normal.y >= self.min_ground_y() {
            return (true, false);
        }
        let edge = c.hit.feature != Feature::Face && c.hit.normal_e.y >= self.edge_support;
        (edge, edge)
    }
}

/// The moving state of one character.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CharacterState {
    /// Ellipsoid centre, world space.
    pub position: DVec3,
    /// Metres per second.
    pub velocity: DVec3,
    pub grounded: bool,
    pub ground_normal: DVec3,
    /// What the character stands on (a mover id tells a platform who its riders are).
    pub ground: Option<Obstacle>,
}

impl CharacterState {
    pub fn new(position: DVec3) -> Self {
        Self {
            position,
            velocity: DVec3::ZERO,
            grounded: false,
            ground_normal: DVec3::Y,
            ground: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum MoveError {
    #[error("character state is not finite (position {position:?}, velocity {velocity:?})")]
    NonFiniteState { position: DVec3, velocity: DVec3 },
    #[error("time step must be positive and finite, got {0}")]
    BadTimeStep(f64),
}

/// What one move did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveReport {
    /// Summary of the move's contacts: `occurred` if anything was touched; `normal` and `point` of
    /// the last contact; ground grip / on edge of the final state; `bounded` per world axis.
    pub result: CollisionResult,
    /// Velocity after gravity, before the slide clipped it.
    pub velocity_in: DVec3,
    /// Slide contacts (excluding the ground pass).
    pub contacts: u32,
    /// Times the body started a sweep overlapping something and was pushed out.
    pub depenetrations: u32,
}

/// Contact planes met during one slide (up to two per contact), at most eight.
#[derive(Debug, Default, Clone, Copy)]
struct Planes {
    n: [DVec3; 8],
    len: usize,
}

impl Planes {
    fn push(&mut self, n: DVec3) {
        if self.len < self.n.len() {
            self.n[self.len] = n;
            self.len += 1;
        }
    }

    fn as_slice(&self) -> &[DVec3] {
        &self.n[..self.len]
    }
}

/// Removes from `v` the components that go into any plane: the first single-plane projection
/// that respects every plane, else the first crease (intersection line of two planes) that does,
/// else nothing (a corner of three planes stops the motion).
fn clip_to_planes(v: DVec3, planes: &[DVec3]) -> DVec3 {
    const EPS: f64 = -1e-12;
    let fits = |out: DVec3| {
        planes
            .iter()
            .all(|&n| out.dot(n) >= EPS * (1.0 + out.length()))
    };
    if fits(v) {
        return v;
    }
    for &n in planes {
        let d = v.dot(n);
        let out = if d < 0.0 { v - n * d } else { v };
        if fits(out) {
            return out;
        }
    }
    for (i, &a) in planes.iter().enumerate() {
        for &b in &planes[i + 1..] {
            let dir = a.cross(b);
            let len = dir.length();
            if len < 1e-9 {
                continue;
            }
            let dir = dir / len;
            let out = dir * dir.dot(v);
            if fits(out) {
                return out;
            }
        }
    }
    DVec3::ZERO
}

/// One tick of character movement. `gravity` is the downward acceleration (m/s²).
pub fn move_character(
    scene: &CollisionScene<'_>,
    cfg: &CharacterConfig,
    state: &mut CharacterState,
    dt: f64,
    gravity: f64,
    scratch: &mut QueryScratch,
) -> Result<MoveReport, MoveError> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(MoveError::BadTimeStep(dt));
    }
    if !(state.position.is_finite() && state.velocity.is_finite()) {
        return Err(MoveError::NonFiniteState {
            position: state.position,
            velocity: state.velocity,
        });
    }
    let was_grounded = state.grounded;
    let mut velocity = state.velocity;
    // Vertical displacement uses the mean of the old and new vertical velocity: exact for constant
    // gravity, so free fall does not depend on the step size.
    let mean_vy = if was_grounded && velocity.y <= 0.0 {
        velocity.y = 0.0;
        0.0
    } else {
        let vy0 = velocity.y;
        velocity.y -= gravity * dt;
        0.5 * (vy0 + velocity.y)
    };
    let velocity_in = velocity;
    let start = state.position;
    let mut report = MoveReport {
        result: CollisionResult::new(start, DVec3::new(velocity.x, mean_vy, velocity.z) * dt),
        velocity_in,
        contacts: 0,
        depenetrations: 0,
    };

    // Every query of this move stays within reach of the start: gather the triangles once.
    // Sideways and up a move reaches its travel; the ground pass also reaches the snap
    // distance down (a query outside the box walks the octree itself, with the same result).
    let travel = velocity.length() * dt + 0.05;
    let reach = cfg.radii * (1.0 + 4.0 * cfg.skin) + DVec3::splat(travel);
    let below = DVec3::new(0.0, cfg.snap_distance.max(0.0), 0.0);
    scratch.prefetch(scene.world, start - reach - below, start + reach);

    // Slide.
    let mut pos = start;
    let original = DVec3::new(velocity.x, mean_vy, velocity.z) * dt;
    let mut remaining = original;
    let mut planes = Planes::default();
    let mut vel_planes = Planes::default();
    let mut support: Option<(Contact, bool)> = None;
    let mut iterations = 0;
    let mut pushes = 0;
    while iterations < cfg.max_slides && remaining.length_squared() > 1e-20 {
        let Some(contact) = scene.sweep(pos, cfg.radii, remaining, scratch) else {
            pos += remaining;
            break;
        };
        let hit = contact.hit;
        if hit.embedded {
            if pushes >= 4 {
                break;
            }
            if !scene.depenetrate(&mut pos, cfg.radii, cfg.skin, scratch) {
                // Overlapping a body rather than the world: step out along its normal.
                step_out_of_body(scene, &mut pos, cfg, hit.normal_e, hit.depth, scratch);
            }
            pushes += 1;
            report.depenetrations += 1;
            continue;
        }
        iterations += 1;
        report.contacts += 1;
        // Keep the skin along the contact normal, but never push toward a surface already
        // touched in this move (in a wedge that would drive the body into the other face).
        let skin_push = clip_to_planes(cfg.radii * hit.normal_e * cfg.skin, planes.as_slice());
        pos += remaining * hit.t + skin_push;
        remaining *= 1.0 - hit.t;
        let (supports, on_edge) = cfg.supports(&contact);
        let n = hit.normal;
        let horizontal = DVec3::new(n.x, 0.0, n.z).normalize_or_zero();
        if supports {
            // Ground: the displacement follows it, the velocity keeps no trace of it.
            support = Some((contact, on_edge));
            planes.push(n);
        } else if n.y > 0.0 && horizontal != DVec3::ZERO {
            // A face too steep to stand on acts as a wall that can still be slid down: motion
            // may follow it downward but never gains height from it (no launching or climbing
            // by running into steep slopes).
            planes.push(n);
            planes.push(horizontal);
            vel_planes.push(n);
            vel_planes.push(horizontal);
        } else if n.y < 0.0 && (was_grounded || support.is_some()) && horizontal != DVec3::ZERO {
            // An overhang must not push a grounded body into the ground.
            planes.push(horizontal);
            vel_planes.push(horizontal);
        } else {
            planes.push(n);
            vel_planes.push(n);
        }
        for axis in 0..3 {
            if hit.normal[axis].abs() > 0.5 {
                report.result.bounded[axis] = true;
            }
        }
        report.result.occurred = true;
        report.result.normal = hit.normal;
        report.result.point = pos + hit.point;
        report.result.feature = Some(hit.feature);
        report.result.triangle = match contact.obstacle {
            Obstacle::World(t) => Some(t),
            _ => None,
        };
        remaining = clip_to_planes(remaining, planes.as_slice());
        if remaining.dot(original) <= 0.0 {
            remaining = DVec3::ZERO;
        }
    }
    velocity = clip_to_planes(velocity, vel_planes.as_slice());

    // Ground pass.
    let rising = velocity_in.y > 0.0;
    // Run it whenever the body is (or just became) supported, not only when the slide lost the
    // ground: rolling over a step edge overshoots the tread slightly, and settling in the same
    // tick keeps the height monotonic.
    let mut ground = support;
    if (was_grounded || support.is_some()) && !rising {
        let down = DVec3::new(0.0, -cfg.snap_distance, 0.0);
        if let Some(c) = scene.sweep(pos, cfg.radii, down, scratch) {
            let (supports, on_edge) = cfg.supports(&c);
            if c.hit.embedded {
                if !scene.depenetrate(&mut pos, cfg.radii, cfg.skin, scratch) {
                    step_out_of_body(scene, &mut pos, cfg, c.hit.normal_e, c.hit.depth, scratch);
                }
                report.depenetrations += 1;
                if supports {
                    ground = Some((c, on_edge));
                }
            } else if supports {
                pos += down * c.hit.t + cfg.radii * c.hit.normal_e * cfg.skin;
                ground = Some((c, on_edge));
            }
        }
    }
    // Settle: after several contacts the skin pushes may have left the body closer than the skin
    // to something; restore it from every surface at once.
    if report.contacts > 1 && scene.depenetrate(&mut pos, cfg.radii, cfg.skin, scratch) {
        report.depenetrations += 1;
    }
    match ground {
        Some((c, on_edge)) => {
            state.grounded = true;
            state.ground_normal = c.hit.normal;
            state.ground = Some(c.obstacle);
            // On the ground, vertical speed only survives if it was a jump: sliding up an edge
            // or a ramp must not launch the body off the top.
            if velocity.y < 0.0 || !rising {
                velocity.y = 0.0;
            }
            report.result.ground_grip = !on_edge;
            report.result.on_edge = on_edge;
        }
        None => {
            state.grounded = false;
            state.ground = None;
        }
    }
    scratch.forget();
    state.position = pos;
    state.velocity = velocity;
    report.result.t = 1.0;
    report.result.velocity = pos - start;
    Ok(report)
}

/// Steps out of an overlapping body along the contact normal (e-space `normal_e`, `depth`), as a
/// move swept against the world and the movers: a crowd pressing on a body must never push it
/// into a wall. Stops at the first static contact, keeping the skin.
fn step_out_of_body(
    scene: &CollisionScene<'_>,
    pos: &mut DVec3,
    cfg: &CharacterConfig,
    normal_e: DVec3,
    depth: f64,
    scratch: &mut QueryScratch,
) {
    let push = cfg.radii * normal_e * (depth + cfg.skin);
    let solid = CollisionScene {
        bodies: &[],
        ..*scene
    };
    match solid.sweep(*pos, cfg.radii, push, scratch) {
        None => *pos += push,
        Some(c) if !c.hit.embedded => {
            *pos += push * c.hit.t + cfg.radii * c.hit.normal_e * cfg.skin;
        }
        Some(_) => {
            solid.depenetrate(pos, cfg.radii, cfg.skin, scratch);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_single_plane_projects() {
        let v = DVec3::new(1.0, 0.0, -1.0);
        let out = clip_to_planes(v, &[DVec3::Z]);
        assert!((out - DVec3::X).length() < 1e-12);
    }

    #[test]
    fn clip_crease_keeps_the_crease_direction() {
        // Acute 30° corner: two walls whose normals point into the wedge opening.
        let a = DVec3::new(
            -(75f64.to_radians().cos()),
            0.0,
            -(75f64.to_radians().sin()),
        );
        let b = DVec3::new(75f64.to_radians().cos(), 0.0, -(75f64.to_radians().sin()));
        let v = DVec3::new(0.2, -0.5, 1.0);
        let out = clip_to_planes(v, &[a, b]);
        assert!(out.x.abs() < 1e-12 && out.z.abs() < 1e-12, "{out:?}");
        assert!(out.length() <= v.length());
    }

    #[test]
    fn clip_three_planes_stops() {
        let out = clip_to_planes(
            DVec3::new(1.0, -1.0, 1.0),
            &[-DVec3::X, DVec3::Y, -DVec3::Z],
        );
        assert_eq!(out, DVec3::ZERO);
    }
}
