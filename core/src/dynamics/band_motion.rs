//! A point's motion inside a frequency band, as the dual-stereo paper (004) reports a
//! structure's: the displacement histories through a zero-phase Butterworth band-pass
//! (the results layer's filter, [`super::analysis::filter`]; the paper's is third
//! order, 0.1–10 Hz), the direction of largest motion by SVD ([`dominant_direction`]),
//! and along it the amplitude spectrum's peaks and Welch's PSD. The frames where the
//! filter settles are left out of every figure.
//!
//! Units: mm, s, Hz; PSD in mm²/Hz.

use nalgebra::{DMatrix, Vector3};

use super::analysis::{AnalysisError, BandPass, filter, frame_rate};
use super::signal::{Detrend, Window};
use super::spectrum::{Peak, Spectrum, amplitude_spectrum, largest_peaks, peak, welch};
use crate::tracks::Trajectories;

/// The paper's band-pass: third-order Butterworth, 0.1–10 Hz.
pub const PAPER_BAND: BandPass = BandPass {
    lo_hz: 0.1,
    hi_hz: 10.0,
    order: 3,
};

/// How many spectral peaks are reported per point.
pub const PEAKS: usize = 3;

/// One point's motion in the band.
#[derive(Debug, Clone)]
pub struct BandMotion {
    /// The marker.
    pub marker: usize,
    /// RMS of the filtered displacement per axis (mm), over the settled frames.
    pub rms_mm: [f64; 3],
    /// The unit direction of largest motion (the trajectories' frame).
    pub direction: Vector3<f64>,
    /// RMS along it (mm).
    pub along_rms_mm: f64,
    /// The largest peaks of the amplitude spectrum along it (Hann window, refined
    /// between bins; value in mm), largest first, those standing ten times above the
    /// spectrum's median.
    pub peaks: Vec<Peak>,
    /// Welch's PSD along it (mm²/Hz).
    pub psd: Spectrum,
}

/// What [`band_motion`] gives.
#[derive(Debug, Clone)]
pub struct BandAnalysis {
    /// The band applied (None: the histories as they are, the mean taken off).
    pub band: Option<BandPass>,
    /// The frame rate (Hz).
    pub fs_hz: f64,
    /// The filtered histories (mm; all frames, the settling ones included).
    pub filtered: Trajectories,
    /// Frames at each end left out of the figures while the filter settles.
    pub settling_frames: usize,
    /// The points with a motion (in marker order).
    pub motions: Vec<BandMotion>,
    /// The points left out, and why.
    pub left_out: Vec<String>,
}

/// The motion of every point of `traj` (mm, evenly spaced frames) in `band`.
pub fn band_motion(
    traj: &Trajectories,
    band: Option<BandPass>,
) -> Result<BandAnalysis, AnalysisError> {
    let n = traj.frames();
    if n < 16 {
        return Err(super::DynamicsError::TooShort {
            needed: 16,
            found: n,
        }
        .into());
    }
    let fs_hz = frame_rate(&traj.t_s)?;
    let mut left_out = Vec::new();
    let (filtered, settling_frames) = match band {
        Some(b) => filter(traj, b, fs_hz, 3, &mut left_out)?,
        None => (traj.clone(), 0),
    };
    let kept = settling_frames..n - settling_frames;
    let mut motions = Vec::new();
    for marker in 0..traj.markers {
        let seen: Vec<Vector3<f64>> = kept
            .clone()
            .filter_map(|f| filtered.get(f, marker))
            .collect();
        if seen.len() < 16 {
            if (0..n).any(|f| filtered.get(f, marker).is_some()) {
                left_out.push(format!(
                    "marker {marker}: {} frames past the filter's start-up, too few for a spectrum",
                    seen.len()
                ));
            }
            continue;
        }
        let mean = seen.iter().sum::<Vector3<f64>>() / seen.len() as f64;
        let centred: Vec<Vector3<f64>> = seen.iter().map(|p| p - mean).collect();
        let rms = |x: &mut dyn Iterator<Item = f64>| {
            (x.map(|v| v * v).sum::<f64>() / centred.len() as f64).sqrt()
        };
        let rms_mm = [0, 1, 2].map(|a| rms(&mut centred.iter().map(|p| p[a])));
        let Some(direction) = dominant_direction(&centred) else {
            continue;
        };
        // The bridged series along the direction (gaps hold their neighbours' line).
        let along: Vec<f64> = kept
            .clone()
            .map(|f| {
                filtered
                    .get(f, marker)
                    .map_or(f64::NAN, |p| (p - mean).dot(&direction))
            })
            .collect();
        let along = super::signal::bridge_gaps(&along);
        let spectrum = amplitude_spectrum(&along, fs_hz, Window::Hann, Detrend::Mean)?;
        let df = spectrum.freq_hz[1] - spectrum.freq_hz[0];
        let peaks = largest_peaks(&spectrum, PEAKS)
            .into_iter()
            .filter_map(|(f, _)| peak(&spectrum, f - 0.5 * df, f + 0.5 * df))
            .collect();
        motions.push(BandMotion {
            marker,
            rms_mm,
            direction,
            along_rms_mm: rms(&mut along.iter().copied()),
            peaks,
            psd: welch(&along, fs_hz, None)?,
        });
    }
    Ok(BandAnalysis {
        band,
        fs_hz,
        filtered,
        settling_frames,
        motions,
        left_out,
    })
}

