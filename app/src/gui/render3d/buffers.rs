//! GPU buffers that grow as needed: written in place when the data fit, replaced by a
//! larger buffer when they do not.

use eframe::wgpu;
use wgpu::util::DeviceExt;

/// Writes `data` into `buffer`, replacing it with a larger one when it does not fit.
pub fn write_growing(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    buffer: &mut Option<wgpu::Buffer>,
    data: &[u8],
    usage: wgpu::BufferUsages,
) {
    if data.is_empty() {
        return;
    }
    match buffer {
        Some(b) if b.size() >= data.len() as u64 => queue.write_buffer(b, 0, data),
        _ => {
            *buffer = Some(
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("oscilens view3d buffer"),
                    contents: data,
                    usage: usage | wgpu::BufferUsages::COPY_DST,
                }),
            )
        }
    }
}

/// An index buffer and how many of its indices are current.
#[derive(Default)]
pub struct Indices {
    buffer: Option<wgpu::Buffer>,
    count: u32,
}

impl Indices {
    /// Replaces the indices.
    pub fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, indices: &[u32]) {
        write_growing(
            device,
            queue,
            &mut self.buffer,
            bytemuck::cast_slice(indices),
            wgpu::BufferUsages::INDEX,
        );
        self.count = indices.len() as u32;
    }

    /// Draws the indexed vertices of `vertices` with the bound pipeline.
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>, vertices: &Option<wgpu::Buffer>) {
        if let (Some(v), Some(i)) = (vertices, &self.buffer)
            && self.count > 0
        {
            pass.set_vertex_buffer(0, v.slice(..));
            pass.set_index_buffer(i.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.count, 0, 0..1);
        }
    }
}
