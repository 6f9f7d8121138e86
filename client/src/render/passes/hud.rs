//! The HUD overlay: a [`HudLayer`] of text (the built-in bitmap font) and simple shapes
//! (filled and outlined rectangles, lines) in pixel coordinates, drawn in one instanced,
//! alpha-blended draw over the final frame. WGSL in `shaders/hud.wgsl`.

use wgpu::util::DeviceExt as _;

use super::super::font;
use super::super::framework::bind::{self, filterable, sampler_entry};
use super::super::framework::pipeline::{self, color_target};
use super::super::framework::{FrameCtx, Pipeline, color_attachment, pass_shader};
use super::super::gpu::Gpu;
use super::super::targets::{LDR_FORMAT, SharedLayouts};

/// One parallelogram of the HUD (per-instance vertex data).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct HudQuad {
    pub origin: [f32; 2],
    pub axis_x: [f32; 2],
    pub axis_y: [f32; 2],
    pub uv_min: [f32; 2],
    pub uv_max: [f32; 2],
    /// Linear RGBA.
    pub color: [f32; 4],
}

/// Shapes and text to draw over one frame; pixel coordinates, origin top left, y down.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HudLayer {
    quads: Vec<HudQuad>,
    /// Named elements (a panel and its text) and the first quad of each, in drawing order:
    /// the layout's boxes, which tests hold apart.
    elements: Vec<(&'static str, usize)>,
}

fn cell_uv(cell: u32, inset: bool) -> ([f32; 2], [f32; 2]) {
    let [x0, y0, x1, y1] = font::glyph_rect(cell);
    let (w, h) = (font::ATLAS_W as f32, font::ATLAS_H as f32);
    if inset {
        // The centre texel of the solid cell.
        let (cx, cy) = ((x0 + x1) as f32 * 0.5, (y0 + y1) as f32 * 0.5);
        return ([cx / w, cy / h], [cx / w, cy / h]);
    }
    (
        [x0 as f32 / w, y0 as f32 / h],
        [x1 as f32 / w, y1 as f32 / h],
    )
}

impl HudLayer {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn clear(&mut self) {
        self.quads.clear();
        self.elements.clear();
    }

    /// Starts the element `name`: the quads drawn until the next `begin` belong to it.
    pub fn begin(&mut self, name: &'static str) {
        self.elements.push((name, self.quads.len()));
    }

    /// Each element's bounding box `[x0, y0, x1, y1]` (elements without quads left out).
    pub fn element_bounds(&self) -> Vec<(&'static str, [f32; 4])> {
        let mut out = Vec::new();
        for (i, &(name, start)) in self.elements.iter().enumerate() {
            let end = self
                .elements
                .get(i + 1)
                .map_or(self.quads.len(), |&(_, s)| s);
            let mut b = [f32::MAX, f32::MAX, f32::MIN, f32::MIN];
            for q in &self.quads[start..end] {
                for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                    let x = q.origin[0] + q.axis_x[0] * dx + q.axis_y[0] * dy;
                    let y = q.origin[1] + q.axis_x[1] * dx + q.axis_y[1] * dy;
                    b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
                }
            }
            if end > start {
                out.push((name, b));
            }
        }
        out
    }

    pub fn is_empty(&self) -> bool {
        self.quads.is_empty()
    }

    pub fn quads(&self) -> &[HudQuad] {
        &self.quads
    }

    /// A filled axis-aligned rectangle.
    pub fn rect(&mut self, x: f32, y: f32, w: f32, h: f32, color: [f32; 4]) {
        let (uv_min, uv_max) = cell_uv(font::SOLID_CELL, true);
        self.quads.push(HudQuad {
            origin: [x, y],
            axis_x: [w, 0.0],
            axis_y: [0.0, h],
            uv_min,
            uv_max,
            color,
        });
    }

    /// A rectangle outline `thickness` pixels wide, inside the rectangle.
    pub fn rect_outline(
        &mut self,
        x: f32,
        y: f32,
        w: f32,
        h: f32,
        thickness: f32,
        color: [f32; 4],
    ) {
        let t = thickness.min(w * 0.5).min(h * 0.5);
        self.rect(x, y, w, t, color);
        self.rect(x, y + h - t, w, t, color);
        self.rect(x, y + t, t, h - 2.0 * t, color);
        self.rect(x + w - t, y + t, t, h - 2.0 * t, color);
    }

    /// A line from `a` to `b`, `thickness` pixels wide.
    pub fn line(&mut self, a: [f32; 2], b: [f32; 2], thickness: f32, color: [f32; 4]) {
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if len <= 0.0 || !len.is_finite() {
            return;
        }
        let n = [-d[1] / len * thickness, d[0] / len * thickness];
        let (uv_min, uv_max) = cell_uv(font::SOLID_CELL, true);
        self.quads.push(HudQuad {
            origin: [a[0] - n[0] * 0.5, a[1] - n[1] * 0.5],
            axis_x: d,
            axis_y: n,
            uv_min,
            uv_max,
            color,
        });
    }

    /// Text with its top-left corner at `(x, y)`; `scale` screen pixels per font pixel.
    /// `'\n'` starts a new line. Returns the width of the widest line in pixels.
    pub fn text(&mut self, x: f32, y: f32, scale: f32, color: [f32; 4], text: &str) -> f32 {
        let advance = font::CELL_W as f32 * scale;
        let line_height = (font::CELL_H as f32 + 2.0) * scale;
        let (mut cx, mut cy, mut widest) = (x, y, 0.0f32);
        for c in text.chars() {
            if c == '\n' {
                widest = widest.max(cx - x);
                cx = x;
                cy += line_height;
                continue;
            }
            if c != ' ' {
                let (uv_min, uv_max) = cell_uv(font::cell_of(c), false);
                self.quads.push(HudQuad {
                    origin: [cx, cy],
                    axis_x: [font::GLYPH_W as f32 * scale, 0.0],
                    axis_y: [0.0, font::GLYPH_H as f32 * scale],
                    uv_min,
                    uv_max,
                    color,
                });
            }
            cx += advance;
        }
        widest.max(cx - x)
    }

    /// Width in pixels of the widest line of `text` at `scale`.
    pub fn text_width(text: &str, scale: f32) -> f32 {
        text.lines().map(|l| l.chars().count()).max().unwrap_or(0) as f32
            * font::CELL_W as f32
            * scale
    }
}

