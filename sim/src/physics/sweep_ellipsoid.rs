//! Swept ellipsoid against a set of triangles: the e-space transform around the unit-sphere sweep.
//!
//! Owns `sweep_ellipsoid_triangles`, the one place that maps world triangles into the space of an
//! axis-aligned ellipsoid (relative to its centre, divided by its radii) and keeps the earliest
//! contact. Triangles are given relative to the ellipsoid centre so precision does not depend on
//! the distance from the world origin.

use glam::DVec3;

use super::sweep_sphere_triangle::{Feature, sweep_unit_sphere_triangle};

/// Earliest contact of a swept ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidHit {
    /// Fraction of the displacement travelled before contact.
    pub t: f64,
    /// Contact point relative to the ellipsoid's start centre (world units).
    pub point: DVec3,
    /// Unit normal in e-space (from the contact toward the sphere centre).
    pub normal_e: DVec3,
    /// Unit normal in world space: the ellipsoid surface normal at the contact.
    pub normal: DVec3,
    pub feature: Feature,
    /// Overlapping at the start; `depth` is the e-space overlap.
    pub embedded: bool,
    pub depth: f64,
    /// Caller's index of the triangle.
    pub triangle: u32,
}

/// World normal of the plane whose e-space normal is `n_e`, for radii `r`.
#[inline]
pub fn world_normal(n_e: DVec3, radii: DVec3) -> DVec3 {
    (n_e / radii).normalize()
}

/// Sweeps the ellipsoid with `radii` by `disp` (world) against `tris`, each `(index, [a, b, c])`
/// with vertices relative to the ellipsoid centre. Returns the earliest contact; among triangles
/// the sphere already overlaps, the deepest one. Ties keep the lowest index (deterministic).
pub fn sweep_ellipsoid_triangles(
    radii: DVec3,
    disp: DVec3,
    tris: impl IntoIterator<Item = (u32, [DVec3; 3])>,
) -> Option<EllipsoidHit> {
    let inv_r = DVec3::ONE / radii;
    let vel = disp * inv_r;
    let swept_min = vel.min(DVec3::ZERO) - DVec3::ONE;
    let swept_max = vel.max(DVec3::ZERO) + DVec3::ONE;
    let mut best: Option<(u32, super::sweep_sphere_triangle::SphereHit)> = None;
    let mut t_best = 1.0;
    for (index, [a, b, c]) in tris {
        let (a, b, c) = (a * inv_r, b * inv_r, c * inv_r);
        let (tmin, tmax) = (a.min(b).min(c), a.max(b).max(c));
        if tmin.cmpgt(swept_max).any() || tmax.cmplt(swept_min).any() {
            continue;
        }
        let Some(hit) = sweep_unit_sphere_triangle(a, b, c, vel, t_best) else {
            continue;
        };
        let better = match &best {
            None => true,
            Some((bi, b)) => {
                if hit.embedded || b.embedded {
                    hit.embedded
                        && (!b.embedded
                            || hit.depth > b.depth
                            || (hit.depth == b.depth && index < *bi))
                } else {
                    hit.t < b.t || (hit.t == b.t && index < *bi)
                }
            }
        };
        if better {
            t_best = hit.t;
            best = Some((index, hit));
        }
    }
    best.map(|(triangle, h)| EllipsoidHit {
        t: h.t,
        point: h.point * radii,
        normal_e: h.normal,
        normal: world_normal(h.normal, radii),
        feature: h.feature,
        embedded: h.embedded,
        depth: h.depth,
        triangle,
    })
}

/// Ellipsoid-space distance from the ellipsoid centre to a triangle (vertices relative to the
/// centre): 1 means touching, below 1 overlapping.
pub fn ellipsoid_distance(radii: DVec3, [a, b, c]: [DVec3; 3]) -> f64 {
    let inv_r = DVec3::ONE / radii;
    super::triangle::closest_point_on_triangle(DVec3::ZERO, a * inv_r, b * inv_r, c * inv_r)
        .length()
}
