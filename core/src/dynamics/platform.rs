//! A moving platform with two stereo pairs (the dual-stereo paper, 004): one pair (REF)
//! watches stationary reference points, the other (ROI) the structure; the platform's
//! own motion is taken out by expressing the ROI pair's points in a global frame fixed
//! by the reference points, frame by frame.
//!
//! - Pair-to-pair calibration ([`pair_transform`]): a target both pairs see parts of
//!   (two perpendicular boards, or any points of known layout) gives, per frame, each
//!   pair's pose of the target by absolute orientation (Horn/Kabsch); ROI → REF is
//!   T_REF ∘ T_ROI⁻¹, averaged over the frames (quaternion mean, mean translation),
//!   with the fits' residual and the spread over the frames as σ.
//! - The global frame of a frame ([`GlobalFrame::from_reference`]): the least-squares
//!   plane through the reference points, the centroids of two groups of them projected
//!   onto it (C and D), u = CD/|CD|, w the plane's normal (turned towards the REF pair),
//!   v = w × u, origin C. The paper writes v = u × w, which makes the axes
//!   left-handed; here they are right-handed, v the paper's −v.
//! - [`compensate`]: each ROI point X → global: Fᵀ·(A·X + a − C) with F = [u v w];
//!   the platform's own 6-DOF (the REF pair's origin and axes in the global frame) is
//!   an output.
//! - The structure's motion in a band, its direction and peaks: `band_motion`.
//!
//! Units: mm; angles in degrees in the outputs.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::geometry::{absolute_orientation, fit_plane, mean_rotation, rotation_angle_between};
use crate::tracks::Trajectories;

/// Why a platform step cannot be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlatformError {
    /// Too few points for a step.
    #[error("{what}: {found} points, at least {needed} needed")]
    TooFewPoints {
        /// The step.
        what: &'static str,
        /// Points given.
        found: usize,
        /// Points needed.
        needed: usize,
    },
    /// A geometric step failed (collinear points, coincident centroids, …).
    #[error("{0}")]
    Geometry(String),
}

/// The ROI pair's frame into the REF pair's: X_REF = R·X_ROI + t.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(into = "PairFile", try_from = "PairFile")]
pub struct PairTransform {
    /// R.
    pub rotation: Rotation3<f64>,
    /// t (mm).
    pub translation: Vector3<f64>,
    /// RMS residual of the target fits over every frame and point (mm).
    pub residual_mm: f64,
    /// σ of the rotation (degrees, the frames' spread about the mean over √n).
    pub sigma_rotation_deg: f64,
    /// σ of the translation per axis (mm, the frames' spread over √n).
    pub sigma_translation_mm: Vector3<f64>,
    /// Frames averaged.
    pub frames: usize,
    /// Calibration frames left out: their transform disagreed with the others' (a
    /// target point tracked wrongly, the target moved between the pairs' exposures).
    pub left_out: Vec<usize>,
}

/// `pair.json`: a [`PairTransform`] with its rotation by rows.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct PairFile {
    #[serde(rename = "R")]
    r: [[f64; 3]; 3],
    t_mm: [f64; 3],
    residual_mm: f64,
    sigma_rotation_deg: f64,
    sigma_translation_mm: [f64; 3],
    frames: usize,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    left_out_frames: Vec<usize>,
}

impl From<PairTransform> for PairFile {
    fn from(p: PairTransform) -> Self {
        Self {
            r: crate::calib::stereo::rows(&p.rotation),
            t_mm: p.translation.into(),
            residual_mm: p.residual_mm,
            sigma_rotation_deg: p.sigma_rotation_deg,
            sigma_translation_mm: p.sigma_translation_mm.into(),
            frames: p.frames,
            left_out_frames: p.left_out,
        }
    }
}

impl TryFrom<PairFile> for PairTransform {
    type Error = String;
    fn try_from(f: PairFile) -> Result<Self, String> {
        let m = Matrix3::from_fn(|i, j| f.r[i][j]);
        if !((m.transpose() * m - Matrix3::identity()).norm() < 1e-6 && m.determinant() > 0.0) {
            return Err("\"R\" is not a rotation (orthonormal rows, determinant +1)".into());
        }
        Ok(Self {
            rotation: Rotation3::from_matrix_unchecked(m),
            translation: f.t_mm.into(),
            residual_mm: f.residual_mm,
            sigma_rotation_deg: f.sigma_rotation_deg,
            sigma_translation_mm: f.sigma_translation_mm.into(),
            frames: f.frames,
            left_out: f.left_out_frames,
        })
    }
}

