//! Headless rendering: loads a map for rendering, renders it from a camera for a number of
//! frames into an offscreen target and writes a PNG of the final frame or of one debug view.
//! This is what `client --headless` runs and what the golden-image tests and the render bench
//! build on (one device reused across many frames and cameras).

use std::path::{Path, PathBuf};

use glam::Vec3;
use thiserror::Error;

use crate::render::{
    Backend, Camera, DebugView, Features, FrameDesc, FrameEnv, FrameStats, GpuScene, HudLayer,
    RenderError, Renderer,
};
use crate::scene::{RenderScene, SceneError};

/// What can go wrong in a headless run.
#[derive(Debug, Error)]
pub enum HeadlessError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error("invalid {what} '{value}': {expected}")]
    Argument {
        what: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("writing {path}: {cause}")]
    Write { path: PathBuf, cause: String },
}

/// Parses `x,y,z,yaw,pitch` (metres, degrees; yaw 0 looks along +Z, 90 along +X; pitch > 0
/// looks up).
pub fn parse_camera(s: &str) -> Result<Camera, HeadlessError> {
    let bad = || HeadlessError::Argument {
        what: "camera",
        value: s.to_owned(),
        expected: "five finite numbers x,y,z,yaw,pitch (metres, degrees; |pitch| < 90)",
    };
    let v: Vec<f32> = s
        .split(',')
        .map(|p| p.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    if v.len() != 5 || v.iter().any(|x| !x.is_finite()) || v[4].abs() >= 90.0 {
        return Err(bad());
    }
    Ok(Camera::new(
        Vec3::new(v[0], v[1], v[2]),
        v[3].to_radians(),
        v[4].to_radians(),
    ))
}

/// Parses `WIDTHxHEIGHT`.
pub fn parse_size(s: &str) -> Result<(u32, u32), HeadlessError> {
    let bad = || HeadlessError::Argument {
        what: "size",
        value: s.to_owned(),
        expected: "WIDTHxHEIGHT with each side 1..=8192, e.g. 640x360",
    };
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        return Err(bad());
    }
    Ok((w, h))
}

/// Parses a debug view name.
pub fn parse_debug_view(s: &str) -> Result<DebugView, HeadlessError> {
    DebugView::parse(s).ok_or_else(|| HeadlessError::Argument {
        what: "debug view",
        value: s.to_owned(),
        expected: "one of albedo, normals, depth, velocity, light, ssao, bloom",
    })
}

/// A renderer with one scene uploaded, for rendering many frames and cameras.
#[derive(Debug)]
pub struct HeadlessRenderer {
    pub renderer: Renderer,
    pub scene: RenderScene,
    pub gpu_scene: GpuScene,
    pub features: Features,
    pub env: FrameEnv,
}

impl HeadlessRenderer {
    /// Opens the headless device of `backend` and uploads `scene`.
    pub fn new(
        mut scene: RenderScene,
        backend: Backend,
        width: u32,
        height: u32,
    ) -> Result<Self, HeadlessError> {
        // Drawn as a world: the map's default sun, when it gets one, lights it.
        if let Some(sun) = scene.environment.sun.take() {
            scene.lights.push(sun);
        }
        let renderer = Renderer::new_headless(backend, width, height)?;
        let gpu_scene = GpuScene::from_render_scene(
            &renderer.gpu.device,
            &renderer.gpu.queue,
            &renderer.gbuffer.material_layout,
            &scene,
        );
        let env = FrameEnv {
            ambient: scene.environment.sky,
            ambient_ground: scene.environment.ground,
            ..FrameEnv::default()
        };
        Ok(Self {
            renderer,
            scene,
            gpu_scene,
            features: Features::default(),
            env,
        })
    }

    /// Loads the map at `path`, or the embedded default arena.
    pub fn for_map(
        path: Option<&Path>,
        backend: Backend,
        width: u32,
        height: u32,
    ) -> Result<Self, HeadlessError> {
        let scene = match path {
            Some(p) => crate::scene::load_scene_file(p)?,
            None => crate::scene::default_map_scene()?,
        };
        Self::new(scene, backend, width, height)
    }

    /// Renders one frame of the static scene from `camera`.
    pub fn frame(
        &mut self,
        camera: Camera,
        debug_view: Option<DebugView>,
        hud: Option<&HudLayer>,
    ) -> Result<FrameStats, HeadlessError> {
        let desc = FrameDesc {
            camera,
            env: self.env,
            scene: &self.gpu_scene,
            octree: Some(&self.scene.static_octree),
            draws: &[],
            objects: &[],
            joints: &[],
            lights: &self.scene.lights,
            hud,
            debug_view,
            features: self.features,
        };
        self.env.frame = self.env.frame.wrapping_add(1);
        Ok(self.renderer.render(&desc)?)
    }

    /// Renders a frame from `from`, then one from `to`, and reads the second back: the camera
    /// moved between them, so the velocity buffer and motion blur have something to show.
    pub fn render_moving(
        &mut self,
        from: Camera,
        to: Camera,
        debug_view: Option<DebugView>,
    ) -> Result<image::RgbaImage, HeadlessError> {
        self.renderer.reset_history();
        self.frame(from, debug_view, None)?;
        self.frame(to, debug_view, None)?;
        Ok(self.renderer.read_output()?)
    }

    /// Renders `frames` frames (at least one) from a still camera and reads the last one back.
    pub fn render(
        &mut self,
        camera: Camera,
        frames: u32,
        debug_view: Option<DebugView>,
    ) -> Result<image::RgbaImage, HeadlessError> {
        self.renderer.reset_history();
        for _ in 0..frames.max(1) {
            self.frame(camera, debug_view, None)?;
        }
        Ok(self.renderer.read_output()?)
    }
}

/// One `client --headless` run.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadlessOptions {
    pub map: Option<PathBuf>,
    pub camera: Camera,
    pub size: (u32, u32),
    pub frames: u32,
    pub screenshot: PathBuf,
    pub debug_view: Option<DebugView>,
    pub backend: Backend,
}

/// Renders as `options` say and writes the PNG; returns the last frame's statistics.
pub fn run(options: &HeadlessOptions) -> Result<FrameStats, HeadlessError> {
    let (w, h) = options.size;
    let mut r = HeadlessRenderer::for_map(options.map.as_deref(), options.backend, w, h)?;
    r.renderer.reset_history();
    let mut stats = FrameStats::default();
    for _ in 0..options.frames.max(1) {
        stats = r.frame(options.camera, options.debug_view, None)?;
    }
    let image = r.renderer.read_output()?;
    image
        .save(&options.screenshot)
        .map_err(|e| HeadlessError::Write {
            path: options.screenshot.clone(),
            cause: e.to_string(),
        })?;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_parse_and_reject_garbage() {
        let c = parse_camera("1, 2, 3, 90, -10").unwrap();
        assert_eq!(c.position, Vec3::new(1.0, 2.0, 3.0));
        assert!((c.yaw - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        for bad in [
            "",
            "1,2,3,4",
            "1,2,3,4,5,6",
            "a,b,c,d,e",
            "1,2,3,0,95",
            "nan,0,0,0,0",
        ] {
            assert!(parse_camera(bad).is_err(), "{bad}");
        }
        assert_eq!(parse_size("640x360").unwrap(), (640, 360));
        for bad in ["640", "0x10", "10x", "x", "99999x2"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
        assert_eq!(parse_debug_view("normals").unwrap(), DebugView::Normals);
        assert!(parse_debug_view("nope").is_err());
    }
}
