//! The Calibration tab: board images in, a calibrated camera out. The images are
//! listed with their detection status (and a checkbox to use each); the selected one
//! is shown with its detected corners (green), the reprojected corners (red crosses)
//! and the residual vectors magnified (yellow) with, where the calibration names a
//! pattern every view shares, that part of them (cyan); a bar chart of the per-view RMS —
//! click a bar to leave that view out and recalibrate; the parameter table with
//! standard deviations and the warnings; Save writes the camera file (JSON, or
//! OpenCV's YAML/XML by extension); "Assign to" writes the intrinsics into a camera of
//! the session's rig. A second camera's panel makes a stereo pair with the first
//! (`pair_ui`): its relative pose, baseline and rectification, saved as a stereo file.
//! Detection and calibration run on the worker. Pixels in the core's convention.

use oscilens_core::pipeline::error_chain;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use egui::{Color32, Pos2, Rect, Sense, Stroke, TextureHandle, Ui, Vec2};
use oscilens_core::calib::aruco::{Dictionary, dictionaries::PREDEFINED};
use oscilens_core::calib::board::DonutMarkers;
use oscilens_core::calib::calibrate::{Calibration, CalibrationOptions, DistortionModel};
use oscilens_core::calib::charuco::CharucoBoard;
use oscilens_core::calib::chessboard::{BoardKind, BoardSize, CharucoMarkers};
use oscilens_core::calib::files::StereoFile;
use oscilens_core::calib::stereo::StereoCalibration;
use oscilens_core::imgproc::read_image;
use oscilens_core::pipeline::calibration::{Board, Detections};

use super::chooser::{self, Mode, Request};
use super::tracking::grey_texture;

/// What the tab asks the application to do.
#[derive(Debug, Clone, PartialEq)]
pub enum CalibrationCommand {
    /// Detect the board in every image, then calibrate.
    DetectAndCalibrate,
    /// Calibrate again from the detections, leaving out the unchecked views.
    Recalibrate,
    /// Write the camera file.
    Save(PathBuf),
    /// Write the intrinsics into camera `name` of the session's rig.
    Assign(String),
}

/// A finished detection and calibration, as the worker returns it.
pub struct CalibrationRun {
    /// Image size (px).
    pub size: (u32, u32),
    /// Every image's corners.
    pub detections: Detections,
    /// The board.
    pub board: Board,
    /// The calibration, or why there is none.
    pub calibration: Result<Calibration, String>,
    /// Detections left out (indices).
    pub excluded: Vec<usize>,
}

/// Width of the image list (points).
/// The results column's width (points): the RMS bars and the parameter table.
const RESULTS_WIDTH: f32 = 330.0;
const LIST_WIDTH: f32 = 230.0;
/// Size of a thumbnail in the list (points).
const THUMBNAIL: Vec2 = Vec2::new(64.0, 48.0);

/// An image on the GPU with its size (px).
type Uploaded = (TextureHandle, (usize, usize));

impl CalibrationRun {
    /// Calibrates from `detections`, leaving out `excluded` (a failure is kept as its
    /// message, to be shown).
    pub fn new(
        size: (u32, u32),
        detections: Detections,
        board: Board,
        excluded: Vec<usize>,
        options: &CalibrationOptions,
    ) -> Self {
        let calibration = oscilens_core::pipeline::calibration::calibrate_detections(
            size,
            &detections,
            &board,
            &excluded,
            options,
        )
        .map_err(|e| error_chain(&e));
        Self {
            size,
            detections,
            board,
            calibration,
            excluded,
        }
    }
}

/// A board kind as the Calibration tab names it.
fn board_kind_name(kind: BoardKind) -> &'static str {
    match kind {
        BoardKind::Chessboard => "chessboard (inner corners)",
        BoardKind::Circles => "circle grid (dots)",
        BoardKind::AsymmetricCircles => "asymmetric circle grid (dots)",
        BoardKind::Charuco(_) => "ChArUco board (inner corners)",
        BoardKind::DonutDots(_) => "dot plate with hollow markers (DIC)",
    }
}