/// The unit direction along which `displacements` (mm, one per frame) move most: the
/// first right singular vector of the centred history; None with fewer than two.
pub fn dominant_direction(displacements: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    if displacements.len() < 2 {
        return None;
    }
    let mean = displacements.iter().sum::<Vector3<f64>>() / displacements.len() as f64;
    let m = DMatrix::from_fn(displacements.len(), 3, |i, a| displacements[i][a] - mean[a]);
    let svd = m.svd(false, true);
    let v_t = svd.v_t?;
    let (k, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    Some(Vector3::new(v_t[(k, 0)], v_t[(k, 1)], v_t[(k, 2)]).normalize())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_moving_at_two_frequencies_along_a_line_gives_both_peaks_and_the_line() {
        // 50 s at 60 frames/s: 8 mm at 1.3 Hz and 3 mm at 2.7 Hz along (3, −4, 0)/5,
        // a slow drift of 20 mm at 0.02 Hz that the band takes off, and 0.1 mm of
        // 20 Hz that it does too.
        let fs = 60.0;
        let n = 3000;
        let t: Vec<f64> = (0..n).map(|f| f as f64 / fs).collect();
        let mut traj = Trajectories::new(t.clone(), 2);
        let d = Vector3::new(0.6, -0.8, 0.0);
        let tau = std::f64::consts::TAU;
        for (f, &t) in t.iter().enumerate() {
            let s = 8.0 * (tau * 1.3 * t).sin() + 3.0 * (tau * 2.7 * t + 1.0).sin();
            let drift = 20.0 * (tau * 0.02 * t).sin();
            let hf = 0.1 * (tau * 20.0 * t).sin();
            traj.set(
                f,
                0,
                Vector3::new(100.0, 0.0, 5000.0) + d * s + Vector3::new(0.0, 0.0, drift + hf),
            );
            // Marker 1 is seen in 10 frames only.
            if f < 10 {
                traj.set(f, 1, Vector3::zeros());
            }
        }
        let a = band_motion(&traj, Some(PAPER_BAND)).unwrap();
        assert_eq!(a.motions.len(), 1);
        assert!(
            a.left_out.iter().any(|l| l.starts_with("marker 1")),
            "{:?}",
            a.left_out
        );
        let m = &a.motions[0];
        assert!(
            (m.direction.abs() - d.abs()).norm() < 1e-3,
            "{}",
            m.direction
        );
        // RMS of the two tones: sqrt((8² + 3²)/2) = 6.04 mm along the line.
        assert!(
            (m.along_rms_mm - (36.5f64).sqrt()).abs() < 0.05,
            "{}",
            m.along_rms_mm
        );
        assert!(
            m.rms_mm[2] < 0.05,
            "drift and 20 Hz left in z: {:?}",
            m.rms_mm
        );
        let f: Vec<f64> = m.peaks.iter().map(|p| p.freq_hz).collect();
        assert!(
            (f[0] - 1.3).abs() < 0.013 && (f[1] - 2.7).abs() < 0.027,
            "{f:?}"
        );
        assert!(a.settling_frames > 0 && 4 * a.settling_frames <= n);
        // Welch's PSD peaks at the larger tone too.
        let psd_peak = peak(&m.psd, 0.5, 5.0).unwrap();
        assert!((psd_peak.freq_hz - 1.3).abs() < 0.3, "{}", psd_peak.freq_hz);
    }

    #[test]
    fn the_dominant_direction_is_the_line_of_motion() {
        let d = dominant_direction(
            &(0..50)
                .map(|k| Vector3::new(3.0, -4.0, 0.0) * (k as f64 * 0.3).sin() / 5.0)
                .collect::<Vec<_>>(),
        )
        .unwrap();
        assert!((d.abs() - Vector3::new(0.6, 0.8, 0.0)).norm() < 1e-9, "{d}");
        assert!(dominant_direction(&[Vector3::zeros()]).is_none());
    }
}
