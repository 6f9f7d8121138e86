//! Procedural, tileable material textures: a diffuse map (RGB, emissive strength in alpha) and a
//! tangent-space normal map derived from the same height field (XYZ, height in alpha) per
//! material, plus detail maps (detail normal in RGB, diffuse and gloss modulation in alpha).
//! Everything comes from the integer hash in `math`, and PNG encoding uses a fixed pure-Rust
//! compressor, so the bytes are reproducible.

use anyhow::Context as _;

use super::math::{PI, fbm, hash3, sin_cos, unit, value_noise};

/// Physical look of one texel.
#[derive(Debug, Clone, Copy)]
struct Surface {
    rgb: [f64; 3],
    /// 0 = not emissive, 1 = full emissive strength.
    emissive: f64,
    /// 0 = deepest, 1 = the top of the surface relief.
    height: f64,
}

/// The procedural materials.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pattern {
    Concrete,
    Brick,
    Metal,
    PanelEmissive,
    RoofTiles,
    Suit,
    Glow,
}

/// The detail textures shared between materials.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detail {
    /// Fine grain for stone, brick and cloth.
    Fine,
    /// Scratches and streaks for metal.
    Scratch,
}

impl Pattern {
    /// Depth in metres of the full 0..1 height range, used for the normal map (and stored in the
    /// material extras as `height_scale` for parallax).
    pub fn relief_depth(self) -> f64 {
        match self {
            Self::Concrete => 0.008,
            Self::Brick => 0.012,
            Self::Metal => 0.006,
            Self::PanelEmissive => 0.005,
            Self::RoofTiles => 0.02,
            Self::Suit => 0.002,
            Self::Glow => 0.0,
        }
    }
}

/// Relief depth of detail maps, in metres.
pub const DETAIL_RELIEF_DEPTH: f64 = 0.0015;

/// An RGBA8 image, square.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub size: u32,
    pub rgba: Vec<u8>,
}

impl Image {
    pub fn png(&self) -> anyhow::Result<Vec<u8>> {
        encode_png(self.size, self.size, &self.rgba)
    }

    pub fn texel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = ((y * self.size + x) * 4) as usize;
        [
            self.rgba[i],
            self.rgba[i + 1],
            self.rgba[i + 2],
            self.rgba[i + 3],
        ]
    }
}

/// RGBA8 PNG with fdeflate compression and adaptive filtering: no timestamps or other varying
/// chunks, and no dependence on which zlib backend the workspace enables.
pub fn encode_png(width: u32, height: u32, rgba: &[u8]) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_deflate_compression(png::DeflateCompression::FdeflateUltraFast);
        enc.set_filter(png::Filter::Adaptive);
        let mut w = enc.write_header().context("writing PNG header")?;
        w.write_image_data(rgba).context("writing PNG data")?;
        w.finish().context("finishing PNG")?;
    }
    Ok(out)
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn fract(x: f64) -> f64 {
    x - x.floor()
}

/// Distance in cell units from `f` ∈ [0, 1) to the nearest cell edge.
fn edge(f: f64) -> f64 {
    f.min(1.0 - f)
}

fn byte(x: f64) -> u8 {
    (x.clamp(0.0, 1.0) * 255.0 + 0.5).floor() as u8
}

