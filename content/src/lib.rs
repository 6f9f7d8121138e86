//! Map and model content shared by server and client: glTF maps parsed into plain data (static
//! world triangles, named features, entity markers, lights) and the embedded default arena.
//! [`gltf_reader`] is the one glTF reader (document, accessors, node walk) that the map loader
//! and the client's render loader share. No GPU, no sockets; files are read only by
//! [`load_map_file`], [`open_gltf_file`] and [`GltfFile::read_uri`].
//!
//! Conventions (see `assets/README.md`): metres, +Y up, counter-clockwise front faces; nodes
//! whose `extras` hold `"entity"` are entity markers, not world geometry; lights come from
//! `KHR_lights_punctual`.

mod default_map;
mod entities;
mod error;
mod geometry;
mod gltf_map;
pub mod gltf_reader;
mod map;

pub use default_map::{DEFAULT_MAP_GLB, DEFAULT_MAP_NAME, default_map, default_map_ref};
pub use entities::{
    ELEVATOR_DEFAULT_DOOR_TIMEOUT_S, ELEVATOR_DEFAULT_SPEED, ELEVATOR_DEFAULT_WAIT_S,
    JUMP_PAD_DEFAULT_APEX, PICKUP_DEFAULT_HALF_EXTENTS, PICKUP_DEFAULT_RESPAWN_S,
};
pub use error::MapError;
pub use gltf_map::{load_map_bytes, load_map_file};
pub use gltf_reader::{GltfFile, open_gltf_bytes, open_gltf_file};
pub use map::{
    Aabb, EntityKind, EntityMarker, Feature, KILL_MARGIN, Light, LightKind, MapData, PickupItem,
    Transform, TriMesh,
};
