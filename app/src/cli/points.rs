//! `oscilens track points`: natural-texture points (picked, listed in a file, or a
//! region's grid) followed through one camera's frames by the subset tracker, written
//! as `points.csv` with a row per point and frame; or, with a rig, found in every
//! other camera from the first one's picks and followed in each, written as
//! `tracks2d.csv` for `triangulate` with a `points.csv` per camera beside it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use nalgebra::Vector2;
use oscilens_core::pipeline::scenes::speckle_stereo::{self, SpeckleStereo, SpeckleStereoOptions};
use oscilens_core::pipeline::stereo_points::{PointCamera, track_points_in_cameras};
use oscilens_core::pipeline::tracking::{recording_times, track_subset_points};
use oscilens_core::rig::Rig;
use oscilens_core::track::epipolar::EpipolarOptions;
use oscilens_core::track::stereo_match::StereoMatchOptions;
use oscilens_core::track::subset::{Criterion, Shape, SubsetOptions};
use oscilens_core::tracks::read_point_list;

use super::{StderrProgress, parse_pixels, recording_help};

#[derive(Debug, clap::Args)]
pub(crate) struct TrackPointsArgs {
    /// The recording of the frames (one camera).
    #[arg(long, long_help = recording_help("The recording of the frames (one camera)"), required_unless_present = "rig", conflicts_with = "rig")]
    frames: Option<PathBuf>,
    /// A rig with every camera's pose (rig.json): the points, picked in the first
    /// --camera's first frame, are found in the others' and followed in each.
    #[arg(long, requires = "camera")]
    rig: Option<PathBuf>,
    /// With --rig, a camera's recording: NAME=FRAMES (its name in the rig), repeated;
    /// the first is the one the points are picked in.
    #[arg(long, requires = "rig")]
    camera: Vec<String>,
    /// With --rig, the depths searched along the epipolar curve: NEAR,FAR (mm from the
    /// first camera).
    #[arg(long, default_value = "100,5000")]
    depth_mm: String,
    /// With --rig, the largest distance of a match from the epipolar curve (px).
    #[arg(long, default_value_t = StereoMatchOptions::default().max_epipolar_px)]
    max_epipolar_px: f64,
    /// Pixel positions of the points in the first frame: "u,v;u,v;…".
    #[arg(long, group = "where")]
    points: Option<String>,
    /// A CSV of the points in the first frame: point,u_px,v_px (points 0, 1, 2, …).
    #[arg(long, group = "where")]
    points_file: Option<PathBuf>,
    /// A grid of points over a region of the first frame: X,Y,W,H,STEP (px): points at
    /// X, X+STEP, … below X+W and Y, Y+STEP, … below Y+H.
    #[arg(long, group = "where")]
    grid: Option<String>,
    /// Output CSV: points.csv (frame,t_s,point,u_px,v_px,zncc,iterations,sigma_px,
    /// status); with --rig, tracks2d.csv (frame,t_s,camera,marker,u_px,v_px) and
    /// beside it STEM_CAMERA_points.csv per camera.
    #[arg(long)]
    out: PathBuf,
    /// Subset (window) around each point (px, odd): WxH.
    #[arg(long, default_value = "33x33")]
    roi: String,
    /// Shape function of the subset: translation, affine or quadratic.
    #[arg(long, default_value = "affine")]
    shape: String,
    /// What a subset's fit minimises: zncc (blind to lighting changes) or ssd (the sum
    /// of squared differences, as Lucas–Kanade trackers minimise).
    #[arg(long, default_value = "zncc")]
    criterion: String,
    /// Smallest ZNCC of a kept point.
    #[arg(long, default_value_t = SubsetOptions::default().min_zncc)]
    min_zncc: f64,
    /// Largest motion from the first frame searched for where nothing nearby gives a
    /// start (px).
    #[arg(long, default_value_t = SubsetOptions::default().search.radius_px)]
    search_px: f64,
    /// Largest rotation from the first frame searched for where nothing nearby gives a
    /// start (degrees, in steps of 10°).
    #[arg(long, default_value_t = SubsetOptions::default().search.max_rotation_deg)]
    rotation_deg: f64,
    /// The forward–backward check: a point whose subset, fitted back from the frame into
    /// the first frame, lands further than this from where it started is lost
    /// (fb_error; px). Off by default.
    #[arg(long)]
    fb_px: Option<f64>,
    /// Frame rate for the times (frames/s); by default the recording's own (with
    /// --rig, the first camera's, else the rig's).
    #[arg(long)]
    fps: Option<f64>,
}

