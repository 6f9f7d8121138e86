//! Soldier AI: patrols its waypoints; notices a player only with line of sight (a ray through the
//! physics octree, so walls block it) within its sight range and field of view; turns toward the
//! target at a limited rate and fires with a cooldown and spread once facing it; takes damage,
//! dies and respawns at its spawn point.

use engine_protocol::EntityId;
use engine_protocol::messages::{AnimationKind, EntityKind, ModelKind};
use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::{
    Behaviour, Descriptor, Effect, LocalContext, LogicContext, LogicSocket, Query, Senses, Value,
    Vitals,
};
use crate::command::Command;
use crate::physics_socket::PhysicsCommand;
use crate::physics_socket::PhysicsSocket;

/// A candidate target: distance bits (non-negative floats order like their bits), id, eye.
type Candidate = std::cmp::Reverse<(u64, EntityId, [u64; 3])>;

thread_local! {
    /// A looking thread's candidate list, kept between looks so sight does not allocate it.
    static NEAR: std::cell::RefCell<Vec<Candidate>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Ticks between full look-arounds (10 Hz at 60 Hz).
pub const THINK_TICKS: u64 = 6;

/// What a soldier sees in a tick: the player it targets and the eye it aims at.
pub type Sight = Option<(EntityId, DVec3)>;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SoldierLogic {
    pub vitals: Vitals,
    /// Feet positions to walk between, in a loop.
    pub waypoints: Vec<DVec3>,
    pub next_waypoint: usize,
    /// Feet position and heading to respawn at.
    pub spawn: DVec3,
    pub spawn_yaw: f64,
    pub target: Option<EntityId>,
    pub weapon: Option<EntityId>,
    pub walk_speed: f64,
    pub sight_range: f64,
    /// Cosine of half the field of view in which a player is noticed.
    pub fov_cos: f64,
    /// Radians per second.
    pub turn_rate: f64,
    /// Fires once facing the target within this angle (radians).
    pub aim_tolerance: f64,
    /// Spread cone half-angle (radians) added to each shot.
    pub spread: f64,
}

impl SoldierLogic {
    pub fn new(
        spawn: DVec3,
        spawn_yaw: f64,
        waypoints: Vec<DVec3>,
        respawn_delay_ticks: u64,
    ) -> Self {
        Self {
            vitals: Vitals::new(60.0, respawn_delay_ticks),
            waypoints,
            next_waypoint: 0,
            spawn,
            spawn_yaw,
            target: None,
            weapon: None,
            walk_speed: 2.5,
            sight_range: 30.0,
            fov_cos: (70f64).to_radians().cos(),
            turn_rate: 4.0,
            aim_tolerance: 5f64.to_radians(),
            spread: 2f64.to_radians(),
        }
    }

    /// What the soldier `me`, whose body is `phys`, sees this tick: a full look-around every
    /// few ticks (staggered per soldier), in between only the current target re-checked. Reads
    /// only, so the world looks for every soldier at once before the logic runs.
    pub fn look(
        &self,
        me: EntityId,
        tick: u64,
        phys: &PhysicsSocket,
        senses: &Senses<'_>,
    ) -> Sight {
        let eye = phys.position() + DVec3::new(0.0, 0.7, 0.0);
        if (tick + me.index as u64).is_multiple_of(THINK_TICKS) {
            self.find_target(eye, phys.look_direction(), senses)
        } else {
            self.recheck_target(eye, senses)
        }
    }

    /// The nearest living player within range, inside the field of view and in line of sight
    /// (candidates come from the character index, nearest first; rays only until one is seen).
    fn find_target(&self, eye: DVec3, look: DVec3, ctx: &Senses<'_>) -> Sight {
        NEAR.with_borrow_mut(|near| self.nearest_in_sight(eye, look, ctx, near))
    }

    fn nearest_in_sight(
        &self,
        eye: DVec3,
        look: DVec3,
        ctx: &Senses<'_>,
        near: &mut Vec<Candidate>,
    ) -> Sight {
        // Range and field of view from where the index has each character (it holds every
        // character where it is in the logic phase: rebuilt after the bodies last moved), so
        // only the candidates popped are looked up in the scene.
        near.clear();
        ctx.characters
            .for_each_within(eye, self.sight_range, |id, centre| {
                let their_eye = centre + DVec3::new(0.0, 0.7, 0.0);
                let to = their_eye - eye;
                let dist = to.length();
                if dist > self.sight_range || dist < 1e-6 {
                    return;
                }
                let seen_before = self.target == Some(id);
                if !seen_before && (to / dist).dot(look) < self.fov_cos {
                    return;
                }
                near.push(std::cmp::Reverse((
                    dist.to_bits(),
                    id,
                    their_eye.to_array().map(f64::to_bits),
                )));
            });
        // Nearest first, lazily: a heap costs O(n) to build and the first candidate in sight is
        // usually among the first few popped. Soldiers and the dead are passed over.
        let mut candidates = std::collections::BinaryHeap::from(std::mem::take(near));
        let mut seen = None;
        while let Some(std::cmp::Reverse((_, id, eye_bits))) = candidates.pop() {
            match ctx.scene.logic(id) {
                Some(LogicSocket::Player(p)) if p.vitals.alive => {}
                _ => continue,
            }
            let their_eye = DVec3::from_array(eye_bits.map(f64::from_bits));
            if ctx.line_of_sight(eye, their_eye) {
                seen = Some((id, their_eye));
                break;
            }
        }
        *near = candidates.into_vec();
        seen
    }

    /// The current target, if still alive, in range and in sight.
    fn recheck_target(&self, eye: DVec3, ctx: &Senses<'_>) -> Sight {
        let id = self.target?;
        let Some(LogicSocket::Player(p)) = ctx.scene.logic(id) else {
            return None;
        };
        let their_eye = ctx.scene.physics(id)?.position() + DVec3::new(0.0, 0.7, 0.0);
        (p.vitals.alive
            && their_eye.distance(eye) <= self.sight_range
            && ctx.line_of_sight(eye, their_eye))
        .then_some((id, their_eye))
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap(a: f64) -> f64 {
    let t = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if t <= -std::f64::consts::PI {
        t + std::f64::consts::TAU
    } else {
        t
    }
}

fn orthonormal(n: DVec3) -> (DVec3, DVec3) {
    let helper = if n.y.abs() < 0.9 { DVec3::Y } else { DVec3::X };
    let u = n.cross(helper).normalize();
    (u, n.cross(u))
}

impl Behaviour for SoldierLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "soldier",
        replicated: Some(EntityKind::Soldier),
        model: Some(ModelKind::Soldier),
        character: true,
        updates: true,
        local: true,
        usable: false,
    };

    fn get_value(&self, q: Query, _index: usize) -> Value {
        self.vitals.get_value(q)
    }

    fn set_value(&mut self, q: Query, v: Value, _index: usize) -> bool {
        self.vitals.set_value(q, v)
    }

    fn action(&mut self, command: Command, ctx: &mut LogicContext<'_>) -> bool {
        match command {
            Command::Damage { amount, source } => {
                if self.vitals.take_damage(amount, source, ctx) {
                    self.target = None;
                } else if self.vitals.alive && self.target.is_none() {
                    // Being shot makes a soldier look for the shooter.
                    self.target = source;
                }
                true
            }
            Command::Kill { cause } => {
                if self.vitals.kill(cause, ctx) {
                    self.target = None;
                }
                true
            }
            Command::Respawn => {
                ctx.effects.push(Effect::Respawn { entity: ctx.me });
                true
            }
            _ => false,
        }
    }

    /// Its own sockets and what it saw this tick: the world looks for every living soldier
    /// with a body before the logic runs (a soldier it did not look for sees no one).
    fn update_local(&mut self, ctx: &mut LocalContext<'_>) {
        if self.vitals.dead_update(ctx) {
            return;
        }
        let Some(phys) = ctx.physics.as_deref() else {
            return;
        };
        let pos = phys.position();
        let eye = pos + DVec3::new(0.0, 0.7, 0.0);
        let yaw = phys.yaw;
        let found = match ctx.sensed.binary_search_by_key(&ctx.me, |s| s.0) {
            Ok(k) => ctx.sensed[k].1,
            Err(_) => None,
        };
        self.target = found.map(|f| f.0);
        let dt = ctx.dt;
        match found {
            Some((_, aim_at)) => {
                let to = aim_at - eye;
                let desired_yaw = to.x.atan2(to.z);
                let desired_pitch = (to.y / to.length()).asin();
                let diff = wrap(desired_yaw - yaw);
                let step = diff.clamp(-self.turn_rate * dt, self.turn_rate * dt);
                let new_yaw = yaw + step;
                let phys = ctx.physics.as_deref_mut().expect("checked above");
                phys.set_angle(new_yaw, desired_pitch);
                phys.action(PhysicsCommand::SetHorizontalVelocity(DVec3::ZERO));
                if (diff - step).abs() <= self.aim_tolerance
                    && let Some(weapon) = self.weapon
                {
                    // Spread: a random direction within the cone around the aim.
                    let aim = phys.look_direction();
                    let (u, v) = orthonormal(aim);
                    let a = ctx.rng.range(0.0, std::f64::consts::TAU);
                    let r = self.spread * ctx.rng.f64().sqrt();
                    let dir = (aim + (u * a.cos() + v * a.sin()) * r.tan()).normalize();
                    ctx.effects.push(Effect::Fire {
                        weapon,
                        shooter: ctx.me,
                        origin: eye,
                        direction: dir,
                        view: None,
                    });
                }
                if let Some(r) = ctx.render.as_deref_mut() {
                    r.play(AnimationKind::Fire, ctx.tick);
                }
            }
            None if !self.waypoints.is_empty() => {
                let goal = self.waypoints[self.next_waypoint % self.waypoints.len()];
                let to = DVec3::new(goal.x - pos.x, 0.0, goal.z - pos.z);
                if to.length() < 0.5 {
                    self.next_waypoint = (self.next_waypoint + 1) % self.waypoints.len();
                }
                let dir = to.normalize_or_zero();
                let phys = ctx.physics.as_deref_mut().expect("checked above");
                if dir != DVec3::ZERO {
                    let desired_yaw = dir.x.atan2(dir.z);
                    let diff = wrap(desired_yaw - yaw);
                    phys.set_angle(
                        yaw + diff.clamp(-self.turn_rate * dt, self.turn_rate * dt),
                        0.0,
                    );
                }
                phys.action(PhysicsCommand::SetHorizontalVelocity(dir * self.walk_speed));
                if let Some(r) = ctx.render.as_deref_mut() {
                    r.play(AnimationKind::Walk, ctx.tick);
                }
            }
            None => {
                if let Some(p) = ctx.physics.as_deref_mut() {
                    p.action(PhysicsCommand::SetHorizontalVelocity(DVec3::ZERO));
                }
            }
        }
    }
}