/// State of the Calibration tab.
pub struct CalibrationPanel {
    /// The board images.
    pub images: Vec<PathBuf>,
    /// What the board is: a chessboard, a circle grid or a ChArUco board.
    pub kind: BoardKind,
    /// Inner corners (a circle grid: dots) per row.
    pub cols: usize,
    /// Inner corners per column.
    pub rows: usize,
    /// Side of a square (mm).
    pub square_mm: f64,
    /// A ChArUco board's dictionary.
    pub dictionary: Dictionary,
    /// A ChArUco board's marker side (mm).
    pub marker_mm: f64,
    /// A ChArUco board in OpenCV's layout before 4.6.
    pub legacy: bool,
    /// A dot plate's hollow markers.
    pub donut: DonutMarkers,
    /// Distortion model.
    pub model: DistortionModel,
    /// Keep fy = fx.
    pub fix_aspect: bool,
    /// Keep the principal point at the image centre.
    pub fix_principal_point: bool,
    /// The last run.
    pub run: Option<CalibrationRun>,
    /// Which images to use (by index into `images`).
    pub used: Vec<bool>,
    /// The image shown.
    pub selected: usize,
    /// Magnification of the residual vectors.
    pub magnification: f32,
    /// A video of a moving board gives every this many frames as images.
    pub video_every: usize,
    /// Why the last video could not be sampled.
    pub video_error: Option<String>,
    textures: HashMap<PathBuf, Result<Uploaded, String>>,
    thumbnails: HashMap<PathBuf, Option<TextureHandle>>,
}

impl Default for CalibrationPanel {
    fn default() -> Self {
        Self {
            images: Vec::new(),
            kind: BoardKind::Chessboard,
            cols: 9,
            rows: 6,
            square_mm: 25.0,
            dictionary: Dictionary::named("DICT_4X4_50").expect("one of OpenCV's dictionaries"),
            marker_mm: 18.0,
            legacy: false,
            donut: DonutMarkers {
                origin: (2, 2),
                x_marker: 6,
                y_marker: 4,
                white_on_black: false,
            },
            model: DistortionModel::default(),
            fix_aspect: false,
            fix_principal_point: false,
            run: None,
            used: Vec::new(),
            selected: 0,
            magnification: 100.0,
            video_every: 10,
            video_error: None,
            textures: HashMap::new(),
            thumbnails: HashMap::new(),
        }
    }
}

impl CalibrationPanel {
    /// Replaces the image list.
    pub fn set_images(&mut self, images: Vec<PathBuf>) {
        self.used = vec![true; images.len()];
        self.images = images;
        self.run = None;
        self.selected = 0;
    }

    /// Adds every `video_every`-th frame of a video of a moving board (written as PNG
    /// under the temporary folder) to the images.
    pub fn add_video(&mut self, video: &std::path::Path) {
        let cache = std::env::temp_dir().join("oscilens-board-frames");
        match oscilens_core::pipeline::calibration::sample_board_frames(
            &[video.to_path_buf()],
            self.video_every,
            &cache,
            &oscilens_core::progress::Silent,
        ) {
            Ok(frames) => {
                let mut all = self.images.clone();
                all.extend(frames);
                self.set_images(all);
                self.video_error = None;
            }
            Err(e) => self.video_error = Some(e.to_string()),
        }
    }

    /// The board as set (a ChArUco board's columns and rows count squares).
    pub fn board(&self) -> Board {
        let (kind, size) = match self.kind {
            BoardKind::Charuco(_) => (
                BoardKind::Charuco(CharucoMarkers {
                    dictionary: self.dictionary,
                    marker_mm: self.marker_mm,
                    legacy: self.legacy,
                }),
                BoardSize {
                    cols: self.cols.saturating_sub(1),
                    rows: self.rows.saturating_sub(1),
                },
            ),
            BoardKind::DonutDots(_) => (
                BoardKind::DonutDots(self.donut),
                BoardSize {
                    cols: self.cols,
                    rows: self.rows,
                },
            ),
            kind => (
                kind,
                BoardSize {
                    cols: self.cols,
                    rows: self.rows,
                },
            ),
        };
        Board {
            kind,
            size,
            square_mm: self.square_mm,
        }
    }

