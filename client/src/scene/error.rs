//! `SceneError`: every way loading a render scene can fail. Each message starts with the file
//! and names the glTF object (accessor, mesh, image, material, node) that is wrong.

use engine_content::MapError;

/// A map or model could not be loaded for rendering.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The container, JSON, validation or buffers are broken (shared with the physics loader).
    #[error(transparent)]
    Document(#[from] MapError),
    /// An accessor has an unsupported layout, reaches past its data or holds bad values.
    #[error("{file}: accessor {index} ({usage}): {problem}")]
    Accessor {
        file: String,
        index: usize,
        usage: String,
        problem: String,
    },
    /// A primitive cannot be turned into render triangles.
    #[error("{file}: mesh {mesh} '{name}' primitive {primitive}: {problem}")]
    Primitive {
        file: String,
        mesh: usize,
        name: String,
        primitive: usize,
        problem: String,
    },
    /// An image cannot be read or decoded.
    #[error("{file}: image {image} '{name}': {problem}")]
    Image {
        file: String,
        image: usize,
        name: String,
        problem: String,
    },
    /// The scene's `extras` hold a bad environment value (ambient colours, the sun).
    #[error("{file}: scene extras: {problem}")]
    SceneExtras { file: String, problem: String },
    /// A material has a bad field or `extras` value.
    #[error("{file}: material {material} '{name}': {problem}")]
    Material {
        file: String,
        material: usize,
        name: String,
        problem: String,
    },
    /// A node has a bad transform, light or hierarchy.
    #[error("{file}: node {node} '{name}': {problem}")]
    Node {
        file: String,
        node: usize,
        name: String,
        problem: String,
    },
    /// A skin or an animation is broken (joints, inverse bind matrices, keys, values).
    #[error("{file}: {problem}")]
    Animation { file: String, problem: String },
    /// The document has no scene.
    #[error("{file}: no scene to load (the document defines no scenes)")]
    NoScene { file: String },
    /// Nothing in the scene can be drawn.
    #[error("{file}: no triangle geometry in the default scene")]
    NoGeometry { file: String },
    /// More vertices than `u32` indices address.
    #[error("{file}: too much geometry: {problem}")]
    TooLarge { file: String, problem: String },
}
