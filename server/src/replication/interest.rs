//! Area of interest: which entities a client hears about. A uniform grid over the ground plane
//! (x, z) holds the replicated entities of the tick; a client's set is every entity within the
//! enter radius of its player, and an entity already in the set stays until it is beyond the
//! leave radius (hysteresis, so an entity on the border does not spawn and despawn every
//! snapshot). Always-relevant entities (elevators: moving world geometry) and the client's own
//! player are always in. The set is capped; when full, the nearest newcomers win.
//!
//! Deterministic: sorted keys, no hash-map iteration.

use glam::Vec3;

/// The replicated entities of one tick bucketed by ground-plane cell.
#[derive(Debug, Clone, Default)]
pub struct Grid {
    cell: f32,
    /// (cell key, entity index), sorted.
    entries: Vec<(u64, u32)>,
}

fn cell_of(v: f32, cell: f32) -> i32 {
    let c = (v / cell).floor();
    c.clamp(i32::MIN as f32 / 2.0, i32::MAX as f32 / 2.0) as i32
}

fn key(cx: i32, cz: i32) -> u64 {
    ((cz as i64 - i32::MIN as i64) as u64) << 32 | (cx as i64 - i32::MIN as i64) as u64
}

impl Grid {
    /// Rebuilds from `(index, position)` pairs; `cell` is the cell edge in metres.
    pub fn rebuild(&mut self, cell: f32, items: impl Iterator<Item = (u32, Vec3)>) {
        self.cell = cell.max(1.0);
        self.entries.clear();
        let c = self.cell;
        self.entries
            .extend(items.map(|(i, p)| (key(cell_of(p.x, c), cell_of(p.z, c)), i)));
        self.entries.sort_unstable();
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Calls `f` with every entity index whose cell overlaps the square of half-size `radius`
    /// around `centre` (a superset of the entities within `radius`).
    pub fn query(&self, centre: Vec3, radius: f32, mut f: impl FnMut(u32)) {
        if self.entries.is_empty() || !centre.is_finite() {
            return;
        }
        let c = self.cell;
        let (x0, x1) = (cell_of(centre.x - radius, c), cell_of(centre.x + radius, c));
        let (z0, z1) = (cell_of(centre.z - radius, c), cell_of(centre.z + radius, c));
        for cz in z0..=z1 {
            let lo = key(x0, cz);
            let hi = key(x1, cz);
            let start = self.entries.partition_point(|e| e.0 < lo);
            for &(k, i) in &self.entries[start..] {
                if k > hi {
                    break;
                }
                f(i);
            }
        }
    }
}

/// Radii of the area of interest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InterestConfig {
    /// Entities closer than this enter the set (metres, 3D distance).
    pub enter_radius: f32,
    /// Entities in the set leave it beyond this (≥ enter radius).
    pub leave_radius: f32,
    /// Most entities in one client's set.
    pub max_entities: usize,
}

impl Default for InterestConfig {
    fn default() -> Self {
        Self {
            enter_radius: 60.0,
            leave_radius: 72.0,
            max_entities: 1024,
        }
    }
}

