//! The skybox pass: an analytic sky (gradient, ground, sun disc and glow toward the
//! directional light) drawn into the HDR frame only where the G-buffer depth is still at the
//! far plane, using the depth buffer read-only with a less-equal test; the same pixels get the
//! sky's camera-rotation velocity in the G-buffer velocity target. WGSL in
//! `shaders/skybox.wgsl`.

use glam::Vec3;

use super::super::framework::bind::UniformGroup;
use super::super::framework::pipeline::{self, color_target, depth_test};
use super::super::framework::{FrameCtx, Pipeline, color_attachment, depth_read_only, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{HDR_FORMAT, SharedLayouts, Targets, VELOCITY_FORMAT};

/// The sky's look. Colours are linear HDR.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkySettings {
    /// Direction the sunlight travels (the directional light's direction); the disc is drawn
    /// opposite to it.
    pub sun_direction: Vec3,
    pub sun_color: Vec3,
    /// Brightness of the sun's disc.
    pub sun_intensity: f32,
    /// Angular radius of the disc (radians).
    pub sun_radius: f32,
    pub zenith: Vec3,
    pub horizon: Vec3,
    pub ground: Vec3,
}

impl Default for SkySettings {
    /// A clear day matching the arena's sun.
    fn default() -> Self {
        Self {
            sun_direction: Vec3::new(0.322, -0.919, 0.230),
            sun_color: Vec3::new(1.0, 0.96, 0.88),
            sun_intensity: 40.0,
            sun_radius: 0.0095,
            zenith: Vec3::new(0.16, 0.30, 0.62),
            horizon: Vec3::new(0.62, 0.72, 0.85),
            ground: Vec3::new(0.20, 0.19, 0.18),
        }
    }
}

impl SkySettings {
    /// The default sky lit by a directional light shining along `direction` with `color`.
    pub fn from_sun(direction: Vec3, color: Vec3) -> Self {
        Self {
            sun_direction: direction,
            sun_color: color,
            ..Self::default()
        }
    }

    fn to_gpu(self) -> [f32; 20] {
        let to_sun = (-self.sun_direction).try_normalize().unwrap_or(Vec3::Y);
        let finite = |v: Vec3| {
            if v.is_finite() {
                v.max(Vec3::ZERO)
            } else {
                Vec3::ZERO
            }
        };
        let (s, z, h, g) = (
            finite(self.sun_color),
            finite(self.zenith),
            finite(self.horizon),
            finite(self.ground),
        );
        let intensity = if self.sun_intensity.is_finite() {
            self.sun_intensity.max(0.0)
        } else {
            0.0
        };
        let radius = self.sun_radius.clamp(0.0, 0.5);
        [
            to_sun.x,
            to_sun.y,
            to_sun.z,
            intensity,
            s.x,
            s.y,
            s.z,
            radius.cos(),
            z.x,
            z.y,
            z.z,
            0.0,
            h.x,
            h.y,
            h.z,
            0.0,
            g.x,
            g.y,
            g.z,
            0.0,
        ]
    }
}

/// The skybox pass.
#[derive(Debug)]
pub struct SkyboxPass {
    pipeline: wgpu::RenderPipeline,
    params: UniformGroup,
    settings: SkySettings,
}

impl SkyboxPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, _targets: &Targets) -> Self {
        let device = &gpu.device;
        let settings = SkySettings::default();
        let params = settings.to_gpu();
        let params = UniformGroup::new(device, "sky params", bytemuck::cast_slice(&params));
        let module = pass_shader!(device, "skybox");
        let layout = pipeline::layout(
            device,
            "skybox",
            &[Some(&shared.frame), Some(&params.layout)],
        );
        let targets = [
            color_target(HDR_FORMAT, None),
            color_target(VELOCITY_FORMAT, None),
        ];
        let pipeline = Pipeline::new("skybox", &module, &layout)
            .depth(Some(depth_test(false, wgpu::CompareFunction::LessEqual)))
            .fragment("fs_main", &targets)
            .build(device);
        Self {
            pipeline,
            params,
            settings,
        }
    }

    /// Nothing frame-sized to rebuild: the pass binds the depth buffer as an attachment.
    pub fn resize(&mut self, _gpu: &Gpu, _targets: &Targets) {}

    pub fn settings(&self) -> &SkySettings {
        &self.settings
    }

    pub fn set_settings(&mut self, gpu: &Gpu, settings: SkySettings) {
        self.settings = settings;
        self.params
            .write(&gpu.queue, bytemuck::cast_slice(&settings.to_gpu()));
    }

    /// Draws the sky into `Targets::hdr[ctx.hdr_current]` and its velocity into the G-buffer
    /// velocity target where the depth is 1.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let colors = [
            color_attachment(&t.hdr[ctx.hdr_current.min(1)].view, None),
            color_attachment(&t.gbuffer.velocity.view, None),
        ];
        let depth = depth_read_only(&t.gbuffer.depth.view);
        let mut pass = ctx.pass(encoder, "skybox", &colors, depth);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &self.params.bind_group, &[]);
        pass.draw(0..3, 0..1);
    }
}
