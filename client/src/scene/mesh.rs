//! Render meshes: the interleaved vertex format every geometry pass reads, indexed triangles
//! with per-material index ranges, bounds, and the normal/tangent generation used when a file
//! omits those attributes.

use std::ops::Range;

use glam::{Vec2, Vec3};

/// One interleaved vertex: 48 bytes, `#[repr(C)]`, uploaded as is.
///
/// `tangent.xyz` points along +u, `tangent.w` (±1) is the handedness: the bitangent is
/// `cross(normal, tangent.xyz) * w` (pointing toward decreasing v, i.e. up in the image).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub tangent: [f32; 4],
    pub uv: [f32; 2],
}

impl Vertex {
    /// Shader locations 0..=3: position, normal, tangent, uv.
    pub const ATTRIBUTES: [wgpu::VertexAttribute; 4] = wgpu::vertex_attr_array![
        0 => Float32x3,
        1 => Float32x3,
        2 => Float32x4,
        3 => Float32x2,
    ];

    /// The vertex buffer layout of a `Vertex` buffer (per-vertex step).
    pub fn layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Self>() as wgpu::BufferAddress,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

/// A vertex's skinning, in a second vertex buffer beside [`Vertex`]: up to four entries of the
/// file's joint palette (its skins' joints, skin after skin) and their weights, summing to 1;
/// all weights zero for a vertex no skin moves. 24 bytes, `#[repr(C)]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SkinVertex {
    pub joints: [u16; 4],
    pub weights: [f32; 4],
}

impl SkinVertex {
    /// Shader locations 4 and 5: joints, weights.
    pub const ATTRIBUTES: [wgpu::VertexAttribute; 2] = wgpu::vertex_attr_array![
        4 => Uint16x4,
        5 => Float32x4,
    ];

    /// The vertex buffer layout of a `SkinVertex` buffer (per-vertex step).
    pub fn layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Self>() as wgpu::BufferAddress,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

/// Axis-aligned bounds in glam types.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub min: Vec3,
    pub max: Vec3,
}

impl Bounds {
    /// An empty box (`min > max`) that any point grows into a valid one.
    pub const EMPTY: Self = Self {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// The smallest box holding `points`; [`Bounds::EMPTY`] for none.
    pub fn from_points(points: impl IntoIterator<Item = Vec3>) -> Self {
        let mut b = Self::EMPTY;
        for p in points {
            b.include(p);
        }
        b
    }

    /// True when no point has been included.
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    pub fn include(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    pub fn union(&self, other: &Self) -> Self {
        Self {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    pub fn centre(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }

    /// Radius of the sphere around [`Bounds::centre`] holding the box.
    pub fn radius(&self) -> f32 {
        0.5 * self.size().length()
    }
}

/// A contiguous index range drawn with one material.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SubMesh {
    /// Index into [`crate::scene::RenderScene::materials`].
    pub material: u32,
    /// Range into [`Mesh::indices`] (a multiple of 3 long).
    pub indices: Range<u32>,
}

/// Indexed triangles with interleaved vertices; `submeshes` cover `indices` exactly once, one
/// range per material, in material order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    pub name: String,
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
    pub submeshes: Vec<SubMesh>,
    pub bounds: Option<Bounds>,
    /// One per vertex when a skin moves any of them, else empty.
    pub skin: Vec<SkinVertex>,
}

impl Mesh {
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// The material of every triangle, from `submeshes`.
    pub fn triangle_materials(&self) -> Vec<u32> {
        let mut out = vec![0; self.triangle_count()];
        for s in &self.submeshes {
            for t in s.indices.start / 3..s.indices.end / 3 {
                out[t as usize] = s.material;
            }
        }
        out
    }

    /// Builds a mesh from vertices and triangles tagged with their material: triangles are
    /// sorted (stably) by material and one submesh is made per material.
    pub fn from_tagged(name: String, vertices: Vec<Vertex>, tris: &[([u32; 3], u32)]) -> Self {
        let mut order: Vec<usize> = (0..tris.len()).collect();
        order.sort_by_key(|&i| tris[i].1);
        let mut indices = Vec::with_capacity(tris.len() * 3);
        let mut submeshes: Vec<SubMesh> = Vec::new();
        for i in order {
            let (t, material) = tris[i];
            let at = indices.len() as u32;
            match submeshes.last_mut() {
                Some(s) if s.material == material => s.indices.end = at + 3,
                _ => submeshes.push(SubMesh {
                    material,
                    indices: at..at + 3,
                }),
            }
            indices.extend(t);
        }
        let bounds = Bounds::from_points(indices.iter().map(|&v| {
            let p = vertices[v as usize].position;
            Vec3::from(p)
        }));
        Self {
            name,
            vertices,
            indices,
            submeshes,
            bounds: (!bounds.is_empty()).then_some(bounds),
            skin: Vec::new(),
        }
    }
}

/// Face normals accumulated (area-weighted) per vertex, for primitives without `NORMAL`.
pub(crate) fn generate_normals(positions: &[Vec3], tris: &[[u32; 3]]) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; positions.len()];
    for t in tris {
        let [a, b, c] = t.map(|v| positions[v as usize]);
        let n = (b - a).cross(c - a);
        for &v in t {
            acc[v as usize] += n;
        }
    }
    acc.into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Y))
        .collect()
}

