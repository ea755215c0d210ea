//! A new measurement as the workbench's flow builds it, step by step: the cameras and
//! their recordings, each camera's calibration (a camera file, or one side of a stereo
//! file), the target (a marker grid or natural keypoints). The plan is stored in the
//! session while it is made (nothing is lost when the program closes) and becomes the
//! same `rig.json` and session input the CLI reads. Every check names its step and
//! camera.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::PipelineError;
use super::rig_files::{CameraSource, Side, Target, build_rig};
use super::session::{CameraEventsInput, CameraFramesInput, EventTracker, SessionInput};
use crate::rig::Rig;

/// The steps of the flow, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Step {
    /// Cameras and recordings.
    Recordings,
    /// Each camera's intrinsics (and pose, from a stereo file).
    Calibration,
    /// The marker grid or keypoints.
    Target,
}

/// A plan that cannot become a measurement yet: the step and why.
#[derive(Debug, Clone, PartialEq)]
pub struct StepError {
    /// Where the user fixes it.
    pub step: Step,
    /// What is wrong, naming the camera or file.
    pub what: String,
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}: {}", self.step, self.what)
    }
}

/// Where a camera's calibration comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CalibrationSource {
    /// A camera file (ours `.json`, OpenCV `.yml`/`.xml`).
    Camera {
        /// The file.
        path: PathBuf,
    },
    /// One side of a stereo file: the left camera is the world frame, the right one
    /// has the pair's relative pose.
    Stereo {
        /// The file.
        path: PathBuf,
        /// Which camera of the pair.
        side: Side,
    },
}

/// One camera of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedCamera {
    /// Its name in the rig.
    pub name: String,
    /// Its recording: frames (folder, video) or events.
    pub recording: Option<PathBuf>,
    /// Its calibration.
    pub calibration: Option<CalibrationSource>,
}

/// The target of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PlannedTarget {
    /// A grid of markers (bright on a dark face, or dark on a light one): `rows` × `cols`, `spacing_mm` along a row (between
    /// columns), `spacing_y_mm` between rows, markers `marker_mm` across; marker 0 at
    /// the origin, marker j at column j mod cols, row j div cols.
    Grid {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// Between columns (mm).
        spacing_mm: f64,
        /// Between rows (mm).
        spacing_y_mm: f64,
        /// Marker diameter (mm).
        marker_mm: f64,
        /// Dark markers on a light face.
        #[serde(default)]
        dark_markers: bool,
    },
    /// Natural keypoints picked in each camera (cameras with known poses).
    Keypoints,
}

/// A measurement being planned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasurementPlan {
    /// One to four cameras.
    pub cameras: Vec<PlannedCamera>,
    /// The target.
    pub target: PlannedTarget,
    /// Frame rate (frames/s) where the recordings hold none; ignored when they do.
    pub fps: Option<f64>,
    /// How event cameras' tracks are made.
    pub tracker: EventTracker,
    /// What the measurement gives (trajectories, a rigid body, a moving platform).
    #[serde(default)]
    pub workflow: super::workflow::Workflow,
    /// Synchronise the cameras by their sound (claps at the start).
    #[serde(default)]
    pub audio_sync: bool,
}

impl Default for MeasurementPlan {
    /// No camera yet; the synthetic rig's 10 × 3 grid (10 mm along a row, 20 mm
    /// between rows, 3.8 mm markers); the moment tracker.
    fn default() -> Self {
        Self {
            cameras: Vec::new(),
            target: PlannedTarget::Grid {
                rows: 10,
                cols: 3,
                spacing_mm: 10.0,
                spacing_y_mm: 20.0,
                marker_mm: 3.8,
                dark_markers: false,
            },
            fps: None,
            tracker: EventTracker::default(),
            workflow: Default::default(),
            audio_sync: false,
        }
    }
}

/// Most cameras in a plan.
pub const MAX_CAMERAS: usize = 4;

/// What a recording holds, as the flow shows it.
#[derive(Debug, Clone)]
pub enum RecordingInfo {
    /// Frames.
    Frames(crate::frames::VideoInfo),
    /// Events.
    Events(crate::events::EventInfo),
}

impl RecordingInfo {
    /// Reads a recording's summary (events: one pass over the file).
    pub fn read(
        path: &Path,
        progress: &dyn crate::progress::Progress,
    ) -> Result<Self, PipelineError> {
        if crate::frames::recording_kind(path) == Some(crate::frames::RecordingKind::Events) {
            let (info, _) = super::recordings::event_summary(
                path,
                crate::events::OpenOptions::default(),
                1000.0,
                progress,
            )?;
            Ok(Self::Events(info))
        } else {
            let source = crate::frames::open(path)?;
            Ok(Self::Frames(crate::frames::info(source.as_ref())))
        }
    }

