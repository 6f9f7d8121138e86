//! glTF → [`RenderScene`]: the render loader's visitor over `engine-content`'s glTF reader (the
//! same document, validation, URI rules, accessor reads and node walk as the physics loader).
//! This module keeps what only rendering needs: the render attributes (normals, texture
//! coordinates, tangents; finite-checked, generated where a file omits them), static geometry
//! baked into one mesh in scene space and entity meshes kept in their entity's space, materials
//! and their `extras`, each used image decoded once per usage with its mip chain, and
//! `KHR_lights_punctual` lights placed in single precision.

use std::collections::HashMap;

use glam::{Mat3, Mat4, Vec2, Vec3};
use gltf::json::Value;
use gltf::texture::{MagFilter, MinFilter, WrappingMode};

use engine_content::Light;
use engine_content::gltf_reader::accessors::{self, TriangleProblem};
use engine_content::gltf_reader::animation::{Skeleton, read_animations, read_skins};
use engine_content::gltf_reader::lights::light_properties;
use engine_content::gltf_reader::{
    GltfFile, NodeProblem, Visit, Visitor, default_scene, image_source, walk,
};

use super::error::SceneError;
use super::material::{
    AlphaMode, DEFAULT_DETAIL_SCALE, DiffuseAlpha, Material, specular_from_roughness,
};
use super::mesh::{Bounds, Mesh, SkinVertex, Vertex, generate_normals, generate_tangents};
use super::octree::{OctreeConfig, RenderOctree};
use super::texture::{SamplerInfo, Texture, TextureUsage, decode_rgba8};
use super::{EntityMesh, RenderScene, SceneAnimation};

/// The most joints all of a file's skins may have together (the joint palette of one drawn
/// model).
pub const MAX_PALETTE: usize = 1024;

/// Each skin's first palette entry.
fn palette_offsets(doc: &gltf::Document) -> Vec<u16> {
    let mut at = 0usize;
    doc.skins()
        .map(|s| {
            let first = at.min(usize::from(u16::MAX)) as u16;
            at += s.joints().count();
            first
        })
        .collect()
}

/// The document's skins and animations, read and validated (none when it has neither).
fn read_animation(gltf: &GltfFile) -> Result<Option<SceneAnimation>, SceneError> {
    let doc = &gltf.document;
    if doc.skins().len() == 0 && doc.animations().len() == 0 {
        return Ok(None);
    }
    let err = |problem: String| SceneError::Animation {
        file: gltf.source.clone(),
        problem,
    };
    let skins = read_skins(doc, &gltf.buffers).map_err(err)?;
    let palette: usize = skins.iter().map(|s| s.joints.len()).sum();
    if palette > MAX_PALETTE {
        return Err(err(format!(
            "its skins have {palette} joints together (at most {MAX_PALETTE})"
        )));
    }
    Ok(Some(SceneAnimation {
        skeleton: Skeleton::new(doc).map_err(err)?,
        skins,
        clips: read_animations(doc, &gltf.buffers).map_err(err)?,
    }))
}

