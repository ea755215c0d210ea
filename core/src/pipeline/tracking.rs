//! The tracking steps, streaming one frame at a time with progress and cancel: the
//! grid tracker over one camera's frame source, merging one camera's tracks into
//! `tracks2d.csv` (rows of the other cameras are kept); the keypoint tracker and the
//! subset (DIC) tracker writing `points.csv` (a row per point and frame with its status,
//! [`crate::tracks`]); the frame times of a recording.

use std::path::Path;

use nalgebra::Vector2;

use super::PipelineError;
use crate::frames::FrameSource;
use crate::progress::Progress;
use crate::rig::Rig;
use crate::track::grid::{GridTracker, GridTrackerOptions, Rejection};
use crate::track::keypoint::{KeypointOptions, KeypointTracker, PointTrack};
use crate::track::quality::TrackQuality;
use crate::track::subset::{SubsetOptions, SubsetStatus, SubsetTrack, SubsetTracker};
use crate::tracks::{MarkerObservation, PointRow, PointsWriter, Tracks2d};

/// One camera's grid tracks.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraTracks {
    /// Every marker found in every frame.
    pub observations: Vec<MarkerObservation>,
    /// Found fraction, mean NCC and loss events per marker.
    pub quality: TrackQuality,
}

/// The tracker's options for frames of `source`: in frames made from events a marker's
/// rim is not an optical edge the same all round (runs of events, anchored levels), so
/// the spot check, which compares the rim with itself, is off there.
fn for_source(options: GridTrackerOptions, source: &dyn FrameSource) -> GridTrackerOptions {
    if source.made_from_events() {
        GridTrackerOptions {
            max_spot_shift_px: f64::INFINITY,
            ..options
        }
    } else {
        options
    }
}

/// Tracks the marker grid through every frame of `source`, seen by camera `camera` of
/// the rig, from the pixel positions of its four corner markers in the first frame.
pub fn track_grid(
    rig: &Rig,
    camera: usize,
    source: &mut dyn FrameSource,
    corners_px: [Vector2<f64>; 4],
    options: GridTrackerOptions,
    progress: &dyn Progress,
) -> Result<CameraTracks, PipelineError> {
    let rc = rig_camera(rig, camera)?;
    let (w, h) = source.size();
    if (w, h) != (rc.width as usize, rc.height as usize) {
        return Err(PipelineError::Session {
            what: format!(
                "camera {}: frames are {w}×{h} px, the rig says {}×{} px",
                rc.name, rc.width, rc.height
            ),
        });
    }
    let mut tracker = GridTracker::new(&rig.grid, corners_px, for_source(options, source))?;
    let frames = source.frames();
    let stage = format!("tracking {}", rc.name);
    let mut out = Vec::new();
    let mut quality = TrackQuality::new(rig.grid.markers());
    let readers = crate::frames::ahead::default_readers();
    let dark = rig.grid.dark_markers.then(|| source.bit_depth());
    crate::frames::ahead::for_each_frame(source, 0..frames, readers, |f, mut img| {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled);
        }
        if let Some(depth) = dark {
            crate::frames::invert(&mut img, depth);
        }
        let result = tracker.track(&img.view());
        quality.record(result.ncc.iter().copied());
        quality.record_spotted(result.rejected.iter().map(|r| *r == Some(Rejection::Spot)));
        out.extend(result.pixels.iter().enumerate().filter_map(|(j, p)| {
            p.map(|pixel| MarkerObservation {
                frame: f as u32,
                camera: camera as u16,
                marker: j as u32,
                pixel,
            })
        }));
        if f.is_multiple_of(16) || f + 1 == frames {
            progress.update(&stage, (f + 1) as f64 / frames as f64);
        }
        Ok(())
    })?;
    if out.is_empty() && frames > 0 {
        let (seen, other, flag) = if rig.grid.dark_markers {
            (
                "dark markers on a light face",
                "bright on a dark face",
                "false",
            )
        } else {
            (
                "bright markers on a dark face",
                "dark on a light face",
                "true",
            )
        };
        return Err(PipelineError::Session {
            what: format!(
                "camera {}: the grid tracker found no marker in any of the {frames} frames near the clicked corners; the rig says {seen}: if they are {other}, set \"dark_markers\": {flag} in the rig's grid (oscilens rig --dark-markers; the workbench's target step), or check the corner clicks",
                rc.name
            ),
        });
    }
    Ok(CameraTracks {
        observations: out,
        quality,
    })
}

