//! The binocular method as a session: one marker in the two views of a stereo camera
//! (two recordings, or the views of one side-by-side recording), clicked in each
//! view's first frame, followed and triangulated by [`super::binocular`]; the
//! marker's 3-D history (the left camera's frame, mm) is the session's trajectories,
//! for the views and the results layer. The new-measurement flow's plan becomes such
//! a session here ([`MeasurementPlan::single_target`]).

use std::path::{Path, PathBuf};

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::PipelineError;
use super::binocular::{TargetMeasurement, TargetSettings, measure_target};
use super::measurement::{CalibrationSource, MeasurementPlan, RecordingInfo, Step, StepError};
use super::session::{Session, SessionInput};
use crate::frames::split::StereoLayout;
use crate::rig::Rig;

/// One view: its recording and the marker's pixel in its first frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetView {
    /// The recording (`stereo.avi#left` for one view of a side-by-side file).
    pub recording: PathBuf,
    /// The marker clicked in the first frame (px).
    pub at_px: [f64; 2],
}

/// A single target seen by a stereo camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetInput {
    /// The stereo file of the camera.
    pub stereo: PathBuf,
    /// The left view.
    pub left: TargetView,
    /// The right view.
    pub right: TargetView,
    /// Frame rate where the recordings carry none (frames/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<f64>,
    /// How the target is followed.
    #[serde(default)]
    pub settings: TargetSettings,
}

