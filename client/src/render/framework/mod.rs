//! The GPU plumbing every pass uses, in one place (after Fyrox's `renderer/framework`): what a
//! pass gets while encoding ([`FrameCtx`]), shader modules with their WGSL preludes, bind
//! layout and bind group helpers and the group shapes passes share, the pipeline builders
//! (fullscreen and mesh), attachments, and the render pass, fullscreen draw and mesh draw
//! loops. Passes import from here; this module imports no
//! pass and nothing that orchestrates them (`frame.rs`, `post.rs`, `render/mod.rs`).

pub mod attach;
pub mod bind;
pub mod ctx;
pub mod draw;
pub mod filter;
pub mod inputs;
pub mod pipeline;
pub mod shader;

pub use attach::{clear_target, color_attachment, depth_clear, depth_load, depth_read_only};
pub use ctx::{FrameCtx, FullscreenStep};
pub use draw::{MeshSource, draw_meshes};
pub use pipeline::{Fullscreen, Pipeline};
pub(crate) use shader::pass_shader;
pub use shader::{
    COMMON_WGSL, GBUFFER_WGSL, MESH_WGSL, OBJECTS_WGSL, shader_module, shader_module_with,
};
