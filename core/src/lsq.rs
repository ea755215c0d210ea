//! Dense Levenberg–Marquardt for small nonlinear least-squares problems
//! (resection, triangulation, calibration, curve fits).
//!
//! Minimises `½‖r(x)‖²`. The step solves `min ‖J δ + r‖² + λ‖D δ‖²` through the SVD of
//! the column-scaled Jacobian `J D⁻¹`, so that ill-conditioned problems (NIST's
//! Lanczos, MGH10) keep their digits; `D` holds the largest column norms seen so far
//! (Moré 1978). The damping follows Nielsen's gain-ratio rule. Sparse problems with
//! many points belong to [`crate::bundle`], not here.

use nalgebra::{DMatrix, DVector};

/// Iteration cap of nalgebra's SVD; it converges in far fewer on finite input.
const SVD_MAX_SWEEPS: usize = 10_000;
/// Finite step (a fraction of the velocity) for the second directional derivative.
const GEODESIC_PROBE: f64 = 0.1;
/// Largest ratio 2‖a‖/‖v‖ at which the acceleration is still trusted.
const GEODESIC_MAX_RATIO: f64 = 0.75;

/// Errors of the dense solver.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LsqError {
    /// Fewer residuals than parameters.
    #[error("{residuals} residuals cannot determine {params} parameters")]
    Underdetermined {
        /// Number of residuals.
        residuals: usize,
        /// Number of parameters.
        params: usize,
    },
    /// The model could not be evaluated at the starting point.
    #[error("the model cannot be evaluated at the starting point")]
    InvalidStart,
    /// The SVD of the Jacobian did not converge (non-finite entries).
    #[error("the Jacobian has non-finite entries")]
    NonFiniteJacobian,
}

/// A least-squares problem: residuals `r(x)` and their Jacobian `∂r/∂x`.
pub trait LeastSquares {
    /// Number of residuals m.
    fn residual_count(&self) -> usize;
    /// Writes `r(x)` into `r` (length m) and, when asked, `∂r/∂x` into `jac` (m × n).
    /// Returns `false` where the model is undefined at `x` (the step is then rejected).
    fn evaluate(
        &self,
        x: &DVector<f64>,
        r: &mut DVector<f64>,
        jac: Option<&mut DMatrix<f64>>,
    ) -> bool;
}

/// Stopping rules and start of the damping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    /// Stop when the actual and predicted relative cost reductions are both below this.
    pub ftol: f64,
    /// Stop when the scaled step is below `xtol·(‖D x‖ + xtol)`.
    pub xtol: f64,
    /// Stop when the scaled gradient's largest entry is below this.
    pub gtol: f64,
    /// Iteration limit (Jacobian evaluations).
    pub max_iterations: usize,
    /// Initial λ as a multiple of the largest squared scaled singular value.
    pub initial_damping: f64,
    /// Add the geodesic acceleration correction (Transtrum & Sethna 2012), which costs
    /// one residual evaluation per trial step and keeps LM on narrow curved valleys.
    pub geodesic_acceleration: bool,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            ftol: 1e-14,
            xtol: 1e-14,
            gtol: 1e-14,
            max_iterations: 500,
            initial_damping: 0.1,
            geodesic_acceleration: true,
        }
    }
}

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The relative cost reduction fell below `ftol`.
    CostConverged,
    /// The step fell below `xtol`.
    StepConverged,
    /// The gradient fell below `gtol`.
    GradientConverged,
    /// `max_iterations` was reached.
    MaxIterations,
}

/// Result of a solve.
#[derive(Debug, Clone)]
pub struct LmReport {
    /// Parameters at the end.
    pub x: DVector<f64>,
    /// Final cost `½‖r‖²`.
    pub cost: f64,
    /// Cost at the start.
    pub initial_cost: f64,
    /// Jacobian evaluations (iterations).
    pub iterations: usize,
    /// Residual evaluations.
    pub evaluations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Residuals at the end.
    pub residuals: DVector<f64>,
    /// Jacobian at the end.
    pub jacobian: DMatrix<f64>,
}

