//! Entity broadphase: which boxes can touch, rebuilt every step.
//!
//! Owns `Broadphase`. Each box (centre, half extents) is filed once, in the x/z column of its
//! centre; columns are at least as wide as the widest box, so two touching boxes sit in the same
//! or adjacent columns and a box's candidates are the 3 × 3 columns around its own. Columns
//! are kept as one sorted list keyed so that, for one x, consecutive z are consecutive: the
//! 3 × 3 columns are three runs, and visiting the boxes in key order their starts only move
//! forward (three cursors through the list). y is not gridded (the boxes are characters, who
//! stand on floors; a stack of them in one column is tested box by box). Chunks of the list
//! are independent, so the sweep runs in parallel on the caller's rayon pool when asked
//! (`parallel`), with the same output on any number of threads. Output is sorted and never
//! depends on the filing order. Cost is a counting sort over the columns in use (`ColumnSort`;
//! a comparison sort where they are spread thin) plus what is near.

use glam::DVec3;
use std::ops::Range;

/// Column coordinates are clamped here so the biased key never wraps (2³⁰ columns of at least
/// a millimetre: a million kilometres); boxes beyond share the edge column, still tested
/// exactly.
const REACH: f64 = (1u64 << 30) as f64;

/// A column's sort key: x then z, each biased by 2³¹ (see `REACH`).
fn key(cx: i64, cz: i64) -> u64 {
    let biased = |c: i64| (c + (1 << 31)) as u64;
    (biased(cx) << 32) | biased(cz)
}

/// `floor` as an integer without a libm call (baseline x86-64 has no SSE4.1 `roundsd`).
#[inline]
fn floor_i(x: f64) -> i64 {
    let x = x.clamp(-REACH, REACH);
    let t = x as i64;
    t - ((x < t as f64) as i64)
}

/// Whether two boxes (centre, half extents) touch or overlap.
#[inline]
pub fn boxes_touch(a: (DVec3, DVec3), b: (DVec3, DVec3)) -> bool {
    ((a.0 - b.0).abs() - (a.1 + b.1)).max_element() <= 0.0
}

/// Sorted entries per parallel task: enough that a task's overhead (three binary searches to
/// place its cursors) is small against its sweep.
const CHUNK: usize = 256;

/// Boxes per parallel task when filing them.
const PART: usize = 1024;

#[derive(Debug, Clone, Default)]
pub struct Broadphase {
    inv_cell: f64,
    /// `(column key, box)` sorted.
    entries: Vec<(u64, u32)>,
    boxes: Vec<(DVec3, DVec3)>,
    sorter: crate::column_sort::ColumnSort,
}

impl Broadphase {
    pub fn new() -> Self {
        Self::default()
    }

    fn column(&self, c: DVec3) -> (i64, i64) {
        (floor_i(c.x * self.inv_cell), floor_i(c.z * self.inv_cell))
    }

    /// Rebuilds the columns over `boxes` (centre, half extents). Boxes with a non-finite or
    /// negative part are left out. `cell` is the column width in metres, raised to the widest
    /// box (twice its largest x or z half extent) if smaller; `parallel` sorts on the caller's
    /// rayon pool.
    pub fn build(&mut self, boxes: &[(DVec3, DVec3)], cell: f64, parallel: bool) {
        use rayon::prelude::*;
        self.boxes.clear();
        self.boxes.extend_from_slice(boxes);
        let half_width = |b: &(DVec3, DVec3)| if valid(b) { b.1.x.max(b.1.z) } else { 0.0 };
        let widest = if parallel {
            boxes
                .par_iter()
                .with_min_len(PART)
                .map(half_width)
                .reduce(|| 0.0, f64::max)
        } else {
            boxes.iter().map(half_width).fold(0.0f64, f64::max)
        };
        // The margin keeps touching boxes in adjacent columns through the rounding of the
        // scaled coordinates.
        let width = (2.0 * widest * (1.0 + 1e-9) + 1e-9).max(cell).max(1e-3);
        self.inv_cell = 1.0 / width;
        let mut entries = std::mem::take(&mut self.entries);
        entries.clear();
        let this = &*self;
        let filed = |(i, b): (usize, &(DVec3, DVec3))| {
            let (cx, cz) = this.column(b.0);
            valid(b).then_some((key(cx, cz), i as u32))
        };
        if parallel {
            entries.par_extend(
                boxes
                    .par_iter()
                    .enumerate()
                    .with_min_len(PART)
                    .filter_map(filed),
            );
        } else {
            entries.extend(boxes.iter().enumerate().filter_map(filed));
        }
        self.sorter.sort(&mut entries, parallel);
        self.entries = entries;
    }

