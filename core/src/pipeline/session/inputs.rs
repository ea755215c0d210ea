//! What a session measures from: the recordings, rig and clicks of each kind of
//! session, as the session file stores them.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::pipeline::binocular::TargetSettings;

/// Where the tracks come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SessionInput {
    /// The built-in synthetic 4-camera mode-1 beam rig.
    Demo,
    /// A rig file and a tracks file on disk.
    Files {
        /// `rig.json`.
        rig: PathBuf,
        /// `tracks2d.csv`.
        tracks: PathBuf,
    },
    /// A rig file and each camera's frames with the user's four corner clicks: the
    /// grid tracker makes the tracks, then the reconstruction runs.
    Frames {
        /// `rig.json`.
        rig: PathBuf,
        /// One entry per tracked camera.
        cameras: Vec<CameraFramesInput>,
    },
    /// A rig file and each event camera's recording with the corner clicks made on its
    /// preview frame: the chosen tracker makes the tracks, then the reconstruction runs.
    Events {
        /// `rig.json`.
        rig: PathBuf,
        /// One entry per event camera.
        cameras: Vec<CameraEventsInput>,
        /// How the tracks are made from the events.
        #[serde(default)]
        tracker: EventTracker,
    },
    /// A rig file whose cameras have known poses and the natural keypoints picked in
    /// each camera's first frame (the same points, in the same order, in every camera):
    /// tracked in 2-D, then triangulated per frame (no grid needed).
    Keypoints {
        /// `rig.json`, with a pose for every camera of the session.
        rig: PathBuf,
        /// Two or more cameras.
        cameras: Vec<CameraFramesInput>,
    },
    /// A moving platform with two stereo pairs (a rig file each): the REF pair's
    /// reference points and the ROI pair's structure points picked as keypoints, the
    /// ROI → REF transform from `pair.json`; the structure's motion in the global frame
    /// the reference points fix.
    Platform(PlatformInput),
    /// A rigid body seen by one camera: its targets (known positions on the body) picked
    /// as keypoints, tracked, and the camera resected against them frame by frame.
    Resection(ResectionInput),
    /// One marker seen by a stereo camera (the binocular method): its pixel clicked
    /// in each view's first frame, followed, triangulated with the stereo file.
    Target(TargetInput),
}

/// One event camera's recording and clicks in a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraEventsInput {
    /// The camera's name in the rig.
    pub camera: String,
    /// Its event recording (`.aedat4`, `.raw`, `.dat`, `.csv`).
    pub recording: PathBuf,
    /// Pixel positions of markers 0, cols−1, rows·cols−1, (rows−1)·cols at the
    /// recording's start, clicked on its preview frame.
    pub corners_px: [[f64; 2]; 4],
    /// The sync check's offset of this camera (µs): its timestamps minus this are on
    /// the reference clock (the first camera's, or one shared by all).
    #[serde(default)]
    pub lag_us: f64,
}

/// How an event session's tracks are made.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventTracker {
    /// The moment tracker, straight from the events: motion under a few pixels.
    Moments {
        /// Samples per second.
        rate_hz: f64,
        /// Window margin around each marker's outline (px): more than the motion.
        margin_px: f64,
        /// Moving-average window (s) taken off each track after its line (0 = none).
        drift_window_s: f64,
        /// The sensors' nominal contrast threshold (log intensity).
        threshold: f64,
    },
    /// Frames made from the events (anchored by default) and the grid tracker: large
    /// motion. The frames must come at a fixed rate.
    Frames {
        /// How the frames are made.
        frames: crate::events::to_frames::EventFrameOptions,
    },
}

impl EventTracker {
    /// The frames the corners are clicked on: the tracker's own, or for the moment
    /// tracker range-anchored frames at its rate (whole markers, where the events'
    /// edges would move a snapped click off their centres).
    pub fn preview_frames(&self) -> crate::events::to_frames::EventFrameOptions {
        use crate::events::to_frames::{EventFrameOptions, Timing};
        match self {
            Self::Frames { frames } => *frames,
            Self::Moments { rate_hz, .. } => EventFrameOptions {
                timing: Timing::fixed(*rate_hz, None, None)
                    .unwrap_or(EventFrameOptions::default().timing),
                method: crate::events::reconstruct::Method::Anchored {
                    window_ms: crate::events::reconstruct::DEFAULT_ANCHOR_MS,
                },
                full_scale: None,
            },
        }
    }
}

