//! Textures for the GPU: PNG/JPEG decoding to RGBA8 with size limits, and the full mip chain
//! built on the CPU — colour maps are averaged in linear light (sRGB decoded, averaged,
//! re-encoded), normal and detail maps have their XYZ renormalised at every level.

use std::io::Cursor;

/// Largest accepted width or height of a texture.
pub const MAX_TEXTURE_SIZE: u32 = 8192;

/// What a texture is sampled for; decides its colour space and how mips are averaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TextureUsage {
    /// Diffuse (base colour) map: sRGB RGB; alpha is linear data (emissive strength or opacity).
    Diffuse,
    /// Emissive colour map: sRGB RGB.
    Emissive,
    /// Tangent-space normal map: linear XYZ in RGB (renormalised per mip), alpha = height.
    Normal,
    /// Detail map: a detail normal in RGB like [`TextureUsage::Normal`], alpha modulates diffuse
    /// and gloss around 1 (`2·a`).
    Detail,
}

impl TextureUsage {
    /// True when RGB holds sRGB-encoded colour.
    pub fn is_srgb(self) -> bool {
        matches!(self, Self::Diffuse | Self::Emissive)
    }

    /// The GPU format the mips are meant for (the sampler decodes sRGB).
    pub fn format(self) -> wgpu::TextureFormat {
        if self.is_srgb() {
            wgpu::TextureFormat::Rgba8UnormSrgb
        } else {
            wgpu::TextureFormat::Rgba8Unorm
        }
    }
}

/// Sampler state from the glTF sampler.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplerInfo {
    pub address_u: wgpu::AddressMode,
    pub address_v: wgpu::AddressMode,
    pub mag_filter: wgpu::FilterMode,
    pub min_filter: wgpu::FilterMode,
    pub mipmap_filter: wgpu::MipmapFilterMode,
    /// False when the glTF minification filter is plain NEAREST or LINEAR: sample level 0 only.
    pub mipmaps: bool,
}

impl Default for SamplerInfo {
    /// Repeat, trilinear: the glTF default when a texture has no sampler.
    fn default() -> Self {
        Self {
            address_u: wgpu::AddressMode::Repeat,
            address_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            mipmaps: true,
        }
    }
}

impl SamplerInfo {
    /// A wgpu sampler descriptor for this state.
    pub fn descriptor<'a>(&self, label: Option<&'a str>) -> wgpu::SamplerDescriptor<'a> {
        wgpu::SamplerDescriptor {
            label,
            address_mode_u: self.address_u,
            address_mode_v: self.address_v,
            address_mode_w: wgpu::AddressMode::Repeat,
            mag_filter: self.mag_filter,
            min_filter: self.min_filter,
            mipmap_filter: self.mipmap_filter,
            lod_max_clamp: if self.mipmaps { 32.0 } else { 0.0 },
            ..Default::default()
        }
    }
}

/// A decoded RGBA8 texture with its full mip chain (level 0 first, down to 1×1).
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// The glTF texture (or image) name, or `texture_<index>`.
    pub name: String,
    /// The glTF image it was decoded from.
    pub image: usize,
    pub usage: TextureUsage,
    pub width: u32,
    pub height: u32,
    /// `mips[l]` holds `mip_size(l)` pixels, 4 bytes each, rows tightly packed.
    pub mips: Vec<Vec<u8>>,
    pub sampler: SamplerInfo,
}

impl Texture {
    /// Builds a texture and its mip chain from level-0 RGBA8 pixels.
    /// `rgba.len()` must be `width · height · 4`.
    pub fn from_rgba8(
        name: String,
        image: usize,
        usage: TextureUsage,
        width: u32,
        height: u32,
        rgba: Vec<u8>,
        sampler: SamplerInfo,
    ) -> Self {
        let mips = mip_chain(width, height, rgba, usage);
        Self {
            name,
            image,
            usage,
            width,
            height,
            mips,
            sampler,
        }
    }

