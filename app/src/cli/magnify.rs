//! `oscilens magnify`: a region of a recording with its motion magnified
//! (`core::pipeline::magnify`), as PNG frames or an MJPEG AVI, alone or beside the
//! original.

use std::path::PathBuf;

use anyhow::{Context, bail};
use oscilens_core::imgproc::preprocess::Roi;
use oscilens_core::pipeline::magnify::{
    Magnification, MagnifiedOutput, MagnifyMethod, magnify_recording,
};

use super::numbers::{band_hz, numbers};
use super::progress::StderrProgress;

#[derive(Debug, clap::Args)]
pub(crate) struct MagnifyArgs {
    /// The recording (a view suffix such as FILE#left reads one view of a stereo file).
    #[arg(long_help = super::recording_help("The recording"))]
    recording: PathBuf,
    /// The region to magnify, X,Y,W,H (px: its top-left pixel and size).
    #[arg(long)]
    roi: String,
    /// α: the band's motion comes out 1 + α times larger.
    #[arg(long)]
    alpha: f64,
    /// The temporal band, LO:HI (Hz).
    #[arg(long)]
    band: String,
    /// phase (the steerable pyramid's phase; holds for large magnified motion) or
    /// linear (the intensity; fast, within about a pixel of magnified motion).
    #[arg(long, default_value = "phase", value_parser = ["phase", "linear"])]
    method: String,
    /// Frame rate where the recording has none (frames/s).
    #[arg(long)]
    fps: Option<f64>,
    /// The original region to the left of the magnified one.
    #[arg(long)]
    beside: bool,
    /// A folder for PNG frames, an .avi file (MJPEG) or an .mp4 file (H.264).
    #[arg(long)]
    out: PathBuf,
}

pub(crate) fn run(a: MagnifyArgs) -> anyhow::Result<()> {
    let Some([x, y, w, h]) = numbers::<4>(&a.roi, ',').filter(|v| v.iter().all(|n| *n >= 0.0))
    else {
        bail!(
            "--roi {}: expected X,Y,W,H in pixels, e.g. 600,320,96,96",
            a.roi
        );
    };
    let Ok((lo, hi)) = band_hz(&a.band) else {
        bail!("--band {}: expected LO:HI in Hz, e.g. 3:8", a.band);
    };
    if !(a.alpha > 0.0 && a.alpha.is_finite()) {
        bail!("--alpha {}: α must be positive", a.alpha);
    }
    let ext = a
        .out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let output = match ext.as_deref() {
        Some("avi") => MagnifiedOutput::Avi,
        Some("mp4") => MagnifiedOutput::Mp4,
        Some("mov" | "mkv" | "webm") => bail!(
            "--out {}: written as PNG frames (a folder), .avi (MJPEG) or .mp4 (H.264)",
            a.out.display()
        ),
        _ => MagnifiedOutput::Folder,
    };
    let mut source = oscilens_core::frames::open(&a.recording)?;
    let magnification = Magnification {
        method: if a.method == "linear" {
            MagnifyMethod::Linear
        } else {
            MagnifyMethod::Phase
        },
        alpha: a.alpha,
        band_hz: (lo, hi),
    };
    let roi = Roi {
        x: x as usize,
        y: y as usize,
        width: w as usize,
        height: h as usize,
    };
    let summary = magnify_recording(
        source.as_mut(),
        roi,
        magnification,
        a.fps,
        (&a.out, output),
        a.beside,
        &StderrProgress::new(),
    )
    .with_context(|| a.recording.display().to_string())?;
    println!(
        "{} frames of {}×{} px at {} frames/s, the motion in {lo}–{hi} Hz magnified ×{:.1} ({} method): wrote {}",
        summary.frames,
        summary.size.0,
        summary.size.1,
        summary.fps,
        1.0 + a.alpha,
        a.method,
        a.out.display()
    );
    println!(
        "a track on these frames measures {:.1}× the motion in the band: divide it by {:.1}",
        1.0 + a.alpha,
        1.0 + a.alpha
    );
    Ok(())
}
