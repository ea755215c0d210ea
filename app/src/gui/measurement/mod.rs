//! The new-measurement flow on the session panel: cameras and recordings,
//! calibration, target, clicks, sync, run. Each step shows its state and can be
//! revisited; the plan lives in the session (`Session::plan`), which is written to the
//! measurement folder whenever it changes. The checks are the core's
//! (`pipeline::plan`); this module draws them and their messages.

pub mod calibration;
mod clicks;
pub mod recordings;
mod run;
pub mod sync;
mod target;

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, channel};

use egui::{RichText, Ui};
use oscilens_core::pipeline::plan::Workflow;
use oscilens_core::pipeline::plan::{
    MeasurementPlan, RecordingInfo, RecordingState, Step, StepError,
};
use oscilens_core::pipeline::session::{Session, SessionInput};
use oscilens_core::progress::Silent;
use oscilens_core::rig::Rig;

use super::chooser::{self, Mode, Request};
use super::fields::{browse_button, path_field};

/// The sync check's answer: per camera its lag (µs) and, where the correlation
/// repeats, what the user must know about it; or why it failed.
pub type SyncAnswer = Result<Vec<(f64, Option<String>)>, String>;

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
    /// Where `rig.json`, `session.json` and saved camera files go (None: not chosen yet).
    pub folder: Option<PathBuf>,
    probes: Vec<Probe>,
    /// The rig of the plan once steps 1–3 hold, or the first problem.
    pub checked: Option<Result<Rig, StepError>>,
    /// Every problem of steps 1–3 seen so far.
    pub problems: Vec<StepError>,
    /// Why the clicks cannot be tracked (checked before a run).
    pub clicks_error: Option<String>,
    /// Why the last run or sync failed.
    pub run_error: Option<String>,
    /// The session as last written.
    saved: Option<Session>,
    /// The plan as last checked.
    checked_plan: Option<MeasurementPlan>,
    /// Whether the sync check runs on the worker.
    pub sync_running: bool,
    /// The last sync check's notes, one per camera whose lag is ambiguous.
    pub sync_notes: Vec<String>,
    /// The rigid body's markers as typed (e.g. "0, 1, 2"; empty: every marker).
    rigid_markers: String,
    /// A single target's picks in its two views.
    target_picks: super::target_flow::TargetPicks,
}

impl MeasurementPanel {
    /// A flow writing into `folder` (None: the user chooses it on the first step).
    pub fn new(folder: Option<PathBuf>) -> Self {
        Self {
            folder,
            probes: Vec::new(),
            checked: None,
            problems: Vec::new(),
            clicks_error: None,
            run_error: None,
            saved: None,
            checked_plan: None,
            sync_running: false,
            sync_notes: Vec::new(),
            rigid_markers: String::new(),
            target_picks: Default::default(),
        }
    }

