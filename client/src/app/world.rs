//! The game world as the renderer draws it: the map the server names plus the built-in models
//! in one [`GpuScene`], and, per frame, the draw list, object transforms and lights made from
//! the interpolated entities, plus the transient effects the game's events cause (a muzzle
//! flash light and sparks when someone fires, sparks and a flash where a shot hits, a bigger
//! burst where a rocket explodes; projectiles carry a light of their own).
//!
//! Which map to load is decided by [`resolve_map`]: the embedded default when the server's
//! digest is the default map's, else a local file whose SHA-256 must match the server's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use engine_protocol::EntityId;
use engine_protocol::messages::{AnimationKind, GameEvent, ModelKind};
use glam::{Mat4, Quat, Vec3};

use crate::net::InterpolatedEntity;
use crate::render::gpu_scene::JointMatrix;
use crate::render::{
    Camera, DebugView, DrawCmd, Features, FrameDesc, FrameEnv, GpuScene, HudLayer, ObjectTransform,
    Renderer,
};
use crate::scene::animator::{Playing, Rig};
use crate::scene::particles::{ParticleDesc, ParticleInstance, ParticleSystem};
use crate::scene::{BuiltinModel, Light, LightKind, RenderScene, SceneError};

/// Height of the eyes above the player's ellipsoid centre (the simulation's).
pub const EYE_HEIGHT: f32 = engine_sim::movement::EYE_HEIGHT as f32;
/// Player ellipsoid half-height: the model's feet are this far below the entity position.
pub const PLAYER_HALF_HEIGHT: f32 = 0.9;
/// Most particles alive at once.
const MAX_PARTICLES: usize = 4096;
/// Most transient lights (flashes) alive at once; older ones go first.
const MAX_FLASHES: usize = 32;

/// Why the client cannot show the server's map.
#[derive(Debug, thiserror::Error)]
pub enum MapLoadError {
    #[error(
        "the server runs map '{name}' (sha256 {digest}), which this client does not have: pass \
         --map <file> with a copy of it"
    )]
    Missing { name: String, digest: String },
    #[error(
        "the server's map '{name}' has sha256 {server}, but the local file {path} has sha256 \
         {local}: they are different maps; get the server's version"
    )]
    Mismatch {
        name: String,
        server: String,
        local: String,
        path: PathBuf,
    },
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("the map's collision geometry: {0}")]
    Physics(#[from] engine_content::MapError),
}

/// The server's map as the client needs it: what to draw, and what the predicted player
/// collides with (the same file, through the simulation's loader).
#[derive(Debug)]
pub struct ResolvedMap {
    pub scene: RenderScene,
    pub physics: engine_content::MapData,
}

/// Loads the map the server announced: the embedded default when the digest is its digest,
/// else `local` (or `maps/<name>` in the working directory) if its digest matches.
pub fn resolve_map(
    name: &str,
    digest: &str,
    local: Option<&Path>,
) -> Result<ResolvedMap, MapLoadError> {
    let default = engine_content::default_map_ref();
    let embedded = || -> Result<ResolvedMap, MapLoadError> {
        Ok(ResolvedMap {
            scene: crate::scene::default_map_scene()?,
            physics: engine_content::default_map(),
        })
    };
    if digest.eq_ignore_ascii_case(&default.digest_hex()) && local.is_none() {
        return embedded();
    }
    let candidate = match local {
        Some(p) => p.to_path_buf(),
        None => {
            let file = Path::new(name).file_name().map(PathBuf::from);
            match file
                .map(|f| Path::new("maps").join(f))
                .filter(|p| p.is_file())
            {
                Some(p) => p,
                None if digest.eq_ignore_ascii_case(&default.digest_hex()) => {
                    return embedded();
                }
                None => {
                    return Err(MapLoadError::Missing {
                        name: name.into(),
                        digest: digest.into(),
                    });
                }
            }
        }
    };
    let scene = crate::scene::load_scene_file(&candidate)?;
    let local = hex(&scene.digest);
    if !local.eq_ignore_ascii_case(digest) {
        return Err(MapLoadError::Mismatch {
            name: name.into(),
            server: digest.into(),
            local,
            path: candidate,
        });
    }
    let physics = engine_content::load_map_file(&candidate)?;
    Ok(ResolvedMap { scene, physics })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Where one model's triangles are in the GPU scene.
#[derive(Debug, Clone, PartialEq)]
struct ModelDraw {
    mesh: u32,
    /// (material, first index, index count) per submesh.
    parts: Vec<(u32, u32, u32)>,
    /// Applied before the entity's own transform (e.g. feet to the ellipsoid's bottom).
    local: Mat4,
    /// A skinned model's rig: its draws get a joint palette from the entity's animation.
    rig: Option<Rig>,
}

/// An entity's animation and the palette it was drawn with last frame (for velocity).
#[derive(Debug, Clone, PartialEq)]
struct Animated {
    playing: Playing,
    palette: Vec<JointMatrix>,
}

/// The tick being drawn (fractional) and the server's tick rate: what animations are sampled
/// at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnimClock {
    pub tick: f64,
    pub tick_rate: f64,
}

