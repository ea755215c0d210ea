//! The new-measurement flow on the session panel: cameras and recordings,
//! calibration, target, clicks, sync, run. Each step shows its state and can be
//! revisited; the plan lives in the session (`Session::plan`), which is written to the
//! measurement folder whenever it changes. The checks are the core's
//! (`pipeline::plan`); this module draws them and their messages.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};

use egui::{Color32, RichText, Ui};
use oscilens_core::pipeline::plan::Workflow;
use oscilens_core::pipeline::plan::{
    CalibrationSource, MAX_CAMERAS, MeasurementPlan, PlannedCamera, PlannedTarget, RecordingInfo,
    Step, StepError,
};
use oscilens_core::pipeline::rig_files::Side;
use oscilens_core::pipeline::session::{Session, SessionInput};
use oscilens_core::progress::Silent;
use oscilens_core::rig::Rig;

/// What the flow asks the workbench to do.
#[derive(Debug, Clone, PartialEq)]
pub enum FlowCommand {
    /// Show the Tracking tab (the clicks).
    OpenTracking,
    /// Save the Calibration tab's result as camera `index`'s camera file.
    UseCalibrationTab(usize),
    /// Run the sync check of the event cameras.
    SyncEvents,
    /// Track and reconstruct.
    Run,
}

/// The sync check's answer: per camera its lag (µs) and, where the correlation
/// repeats, what the user must know about it; or why it failed.
pub type SyncAnswer = Result<Vec<(f64, Option<String>)>, String>;

/// A recording's summary and its first frame (events: made as the tracker makes
/// them), read on a thread.
type ProbeAnswer = (
    Result<RecordingInfo, String>,
    Option<oscilens_core::imgproc::GrayImage>,
);

/// One camera's recording summary, read on a thread.
struct Probe {
    path: PathBuf,
    info: Option<Result<RecordingInfo, String>>,
    first_frame: Option<oscilens_core::imgproc::GrayImage>,
    texture: Option<egui::TextureHandle>,
    receiver: Option<Receiver<ProbeAnswer>>,
}

/// The flow's state beside the plan.
pub struct MeasurementPanel {
    /// Where `rig.json`, `session.json` and saved camera files go.
    pub folder: PathBuf,
    probes: Vec<Probe>,
    /// The rig of the plan once steps 1–3 hold, or where they do not.
    pub checked: Option<Result<Rig, StepError>>,
    /// Why the clicks cannot be tracked (checked before a run).
    pub clicks_error: Option<String>,
    /// Why the last run or sync failed.
    pub run_error: Option<String>,
    /// The session as last written.
    saved: Option<Session>,
    /// The plan as last checked.
    checked_plan: Option<MeasurementPlan>,
    /// The sync check running on a thread: each camera's lag (µs) and what the user
    /// must know about it.
    pub sync: Option<Receiver<SyncAnswer>>,
    /// The last sync check's notes, one per camera whose lag is ambiguous.
    pub sync_notes: Vec<String>,
    /// The rigid body's markers as typed (e.g. "0, 1, 2"; empty: every marker).
    rigid_markers: String,
    /// A single target's picks in its two views.
    target_picks: super::target_flow::TargetPicks,
}

impl MeasurementPanel {
    /// A flow writing into `folder`.
    pub fn new(folder: PathBuf) -> Self {
        Self {
            folder,
            probes: Vec::new(),
            checked: None,
            clicks_error: None,
            run_error: None,
            saved: None,
            checked_plan: None,
            sync: None,
            sync_notes: Vec::new(),
            rigid_markers: String::new(),
            target_picks: Default::default(),
        }
    }

    /// The session file of the measurement.
    pub fn session_path(&self) -> PathBuf {
        self.folder.join("session.json")
    }

