//! Rigid-body motion (6-DOF) from tracked 3-D points, as the close-range
//! photogrammetry paper (002) finds it with its stereo pair: each frame's points of
//! the body fitted to their reference positions by absolute orientation (Horn's unit
//! quaternions, [`crate::geometry::absolute_orientation`]).
//!
//! The motion of frame t: X(t) = R·(X_ref − c_ref) + c_ref + T, with c_ref the centroid
//! of the chosen markers' reference positions, in the points' world frame, and
//! R = Rz(κ)·Ry(φ)·Rx(ω). The reference is the first frame, a chosen frame, or the
//! mean pose (the markers' positions averaged after each frame is moved back onto the
//! reference, three times over). Per frame: the fit's RMS residual (a non-rigid motion
//! or a bad point shows in it), the markers used and those left out (with
//! `reject_sigmas`: a residual above that many robust σ of the frame's residuals, the
//! fit repeated without it), and σ of the six parameters: linearised weighted least
//! squares, each point weighted by the inverse of its covariance plus its reference
//! position's (rotated), or, without covariances, by the fit's own residual variance.
//!
//! Units: mm and s; angles in degrees in [`RigidPose`], radians inside.

use std::path::Path;

use nalgebra::{Matrix3, Matrix6, Rotation3, SMatrix, Vector3, Vector6};

use crate::geometry::absolute_orientation;
use crate::tracks::Trajectories;

/// Which pose the motion is measured from (in files: `first`, `mean` or `frame:N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum RigidReference {
    /// The first frame where every chosen marker is seen.
    #[default]
    First,
    /// Frame N (zero-based); every chosen marker must be seen there.
    Frame(usize),
    /// The mean pose over all frames.
    Mean,
}

impl std::str::FromStr for RigidReference {
    type Err = String;
    /// `first`, `mean` or `frame:N`.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "first" => Ok(Self::First),
            "mean" => Ok(Self::Mean),
            _ => s
                .strip_prefix("frame:")
                .and_then(|n| n.parse().ok())
                .map(Self::Frame)
                .ok_or_else(|| format!("{s:?}: first, mean or frame:N")),
        }
    }
}

impl TryFrom<String> for RigidReference {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::fmt::Display for RigidReference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::First => write!(f, "first"),
            Self::Mean => write!(f, "mean"),
            Self::Frame(n) => write!(f, "frame:{n}"),
        }
    }
}

impl From<RigidReference> for String {
    fn from(r: RigidReference) -> String {
        r.to_string()
    }
}

/// How the motion is found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidOptions {
    /// The reference pose.
    pub reference: RigidReference,
    /// Leave out a marker whose residual exceeds this many robust σ of its frame's
    /// residuals (None: keep every marker).
    pub reject_sigmas: Option<f64>,
}

impl Default for RigidOptions {
    /// The first frame; markers left out above 5 σ.
    fn default() -> Self {
        Self {
            reference: RigidReference::First,
            reject_sigmas: Some(5.0),
        }
    }
}

/// The body's pose in one frame relative to the reference.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidPose {
    /// The frame.
    pub frame: usize,
    /// Its time (s).
    pub t_s: f64,
    /// T (mm, world frame).
    pub translation_mm: Vector3<f64>,
    /// ω, φ, κ (degrees): R = Rz(κ)·Ry(φ)·Rx(ω).
    pub angles_deg: [f64; 3],
    /// RMS over the markers used of the fit's residual (mm, 3-D distance).
    pub fit_rms_mm: f64,
    /// Markers the fit used.
    pub used: usize,
    /// Markers left out as outliers in this frame.
    pub rejected: Vec<usize>,
    /// σ of tx, ty, tz (mm) and of ω, φ, κ (degrees).
    pub sigma: [f64; 6],
}

/// The motion of a rigid body over a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidMotion {
    /// The markers of the body.
    pub markers: Vec<usize>,
    /// Their reference positions (mm).
    pub reference_mm: Vec<Vector3<f64>>,
    /// c_ref (mm).
    pub centroid_mm: Vector3<f64>,
    /// The frame the motion is measured from (None: the mean pose).
    pub reference_frame: Option<usize>,
    /// Per frame its pose; None where fewer than three markers are seen (or the rest
    /// are on one line).
    pub poses: Vec<Option<RigidPose>>,
}

impl RigidMotion {
    /// The median of `value` over the frames with a pose (NaN without one).
    pub fn median_of(&self, value: impl Fn(&RigidPose) -> f64) -> f64 {
        let mut v: Vec<f64> = self.poses.iter().flatten().map(value).collect();
        crate::stats::median(&mut v).unwrap_or(f64::NAN)
    }
}

