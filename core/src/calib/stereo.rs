//! Stereo calibration of a camera pair from simultaneous views of a board: the
//! relative pose (right_from_left: `x_r = R·x_l + T`, mm) by Levenberg–Marquardt over
//! R, T and every view's board pose, with each camera's intrinsics fixed (as
//! calibrated alone) or refined jointly; its standard deviations from the covariance
//! (with fixed intrinsics, their own covariance taken in through the pose's
//! sensitivity to each: [`StereoCalibration::include_intrinsics`]);
//! and the stereo rectification of Bouguet's method as OpenCV's `stereoRectify`
//! computes it (each camera turned by half the relative rotation, then both so that
//! the baseline runs along x; a common virtual focal length and principal point).
//!
//! **Corner order of a pair.** Both cameras must label the same physical corner alike.
//! The detector's rule (the square outside corner 0 is dark) decides that only on a board
//! that no turn maps onto itself; on a symmetric board ([`labellings`](super::chessboard::BoardSize::labellings): even ×
//! even, odd × odd, square) each camera picks one of two (or four) labellings. The rule
//! here: the left camera's labelling of each pair is kept, and of the right camera's
//! possible labellings the one is taken whose relative pose (right_from_left, from each
//! camera's pose of the board in that pair) agrees with the relative pose that the most
//! pairs support; a wrong labelling turns that pose by at least 90° about the board's
//! normal, so the choice is never close. A pair with no labelling within
//! [`MAX_PAIR_ANGLE_DEG`] of it (two images not taken together, say) is left out.
//!
//! **A fit that cannot be right is not returned.** Each camera's own RMS on a pair's
//! images (its pose of the board fitted alone, with the same intrinsics) is what the
//! pair can reach; a pair whose stereo RMS exceeds [`RMS_FACTOR`] × that +
//! [`RMS_MARGIN_PX`] is left out (the worst first, then the pair refitted), and when more
//! than half of the pairs are left out the calibration is refused with an error naming
//! them. What was left out or relabelled is in [`StereoCalibration`].
//!
//! RMS follows OpenCV's `stereoCalibrate`: √(Σ over both images of ‖e‖² / (2·corners)).
//! Frames: board points (mm) in the board's Z = 0 plane; camera frames x right, y down,
//! z forward.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector2, Vector3};

use super::calibrate::{
    CalibError, CalibrationOptions, Layout, partial_problem, pose_from, refinement, shown_points,
};
use super::chessboard::Board;
use crate::camera::{Camera, Intrinsics, Pose, project_cam};
use crate::geometry::{exterior_orientation, mean_rotation};
use crate::lsq::{LeastSquares, levenberg_marquardt_normal};
use crate::rig::uncertainty::{CalibrationCovariance, Parameter};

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

    /// A point from its rectified pixels in both images, by disparity as the
    /// dual-stereo paper (004) computes it: with d = u_l − u_r and B = |tx|,
    /// x = B·(u_l − cx)/d, y = B·(v − cy)/d, z = B·f/d in the rectified left frame (v the
    /// mean of both rows), turned back into the left camera's frame (its optical centre
    /// the origin); and the vertical disparity v_l − v_r (px). N-view triangulation
    /// (`geometry::triangulate`) weighs both images' rows and columns by least squares
    /// and gives the same point when the rows agree; by disparity the rows' difference
    /// (calibration error, noise) is dropped and the depth rests on the columns alone.
    /// None at or beyond infinity (d ≤ 0).
    pub fn disparity_point(
        &self,
        left: Vector2<f64>,
        right: Vector2<f64>,
    ) -> Option<(Vector3<f64>, f64)> {
        // tx < 0 when the right camera is to the right: then u_l > u_r in front.
        let d = (left.x - right.x) * -self.tx_mm.signum();
        if !(d > 0.0 && self.tx_mm != 0.0) {
            return None;
        }
        let b = self.tx_mm.abs();
        let v = 0.5 * (left.y + right.y);
        let rectified = Vector3::new(
            b * (left.x - self.c_px.x) / d,
            b * (v - self.c_px.y) / d,
            b * self.f_px / d,
        );
        Some((self.r1.inverse() * rectified, left.y - right.y))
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
    /// RMS per pair used, in the order of `used` (px).
    pub view_rms_px: Vec<f64>,
    /// The covariance of the parameters fitted: `left.P` and `right.P` for refined
    /// intrinsics, and the relative pose as `right.rx` … `right.tz` (its rotation
    /// vector, rad; T, mm).
    pub covariance: CalibrationCovariance,
    /// Indices of the pairs the result comes from (into the given pairs).
    pub used: Vec<usize>,
    /// Each camera's own RMS over the pairs used, its board poses fitted alone with the
    /// same intrinsics (px): what the pair is compared with.
    pub own_rms_px: (f64, f64),
    /// Pairs used whose right corner order was turned to agree with the left one (a
    /// symmetric board).
    pub relabelled: Vec<usize>,
    /// Pairs left out, with the reason.
    pub left_out: Vec<LeftOutPair>,
    /// The rectification.
    pub rectification: Rectification,
    /// With the intrinsics held as given: how the relative pose moves with each of them
    /// (None when they were refined with the pair). Until
    /// [`StereoCalibration::include_intrinsics`] takes their covariance in, the σ and
    /// the covariance above hold for the intrinsics as given, without their error.
    pub pose_sensitivity: Option<PoseSensitivity>,
}

