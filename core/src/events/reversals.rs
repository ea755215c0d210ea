//! Brightness reversals: the times at which a pixel's brightness stopped rising and
//! began to fall, or the other way round, recovered from its events.
//!
//! A change detector resets its reference at every event, so after a reversal the
//! first event of the other polarity comes only once the brightness has changed by
//! up to two thresholds from the last event's level: events lag a reversal by an
//! amount that depends on how fast and how far each pixel's brightness swings. Two
//! cameras looking at the same vibration from different sides swing differently, so
//! their event rates are delayed differently (tens of µs on the synthetic rig).
//!
//! The lag cancels between the two events that cross the *same* level on either side
//! of a reversal: in a run ON, ON, OFF the first ON crossed level k−1 going up and the
//! OFF crosses k−1 going down (the second ON crossed k, the reference the OFF is
//! counted from). For a brightness that is locally symmetric about its turn — any
//! smooth extremum, such as a vibration's turning point — the midpoint of those two
//! events is the time of the turn. A vibrating structure's turning points are the
//! same instants for every camera that sees it, whatever its view, which makes these
//! times a signal two cameras share sharply (written here; not from the papers).

use super::Event;

/// The last two events of one pixel.
#[derive(Debug, Clone, Copy, Default)]
struct PixelHistory {
    /// Times (µs) of the last event and the one before it.
    t: [i64; 2],
    /// Their polarities (ON = true).
    on: [bool; 2],
    /// How many of the two are set.
    seen: u8,
}

/// Turns an event stream (in time order per pixel) into reversal times.
#[derive(Debug, Clone, Default)]
pub struct Reversals {
    width: usize,
    height: usize,
    pixels: Vec<PixelHistory>,
}

impl Reversals {
    /// A detector for a sensor of `width × height` pixels (it grows if events lie
    /// outside; (0, 0) starts it empty).
    pub fn new(width: u16, height: u16) -> Self {
        let (width, height) = (width as usize, height as usize);
        Self {
            width,
            height,
            pixels: vec![PixelHistory::default(); width * height],
        }
    }

    /// The reversal `e` completes, if any: its time (µs, to half a µs), the midpoint
    /// of `e` and the event two before it at the same pixel, when those two crossed
    /// the same level in opposite directions (polarities p, p, not p).
    pub fn push(&mut self, e: &Event) -> Option<f64> {
        let (x, y) = (e.x as usize, e.y as usize);
        if x >= self.width || y >= self.height {
            self.grow(x + 1, y + 1);
        }
        let h = &mut self.pixels[y * self.width + x];
        let reversal = (h.seen == 2 && h.on[0] == h.on[1] && h.on[0] != e.on)
            .then(|| 0.5 * (e.t_us as f64 + h.t[1] as f64));
        *h = PixelHistory {
            t: [e.t_us, h.t[0]],
            on: [e.on, h.on[0]],
            seen: (h.seen + 1).min(2),
        };
        reversal
    }

    /// Makes room for at least `width × height` pixels, keeping what is known.
    fn grow(&mut self, width: usize, height: usize) {
        let (w, h) = (width.max(self.width), height.max(self.height));
        let mut pixels = vec![PixelHistory::default(); w * h];
        for y in 0..self.height {
            let row = y * self.width;
            pixels[y * w..y * w + self.width].copy_from_slice(&self.pixels[row..row + self.width]);
        }
        (self.width, self.height, self.pixels) = (w, h, pixels);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(t_us: i64, x: u16, on: bool) -> Event {
        Event { t_us, x, y: 0, on }
    }

    /// Brightness log L(t) = 1 − (t/1000 − 1)² (a turn at t = 1000 µs) crosses the
    /// levels k·0.2 + 0.03 of a change detector: the reversal found is the turn.
    #[test]
    fn the_midpoint_of_same_level_crossings_is_the_turn() {
        let level = |t: f64| 1.0 - (t / 1000.0 - 1.0).powi(2);
        let (c, mut reference) = (0.2, level(0.0) + 0.03);
        let mut events = Vec::new();
        for t in 0..2000 {
            let l = level(t as f64);
            if l >= reference + c {
                reference += c;
                events.push(event(t, 3, true));
            } else if l <= reference - c {
                reference -= c;
                events.push(event(t, 3, false));
            }
        }
        let mut r = Reversals::new(2, 1);
        let found: Vec<f64> = events.iter().filter_map(|e| r.push(e)).collect();
        assert_eq!(found.len(), 1, "{events:?}");
        assert!((found[0] - 1000.0).abs() <= 1.0, "{found:?}");
        // The first OFF lags the turn by hundreds of µs.
        let first_off = events.iter().find(|e| !e.on).unwrap();
        assert!(first_off.t_us > 1200, "{first_off:?}");
    }

    #[test]
    fn pixels_are_kept_apart_and_the_grid_grows() {
        let mut r = Reversals::new(0, 0);
        assert_eq!(r.push(&event(0, 0, true)), None);
        assert_eq!(r.push(&event(5, 7, true)), None);
        assert_eq!(r.push(&event(10, 0, true)), None);
        assert_eq!(r.push(&event(12, 7, false)), None);
        assert_eq!(r.push(&event(20, 0, false)), Some(10.0));
        assert_eq!(r.push(&event(30, 0, false)), None);
        assert_eq!(r.push(&event(40, 0, true)), Some(30.0));
    }
}
