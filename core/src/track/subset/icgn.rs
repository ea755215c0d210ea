//! Inverse-compositional Gauss–Newton (IC-GN) on one subset with the zero-normalised
//! sum of squared differences (ZNSSD, Pan 2013): the reference subset's values, its
//! steepest-descent terms and the Hessian are fixed, so an iteration only samples the
//! current frame (cubic B-spline) at the warped subset and accumulates one vector.
//! The criterion's affine invariance in grey level (offset and gain) is what makes it
//! robust to lighting; ZNCC = 1 − ZNSSD / 2 is reported.

use nalgebra::{SMatrix, SVector, Vector2};

use super::SubsetStatus;
use super::shape::Warp;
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

/// The inverse of the subset's Gauss–Newton Hessian Σ sᵀs; None when it is singular
/// (a subset whose texture cannot fix every parameter).
pub(super) fn inverse_hessian<const N: usize>(
    level: &RefLevel,
    t: &Template,
) -> Option<SMatrix<f64, N, N>> {
    let mut h = SMatrix::<f64, N, N>::zeros();
    let (gxv, gyv) = (level.gx.view(), level.gy.view());
    for j in 0..t.h {
        let dy = t.dy0 + j as f64;
        let (rx, ry) = (&gxv.row(t.y0 + j)[t.x0..], &gyv.row(t.y0 + j)[t.x0..]);
        for i in 0..t.w {
            let s = steepest::<N>(rx[i] as f64, ry[i] as f64, t.dx0 + i as f64, dy);
            h += s * s.transpose();
        }
    }
    // Scale-free conditioning: a Hessian whose diagonal spans more than 1e14 is singular.
    let chol = h.cholesky()?;
    let inv = chol.inverse();
    inv.iter().all(|v| v.is_finite()).then_some(inv)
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

/// Iteration limits of [`solve`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Limits {
    pub max_iterations: usize,
    /// Convergence: the update's norm, deformation terms scaled by the half-size (px).
    pub tolerance_px: f64,
    /// Divergence: the centre moved further than this from the start (px).
    pub max_travel_px: f64,
}

/// IC-GN from `start` on the template `t` of `level` into `target`; `g` is a scratch
/// buffer (reused so that the inner loop allocates nothing).
pub(super) fn solve<const N: usize>(
    level: &RefLevel,
    t: &Template,
    hinv: &SMatrix<f64, N, N>,
    target: &BSplineImage,
    start: Warp,
    limits: Limits,
    g: &mut Vec<f32>,
) -> Fit {
    let n = t.w * t.h;
    g.clear();
    g.resize(n, 0.0);
    let (fv, gxv, gyv) = (level.values.view(), level.gx.view(), level.gy.view());
    let half = 0.5 * t.w.max(t.h) as f64;
    let mut warp = Warp::from_active::<N>(&start.active::<N>());
    let mut zncc = 0.0;
    let mut sigma_px = f64::NAN;
    let (iu, iv) = (0, N / 2);
    let uv = nalgebra::Matrix2::new(
        hinv[(iu, iu)],
        hinv[(iu, iv)],
        hinv[(iv, iu)],
        hinv[(iv, iv)],
    );
    let largest = uv.symmetric_eigenvalues().max();
    for iteration in 1..=limits.max_iterations {
        let done = |warp: Warp, zncc: f64, sigma_px: f64, status: SubsetStatus| Fit {
            warp,
            zncc,
            iterations: iteration as u32,
            sigma_px,
            status,
        };
        // Sample the current frame at the warped subset.
        let (mut sum, mut sum2) = (0.0f64, 0.0f64);
        for j in 0..t.h {
            let dy = t.dy0 + j as f64;
            let row = &mut g[j * t.w..(j + 1) * t.w];
            for (i, gi) in row.iter_mut().enumerate() {
                let dx = t.dx0 + i as f64;
                let d = warp.displacement_at(dx, dy);
                let (x, y) = (t.centre.x + dx + d.x, t.centre.y + dy + d.y);
                if !target.contains(x, y) {
                    return done(warp, zncc, sigma_px, SubsetStatus::LeftFrame);
                }
                let v = target.sample_unchecked(x, y);
                *gi = v;
                sum += v as f64;
                sum2 += (v as f64) * (v as f64);
            }
        }
        let mean = sum / n as f64;
        let norm = (sum2 - n as f64 * mean * mean).max(0.0).sqrt();
        if !(norm > 1e-9 * t.norm.max(1.0)) {
            return done(warp, 0.0, sigma_px, SubsetStatus::NoTexture);
        }
        let gain = t.norm / norm;
        let mut b = SVector::<f64, N>::zeros();
        let mut znssd = 0.0;
        for j in 0..t.h {
            let dy = t.dy0 + j as f64;
            let y = t.y0 + j;
            let (rf, rx, ry) = (
                &fv.row(y)[t.x0..t.x0 + t.w],
                &gxv.row(y)[t.x0..t.x0 + t.w],
                &gyv.row(y)[t.x0..t.x0 + t.w],
            );
            let gr = &g[j * t.w..(j + 1) * t.w];
            for i in 0..t.w {
                let e = (rf[i] as f64 - t.mean) - gain * (gr[i] as f64 - mean);
                znssd += e * e;
                b += steepest::<N>(rx[i] as f64, ry[i] as f64, t.dx0 + i as f64, dy) * e;
            }
        }
        zncc = 1.0 - 0.5 * znssd / (t.norm * t.norm);
        sigma_px = (znssd / (n.saturating_sub(N).max(1)) as f64 * largest).sqrt();
        let step = -(hinv * b);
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