/// d(relative pose)/d(intrinsics) of a stereo fit with the intrinsics held: the
/// relative pose right_from_left (`rx ry rz`, rad; `tx ty tz`, mm) the fit would find
/// were a camera's parameter moved, to first order (the implicit function of the fit's
/// optimum: −(J_pᵀJ_p)⁻¹ J_pᵀ ∂r/∂k).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSensitivity {
    /// The intrinsics, `left.P` and `right.P` (P of [`INTRINSIC_NAMES`]).
    pub parameters: Vec<String>,
    /// 6 × parameters: each column the pose's change per unit of the parameter.
    pub derivative: DMatrix<f64>,
}

/// The intrinsic parameters a [`PoseSensitivity`] covers (skew is never estimated).
pub const INTRINSIC_NAMES: [&str; 9] = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"];

/// The names of the relative pose's parameters in a pair's covariance.
const POSE_NAMES: [&str; 6] = [
    "right.rx", "right.ry", "right.rz", "right.tx", "right.ty", "right.tz",
];

/// σ of T's components (mm), of the baseline |T| (mm) and of the rotation angle (rad)
/// from the relative pose `relative` and its 6 × 6 covariance (rotation vector, T).
fn pose_sigmas(relative: &Pose, covariance: &DMatrix<f64>) -> (Vector3<f64>, f64, f64) {
    let t = relative.translation;
    let t_cov = covariance.view((3, 3), (3, 3)).into_owned();
    let unit = t / t.norm().max(f64::MIN_POSITIVE);
    let baseline_std = (unit.transpose() * &t_cov * unit)[(0, 0)].max(0.0).sqrt();
    let w = relative.rotation.scaled_axis();
    let w_unit = w / w.norm().max(f64::MIN_POSITIVE);
    let w_cov = covariance.view((0, 0), (3, 3)).into_owned();
    let angle_std = (w_unit.transpose() * &w_cov * w_unit)[(0, 0)]
        .max(0.0)
        .sqrt();
    let t_std = Vector3::from_fn(|i, _| t_cov[(i, i)].max(0.0).sqrt());
    (t_std, baseline_std, angle_std)
}