/// Per-vertex tangents from UV derivatives (accumulated per triangle, Gram–Schmidt against the
/// normal), for primitives without `TANGENT`. Vertices whose UVs are degenerate get any unit
/// vector perpendicular to the normal.
pub(crate) fn generate_tangents(
    positions: &[Vec3],
    normals: &[Vec3],
    uvs: &[Vec2],
    tris: &[[u32; 3]],
) -> Vec<[f32; 4]> {
    let mut tan = vec![Vec3::ZERO; positions.len()];
    let mut bit = vec![Vec3::ZERO; positions.len()];
    for t in tris {
        let [a, b, c] = t.map(|v| positions[v as usize]);
        let [ua, ub, uc] = t.map(|v| uvs[v as usize]);
        let (e1, e2) = (b - a, c - a);
        let (d1, d2) = (ub - ua, uc - ua);
        let det = d1.x * d2.y - d2.x * d1.y;
        if det.abs() < 1e-12 {
            continue;
        }
        let r = 1.0 / det;
        let sdir = (e1 * d2.y - e2 * d1.y) * r;
        let tdir = (e2 * d1.x - e1 * d2.x) * r;
        for &v in t {
            tan[v as usize] += sdir;
            bit[v as usize] += tdir;
        }
    }
    (0..positions.len())
        .map(|i| {
            let n = normals[i];
            let t = (tan[i] - n * n.dot(tan[i]))
                .try_normalize()
                .unwrap_or_else(|| n.any_orthonormal_vector());
            // Bitangent convention: cross(n, t) * w points toward decreasing v, while the UV
            // derivative `bit` points toward increasing v.
            let w = if n.cross(t).dot(bit[i]) > 0.0 {
                -1.0
            } else {
                1.0
            };
            [t.x, t.y, t.z, w]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertex_is_48_bytes_and_layout_matches() {
        assert_eq!(std::mem::size_of::<Vertex>(), 48);
        let l = Vertex::layout();
        assert_eq!(l.array_stride, 48);
        assert_eq!(l.attributes[3].offset, 40);
    }

    #[test]
    fn from_tagged_groups_by_material() {
        let v = vec![Vertex::default(); 3];
        let tris = [([0, 1, 2], 2), ([0, 2, 1], 0), ([1, 2, 0], 2)];
        let m = Mesh::from_tagged("m".into(), v, &tris);
        assert_eq!(m.submeshes.len(), 2);
        assert_eq!(
            m.submeshes[0],
            SubMesh {
                material: 0,
                indices: 0..3
            }
        );
        assert_eq!(
            m.submeshes[1],
            SubMesh {
                material: 2,
                indices: 3..9
            }
        );
        assert_eq!(m.triangle_materials(), vec![0, 2, 2]);
        assert_eq!(&m.indices[3..6], &[0, 1, 2]);
    }

    #[test]
    fn generated_tangents_follow_the_uv_convention() {
        // A quad in the XY plane facing +Z, u along +x, v along -y (image convention).
        let p = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let uv = [
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 0.0),
        ];
        let tris = [[0, 1, 2], [0, 2, 3]];
        let n = generate_normals(&p, &tris);
        assert!((n[0] - Vec3::Z).length() < 1e-6);
        let t = generate_tangents(&p, &n, &uv, &tris);
        for t in t {
            assert!(
                (Vec3::new(t[0], t[1], t[2]) - Vec3::X).length() < 1e-5,
                "{t:?}"
            );
            // cross(Z, X) = Y points toward decreasing v: w = +1.
            assert_eq!(t[3], 1.0);
        }
    }
}
