//! Continuous collision of a unit sphere against one triangle, in ellipsoid space ("e-space").
//!
//! Owns the Fauerby (2003) sweep: plane first, then the three vertices and three edges, earliest
//! contact wins. Both faces collide (no back-face culling). The sphere starts at the origin, so
//! callers pass triangle vertices relative to the ellipsoid centre, divided by its radii: that
//! keeps full precision far from the world origin. Pure function, no allocation.

use glam::DVec3;

use super::triangle::closest_point_on_triangle;

/// Which part of the triangle was touched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feature {
    Face,
    Edge,
    Vertex,
}

/// First contact of the moving unit sphere with a triangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereHit {
    /// Fraction of the displacement travelled before contact, in `[0, 1]`.
    pub t: f64,
    /// Contact point on the triangle (e-space, relative to the sphere's start centre).
    pub point: DVec3,
    /// Unit normal from the contact point toward the sphere centre at contact (e-space).
    pub normal: DVec3,
    pub feature: Feature,
    /// The sphere already overlapped the triangle at `t = 0`; `depth` says by how much.
    pub embedded: bool,
    pub depth: f64,
}

/// Smallest root of `a t² + b t + c = 0` in `[0, max]`, numerically stable; `None` if there is none.
#[inline]
fn lowest_root(a: f64, b: f64, c: f64, max: f64) -> Option<f64> {
    if a.abs() < 1e-14 {
        return None;
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let q = -0.5 * (b + sq.copysign(b));
    let (mut r1, mut r2) = (q / a, if q != 0.0 { c / q } else { q / a });
    if r1 > r2 {
        std::mem::swap(&mut r1, &mut r2);
    }
    if (0.0..=max).contains(&r1) {
        Some(r1)
    } else if (0.0..=max).contains(&r2) {
        Some(r2)
    } else {
        None
    }
}

/// Is `p` (assumed on the triangle's plane) inside triangle `a, e1 = b − a, e2 = c − a`?
#[inline]
fn inside(p: DVec3, a: DVec3, e1: DVec3, e2: DVec3) -> bool {
    let w = p - a;
    let d00 = e1.dot(e1);
    let d01 = e1.dot(e2);
    let d11 = e2.dot(e2);
    let d20 = w.dot(e1);
    let d21 = w.dot(e2);
    let denom = d00 * d11 - d01 * d01;
    let u = (d11 * d20 - d01 * d21) / denom;
    let v = (d00 * d21 - d01 * d20) / denom;
    u >= 0.0 && v >= 0.0 && u + v <= 1.0
}

/// Sweeps the unit sphere centred at the origin along `vel` against triangle `(a, b, c)` and
/// returns the earliest contact with `t ≤ t_max` (pass the best `t` found so far to prune).
///
/// If the sphere already overlaps the triangle, returns an `embedded` hit at `t = 0` whose normal
/// points out of the triangle toward the centre: the caller pushes the sphere out by `depth`.
#[inline]
pub fn sweep_unit_sphere_triangle(
    a: DVec3,
    b: DVec3,
    c: DVec3,
    vel: DVec3,
    t_max: f64,
) -> Option<SphereHit> {
    match sweep_unit_sphere_face(a, b, c, vel, t_max) {
        FaceSweep::Miss => None,
        FaceSweep::Hit(hit) => Some(hit),
        FaceSweep::Rim { .. } => sweep_unit_sphere_rim(a, b, c, vel, t_max),
    }
}

/// What the plane half of the sweep decided about one triangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaceSweep {
    /// No contact with `t ≤ t_max` is possible.
    Miss,
    /// The earliest contact: inside the face, or embedded at the start.
    Hit(SphereHit),
    /// Only a vertex or an edge can be touched, and not before `t = from` (the plane contact,
    /// which falls outside the triangle, or, when the sphere starts within the plane's reach,
    /// the travel to the triangle's nearest point): [`sweep_unit_sphere_rim`] finds it.
    Rim { from: f64 },
}

