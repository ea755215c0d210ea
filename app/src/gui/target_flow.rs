//! The new-measurement flow's single target (a stereo camera, the binocular method):
//! how the marker is followed (step 3: the template or the preprocessing's centroid,
//! the region, the clipped pixels, the magnification), each view's pick on its first
//! frame with the preprocessing's every step previewed about the click (step 4), and
//! the magnification previewed: the region's first two seconds, original beside
//! magnified. The algorithms are the core's (`pipeline::binocular::preview_target`,
//! `pipeline::magnify::magnify_clip`); this module draws them.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};

use egui::{Color32, ColorImage, Pos2, Rect, Sense, Stroke, TextureHandle, Ui, Vec2};
use oscilens_core::imgproc::GrayImage;
use oscilens_core::imgproc::preprocess::{PreprocessOptions, Roi};
use oscilens_core::pipeline::binocular::{
    Magnification, MagnifyMethod, TargetPreview, TargetSettings, preview_target,
};
use oscilens_core::pipeline::session::SessionInput;
use oscilens_core::pipeline::session::target::TargetView;
use oscilens_core::progress::Silent;

/// Width of a view's first frame on the panel (points).
const FRAME_WIDTH: f32 = 300.0;
/// Width of the zoomed region about the pick (points).
const REGION_WIDTH: f32 = 200.0;
/// The magnification preview's length (s).
const PREVIEW_S: f64 = 2.0;

/// Step 3 of a single target: how the marker is followed in each view.
pub fn settings_ui(ui: &mut Ui, settings: &mut TargetSettings) {
    let mut centroid = settings.preprocess.is_some();
    ui.horizontal_wrapped(|ui| {
        ui.label("Follow the marker by");
        ui.radio_value(&mut centroid, false, "its template (NCC, sub-pixel)")
            .on_hover_text("The marker's look in the first frame matched in every frame");
        ui.radio_value(
            &mut centroid,
            true,
            "its thresholded centroid in every frame",
        )
        .on_hover_text(
            "For over-exposed or cluttered scenes: the preprocessing below in every frame",
        );
    });
    if centroid != settings.preprocess.is_some() {
        settings.preprocess = centroid.then(PreprocessOptions::default);
    }
    egui::Grid::new("target settings")
        .num_columns(2)
        .show(ui, |ui| {
            ui.label("Region about the marker");
            ui.add(
                egui::DragValue::new(&mut settings.region_px)
                    .update_while_editing(false)
                    .range(32..=512)
                    .suffix(" px"),
            )
            .on_hover_text("Where the marker is looked for, preprocessed and magnified");
            ui.end_row();
            if let Some(p) = &mut settings.preprocess {
                preprocess_rows(ui, p);
            }
        });
    if settings.preprocess.is_none() {
        ui.label("The click is snapped to the marker's centroid (Otsu's threshold of the region).");
        ui.checkbox(
            &mut settings.mask_clipped,
            "Leave clipped (saturated) pixels out of the sub-pixel fit",
        );
    }
    ui.checkbox(
        &mut settings.decouple_exposure,
        "Take the exposure's wander out of the track (where significant)",
    )
    .on_hover_text("An automatic exposure that changes from frame to frame moves a clipped marker's centre; its dependence is measured over the record");
    let mut magnify = settings.magnify.is_some();
    ui.checkbox(&mut magnify, "Magnify the motion before tracking");
    match (magnify, &mut settings.magnify) {
        (true, None) => {
            settings.magnify = Some(Magnification {
                method: MagnifyMethod::Phase,
                alpha: 3.0,
                band_hz: (3.0, 8.0),
            })
        }
        (false, Some(_)) => settings.magnify = None,
        _ => {}
    }
    if let Some(m) = &mut settings.magnify {
        ui.horizontal(|ui| {
            egui::ComboBox::from_id_salt("magnify method")
                .selected_text(match m.method {
                    MagnifyMethod::Phase => "phase-based",
                    MagnifyMethod::Linear => "linear",
                })
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut m.method, MagnifyMethod::Phase, "phase-based")
                        .on_hover_text("Steerable pyramid's phase: large magnified motions hold");
                    ui.selectable_value(&mut m.method, MagnifyMethod::Linear, "linear")
                        .on_hover_text("Eulerian intensity: fast, within about a pixel");
                });
            ui.label("α");
            ui.add(
                egui::DragValue::new(&mut m.alpha)
                    .update_while_editing(false)
                    .range(0.1..=200.0)
                    .speed(0.1),
            );
            ui.label("band");
            let (mut lo, mut hi) = m.band_hz;
            ui.add(
                egui::DragValue::new(&mut lo)
                    .update_while_editing(false)
                    .range(0.01..=1e5)
                    .suffix(" Hz"),
            );
            ui.label("to");
            ui.add(
                egui::DragValue::new(&mut hi)
                    .update_while_editing(false)
                    .range(0.01..=1e5)
                    .suffix(" Hz"),
            );
            if lo < hi {
                m.band_hz = (lo, hi);
            }
        });
        ui.label(format!(
            "The band's motion is tracked ×{:.1} and divided back by {:.1}; motion outside the band is divided too.",
            1.0 + m.alpha,
            1.0 + m.alpha
        ));
    }
}

