//! What the calibration tab, the pair calibration and the new-measurement flow ask
//! the workbench to do.

use std::path::{Path, PathBuf};

use egui::Context;
use oscilens_core::pipeline::error_chain;
use oscilens_core::pipeline::session::SessionInput;

use super::calibration::{CalibrationCommand, CalibrationRun, PairCommand, PairRun};
use super::worker::JobOutput;
use super::{OscilensApp, Tab};

impl OscilensApp {
    /// The rig file of the session, when it names one.
    pub(super) fn rig_path(&self) -> Option<PathBuf> {
        self.session.input.rig().map(Path::to_path_buf)
    }

    /// Names of the cameras of the session's rig (read when asked; empty without one).
    pub(super) fn rig_camera_names(&mut self) -> Vec<String> {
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
    pub(super) fn pair_command(&mut self, ctx: &Context, command: PairCommand) {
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
    pub(super) fn calibration_command(
        &mut self,
        ctx: &Context,
        side: usize,
        command: CalibrationCommand,
    ) {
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

    /// Carries out what the flow asked for.
    pub(super) fn flow_command(&mut self, ctx: &Context, command: super::measurement::FlowCommand) {
        use super::measurement::FlowCommand;
        match command {
            FlowCommand::OpenTracking => self.tab = Tab::Tracking,
            FlowCommand::UseCalibrationTab(k) => self.use_calibration_tab(k),
            FlowCommand::SyncEvents => {
                let recordings = super::measurement::sync::event_recordings(&self.session.input);
                let started = self.start_job(ctx, "sync check", move |progress| {
                    let answer =
                        oscilens_core::pipeline::recordings::sync_cameras(&recordings, progress)
                            .map_err(|e| error_chain(&e));
                    Ok(JobOutput::Sync(answer))
                });
                if let Some(flow) = &mut self.measurement
                    && started
                {
                    flow.run_error = None;
                    flow.sync_running = true;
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
    pub(super) fn use_calibration_tab(&mut self, k: usize) {
        let (Some(flow), Some(plan)) = (&self.measurement, &mut self.session.plan) else {
            return;
        };
        let Some(camera) = plan.cameras.get_mut(k) else {
            return;
        };
        let panel = &self.calibration;
        let saved = match panel.run.as_ref().map(|r| (r, &r.calibration)) {
            _ if flow.folder.is_none() => {
                Err("choose the measurement's folder first: the camera file is saved in it".into())
            }
            Some((run, Ok(cal))) => {
                let folder = flow.folder.as_deref().expect("checked above");
                let path = super::measurement::calibration::camera_file_path(folder, &camera.name);
                oscilens_core::pipeline::files::ensure_dir(folder)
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
}