/// A flash of light that fades out.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Flash {
    position: Vec3,
    color: [f32; 3],
    intensity: f32,
    range: f32,
    born: f32,
    life: f32,
}

/// The map and models on the GPU, and the effects of the game's events.
#[derive(Debug)]
pub struct WorldView {
    pub map: RenderScene,
    pub gpu: GpuScene,
    models: BTreeMap<BuiltinModel, ModelDraw>,
    /// The map's own entity meshes (the elevator), by node name: drawn where the server's
    /// entity of that name is.
    map_entities: BTreeMap<String, ModelDraw>,
    particles: ParticleSystem,
    flashes: Vec<Flash>,
    time: f32,
    // Per-frame scratch.
    draws: Vec<DrawCmd>,
    objects: Vec<ObjectTransform>,
    lights: Vec<Light>,
    /// Each drawn entity's model matrix this frame and last frame (for velocity), swapped
    /// every frame so neither map is reallocated.
    previous: BTreeMap<EntityId, Mat4>,
    current: BTreeMap<EntityId, Mat4>,
    /// Skinned entities' animations, last frame's and this frame's (swapped like `previous`).
    animated: BTreeMap<EntityId, Animated>,
    animated_next: BTreeMap<EntityId, Animated>,
    /// This frame's joint palettes (each skinned object's, then its last frame's).
    joints: Vec<JointMatrix>,
    palette: Vec<Mat4>,
    instances: Vec<ParticleInstance>,
}

/// Models a map may give its own mesh to (on the entity's marker node), drawn in its place.
fn map_may_draw(model: ModelKind) -> bool {
    !matches!(
        model,
        ModelKind::Player | ModelKind::Soldier | ModelKind::Projectile
    )
}

/// A pickup turns slowly where it floats.
fn is_pickup(model: ModelKind) -> bool {
    matches!(
        model,
        ModelKind::PickupHealth | ModelKind::PickupAmmo | ModelKind::PickupArmour
    )
}

impl WorldView {
    /// Uploads `map` and the built-in models.
    pub fn new(renderer: &Renderer, mut map: RenderScene) -> Result<Self, SceneError> {
        // The map's default sun, when it gets one, is one of its lights from now on.
        if let Some(sun) = map.environment.sun.take() {
            map.lights.push(sun);
        }
        let device = &renderer.gpu.device;
        let mut meshes = vec![crate::render::gpu_scene::upload_mesh(
            device,
            &map.source,
            &map.static_mesh.vertices,
            map.static_octree.indices(),
        )];
        let mut materials = map.materials.clone();
        let mut textures = map.textures.clone();
        let mut map_entities = BTreeMap::new();
        for e in &map.entities {
            let mesh = meshes.len() as u32;
            meshes.push(crate::render::gpu_scene::upload_mesh(
                device,
                &e.name,
                &e.mesh.vertices,
                &e.mesh.indices,
            ));
            let (scale, rotation, _) = e.transform.to_scale_rotation_translation();
            map_entities.insert(
                e.name.clone(),
                ModelDraw {
                    mesh,
                    parts: e
                        .mesh
                        .submeshes
                        .iter()
                        .map(|s| (s.material, s.indices.start, s.indices.end - s.indices.start))
                        .collect(),
                    local: Mat4::from_scale_rotation_translation(scale, rotation, Vec3::ZERO),
                    rig: None,
                },
            );
        }
        let mut models = BTreeMap::new();
        for builtin in BuiltinModel::ALL {
            let local = match builtin {
                BuiltinModel::Player => {
                    Mat4::from_translation(Vec3::new(0.0, -PLAYER_HALF_HEIGHT, 0.0))
                }
                _ => Mat4::IDENTITY,
            };
            let scene = builtin.load()?;
            let material_base = materials.len() as u32;
            let texture_base = textures.len();
            for m in &scene.materials {
                let mut m = m.clone();
                for t in [
                    &mut m.diffuse_texture,
                    &mut m.normal_texture,
                    &mut m.detail_texture,
                    &mut m.emissive_texture,
                ] {
                    *t = t.map(|i| i + texture_base);
                }
                materials.push(m);
            }
            textures.extend(scene.textures.iter().cloned());
            let mesh = meshes.len() as u32;
            let mut gpu_mesh = crate::render::gpu_scene::upload_mesh(
                device,
                builtin.file_name(),
                &scene.static_mesh.vertices,
                &scene.static_mesh.indices,
            );
            let rig = scene.animation.clone().and_then(Rig::new);
            if rig.is_some() {
                gpu_mesh.skin = crate::render::gpu_scene::upload_skin(
                    device,
                    builtin.file_name(),
                    &scene.static_mesh.skin,
                );
            }
            meshes.push(gpu_mesh);
            models.insert(
                builtin,
                ModelDraw {
                    mesh,
                    parts: scene
                        .static_mesh
                        .submeshes
                        .iter()
                        .map(|s| {
                            (
                                material_base + s.material,
                                s.indices.start,
                                s.indices.end - s.indices.start,
                            )
                        })
                        .collect(),
                    local,
                    rig: rig.filter(|_| !scene.static_mesh.skin.is_empty()),
                },
            );
        }
        let gpu = crate::render::gpu_scene::upload_scene(
            device,
            &renderer.gpu.queue,
            &renderer.gbuffer.material_layout,
            meshes,
            &textures,
            &materials,
        );
        Ok(Self {
            map,
            gpu,
            models,
            map_entities,
            particles: ParticleSystem::new(MAX_PARTICLES, 0x5eed),
            flashes: Vec::new(),
            time: 0.0,
            draws: Vec::new(),
            objects: Vec::new(),
            lights: Vec::new(),
            previous: BTreeMap::new(),
            current: BTreeMap::new(),
            animated: BTreeMap::new(),
            animated_next: BTreeMap::new(),
            joints: Vec::new(),
            palette: Vec::new(),
            instances: Vec::new(),
        })
    }

