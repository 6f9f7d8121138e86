//! Entity broadphase: a uniform hash grid over bounding spheres, rebuilt every step.
//!
//! Owns `Broadphase` (counting-sort build, overlapping pairs, sphere queries). Each sphere is
//! inserted into every cell its bounding box touches (at most 8, since cells are at least twice
//! the largest radius), so overlapping spheres always share a cell and finding pairs needs no
//! neighbour lookups. A pair is reported only by the cell holding the low corner of the two boxes'
//! intersection, so it is found once. Output is sorted: hash collisions and insertion order never
//! leak into results. Cost is linear in the number of spheres.

use glam::DVec3;

/// A cell coordinate packed into 63 bits (21 per axis, offset so negatives fit).
type CellKey = u64;

const OFF: i64 = 1 << 20;
const NONE: CellKey = u64::MAX;

fn pack(x: i64, y: i64, z: i64) -> CellKey {
    let c = |v: i64| ((v + OFF).clamp(0, (1 << 21) - 1)) as u64;
    c(x) | (c(y) << 21) | (c(z) << 42)
}

/// `floor` as an integer without a libm call (baseline x86-64 has no SSE4.1 `roundsd`). Values are
/// clamped to the key range first, so the conversion cannot saturate oddly.
#[inline]
fn floor_i(x: f64) -> i64 {
    let x = x.clamp(-(OFF as f64), OFF as f64);
    let t = x as i64;
    t - ((x < t as f64) as i64)
}

/// Mixes every bit of the key into the low ones the bucket mask keeps (the splitmix64
/// finaliser). A single multiply left the low bits blind to the high ones: cells differing
/// only in z, 42 bits up, shared a few buckets (a crowded arena's largest held 92 entries).
fn hash(k: CellKey) -> usize {
    let mut h = k;
    h ^= h >> 30;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    (h ^ (h >> 31)) as usize
}

/// The cell of the low corner of two boxes' intersection, from the cells of their low corners:
/// per axis the greater one (`floor` and the scaling are monotonic, so this is the cell of the
/// greater coordinate).
fn corner_cell(p: CellKey, q: CellKey) -> CellKey {
    const AXIS: u64 = (1 << 21) - 1;
    let axis = |shift: u32| ((p >> shift) & AXIS).max((q >> shift) & AXIS) << shift;
    axis(0) | axis(21) | axis(42)
}

#[derive(Debug, Clone, Default)]
pub struct Broadphase {
    inv_cell: f64,
    mask: usize,
    /// `starts[b]..starts[b + 1]` indexes `entries` for bucket `b`.
    starts: Vec<u32>,
    fill: Vec<u32>,
    /// `(cell, sphere)` pairs grouped by bucket.
    entries: Vec<(CellKey, u32)>,
    spheres: Vec<(DVec3, f64)>,
    /// Each sphere's low corner cell (`NONE` for a non-finite sphere).
    low: Vec<CellKey>,
}

impl Broadphase {
    pub fn new() -> Self {
        Self::default()
    }

    fn cell_range(&self, c: DVec3, r: f64) -> ([i64; 3], [i64; 3]) {
        let lo = (c - DVec3::splat(r)) * self.inv_cell;
        let hi = (c + DVec3::splat(r)) * self.inv_cell;
        (
            [floor_i(lo.x), floor_i(lo.y), floor_i(lo.z)],
            [floor_i(hi.x), floor_i(hi.y), floor_i(hi.z)],
        )
    }

