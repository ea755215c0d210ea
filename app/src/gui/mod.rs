//! The Oscilens workbench (eframe on wgpu): menu, session panel, tabs (3D view, Time
//! histories, Spectra, Shapes, Comparison, Tracking, Calibration, Recordings, Log), the
//! background worker with progress and Cancel, sessions, the report export.
//!
//! The UI thread never computes: it starts `pipeline::session::run::process` on the worker
//! and renders what comes back. `OscilensApp::ui` is the whole frame, so the kittest UI
//! tests drive exactly what the window shows.

pub mod calibration;
pub mod chooser;
pub mod colour_map;
mod commands;
mod export;
pub mod fields;
pub mod frame_stats;
mod jobs;
pub mod measurement;
mod menu;
pub mod motion;
pub mod orbit;
mod png_export;
pub mod recent;
pub mod recordings;
pub mod render3d;
pub mod results;
pub mod scene;
mod session_panel;
mod status_bar;
mod target_flow;
pub mod time_plot;
pub mod tracking;
pub mod view3d;
pub mod worker;

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender};
use std::time::{Duration, Instant};

use egui::{Key, KeyboardShortcut, Modifiers};
use oscilens_core::pipeline::session::Session;
use oscilens_core::pipeline::session::run::Processed;

use calibration::{CalibrationPanel, PairRun, pair_ui};
use scene::Scene;
use time_plot::TimePlotPanel;
use tracking::{TrackingCommand, TrackingPanel};
use view3d::{View3dCommand, View3dPanel};
use worker::Worker;

/// A finished PNG export: the file and whether it was written.
type ExportResult = (PathBuf, Result<(), String>);

/// How long a notification stays on screen.
const NOTIFICATION_SECS: u64 = 6;
/// Most recent sessions remembered.
const MAX_RECENT: usize = 8;

const SHORTCUT_OPEN_DEMO: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::D);
const SHORTCUT_OPEN: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::O);
const SHORTCUT_SAVE: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
const SHORTCUT_QUIT: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::Q);
const SHORTCUT_PLAY: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::Space);
const SHORTCUT_SIDE_PANEL: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::B);

/// The central tabs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    /// The 3-D view.
    View3d,
    /// Time histories.
    TimeHistories,
    /// Amplitude spectra and PSDs.
    Spectra,
    /// Operating deflection shapes and mode fits.
    Shapes,
    /// Comparison with a reference sensor.
    Comparison,
    /// A rigid body's 6-DOF, a moving platform's compensation, the audio sync.
    Motion,
    /// Grid tracking: corner clicks on the frames.
    Tracking,
    /// Camera calibration from chessboard images.
    Calibration,
    /// Recordings: videos and event streams, their viewer and the sync check.
    Recordings,
    /// The log.
    Log,
}

/// The methods' synthetic demos (`core::pipeline::scenes`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneDemo {
    /// Two cameras, a rigid structure with 16 targets moving in 6-DOF.
    RigidBody,
    /// Two stereo pairs on a moving platform, a wall with vibrating points.
    MovingPlatform,
    /// A side-by-side stereo camera 381 mm from one marker vibrating 0.2 mm at 5 Hz,
    /// with a laser's record.
    Binocular,
}

/// One line of the log.
#[derive(Debug, Clone)]
pub struct LogLine {
    /// Seconds since the application started.
    pub at_s: f64,
    /// True for errors.
    pub error: bool,
    /// The text.
    pub text: String,
}

