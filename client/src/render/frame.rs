//! The renderer and the orchestration of one frame: culling the static world and the lights
//! against the view (and each shadowed spot light's frustum), uploading the frame's uniforms,
//! objects and lights, and encoding every pass in the SPEC order (see `render/mod.rs`).

use glam::{Mat4, Vec3};

use super::camera::{Camera, FrameEnv, FrameUniforms};
use super::features::{DebugView, Features};
use super::framework::{FrameCtx, MeshSource, clear_target};
use super::gpu::{Backend, Gpu, RenderError};
use super::gpu_scene::{DrawCmd, GpuScene, JointMatrix, ObjectTransform, STATIC_MESH};
use super::lights::LightSet;
use super::passes::debug_view::DebugViewPass;
use super::passes::forward::ForwardPass;
use super::passes::gbuffer::GbufferPass;
use super::passes::hud::{HudLayer, HudPass};
use super::passes::light::LightPass;
use super::passes::material::MaterialPass;
use super::passes::shadow::ShadowPass;
use super::passes::tonemap::TonemapPass;
use super::post::PostEffects;
use super::profiler::Profiler;
use super::readback;
use super::targets::{SharedLayouts, Targets};
use crate::scene::particles::ParticleInstance;
use crate::scene::{Frustum, Light, RenderOctree, visible_lights};

/// Everything one frame draws.
#[derive(Debug, Clone, Copy)]
pub struct FrameDesc<'a> {
    pub camera: Camera,
    pub env: FrameEnv,
    pub scene: &'a GpuScene,
    /// The static world's render octree (mesh [`STATIC_MESH`], object 0); culled here.
    pub octree: Option<&'a RenderOctree>,
    /// Further draws (entities), already culled by the caller.
    pub draws: &'a [DrawCmd],
    /// Object transforms; index 0 is the static world and must be the identity. Empty means
    /// just the identity.
    pub objects: &'a [ObjectTransform],
    /// The joint palettes skinned objects name ([`ObjectTransform::with_skin`]): for each, its
    /// joint matrices and then last frame's.
    pub joints: &'a [JointMatrix],
    /// All lights; the ones outside the view frustum are culled here.
    pub lights: &'a [Light],
    pub hud: Option<&'a HudLayer>,
    pub debug_view: Option<DebugView>,
    pub features: Features,
}

/// What a frame did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameStats {
    pub gbuffer_draws: u32,
    pub shadow_draws: u32,
    pub lights_visible: u32,
    pub light_draw_calls: u32,
    pub shadowed_spots: u32,
    pub octree_leaves: u32,
}

/// The deferred renderer: device, targets and every pass.
#[derive(Debug)]
pub struct Renderer {
    pub gpu: Gpu,
    pub layouts: SharedLayouts,
    pub targets: Targets,
    frame_buffer: wgpu::Buffer,
    frame_bind_group: wgpu::BindGroup,
    objects_buffer: wgpu::Buffer,
    joints_buffer: wgpu::Buffer,
    objects_bind_group: wgpu::BindGroup,
    pub gbuffer: GbufferPass,
    pub shadow: ShadowPass,
    pub light: LightPass,
    pub material: MaterialPass,
    pub forward: ForwardPass,
    pub tonemap: TonemapPass,
    pub hud: HudPass,
    pub debug_view: DebugViewPass,
    /// SSAO, skybox, particles, bloom, motion blur, depth of field, edge AA.
    pub post: PostEffects,
    profiler: Option<Profiler>,
    prev_view_proj: Option<Mat4>,
    frame_index: u32,
    uniforms: FrameUniforms,
    // Per-frame scratch reused between frames.
    draws: Vec<DrawCmd>,
    shadow_draws: Vec<Vec<DrawCmd>>,
    ranges: Vec<crate::scene::DrawRange>,
    pub last_lights: LightSet,
}

