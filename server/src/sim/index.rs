//! A spatial index of the characters (players and soldiers) for the logic: who is near a point,
//! who can a ray reach. Rebuilt from the scene before each phase that asks, so gameplay queries
//! cost what is near, not the number of entities.

use engine_protocol::EntityId;
use glam::DVec3;

use super::physics::broadphase::Broadphase;
use super::physics_socket::Body;
use super::scene::{EntityType, Scene};

#[derive(Debug, Clone, Default)]
pub struct CharacterIndex {
    grid: Broadphase,
    ids: Vec<EntityId>,
    spheres: Vec<(DVec3, f64)>,
    hits: Vec<u32>,
}

impl CharacterIndex {
    /// Indexes every player and soldier by its bounding sphere.
    pub fn rebuild(&mut self, scene: &Scene) {
        self.ids.clear();
        self.spheres.clear();
        for e in scene.iter() {
            if !matches!(e.kind, EntityType::Player | EntityType::Soldier) {
                continue;
            }
            if let Some(Body::Character { config, state }) = e.physics.as_ref().map(|p| &p.body) {
                self.ids.push(e.id);
                self.spheres
                    .push((state.position, config.radii.max_element()));
            }
        }
        self.grid.build(&self.spheres, 4.0);
    }

    /// Characters whose bounding sphere reaches within `radius` of `centre`, in id order.
    pub fn within(&mut self, centre: DVec3, radius: f64, out: &mut Vec<EntityId>) {
        out.clear();
        self.grid.query_sphere(centre, radius, &mut self.hits);
        out.extend(self.hits.iter().map(|&i| self.ids[i as usize]));
        out.sort_unstable();
    }

    /// Characters whose bounding sphere the segment `origin + t·dir`, `t ∈ [0, length]` (`dir`
    /// unit) may touch, in id order: the segment is covered by overlapping query spheres.
    pub fn along_ray(&mut self, origin: DVec3, dir: DVec3, length: f64, out: &mut Vec<EntityId>) {
        out.clear();
        if !(origin.is_finite() && dir.is_finite() && length.is_finite()) {
            return;
        }
        const STEP: f64 = 4.0;
        let max_r = self.spheres.iter().map(|s| s.1).fold(0.0f64, f64::max);
        // A sphere of radius √2·STEP/2 around each segment midpoint covers a cylinder of radius
        // STEP/2 around the segment, grown by the largest body radius.
        let r = STEP * 0.5 * std::f64::consts::SQRT_2 + max_r;
        let steps = (length / STEP).ceil().max(1.0) as usize;
        for k in 0..steps {
            let t = ((k as f64 + 0.5) * STEP).min(length);
            self.grid.query_sphere(origin + dir * t, r, &mut self.hits);
            out.extend(self.hits.iter().map(|&i| self.ids[i as usize]));
        }
        out.sort_unstable();
        out.dedup();
    }
}
