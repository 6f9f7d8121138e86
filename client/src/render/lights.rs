//! The per-frame light list in the form the light and shadow passes read: lights converted to
//! view space with their falloff constants, grouped as point lights, spot lights and
//! directional lights (one instanced draw each), and the spot lights chosen for shadow maps.
//! Culling lights against the frustum is the scene's job (`crate::scene`); this module takes
//! the lights it is given.

use engine_content::{Light, LightKind};
use glam::{Mat4, Vec3};

use super::shading::{Falloff, ViewLight};

/// Shadow-map layers (the shadowed spot lights per frame).
pub const MAX_SHADOWED_SPOTS: usize = 4;

/// Radius used for point and spot lights without a `range` (where the unmodified attenuation
/// of a 1-candela light falls below the threshold is unbounded, so pick a finite one).
pub const DEFAULT_RANGE: f32 = 20.0;

/// One light in `lights` of `light.wgsl` (64 bytes, std430).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuLight {
    /// View-space position, radius.
    pub position: [f32; 4],
    /// Colour × intensity, `kc`.
    pub color: [f32; 4],
    /// View-space unit direction the light travels in, `kq`.
    pub direction: [f32; 4],
    /// `cos(inner)`, `cos(outer)`, `kl`, shadow layer (`-1` for none).
    pub cone: [f32; 4],
}

/// The frame's lights, converted and grouped.
#[derive(Debug, Clone, Default)]
pub struct LightSet {
    /// Point lights, then spot lights, then directional lights.
    pub gpu: Vec<GpuLight>,
    pub points: u32,
    pub spots: u32,
    pub directionals: u32,
    /// World-space view-projection of each shadowed spot light, by shadow layer.
    pub shadow_view_proj: Vec<Mat4>,
    /// World position of each shadowed spot light, by shadow layer.
    pub shadow_eye: Vec<Vec3>,
    /// The same lights as the CPU reference sees them (tests, the naive forward baseline).
    pub view_lights: Vec<ViewLight>,
}

/// The radius of a light with a range, or [`DEFAULT_RANGE`].
pub fn light_radius(light: &Light) -> f32 {
    light
        .range
        .filter(|r| r.is_finite() && *r > 0.0)
        .unwrap_or(DEFAULT_RANGE)
}

/// The view-projection a spot light's shadow map is rendered with.
pub fn spot_shadow_view_proj(light: &Light, outer_cone: f32) -> Mat4 {
    let pos = Vec3::from(light.position);
    let dir = Vec3::from(light.direction).normalize_or(Vec3::NEG_Y);
    let up = if dir.y.abs() > 0.99 { Vec3::Z } else { Vec3::Y };
    let view = glam::camera::rh::view::look_to_mat4(pos, dir, up);
    let fov = (outer_cone * 2.0 + 0.05).min(3.0);
    let proj = glam::camera::rh::proj::directx::perspective(fov, 1.0, 0.05, light_radius(light));
    proj * view
}

fn finite(v: [f32; 3]) -> bool {
    v.iter().all(|c| c.is_finite())
}

impl LightSet {
    /// Converts `lights` for a camera with `view` at `camera_pos`; at most
    /// [`MAX_SHADOWED_SPOTS`] spot lights (the nearest to the camera) get shadow maps when
    /// `shadows` is on. Lights with non-finite values are skipped.
    pub fn build<'a>(
        lights: impl IntoIterator<Item = &'a Light>,
        view: Mat4,
        camera_pos: Vec3,
        shadows: bool,
    ) -> Self {
        let mut points = Vec::new();
        let mut spots = Vec::new();
        let mut dirs = Vec::new();
        for l in lights {
            if !finite(l.position) || !finite(l.direction) || !finite(l.color) {
                continue;
            }
            if !l.intensity.is_finite() || l.intensity <= 0.0 {
                continue;
            }
            match l.kind {
                LightKind::Point => points.push(l),
                LightKind::Spot { .. } => spots.push(l),
                LightKind::Directional => dirs.push(l),
            }
        }
        // Nearest spots first so the shadow layers go to the ones that matter most.
        spots.sort_by(|a, b| {
            let da = Vec3::from(a.position).distance_squared(camera_pos);
            let db = Vec3::from(b.position).distance_squared(camera_pos);
            da.total_cmp(&db)
        });
        let mut set = Self {
            points: points.len() as u32,
            spots: spots.len() as u32,
            directionals: dirs.len() as u32,
            ..Self::default()
        };
        set.gpu.reserve(points.len() + spots.len() + dirs.len());
        let to_view_dir = |d: [f32; 3]| {
            view.transform_vector3(Vec3::from(d))
                .normalize_or(Vec3::NEG_Z)
        };
        for l in points {
            let r = light_radius(l);
            let f = Falloff::for_radius(r);
            let p = view.transform_point3(Vec3::from(l.position));
            let c = Vec3::from(l.color) * l.intensity;
            set.gpu.push(GpuLight {
                position: [p.x, p.y, p.z, r],
                color: [c.x, c.y, c.z, f.kc],
                direction: [0.0, 0.0, -1.0, f.kq],
                cone: [1.0, 1.0, f.kl, -1.0],
            });
            set.view_lights.push(ViewLight::Point {
                position: p,
                radius: r,
                color: c,
            });
        }
        for l in spots {
            let LightKind::Spot {
                inner_cone,
                outer_cone,
            } = l.kind
            else {
                continue;
            };
            let outer = outer_cone.clamp(0.01, 1.5);
            let inner = inner_cone.clamp(0.0, outer);
            let r = light_radius(l);
            let f = Falloff::for_radius(r);
            let p = view.transform_point3(Vec3::from(l.position));
            let d = to_view_dir(l.direction);
            let c = Vec3::from(l.color) * l.intensity;
            let layer = if shadows && set.shadow_view_proj.len() < MAX_SHADOWED_SPOTS {
                set.shadow_view_proj.push(spot_shadow_view_proj(l, outer));
                set.shadow_eye.push(Vec3::from(l.position));
                (set.shadow_view_proj.len() - 1) as f32
            } else {
                -1.0
            };
            set.gpu.push(GpuLight {
                position: [p.x, p.y, p.z, r],
                color: [c.x, c.y, c.z, f.kc],
                direction: [d.x, d.y, d.z, f.kq],
                cone: [inner.cos(), outer.cos(), f.kl, layer],
            });
            set.view_lights.push(ViewLight::Spot {
                position: p,
                direction: d,
                radius: r,
                cos_inner: inner.cos(),
                cos_outer: outer.cos(),
                color: c,
            });
        }
        for l in dirs {
            let d = to_view_dir(l.direction);
            let c = Vec3::from(l.color) * l.intensity;
            set.gpu.push(GpuLight {
                position: [0.0; 4],
                color: [c.x, c.y, c.z, 1.0],
                direction: [d.x, d.y, d.z, 0.0],
                cone: [1.0, 1.0, 0.0, -1.0],
            });
            set.view_lights.push(ViewLight::Directional {
                direction: d,
                color: c,
            });
        }
        set
    }

    /// Draw calls the light pass issues for this set (one instanced draw per non-empty group).
    pub fn draw_calls(&self) -> u32 {
        u32::from(self.points > 0) + u32::from(self.spots > 0) + u32::from(self.directionals > 0)
    }
}