/// Why a rigid motion cannot be found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigidError {
    /// Fewer than three markers chosen, or one chosen twice.
    #[error("a rigid body needs three or more distinct markers, not {0:?}")]
    TooFewMarkers(Vec<usize>),
    /// Fewer targets than one camera's resection takes.
    #[error(
        "one camera's resection needs {needed} or more targets, not all in one plane; found {found}"
    )]
    TooFewTargets {
        /// Targets given.
        found: usize,
        /// Targets needed.
        needed: usize,
    },
    /// A chosen marker is not in the trajectories.
    #[error("marker {marker} is not in the trajectories ({markers} markers)")]
    NoSuchMarker {
        /// The marker.
        marker: usize,
        /// Markers in the trajectories.
        markers: usize,
    },
    /// The reference frame does not hold every chosen marker.
    #[error("{0}")]
    Reference(String),
    /// No frame gives the body a pose: an empty result is no result.
    #[error(
        "no frame of {frames} gives the body of markers {markers:?} a pose (each needs three or more of them seen, fitting the reference within the rejection threshold)"
    )]
    NoPose {
        /// Frames looked at.
        frames: usize,
        /// The body's markers.
        markers: Vec<usize>,
    },
}

/// ω, φ, κ (rad) of R = Rz(κ)·Ry(φ)·Rx(ω).
pub fn euler_angles(r: &Rotation3<f64>) -> [f64; 3] {
    let m = r.matrix();
    let phi = (-m[(2, 0)]).clamp(-1.0, 1.0).asin();
    [m[(2, 1)].atan2(m[(2, 2)]), phi, m[(1, 0)].atan2(m[(0, 0)])]
}

/// R = Rz(κ)·Ry(φ)·Rx(ω) from ω, φ, κ (rad).
pub fn rotation_from_euler([omega, phi, kappa]: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), kappa)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), phi)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), omega)
}

/// The 6-DOF motion of the body made of `markers` in `trajectories`; `covariances`
/// (mm², indexed as the trajectories' positions) weight the points and give σ.
pub fn rigid_motion(
    trajectories: &Trajectories,
    covariances: Option<&[Option<Matrix3<f64>>]>,
    markers: &[usize],
    options: RigidOptions,
) -> Result<RigidMotion, RigidError> {
    let mut distinct = markers.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    if distinct.len() < 3 || distinct.len() != markers.len() {
        return Err(RigidError::TooFewMarkers(markers.to_vec()));
    }
    if let Some(&marker) = markers.iter().find(|&&j| j >= trajectories.markers) {
        return Err(RigidError::NoSuchMarker {
            marker,
            markers: trajectories.markers,
        });
    }
    let frames = trajectories.frames();
    let seen = |f: usize| -> Vec<Option<Vector3<f64>>> {
        markers.iter().map(|&j| trajectories.get(f, j)).collect()
    };
    let cov = |f: usize, k: usize| -> Option<Matrix3<f64>> {
        covariances
            .and_then(|c| c.get(f * trajectories.markers + markers[k]).copied())
            .flatten()
    };
    let all_seen = |f: usize| seen(f).iter().all(Option::is_some);
    let mut reference_frame = None;
    let (mut reference, reference_cov): (Vec<Vector3<f64>>, Vec<Option<Matrix3<f64>>>) =
        match options.reference {
            RigidReference::First | RigidReference::Frame(_) => {
                let f = match options.reference {
                    RigidReference::Frame(n) if n < frames && all_seen(n) => n,
                    RigidReference::Frame(n) => {
                        return Err(RigidError::Reference(format!(
                            "frame {n} does not hold every marker of the body ({frames} frames)"
                        )));
                    }
                    _ => (0..frames).find(|&f| all_seen(f)).ok_or_else(|| {
                        RigidError::Reference(
                            "no frame holds every marker of the body: choose the mean as the reference".into(),
                        )
                    })?,
                };
                reference_frame = Some(f);
                (
                    seen(f).into_iter().flatten().collect(),
                    (0..markers.len()).map(|k| cov(f, k)).collect(),
                )
            }
            RigidReference::Mean => {
                let mut sum = vec![(Vector3::zeros(), 0usize); markers.len()];
                for f in 0..frames {
                    for (s, p) in sum.iter_mut().zip(seen(f)) {
                        if let Some(p) = p {
                            s.0 += p;
                            s.1 += 1;
                        }
                    }
                }
                if let Some(k) = sum.iter().position(|s| s.1 == 0) {
                    return Err(RigidError::Reference(format!(
                        "marker {} is seen in no frame",
                        markers[k]
                    )));
                }
                // The mean of n frames: its uncertainty is the frames' own over n,
                // taken as negligible here beside one frame's.
                (
                    sum.iter().map(|(s, n)| s / *n as f64).collect(),
                    vec![None; markers.len()],
                )
            }
        };
    let fit = |reference: &[Vector3<f64>], reference_cov: &[Option<Matrix3<f64>>]| {
        let reference = ReferencePoints::new(reference, reference_cov);
        (0..frames)
            .map(|f| {
                fit_frame(
                    f,
                    trajectories.t_s[f],
                    &seen(f),
                    &reference,
                    &|k| cov(f, k),
                    options.reject_sigmas,
                )
            })
            .collect::<Vec<_>>()
    };
    let mut fitted = fit(&reference, &reference_cov);
    if options.reference == RigidReference::Mean {
        // Each frame's points moved back onto the reference, averaged: the mean pose.
        for _ in 0..3 {
            let mut sum = vec![(Vector3::zeros(), 0usize); markers.len()];
            for (f, pose) in fitted.iter().enumerate() {
                let Some((_, r, t)) = pose else { continue };
                for (s, p) in sum.iter_mut().zip(seen(f)) {
                    if let Some(p) = p {
                        s.0 += r.inverse() * (p - t);
                        s.1 += 1;
                    }
                }
            }
            reference = sum.iter().map(|(s, n)| s / (*n).max(1) as f64).collect();
            fitted = fit(&reference, &reference_cov);
        }
    }
    if fitted.iter().all(Option::is_none) {
        return Err(RigidError::NoPose {
            frames,
            markers: markers.to_vec(),
        });
    }
    let centroid = reference.iter().sum::<Vector3<f64>>() / reference.len() as f64;
    Ok(RigidMotion {
        markers: markers.to_vec(),
        reference_mm: reference,
        centroid_mm: centroid,
        reference_frame,
        poses: fitted
            .into_iter()
            .map(|p| p.map(|(pose, _, _)| pose))
            .collect(),
    })
}

