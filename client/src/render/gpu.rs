//! Device and queue creation, offscreen or for a window's surface, and the renderer's error
//! type. With no usable adapter the error names the backends tried and every adapter found.
//!
//! No GPU error panics. Work that can fail (building the pipelines, a frame) runs inside an
//! [`ErrorGuard`] (validation, out-of-memory and internal error scopes), whose error names what
//! was being done, the adapter and the backend. Anything outside a scope reaches the device's
//! uncaptured-error handler, which keeps the first such error instead of wgpu's default panic,
//! and a lost device is kept the same way; the next guarded step reports either as its error.

use std::sync::{Arc, Mutex};

use thiserror::Error;

pub use wgpu::Backends;

/// Which wgpu backend the renderer opens: `--backend` on the command line, then the
/// `WGPU_BACKEND` environment variable, then `graphics.backend` in client.toml, then `auto`
/// (every backend this build has, best adapter first). The renderer runs the same passes on each;
/// where a backend lacks a feature (GL: no read-only depth attachment, no `textureLoad` of a
/// depth texture) it takes a path that draws the same image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    #[default]
    Auto,
    Vulkan,
    /// OpenGL 3.3+ / GLES 3 (EGL on Linux, WGL on Windows, WebGL2).
    Gl,
    Metal,
    Dx12,
}

impl Backend {
    pub const ALL: [Backend; 5] = [
        Backend::Auto,
        Backend::Vulkan,
        Backend::Gl,
        Backend::Metal,
        Backend::Dx12,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Backend::Auto => "auto",
            Backend::Vulkan => "vulkan",
            Backend::Gl => "gl",
            Backend::Metal => "metal",
            Backend::Dx12 => "dx12",
        }
    }

    /// `auto`, `vulkan`, `gl` (or `gles`, `opengl`), `metal`, `dx12`; any case.
    pub fn parse(text: &str) -> Option<Self> {
        match text.trim().to_ascii_lowercase().as_str() {
            "gles" | "opengl" => Some(Backend::Gl),
            t => Self::ALL.into_iter().find(|b| b.name() == t),
        }
    }

    /// The choice in effect: `flag` (the command line) when given, else `auto` when
    /// `WGPU_BACKEND` is set (so [`Backend::backends`] reads it), else `configured`.
    pub fn resolve(flag: Option<Backend>, configured: Backend) -> Backend {
        match flag {
            Some(b) => b,
            None if std::env::var_os("WGPU_BACKEND").is_some_and(|v| !v.is_empty()) => {
                Backend::Auto
            }
            None => configured,
        }
    }

    /// The backend `b` is, when it is one of these (not the no-op or browser backend).
    pub fn of(b: wgpu::Backend) -> Option<Self> {
        match b {
            wgpu::Backend::Vulkan => Some(Backend::Vulkan),
            wgpu::Backend::Gl => Some(Backend::Gl),
            wgpu::Backend::Metal => Some(Backend::Metal),
            wgpu::Backend::Dx12 => Some(Backend::Dx12),
            _ => None,
        }
    }

    /// The wgpu backends to try: one, or for `auto` those `WGPU_BACKEND` names, else all.
    pub fn backends(self) -> wgpu::Backends {
        match self {
            Backend::Auto => wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all()),
            Backend::Vulkan => wgpu::Backends::VULKAN,
            Backend::Gl => wgpu::Backends::GL,
            Backend::Metal => wgpu::Backends::METAL,
            Backend::Dx12 => wgpu::Backends::DX12,
        }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What can go wrong while setting up or using the renderer.
#[derive(Debug, Error)]
pub enum RenderError {
    /// No adapter satisfied the request.
    #[error(
        "no usable GPU adapter: tried backends {backends} (choose others with --backend \
         vulkan|gl|auto or WGPU_BACKEND); \
         adapters found: {found}. Without a GPU, install a software driver: lavapipe \
         (mesa-vulkan-drivers) for Vulkan, or Mesa's llvmpipe through EGL (libegl1 \
         libgl1-mesa-dri) for GL. Cause: {cause}"
    )]
    NoAdapter {
        backends: String,
        found: String,
        cause: String,
    },
    /// The adapter refused the device (missing features or limits).
    #[error("the adapter {adapter} refused to create a device: {cause}")]
    Device { adapter: String, cause: String },
    /// A frame size of zero or beyond the device's texture limit.
    #[error("invalid frame size {width}×{height} (each side 1..={max})")]
    Size { width: u32, height: u32, max: u32 },
    /// Reading a texture back from the GPU failed.
    #[error("reading the frame back failed: {0}")]
    Readback(String),
    /// The window's surface could not be created or configured.
    #[error("cannot present to the window: {0}")]
    Surface(String),
    /// The GPU layer refused something (a validation, out-of-memory or internal error): a
    /// pipeline its backend cannot build, a resource over a limit.
    #[error("GPU error while {what} on {adapter} ({backend}): {detail}")]
    Gpu {
        what: String,
        adapter: String,
        backend: String,
        detail: String,
    },
    /// The device went away (driver reset, GPU removed, out of memory).
    #[error("the GPU device {adapter} ({backend}) was lost: {reason}")]
    DeviceLost {
        adapter: String,
        backend: String,
        reason: String,
    },
}

