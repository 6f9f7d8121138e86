//! glTF 2.0 (GLB, or JSON with data: URIs or external buffers) → `MapData`: buffer resolution,
//! bounds-checked accessor reads, the scene walk with node transforms, and the split into
//! static world triangles, named features, entity markers and lights.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use gltf::accessor::{DataType, Dimensions};
use gltf::buffer::Source;
use gltf::khr_lights_punctual::Kind;
use gltf::mesh::Mode;
use sha2::{Digest as _, Sha256};

use crate::entities;
use crate::error::MapError;
use crate::geometry::{self, Mat4};
use crate::glb;
use crate::map::{Aabb, EntityMarker, Feature, Light, LightKind, MapData, TriMesh};

/// Accessors without a buffer view are all zeros; refuse absurd counts for them instead of
/// allocating without bound.
const MAX_ZERO_FILLED_ELEMENTS: usize = 1 << 20;

/// Parses a map from memory: a GLB file, or a JSON glTF whose buffers are data: URIs.
/// `source` names the map in errors and in `MapData::source`.
pub fn load_map_bytes(source: &str, bytes: &[u8]) -> Result<MapData, MapError> {
    load(source, bytes, None)
}

/// Reads and parses a map file: `.glb`, or `.gltf` whose external buffers are resolved
/// relative to the file's directory (data: URIs work too).
pub fn load_map_file(path: &Path) -> Result<MapData, MapError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|error| MapError::Io {
        file: file.clone(),
        error,
    })?;
    let base = path.parent().unwrap_or_else(|| Path::new(""));
    load(&file, &bytes, Some(base))
}

/// A parsed and validated glTF document with every buffer resolved, for loaders that read more
/// of a file than [`MapData`] holds (the client's render loader: materials, images, vertex
/// attributes). Buffers are bounds-checked against their declared `byteLength`.
#[derive(Debug)]
pub struct GltfFile {
    /// Names the file in errors.
    pub source: String,
    pub document: gltf::Document,
    /// `buffers[i]` holds at least `document.buffers()[i].length()` bytes.
    pub buffers: Vec<Vec<u8>>,
    /// SHA-256 of the file bytes and any external buffers, as in [`MapData::digest`].
    pub digest: [u8; 32],
    base: Option<PathBuf>,
}

impl GltfFile {
    /// The bytes a URI reference names: a base64 `data:` URI, or (for files opened with
    /// [`open_gltf_file`]) a relative path resolved against the file's directory.
    pub fn read_uri(&self, uri: &str) -> Result<Vec<u8>, String> {
        if uri.starts_with("data:") {
            return decode_data_uri(uri).map_err(|p| format!("data: uri is invalid: {p}"));
        }
        let base = self.base.as_deref().ok_or_else(|| {
            format!("uri '{uri}' names an external file, which cannot be resolved when loading from bytes")
        })?;
        let relative = external_path(uri).map_err(|p| format!("uri '{uri}' {p}"))?;
        std::fs::read(base.join(relative))
            .map_err(|e| format!("uri '{uri}' could not be read: {e}"))
    }
}

/// Parses and validates a glTF (GLB, or JSON with data: URIs) from memory and resolves its
/// buffers, with the same checks as [`load_map_bytes`].
pub fn open_gltf_bytes(source: &str, bytes: &[u8]) -> Result<GltfFile, MapError> {
    open(source, bytes, None)
}

/// Reads a glTF file and resolves its buffers (external ones relative to its directory).
pub fn open_gltf_file(path: &Path) -> Result<GltfFile, MapError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|error| MapError::Io {
        file: file.clone(),
        error,
    })?;
    let base = path.parent().unwrap_or_else(|| Path::new(""));
    open(&file, &bytes, Some(base))
}

fn open(file: &str, bytes: &[u8], base: Option<&Path>) -> Result<GltfFile, MapError> {
    let (doc, buffers, digest) = parse(file, bytes, base)?;
    Ok(GltfFile {
        source: file.to_owned(),
        document: doc,
        buffers: buffers.into_iter().map(Cow::into_owned).collect(),
        digest,
        base: base.map(Path::to_path_buf),
    })
}