impl StereoCalibration {
    /// Takes each camera's intrinsic covariance (`left`, `right`: as its own
    /// calibration gives it, parameters named `P`) into a fit with the intrinsics
    /// held: the covariance becomes the joint one of both cameras' intrinsics and the
    /// relative pose, [[Σₖ, Σₖ Aᵀ], [A Σₖ, Σₚ + A Σₖ Aᵀ]] with A the pose's
    /// sensitivity, and the σ of T, baseline and angle include the intrinsics' error. A
    /// no-op for a joint fit, whose covariance holds them already.
    pub fn include_intrinsics(
        &mut self,
        left: &CalibrationCovariance,
        right: &CalibrationCovariance,
    ) {
        let Some(sensitivity) = &self.pose_sensitivity else {
            return;
        };
        let intrinsics = CalibrationCovariance::block_diagonal(&[
            &left.prefixed("left"),
            &right.prefixed("right"),
        ]);
        let sigma_k = intrinsics.matrix();
        let nk = intrinsics.parameters.len();
        let a = DMatrix::from_fn(6, nk, |r, c| {
            sensitivity
                .parameters
                .iter()
                .position(|p| *p == intrinsics.parameters[c])
                .map_or(0.0, |j| sensitivity.derivative[(r, j)])
        });
        let pose_names: Vec<String> = POSE_NAMES.iter().map(|n| n.to_string()).collect();
        if self.covariance.parameters != pose_names {
            return;
        }
        let held = self.covariance.matrix();
        let k_a = &sigma_k * a.transpose();
        let pose = held + &a * &k_a;
        let mut full = DMatrix::zeros(nk + 6, nk + 6);
        full.view_mut((0, 0), (nk, nk)).copy_from(&sigma_k);
        full.view_mut((0, nk), (nk, 6)).copy_from(&k_a);
        full.view_mut((nk, 0), (6, nk)).copy_from(&k_a.transpose());
        full.view_mut((nk, nk), (6, 6)).copy_from(&pose);
        let names = [intrinsics.parameters, pose_names].concat();
        self.covariance = CalibrationCovariance::from_matrix(names, &full);
        let relative = Pose {
            rotation: self.rotation,
            translation: self.translation,
        };
        let (t_std, baseline_std, angle_std) = pose_sigmas(&relative, &pose);
        self.translation_std_mm = t_std;
        self.baseline_mm.1 = baseline_std;
        self.angle_rad.1 = angle_std;
    }
}

/// A pair of images that the stereo calibration did not use.
#[derive(Debug, Clone, PartialEq)]
pub struct LeftOutPair {
    /// Index into the given pairs.
    pub pair: usize,
    /// Why, in words (with the pair's name).
    pub reason: String,
}

/// One board pose seen by both cameras: the corners in each image, in the detector's
/// order (px).
#[derive(Debug, Clone, PartialEq)]
pub struct StereoPair {
    /// Name shown in messages (usually the two image files).
    pub name: String,
    /// Left image corners.
    pub left_px: Vec<Vector2<f64>>,
    /// Right image corners.
    pub right_px: Vec<Vector2<f64>>,
    /// The board points both images show (indices into the board's points, in the
    /// order of `left_px` and `right_px`) when the pair shows part of a board whose
    /// points are told apart (ChArUco); None: every point, in the detector's order.
    pub points: Option<Vec<usize>>,
}

impl StereoPair {
    /// A pair of views of every board point.
    pub fn complete(
        name: impl Into<String>,
        left_px: Vec<Vector2<f64>>,
        right_px: Vec<Vector2<f64>>,
    ) -> Self {
        Self {
            name: name.into(),
            left_px,
            right_px,
            points: None,
        }
    }
}

/// Largest angle between a pair's relative rotation and the one most pairs support
/// (degrees). A wrong labelling of a symmetric board is ≥ 90° off; one pair's rotation
/// from its two single-camera poses is within a degree on real boards.
pub const MAX_PAIR_ANGLE_DEG: f64 = 10.0;

/// A pair whose stereo RMS exceeds this multiple of the cameras' own RMS on its images
/// (plus [`RMS_MARGIN_PX`]) cannot belong to the same relative pose.
pub const RMS_FACTOR: f64 = 3.0;

/// See [`RMS_FACTOR`] (px).
pub const RMS_MARGIN_PX: f64 = 0.5;

/// The least-squares problem: [left intrinsics, right intrinsics when joint], then
/// rotation vector and T of right_from_left, then 6 parameters per view (the board →
/// left pose).
struct Problem<'a> {
    layouts: Option<(Layout, Layout)>,
    fixed: (Intrinsics, Intrinsics),
    /// Each view's board points (mm), in the order of its corners.
    board: Vec<Vec<Vector3<f64>>>,
    /// Where each view's residuals start (4 per point: left x, y, then right).
    offsets: Vec<usize>,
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
        let n = self.board[v].len();
        for (side, (pose, obs, kk)) in [(left, &self.left[v], &k.0), (&right, &self.right[v], &k.1)]
            .into_iter()
            .enumerate()
        {
            for (i, (b, o)) in self.board[v].iter().zip(obs.iter()).enumerate() {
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
        self.residuals_with(&self.intrinsics(x), x, r)
    }

    /// [`Self::all_residuals`] with the intrinsics `k` in place of those of `x`.
    fn residuals_with(&self, k: &(Intrinsics, Intrinsics), x: &[f64], r: &mut [f64]) -> bool {
        let ni = self.intrinsic_count();
        let relative = pose_from(&x[ni..ni + 6]);
        (0..self.left.len()).all(|v| {
            let left = pose_from(&x[ni + 6 + 6 * v..ni + 12 + 6 * v]);
            let rows = self.offsets[v]..self.offsets[v + 1];
            self.view_residuals(k, &relative, &left, v, &mut r[rows])
        })
    }
}