/// Writes `path` with `observations` as the tracks of camera `camera`, keeping the
/// other cameras' rows of an existing file; frame times from the rig's frame rate.
pub fn merge_camera_tracks(
    path: &Path,
    rig: &Rig,
    camera: usize,
    observations: Vec<MarkerObservation>,
    frames: usize,
) -> Result<Tracks2d, PipelineError> {
    let mut tracks = if path.exists() {
        Tracks2d::read(path, rig)?
    } else {
        Tracks2d::default()
    };
    tracks.observations.retain(|o| o.camera as usize != camera);
    tracks.observations.extend(observations);
    tracks
        .observations
        .sort_by_key(|o| (o.frame, o.camera, o.marker));
    for f in 0..frames {
        if tracks.t_s.get(f).is_none_or(|t| t.is_nan()) {
            tracks.set_time(f, f as f64 / rig.fps);
        }
    }
    tracks.write(path, rig)?;
    Ok(tracks)
}

pub use crate::tracks::POINTS_HEADER;

/// Tracks user-picked points (px, in the first frame) through every frame of `source`
/// against the first frame; per frame and point, the track (lost ones flagged).
pub fn track_points(
    source: &mut dyn FrameSource,
    points: &[Vector2<f64>],
    options: KeypointOptions,
    progress: &dyn Progress,
) -> Result<Vec<Vec<PointTrack>>, PipelineError> {
    let frames = source.frames();
    let reference = source.read(0)?;
    let mut tracker = KeypointTracker::new(&reference.view(), points, options)?;
    let mut out = Vec::with_capacity(frames);
    for f in 0..frames {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled);
        }
        let img = if f == 0 {
            reference.clone()
        } else {
            source.read(f)?
        };
        out.push(tracker.track(&img.view()));
        if f.is_multiple_of(16) || f + 1 == frames {
            progress.update("tracking points", (f + 1) as f64 / frames as f64);
        }
    }
    Ok(out)
}

/// Writes `points.csv` of the keypoint tracker's tracks, times from `fps`.
pub fn write_points(
    path: &Path,
    tracks: &[Vec<PointTrack>],
    fps: f64,
) -> Result<(), PipelineError> {
    let mut out = PointsWriter::create(path)?;
    for (f, frame) in tracks.iter().enumerate() {
        let rows: Vec<PointRow> = frame.iter().map(keypoint_row).collect();
        out.frame(f, f as f64 / fps, &rows)?;
    }
    Ok(out.commit()?)
}

/// A keypoint track as a row of `points.csv`.
fn keypoint_row(t: &PointTrack) -> PointRow {
    let status = if !t.lost {
        SubsetStatus::Ok
    } else if t.fb_error_px.is_finite() && t.quality > 0.0 {
        SubsetStatus::FbError
    } else {
        SubsetStatus::Zncc
    };
    PointRow {
        pixel: (!t.lost).then_some(t.pixel),
        zncc: t.quality,
        iterations: None,
        sigma_px: None,
        status,
    }
}

/// A subset track as a row of `points.csv`.
pub(super) fn subset_row(t: &SubsetTrack) -> PointRow {
    PointRow {
        pixel: t.pixel,
        zncc: t.zncc,
        iterations: Some(t.iterations),
        sigma_px: Some(t.sigma_px),
        status: t.status,
    }
}

/// The time (s) of every frame of `source`: from the recording's own frame times, or
/// from `fps` (frames/s) when given — with a warning when it disagrees with the
/// recording's rate by more than 0.1 %. A recording without a rate and no `fps` is an
/// error: a time axis is never made up.
pub fn recording_times(
    source: &dyn FrameSource,
    fps: Option<f64>,
    what: &str,
) -> Result<(Vec<f64>, Option<String>), PipelineError> {
    let frames = source.frames();
    match (fps, source.fps()) {
        (Some(f), _) if !(f > 0.0 && f.is_finite()) => Err(PipelineError::Session {
            what: format!("{what}: a frame rate of {f} frames/s: it must be positive"),
        }),
        (Some(f), own) => {
            let warning = own.filter(|o| ((o - f) / o).abs() > 1e-3).map(|o| {
                format!(
                    "{what}: the recording says {o} frames/s; the times use the {f} frames/s given"
                )
            });
            Ok(((0..frames).map(|i| i as f64 / f).collect(), warning))
        }
        (None, Some(_)) => {
            let times: Option<Vec<f64>> = (0..frames)
                .map(|i| source.frame_time_s(i).filter(|t| t.is_finite()))
                .collect();
            times.map(|t| (t, None)).ok_or_else(|| PipelineError::Session {
                what: format!(
                    "{what}: the recording does not give every frame's time; give the frame rate (--fps, frames/s)"
                ),
            })
        }
        (None, None) => Err(PipelineError::Session {
            what: format!(
                "{what}: the recording does not say its frame rate (an image folder has none); give it (--fps, frames/s)"
            ),
        }),
    }
}

/// What [`track_subset_points`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct PointsSummary {
    /// Frames tracked.
    pub frames: usize,
    /// Points.
    pub points: usize,
    /// Per point, the frames where it was kept.
    pub kept: Vec<usize>,
    /// Per status, how many (point, frame) rows have it.
    pub statuses: std::collections::BTreeMap<&'static str, usize>,
}

