//! The amplitude and phase of a signal at one frequency. By default by least squares
//! ([`sine_fit`]), the other estimates ([`AmplitudeMethod`]) on request. The fit: x(t) ≈
//! a·cos(2πft) + b·sin(2πft) + c over any record (any number of cycles, uneven times,
//! missing samples left out), so A = √(a² + b²) and φ = atan2(−b, a) for
//! x = A·cos(2πft + φ) + c. Noise-free, it recovers A and φ to rounding; its standard
//! deviations come from the residual (σ̂² = RSS/(n − 3)) through (MᵀM)⁻¹.

use nalgebra::{Matrix3, Vector3};

use super::{DynamicsError, check_positive, check_samples};

/// A fitted harmonic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Harmonic {
    /// Frequency fitted at (Hz).
    pub freq_hz: f64,
    /// Amplitude A, half the peak-to-peak (the signal's unit).
    pub amplitude: f64,
    /// Phase φ of the cosine (rad, in (−π, π]).
    pub phase_rad: f64,
    /// The constant c (the signal's unit).
    pub offset: f64,
    /// RMS of what the fit leaves (the signal's unit).
    pub residual_rms: f64,
    /// σ of the amplitude from the residual (the signal's unit).
    pub amplitude_std: f64,
    /// σ of the phase from the residual (rad).
    pub phase_std_rad: f64,
}

/// Fits a·cos + b·sin + c at `freq_hz` to samples `x` taken at times `t_s` (s).
pub fn sine_fit(t_s: &[f64], x: &[f64], freq_hz: f64) -> Result<Harmonic, DynamicsError> {
    check_positive("the frequency (Hz)", freq_hz)?;
    if t_s.len() != x.len() {
        return Err(DynamicsError::Lengths {
            times: t_s.len(),
            values: x.len(),
        });
    }
    check_samples(x, 4)?;
    check_samples(t_s, 4)?;
    let omega = 2.0 * std::f64::consts::PI * freq_hz;
    // Times from the record's middle keep the columns well conditioned.
    let t0 = 0.5 * (t_s[0] + t_s[t_s.len() - 1]);
    let mut normal = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    let row = |t: f64| {
        let (s, c) = (omega * (t - t0)).sin_cos();
        Vector3::new(c, s, 1.0)
    };
    for (&t, &v) in t_s.iter().zip(x) {
        let r = row(t);
        normal += r * r.transpose();
        rhs += r * v;
    }
    let inverse = normal
        .try_inverse()
        .filter(|m| m.iter().all(|v| v.is_finite()))
        .ok_or(DynamicsError::Singular { freq_hz })?;
    let p = inverse * rhs;
    // RSS = xᵀx − pᵀMᵀx at the solution (one pass over the samples, no second set of
    // sines), about the mean so that the difference keeps its digits.
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let centred_rhs = rhs - normal.column(2) * mean;
    let xx: f64 = x.iter().map(|v| (v - mean).powi(2)).sum();
    let centred = Vector3::new(p.x, p.y, p.z - mean);
    let rss = (xx - centred.dot(&centred_rhs)).max(0.0);
    let n = x.len() as f64;
    let sigma2 = rss / (n - 3.0);
    let (a, b) = (p.x, p.y);
    let amplitude = a.hypot(b);
    // The phase at the middle of the record, moved to t = 0.
    let phase_mid = (-b).atan2(a);
    let phase = wrap(phase_mid - omega * t0);
    // Gradients of A and φ by (a, b).
    let (ga, gp) = if amplitude > 0.0 {
        (
            Vector3::new(a / amplitude, b / amplitude, 0.0),
            Vector3::new(
                b / (amplitude * amplitude),
                -a / (amplitude * amplitude),
                0.0,
            ),
        )
    } else {
        (Vector3::zeros(), Vector3::zeros())
    };
    let var = |g: &Vector3<f64>| (g.transpose() * inverse * g)[(0, 0)].max(0.0) * sigma2;
    Ok(Harmonic {
        freq_hz,
        amplitude,
        phase_rad: phase,
        offset: p.z,
        residual_rms: (rss / n).sqrt(),
        amplitude_std: var(&ga).sqrt(),
        phase_std_rad: var(&gp).sqrt(),
    })
}

/// How a harmonic's amplitude and phase are estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AmplitudeMethod {
    /// The least-squares sine fit: any record length, gaps allowed.
    #[default]
    SineFit,
    /// The DFT at the frequency over the largest whole number of cycles from the
    /// record's start (uniform samples; exact when a cycle holds a whole number of
    /// samples, within leakage of order 1/N otherwise); σ and offset from the fit.
    WholeCycles,
    /// The papers' estimate: the peak-to-peak of each whole cycle, averaged, halved; σ
    /// from the cycles' spread; the phase from the fit. Noise raises it (a peak-to-peak
    /// picks the noise's extremes).
    PeakToPeak,
}

