//! The tracks of an event session ([`super::SessionInput::Events`]): every
//! camera's recording put on the reference clock by its sync lag, then the moment
//! tracker over all of them, or frames made from each one and the grid tracker with
//! the frames' start times aligned (`core::sync`).

use std::collections::BTreeMap;

use nalgebra::Vector2;

use super::{CameraEventsInput, EventTracker};
use crate::events::OpenOptions;
use crate::events::to_frames::{EventFrames, Timing};
use crate::pipeline::PipelineError;
use crate::pipeline::event_tracking::{CameraEvents, MomentOptions, track_event_cameras};
use crate::pipeline::tracking::{CameraFrames, GridTracking, track_grid_cameras};
use crate::progress::Progress;
use crate::rig::Rig;
use crate::tracks::Tracks2d;

/// What an event session's tracking made.
#[derive(Debug, Clone)]
pub struct EventSessionTracks {
    /// The rig, its frame rate the tracks' sample rate.
    pub rig: Rig,
    /// Every camera's tracks, their times on the reference clock (s; the first
    /// camera's clock with its lag): sample k at `tracks.t_s[k]`.
    pub tracks: Tracks2d,
    /// The grid tracker's quality per camera (frames made from events).
    pub grid: Option<GridTracking>,
    /// Per camera, the markers the moment tracker did not see (too little motion).
    pub unseen: Vec<(String, Vec<usize>)>,
}

/// Each camera's index in the rig; a name not in it is an error naming it.
fn camera_indices(rig: &Rig, cameras: &[CameraEventsInput]) -> Result<Vec<usize>, PipelineError> {
    if cameras.is_empty() {
        return Err(PipelineError::Session {
            what: "the session names no event camera".into(),
        });
    }
    cameras
        .iter()
        .map(|c| {
            rig.camera_index(&c.camera)
                .ok_or_else(|| PipelineError::Session {
                    what: format!("camera {:?} of the session is not in the rig", c.camera),
                })
        })
        .collect()
}

fn corners(c: &CameraEventsInput) -> [Vector2<f64>; 4] {
    c.corners_px.map(|[u, v]| Vector2::new(u, v))
}

/// Tracks an event session's cameras with its tracker.
pub fn track_session_events(
    rig: &Rig,
    cameras: &[CameraEventsInput],
    tracker: EventTracker,
    progress: &dyn Progress,
) -> Result<EventSessionTracks, PipelineError> {
    let indices = camera_indices(rig, cameras)?;
    if let Some(c) = cameras.iter().find(|c| !c.lag_us.is_finite()) {
        return Err(PipelineError::Session {
            what: format!(
                "camera {}: a lag of {} µs is not a number",
                c.camera, c.lag_us
            ),
        });
    }
    match tracker {
        EventTracker::Moments {
            rate_hz,
            margin_px,
            drift_window_s,
            threshold,
        } => {
            let inputs: Vec<CameraEvents> = cameras
                .iter()
                .zip(&indices)
                .map(|(c, &camera)| CameraEvents {
                    camera,
                    path: c.recording.clone(),
                    corners_px: corners(c),
                    shift_us: -c.lag_us.round() as i64,
                })
                .collect();
            let options = MomentOptions {
                rate_hz,
                margin_px,
                drift_window_s,
                threshold,
                open: OpenOptions::default(),
            };
            let mut tracked = track_event_cameras(rig, &inputs, options, progress)?;
            let start_s = tracked.start_us as f64 * 1e-6;
            tracked.tracks.t_s.iter_mut().for_each(|t| *t += start_s);
            let mut rig = rig.clone();
            rig.fps = rate_hz;
            Ok(EventSessionTracks {
                rig,
                tracks: tracked.tracks,
                grid: None,
                unseen: tracked
                    .per_camera
                    .into_iter()
                    .map(|(name, _, unseen)| (name, unseen))
                    .collect(),
            })
        }
        EventTracker::Frames { frames } => {
            let Timing::FixedRate { rate_hz, .. } = frames.timing else {
                return Err(PipelineError::Session {
                    what: "frames made from events for the grid tracker must come at a fixed rate (not every N events): the cameras' frames are aligned in time".into(),
                });
            };
            let mut rig = rig.clone();
            rig.fps = rate_hz;
            let mut inputs = Vec::new();
            let mut starts_us = Vec::new();
            for (c, &camera) in cameras.iter().zip(&indices) {
                let source = EventFrames::open(&c.recording, OpenOptions::default(), frames)?;
                let first = source
                    .frame_time_us(0)
                    .ok_or_else(|| PipelineError::Session {
                        what: format!(
                            "{}: the recording is shorter than one frame window",
                            c.recording.display()
                        ),
                    })?;
                starts_us.push(first as f64 - c.lag_us);
                inputs.push(CameraFrames {
                    camera,
                    source: Box::new(source),
                    corners_px: corners(c),
                });
            }
            let grid = track_grid_cameras(&rig, inputs, Default::default(), progress)?;
            // Camera k's frame f was made at starts[k] + f/rate on the reference clock.
            let offsets: BTreeMap<String, f64> = cameras
                .iter()
                .zip(&starts_us)
                .map(|(c, s)| (c.camera.clone(), s - starts_us[0]))
                .collect();
            let (mut tracks, _) =
                crate::pipeline::apply_clock_offsets(&rig, &grid.tracks, &offsets)?;
            let start_s = starts_us[0] * 1e-6;
            tracks.t_s.iter_mut().for_each(|t| *t += start_s);
            Ok(EventSessionTracks {
                rig,
                tracks,
                grid: Some(grid),
                unseen: Vec::new(),
            })
        }
    }
}
