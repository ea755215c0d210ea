//! The natural keypoints of a session's cameras, tracked against each camera's first
//! frame, and their `points_<camera>.csv` files.

use std::path::{Path, PathBuf};

use super::{CameraFramesInput, Session, SessionInput};
use crate::pipeline::PipelineError;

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
    crate::pipeline::files::ensure_dir(dir)?;
    points
        .iter()
        .map(|c| {
            let path = dir.join(format!("points_{}.csv", c.camera));
            crate::pipeline::tracking::write_points(&path, &c.tracks, fps)?;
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
            let tracks =
                crate::pipeline::tracking::track_points(&mut source, &points, options, progress)?;
            Ok(CameraPoints {
                camera: c.camera.clone(),
                tracks,
            })
        })
        .collect()
}
