//! The session file: everything a user set in the workbench — inputs, settings, the
//! view and the selection — so that the CLI (`oscilens process`) and a later GUI
//! session see exactly the same. JSON, versioned, human-readable, written atomically.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{PipelineError, ReconstructOptions, Reference, RobustLoss};
use crate::report::write_atomic;

/// Version written by this build; older versions are read where they are compatible.
/// Version 2 added the `events` and `keypoints` inputs; a version-1 file reads as it is.
pub const SESSION_VERSION: u32 = 2;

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
    Platform(super::platform_session::PlatformInput),
    /// A rigid body seen by one camera: its targets (known positions on the body) picked
    /// as keypoints, tracked, and the camera resected against them frame by frame.
    Resection(super::resection_session::ResectionInput),
    /// One marker seen by a stereo camera (the binocular method): its pixel clicked
    /// in each view's first frame, followed, triangulated with the stereo file.
    Target(super::target_session::TargetInput),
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
        let d = super::event_tracking::MomentOptions::default();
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

/// One camera's keypoint tracks, from [`track_session_points`].
#[derive(Debug, Clone)]
pub struct CameraPoints {
    /// The camera's name.
    pub camera: String,
    /// Per frame, per picked point (in the order picked).
    pub tracks: Vec<Vec<crate::track::keypoint::PointTrack>>,
}

/// Tracks the picked keypoints of every camera of a frames or keypoints session that
/// has some, one camera per core, against each camera's first frame; writes
/// `points_<camera>.csv` to `results` when given (times from the rig's frame rate).
pub fn track_session_points(
    session: &Session,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<Vec<CameraPoints>, PipelineError> {
    let platform_cameras;
    let (rig, cameras) = match &session.input {
        SessionInput::Frames { rig, cameras } | SessionInput::Keypoints { rig, cameras } => {
            (rig, cameras)
        }
        SessionInput::Platform(p) => {
            platform_cameras = [p.reference.cameras.clone(), p.roi.cameras.clone()].concat();
            (&p.roi.rig, &platform_cameras)
        }
        SessionInput::Resection(r) => {
            platform_cameras = vec![r.camera.clone()];
            (&r.rig, &platform_cameras)
        }
        _ => {
            return Err(PipelineError::Session {
                what: "keypoints are tracked in a session of camera frames".into(),
            });
        }
    };
    let rig = crate::rig::Rig::read(rig)?;
    let picked: Vec<&CameraFramesInput> =
        cameras.iter().filter(|c| !c.points_px.is_empty()).collect();
    if picked.is_empty() {
        return Err(PipelineError::Session {
            what: "no camera has keypoints picked".into(),
        });
    }
    let out = track_camera_points(&picked, session.settings.keypoints.options(), progress)?;
    if let Some(dir) = results {
        write_camera_points(&out, dir, rig.fps)?;
    }
    Ok(out)
}

/// Writes `points_<camera>.csv` of every camera into `dir` (frame f at f/`fps` s);
/// the files' paths.
pub(crate) fn write_camera_points(
    points: &[CameraPoints],
    dir: &Path,
    fps: f64,
) -> Result<Vec<PathBuf>, PipelineError> {
    super::files::ensure_dir(dir)?;
    points
        .iter()
        .map(|c| {
            let path = dir.join(format!("points_{}.csv", c.camera));
            super::tracking::write_points(&path, &c.tracks, fps)?;
            Ok(path)
        })
        .collect()
}

/// Tracks each camera's picked points through its frames, one camera per core.
pub(crate) fn track_camera_points(
    cameras: &[&CameraFramesInput],
    options: crate::track::keypoint::KeypointOptions,
    progress: &dyn crate::progress::Progress,
) -> Result<Vec<CameraPoints>, PipelineError> {
    use rayon::prelude::*;
    cameras
        .par_iter()
        .map(|c| {
            let mut source = crate::frames::open(&c.frames)?;
            let points: Vec<nalgebra::Vector2<f64>> = c
                .points_px
                .iter()
                .map(|[u, v]| nalgebra::Vector2::new(*u, *v))
                .collect();
            let tracks = super::tracking::track_points(&mut source, &points, options, progress)?;
            Ok(CameraPoints {
                camera: c.camera.clone(),
                tracks,
            })
        })
        .collect()
}

/// Reconstruction settings as stored (strings where the CLI takes strings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionSettings {
    /// `rest:N` or `mean`.
    pub reference: String,
    /// `cauchy`, `huber` or `none`.
    pub loss: String,
    /// Gauge prior σ (mm).
    pub prior_sigma_mm: f64,
    /// Rejection threshold (robust σ).
    pub reject_sigmas: f64,
    /// Frame cameras' clock offsets (µs by camera name; frame f of that camera was
    /// exposed at t_f + offset on the reference clock), applied before reconstructing.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub clock_offsets_us: std::collections::BTreeMap<String, f64>,
    /// How picked keypoints are tracked.
    #[serde(default)]
    pub keypoints: KeypointSettings,
    /// The cameras synchronised by their sound (claps at the start): the offsets found
    /// replace those of `clock_offsets_us` for the cameras named.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub audio: Option<super::audio_sync::AudioSync>,
}

