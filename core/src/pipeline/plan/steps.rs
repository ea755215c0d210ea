//! What each step of the new-measurement flow checks, and the session the plan
//! becomes: a grid or keypoints measurement, a rigid body's 6-DOF, a moving platform
//! or a single target seen by a stereo camera. Every check names its step and camera.

use std::path::{Path, PathBuf};

use super::problems::{mixed_kinds, no_intrinsics, size_mismatch};
use super::{
    CalibrationSource, MAX_CAMERAS, MeasurementPlan, PlannedCamera, PlannedTarget, RecordingInfo,
    Step, StepError, Workflow, at, sound_of,
};
use crate::frames::split::StereoLayout;
use crate::pipeline::audio_sync::{AudioSync, CameraSound};
use crate::pipeline::binocular::TargetSettings;
use crate::pipeline::rig_files::{CameraSource, Target, build_rig};
use crate::pipeline::session::platform::read_pair;
use crate::pipeline::session::rigid::RigidSettings;
use crate::pipeline::session::{
    CameraEventsInput, CameraFramesInput, PairInput, PlatformInput, ResectionInput, Session,
    SessionInput, TargetInput, TargetView,
};
use crate::rig::Rig;

impl MeasurementPlan {
    /// Whether the plan is a rigid body resected from one camera (no triangulation:
    /// keypoints from one camera, whose pose is optional).
    pub(super) fn resects(&self) -> bool {
        self.cameras.len() == 1
            && matches!(
                self.workflow,
                crate::pipeline::plan::Workflow::RigidBody {
                    targets: Some(_),
                    ..
                }
            )
    }

    /// The frame rate of the measurement: the recordings' own (frames/s), or the plan's
    /// where they hold none; event cameras have none.
    pub(super) fn frame_rate(&self, infos: &[RecordingInfo]) -> Result<f64, StepError> {
        let own: Vec<f64> = infos
            .iter()
            .filter_map(|i| match i {
                RecordingInfo::Frames(v) => v.fps,
                RecordingInfo::Events(_) => None,
            })
            .collect();
        if let Some(&first) = own.first() {
            if let Some(other) = own.iter().find(|f| (*f / first - 1.0).abs() > 1e-6) {
                return Err(at(
                    Step::Recordings,
                    format!(
                        "the recordings are at {first} and {other} frames/s: synchronised cameras share a rate"
                    ),
                ));
            }
            return Ok(first);
        }
        match self.fps {
            Some(f) if f > 0.0 && f.is_finite() => Ok(f),
            _ if infos.iter().all(RecordingInfo::is_events) => Ok(1000.0),
            _ => Err(at(
                Step::Recordings,
                "the recordings hold no frame rate: enter it".into(),
            )),
        }
    }