impl Problem<'_> {
    /// With the intrinsics held (`fixed`): d(relative pose)/d(each intrinsic of
    /// [`INTRINSIC_NAMES`] of each camera) at the fit's optimum `x`, whose Jacobian
    /// over the poses is `jacobian`; None when JᵀJ is singular.
    fn pose_sensitivity(&self, x: &[f64], jacobian: &DMatrix<f64>) -> Option<PoseSensitivity> {
        let m = jacobian.nrows();
        let mut parameters = Vec::new();
        let mut d_residuals = DMatrix::zeros(m, 2 * INTRINSIC_NAMES.len());
        let (mut plus, mut minus) = (vec![0.0; m], vec![0.0; m]);
        for side in ["left", "right"] {
            for name in INTRINSIC_NAMES {
                let c = parameters.len();
                let parameter = Parameter::parse(name)?;
                let k = if side == "left" {
                    self.fixed.0
                } else {
                    self.fixed.1
                };
                let h = if matches!(parameter, Parameter::Dist(_)) {
                    1e-6
                } else {
                    1e-4 * k.fx
                };
                let moved = |delta: f64| {
                    let camera = Camera {
                        intrinsics: k,
                        pose: Pose::identity(),
                    };
                    let moved = parameter.moved(&camera, delta).intrinsics;
                    if side == "left" {
                        (moved, self.fixed.1)
                    } else {
                        (self.fixed.0, moved)
                    }
                };
                if !self.residuals_with(&moved(h), x, &mut plus)
                    || !self.residuals_with(&moved(-h), x, &mut minus)
                {
                    return None;
                }
                for i in 0..m {
                    d_residuals[(i, c)] = (plus[i] - minus[i]) / (2.0 * h);
                }
                parameters.push(format!("{side}.{name}"));
            }
        }
        let normal = (jacobian.transpose() * jacobian).try_inverse()?;
        let derivative = -(normal * jacobian.transpose() * d_residuals);
        Some(PoseSensitivity {
            parameters,
            derivative: derivative.rows(0, 6).into_owned(),
        })
    }
}

impl LeastSquares for Problem<'_> {
    fn residual_count(&self) -> usize {
        self.offsets[self.left.len()]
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
        for v in 0..self.left.len() {
            let (start, per) = (self.offsets[v], self.offsets[v + 1] - self.offsets[v]);
            let (mut vp, mut vm) = (vec![0.0; per], vec![0.0; per]);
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
                    jac[(start + i, base + q)] = (vp[i] - vm[i]) / (2.0 * h);
                }
            }
        }
        true
    }
}

/// A camera's board pose from its corners (the exterior orientation with fixed
/// intrinsics) and its RMS (px).
fn board_pose(
    board: &[Vector3<f64>],
    px: &[Vector2<f64>],
    k: &Intrinsics,
    name: &str,
) -> Result<(Pose, f64), CalibError> {
    let eo = exterior_orientation(k, board, px).map_err(|e| CalibError::Stereo {
        what: format!("{name}: {e}"),
    })?;
    Ok((eo.pose, eo.rms_px))
}

/// Angle between two rotations (rad).
fn rotation_distance(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    (a * b.inverse()).angle()
}

/// One pair seen through each labelling of the right camera: its relative poses.
struct PairPoses {
    left: Pose,
    left_rms: f64,
    /// Per right labelling: right_from_left and the right camera's own RMS.
    relative: Vec<(Pose, f64)>,
}

