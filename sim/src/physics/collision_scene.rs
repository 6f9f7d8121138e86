//! What a moving ellipsoid can collide with in one query: the static world octree, moving world
//! meshes (movers such as the elevator) and other bodies.
//!
//! Owns `CollisionScene::sweep`, the single entry point the character controller, projectiles and
//! movers use, and the entity narrowphase: ellipsoid vs box (the box's 12 triangles, exact) and
//! ellipsoid vs ellipsoid (the moving centre against the ellipsoid with summed radii: exact along
//! the axes, slightly permissive on diagonals). No allocation per query beyond `scratch`.

use glam::DVec3;

use super::octree::{LocalBounds, LocalTri, PhysicsOctree};
use super::sweep_ellipsoid::{
    EllipsoidHit, sweep_ellipsoid_triangles, sweep_ellipsoid_triangles_with_gaps, world_normal,
};
use super::sweep_sphere_triangle::Feature;
use super::triangle::Triangle;
use super::volumes::Aabb;

/// What a contact was made with.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub enum Obstacle {
    /// A static triangle of the world octree.
    World(u32),
    /// A moving world mesh, by its id.
    Mover(u32),
    /// Another body, by its id.
    Body(u32),
}

impl Obstacle {
    /// As `OwnState` names what a player stands on.
    pub fn contact(self) -> engine_protocol::messages::GroundContact {
        use engine_protocol::messages::GroundContact;
        match self {
            Obstacle::World(i) => GroundContact::World(i),
            Obstacle::Mover(i) => GroundContact::Mover(i),
            Obstacle::Body(i) => GroundContact::Body(i),
        }
    }

    /// From `OwnState`.
    pub fn from_contact(c: engine_protocol::messages::GroundContact) -> Self {
        use engine_protocol::messages::GroundContact;
        match c {
            GroundContact::World(i) => Obstacle::World(i),
            GroundContact::Mover(i) => Obstacle::Mover(i),
            GroundContact::Body(i) => Obstacle::Body(i),
        }
    }
}

/// A contact from `CollisionScene::sweep`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    pub hit: EllipsoidHit,
    pub obstacle: Obstacle,
}

/// A moving world mesh: model-space triangles placed by a translation.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MoverShape {
    pub id: u32,
    pub tris: Vec<Triangle>,
    /// Model-space bounds of `tris`.
    pub bounds: Aabb,
    /// Current world translation.
    pub offset: DVec3,
    /// Velocity the logic wants this tick (m/s); the physics update applies it.
    pub velocity: DVec3,
}

impl MoverShape {
    pub fn new(id: u32, tris: Vec<Triangle>, offset: DVec3) -> Self {
        let (lo, hi) = tris.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), t| (lo.min(t.min()), hi.max(t.max())),
        );
        Self {
            id,
            tris,
            bounds: Aabb::new(lo, hi),
            offset,
            velocity: DVec3::ZERO,
        }
    }

    /// An axis-aligned box mover (e.g. a platform) with the given model bounds.
    pub fn from_box(id: u32, min: DVec3, max: DVec3, offset: DVec3) -> Self {
        Self::new(id, box_triangles(min, max).to_vec(), offset)
    }

    pub fn world_bounds(&self) -> Aabb {
        Aabb::new(self.bounds.min + self.offset, self.bounds.max + self.offset)
    }
}

/// The shape of a body as an obstacle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum BodyShape {
    Ellipsoid { radii: DVec3 },
    Box { half_extents: DVec3 },
}

impl BodyShape {
    pub fn half_extents(&self) -> DVec3 {
        match *self {
            BodyShape::Ellipsoid { radii } => radii,
            BodyShape::Box { half_extents } => half_extents,
        }
    }

    /// Bounding sphere radius (for the sphere–sphere broadphase).
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            BodyShape::Ellipsoid { radii } => radii.max_element(),
            BodyShape::Box { half_extents } => half_extents.length(),
        }
    }
}

