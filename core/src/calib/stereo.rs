//! Stereo calibration of a camera pair from simultaneous views of a board: the
//! relative pose (right_from_left: `x_r = R·x_l + T`, mm) by Levenberg–Marquardt over
//! R, T and every view's board pose, with each camera's intrinsics fixed (as
//! calibrated alone) or refined jointly; its standard deviations from the covariance;
//! and the stereo rectification of Bouguet's method as OpenCV's `stereoRectify`
//! computes it (each camera turned by half the relative rotation, then both so that
//! the baseline runs along x; a common virtual focal length and principal point).
//!
//! RMS follows OpenCV's `stereoCalibrate`: √(Σ over both images of ‖e‖² / (2·corners)).
//! Frames: board points (mm) in the board's Z = 0 plane; camera frames x right, y down,
//! z forward.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector2, Vector3};

use super::calibrate::{CalibError, CalibrationOptions, Layout, pose_from, refinement};
use super::zhang::pose_from_homography;
use crate::camera::{Intrinsics, Pose, project_cam};
use crate::geometry::{homography, mean_rotation};
use crate::lsq::{LeastSquares, levenberg_marquardt_normal};

/// Settings of the stereo calibration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StereoOptions {
    /// Refine both cameras' intrinsics with the relative pose (with the model and
    /// fixes of `intrinsics`); otherwise they stay as given.
    pub joint: bool,
    /// The model and fixes of a joint refinement.
    pub intrinsics: CalibrationOptions,
}

/// The rectified pair: rotations that turn each camera frame into its rectified frame,
/// and the common pinhole camera of both rectified images.
#[derive(Debug, Clone, PartialEq)]
pub struct Rectification {
    /// Left camera frame → rectified left frame.
    pub r1: Rotation3<f64>,
    /// Right camera frame → rectified right frame.
    pub r2: Rotation3<f64>,
    /// Common focal length of the rectified images (px).
    pub f_px: f64,
    /// Common principal point of the rectified images (px).
    pub c_px: Vector2<f64>,
    /// The x component of T in the rectified frames (mm), the only one left: as in
    /// OpenCV's P2 = [f 0 cx tx·f; 0 f cy 0; 0 0 1 0], negative when the right camera
    /// is to the right of the left one.
    pub tx_mm: f64,
}

impl Rectification {
    /// The rectified left-image pixel of a left-camera ray `n` (normalised, undistorted).
    pub fn left_px(&self, n: Vector2<f64>) -> Option<Vector2<f64>> {
        self.project(&self.r1, n)
    }

    /// The rectified right-image pixel of a right-camera ray `n`.
    pub fn right_px(&self, n: Vector2<f64>) -> Option<Vector2<f64>> {
        self.project(&self.r2, n)
    }

    fn project(&self, r: &Rotation3<f64>, n: Vector2<f64>) -> Option<Vector2<f64>> {
        let p = r * Vector3::new(n.x, n.y, 1.0);
        (p.z > 1e-12).then(|| self.c_px + self.f_px * Vector2::new(p.x / p.z, p.y / p.z))
    }
}

/// The result of a stereo calibration.
#[derive(Debug, Clone)]
pub struct StereoCalibration {
    /// Left intrinsics (as given, or refined).
    pub left: Intrinsics,
    /// Right intrinsics.
    pub right: Intrinsics,
    /// Rotation right_from_left.
    pub rotation: Rotation3<f64>,
    /// Translation right_from_left (mm): the left camera centre seen from the right.
    pub translation: Vector3<f64>,
    /// σ of the translation components (mm).
    pub translation_std_mm: Vector3<f64>,
    /// Baseline ‖T‖ (mm) and its σ.
    pub baseline_mm: (f64, f64),
    /// Relative rotation angle (rad) and its σ.
    pub angle_rad: (f64, f64),
    /// RMS reprojection error over both images (px).
    pub rms_px: f64,
    /// RMS per view pair (px).
    pub view_rms_px: Vec<f64>,
    /// The rectification.
    pub rectification: Rectification,
}

