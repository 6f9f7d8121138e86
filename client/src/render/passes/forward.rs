//! Forward shading, for what cannot go through the G-buffer: the transparent (glTF `BLEND`)
//! draws of a frame, sorted back to front by the distance of their centres, drawn after the
//! material pass, alpha-blended into the HDR frame, depth-tested against the G-buffer depth
//! without writing it, faded out where they meet the opaque surface behind them, and lit by
//! the frame's directional lights plus the point/spot lights nearest to them (a bounded list,
//! [`select_lights`]). Also the naive forward baseline the render bench compares the deferred
//! light pass with (the opaque scene lit by every light, depth written). Spot-light shadow maps
//! are not sampled here. WGSL in `shaders/forward.wgsl`.

use glam::{Mat4, Vec3};

use super::super::framework::bind::{self, storage_entry, unfilterable, uniform_entry};
use super::super::framework::pipeline::{self, color_target, depth_test};
use super::super::framework::{
    FrameCtx, MESH_WGSL, MeshSource, OBJECTS_WGSL, Pipeline, color_attachment, depth_clear,
    depth_read_only, draw_meshes, pass_shader,
};
use super::super::gpu::Gpu;
use super::super::gpu_scene::{DrawCmd, GpuMaterial, GpuScene, ObjectTransform, STATIC_MESH};
use super::super::lights::{GpuLight, LightSet};
use super::super::targets::{HDR_FORMAT, SharedLayouts, Targets};
use crate::scene::RenderOctree;

/// Point and spot lights a transparent surface is lit by (the nearest ones).
pub const MAX_FORWARD_LOCAL_LIGHTS: usize = 8;
/// Directional lights a transparent surface is lit by (the first ones of the frame).
pub const MAX_FORWARD_DIRECTIONAL_LIGHTS: usize = 4;
/// Size of the bounded light list (`MAX_NEAR_LIGHTS` in `forward.wgsl`).
pub const MAX_FORWARD_LIGHTS: usize = MAX_FORWARD_LOCAL_LIGHTS + MAX_FORWARD_DIRECTIONAL_LIGHTS;
/// Default distance (m) over which a transparent surface fades out before the opaque surface
/// behind it.
pub const DEFAULT_SOFT_FADE: f32 = 0.05;

/// The `NearLights` uniform of `forward.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct NearLights {
    /// Point lights, spot lights, directional lights (in that order in `lights`), 0.
    pub counts: [u32; 4],
    /// Soft fade distance (m), 0, 0, 0.
    pub params: [f32; 4],
    pub lights: [GpuLight; MAX_FORWARD_LIGHTS],
}

impl NearLights {
    /// The lights in use, in shader order.
    pub fn used(&self) -> &[GpuLight] {
        let n = (self.counts[0] + self.counts[1] + self.counts[2]) as usize;
        &self.lights[..n.min(MAX_FORWARD_LIGHTS)]
    }
}

/// The bounded light list of the transparent draws: every directional light (up to
/// [`MAX_FORWARD_DIRECTIONAL_LIGHTS`]) and the [`MAX_FORWARD_LOCAL_LIGHTS`] point/spot lights
/// of `set` nearest to any of `centres` (view space; the camera when empty), nearest meaning
/// the distance from the centre to the light's sphere of influence. Points come before spots,
/// each nearest first.
pub fn select_lights(set: &LightSet, centres: &[Vec3], soft_fade: f32) -> NearLights {
    let camera = [Vec3::ZERO];
    let centres = if centres.is_empty() {
        &camera[..]
    } else {
        centres
    };
    let points = set.points as usize;
    let locals = (points + set.spots as usize).min(set.gpu.len());
    let gap = |l: &GpuLight| {
        let p = Vec3::new(l.position[0], l.position[1], l.position[2]);
        centres
            .iter()
            .map(|c| (c.distance(p) - l.position[3]).max(0.0))
            .fold(f32::INFINITY, f32::min)
    };
    let mut near: Vec<(f32, usize)> = (0..locals).map(|i| (gap(&set.gpu[i]), i)).collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    near.truncate(MAX_FORWARD_LOCAL_LIGHTS);
    // Points first (the shader tells them from spots by position in the list).
    near.sort_by_key(|&(_, i)| i >= points);
    let mut out = NearLights {
        counts: [0; 4],
        params: [soft_fade.max(0.0), 0.0, 0.0, 0.0],
        lights: [<GpuLight as bytemuck::Zeroable>::zeroed(); MAX_FORWARD_LIGHTS],
    };
    let mut n = 0;
    for &(_, i) in &near {
        out.lights[n] = set.gpu[i];
        out.counts[usize::from(i >= points)] += 1;
        n += 1;
    }
    for l in set.gpu[locals..]
        .iter()
        .take(MAX_FORWARD_DIRECTIONAL_LIGHTS)
    {
        out.lights[n] = *l;
        out.counts[2] += 1;
        n += 1;
    }
    out
}

