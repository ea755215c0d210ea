//! The 3-D view's wgpu pipeline. egui's render pass has no depth buffer, so the view
//! renders into its own offscreen colour texture with a depth attachment; a paint
//! callback then copies that texture into egui's render pass at the view's place (an
//! opaque copy: in a software rasteriser an egui image, which blends, costs several
//! times more per pixel).
//!
//! The trajectories (one vertex per marker and frame: 300,000 for 30 markers × 10,000
//! frames) are uploaded once per scene and drawn into a cached layer (colour and
//! depth) that is redrawn only when the camera, the magnification or the size change.
//! Each frame copies the layer in with its depth, then draws the overlay lines and the
//! markers at the time cursor, so playing and scrubbing cost little. While the camera
//! moves the layer is drawn from one block of frames in every k (at most
//! [`COARSE_VERTICES`] vertices); once it has rested for [`SETTLE`], from every frame. A
//! software rasteriser (llvmpipe) spends about 0.1 µs per segment plus the cost of each
//! line pixel, too much for 300,000 segments in every frame of an orbit. World frame:
//! the nominal grid's, mm.

mod buffers;
pub mod geometry;
mod target;

use std::time::{Duration, Instant};

use eframe::egui_wgpu::{self, RenderState};
use eframe::wgpu;
use egui::Color32;

use super::orbit::OrbitCamera;
use super::scene::Scene;
use buffers::{Indices, write_growing};
use geometry::{LineVertex, MarkerInstance};
use target::{COLOUR_FORMAT, DEPTH_FORMAT, DEPTH_VALUE_FORMAT, Target};

/// Most trajectory vertices drawn per frame while the camera moves.
pub const COARSE_VERTICES: usize = 60_000;

/// What one frame of the view shows.
#[derive(Debug, Clone)]
pub struct ViewParams<'a> {
    /// The virtual camera and the screen rectangle (points).
    pub camera: &'a OrbitCamera,
    /// Physical pixels per point.
    pub pixels_per_point: f32,
    /// Displacement magnification.
    pub magnification: f64,
    /// Frame at the time cursor.
    pub frame: usize,
    /// Selected markers (drawn with a ring).
    pub selected: &'a [usize],
    /// Draw the trajectories.
    pub show_trajectories: bool,
    /// Background.
    pub background: Color32,
    /// Colour of the camera frusta and the grid lines.
    pub line_colour: Color32,
    /// Colour of the markers' outlines.
    pub outline_colour: Color32,
    /// Colour of a selected marker's ring.
    pub ring_colour: Color32,
}

/// What a call of [`Renderer3d::render`] drew.
pub struct Rendered {
    /// Copies the frame into egui's render pass: add it to the painter at the view's
    /// rectangle.
    pub callback: egui::PaintCallback,
    /// The trajectories are drawn from one block of frames in every k (the camera
    /// moved): render again after this long to draw every frame, if it rests.
    pub refine_in: Option<Duration>,
}

/// How long the camera must rest before the trajectories are drawn from every frame
/// again (a drag pauses for a frame or two between mouse events).
pub const SETTLE: Duration = Duration::from_millis(250);

/// Uniforms, laid out as `Uniforms` in shader.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Uniforms {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    ring: [f32; 4],
    outline: [f32; 4],
    viewport_px: [f32; 2],
    magnification: f32,
    focal_pt: f32,
    pixels_per_point: f32,
    _pad: [f32; 3],
}

/// Everything the trajectory layer depends on.
#[derive(Debug, Clone, PartialEq)]
struct LayerKey {
    scene: u64,
    size: [u32; 2],
    view_proj: [[f32; 4]; 4],
    magnification: f32,
    background: Color32,
    show_trajectories: bool,
}

/// The trajectories on the GPU: all frames, and one block in every k for a moving
/// camera.
#[derive(Default)]
struct Trajectories {
    scene: Option<u64>,
    vertices: Option<wgpu::Buffer>,
    all: Indices,
    coarse: Indices,
    stride: usize,
}

/// The GPU side of the 3-D view: pipelines, buffers and the offscreen target.
pub struct Renderer3d {
    render_state: RenderState,
    layer_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    marker_pipeline: wgpu::RenderPipeline,
    composite_pipeline: wgpu::RenderPipeline,
    layer_layout: wgpu::BindGroupLayout,
    uniforms: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    trajectories: Trajectories,
    overlay_vertices: Option<wgpu::Buffer>,
    overlay: Indices,
    markers: Option<wgpu::Buffer>,
    marker_count: u32,
    target: Option<Target>,
    blit_pipeline: wgpu::RenderPipeline,
    blit_layout: wgpu::BindGroupLayout,
    /// The layer drawn last, whether from every frame, and when its key last changed.
    layer: Option<(LayerKey, bool, Instant)>,
    /// Draw one block of frames in every k while the camera moves (default). Off, every
    /// frame of an orbit redraws all trajectory vertices.
    pub coarse_while_moving: bool,
}

