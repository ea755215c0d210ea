//! Step 4 of the flow: the clicks (a grid's four corners, keypoints, a stereo target's
//! picks), checked by the core's plan.

use egui::Ui;
use oscilens_core::pipeline::plan::MeasurementPlan;
use oscilens_core::pipeline::session::{Session, SessionInput};

use super::{FlowCommand, MeasurementPanel, step_header};

impl MeasurementPanel {
    /// Checks the corner clicks of a grid measurement against the rig (a homography
    /// from each camera's four clicks); the first camera whose clicks do not fit.
    pub fn check_clicks(&mut self, session: &Session) -> bool {
        let Some(Ok(rig)) = &self.checked else {
            return false;
        };
        self.clicks_error = MeasurementPlan::check_clicks(rig, &session.input)
            .err()
            .map(|e| e.what);
        self.clicks_error.is_none()
    }

    /// Draws step 4; the Tracking tab to open, when asked.
    pub(super) fn clicks_step(
        &mut self,
        ui: &mut Ui,
        session: &mut Session,
        ready: bool,
    ) -> Option<FlowCommand> {
        let mut command = None;
        if self.clicks_error.is_some() {
            // Checked again as the clicks are made: the message goes once they fit.
            self.check_clicks(session);
        }
        step_header(ui, "4. Clicks", self.clicks_error.clone());
        let without: Vec<String> = session
            .input
            .cameras_without_clicks()
            .into_iter()
            .map(String::from)
            .collect();
        let single_target = matches!(session.input, SessionInput::Target(_));
        if !ready {
            ui.label("After steps 1–3.");
        } else if single_target {
            self.target_picks.ui(ui, &mut session.input);
        } else if matches!(session.input, SessionInput::Keypoints { .. }) {
            ui.label("Pick the same keypoints, in the same order, in every camera.");
        } else if matches!(session.input, SessionInput::Platform(_)) {
            ui.label(
                "Pick the reference points in cameras 1–2 and the structure's points in cameras 3–4, the same order within a pair (the Tracking tab shows one pair at a time).",
            );
        } else if without.is_empty() {
            ui.label("done: every camera's four corners clicked");
        } else {
            ui.label(format!("to click: {}", without.join(", ")));
        }
        if !single_target
            && ui
                .add_enabled(
                    ready,
                    egui::Button::new("Click on the frames (Tracking tab)"),
                )
                .clicked()
        {
            command = Some(FlowCommand::OpenTracking);
        }
        command
    }
}