/// The reference positions of the body's markers (mm), their covariances, and their
/// centroid c_ref.
struct ReferencePoints<'a> {
    points: &'a [Vector3<f64>],
    covariances: &'a [Option<Matrix3<f64>>],
    centroid: Vector3<f64>,
}

impl<'a> ReferencePoints<'a> {
    fn new(points: &'a [Vector3<f64>], covariances: &'a [Option<Matrix3<f64>>]) -> Self {
        Self {
            points,
            covariances,
            centroid: points.iter().sum::<Vector3<f64>>() / points.len() as f64,
        }
    }
}

/// One frame's fit: the pose, and Horn's R and t (dst = R·src + t) for the mean pose.
fn fit_frame(
    frame: usize,
    t_s: f64,
    points: &[Option<Vector3<f64>>],
    reference: &ReferencePoints,
    cov: &dyn Fn(usize) -> Option<Matrix3<f64>>,
    reject_sigmas: Option<f64>,
) -> Option<(RigidPose, Rotation3<f64>, Vector3<f64>)> {
    let mut used: Vec<usize> = (0..points.len()).filter(|&k| points[k].is_some()).collect();
    let mut rejected = Vec::new();
    let centroid = reference.centroid;
    loop {
        if used.len() < 3 {
            return None;
        }
        let src: Vec<Vector3<f64>> = used.iter().map(|&k| reference.points[k]).collect();
        let dst: Vec<Vector3<f64>> = used.iter().map(|&k| points[k].expect("used")).collect();
        let s = absolute_orientation(&src, &dst, false).ok()?;
        let residuals: Vec<f64> = src
            .iter()
            .zip(&dst)
            .map(|(a, b)| (b - (s.rotation * a + s.translation)).norm())
            .collect();
        if let Some(limit) = reject_sigmas
            && used.len() > 3
            && let Some(k) = outlier(&src, &dst, &residuals, limit)
        {
            rejected.push(used.remove(k));
            continue;
        }
        let fit_rms =
            (residuals.iter().map(|r| r * r).sum::<f64>() / residuals.len() as f64).sqrt();
        // dst = R·src + t = R·(src − c) + c + T.
        let translation = s.translation - centroid + s.rotation * centroid;
        let angles = euler_angles(&s.rotation);
        let sigma = parameter_sigma(&used, reference, (&s.rotation, angles), cov, &residuals);
        rejected.sort_unstable();
        let pose = RigidPose {
            frame,
            t_s,
            translation_mm: translation,
            angles_deg: angles.map(f64::to_degrees),
            fit_rms_mm: fit_rms,
            used: used.len(),
            rejected,
            sigma,
        };
        return Some((pose, s.rotation, s.translation));
    }
}

