//! Vibration results from displacement histories (the "spectra and deflection shapes"
//! of ARCHITECTURE.md). So far: signal conditioning (`signal`: detrending, windows with their
//! gains), spectra (`spectrum`: the single-sided amplitude spectrum in the signal's
//! unit, Welch's PSD in unit²/Hz as SciPy computes it, peaks with sub-bin
//! interpolation), the amplitude and phase of a signal at one frequency (`harmonic`:
//! least-squares sine fit with its standard deviations), Butterworth filters
//! (`butterworth`: SciPy's design as second-order sections, zero-phase filtering) and
//! deflection shapes (`shapes`: harmonics per marker, the excitation frequency, signed
//! shapes, clamped–free mode fits, MAC) and the comparison with a reference sensor
//! (`compare`: alignment, RMSE, NRMSE) against a reference file (`reference`); error
//! bars from the per-frame covariances and the datum (`uncertainty`); the 6-DOF motion
//! of a rigid body from its tracked points (`rigid`) or from one camera by space
//! resection (`resected`); a moving platform's two stereo pairs (`platform`) and a point's motion in a band
//! with its direction and peaks (`band_motion`); and the whole run over a
//! measurement (`analysis`).
//!
//! Units: time in s, frequency in Hz, the signal in its own unit (mm or px), phases in
//! rad inside the code; a phase is that of a cosine, x(t) = A·cos(2πft + φ) + c.
//! FFTs by `realfft` (rustfft).

pub mod analysis;
pub mod band_motion;
pub mod butterworth;
pub mod compare;
pub mod figures;
pub mod files;
pub mod harmonic;
pub mod platform;
pub mod reference;
pub mod resected;
pub mod rigid;
pub mod shapes;
pub mod signal;
pub mod spectrum;
pub mod uff;
pub mod uncertainty;

/// What stops a dynamics report (CSV, figures, UFF, summary) from being written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file or folder could not be read or written.
    #[error("{path}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A file holds something it should not, or a figure cannot be drawn.
    #[error("{path}: {what}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong, and where.
        what: String,
    },
    /// A history file could not be written.
    #[error(transparent)]
    Tracks(#[from] crate::tracks::TracksError),
}

/// What cannot be computed from a signal.
#[derive(Debug, thiserror::Error)]
pub enum DynamicsError {
    /// Too few samples.
    #[error("{found} samples: this needs at least {needed}")]
    TooShort {
        /// Samples needed.
        needed: usize,
        /// Samples given.
        found: usize,
    },
    /// A rate or frequency that is not a positive finite number.
    #[error("{what} must be a positive number, not {value}")]
    NotPositive {
        /// Which quantity.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// Times and values of different lengths.
    #[error("{times} times but {values} values")]
    Lengths {
        /// Times given.
        times: usize,
        /// Values given.
        values: usize,
    },
    /// A sample that is not a finite number.
    #[error("sample {index} is {value}: a finite number is needed")]
    NotFinite {
        /// Where.
        index: usize,
        /// What it is.
        value: f64,
    },
    /// No series has enough of its frames for a spectrum.
    #[error("no marker has a series with at most {:.0} % of its frames missing: give the excitation frequency", 100.0 * fraction)]
    NoCompleteSeries {
        /// The largest missing fraction a spectrum accepts.
        fraction: f64,
    },
    /// An estimate that needs evenly spaced samples without gaps got others.
    #[error("{method} needs evenly spaced samples without gaps; use the sine fit")]
    Gaps {
        /// The estimate.
        method: &'static str,
    },
    /// The sine fit's equations are singular (the times do not tell a sine from a
    /// constant at this frequency).
    #[error("the times do not determine a sine of {freq_hz} Hz")]
    Singular {
        /// The frequency.
        freq_hz: f64,
    },
}

/// The x in [lo, hi] where the unimodal `f` is largest, by `steps` golden-section steps
/// (the bracket shrinks to 0.618^steps of its width).
pub(crate) fn golden_max(
    f: impl Fn(f64) -> f64,
    (mut lo, mut hi): (f64, f64),
    steps: usize,
) -> f64 {
    let golden = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (hi - golden * (hi - lo), lo + golden * (hi - lo));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..steps {
        if fc > fd {
            hi = d;
            (d, fd) = (c, fc);
            c = hi - golden * (hi - lo);
            fc = f(c);
        } else {
            lo = c;
            (c, fc) = (d, fd);
            d = lo + golden * (hi - lo);
            fd = f(d);
        }
    }
    0.5 * (lo + hi)
}

/// Checks that `x` has at least `needed` finite samples.
pub(crate) fn check_samples(x: &[f64], needed: usize) -> Result<(), DynamicsError> {
    if x.len() < needed {
        return Err(DynamicsError::TooShort {
            needed,
            found: x.len(),
        });
    }
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(DynamicsError::NotFinite {
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// Checks that `value` is a positive finite number.
pub(crate) fn check_positive(what: &'static str, value: f64) -> Result<(), DynamicsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(DynamicsError::NotPositive { what, value })
    }
}