    pub fn format(&self) -> wgpu::TextureFormat {
        self.usage.format()
    }

    pub fn mip_level_count(&self) -> u32 {
        self.mips.len() as u32
    }

    /// Size of mip `level`: each level halves (rounding down, at least 1).
    pub fn mip_size(&self, level: u32) -> (u32, u32) {
        mip_size(self.width, self.height, level)
    }
}

/// Size of mip `level` of a `width × height` image.
pub fn mip_size(width: u32, height: u32, level: u32) -> (u32, u32) {
    (
        (width >> level.min(31)).max(1),
        (height >> level.min(31)).max(1),
    )
}

/// Number of levels of a full chain: `floor(log2(max(w, h))) + 1`.
pub fn full_mip_count(width: u32, height: u32) -> u32 {
    32 - width.max(height).max(1).leading_zeros()
}

/// Decodes PNG or JPEG bytes (format from the MIME type when given, else sniffed) to RGBA8.
/// Errors name what is wrong; oversized images are refused before allocation.
pub fn decode_rgba8(bytes: &[u8], mime_type: Option<&str>) -> Result<(u32, u32, Vec<u8>), String> {
    let mut reader = image::ImageReader::new(Cursor::new(bytes));
    match mime_type {
        Some("image/png") => reader.set_format(image::ImageFormat::Png),
        Some("image/jpeg") => reader.set_format(image::ImageFormat::Jpeg),
        Some(other) => {
            return Err(format!(
                "unsupported image MIME type '{other}' (expected image/png or image/jpeg)"
            ));
        }
        None => {
            reader = reader
                .with_guessed_format()
                .map_err(|e| format!("could not sniff the image format: {e}"))?;
            match reader.format() {
                Some(image::ImageFormat::Png | image::ImageFormat::Jpeg) => {}
                Some(f) => return Err(format!("unsupported image format {f:?}")),
                None => return Err("not a PNG or JPEG image".to_owned()),
            }
        }
    }
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIZE);
    limits.max_image_height = Some(MAX_TEXTURE_SIZE);
    limits.max_alloc = Some(512 << 20);
    reader.limits(limits);
    let img = reader
        .decode()
        .map_err(|e| format!("decoding failed: {e}"))?;
    let rgba = img.to_rgba8();
    let (w, h) = rgba.dimensions();
    if w == 0 || h == 0 {
        return Err(format!("image is {w}×{h}"));
    }
    Ok((w, h, rgba.into_raw()))
}

fn srgb_to_linear_table() -> [f32; 256] {
    std::array::from_fn(|i| {
        let c = i as f32 / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    })
}

