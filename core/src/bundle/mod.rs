//! Sparse bundle adjustment: Levenberg–Marquardt with the Schur complement on points.
//!
//! Refines camera parameter blocks (C values each: 6 exterior parameters, or more with
//! intrinsics) and 3-D points (mm) from pixel observations. The normal equations are
//! reduced to the cameras, `S = U − W V⁻¹ Wᵀ`, solved densely by Cholesky (K·C ≤ a few
//! hundred unknowns here, so a dense factorisation beats a sparse one), and the points
//! follow by back-substitution, each point on its own. Jacobians are recomputed in each
//! pass instead of stored, so memory stays at a few numbers per point and observation
//! (10,000 frames × 27 markers × 4 cameras fit in ≈ 60 MB).
//!
//! Conventions: camera blocks are whatever the [`BundleModel`] defines (for the rig,
//! cam_from_world pose `p_cam = R·p_world + t`, left-perturbed rotation); observations
//! are distorted pixels (centre of the top-left pixel at (0, 0)); residuals are
//! `projected − observed` in pixels. Invariant: no file I/O, no GUI types.
//!
//! Gauge: a full adjustment of cameras and points has a 7-DOF similarity freedom. It is
//! fixed explicitly by [`PointPrior`]s — weak priors on chosen points at known
//! positions (the reference frame's markers at their nominal grid coordinates) — never
//! by the damping alone. Without priors (as in BAL problems) the damping keeps steps
//! finite but covariances are not available.

pub mod models;

use std::time::Instant;

use nalgebra::{DMatrix, DVector, Matrix2x3, Matrix3, SMatrix, SVector, Vector2, Vector3};
use rayon::prelude::*;

use crate::progress::Progress;

/// Points handled by one parallel work unit.
const POINTS_PER_CHUNK: usize = 2048;
/// Bounds of the diagonal used for damping (as in Ceres), so that blocks with no
/// information still get a finite, positive damping.
const MIN_DIAGONAL: f64 = 1e-6;
const MAX_DIAGONAL: f64 = 1e32;

/// Errors of the bundle adjustment.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BundleError {
    /// An observation names a camera or point that does not exist.
    #[error(
        "observation {index} refers to camera {camera} / point {point}, but there are {cameras} cameras and {points} points"
    )]
    BadIndex {
        /// Index of the observation.
        index: usize,
        /// Camera it names.
        camera: usize,
        /// Point it names.
        point: usize,
        /// Number of cameras.
        cameras: usize,
        /// Number of points.
        points: usize,
    },
    /// The problem has no observations.
    #[error("the problem has no observations")]
    Empty,
    /// The starting point cannot be evaluated (a point behind a camera, a non-finite value).
    #[error("the starting point is invalid: {what}")]
    InvalidStart {
        /// Details.
        what: String,
    },
    /// The reduced camera system could not be solved even with strong damping.
    #[error("the reduced camera system is not positive definite")]
    Singular,
    /// The user cancelled.
    #[error("cancelled")]
    Cancelled,
}

/// A camera model for bundle adjustment with `C` parameters per camera block.
pub trait BundleModel<const C: usize>: Sync {
    /// A camera block turned into whatever makes projection cheap (rotation matrix…).
    type Prepared: Sync + Send;
    /// Prepares camera `camera` with parameters `params`.
    fn prepare(&self, camera: usize, params: &SVector<f64, C>) -> Self::Prepared;
    /// Projects a point; with `jacobians`, also d(pixel)/d(camera perturbation) and
    /// d(pixel)/d(point). `None` where the model is undefined (point behind the camera).
    fn project(
        &self,
        prepared: &Self::Prepared,
        point: &Vector3<f64>,
        jacobians: bool,
    ) -> Option<ModelProjection<C>>;
    /// Applies a perturbation (in the parametrisation of the Jacobian) to a camera block.
    fn retract(&self, params: &SVector<f64, C>, delta: &SVector<f64, C>) -> SVector<f64, C>;
}

/// Output of [`BundleModel::project`].
#[derive(Debug, Clone, Copy)]
pub struct ModelProjection<const C: usize> {
    /// Predicted pixel (px).
    pub pixel: Vector2<f64>,
    /// d(pixel)/d(camera perturbation); zero when not requested.
    pub d_camera: SMatrix<f64, 2, C>,
    /// d(pixel)/d(point) (px/mm); zero when not requested.
    pub d_point: Matrix2x3<f64>,
}

/// One pixel observation of a point by a camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Camera index.
    pub camera: u32,
    /// Point index.
    pub point: u32,
    /// Observed (distorted) pixel position (px).
    pub pixel: Vector2<f64>,
}

