//! Marker tracks straight from event recordings by the moment tracker
//! ([`crate::track::event_moments`]): every camera's events are streamed once (one
//! camera per core, progress and cancel per chunk), each marker's moment is sampled
//! at a fixed rate, the full contrast is pooled over the cameras (a camera that sees
//! the motion foreshortened may have no pixel that swept it), and the moments become
//! pixel positions, each marker's linear drift removed.

use std::path::PathBuf;

use nalgebra::Vector2;

use super::PipelineError;
use super::recordings::pump;
use super::tracking::rig_camera;
use crate::events::{self, EventSource, OpenOptions};
use crate::progress::Progress;
use crate::rig::Rig;
use crate::track::event_moments::{
    MomentMarker, MomentTracker, centre_on_events, effective_area, full_contrast, marker_track,
    markers_from_corners, markers_refitted,
};

/// Events a marker's window needs before it is centred on them.
const MIN_CENTRING_EVENTS: u64 = 50;
use crate::tracks::{MarkerObservation, Tracks2d};

/// One camera's input to [`track_event_cameras`].
#[derive(Debug, Clone, PartialEq)]
pub struct CameraEvents {
    /// Camera index in the rig.
    pub camera: usize,
    /// Its event recording.
    pub path: PathBuf,
    /// Its four corner markers' pixel positions at the recording's start (px).
    pub corners_px: [Vector2<f64>; 4],
    /// Added to each of its timestamps to put it on the reference clock (µs): the
    /// sync check's offset of this camera, negated.
    pub shift_us: i64,
}

/// How the moment tracker samples and scales.
#[derive(Debug, Clone, Copy)]
pub struct MomentOptions {
    /// Samples per second.
    pub rate_hz: f64,
    /// Window margin around each marker's outline (px): more than the motion.
    pub margin_px: f64,
    /// Window (s) of the moving average taken off each track after its line, when the
    /// recording is longer than twice it (0 = none): the counts' slow wander.
    pub drift_window_s: f64,
    /// The sensors' nominal contrast threshold (log intensity), for the rim
    /// correction of the markers' areas only (a 50 % error moves the result ~3 %).
    pub threshold: f64,
    /// How the recordings are read.
    pub open: OpenOptions,
}

impl Default for MomentOptions {
    /// 1000 samples/s, a 3 px margin, a 0.1 s drift window, threshold 0.2.
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            margin_px: 3.0,
            drift_window_s: 0.1,
            threshold: 0.2,
            open: OpenOptions::default(),
        }
    }
}

/// Every camera's tracks from its events.
#[derive(Debug, Clone, PartialEq)]
pub struct MomentTracking {
    /// Every marker at every sample; sample k at `start_us` + `tracks.t_s[k]`.
    pub tracks: Tracks2d,
    /// The shared start on the recordings' clock (µs): where the moments are counted
    /// from (the corners' time).
    pub start_us: i64,
    /// The full contrast used (events from face to marker), pooled over the cameras.
    pub full_contrast: f64,
    /// Each camera's name, its own full contrast where it has one, and the markers it
    /// did not see (too few events to centre them on: they hardly moved).
    pub per_camera: Vec<(String, Option<f64>, Vec<usize>)>,
}

/// One camera's moments at every sample and its run lengths.
struct CameraMoments {
    markers: Vec<MomentMarker>,
    /// Whether each marker moved enough to be centred on its events.
    seen: Vec<bool>,
    moments: Vec<Vec<Vector2<f64>>>,
    runs: Vec<u64>,
}

