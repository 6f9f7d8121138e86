//! The edge anti-aliasing pass: depth discontinuities and creases (breaks in the depth slope,
//! found from the second difference of the depth buffer, which is affine in screen space on a
//! plane) mark the geometric edges; only those pixels are blended toward a blur of their
//! 4-neighbourhood in the tonemapped frame. Detection reads just the depth cross (two gathers),
//! the blur four plain loads. The pass also tonemaps: it reads the current HDR frame, puts each
//! texel it uses through the display transform, and writes `Targets::output` (so a frame with
//! edge AA runs no separate tonemap pass). WGSL in `shaders/edge_aa.wgsl`.

use super::super::gpu::Gpu;
use super::super::post::{fullscreen_entry_pipeline, uniform_buffer};
use super::super::targets::{self, LDR_FORMAT, SharedLayouts, Targets};
use super::super::{FrameCtx, shader_module};
use super::color_attachment;

/// Edge detection tunables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeAaSettings {
    /// Relative view-depth difference to a neighbour that makes an edge.
    pub depth_threshold: f32,
    /// Surfaces meeting with normals whose dot product is below this make an edge (a crease),
    /// measured as a change of depth slope above `tan(acos(normal_threshold))` per radian of
    /// view angle.
    pub normal_threshold: f32,
    /// Blend toward the blur at a full edge (0..1).
    pub strength: f32,
}

impl Default for EdgeAaSettings {
    fn default() -> Self {
        Self {
            depth_threshold: 0.04,
            normal_threshold: 0.8,
            strength: 1.0,
        }
    }
}

/// The depth-slope change of a crease between surfaces whose normals have dot product `t`:
/// `tan(acos(t))` (clamped to 1000 for `t` near or below 0).
fn crease_slope(t: f32) -> f32 {
    let t = if t.is_nan() {
        EdgeAaSettings::default().normal_threshold
    } else {
        t
    };
    let t = t.clamp(1e-3, 1.0);
    (1.0 - t * t).max(0.0).sqrt() / t
}

fn gpu_params(s: &EdgeAaSettings) -> [f32; 4] {
    [
        s.depth_threshold.max(0.0),
        crease_slope(s.normal_threshold),
        s.strength.clamp(0.0, 1.0),
        0.0,
    ]
}

/// The edge AA pass.
#[derive(Debug)]
pub struct EdgeAaPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    /// Nearest clamp-to-edge, for the depth gathers.
    sampler: wgpu::Sampler,
    params: wgpu::Buffer,
    settings: EdgeAaSettings,
    /// Reads HDR slot i.
    bind_groups: [wgpu::BindGroup; 2],
}

impl EdgeAaPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("edge aa inputs"),
            entries: &[
                targets::uniform_entry(0),
                targets::unfilterable(1),
                targets::sampler_entry(2, false),
            ],
        });
        let module = shader_module(
            device,
            "edge_aa.wgsl",
            include_str!("../../../../shaders/edge_aa.wgsl"),
        );
        let pipeline = fullscreen_entry_pipeline(
            device,
            "edge aa",
            &module,
            "fs_main",
            &[Some(&shared.frame), Some(&shared.gbuffer), Some(&layout)],
            LDR_FORMAT,
            None,
        );
        let settings = EdgeAaSettings::default();
        let params = uniform_buffer(
            device,
            "edge aa params",
            bytemuck::cast_slice(&gpu_params(&settings)),
        );
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("edge aa nearest clamp"),
            ..Default::default()
        });
        let bind_groups = Self::bind(device, &layout, &params, &sampler, targets);
        Self {
            pipeline,
            layout,
            sampler,
            params,
            settings,
            bind_groups,
        }
    }

    fn bind(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        params: &wgpu::Buffer,
        sampler: &wgpu::Sampler,
        t: &Targets,
    ) -> [wgpu::BindGroup; 2] {
        [0, 1].map(|i| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("edge aa inputs"),
                layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: params.as_entire_binding(),
                    },
                    targets::tex(1, &t.hdr[i].view),
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::Sampler(sampler),
                    },
                ],
            })
        })
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.bind_groups = Self::bind(
            &gpu.device,
            &self.layout,
            &self.params,
            &self.sampler,
            targets,
        );
    }

    pub fn settings(&self) -> &EdgeAaSettings {
        &self.settings
    }

    pub fn set_settings(&mut self, gpu: &Gpu, settings: EdgeAaSettings) {
        self.settings = settings;
        gpu.queue.write_buffer(
            &self.params,
            0,
            bytemuck::cast_slice(&gpu_params(&settings)),
        );
    }

    /// Tonemaps `Targets::hdr[ctx.hdr_current]` into `Targets::output`, smoothing its edges.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("tonemap + edge aa"),
            color_attachments: &[color_attachment(&t.output.view, None)],
            depth_stencil_attachment: None,
            timestamp_writes: ctx.timestamps("tonemap + edge aa"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &t.gbuffer_bind_group, &[]);
        pass.set_bind_group(2, &self.bind_groups[ctx.hdr_current.min(1)], &[]);
        pass.draw(0..3, 0..1);
    }
}
