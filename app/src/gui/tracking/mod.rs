//! The Tracking tab: for a session whose input is each camera's frames, the chosen
//! camera's frames (zoom to 64×, pan, frame slider) where the user
//! - clicks the four corner markers on frame 0 — each snapped to the centre of the
//!   marker under it, numbered in click order, with a magnifier and Undo — or
//! - picks natural keypoints on frame 0 (and, once another camera has keypoints and
//!   the rig is calibrated, has them proposed along the epipolar lines).
//!
//! The clicks go into the session file. "Track and reconstruct" runs the grid tracker
//! on every camera and the reconstruction on the worker; "Track keypoints" the
//! keypoint tracker. After a run the frame shows the reconstructed markers
//! reprojected, the tracks with their motion amplified, and a side table the track
//! quality per camera and per marker; the Rectified view shows a frame as the grid
//! tracker sees it.
//! Pixel positions follow the core's convention: (0, 0) is the centre of the top-left
//! pixel.

pub(super) mod frames;
mod overlay;
mod quality;
mod rectified;

use std::path::PathBuf;

use egui::{Color32, Pos2, Rect, Sense, Stroke, Ui, Vec2};
use nalgebra::Vector2;
use oscilens_core::pipeline::session::points::CameraPoints;
use oscilens_core::pipeline::session::run::Processed;
use oscilens_core::pipeline::session::{CameraFramesInput, SessionInput};
use oscilens_core::rig::Rig;
use oscilens_core::track::epipolar::{EpipolarOptions, match_along_epipolar};
use oscilens_core::track::grid::snap_to_marker;
use oscilens_core::track::stereo_match::{StereoMatchOptions, match_in_second_view};

use frames::FrameCache;
pub(crate) use frames::grey_texture;
use overlay::{Placement, cross, pixel_from, screen_from};
use rectified::RectifiedView;

/// How far a click may be from the marker it means (px).
const SNAP_SEARCH_PX: f64 = 8.0;
/// Expected marker radius for snapping (px).
const SNAP_RADIUS_PX: f64 = 6.0;
/// Half-width of the magnifier's window (image px).
const MAGNIFIER_HALF_PX: f32 = 10.0;
/// Side of the magnifier (points).
const MAGNIFIER_SIDE: f32 = 168.0;
/// Width of the quality column (points).
const TABLE_WIDTH: f32 = 270.0;
/// Keypoints and their tracks.
const KEYPOINT_COLOUR: Color32 = Color32::from_rgb(255, 210, 60);

/// What the tab asks the application to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackingCommand {
    /// Run the session: track, then reconstruct.
    Run,
    /// Track the picked keypoints.
    TrackPoints,
}

/// What a click on frame 0 places.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pick {
    /// The four corner markers of the grid.
    #[default]
    Corners,
    /// Natural keypoints.
    Keypoints,
}

/// What the view shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Show {
    /// The camera's frame.
    #[default]
    Frame,
    /// The frame rectified onto the grid plane, with the tracker's detections.
    Rectified,
}

/// State of the Tracking tab.
pub struct TrackingPanel {
    /// The camera shown (index into the session's cameras).
    pub camera: usize,
    /// What clicks place.
    pub pick: Pick,
    /// What the view shows.
    pub show: Show,
    /// Corner clicks of the camera shown so far (px), at most four; complete sets are
    /// in the session.
    pub clicks: Vec<Vector2<f64>>,
    /// Where the frame was drawn last.
    pub placement: Option<Placement>,
    /// Zoom as a power of two over the fitted view (0 = the whole frame; 6 = 64×).
    pub zoom_log2: f32,
    /// Offset of the image centre from the view centre (points).
    pub pan: Vec2,
    /// The frame shown (clicks are made on frame 0).
    pub frame: usize,
    /// Draw the tracks over the frame.
    pub show_tracks: bool,
    /// Factor on the tracks' motion about their mean position.
    pub amplification: f64,
    /// Keypoint tracks from the last "Track keypoints".
    pub point_tracks: Vec<CameraPoints>,
    /// What the last epipolar proposal said.
    pub proposal_note: Option<String>,
    /// The image position the magnifier showed last frame (px), None when hidden.
    pub magnified: Option<Vector2<f64>>,
    /// The magnifier's full-resolution crop, kept alive while drawn.
    magnifier_crop: Option<egui::TextureHandle>,
    /// A platform session's pair shown: 0 the REF pair, 1 the ROI pair.
    pub platform_pair: usize,
    frames: FrameCache,
    rectified: RectifiedView,
    rig: Option<(PathBuf, Result<Rig, String>)>,
}

