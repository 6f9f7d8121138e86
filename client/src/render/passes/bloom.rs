//! The bloom pass (thesis §7.7): a quarter-resolution bright pass (4×4 average, thesis
//! luminance, threshold, strength) into `Targets::bloom`, a 5×5 smoothing as two separable
//! passes, and the additive composite onto the HDR frame. WGSL in `shaders/bloom.wgsl`.

use super::super::framework::bind::ParamsInput;
use super::super::framework::pipeline::blend_keeping_alpha;
use super::super::framework::{FrameCtx, Fullscreen, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{HDR_FORMAT, SharedLayouts, Target, Targets};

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
    /// The parameters, one input and a linear clamp sampler.
    input: ParamsInput<BloomSettings, 4>,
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
        let input = ParamsInput::sampled(device, "bloom", BloomSettings::default(), gpu_params);
        let module = pass_shader!(device, "bloom");
        let groups = [Some(&shared.frame), Some(&input.layout)];
        let pipe = |label, entry| Fullscreen::new(label, &module, &groups).entry(entry);
        let build = |label, entry| pipe(label, entry).build(device, HDR_FORMAT);
        let additive = blend_keeping_alpha(wgpu::BlendFactor::One, wgpu::BlendFactor::One);
        let temp = Self::make_temp(device, targets);
        let [from_hdr0, from_hdr1, from_bloom, from_temp] =
            Self::bind_all(device, &input, targets, &temp);
        let add = pipe("bloom add", "fs_add").blend(additive);
        Self {
            bright: build("bloom bright", "fs_bright"),
            blur_h: build("bloom blur h", "fs_blur_h"),
            blur_v: build("bloom blur v", "fs_blur_v"),
            add: add.build(device, HDR_FORMAT),
            input,
            temp,
            from_hdr: [from_hdr0, from_hdr1],
            from_bloom,
            from_temp,
        }
    }

    fn make_temp(device: &wgpu::Device, targets: &Targets) -> Target {
        let size = (targets.width.div_ceil(4), targets.height.div_ceil(4));
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
        Target::new(device, "bloom blur temp", size, HDR_FORMAT, usage)
    }

    /// Groups reading HDR slot 0, slot 1, the bloom buffer and the blur partner.
    fn bind_all(
        device: &wgpu::Device,
        input: &ParamsInput<BloomSettings, 4>,
        t: &Targets,
        temp: &Target,
    ) -> [wgpu::BindGroup; 4] {
        let views = [&t.hdr[0].view, &t.hdr[1].view, &t.bloom.view, &temp.view];
        input.bind_each(device, views)
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        let device = &gpu.device;
        self.temp = Self::make_temp(device, targets);
        let [from_hdr0, from_hdr1, from_bloom, from_temp] =
            Self::bind_all(device, &self.input, targets, &self.temp);
        (self.from_hdr, self.from_bloom, self.from_temp) =
            ([from_hdr0, from_hdr1], from_bloom, from_temp);
    }

    /// The threshold and strength in use.
    pub fn settings(&self) -> &BloomSettings {
        self.input.settings()
    }

    pub fn set_settings(&mut self, gpu: &Gpu, settings: BloomSettings) {
        self.input.set(&gpu.queue, settings);
    }

    /// Fills `Targets::bloom` from the current HDR frame and adds it back onto that frame.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let slot = ctx.hdr_current.min(1);
        // Every step overwrites its whole target (or blends onto the frame): no clears.
        let steps = [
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
        ctx.fullscreen_steps(encoder, &[], &steps);
    }
}
