//! Frames from an event recording, as a [`FrameSource`] the trackers read like any
//! video: at a fixed rate with a chosen window (so overlapping windows, e.g. 1600 Hz
//! with 50 % overlap) or one frame per N events, by any [`Method`]. Events stream
//! through once in time order; only the current window is held. Reading frames in
//! order is the fast path; going back replays the recording from its start.
//!
//! Frame k of a fixed rate covers [t₀ + k·step, t₀ + k·step + window) with step =
//! 1/rate and t₀ the first event's time; its time is the window's end (the image
//! describes the scene up to then). A frame of N events has the time of its last
//! event.
//! Values are mapped to grey levels 0–255 with 0 at 128 and ±`full_scale` at 255/1.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use super::reconstruct::{Method, Reconstructor};
use super::{Event, EventError, EventSource, OpenOptions, open_with};
use crate::frames::source::{FrameError, FrameSource};
use crate::imgproc::GrayImage;

/// When frames are taken.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "timing", rename_all = "snake_case")]
pub enum Timing {
    /// A frame every 1/`rate_hz` s over the `window_us` before it.
    FixedRate {
        /// Frames per second.
        rate_hz: f64,
        /// Window length (µs).
        window_us: f64,
    },
    /// A frame every `events` events.
    EventCount {
        /// Events per frame.
        events: usize,
    },
}

impl Timing {
    /// A fixed rate from a window length or an overlap fraction (one of them; both
    /// must agree): window = step / (1 − overlap). Without either, the window is one
    /// step (no overlap).
    pub fn fixed(
        rate_hz: f64,
        window_ms: Option<f64>,
        overlap: Option<f64>,
    ) -> Result<Self, String> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(format!("a positive frame rate, not {rate_hz} Hz"));
        }
        let step_us = 1e6 / rate_hz;
        if let Some(o) = overlap
            && !(0.0..1.0).contains(&o)
        {
            return Err(format!("an overlap from 0 to below 1, not {o}"));
        }
        let from_overlap = overlap.map(|o| step_us / (1.0 - o));
        let window_us = match (window_ms.map(|w| w * 1e3), from_overlap) {
            (Some(w), _) if !(w.is_finite() && w > 0.0) => {
                return Err(format!("a positive window, not {} ms", w / 1e3));
            }
            (Some(w), Some(o)) if (w - o).abs() > 0.01 * o => {
                return Err(format!(
                    "a window and an overlap that agree: {:.4} ms at {rate_hz} Hz is an overlap of {:.3}",
                    w / 1e3,
                    1.0 - step_us / w
                ));
            }
            (Some(w), _) => w,
            (None, Some(o)) => o,
            (None, None) => step_us,
        };
        Ok(Self::FixedRate { rate_hz, window_us })
    }
}

/// How to make frames from events.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EventFrameOptions {
    /// When frames are taken.
    pub timing: Timing,
    /// How an image is made.
    pub method: Method,
    /// The value shown as white (and its negative as black); by default 3 events
    /// (accumulation), 1 (time surface), 3 contrast steps (high-pass).
    pub full_scale: Option<f32>,
}

impl Default for EventFrameOptions {
    /// 1000 frames/s over 1 ms windows (no overlap), Scheerlinck's high-pass filter.
    fn default() -> Self {
        Self {
            timing: Timing::FixedRate {
                rate_hz: 1000.0,
                window_us: 1000.0,
            },
            method: Method::from_name("high-pass").expect("a method"),
            full_scale: None,
        }
    }
}

impl EventFrameOptions {
    fn scale(&self) -> f32 {
        self.full_scale.unwrap_or(match self.method {
            Method::Accumulate => 3.0,
            Method::TimeSurface { .. } => 1.0,
            Method::HighPass { contrast, .. } => 3.0 * contrast as f32,
            Method::Anchored { .. } => 1.0,
        })
    }
}