/// Another body that can block a sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyObstacle {
    pub id: u32,
    pub shape: BodyShape,
    pub centre: DVec3,
}

/// The 12 outward-facing triangles of an axis-aligned box.
pub fn box_triangles(min: DVec3, max: DVec3) -> [Triangle; 12] {
    let c = |x: bool, y: bool, z: bool| {
        DVec3::new(
            if x { max.x } else { min.x },
            if y { max.y } else { min.y },
            if z { max.z } else { min.z },
        )
    };
    let q = |a: DVec3, b: DVec3, cc: DVec3, d: DVec3| {
        [Triangle::new(a, b, cc), Triangle::new(a, cc, d)]
    };
    let faces = [
        q(
            c(true, false, false),
            c(true, true, false),
            c(true, true, true),
            c(true, false, true),
        ),
        q(
            c(false, false, false),
            c(false, false, true),
            c(false, true, true),
            c(false, true, false),
        ),
        q(
            c(false, true, false),
            c(false, true, true),
            c(true, true, true),
            c(true, true, false),
        ),
        q(
            c(false, false, false),
            c(true, false, false),
            c(true, false, true),
            c(false, false, true),
        ),
        q(
            c(false, false, true),
            c(true, false, true),
            c(true, true, true),
            c(false, true, true),
        ),
        q(
            c(false, false, false),
            c(false, true, false),
            c(true, true, false),
            c(true, false, false),
        ),
    ];
    let mut out = [faces[0][0]; 12];
    for (i, f) in faces.iter().enumerate() {
        out[2 * i] = f[0];
        out[2 * i + 1] = f[1];
    }
    out
}

/// Everything one sweep can hit. Cheap to build per query: it only borrows.
#[derive(Debug, Clone, Copy)]
pub struct CollisionScene<'a> {
    pub world: &'a PhysicsOctree,
    pub movers: &'a [MoverShape],
    pub bodies: &'a [BodyObstacle],
    /// Body id of the mover itself, never collided with.
    pub ignore_body: Option<u32>,
    /// Mover id to ignore (a mover's own mesh, or a platform carrying this body).
    pub ignore_mover: Option<u32>,
}

/// Caller-owned scratch space so queries do not allocate.
#[derive(Debug, Default, Clone)]
pub struct QueryScratch {
    /// The world triangles whose bounds reach the last gathered box, with their vertices.
    tris: Vec<LocalTri>,
    /// Each of `tris`' bounds, in the same order.
    bounds: Vec<LocalBounds>,
    /// The octree walk's list, before `tris` keeps those whose bounds reach the box.
    refs: Vec<u32>,
    /// Box the current `tris` were gathered for by `prefetch`, if any: queries inside it reuse
    /// the list instead of walking the octree again.
    cached: Option<(DVec3, DVec3)>,
    /// The triangles around the last moves, which the next moves reuse while they stay inside
    /// (see [`MoveTris`]); a caller moving many bodies swaps each body's own in.
    pub carry: MoveTris,
    /// Depenetration's triangles: world vertices and bounds.
    pen: Vec<([DVec3; 3], DVec3, DVec3)>,
    /// A sweep's triangles with their gaps, the nearest first: (gap, place in `tris`).
    order: Vec<(f32, u32)>,
}

/// The world triangles of a box grown by [`MoveTris::MARGIN`] around a body's move, in index
/// order, kept for its next moves: a body moves a few centimetres a tick, so most moves fall
/// inside the last one's box and list their triangles from it instead of walking the octree.
/// What a move does never depends on it. A move keeps, from any list that holds every triangle
/// its box can touch, those whose bounds reach the box, in index order; such lists differ only
/// in triangles outside the box, and no query of the move is changed by those: a sweep inside
/// the box cannot reach them, and depenetration is pushed only by triangles whose closest
/// point lies inside the box its list holds. So a kept list, a fresh walk, or the list another
/// body left give the same move.
#[derive(Debug, Clone)]
pub struct MoveTris {
    /// How far beyond a move's box a new kept box reaches (metres).
    margin: f64,
    /// The tree the list belongs to ([`PhysicsOctree::build_id`]) and the box it covers.
    bounds: Option<(u64, DVec3, DVec3)>,
    /// Every triangle whose bounds reach that box, ascending, with its vertices (a move reads
    /// them in one run instead of looking each one up in the tree).
    tris: Vec<LocalTri>,
    /// Each of `tris`' bounds, in the same order (what a move's filter reads).
    tri_bounds: Vec<LocalBounds>,
}