    /// Checks steps 1–3 against the recordings' summaries (`infos`, one per camera in
    /// order) and builds the rig.
    pub fn rig(&self, infos: &[RecordingInfo]) -> Result<Rig, StepError> {
        let n = self.cameras.len();
        if n == 0 || n > MAX_CAMERAS {
            return Err(at(
                Step::Recordings,
                format!("1 to {MAX_CAMERAS} cameras, not {n}"),
            ));
        }
        if let Some(e) = self.duplicate_name() {
            return Err(e);
        }
        if let Some(c) = self.cameras.iter().find(|c| c.recording.is_none()) {
            return Err(at(Step::Recordings, format!("{}: no recording", c.name)));
        }
        if infos.len() != n {
            return Err(at(
                Step::Recordings,
                "the recordings are still being read".into(),
            ));
        }
        let events = infos.iter().filter(|i| i.is_events()).count();
        if let Some(e) = mixed_kinds(infos.iter()) {
            return Err(e);
        }
        let fps = self.frame_rate(infos)?;
        let mut sources = Vec::new();
        for c in &self.cameras {
            let (file, side) = match &c.calibration {
                None => return Err(no_intrinsics(&c.name)),
                Some(CalibrationSource::Camera { path }) => (path.clone(), None),
                Some(CalibrationSource::Stereo { path, side }) => (path.clone(), Some(*side)),
            };
            sources.push(CameraSource {
                name: c.name.clone(),
                file,
                side,
            });
        }
        if let Some(e) = self.target_problem(events > 0) {
            return Err(e);
        }
        let target = match self.target {
            PlannedTarget::Grid {
                rows,
                cols,
                spacing_mm,
                spacing_y_mm,
                marker_mm,
                dark_markers,
            } => Target::Grid {
                rows,
                cols,
                spacing_mm: (spacing_mm, spacing_y_mm),
                marker_mm,
                dark_markers,
            },
            PlannedTarget::Keypoints => Target::Keypoints,
        };
        let mut rig = build_rig(&sources, target, fps)
            .map_err(|e| at(Step::Calibration, crate::pipeline::error_chain(&e)))?;
        rig.grid.beam = self.beam_span();
        for (info, rc) in infos.iter().zip(&rig.cameras) {
            if let Some(e) = size_mismatch(rc, info) {
                return Err(e);
            }
        }
        if let PlannedTarget::Keypoints = self.target
            && !self.resects()
            && let Some(rc) = rig.cameras.iter().find(|c| c.pose.is_none())
        {
            return Err(at(
                Step::Calibration,
                format!(
                    "{}: keypoints need every camera's pose: give the pair's stereo file (left and right)",
                    rc.name
                ),
            ));
        }
        Ok(rig)
    }

    /// The session input of the plan with the rig at `rig_path`, keeping the clicks
    /// (and lags) of `previous` for the cameras it had.
    pub fn input(
        &self,
        rig_path: &Path,
        infos: &[RecordingInfo],
        previous: &SessionInput,
    ) -> SessionInput {
        let old_frames = |name: &str| match previous {
            SessionInput::Frames { cameras, .. } | SessionInput::Keypoints { cameras, .. } => {
                cameras.iter().find(|c| c.camera == name).cloned()
            }
            _ => None,
        };
        let old_events = |name: &str| match previous {
            SessionInput::Events { cameras, .. } => {
                cameras.iter().find(|c| c.camera == name).cloned()
            }
            _ => None,
        };
        let recording = |c: &PlannedCamera| c.recording.clone().unwrap_or_default();
        let rig = rig_path.to_path_buf();
        if infos.iter().any(RecordingInfo::is_events) {
            let cameras = self
                .cameras
                .iter()
                .map(|c| {
                    let old = old_events(&c.name).filter(|o| o.recording == recording(c));
                    CameraEventsInput {
                        camera: c.name.clone(),
                        recording: recording(c),
                        corners_px: old.as_ref().map_or([[0.0; 2]; 4], |o| o.corners_px),
                        lag_us: old.map_or(0.0, |o| o.lag_us),
                    }
                })
                .collect();
            return SessionInput::Events {
                rig,
                cameras,
                tracker: self.tracker,
            };
        }
        let cameras = self
            .cameras
            .iter()
            .map(|c| {
                let old = old_frames(&c.name).filter(|o| o.frames == recording(c));
                CameraFramesInput {
                    camera: c.name.clone(),
                    frames: recording(c),
                    corners_px: old.as_ref().map_or([[0.0; 2]; 4], |o| o.corners_px),
                    points_px: old.map(|o| o.points_px).unwrap_or_default(),
                }
            })
            .collect();
        match self.target {
            PlannedTarget::Keypoints => SessionInput::Keypoints { rig, cameras },
            PlannedTarget::Grid { .. } => SessionInput::Frames { rig, cameras },
        }
    }

