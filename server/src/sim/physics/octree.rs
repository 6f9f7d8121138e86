//! Physics octree over a static triangle mesh (the worldspawn): build, `get_tris`, `cast_ray`.
//!
//! Owns the mesh storage (`f32` vertices relative to a local origin, `u32` index triples) and the
//! node tree: a cubic root, eight equal children per split indexed by ZYX bits (bit 0 = x, bit 1 =
//! y, bit 2 = z; set on the greater side of the parent centre), triangles referenced from every
//! leaf they touch. Invariants: every triangle overlapping a leaf's closed box is referenced by that
//! leaf (so queries are complete), and queries never return a triangle twice. No allocation per
//! query: callers pass the output buffer.

use glam::{DVec3, Vec3};
use thiserror::Error;

use super::triangle::{Ray, Triangle, ray_triangle};

/// Build parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OctreeConfig {
    /// Split a node holding more triangles than this (the thesis's small leaves: 5–20).
    pub max_tris_per_leaf: usize,
    /// Never split a node whose edge is at or below this size (metres).
    pub min_node_size: f64,
}

impl Default for OctreeConfig {
    fn default() -> Self {
        Self {
            max_tris_per_leaf: 12,
            min_node_size: 0.25,
        }
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum OctreeError {
    #[error("max_tris_per_leaf must be within 5..=20, got {0}")]
    LeafSize(usize),
    #[error("min_node_size must be a positive finite number of metres, got {0}")]
    MinNodeSize(f64),
    #[error("vertex {index} is not finite: {value:?}")]
    NonFiniteVertex { index: usize, value: [f32; 3] },
    #[error("triangle {tri} refers to vertex {vertex}, but the mesh has {len} vertices")]
    IndexOutOfRange { tri: usize, vertex: u32, len: usize },
}

/// Set in `Node::info` for internal nodes; the low 8 bits are then the mask of non-empty children.
const INTERNAL: u32 = 1 << 31;

/// One octree node: 16 bytes. Cubes are not stored: a child's cube follows from its parent's and
/// its ZYX index. Internal nodes store only their non-empty children, contiguously from `first`
/// in index order; leaves reference `refs[first..first + info]`. `qmin`/`qmax` are the tight
/// bounds of everything below the node, quantised to 1/255 of the cube and rounded outward, so
/// queries skip the empty part of a cube.
#[derive(Debug, Clone, Copy)]
struct Node {
    first: u32,
    info: u32,
    qmin: [u8; 3],
    qmax: [u8; 3],
}

impl Node {
    fn is_internal(&self) -> bool {
        self.info & INTERNAL != 0
    }

    fn mask(&self) -> u32 {
        self.info & 0xFF
    }

    /// The node's tight bounds, given its cube.
    #[inline]
    fn tight(&self, min: Vec3, size: f32) -> (Vec3, Vec3) {
        let k = size * (1.0 / 255.0);
        let lo = Vec3::new(
            self.qmin[0] as f32,
            self.qmin[1] as f32,
            self.qmin[2] as f32,
        );
        let hi = Vec3::new(
            self.qmax[0] as f32,
            self.qmax[1] as f32,
            self.qmax[2] as f32,
        );
        (min + lo * k, min + hi * k)
    }

    /// Array index of child `c` (which must be in the mask).
    fn child(&self, c: u32) -> u32 {
        self.first + (self.mask() & ((1 << c) - 1)).count_ones()
    }
}

/// Minimum corner of child `c` of a node at `min` with half size `half`.
#[inline]
fn child_min(min: Vec3, half: f32, c: u32) -> Vec3 {
    min + Vec3::new(
        if c & 1 != 0 { half } else { 0.0 },
        if c & 2 != 0 { half } else { 0.0 },
        if c & 4 != 0 { half } else { 0.0 },
    )
}

/// Nearest ray hit on the octree's mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OctreeRayHit {
    /// Distance along the ray in multiples of `ray.dir`.
    pub t: f64,
    pub point: DVec3,
    /// Unit normal of the hit triangle, facing the ray origin.
    pub normal: DVec3,
    pub triangle: u32,
}

/// Statistics about a built tree (for tests, logs and the benchmark).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OctreeStats {
    pub triangles: usize,
    pub nodes: usize,
    pub leaves: usize,
    pub references: usize,
    pub max_depth: u32,
    /// Heap bytes held by the tree and its mesh.
    pub bytes: usize,
}

