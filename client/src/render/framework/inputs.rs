//! [`TargetInputs`]: a pass's own group over frame-sized targets (the material pass and the
//! debug view read the light buffer, SSAO, bloom), with a linear clamp sampler and optionally
//! a uniform buffer after them; built in `new` and rebuilt by `resize`, never per frame.

use super::super::targets::Targets;
use super::bind::{self, linear_clamp_sampler, sampler_entry, uniform_entry};

/// The targets a group reads, in binding order.
pub type TargetViews = for<'t> fn(&'t Targets) -> Vec<&'t wgpu::TextureView>;

/// A group of target views (bindings `0..n`, laid out by `textures`), a linear clamp sampler
/// (binding `n`) and, when given, a uniform buffer (binding `n + 1`).
#[derive(Debug)]
pub struct TargetInputs {
    label: &'static str,
    pub layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    params: Option<wgpu::Buffer>,
    views: TargetViews,
    pub bind_group: wgpu::BindGroup,
}

impl TargetInputs {
    pub fn new(
        device: &wgpu::Device,
        label: &'static str,
        textures: &[wgpu::BindGroupLayoutEntry],
        params: Option<wgpu::Buffer>,
        views: TargetViews,
        targets: &Targets,
    ) -> Self {
        let n = textures.len() as u32;
        let mut entries = textures.to_vec();
        entries.push(sampler_entry(n, true));
        if params.is_some() {
            entries.push(uniform_entry(n + 1));
        }
        let layout = bind::layout(device, label, &entries);
        let sampler = linear_clamp_sampler(device);
        let bind_group = Self::bind(
            device,
            label,
            &layout,
            &sampler,
            params.as_ref(),
            views(targets),
        );
        Self {
            label,
            layout,
            sampler,
            params,
            views,
            bind_group,
        }
    }

    fn bind(
        device: &wgpu::Device,
        label: &str,
        layout: &wgpu::BindGroupLayout,
        sampler: &wgpu::Sampler,
        params: Option<&wgpu::Buffer>,
        views: Vec<&wgpu::TextureView>,
    ) -> wgpu::BindGroup {
        let n = views.len() as u32;
        let mut entries: Vec<_> = (0..).zip(views).map(|(i, v)| bind::tex(i, v)).collect();
        entries.push(bind::sampler(n, sampler));
        entries.extend(params.map(|p| bind::buffer(n + 1, p)));
        bind::group(device, label, layout, &entries)
    }

    /// The uniform buffer, when the group has one.
    pub fn params(&self) -> Option<&wgpu::Buffer> {
        self.params.as_ref()
    }

    /// Rebinds the targets after they were recreated.
    pub fn resize(&mut self, device: &wgpu::Device, targets: &Targets) {
        self.bind_group = Self::bind(
            device,
            self.label,
            &self.layout,
            &self.sampler,
            self.params.as_ref(),
            (self.views)(targets),
        );
    }
}
