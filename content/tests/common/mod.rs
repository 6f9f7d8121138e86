//! Test helpers: a hand-rolled glTF document builder (GLB, data-URI and external-buffer forms),
//! temp directories, and brute-force geometry probes over `TriMesh`.

#![allow(dead_code, reason = "each test file uses a different subset")]

use std::path::PathBuf;

use base64::Engine as _;
use engine_content::TriMesh;
use serde_json::{Value, json};

pub const TRIANGLES: u32 = 4;

/// A glTF document under construction with one binary buffer.
pub struct Doc {
    pub json: Value,
    pub bin: Vec<u8>,
}

impl Default for Doc {
    fn default() -> Self {
        Self::new()
    }
}

impl Doc {
    pub fn new() -> Self {
        Self {
            json: json!({
                "asset": {"version": "2.0"},
                "scene": 0,
                "scenes": [{"nodes": []}],
                "nodes": [], "meshes": [], "accessors": [], "bufferViews": [],
            }),
            bin: Vec::new(),
        }
    }

    fn push(&mut self, key: &str, v: Value) -> usize {
        let arr = self.json[key].as_array_mut().expect("array");
        arr.push(v);
        arr.len() - 1
    }

    pub fn view(&mut self, bytes: &[u8], stride: Option<usize>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(s) = stride {
            v["byteStride"] = json!(s);
        }
        self.bin.extend_from_slice(bytes);
        self.push("bufferViews", v)
    }

    pub fn accessor(
        &mut self,
        view: usize,
        offset: usize,
        component: u32,
        count: usize,
        ty: &str,
    ) -> usize {
        self.push(
            "accessors",
            json!({"bufferView": view, "byteOffset": offset, "componentType": component,
                   "count": count, "type": ty}),
        )
    }

    pub fn positions(&mut self, p: &[[f32; 3]]) -> usize {
        let bytes: Vec<u8> = p.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, None);
        self.accessor(view, 0, 5126, p.len(), "VEC3")
    }

    pub fn indices_u8(&mut self, i: &[u8]) -> usize {
        let view = self.view(i, None);
        self.accessor(view, 0, 5121, i.len(), "SCALAR")
    }

    pub fn indices_u16(&mut self, i: &[u16]) -> usize {
        let bytes: Vec<u8> = i.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, None);
        self.accessor(view, 0, 5123, i.len(), "SCALAR")
    }

    pub fn indices_u32(&mut self, i: &[u32]) -> usize {
        let bytes: Vec<u8> = i.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, None);
        self.accessor(view, 0, 5125, i.len(), "SCALAR")
    }

    pub fn mesh(&mut self, primitives: Vec<Value>) -> usize {
        self.push("meshes", json!({"primitives": primitives}))
    }

    pub fn node(&mut self, v: Value) -> usize {
        self.push("nodes", v)
    }

    pub fn root(&mut self, node: usize) {
        self.json["scenes"][0]["nodes"]
            .as_array_mut()
            .expect("roots")
            .push(json!(node));
    }

    /// A single-triangle mesh node at the root (so documents have geometry).
    pub fn simple_triangle(&mut self, name: &str) -> usize {
        let pos = self.positions(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]);
        let mesh = self.mesh(vec![prim(pos, None, TRIANGLES)]);
        let n = self.node(json!({"name": name, "mesh": mesh}));
        self.root(n);
        n
    }

    fn with_buffer(&self, buffer: Value) -> Value {
        let mut j = self.json.clone();
        j["buffers"] = json!([buffer]);
        j
    }

    fn padded_bin(&self) -> Vec<u8> {
        let mut b = self.bin.clone();
        while !b.len().is_multiple_of(4) {
            b.push(0);
        }
        b
    }

    pub fn glb(&self) -> Vec<u8> {
        let bin = self.padded_bin();
        let json = self.with_buffer(json!({"byteLength": bin.len()}));
        let mut text = serde_json::to_vec(&json).expect("json");
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let mut out = b"glTF".to_vec();
        out.extend(2u32.to_le_bytes());
        out.extend(((12 + 8 + text.len() + 8 + bin.len()) as u32).to_le_bytes());
        out.extend((text.len() as u32).to_le_bytes());
        out.extend(b"JSON");
        out.extend(text);
        out.extend((bin.len() as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(bin);
        out
    }

    pub fn gltf_data_uri(&self) -> Vec<u8> {
        let bin = self.padded_bin();
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bin)
        );
        serde_json::to_vec_pretty(&self.with_buffer(json!({"byteLength": bin.len(), "uri": uri})))
            .expect("json")
    }

    /// The JSON referencing `uri`, and the buffer bytes to write there.
    pub fn gltf_external(&self, uri: &str) -> (Vec<u8>, Vec<u8>) {
        let bin = self.padded_bin();
        let json = self.with_buffer(json!({"byteLength": bin.len(), "uri": uri}));
        (serde_json::to_vec_pretty(&json).expect("json"), bin)
    }
}

