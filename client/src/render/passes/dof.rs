//! The depth-of-field pass: the blurred frame (the HDR frame at quarter resolution through a
//! separable Gaussian), then a full-resolution blend between the sharp and the blurred frame by
//! each pixel's circle of confusion around the focus distance (set, or auto focus on the
//! centre of the screen), done in place on the current HDR slot by the blend unit (in-focus
//! pixels are not written). WGSL in `shaders/dof.wgsl`.

use super::super::gpu::Gpu;
use super::super::post::{fullscreen_entry_pipeline, uniform_buffer};
use super::super::targets::{self, HDR_FORMAT, SharedLayouts, Target, Targets};
use super::super::{FrameCtx, shader_module};
use super::{color_attachment, linear_clamp_sampler};

/// Depth-of-field tunables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DofSettings {
    /// Distance in focus (m); `None` focuses on whatever is at the centre of the screen.
    pub focus_distance: Option<f32>,
    /// Half-width of the sharp band around the focus distance (m).
    pub focus_band: f32,
    /// Distance over which the blur ramps up past the band (m).
    pub transition: f32,
    /// Largest blend toward the blurred frame (0..1).
    pub max_blur: f32,
}

impl Default for DofSettings {
    /// A gentle game setting: sharp within 25 m of the focus, full blur 60 m beyond.
    fn default() -> Self {
        Self {
            focus_distance: None,
            focus_band: 25.0,
            transition: 60.0,
            max_blur: 0.8,
        }
    }
}

fn gpu_params(s: &DofSettings) -> [f32; 4] {
    [
        s.focus_distance
            .filter(|f| f.is_finite())
            .map_or(-1.0, |f| f.max(0.0)),
        s.focus_band.max(0.0),
        s.transition.max(1e-3),
        s.max_blur.clamp(0.0, 1.0),
    ]
}

fn common_entries<'a>(
    params: &'a wgpu::Buffer,
    sampler: &'a wgpu::Sampler,
    src: &'a wgpu::TextureView,
) -> Vec<wgpu::BindGroupEntry<'a>> {
    vec![
        wgpu::BindGroupEntry {
            binding: 0,
            resource: params.as_entire_binding(),
        },
        targets::tex(1, src),
        wgpu::BindGroupEntry {
            binding: 2,
            resource: wgpu::BindingResource::Sampler(sampler),
        },
    ]
}

/// The frame-size resources of the depth-of-field pass.
#[derive(Debug)]
struct DofBindings {
    /// The blurred frame (quarter resolution) and its blur partner.
    blurred: Target,
    temp: Target,
    /// Source = HDR slot i.
    down_from_hdr: [wgpu::BindGroup; 2],
    from_blurred: wgpu::BindGroup,
    from_temp: wgpu::BindGroup,
}

/// The depth-of-field pass.
#[derive(Debug)]
pub struct DofPass {
    down: wgpu::RenderPipeline,
    blur_h: wgpu::RenderPipeline,
    blur_v: wgpu::RenderPipeline,
    composite: wgpu::RenderPipeline,
    blur_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    params: wgpu::Buffer,
    settings: DofSettings,
    /// Targets and bind groups for the current size (always `Some` after `new`).
    bind: Option<DofBindings>,
}

