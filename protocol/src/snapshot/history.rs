//! Server side, one per client: the frames sent to that client, as it will decode them, and the
//! newest one it acknowledged, which is the baseline of the next delta. When the acked frame has
//! been evicted (the ack is too old) or none was acked yet, the next snapshot is a keyframe.

use std::collections::VecDeque;

use super::{Frame, QState};

/// A frame sent, with its states on the grid when the encoder recorded it (empty otherwise).
#[derive(Debug)]
pub(crate) struct Recorded {
    pub frame: Frame,
    pub grid: Vec<QState>,
}

impl Recorded {
    /// The cached grid states, when they cover the frame.
    pub fn grid(&self) -> Option<&[QState]> {
        (self.grid.len() == self.frame.entities.len()).then_some(&self.grid[..])
    }
}

#[derive(Debug)]
pub struct SnapshotHistory {
    capacity: usize,
    frames: VecDeque<Recorded>,
    spare_grid: Vec<QState>,
    acked: Option<u32>,
    /// Acks naming a tick not held (never sent, evicted, or older than the current baseline).
    pub ignored_acks: u64,
}

impl SnapshotHistory {
    /// Keeps the last `capacity` frames (at least 1); 32 frames is about a second at 30 Hz.
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            frames: VecDeque::with_capacity(capacity.max(1)),
            spare_grid: Vec::new(),
            acked: None,
            ignored_acks: 0,
        }
    }

    /// Remembers a frame just encoded. Ticks must increase; a frame not newer than the last one
    /// recorded (a world reset) clears the history, so the next snapshot is a keyframe.
    pub fn record(&mut self, frame: Frame) {
        self.record_with_grid(frame, Vec::new());
    }

    pub(crate) fn record_with_grid(&mut self, frame: Frame, grid: Vec<QState>) {
        if self
            .frames
            .back()
            .is_some_and(|last| last.frame.tick >= frame.tick)
        {
            self.frames.clear();
            self.acked = None;
        }
        if self.frames.len() == self.capacity
            && let Some(old) = self.frames.pop_front()
        {
            self.spare_grid = old.grid;
        }
        self.frames.push_back(Recorded { frame, grid });
    }

    /// An empty grid vector to fill (the allocation of an evicted frame's grid).
    pub(crate) fn take_spare_grid(&mut self) -> Vec<QState> {
        let mut grid = std::mem::take(&mut self.spare_grid);
        grid.clear();
        grid
    }

    /// The client completed the frame for `tick`. Returns false (and counts it) when the tick
    /// is unknown or older than the current baseline.
    pub fn ack(&mut self, tick: u32) -> bool {
        let held = self.position(tick).is_some();
        if !held || self.acked.is_some_and(|a| a > tick) {
            self.ignored_acks += 1;
            return false;
        }
        self.acked = Some(tick);
        true
    }

    /// The newest acknowledged frame still held: the baseline for the next delta.
    pub fn baseline(&self) -> Option<&Frame> {
        self.baseline_recorded().map(|r| &r.frame)
    }

    pub(crate) fn baseline_recorded(&self) -> Option<&Recorded> {
        self.position(self.acked?).map(|i| &self.frames[i])
    }

    fn position(&self, tick: u32) -> Option<usize> {
        self.frames
            .binary_search_by_key(&tick, |r| r.frame.tick)
            .ok()
    }

    /// The last frame recorded (what the client will hold once it receives it all).
    pub fn latest(&self) -> Option<&Frame> {
        self.frames.back().map(|r| &r.frame)
    }

    /// Frames held, oldest first.
    pub fn frames(&self) -> impl Iterator<Item = &Frame> {
        self.frames.iter().map(|r| &r.frame)
    }

    /// Forgets everything: the next snapshot is a keyframe (e.g. after a map change).
    pub fn reset(&mut self) {
        self.frames.clear();
        self.acked = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(tick: u32) -> Frame {
        Frame {
            tick,
            entities: Vec::new(),
        }
    }

    #[test]
    fn baseline_is_the_newest_ack_still_held() {
        let mut h = SnapshotHistory::new(4);
        assert!(h.baseline().is_none());
        for t in 1..=4 {
            h.record(frame(t));
        }
        assert!(h.ack(2));
        assert_eq!(h.baseline().map(|f| f.tick), Some(2));
        assert!(!h.ack(1), "older than the current baseline");
        assert!(!h.ack(9), "never sent");
        assert_eq!(h.ignored_acks, 2);
        assert!(h.ack(4));
        assert_eq!(h.baseline().map(|f| f.tick), Some(4));
        for t in 5..=8 {
            h.record(frame(t));
        }
        // Tick 4 was evicted: the ack is too old, so the next snapshot is a keyframe.
        assert!(h.baseline().is_none());
        h.record(frame(3));
        assert_eq!(h.latest().map(|f| f.tick), Some(3));
        assert!(h.baseline().is_none());
    }
}
