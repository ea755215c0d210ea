//! A reconstruction that shows what a scene looks like, not only what moved: the
//! "range-anchored" count image. Per-pixel filters (accumulation, time surfaces,
//! Scheerlinck's high-pass) show a vibrating marker as a bipolar crescent — where it is
//! minus where it was — and never the parts that do not change; a tracker needs the
//! whole disc. Written here (no published method does this without learned weights):
//!
//! 1. Each pixel's level is 2·(#ON − #OFF) + the polarity of its last event, in half
//!    events: its log intensity in units of the contrast threshold, up to a constant and
//!    a slow drift, half a step past the last crossed threshold (where the true level
//!    lies on average). Inside a run of same-polarity events the level at the frame's
//!    time goes on at the run's rate for up to one step.
//! 2. Looking `window` both ways of the frame's time t, the pixel's lowest and highest
//!    levels are its darkest and brightest states; the image is (level(t) − lowest) /
//!    contrast, the contrast being the largest range in the pixel's 3×3 neighbourhood
//!    (so a marker edge crossed so fast that the refractory period ate events is still
//!    full), or the full contrast — the 99th percentile of all ranges — where that is
//!    less than half of it. A window covering at least one vibration period anchors
//!    every swept pixel; the drift within it is small.
//! 3. A pixel whose range is under `min_range` events has not changed: the cores of
//!    markers that never leave them, and the static background. Unchanged pixels are
//!    bright (1) when they are enclosed — a group that does not touch the sensor's edge
//!    within the changing pixels dilated by one (which closes one-pixel gaps in a rim),
//!    at most `max_fill_px` large, with that wall's unchanged pixels around it — or
//!    when changing pixels lie within four pixels on both sides, across or along (the
//!    core of a marker moving across, which leaks out where its rim slides along
//!    itself). Other unchanged pixels are 0.
//! 4. A changing pixel that never swings through the whole contrast is partly covered
//!    at both ends: next to bright unchanged pixels it is anchored to its brightest
//!    state (1), next to dark ones to its darkest (0), next to both halfway.
//!
//! The image needs events up to t + window (the frame source reads ahead; see
//! [`super::reconstruct::Reconstructor::lookahead_us`]); the lowest and highest levels
//! are kept per block of window/4 in a ring, so memory is a few images whatever the
//! length of the recording. Values: 0 (darkest) to 1 (brightest), per pixel. What no
//! event shows stays unknown: a marker that moves less than about a quarter pixel
//! makes too few events to be seen at all.

use super::Event;
use super::reconstruct::Reconstructor;
use crate::imgproc::GrayImage;

/// Blocks per window.
const BLOCKS_PER_WINDOW: i64 = 4;

/// How far (px) an unchanged pixel may be from changing ones on both sides to count as
/// inside a marker: half of a 9 px marker.
const CORE_REACH_PX: usize = 4;

/// Each pixel's level in half events: 2·(#ON − #OFF) plus the polarity of its last
/// event (±1). A pixel's true log intensity lies between its last crossed threshold
/// and the next one in the direction it was going, half a step past on average; the
/// extra ±1 removes that bias (a marker edge would otherwise trail by half a step).
struct Levels {
    half: Vec<i32>,
    last: Vec<i8>,
}

impl Levels {
    fn new(n: usize) -> Self {
        Self {
            half: vec![0; n],
            last: vec![0; n],
        }
    }

    /// Adds an event at pixel `i`; returns the new level.
    fn add(&mut self, i: usize, on: bool) -> i32 {
        let p: i8 = if on { 1 } else { -1 };
        let v = self.half[i] - i32::from(self.last[i]) + 2 * i32::from(p) + i32::from(p);
        self.half[i] = v;
        self.last[i] = p;
        v
    }
}

/// [`Levels`] with the timing of each pixel's last events, for the level between them.
struct TimedLevels {
    levels: Levels,
    /// Time of the last event (µs).
    last_t: Vec<i64>,
    /// The interval before it (µs); negative when the last two events had opposite
    /// polarities.
    interval: Vec<f32>,
}

impl TimedLevels {
    fn new(n: usize) -> Self {
        Self {
            levels: Levels::new(n),
            last_t: vec![i64::MIN; n],
            interval: vec![-1.0; n],
        }
    }

    /// [`Levels::add`] for an event at `t_us`, keeping its timing.
    fn add(&mut self, i: usize, on: bool, t_us: i64) {
        let same = self.levels.last[i] == if on { 1 } else { -1 };
        self.interval[i] = if same && self.last_t[i] != i64::MIN {
            (t_us - self.last_t[i]).max(1) as f32
        } else {
            -1.0
        };
        self.last_t[i] = t_us;
        self.levels.add(i, on);
    }