/// One frame of the pair-to-pair calibration: the target's points each pair measured,
/// as (position on the target, position in the pair's frame), mm.
#[derive(Debug, Clone, Default)]
pub struct PairCalibrationFrame {
    /// Its frame in the recordings.
    pub frame: usize,
    /// Points the REF pair measured.
    pub reference: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Points the ROI pair measured.
    pub roi: Vec<(Vector3<f64>, Vector3<f64>)>,
}

/// Two groups of reference points (indices): their centroids give C and D.
pub type Groups<'a> = (&'a [usize], &'a [usize]);

/// A target → pair transform X_pair = R·Y + t and its residuals (mm).
struct TargetFit {
    rotation: Rotation3<f64>,
    translation: Vector3<f64>,
    residuals: Vec<f64>,
}

/// The target → pair transform of one pair's points, and its residuals.
fn target_pose(
    points: &[(Vector3<f64>, Vector3<f64>)],
    what: &'static str,
) -> Result<TargetFit, PlatformError> {
    if points.len() < 3 {
        return Err(PlatformError::TooFewPoints {
            what,
            found: points.len(),
            needed: 3,
        });
    }
    let (src, dst): (Vec<_>, Vec<_>) = points.iter().copied().unzip();
    let s = absolute_orientation(&src, &dst, false)
        .map_err(|e| PlatformError::Geometry(format!("{what}: {e}")))?;
    let residuals = src
        .iter()
        .zip(&dst)
        .map(|(a, b)| (b - (s.rotation * a + s.translation)).norm())
        .collect();
    Ok(TargetFit {
        rotation: s.rotation,
        translation: s.translation,
        residuals,
    })
}

/// The calibration frames from each pair's trajectories of the target's points
/// (markers as in `target`: marker number, position on the target, mm): a frame takes
/// part where each pair sees three or more of them.
pub fn calibration_frames(
    target: &[(usize, Vector3<f64>)],
    reference: &Trajectories,
    roi: &Trajectories,
) -> Vec<PairCalibrationFrame> {
    let seen = |t: &Trajectories, f: usize| -> Vec<(Vector3<f64>, Vector3<f64>)> {
        target
            .iter()
            .filter(|(m, _)| *m < t.markers)
            .filter_map(|(m, p)| t.get(f, *m).map(|q| (*p, q)))
            .collect()
    };
    (0..reference.frames().min(roi.frames()))
        .map(|f| PairCalibrationFrame {
            frame: f,
            reference: seen(reference, f),
            roi: seen(roi, f),
        })
        .filter(|c| c.reference.len() >= 3 && c.roi.len() >= 3)
        .collect()
}

/// One calibration frame's ROI → REF transform: its recording frame, R, t (mm) and its
/// target fits' squared residuals (mm²).
type FrameTransform = (usize, Rotation3<f64>, Vector3<f64>, Vec<f64>);

/// A calibration frame's transform disagrees with the others' beyond this many robust
/// σ of their spread (rotation angle or translation distance from the median).
pub const DISAGREEING_SIGMAS: f64 = 5.0;

/// With too few frames (2 or 3) to tell which one is wrong, refuses frames whose
/// transforms disagree: two that place one of the ROI pair's target points further
/// apart than [`DISAGREEING_SIGMAS`] × √2 × the best frame's target-fit RMS (at least
/// 1 µm) of each other.
fn frames_agree(
    frames: &[PairCalibrationFrame],
    each: &[FrameTransform],
) -> Result<(), PlatformError> {
    let rms = |k: &FrameTransform| (k.3.iter().sum::<f64>() / k.3.len().max(1) as f64).sqrt();
    let noise = each.iter().map(rms).fold(f64::INFINITY, f64::min).max(1e-3);
    let bound = DISAGREEING_SIGMAS * std::f64::consts::SQRT_2 * noise;
    for (i, a) in each.iter().enumerate() {
        for b in &each[i + 1..] {
            let apart = frames[i]
                .roi
                .iter()
                .map(|(_, x)| ((a.1 * x + a.2) - (b.1 * x + b.2)).norm())
                .fold(0.0, f64::max);
            if apart > bound {
                return Err(PlatformError::Geometry(format!(
                    "pair-to-pair calibration: frames {} and {} place the target {apart:.3} mm apart, beyond the {bound:.3} mm their target fits allow; with four or more frames the one that disagrees is left out",
                    a.0, b.0
                )));
            }
        }
    }
    Ok(())
}

