//! Render pipeline builders: [`Pipeline`], one descriptor with the defaults the renderer uses
//! (entry `vs_main`, no vertex buffer, triangle list, no culling, no depth, no fragment) that
//! each pipeline changes where it differs, [`Pipeline::mesh`] for the scene's meshes (the
//! G-buffer, shadow and forward passes), and [`Fullscreen`], the fullscreen-triangle pipeline
//! of the post passes with its fragment entry point and override constants.

use super::super::targets::DEPTH_FORMAT;
use crate::scene::{SkinVertex, Vertex};

/// A pipeline layout of `groups` (group 0 first).
pub fn layout(
    device: &wgpu::Device,
    label: &str,
    groups: &[Option<&wgpu::BindGroupLayout>],
) -> wgpu::PipelineLayout {
    device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: groups,
        immediate_size: 0,
    })
}

/// A colour target of `format` writing all channels.
pub fn color_target(
    format: wgpu::TextureFormat,
    blend: Option<wgpu::BlendState>,
) -> Option<wgpu::ColorTargetState> {
    Some(wgpu::ColorTargetState {
        format,
        blend,
        write_mask: wgpu::ColorWrites::ALL,
    })
}

/// A depth test against the `DEPTH_FORMAT` buffer, writing or not, without bias.
pub fn depth_test(write: bool, compare: wgpu::CompareFunction) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(compare),
        stencil: Default::default(),
        bias: Default::default(),
    }
}

/// Blending of the colour by `src`·source + `dst`·destination that keeps the destination's
/// alpha.
pub fn blend_keeping_alpha(src: wgpu::BlendFactor, dst: wgpu::BlendFactor) -> wgpu::BlendState {
    wgpu::BlendState {
        color: wgpu::BlendComponent {
            src_factor: src,
            dst_factor: dst,
            operation: wgpu::BlendOperation::Add,
        },
        alpha: wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::Zero,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        },
    }
}

/// A render pipeline description; see the module doc for its defaults.
#[derive(Debug, Clone)]
pub struct Pipeline<'a> {
    label: &'a str,
    layout: &'a wgpu::PipelineLayout,
    module: &'a wgpu::ShaderModule,
    vertex_entry: &'a str,
    buffer: Option<wgpu::VertexBufferLayout<'a>>,
    /// A second vertex buffer (the skin of [`Pipeline::skinned_mesh`]).
    buffer2: Option<wgpu::VertexBufferLayout<'a>>,
    primitive: wgpu::PrimitiveState,
    depth: Option<wgpu::DepthStencilState>,
    fragment: Option<(&'a str, &'a [Option<wgpu::ColorTargetState>])>,
    constants: &'a [(&'a str, f64)],
}

impl<'a> Pipeline<'a> {
    pub fn new(
        label: &'a str,
        module: &'a wgpu::ShaderModule,
        layout: &'a wgpu::PipelineLayout,
    ) -> Self {
        Self {
            label,
            layout,
            module,
            vertex_entry: "vs_main",
            buffer: None,
            buffer2: None,
            primitive: Default::default(),
            depth: None,
            fragment: None,
            constants: &[],
        }
    }

    /// The scene's meshes: [`Vertex`] buffer 0, culling `cull`.
    pub fn mesh(
        label: &'a str,
        module: &'a wgpu::ShaderModule,
        layout: &'a wgpu::PipelineLayout,
        cull: Option<wgpu::Face>,
    ) -> Self {
        Self::new(label, module, layout)
            .vertex_buffer(Vertex::layout())
            .cull(cull)
    }

    /// Skinned scene meshes: [`Vertex`] buffer 0 and [`SkinVertex`] buffer 1, the vertex entry
    /// point `vs_skinned`, culling `cull`.
    pub fn skinned_mesh(
        label: &'a str,
        module: &'a wgpu::ShaderModule,
        layout: &'a wgpu::PipelineLayout,
        cull: Option<wgpu::Face>,
    ) -> Self {
        let mut p = Self::mesh(label, module, layout, cull).vertex_entry("vs_skinned");
        p.buffer2 = Some(SkinVertex::layout());
        p
    }

