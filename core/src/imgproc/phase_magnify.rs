//! Phase-based motion magnification (Wadhwa et al. 2013): each frame decomposed by a
//! complex steerable pyramid, the local phase of every coefficient — which moves with
//! the image structure, δ·ω for a motion δ — taken relative to the first frame's,
//! band-passed in time per coefficient (the causal Butterworth of [`super::magnify`],
//! streaming), multiplied by α and added back, and the frame rebuilt. Unlike the
//! linear method it does not amplify the intensity, so large magnified motions do not
//! clip or overshoot; its limit is the band's wavelength (a coefficient's phase wraps
//! beyond ±π), reached first by the finest level.
//!
//! The pyramid is built in the frequency domain over the whole region (one FFT in,
//! one inverse FFT per band, one FFT back per band; `rustfft`): radial bands an octave
//! apart (log-cosine transitions, Portilla & Simoncelli), `orientations` one-sided
//! angular filters cos^(n−1)(θ − θ_b) with the normalisation that makes the real
//! filters' squares sum to one, so that without magnification the frame comes back
//! to rounding. The high-pass residual and the low-pass residual are kept as they
//! are. The filtered phase is smoothed (σ 1 px, weighted by the coefficients'
//! amplitude) against the noise of weak coefficients, as the paper does.
//!
//! Written here: no crate builds a complex steerable pyramid.

use std::f64::consts::PI;
use std::sync::Arc;

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use super::GrayImage;
use super::filter::gaussian_blur;
use super::magnify::{MagnifyError, MagnifyOptions};
use crate::dynamics::butterworth::Sos;

/// Orientations per level.
pub const ORIENTATIONS: usize = 4;

/// The 2-D FFT of one size, rows then columns.
struct Fft2 {
    w: usize,
    h: usize,
    rows: (Arc<dyn Fft<f64>>, Arc<dyn Fft<f64>>),
    cols: (Arc<dyn Fft<f64>>, Arc<dyn Fft<f64>>),
}

impl Fft2 {
    fn new(w: usize, h: usize) -> Self {
        let mut planner = FftPlanner::new();
        Self {
            w,
            h,
            rows: (planner.plan_fft_forward(w), planner.plan_fft_inverse(w)),
            cols: (planner.plan_fft_forward(h), planner.plan_fft_inverse(h)),
        }
    }

    /// In place; the inverse is scaled by 1 / (w·h).
    fn run(&self, data: &mut [Complex<f64>], inverse: bool) {
        let (w, h) = (self.w, self.h);
        let (row, col) = if inverse {
            (&self.rows.1, &self.cols.1)
        } else {
            (&self.rows.0, &self.cols.0)
        };
        row.process(data);
        let mut column = vec![Complex::new(0.0, 0.0); h];
        for x in 0..w {
            for y in 0..h {
                column[y] = data[y * w + x];
            }
            col.process(&mut column);
            for y in 0..h {
                data[y * w + x] = column[y];
            }
        }
        if inverse {
            let s = 1.0 / (w * h) as f64;
            data.iter_mut().for_each(|v| *v *= s);
        }
    }
}

/// Low-pass and high-pass halves of the octave transition ending at `c` (rad/px):
/// (cos, sin) of π/2·log2(2r/c) between c/2 and c; their squares sum to one.
fn transition(r: f64, c: f64) -> (f64, f64) {
    if r <= c / 2.0 {
        (1.0, 0.0)
    } else if r >= c {
        (0.0, 1.0)
    } else {
        let t = PI / 2.0 * (2.0 * r / c).log2();
        (t.cos(), t.sin())
    }
}

/// The pyramid's filters for one region size.
struct Filters {
    /// The high-pass residual's and the low-pass residual's (real, squared).
    residual: Vec<f64>,
    /// Per band (level-major): the one-sided complex filter F (real values) and the
    /// two-sided real filter S that rebuilds from 2·Re of the band.
    bands: Vec<(Vec<f64>, Vec<f64>)>,
    /// The level of each band (0 the finest).
    level: Vec<usize>,
}

