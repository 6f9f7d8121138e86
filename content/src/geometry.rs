//! Double-precision 4×4 affine matrices for walking the node hierarchy: composing TRS and
//! matrix transforms, mapping points and directions, and decomposing back to `Transform`.

use crate::map::Transform;

/// Column-major (`m[column][row]`), like glTF.
pub(crate) type Mat4 = [[f64; 4]; 4];

pub(crate) const IDENTITY: Mat4 = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

pub(crate) fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut m = [[0.0; 4]; 4];
    for (c, col) in m.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    m
}

pub(crate) fn from_f32(m: [[f32; 4]; 4]) -> Mat4 {
    m.map(|c| c.map(f64::from))
}

/// `T · R · S` with the quaternion normalised; `None` for a zero quaternion.
pub(crate) fn from_trs(t: [f32; 3], r: [f32; 4], s: [f32; 3]) -> Option<Mat4> {
    let q = normalize_quat(r.map(f64::from))?;
    let rot = quat_to_cols(q);
    let mut m = [[0.0; 4]; 4];
    for c in 0..3 {
        for k in 0..3 {
            m[c][k] = rot[c][k] * f64::from(s[c]);
        }
    }
    m[3] = [f64::from(t[0]), f64::from(t[1]), f64::from(t[2]), 1.0];
    Some(m)
}

pub(crate) fn normalize_quat(q: [f64; 4]) -> Option<[f64; 4]> {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    (n > 1e-12 && n.is_finite()).then(|| q.map(|v| v / n))
}

fn quat_to_cols([x, y, z, w]: [f64; 4]) -> [[f64; 3]; 3] {
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + w * z),
            2.0 * (x * z - w * y),
        ],
        [
            2.0 * (x * y - w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z + w * x),
        ],
        [
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

pub(crate) fn is_finite(m: &Mat4) -> bool {
    m.iter().flatten().all(|v| v.is_finite())
}

pub(crate) fn point(m: &Mat4, p: [f32; 3]) -> [f64; 3] {
    let p = p.map(f64::from);
    [0, 1, 2].map(|r| m[0][r] * p[0] + m[1][r] * p[1] + m[2][r] * p[2] + m[3][r])
}

pub(crate) fn direction(m: &Mat4, d: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[0][r] * d[0] + m[1][r] * d[1] + m[2][r] * d[2])
}

/// Determinant of the upper 3×3 block: negative means the transform mirrors, which flips the
/// winding of triangles.
pub(crate) fn determinant3(m: &Mat4) -> f64 {
    let [a, b, c] = [m[0], m[1], m[2]];
    a[0] * (b[1] * c[2] - b[2] * c[1]) - b[0] * (a[1] * c[2] - a[2] * c[1])
        + c[0] * (a[1] * b[2] - a[2] * b[1])
}

pub(crate) fn to_f32(v: [f64; 3]) -> [f32; 3] {
    v.map(|x| x as f32)
}

pub(crate) fn normalize(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    (n > 1e-12 && n.is_finite()).then(|| v.map(|x| x / n))
}

/// Translation, rotation and scale of an affine matrix; a mirroring matrix gets a negative x
/// scale. Shear is dropped.
pub(crate) fn decompose(m: &Mat4) -> Transform {
    let translation = [m[3][0], m[3][1], m[3][2]];
    let mut scale = [0, 1, 2].map(|c| (0..3).map(|r| m[c][r] * m[c][r]).sum::<f64>().sqrt());
    if determinant3(m) < 0.0 {
        scale[0] = -scale[0];
    }
    let rotation = if scale.iter().all(|s| s.abs() > 1e-12) {
        let cols: [[f64; 3]; 3] = std::array::from_fn(|c| [0, 1, 2].map(|r| m[c][r] / scale[c]));
        quat_from_cols(&cols)
    } else {
        [0.0, 0.0, 0.0, 1.0]
    };
    Transform {
        translation: to_f32(translation),
        rotation: rotation.map(|v| v as f32),
        scale: to_f32(scale),
    }
}

