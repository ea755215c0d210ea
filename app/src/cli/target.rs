//! `oscilens track target`: one marker per view followed by the single-target tracker
//! (`core::track::target`), written as marker 0 of `tracks2d.csv` for `oscilens
//! triangulate`; the views of a side-by-side (or top-and-bottom) stereo recording are
//! the cameras `left` and `right` (`top`, `bottom`).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, bail};
use nalgebra::Vector2;
use oscilens_core::frames::split::{Split, View};
use oscilens_core::pipeline::tracking::track_target;
use oscilens_core::track::target::TargetOptions;

use super::progress::StderrProgress;

#[derive(Debug, clap::Args)]
pub(crate) struct TrackTargetArgs {
    /// The recording (with --split: both views in each frame).
    #[arg(long, long_help = super::recording_help("The recording"))]
    frames: PathBuf,
    /// The views of a stereo camera in one frame: side-by-side (cameras left, right)
    /// or top-bottom (top, bottom), split at half the frame.
    #[arg(long)]
    split: Option<String>,
    /// The target's pixel in a camera's first frame, CAM=U,V (each view's own pixels);
    /// without --split, the one camera's name.
    #[arg(long = "at", required = true)]
    at: Vec<String>,
    /// Side of the template (px, odd).
    #[arg(long, default_value_t = 21)]
    template_px: usize,
    /// How far the target is looked for about its last position (px).
    #[arg(long, default_value_t = 8)]
    search_px: usize,
    /// Frame rate for the times where the recording has none (frames/s).
    #[arg(long)]
    fps: Option<f64>,
    /// tracks2d.csv to write (frame,t_s,camera,marker,u_px,v_px; marker 0).
    #[arg(long)]
    out: PathBuf,
}

pub(crate) fn run(a: TrackTargetArgs) -> anyhow::Result<()> {
    let views: Vec<(String, PathBuf)> = match a.split.as_deref() {
        None => Vec::new(),
        Some("side-by-side") => [("left", View::Left), ("right", View::Right)]
            .map(|(n, v)| (n.to_string(), Split { view: v, at: None }.of(&a.frames)))
            .to_vec(),
        Some("top-bottom") => [("top", View::Top), ("bottom", View::Bottom)]
            .map(|(n, v)| (n.to_string(), Split { view: v, at: None }.of(&a.frames)))
            .to_vec(),
        Some(other) => bail!("--split {other}: side-by-side or top-bottom"),
    };
    let mut targets = Vec::new();
    for text in &a.at {
        let parsed = text.split_once('=').and_then(|(name, uv)| {
            let (u, v) = uv.split_once(',')?;
            Some((
                name.to_string(),
                Vector2::new(u.trim().parse().ok()?, v.trim().parse().ok()?),
            ))
        });
        let Some((name, at)) = parsed else {
            bail!("--at {text}: expected CAM=U,V, e.g. left=640.5,360.2");
        };
        let path = if views.is_empty() {
            if a.at.len() > 1 {
                bail!("one recording without --split is one camera: give one --at");
            }
            a.frames.clone()
        } else {
            views
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, p)| p.clone())
                .with_context(|| {
                    let names: Vec<&str> = views.iter().map(|(n, _)| n.as_str()).collect();
                    format!("--at {text}: the views are {}", names.join(", "))
                })?
        };
        targets.push((name, path, at));
    }
    let options = TargetOptions {
        template_px: a.template_px,
        search_px: a.search_px,
        ..TargetOptions::default()
    };
    let mut text = String::from("frame,t_s,camera,marker,u_px,v_px\n");
    for (name, path, at) in &targets {
        let mut source = oscilens_core::frames::open(path)?;
        let fps = source.fps().or(a.fps).with_context(|| {
            format!(
                "{}: no frame rate in the recording: give --fps",
                a.frames.display()
            )
        })?;
        let tracks = track_target(
            source.as_mut(),
            *at,
            options.clone(),
            &StderrProgress::new(),
        )
        .with_context(|| format!("{name} ({})", path.display()))?;
        let lost = tracks.iter().filter(|t| t.lost).count();
        let bridged = tracks.iter().filter(|t| !t.lost && !t.anchored).count();
        for (f, t) in tracks.iter().enumerate().filter(|(_, t)| !t.lost) {
            let _ = writeln!(
                text,
                "{f},{:.9},{name},0,{:.6},{:.6}",
                f as f64 / fps,
                t.pixel.x,
                t.pixel.y
            );
        }
        println!(
            "{name}: {} frames, {lost} lost, {bridged} placed by the recent template (the reference did not match)",
            tracks.len()
        );
        if lost > 0 {
            eprintln!("warning: {name}: the target was lost in {lost} frames (no rows there)");
        }
    }
    oscilens_core::report::write_atomic(&a.out, text.as_bytes())
        .with_context(|| a.out.display().to_string())?;
    println!("wrote {}", a.out.display());
    Ok(())
}
