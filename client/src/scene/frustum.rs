//! The view frustum as six planes extracted from a view-projection matrix (wgpu clip space:
//! depth 0..1), with sphere and box tests, and the bounding volumes used to cull lights: a
//! sphere for point lights, the cone's bounding sphere for spot lights.

use glam::{Mat4, Vec3, Vec4};

use engine_content::{Light, LightKind};

/// Lights without a `range` are cut off where `intensity / d²` falls below this (candela per
/// m², the same order as a dim room light's contribution).
pub const LIGHT_CUTOFF: f32 = 0.01;

/// Six inward-facing planes `(n, d)` with `|n| = 1`: a point `p` is inside when
/// `n·p + d >= 0` for all of them. Order: left, right, bottom, top, near, far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frustum {
    pub planes: [Vec4; 6],
}

impl Frustum {
    /// Extracts the planes of `view_proj` (clip = `view_proj · world`), for wgpu's clip volume
    /// `-w ≤ x ≤ w`, `-w ≤ y ≤ w`, `0 ≤ z ≤ w`. A degenerate plane (an infinite far plane)
    /// becomes one that accepts everything.
    pub fn from_view_projection(view_proj: Mat4) -> Self {
        let r = [0, 1, 2, 3].map(|i| view_proj.row(i));
        let raw = [
            r[3] + r[0],
            r[3] - r[0],
            r[3] + r[1],
            r[3] - r[1],
            r[2],
            r[3] - r[2],
        ];
        Self {
            planes: raw.map(|p| {
                let len = p.truncate().length();
                if len > 1e-12 && len.is_finite() {
                    p / len
                } else {
                    Vec4::new(0.0, 0.0, 0.0, 1.0)
                }
            }),
        }
    }

    /// Signed distances of `p` to the planes (positive inside).
    pub fn distances(&self, p: Vec3) -> [f32; 6] {
        self.planes.map(|pl| pl.truncate().dot(p) + pl.w)
    }

    /// True unless the sphere lies wholly outside one plane (conservative: a sphere near a
    /// frustum corner may pass while being outside).
    pub fn intersects_sphere(&self, centre: Vec3, radius: f32) -> bool {
        self.planes
            .iter()
            .all(|pl| pl.truncate().dot(centre) + pl.w >= -radius)
    }

    /// True unless the box lies wholly outside one plane.
    pub fn intersects_aabb(&self, min: Vec3, max: Vec3) -> bool {
        self.planes.iter().all(|pl| {
            let n = pl.truncate();
            // The box corner farthest along the plane normal.
            let far = Vec3::select(n.cmpge(Vec3::ZERO), max, min);
            n.dot(far) + pl.w >= 0.0
        })
    }

    pub fn contains_point(&self, p: Vec3) -> bool {
        self.distances(p).iter().all(|&d| d >= 0.0)
    }
}

/// How far a light reaches: its `range`, else where `intensity / d²` drops below
/// [`LIGHT_CUTOFF`]. `None` for directional lights (they reach everywhere).
pub fn light_range(light: &Light) -> Option<f32> {
    if matches!(light.kind, LightKind::Directional) {
        return None;
    }
    Some(
        light
            .range
            .unwrap_or_else(|| (light.intensity.max(0.0) / LIGHT_CUTOFF).sqrt()),
    )
}

/// The bounding sphere `(centre, radius)` of what a light can reach: the range sphere of a
/// point light; for a spot light, the smallest sphere around the cone of half-angle
/// `outer_cone` cut by the range sphere. `None` for directional lights.
pub fn light_bounding_sphere(light: &Light) -> Option<(Vec3, f32)> {
    let range = light_range(light)?;
    let p = Vec3::from(light.position);
    match light.kind {
        LightKind::Directional => None,
        LightKind::Point => Some((p, range)),
        LightKind::Spot { outer_cone, .. } => {
            let d = Vec3::from(light.direction)
                .try_normalize()
                .unwrap_or(Vec3::NEG_Z);
            let theta = outer_cone.clamp(0.0, std::f32::consts::PI);
            if theta >= std::f32::consts::FRAC_PI_2 {
                Some((p, range))
            } else if theta > std::f32::consts::FRAC_PI_4 {
                // The base disc's circle bounds the cap and the apex.
                Some((p + d * range * theta.cos(), range * theta.sin()))
            } else {
                // Sphere through the apex and the rim of the base.
                let r = range / (2.0 * theta.cos());
                Some((p + d * r, r))
            }
        }
    }
}

