//! One module per render pass, each paired with `shaders/<same name>.wgsl` (see the pass
//! convention in `render/mod.rs`). Their shared plumbing lives in `render/framework/`.

pub mod bloom;
pub mod debug_view;
pub mod dof;
pub mod edge_aa;
pub mod forward;
pub mod gbuffer;
pub mod hud;
pub mod light;
pub mod material;
pub mod motion_blur;
pub mod particles;
pub mod present;
pub mod shadow;
pub mod skybox;
pub mod ssao;
pub mod tonemap;
