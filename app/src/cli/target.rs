//! `oscilens track target`: one marker per view followed by the single-target tracker
//! (`core::track::target`), written as marker 0 of `tracks2d.csv` for `oscilens
//! triangulate`; the views of a side-by-side (or top-and-bottom) stereo recording are
//! the cameras `left` and `right` (`top`, `bottom`). The same per-view step as the
//! binocular measurement (`core::pipeline::binocular::track_views`, the views in
//! lockstep, each frame decoded once): the click snapped
//! to the marker, then the template tracker or the preprocessing's centroid, with the
//! optional magnification divided back out.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, bail};
use nalgebra::Vector2;
use oscilens_core::frames::split::{Split, View};
use oscilens_core::imgproc::preprocess::PreprocessOptions;
use oscilens_core::imgproc::preprocess::Roi;
use oscilens_core::pipeline::binocular::{
    Magnification, MagnifyMethod, TargetSettings, find_in_region, track_views,
};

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
    #[arg(long = "at", required_unless_present = "roi")]
    at: Vec<String>,
    /// Where the target is in a camera's first frame, CAM=X,Y,W,H (px; the view's
    /// own pixels): the marker nearest the region's centre, for a camera without
    /// --at.
    #[arg(long)]
    roi: Vec<String>,
    /// Side of the template (px, odd; default 1.7 × the marker's diameter).
    #[arg(long)]
    template_px: Option<usize>,
    /// How far the target is looked for about its last position (px).
    #[arg(long, default_value_t = 8)]
    search_px: usize,
    /// Frame rate for the times where the recording has none (frames/s).
    #[arg(long)]
    fps: Option<f64>,
    /// Follow the preprocessing's marker in every frame instead of the template:
    /// its threshold (grey level, or `otsu`) — for over-exposed or cluttered scenes.
    #[arg(long)]
    threshold: Option<String>,
    /// Keep the clipped pixels (at the recording's full scale) in the template's
    /// sub-pixel fit (they are left out by default).
    #[arg(long)]
    keep_clipped: bool,
    /// Keep the track's dependence on the camera's exposure (it is taken out where
    /// significant: a wandering automatic exposure moves a clipped marker's centre).
    #[arg(long)]
    keep_exposure: bool,
    /// Side of the region about the target that is magnified and preprocessed (px).
    #[arg(long, default_value_t = 96)]
    region_px: usize,
    /// Magnify the region's motion by 1 + ALPHA before tracking (linear Eulerian);
    /// the tracks are divided back by 1 + ALPHA.
    #[arg(long, requires = "band")]
    magnify: Option<f64>,
    /// The magnification's temporal band, LO:HI (Hz).
    #[arg(long, requires = "magnify")]
    band: Option<String>,
    /// The magnification's method: phase (the steerable pyramid's phase; holds for
    /// large magnified motion) or linear (the intensity; fast, within about a pixel).
    #[arg(long, default_value = "phase", value_parser = ["phase", "linear"])]
    magnify_method: String,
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
    let preprocess = match a.threshold.as_deref() {
        None => None,
        Some(t) => Some(PreprocessOptions {
            threshold: match t {
                "otsu" => None,
                level => Some(
                    level
                        .parse::<f32>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .with_context(|| {
                            format!("--threshold {level}: a grey level (e.g. 128) or otsu")
                        })?,
                ),
            },
            ..PreprocessOptions::default()
        }),
    };
    let magnify = match (a.magnify, a.band.as_deref()) {
        (Some(alpha), Some(band)) => {
            let Ok(band_hz) = super::numbers::band_hz(band) else {
                bail!("--band {band}: expected LO:HI in Hz, e.g. 3:8");
            };
            if !(alpha > 0.0 && alpha.is_finite()) {
                bail!("--magnify {alpha}: α must be positive");
            }
            Some(Magnification {
                method: if a.magnify_method == "linear" {
                    MagnifyMethod::Linear
                } else {
                    MagnifyMethod::Phase
                },
                alpha,
                band_hz,
            })
        }
        _ => None,
    };
    let settings = TargetSettings {
        template_px: a.template_px,
        tracker: oscilens_core::track::target::TargetOptions {
            search_px: a.search_px,
            ..Default::default()
        },
        preprocess,
        region_px: a.region_px,
        magnify,
        mask_clipped: !a.keep_clipped,
        decouple_exposure: !a.keep_exposure,
    };
    // Each camera's recording by its name (the views of a split file; without
    // --split, the one recording under whatever name it is given).
    let path_of = |name: &str, option: &str, text: &str| -> anyhow::Result<PathBuf> {
        if views.is_empty() {
            return Ok(a.frames.clone());
        }
        views
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p.clone())
            .with_context(|| {
                let names: Vec<&str> = views.iter().map(|(n, _)| n.as_str()).collect();
                format!("{option} {text}: the views are {}", names.join(", "))
            })
    };
    let mut targets: Vec<(String, PathBuf, Vector2<f64>)> = Vec::new();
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
        let path = path_of(&name, "--at", text)?;
        targets.push((name, path, at));
    }
    for text in &a.roi {
        let parsed = text.split_once('=').and_then(|(name, r)| {
            let v: Vec<usize> = r
                .split(',')
                .map(|n| n.trim().parse().ok())
                .collect::<Option<_>>()?;
            let [x, y, width, height] = v.try_into().ok()?;
            Some((
                name.to_string(),
                Roi {
                    x,
                    y,
                    width,
                    height,
                },
            ))
        });
        let Some((name, roi)) = parsed else {
            bail!("--roi {text}: expected CAM=X,Y,W,H in pixels, e.g. left=600,320,96,96");
        };
        if targets.iter().any(|t| t.0 == name) {
            continue;
        }
        let path = path_of(&name, "--roi", text)?;
        let first = oscilens_core::frames::open(&path)
            .and_then(|mut source| source.read(0))
            .with_context(|| path.display().to_string())?;
        let at = find_in_region(&first, roi, &settings).with_context(|| format!("--roi {text}"))?;
        println!(
            "{name}: the marker in the region at ({:.3}, {:.3}) px",
            at.x, at.y
        );
        targets.push((name, path, at));
    }
    if views.is_empty() && targets.len() > 1 {
        bail!("one recording without --split is one camera: give one --at (or --roi)");
    }
    let mut text = String::from("frame,t_s,camera,marker,u_px,v_px\n");
    let views: Vec<(&str, &std::path::Path, Vector2<f64>)> = targets
        .iter()
        .map(|(name, path, at)| (name.as_str(), path.as_path(), *at))
        .collect();
    let (tracks, fps) = track_views(&views, a.fps, &settings, &StderrProgress::new())
        .with_context(|| a.frames.display().to_string())?;
    for track in &tracks {
        let name = &track.name;
        for (f, p) in track.pixels.iter().enumerate() {
            if let Some(p) = p {
                let _ = writeln!(
                    text,
                    "{f},{:.9},{name},0,{:.6},{:.6}",
                    f as f64 / fps,
                    p.x,
                    p.y
                );
            }
        }
        let (lost, bridged) = (track.lost, track.bridged);
        println!(
            "{name}: {} frames, {lost} lost, {bridged} placed by the recent template (the reference did not match); the click snapped to ({:.3}, {:.3}) px",
            track.pixels.len(),
            track.start_px.x,
            track.start_px.y
        );
        if let Some(c) = track.exposure
            && c.corrected.iter().any(|&c| c)
        {
            println!(
                "{name}: the centre moved with the exposure by ({:+.3}, {:+.3}) px per unit of log exposure ({:.0}σ, {:.0}σ); taken out of {}",
                c.px_per_log.x,
                c.px_per_log.y,
                c.significance.x,
                c.significance.y,
                match c.corrected {
                    [true, true] => "x and y",
                    [true, false] => "x",
                    _ => "y",
                }
            );
        }
        if let Some(m) = magnify {
            println!(
                "{name}: magnified ×{:.1} in {}–{} Hz; the tracks are divided back by {:.1}",
                1.0 + m.alpha,
                m.band_hz.0,
                m.band_hz.1,
                1.0 + m.alpha
            );
        }
        if lost > 0 {
            eprintln!("warning: {name}: the target was lost in {lost} frames (no rows there)");
        }
    }
    oscilens_core::report::write_atomic(&a.out, text.as_bytes())
        .with_context(|| a.out.display().to_string())?;
    println!("wrote {}", a.out.display());
    Ok(())
}
