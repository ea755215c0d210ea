//! Sub-frame synchronisation of cameras from their sound (the dual-stereo paper, 004):
//! each camera's audio (the AAC track of its MP4/MOV, or a WAV file beside the video)
//! is read for its first seconds, where someone clapped, and the claps of two cameras
//! are lined up by cross-correlating their energy envelopes.
//!
//! - [`read_audio`]: the first `seconds` of a file's audio track, mixed to mono (the
//!   container and codec from `symphonia`: MP4/MOV with AAC-LC, WAV with PCM).
//! - [`envelope`]: the signal's energy (x², the mean over bins of `bin_s`).
//! - [`clap_offset`]: coarse then fine — the rises of the 1 ms energy envelopes
//!   correlated over the whole search range (robust: two microphones hear one clap
//!   through different responses, but its energy rises at the same instant), then
//!   the waveforms themselves, pre-whitened as [`crate::sync::offset`] does, over
//!   ±3 ms about the coarse lag, the peak refined between samples by a parabola.
//!   The whitening leaves mostly the clap's phase, which two microphones share up to
//!   their responses' group delays (tens of µs for their low-pass corners).
//!
//! What the offset means: the clap reached the microphones at one instant; sound takes
//! 2.9 ms per metre, so clap within a few centimetres of equal distance to the cameras
//! (or beside the reference camera and correct by the distance). An AAC encoder puts
//! its priming samples (≈ 21 ms) before the sound; files from the same camera model
//! carry the same, which cancels between two of them, and the decoder's stated delay
//! is dropped where the container gives one.
//!
//! Convention ([`crate::sync`]'s): an offset of +d s means the clap heard at t in A is
//! at t + d in B's file, so B's frames exposed at B-time t are at t − d on A's clock;
//! a camera whose recording started d s late has offset −d.

use std::path::{Path, PathBuf};

use crate::sync::{PeakFit, SyncError, cross_correlation};

/// Why audio cannot be read or lined up.
#[derive(Debug, thiserror::Error)]
pub enum AudioError {
    /// The file does not open.
    #[error("{path}: {error}")]
    Open {
        /// The file.
        path: PathBuf,
        /// Cause.
        error: std::io::Error,
    },
    /// The container or codec is not one this reads, or the data is broken.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What went wrong, from the decoder.
        what: String,
    },
    /// The file has no audio track.
    #[error("{path}: no audio track (MP4/MOV with AAC, or WAV with PCM, expected)")]
    NoAudio {
        /// The file.
        path: PathBuf,
    },
    /// The recordings' sample rates differ.
    #[error("the sample rates differ: {a} Hz and {b} Hz; resample one to the other's first")]
    Rates {
        /// A's rate (Hz).
        a: f64,
        /// B's rate (Hz).
        b: f64,
    },
    /// Too little sound, or none that stands out.
    #[error(transparent)]
    Sync(#[from] SyncError),
    /// The correlation's peak is not a clap: it is not clearly above the others.
    #[error(
        "no clear clap: the envelopes' best match ({best:.2}) is not clearly above the next ({next:.2}, at {next_s:.4} s from it); clap once, sharply, near the cameras at the start"
    )]
    Ambiguous {
        /// The best correlation.
        best: f64,
        /// The next best, away from the best's peak.
        next: f64,
        /// Where it is, relative to the best (s).
        next_s: f64,
    },
}

/// The start of a recording's sound, mono.
#[derive(Debug, Clone)]
pub struct Audio {
    /// The file it came from.
    pub path: PathBuf,
    /// Samples per second (Hz).
    pub rate_hz: f64,
    /// The samples, the channels' mean, in the codec's scale (±1 full scale).
    pub samples: Vec<f32>,
    /// Channels in the file.
    pub channels: usize,
}

impl Audio {
    /// The duration read (s).
    pub fn seconds(&self) -> f64 {
        self.samples.len() as f64 / self.rate_hz
    }
}

