//! Why a world could not be built or restored: a map without spawns or with a broken static
//! world or elevator, a tick rate out of range, a saved state that is unreadable or belongs to
//! another map.

use thiserror::Error;

use crate::physics::octree::OctreeError;

#[derive(Debug, Error)]
pub enum WorldError {
    #[error("map {map}: {source}")]
    Octree { map: String, source: OctreeError },
    #[error(
        "map {map}: no player spawn (expected at least one node with extras {{\"entity\": \"player_spawn\"}})"
    )]
    NoSpawns { map: String },
    #[error("map {map}: no usable player spawn: {}", problems.join("; "))]
    NoUsableSpawns { map: String, problems: Vec<String> },
    #[error("map {map}: elevator '{name}' has no platform mesh")]
    MoverWithoutMesh { map: String, name: String },
    #[error("tick rate must be within 1..=1000, got {0}")]
    TickRate(u32),
    #[error("saved state is not readable: {0}")]
    Decode(String),
    #[error("saved state belongs to map {saved}, not {loaded}")]
    WrongMap { saved: String, loaded: String },
}
