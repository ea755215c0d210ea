//! Every problem the flow can already see, all at once and each once: the recordings
//! that are missing or do not open, recordings of different kinds, rates or lengths,
//! cameras without intrinsics or with intrinsics for another image size, a target that
//! cannot be. The checks of [`MeasurementPlan::rig`] are these same functions, which
//! stop at the first.

use super::{
    MAX_CAMERAS, MeasurementPlan, PlannedTarget, RecordingInfo, Step, StepError, Workflow, at,
};
use crate::pipeline::plan::CalibrationSource;
use crate::pipeline::plan::Structure;
use crate::pipeline::rig_files::{CameraSource, read_source};
use crate::rig::{BeamSpan, RigCamera};

/// What the flow knows of one camera's recording.
#[derive(Debug, Clone, Copy)]
pub enum RecordingState<'a> {
    /// Not read yet (or no recording given).
    Unknown,
    /// Its summary.
    Read(&'a RecordingInfo),
    /// Why it does not open.
    Failed(&'a str),
}

impl MeasurementPlan {
    /// Every problem of steps 1–3 that the recordings' states (one per camera, in
    /// order) already show; empty when none is seen (the plan may still fail
    /// [`MeasurementPlan::apply`], which reads and checks everything).
    pub fn problems(&self, recordings: &[RecordingState]) -> Vec<StepError> {
        let mut out = Vec::new();
        let n = self.cameras.len();
        if n == 0 {
            out.push(at(
                Step::Recordings,
                "add the cameras: drop their recordings on the window, or Add camera".into(),
            ));
        } else if n > MAX_CAMERAS {
            out.push(at(
                Step::Recordings,
                format!("1 to {MAX_CAMERAS} cameras, not {n}"),
            ));
        }
        out.extend(self.duplicate_name());
        let state = |k: usize| {
            recordings
                .get(k)
                .copied()
                .unwrap_or(RecordingState::Unknown)
        };
        let mut read = Vec::new();
        for (k, c) in self.cameras.iter().enumerate() {
            match (&c.recording, state(k)) {
                (None, _) => out.push(at(Step::Recordings, format!("{}: no recording", c.name))),
                (Some(_), RecordingState::Failed(e)) => out.push(at(
                    Step::Recordings,
                    format!("{}: the recording does not open: {e}", c.name),
                )),
                (Some(_), RecordingState::Read(info)) => read.push((k, info)),
                (Some(_), RecordingState::Unknown) => {}
            }
        }
        let infos = || read.iter().map(|(_, i)| *i);
        let mixed = mixed_kinds(infos());
        let events = infos().any(RecordingInfo::is_events);
        if let Some(e) = mixed {
            out.push(e);
        } else if read.len() == n && n > 0 {
            let all: Vec<RecordingInfo> = infos().cloned().collect();
            out.extend(self.frame_rate(&all).err());
            if !self.audio_sync {
                out.extend(self.frame_count_problem(&read));
            }
        }
        if !matches!(
            self.workflow,
            Workflow::Trajectories | Workflow::RigidBody { .. }
        ) {
            return out;
        }
        for (k, c) in self.cameras.iter().enumerate() {
            let Some(source) = &c.calibration else {
                out.push(no_intrinsics(&c.name));
                continue;
            };
            let (file, side) = match source {
                CalibrationSource::Camera { path } => (path.clone(), None),
                CalibrationSource::Stereo { path, side } => (path.clone(), Some(*side)),
            };
            let source = CameraSource {
                name: c.name.clone(),
                file,
                side,
            };
            match read_source(&source) {
                Err(e) => out.push(at(
                    Step::Calibration,
                    format!("{}: {}", c.name, crate::pipeline::error_chain(&e)),
                )),
                Ok((camera, _)) => {
                    if let RecordingState::Read(info) = state(k) {
                        out.extend(size_mismatch(&camera, info));
                    }
                }
            }
        }
        out.extend(self.target_problem(events));
        out
    }

    /// Two cameras of one name.
    pub(super) fn duplicate_name(&self) -> Option<StepError> {
        let mut names: Vec<&str> = self.cameras.iter().map(|c| c.name.as_str()).collect();
        names.sort_unstable();
        names.windows(2).find(|w| w[0] == w[1]).map(|w| {
            at(
                Step::Recordings,
                format!("two cameras are named {:?}", w[0]),
            )
        })
    }

    /// Frame recordings of different lengths (cameras on one trigger record the same
    /// frames), naming each camera's count.
    fn frame_count_problem(&self, read: &[(usize, &RecordingInfo)]) -> Option<StepError> {
        let counts: Vec<(usize, usize)> = read
            .iter()
            .filter_map(|(k, i)| match i {
                RecordingInfo::Frames(v) => Some((*k, v.frames)),
                RecordingInfo::Events(_) => None,
            })
            .collect();
        let first = counts.first()?.1;
        if counts.iter().all(|(_, f)| *f == first) {
            return None;
        }
        let list: Vec<String> = counts
            .iter()
            .map(|(k, f)| format!("{} {f}", self.cameras[*k].name))
            .collect();
        Some(at(
            Step::Recordings,
            format!(
                "the recordings hold different numbers of frames ({}): cameras on one trigger record the same frames; check that each camera has its own recording",
                list.join(", ")
            ),
        ))
    }

    /// Why the target cannot be measured with these recordings (`events`: event cameras).
    pub(super) fn target_problem(&self, events: bool) -> Option<StepError> {
        let n = self.cameras.len();
        let what = match self.target {
            PlannedTarget::Grid {
                rows,
                cols,
                spacing_mm,
                spacing_y_mm,
                marker_mm,
                dark_markers,
            } => {
                if dark_markers && events {
                    "dark markers with event cameras: not supported yet (the moment tracker and the frames made from events take bright markers)".into()
                } else if rows * cols < 4 || rows < 2 || cols < 2 {
                    format!("a grid of {rows} × {cols}: two rows and two columns at least")
                } else if !(spacing_mm > 0.0 && spacing_y_mm > 0.0 && marker_mm > 0.0) {
                    "the spacings and the marker diameter are positive millimetres".into()
                } else if marker_mm >= spacing_mm.min(spacing_y_mm) {
                    format!(
                        "markers {marker_mm} mm across do not fit {spacing_mm} × {spacing_y_mm} mm apart"
                    )
                } else {
                    return self.structure_problem();
                }
            }
            PlannedTarget::Keypoints => {
                if n < 2 && !self.resects() {
                    format!(
                        "keypoints are triangulated from two or more cameras; this measurement has {}",
                        match self.cameras.first() {
                            Some(c) => format!("one ({})", c.name),
                            None => "none".into(),
                        }
                    )
                } else if events {
                    "keypoints are tracked in frames; event cameras track a marker grid".into()
                } else {
                    return None;
                }
            }
        };
        Some(at(Step::Target, what))
    }
}

impl MeasurementPlan {
    /// A grid's longer side: its world axis (0 x along a row, 1 y between rows) and
    /// its extent (mm, first to last line of markers).
    fn long_side(&self) -> Option<(usize, f64)> {
        let PlannedTarget::Grid {
            rows,
            cols,
            spacing_mm,
            spacing_y_mm,
            ..
        } = self.target
        else {
            return None;
        };
        let extent_x = cols.saturating_sub(1) as f64 * spacing_mm;
        let extent_y = rows.saturating_sub(1) as f64 * spacing_y_mm;
        Some(if extent_y > extent_x {
            (1, extent_y)
        } else {
            (0, extent_x)
        })
    }

    /// The beam of a grid on a cantilever: along the grid's longer side, from its
    /// clamp `gap_mm` before the first (or beyond the last) line of markers; None for a
    /// free structure or keypoints.
    pub fn beam_span(&self) -> Option<BeamSpan> {
        let Structure::Cantilever {
            clamped_at_marker_0,
            gap_mm,
            length_mm,
        } = self.structure
        else {
            return None;
        };
        let (axis, extent) = self.long_side()?;
        Some(BeamSpan {
            clamp_x_mm: if clamped_at_marker_0 {
                -gap_mm
            } else {
                extent + gap_mm
            },
            length_mm,
            axis,
            reversed: !clamped_at_marker_0,
        })
    }

    /// Why the structure cannot be: a cantilever's gap and length, and the grid on it.
    fn structure_problem(&self) -> Option<StepError> {
        let Structure::Cantilever {
            gap_mm, length_mm, ..
        } = self.structure
        else {
            return None;
        };
        let (_, extent) = self.long_side()?;
        let what = if !(gap_mm >= 0.0 && gap_mm.is_finite()) {
            format!(
                "the beam: the clamp's distance to the first markers is 0 mm or more, not {gap_mm}"
            )
        } else if length_mm == 0.0 {
            "the beam: give its free length (mm)".into()
        } else if !(length_mm > 0.0 && length_mm.is_finite()) {
            format!("the beam: its free length is a positive number of mm, not {length_mm}")
        } else if gap_mm + extent > length_mm * (1.0 + 1e-9) {
            format!(
                "the beam: the grid reaches {} mm from the clamp, beyond its free end at {length_mm} mm",
                gap_mm + extent
            )
        } else {
            return None;
        };
        Some(at(Step::Target, what))
    }
}

/// Frame cameras and event cameras in one measurement.
pub(super) fn mixed_kinds<'a>(
    infos: impl Iterator<Item = &'a RecordingInfo> + Clone,
) -> Option<StepError> {
    let events = infos.clone().filter(|i| i.is_events()).count();
    let n = infos.count();
    (events != 0 && events != n).then(|| {
        at(
            Step::Recordings,
            "frame cameras and event cameras in one measurement: make frames from the events in the Recordings tab, or measure them apart".into(),
        )
    })
}

