//! The one glTF reader, shared by the map loader ([`crate::load_map_bytes`]) and the client's
//! render loader: the document with its buffers resolved and validated ([`document`]), typed
//! and bounds-checked accessor reads ([`accessors`]), skins and keyframe animations sampled into
//! joint matrices ([`animation`]), `KHR_lights_punctual` values
//! ([`lights`]) and the node walk with hierarchy checks and transforms ([`walk`]). Broken
//! third-party files fail with an error naming the file, never a panic. No GPU, and no file
//! reads except where a caller names a file.

pub mod accessors;
pub mod animation;
pub mod document;
mod glb;
pub mod lights;
pub mod walk;

pub use document::{GltfFile, default_scene, image_source, open_gltf_bytes, open_gltf_file};
pub use walk::{MAX_NODE_DEPTH, NodeMatrix, NodeProblem, Visit, Visitor, node_label, walk};
