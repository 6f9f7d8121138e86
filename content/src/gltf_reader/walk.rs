//! The one walk over a glTF scene's node tree, used by the map loader and the client's render
//! loader: every node is reached once (a cycle or a child with two parents is an error), nesting
//! is limited to [`MAX_NODE_DEPTH`], and each node's local and world transforms are composed and
//! checked finite before its [`Visitor`] sees it. What a node holds (meshes, lights, entity
//! markers) and what it hands its children is the visitor's business.

use std::fmt;

use crate::geometry;

/// Deepest node nesting accepted (a scene's root nodes are at depth 0).
pub const MAX_NODE_DEPTH: usize = 256;

/// A 4×4 affine matrix type the walk composes node transforms in. The map loader walks in
/// double precision (`[[f64; 4]; 4]`, column-major), the client's render loader in `glam`'s
/// single precision; both take any non-zero finite rotation quaternion and normalise it, so a
/// file the server accepts is one every client can draw.
pub trait NodeMatrix: Copy {
    const IDENTITY: Self;
    /// A glTF `matrix` (column-major).
    fn from_columns(columns: [[f32; 4]; 4]) -> Self;
    /// `T · R · S` from finite components; `None` when the rotation is refused.
    fn from_trs(translation: [f32; 3], rotation: [f32; 4], scale: [f32; 3]) -> Option<Self>;
    /// `self · child`: the child's transform seen from this one's parent.
    fn then(&self, child: &Self) -> Self;
    fn is_finite(&self) -> bool;
}

impl NodeMatrix for geometry::Mat4 {
    const IDENTITY: Self = geometry::IDENTITY;

    fn from_columns(columns: [[f32; 4]; 4]) -> Self {
        geometry::from_f32(columns)
    }

    fn from_trs(translation: [f32; 3], rotation: [f32; 4], scale: [f32; 3]) -> Option<Self> {
        geometry::from_trs(translation, rotation, scale)
    }

    fn then(&self, child: &Self) -> Self {
        geometry::mul(self, child)
    }

    fn is_finite(&self) -> bool {
        geometry::is_finite(self)
    }
}

impl NodeMatrix for glam::Mat4 {
    const IDENTITY: Self = glam::Mat4::IDENTITY;

    fn from_columns(columns: [[f32; 4]; 4]) -> Self {
        glam::Mat4::from_cols_array_2d(&columns)
    }

    fn from_trs(translation: [f32; 3], rotation: [f32; 4], scale: [f32; 3]) -> Option<Self> {
        // The same rule as the map's: any non-zero finite quaternion, normalised (exporters
        // write slightly or plainly non-unit ones; the server accepts them, so must the client).
        let q = glam::Quat::from_array(rotation);
        let length = f64::from(rotation[0])
            .hypot(f64::from(rotation[1]))
            .hypot(f64::from(rotation[2]).hypot(f64::from(rotation[3])));
        (length > 1e-12 && length.is_finite()).then(|| {
            glam::Mat4::from_scale_rotation_translation(
                glam::Vec3::from(scale),
                q.normalize(),
                glam::Vec3::from(translation),
            )
        })
    }

    fn then(&self, child: &Self) -> Self {
        *self * *child
    }

    fn is_finite(&self) -> bool {
        glam::Mat4::is_finite(self)
    }
}

/// What is wrong with a node's place in the tree or its transform. `Display` words it without
/// the node (`"reached twice (…)"`); loaders prefix the file and node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeProblem {
    /// The node was reached before: the nodes form a cycle or share a child.
    ReachedTwice,
    /// The node is nested deeper than [`MAX_NODE_DEPTH`].
    TooDeep,
    /// A translation, rotation or scale component is NaN or infinite.
    TransformNotFinite,
    /// The rotation quaternion is refused by the [`NodeMatrix`] type.
    NotUnitQuaternion { rotation: [f32; 4] },
    /// The node's `matrix` (or the one its components make) is not finite.
    MatrixNotFinite,
    /// The composition with its ancestors is not finite.
    WorldNotFinite,
}

impl fmt::Display for NodeProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ReachedTwice => f.write_str(
                "reached twice (nodes must form a tree without cycles or shared children)",
            ),
            Self::TooDeep => write!(f, "nested deeper than {MAX_NODE_DEPTH} levels"),
            Self::TransformNotFinite => f.write_str("transform is not finite"),
            Self::NotUnitQuaternion { rotation } => {
                write!(f, "rotation {rotation:?} is not a unit quaternion")
            }
            Self::MatrixNotFinite => f.write_str("matrix is not finite"),
            Self::WorldNotFinite => f.write_str("world transform is not finite"),
        }
    }
}

/// The name a node goes by in errors and results: its glTF name, else `node_<index>`.
pub fn node_label(node: &gltf::Node<'_>) -> String {
    node.name()
        .map_or_else(|| format!("node_{}", node.index()), str::to_owned)
}

