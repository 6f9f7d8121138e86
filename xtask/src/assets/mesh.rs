//! Flat-shaded mesh building: convex planar polygons with per-face vertices, outward normals,
//! world-aligned planar UVs (a fixed number of metres per UV unit) and matching tangents; boxes,
//! convex solids, prisms, slabs with rectangular holes and staircases on top.

use super::math::{V3, cross, dot, length, normalize, scale, sub};

/// Vertex attributes and triangle indices of one primitive.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Metres of surface per UV unit.
    pub uv_metres: f64,
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub uvs: Vec<[f32; 2]>,
    /// xyz along +u in the surface, w = ±1 with bitangent = cross(normal, xyz) · w pointing
    /// toward decreasing v (image up).
    pub tangents: Vec<[f32; 4]>,
    pub indices: Vec<u32>,
}

fn f32x3(v: V3) -> [f32; 3] {
    v.map(|x| x as f32)
}

/// Unit normal of a planar polygon by Newell's method (counter-clockwise seen from the front).
pub fn newell_normal(verts: &[V3]) -> V3 {
    let mut n = [0.0; 3];
    for (i, a) in verts.iter().enumerate() {
        let b = verts[(i + 1) % verts.len()];
        n[0] += (a[1] - b[1]) * (a[2] + b[2]);
        n[1] += (a[2] - b[2]) * (a[0] + b[0]);
        n[2] += (a[0] - b[0]) * (a[1] + b[1]);
    }
    normalize(n)
}

/// The world axes that become +u and +v on a face with normal `n`: a box projection along the
/// dominant normal axis, oriented so textures are not mirrored seen from the front.
fn uv_axes(n: V3) -> (V3, V3) {
    let [ax, ay, az] = n.map(f64::abs);
    let eps = 1e-9;
    if ay >= ax - eps && ay >= az - eps {
        let v = if n[1] >= 0.0 {
            [0.0, 0.0, 1.0]
        } else {
            [0.0, 0.0, -1.0]
        };
        ([1.0, 0.0, 0.0], v)
    } else if ax >= az {
        let u = if n[0] >= 0.0 {
            [0.0, 0.0, -1.0]
        } else {
            [0.0, 0.0, 1.0]
        };
        (u, [0.0, -1.0, 0.0])
    } else {
        let u = if n[2] >= 0.0 {
            [1.0, 0.0, 0.0]
        } else {
            [-1.0, 0.0, 0.0]
        };
        (u, [0.0, -1.0, 0.0])
    }
}

