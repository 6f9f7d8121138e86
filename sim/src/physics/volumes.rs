//! Bounding volumes with the thesis interface: sphere, axis-aligned box and axis-aligned ellipsoid.
//!
//! Owns `BoundingVolume` (`point_in`, `sphere_in`, `compute_from_mesh`, `ray_intersection`,
//! `set_matrix`, `handle_collision`) and its three implementations. Each volume keeps its shape in
//! model space and its placed (world) shape; `set_matrix` moves one to the other. The collision
//! math lives in the sweep modules; these impls adapt it.

use glam::{DMat4, DVec3};

use super::collision::CollisionResult;
use super::sweep_ellipsoid::sweep_ellipsoid_triangles;
use super::sweep_sphere_triangle::Feature;
use super::triangle::{Ray, Triangle};

/// How a sphere relates to a volume.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Containment {
    Inside,
    Intersecting,
    Outside,
}

/// Whether a body's ellipsoid (centre, radii) touches a trigger's axis-aligned box (centre,
/// half extents): its bounding box overlaps the box, boundary included. The one test of who is
/// inside a volume, for the world and the client's predictor.
pub fn box_touches(centre: DVec3, half_extents: DVec3, body: DVec3, radii: DVec3) -> bool {
    ((body - centre).abs() - (half_extents + radii)).max_element() <= 0.0
}

/// A ray hit on a volume's surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VolumeRayHit {
    pub t: f64,
    pub point: DVec3,
}

pub trait BoundingVolume {
    /// Is the world point inside (or on) the volume?
    fn point_in(&self, p: DVec3) -> bool;
    /// Is the sphere inside, intersecting or outside the volume?
    fn sphere_in(&self, s: &Sphere) -> Containment;
    /// The tightest volume of this kind around model-space vertices (placed with the identity).
    fn compute_from_mesh(vertices: &[DVec3]) -> Self
    where
        Self: Sized;
    /// First entry of the ray into the volume (`t = 0` if the origin is inside).
    fn ray_intersection(&self, ray: &Ray) -> Option<VolumeRayHit>;
    /// Places the model-space volume with `m` (translation, rotation, scale). Rotations keep the
    /// volume axis-aligned: boxes grow to enclose the rotated box; ellipsoids and spheres keep
    /// their axes and scale per axis.
    fn set_matrix(&mut self, m: &DMat4);
    /// Sweeps the placed volume by `velocity` against `tris` and records the earliest contact in
    /// `result` (if earlier than what it holds). `used_tris` caches which triangles were near the
    /// sweep: when `has_moved` is false the cached list is reused instead of filtering `tris`.
    fn handle_collision(
        &self,
        result: &mut CollisionResult,
        tris: &[Triangle],
        velocity: DVec3,
        used_tris: &mut Vec<u32>,
        has_moved: bool,
    );
}

fn bounds_of(vertices: &[DVec3]) -> (DVec3, DVec3) {
    vertices.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), &v| (lo.min(v), hi.max(v)),
    )
}

/// Fills `used` with the triangles whose bounds overlap the box `[lo, hi]`, unless `reuse`.
fn select_tris(tris: &[Triangle], lo: DVec3, hi: DVec3, used: &mut Vec<u32>, reuse: bool) {
    if reuse && used.iter().all(|&i| (i as usize) < tris.len()) {
        return;
    }
    used.clear();
    for (i, t) in tris.iter().enumerate() {
        if t.is_finite() && !(t.min().cmpgt(hi).any() || t.max().cmplt(lo).any()) {
            used.push(i as u32);
        }
    }
}

