//! Single-camera calibration: Zhang's initialisation, then Levenberg–Marquardt over the
//! intrinsics, the distortion and every view's pose, minimising the reprojection error
//! of the board corners; the standard deviation of every parameter from the
//! covariance σ̂²(JᵀJ)⁻¹; warnings for poorly observed or strongly correlated
//! parameters and for views whose error stands out.
//!
//! RMS figures follow OpenCV's `calibrateCamera`: √(Σ‖e‖² / corners).
//! Frames: board points (mm) in the board's Z = 0 plane; poses map board to camera;
//! pixels in the convention of [`crate::imgproc`].

use nalgebra::{DMatrix, DVector, Rotation3, Vector2, Vector3};

use super::residual_pattern::ResidualPattern;
use super::zhang::{InitError, initial_intrinsics, pose_from_homography, view_homographies};
use crate::camera::{Intrinsics, Pose, project_cam};
use crate::lsq::{LeastSquares, LmOptions, levenberg_marquardt_normal};
use crate::rig::uncertainty::CalibrationCovariance;

/// Which distortion coefficients are estimated (OpenCV's order; the others are 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DistortionModel {
    /// k1, k2.
    K2,
    /// k1, k2, p1, p2.
    K2P2,
    /// k1, k2, p1, p2, k3 (OpenCV's default).
    #[default]
    K3P2,
}

impl DistortionModel {
    /// Indices into `[k1, k2, p1, p2, k3]` that are estimated.
    pub fn coefficients(self) -> &'static [usize] {
        match self {
            Self::K2 => &[0, 1],
            Self::K2P2 => &[0, 1, 2, 3],
            Self::K3P2 => &[0, 1, 2, 3, 4],
        }
    }

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::K2 => "k1k2",
            Self::K2P2 => "k1k2p1p2",
            Self::K3P2 => "k1k2p1p2k3",
        }
    }
}

impl std::str::FromStr for DistortionModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::K2, Self::K2P2, Self::K3P2]
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("{s:?}: the models are k1k2, k1k2p1p2, k1k2p1p2k3"))
    }
}

/// Settings of the calibration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CalibrationOptions {
    /// Estimated distortion coefficients.
    pub model: DistortionModel,
    /// Keep fy / fx at its initial value (1).
    pub fix_aspect: bool,
    /// Keep the principal point at the image centre.
    pub fix_principal_point: bool,
}

/// One view of the board: the detected corners and the board points they image.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardView {
    /// Name shown in reports (usually the image file).
    pub name: String,
    /// Corner pixels, in the order of the board points (of `points` when given).
    pub image_px: Vec<Vector2<f64>>,
    /// The board points `image_px` shows (indices into the board's points) when the
    /// view shows part of the board (a ChArUco board); None: every point, in order.
    pub points: Option<Vec<usize>>,
}

impl BoardView {
    /// A view of every board point, in order.
    pub fn complete(name: impl Into<String>, image_px: Vec<Vector2<f64>>) -> Self {
        Self {
            name: name.into(),
            image_px,
            points: None,
        }
    }

    /// The board points (mm) this view shows, in the order of `image_px`.
    pub fn shown(&self, board_mm: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
        shown_points(self.points.as_deref(), board_mm)
    }

    /// Why the view cannot be used with a board of these points, None when it can:
    /// its points and pixels differ in number, or its points are not a usable part of
    /// the board ([`partial_problem`]).
    fn problem(&self, board_mm: &[Vector2<f64>]) -> Option<CalibError> {
        let board_len = board_mm.len();
        let bad = |what: String| {
            Some(CalibError::BadView {
                view: self.name.clone(),
                what,
            })
        };
        let Some(ids) = &self.points else {
            return (self.image_px.len() != board_len).then(|| CalibError::CornerCount {
                view: self.name.clone(),
                found: self.image_px.len(),
                expected: board_len,
            });
        };
        if ids.len() != self.image_px.len() {
            return bad(format!(
                "{} points for {} pixels",
                ids.len(),
                self.image_px.len()
            ));
        }
        partial_problem(ids, board_mm).and_then(bad)
    }
}

