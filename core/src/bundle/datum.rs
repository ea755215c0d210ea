//! The uncertainty of the frame a bundle adjustment's gauge priors define (the datum):
//! what the nominal positions' own errors do to every reconstructed position.

use nalgebra::{Matrix3x4, Matrix4, Vector3};
use serde::{Deserialize, Serialize};

/// The uncertainty of the reconstructed frame: the nominal grid is the datum, so its
/// markers' placement errors (σ = the gauge priors' σ, mm, each coordinate) turn the
/// whole reconstruction by a small rotation ω (rad, about world X, Y, Z) and scale it
/// by 1 + s. Those errors are the same in every frame: they do not average out of an
/// amplitude as the pixel noise does. The covariance is that of the least-squares
/// similarity fit of the nominal positions, (Σ KᵢᵀKᵢ)⁻¹·σ², Kᵢ = [[rᵢ]×, rᵢ] with rᵢ
/// a marker's offset from their centroid (the sign of the rotation block does not
/// change the covariance: Σ [rᵢ]×ᵀrᵢ = 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DatumUncertainty {
    /// σ of each nominal coordinate (mm).
    pub prior_sigma_mm: f64,
    /// Markers whose nominal positions are the datum.
    pub markers: usize,
    /// σ of the rotation about world X, Y, Z (rad).
    pub rotation_sigma_rad: [f64; 3],
    /// σ of the relative scale s (dimensionless).
    pub scale_sigma: f64,
    /// Covariance of (ωx, ωy, ωz, s), row by row (rad², rad, 1).
    pub covariance: [[f64; 4]; 4],
}

impl DatumUncertainty {
    /// The datum's uncertainty from the nominal positions it rests on (mm) and their σ
    /// (mm); `None` with fewer than three markers or all on one line.
    pub fn of(nominal_mm: &[Vector3<f64>], prior_sigma_mm: f64) -> Option<Self> {
        if nominal_mm.len() < 3 {
            return None;
        }
        let centroid = nominal_mm.iter().sum::<Vector3<f64>>() / nominal_mm.len() as f64;
        let mut normal = Matrix4::zeros();
        for p in nominal_mm {
            let r = p - centroid;
            let k = Matrix3x4::from_columns(&[
                Vector3::new(0.0, r.z, -r.y),
                Vector3::new(-r.z, 0.0, r.x),
                Vector3::new(r.y, -r.x, 0.0),
                r,
            ]);
            normal += k.transpose() * k;
        }
        // A line of markers leaves the rotation about it free: a pivot of a few parts in
        // a million of the largest one is a singular system, not an uncertainty.
        let largest = normal.diagonal().max();
        let decomposition = normal.symmetric_eigen();
        if decomposition.eigenvalues.min() <= 1e-9 * largest {
            return None;
        }
        let covariance = normal.try_inverse()? * prior_sigma_mm.powi(2);
        Some(Self {
            prior_sigma_mm,
            markers: nominal_mm.len(),
            rotation_sigma_rad: [0, 1, 2].map(|i| covariance[(i, i)].sqrt()),
            scale_sigma: covariance[(3, 3)].sqrt(),
            covariance: std::array::from_fn(|r| std::array::from_fn(|c| covariance[(r, c)])),
        })
    }
}
