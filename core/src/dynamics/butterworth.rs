//! Butterworth filters of any order — low-pass, high-pass, band-pass — as second-order
//! sections, and zero-phase (forward–backward) filtering.
//!
//! The design follows SciPy's `butter(N, Wn, btype, fs=fs, output="sos")` step by step,
//! so the sections equal SciPy's (to 1e-10; the stored comparison is
//! core/tests/data/butter, made by scripts/butter_scipy.py): the analog prototype's
//! poles −exp(iπm/2N), m = −N+1, −N+3, …, N−1; the band edges pre-warped to
//! 4·tan(πWn/2) (Wn as a fraction of Nyquist); the low-pass, high-pass or band-pass
//! transform of the zeros, poles and gain; the bilinear transform at fs = 2; and
//! SciPy's `zpk2sos` pairing ("nearest"): the pole closest to the unit circle first,
//! with its nearest zero, the sections built from the last one back, the gain in the
//! first.
//!
//! Filtering: each section in direct form II transposed; forward–backward over the
//! signal extended at both ends by its odd reflection (3 × (2·sections + 1) samples, as
//! SciPy's `sosfiltfilt` pads), started from the steady state of its first value, so
//! the phase is zero and the magnitude |H|².

use nalgebra::Complex;

use super::{DynamicsError, check_positive, check_samples};

type C = Complex<f64>;

/// What a filter lets through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Band {
    /// Below the cut-off (Hz).
    LowPass(f64),
    /// Above the cut-off (Hz).
    HighPass(f64),
    /// Between the two edges (Hz).
    BandPass(f64, f64),
}

/// A filter as second-order sections `[b0, b1, b2, a0, a1, a2]` (a0 = 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Sos {
    /// The sections, applied in order.
    pub sections: Vec<[f64; 6]>,
}

/// Designs the digital Butterworth filter of `order` (1–20) for `band` at `fs_hz`.
pub fn butter(order: usize, band: Band, fs_hz: f64) -> Result<Sos, DynamicsError> {
    check_positive("the sample rate (Hz)", fs_hz)?;
    if !(1..=20).contains(&order) {
        return Err(DynamicsError::NotPositive {
            what: "the order (1 to 20)",
            value: order as f64,
        });
    }
    let nyquist = fs_hz / 2.0;
    let edge = |what: &'static str, f: f64| -> Result<f64, DynamicsError> {
        check_positive(what, f)?;
        if f >= nyquist {
            return Err(DynamicsError::NotPositive {
                what: "a band edge below the Nyquist frequency (Hz)",
                value: f,
            });
        }
        // Pre-warped for the bilinear transform at fs = 2.
        Ok(4.0 * (std::f64::consts::PI * (f / nyquist) / 2.0).tan())
    };
    let n = order as f64;
    let poles: Vec<C> = (0..order)
        .map(|i| {
            let m = -(order as f64) + 1.0 + 2.0 * i as f64;
            -C::from_polar(1.0, std::f64::consts::PI * m / (2.0 * n))
        })
        .collect();
    let (zeros, poles, gain) = match band {
        Band::LowPass(f) => {
            let w = edge("the cut-off (Hz)", f)?;
            (
                Vec::new(),
                poles.iter().map(|p| p * w).collect(),
                w.powi(order as i32),
            )
        }
        Band::HighPass(f) => {
            let w = edge("the cut-off (Hz)", f)?;
            let hp: Vec<C> = poles.iter().map(|p| C::from(w) / p).collect();
            // k · Re(∏(−z) / ∏(−p)) with no zeros.
            let k = (C::from(1.0) / poles.iter().map(|p| -p).product::<C>()).re;
            (vec![C::from(0.0); order], hp, k)
        }
        Band::BandPass(lo, hi) => {
            let (w1, w2) = (
                edge("the lower edge (Hz)", lo)?,
                edge("the upper edge (Hz)", hi)?,
            );
            if w2 <= w1 {
                return Err(DynamicsError::NotPositive {
                    what: "the band's width (Hz)",
                    value: hi - lo,
                });
            }
            let (bw, wo) = (w2 - w1, (w1 * w2).sqrt());
            let lp: Vec<C> = poles.iter().map(|p| p * (bw / 2.0)).collect();
            let root = |p: &C| (p * p - wo * wo).sqrt();
            let mut bp: Vec<C> = lp.iter().map(|p| p + root(p)).collect();
            bp.extend(lp.iter().map(|p| p - root(p)));
            (vec![C::from(0.0); order], bp, bw.powi(order as i32))
        }
    };
    // Bilinear transform at fs = 2.
    let fs2 = 4.0;
    let degree = poles.len() - zeros.len();
    let mut zd: Vec<C> = zeros.iter().map(|z| (fs2 + z) / (fs2 - z)).collect();
    zd.extend(std::iter::repeat_n(C::from(-1.0), degree));
    let pd: Vec<C> = poles.iter().map(|p| (fs2 + p) / (fs2 - p)).collect();
    let num: C = zeros.iter().map(|z| fs2 - z).product();
    let den: C = poles.iter().map(|p| fs2 - p).product();
    let kd = gain * (num / den).re;
    Ok(Sos {
        sections: zpk2sos(zd, pd, kd),
    })
}

