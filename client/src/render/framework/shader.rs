//! Shader modules: a pass's WGSL (`shaders/<name>.wgsl`) compiled after its preludes,
//! concatenated in front of the pass's source: `shaders/common.wgsl` always, then
//! `shaders/common_gbuffer.wgsl` for the passes that read the G-buffer,
//! `shaders/common_objects.wgsl` for the passes that draw the scene's meshes (the objects and
//! their joint palettes) and `shaders/common_mesh.wgsl` after it for those that draw them with
//! their materials. [`pass_shader!`]
//! loads a pass's file by name.

/// The WGSL prelude every pass shares (frame uniforms, normal and phong packing, the
/// fullscreen triangle, the light model).
pub const COMMON_WGSL: &str = include_str!("../../../../shaders/common.wgsl");

/// The G-buffer read bindings at group 1 (the layout of `SharedLayouts::gbuffer`).
pub const GBUFFER_WGSL: &str = include_str!("../../../../shaders/common_gbuffer.wgsl");

/// The drawn objects at group 1 (transforms, joint palettes) and the skinned vertex input.
pub const OBJECTS_WGSL: &str = include_str!("../../../../shaders/common_objects.wgsl");

/// The scene-mesh interface (after [`OBJECTS_WGSL`]): the material at group 2, the vertex
/// input.
pub const MESH_WGSL: &str = include_str!("../../../../shaders/common_mesh.wgsl");

fn compile(device: &wgpu::Device, label: &str, parts: &[&str]) -> wgpu::ShaderModule {
    let mut full = String::with_capacity(parts.iter().map(|p| p.len() + 1).sum());
    for part in parts {
        full.push_str(part);
        full.push('\n');
    }
    full.pop();
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(full.into()),
    })
}

/// Compiles [`COMMON_WGSL`] followed by a pass's own source.
pub fn shader_module(device: &wgpu::Device, label: &str, source: &str) -> wgpu::ShaderModule {
    compile(device, label, &[COMMON_WGSL, source])
}

/// Compiles [`COMMON_WGSL`], then `preludes` ([`GBUFFER_WGSL`], [`MESH_WGSL`]) in order, then a
/// pass's own source.
pub fn shader_module_with(
    device: &wgpu::Device,
    label: &str,
    preludes: &[&str],
    source: &str,
) -> wgpu::ShaderModule {
    let mut parts = vec![COMMON_WGSL];
    parts.extend_from_slice(preludes);
    parts.push(source);
    compile(device, label, &parts)
}

/// The shader module of the pass named `$name`: `shaders/$name.wgsl` after the common prelude
/// and the listed ones (see [`shader_module_with`]), e.g.
/// `pass_shader!(device, "ssao", [GBUFFER_WGSL])`. Used from `render/passes/`, whose files sit
/// as deep as this one.
macro_rules! pass_shader {
    ($device:expr, $name:literal) => {
        $crate::render::framework::pass_shader!($device, $name, [])
    };
    ($device:expr, $name:literal, [$($prelude:expr),*]) => {
        $crate::render::framework::shader::shader_module_with(
            $device,
            concat!($name, ".wgsl"),
            &[$($prelude),*],
            include_str!(concat!("../../../../shaders/", $name, ".wgsl")),
        )
    };
}
pub(crate) use pass_shader;
