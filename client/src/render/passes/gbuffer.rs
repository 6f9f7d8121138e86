//! The G-buffer pass (thesis §6.2, §7.3): draws the visible opaque geometry once into albedo +
//! emissive, octahedral shading/plane normals, per-pixel velocity and the phong-packed
//! specular, with depth. A depth-only pre-pass over the opaque (non-alpha-tested) draws runs
//! first, so the shading pass's early depth test shades each pixel about once however the
//! draws overlap (a CPU rasteriser pays for every shaded fragment). Owns the object-transform and material bind group layouts; WGSL in
//! `shaders/gbuffer.wgsl`.

use std::cell::RefCell;

use super::super::gpu::Gpu;
use super::super::gpu_scene::{DrawCmd, GpuScene};
use super::super::targets::{self, DEPTH_FORMAT, GBUFFER_FORMATS, SharedLayouts};
use super::super::{FrameCtx, shader_module};
use crate::scene::Vertex;

/// The G-buffer pass.
#[derive(Debug)]
pub struct GbufferPass {
    /// Indexed by `[double_sided][alpha_test]`: back-face culled or not, and the opaque entry
    /// point (no discard, so depth is tested before shading) or the alpha-testing one.
    pipelines: [[wgpu::RenderPipeline; 2]; 2],
    /// The depth pre-pass, indexed by `double_sided`.
    depth_pipelines: [wgpu::RenderPipeline; 2],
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
        let object_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("gbuffer objects"),
            entries: &[targets::storage_entry(0)],
        });
        let material_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("gbuffer material"),
            entries: &[
                targets::uniform_entry(0),
                targets::filterable(1),
                targets::filterable(2),
                targets::filterable(3),
                targets::filterable(4),
                targets::sampler_entry(5, true),
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("gbuffer"),
            bind_group_layouts: &[
                Some(&shared.frame),
                Some(&object_layout),
                Some(&material_layout),
            ],
            immediate_size: 0,
        });
        let module = shader_module(
            device,
            "gbuffer.wgsl",
            include_str!("../../../../shaders/gbuffer.wgsl"),
        );
        let depth_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("gbuffer depth pre-pass"),
            bind_group_layouts: &[Some(&shared.frame), Some(&object_layout)],
            immediate_size: 0,
        });
        // The same vertex entry point as the shading pass, so both compute identical depths.
        let make_depth = |cull: Option<wgpu::Face>, label: &str| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&depth_layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(Vertex::layout())],
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode: cull,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: None,
                multiview_mask: None,
                cache: None,
            })
        };
        let depth_pipelines = [
            make_depth(Some(wgpu::Face::Back), "gbuffer depth pre-pass"),
            make_depth(None, "gbuffer depth pre-pass double-sided"),
        ];
        let targets: Vec<Option<wgpu::ColorTargetState>> =
            GBUFFER_FORMATS.iter().map(|f| Some((*f).into())).collect();
        let make = |cull: Option<wgpu::Face>, entry: &str, label: &str| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(Vertex::layout())],
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode: cull,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    // Equal to the pre-pass depth where it drew; alpha-tested draws (not in
                    // the pre-pass) test and write as usual.
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets: &targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        Self {
            pipelines: [
                [
                    make(Some(wgpu::Face::Back), "fs_main", "gbuffer"),
                    make(Some(wgpu::Face::Back), "fs_masked", "gbuffer masked"),
                ],
                [
                    make(None, "fs_main", "gbuffer double-sided"),
                    make(None, "fs_masked", "gbuffer double-sided masked"),
                ],
            ],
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
        scene: &GpuScene,
        objects: &wgpu::BindGroup,
        draws: &[DrawCmd],
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("gbuffer depth"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &ctx.targets.gbuffer.depth.view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: ctx.timestamps("gbuffer depth"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, objects, &[]);
        let mut mesh = u32::MAX;
        let mut double_sided = None;
        for d in draws {
            let Some(m) = scene.materials.get(d.material as usize) else {
                continue;
            };
            if m.transparent || m.alpha_test {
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
            if double_sided != Some(m.double_sided) {
                pass.set_pipeline(&self.depth_pipelines[usize::from(m.double_sided)]);
                double_sided = Some(m.double_sided);
            }
            pass.draw_indexed(
                d.first_index..d.first_index + d.index_count,
                0,
                d.object..d.object + 1,
            );
        }
    }

    /// Runs the depth pre-pass over `draws` (sorted by the caller front to back), then clears
    /// the G-buffer colours and shades them. With the depth already resolved the shading order
    /// does not matter, so the shading pass draws them grouped by material (each material's
    /// bindings set once) with adjacent index ranges merged into one draw.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        ctx: &FrameCtx,
        scene: &GpuScene,
        objects: &wgpu::BindGroup,
        draws: &[DrawCmd],
    ) {
        self.encode_depth(encoder, ctx, scene, objects, draws);
        let t = ctx.targets;
        let clear = |view| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("gbuffer"),
            color_attachments: &[
                clear(&t.gbuffer.albedo.view),
                clear(&t.gbuffer.normals.view),
                clear(&t.gbuffer.velocity.view),
                clear(&t.gbuffer.material.view),
            ],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &t.gbuffer.depth.view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Load,
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: ctx.timestamps("gbuffer"),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, objects, &[]);
        let mut mesh = u32::MAX;
        let mut material = u32::MAX;
        let mut pipeline = None;
        let mut sorted = self.by_material.borrow_mut();
        group_by_material(draws, &mut sorted);
        for d in sorted.iter() {
            let Some(m) = scene.materials.get(d.material as usize) else {
                continue;
            };
            if m.transparent {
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
            let key = (m.double_sided, m.alpha_test);
            if pipeline != Some(key) {
                pass.set_pipeline(&self.pipelines[usize::from(key.0)][usize::from(key.1)]);
                pipeline = Some(key);
            }
            if d.material != material {
                pass.set_bind_group(2, &m.bind_group, &[]);
                material = d.material;
            }
            pass.draw_indexed(
                d.first_index..d.first_index + d.index_count,
                0,
                d.object..d.object + 1,
            );
        }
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
