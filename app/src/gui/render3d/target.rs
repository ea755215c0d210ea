//! The offscreen textures of one view size: the frame (colour copied into egui's pass,
//! depth)
//! and the cached trajectory layer (colour, depth, and the depth again packed into
//! a colour that the composite pass reads back into each frame).

use std::sync::mpsc::channel;
use std::time::Duration;

use eframe::wgpu;

/// Colour format: sRGB-encoded RGBA8, as egui's own colours.
pub const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Depth format.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Format of the layer's depth kept as a colour (24 bits packed into RGB).
pub const DEPTH_VALUE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Longest wait for the GPU when reading an image back.
const READ_BACK_TIMEOUT: Duration = Duration::from_secs(10);

/// The textures of one size (pixels).
pub struct Target {
    /// Width and height (pixels).
    pub size: [u32; 2],
    /// The frame's colour, copied into egui's render pass.
    pub colour: wgpu::Texture,
    /// View of [`Target::colour`].
    pub colour_view: wgpu::TextureView,
    /// The frame's depth.
    pub depth_view: wgpu::TextureView,
    /// The trajectory layer's colour.
    pub layer_colour_view: wgpu::TextureView,
    /// The trajectory layer's depth buffer.
    pub layer_depth_view: wgpu::TextureView,
    /// The trajectory layer's depth as a colour (read by the composite pass).
    pub layer_depth_value_view: wgpu::TextureView,
    /// Binds the layer for the composite pass.
    pub layer_bind_group: wgpu::BindGroup,
    /// Binds the frame's colour for the copy into egui's render pass.
    pub blit_bind_group: wgpu::BindGroup,
}

impl Target {
    /// Creates the textures; the layouts are those of [`Target::layer_layout`] and
    /// [`Target::blit_layout`].
    pub fn new(
        device: &wgpu::Device,
        size: [u32; 2],
        layer_layout: &wgpu::BindGroupLayout,
        blit_layout: &wgpu::BindGroupLayout,
    ) -> Self {
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: size[0],
                    height: size[1],
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        use wgpu::TextureUsages as U;
        let colour = texture(
            "oscilens view3d colour",
            COLOUR_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC,
        );
        let view = |t: wgpu::Texture| t.create_view(&Default::default());
        let depth_view = view(texture(
            "oscilens view3d depth",
            DEPTH_FORMAT,
            U::RENDER_ATTACHMENT,
        ));
        let layer_colour_view = view(texture(
            "oscilens view3d layer colour",
            COLOUR_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING,
        ));
        let layer_depth_view = view(texture(
            "oscilens view3d layer depth",
            DEPTH_FORMAT,
            U::RENDER_ATTACHMENT,
        ));
        let layer_depth_value_view = view(texture(
            "oscilens view3d layer depth value",
            DEPTH_VALUE_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING,
        ));
        let layer_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("oscilens view3d layer"),
            layout: layer_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&layer_colour_view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&layer_depth_value_view),
                },
            ],
        });
        let colour_view = colour.create_view(&Default::default());
        let blit_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("oscilens view3d blit"),
            layout: blit_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(&colour_view),
            }],
        });
        Self {
            size,
            colour_view,
            colour,
            depth_view,
            layer_colour_view,
            layer_depth_view,
            layer_depth_value_view,
            layer_bind_group,
            blit_bind_group,
        }
    }

    /// The bind group layout of the copy into egui's pass: the frame's colour.
    pub fn blit_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
        device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("oscilens view3d blit layout"),
            entries: &[texture_entry(0)],
        })
    }

    /// The bind group layout of the composite pass: the layer's colour and depth.
    pub fn layer_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
        device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("oscilens view3d layer layout"),
            entries: &[texture_entry(0), texture_entry(1)],
        })
    }

    /// Reads the frame's colour back: RGBA bytes (sRGB-encoded), rows top to bottom.
    /// Blocks until the GPU is done; None when the GPU does not answer.
    pub fn read_back(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Vec<u8>> {
        let [w, h] = self.size;
        let row = (4 * w).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("oscilens view3d read back"),
            size: row as u64 * h as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            self.colour.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: None,
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        let submission = queue.submit([encoder.finish()]);
        let (sender, receiver) = channel();
        buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |r| drop(sender.send(r)));
        device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: Some(READ_BACK_TIMEOUT),
            })
            .ok()?;
        receiver.recv().ok()?.ok()?;
        let mapped = buffer.slice(..).get_mapped_range().ok()?;
        Some(
            mapped
                .chunks_exact(row as usize)
                .flat_map(|r| &r[..4 * w as usize])
                .copied()
                .collect(),
        )
    }

    /// Blocks until the GPU has finished every submitted frame (for benchmarks).
    pub fn wait(device: &wgpu::Device) {
        let _ = device.poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: Some(READ_BACK_TIMEOUT),
        });
    }
}

/// A 2-D float texture read with `textureLoad` by a fragment shader.
fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}
