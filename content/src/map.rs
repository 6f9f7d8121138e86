//! Plain map data produced by the loader: triangle meshes, boxes, transforms, named features,
//! entity markers, lights and the `MapData` that holds them all.

use std::ops::Range;

use serde::{Deserialize, Serialize};

/// Indexed triangles. Counter-clockwise triangles face their front side.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TriMesh {
    pub positions: Vec<[f32; 3]>,
    pub indices: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len()
    }

    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// The corners of triangle `i`. Panics when `i` (or an index it holds) is out of range; the
    /// loader guarantees every index of a loaded mesh is in range.
    pub fn triangle(&self, i: usize) -> [[f32; 3]; 3] {
        self.indices[i].map(|v| self.positions[v as usize])
    }

    /// Every triangle's corners, in index order.
    pub fn triangles(&self) -> impl Iterator<Item = [[f32; 3]; 3]> + '_ {
        (0..self.indices.len()).map(|i| self.triangle(i))
    }

    /// Bounds of the vertices referenced by triangles; `None` without triangles.
    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::from_points(self.triangles().flatten())
    }
}

/// Axis-aligned box; `min <= max` on every axis for boxes built from points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Aabb {
    pub const fn new(min: [f32; 3], max: [f32; 3]) -> Self {
        Self { min, max }
    }

    /// The smallest box holding every point; `None` for no points.
    pub fn from_points(points: impl IntoIterator<Item = [f32; 3]>) -> Option<Self> {
        let mut points = points.into_iter();
        let first = points.next()?;
        let mut b = Self::new(first, first);
        for p in points {
            b.include_point(p);
        }
        Some(b)
    }

    /// Grows the box to hold `p`.
    pub fn include_point(&mut self, p: [f32; 3]) {
        for ((lo, hi), v) in self.min.iter_mut().zip(&mut self.max).zip(p) {
            *lo = lo.min(v);
            *hi = hi.max(v);
        }
    }

    /// The smallest box holding both.
    pub fn union(&self, other: &Self) -> Self {
        let mut b = *self;
        b.include_point(other.min);
        b.include_point(other.max);
        b
    }

    pub fn size(&self) -> [f32; 3] {
        [0, 1, 2].map(|k| self.max[k] - self.min[k])
    }

    pub fn centre(&self) -> [f32; 3] {
        [0, 1, 2].map(|k| 0.5 * (self.min[k] + self.max[k]))
    }

    /// Closed containment test.
    pub fn contains_point(&self, p: [f32; 3]) -> bool {
        (0..3).all(|k| self.min[k] <= p[k] && p[k] <= self.max[k])
    }

    /// Closed overlap test.
    pub fn overlaps(&self, other: &Self) -> bool {
        (0..3).all(|k| self.min[k] <= other.max[k] && other.min[k] <= self.max[k])
    }

    /// The eight corners (bit 0 → x max, bit 1 → y max, bit 2 → z max).
    pub fn corners(&self) -> [[f32; 3]; 8] {
        std::array::from_fn(|i| {
            [0, 1, 2].map(|k| {
                if i >> k & 1 == 1 {
                    self.max[k]
                } else {
                    self.min[k]
                }
            })
        })
    }
}

/// Translation, rotation (unit quaternion `x, y, z, w`) and scale; applied scale first, then
/// rotation, then translation (the glTF convention).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: [f32; 3],
    pub rotation: [f32; 4],
    pub scale: [f32; 3],
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Transform {
    pub const IDENTITY: Self = Self {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
        scale: [1.0; 3],
    };

    /// `v` rotated by the rotation only.
    pub fn rotate(&self, v: [f32; 3]) -> [f32; 3] {
        let [x, y, z, w] = self.rotation;
        let q = [x, y, z];
        // v + 2w (q × v) + 2 q × (q × v)
        let t = cross(q, v).map(|c| 2.0 * c);
        let qt = cross(q, t);
        [0, 1, 2].map(|k| v[k] + w * t[k] + qt[k])
    }

    /// A local point mapped by scale, rotation and translation.
    pub fn transform_point(&self, p: [f32; 3]) -> [f32; 3] {
        let scaled = [0, 1, 2].map(|k| p[k] * self.scale[k]);
        let r = self.rotate(scaled);
        [0, 1, 2].map(|k| r[k] + self.translation[k])
    }

    /// Column-major 4×4 matrix (`m[column][row]`), as glTF stores matrices.
    pub fn matrix(&self) -> [[f32; 4]; 4] {
        let cols =
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]].map(|axis| self.rotate(axis));
        let mut m = [[0.0; 4]; 4];
        for c in 0..3 {
            for r in 0..3 {
                m[c][r] = cols[c][r] * self.scale[c];
            }
        }
        m[3] = [
            self.translation[0],
            self.translation[1],
            self.translation[2],
            1.0,
        ];
        m
    }

    /// The local +Z axis in world space: the facing direction of characters, spawns and models
    /// (glTF assets face +Z).
    pub fn forward(&self) -> [f32; 3] {
        self.rotate([0.0, 0.0, 1.0])
    }

    /// Heading angle about +Y in radians: 0 faces +Z, π/2 faces +X.
    pub fn yaw(&self) -> f32 {
        let f = self.forward();
        f[0].atan2(f[2])
    }
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// A named static node: its world bounds and the triangles it (and its unnamed or named static
/// descendants) contributed to `MapData::world`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    pub name: String,
    pub bounds: Aabb,
    /// Range into `MapData::world.indices`.
    pub triangles: Range<usize>,
}

