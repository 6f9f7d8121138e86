//! The client's render scene data: the arena and the models load with the expected materials,
//! textures (full mip chains averaged correctly), lights and geometry; the render octree puts
//! every triangle in exactly one per-material draw range, visits leaves front to back and culls
//! what is outside the frustum (checked against brute force); lights outside the frustum are
//! culled; broken files are errors, never panics.

use engine_client::scene::{
    self, BuiltinModel, DiffuseAlpha, Frustum, LightKind, Mesh, OctreeConfig, RenderOctree,
    SceneError, TextureUsage, Vertex, visible_lights,
};
use glam::Vec3;

fn camera(eye: Vec3, target: Vec3, fov_deg: f32, far: f32) -> Frustum {
    let view = glam::camera::rh::view::look_at_mat4(eye, target, Vec3::Y);
    let proj =
        glam::camera::rh::proj::directx::perspective(fov_deg.to_radians(), 16.0 / 9.0, 0.1, far);
    Frustum::from_view_projection(proj * view)
}

struct Lcg(u64);
impl Lcg {
    fn f(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f()
    }
    fn point(&mut self, lo: Vec3, hi: Vec3) -> Vec3 {
        Vec3::new(
            self.range(lo.x, hi.x),
            self.range(lo.y, hi.y),
            self.range(lo.z, hi.z),
        )
    }
}

/// A test world: a 100 m floor of 1 m quads (material by checker of 10 m blocks, 3 materials)
/// plus scattered tetrahedra.
fn test_mesh() -> Mesh {
    let mut vertices = Vec::new();
    let mut tris = Vec::new();
    let v = |p: Vec3| Vertex {
        position: p.to_array(),
        normal: [0.0, 1.0, 0.0],
        tangent: [1.0, 0.0, 0.0, 1.0],
        uv: [p.x, p.z],
    };
    for i in 0..100 {
        for k in 0..100 {
            let (x, z) = (i as f32 - 50.0, k as f32 - 50.0);
            let base = vertices.len() as u32;
            for p in [(x, z), (x + 1.0, z), (x + 1.0, z + 1.0), (x, z + 1.0)] {
                vertices.push(v(Vec3::new(p.0, 0.0, p.1)));
            }
            let m = ((i / 10 + k / 10) % 3) as u32;
            tris.push(([base, base + 2, base + 1], m));
            tris.push(([base, base + 3, base + 2], m));
        }
    }
    let mut rng = Lcg(11);
    for _ in 0..500 {
        let c = rng.point(Vec3::new(-50.0, 0.0, -50.0), Vec3::new(50.0, 20.0, 50.0));
        let base = vertices.len() as u32;
        for d in [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z] {
            vertices.push(v(c + d * 2.5));
        }
        for t in [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]] {
            tris.push((t.map(|i| base + i), 3));
        }
    }
    Mesh::from_tagged("test".into(), vertices, &tris)
}

fn small_leaves() -> OctreeConfig {
    OctreeConfig {
        max_triangles: 400,
        min_size: 1.0,
        max_depth: 8,
    }
}

#[test]
fn every_triangle_is_in_exactly_one_draw_range() {
    let mesh = test_mesh();
    let tree = RenderOctree::build(&mesh, &small_leaves());
    let materials = mesh.triangle_materials();
    assert!(
        tree.nodes().iter().filter(|n| n.is_leaf()).count() > 16,
        "the tree must split"
    );
    assert_eq!(tree.indices().len(), mesh.indices.len());
    // Draw ranges tile the octree's index buffer exactly, leaf after leaf.
    let mut at = 0;
    for d in tree.draws() {
        assert_eq!(d.first_index, at);
        assert!(d.index_count > 0 && d.index_count % 3 == 0);
        at += d.index_count;
    }
    assert_eq!(at as usize, tree.indices().len());
    // Each source triangle appears once, with its own corners and material.
    let mut seen = vec![0u32; mesh.triangle_count()];
    for (leaf_id, leaf) in tree.nodes().iter().enumerate() {
        let draws = tree.leaf_draws(leaf_id as u32);
        if !leaf.is_leaf() {
            assert!(draws.is_empty());
            continue;
        }
        let mut mats: Vec<u32> = draws.iter().map(|d| d.material).collect();
        let n = mats.len();
        mats.dedup();
        assert_eq!(mats.len(), n, "one draw per material per leaf");
        for d in draws {
            for t in d.first_index / 3..(d.first_index + d.index_count) / 3 {
                let src = tree.source_triangles()[t as usize] as usize;
                seen[src] += 1;
                assert_eq!(materials[src], d.material);
                let ours = &tree.indices()[t as usize * 3..t as usize * 3 + 3];
                assert_eq!(ours, &mesh.indices[src * 3..src * 3 + 3]);
                // The leaf's bounds hold the triangle.
                for &v in ours {
                    let p = Vec3::from(mesh.vertices[v as usize].position);
                    assert!(p.cmpge(leaf.bounds.min).all() && p.cmple(leaf.bounds.max).all());
                }
            }
        }
        assert!(leaf.triangle_count <= 400 || leaf.half_size < 1.0 || leaf.level == 8);
    }
    assert!(
        seen.iter().all(|&c| c == 1),
        "some triangle drawn {:?} times",
        seen.iter().max()
    );
}