/// The preprocessing's parameters as grid rows.
fn preprocess_rows(ui: &mut Ui, p: &mut PreprocessOptions) {
    ui.label("Smoothing σ");
    ui.add(
        egui::DragValue::new(&mut p.smoothing_px)
            .update_while_editing(false)
            .range(0.0..=10.0)
            .speed(0.1)
            .suffix(" px"),
    );
    ui.end_row();
    ui.label("Threshold");
    ui.horizontal(|ui| {
        let mut otsu = p.threshold.is_none();
        ui.checkbox(&mut otsu, "Otsu's");
        if otsu {
            p.threshold = None;
        } else {
            let mut level = p.threshold.unwrap_or(128.0);
            ui.add(
                egui::DragValue::new(&mut level)
                    .update_while_editing(false)
                    .range(0.0..=65535.0)
                    .suffix(" grey"),
            );
            p.threshold = Some(level);
        }
    });
    ui.end_row();
    ui.label("Opening and closing radius");
    ui.add(
        egui::DragValue::new(&mut p.morphology_px)
            .update_while_editing(false)
            .range(0..=10)
            .suffix(" px"),
    );
    ui.end_row();
}

/// One view's first frame, read on a thread, and the preview of its pick.
struct ViewPick {
    recording: PathBuf,
    first: Option<Result<GrayImage, String>>,
    texture: Option<TextureHandle>,
    receiver: Option<Receiver<Result<GrayImage, String>>>,
    /// The pick and settings the preview is of, the preview and its texture.
    preview: Option<Preview>,
}

struct Preview {
    of: ([f64; 2], TargetSettings),
    result: Result<TargetPreview, String>,
    texture: Option<TextureHandle>,
}

/// The region's frames, original and magnified, or why not.
type Clip = Result<Vec<(GrayImage, GrayImage)>, String>;

/// The magnification's preview: the left view's region, original and magnified.
struct MagnifiedClip {
    of: (PathBuf, Roi, Magnification),
    receiver: Option<Receiver<Clip>>,
    clip: Option<Clip>,
    frame: usize,
    textures: Option<(usize, TextureHandle, TextureHandle)>,
}

/// The views' picks of the flow.
#[derive(Default)]
pub struct TargetPicks {
    views: Vec<ViewPick>,
    magnified: Option<MagnifiedClip>,
}

fn read_first(recording: &Path) -> Receiver<Result<GrayImage, String>> {
    let (tx, rx) = channel();
    let path = recording.to_path_buf();
    std::thread::spawn(move || {
        let first = oscilens_core::frames::open(&path)
            .and_then(|mut s| s.read(0))
            .map_err(|e| format!("{}: {e}", path.display()));
        let _ = tx.send(first);
    });
    rx
}

