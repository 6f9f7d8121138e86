//! Spot-light shadow maps: the scene's depth from each shadowed spot light into one layer of a
//! `Depth32Float` array, with slope-scaled bias. The light pass filters them by hand (3×3 PCF
//! with `textureLoad`, since depth textures cannot be linearly filtered everywhere). WGSL in
//! `shaders/shadow.wgsl`.

use glam::Mat4;

use super::super::gpu::Gpu;
use super::super::gpu_scene::{DrawCmd, GpuScene};
use super::super::lights::MAX_SHADOWED_SPOTS;
use super::super::targets::{DEPTH_FORMAT, SharedLayouts};
use super::super::{FrameCtx, shader_module};
use crate::scene::Vertex;

/// Shadow-map resolution per layer.
pub const SHADOW_SIZE: u32 = 512;
/// Dynamic-offset stride of the per-layer matrices.
const STRIDE: u64 = 256;

/// The shadow pass.
#[derive(Debug)]
pub struct ShadowPass {
    pipeline: wgpu::RenderPipeline,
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
        let view_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow view"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(64),
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow"),
            bind_group_layouts: &[Some(&shared.frame), Some(object_layout), Some(&view_layout)],
            immediate_size: 0,
        });
        let module = shader_module(
            device,
            "shadow.wgsl",
            include_str!("../../../../shaders/shadow.wgsl"),
        );
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(Vertex::layout())],
            },
            primitive: wgpu::PrimitiveState {
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: wgpu::DepthBiasState {
                    constant: 2,
                    slope_scale: 2.0,
                    clamp: 0.0,
                },
            }),
            multisample: Default::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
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
        scene: &GpuScene,
        objects: &wgpu::BindGroup,
        draws: &[Vec<DrawCmd>],
    ) {
        for layer in 0..self.layers as usize {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("shadow"),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.layer_views[layer],
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: ctx.timestamps("shadow"),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, ctx.frame_bind_group, &[]);
            pass.set_bind_group(1, objects, &[]);
            pass.set_bind_group(2, &self.bind_group, &[(layer as u64 * STRIDE) as u32]);
            let mut mesh = u32::MAX;
            for d in draws.get(layer).map(Vec::as_slice).unwrap_or(&[]) {
                if scene
                    .materials
                    .get(d.material as usize)
                    .is_some_and(|m| m.transparent)
                {
                    continue;
                }
                if d.mesh != mesh {
                    let Some(gm) = scene.meshes.get(d.mesh as usize) else {
                        continue;
                    };
                    pass.set_vertex_buffer(0, gm.vertices.slice(..));
                    pass.set_index_buffer(gm.indices.slice(..), wgpu::IndexFormat::Uint32);
                    mesh = d.mesh;
                }
                pass.draw_indexed(
                    d.first_index..d.first_index + d.index_count,
                    0,
                    d.object..d.object + 1,
                );
            }
        }
    }

    /// The shadow-map texture (all layers).
    pub fn texture(&self) -> &wgpu::Texture {
        &self.maps
    }
}