impl LmReport {
    /// Parameter covariance `σ̂² (JᵀJ)⁻¹` with `σ̂² = ‖r‖²/(m − n)` (pseudo-inverse by
    /// SVD); `None` when m ≤ n.
    pub fn covariance(&self) -> Option<DMatrix<f64>> {
        let (m, n) = self.jacobian.shape();
        if m <= n {
            return None;
        }
        let sigma2 = 2.0 * self.cost / (m - n) as f64;
        let svd = self.jacobian.clone().svd(false, true);
        let v_t = svd.v_t?;
        let s_max = svd.singular_values.max();
        let mut cov = DMatrix::zeros(n, n);
        for (k, &s) in svd.singular_values.iter().enumerate() {
            if s > s_max * 1e-14 {
                let row = v_t.row(k);
                cov += row.transpose() * row / (s * s);
            }
        }
        Some(cov * sigma2)
    }
}

/// Minimises `½‖r(x)‖²` from `x0`.
pub fn levenberg_marquardt<P: LeastSquares>(
    problem: &P,
    x0: DVector<f64>,
    options: &LmOptions,
) -> Result<LmReport, LsqError> {
    let n = x0.len();
    let m = problem.residual_count();
    if m < n {
        return Err(LsqError::Underdetermined {
            residuals: m,
            params: n,
        });
    }
    let mut x = x0;
    let mut r = DVector::zeros(m);
    let mut jac = DMatrix::zeros(m, n);
    if !problem.evaluate(&x, &mut r, Some(&mut jac)) || !is_finite(&r) {
        return Err(LsqError::InvalidStart);
    }
    let mut evaluations = 1;
    let mut cost = 0.5 * r.norm_squared();
    let initial_cost = cost;
    let mut scale = DVector::from_element(n, 0.0);
    update_scale(&mut scale, &jac);
    let mut svd = scaled_svd(&jac, &scale)?;
    let s_max = svd.singular_values.max();
    let mut lambda = options.initial_damping * s_max * s_max;
    if lambda <= 0.0 {
        lambda = options.initial_damping;
    }
    let mut nu = 2.0;
    let mut r_new = DVector::zeros(m);
    let mut iterations = 1;
    let termination = 'outer: loop {
        let grad = jac.tr_mul(&r);
        let scaled_grad_max = grad
            .iter()
            .zip(scale.iter())
            .map(|(g, d)| (g / d).abs())
            .fold(0.0_f64, f64::max);
        if scaled_grad_max <= options.gtol * cost.max(f64::MIN_POSITIVE).sqrt() {
            break Termination::GradientConverged;
        }
        let ut_r = svd.u.as_ref().expect("u requested").tr_mul(&r);
        let v_t = svd.v_t.as_ref().expect("v requested");
        loop {
            let filtered = DVector::from_iterator(
                ut_r.len(),
                ut_r.iter()
                    .zip(svd.singular_values.iter())
                    .map(|(c, s)| -c * s / (s * s + lambda)),
            );
            let velocity_scaled = v_t.tr_mul(&filtered);
            let velocity = velocity_scaled.component_div(&scale);
            let mut step_scaled = velocity_scaled.clone();
            if options.geodesic_acceleration {
                // Second directional derivative of r along the velocity, by a finite step.
                let x_probe = &x + &velocity * GEODESIC_PROBE;
                evaluations += 1;
                if problem.evaluate(&x_probe, &mut r_new, None) && is_finite(&r_new) {
                    let jv = &jac * &velocity;
                    let rvv = ((&r_new - &r) / GEODESIC_PROBE - jv) * (2.0 / GEODESIC_PROBE);
                    let ut_rvv = svd.u.as_ref().expect("u requested").tr_mul(&rvv);
                    let accel_filtered = DVector::from_iterator(
                        ut_rvv.len(),
                        ut_rvv
                            .iter()
                            .zip(svd.singular_values.iter())
                            .map(|(c, s)| -c * s / (s * s + lambda)),
                    );
                    let accel_scaled = v_t.tr_mul(&accel_filtered);
                    if 2.0 * accel_scaled.norm() <= GEODESIC_MAX_RATIO * velocity_scaled.norm() {
                        step_scaled += accel_scaled * 0.5;
                    }
                }
            }
            let step = step_scaled.component_div(&scale);
            let x_scaled_norm = x.component_mul(&scale).norm();
            if step_scaled.norm() <= options.xtol * (x_scaled_norm + options.xtol) {
                break 'outer Termination::StepConverged;
            }
            let predicted = cost - 0.5 * (&r + &jac * &step).norm_squared();
            let x_new = &x + &step;
            evaluations += 1;
            let valid = problem.evaluate(&x_new, &mut r_new, None) && is_finite(&r_new);
            let cost_new = if valid {
                0.5 * r_new.norm_squared()
            } else {
                f64::INFINITY
            };
            let actual = cost - cost_new;
            let rho = if predicted > 0.0 {
                actual / predicted
            } else {
                -1.0
            };
            if rho > 1e-4 {
                x = x_new;
                let converged = actual <= options.ftol * cost && predicted <= options.ftol * cost;
                cost = cost_new;
                lambda *= (1.0_f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                if !problem.evaluate(&x, &mut r, Some(&mut jac)) {
                    return Err(LsqError::NonFiniteJacobian);
                }
                if converged {
                    break 'outer Termination::CostConverged;
                }
                if iterations >= options.max_iterations {
                    break 'outer Termination::MaxIterations;
                }
                iterations += 1;
                update_scale(&mut scale, &jac);
                svd = scaled_svd(&jac, &scale)?;
                break;
            }
            lambda *= nu;
            nu *= 2.0;
            if !lambda.is_finite() || lambda > 1e300 {
                break 'outer Termination::StepConverged;
            }
        }
    };
    Ok(LmReport {
        x,
        cost,
        initial_cost,
        iterations,
        evaluations,
        termination,
        residuals: r,
        jacobian: jac,
    })
}

