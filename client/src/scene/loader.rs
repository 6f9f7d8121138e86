//! glTF → [`RenderScene`]: the document and buffers come from `engine-content` (same container,
//! validation and URI rules as the physics loader); this module reads the render attributes
//! (bounds-checked, finite-checked), flattens the node tree (static geometry baked into one mesh
//! in scene space, entity meshes kept in their entity's space), turns materials and their
//! `extras` into [`Material`]s, decodes each used image once per usage with its mip chain, and
//! collects `KHR_lights_punctual` lights.

use std::collections::HashMap;

use glam::{Mat3, Mat4, Quat, Vec2, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::json::Value;
use gltf::mesh::Mode;
use gltf::texture::{MagFilter, MinFilter, WrappingMode};

use engine_content::{GltfFile, Light};

use super::error::SceneError;
use super::material::{
    AlphaMode, DEFAULT_DETAIL_SCALE, DiffuseAlpha, Material, specular_from_roughness,
};
use super::mesh::{Bounds, Mesh, Vertex, generate_normals, generate_tangents};
use super::octree::{OctreeConfig, RenderOctree};
use super::texture::{SamplerInfo, Texture, TextureUsage, decode_rgba8};
use super::{EntityMesh, RenderScene};

/// Deepest node nesting accepted.
const MAX_NODE_DEPTH: usize = 256;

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
    };
    for m in gltf.document.materials() {
        let mat = l.material(&m)?;
        l.materials.push(mat);
    }
    let doc = &gltf.document;
    let scene = doc
        .default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| SceneError::NoScene {
            file: l.file.to_owned(),
        })?;
    l.walk(&scene)?;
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
}

/// Vertices and material-tagged triangles being gathered for one mesh.
#[derive(Debug, Default)]
struct Builder {
    vertices: Vec<Vertex>,
    tris: Vec<([u32; 3], u32)>,
}

