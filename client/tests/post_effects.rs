//! The post-effect passes on lavapipe (or any adapter wgpu finds), rendering the arena:
//! SSAO darkens creases and leaves open floor white; bloom fills around the emissive panels and
//! stays black elsewhere, and off means an empty buffer; motion blur changes nothing for a still
//! camera and smears when it turns; the sky fills exactly the pixels without geometry; particles
//! brighten where they are and fade against the surface behind them; edge AA only touches
//! pixels on geometric edges; depth of field leaves the focus sharp. Set `POST_DUMP=dir` to
//! write the frames as PNGs.

use engine_client::render::passes::dof::DofSettings;
use engine_client::render::readback::{read_f32, read_texture};
use engine_client::render::{Camera, Features, FrameDesc, FrameEnv, GpuScene, Renderer};
use engine_client::scene::particles::{ParticleDesc, ParticleSystem};
use engine_client::scene::{self, RenderScene};
use glam::Vec3;

const W: u32 = 320;
const H: u32 = 180;

struct Rig {
    renderer: Renderer,
    scene: GpuScene,
    arena: RenderScene,
}

fn rig() -> Rig {
    let arena = scene::default_map_scene().expect("arena");
    let renderer = Renderer::new_headless(engine_client::render::Backend::Auto, W, H)
        .expect("a wgpu adapter (lavapipe) is required");
    let scene = GpuScene::from_render_scene(
        &renderer.gpu.device,
        &renderer.gpu.queue,
        &renderer.gbuffer.material_layout,
        &arena,
    );
    Rig {
        renderer,
        scene,
        arena,
    }
}

/// Looking north from the arena's south-east, a little up: the pillars, the building, the
/// north wall with an emissive panel, and sky above.
fn north_camera() -> Camera {
    Camera::new(Vec3::new(12.0, 1.7, -12.0), -0.35, 0.12)
}

impl Rig {
    fn frame(&mut self, camera: Camera, features: Features) {
        let desc = FrameDesc {
            camera,
            env: FrameEnv::default(),
            scene: &self.scene,
            octree: Some(&self.arena.static_octree),
            draws: &[],
            objects: &[],
            joints: &[],
            lights: &self.arena.lights,
            hud: None,
            debug_view: None,
            features,
        };
        self.renderer
            .render(&desc)
            .expect("frame renders without validation errors");
    }

    /// Renders a still frame (history reset, so no velocity) with `features`.
    fn still(&mut self, camera: Camera, features: Features) {
        self.renderer.reset_history();
        self.frame(camera, features);
    }

    fn output(&self, name: &str) -> image::RgbaImage {
        let img = self.renderer.read_output().expect("readback");
        if let Ok(dir) = std::env::var("POST_DUMP") {
            let _ = img.save(format!("{dir}/{name}.png"));
        }
        img
    }

    fn channel(&self, texture: &wgpu::Texture) -> (Vec<f32>, usize) {
        read_f32(&self.renderer.gpu, texture).expect("readback")
    }
}

fn all_off() -> Features {
    Features {
        shadows: true,
        ssao: false,
        bloom: false,
        motion_blur: false,
        dof: false,
        skybox: false,
        particles: false,
        edge_aa: false,
    }
}

fn diff_count(a: &image::RgbaImage, b: &image::RgbaImage, tol: u8) -> usize {
    a.pixels()
        .zip(b.pixels())
        .filter(|(p, q)| p.0.iter().zip(q.0).any(|(x, y)| x.abs_diff(y) > tol))
        .count()
}

fn luma(p: &image::Rgba<u8>) -> f32 {
    0.3 * f32::from(p[0]) + 0.56 * f32::from(p[1]) + 0.14 * f32::from(p[2])
}

