//! The render octree (thesis §8, SPEC §4): a cube around a static mesh split into 8 equal
//! children (child index = ZYX bits) while a node holds more than `max_triangles`; big leaves
//! whose triangles are grouped per material into contiguous index ranges (one draw per material
//! per leaf, the index buffer reordered to match); a front-to-back visit (the child holding the
//! viewer, then its 3 face neighbours, 3 edge neighbours and the corner) that skips nodes whose
//! bounding sphere is outside the frustum.
//!
//! Each triangle belongs to exactly one leaf (the one holding its centroid); a node's bounds
//! grow to hold its triangles, so culling stays exact for triangles that straddle a split.

use std::ops::Range;

use glam::Vec3;

use super::frustum::Frustum;
use super::mesh::{Bounds, Mesh};

/// When to stop subdividing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OctreeConfig {
    /// A node holding more triangles than this splits (unless it is at the limits below).
    pub max_triangles: usize,
    /// Nodes whose children would be smaller than this (cube edge, metres) stay leaves.
    pub min_size: f32,
    /// Deepest level (the root is level 0).
    pub max_depth: u32,
}

impl Default for OctreeConfig {
    /// Big leaves (the thesis's thousands of triangles on large maps); 1024 still splits the
    /// 1 802-triangle arena once so culling has leaves to skip.
    fn default() -> Self {
        Self {
            max_triangles: 1024,
            min_size: 4.0,
            max_depth: 8,
        }
    }
}

/// One draw call: a contiguous range of [`RenderOctree::indices`] with one material.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DrawRange {
    pub material: u32,
    pub first_index: u32,
    pub index_count: u32,
}

impl DrawRange {
    pub fn indices(&self) -> Range<u32> {
        self.first_index..self.first_index + self.index_count
    }
}

/// A node. Its cell is the cube `centre ± half_size`; `bounds` holds every triangle below it.
#[derive(Debug, Clone, PartialEq)]
pub struct OctreeNode {
    pub parent: Option<u32>,
    /// Child `i` has bit 0 set when on the +x side of `centre`, bit 1 +y, bit 2 +z. `None`
    /// where the child would be empty, and everywhere for leaves.
    pub children: [Option<u32>; 8],
    pub level: u32,
    pub centre: Vec3,
    pub half_size: f32,
    /// Bounds of the triangles below this node (may reach outside the cell).
    pub bounds: Bounds,
    /// Bounding sphere of `bounds`, around `bounds.centre()`.
    pub radius: f32,
    /// This leaf's draws in [`RenderOctree::draws`]; empty for inner nodes.
    pub draws: Range<u32>,
    /// Triangles at or below this node.
    pub triangle_count: u32,
}

impl OctreeNode {
    pub fn is_leaf(&self) -> bool {
        self.children.iter().all(Option::is_none)
    }

    /// The node's cube.
    pub fn cell(&self) -> Bounds {
        Bounds {
            min: self.centre - Vec3::splat(self.half_size),
            max: self.centre + Vec3::splat(self.half_size),
        }
    }
}

/// What a visit drew and skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CullStats {
    pub nodes_visited: u32,
    pub nodes_culled: u32,
    pub leaves_drawn: u32,
    pub draws: u32,
    pub triangles: u32,
}

/// The render octree of one static mesh. Upload the mesh's vertices with
/// [`RenderOctree::indices`] (not the mesh's own indices) and draw [`DrawRange`]s.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOctree {
    nodes: Vec<OctreeNode>,
    draws: Vec<DrawRange>,
    /// Bounds of each draw's triangles, parallel to `draws`.
    draw_bounds: Vec<Bounds>,
    indices: Vec<u32>,
    /// For each triangle of `indices`, the triangle of the source mesh it came from.
    source_triangles: Vec<u32>,
}

/// The order in which children are visited, from the child holding the viewer: itself, the
/// 3 face neighbours (one bit flipped), the 3 edge neighbours (two bits), the corner (three).
/// Within each group the neighbour across the nearest split plane comes first.
pub fn child_visit_order(centre: Vec3, eye: Vec3) -> [usize; 8] {
    let d = (eye - centre).abs();
    let viewer = usize::from(eye.x >= centre.x)
        | usize::from(eye.y >= centre.y) << 1
        | usize::from(eye.z >= centre.z) << 2;
    // Distance² past the flipped planes orders each group; ties keep ZYX bit order.
    let cost = |flip: usize| -> f32 {
        (0..3)
            .filter(|k| flip >> k & 1 == 1)
            .map(|k| d[k] * d[k])
            .sum()
    };
    let mut flips = [0usize, 1, 2, 4, 3, 5, 6, 7];
    flips[1..4].sort_by(|&a, &b| cost(a).total_cmp(&cost(b)));
    flips[4..7].sort_by(|&a, &b| cost(a).total_cmp(&cost(b)));
    flips.map(|f| viewer ^ f)
}

