//! The in-app file and folder chooser: a path field (typed paths open on Enter),
//! Up and Home, the recent folders, the folder's entries (folders first, files by the
//! request's filter). Written here because `egui-file-dialog` (0.15, the newest) is
//! built on egui 0.36, not the workbench's 0.37; this one needs no more than `std::fs`.

use std::path::{Path, PathBuf};

use egui::{Context, Id, Key, RichText};

use super::{Mode, Request};

/// The recent folders' column (points).
const RECENT_WIDTH: f32 = 150.0;

/// What the chooser did this frame.
pub(super) enum Outcome {
    /// Still open.
    Open,
    /// Closed without a choice.
    Cancelled,
    /// Closed with these paths.
    Chosen(Vec<PathBuf>),
}

/// One entry of the folder shown.
struct Entry {
    name: String,
    path: PathBuf,
    is_dir: bool,
}

/// The chooser's state while it is on screen.
pub(super) struct InApp {
    id: Id,
    request: Request,
    /// The folder shown.
    dir: PathBuf,
    /// The path field: the folder shown, or what is selected or typed.
    path_text: String,
    /// The file name (saving).
    file_name: String,
    /// The folder's entries, or why it cannot be listed.
    entries: Result<Vec<Entry>, String>,
    /// Files selected (Files mode: several).
    selected: Vec<PathBuf>,
    /// Show every file, not only the filter's.
    all_files: bool,
    /// Why the last choice was refused.
    error: Option<String>,
}

impl InApp {
    /// A chooser for `request`, showing `start` (a folder, or a file's folder).
    pub(super) fn new(id: Id, request: Request, start: PathBuf) -> Self {
        let dir = if start.is_dir() {
            start
        } else {
            start
                .parent()
                .filter(|p| p.is_dir())
                .map(Path::to_path_buf)
                .unwrap_or_else(|| std::env::current_dir().unwrap_or_default())
        };
        let file_name = request.file_name.clone().unwrap_or_default();
        let mut chooser = Self {
            id,
            request,
            dir: PathBuf::new(),
            path_text: String::new(),
            file_name,
            entries: Ok(Vec::new()),
            selected: Vec::new(),
            all_files: false,
            error: None,
        };
        chooser.go_to(dir);
        chooser
    }

    /// The asking button's id.
    pub(super) fn id(&self) -> Id {
        self.id
    }

    fn go_to(&mut self, dir: PathBuf) {
        self.entries = list(&dir);
        self.path_text = dir.display().to_string();
        self.dir = dir;
        self.selected.clear();
        self.error = None;
    }

    fn shows(&self, e: &Entry) -> bool {
        if !e.is_dir && self.request.mode == Mode::Folder {
            return false;
        }
        if e.is_dir || self.all_files {
            return !e.name.starts_with('.');
        }
        match &self.request.filter {
            None => !e.name.starts_with('.'),
            Some((_, extensions)) => {
                let ext = Path::new(&e.name)
                    .extension()
                    .and_then(|x| x.to_str())
                    .map(str::to_ascii_lowercase)
                    .unwrap_or_default();
                extensions.contains(&ext)
            }
        }
    }

