//! The spot check of the grid tracker's centroid: whether a bright spot touches a
//! marker (see the module doc of [`super`]), from the rim's profile all round, the pull
//! of the light above it and, for a blurred rim, the rim's own fitted centre.

use std::f64::consts::PI;

use nalgebra::{Vector2, Vector3};

use super::{NearPixel, Outline, WINDOW_PX, median_f32};

/// Where a spot's pull on the centroid is measured (px beyond the marker's outline):
/// from where a sharp rim covers little of a pixel (and the outline, which ignores the
/// lens, is still close) to the window's edge. A spot further out does not pull.
const SPOT_ZONE_PX: (f64, f64) = (0.5, WINDOW_PX);

/// Grey levels above the rim's profile by more than this many times the background
/// noise count as a spot's light.
const SPOT_NOISE_SIGMAS: f64 = 3.0;

/// Whether a bright spot touches the marker whose `near` pixels are given. Pixels from
/// [`PULL_FROM_PX`] to the window's edge are grouped by their distance beyond the
/// outline in quarter-pixel bands; a clean marker's blurred rim is the same all round,
/// so each band's median is its profile (straight between the bands' middles). A spot
/// is there when a pixel beyond [`SPOT_ZONE_PX`]'s start stands above the profile by
/// [`SPOT_CORE_CONTRAST`] of the marker's contrast (and 6 σ of the background noise,
/// from `ring`) — the core of a spot at the rim —, when what stands above it there by
/// 3 σ pulls the centroid by more than `max_shift_px` (that light's weight times its
/// offset over the marker's `weight`, its summed grey levels over the background), or
/// when the rim's own centre — a [`BlurredEdge`] fitted to the band medians, laid on
/// the pixels up to [`RIM_FIT_TO_PX`] by a robust (Tukey) shift — lies further than
/// `max_shift_px`, and 3 σ of that fit, from the centroid this pass ends at (`update`
/// from the centre the pixels were placed about).
pub(super) fn spot_beside(
    near: &[NearPixel],
    outline: &Outline,
    (background, weight): (f64, f64),
    update: Vector2<f64>,
    ring: &[f32],
    max_shift_px: f64,
) -> bool {
    let bands_n = ((WINDOW_PX - PULL_FROM_PX) / SPOT_BAND_PX).ceil() as usize;
    let mut bands: Vec<Vec<f32>> = vec![Vec::new(); bands_n];
    let mut interior = Vec::new();
    for p in near {
        if p.beyond_px < -1.5 {
            interior.push(p.value);
        }
        if (PULL_FROM_PX..WINDOW_PX).contains(&p.beyond_px) {
            let band = (((p.beyond_px - PULL_FROM_PX) / SPOT_BAND_PX) as usize).min(bands_n - 1);
            bands[band].push(p.value);
        }
    }
    let mut deviations: Vec<f32> = ring
        .iter()
        .map(|v| (*v as f64 - background).abs() as f32)
        .collect();
    let noise = 1.4826 * median_f32(&mut deviations) as f64;
    // The marker's contrast: its interior's median, or for a marker too small to have
    // an interior, its mean over the outline.
    let contrast = if interior.is_empty() {
        weight / outline.area_px
    } else {
        median_f32(&mut interior) as f64 - background
    };
    // The rim's profile: each band's median at its middle, straight between them, so
    // that a steep rim's pixels are compared at their own distance.
    let knots: Vec<(f64, f64)> = bands
        .iter_mut()
        .enumerate()
        .filter(|(_, b)| !b.is_empty())
        .map(|(k, b)| {
            let at = PULL_FROM_PX + (k as f64 + 0.5) * SPOT_BAND_PX;
            (at, median_f32(b) as f64)
        })
        .collect();
    if knots.is_empty() {
        return false;
    }
    let profile = |x: f64| -> f64 {
        let k = knots.partition_point(|(at, _)| *at < x);
        match k {
            0 => knots[0].1,
            k if k == knots.len() => knots[k - 1].1,
            k => {
                let ((a, va), (b, vb)) = (knots[k - 1], knots[k]);
                va + (vb - va) * (x - a) / (b - a)
            }
        }
    };
    let core = (SPOT_CORE_CONTRAST * contrast).max(2.0 * SPOT_NOISE_SIGMAS * noise);
    let rim: Vec<&NearPixel> = near
        .iter()
        .filter(|p| (PULL_FROM_PX..WINDOW_PX).contains(&p.beyond_px))
        .collect();
    // A spot's core beside the rim, or the light above the profile pulling the
    // centroid (measured about the centroid, which that light has moved already).
    let mut pull = Vector2::zeros();
    for p in rim.iter().filter(|p| p.beyond_px >= SPOT_ZONE_PX.0) {
        let excess = p.value as f64 - profile(p.beyond_px);
        if excess > core {
            return true;
        }
        if excess > SPOT_NOISE_SIGMAS * noise {
            pull += excess * p.offset;
        }
    }
    if pull.norm() / weight > max_shift_px {
        return true;
    }
    // The rim's own centre: the shift that best lays the pixels on the profile,
    // robustly (Tukey), so that a spot's light does not move it; the centroid, which
    // sums that light, is pulled from it by what the spot adds.
    // The profile as a blurred edge fitted to the band medians: smooth where the
    // medians are a quarter pixel apart across a sharp rim.
    let Some(edge) = BlurredEdge::fit(&knots, background, contrast) else {
        return false;
    };
    if edge.sigma_px < RIM_FIT_FROM_BLUR_PX {
        return false;
    }
    let profile = |x: f64| edge.value(x);
    let slope = |x: f64| edge.slope(x);
    let mut shift = Vector2::zeros();
    let mut residuals: Vec<f32> = Vec::with_capacity(rim.len());
    // The fit's covariance of the shift (px²), from the robust residual scale.
    let mut covariance = nalgebra::Matrix2::zeros();
    for _ in 0..4 {
        let placed: Vec<(f64, Vector2<f64>)> = rim
            .iter()
            .filter(|p| p.beyond_px < RIM_FIT_TO_PX)
            .map(|p| {
                let d = p.offset - shift;
                let b = outline.beyond(d);
                let normal = d.try_normalize(1e-9).unwrap_or_else(Vector2::zeros);
                (p.value as f64 - profile(b), normal * slope(b))
            })
            .collect();
        residuals.clear();
        residuals.extend(placed.iter().map(|(r, _)| r.abs() as f32));
        let scale = (1.4826 * median_f32(&mut residuals) as f64)
            .max(noise)
            .max(1e-6);
        let (mut jtj, mut jtr) = (nalgebra::Matrix2::zeros(), Vector2::zeros());
        for (r, j) in &placed {
            let u = r / (4.685 * scale);
            let w = if u.abs() < 1.0 {
                (1.0 - u * u).powi(2)
            } else {
                0.0
            };
            jtj += w * j * j.transpose();
            jtr += w * j * *r;
        }
        // d(value)/d(shift) = −slope · normal: the step is +(JᵀJ)⁻¹ Jᵀr.
        let Some(inverse) = jtj.try_inverse() else {
            return false;
        };
        covariance = inverse * (scale * scale);
        let step = inverse * jtr;
        shift -= step;
        if step.norm() < 1e-4 {
            break;
        }
    }
    // Beyond the bound, and beyond what the rim's own noise and shape explain (3 σ
    // along the shift: a sharp rim's profile is coarser than its pixels).
    // Against the centroid this pass ends at (`update` from the centre the pixels were
    // placed by).
    let apart = shift - update;
    let along = apart.try_normalize(1e-12).unwrap_or_else(Vector2::zeros);
    let sigma = (along.transpose() * covariance * along)[(0, 0)]
        .max(0.0)
        .sqrt();
    apart.norm() > max_shift_px.max(3.0 * sigma)
}