    /// The touching pairs `(i, j)`, both ways round, of the filed boxes at sorted positions
    /// `range`, in that order, each box's `j` ascending. The entries are visited in key order,
    /// so the start of each of
    /// the three runs a box searches (the columns `z - 1..=z + 1` of `x - 1`, `x`, `x + 1`) only
    /// moves forward: three cursors that advance through the list once, found by a binary
    /// search only at the start of the range.
    fn sweep(&self, range: Range<usize>, out: &mut Vec<(u32, u32)>) {
        let e = &self.entries;
        let Some(&(first, _)) = e.get(range.start) else {
            return;
        };
        let unkey = |k: u64| {
            (
                (k >> 32) as i64 - (1 << 31),
                (k & 0xFFFF_FFFF) as i64 - (1 << 31),
            )
        };
        let (cx, cz) = unkey(first);
        let mut cursor: [usize; 3] = std::array::from_fn(|d| {
            let lo = key(cx + d as i64 - 1, cz - 1);
            e.partition_point(|x| x.0 < lo)
        });
        for &(k, i) in &e[range] {
            let (cx, cz) = unkey(k);
            let b = self.boxes[i as usize];
            let first = out.len();
            for (d, at) in cursor.iter_mut().enumerate() {
                let x = cx + d as i64 - 1;
                let (lo, hi) = (key(x, cz - 1), key(x, cz + 1));
                while *at < e.len() && e[*at].0 < lo {
                    *at += 1;
                }
                for &(_, j) in e[*at..].iter().take_while(|x| x.0 <= hi) {
                    if j != i && boxes_touch(b, self.boxes[j as usize]) {
                        out.push((i, j));
                    }
                }
            }
            out[first..].sort_unstable();
        }
    }