/// A parsed document, its resolved buffers and the digest of everything read.
type Parsed<'a> = (gltf::Document, Vec<Cow<'a, [u8]>>, [u8; 32]);

fn parse<'a>(file: &str, bytes: &'a [u8], base: Option<&Path>) -> Result<Parsed<'a>, MapError> {
    let (json, bin) = if glb::is_glb(bytes) {
        let g = glb::split(file, bytes)?;
        (g.json, g.bin)
    } else if let Some(json) = json_text(bytes) {
        (json, None)
    } else {
        return Err(MapError::NotGltf {
            file: file.to_owned(),
            reason: "neither binary glTF (no 'glTF' magic) nor JSON glTF (does not start with \
                     '{')"
                .to_owned(),
        });
    };
    let root: gltf::json::Root = serde_json::from_slice(json).map_err(|error| MapError::Json {
        file: file.to_owned(),
        error,
    })?;
    validate(file, &root)?;
    let doc = gltf::Document::from_json_without_validation(root);
    let mut hasher = Sha256::new();
    hasher.update(bytes);
    let buffers = resolve_buffers(file, &doc, bin, base, &mut hasher)?;
    let digest: [u8; 32] = hasher.finalize().into();
    Ok((doc, buffers, digest))
}

fn load(file: &str, bytes: &[u8], base: Option<&Path>) -> Result<MapData, MapError> {
    let (doc, buffers, digest) = parse(file, bytes, base)?;

    let scene = doc
        .default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| MapError::NoScene {
            file: file.to_owned(),
        })?;
    let mut walker = Walker {
        file,
        buffers: &buffers,
        visited: vec![false; doc.nodes().len()],
        world: TriMesh::default(),
        features: Vec::new(),
        entities: Vec::new(),
        lights: Vec::new(),
    };
    walker.walk(&scene)?;
    let Walker {
        world,
        features,
        mut entities,
        lights,
        ..
    } = walker;
    let Some(mut bounds) = world.bounds() else {
        return Err(MapError::NoGeometry {
            file: file.to_owned(),
        });
    };
    for e in &mut entities {
        if e.mesh.as_ref().is_some_and(TriMesh::is_empty) {
            e.mesh = None;
        }
        bounds.include_point(e.transform.translation);
        if let Some(b) = e.mesh.as_ref().and_then(TriMesh::bounds) {
            for c in b.corners() {
                bounds.include_point(e.transform.transform_point(c));
            }
        }
    }
    Ok(MapData {
        source: file.to_owned(),
        digest,
        world,
        features: features.into_iter().flatten().collect(),
        entities,
        lights,
        bounds,
    })
}

/// The JSON text when `bytes` look like a JSON object (an optional UTF-8 BOM is dropped).
fn json_text(bytes: &[u8]) -> Option<&[u8]> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace())?;
    (*first == b'{').then_some(bytes)
}

/// The `gltf` crate's validation (dangling indices, invalid enums, missing required fields), which
/// its accessors rely on to not panic. Missing `min`/`max` on POSITION accessors is tolerated:
/// the spec requires them but the loader does not use them and exporters often omit them.
fn validate(file: &str, root: &gltf::json::Root) -> Result<(), MapError> {
    use gltf::json::validation::{Checked, Error, Validate as _};
    // gltf-json 1.4.1's primitive validation indexes `accessors` with the POSITION index
    // unchecked, so a dangling POSITION index must be caught before it runs.
    let positions = Checked::Valid(gltf::json::mesh::Semantic::Positions);
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(acc) = prim.attributes.get(&positions)
                && acc.value() >= root.accessors.len()
            {
                return Err(MapError::Invalid {
                    file: file.to_owned(),
                    problems: format!(
                        "meshes[{m}].primitives[{p}].attributes[\"POSITION\"]: accessor {} does \
                         not exist ({} accessors)",
                        acc.value(),
                        root.accessors.len()
                    ),
                });
            }
        }
    }
    let mut problems = Vec::new();
    root.validate(root, gltf::json::Path::new, &mut |path, err| {
        let path = path();
        let p = path.as_str();
        let bounds = p.ends_with("[\"POSITION\"].min") || p.ends_with("[\"POSITION\"].max");
        if !(bounds && err == Error::Missing) {
            problems.push(format!("{p}: {err}"));
        }
    });
    if problems.is_empty() {
        return Ok(());
    }
    let extra = problems.len().saturating_sub(8);
    problems.truncate(8);
    if extra > 0 {
        problems.push(format!("and {extra} more"));
    }
    Err(MapError::Invalid {
        file: file.to_owned(),
        problems: problems.join("; "),
    })
}