    /// Each camera's summary, read once per recording path; true when one started or
    /// finished.
    fn probe(&mut self, plan: &MeasurementPlan) -> bool {
        let mut changed = false;
        self.probes.truncate(plan.cameras.len());
        for (k, c) in plan.cameras.iter().enumerate() {
            // A camera without a recording holds an empty probe (no path, no thread).
            let path = c.recording.clone().unwrap_or_default();
            if self.probes.get(k).is_some_and(|p| p.path == path) {
                continue;
            }
            changed = true;
            let events = plan.tracker.preview_frames();
            let receiver = c.recording.as_ref().map(|p| {
                let (tx, rx) = channel();
                let p = p.clone();
                std::thread::spawn(move || {
                    let info = RecordingInfo::read(&p, &Silent).map_err(|e| {
                        format!(
                            "{}: {}",
                            p.display(),
                            oscilens_core::pipeline::error_chain(&e)
                        )
                    });
                    let first = info.is_ok().then(|| {
                        oscilens_core::frames::open_with(&p, events)
                            .ok()
                            .and_then(|mut s| s.read(0).ok())
                    });
                    let _ = tx.send((info, first.flatten()));
                });
                rx
            });
            let probe = Probe {
                path,
                info: None,
                first_frame: None,
                texture: None,
                receiver,
            };
            // The cameras are visited in order after the truncation: k ≤ len.
            if k < self.probes.len() {
                self.probes[k] = probe;
            } else {
                self.probes.push(probe);
            }
        }
        for p in &mut self.probes {
            if let Some(rx) = &p.receiver
                && let Ok((info, first)) = rx.try_recv()
            {
                p.info = Some(info);
                p.first_frame = first;
                p.receiver = None;
                changed = true;
            }
        }
        changed
    }

    /// True while a recording is read or the sync check runs.
    pub fn busy(&self) -> bool {
        self.sync.is_some()
            || self.probes.iter().any(|p| p.receiver.is_some())
            || self.target_picks.busy()
    }

    /// True when the recordings read so far are event recordings.
    fn events(&self) -> bool {
        self.probes
            .iter()
            .any(|p| matches!(&p.info, Some(Ok(i)) if i.is_events()))
    }

    /// The summaries of every camera's recording, once all are read and opened.
    fn infos(&self, plan: &MeasurementPlan) -> Option<Vec<RecordingInfo>> {
        if self.probes.len() != plan.cameras.len() {
            return None;
        }
        self.probes
            .iter()
            .map(|p| p.info.as_ref()?.as_ref().ok().cloned())
            .collect()
    }

    /// Checks steps 1–3; on success writes `rig.json` and sets the session's input
    /// (keeping the clicks already made).
    fn check(&mut self, session: &mut Session) {
        let Some(plan) = &session.plan else { return };
        if let Some((k, e)) = self.probes.iter().enumerate().find_map(|(k, p)| {
            p.info
                .as_ref()
                .and_then(|i| i.as_ref().err())
                .map(|e| (k, e))
        }) {
            let name = &plan.cameras[k].name;
            self.checked = Some(Err(StepError {
                step: Step::Recordings,
                what: format!("{name}: the recording does not open: {e}"),
            }));
            return;
        }
        let Some(infos) = self.infos(plan) else {
            self.checked = Some(Err(StepError {
                step: Step::Recordings,
                what: if plan.cameras.iter().any(|c| c.recording.is_none()) {
                    "every camera needs its recording".into()
                } else {
                    "reading the recordings…".into()
                },
            }));
            return;
        };
        let plan = plan.clone();
        let was_events = matches!(session.input, SessionInput::Events { .. });
        let checked = plan.apply(&infos, &self.folder, session);
        if checked.is_ok() && !was_events && matches!(session.input, SessionInput::Events { .. }) {
            // No rest frame for event cameras: each marker's mean is its reference.
            session.settings.reference = oscilens_core::pipeline::Reference::Mean.to_string();
        }
        self.checked = Some(checked);
    }

    /// Writes the session file when it changed; the error, if any.
    pub fn autosave(&mut self, session: &Session) -> Option<String> {
        if self.saved.as_ref() == Some(session) {
            return None;
        }
        self.saved = Some(session.clone());
        oscilens_core::pipeline::files::ensure_dir(&self.folder)
            .and_then(|()| session.write(&self.session_path()))
            .err()
            .map(|e| e.to_string())
    }