/// What an entity marker node stands for, from its `extras` (see `assets/README.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum EntityKind {
    /// `"player_spawn"`: a player starts with its feet at the marker, facing its forward.
    PlayerSpawn,
    /// `"soldier_spawn"`: an AI soldier starting at the marker, patrolling `waypoints` (world
    /// space, feet points) in order as a closed loop.
    SoldierSpawn { waypoints: Vec<[f32; 3]> },
    /// `"elevator"`: a moving platform; `floors` are the world y of the platform's top surface
    /// (the node origin) at each stop, `wait_s` the dwell at a stop, `speed` in m/s,
    /// `door_timeout_s` the time after which doors close.
    Elevator {
        floors: Vec<f32>,
        wait_s: f32,
        speed: f32,
        door_timeout_s: f32,
    },
    /// `"trigger"`: an axis-aligned box volume of `half_extents` around the marker position.
    Trigger {
        half_extents: [f32; 3],
        target: Option<String>,
        action: Option<String>,
        floor: Option<u32>,
    },
    /// `"hurt"`: a box volume of `half_extents` that hurts every living body inside it:
    /// `damage_per_s` while it stays (`trigger_hurt`), or kills at once when `kill` is set (a
    /// pit, lava).
    Hurt {
        half_extents: [f32; 3],
        damage_per_s: f32,
        kill: bool,
    },
    /// `"jump_pad"`: a box volume that launches a body so that it lands on the `target` marker
    /// (its feet there), its apex `apex` metres above the higher of the launch point and the
    /// target (`trigger_push` → `target_position`).
    JumpPad {
        half_extents: [f32; 3],
        target: String,
        apex: f32,
    },
    /// `"teleporter"`: a box volume that moves a body to the `target` marker (its feet there,
    /// facing the target's forward); `keep_speed` keeps the body's speed, turned as the
    /// teleporter's facing turns into the target's, else the body arrives standing still.
    Teleporter {
        half_extents: [f32; 3],
        target: String,
        keep_speed: bool,
    },
    /// `"pickup"`: `amount` of `item` for the first living body that touches the box of
    /// `half_extents` and can use it; it comes back `respawn_s` seconds after it was taken.
    Pickup {
        item: PickupItem,
        amount: f32,
        respawn_s: f32,
        half_extents: [f32; 3],
    },
    /// `"target"`: a named point with a facing, for jump pads and teleporters to aim at.
    Target,
    /// Any other `"entity"` value, kept for game code to interpret.
    Other { kind: String },
}

/// What a pickup gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PickupItem {
    Health,
    Ammo,
    Armour,
}

impl PickupItem {
    /// The `"item"` string this item is written as.
    pub fn tag(self) -> &'static str {
        match self {
            Self::Health => "health",
            Self::Ammo => "ammo",
            Self::Armour => "armour",
        }
    }
}

impl EntityKind {
    /// The `"entity"` string this kind is written as.
    pub fn tag(&self) -> &str {
        match self {
            Self::PlayerSpawn => "player_spawn",
            Self::SoldierSpawn { .. } => "soldier_spawn",
            Self::Elevator { .. } => "elevator",
            Self::Trigger { .. } => "trigger",
            Self::Hurt { .. } => "hurt",
            Self::JumpPad { .. } => "jump_pad",
            Self::Teleporter { .. } => "teleporter",
            Self::Pickup { .. } => "pickup",
            Self::Target => "target",
            Self::Other { kind } => kind,
        }
    }
}

