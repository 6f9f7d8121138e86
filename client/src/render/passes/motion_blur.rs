//! The motion blur pass (thesis §7.8, upgraded to a per-pixel velocity-direction blur as the
//! SPEC allows): the HDR frame averaged along each pixel's G-buffer velocity, ping-ponged into
//! the other HDR slot. WGSL in `shaders/motion_blur.wgsl`.

use super::super::framework::bind::ParamsInput;
use super::super::framework::filter::HdrFilter;
use super::super::framework::{FrameCtx, GBUFFER_WGSL, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{HDR_FORMAT, SharedLayouts, Targets};

/// Motion blur tunables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionBlurSettings {
    /// Fraction of the frame-to-frame motion the shutter is open for (0 = off, 1 = a full
    /// frame).
    pub shutter: f32,
    /// Longest blur in pixels.
    pub max_length_px: f32,
}

impl Default for MotionBlurSettings {
    fn default() -> Self {
        Self {
            shutter: 0.5,
            max_length_px: 24.0,
        }
    }
}

fn gpu_params(s: &MotionBlurSettings) -> [f32; 4] {
    [
        s.shutter.clamp(0.0, 4.0),
        s.max_length_px.clamp(1.0, 128.0),
        0.0,
        0.0,
    ]
}

/// The motion blur pass: its parameters and the HDR frame.
#[derive(Debug)]
pub struct MotionBlurPass {
    filter: HdrFilter<MotionBlurSettings, 4>,
}

impl MotionBlurPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let settings = MotionBlurSettings::default();
        let input = ParamsInput::new(device, "motion blur", settings, gpu_params, false, None);
        let module = pass_shader!(device, "motion_blur", [GBUFFER_WGSL]);
        let label = "motion blur";
        let filter = HdrFilter::new(device, shared, label, &module, HDR_FORMAT, input, targets);
        Self { filter }
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.filter.resize(&gpu.device, targets);
    }

    /// The shutter and blur length in use.
    pub fn settings(&self) -> &MotionBlurSettings {
        self.filter.input.settings()
    }

    pub fn set_settings(&mut self, gpu: &Gpu, settings: MotionBlurSettings) {
        self.filter.input.set(&gpu.queue, settings);
    }

    /// Blurs `Targets::hdr[ctx.hdr_current]` into the other slot; returns that slot.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) -> usize {
        let to = 1 - ctx.hdr_current.min(1);
        let out = &ctx.targets.hdr[to].view;
        self.filter.encode(encoder, ctx, "motion blur", out);
        to
    }
}
