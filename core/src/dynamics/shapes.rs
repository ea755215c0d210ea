//! Operating deflection shapes and mode fits: every marker's harmonic at a frequency
//! (per axis, from its trajectory, missing frames left out), the excitation frequency
//! found as the strongest peak common to the markers, the shape signed by phase
//! relative to a reference marker, the clamped–free Euler–Bernoulli mode shapes
//! (φn(x) = cosh knx − cos knx − σn (sinh knx − sin knx), the formula `synth` moves its
//! beam with) fitted to a shape for scale and mode number, and the modal assurance
//! criterion (MAC) between shapes.
//!
//! Frames: the trajectories' world frame (mm); x along the beam is measured from its
//! clamp (mm).

use super::DynamicsError;
use super::harmonic::{Harmonic, sine_fit};
use super::signal::{Detrend, Window};
use super::spectrum::{amplitude_spectrum, peak};
use crate::tracks::Trajectories;

/// Dimensionless eigenvalues knL of the clamped-free beam, modes 1–5.
pub const CANTILEVER_KL: [f64; 5] = [
    1.875_104_068_711_961,
    4.694_091_132_974_175,
    7.854_757_438_237_613,
    10.995_540_734_875_467,
    14.137_168_391_046_47,
];

/// Mode shape φn(x) and its slope dφn/dx (1/mm) of a clamped-free beam of
/// `length_mm` at `x_mm` from the clamp (mode 1-based, up to 5).
pub fn cantilever_mode(mode: usize, x_mm: f64, length_mm: f64) -> (f64, f64) {
    let kl = CANTILEVER_KL[mode - 1];
    let k = kl / length_mm;
    let sigma = (kl.sinh() - kl.sin()) / (kl.cosh() + kl.cos());
    let kx = k * x_mm;
    let phi = kx.cosh() - kx.cos() - sigma * (kx.sinh() - kx.sin());
    let dphi = k * (kx.sinh() + kx.sin() - sigma * (kx.cosh() - kx.cos()));
    (phi, dphi)
}

/// Marker `j`'s samples of `axis` (0 x, 1 y, 2 z): times and values of the frames it
/// has.
fn samples(traj: &Trajectories, j: usize, axis: usize) -> (Vec<f64>, Vec<f64>) {
    (0..traj.frames())
        .filter_map(|f| traj.get(f, j).map(|p| (traj.t_s[f], p[axis])))
        .unzip()
}

/// Every marker's harmonic at `freq_hz` per axis (None where a marker has too few
/// frames or the fit is singular).
pub fn marker_harmonics(traj: &Trajectories, freq_hz: f64) -> Vec<[Option<Harmonic>; 3]> {
    use rayon::prelude::*;
    (0..traj.markers)
        .into_par_iter()
        .map(|j| {
            std::array::from_fn(|axis| {
                let (t, x) = samples(traj, j, axis);
                sine_fit(&t, &x, freq_hz).ok()
            })
        })
        .collect()
}

/// The excitation frequency: the strongest peak (Hz) of the markers' amplitude
/// spectra summed (Hann, trend off; gaps up to 5 % of a series bridged, series with
/// more left out) between
/// `lo_hz` and `hi_hz`, refined to where the sine fits of the series that carry the
/// peak most leave the least residual (golden section within half a bin).
pub fn excitation_frequency(
    traj: &Trajectories,
    lo_hz: f64,
    hi_hz: f64,
) -> Result<f64, DynamicsError> {
    let n = traj.frames();
    if n < 8 {
        return Err(DynamicsError::TooShort {
            needed: 8,
            found: n,
        });
    }
    let fs = (n - 1) as f64 / (traj.t_s[n - 1] - traj.t_s[0]);
    super::check_positive("the frame rate (Hz)", fs)?;
    let mut total: Option<super::spectrum::Spectrum> = None;
    let mut series = Vec::new();
    for j in 0..traj.markers {
        for axis in 0..3 {
            let (t, x) = samples(traj, j, axis);
            // The spectrum needs every frame: gaps of a few frames are bridged (as the
            // analysis's spectra bridge them); the fits below use the samples there are.
            let missing = n - t.len();
            if t.len() < 2 || missing as f64 > super::signal::MAX_GAP_FRACTION * n as f64 {
                continue;
            }
            let full: Vec<f64> = if missing == 0 {
                x.clone()
            } else {
                let v: Vec<f64> = (0..n)
                    .map(|f| traj.get(f, j).map_or(f64::NAN, |p| p[axis]))
                    .collect();
                super::signal::bridge_gaps(&v)
            };
            let s = amplitude_spectrum(&full, fs, Window::Hann, Detrend::Linear)?;
            match &mut total {
                Some(sum) => sum
                    .values
                    .iter_mut()
                    .zip(&s.values)
                    .for_each(|(a, b)| *a += b),
                None => total = Some(s.clone()),
            }
            series.push((s, t, x));
        }
    }
    let total = total.ok_or(DynamicsError::NoCompleteSeries {
        fraction: super::signal::MAX_GAP_FRACTION,
    })?;
    let rough = peak(&total, lo_hz, hi_hz).ok_or(DynamicsError::TooShort {
        needed: 3,
        found: total.values.len(),
    })?;
    // The refinement follows the series that carry the peak most: a few are as good as
    // all, at a fraction of the cost.
    series.sort_by(|a, b| b.0.values[rough.bin].total_cmp(&a.0.values[rough.bin]));
    series.truncate(REFINING_SERIES);
    // The least-squares frequency: where the fits leave least (a fitted amplitude can
    // peak beside the true frequency on a finite record; the residual cannot).
    let explained = |f: f64| -> f64 {
        -series
            .iter()
            .filter_map(|(_, t, x)| sine_fit(t, x, f).ok())
            .map(|h| h.residual_rms * h.residual_rms)
            .sum::<f64>()
    };
    let half_bin = 0.5 * fs / n as f64;
    Ok(super::golden_max(
        explained,
        (rough.freq_hz - half_bin, rough.freq_hz + half_bin),
        GOLDEN_STEPS,
    ))
}

