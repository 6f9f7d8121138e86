//! Snapshot buffer and interpolation: per entity, the states of the recent frames that included
//! it; drawn at a render tick behind the server by the adaptive delay, interpolated between the
//! two samples around it (position and velocity linearly, rotation by slerp, a teleport snaps
//! instead of streaking), extrapolated along the velocity for a short while past the newest
//! sample, then held still and flagged `stale` so the renderer can show that data is missing.
//!
//! Deterministic: render ticks are passed in. Entities appear when their first sample exists
//! and leave when the render tick reaches their despawn tick.

use std::collections::{BTreeMap, VecDeque};

use engine_protocol::EntityId;
use engine_protocol::messages::{EntityKind, ModelKind};
use engine_protocol::snapshot::{EntityState, Frame};
use glam::{Quat, Vec3};

/// Samples kept per entity.
const MAX_SAMPLES: usize = 32;

/// Interpolation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InterpConfig {
    /// Longest extrapolation past the newest sample, in ticks; then the entity stops (stale).
    pub max_extrapolation_ticks: f64,
    /// Fastest plausible motion (m/s): a larger step between two samples is a teleport.
    pub max_speed: f32,
}

impl Default for InterpConfig {
    fn default() -> Self {
        Self {
            max_extrapolation_ticks: 6.0,
            max_speed: 40.0,
        }
    }
}

/// An entity as the renderer should draw it now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InterpolatedEntity {
    pub id: EntityId,
    pub kind: EntityKind,
    pub model: ModelKind,
    pub position: Vec3,
    pub rotation: Quat,
    pub velocity: Vec3,
    /// Animation index (`AnimationKind`) and the tick it started on.
    pub animation: u8,
    pub animation_start: u32,
    /// Past the newest sample (moving along its velocity).
    pub extrapolating: bool,
    /// Past the extrapolation limit: data is missing, the entity is held still.
    pub stale: bool,
}

#[derive(Debug, Clone)]
struct Track {
    kind: EntityKind,
    model: ModelKind,
    despawn_tick: Option<u32>,
    samples: VecDeque<(u32, EntityState)>,
}

/// All tracked entities.
#[derive(Debug, Clone, Default)]
pub struct Interpolator {
    pub config: InterpConfig,
    tick_rate: f64,
    tracks: BTreeMap<EntityId, Track>,
}

impl Interpolator {
    pub fn new(config: InterpConfig, tick_rate: u32) -> Self {
        Self {
            config,
            tick_rate: tick_rate.max(1) as f64,
            tracks: BTreeMap::new(),
        }
    }

    /// An entity became known.
    pub fn spawn(&mut self, id: EntityId, kind: EntityKind, model: ModelKind) {
        self.tracks.insert(
            id,
            Track {
                kind,
                model,
                despawn_tick: None,
                samples: VecDeque::new(),
            },
        );
    }

    /// The entity goes away once the render tick reaches `tick`.
    pub fn despawn(&mut self, id: EntityId, tick: u32) {
        if let Some(t) = self.tracks.get_mut(&id) {
            t.despawn_tick = Some(tick);
        }
    }

    pub fn contains(&self, id: EntityId) -> bool {
        self.tracks.contains_key(&id)
    }

    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// Adds a complete frame's states (every entity must be tracked; others are ignored).
    pub fn push_frame(&mut self, frame: &Frame) {
        for s in &frame.entities {
            let Some(t) = self.tracks.get_mut(&s.id) else {
                continue;
            };
            if t.samples
                .back()
                .is_some_and(|(tick, _)| *tick >= frame.tick)
            {
                continue;
            }
            t.samples.push_back((frame.tick, *s));
            if t.samples.len() > MAX_SAMPLES {
                t.samples.pop_front();
            }
        }
    }

    /// Forgets entities whose despawn tick the render tick has passed.
    pub fn retire(&mut self, render_tick: f64) {
        self.tracks
            .retain(|_, t| t.despawn_tick.is_none_or(|d| render_tick < d as f64));
    }

    /// The newest sample tick of an entity.
    pub fn newest_tick(&self, id: EntityId) -> Option<u32> {
        self.tracks.get(&id)?.samples.back().map(|s| s.0)
    }

    /// One entity at `render_tick`.
    pub fn sample(&self, id: EntityId, render_tick: f64) -> Option<InterpolatedEntity> {
        let t = self.tracks.get(&id)?;
        self.sample_track(id, t, render_tick)
    }

    /// Every drawable entity at `render_tick` into `out` (cleared first), in id order.
    pub fn sample_all(&self, render_tick: f64, out: &mut Vec<InterpolatedEntity>) {
        out.clear();
        out.extend(
            self.tracks
                .iter()
                .filter_map(|(&id, t)| self.sample_track(id, t, render_tick)),
        );
    }