/// Tracks every camera's markers from its events, sampled every 1/`rate_hz` s from
/// the shared start (the latest first event) to the earliest last event; the
/// recordings are on one clock (apply the sync check's offset first).
pub fn track_event_cameras(
    rig: &Rig,
    cameras: &[CameraEvents],
    options: MomentOptions,
    progress: &dyn Progress,
) -> Result<MomentTracking, PipelineError> {
    use rayon::prelude::*;
    let bad = |what: String| PipelineError::Session { what };
    if !(options.rate_hz > 0.0
        && options.margin_px >= 0.0
        && options.drift_window_s >= 0.0
        && options.threshold > 0.0)
    {
        return Err(bad(format!(
            "moment tracking: a positive rate and threshold, a margin and drift window ≥ 0, not {options:?}"
        )));
    }
    let first_pass = cameras
        .par_iter()
        .map(|c| activity(rig, c, options.open, progress))
        .collect::<Result<Vec<_>, PipelineError>>()?;
    let spans: Vec<(i64, i64)> = first_pass.iter().map(|a| a.span).collect();
    let start = spans.iter().map(|s| s.0).max().unwrap_or(0);
    let end = spans.iter().map(|s| s.1).min().unwrap_or(0);
    let samples = ((end - start) as f64 * 1e-6 * options.rate_hz).floor() as usize;
    if samples < 2 {
        return Err(bad(format!(
            "moment tracking: the recordings share {} µs, less than two samples at {} Hz",
            end - start,
            options.rate_hz
        )));
    }
    let times_s: Vec<f64> = (1..=samples).map(|k| k as f64 / options.rate_hz).collect();
    let per_camera: Vec<CameraMoments> = cameras
        .par_iter()
        .zip(&first_pass)
        .map(|(c, a)| camera_moments(rig, c, a, options, (start, &times_s), progress))
        .collect::<Result<_, _>>()?;
    let mut runs: Vec<u64> = Vec::new();
    for c in &per_camera {
        runs.resize(runs.len().max(c.runs.len()), 0);
        runs.iter_mut().zip(&c.runs).for_each(|(a, b)| *a += b);
    }
    let kappa = full_contrast(&runs).ok_or_else(|| {
        bad("moment tracking: no pixel of any camera swept from face to marker (3 events or more); \
             the full contrast needs one camera that sees a marker move by a pixel or more"
            .into())
    })?;
    let mut tracks = Tracks2d::default();
    for (k, &t) in times_s.iter().enumerate() {
        tracks.set_time(k, t);
    }
    for (c, m) in cameras.iter().zip(&per_camera) {
        for (j, marker) in m.markers.iter().enumerate().filter(|&(j, _)| m.seen[j]) {
            let area = effective_area(&marker.outline_px, kappa, options.threshold);
            let moments: Vec<Vector2<f64>> = m.moments.iter().map(|s| s[j]).collect();
            let track = marker_track(
                marker.centre_px,
                &moments,
                &times_s,
                kappa * area,
                options.drift_window_s,
            );
            tracks
                .observations
                .extend(
                    track
                        .into_iter()
                        .enumerate()
                        .map(|(f, pixel)| MarkerObservation {
                            frame: f as u32,
                            camera: c.camera as u16,
                            marker: j as u32,
                            pixel,
                        }),
                );
        }
    }
    tracks
        .observations
        .sort_by_key(|o| (o.frame, o.camera, o.marker));
    let per_camera = cameras
        .iter()
        .zip(&per_camera)
        .map(|(c, m)| {
            let unseen = (0..m.seen.len()).filter(|&j| !m.seen[j]).collect();
            (
                rig.cameras[c.camera].name.clone(),
                full_contrast(&m.runs),
                unseen,
            )
        })
        .collect();
    Ok(MomentTracking {
        tracks,
        full_contrast: kappa,
        per_camera,
        start_us: start,
    })
}

/// One camera's recording on the reference clock.
fn shifted(c: &CameraEvents, open: OpenOptions) -> Result<events::Shifted, PipelineError> {
    Ok(events::Shifted {
        inner: events::open_with(&c.path, open)?,
        shift_us: c.shift_us,
    })
}

/// One camera's first pass: its time span (µs) and its ON and OFF events per pixel.
struct Activity {
    span: (i64, i64),
    on: Vec<u32>,
    off: Vec<u32>,
}

