//! The motion blur pass (thesis §7.8, upgraded to a per-pixel velocity-direction blur as the
//! SPEC allows): the HDR frame averaged along each pixel's G-buffer velocity, ping-ponged into
//! the other HDR slot. WGSL in `shaders/motion_blur.wgsl`.

use super::super::gpu::Gpu;
use super::super::post::{fullscreen_entry_pipeline, uniform_buffer};
use super::super::targets::{self, HDR_FORMAT, SharedLayouts, Targets};
use super::super::{FrameCtx, shader_module};
use super::color_attachment;

/// Motion blur tunables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionBlurSettings {
    /// Fraction of the frame-to-frame motion the shutter is open for (0 = off, 1 = a full
    /// frame).
    pub shutter: f32,
    /// Longest blur in pixels.
    pub max_length_px: f32,
}

impl Default for MotionBlurSettings {
    fn default() -> Self {
        Self {
            shutter: 0.5,
            max_length_px: 24.0,
        }
    }
}

fn gpu_params(s: &MotionBlurSettings) -> [f32; 4] {
    [
        s.shutter.clamp(0.0, 4.0),
        s.max_length_px.clamp(1.0, 128.0),
        0.0,
        0.0,
    ]
}

/// The motion blur pass.
#[derive(Debug)]
pub struct MotionBlurPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    params: wgpu::Buffer,
    settings: MotionBlurSettings,
    /// Reads HDR slot i.
    bind_groups: [wgpu::BindGroup; 2],
}

impl MotionBlurPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("motion blur inputs"),
            entries: &[targets::uniform_entry(0), targets::unfilterable(1)],
        });
        let module = shader_module(
            device,
            "motion_blur.wgsl",
            include_str!("../../../../shaders/motion_blur.wgsl"),
        );
        let pipeline = fullscreen_entry_pipeline(
            device,
            "motion blur",
            &module,
            "fs_main",
            &[Some(&shared.frame), Some(&shared.gbuffer), Some(&layout)],
            HDR_FORMAT,
            None,
        );
        let settings = MotionBlurSettings::default();
        let params = uniform_buffer(
            device,
            "motion blur params",
            bytemuck::cast_slice(&gpu_params(&settings)),
        );
        let bind_groups = Self::bind(device, &layout, &params, targets);
        Self {
            pipeline,
            layout,
            params,
            settings,
            bind_groups,
        }
    }

    fn bind(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        params: &wgpu::Buffer,
        t: &Targets,
    ) -> [wgpu::BindGroup; 2] {
        [0, 1].map(|i| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("motion blur inputs"),
                layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: params.as_entire_binding(),
                    },
                    targets::tex(1, &t.hdr[i].view),
                ],
            })
        })
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.bind_groups = Self::bind(&gpu.device, &self.layout, &self.params, targets);
    }

    pub fn settings(&self) -> &MotionBlurSettings {
        &self.settings
    }

    pub fn set_settings(&mut self, gpu: &Gpu, settings: MotionBlurSettings) {
        self.settings = settings;
        gpu.queue.write_buffer(
            &self.params,
            0,
            bytemuck::cast_slice(&gpu_params(&settings)),
        );
    }

    /// Blurs `Targets::hdr[ctx.hdr_current]` into the other slot; returns that slot.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) -> usize {
        let from = ctx.hdr_current.min(1);
        let to = 1 - from;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("motion blur"),
            color_attachments: &[color_attachment(&ctx.targets.hdr[to].view, None)],
            depth_stencil_attachment: None,
            timestamp_writes: ctx.timestamps("motion blur"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &ctx.targets.gbuffer_bind_group, &[]);
        pass.set_bind_group(2, &self.bind_groups[from], &[]);
        pass.draw(0..3, 0..1);
        to
    }
}
