//! What a planned measurement gives beyond the markers' 3-D trajectories, and the plan
//! turned into the session that measures it: a rigid body's 6-DOF (a stereo pair or
//! more cameras, a grid or keypoints) or a moving platform (two stereo pairs, the
//! first the REF pair watching stationary reference points, the second the ROI pair
//! watching the structure) or a single marker seen by a stereo camera (the binocular
//! method), with the cameras synchronised by their sound if asked.
//! The workbench's new-measurement flow calls [`MeasurementPlan::apply`]; every check
//! names its step and camera.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::audio_sync::{AudioSync, CameraSound};
use super::measurement::{MeasurementPlan, PlannedTarget, RecordingInfo, Step, StepError};
use super::platform_session::{PairInput, PlatformInput, read_pair};
use super::resection_session::ResectionInput;
use super::rigid_session::RigidSettings;
use super::session::{Session, SessionInput};
use crate::dynamics::rigid::RigidReference;
use crate::rig::Rig;

/// What the measurement gives.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Workflow {
    /// The markers' 3-D trajectories, their spectra and shapes.
    #[default]
    Trajectories,
    /// The 6-DOF motion of a rigid body carrying the markers.
    RigidBody {
        /// The markers on the body (three or more); empty: every marker.
        #[serde(default)]
        markers: Vec<usize>,
        /// The pose the motion is measured from.
        #[serde(default)]
        reference: RigidReference,
        /// With one camera: `targets.csv`, the targets' positions on the body (picked
        /// as keypoints in its order), for a resection per frame.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        targets: Option<PathBuf>,
    },
    /// A moving platform with two stereo pairs: cameras 1–2 the REF pair (stationary
    /// reference points picked as keypoints), cameras 3–4 the ROI pair (the structure's
    /// points), each pair calibrated by its stereo file.
    MovingPlatform {
        /// `pair.json`: the ROI → REF transform (`oscilens platform --target …`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pair: Option<PathBuf>,
    },
    /// One marker seen by a stereo camera (the binocular method): one recording whose
    /// frames hold both views, or the left and right recordings; the camera's stereo
    /// file; the marker picked in each view's first frame.
    SingleTarget {
        /// With one recording: how its frames hold the two views.
        #[serde(default)]
        layout: crate::frames::split::StereoLayout,
        /// How the marker is followed in each view (preprocessing, magnification).
        #[serde(default)]
        settings: super::binocular::TargetSettings,
    },
}

fn at(step: Step, what: String) -> StepError {
    StepError { step, what }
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

/// The sound of a camera's recording: the video itself when it is an MP4/MOV, else a
/// WAV file of the same name beside it (`cam2.avi` → `cam2.wav`, folder `cam2/` →
/// `cam2.wav`).
pub fn sound_of(recording: &Path) -> Option<PathBuf> {
    let ext = recording
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if matches!(ext.as_deref(), Some("mp4" | "mov" | "m4v")) && recording.is_file() {
        return Some(recording.to_path_buf());
    }
    let wav = if recording.is_dir() {
        recording.with_file_name(format!("{}.wav", recording.file_name()?.to_string_lossy()))
    } else {
        recording.with_extension("wav")
    };
    wav.is_file().then_some(wav)
}

impl MeasurementPlan {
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
            super::files::ensure_dir(folder)
                .and_then(|()| rig.write(&path).map_err(Into::into))
                .map_err(|e| at(Step::Calibration, super::error_chain(&e)))?;
            Ok(path)
        };
        let rigid = self.rigid_settings()?;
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
        Ok(rig)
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
        read_pair(pair_path).map_err(|e| at(Step::Calibration, super::error_chain(&e)))?;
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::measurement::tests::frames_info;

    fn plan(cameras: usize, workflow: Workflow) -> MeasurementPlan {
        MeasurementPlan {
            workflow,
            ..crate::pipeline::measurement::tests::plan(cameras, MeasurementPlan::default().target)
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