/// Frames made from an event recording.
pub struct EventFrames {
    path: PathBuf,
    open: OpenOptions,
    options: EventFrameOptions,
    width: usize,
    height: usize,
    t_first: i64,
    frames: usize,
    source: Box<dyn EventSource>,
    reconstructor: Box<dyn Reconstructor>,
    /// Events read and not yet dropped, in time order; the first `integrated` of them
    /// have been given to the reconstructor.
    pending: VecDeque<Event>,
    integrated: usize,
    /// How many of the pending events the reconstructor has looked at ahead.
    looked: usize,
    /// Events read so far (for frames of N events).
    read_total: u64,
    dropped: u64,
    exhausted: bool,
    next_index: usize,
    /// Times of the frames of N events made so far (µs).
    count_times: Vec<i64>,
    chunk: Vec<Event>,
    image: GrayImage,
}

impl EventFrames {
    /// Opens a recording (one pass to find its time range, size and length).
    pub fn open(
        path: &Path,
        open: OpenOptions,
        options: EventFrameOptions,
    ) -> Result<Self, EventError> {
        let bad = |what: String| EventError::Format {
            path: path.to_path_buf(),
            offset: 0,
            what,
        };
        match options.timing {
            Timing::FixedRate { rate_hz, window_us } if !(rate_hz > 0.0 && window_us > 0.0) => {
                return Err(bad(format!(
                    "a positive rate and window, not {rate_hz} Hz over {window_us} µs"
                )));
            }
            Timing::EventCount { events: 0 } => {
                return Err(bad("at least one event per frame".into()));
            }
            _ => {}
        }
        let mut source = open_with(path, open)?;
        let s = super::info(source.as_mut())?;
        let (Some(t_first), Some(t_last)) = (s.t_first_us, s.t_last_us) else {
            return Err(bad("a recording with events; this one has none".into()));
        };
        let width = usize::from(s.width.unwrap_or(0)).max(usize::from(s.x_max.unwrap_or(0)) + 1);
        let height = usize::from(s.height.unwrap_or(0)).max(usize::from(s.y_max.unwrap_or(0)) + 1);
        let frames = match options.timing {
            Timing::FixedRate { rate_hz, window_us } => {
                let span = (t_last + 1 - t_first) as f64 - window_us;
                if span < 0.0 {
                    0
                } else {
                    (span / (1e6 / rate_hz)).floor() as usize + 1
                }
            }
            Timing::EventCount { events } => (s.events / events as u64) as usize,
        };
        Ok(Self {
            path: path.to_path_buf(),
            open,
            options,
            width,
            height,
            t_first,
            frames,
            source: open_with(path, open)?,
            reconstructor: options.method.build(width, height),
            pending: VecDeque::new(),
            integrated: 0,
            looked: 0,
            read_total: 0,
            dropped: 0,
            exhausted: false,
            next_index: 0,
            count_times: Vec::new(),
            chunk: Vec::new(),
            image: GrayImage::filled(width, height, 0.0),
        })
    }

    /// The time of frame `index` (µs, the recording's clock); for frames of N events
    /// known once the frame has been made.
    pub fn frame_time_us(&self, index: usize) -> Option<i64> {
        match self.options.timing {
            Timing::FixedRate { rate_hz, window_us } => {
                Some(self.t_first + (window_us + index as f64 * 1e6 / rate_hz).round() as i64)
            }
            Timing::EventCount { .. } => self.count_times.get(index).copied(),
        }
    }

    fn restart(&mut self) -> Result<(), EventError> {
        self.source = open_with(&self.path, self.open)?;
        self.reconstructor = self.options.method.build(self.width, self.height);
        self.pending.clear();
        self.integrated = 0;
        self.looked = 0;
        self.read_total = 0;
        self.dropped = 0;
        self.exhausted = false;
        self.next_index = 0;
        Ok(())
    }

