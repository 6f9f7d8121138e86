//! The material pass (thesis §7.1, §7.6): albedo × light + ambient + emissive with the SSAO
//! weighting, plus the specular term, into the HDR frame. WGSL in `shaders/material.wgsl`.

use super::super::framework::bind::{filterable, unfilterable};
use super::super::framework::inputs::TargetInputs;
use super::super::framework::{FrameCtx, Fullscreen, GBUFFER_WGSL, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{HDR_FORMAT, SharedLayouts, Targets};

/// The material pass.
#[derive(Debug)]
pub struct MaterialPass {
    pipeline: wgpu::RenderPipeline,
    /// The light buffer and the SSAO map, sampled linearly.
    inputs: TargetInputs,
}

impl MaterialPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let inputs = TargetInputs::new(
            device,
            "material inputs",
            &[unfilterable(0), filterable(1)],
            None,
            |t| vec![&t.light.view, &t.ssao.view],
            targets,
        );
        let module = pass_shader!(device, "material", [GBUFFER_WGSL]);
        let groups = shared.with_gbuffer(&inputs.layout);
        let pipeline = Fullscreen::new("material", &module, &groups).build(device, HDR_FORMAT);
        Self { pipeline, inputs }
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.inputs.resize(&gpu.device, targets);
    }

    /// Writes the lit frame into `Targets::hdr[0]`.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let groups = [&t.gbuffer_bind_group, &self.inputs.bind_group];
        let (out, black) = (&t.hdr[0].view, Some(wgpu::Color::BLACK));
        ctx.fullscreen(encoder, "material", &self.pipeline, &groups, out, black);
    }
}