/// A node marked with `extras.entity`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EntityMarker {
    pub name: String,
    pub kind: EntityKind,
    /// World transform of the node.
    pub transform: Transform,
    /// The node's own and its descendants' triangles in the node's local space (apply
    /// `transform` to place them); `None` when it has no triangles.
    pub mesh: Option<TriMesh>,
}

/// `KHR_lights_punctual` light type.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum LightKind {
    Directional,
    Point,
    /// Cone half-angles in radians.
    Spot {
        inner_cone: f32,
        outer_cone: f32,
    },
}

/// A light placed by a node; units as in `KHR_lights_punctual` (point/spot candela,
/// directional lux).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Light {
    pub name: String,
    pub kind: LightKind,
    /// Linear RGB.
    pub color: [f32; 3],
    pub intensity: f32,
    /// Distance where the light reaches zero; `None` means unlimited.
    pub range: Option<f32>,
    /// World position of the node.
    pub position: [f32; 3],
    /// Unit world direction the light shines in (the node's -Z).
    pub direction: [f32; 3],
}

/// Everything the game needs from a map file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapData {
    /// The file path or name the map was loaded from; errors and logs name it.
    pub source: String,
    /// SHA-256 of the map file bytes followed by the bytes of each external buffer in buffer
    /// order: two peers loaded the same map when their digests match.
    pub digest: [u8; 32],
    /// Every static triangle, in world space.
    pub world: TriMesh,
    /// Named static nodes, in scene traversal order.
    pub features: Vec<Feature>,
    /// Entity markers, in scene traversal order.
    pub entities: Vec<EntityMarker>,
    /// Lights, in scene traversal order.
    pub lights: Vec<Light>,
    /// Bounds of the world triangles, the entity positions and the placed entity meshes.
    pub bounds: Aabb,
    /// The scene's `extras.kill_height`: below it a body has fallen out of the world. `None`:
    /// [`MapData::kill_height`]'s default.
    pub kill_height: Option<f32>,
}

/// How far below the lowest static triangle the default kill height lies (metres): a body
/// that falls past the bottom of the map dies about a second and a half after it leaves the
/// lowest floor.
pub const KILL_MARGIN: f32 = 10.0;

impl MapData {
    /// The height (world Y, metres) below which a body has fallen out of the world and dies:
    /// the map's own `kill_height`, else the bottom of the static geometry minus
    /// [`KILL_MARGIN`].
    pub fn kill_height(&self) -> f64 {
        let bottom = self.world.bounds().map_or(self.bounds.min[1], |b| b.min[1]);
        f64::from(self.kill_height.unwrap_or(bottom - KILL_MARGIN))
    }

    /// The first feature called `name`.
    pub fn feature(&self, name: &str) -> Option<&Feature> {
        self.features.iter().find(|f| f.name == name)
    }

    /// The first entity called `name`.
    pub fn entity(&self, name: &str) -> Option<&EntityMarker> {
        self.entities.iter().find(|e| e.name == name)
    }

    /// Entities whose kind satisfies `pred`, e.g.
    /// `map.entities_of(|k| matches!(k, EntityKind::PlayerSpawn))`.
    pub fn entities_of<'a, P>(&'a self, pred: P) -> impl Iterator<Item = &'a EntityMarker> + 'a
    where
        P: Fn(&EntityKind) -> bool + 'a,
    {
        self.entities.iter().filter(move |e| pred(&e.kind))
    }

    /// Entities whose `"entity"` tag is `tag` (`"player_spawn"`, `"trigger"`, …).
    pub fn entities_tagged<'a>(
        &'a self,
        tag: &'a str,
    ) -> impl Iterator<Item = &'a EntityMarker> + 'a {
        self.entities_of(move |k| k.tag() == tag)
    }

    /// The world triangles of a feature.
    pub fn feature_triangles(&self, feature: &Feature) -> impl Iterator<Item = [[f32; 3]; 3]> + '_ {
        feature.triangles.clone().map(|i| self.world.triangle(i))
    }

    /// The digest as lowercase hex.
    pub fn digest_hex(&self) -> String {
        self.digest.iter().map(|b| format!("{b:02x}")).collect()
    }
}
