//! Spot-light shadow maps: the scene's depth from each shadowed spot light into one layer of a
//! `Depth32Float` array, with slope-scaled bias. The light pass filters them by hand (3×3 PCF
//! with `textureLoad`, since depth textures cannot be linearly filtered everywhere). WGSL in
//! `shaders/shadow.wgsl`.

use glam::Mat4;

use super::super::framework::bind;
use super::super::framework::pipeline::{self, depth_test};
use super::super::framework::{
    FrameCtx, MeshSource, OBJECTS_WGSL, Pipeline, depth_clear, draw_meshes, pass_shader,
};
use super::super::gpu::Gpu;
use super::super::gpu_scene::{DrawCmd, GpuMaterial};
use super::super::lights::MAX_SHADOWED_SPOTS;
use super::super::targets::{DEPTH_FORMAT, SharedLayouts};

/// Shadow-map resolution per layer.
pub const SHADOW_SIZE: u32 = 512;
/// Dynamic-offset stride of the per-layer matrices.
const STRIDE: u64 = 256;

/// The shadow pass.
#[derive(Debug)]
pub struct ShadowPass {
    pipeline: wgpu::RenderPipeline,
    /// For skinned meshes (their object's joint palette).
    skinned: wgpu::RenderPipeline,
    maps: wgpu::Texture,
    layer_views: Vec<wgpu::TextureView>,
    /// All layers, for the light pass.
    pub array_view: wgpu::TextureView,
    matrices: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    layers: u32,
}

impl ShadowPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, object_layout: &wgpu::BindGroupLayout) -> Self {
        let device = &gpu.device;
        let view_entry = wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: true,
                min_binding_size: wgpu::BufferSize::new(64),
            },
            count: None,
        };
        let view_layout = bind::layout(device, "shadow view", &[view_entry]);
        let groups = [Some(&shared.frame), Some(object_layout), Some(&view_layout)];
        let layout = pipeline::layout(device, "shadow", &groups);
        let module = pass_shader!(device, "shadow", [OBJECTS_WGSL]);
        let depth = wgpu::DepthStencilState {
            bias: wgpu::DepthBiasState {
                constant: 2,
                slope_scale: 2.0,
                clamp: 0.0,
            },
            ..depth_test(true, wgpu::CompareFunction::Less)
        };
        let pipeline = Pipeline::mesh("shadow", &module, &layout, None)
            .depth(Some(depth.clone()))
            .build(device);
        let skinned = Pipeline::skinned_mesh("shadow skinned", &module, &layout, None)
            .depth(Some(depth))
            .build(device);
        let layers = MAX_SHADOWED_SPOTS as u32;
        let maps = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("spot shadow maps"),
            size: wgpu::Extent3d {
                width: SHADOW_SIZE,
                height: SHADOW_SIZE,
                depth_or_array_layers: layers,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let layer_views = (0..layers)
            .map(|l| {
                maps.create_view(&wgpu::TextureViewDescriptor {
                    label: Some("shadow layer"),
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: l,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect();
        let array_view = maps.create_view(&wgpu::TextureViewDescriptor {
            label: Some("shadow maps"),
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let matrices = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("shadow matrices"),
            size: STRIDE * u64::from(layers),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow view"),
            layout: &view_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &matrices,
                    offset: 0,
                    size: wgpu::BufferSize::new(64),
                }),
            }],
        });
        Self {
            pipeline,
            skinned,
            maps,
            layer_views,
            array_view,
            matrices,
            bind_group,
            layers: 0,
        }
    }

    /// Uploads the view-projection of each shadowed spot (by layer).
    pub fn prepare(&mut self, gpu: &Gpu, view_proj: &[Mat4]) {
        let n = view_proj.len().min(self.layer_views.len());
        for (i, m) in view_proj.iter().take(n).enumerate() {
            gpu.queue.write_buffer(
                &self.matrices,
                i as u64 * STRIDE,
                bytemuck::cast_slice(&m.to_cols_array()),
            );
        }
        self.layers = n as u32;
    }

    /// Renders each prepared layer; `draws[layer]` are that light's draws.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        meshes: &MeshSource,
        draws: &[Vec<DrawCmd>],
    ) {
        for layer in 0..self.layers as usize {
            let depth = depth_clear(&self.layer_views[layer]);
            let mut pass = ctx.pass(encoder, "shadow", &[], depth);
            pass.set_bind_group(2, &self.bind_group, &[(layer as u64 * STRIDE) as u32]);
            let draws = draws.get(layer).map(Vec::as_slice).unwrap_or(&[]);
            // A draw whose material is missing still casts its shadow.
            let opaque =
                |m: Option<&_>| (!m.is_some_and(|m: &GpuMaterial| m.transparent)).then_some(());
            let mut bound = None;
            draw_meshes(
                &mut pass,
                ctx,
                meshes,
                draws,
                opaque,
                |pass, _, (), skinned| {
                    if bound != Some(skinned) {
                        pass.set_pipeline(if skinned {
                            &self.skinned
                        } else {
                            &self.pipeline
                        });
                        bound = Some(skinned);
                    }
                },
            );
        }
    }

    /// The shadow-map texture (all layers).
    pub fn texture(&self) -> &wgpu::Texture {
        &self.maps
    }
}
