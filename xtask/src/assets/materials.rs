//! Engine material definitions and their glTF form: textures generated from `texture`, the
//! standard PBR fields for ordinary viewers, and the engine's `extras` (detail map, specular,
//! exponent index, alpha-channel meanings, relief depth).

use anyhow::Result;
use serde_json::{Value, json};

use super::glb::{GltfBuilder, num};
use super::texture::{DETAIL_RELIEF_DEPTH, Detail, Pattern, detail_map, material_maps};

/// Texture size in texels (square).
pub const TEXTURE_SIZE: u32 = 128;
/// Metres of surface one texture repeat covers (1 UV unit).
pub const UV_METRES: f64 = 2.0;
/// Detail maps repeat this many times per UV unit.
pub const DETAIL_SCALE: f64 = 6.0;

#[derive(Debug, Clone, Copy)]
pub struct MaterialDef {
    pub name: &'static str,
    pub pattern: Pattern,
    pub detail: Detail,
    /// Specular intensity 0..1 (6 bits in the G-buffer).
    pub specular: f64,
    /// Index into the shininess exponents {30, 60, 120, 250}.
    pub exponent_index: u32,
    pub roughness: f64,
}

pub const CONCRETE: MaterialDef = MaterialDef {
    name: "concrete",
    pattern: Pattern::Concrete,
    detail: Detail::Fine,
    specular: 0.15,
    exponent_index: 0,
    roughness: 0.9,
};
pub const BRICK: MaterialDef = MaterialDef {
    name: "brick",
    pattern: Pattern::Brick,
    detail: Detail::Fine,
    specular: 0.1,
    exponent_index: 0,
    roughness: 0.85,
};
pub const METAL: MaterialDef = MaterialDef {
    name: "metal",
    pattern: Pattern::Metal,
    detail: Detail::Scratch,
    specular: 0.8,
    exponent_index: 3,
    roughness: 0.35,
};
pub const PANEL_EMISSIVE: MaterialDef = MaterialDef {
    name: "panel_emissive",
    pattern: Pattern::PanelEmissive,
    detail: Detail::Scratch,
    specular: 0.6,
    exponent_index: 2,
    roughness: 0.4,
};
pub const ROOF_TILES: MaterialDef = MaterialDef {
    name: "roof_tiles",
    pattern: Pattern::RoofTiles,
    detail: Detail::Fine,
    specular: 0.3,
    exponent_index: 1,
    roughness: 0.7,
};
pub const SUIT: MaterialDef = MaterialDef {
    name: "suit",
    pattern: Pattern::Suit,
    detail: Detail::Fine,
    specular: 0.25,
    exponent_index: 1,
    roughness: 0.75,
};
pub const GLOW: MaterialDef = MaterialDef {
    name: "glow",
    pattern: Pattern::Glow,
    detail: Detail::Fine,
    specular: 0.5,
    exponent_index: 2,
    roughness: 0.5,
};

fn detail_name(d: Detail) -> &'static str {
    match d {
        Detail::Fine => "detail_fine",
        Detail::Scratch => "detail_scratch",
    }
}

/// A generated PNG and its file stem (e.g. `brick_diffuse`).
#[derive(Debug, Clone)]
pub struct TextureFile {
    pub stem: String,
    pub png: Vec<u8>,
}

/// Adds the materials (in order) with their textures; returns their material indices and the
/// PNGs that were embedded.
pub fn add_materials(
    b: &mut GltfBuilder,
    defs: &[MaterialDef],
) -> Result<(Vec<usize>, Vec<TextureFile>)> {
    let mut files = Vec::new();
    let mut details: Vec<(Detail, usize)> = Vec::new();
    let mut indices = Vec::new();
    for def in defs {
        let detail_tex = match details.iter().find(|(d, _)| *d == def.detail) {
            Some(&(_, t)) => t,
            None => {
                let stem = detail_name(def.detail).to_owned();
                let png = detail_map(def.detail, TEXTURE_SIZE, UV_METRES / DETAIL_SCALE).png()?;
                let t = b.png_texture(&stem, &png);
                files.push(TextureFile { stem, png });
                details.push((def.detail, t));
                t
            }
        };
        let (diffuse, normal) = material_maps(def.pattern, TEXTURE_SIZE, UV_METRES);
        let mut tex = |suffix: &str, png: Vec<u8>| {
            let stem = format!("{}_{suffix}", def.name);
            let t = b.png_texture(&stem, &png);
            files.push(TextureFile { stem, png });
            t
        };
        let d = tex("diffuse", diffuse.png()?);
        let n = tex("normal", normal.png()?);
        indices.push(b.material(material_json(def, d, n, detail_tex)));
    }
    Ok((indices, files))
}

fn material_json(def: &MaterialDef, diffuse: usize, normal: usize, detail: usize) -> Value {
    json!({
        "name": def.name,
        "pbrMetallicRoughness": {
            "baseColorTexture": {"index": diffuse},
            "metallicFactor": 0,
            "roughnessFactor": num(def.roughness as f32),
        },
        "normalTexture": {"index": normal, "scale": 1},
        "extras": {
            "detail_texture": detail,
            "detail_scale": num(DETAIL_SCALE as f32),
            "specular": num(def.specular as f32),
            "exponent_index": def.exponent_index,
            "diffuse_alpha": "emissive",
            "normal_alpha": "height",
            "height_scale": num(def.pattern.relief_depth() as f32),
            "detail_height_scale": num(DETAIL_RELIEF_DEPTH as f32),
        },
    })
}