/// The workbench.
pub struct OscilensApp {
    /// The session being edited.
    pub session: Session,
    /// Where it was last saved or opened.
    pub session_path: Option<PathBuf>,
    /// Recently used session files.
    pub recent: Vec<PathBuf>,
    /// Where the recent sessions are remembered across runs (None: not remembered).
    pub recent_file: Option<PathBuf>,
    /// The prepared result, once a job finished.
    pub scene: Option<Scene>,
    /// The last result as the pipeline returned it (for export).
    pub result: Option<Box<Processed>>,
    /// The running job.
    pub worker: Option<Worker>,
    /// The log.
    pub log: Vec<LogLine>,
    /// The active tab.
    pub tab: Tab,
    /// 3-D view state.
    pub view3d: View3dPanel,
    /// Time plot state.
    pub plot: TimePlotPanel,
    /// The Motion tab's state.
    pub motion: motion::MotionPanel,
    /// The Results tabs' state.
    pub results: results::ResultsPanel,
    /// The 3-D view shows the operating deflection shape instead of the measured motion.
    pub show_shape: bool,
    /// The grid moving in its deflection shape (from the last dynamics).
    pub shape_scene: Option<Scene>,
    /// Where the last report was written.
    pub report_dir: Option<PathBuf>,
    /// The dynamics settings before a rerun that changed them: restored if it fails,
    /// so that the session never holds settings the shown result was not made with.
    dynamics_before: Option<oscilens_core::dynamics::analysis::DynamicsSettings>,
    /// Tracking tab state.
    pub tracking: TrackingPanel,
    /// Calibration tab state: camera 1.
    pub calibration: CalibrationPanel,
    /// The Recordings tab.
    pub recordings: recordings::RecordingsPanel,
    /// The new-measurement flow, while one is open.
    pub measurement: Option<measurement::MeasurementPanel>,
    /// Calibration tab state: camera 2, which makes a stereo pair with camera 1.
    pub calibration_right: CalibrationPanel,
    /// Which camera the Calibration tab shows (0 or 1).
    pub calibration_side: usize,
    /// The pair's calibration.
    pub pair: Option<PairRun>,
    /// Refine both cameras' intrinsics with the pair.
    pub pair_joint: bool,
    /// The 3-D view's GPU pipeline, once the window's wgpu device is known.
    pub renderer: Option<render3d::Renderer3d>,
    /// Frame-time log of the real window, when asked for.
    frame_stats: Option<frame_stats::FrameStats>,
    /// Selected markers.
    pub selected: Vec<usize>,
    /// Time cursor (s).
    pub time_s: f64,
    /// Playing the time cursor.
    pub playing: bool,
    /// Playback speed relative to real time.
    pub playback_speed: f64,
    /// The side panel (the session, or the new-measurement flow) is shown.
    pub side_panel: bool,
    /// File > Quit (or its shortcut) asked the window to close.
    pub quit_requested: bool,
    started: Instant,
    /// Where the central view was drawn last frame (points), for PNG export.
    view_rect: Option<egui::Rect>,
    exports: (Sender<ExportResult>, Receiver<ExportResult>),
    /// The last message (and whether it is an error), shown in the status bar a while.
    notification: Option<(String, bool, Instant)>,
    show_about: bool,
    show_shortcuts: bool,
    offer_demo: bool,
    /// Frame the 3-D view on the next result (a new session, not a reopened one).
    fit_view: bool,
    /// The session rig's camera names, by rig file.
    rig_names: Option<(PathBuf, Vec<String>)>,
    last_frame: Instant,
}

impl OscilensApp {
    /// A workbench with an empty session; `offer_demo` shows the first-start offer.
    pub fn new(offer_demo: bool) -> Self {
        Self {
            session: Session::default(),
            session_path: None,
            recent: Vec::new(),
            recent_file: None,
            scene: None,
            result: None,
            worker: None,
            log: Vec::new(),
            tab: Tab::View3d,
            view3d: View3dPanel::default(),
            plot: TimePlotPanel::default(),
            motion: Default::default(),
            results: Default::default(),
            show_shape: false,
            shape_scene: None,
            report_dir: None,
            dynamics_before: None,
            tracking: TrackingPanel::default(),
            calibration: CalibrationPanel::default(),
            recordings: Default::default(),
            measurement: None,
            calibration_right: CalibrationPanel::default(),
            calibration_side: 0,
            pair: None,
            pair_joint: false,
            renderer: None,
            frame_stats: None,
            selected: Vec::new(),
            time_s: 0.0,
            playing: false,
            playback_speed: 0.02,
            side_panel: true,
            quit_requested: false,
            started: Instant::now(),
            view_rect: None,
            exports: std::sync::mpsc::channel(),
            notification: None,
            show_about: false,
            show_shortcuts: false,
            offer_demo,
            fit_view: true,
            rig_names: None,
            last_frame: Instant::now(),
        }
    }

    /// Writes a log line, shown in the status bar for a while too.
    pub fn log(&mut self, error: bool, text: impl Into<String>) {
        let text = text.into();
        self.notification = Some((text.clone(), error, Instant::now()));
        self.log.push(LogLine {
            at_s: self.started.elapsed().as_secs_f64(),
            error,
            text,
        });
    }

    /// Where the central view (below the tab bar) was drawn last frame (points).
    pub fn view_rect(&self) -> Option<egui::Rect> {
        self.view_rect
    }

    /// True while a job runs.
    pub fn busy(&self) -> bool {
        self.worker.is_some()
    }