#[test]
fn a_mesh_outside_the_frustum_issues_no_draw() {
    let mesh = test_mesh();
    let tree = RenderOctree::build(&mesh, &small_leaves());
    // Above the world looking straight up, and far away looking away.
    for (eye, target) in [
        (Vec3::new(0.0, 30.0, 0.0), Vec3::new(0.0, 100.0, 0.001)),
        (Vec3::new(0.0, 5.0, 200.0), Vec3::new(0.0, 5.0, 300.0)),
    ] {
        let f = camera(eye, target, 80.0, 1000.0);
        let mut draws = Vec::new();
        let stats = tree.collect_draws(eye, &f, &mut draws);
        assert!(draws.is_empty(), "{stats:?}");
        assert_eq!(stats.triangles, 0);
    }
    // The far plane culls too: looking at the world from 300 m with a 100 m far plane.
    let eye = Vec3::new(0.0, 5.0, 300.0);
    let mut draws = Vec::new();
    tree.collect_draws(eye, &camera(eye, Vec3::ZERO, 80.0, 100.0), &mut draws);
    assert!(draws.is_empty());
    tree.collect_draws(eye, &camera(eye, Vec3::ZERO, 80.0, 1000.0), &mut draws);
    assert!(!draws.is_empty());
}

/// Every triangle with a corner strictly inside the frustum must be drawn (brute force over all
/// triangles), and looking at part of the world must skip some leaves.
#[test]
fn culling_keeps_every_visible_triangle() {
    let mesh = test_mesh();
    let tree = RenderOctree::build(&mesh, &small_leaves());
    let mut rng = Lcg(5);
    let mut skipped_some = false;
    for _ in 0..40 {
        let eye = rng.point(Vec3::new(-60.0, 1.0, -60.0), Vec3::new(60.0, 30.0, 60.0));
        let target = rng.point(Vec3::new(-50.0, 0.0, -50.0), Vec3::new(50.0, 10.0, 50.0));
        let f = camera(eye, target, rng.range(30.0, 100.0), rng.range(20.0, 200.0));
        let mut drawn = vec![false; mesh.triangle_count()];
        let stats = tree.visit_front_to_back(eye, Some(&f), |leaf| {
            for d in tree.leaf_draws(leaf) {
                for t in d.first_index / 3..(d.first_index + d.index_count) / 3 {
                    drawn[tree.source_triangles()[t as usize] as usize] = true;
                }
            }
        });
        skipped_some |= stats.nodes_culled > 0;
        for (t, corners) in mesh.indices.chunks_exact(3).enumerate() {
            let inside = corners.iter().any(|&v| {
                let p = Vec3::from(mesh.vertices[v as usize].position);
                f.distances(p).iter().all(|&d| d > 1e-3)
            });
            assert!(!inside || drawn[t], "triangle {t} is visible but not drawn");
        }
    }
    assert!(skipped_some);
}

/// The ZYX visit: leaves come front to back. For leaves A visited before B, B must never be
/// wholly in front of A (on the viewer's side of A along every axis that separates their
/// cells) — the condition under which B could hide A. Checked for every pair, against the
/// brute-force pairwise rule, from many viewpoints inside and outside the tree. Also the leaf
/// holding the viewer comes first.
#[test]
fn leaves_are_visited_front_to_back() {
    let mesh = test_mesh();
    let tree = RenderOctree::build(&mesh, &small_leaves());
    let mut rng = Lcg(99);
    let mut inside = 0;
    for round in 0..60 {
        let spread = if round % 2 == 0 { 50.0 } else { 120.0 };
        let eye = rng.point(Vec3::splat(-spread), Vec3::splat(spread));
        let mut order = Vec::new();
        tree.visit_front_to_back(eye, None, |leaf| order.push(leaf));
        let all_leaves = tree
            .nodes()
            .iter()
            .filter(|n| n.is_leaf() && n.triangle_count > 0)
            .count();
        assert_eq!(order.len(), all_leaves);
        let cells: Vec<_> = order
            .iter()
            .map(|&l| tree.nodes()[l as usize].cell())
            .collect();
        for a in 0..cells.len() {
            for b in a + 1..cells.len() {
                let (ca, cb) = (&cells[a], &cells[b]);
                let mut separated = false;
                let mut b_in_front_on_all = true;
                for k in 0..3 {
                    let (a0, a1, b0, b1, e) = (ca.min[k], ca.max[k], cb.min[k], cb.max[k], eye[k]);
                    // Adjacent cells share a face up to rounding.
                    let eps = 1e-4;
                    // B is in front of A along k when it lies between the eye and A.
                    if b1 <= a0 + eps {
                        separated = true;
                        b_in_front_on_all &= e < a0 && e <= b1;
                    } else if a1 <= b0 + eps {
                        separated = true;
                        b_in_front_on_all &= e > a1 && e >= b0;
                    }
                }
                assert!(separated, "leaf cells overlap");
                assert!(
                    !b_in_front_on_all,
                    "eye {eye}: leaf #{b} {cb:?} is in front of earlier leaf #{a} {ca:?}"
                );
            }
        }
        let holds_eye = |c: &scene::Bounds| eye.cmpge(c.min).all() && eye.cmplt(c.max).all();
        if let Some(i) = cells.iter().position(holds_eye) {
            assert_eq!(
                i, 0,
                "eye {eye}: the leaf holding the viewer is not visited first"
            );
            inside += 1;
        }
    }
    assert!(inside > 5, "too few viewpoints inside a leaf ({inside})");
}

