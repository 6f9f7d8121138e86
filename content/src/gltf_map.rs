//! glTF 2.0 → `MapData`: the map loader's [`Visitor`] over the shared glTF reader's node walk,
//! splitting the scene into static world triangles (double precision transforms), named
//! features, entity markers (nodes whose `extras` hold `"entity"`) and lights. The document,
//! accessors and hierarchy checks are [`crate::gltf_reader`]'s.

use std::borrow::Cow;
use std::path::Path;

use crate::entities;
use crate::error::MapError;
use crate::geometry::{self, Mat4};
use crate::gltf_reader::accessors::{self, TriangleProblem};
use crate::gltf_reader::document::{self, GltfPath, Parsed};
use crate::gltf_reader::lights::light_properties;
use crate::gltf_reader::{NodeProblem, Visit, Visitor, walk};
use crate::map::{Aabb, EntityMarker, Feature, Light, MapData, TriMesh};

/// Parses a map from memory: a GLB file, or a JSON glTF whose buffers are data: URIs.
/// `source` names the map in errors and in `MapData::source`.
pub fn load_map_bytes(source: &str, bytes: &[u8]) -> Result<MapData, MapError> {
    load(source, bytes, None)
}

/// Reads and parses a map file: `.glb`, or `.gltf` whose external buffers are resolved
/// relative to the file's directory (data: URIs work too).
pub fn load_map_file(path: &Path) -> Result<MapData, MapError> {
    let file = GltfPath::read(path)?;
    load(&file.name, &file.bytes, Some(file.base))
}

fn load(file: &str, bytes: &[u8], base: Option<&Path>) -> Result<MapData, MapError> {
    let Parsed {
        document: doc,
        buffers,
        digest,
    } = document::parse(file, bytes, base)?;
    let scene = document::default_scene(&doc).ok_or_else(|| MapError::NoScene {
        file: file.to_owned(),
    })?;
    let kill_height = scene_kill_height(file, &scene)?;
    let mut loader = MapLoader {
        file,
        buffers: &buffers,
        world: TriMesh::default(),
        features: Vec::new(),
        open_features: Vec::new(),
        entities: Vec::new(),
        lights: Vec::new(),
    };
    walk(&doc, &scene, Owner::World, &mut loader)?;
    let MapLoader {
        world,
        features,
        mut entities,
        lights,
        ..
    } = loader;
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
        kill_height,
    })
}

/// The scene's `extras.kill_height` (world metres): a finite number, or absent.
fn scene_kill_height(file: &str, scene: &gltf::Scene<'_>) -> Result<Option<f32>, MapError> {
    let problem = |problem: String| MapError::SceneExtras {
        file: file.to_owned(),
        scene: scene.name().unwrap_or("").to_owned(),
        problem,
    };
    let raw = scene.extras().as_ref().map(|r| r.get());
    let Some(extras) = entities::extras_object(raw).map_err(problem)? else {
        return Ok(None);
    };
    match extras.get("kill_height") {
        None => Ok(None),
        Some(v) => match v.as_f64() {
            Some(h) if h.is_finite() && (h as f32).is_finite() => Ok(Some(h as f32)),
            _ => Err(problem(format!(
                "`kill_height` must be a finite number of metres, got {v}"
            ))),
        },
    }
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

/// A named world node whose subtree is still being walked: its triangles are
/// `world.indices[start..]` so far.
struct OpenFeature {
    node: usize,
    slot: usize,
    name: String,
    start: usize,
}

struct MapLoader<'a> {
    file: &'a str,
    buffers: &'a [Cow<'a, [u8]>],
    world: TriMesh,
    /// Slots reserved in pre-order, filled when the node's subtree is done.
    features: Vec<Option<Feature>>,
    /// Innermost last.
    open_features: Vec<OpenFeature>,
    entities: Vec<EntityMarker>,
    lights: Vec<Light>,
}

/// A primitive's local positions and its triangles indexing them.
type LocalTriangles = (Vec<[f32; 3]>, Vec<[u32; 3]>);

