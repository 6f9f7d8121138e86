//! A spatial index of the characters (players and soldiers) for the logic: who is near a point,
//! who can a ray reach. Characters live on the ground, so it is a 2D grid of columns over x/z
//! (counting-sorted, rebuilt from the scene's characters before each phase that asks); gameplay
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
        self.ids.clear();
        self.spheres.clear();
        self.entries.clear();
        self.max_r = 0.0;
        for (id, body) in characters {
            if let Body::Character { config, state } = body
                && state.position.is_finite()
            {
                let (cx, cz) = column(state.position.x, state.position.z);
                self.entries.push((key(cx, cz), self.ids.len() as u32));
                self.ids.push(id);
                let r = config.radii.max_element();
                self.max_r = self.max_r.max(r);
                self.spheres.push((state.position, r));
            }
        }
        self.entries.sort_unstable();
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
        if !(centre.is_finite() && radius.is_finite()) {
            return;
        }
        let reach = radius + self.max_r;
        let (x0, z0) = column(centre.x - reach, centre.z - reach);
        let (x1, z1) = column(centre.x + reach, centre.z + reach);
        let mut take = |i: u32| {
            let (c, r) = self.spheres[i as usize];
            if c.distance_squared(centre) <= (radius + r) * (radius + r) {
                out.push(self.ids[i as usize]);
            }
        };
        for cx in x0..=x1 {
            let (lo, hi) = (key(cx, z0), key(cx, z1));
            if hi < lo {
                for cz in z0..=z1 {
                    self.column_entries(cx, cz)
                        .iter()
                        .for_each(|&(_, i)| take(i));
                }
                continue;
            }
            // The columns z0..=z1 of this x are one run: found once, not once per column.
            let start = self.entries.partition_point(|e| e.0 < lo);
            for &(_, i) in self.entries[start..].iter().take_while(|e| e.0 <= hi) {
                take(i);
            }
        }
    }

    /// Characters whose bounding sphere the segment `origin + t·dir`, `t ∈ [0, length]` (`dir`
    /// unit) passes within reach of, in id order: the columns along the segment's x/z trace
    /// (grown by one column for the body radius), then an exact segment–sphere distance test.
    pub fn along_ray(&self, origin: DVec3, dir: DVec3, length: f64, out: &mut Vec<EntityId>) {
        out.clear();
        if !(origin.is_finite() && dir.is_finite() && length.is_finite()) || self.ids.is_empty() {
            return;
        }
        let end = origin + dir * length;
        let steps = ((DVec3::new(end.x - origin.x, 0.0, end.z - origin.z).length() / (CELL * 0.5))
            .ceil() as usize)
            .max(1);
        let mut last = (i64::MIN, i64::MIN);
        let mut cols: Vec<(i64, i64)> = Vec::with_capacity(steps * 9);
        for k in 0..=steps {
            let p = origin + (end - origin) * (k as f64 / steps as f64);
            let c = column(p.x, p.z);
            if c == last {
                continue;
            }
            last = c;
            for dx in -1..=1 {
                for dz in -1..=1 {
                    cols.push((c.0 + dx, c.1 + dz));
                }
            }
        }
        cols.sort_unstable();
        cols.dedup();
        for (cx, cz) in cols {
            for &(_, i) in self.column_entries(cx, cz) {
                let (c, r) = self.spheres[i as usize];
                let t = (c - origin).dot(dir).clamp(0.0, length);
                if (origin + dir * t).distance_squared(c) <= r * r {
                    out.push(self.ids[i as usize]);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}
