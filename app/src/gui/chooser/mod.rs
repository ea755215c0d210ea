//! Choosing files and folders: the system's dialog (rfd: the XDG desktop portal, or
//! zenity) where the machine has one, else the in-app chooser ([`window`]), which
//! always works (a minimal lab PC, a remote X session, the UI tests).
//!
//! Immediate mode, like the rest of the UI: a button asks with [`pick`] (or [`open`])
//! under an id of its own, and the answer comes back from the same call (or [`take`])
//! on a later frame, once the user chose. The workbench draws the chooser once per
//! frame with [`show`] and logs what [`take_messages`] says went wrong.
//!
//! rfd answers "no file" both when the user cancels and when no dialog could be shown.
//! A dialog the user saw was open for a while: an empty answer within
//! [`FAILED_DIALOG_SECS`] is taken as a dialog that did not open, said in the window,
//! and the in-app chooser opens instead (and is used from then on).

mod window;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use egui::{Context, Id};

use window::InApp;

/// An empty answer from the system dialog quicker than this (s) means it did not open.
const FAILED_DIALOG_SECS: f64 = 0.3;
/// Most recent folders remembered.
const MAX_RECENT_FOLDERS: usize = 8;

/// What is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// One existing file.
    File,
    /// One or more existing files.
    Files,
    /// A folder (an existing one, or a new one in an existing folder).
    Folder,
    /// An existing file or folder (a recording: a video, an event file or an image folder).
    FileOrFolder,
    /// Where to write a file.
    Save,
}

/// What a button asks for.
#[derive(Debug, Clone)]
pub struct Request {
    /// The chooser's title: what the path is for.
    pub title: String,
    /// What is chosen.
    pub mode: Mode,
    /// The files shown: a name and their extensions (lowercase, without the dot).
    pub filter: Option<(String, Vec<String>)>,
    /// The file name proposed when saving.
    pub file_name: Option<String>,
    /// The folder shown first.
    pub start: Option<PathBuf>,
}

impl Request {
    /// A request for `mode`, titled `title`.
    pub fn new(mode: Mode, title: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            mode,
            filter: None,
            file_name: None,
            start: None,
        }
    }

    /// Shows only files ending in one of `extensions` (lowercase, without the dot).
    pub fn filter(mut self, name: &str, extensions: &[&str]) -> Self {
        self.filter = Some((
            name.to_string(),
            extensions.iter().map(|e| e.to_string()).collect(),
        ));
        self
    }

    /// Proposes `name` as the saved file's name.
    pub fn file_name(mut self, name: &str) -> Self {
        self.file_name = Some(name.to_string());
        self
    }

    /// Starts in `folder` (or the folder of the file it names).
    pub fn start(mut self, folder: Option<PathBuf>) -> Self {
        self.start = folder;
        self
    }
}

/// The chooser's state, shared through egui's memory.
#[derive(Default)]
struct State {
    /// Use the system's dialog (None: not decided yet, see [`system_dialogs_available`]).
    system: Option<bool>,
    /// The in-app chooser on screen.
    open: Option<InApp>,
    /// Answers not yet taken, by the asking button's id.
    answers: Vec<(Id, Vec<PathBuf>)>,
    /// Folders chosen from lately, newest first.
    recent: Vec<PathBuf>,
    /// What went wrong, for the log.
    messages: Vec<String>,
}

type Shared = Arc<Mutex<State>>;

fn shared(ctx: &Context) -> Shared {
    ctx.data_mut(|d| {
        d.get_temp_mut_or_default::<Shared>(Id::unique("oscilens file chooser"))
            .clone()
    })
}

fn with<R>(ctx: &Context, f: impl FnOnce(&mut State) -> R) -> R {
    let shared = shared(ctx);
    let mut state = shared.lock().unwrap_or_else(|e| e.into_inner());
    f(&mut state)
}

/// Whether this machine can show a system file dialog: on Linux and the BSDs, a D-Bus
/// session (for the XDG desktop portal) or `zenity` on the PATH; elsewhere, always.
pub fn system_dialogs_available() -> bool {
    if cfg!(any(target_os = "windows", target_os = "macos")) {
        return true;
    }
    let bus = std::env::var_os("DBUS_SESSION_BUS_ADDRESS").is_some_and(|v| !v.is_empty());
    let zenity = std::env::var_os("PATH")
        .is_some_and(|path| std::env::split_paths(&path).any(|dir| dir.join("zenity").is_file()));
    bus || zenity
}

/// Whether choosing goes through the system's dialog.
pub fn system_dialogs(ctx: &Context) -> bool {
    with(ctx, |s| {
        *s.system.get_or_insert_with(system_dialogs_available)
    })
}

/// Chooses through the system's dialog (`on`) or the in-app chooser.
pub fn set_system_dialogs(ctx: &Context, on: bool) {
    with(ctx, |s| s.system = Some(on));
}