    /// Draws the chooser.
    pub(super) fn ui(&mut self, ctx: &Context, recent: &[PathBuf]) -> Outcome {
        let mut outcome = Outcome::Open;
        let mut open = true;
        let screen = ctx.content_rect();
        egui::Window::new(RichText::new(&self.request.title).strong())
            .id(Id::unique("oscilens in-app chooser"))
            .open(&mut open)
            .collapsible(false)
            .resizable(true)
            .default_width(620.0)
            .max_size(screen.size() - egui::vec2(40.0, 60.0))
            .anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0])
            .show(ctx, |ui| outcome = self.contents(ui, recent));
        if !open || ctx.input(|i| i.key_pressed(Key::Escape)) {
            return Outcome::Cancelled;
        }
        outcome
    }

    fn contents(&mut self, ui: &mut egui::Ui, recent: &[PathBuf]) -> Outcome {
        let mut go = None;
        ui.horizontal(|ui| {
            if ui.button("Up").on_hover_text("The folder above").clicked()
                && let Some(up) = self.dir.parent()
            {
                go = Some(up.to_path_buf());
            }
            if ui.button("Home").clicked()
                && let Some(home) = std::env::var_os("HOME")
            {
                go = Some(PathBuf::from(home));
            }
            let label = ui.label("Path:");
            let field = ui
                .add(
                    egui::TextEdit::singleline(&mut self.path_text)
                        .id(Id::unique("oscilens in-app chooser path"))
                        .hint_text("type a path, then Enter")
                        .desired_width(f32::INFINITY),
                )
                .labelled_by(label.id);
            if field.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter)) {
                go = self.typed(go.take());
            }
        });
        if let Some(dir) = go.take() {
            self.go_to(dir);
        }
        let mut choose_now = false;
        ui.horizontal_top(|ui| {
            let height = 240.0;
            ui.allocate_ui_with_layout(
                egui::vec2(RECENT_WIDTH, height),
                egui::Layout::top_down(egui::Align::Min),
                |ui| {
                    ui.set_width(RECENT_WIDTH);
                    ui.label(RichText::new("Recent folders").small());
                    egui::ScrollArea::vertical()
                        .id_salt("chooser recent")
                        .max_height(height)
                        .show(ui, |ui| {
                            for f in recent {
                                let name = f.file_name().map_or(f.display().to_string(), |n| {
                                    n.to_string_lossy().into()
                                });
                                if ui
                                    .selectable_label(*f == self.dir, name)
                                    .on_hover_text(f.display().to_string())
                                    .clicked()
                                {
                                    go = Some(f.clone());
                                }
                            }
                        });
                },
            );
            ui.add_space(8.0);
            ui.allocate_ui_with_layout(
                egui::vec2(ui.available_width(), height),
                egui::Layout::top_down(egui::Align::Min),
                |ui| choose_now = self.entries_ui(ui, &mut go),
            );
        });
        if let Some(dir) = go {
            self.go_to(dir);
        }
        if let Some((name, extensions)) = &self.request.filter {
            ui.horizontal(|ui| {
                ui.label(format!("Showing {name} (.{})", extensions.join(", .")));
                ui.checkbox(&mut self.all_files, "every file");
            });
        }
        if self.request.mode == Mode::Save {
            ui.horizontal(|ui| {
                let label = ui.label("File name:");
                ui.add(egui::TextEdit::singleline(&mut self.file_name))
                    .labelled_by(label.id);
            });
        }
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        let mut outcome = Outcome::Open;
        ui.horizontal(|ui| {
            if ui.button("Cancel").clicked() {
                outcome = Outcome::Cancelled;
            }
            let ok = match self.request.mode {
                Mode::File | Mode::Files | Mode::FileOrFolder => "Open",
                Mode::Folder => "Choose this folder",
                Mode::Save => "Save",
            };
            if ui.button(ok).clicked() || choose_now {
                match self.choice() {
                    Ok(paths) => outcome = Outcome::Chosen(paths),
                    Err(e) => self.error = Some(e),
                }
            }
        });
        outcome
    }

    /// The folder's entries; true when one was double-clicked to be chosen.
    fn entries_ui(&mut self, ui: &mut egui::Ui, go: &mut Option<PathBuf>) -> bool {
        let mut chosen = false;
        let entries = match &self.entries {
            Ok(e) => e,
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, e);
                return false;
            }
        };
        let mut clicked = None;
        egui::ScrollArea::vertical()
            .id_salt("chooser entries")
            .max_height(260.0)
            .auto_shrink([false, true])
            .show(ui, |ui| {
                let shown: Vec<&Entry> = entries.iter().filter(|e| self.shows(e)).collect();
                if shown.is_empty() {
                    ui.label(RichText::new("(nothing to show here)").weak());
                }
                for e in shown {
                    let text = if e.is_dir {
                        format!("{}/", e.name)
                    } else {
                        e.name.clone()
                    };
                    let on = self.selected.contains(&e.path);
                    let r = ui.selectable_label(on, text);
                    if r.double_clicked() {
                        clicked = Some((e.path.clone(), e.is_dir, true));
                    } else if r.clicked() {
                        clicked = Some((e.path.clone(), e.is_dir, false));
                    }
                }
            });
        if let Some((path, is_dir, double)) = clicked {
            let mode = self.request.mode;
            if is_dir && (double || !matches!(mode, Mode::Folder | Mode::FileOrFolder)) {
                *go = Some(path);
            } else if is_dir {
                self.selected = vec![path.clone()];
                self.path_text = path.display().to_string();
            } else if mode == Mode::Files {
                match self.selected.iter().position(|p| *p == path) {
                    Some(k) => {
                        self.selected.remove(k);
                    }
                    None => self.selected.push(path),
                }
                self.path_text = self.dir.display().to_string();
            } else if mode != Mode::Folder {
                if mode == Mode::Save {
                    self.file_name = path
                        .file_name()
                        .map(|n| n.to_string_lossy().into())
                        .unwrap_or_default();
                }
                self.path_text = path.display().to_string();
                self.selected = vec![path];
                chosen = double;
            }
        }
        if self.request.mode == Mode::Files
            && ui.button("Select every file shown").clicked()
            && let Ok(entries) = &self.entries
        {
            self.selected = entries
                .iter()
                .filter(|e| !e.is_dir && self.shows(e))
                .map(|e| e.path.clone())
                .collect();
        }
        chosen
    }

    /// A typed path (Enter): a folder is shown; a file is chosen where files are; the
    /// folder to go to, if any.
    fn typed(&mut self, go: Option<PathBuf>) -> Option<PathBuf> {
        let path = PathBuf::from(self.path_text.trim());
        if path.is_dir() && self.request.mode != Mode::Folder {
            return Some(path);
        }
        if path.is_file() {
            self.selected = vec![path];
        }
        go
    }

    /// The paths the chooser gives, or why not.
    fn choice(&self) -> Result<Vec<PathBuf>, String> {
        let typed = PathBuf::from(self.path_text.trim());
        let missing = || format!("{}: no such file or folder", typed.display());
        match self.request.mode {
            Mode::Files if !self.selected.is_empty() => Ok(self.selected.clone()),
            Mode::File | Mode::Files => {
                if typed.is_file() {
                    Ok(vec![typed])
                } else if typed.is_dir() {
                    Err("choose a file in the folder".into())
                } else {
                    Err(missing())
                }
            }
            Mode::FileOrFolder => {
                if typed.exists() {
                    Ok(vec![typed])
                } else {
                    Err(missing())
                }
            }
            Mode::Folder => {
                if typed.is_file() {
                    Err(format!("{}: a file, not a folder", typed.display()))
                } else if typed.is_dir() || typed.parent().is_some_and(Path::is_dir) {
                    Ok(vec![typed])
                } else {
                    Err(format!(
                        "{}: neither a folder nor a new folder in one",
                        typed.display()
                    ))
                }
            }
            Mode::Save => {
                let name = self.file_name.trim();
                let path = if typed.is_dir() {
                    if name.is_empty() {
                        return Err("give the file a name".into());
                    }
                    typed.join(name)
                } else {
                    typed
                };
                if path.parent().is_some_and(Path::is_dir) {
                    Ok(vec![path])
                } else {
                    Err(format!("{}: its folder does not exist", path.display()))
                }
            }
        }
    }
}