fn object_buffer(device: &wgpu::Device, count: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("objects"),
        size: (count.max(64) * std::mem::size_of::<ObjectTransform>()) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

fn joint_buffer(device: &wgpu::Device, count: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("joints"),
        size: (count.max(64) * std::mem::size_of::<JointMatrix>()) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl Renderer {
    /// A renderer on the best headless adapter of `backend` ([`Backend::Auto`] honours
    /// `WGPU_BACKEND`).
    pub fn new_headless(backend: Backend, width: u32, height: u32) -> Result<Self, RenderError> {
        Self::new(Gpu::headless_on(backend)?, width, height)
    }

    /// A renderer on `gpu` rendering `width × height` frames.
    pub fn new(gpu: Gpu, width: u32, height: u32) -> Result<Self, RenderError> {
        gpu.check_size(width, height)?;
        let guard = gpu.guard("building the renderer's pipelines and targets");
        let device = &gpu.device;
        let layouts = SharedLayouts::new(device);
        let targets = Targets::new(device, &layouts, width, height);
        let frame_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame uniforms"),
            size: std::mem::size_of::<FrameUniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let frame_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame uniforms"),
            layout: &layouts.frame,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: frame_buffer.as_entire_binding(),
            }],
        });
        let gbuffer = GbufferPass::new(&gpu, &layouts);
        let objects_buffer = object_buffer(device, 64);
        let joints_buffer = joint_buffer(device, 64);
        let objects_bind_group =
            Self::bind_objects(device, &gbuffer, &objects_buffer, &joints_buffer);
        let shadow = ShadowPass::new(&gpu, &layouts, &gbuffer.object_layout);
        let light = LightPass::new(&gpu, &layouts, &shadow.array_view);
        let material = MaterialPass::new(&gpu, &layouts, &targets);
        let forward = ForwardPass::new(
            &gpu,
            &layouts,
            &targets,
            &gbuffer.object_layout,
            &gbuffer.material_layout,
        );
        let tonemap = TonemapPass::new(&gpu, &layouts, &targets);
        let hud = HudPass::new(&gpu, &layouts);
        let debug_view = DebugViewPass::new(&gpu, &layouts, &targets);
        let post = PostEffects::new(&gpu, &layouts, &targets);
        let profiler = gpu
            .timestamps
            .then(|| Profiler::new(&gpu.device, &gpu.queue));
        let uniforms = FrameUniforms::new(
            &Camera::new(Vec3::ZERO, 0.0, 0.0),
            None,
            (width, height),
            &FrameEnv::default(),
        );
        let renderer = Self {
            layouts,
            targets,
            frame_buffer,
            frame_bind_group,
            objects_buffer,
            joints_buffer,
            objects_bind_group,
            gbuffer,
            shadow,
            light,
            material,
            forward,
            tonemap,
            hud,
            debug_view,
            post,
            profiler,
            prev_view_proj: None,
            frame_index: 0,
            uniforms,
            draws: Vec::new(),
            shadow_draws: Vec::new(),
            ranges: Vec::new(),
            last_lights: LightSet::default(),
            gpu,
        };
        guard.finish(&renderer.gpu)?;
        Ok(renderer)
    }

    fn bind_objects(
        device: &wgpu::Device,
        gbuffer: &GbufferPass,
        objects: &wgpu::Buffer,
        joints: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("objects"),
            layout: &gbuffer.object_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: objects.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: joints.as_entire_binding(),
                },
            ],
        })
    }

    /// Recreates the frame-sized targets and the bind groups that reference them.
    pub fn resize(&mut self, width: u32, height: u32) -> Result<(), RenderError> {
        self.gpu.check_size(width, height)?;
        if (width, height) == self.targets.size() {
            return Ok(());
        }
        self.targets = Targets::new(&self.gpu.device, &self.layouts, width, height);
        self.material.resize(&self.gpu, &self.targets);
        self.tonemap.resize(&self.gpu, &self.targets);
        self.debug_view.resize(&self.gpu, &self.targets);
        self.forward.resize(&self.gpu, &self.targets);
        self.post.resize(&self.gpu, &self.targets);
        Ok(())
    }

    /// Uploads the particles the next frames draw (from
    /// [`crate::scene::particles::ParticleSystem::instances`], back to front).
    pub fn set_particles(&mut self, instances: &[ParticleInstance]) {
        self.post.particles.prepare(&self.gpu, instances);
    }

    /// Turns GPU timestamp profiling on or off (off when the adapter has no timestamps).
    pub fn set_profiling(&mut self, on: bool) {
        if on && self.profiler.is_none() && self.gpu.timestamps {
            self.profiler = Some(Profiler::new(&self.gpu.device, &self.gpu.queue));
        } else if !on {
            self.profiler = None;
        }
    }

    /// GPU time per pass of the last submitted frame (waits for it).
    pub fn pass_times(&self) -> Vec<(&'static str, f64)> {
        self.profiler
            .as_ref()
            .map(|p| p.read(&self.gpu.device))
            .unwrap_or_default()
    }

    /// The uniforms of the last encoded frame.
    pub fn uniforms(&self) -> &FrameUniforms {
        &self.uniforms
    }

    /// Forgets the previous frame's camera (no velocity on the next frame).
    pub fn reset_history(&mut self) {
        self.prev_view_proj = None;
    }

    /// Encodes and submits one frame.
    pub fn render(&mut self, desc: &FrameDesc) -> Result<FrameStats, RenderError> {
        let guard = self.gpu.guard("rendering a frame");
        let (commands, stats) = self.encode(desc);
        self.gpu.queue.submit([commands]);
        guard.finish(&self.gpu)?;
        Ok(stats)
    }

    /// Culls, uploads and records one frame without submitting it.
    pub fn encode(&mut self, desc: &FrameDesc) -> (wgpu::CommandBuffer, FrameStats) {
        let stats = self.prepare(desc);
        (self.encode_passes(desc), stats)
    }

    /// The naive forward baseline of the render bench: the same culling and uploads as a
    /// frame, then only the opaque scene shaded by every light per fragment (into
    /// `Targets::hdr[1]`, timed as `"forward opaque"`). Submits and returns the draw calls.
    pub fn render_forward_baseline(&mut self, desc: &FrameDesc) -> u32 {
        self.prepare(desc);
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("forward"),
            });
        if let Some(p) = &self.profiler {
            p.begin_frame();
        }
        let ctx = self.frame_ctx(true);
        let meshes = MeshSource {
            scene: desc.scene,
            objects: &self.objects_bind_group,
        };
        let calls = self.forward.encode_opaque(
            &mut encoder,
            &ctx,
            &meshes,
            &self.draws,
            &self.targets.hdr[1].view,
        );
        if let Some(p) = &self.profiler {
            p.resolve(&mut encoder);
        }
        self.gpu.queue.submit([encoder.finish()]);
        calls
    }

    /// Culling and uploads of one frame.
    fn prepare(&mut self, desc: &FrameDesc) -> FrameStats {
        let mut stats = FrameStats::default();
        let size = self.targets.size();
        let uniforms = FrameUniforms::new(&desc.camera, self.prev_view_proj, size, &desc.env);
        let view = uniforms.view_matrix();
        let view_proj = uniforms.view_proj_matrix();
        self.prev_view_proj = Some(view_proj);
        self.uniforms = uniforms;
        self.frame_index = self.frame_index.wrapping_add(1);
        let gpu = &self.gpu;
        gpu.queue
            .write_buffer(&self.frame_buffer, 0, bytemuck::bytes_of(&uniforms));

        // Objects.
        let identity = [ObjectTransform::IDENTITY];
        let objects = if desc.objects.is_empty() {
            &identity[..]
        } else {
            desc.objects
        };
        let object_bytes = std::mem::size_of_val(objects) as u64;
        let joint_bytes = std::mem::size_of_val(desc.joints) as u64;
        if object_bytes > self.objects_buffer.size() || joint_bytes > self.joints_buffer.size() {
            if object_bytes > self.objects_buffer.size() {
                self.objects_buffer = object_buffer(&gpu.device, objects.len().next_power_of_two());
            }
            if joint_bytes > self.joints_buffer.size() {
                self.joints_buffer =
                    joint_buffer(&gpu.device, desc.joints.len().next_power_of_two());
            }
            self.objects_bind_group = Self::bind_objects(
                &gpu.device,
                &self.gbuffer,
                &self.objects_buffer,
                &self.joints_buffer,
            );
        }
        gpu.queue
            .write_buffer(&self.objects_buffer, 0, bytemuck::cast_slice(objects));
        if !desc.joints.is_empty() {
            gpu.queue
                .write_buffer(&self.joints_buffer, 0, bytemuck::cast_slice(desc.joints));
        }

        // Visible static geometry, front to back, then the caller's draws.
        let frustum = Frustum::from_view_projection(view_proj);
        self.draws.clear();
        if let Some(octree) = desc.octree {
            self.ranges.clear();
            let cull = octree.collect_draws(desc.camera.position, &frustum, &mut self.ranges);
            stats.octree_leaves = cull.leaves_drawn;
            self.draws.extend(self.ranges.iter().map(|r| DrawCmd {
                mesh: STATIC_MESH,
                material: r.material,
                first_index: r.first_index,
                index_count: r.index_count,
                object: 0,
            }));
        }
        self.draws.extend_from_slice(desc.draws);
        stats.gbuffer_draws = self.draws.len() as u32;
        self.forward
            .collect_transparent(desc.scene, desc.octree, &self.draws, objects, view);

        // Lights inside the frustum, converted to view space.
        let visible = visible_lights(desc.lights, &frustum);
        let set = LightSet::build(
            visible.iter().map(|&i| &desc.lights[i]),
            view,
            desc.camera.position,
            desc.features.shadows,
        );
        stats.lights_visible = set.gpu.len() as u32;
        stats.shadowed_spots = set.shadow_view_proj.len() as u32;
        self.light.prepare(gpu, &set, view);
        self.forward.prepare(gpu, &set, self.light.lights_buffer());
        self.shadow.prepare(gpu, &set.shadow_view_proj);
        self.shadow_draws
            .resize_with(set.shadow_view_proj.len(), Vec::new);
        for (layer, m) in set.shadow_view_proj.iter().enumerate() {
            let out = &mut self.shadow_draws[layer];
            out.clear();
            if let Some(octree) = desc.octree {
                let f = Frustum::from_view_projection(*m);
                let spot_pos = set.shadow_eye[layer];
                self.ranges.clear();
                octree.collect_draws(spot_pos, &f, &mut self.ranges);
                out.extend(self.ranges.iter().map(|r| DrawCmd {
                    mesh: STATIC_MESH,
                    material: r.material,
                    first_index: r.first_index,
                    index_count: r.index_count,
                    object: 0,
                }));
            }
            out.extend_from_slice(desc.draws);
            stats.shadow_draws += out.len() as u32;
        }
        if let Some(h) = desc.hud {
            self.hud.prepare(gpu, h);
        }
        self.debug_view.prepare(gpu, desc.debug_view);
        stats.light_draw_calls = set.draw_calls();
        self.last_lights = set;
        stats
    }

    /// Records every pass of a prepared frame.
    fn encode_passes(&mut self, desc: &FrameDesc) -> wgpu::CommandBuffer {
        let gpu = &self.gpu;

        self.post.sync_sun(gpu, desc.lights);
        let on = &desc.features;
        let mut encoder = gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        if let Some(p) = &self.profiler {
            p.begin_frame();
        }
        let mut ctx = self.frame_ctx(true);
        let meshes = MeshSource {
            scene: desc.scene,
            objects: &self.objects_bind_group,
        };
        // 1. Shadow maps, 2. G-buffer.
        self.shadow
            .encode(&mut encoder, &ctx, &meshes, &self.shadow_draws);
        self.gbuffer
            .encode(&mut encoder, &ctx, &meshes, &self.draws);
        // 3. SSAO (white when off).
        self.post.encode_ssao(&mut encoder, &ctx, on);
        // 4. Light pass, 5. material pass.
        self.light.encode(&mut encoder, &ctx);
        self.material.encode(&mut encoder, &ctx);
        // 6. Skybox, transparent surfaces and particles, 7. bloom, motion blur, depth of field.
        if on.skybox {
            self.post.skybox.encode(&mut encoder, &ctx);
        }
        self.forward.encode_transparent(
            &mut encoder,
            &ctx,
            &meshes,
            &self.targets.hdr[ctx.hdr_current].view,
        );
        if on.particles {
            self.post.particles.encode(&mut encoder, &ctx);
        }
        ctx.hdr_current = self.post.encode_hdr(&mut encoder, &ctx, on);
        // 8. Tonemap and 9. edge AA (one pass when edge AA is on), 10. HUD / debug view.
        if on.edge_aa {
            self.post.edge_aa.encode(&mut encoder, &ctx);
        } else {
            self.tonemap
                .encode(&mut encoder, &ctx, &self.targets.output.view);
        }
        if desc.debug_view.is_some() {
            self.debug_view.encode(&mut encoder, &ctx);
        }
        if desc.hud.is_some() {
            self.hud.encode(&mut encoder, &ctx);
        }
        if let Some(p) = &self.profiler {
            p.resolve(&mut encoder);
        }
        encoder.finish()
    }

    /// What every pass of a frame reads; `timed` attaches the profiler (when there is one).
    fn frame_ctx(&self, timed: bool) -> FrameCtx<'_> {
        FrameCtx {
            gpu: &self.gpu,
            targets: &self.targets,
            layouts: &self.layouts,
            frame_bind_group: &self.frame_bind_group,
            uniforms: &self.uniforms,
            hdr_current: 0,
            profiler: self.profiler.as_ref().filter(|_| timed),
        }
    }

    /// Draws only `hud` over a cleared frame (the client's connection-state screens, which
    /// have no world to show).
    pub fn render_overlay(
        &mut self,
        hud: &HudLayer,
        background: wgpu::Color,
    ) -> Result<(), RenderError> {
        let guard = self.gpu.guard("drawing the overlay");
        let size = self.targets.size();
        self.uniforms = FrameUniforms::new(
            &Camera::new(Vec3::ZERO, 0.0, 0.0),
            None,
            size,
            &FrameEnv::default(),
        );
        self.prev_view_proj = None;
        self.gpu
            .queue
            .write_buffer(&self.frame_buffer, 0, bytemuck::bytes_of(&self.uniforms));
        self.hud.prepare(&self.gpu, hud);
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("overlay"),
            });
        clear_target(&mut encoder, &self.targets.output.view, background);
        let ctx = self.frame_ctx(false);
        self.hud.encode(&mut encoder, &ctx);
        self.gpu.queue.submit([encoder.finish()]);
        guard.finish(&self.gpu)
    }

    /// Reads the final frame back as RGBA8 (sRGB).
    pub fn read_output(&self) -> Result<image::RgbaImage, RenderError> {
        let bytes = readback::read_texture(&self.gpu, &self.targets.output.texture)?;
        let (w, h) = self.targets.size();
        image::RgbaImage::from_raw(w, h, bytes)
            .ok_or_else(|| RenderError::Readback("frame size mismatch".into()))
    }
}
