//! The mesh draw loop: [`draw_meshes`], the one loop over a frame's [`DrawCmd`]s that the
//! G-buffer, shadow and forward passes run (mesh buffers bound when the mesh changes, one
//! instance per object), and [`MeshSource`], what it reads.

use super::super::gpu_scene::{DrawCmd, GpuMaterial, GpuScene};
use super::ctx::FrameCtx;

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
/// skips the draw; a skinned mesh's skin goes to vertex buffer 1), `bind` sets what the
/// selection needs (pipeline — the skinned one when its last argument says the mesh is skinned
/// —, material group), and the draw is issued as instance `object`. Returns the number of draw
/// calls.
pub fn draw_meshes<'m, K>(
    pass: &mut wgpu::RenderPass<'_>,
    ctx: &FrameCtx,
    source: &MeshSource<'m>,
    draws: &[DrawCmd],
    mut select: impl FnMut(Option<&'m GpuMaterial>) -> Option<K>,
    mut bind: impl FnMut(&mut wgpu::RenderPass<'_>, &DrawCmd, K, bool),
) -> u32 {
    pass.set_bind_group(0, ctx.frame_bind_group, &[]);
    pass.set_bind_group(1, source.objects, &[]);
    let scene = source.scene;
    let (mut mesh, mut calls, mut skinned) = (u32::MAX, 0, false);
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
            skinned = match &gm.skin {
                Some(skin) => {
                    pass.set_vertex_buffer(1, skin.slice(..));
                    true
                }
                None => false,
            };
            mesh = d.mesh;
        }
        bind(pass, d, key, skinned);
        pass.draw_indexed(
            d.first_index..d.first_index + d.index_count,
            0,
            d.object..d.object + 1,
        );
        calls += 1;
    }
    calls
}
