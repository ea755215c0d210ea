//! The track-quality tables: per camera and, for the camera shown, per marker — the
//! fraction of frames found, the mean NCC, the loss events (found in one frame,
//! not in the next) and the frames left out because a bright spot touched a marker; and for keypoints the lost fraction and mean NCC per point.

use egui::{RichText, Ui};
use oscilens_core::pipeline::session::points::CameraPoints;
use oscilens_core::track::quality::TrackQuality;

/// Below this found fraction a row is marked.
const WARN_FOUND: f64 = 0.99;

/// Draws the per-camera grid-tracking table.
pub fn camera_table(ui: &mut Ui, quality: &[(String, TrackQuality)]) {
    ui.strong("Grid track quality");
    egui::Grid::new("camera quality")
        .striped(true)
        .show(ui, |ui| {
            ui.label("camera");
            ui.label("found");
            ui.label("mean NCC");
            ui.label("losses");
            ui.label("spot");
            ui.end_row();
            for (name, q) in quality {
                let warn = q.overall_found_fraction() < WARN_FOUND || q.losses() > 0;
                ui.label(marked(ui, name.clone(), warn));
                ui.label(format!("{:.1} %", 100.0 * q.overall_found_fraction()));
                ui.label(format!("{:.3}", q.overall_mean_ncc()));
                ui.label(format!("{}", q.losses()));
                ui.label(format!("{}", q.spotted()))
                    .on_hover_text("positions left out: a bright spot touched the marker");
                ui.end_row();
            }
        });
}

/// Draws the per-marker table of the camera `shown`, scrolling.
pub fn marker_table(ui: &mut Ui, quality: &[(String, TrackQuality)], shown: &str) {
    let Some((_, q)) = quality.iter().find(|(n, _)| n == shown) else {
        return;
    };
    ui.add_space(6.0);
    ui.strong(format!("Markers of {shown} ({} frames)", q.frames));
    egui::ScrollArea::vertical()
        .id_salt("marker quality")
        .show(ui, |ui| {
            egui::Grid::new("marker quality")
                .striped(true)
                .show(ui, |ui| {
                    ui.label("marker");
                    ui.label("found");
                    ui.label("mean NCC");
                    ui.label("losses");
                    ui.label("spot");
                    ui.end_row();
                    for (j, m) in q.markers.iter().enumerate() {
                        let warn = q.found_fraction(j) < WARN_FOUND || m.losses > 0;
                        ui.label(marked(ui, format!("{j}"), warn));
                        ui.label(format!("{:.1} %", 100.0 * q.found_fraction(j)));
                        ui.label(format!("{:.3}", m.mean_ncc()));
                        ui.label(format!("{}", m.losses));
                        ui.label(format!("{}", m.spotted));
                        ui.end_row();
                    }
                });
        });
}

/// Draws the keypoint table of the camera `shown`, when it has tracks.
pub fn point_table(ui: &mut Ui, points: &[CameraPoints], shown: &str) {
    let Some(c) = points.iter().find(|c| c.camera == shown) else {
        return;
    };
    ui.add_space(6.0);
    ui.strong(format!("Keypoints of {shown} ({} frames)", c.tracks.len()));
    egui::Grid::new("point quality")
        .striped(true)
        .show(ui, |ui| {
            ui.label("point");
            ui.label("lost");
            ui.label("mean NCC");
            ui.end_row();
            let count = c.tracks.first().map_or(0, Vec::len);
            for k in 0..count {
                let track: Vec<_> = c.tracks.iter().filter_map(|f| f.get(k)).collect();
                let lost = track.iter().filter(|t| t.lost).count() as f64 / track.len() as f64;
                let kept: Vec<f64> = track
                    .iter()
                    .filter(|t| !t.lost)
                    .map(|t| t.quality)
                    .collect();
                let ncc = kept.iter().sum::<f64>() / kept.len().max(1) as f64;
                ui.label(marked(ui, format!("{}", k + 1), lost > 0.0));
                ui.label(format!("{:.1} %", 100.0 * lost));
                ui.label(format!("{ncc:.3}"));
                ui.end_row();
            }
        });
}

/// A table cell's text, in the warning colour when `warn`.
fn marked(ui: &Ui, text: String, warn: bool) -> RichText {
    let t = RichText::new(text);
    if warn {
        t.color(ui.visuals().warn_fg_color)
    } else {
        t
    }
}