#[derive(Debug, Clone)]
pub struct PhysicsOctree {
    origin: DVec3,
    verts: Vec<Vec3>,
    tris: Vec<[u32; 3]>,
    nodes: Vec<Node>,
    refs: Vec<u32>,
    root_min: Vec3,
    root_size: f32,
    max_depth: u32,
}

/// Conservative slack (metres, in the local `f32` frame) added to boxes when classifying triangles
/// and queries, so that `f32` rounding can only add candidates, never drop one.
fn slack(size: f32) -> f32 {
    1e-4 + size * 1e-5
}

impl PhysicsOctree {
    /// Builds the tree over world-space vertices and index triples.
    pub fn build(
        positions: &[[f32; 3]],
        indices: &[[u32; 3]],
        config: OctreeConfig,
    ) -> Result<Self, OctreeError> {
        if !(5..=20).contains(&config.max_tris_per_leaf) {
            return Err(OctreeError::LeafSize(config.max_tris_per_leaf));
        }
        if !(config.min_node_size.is_finite() && config.min_node_size > 0.0) {
            return Err(OctreeError::MinNodeSize(config.min_node_size));
        }
        for (index, p) in positions.iter().enumerate() {
            if !p.iter().all(|c| c.is_finite()) {
                return Err(OctreeError::NonFiniteVertex { index, value: *p });
            }
        }
        for (tri, t) in indices.iter().enumerate() {
            for &vertex in t {
                if vertex as usize >= positions.len() {
                    return Err(OctreeError::IndexOutOfRange {
                        tri,
                        vertex,
                        len: positions.len(),
                    });
                }
            }
        }
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for t in indices {
            for &i in t {
                let p = DVec3::from(positions[i as usize].map(f64::from));
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        if indices.is_empty() {
            lo = DVec3::ZERO;
            hi = DVec3::ZERO;
        }
        let origin = ((lo + hi) * 0.5).round();
        let verts: Vec<Vec3> = positions
            .iter()
            .map(|p| (DVec3::from(p.map(f64::from)) - origin).as_vec3())
            .collect();
        let extent = (hi - lo).max_element().max(config.min_node_size) * 1.001 + 0.01;
        let root_min = ((lo + hi) * 0.5 - origin - DVec3::splat(extent * 0.5)).as_vec3();
        let mut tree = Self {
            origin,
            verts,
            tris: indices.to_vec(),
            nodes: Vec::new(),
            refs: Vec::with_capacity(indices.len() * 2),
            root_min,
            root_size: extent as f32,
            max_depth: 0,
        };
        let bounds: Vec<[Vec3; 2]> = tree
            .tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| tree.verts[i as usize]);
                [a.min(b).min(c), a.max(b).max(c)]
            })
            .collect();
        let all: Vec<u32> = (0..indices.len() as u32).collect();
        tree.nodes.push(EMPTY_NODE);
        let mut builder = Builder {
            bounds: &bounds,
            config,
            pool: Vec::new(),
        };
        builder.build_node(&mut tree, 0, root_min, extent as f32, all, 0);
        tree.nodes.shrink_to_fit();
        tree.refs.shrink_to_fit();
        Ok(tree)
    }

    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// Triangle `index` in world space.
    pub fn triangle(&self, index: u32) -> Triangle {
        let [a, b, c] =
            self.tris[index as usize].map(|i| self.origin + self.verts[i as usize].as_dvec3());
        Triangle::new(a, b, c)
    }

    /// Triangle `index` relative to `frame` (world point): precise even far from the origin.
    #[inline]
    pub fn triangle_relative(&self, index: u32, frame: DVec3) -> [DVec3; 3] {
        let off = self.origin - frame;
        self.tris[index as usize].map(|i| off + self.verts[i as usize].as_dvec3())
    }

    /// World-space bounds of the root cube.
    pub fn root_bounds(&self) -> (DVec3, DVec3) {
        let min = self.origin + self.root_min.as_dvec3();
        (min, min + DVec3::splat(self.root_size as f64))
    }

    pub fn stats(&self) -> OctreeStats {
        OctreeStats {
            triangles: self.tris.len(),
            nodes: self.nodes.len(),
            leaves: self.nodes.iter().filter(|n| !n.is_internal()).count(),
            references: self.refs.len(),
            max_depth: self.max_depth,
            bytes: self.verts.capacity() * size_of::<Vec3>()
                + self.tris.capacity() * size_of::<[u32; 3]>()
                + self.nodes.capacity() * size_of::<Node>()
                + self.refs.capacity() * size_of::<u32>(),
        }
    }

    /// Appends to `out` every triangle that can touch the world-space box `[min, max]`, each
    /// once, in traversal order (deterministic). Returns how many were appended.
    pub fn get_tris(&self, min: DVec3, max: DVec3, out: &mut Vec<u32>) -> usize {
        let start = out.len();
        if !(min.is_finite() && max.is_finite()) || self.tris.is_empty() {
            return 0;
        }
        let s = slack((max - min).max_element() as f32);
        let qmin = (min - self.origin).as_vec3() - Vec3::splat(s);
        let qmax = (max - self.origin).as_vec3() + Vec3::splat(s);
        let mut stack = [(0u32, Vec3::ZERO, 0.0f32); 160];
        stack[0] = (0, self.root_min, self.root_size);
        let mut sp = 1;
        let mut leaves = 0;
        while sp > 0 {
            sp -= 1;
            let (ni, nmin, size) = stack[sp];
            let node = self.nodes[ni as usize];
            let (tmin, tmax) = node.tight(nmin, size);
            if qmin.cmpgt(tmax).any() || qmax.cmplt(tmin).any() {
                continue;
            }
            if node.is_internal() {
                // Push only the non-empty children on the sides the box reaches.
                let half = size * 0.5;
                let centre = nmin + Vec3::splat(half);
                let lo = qmin.cmple(centre).bitmask();
                let hi = qmax.cmpge(centre).bitmask();
                let mut m = node.mask();
                while m != 0 {
                    let child = m.trailing_zeros();
                    m &= m - 1;
                    if (child & !hi) == 0 && ((!child & 7) & !lo) == 0 {
                        stack[sp] = (node.child(child), child_min(nmin, half, child), half);
                        sp += 1;
                    }
                }
            } else if node.info > 0 {
                leaves += 1;
                out.extend_from_slice(
                    &self.refs[node.first as usize..(node.first + node.info) as usize],
                );
            }
        }
        if leaves > 1 {
            dedup_in_place(out, start);
        }
        out.len() - start
    }

    /// `get_tris` for an ellipsoid swept by `sweep` (pass zero for a static query): every
    /// triangle that can touch it during the motion.
    pub fn get_tris_ellipsoid(
        &self,
        ellipsoid: &super::volumes::Ellipsoid,
        sweep: DVec3,
        out: &mut Vec<u32>,
    ) -> usize {
        let (c, r) = (ellipsoid.centre, ellipsoid.radii);
        self.get_tris(c.min(c + sweep) - r, c.max(c + sweep) + r, out)
    }

    /// Nearest hit of `ray` on the mesh, walking leaves front to back and stopping as soon as no
    /// unvisited leaf can hold a nearer hit.
    pub fn cast_ray(&self, ray: &Ray) -> Option<OctreeRayHit> {
        if !ray.is_valid() || self.tris.is_empty() {
            return None;
        }
        let o = ray.origin - self.origin;
        let d = ray.dir;
        // The walk runs in f32 on boxes padded by more than the f32 rounding of the origin, so
        // it can only visit extra nodes, never skip one; triangle tests use the exact f64 ray.
        let o32 = o.as_vec3();
        let inv32 = Vec3::ONE / d.as_vec3();
        let pad = 2e-4 + 2e-6 * o32.abs().max_element();
        let padv = Vec3::splat(pad);
        let dir = [d.x, d.y, d.z];
        let mut best_t = ray.max_t;
        let mut best_tri = u32::MAX;
        // Triangles live in several leaves: remember the last few tested so as not to retest.
        let mut recent = [u32::MAX; 8];
        let mut recent_at = 0;
        // (node, cube min, cube size); at most 3 siblings wait per level (depth ≤ 20).
        let mut stack = [(0u32, Vec3::ZERO, 0.0f32); 64];
        stack[0] = (0, self.root_min, self.root_size);
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let (ni, nmin, size) = stack[sp];
            let node = self.nodes[ni as usize];
            let (bmin, bmax) = node.tight(nmin, size);
            let Some((te, tx)) = slab32(o32, inv32, bmin - padv, bmax + padv) else {
                continue;
            };
            let te = te.max(0.0) as f64;
            if te > best_t * (1.0 + 1e-6) || tx < 0.0 {
                continue;
            }
            if node.is_internal() {
                let half = size * 0.5;
                let centre = nmin + Vec3::splat(half);
                let tm = (centre - o32) * inv32;
                let tm = [tm.x as f64, tm.y as f64, tm.z as f64];
                let oc = o32 - centre;
                let oc = [oc.x, oc.y, oc.z];
                let tx = tx as f64;
                let mut child = 0u32;
                let mut cross = [(f64::INFINITY, 0u32); 3];
                let mut nc = 0;
                for axis in 0..3 {
                    let high = if dir[axis] > 0.0 {
                        tm[axis] <= te
                    } else if dir[axis] < 0.0 {
                        tm[axis] > te
                    } else {
                        oc[axis] >= 0.0
                    };
                    if high {
                        child |= 1 << axis;
                    }
                    if dir[axis] != 0.0 && tm[axis] > te && tm[axis] < tx {
                        cross[nc] = (tm[axis], axis as u32);
                        nc += 1;
                    }
                }
                // Three-element sorting network on the crossing times.
                if nc > 1 && cross[1].0 < cross[0].0 {
                    cross.swap(0, 1);
                }
                if nc > 2 {
                    if cross[2].0 < cross[1].0 {
                        cross.swap(1, 2);
                    }
                    if cross[1].0 < cross[0].0 {
                        cross.swap(0, 1);
                    }
                }
                // Children in ray order; push in reverse so the nearest pops first. Each popped
                // node checks its own padded box, so the order only affects speed.
                let mut seq = [0u32; 4];
                for (k, &(_, axis)) in cross[..nc].iter().enumerate() {
                    seq[k] = child;
                    child ^= 1 << axis;
                }
                seq[nc] = child;
                let mask = node.mask();
                for &c in seq[..=nc].iter().rev() {
                    if mask & (1 << c) != 0 {
                        stack[sp] = (node.child(c), child_min(nmin, half, c), half);
                        sp += 1;
                    }
                }
            } else {
                let before = best_tri;
                for &tri in &self.refs[node.first as usize..(node.first + node.info) as usize] {
                    if recent.contains(&tri) {
                        continue;
                    }
                    recent[recent_at] = tri;
                    recent_at = (recent_at + 1) % recent.len();
                    let [a, b, c] =
                        self.tris[tri as usize].map(|i| self.verts[i as usize].as_dvec3());
                    if let Some(t) = ray_triangle(o, d, best_t, a, b, c)
                        && (t < best_t || (t == best_t && tri < best_tri))
                    {
                        best_t = t;
                        best_tri = tri;
                    }
                }
                // Everything still stacked lies beyond this leaf's cube in ray order: once the
                // hit is inside the cube (shrunk by the pad, so surely inside), nothing nearer
                // remains.
                if best_tri != before
                    && let Some((_, exit)) =
                        slab32(o32, inv32, nmin + padv, nmin + Vec3::splat(size) - padv)
                    && best_t < exit as f64 * (1.0 - 1e-6)
                {
                    break;
                }
            }
        }
        (best_tri != u32::MAX).then(|| {
            let tri = self.triangle(best_tri);
            let mut normal = tri.normal().unwrap_or(-d.normalize());
            if normal.dot(d) > 0.0 {
                normal = -normal;
            }
            OctreeRayHit {
                t: best_t,
                point: ray.at(best_t),
                normal,
                triangle: best_tri,
            }
        })
    }
}

