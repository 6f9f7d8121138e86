//! Attachments and the mesh draw loop: colour and depth attachments as the passes use them,
//! and [`draw_meshes`], the one loop over a frame's [`DrawCmd`]s that the G-buffer, shadow and
//! forward passes run (mesh buffers bound when the mesh changes, one instance per object).

use super::super::gpu_scene::{DrawCmd, GpuMaterial, GpuScene};
use super::ctx::FrameCtx;

/// A colour attachment that clears to `clear` (or loads when `None`) and stores.
pub fn color_attachment(
    view: &wgpu::TextureView,
    clear: Option<wgpu::Color>,
) -> Option<wgpu::RenderPassColorAttachment<'_>> {
    Some(wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations {
            load: match clear {
                Some(c) => wgpu::LoadOp::Clear(c),
                None => wgpu::LoadOp::Load,
            },
            store: wgpu::StoreOp::Store,
        },
    })
}

fn depth_attachment(
    view: &wgpu::TextureView,
    load: Option<wgpu::LoadOp<f32>>,
) -> Option<wgpu::RenderPassDepthStencilAttachment<'_>> {
    Some(wgpu::RenderPassDepthStencilAttachment {
        view,
        depth_ops: load.map(|load| wgpu::Operations {
            load,
            store: wgpu::StoreOp::Store,
        }),
        stencil_ops: None,
    })
}

/// A depth attachment cleared to 1 and stored.
pub fn depth_clear(view: &wgpu::TextureView) -> Option<wgpu::RenderPassDepthStencilAttachment<'_>> {
    depth_attachment(view, Some(wgpu::LoadOp::Clear(1.0)))
}

/// A depth attachment loaded and stored.
pub fn depth_load(view: &wgpu::TextureView) -> Option<wgpu::RenderPassDepthStencilAttachment<'_>> {
    depth_attachment(view, Some(wgpu::LoadOp::Load))
}

/// A read-only depth attachment (no depth ops): tested against while shaders may read it.
pub fn depth_read_only(
    view: &wgpu::TextureView,
) -> Option<wgpu::RenderPassDepthStencilAttachment<'_>> {
    depth_attachment(view, None)
}

/// Clears a colour target in a pass of its own.
pub fn clear_target(
    encoder: &mut wgpu::CommandEncoder,
    view: &wgpu::TextureView,
    color: wgpu::Color,
) {
    let _ = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("clear"),
        color_attachments: &[color_attachment(view, Some(color))],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    });
}

/// What mesh draws read: the scene's meshes and materials, and the frame's object transforms
/// (group 1 of the mesh pipelines).
#[derive(Debug, Clone, Copy)]
pub struct MeshSource<'a> {
    pub scene: &'a GpuScene,
    pub objects: &'a wgpu::BindGroup,
}

/// Draws `draws` in order with the frame uniforms at group 0 and the objects at group 1. Each
/// draw's material (`None` when its index is out of range) goes through `select`, which skips
/// the draw by returning `None`; then the draw's mesh is bound (when it changed; a missing mesh
/// skips the draw), `bind` sets what the selection needs (pipeline, material group), and the
/// draw is issued as instance `object`. Returns the number of draw calls.
pub fn draw_meshes<'m, K>(
    pass: &mut wgpu::RenderPass<'_>,
    ctx: &FrameCtx,
    source: &MeshSource<'m>,
    draws: &[DrawCmd],
    mut select: impl FnMut(Option<&'m GpuMaterial>) -> Option<K>,
    mut bind: impl FnMut(&mut wgpu::RenderPass<'_>, &DrawCmd, K),
) -> u32 {
    pass.set_bind_group(0, ctx.frame_bind_group, &[]);
    pass.set_bind_group(1, source.objects, &[]);
    let scene = source.scene;
    let (mut mesh, mut calls) = (u32::MAX, 0);
    for d in draws {
        let Some(key) = select(scene.materials.get(d.material as usize)) else {
            continue;
        };
        if d.mesh != mesh {
            let Some(gm) = scene.meshes.get(d.mesh as usize) else {
                continue;
            };
            pass.set_vertex_buffer(0, gm.vertices.slice(..));
            pass.set_index_buffer(gm.indices.slice(..), wgpu::IndexFormat::Uint32);
            mesh = d.mesh;
        }
        bind(pass, d, key);
        pass.draw_indexed(
            d.first_index..d.first_index + d.index_count,
            0,
            d.object..d.object + 1,
        );
        calls += 1;
    }
    calls
}
