//! Prophesee EVT 2.0 `.raw` files: an ASCII header of lines starting with `%`, then
//! 32-bit little-endian words whose top 4 bits give the type — CD_OFF (0) and CD_ON (1)
//! carry the 6 low timestamp bits (27..22), x (21..11) and y (10..0); EVT_TIME_HIGH (8)
//! carries timestamp bits 33..6; EXT_TRIGGER (0xA), OTHERS (0xE) and CONTINUED (0xF)
//! are skipped, as are reserved types (counted). CD events before the first
//! EVT_TIME_HIGH have no time base and are dropped (counted), as Prophesee's decoder
//! does. The sensor size comes from a `% geometry WxH` or `% format EVT2;width=…;
//! height=…` header line when there is one.

use std::path::Path;

use super::blocks::WordBlocks;
use super::header::PercentHeader;
use super::{Event, EventError, EventSource};

/// A streaming EVT 2.0 reader.
pub struct Evt2Reader {
    words: WordBlocks,
    time_high: Option<i64>,
    geometry: Option<(u16, u16)>,
    /// Words of reserved types seen.
    pub reserved_words: u64,
    /// CD events dropped because no EVT_TIME_HIGH came before them.
    pub untimed_events: u64,
}

impl Evt2Reader {
    /// Opens a file and reads its header.
    pub fn open(path: &Path) -> Result<Self, EventError> {
        let (reader, header) = PercentHeader::open_expecting(path, "EVT2", "EVT 2.0")?;
        Ok(Self {
            words: WordBlocks::new(path, reader, header.bytes, 4),
            time_high: None,
            geometry: header.geometry(),
            reserved_words: 0,
            untimed_events: 0,
        })
    }
}

impl EventSource for Evt2Reader {
    fn geometry(&self) -> Option<(u16, u16)> {
        self.geometry
    }

    fn fraction_read(&self) -> f64 {
        self.words.fraction_read()
    }

    fn next_chunk(&mut self, out: &mut Vec<Event>) -> Result<bool, EventError> {
        let (block, _) = self.words.next()?;
        for word in block.chunks_exact(4) {
            let w = u32::from_le_bytes([word[0], word[1], word[2], word[3]]);
            match w >> 28 {
                0 | 1 => {
                    let Some(high) = self.time_high else {
                        self.untimed_events += 1;
                        continue;
                    };
                    out.push(Event {
                        t_us: (high << 6) | ((w >> 22) & 0x3F) as i64,
                        x: ((w >> 11) & 0x7FF) as u16,
                        y: (w & 0x7FF) as u16,
                        on: w >> 28 == 1,
                    });
                }
                8 => self.time_high = Some((w & 0x0FFF_FFFF) as i64),
                0xA | 0xE | 0xF => {}
                _ => self.reserved_words += 1,
            }
        }
        Ok(!block.is_empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn write(words: &[u32], header: &str) -> PathBuf {
        let path = std::env::temp_dir().join(format!(
            "oscilens-evt2-{}-{}.raw",
            std::process::id(),
            words.len()
        ));
        let mut bytes = header.as_bytes().to_vec();
        for w in words {
            bytes.extend(w.to_le_bytes());
        }
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn words_decode_into_timed_events_and_bad_files_say_where() {
        let cd = |on: u32, ts: u32, x: u32, y: u32| (on << 28) | (ts << 22) | (x << 11) | y;
        let words = [
            cd(1, 5, 1, 1), // before any time base: dropped
            (8 << 28) | 1000,
            cd(1, 7, 639, 479),
            cd(0, 63, 12, 34),
            (0xA << 28) | 77,
            (3 << 28) | 1,
        ];
        let path = write(&words, "% evt 2.0\n% geometry 640x480\n% end\n");
        let mut r = Evt2Reader::open(&path).unwrap();
        assert_eq!(r.geometry(), Some((640, 480)));
        let mut out = Vec::new();
        while r.next_chunk(&mut out).unwrap() {}
        assert_eq!(
            out,
            vec![
                Event {
                    t_us: 1000 * 64 + 7,
                    x: 639,
                    y: 479,
                    on: true
                },
                Event {
                    t_us: 1000 * 64 + 63,
                    x: 12,
                    y: 34,
                    on: false
                },
            ]
        );
        assert_eq!((r.untimed_events, r.reserved_words), (1, 1));
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.push(0);
        std::fs::write(&path, &bytes).unwrap();
        let e = Evt2Reader::open(&path)
            .unwrap()
            .next_chunk(&mut out)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("ends inside a word of 4 bytes") && e.contains("byte"),
            "{e}"
        );
        let path3 = write(&[], "% evt 3.0\n");
        let e = Evt2Reader::open(&path3).err().unwrap().to_string();
        assert!(e.contains("not EVT 2.0"), "{e}");
        std::fs::remove_file(path).unwrap();
        std::fs::remove_file(path3).unwrap();
    }
}
