//! The snapshot codec: replicated entity state, bit-packed and delta-compressed against the last
//! frame the client acknowledged, split into self-contained QUIC datagrams by entity index
//! ranges.
//!
//! - [`quant`] — the grid (positions, rotations, velocities) both sides agree on.
//! - [`bits`] — the bit reader/writer and variable-length codes.
//! - [`codec`] — one datagram part: header layout, entry encoding, [`SnapshotEncoder`].
//! - [`assembler`] — client side: parts → complete frames, kept as baselines.
//! - [`history`] — server side, per client: frames sent, the acked baseline.
//!
//! The wire format is described in `protocol/PROTOCOL.md` ("Snapshot datagrams").

pub mod assembler;
pub mod bits;
pub mod codec;
pub mod history;
pub mod quant;

pub use assembler::{AssemblerStats, FrameAssembler};
pub use codec::{
    DecodeError, EncodeError, EncodeStats, HEADER_LEN, PartHeader, SNAPSHOT_TAG, SnapshotEncoder,
    decode_part, peek_header,
};
pub use history::SnapshotHistory;
pub use quant::{CodecConfig, ConfigError, QRot, QState};

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::EntityId;

/// Replicated per-tick state of one entity: what a client needs to draw, interpolate and
/// extrapolate it (its model and material arrive with its spawn message).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EntityState {
    pub id: EntityId,
    /// World position, metres.
    pub position: Vec3,
    pub rotation: Quat,
    /// Metres per second, for extrapolation and motion blur.
    pub velocity: Vec3,
    /// Index of the animation playing (the server's animation list order), < 16.
    pub animation: u8,
    /// Tick the animation started on; at most the frame's tick.
    pub animation_start: u32,
}

/// What one client sees at one tick: entities sorted by `id.index`, each index at most once.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub tick: u32,
    pub entities: Vec<EntityState>,
}

impl Frame {
    /// The entity in slot `index`, by binary search.
    pub fn get(&self, index: u32) -> Option<&EntityState> {
        self.entities
            .binary_search_by_key(&index, |e| e.id.index)
            .ok()
            .map(|i| &self.entities[i])
    }

    /// Whether entities are sorted by strictly increasing index (what the encoder requires).
    pub fn is_sorted(&self) -> bool {
        self.entities
            .windows(2)
            .all(|w| w[0].id.index < w[1].id.index)
    }
}