/// The first `seconds` of the first audio track of `path` (MP4/MOV with AAC-LC, WAV
/// with PCM), mixed to mono. Only those seconds are decoded.
pub fn read_audio(path: &Path, seconds: f64) -> Result<Audio, AudioError> {
    use symphonia::core::codecs::audio::AudioDecoderOptions;
    use symphonia::core::errors::Error;
    use symphonia::core::formats::probe::Hint;
    use symphonia::core::formats::{FormatOptions, TrackType};
    use symphonia::core::io::MediaSourceStream;
    use symphonia::core::meta::MetadataOptions;

    let format_error = |what: String| AudioError::Format {
        path: path.to_path_buf(),
        what,
    };
    let file = std::fs::File::open(path).map_err(|error| AudioError::Open {
        path: path.to_path_buf(),
        error,
    })?;
    let stream = MediaSourceStream::new(Box::new(file), Default::default());
    let mut hint = Hint::new();
    if let Some(ext) = path.extension().and_then(|e| e.to_str()) {
        hint.with_extension(ext);
    }
    let mut format = symphonia::default::get_probe()
        .probe(
            &hint,
            stream,
            FormatOptions::default(),
            MetadataOptions::default(),
        )
        .map_err(|e| format_error(format!("not a readable audio container ({e})")))?;
    let no_audio = || AudioError::NoAudio {
        path: path.to_path_buf(),
    };
    let track = format
        .default_track(TrackType::Audio)
        .or_else(|| format.first_track(TrackType::Audio))
        .ok_or_else(no_audio)?;
    let params = track
        .codec_params
        .as_ref()
        .and_then(|p| p.audio())
        .ok_or_else(no_audio)?
        .clone();
    let track_id = track.id;
    let mut skip = track.delay.unwrap_or(0) as usize;
    let rate_hz = params
        .sample_rate
        .ok_or_else(|| format_error("the audio track states no sample rate".into()))?
        as f64;
    let mut decoder = symphonia::default::get_codecs()
        .make_audio_decoder(&params, &AudioDecoderOptions::default())
        .map_err(|e| format_error(format!("the audio codec is not one this reads ({e})")))?;
    let wanted = (seconds.max(0.0) * rate_hz).ceil() as usize;
    let mut samples = Vec::with_capacity(wanted);
    let mut channels = 0;
    let mut interleaved: Vec<f32> = Vec::new();
    while samples.len() < wanted {
        let packet = match format.next_packet() {
            Ok(Some(p)) => p,
            Ok(None) => break,
            Err(Error::IoError(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
            Err(e) => return Err(format_error(format!("reading the audio: {e}"))),
        };
        if packet.track_id != track_id {
            continue;
        }
        let buffer = match decoder.decode(&packet) {
            Ok(b) => b,
            // A damaged packet is skipped, as players do.
            Err(Error::DecodeError(_)) => continue,
            Err(e) => return Err(format_error(format!("decoding the audio: {e}"))),
        };
        channels = buffer.spec().channels().count().max(1);
        interleaved.resize(buffer.samples_interleaved(), 0.0);
        buffer.copy_to_slice_interleaved(&mut interleaved);
        for frame in interleaved.chunks_exact(channels) {
            if skip > 0 {
                skip -= 1;
                continue;
            }
            samples.push(frame.iter().sum::<f32>() / channels as f32);
        }
    }
    if samples.is_empty() {
        return Err(no_audio());
    }
    samples.truncate(wanted);
    Ok(Audio {
        path: path.to_path_buf(),
        rate_hz,
        samples,
        channels,
    })
}

/// The energy envelope of `samples` at `rate_hz`: the mean of x² over consecutive
/// bins of `bin` samples (the last partial bin dropped).
pub fn envelope(samples: &[f32], bin: usize) -> Vec<f64> {
    samples
        .chunks_exact(bin.max(1))
        .map(|c| c.iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / c.len() as f64)
        .collect()
}

/// The weakest correlation of the whitened waveforms still taken as one clap heard by
/// both recordings.
pub const WEAK_MATCH: f64 = 0.2;

/// Two recordings' claps lined up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClapSync {
    /// The offset of B against A (s): the clap at t in A is at t + offset in B.
    pub offset_s: f64,
    /// The coarse match (1 ms envelopes): its correlation, 0–1.
    pub coarse_peak: f64,
    /// The fine match's correlation of the whitened waveforms, 0–1.
    pub fine_peak: f64,
}

/// The coarse envelope's bin (s).
const COARSE_BIN_S: f64 = 1e-3;
/// How far about the coarse lag the fine search looks (s).
const FINE_REACH_S: f64 = 3e-3;
/// How far above the next-best match (away from its peak) the best must stand.
const CLEAR_RATIO: f64 = 1.25;

/// The offset of `b` against `a` from their claps, looked for within ±`max_offset_s`.
pub fn clap_offset(a: &Audio, b: &Audio, max_offset_s: f64) -> Result<ClapSync, AudioError> {
    if (a.rate_hz - b.rate_hz).abs() > 1e-9 * a.rate_hz {
        return Err(AudioError::Rates {
            a: a.rate_hz,
            b: b.rate_hz,
        });
    }
    let rate = a.rate_hz;
    // Coarse: 1 ms envelopes, their onsets (the positive differences) correlated.
    let bin = (COARSE_BIN_S * rate).round().max(1.0) as usize;
    let dt = bin as f64 / rate;
    let (ea, eb) = (
        onsets(&envelope(&a.samples, bin)),
        onsets(&envelope(&b.samples, bin)),
    );
    let max_lag = (max_offset_s / dt).ceil() as usize;
    let overlap = ea.len().min(eb.len()).saturating_sub(max_lag);
    if overlap < 2 * max_lag.max(8) {
        return Err(SyncError::TooShort {
            overlap,
            needed: 2 * max_lag.max(8),
        }
        .into());
    }
    let c = cross_correlation(&ea, &eb, max_lag);
    let (best, &coarse_peak) = c
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.total_cmp(y.1))
        .ok_or(SyncError::Flat)?;
    if coarse_peak <= 0.0 {
        return Err(SyncError::Flat.into());
    }
    // The next best away from the peak's own width (±5 ms).
    let guard = (5e-3 / dt).ceil() as usize;
    if let Some((k, &next)) = c
        .iter()
        .enumerate()
        .filter(|(k, _)| k.abs_diff(best) > guard)
        .max_by(|x, y| x.1.total_cmp(y.1))
        && next * CLEAR_RATIO > coarse_peak
    {
        return Err(AudioError::Ambiguous {
            best: coarse_peak,
            next,
            next_s: (k as f64 - best as f64) * dt,
        });
    }
    let coarse_lag = best as i64 - max_lag as i64;
    // Fine: the waveforms themselves, whitened, about the coarse lag (in samples).
    let shift = coarse_lag * bin as i64;
    let to_f64 = |x: &[f32]| x.iter().map(|&v| v as f64).collect::<Vec<f64>>();
    let (fa, fb) = if shift >= 0 {
        (
            to_f64(&a.samples),
            to_f64(b.samples.get(shift as usize..).unwrap_or(&[])),
        )
    } else {
        (
            to_f64(a.samples.get((-shift) as usize..).unwrap_or(&[])),
            to_f64(&b.samples),
        )
    };
    let reach = (FINE_REACH_S * rate).ceil() as usize;
    let fine = crate::sync::offset(&fa, &fb, 1.0 / rate, reach, PeakFit::Parabola, None)?;
    Ok(ClapSync {
        offset_s: shift as f64 / rate + fine.offset,
        coarse_peak,
        fine_peak: fine.peak,
    })
}

