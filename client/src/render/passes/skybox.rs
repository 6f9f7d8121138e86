//! The skybox pass: an analytic sky (gradient, ground, sun disc and glow toward the
//! directional light) drawn into the HDR frame only where the G-buffer depth is still at the
//! far plane, using the depth buffer read-only with a less-equal test; the same pixels get the
//! sky's camera-rotation velocity in the G-buffer velocity target. WGSL in
//! `shaders/skybox.wgsl`.

use glam::Vec3;

use super::super::gpu::Gpu;
use super::super::post::uniform_buffer;
use super::super::targets::{
    self, DEPTH_FORMAT, HDR_FORMAT, SharedLayouts, Targets, VELOCITY_FORMAT,
};
use super::super::{FrameCtx, shader_module};
use super::color_attachment;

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
    params: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    settings: SkySettings,
}

impl SkyboxPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, _targets: &Targets) -> Self {
        let device = &gpu.device;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sky params"),
            entries: &[targets::uniform_entry(0)],
        });
        let settings = SkySettings::default();
        let params = uniform_buffer(
            device,
            "sky params",
            bytemuck::cast_slice(&settings.to_gpu()),
        );
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("sky params"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: params.as_entire_binding(),
            }],
        });
        let module = shader_module(
            device,
            "skybox.wgsl",
            include_str!("../../../../shaders/skybox.wgsl"),
        );
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("skybox"),
            bind_group_layouts: &[Some(&shared.frame), Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("skybox"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(false),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[
                    Some(wgpu::ColorTargetState {
                        format: HDR_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    }),
                    Some(wgpu::ColorTargetState {
                        format: VELOCITY_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    }),
                ],
            }),
            multiview_mask: None,
            cache: None,
        });
        Self {
            pipeline,
            params,
            bind_group,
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
        gpu.queue
            .write_buffer(&self.params, 0, bytemuck::cast_slice(&settings.to_gpu()));
    }

    /// Draws the sky into `Targets::hdr[ctx.hdr_current]` and its velocity into the G-buffer
    /// velocity target where the depth is 1.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("skybox"),
            color_attachments: &[
                color_attachment(&t.hdr[ctx.hdr_current.min(1)].view, None),
                color_attachment(&t.gbuffer.velocity.view, None),
            ],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &t.gbuffer.depth.view,
                depth_ops: None,
                stencil_ops: None,
            }),
            timestamp_writes: ctx.timestamps("skybox"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &self.bind_group, &[]);
        pass.draw(0..3, 0..1);
    }
}