/// "X,Y,W,H,STEP" → the grid's points.
fn parse_grid(text: &str) -> anyhow::Result<Vec<Vector2<f64>>> {
    let bad =
        || anyhow::anyhow!("--grid {text:?}: expected X,Y,W,H,STEP in px, e.g. 30,30,200,600,2");
    let v: Vec<f64> = text
        .split(',')
        .map(|f| f.trim().parse::<f64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    let [x, y, w, h, step] = v[..] else {
        return Err(bad());
    };
    if !(v.iter().all(|v| v.is_finite()) && w > 0.0 && h > 0.0 && step > 0.0) {
        bail!("--grid {text:?}: the width, height and step must be positive");
    }
    let (nx, ny) = ((w / step).ceil() as usize, (h / step).ceil() as usize);
    if nx.saturating_mul(ny) > 10_000_000 {
        bail!("--grid {text:?}: {nx} × {ny} points is more than 10 million");
    }
    Ok((0..ny)
        .flat_map(|j| (0..nx).map(move |i| Vector2::new(x + i as f64 * step, y + j as f64 * step)))
        .collect())
}

/// "WxH" → the subset's size.
fn parse_roi(text: &str) -> anyhow::Result<(usize, usize)> {
    text.split_once('x')
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)))
        .ok_or_else(|| anyhow::anyhow!("--roi {text:?}: expected WxH, e.g. 33x33"))
}

pub(crate) fn track_points_cmd(a: TrackPointsArgs) -> anyhow::Result<()> {
    let points = match (&a.points, &a.points_file, &a.grid) {
        (Some(p), _, _) => parse_pixels(p, "--points", "pixel positions \"u,v;u,v;…\"")?,
        (_, Some(f), _) => read_point_list(f)?,
        (_, _, Some(g)) => parse_grid(g)?,
        _ => {
            bail!("give the points: --points \"u,v;…\", --points-file FILE or --grid X,Y,W,H,STEP")
        }
    };
    let shape = Shape::parse(&a.shape)
        .with_context(|| format!("--shape {:?}: translation, affine or quadratic", a.shape))?;
    let criterion = Criterion::parse(&a.criterion)
        .with_context(|| format!("--criterion {:?}: zncc or ssd", a.criterion))?;
    let defaults = SubsetOptions::default();
    let options = SubsetOptions {
        subset: parse_roi(&a.roi)?,
        shape,
        criterion,
        min_zncc: a.min_zncc,
        search: oscilens_core::track::subset::SeedSearch {
            radius_px: a.search_px,
            max_rotation_deg: a.rotation_deg,
            ..defaults.search
        },
        max_fb_error_px: a.fb_px,
        ..defaults
    };
    if let Some(rig) = &a.rig {
        return track_in_cameras(&a, rig, &points, options);
    }
    let frames = a
        .frames
        .as_ref()
        .context("give --frames, or --rig with --camera")?;
    let mut source = oscilens_core::frames::open(frames)?;
    let what = frames.display().to_string();
    let (times, warning) = recording_times(source.as_ref(), a.fps, &what)?;
    if let Some(w) = warning {
        eprintln!("warning: {w}");
    }
    let summary = track_subset_points(
        source.as_mut(),
        &points,
        options,
        &times,
        &a.out,
        &StderrProgress::new(),
    )?;
    println!(
        "{} points × {} frames tracked: {}; wrote {}",
        summary.points,
        summary.frames,
        kept_line(&summary.statuses, summary.frames * summary.points),
        a.out.display()
    );
    report_never_kept(
        &summary.kept,
        &summary.statuses,
        &a.out.display().to_string(),
    )
}

/// "K of N positions kept (P %), lost: …".
fn kept_line(statuses: &BTreeMap<&'static str, usize>, rows: usize) -> String {
    let ok = statuses.get("ok").copied().unwrap_or(0);
    let lost: Vec<String> = statuses
        .iter()
        .filter(|(s, _)| **s != "ok")
        .map(|(s, n)| format!("{n} {s}"))
        .collect();
    format!(
        "{ok} of {rows} positions kept ({:.2} %){}",
        100.0 * ok as f64 / rows.max(1) as f64,
        if lost.is_empty() {
            String::new()
        } else {
            format!(", lost: {}", lost.join(", "))
        }
    )
}

/// Names the points kept in no frame; an error when that is every point.
fn report_never_kept(
    kept: &[usize],
    statuses: &BTreeMap<&'static str, usize>,
    file: &str,
) -> anyhow::Result<()> {
    let never: Vec<usize> = (0..kept.len()).filter(|&k| kept[k] == 0).collect();
    if !kept.is_empty() && never.len() == kept.len() {
        let lost: Vec<String> = statuses.iter().map(|(s, n)| format!("{n} {s}")).collect();
        bail!(
            "no point was tracked in any frame ({}): see the status column of {file}",
            lost.join(", ")
        );
    }
    if !never.is_empty() {
        let shown: Vec<String> = never.iter().take(10).map(|k| k.to_string()).collect();
        println!(
            "  {} points kept in no frame: {}{}",
            never.len(),
            shown.join(", "),
            if never.len() > 10 { ", …" } else { "" }
        );
    }
    Ok(())
}

