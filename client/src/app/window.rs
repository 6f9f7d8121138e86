//! The game window (winit): a resizable window whose swapchain the renderer's output is
//! presented to, vsync on or off, F11 fullscreen, mouse-look with the cursor grabbed (a click
//! captures it, Esc or losing focus releases it), the bound keys and buttons fed to the
//! player's input, F3 the debug overlay (and GPU pass timing), F12 a PNG screenshot read back
//! from the same output the window shows. Closing the window leaves the game cleanly: the
//! server hears `ClientQuit`. With a demo (`client --demo FILE`) the window plays it instead
//! (`app::demo`: its keys are listed there).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{DeviceEvent, DeviceId, ElementState, MouseButton, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::{CursorGrabMode, Fullscreen, Window, WindowId};

use super::config::ClientConfig;
use super::demo::DemoViewer;
use super::game::{GameClient, GameOptions};
use super::input::{Binding, InputState};
use crate::render::passes::present::PresentPass;
use crate::render::{Gpu, RenderError, Renderer};

/// How the window runs.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowOptions {
    pub game: GameOptions,
    pub config: ClientConfig,
    /// Where F12 writes screenshots.
    pub screenshot_dir: PathBuf,
    /// Leave the game and close after this long (scripted runs).
    pub seconds: Option<f64>,
    /// Shown on the HUD until the first key press (an invalid settings file).
    pub warning: Option<String>,
    /// Play this demo instead of joining a server.
    pub demo: Option<PathBuf>,
}

/// What the window shows: a live game or a demo.
#[derive(Debug)]
enum Show {
    Game(Box<GameClient>),
    Demo {
        viewer: Box<DemoViewer>,
        last_frame: Option<Instant>,
        shift: bool,
    },
}

/// What a window session ended with.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WindowReport {
    pub frames: u64,
    pub input_frames: u64,
    pub fire_commands: u64,
    pub screenshots: Vec<PathBuf>,
}

#[derive(Debug)]
struct Running {
    // Field order is drop order: the surface goes before the window it draws to.
    surface: wgpu::Surface<'static>,
    surface_config: wgpu::SurfaceConfiguration,
    present: PresentPass,
    renderer: Renderer,
    show: Show,
    window: Arc<Window>,
    sensitivity: f32,
    /// The graphics preset: the passes run and the frame's size against the window's.
    quality: crate::render::Quality,
    captured: bool,
    screenshot_pending: bool,
}

#[derive(Debug)]
struct App {
    options: WindowOptions,
    running: Option<Running>,
    error: Option<anyhow::Error>,
    started: Instant,
    report: WindowReport,
}

/// Opens the window and plays until it is closed.
pub fn run(options: WindowOptions) -> anyhow::Result<WindowReport> {
    let event_loop = EventLoop::new().map_err(|e| {
        anyhow::anyhow!(
            "cannot open a window: {e} (is there a display? DISPLAY={:?}; use --headless \
             without one)",
            std::env::var("DISPLAY").unwrap_or_default()
        )
    })?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = App {
        options,
        running: None,
        error: None,
        started: Instant::now(),
        report: WindowReport::default(),
    };
    event_loop.run_app(&mut app)?;
    if let Some(e) = app.error {
        return Err(e);
    }
    Ok(app.report)
}

fn present_mode(caps: &wgpu::SurfaceCapabilities, vsync: bool) -> wgpu::PresentMode {
    let has = |m| caps.present_modes.contains(&m);
    if vsync {
        wgpu::PresentMode::Fifo
    } else if has(wgpu::PresentMode::Immediate) {
        wgpu::PresentMode::Immediate
    } else if has(wgpu::PresentMode::Mailbox) {
        wgpu::PresentMode::Mailbox
    } else {
        wgpu::PresentMode::Fifo
    }
}