/// A weak Gaussian prior pulling a point towards a known position; fixes the gauge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointPrior {
    /// Point index.
    pub point: u32,
    /// Prior position (mm).
    pub position: Vector3<f64>,
    /// Standard deviation of each coordinate (mm).
    pub sigma_mm: f64,
}

/// Which unknowns move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BundleMode {
    /// Cameras only; points are fixed ground control (the papers' partial BA).
    Partial,
    /// Cameras and points.
    Full,
    /// Points only; cameras are fixed.
    PointsOnly,
}

/// Robust loss on the squared residual norm `s = ‖r‖²` of one observation (px²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Loss {
    /// Ordinary least squares, `ρ(s) = s`.
    Squared,
    /// Huber, quadratic up to `scale_px`, linear beyond.
    Huber {
        /// Residual norm where the loss turns linear (px).
        scale_px: f64,
    },
    /// Cauchy, `ρ(s) = c² ln(1 + s/c²)`.
    Cauchy {
        /// Scale c (px).
        scale_px: f64,
    },
}

impl Loss {
    /// `(ρ(s), ρ'(s))` for a squared residual norm `s`.
    pub fn evaluate(&self, s: f64) -> (f64, f64) {
        match *self {
            Loss::Squared => (s, 1.0),
            Loss::Huber { scale_px } => {
                let c2 = scale_px * scale_px;
                if s <= c2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * scale_px * r - c2, scale_px / r)
                }
            }
            Loss::Cauchy { scale_px } => {
                let c2 = scale_px * scale_px;
                (c2 * (s / c2).ln_1p(), 1.0 / (1.0 + s / c2))
            }
        }
    }
}

/// Solver settings; the defaults suit the rig reconstruction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BundleOptions {
    /// Which unknowns move.
    pub mode: BundleMode,
    /// Robust loss.
    pub loss: Loss,
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when the relative cost reduction of an accepted step is below this.
    pub function_tolerance: f64,
    /// Stop when the largest gradient entry (scaled by the damping diagonal) is below this.
    pub gradient_tolerance: f64,
    /// Stop when ‖δ‖ ≤ tol·(‖x‖ + tol).
    pub parameter_tolerance: f64,
    /// Initial damping λ (multiplies the diagonal of JᵀJ).
    pub initial_damping: f64,
    /// Compute per-point covariances at the end.
    pub covariance: bool,
    /// When the priors only fix the gauge (weak priors), its degrees of freedom (7 for
    /// a similarity): the variance factor then counts the observations only, with
    /// that many fewer unknowns. `None` treats the priors as data.
    pub gauge_dof: Option<usize>,
}

impl Default for BundleOptions {
    fn default() -> Self {
        Self {
            mode: BundleMode::Full,
            loss: Loss::Squared,
            max_iterations: 100,
            // Near the optimum a relative change of 1e-8 in ½Σr² leaves the parameters
            // within a small fraction of their standard deviations.
            function_tolerance: 1e-8,
            gradient_tolerance: 1e-12,
            parameter_tolerance: 1e-10,
            initial_damping: 1e-8,
            covariance: false,
            gauge_dof: None,
        }
    }
}

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BundleTermination {
    /// The relative cost reduction fell below the tolerance.
    FunctionTolerance,
    /// The gradient fell below the tolerance.
    GradientTolerance,
    /// The step fell below the tolerance.
    ParameterTolerance,
    /// The iteration limit was reached.
    MaxIterations,
    /// No step could reduce the cost even with the largest damping.
    NoProgress,
}

/// A bundle-adjustment problem: parameters are updated in place by [`solve`].
#[derive(Debug, Clone)]
pub struct BundleProblem<const C: usize> {
    /// Camera parameter blocks.
    pub cameras: Vec<SVector<f64, C>>,
    /// 3-D points (mm).
    pub points: Vec<Vector3<f64>>,
    /// Observations in any order.
    pub observations: Vec<Observation>,
    /// Gauge priors on points.
    pub priors: Vec<PointPrior>,
    /// Cameras held fixed even in full mode (true = fixed); empty means none.
    pub fixed_cameras: Vec<bool>,
}

/// Uncertainty of one point (mm²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCovariance {
    /// Full covariance `σ̂²(V⁻¹ + V⁻¹WᵀS⁻¹WV⁻¹)`: includes the uncertainty of the
    /// cameras and of the datum (the gauge priors), as for an absolute position.
    pub full: Matrix3<f64>,
    /// Covariance with the cameras held at their estimates, `σ̂²V⁻¹`: the part due to
    /// the pixel noise of this point's own observations — the noise floor of a
    /// displacement between frames, without the (common) camera uncertainty.
    pub given_cameras: Matrix3<f64>,
}

