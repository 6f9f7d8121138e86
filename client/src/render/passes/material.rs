//! The material pass (thesis §7.1, §7.6): albedo × light + ambient + emissive with the SSAO
//! weighting, plus the specular term, into the HDR frame. WGSL in `shaders/material.wgsl`.

use super::super::gpu::Gpu;
use super::super::targets::{self, HDR_FORMAT, SharedLayouts, Targets};
use super::super::{FrameCtx, shader_module};
use super::{color_attachment, fullscreen_pipeline, linear_clamp_sampler};

/// The material pass.
#[derive(Debug)]
pub struct MaterialPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    bind_group: wgpu::BindGroup,
}

impl MaterialPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("material inputs"),
            entries: &[
                targets::unfilterable(0),
                targets::filterable(1),
                targets::sampler_entry(2, true),
            ],
        });
        let module = shader_module(
            device,
            "material.wgsl",
            include_str!("../../../../shaders/material.wgsl"),
        );
        let pipeline = fullscreen_pipeline(
            device,
            "material",
            &module,
            &[Some(&shared.frame), Some(&shared.gbuffer), Some(&layout)],
            HDR_FORMAT,
            None,
        );
        let sampler = linear_clamp_sampler(device);
        let bind_group = Self::bind(device, &layout, &sampler, targets);
        Self {
            pipeline,
            layout,
            sampler,
            bind_group,
        }
    }

    fn bind(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        sampler: &wgpu::Sampler,
        t: &Targets,
    ) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("material inputs"),
            layout,
            entries: &[
                targets::tex(0, &t.light.view),
                targets::tex(1, &t.ssao.view),
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(sampler),
                },
            ],
        })
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.bind_group = Self::bind(&gpu.device, &self.layout, &self.sampler, targets);
    }

    /// Writes the lit frame into `Targets::hdr[0]`.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("material"),
            color_attachments: &[color_attachment(&t.hdr[0].view, Some(wgpu::Color::BLACK))],
            depth_stencil_attachment: None,
            timestamp_writes: ctx.timestamps("material"),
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
