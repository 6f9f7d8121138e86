//! The camera (position, yaw/pitch, 80° horizontal field of view) and the per-frame uniform block
//! every pass binds at group 0: view/projection matrices, their inverses, the previous frame's
//! view-projection for per-pixel velocity, and the screen size.

use glam::{Mat4, Vec3, Vec4};

/// The thesis's horizontal field of view.
pub const DEFAULT_HFOV_DEG: f32 = 80.0;
/// Near and far clip planes in metres.
pub const NEAR: f32 = 0.1;
pub const FAR: f32 = 500.0;

/// A first-person camera. Yaw 0 looks along +Z, yaw 90° along +X (the content crate's heading
/// convention); pitch > 0 looks up. Angles in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    pub yaw: f32,
    pub pitch: f32,
    /// Horizontal field of view in radians.
    pub hfov: f32,
    pub near: f32,
    pub far: f32,
}

impl Camera {
    /// A camera at `position` with the default field of view and clip planes.
    pub fn new(position: Vec3, yaw: f32, pitch: f32) -> Self {
        Self {
            position,
            yaw,
            pitch,
            hfov: DEFAULT_HFOV_DEG.to_radians(),
            near: NEAR,
            far: FAR,
        }
    }

    /// Unit view direction.
    pub fn forward(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vec3::new(sy * cp, sp, cy * cp)
    }

    /// World → view (right-handed, the camera looks down view-space -Z).
    pub fn view(&self) -> Mat4 {
        let f = self.forward();
        let up = if f.y.abs() > 0.999 { Vec3::Z } else { Vec3::Y };
        glam::camera::rh::view::look_to_mat4(self.position, f, up)
    }

    /// Vertical field of view for an aspect ratio (width / height).
    pub fn vfov(&self, aspect: f32) -> f32 {
        2.0 * ((self.hfov * 0.5).tan() / aspect).atan()
    }

    /// View → clip, depth 0 at the near plane and 1 at the far plane.
    pub fn projection(&self, aspect: f32) -> Mat4 {
        glam::camera::rh::proj::directx::perspective(self.vfov(aspect), aspect, self.near, self.far)
    }
}

/// Per-frame values that are not the camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameEnv {
    /// Seconds since the start (animated effects).
    pub time: f32,
    /// Frame counter.
    pub frame: u32,
    /// Ambient light colour `A` of the shading model (linear RGB): from above, when
    /// `ambient_ground` differs (a hemisphere ambient), else everywhere.
    pub ambient: Vec3,
    /// Ambient light from below (linear RGB); the same as `ambient` for a flat ambient.
    pub ambient_ground: Vec3,
    /// Exposure multiplier applied before tonemapping.
    pub exposure: f32,
}

impl Default for FrameEnv {
    fn default() -> Self {
        Self {
            time: 0.0,
            frame: 0,
            ambient: Vec3::new(0.10, 0.11, 0.13),
            ambient_ground: Vec3::new(0.10, 0.11, 0.13),
            exposure: 0.6,
        }
    }
}

/// The uniform block at group 0, binding 0 of every pass (`Frame` in `shaders/common.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FrameUniforms {
    pub view: [[f32; 4]; 4],
    pub proj: [[f32; 4]; 4],
    pub view_proj: [[f32; 4]; 4],
    pub inv_view: [[f32; 4]; 4],
    pub inv_proj: [[f32; 4]; 4],
    /// The previous frame's view-projection (the current one on the first frame).
    pub prev_view_proj: [[f32; 4]; 4],
    /// `(1/P00, 1/P11, P22, P32)`: view-space position from depth (thesis §7.3).
    pub proj_params: [f32; 4],
    /// `(width, height, 1/width, 1/height)` of the full-resolution targets.
    pub screen: [f32; 4],
    /// World camera position and time in seconds.
    pub camera_time: [f32; 4],
    /// Ambient light colour (rgb) and the frame index (w).
    pub ambient: [f32; 4],
    /// `(near, far, exposure, debug scale)`.
    pub params: [f32; 4],
    /// Hemisphere ambient from below (rgb).
    pub ambient_ground: [f32; 4],
}

