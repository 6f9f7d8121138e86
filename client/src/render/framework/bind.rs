//! Bind group layouts and bind groups: the layout entries passes declare (textures, uniform and
//! storage buffers, samplers), the matching bind group entries, the uniform buffers and
//! samplers they bind, and the two group shapes several passes share ([`UniformGroup`],
//! [`ParamsInput`]). Nothing here knows the frame's targets (`targets.rs` builds on it).

use wgpu::util::DeviceExt as _;

/// A texture entry read with `textureLoad` (or sampled, when filterable).
pub fn texture_entry(
    binding: u32,
    sample_type: wgpu::TextureSampleType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// An unfilterable float texture entry.
pub fn unfilterable(binding: u32) -> wgpu::BindGroupLayoutEntry {
    texture_entry(
        binding,
        wgpu::TextureSampleType::Float { filterable: false },
    )
}

/// A filterable float texture entry.
pub fn filterable(binding: u32) -> wgpu::BindGroupLayoutEntry {
    texture_entry(binding, wgpu::TextureSampleType::Float { filterable: true })
}

/// A uniform buffer entry.
pub fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A read-only storage buffer entry.
pub fn storage_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A sampler entry.
pub fn sampler_entry(binding: u32, filtering: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Sampler(if filtering {
            wgpu::SamplerBindingType::Filtering
        } else {
            wgpu::SamplerBindingType::NonFiltering
        }),
        count: None,
    }
}

/// A bind group entry for a texture view.
pub fn tex(binding: u32, view: &wgpu::TextureView) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: wgpu::BindingResource::TextureView(view),
    }
}

/// A bind group entry for a whole buffer.
pub fn buffer(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

/// A bind group entry for a sampler.
pub fn sampler(binding: u32, sampler: &wgpu::Sampler) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: wgpu::BindingResource::Sampler(sampler),
    }
}

/// A bind group layout of `entries`.
pub fn layout(
    device: &wgpu::Device,
    label: &str,
    entries: &[wgpu::BindGroupLayoutEntry],
) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries,
    })
}

/// A bind group of `entries` in `layout`.
pub fn group(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    entries: &[wgpu::BindGroupEntry<'_>],
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries,
    })
}

/// A uniform buffer initialised with `contents` (rewritable with `queue.write_buffer`).
pub fn uniform_buffer(device: &wgpu::Device, label: &str, contents: &[u8]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
    })
}

/// A linear clamp-to-edge sampler.
pub fn linear_clamp_sampler(device: &wgpu::Device) -> wgpu::Sampler {
    device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("linear clamp"),
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        ..Default::default()
    })
}

/// A group holding one uniform block at binding 0 (a pass's parameters, nothing frame-sized).
#[derive(Debug)]
pub struct UniformGroup {
    pub layout: wgpu::BindGroupLayout,
    pub buffer: wgpu::Buffer,
    pub bind_group: wgpu::BindGroup,
}

impl UniformGroup {
    pub fn new(device: &wgpu::Device, label: &str, contents: &[u8]) -> Self {
        let layout = layout(device, label, &[uniform_entry(0)]);
        let buffer = uniform_buffer(device, label, contents);
        let bind_group = group(device, label, &layout, &[self::buffer(0, &buffer)]);
        Self {
            layout,
            buffer,
            bind_group,
        }
    }

    /// Uploads new contents (used from the next encoded frame).
    pub fn write(&self, queue: &wgpu::Queue, contents: &[u8]) {
        queue.write_buffer(&self.buffer, 0, contents);
    }
}

/// A post pass's own group: its tunables `S`, uploaded as `[f32; N]` by `to_gpu` to the
/// parameter block at binding 0, one input texture at binding 1 and, when the pass samples, a
/// sampler at binding 2 (filtering when the texture is filterable). The pass binds it once per
/// input view in `new`/`resize`.
#[derive(Debug)]
pub struct ParamsInput<S, const N: usize> {
    label: &'static str,
    pub layout: wgpu::BindGroupLayout,
    params: wgpu::Buffer,
    sampler: Option<wgpu::Sampler>,
    settings: S,
    to_gpu: fn(&S) -> [f32; N],
}

impl<S, const N: usize> ParamsInput<S, N> {
    /// `label` names the layout and its groups (`"<label> inputs"`) and the parameter buffer
    /// (`"<label> params"`).
    pub fn new(
        device: &wgpu::Device,
        label: &'static str,
        settings: S,
        to_gpu: fn(&S) -> [f32; N],
        filterable: bool,
        sampler: Option<wgpu::Sampler>,
    ) -> Self {
        let input = texture_entry(1, wgpu::TextureSampleType::Float { filterable });
        let entries = [uniform_entry(0), input, sampler_entry(2, filterable)];
        let count = if sampler.is_some() { 3 } else { 2 };
        let params = bytemuck::cast_slice(&to_gpu(&settings)).to_vec();
        Self {
            label,
            layout: layout(device, &format!("{label} inputs"), &entries[..count]),
            params: uniform_buffer(device, &format!("{label} params"), &params),
            sampler,
            settings,
            to_gpu,
        }
    }

    /// A filterable input sampled through a linear clamp-to-edge sampler.
    pub fn sampled(
        device: &wgpu::Device,
        label: &'static str,
        settings: S,
        to_gpu: fn(&S) -> [f32; N],
    ) -> Self {
        let sampler = linear_clamp_sampler(device);
        Self::new(device, label, settings, to_gpu, true, Some(sampler))
    }

    /// The group reading `view`.
    pub fn bind(&self, device: &wgpu::Device, view: &wgpu::TextureView) -> wgpu::BindGroup {
        let label = format!("{} inputs", self.label);
        let (params, view) = (buffer(0, &self.params), tex(1, view));
        match &self.sampler {
            Some(s) => group(device, &label, &self.layout, &[params, view, sampler(2, s)]),
            None => group(device, &label, &self.layout, &[params, view]),
        }
    }

    /// One group per view (for ping-pong inputs, one per slot).
    pub fn bind_each<const V: usize>(
        &self,
        device: &wgpu::Device,
        views: [&wgpu::TextureView; V],
    ) -> [wgpu::BindGroup; V] {
        views.map(|view| self.bind(device, view))
    }

    pub fn settings(&self) -> &S {
        &self.settings
    }

    /// Changes the tunables (uploaded now, used from the next encoded frame).
    pub fn set(&mut self, queue: &wgpu::Queue, settings: S) {
        queue.write_buffer(
            &self.params,
            0,
            bytemuck::cast_slice(&(self.to_gpu)(&settings)),
        );
        self.settings = settings;
    }
}
