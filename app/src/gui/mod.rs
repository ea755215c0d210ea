//! The Oscilens workbench (eframe on wgpu): menu, session panel, tabs (3D view, Time
//! histories, Spectra, Shapes, Comparison, Tracking, Calibration, Recordings, Log), the
//! background worker with progress and Cancel, sessions, the report export.
//!
//! The UI thread never computes: it starts `pipeline::session::run::process` on the worker
//! and renders what comes back. `OscilensApp::ui` is the whole frame, so the kittest UI
//! tests drive exactly what the window shows.

pub mod calibration;
pub mod colour_map;
pub mod frame_stats;
pub mod measurement;
pub mod motion;
pub mod orbit;
mod png_export;
pub mod recent;
pub mod recordings;
pub mod render3d;
pub mod results;
pub mod scene;
mod target_flow;
pub mod time_plot;
pub mod tracking;
pub mod view3d;
pub mod worker;

use oscilens_core::pipeline::error_chain;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender};
use std::time::{Duration, Instant};

use egui::{Context, Key, KeyboardShortcut, Modifiers};
use oscilens_core::pipeline::PipelineError;
use oscilens_core::pipeline::session::points::track_session_points;
use oscilens_core::pipeline::session::run::{Processed, process};
use oscilens_core::pipeline::session::{Session, SessionInput};
use oscilens_core::progress::Progress;