impl Builder {
    fn finish(self, name: String) -> Mesh {
        Mesh::from_tagged(name, self.vertices, &self.tris)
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
}

/// Who receives a node's triangles.
#[derive(Clone, Copy)]
enum Owner {
    Static,
    /// Entity `index`; `rel` maps the node's space to the entity's space.
    Entity(usize),
}

fn node_label(node: &gltf::Node<'_>) -> String {
    node.name()
        .map_or_else(|| format!("node_{}", node.index()), str::to_owned)
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn extras_value(raw: &gltf::json::Extras) -> Option<Value> {
    let raw = raw.as_ref()?;
    gltf::json::deserialize::from_str::<Value>(raw.get()).ok()
}

impl<'a> Loader<'a> {
    fn walk(&mut self, scene: &gltf::Scene<'a>) -> Result<(), SceneError> {
        let mut visited = vec![false; self.gltf.document.nodes().len()];
        // (node, parent transform in scene space, owner, transform into the owner's space, depth)
        let mut stack: Vec<(gltf::Node<'a>, Mat4, Owner, Mat4, usize)> = scene
            .nodes()
            .map(|n| (n, Mat4::IDENTITY, Owner::Static, Mat4::IDENTITY, 0))
            .collect();
        stack.reverse();
        while let Some((node, parent_world, owner, parent_rel, depth)) = stack.pop() {
            let name = node_label(&node);
            let fail = |problem: String| SceneError::Node {
                file: self.file.to_owned(),
                node: node.index(),
                name: name.clone(),
                problem,
            };
            if std::mem::replace(&mut visited[node.index()], true) {
                return Err(fail(
                    "reached twice (nodes must form a tree without cycles or shared children)"
                        .to_owned(),
                ));
            }
            if depth > MAX_NODE_DEPTH {
                return Err(fail(format!("nested deeper than {MAX_NODE_DEPTH} levels")));
            }
            let local = local_matrix(&node).map_err(fail)?;
            let world = parent_world * local;
            if !world.is_finite() {
                return Err(fail("world transform is not finite".to_owned()));
            }
            if let Some(light) = node.light() {
                let light = make_light(&name, &light, &world).map_err(fail)?;
                self.lights.push(light);
            }
            let entity_kind = extras_value(node.extras())
                .and_then(|v| v.get("entity").and_then(Value::as_str).map(str::to_owned));
            let (owner, rel) = match (owner, entity_kind) {
                (Owner::Static, Some(kind)) => {
                    self.entities
                        .push((name.clone(), kind, world, Builder::default()));
                    (Owner::Entity(self.entities.len() - 1), Mat4::IDENTITY)
                }
                (Owner::Static, None) => (Owner::Static, world),
                (Owner::Entity(i), _) => (Owner::Entity(i), parent_rel * local),
            };
            if let Some(mesh) = node.mesh() {
                self.add_mesh(&mesh, rel, owner)?;
            }
            let children: Vec<_> = node.children().collect();
            for child in children.into_iter().rev() {
                stack.push((child, world, owner, rel, depth + 1));
            }
        }
        Ok(())
    }

    fn add_mesh(&mut self, mesh: &gltf::Mesh<'a>, m: Mat4, owner: Owner) -> Result<(), SceneError> {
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
        let mode = prim.mode();
        if !matches!(
            mode,
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
        ) {
            return Ok(None);
        }
        let Some(pos) = prim.get(&gltf::Semantic::Positions) else {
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
        let verts: Vec<u32> = match prim.indices() {
            Some(acc) => self.read_indices(&acc, &usage("indices"))?,
            None => {
                let count = u32::try_from(n).map_err(|_| SceneError::TooLarge {
                    file: self.file.to_owned(),
                    problem: format!("mesh {} has more than 2^32 vertices", mesh.index()),
                })?;
                (0..count).collect()
            }
        };
        if let Some(&bad) = verts.iter().find(|&&v| v as usize >= n) {
            return Err(self.prim_error(
                mesh,
                pi,
                format!("vertex index {bad} is out of range ({n} vertices)"),
            ));
        }
        let tris = engine_content::triangle_list(mode, &verts)
            .map_err(|problem| self.prim_error(mesh, pi, problem))?;
        let mut p = LocalPrim {
            positions,
            normals: Vec::new(),
            tangents: Vec::new(),
            uvs,
            tris,
            material: prim.material().index(),
        };
        match normals {
            Some(normals) => p.normals = normals,
            None => {
                // glTF: without NORMAL, shade flat. Unshare the corners, one normal per face.
                let corners: Vec<u32> = p.tris.iter().flatten().copied().collect();
                let tangents_in = tangents.as_ref();
                p.positions = corners.iter().map(|&v| p.positions[v as usize]).collect();
                p.uvs = corners.iter().map(|&v| p.uvs[v as usize]).collect();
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

    fn accessor_error(&self, acc: &gltf::Accessor<'_>, usage: &str, problem: String) -> SceneError {
        SceneError::Accessor {
            file: self.file.to_owned(),
            index: acc.index(),
            usage: usage.to_owned(),
            problem,
        }
    }

    /// The accessor's bytes from element 0 and its stride, range-checked against its view and
    /// buffer; `None` when it has no buffer view (all zeros).
    fn elements(
        &self,
        acc: &gltf::Accessor<'_>,
        usage: &str,
    ) -> Result<Option<(&'a [u8], usize)>, SceneError> {
        let buffers: &'a [Vec<u8>] = &self.gltf.buffers;
        engine_content::accessor_bytes(buffers, acc).map_err(|p| self.accessor_error(acc, usage, p))
    }

    /// `N`-component float vectors; with `allow_normalized`, also normalised unsigned
    /// byte/short components (texture coordinates). Every value must be finite.
    fn read_floats<const N: usize>(
        &self,
        acc: &gltf::Accessor<'_>,
        usage: &str,
        allow_normalized: bool,
    ) -> Result<Vec<[f32; N]>, SceneError> {
        let dims_ok = matches!(
            (N, acc.dimensions()),
            (2, Dimensions::Vec2) | (3, Dimensions::Vec3) | (4, Dimensions::Vec4)
        );
        let dt = acc.data_type();
        let type_ok = dt == DataType::F32
            || (allow_normalized && acc.normalized() && matches!(dt, DataType::U8 | DataType::U16));
        if !dims_ok || !type_ok {
            let expected = if allow_normalized {
                "FLOAT or normalized UNSIGNED_BYTE/UNSIGNED_SHORT"
            } else {
                "FLOAT"
            };
            return Err(self.accessor_error(
                acc,
                usage,
                format!(
                    "expected VEC{N} of {expected}, found {:?} of {dt:?}{}",
                    acc.dimensions(),
                    if acc.normalized() {
                        " (normalized)"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let Some((bytes, stride)) = self.elements(acc, usage)? else {
            return Ok(vec![[0.0; N]; acc.count()]);
        };
        let mut out = Vec::with_capacity(acc.count());
        for i in 0..acc.count() {
            let b = &bytes[i * stride..];
            let v: [f32; N] = std::array::from_fn(|c| match dt {
                DataType::U8 => f32::from(b[c]) / 255.0,
                DataType::U16 => f32::from(u16::from_le_bytes([b[2 * c], b[2 * c + 1]])) / 65535.0,
                _ => f32_at(b, 4 * c),
            });
            if !v.iter().all(|x| x.is_finite()) {
                return Err(self.accessor_error(
                    acc,
                    usage,
                    format!("element {i} {v:?} is not finite"),
                ));
            }
            out.push(v);
        }
        Ok(out)
    }

    fn read_indices(&self, acc: &gltf::Accessor<'_>, usage: &str) -> Result<Vec<u32>, SceneError> {
        let dt = acc.data_type();
        if acc.dimensions() != Dimensions::Scalar
            || !matches!(dt, DataType::U8 | DataType::U16 | DataType::U32)
        {
            return Err(self.accessor_error(
                acc,
                usage,
                format!(
                    "indices must be SCALAR of UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT, \
                     found {:?} of {dt:?}",
                    acc.dimensions()
                ),
            ));
        }
        let Some((bytes, stride)) = self.elements(acc, usage)? else {
            return Ok(vec![0; acc.count()]);
        };
        Ok((0..acc.count())
            .map(|i| {
                let b = &bytes[i * stride..];
                match dt {
                    DataType::U8 => u32::from(b[0]),
                    DataType::U16 => u32::from(u16::from_le_bytes([b[0], b[1]])),
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                }
            })
            .collect())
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
        match image.source() {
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

/// The node's local matrix; decomposed transforms must be finite with a unit quaternion.
fn local_matrix(node: &gltf::Node<'_>) -> Result<Mat4, String> {
    let m = match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => Mat4::from_cols_array_2d(&matrix),
        gltf::scene::Transform::Decomposed {
            translation,
            rotation,
            scale,
        } => {
            let all = translation.iter().chain(&rotation).chain(&scale);
            if !all.clone().all(|v| v.is_finite()) {
                return Err("transform is not finite".to_owned());
            }
            let q = Quat::from_array(rotation);
            if (q.length() - 1.0).abs() > 1e-3 {
                return Err(format!("rotation {rotation:?} is not a unit quaternion"));
            }
            Mat4::from_scale_rotation_translation(
                Vec3::from(scale),
                q.normalize(),
                Vec3::from(translation),
            )
        }
    };
    if m.is_finite() {
        Ok(m)
    } else {
        Err("matrix is not finite".to_owned())
    }
}

fn make_light(
    name: &str,
    light: &gltf::khr_lights_punctual::Light<'_>,
    world: &Mat4,
) -> Result<Light, String> {
    let (kind, color, intensity, range) = engine_content::light_properties(light)?;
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
