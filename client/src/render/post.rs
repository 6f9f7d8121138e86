//! The post-effect passes as one unit the frame calls at its four stages (SPEC §5 order):
//! SSAO after the G-buffer; the skybox, then (after the frame's transparent surfaces) particles
//! drawn forward after the material pass; bloom,
//! motion blur and depth of field on the HDR frame; edge AA, which tonemaps as it reads. Also the small
//! pipeline and buffer helpers those passes share.

use glam::Vec3;
use wgpu::util::DeviceExt as _;

use super::frame::{Features, FrameCtx, Renderer, clear_target};
use super::gpu::Gpu;
use super::passes::bloom::BloomPass;
use super::passes::dof::DofPass;
use super::passes::edge_aa::EdgeAaPass;
use super::passes::motion_blur::MotionBlurPass;
use super::passes::particles::ParticlesPass;
use super::passes::skybox::{SkySettings, SkyboxPass};
use super::passes::ssao::SsaoPass;
use super::targets::{SharedLayouts, Targets};
use crate::scene::particles::ParticleInstance;
use crate::scene::{Light, LightKind};

/// Which post effects a frame runs (a subset of the frame's feature switches).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PostFeatures {
    pub ssao: bool,
    pub skybox: bool,
    pub particles: bool,
    pub bloom: bool,
    pub motion_blur: bool,
    pub dof: bool,
    pub edge_aa: bool,
}

impl Default for PostFeatures {
    fn default() -> Self {
        Self {
            ssao: true,
            skybox: true,
            particles: true,
            bloom: true,
            motion_blur: true,
            dof: true,
            edge_aa: true,
        }
    }
}

impl Features {
    /// The post-effect switches of these features.
    pub fn post(&self) -> PostFeatures {
        PostFeatures {
            ssao: self.ssao,
            skybox: self.skybox,
            particles: self.particles,
            bloom: self.bloom,
            motion_blur: self.motion_blur,
            dof: self.dof,
            edge_aa: self.edge_aa,
        }
    }
}

impl Renderer {
    /// Uploads the particles the next frames draw (from
    /// [`crate::scene::particles::ParticleSystem::instances`], back to front).
    pub fn set_particles(&mut self, instances: &[ParticleInstance]) {
        self.post.particles.prepare(&self.gpu, instances);
    }
}

/// Every post-effect pass.
#[derive(Debug)]
pub struct PostEffects {
    pub ssao: SsaoPass,
    pub skybox: SkyboxPass,
    pub particles: ParticlesPass,
    pub bloom: BloomPass,
    pub motion_blur: MotionBlurPass,
    pub dof: DofPass,
    pub edge_aa: EdgeAaPass,
}

impl PostEffects {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self {
        Self {
            ssao: SsaoPass::new(gpu, shared, targets),
            skybox: SkyboxPass::new(gpu, shared, targets),
            particles: ParticlesPass::new(gpu, shared, targets),
            bloom: BloomPass::new(gpu, shared, targets),
            motion_blur: MotionBlurPass::new(gpu, shared, targets),
            dof: DofPass::new(gpu, shared, targets),
            edge_aa: EdgeAaPass::new(gpu, shared, targets),
        }
    }

    /// Rebuilds everything that references frame-sized targets.
    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.ssao.resize(gpu, targets);
        self.skybox.resize(gpu, targets);
        self.particles.resize(gpu, targets);
        self.bloom.resize(gpu, targets);
        self.motion_blur.resize(gpu, targets);
        self.dof.resize(gpu, targets);
        self.edge_aa.resize(gpu, targets);
    }

    /// Points the sky's sun along the first directional light of `lights` (uploaded only when
    /// it changes).
    pub fn sync_sun(&mut self, gpu: &Gpu, lights: &[Light]) {
        if let Some(sun) = lights
            .iter()
            .find(|l| matches!(l.kind, LightKind::Directional))
        {
            let dir = Vec3::from(sun.direction);
            let color = Vec3::from(sun.color);
            let current = self.skybox.settings();
            if current.sun_direction != dir || current.sun_color != color {
                let settings = SkySettings {
                    sun_direction: dir,
                    sun_color: color,
                    ..*current
                };
                self.skybox.set_settings(gpu, settings);
            }
        }
    }

    /// Stage 3: ambient occlusion into `Targets::ssao` (white when off).
    pub fn encode_ssao(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        on: &PostFeatures,
    ) {
        if on.ssao {
            self.ssao.encode(encoder, ctx);
        } else {
            clear_target(encoder, &ctx.targets.ssao.view, wgpu::Color::WHITE);
        }
    }

    /// Stage 6, first: the sky where nothing was drawn, into the current HDR frame.
    pub fn encode_sky(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        on: &PostFeatures,
    ) {
        if on.skybox {
            self.skybox.encode(encoder, ctx);
        }
    }

    /// Stage 6, last (after the transparent surfaces): particles into the current HDR frame.
    pub fn encode_particles(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        on: &PostFeatures,
    ) {
        if on.particles {
            self.particles.encode(encoder, ctx);
        }
    }

    /// Stage 7: bloom (in place), motion blur and depth of field (ping-pong); returns the HDR
    /// slot holding the result. `Targets::bloom` is cleared when bloom is off, so the debug
    /// view shows it empty.
    pub fn encode_hdr(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        on: &PostFeatures,
    ) -> usize {
        let mut ctx = *ctx;
        if on.bloom {
            self.bloom.encode(encoder, &ctx);
        } else {
            self.bloom.clear(encoder, &ctx);
        }
        if on.motion_blur {
            ctx.hdr_current = self.motion_blur.encode(encoder, &ctx);
        }
        if on.dof {
            ctx.hdr_current = self.dof.encode(encoder, &ctx);
        }
        ctx.hdr_current
    }

    /// Stages 8–9 in one pass: the current HDR frame tonemapped into `Targets::output` with its
    /// edges smoothed. The caller runs the plain tonemap pass instead when this is off.
    pub fn encode_edge_aa(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        on: &PostFeatures,
    ) {
        if on.edge_aa {
            self.edge_aa.encode(encoder, ctx);
        }
    }
}

/// A fullscreen-triangle pipeline (`vs_main`, fragment entry `fs_entry`) writing one colour
/// target without depth.
pub fn fullscreen_entry_pipeline(
    device: &wgpu::Device,
    label: &str,
    module: &wgpu::ShaderModule,
    fs_entry: &str,
    layouts: &[Option<&wgpu::BindGroupLayout>],
    format: wgpu::TextureFormat,
    blend: Option<wgpu::BlendState>,
) -> wgpu::RenderPipeline {
    fullscreen_override_pipeline(device, label, module, fs_entry, layouts, format, blend, &[])
}

/// [`fullscreen_entry_pipeline`] with WGSL `override` constants for the fragment stage.
#[allow(
    clippy::too_many_arguments,
    reason = "a pipeline description, passed through as is"
)]
pub fn fullscreen_override_pipeline(
    device: &wgpu::Device,
    label: &str,
    module: &wgpu::ShaderModule,
    fs_entry: &str,
    layouts: &[Option<&wgpu::BindGroupLayout>],
    format: wgpu::TextureFormat,
    blend: Option<wgpu::BlendState>,
    constants: &[(&str, f64)],
) -> wgpu::RenderPipeline {
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: layouts,
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(fs_entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                ..Default::default()
            },
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// A uniform buffer initialised with `contents` (rewritable with `queue.write_buffer`).
pub fn uniform_buffer(device: &wgpu::Device, label: &str, contents: &[u8]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
    })
}
