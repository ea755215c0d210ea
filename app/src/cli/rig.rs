//! `oscilens rig` (a rig from calibration files) and `oscilens triangulate` (2-D tracks
//! of cameras with known poses → 3-D).

use std::path::PathBuf;

use anyhow::{Context, bail};
use oscilens_core::pipeline::rig_files::{CameraSource, Target, build_rig};
use oscilens_core::pipeline::triangulate::{
    TriangulateOptions, tracks_from_points, triangulate_tracks, write_triangulation,
};
use oscilens_core::rig::Rig;
use oscilens_core::tracks::Tracks2d;

use super::StderrProgress;

#[derive(Debug, clap::Args)]
pub(crate) struct RigArgs {
    /// A camera: NAME=FILE (a camera file, ours or OpenCV's .yml/.xml) or
    /// NAME=FILE:left|right (a camera of a stereo file; its relative pose becomes the
    /// cameras' poses, the left camera's frame the world frame). Repeat per camera.
    #[arg(long = "camera", required = true)]
    cameras: Vec<String>,
    /// The marker grid, ROWSxCOLS.
    #[arg(
        long,
        required_unless_present = "keypoints",
        conflicts_with = "keypoints"
    )]
    grid: Option<String>,
    /// Marker spacing S[,SY] (mm): S between columns (along X), SY between rows
    /// (along Y; default S).
    #[arg(long, requires = "grid")]
    spacing_mm: Option<String>,
    /// Marker diameter (mm).
    #[arg(long, requires = "grid")]
    marker_mm: Option<f64>,
    /// Dark markers on a light face (the grid tracker sees the frames turned over).
    #[arg(long, requires = "grid")]
    dark_markers: bool,
    /// A rig without a grid, for natural keypoints.
    #[arg(long)]
    keypoints: bool,
    /// Frame rate of the recordings (frames/s).
    #[arg(long)]
    fps: f64,
    /// The rig file to write.
    #[arg(long)]
    out: PathBuf,
}

fn target(a: &RigArgs) -> anyhow::Result<Target> {
    let Some(grid) = &a.grid else {
        return Ok(Target::Keypoints);
    };
    let (rows, cols) = grid
        .split_once(['x', 'X', '×'])
        .and_then(|(r, c)| Some((r.trim().parse().ok()?, c.trim().parse().ok()?)))
        .with_context(|| format!("--grid {grid}: expected ROWSxCOLS, e.g. 10x3"))?;
    let spacing = a
        .spacing_mm
        .as_deref()
        .context("--spacing-mm: the grid's marker spacing (mm) is needed")?;
    let numbers: Vec<f64> = spacing
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--spacing-mm {spacing}: expected S or S,SY in mm"))?;
    let spacing_mm = match numbers[..] {
        [s] => (s, s),
        [s, sy] => (s, sy),
        _ => bail!("--spacing-mm {spacing}: expected S or S,SY in mm"),
    };
    let marker_mm = a
        .marker_mm
        .context("--marker-mm: the markers' diameter (mm) is needed")?;
    Ok(Target::Grid {
        rows,
        cols,
        spacing_mm,
        marker_mm,
        dark_markers: a.dark_markers,
    })
}

pub(crate) fn run_rig(a: RigArgs) -> anyhow::Result<()> {
    let sources: Vec<CameraSource> = a
        .cameras
        .iter()
        .map(|c| c.parse().map_err(anyhow::Error::msg).context("--camera"))
        .collect::<anyhow::Result<_>>()?;
    if !(a.fps.is_finite() && a.fps > 0.0) {
        bail!(
            "--fps must be a positive number of frames per second, found {}",
            a.fps
        );
    }
    let rig = build_rig(&sources, target(&a)?, a.fps)?;
    rig.write(&a.out)?;
    let posed: Vec<&str> = rig
        .cameras
        .iter()
        .filter(|c| c.pose.is_some())
        .map(|c| c.name.as_str())
        .collect();
    println!(
        "{} cameras ({} with poses{}), {}; written to {}",
        rig.cameras.len(),
        posed.len(),
        if posed.is_empty() {
            String::new()
        } else {
            format!(": {}", posed.join(", "))
        },
        if rig.grid.markers() > 0 {
            format!("grid {}×{} markers", rig.grid.rows, rig.grid.cols)
        } else {
            "no grid (keypoints)".to_string()
        },
        a.out.display()
    );
    Ok(())
}

#[derive(Debug, clap::Args)]
pub(crate) struct TriangulateArgs {
    /// The rig: two or more cameras with poses.
    #[arg(long)]
    rig: PathBuf,
    /// 2-D tracks (tracks2d.csv) of any tracker.
    #[arg(long, required_unless_present = "points", conflicts_with = "points")]
    tracks: Option<PathBuf>,
    /// A camera's keypoint tracks: CAM=points.csv (of `track points`). Repeat per camera.
    #[arg(long)]
    points: Vec<String>,
    /// Output folder: trajectories.csv, covariance.csv, summary.json.
    #[arg(long)]
    out: PathBuf,
    /// A point whose residual exceeds this many σ is left out.
    #[arg(long, default_value_t = TriangulateOptions::default().reject_sigmas)]
    reject_sigmas: f64,
}

pub(crate) fn run_triangulate(a: TriangulateArgs) -> anyhow::Result<()> {
    let rig = Rig::read(&a.rig)?;
    let (tracks, markers) = match &a.tracks {
        Some(path) => {
            let tracks = Tracks2d::read(path, &rig)?;
            let markers = match rig.grid.markers() {
                0 => tracks
                    .observations
                    .iter()
                    .map(|o| o.marker as usize + 1)
                    .max()
                    .unwrap_or(0),
                n => n,
            };
            (tracks, markers)
        }
        None => {
            let files: Vec<(String, PathBuf)> = a
                .points
                .iter()
                .map(|p| {
                    p.split_once('=')
                        .map(|(c, f)| (c.to_string(), PathBuf::from(f)))
                        .with_context(|| format!("--points {p}: expected CAM=points.csv"))
                })
                .collect::<anyhow::Result<_>>()?;
            tracks_from_points(&rig, &files)?
        }
    };
    if !(a.reject_sigmas.is_finite() && a.reject_sigmas > 0.0) {
        bail!(
            "--reject-sigmas must be positive, found {}",
            a.reject_sigmas
        );
    }
    let options = TriangulateOptions {
        reject_sigmas: a.reject_sigmas,
    };
    let t = triangulate_tracks(&rig, &tracks, markers, options, &StderrProgress::new())?;
    write_triangulation(&t, &a.out)?;
    let s = &t.summary;
    println!(
        "{} points of {} markers × {} frames; reprojection RMS {:.4} px, noise σ {:.4} px; {} left out (residual), {} seen by one camera only; median σ X {:.4} Y {:.4} Z {:.4} mm; results in {}",
        s.points,
        s.markers,
        s.frames,
        s.reprojection_rms_px,
        s.noise_sigma_px,
        s.rejected_points,
        s.single_view,
        s.median_sigma_mm[0],
        s.median_sigma_mm[1],
        s.median_sigma_mm[2],
        a.out.display()
    );
    Ok(())
}
