//! Map and model content shared by server and client: glTF maps parsed into plain data (static
//! world triangles, named features, entity markers, lights) and the embedded default arena.
//! No GPU, no sockets; the only file reads are in [`load_map_file`].
//!
//! Conventions (see `assets/README.md`): metres, +Y up, counter-clockwise front faces; nodes
//! whose `extras` hold `"entity"` are entity markers, not world geometry; lights come from
//! `KHR_lights_punctual`.

mod default_map;
mod entities;
mod error;
mod geometry;
mod glb;
mod gltf_map;
mod map;

pub use default_map::{DEFAULT_MAP_GLB, DEFAULT_MAP_NAME, default_map, default_map_ref};
pub use entities::{
    ELEVATOR_DEFAULT_DOOR_TIMEOUT_S, ELEVATOR_DEFAULT_SPEED, ELEVATOR_DEFAULT_WAIT_S,
};
pub use error::MapError;
pub use gltf_map::{
    GltfFile, accessor_bytes, light_properties, load_map_bytes, load_map_file, open_gltf_bytes,
    open_gltf_file, triangle_list,
};
pub use map::{
    Aabb, EntityKind, EntityMarker, Feature, Light, LightKind, MapData, Transform, TriMesh,
};