/// The view-space centre of a draw: its octree range's bounds for the static world, its mesh's
/// bounds otherwise, moved by its object transform.
pub fn draw_centre(
    scene: &GpuScene,
    octree: Option<&RenderOctree>,
    objects: &[ObjectTransform],
    view: Mat4,
    d: &DrawCmd,
) -> Vec3 {
    let from_octree = octree
        .filter(|_| d.mesh == STATIC_MESH)
        .and_then(|o| o.draw_bounds(d.first_index))
        .filter(|b| !b.is_empty())
        .map(|b| b.centre());
    let local = from_octree
        .or_else(|| {
            scene
                .meshes
                .get(d.mesh as usize)
                .map(|m| Vec3::from(m.centre))
        })
        .unwrap_or(Vec3::ZERO);
    let model = objects
        .get(d.object as usize)
        .map_or(Mat4::IDENTITY, |o| Mat4::from_cols_array_2d(&o.model));
    view.transform_point3(model.transform_point3(local))
}

/// The forward pass.
#[derive(Debug)]
pub struct ForwardPass {
    transparent: wgpu::RenderPipeline,
    opaque: wgpu::RenderPipeline,
    /// Group 3 of the opaque baseline: every light and their counts.
    all_lights_layout: wgpu::BindGroupLayout,
    /// Group 3 of the transparent draws: the bounded light list and the G-buffer depth.
    near_layout: wgpu::BindGroupLayout,
    counts: wgpu::Buffer,
    near_buffer: wgpu::Buffer,
    near_bind_group: wgpu::BindGroup,
    all_lights_bind_group: Option<wgpu::BindGroup>,
    /// Whether the adapter can test against the depth buffer while the shader reads it.
    read_only_depth: bool,
    /// This frame's transparent draws, back to front, and their view-space centres.
    sorted: Vec<DrawCmd>,
    centres: Vec<Vec3>,
    keyed: Vec<(f32, DrawCmd, Vec3)>,
    /// Distance (m) over which transparent surfaces fade out before the opaque surface behind.
    pub soft_fade: f32,
    /// The light list uploaded for this frame.
    pub near_lights: NearLights,
}