fn resolve_buffers<'a>(
    file: &str,
    doc: &gltf::Document,
    bin: Option<&'a [u8]>,
    base: Option<&Path>,
    hasher: &mut Sha256,
) -> Result<Vec<Cow<'a, [u8]>>, MapError> {
    let mut out = Vec::new();
    for buffer in doc.buffers() {
        let index = buffer.index();
        let fail = |problem: String| MapError::Buffer {
            file: file.to_owned(),
            index,
            problem,
        };
        let data: Cow<'a, [u8]> = match buffer.source() {
            Source::Bin => {
                Cow::Borrowed(bin.ok_or_else(|| {
                    fail("has no uri and the file has no GLB BIN chunk".to_owned())
                })?)
            }
            Source::Uri(uri) if uri.starts_with("data:") => Cow::Owned(
                decode_data_uri(uri).map_err(|p| fail(format!("data: uri is invalid: {p}")))?,
            ),
            Source::Uri(uri) => {
                let base = base.ok_or_else(|| {
                    fail(format!(
                        "uri '{uri}' names an external file, which cannot be resolved when \
                         loading from bytes (use load_map_file, a GLB BIN chunk or a data: URI)"
                    ))
                })?;
                let relative = external_path(uri).map_err(|p| fail(format!("uri '{uri}' {p}")))?;
                let bytes =
                    std::fs::read(base.join(relative)).map_err(|error| MapError::BufferRead {
                        file: file.to_owned(),
                        index,
                        uri: uri.to_owned(),
                        error,
                    })?;
                hasher.update(&bytes);
                Cow::Owned(bytes)
            }
        };
        if data.len() < buffer.length() {
            return Err(fail(format!(
                "holds {} bytes but declares byteLength {}",
                data.len(),
                buffer.length()
            )));
        }
        out.push(data);
    }
    Ok(out)
}

/// `data:[<media type>];base64,<payload>`.
fn decode_data_uri(uri: &str) -> Result<Vec<u8>, String> {
    let rest = &uri["data:".len()..];
    let (header, payload) = rest
        .split_once(',')
        .ok_or("it has no ',' before the payload")?;
    if !header.ends_with(";base64") {
        return Err("only base64 data URIs are supported".to_owned());
    }
    base64::engine::general_purpose::STANDARD
        .decode(payload)
        .map_err(|e| e.to_string())
}

/// A relative file path from a URI reference: percent-decoded; schemes and absolute paths are
/// refused.
fn external_path(uri: &str) -> Result<PathBuf, String> {
    if let Some((scheme, _)) = uri.split_once(':') {
        let is_scheme = scheme.len() > 1
            && scheme.starts_with(|c: char| c.is_ascii_alphabetic())
            && scheme
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c));
        if is_scheme {
            return Err(format!("uses the unsupported URI scheme '{scheme}'"));
        }
    }
    if uri.is_empty() {
        return Err("is empty".to_owned());
    }
    let mut bytes = Vec::with_capacity(uri.len());
    let raw = uri.as_bytes();
    let mut i = 0;
    while i < raw.len() {
        if raw[i] == b'%' {
            let hex = raw
                .get(i + 1..i + 3)
                .and_then(|h| std::str::from_utf8(h).ok());
            let byte = hex.and_then(|h| u8::from_str_radix(h, 16).ok());
            bytes.push(byte.ok_or("has a bad percent escape")?);
            i += 3;
        } else {
            bytes.push(raw[i]);
            i += 1;
        }
    }
    let decoded = String::from_utf8(bytes).map_err(|_| "is not UTF-8 once decoded")?;
    if decoded.starts_with('/') || decoded.starts_with('\\') {
        return Err("is an absolute path; buffer URIs must be relative to the glTF file".into());
    }
    Ok(PathBuf::from(decoded))
}