/// Reads one camera's events once for their span and their count per pixel.
fn activity(
    rig: &Rig,
    c: &CameraEvents,
    open: OpenOptions,
    progress: &dyn Progress,
) -> Result<Activity, PipelineError> {
    let rc = rig_camera(rig, c.camera)?;
    let (w, h) = (rc.width as usize, rc.height as usize);
    let mut source = shifted(c, open)?;
    if let Some((sw, sh)) = source.geometry()
        && (sw as usize, sh as usize) != (w, h)
    {
        return Err(PipelineError::Session {
            what: format!(
                "{}: the sensor is {sw}×{sh} px, the rig says camera {} is {w}×{h} px",
                c.path.display(),
                rc.name,
            ),
        });
    }
    let (mut on, mut off) = (vec![0u32; w * h], vec![0u32; w * h]);
    let mut span: Option<(i64, i64)> = None;
    let stage = format!("activity of {}", rc.name);
    pump(&mut source, progress, &stage, |chunk| {
        for e in chunk {
            let (x, y) = (e.x as usize, e.y as usize);
            if x < w && y < h {
                let n = if e.on {
                    &mut on[y * w + x]
                } else {
                    &mut off[y * w + x]
                };
                *n = n.saturating_add(1);
            }
            span = Some(span.map_or((e.t_us, e.t_us), |(a, b)| (a.min(e.t_us), b.max(e.t_us))));
        }
        Ok(())
    })?;
    let span = span.ok_or_else(|| PipelineError::Session {
        what: format!("{} holds no events", c.path.display()),
    })?;
    Ok(Activity { span, on, off })
}

/// Streams one camera's events, sampling the moments at `times_s` after `start_us`.
fn camera_moments(
    rig: &Rig,
    c: &CameraEvents,
    activity: &Activity,
    options: MomentOptions,
    (start_us, times_s): (i64, &[f64]),
    progress: &dyn Progress,
) -> Result<CameraMoments, PipelineError> {
    let rc = rig_camera(rig, c.camera)?;
    let mut markers = markers_from_corners(&rig.grid, &rc.intrinsics(), c.corners_px)?;
    let counts: Vec<u32> = activity
        .on
        .iter()
        .zip(&activity.off)
        .map(|(a, b)| a.saturating_add(*b))
        .collect();
    let centre = |markers: &mut [MomentMarker], margin_px: f64| {
        centre_on_events(
            markers,
            &counts,
            rc.width as usize,
            margin_px,
            MIN_CENTRING_EVENTS,
        )
    };
    // The clicks place the grid to a pixel or so: the markers centred in windows twice
    // as wide place it again, and every marker is centred from there.
    let mut wide = markers.clone();
    let mut seen = centre(&mut markers, options.margin_px);
    let wide_seen = centre(&mut wide, 2.0 * options.margin_px);
    if let Some(mut refitted) = markers_refitted(
        &rig.grid,
        &rc.intrinsics(),
        c.corners_px,
        (&wide, &wide_seen),
    )? {
        let seen_again = centre(&mut refitted, options.margin_px);
        if seen_again.iter().filter(|s| **s).count() >= seen.iter().filter(|s| **s).count() {
            (markers, seen) = (refitted, seen_again);
        }
    }
    let mut tracker = MomentTracker::new(
        &markers,
        (rc.width as u16, rc.height as u16),
        options.margin_px,
    )
    .map_err(|e| PipelineError::Session {
        what: format!("{}: {e}", rc.name),
    })?;
    tracker.balance(&activity.on, &activity.off);
    let mut source = shifted(c, options.open)?;
    let mut moments = Vec::with_capacity(times_s.len());
    let stage = format!("moments of {}", rc.name);
    pump(&mut source, progress, &stage, |chunk| {
        for e in chunk {
            let t = (e.t_us - start_us) as f64 * 1e-6;
            while moments.len() < times_s.len() && t > times_s[moments.len()] {
                moments.push(tracker.moments());
            }
            tracker.push(e);
        }
        Ok(())
    })?;
    moments.resize_with(times_s.len(), || tracker.moments());
    Ok(CameraMoments {
        markers,
        seen,
        moments,
        runs: tracker.runs().to_vec(),
    })
}
