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

/// What can go wrong while setting up or using the renderer.
#[derive(Debug, Error)]
pub enum RenderError {
    /// No adapter satisfied the request.
    #[error(
        "no usable GPU adapter: tried backends {backends} (set WGPU_BACKEND to choose others); \
         adapters found: {found}. For headless rendering without a GPU install a software \
         Vulkan driver such as lavapipe (mesa-vulkan-drivers). Cause: {cause}"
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
    ) -> Result<(Self, wgpu::Surface<'static>), RenderError>
    where
        W: wgpu::WindowHandle + wgpu::rwh::HasDisplayHandle + std::fmt::Debug + 'static,
    {
        let desc =
            wgpu::InstanceDescriptor::new_with_display_handle_from_env(Box::new(window.clone()));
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
