//! The passes over the points that build and solve the damped normal equations:
//! linearisation, the Schur complement into fixed-size camera blocks, the dense
//! Cholesky of the reduced camera system, the back-substitution fused with the cost of
//! the trial step, and the covariances at the solution.

use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector2, Vector3};
use rayon::prelude::*;

use super::{
    BundleMode, BundleModel, BundleOptions, BundleProblem, Loss, Observation, PointCovariance,
};

/// Points handled by one parallel work unit.
const POINTS_PER_CHUNK: usize = 2048;
/// Bounds of the diagonal used for damping (as in Ceres), so that blocks with no
/// information still get a finite, positive damping.
const MIN_DIAGONAL: f64 = 1e-6;
const MAX_DIAGONAL: f64 = 1e32;

/// Observation indices grouped by point (compressed rows).
pub(super) struct PointIndex {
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
pub(super) fn camera_offsets<const C: usize>(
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
pub(super) struct BlockSystem<const C: usize> {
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
pub(super) struct ReducedSystem {
    pub(super) s: DMatrix<f64>,
    pub(super) b: DVector<f64>,
    pub(super) grad: DVector<f64>,
    pub(super) damping: DVector<f64>,
    pub(super) point_grad_max: f64,
}

/// Linearised contribution of one observation.
pub(super) struct Linearised<const C: usize> {
    /// Index of the camera among the free cameras.
    block: Option<usize>,
    jc: SMatrix<f64, 2, C>,
    r: Vector2<f64>,
    w: f64,
    /// W_kj = w·Jcᵀ·Jp (C×3), the camera–point coupling.
    w_cp: SMatrix<f64, C, 3>,
}

/// Evaluates the whole cost `½Σρ + ½Σ prior` at the given parameters.
pub(super) fn total_cost<const C: usize, M: BundleModel<C>>(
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

pub(super) struct ReducedSolution {
    pub(super) delta: DVector<f64>,
    pub(super) predicted: f64,
}

/// Solves the damped reduced system; returns the camera step, the camera part of the
/// predicted reduction and the largest scaled gradient entry of the whole problem.
pub(super) fn solve_reduced(system: ReducedSystem, n_red: usize) -> Option<(ReducedSolution, f64)> {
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

pub(super) struct StepOutcome {
    pub(super) predicted: f64,
    pub(super) step_norm2: f64,
    /// Cost at the trial parameters; None where the model is undefined there.
    pub(super) cost: Option<f64>,
}

/// Everything a pass over the points needs.
pub(super) struct Context<'a, const C: usize, M: BundleModel<C>> {
    pub(super) model: &'a M,
    pub(super) problem: &'a BundleProblem<C>,
    pub(super) prepared: &'a [M::Prepared],
    pub(super) structure: &'a Structure,
    pub(super) options: &'a BundleOptions,
}

/// What stays fixed during a solve: which observations belong to which point, where
/// each free camera's unknowns sit, the priors' centres and weights.
pub(super) struct Structure {
    pub(super) index: PointIndex,
    pub(super) offsets: Vec<Option<usize>>,
    pub(super) prior_of: Vec<Option<(Vector3<f64>, f64)>>,
    pub(super) points_free: bool,
    pub(super) n_red: usize,
}

impl Structure {
    pub(super) fn new<const C: usize>(problem: &BundleProblem<C>, mode: BundleMode) -> Self {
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

pub(super) fn damped(v: &Matrix3<f64>, lambda: f64) -> Matrix3<f64> {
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
    pub(super) fn reduced_system(&self, lambda: f64) -> Option<ReducedSystem> {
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
    pub(super) fn step_points_and_cost(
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
    pub(super) fn point_covariances(&self, factor: f64) -> Option<Vec<Option<PointCovariance>>> {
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