/// Who receives a node's triangles.
#[derive(Clone, Copy)]
enum Owner {
    World,
    /// Entity `index`; `rel` maps the node's space to the entity node's space.
    Entity {
        index: usize,
        rel: Mat4,
    },
}

struct Visit<'d> {
    node: gltf::Node<'d>,
    parent_world: Mat4,
    owner: Owner,
}

enum Task<'d> {
    Visit(Box<Visit<'d>>),
    CloseFeature {
        slot: usize,
        name: String,
        start: usize,
    },
}

struct Walker<'a> {
    file: &'a str,
    buffers: &'a [Cow<'a, [u8]>],
    visited: Vec<bool>,
    world: TriMesh,
    /// Slots reserved in pre-order, filled when the node's subtree is done.
    features: Vec<Option<Feature>>,
    entities: Vec<EntityMarker>,
    lights: Vec<Light>,
}

/// A primitive's local positions and its triangles indexing them.
type LocalTriangles = (Vec<[f32; 3]>, Vec<[u32; 3]>);

/// A view of an accessor's elements in their buffer.
struct Elements<'b> {
    /// Starts at element 0.
    bytes: &'b [u8],
    stride: usize,
    count: usize,
}

impl<'b> Elements<'b> {
    fn element(&self, i: usize) -> &'b [u8] {
        &self.bytes[i * self.stride..]
    }
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

impl<'a> Walker<'a> {
    fn walk(&mut self, scene: &gltf::Scene<'a>) -> Result<(), MapError> {
        let mut stack: Vec<Task<'a>> = scene
            .nodes()
            .map(|node| {
                let parent_world = geometry::IDENTITY;
                Task::Visit(Box::new(Visit {
                    node,
                    parent_world,
                    owner: Owner::World,
                }))
            })
            .collect();
        stack.reverse();
        while let Some(task) = stack.pop() {
            match task {
                Task::Visit(v) => {
                    let Visit {
                        node,
                        parent_world,
                        owner,
                    } = *v;
                    self.visit(node, parent_world, owner, &mut stack)?;
                }
                Task::CloseFeature { slot, name, start } => {
                    let end = self.world.triangle_count();
                    let tris = &self.world.indices[start..end];
                    let points = tris
                        .iter()
                        .flatten()
                        .map(|&v| self.world.positions[v as usize]);
                    if let Some(bounds) = Aabb::from_points(points) {
                        self.features[slot] = Some(Feature {
                            name,
                            bounds,
                            triangles: start..end,
                        });
                    }
                }
            }
        }
        Ok(())
    }

    fn node_label(node: &gltf::Node<'_>) -> String {
        node.name()
            .map_or_else(|| format!("node_{}", node.index()), str::to_owned)
    }