/// The board points (mm) a view shows: those `points` names (indices into
/// `board_mm`), or every one, in order, when None.
pub fn shown_points(points: Option<&[usize]>, board_mm: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    match points {
        Some(ids) => ids.iter().map(|&k| board_mm[k]).collect(),
        None => board_mm.to_vec(),
    }
}

/// Why these board points (indices into `board_mm`) are not a usable part of the board,
/// None when they are: a point not on the board or given twice, fewer than
/// [`MIN_PARTIAL_POINTS`], or all on one line (no homography).
pub fn partial_problem(ids: &[usize], board_mm: &[Vector2<f64>]) -> Option<String> {
    let board_len = board_mm.len();
    if let Some(k) = ids.iter().find(|&&k| k >= board_len) {
        return Some(format!("point {k} of a board of {board_len}"));
    }
    let mut sorted = ids.to_vec();
    sorted.sort_unstable();
    if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
        return Some(format!("point {} given twice", w[0]));
    }
    if ids.len() < MIN_PARTIAL_POINTS {
        return Some(format!(
            "{} points: a partial view needs at least {MIN_PARTIAL_POINTS}",
            ids.len()
        ));
    }
    // The points' spread across their main direction, against along it.
    let mean = ids.iter().map(|&k| board_mm[k]).sum::<Vector2<f64>>() / ids.len() as f64;
    let scatter = ids.iter().fold(nalgebra::Matrix2::zeros(), |m, &k| {
        let d = board_mm[k] - mean;
        m + d * d.transpose()
    });
    let e = scatter.symmetric_eigenvalues();
    if e.min() <= 1e-9 * e.max() {
        return Some(format!("its {} points lie on one line", ids.len()));
    }
    None
}

/// Fewest points a partial view must show: enough for its homography with room to
/// spare, not all in one row.
pub const MIN_PARTIAL_POINTS: usize = 6;

/// The perspective correction of a calibration's dot centres (`calib::dot_centres`).
#[derive(Debug, Clone, PartialEq)]
pub struct DotCorrection {
    /// The dots' radius from their areas (mm).
    pub radius_mm: f64,
    /// Per view, what was added to each measured centre (px), in the view's order.
    pub shifts_px: Vec<Vec<Vector2<f64>>>,
}

impl DotCorrection {
    /// The largest shift (px).
    pub fn largest_px(&self) -> f64 {
        self.shifts_px
            .iter()
            .flatten()
            .map(|s| s.norm())
            .fold(0.0, f64::max)
    }
}

/// What cannot be calibrated.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// Too few views.
    #[error("{found} usable views: a calibration needs at least {needed}")]
    TooFewViews {
        /// Views needed.
        needed: usize,
        /// Views given.
        found: usize,
    },
    /// A view does not match the board.
    #[error("view {view}: {found} corners, the board has {expected}")]
    CornerCount {
        /// The view.
        view: String,
        /// Corners in the view.
        found: usize,
        /// Corners of the board.
        expected: usize,
    },
    /// A partial view's points do not fit the board.
    #[error("view {view}: {what}")]
    BadView {
        /// The view.
        view: String,
        /// What is wrong.
        what: String,
    },
    /// The result cannot be a camera (a principal point off the image).
    #[error("{0}")]
    NotACamera(String),
    /// The initialisation failed.
    #[error(transparent)]
    Init(#[from] InitError),
    /// The refinement failed.
    #[error("refinement: {0}")]
    Refine(#[from] crate::lsq::LsqError),
    /// The stereo pairs do not agree on one relative pose.
    #[error(
        "stereo: the image pairs do not agree on one relative pose (only {used} agree): {}",
        reasons.join("; ")
    )]
    PairsDisagree {
        /// Pairs that agree.
        used: usize,
        /// What was wrong with each pair left out.
        reasons: Vec<String>,
    },
    /// The pair cannot be calibrated.
    #[error("stereo: {what}")]
    Stereo {
        /// Why.
        what: String,
    },
}

/// Standard deviations of the intrinsics (px; distortion dimensionless); 0 for a fixed
/// parameter.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IntrinsicsStd {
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