    /// Checks the corner clicks of a grid measurement against the rig (a homography
    /// from each camera's four clicks); the first camera whose clicks do not fit.
    pub fn check_clicks(&mut self, session: &Session) -> bool {
        let Some(Ok(rig)) = &self.checked else {
            return false;
        };
        let corners: Vec<(&str, [[f64; 2]; 4])> = match &session.input {
            SessionInput::Frames { cameras, .. } => cameras
                .iter()
                .map(|c| (c.camera.as_str(), c.corners_px))
                .collect(),
            SessionInput::Events { cameras, .. } => cameras
                .iter()
                .map(|c| (c.camera.as_str(), c.corners_px))
                .collect(),
            _ => Vec::new(),
        };
        self.clicks_error = None;
        for (name, px) in corners {
            let px = px.map(|[u, v]| nalgebra::Vector2::new(u, v));
            if px.iter().all(|p| p.norm() == 0.0) {
                self.clicks_error = Some(format!("{name}: the four corners are not clicked yet"));
                return false;
            }
            if let Err(e) =
                oscilens_core::track::grid::GridTracker::new(&rig.grid, px, Default::default())
            {
                self.clicks_error = Some(format!(
                    "{name}: the clicks do not fit the {}×{} grid ({e}); click markers 0, {}, {}, {} in that order",
                    rig.grid.rows,
                    rig.grid.cols,
                    rig.grid.cols - 1,
                    rig.grid.rows * rig.grid.cols - 1,
                    (rig.grid.rows - 1) * rig.grid.cols
                ));
                return false;
            }
        }
        true
    }

    /// Draws the flow; edits the plan and the session; what to do next.
    pub fn ui(&mut self, ui: &mut Ui, session: &mut Session, busy: bool) -> Option<FlowCommand> {
        if session.plan.is_none() {
            session.plan = Some(MeasurementPlan::default());
        }
        if let Some(rx) = &self.sync
            && let Ok(result) = rx.try_recv()
        {
            self.sync = None;
            match result {
                Ok(lags) => {
                    self.sync_notes.clear();
                    if let SessionInput::Events { cameras, .. } = &mut session.input {
                        for (c, (lag, note)) in cameras.iter_mut().zip(lags) {
                            c.lag_us = lag;
                            if let Some(n) = note {
                                self.sync_notes.push(format!("{}: {n}", c.camera));
                            }
                        }
                    }
                    self.run_error = None;
                }
                Err(e) => self.run_error = Some(format!("sync check: {e}")),
            }
        }
        let probed = self.probe(session.plan.as_ref().expect("set above"));
        if self.busy() {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(50));
        }
        ui.heading("New measurement");
        ui.label(format!("Folder: {}", self.folder.display()));
        let mut command = None;
        let error_on = |checked: &Option<Result<Rig, StepError>>, step: Step| match checked {
            Some(Err(e)) if e.step == step => Some(e.what.clone()),
            _ => None,
        };
        let checked = self.checked.clone();
        egui::ScrollArea::vertical().show(ui, |ui| {
            let plan = session.plan.as_mut().expect("set above");
            step_header(ui, "What is measured", None);
            workflow_ui(ui, plan, &mut self.rigid_markers);
            step_header(
                ui,
                "1. Cameras and recordings",
                error_on(&checked, Step::Recordings),
            );
            self.recordings_ui(ui, plan);
            step_header(ui, "2. Calibration", error_on(&checked, Step::Calibration));
            if let Some(k) = calibration_ui(ui, plan) {
                command = Some(FlowCommand::UseCalibrationTab(k));
            }
            step_header(ui, "3. Target", error_on(&checked, Step::Target));
            match &mut plan.workflow {
                Workflow::SingleTarget { settings, .. } => {
                    super::target_flow::settings_ui(ui, settings);
                }
                _ => target_ui(ui, plan),
            }
            if self.events() {
                event_tracker_ui(ui, plan);
            }
            let ready = matches!(checked, Some(Ok(_)));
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
            step_header(ui, "5. Sync", None);
            if ready && sync_ui(ui, session, self.sync.is_some()) {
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
        });
        if probed || session.plan != self.checked_plan || self.checked.is_none() {
            self.checked_plan = session.plan.clone();
            self.check(session);
        }
        command
    }