/// A marker's rim across its outline: background + contrast · ½ erfc((x − at)/(√2 σ)),
/// x the distance beyond the outline (px).
#[derive(Debug, Clone, Copy)]
struct BlurredEdge {
    background: f64,
    contrast: f64,
    at_px: f64,
    sigma_px: f64,
}

impl BlurredEdge {
    /// Least squares (Gauss–Newton, damped) of `at`, σ and the contrast to the
    /// profile's (distance, grey level) knots, the background held.
    fn fit(knots: &[(f64, f64)], background: f64, contrast: f64) -> Option<Self> {
        if knots.len() < 4 || !(contrast.abs() > 0.0) {
            return None;
        }
        let mut e = Self {
            background,
            contrast,
            at_px: 0.0,
            sigma_px: 0.7,
        };
        for _ in 0..20 {
            let (mut jtj, mut jtr) = (nalgebra::Matrix3::zeros(), Vector3::zeros());
            for &(x, v) in knots {
                let z = (x - e.at_px) / e.sigma_px;
                let (tail, density) = (upper_tail(z), (-0.5 * z * z).exp() / (2.0 * PI).sqrt());
                let j = Vector3::new(
                    tail,
                    e.contrast * density / e.sigma_px,
                    e.contrast * density * z / e.sigma_px,
                );
                jtj += j * j.transpose();
                jtr += j * (v - e.value(x));
            }
            jtj += nalgebra::Matrix3::from_diagonal(&jtj.diagonal()) * 1e-3;
            let step = jtj.try_inverse()? * jtr;
            e.contrast += step.x;
            e.at_px = (e.at_px + step.y).clamp(-1.5, 1.5);
            e.sigma_px = (e.sigma_px + step.z).clamp(0.15, 3.0);
            if step.norm() < 1e-6 * e.contrast.abs().max(1.0) {
                break;
            }
        }
        e.contrast.is_finite().then_some(e)
    }

    fn value(&self, x: f64) -> f64 {
        self.background + self.contrast * upper_tail((x - self.at_px) / self.sigma_px)
    }

    /// d(value)/dx.
    fn slope(&self, x: f64) -> f64 {
        let z = (x - self.at_px) / self.sigma_px;
        -self.contrast * (-0.5 * z * z).exp() / ((2.0 * PI).sqrt() * self.sigma_px)
    }
}

/// The standard normal's upper tail ½ erfc(z/√2) (Abramowitz & Stegun 7.1.26, error
/// below 10⁻⁷).
fn upper_tail(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erfc = poly * (-x * x).exp();
    if z >= 0.0 {
        0.5 * erfc
    } else {
        1.0 - 0.5 * erfc
    }
}

/// The spot check's pull is summed from this far beyond the outline (px; negative:
/// inside) to the window's edge: a blurred spot's light under the rim pulls as well.
const PULL_FROM_PX: f64 = -1.5;

/// The rim's centre is fitted to the pixels up to this far beyond the outline (px):
/// the steep part of the rim, which a blurred spot's tail reaches least.
const RIM_FIT_TO_PX: f64 = 0.5;

/// The rim's centre is fitted only where its edge is blurred by at least this σ (px):
/// a sharper rim keeps a spot's light beyond it, where the pull is measured.
const RIM_FIT_FROM_BLUR_PX: f64 = 0.75;

/// Width of the bands whose medians make the rim's profile (px).
const SPOT_BAND_PX: f64 = 0.25;

/// A pixel beside a marker's rim brighter than the rim's profile there by this
/// fraction of the marker's contrast is a spot's core: the blurred tail of a spot
/// 2 px clear of the rim stays below it, a spot touching the rim does not.
const SPOT_CORE_CONTRAST: f64 = 0.25;