/// Loads a render scene from a parsed glTF document.
pub fn load_scene(gltf: &GltfFile, config: &OctreeConfig) -> Result<RenderScene, SceneError> {
    let mut l = Loader {
        file: &gltf.source,
        gltf,
        prims: vec![None; gltf.document.meshes().len()],
        images: vec![None; gltf.document.images().len()],
        texture_slots: HashMap::new(),
        textures: Vec::new(),
        materials: Vec::new(),
        default_material: None,
        lights: Vec::new(),
        entities: Vec::new(),
        statics: Builder::default(),
        palette_offsets: palette_offsets(&gltf.document),
    };
    for m in gltf.document.materials() {
        let mat = l.material(&m)?;
        l.materials.push(mat);
    }
    let doc = &gltf.document;
    let scene = default_scene(doc).ok_or_else(|| SceneError::NoScene {
        file: l.file.to_owned(),
    })?;
    walk(doc, &scene, (Owner::Static, Mat4::IDENTITY), &mut l)?;
    let animation = read_animation(gltf)?;
    let extras_err = |problem: String| SceneError::SceneExtras {
        file: l.file.to_owned(),
        problem,
    };
    let raw = scene.extras().as_ref().map(|r| r.get());
    let extras = super::environment::extras_object(raw).map_err(extras_err)?;
    let environment =
        super::environment::environment(extras.as_ref(), &l.lights).map_err(extras_err)?;
    if let Some(i) = l.default_material {
        debug_assert_eq!(i as usize, l.materials.len());
        l.materials.push(Material::default_material());
    }
    let Loader {
        statics,
        entities,
        materials,
        textures,
        lights,
        file,
        ..
    } = l;
    let static_mesh = statics.finish("static".to_owned());
    let mut bounds = static_mesh.bounds.unwrap_or(Bounds::EMPTY);
    let entities: Vec<EntityMesh> = entities
        .into_iter()
        .filter_map(|(name, kind, transform, b)| {
            let mesh = b.finish(name.clone());
            let mb = mesh.bounds?;
            for i in 0..8 {
                let corner = Vec3::new(
                    if i & 1 == 1 { mb.max.x } else { mb.min.x },
                    if i & 2 == 2 { mb.max.y } else { mb.min.y },
                    if i & 4 == 4 { mb.max.z } else { mb.min.z },
                );
                bounds.include(transform.transform_point3(corner));
            }
            Some(EntityMesh {
                name,
                kind,
                transform,
                mesh,
            })
        })
        .collect();
    if bounds.is_empty() {
        return Err(SceneError::NoGeometry {
            file: file.to_owned(),
        });
    }
    let static_octree = RenderOctree::build(&static_mesh, config);
    Ok(RenderScene {
        source: gltf.source.clone(),
        digest: gltf.digest,
        static_mesh,
        static_octree,
        entities,
        materials,
        textures,
        lights,
        bounds,
        environment,
        animation,
    })
}

/// A primitive's attributes in its mesh's local space.
#[derive(Debug, Clone)]
struct LocalPrim {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    tangents: Vec<[f32; 4]>,
    uvs: Vec<Vec2>,
    tris: Vec<[u32; 3]>,
    material: Option<usize>,
    /// `JOINTS_0` (indices into the node's skin) and `WEIGHTS_0` (normalised to sum 1), when
    /// the primitive has them.
    skin: Option<Vec<SkinVertex>>,
}

/// Vertices and material-tagged triangles being gathered for one mesh.
#[derive(Debug, Default)]
struct Builder {
    vertices: Vec<Vertex>,
    tris: Vec<([u32; 3], u32)>,
    /// Empty until a skinned primitive arrives; then one per vertex (zero weights for rigid
    /// ones).
    skin: Vec<SkinVertex>,
}

impl Builder {
    fn finish(self, name: String) -> Mesh {
        let mut mesh = Mesh::from_tagged(name, self.vertices, &self.tris);
        mesh.skin = self.skin;
        mesh
    }
}

type Decoded = Result<(u32, u32, Vec<u8>), String>;

struct Loader<'a> {
    file: &'a str,
    gltf: &'a GltfFile,
    prims: Vec<Option<Vec<LocalPrim>>>,
    images: Vec<Option<Decoded>>,
    texture_slots: HashMap<(usize, TextureUsage), usize>,
    textures: Vec<Texture>,
    materials: Vec<Material>,
    /// Index the default material will get, once a primitive needs it.
    default_material: Option<u32>,
    lights: Vec<Light>,
    entities: Vec<(String, String, Mat4, Builder)>,
    statics: Builder,
    /// Each skin's first entry in the file's joint palette (its skins' joints, skin after skin).
    palette_offsets: Vec<u16>,
}

/// Who receives a node's triangles.
#[derive(Clone, Copy)]
enum Owner {
    Static,
    /// Entity `index` (the walk's context carries the transform into its space beside it).
    Entity(usize),
}

fn extras_value(raw: &gltf::json::Extras) -> Option<Value> {
    let raw = raw.as_ref()?;
    gltf::json::deserialize::from_str::<Value>(raw.get()).ok()
}

