//! Error bars of a harmonic beyond its fit's residual: the per-frame covariance of the
//! positions (`covariance.csv`) carried through the sine fit; the datum's rotation
//! and scale (`summary.json`'s `datum`) and the calibration's parameters (the rig's
//! `calibration`), which are the same in every frame and so move an amplitude in
//! proportion to the motion instead of averaging out.
//!
//! Units: the signal's (mm); rotations in rad; the scale is relative.

use nalgebra::{Complex, DMatrix, DVector, Matrix3, Vector3};

use super::harmonic::Harmonic;
use crate::bundle::datum::DatumUncertainty;
use crate::rig::uncertainty::DisplacementSensitivity;

/// σ of the amplitude and of the phase (rad) of `h` for samples at `t_s` (s) whose
/// independent errors have the variances `variances` (the signal's unit²):
/// Cov(a, b, c) = (MᵀM)⁻¹ MᵀΣM (MᵀM)⁻¹ for the fit's design M. None when the lengths
/// differ or the design is singular.
pub fn propagated_std(t_s: &[f64], variances: &[f64], h: &Harmonic) -> Option<(f64, f64)> {
    if t_s.len() != variances.len() || t_s.len() < 4 {
        return None;
    }
    let omega = 2.0 * std::f64::consts::PI * h.freq_hz;
    let t0 = 0.5 * (t_s[0] + t_s[t_s.len() - 1]);
    let (mut normal, mut middle) = (Matrix3::zeros(), Matrix3::zeros());
    for (&t, &var) in t_s.iter().zip(variances) {
        let (s, c) = (omega * (t - t0)).sin_cos();
        let r = Vector3::new(c, s, 1.0);
        let rr = r * r.transpose();
        normal += rr;
        middle += rr * var.max(0.0);
    }
    let inverse = normal.try_inverse()?;
    let cov = inverse * middle * inverse;
    // The fit's (a, b) at the record's middle: a = A cos φm, b = −A sin φm.
    let phase_mid = h.phase_rad + omega * t0;
    let (a, b) = (
        h.amplitude * phase_mid.cos(),
        -h.amplitude * phase_mid.sin(),
    );
    let amp = h.amplitude;
    if amp <= 0.0 {
        return Some((cov[(0, 0)].max(cov[(1, 1)]).sqrt(), std::f64::consts::PI));
    }
    let ga = Vector3::new(a / amp, b / amp, 0.0);
    let gp = Vector3::new(b / (amp * amp), -a / (amp * amp), 0.0);
    let var = |g: &Vector3<f64>| (g.transpose() * cov * g)[(0, 0)].max(0.0);
    Some((var(&ga).sqrt(), var(&gp).sqrt()))
}

/// The complex amplitude vector of a marker's harmonics (mm), 0 on an axis without.
fn amplitude_vector(harmonics: &[Option<Harmonic>; 3]) -> [Complex<f64>; 3] {
    std::array::from_fn(|a| {
        harmonics[a].map_or(Complex::new(0.0, 0.0), |h| {
            Complex::from_polar(h.amplitude, h.phase_rad)
        })
    })
}

/// σ of each axis's amplitude |c_a| when the complex amplitude vector c moves by
/// Σₖ δₖ·dcₖ with Cov(δ) = `covariance`: |c_a| changes by Re(conj(c_a)/|c_a| · δc_a).
/// An axis without a harmonic gets 0.
fn amplitude_std(
    c: &[Complex<f64>; 3],
    dc: &[[Complex<f64>; 3]],
    covariance: &DMatrix<f64>,
) -> [f64; 3] {
    std::array::from_fn(|a| {
        let norm = c[a].norm();
        if norm == 0.0 || dc.len() != covariance.nrows() {
            return 0.0;
        }
        let unit = c[a].conj() / norm;
        let h = DVector::from_iterator(dc.len(), dc.iter().map(|d| (unit * d[a]).re));
        (h.transpose() * covariance * &h)[(0, 0)].max(0.0).sqrt()
    })
}