    fn visit(
        &mut self,
        node: gltf::Node<'a>,
        parent_world: Mat4,
        owner: Owner,
        stack: &mut Vec<Task<'a>>,
    ) -> Result<(), MapError> {
        let index = node.index();
        let name = Self::node_label(&node);
        if std::mem::replace(&mut self.visited[index], true) {
            return Err(MapError::Hierarchy {
                file: self.file.to_owned(),
                problem: format!(
                    "node {index} '{name}' is reached twice (nodes must form a tree without \
                     cycles or shared children)"
                ),
            });
        }
        let local = self.local_matrix(&node, &name)?;
        let world = geometry::mul(&parent_world, &local);
        if !geometry::is_finite(&world) {
            return Err(self.non_finite(format!("world transform of node {index} '{name}'")));
        }
        let extras_err = |problem: String| MapError::Extras {
            file: self.file.to_owned(),
            node: index,
            name: name.clone(),
            problem,
        };
        let raw = node.extras().as_ref().map(|r| r.get());
        let extras = entities::extras_object(raw).map_err(extras_err)?;
        let kind = match &extras {
            Some(map) => entities::entity_kind(map).map_err(extras_err)?,
            None => None,
        };
        if let Some(light) = node.light() {
            self.add_light(&node, &name, &light, &world)?;
        }

        let child_owner = if let Some(kind) = kind {
            let transform = match node.transform() {
                gltf::scene::Transform::Decomposed {
                    translation,
                    rotation,
                    scale,
                } if parent_world == geometry::IDENTITY => {
                    let q = geometry::normalize_quat(rotation.map(f64::from))
                        .unwrap_or([0.0, 0.0, 0.0, 1.0]);
                    crate::map::Transform {
                        translation,
                        rotation: q.map(|v| v as f32),
                        scale,
                    }
                }
                _ => geometry::decompose(&world),
            };
            let entity = self.entities.len();
            self.entities.push(EntityMarker {
                name: name.clone(),
                kind,
                transform,
                mesh: None,
            });
            let rel = geometry::IDENTITY;
            if let Some(mesh) = node.mesh() {
                self.add_mesh(&mesh, &rel, Owner::Entity { index: entity, rel })?;
            }
            Owner::Entity { index: entity, rel }
        } else {
            match owner {
                Owner::World => {
                    if node.name().is_some() {
                        let slot = self.features.len();
                        self.features.push(None);
                        let start = self.world.triangle_count();
                        stack.push(Task::CloseFeature {
                            slot,
                            name: name.clone(),
                            start,
                        });
                    }
                    if let Some(mesh) = node.mesh() {
                        self.add_mesh(&mesh, &world, Owner::World)?;
                    }
                    Owner::World
                }
                Owner::Entity { index: entity, rel } => {
                    let rel = geometry::mul(&rel, &local);
                    if let Some(mesh) = node.mesh() {
                        self.add_mesh(&mesh, &rel, Owner::Entity { index: entity, rel })?;
                    }
                    Owner::Entity { index: entity, rel }
                }
            }
        };
        let children: Vec<_> = node.children().collect();
        for child in children.into_iter().rev() {
            let visit = Visit {
                node: child,
                parent_world: world,
                owner: child_owner,
            };
            stack.push(Task::Visit(Box::new(visit)));
        }
        Ok(())
    }

    fn non_finite(&self, what: String) -> MapError {
        MapError::NonFinite {
            file: self.file.to_owned(),
            what,
        }
    }

    fn local_matrix(&self, node: &gltf::Node<'_>, name: &str) -> Result<Mat4, MapError> {
        let index = node.index();
        let m = match node.transform() {
            gltf::scene::Transform::Matrix { matrix } => geometry::from_f32(matrix),
            gltf::scene::Transform::Decomposed {
                translation,
                rotation,
                scale,
            } => {
                let all = translation.iter().chain(&rotation).chain(&scale);
                if !all.clone().all(|v| v.is_finite()) {
                    return Err(self.non_finite(format!("transform of node {index} '{name}'")));
                }
                geometry::from_trs(translation, rotation, scale).ok_or_else(|| {
                    MapError::Invalid {
                        file: self.file.to_owned(),
                        problems: format!(
                            "node {index} '{name}': rotation {rotation:?} is not a unit quaternion"
                        ),
                    }
                })?
            }
        };
        if !geometry::is_finite(&m) {
            return Err(self.non_finite(format!("matrix of node {index} '{name}'")));
        }
        Ok(m)
    }

    fn add_light(
        &mut self,
        node: &gltf::Node<'_>,
        name: &str,
        light: &gltf::khr_lights_punctual::Light<'_>,
        world: &Mat4,
    ) -> Result<(), MapError> {
        let fail = |problem: String| MapError::Light {
            file: self.file.to_owned(),
            node: node.index(),
            name: name.to_owned(),
            problem,
        };
        let (kind, color, intensity, range) = light_properties(light).map_err(fail)?;
        let direction = geometry::normalize(geometry::direction(world, [0.0, 0.0, -1.0]))
            .ok_or_else(|| fail("the node transform collapses its -Z axis".to_owned()))?;
        self.lights.push(Light {
            name: name.to_owned(),
            kind,
            color,
            intensity,
            range,
            position: geometry::to_f32(geometry::point(world, [0.0; 3])),
            direction: geometry::to_f32(direction),
        });
        Ok(())
    }