/// Recomputes a client's set. `current` (sorted indices) is replaced by the new set (sorted);
/// `position(i)` gives the tick's position of entity `i` (None if it no longer exists);
/// `always` are indices that are in regardless of distance. `scratch` is reused.
pub fn update_interest(
    config: &InterestConfig,
    grid: &Grid,
    centre: Option<Vec3>,
    always: &[u32],
    position: impl Fn(u32) -> Option<Vec3>,
    current: &mut Vec<u32>,
    scratch: &mut Vec<(f32, u32)>,
) {
    scratch.clear();
    let enter2 = config.enter_radius * config.enter_radius;
    let leave = config.leave_radius.max(config.enter_radius);
    let leave2 = leave * leave;
    let mut next: Vec<u32> = Vec::with_capacity(current.len() + 8);
    next.extend(always.iter().copied().filter(|&i| position(i).is_some()));
    if let Some(c) = centre {
        grid.query(c, leave, |i| {
            let Some(p) = position(i) else { return };
            let d2 = p.distance_squared(c);
            let was_in = current.binary_search(&i).is_ok();
            if (was_in && d2 <= leave2) || d2 <= enter2 {
                // Members first (distance 0 in the ordering key), then newcomers nearest first.
                scratch.push((if was_in { -1.0 } else { d2 }, i));
            }
        });
    }
    scratch.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let room = config.max_entities.saturating_sub(next.len());
    next.extend(scratch.iter().take(room).map(|&(_, i)| i));
    next.sort_unstable();
    next.dedup();
    *current = next;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(
        cfg: &InterestConfig,
        positions: &[Vec3],
        centre: Vec3,
        current: &mut Vec<u32>,
        always: &[u32],
    ) {
        let mut grid = Grid::default();
        grid.rebuild(
            cfg.enter_radius / 2.0,
            positions.iter().enumerate().map(|(i, p)| (i as u32, *p)),
        );
        let mut scratch = Vec::new();
        update_interest(
            cfg,
            &grid,
            Some(centre),
            always,
            |i| positions.get(i as usize).copied(),
            current,
            &mut scratch,
        );
    }

    #[test]
    fn hysteresis_keeps_border_entities() {
        let cfg = InterestConfig::default();
        let mut set = Vec::new();
        let mut pos = vec![
            Vec3::ZERO,
            Vec3::new(59.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -65.0),
        ];
        run(&cfg, &pos, Vec3::ZERO, &mut set, &[]);
        assert_eq!(set, vec![0, 1]);
        // Entity 1 moves out to 70 m: still in (leave radius 72); entity 2 at 65 m stays out.
        pos[1].x = 70.0;
        run(&cfg, &pos, Vec3::ZERO, &mut set, &[]);
        assert_eq!(set, vec![0, 1]);
        pos[1].x = 73.0;
        run(&cfg, &pos, Vec3::ZERO, &mut set, &[]);
        assert_eq!(set, vec![0]);
        // Back to 65 m: not in again until it is within 60 m.
        pos[1].x = 65.0;
        run(&cfg, &pos, Vec3::ZERO, &mut set, &[]);
        assert_eq!(set, vec![0]);
    }

    #[test]
    fn always_relevant_and_cap_nearest_first() {
        let cfg = InterestConfig {
            max_entities: 3,
            ..InterestConfig::default()
        };
        let pos: Vec<Vec3> = (0..10)
            .map(|i| Vec3::new(i as f32 * 5.0 - 20.0, 0.0, 0.0))
            .chain([Vec3::new(500.0, 0.0, 0.0)])
            .collect();
        let mut set = Vec::new();
        run(&cfg, &pos, Vec3::ZERO, &mut set, &[10]);
        // The far elevator-like entity 10, then the two nearest: x = 0 (i 4) and x = ±5 (3, 5:
        // tie broken by index).
        assert_eq!(set, vec![3, 4, 10]);
    }

    #[test]
    fn grid_query_finds_everything_in_range_across_negative_cells() {
        let mut grid = Grid::default();
        let pts: Vec<Vec3> = (0..400)
            .map(|i| {
                Vec3::new(
                    (i % 20) as f32 * 7.0 - 70.0,
                    0.0,
                    (i / 20) as f32 * 7.0 - 70.0,
                )
            })
            .collect();
        grid.rebuild(16.0, pts.iter().enumerate().map(|(i, p)| (i as u32, *p)));
        let c = Vec3::new(-13.0, 0.0, 4.0);
        let mut found = Vec::new();
        grid.query(c, 25.0, |i| found.push(i));
        for (i, p) in pts.iter().enumerate() {
            if (p.x - c.x).abs() <= 25.0 && (p.z - c.z).abs() <= 25.0 {
                assert!(found.contains(&(i as u32)), "missing {i} at {p}");
            }
        }
    }
}