pub fn prim(positions: usize, indices: Option<usize>, mode: u32) -> Value {
    let mut p = json!({"attributes": {"POSITION": positions}, "mode": mode});
    if let Some(i) = indices {
        p["indices"] = json!(i);
    }
    p
}

/// A fresh empty directory under the system temp dir.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("engine-content-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

pub type V = [f64; 3];

pub fn f64s(p: [f32; 3]) -> V {
    p.map(f64::from)
}

fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Ray parameter of the hit with triangle (Möller–Trumbore, both sides), if any.
pub fn ray_triangle(o: V, d: V, t: [V; 3]) -> Option<f64> {
    let e1 = sub(t[1], t[0]);
    let e2 = sub(t[2], t[0]);
    let p = cross(d, e2);
    let det = dot(e1, p);
    if det.abs() < 1e-12 {
        return None;
    }
    let s = sub(o, t[0]);
    let u = dot(s, p) / det;
    if !(-1e-9..=1.0 + 1e-9).contains(&u) {
        return None;
    }
    let q = cross(s, e1);
    let v = dot(d, q) / det;
    if v < -1e-9 || u + v > 1.0 + 1e-9 {
        return None;
    }
    Some(dot(e2, q) / det)
}

pub fn tri(m: &TriMesh, i: usize) -> [V; 3] {
    m.triangle(i).map(f64s)
}

/// Nearest hit distance along unit `d` from `o`.
pub fn cast(m: &TriMesh, o: V, d: V) -> Option<f64> {
    (0..m.triangle_count())
        .filter_map(|i| ray_triangle(o, d, tri(m, i)))
        .filter(|t| *t > 1e-9)
        .min_by(f64::total_cmp)
}

/// Heights of every surface crossing the vertical line at (x, z), sorted.
pub fn heights_at(m: &TriMesh, x: f64, z: f64) -> Vec<f64> {
    let mut h: Vec<f64> = (0..m.triangle_count())
        .filter_map(|i| ray_triangle([x, -100.0, z], [0.0, 1.0, 0.0], tri(m, i)))
        .map(|t| t - 100.0)
        .collect();
    h.sort_by(f64::total_cmp);
    h.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    h
}

fn closest_on_segment(p: V, a: V, b: V) -> V {
    let ab = sub(b, a);
    let t = (dot(sub(p, a), ab) / dot(ab, ab)).clamp(0.0, 1.0);
    [a[0] + ab[0] * t, a[1] + ab[1] * t, a[2] + ab[2] * t]
}

fn dist(a: V, b: V) -> f64 {
    dot(sub(a, b), sub(a, b)).sqrt()
}

/// Euclidean distance from a point to a triangle.
pub fn point_triangle_distance(p: V, t: [V; 3]) -> f64 {
    let n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
    let nn = dot(n, n);
    if nn > 1e-18 {
        let inside = (0..3).all(|k| {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            dot(cross(sub(b, a), sub(p, a)), n) >= 0.0
        });
        if inside {
            return dot(sub(p, t[0]), n).abs() / nn.sqrt();
        }
    }
    (0..3)
        .map(|k| dist(p, closest_on_segment(p, t[k], t[(k + 1) % 3])))
        .fold(f64::INFINITY, f64::min)
}

/// Signed volume enclosed by the triangles (positive when they face outward).
pub fn signed_volume(tris: impl Iterator<Item = [[f32; 3]; 3]>) -> f64 {
    tris.map(|t| {
        let [a, b, c] = t.map(f64s);
        dot(a, cross(b, c)) / 6.0
    })
    .sum()
}