    /// Appends every triangle primitive of `mesh`, mapped by `m`, to the owner's mesh.
    fn add_mesh(&mut self, mesh: &gltf::Mesh<'_>, m: &Mat4, owner: Owner) -> Result<(), MapError> {
        let flip = geometry::determinant3(m) < 0.0;
        for prim in mesh.primitives() {
            let Some((positions, tris)) = self.primitive_triangles(mesh.index(), &prim)? else {
                continue;
            };
            let file = self.file;
            let target = match owner {
                Owner::World => &mut self.world,
                Owner::Entity { index, .. } => self.entities[index]
                    .mesh
                    .get_or_insert_with(TriMesh::default),
            };
            let too_large = || MapError::TooLarge {
                file: file.to_owned(),
                problem: "more than 2^32 vertices".to_owned(),
            };
            let base = u32::try_from(target.positions.len()).map_err(|_| too_large())?;
            u32::try_from(target.positions.len() + positions.len()).map_err(|_| too_large())?;
            for (i, p) in positions.iter().enumerate() {
                let q = geometry::to_f32(geometry::point(m, *p));
                if !q.iter().all(|v| v.is_finite()) {
                    return Err(MapError::NonFinite {
                        file: file.to_owned(),
                        what: format!(
                            "mesh {} primitive {} vertex {i} after its node transform",
                            mesh.index(),
                            prim.index()
                        ),
                    });
                }
                target.positions.push(q);
            }
            target.indices.extend(tris.iter().map(|&[a, b, c]| {
                if flip {
                    [base + a, base + c, base + b]
                } else {
                    [base + a, base + b, base + c]
                }
            }));
        }
        Ok(())
    }

    /// Local positions and triangles of a primitive; `None` for point and line primitives and
    /// primitives without positions (which glTF says to skip).
    fn primitive_triangles(
        &self,
        mesh: usize,
        prim: &gltf::Primitive<'_>,
    ) -> Result<Option<LocalTriangles>, MapError> {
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
        let usage = format!("mesh {mesh} primitive {} POSITION", prim.index());
        let positions = self.read_positions(&pos, &usage)?;
        let verts: Vec<u32> = match prim.indices() {
            Some(acc) => {
                let usage = format!("mesh {mesh} primitive {} indices", prim.index());
                self.read_indices(&acc, &usage)?
            }
            None => {
                let n = u32::try_from(positions.len()).map_err(|_| MapError::TooLarge {
                    file: self.file.to_owned(),
                    problem: format!("mesh {mesh} has more than 2^32 vertices"),
                })?;
                (0..n).collect()
            }
        };
        if let Some(&bad) = verts.iter().find(|&&v| v as usize >= positions.len()) {
            return Err(MapError::IndexOutOfRange {
                file: self.file.to_owned(),
                mesh,
                primitive: prim.index(),
                value: bad,
                vertex_count: positions.len(),
            });
        }
        let tris = triangle_list(mode, &verts).map_err(|problem| MapError::Primitive {
            file: self.file.to_owned(),
            mesh,
            primitive: prim.index(),
            problem,
        })?;
        Ok(Some((positions, tris)))
    }

    fn accessor_error(&self, acc: &gltf::Accessor<'_>, usage: &str, problem: String) -> MapError {
        MapError::Accessor {
            file: self.file.to_owned(),
            index: acc.index(),
            usage: usage.to_owned(),
            problem,
        }
    }