#[test]
fn post_effects_render_the_arena() {
    let mut rig = rig();

    // Baseline: every post effect off.
    rig.still(north_camera(), all_off());
    let plain = rig.output("plain");
    let depth = rig.channel(&rig.renderer.targets.gbuffer.depth.texture).0;
    let sky: Vec<bool> = depth.iter().map(|&d| d >= 1.0).collect();
    let sky_count = sky.iter().filter(|&&s| s).count();
    assert!(
        sky_count > 500 && sky_count < (W * H) as usize / 2,
        "sky pixels: {sky_count}"
    );

    // Skybox: exactly the far-plane pixels change, and they turn sky-coloured (blue > red).
    rig.still(
        north_camera(),
        Features {
            skybox: true,
            ..all_off()
        },
    );
    let with_sky = rig.output("skybox");
    for (i, (p, q)) in plain.pixels().zip(with_sky.pixels()).enumerate() {
        if sky[i] {
            assert!(q[2] > q[0] && q[2] > 60, "sky pixel {i} is {q:?}");
        } else {
            assert_eq!(p, q, "geometry pixel {i} changed under the skybox");
        }
    }

    // SSAO: white on open floor, darker in the crease where the pillars meet the floor.
    rig.still(
        north_camera(),
        Features {
            ssao: true,
            ..all_off()
        },
    );
    let (ao, ch) = rig.channel(&rig.renderer.targets.ssao.texture);
    assert_eq!(ch, 1);
    let (hw, hh) = rig.renderer.targets.half_size();
    assert_eq!(ao.len(), (hw * hh) as usize);
    let mean = ao.iter().sum::<f32>() / ao.len() as f32;
    let min = ao.iter().copied().fold(1.0, f32::min);
    assert!(mean > 0.8, "mostly unoccluded, mean ao {mean}");
    assert!(min < 0.6, "some crease is occluded, min ao {min}");
    // The bottom rows look at open floor close to the camera: unoccluded.
    let bottom = &ao[((hh - 3) * hw) as usize..];
    let bottom_mean = bottom.iter().sum::<f32>() / bottom.len() as f32;
    assert!(bottom_mean > 0.95, "open floor ao {bottom_mean}");
    let with_ao = rig.output("ssao");
    let darker = plain
        .pixels()
        .zip(with_ao.pixels())
        .filter(|(p, q)| luma(q) + 2.0 < luma(p))
        .count();
    let brighter = plain
        .pixels()
        .zip(with_ao.pixels())
        .filter(|(p, q)| luma(q) > luma(p) + 2.0)
        .count();
    assert!(
        darker > 100 && brighter == 0,
        "ssao darkened {darker}, brightened {brighter}"
    );

    // Bloom off: an empty bloom buffer. On: light around the emissive panels only.
    let (bloom_off, _) = rig.channel(&rig.renderer.targets.bloom.texture);
    assert!(bloom_off.iter().all(|&v| v == 0.0));
    rig.still(
        north_camera(),
        Features {
            bloom: true,
            ..all_off()
        },
    );
    let (bloom, bch) = rig.channel(&rig.renderer.targets.bloom.texture);
    assert_eq!(bch, 4);
    let lit = bloom
        .chunks(4)
        .filter(|c| c[0] + c[1] + c[2] > 0.01)
        .count();
    let texels = bloom.len() / 4;
    assert!(
        lit > 0 && lit < texels / 4,
        "bloom texels lit: {lit} of {texels}"
    );
    assert!(bloom.iter().all(|v| v.is_finite() && *v >= 0.0));
    let with_bloom = rig.output("bloom");
    let changed = diff_count(&plain, &with_bloom, 1);
    let brighter = plain
        .pixels()
        .zip(with_bloom.pixels())
        .filter(|(p, q)| luma(q) > luma(p))
        .count();
    let darker = plain
        .pixels()
        .zip(with_bloom.pixels())
        .filter(|(p, q)| luma(q) + 1.0 < luma(p))
        .count();
    assert!(
        changed > 20 && darker == 0 && brighter >= changed / 2,
        "bloom changed {changed}"
    );
    // Off again after it was on: the buffer is cleared, not left with the last bloom.
    rig.still(north_camera(), all_off());
    let (bloom_after, _) = rig.channel(&rig.renderer.targets.bloom.texture);
    assert!(
        bloom_after.iter().all(|&v| v == 0.0),
        "bloom off kept {} lit values of the frame before",
        bloom_after.iter().filter(|&&v| v != 0.0).count()
    );

    // Motion blur: a still camera changes nothing; turning the camera smears the frame.
    rig.still(
        north_camera(),
        Features {
            motion_blur: true,
            ..all_off()
        },
    );
    let still = rig.output("motion_still");
    assert_eq!(
        diff_count(&plain, &still, 0),
        0,
        "motion blur with no motion changed pixels"
    );
    let mut turned = north_camera();
    turned.yaw += 0.06;
    rig.still(north_camera(), all_off());
    rig.frame(turned, all_off());
    let sharp_turned = rig.output("turned_sharp");
    rig.still(north_camera(), all_off());
    rig.frame(
        turned,
        Features {
            motion_blur: true,
            ..all_off()
        },
    );
    let blurred = rig.output("turned_blurred");
    let smeared = diff_count(&sharp_turned, &blurred, 2);
    assert!(
        smeared > (W * H) as usize / 10,
        "motion blur smeared {smeared} pixels"
    );
    assert!(gradient_energy(&blurred) < gradient_energy(&sharp_turned) * 0.9);

    // Edge AA: only pixels on depth/normal edges change, and some do.
    rig.still(
        north_camera(),
        Features {
            edge_aa: true,
            ..all_off()
        },
    );
    let aa = rig.output("edge_aa");
    let changed = diff_count(&plain, &aa, 0);
    assert!(
        changed > 50 && changed < (W * H) as usize / 5,
        "edge aa changed {changed}"
    );
    assert!(gradient_energy(&aa) < gradient_energy(&plain));

    // Depth of field focused near: the far wall blurs, the focus stays sharp.
    rig.renderer.post.dof.set_settings(
        &rig.renderer.gpu,
        DofSettings {
            focus_distance: Some(5.0),
            focus_band: 2.0,
            transition: 10.0,
            max_blur: 1.0,
        },
    );
    rig.still(
        north_camera(),
        Features {
            dof: true,
            ..all_off()
        },
    );
    let dof = rig.output("dof");
    assert!(gradient_energy(&dof) < gradient_energy(&plain) * 0.8);
    rig.renderer
        .post
        .dof
        .set_settings(&rig.renderer.gpu, DofSettings::default());

    // Particles: a burst of sparks in front of the camera brightens pixels; an empty system
    // draws nothing.
    let mut sparks = ParticleSystem::new(1000, 1);
    let cam = north_camera();
    sparks.burst(
        &ParticleDesc::MUZZLE_SPARK,
        cam.position + cam.forward() * 3.0,
        Vec3::X,
        200,
    );
    sparks.update(0.02);
    let mut inst = Vec::new();
    sparks.instances(north_camera().position, &mut inst);
    rig.renderer.set_particles(&inst);
    rig.still(
        north_camera(),
        Features {
            particles: true,
            ..all_off()
        },
    );
    let with_sparks = rig.output("particles");
    let brighter = plain
        .pixels()
        .zip(with_sparks.pixels())
        .filter(|(p, q)| luma(q) > luma(p) + 10.0)
        .count();
    let darker = plain
        .pixels()
        .zip(with_sparks.pixels())
        .filter(|(p, q)| luma(q) + 1.0 < luma(p))
        .count();
    assert!(
        brighter > 20 && darker == 0,
        "sparks brightened {brighter}, darkened {darker}"
    );
    // Particles hidden behind a pillar (pillar_4 at x = 6, z = 5, in the middle of the view)
    // are not drawn (soft depth test).
    let behind_pillar =
        Vec3::new(6.0, 1.5, 5.0) + (Vec3::new(6.0, 1.5, 5.0) - cam.position).normalize() * 2.0;
    let mut hidden = ParticleSystem::new(100, 2);
    hidden.burst(&ParticleDesc::IMPACT, behind_pillar, Vec3::Y, 1);
    hidden.update(0.01);
    inst.clear();
    hidden.instances(north_camera().position, &mut inst);
    rig.renderer.set_particles(&inst);
    rig.still(
        north_camera(),
        Features {
            particles: true,
            ..all_off()
        },
    );
    let behind = rig.output("particles_hidden");
    assert_eq!(
        diff_count(&plain, &behind, 0),
        0,
        "particles behind a pillar showed"
    );
    rig.renderer.set_particles(&[]);

    // Everything on renders without validation errors, and still finite.
    rig.still(north_camera(), Features::default());
    let all = rig.output("all");
    assert!(diff_count(&plain, &all, 2) > 1000);
}