    /// How far (in half events) the level at `t_us` is beyond [`Levels::half`]: a
    /// pixel in a run of same-polarity events goes on at the run's rate for up to one
    /// step; otherwise it is half a step past (already counted).
    fn extrapolation(&self, i: usize, t_us: i64) -> f32 {
        let interval = self.interval[i];
        if interval <= 0.0 {
            return 0.0;
        }
        let f = ((t_us - self.last_t[i]) as f32 / interval).min(1.0);
        f32::from(self.levels.last[i]) * (2.0 * f - 1.0)
    }
}

/// The lowest and highest level of every pixel in one block of time.
struct Block {
    index: i64,
    low: Vec<i32>,
    high: Vec<i32>,
}

/// The range-anchored reconstruction.
pub struct Anchored {
    width: usize,
    height: usize,
    window_us: i64,
    block_us: i64,
    min_range: i32,
    max_fill_px: usize,
    /// Levels at the frame's time (events given to `integrate`).
    count: TimedLevels,
    /// Levels at the read-ahead time (events given to `look_ahead`).
    lead: Levels,
    /// Blocks of the read-ahead counts, oldest first.
    blocks: std::collections::VecDeque<Block>,
    // Per-frame scratch.
    low: Vec<i32>,
    high: Vec<i32>,
    range: Vec<i32>,
    label: Vec<u32>,
    wall: Vec<bool>,
    stack: Vec<usize>,
}

impl Anchored {
    /// A reconstruction for a `width` × `height` sensor looking `window_us` (µs) both
    /// ways; pixels changing by fewer than `min_range` events count as unchanged, and
    /// enclosed unchanged groups up to `max_fill_px` pixels are filled.
    pub fn new(
        width: usize,
        height: usize,
        window_us: f64,
        min_range: u32,
        max_fill_px: usize,
    ) -> Self {
        let window_us = (window_us.round() as i64).max(BLOCKS_PER_WINDOW);
        let n = width * height;
        Self {
            width,
            height,
            window_us,
            block_us: window_us / BLOCKS_PER_WINDOW,
            min_range: 2 * min_range.max(1) as i32,
            max_fill_px,
            count: TimedLevels::new(n),
            lead: Levels::new(n),
            blocks: std::collections::VecDeque::new(),
            low: vec![0; n],
            high: vec![0; n],
            range: vec![0; n],
            label: vec![0; n],
            wall: vec![false; n],
            stack: Vec::new(),
        }
    }

    fn index(&self, e: &Event) -> Option<usize> {
        let (x, y) = (usize::from(e.x), usize::from(e.y));
        (x < self.width && y < self.height).then(|| y * self.width + x)
    }

    /// The block of time `t_us`, opened (from the current read-ahead counts) if new.
    fn block_for(&mut self, t_us: i64) -> &mut Block {
        let index = t_us.div_euclid(self.block_us);
        if self.blocks.back().is_none_or(|b| b.index < index) {
            // Blocks older than two windows are no longer needed; one is reused.
            let keep_from = index - 2 * BLOCKS_PER_WINDOW - 2;
            let mut recycled = None;
            while self.blocks.front().is_some_and(|b| b.index < keep_from) {
                recycled = self.blocks.pop_front();
            }
            let mut block = recycled.unwrap_or(Block {
                index,
                low: Vec::new(),
                high: Vec::new(),
            });
            block.index = index;
            block.low.clone_from(&self.lead.half);
            block.high.clone_from(&self.lead.half);
            self.blocks.push_back(block);
        }
        self.blocks.back_mut().expect("a block was just pushed")
    }

    /// The full contrast (events): the 99th percentile of the changing pixels' ranges,
    /// i.e. what a pixel the marker wholly covers and uncovers swings by.
    fn full_contrast(&self) -> i32 {
        let mut ranges: Vec<i32> = self
            .range
            .iter()
            .copied()
            .filter(|&r| r >= self.min_range)
            .collect();
        if ranges.is_empty() {
            return self.min_range;
        }
        let k = (ranges.len() * 99 / 100).min(ranges.len() - 1);
        *ranges.select_nth_unstable(k).1
    }