/// The result of a calibration.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// Image size (px).
    pub width: u32,
    /// Image size (px).
    pub height: u32,
    /// The intrinsics and distortion.
    pub intrinsics: Intrinsics,
    /// Their standard deviations.
    pub std: IntrinsicsStd,
    /// Each view's board → camera pose.
    pub poses: Vec<Pose>,
    /// RMS reprojection error over every corner (px).
    pub rms_px: f64,
    /// RMS per view (px).
    pub view_rms_px: Vec<f64>,
    /// Reprojected minus detected corner, per view (px).
    pub residuals: Vec<Vec<Vector2<f64>>>,
    /// Poorly observed or correlated parameters, in words.
    pub warnings: Vec<String>,
    /// Views whose RMS stands out (more than 3 robust σ above the median, and above
    /// 1.5× the median); the user may drop them.
    pub outlier_views: Vec<usize>,
    /// Correlation matrix of the estimated intrinsics, in the order of `parameter_names`.
    pub correlation: DMatrix<f64>,
    /// Names of the estimated intrinsic parameters.
    pub parameter_names: Vec<&'static str>,
    /// The covariance of the intrinsics estimated, named as
    /// [`crate::rig::uncertainty::PARAMETER_NAMES`] (fy with fx when the aspect is
    /// fixed).
    pub covariance: CalibrationCovariance,
    /// The perspective correction of the dots' centres this calibration used (a dot
    /// target's, `calib::dot_centres`); None: the points as detected.
    pub dot_correction: Option<DotCorrection>,
    /// The residuals split into what every view shares point by point and the scatter
    /// about it; None when no board point is in enough views.
    pub residual_pattern: Option<ResidualPattern>,
}

/// How the intrinsics are laid out in a parameter vector.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    options: CalibrationOptions,
    /// Intrinsics held fixed where not estimated.
    base: Intrinsics,
    /// fy / fx when the aspect is fixed.
    aspect: f64,
}

impl Layout {
    /// The layout of `options` around `base` (which holds the fixed values; the
    /// aspect fy / fx is kept from it when fixed).
    pub(crate) fn new(options: CalibrationOptions, base: Intrinsics) -> Self {
        Self {
            options,
            base,
            aspect: base.fy / base.fx,
        }
    }

    fn names(&self) -> Vec<&'static str> {
        let mut n = vec!["fx"];
        if !self.options.fix_aspect {
            n.push("fy");
        }
        if !self.options.fix_principal_point {
            n.extend(["cx", "cy"]);
        }
        const DIST: [&str; 5] = ["k1", "k2", "p1", "p2", "k3"];
        n.extend(self.options.model.coefficients().iter().map(|&i| DIST[i]));
        n
    }

    /// The names of the intrinsics estimated (`fx`, `fy`, `cx`, … as
    /// [`crate::rig::uncertainty::PARAMETER_NAMES`]; fy also when it follows fx) and
    /// the Jacobian of their values by the packed parameters: exact, the unpacking is
    /// linear.
    pub(crate) fn named_jacobian(&self) -> (Vec<String>, DMatrix<f64>) {
        const NAMES: [&str; 9] = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"];
        let values = |x: &[f64]| {
            let k = self.unpack(x);
            let d = k.dist;
            [k.fx, k.fy, k.cx, k.cy, d[0], d[1], d[2], d[3], d[4]]
        };
        let x = self.pack(&self.base);
        let base = values(&x);
        let mut j = DMatrix::zeros(NAMES.len(), x.len());
        for c in 0..x.len() {
            let mut moved = x.clone();
            moved[c] += 1.0;
            for (r, v) in values(&moved).iter().enumerate() {
                j[(r, c)] = v - base[r];
            }
        }
        let rows: Vec<usize> = (0..NAMES.len())
            .filter(|&r| j.row(r).iter().any(|v| *v != 0.0))
            .collect();
        (
            rows.iter().map(|&r| NAMES[r].to_string()).collect(),
            j.select_rows(&rows),
        )
    }

    /// The covariance of the intrinsics by name from the covariance `packed` of the
    /// packed parameters: J·C·Jᵀ ([`Self::named_jacobian`]).
    pub(crate) fn named_covariance(&self, packed: &DMatrix<f64>) -> CalibrationCovariance {
        let (names, j) = self.named_jacobian();
        CalibrationCovariance::from_matrix(names, &(&j * packed * j.transpose()))
    }

    pub(crate) fn count(&self) -> usize {
        self.names().len()
    }

    pub(crate) fn pack(&self, k: &Intrinsics) -> Vec<f64> {
        let mut x = vec![k.fx];
        if !self.options.fix_aspect {
            x.push(k.fy);
        }
        if !self.options.fix_principal_point {
            x.extend([k.cx, k.cy]);
        }
        x.extend(self.options.model.coefficients().iter().map(|&i| k.dist[i]));
        x
    }

    pub(crate) fn unpack(&self, x: &[f64]) -> Intrinsics {
        let mut k = self.base;
        let mut it = x.iter().copied();
        k.fx = it.next().unwrap_or(k.fx);
        k.fy = if self.options.fix_aspect {
            k.fx * self.aspect
        } else {
            it.next().unwrap_or(k.fy)
        };
        if !self.options.fix_principal_point {
            k.cx = it.next().unwrap_or(k.cx);
            k.cy = it.next().unwrap_or(k.cy);
        }
        k.dist = [0.0; 5];
        for &i in self.options.model.coefficients() {
            k.dist[i] = it.next().unwrap_or(0.0);
        }
        k
    }
}

