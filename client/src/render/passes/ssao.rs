//! The SSAO pass (thesis §7.6): half-resolution ambient occlusion from depth and plane normals
//! with the thesis's occlusion formula, then a separable bilateral (depth-aware) filter into
//! `Targets::ssao`, which the material pass reads. WGSL in `shaders/ssao.wgsl`.

use super::super::framework::bind::ParamsInput;
use super::super::framework::{FrameCtx, Fullscreen, GBUFFER_WGSL, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{SSAO_FORMAT, SharedLayouts, Target, Targets};

/// The (ao, view z) intermediate at half resolution.
const AO_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg16Float;

/// Tunables of the occlusion estimate and its filter (names as in the thesis shader).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SsaoSettings {
    /// Kernel radius in metres (view space).
    pub radius: f32,
    /// `smoothstep(min_dist, max_dist, diff²)`: occluders closer than √min_dist count fully,
    /// beyond √max_dist not at all (m²).
    pub min_dist: f32,
    pub max_dist: f32,
    /// Depth differences at or below this (m) are not occlusion (self-occlusion guard).
    pub threshold: f32,
    /// Extra weight for distant fragments, reached at `depth_weight_distance` metres.
    pub depth_weight: f32,
    pub depth_weight_distance: f32,
    /// Scale of the occlusion term (`borderAdjust`).
    pub border_adjust: f32,
    /// Exponent of the occlusion term (`fParams.z`).
    pub strength: f32,
    /// Rays per fragment: 8, 12 or 16 (other values round down to one of these, at least 8).
    pub samples: u32,
    /// Bilateral filter half-width in half-resolution texels.
    pub filter_radius: u32,
    /// Depth differences are scaled by this over the view distance; weights drop past 0.5.
    pub filter_depth_sensitivity: f32,
}

impl Default for SsaoSettings {
    fn default() -> Self {
        Self {
            radius: 0.8,
            min_dist: 0.01,
            max_dist: 0.8,
            threshold: 0.02,
            depth_weight: 0.5,
            depth_weight_distance: 60.0,
            border_adjust: 1.6,
            strength: 1.0,
            samples: 8,
            filter_radius: 2,
            filter_depth_sensitivity: 10.0,
        }
    }
}

/// The ray counts the occlusion shader is unrolled for.
fn samples_supported(samples: u32) -> u32 {
    match samples {
        16.. => 16,
        12..=15 => 12,
        _ => 8,
    }
}

impl SsaoSettings {
    fn to_gpu(self) -> [f32; 12] {
        [
            self.radius,
            self.min_dist,
            self.max_dist,
            self.threshold,
            self.depth_weight,
            self.depth_weight_distance,
            self.border_adjust,
            self.strength,
            samples_supported(self.samples) as f32, // informational: the pipeline's SAMPLES is used
            self.filter_radius.min(6) as f32,
            self.filter_depth_sensitivity,
            0.0,
        ]
    }
}

/// The SSAO pass: occlusion, horizontal filter, vertical filter.
#[derive(Debug)]
pub struct SsaoPass {
    ao_pipeline: wgpu::RenderPipeline,
    blur_h_pipeline: wgpu::RenderPipeline,
    blur_v_pipeline: wgpu::RenderPipeline,
    /// The parameters and the (ao, z) texture being filtered.
    input: ParamsInput<SsaoSettings, 12>,
    /// Kept to rebuild the occlusion pipeline when the sample count changes.
    module: wgpu::ShaderModule,
    pipeline_layouts: [wgpu::BindGroupLayout; 2],
    /// Raw (ao, z) and horizontally filtered (ao, z), half resolution.
    raw: Target,
    filtered_h: Target,
    /// Reads `raw` (for the h filter) and `filtered_h` (for the v filter); the AO step binds
    /// the second (its input texture is unused).
    bind_raw: wgpu::BindGroup,
    bind_h: wgpu::BindGroup,
}

impl SsaoPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let settings = SsaoSettings::default();
        let input = ParamsInput::new(device, "ssao", settings, |s| s.to_gpu(), false, None);
        let module = pass_shader!(device, "ssao", [GBUFFER_WGSL]);
        let groups = shared.with_gbuffer(&input.layout);
        let ao_pipeline = Self::ao_pipeline(device, &module, &groups, settings.samples);
        let blur = |label, entry, format| {
            Fullscreen::new(label, &module, &groups)
                .entry(entry)
                .build(device, format)
        };
        let blur_h_pipeline = blur("ssao blur h", "fs_blur_h", AO_DEPTH_FORMAT);
        let blur_v_pipeline = blur("ssao blur v", "fs_blur_v", SSAO_FORMAT);
        let (raw, filtered_h) = Self::make_targets(device, targets);
        let [bind_raw, bind_h] = input.bind_each(device, [&raw.view, &filtered_h.view]);
        Self {
            ao_pipeline,
            blur_h_pipeline,
            blur_v_pipeline,
            input,
            module,
            pipeline_layouts: [shared.frame.clone(), shared.gbuffer.clone()],
            raw,
            filtered_h,
            bind_raw,
            bind_h,
        }
    }

    /// The occlusion pipeline for `samples` rays (the WGSL `SAMPLES` override: 8, 12 or 16).
    fn ao_pipeline(
        device: &wgpu::Device,
        module: &wgpu::ShaderModule,
        groups: &[Option<&wgpu::BindGroupLayout>],
        samples: u32,
    ) -> wgpu::RenderPipeline {
        let constants = [("SAMPLES", f64::from(samples_supported(samples)))];
        Fullscreen::new("ssao", module, groups)
            .entry("fs_ao")
            .constants(&constants)
            .build(device, AO_DEPTH_FORMAT)
    }

    fn make_targets(device: &wgpu::Device, targets: &Targets) -> (Target, Target) {
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
        let half = targets.half_size();
        (
            Target::new(device, "ssao raw", half, AO_DEPTH_FORMAT, usage),
            Target::new(device, "ssao filtered h", half, AO_DEPTH_FORMAT, usage),
        )
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        let device = &gpu.device;
        (self.raw, self.filtered_h) = Self::make_targets(device, targets);
        [self.bind_raw, self.bind_h] = self
            .input
            .bind_each(device, [&self.raw.view, &self.filtered_h.view]);
    }

    pub fn settings(&self) -> &SsaoSettings {
        self.input.settings()
    }

    /// Changes the tunables (uploaded now, used from the next encoded frame).
    pub fn set_settings(&mut self, gpu: &Gpu, settings: SsaoSettings) {
        if samples_supported(settings.samples) != samples_supported(self.settings().samples) {
            let [frame, gbuffer] = &self.pipeline_layouts;
            let groups = [Some(frame), Some(gbuffer), Some(&self.input.layout)];
            self.ao_pipeline =
                Self::ao_pipeline(&gpu.device, &self.module, &groups, settings.samples);
        }
        self.input.set(&gpu.queue, settings);
    }

    /// Computes and filters the occlusion of the current G-buffer into `Targets::ssao`.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let steps = [
            ("ssao", &self.ao_pipeline, &self.bind_h, &self.raw.view),
            (
                "ssao blur h",
                &self.blur_h_pipeline,
                &self.bind_raw,
                &self.filtered_h.view,
            ),
            (
                "ssao blur v",
                &self.blur_v_pipeline,
                &self.bind_h,
                &ctx.targets.ssao.view,
            ),
        ];
        ctx.fullscreen_steps(encoder, &[&ctx.targets.gbuffer_bind_group], &steps);
    }
}
