//! World-space triangles and the point/ray queries on a single triangle.
//!
//! Owns: `Triangle`, `Ray`, closest point on a triangle, ray–triangle intersection. Pure math on
//! `f64`; callers decide which triangles to ask about.

use glam::DVec3;

/// A triangle in world space (metres). Degenerate (zero-area) triangles are valid values: every
/// query treats them as segments or points.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Triangle {
    pub a: DVec3,
    pub b: DVec3,
    pub c: DVec3,
}

impl Triangle {
    pub const fn new(a: DVec3, b: DVec3, c: DVec3) -> Self {
        Self { a, b, c }
    }

    /// Unnormalised normal `(b − a) × (c − a)`; counter-clockwise winding faces it.
    pub fn normal_raw(&self) -> DVec3 {
        (self.b - self.a).cross(self.c - self.a)
    }

    /// Unit normal, or `None` for a degenerate triangle.
    pub fn normal(&self) -> Option<DVec3> {
        let n = self.normal_raw();
        let len = n.length();
        (len > 1e-300 && len.is_finite()).then(|| n / len)
    }

    pub fn min(&self) -> DVec3 {
        self.a.min(self.b).min(self.c)
    }

    pub fn max(&self) -> DVec3 {
        self.a.max(self.b).max(self.c)
    }

    pub fn is_finite(&self) -> bool {
        self.a.is_finite() && self.b.is_finite() && self.c.is_finite()
    }

    /// Closest point of the triangle to `p` (Ericson, Real-Time Collision Detection §5.1.5).
    pub fn closest_point(&self, p: DVec3) -> DVec3 {
        closest_point_on_triangle(p, self.a, self.b, self.c)
    }
}

/// Closest point to `p` on triangle `abc`, by Voronoi regions; exact for degenerate triangles too
/// (they fall into the edge and vertex regions).
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return a + ab * v;
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return a + ac * w;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + (c - b) * w;
    }
    let denom = va + vb + vc;
    if denom.abs() < 1e-300 {
        // Degenerate triangle whose regions all collapsed: fall back to the nearest edge point.
        let candidates = [
            closest_point_on_segment(p, a, b),
            closest_point_on_segment(p, b, c),
            closest_point_on_segment(p, c, a),
        ];
        return candidates
            .into_iter()
            .min_by(|x, y| x.distance_squared(p).total_cmp(&y.distance_squared(p)))
            .unwrap_or(a);
    }
    let v = vb / denom;
    let w = vc / denom;
    a + ab * v + ac * w
}

/// Closest point to `p` on segment `ab`.
pub fn closest_point_on_segment(p: DVec3, a: DVec3, b: DVec3) -> DVec3 {
    let ab = b - a;
    let len2 = ab.length_squared();
    if len2 <= 0.0 {
        return a;
    }
    let t = ((p - a).dot(ab) / len2).clamp(0.0, 1.0);
    a + ab * t
}

/// A ray `origin + t · dir` for `t ∈ [0, max_t]`. `dir` need not be unit length; `t` is measured in
/// multiples of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: DVec3,
    pub dir: DVec3,
    pub max_t: f64,
}

impl Ray {
    pub const fn new(origin: DVec3, dir: DVec3, max_t: f64) -> Self {
        Self { origin, dir, max_t }
    }

    pub fn at(&self, t: f64) -> DVec3 {
        self.origin + self.dir * t
    }

    pub fn is_valid(&self) -> bool {
        self.origin.is_finite()
            && self.dir.is_finite()
            && self.dir.length_squared() > 0.0
            && !self.max_t.is_nan()
            && self.max_t >= 0.0
    }
}

/// Double-sided ray–triangle intersection (Möller–Trumbore). Returns `t` in `[0, max_t]`.
/// Vertices are given relative to the ray origin's frame so callers can keep precision far from
/// the world origin.
#[inline]
pub fn ray_triangle(
    origin: DVec3,
    dir: DVec3,
    max_t: f64,
    a: DVec3,
    b: DVec3,
    c: DVec3,
) -> Option<f64> {
    let e1 = b - a;
    let e2 = c - a;
    let p = dir.cross(e2);
    let det = e1.dot(p);
    let scale = e1.length_squared().max(e2.length_squared()) * dir.length_squared();
    if det * det <= 1e-24 * scale * scale.max(1e-300) {
        return None; // parallel to the plane, or degenerate triangle
    }
    let inv = 1.0 / det;
    let s = origin - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t >= 0.0 && t <= max_t).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri() -> Triangle {
        Triangle::new(DVec3::ZERO, DVec3::X, DVec3::Z)
    }

    #[test]
    fn closest_point_regions() {
        let t = tri();
        assert!(
            (t.closest_point(DVec3::new(0.2, 5.0, 0.2)) - DVec3::new(0.2, 0.0, 0.2)).length()
                < 1e-12
        );
        assert_eq!(t.closest_point(DVec3::new(-1.0, 0.0, -1.0)), DVec3::ZERO);
        assert_eq!(
            t.closest_point(DVec3::new(0.5, 0.0, -3.0)),
            DVec3::new(0.5, 0.0, 0.0)
        );
        let on_hyp = t.closest_point(DVec3::new(2.0, 0.0, 2.0));
        assert!((on_hyp - DVec3::new(0.5, 0.0, 0.5)).length() < 1e-12);
    }

    #[test]
    fn closest_point_on_degenerate_triangle_is_on_its_segment() {
        let t = Triangle::new(DVec3::ZERO, DVec3::X, DVec3::X * 2.0);
        let q = t.closest_point(DVec3::new(1.5, 1.0, 0.0));
        assert!((q - DVec3::new(1.5, 0.0, 0.0)).length() < 1e-12);
        assert!(t.normal().is_none());
    }

    #[test]
    fn ray_hits_both_faces_and_respects_max_t() {
        let t = tri();
        let down = ray_triangle(DVec3::new(0.2, 1.0, 0.2), -DVec3::Y, 10.0, t.a, t.b, t.c);
        assert_eq!(down, Some(1.0));
        let up = ray_triangle(DVec3::new(0.2, -2.0, 0.2), DVec3::Y, 10.0, t.a, t.b, t.c);
        assert_eq!(up, Some(2.0));
        assert_eq!(
            ray_triangle(DVec3::new(0.2, 1.0, 0.2), -DVec3::Y, 0.5, t.a, t.b, t.c),
            None
        );
        assert_eq!(
            ray_triangle(DVec3::new(0.9, 1.0, 0.9), -DVec3::Y, 10.0, t.a, t.b, t.c),
            None
        );
    }
}
