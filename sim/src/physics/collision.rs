//! The collision result shared by every bounding volume and the character controller.
//!
//! Owns `CollisionResult` (the thesis's fields: occurred, normal, contact point, old position,
//! velocity, t, crushed, bounded per axis, ground grip, on edge). Plain data, no behaviour beyond
//! recording the earliest contact.

use glam::DVec3;

use super::sweep_sphere_triangle::Feature;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionResult {
    /// A contact happened during the queried motion.
    pub occurred: bool,
    /// World-space unit normal at the contact, pointing from the obstacle toward the mover.
    pub normal: DVec3,
    /// World-space contact point.
    pub point: DVec3,
    /// Where the mover was before the motion.
    pub old_position: DVec3,
    /// The motion that was tested (world displacement).
    pub velocity: DVec3,
    /// Fraction of the motion completed before contact, in `[0, 1]`.
    pub t: f64,
    /// Squeezed between obstacles (a mover could not carry or push it).
    pub crushed: bool,
    /// Motion along each world axis was stopped by a contact.
    pub bounded: [bool; 3],
    /// Standing on walkable ground (slope within the limit).
    pub ground_grip: bool,
    /// Supported by an edge or vertex under the body rather than by a face.
    pub on_edge: bool,
    /// Which triangle feature was touched, when the obstacle is a mesh.
    pub feature: Option<Feature>,
    /// Index of the touched triangle in the list or octree that was queried.
    pub triangle: Option<u32>,
    /// The mover started the motion overlapping the obstacle by this much (e-space units for
    /// ellipsoids, metres for boxes); 0 when it did not.
    pub depth: f64,
}

impl CollisionResult {
    /// A result for a motion that has not hit anything yet.
    pub fn new(old_position: DVec3, velocity: DVec3) -> Self {
        Self {
            occurred: false,
            normal: DVec3::ZERO,
            point: DVec3::ZERO,
            old_position,
            velocity,
            t: 1.0,
            crushed: false,
            bounded: [false; 3],
            ground_grip: false,
            on_edge: false,
            feature: None,
            triangle: None,
            depth: 0.0,
        }
    }

    /// Where the mover is at the contact (or at the end of the motion if nothing was hit).
    pub fn position(&self) -> DVec3 {
        self.old_position + self.velocity * self.t
    }
}