impl TargetPicks {
    /// True while a first frame or the magnification preview is read.
    pub fn busy(&self) -> bool {
        self.views.iter().any(|v| v.receiver.is_some())
            || self
                .magnified
                .as_ref()
                .is_some_and(|m| m.receiver.is_some())
    }

    /// Step 4 of a single target: each view's pick; edits the session's input.
    pub fn ui(&mut self, ui: &mut Ui, input: &mut SessionInput) {
        let SessionInput::Target(target) = input else {
            return;
        };
        let fps = target.fps;
        let settings = target.settings.clone();
        let views = [&mut target.left, &mut target.right];
        self.views.truncate(2);
        for (k, view) in views.iter().enumerate() {
            if self
                .views
                .get(k)
                .is_some_and(|v| v.recording == view.recording)
            {
                continue;
            }
            let pick = ViewPick {
                recording: view.recording.clone(),
                first: None,
                texture: None,
                receiver: Some(read_first(&view.recording)),
                preview: None,
            };
            if k < self.views.len() {
                self.views[k] = pick;
            } else {
                self.views.push(pick);
            }
        }
        ui.label("Click the marker in each view's first frame; the region about it shows what the tracker starts on. Click the region to place it finer.");
        for ((pick, view), name) in self.views.iter_mut().zip(views).zip(["left", "right"]) {
            pick_ui(ui, pick, view, name, &settings);
        }
        if let Some(m) = settings.magnify {
            let left = &target.left;
            let region = self.views[0]
                .preview
                .as_ref()
                .and_then(|p| p.result.as_ref().ok())
                .map(|p| p.region.roi);
            self.magnified_ui(ui, (&left.recording, region), m, fps);
        }
        if self.busy() {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(50));
        }
    }

    /// The magnification's preview of the left view's region.
    fn magnified_ui(
        &mut self,
        ui: &mut Ui,
        (recording, region): (&PathBuf, Option<Roi>),
        m: Magnification,
        fps: Option<f64>,
    ) {
        let Some(roi) = region else {
            ui.label("Pick the marker in the left view to preview the magnification.");
            return;
        };
        let of = (recording.clone(), roi, m);
        let stale = self.magnified.as_ref().is_some_and(|c| c.of != of);
        if stale {
            self.magnified = None;
        }
        if ui
            .add_enabled(
                self.magnified.is_none(),
                egui::Button::new(format!(
                    "Preview the magnification (left view, first {PREVIEW_S} s)"
                )),
            )
            .clicked()
        {
            let (tx, rx) = channel();
            let path = recording.clone();
            std::thread::spawn(move || {
                let clip = oscilens_core::frames::open(&path)
                    .map_err(|e| e.to_string())
                    .and_then(|mut source| {
                        let rate = source.fps().or(fps).unwrap_or(60.0);
                        let frames = (PREVIEW_S * rate).round() as usize;
                        oscilens_core::pipeline::magnify::magnify_clip(
                            source.as_mut(),
                            roi,
                            m,
                            (fps, frames),
                            &Silent,
                        )
                        .map_err(|e| oscilens_core::pipeline::error_chain(&e))
                    })
                    .map_err(|e| format!("{}: {e}", path.display()));
                let _ = tx.send(clip);
            });
            self.magnified = Some(MagnifiedClip {
                of,
                receiver: Some(rx),
                clip: None,
                frame: 0,
                textures: None,
            });
        }
        let Some(c) = &mut self.magnified else {
            return;
        };
        if let Some(rx) = &c.receiver
            && let Ok(clip) = rx.try_recv()
        {
            c.clip = Some(clip);
            c.receiver = None;
        }
        match &c.clip {
            None => {
                ui.label("magnifying…");
            }
            Some(Err(e)) => {
                ui.colored_label(ui.visuals().error_fg_color, e);
            }
            Some(Ok(clip)) if clip.is_empty() => {
                ui.label("the recording has no frames");
            }
            Some(Ok(clip)) => {
                let last = clip.len() - 1;
                ui.add(
                    egui::Slider::new(&mut c.frame, 0..=last)
                        .text("frame")
                        .clamping(egui::SliderClamping::Always),
                );
                if c.textures.as_ref().is_none_or(|t| t.0 != c.frame) {
                    let (original, magnified) = &clip[c.frame];
                    let texture = |name: &str, image: &GrayImage| {
                        super::tracking::frames::grey_texture_to(ui.ctx(), name, image, 255.0)
                    };
                    c.textures = Some((
                        c.frame,
                        texture("magnify original", original),
                        texture("magnify magnified", magnified),
                    ));
                }
                if let Some((_, a, b)) = &c.textures {
                    let size = a.size_vec2() * (REGION_WIDTH / a.size_vec2().x);
                    ui.horizontal(|ui| {
                        ui.vertical(|ui| {
                            ui.label("original");
                            ui.image((a.id(), size));
                        });
                        ui.vertical(|ui| {
                            ui.label(format!("magnified ×{:.1}", 1.0 + m.alpha));
                            ui.image((b.id(), size));
                        });
                    });
                }
            }
        }
    }
}

