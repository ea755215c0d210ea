//! The status bar (progress, Cancel, notifications), the time controls and the log.

use oscilens_core::pipeline::session::SessionInput;

use super::{NOTIFICATION_SECS, OscilensApp, Tab};

impl OscilensApp {
    pub(super) fn status_bar(&mut self, ui: &mut egui::Ui) {
        // The last message on a line of its own above the status, always there (empty
        // when there is none) so that the status row and its Cancel never move; a
        // message longer than the window is cut with its whole text on hover and in
        // the Log.
        let message = self
            .notification
            .as_ref()
            .filter(|(_, _, at)| at.elapsed().as_secs() < NOTIFICATION_SECS);
        match message {
            Some((text, error, _)) => {
                let colour = if *error {
                    ui.visuals().error_fg_color
                } else {
                    ui.visuals().text_color()
                };
                ui.add(egui::Label::new(egui::RichText::new(text).color(colour)).truncate())
                    .on_hover_text(text);
                ui.ctx()
                    .request_repaint_after(std::time::Duration::from_secs(NOTIFICATION_SECS));
            }
            None => {
                ui.label(" ");
            }
        }
        ui.horizontal(|ui| {
            let mut cancel = false;
            if let Some(w) = &self.worker {
                let s = &w.status;
                ui.label(format!("{} — {}", s.title, s.stage));
                ui.add(
                    egui::ProgressBar::new(s.fraction as f32)
                        .desired_width(220.0)
                        .show_percentage(),
                );
                let eta = s.stage_eta_s().map_or(String::new(), |eta| {
                    format!(", about {eta:.0} s left in this stage")
                });
                ui.label(format!(
                    "{:.1} s elapsed{eta}",
                    s.started.elapsed().as_secs_f64()
                ));
                cancel = ui.button("Cancel").clicked();
            } else if let Some(scene) = &self.scene {
                // The bundle adjustment's RMS where one ran, else the reprojection's.
                let adjusted = matches!(
                    self.session.input,
                    SessionInput::Demo
                        | SessionInput::Files { .. }
                        | SessionInput::Frames { .. }
                        | SessionInput::Events { .. }
                );
                ui.label(format!(
                    "Ready — {} markers, {} frames, {} {:.4} px",
                    scene.markers,
                    scene.frames(),
                    if adjusted {
                        "full BA RMS"
                    } else {
                        "reprojection RMS"
                    },
                    scene.full_rms_px
                ));
            } else {
                ui.label("Ready");
            }
            if cancel {
                self.cancel();
            }
        });
    }

    pub(super) fn time_controls(&mut self, ui: &mut egui::Ui) {
        let Some(scene) = &self.scene else { return };
        let duration = scene.duration_s();
        let frame = scene.frame_at(self.time_s);
        let frames = scene.frames();
        ui.horizontal(|ui| {
            if ui
                .button(if self.playing { "Pause" } else { "Play" })
                .clicked()
            {
                self.playing = !self.playing;
            }
            ui.add(
                egui::Slider::new(&mut self.time_s, 0.0..=duration)
                    .suffix(" s")
                    .max_decimals(4)
                    .text("time"),
            );
            ui.label(format!("frame {frame} of {frames}"));
            let freq = self.result.as_ref().and_then(|p| p.dynamics.as_ref().ok());
            if let (Some(d), true) = (freq, self.shape_scene.is_some() && self.tab == Tab::View3d) {
                let label = format!("deflection shape at {:.3} Hz", d.result.freq_hz);
                ui.checkbox(&mut self.show_shape, label);
            }
            ui.add(
                egui::Slider::new(&mut self.playback_speed, 0.001..=1.0)
                    .logarithmic(true)
                    .suffix("×")
                    .text("playback speed"),
            );
        });
    }

    pub(super) fn log_tab(&mut self, ui: &mut egui::Ui) {
        egui::ScrollArea::vertical()
            .stick_to_bottom(true)
            .show(ui, |ui| {
                for line in &self.log {
                    let text = format!("[{:8.2} s] {}", line.at_s, line.text);
                    if line.error {
                        ui.colored_label(ui.visuals().error_fg_color, text);
                    } else {
                        ui.label(text);
                    }
                }
            });
    }
}
