//! Images from events: the methods behind one interface, [`Reconstructor`], so that a
//! learned reconstruction (E2VID and its successors, whose weights cannot be fetched
//! here) can be added later as one more implementation.
//!
//! - [`Accumulate`]: the sum of polarities (+1 ON, −1 OFF) per pixel over the frame's
//!   window.
//! - [`TimeSurface`]: per pixel the polarity of its latest event, decaying as
//!   exp(−(t − t_last)/τ).
//! - [`HighPass`]: the per-pixel high-pass filter of Scheerlinck, Barnes and Mahony
//!   (ACCV 2018, "Continuous-time intensity estimation using event cameras", the filter
//!   without frames): the log intensity estimate L jumps by ±c at each event and
//!   decays towards 0 as exp(−α·Δt) between them, so L is the log-intensity change of
//!   the last ~1/α seconds. It is a true per-pixel reconstruction with no learned
//!   weights; what it cannot know is the static part of the scene that never made an
//!   event.
//! - [`super::anchored::Anchored`]: the range-anchored count image, which reads ahead
//!   and shows whole markers (their unchanging cores too) for the trackers.
//!
//! Decays are kept as one multiply per pixel per frame: each pixel stores its value
//! scaled by exp(+rate·(t_event − t_ref)), and a frame at time t multiplies by
//! exp(−rate·(t − t_ref)); t_ref moves forward before the scale could overflow.
//! Images are in the sensor's pixel frame, (0, 0) the top-left pixel; values are
//! events (accumulation), polarity × decay (time surface), log-intensity units of
//! the contrast threshold c (high-pass) and 0–1 (anchored).

use super::Event;
use crate::imgproc::GrayImage;

/// Turns a stream of events into images.
pub trait Reconstructor: Send {
    /// Consumes events in time order, each exactly once.
    fn integrate(&mut self, events: &[Event]);
    /// Writes the image at `t_us` into `out` (sized to the sensor); `window` holds the
    /// events of the frame's window [t_us − window, t_us), already integrated.
    fn render(&mut self, window: &[Event], t_us: i64, out: &mut GrayImage);
    /// How far past a frame's time (µs) the method must see events before rendering it.
    fn lookahead_us(&self) -> i64 {
        0
    }
    /// Consumes events in time order, each exactly once, ahead of [`Self::integrate`]:
    /// before `render(…, t, …)` every event before t + [`Self::lookahead_us`] has been
    /// looked at.
    fn look_ahead(&mut self, _events: &[Event]) {}
}

/// The reconstruction methods by name, with their parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum Method {
    /// Signed accumulation over the window.
    Accumulate,
    /// Exponentially decaying time surface with time constant `tau_us`.
    TimeSurface {
        /// Time constant τ (µs).
        tau_us: f64,
    },
    /// Scheerlinck et al.'s high-pass filter with cut-off `cutoff_hz` and contrast
    /// threshold `contrast`.
    HighPass {
        /// Cut-off frequency α/2π (Hz).
        cutoff_hz: f64,
        /// Log-intensity step per event.
        contrast: f64,
    },
    /// The range-anchored count image ([`super::anchored`]) looking `window_ms` both
    /// ways of each frame.
    Anchored {
        /// Half-length of the anchoring window (ms); at least one vibration period.
        window_ms: f64,
    },
}

/// The anchored image's default half-window (ms).
pub const DEFAULT_ANCHOR_MS: f64 = 30.0;

impl Method {
    /// The names the command line takes.
    pub const NAMES: [&'static str; 4] = ["accumulate", "time-surface", "high-pass", "anchored"];

    /// A method by name with its default parameters (τ 1 ms; cut-off 5 Hz, c 0.2;
    /// anchoring window 30 ms).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::with_parameters(name, 1000.0, 5.0, 0.2, DEFAULT_ANCHOR_MS)
    }