/// The ROI → REF transform averaged over the calibration `frames` (quaternion mean,
/// mean translation); with four or more, a frame whose transform stands out from the
/// others' (beyond [`DISAGREEING_SIGMAS`] robust σ) is left out and named; with two or
/// three, frames that disagree are an error.
pub fn pair_transform(frames: &[PairCalibrationFrame]) -> Result<PairTransform, PlatformError> {
    if frames.is_empty() {
        return Err(PlatformError::TooFewPoints {
            what: "pair-to-pair calibration frames",
            found: 0,
            needed: 1,
        });
    }
    let mut each = Vec::new();
    for f in frames {
        let r = target_pose(&f.reference, "the REF pair's target points")?;
        let o = target_pose(&f.roi, "the ROI pair's target points")?;
        // X_REF = R_ref·Y + t_ref, X_ROI = R_roi·Y + t_roi for a target point Y.
        let rotation = r.rotation * o.rotation.inverse();
        let translation = r.translation - rotation * o.translation;
        let squares: Vec<f64> = r
            .residuals
            .iter()
            .chain(&o.residuals)
            .map(|e| e * e)
            .collect();
        each.push((f.frame, rotation, translation, squares));
    }
    let mean = |kept: &[&FrameTransform]| {
        let rotations: Vec<Rotation3<f64>> = kept.iter().map(|k| k.1).collect();
        let rotation = mean_rotation(&rotations, None)
            .map_err(|e| PlatformError::Geometry(format!("pair-to-pair rotation: {e}")))?;
        let translation = kept.iter().map(|k| k.2).sum::<Vector3<f64>>() / kept.len() as f64;
        Ok::<_, PlatformError>((rotation, translation))
    };
    if each.len() < 4 {
        frames_agree(frames, &each)?;
    }
    let all: Vec<_> = each.iter().collect();
    let (rotation0, translation0) = mean(&all)?;
    let mut left_out = Vec::new();
    if each.len() >= 4 {
        let robust = |values: &[f64]| {
            let mut v = values.to_vec();
            let median = crate::stats::median(&mut v).unwrap_or(0.0);
            let mut dev: Vec<f64> = values.iter().map(|x| (x - median).abs()).collect();
            (
                median,
                1.4826 * crate::stats::median(&mut dev).unwrap_or(0.0),
            )
        };
        let angles: Vec<f64> = each
            .iter()
            .map(|k| rotation_angle_between(&k.1, &rotation0))
            .collect();
        let distances: Vec<f64> = each.iter().map(|k| (k.2 - translation0).norm()).collect();
        let (am, asig) = robust(&angles);
        let (dm, dsig) = robust(&distances);
        for (i, k) in each.iter().enumerate() {
            let off_angle = angles[i] - am > DISAGREEING_SIGMAS * asig.max(1e-9);
            let off_distance = distances[i] - dm > DISAGREEING_SIGMAS * dsig.max(1e-6);
            if off_angle || off_distance {
                left_out.push(k.0);
            }
        }
    }
    let kept: Vec<_> = each.iter().filter(|k| !left_out.contains(&k.0)).collect();
    let (rotation, translation) = if left_out.is_empty() {
        (rotation0, translation0)
    } else {
        mean(&kept)?
    };
    let n = kept.len() as f64;
    let spread = |values: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = values.collect();
        if v.len() < 2 {
            return f64::NAN;
        }
        (v.iter().map(|x| x * x).sum::<f64>() / (v.len() - 1) as f64).sqrt() / n.sqrt()
    };
    let sigma_rotation = spread(
        &mut kept
            .iter()
            .map(|k| rotation_angle_between(&k.1, &rotation).to_degrees()),
    );
    let sigma_translation =
        Vector3::from_fn(|a, _| spread(&mut kept.iter().map(|k| k.2[a] - translation[a])));
    let squares: Vec<f64> = kept.iter().flat_map(|k| k.3.iter().copied()).collect();
    Ok(PairTransform {
        rotation,
        translation,
        residual_mm: (squares.iter().sum::<f64>() / squares.len().max(1) as f64).sqrt(),
        sigma_rotation_deg: sigma_rotation,
        sigma_translation_mm: sigma_translation,
        frames: kept.len(),
        left_out,
    })
}

/// The global frame in the REF pair's frame: origin C and axes F = [u v w].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalFrame {
    /// C (mm, REF pair's frame).
    pub origin: Vector3<f64>,
    /// Columns u, v, w.
    pub axes: Matrix3<f64>,
    /// RMS distance of the reference points from their plane (mm).
    pub plane_rms_mm: f64,
}

