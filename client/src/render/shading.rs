//! The lighting model of the light and material passes as plain Rust (thesis §4.4, §7.2–§7.3,
//! §7.6): the modified falloff that reaches zero at the light's radius, the range-limit test,
//! Blinn-Phong with the packed specular, the G-buffer encodings, and the SSAO weighting of the
//! material pass. `shaders/common.wgsl`, `light.wgsl` and `material.wgsl` implement the same
//! formulas; the render tests compare the GPU against these functions.

use glam::{Vec2, Vec3};

/// The four shininess exponents the 2-bit index of the packed specular selects.
pub const EXPONENTS: [f32; 4] = [30.0, 60.0, 120.0, 250.0];

/// Perceptual threshold `s`: the unmodified attenuation equals `s` at the light's radius.
pub const FALLOFF_THRESHOLD: f32 = 1.0 / 256.0;

/// Constant attenuation term `kc`.
pub const FALLOFF_KC: f32 = 1.0;

/// Attenuation constants of one light (`C = C0 · I(d)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Falloff {
    pub kc: f32,
    pub kl: f32,
    pub kq: f32,
    /// The thesis's `w`, in units of d² (the squared radius).
    pub w: f32,
}

impl Falloff {
    /// The constants for a light of `radius` metres: `kl = 0`, `kc = 1`, and `kq` chosen so the
    /// unmodified formula `1/(kc + kq·d²)` equals [`FALLOFF_THRESHOLD`] at `d = radius`, which
    /// makes `w = radius²` the thesis's choice of `w` (solve `1/(kc+kl·d+kq·d²) = s` for d²).
    pub fn for_radius(radius: f32) -> Self {
        let r2 = (radius * radius).max(1e-8);
        Self {
            kc: FALLOFF_KC,
            kl: 0.0,
            kq: (1.0 / FALLOFF_THRESHOLD - FALLOFF_KC) / r2,
            w: r2,
        }
    }

    /// The unmodified attenuation `1 / (kc + kl·d + kq·d²)`.
    pub fn original(&self, d: f32) -> f32 {
        1.0 / (self.kc + self.kl * d + self.kq * d * d)
    }

    /// The modified attenuation `((w − d²)/w) / (kc + kl·d + kq·d²)`, clamped at zero beyond the
    /// radius.
    pub fn attenuation(&self, d: f32) -> f32 {
        ((self.w - d * d) / self.w).max(0.0) * self.original(d)
    }
}

/// The thesis's range-limit test: a fragment at view-space depth `frag_z` can be lit by a light
/// at view-space depth `light_z` only when it lies within `light_z ± radius`.
pub fn in_range_limits(frag_z: f32, light_z: f32, radius: f32) -> bool {
    frag_z >= light_z - radius && frag_z <= light_z + radius
}

/// Packs specular intensity (0..1, 6 bits) and the exponent index (0..3, 2 bits) into one byte.
pub fn pack_phong(specular: f32, exponent_index: u32) -> u8 {
    let s = (specular.clamp(0.0, 1.0) * 63.0).round() as u8;
    (s << 2) | (exponent_index.min(3) as u8)
}

/// The inverse of [`pack_phong`]: `(specular, exponent index)`.
pub fn unpack_phong(byte: u8) -> (f32, u32) {
    (f32::from(byte >> 2) / 63.0, u32::from(byte & 3))
}

/// Octahedral encoding of a unit vector into `[-1, 1]²`.
pub fn oct_encode(n: Vec3) -> Vec2 {
    let n = n / (n.x.abs() + n.y.abs() + n.z.abs());
    let p = Vec2::new(n.x, n.y);
    if n.z >= 0.0 {
        p
    } else {
        let sign = |v: f32| if v >= 0.0 { 1.0 } else { -1.0 };
        Vec2::new((1.0 - p.y.abs()) * sign(p.x), (1.0 - p.x.abs()) * sign(p.y))
    }
}

/// The inverse of [`oct_encode`].
pub fn oct_decode(e: Vec2) -> Vec3 {
    let mut n = Vec3::new(e.x, e.y, 1.0 - e.x.abs() - e.y.abs());
    let t = (-n.z).max(0.0);
    n.x += if n.x >= 0.0 { -t } else { t };
    n.y += if n.y >= 0.0 { -t } else { t };
    n.normalize()
}

/// What the light pass reads for one pixel, in view space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    pub position: Vec3,
    /// Unit shading normal.
    pub normal: Vec3,
    /// Specular intensity `S·G` (0..1).
    pub specular: f32,
    /// Index into [`EXPONENTS`].
    pub exponent_index: u32,
}

/// One light as the light pass sees it, in view space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ViewLight {
    Directional {
        /// Unit direction the light travels in.
        direction: Vec3,
        color: Vec3,
    },
    Point {
        position: Vec3,
        radius: f32,
        color: Vec3,
    },
    Spot {
        position: Vec3,
        /// Unit direction the cone points in.
        direction: Vec3,
        radius: f32,
        cos_inner: f32,
        cos_outer: f32,
        color: Vec3,
    },
}

