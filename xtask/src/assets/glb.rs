//! A small glTF 2.0 writer: accumulates buffer views, accessors, meshes (optionally skinned),
//! materials, textures, nodes, skins, keyframe animations and `KHR_lights_punctual` lights, then
//! writes a GLB whose JSON has sorted keys (built
//! here, independent of serde_json's map feature) and whose chunks are 4-byte padded (JSON with
//! spaces, BIN with zeros).

use serde_json::{Map, Value, json};

use super::mesh::Mesh;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;
const TRIANGLES: u32 = 4;

/// An f32 as the shortest JSON number that reads back as the same f32 (so 0.1f32 is written
/// `0.1`, not `0.10000000149011612`).
pub fn num(x: f32) -> Value {
    let x = if x == 0.0 { 0.0 } else { x };
    let shortest: f64 = format!("{x}")
        .parse()
        .expect("Display of a finite f32 parses");
    assert!(shortest.is_finite(), "non-finite value in generated glTF");
    json!(shortest)
}

pub fn nums(xs: &[f32]) -> Value {
    Value::Array(xs.iter().map(|&x| num(x)).collect())
}

pub fn nums64(xs: &[f64]) -> Value {
    Value::Array(xs.iter().map(|&x| num(x as f32)).collect())
}

/// A node to add; `None` fields are omitted.
#[derive(Debug, Default)]
pub struct NodeSpec {
    pub name: String,
    pub mesh: Option<usize>,
    pub translation: Option<[f64; 3]>,
    pub rotation: Option<[f64; 4]>,
    pub extras: Option<Value>,
    pub light: Option<usize>,
    /// The skin deforming this node's mesh (glTF then ignores the node's own transform).
    pub skin: Option<usize>,
    pub children: Vec<usize>,
}

/// A primitive's per-vertex skin influences (`JOINTS_0`, `WEIGHTS_0`): four joints (indices
/// into the skin's `joints`) and their weights, which sum to 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Influences {
    pub joints: Vec<[u8; 4]>,
    pub weights: Vec<[f32; 4]>,
}

impl Influences {
    /// Rigid binding: vertex `i` follows joint `joint_of_vertex[i]` alone (weights [1, 0, 0, 0]).
    pub fn rigid(joint_of_vertex: &[u8]) -> Self {
        Self {
            joints: joint_of_vertex.iter().map(|&j| [j, 0, 0, 0]).collect(),
            weights: vec![[1.0, 0.0, 0.0, 0.0]; joint_of_vertex.len()],
        }
    }
}

/// The key values of one LINEAR animation channel, one per key time; the variant is the
/// node property it drives.
#[derive(Debug, Clone, PartialEq)]
pub enum Keyframes {
    Translation(Vec<[f32; 3]>),
    /// Unit quaternions `[x, y, z, w]`.
    Rotation(Vec<[f32; 4]>),
}

/// One animation channel: a node, its key times (seconds, finite, not decreasing) and values.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimChannel {
    pub node: usize,
    pub times: Vec<f32>,
    pub values: Keyframes,
}

#[derive(Debug, Default)]
pub struct GltfBuilder {
    bin: Vec<u8>,
    buffer_views: Vec<Value>,
    accessors: Vec<Value>,
    meshes: Vec<Value>,
    materials: Vec<Value>,
    textures: Vec<Value>,
    images: Vec<Value>,
    nodes: Vec<Value>,
    skins: Vec<Value>,
    animations: Vec<Value>,
    lights: Vec<Value>,
    roots: Vec<usize>,
}