/// A node as the walk hands it to its [`Visitor`], its transforms checked finite.
#[derive(Debug)]
pub struct Visit<'d, M, C> {
    pub node: gltf::Node<'d>,
    /// [`node_label`] of the node.
    pub name: String,
    /// The node's own transform.
    pub local: M,
    /// The scene-space transform of its parent (identity for a scene root).
    pub parent_world: M,
    /// `parent_world · local`.
    pub world: M,
    /// What the parent's visit handed its children (the walk's root context for a scene root).
    pub parent: C,
}

/// What a loader does with each node of the walk.
pub trait Visitor<'d> {
    type Matrix: NodeMatrix;
    /// What a node hands its children (e.g. who owns their triangles).
    type Context: Copy;
    type Error;

    /// Called in pre-order (a node before its children, children in document order); returns
    /// the context for the node's children.
    fn enter(
        &mut self,
        visit: &Visit<'d, Self::Matrix, Self::Context>,
    ) -> Result<Self::Context, Self::Error>;

    /// Called once the node's whole subtree has been entered and left.
    fn leave(&mut self, _node: &gltf::Node<'d>) {}

    /// The visitor's error for a node the walk refuses.
    fn node_error(&self, node: &gltf::Node<'d>, name: &str, problem: NodeProblem) -> Self::Error;
}

enum Task<'d, M, C> {
    Enter {
        node: gltf::Node<'d>,
        parent_world: M,
        parent: C,
        depth: usize,
    },
    Leave(gltf::Node<'d>),
}

/// Walks `scene` of `doc` depth-first, handing each node to `visitor` (scene roots get `root` as
/// their parent context). Stops at the first error, the walk's own or the visitor's.
pub fn walk<'d, V: Visitor<'d>>(
    doc: &'d gltf::Document,
    scene: &gltf::Scene<'d>,
    root: V::Context,
    visitor: &mut V,
) -> Result<(), V::Error> {
    let mut visited = vec![false; doc.nodes().len()];
    let mut stack: Vec<Task<'d, V::Matrix, V::Context>> = scene
        .nodes()
        .map(|node| Task::Enter {
            node,
            parent_world: V::Matrix::IDENTITY,
            parent: root,
            depth: 0,
        })
        .collect();
    stack.reverse();
    while let Some(task) = stack.pop() {
        let (node, parent_world, parent, depth) = match task {
            Task::Enter {
                node,
                parent_world,
                parent,
                depth,
            } => (node, parent_world, parent, depth),
            Task::Leave(node) => {
                visitor.leave(&node);
                continue;
            }
        };
        let name = node_label(&node);
        let checked = check_node(&node, &parent_world, &mut visited, depth);
        let (local, world) = match checked {
            Ok(transforms) => transforms,
            Err(problem) => return Err(visitor.node_error(&node, &name, problem)),
        };
        let visit = Visit {
            node,
            name,
            local,
            parent_world,
            world,
            parent,
        };
        let context = visitor.enter(&visit)?;
        let node = visit.node;
        stack.push(Task::Leave(node.clone()));
        let children: Vec<_> = node.children().collect();
        for child in children.into_iter().rev() {
            stack.push(Task::Enter {
                node: child,
                parent_world: world,
                parent: context,
                depth: depth + 1,
            });
        }
    }
    Ok(())
}

/// Marks the node reached and returns its local and world transforms.
fn check_node<M: NodeMatrix>(
    node: &gltf::Node<'_>,
    parent_world: &M,
    visited: &mut [bool],
    depth: usize,
) -> Result<(M, M), NodeProblem> {
    if std::mem::replace(&mut visited[node.index()], true) {
        return Err(NodeProblem::ReachedTwice);
    }
    if depth > MAX_NODE_DEPTH {
        return Err(NodeProblem::TooDeep);
    }
    let local = local_matrix::<M>(node)?;
    let world = parent_world.then(&local);
    if !world.is_finite() {
        return Err(NodeProblem::WorldNotFinite);
    }
    Ok((local, world))
}

/// The node's local matrix; decomposed transforms must be finite with a rotation the matrix
/// type accepts.
fn local_matrix<M: NodeMatrix>(node: &gltf::Node<'_>) -> Result<M, NodeProblem> {
    let m = match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => M::from_columns(matrix),
        gltf::scene::Transform::Decomposed {
            translation,
            rotation,
            scale,
        } => {
            let all = translation.iter().chain(&rotation).chain(&scale);
            if !all.clone().all(|v| v.is_finite()) {
                return Err(NodeProblem::TransformNotFinite);
            }
            M::from_trs(translation, rotation, scale)
                .ok_or(NodeProblem::NotUnitQuaternion { rotation })?
        }
    };
    if !m.is_finite() {
        return Err(NodeProblem::MatrixNotFinite);
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records the walk: `+name` on enter, `-name` on leave; the context is the depth.
    #[derive(Default)]
    struct Trace(Vec<String>);

    impl<'d> Visitor<'d> for Trace {
        type Matrix = geometry::Mat4;
        type Context = usize;
        type Error = (usize, NodeProblem);

        fn enter(
            &mut self,
            visit: &Visit<'d, geometry::Mat4, usize>,
        ) -> Result<usize, Self::Error> {
            self.0.push(format!("+{}@{}", visit.name, visit.parent));
            Ok(visit.parent + 1)
        }

        fn leave(&mut self, node: &gltf::Node<'d>) {
            self.0.push(format!("-{}", node_label(node)));
        }

        fn node_error(&self, node: &gltf::Node<'d>, _: &str, problem: NodeProblem) -> Self::Error {
            (node.index(), problem)
        }
    }

    fn doc(nodes: &str, roots: &str) -> gltf::Document {
        let json = format!(
            r#"{{"asset":{{"version":"2.0"}},"scenes":[{{"nodes":{roots}}}],"nodes":{nodes}}}"#
        );
        let root: gltf::json::Root = serde_json::from_str(&json).expect("json");
        gltf::Document::from_json_without_validation(root)
    }

    fn run(doc: &gltf::Document) -> Result<Vec<String>, (usize, NodeProblem)> {
        let scene = doc.scenes().next().expect("scene");
        let mut trace = Trace::default();
        walk(doc, &scene, 0, &mut trace)?;
        Ok(trace.0)
    }

    #[test]
    fn pre_order_enter_post_order_leave_with_contexts() {
        let d = doc(
            r#"[{"name":"a","children":[1,2]},{"name":"b"},{"children":[3]},{"name":"d"}]"#,
            "[0]",
        );
        assert_eq!(
            run(&d).expect("tree"),
            [
                "+a@0",
                "+b@1",
                "-b",
                "+node_2@1",
                "+d@2",
                "-d",
                "-node_2",
                "-a"
            ]
        );
    }

    #[test]
    fn shared_children_cycles_and_depth_are_refused() {
        let shared = doc(r#"[{"children":[2]},{"children":[2]},{}]"#, "[0,1]");
        assert_eq!(run(&shared), Err((2, NodeProblem::ReachedTwice)));
        let cycle = doc(r#"[{"children":[0]}]"#, "[0]");
        assert_eq!(run(&cycle), Err((0, NodeProblem::ReachedTwice)));
        let chain = |n: usize| {
            let nodes: Vec<String> = (0..n)
                .map(|i| {
                    if i + 1 < n {
                        format!(r#"{{"children":[{}]}}"#, i + 1)
                    } else {
                        "{}".to_owned()
                    }
                })
                .collect();
            doc(&format!("[{}]", nodes.join(",")), "[0]")
        };
        assert!(run(&chain(MAX_NODE_DEPTH + 1)).is_ok());
        assert_eq!(
            run(&chain(MAX_NODE_DEPTH + 2)),
            Err((MAX_NODE_DEPTH + 1, NodeProblem::TooDeep))
        );
    }

    #[test]
    fn transforms_compose_parent_first_and_are_checked() {
        let d = doc(
            r#"[{"translation":[1,0,0],"scale":[2,2,2],"children":[1]},{"translation":[0,3,0]}]"#,
            "[0]",
        );
        let child = d.nodes().nth(1).expect("child");
        let parent = d.nodes().next().expect("parent");
        let p: geometry::Mat4 = local_matrix(&parent).expect("parent");
        let world = p.then(&local_matrix(&child).expect("child"));
        assert_eq!(geometry::point(&world, [0.0; 3]), [1.0, 6.0, 0.0]);
        let non_unit = doc(r#"[{"rotation":[0,0,0,2]}]"#, "[0]");
        let node = non_unit.nodes().next().expect("node");
        // Both precisions normalise any non-zero quaternion, to the same rotation; a zero one
        // is refused by both.
        let m = local_matrix::<geometry::Mat4>(&node).expect("f64");
        let g = local_matrix::<glam::Mat4>(&node).expect("f32");
        assert_eq!(geometry::point(&m, [1.0, 0.0, 0.0]), [1.0, 0.0, 0.0]);
        assert!(
            g.transform_point3(glam::Vec3::X)
                .abs_diff_eq(glam::Vec3::X, 1e-6)
        );
        let zero = doc(r#"[{"rotation":[0,0,0,0]}]"#, "[0]");
        let node = zero.nodes().next().expect("node");
        assert!(local_matrix::<geometry::Mat4>(&node).is_err());
        assert!(local_matrix::<glam::Mat4>(&node).is_err());
        // Nine scales of 3e38 overflow f64 although each node's own matrix is finite.
        let scaled: Vec<String> = (0..10)
            .map(|i| format!(r#"{{"scale":[3e38,1,1],"children":[{}]}}"#, i + 1))
            .chain(["{}".to_owned()])
            .collect();
        let huge = doc(&format!("[{}]", scaled.join(",")), "[0]");
        assert_eq!(run(&huge), Err((8, NodeProblem::WorldNotFinite)));
    }
}
