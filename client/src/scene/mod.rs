//! Scene data for the renderer: glTF maps and models loaded into GPU-ready plain data
//! ([`RenderScene`]: interleaved meshes, materials, textures with mip chains, lights), the
//! render octree over the static geometry, the view frustum with mesh and light culling, and
//! the CPU particle system. No GPU calls here: render passes upload and draw this data.
//!
//! Loading goes through `engine-content`'s container and validation ([`engine_content::GltfFile`]),
//! so a broken file fails the same way for the physics and the render side, with a
//! [`SceneError`] naming the file and the glTF object at fault.

pub mod animator;
pub mod environment;
mod error;
mod frustum;
mod loader;
mod material;
mod mesh;
mod octree;
pub mod particles;
mod texture;

use std::path::Path;

use glam::Mat4;

pub use engine_content::gltf_reader::animation::{Clip, Skeleton, Skin, Trs};
pub use engine_content::{Light, LightKind};
pub use environment::Environment;
pub use error::SceneError;
pub use frustum::{
    Frustum, LIGHT_CUTOFF, light_bounding_sphere, light_range, light_visible, visible_lights,
};
pub use loader::load_scene;
pub use material::{
    AlphaMode, DEFAULT_DETAIL_SCALE, DiffuseAlpha, Material, SPECULAR_EXPONENTS,
    specular_from_roughness,
};
pub use mesh::{Bounds, Mesh, SkinVertex, SubMesh, Vertex};
pub use octree::{CullStats, DrawRange, OctreeConfig, OctreeNode, RenderOctree, child_visit_order};
pub use texture::{
    MAX_TEXTURE_SIZE, SamplerInfo, Texture, TextureUsage, decode_rgba8, full_mip_count, mip_chain,
    mip_size,
};

/// The player/soldier model (`assets/models/player.glb`), embedded.
pub const PLAYER_GLB: &[u8] = include_bytes!("../../../assets/models/player.glb");
/// The projectile tracer model (`assets/models/projectile.glb`), embedded.
pub const PROJECTILE_GLB: &[u8] = include_bytes!("../../../assets/models/projectile.glb");
/// The elevator platform model (`assets/models/elevator_platform.glb`), embedded.
pub const ELEVATOR_PLATFORM_GLB: &[u8] =
    include_bytes!("../../../assets/models/elevator_platform.glb");

/// The models every client has without downloading anything.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BuiltinModel {
    Player,
    Projectile,
    ElevatorPlatform,
    JumpPad,
    Teleporter,
    PickupHealth,
    PickupAmmo,
    PickupArmour,
}

impl BuiltinModel {
    pub const ALL: [Self; 8] = [
        Self::Player,
        Self::Projectile,
        Self::ElevatorPlatform,
        Self::JumpPad,
        Self::Teleporter,
        Self::PickupHealth,
        Self::PickupAmmo,
        Self::PickupArmour,
    ];

    /// The file name the model is known by in errors and reports.
    pub fn file_name(self) -> &'static str {
        match self {
            Self::Player => "player.glb",
            Self::Projectile => "projectile.glb",
            Self::ElevatorPlatform => "elevator_platform.glb",
            Self::JumpPad => "jump_pad.glb",
            Self::Teleporter => "teleporter.glb",
            Self::PickupHealth => "pickup_health.glb",
            Self::PickupAmmo => "pickup_ammo.glb",
            Self::PickupArmour => "pickup_armour.glb",
        }
    }

    pub fn glb(self) -> &'static [u8] {
        match self {
            Self::Player => PLAYER_GLB,
            Self::Projectile => PROJECTILE_GLB,
            Self::ElevatorPlatform => ELEVATOR_PLATFORM_GLB,
            Self::JumpPad => include_bytes!("../../../assets/models/jump_pad.glb"),
            Self::Teleporter => include_bytes!("../../../assets/models/teleporter.glb"),
            Self::PickupHealth => include_bytes!("../../../assets/models/pickup_health.glb"),
            Self::PickupAmmo => include_bytes!("../../../assets/models/pickup_ammo.glb"),
            Self::PickupArmour => include_bytes!("../../../assets/models/pickup_armour.glb"),
        }
    }

    /// The model the server's `ModelKind` is drawn with.
    pub fn of(model: engine_protocol::messages::ModelKind) -> Self {
        use engine_protocol::messages::ModelKind;
        match model {
            ModelKind::Player | ModelKind::Soldier => Self::Player,
            ModelKind::Projectile => Self::Projectile,
            ModelKind::ElevatorPlatform => Self::ElevatorPlatform,
            ModelKind::JumpPad => Self::JumpPad,
            ModelKind::Teleporter => Self::Teleporter,
            ModelKind::PickupHealth => Self::PickupHealth,
            ModelKind::PickupAmmo => Self::PickupAmmo,
            ModelKind::PickupArmour => Self::PickupArmour,
        }
    }

    /// Loads the embedded model.
    pub fn load(self) -> Result<RenderScene, SceneError> {
        load_scene_bytes(self.file_name(), self.glb())
    }
}

