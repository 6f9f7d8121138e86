//! A small glTF 2.0 writer: accumulates buffer views, accessors, meshes, materials, textures,
//! nodes and `KHR_lights_punctual` lights, then writes a GLB whose JSON has sorted keys (built
//! here, independent of serde_json's map feature) and whose chunks are 4-byte padded (JSON with
//! spaces, BIN with zeros).

use serde_json::{Map, Value, json};

use super::mesh::Mesh;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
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
    pub children: Vec<usize>,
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

    fn float_accessor<const N: usize>(
        &mut self,
        data: &[[f32; N]],
        ty: &str,
        bounds: bool,
    ) -> usize {
        let bytes: Vec<u8> = data
            .iter()
            .flatten()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        let mut a =
            json!({"bufferView": view, "componentType": FLOAT, "count": data.len(), "type": ty});
        if bounds {
            let mut lo = [f32::INFINITY; N];
            let mut hi = [f32::NEG_INFINITY; N];
            for v in data {
                for k in 0..N {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
            a["min"] = nums(&lo);
            a["max"] = nums(&hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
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
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        self.accessors.push(json!({
            "bufferView": view, "componentType": ty, "count": indices.len(), "type": "SCALAR"
        }));
        self.accessors.len() - 1
    }

    /// A mesh with one primitive per (geometry, material) pair.
    pub fn mesh(&mut self, name: &str, primitives: &[(&Mesh, usize)]) -> usize {
        let mut prims = Vec::new();
        for (m, material) in primitives {
            let position = self.float_accessor(&m.positions, "VEC3", true);
            let normal = self.float_accessor(&m.normals, "VEC3", false);
            let texcoord = self.float_accessor(&m.uvs, "VEC2", false);
            let tangent = self.float_accessor(&m.tangents, "VEC4", false);
            let indices = self.index_accessor(&m.indices);
            prims.push(json!({
                "attributes": {
                    "POSITION": position, "NORMAL": normal, "TEXCOORD_0": texcoord, "TANGENT": tangent
                },
                "indices": indices,
                "material": material,
                "mode": TRIANGLES,
            }));
        }
        self.meshes.push(json!({"name": name, "primitives": prims}));
        self.meshes.len() - 1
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
}