/// The keypoint tracker's settings in a session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KeypointSettings {
    /// Side of the square window around each point (px, odd): the feature, not the
    /// background beyond an edge (a static background in it pulls the track).
    pub window_px: usize,
    /// σ of the Gaussian smoothing before tracking (px; 0 = none).
    pub smoothing_px: f64,
}

impl Default for KeypointSettings {
    /// A 15 px window (a marker or a corner with little beyond it), 1 px smoothing
    /// (against the interpolation's bias on sharp edges).
    fn default() -> Self {
        Self {
            window_px: 15,
            smoothing_px: 1.0,
        }
    }
}

impl KeypointSettings {
    /// The tracker's options.
    pub fn options(&self) -> crate::track::keypoint::KeypointOptions {
        crate::track::keypoint::KeypointOptions {
            roi: (self.window_px, self.window_px),
            smoothing_px: self.smoothing_px,
            ..Default::default()
        }
    }
}

impl Default for SessionSettings {
    fn default() -> Self {
        let d = ReconstructOptions::default();
        Self {
            reference: d.reference.to_string(),
            loss: "cauchy".into(),
            prior_sigma_mm: d.prior_sigma_mm,
            reject_sigmas: d.reject_sigmas,
            clock_offsets_us: Default::default(),
            keypoints: Default::default(),
            audio: None,
        }
    }
}

impl SessionSettings {
    /// The options they describe; errors name the setting.
    pub fn options(&self) -> Result<ReconstructOptions, PipelineError> {
        let bad = |what: String| PipelineError::Session { what };
        let reference: Reference = self
            .reference
            .parse()
            .map_err(|e| bad(format!("reference: {e}")))?;
        let loss: RobustLoss = self.loss.parse().map_err(|e| bad(format!("loss: {e}")))?;
        if !(self.prior_sigma_mm > 0.0 && self.reject_sigmas > 0.0) {
            return Err(bad(
                "prior_sigma_mm and reject_sigmas must be positive".into()
            ));
        }
        Ok(ReconstructOptions {
            reference,
            loss,
            prior_sigma_mm: self.prior_sigma_mm,
            reject_sigmas: self.reject_sigmas,
            ..ReconstructOptions::default()
        })
    }
}

/// What the user looks at: restored when the session is opened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewState {
    /// Selected markers (indices).
    pub selected_markers: Vec<usize>,
    /// Time cursor (s).
    pub time_s: f64,
    /// Displacement magnification of the 3-D view.
    pub magnification: f64,
    /// Orbit yaw (rad).
    pub yaw_rad: f64,
    /// Orbit pitch (rad).
    pub pitch_rad: f64,
    /// Orbit distance (mm).
    pub distance_mm: f64,
    /// Point the orbit looks at (mm); None = the centre of the markers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_mm: Option<[f64; 3]>,
    /// Dark theme.
    pub dark: bool,
}

impl Default for ViewState {
    fn default() -> Self {
        Self {
            selected_markers: vec![],
            time_s: 0.0,
            magnification: 10.0,
            yaw_rad: 0.5,
            pitch_rad: 0.6,
            distance_mm: 1400.0,
            target_mm: None,
            dark: true,
        }
    }
}

/// A measurement session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Session {
    /// File format version.
    pub version: u32,
    /// The inputs.
    pub input: SessionInput,
    /// Reconstruction settings.
    #[serde(default)]
    pub settings: SessionSettings,
    /// Settings of the dynamics (frequency, window, filter, reference sensor).
    #[serde(default)]
    pub dynamics: crate::dynamics::analysis::DynamicsSettings,
    /// The rigid body whose 6-DOF motion is wanted (`sixdof.csv`), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rigid: Option<super::rigid_session::RigidSettings>,
    /// Folder of the results (`trajectories.csv`, `summary.json`, …), once written.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub results: Option<PathBuf>,
    /// The view.
    #[serde(default)]
    pub view: ViewState,
    /// The new-measurement flow's plan, while and after it is made (the workbench
    /// reopens the flow with it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan: Option<super::measurement::MeasurementPlan>,
}