/// The HUD pass.
#[derive(Debug)]
pub struct HudPass {
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    instances: wgpu::Buffer,
    count: u32,
}

impl HudPass {
    pub fn new(gpu: &Gpu, shared: &SharedLayouts) -> Self {
        let device = &gpu.device;
        let atlas = device.create_texture_with_data(
            &gpu.queue,
            &wgpu::TextureDescriptor {
                label: Some("hud font"),
                size: wgpu::Extent3d {
                    width: font::ATLAS_W,
                    height: font::ATLAS_H,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::R8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &font::atlas(),
        );
        let layout = bind::layout(device, "hud font", &[filterable(0), sampler_entry(1, true)]);
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("hud font"),
            ..Default::default()
        });
        let atlas_view = atlas.create_view(&Default::default());
        let entries = [bind::tex(0, &atlas_view), bind::sampler(1, &sampler)];
        let bind_group = bind::group(device, "hud font", &layout, &entries);
        let module = pass_shader!(device, "hud");
        let pipeline_layout =
            pipeline::layout(device, "hud", &[Some(&shared.frame), Some(&layout)]);
        let quads = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<HudQuad>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &wgpu::vertex_attr_array![
                0 => Float32x2, 1 => Float32x2, 2 => Float32x2,
                3 => Float32x2, 4 => Float32x2, 5 => Float32x4
            ],
        };
        let targets = [color_target(
            LDR_FORMAT,
            Some(wgpu::BlendState::ALPHA_BLENDING),
        )];
        let pipeline = Pipeline::new("hud", &module, &pipeline_layout)
            .vertex_buffer(quads)
            .fragment("fs_main", &targets)
            .build(device);
        let instances = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("hud quads"),
            size: 256 * std::mem::size_of::<HudQuad>() as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self {
            pipeline,
            bind_group,
            instances,
            count: 0,
        }
    }

    /// Uploads the layer's quads.
    pub fn prepare(&mut self, gpu: &Gpu, layer: &HudLayer) {
        let bytes: &[u8] = bytemuck::cast_slice(layer.quads());
        if bytes.len() as u64 > self.instances.size() {
            self.instances = gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("hud quads"),
                size: (bytes.len() as u64).next_power_of_two(),
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
        }
        if !bytes.is_empty() {
            gpu.queue.write_buffer(&self.instances, 0, bytes);
        }
        self.count = layer.quads().len() as u32;
    }

    /// Draws the prepared quads over `Targets::output`.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, ctx: &FrameCtx) {
        if self.count == 0 {
            return;
        }
        let out = color_attachment(&ctx.targets.output.view, None);
        let mut pass = ctx.pass(encoder, "hud", &[out], None);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, ctx.frame_bind_group, &[]);
        pass.set_bind_group(1, &self.bind_group, &[]);
        pass.set_vertex_buffer(0, self.instances.slice(..));
        pass.draw(0..6, 0..self.count);
    }
}
