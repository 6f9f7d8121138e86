//! Procedural height-field terrain: a deterministic stress mesh for the physics tests, benchmarks
//! and soak runs (hills, ridges and steep gullies at metre scale).
//!
//! Owns `procedural_terrain`. Pure function of its arguments; no randomness beyond a seeded hash.

/// Integer hash → [0, 1).
fn hash01(x: i64, z: i64, seed: u64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (z as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed;
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smoothly interpolated value noise at lattice spacing 1.
fn value_noise(x: f64, z: f64, seed: u64) -> f64 {
    let (x0, z0) = (x.floor(), z.floor());
    let (fx, fz) = (x - x0, z - z0);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sz) = (s(fx), s(fz));
    let (ix, iz) = (x0 as i64, z0 as i64);
    let a = hash01(ix, iz, seed);
    let b = hash01(ix + 1, iz, seed);
    let c = hash01(ix, iz + 1, seed);
    let d = hash01(ix + 1, iz + 1, seed);
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sz
}

/// Height at world `(x, z)`: four octaves of value noise (≈ 12 m of relief) plus 1 m ridges.
pub fn terrain_height(x: f64, z: f64, seed: u64) -> f64 {
    let mut h = 0.0;
    let mut amp = 8.0;
    let mut freq = 1.0 / 48.0;
    for octave in 0..4u64 {
        h += amp * value_noise(x * freq, z * freq, seed.wrapping_add(octave));
        amp *= 0.45;
        freq *= 2.3;
    }
    h + (x * 0.35).sin() * (z * 0.21).cos()
}

/// A `cells × cells` grid of `cell` metres (two triangles per cell, `2·cells²` in all) centred on
/// `(centre_x, centre_z)`. Returns world vertices and counter-clockwise (upward-facing) indices.
pub fn procedural_terrain(
    cells: usize,
    cell: f64,
    centre: [f64; 2],
    seed: u64,
) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let n = cells + 1;
    let half = cells as f64 * cell * 0.5;
    let mut positions = Vec::with_capacity(n * n);
    for iz in 0..n {
        for ix in 0..n {
            let x = ix as f64 * cell - half;
            let z = iz as f64 * cell - half;
            let y = terrain_height(x, z, seed);
            positions.push([(x + centre[0]) as f32, y as f32, (z + centre[1]) as f32]);
        }
    }
    let mut indices = Vec::with_capacity(cells * cells * 2);
    let w = n as u32;
    for iz in 0..cells as u32 {
        for ix in 0..cells as u32 {
            let i = iz * w + ix;
            indices.push([i, i + w, i + 1]);
            indices.push([i + 1, i + w, i + w + 1]);
        }
    }
    (positions, indices)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terrain_is_deterministic_and_faces_up() {
        let (p, i) = procedural_terrain(16, 1.0, [0.0, 0.0], 3);
        let (p2, i2) = procedural_terrain(16, 1.0, [0.0, 0.0], 3);
        assert_eq!(p, p2);
        assert_eq!(i, i2);
        assert_eq!(i.len(), 512);
        for t in &i {
            let [a, b, c] = t.map(|k| glam::Vec3::from(p[k as usize]));
            assert!((b - a).cross(c - a).y > 0.0);
        }
    }
}