impl DofPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let blur_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("dof blur inputs"),
            entries: &[
                targets::uniform_entry(0),
                targets::filterable(1),
                targets::sampler_entry(2, true),
            ],
        });
        let module = shader_module(
            device,
            "dof.wgsl",
            include_str!("../../../../shaders/dof.wgsl"),
        );
        let pipe = |label: &str, entry: &str, layout: &wgpu::BindGroupLayout| {
            let layouts = [Some(&shared.frame), Some(&shared.gbuffer), Some(layout)];
            fullscreen_entry_pipeline(device, label, &module, entry, &layouts, HDR_FORMAT, None)
        };
        let down = pipe("dof downsample", "fs_down", &blur_layout);
        let blur_h = pipe("dof blur h", "fs_blur_h", &blur_layout);
        let blur_v = pipe("dof blur v", "fs_blur_v", &blur_layout);
        // mix(sharp, blurred, coc) with the HDR frame's alpha kept.
        let blend = wgpu::BlendState {
            color: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::SrcAlpha,
                dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                operation: wgpu::BlendOperation::Add,
            },
            alpha: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::Zero,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
        };
        let composite = fullscreen_entry_pipeline(
            device,
            "dof",
            &module,
            "fs_main",
            &[
                Some(&shared.frame),
                Some(&shared.gbuffer),
                Some(&blur_layout),
            ],
            HDR_FORMAT,
            Some(blend),
        );
        let settings = DofSettings::default();
        let params = uniform_buffer(
            device,
            "dof params",
            bytemuck::cast_slice(&gpu_params(&settings)),
        );
        let sampler = linear_clamp_sampler(device);
        let mut pass = Self {
            down,
            blur_h,
            blur_v,
            composite,
            bind: None,
            blur_layout,
            sampler,
            params,
            settings,
        };
        pass.resize(gpu, targets);
        pass
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        let device = &gpu.device;
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
        let (w, h) = targets.size();
        let quarter = (w.div_ceil(4), h.div_ceil(4));
        let blurred = Target::new(device, "blurred frame", quarter, HDR_FORMAT, usage);
        let temp = Target::new(device, "blurred frame temp", quarter, HDR_FORMAT, usage);
        let params = &self.params;
        let sampler = &self.sampler;
        let blur_group = |src: &wgpu::TextureView| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("dof blur inputs"),
                layout: &self.blur_layout,
                entries: &common_entries(params, sampler, src),
            })
        };
        let bind = DofBindings {
            down_from_hdr: [
                blur_group(&targets.hdr[0].view),
                blur_group(&targets.hdr[1].view),
            ],
            from_blurred: blur_group(&blurred.view),
            from_temp: blur_group(&temp.view),
            blurred,
            temp,
        };
        self.bind = Some(bind);
    }

    pub fn settings(&self) -> &DofSettings {
        &self.settings
    }

    pub fn set_settings(&mut self, gpu: &Gpu, settings: DofSettings) {
        self.settings = settings;
        gpu.queue.write_buffer(
            &self.params,
            0,
            bytemuck::cast_slice(&gpu_params(&settings)),
        );
    }

    /// The blurred frame of the last encoded frame (quarter resolution, HDR).
    pub fn blurred_frame(&self) -> Option<&Target> {
        self.bind.as_ref().map(|b| &b.blurred)
    }

    /// Builds the blurred frame from `Targets::hdr[ctx.hdr_current]` and blends it into that
    /// slot by the circle of confusion; returns the slot (unchanged).
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) -> usize {
        let from = ctx.hdr_current.min(1);
        let t = ctx.targets;
        let Some(b) = &self.bind else {
            return from;
        };
        // Each step reads one texture and writes another; the composite reads the blurred
        // frame and blends into the HDR frame it was made from.
        let steps: [(
            &'static str,
            &wgpu::RenderPipeline,
            &wgpu::BindGroup,
            &wgpu::TextureView,
        ); 4] = [
            (
                "dof downsample",
                &self.down,
                &b.down_from_hdr[from],
                &b.blurred.view,
            ),
            ("dof blur h", &self.blur_h, &b.from_blurred, &b.temp.view),
            ("dof blur v", &self.blur_v, &b.from_temp, &b.blurred.view),
            ("dof", &self.composite, &b.from_blurred, &t.hdr[from].view),
        ];
        for (label, pipeline, bind_group, out) in steps {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some(label),
                color_attachments: &[color_attachment(out, None)],
                depth_stencil_attachment: None,
                timestamp_writes: ctx.timestamps(label),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, ctx.frame_bind_group, &[]);
            pass.set_bind_group(1, &t.gbuffer_bind_group, &[]);
            pass.set_bind_group(2, bind_group, &[]);
            pass.draw(0..3, 0..1);
        }
        from
    }
}