    fn recordings_ui(&mut self, ui: &mut Ui, plan: &mut MeasurementPlan) {
        let mut remove = None;
        for (k, c) in plan.cameras.iter_mut().enumerate() {
            ui.horizontal(|ui| {
                ui.add(egui::TextEdit::singleline(&mut c.name).desired_width(60.0));
                let mut text = c
                    .recording
                    .as_ref()
                    .map_or(String::new(), |p| p.display().to_string());
                let edit = ui.add(
                    egui::TextEdit::singleline(&mut text)
                        .hint_text("recording: folder, video or events")
                        .desired_width(220.0),
                );
                if edit.changed() {
                    c.recording = (!text.is_empty()).then(|| PathBuf::from(&text));
                }
                edit.on_hover_text(format!("{} recording", c.name));
                if ui
                    .button("…")
                    .on_hover_text("Choose the recording")
                    .clicked()
                    && let Some(p) = rfd::FileDialog::new().pick_file()
                {
                    c.recording = Some(p);
                }
                if ui
                    .button("Remove")
                    .on_hover_text("Remove the camera")
                    .clicked()
                {
                    remove = Some(k);
                }
            });
            match self
                .probes
                .get_mut(k)
                .map(|p| (&p.info, &p.first_frame, &mut p.texture))
            {
                Some((Some(Ok(info)), first, texture)) => {
                    let text = format!("  {}", info.describe());
                    match first {
                        Some(image) => {
                            let texture = texture.get_or_insert_with(|| {
                                super::tracking::frames::grey_texture(
                                    ui.ctx(),
                                    &format!("first frame of {}", c.name),
                                    image,
                                )
                            });
                            egui::CollapsingHeader::new(text)
                                .id_salt(("first frame", k))
                                .show(ui, |ui| {
                                    let size = texture.size_vec2();
                                    let scale = (240.0 / size.x).min(1.0);
                                    ui.image((texture.id(), size * scale))
                                        .on_hover_text(format!("{}: first frame", c.name));
                                });
                        }
                        None => {
                            ui.label(text);
                        }
                    }
                }
                Some((Some(Err(e)), ..)) => {
                    ui.colored_label(ui.visuals().error_fg_color, format!("  {e}"));
                }
                _ if c.recording.is_some() => {
                    ui.label("  reading…");
                }
                _ => {}
            }
        }
        if let Some(k) = remove {
            plan.cameras.remove(k);
            self.probes.clear();
        }
        ui.horizontal(|ui| {
            if ui
                .add_enabled(
                    plan.cameras.len() < MAX_CAMERAS,
                    egui::Button::new("Add camera"),
                )
                .clicked()
            {
                add_camera(plan, None);
            }
            ui.label("or drop recordings on the window");
        });
        let no_rate = self
            .probes
            .iter()
            .any(|p| matches!(&p.info, Some(Ok(RecordingInfo::Frames(v))) if v.fps.is_none()));
        if no_rate {
            let mut fps = plan.fps.unwrap_or(0.0);
            ui.horizontal(|ui| {
                ui.label("Frame rate (not in the files):");
                if ui
                    .add(
                        egui::DragValue::new(&mut fps)
                            .range(0.0..=1e7)
                            .suffix(" frames/s"),
                    )
                    .changed()
                {
                    plan.fps = (fps > 0.0).then_some(fps);
                }
            });
        }
    }
}

/// A file dropped on the window: a camera or stereo file calibrates the first cameras
/// without a calibration (a stereo file two of them, left then right; a single
/// target's cameras, whatever they had); anything else is a new camera's recording.
pub fn drop_file(plan: &mut MeasurementPlan, path: PathBuf) -> Result<(), String> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if !oscilens_core::pipeline::plan::CALIBRATION_EXTENSIONS.contains(&ext.as_str()) {
        if plan.cameras.len() >= MAX_CAMERAS {
            return Err(format!(
                "{}: a measurement has at most {MAX_CAMERAS} cameras",
                path.display()
            ));
        }
        add_camera(plan, Some(path));
        return Ok(());
    }
    let sources = oscilens_core::pipeline::plan::calibrations_in(&path)
        .map_err(|e| oscilens_core::pipeline::error_chain(&e))?;
    // A single target's stereo file calibrates its one side-by-side recording, or
    // its left and right recordings.
    if matches!(plan.workflow, Workflow::SingleTarget { .. }) {
        for (camera, source) in plan.cameras.iter_mut().zip(sources) {
            camera.calibration = Some(source);
        }
        return Ok(());
    }
    let mut free = plan.cameras.iter_mut().filter(|c| c.calibration.is_none());
    for source in sources {
        let camera = free.next().ok_or_else(|| {
            format!(
                "{}: every camera already has its calibration",
                path.display()
            )
        })?;
        camera.calibration = Some(source);
    }
    Ok(())
}