impl Default for TrackingPanel {
    fn default() -> Self {
        Self {
            camera: 0,
            pick: Pick::Corners,
            show: Show::Frame,
            clicks: Vec::new(),
            placement: None,
            zoom_log2: 0.0,
            pan: Vec2::ZERO,
            frame: 0,
            show_tracks: true,
            amplification: 20.0,
            point_tracks: Vec::new(),
            proposal_note: None,
            magnified: None,
            magnifier_crop: None,
            platform_pair: 0,
            frames: FrameCache::default(),
            rectified: RectifiedView::default(),
            rig: None,
        }
    }
}

impl TrackingPanel {
    /// The screen position of an image pixel position, where the frame was drawn.
    pub fn screen_from_pixel(&self, p: Vector2<f64>) -> Option<Pos2> {
        self.placement.map(|placement| screen_from(placement, p))
    }

    /// Draws the tab; edits the session's clicks. With a `result`, the reconstructed
    /// markers are drawn reprojected into the frame shown, with the tracks and their
    /// quality.
    pub fn ui(
        &mut self,
        ui: &mut Ui,
        input: &mut SessionInput,
        busy: bool,
        result: Option<&Processed>,
    ) -> Option<TrackingCommand> {
        match input {
            SessionInput::Frames { rig, cameras } | SessionInput::Keypoints { rig, cameras } => {
                let rig = rig.clone();
                self.cameras_ui(ui, &rig, cameras, busy, result)
            }
            SessionInput::Events {
                rig,
                cameras,
                tracker,
            } => {
                // The clicks are made on each recording's first frame made from events.
                self.frames.set_event_frames(tracker.preview_frames());
                let rig = rig.clone();
                let mut proxy: Vec<CameraFramesInput> = cameras
                    .iter()
                    .map(|c| CameraFramesInput {
                        camera: c.camera.clone(),
                        frames: c.recording.clone(),
                        corners_px: c.corners_px,
                        points_px: Vec::new(),
                    })
                    .collect();
                let command = self.cameras_ui(ui, &rig, &mut proxy, busy, result);
                for (c, p) in cameras.iter_mut().zip(proxy) {
                    c.corners_px = p.corners_px;
                }
                command
            }
            SessionInput::Platform(p) => {
                let before = self.platform_pair;
                ui.horizontal_wrapped(|ui| {
                    ui.selectable_value(
                        &mut self.platform_pair,
                        0,
                        "REF pair: the stationary reference points",
                    );
                    ui.selectable_value(
                        &mut self.platform_pair,
                        1,
                        "ROI pair: the structure's points",
                    );
                });
                if self.platform_pair != before {
                    self.camera = 0;
                    self.clicks.clear();
                }
                let pair = if self.platform_pair == 0 {
                    &mut p.reference
                } else {
                    &mut p.roi
                };
                let rig = pair.rig.clone();
                // The result's rig is the ROI pair's: its overlay only there.
                let result = result.filter(|_| self.platform_pair == 1);
                self.cameras_ui(ui, &rig, &mut pair.cameras, busy, result)
            }
            SessionInput::Resection(r) => {
                let rig = r.rig.clone();
                self.cameras_ui(ui, &rig, std::slice::from_mut(&mut r.camera), busy, result)
            }
            _ => {
                ui.label(
                    "The grid tracker needs a session with frames: File > New measurement… \
                     makes one from the recordings, or a session file names each camera's \
                     frames (see the README).",
                );
                None
            }
        }
    }