    /// The map's digest, hex.
    pub fn digest_hex(&self) -> String {
        hex(&self.map.digest)
    }

    fn flash(&mut self, position: Vec3, color: [f32; 3], intensity: f32, range: f32, life: f32) {
        if !position.is_finite() {
            return;
        }
        if self.flashes.len() >= MAX_FLASHES {
            self.flashes.remove(0);
        }
        self.flashes.push(Flash {
            position,
            color,
            intensity,
            range,
            born: self.time,
            life,
        });
    }

    /// A muzzle flash and sparks for a shot from `eye` along `forward`.
    fn muzzle(&mut self, eye: Vec3, forward: Vec3) {
        let muzzle = eye - Vec3::Y * 0.15 + forward * 0.6;
        self.flash(muzzle, [1.0, 0.75, 0.4], 6.0, 6.0, 0.08);
        self.particles
            .burst(&ParticleDesc::MUZZLE_SPARK, muzzle, forward, 10);
    }

    /// The player's own shot as its prediction shows it (before the server's `Fired`).
    pub fn own_shot(&mut self, eye: Vec3, forward: Vec3) {
        self.muzzle(eye, forward);
    }

    /// Reacts to one of the game's events; `entity` finds an entity's current state.
    pub fn on_event(
        &mut self,
        event: &GameEvent,
        entity: impl Fn(EntityId) -> Option<InterpolatedEntity>,
    ) {
        match event {
            GameEvent::Fired { shooter, .. } => {
                if let Some(e) = entity(*shooter) {
                    let forward = e.rotation * Vec3::Z;
                    self.muzzle(e.position + Vec3::Y * EYE_HEIGHT, forward);
                }
            }
            GameEvent::Hit {
                point: Some(p),
                shooter,
                ..
            } => {
                let point = Vec3::from(*p);
                let back = entity(*shooter)
                    .map(|s| (s.position - point).normalize_or_zero())
                    .filter(|d| *d != Vec3::ZERO)
                    .unwrap_or(Vec3::Y);
                self.flash(point + back * 0.1, [1.0, 0.6, 0.3], 2.0, 3.0, 0.1);
                self.particles.burst(&ParticleDesc::IMPACT, point, back, 16);
            }
            GameEvent::Launched { pad, .. } => {
                if let Some(p) = entity(*pad) {
                    self.flash(p.position + Vec3::Y * 0.3, [0.4, 0.9, 1.0], 8.0, 5.0, 0.3);
                    self.particles
                        .burst(&ParticleDesc::IMPACT, p.position, Vec3::Y, 24);
                }
            }
            GameEvent::Teleported { from, to, .. } => {
                for at in [Vec3::from(*from), Vec3::from(*to)] {
                    if at.is_finite() {
                        self.flash(at, [0.7, 0.5, 1.0], 10.0, 6.0, 0.4);
                        self.particles.burst(&ParticleDesc::SMOKE, at, Vec3::Y, 16);
                    }
                }
            }
            GameEvent::PickedUp { pickup, .. } => {
                if let Some(p) = entity(*pickup) {
                    self.flash(p.position, [1.0, 1.0, 0.8], 4.0, 4.0, 0.2);
                }
            }
            GameEvent::Exploded { point, .. } => {
                let point = Vec3::from(*point);
                self.flash(point, [1.0, 0.55, 0.2], 30.0, 12.0, 0.35);
                self.particles
                    .burst(&ParticleDesc::IMPACT, point, Vec3::Y, 60);
                self.particles
                    .burst(&ParticleDesc::SMOKE, point, Vec3::Y, 20);
            }
            _ => {}
        }
    }