fn linear_to_srgb_u8(l: f32) -> u8 {
    let l = l.clamp(0.0, 1.0);
    let c = if l <= 0.003_130_8 {
        l * 12.92
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    (c * 255.0).round() as u8
}

fn unorm_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// The full chain from level 0 (`rgba`, consumed) down to 1×1. Each texel of level `l + 1`
/// averages the box of level-`l` texels it covers (exactly 2×2 for even sizes).
pub fn mip_chain(width: u32, height: u32, rgba: Vec<u8>, usage: TextureUsage) -> Vec<Vec<u8>> {
    let table = srgb_to_linear_table();
    let count = full_mip_count(width, height);
    let mut mips = Vec::with_capacity(count as usize);
    mips.push(rgba);
    for level in 1..count {
        let (sw, sh) = mip_size(width, height, level - 1);
        let (dw, dh) = mip_size(width, height, level);
        let src = &mips[level as usize - 1];
        let mut dst = Vec::with_capacity((dw * dh * 4) as usize);
        for y in 0..dh {
            let (y0, y1) = span(y, sh, dh);
            for x in 0..dw {
                let (x0, x1) = span(x, sw, dw);
                let mut sum = [0.0f32; 4];
                for sy in y0..y1 {
                    for sx in x0..x1 {
                        let p = &src[((sy * sw + sx) * 4) as usize..][..4];
                        for c in 0..4 {
                            sum[c] += match usage {
                                u if u.is_srgb() && c < 3 => table[p[c] as usize],
                                TextureUsage::Normal | TextureUsage::Detail if c < 3 => {
                                    f32::from(p[c]) / 127.5 - 1.0
                                }
                                _ => f32::from(p[c]) / 255.0,
                            };
                        }
                    }
                }
                let n = ((y1 - y0) * (x1 - x0)) as f32;
                let avg = sum.map(|s| s / n);
                let texel = match usage {
                    TextureUsage::Diffuse | TextureUsage::Emissive => [
                        linear_to_srgb_u8(avg[0]),
                        linear_to_srgb_u8(avg[1]),
                        linear_to_srgb_u8(avg[2]),
                        unorm_u8(avg[3]),
                    ],
                    TextureUsage::Normal | TextureUsage::Detail => {
                        let v = glam::Vec3::new(avg[0], avg[1], avg[2])
                            .try_normalize()
                            .unwrap_or(glam::Vec3::Z);
                        let e = |c: f32| unorm_u8(c * 0.5 + 0.5);
                        [e(v.x), e(v.y), e(v.z), unorm_u8(avg[3])]
                    }
                };
                dst.extend(texel);
            }
        }
        mips.push(dst);
    }
    mips
}

/// Source texels `[start, end)` covered by destination texel `i` when `src` shrinks to `dst`.
fn span(i: u32, src: u32, dst: u32) -> (u32, u32) {
    let start = i * src / dst;
    let end = ((i + 1) * src).div_ceil(dst).max(start + 1).min(src);
    (start, end)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mip_counts_and_sizes() {
        assert_eq!(full_mip_count(128, 128), 8);
        assert_eq!(full_mip_count(1, 1), 1);
        assert_eq!(full_mip_count(5, 3), 3);
        assert_eq!(mip_size(5, 3, 1), (2, 1));
        assert_eq!(mip_size(5, 3, 2), (1, 1));
        let mips = mip_chain(5, 3, vec![255; 5 * 3 * 4], TextureUsage::Diffuse);
        let sizes: Vec<usize> = mips.iter().map(Vec::len).collect();
        assert_eq!(sizes, vec![60, 8, 4]);
        assert!(mips.iter().flatten().all(|&b| b == 255));
    }

    #[test]
    fn srgb_mips_average_in_linear_light() {
        // Black and white texels: the linear mean 0.5 encodes as sRGB 188, not 128.
        let px = [[0u8, 0, 0, 0], [255, 255, 255, 255]];
        let rgba: Vec<u8> = [0, 1, 1, 0].iter().flat_map(|&i| px[i]).collect();
        let srgb = mip_chain(2, 2, rgba.clone(), TextureUsage::Diffuse);
        assert_eq!(srgb[1], vec![188, 188, 188, 128]);
        // A normal map averages the decoded vectors and renormalises: +X and +Y → (1,1,0)/√2.
        let n = [[255u8, 128, 128, 0], [128, 255, 128, 255]];
        let rgba: Vec<u8> = [0, 1, 1, 0].iter().flat_map(|&i| n[i]).collect();
        let normal = mip_chain(2, 2, rgba, TextureUsage::Normal);
        let m = &normal[1];
        assert!((i32::from(m[0]) - 218).abs() <= 1, "{m:?}");
        assert!((i32::from(m[1]) - 218).abs() <= 1, "{m:?}");
        assert!((i32::from(m[2]) - 128).abs() <= 1, "{m:?}");
        assert_eq!(m[3], 128);
    }

    #[test]
    fn decode_errors_are_messages() {
        assert!(decode_rgba8(b"not an image", None).is_err());
        assert!(decode_rgba8(b"\x89PNG\r\n\x1a\n", Some("image/png")).is_err());
        assert!(decode_rgba8(&[], Some("image/webp")).is_err());
    }
}
