//! `MapError`: every way loading a map can fail; each message starts with the file it concerns.

/// A map could not be loaded. Every message starts with the source file name.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The map file itself could not be read.
    #[error("{file}: could not be read: {error}")]
    Io { file: String, error: std::io::Error },
    /// Neither binary glTF nor JSON glTF.
    #[error("{file}: not a glTF file: {reason}")]
    NotGltf { file: String, reason: String },
    /// A GLB header or chunk is malformed or truncated.
    #[error("{file}: malformed GLB container: {reason}")]
    Glb { file: String, reason: String },
    /// The JSON does not parse as a glTF document.
    #[error("{file}: invalid glTF JSON: {error}")]
    Json {
        file: String,
        error: serde_json::Error,
    },
    /// A glTF document of another major version than 2 (glTF 1.0, or one that says so by its
    /// shape: objects keyed by name where glTF 2.0 has arrays).
    #[error(
        "{file}: glTF {version} is not supported; convert it to glTF 2.0 (for example with \
         gltf-pipeline or Blender's importer and exporter)"
    )]
    UnsupportedVersion { file: String, version: String },
    /// The document parsed but breaks glTF rules (dangling indices, missing fields, …).
    #[error("{file}: glTF validation failed: {problems}")]
    Invalid { file: String, problems: String },
    /// A buffer is missing, has an unsupported URI or is shorter than declared.
    #[error("{file}: buffer {index} {problem}")]
    Buffer {
        file: String,
        index: usize,
        problem: String,
    },
    /// An external buffer file could not be read.
    #[error("{file}: buffer {index} uri '{uri}' could not be read: {error}")]
    BufferRead {
        file: String,
        index: usize,
        uri: String,
        error: std::io::Error,
    },
    /// An accessor has an unsupported layout or reaches past its buffer view or buffer.
    #[error("{file}: accessor {index} ({usage}): {problem}")]
    Accessor {
        file: String,
        index: usize,
        usage: String,
        problem: String,
    },
    /// A primitive index refers past the end of its vertex attributes.
    #[error(
        "{file}: mesh {mesh} primitive {primitive}: vertex index {value} is out of range \
         ({vertex_count} vertices)"
    )]
    IndexOutOfRange {
        file: String,
        mesh: usize,
        primitive: usize,
        value: u32,
        vertex_count: usize,
    },
    /// A primitive cannot be turned into triangles.
    #[error("{file}: mesh {mesh} primitive {primitive}: {problem}")]
    Primitive {
        file: String,
        mesh: usize,
        primitive: usize,
        problem: String,
    },
    /// A position, transform or light value is NaN or infinite.
    #[error("{file}: {what} is not finite")]
    NonFinite { file: String, what: String },
    /// An entity marker's `extras` has a missing or wrongly typed key.
    #[error("{file}: node {node} '{name}': bad extras: {problem}")]
    Extras {
        file: String,
        node: usize,
        name: String,
        problem: String,
    },
    /// The scene's `extras` hold a map setting of the wrong type or range.
    #[error("{file}: scene '{scene}': bad extras: {problem}")]
    SceneExtras {
        file: String,
        scene: String,
        problem: String,
    },
    /// A light node cannot be turned into a light.
    #[error("{file}: node {node} '{name}': bad light: {problem}")]
    Light {
        file: String,
        node: usize,
        name: String,
        problem: String,
    },
    /// The node graph is not a tree or is too deep.
    #[error("{file}: node hierarchy: {problem}")]
    Hierarchy { file: String, problem: String },
    /// The document has no scene to load.
    #[error("{file}: no scene to load (the document defines no scenes)")]
    NoScene { file: String },
    /// The scene has no triangles at all.
    #[error(
        "{file}: no triangle geometry in the default scene (expected at least one mesh \
         primitive with mode TRIANGLES)"
    )]
    NoGeometry { file: String },
    /// The map is larger than the `u32` indices of `TriMesh` can address.
    #[error("{file}: too much geometry: {problem}")]
    TooLarge { file: String, problem: String },
}

impl MapError {
    /// The file the error concerns.
    pub fn file(&self) -> &str {
        match self {
            Self::Io { file, .. }
            | Self::NotGltf { file, .. }
            | Self::Glb { file, .. }
            | Self::Json { file, .. }
            | Self::UnsupportedVersion { file, .. }
            | Self::Invalid { file, .. }
            | Self::Buffer { file, .. }
            | Self::BufferRead { file, .. }
            | Self::Accessor { file, .. }
            | Self::IndexOutOfRange { file, .. }
            | Self::Primitive { file, .. }
            | Self::NonFinite { file, .. }
            | Self::Extras { file, .. }
            | Self::SceneExtras { file, .. }
            | Self::Light { file, .. }
            | Self::Hierarchy { file, .. }
            | Self::NoScene { file }
            | Self::NoGeometry { file }
            | Self::TooLarge { file, .. } => file,
        }
    }
}