    /// Every box's neighbours: `near[near_of[i]]` lists, ascending, the boxes touching box
    /// `i`. With `parallel`, the sweep runs on the caller's rayon pool in chunks of the sorted
    /// list, joined in order; each box's pairs come out of the sweep together and ascending,
    /// so the output is the same as without.
    pub fn neighbours(&self, parallel: bool, near: &mut Vec<u32>, near_of: &mut Vec<Range<usize>>) {
        let n = self.boxes.len();
        let m = self.entries.len();
        let found: Vec<(u32, u32)> = if parallel && m > CHUNK {
            use rayon::prelude::*;
            let parts: Vec<Vec<(u32, u32)>> = (0..m.div_ceil(CHUNK))
                .into_par_iter()
                .map(|c| {
                    let mut part = Vec::new();
                    self.sweep(c * CHUNK..((c + 1) * CHUNK).min(m), &mut part);
                    part
                })
                .collect();
            parts.concat()
        } else {
            let mut all = Vec::new();
            self.sweep(0..m, &mut all);
            all
        };
        // By box: a counting sort on `i`, then each box's list in ascending order.
        let mut start = vec![0usize; n + 1];
        for &(i, _) in &found {
            start[i as usize + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        near.clear();
        near.resize(found.len(), 0);
        let mut fill = start[..n].to_vec();
        for &(i, j) in &found {
            near[fill[i as usize]] = j;
            fill[i as usize] += 1;
        }
        near_of.clear();
        near_of.extend((0..n).map(|i| start[i]..start[i + 1]));
    }

    /// Every pair `(i, j)`, `i < j`, of touching boxes, sorted.
    pub fn pairs(&self, out: &mut Vec<(u32, u32)>) {
        let (mut near, mut near_of) = (Vec::new(), Vec::new());
        self.neighbours(false, &mut near, &mut near_of);
        out.clear();
        for (i, r) in near_of.iter().enumerate() {
            out.extend(
                near[r.clone()]
                    .iter()
                    .filter(|&&j| j as usize > i)
                    .map(|&j| (i as u32, j)),
            );
        }
    }
}

fn valid((c, h): &(DVec3, DVec3)) -> bool {
    c.is_finite() && h.is_finite() && h.min_element() >= 0.0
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

    fn random_boxes(seed: u64, n: usize, spread: f64) -> Vec<(DVec3, DVec3)> {
        let mut seed = seed;
        (0..n)
            .map(|_| {
                let c = (DVec3::new(lcg(&mut seed), lcg(&mut seed), lcg(&mut seed)) - 0.5) * spread;
                let h = DVec3::new(lcg(&mut seed), lcg(&mut seed), lcg(&mut seed)) + 0.1;
                (c, h)
            })
            .collect()
    }

    fn brute(boxes: &[(DVec3, DVec3)]) -> Vec<(u32, u32)> {
        let mut want = Vec::new();
        for i in 0..boxes.len() {
            for j in i + 1..boxes.len() {
                if valid(&boxes[i]) && valid(&boxes[j]) && boxes_touch(boxes[i], boxes[j]) {
                    want.push((i as u32, j as u32));
                }
            }
        }
        want
    }

    #[test]
    fn pairs_and_neighbours_match_brute_force() {
        for (seed, spread, cell) in [(7, 40.0, 1.0), (8, 12.0, 0.5), (9, 80.0, 2.5)] {
            let boxes = random_boxes(seed, 700, spread);
            let want = brute(&boxes);
            assert!(!want.is_empty());
            let mut bp = Broadphase::new();
            bp.build(&boxes, cell, false);
            let mut got = Vec::new();
            bp.pairs(&mut got);
            assert_eq!(got, want);
            // The neighbour lists, serial and parallel, are both halves of every pair.
            let (mut near, mut near_of) = (Vec::new(), Vec::new());
            for parallel in [false, true] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(3)
                    .build()
                    .unwrap();
                pool.install(|| {
                    bp.build(&boxes, cell, parallel);
                    bp.neighbours(parallel, &mut near, &mut near_of);
                });
                assert_eq!(near_of.len(), boxes.len());
                let mut from_lists = Vec::new();
                for (i, r) in near_of.iter().enumerate() {
                    let list = &near[r.clone()];
                    assert!(
                        list.windows(2).all(|w| w[0] < w[1]),
                        "ascending, no repeats"
                    );
                    from_lists.extend(
                        list.iter()
                            .filter(|&&j| j as usize > i)
                            .map(|&j| (i as u32, j)),
                    );
                    assert_eq!(
                        list.iter().filter(|&&j| (j as usize) < i).count(),
                        want.iter().filter(|p| p.1 as usize == i).count()
                    );
                }
                assert_eq!(from_lists, want);
            }
        }
    }

    #[test]
    fn touching_boxes_in_far_columns_are_found() {
        // Exactly touching faces across a column boundary, and boxes far from the origin
        // (where the scaled coordinates round).
        for base in [0.0, 1.0e7, -3.3e9] {
            let boxes = vec![
                (DVec3::new(base, 0.0, base), DVec3::splat(0.5)),
                (DVec3::new(base + 1.0, 0.0, base), DVec3::splat(0.5)),
                (DVec3::new(base + 1.0, 0.0, base + 1.0), DVec3::splat(0.5)),
                (DVec3::new(base + 3.0, 0.0, base), DVec3::splat(0.5)),
            ];
            let mut bp = Broadphase::new();
            bp.build(&boxes, 0.25, false);
            let mut got = Vec::new();
            bp.pairs(&mut got);
            assert_eq!(got, brute(&boxes), "at {base}");
            assert!(got.contains(&(0, 1)) && got.contains(&(1, 2)), "at {base}");
        }
    }

    #[test]
    fn non_finite_boxes_are_left_out() {
        let mut bp = Broadphase::new();
        let boxes = [
            (DVec3::ZERO, DVec3::ONE),
            (DVec3::splat(f64::NAN), DVec3::ONE),
            (DVec3::X, DVec3::ONE),
            (DVec3::X, DVec3::splat(f64::INFINITY)),
            (DVec3::X, DVec3::splat(-1.0)),
        ];
        bp.build(&boxes, 1.0, false);
        let mut pairs = Vec::new();
        bp.pairs(&mut pairs);
        assert_eq!(pairs, vec![(0, 2)]);
        let (mut near, mut near_of) = (Vec::new(), Vec::new());
        bp.neighbours(false, &mut near, &mut near_of);
        assert_eq!(near_of.len(), 5);
        assert!(near[near_of[1].clone()].is_empty() && near[near_of[3].clone()].is_empty());
        assert_eq!(&near[near_of[2].clone()], &[0]);
    }
}
