//! The menu bar, the keyboard shortcuts, the file dialogs and the floating windows.

use egui::{Context, KeyboardShortcut};

use super::chooser::{self, Mode, Request};

use super::{
    OscilensApp, SHORTCUT_OPEN, SHORTCUT_OPEN_DEMO, SHORTCUT_PLAY, SHORTCUT_QUIT, SHORTCUT_SAVE,
    SHORTCUT_SIDE_PANEL, SceneDemo,
};

/// The menu's choosers, by name.
const OPEN_SESSION: &str = "open session";
const SAVE_SESSION: &str = "save session";
pub(super) const EXPORT_REPORT: &str = "export report";
pub(super) const EXPORT_RESULTS: &str = "export results";
pub(super) const EXPORT_PNG: &str = "export png";

impl OscilensApp {
    pub(super) fn shortcuts(&mut self, ctx: &Context) {
        let pressed = |s: &KeyboardShortcut| ctx.input_mut(|i| i.consume_shortcut(s));
        if pressed(&SHORTCUT_OPEN_DEMO) {
            self.open_demo(ctx);
        }
        if pressed(&SHORTCUT_OPEN) {
            self.open_dialog(ctx);
        }
        if pressed(&SHORTCUT_SAVE) {
            self.save_dialog(ctx, false);
        }
        if pressed(&SHORTCUT_SIDE_PANEL) {
            self.side_panel = !self.side_panel;
        }
        if pressed(&SHORTCUT_QUIT) {
            self.quit(ctx);
        }
        if !ctx.egui_wants_keyboard_input() && pressed(&SHORTCUT_PLAY) {
            self.playing = !self.playing;
        }
    }

    /// Closes the window (the session is saved as the user left it: autosaved flows,
    /// or what File > Save wrote).
    pub fn quit(&mut self, ctx: &Context) {
        self.quit_requested = true;
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }

    pub(super) fn open_dialog(&mut self, ctx: &Context) {
        let start = self
            .session_path
            .as_ref()
            .and_then(|p| p.parent())
            .map(Into::into);
        chooser::open(
            ctx,
            chooser::id(OPEN_SESSION),
            Request::new(Mode::File, "Open a session")
                .filter("Oscilens session", &["json"])
                .start(start),
        );
    }

    pub(super) fn save_dialog(&mut self, ctx: &Context, save_as: bool) {
        match (&self.session_path, save_as) {
            (Some(p), false) => self.save_session(&p.clone()),
            _ => chooser::open(
                ctx,
                chooser::id(SAVE_SESSION),
                Request::new(Mode::Save, "Save the session")
                    .filter("Oscilens session", &["json"])
                    .file_name("session.json"),
            ),
        }
    }

    /// Acts on the paths the menu's choosers gave, and logs what went wrong choosing.
    pub(super) fn menu_choices(&mut self, ctx: &Context) {
        for e in chooser::take_messages(ctx) {
            self.log(true, e);
        }
        let one =
            |name: &str| chooser::take(ctx, chooser::id(name)).and_then(|p| p.into_iter().next());
        if let Some(path) = one(OPEN_SESSION) {
            self.open_session(ctx, &path);
        }
        if let Some(path) = one(SAVE_SESSION) {
            self.save_session(&path);
        }
        if let Some(dir) = one(EXPORT_REPORT) {
            self.export_report(ctx, dir);
        }
        if let Some(dir) = one(EXPORT_RESULTS) {
            self.export_results(&dir);
        }
        if let Some(path) = one(EXPORT_PNG) {
            self.export_view_png(ctx, path);
        }
    }