impl Default for Session {
    fn default() -> Self {
        Self {
            version: SESSION_VERSION,
            input: SessionInput::Demo,
            settings: Default::default(),
            dynamics: Default::default(),
            rigid: None,
            results: None,
            view: Default::default(),
            plan: None,
        }
    }
}

impl Session {
    /// Reads a session file.
    pub fn read(path: &Path) -> Result<Self, PipelineError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| PipelineError::Io {
            path: name.clone(),
            source,
        })?;
        let session: Session = serde_json::from_str(&text).map_err(|e| PipelineError::Session {
            what: format!(
                "{name}: line {}, column {}: {}",
                e.line(),
                e.column(),
                e.to_string().split(" at line ").next().unwrap_or_default()
            ),
        })?;
        if session.version > SESSION_VERSION {
            return Err(PipelineError::Session {
                what: format!(
                    "{name}: version {} is newer than this build's {SESSION_VERSION}",
                    session.version
                ),
            });
        }
        Ok(session)
    }

    /// Writes the session atomically (temporary file + rename).
    pub fn write(&self, path: &Path) -> Result<(), PipelineError> {
        let text = serde_json::to_string_pretty(self).expect("session serialises");
        write_atomic(path, text.as_bytes()).map_err(|source| PipelineError::Io {
            path: path.display().to_string(),
            source,
        })
    }
}

/// The result of processing a session.
#[derive(Debug, Clone)]
pub struct Processed {
    /// The rig (intrinsics and nominal grid).
    pub rig: crate::rig::Rig,
    /// The reconstruction.
    pub reconstruction: super::Reconstruction,
    /// For the demo: the truth and the errors against it.
    pub demo: Option<(crate::tracks::Trajectories, super::demo::DemoErrors)>,
    /// For frames: the 2-D tracks and their quality per camera.
    pub tracking: Option<super::tracking::GridTracking>,
    /// For keypoints: each camera's 2-D point tracks.
    pub points: Vec<CameraPoints>,
    /// For keypoints: the triangulation's figures (`summary.json`).
    pub triangulation: Option<super::triangulate::TriangulationSummary>,
    /// The dynamics of the trajectories and the report's figures, or why they could
    /// not be made (the reconstruction stands either way).
    pub dynamics: Result<super::dynamics::DynamicsOutcome, String>,
    /// The rigid body's 6-DOF motion when the session asks for it, or why it could not
    /// be found.
    pub rigid: Option<Result<crate::dynamics::rigid::RigidMotion, String>>,
    /// For a platform: the compensation and the structure's motion in the band.
    pub platform: Option<super::platform_session::PlatformOutcome>,
    /// The audio synchronisation, when the session asks for it.
    pub audio: Option<super::audio_sync::AudioOutcome>,
}

impl Processed {
    /// A run's rig, reconstruction, point tracks and dynamics, nothing else yet.
    fn of(
        rig: crate::rig::Rig,
        reconstruction: super::Reconstruction,
        points: Vec<CameraPoints>,
        dynamics: Result<super::dynamics::DynamicsOutcome, String>,
    ) -> Self {
        Self {
            rig,
            reconstruction,
            demo: None,
            tracking: None,
            points,
            triangulation: None,
            dynamics,
            rigid: None,
            platform: None,
            audio: None,
        }
    }
}

/// Writes `tracks2d.csv` (and the grid tracker's `tracking_quality.csv`) into
/// `results` when given; the tracks file's path.
fn write_tracks(
    results: Option<&Path>,
    rig: &crate::rig::Rig,
    tracks: &crate::tracks::Tracks2d,
    grid: Option<&super::tracking::GridTracking>,
) -> Result<Option<PathBuf>, PipelineError> {
    let Some(dir) = results else { return Ok(None) };
    super::files::ensure_dir(dir)?;
    let path = dir.join("tracks2d.csv");
    tracks.write(&path, rig)?;
    if let Some(grid) = grid {
        let quality = dir.join("tracking_quality.csv");
        crate::track::quality::write_quality(&quality, &grid.quality).map_err(|source| {
            PipelineError::Io {
                path: quality.display().to_string(),
                source,
            }
        })?;
    }
    Ok(Some(path))
}

