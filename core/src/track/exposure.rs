//! A target's position taken apart from the camera's exposure: where pixels clip
//! (an over-exposed marker's rim), the tracked centre moves with the exposure — a
//! brighter frame clips more of the rim — and an automatic exposure that wanders
//! from frame to frame puts that into the track as noise.
//!
//! Each frame's exposure is read from the whole view, not from the target: the
//! median ratio of a grid of its unclipped pixels to the first frame's, so that
//! the target's own motion (a small part of the view) does not enter it. The
//! position's dependence on it is found from the frame-to-frame changes of both (a
//! sixth difference: a vibration well under a sixth of the frame rate is left out,
//! the wander — new each frame — kept) and taken out of the track only where it is
//! significant: with a steady exposure there is nothing to find and nothing is
//! changed.

use nalgebra::Vector2;

use crate::imgproc::GrayImage;

/// Spacing of the grid of pixels the exposure is read from (px).
const GRID_PX: usize = 8;
/// Pixels darker than this in the first frame say little of the exposure (grey
/// levels, 8-bit scale).
const DARK: f32 = 16.0;
/// How many standard errors the dependence must stand out by to be taken out.
const SIGNIFICANT: f64 = 5.0;
/// The variance of a regression slope between two sixth differences of white
/// noise against that of independent pairs: 1 + 2·Σ ρ(k)², ρ(k) the sixth
/// difference's autocorrelation at lag k (−792, 495, −220, 66, −12, 1 over 924).
const SIXTH_DIFFERENCE_INFLATION: f64 = 3.1667;

/// The first frame's grid of pixels, against which each frame's exposure is read.
#[derive(Debug, Clone)]
pub struct ExposureProbe {
    samples: Vec<(usize, f32)>,
    width: usize,
    clip: f32,
}

impl ExposureProbe {
    /// The probe of views like `first`, whose pixels clip at `clip`.
    pub fn new(first: &GrayImage, clip: f32) -> Self {
        let scale = clip / 255.0;
        let mut samples = Vec::new();
        for y in (GRID_PX / 2..first.height()).step_by(GRID_PX) {
            for x in (GRID_PX / 2..first.width()).step_by(GRID_PX) {
                let v = first.get(x, y);
                if v >= DARK * scale && v < 0.97 * clip {
                    samples.push((y * first.width() + x, v));
                }
            }
        }
        Self {
            samples,
            width: first.width(),
            clip,
        }
    }

    /// `frame`'s exposure against the first frame's (natural log of the ratio);
    /// None where too few pixels are left unclipped, or the frame's size differs.
    pub fn log_ratio(&self, frame: &GrayImage) -> Option<f64> {
        if frame.width() != self.width {
            return None;
        }
        let mut ratios: Vec<f32> = self
            .samples
            .iter()
            .filter_map(|&(i, v0)| {
                let v = *frame.data().get(i)?;
                (v < self.clip - 0.5).then(|| (v / v0).ln())
            })
            .collect();
        if ratios.len() < 32 {
            return None;
        }
        let mid = ratios.len() / 2;
        let (_, median, _) = ratios.select_nth_unstable_by(mid, f32::total_cmp);
        Some(*median as f64)
    }
}

/// How a track depended on the exposure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExposureCoupling {
    /// The position's change per unit of log exposure (px; x and y): ×0.03 for a 3 %
    /// brighter frame.
    pub px_per_log: Vector2<f64>,
    /// Each axis's dependence over its standard error.
    pub significance: Vector2<f64>,
    /// Whether each axis was corrected (significant).
    pub corrected: [bool; 2],
}

/// The sixth difference at `k` (binomial weights), when `k − 3 ..= k + 3` are all
/// there.
fn sixth_difference(values: &[Option<f64>], k: usize) -> Option<f64> {
    const W: [f64; 7] = [1.0, -6.0, 15.0, -20.0, 15.0, -6.0, 1.0];
    if k < 3 || k + 3 >= values.len() {
        return None;
    }
    let mut sum = 0.0;
    for (j, w) in W.iter().enumerate() {
        sum += w * values[k + j - 3]?;
    }
    Some(sum)
}

