//! No GPU error panics (issue 18): a pipeline the GPU refuses is an error naming the work,
//! the adapter and the backend; an error outside any scope is kept (not wgpu's default panic)
//! and reported by the next guarded step, once; a renderer's next frame reports it. On
//! lavapipe (or any adapter wgpu finds), the refused pipeline on GL (llvmpipe) too.

use engine_client::headless::{HeadlessError, HeadlessRenderer, parse_camera};
use engine_client::render::{Backend, Gpu, RenderError};

const SHADER: &str = "@vertex fn vs() -> @builtin(position) vec4f { return vec4f(0.0); }\n\
                      @fragment fn fs() -> @location(0) vec4f { return vec4f(1.0); }";

/// A render pipeline whose vertex entry point does not exist.
fn broken_pipeline(device: &wgpu::Device) {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("test shader"),
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let _ = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("deliberately broken pipeline"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("no_such_entry_point"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::TextureFormat::Rgba8Unorm.into())],
        }),
        multiview_mask: None,
        cache: None,
    });
}

#[test]
fn a_pipeline_the_gpu_refuses_is_an_error_naming_it_not_a_panic() {
    refused_pipeline_is_an_error(Backend::Vulkan);
}

#[test]
fn a_pipeline_the_gl_backend_refuses_is_an_error_naming_it_not_a_panic() {
    refused_pipeline_is_an_error(Backend::Gl);
}

fn refused_pipeline_is_an_error(backend: Backend) {
    let gpu = Gpu::headless_on(backend).expect("an adapter (lavapipe and llvmpipe in CI)");
    assert_eq!(gpu.backend(), Some(backend));
    let guard = gpu.guard("building the test pipeline");
    broken_pipeline(&gpu.device);
    match guard.finish(&gpu) {
        Err(RenderError::Gpu {
            what,
            adapter,
            backend,
            detail,
        }) => {
            assert_eq!(what, "building the test pipeline");
            assert_eq!(adapter, gpu.info.name);
            assert_eq!(backend, format!("{:?}", gpu.info.backend));
            assert!(
                detail.contains("no_such_entry_point") || detail.contains("entry point"),
                "{detail}"
            );
        }
        other => panic!("a broken pipeline must be an error: {other:?}"),
    }
    // Nothing leaked to the uncaptured handler, and the device works on.
    assert_eq!(gpu.uncaptured_errors(), 0);
    let ok = gpu.guard("a valid shader");
    let _ = gpu
        .device
        .create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("valid"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
    ok.finish(&gpu).expect("valid work passes");
}

#[test]
fn an_error_outside_any_scope_is_kept_and_reported_once() {
    let gpu = Gpu::new_headless().expect("an adapter (lavapipe in CI)");
    // wgpu's default handler would panic here.
    broken_pipeline(&gpu.device);
    let _ = gpu.device.poll(wgpu::PollType::wait_indefinitely());
    assert_eq!(gpu.uncaptured_errors(), 1);
    let e = gpu.check("the next frame").unwrap_err().to_string();
    assert!(
        e.contains("the next frame") && e.contains("outside any error scope"),
        "{e}"
    );
    assert!(e.contains(&gpu.info.name), "names the adapter: {e}");
    assert!(gpu.check("the frame after").is_ok(), "reported once");
}

#[test]
fn a_renderer_reports_a_stray_error_on_its_next_frame() {
    let mut r = HeadlessRenderer::for_map(None, Backend::Auto, 64, 36).expect("the arena renders");
    let camera = parse_camera("0,1.7,-20,0,0").unwrap();
    r.render(camera, 1, None).expect("a first frame");
    broken_pipeline(&r.renderer.gpu.device);
    let e = r.render(camera, 1, None).unwrap_err();
    assert!(
        matches!(e, HeadlessError::Render(RenderError::Gpu { .. })),
        "{e}"
    );
    r.render(camera, 1, None)
        .expect("the frame after renders again");
}
