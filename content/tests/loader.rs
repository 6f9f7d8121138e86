//! The glTF loader on hand-built documents: transforms down the hierarchy, index widths,
//! strides, strips and fans, entity meshes in local space, lights, the three buffer sources
//! (GLB BIN chunk, data: URI, external file), and one test per error variant.

mod common;

use common::{Doc, TRIANGLES, prim, temp_dir};
use engine_content::{
    EntityKind, KILL_MARGIN, LightKind, MapData, MapError, load_map_bytes, load_map_file,
};
use serde_json::json;

const H: f32 = std::f32::consts::FRAC_1_SQRT_2;

/// A document exercising most of the loader; see the assertions in `check_scene`.
fn scene_doc() -> Doc {
    let mut d = Doc::new();
    let tri = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];

    // parent (T = (10,0,0), S = 2) → child (quarter turn about +Y), u16 indices.
    let pos = d.positions(&tri);
    let idx = d.indices_u16(&[0, 1, 2]);
    let mesh_a = d.mesh(vec![prim(pos, Some(idx), TRIANGLES)]);
    let child = d.node(json!({"name": "child", "mesh": mesh_a, "rotation": [0.0, H, 0.0, H]}));
    let parent = d.node(json!({"name": "parent", "translation": [10.0, 0.0, 0.0],
                                "scale": [2.0, 2.0, 2.0], "children": [child]}));
    d.root(parent);

    // A column-major matrix translating by (0, 5, 0); u8 indices, with a degenerate triangle.
    let pos = d.positions(&tri);
    let idx = d.indices_u8(&[0, 1, 2, 0, 0, 1]);
    let mesh_b = d.mesh(vec![prim(pos, Some(idx), TRIANGLES)]);
    let m = d.node(json!({"name": "matrix_node", "mesh": mesh_b, "matrix":
        [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 5.0, 0.0, 1.0]}));
    d.root(m);

    // Mirrored in x: the loader must flip the winding to keep the front face up; u32 indices.
    let pos = d.positions(&tri);
    let idx = d.indices_u32(&[0, 1, 2]);
    let mesh_c = d.mesh(vec![prim(pos, Some(idx), TRIANGLES)]);
    let mirrored = d.node(
        json!({"name": "mirrored", "mesh": mesh_c, "scale": [-1.0, 1.0, 1.0],
                                  "translation": [0.0, 0.0, 20.0]}),
    );
    d.root(mirrored);

    // Interleaved positions (stride 20: xyz + 8 junk bytes), non-indexed strip and fan, and a
    // POINTS primitive that is skipped.
    let strip = [
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
    ];
    let fan = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [-1.0, 0.5, 0.0],
    ];
    let mut bytes = Vec::new();
    for p in strip.iter().chain(&fan) {
        bytes.extend(p.iter().flat_map(|v: &f32| v.to_le_bytes()));
        bytes.extend([0xAB; 8]);
    }
    let view = d.view(&bytes, Some(20));
    let strip_acc = d.accessor(view, 0, 5126, 4, "VEC3");
    let fan_acc = d.accessor(view, 4 * 20, 5126, 5, "VEC3");
    let mesh_d = d.mesh(vec![
        prim(strip_acc, None, 5),
        prim(fan_acc, None, 6),
        prim(fan_acc, None, 0),
    ]);
    let inter =
        d.node(json!({"name": "interleaved", "mesh": mesh_d, "translation": [0.0, 0.0, -30.0]}));
    d.root(inter);

    // An entity whose child mesh belongs to it, in its local space.
    let pos = d.positions(&tri);
    let mesh_e = d.mesh(vec![prim(pos, None, TRIANGLES)]);
    let part =
        d.node(json!({"name": "spawn_part", "mesh": mesh_e, "translation": [0.0, 1.0, 0.0]}));
    let spawn = d.node(
        json!({"name": "spawn_a", "translation": [1.0, 0.0, 2.0], "children": [part],
                               "extras": {"entity": "player_spawn", "note": "ignored key"}}),
    );
    d.root(spawn);
    let soldier = d.node(json!({"name": "soldier_a", "translation": [3.0, 0.0, 3.0],
        "extras": {"entity": "soldier_spawn", "waypoints": [[3, 0, 3], [6.5, 0, 3]]}}));
    d.root(soldier);
    let unknown = d.node(json!({"name": "thing", "extras": {"entity": "lamp_post"}}));
    d.root(unknown);
    // Ordinary extras without "entity" leave a node static.
    let pos = d.positions(&tri);
    let mesh_f = d.mesh(vec![prim(pos, None, TRIANGLES)]);
    let tagged =
        d.node(json!({"name": "tagged_static", "mesh": mesh_f, "extras": {"colour": "red"}}));
    d.root(tagged);

    // Lights.
    d.json["extensionsUsed"] = json!(["KHR_lights_punctual"]);
    d.json["extensions"] = json!({"KHR_lights_punctual": {"lights": [
        {"type": "point", "color": [1.0, 0.5, 0.25], "intensity": 30.0, "range": 8.0},
        {"type": "directional", "intensity": 2.0},
        {"type": "spot", "intensity": 50.0, "range": 5.0,
         "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.4}}
    ]}});
    let lamp = d.node(json!({"name": "light_lamp", "translation": [0.0, 3.0, 0.0],
                              "extensions": {"KHR_lights_punctual": {"light": 0}}}));
    let sun = d.node(json!({"name": "light_sun", "rotation": [-H, 0.0, 0.0, H],
                             "extensions": {"KHR_lights_punctual": {"light": 1}}}));
    let spot = d.node(
        json!({"name": "light_spot", "translation": [2.0, 4.0, 0.0], "rotation": [-H, 0.0, 0.0, H],
                              "extensions": {"KHR_lights_punctual": {"light": 2}}}),
    );
    for n in [lamp, sun, spot] {
        d.root(n);
    }
    d
}

