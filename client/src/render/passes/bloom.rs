//! The bloom pass (thesis §7.7): a quarter-resolution bright pass (4×4 average, thesis
//! luminance, threshold, strength) into `Targets::bloom`, a 5×5 smoothing as two separable
//! passes, and the additive composite onto the HDR frame. WGSL in `shaders/bloom.wgsl`.

use super::super::gpu::Gpu;
use super::super::post::{fullscreen_entry_pipeline, uniform_buffer};
use super::super::targets::{self, HDR_FORMAT, SharedLayouts, Target, Targets};
use super::super::{FrameCtx, shader_module};
use super::{color_attachment, linear_clamp_sampler};

/// Bloom tunables (thesis `bloomLumaThresold`, `bloomStrength`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BloomSettings {
    /// Luminance (`dot(c, (0.3, 0.56, 0.2))` of the 4×4 mean) below which nothing blooms.
    pub threshold: f32,
    /// Overall intensity.
    pub strength: f32,
}

impl Default for BloomSettings {
    fn default() -> Self {
        Self {
            threshold: 1.0,
            strength: 0.6,
        }
    }
}

/// The bloom pass.
#[derive(Debug)]
pub struct BloomPass {
    bright: wgpu::RenderPipeline,
    blur_h: wgpu::RenderPipeline,
    blur_v: wgpu::RenderPipeline,
    add: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    params: wgpu::Buffer,
    settings: BloomSettings,
    /// Quarter-resolution partner of `Targets::bloom` for the separable blur.
    temp: Target,
    /// Bright pass input, one per HDR slot.
    from_hdr: [wgpu::BindGroup; 2],
    from_bloom: wgpu::BindGroup,
    from_temp: wgpu::BindGroup,
}

fn gpu_params(s: &BloomSettings) -> [f32; 4] {
    [s.threshold, s.strength.max(0.0), 0.0, 0.0]
}

impl BloomPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("bloom inputs"),
            entries: &[
                targets::uniform_entry(0),
                targets::filterable(1),
                targets::sampler_entry(2, true),
            ],
        });
        let module = shader_module(
            device,
            "bloom.wgsl",
            include_str!("../../../../shaders/bloom.wgsl"),
        );
        let layouts = [Some(&shared.frame), Some(&layout)];
        let pipe = |label: &str, entry: &str, blend: Option<wgpu::BlendState>| {
            fullscreen_entry_pipeline(device, label, &module, entry, &layouts, HDR_FORMAT, blend)
        };
        let additive = wgpu::BlendState {
            color: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::One,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
            alpha: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::Zero,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
        };
        let bright = pipe("bloom bright", "fs_bright", None);
        let blur_h = pipe("bloom blur h", "fs_blur_h", None);
        let blur_v = pipe("bloom blur v", "fs_blur_v", None);
        let add = pipe("bloom add", "fs_add", Some(additive));
        let settings = BloomSettings::default();
        let params = uniform_buffer(
            device,
            "bloom params",
            bytemuck::cast_slice(&gpu_params(&settings)),
        );
        let sampler = linear_clamp_sampler(device);
        let temp = Self::make_temp(device, targets);
        let (from_hdr, from_bloom, from_temp) =
            Self::bind_all(device, &layout, &params, &sampler, targets, &temp);
        Self {
            bright,
            blur_h,
            blur_v,
            add,
            layout,
            sampler,
            params,
            settings,
            temp,
            from_hdr,
            from_bloom,
            from_temp,
        }
    }

    fn make_temp(device: &wgpu::Device, targets: &Targets) -> Target {
        let size = (targets.width.div_ceil(4), targets.height.div_ceil(4));
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
        Target::new(device, "bloom blur temp", size, HDR_FORMAT, usage)
    }

    fn bind_all(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        params: &wgpu::Buffer,
        sampler: &wgpu::Sampler,
        t: &Targets,
        temp: &Target,
    ) -> ([wgpu::BindGroup; 2], wgpu::BindGroup, wgpu::BindGroup) {
        let bind = |view: &wgpu::TextureView| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("bloom inputs"),
                layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: params.as_entire_binding(),
                    },
                    targets::tex(1, view),
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::Sampler(sampler),
                    },
                ],
            })
        };
        (
            [bind(&t.hdr[0].view), bind(&t.hdr[1].view)],
            bind(&t.bloom.view),
            bind(&temp.view),
        )
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        let device = &gpu.device;
        self.temp = Self::make_temp(device, targets);
        (self.from_hdr, self.from_bloom, self.from_temp) = Self::bind_all(
            device,
            &self.layout,
            &self.params,
            &self.sampler,
            targets,
            &self.temp,
        );
    }

    pub fn settings(&self) -> &BloomSettings {
        &self.settings
    }

    pub fn set_settings(&mut self, gpu: &Gpu, settings: BloomSettings) {
        self.settings = settings;
        gpu.queue.write_buffer(
            &self.params,
            0,
            bytemuck::cast_slice(&gpu_params(&settings)),
        );
    }

    /// Fills `Targets::bloom` from the current HDR frame and adds it back onto that frame.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let slot = ctx.hdr_current.min(1);
        // Every step overwrites its whole target (or blends onto the frame): no clears.
        let steps: [(
            &'static str,
            &wgpu::RenderPipeline,
            &wgpu::BindGroup,
            &wgpu::TextureView,
        ); 4] = [
            (
                "bloom bright",
                &self.bright,
                &self.from_hdr[slot],
                &t.bloom.view,
            ),
            (
                "bloom blur h",
                &self.blur_h,
                &self.from_bloom,
                &self.temp.view,
            ),
            ("bloom blur v", &self.blur_v, &self.from_temp, &t.bloom.view),
            ("bloom add", &self.add, &self.from_bloom, &t.hdr[slot].view),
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
            pass.set_bind_group(1, bind_group, &[]);
            pass.draw(0..3, 0..1);
        }
    }

    /// Writes an empty bloom buffer (bloom off), so the debug view shows black.
    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        super::super::frame::clear_target(
            encoder,
            &ctx.targets.bloom.view,
            wgpu::Color::TRANSPARENT,
        );
    }
}