impl AmplitudeMethod {
    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::SineFit => "sine-fit",
            Self::WholeCycles => "whole-cycles",
            Self::PeakToPeak => "peak-to-peak",
        }
    }
}

impl std::str::FromStr for AmplitudeMethod {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::SineFit, Self::WholeCycles, Self::PeakToPeak]
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                format!("{s:?}: the amplitude methods are sine-fit, whole-cycles, peak-to-peak")
            })
    }
}

/// The harmonic at `freq_hz` of samples `x` at times `t_s` (s) by `method`.
pub fn estimate(
    t_s: &[f64],
    x: &[f64],
    freq_hz: f64,
    method: AmplitudeMethod,
) -> Result<Harmonic, DynamicsError> {
    let fit = sine_fit(t_s, x, freq_hz)?;
    if method == AmplitudeMethod::SineFit {
        return Ok(fit);
    }
    // Both other estimates count samples per cycle: they need them evenly spaced.
    let dt = (t_s[t_s.len() - 1] - t_s[0]) / (t_s.len() - 1) as f64;
    if t_s
        .windows(2)
        .any(|w| !(w[1] - w[0] <= 1.5 * dt && w[1] > w[0]))
    {
        return Err(DynamicsError::Gaps {
            method: method.name(),
        });
    }
    let period = 1.0 / freq_hz;
    // n samples span n·Δt: the whole cycles in them.
    let cycles = ((t_s[t_s.len() - 1] - t_s[0] + dt) / period + 1e-9).floor() as usize;
    if cycles < 1 {
        return Err(DynamicsError::TooShort {
            needed: (period / (t_s[1] - t_s[0]).abs()).ceil() as usize + 1,
            found: t_s.len(),
        });
    }
    let cycle_of = |t: f64| ((t - t_s[0]) / period + 1e-9).floor() as usize;
    match method {
        AmplitudeMethod::SineFit => Ok(fit),
        AmplitudeMethod::WholeCycles => {
            let omega = 2.0 * std::f64::consts::PI * freq_hz;
            let (mut re, mut im, mut n) = (0.0, 0.0, 0usize);
            let mean = x.iter().sum::<f64>() / x.len() as f64;
            for (&t, &v) in t_s.iter().zip(x).filter(|(t, _)| cycle_of(**t) < cycles) {
                let (s, c) = (omega * t).sin_cos();
                re += (v - mean) * c;
                im -= (v - mean) * s;
                n += 1;
            }
            let (re, im) = (2.0 * re / n as f64, 2.0 * im / n as f64);
            Ok(Harmonic {
                amplitude: re.hypot(im),
                phase_rad: im.atan2(re),
                ..fit
            })
        }
        AmplitudeMethod::PeakToPeak => {
            let mut range = vec![(f64::INFINITY, f64::NEG_INFINITY); cycles];
            for (&t, &v) in t_s.iter().zip(x) {
                if let Some(r) = range.get_mut(cycle_of(t)) {
                    *r = (r.0.min(v), r.1.max(v));
                }
            }
            let halves: Vec<f64> = range
                .iter()
                .filter(|r| r.1 >= r.0)
                .map(|r| 0.5 * (r.1 - r.0))
                .collect();
            let k = halves.len() as f64;
            let amplitude = halves.iter().sum::<f64>() / k;
            let spread = if k > 1.0 {
                (halves.iter().map(|h| (h - amplitude).powi(2)).sum::<f64>() / (k - 1.0) / k).sqrt()
            } else {
                fit.amplitude_std
            };
            Ok(Harmonic {
                amplitude,
                amplitude_std: spread,
                ..fit
            })
        }
    }
}

