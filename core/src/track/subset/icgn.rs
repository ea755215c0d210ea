//! Inverse-compositional Gauss–Newton (IC-GN) on one subset with the zero-normalised
//! sum of squared differences (ZNSSD, Pan 2013): the reference subset's values, its
//! steepest-descent terms and the Hessian are fixed, so an iteration only samples the
//! current frame (cubic B-spline) at the warped subset and accumulates one vector.
//! The criterion's affine invariance in grey level (offset and gain) is what makes it
//! robust to lighting; ZNCC = 1 − ZNSSD / 2 is reported.

use nalgebra::{SMatrix, SVector, Vector2};

use super::shape::Warp;
use super::{Criterion, SubsetStatus};
use crate::imgproc::GrayImage;
use crate::imgproc::bspline::BSplineImage;

/// A reference image at one scale with the gradient of its interpolant at every pixel.
#[derive(Debug, Clone)]
pub(super) struct RefLevel {
    pub values: GrayImage,
    pub gx: GrayImage,
    pub gy: GrayImage,
}

impl RefLevel {
    pub fn new(values: GrayImage) -> Self {
        let (gx, gy) = BSplineImage::new(&values.view()).pixel_gradients();
        Self { values, gx, gy }
    }
}

/// A reference subset: the pixels of a w × h window around the pixel nearest the
/// centre; Δ is measured from the exact centre.
#[derive(Debug, Clone, Copy)]
pub(super) struct Template {
    /// The subset's centre (px of its level).
    pub centre: Vector2<f64>,
    /// Its top-left pixel.
    pub x0: usize,
    pub y0: usize,
    /// Width and height (px).
    pub w: usize,
    pub h: usize,
    /// Δ of the top-left pixel (px).
    pub dx0: f64,
    pub dy0: f64,
    /// Mean grey level and √Σ(f − f̄)².
    pub mean: f64,
    pub norm: f64,
}

impl Template {
    /// The subset of `size` around `centre`: `LeftFrame` when it leaves the area where
    /// gradients exist, `NoTexture` when its standard deviation is below `min_std`.
    pub fn new(
        level: &RefLevel,
        centre: Vector2<f64>,
        size: (usize, usize),
        min_std: f64,
    ) -> Result<Self, SubsetStatus> {
        let (w, h) = size;
        let (cx, cy) = (centre.x.round(), centre.y.round());
        let (x0, y0) = (cx - (w / 2) as f64, cy - (h / 2) as f64);
        let (iw, ih) = (level.values.width() as f64, level.values.height() as f64);
        if !(x0 >= 1.0 && y0 >= 1.0 && x0 + (w as f64) < iw - 2.0 && y0 + (h as f64) < ih - 2.0) {
            return Err(SubsetStatus::LeftFrame);
        }
        let (x0, y0) = (x0 as usize, y0 as usize);
        let (mut sum, mut sum2) = (0.0f64, 0.0f64);
        for y in y0..y0 + h {
            for &v in &level.values.view().row(y)[x0..x0 + w] {
                sum += v as f64;
                sum2 += (v as f64) * (v as f64);
            }
        }
        let n = (w * h) as f64;
        let mean = sum / n;
        let norm = (sum2 - n * mean * mean).max(0.0).sqrt();
        if !(norm / n.sqrt() >= min_std) {
            return Err(SubsetStatus::NoTexture);
        }
        Ok(Self {
            centre,
            x0,
            y0,
            w,
            h,
            dx0: x0 as f64 - centre.x,
            dy0: y0 as f64 - centre.y,
            mean,
            norm,
        })
    }
}

/// The steepest-descent row ∇f · ∂W/∂p of a pixel for a shape of N parameters.
#[inline(always)]
fn steepest<const N: usize>(gx: f64, gy: f64, dx: f64, dy: f64) -> SVector<f64, N> {
    let mut s = SVector::<f64, N>::zeros();
    match N {
        2 => {
            s[0] = gx;
            s[1] = gy;
        }
        6 => {
            s[0] = gx;
            s[1] = gx * dx;
            s[2] = gx * dy;
            s[3] = gy;
            s[4] = gy * dx;
            s[5] = gy * dy;
        }
        _ => {
            let (xx, xy, yy) = (0.5 * dx * dx, dx * dy, 0.5 * dy * dy);
            for (o, g) in [(0, gx), (6, gy)] {
                s[o] = g;
                s[o + 1] = g * dx;
                s[o + 2] = g * dy;
                s[o + 3] = g * xx;
                s[o + 4] = g * xy;
                s[o + 5] = g * yy;
            }
        }
    }
    s
}