/// Tracks `points` (px in the first frame) through every frame of `source` with the
/// subset tracker and writes `points.csv` to `out` a frame at a time, times from
/// `times` (s, one per frame).
pub fn track_subset_points(
    source: &mut dyn FrameSource,
    points: &[Vector2<f64>],
    options: SubsetOptions,
    times: &[f64],
    out: &Path,
    progress: &dyn Progress,
) -> Result<PointsSummary, PipelineError> {
    let frames = source.frames();
    if times.len() != frames {
        return Err(PipelineError::Session {
            what: format!("{} frame times for {frames} frames", times.len()),
        });
    }
    let reference = source.read(0)?;
    let mut tracker = SubsetTracker::new(&reference.view(), points, options)?;
    let mut writer = PointsWriter::create(out)?;
    let mut summary = PointsSummary {
        frames,
        points: points.len(),
        kept: vec![0; points.len()],
        statuses: Default::default(),
    };
    let readers = crate::frames::ahead::default_readers();
    // The rows are written on a thread of their own while the next frame is tracked.
    let (send, receive) = std::sync::mpsc::sync_channel::<(usize, Vec<PointRow>)>(4);
    std::thread::scope(|scope| {
        let written = scope.spawn(move || -> Result<PointsWriter, PipelineError> {
            for (f, rows) in receive {
                writer.frame(f, times[f], &rows)?;
            }
            Ok(writer)
        });
        let tracked = crate::frames::ahead::for_each_frame(source, 0..frames, readers, |f, img| {
            if progress.cancelled() {
                return Err(PipelineError::Cancelled);
            }
            let tracks = tracker.track(&img.view());
            for (k, t) in tracks.iter().enumerate() {
                *summary.statuses.entry(t.status.name()).or_default() += 1;
                if t.status == SubsetStatus::Ok {
                    summary.kept[k] += 1;
                }
            }
            let rows: Vec<PointRow> = tracks.iter().map(subset_row).collect();
            progress.update("tracking points", (f + 1) as f64 / frames as f64);
            // A closed channel means the writer failed: its error is the one given.
            send.send((f, rows)).map_err(|_| PipelineError::Session {
                what: "the points writer stopped".into(),
            })
        });
        drop(send);
        let writer = written.join().expect("the points writer does not panic")?;
        tracked?;
        writer.commit()?;
        Ok(summary)
    })
}

/// The rig's camera `camera`, or the error that names it.
pub(super) fn rig_camera(
    rig: &Rig,
    camera: usize,
) -> Result<&crate::rig::RigCamera, PipelineError> {
    rig.cameras
        .get(camera)
        .ok_or_else(|| PipelineError::Session {
            what: format!("camera {camera} of a rig of {}", rig.cameras.len()),
        })
}

/// One camera's input to [`track_grid_cameras`].
pub struct CameraFrames {
    /// Camera index in the rig.
    pub camera: usize,
    /// Its frames.
    pub source: Box<dyn FrameSource>,
    /// Its four corner clicks in the first frame (px).
    pub corners_px: [Vector2<f64>; 4],
}

/// Every camera's grid tracks, merged.
#[derive(Debug, Clone, PartialEq)]
pub struct GridTracking {
    /// The tracks of every camera.
    pub tracks: Tracks2d,
    /// Each camera's name and track quality, in the order given.
    pub quality: Vec<(String, TrackQuality)>,
}

/// Tracks every camera's frames in parallel (one camera per core) into one set of
/// tracks, times from the rig's frame rate; the first error stops the rest.
pub fn track_grid_cameras(
    rig: &Rig,
    cameras: Vec<CameraFrames>,
    options: GridTrackerOptions,
    progress: &dyn Progress,
) -> Result<GridTracking, PipelineError> {
    use rayon::prelude::*;
    let frames = cameras.iter().map(|c| c.source.frames()).max().unwrap_or(0);
    let names: Vec<String> = cameras
        .iter()
        .map(|c| {
            rig.cameras
                .get(c.camera)
                .map_or(String::new(), |rc| rc.name.clone())
        })
        .collect();
    let per_camera: Vec<CameraTracks> = cameras
        .into_par_iter()
        .map(|mut c| {
            track_grid(
                rig,
                c.camera,
                c.source.as_mut(),
                c.corners_px,
                options,
                progress,
            )
        })
        .collect::<Result<_, _>>()?;
    let mut tracks = Tracks2d::default();
    for f in 0..frames {
        tracks.set_time(f, f as f64 / rig.fps);
    }
    let mut quality = Vec::with_capacity(per_camera.len());
    for (name, c) in names.into_iter().zip(per_camera) {
        tracks.observations.extend(c.observations);
        quality.push((name, c.quality));
    }
    tracks
        .observations
        .sort_by_key(|o| (o.frame, o.camera, o.marker));
    Ok(GridTracking { tracks, quality })
}