/// One pipeline of the view.
struct PipelineSpec<'a> {
    label: &'a str,
    vertex: &'a str,
    fragment: &'a str,
    topology: wgpu::PrimitiveTopology,
    buffer: Option<wgpu::VertexBufferLayout<'a>>,
    blend: Option<wgpu::BlendState>,
    depth_compare: wgpu::CompareFunction,
    /// Also writes the depth packed into a second colour target (the trajectory layer).
    depth_value: bool,
    /// Reads the trajectory layer (bind group 1).
    composite: bool,
}

impl Renderer3d {
    /// Builds the pipelines on the device egui renders with.
    pub fn new(render_state: &RenderState) -> Self {
        let device = &render_state.device;
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("oscilens view3d shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("oscilens view3d uniforms"),
            size: size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("oscilens view3d uniforms layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("oscilens view3d uniforms"),
            layout: &uniform_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniforms.as_entire_binding(),
            }],
        });
        let layer_layout = Target::layer_layout(device);
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("oscilens view3d layout"),
            bind_group_layouts: &[Some(&uniform_layout)],
            immediate_size: 0,
        });
        let composite_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("oscilens view3d composite layout"),
            bind_group_layouts: &[Some(&uniform_layout), Some(&layer_layout)],
            immediate_size: 0,
        });
        let pipeline = |spec: PipelineSpec| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(spec.label),
                layout: Some(if spec.composite {
                    &composite_layout
                } else {
                    &layout
                }),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(spec.vertex),
                    compilation_options: Default::default(),
                    buffers: &[spec.buffer],
                },
                primitive: wgpu::PrimitiveState {
                    topology: spec.topology,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(spec.depth_compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(spec.fragment),
                    compilation_options: Default::default(),
                    targets: &[
                        Some(wgpu::ColorTargetState {
                            format: COLOUR_FORMAT,
                            blend: spec.blend,
                            write_mask: wgpu::ColorWrites::ALL,
                        }),
                        spec.depth_value.then_some(wgpu::ColorTargetState {
                            format: DEPTH_VALUE_FORMAT,
                            blend: None,
                            write_mask: wgpu::ColorWrites::ALL,
                        }),
                    ][..if spec.depth_value { 2 } else { 1 }],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let line_attributes =
            wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Unorm8x4];
        let line_buffer = wgpu::VertexBufferLayout {
            array_stride: size_of::<LineVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &line_attributes,
        };
        let lines = |label, fragment| PipelineSpec {
            label,
            vertex: "vs_line",
            fragment,
            topology: wgpu::PrimitiveTopology::LineList,
            buffer: Some(line_buffer.clone()),
            blend: None,
            depth_compare: wgpu::CompareFunction::LessEqual,
            depth_value: fragment == "fs_line_layer",
            composite: false,
        };
        let layer_pipeline = pipeline(lines("oscilens view3d trajectory layer", "fs_line_layer"));
        let line_pipeline = pipeline(lines("oscilens view3d lines", "fs_line"));
        let marker_pipeline = pipeline(PipelineSpec {
            label: "oscilens view3d markers",
            vertex: "vs_marker",
            fragment: "fs_marker",
            topology: wgpu::PrimitiveTopology::TriangleList,
            buffer: Some(wgpu::VertexBufferLayout {
                array_stride: size_of::<MarkerInstance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &wgpu::vertex_attr_array![
                    0 => Float32x3, 1 => Float32x3, 2 => Unorm8x4, 3 => Float32x2
                ],
            }),
            blend: Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
            depth_compare: wgpu::CompareFunction::LessEqual,
            depth_value: false,
            composite: false,
        });
        let composite_pipeline = pipeline(PipelineSpec {
            label: "oscilens view3d composite",
            vertex: "vs_composite",
            fragment: "fs_composite",
            topology: wgpu::PrimitiveTopology::TriangleList,
            buffer: None,
            blend: None,
            depth_compare: wgpu::CompareFunction::Always,
            depth_value: false,
            composite: true,
        });
        let (blit_pipeline, blit_layout) = blit_pipeline(render_state);
        Self {
            render_state: render_state.clone(),
            layer_pipeline,
            line_pipeline,
            marker_pipeline,
            composite_pipeline,
            layer_layout,
            uniforms,
            bind_group,
            trajectories: Trajectories::default(),
            overlay_vertices: None,
            overlay: Indices::default(),
            markers: None,
            marker_count: 0,
            target: None,
            blit_pipeline,
            blit_layout,
            layer: None,
            coarse_while_moving: true,
        }
    }

    /// Renders one frame of the view into the offscreen texture and returns the paint
    /// callback that shows it. The work is submitted to the queue before egui's own, so
    /// the image is complete when egui copies it.
    pub fn render(&mut self, scene: &Scene, view: &ViewParams) -> Rendered {
        let rs = self.render_state.clone();
        let (device, queue) = (&rs.device, &rs.queue);
        let rect = view.camera.rect;
        let size = [
            ((rect.width() * view.pixels_per_point).round() as u32).clamp(1, 8192),
            ((rect.height() * view.pixels_per_point).round() as u32).clamp(1, 8192),
        ];
        self.ensure_target(size);
        self.upload_trajectories(scene);
        let overlay = geometry::overlay_lines(scene, view.frame, view.line_colour);
        write_growing(
            device,
            queue,
            &mut self.overlay_vertices,
            bytemuck::cast_slice(&overlay.vertices),
            wgpu::BufferUsages::VERTEX,
        );
        self.overlay.write(device, queue, &overlay.indices);
        let markers = geometry::markers(scene, view.frame, view.selected);
        write_growing(
            device,
            queue,
            &mut self.markers,
            bytemuck::cast_slice(&markers),
            wgpu::BufferUsages::VERTEX,
        );
        self.marker_count = markers.len() as u32;

        let (near_mm, far_mm) = depth_range(scene, view);
        let view_proj: [[f32; 4]; 4] = view.camera.view_proj(near_mm, far_mm).into();
        let uniforms = Uniforms {
            view_proj,
            eye: view.camera.eye.cast::<f32>().push(1.0).into(),
            ring: gamma_rgba(view.ring_colour),
            outline: gamma_rgba(view.outline_colour),
            viewport_px: [size[0] as f32, size[1] as f32],
            magnification: view.magnification as f32,
            focal_pt: view.camera.focal_pt as f32,
            pixels_per_point: view.pixels_per_point,
            _pad: [0.0; 3],
        };
        queue.write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&uniforms));

        let key = LayerKey {
            scene: scene.id,
            size,
            view_proj,
            magnification: uniforms.magnification,
            background: view.background,
            show_trajectories: view.show_trajectories,
        };
        // Every frame once a coarse layer's camera has rested for SETTLE, or when the
        // camera cannot move faster than it draws; one block in every k while it moves.
        let now = Instant::now();
        let redraw = match &self.layer {
            Some((k, all, changed)) if *k == key => {
                (!all && now.duration_since(*changed) >= SETTLE).then_some(true)
            }
            _ => Some(!self.coarse_while_moving || self.trajectories.stride <= 1),
        };

        let target = self.target.as_ref().expect("ensured above");
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("oscilens view3d"),
        });
        if let Some(all) = redraw {
            let mut pass = begin_pass(
                &mut encoder,
                &target.layer_colour_view,
                Some(&target.layer_depth_value_view),
                &target.layer_depth_view,
                view.background,
            );
            if view.show_trajectories {
                pass.set_bind_group(0, &self.bind_group, &[]);
                pass.set_pipeline(&self.layer_pipeline);
                let indices = if all {
                    &self.trajectories.all
                } else {
                    &self.trajectories.coarse
                };
                indices.draw(&mut pass, &self.trajectories.vertices);
            }
            drop(pass);
            let changed = match &self.layer {
                Some((k, _, changed)) if *k == key => *changed,
                _ => now,
            };
            self.layer = Some((key, all, changed));
        }
        {
            let mut pass = begin_pass(
                &mut encoder,
                &target.colour_view,
                None,
                &target.depth_view,
                view.background,
            );
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_bind_group(1, &target.layer_bind_group, &[]);
            pass.set_pipeline(&self.composite_pipeline);
            pass.draw(0..3, 0..1);
            pass.set_pipeline(&self.line_pipeline);
            self.overlay.draw(&mut pass, &self.overlay_vertices);
            if let Some(markers) = &self.markers
                && self.marker_count > 0
            {
                pass.set_pipeline(&self.marker_pipeline);
                pass.set_vertex_buffer(0, markers.slice(..));
                pass.draw(0..6, 0..self.marker_count);
            }
        }
        queue.submit([encoder.finish()]);
        Rendered {
            callback: egui_wgpu::Callback::new_paint_callback(
                rect,
                Blit {
                    pipeline: self.blit_pipeline.clone(),
                    bind_group: target.blit_bind_group.clone(),
                },
            ),
            refine_in: match &self.layer {
                Some((_, false, changed)) => {
                    Some(SETTLE.saturating_sub(now.duration_since(*changed)))
                }
                _ => None,
            },
        }
    }

    /// Uploads the trajectories of a scene not uploaded yet.
    fn upload_trajectories(&mut self, scene: &Scene) {
        if self.trajectories.scene == Some(scene.id) {
            return;
        }
        let (device, queue) = (&self.render_state.device, &self.render_state.queue);
        let geometry = geometry::trajectory_geometry(scene, COARSE_VERTICES);
        let t = &mut self.trajectories;
        write_growing(
            device,
            queue,
            &mut t.vertices,
            bytemuck::cast_slice(&geometry.vertices),
            wgpu::BufferUsages::VERTEX,
        );
        t.all.write(device, queue, &geometry.all);
        t.coarse.write(device, queue, &geometry.coarse);
        t.stride = geometry.stride;
        t.scene = Some(scene.id);
        self.layer = None;
    }

    /// Creates the target for `size` (pixels) when it changed.
    fn ensure_target(&mut self, size: [u32; 2]) {
        if self.target.as_ref().map(|t| t.size) != Some(size) {
            self.target = Some(Target::new(
                &self.render_state.device,
                size,
                &self.layer_layout,
                &self.blit_layout,
            ));
            self.layer = None;
        }
    }

    /// Reads the last rendered frame back: width, height and RGBA bytes (sRGB-encoded),
    /// rows top to bottom. Blocks until the GPU is done; None before the first frame.
    pub fn read_back(&self) -> Option<(u32, u32, Vec<u8>)> {
        let target = self.target.as_ref()?;
        let pixels = target.read_back(&self.render_state.device, &self.render_state.queue)?;
        Some((target.size[0], target.size[1], pixels))
    }

    /// Blocks until the GPU has finished every submitted frame (for benchmarks).
    pub fn wait(&self) {
        Target::wait(&self.render_state.device);
    }
}