impl GlobalFrame {
    /// The frame from the reference points (REF pair's frame, mm) and the two groups
    /// (indices into `points`) whose centroids give C and D.
    pub fn from_reference(
        points: &[Vector3<f64>],
        (first, second): Groups,
    ) -> Result<Self, PlatformError> {
        if points.len() < 3 {
            return Err(PlatformError::TooFewPoints {
                what: "reference points",
                found: points.len(),
                needed: 3,
            });
        }
        let plane = fit_plane(points).map_err(|e| PlatformError::Geometry(e.to_string()))?;
        // The normal towards the REF pair (its origin): the same side in every frame.
        let mut w = plane.normal;
        if w.dot(&(Vector3::zeros() - plane.centroid)) < 0.0 {
            w = -w;
        }
        let project = |group: &[usize]| -> Result<Vector3<f64>, PlatformError> {
            let chosen: Vec<Vector3<f64>> = group
                .iter()
                .map(|&k| {
                    points.get(k).copied().ok_or_else(|| {
                        PlatformError::Geometry(format!(
                            "reference point {k} of a group is not among the {}",
                            points.len()
                        ))
                    })
                })
                .collect::<Result<_, _>>()?;
            if chosen.is_empty() {
                return Err(PlatformError::Geometry(
                    "an empty group of reference points".into(),
                ));
            }
            let c = chosen.iter().sum::<Vector3<f64>>() / chosen.len() as f64;
            Ok(c - w * w.dot(&(c - plane.centroid)))
        };
        let (c, d) = (project(first)?, project(second)?);
        let cd = d - c;
        if cd.norm() < 1e-9 * (1.0 + c.norm()) {
            return Err(PlatformError::Geometry(
                "the two groups of reference points have one centroid: no direction u".into(),
            ));
        }
        let u = cd.normalize();
        let v = w.cross(&u);
        Ok(Self {
            origin: c,
            axes: Matrix3::from_columns(&[u, v, w]),
            plane_rms_mm: plane.rms_mm,
        })
    }

    /// A point of the REF pair's frame in global coordinates.
    pub fn to_global(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.axes.transpose() * (p - self.origin)
    }
}

/// The platform's pose in one frame: the REF pair's origin in global coordinates (mm)
/// and the rotation from its axes to the global ones as ω, φ, κ (degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatformPose {
    /// The REF pair's origin (mm, global).
    pub position_mm: Vector3<f64>,
    /// ω, φ, κ of R_global←REF = Rz(κ)·Ry(φ)·Rx(ω) (degrees).
    pub angles_deg: [f64; 3],
    /// RMS distance of the reference points from their plane (mm).
    pub plane_rms_mm: f64,
}

/// What [`compensate`] gives.
#[derive(Debug, Clone)]
pub struct Compensated {
    /// The ROI points in the global frame (mm).
    pub trajectories: Trajectories,
    /// The platform per frame (None where the reference points do not give a frame).
    pub platform: Vec<Option<PlatformPose>>,
}

/// The ROI pair's `roi` trajectories (its frame) in the global frame fixed by the
/// `reference` trajectories (REF pair's frame) of each frame, through `pair`.
pub fn compensate(
    roi: &Trajectories,
    reference: &Trajectories,
    pair: &PairTransform,
    groups: Groups,
) -> Result<Compensated, PlatformError> {
    let frames = roi.frames().min(reference.frames());
    let mut out = Trajectories::new(roi.t_s[..frames].to_vec(), roi.markers);
    let mut platform = Vec::with_capacity(frames);
    for f in 0..frames {
        let points: Option<Vec<Vector3<f64>>> = (0..reference.markers)
            .map(|j| reference.get(f, j))
            .collect();
        let Some(global) = points.and_then(|p| GlobalFrame::from_reference(&p, groups).ok()) else {
            platform.push(None);
            continue;
        };
        let to_global = global.axes.transpose();
        let rotation = Rotation3::from_matrix_unchecked(to_global);
        platform.push(Some(PlatformPose {
            position_mm: global.to_global(&Vector3::zeros()),
            angles_deg: super::rigid::euler_angles(&rotation).map(f64::to_degrees),
            plane_rms_mm: global.plane_rms_mm,
        }));
        for j in 0..roi.markers {
            if let Some(p) = roi.get(f, j) {
                let in_reference = pair.rotation * p + pair.translation;
                out.positions[f * roi.markers + j] = Some(global.to_global(&in_reference));
            }
        }
    }
    Ok(Compensated {
        trajectories: out,
        platform,
    })
}

/// Header of `platform_sixdof.csv`.
pub const PLATFORM_HEADER: &str =
    "frame,t_s,x_mm,y_mm,z_mm,omega_deg,phi_deg,kappa_deg,plane_rms_mm";