    fn cameras_ui(
        &mut self,
        ui: &mut Ui,
        rig: &std::path::Path,
        cameras: &mut [CameraFramesInput],
        busy: bool,
        result: Option<&Processed>,
    ) -> Option<TrackingCommand> {
        if cameras.is_empty() {
            ui.label("The session names no camera frames.");
            return None;
        }
        if self.rig.as_ref().is_none_or(|(p, _)| p != rig) {
            self.rig = Some((rig.to_path_buf(), Rig::read(rig).map_err(|e| e.to_string())));
        }
        self.camera = self.camera.min(cameras.len() - 1);
        let command = self.toolbar(ui, cameras, busy, result);
        let ctx = ui.ctx().clone();
        let count = match self.frames.get(&ctx, &cameras[self.camera].frames, 0) {
            Ok(f) => f.count,
            Err(e) => {
                let text = format!("{}: {e}", cameras[self.camera].camera);
                ui.colored_label(ui.visuals().error_fg_color, text);
                return command;
            }
        };
        self.frame = self.frame.min(count - 1);
        let cam = &mut cameras[self.camera];
        let reprojected =
            result.and_then(|r| overlay::reprojected_markers(r, &cam.camera, self.frame));
        ui.horizontal_wrapped(|ui| {
            ui.add(
                egui::Slider::new(&mut self.frame, 0..=count - 1).text(format!("frame of {count}")),
            );
            if self.frame != 0 {
                ui.label("(clicks are made on frame 0)");
            }
            if let Some(r) = &reprojected {
                ui.label(format!("reprojected markers: {}", r.len()));
            }
        });
        let tracking = result.and_then(|r| r.tracking.as_ref());
        let has_table = tracking.is_some() || !self.point_tracks.is_empty();
        let full = ui.available_size();
        let view_size = Vec2::new(
            if has_table {
                (full.x - TABLE_WIDTH).max(100.0)
            } else {
                full.x
            },
            full.y,
        );
        ui.horizontal_top(|ui| {
            ui.allocate_ui_with_layout(view_size, egui::Layout::top_down(egui::Align::Min), |ui| {
                ui.set_min_size(view_size);
                match self.show {
                    Show::Frame => self.frame_view(ui, cam, result, reprojected.as_deref()),
                    Show::Rectified => self.rectified_view(ui, cam),
                }
            });
            if has_table {
                ui.vertical(|ui| {
                    if let Some(t) = tracking {
                        quality::camera_table(ui, &t.quality);
                    }
                    quality::point_table(ui, &self.point_tracks, &cam.camera);
                    if let Some(t) = tracking {
                        quality::marker_table(ui, &t.quality, &cam.camera);
                    }
                });
            }
        });
        command
    }