impl GltfBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        self.buffer_views.push(v);
        self.buffer_views.len() - 1
    }

    /// An accessor over `bytes` in a buffer view of its own.
    fn accessor(
        &mut self,
        bytes: &[u8],
        component_type: u32,
        count: usize,
        ty: &str,
        target: Option<u32>,
    ) -> usize {
        let view = self.view(bytes, target);
        self.accessors.push(json!({
            "bufferView": view, "componentType": component_type, "count": count, "type": ty
        }));
        self.accessors.len() - 1
    }

    /// A FLOAT accessor; `target` is the buffer view's (ARRAY_BUFFER for vertex attributes,
    /// none for animation keys and inverse bind matrices); with `bounds`, its min and max.
    fn float_accessor<const N: usize>(
        &mut self,
        data: &[[f32; N]],
        ty: &str,
        bounds: bool,
        target: Option<u32>,
    ) -> usize {
        let bytes: Vec<u8> = data
            .iter()
            .flatten()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        let a = self.accessor(&bytes, FLOAT, data.len(), ty, target);
        if bounds {
            let mut lo = [f32::INFINITY; N];
            let mut hi = [f32::NEG_INFINITY; N];
            for v in data {
                for k in 0..N {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
            self.accessors[a]["min"] = nums(&lo);
            self.accessors[a]["max"] = nums(&hi);
        }
        a
    }

    fn index_accessor(&mut self, indices: &[u32]) -> usize {
        let max = indices.iter().copied().max().unwrap_or(0);
        let (bytes, ty): (Vec<u8>, u32) = if max < u32::from(u16::MAX) {
            let b = indices
                .iter()
                .flat_map(|&i| (i as u16).to_le_bytes())
                .collect();
            (b, UNSIGNED_SHORT)
        } else {
            (
                indices.iter().flat_map(|i| i.to_le_bytes()).collect(),
                UNSIGNED_INT,
            )
        };
        self.accessor(
            &bytes,
            ty,
            indices.len(),
            "SCALAR",
            Some(ELEMENT_ARRAY_BUFFER),
        )
    }

    /// One triangle primitive of `m` drawn with `material`, with `JOINTS_0` (UNSIGNED_BYTE
    /// VEC4) and `WEIGHTS_0` (FLOAT VEC4) where `skin` is given.
    fn primitive(&mut self, m: &Mesh, material: usize, skin: Option<&Influences>) -> Value {
        let position = self.float_accessor(&m.positions, "VEC3", true, Some(ARRAY_BUFFER));
        let normal = self.float_accessor(&m.normals, "VEC3", false, Some(ARRAY_BUFFER));
        let texcoord = self.float_accessor(&m.uvs, "VEC2", false, Some(ARRAY_BUFFER));
        let tangent = self.float_accessor(&m.tangents, "VEC4", false, Some(ARRAY_BUFFER));
        let mut attributes = json!({
            "POSITION": position, "NORMAL": normal, "TEXCOORD_0": texcoord, "TANGENT": tangent
        });
        if let Some(skin) = skin {
            let n = m.vertex_count();
            assert!(
                skin.joints.len() == n && skin.weights.len() == n,
                "{} joints and {} weights for {n} vertices",
                skin.joints.len(),
                skin.weights.len()
            );
            assert!(
                skin.weights
                    .iter()
                    .all(|w| w.iter().all(|&x| x >= 0.0)
                        && (w.iter().sum::<f32>() - 1.0).abs() < 1e-6),
                "skin weights must be non-negative and sum to 1"
            );
            let bytes: Vec<u8> = skin.joints.iter().flatten().copied().collect();
            attributes["JOINTS_0"] =
                json!(self.accessor(&bytes, UNSIGNED_BYTE, n, "VEC4", Some(ARRAY_BUFFER)));
            attributes["WEIGHTS_0"] =
                json!(self.float_accessor(&skin.weights, "VEC4", false, Some(ARRAY_BUFFER)));
        }
        let indices = self.index_accessor(&m.indices);
        json!({
            "attributes": attributes,
            "indices": indices,
            "material": material,
            "mode": TRIANGLES,
        })
    }

    fn push_mesh(&mut self, name: &str, primitives: Vec<Value>) -> usize {
        self.meshes
            .push(json!({"name": name, "primitives": primitives}));
        self.meshes.len() - 1
    }

    /// A mesh with one primitive per (geometry, material) pair.
    pub fn mesh(&mut self, name: &str, primitives: &[(&Mesh, usize)]) -> usize {
        let prims = primitives
            .iter()
            .map(|&(m, material)| self.primitive(m, material, None))
            .collect();
        self.push_mesh(name, prims)
    }

    /// A skinned mesh with one primitive per (geometry, material, per-vertex influences)
    /// triple; the node drawing it names the skin ([`NodeSpec::skin`]).
    pub fn skinned_mesh(
        &mut self,
        name: &str,
        primitives: &[(&Mesh, usize, &Influences)],
    ) -> usize {
        let prims = primitives
            .iter()
            .map(|&(m, material, skin)| self.primitive(m, material, Some(skin)))
            .collect();
        self.push_mesh(name, prims)
    }

    /// A skin over `joints` (node indices; joint index = position in the list) with one
    /// column-major inverse bind matrix per joint (FLOAT MAT4).
    pub fn skin(&mut self, name: &str, joints: &[usize], inverse_bind: &[[f32; 16]]) -> usize {
        assert!(
            !joints.is_empty() && joints.len() <= 256,
            "a skin has 1..=256 joints, not {}",
            joints.len()
        );
        assert_eq!(
            joints.len(),
            inverse_bind.len(),
            "one inverse bind matrix per joint"
        );
        let ibm = self.float_accessor(inverse_bind, "MAT4", false, None);
        self.skins
            .push(json!({"name": name, "joints": joints, "inverseBindMatrices": ibm}));
        self.skins.len() - 1
    }

    /// An animation of LINEAR channels, one sampler each; channels with the same key times
    /// share one input accessor (with the min and max glTF requires).
    pub fn animation(&mut self, name: &str, channels: &[AnimChannel]) -> usize {
        let mut inputs: Vec<(&[f32], usize)> = Vec::new();
        let mut samplers = Vec::new();
        let mut targets = Vec::new();
        for (i, ch) in channels.iter().enumerate() {
            let keys = ch.times.len();
            assert!(
                keys > 0
                    && ch.times.iter().all(|t| t.is_finite())
                    && ch.times.windows(2).all(|w| w[0] <= w[1]),
                "{name}, channel {i}: key times must be finite and not decrease"
            );
            let input = match inputs.iter().find(|(t, _)| *t == ch.times.as_slice()) {
                Some(&(_, a)) => a,
                None => {
                    let times: Vec<[f32; 1]> = ch.times.iter().map(|&t| [t]).collect();
                    let a = self.float_accessor(&times, "SCALAR", true, None);
                    inputs.push((&ch.times, a));
                    a
                }
            };
            let (path, output, values) = match &ch.values {
                Keyframes::Translation(v) => (
                    "translation",
                    self.float_accessor(v, "VEC3", false, None),
                    v.len(),
                ),
                Keyframes::Rotation(v) => {
                    assert!(
                        v.iter().all(|q| {
                            let len2: f32 = q.iter().map(|x| x * x).sum();
                            (len2 - 1.0).abs() < 1e-5
                        }),
                        "{name}, channel {i}: rotations must be unit quaternions"
                    );
                    (
                        "rotation",
                        self.float_accessor(v, "VEC4", false, None),
                        v.len(),
                    )
                }
            };
            assert_eq!(values, keys, "{name}, channel {i}: one value per key");
            samplers.push(json!({"input": input, "output": output, "interpolation": "LINEAR"}));
            targets.push(json!({"sampler": i, "target": {"node": ch.node, "path": path}}));
        }
        self.animations
            .push(json!({"name": name, "channels": targets, "samplers": samplers}));
        self.animations.len() - 1
    }

    /// A PNG image stored in the binary chunk and a texture sampling it with repeat wrapping
    /// and trilinear filtering (sampler 0).
    pub fn png_texture(&mut self, name: &str, png: &[u8]) -> usize {
        let view = self.view(png, None);
        self.images
            .push(json!({"name": name, "bufferView": view, "mimeType": "image/png"}));
        self.textures
            .push(json!({"name": name, "sampler": 0, "source": self.images.len() - 1}));
        self.textures.len() - 1
    }

    pub fn material(&mut self, m: Value) -> usize {
        self.materials.push(m);
        self.materials.len() - 1
    }

    pub fn light(&mut self, l: Value) -> usize {
        self.lights.push(l);
        self.lights.len() - 1
    }

    pub fn node(&mut self, spec: NodeSpec) -> usize {
        let mut n = json!({"name": spec.name});
        if let Some(m) = spec.mesh {
            n["mesh"] = json!(m);
        }
        if let Some(t) = spec.translation {
            n["translation"] = nums64(&t);
        }
        if let Some(r) = spec.rotation {
            n["rotation"] = nums64(&r);
        }
        if let Some(e) = spec.extras {
            n["extras"] = e;
        }
        if let Some(s) = spec.skin {
            n["skin"] = json!(s);
        }
        if let Some(l) = spec.light {
            n["extensions"] = json!({"KHR_lights_punctual": {"light": l}});
        }
        if !spec.children.is_empty() {
            n["children"] = json!(spec.children);
        }
        self.nodes.push(n);
        self.nodes.len() - 1
    }

    pub fn root(&mut self, node: usize) {
        self.roots.push(node);
    }

    /// The GLB file.
    pub fn finish(mut self, scene_name: &str) -> Vec<u8> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut root = json!({
            "asset": {"version": "2.0", "generator": "engine xtask gen-assets"},
            "scene": 0,
            "scenes": [{"name": scene_name, "nodes": self.roots}],
            "nodes": self.nodes,
            "meshes": self.meshes,
            "accessors": self.accessors,
            "bufferViews": self.buffer_views,
            "buffers": [{"byteLength": self.bin.len()}],
        });
        if !self.materials.is_empty() {
            root["materials"] = Value::Array(self.materials);
        }
        if !self.textures.is_empty() {
            root["textures"] = Value::Array(self.textures);
            root["images"] = Value::Array(self.images);
            root["samplers"] =
                json!([{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]);
        }
        if !self.skins.is_empty() {
            root["skins"] = Value::Array(self.skins);
        }
        if !self.animations.is_empty() {
            root["animations"] = Value::Array(self.animations);
        }
        if !self.lights.is_empty() {
            root["extensionsUsed"] = json!(["KHR_lights_punctual"]);
            root["extensions"] = json!({"KHR_lights_punctual": {"lights": self.lights}});
        }
        let mut text = String::new();
        write_sorted(&root, &mut text);
        let mut json = text.into_bytes();
        while !json.len().is_multiple_of(4) {
            json.push(b' ');
        }
        let total = 12 + 8 + json.len() + 8 + self.bin.len();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&u32::try_from(total).expect("GLB under 4 GiB").to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json);
        out.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&self.bin);
        out
    }
}