    /// Image size (px), when known.
    pub fn size(&self) -> Option<(usize, usize)> {
        match self {
            Self::Frames(v) => Some((v.width, v.height)),
            Self::Events(e) => e.width.zip(e.height).map(|(w, h)| (w as usize, h as usize)),
        }
    }

    /// Whether it holds events.
    pub fn is_events(&self) -> bool {
        matches!(self, Self::Events(_))
    }

    /// One line for the flow: kind, size, rate, length.
    pub fn describe(&self) -> String {
        match self {
            Self::Frames(v) => format!(
                "frames, {}×{} px, {} bit, {} frames{}",
                v.width,
                v.height,
                v.bit_depth,
                v.frames,
                match (v.fps, v.duration_s) {
                    (Some(f), Some(d)) => format!(" at {f} frames/s, {d:.3} s"),
                    _ => ", no frame rate in the file".into(),
                }
            ),
            Self::Events(e) => format!(
                "events, {}, {} events over {:.3} s",
                e.width
                    .zip(e.height)
                    .map_or("size not in the file".into(), |(w, h)| format!(
                        "{w}×{h} px"
                    )),
                e.events,
                e.t_first_us
                    .zip(e.t_last_us)
                    .map_or(0.0, |(a, b)| (b - a) as f64 * 1e-6)
            ),
        }
    }
}

fn at(step: Step, what: String) -> StepError {
    StepError { step, what }
}