/// The plane half of [`sweep_unit_sphere_triangle`]: the face contact, the embedded test, and
/// otherwise when a vertex or edge contact could begin.
#[inline]
pub fn sweep_unit_sphere_face(a: DVec3, b: DVec3, c: DVec3, vel: DVec3, t_max: f64) -> FaceSweep {
    let e1 = b - a;
    let e2 = c - a;
    let n_raw = e1.cross(e2);
    let len2 = n_raw.length_squared();
    let scale2 = e1.length_squared().max(e2.length_squared());
    // The normal an embedded start is pushed along: the face's, or up for a degenerate one.
    let normal = if len2 > 1e-24 * scale2 * scale2 {
        let mut n = n_raw / len2.sqrt();
        let mut d0 = -n.dot(a);
        if d0 < 0.0 {
            n = -n;
            d0 = -d0;
        }
        if d0 >= 1.0 {
            // Separated from the plane: a contact needs the sphere to move toward it, and no
            // vertex or edge (all in the plane) can be touched before the plane itself.
            let nv = n.dot(vel);
            if nv >= 0.0 {
                return FaceSweep::Miss;
            }
            let t0 = (1.0 - d0) / nv;
            if t0 > t_max {
                return FaceSweep::Miss;
            }
            let p = vel * t0 - n;
            if inside(p, a, e1, e2) {
                return FaceSweep::Hit(SphereHit {
                    t: t0,
                    point: p,
                    normal: n,
                    feature: Feature::Face,
                    embedded: false,
                    depth: 0.0,
                });
            }
            // The plane is touched outside the triangle: its rim, if at all, later.
            return FaceSweep::Rim { from: t0 };
        }
        n
    } else {
        DVec3::Y
    };
    let q = closest_point_on_triangle(DVec3::ZERO, a, b, c);
    let dist2 = q.length_squared();
    if dist2 < 1.0 {
        return FaceSweep::Hit(embedded_hit(q, dist2, normal));
    }
    rim_after(dist2, vel, t_max)
}

/// A triangle `sqrt(dist2) ≥ 1` from the start centre: the centre travels at least
/// `sqrt(dist2) − 1` before touching it, so no contact comes before that fraction of `vel`
/// (less a hair for rounding).
#[inline]
fn rim_after(dist2: f64, vel: DVec3, t_max: f64) -> FaceSweep {
    let speed = vel.length();
    if speed <= 0.0 {
        return FaceSweep::Miss;
    }
    let from = (dist2.sqrt() - 1.0) / speed - 1e-12;
    if from > t_max {
        FaceSweep::Miss
    } else {
        FaceSweep::Rim {
            from: from.max(0.0),
        }
    }
}

/// The vertex and edge half of [`sweep_unit_sphere_triangle`], for a triangle whose face half
/// said [`FaceSweep::Rim`]: the earliest vertex or edge contact with `t ≤ t_max`.
#[inline]
pub fn sweep_unit_sphere_rim(
    a: DVec3,
    b: DVec3,
    c: DVec3,
    vel: DVec3,
    t_max: f64,
) -> Option<SphereHit> {
    let mut best: Option<(f64, DVec3, Feature)> = None;
    let mut t_best = t_max;
    let v2 = vel.length_squared();

    // Vertices: |t·v − p|² = 1.
    for p in [a, b, c] {
        if let Some(t) = lowest_root(v2, -2.0 * vel.dot(p), p.length_squared() - 1.0, t_best) {
            t_best = t;
            best = Some((t, p, Feature::Vertex));
        }
    }
    // Edges: distance from the centre line to the infinite edge line is 1, within the segment.
    for (p1, p2) in [(a, b), (b, c), (c, a)] {
        let edge = p2 - p1;
        let edge2 = edge.length_squared();
        if edge2 <= 0.0 {
            continue;
        }
        let edge_dot_v = edge.dot(vel);
        let edge_dot_p = edge.dot(p1);
        let qa = edge2 * -v2 + edge_dot_v * edge_dot_v;
        let qb = edge2 * (2.0 * vel.dot(p1)) - 2.0 * edge_dot_v * edge_dot_p;
        let qc = edge2 * (1.0 - p1.length_squared()) + edge_dot_p * edge_dot_p;
        // Vertices were tried first, so an "exit" root of a line the sphere already straddles
        // beyond an end point is pruned by the earlier vertex contact.
        if let Some(t) = lowest_root(qa, qb, qc, t_best) {
            let f = (edge_dot_v * t - edge_dot_p) / edge2;
            if (0.0..=1.0).contains(&f) {
                t_best = t;
                best = Some((t, p1 + edge * f, Feature::Edge));
            }
        }
    }
    best.map(|(t, point, feature)| {
        let centre = vel * t;
        let d = centre - point;
        let len = d.length();
        SphereHit {
            t,
            point,
            normal: if len > 0.0 {
                d / len
            } else {
                -vel.normalize_or_zero()
            },
            feature,
            embedded: false,
            depth: 0.0,
        }
    })
}