/// Shepperd's method on a rotation matrix given as columns.
fn quat_from_cols(m: &[[f64; 3]; 3]) -> [f64; 4] {
    // Element (row r, column c) is m[c][r].
    let (m00, m11, m22) = (m[0][0], m[1][1], m[2][2]);
    let trace = m00 + m11 + m22;
    let q = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [
            (m[1][2] - m[2][1]) / s,
            (m[2][0] - m[0][2]) / s,
            (m[0][1] - m[1][0]) / s,
            0.25 * s,
        ]
    } else if m00 > m11 && m00 > m22 {
        let s = (1.0 + m00 - m11 - m22).sqrt() * 2.0;
        [
            0.25 * s,
            (m[1][0] + m[0][1]) / s,
            (m[2][0] + m[0][2]) / s,
            (m[1][2] - m[2][1]) / s,
        ]
    } else if m11 > m22 {
        let s = (1.0 + m11 - m00 - m22).sqrt() * 2.0;
        [
            (m[1][0] + m[0][1]) / s,
            0.25 * s,
            (m[2][1] + m[1][2]) / s,
            (m[2][0] - m[0][2]) / s,
        ]
    } else {
        let s = (1.0 + m22 - m00 - m11).sqrt() * 2.0;
        [
            (m[2][0] + m[0][2]) / s,
            (m[2][1] + m[1][2]) / s,
            0.25 * s,
            (m[0][1] - m[1][0]) / s,
        ]
    };
    let q = normalize_quat(q).unwrap_or([0.0, 0.0, 0.0, 1.0]);
    // Keep w non-negative so equal rotations compare equal.
    if q[3] < 0.0 { q.map(|v| -v) } else { q }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f32; 3], b: [f32; 3]) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() < 1e-5)
    }

    #[test]
    fn trs_round_trips_through_decompose() {
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let t = Transform {
            translation: [1.0, 2.0, 3.0],
            rotation: [0.0, h, 0.0, h],
            scale: [2.0; 3],
        };
        let m = from_trs(t.translation, t.rotation, t.scale).expect("unit quaternion");
        let d = decompose(&m);
        assert!(close(d.translation, t.translation));
        assert!(close(d.scale, t.scale));
        assert!(
            (0..4).all(|k| (d.rotation[k] - t.rotation[k]).abs() < 1e-5),
            "{d:?}"
        );
        // The matrix agrees with Transform::transform_point.
        let p = [0.5, -1.0, 4.0];
        assert!(close(to_f32(point(&m, p)), t.transform_point(p)));
        // +Z rotated a quarter turn about +Y faces +X.
        assert!(close(t.forward(), [1.0, 0.0, 0.0]));
        assert!((t.yaw() - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
    }

    #[test]
    fn transform_matrix_matches_the_loader_matrix() {
        let t = Transform {
            translation: [1.0, -2.0, 0.5],
            rotation: [0.2, 0.4, -0.1, 0.8888194],
            scale: [1.0, 2.0, 3.0],
        };
        let ours = from_trs(t.translation, t.rotation, t.scale).expect("unit quaternion");
        let theirs = t.matrix();
        for c in 0..4 {
            for r in 0..4 {
                assert!(
                    (ours[c][r] - f64::from(theirs[c][r])).abs() < 1e-5,
                    "{c},{r}"
                );
            }
        }
    }

    #[test]
    fn mirror_has_negative_determinant_and_scale() {
        let m = from_trs([0.0; 3], [0.0, 0.0, 0.0, 1.0], [-1.0, 1.0, 1.0]).expect("identity");
        assert!(determinant3(&m) < 0.0);
        assert!(decompose(&m).scale[0] < 0.0);
        assert!(from_trs([0.0; 3], [0.0; 4], [1.0; 3]).is_none());
    }

    #[test]
    fn composition_order_is_parent_then_child() {
        let parent = from_trs([10.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [2.0; 3]).expect("q");
        let child = from_trs([1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [1.0; 3]).expect("q");
        let world = mul(&parent, &child);
        assert!(close(to_f32(point(&world, [0.0; 3])), [12.0, 0.0, 0.0]));
        assert!(close(
            to_f32(point(&mul(&IDENTITY, &world), [1.0, 0.0, 0.0])),
            [14.0, 0.0, 0.0]
        ));
    }
}
