//! The scene on the GPU: meshes as vertex/index buffers, textures with their mip chains,
//! materials as G-buffer bind groups (1×1 defaults for missing maps), the draw commands the
//! geometry passes consume and the object transforms they draw with. Built from `crate::scene`
//! data, which stays CPU-side.

use glam::Mat4;
use wgpu::util::DeviceExt as _;

use crate::scene::{AlphaMode, DiffuseAlpha, Material, RenderScene, SkinVertex, Texture, Vertex};

/// One joint palette entry (column-major), as the skinned vertex shaders read it.
pub type JointMatrix = [[f32; 4]; 4];

/// Uploads a mesh's skin as vertex buffer 1; `None` for a rigid mesh (no skin).
pub fn upload_skin(
    device: &wgpu::Device,
    label: &str,
    skin: &[SkinVertex],
) -> Option<wgpu::Buffer> {
    (!skin.is_empty()).then(|| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(&format!("{label} skin")),
            contents: bytemuck::cast_slice(skin),
            usage: wgpu::BufferUsages::VERTEX,
        })
    })
}

/// One mesh's buffers.
#[derive(Debug)]
pub struct GpuMesh {
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub index_count: u32,
    /// Centre of the vertices' bounds in mesh space (orders transparent draws by distance).
    pub centre: [f32; 3],
    /// The per-vertex skin ([`SkinVertex`], vertex buffer 1) of a skinned mesh: drawn by the
    /// skinned pipelines with the joint palette of its object.
    pub skin: Option<wgpu::Buffer>,
}

/// One material's G-buffer bindings.
#[derive(Debug)]
pub struct GpuMaterial {
    pub bind_group: wgpu::BindGroup,
    pub double_sided: bool,
    /// Drawn forward after the material pass instead of into the G-buffer.
    pub transparent: bool,
    /// glTF `MASK`: drawn with the alpha-testing G-buffer pipeline.
    pub alpha_test: bool,
}

/// The `MaterialParams` uniform of `common_mesh.wgsl` (read by `gbuffer.wgsl` and `forward.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MaterialParams {
    pub diffuse_color: [f32; 4],
    pub emissive: [f32; 4],
    pub params: [f32; 4],
    pub detail: [f32; 4],
    /// Alpha-test cutoff (`MASK`; 0 otherwise), 1 when the diffuse map's alpha is opacity.
    pub alpha: [f32; 4],
}

impl MaterialParams {
    pub fn from_material(m: &Material) -> Self {
        let emissive_alpha = matches!(m.diffuse_alpha, DiffuseAlpha::Emissive);
        Self {
            diffuse_color: m.diffuse_color,
            emissive: [
                m.emissive[0],
                m.emissive[1],
                m.emissive[2],
                if emissive_alpha { 1.0 } else { 0.0 },
            ],
            // Without a map there is nothing to perturb (the 1×1 default's 128/255 would tilt
            // the normal by 0.4 %).
            params: [
                m.specular.clamp(0.0, 1.0),
                f32::from(m.exponent_index.min(3)),
                if m.normal_texture.is_some() {
                    m.height_scale.max(0.0)
                } else {
                    0.0
                },
                if m.normal_texture.is_some() {
                    m.normal_scale
                } else {
                    0.0
                },
            ],
            detail: [
                m.detail_scale,
                m.detail_height_scale,
                if m.detail_texture.is_some() { 1.0 } else { 0.0 },
                if m.emissive_texture.is_some() {
                    1.0
                } else {
                    0.0
                },
            ],
            alpha: [
                match m.alpha_mode {
                    AlphaMode::Mask { cutoff } if cutoff.is_finite() => cutoff.clamp(0.0, 1.0),
                    _ => 0.0,
                },
                if m.diffuse_alpha == DiffuseAlpha::Opacity && m.diffuse_texture.is_some() {
                    1.0
                } else {
                    0.0
                },
                0.0,
                0.0,
            ],
        }
    }
}

