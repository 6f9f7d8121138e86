//! A spatial index of the characters (players and soldiers) for the logic: who is near a point,
//! who can a ray reach. Characters live on the ground, so it is a 2D grid of columns over x/z
//! (sorted by column, rebuilt from the scene's characters before each phase that asks); gameplay
//! queries cost what is near, not the number of entities. It knows bodies, not the scene.

use engine_protocol::EntityId;
use glam::DVec3;

use super::physics_socket::Body;

/// Column width (metres).
const CELL: f64 = 8.0;

#[derive(Debug, Clone, Default)]
pub struct CharacterIndex {
    /// `(column key, character)` sorted by key.
    entries: Vec<(u64, u32)>,
    ids: Vec<EntityId>,
    spheres: Vec<(DVec3, f64)>,
    max_r: f64,
    sorter: crate::column_sort::ColumnSort,
    /// `refile`'s merge buffer.
    merged: Vec<(u64, u32)>,
}

fn column(x: f64, z: f64) -> (i64, i64) {
    ((x / CELL).floor() as i64, (z / CELL).floor() as i64)
}

/// A column's sort key: x then z, each offset by 2³¹ so that, within a column of x, the keys of
/// consecutive z are consecutive (a z range is one run of `entries`). Columns beyond ±2³¹
/// (17 million km) wrap; queries there fall back to one lookup per column.
fn key(cx: i64, cz: i64) -> u64 {
    let biased = |c: i64| c.wrapping_add(1 << 31) as u32 as u64;
    (biased(cx) << 32) | biased(cz)
}