    /// [`Pipeline::skinned_mesh`] when `skinned`, else [`Pipeline::mesh`].
    pub fn scene_mesh(
        skinned: bool,
        label: &'a str,
        module: &'a wgpu::ShaderModule,
        layout: &'a wgpu::PipelineLayout,
        cull: Option<wgpu::Face>,
    ) -> Self {
        if skinned {
            Self::skinned_mesh(label, module, layout, cull)
        } else {
            Self::mesh(label, module, layout, cull)
        }
    }

    pub fn vertex_entry(mut self, entry: &'a str) -> Self {
        self.vertex_entry = entry;
        self
    }

    pub fn vertex_buffer(mut self, buffer: wgpu::VertexBufferLayout<'a>) -> Self {
        self.buffer = Some(buffer);
        self
    }

    pub fn cull(mut self, cull: Option<wgpu::Face>) -> Self {
        self.primitive.cull_mode = cull;
        self
    }

    pub fn topology(mut self, topology: wgpu::PrimitiveTopology) -> Self {
        self.primitive.topology = topology;
        self
    }

    pub fn depth(mut self, depth: Option<wgpu::DepthStencilState>) -> Self {
        self.depth = depth;
        self
    }

    pub fn fragment(
        mut self,
        entry: &'a str,
        targets: &'a [Option<wgpu::ColorTargetState>],
    ) -> Self {
        self.fragment = Some((entry, targets));
        self
    }

    /// WGSL `override` constants of the fragment stage.
    pub fn constants(mut self, constants: &'a [(&'a str, f64)]) -> Self {
        self.constants = constants;
        self
    }

    pub fn build(&self, device: &wgpu::Device) -> wgpu::RenderPipeline {
        let buffers = [self.buffer.clone(), self.buffer2.clone()];
        let count = usize::from(self.buffer.is_some()) + usize::from(self.buffer2.is_some());
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(self.label),
            layout: Some(self.layout),
            vertex: wgpu::VertexState {
                module: self.module,
                entry_point: Some(self.vertex_entry),
                compilation_options: Default::default(),
                buffers: &buffers[..count],
            },
            primitive: self.primitive,
            depth_stencil: self.depth.clone(),
            multisample: Default::default(),
            fragment: self.fragment.map(|(entry, targets)| wgpu::FragmentState {
                module: self.module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: self.constants,
                    ..Default::default()
                },
                targets,
            }),
            multiview_mask: None,
            cache: None,
        })
    }
}

/// A fullscreen-triangle pipeline (`vs_main` draws `0..3`, the fragment entry, `fs_main`
/// unless set, shades) writing one colour target, without depth.
#[derive(Debug, Clone)]
pub struct Fullscreen<'a> {
    label: &'a str,
    module: &'a wgpu::ShaderModule,
    groups: &'a [Option<&'a wgpu::BindGroupLayout>],
    entry: &'a str,
    blend: Option<wgpu::BlendState>,
    constants: &'a [(&'a str, f64)],
}

impl<'a> Fullscreen<'a> {
    /// `groups` are the bind group layouts from group 0.
    pub fn new(
        label: &'a str,
        module: &'a wgpu::ShaderModule,
        groups: &'a [Option<&'a wgpu::BindGroupLayout>],
    ) -> Self {
        Self {
            label,
            module,
            groups,
            entry: "fs_main",
            blend: None,
            constants: &[],
        }
    }

    pub fn entry(mut self, entry: &'a str) -> Self {
        self.entry = entry;
        self
    }

    pub fn blend(mut self, blend: wgpu::BlendState) -> Self {
        self.blend = Some(blend);
        self
    }

    /// WGSL `override` constants of the fragment stage.
    pub fn constants(mut self, constants: &'a [(&'a str, f64)]) -> Self {
        self.constants = constants;
        self
    }

    /// The pipeline writing `format`.
    pub fn build(
        &self,
        device: &wgpu::Device,
        format: wgpu::TextureFormat,
    ) -> wgpu::RenderPipeline {
        let layout = layout(device, self.label, self.groups);
        let targets = [color_target(format, self.blend)];
        Pipeline::new(self.label, self.module, &layout)
            .fragment(self.entry, &targets)
            .constants(self.constants)
            .build(device)
    }
}