/// σ of each axis's amplitude (X, Y, Z) of one marker from the datum's rotation ω and
/// scale s: the datum moves the complex amplitude vector c by s·c + ω × c.
pub fn datum_std(harmonics: &[Option<Harmonic>; 3], datum: &DatumUncertainty) -> [f64; 3] {
    let c = amplitude_vector(harmonics);
    let zero = Complex::new(0.0, 0.0);
    // δc by ωx, ωy, ωz and s.
    let dc = [
        [zero, -c[2], c[1]],
        [c[2], zero, -c[0]],
        [-c[1], c[0], zero],
        c,
    ];
    let cov = DMatrix::from_fn(4, 4, |r, k| datum.covariance[r][k]);
    amplitude_std(&c, &dc, &cov)
}

/// σ of each axis's amplitude (X, Y, Z) of one marker from the calibration: its
/// parameters move the complex amplitude vector c by Σₖ δθₖ·Eₖ·c
/// ([`crate::rig::uncertainty`]).
pub fn calibration_std(
    harmonics: &[Option<Harmonic>; 3],
    sensitivity: &DisplacementSensitivity,
) -> [f64; 3] {
    let c = amplitude_vector(harmonics);
    let dc: Vec<[Complex<f64>; 3]> = sensitivity
        .per_parameter
        .iter()
        .map(|e| std::array::from_fn(|a| (0..3).map(|b| c[b] * e[(a, b)]).sum()))
        .collect();
    amplitude_std(&c, &dc, &sensitivity.covariance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::harmonic::sine_fit;

    #[test]
    fn the_propagated_sigma_of_white_noise_equals_the_fits_own() {
        let t: Vec<f64> = (0..500).map(|i| i as f64 / 1000.0).collect();
        // A noiseless sine plus a deterministic ±σ pattern that is white enough.
        let sigma = 0.01;
        let x: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(i, t)| {
                (2.0 * std::f64::consts::PI * 37.0 * t + 0.3).cos()
                    + sigma * if (i * 7919) % 13 < 6 { 1.0 } else { -1.0 }
            })
            .collect();
        let h = sine_fit(&t, &x, 37.0).unwrap();
        let (sa, sp) = propagated_std(&t, &vec![sigma * sigma; t.len()], &h).unwrap();
        assert!(
            (sa / h.amplitude_std - 1.0).abs() < 0.2,
            "{sa} vs {}",
            h.amplitude_std
        );
        assert!(
            (sp / h.phase_std_rad - 1.0).abs() < 0.2,
            "{sp} vs {}",
            h.phase_std_rad
        );
    }

    #[test]
    fn a_scale_uncertainty_gives_the_amplitude_a_proportional_sigma() {
        let h = |amplitude| Harmonic {
            freq_hz: 10.0,
            amplitude,
            phase_rad: 0.4,
            offset: 0.0,
            residual_rms: 0.0,
            amplitude_std: 0.0,
            phase_std_rad: 0.0,
        };
        let mut covariance = [[0.0; 4]; 4];
        covariance[3][3] = 1e-6; // σs = 1e-3
        covariance[0][0] = 4e-6; // σωx = 2e-3 rad: turns Z into Y and back
        let datum = DatumUncertainty {
            prior_sigma_mm: 0.1,
            markers: 30,
            rotation_sigma_rad: [2e-3, 0.0, 0.0],
            scale_sigma: 1e-3,
            covariance,
        };
        let s = datum_std(&[None, Some(h(0.5)), Some(h(4.0))], &datum);
        assert_eq!(s[0], 0.0);
        // Y: 0.5 mm · 1e-3 from the scale, 4 mm · 2e-3 from Z turned in phase.
        assert!((s[1] - (0.5e-3f64.powi(2) + 8e-3f64.powi(2)).sqrt()).abs() < 1e-12);
        // Z: 4 mm · 1e-3, and 0.5 mm · 2e-3 from Y.
        assert!((s[2] - (4e-3f64.powi(2) + 1e-3f64.powi(2)).sqrt()).abs() < 1e-12);
    }
}
