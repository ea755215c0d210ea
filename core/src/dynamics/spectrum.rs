//! Spectra of a uniformly sampled signal: the single-sided amplitude spectrum (in the
//! signal's unit: a tone of amplitude A reads A at its bin centre with any window, and
//! with the flat-top window within 0.12 % (0.01 dB) wherever it falls between bins) and Welch's power
//! spectral density (unit²/Hz), computed as `scipy.signal.welch(x, fs, window="hann",
//! nperseg=L, noverlap=L/2, detrend="constant", scaling="density")` does — the stored
//! comparison is core/tests/data/welch; L is the largest power of two ≤ N/8 unless
//! given. Peaks are refined between bins by the parabola through the log amplitudes of
//! the peak and its neighbours (exact for a Gaussian main lobe, close for Hann).

use realfft::RealFftPlanner;

use super::signal::{Detrend, Window, coherent_gain, detrend};
use super::{DynamicsError, check_positive, check_samples};

/// A single-sided spectrum: bin frequencies and one value per bin.
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    /// Bin frequencies (Hz): k·fs/N, k = 0 … N/2.
    pub freq_hz: Vec<f64>,
    /// Amplitude (the signal's unit) or density (unit²/Hz) per bin.
    pub values: Vec<f64>,
}

thread_local! {
    /// One planner per thread: it keeps the plans of the lengths already seen.
    static PLANNER: std::cell::RefCell<RealFftPlanner<f64>> =
        std::cell::RefCell::new(RealFftPlanner::new());
}

/// The magnitudes² of the real FFT of `x` (N/2 + 1 bins).
fn power_bins(x: &[f64]) -> Vec<f64> {
    let fft = PLANNER.with(|p| p.borrow_mut().plan_fft_forward(x.len()));
    let mut input = x.to_vec();
    let mut output = fft.make_output_vec();
    fft.process(&mut input, &mut output)
        .expect("buffers sized by the plan");
    output.iter().map(|c| c.norm_sqr()).collect()
}

/// The `count` largest local maxima of a spectrum (frequency, value), past the 0 Hz
/// bin, that stand ten times above its median (the noise floor), largest first: the
/// peaks the figures and the Spectra tab label.
pub fn largest_peaks(s: &Spectrum, count: usize) -> Vec<(f64, f64)> {
    let v = &s.values;
    let mut sorted = v.clone();
    let median = crate::stats::median(&mut sorted).unwrap_or(0.0);
    let mut peaks: Vec<(f64, f64)> = (2..v.len().saturating_sub(1))
        .filter(|&k| v[k] > v[k - 1] && v[k] >= v[k + 1] && v[k] > 10.0 * median)
        .map(|k| (s.freq_hz[k], v[k]))
        .collect();
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
    peaks.truncate(count);
    peaks
}

/// Bin frequencies of an n-point transform at rate fs.
fn bin_frequencies(n: usize, fs: f64) -> Vec<f64> {
    (0..=n / 2).map(|k| k as f64 * fs / n as f64).collect()
}

/// Whether bin k of an n-point single-sided spectrum stands for two (±f) bins.
fn doubled(k: usize, n: usize) -> bool {
    k > 0 && !(n.is_multiple_of(2) && k == n / 2)
}

/// The single-sided amplitude spectrum of `x` sampled at `fs_hz`, after `trend` is
/// taken off, through `window`: |X_k|·2/(N·coherent gain) (not doubled at 0 Hz and at
/// the Nyquist frequency).
pub fn amplitude_spectrum(
    x: &[f64],
    fs_hz: f64,
    window: Window,
    trend: Detrend,
) -> Result<Spectrum, DynamicsError> {
    check_samples(x, 2)?;
    check_positive("the sample rate (Hz)", fs_hz)?;
    let n = x.len();
    let w = window.cached(n);
    let scale = n as f64 * coherent_gain(&w[..]);
    let xw: Vec<f64> = detrend(x, trend)
        .iter()
        .zip(w.iter())
        .map(|(v, w)| v * w)
        .collect();
    let values = power_bins(&xw)
        .iter()
        .enumerate()
        .map(|(k, p)| p.sqrt() / scale * if doubled(k, n) { 2.0 } else { 1.0 })
        .collect();
    Ok(Spectrum {
        freq_hz: bin_frequencies(n, fs_hz),
        values,
    })
}

/// The Welch segment length used for `n` samples: the largest power of two ≤ n/8 (at
/// least 8, at most n).
pub fn default_segment(n: usize) -> usize {
    let target = (n / 8).max(8).min(n.max(1));
    1 << target.ilog2()
}