impl CharacterIndex {
    /// Indexes every character body (`Scene::characters`) by its bounding sphere (in the
    /// column of its centre).
    pub fn rebuild<'a>(&mut self, characters: impl IntoIterator<Item = (EntityId, &'a Body)>) {
        self.rebuild_on(characters, false);
    }

    /// [`Self::rebuild`], sorting on the caller's rayon pool when `parallel` (the same index:
    /// the entries are distinct, so any correct sort orders them alike).
    pub fn rebuild_on<'a>(
        &mut self,
        characters: impl IntoIterator<Item = (EntityId, &'a Body)>,
        parallel: bool,
    ) {
        self.rebuild_spheres(
            characters.into_iter().filter_map(|(id, body)| match body {
                Body::Character { config, state } => {
                    Some((id, state.position, config.radii.max_element()))
                }
                _ => None,
            }),
            parallel,
        );
    }

    /// [`Self::rebuild_on`] from each character's id, centre and largest radius (the caller
    /// that has just moved them lists them without another pass over the scene). A centre that
    /// is not finite is left out.
    pub fn rebuild_spheres(
        &mut self,
        spheres: impl IntoIterator<Item = (EntityId, DVec3, f64)>,
        parallel: bool,
    ) {
        self.ids.clear();
        self.spheres.clear();
        self.entries.clear();
        self.max_r = 0.0;
        for (id, centre, r) in spheres {
            if centre.is_finite() {
                let (cx, cz) = column(centre.x, centre.z);
                self.entries.push((key(cx, cz), self.ids.len() as u32));
                self.ids.push(id);
                self.max_r = self.max_r.max(r);
                self.spheres.push((centre, r));
            }
        }
        self.sorter.sort(&mut self.entries, parallel);
    }

    /// Files again the characters `moved` (id, centre, largest radius; ascending ids, no
    /// repeats) where they are now, each already indexed with that radius: the index
    /// [`Self::rebuild_spheres`] would give from the same bodies, in one pass over the
    /// entries. Returns false, changing nothing, where it cannot (one not indexed, a new
    /// radius, a centre that is not finite): the caller rebuilds.
    pub fn refile(&mut self, moved: &[(EntityId, DVec3, f64)]) -> bool {
        let mut at = Vec::with_capacity(moved.len());
        for &(id, centre, r) in moved {
            let Ok(i) = self.ids.binary_search_by_key(&id.index, |x| x.index) else {
                return false;
            };
            if self.ids[i] != id || self.spheres[i].1 != r || !centre.is_finite() {
                return false;
            }
            at.push((i, centre));
        }
        // The moved entries out, filed again, sorted, and merged back in one pass.
        let mut moving = vec![false; self.ids.len()];
        let mut refiled: Vec<(u64, u32)> = at
            .iter()
            .map(|&(i, centre)| {
                self.spheres[i].0 = centre;
                moving[i] = true;
                let (cx, cz) = column(centre.x, centre.z);
                (key(cx, cz), i as u32)
            })
            .collect();
        refiled.sort_unstable();
        self.entries.retain(|e| !moving[e.1 as usize]);
        let mut merged = std::mem::take(&mut self.merged);
        merged.clear();
        merged.reserve(self.entries.len() + refiled.len());
        let (mut a, mut b) = (self.entries.iter().peekable(), refiled.iter().peekable());
        while let (Some(&&x), Some(&&y)) = (a.peek(), b.peek()) {
            if x < y {
                merged.push(x);
                a.next();
            } else {
                merged.push(y);
                b.next();
            }
        }
        merged.extend(a);
        merged.extend(b);
        self.merged = std::mem::replace(&mut self.entries, merged);
        true
    }

    fn column_entries(&self, cx: i64, cz: i64) -> &[(u64, u32)] {
        let k = key(cx, cz);
        let start = self.entries.partition_point(|e| e.0 < k);
        let end = start + self.entries[start..].partition_point(|e| e.0 == k);
        &self.entries[start..end]
    }

    /// Characters whose bounding sphere reaches within `radius` of `centre`, in column order
    /// (deterministic; sort if you need ids in order).
    pub fn within(&self, centre: DVec3, radius: f64, out: &mut Vec<EntityId>) {
        out.clear();
        self.for_each_within(centre, radius, |id, _| out.push(id));
    }

    /// Calls `f` with the id and the indexed centre of every character [`Self::within`]
    /// lists, in the same order.
    pub fn for_each_within(&self, centre: DVec3, radius: f64, mut f: impl FnMut(EntityId, DVec3)) {
        if !(centre.is_finite() && radius.is_finite()) {
            return;
        }
        let reach = radius + self.max_r;
        let (x0, z0) = column(centre.x - reach, centre.z - reach);
        let (x1, z1) = column(centre.x + reach, centre.z + reach);
        let mut take = |i: u32| {
            let (c, r) = self.spheres[i as usize];
            if c.distance_squared(centre) <= (radius + r) * (radius + r) {
                f(self.ids[i as usize], c);
            }
        };
        for cx in x0..=x1 {
            self.for_each_in_columns(cx, z0, z1, &mut take);
        }
    }

    /// Calls `f` with every entry in the columns `cz0..=cz1` of x column `cx`: one run of the
    /// sorted entries, found once, not once per column (one lookup per column where the keys
    /// wrap).
    fn for_each_in_columns(&self, cx: i64, cz0: i64, cz1: i64, f: &mut impl FnMut(u32)) {
        let (lo, hi) = (key(cx, cz0), key(cx, cz1));
        if hi < lo {
            for cz in cz0..=cz1 {
                self.column_entries(cx, cz).iter().for_each(|&(_, i)| f(i));
            }
            return;
        }
        let start = self.entries.partition_point(|e| e.0 < lo);
        for &(_, i) in self.entries[start..].iter().take_while(|e| e.0 <= hi) {
            f(i);
        }
    }

    /// Characters whose bounding sphere the segment `origin + t·dir`, `t ∈ [0, length]` (`dir`
    /// unit) passes within reach of, in id order. A body the segment reaches has its centre
    /// within the largest radius of it, so per column of x (those the segment's x/z trace
    /// covers, grown by that radius) the candidates are one run of z: the trace's z over the
    /// part of the segment inside the column's x slab, grown the same. Then an exact
    /// segment–sphere distance test.
    pub fn along_ray(&self, origin: DVec3, dir: DVec3, length: f64, out: &mut Vec<EntityId>) {
        out.clear();
        if !(origin.is_finite() && dir.is_finite() && length.is_finite()) || self.ids.is_empty() {
            return;
        }
        let end = origin + dir * length;
        // The margin covers the rounding of the slab and trace arithmetic below.
        let reach = self.max_r + 1e-3 * (1.0 + self.max_r);
        let (x_lo, x_hi) = (origin.x.min(end.x) - reach, origin.x.max(end.x) + reach);
        let (cx0, _) = column(x_lo, 0.0);
        let (cx1, _) = column(x_hi, 0.0);
        let dx = end.x - origin.x;
        let mut take = |i: u32| {
            let (c, r) = self.spheres[i as usize];
            let t = (c - origin).dot(dir).clamp(0.0, length);
            if (origin + dir * t).distance_squared(c) <= r * r {
                out.push(self.ids[i as usize]);
            }
        };
        for cx in cx0..=cx1 {
            // The part of the segment (as a fraction of it) whose x lies in this column's slab,
            // grown by the reach.
            let (s0, s1) = (cx as f64 * CELL - reach, (cx + 1) as f64 * CELL + reach);
            let (f0, f1) = if dx.abs() < 1e-12 {
                (0.0, 1.0)
            } else {
                let (a, b) = ((s0 - origin.x) / dx, (s1 - origin.x) / dx);
                (a.min(b).max(0.0), a.max(b).min(1.0))
            };
            if f0 > f1 {
                continue;
            }
            let (za, zb) = (
                origin.z + (end.z - origin.z) * f0,
                origin.z + (end.z - origin.z) * f1,
            );
            let (_, cz0) = column(0.0, za.min(zb) - reach);
            let (_, cz1) = column(0.0, za.max(zb) + reach);
            self.for_each_in_columns(cx, cz0, cz1, &mut take);
        }
        out.sort_unstable();
        out.dedup();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::character::{CharacterConfig, CharacterState};
    use crate::rng::SimRng;

    #[test]
    fn refiling_placed_bodies_gives_the_rebuilt_index() {
        let mut rng = SimRng::new(3);
        let id = |i: u32| EntityId {
            index: i * 2,
            generation: i % 3,
        };
        let mut spheres: Vec<(EntityId, DVec3, f64)> = (0..400u32)
            .map(|i| {
                let c = DVec3::new((rng.f64() - 0.5) * 70.0, 0.0, (rng.f64() - 0.5) * 70.0);
                (id(i), c, 0.5 + (i % 4) as f64 * 0.1)
            })
            .collect();
        let mut index = CharacterIndex::default();
        index.rebuild_spheres(spheres.iter().copied(), false);
        let same = |a: &CharacterIndex, b: &CharacterIndex| {
            a.entries == b.entries && a.ids == b.ids && a.spheres == b.spheres && a.max_r == b.max_r
        };
        for round in 0..20 {
            // A few bodies moved (or many), across columns or within one, ascending.
            let mut moved: Vec<(EntityId, DVec3, f64)> = Vec::new();
            for k in 0..if round % 5 == 4 { 150 } else { 5 } {
                let i = ((round * 37 + k * 91) % 400) as usize;
                let step = if k % 2 == 0 { 30.0 } else { 0.5 };
                spheres[i].1 += DVec3::new((rng.f64() - 0.5) * step, 0.0, (rng.f64() - 0.5) * step);
                moved.push(spheres[i]);
            }
            moved.sort_unstable_by_key(|m| m.0);
            moved.dedup_by_key(|m| m.0);
            assert!(index.refile(&moved), "round {round}");
            let mut rebuilt = CharacterIndex::default();
            rebuilt.rebuild_spheres(spheres.iter().copied(), false);
            assert!(same(&index, &rebuilt), "round {round}");
        }
        // Where it cannot, it says so and changes nothing: a body it does not hold (another
        // generation of a slot), a new radius, a centre that is not finite.
        let before = index.clone();
        let (i0, c0, r0) = spheres[7];
        let stranger = EntityId {
            index: i0.index,
            generation: i0.generation + 1,
        };
        for bad in [
            (stranger, c0, r0),
            (i0, c0, r0 + 1.0),
            (i0, DVec3::new(f64::NAN, 0.0, 0.0), r0),
        ] {
            assert!(!index.refile(&[(spheres[3].0, spheres[3].1, spheres[3].2), bad]));
            assert!(same(&index, &before));
        }
    }

    #[test]
    fn along_ray_finds_exactly_the_spheres_the_segment_reaches() {
        let mut rng = SimRng::new(11);
        // A crowd over a few columns and negative coordinates, one giant body (its radius
        // wider than a column) among them.
        let bodies: Vec<(EntityId, Body)> = (0..600u32)
            .map(|i| {
                let p = DVec3::new(
                    (rng.f64() - 0.5) * 90.0,
                    rng.f64() * 6.0,
                    (rng.f64() - 0.5) * 90.0,
                );
                let mut config = CharacterConfig::default();
                if i == 17 {
                    config.radii = DVec3::new(11.0, 11.0, 11.0);
                }
                let id = EntityId {
                    index: i,
                    generation: 0,
                };
                (
                    id,
                    Body::Character {
                        config,
                        state: CharacterState::new(p),
                    },
                )
            })
            .collect();
        let mut index = CharacterIndex::default();
        index.rebuild(bodies.iter().map(|(id, b)| (*id, b)));
        let mut got = Vec::new();
        let mut hits = 0;
        for k in 0..400 {
            let origin = DVec3::new(
                (rng.f64() - 0.5) * 100.0,
                rng.f64() * 6.0,
                (rng.f64() - 0.5) * 100.0,
            );
            // Axis-aligned rays too (no x or no z travel), and one of zero length.
            let dir = match k % 4 {
                0 => DVec3::X,
                1 => DVec3::NEG_Z,
                _ => DVec3::new(rng.f64() - 0.5, (rng.f64() - 0.5) * 0.2, rng.f64() - 0.5)
                    .normalize(),
            };
            let length = if k == 5 { 0.0 } else { rng.f64() * 80.0 };
            index.along_ray(origin, dir, length, &mut got);
            let want: Vec<EntityId> = bodies
                .iter()
                .filter(|(_, b)| {
                    let Body::Character { config, state } = b else {
                        return false;
                    };
                    let (c, r) = (state.position, config.radii.max_element());
                    let t = (c - origin).dot(dir).clamp(0.0, length);
                    (origin + dir * t).distance_squared(c) <= r * r
                })
                .map(|(id, _)| *id)
                .collect();
            assert_eq!(got, want, "ray {k}");
            hits += want.len();
        }
        assert!(hits > 100, "the rays do pass through the crowd ({hits})");
    }
}