impl Running {
    fn open(event_loop: &ActiveEventLoop, options: &WindowOptions) -> anyhow::Result<Self> {
        let c = &options.config;
        let mut attributes = Window::default_attributes()
            .with_title("Deferred engine")
            .with_inner_size(PhysicalSize::new(c.width, c.height))
            .with_resizable(true);
        if c.fullscreen {
            attributes = attributes.with_fullscreen(Some(Fullscreen::Borderless(None)));
        }
        let window = Arc::new(event_loop.create_window(attributes)?);
        let (gpu, surface) = Gpu::for_window(window.clone(), c.backend)?;
        let size = window.inner_size();
        let (w, h) = (size.width.max(1), size.height.max(1));
        let caps = surface.get_capabilities(&gpu.adapter);
        let format = *caps
            .formats
            .first()
            .ok_or_else(|| RenderError::Surface("the surface offers no formats".into()))?;
        let view = format.add_srgb_suffix();
        let surface_config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            color_space: wgpu::SurfaceColorSpace::Auto,
            width: w,
            height: h,
            desired_maximum_frame_latency: 2,
            present_mode: present_mode(&caps, c.vsync),
            alpha_mode: wgpu::CompositeAlphaMode::Auto,
            view_formats: if view == format { vec![] } else { vec![view] },
        };
        surface.configure(&gpu.device, &surface_config);
        let quality = c.quality;
        let (fw, fh) = quality.frame_size(w, h);
        let renderer = Renderer::new(gpu, fw, fh)?;
        let present = PresentPass::new(&renderer.gpu, &renderer.targets, view);
        let show = match &options.demo {
            Some(path) => Show::Demo {
                viewer: Box::new({
                    let mut v = DemoViewer::open(path, options.game.map.as_deref(), &renderer)?;
                    v.features = quality.features();
                    v
                }),
                last_frame: None,
                shift: false,
            },
            None => {
                let input = InputState::new(c.bindings.clone(), c.sensitivity, c.invert_y);
                let mut game = GameClient::connect(options.game.clone(), input)?;
                game.hud.warning = options.warning.clone();
                game.features = quality.features();
                Show::Game(Box::new(game))
            }
        };
        tracing::info!(
            adapter = %renderer.gpu.info.name,
            ?format,
            present = ?surface_config.present_mode,
            width = w,
            height = h,
            "window open"
        );
        Ok(Self {
            surface,
            surface_config,
            present,
            renderer,
            show,
            window,
            sensitivity: c.sensitivity,
            quality,
            captured: false,
            screenshot_pending: false,
        })
    }

    fn resize(&mut self, size: PhysicalSize<u32>) {
        if size.width == 0 || size.height == 0 {
            return; // minimised
        }
        self.surface_config.width = size.width;
        self.surface_config.height = size.height;
        self.surface
            .configure(&self.renderer.gpu.device, &self.surface_config);
        let (fw, fh) = self.quality.frame_size(size.width, size.height);
        if let Err(e) = self.renderer.resize(fw, fh) {
            tracing::warn!(error = %e, "cannot resize the frame");
            return;
        }
        self.present
            .resize(&self.renderer.gpu, &self.renderer.targets);
    }

    fn capture(&mut self, on: bool) {
        if on == self.captured {
            return;
        }
        if on {
            let grabbed = self
                .window
                .set_cursor_grab(CursorGrabMode::Locked)
                .or_else(|_| self.window.set_cursor_grab(CursorGrabMode::Confined));
            if let Err(e) = grabbed {
                tracing::warn!(error = %e, "cannot grab the cursor");
            }
            self.window.set_cursor_visible(false);
        } else {
            let _ = self.window.set_cursor_grab(CursorGrabMode::None);
            self.window.set_cursor_visible(true);
            if let Show::Game(game) = &mut self.show {
                game.input.release_all();
                game.input_changed();
            }
        }
        self.captured = on;
        if let Show::Game(game) = &mut self.show {
            game.hud.mouse_captured = on;
        }
        tracing::info!(captured = on, "mouse");
    }

    fn toggle_fullscreen(&mut self) {
        let next = match self.window.fullscreen() {
            Some(_) => None,
            None => Some(Fullscreen::Borderless(self.window.current_monitor())),
        };
        self.window.set_fullscreen(next);
    }

    /// One frame: the game renders into the output, which is drawn into the swapchain image.
    fn redraw(&mut self, report: &mut WindowReport, dir: &std::path::Path) -> anyhow::Result<()> {
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.resize(self.window.inner_size());
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => {
                return Ok(());
            }
            wgpu::CurrentSurfaceTexture::Validation => {
                anyhow::bail!("the swapchain image could not be acquired (validation error)")
            }
        };
        match &mut self.show {
            Show::Game(game) => {
                game.frame(&mut self.renderer)?;
            }
            Show::Demo {
                viewer, last_frame, ..
            } => {
                let now = Instant::now();
                let dt = last_frame.map_or(Duration::ZERO, |t| now - t);
                *last_frame = Some(now);
                // A stall (a seek, a slow frame) does not jump playback.
                viewer.frame(&mut self.renderer, dt.min(Duration::from_millis(250)))?;
            }
        }
        let view = frame.texture.create_view(&wgpu::TextureViewDescriptor {
            format: Some(self.present.format()),
            ..Default::default()
        });
        let mut encoder =
            self.renderer
                .gpu
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("present"),
                });
        self.present.encode(&mut encoder, &view);
        self.renderer.gpu.queue.submit([encoder.finish()]);
        self.window.pre_present_notify();
        self.renderer.gpu.queue.present(frame);
        if self.screenshot_pending {
            self.screenshot_pending = false;
            let path = save_screenshot(&self.renderer, dir, report.screenshots.len())?;
            if let Show::Game(game) = &mut self.show {
                let now = game.now().as_secs_f64();
                game.hud
                    .push_message(now, format!("screenshot {}", path.display()));
            }
            report.screenshots.push(path);
        }
        Ok(())
    }
}