impl Mesh {
    pub fn new(uv_metres: f64) -> Self {
        Self {
            uv_metres,
            positions: Vec::new(),
            normals: Vec::new(),
            uvs: Vec::new(),
            tangents: Vec::new(),
            indices: Vec::new(),
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// A convex planar polygon, counter-clockwise seen from its front; fan-triangulated.
    pub fn polygon(&mut self, verts: &[V3]) {
        assert!(verts.len() >= 3, "a polygon needs three corners");
        let n = newell_normal(verts);
        let (au, av) = uv_axes(n);
        let t = normalize(sub(au, scale(n, dot(n, au))));
        let w = if dot(cross(n, t), scale(av, -1.0)) >= 0.0 {
            1.0
        } else {
            -1.0
        };
        let base = u32::try_from(self.positions.len()).expect("mesh under 2^32 vertices");
        for &p in verts {
            self.positions.push(f32x3(p));
            self.normals.push(f32x3(n));
            let uv = [dot(p, au) / self.uv_metres, dot(p, av) / self.uv_metres];
            self.uvs.push(uv.map(|x| x as f32));
            self.tangents
                .push([t[0] as f32, t[1] as f32, t[2] as f32, w]);
        }
        for i in 1..verts.len() as u32 - 1 {
            self.indices.extend([base, base + i, base + i + 1]);
        }
    }

    /// A convex planar polygon in either order, turned to face `outward`.
    pub fn polygon_facing(&mut self, verts: &[V3], outward: V3) {
        if dot(newell_normal(verts), outward) >= 0.0 {
            self.polygon(verts);
        } else {
            let rev: Vec<V3> = verts.iter().rev().copied().collect();
            self.polygon(&rev);
        }
    }

    /// A planar polygon of a solid, turned away from the point `inside`.
    pub fn face_away_from(&mut self, verts: &[V3], inside: V3) {
        self.polygon_facing(verts, sub(centroid(verts), inside));
    }

    /// A convex solid from its faces (any vertex order); each face turned away from the
    /// centroid of all face corners, which lies inside.
    pub fn convex_solid(&mut self, faces: &[Vec<V3>]) {
        let corners: Vec<V3> = faces.iter().flatten().copied().collect();
        let inside = centroid(&corners);
        for f in faces {
            self.face_away_from(f, inside);
        }
    }

    /// An axis-aligned box.
    pub fn cuboid(&mut self, min: V3, max: V3) {
        let c =
            |i: usize| -> V3 { [0, 1, 2].map(|k| if i >> k & 1 == 1 { max[k] } else { min[k] }) };
        let faces: Vec<Vec<V3>> = [
            [0, 2, 6, 4], // x min
            [1, 3, 7, 5], // x max
            [0, 1, 5, 4], // y min
            [2, 3, 7, 6], // y max
            [0, 1, 3, 2], // z min
            [4, 5, 7, 6], // z max
        ]
        .iter()
        .map(|f| f.iter().map(|&i| c(i)).collect())
        .collect();
        self.convex_solid(&faces);
    }

    /// A vertical prism over a convex footprint given as (x, z) corners in order.
    pub fn prism(&mut self, footprint: &[[f64; 2]], y0: f64, y1: f64) {
        let at = |p: [f64; 2], y: f64| [p[0], y, p[1]];
        let mut faces: Vec<Vec<V3>> = vec![
            footprint.iter().map(|&p| at(p, y0)).collect(),
            footprint.iter().map(|&p| at(p, y1)).collect(),
        ];
        for (i, &a) in footprint.iter().enumerate() {
            let b = footprint[(i + 1) % footprint.len()];
            faces.push(vec![at(a, y0), at(b, y0), at(b, y1), at(a, y1)]);
        }
        self.convex_solid(&faces);
    }

    /// A horizontal slab y∈[y0, y1] over the grid cells between consecutive `xs` and `zs`
    /// cuts where `solid(i, j)` holds: top and bottom per cell, sides only where a solid cell
    /// meets a hole or the outside, so the surface has no internal faces.
    pub fn grid_slab(
        &mut self,
        xs: &[f64],
        zs: &[f64],
        y0: f64,
        y1: f64,
        solid: &dyn Fn(usize, usize) -> bool,
    ) {
        let (nx, nz) = (xs.len() - 1, zs.len() - 1);
        let is_solid = |i: isize, j: isize| {
            i >= 0
                && j >= 0
                && (i as usize) < nx
                && (j as usize) < nz
                && solid(i as usize, j as usize)
        };
        for j in 0..nz {
            for i in 0..nx {
                if !solid(i, j) {
                    continue;
                }
                let (xa, xb, za, zb) = (xs[i], xs[i + 1], zs[j], zs[j + 1]);
                let quad = |y: f64| vec![[xa, y, za], [xb, y, za], [xb, y, zb], [xa, y, zb]];
                self.polygon_facing(&quad(y1), [0.0, 1.0, 0.0]);
                self.polygon_facing(&quad(y0), [0.0, -1.0, 0.0]);
                let (ii, jj) = (i as isize, j as isize);
                let sides: [(bool, [V3; 2], V3); 4] = [
                    (
                        is_solid(ii - 1, jj),
                        [[xa, 0.0, za], [xa, 0.0, zb]],
                        [-1.0, 0.0, 0.0],
                    ),
                    (
                        is_solid(ii + 1, jj),
                        [[xb, 0.0, za], [xb, 0.0, zb]],
                        [1.0, 0.0, 0.0],
                    ),
                    (
                        is_solid(ii, jj - 1),
                        [[xa, 0.0, za], [xb, 0.0, za]],
                        [0.0, 0.0, -1.0],
                    ),
                    (
                        is_solid(ii, jj + 1),
                        [[xa, 0.0, zb], [xb, 0.0, zb]],
                        [0.0, 0.0, 1.0],
                    ),
                ];
                for (neighbour, [a, b], out) in sides {
                    if !neighbour {
                        let v = |p: V3, y: f64| [p[0], y, p[2]];
                        self.polygon_facing(&[v(a, y0), v(b, y0), v(b, y1), v(a, y1)], out);
                    }
                }
            }
        }
    }

    /// A solid staircase climbing +x from `x0` on the ground: `steps` steps of `rise` × `tread`
    /// between `z0` and `z1`; step k spans x∈[x0 + k·tread, x0 + (k+1)·tread], y∈[0, (k+1)·rise].
    pub fn staircase(&mut self, x0: f64, z0: f64, z1: f64, steps: u32, rise: f64, tread: f64) {
        let xe = x0 + f64::from(steps) * tread;
        let ye = f64::from(steps) * rise;
        for k in 0..steps {
            let (xa, xb) = (x0 + f64::from(k) * tread, x0 + f64::from(k + 1) * tread);
            let (ya, yb) = (f64::from(k) * rise, f64::from(k + 1) * rise);
            let top = [[xa, yb, z0], [xb, yb, z0], [xb, yb, z1], [xa, yb, z1]];
            self.polygon_facing(&top, [0.0, 1.0, 0.0]);
            let riser = [[xa, ya, z0], [xa, yb, z0], [xa, yb, z1], [xa, ya, z1]];
            self.polygon_facing(&riser, [-1.0, 0.0, 0.0]);
            for (z, out) in [(z0, -1.0), (z1, 1.0)] {
                let side = [[xa, 0.0, z], [xb, 0.0, z], [xb, yb, z], [xa, yb, z]];
                self.polygon_facing(&side, [0.0, 0.0, out]);
            }
        }
        let back = [[xe, 0.0, z0], [xe, ye, z0], [xe, ye, z1], [xe, 0.0, z1]];
        self.polygon_facing(&back, [1.0, 0.0, 0.0]);
        let bottom = [[x0, 0.0, z0], [xe, 0.0, z0], [xe, 0.0, z1], [x0, 0.0, z1]];
        self.polygon_facing(&bottom, [0.0, -1.0, 0.0]);
    }

    /// Min and max corner of the positions.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.positions.first()?;
        let (mut lo, mut hi) = (first, first);
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some((lo, hi))
    }

    /// Signed volume enclosed (positive for closed, outward-facing surfaces).
    pub fn signed_volume(&self) -> f64 {
        self.indices
            .chunks_exact(3)
            .map(|t| {
                let [a, b, c] = [0, 1, 2].map(|k| self.positions[t[k] as usize].map(f64::from));
                dot(a, cross(b, c)) / 6.0
            })
            .sum()
    }
}

/// Mean of points.
pub fn centroid(points: &[V3]) -> V3 {
    let mut c = [0.0; 3];
    for p in points {
        for k in 0..3 {
            c[k] += p[k];
        }
    }
    scale(c, 1.0 / points.len() as f64)
}

/// Area of triangle (a, b, c).
pub fn triangle_area(a: V3, b: V3, c: V3) -> f64 {
    0.5 * length(cross(sub(b, a), sub(c, a)))
}

#[cfg(test)]
/// Every triangle's winding agrees with its vertex normals, tangents are unit and
/// perpendicular, and w is ±1.
pub fn assert_consistent(m: &Mesh) {
    assert_eq!(m.indices.len() % 3, 0);
    for t in m.indices.chunks_exact(3) {
        let [a, b, c] = [0, 1, 2].map(|k| m.positions[t[k] as usize].map(f64::from));
        if triangle_area(a, b, c) < 1e-9 {
            continue;
        }
        let n = normalize(cross(sub(b, a), sub(c, a)));
        for &v in t {
            let vn = m.normals[v as usize].map(f64::from);
            assert!(dot(n, vn) > 0.999, "winding {n:?} vs normal {vn:?}");
            let tg = m.tangents[v as usize];
            let tv = [tg[0], tg[1], tg[2]].map(f64::from);
            assert!((length(tv) - 1.0).abs() < 1e-5 && dot(tv, vn).abs() < 1e-5);
            assert!(tg[3] == 1.0 || tg[3] == -1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_is_closed_and_outward() {
        let mut m = Mesh::new(2.0);
        m.cuboid([0.0, 0.0, 0.0], [2.0, 3.0, 4.0]);
        assert_eq!(m.triangle_count(), 12);
        assert!((m.signed_volume() - 24.0).abs() < 1e-9);
        assert_consistent(&m);
        // Axis-aligned faces are never mirrored.
        assert!(m.tangents.iter().all(|t| t[3] == 1.0));
    }

    #[test]
    fn uvs_are_metres_over_scale_and_follow_tangents() {
        let mut m = Mesh::new(2.0);
        m.polygon(&[
            [0.0, 0.0, 0.0],
            [4.0, 0.0, 0.0],
            [4.0, 2.0, 0.0],
            [0.0, 2.0, 0.0],
        ]);
        assert_eq!(m.normals[0], [0.0, 0.0, 1.0]);
        assert_eq!(m.uvs[1], [2.0, 0.0]);
        assert_eq!(m.uvs[2], [2.0, -1.0]);
        assert_eq!(m.tangents[0], [1.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn slab_with_hole_and_staircase_have_exact_volumes() {
        let mut m = Mesh::new(2.0);
        m.grid_slab(
            &[0.0, 1.0, 2.0, 3.0],
            &[0.0, 1.0, 2.0, 3.0],
            0.0,
            0.5,
            &|i, j| !(i == 1 && j == 1),
        );
        assert!((m.signed_volume() - 4.0).abs() < 1e-9);
        assert_consistent(&m);
        let mut s = Mesh::new(2.0);
        s.staircase(0.0, 0.0, 1.5, 16, 0.25, 0.3);
        let expected: f64 = (1..=16).map(|k| 0.3 * 1.5 * 0.25 * f64::from(k)).sum();
        assert!((s.signed_volume() - expected).abs() < 1e-4);
        assert_consistent(&s);
    }

    #[test]
    fn prism_and_wedge_solids_face_out() {
        let mut m = Mesh::new(2.0);
        let hex: Vec<[f64; 2]> = (0..12)
            .map(|i| {
                let (s, c) =
                    super::super::math::sin_cos(super::super::math::deg(30.0 * f64::from(i)));
                [0.5 * c, 0.5 * s]
            })
            .collect();
        m.prism(&hex, 0.0, 6.0);
        assert!(m.signed_volume() > 4.0 && m.signed_volume() < 4.72);
        assert_consistent(&m);
        let mut w = Mesh::new(2.0);
        w.convex_solid(&[
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 0.0, 2.0],
                [0.0, 0.0, 2.0],
            ],
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 2.0],
                [0.0, 1.0, 2.0],
            ],
            vec![
                [0.0, 0.0, 2.0],
                [1.0, 0.0, 2.0],
                [1.0, 1.0, 2.0],
                [0.0, 1.0, 2.0],
            ],
            vec![[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, 1.0, 2.0]],
            vec![[1.0, 0.0, 0.0], [1.0, 0.0, 2.0], [1.0, 1.0, 2.0]],
        ]);
        assert!((w.signed_volume() - 1.0).abs() < 1e-9);
        assert_consistent(&w);
    }
}