impl MeasurementPlan {
    /// Whether the plan is a rigid body resected from one camera (no triangulation:
    /// keypoints from one camera, whose pose is optional).
    fn resects(&self) -> bool {
        self.cameras.len() == 1
            && matches!(
                self.workflow,
                super::workflow::Workflow::RigidBody {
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
        let mut names: Vec<&str> = self.cameras.iter().map(|c| c.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(at(
                Step::Recordings,
                format!("two cameras are named {:?}", w[0]),
            ));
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
        if events != 0 && events != n {
            return Err(at(
                Step::Recordings,
                "frame cameras and event cameras in one measurement: make frames from the events in the Recordings tab, or measure them apart".into(),
            ));
        }
        let fps = self.frame_rate(infos)?;
        let mut sources = Vec::new();
        for c in &self.cameras {
            let (file, side) = match &c.calibration {
                None => {
                    return Err(at(
                        Step::Calibration,
                        format!(
                            "{}: no intrinsics (a camera file, a stereo file, or the Calibration tab's result)",
                            c.name
                        ),
                    ));
                }
                Some(CalibrationSource::Camera { path }) => (path.clone(), None),
                Some(CalibrationSource::Stereo { path, side }) => (path.clone(), Some(*side)),
            };
            sources.push(CameraSource {
                name: c.name.clone(),
                file,
                side,
            });
        }
        let target = match self.target {
            PlannedTarget::Grid {
                rows,
                cols,
                spacing_mm,
                spacing_y_mm,
                marker_mm,
                dark_markers,
            } => {
                if dark_markers && events > 0 {
                    return Err(at(
                        Step::Target,
                        "dark markers with event cameras: not supported yet (the moment tracker and the frames made from events take bright markers)".into(),
                    ));
                }
                if rows * cols < 4 || rows < 2 || cols < 2 {
                    return Err(at(
                        Step::Target,
                        format!("a grid of {rows} × {cols}: two rows and two columns at least"),
                    ));
                }
                if !(spacing_mm > 0.0 && spacing_y_mm > 0.0 && marker_mm > 0.0) {
                    return Err(at(
                        Step::Target,
                        "the spacings and the marker diameter are positive millimetres".into(),
                    ));
                }
                if marker_mm >= spacing_mm.min(spacing_y_mm) {
                    return Err(at(
                        Step::Target,
                        format!(
                            "markers {marker_mm} mm across do not fit {spacing_mm} × {spacing_y_mm} mm apart"
                        ),
                    ));
                }
                Target::Grid {
                    rows,
                    cols,
                    spacing_mm: (spacing_mm, spacing_y_mm),
                    marker_mm,
                    dark_markers,
                }
            }
            PlannedTarget::Keypoints => {
                if n < 2 && !self.resects() {
                    return Err(at(
                        Step::Target,
                        format!(
                            "keypoints are triangulated from two or more cameras; this measurement has one ({})",
                            self.cameras[0].name
                        ),
                    ));
                }
                if events > 0 {
                    return Err(at(
                        Step::Target,
                        "keypoints are tracked in frames; event cameras track a marker grid".into(),
                    ));
                }
                Target::Keypoints
            }
        };
        let rig = build_rig(&sources, target, fps)
            .map_err(|e| at(Step::Calibration, super::error_chain(&e)))?;
        for ((c, info), rc) in self.cameras.iter().zip(infos).zip(&rig.cameras) {
            if let Some((w, h)) = info.size()
                && (w, h) != (rc.width as usize, rc.height as usize)
            {
                return Err(at(
                    Step::Calibration,
                    format!(
                        "{}: the intrinsics are for {}×{} px images, the recording is {w}×{h} px",
                        c.name, rc.width, rc.height
                    ),
                ));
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
}

/// Extensions of camera and stereo files.
pub const CALIBRATION_EXTENSIONS: [&str; 4] = ["json", "yml", "yaml", "xml"];

/// The calibrations a file gives: one camera, or a stereo file's left and right.
pub fn calibrations_in(path: &Path) -> Result<Vec<CalibrationSource>, PipelineError> {
    let stereo = if crate::calib::opencv_files::is_opencv_path(path) {
        crate::calib::opencv_files::is_stereo(&crate::calib::opencv_files::read(path)?)
    } else {
        let text = std::fs::read_to_string(path).map_err(|source| PipelineError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| PipelineError::Invalid {
                path: path.display().to_string(),
                what: format!("not JSON: {e}"),
            })?;
        value.get("left").is_some() && value.get("right").is_some()
    };
    let path = path.to_path_buf();
    Ok(if stereo {
        vec![
            CalibrationSource::Stereo {
                path: path.clone(),
                side: Side::Left,
            },
            CalibrationSource::Stereo {
                path,
                side: Side::Right,
            },
        ]
    } else {
        vec![CalibrationSource::Camera { path }]
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A 640 × 480 video's summary, 10 frames at 1000 frames/s.
    pub(crate) fn frames_info() -> RecordingInfo {
        RecordingInfo::Frames(crate::frames::VideoInfo {
            frames: 10,
            width: 640,
            height: 480,
            bit_depth: 8,
            fps: Some(1000.0),
            duration_s: Some(0.01),
            colour: None,
        })
    }

    /// A plan of `cameras` cameras (camX.avi, camX_camera.json: files that do not exist)
    /// and `target`.
    pub(crate) fn plan(cameras: usize, target: PlannedTarget) -> MeasurementPlan {
        MeasurementPlan {
            cameras: (1..=cameras)
                .map(|k| PlannedCamera {
                    name: format!("cam{k}"),
                    recording: Some(PathBuf::from(format!("cam{k}.avi"))),
                    calibration: Some(CalibrationSource::Camera {
                        path: PathBuf::from(format!("cam{k}_camera.json")),
                    }),
                })
                .collect(),
            target,
            ..MeasurementPlan::default()
        }
    }

    #[test]
    fn each_step_says_what_is_wrong_with_it() {
        let one = plan(1, PlannedTarget::Keypoints);
        let e = one.rig(&[frames_info()]).unwrap_err();
        assert_eq!(e.step, Step::Target, "{e:?}");
        assert!(
            e.what.contains("two or more cameras") && e.what.contains("cam1"),
            "{e:?}"
        );
        let crowded = plan(
            2,
            PlannedTarget::Grid {
                rows: 10,
                cols: 3,
                spacing_mm: 10.0,
                spacing_y_mm: 20.0,
                marker_mm: 12.0,
                dark_markers: false,
            },
        );
        let e = crowded.rig(&[frames_info(), frames_info()]).unwrap_err();
        assert_eq!(e.step, Step::Target, "{e:?}");
        assert!(e.what.contains("do not fit"), "{e:?}");
        let mut uncalibrated = plan(2, MeasurementPlan::default().target);
        uncalibrated.cameras[1].calibration = None;
        let e = uncalibrated
            .rig(&[frames_info(), frames_info()])
            .unwrap_err();
        assert_eq!(e.step, Step::Calibration, "{e:?}");
        assert!(e.what.starts_with("cam2: no intrinsics"), "{e:?}");
        let e = plan(2, MeasurementPlan::default().target)
            .rig(&[frames_info()])
            .unwrap_err();
        assert_eq!(e.step, Step::Recordings, "{e:?}");
        let mut same = plan(2, MeasurementPlan::default().target);
        same.cameras[1].name = "cam1".into();
        let e = same.rig(&[frames_info(), frames_info()]).unwrap_err();
        assert!(e.what.contains("two cameras are named \"cam1\""), "{e:?}");
    }
}
