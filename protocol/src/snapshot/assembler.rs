//! Client side: turns snapshot datagrams into complete frames. Parts of one tick may arrive in
//! any order, some never; each is decoded against the baseline it names as soon as it arrives,
//! and when every part of a tick is in, the frame is complete: it becomes the newest frame, is
//! kept as a possible baseline, and should be acknowledged. Every rejected datagram is a typed
//! error and is also counted in [`AssemblerStats`].

use std::collections::VecDeque;

use super::codec::{DecodeError, decode_part, peek_header};
use super::{CodecConfig, EntityState, Frame};

/// Incomplete ticks kept at once; older ones are abandoned when a newer one starts.
const MAX_PENDING: usize = 8;

/// Counters of what the assembler did with the datagrams it was given.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AssemblerStats {
    pub datagrams: u64,
    pub frames: u64,
    pub keyframes: u64,
    pub malformed: u64,
    pub unknown_baseline: u64,
    pub stale: u64,
    pub duplicate: u64,
    /// Incomplete ticks given up on (a part was lost).
    pub abandoned: u64,
}

#[derive(Debug)]
struct Pending {
    tick: u32,
    baseline_tick: Option<u32>,
    parts: u8,
    received: [u64; 4],
    count: u16,
    /// Decoded parts: (part index, states of its range).
    chunks: Vec<(u8, Vec<EntityState>)>,
}

fn find(frames: &VecDeque<Frame>, tick: u32) -> Option<&Frame> {
    frames
        .binary_search_by_key(&tick, |f| f.tick)
        .ok()
        .map(|i| &frames[i])
}

#[derive(Debug)]
pub struct FrameAssembler {
    capacity: usize,
    frames: VecDeque<Frame>,
    pending: Vec<Pending>,
    scratch: Vec<EntityState>,
    stats: AssemblerStats,
}

impl FrameAssembler {
    /// Keeps the last `capacity` complete frames (at least 1) as baselines; it should cover the
    /// server's history (32 frames).
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            frames: VecDeque::new(),
            pending: Vec::new(),
            scratch: Vec::new(),
            stats: AssemblerStats::default(),
        }
    }

    pub fn stats(&self) -> AssemblerStats {
        self.stats
    }

    /// The newest complete frame.
    pub fn latest(&self) -> Option<&Frame> {
        self.frames.back()
    }

    /// A complete frame still held.
    pub fn frame(&self, tick: u32) -> Option<&Frame> {
        find(&self.frames, tick)
    }

    /// Forgets all frames (after a reconnect the server starts again from a keyframe).
    pub fn reset(&mut self) {
        self.frames.clear();
        self.pending.clear();
    }

    /// Feeds one datagram. `Ok(Some(frame))` when it completed the frame of its tick (the client
    /// should then acknowledge `frame.tick`); `Ok(None)` when parts are still missing.
    pub fn push(
        &mut self,
        cfg: &CodecConfig,
        datagram: &[u8],
    ) -> Result<Option<&Frame>, DecodeError> {
        self.stats.datagrams += 1;
        let result = self.push_inner(cfg, datagram);
        match &result {
            Ok(true) => self.stats.frames += 1,
            Ok(false) => {}
            Err(DecodeError::Stale(_)) => self.stats.stale += 1,
            Err(DecodeError::UnknownBaseline(_)) => self.stats.unknown_baseline += 1,
            Err(DecodeError::Duplicate { .. }) => self.stats.duplicate += 1,
            Err(_) => self.stats.malformed += 1,
        }
        match result {
            Ok(true) => Ok(self.frames.back()),
            Ok(false) => Ok(None),
            Err(e) => Err(e),
        }
    }

    fn push_inner(&mut self, cfg: &CodecConfig, datagram: &[u8]) -> Result<bool, DecodeError> {
        let header = peek_header(datagram)?;
        if self.frames.back().is_some_and(|f| f.tick >= header.tick) {
            return Err(DecodeError::Stale(header.tick));
        }
        if let Some(p) = self.pending.iter().find(|p| p.tick == header.tick) {
            if p.baseline_tick != header.baseline_tick || p.parts != header.parts {
                return Err(DecodeError::Inconsistent(header.tick));
            }
            if p.received[usize::from(header.part / 64)] & (1 << (header.part % 64)) != 0 {
                return Err(DecodeError::Duplicate {
                    tick: header.tick,
                    part: header.part,
                });
            }
        }
        let baseline = match header.baseline_tick {
            None => None,
            Some(t) => Some(find(&self.frames, t).ok_or(DecodeError::UnknownBaseline(t))?),
        };
        self.scratch.clear();
        decode_part(cfg, datagram, baseline, &mut self.scratch)?;
        let states = std::mem::take(&mut self.scratch);

        let slot = match self.pending.iter().position(|p| p.tick == header.tick) {
            Some(slot) => slot,
            None => {
                if self.pending.len() == MAX_PENDING {
                    let oldest = (0..self.pending.len())
                        .min_by_key(|&i| self.pending[i].tick)
                        .expect("pending is full");
                    self.pending.swap_remove(oldest);
                    self.stats.abandoned += 1;
                }
                self.pending.push(Pending {
                    tick: header.tick,
                    baseline_tick: header.baseline_tick,
                    parts: header.parts,
                    received: [0; 4],
                    count: 0,
                    chunks: Vec::with_capacity(usize::from(header.parts)),
                });
                self.pending.len() - 1
            }
        };
        let p = &mut self.pending[slot];
        p.received[usize::from(header.part / 64)] |= 1 << (header.part % 64);
        p.count += 1;
        p.chunks.push((header.part, states));
        if p.count < u16::from(p.parts) {
            return Ok(false);
        }

        let mut done = self.pending.swap_remove(slot);
        done.chunks.sort_unstable_by_key(|(part, _)| *part);
        let total = done.chunks.iter().map(|(_, s)| s.len()).sum();
        let mut entities = Vec::with_capacity(total);
        for (_, states) in &mut done.chunks {
            entities.append(states);
        }
        let frame = Frame {
            tick: done.tick,
            entities,
        };
        if !frame.is_sorted() {
            return Err(DecodeError::Malformed("parts overlap"));
        }
        if done.baseline_tick.is_none() {
            self.stats.keyframes += 1;
        }
        let before = self.pending.len();
        self.pending.retain(|p| p.tick > frame.tick);
        self.stats.abandoned += (before - self.pending.len()) as u64;
        if self.frames.len() == self.capacity {
            self.frames.pop_front();
        }
        self.frames.push_back(frame);
        Ok(true)
    }
}
