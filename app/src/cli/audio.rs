//! `oscilens audio-sync`: the cameras' clock offsets from the claps in their sound
//! (`core::audio`), in the convention of `--clock-offset` and of a session's
//! `clock_offsets_us` (camera k's frame f was exposed at t_f + offset on the first
//! camera's clock).

use anyhow::{Context, bail};
use oscilens_core::audio::{WEAK_MATCH, clap_offset, read_audio};

#[derive(Debug, clap::Args)]
pub(crate) struct AudioSyncArgs {
    /// Each camera's recording with sound, NAME=FILE (MP4/MOV with AAC, or a WAV file
    /// beside the video); the first is the reference clock.
    #[arg(required = true, num_args = 2..)]
    cameras: Vec<String>,
    /// Seconds read from the start of each recording, where the claps are.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// The largest offset looked for (ms).
    #[arg(long, default_value_t = 500.0)]
    max_offset_ms: f64,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub(crate) fn run(a: AudioSyncArgs) -> anyhow::Result<()> {
    if !(a.seconds > 0.0 && a.max_offset_ms > 0.0) {
        bail!("--seconds and --max-offset-ms must be positive");
    }
    let mut audio = Vec::new();
    for text in &a.cameras {
        let Some((name, file)) = text.split_once('=') else {
            bail!("{text}: expected NAME=FILE, e.g. cam2=cam2.mp4");
        };
        if audio.iter().any(|(n, _)| n == name) {
            bail!("camera {name:?} is given twice");
        }
        let sound = read_audio(std::path::Path::new(file), a.seconds)?;
        audio.push((name.to_string(), sound));
    }
    let (reference_name, reference) = &audio[0];
    let mut rows = Vec::new();
    for (name, sound) in &audio[1..] {
        let s = clap_offset(reference, sound, 1e-3 * a.max_offset_ms).with_context(|| {
            format!(
                "{name} ({}) against {reference_name} ({})",
                sound.path.display(),
                reference.path.display()
            )
        })?;
        // Sound heard d s later in the camera's file: it started d s earlier, so its
        // frames were exposed d s before their stamps.
        let clock_offset_us = -1e6 * s.offset_s;
        if s.fine_peak < WEAK_MATCH {
            bail!(
                "{name}: its sound matches {reference_name}'s only at {:.2} (below {WEAK_MATCH}): the two did not hear the same claps ({} against {})",
                s.fine_peak,
                sound.path.display(),
                reference.path.display()
            );
        }
        rows.push((name.clone(), s, clock_offset_us));
    }
    if a.json {
        let cameras: Vec<serde_json::Value> = rows
            .iter()
            .map(|(name, s, us)| {
                serde_json::json!({
                    "camera": name,
                    "sound_offset_ms": 1e3 * s.offset_s,
                    "clock_offset_us": us,
                    "match": s.fine_peak,
                    "envelope_match": s.coarse_peak,
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "reference": reference_name,
                "rate_hz": reference.rate_hz,
                "cameras": cameras,
            })
        );
        return Ok(());
    }
    println!(
        "reference clock: {reference_name} ({}, {} Hz, {:.2} s read)",
        reference.path.display(),
        reference.rate_hz,
        reference.seconds()
    );
    for (name, s, us) in &rows {
        println!(
            "{name}: its sound is {:.3} ms {} → clock offset {us:+.1} µs (--clock-offset {name}:{us:.1}); waveform match {:.2}",
            1e3 * s.offset_s.abs(),
            if s.offset_s < 0.0 { "early" } else { "late" },
            s.fine_peak
        );
    }
    Ok(())
}