    /// A method by name; each takes the parameters it has: the time surface τ
    /// (`tau_us`, µs), the high-pass filter its cut-off (Hz) and contrast step, the
    /// anchored image its window (ms).
    pub fn with_parameters(
        name: &str,
        tau_us: f64,
        cutoff_hz: f64,
        contrast: f64,
        window_ms: f64,
    ) -> Option<Self> {
        match name {
            "anchored" => Some(Self::Anchored { window_ms }),
            "accumulate" => Some(Self::Accumulate),
            "time-surface" => Some(Self::TimeSurface { tau_us }),
            "high-pass" => Some(Self::HighPass {
                cutoff_hz,
                contrast,
            }),
            _ => None,
        }
    }

    /// A reconstructor for a `width` × `height` sensor.
    pub fn build(self, width: usize, height: usize) -> Box<dyn Reconstructor> {
        match self {
            Self::Accumulate => Box::new(Accumulate),
            Self::TimeSurface { tau_us } => Box::new(TimeSurface {
                decay: ScaledDecay::new(width, height, 1.0 / tau_us.max(1e-3)),
            }),
            Self::HighPass {
                cutoff_hz,
                contrast,
            } => Box::new(HighPass {
                decay: ScaledDecay::new(
                    width,
                    height,
                    2.0 * std::f64::consts::PI * cutoff_hz.max(0.0) * 1e-6,
                ),
                contrast: contrast as f32,
            }),
            Self::Anchored { window_ms } => Box::new(super::anchored::Anchored::new(
                width,
                height,
                window_ms.max(0.01) * 1e3,
                2,
                ANCHORED_MAX_FILL_PX,
            )),
        }
    }
}

/// Largest enclosed group of unchanged pixels the anchored image fills (px): a marker
/// core of up to ~50 px diameter.
const ANCHORED_MAX_FILL_PX: usize = 2000;

/// Signed accumulation.
#[derive(Debug, Clone, Copy, Default)]
pub struct Accumulate;

impl Reconstructor for Accumulate {
    fn integrate(&mut self, _events: &[Event]) {}

    fn render(&mut self, window: &[Event], _t_us: i64, out: &mut GrayImage) {
        out.data_mut().fill(0.0);
        let w = out.width();
        let data = out.data_mut();
        for e in window {
            if let Some(v) = data.get_mut(usize::from(e.y) * w + usize::from(e.x)) {
                *v += if e.on { 1.0 } else { -1.0 };
            }
        }
    }
}

/// Per-pixel values that decay exponentially at `rate` (per µs), kept scaled so that
/// reading them all at one time is one multiply each.
struct ScaledDecay {
    width: usize,
    height: usize,
    rate: f64,
    t_ref: Option<i64>,
    scaled: Vec<f32>,
}

/// Keep rate·(t − t_ref) below this so that exp(+…) stays well inside f32.
const MAX_EXPONENT: f64 = 30.0;

impl ScaledDecay {
    fn new(width: usize, height: usize, rate: f64) -> Self {
        Self {
            width,
            height,
            rate,
            t_ref: None,
            scaled: vec![0.0; width * height],
        }
    }

    /// exp(+rate·(t − t_ref)), moving t_ref forward (and rescaling) when needed.
    fn growth(&mut self, t_us: i64) -> f32 {
        let t_ref = *self.t_ref.get_or_insert(t_us);
        let exponent = self.rate * (t_us - t_ref) as f64;
        if exponent > MAX_EXPONENT {
            // Values that shrink below 1e-20 are zero for every purpose; flushing
            // them keeps this and the reads (× ≥ e⁻³⁰) out of slow subnormal numbers.
            let shrink = (-exponent).exp() as f32;
            self.scaled.iter_mut().for_each(|v| {
                let r = *v * shrink;
                *v = if r.abs() < 1e-20 { 0.0 } else { r };
            });
            self.t_ref = Some(t_us);
            return 1.0;
        }
        exponent.exp() as f32
    }

    fn index(&self, e: &Event) -> Option<usize> {
        let (x, y) = (usize::from(e.x), usize::from(e.y));
        (x < self.width && y < self.height).then(|| y * self.width + x)
    }

