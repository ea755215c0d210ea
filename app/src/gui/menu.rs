//! The menu bar, the keyboard shortcuts, the file dialogs and the floating windows.

use egui::{Context, KeyboardShortcut};

use super::{
    OscilensApp, SHORTCUT_OPEN, SHORTCUT_OPEN_DEMO, SHORTCUT_PLAY, SHORTCUT_QUIT, SHORTCUT_SAVE,
    SceneDemo,
};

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
            self.save_dialog(false);
        }
        if pressed(&SHORTCUT_QUIT) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        if !ctx.egui_wants_keyboard_input() && pressed(&SHORTCUT_PLAY) {
            self.playing = !self.playing;
        }
    }

    pub(super) fn open_dialog(&mut self, ctx: &Context) {
        if let Some(path) = rfd::FileDialog::new()
            .add_filter("Oscilens session", &["json"])
            .pick_file()
        {
            self.open_session(ctx, &path);
        }
    }

    pub(super) fn save_dialog(&mut self, save_as: bool) {
        let path = match (&self.session_path, save_as) {
            (Some(p), false) => Some(p.clone()),
            _ => rfd::FileDialog::new()
                .add_filter("Oscilens session", &["json"])
                .set_file_name("session.json")
                .save_file(),
        };
        if let Some(path) = path {
            self.save_session(&path);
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
                    if let Some(folder) = rfd::FileDialog::new()
                        .set_title("Folder of the new measurement")
                        .pick_folder()
                    {
                        self.new_measurement(folder);
                    }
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
                    self.save_dialog(false);
                    ui.close();
                }
                if ui.button("Save as…").clicked() {
                    self.save_dialog(true);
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
                    self.export_dialog();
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
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut self.session.view.dark, "Dark theme");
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
                    (SHORTCUT_QUIT, "Quit"),
                    (SHORTCUT_PLAY, "Play / pause"),
                ] {
                    ui.label(format!("{:<12} {what}", ctx.format_shortcut(&s)));
                }
            });
    }
}