    /// Why the board as set cannot be (a ChArUco board's marker larger than its
    /// square, more markers than its dictionary has; a dot plate's marker off the
    /// plate), None when it can.
    pub fn board_error(&self) -> Option<String> {
        let board = self.board();
        if let BoardKind::DonutDots(m) = board.kind {
            return m.problem(board.size);
        }
        CharucoBoard::of(&board).and_then(|c| {
            CharucoBoard::new(
                (c.squares_x, c.squares_y),
                c.square_mm,
                c.marker_mm,
                c.dictionary,
                c.legacy,
            )
            .err()
        })
    }

    /// A dot plate's markers: the origin dot, the dots to the x and y markers, the
    /// colours.
    fn plate_markers_ui(&mut self, ui: &mut Ui) {
        let d = &mut self.donut;
        let count = |value: &mut usize, text: &str, hover: &str, ui: &mut Ui| {
            ui.add(
                egui::DragValue::new(value)
                    .update_while_editing(false)
                    .range(0..=200)
                    .prefix(text),
            )
            .on_hover_text(hover);
        };
        count(
            &mut d.origin.0,
            "origin column ",
            "the origin marker's column, from 0",
            ui,
        );
        count(
            &mut d.origin.1,
            "row ",
            "the origin marker's row, from 0",
            ui,
        );
        count(
            &mut d.x_marker,
            "dots to x marker ",
            "dots from the origin to the x marker, both counted (DICe's num_cal_fiducials_origin_to_x_marker)",
            ui,
        );
        count(
            &mut d.y_marker,
            "to y marker ",
            "dots from the origin to the y marker, both counted",
            ui,
        );
        ui.checkbox(&mut d.white_on_black, "white on black");
    }

    /// The calibration options as set.
    pub fn options(&self) -> CalibrationOptions {
        CalibrationOptions {
            model: self.model,
            fix_aspect: self.fix_aspect,
            fix_principal_point: self.fix_principal_point,
        }
    }

    /// Indices of the images left out.
    pub fn excluded(&self) -> Vec<usize> {
        (0..self.images.len()).filter(|&i| !self.used[i]).collect()
    }

