//! The binocular method as a session: one marker in the two views of a stereo camera
//! (two recordings, or the views of one side-by-side recording), clicked in each
//! view's first frame, followed and triangulated by [`super::binocular`]; the
//! marker's 3-D history (the left camera's frame, mm) is the session's trajectories,
//! for the views and the results layer.

use std::path::{Path, PathBuf};

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::PipelineError;
use super::binocular::{TargetMeasurement, TargetSettings, measure_target};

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