    /// The rows of buttons above the view.
    fn toolbar(
        &mut self,
        ui: &mut Ui,
        cameras: &mut [CameraFramesInput],
        busy: bool,
        result: Option<&Processed>,
    ) -> Option<TrackingCommand> {
        let mut command = None;
        ui.horizontal_wrapped(|ui| {
            for (k, c) in cameras.iter().enumerate() {
                if ui.selectable_label(self.camera == k, &c.camera).clicked() && self.camera != k {
                    self.camera = k;
                    self.clicks.clear();
                    self.proposal_note = None;
                }
            }
            ui.separator();
            ui.selectable_value(&mut self.pick, Pick::Corners, "Corners");
            ui.selectable_value(&mut self.pick, Pick::Keypoints, "Keypoints");
            ui.separator();
            let cam = &mut cameras[self.camera];
            match self.pick {
                Pick::Corners => {
                    ui.label(format!("Corner clicks: {} of 4", self.clicks.len()));
                    if ui
                        .add_enabled(!self.clicks.is_empty(), egui::Button::new("Undo"))
                        .clicked()
                    {
                        self.clicks.pop();
                    }
                }
                Pick::Keypoints => {
                    ui.label(format!("Keypoints: {}", cam.points_px.len()));
                    if ui
                        .add_enabled(!cam.points_px.is_empty(), egui::Button::new("Undo point"))
                        .clicked()
                    {
                        cam.points_px.pop();
                    }
                    if ui
                        .add_enabled(!cam.points_px.is_empty(), egui::Button::new("Clear"))
                        .clicked()
                    {
                        cam.points_px.clear();
                    }
                }
            }
            ui.separator();
            ui.selectable_value(&mut self.show, Show::Frame, "Frame");
            ui.selectable_value(&mut self.show, Show::Rectified, "Rectified");
            ui.separator();
            ui.label(format!("zoom {:.1}×", self.zoom_log2.exp2()));
            if ui.button("Fit").clicked() {
                self.zoom_log2 = 0.0;
                self.pan = Vec2::ZERO;
            }
        });
        ui.horizontal_wrapped(|ui| {
            ui.checkbox(&mut self.show_tracks, "Tracks");
            ui.add(
                egui::DragValue::new(&mut self.amplification)
                    .update_while_editing(false)
                    .range(1.0..=1000.0)
                    .speed(1.0)
                    .prefix("amplified ")
                    .suffix("×"),
            );
            ui.separator();
            if ui
                .add_enabled(!busy, egui::Button::new("Track and reconstruct"))
                .clicked()
            {
                command = Some(TrackingCommand::Run);
            }
            let any_points = cameras.iter().any(|c| !c.points_px.is_empty());
            if ui
                .add_enabled(!busy && any_points, egui::Button::new("Track keypoints"))
                .clicked()
            {
                command = Some(TrackingCommand::TrackPoints);
            }
            if self.pick == Pick::Keypoints
                && let Some(from) = cameras
                    .iter()
                    .enumerate()
                    .position(|(k, c)| k != self.camera && !c.points_px.is_empty())
            {
                let label = format!("Propose from {}", cameras[from].camera);
                if ui.button(label).clicked() {
                    self.propose(ui.ctx(), cameras, from, result);
                }
            }
            if let Some(note) = &self.proposal_note {
                ui.label(note);
            }
        });
        ui.label(match self.pick {
            Pick::Corners => corner_instruction(
                self.rig
                    .as_ref()
                    .and_then(|(_, r)| r.as_ref().ok())
                    .map(|r| &r.grid),
            ),
            Pick::Keypoints => {
                "Click textured points to track; a point in another camera is proposed along its \
                 epipolar line once the cameras are calibrated (a reconstruction of the grid, or \
                 poses in the rig file). Wheel: zoom, drag: pan."
                    .to_string()
            }
        });
        command
    }