/// The dependence of `pixels` (px per frame) on `log_exposure` (per frame), and
/// the track with it taken out of each axis where it is significant (relative to
/// the first frame's exposure, which the target was cut at). None with fewer than
/// 64 frames where both are known, or an exposure that does not change.
pub fn decouple_exposure(
    pixels: &mut [Option<Vector2<f64>>],
    log_exposure: &[Option<f64>],
) -> Option<ExposureCoupling> {
    let n = pixels.len().min(log_exposure.len());
    let mut px_per_log = Vector2::zeros();
    let mut significance = Vector2::zeros();
    let exposure_hp: Vec<Option<f64>> = (0..n).map(|k| sixth_difference(log_exposure, k)).collect();
    for axis in 0..2 {
        let position: Vec<Option<f64>> = pixels[..n].iter().map(|p| p.map(|p| p[axis])).collect();
        let pairs: Vec<(f64, f64)> = (0..n)
            .filter_map(|k| Some((exposure_hp[k]?, sixth_difference(&position, k)?)))
            .collect();
        if pairs.len() < 64 {
            return None;
        }
        let see: f64 = pairs.iter().map(|(e, _)| e * e).sum();
        if see <= 0.0 {
            return None;
        }
        let slope = pairs.iter().map(|(e, p)| e * p).sum::<f64>() / see;
        let residual: f64 = pairs
            .iter()
            .map(|(e, p)| (p - slope * e).powi(2))
            .sum::<f64>()
            / (pairs.len() - 1) as f64;
        // A sixth difference of white noise is correlated over 6 frames: the
        // slope's variance is that many times its value for independent pairs.
        let error = (residual / see * SIXTH_DIFFERENCE_INFLATION).sqrt();
        px_per_log[axis] = slope;
        significance[axis] = if error > 0.0 {
            slope.abs() / error
        } else {
            0.0
        };
    }
    let corrected = [0, 1].map(|a| significance[a] >= SIGNIFICANT);
    let e0 = log_exposure.first().copied().flatten().unwrap_or(0.0);
    for (p, e) in pixels.iter_mut().zip(log_exposure) {
        if let (Some(p), Some(e)) = (p.as_mut(), e) {
            for axis in 0..2 {
                if corrected[axis] {
                    p[axis] -= px_per_log[axis] * (e - e0);
                }
            }
        }
    }
    Some(ExposureCoupling {
        px_per_log,
        significance,
        corrected,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn the_exposure_is_read_from_the_view_not_from_the_moving_target() {
        // A textured view, then the same 4 % brighter with a quarter of it clipped
        // and a dark target moved into a corner.
        let first = GrayImage::from_fn(160, 120, |x, y| 40.0 + ((x * 7 + y * 13) % 150) as f32);
        let brighter = GrayImage::from_fn(160, 120, |x, y| {
            if x < 80 && y < 60 {
                255.0
            } else if x > 140 && y > 100 {
                10.0
            } else {
                (first.get(x, y) * 1.04).min(255.0)
            }
        });
        let probe = ExposureProbe::new(&first, 255.0);
        let ratio = probe.log_ratio(&brighter).unwrap();
        assert!((ratio - 1.04f64.ln()).abs() < 0.002, "{ratio}");
        assert_eq!(probe.log_ratio(&first), Some(0.0));
        // Another size: no reading.
        assert_eq!(probe.log_ratio(&GrayImage::filled(80, 60, 100.0)), None);
    }

    /// A track, its log exposures and the true x per frame.
    type Wandering = (Vec<Option<Vector2<f64>>>, Vec<Option<f64>>, Vec<f64>);

    /// A vibration of 0.5 px at 5 Hz (60 frames/s), 0.005 px of noise, and an
    /// exposure wandering by 3 % that moves x by 0.3 px per unit of log exposure.
    fn wandering(coupling: f64, frames: usize) -> Wandering {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let gauss = Normal::new(0.0, 1.0).unwrap();
        let mut pixels = Vec::new();
        let mut exposure = Vec::new();
        let mut truth = Vec::new();
        for f in 0..frames {
            let e = if f == 0 {
                0.0
            } else {
                0.03 * gauss.sample(&mut rng)
            };
            let x = 0.5 * (std::f64::consts::TAU * 5.0 * f as f64 / 60.0).sin();
            truth.push(x);
            pixels.push(Some(Vector2::new(
                x + coupling * e + 0.005 * gauss.sample(&mut rng),
                0.005 * gauss.sample(&mut rng),
            )));
            exposure.push(Some(e));
        }
        (pixels, exposure, truth)
    }

    fn rms_error(pixels: &[Option<Vector2<f64>>], truth: &[f64]) -> f64 {
        let sq: f64 = pixels
            .iter()
            .zip(truth)
            .map(|(p, t)| (p.unwrap().x - t).powi(2))
            .sum();
        (sq / truth.len() as f64).sqrt()
    }

    #[test]
    fn a_track_that_moves_with_the_exposure_is_taken_apart_from_it() {
        let (mut pixels, exposure, truth) = wandering(0.3, 300);
        let before = rms_error(&pixels, &truth);
        let c = decouple_exposure(&mut pixels, &exposure).unwrap();
        let after = rms_error(&pixels, &truth);
        println!(
            "coupled 0.3 px: found {:.4} px ({:.1} σ), RMS {before:.4} → {after:.4} px",
            c.px_per_log.x, c.significance.x
        );
        assert!((c.px_per_log.x - 0.3).abs() < 0.03, "{c:?}");
        assert_eq!(c.corrected, [true, false], "{c:?}");
        assert!(after < 0.0065 && before > 0.009, "{before} → {after}");
        // Nothing to find: nothing changes.
        let (mut pixels, exposure, _) = wandering(0.0, 300);
        let kept = pixels.clone();
        let c = decouple_exposure(&mut pixels, &exposure).unwrap();
        assert_eq!(c.corrected, [false, false], "{c:?}");
        assert_eq!(pixels, kept);
        // A steady exposure, or too short a record: nothing to say.
        let (mut pixels, _, _) = wandering(0.0, 300);
        assert_eq!(decouple_exposure(&mut pixels, &vec![Some(0.0); 300]), None);
        let (mut pixels, exposure, _) = wandering(0.3, 40);
        assert_eq!(decouple_exposure(&mut pixels, &exposure), None);
    }
}