    /// Sets the unchanged pixels inside markers to 1 in `out` and the other unchanged
    /// ones to 0: inside are enclosed small groups with the wall's unchanged pixels
    /// around them, and pixels with changing ones within reach on both sides.
    fn fill_unchanged(&mut self, out: &mut [f32]) {
        let (w, h) = (self.width, self.height);
        self.label.fill(0);
        self.wall.fill(false);
        for y in 0..h {
            for x in 0..w {
                if self.range[y * w + x] >= self.min_range {
                    for yy in y.saturating_sub(1)..(y + 2).min(h) {
                        for xx in x.saturating_sub(1)..(x + 2).min(w) {
                            self.wall[yy * w + xx] = true;
                        }
                    }
                }
            }
        }
        let mut group = Vec::new();
        let mut around = Vec::new();
        let mut next_label = 0u32;
        for start in 0..w * h {
            if self.wall[start] || self.label[start] != 0 {
                continue;
            }
            next_label += 1;
            group.clear();
            around.clear();
            let mut touches_edge = false;
            self.stack.push(start);
            self.label[start] = next_label;
            while let Some(i) = self.stack.pop() {
                group.push(i);
                let (x, y) = (i % w, i / w);
                touches_edge |= x == 0 || y == 0 || x + 1 == w || y + 1 == h;
                let neighbours = [
                    (x > 0).then(|| i - 1),
                    (x + 1 < w).then(|| i + 1),
                    (y > 0).then(|| i - w),
                    (y + 1 < h).then(|| i + w),
                ];
                for j in neighbours.into_iter().flatten() {
                    if self.wall[j] {
                        around.push(j);
                    } else if self.label[j] == 0 {
                        self.label[j] = next_label;
                        self.stack.push(j);
                    }
                }
            }
            let value = if touches_edge || group.len() > self.max_fill_px || around.is_empty() {
                0.0
            } else {
                1.0
            };
            for &i in &group {
                out[i] = value;
            }
            // The unchanged pixels of the wall around a filled group are inside the
            // marker's rim too.
            if value > 0.0 {
                for &j in &around {
                    if self.range[j] < self.min_range {
                        out[j] = value;
                    }
                }
            }
        }
        // The corners of that belt (diagonal to the group).
        let unchanged = |i: usize| self.range[i] < self.min_range;
        let corners: Vec<usize> = (0..w * h)
            .filter(|&i| unchanged(i) && self.wall[i] && out[i] == 0.0)
            .filter(|&i| {
                let (x, y) = (i % w, i / w);
                [
                    (x > 0).then(|| i - 1),
                    (x + 1 < w).then(|| i + 1),
                    (y > 0).then(|| i - w),
                    (y + 1 < h).then(|| i + w),
                ]
                .into_iter()
                .flatten()
                .any(|j| unchanged(j) && self.wall[j] && out[j] > 0.0)
            })
            .collect();
        for i in corners {
            out[i] = 1.0;
        }
        // A core that leaks out between the parts of the rim that do not change (a
        // marker moving across, whose top and bottom edges slide along themselves):
        // unchanged pixels with changing ones at most CORE_REACH_PX away on both sides,
        // across or along.
        let changing = |x: usize, y: usize| self.range[y * w + x] >= self.min_range;
        let r = CORE_REACH_PX;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if !unchanged(i) || out[i] > 0.0 {
                    continue;
                }
                let left = (1..=r).any(|d| x >= d && changing(x - d, y));
                let right = (1..=r).any(|d| x + d < w && changing(x + d, y));
                let up = (1..=r).any(|d| y >= d && changing(x, y - d));
                let down = (1..=r).any(|d| y + d < h && changing(x, y + d));
                if (left && right) || (up && down) {
                    out[i] = 1.0;
                }
            }
        }
    }
}

impl Reconstructor for Anchored {
    fn lookahead_us(&self) -> i64 {
        self.window_us
    }

    fn look_ahead(&mut self, events: &[Event]) {
        for e in events {
            let Some(i) = self.index(e) else { continue };
            let v = self.lead.add(i, e.on);
            let block = self.block_for(e.t_us);
            block.low[i] = block.low[i].min(v);
            block.high[i] = block.high[i].max(v);
        }
    }

    fn integrate(&mut self, events: &[Event]) {
        for e in events {
            if let Some(i) = self.index(e) {
                self.count.add(i, e.on, e.t_us);
            }
        }
    }

