//! Render materials (thesis §6.4 as the engine's G-buffer reads them): diffuse colour and map
//! (alpha = emissive strength), normal map (alpha = height), detail map, emissive colour,
//! specular intensity and the index into the shininess exponents.

/// The Blinn-Phong exponents the G-buffer's 2-bit index selects.
pub const SPECULAR_EXPONENTS: [f32; 4] = [30.0, 60.0, 120.0, 250.0];

/// Repeat of the detail map per UV unit when a material does not say.
pub const DEFAULT_DETAIL_SCALE: f32 = 6.0;

/// What the diffuse map's alpha channel means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiffuseAlpha {
    /// Emissive strength (the engine's convention, `extras.diffuse_alpha = "emissive"`).
    Emissive,
    /// Opacity (glTF `alphaMode` `MASK` or `BLEND`).
    Opacity,
    /// Not used (an ordinary opaque glTF material).
    Unused,
}

/// How a material is composited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AlphaMode {
    /// Drawn into the G-buffer.
    Opaque,
    /// Drawn into the G-buffer; fragments with alpha below the cutoff are discarded.
    Mask { cutoff: f32 },
    /// Transparent: cannot go through the G-buffer, drawn forward after the material pass.
    Blend,
}

/// One material as every geometry pass sees it. Texture fields index
/// [`crate::scene::RenderScene::textures`].
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub name: String,
    /// Linear RGBA multiplier of the diffuse map (glTF `baseColorFactor`).
    pub diffuse_color: [f32; 4],
    pub diffuse_texture: Option<usize>,
    pub diffuse_alpha: DiffuseAlpha,
    pub normal_texture: Option<usize>,
    /// glTF `normalTexture.scale`.
    pub normal_scale: f32,
    /// Relief depth in metres of the normal map's height (alpha), for parallax mapping.
    pub height_scale: f32,
    pub detail_texture: Option<usize>,
    /// Detail map repeats per UV unit.
    pub detail_scale: f32,
    /// Relief depth in metres of the detail normal.
    pub detail_height_scale: f32,
    /// Linear emissive colour (glTF `emissiveFactor`), added on top of the diffuse-alpha glow.
    pub emissive: [f32; 3],
    pub emissive_texture: Option<usize>,
    /// Specular intensity 0..1 (6 bits in the G-buffer).
    pub specular: f32,
    /// Index 0..=3 into [`SPECULAR_EXPONENTS`].
    pub exponent_index: u8,
    pub alpha_mode: AlphaMode,
    pub double_sided: bool,
}

impl Material {
    /// The shininess exponent `m` of the shading model.
    pub fn exponent(&self) -> f32 {
        SPECULAR_EXPONENTS[usize::from(self.exponent_index.min(3))]
    }

    /// True for materials that must be drawn forward (after the material pass).
    pub fn is_transparent(&self) -> bool {
        matches!(self.alpha_mode, AlphaMode::Blend)
    }

    /// The 8-bit "phong packed" G-buffer value: 6 bits of specular intensity, 2 bits of
    /// exponent index (`spec6 << 2 | index`).
    pub fn phong_packed(&self) -> u8 {
        let spec = (self.specular.clamp(0.0, 1.0) * 63.0).round() as u8;
        spec << 2 | self.exponent_index.min(3)
    }

    /// The material of primitives without one: white, no maps, a little specular.
    pub fn default_material() -> Self {
        Self {
            name: "default".to_owned(),
            diffuse_color: [1.0; 4],
            diffuse_texture: None,
            diffuse_alpha: DiffuseAlpha::Unused,
            normal_texture: None,
            normal_scale: 1.0,
            height_scale: 0.0,
            detail_texture: None,
            detail_scale: DEFAULT_DETAIL_SCALE,
            detail_height_scale: 0.0,
            emissive: [0.0; 3],
            emissive_texture: None,
            specular: 0.2,
            exponent_index: 0,
            alpha_mode: AlphaMode::Opaque,
            double_sided: false,
        }
    }
}

/// Specular intensity and exponent index for a plain glTF material without the engine's
/// extras: Blinn-Phong exponent `2/α⁴ − 2` of roughness `α` (α² as the GGX width), snapped to
/// the nearest of [`SPECULAR_EXPONENTS`] in log space; intensity falls with roughness.
pub fn specular_from_roughness(roughness: f32) -> (f32, u8) {
    let r = roughness.clamp(0.05, 1.0);
    let exponent = (2.0 / r.powi(4) - 2.0).max(1.0);
    let index = SPECULAR_EXPONENTS
        .iter()
        .enumerate()
        .min_by(|a, b| {
            let da = (a.1.ln() - exponent.ln()).abs();
            let db = (b.1.ln() - exponent.ln()).abs();
            da.total_cmp(&db)
        })
        .map_or(0, |(i, _)| i as u8);
    (0.5 * (1.0 - r) + 0.04, index)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phong_packing_and_exponents() {
        let mut m = Material::default_material();
        m.specular = 1.0;
        m.exponent_index = 3;
        assert_eq!(m.phong_packed(), 255);
        assert_eq!(m.exponent(), 250.0);
        m.specular = 0.0;
        m.exponent_index = 1;
        assert_eq!(m.phong_packed(), 1);
    }

    #[test]
    fn roughness_maps_to_exponents() {
        assert_eq!(specular_from_roughness(1.0).1, 0);
        assert_eq!(specular_from_roughness(0.3).1, 3);
        assert!(specular_from_roughness(0.2).0 > specular_from_roughness(0.9).0);
    }
}
