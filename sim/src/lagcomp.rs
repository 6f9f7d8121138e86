//! Lag compensation for hitscan: the characters' hit volumes at the end of each recent tick, and
//! the ray test against them as they were at a past, possibly fractional, tick.
//!
//! A client sees the others where its interpolation shows them, some ticks in the past. Its
//! input frames say which tick that was; the world resolves the frame's hitscan shots against
//! the volumes recorded then (capped by `WorldConfig::max_unlag_ms`), so a player whose
//! crosshair was on a target hits it. Projectiles are not compensated. Deterministic, and part of
//! the saved state, so a replay resolves the same shots the same way.

use std::collections::VecDeque;

use engine_protocol::EntityId;
use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::logic::LogicSocket;
use crate::physics::triangle::Ray;
use crate::physics::volumes::{BoundingVolume, Ellipsoid};
use crate::physics_socket::Body;
use crate::scene::Scene;

/// A character's hit volume at the end of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HitVolume {
    pub id: EntityId,
    /// Ellipsoid centre (f32 is millimetre-exact within 10 km).
    pub centre: Vec3,
    pub radii: Vec3,
    pub alive: bool,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Recorded {
    tick: u64,
    /// By slot index, ascending.
    volumes: Vec<HitVolume>,
}

/// The ring of recent ticks' hit volumes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LagHistory {
    ticks: VecDeque<Recorded>,
    capacity: usize,
}

/// Where a rewound shot landed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewoundHit {
    pub target: EntityId,
    /// Distance along the ray.
    pub t: f64,
}

impl LagHistory {
    /// A ring keeping `capacity` ticks.
    pub fn new(capacity: usize) -> Self {
        Self {
            ticks: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Oldest and newest recorded ticks.
    pub fn span(&self) -> Option<(u64, u64)> {
        Some((self.ticks.front()?.tick, self.ticks.back()?.tick))
    }

    /// Records every character's volume at the end of `tick` (players and soldiers).
    pub fn record(&mut self, tick: u64, scene: &Scene) {
        if self.capacity == 0 {
            return;
        }
        let mut slot = if self.ticks.len() >= self.capacity {
            self.ticks.pop_front().unwrap_or_default()
        } else {
            Recorded::default()
        };
        slot.tick = tick;
        slot.volumes.clear();
        for e in scene.iter() {
            let alive = match &e.logic {
                Some(LogicSocket::Player(p)) => p.vitals.alive,
                Some(LogicSocket::Soldier(s)) => s.vitals.alive,
                _ => continue,
            };
            if let Some(Body::Character { config, state }) = e.physics.as_ref().map(|p| &p.body) {
                slot.volumes.push(HitVolume {
                    id: e.id,
                    centre: state.position.as_vec3(),
                    radii: config.radii.as_vec3(),
                    alive,
                });
            }
        }
        self.ticks.push_back(slot);
    }

    fn at(&self, tick: u64) -> Option<&Recorded> {
        let (first, _) = self.span()?;
        let i = tick.checked_sub(first)? as usize;
        self.ticks.get(i).filter(|r| r.tick == tick)
    }

    /// The nearest character the ray hits as they were at `time` (ticks, fractional: positions
    /// are interpolated between the two recorded ticks around it), skipping `ignore`, those not
    /// alive at both ticks, those `alive_now` rejects, and anything beyond `max_t`. `None` when
    /// nothing is hit or `time` is not recorded.
    pub fn cast(
        &self,
        time: f64,
        ray: &Ray,
        max_t: f64,
        ignore: EntityId,
        mut alive_now: impl FnMut(EntityId) -> bool,
    ) -> Option<RewoundHit> {
        if !time.is_finite() || time < 0.0 {
            return None;
        }
        let a = time.floor() as u64;
        let frac = time - a as f64;
        let from = self.at(a)?;
        let to = if frac > 0.0 { self.at(a + 1) } else { None };
        let mut best: Option<RewoundHit> = None;
        for v in &from.volumes {
            if v.id == ignore || !v.alive {
                continue;
            }
            let mut centre = v.centre.as_dvec3();
            if let Some(to) = to {
                let Ok(i) = to.volumes.binary_search_by_key(&v.id.index, |w| w.id.index) else {
                    continue;
                };
                let w = &to.volumes[i];
                if w.id != v.id || !w.alive {
                    continue;
                }
                let next = w.centre.as_dvec3();
                // A teleport between the two ticks is not a path: stay at the earlier spot.
                if next.distance(centre) < 3.0 {
                    centre = centre.lerp(next, frac);
                }
            }
            let reach = best.map_or(max_t, |b| b.t);
            let Some(h) = Ellipsoid::new(centre, v.radii.as_dvec3()).ray_intersection(ray) else {
                continue;
            };
            if h.t < reach && alive_now(v.id) {
                best = Some(RewoundHit {
                    target: v.id,
                    t: h.t,
                });
            }
        }
        best
    }
}

/// The rewind a shot gets: the view time clamped to `[now - max_ticks, now]`, and whether it is
/// a rewind at all (a view at or after `now` is resolved on the present).
pub fn rewind_time(view: f64, now: u64, max_ticks: f64) -> Option<f64> {
    if !view.is_finite() {
        return None;
    }
    let now = now as f64;
    let t = view.clamp(now - max_ticks.max(0.0), now);
    (t < now).then_some(t)
}