/// Series (marker and axis) the excitation frequency is refined on: those with the
/// most of the peak.
const REFINING_SERIES: usize = 3;

/// Golden-section steps refining the frequency within half a bin: the bracket shrinks
/// to 0.618²⁴ ≈ 1e-5 of it.
const GOLDEN_STEPS: usize = 24;

/// The operating deflection shape along one axis: each marker's amplitude, signed by
/// whether it moves with (+) or against (−) marker `reference` (its phase within 90° of
/// the reference's or not); None where a marker has no harmonic.
pub fn signed_shape(
    harmonics: &[[Option<Harmonic>; 3]],
    axis: usize,
    reference: usize,
) -> Vec<Option<f64>> {
    let phase0 = harmonics
        .get(reference)
        .and_then(|h| h[axis])
        .map(|h| h.phase_rad);
    harmonics
        .iter()
        .map(|h| {
            let h = h[axis]?;
            let sign = match phase0 {
                Some(p0) if (h.phase_rad - p0).cos() < 0.0 => -1.0,
                _ => 1.0,
            };
            Some(sign * h.amplitude)
        })
        .collect()
}

/// The modal assurance criterion of two real shapes: (aᵀb)² / (aᵀa · bᵀb), in [0, 1].
pub fn mac(a: &[f64], b: &[f64]) -> f64 {
    let dot = |u: &[f64], v: &[f64]| u.iter().zip(v).map(|(x, y)| x * y).sum::<f64>();
    let (ab, aa, bb) = (dot(a, b), dot(a, a), dot(b, b));
    if aa > 0.0 && bb > 0.0 {
        ab * ab / (aa * bb)
    } else {
        0.0
    }
}

/// A clamped-free mode fitted to a measured shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeFit {
    /// Mode number (1-based).
    pub mode: usize,
    /// The shape ≈ scale · φn(x) (the shape's unit).
    pub scale: f64,
    /// MAC of the shape and φn.
    pub mac: f64,
    /// RMS of shape − scale · φn (the shape's unit).
    pub residual_rms: f64,
}

/// Fits modes 1…`modes` (up to 5) of a clamped-free beam of `length_mm` to `shape`
/// sampled at `x_mm` from the clamp; the best by MAC. None with fewer than 2 points.
pub fn fit_cantilever_mode(
    x_mm: &[f64],
    shape: &[f64],
    length_mm: f64,
    modes: usize,
) -> Option<ModeFit> {
    if x_mm.len() != shape.len() || shape.len() < 2 || !(length_mm > 0.0) {
        return None;
    }
    (1..=modes.clamp(1, CANTILEVER_KL.len()))
        .map(|mode| {
            let phi: Vec<f64> = x_mm
                .iter()
                .map(|x| cantilever_mode(mode, *x, length_mm).0)
                .collect();
            let pp: f64 = phi.iter().map(|p| p * p).sum();
            let scale = phi.iter().zip(shape).map(|(p, s)| p * s).sum::<f64>() / pp;
            let residual = phi
                .iter()
                .zip(shape)
                .map(|(p, s)| (s - scale * p).powi(2))
                .sum::<f64>();
            ModeFit {
                mode,
                scale,
                mac: mac(&phi, shape),
                residual_rms: (residual / shape.len() as f64).sqrt(),
            }
        })
        .max_by(|a, b| a.mac.total_cmp(&b.mac))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Preset, SynthOptions, synthesize};

    /// The synthetic rig's truth: frequency, Z shape and mode number recovered.
    #[test]
    fn the_true_motion_of_both_presets_gives_its_frequency_shape_and_mode() {
        for (preset, mode) in [(Preset::BeamMode1, 1), (Preset::BeamMode2, 2)] {
            let rec = synthesize(&SynthOptions {
                preset,
                frames: 1000,
                ..SynthOptions::default()
            })
            .unwrap();
            let f = excitation_frequency(&rec.truth, 1.0, 0.45 * rec.rig.fps).unwrap();
            assert!(
                (f / rec.frequency_hz - 1.0).abs() < 1e-3,
                "{preset:?}: {f} Hz, truth {} Hz",
                rec.frequency_hz
            );
            let harmonics = marker_harmonics(&rec.truth, f);
            let tip = rec.truth.markers - 2;
            let shape: Vec<f64> = signed_shape(&harmonics, 2, tip)
                .into_iter()
                .map(|v| v.unwrap())
                .collect();
            let x: Vec<f64> = (0..rec.truth.markers)
                .map(|j| rec.motion.beam_x_mm(j))
                .collect();
            let fit = fit_cantilever_mode(&x, &shape, rec.motion.beam_length_mm(), 3).unwrap();
            println!(
                "{preset:?}: {f:.4} Hz (truth {:.4}), mode {} MAC {:.6}, residual {:.4} mm",
                rec.frequency_hz, fit.mode, fit.mac, fit.residual_rms
            );
            assert_eq!(fit.mode, mode, "{preset:?}");
            assert!(fit.mac >= 0.999, "{preset:?}: MAC {}", fit.mac);
        }
        assert!((mac(&[1.0, 2.0], &[2.0, 4.0]) - 1.0).abs() < 1e-15);
        assert!(mac(&[1.0, 0.0], &[0.0, 1.0]).abs() < 1e-15);
    }
}