/// Removes repeated values from `out[start..]` keeping first occurrences in order: a small
/// open-addressing set for typical query sizes, sort + dedup beyond it.
fn dedup_in_place(out: &mut Vec<u32>, start: usize) {
    const SLOTS: usize = 512;
    if out.len() - start > SLOTS / 2 {
        out[start..].sort_unstable();
        let mut w = start;
        for r in start..out.len() {
            if w == start || out[r] != out[w - 1] {
                out[w] = out[r];
                w += 1;
            }
        }
        out.truncate(w);
        return;
    }
    let mut set = [u32::MAX; SLOTS];
    let mut w = start;
    for r in start..out.len() {
        let v = out[r];
        let mut h = (v.wrapping_mul(0x9E37_79B1) >> 23) as usize;
        let fresh = loop {
            if set[h] == v {
                break false;
            }
            if set[h] == u32::MAX {
                set[h] = v;
                break true;
            }
            h = (h + 1) & (SLOTS - 1);
        };
        if fresh {
            out[w] = v;
            w += 1;
        }
    }
    out.truncate(w);
}

/// Ray–box slab test in the local `f32` frame; returns the parametric interval or `None`.
/// A ray parallel to an axis whose origin lies exactly on that slab's plane computes 0 · ∞ = NaN;
/// that axis then constrains nothing.
#[inline]
fn slab32(o: Vec3, inv: Vec3, min: Vec3, max: Vec3) -> Option<(f32, f32)> {
    let a = (min - o) * inv;
    let b = (max - o) * inv;
    let lo = a.min(b);
    let hi = a.max(b);
    let lo = Vec3::select(lo.is_nan_mask(), Vec3::NEG_INFINITY, lo);
    let hi = Vec3::select(hi.is_nan_mask(), Vec3::INFINITY, hi);
    let tmin = lo.max_element();
    let tmax = hi.min_element();
    (tmin <= tmax).then_some((tmin, tmax))
}