/// The spot-light effect: 1 inside the inner cone, 0 outside the outer cone, a smooth step
/// between (the glTF cone model in place of the thesis's `max(-R·L, 0)^p`, so the cone volume
/// bounds the light exactly).
pub fn spot_factor(cos_angle: f32, cos_inner: f32, cos_outer: f32) -> f32 {
    let t = ((cos_angle - cos_outer) / (cos_inner - cos_outer).max(1e-4)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Blinn-Phong for one light and unit vectors: `(max(N·L,0), max(N·H,0)^m · S · (N·L > 0))`.
pub fn blinn_phong(n: Vec3, l: Vec3, v: Vec3, specular: f32, exponent_index: u32) -> (f32, f32) {
    let ndl = n.dot(l);
    if ndl <= 0.0 {
        return (0.0, 0.0);
    }
    let h = (l + v).normalize_or_zero();
    let m = EXPONENTS[exponent_index.min(3) as usize];
    (ndl, n.dot(h).max(0.0).powf(m) * specular)
}

/// Luminance weights of the light buffer's specular channel.
pub const SPECULAR_LUMA: Vec3 = Vec3::new(0.2126, 0.7152, 0.0722);

/// The unit vector from `s` to a point or spot light at `position` and its distance; `None`
/// when the range-limit test rejects the pixel.
fn toward(s: &Surface, position: Vec3, radius: f32) -> Option<(Vec3, f32)> {
    if !in_range_limits(s.position.z, position.z, radius) {
        return None;
    }
    let to = position - s.position;
    let d = to.length();
    Some((to / d.max(1e-6), d))
}

/// The light buffer value one light adds to a surface (shadow term `H` = 1): `rgb` is
/// `C·max(N·L,0)`, `a` is the specular term weighted by the light's luminance
/// (`lum(C)·S·G·max(N·H,0)^m`). Zero when the range-limit test or the falloff rejects the pixel.
pub fn light_contribution(s: &Surface, light: &ViewLight) -> [f32; 4] {
    let v = (-s.position).normalize_or_zero();
    let (l, c) = match *light {
        ViewLight::Directional { direction, color } => (-direction, color),
        ViewLight::Point {
            position,
            radius,
            color,
        } => {
            let Some((l, d)) = toward(s, position, radius) else {
                return [0.0; 4];
            };
            (l, color * Falloff::for_radius(radius).attenuation(d))
        }
        ViewLight::Spot {
            position,
            direction,
            radius,
            cos_inner,
            cos_outer,
            color,
        } => {
            let Some((l, d)) = toward(s, position, radius) else {
                return [0.0; 4];
            };
            let spot = spot_factor((-l).dot(direction), cos_inner, cos_outer);
            (l, color * Falloff::for_radius(radius).attenuation(d) * spot)
        }
    };
    let (diffuse, spec) = blinn_phong(s.normal, l, v, s.specular, s.exponent_index);
    let rgb = c * diffuse;
    [rgb.x, rgb.y, rgb.z, spec * c.dot(SPECULAR_LUMA)]
}

/// The thesis's SSAO weighting of the material pass: `(albedo·(light·directAtt + ambient·ao +
/// emissive·2)) + specular·directAtt`, with `directAtt = (7·ao + 3)·0.1`.
pub fn compose(albedo: Vec3, light: [f32; 4], ambient: Vec3, ao: f32, emissive: f32) -> Vec3 {
    let direct_att = (7.0 * ao + 3.0) * 0.1;
    let diffuse = Vec3::new(light[0], light[1], light[2]);
    albedo * (diffuse * direct_att + ambient * ao + Vec3::splat(emissive * 2.0))
        + Vec3::splat(light[3] * direct_att)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn falloff_reaches_zero_at_radius_and_matches_the_formula_inside() {
        for r in [1.0f32, 6.0, 8.0, 12.0, 40.0] {
            let f = Falloff::for_radius(r);
            assert_eq!(f.attenuation(r), 0.0);
            assert_eq!(f.attenuation(r * 1.5), 0.0);
            assert!(f.attenuation(r * 0.999) > 0.0);
            let d = r * 0.5;
            let expected = ((r * r - d * d) / (r * r)) / (1.0 + f.kq * d * d);
            assert!((f.attenuation(d) - expected).abs() <= 1e-6 * expected.max(1.0));
            assert!((f.original(r) - FALLOFF_THRESHOLD).abs() < 1e-6);
        }
    }

    #[test]
    fn phong_packing_round_trips_every_byte() {
        for b in 0..=255u8 {
            let (s, i) = unpack_phong(b);
            assert_eq!(pack_phong(s, i), b);
        }
        let (s, i) = unpack_phong(pack_phong(0.8, 3));
        assert!((s - 0.8).abs() <= 0.5 / 63.0);
        assert_eq!(i, 3);
    }

    #[test]
    fn octahedral_round_trip() {
        for i in 0..200 {
            let a = i as f32 * 0.37;
            let b = i as f32 * 0.11 - 10.0;
            let n = Vec3::new(a.cos() * b.cos(), b.sin(), a.sin() * b.cos()).normalize();
            let back = oct_decode(oct_encode(n));
            assert!((back - n).length() < 1e-5, "{n} → {back}");
        }
    }

    #[test]
    fn range_limits() {
        assert!(in_range_limits(-10.0, -10.0, 2.0));
        assert!(in_range_limits(-12.0, -10.0, 2.0));
        assert!(!in_range_limits(-12.01, -10.0, 2.0));
        assert!(!in_range_limits(-7.99, -10.0, 2.0));
    }
}