impl RenderOctree {
    /// Builds the octree over `mesh` (its submeshes give each triangle's material).
    pub fn build(mesh: &Mesh, config: &OctreeConfig) -> Self {
        let materials = mesh.triangle_materials();
        let tri_count = mesh.triangle_count();
        let corner = |t: usize, k: usize| {
            let v = mesh.indices[t * 3 + k] as usize;
            Vec3::from(mesh.vertices[v].position)
        };
        let tri_bounds: Vec<Bounds> = (0..tri_count)
            .map(|t| Bounds::from_points((0..3).map(|k| corner(t, k))))
            .collect();
        let centroids: Vec<Vec3> = (0..tri_count)
            .map(|t| (corner(t, 0) + corner(t, 1) + corner(t, 2)) / 3.0)
            .collect();
        let all = mesh.bounds.unwrap_or(Bounds {
            min: Vec3::ZERO,
            max: Vec3::ZERO,
        });
        let half = (0.5 * all.size().max_element()).max(1e-3) * (1.0 + 1e-4);
        let mut tree = Self {
            nodes: Vec::new(),
            draws: Vec::new(),
            draw_bounds: Vec::new(),
            indices: Vec::with_capacity(mesh.indices.len()),
            source_triangles: Vec::with_capacity(tri_count),
        };
        let ctx = BuildCtx {
            mesh,
            materials: &materials,
            tri_bounds: &tri_bounds,
            centroids: &centroids,
            config,
        };
        let root: Vec<u32> = (0..tri_count as u32).collect();
        tree.build_node(&ctx, root, all.centre(), half, 0, None);
        tree
    }

    fn build_node(
        &mut self,
        ctx: &BuildCtx<'_>,
        tris: Vec<u32>,
        centre: Vec3,
        half: f32,
        level: u32,
        parent: Option<u32>,
    ) -> u32 {
        let id = self.nodes.len() as u32;
        let bounds = tris
            .iter()
            .fold(Bounds::EMPTY, |b, &t| b.union(&ctx.tri_bounds[t as usize]));
        self.nodes.push(OctreeNode {
            parent,
            children: [None; 8],
            level,
            centre,
            half_size: half,
            bounds,
            radius: if bounds.is_empty() {
                0.0
            } else {
                bounds.radius()
            },
            draws: 0..0,
            triangle_count: tris.len() as u32,
        });
        let split = tris.len() > ctx.config.max_triangles
            && half >= ctx.config.min_size
            && level < ctx.config.max_depth;
        if !split {
            self.emit_leaf(ctx, id, tris);
            return id;
        }
        let mut parts: [Vec<u32>; 8] = Default::default();
        for t in tris {
            let c = ctx.centroids[t as usize];
            let i = usize::from(c.x >= centre.x)
                | usize::from(c.y >= centre.y) << 1
                | usize::from(c.z >= centre.z) << 2;
            parts[i].push(t);
        }
        for (i, part) in parts.into_iter().enumerate() {
            if part.is_empty() {
                continue;
            }
            let offset = Vec3::new(
                if i & 1 == 1 { 0.5 } else { -0.5 },
                if i & 2 == 2 { 0.5 } else { -0.5 },
                if i & 4 == 4 { 0.5 } else { -0.5 },
            ) * half;
            let child =
                self.build_node(ctx, part, centre + offset, 0.5 * half, level + 1, Some(id));
            self.nodes[id as usize].children[i] = Some(child);
        }
        id
    }

    fn emit_leaf(&mut self, ctx: &BuildCtx<'_>, id: u32, mut tris: Vec<u32>) {
        tris.sort_by_key(|&t| (ctx.materials[t as usize], t));
        let first_draw = self.draws.len() as u32;
        for t in tris {
            let material = ctx.materials[t as usize];
            let at = self.indices.len() as u32;
            let own = self.draws.len() as u32 > first_draw;
            let tb = ctx.tri_bounds[t as usize];
            match (self.draws.last_mut(), self.draw_bounds.last_mut()) {
                (Some(d), Some(b)) if own && d.material == material => {
                    d.index_count += 3;
                    *b = b.union(&tb);
                }
                _ => {
                    self.draws.push(DrawRange {
                        material,
                        first_index: at,
                        index_count: 3,
                    });
                    self.draw_bounds.push(tb);
                }
            }
            let t = t as usize;
            self.indices
                .extend_from_slice(&ctx.mesh.indices[t * 3..t * 3 + 3]);
            self.source_triangles.push(t as u32);
        }
        self.nodes[id as usize].draws = first_draw..self.draws.len() as u32;
    }

    pub fn nodes(&self) -> &[OctreeNode] {
        &self.nodes
    }

    /// Every draw of every leaf, leaf by leaf.
    pub fn draws(&self) -> &[DrawRange] {
        &self.draws
    }

    /// The bounds of the triangles of the draw starting at `first_index` (as in
    /// [`DrawRange::first_index`]), or `None` when no draw starts there.
    pub fn draw_bounds(&self, first_index: u32) -> Option<Bounds> {
        let i = self
            .draws
            .binary_search_by_key(&first_index, |d| d.first_index)
            .ok()?;
        self.draw_bounds.get(i).copied()
    }

    /// The reordered index buffer the draws refer to.
    pub fn indices(&self) -> &[u32] {
        &self.indices
    }