impl<'a> Visitor<'a> for Loader<'a> {
    type Matrix = Mat4;
    /// The owner of the node's triangles and the transform into the owner's space.
    type Context = (Owner, Mat4);
    type Error = SceneError;

    fn enter(
        &mut self,
        visit: &Visit<'a, Mat4, (Owner, Mat4)>,
    ) -> Result<(Owner, Mat4), SceneError> {
        let Visit {
            node,
            name,
            local,
            world,
            parent: (owner, parent_rel),
            ..
        } = visit;
        if let Some(light) = node.light() {
            let light = make_light(name, &light, world)
                .map_err(|problem| self.bad_node(node, name, problem))?;
            self.lights.push(light);
        }
        let entity_kind = extras_value(node.extras())
            .and_then(|v| v.get("entity").and_then(Value::as_str).map(str::to_owned));
        let (owner, rel) = match (*owner, entity_kind) {
            (Owner::Static, Some(kind)) => {
                self.entities
                    .push((name.clone(), kind, *world, Builder::default()));
                (Owner::Entity(self.entities.len() - 1), Mat4::IDENTITY)
            }
            (Owner::Static, None) => (Owner::Static, *world),
            (Owner::Entity(i), _) => (Owner::Entity(i), *parent_rel * *local),
        };
        if let Some(mesh) = node.mesh() {
            // glTF: a skinned mesh's vertices are in bind space; its joints place it, not its
            // node's transform.
            let skin = node.skin().map(|s| s.index());
            let m = if skin.is_some() { Mat4::IDENTITY } else { rel };
            self.add_mesh(&mesh, m, owner, skin)?;
        }
        Ok((owner, rel))
    }

    fn node_error(&self, node: &gltf::Node<'a>, name: &str, problem: NodeProblem) -> SceneError {
        self.bad_node(node, name, problem.to_string())
    }
}

impl<'a> Loader<'a> {
    fn bad_node(&self, node: &gltf::Node<'_>, name: &str, problem: String) -> SceneError {
        SceneError::Node {
            file: self.file.to_owned(),
            node: node.index(),
            name: name.to_owned(),
            problem,
        }
    }

    fn add_mesh(
        &mut self,
        mesh: &gltf::Mesh<'a>,
        m: Mat4,
        owner: Owner,
        skin: Option<usize>,
    ) -> Result<(), SceneError> {
        let skin = skin.map(|s| {
            let joints = self
                .gltf
                .document
                .skins()
                .nth(s)
                .map_or(0, |k| k.joints().count());
            (self.palette_offsets.get(s).copied().unwrap_or(0), joints)
        });
        if self.prims[mesh.index()].is_none() {
            let mut prims = Vec::new();
            for prim in mesh.primitives() {
                if let Some(p) = self.local_prim(mesh, &prim)? {
                    prims.push(p);
                }
            }
            self.prims[mesh.index()] = Some(prims);
        }
        let normal_m = Mat3::from_mat4(m).inverse().transpose();
        let linear = Mat3::from_mat4(m);
        let flip = linear.determinant() < 0.0;
        let file = self.file;
        let prim_count = self.prims[mesh.index()].as_ref().map_or(0, Vec::len);
        for p in 0..prim_count {
            let material = match self.prims[mesh.index()]
                .as_ref()
                .and_then(|v| v[p].material)
            {
                Some(i) => i as u32,
                None => *self
                    .default_material
                    .get_or_insert(self.materials.len() as u32),
            };
            let prim = &self.prims[mesh.index()].as_ref().expect("built above")[p];
            let target = match owner {
                Owner::Static => &mut self.statics,
                Owner::Entity(i) => &mut self.entities[i].3,
            };
            let base = target.vertices.len();
            if base + prim.positions.len() > u32::MAX as usize {
                return Err(SceneError::TooLarge {
                    file: file.to_owned(),
                    problem: "more than 2^32 vertices".to_owned(),
                });
            }
            for i in 0..prim.positions.len() {
                let pos = m.transform_point3(prim.positions[i]);
                let n = (normal_m * prim.normals[i])
                    .try_normalize()
                    .unwrap_or(prim.normals[i]);
                let t4 = prim.tangents[i];
                let t = linear * Vec3::new(t4[0], t4[1], t4[2]);
                let t = (t - n * n.dot(t))
                    .try_normalize()
                    .unwrap_or_else(|| n.any_orthonormal_vector());
                let w = if flip { -t4[3] } else { t4[3] };
                if !pos.is_finite() {
                    return Err(SceneError::Primitive {
                        file: file.to_owned(),
                        mesh: mesh.index(),
                        name: mesh.name().unwrap_or("").to_owned(),
                        primitive: p,
                        problem: format!("vertex {i} is not finite after its node transform"),
                    });
                }
                target.vertices.push(Vertex {
                    position: pos.to_array(),
                    normal: n.to_array(),
                    tangent: [t.x, t.y, t.z, w],
                    uv: prim.uvs[i].to_array(),
                });
            }
            match (skin, &prim.skin) {
                (Some((offset, joints)), Some(sv)) => {
                    target.skin.resize(base, SkinVertex::default());
                    for (i, v) in sv.iter().enumerate() {
                        let bad = (0..4)
                            .find(|&k| v.weights[k] > 0.0 && usize::from(v.joints[k]) >= joints);
                        if let Some(k) = bad {
                            return Err(SceneError::Primitive {
                                file: file.to_owned(),
                                mesh: mesh.index(),
                                name: mesh.name().unwrap_or("").to_owned(),
                                primitive: p,
                                problem: format!(
                                    "vertex {i} names joint {} of a skin with {joints}",
                                    v.joints[k]
                                ),
                            });
                        }
                        target.skin.push(SkinVertex {
                            joints: v.joints.map(|j| j.saturating_add(offset)),
                            weights: v.weights,
                        });
                    }
                }
                _ if !target.skin.is_empty() => {
                    target
                        .skin
                        .resize(target.vertices.len(), SkinVertex::default());
                }
                _ => {}
            }
            let b = base as u32;
            target.tris.extend(prim.tris.iter().map(|&[x, y, z]| {
                let t = if flip { [x, z, y] } else { [x, y, z] };
                (t.map(|v| v + b), material)
            }));
        }
        Ok(())
    }

