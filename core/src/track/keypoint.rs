//! Keypoint tracking for natural features (ARCHITECTURE.md, method 5): pyramidal
//! Lucas–Kanade for a translation, in the inverse compositional form (the template's
//! gradients and Hessian are computed once, in the reference frame), against a fixed
//! reference so the track does not drift; bicubic (default) or bilinear sampling of
//! the current frame; a forward–backward check (the current patch aligned back onto the
//! reference must land where it started); a per-frame quality (the NCC of the
//! template and the aligned patch) and a lost flag.
//!
//! Positions are pixels in the convention of [`crate::imgproc`]; a point's region of
//! interest (ROI) is centred on it.

use nalgebra::{Matrix2, Vector2};

use crate::imgproc::filter::{down, gaussian_blur, pyramid};
use crate::imgproc::sample::{bicubic, bilinear};
use crate::imgproc::{GrayImage, ImageView};

/// How the current frame is sampled between pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Bilinear.
    Bilinear,
    /// Bicubic convolution (Keys, a = −½).
    Bicubic,
}

/// Which image is resampled between pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resample {
    /// The current frame, against the reference template and its gradients
    /// (inverse compositional).
    Frame,
    /// The reference frame, against the current frame's pixels and their gradients
    /// (as pyIDI does): the current frame is never interpolated.
    Reference,
}

/// Settings of the keypoint tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeypointOptions {
    /// ROI width and height (px, odd).
    pub roi: (usize, usize),
    /// Pyramid levels (1 = full resolution only).
    pub levels: usize,
    /// Most Gauss–Newton iterations per level.
    pub max_iterations: usize,
    /// Stop when the update is below this (px).
    pub tolerance_px: f64,
    /// Sampling between pixels.
    pub interpolation: Interpolation,
    /// Which image is resampled at full resolution.
    pub resample: Resample,
    /// Largest forward–backward error before a point is lost (px).
    pub max_fb_error_px: f64,
    /// Smallest quality (NCC) before a point is lost.
    pub min_quality: f64,
    /// σ (px) of a Gaussian applied to the reference and every frame before tracking
    /// (0 = none): on sharp edges (a printed marker, no optical blur) it takes out
    /// most of the interpolation's sub-pixel bias.
    pub smoothing_px: f64,
}

impl Default for KeypointOptions {
    fn default() -> Self {
        Self {
            roi: (25, 25),
            levels: 3,
            max_iterations: 50,
            tolerance_px: 1e-8,
            interpolation: Interpolation::Bicubic,
            resample: Resample::Reference,
            max_fb_error_px: 0.1,
            min_quality: 0.8,
            smoothing_px: 0.0,
        }
    }
}

/// A keypoint tracker that cannot start.
#[derive(Debug, thiserror::Error)]
pub enum KeypointError {
    /// A point's ROI leaves the reference frame or has no texture.
    #[error("point {index} at ({u:.2}, {v:.2}) px: {what}")]
    Point {
        /// Index of the point.
        index: usize,
        /// Its position.
        u: f64,
        /// Its position.
        v: f64,
        /// What is wrong.
        what: String,
    },
    /// Bad settings.
    #[error("keypoint tracker: {what}")]
    Options {
        /// What is wrong.
        what: String,
    },
}

/// One point in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointTrack {
    /// Position (px); the last good one when lost.
    pub pixel: Vector2<f64>,
    /// NCC of the reference template and the aligned patch.
    pub quality: f64,
    /// Forward–backward error (px).
    pub fb_error_px: f64,
    /// The point failed the checks in this frame.
    pub lost: bool,
}

/// A template at one pyramid level: values, gradients and the inverse Hessian.
#[derive(Debug, Clone)]
struct LevelTemplate {
    centre: Vector2<f64>,
    values: Vec<f64>,
    gradients: Vec<Vector2<f64>>,
    inverse_hessian: Matrix2<f64>,
}

