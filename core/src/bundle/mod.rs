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

pub mod datum;
mod loss;
pub mod models;
mod normal;

pub use loss::Loss;
use normal::{Context, Structure, solve_reduced, total_cost};

use std::time::Instant;

use nalgebra::{Matrix2x3, Matrix3, SMatrix, SVector, Vector2, Vector3};
use rayon::prelude::*;

use crate::progress::Progress;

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