fn surface(p: Pattern, u: f64, v: f64) -> Surface {
    match p {
        Pattern::Concrete => {
            let base = fbm(u, v, 4, 5, 11);
            let fine = fbm(u, v, 32, 2, 12);
            // Formwork joints every metre.
            let d = edge(fract(u * 2.0)).min(edge(fract(v * 2.0))) / 2.0;
            let groove = 1.0 - smoothstep(0.002, 0.007, d);
            let p = value_noise(u * 48.0, v * 48.0, 48, 48, 13);
            let pit = ((p - 0.9) / 0.1).max(0.0);
            let h = 0.6 + 0.25 * (base - 0.5) + 0.1 * (fine - 0.5) - 0.35 * groove - 0.35 * pit;
            let g = 0.5 + 0.2 * (base - 0.5) + 0.08 * (fine - 0.5) - 0.12 * groove - 0.12 * pit;
            Surface {
                rgb: [g * 1.02, g, g * 0.95],
                emissive: 0.0,
                height: h,
            }
        }
        Pattern::Brick => {
            let (rows, cols) = (8.0, 4.0);
            let (row, col, fu, fv) = staggered_cell(u, v, rows, cols);
            let e = (edge(fu) / cols).min(edge(fv) / rows);
            let n = fbm(u, v, 16, 3, 22);
            let id = hash3(
                (col as i64).rem_euclid(4) as u32,
                (row as i64).rem_euclid(8) as u32,
                21,
            );
            let var = unit(id);
            let mortar_w = 0.009;
            if e < mortar_w {
                let g = 0.6 * (0.9 + 0.2 * n);
                Surface {
                    rgb: [g, g * 0.97, g * 0.92],
                    emissive: 0.0,
                    height: 0.12 + 0.06 * n,
                }
            } else {
                let bevel = smoothstep(mortar_w, mortar_w + 0.012, e);
                let k = (0.75 + 0.45 * var) * (0.88 + 0.24 * n);
                Surface {
                    rgb: [0.56 * k, 0.25 * k, 0.17 * k],
                    emissive: 0.0,
                    height: 0.45 + 0.4 * bevel + 0.12 * (n - 0.5),
                }
            }
        }
        Pattern::Metal | Pattern::PanelEmissive => {
            let brushed = value_noise(u * 4.0, v * 96.0, 4, 96, 31);
            let fine = fbm(u, v, 32, 2, 32);
            let (pu, pv) = (fract(u * 2.0), fract(v * 2.0));
            let ds = edge(pu).min(edge(pv)) / 2.0;
            let seam = 1.0 - smoothstep(0.002, 0.006, ds);
            // Rivets near each plate corner.
            let mut dome: f64 = 0.0;
            for (cx, cy) in [(0.07, 0.07), (0.93, 0.07), (0.07, 0.93), (0.93, 0.93)] {
                let r = ((pu - cx) * (pu - cx) + (pv - cy) * (pv - cy)).sqrt() / 2.0;
                let radius = 0.011;
                if r < radius {
                    dome = dome.max((1.0 - (r / radius) * (r / radius)).sqrt());
                }
            }
            if p == Pattern::Metal {
                let g =
                    0.56 + 0.12 * (brushed - 0.5) + 0.05 * (fine - 0.5) - 0.2 * seam + 0.08 * dome;
                Surface {
                    rgb: [g * 0.96, g, g * 1.05],
                    emissive: 0.0,
                    height: 0.55 + 0.06 * (brushed - 0.5) + 0.04 * (fine - 0.5) - 0.4 * seam
                        + 0.4 * dome,
                }
            } else {
                // Two glowing stripes per half metre, inset from the plate edges.
                let across = (fract(v * 8.0) - 0.5).abs();
                let inside_u = smoothstep(0.05, 0.08, edge(pu));
                let glow = (1.0 - smoothstep(0.05, 0.09, across)) * inside_u;
                let g = 0.11 + 0.03 * (fine - 0.5) + 0.02 * (brushed - 0.5) - 0.05 * seam;
                let rgb = [
                    g + glow * (0.35 - g),
                    g + glow * (0.85 - g),
                    g * 1.15 + glow * (1.0 - g * 1.15),
                ];
                Surface {
                    rgb,
                    emissive: glow,
                    height: 0.6 - 0.3 * glow - 0.4 * seam + 0.3 * dome + 0.03 * (fine - 0.5),
                }
            }
        }
        Pattern::RoofTiles => {
            let (rows, cols) = (16.0, 8.0);
            let (row, col, fu, fv) = staggered_cell(u, v, rows, cols);
            let n = fbm(u, v, 16, 3, 61);
            let var = unit(hash3(
                (col as i64).rem_euclid(8) as u32,
                (row as i64).rem_euclid(16) as u32,
                62,
            ));
            let gap = 1.0 - smoothstep(0.002, 0.006, edge(fu) / cols);
            let arch = 1.0 - (2.0 * fv - 1.0) * (2.0 * fv - 1.0);
            // Darker toward the top of each row, where the row above overlaps it.
            let overlap = 0.65 + 0.35 * smoothstep(0.0, 0.5, fv);
            let k = (0.75 + 0.5 * var) * (0.9 + 0.2 * n) * (1.0 - 0.5 * gap) * overlap;
            Surface {
                rgb: [0.5 * k, 0.22 * k, 0.13 * k],
                emissive: 0.0,
                height: (0.2 + 0.65 * arch + 0.08 * (n - 0.5)) * (1.0 - 0.7 * gap),
            }
        }
        Pattern::Suit => {
            // Twill-like weave.
            let t = fract(u * 32.0 + v * 32.0);
            let w = 0.5 + 0.5 * sin_cos(2.0 * PI * t).0;
            let n = fbm(u, v, 8, 3, 71);
            let k = 0.85 + 0.15 * w + 0.2 * (n - 0.5);
            Surface {
                rgb: [0.3 * k, 0.35 * k, 0.3 * k],
                emissive: 0.0,
                height: 0.4 + 0.4 * w,
            }
        }
        Pattern::Glow => {
            let n = fbm(u, v, 4, 3, 81);
            Surface {
                rgb: [1.0, 0.55 + 0.15 * n, 0.2],
                emissive: 1.0,
                height: 0.5,
            }
        }
    }
}