impl Filters {
    fn new(w: usize, h: usize, levels: usize) -> Self {
        let n = ORIENTATIONS;
        // Σ_b cos^(2(n−1))(θ − πb/n) = n·C(2(n−1), n−1)/2^(2(n−1)): its inverse root.
        let binom = (1..n).fold(1.0, |a, k| a * (n - 1 + k) as f64 / k as f64);
        let alpha = (4f64.powi(n as i32 - 1) / (n as f64 * binom)).sqrt();
        let mut residual = vec![0.0; w * h];
        let mut bands = vec![(vec![0.0; w * h], vec![0.0; w * h]); levels * n];
        for y in 0..h {
            let fy = if y <= h / 2 {
                y as f64
            } else {
                y as f64 - h as f64
            } * 2.0
                * PI
                / h as f64;
            for x in 0..w {
                let fx = if x <= w / 2 {
                    x as f64
                } else {
                    x as f64 - w as f64
                } * 2.0
                    * PI
                    / w as f64;
                let i = y * w + x;
                let r = (fx * fx + fy * fy).sqrt();
                let theta = fy.atan2(fx);
                let high0 = transition(r, PI).1;
                let low_last = transition(r, PI / 2f64.powi(levels as i32)).0;
                residual[i] = high0 * high0 + low_last * low_last;
                for k in 0..levels {
                    let c = PI / 2f64.powi(k as i32);
                    let radial = transition(r, c).0 * transition(r, c / 2.0).1;
                    if radial == 0.0 {
                        continue;
                    }
                    for b in 0..n {
                        let tb = PI * b as f64 / n as f64;
                        // The angle from the band's axis, wrapped to (−π, π].
                        let mut d = theta - tb;
                        d = (d + PI).rem_euclid(2.0 * PI) - PI;
                        let g = d.cos().powi(n as i32 - 1) * alpha;
                        let (f, s) = &mut bands[k * n + b];
                        if d.abs() < PI / 2.0 {
                            f[i] = radial * g;
                        }
                        s[i] = radial * g.abs();
                    }
                }
            }
        }
        Self {
            residual,
            bands,
            level: (0..levels * n).map(|j| j / n).collect(),
        }
    }
}

/// The streaming phase-based magnifier of one region size.
pub struct PhaseMagnifier {
    options: MagnifyOptions,
    sos: Sos,
    state: Option<State>,
}

/// What the magnifier keeps between frames.
struct State {
    w: usize,
    h: usize,
    fft: Fft2,
    filters: Filters,
    /// Per band, the first frame's phase per coefficient.
    reference: Vec<Vec<f64>>,
    /// Per band, per coefficient, the temporal filter's state (sections).
    filter_state: Vec<Vec<[f64; 2]>>,
}

/// Levels of a pyramid over `w` × `h`: down to a coarsest band of about half the
/// region (the low-pass residual below it is not magnified).
fn levels_for(w: usize, h: usize) -> usize {
    ((w.min(h) as f64).log2().floor() as usize)
        .saturating_sub(1)
        .clamp(1, 9)
}

impl PhaseMagnifier {
    /// A magnifier with `options` (`blur_px` is not used: the phase is smoothed by
    /// amplitude instead).
    pub fn new(options: MagnifyOptions) -> Result<Self, MagnifyError> {
        Ok(Self {
            sos: super::magnify::band_pass(&options)?,
            options,
            state: None,
        })
    }

