//! A session's cameras synchronised by their sound ([`crate::audio`]): each named
//! camera's recording read for its first seconds, the claps lined up against the
//! first camera's, and the offsets applied as the session's clock offsets (the frame
//! cameras' tracks interpolated onto the reference clock). The envelopes are kept
//! for the workbench's aligned waveforms.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::PipelineError;
use crate::audio::{clap_offset, envelope, read_audio};

/// One camera's sound.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraSound {
    /// The camera's name in the rig.
    pub camera: String,
    /// Its recording with sound (MP4/MOV with AAC) or a WAV file beside it.
    pub file: PathBuf,
}

/// The audio synchronisation of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AudioSync {
    /// The cameras' sound; the first is the reference clock.
    pub cameras: Vec<CameraSound>,
    /// Seconds read from each recording's start, where the claps are.
    #[serde(default = "default_seconds")]
    pub seconds: f64,
    /// The largest offset looked for (ms).
    #[serde(default = "default_max_offset_ms")]
    pub max_offset_ms: f64,
}

fn default_seconds() -> f64 {
    5.0
}

fn default_max_offset_ms() -> f64 {
    500.0
}

/// One camera's result.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraAudio {
    /// The camera.
    pub camera: String,
    /// Its clock offset (µs; its frame f was exposed at t_f + offset on the reference
    /// clock): minus its sound's offset.
    pub clock_offset_us: f64,
    /// How well its whitened waveform matched the reference's (0–1; 1 for the
    /// reference itself).
    pub waveform_match: f64,
    /// Its sound's amplitude envelope (√ of the mean energy per `ENVELOPE_BIN_S`, full
    /// scale 1), from its own start.
    pub envelope: Vec<f32>,
}

/// The envelopes' bin (s).
pub const ENVELOPE_BIN_S: f64 = 1e-3;

/// What the audio synchronisation found.
#[derive(Debug, Clone, PartialEq)]
pub struct AudioOutcome {
    /// Every camera, the reference first (offset 0).
    pub cameras: Vec<CameraAudio>,
}

impl AudioOutcome {
    /// The offsets in words: "cam2 +7296.9 µs, cam3 −1.3 µs" (the reference left out).
    pub fn describe(&self) -> String {
        self.cameras
            .iter()
            .skip(1)
            .map(|c| format!("{} {:+.1} µs", c.camera, c.clock_offset_us))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The cameras' clock offsets from their sound.
pub fn audio_offsets(sync: &AudioSync) -> Result<AudioOutcome, PipelineError> {
    let bad = |what: String| PipelineError::Session {
        what: format!("audio sync: {what}"),
    };
    if sync.cameras.len() < 2 {
        return Err(bad(format!(
            "{} camera's sound given; the offsets need two or more",
            sync.cameras.len()
        )));
    }
    if !(sync.seconds > 0.0 && sync.max_offset_ms > 0.0) {
        return Err(bad(format!(
            "seconds {} and max_offset_ms {} must be positive",
            sync.seconds, sync.max_offset_ms
        )));
    }
    let mut sounds = Vec::new();
    for c in &sync.cameras {
        if sounds.iter().any(|(name, _)| name == &c.camera) {
            return Err(bad(format!("camera {:?} is given twice", c.camera)));
        }
        let sound = read_audio(&c.file, sync.seconds)
            .map_err(|e| bad(format!("{}: {}", c.camera, super::error_chain(&e))))?;
        sounds.push((c.camera.clone(), sound));
    }
    let (reference_name, reference) = &sounds[0];
    let amplitude = |s: &crate::audio::Audio| -> Vec<f32> {
        let bin = (ENVELOPE_BIN_S * s.rate_hz).round().max(1.0) as usize;
        envelope(&s.samples, bin)
            .iter()
            .map(|e| e.sqrt() as f32)
            .collect()
    };
    let mut cameras = vec![CameraAudio {
        camera: reference_name.clone(),
        clock_offset_us: 0.0,
        waveform_match: 1.0,
        envelope: amplitude(reference),
    }];
    for (name, sound) in &sounds[1..] {
        let s = clap_offset(reference, sound, 1e-3 * sync.max_offset_ms).map_err(|e| {
            bad(format!(
                "{name} against {reference_name}: {}",
                super::error_chain(&e)
            ))
        })?;
        // Two microphones that heard the same claps match in their waveforms; a weak
        // match is an offset between two different sounds.
        if s.fine_peak < crate::audio::WEAK_MATCH {
            return Err(bad(format!(
                "{name}: its sound matches {reference_name}'s only at {:.2} (below {}): the two did not hear the same claps ({} against {})",
                s.fine_peak,
                crate::audio::WEAK_MATCH,
                sound.path.display(),
                reference.path.display()
            )));
        }
        cameras.push(CameraAudio {
            camera: name.clone(),
            clock_offset_us: -1e6 * s.offset_s,
            waveform_match: s.fine_peak,
            envelope: amplitude(sound),
        });
    }
    Ok(AudioOutcome { cameras })
}

/// `offsets_us` with the sound's offsets put in (they replace a camera's given one).
pub fn merged_offsets(
    offsets_us: &std::collections::BTreeMap<String, f64>,
    audio: &AudioOutcome,
) -> std::collections::BTreeMap<String, f64> {
    let mut merged = offsets_us.clone();
    for c in &audio.cameras {
        merged.insert(c.camera.clone(), c.clock_offset_us);
    }
    merged
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::claps::{Microphone, clap_audio, write_wav};

    #[test]
    fn sounds_that_are_not_the_same_claps_are_refused() {
        let dir = std::env::temp_dir().join(format!("oscilens-weak-claps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let claps = [0.8, 1.35, 2.1];
        let mic = |seed| Microphone {
            gain: 0.8,
            corner_hz: 6000.0,
            noise: 0.003,
            seed,
        };
        // The same clap times, other claps (another waveform): the envelopes line up,
        // the waveforms do not.
        let write = |name: &str, clap_seed: u64, seed: u64| {
            let path = dir.join(name);
            write_wav(
                &path,
                48000,
                &clap_audio(48000.0, 3.0, 0.0, &claps, clap_seed, mic(seed)),
            )
            .unwrap();
            CameraSound {
                camera: name.trim_end_matches(".wav").into(),
                file: path,
            }
        };
        let sync = |cameras| AudioSync {
            cameras,
            seconds: 2.5,
            max_offset_ms: 100.0,
        };
        let same = sync(vec![write("a.wav", 7, 1), write("b.wav", 7, 2)]);
        let outcome = audio_offsets(&same).unwrap();
        assert!(outcome.cameras[1].waveform_match > 0.5);
        let other = sync(vec![write("a.wav", 7, 1), write("c.wav", 8, 3)]);
        let e = audio_offsets(&other).unwrap_err().to_string();
        assert!(e.contains("c: its sound matches a's only at"), "{e}");
        assert!(e.contains("the two did not hear the same claps"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
