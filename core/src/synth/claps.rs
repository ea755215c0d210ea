//! Synthetic camera audio with hand claps, for the audio synchronisation's tests and
//! the demo: each clap is a burst of band-limited noise (a 0.3 ms rise, then a decay
//! with a 6 ms time constant; delayed by any fraction of a sample through windowed-sinc
//! interpolation), through a one-pole low-pass that stands for the microphone, heard by a camera whose recording started `start_s` after the
//! reference's, over background noise; written as 16-bit PCM WAV.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// One camera's microphone and the room it hears.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Microphone {
    /// Gain on the clap (1 = full scale at the clap's peak).
    pub gain: f64,
    /// The one-pole low-pass's corner (Hz): each microphone hears the clap through its
    /// own response.
    pub corner_hz: f64,
    /// Background noise, σ (full scale).
    pub noise: f64,
    /// The seed of this microphone's noise.
    pub seed: u64,
}

/// `seconds` of audio at `rate_hz` from a camera whose recording started `start_s`
/// after the reference clock's zero, with claps at the reference times `claps_s`
/// (each clap's waveform drawn from `clap_seed`, the same for every camera).
pub fn clap_audio(
    rate_hz: f64,
    seconds: f64,
    start_s: f64,
    claps_s: &[f64],
    clap_seed: u64,
    mic: Microphone,
) -> Vec<f32> {
    let n = (seconds * rate_hz).round() as usize;
    let mut out = vec![0.0f64; n];
    // Each clap as a band-limited function of the time since it began: one noise draw
    // per sample, between samples the windowed-sinc (Lanczos, 16 lobes) interpolation
    // of them, so a sub-sample start is the same sound delayed.
    let length = (0.06 * rate_hz) as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(clap_seed);
    let normal = Normal::new(0.0, 1.0).expect("σ = 1");
    let burst: Vec<f64> = (0..length)
        .map(|k| {
            let t = k as f64 / rate_hz;
            let shape = (t / 0.3e-3).min(1.0) * (-t / 6e-3).exp();
            shape * normal.sample(&mut rng) / 3.0
        })
        .collect();
    let at = |t: f64| -> f64 { lanczos(&burst, t * rate_hz) };
    for &clap in claps_s {
        let local = clap - start_s;
        let first = ((local * rate_hz).floor().max(0.0)) as usize;
        let last = (((local + 0.06) * rate_hz).ceil() as usize).min(n);
        for (k, v) in out.iter_mut().enumerate().take(last).skip(first) {
            *v += mic.gain * at(k as f64 / rate_hz - local);
        }
    }
    // The microphone's low-pass, then the room's noise.
    let a = (-std::f64::consts::TAU * mic.corner_hz / rate_hz).exp();
    let mut state = 0.0;
    let mut noise_rng = ChaCha8Rng::seed_from_u64(mic.seed);
    let noise = Normal::new(0.0, mic.noise.max(0.0)).expect("σ ≥ 0");
    out.iter()
        .map(|&v| {
            state = a * state + (1.0 - a) * v;
            (state + noise.sample(&mut noise_rng)).clamp(-1.0, 1.0) as f32
        })
        .collect()
}

/// Writes `samples` (mono, full scale ±1) as a 16-bit PCM WAV file at `rate_hz`.
pub fn write_wav(path: &Path, rate_hz: u32, samples: &[f32]) -> std::io::Result<()> {
    let data = (samples.len() * 2) as u32;
    let mut bytes = Vec::with_capacity(44 + data as usize);
    bytes.extend_from_slice(b"RIFF");
    bytes.extend_from_slice(&(36 + data).to_le_bytes());
    bytes.extend_from_slice(b"WAVEfmt ");
    bytes.extend_from_slice(&16u32.to_le_bytes());
    bytes.extend_from_slice(&1u16.to_le_bytes()); // PCM
    bytes.extend_from_slice(&1u16.to_le_bytes()); // mono
    bytes.extend_from_slice(&rate_hz.to_le_bytes());
    bytes.extend_from_slice(&(rate_hz * 2).to_le_bytes());
    bytes.extend_from_slice(&2u16.to_le_bytes());
    bytes.extend_from_slice(&16u16.to_le_bytes());
    bytes.extend_from_slice(b"data");
    bytes.extend_from_slice(&data.to_le_bytes());
    for &s in samples {
        let v = (s.clamp(-1.0, 1.0) * 32767.0).round() as i16;
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    crate::report::write_atomic(path, &bytes)
}

/// Lobes on each side of the Lanczos kernel.
const LOBES: i64 = 16;

/// The band-limited value of samples `x` at the fractional index `u` (0 outside).
fn lanczos(x: &[f64], u: f64) -> f64 {
    let sinc = |v: f64| {
        if v.abs() < 1e-12 {
            1.0
        } else {
            let p = std::f64::consts::PI * v;
            p.sin() / p
        }
    };
    let i = u.floor() as i64;
    (i - LOBES + 1..=i + LOBES)
        .filter(|&m| m >= 0 && (m as usize) < x.len())
        .map(|m| {
            let d = u - m as f64;
            x[m as usize] * sinc(d) * sinc(d / LOBES as f64)
        })
        .sum()
}