impl Default for MoveTris {
    fn default() -> Self {
        Self::with_margin(Self::MARGIN)
    }
}

impl MoveTris {
    /// How far beyond a move's box the kept box reaches by default (metres): a body walking at
    /// 5 m/s at 60 Hz walks it again about every four ticks; a larger margin walks less often
    /// but lists more triangles to every move.
    pub const MARGIN: f64 = 0.3;

    /// Kept boxes that reach `margin` metres beyond a move's box (0: every move walks its own
    /// box). A margin that is not finite or is negative counts as 0.
    pub fn with_margin(margin: f64) -> Self {
        Self {
            margin: if margin.is_finite() {
                margin.max(0.0)
            } else {
                0.0
            },
            bounds: None,
            tris: Vec::new(),
            tri_bounds: Vec::new(),
        }
    }

    /// The kept triangles for `[lo, hi]` (inside the kept box, or a new walk of the box grown
    /// by the margin, with `refs` as the walk's buffer).
    fn covering(
        &mut self,
        world: &PhysicsOctree,
        lo: DVec3,
        hi: DVec3,
        refs: &mut Vec<u32>,
    ) -> (&[LocalTri], &[LocalBounds]) {
        let fresh = self.bounds.is_some_and(|(build, blo, bhi)| {
            build == world.build_id() && lo.cmpge(blo).all() && hi.cmple(bhi).all()
        });
        if !fresh {
            let (blo, bhi) = (
                lo - DVec3::splat(self.margin),
                hi + DVec3::splat(self.margin),
            );
            world.get_tris_touching(blo, bhi, refs, &mut self.tris, &mut self.tri_bounds);
            self.bounds = Some((world.build_id(), blo, bhi));
        }
        (&self.tris, &self.tri_bounds)
    }
}

impl QueryScratch {
    /// Gathers once the world triangles for every query inside `[lo, hi]` (one body's move), so
    /// the sweeps, the ground pass and depenetration of that move share one list: those whose
    /// bounds reach the box, in index order, taken from [`Self::carry`] (walked again only
    /// when the box leaves the kept one).
    pub fn prefetch(&mut self, world: &PhysicsOctree, lo: DVec3, hi: DVec3) {
        self.tris.clear();
        self.bounds.clear();
        self.cached = None;
        let Some((l, h)) = world.local_box(lo, hi) else {
            return;
        };
        let (kept, kept_bounds) = self.carry.covering(world, lo, hi, &mut self.refs);
        for (t, b) in kept.iter().zip(kept_bounds) {
            if b.touches(l, h) {
                self.tris.push(*t);
                self.bounds.push(*b);
            }
        }
        self.cached = Some((lo, hi));
    }

    /// Drops the prefetched triangle list (call when the body or the world changes).
    pub fn forget(&mut self) {
        self.cached = None;
    }

    /// Fills `tris` with the world triangles that can touch `[lo, hi]`, reusing the prefetched
    /// list when the box lies inside it (a triangle whose bounds miss the prefetched box misses
    /// every box inside it).
    /// Returns the box the list holds every triangle of: the prefetched one, or `[lo, hi]`.
    fn gather(&mut self, world: &PhysicsOctree, lo: DVec3, hi: DVec3) -> (DVec3, DVec3) {
        if let Some((clo, chi)) = self.cached
            && lo.cmpge(clo).all()
            && hi.cmple(chi).all()
        {
            return (clo, chi);
        }
        self.cached = None;
        world.get_tris_touching(lo, hi, &mut self.refs, &mut self.tris, &mut self.bounds);
        (lo, hi)
    }

