//! The light pass (thesis §6.2, §7.2): one instanced draw of sphere volumes for all point
//! lights, one of cone volumes for all spot lights (each with its shadow-map layer), one
//! fullscreen draw for the directional lights, additive into the HDR light buffer. WGSL in
//! `shaders/light.wgsl`; the math is mirrored by `render::shading`.

use glam::{Mat4, Vec3};
use wgpu::util::DeviceExt as _;

use super::super::framework::bind::{self, storage_entry};
use super::super::framework::pipeline::{self, color_target, depth_test};
use super::super::framework::{
    FrameCtx, GBUFFER_WGSL, Pipeline, color_attachment, depth_read_only, pass_shader,
};
use super::super::gpu::Gpu;
use super::super::lights::{GpuLight, LightSet};
use super::super::targets::{HDR_FORMAT, SharedLayouts};

/// Segments around the cone's base circle.
const CONE_SEGMENTS: u32 = 16;

/// A unit volume mesh.
#[derive(Debug)]
struct Volume {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
}

/// An icosphere (one subdivision, 80 faces) scaled so its faces lie outside the unit sphere.
pub fn sphere_volume() -> (Vec<Vec3>, Vec<u32>) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let faces: [[u32; 3]; 20] = [
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let mut idx = Vec::new();
    let mut mid = std::collections::BTreeMap::new();
    let mut midpoint = |a: u32, b: u32, v: &mut Vec<Vec3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *mid.entry(key).or_insert_with(|| {
            v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
            (v.len() - 1) as u32
        })
    };
    for [a, b, c] in faces {
        let ab = midpoint(a, b, &mut v);
        let bc = midpoint(b, c, &mut v);
        let ca = midpoint(c, a, &mut v);
        idx.extend_from_slice(&[a, ab, ca, b, bc, ab, c, ca, bc, ab, bc, ca]);
    }
    // The nearest face plane to the centre must be at distance ≥ 1.
    let inradius = idx
        .chunks_exact(3)
        .map(|f| {
            let (a, b, c) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
            (b - a).cross(c - a).normalize().dot(a).abs()
        })
        .fold(1.0f32, f32::min);
    let scale = 1.0 / inradius * 1.001;
    (v.into_iter().map(|p| p * scale).collect(), idx)
}

/// A closed cone, apex at the origin, base circle of radius 1 at z = 1 (polygon scaled so its
/// edges lie outside the circle), counter-clockwise seen from outside.
pub fn cone_volume() -> (Vec<Vec3>, Vec<u32>) {
    let n = CONE_SEGMENTS;
    let r = 1.0 / (std::f32::consts::PI / n as f32).cos() * 1.001;
    let mut v = vec![Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0)];
    for i in 0..n {
        let a = i as f32 / n as f32 * std::f32::consts::TAU;
        v.push(Vec3::new(a.cos() * r, a.sin() * r, 1.0));
    }
    let mut idx = Vec::new();
    for i in 0..n {
        let a = 2 + i;
        let b = 2 + (i + 1) % n;
        idx.extend_from_slice(&[0, b, a]);
        idx.extend_from_slice(&[1, a, b]);
    }
    (v, idx)
}

fn upload_volume(device: &wgpu::Device, label: &str, (v, i): (Vec<Vec3>, Vec<u32>)) -> Volume {
    let flat: Vec<[f32; 3]> = v.iter().map(|p| p.to_array()).collect();
    Volume {
        vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(&flat),
            usage: wgpu::BufferUsages::VERTEX,
        }),
        indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(&i),
            usage: wgpu::BufferUsages::INDEX,
        }),
        count: i.len() as u32,
    }
}