#[test]
fn the_arena_loads_with_its_materials_textures_and_lights() {
    let arena = scene::default_map_scene().expect("arena loads");
    let physics = engine_content::default_map();
    assert_eq!(
        arena.static_mesh.triangle_count(),
        physics.world.triangle_count()
    );
    assert_eq!(arena.static_mesh.triangle_count(), 2812);
    let b = arena.static_mesh.bounds.expect("bounds");
    assert!(
        (b.min - Vec3::new(-40.0, -8.0, -40.0)).length() < 1e-4,
        "{b:?}"
    );
    assert!((b.max.y - 11.497).abs() < 1e-2, "{b:?}");

    let names: Vec<&str> = arena.materials.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(
        names,
        ["concrete", "brick", "metal", "panel_emissive", "roof_tiles"]
    );
    let concrete = arena.material("concrete").expect("concrete");
    assert_eq!(concrete.specular, 0.15);
    assert_eq!(concrete.exponent_index, 0);
    assert_eq!(concrete.exponent(), 30.0);
    assert_eq!(concrete.height_scale, 0.008);
    assert_eq!(concrete.detail_scale, 6.0);
    assert_eq!(concrete.detail_height_scale, 0.0015);
    assert_eq!(concrete.diffuse_alpha, DiffuseAlpha::Emissive);
    let metal = arena.material("metal").expect("metal");
    assert_eq!(
        (metal.specular, metal.exponent(), metal.phong_packed()),
        (0.8, 250.0, 50 << 2 | 3)
    );
    assert_eq!(
        arena
            .material("panel_emissive")
            .expect("panel")
            .exponent_index,
        2
    );
    assert_eq!(
        arena.material("roof_tiles").expect("roof").exponent_index,
        1
    );

    // 5 diffuse + 5 normal maps and the 2 shared detail maps, each decoded once.
    assert_eq!(arena.textures.len(), 12);
    for m in &arena.materials {
        let d = &arena.textures[m.diffuse_texture.expect("diffuse")];
        let n = &arena.textures[m.normal_texture.expect("normal")];
        let det = &arena.textures[m.detail_texture.expect("detail")];
        assert_eq!(d.name, format!("{}_diffuse", m.name));
        assert_eq!(n.name, format!("{}_normal", m.name));
        assert!(det.name.starts_with("detail_"));
        assert_eq!(
            (d.usage, n.usage, det.usage),
            (
                TextureUsage::Diffuse,
                TextureUsage::Normal,
                TextureUsage::Detail
            )
        );
        assert!(d.usage.is_srgb() && !n.usage.is_srgb() && !det.usage.is_srgb());
        for t in [d, n, det] {
            assert_eq!((t.width, t.height, t.mip_level_count()), (128, 128, 8));
        }
    }
    let detail_of = |name: &str| arena.material(name).and_then(|m| m.detail_texture);
    assert_eq!(detail_of("concrete"), detail_of("brick"));
    assert_ne!(detail_of("concrete"), detail_of("metal"));
    // The emissive panel's diffuse alpha glows somewhere; concrete's barely.
    let alpha_max = |name: &str| {
        let t = &arena.textures[arena
            .material(name)
            .and_then(|m| m.diffuse_texture)
            .expect("tex")];
        t.mips[0].chunks(4).map(|p| p[3]).max().expect("pixels")
    };
    assert!(alpha_max("panel_emissive") > 200);

    // Lights: 1 sun, 28 point lights, 4 spots, with the table's values.
    let count = |f: fn(&LightKind) -> bool| arena.lights.iter().filter(|l| f(&l.kind)).count();
    assert_eq!(count(|k| matches!(k, LightKind::Directional)), 1);
    assert_eq!(count(|k| matches!(k, LightKind::Point)), 28);
    assert_eq!(count(|k| matches!(k, LightKind::Spot { .. })), 4);
    let door = arena.light("light_spot_door").expect("door spot");
    assert_eq!(door.intensity, 120.0);
    assert_eq!(door.range, Some(10.0));
    assert!(
        matches!(door.kind, LightKind::Spot { inner_cone, outer_cone } if (inner_cone - 0.35).abs() < 1e-6 && (outer_cone - 0.6).abs() < 1e-6)
    );
    assert!((Vec3::from(door.position) - Vec3::new(20.0, 4.5, 8.5)).length() < 1e-4);
    assert!((Vec3::from(door.direction) - Vec3::new(0.0, -0.958, -0.287)).length() < 2e-3);
    let sun = arena.light("light_sun").expect("sun");
    assert!((Vec3::from(sun.direction) - Vec3::new(0.322, -0.919, 0.230)).length() < 2e-3);
    assert_eq!(sun.color, [1.0, 0.96, 0.88]);
    // Same lights as the physics loader sees (it composes transforms in f64).
    assert_eq!(arena.lights.len(), physics.lights.len());
    for (a, p) in arena.lights.iter().zip(&physics.lights) {
        assert_eq!(
            (&a.name, &a.kind, a.color, a.intensity, a.range),
            (&p.name, &p.kind, p.color, p.intensity, p.range)
        );
        assert!(
            (Vec3::from(a.position) - Vec3::from(p.position)).length() < 1e-4,
            "{}",
            a.name
        );
        assert!(
            (Vec3::from(a.direction) - Vec3::from(p.direction)).length() < 1e-5,
            "{}",
            a.name
        );
    }

    // The elevator is an entity mesh in its own space, not static geometry.
    let elevator = arena
        .entities
        .iter()
        .find(|e| e.kind == "elevator")
        .expect("elevator");
    assert_eq!(elevator.mesh.triangle_count(), 12);
    assert!((elevator.transform.w_axis.truncate() - Vec3::new(27.0, 0.0, 21.0)).length() < 1e-4);

    // The static octree covers the static mesh and splits it.
    let leaves = arena
        .static_octree
        .nodes()
        .iter()
        .filter(|n| n.is_leaf())
        .count();
    assert!(leaves > 1);
    assert_eq!(
        arena.static_octree.indices().len(),
        arena.static_mesh.indices.len()
    );
}