impl<'d> Visitor<'d> for MapLoader<'_> {
    type Matrix = Mat4;
    type Context = Owner;
    type Error = MapError;

    fn enter(&mut self, visit: &Visit<'d, Mat4, Owner>) -> Result<Owner, MapError> {
        let Visit {
            node,
            name,
            local,
            parent_world,
            world,
            parent: owner,
        } = visit;
        let extras_err = |problem: String| MapError::Extras {
            file: self.file.to_owned(),
            node: node.index(),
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
            self.add_light(node, name, &light, world)?;
        }

        if let Some(kind) = kind {
            let transform = match node.transform() {
                gltf::scene::Transform::Decomposed {
                    translation,
                    rotation,
                    scale,
                } if *parent_world == geometry::IDENTITY => {
                    let q = geometry::normalize_quat(rotation.map(f64::from))
                        .unwrap_or([0.0, 0.0, 0.0, 1.0]);
                    crate::map::Transform {
                        translation,
                        rotation: q.map(|v| v as f32),
                        scale,
                    }
                }
                _ => geometry::decompose(world),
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
            return Ok(Owner::Entity { index: entity, rel });
        }
        match *owner {
            Owner::World => {
                if node.name().is_some() {
                    self.open_features.push(OpenFeature {
                        node: node.index(),
                        slot: self.features.len(),
                        name: name.clone(),
                        start: self.world.triangle_count(),
                    });
                    self.features.push(None);
                }
                if let Some(mesh) = node.mesh() {
                    self.add_mesh(&mesh, world, Owner::World)?;
                }
                Ok(Owner::World)
            }
            Owner::Entity { index: entity, rel } => {
                let rel = geometry::mul(&rel, local);
                if let Some(mesh) = node.mesh() {
                    self.add_mesh(&mesh, &rel, Owner::Entity { index: entity, rel })?;
                }
                Ok(Owner::Entity { index: entity, rel })
            }
        }
    }

    fn leave(&mut self, node: &gltf::Node<'d>) {
        let Some(OpenFeature {
            slot, name, start, ..
        }) = self.open_features.pop_if(|f| f.node == node.index())
        else {
            return;
        };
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

    fn node_error(&self, node: &gltf::Node<'d>, name: &str, problem: NodeProblem) -> MapError {
        let index = node.index();
        let file = self.file.to_owned();
        let non_finite = |what: &str| MapError::NonFinite {
            file: file.clone(),
            what: format!("{what} of node {index} '{name}'"),
        };
        match problem {
            NodeProblem::ReachedTwice | NodeProblem::TooDeep => MapError::Hierarchy {
                problem: format!("node {index} '{name}' is {problem}"),
                file,
            },
            NodeProblem::NotUnitQuaternion { .. } => MapError::Invalid {
                problems: format!("node {index} '{name}': {problem}"),
                file,
            },
            NodeProblem::TransformNotFinite => non_finite("transform"),
            NodeProblem::MatrixNotFinite => non_finite("matrix"),
            NodeProblem::WorldNotFinite => non_finite("world transform"),
        }
    }
}

impl MapLoader<'_> {
    fn non_finite(&self, what: String) -> MapError {
        MapError::NonFinite {
            file: self.file.to_owned(),
            what,
        }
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
        let Some(pos) = accessors::triangle_positions(prim) else {
            return Ok(None);
        };
        let primitive = prim.index();
        let usage = format!("mesh {mesh} primitive {primitive} POSITION");
        let positions = accessors::read_floats::<3, _>(self.buffers, &pos, false)
            .map_err(|p| self.accessor_error(pos.index(), &usage, p))?;
        if let Some((i, p)) = accessors::first_non_finite(&positions) {
            return Err(self.non_finite(format!("{usage} vertex {i} {p:?}")));
        }
        let file = self.file.to_owned();
        let tris = accessors::primitive_triangles(self.buffers, prim, positions.len()).map_err(
            |problem| match problem {
                TriangleProblem::Indices { accessor, problem } => self.accessor_error(
                    accessor,
                    &format!("mesh {mesh} primitive {primitive} indices"),
                    problem,
                ),
                TriangleProblem::TooManyVertices => MapError::TooLarge {
                    file,
                    problem: format!("mesh {mesh} has more than 2^32 vertices"),
                },
                TriangleProblem::IndexOutOfRange { value } => MapError::IndexOutOfRange {
                    file,
                    mesh,
                    primitive,
                    value,
                    vertex_count: positions.len(),
                },
                TriangleProblem::Primitive(problem) => MapError::Primitive {
                    file,
                    mesh,
                    primitive,
                    problem,
                },
            },
        )?;
        Ok(Some((positions, tris)))
    }

    fn accessor_error(&self, index: usize, usage: &str, problem: String) -> MapError {
        MapError::Accessor {
            file: self.file.to_owned(),
            index,
            usage: usage.to_owned(),
            problem,
        }
    }
}
