//! An event-camera simulator on the synthetic rig: each camera's scene is rendered
//! without noise at a high internal rate, and every pixel compares its log intensity
//! ln(I + 1) with the level of its last event: each crossing of its ON or OFF
//! contrast threshold (nominal values with a per-pixel mismatch) is an event, timed by
//! linear interpolation between the two renders. A pixel is blind for a refractory
//! period after an event (the crossing is lost, its level still moves). Background
//! noise events fire at random pixels (a Poisson rate per pixel), timestamps get
//! Gaussian jitter (kept inside their render step, so the stream stays in order), and
//! each camera may run on a clock offset from the true time. The same model as ESIM
//! and v2e, without their learned or circuit-level parts.
//!
//! Units: time in µs on each camera's clock (true time + its offset), pixels with
//! (0, 0) the top-left pixel.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};

use super::render::{FrameRenderer, RenderOptions};
use super::{SynthError, SyntheticRecording};
use crate::events::Event;
use crate::imgproc::GrayImage;

/// How the event cameras behave.
#[derive(Debug, Clone, PartialEq)]
pub struct EventSimOptions {
    /// Length of the recording (s).
    pub duration_s: f64,
    /// Renders per second the events are interpolated between.
    pub internal_rate_hz: f64,
    /// Nominal ON and OFF contrast thresholds (log intensity).
    pub contrast: [f64; 2],
    /// Per-pixel threshold mismatch: σ as a fraction of the nominal threshold.
    pub mismatch: f64,
    /// Refractory period (µs).
    pub refractory_us: f64,
    /// Background noise events per pixel per second.
    pub noise_hz: f64,
    /// Timestamp jitter σ (µs).
    pub jitter_us: f64,
    /// Each camera's clock offset (µs); missing entries are 0.
    pub clock_offsets_us: Vec<f64>,
    /// How the scene looks (its noise is not used: the renders are noise-free).
    pub render: RenderOptions,
    /// Seed of every random draw.
    pub seed: u64,
}

impl Default for EventSimOptions {
    fn default() -> Self {
        Self {
            duration_s: 0.1,
            internal_rate_hz: 10_000.0,
            contrast: [0.2, 0.2],
            mismatch: 0.03,
            refractory_us: 50.0,
            noise_hz: 0.1,
            jitter_us: 2.0,
            clock_offsets_us: Vec::new(),
            render: RenderOptions {
                noise: 0.0,
                supersampling: 8,
                ..RenderOptions::default()
            },
            seed: 1,
        }
    }
}

/// One simulated pixel array.
pub struct PixelArray {
    width: usize,
    height: usize,
    level: Vec<f32>,
    previous: Vec<f32>,
    on: Vec<f32>,
    off: Vec<f32>,
    last_event_us: Vec<f64>,
    refractory_us: f64,
    noise_hz: f64,
    jitter: Normal<f64>,
    offset_us: f64,
    rng: ChaCha8Rng,
}

fn log_intensity(v: f32) -> f32 {
    (v.max(0.0) + 1.0).ln()
}