/// The rises of an envelope: max(e(n) − e(n−1), 0).
fn onsets(e: &[f64]) -> Vec<f64> {
    e.windows(2).map(|w| (w[1] - w[0]).max(0.0)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::claps::{Microphone, clap_audio, write_wav};

    const CLAPS: [f64; 3] = [0.8, 1.35, 2.1];

    fn mic(gain: f64, corner_hz: f64, seed: u64) -> Microphone {
        Microphone {
            gain,
            corner_hz,
            noise: 0.003,
            seed,
        }
    }

    #[test]
    fn claps_heard_through_different_microphones_give_the_offset_to_a_few_microseconds() {
        let dir = std::env::temp_dir().join(format!("oscilens-claps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, start_s: f64, m: Microphone| {
            let path = dir.join(name);
            let samples = clap_audio(48000.0, 3.0, start_s, &CLAPS, 7, m);
            write_wav(&path, 48000, &samples).unwrap();
            read_audio(&path, 2.5).unwrap()
        };
        let a = write("a.wav", 0.0, mic(0.8, 6000.0, 1));
        assert_eq!(
            (a.rate_hz, a.channels, a.samples.len()),
            (48000.0, 1, 120000)
        );
        // B started 7.3 ms late (its claps 7.3 ms early), C 41.37 ms early, D a
        // fraction of a sample late.
        for (name, start, m) in [
            ("b.wav", 0.0073, mic(0.5, 3500.0, 2)),
            ("c.wav", -0.04137, mic(0.3, 9000.0, 3)),
            ("d.wav", 0.37 / 48000.0, mic(1.0, 2500.0, 4)),
        ] {
            let b = write(name, start, m);
            let s = clap_offset(&a, &b, 0.5).unwrap();
            let error_us = 1e6 * (s.offset_s + start);
            println!("{name}: offset off by {error_us:.2} µs");
            assert!(
                error_us.abs() < 10.0,
                "{name}: {} s vs {}; {error_us} µs",
                s.offset_s,
                -start
            );
            assert!(s.fine_peak > 0.5, "{s:?}");
        }
        // One clap against two as loud 0.3 s apart: which one is it?
        let one = clap_audio(48000.0, 3.0, 0.0, &[0.8], 7, mic(0.8, 6000.0, 5));
        let two = clap_audio(48000.0, 3.0, 0.0, &[0.8, 1.1], 7, mic(0.8, 6000.0, 6));
        let as_audio = |samples: Vec<f32>| Audio {
            path: "x.wav".into(),
            rate_hz: 48000.0,
            samples,
            channels: 1,
        };
        let e = clap_offset(&as_audio(one), &as_audio(two), 0.5).unwrap_err();
        assert!(
            matches!(e, AudioError::Ambiguous { next_s, .. } if (next_s.abs() - 0.3).abs() < 2e-3),
            "{e}"
        );
        // Silence has no clap; a recording at another rate is refused.
        let quiet = dir.join("quiet.wav");
        write_wav(&quiet, 48000, &vec![0.0; 96000]).unwrap();
        let q = read_audio(&quiet, 2.0).unwrap();
        assert!(matches!(
            clap_offset(&a, &q, 0.5),
            Err(AudioError::Sync(SyncError::Flat))
        ));
        let hz = dir.join("hz.wav");
        write_wav(&hz, 44100, &vec![0.1; 44100]).unwrap();
        let h = read_audio(&hz, 1.0).unwrap();
        assert!(matches!(
            clap_offset(&a, &h, 0.5),
            Err(AudioError::Rates { .. })
        ));
        // Not audio at all.
        let text = dir.join("notes.wav");
        std::fs::write(&text, "clap at 0.8 s").unwrap();
        let e = read_audio(&text, 1.0).unwrap_err().to_string();
        assert!(
            e.contains("notes.wav") && e.contains("not a readable audio container"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn two_cameras_files_encoded_by_ffmpeg_give_their_offset() {
        // scripts/claps_ffmpeg.py: B started 7.3 ms after A (AAC in MP4 and in MOV).
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/audio");
        let a = read_audio(&data.join("cam_a.mp4"), 2.5).unwrap();
        let b = read_audio(&data.join("cam_b.mov"), 2.5).unwrap();
        assert_eq!((a.rate_hz, b.rate_hz), (48000.0, 48000.0));
        assert_eq!(a.samples.len(), 120000);
        let s = clap_offset(&a, &b, 0.5).unwrap();
        let error_us = 1e6 * (s.offset_s + 0.0073);
        println!("AAC in MP4 and MOV: offset off by {error_us:.2} µs");
        assert!(error_us.abs() < 20.0, "{} s, {error_us} µs off", s.offset_s);
    }
}