/// Whether a light can touch anything inside the frustum.
pub fn light_visible(light: &Light, frustum: &Frustum) -> bool {
    match light_bounding_sphere(light) {
        None => true,
        Some((c, r)) => frustum.intersects_sphere(c, r),
    }
}

/// Indices of the lights that survive frustum culling, in their order.
pub fn visible_lights(lights: &[Light], frustum: &Frustum) -> Vec<usize> {
    (0..lights.len())
        .filter(|&i| light_visible(&lights[i], frustum))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Frustum {
        let view = glam::camera::rh::view::look_at_mat4(Vec3::ZERO, Vec3::NEG_Z, Vec3::Y);
        let proj =
            glam::camera::rh::proj::directx::perspective(90f32.to_radians(), 1.0, 0.1, 100.0);
        Frustum::from_view_projection(proj * view)
    }

    #[test]
    fn planes_match_the_camera() {
        let f = camera();
        assert!(f.contains_point(Vec3::new(0.0, 0.0, -5.0)));
        assert!(!f.contains_point(Vec3::new(0.0, 0.0, 5.0)));
        assert!(!f.contains_point(Vec3::new(0.0, 0.0, -0.05)));
        assert!(!f.contains_point(Vec3::new(0.0, 0.0, -101.0)));
        assert!(f.contains_point(Vec3::new(4.9, 0.0, -5.0)));
        assert!(!f.contains_point(Vec3::new(5.1, 0.0, -5.0)));
        // Near plane distance is metric after normalisation.
        let d = f.distances(Vec3::new(0.0, 0.0, -5.0));
        assert!((d[4] - 4.9).abs() < 1e-3, "{d:?}");
        assert!(f.intersects_sphere(Vec3::new(6.0, 0.0, -5.0), 1.0));
        assert!(!f.intersects_sphere(Vec3::new(8.0, 0.0, -5.0), 1.0));
        assert!(f.intersects_aabb(Vec3::new(5.5, -1.0, -6.0), Vec3::new(7.0, 1.0, -4.0)));
        assert!(!f.intersects_aabb(Vec3::new(-1.0, -1.0, 1.0), Vec3::new(1.0, 1.0, 3.0)));
    }

    fn spot(direction: [f32; 3], outer: f32) -> Light {
        Light {
            name: "s".into(),
            kind: LightKind::Spot {
                inner_cone: outer * 0.5,
                outer_cone: outer,
            },
            color: [1.0; 3],
            intensity: 10.0,
            range: Some(25.0),
            position: [0.0, 0.0, 20.0],
            direction,
        }
    }

    #[test]
    fn lights_are_culled_by_their_volumes() {
        let f = camera();
        // Behind the camera, shining away: culled. Shining toward the view: kept.
        assert!(!light_visible(&spot([0.0, 0.0, 1.0], 0.5), &f));
        assert!(light_visible(&spot([0.0, 0.0, -1.0], 0.5), &f));
        let mut point = spot([0.0, 0.0, 1.0], 0.5);
        point.kind = LightKind::Point;
        point.range = Some(19.0);
        assert!(!light_visible(&point, &f));
        point.range = Some(21.0);
        assert!(light_visible(&point, &f));
        point.kind = LightKind::Directional;
        assert!(light_visible(&point, &f));
        assert_eq!(
            visible_lights(&[point.clone(), spot([0.0, 0.0, 1.0], 0.5)], &f),
            vec![0]
        );
    }

    #[test]
    fn spot_sphere_holds_its_cone() {
        for outer in [0.1f32, 0.5, 0.9, 1.2, 1.6] {
            let l = spot([0.0, -1.0, 0.0], outer);
            let (c, r) = light_bounding_sphere(&l).expect("spot");
            let apex = Vec3::from(l.position);
            for k in 0..64 {
                let a = k as f32 / 64.0 * std::f32::consts::TAU;
                for t in [0.0, 0.5, 1.0] {
                    let theta = outer.min(std::f32::consts::PI) * t;
                    let dir = Vec3::new(theta.sin() * a.cos(), -theta.cos(), theta.sin() * a.sin());
                    let p = apex + dir * 25.0;
                    assert!((p - c).length() <= r + 1e-3, "outer {outer} p {p}");
                }
            }
            assert!((apex - c).length() <= r + 1e-3);
        }
    }
}
