//! The particles pass: the CPU particle system's instances ([`ParticleInstance`], from
//! `crate::scene::particles`) drawn forward into the HDR frame after the material pass as
//! camera-facing quads, additive or alpha blended (premultiplied), with a soft fade against
//! the G-buffer depth. WGSL in `shaders/particles.wgsl`.

use super::super::gpu::Gpu;
use super::super::post::uniform_buffer;
use super::super::targets::{self, HDR_FORMAT, SharedLayouts, Targets};
use super::super::{FrameCtx, shader_module};
use super::color_attachment;
use crate::scene::particles::ParticleInstance;

/// Most particles drawn in one frame (beyond it the farthest are dropped).
pub const MAX_PARTICLES: usize = 65_536;

/// The particles pass.
#[derive(Debug)]
pub struct ParticlesPass {
    pipeline: wgpu::RenderPipeline,
    params: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    instances: wgpu::Buffer,
    count: u32,
    /// Soft fade distance in metres.
    softness: f32,
}

fn instance_buffer(device: &wgpu::Device, count: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("particle instances"),
        size: (count.max(256) * std::mem::size_of::<ParticleInstance>()) as u64,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl ParticlesPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, _targets: &Targets) -> Self {
        let device = &gpu.device;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("particle params"),
            entries: &[targets::uniform_entry(0)],
        });
        let softness = 0.3;
        let params = uniform_buffer(
            device,
            "particle params",
            bytemuck::cast_slice(&[softness, 0.0, 0.0, 0.0]),
        );
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("particle params"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: params.as_entire_binding(),
            }],
        });
        let module = shader_module(
            device,
            "particles.wgsl",
            include_str!("../../../../shaders/particles.wgsl"),
        );
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("particles"),
            bind_group_layouts: &[Some(&shared.frame), Some(&shared.gbuffer), Some(&layout)],
            immediate_size: 0,
        });
        let premultiplied = wgpu::BlendState {
            color: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::One,
                dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                operation: wgpu::BlendOperation::Add,
            },
            alpha: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::Zero,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
        };
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("particles"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(ParticleInstance::layout())],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleStrip,
                ..Default::default()
            },
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: HDR_FORMAT,
                    blend: Some(premultiplied),
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        Self {
            pipeline,
            params,
            bind_group,
            instances: instance_buffer(device, 256),
            count: 0,
            softness,
        }
    }

    /// Nothing frame-sized: the G-buffer is read through the shared bind group.
    pub fn resize(&mut self, _gpu: &Gpu, _targets: &Targets) {}

    /// Sets the soft-fade distance (metres, clamped to 0.01..=10).
    pub fn set_softness(&mut self, gpu: &Gpu, metres: f32) {
        self.softness = if metres.is_finite() {
            metres.clamp(0.01, 10.0)
        } else {
            0.3
        };
        gpu.queue.write_buffer(
            &self.params,
            0,
            bytemuck::cast_slice(&[self.softness, 0.0, 0.0, 0.0]),
        );
    }

    /// Uploads this frame's instances (sorted back to front by the particle system); at most
    /// [`MAX_PARTICLES`], the farthest (first) dropped.
    pub fn prepare(&mut self, gpu: &Gpu, instances: &[ParticleInstance]) {
        let instances = &instances[instances.len().saturating_sub(MAX_PARTICLES)..];
        let bytes = std::mem::size_of_val(instances) as u64;
        if bytes > self.instances.size() {
            self.instances = instance_buffer(&gpu.device, instances.len().next_power_of_two());
        }
        if !instances.is_empty() {
            gpu.queue
                .write_buffer(&self.instances, 0, bytemuck::cast_slice(instances));
        }
        self.count = instances.len() as u32;
    }

    /// Particles uploaded by the last [`ParticlesPass::prepare`].
    pub fn count(&self) -> u32 {
        self.count
    }

    /// Draws the prepared particles over `Targets::hdr[ctx.hdr_current]`.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        if self.count == 0 {
            return;
        }
        let t = ctx.targets;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("particles"),
            color_attachments: &[color_attachment(&t.hdr[ctx.hdr_current.min(1)].view, None)],
            depth_stencil_attachment: None,
            timestamp_writes: ctx.timestamps("particles"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &t.gbuffer_bind_group, &[]);
        pass.set_bind_group(2, &self.bind_group, &[]);
        pass.set_vertex_buffer(0, self.instances.slice(..));
        pass.draw(0..4, 0..self.count);
    }
}