    /// One frame of the whole workbench, drawn into the viewport's root `ui`.
    pub fn ui(&mut self, root: &mut egui::Ui) {
        let ctx = &root.ctx().clone();
        let now = Instant::now();
        let dt = now.duration_since(self.last_frame).as_secs_f64().min(0.1);
        self.last_frame = now;
        if let Some(result) = self.worker.as_mut().and_then(|w| w.poll()) {
            self.worker = None;
            self.finish_job(ctx, result);
        }
        if self.busy() {
            ctx.request_repaint_after(Duration::from_millis(50));
        }
        while let Ok((path, result)) = self.exports.1.try_recv() {
            match result {
                Ok(()) => self.log(false, format!("saved {}", path.display())),
                Err(e) => self.log(
                    true,
                    format!("PNG export to {} failed: {e}", path.display()),
                ),
            }
        }
        self.shortcuts(ctx);
        if self.tab != Tab::Recordings
            && let (Some(_), Some(plan)) = (&self.measurement, &mut self.session.plan)
        {
            let at = ctx.input(|i| i.pointer.latest_pos());
            let errors: Vec<String> = recordings::dropped_paths(ctx)
                .into_iter()
                .filter_map(|path| measurement::recordings::drop_file_at(ctx, plan, path, at).err())
                .collect();
            errors.into_iter().for_each(|e| self.log(true, e));
        }
        if self.playing
            && let Some(scene) = &self.scene
        {
            let duration = scene.duration_s();
            self.time_s += dt * self.playback_speed;
            if self.time_s > duration {
                self.time_s = 0.0;
            }
            ctx.request_repaint();
        }
        ctx.set_theme(if self.session.view.dark {
            egui::Theme::Dark
        } else {
            egui::Theme::Light
        });

        // No panel paints its background: the window is cleared to the panel colour
        // ([`eframe::App::clear_color`]), and in a software rasteriser each egui fill
        // of the whole window costs ~30 ms.
        let side = egui::Frame::side_top_panel(root.style()).fill(egui::Color32::TRANSPARENT);
        egui::Panel::top("menu")
            .frame(side)
            .show(root, |ui| self.menu_bar(ui));
        egui::Panel::bottom("status")
            .frame(side)
            .show(root, |ui| self.status_bar(ui));
        let mut side_panel = self.side_panel;
        egui::Panel::left("session")
            .frame(side)
            .resizable(true)
            .default_size(if self.measurement.is_some() {
                440.0
            } else {
                230.0
            })
            .size_range(160.0..=root.available_width() * 0.6)
            .show_collapsible(root, &mut side_panel, |ui| self.session_panel(ui));
        self.side_panel = side_panel;
        let central = egui::Frame::central_panel(root.style()).fill(egui::Color32::TRANSPARENT);
        egui::CentralPanel::default()
            .frame(central)
            .show(root, |ui| {
                ui.horizontal_wrapped(|ui| {
                    if !self.side_panel
                        && ui
                            .button("»")
                            .on_hover_text(format!(
                                "Show the side panel ({})",
                                ctx.format_shortcut(&SHORTCUT_SIDE_PANEL)
                            ))
                            .clicked()
                    {
                        self.side_panel = true;
                    }
                    ui.selectable_value(&mut self.tab, Tab::View3d, "3D view");
                    ui.selectable_value(&mut self.tab, Tab::TimeHistories, "Time histories");
                    ui.selectable_value(&mut self.tab, Tab::Spectra, "Spectra");
                    ui.selectable_value(&mut self.tab, Tab::Shapes, "Shapes");
                    ui.selectable_value(&mut self.tab, Tab::Comparison, "Comparison");
                    ui.selectable_value(&mut self.tab, Tab::Motion, "Motion");
                    ui.selectable_value(&mut self.tab, Tab::Tracking, "Tracking");
                    ui.selectable_value(&mut self.tab, Tab::Calibration, "Calibration");
                    ui.selectable_value(&mut self.tab, Tab::Recordings, "Recordings");
                    ui.selectable_value(&mut self.tab, Tab::Log, "Log");
                });
                ui.separator();
                if matches!(self.tab, Tab::View3d | Tab::TimeHistories) {
                    self.time_controls(ui);
                }
                self.view_rect = Some(ui.available_rect_before_wrap());
                match self.tab {
                    Tab::Log => self.log_tab(ui),
                    Tab::Spectra | Tab::Shapes | Tab::Comparison => self.results_tab(ui),
                    Tab::Recordings => {
                        self.recordings.ui(ui);
                        self.start_recordings_sync(ctx);
                    }
                    Tab::Motion => self.motion.ui(ui, self.result.as_deref()),
                    Tab::Tracking => {
                        let busy = self.busy();
                        let result = self.result.as_deref();
                        match self.tracking.ui(ui, &mut self.session.input, busy, result) {
                            Some(TrackingCommand::Run) => {
                                self.fit_view = true;
                                self.start_processing(ctx, "Track and reconstruct");
                            }
                            Some(TrackingCommand::TrackPoints) => self.start_point_tracking(ctx),
                            None => {}
                        }
                    }
                    Tab::Calibration => {
                        let busy = self.busy();
                        let cameras = self.rig_camera_names();
                        let both = [&self.calibration, &self.calibration_right];
                        if let Some(c) = pair_ui(
                            ui,
                            &mut self.calibration_side,
                            &mut self.pair_joint,
                            both,
                            self.pair.as_ref(),
                            busy,
                        ) {
                            self.pair_command(ctx, c);
                        }
                        ui.separator();
                        let side = self.calibration_side;
                        let panel = if side == 0 {
                            &mut self.calibration
                        } else {
                            &mut self.calibration_right
                        };
                        if let Some(c) = panel.ui(ui, busy, &cameras) {
                            self.calibration_command(ctx, side, c);
                        }
                    }
                    tab => match self.scene.take() {
                        Some(scene) => {
                            let frame = scene.frame_at(self.time_s);
                            if tab == Tab::View3d {
                                let shape = self.shape_scene.as_ref().filter(|_| self.show_shape);
                                let (shown, frame) = match shape {
                                    Some(s) => {
                                        (s, s.frame_at(self.time_s % s.duration_s().max(1e-9)))
                                    }
                                    None => (&scene, frame),
                                };
                                if let Some(View3dCommand::ToggleMarker(j)) = self.view3d.ui(
                                    ui,
                                    shown,
                                    frame,
                                    &self.selected,
                                    self.renderer.as_mut(),
                                ) {
                                    self.toggle_marker(j);
                                }
                            } else {
                                self.plot.ui(ui, &scene, &self.selected, self.time_s);
                            }
                            self.scene = Some(scene);
                        }
                        None => {
                            ui.centered_and_justified(|ui| {
                                ui.label(if self.busy() {
                                    "Working…"
                                } else {
                                    "No result yet: File > Open demo (Ctrl+D)"
                                });
                            });
                        }
                    },
                }
            });
        self.windows(ctx);
        chooser::show(ctx);
        self.menu_choices(ctx);
    }

