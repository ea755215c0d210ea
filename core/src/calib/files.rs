//! The camera file written by a calibration: the camera in the schema of `rig.json`
//! (so that it can be pasted into a rig, or read as one), plus what the calibration
//! knows about it — the model, the RMS, every parameter's standard deviation, the
//! warnings, and each view with its detected corners and RMS. JSON, written
//! atomically.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::calibrate::Calibration;
use crate::rig::RigCamera;

/// Standard deviations as written (px; distortion dimensionless).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StdJson {
    /// σ of fx.
    pub fx: f64,
    /// σ of fy.
    pub fy: f64,
    /// σ of cx.
    pub cx: f64,
    /// σ of cy.
    pub cy: f64,
    /// σ of `[k1, k2, p1, p2, k3]`.
    pub dist: [f64; 5],
}

/// One view as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewJson {
    /// The image.
    pub image: String,
    /// RMS reprojection error of its corners (px); None when not used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms_px: Option<f64>,
    /// Whether its error stands out (a candidate to drop).
    #[serde(default)]
    pub outlier: bool,
    /// Detected corners (px), row-major (or in the order of `corner_ids`); empty when
    /// no board was found.
    #[serde(default)]
    pub corners_px: Vec<[f64; 2]>,
    /// Which board points `corners_px` are (row-major indices) when the view shows part
    /// of the board; absent: every point, in order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corner_ids: Option<Vec<usize>>,
}

/// The board points detected in one view, as [`CameraFile::new`] takes them.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectedPoints {
    /// Positions (px).
    pub px: Vec<[f64; 2]>,
    /// Board point indices when part of the board is seen; None: every point, in order.
    pub ids: Option<Vec<usize>>,
}

/// A calibrated camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraFile {
    /// The camera, as in `rig.json`.
    #[serde(flatten)]
    pub camera: RigCamera,
    /// Distortion model estimated (`k1k2`, `k1k2p1p2`, `k1k2p1p2k3`).
    pub model: String,
    /// RMS reprojection error over every corner used (px).
    pub rms_px: f64,
    /// Standard deviations of the intrinsics.
    pub std: StdJson,
    /// Warnings about poorly observed parameters.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Every image given, in order.
    #[serde(default)]
    pub views: Vec<ViewJson>,
    /// A dot target's dot radius (mm, from the dots' areas) when their centres were
    /// corrected for perspective before the calibration (`calib::dot_centres`); the
    /// views' `corners_px` are the centres as detected.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dot_radius_mm: Option<f64>,
    /// The residuals split into what every view shares point by point and the scatter
    /// about it (`calib::residual_pattern`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_pattern: Option<ResidualPatternJson>,
}

/// [`super::residual_pattern::ResidualPattern`] as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualPatternJson {
    /// RMS of the part every view shares (px).
    pub shared_rms_px: f64,
    /// RMS of the residuals less that part (px).
    pub scatter_rms_px: f64,
    /// What the shared part would be from the scatter alone (px).
    pub shared_from_noise_px: f64,
    /// Per board point, its shared displacement on the board (mm, board frame; null
    /// where it is in too few views).
    pub shift_mm: Vec<Option<[f64; 2]>>,
}

impl From<&super::residual_pattern::ResidualPattern> for ResidualPatternJson {
    fn from(p: &super::residual_pattern::ResidualPattern) -> Self {
        Self {
            shared_rms_px: p.shared_rms_px,
            scatter_rms_px: p.scatter_rms_px,
            shared_from_noise_px: p.shared_from_noise_px,
            shift_mm: p.shift_mm.iter().map(|d| d.map(|d| [d.x, d.y])).collect(),
        }
    }
}

/// The rectification as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RectificationJson {
    /// Left camera frame → rectified frame, rows.
    #[serde(rename = "R1")]
    pub r1: [[f64; 3]; 3],
    /// Right camera frame → rectified frame, rows.
    #[serde(rename = "R2")]
    pub r2: [[f64; 3]; 3],
    /// Common focal length (px).
    pub f_px: f64,
    /// Common principal point (px).
    pub cx: f64,
    /// Common principal point (px).
    pub cy: f64,
    /// x of T in the rectified frames (mm; P2's fourth column is tx·f).
    pub tx_mm: f64,
}

impl From<&super::stereo::Rectification> for RectificationJson {
    fn from(r: &super::stereo::Rectification) -> Self {
        use super::stereo::rows;
        Self {
            r1: rows(&r.r1),
            r2: rows(&r.r2),
            f_px: r.f_px,
            cx: r.c_px.x,
            cy: r.c_px.y,
            tx_mm: r.tx_mm,
        }
    }
}