/// Outcome of [`solve`].
#[derive(Debug, Clone)]
pub struct BundleReport {
    /// Cost `½Σρ(‖r‖²)` (+ prior terms) at the start.
    pub initial_cost: f64,
    /// Cost at the end.
    pub final_cost: f64,
    /// Accepted + rejected iterations (linearisations).
    pub iterations: usize,
    /// Why it stopped.
    pub termination: BundleTermination,
    /// Wall time (s).
    pub seconds: f64,
    /// RMS reprojection error over all observations (px, per observation ‖r‖).
    pub rms_px: f64,
    /// RMS per camera (px); NaN for a camera without observations.
    pub camera_rms_px: Vec<f64>,
    /// Observations per camera.
    pub camera_observations: Vec<usize>,
    /// A-posteriori variance factor σ̂₀² = Σr²/(m − n) (px²), with the covariances.
    pub variance_factor: Option<f64>,
    /// Per-point covariances (mm²), scaled by the variance factor; full and
    /// points-only modes with `covariance` set. `None` for a point that its
    /// observations do not determine (fewer than two views, no prior).
    pub point_covariances: Option<Vec<Option<PointCovariance>>>,
}

/// Observation indices grouped by point (compressed rows).
struct PointIndex {
    start: Vec<usize>,
    order: Vec<u32>,
}

impl PointIndex {
    fn new(observations: &[Observation], points: usize) -> Self {
        let mut count = vec![0usize; points + 1];
        for o in observations {
            count[o.point as usize + 1] += 1;
        }
        for j in 0..points {
            count[j + 1] += count[j];
        }
        let mut fill = count.clone();
        let mut order = vec![0u32; observations.len()];
        for (i, o) in observations.iter().enumerate() {
            let slot = &mut fill[o.point as usize];
            order[*slot] = i as u32;
            *slot += 1;
        }
        Self {
            start: count,
            order,
        }
    }

    fn of(&self, point: usize) -> &[u32] {
        &self.order[self.start[point]..self.start[point + 1]]
    }
}

/// Where each camera's unknowns start in the reduced system (None = fixed).
fn camera_offsets<const C: usize>(
    problem: &BundleProblem<C>,
    mode: BundleMode,
) -> (Vec<Option<usize>>, usize) {
    let mut next = 0;
    let offsets = (0..problem.cameras.len())
        .map(|k| {
            let fixed = mode == BundleMode::PointsOnly
                || problem.fixed_cameras.get(k).copied().unwrap_or(false);
            (!fixed).then(|| {
                let o = next;
                next += C;
                o
            })
        })
        .collect();
    (offsets, next)
}

/// Per-thread accumulation of the reduced camera system in fixed-size C×C blocks
/// (upper triangle only; block (a, c) at a·K + c for K free cameras).
struct BlockSystem<const C: usize> {
    free: usize,
    s: Vec<SMatrix<f64, C, C>>,
    b: Vec<SVector<f64, C>>,
    u_diag: Vec<SVector<f64, C>>,
    grad: Vec<SVector<f64, C>>,
    point_grad_max: f64,
    valid: bool,
}

impl<const C: usize> BlockSystem<C> {
    fn new(free: usize) -> Self {
        Self {
            free,
            s: vec![SMatrix::zeros(); free * free],
            b: vec![SVector::zeros(); free],
            u_diag: vec![SVector::zeros(); free],
            grad: vec![SVector::zeros(); free],
            point_grad_max: 0.0,
            valid: true,
        }
    }

    fn merge(mut self, other: Self) -> Self {
        self.s.iter_mut().zip(&other.s).for_each(|(a, b)| *a += b);
        self.b.iter_mut().zip(&other.b).for_each(|(a, b)| *a += b);
        self.u_diag
            .iter_mut()
            .zip(&other.u_diag)
            .for_each(|(a, b)| *a += b);
        self.grad
            .iter_mut()
            .zip(&other.grad)
            .for_each(|(a, b)| *a += b);
        self.point_grad_max = self.point_grad_max.max(other.point_grad_max);
        self.valid &= other.valid;
        self
    }
}

/// The damped reduced system `S δc = b`, with the camera gradient and damping terms.
struct ReducedSystem {
    s: DMatrix<f64>,
    b: DVector<f64>,
    grad: DVector<f64>,
    damping: DVector<f64>,
    point_grad_max: f64,
}

/// Linearised contribution of one observation.
struct Linearised<const C: usize> {
    /// Index of the camera among the free cameras.
    block: Option<usize>,
    jc: SMatrix<f64, 2, C>,
    r: Vector2<f64>,
    w: f64,
    /// W_kj = w·Jcᵀ·Jp (C×3), the camera–point coupling.
    w_cp: SMatrix<f64, C, 3>,
}

