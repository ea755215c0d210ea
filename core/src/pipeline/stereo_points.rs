//! Natural-texture points picked in the first camera of a calibrated rig, found in
//! every other camera's first frame ([`crate::track::stereo_match`]) and followed
//! through each camera's frames by the subset tracker against that camera's own first
//! frame: `tracks2d.csv` for `triangulate`, written a frame at a time, and beside it
//! one `points.csv` per camera that accounts for every point in every frame (kept, or
//! why not — `epipolar` and the match's reason for a point never found there).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::Vector2;

use super::PipelineError;
use crate::camera::Camera;
use crate::frames::FrameSource;
use crate::imgproc::GrayImage;
use crate::progress::Progress;
use crate::rig::Rig;
use crate::track::stereo_match::{StereoMatchOptions, match_in_second_view};
use crate::track::subset::{SubsetStatus, SubsetTrack, SubsetTracker};
use crate::tracks::{PointRow, PointsWriter, Tracks2dWriter};

/// One camera's frames.
pub struct PointCamera {
    /// Camera index in the rig.
    pub camera: usize,
    /// Its frames, synchronised with the others'.
    pub source: Box<dyn FrameSource>,
}

/// What happened in one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraPoints {
    /// The camera's name.
    pub name: String,
    /// Points found in its first frame (all of them for the first camera).
    pub matched: usize,
    /// Matches left out for lying off the epipolar curve.
    pub off_epipolar: usize,
    /// Median distance of the matches kept from the epipolar curve (px; NaN for the
    /// first camera).
    pub median_epipolar_px: f64,
    /// Per point, the frames where it was kept.
    pub kept: Vec<usize>,
    /// Per status, how many (point, frame) rows have it.
    pub statuses: BTreeMap<&'static str, usize>,
    /// Its `points.csv`.
    pub points_csv: PathBuf,
}

/// What [`track_points_in_cameras`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct CamerasSummary {
    /// Frames tracked (the fewest any camera has).
    pub frames: usize,
    /// Frames each camera has, in the order given.
    pub frames_per_camera: Vec<usize>,
    /// Points picked.
    pub points: usize,
    /// Per camera, in the order given.
    pub cameras: Vec<CameraPoints>,
}

/// The `points.csv` of camera `name` beside `tracks2d` (`tracks2d_NAME_points.csv`).
pub fn camera_points_path(tracks2d: &Path, name: &str) -> PathBuf {
    let stem = tracks2d
        .file_stem()
        .map_or("tracks2d".into(), |s| s.to_string_lossy());
    tracks2d.with_file_name(format!("{stem}_{name}_points.csv"))
}

