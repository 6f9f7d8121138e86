//! Debug views: one G-buffer or support buffer (albedo, normals, depth, velocity, light, SSAO,
//! bloom) drawn over the final frame in a displayable form. WGSL in `shaders/debug_view.wgsl`.

use super::super::features::DebugView;
use super::super::framework::bind::{self, filterable, unfilterable};
use super::super::framework::inputs::TargetInputs;
use super::super::framework::{FrameCtx, Fullscreen, GBUFFER_WGSL, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{LDR_FORMAT, SharedLayouts, Targets};

/// The debug-view pass.
#[derive(Debug)]
pub struct DebugViewPass {
    pipeline: wgpu::RenderPipeline,
    /// The light buffer, SSAO and bloom (sampled linearly) and the view's mode.
    inputs: TargetInputs,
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
        let params = bind::uniform_buffer(device, "debug view params", &[0; 16]);
        let inputs = TargetInputs::new(
            device,
            "debug view inputs",
            &[unfilterable(0), filterable(1), filterable(2)],
            Some(params),
            |t| vec![&t.light.view, &t.ssao.view, &t.bloom.view],
            targets,
        );
        let module = pass_shader!(device, "debug_view", [GBUFFER_WGSL]);
        let groups = shared.with_gbuffer(&inputs.layout);
        let pipeline = Fullscreen::new("debug view", &module, &groups).build(device, LDR_FORMAT);
        Self { pipeline, inputs }
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.inputs.resize(&gpu.device, targets);
    }

    /// Uploads the selected view.
    pub fn prepare(&self, gpu: &Gpu, view: Option<DebugView>) {
        if let (Some(v), Some(params)) = (view, self.inputs.params()) {
            gpu.queue
                .write_buffer(params, 0, bytemuck::cast_slice(&[mode(v), 0, 0, 0]));
        }
    }

    /// Replaces `Targets::output` with the view.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let groups = [&t.gbuffer_bind_group, &self.inputs.bind_group];
        let (out, black) = (&t.output.view, Some(wgpu::Color::BLACK));
        ctx.fullscreen(encoder, "debug_view", &self.pipeline, &groups, out, black);
    }
}
