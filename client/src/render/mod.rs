//! The deferred renderer (thesis §6–§7) on wgpu: device setup for headless/offscreen rendering,
//! the frame targets, the camera, and the orchestration of one frame through its passes. It owns
//! no scene loading (that is `crate::scene`) and no window or input handling.
//!
//! # Frame order (SPEC §5)
//! [`frame::encode_frame`] records one frame, in this order:
//!
//! 1. `shadow` — depth maps for the shadowed spot lights;
//! 2. `gbuffer` — all visible geometry once, no lighting, into [`targets::GBuffer`];
//! 3. `ssao` — half-resolution ambient occlusion + bilateral filter into `Targets::ssao`;
//! 4. `light` — instanced light volumes, additive into the HDR light buffer `Targets::light`;
//! 5. `material` — `albedo × (light · directAtt + ambient · ao + emissive · 2) + specular` into
//!    the HDR frame `Targets::hdr[0]`;
//! 6. `skybox`, then the transparent surfaces back to front (`forward`: blended, depth-tested
//!    without writing, lit by the directional and the nearest point/spot lights), then
//!    `particles`, into the HDR frame;
//! 7. `bloom`, `motion_blur`, `dof` on the HDR frame (ping-pong between `Targets::hdr[0]` and
//!    `Targets::hdr[1]`, the frame's current slot is `FrameCtx::hdr_current`);
//! 8. `tonemap` — HDR → sRGB into `Targets::output` (only when edge AA is off);
//! 9. `edge_aa` — tonemaps as it reads the HDR frame, with depth edge detection and smoothing,
//!    into `Targets::output` (one pass instead of tonemap + edge AA);
//! 10. `hud` — text and shapes over `Targets::output`; `debug_view` replaces the output with one
//!     buffer when a debug view is selected.
//!
//! # Pass convention
//! Every pass is a module in `passes/` paired with `shaders/<same name>.wgsl`, and one struct.
//! A pass imports its plumbing from `framework/` (and data from `targets`, `camera`,
//! `gpu_scene`, `lights`, `features`), never from `frame.rs`, `post.rs` or this module:
//!
//! ```text
//! pub struct FooPass { pipelines, samplers, bind groups that reference targets, … }
//! impl FooPass {
//!     pub fn new(gpu: &Gpu, shared: &SharedLayouts, targets: &Targets) -> Self;
//!     pub fn prepare(&mut self, gpu: &Gpu, …frame data);       // optional per-frame uploads
//!     pub fn resize(&mut self, gpu: &Gpu, targets: &Targets);   // rebuild target bind groups
//!     pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx, …inputs);
//! }
//! ```
//!
//! - Bind group 0 of every pipeline is the shared per-frame uniform block
//!   ([`camera::FrameUniforms`], layout `SharedLayouts::frame`, bound as `ctx.frame_bind_group`);
//!   a pass's own resources start at group 1.
//! - A pass never creates bind groups per frame for targets; it builds them in `new`/`resize`
//!   (for ping-pong inputs, one per slot). Per-frame data goes through `queue.write_buffer`.
//! - A render pass opens with `ctx.pass("name", …)` (or `ctx.fullscreen`), which asks the
//!   profiler for its `timestamp_writes` under that name, so the bench and
//!   the debug overlay get per-pass GPU times; it is `None` when profiling is off.
//! - The WGSL of a pass is `shaders/common.wgsl` (frame uniforms and packing helpers), then
//!   `shaders/common_gbuffer.wgsl` when it reads the G-buffer or `shaders/common_mesh.wgsl`
//!   when it draws the scene's meshes, then `shaders/<name>.wgsl`, built with
//!   `framework::pass_shader!`.

pub mod camera;
pub mod features;
pub mod font;
pub mod frame;
pub mod framework;
pub mod gpu;
pub mod gpu_scene;
pub mod lights;
pub mod passes;
pub mod post;
pub mod profiler;
pub mod readback;
pub mod shading;
pub mod targets;

pub use camera::FrameEnv;
pub use camera::{Camera, FrameUniforms};
pub use features::{DebugView, Features, Quality};
pub use frame::{FrameDesc, FrameStats, Renderer};
pub use framework::FrameCtx;
pub use gpu::{Backend, Gpu, RenderError};
pub use gpu_scene::{DrawCmd, GpuScene, ObjectTransform};
pub use lights::LightSet;
pub use passes::hud::HudLayer;
pub use targets::{SharedLayouts, Targets};