    /// For each triangle of [`RenderOctree::indices`], its triangle index in the source mesh.
    pub fn source_triangles(&self) -> &[u32] {
        &self.source_triangles
    }

    /// The draws of node `node` (empty for inner nodes).
    pub fn leaf_draws(&self, node: u32) -> &[DrawRange] {
        let r = &self.nodes[node as usize].draws;
        &self.draws[r.start as usize..r.end as usize]
    }

    /// True when the node's bounding sphere (and, tighter, its bounds) touch the frustum.
    pub fn node_visible(&self, node: u32, frustum: &Frustum) -> bool {
        let n = &self.nodes[node as usize];
        !n.bounds.is_empty()
            && frustum.intersects_sphere(n.bounds.centre(), n.radius)
            && frustum.intersects_aabb(n.bounds.min, n.bounds.max)
    }

    /// Visits the leaves front to back from `eye`, skipping subtrees outside `frustum` (when
    /// given); `leaf` is called with each visible leaf's node index.
    pub fn visit_front_to_back(
        &self,
        eye: Vec3,
        frustum: Option<&Frustum>,
        mut leaf: impl FnMut(u32),
    ) -> CullStats {
        let mut stats = CullStats::default();
        if self.nodes.is_empty() {
            return stats;
        }
        let mut stack = vec![0u32];
        while let Some(id) = stack.pop() {
            stats.nodes_visited += 1;
            if frustum.is_some_and(|f| !self.node_visible(id, f)) {
                stats.nodes_culled += 1;
                continue;
            }
            let node = &self.nodes[id as usize];
            if node.is_leaf() {
                if node.triangle_count > 0 {
                    stats.leaves_drawn += 1;
                    stats.draws += node.draws.len() as u32;
                    stats.triangles += node.triangle_count;
                    leaf(id);
                }
                continue;
            }
            let order = child_visit_order(node.centre, eye);
            // Pushed in reverse so the first in order pops first.
            for &i in order.iter().rev() {
                if let Some(c) = node.children[i] {
                    stack.push(c);
                }
            }
        }
        stats
    }

    /// Appends the draws of the visible leaves, front to back.
    pub fn collect_draws(
        &self,
        eye: Vec3,
        frustum: &Frustum,
        out: &mut Vec<DrawRange>,
    ) -> CullStats {
        self.visit_front_to_back(eye, Some(frustum), |leaf| {
            out.extend_from_slice(self.leaf_draws(leaf));
        })
    }
}

struct BuildCtx<'a> {
    mesh: &'a Mesh,
    materials: &'a [u32],
    tri_bounds: &'a [Bounds],
    centroids: &'a [Vec3],
    config: &'a OctreeConfig,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draw_bounds_hold_exactly_their_triangles() {
        // A 10 × 10 grid of small triangles over 40 m, two materials in a checkerboard, so the
        // tree splits and every leaf has draws of both materials.
        let mut vertices = Vec::new();
        let mut tris = Vec::new();
        for i in 0..10u32 {
            for j in 0..10u32 {
                let base = vertices.len() as u32;
                let o = Vec3::new(i as f32 * 4.0, 0.0, j as f32 * 4.0);
                for p in [o, o + Vec3::X, o + Vec3::Z] {
                    vertices.push(crate::scene::Vertex {
                        position: p.to_array(),
                        ..Default::default()
                    });
                }
                tris.push(([base, base + 1, base + 2], (i + j) % 2));
            }
        }
        let mut mesh = Mesh::from_tagged("grid".into(), vertices, &tris);
        mesh.bounds = Some(Bounds::from_points(
            mesh.vertices.iter().map(|v| Vec3::from(v.position)),
        ));
        let config = OctreeConfig {
            max_triangles: 8,
            ..OctreeConfig::default()
        };
        let tree = RenderOctree::build(&mesh, &config);
        assert!(tree.draws().len() > 8, "{}", tree.draws().len());
        for d in tree.draws() {
            let b = tree.draw_bounds(d.first_index).expect("a draw starts here");
            let want = Bounds::from_points(
                tree.indices()[d.first_index as usize..(d.first_index + d.index_count) as usize]
                    .iter()
                    .map(|&v| Vec3::from(mesh.vertices[v as usize].position)),
            );
            assert_eq!(b, want);
        }
        // Not the start of a draw: no bounds.
        assert_eq!(tree.draw_bounds(1), None);
    }

    #[test]
    fn visit_order_groups_faces_edges_corner() {
        let order = child_visit_order(Vec3::ZERO, Vec3::new(1.0, -3.0, 2.0));
        // Viewer child: +x, -y, +z = 0b101.
        assert_eq!(order[0], 0b101);
        let flips: Vec<u32> = order.iter().map(|&c| (c ^ 0b101).count_ones()).collect();
        assert_eq!(flips, vec![0, 1, 1, 1, 2, 2, 2, 3]);
        // Nearest split plane first: x (1), then z (2), then y (3).
        assert_eq!(&order[1..4], &[0b100, 0b001, 0b111]);
        let mut sorted = order;
        sorted.sort_unstable();
        assert_eq!(sorted, [0, 1, 2, 3, 4, 5, 6, 7]);
    }
}