impl Default for EventTracker {
    /// The moment tracker with its defaults.
    fn default() -> Self {
        let d = crate::pipeline::event_tracking::MomentOptions::default();
        Self::Moments {
            rate_hz: d.rate_hz,
            margin_px: d.margin_px,
            drift_window_s: d.drift_window_s,
            threshold: d.threshold,
        }
    }
}

/// One camera's frames and clicks in a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraFramesInput {
    /// The camera's name in the rig.
    pub camera: String,
    /// Folder of its frames.
    pub frames: PathBuf,
    /// Pixel positions of markers 0, cols−1, rows·cols−1, (rows−1)·cols in the first
    /// frame, as clicked.
    pub corners_px: [[f64; 2]; 4],
    /// Natural keypoints picked in the first frame (px), for the keypoint tracker.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub points_px: Vec<[f64; 2]>,
}

impl CameraFramesInput {
    /// Whether its four corners have been clicked (a session not yet clicked holds
    /// zeros).
    pub fn has_corner_clicks(&self) -> bool {
        self.corners_px.iter().flatten().any(|v| *v != 0.0)
    }
}

impl SessionInput {
    /// The cameras of a frames or events session whose corners are not clicked yet;
    /// the views of a stereo camera's target where it is not picked yet.
    pub fn cameras_without_clicks(&self) -> Vec<&str> {
        match self {
            Self::Frames { cameras, .. } => cameras
                .iter()
                .filter(|c| !c.has_corner_clicks())
                .map(|c| c.camera.as_str())
                .collect(),
            Self::Events { cameras, .. } => cameras
                .iter()
                .filter(|c| c.corners_px.iter().flatten().all(|v| *v == 0.0))
                .map(|c| c.camera.as_str())
                .collect(),
            Self::Target(t) => [("left", &t.left), ("right", &t.right)]
                .into_iter()
                .filter(|(_, v)| !v.is_picked())
                .map(|(name, _)| name)
                .collect(),
            _ => Vec::new(),
        }
    }

    /// The rig file the input names (none for the demo or a stereo camera's target; a
    /// platform's ROI pair's).
    pub fn rig(&self) -> Option<&Path> {
        match self {
            Self::Demo => None,
            Self::Files { rig, .. }
            | Self::Frames { rig, .. }
            | Self::Events { rig, .. }
            | Self::Keypoints { rig, .. } => Some(rig),
            Self::Platform(p) => Some(&p.roi.rig),
            Self::Resection(r) => Some(&r.rig),
            // A stereo file, not a rig file.
            Self::Target(_) => None,
        }
    }
}

/// One stereo pair of a platform session: its rig (the two cameras' poses in its own
/// frame) and its cameras' frames with the keypoints picked in the first frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairInput {
    /// `rig.json` of the pair.
    pub rig: PathBuf,
    /// Its two cameras (the same points, in the same order, in both).
    pub cameras: Vec<CameraFramesInput>,
}

/// What a platform session measures with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlatformInput {
    /// The REF pair: the stationary reference points (three or more).
    pub reference: PairInput,
    /// The ROI pair: the structure's points.
    pub roi: PairInput,
    /// `pair.json`: the ROI → REF transform (`oscilens platform`'s calibration).
    pub pair: PathBuf,
    /// The two groups of reference points whose centroids give the origin C and the
    /// direction u; None: the first and the last half (the paper's 1–3 and 3–5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub groups: Option<(Vec<usize>, Vec<usize>)>,
}

/// One camera and the body's targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResectionInput {
    /// `rig.json` with the camera (its pose places the body in the world).
    pub rig: PathBuf,
    /// The camera's frames and the targets picked in its first frame, in the order of
    /// `targets`.
    pub camera: CameraFramesInput,
    /// `targets.csv` (`marker,x_mm,y_mm,z_mm`): the targets on the body, six or more,
    /// not all in one plane.
    pub targets: PathBuf,
}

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

impl TargetView {
    /// Whether the marker is picked (a pixel other than the origin).
    pub fn is_picked(&self) -> bool {
        self.at_px != [0.0; 2]
    }
}