/// Errors no scope caught, and a device loss, kept for the next guarded step.
#[derive(Debug, Default)]
struct Faults {
    /// The first uncaught error and how many there were.
    uncaptured: Mutex<(Option<String>, u64)>,
    lost: Mutex<Option<String>>,
}

/// Scopes catching every GPU error of a piece of work ([`Gpu::guard`]).
#[derive(Debug)]
#[must_use = "finish the guard to learn whether the work failed"]
pub struct ErrorGuard {
    what: String,
    /// Pushed validation, out-of-memory, internal: popped the other way round.
    scopes: Vec<wgpu::ErrorScopeGuard>,
}

impl ErrorGuard {
    /// Pops the scopes: the first error caught, or one kept from outside any scope, or a lost
    /// device, as a typed error naming the work, the adapter and the backend.
    pub fn finish(mut self, gpu: &Gpu) -> Result<(), RenderError> {
        let mut first = None;
        while let Some(scope) = self.scopes.pop() {
            if let Some(e) = pollster::block_on(scope.pop()) {
                first.get_or_insert(e.to_string());
            }
        }
        match first {
            Some(detail) => Err(gpu.error(&self.what, detail)),
            None => gpu.check(&self.what),
        }
    }
}

/// The device, its queue and what was chosen.
#[derive(Debug)]
pub struct Gpu {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// Name, backend and driver of the adapter in use.
    pub info: wgpu::AdapterInfo,
    /// True when GPU timestamp queries are available (per-pass timings).
    pub timestamps: bool,
    faults: Arc<Faults>,
}

impl Gpu {
    /// Opens the best adapter without a surface. Honours `WGPU_BACKEND`,
    /// `WGPU_ADAPTER_NAME` and `WGPU_POWER_PREF` like other wgpu programs.
    pub fn new_headless() -> Result<Self, RenderError> {
        Self::with_instance(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
    }

    /// Like [`Gpu::new_headless`] on `backend` ([`Backend::Auto`]: as `new_headless`).
    pub fn headless_on(backend: Backend) -> Result<Self, RenderError> {
        Self::with_backends(backend.backends())
    }

    /// Like [`Gpu::new_headless`] restricted to `backends`.
    pub fn with_backends(backends: wgpu::Backends) -> Result<Self, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = backends;
        Self::with_instance(desc)
    }