/// The point with the largest residual when, against the fit without it, it lies
/// beyond `limit` robust σ of the others' residuals (σ per axis = median 3-D distance
/// / 1.538, that of a 3-D Gaussian); None otherwise. The fit without it is needed: a
/// least-squares fit spreads one gross error over every point's residual.
fn outlier(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    residuals: &[f64],
    limit: f64,
) -> Option<usize> {
    let (k, _) = residuals
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    let keep = |v: &[Vector3<f64>]| -> Vec<Vector3<f64>> {
        v.iter()
            .enumerate()
            .filter(|(i, _)| *i != k)
            .map(|(_, p)| *p)
            .collect()
    };
    let (a, b) = (keep(src), keep(dst));
    let s = absolute_orientation(&a, &b, false).ok()?;
    let mut others: Vec<f64> = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (q - (s.rotation * p + s.translation)).norm())
        .collect();
    others.sort_by(f64::total_cmp);
    let sigma = others[others.len() / 2] / 1.538;
    let candidate = (dst[k] - (s.rotation * src[k] + s.translation)).norm();
    (sigma > 0.0 && candidate > limit * sigma * 3f64.sqrt()).then_some(k)
}

/// σ of (tx, ty, tz) mm and (ω, φ, κ) degrees by linearised weighted least squares.
fn parameter_sigma(
    used: &[usize],
    reference: &ReferencePoints,
    (rotation, angles): (&Rotation3<f64>, [f64; 3]),
    cov: &dyn Fn(usize) -> Option<Matrix3<f64>>,
    residuals: &[f64],
) -> [f64; 6] {
    // X = R(ω, φ, κ)·(X_ref − c) + c + T: ∂X/∂T = I, ∂X/∂angle by central differences.
    let jacobian = |r: &Vector3<f64>| -> SMatrix<f64, 3, 6> {
        let mut j = SMatrix::<f64, 3, 6>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        let h = 1e-6;
        for a in 0..3 {
            let (mut plus, mut minus) = (angles, angles);
            plus[a] += h;
            minus[a] -= h;
            let d = (rotation_from_euler(plus) * r - rotation_from_euler(minus) * r) / (2.0 * h);
            j.set_column(3 + a, &d);
        }
        j
    };
    let weighted = used.iter().all(|&k| cov(k).is_some());
    let mut normal = Matrix6::zeros();
    for &k in used {
        let r = reference.points[k] - reference.centroid;
        let j = jacobian(&r);
        let w = if weighted {
            let mut c = cov(k).expect("weighted");
            if let Some(rc) = reference.covariances[k] {
                c += rotation.matrix() * rc * rotation.matrix().transpose();
            }
            c.try_inverse().unwrap_or_else(Matrix3::zeros)
        } else {
            Matrix3::identity()
        };
        normal += j.transpose() * w * j;
    }
    let scale = if weighted {
        1.0
    } else {
        // The fit's own residual variance per axis: Σ r² / (3n − 6).
        let dof = (3 * used.len()).saturating_sub(6).max(1) as f64;
        residuals.iter().map(|r| r * r).sum::<f64>() / dof
    };
    let Some(inverse) = normal.try_inverse() else {
        return [f64::NAN; 6];
    };
    let d = Vector6::from_fn(|i, _| (scale * inverse[(i, i)]).max(0.0).sqrt());
    [
        d[0],
        d[1],
        d[2],
        d[3].to_degrees(),
        d[4].to_degrees(),
        d[5].to_degrees(),
    ]
}

/// Header of `sixdof.csv`.
pub const SIXDOF_HEADER: &str = "frame,t_s,tx_mm,ty_mm,tz_mm,omega_deg,phi_deg,kappa_deg,fit_rms_mm,markers_used,sigma_tx_mm,sigma_ty_mm,sigma_tz_mm,sigma_omega_deg,sigma_phi_deg,sigma_kappa_deg";