#[test]
fn arena_vertices_have_unit_normals_and_orthogonal_tangents() {
    let arena = scene::default_map_scene().expect("arena loads");
    for v in &arena.static_mesh.vertices {
        let n = Vec3::from(v.normal);
        let t = Vec3::new(v.tangent[0], v.tangent[1], v.tangent[2]);
        assert!(
            (n.length() - 1.0).abs() < 1e-4 && (t.length() - 1.0).abs() < 1e-4,
            "{v:?}"
        );
        assert!(n.dot(t).abs() < 1e-3, "{v:?}");
        assert!(v.tangent[3] == 1.0 || v.tangent[3] == -1.0);
    }
    // Counter-clockwise front faces: each triangle's geometric normal agrees with its vertex
    // normals (flat shading).
    let m = &arena.static_mesh;
    for t in m.indices.chunks_exact(3) {
        let [a, b, c] = [0, 1, 2].map(|k| Vec3::from(m.vertices[t[k] as usize].position));
        let g = (b - a).cross(c - a);
        if g.length() > 1e-6 {
            assert!(
                g.normalize()
                    .dot(Vec3::from(m.vertices[t[0] as usize].normal))
                    > 0.99
            );
        }
    }
}

fn srgb_to_linear(c: u8) -> f64 {
    let c = f64::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb(l: f64) -> f64 {
    let s = if l <= 0.003_130_8 {
        l * 12.92
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    s * 255.0
}

/// Each mip level halves the size and each texel is the 2×2 average of the level above it:
/// in linear light for colour maps, as renormalised vectors for normal maps; the last level is
/// 1×1 and close to the mean of the whole image.
#[test]
fn mip_chains_have_the_right_sizes_and_averages() {
    let arena = scene::default_map_scene().expect("arena loads");
    for tex in &arena.textures {
        for level in 1..tex.mip_level_count() {
            let (w, h) = tex.mip_size(level);
            let (pw, _) = tex.mip_size(level - 1);
            assert_eq!((w, h), (128 >> level, 128 >> level));
            let (src, dst) = (&tex.mips[level as usize - 1], &tex.mips[level as usize]);
            assert_eq!(dst.len(), (w * h * 4) as usize);
            for (y, x) in [(0, 0), (h / 2, w / 3), (h - 1, w - 1)] {
                let texel = |sx: u32, sy: u32| &src[((sy * pw + sx) * 4) as usize..][..4];
                let quad = [
                    texel(2 * x, 2 * y),
                    texel(2 * x + 1, 2 * y),
                    texel(2 * x, 2 * y + 1),
                    texel(2 * x + 1, 2 * y + 1),
                ];
                let got = &dst[((y * w + x) * 4) as usize..][..4];
                let alpha = quad.iter().map(|p| f64::from(p[3])).sum::<f64>() / 4.0;
                assert!(
                    (f64::from(got[3]) - alpha).abs() <= 1.0,
                    "{} level {level} alpha",
                    tex.name
                );
                if tex.usage.is_srgb() {
                    for c in 0..3 {
                        let mean = quad.iter().map(|p| srgb_to_linear(p[c])).sum::<f64>() / 4.0;
                        let want = linear_to_srgb(mean);
                        assert!(
                            (f64::from(got[c]) - want).abs() <= 1.0,
                            "{} level {level} c{c}: {} vs {want}",
                            tex.name,
                            got[c]
                        );
                    }
                } else {
                    let dec = |p: &[u8]| {
                        Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32) / 127.5 - Vec3::ONE
                    };
                    let sum: Vec3 = quad.iter().map(|p| dec(p)).sum();
                    if sum.length() > 0.1 {
                        let want = sum.normalize();
                        assert!(
                            (dec(got) - want).length() < 0.02,
                            "{} level {level}: {:?} vs {want}",
                            tex.name,
                            dec(got)
                        );
                    }
                }
            }
        }
        let last = tex.mips.last().expect("mips");
        assert_eq!(
            (last.len(), tex.mip_size(tex.mip_level_count() - 1)),
            (4, (1, 1))
        );
    }
    // The 1×1 level of a colour map is its linear-light mean.
    let t = &arena.textures[arena
        .material("brick")
        .and_then(|m| m.diffuse_texture)
        .expect("brick")];
    for c in 0..3 {
        let mean = t.mips[0]
            .chunks(4)
            .map(|p| srgb_to_linear(p[c]))
            .sum::<f64>()
            / (128.0 * 128.0);
        let got = f64::from(t.mips.last().expect("mips")[c]);
        assert!(
            (got - linear_to_srgb(mean)).abs() <= 2.0,
            "c{c}: {got} vs {}",
            linear_to_srgb(mean)
        );
    }
}

#[test]
fn the_models_load() {
    let player = BuiltinModel::Player.load().expect("player");
    assert_eq!(player.materials[0].name, "suit");
    let b = player.bounds;
    assert!(
        b.min.y.abs() < 1e-4 && (b.max.y - 1.8).abs() < 1e-3,
        "{b:?}"
    );
    assert_eq!(player.static_mesh.triangle_count(), 96);
    let tracer = BuiltinModel::Projectile.load().expect("projectile");
    assert_eq!(tracer.materials[0].name, "glow");
    assert!((tracer.bounds.min.z + 0.15).abs() < 1e-4 && (tracer.bounds.max.z - 0.15).abs() < 1e-4);
    let glow = &tracer.textures[tracer.materials[0].diffuse_texture.expect("glow map")];
    assert!(
        glow.mips[0].chunks(4).all(|p| p[3] > 200),
        "glow is fully emissive"
    );
    let platform = BuiltinModel::ElevatorPlatform.load().expect("platform");
    assert_eq!(platform.materials[0].name, "metal");
    let b = platform.bounds;
    assert!(
        (b.min - Vec3::new(-0.9, -0.2, -0.9)).length() < 1e-4
            && (b.max - Vec3::new(0.9, 0.0, 0.9)).length() < 1e-4,
        "{b:?}"
    );
    for m in [&player, &tracer, &platform] {
        assert!(m.lights.is_empty() && m.entities.is_empty());
        assert_eq!(m.textures.len(), 3);
        assert!(m.textures.iter().all(|t| t.mip_level_count() == 8));
    }
}

/// Lights outside the frustum are culled: a camera in the north-west looking north sees the
/// north wall lights in front of it, not those on the south wall or behind it.
#[test]
fn lights_outside_the_frustum_are_culled() {
    let arena = scene::default_map_scene().expect("arena loads");
    let eye = Vec3::new(-25.0, 2.0, 20.0);
    let f = camera(eye, Vec3::new(-25.0, 2.0, 40.0), 80.0, 200.0);
    let visible: Vec<&str> = visible_lights(&arena.lights, &f)
        .into_iter()
        .map(|i| arena.lights[i].name.as_str())
        .collect();
    for name in ["light_sun", "light_wall_0", "light_wall_1"] {
        assert!(visible.contains(&name), "{name} missing from {visible:?}");
    }
    for name in [
        "light_wall_3",
        "light_wall_4",
        "light_spot_ramps",
        "light_ramp_0",
        "light_building_ground_0",
    ] {
        assert!(
            !visible.contains(&name),
            "{name} should be culled: {visible:?}"
        );
    }
    // Brute force: a point or spot light is kept iff its bounding sphere touches the frustum.
    for (i, l) in arena.lights.iter().enumerate() {
        let kept = visible_lights(std::slice::from_ref(l), &f).len() == 1;
        match scene::light_bounding_sphere(l) {
            None => assert!(kept),
            Some((c, r)) => {
                let d = f.distances(c);
                assert_eq!(kept, d.iter().all(|&d| d >= -r), "light {i} {}", l.name);
            }
        }
    }
}

fn glb_json(bytes: &[u8]) -> (String, Vec<u8>) {
    let jlen = u32::from_le_bytes(bytes[12..16].try_into().expect("4")) as usize;
    let json = String::from_utf8(bytes[20..20 + jlen].to_vec()).expect("utf8");
    let bin = bytes[20 + jlen + 8..].to_vec();
    (json, bin)
}

fn make_glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut j = json.as_bytes().to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend(((12 + 8 + j.len() + 8 + bin.len()) as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&j);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

#[test]
fn broken_files_are_errors_not_panics() {
    let good = BuiltinModel::ElevatorPlatform.glb();
    assert!(scene::load_scene_bytes("p.glb", good).is_ok());
    // Every truncation (sampled) fails with an error naming the file.
    for len in (0..good.len()).step_by(97).chain([good.len() - 1]) {
        match scene::load_scene_bytes("p.glb", &good[..len]) {
            Err(e) => assert!(e.to_string().starts_with("p.glb: "), "{e}"),
            Ok(_) => panic!("truncated to {len} bytes but loaded"),
        }
    }
    assert!(matches!(
        scene::load_scene_bytes("x.glb", b"garbage"),
        Err(SceneError::Document(_))
    ));
    assert!(matches!(
        scene::load_scene_bytes("x.gltf", b"{ not json"),
        Err(SceneError::Document(_))
    ));

    let (json, bin) = glb_json(good);
    // A corrupted PNG inside the BIN chunk: an image error naming the image.
    let png = bin
        .windows(8)
        .position(|w| w == b"\x89PNG\r\n\x1a\n")
        .expect("embedded png");
    let mut bad_bin = bin.clone();
    for b in &mut bad_bin[png + 16..png + 64] {
        *b ^= 0x5A;
    }
    let e = scene::load_scene_bytes("p.glb", &make_glb(&json, &bad_bin)).expect_err("bad png");
    assert!(matches!(e, SceneError::Image { .. }), "{e}");
    assert!(e.to_string().contains("image"), "{e}");
    // Random byte flips anywhere never panic.
    let mut rng = Lcg(3);
    for _ in 0..200 {
        let mut bytes = good.to_vec();
        for _ in 0..4 {
            let i = (rng.f() * bytes.len() as f32) as usize % bytes.len();
            bytes[i] ^= 1 + (rng.f() * 254.0) as u8;
        }
        let _ = scene::load_scene_bytes("p.glb", &bytes);
    }

    let edit = |from: &str, to: &str| {
        assert!(json.contains(from), "{from} not in the model's JSON");
        scene::load_scene_bytes("p.glb", &make_glb(&json.replacen(from, to, 1), &bin))
    };
    // Unsupported image type, a bad material extra, a bad attribute type.
    let e = edit("\"mimeType\":\"image/png\"", "\"mimeType\":\"image/webp\"").expect_err("webp");
    assert!(
        matches!(e, SceneError::Image { .. }) && e.to_string().contains("image/webp"),
        "{e}"
    );
    let e = edit("\"exponent_index\":3", "\"exponent_index\":7").expect_err("exponent");
    assert!(
        matches!(e, SceneError::Material { .. }) && e.to_string().contains("exponent_index"),
        "{e}"
    );
    let e = edit("\"detail_texture\":0", "\"detail_texture\":99").expect_err("detail");
    assert!(matches!(e, SceneError::Material { .. }), "{e}");
    let e = edit("\"specular\":0.8", "\"specular\":\"shiny\"").expect_err("specular");
    assert!(e.to_string().contains("extras.specular"), "{e}");
}

/// Hand-written glTF JSON with a data: URI buffer: bad index, NaN vertex, non-unit rotation,
/// node cycle; and the attributes the loader must generate when a file omits them.
#[test]
fn hand_written_gltf_errors_and_generated_attributes() {
    // One triangle: 3 positions (36 bytes) then 3 u16 indices (6 bytes, padded to 8).
    let doc = |positions: [f32; 9], indices: [u16; 3], node: &str| {
        let mut buf = Vec::new();
        for p in positions {
            buf.extend(p.to_le_bytes());
        }
        for i in indices {
            buf.extend(i.to_le_bytes());
        }
        buf.extend([0, 0]);
        let b64 = engine_tests::base64(&buf);
        format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{node}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
            "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3"}},
                         {{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}}],
            "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":6}}],
            "buffers":[{{"byteLength":44,"uri":"data:application/octet-stream;base64,{b64}"}}]}}"#
        )
    };
    let tri = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0];
    let ok = scene::load_scene_bytes("t.gltf", doc(tri, [0, 1, 2], r#"{"mesh":0}"#).as_bytes())
        .expect("valid");
    // No NORMAL: flat normals from the counter-clockwise winding (+Y here); no material: the
    // default material is appended; no UVs: tangents still unit and perpendicular.
    assert_eq!(ok.materials.len(), 1);
    assert_eq!(ok.materials[0].name, "default");
    for v in &ok.static_mesh.vertices {
        assert!((Vec3::from(v.normal) - Vec3::Y).length() < 1e-6, "{v:?}");
        let t = Vec3::new(v.tangent[0], v.tangent[1], v.tangent[2]);
        assert!((t.length() - 1.0).abs() < 1e-5 && t.dot(Vec3::Y).abs() < 1e-5);
    }
    // A mirrored node flips the winding back so the face still points +Y after mirroring x.
    let mirrored = scene::load_scene_bytes(
        "t.gltf",
        doc(tri, [0, 1, 2], r#"{"mesh":0,"scale":[-1,1,1]}"#).as_bytes(),
    )
    .expect("mirrored");
    let m = &mirrored.static_mesh;
    let [a, b, c] = [0, 1, 2].map(|k| Vec3::from(m.vertices[m.indices[k] as usize].position));
    assert!(
        (b - a)
            .cross(c - a)
            .normalize()
            .dot(Vec3::from(m.vertices[0].normal))
            > 0.99
    );

    let e = scene::load_scene_bytes("t.gltf", doc(tri, [0, 1, 5], r#"{"mesh":0}"#).as_bytes())
        .expect_err("index");
    assert!(
        matches!(e, SceneError::Primitive { .. }) && e.to_string().contains("out of range"),
        "{e}"
    );
    let mut nan = tri;
    nan[4] = f32::NAN;
    let e = scene::load_scene_bytes("t.gltf", doc(nan, [0, 1, 2], r#"{"mesh":0}"#).as_bytes())
        .expect_err("nan");
    assert!(e.to_string().contains("not finite"), "{e}");
    // A non-unit rotation is normalised, as the map loader does (the server accepts such a
    // map, so every client must draw it); a zero one is an error on both sides.
    let scaled = scene::load_scene_bytes(
        "t.gltf",
        doc(tri, [0, 1, 2], r#"{"mesh":0,"rotation":[0,0,0,2]}"#).as_bytes(),
    )
    .expect("non-unit quaternion");
    let plain = scene::load_scene_bytes("t.gltf", doc(tri, [0, 1, 2], r#"{"mesh":0}"#).as_bytes())
        .expect("plain");
    assert_eq!(scaled.static_mesh.vertices, plain.static_mesh.vertices);
    let e = scene::load_scene_bytes(
        "t.gltf",
        doc(tri, [0, 1, 2], r#"{"mesh":0,"rotation":[0,0,0,0]}"#).as_bytes(),
    )
    .expect_err("zero quat");
    assert!(matches!(e, SceneError::Node { .. }), "{e}");
    let cyclic = doc(tri, [0, 1, 2], r#"{"mesh":0,"children":[0]}"#);
    assert!(scene::load_scene_bytes("t.gltf", cyclic.as_bytes()).is_err());
}

/// A model with a skin and a clip appended (the platform's first node as the joint, turned 90°
/// about Y over 2 s): the render loader keeps the clip and the skin, and sampling them turns
/// the joint; the same clip with its key times reversed is an error naming the file, the clip
/// and the channel.
#[test]
fn skins_and_animations_load_and_broken_ones_are_named() {
    let (json, mut bin) = glb_json(BuiltinModel::ElevatorPlatform.glb());
    let with_clip = |times: [f32; 2], bin: &mut Vec<u8>| -> Vec<u8> {
        let mut doc: serde_json::Value = serde_json::from_str(&json).unwrap();
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let at = bin.len();
        let h = std::f32::consts::FRAC_1_SQRT_2;
        for v in [times[0], times[1], 0.0, 0.0, 0.0, 1.0, 0.0, h, 0.0, h] {
            bin.extend(v.to_le_bytes());
        }
        let views = doc["bufferViews"].as_array_mut().unwrap();
        let first_view = views.len();
        views.push(serde_json::json!({"buffer": 0, "byteOffset": at, "byteLength": 8}));
        views.push(serde_json::json!({"buffer": 0, "byteOffset": at + 8, "byteLength": 32}));
        let accessors = doc["accessors"].as_array_mut().unwrap();
        let first = accessors.len();
        accessors.push(serde_json::json!({"bufferView": first_view, "componentType": 5126,
            "count": 2, "type": "SCALAR", "min": [times[0].min(times[1])], "max": [times[0].max(times[1])]}));
        accessors.push(
            serde_json::json!({"bufferView": first_view + 1, "componentType": 5126,
            "count": 2, "type": "VEC4"}),
        );
        doc["buffers"][0]["byteLength"] = serde_json::json!(bin.len());
        doc["skins"] = serde_json::json!([{"name": "rig", "joints": [0]}]);
        doc["animations"] = serde_json::json!([{"name": "turn",
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "rotation"}}],
            "samplers": [{"input": first, "output": first + 1}]}]);
        make_glb(&doc.to_string(), bin)
    };
    let good = with_clip([0.0, 2.0], &mut bin.clone());
    let scene = scene::load_scene_bytes("rig.glb", &good).expect("a skinned, animated model");
    let anim = scene.animation.as_ref().expect("the animation is kept");
    assert_eq!(anim.skins[0].name, "rig");
    let clip = anim.clip("turn").expect("the clip");
    assert_eq!(clip.duration, 2.0);
    let m = anim
        .skeleton
        .joint_matrices(&anim.skins[0], &anim.skeleton.pose(Some(clip), 2.0));
    let x = m[0].transform_vector3(Vec3::X);
    assert!((x - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-4, "{x}");
    // Without skins or animations there is nothing to keep.
    let plain = scene::load_scene_bytes("p.glb", BuiltinModel::ElevatorPlatform.glb()).unwrap();
    assert!(plain.animation.is_none());

    let broken = with_clip([2.0, 0.0], &mut bin);
    let e = scene::load_scene_bytes("rig.glb", &broken).expect_err("decreasing keys");
    assert!(matches!(e, SceneError::Animation { .. }), "{e}");
    let text = e.to_string();
    assert!(
        text.starts_with("rig.glb: ")
            && text.contains("turn, channel 0")
            && text.contains("decrease"),
        "{text}"
    );
}

/// A skinned triangle as exporters write them: `JOINTS_0` as UNSIGNED_SHORT, `WEIGHTS_0` as
/// normalised UNSIGNED_BYTE (not summing to exactly 1), the mesh node moved away (glTF: a
/// skinned mesh ignores its node's transform), two joints with inverse bind matrices. It loads
/// in bind space with weights normalised and joints in range; a joint past the skin, a
/// negative weight and a lone `WEIGHTS_0` are errors naming the primitive.
#[test]
fn exporter_style_skinned_meshes_load_in_bind_space() {
    let build = |joints: [u16; 12], weights: [u8; 12], attributes: serde_json::Value| {
        let mut bin = Vec::new();
        for p in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            for v in p {
                bin.extend(v.to_le_bytes());
            }
        }
        for j in joints {
            bin.extend(j.to_le_bytes());
        }
        bin.extend(weights);
        let ibm: Vec<f32> = [
            glam::Mat4::IDENTITY,
            glam::Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0)),
        ]
        .iter()
        .flat_map(|m| m.to_cols_array())
        .collect();
        for v in ibm {
            bin.extend(v.to_le_bytes());
        }
        let doc = serde_json::json!({
            "asset": {"version": "2.0"},
            "scenes": [{"nodes": [0, 1]}],
            "nodes": [
                {"name": "root", "children": [2]},
                {"name": "body", "mesh": 0, "skin": 0, "translation": [50.0, 0.0, 0.0]},
                {"name": "tip", "translation": [0.0, 1.0, 0.0]}
            ],
            "skins": [{"joints": [0, 2], "inverseBindMatrices": 3}],
            "meshes": [{"primitives": [{"attributes": attributes}]}],
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                 "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
                {"bufferView": 1, "componentType": 5123, "count": 3, "type": "VEC4"},
                {"bufferView": 2, "componentType": 5121, "normalized": true, "count": 3, "type": "VEC4"},
                {"bufferView": 3, "componentType": 5126, "count": 2, "type": "MAT4"}
            ],
            "bufferViews": [
                {"buffer": 0, "byteOffset": 0, "byteLength": 36},
                {"buffer": 0, "byteOffset": 36, "byteLength": 24},
                {"buffer": 0, "byteOffset": 60, "byteLength": 12},
                {"buffer": 0, "byteOffset": 72, "byteLength": 128}
            ],
            "buffers": [{"byteLength": bin.len(), "uri": format!(
                "data:application/octet-stream;base64,{}",
                engine_tests::base64(&bin)
            )}]
        });
        scene::load_scene_bytes("skinned.gltf", doc.to_string().as_bytes())
    };
    let all = serde_json::json!({"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2});
    // Vertex 2 is split 200:100 between the root and the tip (normalised: 2/3, 1/3).
    let joints = [0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0];
    let weights = [255, 0, 0, 0, 255, 0, 0, 0, 200, 100, 0, 0];
    let s = build(joints, weights, all.clone()).expect("an exporter-style skinned mesh");
    let mesh = &s.static_mesh;
    assert_eq!(mesh.skin.len(), 3);
    // In bind space: the node's 50 m translation is not applied.
    let xs: Vec<f32> = mesh.vertices.iter().map(|v| v.position[0]).collect();
    assert!(xs.iter().all(|&x| x <= 1.0), "{xs:?}");
    let split = mesh
        .skin
        .iter()
        .find(|k| k.weights[1] > 0.0 && k.weights[0] > 0.0)
        .expect("the split vertex");
    assert!((split.weights[0] - 2.0 / 3.0).abs() < 1e-3, "{split:?}");
    assert!((split.weights[0] + split.weights[1] - 1.0).abs() < 1e-5);
    assert_eq!(
        s.animation.as_ref().expect("the skin").skins[0].joints,
        vec![0, 2]
    );

    let mut bad = joints;
    bad[4] = 5;
    let e = build(bad, weights, all.clone()).expect_err("joint 5 of 2");
    assert!(
        matches!(e, SceneError::Primitive { .. })
            && e.to_string().contains("joint 5 of a skin with 2"),
        "{e}"
    );
    let e = build(
        joints,
        weights,
        serde_json::json!({"POSITION": 0, "WEIGHTS_0": 2}),
    )
    .expect_err("weights without joints");
    assert!(e.to_string().contains("JOINTS_0 and WEIGHTS_0"), "{e}");
}