/// Evaluates the whole cost `½Σρ + ½Σ prior` at the given parameters.
fn total_cost<const C: usize, M: BundleModel<C>>(
    model: &M,
    prepared: &[M::Prepared],
    points: &[Vector3<f64>],
    observations: &[Observation],
    prior_of: &[Option<(Vector3<f64>, f64)>],
    loss: Loss,
) -> Option<f64> {
    let obs_cost: Option<f64> = observations
        .par_chunks(POINTS_PER_CHUNK * 4)
        .map(|chunk| {
            let mut sum = 0.0;
            for o in chunk {
                let p = model.project(
                    &prepared[o.camera as usize],
                    &points[o.point as usize],
                    false,
                )?;
                sum += loss.evaluate((p.pixel - o.pixel).norm_squared()).0;
            }
            Some(sum)
        })
        .sum();
    let prior_cost: f64 = prior_of
        .iter()
        .zip(points)
        .filter_map(|(p, x)| p.map(|(c, w)| w * (x - c).norm_squared()))
        .sum();
    obs_cost
        .map(|c| 0.5 * (c + prior_cost))
        .filter(|c| c.is_finite())
}

/// Runs Levenberg–Marquardt on `problem`, updating its cameras and points in place.
pub fn solve<const C: usize, M: BundleModel<C>>(
    model: &M,
    problem: &mut BundleProblem<C>,
    options: &BundleOptions,
    progress: &dyn Progress,
) -> Result<BundleReport, BundleError> {
    let started = Instant::now();
    let (n_cams, n_points) = (problem.cameras.len(), problem.points.len());
    if problem.observations.is_empty() {
        return Err(BundleError::Empty);
    }
    for (index, o) in problem.observations.iter().enumerate() {
        if o.camera as usize >= n_cams || o.point as usize >= n_points {
            return Err(BundleError::BadIndex {
                index,
                camera: o.camera as usize,
                point: o.point as usize,
                cameras: n_cams,
                points: n_points,
            });
        }
    }
    let structure = Structure::new(problem, options.mode);
    let (n_red, points_free) = (structure.n_red, structure.points_free);

    let prepare = |cams: &[SVector<f64, C>]| -> Vec<M::Prepared> {
        cams.iter()
            .enumerate()
            .map(|(k, c)| model.prepare(k, c))
            .collect()
    };
    let mut prepared = prepare(&problem.cameras);
    let mut cost = total_cost(
        model,
        &prepared,
        &problem.points,
        &problem.observations,
        &structure.prior_of,
        options.loss,
    )
    .ok_or_else(|| BundleError::InvalidStart {
        what: "a point projects behind a camera or a value is not finite".into(),
    })?;
    let initial_cost = cost;
    let mut lambda = options.initial_damping;
    let mut nu = 2.0;
    let mut iterations = 0;
    let mut new_points = problem.points.clone();
    let termination = loop {
        if progress.cancelled() {
            return Err(BundleError::Cancelled);
        }
        if iterations >= options.max_iterations {
            break BundleTermination::MaxIterations;
        }
        iterations += 1;
        progress.update(
            "bundle adjustment",
            iterations as f64 / options.max_iterations as f64,
        );

        let ctx = Context {
            model,
            problem,
            prepared: &prepared,
            structure: &structure,
            options,
        };
        let Some(system) = ctx.reduced_system(lambda) else {
            return Err(BundleError::InvalidStart {
                what: "the model cannot be linearised".into(),
            });
        };
        let (delta_c, grad_max) = match solve_reduced(system, n_red) {
            Some(sol) => sol,
            None => {
                lambda *= nu;
                nu *= 2.0;
                if lambda > 1e16 {
                    return Err(BundleError::Singular);
                }
                continue;
            }
        };
        if grad_max <= options.gradient_tolerance {
            break BundleTermination::GradientTolerance;
        }
        // Camera part of the predicted reduction; the point part comes from the back-substitution.
        let new_cams: Vec<SVector<f64, C>> = problem
            .cameras
            .iter()
            .zip(&structure.offsets)
            .map(|(c, off)| match off {
                Some(o) => model.retract(
                    c,
                    &SVector::<f64, C>::from_iterator(delta_c.delta.rows(*o, C).iter().copied()),
                ),
                None => *c,
            })
            .collect();
        let new_prepared = prepare(&new_cams);
        let back = ctx.step_points_and_cost(lambda, &delta_c.delta, &new_prepared, &mut new_points);
        let predicted = delta_c.predicted + back.predicted;
        let step_norm2 = delta_c.delta.norm_squared() + back.step_norm2;
        let param_norm2 = problem
            .cameras
            .iter()
            .map(|c| c.norm_squared())
            .sum::<f64>()
            + if points_free {
                problem.points.iter().map(|p| p.norm_squared()).sum::<f64>()
            } else {
                0.0
            };
        let new_cost = back.cost;
        let tol = options.parameter_tolerance;
        match new_cost {
            Some(nc) if predicted > 0.0 && (cost - nc) / predicted > 1e-3 => {
                let rho = (cost - nc) / predicted;
                let reduction = cost - nc;
                problem.cameras = new_cams;
                if points_free {
                    std::mem::swap(&mut problem.points, &mut new_points);
                }
                prepared = new_prepared;
                cost = nc;
                lambda *= (1.0_f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                if reduction <= options.function_tolerance * (cost + reduction) {
                    break BundleTermination::FunctionTolerance;
                }
                if step_norm2.sqrt() <= tol * (param_norm2.sqrt() + tol) {
                    break BundleTermination::ParameterTolerance;
                }
            }
            _ => {
                if step_norm2.sqrt() <= tol * (param_norm2.sqrt() + tol) {
                    break BundleTermination::ParameterTolerance;
                }
                lambda *= nu;
                nu *= 2.0;
                if lambda > 1e16 {
                    break BundleTermination::NoProgress;
                }
            }
        }
    };

    let (rms_px, camera_rms_px, camera_observations) =
        residual_statistics(model, &prepared, problem);
    let mut report = BundleReport {
        initial_cost,
        final_cost: cost,
        iterations,
        termination,
        seconds: 0.0,
        rms_px,
        camera_rms_px,
        camera_observations,
        variance_factor: None,
        point_covariances: None,
    };
    if options.covariance {
        let ctx = Context {
            model,
            problem,
            prepared: &prepared,
            structure: &structure,
            options,
        };
        let n_params = n_red + if points_free { 3 * n_points } else { 0 };
        let (m, n, sum_sq) = match options.gauge_dof {
            // Gauge priors are constraints, not data: only the observations count.
            Some(gauge) => (
                2 * problem.observations.len(),
                n_params.saturating_sub(gauge),
                2.0 * report_obs_cost(model, &prepared, problem, options.loss),
            ),
            None => (
                2 * problem.observations.len() + 3 * problem.priors.len(),
                n_params,
                2.0 * cost,
            ),
        };
        if m > n {
            let factor = sum_sq / (m - n) as f64;
            report.variance_factor = Some(factor);
            if points_free {
                report.point_covariances = ctx.point_covariances(factor);
            }
        }
    }
    report.seconds = started.elapsed().as_secs_f64();
    Ok(report)
}

/// `½Σρ(‖r‖²)` over the observations alone (no prior terms).
fn report_obs_cost<const C: usize, M: BundleModel<C>>(
    model: &M,
    prepared: &[M::Prepared],
    problem: &BundleProblem<C>,
    loss: Loss,
) -> f64 {
    let no_priors = vec![None; problem.points.len()];
    total_cost(
        model,
        prepared,
        &problem.points,
        &problem.observations,
        &no_priors,
        loss,
    )
    .unwrap_or(f64::NAN)
}

/// RMS of ‖r‖ overall and per camera.
fn residual_statistics<const C: usize, M: BundleModel<C>>(
    model: &M,
    prepared: &[M::Prepared],
    problem: &BundleProblem<C>,
) -> (f64, Vec<f64>, Vec<usize>) {
    let k = problem.cameras.len();
    let mut sum = vec![0.0; k];
    let mut count = vec![0usize; k];
    for o in &problem.observations {
        if let Some(p) = model.project(
            &prepared[o.camera as usize],
            &problem.points[o.point as usize],
            false,
        ) {
            sum[o.camera as usize] += (p.pixel - o.pixel).norm_squared();
            count[o.camera as usize] += 1;
        }
    }
    let total: f64 = sum.iter().sum();
    let n: usize = count.iter().sum();
    let per_cam = sum
        .iter()
        .zip(&count)
        .map(|(s, &c)| {
            if c > 0 {
                (s / c as f64).sqrt()
            } else {
                f64::NAN
            }
        })
        .collect();
    ((total / n.max(1) as f64).sqrt(), per_cam, count)
}

struct ReducedSolution {
    delta: DVector<f64>,
    predicted: f64,
}

/// Solves the damped reduced system; returns the camera step, the camera part of the
/// predicted reduction and the largest scaled gradient entry of the whole problem.
fn solve_reduced(system: ReducedSystem, n_red: usize) -> Option<(ReducedSolution, f64)> {
    let ReducedSystem {
        s,
        b,
        grad,
        damping,
        point_grad_max,
    } = system;
    let cam_grad_max = grad
        .iter()
        .zip(damping.iter())
        .map(|(g, d)| g.abs() / d.sqrt().max(1e-300))
        .fold(0.0_f64, f64::max);
    let grad_max = cam_grad_max.max(point_grad_max);
    if n_red == 0 {
        return Some((
            ReducedSolution {
                delta: DVector::zeros(0),
                predicted: 0.0,
            },
            grad_max,
        ));
    }
    let delta = s.cholesky()?.solve(&b);
    if delta.iter().any(|v| !v.is_finite()) {
        return None;
    }
    // L(0) − L(δ) = ½ δᵀ(λDδ − g) for the camera unknowns.
    let predicted = 0.5
        * delta
            .iter()
            .zip(grad.iter())
            .zip(damping.iter())
            .map(|((d, g), dd)| d * (dd * d - g))
            .sum::<f64>();
    Some((ReducedSolution { delta, predicted }, grad_max))
}

struct StepOutcome {
    predicted: f64,
    step_norm2: f64,
    /// Cost at the trial parameters; None where the model is undefined there.
    cost: Option<f64>,
}

/// Everything a pass over the points needs.
struct Context<'a, const C: usize, M: BundleModel<C>> {
    model: &'a M,
    problem: &'a BundleProblem<C>,
    prepared: &'a [M::Prepared],
    structure: &'a Structure,
    options: &'a BundleOptions,
}