    /// Opens the best adapter that can present to `window`, and the window's surface. Honours
    /// the same environment variables as [`Gpu::new_headless`].
    pub fn for_window<W>(
        window: std::sync::Arc<W>,
        backend: Backend,
    ) -> Result<(Self, wgpu::Surface<'static>), RenderError>
    where
        W: wgpu::WindowHandle + wgpu::rwh::HasDisplayHandle + std::fmt::Debug + 'static,
    {
        let mut desc =
            wgpu::InstanceDescriptor::new_with_display_handle_from_env(Box::new(window.clone()));
        desc.backends = backend.backends();
        let backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let surface = instance
            .create_surface(window)
            .map_err(|e| RenderError::Surface(e.to_string()))?;
        let gpu = Self::open(instance, backends, Some(&surface))?;
        Ok((gpu, surface))
    }

    fn with_instance(desc: wgpu::InstanceDescriptor) -> Result<Self, RenderError> {
        let backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        Self::open(instance, backends, None)
    }

    fn open(
        instance: wgpu::Instance,
        backends: wgpu::Backends,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<Self, RenderError> {
        let options = wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env()
                .unwrap_or(wgpu::PowerPreference::HighPerformance),
            force_fallback_adapter: false,
            compatible_surface: surface,
            apply_limit_buckets: false,
        };
        let adapter = match pollster::block_on(instance.request_adapter(&options)) {
            Ok(a) => a,
            Err(e) => {
                let found: Vec<String> =
                    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
                        .iter()
                        .map(|a| {
                            let i = a.get_info();
                            format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
                        })
                        .collect();
                return Err(RenderError::NoAdapter {
                    backends: format!("{backends:?}"),
                    found: if found.is_empty() {
                        "none".into()
                    } else {
                        found.join(", ")
                    },
                    cause: e.to_string(),
                });
            }
        };
        let info = adapter.get_info();
        let wanted = wgpu::Features::TIMESTAMP_QUERY
            | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS
            | wgpu::Features::DEPTH_CLIP_CONTROL;
        let features = adapter.features() & wanted;
        let timestamps = features.contains(wgpu::Features::TIMESTAMP_QUERY);
        // The adapter's own limits are always accepted; the G-buffer stays within WebGPU's
        // default 32 colour-attachment bytes per sample anyway.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("engine renderer"),
            required_features: features,
            required_limits: limits,
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device {
            adapter: info.name.clone(),
            cause: e.to_string(),
        })?;
        tracing::info!(
            adapter = %info.name,
            backend = ?info.backend,
            driver = %info.driver,
            timestamps,
            "renderer device ready"
        );
        let faults = Arc::new(Faults::default());
        let f = faults.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let text = e.to_string();
            tracing::error!(error = %text, "GPU error outside any error scope");
            if let Ok(mut u) = f.uncaptured.lock() {
                u.0.get_or_insert(text);
                u.1 += 1;
            }
        }));
        let f = faults.clone();
        device.set_device_lost_callback(move |reason, message| {
            let text = format!("{reason:?}: {message}");
            tracing::error!(reason = %text, "GPU device lost");
            if let Ok(mut l) = f.lost.lock() {
                l.get_or_insert(text);
            }
        });
        Ok(Self {
            instance,
            adapter,
            device,
            queue,
            info,
            timestamps,
            faults,
        })
    }

    /// The backend the device runs on.
    pub fn backend(&self) -> Option<Backend> {
        Backend::of(self.info.backend)
    }

    /// Whether a pass may depth-test against a texture its shaders also read (a read-only depth
    /// attachment). GL lacks it: there, passes that read the G-buffer depth drop the hardware
    /// test and make the same test in the shader.
    pub fn read_only_depth(&self) -> bool {
        self.adapter
            .get_downlevel_capabilities()
            .flags
            .contains(wgpu::DownlevelFlags::READ_ONLY_DEPTH_STENCIL)
    }

    /// Starts catching every GPU error of `what` (finish with [`ErrorGuard::finish`]).
    pub fn guard(&self, what: &str) -> ErrorGuard {
        ErrorGuard {
            what: what.to_string(),
            scopes: vec![
                self.device.push_error_scope(wgpu::ErrorFilter::Validation),
                self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory),
                self.device.push_error_scope(wgpu::ErrorFilter::Internal),
            ],
        }
    }

    /// The error of `what` with this device's adapter and backend named.
    fn error(&self, what: &str, detail: String) -> RenderError {
        RenderError::Gpu {
            what: what.to_string(),
            adapter: self.info.name.clone(),
            backend: format!("{:?}", self.info.backend),
            detail,
        }
    }

    /// A lost device, or the first error no scope caught (reported once), as `what`'s error.
    pub fn check(&self, what: &str) -> Result<(), RenderError> {
        if let Some(reason) = self.faults.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(RenderError::DeviceLost {
                adapter: self.info.name.clone(),
                backend: format!("{:?}", self.info.backend),
                reason,
            });
        }
        let taken = self
            .faults
            .uncaptured
            .lock()
            .ok()
            .and_then(|mut u| u.0.take());
        match taken {
            Some(detail) => Err(self.error(what, format!("{detail} (outside any error scope)"))),
            None => Ok(()),
        }
    }

    /// GPU errors no scope caught so far (each was logged).
    pub fn uncaptured_errors(&self) -> u64 {
        self.faults.uncaptured.lock().map_or(0, |u| u.1)
    }

    /// Checks a frame size against the device limits.
    pub fn check_size(&self, width: u32, height: u32) -> Result<(), RenderError> {
        let max = self.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Size { width, height, max });
        }
        Ok(())
    }

    /// Blocks until the GPU has finished everything submitted so far.
    pub fn wait_idle(&self) -> Result<(), RenderError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| RenderError::Readback(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backend_names_parse_back_and_map_to_one_wgpu_backend() {
        for b in Backend::ALL {
            assert_eq!(Backend::parse(b.name()), Some(b));
            assert_eq!(Backend::parse(&b.name().to_uppercase()), Some(b));
        }
        assert_eq!(Backend::parse(" gles "), Some(Backend::Gl));
        assert_eq!(Backend::parse("opengl"), Some(Backend::Gl));
        assert_eq!(Backend::parse("directx9"), None);
        assert_eq!(Backend::Vulkan.backends(), wgpu::Backends::VULKAN);
        assert_eq!(Backend::Gl.backends(), wgpu::Backends::GL);
        for b in [Backend::Vulkan, Backend::Gl, Backend::Metal, Backend::Dx12] {
            let one = b.backends();
            assert_eq!(one.bits().count_ones(), 1, "{b}");
            let wgpu_backend = match b {
                Backend::Vulkan => wgpu::Backend::Vulkan,
                Backend::Gl => wgpu::Backend::Gl,
                Backend::Metal => wgpu::Backend::Metal,
                _ => wgpu::Backend::Dx12,
            };
            assert_eq!(Backend::of(wgpu_backend), Some(b));
        }
        assert_eq!(
            Backend::resolve(Some(Backend::Gl), Backend::Vulkan),
            Backend::Gl
        );
    }
}
