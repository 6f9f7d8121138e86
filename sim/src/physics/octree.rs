//! Physics octree over a static triangle mesh (the worldspawn): build, `get_tris`, `cast_ray`.
//!
//! Owns the mesh storage (`f32` vertices relative to a local origin, `u32` index triples) and the
//! node tree: a cubic root, eight equal children per split indexed by ZYX bits (bit 0 = x, bit 1 =
//! y, bit 2 = z; set on the greater side of the parent centre), triangles referenced from every
//! leaf they touch, and a dense grid of one level's nodes where box queries start (`TopGrid`).
//! Invariants: every triangle overlapping a leaf's closed box is referenced by that
//! leaf (so queries are complete), and queries never return a triangle twice. No allocation per
//! query: callers pass the output buffer, and the ray walk keeps its stack per thread.

use std::cell::RefCell;

use glam::{DVec3, Vec3, Vec3A, Vec4};
use thiserror::Error;

use super::triangle::{Ray, Triangle, ray_triangle};

/// Build parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OctreeConfig {
    /// Split a node holding more triangles than this (the thesis's small leaves: 5–20), unless
    /// they all span the node and every child would hold them all.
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
/// queries skip the empty part of a cube; their fourth byte is 0 (it fills the node's 16 bytes,
/// and lets a walk read each bound as one four-lane vector).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    first: u32,
    info: u32,
    qmin: [u8; 4],
    qmax: [u8; 4],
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
        let (lo, hi) = self.tight_a(Vec3A::from(min), size);
        (Vec3::from(lo), Vec3::from(hi))
    }

    /// [`Self::tight`] on 4-lane vectors (the walks' form).
    #[inline]
    fn tight_a(&self, min: Vec3A, size: f32) -> (Vec3A, Vec3A) {
        let k = Vec3A::splat(size * (1.0 / 255.0));
        let lo = Vec3A::from_vec4(lanes(self.qmin));
        let hi = Vec3A::from_vec4(lanes(self.qmax));
        (min + lo * k, min + hi * k)
    }

    /// Array index of child `c` (which must be in the mask).
    #[inline]
    fn child(&self, c: u32) -> u32 {
        self.first + BELOW[self.mask() as usize][c as usize & 7] as u32
    }
}

/// `BELOW[mask][c]`: how many of the children in `mask` come before child `c` (a child's
/// place among its stored siblings), looked up instead of counted: baseline x86-64 has no
/// `popcnt`, and the ray walk asks for every child it enters.
const BELOW: [[u8; 8]; 256] = {
    let mut t = [[0u8; 8]; 256];
    let mut mask = 0;
    while mask < 256 {
        let mut c = 0;
        while c < 8 {
            t[mask][c] = (mask & ((1 << c) - 1)).count_ones() as u8;
            c += 1;
        }
        mask += 1;
    }
    t
};

/// Cheap `f32` rejection before the exact `f64` ray–triangle test: true only when the line
/// through `w` along `dn` passes clearly outside the triangle (barycentric margin 1e-3, far above
/// the `f32` rounding of the local frame), so no hit the exact test would find is lost. Nearly
/// parallel or degenerate triangles are left to the exact test.
#[inline]
fn surely_missed(w: Vec3A, dn: Vec3A, a: Vec3A, b: Vec3A, c: Vec3A) -> bool {
    const TOL: f32 = 1e-3;
    let e1 = b - a;
    let e2 = c - a;
    let p = dn.cross(e2);
    let det = e1.dot(p);
    if det.abs() <= 1e-3 * (e1.length_squared() * e2.length_squared()).sqrt() {
        return false;
    }
    let inv = 1.0 / det;
    let s = w - a;
    let u = s.dot(p) * inv;
    if !(-TOL..=1.0 + TOL).contains(&u) {
        return true;
    }
    let v = dn.dot(s.cross(e1)) * inv;
    v < -TOL || u + v > 1.0 + TOL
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
    /// Which build this is (one number per build in the process; a clone is the same tree), so
    /// a list of its triangles kept from one query to the next is never used on another tree.
    build: u64,
    origin: DVec3,
    verts: Vec<Vec3>,
    tris: Vec<[u32; 3]>,
    nodes: Vec<Node>,
    refs: Vec<u32>,
    root_min: Vec3,
    root_size: f32,
    max_depth: u32,
    /// Where box queries start: the nodes of one level of the tree, by cell (see [`TopGrid`]).
    top: Option<TopGrid>,
}

/// A world triangle as a query lists it: its index and its vertices in the tree's local `f32`
/// frame (see [`PhysicsOctree::relative`]), so the tests that run over a list many times read
/// it in one place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalTri {
    pub index: u32,
    pub v: [Vec3; 3],
}

impl LocalTri {
    /// The triangle's bounds in the local frame: the `f32` pre-filter before any `f64` work
    /// ([`LocalBounds::touches`] a box from [`PhysicsOctree::local_box`]); a triangle whose
    /// bounds miss that box cannot touch the world box.
    #[inline]
    pub fn bounds(&self) -> LocalBounds {
        let [a, b, c] = self.v.map(Vec3A::from);
        LocalBounds {
            lo: a.min(b).min(c),
            hi: a.max(b).max(c),
        }
    }
}

/// A listed triangle's bounds in the tree's local frame ([`LocalTri::bounds`]), kept beside a
/// list that is tested many times so each test reads two vectors instead of three vertices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalBounds {
    pub lo: Vec3A,
    pub hi: Vec3A,
}

impl LocalBounds {
    /// Whether the bounds overlap the local box `[lo, hi]` from [`PhysicsOctree::local_box`].
    #[inline]
    pub fn touches(&self, lo: Vec3A, hi: Vec3A) -> bool {
        (self.lo.cmpgt(hi) | self.hi.cmplt(lo)).bitmask() == 0
    }

    /// [`Self::touches`], then how far beyond 1 the bounds lie from the local point `centre`
    /// once scaled by `inv_radii`: how far (ellipsoid space) a unit sphere at `centre` must
    /// travel before it can touch the triangle, up to the `f32` rounding of the local frame.
    /// `None` when the bounds miss the box.
    #[inline]
    pub fn gap(&self, lo: Vec3A, hi: Vec3A, centre: Vec3A, inv_radii: Vec3A) -> Option<f32> {
        if !self.touches(lo, hi) {
            return None;
        }
        let nearest = centre.max(self.lo).min(self.hi);
        Some(((nearest - centre) * inv_radii).length() - 1.0)
    }
}

