//! The session: the left panel that shows it, and opening, saving and starting one
//! (a file, the demos, a new measurement), with the view kept in it.

use std::path::{Path, PathBuf};

use egui::Context;
use oscilens_core::pipeline::error_chain;
use oscilens_core::pipeline::session::{Session, SessionInput};

use super::worker::JobOutput;
use super::{MAX_RECENT, OscilensApp, SceneDemo};

impl OscilensApp {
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
                    super::measurement::MeasurementPanel::new(Some(folder))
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

    pub(super) fn remember(&mut self, path: &Path) {
        let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|p| *p != path);
        self.recent.insert(0, path);
        self.recent.truncate(MAX_RECENT);
        if let Some(file) = &self.recent_file
            && let Err(e) = super::recent::save(file, &self.recent)
        {
            self.log(true, format!("recent sessions not remembered: {e}"));
        }
    }

    /// Remembers recent sessions in `file` across runs, starting from its list.
    pub fn remember_recent_in(&mut self, file: PathBuf) {
        match super::recent::load(&file) {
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

    /// Starts the new-measurement flow, writing into `folder` (None: the flow's first
    /// field asks for it).
    pub fn new_measurement(&mut self, folder: Option<PathBuf>) {
        self.new_session();
        self.session.plan = Some(Default::default());
        self.session_path = folder.as_ref().map(|f| f.join("session.json"));
        self.measurement = Some(super::measurement::MeasurementPanel::new(folder));
        self.log(
            false,
            "new measurement: add the cameras and their recordings",
        );
    }

    pub(super) fn store_view(&mut self) {
        let v = &mut self.session.view;
        v.selected_markers = self.selected.clone();
        v.time_s = self.time_s;
        v.magnification = self.view3d.magnification;
        v.yaw_rad = self.view3d.yaw_rad;
        v.pitch_rad = self.view3d.pitch_rad;
        v.distance_mm = self.view3d.distance_mm;
        v.target_mm = self.view3d.target.map(Into::into);
    }

    pub(super) fn restore_view(&mut self) {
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

    pub(super) fn session_panel(&mut self, ui: &mut egui::Ui) {
        if let Some(flow) = &mut self.measurement {
            let busy = self.worker.is_some();
            let command = flow.ui(ui, &mut self.session, busy);
            if let Some(path) = flow.session_path() {
                self.session_path = Some(path);
            }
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
        let step = |done: bool| if done { "done" } else { "pending" };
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
        // One job runs at a time and says its stage: the steps are done or pending,
        // and the stage running is named once.
        for name in steps {
            ui.label(format!("{name}: {}", step(done)));
        }
        if let Some(w) = &self.worker {
            ui.label(format!("running: {} — {}", w.status.title, w.status.stage));
        }
        match self.result.as_ref().map(|p| &p.dynamics) {
            Some(Ok(d)) => ui.label(format!("Dynamics: done, {:.4} Hz", d.result.freq_hz)),
            Some(Err(_)) => ui.colored_label(
                ui.visuals().error_fg_color,
                "Dynamics: failed (see the Log)",
            ),
            None => ui.label(format!("Dynamics: {}", step(false))),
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
}
