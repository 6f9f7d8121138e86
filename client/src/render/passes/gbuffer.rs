//! The G-buffer pass (thesis §6.2, §7.3): draws the visible opaque geometry once into albedo +
//! emissive, octahedral shading/plane normals, per-pixel velocity and the phong-packed
//! specular, with depth. A depth-only pre-pass over the opaque (non-alpha-tested) draws runs
//! first, so the shading pass's early depth test shades each pixel about once however the
//! draws overlap (a CPU rasteriser pays for every shaded fragment). Owns the object-transform and material bind group layouts; WGSL in
//! `shaders/gbuffer.wgsl`.

use std::cell::RefCell;

use super::super::framework::bind::{
    self, filterable, sampler_entry, storage_entry, uniform_entry,
};
use super::super::framework::pipeline::{self, depth_test};
use super::super::framework::{
    FrameCtx, MESH_WGSL, MeshSource, OBJECTS_WGSL, Pipeline, color_attachment, depth_clear,
    depth_load, draw_meshes, pass_shader,
};
use super::super::gpu::Gpu;
use super::super::gpu_scene::{DrawCmd, GpuMaterial};
use super::super::targets::{GBUFFER_FORMATS, SharedLayouts};

/// The G-buffer pass.
#[derive(Debug)]
pub struct GbufferPass {
    /// Indexed by `[skinned][double_sided][alpha_test]`: rigid or skinned vertices (the
    /// object's joint palette), back-face culled or not, and the opaque entry point (no
    /// discard, so depth is tested before shading) or the alpha-testing one.
    pipelines: [[[wgpu::RenderPipeline; 2]; 2]; 2],
    /// The depth pre-pass, indexed by `[skinned][double_sided]`.
    depth_pipelines: [[wgpu::RenderPipeline; 2]; 2],
    /// The shading pass's draws, reordered by material with adjacent index ranges merged.
    by_material: RefCell<Vec<DrawCmd>>,
    /// Group 1: `objects` storage buffer.
    pub object_layout: wgpu::BindGroupLayout,
    /// Group 2: one material.
    pub material_layout: wgpu::BindGroupLayout,
}

