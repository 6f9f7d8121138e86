//! [`FrameCtx`], what a pass gets while encoding (see the pass convention in `render/mod.rs`),
//! and the render passes it opens: timed by name, and the fullscreen draw most post passes are.

use super::super::camera::FrameUniforms;
use super::super::gpu::Gpu;
use super::super::profiler::Profiler;
use super::super::targets::{SharedLayouts, Targets};
use super::attach::color_attachment;

/// What a pass gets while encoding.
#[derive(Debug, Clone, Copy)]
pub struct FrameCtx<'a> {
    pub gpu: &'a Gpu,
    pub targets: &'a Targets,
    pub layouts: &'a SharedLayouts,
    /// Group 0 of every pipeline.
    pub frame_bind_group: &'a wgpu::BindGroup,
    pub uniforms: &'a FrameUniforms,
    /// The slot of `Targets::hdr` holding the current HDR frame.
    pub hdr_current: usize,
    pub profiler: Option<&'a Profiler>,
}

impl<'a> FrameCtx<'a> {
    /// Timestamp writes for a render pass named `label`, when profiling.
    pub fn timestamps(&self, label: &'static str) -> Option<wgpu::RenderPassTimestampWrites<'a>> {
        self.profiler.and_then(|p| p.timestamps(label))
    }

    /// Begins a render pass named (and timed as) `label`.
    pub fn pass<'e>(
        &self,
        encoder: &'e mut wgpu::CommandEncoder,
        label: &'static str,
        colors: &[Option<wgpu::RenderPassColorAttachment<'_>>],
        depth: Option<wgpu::RenderPassDepthStencilAttachment<'_>>,
    ) -> wgpu::RenderPass<'e> {
        encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some(label),
            color_attachments: colors,
            depth_stencil_attachment: depth,
            timestamp_writes: self.timestamps(label),
            occlusion_query_set: None,
            multiview_mask: None,
        })
    }

    /// One fullscreen triangle in a pass of its own, named and timed `label`: `pipeline` with
    /// the frame uniforms at group 0 and `groups` from group 1, into `out` (cleared to `clear`,
    /// or loaded when `None`).
    pub fn fullscreen(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        label: &'static str,
        pipeline: &wgpu::RenderPipeline,
        groups: &[&wgpu::BindGroup],
        out: &wgpu::TextureView,
        clear: Option<wgpu::Color>,
    ) {
        let mut pass = self.pass(encoder, label, &[color_attachment(out, clear)], None);
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, self.frame_bind_group, &[]);
        for (i, group) in groups.iter().enumerate() {
            pass.set_bind_group(i as u32 + 1, *group, &[]);
        }
        pass.draw(0..3, 0..1);
    }

    /// Fullscreen steps run in order (see [`FrameCtx::fullscreen`]), each `(label, pipeline,
    /// its own group, output)` after the `shared` groups, loading its output.
    pub fn fullscreen_steps(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        shared: &[&wgpu::BindGroup],
        steps: &[FullscreenStep<'_>],
    ) {
        for &(label, pipeline, own, out) in steps {
            let mut groups = shared.to_vec();
            groups.push(own);
            self.fullscreen(encoder, label, pipeline, &groups, out, None);
        }
    }
}

/// One step of [`FrameCtx::fullscreen_steps`]: label, pipeline, the step's own group, output.
pub type FullscreenStep<'a> = (
    &'static str,
    &'a wgpu::RenderPipeline,
    &'a wgpu::BindGroup,
    &'a wgpu::TextureView,
);