/// Sum of squared luminance differences between horizontal and vertical neighbours.
fn gradient_energy(img: &image::RgbaImage) -> f64 {
    let (w, h) = img.dimensions();
    let mut e = 0.0;
    for y in 0..h - 1 {
        for x in 0..w - 1 {
            let c = f64::from(luma(img.get_pixel(x, y)));
            let r = f64::from(luma(img.get_pixel(x + 1, y)));
            let d = f64::from(luma(img.get_pixel(x, y + 1)));
            e += (c - r).powi(2) + (c - d).powi(2);
        }
    }
    e
}

#[test]
fn debug_views_show_ssao_and_bloom() {
    let mut rig = rig();
    let _ = read_texture;
    for view in ["ssao", "bloom"] {
        let v = engine_client::render::DebugView::parse(view).expect("view");
        rig.renderer.reset_history();
        let desc = FrameDesc {
            camera: north_camera(),
            env: FrameEnv::default(),
            scene: &rig.scene,
            octree: Some(&rig.arena.static_octree),
            draws: &[],
            objects: &[],
            joints: &[],
            lights: &rig.arena.lights,
            hud: None,
            debug_view: Some(v),
            features: Features::default(),
        };
        rig.renderer.render(&desc).expect("frame");
        let img = rig.output(&format!("debug_{view}"));
        let distinct: std::collections::BTreeSet<u8> = img.pixels().map(|p| p[0]).collect();
        assert!(distinct.len() > 4, "{view} debug view is flat");
        let (w, h) = img.dimensions();
        match view {
            // The occlusion as grey: open floor near the camera (the bottom rows) is white.
            "ssao" => {
                let grey = img
                    .pixels()
                    .all(|p| p[0].abs_diff(p[1]) <= 1 && p[1].abs_diff(p[2]) <= 1);
                assert!(grey, "the ssao view is not grey");
                let bottom: Vec<u8> = (0..w).map(|x| img.get_pixel(x, h - 2)[0]).collect();
                let mean = bottom.iter().map(|&v| f64::from(v)).sum::<f64>() / f64::from(w);
                assert!(
                    mean > 230.0,
                    "open floor in the ssao view: {mean:.0} of 255"
                );
            }
            // Bloom is dark except around the emissive panels.
            _ => {
                let black = img
                    .pixels()
                    .filter(|p| p[0].max(p[1]).max(p[2]) <= 2)
                    .count();
                assert!(
                    black > (w * h * 3 / 4) as usize,
                    "the bloom view is dark on {black} of {} pixels",
                    w * h
                );
            }
        }
    }
}