/// Writes `platform_sixdof.csv`: the REF pair's origin (mm) and axes (ω, φ, κ) in the
/// global frame per frame; a frame without a global frame has no row.
pub fn write_platform(path: &std::path::Path, c: &Compensated) -> std::io::Result<()> {
    use std::fmt::Write as _;
    let mut text = String::from(PLATFORM_HEADER);
    text.push('\n');
    for (f, p) in c.platform.iter().enumerate() {
        let Some(p) = p else { continue };
        let [o, ph, k] = p.angles_deg;
        let _ = writeln!(
            text,
            "{f},{:.6},{:.6},{:.6},{:.6},{o:.8},{ph:.8},{k:.8},{:.6}",
            c.trajectories.t_s[f],
            p.position_mm.x,
            p.position_mm.y,
            p.position_mm.z,
            p.plane_rms_mm
        );
    }
    crate::report::write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A calibration frame: four target points (target frame), seen by the REF pair
    /// shifted by `shift` and by the ROI pair as they are, with `noise` (mm) on one.
    fn calibration_frame(frame: usize, shift: Vector3<f64>, noise: f64) -> PairCalibrationFrame {
        let target = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(100.0, 0.0, 0.0),
            Vector3::new(0.0, 80.0, 0.0),
            Vector3::new(100.0, 80.0, 20.0),
        ];
        PairCalibrationFrame {
            frame,
            reference: target.iter().map(|y| (*y, y + shift)).collect(),
            roi: target
                .iter()
                .enumerate()
                .map(|(k, y)| {
                    (
                        *y,
                        y + Vector3::new(if k == 1 { noise } else { 0.0 }, 0.0, 0.0),
                    )
                })
                .collect(),
        }
    }

    #[test]
    fn two_or_three_calibration_frames_that_disagree_are_refused() {
        let shift = Vector3::new(500.0, 0.0, 10.0);
        let agree = [
            calibration_frame(2, shift, 0.01),
            calibration_frame(5, shift, -0.01),
        ];
        let pair = pair_transform(&agree).unwrap();
        assert!(
            (pair.translation - shift).norm() < 0.05,
            "{}",
            pair.translation
        );
        // A target point tracked 40 mm off in frame 5: two frames cannot say which is
        // right.
        let disagree = [
            calibration_frame(2, shift, 0.01),
            calibration_frame(5, shift, 40.0),
        ];
        let e = pair_transform(&disagree).unwrap_err().to_string();
        assert!(e.contains("frames 2 and 5 place the target"), "{e}");
    }

    #[test]
    fn the_global_frame_is_right_handed_with_w_towards_the_pair() {
        // Reference points on a plane 1.5 m below the pair (REF frame: z forward, down).
        let points: Vec<Vector3<f64>> = [
            (-300.0, -100.0),
            (-150.0, 120.0),
            (0.0, -50.0),
            (150.0, 110.0),
            (300.0, -90.0),
        ]
        .iter()
        .map(|&(x, y)| Vector3::new(x, y, 1500.0))
        .collect();
        let g = GlobalFrame::from_reference(&points, (&[0, 1, 2], &[2, 3, 4])).unwrap();
        let (u, v, w) = (
            g.axes.column(0).into_owned(),
            g.axes.column(1).into_owned(),
            g.axes.column(2).into_owned(),
        );
        assert!((u.cross(&v) - w).norm() < 1e-12);
        assert!((w - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12, "{w}");
        assert!(u.x > 0.99, "{u}");
        assert!(g.plane_rms_mm < 1e-9);
        // The origin is C: group 1's centroid.
        assert!(g.to_global(&Vector3::new(-150.0, -10.0, 1500.0)).norm() < 1e-9);
        assert!(matches!(
            GlobalFrame::from_reference(&points, (&[0, 1], &[0, 1])),
            Err(PlatformError::Geometry(_))
        ));
        // pair.json: its rotation must be one.
        let file = |r: &str| {
            format!(
                r#"{{"R": {r}, "t_mm": [1, 2, 3], "residual_mm": 0.1, "sigma_rotation_deg": 0.01, "sigma_translation_mm": [0.1, 0.1, 0.1], "frames": 20}}"#
            )
        };
        let p: PairTransform = serde_json::from_str(&file("[[0,-1,0],[1,0,0],[0,0,1]]")).unwrap();
        assert_eq!(p.translation, Vector3::new(1.0, 2.0, 3.0));
        let back: PairTransform =
            serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(back, p);
        let e = serde_json::from_str::<PairTransform>(&file("[[2,0,0],[0,1,0],[0,0,1]]"));
        assert!(e.unwrap_err().to_string().contains("is not a rotation"));
    }
}
