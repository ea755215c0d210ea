//! What `summary.json` holds: the figures of a reconstruction, per stage and per
//! camera, with the error bars of the reconstructed positions.

use nalgebra::Matrix3;
use serde::Serialize;

use super::RobustLoss;
use crate::bundle::PointCovariance;
pub use crate::bundle::datum::DatumUncertainty;
use crate::stats::median;

/// RMS reprojection error after each stage (px, per observation ‖r‖).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StageRms {
    /// Linear resection on the reference frame.
    pub resection: f64,
    /// Partial adjustment on the reference frame.
    pub partial_ba: f64,
    /// Full adjustment over all frames.
    pub full_ba: f64,
}

/// One camera in the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraSummary {
    /// Camera name.
    pub name: String,
    /// Rotation cam_from_world, row by row.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation (mm).
    pub t: [f64; 3],
    /// Projection centre in the world frame (mm).
    pub centre_mm: [f64; 3],
    /// RMS reprojection error in the full adjustment (px).
    pub rms_px: f64,
    /// RMS reprojection error of this camera after each stage (px).
    pub stage_rms_px: StageRms,
    /// Observations used in the full adjustment.
    pub observations: usize,
}

/// What `summary.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// RMS per stage (px).
    pub reprojection_rms_px: StageRms,
    /// Estimated cameras.
    pub cameras: Vec<CameraSummary>,
    /// Frames in the tracks.
    pub frames: usize,
    /// Markers in the grid.
    pub markers: usize,
    /// Reference used (`rest:N` or `mean`).
    pub reference: String,
    /// Loss of the full adjustment.
    pub loss: RobustLoss,
    /// Observations in the input.
    pub observations: usize,
    /// Observations used by the final adjustment.
    pub observations_used: usize,
    /// Observations rejected as outliers by the robust stage.
    pub rejected_observations: usize,
    /// Reference-frame observations left out of the resection.
    pub rejected_reference_observations: usize,
    /// 3-D points (marker × frame) reconstructed.
    pub points: usize,
    /// Redundancy (m − n)/m of the final adjustment (m residual coordinates, n unknowns
    /// less the 7 gauge degrees of freedom); the expected RMS of ‖r‖ for Gaussian pixel
    /// noise σ is σ·√(2·redundancy).
    pub redundancy: f64,
    /// Robust estimate of the tracks' pixel noise σ per coordinate (px): the robust σ of
    /// the final residual coordinates divided by √redundancy, since least-squares
    /// residuals are smaller than the noise that made them.
    pub noise_sigma_px: f64,
    /// Median standard deviations of the reconstructed positions (mm).
    pub median_sigma_mm: MedianSigma,
    /// Clock offsets applied to frame cameras before the reconstruction (s, by camera
    /// name: its frame f was exposed at t_f + offset on the reference clock).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub clock_offsets_s: std::collections::BTreeMap<String, f64>,
    /// How uncertain the frame the nominal grid defines is; `None` when the markers
    /// the gauge rests on do not determine a rotation (all on one line).
    pub datum: Option<DatumUncertainty>,
    /// Whether the amplitudes' σ can include the calibration's uncertainty, and from
    /// what ("included: …", or "not included: " and why).
    #[serde(skip_serializing_if = "String::is_empty")]
    pub calibration_uncertainty: String,
    /// Iterations of the partial and the full adjustments.
    pub iterations: Iterations,
    /// Wall time (s).
    pub seconds: f64,
}

/// Median over the reconstructed points of √diag(covariance), per axis X, Y, Z (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MedianSigma {
    /// Absolute position: includes the cameras' and the datum's uncertainty.
    pub absolute: [f64; 3],
    /// Given the cameras: the pixel-noise part of a displacement between frames (its
    /// noise floor; the cameras' uncertainty comes on top).
    pub given_cameras: [f64; 3],
}

impl MedianSigma {
    pub(super) fn of(covariances: &[Option<PointCovariance>]) -> Self {
        let median_axis = |pick: &dyn Fn(&PointCovariance) -> Matrix3<f64>, axis: usize| {
            let mut v: Vec<f64> = covariances
                .iter()
                .flatten()
                .map(|c| pick(c)[(axis, axis)].sqrt())
                .collect();
            median(&mut v).unwrap_or(f64::NAN)
        };
        Self {
            absolute: [0, 1, 2].map(|a| median_axis(&|c| c.full, a)),
            given_cameras: [0, 1, 2].map(|a| median_axis(&|c| c.given_cameras, a)),
        }
    }
}

/// Iteration counts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Iterations {
    /// Partial adjustment.
    pub partial_ba: usize,
    /// Full adjustments (robust + final).
    pub full_ba: usize,
}