/// What stays fixed during a solve: which observations belong to which point, where
/// each free camera's unknowns sit, the priors' centres and weights.
struct Structure {
    index: PointIndex,
    offsets: Vec<Option<usize>>,
    prior_of: Vec<Option<(Vector3<f64>, f64)>>,
    points_free: bool,
    n_red: usize,
}

impl Structure {
    fn new<const C: usize>(problem: &BundleProblem<C>, mode: BundleMode) -> Self {
        let n_points = problem.points.len();
        let mut prior_of = vec![None; n_points];
        for p in &problem.priors {
            if let Some(slot) = prior_of.get_mut(p.point as usize) {
                *slot = Some((p.position, 1.0 / (p.sigma_mm * p.sigma_mm)));
            }
        }
        let (offsets, n_red) = camera_offsets(problem, mode);
        Self {
            index: PointIndex::new(&problem.observations, n_points),
            offsets,
            prior_of,
            points_free: mode != BundleMode::Partial,
            n_red,
        }
    }
}

fn damped(v: &Matrix3<f64>, lambda: f64) -> Matrix3<f64> {
    let mut d = *v;
    for i in 0..3 {
        d[(i, i)] += lambda * v[(i, i)].clamp(MIN_DIAGONAL, MAX_DIAGONAL);
    }
    d
}

