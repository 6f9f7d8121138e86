//! Debug views: one G-buffer or support buffer (albedo, normals, depth, velocity, light, SSAO,
//! bloom) drawn over the final frame in a displayable form. WGSL in `shaders/debug_view.wgsl`.

use super::super::frame::DebugView;
use super::super::gpu::Gpu;
use super::super::targets::{self, LDR_FORMAT, SharedLayouts, Targets};
use super::super::{FrameCtx, shader_module};
use super::{color_attachment, fullscreen_pipeline, linear_clamp_sampler};

/// The debug-view pass.
#[derive(Debug)]
pub struct DebugViewPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    params: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

fn mode(view: DebugView) -> u32 {
    match view {
        DebugView::Albedo => 0,
        DebugView::Normals => 1,
        DebugView::Depth => 2,
        DebugView::Velocity => 3,
        DebugView::Light => 4,
        DebugView::Ssao => 5,
        DebugView::Bloom => 6,
    }
}

impl DebugViewPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("debug view inputs"),
            entries: &[
                targets::unfilterable(0),
                targets::filterable(1),
                targets::filterable(2),
                targets::sampler_entry(3, true),
                targets::uniform_entry(4),
            ],
        });
        let module = shader_module(
            device,
            "debug_view.wgsl",
            include_str!("../../../../shaders/debug_view.wgsl"),
        );
        let pipeline = fullscreen_pipeline(
            device,
            "debug view",
            &module,
            &[Some(&shared.frame), Some(&shared.gbuffer), Some(&layout)],
            LDR_FORMAT,
            None,
        );
        let sampler = linear_clamp_sampler(device);
        let params = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("debug view params"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = Self::bind(device, &layout, &sampler, &params, targets);
        Self {
            pipeline,
            layout,
            sampler,
            params,
            bind_group,
        }
    }

    fn bind(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        sampler: &wgpu::Sampler,
        params: &wgpu::Buffer,
        t: &Targets,
    ) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("debug view inputs"),
            layout,
            entries: &[
                targets::tex(0, &t.light.view),
                targets::tex(1, &t.ssao.view),
                targets::tex(2, &t.bloom.view),
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::Sampler(sampler),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: params.as_entire_binding(),
                },
            ],
        })
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.bind_group = Self::bind(
            &gpu.device,
            &self.layout,
            &self.sampler,
            &self.params,
            targets,
        );
    }

    /// Uploads the selected view.
    pub fn prepare(&self, gpu: &Gpu, view: Option<DebugView>) {
        if let Some(v) = view {
            gpu.queue
                .write_buffer(&self.params, 0, bytemuck::cast_slice(&[mode(v), 0, 0, 0]));
        }
    }

    /// Replaces `Targets::output` with the view.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("debug view"),
            color_attachments: &[color_attachment(&t.output.view, Some(wgpu::Color::BLACK))],
            depth_stencil_attachment: None,
            timestamp_writes: ctx.timestamps("debug_view"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &t.gbuffer_bind_group, &[]);
        pass.set_bind_group(2, &self.bind_group, &[]);
        pass.draw(0..3, 0..1);
    }
}