fn embedded_hit(q: DVec3, dist2: f64, fallback_normal: DVec3) -> SphereHit {
    let dist = dist2.sqrt();
    SphereHit {
        t: 0.0,
        point: q,
        normal: if dist > 1e-12 {
            -q / dist
        } else {
            fallback_normal
        },
        feature: Feature::Face,
        embedded: true,
        depth: 1.0 - dist,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn floor() -> (DVec3, DVec3, DVec3) {
        // Large triangle in the plane y = −2 (two radii below the sphere centre).
        (
            DVec3::new(-10.0, -2.0, -10.0),
            DVec3::new(10.0, -2.0, -10.0),
            DVec3::new(0.0, -2.0, 10.0),
        )
    }

    #[test]
    fn face_hit_time_and_normal() {
        let (a, b, c) = floor();
        let h = sweep_unit_sphere_triangle(a, b, c, DVec3::new(0.0, -2.0, 0.0), 1.0).unwrap();
        assert!((h.t - 0.5).abs() < 1e-12);
        assert_eq!(h.feature, Feature::Face);
        assert!((h.normal - DVec3::Y).length() < 1e-12);
        assert!(!h.embedded);
    }

    #[test]
    fn back_face_collides_too() {
        let (a, b, c) = floor();
        let (a, b, c) = (-a, -b, -c); // plane y = +2, wound the other way
        let h = sweep_unit_sphere_triangle(a, b, c, DVec3::new(0.0, 2.0, 0.0), 1.0).unwrap();
        assert!((h.t - 0.5).abs() < 1e-12);
        assert!((h.normal + DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn moving_away_or_short_misses() {
        let (a, b, c) = floor();
        assert!(sweep_unit_sphere_triangle(a, b, c, DVec3::Y, 1.0).is_none());
        assert!(sweep_unit_sphere_triangle(a, b, c, DVec3::new(0.0, -0.9, 0.0), 1.0).is_none());
    }

    #[test]
    fn vertex_and_edge_hits() {
        // A vertex straight ahead at distance 3 on the x axis.
        let (a, b, c) = (
            DVec3::new(3.0, 0.0, 0.0),
            DVec3::new(5.0, 0.0, 1.0),
            DVec3::new(5.0, 0.0, -1.0),
        );
        let h = sweep_unit_sphere_triangle(a, b, c, DVec3::new(4.0, 0.0, 0.0), 1.0).unwrap();
        assert_eq!(h.feature, Feature::Vertex);
        assert!((h.t - 0.5).abs() < 1e-12);
        // An edge across the path, parallel to z at x = 3.
        let (a, b, c) = (
            DVec3::new(3.0, 0.0, -5.0),
            DVec3::new(3.0, 0.0, 5.0),
            DVec3::new(6.0, 0.0, 0.0),
        );
        let h = sweep_unit_sphere_triangle(a, b, c, DVec3::new(4.0, 0.0, 0.0), 1.0).unwrap();
        assert_eq!(h.feature, Feature::Edge);
        assert!((h.t - 0.5).abs() < 1e-12);
        assert!((h.normal + DVec3::X).length() < 1e-12);
    }

    #[test]
    fn embedded_sphere_is_reported_with_depth() {
        let (a, b, c) = (
            DVec3::new(-5.0, -0.5, -5.0),
            DVec3::new(5.0, -0.5, -5.0),
            DVec3::new(0.0, -0.5, 5.0),
        );
        let h = sweep_unit_sphere_triangle(a, b, c, DVec3::X, 1.0).unwrap();
        assert!(h.embedded);
        assert!((h.depth - 0.5).abs() < 1e-12);
        assert!((h.normal - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn degenerate_triangle_acts_as_segment() {
        let (a, b, c) = (
            DVec3::new(3.0, 0.0, -1.0),
            DVec3::new(3.0, 0.0, 1.0),
            DVec3::new(3.0, 0.0, 0.0),
        );
        let h = sweep_unit_sphere_triangle(a, b, c, DVec3::new(4.0, 0.0, 0.0), 1.0).unwrap();
        assert!((h.t - 0.5).abs() < 1e-12);
    }
}