/// The least-squares problem: [left intrinsics, right intrinsics when joint], then
/// rotation vector and T of right_from_left, then 6 parameters per view (the board →
/// left pose).
struct Problem<'a> {
    layouts: Option<(Layout, Layout)>,
    fixed: (Intrinsics, Intrinsics),
    board: Vec<Vector3<f64>>,
    left: &'a [Vec<Vector2<f64>>],
    right: &'a [Vec<Vector2<f64>>],
}

fn compose(relative: &Pose, left: &Pose) -> Pose {
    Pose {
        rotation: relative.rotation * left.rotation,
        translation: relative.rotation * left.translation + relative.translation,
    }
}

impl Problem<'_> {
    fn intrinsic_count(&self) -> usize {
        self.layouts
            .as_ref()
            .map_or(0, |(l, r)| l.count() + r.count())
    }

    fn intrinsics(&self, x: &[f64]) -> (Intrinsics, Intrinsics) {
        match &self.layouts {
            Some((l, r)) => (
                l.unpack(&x[..l.count()]),
                r.unpack(&x[l.count()..l.count() + r.count()]),
            ),
            None => self.fixed,
        }
    }

    /// Residuals of view `v` (left then right, 2 per corner).
    fn view_residuals(
        &self,
        k: &(Intrinsics, Intrinsics),
        relative: &Pose,
        left: &Pose,
        v: usize,
        out: &mut [f64],
    ) -> bool {
        let right = compose(relative, left);
        let n = self.board.len();
        for (side, (pose, obs, kk)) in [(left, &self.left[v], &k.0), (&right, &self.right[v], &k.1)]
            .into_iter()
            .enumerate()
        {
            for (i, (b, o)) in self.board.iter().zip(obs.iter()).enumerate() {
                let Ok(p) = project_cam(kk, &pose.transform(b)) else {
                    return false;
                };
                out[side * 2 * n + 2 * i] = p.x - o.x;
                out[side * 2 * n + 2 * i + 1] = p.y - o.y;
            }
        }
        true
    }

    fn all_residuals(&self, x: &[f64], r: &mut [f64]) -> bool {
        let ni = self.intrinsic_count();
        let k = self.intrinsics(x);
        let relative = pose_from(&x[ni..ni + 6]);
        let per = 4 * self.board.len();
        (0..self.left.len()).all(|v| {
            let left = pose_from(&x[ni + 6 + 6 * v..ni + 12 + 6 * v]);
            self.view_residuals(&k, &relative, &left, v, &mut r[v * per..(v + 1) * per])
        })
    }
}

impl LeastSquares for Problem<'_> {
    fn residual_count(&self) -> usize {
        4 * self.board.len() * self.left.len()
    }

    fn evaluate(
        &self,
        x: &DVector<f64>,
        r: &mut DVector<f64>,
        jac: Option<&mut DMatrix<f64>>,
    ) -> bool {
        if !self.all_residuals(x.as_slice(), r.as_mut_slice()) {
            return false;
        }
        let Some(jac) = jac else {
            return true;
        };
        // Central differences: intrinsics and the relative pose touch every view, a
        // view's pose only its own rows.
        jac.fill(0.0);
        let ni = self.intrinsic_count();
        let per = 4 * self.board.len();
        let m = r.len();
        let step = |value: f64, rotation: bool| {
            if rotation {
                1e-7
            } else {
                1e-6 * value.abs().max(1e-2)
            }
        };
        let (mut plus, mut minus) = (vec![0.0; m], vec![0.0; m]);
        for p in 0..ni + 6 {
            let h = step(x[p], p >= ni && p < ni + 3);
            let mut xp = x.as_slice().to_vec();
            let mut xm = xp.clone();
            xp[p] += h;
            xm[p] -= h;
            if !self.all_residuals(&xp, &mut plus) || !self.all_residuals(&xm, &mut minus) {
                return false;
            }
            for i in 0..m {
                jac[(i, p)] = (plus[i] - minus[i]) / (2.0 * h);
            }
        }
        let k = self.intrinsics(x.as_slice());
        let relative = pose_from(&x.as_slice()[ni..ni + 6]);
        let (mut vp, mut vm) = (vec![0.0; per], vec![0.0; per]);
        for v in 0..self.left.len() {
            let base = ni + 6 + 6 * v;
            for q in 0..6 {
                let h = step(x[base + q], q < 3);
                let mut xp = x.as_slice()[base..base + 6].to_vec();
                let mut xm = xp.clone();
                xp[q] += h;
                xm[q] -= h;
                if !self.view_residuals(&k, &relative, &pose_from(&xp), v, &mut vp)
                    || !self.view_residuals(&k, &relative, &pose_from(&xm), v, &mut vm)
                {
                    return false;
                }
                for i in 0..per {
                    jac[(v * per + i, base + q)] = (vp[i] - vm[i]) / (2.0 * h);
                }
            }
        }
        true
    }
}

