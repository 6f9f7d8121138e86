//! Sorting the `(column key, item)` entries of the 2D column grids (the character index, the
//! entity broadphase, the spawn search's occupancy grid), rebuilt every tick.
//!
//! Owns `ColumnSort`. A key is a column's x in its high 32 bits and its z in its low 32 bits, and
//! the items were filed in ascending order, so the sorted list is the entries in key order and,
//! within a key, in filing order. Where the columns in use span a rectangle of few columns for
//! the number of entries (a crowd on a map), a counting sort over that rectangle gives it in two
//! passes; elsewhere (a few bodies spread over a huge map) a comparison sort does. Both give
//! the same list, so the result never depends on which ran.

/// Columns in the rectangle per entry, at most, for the counting sort (beyond it the count
/// array would cost more than the comparisons it saves: a column costs a few instructions
/// to count and sum, an entry's comparisons a few hundred).
const COLUMNS_PER_ENTRY: u64 = 16;

/// Columns the counting sort may always use, however few the entries.
const MIN_COLUMNS: u64 = 4096;

/// Kept buffers for [`ColumnSort::sort`]: the counts and the sorted copy.
#[derive(Debug, Clone, Default)]
pub struct ColumnSort {
    counts: Vec<u32>,
    sorted: Vec<(u64, u32)>,
}

impl ColumnSort {
    /// Sorts `entries` as `sort_unstable` would, given that no two are equal and that items
    /// were filed in ascending order (so that, within a key, the list is already in order).
    /// `parallel` lets the comparison sort run on the caller's rayon pool. Returns whether
    /// the counting sort ran.
    pub fn sort(&mut self, entries: &mut Vec<(u64, u32)>, parallel: bool) -> bool {
        let n = entries.len() as u64;
        let (mut x0, mut x1, mut z0, mut z1) = (u32::MAX, 0u32, u32::MAX, 0u32);
        for &(k, _) in entries.iter() {
            let (x, z) = ((k >> 32) as u32, k as u32);
            (x0, x1, z0, z1) = (x0.min(x), x1.max(x), z0.min(z), z1.max(z));
        }
        let filed_in_order = entries.windows(2).all(|w| w[0].1 < w[1].1);
        let columns = (n >= 2).then(|| {
            let (w, h) = (u64::from(z1 - z0) + 1, u64::from(x1 - x0) + 1);
            (w, w.saturating_mul(h))
        });
        let Some((w, columns)) = columns
            .filter(|&(_, c)| filed_in_order && c <= (n * COLUMNS_PER_ENTRY).max(MIN_COLUMNS))
        else {
            if parallel {
                use rayon::prelude::*;
                entries.par_sort_unstable();
            } else {
                entries.sort_unstable();
            }
            return false;
        };
        let column =
            |k: u64| (u64::from((k >> 32) as u32 - x0) * w + u64::from(k as u32 - z0)) as usize;
        self.counts.clear();
        self.counts.resize(columns as usize + 1, 0);
        for &(k, _) in entries.iter() {
            self.counts[column(k) + 1] += 1;
        }
        for c in 1..self.counts.len() {
            self.counts[c] += self.counts[c - 1];
        }
        self.sorted.clear();
        self.sorted.resize(entries.len(), (0, 0));
        for &e in entries.iter() {
            let at = &mut self.counts[column(e.0)];
            self.sorted[*at as usize] = e;
            *at += 1;
        }
        std::mem::swap(entries, &mut self.sorted);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SimRng;

    fn key(x: i64, z: i64) -> u64 {
        let biased = |c: i64| c.wrapping_add(1 << 31) as u32 as u64;
        (biased(x) << 32) | biased(z)
    }

    #[test]
    fn gives_the_comparison_sort_for_crowds_sparse_maps_and_any_filing() {
        let mut rng = SimRng::new(5);
        let mut sorter = ColumnSort::default();
        // (entries, span in columns, filed in order, counted): a dense crowd and a single
        // column (counting sort); a few bodies over a huge map, keys at both ends of the range,
        // entries filed out of order, one entry and none (comparison sort).
        let cases: Vec<(usize, f64, bool, bool)> = vec![
            (5000, 40.0, true, true),
            (3000, 1.0, true, true),
            (50, 1e7, true, false),
            (4000, 50.0, true, false),
            (2000, 60.0, false, false),
            (1, 3.0, true, false),
            (0, 3.0, true, false),
        ];
        for (case, &(n, span, in_order, counted)) in cases.iter().enumerate() {
            let mut entries: Vec<(u64, u32)> = (0..n as u32)
                .map(|i| {
                    let c = |rng: &mut SimRng| ((rng.f64() - 0.5) * span).floor() as i64;
                    (key(c(&mut rng), c(&mut rng)), i)
                })
                .collect();
            if case == 3 {
                entries.push((key(i32::MIN as i64, i32::MAX as i64), n as u32));
            }
            if !in_order {
                entries.reverse();
            }
            let mut want = entries.clone();
            want.sort_unstable();
            for parallel in [false, true] {
                let mut got = entries.clone();
                assert_eq!(sorter.sort(&mut got, parallel), counted, "case {case}");
                assert_eq!(got, want, "case {case}, parallel {parallel}");
            }
        }
    }
}