/// The least-squares problem: intrinsics, then 6 pose parameters per view (rotation
/// vector, translation in mm).
struct Problem<'a> {
    layout: Layout,
    /// Each view's board points (mm), in the order of its pixels.
    board: Vec<Vec<Vector3<f64>>>,
    views: &'a [BoardView],
    /// Where each view's residuals start; the last entry, their count.
    offsets: Vec<usize>,
}

/// A pose from 6 parameters: rotation vector (rad), translation (mm).
pub(crate) fn pose_from(x: &[f64]) -> Pose {
    Pose {
        rotation: Rotation3::from_scaled_axis(Vector3::new(x[0], x[1], x[2])),
        translation: Vector3::new(x[3], x[4], x[5]),
    }
}

impl Problem<'_> {
    /// Residuals of view `v` (2 per corner) into `out`; false when a point falls
    /// behind the camera.
    fn view_residuals(&self, k: &Intrinsics, pose: &Pose, v: usize, out: &mut [f64]) -> bool {
        for (i, (b, obs)) in self.board[v]
            .iter()
            .zip(&self.views[v].image_px)
            .enumerate()
        {
            let Ok(p) = project_cam(k, &pose.transform(b)) else {
                return false;
            };
            out[2 * i] = p.x - obs.x;
            out[2 * i + 1] = p.y - obs.y;
        }
        true
    }
}

impl LeastSquares for Problem<'_> {
    fn residual_count(&self) -> usize {
        self.offsets[self.views.len()]
    }

    fn evaluate(
        &self,
        x: &DVector<f64>,
        r: &mut DVector<f64>,
        jac: Option<&mut DMatrix<f64>>,
    ) -> bool {
        let ni = self.layout.count();
        let k = self.layout.unpack(&x.as_slice()[..ni]);
        let poses: Vec<Pose> = (0..self.views.len())
            .map(|v| pose_from(&x.as_slice()[ni + 6 * v..ni + 6 * v + 6]))
            .collect();
        let rows = |v: usize| self.offsets[v]..self.offsets[v + 1];
        for (v, pose) in poses.iter().enumerate() {
            if !self.view_residuals(&k, pose, v, &mut r.as_mut_slice()[rows(v)]) {
                return false;
            }
        }
        let Some(jac) = jac else {
            return true;
        };
        // Central differences: the intrinsics touch every view, a pose only its own.
        jac.fill(0.0);
        let widest = (0..self.views.len())
            .map(|v| rows(v).len())
            .max()
            .unwrap_or(0);
        let (mut plus_all, mut minus_all) = (vec![0.0; widest], vec![0.0; widest]);
        let step = |value: f64| 1e-6 * value.abs().max(1e-2);
        for p in 0..ni {
            let h = step(x[p]);
            let mut xp = x.as_slice()[..ni].to_vec();
            let mut xm = xp.clone();
            xp[p] += h;
            xm[p] -= h;
            let (kp, km) = (self.layout.unpack(&xp), self.layout.unpack(&xm));
            for v in 0..self.views.len() {
                let n = rows(v).len();
                let (plus, minus) = (&mut plus_all[..n], &mut minus_all[..n]);
                if !self.view_residuals(&kp, &poses[v], v, plus)
                    || !self.view_residuals(&km, &poses[v], v, minus)
                {
                    return false;
                }
                for i in 0..n {
                    jac[(self.offsets[v] + i, p)] = (plus[i] - minus[i]) / (2.0 * h);
                }
            }
        }
        for v in 0..self.views.len() {
            let base = ni + 6 * v;
            let n = rows(v).len();
            let (plus, minus) = (&mut plus_all[..n], &mut minus_all[..n]);
            for q in 0..6 {
                let h = if q < 3 { 1e-7 } else { step(x[base + q]) };
                let mut xp: Vec<f64> = x.as_slice()[base..base + 6].to_vec();
                let mut xm = xp.clone();
                xp[q] += h;
                xm[q] -= h;
                if !self.view_residuals(&k, &pose_from(&xp), v, plus)
                    || !self.view_residuals(&k, &pose_from(&xm), v, minus)
                {
                    return false;
                }
                for i in 0..n {
                    jac[(self.offsets[v] + i, base + q)] = (plus[i] - minus[i]) / (2.0 * h);
                }
            }
        }
        true
    }
}

