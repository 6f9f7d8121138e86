//! Deterministic maths for the generator: trigonometry from plain IEEE arithmetic (libm results
//! differ between platforms; these do not), small vector and quaternion helpers, and an integer
//! hash with periodic value noise for procedural textures.

pub type V3 = [f64; 3];

pub const PI: f64 = std::f64::consts::PI;

/// Sine and cosine by Taylor series after reduction to [-π, π]: only `+ - * /` and `round`, so
/// the result is bit-identical everywhere. Accurate to about 1e-15.
pub fn sin_cos(x: f64) -> (f64, f64) {
    let turns = (x / (2.0 * PI)).round();
    let r = x - turns * 2.0 * PI;
    let r2 = r * r;
    let (mut s, mut c) = (0.0, 0.0);
    let (mut ts, mut tc) = (r, 1.0);
    for n in 0..24 {
        s += ts;
        c += tc;
        let k = 2.0 * f64::from(n);
        ts *= -r2 / ((k + 2.0) * (k + 3.0));
        tc *= -r2 / ((k + 1.0) * (k + 2.0));
    }
    (s, c)
}

pub fn sin(x: f64) -> f64 {
    sin_cos(x).0
}

pub fn cos(x: f64) -> f64 {
    sin_cos(x).1
}

pub fn tan(x: f64) -> f64 {
    let (s, c) = sin_cos(x);
    s / c
}

pub fn deg(d: f64) -> f64 {
    d * PI / 180.0
}

pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn length(a: V3) -> f64 {
    dot(a, a).sqrt()
}

pub fn normalize(a: V3) -> V3 {
    let l = length(a);
    if l > 0.0 { scale(a, 1.0 / l) } else { a }
}

/// The shortest-arc unit quaternion `[x, y, z, w]` turning unit vector `from` onto unit vector
/// `to` (square roots only).
pub fn quat_from_to(from: V3, to: V3) -> [f64; 4] {
    let d = dot(from, to);
    if d < -1.0 + 1e-12 {
        // Half turn about any axis perpendicular to `from`.
        let axis = if from[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let a = normalize(cross(from, axis));
        return [a[0], a[1], a[2], 0.0];
    }
    let c = cross(from, to);
    let q = [c[0], c[1], c[2], 1.0 + d];
    let n = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
    q.map(|v| v / n)
}

/// Rotation about +Y turning local +Z (the facing of glTF assets) toward the horizontal part of
/// `dir`.
pub fn yaw_towards(dir: V3) -> [f64; 4] {
    quat_from_to([0.0, 0.0, 1.0], normalize([dir[0], 0.0, dir[2]]))
}

/// Rotation turning local -Z (the direction of glTF lights) onto `dir`.
pub fn aim_minus_z(dir: V3) -> [f64; 4] {
    quat_from_to([0.0, 0.0, -1.0], normalize(dir))
}

/// Rotates `v` by unit quaternion `q`.
pub fn rotate(q: [f64; 4], v: V3) -> V3 {
    let u = [q[0], q[1], q[2]];
    let t = scale(cross(u, v), 2.0);
    add(add(v, scale(t, q[3])), cross(u, t))
}

/// 32-bit integer hash ("lowbias32", Chris Wellons).
pub fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Hash of a lattice point and a seed.
pub fn hash3(a: u32, b: u32, seed: u32) -> u32 {
    hash32(a ^ hash32(b.wrapping_add(0x9e37_79b9) ^ hash32(seed.wrapping_mul(0x85eb_ca6b))))
}

/// Uniform in [0, 1) from a hash.
pub fn unit(h: u32) -> f64 {
    f64::from(h >> 8) / 16_777_216.0
}

fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Value noise in [0, 1) on a lattice that repeats every `px` × `py` cells, sampled at lattice
/// coordinates (`x`, `y`); textures built from it tile seamlessly.
pub fn value_noise(x: f64, y: f64, px: u32, py: u32, seed: u32) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (tx, ty) = (smooth(x - fx), smooth(y - fy));
    let wrap = |v: f64, p: u32| (v.rem_euclid(f64::from(p))) as u32;
    let (x0, y0) = (wrap(fx, px), wrap(fy, py));
    let (x1, y1) = ((x0 + 1) % px, (y0 + 1) % py);
    let h = |a, b| unit(hash3(a, b, seed));
    let top = h(x0, y0) + (h(x1, y0) - h(x0, y0)) * tx;
    let bottom = h(x0, y1) + (h(x1, y1) - h(x0, y1)) * tx;
    top + (bottom - top) * ty
}

/// Fractal sum of `octaves` value-noise layers over texture coordinates `u, v` ∈ [0, 1), the
/// first with `cells` lattice cells across, each next twice as fine and half as strong;
/// normalised to [0, 1).
pub fn fbm(u: f64, v: f64, cells: u32, octaves: u32, seed: u32) -> f64 {
    let (mut sum, mut norm, mut amp, mut c) = (0.0, 0.0, 1.0, cells);
    for o in 0..octaves {
        sum += amp
            * value_noise(
                u * f64::from(c),
                v * f64::from(c),
                c,
                c,
                seed.wrapping_add(o),
            );
        norm += amp;
        amp *= 0.5;
        c *= 2;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trig_matches_std_closely() {
        for i in -720..=720 {
            let x = deg(f64::from(i) * 0.5);
            let (s, c) = sin_cos(x);
            assert!((s - x.sin()).abs() < 1e-13, "sin {i}");
            assert!((c - x.cos()).abs() < 1e-13, "cos {i}");
        }
        assert!((tan(deg(45.0)) - 1.0).abs() < 1e-14);
    }

    #[test]
    fn quaternions_turn_vectors_as_asked() {
        let cases = [
            [1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0],
            [0.0, 0.0, 1.0],
            [0.3, -0.9, 0.1],
        ];
        for to in cases {
            let to = normalize(to);
            let q = quat_from_to([0.0, 0.0, 1.0], to);
            let r = rotate(q, [0.0, 0.0, 1.0]);
            assert!(length(sub(r, to)) < 1e-12, "{to:?} -> {r:?}");
        }
        let q = aim_minus_z([0.0, -1.0, 0.0]);
        assert!(length(sub(rotate(q, [0.0, 0.0, -1.0]), [0.0, -1.0, 0.0])) < 1e-12);
        let q = yaw_towards([1.0, 5.0, 0.0]);
        assert!(length(sub(rotate(q, [0.0, 0.0, 1.0]), [1.0, 0.0, 0.0])) < 1e-12);
        assert!(q[0].abs() < 1e-15 && q[2].abs() < 1e-15, "pure yaw");
    }

    #[test]
    fn noise_is_periodic_and_bounded() {
        for i in 0..50 {
            let (x, y) = (f64::from(i) * 0.37, f64::from(i) * 0.11);
            let a = value_noise(x, y, 8, 4, 7);
            let b = value_noise(x + 8.0, y + 4.0, 8, 4, 7);
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
            assert!((0.0..1.0).contains(&a));
            let f = fbm(x / 7.0, y / 3.0, 4, 4, 1);
            assert!((0.0..1.0).contains(&f));
        }
    }
}