use calibration::{
    CalibrationCommand, CalibrationPanel, CalibrationRun, PairCommand, PairRun, pair_ui,
};
use scene::Scene;
use time_plot::TimePlotPanel;
use tracking::{TrackingCommand, TrackingPanel};
use view3d::{View3dCommand, View3dPanel};
use worker::{JobOutput, Worker};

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
    started: Instant,
    /// Where the central view was drawn last frame (points), for PNG export.
    view_rect: Option<egui::Rect>,
    exports: (Sender<ExportResult>, Receiver<ExportResult>),
    notification: Option<(String, Instant)>,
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

    /// Writes a log line (and, for errors, a notification).
    pub fn log(&mut self, error: bool, text: impl Into<String>) {
        let text = text.into();
        if error {
            self.notification = Some((text.clone(), Instant::now()));
        }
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

    /// Builds the synthetic demo rig and reconstructs it on the worker.
    pub fn open_demo(&mut self, ctx: &Context) {
        self.session = Session {
            view: self.session.view.clone(),
            ..Session::default()
        };
        self.session.input = SessionInput::Demo;
        self.offer_demo = false;
        self.fit_view = true;
        self.start_processing(ctx, "Demo: 4-camera mode-1 beam");
    }

    /// Writes a method's synthetic scene (frames, rig files, sound, session.json) into
    /// a folder of the system's temporary directory on the worker, then opens its
    /// session: the rigid body of the photogrammetry paper, the moving platform of
    /// the dual-stereo paper with one camera 7.3 ms late and every camera's claps, or
    /// the binocular paper's stereo camera with its laser (2 s).
    pub fn open_scene_demo(&mut self, ctx: &Context, demo: SceneDemo) {
        let dir = std::env::temp_dir().join(match demo {
            SceneDemo::RigidBody => "oscilens-demo-rigid-body",
            SceneDemo::MovingPlatform => "oscilens-demo-moving-platform",
            SceneDemo::Binocular => "oscilens-demo-binocular",
        });
        self.offer_demo = false;
        self.fit_view = true;
        self.start_job(ctx, "Writing the demo's recordings", move |progress| {
            progress.update("rendering the frames", 0.0);
            let session = match demo {
                SceneDemo::RigidBody => {
                    oscilens_core::pipeline::scenes::rigid::write_rigid_scene(&dir, 90)?
                }
                SceneDemo::MovingPlatform => {
                    oscilens_core::pipeline::scenes::platform::write_platform_scene(
                        &dir,
                        oscilens_core::pipeline::scenes::platform::PlatformScene {
                            frames: 120,
                            late_s: 0.0073,
                        },
                    )?
                }
                SceneDemo::Binocular => {
                    use oscilens_core::pipeline::scenes::binocular::{
                        BinocularScene, write_binocular_scene,
                    };
                    let scene = BinocularScene {
                        seconds: 2.0,
                        ..BinocularScene::default()
                    };
                    write_binocular_scene(&dir, scene, progress)?.session(Default::default())
                }
            };
            let path = dir.join("session.json");
            session.write(&path)?;
            Ok(JobOutput::Scene(path))
        });
    }

    /// Runs the current session on the worker.
    pub fn start_processing(&mut self, ctx: &Context, title: &str) {
        let session = self.session.clone();
        self.start_job(ctx, title, move |progress| {
            process(&session, None, progress).map(|p| JobOutput::Processed(Box::new(p)))
        });
    }

    /// The rig file of the session, when it names one.
    fn rig_path(&self) -> Option<PathBuf> {
        self.session.input.rig().map(Path::to_path_buf)
    }

    /// Names of the cameras of the session's rig (read when asked; empty without one).
    fn rig_camera_names(&mut self) -> Vec<String> {
        let Some(path) = self.rig_path() else {
            return Vec::new();
        };
        if self.rig_names.as_ref().is_none_or(|(p, _)| *p != path) {
            let names = oscilens_core::rig::Rig::read(&path)
                .map(|r| r.cameras.iter().map(|c| c.name.clone()).collect())
                .unwrap_or_default();
            self.rig_names = Some((path, names));
        }
        self.rig_names
            .as_ref()
            .map(|(_, n)| n.clone())
            .unwrap_or_default()
    }

    /// Carries out what the pair row of the Calibration tab asked for.
    fn pair_command(&mut self, ctx: &Context, command: PairCommand) {
        use oscilens_core::pipeline::calibration as pc;
        match command {
            PairCommand::CalibratePair => {
                let (l, r) = (&self.calibration, &self.calibration_right);
                let (Some(rl), Some(rr)) = (&l.run, &r.run) else {
                    return;
                };
                let (Ok(cl), Ok(cr)) = (&rl.calibration, &rr.calibration) else {
                    return;
                };
                if rl.size != rr.size {
                    self.log(true, "the two cameras' images differ in size");
                    return;
                }
                let (cl, cr) = (cl.clone(), cr.clone());
                let (dl, dr) = (rl.detections.clone(), rr.detections.clone());
                let (el, er) = (rl.excluded.clone(), rr.excluded.clone());
                let (size, board) = (rl.size, rl.board);
                let options = oscilens_core::calib::stereo::StereoOptions {
                    intrinsics: l.options(),
                    joint: self.pair_joint,
                };
                self.start_job(ctx, "Calibrate the pair", move |_| {
                    let input = pc::PairInput {
                        size,
                        board: &board,
                        detections: (&dl, &dr),
                        excluded: (&el, &er),
                        calibrations: (&cl, &cr),
                    };
                    let result = pc::calibrate_pair(&input, &options).map_err(|e| error_chain(&e));
                    Ok(JobOutput::Pair(Box::new(PairRun { result })))
                });
            }
            PairCommand::SaveStereo(path) => {
                let Some(PairRun {
                    result: Ok((_, file)),
                }) = &self.pair
                else {
                    return;
                };
                match pc::save_stereo(&path, file) {
                    Ok(()) => self.log(false, format!("saved {}", path.display())),
                    Err(e) => self.log(true, format!("save failed: {}", error_chain(&e))),
                }
            }
        }
    }

    /// Carries out what a camera panel of the Calibration tab asked for.
    fn calibration_command(&mut self, ctx: &Context, side: usize, command: CalibrationCommand) {
        use oscilens_core::pipeline::calibration as pc;
        let panel = if side == 0 {
            &self.calibration
        } else {
            &self.calibration_right
        };
        let (board, options, excluded) = (panel.board(), panel.options(), panel.excluded());
        match command {
            CalibrationCommand::DetectAndCalibrate => {
                let images = panel.images.clone();
                self.start_job(ctx, "Detect boards and calibrate", move |progress| {
                    let (size, detections) = pc::detect_boards(&images, &board, progress)?;
                    let run = CalibrationRun::new(size, detections, board, excluded, &options);
                    Ok(JobOutput::Calibration(side, Box::new(run)))
                });
            }
            CalibrationCommand::Recalibrate => {
                let Some(run) = &panel.run else { return };
                let (size, detections) = (run.size, run.detections.clone());
                self.start_job(ctx, "Recalibrate", move |_| {
                    let run = CalibrationRun::new(size, detections, board, excluded, &options);
                    Ok(JobOutput::Calibration(side, Box::new(run)))
                });
            }
            CalibrationCommand::Save(path) => {
                let Some(run) = &panel.run else { return };
                let Ok(cal) = &run.calibration else { return };
                match pc::save_camera(&path, "camera", cal, &options, &run.detections) {
                    Ok(_) => self.log(false, format!("saved {}", path.display())),
                    Err(e) => self.log(true, format!("save failed: {}", error_chain(&e))),
                }
            }
            CalibrationCommand::Assign(name) => {
                let (Some(run), Some(rig)) = (&panel.run, self.rig_path()) else {
                    return;
                };
                let Ok(cal) = &run.calibration else { return };
                match pc::assign_to_rig(&rig, &name, cal) {
                    Ok(()) => self.log(
                        false,
                        format!(
                            "{}: camera {name} now has the calibrated intrinsics",
                            rig.display()
                        ),
                    ),
                    Err(e) => self.log(true, format!("assign failed: {}", error_chain(&e))),
                }
            }
        }
    }

    /// Tracks the session's picked keypoints on the worker.
    pub fn start_point_tracking(&mut self, ctx: &Context) {
        let session = self.session.clone();
        self.start_job(ctx, "Track keypoints", move |progress| {
            track_session_points(&session, None, progress).map(JobOutput::Points)
        });
    }

    fn start_job(
        &mut self,
        ctx: &Context,
        title: &str,
        job: impl FnOnce(&dyn Progress) -> Result<JobOutput, PipelineError> + Send + 'static,
    ) {
        if self.busy() {
            self.log(true, "a job is already running: cancel it first");
            return;
        }
        let repaint = ctx.clone();
        self.log(false, format!("started: {title}"));
        self.worker = Some(Worker::start(title, job, move || repaint.request_repaint()));
    }

    /// Asks the running job to stop.
    pub fn cancel(&mut self) {
        if let Some(w) = &self.worker {
            w.cancel();
            self.log(false, "cancel requested");
        }
    }

    /// Saves the session (with the current view) atomically.
    pub fn save_session(&mut self, path: &Path) {
        self.store_view();
        match self.session.write(path) {
            Ok(()) => {
                self.session_path = Some(path.to_path_buf());
                self.remember(path);
                self.log(false, format!("saved session {}", path.display()));
            }
            Err(e) => self.log(true, format!("save failed: {}", error_chain(&e))),
        }
    }

    /// Opens a session: restores the view and reprocesses its inputs.
    pub fn open_session(&mut self, ctx: &Context, path: &Path) {
        match Session::read(path) {
            Ok(session) => {
                self.measurement = session.plan.as_ref().map(|_| {
                    let folder = path.parent().unwrap_or(Path::new(".")).to_path_buf();
                    measurement::MeasurementPanel::new(folder)
                });
                self.session = session;
                self.session_path = Some(path.to_path_buf());
                self.remember(path);
                self.restore_view();
                self.log(false, format!("opened session {}", path.display()));
                let unclicked = self.session.input.cameras_without_clicks();
                if unclicked.is_empty() {
                    self.start_processing(ctx, &format!("Session {}", path.display()));
                } else {
                    let text = format!(
                        "{}: no corner clicks yet: click the four corner markers on the Tracking tab, then Track and reconstruct",
                        unclicked.join(", ")
                    );
                    self.log(false, text);
                }
            }
            Err(e) => self.log(true, format!("open failed: {}", error_chain(&e))),
        }
    }

    fn remember(&mut self, path: &Path) {
        let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|p| *p != path);
        self.recent.insert(0, path);
        self.recent.truncate(MAX_RECENT);
        if let Some(file) = &self.recent_file
            && let Err(e) = recent::save(file, &self.recent)
        {
            self.log(true, format!("recent sessions not remembered: {e}"));
        }
    }

    /// Remembers recent sessions in `file` across runs, starting from its list.
    pub fn remember_recent_in(&mut self, file: PathBuf) {
        match recent::load(&file) {
            Ok(list) => self.recent = list,
            Err(e) => self.log(true, format!("recent sessions: {e}")),
        }
        self.recent_file = Some(file);
    }

    /// A new, empty session; the window's resources and the recent list stay.
    pub fn new_session(&mut self) {
        let mut fresh = Self::new(false);
        fresh.recent = std::mem::take(&mut self.recent);
        fresh.recent_file = self.recent_file.take();
        fresh.renderer = self.renderer.take();
        fresh.frame_stats = self.frame_stats.take();
        fresh.session.view.dark = self.session.view.dark;
        *self = fresh;
    }

    /// Starts the new-measurement flow, writing into `folder`.
    pub fn new_measurement(&mut self, folder: PathBuf) {
        self.new_session();
        self.session.plan = Some(Default::default());
        self.session_path = Some(folder.join("session.json"));
        self.measurement = Some(measurement::MeasurementPanel::new(folder));
        self.log(
            false,
            "new measurement: add the cameras and their recordings",
        );
    }

    /// Carries out what the flow asked for.
    fn flow_command(&mut self, ctx: &Context, command: measurement::FlowCommand) {
        use measurement::FlowCommand;
        match command {
            FlowCommand::OpenTracking => self.tab = Tab::Tracking,
            FlowCommand::UseCalibrationTab(k) => self.use_calibration_tab(k),
            FlowCommand::SyncEvents => {
                let recordings = measurement::event_recordings(&self.session.input);
                if let Some(flow) = &mut self.measurement {
                    flow.run_error = None;
                    flow.sync = Some(measurement::start_sync(recordings));
                }
            }
            FlowCommand::Run => {
                let clicks_ok = self
                    .measurement
                    .as_mut()
                    .is_some_and(|f| f.check_clicks(&self.session));
                let keypoints = matches!(self.session.input, SessionInput::Keypoints { .. });
                if clicks_ok || keypoints {
                    if let Some(flow) = &mut self.measurement {
                        flow.run_error = None;
                    }
                    self.fit_view = true;
                    self.start_processing(ctx, "New measurement: track and reconstruct");
                }
            }
        }
    }

    /// Saves the Calibration tab's result as camera `k`'s camera file of the flow.
    fn use_calibration_tab(&mut self, k: usize) {
        let (Some(flow), Some(plan)) = (&self.measurement, &mut self.session.plan) else {
            return;
        };
        let Some(camera) = plan.cameras.get_mut(k) else {
            return;
        };
        let panel = &self.calibration;
        let saved = match panel.run.as_ref().map(|r| (r, &r.calibration)) {
            Some((run, Ok(cal))) => {
                let path = measurement::camera_file_path(&flow.folder, &camera.name);
                oscilens_core::pipeline::files::ensure_dir(&flow.folder)
                    .and_then(|()| {
                        oscilens_core::pipeline::calibration::save_camera(
                            &path,
                            &camera.name,
                            cal,
                            &panel.options(),
                            &run.detections,
                        )
                    })
                    .map(|_| path)
                    .map_err(|e| e.to_string())
            }
            Some((_, Err(e))) => Err(format!("the Calibration tab's calibration failed: {e}")),
            None => Err(
                "the Calibration tab has no calibration yet: add board images and calibrate".into(),
            ),
        };
        match saved {
            Ok(path) => {
                let text = format!(
                    "{}: intrinsics from the Calibration tab, saved to {}",
                    camera.name,
                    path.display()
                );
                camera.calibration =
                    Some(oscilens_core::pipeline::plan::CalibrationSource::Camera { path });
                self.log(false, text);
            }
            Err(e) => {
                let text = format!("{}: {e}", camera.name);
                self.log(true, text);
            }
        }
    }

    fn store_view(&mut self) {
        let v = &mut self.session.view;
        v.selected_markers = self.selected.clone();
        v.time_s = self.time_s;
        v.magnification = self.view3d.magnification;
        v.yaw_rad = self.view3d.yaw_rad;
        v.pitch_rad = self.view3d.pitch_rad;
        v.distance_mm = self.view3d.distance_mm;
        v.target_mm = self.view3d.target.map(Into::into);
    }

    fn restore_view(&mut self) {
        let v = &self.session.view;
        self.selected = v.selected_markers.clone();
        self.time_s = v.time_s;
        self.view3d.magnification = v.magnification;
        self.view3d.yaw_rad = v.yaw_rad;
        self.view3d.pitch_rad = v.pitch_rad;
        self.view3d.distance_mm = v.distance_mm;
        self.view3d.target = v.target_mm.map(Into::into);
        self.fit_view = false;
    }

    /// The log lines of a rigid body, a platform and an audio sync.
    fn log_motion(&mut self, processed: &Processed) {
        match &processed.rigid {
            Some(Ok(m)) => {
                self.log(
                    false,
                    format!(
                        "rigid body: 6-DOF in {} frames from {} markers; median fit RMS {:.4} mm (Motion tab)",
                        m.poses.iter().flatten().count(),
                        m.markers.len(),
                        m.median_of(|p| p.fit_rms_mm)
                    ),
                );
            }
            Some(Err(e)) => self.log(true, e.clone()),
            None => {}
        }
        if let Some(o) = &processed.platform {
            let c = &o.compensated;
            self.log(
                false,
                format!(
                    "moving platform: {} of {} frames compensated (Motion tab)",
                    c.platform.iter().flatten().count(),
                    c.platform.len()
                ),
            );
            if let Err(e) = &o.band {
                self.log(true, e.clone());
            }
        }
        if let Some(a) = &processed.audio {
            self.log(false, format!("audio sync: {}", a.describe()));
        }
    }

    fn finish_job(&mut self, ctx: &Context, result: Result<JobOutput, String>) {
        match result {
            Ok(JobOutput::Scene(path)) => {
                self.open_session(ctx, &path);
                // A stereo camera's target has its laser to compare with.
                self.tab = if matches!(self.session.input, SessionInput::Target(_)) {
                    Tab::Comparison
                } else {
                    Tab::Motion
                };
            }
            Ok(JobOutput::Pair(pair)) => {
                match &pair.result {
                    Ok((s, _)) => self.log(
                        false,
                        format!(
                            "pair: RMS {:.4} px, baseline {:.3} ± {:.3} mm",
                            s.rms_px, s.baseline_mm.0, s.baseline_mm.1
                        ),
                    ),
                    Err(e) => self.log(true, format!("pair calibration failed: {e}")),
                }
                self.pair = Some(*pair);
            }
            Ok(JobOutput::Calibration(side, run)) => {
                match &run.calibration {
                    Ok(c) => self.log(
                        false,
                        format!(
                            "calibrated from {} views: RMS {:.4} px, fx {:.2} ± {:.2} px",
                            c.view_rms_px.len(),
                            c.rms_px,
                            c.intrinsics.fx,
                            c.std.fx
                        ),
                    ),
                    Err(e) => self.log(true, format!("calibration failed: {e}")),
                }
                let panel = if side == 0 {
                    &mut self.calibration
                } else {
                    &mut self.calibration_right
                };
                panel.run = Some(*run);
                self.pair = None;
            }
            Ok(JobOutput::Dynamics(outcome)) => {
                self.dynamics_before = None;
                self.log_dynamics(&outcome);
                if let Some(processed) = &mut self.result {
                    processed.dynamics = Ok(*outcome);
                }
                self.refresh_shape_scene();
            }
            Ok(JobOutput::Report(dir)) => {
                self.log(false, format!("report written to {}", dir.display()));
                self.session.results = Some(dir.clone());
                self.report_dir = Some(dir);
            }
            Ok(JobOutput::Points(points)) => {
                for c in &points {
                    let lost = c.tracks.iter().flatten().filter(|t| t.lost).count();
                    let all = c.tracks.iter().map(Vec::len).sum::<usize>();
                    self.log(
                        false,
                        format!(
                            "{}: {} keypoints × {} frames tracked, {lost} of {all} positions lost",
                            c.camera,
                            c.tracks.first().map_or(0, Vec::len),
                            c.tracks.len()
                        ),
                    );
                }
                self.tracking.point_tracks = points;
            }
            Ok(JobOutput::Processed(processed)) => {
                let s = &processed.reconstruction.summary;
                self.log(
                    false,
                    format!(
                        "reconstructed {} markers × {} frames; reprojection RMS {:.3} -> {:.3} -> {:.4} px; {} observations rejected",
                        s.markers, s.frames, s.reprojection_rms_px.resection, s.reprojection_rms_px.partial_ba,
                        s.reprojection_rms_px.full_ba, s.rejected_observations
                    ),
                );
                if let Some((_, errors)) = &processed.demo {
                    let w = errors.worst_displacement_rms_mm;
                    self.log(
                        false,
                        format!(
                            "against the truth: worst displacement RMS X {:.4} Y {:.4} Z {:.4} mm",
                            w[0], w[1], w[2]
                        ),
                    );
                }
                match &processed.dynamics {
                    Ok(d) => self.log_dynamics(d),
                    Err(e) => self.log(true, format!("dynamics: {e}")),
                }
                self.log_motion(&processed);
                let scene = Scene::new(&processed);
                if std::mem::take(&mut self.fit_view) {
                    self.view3d.fit(&scene);
                }
                self.selected.retain(|&j| j < scene.markers);
                // One marker (a single target): its histories shown without a click;
                // a stereo camera's target moves across its view (X), not in depth.
                if scene.markers == 1 {
                    self.selected = vec![0];
                    if self.result.is_none()
                        && matches!(self.session.input, SessionInput::Target(_))
                    {
                        self.plot.axes = [true, false, false];
                    }
                }
                self.time_s = self.time_s.clamp(0.0, scene.duration_s());
                self.scene = Some(scene);
                self.result = Some(processed);
                self.refresh_shape_scene();
            }
            Err(e) => {
                self.log(true, format!("job failed: {e}"));
                if let Some(flow) = &mut self.measurement {
                    flow.run_error = Some(e.clone());
                }
                if let Some(previous) = self.dynamics_before.take() {
                    self.session.dynamics = previous;
                    self.log(
                        false,
                        "the dynamics settings are back to those of the result shown",
                    );
                }
            }
        }
    }

    fn log_dynamics(&mut self, outcome: &oscilens_core::pipeline::dynamics::DynamicsOutcome) {
        let r = &outcome.result;
        let main = r.main_axis();
        let mode = r
            .modes
            .iter()
            .find(|m| m.axis == main)
            .map_or(String::new(), |m| {
                format!(
                    "; shape {}: mode {}, MAC {:.6}",
                    r.axis_names[main], m.fit.mode, m.fit.mac
                )
            });
        let comparison = r.reference.as_ref().map_or(String::new(), |c| {
            format!(
                "; against the reference: RMSE {:.5} {}, NRMSE {:.3} %",
                c.comparison.rmse,
                r.unit,
                100.0 * c.comparison.nrmse
            )
        });
        self.log(
            false,
            format!("dynamics: excitation {:.4} Hz{mode}{comparison}", r.freq_hz),
        );
    }

    /// Rebuilds the deflection-shape animation from the last dynamics.
    fn refresh_shape_scene(&mut self) {
        self.shape_scene = match (&self.scene, &self.result) {
            (Some(scene), Some(p)) => match &p.dynamics {
                Ok(d) if d.result.unit == "mm" => Some(scene.deflection_shape(&d.result)),
                _ => None,
            },
            _ => None,
        };
    }

    /// Runs the dynamics again with the session's settings on the worker.
    pub fn start_dynamics(&mut self, ctx: &Context) {
        let Some(processed) = &self.result else {
            self.log(true, "no reconstruction to analyse yet");
            return;
        };
        let (recon, rig) = (processed.reconstruction.clone(), processed.rig.clone());
        let settings = self.session.dynamics.clone();
        self.start_job(ctx, "Dynamics", move |progress| {
            progress.update("dynamics", 0.0);
            oscilens_core::pipeline::dynamics::run_dynamics(&recon, &rig, &settings, None, &[])
                .map(|o| JobOutput::Dynamics(Box::new(o)))
        });
    }

    /// Writes the whole report — the reconstruction's files, the dynamics' CSV files,
    /// figures, UFF and summary — into `dir` on the worker.
    pub fn export_report(&mut self, ctx: &Context, dir: PathBuf) {
        let Some(processed) = &self.result else {
            self.log(true, "nothing to report yet");
            return;
        };
        let recon = processed.reconstruction.clone();
        let result = match &processed.dynamics {
            Ok(d) => d.result.clone(),
            Err(e) => {
                let text = format!("no dynamics to report: {e}");
                self.log(true, text);
                return;
            }
        };
        let inputs: Vec<PathBuf> = match &self.session.input {
            SessionInput::Files { rig, tracks } => vec![rig.clone(), tracks.clone()],
            input => input.rig().map(Path::to_path_buf).into_iter().collect(),
        };
        self.start_job(ctx, "Export report", move |progress| {
            progress.update("reconstruction files", 0.0);
            oscilens_core::pipeline::files::write_reconstruction(&recon, &dir)?;
            progress.update("dynamics report", 0.3);
            let roles = ["rig", "tracks"];
            let named: Vec<(&str, &Path)> = roles
                .iter()
                .copied()
                .zip(inputs.iter().map(PathBuf::as_path))
                .collect();
            oscilens_core::dynamics::files::write_report(&result, &named, &dir)?;
            progress.update("dynamics report", 1.0);
            Ok(JobOutput::Report(dir))
        });
    }

    fn results_tab(&mut self, ui: &mut egui::Ui) {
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
            Some(results::ResultsCommand::SetFrequency(f)) => self.session.dynamics.freq_hz = f,
            Some(results::ResultsCommand::SetReference(r)) => self.session.dynamics.reference = r,
            None => return,
        }
        self.dynamics_before = Some(previous);
        self.start_dynamics(ui.ctx());
    }

    fn report_dialog(&mut self, ctx: &Context) {
        if let Some(dir) = rfd::FileDialog::new()
            .set_title("Export the report to a folder")
            .pick_folder()
        {
            self.export_report(ctx, dir);
        }
    }

    /// Opens the last report's folder in the system's file manager.
    fn open_report_folder(&mut self) {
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
            let errors: Vec<String> = recordings::dropped_paths(ctx)
                .into_iter()
                .filter_map(|path| measurement::drop_file(plan, path).err())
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
        egui::Panel::left("session")
            .frame(side)
            .default_size(230.0)
            .show(root, |ui| self.session_panel(ui));
        let central = egui::Frame::central_panel(root.style()).fill(egui::Color32::TRANSPARENT);
        egui::CentralPanel::default()
            .frame(central)
            .show(root, |ui| {
                ui.horizontal(|ui| {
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
                    Tab::Recordings => self.recordings.ui(ui),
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
    }

    /// Selects or deselects a marker.
    pub fn toggle_marker(&mut self, j: usize) {
        if let Some(i) = self.selected.iter().position(|&s| s == j) {
            self.selected.remove(i);
        } else {
            self.selected.push(j);
        }
    }

    fn shortcuts(&mut self, ctx: &Context) {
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

    fn open_dialog(&mut self, ctx: &Context) {
        if let Some(path) = rfd::FileDialog::new()
            .add_filter("Oscilens session", &["json"])
            .pick_file()
        {
            self.open_session(ctx, &path);
        }
    }

    fn save_dialog(&mut self, save_as: bool) {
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

    fn export_dialog(&mut self) {
        let Some(dir) = rfd::FileDialog::new()
            .set_title("Export results to a folder")
            .pick_folder()
        else {
            return;
        };
        self.export_results(&dir);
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
                let result = png_export::save_region(&image, rect, pixels_per_point, &path);
                let _ = sender.send((path, result));
                repaint.request_repaint();
            }),
        ));
    }

    fn export_png_dialog(&mut self, ctx: &Context) {
        let name = if self.tab == Tab::TimeHistories {
            "time_histories.png"
        } else {
            "3d_view.png"
        };
        if let Some(path) = rfd::FileDialog::new()
            .add_filter("PNG image", &["png"])
            .set_file_name(name)
            .save_file()
        {
            self.export_view_png(ctx, path);
        }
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

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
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

    fn status_bar(&mut self, ui: &mut egui::Ui) {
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
            if let Some((text, at)) = &self.notification
                && at.elapsed().as_secs() < NOTIFICATION_SECS
            {
                ui.separator();
                ui.colored_label(ui.visuals().error_fg_color, text);
            }
        });
    }

    fn session_panel(&mut self, ui: &mut egui::Ui) {
        if let Some(flow) = &mut self.measurement {
            let busy = self.worker.is_some();
            let command = flow.ui(ui, &mut self.session, busy);
            if let Some(e) = flow.autosave(&self.session) {
                self.log(true, format!("the measurement's session file: {e}"));
            }
            if let Some(c) = command {
                self.flow_command(ui.ctx(), c);
            }
            if self.scene.is_some() {
                ui.separator();
                ui.label("Result: see the 3D view and the time histories.");
            }
            return;
        }
        ui.heading("Session");
        let input = match &self.session.input {
            SessionInput::Demo => "synthetic demo rig".to_string(),
            SessionInput::Files { rig, tracks } => {
                format!("{} + {}", rig.display(), tracks.display())
            }
            SessionInput::Frames { rig, cameras } => {
                format!("{} + frames of {} cameras", rig.display(), cameras.len())
            }
            SessionInput::Events { rig, cameras, .. } => {
                format!("{} + events of {} cameras", rig.display(), cameras.len())
            }
            SessionInput::Keypoints { rig, cameras } => {
                format!("{} + keypoints of {} cameras", rig.display(), cameras.len())
            }
            SessionInput::Platform(p) => format!(
                "moving platform: REF pair {} ({} reference points), ROI pair {}",
                p.reference.rig.display(),
                p.reference.cameras.first().map_or(0, |c| c.points_px.len()),
                p.roi.rig.display()
            ),
            SessionInput::Resection(r) => format!(
                "rigid body seen by {} alone ({} targets of {})",
                r.camera.camera,
                r.camera.points_px.len(),
                r.targets.display()
            ),
            SessionInput::Target(t) => format!(
                "one target seen by a stereo camera ({}; {} and {})",
                t.stereo.display(),
                t.left.recording.display(),
                t.right.recording.display()
            ),
        };
        ui.label(format!("Input: {input}"));
        if let Some(p) = &self.session_path {
            ui.label(format!("File: {}", p.display()));
        }
        ui.separator();
        ui.label("Steps");
        let step = |done: bool, running: bool| {
            if running {
                "running"
            } else if done {
                "done"
            } else {
                "pending"
            }
        };
        let done = self.scene.is_some();
        // The steps each kind of session runs.
        let steps: &[&str] = match self.session.input {
            SessionInput::Frames { .. } => &["Grid tracking", "Resection", "Partial BA", "Full BA"],
            SessionInput::Demo | SessionInput::Files { .. } | SessionInput::Events { .. } => {
                &["Resection", "Partial BA", "Full BA"]
            }
            SessionInput::Keypoints { .. } | SessionInput::Platform(_) => {
                &["Keypoint tracking", "Triangulation"]
            }
            SessionInput::Resection(_) => &["Keypoint tracking", "Resection per frame"],
            SessionInput::Target(_) => &["Target tracking (both views)", "Triangulation"],
        };
        for name in steps {
            ui.label(format!("{name}: {}", step(done, self.busy())));
        }
        match self.result.as_ref().map(|p| &p.dynamics) {
            Some(Ok(d)) => ui.label(format!("Dynamics: done, {:.4} Hz", d.result.freq_hz)),
            Some(Err(_)) => ui.colored_label(
                ui.visuals().error_fg_color,
                "Dynamics: failed (see the Log)",
            ),
            None => ui.label(format!("Dynamics: {}", step(false, self.busy()))),
        };
        ui.separator();
        if let Some(scene) = &self.scene {
            ui.label(format!("Cameras ({})", scene.cameras.len()));
            for c in &scene.cameras {
                ui.label(format!(
                    "  {} at ({:.0}, {:.0}, {:.0}) mm",
                    c.name, c.centre.x, c.centre.y, c.centre.z
                ));
            }
            ui.separator();
            ui.label(format!("Markers ({})", scene.markers));
            let mut toggle = None;
            egui::ScrollArea::vertical().show(ui, |ui| {
                egui::Grid::new("markers").num_columns(2).show(ui, |ui| {
                    for j in 0..scene.markers {
                        let on = self.selected.contains(&j);
                        if ui.selectable_label(on, format!("marker {j}")).clicked() {
                            toggle = Some(j);
                        }
                        ui.label(format!("{:.3} mm", scene.amplitude_mm[j]));
                        ui.end_row();
                    }
                });
            });
            if let Some(j) = toggle {
                self.toggle_marker(j);
            }
        } else if self.offer_demo && !self.busy() {
            ui.label("Welcome to Oscilens.");
            if ui.button("Open the demo").clicked() {
                self.open_demo(ui.ctx());
            }
            if ui.button("Open the rigid-body demo").clicked() {
                self.open_scene_demo(ui.ctx(), SceneDemo::RigidBody);
            }
            if ui.button("Open the moving-platform demo").clicked() {
                self.open_scene_demo(ui.ctx(), SceneDemo::MovingPlatform);
            }
            if ui.button("Open the stereo-camera target demo").clicked() {
                self.open_scene_demo(ui.ctx(), SceneDemo::Binocular);
            }
        }
    }

    fn time_controls(&mut self, ui: &mut egui::Ui) {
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

    fn log_tab(&mut self, ui: &mut egui::Ui) {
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

    fn windows(&mut self, ctx: &Context) {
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
