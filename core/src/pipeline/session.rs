//! The session file: everything a user set in the workbench — inputs, settings, the
//! view and the selection — so that the CLI (`oscilens process`) and a later GUI
//! session see exactly the same. JSON, versioned, human-readable, written atomically.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{PipelineError, ReconstructOptions, Reference, RobustLoss};
use crate::report::write_atomic;

/// Version written by this build; older versions are read where they are compatible.
pub const SESSION_VERSION: u32 = 1;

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
    /// The cameras of a frames session whose corners are not clicked yet.
    pub fn cameras_without_clicks(&self) -> Vec<&str> {
        match self {
            Self::Frames { cameras, .. } => cameras
                .iter()
                .filter(|c| !c.has_corner_clicks())
                .map(|c| c.camera.as_str())
                .collect(),
            _ => Vec::new(),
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

/// Tracks the picked keypoints of every camera of a frames session that has some,
/// one camera per core, against each camera's first frame; writes
/// `points_<camera>.csv` to `results` when given (times from the rig's frame rate).
pub fn track_session_points(
    session: &Session,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<Vec<CameraPoints>, PipelineError> {
    use rayon::prelude::*;
    let SessionInput::Frames { rig, cameras } = &session.input else {
        return Err(PipelineError::Session {
            what: "keypoints are tracked in a session of camera frames".into(),
        });
    };
    let rig = crate::rig::Rig::read(rig)?;
    let picked: Vec<&CameraFramesInput> =
        cameras.iter().filter(|c| !c.points_px.is_empty()).collect();
    if picked.is_empty() {
        return Err(PipelineError::Session {
            what: "no camera has keypoints picked".into(),
        });
    }
    let out: Vec<CameraPoints> = picked
        .par_iter()
        .map(|c| {
            let mut source = crate::frames::open(&c.frames)?;
            let points: Vec<nalgebra::Vector2<f64>> = c
                .points_px
                .iter()
                .map(|[u, v]| nalgebra::Vector2::new(*u, *v))
                .collect();
            let tracks =
                super::tracking::track_points(&mut source, &points, Default::default(), progress)?;
            Ok(CameraPoints {
                camera: c.camera.clone(),
                tracks,
            })
        })
        .collect::<Result<_, PipelineError>>()?;
    if let Some(dir) = results {
        super::files::ensure_dir(dir)?;
        for c in &out {
            let path = dir.join(format!("points_{}.csv", c.camera));
            super::tracking::write_points(&path, &c.tracks, rig.fps)?;
        }
    }
    Ok(out)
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
    /// Folder of the results (`trajectories.csv`, `summary.json`, …), once written.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub results: Option<PathBuf>,
    /// The view.
    #[serde(default)]
    pub view: ViewState,
}

impl Default for Session {
    fn default() -> Self {
        Self {
            version: SESSION_VERSION,
            input: SessionInput::Demo,
            settings: Default::default(),
            dynamics: Default::default(),
            results: None,
            view: Default::default(),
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
    /// The dynamics of the trajectories and the report's figures, or why they could
    /// not be made (the reconstruction stands either way).
    pub dynamics: Result<super::dynamics::DynamicsOutcome, String>,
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
    progress.update("dynamics", 0.0);
    let dynamics = super::dynamics::run_dynamics(&reconstruction, &rig, dynamics, results, inputs)
        .map_err(|e| super::error_chain(&e));
    if let (Err(why), Some(dir)) = (&dynamics, results) {
        crate::dynamics::files::write_not_run(dir, why)?;
    }
    Ok(Processed {
        rig,
        reconstruction,
        demo: None,
        tracking: None,
        dynamics,
    })
}

/// Runs a session's reconstruction — the demo or the files it names — and writes the
/// results to `results` when given. The workbench and `oscilens process` both call this.
pub fn process(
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
                dynamics: outcome.dynamics,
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
            if let Some(dir) = results {
                super::files::ensure_dir(dir)?;
                tracking.tracks.write(&dir.join("tracks2d.csv"), &rig)?;
                let path = dir.join("tracking_quality.csv");
                crate::track::quality::write_quality(&path, &tracking.quality).map_err(
                    |source| PipelineError::Io {
                        path: path.display().to_string(),
                        source,
                    },
                )?;
            }
            // The recordings are named in the session; the tracks made from them and the
            // rig are the hashed inputs of the report.
            let tracks_path = results.map(|d| d.join("tracks2d.csv"));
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
    };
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
}
