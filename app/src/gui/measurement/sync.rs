//! Step 5 of the flow: the event cameras' sync check (run on a thread of its own) and
//! the frame cameras' sound.

use std::path::PathBuf;

use egui::Ui;
use oscilens_core::pipeline::session::{Session, SessionInput};

use super::{FlowCommand, MeasurementPanel, step_header};

impl MeasurementPanel {
    /// Draws step 5; the sync check to start, when asked.
    pub(super) fn sync_step(
        &mut self,
        ui: &mut Ui,
        session: &mut Session,
        ready: bool,
    ) -> Option<FlowCommand> {
        let mut command = None;
        let single_target = matches!(session.input, SessionInput::Target(_));
        step_header(ui, "5. Sync", None::<String>);
        if ready && sync_ui(ui, session, self.sync_running) {
            command = Some(FlowCommand::SyncEvents);
        }
        if !self.events()
            && !single_target
            && let Some(plan) = session.plan.as_mut()
        {
            ui.checkbox(
                &mut plan.audio_sync,
                "Synchronise by the cameras' sound (claps at the start)",
            )
            .on_hover_text(
                "Each camera's MP4/MOV sound, or a WAV file of the recording's name beside it; the offsets found replace those above",
            );
        }
        for note in &self.sync_notes {
            ui.colored_label(ui.visuals().warn_fg_color, note);
        }
        command
    }
}

/// The clock offsets: frame cameras' offsets (µs) in the settings, event cameras'
/// lags in the input; true when the sync check is asked for.
pub(super) fn sync_ui(ui: &mut Ui, session: &mut Session, running: bool) -> bool {
    let mut run = false;
    match &mut session.input {
        SessionInput::Events { cameras, .. } => {
            for c in cameras.iter_mut() {
                ui.horizontal(|ui| {
                    ui.label(format!("{} lag", c.camera));
                    ui.add(
                        egui::DragValue::new(&mut c.lag_us)
                            .update_while_editing(false)
                            .speed(1.0)
                            .suffix(" µs"),
                    );
                });
            }
            let label = if running {
                "Sync check running…"
            } else {
                "Find the lags (sync check)"
            };
            run = ui
                .add_enabled(cameras.len() >= 2 && !running, egui::Button::new(label))
                .on_hover_text("Brightness reversals of every camera against the first")
                .clicked();
        }
        SessionInput::Frames { cameras, .. } | SessionInput::Keypoints { cameras, .. } => {
            for c in cameras.iter() {
                let offset = session
                    .settings
                    .clock_offsets_us
                    .entry(c.camera.clone())
                    .or_insert(0.0);
                ui.horizontal(|ui| {
                    ui.label(format!("{} offset", c.camera));
                    ui.add(
                        egui::DragValue::new(offset)
                            .update_while_editing(false)
                            .speed(1.0)
                            .suffix(" µs"),
                    );
                });
            }
            session.settings.clock_offsets_us.retain(|_, v| *v != 0.0);
            ui.label("A frame exposed late by a fraction of a frame: its tracks are interpolated to the first camera's times.");
        }
        _ => {}
    }
    run
}

/// The recordings of an events session, in its order.
pub fn event_recordings(input: &SessionInput) -> Vec<PathBuf> {
    match input {
        SessionInput::Events { cameras, .. } => {
            cameras.iter().map(|c| c.recording.clone()).collect()
        }
        _ => Vec::new(),
    }
}