    pub(super) fn menu_bar(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("New").clicked() {
                    self.new_session();
                    ui.close();
                }
                ui.menu_button("Demos", |ui| {
                    if ui.button("Beam with four cameras").clicked() {
                        self.open_demo(ui.ctx());
                        ui.close();
                    }
                    if ui.button("Rigid body (stereo pair)").clicked() {
                        self.open_scene_demo(ui.ctx(), SceneDemo::RigidBody);
                        ui.close();
                    }
                    if ui
                        .button("Moving platform (two stereo pairs, audio sync)")
                        .clicked()
                    {
                        self.open_scene_demo(ui.ctx(), SceneDemo::MovingPlatform);
                        ui.close();
                    }
                    if ui
                        .button("One target (side-by-side stereo camera, laser)")
                        .clicked()
                    {
                        self.open_scene_demo(ui.ctx(), SceneDemo::Binocular);
                        ui.close();
                    }
                });
                if ui.button("New measurement…").clicked() {
                    self.new_measurement(None);
                    ui.close();
                }
                if ui
                    .add(
                        egui::Button::new("Open…")
                            .shortcut_text(ui.ctx().format_shortcut(&SHORTCUT_OPEN)),
                    )
                    .clicked()
                {
                    self.open_dialog(ui.ctx());
                    ui.close();
                }
                if ui
                    .add(
                        egui::Button::new("Save")
                            .shortcut_text(ui.ctx().format_shortcut(&SHORTCUT_SAVE)),
                    )
                    .clicked()
                {
                    self.save_dialog(ui.ctx(), false);
                    ui.close();
                }
                if ui.button("Save as…").clicked() {
                    self.save_dialog(ui.ctx(), true);
                    ui.close();
                }
                if ui
                    .add(
                        egui::Button::new("Open demo")
                            .shortcut_text(ui.ctx().format_shortcut(&SHORTCUT_OPEN_DEMO)),
                    )
                    .clicked()
                {
                    self.open_demo(ui.ctx());
                    ui.close();
                }
                if ui
                    .add_enabled(
                        !self.busy(),
                        egui::Button::new("Export results (CSV, JSON)…"),
                    )
                    .clicked()
                {
                    self.export_dialog(ui.ctx());
                    ui.close();
                }
                if ui
                    .add_enabled(
                        !self.busy() && self.result.is_some(),
                        egui::Button::new("Export report…"),
                    )
                    .clicked()
                {
                    self.report_dialog(ui.ctx());
                    ui.close();
                }
                if self.report_dir.is_some() && ui.button("Open the report folder").clicked() {
                    self.open_report_folder();
                    ui.close();
                }
                if ui
                    .add_enabled(
                        self.scene.is_some(),
                        egui::Button::new("Export view as PNG…"),
                    )
                    .clicked()
                {
                    self.export_png_dialog(ui.ctx());
                    ui.close();
                }
                if !self.recent.is_empty() {
                    ui.separator();
                    ui.label("Recent sessions");
                    for path in self.recent.clone() {
                        if ui.button(path.display().to_string()).clicked() {
                            self.open_session(ui.ctx(), &path);
                            ui.close();
                        }
                    }
                }
                ui.separator();
                if ui
                    .add(
                        egui::Button::new("Quit")
                            .shortcut_text(ui.ctx().format_shortcut(&SHORTCUT_QUIT)),
                    )
                    .clicked()
                {
                    self.quit(ui.ctx());
                }
            });
            ui.menu_button("View", |ui| {
                let side = ui.add(
                    egui::Button::selectable(self.side_panel, "Side panel")
                        .shortcut_text(ui.ctx().format_shortcut(&SHORTCUT_SIDE_PANEL)),
                );
                if side.clicked() {
                    self.side_panel = !self.side_panel;
                    ui.close();
                }
                ui.checkbox(&mut self.session.view.dark, "Dark theme");
                let mut system = chooser::system_dialogs(ui.ctx());
                if ui
                    .checkbox(&mut system, "System file dialogs")
                    .on_hover_text(
                        "The desktop's file dialog (XDG portal or zenity on Linux); off: Oscilens's own chooser",
                    )
                    .changed()
                {
                    chooser::set_system_dialogs(ui.ctx(), system);
                }
            });
            ui.menu_button("Help", |ui| {
                if ui.button("About").clicked() {
                    self.show_about = true;
                    ui.close();
                }
                if ui.button("Keyboard shortcuts").clicked() {
                    self.show_shortcuts = true;
                    ui.close();
                }
            });
        });
    }

    pub(super) fn windows(&mut self, ctx: &Context) {
        egui::Window::new("About Oscilens")
            .open(&mut self.show_about)
            .show(ctx, |ui| {
                ui.label(format!("Oscilens {}", env!("CARGO_PKG_VERSION")));
                ui.label("Non-contact vibration measurement with cameras.");
            });
        egui::Window::new("Keyboard shortcuts")
            .open(&mut self.show_shortcuts)
            .show(ctx, |ui| {
                for (s, what) in [
                    (SHORTCUT_OPEN_DEMO, "Open demo"),
                    (SHORTCUT_OPEN, "Open session"),
                    (SHORTCUT_SAVE, "Save session"),
                    (SHORTCUT_SIDE_PANEL, "Show / hide the side panel"),
                    (SHORTCUT_QUIT, "Quit"),
                    (SHORTCUT_PLAY, "Play / pause"),
                ] {
                    ui.label(format!("{:<12} {what}", ctx.format_shortcut(&s)));
                }
            });
    }
}