/// A calibrated pair: both cameras and the pose of the right one relative to the left
/// (`x_r = R·x_l + T`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StereoFile {
    /// The left camera.
    pub left: CameraFile,
    /// The right camera.
    pub right: CameraFile,
    /// Rotation right_from_left, rows.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation right_from_left (mm).
    #[serde(rename = "T")]
    pub t: [f64; 3],
    /// σ of T (mm).
    pub t_std_mm: [f64; 3],
    /// ‖T‖ (mm).
    pub baseline_mm: f64,
    /// σ of the baseline (mm).
    pub baseline_std_mm: f64,
    /// Relative rotation angle (degrees).
    pub angle_deg: f64,
    /// σ of the angle (degrees).
    pub angle_std_deg: f64,
    /// RMS reprojection error over both images of every pair (px).
    pub rms_px: f64,
    /// Whether the intrinsics were refined with the pair.
    pub joint: bool,
    /// Image pairs used.
    pub pairs: usize,
    /// Pairs relabelled or left out, in words.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// The rectification.
    pub rectification: RectificationJson,
    /// The covariance of the calibrated parameters: `left.P` and `right.P` for each
    /// camera's intrinsics (P as [`crate::rig::uncertainty::PARAMETER_NAMES`]) and the
    /// right camera's pose right_from_left (`right.rx` … `right.tz`); the intrinsics'
    /// correlation with the pose only when they were refined with it (`joint`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<crate::rig::uncertainty::CalibrationCovariance>,
}

impl StereoFile {
    /// Writes the file atomically, pretty-printed.
    pub fn write(&self, path: &Path) -> Result<(), CameraFileError> {
        let text = serde_json::to_string_pretty(self).expect("a stereo file serialises");
        crate::report::write_atomic(path, text.as_bytes()).map_err(|source| CameraFileError::Io {
            path: path.display().to_string(),
            source,
        })
    }
}

/// A camera file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum CameraFileError {
    /// The file system said no.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the system said.
        source: std::io::Error,
    },
    /// The file is not a camera file.
    #[error("{path}: not a camera file: {what}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        what: String,
    },
}

impl CameraFile {
    /// The file of a camera known exactly rather than calibrated (a synthetic scene's):
    /// its intrinsics, no pose, σ 0, no views, and `note` as its warning.
    pub fn known(camera: &RigCamera, note: &str) -> Self {
        Self {
            camera: RigCamera {
                pose: None,
                ..camera.clone()
            },
            model: "k1k2".into(),
            rms_px: 0.0,
            std: StdJson {
                fx: 0.0,
                fy: 0.0,
                cx: 0.0,
                cy: 0.0,
                dist: [0.0; 5],
            },
            warnings: vec![note.into()],
            views: Vec::new(),
            dot_radius_mm: None,
            residual_pattern: None,
        }
    }

    /// The file of `calibration` for camera `name`; `views` lists every image given
    /// with its detected corners (None: no board), in order — the calibration used
    /// those with corners, in that order.
    pub fn new(
        name: &str,
        calibration: &Calibration,
        model: &str,
        views: &[(String, Option<DetectedPoints>)],
    ) -> Self {
        let k = &calibration.intrinsics;
        let mut used = 0;
        let views = views
            .iter()
            .map(|(image, corners)| {
                let (rms_px, outlier) = if corners.is_some() {
                    used += 1;
                    (
                        calibration.view_rms_px.get(used - 1).copied(),
                        calibration.outlier_views.contains(&(used - 1)),
                    )
                } else {
                    (None, false)
                };
                ViewJson {
                    image: image.clone(),
                    rms_px,
                    outlier,
                    corners_px: corners.as_ref().map(|c| c.px.clone()).unwrap_or_default(),
                    corner_ids: corners.as_ref().and_then(|c| c.ids.clone()),
                }
            })
            .collect();
        let s = &calibration.std;
        Self {
            camera: RigCamera {
                name: name.to_string(),
                width: calibration.width,
                height: calibration.height,
                fx: k.fx,
                fy: k.fy,
                cx: k.cx,
                cy: k.cy,
                skew: k.skew,
                dist: k.dist,
                pose: None,
            },
            model: model.to_string(),
            rms_px: calibration.rms_px,
            std: StdJson {
                fx: s.fx,
                fy: s.fy,
                cx: s.cx,
                cy: s.cy,
                dist: s.dist,
            },
            warnings: calibration.warnings.clone(),
            views,
            dot_radius_mm: calibration.dot_correction.as_ref().map(|c| c.radius_mm),
            residual_pattern: calibration.residual_pattern.as_ref().map(Into::into),
        }
    }

    /// Writes the file atomically, pretty-printed.
    pub fn write(&self, path: &Path) -> Result<(), CameraFileError> {
        let text = serde_json::to_string_pretty(self).expect("a camera file serialises");
        crate::report::write_atomic(path, text.as_bytes()).map_err(|source| CameraFileError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// Reads a camera file.
    pub fn read(path: &Path) -> Result<Self, CameraFileError> {
        let text = crate::text::read_text(path).map_err(|source| CameraFileError::Io {
            path: path.display().to_string(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|e| CameraFileError::Format {
            path: path.display().to_string(),
            what: e.to_string(),
        })
    }
}
