//! Linear Eulerian motion magnification (Wu et al. 2012), the fast option of the
//! binocular method's magnification: each pixel's intensity of the (Gaussian-smoothed)
//! frames through a causal temporal Butterworth band-pass, multiplied by α and added
//! back to the frame. For a motion δ(t) in the band, I(x + δ) ≈ I(x) + δ·I′(x): the
//! band-passed intensity is δ·I′, so the output shows a motion of (1 + α)·δ — as long
//! as (1 + α)·δ stays small against the image's spatial scale (beyond it the
//! amplified intensity clips and overshoots, where the phase-based method does not).
//! Amplifying a spatially smoothed copy (`blur_px`, against noise) makes the factor
//! smaller than 1 + α (the smoothed gradient is not the frame's).
//!
//! Streaming: one frame in, one out; the filter's state is two values per section per
//! pixel. The causal filter delays the band's motion by its group delay and starts
//! from the first frame's steady state; tracking a magnified video measures
//! (1 + α) times the motion inside the band — divide it back out.

use super::GrayImage;
use super::filter::gaussian_blur;
use crate::dynamics::butterworth::{Band, Sos, butter};

/// How a video is magnified.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MagnifyOptions {
    /// The amplification α (the output's motion is 1 + α times the input's in the band).
    pub alpha: f64,
    /// The temporal band (Hz).
    pub band_hz: (f64, f64),
    /// The frame rate (frames/s).
    pub fps: f64,
    /// The band-pass's order (per edge).
    pub order: usize,
    /// σ of the spatial smoothing of the signal that is amplified (px).
    pub blur_px: f64,
}

/// Why a magnifier cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum MagnifyError {
    /// The band does not fit the frame rate.
    #[error("the band {lo}–{hi} Hz at {fps} frames/s: {source}")]
    Band {
        /// Lower edge (Hz).
        lo: f64,
        /// Upper edge (Hz).
        hi: f64,
        /// Frame rate.
        fps: f64,
        /// Cause.
        source: crate::dynamics::DynamicsError,
    },
    /// A frame of another size than the first.
    #[error("a {w}×{h} px frame after {w0}×{h0} px ones")]
    Size {
        /// This frame's size.
        w: usize,
        /// This frame's size.
        h: usize,
        /// The first frame's size.
        w0: usize,
        /// The first frame's size.
        h0: usize,
    },
}

/// The temporal band-pass of `options` (both methods').
pub(crate) fn band_pass(options: &MagnifyOptions) -> Result<Sos, MagnifyError> {
    let (lo, hi) = options.band_hz;
    butter(options.order, Band::BandPass(lo, hi), options.fps).map_err(|source| {
        MagnifyError::Band {
            lo,
            hi,
            fps: options.fps,
            source,
        }
    })
}

/// The streaming magnifier.
pub struct LinearMagnifier {
    options: MagnifyOptions,
    sos: Sos,
    /// Per pixel, the filter's state (sections × 2).
    state: Vec<[f64; 2]>,
    size: Option<(usize, usize)>,
}

impl LinearMagnifier {
    /// A magnifier with `options`.
    pub fn new(options: MagnifyOptions) -> Result<Self, MagnifyError> {
        Ok(Self {
            sos: band_pass(&options)?,
            options,
            state: Vec::new(),
            size: None,
        })
    }

    /// The next frame magnified.
    pub fn push(&mut self, frame: &GrayImage) -> Result<GrayImage, MagnifyError> {
        let (w, h) = (frame.width(), frame.height());
        let sections = self.sos.sections.len();
        let smooth = if self.options.blur_px > 0.0 {
            gaussian_blur(frame, self.options.blur_px)
        } else {
            frame.clone()
        };
        match self.size {
            None => {
                self.size = Some((w, h));
                self.state = smooth
                    .data()
                    .iter()
                    .flat_map(|&v| self.sos.initial_state(v as f64))
                    .collect();
            }
            Some((w0, h0)) if (w0, h0) != (w, h) => {
                return Err(MagnifyError::Size { w, h, w0, h0 });
            }
            Some(_) => {}
        }
        let alpha = self.options.alpha;
        let mut out = frame.clone();
        for (i, (o, &s)) in out.data_mut().iter_mut().zip(smooth.data()).enumerate() {
            let band = self
                .sos
                .step(s as f64, &mut self.state[i * sections..(i + 1) * sections]);
            *o += (alpha * band) as f32;
        }
        Ok(out)
    }
}

