//! The Tracking tab (first version): for a session whose input is each camera's
//! frames, the chosen camera's frames (zoom, pan, frame slider) with the four corner
//! clicks on frame 0 — each snapped to the centre of the marker under it — numbered in
//! click order, with Undo, and after a run the reconstructed markers reprojected into
//! the frame shown.
//! The clicks go into the session file; "Track and reconstruct" runs the session on
//! the worker (grid tracker per camera in parallel, then the reconstruction).
//! Pixel positions follow the core's convention: (0, 0) is the centre of the top-left
//! pixel.

use std::collections::HashMap;
use std::path::PathBuf;

use egui::{Color32, Pos2, Rect, Sense, Stroke, TextureHandle, Ui, Vec2};
use nalgebra::Vector2;
use oscilens_core::frames::{FrameSource, ImageFolder};
use oscilens_core::imgproc::GrayImage;
use oscilens_core::pipeline::session::{CameraFramesInput, Processed, SessionInput};
use oscilens_core::track::grid::snap_to_marker;

/// How far a click may be from the marker it means (px).
const SNAP_SEARCH_PX: f64 = 8.0;
/// Expected marker radius for snapping (px).
const SNAP_RADIUS_PX: f64 = 6.0;

/// What the tab asks the application to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackingCommand {
    /// Run the session: track, then reconstruct.
    Run,
}

/// A loaded frame of a camera.
struct LoadedFrame {
    image: GrayImage,
    texture: TextureHandle,
    /// Frames in the camera's folder.
    count: usize,
}

/// Most frames kept loaded.
const MAX_LOADED: usize = 8;

/// State of the Tracking tab.
#[derive(Default)]
pub struct TrackingPanel {
    /// The camera shown (index into the session's cameras).
    pub camera: usize,
    /// Clicks of the camera shown so far (px), at most four; complete sets are in
    /// the session.
    pub clicks: Vec<Vector2<f64>>,
    /// Where the frame was drawn last (screen rectangle of the whole image, and
    /// points per image pixel).
    pub placement: Option<(Rect, f32)>,
    /// Zoom as a power of two over the fitted view (0 = the whole frame; 6 = 64×).
    pub zoom_log2: f32,
    /// Offset of the image centre from the view centre (points).
    pub pan: Vec2,
    /// The frame shown (corner clicks are made on frame 0).
    pub frame: usize,
    frames: HashMap<(PathBuf, usize), Result<LoadedFrame, String>>,
    /// Each camera's folder, listed once.
    folders: HashMap<PathBuf, Result<ImageFolder, String>>,
}

impl TrackingPanel {
    /// The screen position of an image pixel position, where the frame was drawn.
    pub fn screen_from_pixel(&self, p: Vector2<f64>) -> Option<Pos2> {
        self.placement.map(|placement| screen_from(placement, p))
    }