    /// Reads chunks until `done` says enough or the recording ends.
    fn fill(
        &mut self,
        mut done: impl FnMut(&VecDeque<Event>, u64) -> bool,
    ) -> Result<(), EventError> {
        while !self.exhausted && !done(&self.pending, self.read_total) {
            self.chunk.clear();
            self.exhausted = !self.source.next_chunk(&mut self.chunk)?;
            self.read_total += self.chunk.len() as u64;
            self.pending.extend(self.chunk.iter().copied());
        }
        Ok(())
    }

    /// Gives the reconstructor the pending events up to index `upto` (exclusive).
    fn integrate(&mut self, upto: usize) {
        if upto > self.integrated {
            let events = self.pending.make_contiguous();
            self.reconstructor.integrate(&events[self.integrated..upto]);
            self.integrated = upto;
        }
    }

    /// Reads ahead to `t_us` + the reconstructor's lookahead and shows it the events
    /// before that it has not seen.
    fn look_ahead(&mut self, t_us: i64) -> Result<(), EventError> {
        let lookahead = self.reconstructor.lookahead_us();
        if lookahead == 0 {
            return Ok(());
        }
        let until = t_us + lookahead;
        self.fill(|p, _| p.back().is_some_and(|e| e.t_us >= until))?;
        let events = self.pending.make_contiguous();
        let ahead = events.partition_point(|e| e.t_us < until);
        if ahead > self.looked {
            self.reconstructor.look_ahead(&events[self.looked..ahead]);
            self.looked = ahead;
        }
        Ok(())
    }

    /// Makes the next frame; renders it when `render`.
    fn advance(&mut self, render: bool) -> Result<(), EventError> {
        let k = self.next_index;
        match self.options.timing {
            Timing::FixedRate { rate_hz, window_us } => {
                let end = self.t_first + (window_us + k as f64 * 1e6 / rate_hz).round() as i64;
                let start = end - window_us.round() as i64;
                self.fill(|p, _| p.back().is_some_and(|e| e.t_us >= end))?;
                self.look_ahead(end)?;
                let events = self.pending.make_contiguous();
                let upto = events.partition_point(|e| e.t_us < end);
                let from = events.partition_point(|e| e.t_us < start);
                self.integrate(upto);
                if render {
                    let events = self.pending.make_contiguous();
                    self.reconstructor
                        .render(&events[from..upto], end, &mut self.image);
                }
                // Keep what the next window needs.
                let next_start = end + (1e6 / rate_hz).round() as i64 - window_us.round() as i64;
                let events = self.pending.make_contiguous();
                let drop = events
                    .partition_point(|e| e.t_us < next_start)
                    .min(self.integrated);
                self.pending.drain(..drop);
                self.integrated -= drop;
                self.looked -= drop.min(self.looked);
                self.dropped += drop as u64;
            }
            Timing::EventCount { events: n } => {
                let first = (k * n) as u64;
                self.fill(|_, total| total >= first + n as u64)?;
                let from = (first - self.dropped) as usize;
                let upto = (from + n).min(self.pending.len());
                self.integrate(upto);
                let events = self.pending.make_contiguous();
                let t = events
                    .get(upto.saturating_sub(1))
                    .map_or(self.t_first, |e| e.t_us);
                if self.count_times.len() == k {
                    self.count_times.push(t);
                }
                self.look_ahead(t)?;
                let events = self.pending.make_contiguous();
                if render {
                    self.reconstructor
                        .render(&events[from..upto], t, &mut self.image);
                }
                self.pending.drain(..upto);
                self.integrated = 0;
                self.looked -= upto.min(self.looked);
                self.dropped += upto as u64;
            }
        }
        self.next_index += 1;
        Ok(())
    }
}

impl FrameSource for EventFrames {
    fn made_from_events(&self) -> bool {
        true
    }

    fn frames(&self) -> usize {
        self.frames
    }

    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn bit_depth(&self) -> u8 {
        8
    }

    fn fps(&self) -> Option<f64> {
        match self.options.timing {
            Timing::FixedRate { rate_hz, .. } => Some(rate_hz),
            Timing::EventCount { .. } => None,
        }
    }