    fn prim_error(&self, mesh: &gltf::Mesh<'_>, prim: usize, problem: String) -> SceneError {
        SceneError::Primitive {
            file: self.file.to_owned(),
            mesh: mesh.index(),
            name: mesh.name().unwrap_or("").to_owned(),
            primitive: prim,
            problem,
        }
    }

    /// The primitive's triangles and attributes; `None` for point and line primitives and
    /// primitives without positions (which glTF says to skip).
    fn local_prim(
        &self,
        mesh: &gltf::Mesh<'_>,
        prim: &gltf::Primitive<'_>,
    ) -> Result<Option<LocalPrim>, SceneError> {
        let Some(pos) = accessors::triangle_positions(prim) else {
            return Ok(None);
        };
        let pi = prim.index();
        let usage = |what: &str| format!("mesh {} primitive {pi} {what}", mesh.index());
        let positions: Vec<Vec3> = self
            .read_floats::<3>(&pos, &usage("POSITION"), false)?
            .into_iter()
            .map(Vec3::from)
            .collect();
        let n = positions.len();
        let check_count = |what: &str, count: usize| {
            if count == n {
                Ok(())
            } else {
                Err(self.prim_error(
                    mesh,
                    pi,
                    format!("{what} has {count} elements but POSITION has {n}"),
                ))
            }
        };
        let normals = match prim.get(&gltf::Semantic::Normals) {
            Some(acc) => {
                let v = self.read_floats::<3>(&acc, &usage("NORMAL"), false)?;
                check_count("NORMAL", v.len())?;
                Some(
                    v.into_iter()
                        .map(|a| Vec3::from(a).try_normalize().unwrap_or(Vec3::Y))
                        .collect::<Vec<_>>(),
                )
            }
            None => None,
        };
        let uvs = match prim.get(&gltf::Semantic::TexCoords(0)) {
            Some(acc) => {
                let v = self.read_floats::<2>(&acc, &usage("TEXCOORD_0"), true)?;
                check_count("TEXCOORD_0", v.len())?;
                v.into_iter().map(Vec2::from).collect()
            }
            None => vec![Vec2::ZERO; n],
        };
        let tangents = match prim.get(&gltf::Semantic::Tangents) {
            Some(acc) => {
                let v = self.read_floats::<4>(&acc, &usage("TANGENT"), false)?;
                check_count("TANGENT", v.len())?;
                Some(
                    v.into_iter()
                        .map(|[x, y, z, w]| [x, y, z, if w < 0.0 { -1.0 } else { 1.0 }])
                        .collect::<Vec<_>>(),
                )
            }
            None => None,
        };
        let skin = match (
            prim.get(&gltf::Semantic::Joints(0)),
            prim.get(&gltf::Semantic::Weights(0)),
        ) {
            (Some(j), Some(w)) => {
                let joints = accessors::read_joints(&self.gltf.buffers, &j)
                    .map_err(|p| self.accessor_error(j.index(), &usage("JOINTS_0"), p))?;
                check_count("JOINTS_0", joints.len())?;
                let weights = self.read_floats::<4>(&w, &usage("WEIGHTS_0"), true)?;
                check_count("WEIGHTS_0", weights.len())?;
                let mut out = Vec::with_capacity(n);
                for (i, (joints, w)) in joints.into_iter().zip(weights).enumerate() {
                    if w.iter().any(|&x| x < 0.0) {
                        return Err(self.prim_error(
                            mesh,
                            pi,
                            format!("vertex {i} has a negative weight {w:?}"),
                        ));
                    }
                    let sum: f32 = w.iter().sum();
                    let weights = if sum > 1e-6 {
                        w.map(|x| x / sum)
                    } else {
                        [0.0; 4]
                    };
                    out.push(SkinVertex { joints, weights });
                }
                Some(out)
            }
            (None, None) => None,
            (Some(_), None) | (None, Some(_)) => {
                return Err(self.prim_error(
                    mesh,
                    pi,
                    "JOINTS_0 and WEIGHTS_0 come together: one is missing".to_owned(),
                ));
            }
        };
        let tris =
            accessors::primitive_triangles(&self.gltf.buffers, prim, n).map_err(|problem| {
                match problem {
                    TriangleProblem::Indices { accessor, problem } => {
                        self.accessor_error(accessor, &usage("indices"), problem)
                    }
                    TriangleProblem::TooManyVertices => SceneError::TooLarge {
                        file: self.file.to_owned(),
                        problem: format!("mesh {} has more than 2^32 vertices", mesh.index()),
                    },
                    TriangleProblem::IndexOutOfRange { value } => self.prim_error(
                        mesh,
                        pi,
                        format!("vertex index {value} is out of range ({n} vertices)"),
                    ),
                    TriangleProblem::Primitive(problem) => self.prim_error(mesh, pi, problem),
                }
            })?;
        let mut p = LocalPrim {
            positions,
            normals: Vec::new(),
            tangents: Vec::new(),
            uvs,
            tris,
            material: prim.material().index(),
            skin,
        };
        match normals {
            Some(normals) => p.normals = normals,
            None => {
                // glTF: without NORMAL, shade flat. Unshare the corners, one normal per face.
                let corners: Vec<u32> = p.tris.iter().flatten().copied().collect();
                let tangents_in = tangents.as_ref();
                p.positions = corners.iter().map(|&v| p.positions[v as usize]).collect();
                p.uvs = corners.iter().map(|&v| p.uvs[v as usize]).collect();
                if let Some(s) = &p.skin {
                    p.skin = Some(corners.iter().map(|&v| s[v as usize]).collect());
                }
                let flat_tangents: Option<Vec<[f32; 4]>> =
                    tangents_in.map(|t| corners.iter().map(|&v| t[v as usize]).collect());
                p.tris = (0..p.tris.len() as u32)
                    .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
                    .collect();
                p.normals = generate_normals(&p.positions, &p.tris);
                if let Some(t) = flat_tangents {
                    p.tangents = t;
                }
            }
        }
        if p.tangents.is_empty() {
            p.tangents = match tangents {
                Some(t) if t.len() == p.positions.len() => t,
                _ => generate_tangents(&p.positions, &p.normals, &p.uvs, &p.tris),
            };
        }
        Ok(Some(p))
    }