impl ForwardPass {
    /// `object_layout` and `material_layout` are the G-buffer pass's groups 1 and 2.
    pub fn new(
        gpu: &Gpu,
        shared: &SharedLayouts,
        targets: &Targets,
        object_layout: &wgpu::BindGroupLayout,
        material_layout: &wgpu::BindGroupLayout,
    ) -> Self {
        let device = &gpu.device;
        let read_only_depth = gpu.read_only_depth();
        let all_lights_layout = bind::layout(
            device,
            "forward all lights",
            &[storage_entry(0), uniform_entry(1)],
        );
        let near_entries = [
            uniform_entry(2),
            // The scene depth as an unfilterable float (see `SharedLayouts::gbuffer`).
            unfilterable(3),
        ];
        let near_layout = bind::layout(device, "forward near lights", &near_entries);
        let module = pass_shader!(device, "forward", [OBJECTS_WGSL, MESH_WGSL]);
        let make = |group3: &wgpu::BindGroupLayout, transparent: bool, label: &str| {
            let groups = [
                Some(&shared.frame),
                Some(object_layout),
                Some(material_layout),
                Some(group3),
            ];
            let layout = pipeline::layout(device, label, &groups);
            let depth = depth_test(!transparent, wgpu::CompareFunction::Less);
            let blend = transparent.then_some(wgpu::BlendState::ALPHA_BLENDING);
            let targets = [color_target(HDR_FORMAT, blend)];
            let (cull, entry) = if transparent {
                // Glass is seen from both sides.
                (None, "fs_transparent")
            } else {
                (Some(wgpu::Face::Back), "fs_opaque")
            };
            Pipeline::mesh(label, &module, &layout, cull)
                .depth((!transparent || read_only_depth).then_some(depth))
                .fragment(entry, &targets)
                .build(device)
        };
        let counts = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("forward light counts"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let near_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("forward near lights"),
            size: std::mem::size_of::<NearLights>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let near_bind_group = Self::bind_near(device, &near_layout, &near_buffer, targets);
        Self {
            transparent: make(&near_layout, true, "forward transparent"),
            opaque: make(&all_lights_layout, false, "forward opaque"),
            all_lights_layout,
            near_layout,
            counts,
            near_buffer,
            near_bind_group,
            all_lights_bind_group: None,
            read_only_depth,
            sorted: Vec::new(),
            centres: Vec::new(),
            keyed: Vec::new(),
            soft_fade: DEFAULT_SOFT_FADE,
            near_lights: select_lights(&LightSet::default(), &[], DEFAULT_SOFT_FADE),
        }
    }

    fn bind_near(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        buffer: &wgpu::Buffer,
        targets: &Targets,
    ) -> wgpu::BindGroup {
        let entries = [
            bind::buffer(2, buffer),
            bind::tex(3, &targets.gbuffer.depth.view),
        ];
        bind::group(device, "forward near lights", layout, &entries)
    }

    /// Rebinds the G-buffer depth after the targets were recreated.
    pub fn resize(&mut self, gpu: &Gpu, targets: &Targets) {
        self.near_bind_group =
            Self::bind_near(&gpu.device, &self.near_layout, &self.near_buffer, targets);
    }

    /// Picks this frame's transparent draws out of `draws` (the frame's culled draws) and sorts
    /// them back to front by the view-space distance of their centres ([`draw_centre`]).
    pub fn collect_transparent(
        &mut self,
        scene: &GpuScene,
        octree: Option<&RenderOctree>,
        draws: &[DrawCmd],
        objects: &[ObjectTransform],
        view: Mat4,
    ) {
        self.keyed.clear();
        for d in draws {
            if !scene
                .materials
                .get(d.material as usize)
                .is_some_and(|m| m.transparent)
            {
                continue;
            }
            let c = draw_centre(scene, octree, objects, view, d);
            self.keyed.push((c.length_squared(), *d, c));
        }
        // Farthest first; equal distances keep the caller's order.
        self.keyed.sort_by(|a, b| b.0.total_cmp(&a.0));
        self.sorted.clear();
        self.centres.clear();
        for &(_, d, c) in &self.keyed {
            self.sorted.push(d);
            self.centres.push(c);
        }
    }

    /// This frame's transparent draws in drawing order (back to front).
    pub fn transparent_draws(&self) -> &[DrawCmd] {
        &self.sorted
    }

    /// Uploads the bounded light list of the transparent draws (chosen from the frame's
    /// visible lights `set`) and binds the light pass's full list (`lights`, as uploaded by
    /// `LightPass::prepare`) for the opaque baseline.
    pub fn prepare(&mut self, gpu: &Gpu, set: &LightSet, lights: &wgpu::Buffer) {
        self.near_lights = select_lights(set, &self.centres, self.soft_fade);
        gpu.queue
            .write_buffer(&self.near_buffer, 0, bytemuck::bytes_of(&self.near_lights));
        gpu.queue.write_buffer(
            &self.counts,
            0,
            bytemuck::cast_slice(&[set.points, set.spots, set.directionals, 0]),
        );
        let entries = [bind::buffer(0, lights), bind::buffer(1, &self.counts)];
        self.all_lights_bind_group = Some(bind::group(
            &gpu.device,
            "forward all lights",
            &self.all_lights_layout,
            &entries,
        ));
    }

    /// Blends this frame's transparent draws (see [`ForwardPass::collect_transparent`]) into
    /// `target` (the current HDR frame); returns the number of draw calls.
    pub fn encode_transparent(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        meshes: &MeshSource,
        target: &wgpu::TextureView,
    ) -> u32 {
        if self.sorted.is_empty() {
            return 0;
        }
        // Read-only: no depth ops, so the shader may read the same texture.
        let depth =
            depth_read_only(&ctx.targets.gbuffer.depth.view).filter(|_| self.read_only_depth);
        let mut pass = ctx.pass(encoder, "forward", &[color_attachment(target, None)], depth);
        pass.set_pipeline(&self.transparent);
        pass.set_bind_group(3, &self.near_bind_group, &[]);
        Self::draw(&mut pass, ctx, meshes, &self.sorted, true)
    }

    /// The naive forward baseline: clears `target` and the depth buffer and draws the opaque
    /// `draws` lit by every light; returns the number of draw calls.
    pub fn encode_opaque(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        meshes: &MeshSource,
        draws: &[DrawCmd],
        target: &wgpu::TextureView,
    ) -> u32 {
        let Some(lights) = &self.all_lights_bind_group else {
            return 0;
        };
        let colors = [color_attachment(target, Some(wgpu::Color::BLACK))];
        let depth = depth_clear(&ctx.targets.gbuffer.depth.view);
        let mut pass = ctx.pass(encoder, "forward opaque", &colors, depth);
        pass.set_pipeline(&self.opaque);
        pass.set_bind_group(3, lights, &[]);
        Self::draw(&mut pass, ctx, meshes, draws, false)
    }

    /// The `draws` whose material is (or is not) transparent, each material's group set when
    /// it changes.
    fn draw(
        pass: &mut wgpu::RenderPass<'_>,
        ctx: &FrameCtx,
        meshes: &MeshSource,
        draws: &[DrawCmd],
        transparent: bool,
    ) -> u32 {
        let mut material = u32::MAX;
        let kind = |m: &GpuMaterial| m.transparent == transparent;
        draw_meshes(
            pass,
            ctx,
            meshes,
            draws,
            |m| m.filter(|m| kind(m)),
            // Skinned meshes are drawn in their bind pose here (no skinned forward pipeline).
            |pass, d, m, _skinned| {
                if d.material != material {
                    pass.set_bind_group(2, &m.bind_group, &[]);
                    material = d.material;
                }
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(x: f32, r: f32) -> GpuLight {
        GpuLight {
            position: [x, 0.0, 0.0, r],
            color: [1.0, 1.0, 1.0, 1.0],
            direction: [0.0, 0.0, -1.0, 0.0],
            cone: [1.0, 1.0, 0.0, -1.0],
        }
    }

    #[test]
    fn the_light_list_keeps_the_nearest_locals_and_the_directionals() {
        let mut set = LightSet::default();
        // 12 points at x = 0, 10, …, 110 (radius 1), 2 spots at x = 5 and 200, 5 directionals.
        for i in 0..12 {
            set.gpu.push(point(i as f32 * 10.0, 1.0));
        }
        set.gpu.push(point(5.0, 1.0));
        set.gpu.push(point(200.0, 1.0));
        for _ in 0..5 {
            let mut d = point(0.0, 0.0);
            d.direction = [0.0, -1.0, 0.0, 0.0];
            set.gpu.push(d);
        }
        (set.points, set.spots, set.directionals) = (12, 2, 5);
        // Near x = 100: points at 100, 110, 90, 80, … and the spot at 200 is farther than
        // the 8th point (at 60), the spot at 5 too.
        let near = select_lights(&set, &[Vec3::new(100.0, 0.0, 0.0)], 0.1);
        assert_eq!(near.counts, [8, 0, 4, 0]);
        let xs: Vec<f32> = near.used()[..8].iter().map(|l| l.position[0]).collect();
        assert_eq!(xs, vec![100.0, 90.0, 110.0, 80.0, 70.0, 60.0, 50.0, 40.0]);
        assert!(near.used()[8..].iter().all(|l| l.direction[1] == -1.0));
        // Near the origin: the spot at 5 makes it, listed after the points.
        let near = select_lights(&set, &[Vec3::ZERO], 0.1);
        assert_eq!(near.counts, [7, 1, 4, 0]);
        assert_eq!(near.used()[7].position[0], 5.0);
        // No centres: measured from the camera (the origin).
        assert_eq!(select_lights(&set, &[], 0.1).counts, [7, 1, 4, 0]);
        assert_eq!(near.params[0], 0.1);
    }
}