/// Minimises `½‖r(x)‖²` from `x0` through the normal equations: each trial step
/// solves `(JᵀJ + λ·diag(JᵀJ)) δ = −Jᵀr` by Cholesky. For problems with many more
/// residuals than parameters (m ≫ n) this is far cheaper than the SVD of J that
/// [`levenberg_marquardt`] uses, and as accurate when JᵀJ is well conditioned (a
/// calibration with its gauge fixed); the stopping rules are the same, without the
/// geodesic acceleration.
pub fn levenberg_marquardt_normal<P: LeastSquares>(
    problem: &P,
    x0: DVector<f64>,
    options: &LmOptions,
) -> Result<LmReport, LsqError> {
    let n = x0.len();
    let m = problem.residual_count();
    if m < n {
        return Err(LsqError::Underdetermined {
            residuals: m,
            params: n,
        });
    }
    let mut x = x0;
    let mut r = DVector::zeros(m);
    let mut jac = DMatrix::zeros(m, n);
    if !problem.evaluate(&x, &mut r, Some(&mut jac)) || !is_finite(&r) {
        return Err(LsqError::InvalidStart);
    }
    if !jac.iter().all(|v| v.is_finite()) {
        return Err(LsqError::NonFiniteJacobian);
    }
    let mut evaluations = 1;
    let mut cost = 0.5 * r.norm_squared();
    let initial_cost = cost;
    let mut normal = jac.tr_mul(&jac);
    let mut grad = jac.tr_mul(&r);
    let mut lambda = options.initial_damping * 1e-2;
    let mut nu = 2.0;
    let mut r_new = DVector::zeros(m);
    let mut iterations = 1;
    let termination = 'outer: loop {
        let scale: Vec<f64> = (0..n).map(|i| normal[(i, i)].max(1e-300).sqrt()).collect();
        let scaled_grad_max = grad
            .iter()
            .zip(&scale)
            .map(|(g, d)| (g / d).abs())
            .fold(0.0_f64, f64::max);
        if scaled_grad_max <= options.gtol * cost.max(f64::MIN_POSITIVE).sqrt() {
            break Termination::GradientConverged;
        }
        loop {
            let mut damped = normal.clone();
            for i in 0..n {
                damped[(i, i)] += lambda * scale[i] * scale[i];
            }
            let Some(cholesky) = damped.cholesky() else {
                lambda = (lambda * nu).max(1e-12);
                nu *= 2.0;
                if lambda > 1e300 {
                    break 'outer Termination::StepConverged;
                }
                continue;
            };
            let step = cholesky.solve(&(-&grad));
            let step_scaled_norm = step
                .iter()
                .zip(&scale)
                .map(|(s, d)| (s * d).powi(2))
                .sum::<f64>()
                .sqrt();
            let x_scaled_norm = x
                .iter()
                .zip(&scale)
                .map(|(v, d)| (v * d).powi(2))
                .sum::<f64>()
                .sqrt();
            if step_scaled_norm <= options.xtol * (x_scaled_norm + options.xtol) {
                break 'outer Termination::StepConverged;
            }
            let predicted = cost - 0.5 * (&r + &jac * &step).norm_squared();
            let x_new = &x + &step;
            evaluations += 1;
            let valid = problem.evaluate(&x_new, &mut r_new, None) && is_finite(&r_new);
            let cost_new = if valid {
                0.5 * r_new.norm_squared()
            } else {
                f64::INFINITY
            };
            let actual = cost - cost_new;
            let rho = if predicted > 0.0 {
                actual / predicted
            } else {
                -1.0
            };
            if rho > 1e-4 {
                x = x_new;
                let converged = actual <= options.ftol * cost && predicted <= options.ftol * cost;
                cost = cost_new;
                lambda *= (1.0_f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                if !problem.evaluate(&x, &mut r, Some(&mut jac))
                    || !jac.iter().all(|v| v.is_finite())
                {
                    return Err(LsqError::NonFiniteJacobian);
                }
                normal = jac.tr_mul(&jac);
                grad = jac.tr_mul(&r);
                if converged {
                    break 'outer Termination::CostConverged;
                }
                if iterations >= options.max_iterations {
                    break 'outer Termination::MaxIterations;
                }
                iterations += 1;
                break;
            }
            lambda = (lambda * nu).max(1e-12);
            nu *= 2.0;
            if !lambda.is_finite() || lambda > 1e300 {
                break 'outer Termination::StepConverged;
            }
        }
    };
    Ok(LmReport {
        x,
        cost,
        initial_cost,
        iterations,
        evaluations,
        termination,
        residuals: r,
        jacobian: jac,
    })
}