    fn accessor_error(&self, index: usize, usage: &str, problem: String) -> SceneError {
        SceneError::Accessor {
            file: self.file.to_owned(),
            index,
            usage: usage.to_owned(),
            problem,
        }
    }

    /// `N`-component float vectors (see [`accessors::read_floats`]), every value finite.
    fn read_floats<const N: usize>(
        &self,
        acc: &gltf::Accessor<'_>,
        usage: &str,
        allow_normalized: bool,
    ) -> Result<Vec<[f32; N]>, SceneError> {
        let v = accessors::read_floats::<N, _>(&self.gltf.buffers, acc, allow_normalized)
            .map_err(|p| self.accessor_error(acc.index(), usage, p))?;
        if let Some((i, bad)) = accessors::first_non_finite(&v) {
            return Err(self.accessor_error(
                acc.index(),
                usage,
                format!("element {i} {bad:?} is not finite"),
            ));
        }
        Ok(v)
    }

    fn material(&mut self, m: &gltf::Material<'a>) -> Result<Material, SceneError> {
        let index = m.index().unwrap_or(0);
        let name = m
            .name()
            .map_or_else(|| format!("material_{index}"), str::to_owned);
        let fail = |problem: String| SceneError::Material {
            file: self.file.to_owned(),
            material: index,
            name: name.clone(),
            problem,
        };
        let extras = match extras_value(m.extras()) {
            None => Value::Null,
            Some(v @ (Value::Null | Value::Object(_))) => v,
            Some(other) => return Err(fail(format!("extras is not an object: {other}"))),
        };
        let number = |key: &str, min: f32, max: f32| -> Result<Option<f32>, SceneError> {
            match extras.get(key) {
                None => Ok(None),
                Some(v) => match v.as_f64() {
                    Some(x) if x.is_finite() && (min as f64..=max as f64).contains(&x) => {
                        Ok(Some(x as f32))
                    }
                    _ => Err(fail(format!(
                        "extras.{key} must be a number in [{min}, {max}], found {v}"
                    ))),
                },
            }
        };
        let pbr = m.pbr_metallic_roughness();
        let diffuse_color = pbr.base_color_factor();
        let emissive = m.emissive_factor();
        if !diffuse_color.iter().chain(&emissive).all(|v| v.is_finite()) {
            return Err(fail(
                "baseColorFactor or emissiveFactor is not finite".to_owned(),
            ));
        }
        let alpha_mode = match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Mask => AlphaMode::Mask {
                cutoff: m.alpha_cutoff().unwrap_or(0.5),
            },
            gltf::material::AlphaMode::Blend => AlphaMode::Blend,
        };
        let diffuse_alpha = match extras.get("diffuse_alpha") {
            None => match alpha_mode {
                AlphaMode::Opaque => DiffuseAlpha::Unused,
                _ => DiffuseAlpha::Opacity,
            },
            Some(Value::String(s)) if s == "emissive" => DiffuseAlpha::Emissive,
            Some(Value::String(s)) if s == "opacity" => DiffuseAlpha::Opacity,
            Some(Value::String(s)) if s == "none" => DiffuseAlpha::Unused,
            Some(v) => {
                return Err(fail(format!(
                    "extras.diffuse_alpha must be \"emissive\", \"opacity\" or \"none\", found {v}"
                )));
            }
        };
        if diffuse_alpha == DiffuseAlpha::Emissive && alpha_mode != AlphaMode::Opaque {
            return Err(fail(
                "extras.diffuse_alpha is \"emissive\" but alphaMode is not OPAQUE (the alpha \
                 channel cannot be both glow and opacity)"
                    .to_owned(),
            ));
        }
        let (fallback_spec, fallback_index) = specular_from_roughness(pbr.roughness_factor());
        let specular = number("specular", 0.0, 1.0)?.unwrap_or(fallback_spec);
        let exponent_index = match extras.get("exponent_index") {
            None => fallback_index,
            Some(v) => match v.as_u64() {
                Some(i @ 0..=3) => i as u8,
                _ => {
                    return Err(fail(format!(
                        "extras.exponent_index must be an integer 0..=3, found {v}"
                    )));
                }
            },
        };
        let detail_texture = match extras.get("detail_texture") {
            None => None,
            Some(v) => {
                let count = self.gltf.document.textures().len();
                match v.as_u64() {
                    Some(i) if (i as usize) < count => {
                        Some(self.texture(i as usize, TextureUsage::Detail)?)
                    }
                    _ => {
                        return Err(fail(format!(
                            "extras.detail_texture must be a texture index below {count}, found \
                             {v}"
                        )));
                    }
                }
            }
        };
        let detail_scale = number("detail_scale", 1e-6, 1e6)?.unwrap_or(DEFAULT_DETAIL_SCALE);
        let height_scale = number("height_scale", 0.0, 10.0)?.unwrap_or(0.0);
        let detail_height_scale = number("detail_height_scale", 0.0, 10.0)?.unwrap_or(0.0);
        let diffuse_texture = match pbr.base_color_texture() {
            Some(info) => Some(self.texture_info(&info, TextureUsage::Diffuse, &name)?),
            None => None,
        };
        let (normal_texture, normal_scale) = match m.normal_texture() {
            Some(n) => {
                if n.tex_coord() != 0 {
                    tracing::warn!(material = %name, "normal map uses TEXCOORD_{}; TEXCOORD_0 is sampled", n.tex_coord());
                }
                let scale = n.scale();
                if !scale.is_finite() {
                    return Err(fail("normalTexture.scale is not finite".to_owned()));
                }
                (
                    Some(self.texture(n.texture().index(), TextureUsage::Normal)?),
                    scale,
                )
            }
            None => (None, 1.0),
        };
        let emissive_texture = match m.emissive_texture() {
            Some(info) => Some(self.texture_info(&info, TextureUsage::Emissive, &name)?),
            None => None,
        };
        Ok(Material {
            name,
            diffuse_color,
            diffuse_texture,
            diffuse_alpha,
            normal_texture,
            normal_scale,
            height_scale,
            detail_texture,
            detail_scale,
            detail_height_scale,
            emissive,
            emissive_texture,
            specular,
            exponent_index,
            alpha_mode,
            double_sided: m.double_sided(),
        })
    }

    fn texture_info(
        &mut self,
        info: &gltf::texture::Info<'a>,
        usage: TextureUsage,
        material: &str,
    ) -> Result<usize, SceneError> {
        if info.tex_coord() != 0 {
            tracing::warn!(
                material,
                "texture uses TEXCOORD_{}; TEXCOORD_0 is sampled",
                info.tex_coord()
            );
        }
        self.texture(info.texture().index(), usage)
    }

    /// The index in `textures` of glTF texture `index` decoded for `usage` (decoded once).
    fn texture(&mut self, index: usize, usage: TextureUsage) -> Result<usize, SceneError> {
        if let Some(&slot) = self.texture_slots.get(&(index, usage)) {
            return Ok(slot);
        }
        let doc = &self.gltf.document;
        let tex = doc
            .textures()
            .nth(index)
            .expect("texture indices are validated");
        let image = tex.source();
        let image_index = image.index();
        let image_name = image
            .name()
            .map_or_else(|| format!("image_{image_index}"), str::to_owned);
        if self.images[image_index].is_none() {
            let decoded = self
                .image_bytes(&image)
                .and_then(|(bytes, mime)| decode_rgba8(&bytes, mime.as_deref()));
            self.images[image_index] = Some(decoded);
        }
        let (w, h, rgba) = match self.images[image_index].as_ref().expect("decoded above") {
            Ok((w, h, rgba)) => (*w, *h, rgba.clone()),
            Err(problem) => {
                return Err(SceneError::Image {
                    file: self.file.to_owned(),
                    image: image_index,
                    name: image_name,
                    problem: problem.clone(),
                });
            }
        };
        let name = tex
            .name()
            .map(str::to_owned)
            .unwrap_or_else(|| image_name.clone());
        let sampler = sampler_info(&tex.sampler());
        let texture = Texture::from_rgba8(name, image_index, usage, w, h, rgba, sampler);
        self.textures.push(texture);
        let slot = self.textures.len() - 1;
        self.texture_slots.insert((index, usage), slot);
        Ok(slot)
    }

    /// An image's encoded bytes and MIME type.
    fn image_bytes(&self, image: &gltf::Image<'_>) -> Result<(Vec<u8>, Option<String>), String> {
        match image_source(&self.gltf.document, image)? {
            gltf::image::Source::View { view, mime_type } => {
                let buffer = self
                    .gltf
                    .buffers
                    .get(view.buffer().index())
                    .ok_or("its buffer does not exist")?;
                let end = view.offset().checked_add(view.length());
                let bytes = end
                    .and_then(|e| buffer.get(view.offset()..e))
                    .ok_or_else(|| {
                        format!(
                            "buffer view {} (offset {}, length {}) reaches past the end of its \
                             buffer ({} bytes)",
                            view.index(),
                            view.offset(),
                            view.length(),
                            buffer.len()
                        )
                    })?;
                Ok((bytes.to_vec(), Some(mime_type.to_owned())))
            }
            gltf::image::Source::Uri { uri, mime_type } => {
                let bytes = self.gltf.read_uri(uri)?;
                let mime = mime_type.map(str::to_owned).or_else(|| {
                    uri.strip_prefix("data:")
                        .and_then(|r| r.split_once(';'))
                        .map(|(m, _)| m.to_owned())
                        .filter(|m| !m.is_empty() && m != "application/octet-stream")
                });
                Ok((bytes, mime))
            }
        }
    }
}

