//! Step 1 of the flow: the cameras and their recordings (typed, browsed or dropped).

use std::path::PathBuf;

use egui::Ui;
use oscilens_core::pipeline::plan::{
    MAX_CAMERAS, MeasurementPlan, PlannedCamera, RecordingInfo, Workflow,
};

use super::MeasurementPanel;
use crate::gui::chooser::{self, Mode, Request};
use crate::gui::fields::{
    browse_button, committed_text, field_error, field_rect, number_field, path_field,
};

impl MeasurementPanel {
    pub(super) fn recordings_ui(&mut self, ui: &mut Ui, plan: &mut MeasurementPlan) {
        let mut remove = None;
        for (k, c) in plan.cameras.iter_mut().enumerate() {
            ui.horizontal(|ui| {
                let (_, name) = committed_text(
                    ui,
                    ("camera name", k),
                    &c.name,
                    ("name", 60.0),
                    &format!("camera {} name", k + 1),
                );
                if let Some(name) = name.filter(|n| !n.trim().is_empty()) {
                    c.name = name.trim().to_string();
                }
                path_field(
                    ui,
                    ("recording", k),
                    &mut c.recording,
                    ("recording: folder, video or events", 220.0),
                    &format!("{} recording", c.name),
                );
                let browse = browse_button(ui, &format!("Choose {}'s recording", c.name));
                if let Some(p) = chooser::pick_one(ui.ctx(), browse, ("recording", k), || {
                    Request::new(Mode::FileOrFolder, format!("{}: its recording", c.name))
                        .start(c.recording.clone())
                }) {
                    c.recording = Some(p);
                }
                if ui
                    .button("Remove")
                    .on_hover_text("Remove the camera")
                    .clicked()
                {
                    remove = Some(k);
                }
            });
            match self
                .probes
                .get_mut(k)
                .map(|p| (&p.info, &p.first_frame, &mut p.texture))
            {
                Some((Some(Ok(info)), first, texture)) => {
                    let text = format!("  {}", info.describe());
                    match first {
                        Some(image) => {
                            let texture = texture.get_or_insert_with(|| {
                                super::super::tracking::frames::grey_texture(
                                    ui.ctx(),
                                    &format!("first frame of {}", c.name),
                                    image,
                                )
                            });
                            egui::CollapsingHeader::new(text)
                                .id_salt(("first frame", k))
                                .show(ui, |ui| {
                                    let size = texture.size_vec2();
                                    let scale = (240.0 / size.x).min(1.0);
                                    ui.image((texture.id(), size * scale))
                                        .on_hover_text(format!("{}: first frame", c.name));
                                });
                        }
                        None => {
                            ui.label(text);
                        }
                    }
                }
                // Said once, on the step's list of problems.
                Some((Some(Err(_)), ..)) => {}
                _ if c.recording.is_some() => {
                    ui.label("  reading…");
                }
                _ => {}
            }
        }
        if let Some(k) = remove {
            plan.cameras.remove(k);
            self.probes.clear();
        }
        ui.horizontal(|ui| {
            if ui
                .add_enabled(
                    plan.cameras.len() < MAX_CAMERAS,
                    egui::Button::new("Add camera"),
                )
                .clicked()
            {
                add_camera(plan, None);
            }
            ui.label("or drop recordings on the window");
        });
        let no_rate = self
            .probes
            .iter()
            .any(|p| matches!(&p.info, Some(Ok(RecordingInfo::Frames(v))) if v.fps.is_none()));
        if no_rate {
            ui.horizontal(|ui| {
                ui.label("Frame rate (not in the files):");
                number_field(
                    ui,
                    "flow frame rate",
                    &mut plan.fps,
                    ("frames/s", 80.0),
                    "frame rate (frames/s)",
                    |f| {
                        if f > 0.0 && f.is_finite() {
                            Ok(())
                        } else {
                            Err(format!(
                                "the frame rate is a positive number of frames/s, not {f}"
                            ))
                        }
                    },
                );
                ui.label("frames/s");
            });
            field_error(ui, "flow frame rate");
        }
    }
}

/// A file dropped at `at` (points): on a camera's recording field, that camera's
/// recording; on its calibration field, its calibration (a stereo file's left side, or
/// its right side where the camera before has the left); elsewhere as [`drop_file`].
pub fn drop_file_at(
    ctx: &egui::Context,
    plan: &mut MeasurementPlan,
    path: PathBuf,
    at: Option<egui::Pos2>,
) -> Result<(), String> {
    use oscilens_core::pipeline::plan::CalibrationSource;
    use oscilens_core::pipeline::rig_files::Side;
    let on = |id: (&str, usize)| {
        at.zip(field_rect(ctx, id))
            .is_some_and(|(p, rect)| rect.contains(p))
    };
    let n = plan.cameras.len();
    if let Some(k) = (0..n).find(|&k| on(("recording", k))) {
        plan.cameras[k].recording = Some(path);
        return Ok(());
    }
    let Some(k) = (0..n).find(|&k| on(("calibration file", k))) else {
        return drop_file(plan, path);
    };
    let sources = oscilens_core::pipeline::plan::calibrations_in(&path)
        .map_err(|e| oscilens_core::pipeline::error_chain(&e))?;
    let left_before = k > 0
        && matches!(
            &plan.cameras[k - 1].calibration,
            Some(CalibrationSource::Stereo { path: p, side: Side::Left }) if *p == path
        );
    let source = match sources.len() {
        2 if left_before => sources.into_iter().nth(1),
        _ => sources.into_iter().next(),
    };
    plan.cameras[k].calibration = source;
    Ok(())
}

/// A file dropped on the window: a camera or stereo file calibrates the first cameras
/// without a calibration (a stereo file two of them, left then right; a single
/// target's cameras, whatever they had); anything else is a new camera's recording.
pub fn drop_file(plan: &mut MeasurementPlan, path: PathBuf) -> Result<(), String> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if !oscilens_core::pipeline::plan::CALIBRATION_EXTENSIONS.contains(&ext.as_str()) {
        if plan.cameras.len() >= MAX_CAMERAS {
            return Err(format!(
                "{}: a measurement has at most {MAX_CAMERAS} cameras",
                path.display()
            ));
        }
        add_camera(plan, Some(path));
        return Ok(());
    }
    let sources = oscilens_core::pipeline::plan::calibrations_in(&path)
        .map_err(|e| oscilens_core::pipeline::error_chain(&e))?;
    // A single target's stereo file calibrates its one side-by-side recording, or
    // its left and right recordings.
    if matches!(plan.workflow, Workflow::SingleTarget { .. }) {
        for (camera, source) in plan.cameras.iter_mut().zip(sources) {
            camera.calibration = Some(source);
        }
        return Ok(());
    }
    let mut free = plan.cameras.iter_mut().filter(|c| c.calibration.is_none());
    for source in sources {
        let camera = free.next().ok_or_else(|| {
            format!(
                "{}: every camera already has its calibration",
                path.display()
            )
        })?;
        camera.calibration = Some(source);
    }
    Ok(())
}

/// Adds a camera named after its position (cam1, cam2, …), with `recording`.
pub fn add_camera(plan: &mut MeasurementPlan, recording: Option<PathBuf>) {
    if plan.cameras.len() >= MAX_CAMERAS {
        return;
    }
    let name = (1..)
        .map(|k| format!("cam{k}"))
        .find(|n| plan.cameras.iter().all(|c| &c.name != n))
        .expect("a free name");
    plan.cameras.push(PlannedCamera {
        name,
        recording,
        calibration: None,
    });
}