fn is_finite(v: &DVector<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn update_scale(scale: &mut DVector<f64>, jac: &DMatrix<f64>) {
    for (d, col) in scale.iter_mut().zip(jac.column_iter()) {
        let norm = col.norm();
        *d = d.max(norm);
        if *d == 0.0 {
            *d = 1.0;
        }
    }
}

fn scaled_svd(
    jac: &DMatrix<f64>,
    scale: &DVector<f64>,
) -> Result<nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>, LsqError> {
    let mut scaled = jac.clone();
    for (mut col, d) in scaled.column_iter_mut().zip(scale.iter()) {
        col /= *d;
    }
    if scaled.iter().any(|v| !v.is_finite()) {
        return Err(LsqError::NonFiniteJacobian);
    }
    // A thin SVD of an m×n matrix with m ≥ n gives U m×n, enough for Uᵀr.
    scaled
        .try_svd(true, true, f64::EPSILON, SVD_MAX_SWEEPS)
        .ok_or(LsqError::NonFiniteJacobian)
}

/// A problem given by a closure, for tests and small fits.
pub struct FnProblem<F> {
    /// Number of residuals.
    pub residuals: usize,
    /// The model.
    pub f: F,
}

impl<F> LeastSquares for FnProblem<F>
where
    F: Fn(&DVector<f64>, &mut DVector<f64>, Option<&mut DMatrix<f64>>) -> bool,
{
    fn residual_count(&self) -> usize {
        self.residuals
    }
    fn evaluate(
        &self,
        x: &DVector<f64>,
        r: &mut DVector<f64>,
        jac: Option<&mut DMatrix<f64>>,
    ) -> bool {
        (self.f)(x, r, jac)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rosenbrock_reaches_its_minimum() {
        let problem = FnProblem {
            residuals: 2,
            f: |x: &DVector<f64>, r: &mut DVector<f64>, jac: Option<&mut DMatrix<f64>>| {
                r[0] = 10.0 * (x[1] - x[0] * x[0]);
                r[1] = 1.0 - x[0];
                if let Some(j) = jac {
                    j[(0, 0)] = -20.0 * x[0];
                    j[(0, 1)] = 10.0;
                    j[(1, 0)] = -1.0;
                    j[(1, 1)] = 0.0;
                }
                true
            },
        };
        let report = levenberg_marquardt(
            &problem,
            DVector::from_vec(vec![-1.2, 1.0]),
            &LmOptions::default(),
        )
        .unwrap();
        assert!(
            (report.x[0] - 1.0).abs() < 1e-10 && (report.x[1] - 1.0).abs() < 1e-10,
            "{:?}",
            report.x
        );
        assert!(report.cost < 1e-20);
    }

    #[test]
    fn the_normal_equation_solver_reaches_the_same_minimum() {
        // Exponential decay fitted to exact data: both solvers find the parameters.
        let t: Vec<f64> = (0..40).map(|i| i as f64 * 0.25).collect();
        let problem = FnProblem {
            residuals: t.len(),
            f: |x: &DVector<f64>, r: &mut DVector<f64>, jac: Option<&mut DMatrix<f64>>| {
                for (i, ti) in t.iter().enumerate() {
                    r[i] = x[0] * (-x[1] * ti).exp() + x[2] - (3.0 * (-0.7 * ti).exp() + 0.5);
                }
                if let Some(j) = jac {
                    for (i, ti) in t.iter().enumerate() {
                        let e = (-x[1] * ti).exp();
                        j[(i, 0)] = e;
                        j[(i, 1)] = -x[0] * ti * e;
                        j[(i, 2)] = 1.0;
                    }
                }
                true
            },
        };
        let x0 = DVector::from_vec(vec![1.0, 0.1, 0.0]);
        let normal =
            levenberg_marquardt_normal(&problem, x0.clone(), &LmOptions::default()).unwrap();
        let svd = levenberg_marquardt(&problem, x0, &LmOptions::default()).unwrap();
        for (a, b) in normal.x.iter().zip([3.0, 0.7, 0.5]) {
            assert!((a - b).abs() < 1e-9, "{:?}", normal.x);
        }
        assert!((&normal.x - &svd.x).norm() < 1e-9);
    }

    #[test]
    fn underdetermined_problem_is_an_error() {
        let problem = FnProblem {
            residuals: 1,
            f: |_: &DVector<f64>, _: &mut DVector<f64>, _: Option<&mut DMatrix<f64>>| true,
        };
        let err =
            levenberg_marquardt(&problem, DVector::zeros(2), &LmOptions::default()).unwrap_err();
        assert_eq!(
            err,
            LsqError::Underdetermined {
                residuals: 1,
                params: 2
            }
        );
    }
}