    /// Draws the tab; `cameras` are the session rig's camera names.
    pub fn ui(
        &mut self,
        ui: &mut Ui,
        busy: bool,
        cameras: &[String],
    ) -> Option<CalibrationCommand> {
        let mut command = None;
        ui.horizontal_wrapped(|ui| {
            let add = ui
                .add_enabled(!busy, egui::Button::new("Add images..."))
                .clicked();
            if let Some(files) = chooser::pick(ui.ctx(), add, "board images", || {
                Request::new(Mode::Files, "Board images")
                    .filter("images", &["png", "jpg", "jpeg", "tif", "tiff", "bmp"])
            }) {
                let mut all = self.images.clone();
                all.extend(files);
                self.set_images(all);
            }
            let add_video = ui
                .add_enabled(!busy, egui::Button::new("Add video..."))
                .on_hover_text(
                    "a video of a moving board (AVI, Photron, CINE): every n-th frame is used",
                )
                .clicked();
            if let Some(file) = chooser::pick_one(ui.ctx(), add_video, "board video", || {
                Request::new(Mode::File, "A video of the board")
                    .filter("videos", &["avi", "cih", "cihx", "mraw", "cine"])
            }) {
                self.add_video(&file);
            }
            ui.add(
                egui::DragValue::new(&mut self.video_every)
                    .update_while_editing(false)
                    .range(1..=1000)
                    .prefix("every ")
                    .suffix(" frames"),
            );
            ui.label(format!("{} images", self.images.len()));
            ui.separator();
            ui.label("board");
            egui::ComboBox::from_id_salt("board kind")
                .selected_text(board_kind_name(self.kind))
                .show_ui(ui, |ui| {
                    let charuco = BoardKind::Charuco(CharucoMarkers {
                        dictionary: self.dictionary,
                        marker_mm: self.marker_mm,
                        legacy: self.legacy,
                    });
                    let plate = BoardKind::DonutDots(self.donut);
                    for kind in BoardKind::ALL.into_iter().chain([charuco, plate]) {
                        let selected =
                            std::mem::discriminant(&self.kind) == std::mem::discriminant(&kind);
                        if ui
                            .selectable_label(selected, board_kind_name(kind))
                            .clicked()
                        {
                            self.kind = kind;
                        }
                    }
                });
            let is_charuco = matches!(self.kind, BoardKind::Charuco(_));
            let is_plate = matches!(self.kind, BoardKind::DonutDots(_));
            let (cols, rows) = if is_charuco {
                (" squares across", " squares down")
            } else if is_plate {
                (" dots across", " dots down")
            } else {
                (" cols", " rows")
            };
            ui.add(
                egui::DragValue::new(&mut self.cols)
                    .update_while_editing(false)
                    .range(2..=40)
                    .suffix(cols),
            );
            ui.add(
                egui::DragValue::new(&mut self.rows)
                    .update_while_editing(false)
                    .range(2..=40)
                    .suffix(rows),
            );
            ui.add(
                egui::DragValue::new(&mut self.square_mm)
                    .update_while_editing(false)
                    .range(0.1..=1000.0)
                    .speed(0.1)
                    .prefix(if is_charuco {
                        "squares "
                    } else if is_plate {
                        "pitch "
                    } else {
                        ""
                    })
                    .suffix(" mm"),
            );
            if is_plate {
                self.plate_markers_ui(ui);
            }
            if is_charuco {
                egui::ComboBox::from_id_salt("aruco dictionary")
                    .selected_text(self.dictionary.name())
                    .show_ui(ui, |ui| {
                        for d in &PREDEFINED {
                            if let Ok(dict) = Dictionary::named(d.name) {
                                ui.selectable_value(&mut self.dictionary, dict, d.name);
                            }
                        }
                    });
                ui.add(
                    egui::DragValue::new(&mut self.marker_mm)
                        .update_while_editing(false)
                        .range(0.1..=1000.0)
                        .speed(0.1)
                        .prefix("markers ")
                        .suffix(" mm"),
                );
                ui.checkbox(&mut self.legacy, "legacy layout")
                    .on_hover_text(
                        "OpenCV's ChArUco layout before 4.6 (differs for an even number of rows)",
                    );
            }
            ui.checkbox(&mut self.fix_aspect, "fy = fx");
            ui.checkbox(&mut self.fix_principal_point, "fixed centre");
            egui::ComboBox::from_id_salt("distortion model")
                .selected_text(self.model.name())
                .show_ui(ui, |ui| {
                    for m in [
                        DistortionModel::K2,
                        DistortionModel::K2P2,
                        DistortionModel::K3P2,
                    ] {
                        ui.selectable_value(&mut self.model, m, m.name());
                    }
                });
        });
        if let Some(e) = &self.video_error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        let board_error = self.board_error();
        if let Some(e) = &board_error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        ui.horizontal_wrapped(|ui| {
            if ui
                .add_enabled(
                    !busy && !self.images.is_empty() && board_error.is_none(),
                    egui::Button::new("Detect and calibrate"),
                )
                .clicked()
            {
                command = Some(CalibrationCommand::DetectAndCalibrate);
            }
            let has_run = self.run.is_some();
            if ui
                .add_enabled(!busy && has_run, egui::Button::new("Recalibrate"))
                .clicked()
            {
                command = Some(CalibrationCommand::Recalibrate);
            }
            let calibrated = self.run.as_ref().is_some_and(|r| r.calibration.is_ok());
            let save = ui
                .add_enabled(calibrated, egui::Button::new("Save camera file..."))
                .clicked();
            if let Some(path) = chooser::pick_one(ui.ctx(), save, "camera file", || {
                Request::new(Mode::Save, "Save the camera file")
                    .filter("camera", &["json", "yml", "yaml", "xml"])
                    .file_name("camera.json")
            }) {
                command = Some(CalibrationCommand::Save(path));
            }
            for name in cameras {
                if ui
                    .add_enabled(calibrated, egui::Button::new(format!("Assign to {name}")))
                    .clicked()
                {
                    command = Some(CalibrationCommand::Assign(name.clone()));
                }
            }
        });
        if self.images.is_empty() {
            ui.label("Add images of a chessboard (Add images...), set its inner corners and square size, then Detect and calibrate.");
            return command;
        }
        let full = ui.available_size();
        ui.horizontal_top(|ui| {
            ui.allocate_ui_with_layout(
                Vec2::new(LIST_WIDTH, full.y),
                egui::Layout::top_down(egui::Align::Min),
                |ui| {
                    if let Some(c) = self.list(ui) {
                        command = Some(c);
                    }
                },
            );
            // The results keep their width; the image takes what is left.
            let spacing = 2.0 * ui.spacing().item_spacing.x;
            let view_w = (full.x - LIST_WIDTH - RESULTS_WIDTH - spacing).max(160.0);
            ui.allocate_ui_with_layout(
                Vec2::new(view_w, full.y),
                egui::Layout::top_down(egui::Align::Min),
                |ui| self.view(ui),
            );
            ui.allocate_ui_with_layout(
                Vec2::new(RESULTS_WIDTH, full.y),
                egui::Layout::top_down(egui::Align::Min),
                |ui| {
                    ui.set_max_width(RESULTS_WIDTH);
                    egui::ScrollArea::vertical()
                        .id_salt("calibration results")
                        .show(ui, |ui| {
                            if let Some(c) = self.results(ui) {
                                command = Some(c);
                            }
                        });
                },
            );
        });
        command
    }