/// One draw: an index range of a mesh with one material, for one object transform.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DrawCmd {
    pub mesh: u32,
    pub material: u32,
    pub first_index: u32,
    pub index_count: u32,
    /// Index into the frame's object transforms (0 = identity, the static world).
    pub object: u32,
}

/// Everything of a scene that lives on the GPU.
#[derive(Debug)]
pub struct GpuScene {
    pub meshes: Vec<GpuMesh>,
    pub textures: Vec<wgpu::Texture>,
    pub materials: Vec<GpuMaterial>,
}

/// Uploads a texture with all its mip levels.
pub fn upload_texture(device: &wgpu::Device, queue: &wgpu::Queue, t: &Texture) -> wgpu::Texture {
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some(&t.name),
        size: wgpu::Extent3d {
            width: t.width.max(1),
            height: t.height.max(1),
            depth_or_array_layers: 1,
        },
        mip_level_count: t.mip_level_count().max(1),
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: t.format(),
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (level, data) in t.mips.iter().enumerate() {
        let (w, h) = t.mip_size(level as u32);
        if data.len() < (w * h * 4) as usize {
            break;
        }
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: level as u32,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(w * 4),
                rows_per_image: Some(h),
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
    }
    texture
}

/// A 1×1 texture of one RGBA8 value.
pub fn solid_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    rgba: [u8; 4],
    format: wgpu::TextureFormat,
) -> wgpu::Texture {
    device.create_texture_with_data(
        queue,
        &wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: 1,
                height: 1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &rgba,
    )
}

/// Uploads one vertex/index buffer pair.
pub fn upload_mesh(
    device: &wgpu::Device,
    label: &str,
    vertices: &[Vertex],
    indices: &[u32],
) -> GpuMesh {
    // Empty buffers are not allowed; a mesh without triangles gets one zeroed element.
    let zero_v = [Vertex::default()];
    let zero_i = [0u32; 3];
    let vertices = if vertices.is_empty() {
        &zero_v[..]
    } else {
        vertices
    };
    let count = indices.len() as u32;
    let indices = if indices.is_empty() {
        &zero_i[..]
    } else {
        indices
    };
    let bounds =
        crate::scene::Bounds::from_points(vertices.iter().map(|v| glam::Vec3::from(v.position)));
    GpuMesh {
        centre: bounds.centre().to_array(),
        skin: None,
        vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(vertices),
            usage: wgpu::BufferUsages::VERTEX,
        }),
        indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(indices),
            usage: wgpu::BufferUsages::INDEX,
        }),
        index_count: count,
    }
}

/// Mesh index of the static world in [`GpuScene::from_render_scene`]; entity meshes follow
/// in `RenderScene::entities` order.
pub const STATIC_MESH: u32 = 0;

impl GpuScene {
    /// Uploads a render scene: mesh 0 is the static mesh with the octree's index order, then
    /// one mesh per entity mesh; `material_layout` is the G-buffer pass's group 2.
    pub fn from_render_scene(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        material_layout: &wgpu::BindGroupLayout,
        scene: &RenderScene,
    ) -> Self {
        let mut meshes = vec![upload_mesh(
            device,
            &scene.source,
            &scene.static_mesh.vertices,
            scene.static_octree.indices(),
        )];
        for e in &scene.entities {
            meshes.push(upload_mesh(
                device,
                &e.name,
                &e.mesh.vertices,
                &e.mesh.indices,
            ));
        }
        upload_scene(
            device,
            queue,
            material_layout,
            meshes,
            &scene.textures,
            &scene.materials,
        )
    }
}

