//! Prophesee EVT 3.0 `.raw` files: a `%` header, then 16-bit little-endian words whose
//! top 4 bits give the type. The decoder keeps a state that the words update:
//! EVT_ADDR_Y (0) sets the row; EVT_ADDR_X (2) emits one event at that column with its
//! polarity (bit 11); VECT_BASE_X (3) sets a base column and polarity; VECT_12 (4) and
//! VECT_8 (5) emit an event for each set bit of their mask at base + bit and advance
//! the base by 12 or 8; EVT_TIME_LOW (6) and EVT_TIME_HIGH (8) set timestamp bits
//! 11..0 and 23..12. A TIME_HIGH that drops by more than half its range is the 24-bit
//! counter wrapping (every 16.8 s) and adds 2²⁴ µs. EXT_TRIGGER (0xA), OTHERS (0xE)
//! and CONTINUED (7, 0xF) are skipped; reserved types are counted. Events before the
//! first TIME_HIGH have no time base and are dropped (counted).
//!
//! A TIME_LOW smaller than the one before it under the same TIME_HIGH happens in real
//! files: the shared Gen4 sample has nine, each a TIME_LOW directly followed by one
//! 3–12 µs smaller with no event between. The policy here: a TIME_LOW only ever sets
//! the low 12 bits (the latest word holds; it is never taken for a wrap of the low
//! counter, which would move the following events 4,096 µs ahead until the next
//! TIME_HIGH), and with the default [`TimeLowPolicy::Monotonic`] an event whose time
//! would fall before one already emitted gets that latest time, so timestamps never
//! decrease (what the frame builder and the sync check assume).
//! [`TimeLowPolicy::AsWritten`] keeps the words' times. The places are counted in
//! [`Evt3Reader::backward_time_lows`].

use std::path::Path;

use super::blocks::WordBlocks;
use super::header::PercentHeader;
use super::{Event, EventError, EventSource};

/// What to do with events after a TIME_LOW that went backwards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TimeLowPolicy {
    /// Never let time decrease: such events get the latest time reached (default).
    #[default]
    Monotonic,
    /// Use the time the words say, even when it is earlier than the event before.
    AsWritten,
}

/// A streaming EVT 3.0 reader.
pub struct Evt3Reader {
    words: WordBlocks,
    geometry: Option<(u16, u16)>,
    state: Decoder,
}

/// The decoder's state between words.
struct Decoder {
    policy: TimeLowPolicy,
    time_high: Option<i64>,
    time_low: i64,
    /// Multiples of 2²⁴ µs added for counter wraps.
    epoch: i64,
    latest: i64,
    y: u16,
    base_x: u16,
    on: bool,
    last_time_low: Option<i64>,
    backward_time_lows: u64,
    reserved_words: u64,
    untimed_events: u64,
}

impl Evt3Reader {
    /// Opens a file with the default (monotonic) policy.
    pub fn open(path: &Path) -> Result<Self, EventError> {
        Self::open_with(path, TimeLowPolicy::default())
    }

    /// Opens a file with the given policy for backward TIME_LOW words.
    pub fn open_with(path: &Path, policy: TimeLowPolicy) -> Result<Self, EventError> {
        let (reader, header) = PercentHeader::open_expecting(path, "EVT3", "EVT 3.0")?;
        Ok(Self {
            words: WordBlocks::new(path, reader, header.bytes, 2),
            geometry: header.geometry(),
            state: Decoder {
                policy,
                time_high: None,
                time_low: 0,
                epoch: 0,
                latest: i64::MIN,
                y: 0,
                base_x: 0,
                on: false,
                backward_time_lows: 0,
                last_time_low: None,
                reserved_words: 0,
                untimed_events: 0,
            },
        })
    }

    /// Places where a TIME_LOW was smaller than the one before it under one TIME_HIGH.
    pub fn backward_time_lows(&self) -> u64 {
        self.state.backward_time_lows
    }

    /// Words of reserved types seen.
    pub fn reserved_words(&self) -> u64 {
        self.state.reserved_words
    }

    /// Events dropped because no TIME_HIGH came before them.
    pub fn untimed_events(&self) -> u64 {
        self.state.untimed_events
    }
}

impl EventSource for Evt3Reader {
    fn geometry(&self) -> Option<(u16, u16)> {
        self.geometry
    }

    fn fraction_read(&self) -> f64 {
        self.words.fraction_read()
    }

    fn next_chunk(&mut self, out: &mut Vec<Event>) -> Result<bool, EventError> {
        let (block, _) = self.words.next()?;
        self.state.decode(block, out);
        Ok(!block.is_empty())
    }
}

impl Decoder {
    /// The time of an event decoded now (µs), or None before the first TIME_HIGH.
    fn now(&mut self) -> Option<i64> {
        let high = self.time_high?;
        let t = self.epoch + (high << 12) + self.time_low;
        let t = match self.policy {
            TimeLowPolicy::Monotonic => t.max(self.latest),
            TimeLowPolicy::AsWritten => t,
        };
        self.latest = self.latest.max(t);
        Some(t)
    }