    /// Selects or deselects a marker.
    pub fn toggle_marker(&mut self, j: usize) {
        if let Some(i) = self.selected.iter().position(|&s| s == j) {
            self.selected.remove(i);
        } else {
            self.selected.push(j);
        }
    }
}

impl eframe::App for OscilensApp {
    /// The panel colour: the panels themselves are transparent.
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        if self.renderer.is_none()
            && let Some(render_state) = frame.wgpu_render_state()
        {
            self.renderer = Some(render3d::Renderer3d::new(render_state));
        }
        if let Some(stats) = &mut self.frame_stats {
            let tab = match self.tab {
                Tab::View3d => "3d",
                Tab::TimeHistories => "plot",
                Tab::Spectra => "spectra",
                Tab::Shapes => "shapes",
                Tab::Comparison => "comparison",
                Tab::Motion => "motion",
                Tab::Tracking => "tracking",
                Tab::Calibration => "calibration",
                Tab::Recordings => "recordings",
                Tab::Log => "log",
            };
            let dragging = ui.input(|i| i.pointer.any_down());
            stats.frame(self.worker.is_some(), tab, dragging);
            ui.ctx().request_repaint();
        }
        OscilensApp::ui(self, ui);
    }
}

/// Opens the workbench window with a session file, or with the demo.
pub fn run(session: Option<PathBuf>) -> eframe::Result {
    let options = eframe::NativeOptions {
        renderer: eframe::Renderer::Wgpu,
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title("Oscilens"),
        ..Default::default()
    };
    eframe::run_native(
        "Oscilens",
        options,
        Box::new(move |cc| {
            let mut app = OscilensApp::new(session.is_none());
            app.frame_stats = frame_stats::FrameStats::from_env();
            if let Some(file) = recent::default_path() {
                app.remember_recent_in(file);
            }
            match session {
                Some(path) => app.open_session(&cc.egui_ctx, &path),
                None => app.open_demo(&cc.egui_ctx),
            }
            Ok(Box::new(app))
        }),
    )
}

/// The wgpu setup of the UI tests, the benches and other headless rendering: OpenGL/EGL
/// (Mesa's llvmpipe where there is no GPU), or the backends `WGPU_BACKEND` names, so
/// that screenshots do not depend on which Vulkan drivers happen to be installed.
pub fn headless_wgpu_setup() -> eframe::egui_wgpu::WgpuSetup {
    let mut setup = eframe::egui_wgpu::WgpuSetupCreateNew::without_display_handle();
    setup.instance_descriptor.backends =
        eframe::wgpu::Backends::from_env().unwrap_or(eframe::wgpu::Backends::GL);
    eframe::egui_wgpu::WgpuSetup::CreateNew(setup)
}