/// Adds a camera named after its position (cam1, cam2, …), with `recording`.
pub fn add_camera(plan: &mut MeasurementPlan, recording: Option<PathBuf>) {
    if plan.cameras.len() >= MAX_CAMERAS {
        return;
    }
    let name = (1..)
        .map(|k| format!("cam{k}"))
        .find(|n| plan.cameras.iter().all(|c| &c.name != n))
        .expect("a free name");
    plan.cameras.push(PlannedCamera {
        name,
        recording,
        calibration: None,
    });
}

fn step_header(ui: &mut Ui, title: &str, error: Option<String>) {
    ui.separator();
    ui.label(RichText::new(title).strong());
    if let Some(e) = error {
        ui.colored_label(ui.visuals().error_fg_color, e);
    }
}

/// Each camera's calibration source; a camera whose "from the Calibration tab" was
/// clicked.
fn calibration_ui(ui: &mut Ui, plan: &mut MeasurementPlan) -> Option<usize> {
    let mut from_tab = None;
    for (k, c) in plan.cameras.iter_mut().enumerate() {
        ui.horizontal(|ui| {
            ui.label(&c.name);
            let (mut text, mut kind) = match &c.calibration {
                None => (String::new(), 0),
                Some(CalibrationSource::Camera { path }) => (path.display().to_string(), 0),
                Some(CalibrationSource::Stereo {
                    path,
                    side: Side::Left,
                }) => (path.display().to_string(), 1),
                Some(CalibrationSource::Stereo {
                    path,
                    side: Side::Right,
                }) => (path.display().to_string(), 2),
            };
            let before = (text.clone(), kind);
            egui::ComboBox::from_id_salt(("calibration kind", k))
                .width(110.0)
                .selected_text(["camera file", "stereo: left", "stereo: right"][kind])
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut kind, 0, "camera file");
                    ui.selectable_value(&mut kind, 1, "stereo: left");
                    ui.selectable_value(&mut kind, 2, "stereo: right");
                });
            ui.add(
                egui::TextEdit::singleline(&mut text)
                    .hint_text(".json, .yml, .xml")
                    .desired_width(180.0),
            )
            .on_hover_text(format!("{} calibration", c.name));
            if ui
                .button("…")
                .on_hover_text("Choose the camera or stereo file")
                .clicked()
                && let Some(p) = rfd::FileDialog::new()
                    .add_filter("camera or stereo file", &["json", "yml", "yaml", "xml"])
                    .pick_file()
            {
                text = p.display().to_string();
            }
            if ui.button("From the Calibration tab").clicked() {
                from_tab = Some(k);
            }
            if (text.clone(), kind) != before {
                let path = PathBuf::from(&text);
                c.calibration = (!text.is_empty()).then_some(match kind {
                    0 => CalibrationSource::Camera { path },
                    1 => CalibrationSource::Stereo {
                        path,
                        side: Side::Left,
                    },
                    _ => CalibrationSource::Stereo {
                        path,
                        side: Side::Right,
                    },
                });
            }
        });
    }
    from_tab
}

