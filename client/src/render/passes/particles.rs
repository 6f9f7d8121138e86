//! The particles pass: the CPU particle system's instances ([`ParticleInstance`], from
//! `crate::scene::particles`) drawn forward into the HDR frame after the material pass as
//! camera-facing quads, additive or alpha blended (premultiplied), with a soft fade against
//! the G-buffer depth. WGSL in `shaders/particles.wgsl`.

use super::super::framework::bind::UniformGroup;
use super::super::framework::pipeline::{self, blend_keeping_alpha, color_target};
use super::super::framework::{FrameCtx, GBUFFER_WGSL, Pipeline, color_attachment, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{HDR_FORMAT, SharedLayouts, Targets};
use crate::scene::particles::ParticleInstance;

/// Most particles drawn in one frame (beyond it the farthest are dropped).
pub const MAX_PARTICLES: usize = 65_536;

/// The particles pass.
#[derive(Debug)]
pub struct ParticlesPass {
    pipeline: wgpu::RenderPipeline,
    params: UniformGroup,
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
        let softness = 0.3;
        let params = [softness, 0.0, 0.0, 0.0];
        let params = UniformGroup::new(device, "particle params", bytemuck::cast_slice(&params));
        let module = pass_shader!(device, "particles", [GBUFFER_WGSL]);
        let groups = shared.with_gbuffer(&params.layout);
        let layout = pipeline::layout(device, "particles", &groups);
        let premultiplied =
            blend_keeping_alpha(wgpu::BlendFactor::One, wgpu::BlendFactor::OneMinusSrcAlpha);
        let targets = [color_target(HDR_FORMAT, Some(premultiplied))];
        let pipeline = Pipeline::new("particles", &module, &layout)
            .vertex_buffer(ParticleInstance::layout())
            .topology(wgpu::PrimitiveTopology::TriangleStrip)
            .fragment("fs_main", &targets)
            .build(device);
        Self {
            pipeline,
            params,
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
        self.params.write(
            &gpu.queue,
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
        let out = color_attachment(&t.hdr[ctx.hdr_current.min(1)].view, None);
        let mut pass = ctx.pass(encoder, "particles", &[out], None);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &t.gbuffer_bind_group, &[]);
        pass.set_bind_group(2, &self.params.bind_group, &[]);
        pass.set_vertex_buffer(0, self.instances.slice(..));
        pass.draw(0..4, 0..self.count);
    }
}