impl GbufferPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts) -> Self {
        let device = &gpu.device;
        // Objects, then the frame's joint palettes (skinned meshes).
        let object_layout = bind::layout(
            device,
            "gbuffer objects",
            &[storage_entry(0), storage_entry(1)],
        );
        let material_entries = [
            uniform_entry(0),
            filterable(1),
            filterable(2),
            filterable(3),
            filterable(4),
            sampler_entry(5, true),
        ];
        let material_layout = bind::layout(device, "gbuffer material", &material_entries);
        let groups = [
            Some(&shared.frame),
            Some(&object_layout),
            Some(&material_layout),
        ];
        let layout = pipeline::layout(device, "gbuffer", &groups);
        let module = pass_shader!(device, "gbuffer", [OBJECTS_WGSL, MESH_WGSL]);
        let depth_layout = pipeline::layout(device, "gbuffer depth pre-pass", &groups[..2]);
        // The same vertex entry point as the shading pass, so both compute identical depths.
        let make_depth = |skinned: bool, cull: Option<wgpu::Face>, label: &str| {
            Pipeline::scene_mesh(skinned, label, &module, &depth_layout, cull)
                .depth(Some(depth_test(true, wgpu::CompareFunction::Less)))
                .build(device)
        };
        let depth_pipelines = [false, true].map(|skinned| {
            [
                make_depth(skinned, Some(wgpu::Face::Back), "gbuffer depth pre-pass"),
                make_depth(skinned, None, "gbuffer depth pre-pass double-sided"),
            ]
        });
        let targets: Vec<Option<wgpu::ColorTargetState>> =
            GBUFFER_FORMATS.iter().map(|f| Some((*f).into())).collect();
        // Equal to the pre-pass depth where it drew; alpha-tested draws (not in the pre-pass)
        // test and write as usual.
        let depth = depth_test(true, wgpu::CompareFunction::LessEqual);
        let make = |skinned: bool, cull: Option<wgpu::Face>, entry: &str, label: &str| {
            Pipeline::scene_mesh(skinned, label, &module, &layout, cull)
                .depth(Some(depth.clone()))
                .fragment(entry, &targets)
                .build(device)
        };
        Self {
            pipelines: [false, true].map(|s| {
                [
                    [
                        make(s, Some(wgpu::Face::Back), "fs_main", "gbuffer"),
                        make(s, Some(wgpu::Face::Back), "fs_masked", "gbuffer masked"),
                    ],
                    [
                        make(s, None, "fs_main", "gbuffer double-sided"),
                        make(s, None, "fs_masked", "gbuffer double-sided masked"),
                    ],
                ]
            }),
            depth_pipelines,
            by_material: RefCell::new(Vec::new()),
            object_layout,
            material_layout,
        }
    }

    /// The depth pre-pass: clears depth and draws the opaque, not alpha-tested `draws`.
    fn encode_depth(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        meshes: &MeshSource,
        draws: &[DrawCmd],
    ) {
        let depth = depth_clear(&ctx.targets.gbuffer.depth.view);
        let mut pass = ctx.pass(encoder, "gbuffer depth", &[], depth);
        let mut double_sided = None;
        let opaque = |m: &GpuMaterial| !m.transparent && !m.alpha_test;
        draw_meshes(
            &mut pass,
            ctx,
            meshes,
            draws,
            |m| m.filter(|m| opaque(m)),
            |pass, _, m, skinned| {
                let key = (skinned, m.double_sided);
                if double_sided != Some(key) {
                    pass.set_pipeline(
                        &self.depth_pipelines[usize::from(skinned)][usize::from(m.double_sided)],
                    );
                    double_sided = Some(key);
                }
            },
        );
    }

    /// Runs the depth pre-pass over `draws` (sorted by the caller front to back), then clears
    /// the G-buffer colours and shades them. With the depth already resolved the shading order
    /// does not matter, so the shading pass draws them grouped by material (each material's
    /// bindings set once) with adjacent index ranges merged into one draw.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        meshes: &MeshSource,
        draws: &[DrawCmd],
    ) {
        self.encode_depth(encoder, ctx, meshes, draws);
        let g = &ctx.targets.gbuffer;
        let clear = Some(wgpu::Color::TRANSPARENT);
        let colors = [
            color_attachment(&g.albedo.view, clear),
            color_attachment(&g.normals.view, clear),
            color_attachment(&g.velocity.view, clear),
            color_attachment(&g.material.view, clear),
        ];
        let mut pass = ctx.pass(encoder, "gbuffer", &colors, depth_load(&g.depth.view));
        let mut material = u32::MAX;
        let mut pipeline = None;
        let mut sorted = self.by_material.borrow_mut();
        group_by_material(draws, &mut sorted);
        let opaque = |m: &GpuMaterial| !m.transparent;
        draw_meshes(
            &mut pass,
            ctx,
            meshes,
            &sorted,
            |m| m.filter(|m| opaque(m)),
            |pass, d, m, skinned| {
                let key = (skinned, m.double_sided, m.alpha_test);
                if pipeline != Some(key) {
                    let [s, ds, at] = [key.0, key.1, key.2].map(usize::from);
                    pass.set_pipeline(&self.pipelines[s][ds][at]);
                    pipeline = Some(key);
                }
                if d.material != material {
                    pass.set_bind_group(2, &m.bind_group, &[]);
                    material = d.material;
                }
            },
        );
    }
}

/// `draws` reordered by (material, mesh, object, first index) into `out`, with draws whose
/// index ranges touch merged.
fn group_by_material(draws: &[DrawCmd], out: &mut Vec<DrawCmd>) {
    out.clear();
    out.extend_from_slice(draws);
    out.sort_unstable_by_key(|d| (d.material, d.mesh, d.object, d.first_index));
    let mut merged = 0;
    for i in 0..out.len() {
        let d = out[i];
        if merged > 0 {
            let last = &mut out[merged - 1];
            if (last.material, last.mesh, last.object) == (d.material, d.mesh, d.object)
                && last.first_index + last.index_count == d.first_index
            {
                last.index_count += d.index_count;
                continue;
            }
        }
        out[merged] = d;
        merged += 1;
    }
    out.truncate(merged);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draw(material: u32, first_index: u32, index_count: u32) -> DrawCmd {
        DrawCmd {
            mesh: 0,
            material,
            first_index,
            index_count,
            object: 0,
        }
    }

    #[test]
    fn draws_group_by_material_and_adjacent_ranges_merge() {
        let draws = [
            draw(1, 30, 6),
            draw(0, 0, 6),
            draw(1, 36, 3),
            draw(0, 12, 6),
            draw(0, 6, 6),
        ];
        let mut out = Vec::new();
        group_by_material(&draws, &mut out);
        assert_eq!(out, vec![draw(0, 0, 18), draw(1, 30, 9)]);
        // Gaps and other objects stay separate draws.
        let mut other = draw(0, 18, 6);
        other.object = 1;
        group_by_material(&[draw(0, 0, 6), draw(0, 12, 6), other], &mut out);
        assert_eq!(out, vec![draw(0, 0, 6), draw(0, 12, 6), other]);
    }
}
