//! The Results tab and the exports: the dynamics report, the results files and PNGs
//! of the view.

use std::path::{Path, PathBuf};

use egui::Context;
use oscilens_core::pipeline::error_chain;
use oscilens_core::pipeline::session::SessionInput;

use super::chooser::{self, Mode, Request};
use super::worker::JobOutput;
use super::{OscilensApp, Tab};

impl OscilensApp {
    /// Writes the whole report — the reconstruction's files, the dynamics' CSV files,
    /// figures, UFF and summary — into `dir` on the worker.
    pub fn export_report(&mut self, ctx: &Context, dir: PathBuf) {
        let Some(processed) = &self.result else {
            self.log(true, "nothing to report yet");
            return;
        };
        let processed = processed.clone();
        let inputs: Vec<PathBuf> = match &self.session.input {
            SessionInput::Files { rig, tracks } => vec![rig.clone(), tracks.clone()],
            input => input.rig().map(Path::to_path_buf).into_iter().collect(),
        };
        self.start_job(ctx, "Export report", move |progress| {
            progress.update("reconstruction files", 0.0);
            oscilens_core::pipeline::files::write_reconstruction(&processed.reconstruction, &dir)?;
            oscilens_core::pipeline::session::run::write_grid_tracks(&processed, &dir)?;
            progress.update("dynamics report", 0.3);
            match &processed.dynamics {
                Ok(d) => {
                    let roles = ["rig", "tracks"];
                    let named: Vec<(&str, &Path)> = roles
                        .iter()
                        .copied()
                        .zip(inputs.iter().map(PathBuf::as_path))
                        .collect();
                    oscilens_core::dynamics::files::write_report(&d.result, &named, &dir)?;
                }
                // The files that stand, and why the dynamics are not among them.
                Err(why) => oscilens_core::dynamics::files::write_not_run(&dir, why)?,
            }
            progress.update("dynamics report", 1.0);
            Ok(JobOutput::Report(dir))
        });
    }

    pub(super) fn results_tab(&mut self, ui: &mut egui::Ui) {
        let busy = self.busy();
        let Some(processed) = self.result.take() else {
            ui.centered_and_justified(|ui| {
                ui.label(if busy {
                    "Working…"
                } else {
                    "No result yet: File > Open demo (Ctrl+D)"
                });
            });
            return;
        };
        let grid = (processed.rig.grid.rows, processed.rig.grid.cols);
        let outcome = match &processed.dynamics {
            Ok(d) => d,
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, format!("No dynamics: {e}"));
                if ui
                    .add_enabled(!busy, egui::Button::new("Find the frequency again"))
                    .clicked()
                {
                    self.session.dynamics.freq_hz = None;
                    self.result = Some(processed);
                    self.start_dynamics(ui.ctx());
                    return;
                }
                self.result = Some(processed);
                return;
            }
        };
        let command = match self.tab {
            Tab::Spectra => self.results.spectra_ui(ui, outcome, busy),
            Tab::Shapes => {
                self.results.shapes_ui(ui, outcome, grid);
                None
            }
            _ => self.results.comparison_ui(ui, outcome, busy),
        };
        self.result = Some(processed);
        let previous = self.session.dynamics.clone();
        match command {
            Some(super::results::ResultsCommand::SetFrequency(f)) => {
                self.session.dynamics.freq_hz = f
            }
            Some(super::results::ResultsCommand::SetReference(r)) => {
                self.session.dynamics.reference = r
            }
            None => return,
        }
        self.dynamics_before = Some(previous);
        self.start_dynamics(ui.ctx());
    }

    pub(super) fn report_dialog(&mut self, ctx: &Context) {
        chooser::open(
            ctx,
            chooser::id(super::menu::EXPORT_REPORT),
            Request::new(Mode::Folder, "Export the report to a folder").start(self.report_start()),
        );
    }

    /// Where the export choosers start: the last report's folder, or the session's.
    fn report_start(&self) -> Option<PathBuf> {
        self.report_dir.clone().or_else(|| {
            self.session_path
                .as_ref()
                .and_then(|p| p.parent())
                .map(Into::into)
        })
    }

    /// Opens the last report's folder in the system's file manager.
    pub(super) fn open_report_folder(&mut self) {
        let Some(dir) = self.report_dir.clone() else {
            return;
        };
        let opener = if cfg!(target_os = "macos") {
            "open"
        } else if cfg!(windows) {
            "explorer"
        } else {
            "xdg-open"
        };
        if let Err(e) = std::process::Command::new(opener).arg(&dir).spawn() {
            self.log(
                true,
                format!("cannot open {}: {opener}: {e}", dir.display()),
            );
        }
    }

    pub(super) fn export_dialog(&mut self, ctx: &Context) {
        chooser::open(
            ctx,
            chooser::id(super::menu::EXPORT_RESULTS),
            Request::new(Mode::Folder, "Export results to a folder").start(self.report_start()),
        );
    }

    /// Saves the central view (the 3D view or the plot, whichever tab is open) as a PNG
    /// once the renderer delivers the next frame.
    pub fn export_view_png(&mut self, ctx: &Context, path: PathBuf) {
        let Some(rect) = self.view_rect else {
            self.log(true, "nothing drawn yet to export");
            return;
        };
        let sender = self.exports.0.clone();
        let pixels_per_point = ctx.pixels_per_point();
        let repaint = ctx.clone();
        ctx.send_viewport_cmd(egui::ViewportCommand::Screenshot(
            egui::ScreenshotCallback::new(move |image| {
                let result = super::png_export::save_region(&image, rect, pixels_per_point, &path);
                let _ = sender.send((path, result));
                repaint.request_repaint();
            }),
        ));
    }

    pub(super) fn export_png_dialog(&mut self, ctx: &Context) {
        let name = if self.tab == Tab::TimeHistories {
            "time_histories.png"
        } else {
            "3d_view.png"
        };
        chooser::open(
            ctx,
            chooser::id(super::menu::EXPORT_PNG),
            Request::new(Mode::Save, "Export the view as PNG")
                .filter("PNG image", &["png"])
                .file_name(name)
                .start(self.report_start()),
        );
    }

    /// Writes the last result (`trajectories.csv`, `covariance.csv`, `summary.json`) into
    /// `dir`, the files `oscilens reconstruct` writes.
    pub fn export_results(&mut self, dir: &Path) {
        let Some(processed) = &self.result else {
            self.log(true, "nothing to export yet");
            return;
        };
        match oscilens_core::pipeline::files::write_reconstruction(&processed.reconstruction, dir) {
            Ok(()) => {
                self.session.results = Some(dir.to_path_buf());
                self.log(
                    false,
                    format!(
                        "exported trajectories.csv, covariance.csv, summary.json to {}",
                        dir.display()
                    ),
                );
            }
            Err(e) => self.log(true, format!("export failed: {}", error_chain(&e))),
        }
    }
}