    /// The accessor's elements, range-checked against its view and buffer; `None` when it has
    /// no buffer view (all zeros).
    fn elements(
        &self,
        acc: &gltf::Accessor<'_>,
        usage: &str,
    ) -> Result<Option<Elements<'a>>, MapError> {
        let buffers: &'a [Cow<'a, [u8]>] = self.buffers;
        Ok(accessor_bytes(buffers, acc)
            .map_err(|p| self.accessor_error(acc, usage, p))?
            .map(|(bytes, stride)| Elements {
                bytes,
                stride,
                count: acc.count(),
            }))
    }

    fn read_positions(
        &self,
        acc: &gltf::Accessor<'_>,
        usage: &str,
    ) -> Result<Vec<[f32; 3]>, MapError> {
        if acc.data_type() != DataType::F32 || acc.dimensions() != Dimensions::Vec3 {
            return Err(self.accessor_error(
                acc,
                usage,
                format!(
                    "POSITION must be VEC3 of FLOAT, found {:?} of {:?}",
                    acc.dimensions(),
                    acc.data_type()
                ),
            ));
        }
        let Some(el) = self.elements(acc, usage)? else {
            return Ok(vec![[0.0; 3]; acc.count()]);
        };
        let mut out = Vec::with_capacity(el.count);
        for i in 0..el.count {
            let b = el.element(i);
            let p = [f32_at(b, 0), f32_at(b, 4), f32_at(b, 8)];
            if !p.iter().all(|v| v.is_finite()) {
                return Err(self.non_finite(format!("{usage} vertex {i} {p:?}")));
            }
            out.push(p);
        }
        Ok(out)
    }

    fn read_indices(&self, acc: &gltf::Accessor<'_>, usage: &str) -> Result<Vec<u32>, MapError> {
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
        let Some(el) = self.elements(acc, usage)? else {
            return Ok(vec![0; acc.count()]);
        };
        Ok((0..el.count)
            .map(|i| {
                let b = el.element(i);
                match dt {
                    DataType::U8 => u32::from(b[0]),
                    DataType::U16 => u32::from(u16::from_le_bytes([b[0], b[1]])),
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                }
            })
            .collect())
    }
}

/// The triangles of a `TRIANGLES`, `TRIANGLE_STRIP` or `TRIANGLE_FAN` primitive's vertex
/// sequence, as index triples with glTF's winding (strips alternate; fans pivot on the first
/// vertex). A `TRIANGLES` sequence whose length is not a multiple of 3 is an error. Shared by the
/// map loader and the client's render loader.
pub fn triangle_list(mode: Mode, verts: &[u32]) -> Result<Vec<[u32; 3]>, String> {
    Ok(match mode {
        Mode::Triangles => {
            if !verts.len().is_multiple_of(3) {
                return Err(format!(
                    "TRIANGLES primitive has {} indices, not a multiple of 3",
                    verts.len()
                ));
            }
            verts.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect()
        }
        Mode::TriangleStrip => (0..verts.len().saturating_sub(2))
            .map(|i| {
                if i % 2 == 0 {
                    [verts[i], verts[i + 1], verts[i + 2]]
                } else {
                    [verts[i], verts[i + 2], verts[i + 1]]
                }
            })
            .collect(),
        _ => (1..verts.len().saturating_sub(1))
            .map(|i| [verts[i], verts[i + 1], verts[0]])
            .collect(),
    })
}

/// An accessor's bytes from its element 0 and its stride, range-checked against its buffer view
/// and buffer (no sparse accessors; a stride at least one element; every element inside the
/// view); `None` for an accessor without a buffer view (all zeros, at most 2^20 elements).
/// Shared by the map loader and the client's render loader.
pub fn accessor_bytes<'b, B: AsRef<[u8]>>(
    buffers: &'b [B],
    acc: &gltf::Accessor<'_>,
) -> Result<Option<(&'b [u8], usize)>, String> {
    if acc.sparse().is_some() {
        return Err("sparse accessors are not supported".to_owned());
    }
    let count = acc.count();
    let elem = acc.size();
    let Some(view) = acc.view() else {
        if count > MAX_ZERO_FILLED_ELEMENTS {
            return Err(format!(
                "{count} elements without a buffer view is too many"
            ));
        }
        return Ok(None);
    };
    let buffer = buffers
        .get(view.buffer().index())
        .map(AsRef::as_ref)
        .ok_or_else(|| format!("buffer {} does not exist", view.buffer().index()))?;
    let view_end = view
        .offset()
        .checked_add(view.length())
        .filter(|&e| e <= buffer.len())
        .ok_or_else(|| {
            format!(
                "buffer view {} (offset {}, length {}) reaches past the end of buffer {} ({} \
                 bytes)",
                view.index(),
                view.offset(),
                view.length(),
                view.buffer().index(),
                buffer.len()
            )
        })?;
    let stride = view.stride().unwrap_or(elem);
    if stride < elem {
        return Err(format!(
            "byteStride {stride} is smaller than an element ({elem})"
        ));
    }
    let needed = match count {
        0 => Some(acc.offset()),
        n => (n - 1)
            .checked_mul(stride)
            .and_then(|b| b.checked_add(elem))
            .and_then(|b| b.checked_add(acc.offset())),
    };
    match needed {
        Some(need) if need <= view.length() => {}
        _ => {
            return Err(format!(
                "{count} elements of {elem} bytes (stride {stride}) from offset {} reach past the \
                 end of buffer view {} ({} bytes)",
                acc.offset(),
                view.index(),
                view.length()
            ));
        }
    }
    let start = view.offset() + acc.offset();
    Ok(Some((&buffer[start..view_end], stride)))
}