/// Runs the session's measurement; writes `trajectories.csv`, `covariance.csv` and
/// the triangulation's `summary.json` to `results` when given.
pub fn run_target(
    input: &TargetInput,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<(TargetMeasurement, super::Reconstruction), PipelineError> {
    let at = |v: &TargetView| Vector2::new(v.at_px[0], v.at_px[1]);
    let m = measure_target(
        (&input.left.recording, at(&input.left)),
        (&input.right.recording, at(&input.right)),
        &input.stereo,
        input.fps,
        &input.settings,
        progress,
    )?;
    if let Some(dir) = results {
        super::files::ensure_dir(dir)?;
        super::triangulate::write_triangulation(&m.triangulation, dir)?;
    }
    let reconstruction = m.triangulation.as_reconstruction(&m.rig)?;
    Ok((m, reconstruction))
}

fn at(step: Step, what: String) -> StepError {
    StepError { step, what }
}

impl MeasurementPlan {
    /// The single-target workflow: the plan's one recording (its two views by
    /// `layout`) or two recordings (left, right) and the stereo file, checked against
    /// the recordings' summaries (`infos`); sets the session's input, keeping the
    /// picks already made in a view of the same recording. The rig returned is the
    /// stereo camera's (the left camera's frame the world).
    pub fn single_target(
        &self,
        infos: &[RecordingInfo],
        layout: StereoLayout,
        settings: &TargetSettings,
        session: &mut Session,
    ) -> Result<Rig, StepError> {
        if !(1..=2).contains(&self.cameras.len()) || infos.len() != self.cameras.len() {
            return Err(at(
                Step::Recordings,
                format!(
                    "a single target is seen by one stereo camera: one recording holding both views, or its left and right recordings — not {} recordings",
                    self.cameras.len()
                ),
            ));
        }
        if let Some(c) = self.cameras.iter().find(|c| c.recording.is_none()) {
            return Err(at(Step::Recordings, format!("{}: no recording", c.name)));
        }
        if infos.iter().any(RecordingInfo::is_events) {
            return Err(at(
                Step::Recordings,
                "a single target is tracked in frames: make frames from the events in the Recordings tab".into(),
            ));
        }
        let recording = |k: usize| self.cameras[k].recording.clone().unwrap_or_default();
        let (views, sizes): ([PathBuf; 2], [Option<(usize, usize)>; 2]) = match infos {
            [one] => (
                layout.views_of(&recording(0)),
                [one.size().map(|s| layout.view_size(s)); 2],
            ),
            [left, right] => {
                if let (RecordingInfo::Frames(l), RecordingInfo::Frames(r)) = (left, right)
                    && l.frames != r.frames
                {
                    return Err(at(
                        Step::Recordings,
                        format!(
                            "{} has {} frames and {} {}: the two views of one camera have as many",
                            self.cameras[0].name, l.frames, self.cameras[1].name, r.frames
                        ),
                    ));
                }
                ([recording(0), recording(1)], [left.size(), right.size()])
            }
            _ => unreachable!("one or two recordings, checked above"),
        };
        let fps = self.frame_rate(infos)?;
        let stereo = self
            .cameras
            .iter()
            .map(|c| match &c.calibration {
                Some(CalibrationSource::Stereo { path, .. }) => Ok(path.clone()),
                _ => Err(at(
                    Step::Calibration,
                    format!(
                        "{}: a stereo camera's target is triangulated with the camera's stereo file (left and right): pick it",
                        c.name
                    ),
                )),
            })
            .collect::<Result<Vec<_>, _>>()?;
        if stereo.iter().any(|p| *p != stereo[0]) {
            return Err(at(
                Step::Calibration,
                format!(
                    "the two views name two stereo files ({} and {}): one stereo camera has one",
                    stereo[0].display(),
                    stereo[1].display()
                ),
            ));
        }
        let rig = super::binocular::stereo_rig(&stereo[0], fps)
            .map_err(|e| at(Step::Calibration, super::error_chain(&e)))?;
        for ((rc, size), view) in rig.cameras.iter().zip(sizes).zip(&views) {
            if let Some((w, h)) = size
                && (w, h) != (rc.width as usize, rc.height as usize)
            {
                return Err(at(
                    Step::Calibration,
                    format!(
                        "the stereo file's {} camera is for {}×{} px images, the view {} is {w}×{h} px{}",
                        rc.name,
                        rc.width,
                        rc.height,
                        view.display(),
                        if infos.len() == 1 {
                            " (is the layout side by side or top and bottom?)"
                        } else {
                            ""
                        }
                    ),
                ));
            }
        }
        let previous = match &session.input {
            SessionInput::Target(t) => Some(t.clone()),
            _ => None,
        };
        let view = |k: usize, recording: &PathBuf| {
            let old = previous
                .as_ref()
                .map(|t| if k == 0 { &t.left } else { &t.right })
                .filter(|v| v.recording == *recording);
            TargetView {
                recording: recording.clone(),
                at_px: old.map_or([0.0; 2], |v| v.at_px),
            }
        };
        session.input = SessionInput::Target(TargetInput {
            stereo: stereo[0].clone(),
            left: view(0, &views[0]),
            right: view(1, &views[1]),
            fps: self.fps.filter(|_| {
                infos
                    .iter()
                    .all(|i| matches!(i, RecordingInfo::Frames(v) if v.fps.is_none()))
            }),
            settings: settings.clone(),
        });
        Ok(rig)
    }
}

impl TargetView {
    /// Whether the marker is picked (a pixel other than the origin).
    pub fn is_picked(&self) -> bool {
        self.at_px != [0.0; 2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::VideoInfo;
    use crate::pipeline::measurement::PlannedCamera;
    use crate::pipeline::rig_files::Side;
    use crate::pipeline::workflow::Workflow;

    fn frames(width: usize, height: usize, count: usize) -> RecordingInfo {
        RecordingInfo::Frames(VideoInfo {
            frames: count,
            width,
            height,
            bit_depth: 8,
            fps: Some(60.0),
            duration_s: Some(count as f64 / 60.0),
            colour: None,
        })
    }

    fn camera(name: &str, recording: &str, stereo: &Path, side: Side) -> PlannedCamera {
        PlannedCamera {
            name: name.into(),
            recording: Some(PathBuf::from(recording)),
            calibration: Some(CalibrationSource::Stereo {
                path: stereo.to_path_buf(),
                side,
            }),
        }
    }

    #[test]
    fn a_plan_of_one_side_by_side_recording_or_two_becomes_a_target_session() {
        let dir = std::env::temp_dir().join(format!("oscilens-target-plan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let stereo = dir.join("stereo.json");
        let rig = crate::pipeline::scenes::binocular::stereo_rig();
        crate::pipeline::scenes::write_known_stereo(&rig, &stereo, "test").unwrap();
        let (w, h) = (
            rig.cameras[0].width as usize,
            rig.cameras[0].height as usize,
        );
        let settings = TargetSettings::default();
        let workflow = Workflow::SingleTarget {
            layout: StereoLayout::SideBySide,
            settings: settings.clone(),
        };
        let mut plan = MeasurementPlan {
            cameras: vec![camera("cam1", "stereo.avi", &stereo, Side::Left)],
            workflow: workflow.clone(),
            ..MeasurementPlan::default()
        };
        let mut session = Session::default();
        // One 2560 × 720 recording: its two views, the stereo file's rig.
        let made = plan
            .single_target(
                &[frames(2 * w, h, 60)],
                StereoLayout::SideBySide,
                &settings,
                &mut session,
            )
            .unwrap();
        assert_eq!(made.cameras.len(), 2);
        let SessionInput::Target(input) = &session.input else {
            panic!("{:?}", session.input);
        };
        assert_eq!(input.left.recording, PathBuf::from("stereo.avi#left"));
        assert_eq!(input.right.recording, PathBuf::from("stereo.avi#right"));
        assert_eq!(input.stereo, stereo);
        assert_eq!(session.input.cameras_without_clicks(), ["left", "right"]);
        // The picks are kept when the plan is checked again.
        if let SessionInput::Target(t) = &mut session.input {
            t.left.at_px = [640.5, 360.2];
        }
        plan.single_target(
            &[frames(2 * w, h, 60)],
            StereoLayout::SideBySide,
            &settings,
            &mut session,
        )
        .unwrap();
        assert_eq!(session.input.cameras_without_clicks(), ["right"]);
        // Top and bottom: the views are 2560 × 360, not the stereo file's size.
        let e = plan
            .single_target(
                &[frames(2 * w, h, 60)],
                StereoLayout::TopBottom,
                &settings,
                &mut session,
            )
            .unwrap_err();
        assert_eq!(e.step, Step::Calibration);
        assert!(e.what.contains("top and bottom"), "{}", e.what);
        // Two recordings of one camera: as many frames, one stereo file.
        plan.cameras = vec![
            camera("left", "l.avi", &stereo, Side::Left),
            camera("right", "r.avi", &stereo, Side::Right),
        ];
        let e = plan
            .single_target(
                &[frames(w, h, 60), frames(w, h, 59)],
                StereoLayout::SideBySide,
                &settings,
                &mut session,
            )
            .unwrap_err();
        assert!(e.what.contains("59"), "{}", e.what);
        plan.single_target(
            &[frames(w, h, 60), frames(w, h, 60)],
            StereoLayout::SideBySide,
            &settings,
            &mut session,
        )
        .unwrap();
        let SessionInput::Target(input) = &session.input else {
            panic!("{:?}", session.input);
        };
        assert_eq!(input.right.recording, PathBuf::from("r.avi"));
        // A camera file instead of the stereo file; three recordings.
        plan.cameras[1].calibration = Some(CalibrationSource::Camera {
            path: stereo.clone(),
        });
        let e = plan
            .single_target(
                &[frames(w, h, 60), frames(w, h, 60)],
                StereoLayout::SideBySide,
                &settings,
                &mut session,
            )
            .unwrap_err();
        assert_eq!(
            (e.step, e.what.contains("stereo file")),
            (Step::Calibration, true),
            "{}",
            e.what
        );
        plan.cameras
            .push(camera("third", "t.avi", &stereo, Side::Left));
        let e = plan
            .single_target(
                &vec![frames(w, h, 60); 3],
                StereoLayout::SideBySide,
                &settings,
                &mut session,
            )
            .unwrap_err();
        assert_eq!(e.step, Step::Recordings);
        // Through the flow's entry: the workflow's own layout and settings.
        plan.cameras = vec![camera("cam1", "stereo.avi", &stereo, Side::Left)];
        plan.apply(&[frames(2 * w, h, 60)], &dir, &mut session)
            .unwrap();
        assert!(matches!(session.input, SessionInput::Target(_)));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