/// Tangent-space normals from a wrapping height field (`size` × `size`, row-major, rows going
/// down the image): +X along +u (right), +Y toward image up, +Z out of the surface.
fn normals_from_height(height: &[f64], size: u32, texel_m: f64, depth_m: f64) -> Vec<[f64; 3]> {
    let s = size as usize;
    let h = |x: usize, y: usize| height[(y % s) * s + (x % s)];
    let mut out = Vec::with_capacity(s * s);
    for y in 0..s {
        for x in 0..s {
            let dx = (h(x + 1, y) - h(x + s - 1, y)) * depth_m / (2.0 * texel_m);
            let d_row = (h(x, y + 1) - h(x, y + s - 1)) * depth_m / (2.0 * texel_m);
            // Up the image is minus a row, so ∂h/∂up = -d_row.
            let n = [-dx, d_row, 1.0];
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            out.push(n.map(|c| c / l));
        }
    }
    out
}

fn encode_normal(n: [f64; 3]) -> [u8; 3] {
    n.map(|c| byte(c * 0.5 + 0.5))
}

/// Diffuse (RGB + emissive alpha) and normal (XYZ + height alpha) maps of a pattern covering
/// `tile_m` metres.
pub fn material_maps(p: Pattern, size: u32, tile_m: f64) -> (Image, Image) {
    let n = (size * size) as usize;
    let mut surfaces = Vec::with_capacity(n);
    for y in 0..size {
        for x in 0..size {
            let u = (f64::from(x) + 0.5) / f64::from(size);
            let v = (f64::from(y) + 0.5) / f64::from(size);
            surfaces.push(surface(p, u, v));
        }
    }
    let heights: Vec<f64> = surfaces.iter().map(|s| s.height.clamp(0.0, 1.0)).collect();
    let normals = normals_from_height(&heights, size, tile_m / f64::from(size), p.relief_depth());
    let mut diffuse = Vec::with_capacity(n * 4);
    let mut normal = Vec::with_capacity(n * 4);
    for ((s, nrm), h) in surfaces.iter().zip(&normals).zip(&heights) {
        diffuse.extend(s.rgb.map(byte));
        diffuse.push(byte(s.emissive));
        normal.extend(encode_normal(*nrm));
        normal.push(byte(*h));
    }
    (
        Image {
            size,
            rgba: diffuse,
        },
        Image { size, rgba: normal },
    )
}

/// A detail map covering `tile_m` metres: detail normal in RGB, modulation in alpha (128 ≈ ×1).
pub fn detail_map(d: Detail, size: u32, tile_m: f64) -> Image {
    let segments: Vec<([f64; 2], [f64; 2])> = (0..40u32)
        .map(|i| {
            let a = [unit(hash3(i, 1, 91)), unit(hash3(i, 2, 91))];
            let (s, c) = sin_cos(2.0 * PI * unit(hash3(i, 3, 91)));
            let len = 0.05 + 0.2 * unit(hash3(i, 4, 91));
            (a, [a[0] + c * len, a[1] + s * len])
        })
        .collect();
    let mut heights = Vec::new();
    let mut modulation = Vec::new();
    for y in 0..size {
        for x in 0..size {
            let u = (f64::from(x) + 0.5) / f64::from(size);
            let v = (f64::from(y) + 0.5) / f64::from(size);
            let (h, m) = match d {
                Detail::Fine => {
                    let h = fbm(u, v, 16, 3, 41);
                    (h, 0.5 + 0.35 * (fbm(u, v, 8, 3, 42) - 0.5))
                }
                Detail::Scratch => {
                    let mut dmin = f64::MAX;
                    for (a, b) in &segments {
                        for (ou, ov) in [
                            (-1.0, -1.0),
                            (-1.0, 0.0),
                            (-1.0, 1.0),
                            (0.0, -1.0),
                            (0.0, 0.0),
                            (0.0, 1.0),
                            (1.0, -1.0),
                            (1.0, 0.0),
                            (1.0, 1.0),
                        ] {
                            dmin = dmin.min(segment_distance([u + ou, v + ov], *a, *b));
                        }
                    }
                    let texel = 1.0 / f64::from(size);
                    let scratch = 1.0 - smoothstep(0.3 * texel, 1.2 * texel, dmin);
                    let streak = value_noise(u * 2.0, v * 64.0, 2, 64, 52);
                    let h = 0.7 + 0.15 * (fbm(u, v, 32, 2, 51) - 0.5) - 0.5 * scratch;
                    (h, 0.5 + 0.1 * (streak - 0.5) + 0.25 * scratch)
                }
            };
            heights.push(h.clamp(0.0, 1.0));
            modulation.push(m);
        }
    }
    let normals = normals_from_height(
        &heights,
        size,
        tile_m / f64::from(size),
        DETAIL_RELIEF_DEPTH,
    );
    let mut rgba = Vec::with_capacity(heights.len() * 4);
    for (n, m) in normals.iter().zip(&modulation) {
        rgba.extend(encode_normal(*n));
        rgba.push(byte(*m));
    }
    Image { size, rgba }
}

fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let t = ((ap[0] * ab[0] + ap[1] * ab[1]) / (ab[0] * ab[0] + ab[1] * ab[1])).clamp(0.0, 1.0);
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    (d[0] * d[0] + d[1] * d[1]).sqrt()
}

/// Cell of a running-bond grid (`rows` × `cols`, odd rows shifted by half a cell) holding
/// `(u, v)`: the row and column indices and the position inside the cell, each in [0, 1).
fn staggered_cell(u: f64, v: f64, rows: f64, cols: f64) -> (f64, f64, f64, f64) {
    let row = (v * rows).floor();
    let fv = v * rows - row;
    let shift = if (row as i64).rem_euclid(2) == 1 {
        0.5
    } else {
        0.0
    };
    let cu = u * cols + shift;
    let col = cu.floor();
    (row, col, cu - col, fv)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(v: u8) -> f64 {
        f64::from(v) / 255.0 * 2.0 - 1.0
    }

    #[test]
    fn normal_maps_follow_the_height_in_alpha() {
        let (diffuse, normal) = material_maps(Pattern::Brick, 64, 2.0);
        assert_eq!(diffuse.rgba.len(), 64 * 64 * 4);
        // Where height rises to the right, the normal leans left (-X); where it rises down the
        // image, the normal leans up (+Y).
        let mut agree = 0;
        let mut total = 0;
        for y in 1..63 {
            for x in 1..63 {
                let hx =
                    i32::from(normal.texel(x + 1, y)[3]) - i32::from(normal.texel(x - 1, y)[3]);
                let hy =
                    i32::from(normal.texel(x, y + 1)[3]) - i32::from(normal.texel(x, y - 1)[3]);
                let n = normal.texel(x, y);
                if hx.abs() > 20 {
                    total += 1;
                    agree += usize::from((decode(n[0]) < 0.0) == (hx > 0));
                }
                if hy.abs() > 20 {
                    total += 1;
                    agree += usize::from((decode(n[1]) > 0.0) == (hy > 0));
                }
                assert!(decode(n[2]) > 0.0, "normals point out of the surface");
            }
        }
        assert!(total > 100 && agree == total, "{agree}/{total}");
    }

    #[test]
    fn emissive_alpha_only_on_the_panel_stripes() {
        let (concrete, _) = material_maps(Pattern::Concrete, 64, 2.0);
        assert!(concrete.rgba.chunks(4).all(|t| t[3] == 0));
        let (panel, _) = material_maps(Pattern::PanelEmissive, 64, 2.0);
        let lit = panel.rgba.chunks(4).filter(|t| t[3] > 128).count();
        let dark = panel.rgba.chunks(4).filter(|t| t[3] == 0).count();
        assert!(
            lit > 64 * 64 / 20 && dark > 64 * 64 / 2,
            "lit {lit} dark {dark}"
        );
    }

    #[test]
    fn textures_tile_seamlessly() {
        // The jump across the wrap edge is no larger than typical neighbouring differences.
        let (d, _) = material_maps(Pattern::Concrete, 64, 2.0);
        let diff = |a: [u8; 4], b: [u8; 4]| (i32::from(a[0]) - i32::from(b[0])).abs();
        let wrap: i32 = (0..64).map(|y| diff(d.texel(63, y), d.texel(0, y))).sum();
        let inner: i32 = (0..64).map(|y| diff(d.texel(31, y), d.texel(32, y))).sum();
        assert!(wrap < inner * 3 + 64, "wrap {wrap} inner {inner}");
    }

    #[test]
    fn png_round_trips_and_is_stable() {
        let img = detail_map(Detail::Scratch, 32, 1.0);
        let a = img.png().expect("encode");
        assert_eq!(a, img.png().expect("encode"));
        let mut dec = png::Decoder::new(std::io::Cursor::new(&a))
            .read_info()
            .expect("decode");
        let mut buf = vec![0; dec.output_buffer_size().expect("size")];
        let info = dec.next_frame(&mut buf).expect("frame");
        assert_eq!((info.width, info.height), (32, 32));
        assert_eq!(&buf[..info.buffer_size()], &img.rgba[..]);
    }
}