/// A view's board → camera pose from its corners with the camera's intrinsics: the
/// homography of the undistorted rays.
fn board_pose(
    board_mm: &[Vector2<f64>],
    px: &[Vector2<f64>],
    k: &Intrinsics,
) -> Result<Pose, CalibError> {
    let rays: Vec<Vector2<f64>> = px
        .iter()
        .map(|p| k.normalised_from_pixel(*p))
        .collect::<Result<_, _>>()
        .map_err(|e| CalibError::Stereo {
            what: e.to_string(),
        })?;
    let h = homography(board_mm, &rays).map_err(|e| CalibError::Stereo {
        what: e.to_string(),
    })?;
    Ok(pose_from_homography(
        &h,
        &Intrinsics::pinhole(1.0, 0.0, 0.0),
    ))
}

/// Calibrates the pair from views seen by both cameras (`left[v]` and `right[v]` the
/// corners of the same board pose, in the board's order), starting from each camera's
/// intrinsics.
pub fn calibrate_stereo(
    board_mm: &[Vector2<f64>],
    left: &[Vec<Vector2<f64>>],
    right: &[Vec<Vector2<f64>>],
    intrinsics: (Intrinsics, Intrinsics),
    image_size: (u32, u32),
    options: &StereoOptions,
) -> Result<StereoCalibration, CalibError> {
    if left.len() != right.len() || left.len() < 2 {
        return Err(CalibError::TooFewViews {
            needed: 2,
            found: left.len().min(right.len()),
        });
    }
    for (name, views) in [("left", left), ("right", right)] {
        for v in views {
            if v.len() != board_mm.len() {
                return Err(CalibError::CornerCount {
                    view: format!("a {name} view"),
                    found: v.len(),
                    expected: board_mm.len(),
                });
            }
        }
    }
    // Start: each view's pose in each camera, the relative pose averaged.
    let mut left_poses = Vec::with_capacity(left.len());
    let (mut rotations, mut translations) = (Vec::new(), Vec::new());
    for (l, r) in left.iter().zip(right) {
        let pl = board_pose(board_mm, l, &intrinsics.0)?;
        let pr = board_pose(board_mm, r, &intrinsics.1)?;
        let rel = pr.rotation * pl.rotation.inverse();
        translations.push(pr.translation - rel * pl.translation);
        rotations.push(rel);
        left_poses.push(pl);
    }
    let rotation0 = mean_rotation(&rotations, None).map_err(|e| CalibError::Stereo {
        what: e.to_string(),
    })?;
    let translation0 = translations.iter().sum::<Vector3<f64>>() / translations.len() as f64;
    let layouts = options.joint.then(|| {
        (
            Layout::new(options.intrinsics, intrinsics.0),
            Layout::new(options.intrinsics, intrinsics.1),
        )
    });
    let mut x0: Vec<f64> = Vec::new();
    if let Some((l, r)) = &layouts {
        x0.extend(l.pack(&intrinsics.0));
        x0.extend(r.pack(&intrinsics.1));
    }
    x0.extend(rotation0.scaled_axis().iter());
    x0.extend(translation0.iter());
    for p in &left_poses {
        x0.extend(p.rotation.scaled_axis().iter());
        x0.extend(p.translation.iter());
    }
    let problem = Problem {
        layouts,
        fixed: intrinsics,
        board: board_mm
            .iter()
            .map(|p| Vector3::new(p.x, p.y, 0.0))
            .collect(),
        left,
        right,
    };
    let report = levenberg_marquardt_normal(&problem, DVector::from_vec(x0), &refinement())?;
    let x = report.x.as_slice();
    let ni = problem.intrinsic_count();
    let (kl, kr) = problem.intrinsics(x);
    let relative = pose_from(&x[ni..ni + 6]);
    let covariance = report
        .covariance()
        .unwrap_or_else(|| DMatrix::zeros(x.len(), x.len()));
    let t = relative.translation;
    let t_cov = covariance.view((ni + 3, ni + 3), (3, 3)).into_owned();
    let baseline = t.norm();
    let unit = t / baseline.max(f64::MIN_POSITIVE);
    let baseline_std = (unit.transpose() * &t_cov * unit)[(0, 0)].max(0.0).sqrt();
    let w = relative.rotation.scaled_axis();
    let angle = w.norm();
    let w_unit = w / angle.max(f64::MIN_POSITIVE);
    let w_cov = covariance.view((ni, ni), (3, 3)).into_owned();
    let angle_std = (w_unit.transpose() * &w_cov * w_unit)[(0, 0)]
        .max(0.0)
        .sqrt();
    let per = 4 * board_mm.len();
    let view_rms_px: Vec<f64> = (0..left.len())
        .map(|v| {
            let e = &report.residuals.as_slice()[v * per..(v + 1) * per];
            (e.iter().map(|r| r * r).sum::<f64>() / (per / 2) as f64).sqrt()
        })
        .collect();
    let rms_px = (report.residuals.norm_squared() / (report.residuals.len() / 2) as f64).sqrt();
    let rectification = rectify(&kl, &kr, &relative, image_size);
    Ok(StereoCalibration {
        left: kl,
        right: kr,
        rotation: relative.rotation,
        translation: t,
        translation_std_mm: Vector3::new(
            t_cov[(0, 0)].max(0.0).sqrt(),
            t_cov[(1, 1)].max(0.0).sqrt(),
            t_cov[(2, 2)].max(0.0).sqrt(),
        ),
        baseline_mm: (baseline, baseline_std),
        angle_rad: (angle, angle_std),
        rms_px,
        view_rms_px,
        rectification,
    })
}