/// Whether SciPy's `np.isreal` holds (the imaginary part is exactly 0).
fn is_real(z: &C) -> bool {
    z.im == 0.0
}

/// SciPy's `_cplxreal`: one of each conjugate pair (positive imaginary part, sorted by
/// real part, runs of equal real parts by imaginary part), then the real values sorted.
fn cplxreal(z: &[C]) -> Vec<C> {
    let tol = 100.0 * f64::EPSILON;
    let mut sorted = z.to_vec();
    sorted.sort_by(|a, b| {
        a.re.total_cmp(&b.re)
            .then(a.im.abs().total_cmp(&b.im.abs()))
    });
    let (real, complex): (Vec<C>, Vec<C>) = sorted
        .into_iter()
        .partition(|z| z.im.abs() <= tol * z.norm());
    let mut positive: Vec<C> = complex.iter().filter(|z| z.im > 0.0).copied().collect();
    let mut negative: Vec<C> = complex.iter().filter(|z| z.im < 0.0).copied().collect();
    for half in [&mut positive, &mut negative] {
        let mut start = 0;
        while start < half.len() {
            let mut stop = start + 1;
            while stop < half.len()
                && half[stop].re - half[stop - 1].re <= tol * half[stop - 1].norm()
            {
                stop += 1;
            }
            half[start..stop].sort_by(|a, b| a.im.abs().total_cmp(&b.im.abs()));
            start = stop;
        }
    }
    let mut out: Vec<C> = positive
        .iter()
        .zip(&negative)
        .map(|(p, n)| (p + n.conj()) / 2.0)
        .collect();
    out.extend(real.iter().map(|z| C::from(z.re)));
    out
}

/// The index into `from` nearest `to` among the real, the complex or any values.
fn nearest(from: &[C], to: C, which: Which) -> usize {
    let mut order: Vec<usize> = (0..from.len()).collect();
    order.sort_by(|&a, &b| (from[a] - to).norm().total_cmp(&(from[b] - to).norm()));
    order
        .into_iter()
        .find(|&i| match which {
            Which::Any => true,
            Which::Real => is_real(&from[i]),
            Which::Complex => !is_real(&from[i]),
        })
        .expect("a value of the kind asked for is left")
}

#[derive(Clone, Copy)]
enum Which {
    Any,
    Real,
    Complex,
}

/// The pole or zero nearest the unit circle.
fn worst(p: &[C]) -> usize {
    (0..p.len())
        .min_by(|&a, &b| {
            (1.0 - p[a].norm())
                .abs()
                .total_cmp(&(1.0 - p[b].norm()).abs())
        })
        .expect("a pole is left")
}

/// The section of up to two zeros and two poles, coefficients of z⁰, z⁻¹, z⁻².
fn section(zeros: &[C], poles: &[C]) -> [f64; 6] {
    let poly = |roots: &[C]| -> Vec<f64> {
        let mut c = vec![C::from(1.0)];
        for r in roots {
            let mut next = vec![C::from(0.0); c.len() + 1];
            for (i, v) in c.iter().enumerate() {
                next[i] += v;
                next[i + 1] -= v * r;
            }
            c = next;
        }
        c.iter().map(|v| v.re).collect()
    };
    let (b, a) = (poly(zeros), poly(poles));
    let mut s = [0.0; 6];
    s[3 - b.len()..3].copy_from_slice(&b);
    s[6 - a.len()..6].copy_from_slice(&a);
    s
}