    fn for_each_cell(lo: [i64; 3], hi: [i64; 3], mut f: impl FnMut(CellKey)) {
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    f(pack(x, y, z));
                }
            }
        }
    }

    /// Rebuilds the grid over `spheres` (centre, radius). Non-finite spheres are left out.
    /// `cell` is the cell size in metres (raised to twice the largest radius if smaller): large
    /// cells suit sparse scenes (fewer cells per sphere), small ones dense crowds (fewer spheres
    /// per cell).
    pub fn build(&mut self, spheres: &[(DVec3, f64)], cell: f64) {
        self.spheres.clear();
        self.spheres.extend_from_slice(spheres);
        let finite = |c: &DVec3, r: &f64| c.is_finite() && r.is_finite() && *r >= 0.0;
        let max_r = spheres
            .iter()
            .filter(|(c, r)| finite(c, r))
            .map(|s| s.1)
            .fold(0.0f64, f64::max);
        self.inv_cell = 1.0 / (2.0 * max_r).max(cell).max(1e-3);
        self.entries.clear();
        self.low.clear();
        for (i, (c, r)) in spheres.iter().enumerate() {
            if !finite(c, r) {
                self.low.push(NONE);
                continue;
            }
            let (lo, hi) = self.cell_range(*c, *r);
            self.low.push(pack(lo[0], lo[1], lo[2]));
            Self::for_each_cell(lo, hi, |k| self.entries.push((k, i as u32)));
        }
        let buckets = self.entries.len().next_power_of_two().max(16);
        self.mask = buckets - 1;
        self.starts.clear();
        self.starts.resize(buckets + 1, 0);
        for &(k, _) in &self.entries {
            self.starts[(hash(k) & self.mask) + 1] += 1;
        }
        for b in 0..buckets {
            self.starts[b + 1] += self.starts[b];
        }
        self.fill.clear();
        self.fill.extend_from_slice(&self.starts[..buckets]);
        let unsorted = std::mem::take(&mut self.entries);
        self.entries.resize(unsorted.len(), (NONE, 0));
        for e in &unsorted {
            let b = hash(e.0) & self.mask;
            self.entries[self.fill[b] as usize] = *e;
            self.fill[b] += 1;
        }
    }

    /// Every pair `(i, j)`, `i < j`, of overlapping spheres, sorted.
    pub fn pairs(&self, out: &mut Vec<(u32, u32)>) {
        out.clear();
        for b in 0..self.mask + 1 {
            let bucket = &self.entries[self.starts[b] as usize..self.starts[b + 1] as usize];
            for (n, &(ka, a)) in bucket.iter().enumerate() {
                let la = self.low[a as usize];
                for &(kb, bb) in &bucket[n + 1..] {
                    // Only the cell holding the low corner of the boxes' intersection reports
                    // the pair, so it is tested once, not in every cell the two share.
                    if ka != kb || corner_cell(la, self.low[bb as usize]) != ka {
                        continue;
                    }
                    let ((ca, ra), (cb, rb)) =
                        (self.spheres[a as usize], self.spheres[bb as usize]);
                    if ca.distance_squared(cb) <= (ra + rb) * (ra + rb) {
                        out.push((a.min(bb), a.max(bb)));
                    }
                }
            }
        }
        out.sort_unstable();
    }

    /// Every sphere overlapping the query sphere, ascending.
    pub fn query_sphere(&self, centre: DVec3, radius: f64, out: &mut Vec<u32>) {
        out.clear();
        if !(centre.is_finite() && radius.is_finite()) || self.spheres.is_empty() {
            return;
        }
        let (lo, hi) = self.cell_range(centre, radius);
        Self::for_each_cell(lo, hi, |k| {
            let b = hash(k) & self.mask;
            for &(kk, j) in &self.entries[self.starts[b] as usize..self.starts[b + 1] as usize] {
                if kk != k {
                    continue;
                }
                let (cj, rj) = self.spheres[j as usize];
                if centre.distance_squared(cj) <= (radius + rj) * (radius + rj) {
                    out.push(j);
                }
            }
        });
        out.sort_unstable();
        out.dedup();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn pairs_match_brute_force() {
        let mut seed = 7;
        let spheres: Vec<(DVec3, f64)> = (0..600)
            .map(|_| {
                let c = DVec3::new(lcg(&mut seed), lcg(&mut seed), lcg(&mut seed)) * 40.0 - 20.0;
                (c, 0.3 + lcg(&mut seed))
            })
            .collect();
        let mut bp = Broadphase::new();
        bp.build(&spheres, 1.0);
        let mut got = Vec::new();
        bp.pairs(&mut got);
        let mut want = Vec::new();
        for i in 0..spheres.len() {
            for j in i + 1..spheres.len() {
                let (a, ra) = spheres[i];
                let (b, rb) = spheres[j];
                if a.distance_squared(b) <= (ra + rb) * (ra + rb) {
                    want.push((i as u32, j as u32));
                }
            }
        }
        assert!(!want.is_empty());
        assert_eq!(got, want);
        let mut q = Vec::new();
        bp.query_sphere(DVec3::ZERO, 5.0, &mut q);
        let brute: Vec<u32> = (0..spheres.len() as u32)
            .filter(|&i| spheres[i as usize].0.length() <= 5.0 + spheres[i as usize].1)
            .collect();
        assert_eq!(q, brute);
    }

    #[test]
    fn non_finite_spheres_are_left_out() {
        let mut bp = Broadphase::new();
        bp.build(
            &[
                (DVec3::ZERO, 1.0),
                (DVec3::splat(f64::NAN), 1.0),
                (DVec3::X, 1.0),
            ],
            1.0,
        );
        let mut pairs = Vec::new();
        bp.pairs(&mut pairs);
        assert_eq!(pairs, vec![(0, 2)]);
    }
}