/// The nodes of level `level` of the tree in a dense grid of cells (the level's cubes), so a
/// box query starts from the few cells its box covers instead of walking down from the root
/// through the levels above, which every query crosses. A cell under a leaf above the level
/// holds that leaf; one whose cube is empty holds nothing. Each cell keeps its node's cube as
/// the walk down would have computed it (the same `f32` sums), so the walk below is the one
/// from the root.
#[derive(Debug, Clone)]
struct TopGrid {
    level: u32,
    /// Cells per axis (`2^level`).
    side: u32,
    /// Cells per metre of the local frame (the inverse of a cell's edge).
    inv_cell: f32,
    cells: Vec<TopCell>,
}

#[derive(Debug, Clone, Copy)]
struct TopCell {
    /// `u32::MAX`: no node.
    node: u32,
    size: f32,
    min: Vec3,
}

/// Deepest level a top grid reaches, and the least cube edge its cells may have (metres).
const TOP_LEVEL: u32 = 5;
const TOP_MIN_CELL: f32 = 4.0;

/// A query box covering more top cells than this walks from the root instead.
const TOP_MAX_CELLS: usize = 64;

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
        // On a rayon pool's thread (the caller's `pool.install`), large nodes build on that
        // pool; anywhere else the build stays on the calling thread: the simulation starts no
        // threads of its own. The tree is the same either way.
        let parallel_tris = if rayon::current_thread_index().is_some() {
            PARALLEL_TRIS
        } else {
            usize::MAX
        };
        Self::build_split(positions, indices, config, parallel_tris)
    }

    /// `build`, handing nodes of at least `parallel_tris` triangles to the thread pool.
    fn build_split(
        positions: &[[f32; 3]],
        indices: &[[u32; 3]],
        config: OctreeConfig,
        parallel_tris: usize,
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
        static BUILDS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let mut tree = Self {
            build: BUILDS.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            origin,
            verts,
            tris: indices.to_vec(),
            nodes: Vec::new(),
            refs: Vec::with_capacity(indices.len() * 2),
            root_min,
            root_size: extent as f32,
            max_depth: 0,
            top: None,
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
        let mesh = Mesh {
            bounds: &bounds,
            verts: &tree.verts,
            tris: &tree.tris,
            config,
            parallel_tris,
        };
        let built = mesh.subtree(root_min, extent as f32, all, 0);
        tree.nodes = built.nodes;
        tree.refs = built.refs;
        tree.max_depth = built.max_depth;
        tree.order_vertices();
        tree.nodes.shrink_to_fit();
        tree.refs.shrink_to_fit();
        tree.top = tree.top_grid();
        Ok(tree)
    }

    /// The top grid for this tree: as deep as `TOP_LEVEL` while cells stay at least
    /// `TOP_MIN_CELL` across and the grid takes at most about 5 bytes per triangle; `None`
    /// for a tree too small to gain from one.
    fn top_grid(&self) -> Option<TopGrid> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut level = 0;
        while level < TOP_LEVEL
            && self.root_size / (2u32 << level) as f32 >= TOP_MIN_CELL
            && (1usize << (3 * (level + 1))) * size_of::<TopCell>() <= 5 * self.tris.len()
        {
            level += 1;
        }
        if level < 2 {
            return None;
        }
        let side = 1u32 << level;
        let empty = TopCell {
            node: u32::MAX,
            size: 0.0,
            min: Vec3::ZERO,
        };
        let mut grid = TopGrid {
            level,
            side,
            inv_cell: side as f32 / self.root_size,
            cells: vec![empty; (side * side * side) as usize],
        };
        self.fill_top(&mut grid, 0, self.root_min, self.root_size, 0, [0; 3]);
        Some(grid)
    }

    /// Files node `ni` (cube at `min`, edge `size`, at `depth`, cell `at` of its level) and its
    /// descendants down to the grid's level.
    fn fill_top(
        &self,
        grid: &mut TopGrid,
        ni: u32,
        min: Vec3,
        size: f32,
        depth: u32,
        at: [u32; 3],
    ) {
        let node = self.nodes[ni as usize];
        if depth == grid.level || !node.is_internal() {
            // Every cell of the grid inside this cube.
            let span = 1u32 << (grid.level - depth);
            let base = at.map(|a| a * span);
            for z in base[2]..base[2] + span {
                for y in base[1]..base[1] + span {
                    for x in base[0]..base[0] + span {
                        let i = ((z * grid.side + y) * grid.side + x) as usize;
                        grid.cells[i] = TopCell {
                            node: ni,
                            size,
                            min,
                        };
                    }
                }
            }
            return;
        }
        let half = size * 0.5;
        let mask = node.mask();
        let mut m = mask;
        while m != 0 {
            let c = m.trailing_zeros();
            m &= m - 1;
            let child = node.child(c);
            let cmin = Vec3::from(Vec3A::from(min) + CORNER_A[c as usize] * half);
            let cat = [
                at[0] * 2 + (c & 1),
                at[1] * 2 + ((c >> 1) & 1),
                at[2] * 2 + ((c >> 2) & 1),
            ];
            self.fill_top(grid, child, cmin, half, depth + 1, cat);
        }
    }

    /// Renumbers the vertices in order of first use by the leaves, so that a leaf's triangles
    /// share cache lines; vertices no triangle uses are dropped.
    fn order_vertices(&mut self) {
        let mut remap = vec![u32::MAX; self.verts.len()];
        let mut verts = Vec::with_capacity(self.verts.len());
        let leaf_order = self.refs.iter().map(|&t| t as usize);
        for t in leaf_order.chain(0..self.tris.len()) {
            for &i in &self.tris[t] {
                if remap[i as usize] == u32::MAX {
                    remap[i as usize] = verts.len() as u32;
                    verts.push(self.verts[i as usize]);
                }
            }
        }
        for t in &mut self.tris {
            *t = t.map(|i| remap[i as usize]);
        }
        verts.shrink_to_fit();
        self.verts = verts;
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

    /// Which build of a tree this is: equal for clones of one build, different for any two
    /// builds in the process.
    pub fn build_id(&self) -> u64 {
        self.build
    }

    /// Triangle `index` relative to `frame` (world point): precise even far from the origin.
    #[inline]
    pub fn triangle_relative(&self, index: u32, frame: DVec3) -> [DVec3; 3] {
        let off = self.origin - frame;
        self.tris[index as usize].map(|i| off + self.verts[i as usize].as_dvec3())
    }

    /// The world box `[min, max]` in the tree's local `f32` frame, padded past the rounding of
    /// the conversion, for [`LocalBounds::touches`]. `None` for a non-finite box.
    pub fn local_box(&self, min: DVec3, max: DVec3) -> Option<(Vec3A, Vec3A)> {
        if !(min.is_finite() && max.is_finite()) {
            return None;
        }
        let (lo, hi) = ((min - self.origin), (max - self.origin));
        let pad = slack((max - min).max_element() as f32)
            + 1e-6 * lo.abs().max(hi.abs()).max_element() as f32;
        Some((
            lo.as_vec3a() - Vec3A::splat(pad),
            hi.as_vec3a() + Vec3A::splat(pad),
        ))
    }

    /// A world point in the tree's local `f32` frame (rounded to the nearest).
    pub fn local_point(&self, p: DVec3) -> Vec3A {
        (p - self.origin).as_vec3a()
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
                + self.refs.capacity() * size_of::<u32>()
                + self
                    .top
                    .as_ref()
                    .map_or(0, |t| t.cells.capacity() * size_of::<TopCell>()),
        }
    }

    /// Appends to `out` every triangle that can touch the world-space box `[min, max]`, each
    /// once, in the walk's order (deterministic: the same tree and box give the same list;
    /// callers whose result could depend on the order sort it). Returns how many were appended.
    pub fn get_tris(&self, min: DVec3, max: DVec3, out: &mut Vec<u32>) -> usize {
        let start = out.len();
        if !(min.is_finite() && max.is_finite()) || self.tris.is_empty() {
            return 0;
        }
        let s = slack((max - min).max_element() as f32);
        // The walk runs on 4-lane vectors (one compare and one mask per box test); the same
        // `f32` values as 3-lane ones, so the same nodes pass.
        let qmin = Vec3A::from((min - self.origin).as_vec3() - Vec3::splat(s));
        let qmax = Vec3A::from((max - self.origin).as_vec3() + Vec3::splat(s));
        // The stack lives in the frame: a walk holds at most 7 pending siblings per level
        // below the root (depth is at most `MAX_DEPTH`) plus the children of the last pop.
        let mut stack = [(0u32, 0f32, Vec3A::ZERO); BOX_STACK];
        stack[0] = (0, self.root_size, Vec3A::from(self.root_min));
        let mut sp = 1;
        let mut leaves = 0;
        if let Some(top) = &self.top
            && let Some(first) = self.top_cells(top, qmin, qmax, &mut stack)
        {
            // Started from the top grid's cells: a leaf above its level can fill several of
            // them, so the triangles are always de-duplicated.
            sp = first;
            leaves = 2;
        }
        while sp > 0 {
            sp -= 1;
            let (ni, size, nmin) = stack[sp];
            let node = self.nodes[ni as usize];
            let (tmin, tmax) = node.tight_a(nmin, size);
            if (qmin.cmpgt(tmax) | qmax.cmplt(tmin)).any() {
                continue;
            }
            if node.is_internal() && (qmin.cmple(tmin) & qmax.cmpge(tmax)).all() {
                // Inside the box: every leaf below is listed, and the build lays a subtree's
                // references out contiguously (leaves in depth-first order), so they are one
                // run, from its first leaf's to its last leaf's.
                let (mut lo, mut hi) = (node, node);
                while lo.is_internal() {
                    lo = self.nodes[lo.first as usize];
                }
                while hi.is_internal() {
                    hi = self.nodes[(hi.first + hi.mask().count_ones() - 1) as usize];
                }
                leaves += 2;
                out.extend_from_slice(&self.refs[lo.first as usize..(hi.first + hi.info) as usize]);
                continue;
            }
            if node.is_internal() {
                // Push only the non-empty children on the sides of the centre planes the box
                // reaches.
                let half = size * 0.5;
                let centre = nmin + Vec3A::splat(half);
                let lo = qmin.cmple(centre).bitmask();
                let hi = qmax.cmpge(centre).bitmask();
                let mask = node.mask();
                let mut m = mask & REACHED[(lo | hi << 3) as usize] as u32;
                while m != 0 {
                    let child = m.trailing_zeros();
                    m &= m - 1;
                    let at = node.child(child);
                    stack[sp] = (at, half, nmin + CORNER_A[child as usize] * half);
                    sp += 1;
                }
            } else if node.info > 0 {
                leaves += 1;
                out.extend_from_slice(
                    &self.refs[node.first as usize..(node.first + node.info) as usize],
                );
            }
        }
        if leaves > 1 {
            // A triangle straddling leaves was listed once per leaf: keep its first listing,
            // marking each triangle with this query's stamp (no sort; triangles are numbered
            // in leaf order, so the marks a query touches sit close together).
            SEEN.with_borrow_mut(|(stamp, marks)| {
                *stamp = stamp.wrapping_add(1);
                if *stamp == 0 {
                    marks.fill(0);
                    *stamp = 1;
                }
                if marks.len() < self.tris.len() {
                    marks.resize(self.tris.len(), 0);
                }
                let mut w = start;
                for r in start..out.len() {
                    let t = out[r];
                    let mark = &mut marks[t as usize];
                    if *mark != *stamp {
                        *mark = *stamp;
                        out[w] = t;
                        w += 1;
                    }
                }
                out.truncate(w);
            });
        }
        out.len() - start
    }

    /// [`Self::get_tris`] narrowed to the triangles whose own bounds reach the box (the `f32`
    /// test of [`LocalBounds::touches`]), each with its vertices, in index order: every
    /// triangle that can touch the box, and few that cannot (a leaf's others whose bounds
    /// overlap it), for a caller that tests the list many times. `refs` is the caller's buffer
    /// for the walk. Replaces the contents of `out` and of `bounds` (each listed triangle's
    /// [`LocalTri::bounds`], in the same order) and returns how many they hold.
    pub fn get_tris_touching(
        &self,
        min: DVec3,
        max: DVec3,
        refs: &mut Vec<u32>,
        out: &mut Vec<LocalTri>,
        bounds: &mut Vec<LocalBounds>,
    ) -> usize {
        refs.clear();
        out.clear();
        bounds.clear();
        self.get_tris(min, max, refs);
        refs.sort_unstable();
        if let Some((lo, hi)) = self.local_box(min, max) {
            for &i in refs.iter() {
                let t = self.local_tri(i);
                let b = t.bounds();
                if b.touches(lo, hi) {
                    out.push(t);
                    bounds.push(b);
                }
            }
        }
        out.len()
    }

    /// Triangle `index` with its vertices in the tree's local frame.
    #[inline]
    pub fn local_tri(&self, index: u32) -> LocalTri {
        LocalTri {
            index,
            v: self.tris[index as usize].map(|i| self.verts[i as usize]),
        }
    }

    /// A listed triangle relative to `frame` (world point): the values of
    /// [`Self::triangle_relative`].
    #[inline]
    pub fn relative(&self, t: &LocalTri, frame: DVec3) -> [DVec3; 3] {
        let off = self.origin - frame;
        t.v.map(|v| off + v.as_dvec3())
    }

    /// A listed triangle's world vertices: the values of [`Self::triangle`].
    #[inline]
    pub fn world_vertices(&self, t: &LocalTri) -> [DVec3; 3] {
        t.v.map(|v| self.origin + v.as_dvec3())
    }

    /// Puts on `stack` the top grid's nodes whose cubes the local box `[qmin, qmax]` reaches,
    /// each once, and returns how many; `None` when the box covers more than `TOP_MAX_CELLS`
    /// cells or lies outside the root (the walk then starts at the root). A cell counts when
    /// the box reaches it within 1e-4 of a cell edge, beyond the rounding of the cubes' sums:
    /// the cells the walk from the root would enter, and at most a neighbour whose cube the box
    /// only touches, which its tight bounds then turn away as the walk would have.
    fn top_cells(
        &self,
        top: &TopGrid,
        qmin: Vec3A,
        qmax: Vec3A,
        stack: &mut [(u32, f32, Vec3A); BOX_STACK],
    ) -> Option<usize> {
        let root = Vec3A::from(self.root_min);
        let lo = ((qmin - root) * top.inv_cell - Vec3A::splat(1e-4)).floor();
        let hi = ((qmax - root) * top.inv_cell + Vec3A::splat(1e-4)).floor();
        let last = (top.side - 1) as f32;
        if hi.cmplt(Vec3A::ZERO).any() || lo.cmpgt(Vec3A::splat(last)).any() {
            return None;
        }
        let (lo, hi) = (
            lo.clamp(Vec3A::ZERO, Vec3A::splat(last)).as_uvec3(),
            hi.clamp(Vec3A::ZERO, Vec3A::splat(last)).as_uvec3(),
        );
        let n = (hi - lo + glam::UVec3::ONE).element_product() as usize;
        if n > TOP_MAX_CELLS {
            return None;
        }
        let mut sp = 0;
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                let row = ((z * top.side + y) * top.side) as usize;
                let mut previous = u32::MAX;
                for x in lo.x..=hi.x {
                    let c = top.cells[row + x as usize];
                    // A leaf above the grid's level fills a block of cells: once per row.
                    if c.node == u32::MAX || c.node == previous {
                        continue;
                    }
                    previous = c.node;
                    stack[sp] = (c.node, c.size, Vec3A::from(c.min));
                    sp += 1;
                }
            }
        }
        Some(sp)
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

    /// Nearest hit of `ray` on the mesh. The ray is first clipped to the root cube in `f64`; the
    /// walk then runs in `f32` ray parameters (metres from the clipped origin). Of a node's
    /// children only those on the sides of its centre planes that the ray reaches are looked at,
    /// and each one's tight box is tested before it is pushed, so missed and too-far children
    /// never reach the stack; siblings are pushed in order of entry so the nearest pops first,
    /// and a popped node entered beyond the best hit so far is skipped. Triangle tests use the
    /// exact `f64` ray.
    pub fn cast_ray(&self, ray: &Ray) -> Option<OctreeRayHit> {
        if !ray.is_valid() || self.tris.is_empty() {
            return None;
        }
        let o = ray.origin - self.origin;
        let d = ray.dir;
        // Unit direction and |d|, scaled first so neither can overflow or underflow.
        let m = d.abs().max_element();
        let ds = d / m;
        let ds_len = ds.length();
        let dn = ds / ds_len;
        let len = m * ds_len;
        // The walk runs on boxes padded by more than its accumulated f32 rounding (about 21
        // levels of 1e-7 relative to the root) and the f64 rounding of the clipped origin, so it
        // can only visit extra nodes, never skip one.
        let size = self.root_size as f64;
        let pad = 2e-4 + 1e-5 * size;
        let lo = self.root_min.as_dvec3() - DVec3::splat(pad);
        let (mut t0, mut t1) = (0.0f64, ray.max_t * len);
        for axis in 0..3 {
            let (a, b) = (lo[axis], lo[axis] + size + 2.0 * pad);
            if dn[axis] == 0.0 {
                if o[axis] < a || o[axis] > b {
                    return None;
                }
            } else {
                let inv = 1.0 / dn[axis];
                let (ta, tb) = ((a - o[axis]) * inv, (b - o[axis]) * inv);
                // Plain comparisons: every value here is finite, so no NaN handling is needed.
                let (near, far) = if ta < tb { (ta, tb) } else { (tb, ta) };
                if near > t0 {
                    t0 = near;
                }
                if far < t1 {
                    t1 = far;
                }
            }
        }
        if t0 > t1 {
            return None;
        }
        let w = (o + dn * t0).as_vec3a();
        let dn32 = dn.as_vec3a();
        let pad = (pad + 1e-15 * t0) as f32;
        // A direction component below 1e-9 moves the ray by less than the pad across the root:
        // that axis is treated as constant, with a large finite inverse so no 0 · ∞ arises.
        let recip = |c: f64| {
            if c.abs() < 1e-9 {
                1e9
            } else {
                (1.0 / c) as f32
            }
        };
        let inv = Vec4::new(recip(dn.x), recip(dn.y), recip(dn.z), 0.0);
        let pn = inv.abs() * pad;
        let neg = inv.cmplt(Vec4::ZERO).bitmask();
        let mut pf = pn;
        pf.w = (t1 - t0) as f32;
        // Ray parameters per half cube edge at the root; halved exactly per level.
        let h_root = inv * (self.root_size * 0.5);
        let mut best_t = ray.max_t;
        let mut best_tri = u32::MAX;
        // Triangles live in several leaves: remember the last few tested so as not to retest.
        let mut recent = [u32::MAX; 8];
        let mut recent_at = 0;
        let a_root = (Vec4::from((self.root_min - Vec3::from(w), 0.0))) * inv;
        let (te, tx) = enter(a_root, &self.nodes[0], h_root * (2.0 / 255.0), pn, pf)?;
        RAY_WALK.with_borrow_mut(|stack| {
            stack[0] = RayEntry {
                a: a_root,
                node: 0,
                te,
                tx,
                level: 0,
            };
            let mut sp = 1;
            while sp > 0 {
                sp -= 1;
                let e = stack[sp];
                if e.te > pf.w {
                    continue;
                }
                let node = self.nodes[e.node as usize];
                if node.is_internal() {
                    let h = h_root * f32::from_bits((127 - e.level) << 23);
                    let k = h * (1.0 / 255.0);
                    // Sides of each centre plane the padded ray reaches within [te, tx]: it is on
                    // the low side up to `tm + pn` and on the high side from `tm - pn` (mirrored for
                    // negative directions). Only children on reached sides are tested.
                    let tm = e.a + h;
                    let before = (tm + pn).cmpge(Vec4::splat(e.te)).bitmask();
                    let after = (tm - pn).cmple(Vec4::splat(e.tx)).bitmask();
                    let low = ((before & !neg) | (after & neg)) & 7;
                    let high = ((after & !neg) | (before & neg)) & 7;
                    let mask = node.mask();
                    let mut cand = mask & REACHED[(low | high << 3) as usize] as u32;
                    let start = sp;
                    while cand != 0 {
                        let c = cand.trailing_zeros();
                        cand &= cand - 1;
                        let slot = node.child(c);
                        let base = e.a + CORNER[c as usize] * h;
                        if let Some((te, tx)) = enter(base, &self.nodes[slot as usize], k, pn, pf) {
                            // Insert keeping the new siblings in decreasing order of entry.
                            let mut j = sp;
                            while j > start && stack[j - 1].te < te {
                                stack[j] = stack[j - 1];
                                j -= 1;
                            }
                            stack[j] = RayEntry {
                                a: base,
                                node: slot,
                                te,
                                tx,
                                level: e.level + 1,
                            };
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
                        let [a, b, c] = self.tris[tri as usize].map(|i| self.verts[i as usize]);
                        if surely_missed(w, dn32, a.into(), b.into(), c.into()) {
                            continue;
                        }
                        let [a, b, c] = [a, b, c].map(Vec3::as_dvec3);
                        if let Some(t) = ray_triangle(o, d, best_t, a, b, c)
                            && (t < best_t || (t == best_t && tri < best_tri))
                        {
                            best_t = t;
                            best_tri = tri;
                        }
                    }
                    if best_tri != before {
                        pf.w = pf.w.min((best_t * len - t0) as f32 * (1.0 + 1e-6) + 1e-6);
                    }
                }
            }
        });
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

thread_local! {
    /// The ray walk's stack, one per thread, so that a query neither allocates nor clears it.
    static RAY_WALK: RefCell<Vec<RayEntry>> =
        RefCell::new(vec![RayEntry::default(); RAY_STACK]);
    /// The box walk's stack (`get_tris`): (node, cube min, cube size).
    /// `get_tris`'s duplicate marks: the current query's stamp and each triangle's last stamp
    /// (sized to the largest tree this thread queried).
    static SEEN: RefCell<(u32, Vec<u32>)> = const { RefCell::new((0, Vec::new())) };
}

/// Depth of the ray walk's stack: below each of at most 20 levels at most seven siblings wait
/// (a ray lying in two split planes touches all eight padded children), plus the last eight.
const RAY_STACK: usize = 20 * 7 + 8;

/// A node waiting on the ray walk's stack: the ray parameters at its cube's minimum-corner
/// planes (`w` = 0), the interval where the ray is in its padded tight box, and its depth.
#[derive(Debug, Clone, Copy, Default)]
struct RayEntry {
    a: Vec4,
    node: u32,
    te: f32,
    tx: f32,
    level: u32,
}

/// Children on reached sides (by the ray walk and the build's classification): bit `c` of entry
/// `low | high << 3` is set when, on every axis, child `c`'s side (its bit of `c`) is reached.
const REACHED: [u8; 64] = {
    let mut t = [0u8; 64];
    let mut i = 0;
    while i < 64 {
        let (low, high) = (i & 7, i >> 3);
        let mut c = 0;
        while c < 8 {
            if (c & !high) == 0 && (!c & 7 & !low) == 0 {
                t[i] |= 1 << c;
            }
            c += 1;
        }
        i += 1;
    }
    t
};

/// Deepest level a build makes (the root is level 0).
const MAX_DEPTH: usize = 20;

/// Entries `get_tris`'s stack can need: the top grid's cells, then 7 pending siblings per
/// level, and 8 children.
const BOX_STACK: usize = TOP_MAX_CELLS + 7 * MAX_DEPTH + 8;

/// [`CORNER`] on 3 lanes.
const CORNER_A: [Vec3A; 8] = [
    Vec3A::new(0.0, 0.0, 0.0),
    Vec3A::new(1.0, 0.0, 0.0),
    Vec3A::new(0.0, 1.0, 0.0),
    Vec3A::new(1.0, 1.0, 0.0),
    Vec3A::new(0.0, 0.0, 1.0),
    Vec3A::new(1.0, 0.0, 1.0),
    Vec3A::new(0.0, 1.0, 1.0),
    Vec3A::new(1.0, 1.0, 1.0),
];

/// Offset of child `c`'s minimum corner in half cube edges.
const CORNER: [Vec4; 8] = [
    Vec4::new(0.0, 0.0, 0.0, 0.0),
    Vec4::new(1.0, 0.0, 0.0, 0.0),
    Vec4::new(0.0, 1.0, 0.0, 0.0),
    Vec4::new(1.0, 1.0, 0.0, 0.0),
    Vec4::new(0.0, 0.0, 1.0, 0.0),
    Vec4::new(1.0, 0.0, 1.0, 0.0),
    Vec4::new(0.0, 1.0, 1.0, 0.0),
    Vec4::new(1.0, 1.0, 1.0, 0.0),
];

/// The interval where the ray is in `node`'s padded tight box, or `None` if it misses it within
/// `[0, pf.w]`. `base` holds the ray parameters at the node's cube minimum-corner planes, `k`
/// those per quantisation step, `pn` / `pf` the pad in ray parameters (`pn.w` = 0, `base.w` =
/// `k.w` = 0), so lane `w` clamps the interval to `[0, pf.w]`.
#[inline(always)]
fn enter(base: Vec4, node: &Node, k: Vec4, pn: Vec4, pf: Vec4) -> Option<(f32, f32)> {
    let lo = lanes(node.qmin) * k;
    let hi = lanes(node.qmax) * k;
    let te = (base + lo.min(hi) - pn).max_element();
    let tx = (base + lo.max(hi) + pf).min_element();
    (te <= tx).then_some((te, tx))
}

/// A node's quantised bounds as four lanes (the fourth byte is 0): the bytes are read and
/// converted together.
#[inline(always)]
fn lanes(q: [u8; 4]) -> Vec4 {
    Vec4::new(q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32)
}

/// What the build reads: the triangles, their boxes and the parameters. Shared by the build's
/// tasks, which never write it.
struct Mesh<'a> {
    bounds: &'a [[Vec3; 2]],
    verts: &'a [Vec3],
    tris: &'a [[u32; 3]],
    config: OctreeConfig,
    parallel_tris: usize,
}

/// A subtree as the serial build lays it out: its root at `nodes[0]`, every internal node's
/// children contiguous from `first` (indices into `nodes`), leaves' `first` into `refs`.
struct Subtree {
    nodes: Vec<Node>,
    refs: Vec<u32>,
    max_depth: u32,
}

impl Subtree {
    /// Appends `sub` below this subtree, its root going to `slot` (already reserved): nodes and
    /// references land exactly where a serial build of `sub` in this place would put them.
    fn graft(&mut self, slot: usize, sub: Subtree) {
        let node_base = self.nodes.len() as u32;
        let ref_base = self.refs.len() as u32;
        let fix = |n: Node| Node {
            first: if n.is_internal() {
                // Below the root, a subtree's node `i` lands at `node_base + i - 1`.
                node_base + n.first - 1
            } else {
                ref_base + n.first
            },
            ..n
        };
        let mut it = sub.nodes.into_iter();
        let root = it.next().expect("a subtree has its root");
        self.nodes[slot] = fix(root);
        self.nodes.extend(it.map(fix));
        self.refs.extend_from_slice(&sub.refs);
        self.max_depth = self.max_depth.max(sub.max_depth);
    }
}

/// Nodes holding at least this many triangles build their children on the thread pool (each
/// child a subtree of its own, grafted back in child order: the layout is the serial one, bit
/// for bit, whatever the thread count). Below it a task is too short to pay for the hand-off.
const PARALLEL_TRIS: usize = 16_384;

impl Mesh<'_> {
    /// Builds the subtree of a node with cube `nmin`, `size` holding `tris`.
    fn subtree(&self, nmin: Vec3, size: f32, tris: Vec<u32>, depth: u32) -> Subtree {
        let mut out = Subtree {
            nodes: vec![EMPTY_NODE],
            refs: Vec::with_capacity(tris.len() * 4),
            max_depth: depth,
        };
        let mut pool = Vec::new();
        self.build_node(&mut out, &mut pool, 0, nmin, size, tris, depth);
        out
    }

    /// Fills `out.nodes[index]` for the node with cube `nmin`, `size` holding `tris`, appending
    /// its descendants and references. `pool` keeps emptied lists for reuse.
    #[allow(clippy::too_many_arguments)]
    fn build_node(
        &self,
        out: &mut Subtree,
        pool: &mut Vec<Vec<u32>>,
        index: usize,
        nmin: Vec3,
        size: f32,
        mut tris: Vec<u32>,
        depth: u32,
    ) {
        out.max_depth = out.max_depth.max(depth);
        let leaf = |out: &mut Subtree, pool: &mut Vec<Vec<u32>>, mut tris: Vec<u32>| {
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for &t in &tris {
                let [a, b] = self.bounds[t as usize];
                lo = lo.min(a);
                hi = hi.max(b);
            }
            let (qmin, qmax) = quantise(nmin, size, lo, hi);
            out.nodes[index] = Node {
                first: out.refs.len() as u32,
                info: tris.len() as u32,
                qmin,
                qmax,
            };
            out.refs.extend_from_slice(&tris);
            tris.clear();
            pool.push(tris);
        };
        if tris.len() <= self.config.max_tris_per_leaf
            || (size as f64) <= self.config.min_node_size
            || depth >= MAX_DEPTH as u32
        {
            return leaf(out, pool, tris);
        }
        let parallel = tris.len() >= self.parallel_tris;
        let half = size * 0.5;
        let lists = if tris.len() >= self.parallel_tris.saturating_mul(4) {
            self.split_parallel(nmin, size, &tris)
        } else {
            self.split(nmin, size, &tris, pool)
        };
        // When every triangle spans the node (its bounds cover the cube on two axes, as a
        // floor's or a wall's do) and every child would hold all of them, the split gains
        // nothing: splitting again only repeats the same list in ever smaller leaves, down to
        // the minimum size, and a box query then walks those leaves to collect the same
        // triangles many times. Such a node stays a leaf, over the limit. Triangles that only
        // meet in the node (the hub of a fan) do not span it, and the split goes on.
        let far = nmin + Vec3::splat(size);
        let spans = |&t: &u32| {
            let [a, b] = self.bounds[t as usize];
            (a.cmple(nmin) & b.cmpge(far)).bitmask().count_ones() >= 2
        };
        if lists.iter().all(|l| l.is_empty() || l.len() == tris.len()) && tris.iter().all(spans) {
            pool.extend(lists.into_iter().map(|mut l| {
                l.clear();
                l
            }));
            return leaf(out, pool, tris);
        }
        tris.clear();
        pool.push(tris);
        let mut mask = 0u32;
        for (c, l) in lists.iter().enumerate() {
            if !l.is_empty() {
                mask |= 1 << c;
            }
        }
        let first = out.nodes.len() as u32;
        out.nodes
            .resize(out.nodes.len() + mask.count_ones() as usize, EMPTY_NODE);
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        let mut note = |node: Node, cmin: Vec3| {
            let (a, b) = node.tight(cmin, half);
            lo = lo.min(a);
            hi = hi.max(b);
        };
        if parallel {
            use rayon::prelude::*;
            let children: Vec<(Vec3, Subtree)> = lists
                .into_par_iter()
                .enumerate()
                .filter(|(_, list)| !list.is_empty())
                .map(|(c, list)| {
                    let cmin = child_min(nmin, half, c as u32);
                    (cmin, self.subtree(cmin, half, list, depth + 1))
                })
                .collect();
            for (slot, (cmin, sub)) in (first as usize..).zip(children) {
                out.graft(slot, sub);
                note(out.nodes[slot], cmin);
            }
        } else {
            let mut slot = first as usize;
            for (c, list) in lists.into_iter().enumerate() {
                if list.is_empty() {
                    pool.push(list);
                    continue;
                }
                let cmin = child_min(nmin, half, c as u32);
                self.build_node(out, pool, slot, cmin, half, list, depth + 1);
                note(out.nodes[slot], cmin);
                slot += 1;
            }
        }
        let (qmin, qmax) = quantise(nmin, size, lo, hi);
        out.nodes[index] = Node {
            first,
            info: INTERNAL | mask,
            qmin,
            qmax,
        };
    }

    /// `split` on the thread pool, in chunks whose lists are joined in chunk order, so each list
    /// is the one `split` gives.
    fn split_parallel(&self, nmin: Vec3, size: f32, tris: &[u32]) -> [Vec<u32>; 8] {
        use rayon::prelude::*;
        let parts: Vec<[Vec<u32>; 8]> = tris
            .par_chunks(self.parallel_tris)
            .map(|chunk| self.split(nmin, size, chunk, &mut Vec::new()))
            .collect();
        std::array::from_fn(|c| {
            let mut list = Vec::with_capacity(parts.iter().map(|p| p[c].len()).sum());
            for part in &parts {
                list.extend_from_slice(&part[c]);
            }
            list
        })
    }

    /// The triangles of each child of the node with cube `nmin`, `size`: every one overlapping
    /// the child's closed box (grown by the slack), in the parent's order.
    fn split(
        &self,
        nmin: Vec3,
        size: f32,
        tris: &[u32],
        pool: &mut Vec<Vec<u32>>,
    ) -> [Vec<u32>; 8] {
        let half = size * 0.5;
        let centre = nmin + Vec3::splat(half);
        let s = slack(size);
        let mut lists: [Vec<u32>; 8] = std::array::from_fn(|_| pool.pop().unwrap_or_default());
        let hh = Vec3::splat(half * 0.5);
        for &t in tris {
            let [bmin, bmax] = self.bounds[t as usize];
            let lo = (bmin - Vec3::splat(s)).cmplt(centre).bitmask();
            let hi = (bmax + Vec3::splat(s)).cmpge(centre).bitmask();
            let mut reached = REACHED[(lo | hi << 3) as usize] as u32;
            // Exactly one side on every axis: the triangle is inside a single child. Straddling a
            // single split plane while lying inside this node, it has points on both sides of
            // the plane within the node, so it touches both children: no SAT needed either.
            let straddles = (lo & hi).count_ones();
            if straddles == 0
                || (straddles == 1
                    && bmin.cmpge(nmin).all()
                    && bmax.cmple(nmin + Vec3::splat(size)).all())
            {
                while reached != 0 {
                    lists[reached.trailing_zeros() as usize].push(t);
                    reached &= reached - 1;
                }
                continue;
            }
            let [a, b, c] = self.tris[t as usize].map(|i| self.verts[i as usize]);
            while reached != 0 {
                let child = reached.trailing_zeros();
                reached &= reached - 1;
                let cmin = child_min(nmin, half, child);
                if tri_box_overlap(a, b, c, cmin + hh, half * 0.5 + s) {
                    lists[child as usize].push(t);
                }
            }
        }
        lists
    }
}

