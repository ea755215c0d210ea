//! The session file: everything a user set in the workbench — inputs, settings, the
//! view and the selection — so that the CLI (`oscilens process`) and a later GUI
//! session see exactly the same. JSON, versioned, human-readable, written atomically.

pub mod events;
pub mod inputs;
pub mod keypoints;
pub mod platform;
pub mod points;
pub mod resection;
pub mod rigid;
pub mod run;
pub mod target;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::pipeline::{PipelineError, ReconstructOptions, Reference, RobustLoss};
use crate::report::write_atomic;
pub use inputs::{
    CameraEventsInput, CameraFramesInput, EventTracker, PairInput, PlatformInput, ResectionInput,
    SessionInput, TargetInput, TargetView,
};

/// Version written by this build; older versions are read where they are compatible.
/// Version 2 added the `events` and `keypoints` inputs; a version-1 file reads as it is.
pub const SESSION_VERSION: u32 = 2;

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
    pub audio: Option<crate::pipeline::audio_sync::AudioSync>,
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
    pub rigid: Option<rigid::RigidSettings>,
    /// Folder of the results (`trajectories.csv`, `summary.json`, …), once written.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub results: Option<PathBuf>,
    /// The view.
    #[serde(default)]
    pub view: ViewState,
    /// The new-measurement flow's plan, while and after it is made (the workbench
    /// reopens the flow with it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan: Option<crate::pipeline::plan::MeasurementPlan>,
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
        let text = crate::text::read_text(path).map_err(|source| PipelineError::Io {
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
        session.check().map_err(|what| PipelineError::Session {
            what: format!("{name}: {what}"),
        })?;
        Ok(session)
    }

    /// What no session can hold: clock offsets not finite or beyond an hour, a view
    /// that cannot be drawn (a time before 0, a magnification or distance that is not
    /// positive); named by their key.
    fn check(&self) -> Result<(), String> {
        const HOUR_US: f64 = 3.6e9;
        if let Some((camera, v)) = self
            .settings
            .clock_offsets_us
            .iter()
            .find(|(_, v)| !(v.abs() <= HOUR_US))
        {
            return Err(format!(
                "settings.clock_offsets_us.{camera}: {} µs is beyond an hour ({HOUR_US:e} µs): cameras of one recording are not that far apart",
                crate::text::shown(*v)
            ));
        }
        let v = &self.view;
        for (key, value, ok) in [
            ("time_s", v.time_s, v.time_s >= 0.0),
            ("magnification", v.magnification, v.magnification > 0.0),
            ("distance_mm", v.distance_mm, v.distance_mm > 0.0),
        ] {
            if !(ok && value.abs() <= crate::rig::MAX_COORDINATE_MM) {
                return Err(format!(
                    "view.{key}: {} is not a {}",
                    crate::text::shown(value),
                    if key == "time_s" {
                        "time (s, 0 or more)"
                    } else {
                        "positive number"
                    }
                ));
            }
        }
        Ok(())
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
        // Clock offsets and a view that cannot be right are refused as the file is read.
        let mut far = s.clone();
        far.settings.clock_offsets_us.insert("cam2".into(), 1e12);
        far.write(&path).unwrap();
        let e = Session::read(&path).unwrap_err().to_string();
        assert!(
            e.contains("settings.clock_offsets_us.cam2: 1e12 µs is beyond an hour"),
            "{e}"
        );
        let mut flat = s.clone();
        flat.view.magnification = 0.0;
        flat.write(&path).unwrap();
        let e = Session::read(&path).unwrap_err().to_string();
        assert!(
            e.contains("view.magnification: 0 is not a positive number"),
            "{e}"
        );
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
