//! Step 2 of the flow: each camera's calibration (a camera file, or one side of a
//! stereo file), or the Calibration tab to make one.

use std::path::{Path, PathBuf};

use egui::Ui;
use oscilens_core::pipeline::plan::{CalibrationSource, MeasurementPlan};
use oscilens_core::pipeline::rig_files::Side;

use crate::gui::chooser::{self, Mode, Request};
use crate::gui::fields::{browse_button, committed_text};

/// Each camera's calibration source; a camera whose "from the Calibration tab" was
/// clicked.
pub(super) fn calibration_ui(ui: &mut Ui, plan: &mut MeasurementPlan) -> Option<usize> {
    let mut from_tab = None;
    for (k, c) in plan.cameras.iter_mut().enumerate() {
        ui.horizontal(|ui| {
            ui.label(&c.name);
            let (mut text, mut kind) = match &c.calibration {
                None => (String::new(), 0),
                Some(CalibrationSource::Camera { path }) => (path.display().to_string(), 0),
                Some(CalibrationSource::Stereo {
                    path,
                    side: Side::Left,
                }) => (path.display().to_string(), 1),
                Some(CalibrationSource::Stereo {
                    path,
                    side: Side::Right,
                }) => (path.display().to_string(), 2),
            };
            let before = (text.clone(), kind);
            egui::ComboBox::from_id_salt(("calibration kind", k))
                .width(110.0)
                .selected_text(["camera file", "stereo: left", "stereo: right"][kind])
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut kind, 0, "camera file");
                    ui.selectable_value(&mut kind, 1, "stereo: left");
                    ui.selectable_value(&mut kind, 2, "stereo: right");
                });
            let (_, typed) = committed_text(
                ui,
                ("calibration file", k),
                &text,
                (".json, .yml, .xml", 180.0),
                &format!("{} calibration", c.name),
            );
            if let Some(t) = typed {
                text = t.trim().to_string();
            }
            let browse = browse_button(ui, &format!("Choose {}'s camera or stereo file", c.name));
            if let Some(p) = chooser::pick_one(ui.ctx(), browse, ("calibration file", k), || {
                Request::new(Mode::File, format!("{}: its camera or stereo file", c.name))
                    .filter("camera or stereo file", &["json", "yml", "yaml", "xml"])
            }) {
                text = p.display().to_string();
            }
            if ui.button("From the Calibration tab").clicked() {
                from_tab = Some(k);
            }
            if (text.clone(), kind) != before {
                let path = PathBuf::from(&text);
                c.calibration = (!text.is_empty()).then_some(match kind {
                    0 => CalibrationSource::Camera { path },
                    1 => CalibrationSource::Stereo {
                        path,
                        side: Side::Left,
                    },
                    _ => CalibrationSource::Stereo {
                        path,
                        side: Side::Right,
                    },
                });
            }
        });
    }
    from_tab
}

/// Where the Calibration tab's result for camera `name` is saved.
pub fn camera_file_path(folder: &Path, name: &str) -> PathBuf {
    folder.join(format!("{name}_camera.json"))
}
