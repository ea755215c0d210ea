//! `oscilens video …`: what a frame recording holds, and export of its frames.

use std::path::PathBuf;

use clap::Subcommand;
use oscilens_core::frames;
use oscilens_core::pipeline::recordings::export_frames;

use super::StderrProgress;

#[derive(Debug, Subcommand)]
pub(crate) enum VideoCommand {
    /// Frames, size, bit depth, frame rate and duration of a recording.
    Info {
        /// The recording.
        #[arg(long_help = super::recording_help("The recording"))]
        file: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Writes frames as PNG files (frame_NNNNNN.png; 16-bit PNG above 8 bits).
    Export {
        /// The recording.
        #[arg(long_help = super::recording_help("The recording"))]
        file: PathBuf,
        /// The folder to write.
        #[arg(long)]
        out: PathBuf,
        /// Frames A..B (B excluded; either may be left out), e.g. 0..100.
        #[arg(long)]
        range: Option<String>,
    },
}

pub(crate) fn run(command: VideoCommand) -> anyhow::Result<()> {
    match command {
        VideoCommand::Info { file, json } => {
            let source = frames::open(&file)?;
            let i = frames::info(source.as_ref());
            if json {
                println!("{}", serde_json::to_string_pretty(&i)?);
            } else {
                println!(
                    "{}: {} frames of {}×{} px, {} bit, {}, {}",
                    file.display(),
                    i.frames,
                    i.width,
                    i.height,
                    i.bit_depth,
                    i.fps
                        .map_or("frame rate unknown".into(), |f| format!("{f} frames/s")),
                    i.duration_s
                        .map_or("duration unknown".into(), |d| format!("{d:.4} s")),
                );
                if let Some(c) = &i.colour {
                    println!("  {c}");
                }
            }
            Ok(())
        }
        VideoCommand::Export { file, out, range } => {
            let range = parse_range(range.as_deref())?;
            let mut source = frames::open(&file)?;
            let n = export_frames(source.as_mut(), &out, range, &StderrProgress::new())?;
            println!("wrote {n} frames to {}", out.display());
            Ok(())
        }
    }
}

/// `A..B`, `A..`, `..B` or nothing (every frame).
pub(crate) fn parse_range(text: Option<&str>) -> anyhow::Result<std::ops::Range<usize>> {
    let Some(text) = text else {
        return Ok(0..usize::MAX);
    };
    let bad = || anyhow::anyhow!("--range {text:?}: expected A..B (B excluded), A.. or ..B");
    let (a, b) = text.split_once("..").ok_or_else(bad)?;
    let a = if a.trim().is_empty() {
        0
    } else {
        a.trim().parse().map_err(|_| bad())?
    };
    let b = if b.trim().is_empty() {
        usize::MAX
    } else {
        b.trim().parse().map_err(|_| bad())?
    };
    if a > b {
        return Err(bad());
    }
    Ok(a..b)
}
