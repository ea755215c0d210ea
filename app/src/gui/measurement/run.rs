//! Step 6 of the flow: the run, once the plan is checked and every view is picked.

use egui::Ui;
use oscilens_core::pipeline::session::{Session, SessionInput};

use super::{FlowCommand, MeasurementPanel, step_header};

impl MeasurementPanel {
    /// Draws step 6; the run to start, when asked.
    pub(super) fn run_step(
        &mut self,
        ui: &mut Ui,
        session: &Session,
        ready: bool,
        busy: bool,
    ) -> Option<FlowCommand> {
        let mut command = None;
        let single_target = matches!(session.input, SessionInput::Target(_));
        step_header(ui, "6. Run", self.run_error.clone());
        // After this frame's picks.
        let unpicked = session.input.cameras_without_clicks();
        let picked = !single_target || unpicked.is_empty();
        if single_target && ready && !picked {
            ui.label(format!("to pick: {}", unpicked.join(", ")));
        }
        if ui
            .add_enabled(
                ready && picked && !busy,
                egui::Button::new("Run: track and reconstruct"),
            )
            .clicked()
        {
            command = Some(FlowCommand::Run);
        }
        command
    }
}