impl FrameUniforms {
    /// Builds the block for `camera` at `width × height`.
    pub fn new(
        camera: &Camera,
        prev_view_proj: Option<Mat4>,
        (width, height): (u32, u32),
        env: &FrameEnv,
    ) -> Self {
        let FrameEnv {
            time,
            frame,
            ambient,
            ambient_ground,
            exposure,
        } = *env;
        let aspect = width as f32 / height as f32;
        let view = camera.view();
        let proj = camera.projection(aspect);
        let view_proj = proj * view;
        Self {
            view: view.to_cols_array_2d(),
            proj: proj.to_cols_array_2d(),
            view_proj: view_proj.to_cols_array_2d(),
            inv_view: view.inverse().to_cols_array_2d(),
            inv_proj: proj.inverse().to_cols_array_2d(),
            prev_view_proj: prev_view_proj.unwrap_or(view_proj).to_cols_array_2d(),
            proj_params: [
                1.0 / proj.x_axis.x,
                1.0 / proj.y_axis.y,
                proj.z_axis.z,
                proj.w_axis.z,
            ],
            screen: [
                width as f32,
                height as f32,
                1.0 / width as f32,
                1.0 / height as f32,
            ],
            camera_time: [
                camera.position.x,
                camera.position.y,
                camera.position.z,
                time,
            ],
            ambient: [ambient.x, ambient.y, ambient.z, frame as f32],
            params: [camera.near, camera.far, exposure, 1.0],
            ambient_ground: [ambient_ground.x, ambient_ground.y, ambient_ground.z, 0.0],
        }
    }

    pub fn view_matrix(&self) -> Mat4 {
        Mat4::from_cols_array_2d(&self.view)
    }

    pub fn proj_matrix(&self) -> Mat4 {
        Mat4::from_cols_array_2d(&self.proj)
    }

    pub fn view_proj_matrix(&self) -> Mat4 {
        Mat4::from_cols_array_2d(&self.view_proj)
    }

    /// View-space depth (negative in front of the camera) of a depth-buffer value.
    pub fn view_z_from_depth(&self, depth: f32) -> f32 {
        -self.proj_params[3] / (depth + self.proj_params[2])
    }

    /// View-space position of a pixel centre (`uv` in 0..1, y down) at `depth`, as the shaders
    /// reconstruct it: `P = (ndc.x·(-z)/P00, ndc.y·(-z)/P11, z)`.
    pub fn view_position(&self, uv: [f32; 2], depth: f32) -> Vec3 {
        let z = self.view_z_from_depth(depth);
        let ndc = [uv[0] * 2.0 - 1.0, 1.0 - uv[1] * 2.0];
        Vec3::new(
            ndc[0] * -z * self.proj_params[0],
            ndc[1] * -z * self.proj_params[1],
            z,
        )
    }

    /// A world point in view space.
    pub fn to_view(&self, p: Vec3) -> Vec3 {
        (self.view_matrix() * Vec4::new(p.x, p.y, p.z, 1.0)).truncate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_zero_looks_along_z_and_hfov_is_80() {
        let c = Camera::new(Vec3::ZERO, 0.0, 0.0);
        assert!((c.forward() - Vec3::Z).length() < 1e-6);
        let c90 = Camera::new(Vec3::ZERO, std::f32::consts::FRAC_PI_2, 0.0);
        assert!((c90.forward() - Vec3::X).length() < 1e-6);
        let p = c.projection(16.0 / 9.0);
        // A point at the edge of the horizontal FOV projects to ndc.x = 1.
        let edge = Vec4::new(40f32.to_radians().tan(), 0.0, -1.0, 1.0);
        let clip = p * edge;
        assert!((clip.x / clip.w - 1.0).abs() < 1e-5);
    }

    #[test]
    fn depth_round_trips_to_view_position() {
        let c = Camera::new(Vec3::new(1.0, 2.0, 3.0), 0.3, -0.2);
        let u = FrameUniforms::new(&c, None, (640, 360), &FrameEnv::default());
        let p_view = Vec3::new(0.7, -0.4, -6.5);
        let clip = u.proj_matrix() * p_view.extend(1.0);
        let ndc = clip.truncate() / clip.w;
        let uv = [ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5];
        let back = u.view_position(uv, ndc.z);
        assert!((back - p_view).length() < 1e-4, "{back} vs {p_view}");
    }
}
