//! `oscilens track points`: natural-texture points (picked, listed in a file, or a
//! region's grid) followed through one camera's frames by the subset tracker, written
//! as `points.csv` with a row per point and frame.

use std::path::PathBuf;

use anyhow::{Context, bail};
use nalgebra::Vector2;
use oscilens_core::pipeline::tracking::{recording_times, track_subset_points};
use oscilens_core::track::subset::{Shape, SubsetOptions};
use oscilens_core::tracks::read_point_list;

use super::{StderrProgress, parse_pixels, recording_help};

#[derive(Debug, clap::Args)]
pub(crate) struct TrackPointsArgs {
    /// The recording of the frames.
    #[arg(long, long_help = recording_help("The recording of the frames"))]
    frames: PathBuf,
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
    /// Output CSV (frame,t_s,point,u_px,v_px,zncc,iterations,sigma_px,status).
    #[arg(long)]
    out: PathBuf,
    /// Subset (window) around each point (px, odd): WxH.
    #[arg(long, default_value = "33x33")]
    roi: String,
    /// Shape function of the subset: translation, affine or quadratic.
    #[arg(long, default_value = "affine")]
    shape: String,
    /// Smallest ZNCC of a kept point.
    #[arg(long, default_value_t = SubsetOptions::default().min_zncc)]
    min_zncc: f64,
    /// Largest motion from the first frame searched for where nothing nearby gives a
    /// start (px).
    #[arg(long, default_value_t = SubsetOptions::default().search.radius_px)]
    search_px: f64,
    /// Frame rate for the times (frames/s); by default the recording's own.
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
    let defaults = SubsetOptions::default();
    let options = SubsetOptions {
        subset: parse_roi(&a.roi)?,
        shape,
        min_zncc: a.min_zncc,
        search: oscilens_core::track::subset::SeedSearch {
            radius_px: a.search_px,
            ..defaults.search
        },
        ..defaults
    };
    let mut source = oscilens_core::frames::open(&a.frames)?;
    let what = a.frames.display().to_string();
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
    let rows = summary.frames * summary.points;
    let ok = summary.statuses.get("ok").copied().unwrap_or(0);
    let lost: Vec<String> = summary
        .statuses
        .iter()
        .filter(|(s, _)| **s != "ok")
        .map(|(s, n)| format!("{n} {s}"))
        .collect();
    println!(
        "{} points × {} frames tracked: {ok} of {rows} positions kept ({:.2} %){}; wrote {}",
        summary.points,
        summary.frames,
        100.0 * ok as f64 / rows.max(1) as f64,
        if lost.is_empty() {
            String::new()
        } else {
            format!(", lost: {}", lost.join(", "))
        },
        a.out.display()
    );
    let never: Vec<usize> = (0..summary.points)
        .filter(|&k| summary.kept[k] == 0)
        .collect();
    if never.len() == summary.points {
        bail!(
            "no point was tracked in any frame ({}): see the status column of {}",
            lost.join(", "),
            a.out.display()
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