impl<const C: usize, M: BundleModel<C>> Context<'_, C, M> {
    /// Linearises the observations of point `j` into `scratch`; returns V_j and g_j.
    fn linearise_point(
        &self,
        j: usize,
        scratch: &mut Vec<Linearised<C>>,
    ) -> Option<(Matrix3<f64>, Vector3<f64>)> {
        scratch.clear();
        let point = self.problem.points[j];
        let mut v = Matrix3::zeros();
        let mut g = Vector3::zeros();
        for &oi in self.structure.index.of(j) {
            let o = &self.problem.observations[oi as usize];
            let proj = self
                .model
                .project(&self.prepared[o.camera as usize], &point, true)?;
            let r = proj.pixel - o.pixel;
            let (_, w) = self.options.loss.evaluate(r.norm_squared());
            if self.structure.points_free {
                v += proj.d_point.transpose() * proj.d_point * w;
                g += proj.d_point.transpose() * r * w;
            }
            let w_cp = proj.d_camera.transpose() * proj.d_point * w;
            scratch.push(Linearised {
                block: self.structure.offsets[o.camera as usize].map(|o| o / C),
                jc: proj.d_camera,
                w_cp,
                r,
                w,
            });
        }
        if let Some((c, wp)) = self.structure.prior_of[j]
            && self.structure.points_free
        {
            v += Matrix3::identity() * wp;
            g += (point - c) * wp;
        }
        Some((v, g))
    }

    /// A point without observations or prior has no unknowns worth solving: it stays.
    fn is_unconstrained(&self, j: usize, scratch: &[Linearised<C>]) -> bool {
        scratch.is_empty() && self.structure.prior_of[j].is_none()
    }

    /// Builds the damped reduced camera system `S = U* − W V*⁻¹ Wᵀ`,
    /// `b = −g_c + W V*⁻¹ g_p`, in one parallel pass over the points.
    fn reduced_system(&self, lambda: f64) -> Option<ReducedSystem> {
        let free = self.structure.n_red / C;
        let n_points = self.problem.points.len();
        let chunks: Vec<usize> = (0..n_points.div_ceil(POINTS_PER_CHUNK)).collect();
        let acc = chunks
            .par_iter()
            .fold(
                || BlockSystem::<C>::new(free),
                |mut acc, &chunk| {
                    let mut scratch = Vec::new();
                    let end = ((chunk + 1) * POINTS_PER_CHUNK).min(n_points);
                    for j in chunk * POINTS_PER_CHUNK..end {
                        if !acc.valid || !self.accumulate_point(j, lambda, &mut scratch, &mut acc) {
                            acc.valid = false;
                            break;
                        }
                    }
                    acc
                },
            )
            .reduce(|| BlockSystem::<C>::new(free), BlockSystem::merge);
        if !acc.valid {
            return None;
        }
        let n = self.structure.n_red;
        let mut s = DMatrix::zeros(n, n);
        let mut b = DVector::zeros(n);
        let mut grad = DVector::zeros(n);
        let mut damping = DVector::zeros(n);
        for a in 0..free {
            for c in a..free {
                let block = &acc.s[a * free + c];
                s.view_mut((a * C, c * C), (C, C)).copy_from(block);
                if c != a {
                    s.view_mut((c * C, a * C), (C, C))
                        .copy_from(&block.transpose());
                }
            }
            for i in 0..C {
                let d = lambda * acc.u_diag[a][i].clamp(MIN_DIAGONAL, MAX_DIAGONAL);
                s[(a * C + i, a * C + i)] += d;
                damping[a * C + i] = d;
                grad[a * C + i] = acc.grad[a][i];
                b[a * C + i] = acc.b[a][i] - acc.grad[a][i];
            }
        }
        Some(ReducedSystem {
            s,
            b,
            grad,
            damping,
            point_grad_max: acc.point_grad_max,
        })
    }

    /// Adds point j's observations to the reduced system; false where undefined.
    fn accumulate_point(
        &self,
        j: usize,
        lambda: f64,
        scratch: &mut Vec<Linearised<C>>,
        acc: &mut BlockSystem<C>,
    ) -> bool {
        let Some((v, g)) = self.linearise_point(j, scratch) else {
            return false;
        };
        if self.is_unconstrained(j, scratch) {
            return true;
        }
        for l in scratch.iter() {
            let Some(a) = l.block else { continue };
            let u = l.jc.transpose() * l.jc * l.w;
            acc.s[a * acc.free + a] += u;
            acc.u_diag[a] += u.diagonal();
            acc.grad[a] += l.jc.transpose() * l.r * l.w;
        }
        if !self.structure.points_free {
            return true;
        }
        for i in 0..3 {
            acc.point_grad_max = acc
                .point_grad_max
                .max(g[i].abs() / v[(i, i)].clamp(MIN_DIAGONAL, MAX_DIAGONAL).sqrt());
        }
        let Some(v_inv) = damped(&v, lambda).try_inverse() else {
            return false;
        };
        for la in scratch.iter() {
            let Some(a) = la.block else { continue };
            let wa_vinv = la.w_cp * v_inv;
            acc.b[a] += wa_vinv * g;
            for lc in scratch.iter() {
                let Some(c) = lc.block else { continue };
                // Upper triangle only (the lower is its transpose); a diagonal block
                // takes every ordered pair of its camera's observations.
                if c >= a {
                    acc.s[a * acc.free + c] -= wa_vinv * lc.w_cp.transpose();
                }
            }
        }
        true
    }

    /// Back-substitutes the point steps `δp_j = −V_j*⁻¹ (g_j + Σ W_kjᵀ δc_k)` into
    /// `new_points` and evaluates the cost at the new cameras and points in the same
    /// pass; returns the point part of the predicted reduction too.
    fn step_points_and_cost(
        &self,
        lambda: f64,
        delta_c: &DVector<f64>,
        new_prepared: &[M::Prepared],
        new_points: &mut [Vector3<f64>],
    ) -> StepOutcome {
        let loss = self.options.loss;
        let (predicted, step_norm2, cost) = new_points
            .par_chunks_mut(POINTS_PER_CHUNK)
            .enumerate()
            .map(|(chunk, out)| {
                let mut scratch = Vec::new();
                let (mut predicted, mut step2, mut cost) = (0.0, 0.0, 0.0);
                for (i, slot) in out.iter_mut().enumerate() {
                    let j = chunk * POINTS_PER_CHUNK + i;
                    let point = if self.structure.points_free {
                        let Some((v, g)) = self.linearise_point(j, &mut scratch) else {
                            return (0.0, 0.0, None);
                        };
                        if self.is_unconstrained(j, &scratch) {
                            *slot = self.problem.points[j];
                            continue;
                        }
                        let vd = damped(&v, lambda);
                        let Some(v_inv) = vd.try_inverse() else {
                            return (0.0, 0.0, None);
                        };
                        let mut rhs = g;
                        for l in &scratch {
                            let Some(a) = l.block else { continue };
                            let dc = SVector::<f64, C>::from_iterator(
                                delta_c.rows(a * C, C).iter().copied(),
                            );
                            rhs += l.w_cp.transpose() * dc;
                        }
                        let dp = -(v_inv * rhs);
                        // ½ δᵀ(λDδ − g) for this point's unknowns.
                        predicted += 0.5 * (dp.dot(&((vd - v) * dp)) - dp.dot(&g));
                        step2 += dp.norm_squared();
                        self.problem.points[j] + dp
                    } else {
                        self.problem.points[j]
                    };
                    *slot = point;
                    for &oi in self.structure.index.of(j) {
                        let o = &self.problem.observations[oi as usize];
                        let Some(p) =
                            self.model
                                .project(&new_prepared[o.camera as usize], &point, false)
                        else {
                            return (0.0, 0.0, None);
                        };
                        cost += loss.evaluate((p.pixel - o.pixel).norm_squared()).0;
                    }
                    if let Some((c, w)) = self.structure.prior_of[j] {
                        cost += w * (point - c).norm_squared();
                    }
                }
                (predicted, step2, Some(cost))
            })
            .reduce(
                || (0.0, 0.0, Some(0.0)),
                |a, b| (a.0 + b.0, a.1 + b.1, a.2.zip(b.2).map(|(x, y)| x + y)),
            );
        StepOutcome {
            predicted,
            step_norm2,
            cost: cost.map(|c| 0.5 * c).filter(|c| c.is_finite()),
        }
    }

    /// Per-point covariances at the solution (no damping); see [`PointCovariance`].
    fn point_covariances(&self, factor: f64) -> Option<Vec<Option<PointCovariance>>> {
        let s_inv = if self.structure.n_red > 0 {
            Some(self.reduced_system(0.0)?.s.cholesky()?.inverse())
        } else {
            None
        };
        let covariances = (0..self.problem.points.len())
            .into_par_iter()
            .map_init(Vec::new, |scratch, j| {
                let (v, _) = self.linearise_point(j, scratch)?;
                let v_inv = v
                    .try_inverse()
                    .filter(|m| m.iter().all(|x| x.is_finite()))?;
                let mut cov = v_inv;
                if let Some(s_inv) = &s_inv {
                    // Y_k = V⁻¹ W_kjᵀ (3×C), cov += Σ_kl Y_k S⁻¹_kl Y_lᵀ.
                    let ys: Vec<(usize, SMatrix<f64, 3, C>)> = scratch
                        .iter()
                        .filter_map(|l| l.block.map(|a| (a * C, v_inv * l.w_cp.transpose())))
                        .collect();
                    for (oa, ya) in &ys {
                        for (ob, yb) in &ys {
                            let block = s_inv.view((*oa, *ob), (C, C));
                            cov += ya * block * yb.transpose();
                        }
                    }
                }
                Some(PointCovariance {
                    full: cov * factor,
                    given_cameras: v_inv * factor,
                })
            })
            .collect();
        Some(covariances)
    }
}