    /// Puts `tris` in index order (with their bounds), if a list is not already.
    fn sort_by_index(&mut self) {
        if !self.tris.is_sorted_by_key(|t| t.index) {
            self.tris.sort_unstable_by_key(|t| t.index);
            self.bounds.clear();
            self.bounds.extend(self.tris.iter().map(LocalTri::bounds));
        }
    }
}

impl<'a> CollisionScene<'a> {
    pub fn world_only(world: &'a PhysicsOctree) -> Self {
        Self {
            world,
            movers: &[],
            bodies: &[],
            ignore_body: None,
            ignore_mover: None,
        }
    }

    /// Sweeps the ellipsoid (`centre`, `radii`) by `disp` and returns the earliest contact over
    /// every obstacle (embedded contacts first, deepest first). Deterministic tie-break: world
    /// triangles, then movers, then bodies, each by index.
    pub fn sweep(
        &self,
        centre: DVec3,
        radii: DVec3,
        disp: DVec3,
        scratch: &mut QueryScratch,
    ) -> Option<Contact> {
        if !(centre.is_finite() && radii.is_finite() && disp.is_finite())
            || radii.min_element() <= 0.0
        {
            return None;
        }
        let lo = centre.min(centre + disp) - radii;
        let hi = centre.max(centre + disp) + radii;
        scratch.gather(self.world, lo, hi);
        let world = self.world;
        // The prefetched list covers a whole move; an f32 test on the stored vertices drops the
        // triangles outside this sweep's box before the exact f64 sweep (which keeps its own
        // box test, so the result is the same). Each of the rest carries how far the sphere
        // must travel to reach its bounds, less more than the f32 rounding of the local frame,
        // and the nearest goes first: on a finely tessellated floor the contact under the body
        // is found at once, and each neighbour the sphere cannot reach before it is passed
        // over instead of having its face tested.
        let (order, tris, bounds) = (&mut scratch.order, &scratch.tris, &scratch.bounds);
        order.clear();
        match world.local_box(lo, hi) {
            Some((l, h)) => {
                let c = world.local_point(centre);
                let inv = (DVec3::ONE / radii).as_vec3a();
                let tol = (1e-4 + 1e-6 * c.abs().max_element()) * inv.max_element() + 1e-5;
                for (k, b) in bounds.iter().enumerate() {
                    if let Some(gap) = b.gap(l, h, c, inv) {
                        order.push((gap - tol, k as u32));
                    }
                }
            }
            None => order.extend((0..tris.len() as u32).map(|k| (f32::NEG_INFINITY, k))),
        }
        if let Some(nearest) =
            (0..order.len()).reduce(|m, i| if order[i].0 < order[m].0 { i } else { m })
        {
            order.swap(0, nearest);
        }
        let mut best = sweep_ellipsoid_triangles_with_gaps(
            radii,
            disp,
            order.iter().map(|&(gap, k)| {
                let t = &tris[k as usize];
                (f64::from(gap), t.index, world.relative(t, centre))
            }),
        )
        .map(|hit| Contact {
            hit,
            obstacle: Obstacle::World(hit.triangle),
        });

        let query = Aabb::new(lo, hi);
        for m in self.movers {
            if Some(m.id) == self.ignore_mover || !m.world_bounds().overlaps(&query) {
                continue;
            }
            let off = m.offset - centre;
            let hit = sweep_ellipsoid_triangles(
                radii,
                disp,
                m.tris
                    .iter()
                    .enumerate()
                    .map(|(i, t)| (i as u32, [t.a + off, t.b + off, t.c + off])),
            );
            if let Some(hit) = hit {
                consider(
                    &mut best,
                    Contact {
                        hit,
                        obstacle: Obstacle::Mover(m.id),
                    },
                );
            }
        }
        for b in self.bodies {
            if Some(b.id) == self.ignore_body {
                continue;
            }
            let reach = b.shape.half_extents();
            if (b.centre - reach).cmpgt(hi).any() || (b.centre + reach).cmplt(lo).any() {
                continue;
            }
            let hit = match b.shape {
                BodyShape::Box { half_extents } => {
                    let tris = box_triangles(
                        b.centre - half_extents - centre,
                        b.centre + half_extents - centre,
                    );
                    sweep_ellipsoid_triangles(
                        radii,
                        disp,
                        tris.iter()
                            .enumerate()
                            .map(|(i, t)| (i as u32, [t.a, t.b, t.c])),
                    )
                }
                BodyShape::Ellipsoid { radii: other } => {
                    sweep_ellipsoid_ellipsoid(radii, disp, b.centre - centre, other)
                }
            };
            if let Some(hit) = hit {
                consider(
                    &mut best,
                    Contact {
                        hit,
                        obstacle: Obstacle::Body(b.id),
                    },
                );
            }
        }
        best
    }