/// Records an ellipsoid sweep hit into a collision result.
fn record_ellipsoid_hit(
    result: &mut CollisionResult,
    centre: DVec3,
    radii: DVec3,
    tris: &[Triangle],
    velocity: DVec3,
    used: &[u32],
) {
    let hit = sweep_ellipsoid_triangles(
        radii,
        velocity,
        used.iter().map(|&i| {
            let t = &tris[i as usize];
            (i, [t.a - centre, t.b - centre, t.c - centre])
        }),
    );
    if let Some(h) = hit
        && (!result.occurred || h.t < result.t)
    {
        result.occurred = true;
        result.t = h.t;
        result.normal = h.normal;
        result.point = centre + h.point;
        result.feature = Some(h.feature);
        result.triangle = Some(h.triangle);
        result.depth = if h.embedded { h.depth } else { 0.0 };
        result.old_position = centre;
        result.velocity = velocity;
    }
}

/// A sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    pub model_centre: DVec3,
    pub model_radius: f64,
    pub centre: DVec3,
    pub radius: f64,
}

impl Sphere {
    pub fn new(centre: DVec3, radius: f64) -> Self {
        Self {
            model_centre: centre,
            model_radius: radius,
            centre,
            radius,
        }
    }
}

impl BoundingVolume for Sphere {
    fn point_in(&self, p: DVec3) -> bool {
        p.distance_squared(self.centre) <= self.radius * self.radius
    }

    fn sphere_in(&self, s: &Sphere) -> Containment {
        let d = s.centre.distance(self.centre);
        if d + s.radius <= self.radius {
            Containment::Inside
        } else if d <= self.radius + s.radius {
            Containment::Intersecting
        } else {
            Containment::Outside
        }
    }

    /// The thesis's recipe: the AABB made a cube on its longest side, radius centre-to-corner.
    fn compute_from_mesh(vertices: &[DVec3]) -> Self {
        if vertices.is_empty() {
            return Self::new(DVec3::ZERO, 0.0);
        }
        let (lo, hi) = bounds_of(vertices);
        let side = (hi - lo).max_element();
        Self::new((lo + hi) * 0.5, side * 3f64.sqrt() * 0.5)
    }

    fn ray_intersection(&self, ray: &Ray) -> Option<VolumeRayHit> {
        let oc = ray.origin - self.centre;
        let a = ray.dir.length_squared();
        let b = oc.dot(ray.dir);
        let c = oc.length_squared() - self.radius * self.radius;
        if c <= 0.0 {
            return Some(VolumeRayHit {
                t: 0.0,
                point: ray.origin,
            });
        }
        let disc = b * b - a * c;
        if disc < 0.0 || a == 0.0 {
            return None;
        }
        let t = (-b - disc.sqrt()) / a;
        (t >= 0.0 && t <= ray.max_t).then(|| VolumeRayHit {
            t,
            point: ray.at(t),
        })
    }

    fn set_matrix(&mut self, m: &DMat4) {
        let scale = m
            .x_axis
            .truncate()
            .length()
            .max(m.y_axis.truncate().length())
            .max(m.z_axis.truncate().length());
        self.centre = m.transform_point3(self.model_centre);
        self.radius = self.model_radius * scale;
    }

    fn handle_collision(
        &self,
        result: &mut CollisionResult,
        tris: &[Triangle],
        velocity: DVec3,
        used_tris: &mut Vec<u32>,
        has_moved: bool,
    ) {
        let r = DVec3::splat(self.radius);
        let lo = self.centre.min(self.centre + velocity) - r;
        let hi = self.centre.max(self.centre + velocity) + r;
        select_tris(tris, lo, hi, used_tris, !has_moved);
        record_ellipsoid_hit(result, self.centre, r, tris, velocity, used_tris);
    }
}

/// An axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aabb {
    pub model_min: DVec3,
    pub model_max: DVec3,
    pub min: DVec3,
    pub max: DVec3,
}

impl Aabb {
    pub fn new(min: DVec3, max: DVec3) -> Self {
        Self {
            model_min: min,
            model_max: max,
            min,
            max,
        }
    }

    pub fn centre(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }

    pub fn half_extents(&self) -> DVec3 {
        (self.max - self.min) * 0.5
    }

    pub fn overlaps(&self, other: &Aabb) -> bool {
        !(self.min.cmpgt(other.max).any() || self.max.cmplt(other.min).any())
    }
}