    /// Proposes the keypoints of the camera shown from those of camera `from`, along
    /// the epipolar lines of the calibration — the cameras' poses estimated by the
    /// last reconstruction, else those of the rig file — refined by the subset fit of
    /// `track points --rig` ([`match_in_second_view`]) where it converges; all or
    /// nothing.
    fn propose(
        &mut self,
        ctx: &egui::Context,
        cameras: &mut [CameraFramesInput],
        from: usize,
        result: Option<&Processed>,
    ) {
        let rig = match self.rig.as_ref().map(|(_, r)| r) {
            Some(Ok(rig)) => rig,
            Some(Err(e)) => {
                self.proposal_note = Some(format!("rig: {e}"));
                return;
            }
            None => return,
        };
        let posed = |name: &str| {
            let estimated = result.and_then(|r| {
                let k = r.rig.camera_index(name)?;
                Some(oscilens_core::camera::Camera {
                    intrinsics: r.rig.cameras[k].intrinsics(),
                    pose: *r.reconstruction.poses.get(k)?,
                })
            });
            estimated
                .or_else(|| rig.camera_index(name).and_then(|k| rig.cameras[k].camera()))
                .ok_or_else(|| {
                    format!("{name} is not calibrated: track and reconstruct the grid first")
                })
        };
        let to = self.camera;
        let outcome = (|| -> Result<(Vec<[f64; 2]>, usize, String), String> {
            let (cam_from, cam_to) = (posed(&cameras[from].camera)?, posed(&cameras[to].camera)?);
            let first = match self.frames.get(ctx, &cameras[from].frames, 0) {
                Ok(f) => f.image.clone(),
                Err(e) => return Err(e.clone()),
            };
            let second = match self.frames.get(ctx, &cameras[to].frames, 0) {
                Ok(f) => f.image.clone(),
                Err(e) => return Err(e.clone()),
            };
            // Depths around the grid: the distance of the first camera from the rig origin.
            let depth = cam_from.pose.translation.norm().max(1.0);
            let defaults = StereoMatchOptions::default();
            let options = StereoMatchOptions {
                epipolar: EpipolarOptions {
                    depth_mm: (0.5 * depth, 2.0 * depth),
                    ..EpipolarOptions::default()
                },
                ..defaults
            };
            let picked: Vec<Vector2<f64>> = cameras[from]
                .points_px
                .iter()
                .map(|[u, v]| Vector2::new(*u, *v))
                .collect();
            // The subset match where it converges; else the patch match along the line.
            let refined = match_in_second_view(
                &first.view(),
                &cam_from,
                &picked,
                &second.view(),
                &cam_to,
                &options,
            )
            .map_err(|e| e.to_string())?;
            let mut subset_matched = 0;
            let mut why: std::collections::BTreeMap<&str, usize> = Default::default();
            let points = picked
                .iter()
                .zip(&refined)
                .enumerate()
                .map(|(k, (p, m))| {
                    if let Some(q) = m.track.pixel {
                        subset_matched += 1;
                        return Ok([q.x, q.y]);
                    }
                    *why.entry(m.track.status.name()).or_default() += 1;
                    match_along_epipolar(
                        &first.view(),
                        &cam_from,
                        *p,
                        &second.view(),
                        &cam_to,
                        options.epipolar,
                    )
                    .map(|m| [m.pixel.x, m.pixel.y])
                    .ok_or_else(|| {
                        format!(
                            "point {}: no match along the epipolar line (subset: {}; patch NCC < {})",
                            k + 1,
                            m.track.status.name(),
                            options.epipolar.min_ncc
                        )
                    })
                })
                .collect::<Result<Vec<_>, String>>()?;
            let why: Vec<String> = why.iter().map(|(s, n)| format!("{n} {s}")).collect();
            Ok((points, subset_matched, why.join(", ")))
        })();
        self.proposal_note = Some(match outcome {
            Ok((points, refined, why)) => {
                let n = points.len();
                cameras[to].points_px = points;
                let how = if refined == n {
                    String::new()
                } else {
                    format!(
                        " ({refined} by the subset fit, {} by patch NCC only: {why})",
                        n - refined
                    )
                };
                format!("{n} points proposed from {}{how}", cameras[from].camera)
            }
            Err(e) => e,
        });
    }

