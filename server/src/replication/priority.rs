//! Priority accumulator and byte budget: which of a client's visible entities get fresh state in
//! this snapshot. Every snapshot each visible entity whose state changed since it was last sent
//! gains priority (more when near the client's player, much more for the player itself and for
//! entities the client has no state for yet); the snapshot takes fresh states in priority order
//! while they fit the budget, and an entity sent has its priority reset. The rest carry the
//! state last sent, which costs nothing once the client has acknowledged it — so a tight budget
//! makes far entities update less often, never wrong.

use glam::Vec3;

/// Weights of the accumulator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PriorityConfig {
    /// Distance (metres) at which an entity's weight is halved.
    pub half_distance: f32,
    /// Multiplier for the client's own player.
    pub own_player: f32,
    /// Multiplier for entities in view the client has no state of yet.
    pub newcomer: f32,
}

impl Default for PriorityConfig {
    fn default() -> Self {
        Self {
            half_distance: 15.0,
            own_player: 8.0,
            newcomer: 4.0,
        }
    }
}

impl PriorityConfig {
    /// This snapshot's priority gain for an entity at `at` seen from `viewer`.
    pub fn gain(&self, viewer: Option<Vec3>, at: Vec3, own: bool, newcomer: bool) -> f32 {
        let d = viewer.map_or(0.0, |v| v.distance(at));
        let mut w = self.half_distance / (self.half_distance + d.max(0.0));
        if own {
            w *= self.own_player;
        }
        if newcomer {
            w *= self.newcomer;
        }
        w
    }
}

/// One candidate for a fresh state: its accumulated priority and what sending it would add to
/// the snapshot, in bits, over carrying the old state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Position in the caller's entity list.
    pub slot: usize,
    pub priority: f32,
    /// Extra bits if chosen (may be negative: the fresh state can be cheaper than the carried).
    pub extra_bits: i64,
}

/// Chooses candidates in priority order (ties: lower slot first) while their extra bits fit
/// `budget_bits`; a candidate too big is skipped and smaller ones after it still get their
/// chance. Returns the bits left. `chosen` is cleared and filled with the chosen slots.
pub fn choose(candidates: &mut [Candidate], budget_bits: i64, chosen: &mut Vec<usize>) -> i64 {
    chosen.clear();
    candidates.sort_unstable_by(|a, b| b.priority.total_cmp(&a.priority).then(a.slot.cmp(&b.slot)));
    let mut left = budget_bits;
    for c in candidates.iter() {
        if c.extra_bits <= left {
            left -= c.extra_bits;
            chosen.push(c.slot);
        }
    }
    left
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearer_own_and_new_entities_weigh_more() {
        let p = PriorityConfig::default();
        let v = Some(Vec3::ZERO);
        let near = p.gain(v, Vec3::new(1.0, 0.0, 0.0), false, false);
        let far = p.gain(v, Vec3::new(100.0, 0.0, 0.0), false, false);
        assert!(near > 5.0 * far);
        assert!(p.gain(v, Vec3::ZERO, true, false) > 7.0 * p.gain(v, Vec3::ZERO, false, false));
        assert!(p.gain(v, Vec3::ONE, false, true) > p.gain(v, Vec3::ONE, false, false));
    }

    #[test]
    fn choose_takes_priority_order_within_budget() {
        let mut c = vec![
            Candidate {
                slot: 0,
                priority: 1.0,
                extra_bits: 50,
            },
            Candidate {
                slot: 1,
                priority: 3.0,
                extra_bits: 80,
            },
            Candidate {
                slot: 2,
                priority: 2.0,
                extra_bits: 40,
            },
            Candidate {
                slot: 3,
                priority: 0.5,
                extra_bits: 10,
            },
        ];
        let mut chosen = Vec::new();
        let left = choose(&mut c, 130, &mut chosen);
        // 1 (80) then 2 (40) fit; 0 (50) does not; 3 (10) does.
        assert_eq!(chosen, vec![1, 2, 3]);
        assert_eq!(left, 0);
    }

    #[test]
    fn starved_entities_eventually_win() {
        // Two entities, budget for one per snapshot: the accumulator alternates them even
        // though one is much nearer.
        let p = PriorityConfig::default();
        let mut acc = [0.0f32; 2];
        let pos = [Vec3::new(2.0, 0.0, 0.0), Vec3::new(40.0, 0.0, 0.0)];
        let mut sent = [0u32; 2];
        let mut chosen = Vec::new();
        for _ in 0..100 {
            let mut c: Vec<Candidate> = (0..2)
                .map(|i| {
                    acc[i] += p.gain(Some(Vec3::ZERO), pos[i], false, false);
                    Candidate {
                        slot: i,
                        priority: acc[i],
                        extra_bits: 100,
                    }
                })
                .collect();
            choose(&mut c, 100, &mut chosen);
            for &s in &chosen {
                acc[s] = 0.0;
                sent[s] += 1;
            }
        }
        assert!(sent[1] >= 10, "far entity starved: {sent:?}");
        assert!(sent[0] > sent[1]);
    }
}