/// For each pair, the right labelling whose relative rotation is nearest the one most
/// pairs support, with its distance (rad).
fn consistent_labellings(poses: &[PairPoses]) -> Vec<(usize, f64)> {
    let tolerance = MAX_PAIR_ANGLE_DEG.to_radians();
    let nearest = |w: &PairPoses, target: &Rotation3<f64>| {
        w.relative
            .iter()
            .enumerate()
            .map(|(g, (rel, _))| (g, rotation_distance(&rel.rotation, target)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, f64::INFINITY))
    };
    // Every (pair, labelling) is a candidate for the common rotation: the most pairs
    // within the tolerance win, then the detector's own labelling, then the closest.
    let mut best: Option<((usize, bool, f64), Rotation3<f64>)> = None;
    for p in poses {
        for (g, (rel, _)) in p.relative.iter().enumerate() {
            let (mut support, mut spread) = (0, 0.0);
            for w in poses {
                let (_, d) = nearest(w, &rel.rotation);
                if d <= tolerance {
                    support += 1;
                    spread += d;
                }
            }
            let key = (support, g == 0, -spread);
            let better = best.as_ref().is_none_or(|(k, _)| {
                (key.0, key.1)
                    .cmp(&(k.0, k.1))
                    .then(key.2.total_cmp(&k.2))
                    .is_gt()
            });
            if better {
                best = Some((key, rel.rotation));
            }
        }
    }
    let Some((_, common)) = best else {
        return Vec::new();
    };
    poses.iter().map(|w| nearest(w, &common)).collect()
}

/// Why a pair cannot be used with a board of these points, None when it can: a
/// complete pair's corners differ in number from the board's, a partial pair's points
/// and corners in number, or its points are not a usable part of the board.
fn pair_problem(pair: &StereoPair, board_mm: &[Vector2<f64>]) -> Option<CalibError> {
    for (side, px) in [("left", &pair.left_px), ("right", &pair.right_px)] {
        let view = format!("{} ({side})", pair.name);
        match &pair.points {
            None if px.len() != board_mm.len() => {
                return Some(CalibError::CornerCount {
                    view,
                    found: px.len(),
                    expected: board_mm.len(),
                });
            }
            Some(ids) => {
                let what = if ids.len() != px.len() {
                    Some(format!("{} points for {} pixels", ids.len(), px.len()))
                } else {
                    partial_problem(ids, board_mm)
                };
                if let Some(what) = what {
                    return Some(CalibError::BadView { view, what });
                }
            }
            None => {}
        }
    }
    None
}