    fn rectified_view(&mut self, ui: &mut Ui, cam: &CameraFramesInput) {
        let Some((_, Ok(rig))) = &self.rig else {
            if let Some((path, Err(e))) = &self.rig {
                ui.colored_label(
                    ui.visuals().error_fg_color,
                    format!("{}: {e}", path.display()),
                );
            }
            return;
        };
        if cam.corners_px.iter().all(|c| *c == [0.0; 2]) {
            ui.label("Click the four corner markers first.");
            return;
        }
        let ctx = ui.ctx().clone();
        let image = match self.frames.get(&ctx, &cam.frames, self.frame) {
            Ok(f) => f.image.clone(),
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, e.clone());
                return;
            }
        };
        let grid = rig.grid.clone();
        self.rectified
            .ui(ui, &grid, &cam.frames, self.frame, &image, cam.corners_px);
    }

    /// The frame with zoom, pan, clicks, magnifier and overlays.
    fn frame_view(
        &mut self,
        ui: &mut Ui,
        cam: &mut CameraFramesInput,
        result: Option<&Processed>,
        reprojected: Option<&[Vector2<f64>]>,
    ) {
        let ctx = ui.ctx().clone();
        let shown_frame = self.frame;
        let dark_markers = matches!(&self.rig, Some((_, Ok(r))) if r.grid.dark_markers);
        let frame = match self.frames.get(&ctx, &cam.frames, shown_frame) {
            Ok(f) => f,
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, format!("{}: {e}", cam.camera));
                return;
            }
        };
        if frame.made_from_events && self.pick == Pick::Corners {
            ui.label(
                "Frame made from events: clicks are not snapped (the edges beside a marker would \
                 pull them, and a still marker does not show); zoom in and click each centre.",
            );
        }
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
        let full_uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
        painter.image(frame.texture.id(), rect, full_uv, Color32::WHITE);
        let placement = (rect, scale);
        self.placement = Some(placement);
        if response.clicked()
            && shown_frame == 0
            && let Some(pos) = response.interact_pointer_pos()
        {
            let p = pixel_from(placement, pos);
            match self.pick {
                Pick::Corners => {
                    // Frames made from events show the moving edges beside a marker
                    // (and nothing of a still one): a snap there goes astray.
                    let snapped = if frame.made_from_events {
                        p
                    } else {
                        // Dark markers are snapped on the frame turned over.
                        let turned = dark_markers.then(|| {
                            let mut t = frame.image.clone();
                            oscilens_core::frames::invert(&mut t, frame.bit_depth);
                            t
                        });
                        let image = turned.as_ref().unwrap_or(&frame.image);
                        snap_to_marker(&image.view(), p, SNAP_SEARCH_PX, SNAP_RADIUS_PX)
                            .unwrap_or(p)
                    };
                    if self.clicks.len() == 4 {
                        self.clicks.clear();
                    }
                    self.clicks.push(snapped);
                    if self.clicks.len() == 4 {
                        cam.corners_px =
                            std::array::from_fn(|i| [self.clicks[i].x, self.clicks[i].y]);
                    }
                }
                Pick::Keypoints => cam.points_px.push([p.x, p.y]),
            }
        }
        let amplification = self.amplification;
        if self.show_tracks {
            let tracks = result.and_then(|r| {
                let t = r.tracking.as_ref()?;
                let k = r.rig.camera_index(&cam.camera)?;
                Some(overlay::marker_paths(&t.tracks, k, r.rig.grid.markers()))
            });
            if let Some(paths) = tracks {
                let c = Color32::from_rgb(80, 200, 255);
                overlay::draw_amplified(&painter, placement, &paths, amplification, c);
            }
            if let Some(points) = self.point_tracks.iter().find(|c| c.camera == cam.camera) {
                let paths = overlay::point_paths(&points.tracks);
                overlay::draw_amplified(
                    &painter,
                    placement,
                    &paths,
                    amplification,
                    KEYPOINT_COLOUR,
                );
            }
        }
        let orange = Stroke::new(1.5, Color32::from_rgb(255, 140, 40));
        for p in reprojected.into_iter().flatten() {
            cross(&painter, screen_from(placement, *p), 4.0, orange);
        }
        let accent = ui.visuals().selection.stroke.color;
        let corners: Vec<Vector2<f64>> = if self.clicks.is_empty() {
            cam.corners_px
                .iter()
                .map(|[u, v]| Vector2::new(*u, *v))
                .collect()
        } else {
            self.clicks.clone()
        };
        let keypoints: Vec<Vector2<f64>> = cam
            .points_px
            .iter()
            .map(|[u, v]| Vector2::new(*u, *v))
            .collect();
        // What the clicks place now is drawn; the other kind is left out.
        let (marks, radius, colour) = match self.pick {
            Pick::Corners => (&corners, 8.0, accent),
            Pick::Keypoints => (&keypoints, 6.0, KEYPOINT_COLOUR),
        };
        for (i, p) in marks.iter().enumerate() {
            let s = screen_from(placement, *p);
            painter.circle_stroke(s, radius, Stroke::new(2.0, colour));
            painter.text(
                s + Vec2::new(radius + 2.0, -radius - 2.0),
                egui::Align2::LEFT_BOTTOM,
                format!("{}", i + 1),
                egui::FontId::proportional(14.0),
                colour,
            );
        }
        self.magnified = None;
        if shown_frame == 0
            && let Some(pointer) = response.hover_pos()
        {
            // A frame larger than a texture is shown averaged down: the inset then
            // shows the frame's own pixels around the pointer.
            let source = if frame.texture.size()[0] < frame.image.width() {
                let p = pixel_from(placement, pointer);
                let side = 2 * MAGNIFIER_HALF_PX as usize + 2;
                let x0 = (p.x as f32 + 0.5 - MAGNIFIER_HALF_PX).floor() as i64;
                let y0 = (p.y as f32 + 0.5 - MAGNIFIER_HALF_PX).floor() as i64;
                let crop = frames::crop_texture(&ctx, &frame.image, (x0, y0), side, frame.white);
                let source = Inset::Crop {
                    texture: crop.id(),
                    origin: (x0 as f32, y0 as f32),
                    side: side as f32,
                };
                self.magnifier_crop = Some(crop);
                source
            } else {
                Inset::Frame {
                    texture: frame.texture.id(),
                    size: (w, h),
                }
            };
            self.magnified = Some(magnifier(&painter, view, placement, source, pointer));
        }
    }
}

