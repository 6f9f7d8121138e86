//! [`HdrFilter`]: a fullscreen pass over the current HDR frame that also reads the G-buffer
//! (edge AA, motion blur): one pipeline with the frame uniforms, the G-buffer and its
//! [`ParamsInput`] (bound once per HDR slot in `new`/`resize`), writing one target.

use super::super::targets::{SharedLayouts, Targets};
use super::bind::ParamsInput;
use super::ctx::FrameCtx;
use super::pipeline::Fullscreen;

/// A fullscreen pass reading the G-buffer and the current HDR slot, with tunables `S`.
#[derive(Debug)]
pub struct HdrFilter<S, const N: usize> {
    pipeline: wgpu::RenderPipeline,
    pub input: ParamsInput<S, N>,
    /// Reads HDR slot i.
    bind_groups: [wgpu::BindGroup; 2],
}

fn hdr_views(targets: &Targets) -> [&wgpu::TextureView; 2] {
    [&targets.hdr[0].view, &targets.hdr[1].view]
}

impl<S, const N: usize> HdrFilter<S, N> {
    /// The pipeline `label` runs `fs_main` of `module` into `format`.
    pub fn new(
        device: &wgpu::Device,
        shared: &SharedLayouts,
        label: &str,
        module: &wgpu::ShaderModule,
        format: wgpu::TextureFormat,
        input: ParamsInput<S, N>,
        targets: &Targets,
    ) -> Self {
        let groups = shared.with_gbuffer(&input.layout);
        let pipeline = Fullscreen::new(label, module, &groups).build(device, format);
        let bind_groups = input.bind_each(device, hdr_views(targets));
        Self {
            pipeline,
            input,
            bind_groups,
        }
    }

    /// Rebinds the HDR slots after the targets were recreated.
    pub fn resize(&mut self, device: &wgpu::Device, targets: &Targets) {
        self.bind_groups = self.input.bind_each(device, hdr_views(targets));
    }

    /// Filters `Targets::hdr[ctx.hdr_current]` into `out` in a pass named `label`.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        label: &'static str,
        out: &wgpu::TextureView,
    ) {
        let input = &self.bind_groups[ctx.hdr_current.min(1)];
        let groups = [&ctx.targets.gbuffer_bind_group, input];
        ctx.fullscreen(encoder, label, &self.pipeline, &groups, out, None);
    }
}