    /// Checks the plan for its workflow against the recordings' summaries (`infos`, one
    /// per camera), writes the rig files into `folder` and sets the session's input,
    /// rigid body and audio sync (keeping the clicks already made). The rig returned is
    /// the measurement's (a platform's ROI pair's).
    pub fn apply(
        &self,
        infos: &[RecordingInfo],
        folder: &Path,
        session: &mut Session,
    ) -> Result<Rig, StepError> {
        let write = |rig: &Rig, name: &str| -> Result<PathBuf, StepError> {
            let path = folder.join(name);
            crate::pipeline::files::ensure_dir(folder)
                .and_then(|()| rig.write(&path).map_err(Into::into))
                .map_err(|e| at(Step::Calibration, crate::pipeline::error_chain(&e)))?;
            Ok(path)
        };
        let rigid = self.rigid_settings()?;
        let was_events = matches!(session.input, SessionInput::Events { .. });
        session.settings.audio = self.audio(infos)?;
        let rig = match &self.workflow {
            Workflow::RigidBody {
                targets: Some(targets),
                ..
            } if self.cameras.len() == 1 => {
                let rig = self.rig(infos)?;
                let path = write(&rig, "rig.json")?;
                let SessionInput::Keypoints { cameras, .. } =
                    self.input(&path, infos, &previous_keypoints(&session.input, &path))
                else {
                    unreachable!("a keypoints plan gives a keypoints input");
                };
                session.input = SessionInput::Resection(ResectionInput {
                    rig: path,
                    camera: cameras.into_iter().next().expect("one camera"),
                    targets: targets.clone(),
                });
                rig
            }
            Workflow::Trajectories | Workflow::RigidBody { .. } => {
                let rig = self.rig(infos)?;
                let path = write(&rig, "rig.json")?;
                session.input = self.input(&path, infos, &session.input);
                rig
            }
            Workflow::MovingPlatform { pair } => {
                self.platform((infos, folder), pair.as_deref(), &write, session)?
            }
            Workflow::SingleTarget { layout, settings } => {
                self.single_target(infos, *layout, settings, session)?
            }
        };
        session.rigid = rigid;
        if !was_events && matches!(session.input, SessionInput::Events { .. }) {
            // No rest frame for event cameras: each marker's mean is its reference.
            session.settings.reference = crate::pipeline::Reference::Mean.to_string();
        }
        Ok(rig)
    }