impl BoundingVolume for Aabb {
    fn point_in(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    fn sphere_in(&self, s: &Sphere) -> Containment {
        let closest = s.centre.clamp(self.min, self.max);
        if closest.distance_squared(s.centre) > s.radius * s.radius {
            return Containment::Outside;
        }
        let inner_lo = s.centre - DVec3::splat(s.radius);
        let inner_hi = s.centre + DVec3::splat(s.radius);
        if inner_lo.cmpge(self.min).all() && inner_hi.cmple(self.max).all() {
            Containment::Inside
        } else {
            Containment::Intersecting
        }
    }

    fn compute_from_mesh(vertices: &[DVec3]) -> Self {
        if vertices.is_empty() {
            return Self::new(DVec3::ZERO, DVec3::ZERO);
        }
        let (lo, hi) = bounds_of(vertices);
        Self::new(lo, hi)
    }

    fn ray_intersection(&self, ray: &Ray) -> Option<VolumeRayHit> {
        if self.point_in(ray.origin) {
            return Some(VolumeRayHit {
                t: 0.0,
                point: ray.origin,
            });
        }
        let inv = DVec3::ONE / ray.dir;
        let a = (self.min - ray.origin) * inv;
        let b = (self.max - ray.origin) * inv;
        let t0 = a.min(b).max_element();
        let t1 = a.max(b).min_element();
        (t0 <= t1 && t0 >= 0.0 && t0 <= ray.max_t).then(|| VolumeRayHit {
            t: t0,
            point: ray.at(t0),
        })
    }

    fn set_matrix(&mut self, m: &DMat4) {
        let c = (self.model_min + self.model_max) * 0.5;
        let h = (self.model_max - self.model_min) * 0.5;
        let centre = m.transform_point3(c);
        let abs = glam::DMat3::from_cols(
            m.x_axis.truncate().abs(),
            m.y_axis.truncate().abs(),
            m.z_axis.truncate().abs(),
        );
        let half = abs * h;
        self.min = centre - half;
        self.max = centre + half;
    }

    fn handle_collision(
        &self,
        result: &mut CollisionResult,
        tris: &[Triangle],
        velocity: DVec3,
        used_tris: &mut Vec<u32>,
        has_moved: bool,
    ) {
        let lo = self.min.min(self.min + velocity);
        let hi = self.max.max(self.max + velocity);
        select_tris(tris, lo, hi, used_tris, !has_moved);
        let centre = self.centre();
        let half = self.half_extents();
        for &i in used_tris.iter() {
            let t = &tris[i as usize];
            let rel = [t.a - centre, t.b - centre, t.c - centre];
            if let Some((toi, normal, depth)) = sweep_box_triangle(half, velocity, rel)
                && (!result.occurred || toi < result.t)
            {
                result.occurred = true;
                result.t = toi;
                result.normal = normal;
                let at = centre + velocity * toi;
                result.point = Triangle::new(t.a, t.b, t.c).closest_point(at);
                result.feature = Some(Feature::Face);
                result.triangle = Some(i);
                result.depth = depth;
                result.old_position = centre;
                result.velocity = velocity;
            }
        }
    }
}

/// Swept box (half extents `h`, centred at the origin, moving by `v`) against a triangle given
/// relative to the box centre: separating-axis test over time on the 13 candidate axes. Returns
/// (time of impact in `[0, 1]`, unit normal toward the box, start overlap depth).
pub fn sweep_box_triangle(h: DVec3, v: DVec3, tri: [DVec3; 3]) -> Option<(f64, DVec3, f64)> {
    let [a, b, c] = tri;
    let edges = [b - a, c - b, a - c];
    let mut axes = [DVec3::ZERO; 13];
    axes[0] = DVec3::X;
    axes[1] = DVec3::Y;
    axes[2] = DVec3::Z;
    axes[3] = edges[0].cross(edges[1]);
    let mut n = 4;
    for e in edges {
        for ax in [DVec3::X, DVec3::Y, DVec3::Z] {
            axes[n] = ax.cross(e);
            n += 1;
        }
    }
    let (mut t_enter, mut t_exit) = (0.0f64, 1.0f64);
    let mut enter_axis = DVec3::ZERO;
    let mut min_overlap = f64::INFINITY;
    let mut overlap_axis = DVec3::ZERO;
    for axis in axes {
        let len2 = axis.length_squared();
        if len2 < 1e-24 {
            continue;
        }
        let axis = axis / len2.sqrt();
        let r = h.dot(axis.abs());
        let (p0, p1, p2) = (a.dot(axis), b.dot(axis), c.dot(axis));
        let (lo, hi) = (p0.min(p1).min(p2), p0.max(p1).max(p2));
        let speed = v.dot(axis);
        // Box interval at time t: [−r + speed·t, r + speed·t]; overlap when lo − r ≤ speed·t ≤ hi + r.
        let (s_lo, s_hi) = (lo - r, hi + r);
        if speed.abs() < 1e-15 {
            if 0.0 < s_lo || 0.0 > s_hi {
                return None;
            }
        } else {
            let (mut ta, mut tb) = (s_lo / speed, s_hi / speed);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            if ta > t_enter {
                t_enter = ta;
                enter_axis = if speed > 0.0 { -axis } else { axis };
            }
            t_exit = t_exit.min(tb);
            if t_enter > t_exit {
                return None;
            }
        }
        // Separating the start overlap needs a shift of s_hi along +axis or −s_lo along −axis.
        let overlap = s_hi.min(-s_lo);
        if overlap < min_overlap {
            min_overlap = overlap;
            overlap_axis = if s_hi < -s_lo { axis } else { -axis };
        }
    }
    if enter_axis == DVec3::ZERO {
        // Overlapping at t = 0 on every axis: embedded.
        Some((0.0, overlap_axis, min_overlap.max(0.0)))
    } else {
        Some((t_enter, enter_axis, 0.0))
    }
}

/// An axis-aligned ellipsoid: centre plus a radius per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipsoid {
    pub model_centre: DVec3,
    pub model_radii: DVec3,
    pub centre: DVec3,
    pub radii: DVec3,
}