const EMPTY_NODE: Node = Node {
    first: 0,
    info: 0,
    qmin: [0; 4],
    qmax: [0; 4],
};

/// Quantises `[lo, hi]` (clipped to the cube) to 1/255 steps of the cube, rounding outward and
/// padding by one step so that `f32` decoding can never shrink the box.
fn quantise(min: Vec3, size: f32, lo: Vec3, hi: Vec3) -> ([u8; 4], [u8; 4]) {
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
        [q(a.x, false), q(a.y, false), q(a.z, false), 0],
        [q(b.x, true), q(b.y, true), q(b.z, true), 0],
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

    /// Every triangle of every leaf whose tight box overlaps the local box (`get_tris`'s
    /// definition), by visiting every node: no side pruning, no whole-subtree runs.
    fn leaf_tris_by_full_walk(tree: &PhysicsOctree, qmin: Vec3, qmax: Vec3) -> Vec<u32> {
        let mut out = Vec::new();
        let mut stack = vec![(0u32, tree.root_min, tree.root_size)];
        while let Some((ni, nmin, size)) = stack.pop() {
            let node = tree.nodes[ni as usize];
            let (tmin, tmax) = node.tight(nmin, size);
            if qmin.cmpgt(tmax).any() || qmax.cmplt(tmin).any() {
                continue;
            }
            if node.is_internal() {
                let mut m = node.mask();
                while m != 0 {
                    let c = m.trailing_zeros();
                    m &= m - 1;
                    stack.push((node.child(c), child_min(nmin, size * 0.5, c), size * 0.5));
                }
            } else {
                out.extend_from_slice(
                    &tree.refs[node.first as usize..(node.first + node.info) as usize],
                );
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    /// `get_tris` of the world box `[lo, hi]` (box `k` of a test), checked: each triangle
    /// once, and the set the full walk gives. Returns the list and the local box.
    fn lists_as_the_full_walk(
        tree: &PhysicsOctree,
        lo: DVec3,
        hi: DVec3,
        k: usize,
    ) -> (Vec<u32>, (Vec3, Vec3)) {
        let mut got = Vec::new();
        let n = tree.get_tris(lo, hi, &mut got);
        assert_eq!(n, got.len());
        let mut sorted = got.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), got.len(), "box {k}: each triangle once");
        let s = slack((hi - lo).max_element() as f32);
        let qmin = (lo - tree.origin).as_vec3() - Vec3::splat(s);
        let qmax = (hi - tree.origin).as_vec3() + Vec3::splat(s);
        assert_eq!(sorted, leaf_tris_by_full_walk(tree, qmin, qmax), "box {k}");
        (got, (qmin, qmax))
    }

    #[test]
    fn get_tris_lists_exactly_the_overlapping_leaves() {
        // Boxes from a point to the whole mesh: the larger ones take whole subtrees as runs.
        let (p, i) = grid(40, 0.5);
        let tree = PhysicsOctree::build(&p, &i, OctreeConfig::default()).unwrap();
        let mut runs = 0;
        for (k, (lo, hi)) in [
            (DVec3::new(3.1, -2.0, 4.2), DVec3::new(3.2, 2.0, 4.3)),
            (DVec3::new(1.0, -2.0, 1.0), DVec3::new(6.0, 2.0, 3.5)),
            (DVec3::new(-1.0, -2.0, -1.0), DVec3::new(12.0, 0.2, 21.0)),
            (DVec3::new(-5.0, -5.0, -5.0), DVec3::new(30.0, 5.0, 30.0)),
            (DVec3::new(9.9, 0.0, 0.0), DVec3::new(10.1, 0.1, 20.0)),
        ]
        .into_iter()
        .enumerate()
        {
            let (got, _) = lists_as_the_full_walk(&tree, lo, hi, k);
            runs += (got.len() > 200) as usize;
        }
        assert!(runs >= 2, "the large boxes cover whole subtrees");
    }

    #[test]
    fn queries_from_the_top_grid_list_what_the_walk_from_the_root_does() {
        // A 120 m terrain: a level-4 grid of 7.5 m cells. Boxes of every size from 1 cm to
        // 40 m, some with faces exactly on cell edges (where the walk from the root takes
        // both sides), some beyond the mesh.
        let (p, i) = crate::physics::terrain::procedural_terrain(120, 1.0, [0.0, 0.0], 3);
        let tree = PhysicsOctree::build(&p, &i, OctreeConfig::default()).unwrap();
        let top = tree.top.as_ref().expect("a top grid");
        assert_eq!(top.level, 4);
        let cell = (tree.root_size / top.side as f32) as f64;
        let corner = tree.origin + tree.root_min.as_dvec3();
        let mut rng = crate::rng::SimRng::new(7);
        let (mut from_top, mut listed) = (0, 0);
        for k in 0..3000 {
            let size = DVec3::new(
                0.01 + 40.0 * rng.f64().powi(3),
                0.01 + 10.0 * rng.f64().powi(3),
                0.01 + 40.0 * rng.f64().powi(3),
            );
            let mut lo = DVec3::new(
                (rng.f64() - 0.55) * 140.0,
                (rng.f64() - 0.5) * 12.0,
                (rng.f64() - 0.55) * 140.0,
            );
            if k % 3 == 0 {
                // Snap the low corner onto a cell edge.
                lo = corner + ((lo - corner) / cell).round() * cell;
            }
            let hi = if k % 5 == 0 {
                // And the high corner onto another.
                corner
                    + ((lo + size - corner) / cell)
                        .round()
                        .max((lo - corner) / cell)
                        * cell
            } else {
                lo + size
            };
            let (got, (qmin, qmax)) = lists_as_the_full_walk(&tree, lo, hi, k);
            let mut stack = [(0u32, 0f32, Vec3A::ZERO); BOX_STACK];
            from_top += tree
                .top_cells(top, Vec3A::from(qmin), Vec3A::from(qmax), &mut stack)
                .is_some() as usize;
            listed += got.len();
        }
        assert!(
            from_top > 2000,
            "{from_top} of 3000 boxes started from the grid"
        );
        assert!(listed > 30_000, "{listed} triangles listed");
    }

    #[test]
    fn nodes_spanned_by_all_their_triangles_stay_leaves_and_a_fan_still_splits() {
        // 16 large overlapping coplanar triangles: inside all of them, every node is spanned by
        // all 16 and every child would hold all 16, so such nodes stay leaves over the limit
        // instead of splitting down to the minimum node size (only along the triangles' edges
        // does the split go on). Without the rule this mesh took 60 458 leaves and 953 524
        // references (5.1 MB for 16 triangles).
        let mut p = Vec::new();
        let mut i = Vec::new();
        for k in 0..16u32 {
            let d = k as f32 * 0.1;
            p.extend([
                [-10.0 - d, 0.0, -10.0],
                [30.0 + d, 0.0, -10.0 - d],
                [-10.0, 0.0, 30.0 + d],
            ]);
            i.push([3 * k, 3 * k + 1, 3 * k + 2]);
        }
        let tree = PhysicsOctree::build(&p, &i, OctreeConfig::default()).unwrap();
        let stats = tree.stats();
        assert!(
            stats.leaves < 6_000 && stats.references < 80_000,
            "{stats:?}"
        );
        let mut out = Vec::new();
        tree.get_tris(
            DVec3::new(0.0, -1.0, 0.0),
            DVec3::new(1.0, 1.0, 1.0),
            &mut out,
        );
        assert_eq!(out.len(), 16);
        // A fan of 64 thin triangles round a hub: the child at the hub holds them all, the
        // others fewer, so the split goes on and a query at the rim sees a few.
        let (mut p, mut i) = (vec![[0.0f32, 0.0, 0.0]], Vec::new());
        for k in 0..64u32 {
            let a = k as f32 / 64.0 * std::f32::consts::TAU;
            p.push([20.0 * a.cos(), 0.0, 20.0 * a.sin()]);
            i.push([0, 1 + k, 1 + (k + 1) % 64]);
        }
        let tree = PhysicsOctree::build(&p, &i, OctreeConfig::default()).unwrap();
        assert!(tree.stats().leaves > 8, "{:?}", tree.stats());
        out.clear();
        tree.get_tris(
            DVec3::new(19.0, -0.5, -0.5),
            DVec3::new(20.0, 0.5, 0.5),
            &mut out,
        );
        assert!(
            !out.is_empty() && out.len() < 32,
            "{} at the rim",
            out.len()
        );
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
    fn the_parallel_build_lays_the_tree_out_as_the_serial_one() {
        // A bumpy grid, so that triangles straddle split planes at every level.
        let (mut pos, idx) = grid(160, 0.37);
        for (i, p) in pos.iter_mut().enumerate() {
            p[1] = ((i * 7919) % 97) as f32 * 0.004 + (p[0] * 0.3).sin();
        }
        let config = OctreeConfig::default();
        let serial = PhysicsOctree::build_split(&pos, &idx, config, usize::MAX).unwrap();
        for (threads, split) in [(1, 64), (2, 64), (3, 1_000), (8, 64)] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let t = pool.install(|| PhysicsOctree::build_split(&pos, &idx, config, split).unwrap());
            assert!(
                t.stats().max_depth > 3,
                "the tree is deep enough to split in parallel"
            );
            assert_eq!(t.nodes, serial.nodes, "{threads} threads, split at {split}");
            assert_eq!(t.refs, serial.refs, "{threads} threads, split at {split}");
            assert_eq!(t.verts, serial.verts);
            assert_eq!(t.tris, serial.tris);
            assert_eq!(t.max_depth, serial.max_depth);
        }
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
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), out.len(), "no triangle twice");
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