fn near(a: [f32; 3], b: [f32; 3]) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() < 1e-5)
}

fn normal(t: [[f32; 3]; 3]) -> [f32; 3] {
    let (a, b, c) = (t[0], t[1], t[2]);
    let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ]
}

fn check_scene(m: &MapData) {
    // 1 + 2 (one degenerate, kept) + 1 + 2 (strip) + 3 (fan) + 1 (tagged_static).
    assert_eq!(m.world.triangle_count(), 10);
    let names: Vec<&str> = m.features.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "parent",
            "child",
            "matrix_node",
            "mirrored",
            "interleaved",
            "tagged_static"
        ]
    );

    // child: rotate a quarter turn about +Y ((1,0,0) → (0,0,-1), (0,0,-1) → (-1,0,0)),
    // scale 2, translate (10,0,0).
    let child = m.feature("child").expect("child");
    let t = m.world.triangle(child.triangles.start);
    assert!(
        near(t[0], [10.0, 0.0, 0.0])
            && near(t[1], [10.0, 0.0, -2.0])
            && near(t[2], [8.0, 0.0, 0.0]),
        "{t:?}"
    );
    assert_eq!(
        m.feature("parent").expect("parent").triangles,
        child.triangles
    );
    assert!(normal(t)[1] > 0.0);

    let mat = m.feature("matrix_node").expect("matrix");
    assert_eq!(mat.triangles.len(), 2);
    assert!(near(
        m.world.triangle(mat.triangles.start)[1],
        [1.0, 5.0, 0.0]
    ));
    let degenerate = m.world.triangle(mat.triangles.start + 1);
    assert_eq!(degenerate[0], degenerate[1]);

    let mir = m.feature("mirrored").expect("mirrored");
    let t = m.world.triangle(mir.triangles.start);
    assert!(
        normal(t)[1] > 0.0,
        "mirroring flips the winding back: {t:?}"
    );
    assert!((mir.bounds.min[0] + 1.0).abs() < 1e-6 && mir.bounds.min[2] == 19.0);

    let inter = m.feature("interleaved").expect("interleaved");
    assert_eq!(inter.triangles.len(), 5);
    for i in inter.triangles.clone() {
        let n = normal(m.world.triangle(i));
        assert!(
            n[2] > 0.0,
            "strip and fan keep counter-clockwise order facing +z: {n:?}"
        );
    }
    assert_eq!(inter.bounds.min, [-1.0, 0.0, -30.0]);

    // Entities.
    assert_eq!(m.entities.len(), 3);
    let spawn = m.entity("spawn_a").expect("spawn");
    assert_eq!(spawn.kind, EntityKind::PlayerSpawn);
    assert_eq!(spawn.transform.translation, [1.0, 0.0, 2.0]);
    let mesh = spawn.mesh.as_ref().expect("entity mesh from its child");
    assert_eq!(
        mesh.positions,
        vec![[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, -1.0]]
    );
    assert_eq!(
        m.entity("soldier_a").expect("soldier").kind,
        EntityKind::SoldierSpawn {
            waypoints: vec![[3.0, 0.0, 3.0], [6.5, 0.0, 3.0]]
        }
    );
    let thing = m.entity("thing").expect("unknown kind");
    assert_eq!(
        thing.kind,
        EntityKind::Other {
            kind: "lamp_post".into()
        }
    );
    assert!(thing.mesh.is_none());
    assert_eq!(m.entities_tagged("lamp_post").count(), 1);

    // Lights: the sun's -Z is turned to point down.
    assert_eq!(m.lights.len(), 3);
    let lamp = &m.lights[0];
    assert_eq!(
        (lamp.kind, lamp.range, lamp.position),
        (LightKind::Point, Some(8.0), [0.0, 3.0, 0.0])
    );
    assert_eq!(lamp.color, [1.0, 0.5, 0.25]);
    let sun = &m.lights[1];
    assert_eq!(sun.kind, LightKind::Directional);
    assert!(near(sun.direction, [0.0, -1.0, 0.0]), "{:?}", sun.direction);
    let spot = &m.lights[2];
    assert_eq!(
        spot.kind,
        LightKind::Spot {
            inner_cone: 0.2,
            outer_cone: 0.4
        }
    );
    assert!(near(spot.direction, [0.0, -1.0, 0.0]) && spot.position == [2.0, 4.0, 0.0]);

    // Bounds hold the world and the entities.
    assert!(
        m.bounds.contains_point([10.0, 0.0, -2.0]) && m.bounds.contains_point([6.5, 0.0, 3.0])
            || m.bounds.contains_point([3.0, 0.0, 3.0])
    );
    assert!(
        m.bounds.contains_point([1.0, 1.0, 2.0]),
        "placed entity mesh"
    );
}