/// Offsets of the ROI's pixels from its centre.
fn roi_offsets(roi: (usize, usize)) -> Vec<Vector2<f64>> {
    let (hw, hh) = ((roi.0 / 2) as f64, (roi.1 / 2) as f64);
    (0..roi.1)
        .flat_map(|y| (0..roi.0).map(move |x| Vector2::new(x as f64 - hw, y as f64 - hh)))
        .collect()
}

impl LevelTemplate {
    fn new(img: &ImageView, centre: Vector2<f64>, offsets: &[Vector2<f64>]) -> Option<Self> {
        let sample = |p: Vector2<f64>| bicubic(img, p.x, p.y).map(f64::from);
        let mut values = Vec::with_capacity(offsets.len());
        let mut gradients = Vec::with_capacity(offsets.len());
        let mut h = Matrix2::zeros();
        for o in offsets {
            let p = centre + o;
            values.push(sample(p)?);
            let gx = 0.5 * (sample(p + Vector2::x())? - sample(p - Vector2::x())?);
            let gy = 0.5 * (sample(p + Vector2::y())? - sample(p - Vector2::y())?);
            let g = Vector2::new(gx, gy);
            h += g * g.transpose();
            gradients.push(g);
        }
        let inverse_hessian = h.try_inverse()?;
        (h.determinant() > 1e-9).then_some(Self {
            centre,
            values,
            gradients,
            inverse_hessian,
        })
    }

    /// The translation t (px) for which `img` around centre + t matches the template,
    /// from the start `t`; None when the patch leaves the image.
    fn align(
        &self,
        img: &ImageView,
        mut t: Vector2<f64>,
        offsets: &[Vector2<f64>],
        o: &KeypointOptions,
    ) -> Option<Vector2<f64>> {
        for _ in 0..o.max_iterations {
            let mut b = Vector2::zeros();
            for ((off, tv), g) in offsets.iter().zip(&self.values).zip(&self.gradients) {
                let p = self.centre + t + off;
                let v = match o.interpolation {
                    Interpolation::Bicubic => bicubic(img, p.x, p.y)?,
                    Interpolation::Bilinear => bilinear(img, p.x, p.y)?,
                } as f64;
                b += g * (v - tv);
            }
            let step = self.inverse_hessian * b;
            t -= step;
            if step.norm() < o.tolerance_px {
                break;
            }
        }
        Some(t)
    }

    /// NCC of the template and `img` around centre + t.
    fn quality(&self, img: &ImageView, t: Vector2<f64>, offsets: &[Vector2<f64>]) -> Option<f64> {
        let patch: Vec<f64> = offsets
            .iter()
            .map(|off| {
                let p = self.centre + t + off;
                bicubic(img, p.x, p.y).map(f64::from)
            })
            .collect::<Option<_>>()?;
        Some(ncc(&self.values, &patch))
    }
}

/// Refines translation `t` (px) of the point at `centre` in the reference so that the
/// reference resampled at x − t matches the current frame's pixels around the nearest
/// integer position; the gradients are the current frame's.
fn refine_on_reference(
    reference: &ImageView,
    frame: &ImageView,
    centre: Vector2<f64>,
    mut t: Vector2<f64>,
    offsets: &[Vector2<f64>],
    o: &KeypointOptions,
) -> Option<Vector2<f64>> {
    let at = (centre + t).map(f64::round);
    let pixel = |img: &ImageView, p: Vector2<f64>| -> Option<f64> {
        let (x, y) = (p.x as isize, p.y as isize);
        (x >= 0 && y >= 0 && (x as usize) < img.width() && (y as usize) < img.height())
            .then(|| img.get(x as usize, y as usize) as f64)
    };
    let mut values = Vec::with_capacity(offsets.len());
    let mut gradients = Vec::with_capacity(offsets.len());
    let mut h = Matrix2::zeros();
    for off in offsets {
        let p = at + off;
        values.push(pixel(frame, p)?);
        let g = Vector2::new(
            0.5 * (pixel(frame, p + Vector2::x())? - pixel(frame, p - Vector2::x())?),
            0.5 * (pixel(frame, p + Vector2::y())? - pixel(frame, p - Vector2::y())?),
        );
        h += g * g.transpose();
        gradients.push(g);
    }
    let hi = h.try_inverse()?;
    for _ in 0..o.max_iterations {
        let mut b = Vector2::zeros();
        for ((off, g), v) in offsets.iter().zip(&gradients).zip(&values) {
            let p = at + off - t;
            let r = match o.interpolation {
                Interpolation::Bicubic => bicubic(reference, p.x, p.y)?,
                Interpolation::Bilinear => bilinear(reference, p.x, p.y)?,
            } as f64;
            b += g * (r - v);
        }
        let step = hi * b;
        t += step;
        if step.norm() < o.tolerance_px {
            break;
        }
    }
    Some(t)
}