/// The region's smoothed pixels (scaled to their range) with the marker's component
/// tinted orange and the rest of the thresholded mask blue.
fn region_image(p: &TargetPreview) -> ColorImage {
    let r = &p.region;
    let data = r.smoothed.data();
    let (lo, hi) = data
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let span = (hi - lo).max(1e-6);
    let pixels = data
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let g = ((v - lo) / span * 255.0) as u8;
            let tint = |c: [u8; 3]| {
                Color32::from_rgb(
                    ((g as u16 + c[0] as u16) / 2) as u8,
                    ((g as u16 + c[1] as u16) / 2) as u8,
                    ((g as u16 + c[2] as u16) / 2) as u8,
                )
            };
            match (r.marker, r.labels[i]) {
                (Some(m), l) if l == m => tint([255, 150, 30]),
                (_, l) if l != 0 => tint([60, 120, 255]),
                _ => Color32::from_gray(g),
            }
        })
        .collect();
    ColorImage {
        size: [r.smoothed.width(), r.smoothed.height()],
        pixels,
        source_size: Vec2::new(r.smoothed.width() as f32, r.smoothed.height() as f32),
    }
}

/// One view: its first frame to click on, the region about the pick and its figures.
fn pick_ui(
    ui: &mut Ui,
    pick: &mut ViewPick,
    view: &mut TargetView,
    name: &str,
    settings: &TargetSettings,
) {
    if let Some(rx) = &pick.receiver
        && let Ok(first) = rx.try_recv()
    {
        pick.first = Some(first);
        pick.receiver = None;
    }
    ui.label(egui::RichText::new(format!("{name} view: {}", view.recording.display())).strong());
    let image = match &pick.first {
        None => {
            ui.label("reading the first frame…");
            return;
        }
        Some(Err(e)) => {
            ui.colored_label(ui.visuals().error_fg_color, e);
            return;
        }
        Some(Ok(image)) => image,
    };
    let texture = pick.texture.get_or_insert_with(|| {
        super::tracking::frames::grey_texture(ui.ctx(), &format!("{name} first frame"), image)
    });
    let scale = FRAME_WIDTH / image.width() as f32;
    let size = Vec2::new(image.width() as f32, image.height() as f32) * scale;
    ui.horizontal(|ui| {
        let response = ui
            .add(egui::Image::new((texture.id(), size)).sense(Sense::click()))
            .on_hover_text(format!("{name}: click the marker"));
        let to_screen = |p: [f64; 2]| {
            response.rect.min + Vec2::new(p[0] as f32 + 0.5, p[1] as f32 + 0.5) * scale
        };
        if let Some(pos) = response.interact_pointer_pos()
            && response.clicked()
        {
            let at = (pos - response.rect.min) / scale - Vec2::splat(0.5);
            view.at_px = [at.x as f64, at.y as f64];
        }
        if view.is_picked() {
            cross_on(
                ui.painter(),
                to_screen(view.at_px),
                6.0,
                Color32::from_rgb(255, 150, 30),
            );
        }
        if !view.is_picked() {
            return;
        }
        let of = (view.at_px, settings.clone());
        if pick.preview.as_ref().is_none_or(|p| p.of != of) {
            let at = nalgebra::Vector2::new(view.at_px[0], view.at_px[1]);
            pick.preview = Some(Preview {
                of,
                result: preview_target(image, at, settings)
                    .map_err(|e| oscilens_core::pipeline::error_chain(&e)),
                texture: None,
            });
        }
        let Some(preview) = &mut pick.preview else {
            return;
        };
        let Ok(p) = &preview.result else {
            return;
        };
        let texture = preview.texture.get_or_insert_with(|| {
            ui.ctx().load_texture(
                format!("{name} region"),
                region_image(p),
                egui::TextureOptions::NEAREST,
            )
        });
        let roi = p.region.roi;
        let zoom = REGION_WIDTH / roi.width as f32;
        let response = ui
            .add(
                egui::Image::new((
                    texture.id(),
                    Vec2::new(roi.width as f32, roi.height as f32) * zoom,
                ))
                .sense(Sense::click()),
            )
            .on_hover_text(format!(
                "{name}: the region about the pick; click to place it finer"
            ));
        let origin = response.rect.min;
        let in_region = |px: f64, py: f64| {
            origin
                + Vec2::new(
                    (px - roi.x as f64 + 0.5) as f32,
                    (py - roi.y as f64 + 0.5) as f32,
                ) * zoom
        };
        if let Some(pos) = response.interact_pointer_pos()
            && response.clicked()
        {
            let at = (pos - origin) / zoom - Vec2::splat(0.5);
            view.at_px = [roi.x as f64 + at.x as f64, roi.y as f64 + at.y as f64];
        }
        let painter = ui.painter_at(response.rect);
        let centre = in_region(p.start_px.x, p.start_px.y);
        painter.circle_stroke(
            centre,
            (p.diameter_px / 2.0) as f32 * zoom,
            Stroke::new(1.0, Color32::from_rgb(80, 220, 80)),
        );
        if p.template_px > 0 {
            let half = p.template_px as f32 / 2.0 * zoom;
            painter.rect_stroke(
                Rect::from_center_size(centre, Vec2::splat(2.0 * half)),
                0.0,
                Stroke::new(1.0, Color32::from_rgb(240, 240, 90)),
                egui::StrokeKind::Middle,
            );
        }
        cross_on(&painter, centre, 5.0, Color32::from_rgb(80, 220, 80));
    });
    match pick.preview.as_ref().map(|p| &p.result) {
        Some(Ok(p)) => {
            ui.label(format!(
                "{name}: marker at ({:.2}, {:.2}) px, {:.1} px across, threshold {:.0} grey{}",
                p.start_px.x,
                p.start_px.y,
                p.diameter_px,
                p.region.threshold,
                if p.template_px > 0 {
                    format!(", template {} px", p.template_px)
                } else {
                    ", followed by its centroid".into()
                }
            ));
        }
        Some(Err(e)) => {
            ui.colored_label(ui.visuals().error_fg_color, format!("{name}: {e}"));
        }
        None => {
            ui.label(format!("{name}: not picked yet"));
        }
    }
}

fn cross_on(painter: &egui::Painter, at: Pos2, r: f32, colour: Color32) {
    let stroke = Stroke::new(1.5, colour);
    painter.line_segment([at - Vec2::new(r, 0.0), at + Vec2::new(r, 0.0)], stroke);
    painter.line_segment([at - Vec2::new(0.0, r), at + Vec2::new(0.0, r)], stroke);
}