#[test]
fn glb_data_uri_and_external_buffers_give_the_same_map() {
    let d = scene_doc();
    let from_glb = load_map_bytes("scene.glb", &d.glb()).expect("GLB loads");
    check_scene(&from_glb);
    let from_data_uri = load_map_bytes("scene.gltf", &d.gltf_data_uri()).expect("data URI loads");
    check_scene(&from_data_uri);

    let dir = temp_dir("external");
    let (json, bin) = d.gltf_external("geo%20data.bin");
    std::fs::write(dir.join("scene.gltf"), json).expect("write gltf");
    std::fs::write(dir.join("geo data.bin"), &bin).expect("write bin");
    let from_file = load_map_file(&dir.join("scene.gltf")).expect("external buffer loads");
    check_scene(&from_file);
    assert!(from_file.source.ends_with("scene.gltf"));

    for other in [&from_data_uri, &from_file] {
        assert_eq!(other.world, from_glb.world);
        assert_eq!(other.features, from_glb.features);
        assert_eq!(other.entities, from_glb.entities);
        assert_eq!(other.lights, from_glb.lights);
    }
    assert_ne!(from_file.digest, from_glb.digest);
    // The external file's digest covers the buffer too.
    std::fs::write(dir.join("geo data.bin"), {
        let mut b = bin.clone();
        b[0] ^= 1;
        b
    })
    .expect("rewrite bin");
    let changed = load_map_file(&dir.join("scene.gltf")).expect("still loads");
    assert_ne!(changed.digest, from_file.digest);
    let _ = std::fs::remove_dir_all(&dir);
}

