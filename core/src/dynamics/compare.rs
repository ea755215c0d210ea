//! Comparison with a reference sensor (a laser vibrometer's displacement, say) that
//! sampled the same point at its own rate on its own clock: the reference is resampled
//! onto the camera's times (cubic Hermite: linear resampling alone errs by up to 3 %
//! of a vibration sampled 12 times per period), the clock offset found by cross-correlation
//! (`crate::sync::offset`, parabola) and refined between samples to where the aligned
//! pair differs least, and the aligned pair
//! compared after each has its mean taken off: RMSE, NRMSE = RMSE / (max − min) of the
//! reference as the binocular paper defines it, the largest error, and the amplitude
//! and phase of each at the excitation frequency.
//!
//! A vibration repeats: its correlation has a peak every period, so the offset is
//! looked for within `max_offset_s` only, and a second peak nearly as high as the
//! first is an error (ambiguous alignment), never a silent pick.
//!
//! Convention (as `sync`): an offset of +d means the reference stamps a happening at
//! t + d that the camera stamps at t.

use super::harmonic::{Harmonic, sine_fit};
use super::{DynamicsError, check_positive, check_samples};
use crate::sync::{PeakFit, interpolate_cubic as interpolate, offset};

/// The figures of a comparison (the signals' unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// The reference's clock minus the camera's (s).
    pub offset_s: f64,
    /// Correlation at the offset (−1 to 1).
    pub correlation: f64,
    /// Samples compared.
    pub samples: usize,
    /// Root-mean-square of camera − reference.
    pub rmse: f64,
    /// RMSE / (max − min of the reference).
    pub nrmse: f64,
    /// Largest |camera − reference|.
    pub max_error: f64,
    /// The camera's and the reference's harmonic at the frequency, when given.
    pub harmonics: Option<(Harmonic, Harmonic)>,
}

/// A comparison that cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// The signals themselves.
    #[error(transparent)]
    Signal(#[from] DynamicsError),
    /// The cross-correlation.
    #[error("aligning the reference: {0}")]
    Sync(#[from] crate::sync::SyncError),
    /// The camera's and the reference's records do not overlap enough.
    #[error("the reference covers {overlap} of the camera's samples; at least {needed} are needed")]
    Overlap {
        /// Camera samples inside the reference's span.
        overlap: usize,
        /// The least accepted.
        needed: usize,
    },
    /// Two lags correlate almost equally: the signal repeats within the search.
    #[error(
        "the alignment is ambiguous: offsets {best_s:.6} s and {other_s:.6} s correlate {best:.3} and {other:.3}; \
         give a smaller largest offset (under half the vibration's period) or a record with a transient"
    )]
    Ambiguous {
        /// The best offset (s).
        best_s: f64,
        /// The rival offset (s).
        other_s: f64,
        /// Their correlations.
        best: f64,
        /// See `best`.
        other: f64,
    },
}

/// Golden-section steps refining the offset within ±1 sample (0.618³⁰ ≈ 5e-7 of it).
const REFINE_STEPS: usize = 30;

/// The camera's samples with the reference beside them: (t, camera, reference).
struct Aligned {
    pairs: Vec<(f64, f64, f64)>,
}

impl Aligned {
    /// Camera − reference, each about its own mean.
    fn errors(&self) -> Vec<f64> {
        let n = self.pairs.len().max(1) as f64;
        let mx = self.pairs.iter().map(|p| p.1).sum::<f64>() / n;
        let mr = self.pairs.iter().map(|p| p.2).sum::<f64>() / n;
        self.pairs.iter().map(|p| (p.1 - mx) - (p.2 - mr)).collect()
    }

    fn rmse(&self) -> f64 {
        let e = self.errors();
        (e.iter().map(|e| e * e).sum::<f64>() / e.len().max(1) as f64).sqrt()
    }
}

/// Peaks within this fraction of the best make the alignment ambiguous.
const AMBIGUOUS_PEAK: f64 = 0.95;

