//! Every frame-sized texture the passes share, with labels and formats in one place (the
//! G-buffer, the light buffer, the HDR frame pair, SSAO, the tonemapped and final frames), the
//! bind group layouts every pass shares (frame uniforms at group 0, the G-buffer for reading),
//! and their recreation on resize.

use super::framework::bind::{tex, unfilterable, uniform_entry};

/// Albedo RGB (stored sRGB-encoded for precision in the darks) + emissive in alpha (linear).
pub const ALBEDO_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Octahedral view-space shading normal (rg) and plane normal (ba).
pub const NORMALS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// Screen-uv motion since the previous frame.
pub const VELOCITY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg16Float;
/// Phong-packed specular: 6 bits intensity, 2 bits exponent index.
pub const MATERIAL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
/// Scene depth, sampled for position reconstruction.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Light buffer and HDR frames.
pub const HDR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// Ambient occlusion (half resolution).
pub const SSAO_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
/// Tonemapped and final frames (stored sRGB, blended linearly).
pub const LDR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// The G-buffer colour formats in attachment order.
pub const GBUFFER_FORMATS: [wgpu::TextureFormat; 4] = [
    ALBEDO_FORMAT,
    NORMALS_FORMAT,
    VELOCITY_FORMAT,
    MATERIAL_FORMAT,
];

/// Bytes per pixel of the G-buffer including depth (the SPEC allows ≤ 24).
pub fn gbuffer_bytes_per_pixel() -> u32 {
    GBUFFER_FORMATS
        .iter()
        .chain(std::iter::once(&DEPTH_FORMAT))
        .map(|f| f.block_copy_size(None).unwrap_or(4))
        .sum()
}

/// Colour-attachment bytes per sample as WebGPU counts them (the SPEC allows ≤ 32).
pub fn gbuffer_attachment_bytes_per_sample() -> u32 {
    GBUFFER_FORMATS
        .iter()
        .map(|f| f.target_pixel_byte_cost().unwrap_or(16))
        .sum()
}

/// A texture with its default view.
#[derive(Debug)]
pub struct Target {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
}

impl Target {
    pub fn new(
        device: &wgpu::Device,
        label: &str,
        (width, height): (u32, u32),
        format: wgpu::TextureFormat,
        usage: wgpu::TextureUsages,
    ) -> Self {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: width.max(1),
                height: height.max(1),
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Self { texture, view }
    }
}

/// The G-buffer (thesis table 7.1 with octahedral normals and a separate velocity target).
#[derive(Debug)]
pub struct GBuffer {
    pub albedo: Target,
    pub normals: Target,
    pub velocity: Target,
    pub material: Target,
    pub depth: Target,
}

/// Bind group layouts shared by all passes.
#[derive(Debug)]
pub struct SharedLayouts {
    /// Group 0: the [`crate::render::FrameUniforms`] block.
    pub frame: wgpu::BindGroupLayout,
    /// The G-buffer for reading (declared in `shaders/common_gbuffer.wgsl`).
    pub gbuffer: wgpu::BindGroupLayout,
}

impl SharedLayouts {
    /// The groups of a pass reading the G-buffer: the frame uniforms, the G-buffer, then `own`.
    pub fn with_gbuffer<'a>(
        &'a self,
        own: &'a wgpu::BindGroupLayout,
    ) -> [Option<&'a wgpu::BindGroupLayout>; 3] {
        [Some(&self.frame), Some(&self.gbuffer), Some(own)]
    }

    pub fn new(device: &wgpu::Device) -> Self {
        let frame = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame uniforms"),
            entries: &[uniform_entry(0)],
        });
        let gbuffer = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("gbuffer read"),
            entries: &[
                unfilterable(0),
                unfilterable(1),
                unfilterable(2),
                unfilterable(3),
                // Depth as an unfilterable float: GLSL cannot texelFetch a depth sampler.
                unfilterable(4),
            ],
        });
        Self { frame, gbuffer }
    }
}

/// All frame-sized targets.
#[derive(Debug)]
pub struct Targets {
    pub width: u32,
    pub height: u32,
    pub gbuffer: GBuffer,
    /// The G-buffer bound for reading (layout `SharedLayouts::gbuffer`).
    pub gbuffer_bind_group: wgpu::BindGroup,
    /// Additive light buffer: rgb diffuse `Σ C·N·L`, a luminance-weighted specular.
    pub light: Target,
    /// The HDR frame and its ping-pong partner.
    pub hdr: [Target; 2],
    /// Ambient occlusion at half resolution (1 = unoccluded).
    pub ssao: Target,
    /// The bloom buffer at quarter resolution (written by the bloom pass, added to the frame).
    pub bloom: Target,
    /// The final frame (after edge AA and HUD); copied out for screenshots.
    pub output: Target,
}

impl Targets {
    pub fn new(device: &wgpu::Device, layouts: &SharedLayouts, width: u32, height: u32) -> Self {
        use wgpu::TextureUsages as U;
        let size = (width, height);
        let rt = U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC;
        let gbuffer = GBuffer {
            albedo: Target::new(device, "gbuffer albedo+emissive", size, ALBEDO_FORMAT, rt),
            normals: Target::new(device, "gbuffer normals", size, NORMALS_FORMAT, rt),
            velocity: Target::new(device, "gbuffer velocity", size, VELOCITY_FORMAT, rt),
            material: Target::new(device, "gbuffer phong packed", size, MATERIAL_FORMAT, rt),
            depth: Target::new(device, "gbuffer depth", size, DEPTH_FORMAT, rt),
        };
        let gbuffer_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("gbuffer read"),
            layout: &layouts.gbuffer,
            entries: &[
                tex(0, &gbuffer.albedo.view),
                tex(1, &gbuffer.normals.view),
                tex(2, &gbuffer.velocity.view),
                tex(3, &gbuffer.material.view),
                tex(4, &gbuffer.depth.view),
            ],
        });
        let half = (width.div_ceil(2), height.div_ceil(2));
        Self {
            width,
            height,
            gbuffer,
            gbuffer_bind_group,
            light: Target::new(device, "light buffer", size, HDR_FORMAT, rt),
            hdr: [
                Target::new(device, "hdr frame 0", size, HDR_FORMAT, rt),
                Target::new(device, "hdr frame 1", size, HDR_FORMAT, rt),
            ],
            ssao: Target::new(device, "ssao", half, SSAO_FORMAT, rt | U::COPY_DST),
            bloom: Target::new(
                device,
                "bloom",
                (width.div_ceil(4), height.div_ceil(4)),
                HDR_FORMAT,
                rt | U::COPY_DST,
            ),
            output: Target::new(device, "output frame", size, LDR_FORMAT, rt),
        }
    }

    /// `(width, height)`.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// `(width, height)` of the half-resolution targets.
    pub fn half_size(&self) -> (u32, u32) {
        (self.width.div_ceil(2), self.height.div_ceil(2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gbuffer_fits_the_spec_budget() {
        assert!(gbuffer_attachment_bytes_per_sample() <= 32);
        assert!(
            gbuffer_bytes_per_pixel() <= 24,
            "{}",
            gbuffer_bytes_per_pixel()
        );
    }
}
