//! GPU timestamp queries around render passes: a pass asks for its `timestamp_writes` by name,
//! the frame resolves the queries, and [`Profiler::read`] returns the time of each pass.

use std::cell::RefCell;

/// Timestamp pairs one frame can record.
pub const MAX_TIMED_PASSES: u32 = 64;

/// Per-pass GPU timing with one query pair per pass.
#[derive(Debug)]
pub struct Profiler {
    query_set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    labels: RefCell<Vec<&'static str>>,
    /// Nanoseconds per timestamp tick.
    period: f32,
}

impl Profiler {
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Self {
        let count = MAX_TIMED_PASSES * 2;
        let query_set = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("pass timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count,
        });
        let size = u64::from(count) * 8;
        let resolve = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamp resolve"),
            size,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamp readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self {
            query_set,
            resolve,
            readback,
            labels: RefCell::new(Vec::new()),
            period: queue.get_timestamp_period(),
        }
    }

    /// Forgets the previous frame's passes.
    pub fn begin_frame(&self) {
        self.labels.borrow_mut().clear();
    }

    /// Timestamp writes for the render pass called `label`; `None` once the frame's query pairs
    /// are used up.
    pub fn timestamps(&self, label: &'static str) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
        let mut labels = self.labels.borrow_mut();
        let i = labels.len() as u32;
        if i >= MAX_TIMED_PASSES {
            return None;
        }
        labels.push(label);
        Some(wgpu::RenderPassTimestampWrites {
            query_set: &self.query_set,
            beginning_of_pass_write_index: Some(i * 2),
            end_of_pass_write_index: Some(i * 2 + 1),
        })
    }

    /// Records the resolve of this frame's queries.
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        let n = self.labels.borrow().len() as u32;
        if n == 0 {
            return;
        }
        encoder.resolve_query_set(&self.query_set, 0..n * 2, &self.resolve, 0);
        encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, u64::from(n) * 16);
    }

    /// Waits for the frame and returns `(pass, milliseconds)` in recording order; a label used
    /// by several passes appears once per pass.
    pub fn read(&self, device: &wgpu::Device) -> Vec<(&'static str, f64)> {
        let labels = self.labels.borrow().clone();
        if labels.is_empty() {
            return Vec::new();
        }
        let size = labels.len() as u64 * 16;
        let slice = self.readback.slice(0..size);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        if device.poll(wgpu::PollType::wait_indefinitely()).is_err() {
            return Vec::new();
        }
        let out = match slice.get_mapped_range() {
            Ok(data) => {
                let ticks: &[u64] = bytemuck::cast_slice(&data);
                labels
                    .iter()
                    .enumerate()
                    .map(|(i, l)| {
                        let dt = ticks[i * 2 + 1].saturating_sub(ticks[i * 2]);
                        (*l, dt as f64 * f64::from(self.period) * 1e-6)
                    })
                    .collect()
            }
            Err(_) => Vec::new(),
        };
        self.readback.unmap();
        out
    }
}