/// Copies the finished frame into egui's render pass.
struct Blit {
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
}

impl egui_wgpu::CallbackTrait for Blit {
    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        _resources: &egui_wgpu::CallbackResources,
    ) {
        render_pass.set_pipeline(&self.pipeline);
        render_pass.set_bind_group(0, &self.bind_group, &[]);
        render_pass.draw(0..3, 0..1);
    }
}

/// The pipeline of [`Blit`], for egui's render pass (its target format, one sample,
/// no depth: eframe's defaults and egui_kittest's) and its bind group layout.
fn blit_pipeline(render_state: &RenderState) -> (wgpu::RenderPipeline, wgpu::BindGroupLayout) {
    let device = &render_state.device;
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("oscilens view3d blit shader"),
        source: wgpu::ShaderSource::Wgsl(include_str!("blit.wgsl").into()),
    });
    let layout = Target::blit_layout(device);
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("oscilens view3d blit layout"),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("oscilens view3d blit"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs_blit"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &shader,
            entry_point: Some("fs_blit"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: render_state.target_format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });
    (pipeline, layout)
}

/// A render pass into `colour` (cleared to the background), `depth_value` (the depth
/// packed into a colour, cleared to the far plane) and `depth` (cleared to the far plane).
fn begin_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    colour: &'e wgpu::TextureView,
    depth_value: Option<&'e wgpu::TextureView>,
    depth: &'e wgpu::TextureView,
    background: Color32,
) -> wgpu::RenderPass<'e> {
    let [r, g, b, _] = gamma_rgba(background).map(f64::from);
    let attachment = |view, clear| {
        Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(clear),
                store: wgpu::StoreOp::Store,
            },
        })
    };
    // The far plane, depth 1, packed as the shader packs it.
    let far = wgpu::Color {
        r: 1.0,
        g: 1.0,
        b: 1.0,
        a: 1.0,
    };
    let colour_attachments = [
        attachment(colour, wgpu::Color { r, g, b, a: 1.0 }),
        depth_value.and_then(|v| attachment(v, far)),
    ];
    let count = if depth_value.is_some() { 2 } else { 1 };
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("oscilens view3d"),
        color_attachments: &colour_attachments[..count],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: depth,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(1.0),
                store: wgpu::StoreOp::Store,
            }),
            stencil_ops: None,
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// Near and far planes (mm) that hold the scene, the magnified motion and the frusta.
fn depth_range(scene: &Scene, view: &ViewParams) -> (f64, f64) {
    let reach = scene.radius_mm()
        + scene.max_amplitude_mm() * view.magnification
        + geometry::FRUSTUM_MM
        + geometry::AXIS_MM;
    let distance = (view.camera.eye - scene.centre()).norm();
    let near = ((distance - reach) * 0.5).max(1.0);
    (near, distance + 2.0 * reach + 100.0)
}

/// The sRGB-encoded components of a colour, 0–1 (premultiplied alpha as egui stores it).
fn gamma_rgba(c: Color32) -> [f32; 4] {
    c.to_array().map(|v| v as f32 / 255.0)
}

#[cfg(test)]
mod tests;