/// Calibrates the pair from board poses seen by both cameras, starting from each
/// camera's intrinsics; pairs whose corner order or relative pose disagrees with the
/// rest are relabelled or left out (see the module doc).
pub fn calibrate_stereo(
    board: &Board,
    pairs: &[StereoPair],
    intrinsics: (Intrinsics, Intrinsics),
    image_size: (u32, u32),
    options: &StereoOptions,
) -> Result<StereoCalibration, CalibError> {
    if pairs.len() < 2 {
        return Err(CalibError::TooFewViews {
            needed: 2,
            found: pairs.len(),
        });
    }
    let board_mm = board.points_mm();
    for pair in pairs {
        if let Some(e) = pair_problem(pair, &board_mm) {
            return Err(e);
        }
    }
    // Each pair's board points (mm, Z = 0) in the order of its corners.
    let shown: Vec<Vec<Vector3<f64>>> = pairs
        .iter()
        .map(|pair| {
            shown_points(pair.points.as_deref(), &board_mm)
                .iter()
                .map(|p| Vector3::new(p.x, p.y, 0.0))
                .collect()
        })
        .collect();
    let all_labellings = board.labellings();
    let identity = [(0..board_mm.len()).collect::<Vec<usize>>()];
    // A partial pair's points are named by the board itself: one labelling.
    let labellings_of = |pair: &StereoPair| -> &[Vec<usize>] {
        if pair.points.is_some() {
            &identity
        } else {
            &all_labellings
        }
    };
    let mut poses = Vec::with_capacity(pairs.len());
    for (pair, board3) in pairs.iter().zip(&shown) {
        let (left, left_rms) = board_pose(board3, &pair.left_px, &intrinsics.0, &pair.name)?;
        let mut relative = Vec::new();
        for order in labellings_of(pair) {
            let px: Vec<Vector2<f64>> = order
                .iter()
                .take(pair.right_px.len())
                .map(|&k| pair.right_px[k])
                .collect();
            let (right, rms) = board_pose(board3, &px, &intrinsics.1, &pair.name)?;
            let rotation = right.rotation * left.rotation.inverse();
            let rel = Pose {
                rotation,
                translation: right.translation - rotation * left.translation,
            };
            relative.push((rel, rms));
        }
        poses.push(PairPoses {
            left,
            left_rms,
            relative,
        });
    }
    let chosen = consistent_labellings(&poses);
    let mut left_out = Vec::new();
    let mut used = Vec::new();
    for (i, &(_, distance)) in chosen.iter().enumerate() {
        if distance <= MAX_PAIR_ANGLE_DEG.to_radians() {
            used.push(i);
        } else {
            left_out.push(LeftOutPair {
                pair: i,
                reason: format!(
                    "{}: its relative rotation is {:.1}° from the other pairs' (more than {MAX_PAIR_ANGLE_DEG}°) \
                     whichever corner order is taken: not taken together, or a wrong board",
                    pairs[i].name,
                    distance.to_degrees()
                ),
            });
        }
    }
    let right_px = |i: usize| -> Vec<Vector2<f64>> {
        labellings_of(&pairs[i])[chosen[i].0]
            .iter()
            .take(pairs[i].right_px.len())
            .map(|&k| pairs[i].right_px[k])
            .collect()
    };
    loop {
        let refuse = |left_out: &[LeftOutPair]| CalibError::PairsDisagree {
            used: used.len(),
            reasons: left_out.iter().map(|l| l.reason.clone()).collect(),
        };
        if used.len() < 2 || 2 * left_out.len() > pairs.len() {
            return Err(refuse(&left_out));
        }
        let left: Vec<Vec<Vector2<f64>>> = used.iter().map(|&i| pairs[i].left_px.clone()).collect();
        let right: Vec<Vec<Vector2<f64>>> = used.iter().map(|&i| right_px(i)).collect();
        let start: Vec<(Pose, Pose)> = used
            .iter()
            .map(|&i| (poses[i].left, poses[i].relative[chosen[i].0].0))
            .collect();
        let board3: Vec<Vec<Vector3<f64>>> = used.iter().map(|&i| shown[i].clone()).collect();
        let mut result = fit(
            &board3, &left, &right, &start, intrinsics, image_size, options,
        )?;
        // Each camera's own RMS on these images: what the pair can reach.
        let own: Vec<(f64, f64)> = used
            .iter()
            .map(|&i| (poses[i].left_rms, poses[i].relative[chosen[i].0].1))
            .collect();
        let worst = result
            .view_rms_px
            .iter()
            .zip(&own)
            .enumerate()
            .map(|(k, (rms, (l, r)))| {
                let own_pair = ((l * l + r * r) / 2.0).sqrt();
                (
                    k,
                    *rms,
                    own_pair,
                    rms - (RMS_FACTOR * own_pair + RMS_MARGIN_PX),
                )
            })
            .max_by(|a, b| a.3.total_cmp(&b.3));
        if let Some((k, rms, own_pair, excess)) = worst
            && excess > 0.0
        {
            let i = used.remove(k);
            left_out.push(LeftOutPair {
                pair: i,
                reason: format!(
                    "{}: RMS {rms:.3} px in the pair, {own_pair:.3} px for each camera alone \
                     (more than {RMS_FACTOR}× + {RMS_MARGIN_PX} px): it does not fit the others' relative pose",
                    pairs[i].name
                ),
            });
            continue;
        }
        let rms_of = |values: Vec<f64>| {
            (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
        };
        result.own_rms_px = (
            rms_of(own.iter().map(|o| o.0).collect()),
            rms_of(own.iter().map(|o| o.1).collect()),
        );
        result.relabelled = used.iter().copied().filter(|&i| chosen[i].0 != 0).collect();
        result.used = used;
        left_out.sort_by_key(|l| l.pair);
        result.left_out = left_out;
        return Ok(result);
    }
}

/// The least-squares fit of the pair over the given (already consistent) corners,
/// from each view's left pose and relative pose.
fn fit(
    board: &[Vec<Vector3<f64>>],
    left: &[Vec<Vector2<f64>>],
    right: &[Vec<Vector2<f64>>],
    start: &[(Pose, Pose)],
    intrinsics: (Intrinsics, Intrinsics),
    image_size: (u32, u32),
    options: &StereoOptions,
) -> Result<StereoCalibration, CalibError> {
    let left_poses: Vec<Pose> = start.iter().map(|s| s.0).collect();
    let rotations: Vec<Rotation3<f64>> = start.iter().map(|s| s.1.rotation).collect();
    let translations: Vec<Vector3<f64>> = start.iter().map(|s| s.1.translation).collect();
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
    let offsets: Vec<usize> = std::iter::once(0)
        .chain(board.iter().scan(0, |end, b| {
            *end += 4 * b.len();
            Some(*end)
        }))
        .collect();
    let problem = Problem {
        layouts,
        fixed: intrinsics,
        board: board.to_vec(),
        offsets,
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
    let (t_std, baseline_std, angle_std) =
        pose_sigmas(&relative, &covariance.view((ni, ni), (6, 6)).into_owned());
    let pose_sensitivity = problem
        .layouts
        .is_none()
        .then(|| problem.pose_sensitivity(x, &report.jacobian))
        .flatten();
    let covariance = named_covariance(problem.layouts.as_ref(), &covariance, ni);
    let view_rms_px: Vec<f64> = (0..left.len())
        .map(|v| {
            let e = &report.residuals.as_slice()[problem.offsets[v]..problem.offsets[v + 1]];
            (e.iter().map(|r| r * r).sum::<f64>() / (e.len() / 2) as f64).sqrt()
        })
        .collect();
    let rms_px = (report.residuals.norm_squared() / (report.residuals.len() / 2) as f64).sqrt();
    let rectification = rectify(&kl, &kr, &relative, image_size);
    Ok(StereoCalibration {
        left: kl,
        right: kr,
        rotation: relative.rotation,
        translation: t,
        translation_std_mm: t_std,
        baseline_mm: (t.norm(), baseline_std),
        angle_rad: (relative.rotation.angle(), angle_std),
        rms_px,
        view_rms_px,
        covariance,
        used: (0..left.len()).collect(),
        own_rms_px: (0.0, 0.0),
        relabelled: Vec::new(),
        left_out: Vec::new(),
        rectification,
        pose_sensitivity,
    })
}

/// The covariance of the pair's parameters by name from that of the fit's first
/// `ni + 6` (the intrinsics of `layouts` when refined, then the relative pose): `left.P`,
/// `right.P`, and the relative pose as the right camera's `right.rx` … `right.tz`.
fn named_covariance(
    layouts: Option<&(Layout, Layout)>,
    covariance: &DMatrix<f64>,
    ni: usize,
) -> CalibrationCovariance {
    let mut names: Vec<String> = Vec::new();
    let mut blocks: Vec<DMatrix<f64>> = Vec::new();
    if let Some((l, r)) = layouts {
        for (side, layout) in [("left", l), ("right", r)] {
            let (n, j) = layout.named_jacobian();
            names.extend(n.iter().map(|n| format!("{side}.{n}")));
            blocks.push(j);
        }
    }
    names.extend(POSE_NAMES.map(String::from));
    blocks.push(DMatrix::identity(6, 6));
    let rows: usize = blocks.iter().map(|b| b.nrows()).sum();
    let mut j = DMatrix::zeros(rows, ni + 6);
    let (mut r, mut c) = (0, 0);
    for b in &blocks {
        j.view_mut((r, c), b.shape()).copy_from(b);
        (r, c) = (r + b.nrows(), c + b.ncols());
    }
    let packed = covariance.view((0, 0), (ni + 6, ni + 6));
    CalibrationCovariance::from_matrix(names, &(&j * packed * j.transpose()))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disparity_gives_the_point_in_the_left_cameras_frame() {
        let k = Intrinsics {
            fx: 1200.0,
            fy: 1190.0,
            cx: 640.0,
            cy: 360.0,
            skew: 0.0,
            dist: [0.0; 5],
        };
        // The right camera 120 mm to the right, turned in by 2° and tilted by 0.5°.
        let rotation = Rotation3::from_euler_angles(0.5f64.to_radians(), -2f64.to_radians(), 0.0);
        let relative = Pose {
            rotation,
            translation: -(rotation * Vector3::new(120.0, 0.0, 0.0)),
        };
        let r = rectify(&k, &k, &relative, (1280, 720));
        for p in [
            Vector3::new(50.0, -30.0, 1500.0),
            Vector3::new(-200.0, 90.0, 800.0),
        ] {
            let q = relative.transform(&p);
            let left = r.left_px(Vector2::new(p.x / p.z, p.y / p.z)).unwrap();
            let right = r.right_px(Vector2::new(q.x / q.z, q.y / q.z)).unwrap();
            let (found, vertical) = r.disparity_point(left, right).unwrap();
            assert!((found - p).norm() < 1e-6, "{found} vs {p}");
            assert!(vertical.abs() < 1e-9, "vertical disparity {vertical} px");
        }
        assert!(
            r.disparity_point(Vector2::new(100.0, 50.0), Vector2::new(100.0, 50.0))
                .is_none()
        );
    }
}