    fn decode(&mut self, block: &[u8], out: &mut Vec<Event>) {
        for word in block.chunks_exact(2) {
            let w = u16::from_le_bytes([word[0], word[1]]);
            let payload = w & 0x0FFF;
            match w >> 12 {
                0x0 => self.y = payload & 0x7FF,
                0x2 => {
                    let Some(t_us) = self.now() else {
                        self.untimed_events += 1;
                        continue;
                    };
                    out.push(Event {
                        t_us,
                        x: payload & 0x7FF,
                        y: self.y,
                        on: payload & 0x800 != 0,
                    });
                }
                0x3 => {
                    self.base_x = payload & 0x7FF;
                    self.on = payload & 0x800 != 0;
                }
                kind @ (0x4 | 0x5) => {
                    let (mask, width) = if kind == 0x4 {
                        (payload, 12)
                    } else {
                        (payload & 0xFF, 8)
                    };
                    match self.now() {
                        Some(t_us) => {
                            let mut bits = mask;
                            while bits != 0 {
                                let i = bits.trailing_zeros() as u16;
                                bits &= bits - 1;
                                out.push(Event {
                                    t_us,
                                    x: self.base_x + i,
                                    y: self.y,
                                    on: self.on,
                                });
                            }
                        }
                        None => self.untimed_events += u64::from(mask.count_ones()),
                    }
                    self.base_x = self.base_x.wrapping_add(width);
                }
                0x6 => {
                    let low = i64::from(payload);
                    if self.last_time_low.is_some_and(|last| low < last) {
                        self.backward_time_lows += 1;
                    }
                    self.last_time_low = Some(low);
                    self.time_low = low;
                }
                0x8 => {
                    let high = i64::from(payload);
                    if let Some(previous) = self.time_high
                        && previous - high > 2048
                    {
                        self.epoch += 1 << 24;
                    }
                    self.time_high = Some(high);
                    self.last_time_low = None;
                }
                0x7 | 0xA | 0xE | 0xF => {}
                _ => self.reserved_words += 1,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(words: &[u16], name: &str) -> std::path::PathBuf {
        let path =
            std::env::temp_dir().join(format!("oscilens-evt3-{}-{name}.raw", std::process::id()));
        let mut bytes = b"% evt 3.0\n% geometry 1280x720\n".to_vec();
        for w in words {
            bytes.extend(w.to_le_bytes());
        }
        std::fs::write(&path, bytes).unwrap();
        path
    }

    fn read_all(path: &Path, policy: TimeLowPolicy) -> (Vec<Event>, Evt3Reader) {
        let mut r = Evt3Reader::open_with(path, policy).unwrap();
        let mut out = Vec::new();
        while r.next_chunk(&mut out).unwrap() {}
        (out, r)
    }

    #[test]
    fn vectors_rows_times_and_wraps_decode_and_a_backward_time_low_follows_the_policy() {
        let ev = |t_us, x, y, on| Event { t_us, x, y, on };
        let words = [
            0x2005,         // ADDR_X before any time: dropped
            0x8000 | 0xFFF, // TIME_HIGH 4095
            0x6000 | 10,    // TIME_LOW 10
            7,              // ADDR_Y 7
            0x2800 | 100,   // ADDR_X 100, ON
            0x3000 | 200,   // VECT_BASE_X 200, OFF
            0x4000 | 0x801, // VECT_12: bits 0 and 11
            0x5000 | 0x02,  // VECT_8: bit 1 at base 212
            0x6000 | 4,     // TIME_LOW goes back to 4
            0x2000 | 1,     // ADDR_X 1, OFF
            0x8000 | 1,     // TIME_HIGH wraps to 1
            0x6000,         // TIME_LOW 0
            0x2000 | 2,
            0x9000, // reserved
        ];
        let path = write(&words, "unit");
        let base = 4095 << 12;
        let (events, r) = read_all(&path, TimeLowPolicy::Monotonic);
        assert_eq!(
            events,
            vec![
                ev(base + 10, 100, 7, true),
                ev(base + 10, 200, 7, false),
                ev(base + 10, 211, 7, false),
                ev(base + 10, 213, 7, false),
                ev(base + 10, 1, 7, false),
                ev((1 << 24) + (1 << 12), 2, 7, false),
            ]
        );
        assert_eq!(
            (
                r.untimed_events(),
                r.reserved_words(),
                r.backward_time_lows()
            ),
            (1, 1, 1)
        );
        assert_eq!(r.geometry(), Some((1280, 720)));
        let (events, _) = read_all(&path, TimeLowPolicy::AsWritten);
        assert_eq!(events[4], ev(base + 4, 1, 7, false));
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.push(0);
        std::fs::write(&path, &bytes).unwrap();
        let e = Evt3Reader::open(&path)
            .unwrap()
            .next_chunk(&mut Vec::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("ends inside a word of 2 bytes"), "{e}");
        std::fs::remove_file(path).unwrap();
    }
}