    /// Pushes the ellipsoid out of every static and mover triangle closer than `1 + skin / 2`
    /// (e-space) until it is `1 + skin` from all of them, solving every contact together
    /// (Gauss–Seidel sweeps), so that in a wedge the push from one face cannot drive the body into
    /// the other. Returns whether the centre moved.
    pub fn depenetrate(
        &self,
        centre: &mut DVec3,
        radii: DVec3,
        skin: f64,
        scratch: &mut QueryScratch,
    ) -> bool {
        let reach = radii * (1.0 + 4.0 * skin) + DVec3::splat(1e-6);
        let inv = DVec3::ONE / radii;
        let start = *centre;
        let contact = 1.0 + 0.5 * skin;
        // The static triangles come from a list that holds every triangle of a box around the
        // body (`held`). A triangle pushes only where its closest point lies inside that box,
        // so the pushes are the same from any list that holds the box (a longer one, kept from
        // earlier moves, has more triangles outside it); a push that carries the body out of
        // the box gathers again around it.
        let mut held = None;
        let near = radii * contact * (1.0 + 1e-6) + DVec3::splat(1e-9);
        for _ in 0..24 {
            let inside = |held: (DVec3, DVec3), c: DVec3| {
                (c - radii * contact).cmpge(held.0).all()
                    && (c + radii * contact).cmple(held.1).all()
            };
            let held_box = match held {
                Some(h) if inside(h, *centre) => h,
                _ => {
                    let h = scratch.gather(self.world, *centre - reach, *centre + reach);
                    // Gauss–Seidel order must not depend on how the list was gathered.
                    scratch.sort_by_index();
                    scratch.pen.clear();
                    scratch.pen.extend(scratch.tris.iter().map(|t| {
                        let [a, b, c] = self.world.world_vertices(t);
                        ([a, b, c], a.min(b).min(c), a.max(b).max(c))
                    }));
                    held = Some(h);
                    h
                }
            };
            let mut worst = 0.0f64;
            let mut beyond = false;
            let mut push = |tri: [DVec3; 3], centre: &mut DVec3, within: Option<(DVec3, DVec3)>| {
                let [a, b, c] = tri.map(|v| (v - *centre) * inv);
                let q = super::triangle::closest_point_on_triangle(DVec3::ZERO, a, b, c);
                let d = q.length();
                if d < contact && d > 1e-12 {
                    if let Some((lo, hi)) = within {
                        let at = *centre + radii * q;
                        if at.cmplt(lo).any() || at.cmpgt(hi).any() {
                            beyond = true;
                            return;
                        }
                    }
                    let need = 1.0 + skin - d;
                    *centre -= radii * (q / d) * need;
                    worst = worst.max(need);
                }
            };
            for &(tri, lo, hi) in &scratch.pen {
                // Beyond the box the ellipsoid grown to the contact distance fits in (with room
                // for rounding), a triangle is too far to push: skipped without the distance.
                if (lo - *centre).cmpgt(near).any() || (*centre - hi).cmpgt(near).any() {
                    continue;
                }
                push(tri, centre, Some(held_box));
            }
            for m in self.movers {
                if Some(m.id) == self.ignore_mover {
                    continue;
                }
                for t in &m.tris {
                    push(
                        [t.a + m.offset, t.b + m.offset, t.c + m.offset],
                        centre,
                        None,
                    );
                }
            }
            if beyond {
                // A triangle within reach lies past the box: gather again around the body.
                held = None;
            } else if worst < skin * 1e-3 {
                break;
            }
        }
        *centre != start
    }

