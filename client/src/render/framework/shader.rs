//! Shader modules: a pass's WGSL (`shaders/<name>.wgsl`) compiled after its prelude,
//! `shaders/common.wgsl`, concatenated in front of the pass's source; [`pass_shader!`] loads
//! a pass's file by name.

/// The WGSL prelude every pass shares (frame uniforms, normal and phong packing, the
/// fullscreen triangle, the light model).
pub const COMMON_WGSL: &str = include_str!("../../../../shaders/common.wgsl");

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

/// The shader module of the pass named `$name`: `shaders/$name.wgsl` after its prelude (see
/// [`shader_module`]). Used from `render/passes/`, whose files sit as deep as this one.
macro_rules! pass_shader {
    ($device:expr, $name:literal) => {
        $crate::render::framework::shader::shader_module(
            $device,
            concat!($name, ".wgsl"),
            include_str!(concat!("../../../../shaders/", $name, ".wgsl")),
        )
    };
}
pub(crate) use pass_shader;