fn sampler_info(s: &gltf::texture::Sampler<'_>) -> SamplerInfo {
    let wrap = |w: WrappingMode| match w {
        WrappingMode::ClampToEdge => wgpu::AddressMode::ClampToEdge,
        WrappingMode::MirroredRepeat => wgpu::AddressMode::MirrorRepeat,
        WrappingMode::Repeat => wgpu::AddressMode::Repeat,
    };
    let mag_filter = match s.mag_filter() {
        Some(MagFilter::Nearest) => wgpu::FilterMode::Nearest,
        _ => wgpu::FilterMode::Linear,
    };
    let (min_filter, mipmap_filter, mipmaps) = match s.min_filter() {
        Some(MinFilter::Nearest) => (
            wgpu::FilterMode::Nearest,
            wgpu::MipmapFilterMode::Nearest,
            false,
        ),
        Some(MinFilter::Linear) => (
            wgpu::FilterMode::Linear,
            wgpu::MipmapFilterMode::Nearest,
            false,
        ),
        Some(MinFilter::NearestMipmapNearest) => (
            wgpu::FilterMode::Nearest,
            wgpu::MipmapFilterMode::Nearest,
            true,
        ),
        Some(MinFilter::LinearMipmapNearest) => (
            wgpu::FilterMode::Linear,
            wgpu::MipmapFilterMode::Nearest,
            true,
        ),
        Some(MinFilter::NearestMipmapLinear) => (
            wgpu::FilterMode::Nearest,
            wgpu::MipmapFilterMode::Linear,
            true,
        ),
        Some(MinFilter::LinearMipmapLinear) | None => (
            wgpu::FilterMode::Linear,
            wgpu::MipmapFilterMode::Linear,
            true,
        ),
    };
    SamplerInfo {
        address_u: wrap(s.wrap_s()),
        address_v: wrap(s.wrap_t()),
        mag_filter,
        min_filter,
        mipmap_filter,
        mipmaps,
    }
}

fn make_light(
    name: &str,
    light: &gltf::khr_lights_punctual::Light<'_>,
    world: &Mat4,
) -> Result<Light, String> {
    let (kind, color, intensity, range) = light_properties(light)?;
    let direction = world
        .transform_vector3(Vec3::NEG_Z)
        .try_normalize()
        .ok_or("the node transform collapses its -Z axis (light direction)")?;
    Ok(Light {
        name: name.to_owned(),
        kind,
        color,
        intensity,
        range,
        position: world.transform_point3(Vec3::ZERO).to_array(),
        direction: direction.to_array(),
    })
}