fn ncc(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += (x - ma) * (y - mb);
        aa += (x - ma) * (x - ma);
        bb += (y - mb) * (y - mb);
    }
    if aa > 0.0 && bb > 0.0 {
        ab / (aa * bb).sqrt()
    } else {
        0.0
    }
}

/// `img` blurred by a Gaussian of σ `sigma_px` (a copy when 0).
fn smooth(img: &ImageView, sigma_px: f64) -> GrayImage {
    if sigma_px > 0.0 {
        gaussian_blur(&img.to_image(), sigma_px)
    } else {
        img.to_image()
    }
}

/// One tracked point.
#[derive(Debug, Clone)]
struct Point {
    /// Templates per level, coarsest last.
    levels: Vec<LevelTemplate>,
    /// Current translation from the reference (level-0 px).
    translation: Vector2<f64>,
}

/// Tracks user-picked points through frames against the first frame.
#[derive(Debug, Clone)]
pub struct KeypointTracker {
    options: KeypointOptions,
    offsets: Vec<Vector2<f64>>,
    points: Vec<Point>,
    reference: GrayImage,
}

impl KeypointTracker {
    /// Templates of `points` (px) in the reference frame.
    pub fn new(
        reference: &ImageView,
        points: &[Vector2<f64>],
        options: KeypointOptions,
    ) -> Result<Self, KeypointError> {
        let (w, h) = options.roi;
        if w < 5 || h < 5 || w % 2 == 0 || h % 2 == 0 || options.levels == 0 {
            return Err(KeypointError::Options {
                what: format!(
                    "ROI {w}×{h} px must be odd and ≥ 5, levels ≥ 1 ({} given)",
                    options.levels
                ),
            });
        }
        if !(options.smoothing_px >= 0.0 && options.smoothing_px.is_finite()) {
            return Err(KeypointError::Options {
                what: format!("smoothing σ {} px must be ≥ 0", options.smoothing_px),
            });
        }
        let smoothed = smooth(reference, options.smoothing_px);
        let reference = &smoothed.view();
        let offsets = roi_offsets(options.roi);
        let pyr = pyramid(reference, options.levels);
        let mut tracked = Vec::new();
        for (index, p) in points.iter().enumerate() {
            let bad = |what: &str| KeypointError::Point {
                index,
                u: p.x,
                v: p.y,
                what: what.into(),
            };
            let mut levels = Vec::new();
            for (l, img) in pyr.iter().enumerate() {
                match LevelTemplate::new(&img.view(), down(*p, l), &offsets) {
                    Some(t) => levels.push(t),
                    None if l == 0 => {
                        return Err(bad("its ROI leaves the frame or has no texture"));
                    }
                    None => break,
                }
            }
            tracked.push(Point {
                levels,
                translation: Vector2::zeros(),
            });
        }
        Ok(Self {
            options,
            offsets,
            points: tracked,
            reference: reference.to_image(),
        })
    }