    /// Advances the effects by `dt` seconds.
    pub fn advance(&mut self, dt: f32) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        self.time += dt.min(0.25);
        self.particles.update(dt.min(0.25));
        let now = self.time;
        self.flashes.retain(|f| now - f.born < f.life);
    }

    /// Live particles and flash lights (for the debug overlay).
    pub fn effect_counts(&self) -> (usize, usize) {
        (self.particles.particles().len(), self.flashes.len())
    }

    /// Builds this frame's draws, objects, joint palettes and lights from `entities`, skinned
    /// models posed by their animation at `clock`; `hide` (the local player's own body in
    /// first person) is not drawn. Read them back with [`WorldView::draws`],
    /// [`WorldView::objects`], [`WorldView::joints`] and [`WorldView::lights`].
    pub fn build(
        &mut self,
        entities: &[InterpolatedEntity],
        names: &BTreeMap<EntityId, String>,
        hide: Option<EntityId>,
        eye: Vec3,
        clock: AnimClock,
    ) {
        self.draws.clear();
        self.objects.clear();
        self.joints.clear();
        self.animated_next.clear();
        self.objects.push(ObjectTransform::IDENTITY);
        // The map's lights stay at the front from frame to frame; only the dynamic ones after
        // them are rebuilt.
        if self.lights.len() < self.map.lights.len() {
            self.lights.clear();
            self.lights.extend(self.map.lights.iter().cloned());
        }
        self.lights.truncate(self.map.lights.len());
        self.current.clear();
        for e in entities {
            if Some(e.id) == hide || !e.position.is_finite() {
                continue;
            }
            // A pickup that was taken is not there until it comes back.
            if AnimationKind::from_index(e.animation) == Some(AnimationKind::Hidden) {
                continue;
            }
            let draw = names
                .get(&e.id)
                .and_then(|n| self.map_entities.get(n))
                .filter(|_| map_may_draw(e.model))
                .or_else(|| self.models.get(&BuiltinModel::of(e.model)));
            let Some(draw) = draw else { continue };
            let rotation = if is_pickup(e.model) {
                Quat::from_rotation_y(self.time * 1.5)
            } else if e.rotation.is_finite() {
                e.rotation.normalize()
            } else {
                Quat::IDENTITY
            };
            let model = Mat4::from_rotation_translation(rotation, e.position) * draw.local;
            let prev = self.previous.get(&e.id).copied().unwrap_or(model);
            self.current.insert(e.id, model);
            let object = self.objects.len() as u32;
            let mut transform = ObjectTransform::new(model, prev);
            if let Some(rig) = &draw.rig {
                let mut a = self.animated.remove(&e.id).unwrap_or_else(|| Animated {
                    playing: Playing::new(e.animation, e.animation_start),
                    palette: Vec::new(),
                });
                a.playing.follow(e.animation, e.animation_start);
                self.palette.clear();
                rig.palette(&a.playing, clock.tick, clock.tick_rate, &mut self.palette);
                let first = self.joints.len() as u32;
                let count = self.palette.len();
                self.joints
                    .extend(self.palette.iter().map(Mat4::to_cols_array_2d));
                if a.palette.len() == count {
                    self.joints.extend_from_slice(&a.palette);
                } else {
                    self.joints
                        .extend_from_within(first as usize..first as usize + count);
                }
                a.palette.clear();
                a.palette
                    .extend_from_slice(&self.joints[first as usize..first as usize + count]);
                self.animated_next.insert(e.id, a);
                transform = transform.with_skin(first, count as u32);
            }
            self.objects.push(transform);
            for &(material, first_index, index_count) in &draw.parts {
                self.draws.push(DrawCmd {
                    mesh: draw.mesh,
                    material,
                    first_index,
                    index_count,
                    object,
                });
            }
            if e.model == ModelKind::Projectile {
                self.lights.push(point_light(
                    "projectile",
                    e.position,
                    [1.0, 0.5, 0.2],
                    4.0,
                    5.0,
                ));
            }
        }
        std::mem::swap(&mut self.previous, &mut self.current);
        std::mem::swap(&mut self.animated, &mut self.animated_next);
        for f in &self.flashes {
            let fade = 1.0 - ((self.time - f.born) / f.life).clamp(0.0, 1.0);
            self.lights.push(point_light(
                "flash",
                f.position,
                f.color,
                f.intensity * fade,
                f.range,
            ));
        }
        self.instances.clear();
        self.particles.instances(eye, &mut self.instances);
    }

    /// Marks a body of the last build (a demo's marked body) seen from `eye`: a strong red
    /// light between it and the camera and one above it, so the side facing the viewer glows
    /// whatever the map's lighting (or the lack of it, in a void).
    pub fn highlight(&mut self, position: Vec3, eye: Vec3) {
        if !(position.is_finite() && eye.is_finite()) {
            return;
        }
        let toward = (eye - position).normalize_or(Vec3::Z);
        self.lights.push(point_light(
            "highlight",
            position + toward * 1.3 + Vec3::Y * 0.4,
            [1.0, 0.12, 0.08],
            30.0,
            5.0,
        ));
        self.lights.push(point_light(
            "highlight-top",
            position + Vec3::Y * 1.8,
            [1.0, 0.15, 0.1],
            20.0,
            4.0,
        ));
    }

    /// The draws of the last [`WorldView::build`] (static world draws come from the octree).
    pub fn draws(&self) -> &[DrawCmd] {
        &self.draws
    }

    /// Object transforms of the last build; 0 is the static world.
    pub fn objects(&self) -> &[ObjectTransform] {
        &self.objects
    }

    /// The joint palettes of the last build's skinned objects.
    pub fn joints(&self) -> &[JointMatrix] {
        &self.joints
    }

    /// The frame the last [`WorldView::build`] describes (the map, its octree, the draws,
    /// objects, palettes and lights), seen by `camera` with `env`, the HUD and `features`.
    pub fn frame_desc<'a>(
        &'a self,
        camera: Camera,
        env: FrameEnv,
        hud: Option<&'a HudLayer>,
        debug_view: Option<DebugView>,
        features: Features,
    ) -> FrameDesc<'a> {
        FrameDesc {
            camera,
            env,
            scene: &self.gpu,
            octree: Some(&self.map.static_octree),
            draws: &self.draws,
            objects: &self.objects,
            joints: &self.joints,
            lights: &self.lights,
            hud,
            debug_view,
            features,
        }
    }

    /// The map's lights plus the entities' and effects' lights of the last build.
    pub fn lights(&self) -> &[Light] {
        &self.lights
    }

    /// The particle instances of the last [`WorldView::build`].
    pub fn particle_instances(&self) -> &[ParticleInstance] {
        &self.instances
    }
}