    /// Draws the tab; edits the session's clicks.
    /// Draws the tab; edits the session's clicks. With a `result`, the reconstructed
    /// markers are drawn reprojected into the frame shown.
    pub fn ui(
        &mut self,
        ui: &mut Ui,
        input: &mut SessionInput,
        busy: bool,
        result: Option<&Processed>,
    ) -> Option<TrackingCommand> {
        let SessionInput::Frames { cameras, .. } = input else {
            ui.label(
                "The grid tracker needs a session with frames: `oscilens synth frames` renders \
                 a rig, and a session file names each camera's frame folder (see the README).",
            );
            return None;
        };
        if cameras.is_empty() {
            ui.label("The session names no camera frames.");
            return None;
        }
        self.camera = self.camera.min(cameras.len() - 1);
        let mut command = None;
        ui.horizontal(|ui| {
            for (k, c) in cameras.iter().enumerate() {
                if ui.selectable_label(self.camera == k, &c.camera).clicked() && self.camera != k {
                    self.camera = k;
                    self.clicks.clear();
                }
            }
            ui.separator();
            ui.label(format!("Corner clicks: {} of 4", self.clicks.len()));
            if ui
                .add_enabled(!self.clicks.is_empty(), egui::Button::new("Undo"))
                .clicked()
            {
                self.clicks.pop();
            }
            ui.separator();
            ui.label(format!("zoom {:.1}×", self.zoom_log2.exp2()));
            if ui.button("Fit").clicked() {
                self.zoom_log2 = 0.0;
                self.pan = Vec2::ZERO;
            }
            ui.separator();
            if ui
                .add_enabled(!busy, egui::Button::new("Track and reconstruct"))
                .clicked()
            {
                command = Some(TrackingCommand::Run);
            }
        });
        ui.label(
            "Click the markers 0, cols-1, rows*cols-1 and (rows-1)*cols in this order; each click \
             snaps to the marker centre. Wheel: zoom, drag: pan.",
        );
        let cam = &mut cameras[self.camera];
        if self.frames.len() > MAX_LOADED {
            self.frames.clear();
        }
        let count =
            load_frame(&mut self.frames, &mut self.folders, ui, cam, 0).map_or(1, |f| f.count);
        self.frame = self.frame.min(count - 1);
        let reprojected = result.and_then(|r| reprojected_markers(r, &cam.camera, self.frame));
        ui.horizontal(|ui| {
            ui.add(
                egui::Slider::new(&mut self.frame, 0..=count - 1).text(format!("frame of {count}")),
            );
            if self.frame != 0 {
                ui.label("(corner clicks are made on frame 0)");
            }
            if let Some(r) = &reprojected {
                ui.label(format!("reprojected markers: {}", r.len()));
            }
        });
        let shown_frame = self.frame;
        let Some(frame) = load_frame(&mut self.frames, &mut self.folders, ui, cam, shown_frame)
        else {
            return command;
        };
        let (w, h) = (frame.image.width() as f32, frame.image.height() as f32);
        let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
        let view = response.rect;
        let fit = (view.width() / w).min(view.height() / h).max(0.01);
        // Zoom about the pointer with the wheel, pan by dragging.
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0
                && let Some(pointer) = response.hover_pos()
            {
                let old = fit * self.zoom_log2.exp2();
                self.zoom_log2 = (self.zoom_log2 + scroll * 0.005).clamp(0.0, 6.0);
                let new = fit * self.zoom_log2.exp2();
                let from_centre = pointer - (view.center() + self.pan);
                self.pan += from_centre - from_centre * (new / old);
            }
        }
        if response.dragged_by(egui::PointerButton::Primary) {
            self.pan += response.drag_delta();
        }
        let scale = fit * self.zoom_log2.exp2();
        let rect = Rect::from_center_size(view.center() + self.pan, Vec2::new(w, h) * scale);
        let painter = painter.with_clip_rect(view);
        painter.image(
            frame.texture.id(),
            rect,
            Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
            Color32::WHITE,
        );
        let placement = (rect, scale);
        self.placement = Some(placement);
        if response.clicked()
            && shown_frame == 0
            && let Some(pos) = response.interact_pointer_pos()
        {
            let p = pixel_from(placement, pos);
            let snapped =
                snap_to_marker(&frame.image.view(), p, SNAP_SEARCH_PX, SNAP_RADIUS_PX).unwrap_or(p);
            if self.clicks.len() == 4 {
                self.clicks.clear();
            }
            self.clicks.push(snapped);
            if self.clicks.len() == 4 {
                cam.corners_px = std::array::from_fn(|i| [self.clicks[i].x, self.clicks[i].y]);
            }
        }
        let shown: Vec<Vector2<f64>> = if self.clicks.is_empty() {
            cam.corners_px
                .iter()
                .map(|[u, v]| Vector2::new(*u, *v))
                .collect()
        } else {
            self.clicks.clone()
        };
        let accent = ui.visuals().selection.stroke.color;
        for p in reprojected.iter().flatten() {
            let s = screen_from(placement, *p);
            let c = Color32::from_rgb(255, 140, 40);
            painter.line_segment(
                [s - Vec2::new(4.0, 0.0), s + Vec2::new(4.0, 0.0)],
                Stroke::new(1.5, c),
            );
            painter.line_segment(
                [s - Vec2::new(0.0, 4.0), s + Vec2::new(0.0, 4.0)],
                Stroke::new(1.5, c),
            );
        }
        for (i, p) in shown.iter().enumerate() {
            {
                let s = screen_from(placement, *p);
                painter.circle_stroke(s, 8.0, Stroke::new(2.0, accent));
                painter.text(
                    s + Vec2::new(10.0, -10.0),
                    egui::Align2::LEFT_BOTTOM,
                    format!("{}", i + 1),
                    egui::FontId::proportional(14.0),
                    accent,
                );
            }
        }
        command
    }
}