/// What IC-GN keeps of a reference subset besides its pixels: the inverse of the
/// Gauss–Newton Hessian H = Σ sᵀs, and the sums Σ s and Σ s·(f − f̄) of the
/// steepest-descent rows s, which let an iteration make its update in one pass over
/// the frame (Σ s·e = Σ s·(f − f̄) − gain·(Σ s·g − ḡ·Σ s)).
#[derive(Debug, Clone, Copy)]
pub(super) struct Solver<const N: usize> {
    pub hinv: SMatrix<f64, N, N>,
    pub s_sum: SVector<f64, N>,
    pub sf_sum: SVector<f64, N>,
}

impl<const N: usize> Solver<N> {
    /// Values stored per subset by [`Self::store`].
    pub const STORED: usize = N * N + 2 * N;

    /// The solver of template `t`; None when H is singular (a subset whose texture
    /// cannot fix every parameter).
    pub fn new(level: &RefLevel, t: &Template) -> Option<Self> {
        let mut h = SMatrix::<f64, N, N>::zeros();
        let mut s_sum = SVector::<f64, N>::zeros();
        let mut sf_sum = SVector::<f64, N>::zeros();
        let (fv, gxv, gyv) = (level.values.view(), level.gx.view(), level.gy.view());
        for j in 0..t.h {
            let dy = t.dy0 + j as f64;
            let y = t.y0 + j;
            let (rf, rx, ry) = (&fv.row(y)[t.x0..], &gxv.row(y)[t.x0..], &gyv.row(y)[t.x0..]);
            for i in 0..t.w {
                let s = steepest::<N>(rx[i] as f64, ry[i] as f64, t.dx0 + i as f64, dy);
                h += s * s.transpose();
                s_sum += s;
                sf_sum += s * (rf[i] as f64 - t.mean);
            }
        }
        let hinv = h.cholesky()?.inverse();
        hinv.iter().all(|v| v.is_finite()).then_some(Self {
            hinv,
            s_sum,
            sf_sum,
        })
    }

    /// Writes the solver into `out` ([`Self::STORED`] values).
    pub fn store(&self, out: &mut [f64]) {
        out[..N * N].copy_from_slice(self.hinv.as_slice());
        out[N * N..N * N + N].copy_from_slice(self.s_sum.as_slice());
        out[N * N + N..Self::STORED].copy_from_slice(self.sf_sum.as_slice());
    }

    /// The solver written by [`Self::store`].
    pub fn load(stored: &[f64]) -> Self {
        Self {
            hinv: SMatrix::from_column_slice(&stored[..N * N]),
            s_sum: SVector::from_column_slice(&stored[N * N..N * N + N]),
            sf_sum: SVector::from_column_slice(&stored[N * N + N..Self::STORED]),
        }
    }
}

/// One subset's fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The warp reached.
    pub warp: Warp,
    /// ZNCC at it.
    pub zncc: f64,
    /// Iterations made.
    pub iterations: u32,
    /// 1σ uncertainty of the centre's position along its least certain direction
    /// (px): the residual's variance through the inverse Hessian (NaN before a fit).
    pub sigma_px: f64,
    /// Converged (`Ok`) or why not; the ZNCC threshold is the caller's.
    pub status: SubsetStatus,
}

impl Fit {
    /// No fit made: `status` says why.
    pub fn none(warp: Warp, status: SubsetStatus) -> Self {
        Self {
            warp,
            zncc: 0.0,
            iterations: 0,
            sigma_px: f64::NAN,
            status,
        }
    }
}

/// Iteration limits and criterion of [`solve`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Limits {
    /// What the fit minimises.
    pub criterion: Criterion,
    pub max_iterations: usize,
    /// Convergence: the update's norm, deformation terms scaled by the half-size (px).
    pub tolerance_px: f64,
    /// Divergence: the centre moved further than this from the start (px).
    pub max_travel_px: f64,
}