    /// Tracks every point into `frame`, starting from its last translation.
    pub fn track(&mut self, frame: &ImageView) -> Vec<PointTrack> {
        let o = self.options;
        let smoothed = smooth(frame, o.smoothing_px);
        let frame = &smoothed.view();
        let max_level = self
            .points
            .iter()
            .map(|p| p.levels.len())
            .max()
            .unwrap_or(1);
        let pyr = pyramid(frame, max_level);
        let reference = self.reference.view();
        let offsets = &self.offsets;
        self.points
            .iter_mut()
            .map(|point| {
                let mut t = point.translation;
                let mut ok = true;
                for l in (0..point.levels.len().min(pyr.len())).rev() {
                    let s = (1u32 << l) as f64;
                    match point.levels[l].align(&pyr[l].view(), t / s, offsets, &o) {
                        Some(tl) => t = tl * s,
                        None => {
                            ok = false;
                            break;
                        }
                    }
                }
                let base = &point.levels[0];
                if ok && o.resample == Resample::Reference {
                    match refine_on_reference(&reference, frame, base.centre, t, offsets, &o) {
                        Some(r) => t = r,
                        None => ok = false,
                    }
                }
                let quality = if ok {
                    base.quality(frame, t, offsets)
                } else {
                    None
                };
                // Backward: the current patch as template, aligned onto the reference.
                let fb = ok
                    .then(|| LevelTemplate::new(frame, base.centre + t, offsets))
                    .flatten()
                    .and_then(|back| back.align(&reference, -t, offsets, &o))
                    .map(|back| (back + t).norm());
                let lost = match (quality, fb) {
                    (Some(q), Some(e)) => q < o.min_quality || e > o.max_fb_error_px,
                    _ => true,
                };
                if !lost {
                    point.translation = t;
                }
                PointTrack {
                    pixel: base.centre + point.translation,
                    quality: quality.unwrap_or(0.0),
                    fb_error_px: fb.unwrap_or(f64::INFINITY),
                    lost,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth texture (well below Nyquist, so interpolation is nearly exact) shifted
    /// by (dx, dy) px.
    fn texture(w: usize, h: usize, dx: f64, dy: f64) -> GrayImage {
        GrayImage::from_fn(w, h, |x, y| {
            let (x, y) = (x as f64 - dx, y as f64 - dy);
            (1000.0
                + 300.0 * (0.31 * x + 0.17 * y).sin()
                + 200.0 * (0.23 * x - 0.27 * y).cos()
                + 150.0 * (0.08 * x + 0.29 * y).sin()) as f32
        })
    }

    #[test]
    fn recovers_sub_pixel_and_multi_pixel_shifts() {
        let reference = texture(160, 120, 0.0, 0.0);
        let points = [Vector2::new(60.0, 50.0), Vector2::new(100.0, 70.0)];
        let mut tracker =
            KeypointTracker::new(&reference.view(), &points, KeypointOptions::default()).unwrap();
        for (dx, dy) in [(0.037, -0.021), (1.6, 2.3), (5.2, -4.7)] {
            let frame = texture(160, 120, dx, dy);
            for (r, p) in tracker.track(&frame.view()).iter().zip(&points) {
                assert!(!r.lost, "shift ({dx}, {dy}): {r:?}");
                let d = r.pixel - p;
                assert!(
                    (d.x - dx).abs() < 2e-3 && (d.y - dy).abs() < 2e-3,
                    "({dx}, {dy}) → {d:?}"
                );
                assert!(r.quality > 0.99 && r.fb_error_px < 0.01);
            }
        }
    }

    #[test]
    fn a_point_whose_view_changes_is_lost_and_bad_points_are_refused() {
        let reference = texture(160, 120, 0.0, 0.0);
        let p = [Vector2::new(60.0, 50.0)];
        let mut tracker =
            KeypointTracker::new(&reference.view(), &p, KeypointOptions::default()).unwrap();
        let flat = GrayImage::filled(160, 120, 500.0);
        assert!(tracker.track(&flat.view())[0].lost);
        let e = KeypointTracker::new(
            &reference.view(),
            &[Vector2::new(3.0, 3.0)],
            KeypointOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("point 0") && e.contains("leaves the frame"),
            "{e}"
        );
        let flat_ref = KeypointTracker::new(&flat.view(), &p, KeypointOptions::default());
        assert!(flat_ref.is_err(), "no texture");
    }
}