/// The kind, colour, intensity and range of a `KHR_lights_punctual` light, checked: every value
/// finite, intensity not negative, range positive, spot cones `0 <= inner < outer <= π/2`.
/// Shared by the map loader and the client's render loader so both accept the same lights.
pub fn light_properties(
    light: &gltf::khr_lights_punctual::Light<'_>,
) -> Result<(LightKind, [f32; 3], f32, Option<f32>), String> {
    let kind = match light.kind() {
        Kind::Directional => LightKind::Directional,
        Kind::Point => LightKind::Point,
        Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => LightKind::Spot {
            inner_cone: inner_cone_angle,
            outer_cone: outer_cone_angle,
        },
    };
    let color = light.color();
    let intensity = light.intensity();
    let range = light.range();
    let cones = match kind {
        LightKind::Spot {
            inner_cone,
            outer_cone,
        } => [inner_cone, outer_cone],
        _ => [0.0; 2],
    };
    let finite = color
        .iter()
        .chain([&intensity])
        .chain(range.iter())
        .chain(&cones)
        .all(|v| v.is_finite());
    if !finite {
        return Err("colour, intensity, range or cone angle is not finite".to_owned());
    }
    if intensity < 0.0 || range.is_some_and(|r| r <= 0.0) {
        return Err("intensity must not be negative and range must be positive".into());
    }
    if let LightKind::Spot {
        inner_cone,
        outer_cone,
    } = kind
        && !(0.0 <= inner_cone
            && inner_cone < outer_cone
            && outer_cone <= std::f32::consts::FRAC_PI_2)
    {
        return Err(format!(
            "spot cone angles must satisfy 0 <= inner ({inner_cone}) < outer ({outer_cone}) <= π/2"
        ));
    }
    Ok((kind, color, intensity, range))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_uris_decode() {
        assert_eq!(
            decode_data_uri("data:application/octet-stream;base64,AQID"),
            Ok(vec![1, 2, 3])
        );
        assert_eq!(decode_data_uri("data:;base64,"), Ok(vec![]));
        assert!(decode_data_uri("data:text/plain,hello").is_err());
        assert!(decode_data_uri("data:;base64,@@@").is_err());
        assert!(decode_data_uri("data:nothing").is_err());
    }

    #[test]
    fn external_paths_are_relative_and_percent_decoded() {
        assert_eq!(external_path("a%20b.bin"), Ok(PathBuf::from("a b.bin")));
        assert_eq!(external_path("sub/x.bin"), Ok(PathBuf::from("sub/x.bin")));
        assert!(external_path("http://example.com/x.bin").is_err());
        assert!(external_path("file:x.bin").is_err());
        assert!(external_path("/etc/x.bin").is_err());
        assert!(external_path("bad%2").is_err());
        assert!(external_path("").is_err());
    }

    #[test]
    fn json_detection_skips_bom_and_whitespace() {
        assert!(json_text(b"\xEF\xBB\xBF  {}").is_some());
        assert!(json_text(b"\n{").is_some());
        assert!(json_text(b"[1]").is_none());
        assert!(json_text(b"").is_none());
    }
}
