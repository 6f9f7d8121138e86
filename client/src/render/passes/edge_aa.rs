//! The edge anti-aliasing pass: depth discontinuities and creases (breaks in the depth slope,
//! found from the second difference of the depth buffer, which is affine in screen space on a
//! plane) mark the geometric edges; only those pixels are blended toward a blur of their
//! 4-neighbourhood in the tonemapped frame. Detection reads just the depth cross (two gathers),
//! the blur four plain loads. The pass also tonemaps: it reads the current HDR frame, puts each
//! texel it uses through the display transform, and writes `Targets::output` (so a frame with
//! edge AA runs no separate tonemap pass). WGSL in `shaders/edge_aa.wgsl`.

use super::super::framework::bind::ParamsInput;
use super::super::framework::filter::HdrFilter;
use super::super::framework::{FrameCtx, GBUFFER_WGSL, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{LDR_FORMAT, SharedLayouts, Targets};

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

/// The edge AA pass: its parameters and the HDR frame (the depth cross is read from the
/// G-buffer with plain loads).
#[derive(Debug)]
pub struct EdgeAaPass {
    filter: HdrFilter<EdgeAaSettings, 4>,
}

impl EdgeAaPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let settings = EdgeAaSettings::default();
        let input = ParamsInput::new(device, "edge aa", settings, gpu_params, false, None);
        let module = pass_shader!(device, "edge_aa", [GBUFFER_WGSL]);
        let filter = HdrFilter::new(
            device, shared, "edge aa", &module, LDR_FORMAT, input, targets,
        );
        Self { filter }
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.filter.resize(&gpu.device, targets);
    }

    /// The edge thresholds and strength in use.
    pub fn settings(&self) -> &EdgeAaSettings {
        self.filter.input.settings()
    }

    pub fn set_settings(&mut self, gpu: &Gpu, settings: EdgeAaSettings) {
        self.filter.input.set(&gpu.queue, settings);
    }

    /// Tonemaps `Targets::hdr[ctx.hdr_current]` into `Targets::output`, smoothing its edges.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let out = &ctx.targets.output.view;
        self.filter.encode(encoder, ctx, "tonemap + edge aa", out);
    }
}
