//! Tonemapping: the HDR frame through exposure and a filmic curve into an sRGB target. WGSL in
//! `shaders/tonemap.wgsl`.

use super::super::gpu::Gpu;
use super::super::targets::{self, LDR_FORMAT, SharedLayouts, Targets};
use super::super::{FrameCtx, shader_module};
use super::{color_attachment, fullscreen_pipeline};

/// The tonemap pass.
#[derive(Debug)]
pub struct TonemapPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    /// One per HDR slot.
    bind_groups: [wgpu::BindGroup; 2],
}

impl TonemapPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("tonemap input"),
            entries: &[targets::unfilterable(0)],
        });
        let module = shader_module(
            device,
            "tonemap.wgsl",
            include_str!("../../../../shaders/tonemap.wgsl"),
        );
        let pipeline = fullscreen_pipeline(
            device,
            "tonemap",
            &module,
            &[Some(&shared.frame), Some(&layout)],
            LDR_FORMAT,
            None,
        );
        let bind_groups = Self::bind(device, &layout, targets);
        Self {
            pipeline,
            layout,
            bind_groups,
        }
    }

    fn bind(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        t: &Targets,
    ) -> [wgpu::BindGroup; 2] {
        [0, 1].map(|i| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("tonemap input"),
                layout,
                entries: &[targets::tex(0, &t.hdr[i].view)],
            })
        })
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.bind_groups = Self::bind(&gpu.device, &self.layout, targets);
    }

    /// Tonemaps `Targets::hdr[ctx.hdr_current]` into `out` (an `LDR_FORMAT` view).
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        out: &wgpu::TextureView,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("tonemap"),
            color_attachments: &[color_attachment(out, Some(wgpu::Color::BLACK))],
            depth_stencil_attachment: None,
            timestamp_writes: ctx.timestamps("tonemap"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &self.bind_groups[ctx.hdr_current.min(1)], &[]);
        pass.draw(0..3, 0..1);
    }
}