/// The dynamics of a reconstruction, written to `results` when given; why they could
/// not be made is the inner error (and `results`' note), the reconstruction standing.
fn dynamics_into(
    reconstruction: &super::Reconstruction,
    rig: &crate::rig::Rig,
    settings: &crate::dynamics::analysis::DynamicsSettings,
    results: Option<&Path>,
    inputs: &[(&str, &Path)],
    progress: &dyn crate::progress::Progress,
) -> Result<Result<super::dynamics::DynamicsOutcome, String>, PipelineError> {
    progress.update("dynamics", 0.0);
    let dynamics = super::dynamics::run_dynamics(reconstruction, rig, settings, results, inputs)
        .map_err(|e| super::error_chain(&e));
    if let (Err(why), Some(dir)) = (&dynamics, results) {
        crate::dynamics::files::write_not_run(dir, why)?;
    }
    Ok(dynamics)
}

/// Reconstructs `tracks` and writes the results to `results` when given.
fn reconstruct_into(
    rig: crate::rig::Rig,
    tracks: &crate::tracks::Tracks2d,
    (options, dynamics, clock_offsets_us): (
        &super::ReconstructOptions,
        &crate::dynamics::analysis::DynamicsSettings,
        &std::collections::BTreeMap<String, f64>,
    ),
    results: Option<&Path>,
    inputs: &[(&str, &Path)],
    progress: &dyn crate::progress::Progress,
) -> Result<Processed, PipelineError> {
    let (tracks, offsets) = super::apply_clock_offsets(&rig, tracks, clock_offsets_us)?;
    let mut reconstruction = super::reconstruct(&rig, &tracks, options, progress)?;
    reconstruction.summary.clock_offsets_s = offsets;
    if let Some(dir) = results {
        super::files::write_reconstruction(&reconstruction, dir)?;
    }
    with_dynamics(
        (rig, reconstruction, Vec::new()),
        dynamics,
        results,
        inputs,
        progress,
    )
}

/// A run's rig, reconstruction and point tracks with their dynamics (written to
/// `results` when given): the [`Processed`] of every session but the demo.
fn with_dynamics(
    (rig, reconstruction, points): (crate::rig::Rig, super::Reconstruction, Vec<CameraPoints>),
    settings: &crate::dynamics::analysis::DynamicsSettings,
    results: Option<&Path>,
    inputs: &[(&str, &Path)],
    progress: &dyn crate::progress::Progress,
) -> Result<Processed, PipelineError> {
    let dynamics = dynamics_into(&reconstruction, &rig, settings, results, inputs, progress)?;
    Ok(Processed::of(rig, reconstruction, points, dynamics))
}