struct Builder<'a> {
    bounds: &'a [[Vec3; 2]],
    config: OctreeConfig,
    /// Emptied triangle lists kept for reuse, so the build allocates little.
    pool: Vec<Vec<u32>>,
}

impl Builder<'_> {
    fn build_node(
        &mut self,
        tree: &mut PhysicsOctree,
        index: usize,
        nmin: Vec3,
        size: f32,
        mut tris: Vec<u32>,
        depth: u32,
    ) {
        tree.max_depth = tree.max_depth.max(depth);
        if tris.len() <= self.config.max_tris_per_leaf
            || (size as f64) <= self.config.min_node_size
            || depth >= 20
        {
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for &t in &tris {
                let [a, b] = self.bounds[t as usize];
                lo = lo.min(a);
                hi = hi.max(b);
            }
            let (qmin, qmax) = quantise(nmin, size, lo, hi);
            tree.nodes[index] = Node {
                first: tree.refs.len() as u32,
                info: tris.len() as u32,
                qmin,
                qmax,
            };
            tree.refs.extend_from_slice(&tris);
            tris.clear();
            self.pool.push(tris);
            return;
        }
        let half = size * 0.5;
        let centre = nmin + Vec3::splat(half);
        let s = slack(size);
        let mut lists: [Vec<u32>; 8] = std::array::from_fn(|_| self.pool.pop().unwrap_or_default());
        for &t in &tris {
            let [bmin, bmax] = self.bounds[t as usize];
            let lo = (bmin - Vec3::splat(s)).cmplt(centre).bitmask();
            let hi = (bmax + Vec3::splat(s)).cmpge(centre).bitmask();
            // Exactly one side on every axis: the triangle is inside a single child. Straddling a
            // single split plane while lying inside this node, it has points on both sides of
            // the plane within the node, so it touches both children: no SAT needed either.
            let straddles = (lo & hi).count_ones();
            let inside = bmin.cmpge(nmin).all() && bmax.cmple(nmin + Vec3::splat(size)).all();
            let skip_sat = straddles == 0 || (straddles == 1 && inside);
            for child in 0..8u32 {
                if (child & !hi) != 0 || ((!child & 7) & !lo) != 0 {
                    continue;
                }
                if !skip_sat {
                    let cmin = child_min(nmin, half, child);
                    let [a, b, c] = tree.tris[t as usize].map(|i| tree.verts[i as usize]);
                    if !tri_box_overlap(a, b, c, cmin + Vec3::splat(half * 0.5), half * 0.5 + s) {
                        continue;
                    }
                }
                lists[child as usize].push(t);
            }
        }
        tris.clear();
        self.pool.push(tris);
        let mut mask = 0u32;
        for (c, l) in lists.iter().enumerate() {
            if !l.is_empty() {
                mask |= 1 << c;
            }
        }
        let first = tree.nodes.len() as u32;
        tree.nodes
            .resize(tree.nodes.len() + mask.count_ones() as usize, EMPTY_NODE);
        let mut slot = first as usize;
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for (c, list) in lists.into_iter().enumerate() {
            if list.is_empty() {
                self.pool.push(list);
                continue;
            }
            let cmin = child_min(nmin, half, c as u32);
            self.build_node(tree, slot, cmin, half, list, depth + 1);
            let (a, b) = tree.nodes[slot].tight(cmin, half);
            lo = lo.min(a);
            hi = hi.max(b);
            slot += 1;
        }
        let (qmin, qmax) = quantise(nmin, size, lo, hi);
        tree.nodes[index] = Node {
            first,
            info: INTERNAL | mask,
            qmin,
            qmax,
        };
    }
}