/// What the measurement gives, and the options of a rigid body or a platform.
fn workflow_ui(ui: &mut Ui, plan: &mut MeasurementPlan, markers_text: &mut String) {
    use oscilens_core::dynamics::rigid::RigidReference;
    let mut kind = match plan.workflow {
        Workflow::Trajectories => 0,
        Workflow::RigidBody { .. } => 1,
        Workflow::MovingPlatform { .. } => 2,
        Workflow::SingleTarget { .. } => 3,
    };
    let before = kind;
    ui.horizontal_wrapped(|ui| {
        ui.radio_value(&mut kind, 0, "Displacements (3-D trajectories)");
        ui.radio_value(&mut kind, 1, "Rigid body (6-DOF, two or more cameras)");
        ui.radio_value(&mut kind, 2, "Moving platform (two stereo pairs)");
        ui.radio_value(&mut kind, 3, "Single target (stereo camera)");
    });
    if kind != before {
        plan.workflow = match kind {
            1 => Workflow::RigidBody {
                markers: Vec::new(),
                reference: RigidReference::First,
                targets: None,
            },
            2 => {
                plan.target = oscilens_core::pipeline::plan::PlannedTarget::Keypoints;
                Workflow::MovingPlatform { pair: None }
            }
            3 => Workflow::SingleTarget {
                layout: Default::default(),
                settings: Default::default(),
            },
            _ => Workflow::Trajectories,
        };
        markers_text.clear();
    }
    match &mut plan.workflow {
        Workflow::Trajectories => {}
        Workflow::RigidBody {
            markers,
            reference,
            targets,
        } => {
            ui.horizontal(|ui| {
                ui.label("Markers on the body:");
                if ui
                    .add(
                        egui::TextEdit::singleline(markers_text)
                            .hint_text("all, or e.g. 0, 1, 2, 5"),
                    )
                    .changed()
                {
                    let parsed: Result<Vec<usize>, _> = markers_text
                        .split(',')
                        .map(str::trim)
                        .filter(|t| !t.is_empty())
                        .map(str::parse)
                        .collect();
                    if let Ok(m) = parsed {
                        *markers = m;
                    }
                }
                ui.label("from");
                egui::ComboBox::from_id_salt("rigid_reference")
                    .selected_text(reference.to_string())
                    .show_ui(ui, |ui| {
                        ui.selectable_value(reference, RigidReference::First, "first");
                        ui.selectable_value(reference, RigidReference::Mean, "mean");
                    });
            });
            file_field(
                ui,
                "One camera: the targets on the body (targets.csv):",
                targets,
                ("marker,x_mm,y_mm,z_mm", "csv"),
            );
            ui.label("The 6-DOF (tx, ty, tz mm; ω, φ, κ °) of the body from its reference pose, with σ, on the Motion tab and in sixdof.csv: from two or more cameras by triangulation, from one by a resection per frame against the targets (picked as keypoints in their order).");
        }
        Workflow::SingleTarget { layout, .. } => {
            use oscilens_core::frames::split::StereoLayout;
            ui.label("One marker seen by a stereo camera: one recording holding both views (a side-by-side camera), or its left and right recordings; calibrated by the camera's stereo file. The marker's 3-D history is in the left camera's frame (its optical centre the origin, mm).");
            if plan.cameras.len() == 1 {
                ui.horizontal(|ui| {
                    ui.label("The frames hold the views");
                    ui.radio_value(layout, StereoLayout::SideBySide, "side by side");
                    ui.radio_value(layout, StereoLayout::TopBottom, "top and bottom");
                });
            }
        }
        Workflow::MovingPlatform { pair } => {
            ui.label("Cameras 1–2: the pair that sees the stationary reference points (REF); cameras 3–4: the pair that sees the structure (ROI); each pair calibrated by its stereo file (left, right).");
            file_field(
                ui,
                "ROI-to-REF transform (pair.json):",
                pair,
                ("from `oscilens platform --target …`", "json"),
            );
        }
    }
}

/// A labelled file path (`hint` in the empty field) with a Browse… button for files
/// ending in `extension`; empty is None.
fn file_field(
    ui: &mut Ui,
    label: &str,
    path: &mut Option<PathBuf>,
    (hint, extension): (&str, &str),
) {
    ui.horizontal(|ui| {
        ui.label(label);
        let mut text = path
            .as_ref()
            .map_or(String::new(), |p| p.display().to_string());
        if ui
            .add(egui::TextEdit::singleline(&mut text).hint_text(hint))
            .changed()
        {
            *path = (!text.is_empty()).then(|| PathBuf::from(&text));
        }
        if ui.button("Browse…").clicked()
            && let Some(p) = rfd::FileDialog::new()
                .add_filter(extension, &[extension])
                .pick_file()
        {
            *path = Some(p);
        }
    });
}