/// Tracks `points` (px in the first frame of the first camera given) in every
/// camera: matched into the others' first frames, then followed through each camera's
/// frames; writes `out` (`tracks2d.csv`, marker = point index) and a `points.csv` per
/// camera beside it. Times from `times` (s, one per frame of the first camera).
pub fn track_points_in_cameras(
    rig: &Rig,
    mut cameras: Vec<PointCamera>,
    points: &[Vector2<f64>],
    options: &StereoMatchOptions,
    times: &[f64],
    out: &Path,
    progress: &dyn Progress,
) -> Result<CamerasSummary, PipelineError> {
    let session = |what: String| PipelineError::Session { what };
    if cameras.len() < 2 {
        return Err(session(format!(
            "points in several cameras need two or more cameras, {} given",
            cameras.len()
        )));
    }
    let mut posed: Vec<(String, Camera)> = Vec::with_capacity(cameras.len());
    for c in &cameras {
        let rc = super::tracking::rig_camera(rig, c.camera)?;
        let (w, h) = c.source.size();
        if (w, h) != (rc.width as usize, rc.height as usize) {
            return Err(session(format!(
                "camera {}: frames are {w}×{h} px, the rig says {}×{} px",
                rc.name, rc.width, rc.height
            )));
        }
        let camera = rc.camera().ok_or_else(|| {
            session(format!(
                "camera {} has no pose in the rig: finding points in other cameras needs every camera's pose (a stereo file through `oscilens rig`)",
                rc.name
            ))
        })?;
        if posed.iter().any(|(n, _)| *n == rc.name) {
            return Err(session(format!("camera {} is given twice", rc.name)));
        }
        posed.push((rc.name.clone(), camera));
    }
    let frames_per_camera: Vec<usize> = cameras.iter().map(|c| c.source.frames()).collect();
    let frames = frames_per_camera.iter().copied().min().unwrap_or(0);
    if frames == 0 {
        return Err(session("a camera's recording has no frames".into()));
    }
    if times.len() < frames {
        return Err(session(format!(
            "{} frame times for {frames} frames",
            times.len()
        )));
    }
    let references: Vec<GrayImage> = cameras
        .iter_mut()
        .map(|c| c.source.read(0))
        .collect::<Result<_, _>>()?;

    // Each camera's starting position of every point, or why it has none.
    progress.update("finding the points in the other cameras", 0.0);
    let mut starts: Vec<Vec<Result<Vector2<f64>, SubsetStatus>>> =
        vec![points.iter().map(|p| Ok(*p)).collect()];
    let mut epipolar: Vec<Vec<f64>> = vec![Vec::new()];
    for c in 1..cameras.len() {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled);
        }
        let matches = match_in_second_view(
            &references[0].view(),
            &posed[0].1,
            points,
            &references[c].view(),
            &posed[c].1,
            options,
        )?;
        epipolar.push(
            matches
                .iter()
                .filter(|m| m.track.pixel.is_some())
                .map(|m| m.epipolar_px)
                .collect(),
        );
        let found = matches.iter().filter(|m| m.track.pixel.is_some()).count();
        let off = matches
            .iter()
            .filter(|m| m.track.status == SubsetStatus::Epipolar)
            .count();
        // A texture match off the curve is rare when the rig fits the views (a false
        // match); more of them than matches on it says the rig does not.
        if found == 0 || off > found {
            return Err(session(format!(
                "camera {}: of the {} points of camera {}, {found} were found on their epipolar curves and {off} matched the texture off them (by more than {} px, or outside the depths searched, {}–{} mm); are the recordings given to the right cameras, is the rig's calibration that of this set-up, and do the depths hold the surface?",
                posed[c].0,
                points.len(),
                posed[0].0,
                options.max_epipolar_px,
                options.epipolar.depth_mm.0,
                options.epipolar.depth_mm.1
            )));
        }
        starts.push(
            matches
                .iter()
                .map(|m| m.track.pixel.ok_or(m.track.status))
                .collect(),
        );
        progress.update(
            "finding the points in the other cameras",
            c as f64 / (cameras.len() - 1) as f64,
        );
    }

    // One tracker per camera over the points it has.
    let mut trackers = Vec::with_capacity(cameras.len());
    for (c, reference) in references.iter().enumerate() {
        let found: Vec<Vector2<f64>> = starts[c].iter().filter_map(|s| s.ok()).collect();
        trackers.push(SubsetTracker::new(
            &reference.view(),
            &found,
            options.subset,
        )?);
    }
    drop(references);

    let mut tracks_out = Tracks2dWriter::create(out)?;
    let mut summaries: Vec<CameraPoints> = posed
        .iter()
        .enumerate()
        .map(|(c, (name, _))| {
            let mut e = epipolar[c].clone();
            CameraPoints {
                name: name.clone(),
                matched: starts[c].iter().filter(|s| s.is_ok()).count(),
                off_epipolar: starts[c]
                    .iter()
                    .filter(|s| **s == Err(SubsetStatus::Epipolar))
                    .count(),
                median_epipolar_px: crate::stats::median(&mut e).unwrap_or(f64::NAN),
                kept: vec![0; points.len()],
                statuses: BTreeMap::new(),
                points_csv: camera_points_path(out, name),
            }
        })
        .collect();
    let mut points_out: Vec<PointsWriter> = summaries
        .iter()
        .map(|s| PointsWriter::create(&s.points_csv))
        .collect::<Result<_, _>>()?;
    for (f, &t_s) in times.iter().enumerate().take(frames) {
        for c in 0..cameras.len() {
            if progress.cancelled() {
                return Err(PipelineError::Cancelled);
            }
            let img = cameras[c].source.read(f)?;
            let mut fitted = trackers[c].track(&img.view()).into_iter();
            let rows: Vec<PointRow> = starts[c]
                .iter()
                .map(|s| match s {
                    Ok(_) => super::tracking::subset_row(&fitted.next().expect("a fit per point")),
                    Err(status) => super::tracking::subset_row(&SubsetTrack::lost(*status)),
                })
                .collect();
            let summary = &mut summaries[c];
            for (k, r) in rows.iter().enumerate() {
                *summary.statuses.entry(r.status.name()).or_default() += 1;
                if r.pixel.is_some() {
                    summary.kept[k] += 1;
                }
            }
            tracks_out.observations(
                f,
                t_s,
                &summary.name,
                rows.iter()
                    .enumerate()
                    .filter_map(|(k, r)| Some((k, r.pixel?))),
            )?;
            points_out[c].frame(f, t_s, &rows)?;
        }
        progress.update("tracking the points", (f + 1) as f64 / frames as f64);
    }
    tracks_out.commit()?;
    for w in points_out {
        w.commit()?;
    }
    Ok(CamerasSummary {
        frames,
        frames_per_camera,
        points: points.len(),
        cameras: summaries,
    })
}