/// SciPy's `zpk2sos` with "nearest" pairing, for a digital filter.
fn zpk2sos(mut z: Vec<C>, mut p: Vec<C>, k: f64) -> Vec<[f64; 6]> {
    let count = z.len().max(p.len());
    z.resize(count, C::from(0.0));
    p.resize(count, C::from(0.0));
    let n_sections = count.div_ceil(2);
    if p.len() % 2 == 1 {
        p.push(C::from(0.0));
        z.push(C::from(0.0));
    }
    let mut z = cplxreal(&z);
    let mut p = cplxreal(&p);
    let mut sos = vec![[0.0; 6]; n_sections];
    for si in (0..n_sections).rev() {
        let p1 = p.remove(worst(&p));
        let reals_left = p.iter().filter(|v| is_real(v)).count();
        if is_real(&p1) && reals_left == 0 {
            // The last real pole.
            let z1 = z.remove(nearest(&z, p1, Which::Real));
            sos[si] = section(&[z1, C::from(0.0)], &[p1, C::from(0.0)]);
        } else if p.len() + 1 == z.len()
            && !is_real(&p1)
            && reals_left == 1
            && z.iter().filter(|v| is_real(v)).count() == 1
        {
            // One real pole and one real zero left: this pole takes a complex zero.
            let z1 = z.remove(nearest(&z, p1, Which::Complex));
            sos[si] = section(&[z1, z1.conj()], &[p1, p1.conj()]);
        } else {
            let p2 = if is_real(&p1) {
                let reals: Vec<usize> = (0..p.len()).filter(|&i| is_real(&p[i])).collect();
                let candidates: Vec<C> = reals.iter().map(|&i| p[i]).collect();
                p.remove(reals[worst(&candidates)])
            } else {
                p1.conj()
            };
            if z.is_empty() {
                sos[si] = section(&[], &[p1, p2]);
            } else {
                let z1 = z.remove(nearest(&z, p1, Which::Any));
                if !is_real(&z1) {
                    sos[si] = section(&[z1, z1.conj()], &[p1, p2]);
                } else if z.is_empty() {
                    sos[si] = section(&[z1], &[p1, p2]);
                } else {
                    let z2 = z.remove(nearest(&z, p1, Which::Real));
                    sos[si] = section(&[z1, z2], &[p1, p2]);
                }
            }
        }
    }
    for v in &mut sos[0][..3] {
        *v *= k;
    }
    sos
}

impl Sos {
    /// One sample `x` through every section (causal, direct form II transposed), the
    /// state `zi` (two values per section) carried: for filtering streams sample by
    /// sample (each pixel of a video).
    pub fn step(&self, x: f64, zi: &mut [[f64; 2]]) -> f64 {
        let mut v = x;
        for (s, z) in self.sections.iter().zip(zi.iter_mut()) {
            let [b0, b1, b2, _, a1, a2] = *s;
            let y = b0 * v + z[0];
            z[0] = b1 * v - a1 * y + z[1];
            z[1] = b2 * v - a2 * y;
            v = y;
        }
        v
    }

    /// The state in which a signal that has stayed at `first` for ever leaves the
    /// filter (no start-up transient from a step).
    pub fn initial_state(&self, first: f64) -> Vec<[f64; 2]> {
        self.steady_state()
            .into_iter()
            .map(|z| [z[0] * first, z[1] * first])
            .collect()
    }

    /// The filter run forward over `x` from state `zi` (per section, two values).
    fn run(&self, x: &mut [f64], zi: &mut [[f64; 2]]) {
        for (s, z) in self.sections.iter().zip(zi.iter_mut()) {
            let [b0, b1, b2, _, a1, a2] = *s;
            for v in x.iter_mut() {
                let y = b0 * *v + z[0];
                z[0] = b1 * *v - a1 * y + z[1];
                z[1] = b2 * *v - a2 * y;
                *v = y;
            }
        }
    }

    /// Each section's state for a constant input of 1 held for ever (SciPy's
    /// `sosfilt_zi`); scaled by the first value, filtering starts without a transient.
    fn steady_state(&self) -> Vec<[f64; 2]> {
        let mut gain = 1.0;
        self.sections
            .iter()
            .map(|s| {
                let [b0, b1, b2, _, a1, a2] = *s;
                // Direct form II transposed at rest under input u = gain: y = H(1)·u.
                let h = (b0 + b1 + b2) / (1.0 + a1 + a2);
                let y = h * gain;
                let z1 = b2 * gain - a2 * y;
                let z0 = y - b0 * gain;
                gain = y;
                [z0, z1]
            })
            .collect()
    }