/// IC-GN from `start` on the template `t` of `level` into `target`: one pass over the
/// frame per iteration, nothing allocated.
pub(super) fn solve<const N: usize>(
    level: &RefLevel,
    t: &Template,
    solver: &Solver<N>,
    target: &BSplineImage,
    start: Warp,
    limits: Limits,
) -> Fit {
    let n = (t.w * t.h) as f64;
    let (fv, gxv, gyv) = (level.values.view(), level.gx.view(), level.gy.view());
    let half = 0.5 * t.w.max(t.h) as f64;
    let mut warp = Warp::from_active::<N>(&start.active::<N>());
    let mut zncc = 0.0;
    let mut sigma_px = f64::NAN;
    let (iu, iv) = (0, N / 2);
    let h = &solver.hinv;
    let largest = nalgebra::Matrix2::new(h[(iu, iu)], h[(iu, iv)], h[(iv, iu)], h[(iv, iv)])
        .symmetric_eigenvalues()
        .max();
    let mut row_buf = [0.0f32; ROW_MAX];
    for iteration in 1..=limits.max_iterations {
        let done = |warp: Warp, zncc: f64, sigma_px: f64, status: SubsetStatus| Fit {
            warp,
            zncc,
            iterations: iteration as u32,
            sigma_px,
            status,
        };
        // One pass: Σg, Σg², Σ(f − f̄)·g and Σ s·g over the warped subset.
        let (mut sg, mut sgg, mut sfg) = (0.0f64, 0.0f64, 0.0f64);
        let mut ssg = SVector::<f64, N>::zeros();
        let offset = t.mean as f32;
        let p = &warp.p;
        // Along a row the first-order shapes move by a constant step.
        let (step_x, step_y) = (1.0 + p[1], p[7]);
        for j in 0..t.h {
            let dy = t.dy0 + j as f64;
            let y = t.y0 + j;
            let (rf, rx, ry) = (
                &fv.row(y)[t.x0..t.x0 + t.w],
                &gxv.row(y)[t.x0..t.x0 + t.w],
                &gyv.row(y)[t.x0..t.x0 + t.w],
            );
            let first = warp.displacement_at(t.dx0, dy);
            let (x0, y0) = (t.centre.x + t.dx0 + first.x, t.centre.y + dy + first.y);
            let (xl, yl) = if N == 12 {
                let d = warp.displacement_at(t.dx0 + (t.w - 1) as f64, dy);
                (
                    t.centre.x + t.dx0 + (t.w - 1) as f64 + d.x,
                    t.centre.y + dy + d.y,
                )
            } else {
                (
                    x0 + (t.w - 1) as f64 * step_x,
                    y0 + (t.w - 1) as f64 * step_y,
                )
            };
            // The row's ends in the frame: a straight row (or a gentle parabola whose
            // ends and centre are checked) lies in it when they are.
            if !(target.contains(x0, y0) && target.contains(xl, yl)) {
                return done(warp, zncc, sigma_px, SubsetStatus::LeftFrame);
            }
            let mut row_sg = 0.0f32;
            let mut row_sgg = 0.0f32;
            let mut row_sfg = 0.0f32;
            // The first-order rows of Σ s·g: Σ gx·g, Σ gx·g·Δx, Σ gy·g, Σ gy·g·Δx (the
            // Δy terms are these times the row's Δy).
            let (mut ax, mut axx, mut ay, mut ayx) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
            if N == 2 && t.w <= ROW_MAX {
                let g_row = &mut row_buf[..t.w];
                target.sample_row(x0, y0, g_row);
                let g_row = &*g_row;
                let [sg_, sgg_, sfg_, ax_, ay_] = translation_row_sums(g_row, rf, rx, ry, offset);
                sg += sg_ as f64;
                sgg += sgg_ as f64;
                sfg += sfg_ as f64;
                ssg[0] += ax_ as f64;
                ssg[1] += ay_ as f64;
                continue;
            }
            for i in 0..t.w {
                let dx = t.dx0 + i as f64;
                let (x, y) = if N == 12 {
                    let d = warp.displacement_at(dx, dy);
                    let (x, y) = (t.centre.x + dx + d.x, t.centre.y + dy + d.y);
                    if !target.contains(x, y) {
                        return done(warp, zncc, sigma_px, SubsetStatus::LeftFrame);
                    }
                    (x, y)
                } else {
                    (x0 + i as f64 * step_x, y0 + i as f64 * step_y)
                };
                // About the reference's mean: no cancellation in Σg² at 16 bits.
                let g = target.sample_unchecked(x, y) - offset;
                row_sg += g;
                row_sgg += g * g;
                row_sfg += (rf[i] - offset) * g;
                if N == 12 {
                    ssg += steepest::<N>(rx[i] as f64, ry[i] as f64, dx, dy) * g as f64;
                } else {
                    let (gx, gy, dxf) = (rx[i] * g, ry[i] * g, dx as f32);
                    ax += gx;
                    axx += gx * dxf;
                    ay += gy;
                    ayx += gy * dxf;
                }
            }
            match N {
                2 => {
                    ssg[0] += ax as f64;
                    ssg[1] += ay as f64;
                }
                6 => {
                    let (ax, ay) = (ax as f64, ay as f64);
                    ssg[0] += ax;
                    ssg[1] += axx as f64;
                    ssg[2] += ax * dy;
                    ssg[3] += ay;
                    ssg[4] += ayx as f64;
                    ssg[5] += ay * dy;
                }
                _ => {}
            }
            sg += row_sg as f64;
            sgg += row_sgg as f64;
            sfg += row_sfg as f64;
        }
        // ḡ about the offset: Σ s·(g − ḡ) and Σ (g − ḡ)² do not depend on it.
        let mean = sg / n;
        let norm = (sgg - n * mean * mean).max(0.0).sqrt();
        if !(norm > 1e-9 * t.norm.max(1.0)) {
            return done(warp, 0.0, sigma_px, SubsetStatus::NoTexture);
        }
        zncc = sfg / (t.norm * norm);
        let dof = (n as usize).saturating_sub(N).max(1) as f64;
        let b = match limits.criterion {
            Criterion::Zncc => {
                let znssd = 2.0 * t.norm * t.norm * (1.0 - zncc).max(0.0);
                sigma_px = (znssd / dof * largest).sqrt();
                solver.sf_sum - (ssg - solver.s_sum * mean) * (t.norm / norm)
            }
            Criterion::Ssd => {
                // Σ(g − f)², both about the reference's mean.
                let ssd = (sgg - 2.0 * sfg + t.norm * t.norm).max(0.0);
                sigma_px = (ssd / dof * largest).sqrt();
                solver.sf_sum - ssg
            }
        };
        let step = -(solver.hinv * b);
        let Some(next) = warp.compose_inverse(&Warp::from_active::<N>(&step)) else {
            return done(warp, zncc, sigma_px, SubsetStatus::Diverged);
        };
        warp = next;
        if (warp.displacement() - start.displacement()).norm() > limits.max_travel_px {
            return done(warp, zncc, sigma_px, SubsetStatus::Diverged);
        }
        if step_norm::<N>(&step, half) < limits.tolerance_px {
            return done(warp, zncc, sigma_px, SubsetStatus::Ok);
        }
    }
    Fit {
        warp,
        zncc,
        iterations: limits.max_iterations as u32,
        sigma_px,
        status: SubsetStatus::Diverged,
    }
}