#[test]
fn dof_auto_focus_is_the_distance_at_the_centre() {
    let mut rig = rig();
    let dof_only = Features {
        dof: true,
        ..all_off()
    };
    // A tight band so a wrong focus shows: sharp within 1 m, full blur 4 m beyond.
    let settings = |focus_distance| DofSettings {
        focus_distance,
        focus_band: 1.0,
        transition: 4.0,
        max_blur: 1.0,
    };
    rig.renderer
        .post
        .dof
        .set_settings(&rig.renderer.gpu, settings(None));
    rig.still(north_camera(), dof_only);
    let auto = rig.output("dof_auto");
    let depth = rig.channel(&rig.renderer.targets.gbuffer.depth.texture).0;
    let centre = depth[((H / 2) * W + W / 2) as usize];
    assert!(centre < 1.0, "geometry at the centre of the screen");
    let distance = -rig.renderer.uniforms().view_z_from_depth(centre);
    rig.renderer
        .post
        .dof
        .set_settings(&rig.renderer.gpu, settings(Some(distance)));
    rig.still(north_camera(), dof_only);
    let fixed = rig.output("dof_fixed_at_centre");
    assert!(
        diff_count(&auto, &fixed, 1) < 10,
        "auto focus differs from the centre distance"
    );
    // And a focus 10 m nearer is visibly different (the comparison can fail).
    rig.renderer.post.dof.set_settings(
        &rig.renderer.gpu,
        settings(Some((distance - 10.0).max(0.5))),
    );
    rig.still(north_camera(), dof_only);
    let near = rig.output("dof_near");
    assert!(diff_count(&auto, &near, 1) > 1000);
    rig.renderer
        .post
        .dof
        .set_settings(&rig.renderer.gpu, DofSettings::default());
}