/// Where the magnifier's pixels come from.
enum Inset {
    /// The frame's texture, of the frame's size (px).
    Frame {
        texture: egui::TextureId,
        size: (f32, f32),
    },
    /// A full-resolution crop of the frame: its texture, its top-left pixel and side (px).
    Crop {
        texture: egui::TextureId,
        origin: (f32, f32),
        side: f32,
    },
}

/// An inset in the view's top-right corner: the image around the pointer, enlarged,
/// with a cross-hair on the pointer; returns the image position shown (px).
fn magnifier(
    painter: &egui::Painter,
    view: Rect,
    placement: Placement,
    source: Inset,
    pointer: Pos2,
) -> Vector2<f64> {
    let p = pixel_from(placement, pointer);
    let (x, y) = (p.x as f32 + 0.5, p.y as f32 + 0.5);
    let half = MAGNIFIER_HALF_PX;
    let ((ox, oy), (w, h), texture) = match source {
        Inset::Frame { texture, size } => ((0.0, 0.0), size, texture),
        Inset::Crop {
            texture,
            origin,
            side,
        } => (origin, (side, side), texture),
    };
    let uv = Rect::from_min_max(
        Pos2::new((x - half - ox) / w, (y - half - oy) / h),
        Pos2::new((x + half - ox) / w, (y + half - oy) / h),
    );
    let inset = Rect::from_min_size(
        Pos2::new(view.max.x - MAGNIFIER_SIDE - 8.0, view.min.y + 8.0),
        Vec2::splat(MAGNIFIER_SIDE),
    );
    painter.rect_filled(inset, 0.0, Color32::BLACK);
    painter.image(texture, inset, uv, Color32::WHITE);
    let stroke = Stroke::new(1.0, Color32::from_rgb(255, 80, 80));
    cross(painter, inset.center(), 10.0, stroke);
    painter.rect_stroke(
        inset,
        0.0,
        Stroke::new(1.0, Color32::GRAY),
        egui::StrokeKind::Outside,
    );
    painter.text(
        inset.left_bottom() + Vec2::new(4.0, -4.0),
        egui::Align2::LEFT_BOTTOM,
        format!("({:.1}, {:.1}) px", p.x, p.y),
        egui::FontId::proportional(12.0),
        Color32::WHITE,
    );
    p
}
/// What to click in corner mode: the grid's four corner markers by number, in order
/// (the rig's grid; the formula when the rig cannot be read or has no grid).
fn corner_instruction(grid: Option<&oscilens_core::rig::Grid>) -> String {
    let order = match grid.filter(|g| g.rows > 0 && g.cols > 0) {
        Some(g) => {
            let [a, b, c, d] = oscilens_core::track::grid::corner_markers(g);
            format!("markers {a}, {b}, {c} and {d}")
        }
        None => "markers 0, cols−1, rows·cols−1 and (rows−1)·cols".to_string(),
    };
    format!(
        "Click the {order} in this order; each click snaps to the marker centre (not on frames \
         made from events). Wheel: zoom, drag: pan."
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_corner_instruction_names_the_grids_markers() {
        let grid = oscilens_core::rig::Grid {
            rows: 10,
            cols: 3,
            nominal_mm: vec![[0.0; 3]; 30],
            marker_diameter_mm: None,
            beam: None,
            dark_markers: false,
        };
        let text = corner_instruction(Some(&grid));
        assert!(
            text.starts_with("Click the markers 0, 2, 29 and 27 in this order"),
            "{text}"
        );
        let mut empty = grid.clone();
        empty.rows = 0;
        let none = corner_instruction(Some(&empty));
        assert!(
            none.contains("markers 0, cols−1, rows·cols−1 and (rows−1)·cols"),
            "{none}"
        );
    }
}