/// The screen position of an image pixel position in a frame drawn at `placement`.
fn screen_from((rect, scale): (Rect, f32), p: Vector2<f64>) -> Pos2 {
    rect.min + Vec2::new((p.x as f32 + 0.5) * scale, (p.y as f32 + 0.5) * scale)
}

/// The image pixel position under a screen position.
fn pixel_from((rect, scale): (Rect, f32), s: Pos2) -> Vector2<f64> {
    let d = (s - rect.min) / scale;
    Vector2::new(d.x as f64 - 0.5, d.y as f64 - 0.5)
}

/// Pixel positions of the reconstructed markers of `frame` seen by `camera` (its
/// estimated pose and the rig's intrinsics); None when the result lacks that camera.
fn reprojected_markers(
    result: &Processed,
    camera: &str,
    frame: usize,
) -> Option<Vec<Vector2<f64>>> {
    let k = result.rig.camera_index(camera)?;
    let cam = oscilens_core::camera::Camera {
        intrinsics: result.rig.cameras[k].intrinsics(),
        pose: *result.reconstruction.poses.get(k)?,
    };
    let t = &result.reconstruction.trajectories;
    (frame < t.frames()).then(|| {
        (0..t.markers)
            .filter_map(|j| t.get(frame, j).and_then(|p| cam.project(&p).ok()))
            .collect()
    })
}

/// Frame `index` of a camera, loaded and uploaded once; errors are shown.
fn load_frame<'a>(
    frames: &'a mut HashMap<(PathBuf, usize), Result<LoadedFrame, String>>,
    folders: &mut HashMap<PathBuf, Result<ImageFolder, String>>,
    ui: &mut Ui,
    cam: &CameraFramesInput,
    index: usize,
) -> Option<&'a LoadedFrame> {
    let ctx = ui.ctx().clone();
    let entry = frames
        .entry((cam.frames.clone(), index))
        .or_insert_with(|| {
            let folder = folders
                .entry(cam.frames.clone())
                .or_insert_with(|| ImageFolder::open(&cam.frames).map_err(|e| e.to_string()))
                .as_mut()
                .map_err(|e| e.clone())?;
            let image = folder.read(index).map_err(|e| e.to_string())?;
            let max = image.data().iter().cloned().fold(1.0f32, f32::max);
            let grey: Vec<u8> = image
                .data()
                .iter()
                .map(|v| (v / max * 255.0).round().clamp(0.0, 255.0) as u8)
                .collect();
            let colour = egui::ColorImage::from_gray([image.width(), image.height()], &grey);
            let texture = ctx.load_texture(
                format!("frame {index} of {}", cam.frames.display()),
                colour,
                egui::TextureOptions::NEAREST,
            );
            Ok(LoadedFrame {
                image,
                texture,
                count: folder.frames(),
            })
        });
    match entry {
        Ok(f) => Some(f),
        Err(e) => {
            ui.colored_label(ui.visuals().error_fg_color, format!("{}: {e}", cam.camera));
            None
        }
    }
}