fn target_ui(ui: &mut Ui, plan: &mut MeasurementPlan) {
    let mut grid = matches!(plan.target, PlannedTarget::Grid { .. });
    ui.horizontal(|ui| {
        ui.radio_value(&mut grid, true, "Marker grid");
        ui.radio_value(&mut grid, false, "Natural keypoints");
    });
    match (&mut plan.target, grid) {
        (PlannedTarget::Keypoints, true) => plan.target = MeasurementPlan::default().target,
        (PlannedTarget::Grid { .. }, false) => plan.target = PlannedTarget::Keypoints,
        _ => {}
    }
    if let PlannedTarget::Grid {
        rows,
        cols,
        spacing_mm,
        spacing_y_mm,
        marker_mm,
        dark_markers,
    } = &mut plan.target
    {
        egui::Grid::new("grid target")
            .num_columns(2)
            .show(ui, |ui| {
                ui.label("Rows × columns");
                ui.horizontal(|ui| {
                    ui.add(egui::DragValue::new(rows).range(2..=100));
                    ui.label("×");
                    ui.add(egui::DragValue::new(cols).range(2..=100));
                });
                ui.end_row();
                ui.label("Along a row");
                ui.add(
                    egui::DragValue::new(spacing_mm)
                        .range(0.01..=10_000.0)
                        .suffix(" mm"),
                );
                ui.end_row();
                ui.label("Between rows");
                ui.add(
                    egui::DragValue::new(spacing_y_mm)
                        .range(0.01..=10_000.0)
                        .suffix(" mm"),
                );
                ui.end_row();
                ui.label("Marker diameter");
                ui.add(
                    egui::DragValue::new(marker_mm)
                        .range(0.01..=1000.0)
                        .suffix(" mm"),
                );
                ui.end_row();
            });
        ui.horizontal(|ui| {
            ui.radio_value(dark_markers, false, "White markers on a dark face");
            ui.radio_value(dark_markers, true, "Dark markers on a light face");
        });
        grid_drawing(ui, *rows, *cols);
    } else {
        ui.label("Keypoints: two or more cameras with known poses (a stereo file).");
    }
}

/// How the event cameras' tracks are made: the moment tracker or frames made from the
/// events and the grid tracker, each at its sample rate.
fn event_tracker_ui(ui: &mut Ui, plan: &mut MeasurementPlan) {
    use oscilens_core::events::reconstruct::Method;
    use oscilens_core::events::to_frames::{EventFrameOptions, Timing};
    use oscilens_core::pipeline::session::EventTracker;
    let mut moments = matches!(plan.tracker, EventTracker::Moments { .. });
    let rate = match &plan.tracker {
        EventTracker::Moments { rate_hz, .. } => *rate_hz,
        EventTracker::Frames { frames } => match frames.timing {
            Timing::FixedRate { rate_hz, .. } => rate_hz,
            Timing::EventCount { .. } => 1000.0,
        },
    };
    let mut new_rate = rate;
    ui.horizontal(|ui| {
        ui.label("Event tracker:");
        ui.radio_value(&mut moments, true, "moments (motion under a few pixels)")
            .on_hover_text("Each marker's centre from its events, sampled at the rate");
        ui.radio_value(&mut moments, false, "frames + grid tracker (large motion)")
            .on_hover_text(
                "Anchored frames made from the events at the rate, then the grid tracker",
            );
    });
    ui.horizontal(|ui| {
        ui.label("Samples per second");
        ui.add(
            egui::DragValue::new(&mut new_rate)
                .range(1.0..=1e6)
                .suffix(" Hz"),
        );
    });
    if moments == matches!(plan.tracker, EventTracker::Moments { .. }) && new_rate == rate {
        return;
    }
    let Ok(timing) = Timing::fixed(new_rate, None, Some(0.0)) else {
        return;
    };
    let method = Method::Anchored {
        window_ms: oscilens_core::events::reconstruct::DEFAULT_ANCHOR_MS,
    };
    match (&mut plan.tracker, moments) {
        (EventTracker::Moments { rate_hz, .. }, true) => *rate_hz = new_rate,
        (EventTracker::Frames { frames }, false) => frames.timing = timing,
        (_, true) => {
            let mut tracker = EventTracker::default();
            if let EventTracker::Moments { rate_hz, .. } = &mut tracker {
                *rate_hz = new_rate;
            }
            plan.tracker = tracker;
        }
        (_, false) => {
            plan.tracker = EventTracker::Frames {
                frames: EventFrameOptions {
                    timing,
                    method,
                    full_scale: None,
                },
            }
        }
    }
}