/// Uploads textures and materials next to already uploaded meshes; `material_layout` is the
/// G-buffer pass's group 2.
pub fn upload_scene(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    material_layout: &wgpu::BindGroupLayout,
    gpu_meshes: Vec<GpuMesh>,
    textures: &[Texture],
    materials: &[Material],
) -> GpuScene {
    let gpu_textures: Vec<wgpu::Texture> = textures
        .iter()
        .map(|t| upload_texture(device, queue, t))
        .collect();
    let views: Vec<wgpu::TextureView> = gpu_textures
        .iter()
        .map(|t| t.create_view(&Default::default()))
        .collect();
    let srgb = wgpu::TextureFormat::Rgba8UnormSrgb;
    let linear = wgpu::TextureFormat::Rgba8Unorm;
    let white = solid_texture(device, queue, "default white", [255; 4], srgb)
        .create_view(&Default::default());
    let white_no_emissive =
        solid_texture(device, queue, "default diffuse", [255, 255, 255, 0], srgb)
            .create_view(&Default::default());
    let flat = solid_texture(
        device,
        queue,
        "default normal",
        [128, 128, 255, 255],
        linear,
    )
    .create_view(&Default::default());
    let flat_detail = solid_texture(
        device,
        queue,
        "default detail",
        [128, 128, 255, 128],
        linear,
    )
    .create_view(&Default::default());
    let samplers: Vec<wgpu::Sampler> = textures
        .iter()
        .map(|t| {
            let mut d = t.sampler.descriptor(Some(&t.name));
            d.anisotropy_clamp = 1;
            device.create_sampler(&d)
        })
        .collect();
    let default_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("material default"),
        address_mode_u: wgpu::AddressMode::Repeat,
        address_mode_v: wgpu::AddressMode::Repeat,
        address_mode_w: wgpu::AddressMode::Repeat,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: wgpu::MipmapFilterMode::Linear,
        ..Default::default()
    });
    let view_of = |i: Option<usize>, default: &wgpu::TextureView| -> wgpu::TextureView {
        match i.and_then(|i| views.get(i)) {
            Some(v) => v.clone(),
            None => default.clone(),
        }
    };
    let gpu_materials = materials
        .iter()
        .map(|m| {
            let params = MaterialParams::from_material(m);
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(&m.name),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let sampler = m
                .diffuse_texture
                .or(m.normal_texture)
                .and_then(|i| samplers.get(i))
                .unwrap_or(&default_sampler);
            let diffuse = view_of(m.diffuse_texture, &white_no_emissive);
            let normal = view_of(m.normal_texture, &flat);
            let detail = view_of(m.detail_texture, &flat_detail);
            let emissive = view_of(m.emissive_texture, &white);
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&m.name),
                layout: material_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(&diffuse),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::TextureView(&normal),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: wgpu::BindingResource::TextureView(&detail),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: wgpu::BindingResource::TextureView(&emissive),
                    },
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: wgpu::BindingResource::Sampler(sampler),
                    },
                ],
            });
            GpuMaterial {
                bind_group,
                double_sided: m.double_sided,
                transparent: m.is_transparent(),
                alpha_test: params.alpha[0] > 0.0,
            }
        })
        .collect();
    GpuScene {
        meshes: gpu_meshes,
        textures: gpu_textures,
        materials: gpu_materials,
    }
}

/// Model matrix of one drawn object and its previous-frame value (for velocity), and its joint
/// palette: `skin[0]` the first of its `skin[1]` joint matrices in the frame's joint buffer,
/// followed by as many of last frame's (for velocity); `skin[1] == 0` for a rigid object.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ObjectTransform {
    pub model: [[f32; 4]; 4],
    pub prev_model: [[f32; 4]; 4],
    pub skin: [u32; 4],
}

impl ObjectTransform {
    /// The static world: identity, not moving.
    pub const IDENTITY: Self = Self {
        model: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
        prev_model: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
        skin: [0; 4],
    };

    pub fn new(model: Mat4, prev_model: Mat4) -> Self {
        Self {
            model: model.to_cols_array_2d(),
            prev_model: prev_model.to_cols_array_2d(),
            skin: [0; 4],
        }
    }

    /// The same object skinned by `count` joint matrices from entry `first` of the frame's
    /// joint buffer (then `count` of last frame's).
    pub fn with_skin(mut self, first: u32, count: u32) -> Self {
        self.skin = [first, count, 0, 0];
        self
    }
}