/// Compact JSON with object keys in byte order at every level.
pub fn write_sorted(v: &Value, out: &mut String) {
    match v {
        Value::Object(map) => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&Value::String((*k).clone()).to_string());
                out.push(':');
                write_sorted(&map[k.as_str()], out);
            }
            out.push('}');
        }
        Value::Array(items) => {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_sorted(item, out);
            }
            out.push(']');
        }
        scalar => out.push_str(&scalar.to_string()),
    }
}

/// An object from key/value pairs (for callers building extras).
pub fn object(pairs: impl IntoIterator<Item = (&'static str, Value)>) -> Value {
    Value::Object(
        pairs
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v))
            .collect::<Map<_, _>>(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_shortest_f32_decimals() {
        assert_eq!(num(0.1).to_string(), "0.1");
        assert_eq!(num(2.99).to_string(), "2.99");
        assert_eq!(num(-0.0).to_string(), "0.0");
        assert_eq!(num(4.0).to_string(), "4.0");
        assert_eq!((num(1.0e-7).as_f64().expect("number") as f32), 1.0e-7);
    }

    #[test]
    fn keys_are_sorted_at_every_level() {
        let mut s = String::new();
        write_sorted(
            &json!({"b": 1, "a": {"z": [true, null], "y": "q\""}}),
            &mut s,
        );
        assert_eq!(s, r#"{"a":{"y":"q\"","z":[true,null]},"b":1}"#);
    }

    #[test]
    fn glb_chunks_are_padded_and_lengths_add_up() {
        let mut b = GltfBuilder::new();
        let mut m = Mesh::new(2.0);
        m.cuboid([0.0; 3], [1.0; 3]);
        let mat = b.material(json!({"name": "x"}));
        let mesh = b.mesh("box", &[(&m, mat)]);
        let n = b.node(NodeSpec {
            name: "box".into(),
            mesh: Some(mesh),
            ..NodeSpec::default()
        });
        b.root(n);
        let glb = b.finish("t");
        let u32_at = |i: usize| u32::from_le_bytes([glb[i], glb[i + 1], glb[i + 2], glb[i + 3]]);
        assert_eq!(&glb[0..4], b"glTF");
        assert_eq!(u32_at(8) as usize, glb.len());
        let json_len = u32_at(12) as usize;
        assert_eq!(json_len % 4, 0);
        assert_eq!(&glb[16..20], b"JSON");
        let bin_at = 20 + json_len;
        assert_eq!(&glb[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(u32_at(bin_at) as usize % 4, 0);
        assert_eq!(bin_at + 8 + u32_at(bin_at) as usize, glb.len());
        let doc: Value = serde_json::from_slice(&glb[20..bin_at]).expect("valid JSON");
        assert_eq!(doc["accessors"][0]["min"], json!([0.0, 0.0, 0.0]));
        assert_eq!(doc["accessors"][0]["max"], json!([1.0, 1.0, 1.0]));
        assert_eq!(doc["accessors"][4]["componentType"], json!(UNSIGNED_SHORT));
    }

    #[test]
    fn skins_and_animations_are_written_only_when_added() {
        let doc = |b: GltfBuilder| -> Value {
            let glb = b.finish("t");
            let len = u32::from_le_bytes([glb[12], glb[13], glb[14], glb[15]]) as usize;
            serde_json::from_slice(&glb[20..20 + len]).expect("valid JSON")
        };
        let mut m = Mesh::new(1.0);
        m.cuboid([0.0; 3], [1.0; 3]);
        let mut b = GltfBuilder::new();
        b.mesh("box", &[(&m, 0)]);
        let plain = doc(b);
        assert!(plain.get("skins").is_none() && plain.get("animations").is_none());

        let mut b = GltfBuilder::new();
        let influences = Influences::rigid(&vec![1; m.vertex_count()]);
        let mesh = b.skinned_mesh("box", &[(&m, 0, &influences)]);
        let root = b.node(NodeSpec {
            name: "root".into(),
            children: vec![1],
            ..NodeSpec::default()
        });
        let tip = b.node(NodeSpec {
            name: "tip".into(),
            translation: Some([0.0, 1.0, 0.0]),
            ..NodeSpec::default()
        });
        let mut ibm = [0.0; 16];
        ibm[0] = 1.0;
        ibm[5] = 1.0;
        ibm[10] = 1.0;
        ibm[15] = 1.0;
        let mut tip_ibm = ibm;
        tip_ibm[13] = -1.0;
        let skin = b.skin("rig", &[root, tip], &[ibm, tip_ibm]);
        let n = b.node(NodeSpec {
            name: "box".into(),
            mesh: Some(mesh),
            skin: Some(skin),
            ..NodeSpec::default()
        });
        b.root(root);
        b.root(n);
        let h = std::f32::consts::FRAC_1_SQRT_2;
        b.animation(
            "bend",
            &[
                AnimChannel {
                    node: tip,
                    times: vec![0.0, 1.0],
                    values: Keyframes::Rotation(vec![[0.0, 0.0, 0.0, 1.0], [h, 0.0, 0.0, h]]),
                },
                AnimChannel {
                    node: root,
                    times: vec![0.0, 1.0],
                    values: Keyframes::Translation(vec![[0.0; 3], [0.0, 0.5, 0.0]]),
                },
            ],
        );
        let d = doc(b);
        let attributes = &d["meshes"][0]["primitives"][0]["attributes"];
        let joints = &d["accessors"][attributes["JOINTS_0"].as_u64().expect("joints") as usize];
        assert_eq!(joints["componentType"], json!(UNSIGNED_BYTE));
        assert_eq!(joints["type"], json!("VEC4"));
        let weights = &d["accessors"][attributes["WEIGHTS_0"].as_u64().expect("w") as usize];
        assert_eq!(
            (&weights["componentType"], &weights["type"]),
            (&json!(FLOAT), &json!("VEC4"))
        );
        assert_eq!(d["nodes"][2]["skin"], json!(0));
        assert_eq!(d["skins"][0]["joints"], json!([0, 1]));
        let ibm =
            &d["accessors"][d["skins"][0]["inverseBindMatrices"].as_u64().expect("ibm") as usize];
        assert_eq!((&ibm["type"], &ibm["count"]), (&json!("MAT4"), &json!(2)));
        assert!(
            d["bufferViews"][ibm["bufferView"].as_u64().expect("view") as usize]
                .get("target")
                .is_none()
        );
        let anim = &d["animations"][0];
        assert_eq!(anim["name"], json!("bend"));
        assert_eq!(
            anim["channels"][1]["target"],
            json!({"node": 0, "path": "translation"})
        );
        // Both channels share one input accessor, with the min and max glTF requires.
        let (s0, s1) = (&anim["samplers"][0], &anim["samplers"][1]);
        assert_eq!(s0["input"], s1["input"]);
        assert_eq!(s0["interpolation"], json!("LINEAR"));
        let input = &d["accessors"][s0["input"].as_u64().expect("input") as usize];
        assert_eq!(
            (&input["min"], &input["max"]),
            (&json!([0.0]), &json!([1.0]))
        );
    }
}