/// A camera without intrinsics.
pub(super) fn no_intrinsics(name: &str) -> StepError {
    at(
        Step::Calibration,
        format!(
            "{name}: no intrinsics (a camera file, a stereo file, or the Calibration tab's result)"
        ),
    )
}

/// Intrinsics for another image size than the recording's.
pub(super) fn size_mismatch(camera: &RigCamera, info: &RecordingInfo) -> Option<StepError> {
    let (w, h) = info.size()?;
    ((w, h) != (camera.width as usize, camera.height as usize)).then(|| {
        at(
            Step::Calibration,
            format!(
                "{}: the intrinsics are for {}×{} px images, the recording is {w}×{h} px",
                camera.name, camera.width, camera.height
            ),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::plan::PlannedCamera;

    fn frames(n: usize, fps: f64) -> RecordingInfo {
        RecordingInfo::Frames(crate::frames::VideoInfo {
            frames: n,
            width: 640,
            height: 480,
            bit_depth: 8,
            fps: Some(fps),
            duration_s: Some(n as f64 / fps),
            colour: None,
        })
    }

    fn camera(name: &str, recording: Option<&str>) -> PlannedCamera {
        PlannedCamera {
            name: name.into(),
            recording: recording.map(Into::into),
            calibration: None,
        }
    }

    #[test]
    fn every_problem_of_every_step_is_listed_at_once() {
        let plan = MeasurementPlan {
            cameras: vec![
                camera("cam1", None),
                camera("cam2", Some("broken.avi")),
                camera("cam3", Some("a")),
            ],
            ..MeasurementPlan::default()
        };
        let info = frames(100, 1000.0);
        let states = [
            RecordingState::Unknown,
            RecordingState::Failed("broken.avi: at byte 0: expected the RIFF AVI signature"),
            RecordingState::Read(&info),
        ];
        let problems = plan.problems(&states);
        let texts: Vec<(Step, &str)> = problems.iter().map(|p| (p.step, p.what.as_str())).collect();
        assert_eq!(
            texts,
            [
                (Step::Recordings, "cam1: no recording"),
                (
                    Step::Recordings,
                    "cam2: the recording does not open: broken.avi: at byte 0: expected the RIFF AVI signature"
                ),
                (
                    Step::Calibration,
                    "cam1: no intrinsics (a camera file, a stereo file, or the Calibration tab's result)"
                ),
                (
                    Step::Calibration,
                    "cam2: no intrinsics (a camera file, a stereo file, or the Calibration tab's result)"
                ),
                (
                    Step::Calibration,
                    "cam3: no intrinsics (a camera file, a stereo file, or the Calibration tab's result)"
                ),
            ]
        );
    }

    #[test]
    fn recordings_of_other_lengths_or_rates_are_named() {
        let mut plan = MeasurementPlan {
            cameras: vec![camera("cam1", Some("a")), camera("cam2", Some("b"))],
            target: PlannedTarget::Grid {
                rows: 1,
                cols: 3,
                spacing_mm: 10.0,
                spacing_y_mm: 20.0,
                marker_mm: 3.8,
                dark_markers: false,
            },
            ..MeasurementPlan::default()
        };
        let (long, short) = (frames(100, 1000.0), frames(1, 1000.0));
        let what = |plan: &MeasurementPlan, a: &RecordingInfo, b: &RecordingInfo| -> Vec<String> {
            plan.problems(&[RecordingState::Read(a), RecordingState::Read(b)])
                .into_iter()
                .filter(|p| p.step != Step::Calibration)
                .map(|p| p.what)
                .collect()
        };
        let texts = what(&plan, &long, &short);
        assert_eq!(texts.len(), 2, "{texts:?}");
        assert!(
            texts[0]
                .starts_with("the recordings hold different numbers of frames (cam1 100, cam2 1)")
        );
        assert_eq!(
            texts[1],
            "a grid of 1 × 3: two rows and two columns at least"
        );
        let other_rate = frames(100, 500.0);
        let texts = what(&plan, &long, &other_rate);
        assert!(texts[0].contains("at 1000 and 500 frames/s"), "{texts:?}");
        // Cameras synchronised by their sound need not start together.
        plan.audio_sync = true;
        assert_eq!(what(&plan, &long, &short).len(), 1);
    }

    #[test]
    fn a_cantilever_lies_along_the_grids_longer_side_from_its_clamp() {
        // 10 rows 20 mm apart, 3 columns 10 mm apart: the longer side is y, 180 mm.
        let mut plan = MeasurementPlan {
            structure: Structure::Cantilever {
                clamped_at_marker_0: true,
                gap_mm: 5.0,
                length_mm: 210.0,
            },
            ..MeasurementPlan::default()
        };
        let b = plan.beam_span().unwrap();
        assert_eq!((b.axis, b.clamp_x_mm, b.reversed), (1, -5.0, false));
        assert_eq!(b.along_mm(&nalgebra::Vector3::new(20.0, 180.0, 0.0)), 185.0);
        assert_eq!(plan.target_problem(false), None);
        plan.structure = Structure::Cantilever {
            clamped_at_marker_0: false,
            gap_mm: 5.0,
            length_mm: 210.0,
        };
        let b = plan.beam_span().unwrap();
        assert_eq!((b.clamp_x_mm, b.reversed), (185.0, true));
        assert_eq!(b.along_mm(&nalgebra::Vector3::new(0.0, 0.0, 0.0)), 185.0);
        assert_eq!(b.along_mm(&nalgebra::Vector3::new(0.0, 180.0, 0.0)), 5.0);
        // A grid longer than the beam, and a length not given.
        plan.structure = Structure::Cantilever {
            clamped_at_marker_0: true,
            gap_mm: 40.0,
            length_mm: 210.0,
        };
        assert_eq!(
            plan.target_problem(false).unwrap().what,
            "the beam: the grid reaches 220 mm from the clamp, beyond its free end at 210 mm"
        );
        plan.structure = Structure::Cantilever {
            clamped_at_marker_0: true,
            gap_mm: 0.0,
            length_mm: 0.0,
        };
        assert_eq!(
            plan.target_problem(false).unwrap().what,
            "the beam: give its free length (mm)"
        );
        plan.structure = Structure::Free;
        assert_eq!(plan.beam_span(), None);
    }
}