    /// The session file of the measurement, once its folder is known.
    pub fn session_path(&self) -> Option<PathBuf> {
        self.folder.as_ref().map(|f| f.join("session.json"))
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
                        // The path once: most errors name their file already.
                        let chain = oscilens_core::pipeline::error_chain(&e);
                        let path = p.display().to_string();
                        if chain.contains(&path) {
                            chain
                        } else {
                            format!("{path}: {chain}")
                        }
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

    /// Takes the sync check's answer: each event camera's lag into the session, and the
    /// notes of lags that a repeating correlation leaves ambiguous; or why it failed.
    pub fn take_sync(&mut self, answer: SyncAnswer, session: &mut Session) {
        self.sync_running = false;
        match answer {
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

    /// True while a recording is read or the sync check runs.
    pub fn busy(&self) -> bool {
        self.sync_running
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

    /// Checks steps 1–3: every problem seen; when there is none, writes `rig.json`
    /// and sets the session's input (keeping the clicks already made).
    fn check(&mut self, session: &mut Session) {
        let Some(plan) = session.plan.clone() else {
            return;
        };
        let states: Vec<RecordingState> = (0..plan.cameras.len())
            .map(|k| match self.probes.get(k).and_then(|p| p.info.as_ref()) {
                Some(Ok(info)) => RecordingState::Read(info),
                Some(Err(e)) => RecordingState::Failed(e),
                None => RecordingState::Unknown,
            })
            .collect();
        let mut problems = Vec::new();
        if self.folder.is_none() {
            problems.push(StepError {
                step: Step::Recordings,
                what:
                    "choose the measurement's folder (where rig.json and session.json are written)"
                        .into(),
            });
        }
        problems.extend(plan.problems(&states));
        let mut rig = None;
        if problems.is_empty() {
            match (self.infos(&plan), &self.folder) {
                (Some(infos), Some(folder)) => match plan.apply(&infos, folder, session) {
                    Ok(r) => rig = Some(r),
                    Err(e) => problems.push(e),
                },
                _ => problems.push(StepError {
                    step: Step::Recordings,
                    what: "reading the recordings…".into(),
                }),
            }
        }
        self.checked = Some(match (problems.first(), rig) {
            (Some(e), _) => Err(e.clone()),
            (None, Some(rig)) => Ok(rig),
            (None, None) => unreachable!("no problem and no rig"),
        });
        self.problems = problems;
    }

    /// Writes the session file when it changed; the error, if any.
    pub fn autosave(&mut self, session: &Session) -> Option<String> {
        let (Some(folder), Some(path)) = (&self.folder, self.session_path()) else {
            return None;
        };
        if self.saved.as_ref() == Some(session) {
            return None;
        }
        self.saved = Some(session.clone());
        oscilens_core::pipeline::files::ensure_dir(folder)
            .and_then(|()| session.write(&path))
            .err()
            .map(|e| e.to_string())
    }

    /// The measurement's folder: typed or chosen; true when it changed.
    fn folder_ui(&mut self, ui: &mut Ui) -> bool {
        let mut changed = false;
        ui.horizontal(|ui| {
            ui.label("Folder:");
            changed |= path_field(
                ui,
                "measurement folder",
                &mut self.folder,
                ("where rig.json and session.json go", 200.0),
                "measurement folder",
            );
            let browse = browse_button(ui, "Choose the measurement's folder");
            if let Some(dir) = chooser::pick_one(ui.ctx(), browse, "measurement folder", || {
                Request::new(Mode::Folder, "The measurement's folder").start(self.folder.clone())
            }) {
                self.folder = Some(dir);
                changed = true;
            }
        });
        if changed {
            self.saved = None;
        }
        changed
    }

    /// Draws the flow; edits the plan and the session; what to do next.
    pub fn ui(&mut self, ui: &mut Ui, session: &mut Session, busy: bool) -> Option<FlowCommand> {
        if session.plan.is_none() {
            session.plan = Some(MeasurementPlan::default());
        }
        let probed = self.probe(session.plan.as_ref().expect("set above"));
        if self.busy() {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(50));
        }
        ui.heading("New measurement");
        let folder_changed = self.folder_ui(ui);
        let mut command = None;
        let problems = self.problems.clone();
        let error_on = |_: &Option<Result<Rig, StepError>>, step: Step| -> Vec<String> {
            problems
                .iter()
                .filter(|e| e.step == step)
                .map(|e| e.what.clone())
                .collect()
        };
        let checked = self.checked.clone();
        // The first camera's corner clicks, once made.
        let clicks = match &session.input {
            SessionInput::Frames { cameras, .. } => cameras.first().map(|c| c.corners_px),
            SessionInput::Events { cameras, .. } => cameras.first().map(|c| c.corners_px),
            _ => None,
        }
        .filter(|c| c.iter().flatten().any(|v| *v != 0.0));
        egui::ScrollArea::vertical().show(ui, |ui| {
            let plan = session.plan.as_mut().expect("set above");
            step_header(ui, "What is measured", Vec::new());
            target::workflow_ui(ui, plan, &mut self.rigid_markers);
            step_header(
                ui,
                "1. Cameras and recordings",
                error_on(&checked, Step::Recordings),
            );
            self.recordings_ui(ui, plan);
            step_header(ui, "2. Calibration", error_on(&checked, Step::Calibration));
            if let Some(k) = calibration::calibration_ui(ui, plan) {
                command = Some(FlowCommand::UseCalibrationTab(k));
            }
            step_header(ui, "3. Target", error_on(&checked, Step::Target));
            match &mut plan.workflow {
                Workflow::SingleTarget { settings, .. } => {
                    super::target_flow::settings_ui(ui, settings);
                }
                _ => target::target_ui(ui, plan, clicks),
            }
            if self.events() {
                target::event_tracker_ui(ui, plan);
            }
            let ready = matches!(checked, Some(Ok(_)));
            if let Some(c) = self.clicks_step(ui, session, ready) {
                command = Some(c);
            }
            if let Some(c) = self.sync_step(ui, session, ready) {
                command = Some(c);
            }
            if let Some(c) = self.run_step(ui, session, ready, busy) {
                command = Some(c);
            }
        });
        if probed || folder_changed || session.plan != self.checked_plan || self.checked.is_none() {
            self.checked_plan = session.plan.clone();
            self.check(session);
        }
        command
    }
}

/// A step's title and every problem on it, each on its own line.
pub(super) fn step_header(ui: &mut Ui, title: &str, problems: impl IntoIterator<Item = String>) {
    ui.separator();
    ui.label(RichText::new(title).strong());
    for e in problems {
        ui.colored_label(ui.visuals().error_fg_color, e);
    }
}
