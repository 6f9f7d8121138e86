//! The client's glTF render loader: bytes (GLB, or JSON glTF with data: URIs, images included)
//! → `engine_client::scene::load_scene_bytes`, which keeps render attributes (normals,
//! tangents, UVs), materials, decoded textures with their mip chains, lights and the render
//! octree. No GPU is touched: what it returns is plain data.
//! Asserted: no panic (a bad file is a `SceneError`); a scene that loads keeps the loader's
//! promises: every index inside its mesh, every submesh and octree draw inside the index list,
//! every material's textures and every submesh's material present, vertices finite with unit
//! normals, textures non-empty and at most `MAX_TEXTURE_SIZE` a side with each mip level exactly
//! its size, bounds finite and holding the vertices the triangles use; skins and clips sample without a panic, one
//! joint matrix per joint.

use engine_client::scene::{MAX_TEXTURE_SIZE, Mesh, RenderScene, load_scene_bytes, mip_size};

fn check_mesh(mesh: &Mesh, materials: usize, what: &str) {
    let n = mesh.vertices.len();
    assert!(
        mesh.indices.len() % 3 == 0,
        "{what}: {} indices is not whole triangles",
        mesh.indices.len()
    );
    for &i in &mesh.indices {
        assert!((i as usize) < n, "{what}: index {i} of {n} vertices");
    }
    for s in &mesh.submeshes {
        assert!(
            s.indices.start <= s.indices.end && s.indices.end as usize <= mesh.indices.len(),
            "{what}: submesh {:?} of {} indices",
            s.indices,
            mesh.indices.len()
        );
        assert!(
            (s.material as usize) < materials,
            "{what}: material {} of {materials}",
            s.material
        );
    }
    for v in &mesh.vertices {
        let all = v
            .position
            .iter()
            .chain(&v.normal)
            .chain(&v.tangent)
            .chain(&v.uv);
        assert!(
            all.clone().all(|x| x.is_finite()),
            "{what}: non-finite vertex {v:?}"
        );
        let len = v.normal.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!(
            (len - 1.0).abs() < 1e-3,
            "{what}: normal of length {len}: {v:?}"
        );
    }
    if let Some(b) = &mesh.bounds {
        assert!(
            b.min.is_finite() && b.max.is_finite() && b.min.cmple(b.max).all(),
            "{what}: bounds {b:?}"
        );
        // The bounds are of what is drawn: the vertices the triangles use (a primitive's
        // unreferenced vertices may lie anywhere).
        for &i in &mesh.indices {
            let p = glam::Vec3::from(mesh.vertices[i as usize].position);
            let slack = 1e-3 * (1.0 + p.abs().max_element());
            assert!(
                (p - b.min).min_element() >= -slack && (b.max - p).min_element() >= -slack,
                "{what}: vertex {p} outside its bounds {b:?}"
            );
        }
    }
}

/// The promises `load_scene_bytes` makes about a scene it returns.
pub fn check_scene(scene: &RenderScene) {
    let materials = scene.materials.len();
    check_mesh(&scene.static_mesh, materials, "static mesh");
    for e in &scene.entities {
        check_mesh(&e.mesh, materials, &e.name);
        assert!(e.transform.is_finite(), "{}: non-finite transform", e.name);
    }
    let textures = scene.textures.len();
    for m in &scene.materials {
        for t in [
            m.diffuse_texture,
            m.normal_texture,
            m.detail_texture,
            m.emissive_texture,
        ]
        .into_iter()
        .flatten()
        {
            assert!(
                t < textures,
                "material '{}': texture {t} of {textures}",
                m.name
            );
        }
        assert!(
            m.diffuse_color
                .iter()
                .chain(&m.emissive)
                .all(|x| x.is_finite())
                && m.specular.is_finite()
                && m.normal_scale.is_finite(),
            "material '{}' is not finite: {m:?}",
            m.name
        );
    }
    for t in &scene.textures {
        assert!(
            (1..=MAX_TEXTURE_SIZE).contains(&t.width) && (1..=MAX_TEXTURE_SIZE).contains(&t.height),
            "texture '{}' is {}×{}",
            t.name,
            t.width,
            t.height
        );
        assert!(!t.mips.is_empty(), "texture '{}' has no levels", t.name);
        for (level, pixels) in t.mips.iter().enumerate() {
            let (w, h) = mip_size(t.width, t.height, level as u32);
            assert_eq!(
                pixels.len(),
                (w * h * 4) as usize,
                "texture '{}' level {level} ({w}×{h})",
                t.name
            );
        }
    }
    let octree = &scene.static_octree;
    let vertices = scene.static_mesh.vertices.len();
    for &i in octree.indices() {
        assert!(
            (i as usize) < vertices,
            "octree index {i} of {vertices} vertices"
        );
    }
    let triangles = scene.static_mesh.indices.len() / 3;
    for &t in octree.source_triangles() {
        assert!(
            (t as usize) < triangles,
            "octree triangle {t} of {triangles}"
        );
    }
    for d in octree.draws() {
        let r = d.indices();
        assert!(
            r.end as usize <= octree.indices().len() && (d.material as usize) < materials,
            "octree draw {d:?} of {} indices and {materials} materials",
            octree.indices().len()
        );
    }
}

/// Samples every clip (the first 8) at its start, middle and end and skins every skin with it:
/// no panic whatever the keys hold (values may overflow to infinity: that is drawn, not a
/// crash).
fn sample_animation(scene: &RenderScene) {
    let Some(a) = &scene.animation else { return };
    for clip in a.clips.iter().take(8) {
        for t in [0.0, clip.duration * 0.5, clip.duration, -1.0, f32::NAN] {
            let pose = a.skeleton.pose(Some(clip), t);
            for skin in &a.skins {
                let m = a.skeleton.joint_matrices(skin, &pose);
                assert_eq!(
                    m.len(),
                    skin.joints.len(),
                    "one matrix per joint of {}",
                    skin.name
                );
            }
        }
    }
}

pub fn run(data: &[u8]) {
    if let Ok(scene) = load_scene_bytes("fuzz.glb", data) {
        check_scene(&scene);
        sample_animation(&scene);
    }
}