/// Stopping rules of the calibrations' refinements: corners are known to ~0.01 px,
/// and a relative cost change of 1e-10 is far below anything that moves a parameter
/// by a fraction of its σ.
pub(crate) fn refinement() -> LmOptions {
    LmOptions {
        ftol: 1e-10,
        xtol: 1e-10,
        gtol: 1e-10,
        max_iterations: 200,
        geodesic_acceleration: false,
        ..LmOptions::default()
    }
}

/// The board's corner positions (mm) for `cols × rows` inner corners of `square_mm`,
/// row-major, in the board's Z = 0 plane.
pub fn board_points(cols: usize, rows: usize, square_mm: f64) -> Vec<Vector2<f64>> {
    (0..rows)
        .flat_map(|r| {
            (0..cols).map(move |c| Vector2::new(c as f64 * square_mm, r as f64 * square_mm))
        })
        .collect()
}

/// Calibrates one camera from views of a planar board whose corners are `board_mm`.
pub fn calibrate(
    board_mm: &[Vector2<f64>],
    views: &[BoardView],
    (width, height): (u32, u32),
    options: &CalibrationOptions,
) -> Result<Calibration, CalibError> {
    const MIN_VIEWS: usize = 3;
    if views.len() < MIN_VIEWS {
        return Err(CalibError::TooFewViews {
            needed: MIN_VIEWS,
            found: views.len(),
        });
    }
    if let Some(e) = views.iter().find_map(|v| v.problem(board_mm)) {
        return Err(e);
    }
    let shown: Vec<Vec<Vector2<f64>>> = views.iter().map(|v| v.shown(board_mm)).collect();
    let homographies = view_homographies(
        &shown
            .iter()
            .zip(views)
            .map(|(b, v)| (b.as_slice(), v.image_px.as_slice()))
            .collect::<Vec<_>>(),
    )?;
    // OpenCV's convention: the image centre is ((w − 1)/2, (h − 1)/2) in pixel-centre
    // coordinates.
    let centre = Vector2::new((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let mut k0 = initial_intrinsics(&homographies, centre, options.fix_principal_point)?;
    if options.fix_aspect {
        let f = 0.5 * (k0.fx + k0.fy);
        (k0.fx, k0.fy) = (f, f);
    }
    let layout = Layout::new(*options, k0);
    let ni = layout.count();
    let mut x0 = layout.pack(&k0);
    for h in &homographies {
        let pose = pose_from_homography(h, &k0);
        x0.extend(pose.rotation.scaled_axis().iter());
        x0.extend(pose.translation.iter());
    }
    let offsets: Vec<usize> = std::iter::once(0)
        .chain(views.iter().scan(0, |end, v| {
            *end += 2 * v.image_px.len();
            Some(*end)
        }))
        .collect();
    let problem = Problem {
        layout: layout.clone(),
        board: shown
            .iter()
            .map(|b| b.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect())
            .collect(),
        views,
        offsets: offsets.clone(),
    };
    let report = levenberg_marquardt_normal(&problem, DVector::from_vec(x0), &refinement())?;
    let x = report.x.as_slice();
    let intrinsics = layout.unpack(&x[..ni]);
    let poses: Vec<Pose> = (0..views.len())
        .map(|v| pose_from(&x[ni + 6 * v..ni + 6 * v + 6]))
        .collect();
    let residuals: Vec<Vec<Vector2<f64>>> = (0..views.len())
        .map(|v| {
            report.residuals.as_slice()[offsets[v]..offsets[v + 1]]
                .chunks(2)
                .map(|e| Vector2::new(e[0], e[1]))
                .collect()
        })
        .collect();
    let rms = |e: &[Vector2<f64>]| {
        (e.iter().map(|d| d.norm_squared()).sum::<f64>() / e.len() as f64).sqrt()
    };
    let view_rms_px: Vec<f64> = residuals.iter().map(|e| rms(e)).collect();
    let all: Vec<Vector2<f64>> = residuals.iter().flatten().copied().collect();
    let covariance = report
        .covariance()
        .unwrap_or_else(|| DMatrix::zeros(x.len(), x.len()));
    let names = layout.names();
    let sd = |name: &str| {
        names
            .iter()
            .position(|n| *n == name)
            .map_or(0.0, |i| covariance[(i, i)].max(0.0).sqrt())
    };
    let mut std = IntrinsicsStd {
        fx: sd("fx"),
        fy: if options.fix_aspect {
            sd("fx") * layout.aspect
        } else {
            sd("fy")
        },
        cx: sd("cx"),
        cy: sd("cy"),
        dist: [0.0; 5],
    };
    for (i, name) in ["k1", "k2", "p1", "p2", "k3"].iter().enumerate() {
        std.dist[i] = sd(name);
    }
    let correlation = DMatrix::from_fn(ni, ni, |i, j| {
        let d = (covariance[(i, i)] * covariance[(j, j)]).sqrt();
        if d > 0.0 { covariance[(i, j)] / d } else { 0.0 }
    });
    let mut warnings = warnings(
        &names,
        &layout.pack(&intrinsics),
        &correlation,
        &covariance,
        views.len(),
    );
    if let Some(why) = principal_point_outside(&intrinsics, (width, height)) {
        return Err(CalibError::NotACamera(why));
    }
    warnings.extend(stray_points(views, &residuals));
    let points: Vec<Vec<usize>> = views
        .iter()
        .map(|v| {
            v.points
                .clone()
                .unwrap_or_else(|| (0..v.image_px.len()).collect())
        })
        .collect();
    let residual_pattern = ResidualPattern::of(&intrinsics, &poses, board_mm, &points, &residuals);
    if let Some(p) = residual_pattern.as_ref().filter(|p| p.is_significant()) {
        warnings.push(p.words());
    }
    Ok(Calibration {
        width,
        height,
        intrinsics,
        std,
        poses,
        rms_px: rms(&all),
        outlier_views: outliers(&view_rms_px),
        view_rms_px,
        residuals,
        warnings,
        correlation,
        parameter_names: names,
        covariance: layout.named_covariance(&covariance.view((0, 0), (ni, ni)).into_owned()),
        dot_correction: None,
        residual_pattern,
    })
}

/// Why a principal point outside the image (px) cannot be this camera's — the views
/// did not determine it (a lens is centred within its sensor) — or None when inside.
fn principal_point_outside(k: &Intrinsics, (width, height): (u32, u32)) -> Option<String> {
    let inside = (0.0..=width as f64).contains(&k.cx) && (0.0..=height as f64).contains(&k.cy);
    (!inside).then(|| {
        format!(
            "the principal point ({:.1}, {:.1}) px lies outside the {width}×{height} image: \
             these views cannot determine the camera; fix the principal point \
             (--fix-principal-point), use a simpler distortion model, or add views tilted \
             about both axes",
            k.cx, k.cy
        )
    })
}

/// Correlation above which two parameters are reported as hard to separate.
const HIGH_CORRELATION: f64 = 0.95;

/// Words for what the data determine poorly.
fn warnings(
    names: &[&'static str],
    values: &[f64],
    correlation: &DMatrix<f64>,
    covariance: &DMatrix<f64>,
    views: usize,
) -> Vec<String> {
    let mut out = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let sigma = covariance[(i, i)].max(0.0).sqrt();
        if name.starts_with('k') || name.starts_with('p') {
            if sigma > values[i].abs() {
                out.push(format!(
                    "{name} = {:.4} is not determined by these views (σ {sigma:.4} is larger than the value)",
                    values[i]
                ));
            }
        } else if sigma > 0.02 * values[i].abs().max(1.0) {
            out.push(format!("{name} is poorly determined: σ {sigma:.2} px"));
        }
    }
    if names.contains(&"k3") && views < 10 {
        out.push(format!(
            "k3 from {views} views: it trades off against k1 and k2; prefer the k1k2p1p2 model or more views"
        ));
    }
    for i in 0..names.len() {
        for j in i + 1..names.len() {
            let rho = correlation[(i, j)];
            // fx and fy always move together: that is no warning.
            let focal_pair = names[i] == "fx" && names[j] == "fy";
            if rho.abs() > HIGH_CORRELATION && !focal_pair {
                out.push(format!(
                    "{} and {} are strongly correlated (ρ = {rho:.3}): the views do not separate them",
                    names[i], names[j]
                ));
            }
        }
    }
    out
}

/// Views whose RMS is more than 3 robust σ above the median and above 1.5× the median.
/// A point whose residual exceeds this many times the median of all points' (and
/// [`STRAY_FLOOR_PX`]) cannot be where the board puts it.
pub const STRAY_FACTOR: f64 = 10.0;

/// See [`STRAY_FACTOR`] (px).
pub const STRAY_FLOOR_PX: f64 = 0.5;

/// Per view, the points whose residual cannot be noise ([`STRAY_FACTOR`]), in words: a
/// corner or dot the detector put off its place (a speck, a reflection, a fold).
fn stray_points(views: &[BoardView], residuals: &[Vec<Vector2<f64>>]) -> Vec<String> {
    let mut norms: Vec<f64> = residuals.iter().flatten().map(|e| e.norm()).collect();
    let Some(median) = crate::stats::median(&mut norms) else {
        return Vec::new();
    };
    let limit = (STRAY_FACTOR * median).max(STRAY_FLOOR_PX);
    views
        .iter()
        .zip(residuals)
        .filter_map(|(view, e)| {
            let stray: Vec<String> = e
                .iter()
                .enumerate()
                .filter(|(_, r)| r.norm() > limit)
                .map(|(i, r)| {
                    let point = view.points.as_ref().map_or(i, |ids| ids[i]);
                    format!("point {point} {:.2} px", r.norm())
                })
                .collect();
            (!stray.is_empty()).then(|| {
                format!(
                    "{}: {} off its reprojection by more than {STRAY_FACTOR}× the median residual ({median:.3} px): \
                     a speck, reflection or fold on the target? Clean it, or leave the view out",
                    view.name,
                    stray.join(", ")
                )
            })
        })
        .collect()
}

fn outliers(view_rms: &[f64]) -> Vec<usize> {
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let m = median(&mut view_rms.to_vec());
    let mad = median(&mut view_rms.iter().map(|r| (r - m).abs()).collect());
    let robust_sigma = 1.4826 * mad;
    view_rms
        .iter()
        .enumerate()
        .filter(|(_, r)| **r > m + 3.0 * robust_sigma && **r > 1.5 * m)
        .map(|(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A principal point off the image is refused, saying why (as a webcam's six
    /// views of a 4 × 4 ChArUco board put it at (−456, −468) px); one inside, even at
    /// the edge, is not.
    #[test]
    fn a_principal_point_outside_the_image_is_named() {
        let at = |cx: f64, cy: f64| Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx,
            cy,
            skew: 0.0,
            dist: [0.0; 5],
        };
        let warning = principal_point_outside(&at(-456.1, -467.8), (640, 480)).unwrap();
        assert!(warning.contains("(-456.1, -467.8) px lies outside the 640×480 image"));
        assert!(principal_point_outside(&at(700.0, 240.0), (640, 480)).is_some());
        assert!(principal_point_outside(&at(320.0, 240.0), (640, 480)).is_none());
        assert!(principal_point_outside(&at(0.0, 480.0), (640, 480)).is_none());
    }
}