/// Bouguet's rectification (OpenCV's `stereoRectify` with zero disparity at infinity):
/// each camera turned by half the relative rotation, then both about the axis that
/// brings the baseline onto ±x; the focal length the smaller of the two fy, the
/// principal point the mean of where both image centres land.
pub fn rectify(
    left: &Intrinsics,
    right: &Intrinsics,
    relative: &Pose,
    (width, height): (u32, u32),
) -> Rectification {
    let half = Rotation3::from_scaled_axis(-0.5 * relative.rotation.scaled_axis());
    let t = half * relative.translation;
    let axis_index = if t.x.abs() > t.y.abs() { 0 } else { 1 };
    let mut target = Vector3::zeros();
    target[axis_index] = if t[axis_index] > 0.0 { 1.0 } else { -1.0 };
    let cross = t.cross(&target);
    let turn = if cross.norm() > 0.0 {
        let angle = (t[axis_index].abs() / t.norm()).clamp(-1.0, 1.0).acos();
        Rotation3::from_scaled_axis(cross.normalize() * angle)
    } else {
        Rotation3::identity()
    };
    let r1 = turn * half.inverse();
    let r2 = turn * half;
    let tx = (r2 * relative.translation).x;
    let f_px = left.fy.min(right.fy);
    // Where each image's centre lands in its rectified image (principal point 0).
    let centre = Vector2::new((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let landed = |k: &Intrinsics, r: &Rotation3<f64>| {
        let n = k
            .normalised_from_pixel(centre)
            .unwrap_or_else(|_| Vector2::zeros());
        let p = r * Vector3::new(n.x, n.y, 1.0);
        f_px * Vector2::new(p.x / p.z, p.y / p.z)
    };
    let mean = 0.5 * (landed(left, &r1) + landed(right, &r2));
    Rectification {
        r1,
        r2,
        f_px,
        c_px: centre - mean,
        tx_mm: tx,
    }
}

/// The 3 × 3 matrix of a rotation, row-major (for files).
pub fn rows(r: &Rotation3<f64>) -> [[f64; 3]; 3] {
    let m: &Matrix3<f64> = r.matrix();
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}