    /// The image list with detection status and a checkbox per image.
    fn list(&mut self, ui: &mut Ui) -> Option<CalibrationCommand> {
        let mut changed = false;
        egui::ScrollArea::vertical()
            .id_salt("calibration images")
            .show(ui, |ui| {
                for i in 0..self.images.len() {
                    let name = file_name(&self.images[i]);
                    let status = self.run.as_ref().map(|r| match &r.detections.get(i) {
                        Some((_, Some(_))) if r.excluded.contains(&i) => "board, left out",
                        Some((_, Some(f))) if f.ids.is_some() => "part of the board",
                        Some((_, Some(_))) => "board",
                        _ => "no board",
                    });
                    let thumb = self.thumbnail(ui.ctx(), i);
                    ui.horizontal(|ui| {
                        if ui.checkbox(&mut self.used[i], "").changed() {
                            changed = true;
                        }
                        if let Some(t) = thumb {
                            let image = egui::Image::new(&t).fit_to_exact_size(THUMBNAIL);
                            if ui.add(image.sense(Sense::click())).clicked() {
                                self.selected = i;
                            }
                        }
                        ui.vertical(|ui| {
                            if ui.selectable_label(self.selected == i, name).clicked() {
                                self.selected = i;
                            }
                            if let Some(s) = status {
                                ui.small(s);
                            }
                        });
                    });
                }
            });
        (changed && self.run.is_some()).then_some(CalibrationCommand::Recalibrate)
    }

    /// Image `i` reduced 8 × 8 → 1 for the list, made once; None when unreadable.
    fn thumbnail(&mut self, ctx: &egui::Context, i: usize) -> Option<TextureHandle> {
        let path = self.images.get(i)?.clone();
        self.thumbnails
            .entry(path.clone())
            .or_insert_with(|| {
                let (img, _) = read_image(&path).ok()?;
                const F: usize = 8;
                let (w, h) = ((img.width() / F).max(1), (img.height() / F).max(1));
                let small = oscilens_core::imgproc::GrayImage::from_fn(w, h, |x, y| {
                    let mut sum = 0.0;
                    for dy in 0..F {
                        for dx in 0..F {
                            let (sx, sy) = (
                                (x * F + dx).min(img.width() - 1),
                                (y * F + dy).min(img.height() - 1),
                            );
                            sum += img.get(sx, sy);
                        }
                    }
                    sum / (F * F) as f32
                });
                Some(grey_texture(
                    ctx,
                    &format!("thumbnail {}", path.display()),
                    &small,
                ))
            })
            .clone()
    }