/// Welch's PSD (unit²/Hz) of `x` sampled at `fs_hz`: Hann segments of `segment`
/// samples (default [`default_segment`]) overlapping by half, each with its mean taken
/// off, |X|²/(fs·Σw²) averaged over the segments, doubled but at 0 Hz and Nyquist.
pub fn welch(x: &[f64], fs_hz: f64, segment: Option<usize>) -> Result<Spectrum, DynamicsError> {
    check_positive("the sample rate (Hz)", fs_hz)?;
    let length = segment.unwrap_or_else(|| default_segment(x.len()));
    check_samples(x, length.max(8))?;
    let w = Window::Hann.cached(length);
    let scale = fs_hz * w.iter().map(|v| v * v).sum::<f64>();
    let step = length - length / 2;
    let mut sum = vec![0.0; length / 2 + 1];
    let mut segments = 0;
    let mut start = 0;
    while start + length <= x.len() {
        let seg = detrend(&x[start..start + length], Detrend::Mean);
        let xw: Vec<f64> = seg.iter().zip(w.iter()).map(|(v, w)| v * w).collect();
        for (s, p) in sum.iter_mut().zip(power_bins(&xw)) {
            *s += p;
        }
        segments += 1;
        start += step;
    }
    let values = sum
        .iter()
        .enumerate()
        .map(|(k, s)| s / (scale * segments as f64) * if doubled(k, length) { 2.0 } else { 1.0 })
        .collect();
    Ok(Spectrum {
        freq_hz: bin_frequencies(length, fs_hz),
        values,
    })
}

/// A spectral peak refined between bins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Frequency (Hz).
    pub freq_hz: f64,
    /// The value there (interpolated).
    pub value: f64,
    /// The bin it is nearest.
    pub bin: usize,
}

/// The largest value of `spectrum` between `lo_hz` and `hi_hz` (0 Hz left out), refined
/// by the parabola through the logarithms of it and its neighbours; None when the band
/// holds no bin with neighbours.
pub fn peak(spectrum: &Spectrum, lo_hz: f64, hi_hz: f64) -> Option<Peak> {
    let v = &spectrum.values;
    let f = &spectrum.freq_hz;
    let k = (1..v.len().saturating_sub(1))
        .filter(|&k| f[k] >= lo_hz && f[k] <= hi_hz)
        .max_by(|&a, &b| v[a].total_cmp(&v[b]))?;
    let df = f[1] - f[0];
    let (a, b, c) = (
        v[k - 1].max(1e-300).ln(),
        v[k].max(1e-300).ln(),
        v[k + 1].max(1e-300).ln(),
    );
    let den = a - 2.0 * b + c;
    let (shift, value) = if den < 0.0 {
        let d = (0.5 * (a - c) / den).clamp(-0.5, 0.5);
        (d, (b - 0.25 * (a - c) * d).exp())
    } else {
        (0.0, v[k])
    };
    Some(Peak {
        freq_hz: f[k] + shift * df,
        value,
        bin: k,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(n: usize, fs: f64, f: f64, a: f64, phase: f64) -> Vec<f64> {
        (0..n)
            .map(|i| a * (2.0 * std::f64::consts::PI * f * i as f64 / fs + phase).cos())
            .collect()
    }

    #[test]
    fn a_tone_reads_its_amplitude_and_parseval_holds() {
        // At a bin centre every window reads the amplitude.
        let (n, fs) = (1000, 500.0);
        for w in [Window::Rectangular, Window::Hann, Window::FlatTop] {
            let s = amplitude_spectrum(&tone(n, fs, 40.0, 2.5, 0.3), fs, w, Detrend::Mean).unwrap();
            assert!((s.values[80] - 2.5).abs() < 1e-9, "{w:?}: {}", s.values[80]);
        }
        // Half a bin off (the worst place) the flat-top reads it within 0.12 % (0.01 dB).
        let s = amplitude_spectrum(
            &tone(n, fs, 40.25, 2.5, 0.3),
            fs,
            Window::FlatTop,
            Detrend::Mean,
        )
        .unwrap();
        let top = s.values.iter().cloned().fold(0.0, f64::max);
        assert!((top / 2.5 - 1.0).abs() < 1.2e-3, "{top}");
        // Parseval (rectangular window): the mean square is the sum of the single-sided
        // amplitudes' squares, halved but at 0 Hz and Nyquist.
        for n in [256, 255] {
            let x: Vec<f64> = (0..n)
                .map(|i| ((i * i) as f64 * 0.37).sin() + 0.2)
                .collect();
            let s = amplitude_spectrum(&x, 1.0, Window::Rectangular, Detrend::None).unwrap();
            let power: f64 = s
                .values
                .iter()
                .enumerate()
                .map(|(k, a)| if doubled(k, n) { a * a / 2.0 } else { a * a })
                .sum();
            let mean_square = x.iter().map(|v| v * v).sum::<f64>() / n as f64;
            assert!((power / mean_square - 1.0).abs() < 1e-12, "n = {n}");
        }
    }

    #[test]
    fn the_peak_between_bins_is_found_to_a_fraction_of_a_bin() {
        let (n, fs) = (2048, 1000.0);
        let s = amplitude_spectrum(
            &tone(n, fs, 37.89, 1.0, 0.0),
            fs,
            Window::Hann,
            Detrend::Mean,
        )
        .unwrap();
        let p = peak(&s, 1.0, 500.0).unwrap();
        let bin = fs / n as f64;
        assert!((p.freq_hz - 37.89).abs() < 0.05 * bin, "{} Hz", p.freq_hz);
        assert_eq!(default_segment(10_000), 1024);
        assert_eq!(default_segment(100), 8);
    }
}