/// The magnification test shared by both methods.
#[cfg(test)]
pub(crate) mod test_support {
    use super::*;
    use crate::track::target::{TargetOptions, TargetTracker};

    /// A blurred bright disc (σ 2 px) of radius 6 px at `x`, row 32.
    pub(crate) fn frame(x: f64) -> GrayImage {
        let sharp = GrayImage::from_fn(64, 64, |i, j| {
            let mut inside = 0;
            for s in 0..64 {
                let px = i as f64 - 0.5 + ((s % 8) as f64 + 0.5) / 8.0;
                let py = j as f64 - 0.5 + ((s / 8) as f64 + 0.5) / 8.0;
                inside += usize::from((px - x).powi(2) + (py - 32.0).powi(2) <= 36.0);
            }
            60.0 + 150.0 * inside as f32 / 64.0
        });
        gaussian_blur(&sharp, 2.0)
    }

    /// The options of the test: 60 frames/s, 3–8 Hz, ×(1 + `alpha`).
    pub(crate) fn options(alpha: f64) -> MagnifyOptions {
        MagnifyOptions {
            alpha,
            band_hz: (3.0, 8.0),
            fps: 60.0,
            order: 2,
            blur_px: 0.0,
        }
    }

    /// A disc vibrating `amplitude` px at 5 Hz (60 frames/s, 240 frames) through
    /// `push`, tracked: the amplitude over the last 3 s (the filter settled) and the
    /// same divided by 1 + `alpha` (px).
    pub(crate) fn tracked_amplitude(
        amplitude: f64,
        alpha: f64,
        mut push: impl FnMut(&GrayImage) -> GrayImage,
    ) -> (f64, f64) {
        let fps = 60.0;
        let truth =
            |f: usize| 32.3 + amplitude * (std::f64::consts::TAU * 5.0 * f as f64 / fps).sin();
        let frames: Vec<GrayImage> = (0..240).map(|f| push(&frame(truth(f)))).collect();
        let mut tracker = TargetTracker::new(
            &frames[0],
            nalgebra::Vector2::new(truth(0), 32.0),
            TargetOptions::default(),
        )
        .unwrap();
        let xs: Vec<f64> = frames[1..]
            .iter()
            .map(|f| tracker.track(f).pixel.x)
            .collect();
        let tail = &xs[xs.len() - 180..];
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
        let rms = (tail.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / tail.len() as f64).sqrt();
        let tracked = rms * std::f64::consts::SQRT_2;
        (tracked, tracked / (1.0 + alpha))
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::{options, tracked_amplitude};
    use super::*;

    /// When written: tracked 1.033 px, divided back 0.0516 px (3 % over). Amplifying
    /// the frames smoothed by 2 px instead gave 0.042 px: the smoothed image's motion
    /// term correlates imperfectly with the frame's own gradient, so the factor falls
    /// below 1 + α — measure it on the scene (a known vibration) before dividing back.
    #[test]
    fn a_twentieth_of_a_pixel_magnified_and_divided_back_is_its_amplitude() {
        // 0.05 px at 5 Hz, 60 frames/s, α = 19 (×20), band 3–8 Hz.
        let (amplitude, alpha) = (0.05, 19.0);
        let mut m = LinearMagnifier::new(options(alpha)).unwrap();
        let (tracked, measured) = tracked_amplitude(amplitude, alpha, |f| m.push(f).unwrap());
        println!(
            "0.05 px at 5 Hz magnified ×20: tracked {tracked:.3} px, divided back {measured:.4} px"
        );
        assert!((measured / amplitude - 1.0).abs() < 0.1, "{measured} px");
        assert!(matches!(
            m.push(&GrayImage::filled(32, 32, 0.0)),
            Err(MagnifyError::Size { .. })
        ));
    }
}