    /// The selected image with corners, reprojections and residuals.
    fn view(&mut self, ui: &mut Ui) {
        let Some(path) = self.images.get(self.selected).cloned() else {
            return;
        };
        ui.horizontal(|ui| {
            ui.label(file_name(&path));
            ui.add(
                egui::DragValue::new(&mut self.magnification)
                    .update_while_editing(false)
                    .range(1.0..=1000.0)
                    .prefix("residuals ")
                    .suffix("x"),
            );
        });
        let ctx = ui.ctx().clone();
        let entry = self.textures.entry(path.clone()).or_insert_with(|| {
            let (img, _) = read_image(&path).map_err(|e| e.to_string())?;
            let texture = grey_texture(&ctx, &path.display().to_string(), &img);
            Ok((texture, (img.width(), img.height())))
        });
        let (texture, (w, h)) = match entry {
            Ok(t) => (t.0.clone(), t.1),
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, e.clone());
                return;
            }
        };
        let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::hover());
        let view = response.rect;
        let scale = (view.width() / w as f32)
            .min(view.height() / h as f32)
            .max(0.01);
        let rect = Rect::from_min_size(view.min, Vec2::new(w as f32, h as f32) * scale);
        painter.image(
            texture.id(),
            rect,
            Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
            Color32::WHITE,
        );
        let at = |p: nalgebra::Vector2<f64>| {
            rect.min + Vec2::new((p.x as f32 + 0.5) * scale, (p.y as f32 + 0.5) * scale)
        };
        let Some(run) = &self.run else { return };
        let Some((_, Some(found))) = run.detections.get(self.selected) else {
            return;
        };
        let green = Stroke::new(1.5, Color32::from_rgb(60, 210, 90));
        for c in &found.px {
            painter.circle_stroke(at(*c), 3.0, green);
        }
        // The board's axes: each row's first point found labelled with its row, the
        // first row found with its columns.
        let cols = run.board.size.cols.max(1);
        let ids = found.point_ids();
        let top = ids.iter().map(|k| k / cols).min().unwrap_or(0);
        let font = egui::FontId::proportional(11.0);
        for (i, (&k, c)) in ids.iter().zip(&found.px).enumerate() {
            let (col, row) = (k % cols, k / cols);
            let row_start = i == 0 || ids[i - 1] / cols != row;
            let label = match (row == top, row_start) {
                (true, true) => format!("{col},{row}"),
                (true, false) => col.to_string(),
                (false, true) => row.to_string(),
                (false, false) => continue,
            };
            let galley = painter.layout_no_wrap(label, font.clone(), green.color);
            let corner = at(*c) + Vec2::new(4.0, -4.0 - galley.size().y);
            let backing = Rect::from_min_size(corner, galley.size()).expand(1.0);
            painter.rect_filled(backing, 2.0, Color32::from_black_alpha(170));
            painter.galley(corner, galley, green.color);
        }
        let Ok(cal) = &run.calibration else { return };
        // The calibration's views are the detected, used ones, in order.
        let k = (0..self.selected)
            .filter(|&i| run.detections[i].1.is_some() && !run.excluded.contains(&i))
            .count();
        if run.excluded.contains(&self.selected) {
            return;
        }
        let Some(residuals) = cal.residuals.get(k) else {
            return;
        };
        let red = Stroke::new(1.2, Color32::from_rgb(240, 70, 60));
        let yellow = Stroke::new(1.5, Color32::from_rgb(255, 220, 60));
        // A dot target's centres as the calibration corrected them.
        let shifts = cal
            .dot_correction
            .as_ref()
            .and_then(|d| d.shifts_px.get(k))
            .cloned()
            .unwrap_or_else(|| vec![nalgebra::Vector2::zeros(); found.px.len()]);
        let centres: Vec<nalgebra::Vector2<f64>> =
            found.px.iter().zip(&shifts).map(|(c, s)| c + s).collect();
        for (c, e) in centres.iter().zip(residuals) {
            let reprojected = c + e;
            let s = at(reprojected);
            painter.line_segment([s - Vec2::splat(3.0), s + Vec2::splat(3.0)], red);
            painter.line_segment([s + Vec2::new(-3.0, 3.0), s + Vec2::new(3.0, -3.0)], red);
            let m = self.magnification as f64;
            painter.line_segment([at(*c), at(c + e * m)], yellow);
        }
        // The part of the residuals every view shares, where the calibration names one.
        let Some(pattern) = cal.residual_pattern.as_ref().filter(|p| p.is_significant()) else {
            return;
        };
        let Some(pose) = cal.poses.get(k) else { return };
        let cyan = Stroke::new(1.5, Color32::from_rgb(80, 220, 240));
        let shared = pattern.in_view(&cal.intrinsics, pose, &run.board.points_mm(), &ids);
        for (c, s) in centres.iter().zip(shared) {
            if let Some(s) = s {
                painter.line_segment([at(*c), at(c + s * self.magnification as f64)], cyan);
            }
        }
    }

    /// Per-view RMS bars, the parameter table and the warnings.
    fn results(&mut self, ui: &mut Ui) -> Option<CalibrationCommand> {
        let Some(run) = &self.run else {
            ui.label("Not calibrated yet.");
            return None;
        };
        let detected = run.detections.iter().filter(|d| d.1.is_some()).count();
        let partial = run
            .detections
            .iter()
            .filter(|d| d.1.as_ref().is_some_and(|f| f.ids.is_some()))
            .count();
        ui.label(oscilens_core::pipeline::calibration::found_summary(
            &run.board,
            run.detections.len(),
            detected,
            partial,
        ));
        let cal = match &run.calibration {
            Ok(c) => c,
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, e);
                return None;
            }
        };
        ui.strong(format!("RMS reprojection error {:.4} px", cal.rms_px));
        // Bars: one per used view; a click leaves it out.
        let used: Vec<usize> = (0..run.detections.len())
            .filter(|&i| run.detections[i].1.is_some() && !run.excluded.contains(&i))
            .collect();
        let (response, painter) = ui.allocate_painter(Vec2::new(320.0, 110.0), Sense::click());
        let r = response.rect;
        let top = cal.view_rms_px.iter().cloned().fold(1e-6, f64::max);
        let bar_w = r.width() / used.len().max(1) as f32;
        let mut clicked = None;
        for (k, (&i, rms)) in used.iter().zip(&cal.view_rms_px).enumerate() {
            let h = (rms / top) as f32 * (r.height() - 14.0);
            let bar = Rect::from_min_max(
                Pos2::new(r.min.x + k as f32 * bar_w + 1.0, r.max.y - 12.0 - h),
                Pos2::new(r.min.x + (k + 1) as f32 * bar_w - 1.0, r.max.y - 12.0),
            );
            let colour = if cal.outlier_views.contains(&k) {
                ui.visuals().warn_fg_color
            } else if i == self.selected {
                ui.visuals().selection.stroke.color
            } else {
                Color32::from_rgb(90, 150, 220)
            };
            painter.rect_filled(bar, 0.0, colour);
            if response.clicked()
                && let Some(p) = response.interact_pointer_pos()
                && p.x >= bar.min.x
                && p.x <= bar.max.x
            {
                clicked = Some(i);
            }
        }
        painter.text(
            Pos2::new(r.min.x, r.max.y),
            egui::Align2::LEFT_BOTTOM,
            format!("per-view RMS, highest {top:.3} px (click a bar to leave the view out)"),
            egui::FontId::proportional(11.0),
            ui.visuals().text_color(),
        );
        let k = &cal.intrinsics;
        let s = &cal.std;
        egui::Grid::new("calibration parameters")
            .striped(true)
            .show(ui, |ui| {
                ui.label("parameter");
                ui.label("value");
                ui.label("σ");
                ui.end_row();
                let mut row = |name: &str, v: f64, sd: f64, unit: &str| {
                    ui.label(name);
                    ui.label(format!("{v:.5} {unit}"));
                    ui.label(format!("{sd:.5}"));
                    ui.end_row();
                };
                row("fx", k.fx, s.fx, "px");
                row("fy", k.fy, s.fy, "px");
                row("cx", k.cx, s.cx, "px");
                row("cy", k.cy, s.cy, "px");
                for (i, name) in ["k1", "k2", "p1", "p2", "k3"].iter().enumerate() {
                    if self.model.coefficients().contains(&i) {
                        row(name, k.dist[i], s.dist[i], "");
                    }
                }
            });
        for w in &cal.warnings {
            ui.colored_label(ui.visuals().warn_fg_color, w);
        }
        let i = clicked?;
        self.used[i] = false;
        Some(CalibrationCommand::Recalibrate)
    }
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// What the pair row asks the application to do.
#[derive(Debug, Clone, PartialEq)]
pub enum PairCommand {
    /// Calibrate the pair from both cameras' runs.
    CalibratePair,
    /// Write the stereo file.
    SaveStereo(PathBuf),
}