/// The grid with its marker numbers; the four corners in click order (1–4).
fn grid_drawing(ui: &mut Ui, rows: usize, cols: usize) {
    // Wider steps along a row than between rows: a label ("27 (4)") is wider than tall.
    let width = ui.available_width().min(360.0);
    let step_x = (width / cols.max(1) as f32).clamp(6.0, 60.0);
    let step_y = (260.0 / rows.max(1) as f32).clamp(6.0, 40.0);
    let step = step_x.min(step_y);
    let size = egui::vec2(step_x * cols as f32, step_y * rows as f32);
    let (rect, _) = ui.allocate_exact_size(size + egui::vec2(8.0, 8.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    let origin = rect.min + egui::vec2(4.0 + step_x / 2.0, 4.0 + step_y / 2.0);
    let corners = oscilens_core::track::grid::corner_markers(&oscilens_core::rig::Grid {
        rows,
        cols,
        nominal_mm: vec![[0.0; 3]; rows * cols],
        marker_diameter_mm: None,
        beam: None,
        dark_markers: false,
    });
    ui.label(format!(
        "Click order: 1 = marker {}, 2 = marker {}, 3 = marker {}, 4 = marker {}",
        corners[0], corners[1], corners[2], corners[3]
    ));
    let text = ui.visuals().text_color();
    for j in 0..rows * cols {
        let at = origin + egui::vec2((j % cols) as f32 * step_x, (j / cols) as f32 * step_y);
        let click = corners.iter().position(|&c| c == j);
        let colour = if click.is_some() {
            Color32::from_rgb(255, 160, 40)
        } else {
            text
        };
        painter.circle_filled(at, (step * 0.18).max(2.0), colour);
        if step >= 14.0 {
            let label = match click {
                Some(i) => format!("{j} ({})", i + 1),
                None => j.to_string(),
            };
            painter.text(
                at + egui::vec2(0.0, step * 0.3),
                egui::Align2::CENTER_TOP,
                label,
                egui::FontId::proportional(9.0),
                text,
            );
        }
    }
}

/// The clock offsets: frame cameras' offsets (µs) in the settings, event cameras'
/// lags in the input; true when the sync check is asked for.
fn sync_ui(ui: &mut Ui, session: &mut Session, running: bool) -> bool {
    let mut run = false;
    match &mut session.input {
        SessionInput::Events { cameras, .. } => {
            for c in cameras.iter_mut() {
                ui.horizontal(|ui| {
                    ui.label(format!("{} lag", c.camera));
                    ui.add(egui::DragValue::new(&mut c.lag_us).speed(1.0).suffix(" µs"));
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
                    ui.add(egui::DragValue::new(offset).speed(1.0).suffix(" µs"));
                });
            }
            session.settings.clock_offsets_us.retain(|_, v| *v != 0.0);
            ui.label("A frame exposed late by a fraction of a frame: its tracks are interpolated to the first camera's times.");
        }
        _ => {}
    }
    run
}

/// Each event camera's lag behind the first (µs) by the sync check of brightness
/// reversals, run on a thread; where the correlation repeats (a steady vibration) the
/// lag nearest zero, with the note that says so.
pub fn start_sync(recordings: Vec<PathBuf>) -> Receiver<SyncAnswer> {
    use oscilens_core::pipeline::recordings::{SyncOptions, SyncSignal, sync_events};
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        let options = SyncOptions {
            bin_us: 20.0,
            signal: SyncSignal::Reversals,
            ..SyncOptions::default()
        };
        let result = std::iter::once(Ok((0.0, None)))
            .chain(recordings[1..].iter().map(|b| {
                sync_events(&recordings[0], b, options, &Silent)
                    .map(|s| (s.nearest_zero_us(), s.ambiguity()))
                    .map_err(|e| format!("{}: {e}", b.display()))
            }))
            .collect();
        let _ = tx.send(result);
    });
    rx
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

/// Where the Calibration tab's result for camera `name` is saved.
pub fn camera_file_path(folder: &Path, name: &str) -> PathBuf {
    folder.join(format!("{name}_camera.json"))
}
