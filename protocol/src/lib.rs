//! Wire-level identifiers shared by the server and the client.
//!
//! Owns the types both sides must agree on bit for bit. Must not do I/O, spawn tasks or encode
//! game rules: the server decides what happens, this crate only names it.

use serde::{Deserialize, Serialize};

pub mod snapshot;

pub mod messages;

pub mod demo;

/// A generational entity id: `index` is a slot in the server's scene table, `generation` changes
/// every time the slot is reused, so a stale id never aliases a newer entity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct EntityId {
    pub index: u32,
    pub generation: u32,
}

impl EntityId {
    /// No entity: what a spectator's or a demo's `Welcome` names as its player.
    pub const NOBODY: EntityId = EntityId::new(u32::MAX, u32::MAX);

    pub const fn new(index: u32, generation: u32) -> Self {
        Self { index, generation }
    }
}

impl std::fmt::Display for EntityId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}v{}", self.index, self.generation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_slot_and_generation() {
        assert_eq!(EntityId::new(7, 3).to_string(), "7v3");
        assert_ne!(EntityId::new(7, 3), EntityId::new(7, 4));
    }
}
