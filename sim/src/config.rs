//! The world's settings: tick rate, gravity, match rules, spawning, the random seed and the lag
//! compensation cap, with the tick arithmetic every module shares. Plain data, below everything
//! that reads it (the world, the map builder, the movement parameters).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldConfig {
    pub tick_rate: u32,
    pub gravity: f64,
    pub frag_limit: u32,
    /// Match length; 0 for none.
    pub time_limit_s: f64,
    pub restart_delay_s: f64,
    pub respawn_delay_s: f64,
    /// Spawn the map's soldiers.
    pub soldiers: bool,
    pub seed: u64,
    /// Lag compensation: how far back (ms) a client's hitscan shot may be resolved, at the
    /// render time its input frame names; 0 turns it off (shots resolve on the present).
    pub max_unlag_ms: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            tick_rate: 60,
            gravity: 9.81,
            frag_limit: 20,
            time_limit_s: 600.0,
            restart_delay_s: 5.0,
            respawn_delay_s: 2.0,
            soldiers: true,
            seed: 2011,
            max_unlag_ms: 250.0,
        }
    }
}

impl WorldConfig {
    pub fn dt(&self) -> f64 {
        1.0 / self.tick_rate as f64
    }

    pub fn ticks(&self, seconds: f64) -> u64 {
        (seconds * self.tick_rate as f64).round().max(0.0) as u64
    }

    /// Ticks of hit volumes the lag compensation keeps: at least one second, and the cap.
    pub(crate) fn lag_history_ticks(&self) -> usize {
        if self.max_unlag_ms <= 0.0 {
            return 0;
        }
        let cap = (self.max_unlag_ms / 1e3 * self.tick_rate as f64).ceil() as usize + 2;
        cap.max(self.tick_rate as usize)
    }
}