/// `track points --rig`: every camera from the points picked in the first.
fn track_in_cameras(
    a: &TrackPointsArgs,
    rig_path: &Path,
    points: &[Vector2<f64>],
    subset: SubsetOptions,
) -> anyhow::Result<()> {
    let rig = Rig::read(rig_path)?;
    let mut cameras = Vec::with_capacity(a.camera.len());
    for text in &a.camera {
        let Some((name, file)) = text.split_once('=') else {
            bail!("--camera {text:?}: expected NAME=FRAMES, e.g. left=left_frames/");
        };
        let camera = rig.camera_index(name).with_context(|| {
            let names: Vec<&str> = rig.cameras.iter().map(|c| c.name.as_str()).collect();
            format!(
                "--camera {text:?}: {name:?} is not in {} (its cameras: {})",
                rig_path.display(),
                names.join(", ")
            )
        })?;
        let source = oscilens_core::frames::open(Path::new(file))?;
        cameras.push(PointCamera { camera, source });
    }
    if cameras.len() < 2 {
        bail!(
            "--rig needs two or more --camera NAME=FRAMES, {} given",
            cameras.len()
        );
    }
    let first = &a.camera[0];
    let (times, warning) = match recording_times(cameras[0].source.as_ref(), a.fps, first) {
        Ok(t) => t,
        Err(_) if a.fps.is_none() => {
            let frames = cameras[0].source.frames();
            let note = format!(
                "{first}: the recording does not say its frame rate; the times use the rig's {} frames/s",
                rig.fps
            );
            (
                (0..frames).map(|i| i as f64 / rig.fps).collect(),
                Some(note),
            )
        }
        Err(e) => return Err(e.into()),
    };
    if let Some(w) = warning {
        eprintln!("note: {w}");
    }
    let depth = super::numbers::numbers::<2>(&a.depth_mm, ',')
        .map(|[near, far]| (near, far))
        .filter(|(near, far)| *near > 0.0 && far > near && far.is_finite())
        .with_context(|| {
            format!(
                "--depth-mm {:?}: expected NEAR,FAR in mm with 0 < NEAR < FAR, e.g. 200,2000",
                a.depth_mm
            )
        })?;
    let defaults = StereoMatchOptions::default();
    let options = StereoMatchOptions {
        subset,
        epipolar: EpipolarOptions {
            depth_mm: depth,
            ..defaults.epipolar
        },
        max_epipolar_px: a.max_epipolar_px,
        ..defaults
    };
    let summary = track_points_in_cameras(
        &rig,
        cameras,
        points,
        &options,
        &times,
        &a.out,
        &StderrProgress::new(),
    )?;
    if summary
        .frames_per_camera
        .iter()
        .any(|n| *n != summary.frames)
    {
        eprintln!(
            "warning: the cameras have {:?} frames; the first {} of each were tracked",
            summary.frames_per_camera, summary.frames
        );
    }
    println!(
        "{} points × {} frames in {} cameras; wrote {}",
        summary.points,
        summary.frames,
        summary.cameras.len(),
        a.out.display()
    );
    for (c, cam) in summary.cameras.iter().enumerate() {
        let found = if c == 0 {
            "picked".to_string()
        } else {
            format!(
                "{} of {} found ({} off the epipolar curve), median {:.3} px from it",
                cam.matched, summary.points, cam.off_epipolar, cam.median_epipolar_px
            )
        };
        println!(
            "  {}: {found}; {}; {}",
            cam.name,
            kept_line(&cam.statuses, summary.frames * summary.points),
            cam.points_csv.display()
        );
        if c > 0 && 2 * cam.matched < summary.points {
            eprintln!(
                "warning: camera {}: only {} of {} points found; are the recordings given to the right cameras (--camera NAME=FRAMES), and are the rig's poses those of this set-up?",
                cam.name, cam.matched, summary.points
            );
        }
        report_never_kept(
            &cam.kept,
            &cam.statuses,
            &cam.points_csv.display().to_string(),
        )?;
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub(crate) struct SynthSpeckleArgs {
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// The surface: plane (turned 15°, seen at 25° and 5°) or cylinder (radius 150 mm).
    #[arg(long, default_value = "plane")]
    surface: String,
    /// Frames, from the start to the full motion in equal steps (≥ 2).
    #[arg(long, default_value_t = SpeckleStereoOptions::default().frames)]
    frames: usize,
    /// Gaussian noise σ (grey levels, 8-bit).
    #[arg(long, default_value_t = SpeckleStereoOptions::default().noise)]
    noise: f64,
}

pub(crate) fn synth_speckle(a: SynthSpeckleArgs) -> anyhow::Result<()> {
    let defaults = SpeckleStereoOptions::default();
    let options = match a.surface.as_str() {
        "plane" => defaults,
        "cylinder" => SpeckleStereoOptions::cylinder(),
        other => bail!("--surface {other:?}: plane or cylinder"),
    };
    if !(a.noise >= 0.0 && a.noise.is_finite()) {
        bail!("--noise {}: a σ in grey levels, 0 or more", a.noise);
    }
    let setup = SpeckleStereo::new(SpeckleStereoOptions {
        frames: a.frames,
        noise: a.noise,
        ..options
    })?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    setup.write(&a.out, &StderrProgress::new())?;
    println!(
        "wrote {}: left/ and right/ ({} frames of {}×{} px), rig.json, picks.csv ({} points), truth.csv",
        a.out.display(),
        a.frames,
        speckle_stereo::SIZE.0,
        speckle_stereo::SIZE.1,
        setup.picks.len()
    );
    Ok(())
}