fn point_light(name: &str, position: Vec3, color: [f32; 3], intensity: f32, range: f32) -> Light {
    Light {
        name: name.into(),
        kind: LightKind::Point,
        color,
        intensity,
        range: Some(range),
        position: position.to_array(),
        direction: [0.0, -1.0, 0.0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_map_resolves_by_digest_and_a_wrong_file_is_a_mismatch() {
        let digest = engine_content::default_map_ref().digest_hex();
        let map = resolve_map("arena.glb", &digest, None).unwrap();
        assert_eq!(hex(&map.scene.digest), digest);
        assert_eq!(map.physics.digest_hex(), digest);
        match resolve_map("other.glb", &"ab".repeat(32), None) {
            Err(MapLoadError::Missing { name, .. }) => assert_eq!(name, "other.glb"),
            other => panic!("{other:?}"),
        }
        // A local copy of the default map claimed to be a different map.
        let dir = std::env::temp_dir().join(format!("resolve-map-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("arena.glb");
        std::fs::write(&file, engine_content::DEFAULT_MAP_GLB).unwrap();
        let wanted = "cd".repeat(32);
        match resolve_map("arena.glb", &wanted, Some(&file)) {
            Err(e @ MapLoadError::Mismatch { .. }) => {
                let m = e.to_string();
                assert!(m.contains(&wanted) && m.contains(&digest), "{m}");
            }
            other => panic!("{other:?}"),
        }
        // The same file with the right digest loads.
        assert!(resolve_map("arena.glb", &digest, Some(&file)).is_ok());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