/// A folder's entries, folders first, each group by name.
fn list(dir: &Path) -> Result<Vec<Entry>, String> {
    let read = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut entries: Vec<Entry> = read
        .filter_map(Result::ok)
        .map(|e| {
            let path = e.path();
            Entry {
                name: e.file_name().to_string_lossy().into(),
                is_dir: path.is_dir(),
                path,
            }
        })
        .collect();
    entries.sort_by(|a, b| b.is_dir.cmp(&a.is_dir).then_with(|| a.name.cmp(&b.name)));
    Ok(entries)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chooser(mode: Mode, dir: &Path) -> InApp {
        InApp::new(Id::NULL, Request::new(mode, "test"), dir.to_path_buf())
    }

    #[test]
    fn typed_paths_are_checked_against_the_mode() {
        let dir = std::env::temp_dir().join(format!("oscilens-chooser-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        std::fs::write(dir.join("a.json"), "{}").unwrap();
        let mut c = chooser(Mode::File, &dir);
        assert_eq!(c.choice().unwrap_err(), "choose a file in the folder");
        c.path_text = dir.join("a.json").display().to_string();
        assert_eq!(c.choice().unwrap(), vec![dir.join("a.json")]);
        c.path_text = dir.join("b.json").display().to_string();
        assert!(
            c.choice()
                .unwrap_err()
                .ends_with("b.json: no such file or folder")
        );

        let mut c = chooser(Mode::Folder, &dir);
        c.path_text = dir.join("new").display().to_string();
        assert_eq!(c.choice().unwrap(), vec![dir.join("new")], "a new folder");
        c.path_text = dir.join("no/new").display().to_string();
        assert!(c.choice().is_err(), "a new folder in a missing one");
        c.path_text = dir.join("a.json").display().to_string();
        assert!(c.choice().unwrap_err().contains("a file, not a folder"));

        let mut c = chooser(Mode::FileOrFolder, &dir);
        c.path_text = dir.join("sub").display().to_string();
        assert_eq!(c.choice().unwrap(), vec![dir.join("sub")]);

        let mut c = InApp::new(
            Id::NULL,
            Request::new(Mode::Save, "save").file_name("session.json"),
            dir.clone(),
        );
        assert_eq!(c.choice().unwrap(), vec![dir.join("session.json")]);
        c.file_name.clear();
        assert_eq!(c.choice().unwrap_err(), "give the file a name");

        let listed = list(&dir).unwrap();
        let names: Vec<&str> = listed.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(names, ["sub", "a.json"], "folders first");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