    /// Smallest e-space distance from the ellipsoid to any static or mover triangle (1 = touching).
    /// Used by invariant checks and the soak tests.
    pub fn clearance(&self, centre: DVec3, radii: DVec3, scratch: &mut QueryScratch) -> f64 {
        scratch.gather(self.world, centre - radii * 2.0, centre + radii * 2.0);
        let inv = DVec3::ONE / radii;
        let mut best = f64::INFINITY;
        for t in &scratch.tris {
            let [a, b, c] = self.world.relative(t, centre);
            let q =
                super::triangle::closest_point_on_triangle(DVec3::ZERO, a * inv, b * inv, c * inv);
            best = best.min(q.length());
        }
        for m in self.movers {
            let off = m.offset - centre;
            for t in &m.tris {
                let q = super::triangle::closest_point_on_triangle(
                    DVec3::ZERO,
                    (t.a + off) * inv,
                    (t.b + off) * inv,
                    (t.c + off) * inv,
                );
                best = best.min(q.length());
            }
        }
        best
    }
}

fn consider(best: &mut Option<Contact>, c: Contact) {
    let better = match best {
        None => true,
        Some(b) => {
            if c.hit.embedded || b.hit.embedded {
                c.hit.embedded && (!b.hit.embedded || c.hit.depth > b.hit.depth)
            } else {
                c.hit.t < b.hit.t
            }
        }
    };
    if better {
        *best = Some(c);
    }
}

/// Moving ellipsoid (radii `ra`, centre at the origin, moving by `disp`) against a static
/// ellipsoid at `cb` with radii `rb`: the centre's ray against the ellipsoid of radii `ra + rb`.
fn sweep_ellipsoid_ellipsoid(ra: DVec3, disp: DVec3, cb: DVec3, rb: DVec3) -> Option<EllipsoidHit> {
    let sum = ra + rb;
    let o = -cb / sum;
    let d = disp / sum;
    let c = o.length_squared() - 1.0;
    let hit_at = |t: f64, embedded: bool, depth: f64| {
        let q = o + d * t; // point on (or inside) the unit sphere of summed space
        let n_sum = if q.length_squared() > 0.0 {
            q.normalize()
        } else {
            DVec3::Y
        };
        // Gradient of the summed ellipsoid at the centre's position, mapped to world.
        let normal = world_normal(n_sum, sum);
        let centre_at = disp * t;
        // Contact point on the surface of the moving ellipsoid, toward the other body.
        let point = centre_at - ra * n_sum;
        EllipsoidHit {
            t,
            point,
            normal_e: (normal * ra).normalize(),
            normal,
            feature: Feature::Face,
            embedded,
            depth,
            triangle: 0,
        }
    };
    if c < 0.0 {
        return Some(hit_at(0.0, true, 1.0 - (c + 1.0).sqrt()));
    }
    let a = d.length_squared();
    let b = o.dot(d);
    if a == 0.0 || b >= 0.0 {
        return None;
    }
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / a;
    (0.0..=1.0).contains(&t).then(|| hit_at(t, false, 0.0))
}
