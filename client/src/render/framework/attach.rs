//! Render pass attachments as the passes use them: colour attachments that clear or load,
//! depth attachments that clear, load or are read-only, and a colour clear in a pass of its own.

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
