//! Tonemapping: the HDR frame through exposure and a filmic curve into an sRGB target. WGSL in
//! `shaders/tonemap.wgsl`.

use super::super::framework::bind::{self, unfilterable};
use super::super::framework::{FrameCtx, Fullscreen, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{LDR_FORMAT, SharedLayouts, Targets};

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
        let layout = bind::layout(device, "tonemap input", &[unfilterable(0)]);
        let module = pass_shader!(device, "tonemap");
        let pipeline = Fullscreen::new("tonemap", &module, &[Some(&shared.frame), Some(&layout)])
            .build(device, LDR_FORMAT);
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
            bind::group(
                device,
                "tonemap input",
                layout,
                &[bind::tex(0, &t.hdr[i].view)],
            )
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
        let input = &self.bind_groups[ctx.hdr_current.min(1)];
        ctx.fullscreen(
            encoder,
            "tonemap",
            &self.pipeline,
            &[input],
            out,
            Some(wgpu::Color::BLACK),
        );
    }
}