    /// The next frame magnified.
    pub fn push(&mut self, frame: &GrayImage) -> Result<GrayImage, MagnifyError> {
        let (w, h) = (frame.width(), frame.height());
        let mut spectrum: Vec<Complex<f64>> = frame
            .data()
            .iter()
            .map(|&v| Complex::new(v as f64, 0.0))
            .collect();
        if let Some(s) = &self.state
            && (s.w, s.h) != (w, h)
        {
            return Err(MagnifyError::Size {
                w,
                h,
                w0: s.w,
                h0: s.h,
            });
        }
        let state = self.state.get_or_insert_with(|| {
            let filters = Filters::new(w, h, levels_for(w, h));
            let bands = filters.bands.len();
            State {
                w,
                h,
                fft: Fft2::new(w, h),
                filters,
                reference: vec![Vec::new(); bands],
                filter_state: vec![Vec::new(); bands],
            }
        });
        state.fft.run(&mut spectrum, false);
        let mut out: Vec<Complex<f64>> = spectrum
            .iter()
            .zip(&state.filters.residual)
            .map(|(x, r)| x * r)
            .collect();
        let sections = self.sos.sections.len();
        let alpha = self.options.alpha;
        for (j, (f, s)) in state.filters.bands.iter().enumerate() {
            let mut band: Vec<Complex<f64>> = spectrum.iter().zip(f).map(|(x, g)| x * g).collect();
            state.fft.run(&mut band, true);
            let phase: Vec<f64> = band.iter().map(|c| c.arg()).collect();
            if state.reference[j].is_empty() {
                state.reference[j] = phase.clone();
                state.filter_state[j] = (0..w * h)
                    .flat_map(|_| self.sos.initial_state(0.0))
                    .collect();
            }
            // The phase change since the first frame, band-passed in time.
            let mut shift: Vec<f64> = phase
                .iter()
                .zip(&state.reference[j])
                .enumerate()
                .map(|(i, (p, p0))| {
                    let d = (p - p0 + PI).rem_euclid(2.0 * PI) - PI;
                    self.sos.step(
                        d,
                        &mut state.filter_state[j][i * sections..(i + 1) * sections],
                    )
                })
                .collect();
            // Smoothed by amplitude (σ 1 px of this level's scale).
            let sigma = 2f64.powi(state.filters.level[j] as i32 - 1).max(1.0);
            let amplitude: Vec<f32> = band.iter().map(|c| c.norm() as f32).collect();
            let weighted: Vec<f32> = shift
                .iter()
                .zip(&amplitude)
                .map(|(d, a)| (*d as f32) * a)
                .collect();
            let (Some(wi), Some(ai)) = (
                GrayImage::from_vec(w, h, weighted),
                GrayImage::from_vec(w, h, amplitude),
            ) else {
                continue;
            };
            let (wi, ai) = (gaussian_blur(&wi, sigma), gaussian_blur(&ai, sigma));
            for (i, d) in shift.iter_mut().enumerate() {
                let a = ai.data()[i] as f64;
                *d = if a > 1e-9 {
                    wi.data()[i] as f64 / a
                } else {
                    0.0
                };
            }
            // The band with its phase moved by α times the filtered change, rebuilt
            // through the real filter from twice its real part.
            let mut rebuilt: Vec<Complex<f64>> = band
                .iter()
                .zip(&shift)
                .map(|(c, d)| {
                    let moved = c * Complex::from_polar(1.0, alpha * d);
                    Complex::new(2.0 * moved.re, 0.0)
                })
                .collect();
            state.fft.run(&mut rebuilt, false);
            for ((o, r), g) in out.iter_mut().zip(&rebuilt).zip(s) {
                *o += r * g;
            }
        }
        state.fft.run(&mut out, true);
        let data: Vec<f32> = out.iter().map(|c| c.re as f32).collect();
        Ok(GrayImage::from_vec(w, h, data).expect("the frame's size"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(cx: f64, cy: f64) -> GrayImage {
        let img = GrayImage::from_fn(64, 48, |x, y| {
            let mut inside = 0;
            for s in 0..64 {
                let px = x as f64 - 0.5 + ((s % 8) as f64 + 0.5) / 8.0;
                let py = y as f64 - 0.5 + ((s / 8) as f64 + 0.5) / 8.0;
                inside += usize::from((px - cx).powi(2) + (py - cy).powi(2) <= 36.0);
            }
            180.0 - 140.0 * inside as f32 / 64.0
        });
        gaussian_blur(&img, 1.0)
    }

    #[test]
    fn without_magnification_the_frame_comes_back() {
        let options = MagnifyOptions {
            alpha: 0.0,
            band_hz: (3.0, 8.0),
            fps: 60.0,
            order: 2,
            blur_px: 0.0,
        };
        let mut m = PhaseMagnifier::new(options).unwrap();
        for f in 0..3 {
            let frame = disc(31.3 + 0.2 * f as f64, 23.8);
            let out = m.push(&frame).unwrap();
            let worst = out
                .data()
                .iter()
                .zip(frame.data())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-3, "frame {f}: {worst} grey levels off");
        }
        let e = m.push(&GrayImage::filled(32, 32, 0.0)).err().unwrap();
        assert!(e.to_string().contains("32×32"), "{e}");
    }

    /// When written: tracked 0.920 px, divided back 0.0460 px (8 % under: the
    /// residuals, the low-pass one above all, are not magnified).
    #[test]
    fn a_twentieth_of_a_pixel_magnified_and_divided_back_is_its_amplitude() {
        use super::super::magnify::test_support::{options, tracked_amplitude};
        let (amplitude, alpha) = (0.05, 19.0);
        let mut m = PhaseMagnifier::new(options(alpha)).unwrap();
        let (tracked, measured) = tracked_amplitude(amplitude, alpha, |f| m.push(f).unwrap());
        println!(
            "phase-based: 0.05 px at 5 Hz magnified ×20: tracked {tracked:.3} px, divided back {measured:.4} px"
        );
        assert!((measured / amplitude - 1.0).abs() < 0.1, "{measured} px");
        // ×40 (2 px magnified): both still within 10 % on this blurred disc (when
        // written: phase-based 0.0458, linear 0.0484 px).
        let mut m = PhaseMagnifier::new(options(39.0)).unwrap();
        let (_, phase) = tracked_amplitude(amplitude, 39.0, |f| m.push(f).unwrap());
        let mut l = super::super::magnify::LinearMagnifier::new(options(39.0)).unwrap();
        let (_, linear) = tracked_amplitude(amplitude, 39.0, |f| l.push(f).unwrap());
        println!("×40: phase-based {phase:.4} px, linear {linear:.4} px");
        assert!((phase / amplitude - 1.0).abs() < 0.1, "{phase} px");
        assert!((linear / amplitude - 1.0).abs() < 0.1, "{linear} px");
    }
}