impl PixelArray {
    /// A sensor that starts seeing `first` (no events for it).
    pub fn new(
        first: &GrayImage,
        options: &EventSimOptions,
        camera: usize,
    ) -> Result<Self, SynthError> {
        let bad = |what: String| SynthError::Option {
            option: "events",
            what,
        };
        if !(options.contrast.iter().all(|c| *c > 0.0) && options.mismatch >= 0.0) {
            return Err(bad(format!(
                "positive contrast thresholds and a non-negative mismatch, not {:?} and {}",
                options.contrast, options.mismatch
            )));
        }
        if !(options.jitter_us >= 0.0 && options.noise_hz >= 0.0 && options.refractory_us >= 0.0) {
            return Err(bad(
                "non-negative jitter, noise rate and refractory period".into()
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(
            options.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (0xE7E4_7000 + camera as u64),
        );
        let n = first.width() * first.height();
        let spread = Normal::new(1.0, options.mismatch).map_err(|e| bad(e.to_string()))?;
        let mut threshold = |nominal: f64| -> Vec<f32> {
            (0..n)
                .map(|_| (nominal * spread.sample(&mut rng)).max(0.2 * nominal) as f32)
                .collect()
        };
        let (on, off) = (
            threshold(options.contrast[0]),
            threshold(options.contrast[1]),
        );
        let level: Vec<f32> = first.data().iter().map(|&v| log_intensity(v)).collect();
        Ok(Self {
            width: first.width(),
            height: first.height(),
            previous: level.clone(),
            level,
            on,
            off,
            last_event_us: vec![f64::NEG_INFINITY; n],
            refractory_us: options.refractory_us,
            noise_hz: options.noise_hz,
            jitter: Normal::new(0.0, options.jitter_us.max(1e-9))
                .map_err(|e| bad(e.to_string()))?,
            offset_us: options.clock_offsets_us.get(camera).copied().unwrap_or(0.0),
            rng,
        })
    }

    /// The events between the previous render (at `t0_us`, true time) and `image` at
    /// `t1_us`, in time order on this camera's clock, appended to `out`.
    pub fn step(&mut self, image: &GrayImage, t0_us: f64, t1_us: f64, out: &mut Vec<Event>) {
        let start = out.len();
        let mut timed: Vec<(f64, u16, u16, bool)> = Vec::new();
        let dt = t1_us - t0_us;
        for (i, &v) in image.data().iter().enumerate() {
            let new = log_intensity(v);
            let old = self.previous[i];
            self.previous[i] = new;
            if new == old {
                continue;
            }
            let (x, y) = ((i % self.width) as u16, (i / self.width) as u16);
            loop {
                let (on, step) = if new - self.level[i] >= self.on[i] {
                    (true, self.on[i])
                } else if self.level[i] - new >= self.off[i] {
                    (false, -self.off[i])
                } else {
                    break;
                };
                self.level[i] += step;
                let fraction = f64::from((self.level[i] - old) / (new - old)).clamp(0.0, 1.0);
                let t = t0_us + fraction * dt;
                if t - self.last_event_us[i] >= self.refractory_us {
                    self.last_event_us[i] = t;
                    timed.push((t, x, y, on));
                }
            }
        }
        let expected = self.noise_hz * (self.width * self.height) as f64 * dt * 1e-6;
        if expected > 0.0 {
            let count = Poisson::new(expected).map_or(0.0, |p| p.sample(&mut self.rng)) as usize;
            for _ in 0..count {
                let t = t0_us + self.rng.random::<f64>() * dt;
                let x = self.rng.random_range(0..self.width) as u16;
                let y = self.rng.random_range(0..self.height) as u16;
                timed.push((t, x, y, self.rng.random()));
            }
        }
        for e in &mut timed {
            e.0 = (e.0 + self.jitter.sample(&mut self.rng)).clamp(t0_us, t1_us - 1e-6);
        }
        timed.sort_by(|a, b| a.0.total_cmp(&b.0));
        out.extend(timed.into_iter().map(|(t, x, y, on)| Event {
            t_us: (t + self.offset_us).round() as i64,
            x,
            y,
            on,
        }));
        debug_assert!(out[start..].windows(2).all(|w| w[0].t_us <= w[1].t_us));
    }

    /// Sensor size (px).
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}

/// Simulates camera `camera` of `rec` over the options' duration, calling `sink` with
/// the events of each render step (time-ordered); stops early when `sink` says false.
pub fn simulate_camera(
    rec: &SyntheticRecording,
    renderer: &FrameRenderer,
    camera: usize,
    options: &EventSimOptions,
    mut sink: impl FnMut(&[Event], f64) -> bool,
) -> Result<(), SynthError> {
    if !(options.duration_s > 0.0 && options.internal_rate_hz > 0.0) {
        return Err(SynthError::Option {
            option: "events",
            what: format!(
                "a positive duration and internal rate, not {} s at {} Hz",
                options.duration_s, options.internal_rate_hz
            ),
        });
    }
    let markers = |t_s: f64| -> Vec<Option<nalgebra::Vector3<f64>>> {
        (0..rec.motion.markers())
            .map(|j| Some(rec.motion.position(j, t_s)))
            .collect()
    };
    let steps = (options.duration_s * options.internal_rate_hz).round() as usize;
    let first = renderer.render(camera, 0, &markers(0.0));
    let mut pixels = PixelArray::new(&first, options, camera)?;
    let mut events = Vec::new();
    let step_us = 1e6 / options.internal_rate_hz;
    for k in 1..=steps {
        let t_us = k as f64 * step_us;
        let image = renderer.render(camera, k, &markers(t_us * 1e-6));
        events.clear();
        pixels.step(&image, t_us - step_us, t_us, &mut events);
        if !sink(&events, k as f64 / steps as f64) {
            break;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_brightening_pixel_fires_on_events_at_the_threshold_crossings() {
        let options = EventSimOptions {
            mismatch: 0.0,
            noise_hz: 0.0,
            jitter_us: 0.0,
            refractory_us: 0.0,
            contrast: [0.2, 0.3],
            clock_offsets_us: vec![1000.0],
            ..EventSimOptions::default()
        };
        let dark = GrayImage::filled(2, 1, (1.0f32).exp() - 1.0);
        let mut p = PixelArray::new(&dark, &options, 0).unwrap();
        // Pixel 0 goes from log 1.0 to 1.5: ON crossings at 1.2 and 1.4, i.e. at 40 %
        // and 80 % of the step; pixel 1 darkens from 1.0 to 0.6: one OFF at 0.7 (75 %).
        let mut next = GrayImage::filled(2, 1, 0.0);
        next.set(0, 0, (1.5f32).exp() - 1.0);
        next.set(1, 0, (0.6f32).exp() - 1.0);
        let mut out = Vec::new();
        p.step(&next, 0.0, 100.0, &mut out);
        let times: Vec<(i64, u16, bool)> = out.iter().map(|e| (e.t_us, e.x, e.on)).collect();
        assert_eq!(times, [(1040, 0, true), (1075, 1, false), (1080, 0, true)]);
        // Back down from 1.5 to 1.0, pixel 0 (level 1.4) crosses 1.4 − 0.3 once.
        out.clear();
        p.step(&dark, 100.0, 200.0, &mut out);
        assert_eq!(out.iter().filter(|e| e.x == 0 && !e.on).count(), 1);
    }
}