/// Runs a session's reconstruction — the demo or the files it names — and writes the
/// results to `results` when given. The workbench and `oscilens process` both call this.
pub fn process(
    session: &Session,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<Processed, PipelineError> {
    let Some(sync) = &session.settings.audio else {
        return process_synchronised(session, results, progress);
    };
    if matches!(
        session.input,
        SessionInput::Events { .. } | SessionInput::Demo
    ) {
        return Err(PipelineError::Session {
            what: "audio sync is for frame cameras; event cameras are synchronised by their events (the sync check)".into(),
        });
    }
    progress.update("audio sync", 0.0);
    let audio = super::audio_sync::audio_offsets(sync)?;
    let mut synchronised = session.clone();
    synchronised.settings.clock_offsets_us =
        super::audio_sync::merged_offsets(&session.settings.clock_offsets_us, &audio);
    let mut processed = process_synchronised(&synchronised, results, progress)?;
    processed.audio = Some(audio);
    Ok(processed)
}

/// [`process`] with the clock offsets as they are.
fn process_synchronised(
    session: &Session,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<Processed, PipelineError> {
    let options = session.settings.options()?;
    let processed = match &session.input {
        SessionInput::Demo => {
            let outcome = super::demo::run_demo(results, &options, &session.dynamics, progress)?;
            Processed {
                rig: outcome.recording.rig.clone(),
                reconstruction: outcome.reconstruction,
                demo: Some((outcome.recording.truth, outcome.errors)),
                tracking: None,
                points: Vec::new(),
                triangulation: None,
                dynamics: outcome.dynamics,
                rigid: None,
                platform: None,
                audio: None,
            }
        }
        SessionInput::Files {
            rig: rig_path,
            tracks: tracks_path,
        } => {
            let rig = crate::rig::Rig::read(rig_path)?;
            let tracks = crate::tracks::Tracks2d::read(tracks_path, &rig)?;
            let inputs = [
                ("rig", rig_path.as_path()),
                ("tracks", tracks_path.as_path()),
            ];
            let offsets = &session.settings.clock_offsets_us;
            let settings = (&options, &session.dynamics, offsets);
            reconstruct_into(rig, &tracks, settings, results, &inputs, progress)?
        }
        SessionInput::Frames {
            rig: rig_path,
            cameras,
        } => {
            let rig = crate::rig::Rig::read(rig_path)?;
            let mut inputs = Vec::new();
            for c in cameras {
                let camera = rig
                    .camera_index(&c.camera)
                    .ok_or_else(|| PipelineError::Session {
                        what: format!("camera {:?} of the session is not in the rig", c.camera),
                    })?;
                inputs.push(super::tracking::CameraFrames {
                    camera,
                    source: crate::frames::open(&c.frames)?,
                    corners_px: c.corners_px.map(|[u, v]| nalgebra::Vector2::new(u, v)),
                });
            }
            let tracking =
                super::tracking::track_grid_cameras(&rig, inputs, Default::default(), progress)?;
            let tracks_path = write_tracks(results, &rig, &tracking.tracks, Some(&tracking))?;
            // The recordings are named in the session; the tracks made from them and the
            // rig are the hashed inputs of the report.
            let mut inputs = vec![("rig", rig_path.as_path())];
            if let Some(p) = &tracks_path {
                inputs.push(("tracks", p.as_path()));
            }
            let offsets = &session.settings.clock_offsets_us;
            let settings = (&options, &session.dynamics, offsets);
            let mut processed =
                reconstruct_into(rig, &tracking.tracks, settings, results, &inputs, progress)?;
            processed.tracking = Some(tracking);
            processed
        }
        SessionInput::Events {
            rig: rig_path,
            cameras,
            tracker,
        } => {
            let rig = crate::rig::Rig::read(rig_path)?;
            let tracked =
                super::event_session::track_session_events(&rig, cameras, *tracker, progress)?;
            let tracks_path = write_tracks(
                results,
                &tracked.rig,
                &tracked.tracks,
                tracked.grid.as_ref(),
            )?;
            let mut inputs = vec![("rig", rig_path.as_path())];
            if let Some(p) = &tracks_path {
                inputs.push(("tracks", p.as_path()));
            }
            // The lags are applied to the events; no frame-camera offsets here.
            let settings = (&options, &session.dynamics, &Default::default());
            let mut processed = reconstruct_into(
                tracked.rig,
                &tracked.tracks,
                settings,
                results,
                &inputs,
                progress,
            )?;
            processed.tracking = tracked.grid;
            processed
        }
        SessionInput::Keypoints {
            rig: rig_path,
            cameras,
        } => {
            let rig = crate::rig::Rig::read(rig_path)?;
            let triangulate = super::triangulate::TriangulateOptions {
                reject_sigmas: options.reject_sigmas,
            };
            let k = super::keypoint_session::triangulate_session_keypoints(
                &rig,
                cameras,
                &session.settings,
                triangulate,
                progress,
            )?;
            let mut reconstruction = k.triangulation.as_reconstruction(&k.rig)?;
            reconstruction.summary.clock_offsets_s = k.clock_offsets_s.clone();
            let mut inputs = vec![("rig", rig_path.as_path())];
            let points_paths = match results {
                Some(dir) => {
                    super::triangulate::write_triangulation(&k.triangulation, dir)?;
                    write_camera_points(&k.points, dir, k.rig.fps)?
                }
                None => Vec::new(),
            };
            inputs.extend(points_paths.iter().map(|p| ("points", p.as_path())));
            Processed {
                triangulation: Some(k.triangulation.summary),
                ..with_dynamics(
                    (k.rig, reconstruction, k.points),
                    &session.dynamics,
                    results,
                    &inputs,
                    progress,
                )?
            }
        }
        SessionInput::Platform(input) => {
            let band = session.dynamics.bandpass;
            let run = super::platform_session::run_platform(
                input,
                &session.settings,
                band,
                results,
                progress,
            )?;
            let inputs = [
                ("rig", input.roi.rig.as_path()),
                ("pair", input.pair.as_path()),
            ];
            Processed {
                platform: Some(run.outcome),
                ..with_dynamics(
                    (run.rig, run.reconstruction, run.points),
                    &session.dynamics,
                    results,
                    &inputs,
                    progress,
                )?
            }
        }
        SessionInput::Target(input) => {
            let (m, reconstruction) = super::target_session::run_target(input, results, progress)?;
            let inputs = [("stereo", input.stereo.as_path())];
            return with_dynamics(
                (m.rig, reconstruction, Vec::new()),
                &session.dynamics,
                results,
                &inputs,
                progress,
            );
        }
        SessionInput::Resection(input) => {
            let reference = session
                .rigid
                .as_ref()
                .map(|r| r.reference)
                .unwrap_or_default();
            let run = super::resection_session::run_resection(
                input,
                &session.settings,
                reference,
                results,
                progress,
            )?;
            let inputs = [
                ("rig", input.rig.as_path()),
                ("targets", input.targets.as_path()),
            ];
            return Ok(Processed {
                rigid: Some(Ok(run.motion)),
                ..with_dynamics(
                    (run.rig, run.reconstruction, run.points),
                    &session.dynamics,
                    results,
                    &inputs,
                    progress,
                )?
            });
        }
    };
    let mut processed = processed;
    if let Some(rigid) = &session.rigid {
        progress.update("rigid body", 0.0);
        processed.rigid = Some(super::rigid_session::rigid_into(
            &processed.reconstruction,
            rigid,
            results,
        )?);
    }
    Ok(processed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn session_round_trips_and_rejects_bad_settings() {
        let mut s = Session::default();
        s.view.selected_markers = vec![3, 29];
        s.view.time_s = 0.125;
        s.input = SessionInput::Files {
            rig: "rig.json".into(),
            tracks: "tracks2d.csv".into(),
        };
        let path =
            std::env::temp_dir().join(format!("oscilens-session-{}.json", std::process::id()));
        s.write(&path).unwrap();
        assert_eq!(Session::read(&path).unwrap(), s);
        assert!(s.settings.options().is_ok());
        s.settings.reference = "rest:x".into();
        assert!(
            s.settings
                .options()
                .unwrap_err()
                .to_string()
                .contains("reference")
        );
        std::fs::write(&path, "{\"version\": 99, \"input\": {\"kind\": \"demo\"}}").unwrap();
        assert!(
            Session::read(&path)
                .unwrap_err()
                .to_string()
                .contains("newer")
        );
    }

    #[test]
    fn a_version_1_session_file_still_opens() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sessions/v1_frames.json");
        let s = Session::read(&path).unwrap();
        assert_eq!(s.version, 1);
        let SessionInput::Frames { rig, cameras } = &s.input else {
            panic!("a frames session: {:?}", s.input);
        };
        assert_eq!(rig, Path::new("rig.json"));
        assert_eq!(cameras[0].corners_px[2], [528.75, 400.5]);
        assert_eq!(cameras[1].points_px, [[320.5, 240.25]]);
        assert_eq!(s.input.cameras_without_clicks(), ["cam2"]);
        // What version 1 did not have takes its default.
        assert_eq!(s.settings.keypoints, KeypointSettings::default());
        assert!(s.settings.clock_offsets_us.is_empty());
        assert_eq!(s.view.selected_markers, [3]);
    }

    #[test]
    fn event_and_keypoint_sessions_round_trip() {
        let path =
            std::env::temp_dir().join(format!("oscilens-session-v2-{}.json", std::process::id()));
        for input in [
            SessionInput::Events {
                rig: "rig.json".into(),
                cameras: vec![CameraEventsInput {
                    camera: "cam2".into(),
                    recording: "cam2.aedat4".into(),
                    corners_px: [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]],
                    lag_us: 129.7,
                }],
                tracker: EventTracker::Frames {
                    frames: Default::default(),
                },
            },
            SessionInput::Keypoints {
                rig: "stereo_rig.json".into(),
                cameras: vec![CameraFramesInput {
                    camera: "left".into(),
                    frames: "left.avi".into(),
                    corners_px: [[0.0; 2]; 4],
                    points_px: vec![[10.0, 20.0]],
                }],
            },
        ] {
            let s = Session {
                input,
                ..Session::default()
            };
            s.write(&path).unwrap();
            assert_eq!(Session::read(&path).unwrap(), s);
        }
        // An events session without a tracker takes the moment tracker.
        std::fs::write(
            &path,
            r#"{"version": 2, "input": {"kind": "events", "rig": "r.json", "cameras": []}}"#,
        )
        .unwrap();
        let s = Session::read(&path).unwrap();
        assert!(matches!(
            s.input,
            SessionInput::Events {
                tracker: EventTracker::Moments { .. },
                ..
            }
        ));
        std::fs::remove_file(&path).unwrap();
    }
}