/// Compares the camera's samples (`camera_t` uniform, s) with the reference's, its
/// offset looked for within ±`max_offset_s`; harmonics at `freq_hz` when given.
pub fn compare(
    (camera_t, camera_x): (&[f64], &[f64]),
    (reference_t, reference_x): (&[f64], &[f64]),
    max_offset_s: f64,
    freq_hz: Option<f64>,
) -> Result<Comparison, CompareError> {
    check_samples(camera_x, 16)?;
    check_samples(reference_x, 16)?;
    check_positive("the largest offset (s)", max_offset_s)?;
    if camera_t.len() != camera_x.len() || reference_t.len() != reference_x.len() {
        return Err(DynamicsError::Lengths {
            times: camera_t.len().min(reference_t.len()),
            values: camera_x.len().min(reference_x.len()),
        }
        .into());
    }
    let n = camera_t.len();
    let dt = (camera_t[n - 1] - camera_t[0]) / (n - 1) as f64;
    check_positive("the camera's sample interval (s)", dt)?;
    // The camera's samples the reference covers, and the reference there.
    let covered: Vec<(f64, f64, f64)> = camera_t
        .iter()
        .zip(camera_x)
        .filter_map(|(&t, &x)| interpolate(reference_t, reference_x, t).map(|r| (t, x, r)))
        .collect();
    // Lags beyond the record are no lags: bounded before any arithmetic on them.
    let max_lag = (max_offset_s / dt).ceil().min(covered.len() as f64) as usize;
    let needed = 4 * max_lag.max(8);
    if covered.len() < needed {
        return Err(CompareError::Overlap {
            overlap: covered.len(),
            needed,
        });
    }
    let a: Vec<f64> = covered.iter().map(|c| c.1).collect();
    let b: Vec<f64> = covered.iter().map(|c| c.2).collect();
    let sync = offset(&a, &b, dt, max_lag, PeakFit::Parabola, None)?;
    let best = sync.correlation.iter().cloned().fold(f64::MIN, f64::max);
    let best_lag = sync
        .correlation
        .iter()
        .position(|&c| c == best)
        .unwrap_or(0);
    // Another local maximum, away from the best, nearly as high.
    let c = &sync.correlation;
    if let Some(k) = (1..c.len().saturating_sub(1))
        .filter(|&k| k.abs_diff(best_lag) > 2 && c[k] >= c[k - 1] && c[k] >= c[k + 1])
        .max_by(|&x, &y| c[x].total_cmp(&c[y]))
        && c[k] >= AMBIGUOUS_PEAK * best
    {
        return Err(CompareError::Ambiguous {
            best_s: sync.offset,
            other_s: (k as f64 - max_lag as f64) * dt,
            best,
            other: c[k],
        });
    }
    // The correlation's peak is good to a fraction of a sample; a vibration moving at
    // v turns an offset error δ into an error v·δ, so the offset is refined to where
    // the aligned pair differs least (golden section within a sample either side).
    let aligned = |d: f64| -> Aligned {
        let pairs: Vec<(f64, f64, f64)> = camera_t
            .iter()
            .zip(camera_x)
            .filter_map(|(&t, &x)| interpolate(reference_t, reference_x, t + d).map(|r| (t, x, r)))
            .collect();
        Aligned { pairs }
    };
    let offset_s = super::golden_max(
        |d| -aligned(d).rmse(),
        (sync.offset - dt, sync.offset + dt),
        REFINE_STEPS,
    );
    let best_pair = aligned(offset_s);
    let pairs = &best_pair.pairs;
    let errors = best_pair.errors();
    let rmse = best_pair.rmse();
    let (lo, hi) = pairs.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p.2), hi.max(p.2))
    });
    let harmonics = match freq_hz {
        Some(f) => {
            let t: Vec<f64> = pairs.iter().map(|p| p.0).collect();
            let x: Vec<f64> = pairs.iter().map(|p| p.1).collect();
            let r: Vec<f64> = pairs.iter().map(|p| p.2).collect();
            Some((sine_fit(&t, &x, f)?, sine_fit(&t, &r, f)?))
        }
        None => None,
    };
    Ok(Comparison {
        offset_s,
        correlation: sync.peak,
        samples: pairs.len(),
        rmse,
        nrmse: if hi > lo { rmse / (hi - lo) } else { f64::NAN },
        max_error: errors.iter().fold(0.0, |m, e| m.max(e.abs())),
        harmonics,
    })
}