    /// `x` filtered forward and backward (zero phase, magnitude |H|²), padded at both
    /// ends by odd reflection as SciPy's `sosfiltfilt` does.
    pub fn filtfilt(&self, x: &[f64]) -> Result<Vec<f64>, DynamicsError> {
        let pad = 3 * (2 * self.sections.len() + 1);
        check_samples(x, pad + 1)?;
        let n = x.len();
        let mut ext = Vec::with_capacity(n + 2 * pad);
        ext.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
        ext.extend_from_slice(x);
        ext.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
        let zi = self.steady_state();
        let start = |first: f64| -> Vec<[f64; 2]> {
            zi.iter().map(|z| [z[0] * first, z[1] * first]).collect()
        };
        let mut state = start(ext[0]);
        self.run(&mut ext, &mut state);
        ext.reverse();
        let mut state = start(ext[0]);
        self.run(&mut ext, &mut state);
        ext.reverse();
        Ok(ext[pad..pad + n].to_vec())
    }

    /// Samples after which the impulse response stays below `tolerance` of its peak
    /// (looked for up to `limit` samples; `limit` when it has not settled by then): how
    /// far a filtered record's ends carry the filter's start-up.
    pub fn settling_samples(&self, tolerance: f64, limit: usize) -> usize {
        let mut h = vec![0.0; limit];
        if let Some(first) = h.first_mut() {
            *first = 1.0;
        }
        let mut state = vec![[0.0; 2]; self.sections.len()];
        self.run(&mut h, &mut state);
        let peak = h.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        h.iter()
            .rposition(|v| v.abs() > tolerance * peak)
            .map_or(0, |i| (i + 1).min(limit))
    }

    /// The magnitude of the filter's response at `f_hz` for sample rate `fs_hz`.
    pub fn gain_at(&self, f_hz: f64, fs_hz: f64) -> f64 {
        let w = C::from_polar(1.0, -2.0 * std::f64::consts::PI * f_hz / fs_hz);
        self.sections
            .iter()
            .map(|s| {
                let num = s[0] + s[1] * w + s[2] * w * w;
                let den = s[3] + s[4] * w + s[5] * w * w;
                (num / den).norm()
            })
            .product()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_backward_filtering_has_zero_phase_and_the_squared_gain() {
        let fs = 1000.0;
        let sos = butter(4, Band::BandPass(30.0, 45.0), fs).unwrap();
        let tau = 2.0 * std::f64::consts::PI;
        for (f, expect_gain) in [
            (37.0, sos.gain_at(37.0, fs).powi(2)),
            (120.0, sos.gain_at(120.0, fs).powi(2)),
        ] {
            let x: Vec<f64> = (0..4000)
                .map(|i| (tau * f * i as f64 / fs + 0.3).cos())
                .collect();
            let y = sos.filtfilt(&x).unwrap();
            // Away from the ends: the same cosine, scaled by |H|², no phase shift.
            let mid = &y[1000..3000];
            let fit = super::super::harmonic::sine_fit(
                &(1000..3000).map(|i| i as f64 / fs).collect::<Vec<_>>(),
                mid,
                f,
            )
            .unwrap();
            assert!(
                (fit.amplitude - expect_gain).abs() < 1e-6,
                "{f} Hz: {} vs {expect_gain}",
                fit.amplitude
            );
            if expect_gain > 0.5 {
                assert!(
                    (fit.phase_rad - 0.3).abs() < 1e-6,
                    "{f} Hz: phase {}",
                    fit.phase_rad
                );
            }
        }
        assert!((sos.gain_at(37.0, fs) - 1.0).abs() < 0.01);
        // A constant passes a low-pass unchanged from the first sample on.
        let lp = butter(3, Band::LowPass(50.0), fs).unwrap();
        let y = lp.filtfilt(&[2.5; 200]).unwrap();
        assert!(y.iter().all(|v| (v - 2.5).abs() < 1e-9), "{:?}", &y[..4]);
        assert!(butter(4, Band::LowPass(600.0), fs).is_err());
        assert!(butter(0, Band::LowPass(60.0), fs).is_err());
        assert!(butter(2, Band::BandPass(50.0, 40.0), fs).is_err());
    }
}
