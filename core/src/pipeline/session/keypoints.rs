//! Keypoints to 3-D ([`crate::pipeline::session::SessionInput::Keypoints`]): each camera's
//! picked points tracked through its frames (Lucas–Kanade, `track::keypoint`), the
//! frame cameras' clock offsets applied, then every point of every frame triangulated
//! from the cameras that see it (`triangulate`): keypoint k of every camera is marker
//! k of `trajectories.csv`; a keypoint lost or seen by one camera only in a frame is
//! missing there.

use std::collections::BTreeMap;

use nalgebra::Vector2;

use super::points::{CameraPoints, track_camera_points};
use super::{CameraFramesInput, SessionSettings};
use crate::pipeline::PipelineError;
use crate::pipeline::triangulate::{TriangulateOptions, Triangulation, triangulate_tracks};
use crate::progress::Progress;
use crate::rig::Rig;
use crate::tracks::{MarkerObservation, Tracks2d};

/// What a keypoint session made.
#[derive(Debug, Clone)]
pub struct KeypointTriangulation {
    /// The session's cameras, in its order, each with its pose.
    pub rig: Rig,
    /// Each camera's 2-D tracks.
    pub points: Vec<CameraPoints>,
    /// The 3-D points.
    pub triangulation: Triangulation,
    /// Clock offsets applied (s by camera).
    pub clock_offsets_s: BTreeMap<String, f64>,
}

fn bad(what: String) -> PipelineError {
    PipelineError::Session { what }
}

/// The rig of the session's cameras, in its order; each must be in `rig` with a pose,
/// two or more of them, with the same number of points picked.
pub fn keypoint_rig(rig: &Rig, cameras: &[CameraFramesInput]) -> Result<Rig, PipelineError> {
    if cameras.len() < 2 {
        return Err(bad(format!(
            "keypoints are triangulated from two or more cameras; the session has {}{}",
            cameras.len(),
            cameras
                .first()
                .map_or(String::new(), |c| format!(" ({})", c.camera))
        )));
    }
    let mut used = rig.clone();
    used.cameras.clear();
    for c in cameras {
        let camera = rig
            .camera_index(&c.camera)
            .map(|k| &rig.cameras[k])
            .ok_or_else(|| {
                bad(format!(
                    "camera {:?} of the session is not in the rig",
                    c.camera
                ))
            })?;
        if camera.pose.is_none() {
            return Err(bad(format!(
                "camera {} has no pose in the rig: keypoints are triangulated from cameras with known poses (a stereo file through `oscilens rig`, or a grid reconstruction)",
                c.camera
            )));
        }
        used.cameras.push(camera.clone());
    }
    let first = &cameras[0];
    if first.points_px.is_empty() {
        return Err(bad(format!("{}: no keypoints picked", first.camera)));
    }
    if let Some(c) = cameras
        .iter()
        .find(|c| c.points_px.len() != first.points_px.len())
    {
        return Err(bad(format!(
            "{} has {} keypoints picked, {} has {}: pick the same points, in the same order, in every camera",
            c.camera,
            c.points_px.len(),
            first.camera,
            first.points_px.len()
        )));
    }
    Ok(used)
}

/// The cameras' point tracks as one set of tracks (camera k of the session = camera k
/// of `rig`), frame f at f/fps; lost points are left out. Frames beyond the shortest
/// camera's are dropped.
pub fn tracks_of_points(points: &[CameraPoints], fps: f64) -> Tracks2d {
    let frames = points.iter().map(|c| c.tracks.len()).min().unwrap_or(0);
    let mut tracks = Tracks2d::default();
    for f in 0..frames {
        tracks.set_time(f, f as f64 / fps);
    }
    for (k, c) in points.iter().enumerate() {
        for (f, frame) in c.tracks.iter().take(frames).enumerate() {
            for (j, p) in frame.iter().enumerate().filter(|(_, p)| !p.lost) {
                tracks.observations.push(MarkerObservation {
                    frame: f as u32,
                    camera: k as u16,
                    marker: j as u32,
                    pixel: Vector2::new(p.pixel.x, p.pixel.y),
                });
            }
        }
    }
    tracks
}

/// Tracks (with the session's keypoint settings) and triangulates a keypoint session's
/// cameras, the frame cameras' clock offsets applied in between.
pub fn triangulate_session_keypoints(
    rig: &Rig,
    cameras: &[CameraFramesInput],
    settings: &SessionSettings,
    options: TriangulateOptions,
    progress: &dyn Progress,
) -> Result<KeypointTriangulation, PipelineError> {
    let rig = keypoint_rig(rig, cameras)?;
    let picked: Vec<&CameraFramesInput> = cameras.iter().collect();
    let points = track_camera_points(&picked, settings.keypoints.options(), progress)?;
    let tracks = tracks_of_points(&points, rig.fps);
    let (tracks, clock_offsets_s) =
        crate::pipeline::apply_clock_offsets(&rig, &tracks, &settings.clock_offsets_us)?;
    let markers = cameras[0].points_px.len();
    let triangulation = triangulate_tracks(&rig, &tracks, markers, options, progress)?;
    Ok(KeypointTriangulation {
        rig,
        points,
        triangulation,
        clock_offsets_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(name: &str, points: usize) -> CameraFramesInput {
        CameraFramesInput {
            camera: name.into(),
            frames: format!("{name}.avi").into(),
            corners_px: [[0.0; 2]; 4],
            points_px: vec![[100.0, 100.0]; points],
        }
    }

    #[test]
    fn bad_keypoint_sessions_say_what_is_wrong() {
        let rec = crate::synth::synthesize(&crate::synth::SynthOptions {
            frames: 1,
            ..Default::default()
        })
        .unwrap();
        let posed = &rec.true_rig;
        let message = |rig: &Rig, cameras: &[CameraFramesInput]| {
            keypoint_rig(rig, cameras).unwrap_err().to_string()
        };
        let one = message(posed, &[camera("cam1", 3)]);
        assert!(
            one.contains("two or more cameras") && one.contains("cam1"),
            "{one}"
        );
        let unposed = message(&rec.rig, &[camera("cam1", 3), camera("cam2", 3)]);
        assert!(unposed.contains("cam1 has no pose"), "{unposed}");
        let counts = message(posed, &[camera("cam1", 3), camera("cam2", 2)]);
        assert!(
            counts.contains("cam2 has 2") && counts.contains("cam1 has 3"),
            "{counts}"
        );
        let stranger = message(posed, &[camera("cam1", 3), camera("cam9", 3)]);
        assert!(stranger.contains("\"cam9\""), "{stranger}");
        let used = keypoint_rig(posed, &[camera("cam3", 1), camera("cam1", 1)]).unwrap();
        let names: Vec<&str> = used.cameras.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["cam3", "cam1"]);
    }
}
