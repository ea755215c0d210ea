//! The job dispatch: every long step of every tab starts here on the worker thread
//! (processing, point tracking, dynamics, calibrations) and its result comes back here.

use egui::Context;
use oscilens_core::pipeline::PipelineError;
use oscilens_core::pipeline::session::SessionInput;
use oscilens_core::pipeline::session::points::track_session_points;
use oscilens_core::pipeline::session::run::{Processed, process};
use oscilens_core::progress::Progress;

use super::scene::Scene;
use super::worker::{JobOutput, Worker};
use super::{OscilensApp, Tab};

impl OscilensApp {
    /// Runs the current session on the worker.
    pub fn start_processing(&mut self, ctx: &Context, title: &str) {
        let session = self.session.clone();
        self.start_job(ctx, title, move |progress| {
            process(&session, None, progress).map(|p| JobOutput::Processed(Box::new(p)))
        });
    }

    /// Tracks the session's picked keypoints on the worker.
    pub fn start_point_tracking(&mut self, ctx: &Context) {
        let session = self.session.clone();
        self.start_job(ctx, "Track keypoints", move |progress| {
            track_session_points(&session, None, progress).map(JobOutput::Points)
        });
    }

    /// Starts the Recordings tab's sync check on the worker, when it asked for one.
    pub(super) fn start_recordings_sync(&mut self, ctx: &Context) {
        let Some(request) = self.recordings.take_sync_request() else {
            return;
        };
        let started = self.start_job(ctx, "sync check of two recordings", move |progress| {
            let answer = oscilens_core::pipeline::recordings::sync_events(
                &request.a,
                &request.b,
                request.options,
                progress,
            )
            .map_err(|e| e.to_string());
            Ok(JobOutput::RecordingsSync(Box::new(answer)))
        });
        self.recordings.set_sync_running(started);
    }

    /// Starts `job` on the worker; false (and said in the log) when one already runs.
    pub(super) fn start_job(
        &mut self,
        ctx: &Context,
        title: &str,
        job: impl FnOnce(&dyn Progress) -> Result<JobOutput, PipelineError> + Send + 'static,
    ) -> bool {
        if self.busy() {
            self.log(true, "a job is already running: cancel it first");
            return false;
        }
        let repaint = ctx.clone();
        self.log(false, format!("started: {title}"));
        self.worker = Some(Worker::start(title, job, move || repaint.request_repaint()));
        true
    }

    /// Asks the running job to stop.
    pub fn cancel(&mut self) {
        if let Some(w) = &self.worker {
            w.cancel();
            self.log(false, "cancel requested");
        }
    }

    pub(super) fn finish_job(&mut self, ctx: &Context, result: Result<JobOutput, String>) {
        match result {
            Ok(JobOutput::RecordingsSync(answer)) => self.recordings.take_sync(*answer),
            Ok(JobOutput::Sync(answer)) => {
                match &answer {
                    Ok(lags) => self.log(
                        false,
                        format!("sync check: {} cameras' lags found", lags.len()),
                    ),
                    Err(e) => self.log(true, format!("sync check: {e}")),
                }
                if let Some(flow) = &mut self.measurement {
                    flow.take_sync(answer, &mut self.session);
                }
            }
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
                    // The pipeline's chain names the dynamics already, mostly.
                    Err(e) if e.starts_with("dynamics") => self.log(true, e.clone()),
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
                self.recordings.set_sync_running(false);
                if let Some(flow) = &mut self.measurement {
                    flow.sync_running = false;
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

    /// The log lines of a rigid body, a platform and an audio sync.
    pub(super) fn log_motion(&mut self, processed: &Processed) {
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

    pub(super) fn log_dynamics(
        &mut self,
        outcome: &oscilens_core::pipeline::dynamics::DynamicsOutcome,
    ) {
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
    pub(super) fn refresh_shape_scene(&mut self) {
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
}