    fn render(&mut self, _window: &[Event], t_us: i64, out: &mut GrayImage) {
        let (first, last) = (
            (t_us - self.window_us).div_euclid(self.block_us),
            (t_us + self.window_us).div_euclid(self.block_us),
        );
        self.low.clone_from(&self.count.levels.half);
        self.high.clone_from(&self.count.levels.half);
        for b in self
            .blocks
            .iter()
            .filter(|b| (first..=last).contains(&b.index))
        {
            for ((l, h), (bl, bh)) in self
                .low
                .iter_mut()
                .zip(self.high.iter_mut())
                .zip(b.low.iter().zip(&b.high))
            {
                *l = (*l).min(*bl);
                *h = (*h).max(*bh);
            }
        }
        for ((r, h), l) in self.range.iter_mut().zip(&self.high).zip(&self.low) {
            *r = h - l;
        }
        let full = self.full_contrast();
        let (w, hgt) = (self.width, self.height);
        let data = out.data_mut();
        data.fill(0.0);
        self.fill_unchanged(data);
        for y in 0..hgt {
            for x in 0..w {
                let i = y * w + x;
                if self.range[i] < self.min_range {
                    continue;
                }
                let (mut contrast, mut bright, mut dark) = (0, false, false);
                for yy in y.saturating_sub(1)..(y + 2).min(hgt) {
                    for xx in x.saturating_sub(1)..(x + 2).min(w) {
                        let j = yy * w + xx;
                        contrast = contrast.max(self.range[j]);
                        if self.range[j] < self.min_range {
                            if data[j] > 0.0 {
                                bright = true;
                            } else {
                                dark = true;
                            }
                        }
                    }
                }
                if 2 * contrast < full {
                    contrast = full;
                }
                let c = contrast as f32;
                let above_low = ((self.count.levels.half[i] - self.low[i]) as f32
                    + self.count.extrapolation(i, t_us))
                    / c;
                let slack = 1.0 - self.range[i] as f32 / c;
                // A pixel that never swings through the whole contrast is partly
                // covered at both ends: beside the marker's core it is anchored to the
                // bright end, beside unchanged background to the dark end, between both
                // halfway.
                data[i] = match (bright, dark) {
                    (true, false) => above_low + slack,
                    (true, true) => above_low + 0.5 * slack,
                    _ => above_low,
                }
                .clamp(0.0, 1.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(t_us: i64, x: u16, y: u16, on: bool) -> Event {
        Event { t_us, x, y, on }
    }

    #[test]
    fn a_pixel_is_anchored_to_its_darkest_state_and_an_enclosed_core_is_filled() {
        // 17×17 sensor; the square ring of pixels at 2 and 14 around the 11×11 core
        // goes bright at 1 ms (3 ON events each) and dark at 3 ms; the core never
        // changes.
        let ring: Vec<(u16, u16)> = (2..15)
            .flat_map(|y| (2..15).map(move |x| (x, y)))
            .filter(|&(x, y)| x == 2 || x == 14 || y == 2 || y == 14)
            .collect();
        let mut events = Vec::new();
        for (t, on) in [(1000, true), (3000, false)] {
            for k in 0..3 {
                events.extend(ring.iter().map(|&(x, y)| ev(t + k, x, y, on)));
            }
        }
        let frame = |t: i64, max_fill_px: usize| {
            let mut a = Anchored::new(17, 17, 4000.0, 2, max_fill_px);
            let ahead: Vec<Event> = events
                .iter()
                .copied()
                .filter(|e| e.t_us < t + 4000)
                .collect();
            let now: Vec<Event> = events.iter().copied().filter(|e| e.t_us < t).collect();
            a.look_ahead(&ahead);
            a.integrate(&now);
            let mut out = GrayImage::filled(17, 17, 9.0);
            a.render(&[], t, &mut out);
            out
        };
        let bright = frame(2000, 100);
        assert_eq!(bright.get(2, 8), 1.0, "the ring at its brightest");
        assert_eq!(bright.get(8, 8), 1.0, "the enclosed core");
        assert_eq!(bright.get(3, 3), 1.0, "the core's corner beside the ring");
        assert_eq!(bright.get(0, 0), 0.0, "unchanged and on the edge");
        let dark = frame(4000, 100);
        assert_eq!((dark.get(2, 8), dark.get(8, 8)), (0.0, 1.0));
        // The 9×9 group left inside the wall is larger than max_fill_px = 4, and the
        // core is too wide for changing pixels within reach on both sides.
        let unfilled = frame(2000, 4);
        assert_eq!(
            (unfilled.get(2, 8), unfilled.get(8, 8), unfilled.get(3, 8)),
            (1.0, 0.0, 0.0)
        );
    }

    #[test]
    fn levels_sit_half_a_step_past_the_last_crossing() {
        let mut l = Levels::new(1);
        assert_eq!([l.add(0, true), l.add(0, true), l.add(0, false)], [3, 5, 1]);
    }
}
