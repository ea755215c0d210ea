//! The rectified view, as the papers draw it: a frame mapped onto the grid plane by
//! the tracker's homography (from the corner clicks), with the nominal marker
//! positions (grey crosses) and their search windows (blue squares), the detections
//! (green circles) and the rejected spurious candidates (red crosses). The preview runs the tracker on that one frame — a few
//! milliseconds — and is kept until the frame or the clicks change.

use egui::{Color32, Pos2, Rect, Sense, Stroke, TextureHandle, Ui, Vec2};
use nalgebra::Vector2;
use oscilens_core::imgproc::GrayImage;
use oscilens_core::rig::Grid;
use oscilens_core::track::grid::GridTrackerOptions;
use oscilens_core::track::preview::{GridPreview, preview_grid};

use super::frames::grey_texture;
use super::overlay::cross;

/// Margin around the grid in the rectified view (mm).
const MARGIN_MM: f64 = 8.0;

/// What a preview was made from: camera folder, frame, clicks (bit patterns).
type Key = (std::path::PathBuf, usize, [[u64; 2]; 4]);

/// A preview and its image on the GPU, or why there is none.
type Shown = Result<(GridPreview, TextureHandle), String>;

/// The preview shown, kept until its key changes.
#[derive(Default)]
pub struct RectifiedView {
    shown: Option<(Key, Shown)>,
}

impl RectifiedView {
    /// Draws the rectified view of `image` (frame `frame` of the folder `folder`)
    /// tracked from `corners_px`, filling the space left.
    pub fn ui(
        &mut self,
        ui: &mut Ui,
        grid: &Grid,
        folder: &std::path::Path,
        frame: usize,
        image: &GrayImage,
        corners_px: [[f64; 2]; 4],
    ) {
        let key: Key = (
            folder.to_path_buf(),
            frame,
            corners_px.map(|[u, v]| [u.to_bits(), v.to_bits()]),
        );
        if self.shown.as_ref().is_none_or(|(k, _)| *k != key) {
            let corners = corners_px.map(|[u, v]| Vector2::new(u, v));
            let made = preview_grid(
                grid,
                corners,
                &image.view(),
                GridTrackerOptions::default(),
                MARGIN_MM,
            )
            .map(|p| {
                let texture = grey_texture(ui.ctx(), "rectified", &p.rectified);
                (p, texture)
            })
            .map_err(|e| e.to_string());
            self.shown = Some((key, made));
        }
        let Some((_, shown)) = &self.shown else {
            return;
        };
        let (preview, texture) = match shown {
            Ok(s) => s,
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, e);
                return;
            }
        };
        let found = preview.detections_mm.iter().flatten().count();
        ui.label(format!(
            "Rectified at {:.2} px/mm: {found} of {} markers detected, {} spurious candidates rejected",
            preview.px_per_mm,
            preview.nominal_mm.len(),
            preview.rejected_mm.len()
        ));
        let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::hover());
        let view = response.rect;
        let (w, h) = (
            preview.rectified.width() as f32,
            preview.rectified.height() as f32,
        );
        let scale = (view.width() / w).min(view.height() / h).max(0.01);
        let rect = Rect::from_center_size(view.center(), Vec2::new(w, h) * scale);
        painter.image(
            texture.id(),
            rect,
            Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
            Color32::WHITE,
        );
        let at = |plane: Vector2<f64>| {
            let q = preview.rectified_px(plane);
            rect.min + Vec2::new((q.x as f32 + 0.5) * scale, (q.y as f32 + 0.5) * scale)
        };
        let grey = Stroke::new(1.0, Color32::from_gray(150));
        let window = Stroke::new(1.0, Color32::from_rgba_unmultiplied(120, 160, 255, 110));
        let half = Vector2::repeat(preview.search_mm);
        for q in &preview.nominal_mm {
            cross(&painter, at(*q), 4.0, grey);
            let r = Rect::from_min_max(at(q - half), at(q + half));
            painter.rect_stroke(r, 0.0, window, egui::StrokeKind::Middle);
        }
        let green = Stroke::new(1.5, Color32::from_rgb(60, 200, 90));
        for d in preview.detections_mm.iter().flatten() {
            painter.circle_stroke(
                at(*d),
                (grid_radius(grid) * scale as f64 * preview.px_per_mm) as f32 + 2.0,
                green,
            );
        }
        let red = Stroke::new(1.5, Color32::from_rgb(230, 60, 50));
        for (q, _) in &preview.rejected_mm {
            let s = at(*q);
            painter.line_segment([s - Vec2::splat(4.0), s + Vec2::splat(4.0)], red);
            painter.line_segment([s + Vec2::new(-4.0, 4.0), s + Vec2::new(4.0, -4.0)], red);
        }
    }
}

/// The marker radius (mm), 1 mm when the rig gives none.
fn grid_radius(grid: &Grid) -> f64 {
    grid.marker_diameter_mm.map_or(1.0, |d| d / 2.0)
}