/// Asks for a path under `id`: the system's dialog (which blocks until answered), or
/// the in-app chooser (answered on a later frame). The answer comes from [`take`].
pub fn open(ctx: &Context, id: Id, request: Request) {
    let system = system_dialogs(ctx) && request.mode != Mode::FileOrFolder;
    if system {
        let asked = Instant::now();
        if let Some(paths) = system_dialog(&request) {
            with(ctx, |s| answer(s, id, paths));
            return;
        }
        if asked.elapsed().as_secs_f64() >= FAILED_DIALOG_SECS {
            return; // Cancelled.
        }
        with(ctx, |s| {
            s.system = Some(false);
            s.messages.push(
                "the system file dialog did not open (no XDG desktop portal, no zenity): \
                 Oscilens's own chooser is used instead (View > System file dialogs)"
                    .into(),
            );
        });
    }
    with(ctx, |s| {
        let start = request
            .start
            .clone()
            .or_else(|| s.recent.first().cloned())
            .or_else(|| std::env::current_dir().ok())
            .unwrap_or_default();
        s.open = Some(InApp::new(id, request, start));
    });
}

/// The answer to the request made under `id`, once there is one.
pub fn take(ctx: &Context, id: Id) -> Option<Vec<PathBuf>> {
    with(ctx, |s| {
        let k = s.answers.iter().position(|(a, _)| *a == id)?;
        Some(s.answers.remove(k).1)
    })
}

/// The id of the requests named `name` (for [`open`] and [`take`]).
pub fn id(name: impl std::hash::Hash + std::fmt::Debug) -> Id {
    Id::unique(("oscilens chooser", name))
}

/// A button's whole conversation: asks when `clicked`, and gives the answer on the
/// frame it arrives. `id` names the button (stable across frames).
pub fn pick(
    ctx: &Context,
    clicked: bool,
    id: impl std::hash::Hash + std::fmt::Debug,
    request: impl FnOnce() -> Request,
) -> Option<Vec<PathBuf>> {
    let id = self::id(id);
    if clicked {
        open(ctx, id, request());
    }
    take(ctx, id)
}

/// [`pick`] for one path.
pub fn pick_one(
    ctx: &Context,
    clicked: bool,
    id: impl std::hash::Hash + std::fmt::Debug,
    request: impl FnOnce() -> Request,
) -> Option<PathBuf> {
    pick(ctx, clicked, id, request).and_then(|p| p.into_iter().next())
}

/// Whether the in-app chooser is on screen.
pub fn is_open(ctx: &Context) -> bool {
    with(ctx, |s| s.open.is_some())
}

/// What went wrong since the last call (for the log and the status bar).
pub fn take_messages(ctx: &Context) -> Vec<String> {
    with(ctx, |s| std::mem::take(&mut s.messages))
}

/// Draws the in-app chooser, when one is open.
pub fn show(ctx: &Context) {
    let Some(mut chooser) = with(ctx, |s| s.open.take()) else {
        return;
    };
    let recent = with(ctx, |s| s.recent.clone());
    match chooser.ui(ctx, &recent) {
        window::Outcome::Open => with(ctx, |s| s.open = Some(chooser)),
        window::Outcome::Cancelled => {}
        window::Outcome::Chosen(paths) => with(ctx, |s| answer(s, chooser.id(), paths)),
    }
}

/// Stores an answer and remembers its folder.
fn answer(s: &mut State, id: Id, paths: Vec<PathBuf>) {
    if let Some(first) = paths.first() {
        let folder = if first.is_dir() {
            first.clone()
        } else {
            first.parent().map(PathBuf::from).unwrap_or_default()
        };
        if !folder.as_os_str().is_empty() {
            s.recent.retain(|f| *f != folder);
            s.recent.insert(0, folder);
            s.recent.truncate(MAX_RECENT_FOLDERS);
        }
    }
    s.answers.retain(|(a, _)| *a != id);
    s.answers.push((id, paths));
}

/// The system's dialog for `request` (not for [`Mode::FileOrFolder`]).
fn system_dialog(request: &Request) -> Option<Vec<PathBuf>> {
    let mut dialog = rfd::FileDialog::new().set_title(&request.title);
    if let Some((name, extensions)) = &request.filter {
        dialog = dialog.add_filter(name, extensions);
    }
    if let Some(start) = &request.start {
        dialog = dialog.set_directory(start);
    }
    match request.mode {
        Mode::File | Mode::FileOrFolder => dialog.pick_file().map(|p| vec![p]),
        Mode::Files => dialog.pick_files(),
        Mode::Folder => dialog.pick_folder().map(|p| vec![p]),
        Mode::Save => {
            if let Some(name) = &request.file_name {
                dialog = dialog.set_file_name(name);
            }
            dialog.save_file().map(|p| vec![p])
        }
    }
}