/// A mesh that belongs to an entity marker (a node whose `extras.entity` is set): drawn where
/// the entity is, not as static geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct EntityMesh {
    /// The node name.
    pub name: String,
    /// `extras.entity` (e.g. `"elevator"`).
    pub kind: String,
    /// The marker's transform in scene space at load time.
    pub transform: Mat4,
    /// Vertices in the marker's local space.
    pub mesh: Mesh,
}

/// Everything the renderer draws from one glTF file: for a map, the static world (scene space,
/// in a render octree), entity meshes and lights; for a model, its mesh in model space.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderScene {
    /// The file name, as in errors.
    pub source: String,
    /// SHA-256 of the file (same as the physics loader's `MapData::digest`).
    pub digest: [u8; 32],
    /// All geometry not under an entity marker, node transforms applied; its submeshes are one
    /// range per material.
    pub static_mesh: Mesh,
    /// The render octree over `static_mesh` (draw with its own index buffer).
    pub static_octree: RenderOctree,
    pub entities: Vec<EntityMesh>,
    /// Materials in glTF order, then the default material when a primitive has none.
    pub materials: Vec<Material>,
    /// Each used glTF texture decoded once per [`TextureUsage`].
    pub textures: Vec<Texture>,
    /// The file's lights (a world drawing the map adds `environment.sun`).
    pub lights: Vec<Light>,
    /// Bounds of the static mesh and every entity mesh in scene space.
    pub bounds: Bounds,
    /// The ambient light (a hemisphere when the map has no sun of its own) and the sun to add.
    pub environment: Environment,
    /// The file's skins and keyframe animations, validated, when it has any.
    pub animation: Option<SceneAnimation>,
}

/// A file's node hierarchy, skins and animation clips (sampled into joint matrices by
/// [`Skeleton::joint_matrices`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneAnimation {
    pub skeleton: Skeleton,
    pub skins: Vec<Skin>,
    pub clips: Vec<Clip>,
}

impl SceneAnimation {
    /// The clip called `name`.
    pub fn clip(&self, name: &str) -> Option<&Clip> {
        self.clips.iter().find(|c| c.name == name)
    }
}

impl RenderScene {
    /// The material called `name`.
    pub fn material(&self, name: &str) -> Option<&Material> {
        self.materials.iter().find(|m| m.name == name)
    }

    /// The light called `name`.
    pub fn light(&self, name: &str) -> Option<&Light> {
        self.lights.iter().find(|l| l.name == name)
    }
}

/// Loads a render scene from memory (GLB, or JSON glTF with data: URIs) with the default
/// octree configuration.
pub fn load_scene_bytes(source: &str, bytes: &[u8]) -> Result<RenderScene, SceneError> {
    let gltf = engine_content::open_gltf_bytes(source, bytes)?;
    load_scene(&gltf, &OctreeConfig::default())
}

/// Loads a render scene from a file (`.glb`, or `.gltf` with external buffers and images
/// resolved relative to it).
pub fn load_scene_file(path: &Path) -> Result<RenderScene, SceneError> {
    let gltf = engine_content::open_gltf_file(path)?;
    load_scene(&gltf, &OctreeConfig::default())
}

/// The embedded default map (`arena.glb`) for rendering.
pub fn default_map_scene() -> Result<RenderScene, SceneError> {
    load_scene_bytes(
        engine_content::DEFAULT_MAP_NAME,
        engine_content::DEFAULT_MAP_GLB,
    )
}