const EMPTY_NODE: Node = Node {
    first: 0,
    info: 0,
    qmin: [0; 3],
    qmax: [0; 3],
};

/// Quantises `[lo, hi]` (clipped to the cube) to 1/255 steps of the cube, rounding outward and
/// padding by one step so that `f32` decoding can never shrink the box.
fn quantise(min: Vec3, size: f32, lo: Vec3, hi: Vec3) -> ([u8; 3], [u8; 3]) {
    let k = 255.0 / size;
    let q = |v: f32, up: bool| {
        let x = if up {
            (v * k).ceil() + 1.0
        } else {
            (v * k).floor() - 1.0
        };
        x.clamp(0.0, 255.0) as u8
    };
    let a = lo - min;
    let b = hi - min;
    (
        [q(a.x, false), q(a.y, false), q(a.z, false)],
        [q(b.x, true), q(b.y, true), q(b.z, true)],
    )
}

/// Triangle vs cube overlap by the separating-axis theorem (Akenine-Möller): the cube's axes, the
/// triangle normal, then the nine edge × axis products, each reduced to the two distinct vertex
/// projections it has. Tolerances only ever accept more (queries stay complete).
fn tri_box_overlap(a: Vec3, b: Vec3, c: Vec3, centre: Vec3, h: f32) -> bool {
    let v0 = a - centre;
    let v1 = b - centre;
    let v2 = c - centre;
    let hh = Vec3::splat(h);
    if v0.min(v1).min(v2).cmpgt(hh).any() || v0.max(v1).max(v2).cmplt(-hh).any() {
        return false;
    }
    let separated = |p: f32, q: f32, r: f32| {
        let r = r * (1.0 + 1e-5) + 1e-7;
        p.min(q) > r || p.max(q) < -r
    };
    let e0 = v1 - v0;
    let e1 = v2 - v1;
    let e2 = v0 - v2;
    let n = e0.cross(e1);
    let d = n.dot(v0);
    if d.abs() > h * (n.x.abs() + n.y.abs() + n.z.abs()) * (1.0 + 1e-5) + 1e-7 {
        return false;
    }
    // For edge e between two vertices those two project equally; test them and the third.
    for (e, p, q) in [(e0, v0, v2), (e1, v0, v1), (e2, v0, v1)] {
        let (ax, ay, az) = (e.x.abs(), e.y.abs(), e.z.abs());
        // X × e = (0, −e.z, e.y)
        if separated(e.z * p.y - e.y * p.z, e.z * q.y - e.y * q.z, h * (ay + az)) {
            return false;
        }
        // Y × e = (e.z, 0, −e.x)
        if separated(e.x * p.z - e.z * p.x, e.x * q.z - e.z * q.x, h * (ax + az)) {
            return false;
        }
        // Z × e = (−e.y, e.x, 0)
        if separated(e.y * p.x - e.x * p.y, e.y * q.x - e.x * q.y, h * (ax + ay)) {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, cell: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let mut pos = Vec::new();
        let mut idx = Vec::new();
        for z in 0..=n {
            for x in 0..=n {
                let h = ((x as f32) * 0.7).sin() * ((z as f32) * 0.3).cos();
                pos.push([x as f32 * cell, h, z as f32 * cell]);
            }
        }
        let w = (n + 1) as u32;
        for z in 0..n as u32 {
            for x in 0..n as u32 {
                let i = z * w + x;
                idx.push([i, i + w, i + 1]);
                idx.push([i + 1, i + w, i + w + 1]);
            }
        }
        (pos, idx)
    }

    #[test]
    fn rejects_bad_config_and_bad_mesh() {
        let (p, i) = grid(2, 1.0);
        let bad = OctreeConfig {
            max_tris_per_leaf: 50,
            ..Default::default()
        };
        assert_eq!(
            PhysicsOctree::build(&p, &i, bad).unwrap_err(),
            OctreeError::LeafSize(50)
        );
        let mut p2 = p.clone();
        p2[1][0] = f32::NAN;
        assert!(matches!(
            PhysicsOctree::build(&p2, &i, OctreeConfig::default()),
            Err(OctreeError::NonFiniteVertex { index: 1, .. })
        ));
        let i2 = vec![[0, 1, 99]];
        assert!(matches!(
            PhysicsOctree::build(&p, &i2, OctreeConfig::default()),
            Err(OctreeError::IndexOutOfRange { vertex: 99, .. })
        ));
    }

    #[test]
    fn leaves_respect_the_limit_and_queries_have_no_duplicates() {
        let (p, i) = grid(40, 1.0);
        let tree = PhysicsOctree::build(&p, &i, OctreeConfig::default()).unwrap();
        let stats = tree.stats();
        assert_eq!(stats.triangles, 3200);
        assert!(stats.leaves > 100, "{stats:?}");
        let mut out = Vec::new();
        tree.get_tris(
            DVec3::new(3.0, -5.0, 3.0),
            DVec3::new(9.0, 5.0, 9.0),
            &mut out,
        );
        let mut sorted = out.clone();
        sorted.dedup();
        assert_eq!(sorted, out);
        assert!(
            out.len() >= 72,
            "6×6 cells hold 72 triangles, got {}",
            out.len()
        );
    }

    #[test]
    fn swept_ellipsoid_query_covers_start_and_end() {
        let (p, i) = grid(40, 1.0);
        let tree = PhysicsOctree::build(&p, &i, OctreeConfig::default()).unwrap();
        let e = super::super::volumes::Ellipsoid::new(
            DVec3::new(5.0, 0.5, 5.0),
            DVec3::new(0.4, 0.9, 0.4),
        );
        let (mut still, mut swept) = (Vec::new(), Vec::new());
        tree.get_tris_ellipsoid(&e, DVec3::ZERO, &mut still);
        tree.get_tris_ellipsoid(&e, DVec3::new(10.0, 0.0, 0.0), &mut swept);
        assert!(!still.is_empty());
        assert!(still.iter().all(|t| swept.contains(t)));
        assert!(
            swept.len() > still.len() * 2,
            "{} vs {}",
            swept.len(),
            still.len()
        );
    }

    #[test]
    fn ray_down_hits_the_surface_under_it() {
        let (p, i) = grid(20, 1.0);
        let tree = PhysicsOctree::build(&p, &i, OctreeConfig::default()).unwrap();
        let hit = tree
            .cast_ray(&Ray::new(DVec3::new(5.5, 10.0, 7.25), -DVec3::Y, 100.0))
            .expect("the grid is under the ray");
        assert!(hit.point.y < 1.01 && hit.point.y > -1.01);
        assert!(hit.normal.y > 0.0);
        assert!(
            tree.cast_ray(&Ray::new(DVec3::new(5.5, 10.0, 7.25), DVec3::Y, 100.0))
                .is_none()
        );
    }
}