/// A finished pair calibration.
pub struct PairRun {
    /// The relative pose and its file, or why there is none.
    pub result: Result<(StereoCalibration, StereoFile), String>,
}

/// The row above the camera panels: which camera is shown (camera 2 makes a stereo
/// pair with camera 1, image i of one taken with image i of the other), the pair's
/// calibration and its figures.
pub fn pair_ui(
    ui: &mut Ui,
    side: &mut usize,
    joint: &mut bool,
    cameras: [&CalibrationPanel; 2],
    pair: Option<&PairRun>,
    busy: bool,
) -> Option<PairCommand> {
    let mut command = None;
    ui.horizontal_wrapped(|ui| {
        ui.selectable_value(side, 0, "Camera 1");
        ui.selectable_value(side, 1, "Camera 2 (stereo pair)");
        ui.separator();
        let ready = cameras
            .iter()
            .all(|c| c.run.as_ref().is_some_and(|r| r.calibration.is_ok()));
        ui.checkbox(joint, "refine intrinsics with the pair");
        if ui
            .add_enabled(!busy && ready, egui::Button::new("Calibrate pair"))
            .clicked()
        {
            command = Some(PairCommand::CalibratePair);
        }
        let calibrated = matches!(pair.map(|p| &p.result), Some(Ok(_)));
        let save = ui
            .add_enabled(calibrated, egui::Button::new("Save stereo file..."))
            .clicked();
        if let Some(path) = chooser::pick_one(ui.ctx(), save, "stereo file", || {
            Request::new(Mode::Save, "Save the stereo file")
                .filter("stereo", &["json", "yml", "yaml", "xml"])
                .file_name("stereo.json")
        }) {
            command = Some(PairCommand::SaveStereo(path));
        }
    });
    // The pair's figures on a line of their own, so that the row never widens the tab.
    match pair.map(|p| &p.result) {
        Some(Ok((s, file))) => {
            let r = &s.rectification;
            ui.label(format!(
                "pair of {} views: RMS {:.4} px, baseline {:.3} ± {:.3} mm, rotation {:.3}° ± {:.3}°; \
                 rectified f {:.2} px, c ({:.2}, {:.2}) px",
                file.pairs,
                s.rms_px,
                s.baseline_mm.0,
                s.baseline_mm.1,
                s.angle_rad.0.to_degrees(),
                s.angle_rad.1.to_degrees(),
                r.f_px,
                r.c_px.x,
                r.c_px.y
            ));
            for w in &file.warnings {
                ui.colored_label(ui.visuals().warn_fg_color, format!("⚠ {w}"));
            }
        }
        Some(Err(e)) => {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        None => {
            let ready = cameras
                .iter()
                .all(|c| c.run.as_ref().is_some_and(|r| r.calibration.is_ok()));
            ui.label(if ready {
                "both cameras calibrated: Calibrate pair"
            } else {
                "calibrate both cameras (image i of camera 2 taken with image i of camera 1) for the pair"
            });
        }
    }
    command
}
