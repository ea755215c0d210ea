//! A new measurement as the workbench's flow builds it, step by step: the cameras and
//! their recordings, each camera's calibration (a camera file, or one side of a stereo
//! file), the target (a marker grid or natural keypoints). The plan is stored in the
//! session while it is made (nothing is lost when the program closes) and becomes the
//! same `rig.json` and session input the CLI reads. Every check names its step and
//! camera.

mod problems;
mod steps;

pub use problems::RecordingState;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::dynamics::rigid::RigidReference;

use crate::pipeline::PipelineError;
use crate::pipeline::rig_files::Side;
use crate::pipeline::session::inputs::EventTracker;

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
    pub workflow: Workflow,
    /// Synchronise the cameras by their sound (claps at the start).
    #[serde(default)]
    pub audio_sync: bool,
    /// The structure a marker grid sits on, for the mode fits.
    #[serde(default)]
    pub structure: Structure,
}

/// The structure a marker grid sits on.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Structure {
    /// A free structure, or one whose modes are not fitted.
    #[default]
    Free,
    /// A clamped-free beam along the grid's longer side (its rows or its columns).
    Cantilever {
        /// The clamp is at marker 0's end of the grid (else at the far end).
        clamped_at_marker_0: bool,
        /// From the clamp to the nearest line of markers (mm).
        gap_mm: f64,
        /// The beam's free length (mm).
        length_mm: f64,
    },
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
            structure: Structure::Free,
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
            let (info, _) = crate::pipeline::recordings::event_summary(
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
        settings: crate::pipeline::binocular::TargetSettings,
    },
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

/// Extensions of camera and stereo files.
pub const CALIBRATION_EXTENSIONS: [&str; 4] = ["json", "yml", "yaml", "xml"];

/// The calibrations a file gives: one camera, or a stereo file's left and right.
pub fn calibrations_in(path: &Path) -> Result<Vec<CalibrationSource>, PipelineError> {
    let stereo = if crate::calib::opencv_files::is_opencv_path(path) {
        crate::calib::opencv_files::is_stereo(&crate::calib::opencv_files::read(path)?)
    } else {
        let text = crate::text::read_text(path).map_err(|source| PipelineError::Io {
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