/// Writes `sixdof.csv`: a row per frame with a pose (frames without one have no row).
pub fn write_sixdof(path: &Path, motion: &RigidMotion) -> std::io::Result<()> {
    use std::fmt::Write as _;
    let mut text = String::from(SIXDOF_HEADER);
    text.push('\n');
    for p in motion.poses.iter().flatten() {
        let t = p.translation_mm;
        let [o, f, k] = p.angles_deg;
        let s = p.sigma;
        let _ = writeln!(
            text,
            "{},{:.6},{:.6},{:.6},{:.6},{:.8},{:.8},{:.8},{:.6},{},{:.6},{:.6},{:.6},{:.8},{:.8},{:.8}",
            p.frame,
            p.t_s,
            t.x,
            t.y,
            t.z,
            o,
            f,
            k,
            p.fit_rms_mm,
            p.used,
            s[0],
            s[1],
            s[2],
            s[3],
            s[4],
            s[5]
        );
    }
    crate::report::write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_posed_in_no_frame_is_an_error() {
        // Three markers, each frame seeing two of them: a mean reference, but no frame
        // with three points to fit.
        let mut t = Trajectories::new(vec![0.0, 0.1, 0.2], 3);
        let points = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(0.0, 10.0, 0.0),
        ];
        for f in 0..3 {
            for j in (0..3).filter(|&j| j != f) {
                t.set(f, j, points[j]);
            }
        }
        let options = RigidOptions {
            reference: RigidReference::Mean,
            ..RigidOptions::default()
        };
        let e = rigid_motion(&t, None, &[0, 1, 2], options).unwrap_err();
        assert!(matches!(e, RigidError::NoPose { frames: 3, .. }), "{e}");
        assert!(
            e.to_string()
                .starts_with("no frame of 3 gives the body of markers [0, 1, 2] a pose")
        );
    }

    #[test]
    fn euler_angles_round_trip_in_the_papers_order() {
        let angles = [0.1, -0.2, 0.3];
        let r = rotation_from_euler(angles);
        let back = euler_angles(&r);
        for (a, b) in angles.iter().zip(back) {
            assert!((a - b).abs() < 1e-12, "{angles:?} vs {back:?}");
        }
        // Rz(κ)·Ry(φ)·Rx(ω) applied to x̂ with only κ: x̂ turns towards ŷ.
        let p = rotation_from_euler([0.0, 0.0, 90f64.to_radians()]) * Vector3::x();
        assert!((p - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn a_known_motion_is_recovered_and_a_bad_marker_left_out() {
        let body: Vec<Vector3<f64>> = (0..8)
            .map(|k| {
                let k = k as f64;
                Vector3::new(100.0 * (k * 1.3).cos(), 80.0 * (k * 0.7).sin(), 30.0 * k)
            })
            .collect();
        let centroid = body.iter().sum::<Vector3<f64>>() / 8.0;
        let poses: Vec<([f64; 3], Vector3<f64>)> = (0..5)
            .map(|f| {
                let f = f as f64;
                (
                    [0.01 * f, -0.02 * f, 0.015 * f],
                    Vector3::new(f, -2.0 * f, 0.5 * f),
                )
            })
            .collect();
        let mut t = Trajectories::new((0..5).map(|f| f as f64 / 30.0).collect(), 8);
        for (f, (angles, shift)) in poses.iter().enumerate() {
            let r = rotation_from_euler(*angles);
            for (j, p) in body.iter().enumerate() {
                let mut x = r * (p - centroid) + centroid + shift;
                if f == 3 && j == 5 {
                    x.x += 10.0;
                }
                t.positions[f * 8 + j] = Some(x);
            }
        }
        let markers: Vec<usize> = (0..8).collect();
        let motion = rigid_motion(&t, None, &markers, RigidOptions::default()).unwrap();
        for (f, (angles, shift)) in poses.iter().enumerate() {
            let p = motion.poses[f].as_ref().unwrap();
            assert!((p.translation_mm - shift).norm() < 1e-9, "{f}: {p:?}");
            for (a, b) in angles.iter().zip(p.angles_deg) {
                assert!((a.to_degrees() - b).abs() < 1e-9, "{f}: {p:?}");
            }
            assert_eq!(p.rejected, if f == 3 { vec![5] } else { vec![] });
        }
        // Without the robust option the bad marker shows in the fit's residual.
        let plain = RigidOptions {
            reject_sigmas: None,
            ..RigidOptions::default()
        };
        let motion = rigid_motion(&t, None, &markers, plain).unwrap();
        assert!(motion.poses[3].as_ref().unwrap().fit_rms_mm > 2.0);
        assert!(motion.poses[2].as_ref().unwrap().fit_rms_mm < 1e-9);
        assert_eq!(
            rigid_motion(&t, None, &[0, 1], plain),
            Err(RigidError::TooFewMarkers(vec![0, 1]))
        );
        assert!(matches!(
            rigid_motion(&t, None, &[0, 1, 9], plain),
            Err(RigidError::NoSuchMarker { marker: 9, .. })
        ));
        assert_eq!("frame:12".parse(), Ok(RigidReference::Frame(12)));
        assert!("last".parse::<RigidReference>().is_err());
    }
}