/// Reads the output frame back and writes it as `screenshot-<unix seconds>-<n>.png` in `dir`.
pub fn save_screenshot(
    renderer: &Renderer,
    dir: &std::path::Path,
    n: usize,
) -> anyhow::Result<PathBuf> {
    let image = renderer.read_output()?;
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let path = dir.join(format!("screenshot-{stamp}-{n}.png"));
    image
        .save(&path)
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
    tracing::info!(path = %path.display(), "screenshot saved");
    Ok(path)
}

impl App {
    fn fail(&mut self, event_loop: &ActiveEventLoop, e: anyhow::Error) {
        tracing::error!(error = %e, "client stopped");
        self.error = Some(e);
        self.quit(event_loop);
    }

    fn quit(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(mut r) = self.running.take()
            && let Show::Game(game) = &mut r.show
        {
            game.close();
            let c = game.counters;
            tracing::info!(
                frames = c.frames,
                input_frames = c.input_frames,
                fire_commands = c.fire_commands,
                "left the game"
            );
            self.report.frames = c.frames;
            self.report.input_frames = c.input_frames;
            self.report.fire_commands = c.fire_commands;
        }
        event_loop.exit();
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.running.is_some() {
            return;
        }
        match Running::open(event_loop, &self.options) {
            Ok(r) => {
                r.window.request_redraw();
                self.running = Some(r);
            }
            Err(e) => self.fail(event_loop, e),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(r) = self.running.as_mut() else {
            return;
        };
        match event {
            WindowEvent::CloseRequested | WindowEvent::Destroyed => self.quit(event_loop),
            WindowEvent::Resized(size) => r.resize(size),
            WindowEvent::Focused(false) => r.capture(false),
            WindowEvent::KeyboardInput { event, .. } => {
                let PhysicalKey::Code(code) = event.physical_key else {
                    return;
                };
                let down = event.state == ElementState::Pressed;
                if let Show::Game(game) = &mut r.show {
                    game.hud.warning = None;
                }
                match code {
                    KeyCode::Escape if down => r.capture(false),
                    KeyCode::F3 if down && !event.repeat => {
                        let on = match &mut r.show {
                            Show::Game(game) => {
                                game.debug = !game.debug;
                                game.debug
                            }
                            Show::Demo { viewer, .. } => {
                                viewer.debug = !viewer.debug;
                                viewer.debug
                            }
                        };
                        r.renderer.set_profiling(on);
                    }
                    KeyCode::F11 if down && !event.repeat => r.toggle_fullscreen(),
                    KeyCode::F12 if down && !event.repeat => r.screenshot_pending = true,
                    _ => match &mut r.show {
                        Show::Game(game) if game.spectating() => {
                            spectator_key(game, code, down, event.repeat);
                        }
                        Show::Game(game) => {
                            if game.input.button(Binding::Key(code), down).is_some() {
                                game.input_changed();
                            }
                        }
                        Show::Demo { viewer, shift, .. } => {
                            demo_key(viewer, shift, code, down, event.repeat);
                        }
                    },
                }
            }
            WindowEvent::MouseInput { state, button, .. } => {
                let down = state == ElementState::Pressed;
                if !r.captured {
                    if down && button == MouseButton::Left {
                        r.capture(true);
                    }
                    return;
                }
                if let Show::Game(game) = &mut r.show
                    && game.input.button(Binding::Mouse(button), down).is_some()
                {
                    game.input_changed();
                }
            }
            WindowEvent::RedrawRequested => {
                let dir = self.options.screenshot_dir.clone();
                if let Err(e) = r.redraw(&mut self.report, &dir) {
                    self.fail(event_loop, e);
                    return;
                }
                if self
                    .options
                    .seconds
                    .is_some_and(|s| self.started.elapsed() >= Duration::from_secs_f64(s))
                {
                    self.quit(event_loop);
                }
            }
            _ => {}
        }
    }

    fn device_event(&mut self, _: &ActiveEventLoop, _: DeviceId, event: DeviceEvent) {
        if let (Some(r), DeviceEvent::MouseMotion { delta }) = (self.running.as_mut(), event)
            && r.captured
        {
            let k = r.sensitivity.to_radians();
            match &mut r.show {
                Show::Game(game) if game.spectating() => {
                    if let Some(w) = &mut game.watch {
                        w.look(delta.0 as f32 * k, -delta.1 as f32 * k);
                    }
                }
                Show::Game(game) => game.input.mouse_motion(delta.0, delta.1),
                Show::Demo { viewer, .. } => {
                    viewer.look(delta.0 as f32 * k, -delta.1 as f32 * k);
                }
            }
        }
    }

    fn about_to_wait(&mut self, _: &ActiveEventLoop) {
        if let Some(r) = &self.running {
            r.window.request_redraw();
        }
    }
}

/// A key in demo playback (the keys are listed in `app::demo`).
fn demo_key(viewer: &mut DemoViewer, shift: &mut bool, code: KeyCode, down: bool, repeat: bool) {
    if fly_key(&mut viewer.camera.fly, code, down) {
        return;
    }
    match code {
        KeyCode::ShiftLeft | KeyCode::ShiftRight => *shift = down,
        // The rest act on a press; only the ±10 s skips repeat while held.
        _ if !down || (repeat && !matches!(code, KeyCode::ArrowLeft | KeyCode::ArrowRight)) => {}
        KeyCode::Space => {
            let p = viewer.player.paused();
            viewer.player.set_paused(!p);
        }
        KeyCode::BracketLeft => viewer.player.set_speed(viewer.player.speed() * 0.5),
        KeyCode::BracketRight => viewer.player.set_speed(viewer.player.speed() * 2.0),
        KeyCode::ArrowLeft => viewer.player.skip(-10.0),
        KeyCode::ArrowRight => viewer.player.skip(10.0),
        KeyCode::PageUp => viewer.player.seek_keyframe(false),
        KeyCode::PageDown => viewer.player.seek_keyframe(true),
        KeyCode::Tab => viewer.cycle_follow(!*shift),
        KeyCode::KeyF => viewer.toggle_free(),
        _ => {}
    }
}

/// A key of a live spectator: follow the next player, free flight, fly.
fn spectator_key(game: &mut GameClient, code: KeyCode, down: bool, repeat: bool) {
    if let Some(w) = &mut game.watch
        && fly_key(&mut w.fly, code, down)
    {
        return;
    }
    if !down || repeat {
        return;
    }
    match code {
        KeyCode::Tab => game.cycle_follow(true),
        KeyCode::KeyF => game.toggle_free(),
        _ => {}
    }
}

/// The free-fly keys of a watcher's camera (W A S D, E up, Q or C down); whether `code` is one.
fn fly_key(fly: &mut super::watch::FlyKeys, code: KeyCode, down: bool) -> bool {
    let held = match code {
        KeyCode::KeyW => &mut fly.forward,
        KeyCode::KeyS => &mut fly.back,
        KeyCode::KeyA => &mut fly.left,
        KeyCode::KeyD => &mut fly.right,
        KeyCode::KeyE => &mut fly.up,
        KeyCode::KeyQ | KeyCode::KeyC => &mut fly.down,
        _ => return false,
    };
    *held = down;
    true
}