/// The light pass.
#[derive(Debug)]
pub struct LightPass {
    point: wgpu::RenderPipeline,
    spot: wgpu::RenderPipeline,
    directional: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sphere: Volume,
    cone: Volume,
    lights: wgpu::Buffer,
    shadow_mats: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    shadow_view: wgpu::TextureView,
    /// Linear depth-comparison sampler for the shadow maps (each tap is a 2×2 PCF).
    shadow_sampler: wgpu::Sampler,
    counts: (u32, u32, u32),
    /// Whether the volumes are depth-tested in hardware (see [`Gpu::read_only_depth`]); without
    /// it every shader already rejects sky and out-of-range pixels from the depth it reads, so
    /// the image is the same and only the early rejection is lost.
    depth_tested: bool,
}

fn storage(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(256),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl LightPass {
    /// `shadow_maps` is the shadow pass's depth array view.
    pub fn new(gpu: &Gpu, shared: &SharedLayouts, shadow_maps: &wgpu::TextureView) -> Self {
        let device = &gpu.device;
        let entries = [
            storage_entry(0),
            storage_entry(1),
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Depth,
                    view_dimension: wgpu::TextureViewDimension::D2Array,
                    multisampled: false,
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 3,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                count: None,
            },
        ];
        let layout = bind::layout(device, "light lists", &entries);
        let groups = shared.with_gbuffer(&layout);
        let pipeline_layout = pipeline::layout(device, "light", &groups);
        let module = pass_shader!(device, "light", [GBUFFER_WGSL]);
        let additive = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        };
        let blend = wgpu::BlendState {
            color: additive,
            alpha: additive,
        };
        let target = [color_target(HDR_FORMAT, Some(blend))];
        let position_layout = wgpu::VertexBufferLayout {
            array_stride: 12,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3],
        };
        let depth_tested = gpu.read_only_depth();
        let make = |vs: &str, fs: &str, volume: bool| {
            let pipeline = Pipeline::new(fs, &module, &pipeline_layout).vertex_entry(vs);
            // Volumes: back faces (correct with the camera inside too), behind the scene
            // surface. Directionals: the fullscreen triangle sits on the far plane, so the test
            // drops the sky (depth still 1) before any shading.
            let (pipeline, compare) = if volume {
                let pipeline = pipeline
                    .vertex_buffer(position_layout.clone())
                    .cull(Some(wgpu::Face::Front));
                (pipeline, wgpu::CompareFunction::GreaterEqual)
            } else {
                (pipeline, wgpu::CompareFunction::Greater)
            };
            pipeline
                .depth(depth_tested.then(|| depth_test(false, compare)))
                .fragment(fs, &target)
                .build(device)
        };
        let lights = storage(device, "lights", 64 * 64);
        let shadow_mats = storage(device, "shadow matrices", 64 * 4);
        let shadow_view = shadow_maps.clone();
        let shadow_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow compare"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let bind_group = Self::bind(
            device,
            &layout,
            &lights,
            &shadow_mats,
            (&shadow_view, &shadow_sampler),
        );
        Self {
            point: make("vs_point", "fs_point", true),
            spot: make("vs_spot", "fs_spot", true),
            directional: make("vs_directional", "fs_directional", false),
            sphere: upload_volume(device, "light sphere", sphere_volume()),
            cone: upload_volume(device, "light cone", cone_volume()),
            layout,
            lights,
            shadow_mats,
            bind_group,
            shadow_view,
            shadow_sampler,
            counts: (0, 0, 0),
            depth_tested,
        }
    }

    fn bind(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        lights: &wgpu::Buffer,
        shadow_mats: &wgpu::Buffer,
        (shadow_view, shadow_sampler): (&wgpu::TextureView, &wgpu::Sampler),
    ) -> wgpu::BindGroup {
        let entries = [
            bind::buffer(0, lights),
            bind::buffer(1, shadow_mats),
            bind::tex(2, shadow_view),
            bind::sampler(3, shadow_sampler),
        ];
        bind::group(device, "light lists", layout, &entries)
    }

    /// Uploads the frame's lights and shadow matrices (`view` is the camera's world → view).
    pub fn prepare(&mut self, gpu: &Gpu, set: &LightSet, view: Mat4) {
        let device = &gpu.device;
        let light_bytes = std::mem::size_of_val(set.gpu.as_slice()) as u64;
        let mut rebind = false;
        if light_bytes > self.lights.size() {
            self.lights = storage(device, "lights", light_bytes.next_power_of_two());
            rebind = true;
        }
        let inv_view = view.inverse();
        let mats: Vec<[[f32; 4]; 4]> = set
            .shadow_view_proj
            .iter()
            .map(|m| (*m * inv_view).to_cols_array_2d())
            .collect();
        let mat_bytes = std::mem::size_of_val(mats.as_slice()) as u64;
        if mat_bytes > self.shadow_mats.size() {
            self.shadow_mats = storage(device, "shadow matrices", mat_bytes.next_power_of_two());
            rebind = true;
        }
        if rebind {
            self.bind_group = Self::bind(
                device,
                &self.layout,
                &self.lights,
                &self.shadow_mats,
                (&self.shadow_view, &self.shadow_sampler),
            );
        }
        if !set.gpu.is_empty() {
            gpu.queue.write_buffer(
                &self.lights,
                0,
                bytemuck::cast_slice::<GpuLight, u8>(&set.gpu),
            );
        }
        if !mats.is_empty() {
            gpu.queue
                .write_buffer(&self.shadow_mats, 0, bytemuck::cast_slice(&mats));
        }
        self.counts = (set.points, set.spots, set.directionals);
    }

    /// Clears the light buffer and adds every light of the last [`LightPass::prepare`].
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        let t = ctx.targets;
        let out = color_attachment(&t.light.view, Some(wgpu::Color::TRANSPARENT));
        // Read-only depth: tested against, and sampled through the G-buffer group.
        let depth = depth_read_only(&t.gbuffer.depth.view).filter(|_| self.depth_tested);
        let mut pass = ctx.pass(encoder, "light", &[out], depth);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &t.gbuffer_bind_group, &[]);
        pass.set_bind_group(2, &self.bind_group, &[]);
        let (points, spots, dirs) = self.counts;
        if points > 0 {
            pass.set_pipeline(&self.point);
            pass.set_vertex_buffer(0, self.sphere.vertices.slice(..));
            pass.set_index_buffer(self.sphere.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.sphere.count, 0, 0..points);
        }
        if spots > 0 {
            pass.set_pipeline(&self.spot);
            pass.set_vertex_buffer(0, self.cone.vertices.slice(..));
            pass.set_index_buffer(self.cone.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.cone.count, 0, points..points + spots);
        }
        if dirs > 0 {
            pass.set_pipeline(&self.directional);
            let first = points + spots;
            pass.draw(0..3, first..first + dirs);
        }
    }

    /// The light list of the last prepare (points, then spots, then directionals).
    pub fn lights_buffer(&self) -> &wgpu::Buffer {
        &self.lights
    }

    /// Draw calls of the last encoded frame.
    pub fn draw_calls(&self) -> u32 {
        let (p, s, d) = self.counts;
        u32::from(p > 0) + u32::from(s > 0) + u32::from(d > 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volumes_enclose_the_unit_shapes() {
        let (v, idx) = sphere_volume();
        for f in idx.chunks_exact(3) {
            let (a, b, c) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
            let n = (b - a).cross(c - a).normalize();
            // Outward winding and every face plane outside the unit sphere.
            assert!(n.dot(a) >= 1.0, "{}", n.dot(a));
        }
        let (v, idx) = cone_volume();
        for f in idx.chunks_exact(3) {
            let (a, b, c) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
            let n = (b - a).cross(c - a).normalize();
            let centroid = (a + b + c) / 3.0;
            assert!(
                n.dot(centroid - Vec3::new(0.0, 0.0, 0.5)) > 0.0,
                "inward face"
            );
        }
    }
}