/// Robust estimate of the per-coordinate residual standard deviation (px):
/// 1.4826 × the median absolute residual coordinate.
pub fn robust_sigma_px(residuals: &[Vector2<f64>]) -> f64 {
    let mut abs: Vec<f64> = residuals
        .iter()
        .flat_map(|r| [r.x.abs(), r.y.abs()])
        .collect();
    if abs.is_empty() {
        return f64::NAN;
    }
    let mid = abs.len() / 2;
    let (_, median, _) = abs.select_nth_unstable_by(mid, f64::total_cmp);
    1.4826 * *median
}

/// Residual `projected − observed` of every observation (px); NaN where undefined.
pub fn residuals<const C: usize, M: BundleModel<C>>(
    model: &M,
    problem: &BundleProblem<C>,
) -> Vec<Vector2<f64>> {
    let prepared: Vec<M::Prepared> = problem
        .cameras
        .iter()
        .enumerate()
        .map(|(k, c)| model.prepare(k, c))
        .collect();
    problem
        .observations
        .par_iter()
        .map(|o| {
            model
                .project(
                    &prepared[o.camera as usize],
                    &problem.points[o.point as usize],
                    false,
                )
                .map_or(Vector2::new(f64::NAN, f64::NAN), |p| p.pixel - o.pixel)
        })
        .collect()
}

#[cfg(test)]
mod tests;