impl Ellipsoid {
    pub fn new(centre: DVec3, radii: DVec3) -> Self {
        Self {
            model_centre: centre,
            model_radii: radii,
            centre,
            radii,
        }
    }

    /// World box enclosing the ellipsoid.
    pub fn aabb(&self) -> Aabb {
        Aabb::new(self.centre - self.radii, self.centre + self.radii)
    }

    /// Maps a world point into e-space (relative to the centre, divided by the radii).
    pub fn to_espace(&self, p: DVec3) -> DVec3 {
        (p - self.centre) / self.radii
    }
}

impl BoundingVolume for Ellipsoid {
    fn point_in(&self, p: DVec3) -> bool {
        self.to_espace(p).length_squared() <= 1.0
    }

    /// Exact for `Outside` and `Inside` up to the e-space approximation: the sphere is tested as
    /// the ellipsoid `s.radius / radii` in e-space, bounded by its extreme radii.
    fn sphere_in(&self, s: &Sphere) -> Containment {
        let c = self.to_espace(s.centre);
        let d = c.length();
        let r_min = s.radius / self.radii.max_element();
        let r_max = s.radius / self.radii.min_element();
        if d + r_max <= 1.0 {
            Containment::Inside
        } else if d - r_max > 1.0 {
            Containment::Outside
        } else if d - r_min <= 1.0 {
            Containment::Intersecting
        } else {
            // Between the bounds: decide with the exact closest distance from the sphere centre to
            // the ellipsoid surface, found by projecting along the e-space ray.
            let dir = if d > 0.0 { c / d } else { DVec3::X };
            let surface = self.centre + dir * self.radii;
            if surface.distance(s.centre) <= s.radius {
                Containment::Intersecting
            } else {
                Containment::Outside
            }
        }
    }