    /// Checks the corner clicks of a grid measurement against `rig` (a homography from
    /// each camera's four clicks); the first camera whose clicks are missing or do not
    /// fit, named.
    pub fn check_clicks(rig: &Rig, input: &SessionInput) -> Result<(), StepError> {
        let corners: Vec<(&str, [[f64; 2]; 4])> = match input {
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
        for (name, px) in corners {
            let px = px.map(|[u, v]| nalgebra::Vector2::new(u, v));
            if px.iter().all(|p| p.norm() == 0.0) {
                return Err(at(
                    Step::Target,
                    format!("{name}: the four corners are not clicked yet"),
                ));
            }
            if let Err(e) = crate::track::grid::GridTracker::new(&rig.grid, px, Default::default())
            {
                let [a, b, c, d] = crate::track::grid::corner_markers(&rig.grid);
                return Err(at(
                    Step::Target,
                    format!(
                        "{name}: the clicks do not fit the {}×{} grid ({e}); click markers {a}, {b}, {c}, {d} in that order",
                        rig.grid.rows, rig.grid.cols,
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The rigid body of the plan, checked against its cameras and target.
    fn rigid_settings(&self) -> Result<Option<RigidSettings>, StepError> {
        let Workflow::RigidBody {
            markers,
            reference,
            targets,
        } = &self.workflow
        else {
            return Ok(None);
        };
        if let [only] = &self.cameras[..] {
            if targets.is_none() {
                return Err(at(
                    Step::Target,
                    format!(
                        "a rigid body seen by one camera ({}) is resected against its targets' known positions: give targets.csv (marker,x_mm,y_mm,z_mm; six or more, not all in one plane) and pick them in its order",
                        only.name
                    ),
                ));
            }
            if self.target != PlannedTarget::Keypoints {
                return Err(at(
                    Step::Target,
                    "with one camera the body's targets are picked as keypoints, in the order of targets.csv".into(),
                ));
            }
        }
        let mut distinct = markers.clone();
        distinct.sort_unstable();
        distinct.dedup();
        if !markers.is_empty() && (distinct.len() < 3 || distinct.len() != markers.len()) {
            return Err(at(
                Step::Target,
                format!("the body's markers {markers:?}: three or more, each once"),
            ));
        }
        if let PlannedTarget::Grid { rows, cols, .. } = self.target
            && let Some(j) = markers.iter().find(|&&j| j >= rows * cols)
        {
            return Err(at(
                Step::Target,
                format!(
                    "the body's marker {j} is not on the {rows} × {cols} grid (markers 0 to {})",
                    rows * cols - 1
                ),
            ));
        }
        Ok(Some(RigidSettings {
            markers: markers.clone(),
            reference: *reference,
            ..RigidSettings::default()
        }))
    }

    /// The audio sync of the plan's cameras, when asked.
    fn audio(&self, infos: &[RecordingInfo]) -> Result<Option<AudioSync>, StepError> {
        if !self.audio_sync {
            return Ok(None);
        }
        if infos.iter().any(RecordingInfo::is_events) {
            return Err(at(
                Step::Recordings,
                "audio sync is for frame cameras; event cameras are synchronised by their events (the sync check)".into(),
            ));
        }
        let mut cameras = Vec::new();
        for c in &self.cameras {
            let recording = c.recording.clone().unwrap_or_default();
            let file = sound_of(&recording).ok_or_else(|| {
                at(
                    Step::Recordings,
                    format!(
                        "{}: no sound: audio sync takes each camera's video with its sound (MP4/MOV) or a WAV file beside it ({})",
                        c.name,
                        recording.with_extension("wav").display()
                    ),
                )
            })?;
            cameras.push(CameraSound {
                camera: c.name.clone(),
                file,
            });
        }
        Ok(Some(AudioSync {
            cameras,
            seconds: 5.0,
            max_offset_ms: 500.0,
        }))
    }

    /// A platform's two pairs: their rigs written, the session's platform input.
    fn platform(
        &self,
        (infos, folder): (&[RecordingInfo], &Path),
        pair: Option<&Path>,
        write: &dyn Fn(&Rig, &str) -> Result<PathBuf, StepError>,
        session: &mut Session,
    ) -> Result<Rig, StepError> {
        let folder_of = |file: &str| folder.join(file);
        if self.cameras.len() != 4 || infos.len() != 4 {
            return Err(at(
                Step::Recordings,
                format!(
                    "a moving platform takes four cameras — 1 and 2 the pair that sees the reference points, 3 and 4 the pair that sees the structure — not {}",
                    self.cameras.len()
                ),
            ));
        }
        if self.target != PlannedTarget::Keypoints {
            return Err(at(
                Step::Target,
                "a moving platform's points are picked as keypoints (the reference points in cameras 1–2, the structure's in 3–4)".into(),
            ));
        }
        // The clicks already made, whatever the session was.
        let previous = previous_keypoints(&session.input, folder);
        let mut pairs = Vec::new();
        for (range, file) in [(0..2, "ref_rig.json"), (2..4, "roi_rig.json")] {
            let half = MeasurementPlan {
                cameras: self.cameras[range.clone()].to_vec(),
                workflow: Workflow::Trajectories,
                audio_sync: false,
                ..self.clone()
            };
            let rig = half.rig(&infos[range.clone()])?;
            let path = folder_of(file);
            let SessionInput::Keypoints { cameras, .. } =
                half.input(&path, &infos[range], &previous)
            else {
                unreachable!("a keypoints plan gives a keypoints input");
            };
            pairs.push((rig, PairInput { rig: path, cameras }));
        }
        // After both pairs' recordings and stereo files hold.
        let pair_path = pair.ok_or_else(|| {
            at(
                Step::Calibration,
                "the ROI-to-REF transform: pick the pair.json of the pairs' calibration (`oscilens platform --target …`)".into(),
            )
        })?;
        read_pair(pair_path)
            .map_err(|e| at(Step::Calibration, crate::pipeline::error_chain(&e)))?;
        for ((rig, _), file) in pairs.iter().zip(["ref_rig.json", "roi_rig.json"]) {
            write(rig, file)?;
        }
        let (roi_rig, roi) = pairs.pop().expect("two pairs");
        let (_, reference) = pairs.pop().expect("two pairs");
        let groups = match &session.input {
            SessionInput::Platform(p) => p.groups.clone(),
            _ => None,
        };
        session.input = SessionInput::Platform(PlatformInput {
            reference,
            roi,
            pair: pair_path.to_path_buf(),
            groups,
        });
        Ok(roi_rig)
    }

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
        let rig = crate::pipeline::binocular::stereo_rig(&stereo[0], fps)
            .map_err(|e| at(Step::Calibration, crate::pipeline::error_chain(&e)))?;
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

/// `input` as a keypoints input (its cameras' clicks), for the plan's `input` to keep.
fn previous_keypoints(input: &SessionInput, rig: &Path) -> SessionInput {
    let cameras = match input {
        SessionInput::Resection(r) => vec![r.camera.clone()],
        SessionInput::Platform(p) => [p.reference.cameras.clone(), p.roi.cameras.clone()].concat(),
        SessionInput::Frames { cameras, .. } | SessionInput::Keypoints { cameras, .. } => {
            cameras.clone()
        }
        _ => Vec::new(),
    };
    SessionInput::Keypoints {
        rig: rig.to_path_buf(),
        cameras,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::rigid::RigidReference;
    use crate::pipeline::plan::tests::frames_info;

    fn plan(cameras: usize, workflow: Workflow) -> MeasurementPlan {
        MeasurementPlan {
            workflow,
            ..crate::pipeline::plan::tests::plan(cameras, MeasurementPlan::default().target)
        }
    }

    #[test]
    fn each_workflow_says_what_its_steps_lack() {
        let infos = |n| vec![frames_info(); n];
        let folder = std::env::temp_dir().join(format!("oscilens-workflow-{}", std::process::id()));
        let mut session = Session::default();
        let rigid = |markers: Vec<usize>| Workflow::RigidBody {
            markers,
            reference: RigidReference::First,
            targets: None,
        };
        let e = plan(1, rigid(Vec::new()))
            .apply(&infos(1), &folder, &mut session)
            .unwrap_err();
        assert_eq!(e.step, Step::Target);
        assert!(
            e.what.contains("give targets.csv") && e.what.contains("cam1"),
            "{e}"
        );
        let e = plan(2, rigid(vec![0, 1]))
            .apply(&infos(2), &folder, &mut session)
            .unwrap_err();
        assert!(e.what.contains("three or more, each once"), "{e}");
        // The default 10 × 3 grid has markers 0 to 29.
        let e = plan(2, rigid(vec![0, 1, 30]))
            .apply(&infos(2), &folder, &mut session)
            .unwrap_err();
        assert!(
            e.what.contains("marker 30 is not on the 10 × 3 grid"),
            "{e}"
        );
        // Past the body's checks, the calibration files are read.
        let e = plan(2, rigid(vec![0, 1, 2]))
            .apply(&infos(2), &folder, &mut session)
            .unwrap_err();
        assert_eq!(e.step, Step::Calibration, "{e}");
        let platform = Workflow::MovingPlatform { pair: None };
        let e = plan(3, platform.clone())
            .apply(&infos(3), &folder, &mut session)
            .unwrap_err();
        assert_eq!(e.step, Step::Recordings);
        assert!(e.what.contains("four cameras"), "{e}");
        let e = plan(4, platform.clone())
            .apply(&infos(4), &folder, &mut session)
            .unwrap_err();
        assert_eq!(e.step, Step::Target);
        assert!(e.what.contains("keypoints"), "{e}");
        let mut sound = plan(2, Workflow::Trajectories);
        sound.audio_sync = true;
        let e = sound.apply(&infos(2), &folder, &mut session).unwrap_err();
        assert_eq!(e.step, Step::Recordings);
        assert!(
            e.what.starts_with("cam1: no sound") && e.what.contains("cam1.wav"),
            "{e}"
        );
        assert!(!folder.exists(), "nothing written before the checks pass");
    }
}