    fn sample_track(&self, id: EntityId, t: &Track, rt: f64) -> Option<InterpolatedEntity> {
        if t.despawn_tick.is_some_and(|d| rt >= d as f64) {
            return None;
        }
        let (first_tick, first) = *t.samples.front()?;
        let (last_tick, last) = *t.samples.back()?;
        let out =
            |s: &EntityState, position: Vec3, rotation: Quat, velocity: Vec3| InterpolatedEntity {
                id,
                kind: t.kind,
                model: t.model,
                position,
                rotation,
                velocity,
                animation: s.animation,
                animation_start: s.animation_start,
                extrapolating: false,
                stale: false,
            };
        if rt <= first_tick as f64 {
            return Some(out(&first, first.position, first.rotation, first.velocity));
        }
        if rt >= last_tick as f64 {
            let ahead = rt - last_tick as f64;
            let limit = self.config.max_extrapolation_ticks;
            let dt = (ahead.min(limit) / self.tick_rate) as f32;
            let mut e = out(
                &last,
                last.position + last.velocity * dt,
                last.rotation,
                last.velocity,
            );
            e.extrapolating = ahead > 0.0;
            e.stale = ahead > limit;
            if e.stale {
                e.velocity = Vec3::ZERO;
            }
            return Some(e);
        }
        // Two samples around the render tick.
        let i = t.samples.partition_point(|(tick, _)| (*tick as f64) <= rt);
        let (ta, a) = t.samples[i - 1];
        let (tb, b) = t.samples[i];
        let span = (tb - ta) as f64;
        let f = ((rt - ta as f64) / span) as f32;
        let max_step = self.config.max_speed * (span / self.tick_rate) as f32 + 1.0;
        if a.position.distance(b.position) > max_step {
            // A teleport (respawn): no streak across the map.
            return Some(out(&a, a.position, a.rotation, a.velocity));
        }
        let s = if f < 0.5 { &a } else { &b };
        Some(out(
            s,
            a.position.lerp(b.position, f),
            a.rotation.slerp(b.rotation, f),
            a.velocity.lerp(b.velocity, f),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(id: EntityId, x: f32, vx: f32) -> EntityState {
        EntityState {
            id,
            position: Vec3::new(x, 0.0, 0.0),
            rotation: Quat::IDENTITY,
            velocity: Vec3::new(vx, 0.0, 0.0),
            animation: 0,
            animation_start: 0,
        }
    }

    fn frame(tick: u32, states: Vec<EntityState>) -> Frame {
        Frame {
            tick,
            entities: states,
        }
    }

    #[test]
    fn interpolates_extrapolates_then_goes_stale() {
        let id = EntityId::new(1, 0);
        let mut it = Interpolator::new(InterpConfig::default(), 60);
        it.spawn(id, EntityKind::Player, ModelKind::Player);
        assert!(
            it.sample(id, 0.0).is_none(),
            "no sample yet: nothing to draw"
        );
        // 6 m/s along x: 0.1 m per tick; frames every 2 ticks.
        for k in 0..5u32 {
            let tick = 10 + 2 * k;
            it.push_frame(&frame(tick, vec![state(id, 0.1 * (tick - 10) as f32, 6.0)]));
        }
        let e = it.sample(id, 13.0).unwrap();
        assert!((e.position.x - 0.3).abs() < 1e-5, "{e:?}");
        assert!(!e.extrapolating && !e.stale);
        // Newest sample tick 18 at x 0.8: 3 ticks later → 1.1, extrapolating.
        let e = it.sample(id, 21.0).unwrap();
        assert!((e.position.x - 1.1).abs() < 1e-5 && e.extrapolating && !e.stale);
        // 20 ticks later: held at the limit (6 ticks = 0.6 m) and stale.
        let e = it.sample(id, 38.0).unwrap();
        assert!((e.position.x - 1.4).abs() < 1e-5 && e.stale, "{e:?}");
        assert_eq!(e.velocity, Vec3::ZERO);
    }

    #[test]
    fn teleports_snap_and_despawns_wait_for_their_tick() {
        let id = EntityId::new(2, 0);
        let mut it = Interpolator::new(InterpConfig::default(), 60);
        it.spawn(id, EntityKind::Soldier, ModelKind::Soldier);
        it.push_frame(&frame(10, vec![state(id, 0.0, 0.0)]));
        it.push_frame(&frame(12, vec![state(id, 100.0, 0.0)]));
        assert_eq!(it.sample(id, 11.5).unwrap().position.x, 0.0);
        assert_eq!(it.sample(id, 12.0).unwrap().position.x, 100.0);
        it.despawn(id, 14);
        assert!(it.sample(id, 13.9).is_some());
        assert!(it.sample(id, 14.0).is_none());
        it.retire(14.5);
        assert!(!it.contains(id));
    }
}