    /// The axis-aligned ellipsoid through the box corners' mid-faces: the AABB's centre, radii =
    /// half extents × √3 so that every vertex of the mesh is inside.
    fn compute_from_mesh(vertices: &[DVec3]) -> Self {
        if vertices.is_empty() {
            return Self::new(DVec3::ZERO, DVec3::ONE);
        }
        let (lo, hi) = bounds_of(vertices);
        let centre = (lo + hi) * 0.5;
        let half = ((hi - lo) * 0.5).max(DVec3::splat(1e-6));
        // Tighten to the farthest vertex in e-space of the half-extent ellipsoid.
        let k = vertices
            .iter()
            .map(|&v| ((v - centre) / half).length())
            .fold(0.0f64, f64::max)
            .max(1e-9);
        Self::new(centre, half * k)
    }

    fn ray_intersection(&self, ray: &Ray) -> Option<VolumeRayHit> {
        let o = self.to_espace(ray.origin);
        let d = ray.dir / self.radii;
        let sphere = Sphere::new(DVec3::ZERO, 1.0);
        sphere
            .ray_intersection(&Ray::new(o, d, ray.max_t))
            .map(|h| VolumeRayHit {
                t: h.t,
                point: ray.at(h.t),
            })
    }

    fn set_matrix(&mut self, m: &DMat4) {
        let (scale, _, _) = m.to_scale_rotation_translation();
        self.centre = m.transform_point3(self.model_centre);
        self.radii = self.model_radii * scale.abs();
    }

