//! Presenting: copies the finished output frame (HUD included) into a window's swapchain image
//! with a full-screen pass, because the swapchain's format is the platform's choice (BGRA on
//! X11) and a texture copy needs identical formats. WGSL in `shaders/present.wgsl`.

use super::super::framework::bind::{self, unfilterable};
use super::super::framework::{Fullscreen, color_attachment, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::Targets;

/// The present pass, built for one swapchain view format.
#[derive(Debug)]
pub struct PresentPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    bind_group: wgpu::BindGroup,
    format: wgpu::TextureFormat,
}

impl PresentPass {
    /// `format` is the view format the swapchain image is rendered through (its sRGB variant).
    pub fn new(gpu: &Gpu, targets: &Targets, format: wgpu::TextureFormat) -> Self {
        let device = &gpu.device;
        let layout = bind::layout(device, "present input", &[unfilterable(0)]);
        let module = pass_shader!(device, "present");
        let pipeline = Fullscreen::new("present", &module, &[Some(&layout)]).build(device, format);
        let bind_group = Self::bind(device, &layout, targets);
        Self {
            pipeline,
            layout,
            bind_group,
            format,
        }
    }

    fn bind(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        targets: &Targets,
    ) -> wgpu::BindGroup {
        bind::group(
            device,
            "present input",
            layout,
            &[bind::tex(0, &targets.output.view)],
        )
    }

    /// The swapchain view format this pass writes.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// Rebinds the output frame after the renderer's targets were recreated.
    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.bind_group = Self::bind(&gpu.device, &self.layout, targets);
    }

    /// Draws the output frame into `target` (the same size as the frame).
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, target: &wgpu::TextureView) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("present"),
            color_attachments: &[color_attachment(target, Some(wgpu::Color::BLACK))],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.draw(0..3, 0..1);
    }
}