/// Widest subset whose rows the translation fit samples as shifted rows.
const ROW_MAX: usize = 256;

/// One row of a translation fit: Σg, Σg², Σ(f − o)·g, Σ gx·g, Σ gy·g for the warped
/// values `g_row` less `offset`, the reference `rf` and its gradients `rx`, `ry`; in
/// eight lanes, so that the compiler can vectorise what a strict float order forbids.
fn translation_row_sums(
    g_row: &[f32],
    rf: &[f32],
    rx: &[f32],
    ry: &[f32],
    offset: f32,
) -> [f32; 5] {
    const L: usize = 8;
    let mut acc = [[0.0f32; L]; 5];
    let add = |acc: &mut [[f32; L]; 5], l: usize, g: f32, f: f32, x: f32, y: f32| {
        let g = g - offset;
        acc[0][l] += g;
        acc[1][l] += g * g;
        acc[2][l] += (f - offset) * g;
        acc[3][l] += x * g;
        acc[4][l] += y * g;
    };
    let chunks = g_row
        .chunks_exact(L)
        .zip(rf.chunks_exact(L))
        .zip(rx.chunks_exact(L).zip(ry.chunks_exact(L)));
    for ((g, f), (x, y)) in chunks {
        for l in 0..L {
            add(&mut acc, l, g[l], f[l], x[l], y[l]);
        }
    }
    let whole = g_row.len() - g_row.len() % L;
    for (l, i) in (whole..g_row.len()).enumerate() {
        add(&mut acc, l, g_row[i], rf[i], rx[i], ry[i]);
    }
    acc.map(|a| a.iter().sum())
}

/// The update's size in px at the subset's edge: translations as they are, gradients
/// times the half-size, second derivatives times half its square.
fn step_norm<const N: usize>(step: &SVector<f64, N>, half: f64) -> f64 {
    let scale = |k: usize| -> f64 {
        match (N, k % if N == 2 { 1 } else { N / 2 }) {
            (2, _) | (_, 0) => 1.0,
            (_, 1 | 2) => half,
            _ => 0.5 * half * half,
        }
    };
    step.iter()
        .enumerate()
        .map(|(k, v)| (v * scale(k)).powi(2))
        .sum::<f64>()
        .sqrt()
}