    fn handle_collision(
        &self,
        result: &mut CollisionResult,
        tris: &[Triangle],
        velocity: DVec3,
        used_tris: &mut Vec<u32>,
        has_moved: bool,
    ) {
        let lo = self.centre.min(self.centre + velocity) - self.radii;
        let hi = self.centre.max(self.centre + velocity) + self.radii;
        select_tris(tris, lo, hi, used_tris, !has_moved);
        record_ellipsoid_hit(result, self.centre, self.radii, tris, velocity, used_tris);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn floor() -> Vec<Triangle> {
        vec![
            Triangle::new(
                DVec3::new(-10.0, 0.0, -10.0),
                DVec3::new(-10.0, 0.0, 10.0),
                DVec3::new(10.0, 0.0, -10.0),
            ),
            Triangle::new(
                DVec3::new(10.0, 0.0, -10.0),
                DVec3::new(-10.0, 0.0, 10.0),
                DVec3::new(10.0, 0.0, 10.0),
            ),
        ]
    }

    #[test]
    fn sphere_from_mesh_uses_the_cube_of_the_longest_side() {
        let s = Sphere::compute_from_mesh(&[DVec3::ZERO, DVec3::new(2.0, 1.0, 0.0)]);
        assert_eq!(s.centre, DVec3::new(1.0, 0.5, 0.0));
        assert!((s.radius - 3f64.sqrt()).abs() < 1e-12);
        assert!(s.point_in(DVec3::new(2.0, 1.0, 0.0)));
    }

    #[test]
    fn containment_classes() {
        let b = Aabb::new(DVec3::ZERO, DVec3::splat(10.0));
        assert_eq!(
            b.sphere_in(&Sphere::new(DVec3::splat(5.0), 1.0)),
            Containment::Inside
        );
        assert_eq!(
            b.sphere_in(&Sphere::new(DVec3::new(10.5, 5.0, 5.0), 1.0)),
            Containment::Intersecting
        );
        assert_eq!(
            b.sphere_in(&Sphere::new(DVec3::new(12.0, 5.0, 5.0), 1.0)),
            Containment::Outside
        );
        let e = Ellipsoid::new(DVec3::ZERO, DVec3::new(0.4, 0.9, 0.4));
        assert_eq!(
            e.sphere_in(&Sphere::new(DVec3::ZERO, 0.1)),
            Containment::Inside
        );
        assert_eq!(
            e.sphere_in(&Sphere::new(DVec3::new(0.0, 1.0, 0.0), 0.2)),
            Containment::Intersecting
        );
        assert_eq!(
            e.sphere_in(&Sphere::new(DVec3::new(0.6, 0.0, 0.0), 0.1)),
            Containment::Outside
        );
        assert!(e.point_in(DVec3::new(0.0, 0.89, 0.0)) && !e.point_in(DVec3::new(0.41, 0.0, 0.0)));
    }

    #[test]
    fn ray_intersections() {
        let e = Ellipsoid::new(DVec3::ZERO, DVec3::new(0.4, 0.9, 0.4));
        let h = e
            .ray_intersection(&Ray::new(DVec3::new(0.0, 5.0, 0.0), -DVec3::Y, 10.0))
            .unwrap();
        assert!((h.t - 4.1).abs() < 1e-12);
        let b = Aabb::new(DVec3::ZERO, DVec3::ONE);
        let h = b
            .ray_intersection(&Ray::new(DVec3::new(-1.0, 0.5, 0.5), DVec3::X, 10.0))
            .unwrap();
        assert_eq!(h.t, 1.0);
        assert!(
            b.ray_intersection(&Ray::new(DVec3::new(-1.0, 2.5, 0.5), DVec3::X, 10.0))
                .is_none()
        );
    }

    #[test]
    fn set_matrix_places_volumes() {
        let mut e = Ellipsoid::new(DVec3::ZERO, DVec3::new(0.4, 0.9, 0.4));
        e.set_matrix(&DMat4::from_scale_rotation_translation(
            DVec3::splat(2.0),
            glam::DQuat::IDENTITY,
            DVec3::new(1.0, 2.0, 3.0),
        ));
        assert_eq!(e.centre, DVec3::new(1.0, 2.0, 3.0));
        assert!((e.radii - DVec3::new(0.8, 1.8, 0.8)).length() < 1e-12);
        let mut b = Aabb::new(DVec3::splat(-1.0), DVec3::ONE);
        b.set_matrix(&DMat4::from_rotation_y(std::f64::consts::FRAC_PI_4));
        assert!((b.max.x - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn each_volume_lands_on_the_floor() {
        let tris = floor();
        let mut used = Vec::new();
        let e = Ellipsoid::new(DVec3::new(0.0, 2.0, 0.0), DVec3::new(0.4, 0.9, 0.4));
        let mut r = CollisionResult::new(e.centre, DVec3::new(0.0, -3.0, 0.0));
        e.handle_collision(&mut r, &tris, DVec3::new(0.0, -3.0, 0.0), &mut used, true);
        assert!(r.occurred);
        assert!((r.position().y - 0.9).abs() < 1e-9, "{r:?}");
        assert!((r.normal - DVec3::Y).length() < 1e-12);

        let s = Sphere::new(DVec3::new(0.0, 2.0, 0.0), 0.5);
        let mut r = CollisionResult::new(s.centre, DVec3::new(0.0, -3.0, 0.0));
        s.handle_collision(&mut r, &tris, DVec3::new(0.0, -3.0, 0.0), &mut used, true);
        assert!((r.position().y - 0.5).abs() < 1e-9);

        let b = Aabb::new(DVec3::new(-0.5, 1.0, -0.5), DVec3::new(0.5, 2.0, 0.5));
        let mut r = CollisionResult::new(b.centre(), DVec3::new(0.0, -3.0, 0.0));
        b.handle_collision(&mut r, &tris, DVec3::new(0.0, -3.0, 0.0), &mut used, true);
        assert!(r.occurred);
        assert!((r.t - 1.0 / 3.0).abs() < 1e-12, "{r:?}");
        assert!((r.normal - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn embedded_box_reports_depth() {
        let tris = floor();
        let b = Aabb::new(DVec3::new(-0.5, -0.2, -0.5), DVec3::new(0.5, 0.8, 0.5));
        let mut used = Vec::new();
        let mut r = CollisionResult::new(b.centre(), DVec3::X);
        b.handle_collision(&mut r, &tris, DVec3::X, &mut used, true);
        assert!(r.occurred && r.t == 0.0);
        assert!((r.depth - 0.2).abs() < 1e-12, "{r:?}");
        assert!((r.normal - DVec3::Y).length() < 1e-12);
    }
}
