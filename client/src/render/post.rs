//! The post-effect passes as one unit the frame calls at its stages (SPEC §5 order): SSAO
//! after the G-buffer; the skybox, then (after the frame's transparent surfaces) particles
//! drawn forward after the material pass; bloom, motion blur and depth of field on the HDR
//! frame; edge AA, which tonemaps as it reads. Which of them run is the frame's [`Features`].

use glam::Vec3;

use super::features::Features;
use super::framework::{FrameCtx, clear_target};
use super::gpu::Gpu;
use super::passes::bloom::BloomPass;
use super::passes::dof::DofPass;
use super::passes::edge_aa::EdgeAaPass;
use super::passes::motion_blur::MotionBlurPass;
use super::passes::particles::ParticlesPass;
use super::passes::skybox::{SkySettings, SkyboxPass};
use super::passes::ssao::SsaoPass;
use super::targets::{SharedLayouts, Targets};
use crate::scene::{Light, LightKind};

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
    pub fn encode_ssao(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx, on: &Features) {
        if on.ssao {
            self.ssao.encode(encoder, ctx);
        } else {
            clear_target(encoder, &ctx.targets.ssao.view, wgpu::Color::WHITE);
        }
    }

    /// Stage 7: bloom (in place), motion blur and depth of field (ping-pong); returns the HDR
    /// slot holding the result. `Targets::bloom` is cleared when bloom is off, so the debug
    /// view shows it empty.
    pub fn encode_hdr(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        on: &Features,
    ) -> usize {
        let mut ctx = *ctx;
        if on.bloom {
            self.bloom.encode(encoder, &ctx);
        } else {
            clear_target(encoder, &ctx.targets.bloom.view, wgpu::Color::TRANSPARENT);
        }
        if on.motion_blur {
            ctx.hdr_current = self.motion_blur.encode(encoder, &ctx);
        }
        if on.dof {
            ctx.hdr_current = self.dof.encode(encoder, &ctx);
        }
        ctx.hdr_current
    }
}