fn err_of(source: &str, bytes: &[u8]) -> MapError {
    let e = load_map_bytes(source, bytes).expect_err("must fail");
    check_names_source(&e, source);
    e
}

fn check_names_source(e: &MapError, source: &str) {
    assert_eq!(e.file(), source);
    assert!(e.to_string().starts_with(&format!("{source}: ")), "{e}");
}

fn one_triangle_doc() -> Doc {
    let mut d = Doc::new();
    d.simple_triangle("t");
    d
}

#[test]
fn truncated_glb_is_a_container_error() {
    let glb = one_triangle_doc().glb();
    for len in [0, 4, 11, 12, 19, glb.len() / 2, glb.len() - 1] {
        if len < 4 {
            continue;
        }
        let e = err_of("cut.glb", &glb[..len]);
        assert!(matches!(e, MapError::Glb { .. }), "{len}: {e}");
    }
    let e = err_of("cut.glb", &glb[..glb.len() - 1]);
    assert!(e.to_string().contains("truncated"), "{e}");
}

#[test]
fn garbage_and_bad_json_are_rejected() {
    let e = err_of("noise.bin", b"\x00\x17 definitely not a model \xff");
    assert!(matches!(e, MapError::NotGltf { .. }), "{e}");
    let e = err_of("empty.gltf", b"");
    assert!(matches!(e, MapError::NotGltf { .. }), "{e}");
    let e = err_of("bad.gltf", br#"{"asset": {"version": "2.0"}, "nodes": [}"#);
    assert!(matches!(e, MapError::Json { .. }), "{e}");
    // JSON that is not a glTF document.
    let e = err_of("wrong.gltf", br#"{"asset": 5}"#);
    assert!(matches!(e, MapError::Json { .. }), "{e}");
}

/// glTF 1.0 files (as older exporters and archives have them) are named for what they are.
#[test]
fn gltf_1_0_is_refused_with_its_version_and_what_to_do() {
    let v1 = br#"{
        "asset": {"version": "1.0", "generator": "collada2gltf"},
        "meshes": {"mesh_0": {"primitives": [{"attributes": {"POSITION": "acc_0"},
            "indices": "acc_1", "primitive": 4}]}},
        "nodes": {"node_0": {"meshes": ["mesh_0"]}},
        "scenes": {"scene_0": {"nodes": ["node_0"]}},
        "scene": "scene_0"
    }"#;
    let e = err_of("duck.gltf", v1);
    assert!(
        matches!(&e, MapError::UnsupportedVersion { version, .. } if version == "1.0"),
        "{e}"
    );
    let text = e.to_string();
    assert!(
        text.contains("glTF 1.0 is not supported") && text.contains("convert it to glTF 2.0"),
        "{text}"
    );
    // A 1.0 file without its asset block is known by its shape.
    let e = err_of("old.gltf", br#"{"meshes": {"m": {"primitives": []}}}"#);
    assert!(matches!(e, MapError::UnsupportedVersion { .. }), "{e}");
    // A document that says 3.0 but parses as 2.0.
    let e = err_of("future.gltf", br#"{"asset": {"version": "3.0"}}"#);
    assert!(
        matches!(&e, MapError::UnsupportedVersion { version, .. } if version == "3.0"),
        "{e}"
    );
}

#[test]
fn out_of_range_index_is_named() {
    let mut d = Doc::new();
    let pos = d.positions(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
    let idx = d.indices_u16(&[0, 1, 7]);
    let mesh = d.mesh(vec![prim(pos, Some(idx), TRIANGLES)]);
    let n = d.node(json!({"mesh": mesh}));
    d.root(n);
    let e = err_of("oob.glb", &d.glb());
    match &e {
        MapError::IndexOutOfRange {
            mesh: 0,
            primitive: 0,
            value: 7,
            vertex_count: 3,
            ..
        } => {}
        other => panic!("{other}"),
    }
}

#[test]
fn missing_external_buffer_names_the_uri() {
    let dir = temp_dir("missing");
    let (json, _) = one_triangle_doc().gltf_external("missing.bin");
    let path = dir.join("arena.gltf");
    std::fs::write(&path, json).expect("write");
    let e = load_map_file(&path).expect_err("missing bin");
    check_names_source(&e, &path.display().to_string());
    assert!(matches!(e, MapError::BufferRead { index: 0, .. }), "{e}");
    assert!(
        e.to_string()
            .contains("buffer 0 uri 'missing.bin' could not be read: "),
        "{e}"
    );
    // From bytes there is no directory to resolve against.
    let (json, _) = one_triangle_doc().gltf_external("x.bin");
    let e = err_of("arena.gltf", &json);
    assert!(matches!(e, MapError::Buffer { index: 0, .. }), "{e}");
    // Unsupported schemes.
    let (json, _) = one_triangle_doc().gltf_external("https://example.com/x.bin");
    std::fs::write(&path, json).expect("write");
    let e = load_map_file(&path).expect_err("scheme");
    assert!(
        matches!(e, MapError::Buffer { .. }) && e.to_string().contains("scheme"),
        "{e}"
    );
    // A missing map file.
    let e = load_map_file(&dir.join("nope.glb")).expect_err("no file");
    assert!(matches!(e, MapError::Io { .. }), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn nan_vertex_is_rejected() {
    let mut d = Doc::new();
    let pos = d.positions(&[[0.0; 3], [f32::NAN, 0.0, 0.0], [0.0, 0.0, 1.0]]);
    let mesh = d.mesh(vec![prim(pos, None, TRIANGLES)]);
    let n = d.node(json!({"mesh": mesh}));
    d.root(n);
    let e = err_of("nan.glb", &d.glb());
    assert!(matches!(e, MapError::NonFinite { .. }), "{e}");
    assert!(e.to_string().contains("vertex 1"), "{e}");
    // Infinite after the node transform.
    let mut d = Doc::new();
    let pos = d.positions(&[[0.0; 3], [3.0e38, 0.0, 0.0], [0.0, 0.0, 1.0]]);
    let mesh = d.mesh(vec![prim(pos, None, TRIANGLES)]);
    let n = d.node(json!({"mesh": mesh, "scale": [10.0, 1.0, 1.0]}));
    d.root(n);
    assert!(matches!(
        err_of("inf.glb", &d.glb()),
        MapError::NonFinite { .. }
    ));
}

#[test]
fn accessor_past_the_buffer_is_rejected() {
    let mut d = Doc::new();
    d.simple_triangle("t");
    d.json["accessors"][0]["count"] = json!(4);
    let e = err_of("long.glb", &d.glb());
    assert!(matches!(e, MapError::Accessor { index: 0, .. }), "{e}");
    // A view past the end of its buffer.
    let mut d = Doc::new();
    d.simple_triangle("t");
    d.json["bufferViews"][0]["byteLength"] = json!(4096);
    d.json["accessors"][0]["count"] = json!(3);
    let e = err_of("view.glb", &d.glb());
    assert!(
        matches!(e, MapError::Accessor { .. }) && e.to_string().contains("past the end"),
        "{e}"
    );
    // Positions that are not VEC3 floats.
    let mut d = Doc::new();
    d.simple_triangle("t");
    d.json["accessors"][0]["componentType"] = json!(5123);
    assert!(matches!(
        err_of("type.glb", &d.glb()),
        MapError::Accessor { .. }
    ));
    // Sparse accessors are refused.
    let mut d = Doc::new();
    d.simple_triangle("t");
    let iv = d.view(&0u32.to_le_bytes(), None);
    let vv = d.view(&[0u8; 12], None);
    d.json["accessors"][0]["sparse"] = json!({"count": 1,
        "indices": {"bufferView": iv, "componentType": 5125}, "values": {"bufferView": vv}});
    let e = err_of("sparse.glb", &d.glb());
    assert!(
        matches!(e, MapError::Accessor { .. }) && e.to_string().contains("sparse"),
        "{e}"
    );
}

#[test]
fn bad_extras_name_the_node_and_key() {
    let mut d = one_triangle_doc();
    let n = d.node(json!({"name": "soldier_x",
        "extras": {"entity": "soldier_spawn", "waypoints": [[1, 0, 2], [1, "up", 2]]}}));
    d.root(n);
    let e = err_of("extras.glb", &d.glb());
    assert!(matches!(e, MapError::Extras { node: 1, .. }), "{e}");
    let s = e.to_string();
    assert!(
        s.contains("soldier_x") && s.contains("waypoints[1][1]"),
        "{s}"
    );
    let mut d = one_triangle_doc();
    let n = d.node(json!({"name": "lift", "extras": {"entity": "elevator", "floors": "ground"}}));
    d.root(n);
    assert!(matches!(
        err_of("lift.glb", &d.glb()),
        MapError::Extras { .. }
    ));
}

#[test]
fn a_scene_without_triangles_is_rejected() {
    let mut d = Doc::new();
    let pos = d.positions(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
    let mesh = d.mesh(vec![prim(pos, None, 0), prim(pos, None, 1)]);
    let n = d.node(json!({"name": "points", "mesh": mesh}));
    d.root(n);
    let e = err_of("foo.glb", &d.glb());
    assert!(matches!(e, MapError::NoGeometry { .. }));
    assert_eq!(
        e.to_string(),
        "foo.glb: no triangle geometry in the default scene (expected at least one mesh \
         primitive with mode TRIANGLES)"
    );
    // Triangles that only belong to entities do not count as world geometry.
    let mut d = Doc::new();
    let pos = d.positions(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
    let mesh = d.mesh(vec![prim(pos, None, TRIANGLES)]);
    let n = d.node(json!({"mesh": mesh, "extras": {"entity": "player_spawn"}}));
    d.root(n);
    assert!(matches!(
        err_of("only_entities.glb", &d.glb()),
        MapError::NoGeometry { .. }
    ));
    // No scenes at all.
    let mut d = one_triangle_doc();
    d.json.as_object_mut().expect("object").remove("scene");
    d.json["scenes"] = json!([]);
    assert!(matches!(
        err_of("noscene.glb", &d.glb()),
        MapError::NoScene { .. }
    ));
}

#[test]
fn structural_problems_are_errors_not_panics() {
    // A node that is its own child.
    let mut d = one_triangle_doc();
    d.json["nodes"][0]["children"] = json!([0]);
    let e = err_of("cycle.glb", &d.glb());
    assert!(matches!(e, MapError::Hierarchy { .. }), "{e}");
    // A dangling mesh index fails glTF validation.
    let mut d = one_triangle_doc();
    d.json["nodes"][0]["mesh"] = json!(9);
    assert!(matches!(
        err_of("dangling.glb", &d.glb()),
        MapError::Invalid { .. }
    ));
    // A buffer shorter than it claims.
    let mut d = one_triangle_doc();
    let uri = String::from_utf8(d.gltf_data_uri()).expect("utf8");
    let mut j: serde_json::Value = serde_json::from_str(&uri).expect("json");
    j["buffers"][0]["byteLength"] = json!(1000);
    let e = err_of("short.gltf", &serde_json::to_vec(&j).expect("json"));
    assert!(matches!(e, MapError::Buffer { .. }), "{e}");
    // A TRIANGLES primitive whose index count is not a multiple of 3.
    let idx = d.indices_u16(&[0, 1, 2, 0]);
    d.json["meshes"][0]["primitives"][0]["indices"] = json!(idx);
    assert!(matches!(
        err_of("odd.glb", &d.glb()),
        MapError::Primitive { .. }
    ));
    // A zero rotation quaternion.
    let mut d = one_triangle_doc();
    d.json["nodes"][0]["rotation"] = json!([0.0, 0.0, 0.0, 0.0]);
    assert!(matches!(
        err_of("zeroq.glb", &d.glb()),
        MapError::Invalid { .. }
    ));
    // GLB whose buffer 0 has no BIN chunk to live in.
    let mut g = one_triangle_doc().glb();
    let json_len = u32::from_le_bytes([g[12], g[13], g[14], g[15]]) as usize;
    g.truncate(20 + json_len);
    let total = g.len() as u32;
    g[8..12].copy_from_slice(&total.to_le_bytes());
    let e = err_of("nobin.glb", &g);
    assert!(
        matches!(e, MapError::Buffer { .. }) && e.to_string().contains("BIN"),
        "{e}"
    );
}

/// A tiny deterministic generator for the corruption test.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        self.0 >> 33
    }
}

#[test]
fn random_corruption_is_an_error_or_a_map_never_a_panic() {
    let glb = scene_doc().glb();
    let json_len = u32::from_le_bytes([glb[12], glb[13], glb[14], glb[15]]) as usize;
    let mut rng = Lcg(7);
    let mut failures = 0;
    for round in 0..3000 {
        let mut bytes = glb.clone();
        let flips = 1 + rng.next() % 4;
        for _ in 0..flips {
            // Mostly the JSON numbers and the binary data, sometimes the headers.
            let at = match round % 3 {
                0 => 20 + (rng.next() as usize % json_len),
                1 => 20 + json_len + (rng.next() as usize % (glb.len() - 20 - json_len)),
                _ => rng.next() as usize % glb.len(),
            };
            bytes[at] = if round % 2 == 0 {
                rng.next() as u8
            } else {
                b"0123456789-.e"[rng.next() as usize % 13]
            };
        }
        match load_map_bytes("fuzz.glb", &bytes) {
            Ok(m) => assert!(
                m.world
                    .indices
                    .iter()
                    .flatten()
                    .all(|&i| (i as usize) < m.world.positions.len())
            ),
            Err(e) => {
                failures += 1;
                assert!(e.to_string().starts_with("fuzz.glb: "), "{e}");
            }
        }
    }
    assert!(
        failures > 100,
        "corruption should usually be caught ({failures})"
    );
}

#[test]
fn the_kill_height_is_the_scenes_setting_or_a_margin_under_the_geometry() {
    let d = one_triangle_doc();
    let m = load_map_bytes("plain.glb", &d.glb()).expect("loads");
    assert_eq!(m.kill_height, None);
    let bottom = m.world.bounds().expect("geometry").min[1];
    assert_eq!(m.kill_height(), f64::from(bottom - KILL_MARGIN));
    let mut d = one_triangle_doc();
    d.json["scenes"][0]["extras"] = json!({"kill_height": -25.5, "other": "kept apart"});
    let m = load_map_bytes("set.glb", &d.glb()).expect("loads");
    assert_eq!(m.kill_height, Some(-25.5));
    assert_eq!(m.kill_height(), -25.5);
    for bad in [json!("low"), json!(null), json!(1e39), json!([1])] {
        let mut d = one_triangle_doc();
        d.json["scenes"][0]["extras"] = json!({ "kill_height": bad });
        let e = err_of("bad.glb", &d.glb());
        assert!(matches!(e, MapError::SceneExtras { .. }), "{e}");
        assert!(e.to_string().contains("kill_height"), "{e}");
    }
}