/// An angle in (−π, π].
pub fn wrap(a: f64) -> f64 {
    let tau = 2.0 * std::f64::consts::PI;
    let r = a.rem_euclid(tau);
    if r > std::f64::consts::PI { r - tau } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn record(n: usize, fs: f64, f: f64, a: f64, phase: f64, c: f64) -> (Vec<f64>, Vec<f64>) {
        let t: Vec<f64> = (0..n).map(|i| 0.25 + i as f64 / fs).collect();
        let x = t
            .iter()
            .map(|t| a * (2.0 * std::f64::consts::PI * f * t + phase).cos() + c)
            .collect();
        (t, x)
    }

    #[test]
    fn a_sine_is_recovered_exactly_over_whole_and_broken_cycles() {
        // 37.89 Hz at 1000 Hz: 1000 samples hold 37.89 cycles, not a whole number.
        for (n, f) in [(1000, 37.89), (1000, 40.0), (333, 112.5)] {
            let (t, x) = record(n, 1000.0, f, 0.62, -2.1, 0.4);
            let h = sine_fit(&t, &x, f).unwrap();
            assert!(
                (h.amplitude / 0.62 - 1.0).abs() < 1e-9,
                "{f} Hz: A {}",
                h.amplitude
            );
            assert!(
                (h.phase_rad + 2.1).abs() < 1e-9,
                "{f} Hz: φ {}",
                h.phase_rad
            );
            assert!((h.offset - 0.4).abs() < 1e-9);
        }
    }

    #[test]
    fn at_40_db_the_amplitude_is_within_a_tenth_of_a_per_cent_and_its_sigma_is_honest() {
        // SNR 40 dB: noise power = signal power / 10⁴ → σ = A/√2 · 0.01.
        let (a, f) = (1.0, 37.89);
        let sigma = a / 2f64.sqrt() * 0.01;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let noise = Normal::new(0.0, sigma).unwrap();
        let (mut within, trials) = (0, 200);
        for _ in 0..trials {
            let (t, mut x) = record(2000, 1000.0, f, a, 0.7, 0.0);
            x.iter_mut().for_each(|v| *v += noise.sample(&mut rng));
            let h = sine_fit(&t, &x, f).unwrap();
            assert!((h.amplitude - a).abs() < 1e-3 * a, "A {}", h.amplitude);
            assert!(
                (h.phase_rad - 0.7).abs().to_degrees() < 0.1,
                "φ {}",
                h.phase_rad
            );
            within += ((h.amplitude - a).abs() <= 2.0 * h.amplitude_std) as usize;
        }
        // Within 2σ in about 95 % of the trials.
        assert!(
            within >= trials * 90 / 100,
            "{within} of {trials} within 2σ"
        );
    }

    #[test]
    fn the_other_estimates_agree_with_the_fit_on_a_clean_sine() {
        // 40 Hz at 1000 Hz: 25 samples per cycle, 1000 samples hold 40 whole cycles.
        let (t, x) = record(1000, 1000.0, 40.0, 0.62, -2.1, 0.4);
        let dft = estimate(&t, &x, 40.0, AmplitudeMethod::WholeCycles).unwrap();
        assert!(
            (dft.amplitude / 0.62 - 1.0).abs() < 1e-9,
            "{}",
            dft.amplitude
        );
        assert!((dft.phase_rad + 2.1).abs() < 1e-9, "{}", dft.phase_rad);
        // 37.89 Hz: cycles of 26.39 samples, the DFT leaks a little.
        let (t, x) = record(1000, 1000.0, 37.89, 0.62, -2.1, 0.4);
        let dft = estimate(&t, &x, 37.89, AmplitudeMethod::WholeCycles).unwrap();
        assert!(
            (dft.amplitude / 0.62 - 1.0).abs() < 1e-2,
            "{}",
            dft.amplitude
        );
        // A cycle's peak-to-peak sampled 26 times per cycle misses the crest by at
        // most 1 − cos(π/26) = 0.7 %.
        let p2p = estimate(&t, &x, 37.89, AmplitudeMethod::PeakToPeak).unwrap();
        assert!(
            p2p.amplitude <= 0.62 && p2p.amplitude > 0.62 * 0.992,
            "{}",
            p2p.amplitude
        );
        assert!("peak-to-peak".parse::<AmplitudeMethod>().unwrap() == AmplitudeMethod::PeakToPeak);
        // A gap would bias both: refused, the sine fit still answers.
        let (mut t, mut x) = record(1000, 1000.0, 40.0, 0.62, -2.1, 0.4);
        t.remove(500);
        x.remove(500);
        assert!(matches!(
            estimate(&t, &x, 40.0, AmplitudeMethod::WholeCycles),
            Err(DynamicsError::Gaps { .. })
        ));
        assert!(estimate(&t, &x, 40.0, AmplitudeMethod::SineFit).is_ok());
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(matches!(
            sine_fit(&[0.0; 3], &[1.0; 3], 1.0),
            Err(DynamicsError::TooShort { .. })
        ));
        assert!(matches!(
            sine_fit(&[0.0, 1.0, 2.0, 3.0], &[1.0; 3], 1.0),
            Err(DynamicsError::Lengths { .. })
        ));
        assert!(sine_fit(&[0.0, 1.0, 2.0, 3.0], &[1.0, f64::NAN, 0.0, 1.0], 1.0).is_err());
        assert!(sine_fit(&[0.0, 1.0, 2.0, 3.0], &[1.0; 4], -1.0).is_err());
        // Samples one period apart cannot tell a sine from a constant.
        assert!(matches!(
            sine_fit(&[0.0, 1.0, 2.0, 3.0], &[1.0; 4], 1.0),
            Err(DynamicsError::Singular { .. })
        ));
    }
}