    fn frame_time_s(&self, index: usize) -> Option<f64> {
        self.frame_time_us(index)
            .map(|t| (t - self.t_first) as f64 * 1e-6)
    }

    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
        if index >= self.frames {
            return Err(FrameError::Index {
                index,
                frames: self.frames,
            });
        }
        if index < self.next_index {
            self.restart()?;
        }
        while self.next_index <= index {
            self.advance(self.next_index == index)?;
        }
        let scale = 127.0 / self.options.scale();
        let mut out = self.image.clone();
        out.data_mut()
            .iter_mut()
            .for_each(|v| *v = (128.0 + *v * scale).clamp(0.0, 255.0));
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Events at 0, 10, 20, … µs: pixel (i mod 4, 0), ON when i is even.
    fn recording(n: usize) -> PathBuf {
        let path =
            std::env::temp_dir().join(format!("oscilens-to-frames-{}-{n}.csv", std::process::id()));
        let text: String = (0..n)
            .map(|i| format!("{},{},0,{}\n", 10 * i, i % 4, (i + 1) % 2))
            .collect();
        std::fs::write(&path, text).unwrap();
        path
    }

    fn options(timing: Timing) -> EventFrameOptions {
        EventFrameOptions {
            timing,
            method: Method::Accumulate,
            full_scale: Some(127.0),
        }
    }

    #[test]
    fn overlapping_windows_count_their_events_and_going_back_replays() {
        let path = recording(1000);
        // 10 kHz (100 µs steps) with 50 % overlap: 200 µs windows of 20 events.
        let timing = Timing::fixed(10_000.0, None, Some(0.5)).unwrap();
        assert_eq!(
            timing,
            Timing::FixedRate {
                rate_hz: 10_000.0,
                window_us: 200.0
            }
        );
        let mut f = EventFrames::open(&path, OpenOptions::default(), options(timing)).unwrap();
        // Events span 0..9990 µs: windows end at 200, 300, …, 9900 → 98 frames.
        assert_eq!(
            (f.frames(), f.size(), f.fps()),
            (98, (4, 1), Some(10_000.0))
        );
        assert_eq!(f.frame_time_s(1), Some(300e-6));
        let frame3 = f.read(3).unwrap();
        // Window [300, 500): events 30..49; pixel 0 gets i = 32, 36, 40, 44, 48 (ON).
        assert_eq!(frame3.get(0, 0), 128.0 + 5.0);
        assert_eq!(frame3.get(1, 0), 128.0 - 5.0);
        let frame5 = f.read(5).unwrap();
        assert!(f.read(3).unwrap() == frame3);
        assert!(f.read(5).unwrap() == frame5);
        assert!(f.read(98).is_err());
        // One frame per 64 events: 15 frames.
        let mut n = EventFrames::open(
            &path,
            OpenOptions::default(),
            options(Timing::EventCount { events: 64 }),
        )
        .unwrap();
        assert_eq!(n.frames(), 15);
        let frame = n.read(14).unwrap();
        assert_eq!(
            frame.get(0, 0) + frame.get(1, 0) + frame.get(2, 0) + frame.get(3, 0),
            4.0 * 128.0
        );
        assert_eq!(frame.get(0, 0), 128.0 + 16.0);
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn window_and_overlap_must_agree() {
        assert!(Timing::fixed(1600.0, Some(1.25), Some(0.5)).is_ok());
        let e = Timing::fixed(1600.0, Some(1.0), Some(0.5)).unwrap_err();
        assert!(e.contains("overlap of 0.375"), "{e}");
        assert!(Timing::fixed(1000.0, None, Some(1.0)).is_err());
        assert_eq!(
            Timing::fixed(1000.0, None, None).unwrap(),
            Timing::FixedRate {
                rate_hz: 1000.0,
                window_us: 1000.0
            }
        );
    }
}