    /// Writes every pixel's value at `t_us` into `out`.
    fn read(&mut self, t_us: i64, out: &mut GrayImage) {
        let factor = 1.0 / self.growth(t_us);
        for (o, s) in out.data_mut().iter_mut().zip(&self.scaled) {
            *o = s * factor;
        }
    }
}

/// The exponentially decaying time surface.
pub struct TimeSurface {
    decay: ScaledDecay,
}

impl Reconstructor for TimeSurface {
    fn integrate(&mut self, events: &[Event]) {
        for e in events {
            let g = self.decay.growth(e.t_us);
            if let Some(i) = self.decay.index(e) {
                self.decay.scaled[i] = if e.on { g } else { -g };
            }
        }
    }

    fn render(&mut self, _window: &[Event], t_us: i64, out: &mut GrayImage) {
        self.decay.read(t_us, out);
    }
}

/// Scheerlinck et al.'s per-pixel high-pass filter.
pub struct HighPass {
    decay: ScaledDecay,
    contrast: f32,
}

impl Reconstructor for HighPass {
    fn integrate(&mut self, events: &[Event]) {
        for e in events {
            let g = self.decay.growth(e.t_us);
            if let Some(i) = self.decay.index(e) {
                self.decay.scaled[i] += if e.on { self.contrast } else { -self.contrast } * g;
            }
        }
    }

    fn render(&mut self, _window: &[Event], t_us: i64, out: &mut GrayImage) {
        self.decay.read(t_us, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(t_us: i64, x: u16, y: u16, on: bool) -> Event {
        Event { t_us, x, y, on }
    }

    #[test]
    fn each_method_gives_its_closed_form_value() {
        let events = [
            ev(0, 1, 0, true),
            ev(100, 1, 0, true),
            ev(200, 2, 1, false),
            ev(300, 9, 9, true),
        ];
        let mut out = GrayImage::filled(3, 2, 7.0);
        let mut acc = Method::Accumulate.build(3, 2);
        acc.integrate(&events);
        acc.render(&events[1..], 400, &mut out);
        assert_eq!(out.data(), &[0.0, 1.0, 0.0, 0.0, 0.0, -1.0]);
        let mut ts = Method::TimeSurface { tau_us: 100.0 }.build(3, 2);
        ts.integrate(&events);
        ts.render(&[], 400, &mut out);
        assert!((out.get(1, 0) - (-3.0f32).exp()).abs() < 1e-6);
        assert!((out.get(2, 1) + (-2.0f32).exp()).abs() < 1e-6);
        assert_eq!(out.get(0, 0), 0.0);
        // High-pass: two ON steps of c at 0 and 100 µs, read at 400 µs.
        let (cutoff_hz, contrast) = (1000.0, 0.25);
        let mut hp = Method::HighPass {
            cutoff_hz,
            contrast,
        }
        .build(3, 2);
        hp.integrate(&events);
        hp.render(&[], 400, &mut out);
        let a = 2.0 * std::f64::consts::PI * cutoff_hz * 1e-6;
        let expected = contrast * ((-a * 400.0).exp() + (-a * 300.0).exp());
        assert!(
            (f64::from(out.get(1, 0)) - expected).abs() < 1e-6,
            "{}",
            out.get(1, 0)
        );
    }

    #[test]
    fn decays_stay_exact_across_rescaling() {
        // 1 ms time constant over 10 s: the scale is moved forward many times.
        let mut ts = Method::TimeSurface { tau_us: 1000.0 }.build(1, 1);
        let mut out = GrayImage::filled(1, 1, 0.0);
        for k in 0..10_000 {
            ts.integrate(&[ev(k * 1000, 0, 0, true)]);
        }
        ts.render(&[], 9_999_000 + 500, &mut out);
        assert!((out.get(0, 0) - (-0.5f32).exp()).abs() < 1e-5);
    }
}
