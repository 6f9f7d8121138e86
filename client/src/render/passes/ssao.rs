//! The SSAO pass (thesis §7.6): half-resolution ambient occlusion from depth and plane normals
//! with the thesis's occlusion formula, then a separable bilateral (depth-aware) filter into
//! `Targets::ssao`, which the material pass reads. WGSL in `shaders/ssao.wgsl`.

use super::super::gpu::Gpu;
use super::super::post::{fullscreen_entry_pipeline, fullscreen_override_pipeline, uniform_buffer};
use super::super::targets::{self, SSAO_FORMAT, SharedLayouts, Target, Targets};
use super::super::{FrameCtx, shader_module};
use super::color_attachment;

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
    layout: wgpu::BindGroupLayout,
    /// Kept to rebuild the occlusion pipeline when the sample count changes.
    module: wgpu::ShaderModule,
    pipeline_layouts: [wgpu::BindGroupLayout; 2],
    params: wgpu::Buffer,
    settings: SsaoSettings,
    /// Raw (ao, z) and horizontally filtered (ao, z), half resolution.
    raw: Target,
    filtered_h: Target,
    /// Reads `raw` (for the h filter) and `filtered_h` (for the v filter); the AO step binds
    /// the first (its input texture is unused).
    bind_raw: wgpu::BindGroup,
    bind_h: wgpu::BindGroup,
}

impl SsaoPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        let device = &gpu.device;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ssao inputs"),
            entries: &[targets::uniform_entry(0), targets::unfilterable(1)],
        });
        let module = shader_module(
            device,
            "ssao.wgsl",
            include_str!("../../../../shaders/ssao.wgsl"),
        );
        let layouts = [Some(&shared.frame), Some(&shared.gbuffer), Some(&layout)];
        let settings = SsaoSettings::default();
        let ao_pipeline = Self::ao_pipeline(device, &module, &layouts, settings.samples);
        let blur_h_pipeline = fullscreen_entry_pipeline(
            device,
            "ssao blur h",
            &module,
            "fs_blur_h",
            &layouts,
            AO_DEPTH_FORMAT,
            None,
        );
        let blur_v_pipeline = fullscreen_entry_pipeline(
            device,
            "ssao blur v",
            &module,
            "fs_blur_v",
            &layouts,
            SSAO_FORMAT,
            None,
        );
        let params = uniform_buffer(
            device,
            "ssao params",
            bytemuck::cast_slice(&settings.to_gpu()),
        );
        let (raw, filtered_h) = Self::make_targets(device, targets);
        let bind_raw = Self::bind(device, &layout, &params, &raw);
        let bind_h = Self::bind(device, &layout, &params, &filtered_h);
        Self {
            ao_pipeline,
            blur_h_pipeline,
            blur_v_pipeline,
            layout,
            module,
            pipeline_layouts: [shared.frame.clone(), shared.gbuffer.clone()],
            params,
            settings,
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
        layouts: &[Option<&wgpu::BindGroupLayout>],
        samples: u32,
    ) -> wgpu::RenderPipeline {
        let constants = [("SAMPLES", f64::from(samples_supported(samples)))];
        fullscreen_override_pipeline(
            device,
            "ssao",
            module,
            "fs_ao",
            layouts,
            AO_DEPTH_FORMAT,
            None,
            &constants,
        )
    }

    fn make_targets(device: &wgpu::Device, targets: &Targets) -> (Target, Target) {
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
        let half = targets.half_size();
        (
            Target::new(device, "ssao raw", half, AO_DEPTH_FORMAT, usage),
            Target::new(device, "ssao filtered h", half, AO_DEPTH_FORMAT, usage),
        )
    }

    fn bind(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        params: &wgpu::Buffer,
        input: &Target,
    ) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("ssao inputs"),
            layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: params.as_entire_binding(),
                },
                targets::tex(1, &input.view),
            ],
        })
    }

    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        let device = &gpu.device;
        (self.raw, self.filtered_h) = Self::make_targets(device, targets);
        self.bind_raw = Self::bind(device, &self.layout, &self.params, &self.raw);
        self.bind_h = Self::bind(device, &self.layout, &self.params, &self.filtered_h);
    }

    pub fn settings(&self) -> &SsaoSettings {
        &self.settings
    }

    /// Changes the tunables (uploaded now, used from the next encoded frame).
    pub fn set_settings(&mut self, gpu: &Gpu, settings: SsaoSettings) {
        if samples_supported(settings.samples) != samples_supported(self.settings.samples) {
            let [frame, gbuffer] = &self.pipeline_layouts;
            let layouts = [Some(frame), Some(gbuffer), Some(&self.layout)];
            self.ao_pipeline =
                Self::ao_pipeline(&gpu.device, &self.module, &layouts, settings.samples);
        }
        self.settings = settings;
        gpu.queue
            .write_buffer(&self.params, 0, bytemuck::cast_slice(&settings.to_gpu()));
    }

    /// Computes and filters the occlusion of the current G-buffer into `Targets::ssao`.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let steps: [(
            &'static str,
            &wgpu::RenderPipeline,
            &wgpu::BindGroup,
            &wgpu::TextureView,
        ); 3] = [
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
            pass.set_bind_group(1, &ctx.targets.gbuffer_bind_group, &[]);
            pass.set_bind_group(2, bind_group, &[]);
            pass.draw(0..3, 0..1);
        }
    }
}
