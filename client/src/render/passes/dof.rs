//! The depth-of-field pass: the blurred frame (the HDR frame at quarter resolution through a
//! separable Gaussian), then a full-resolution blend between the sharp and the blurred frame by
//! each pixel's circle of confusion around the focus distance (set, or auto focus on the
//! centre of the screen), done in place on the current HDR slot by the blend unit (in-focus
//! pixels are not written). WGSL in `shaders/dof.wgsl`.

use super::super::framework::bind::ParamsInput;
use super::super::framework::pipeline::blend_keeping_alpha;
use super::super::framework::{FrameCtx, Fullscreen, GBUFFER_WGSL, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{HDR_FORMAT, SharedLayouts, Target, Targets};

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
    /// The parameters, one input and a linear clamp sampler.
    input: ParamsInput<DofSettings, 4>,
    /// Targets and bind groups for the current size (always `Some` after `new`).
    bind: Option<DofBindings>,
}

impl DofPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let input = ParamsInput::sampled(device, "dof", DofSettings::default(), gpu_params);
        let module = pass_shader!(device, "dof", [GBUFFER_WGSL]);
        let groups = shared.with_gbuffer(&input.layout);
        let pipe = |label, entry| Fullscreen::new(label, &module, &groups).entry(entry);
        let build = |label, entry| pipe(label, entry).build(device, HDR_FORMAT);
        // mix(sharp, blurred, coc) with the HDR frame's alpha kept.
        let blend = blend_keeping_alpha(
            wgpu::BlendFactor::SrcAlpha,
            wgpu::BlendFactor::OneMinusSrcAlpha,
        );
        let mut pass = Self {
            bind: None,
            composite: pipe("dof", "fs_main")
                .blend(blend)
                .build(device, HDR_FORMAT),
            down: build("dof downsample", "fs_down"),
            blur_h: build("dof blur h", "fs_blur_h"),
            blur_v: build("dof blur v", "fs_blur_v"),
            input,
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
        let views = [
            &targets.hdr[0].view,
            &targets.hdr[1].view,
            &blurred.view,
            &temp.view,
        ];
        let [hdr0, hdr1, from_blurred, from_temp] = self.input.bind_each(device, views);
        self.bind = Some(DofBindings {
            down_from_hdr: [hdr0, hdr1],
            from_blurred,
            from_temp,
            blurred,
            temp,
        });
    }

    /// The focus and blur in use.
    pub fn settings(&self) -> &DofSettings {
        self.input.settings()
    }

    pub fn set_settings(&mut self, gpu: &Gpu, settings: DofSettings) {
        self.input.set(&gpu.queue, settings);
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
        let steps = [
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
        ctx.fullscreen_steps(encoder, &[&t.gbuffer_bind_group], &steps);
        from
    }
}
