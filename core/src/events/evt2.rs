//! Prophesee EVT 2.0 `.raw` files: an ASCII header of lines starting with `%`, then
//! 32-bit little-endian words whose top 4 bits give the type — CD_OFF (0) and CD_ON (1)
//! carry the 6 low timestamp bits (27..22), x (21..11) and y (10..0); EVT_TIME_HIGH (8)
//! carries timestamp bits 33..6; EXT_TRIGGER (0xA), OTHERS (0xE) and CONTINUED (0xF)
//! are skipped, as are reserved types (counted). CD events before the first
//! EVT_TIME_HIGH have no time base and are dropped (counted), as Prophesee's decoder
//! does. The sensor size comes from a `% geometry WxH` or `% format EVT2;width=…;
//! height=…` header line when there is one.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use super::{Event, EventError, EventSource};

/// Words read per chunk.
const CHUNK_WORDS: usize = 65_536;

/// A streaming EVT 2.0 reader.
pub struct Evt2Reader {
    path: PathBuf,
    reader: BufReader<std::fs::File>,
    /// Byte offset of the next word.
    offset: u64,
    time_high: Option<i64>,
    geometry: Option<(u16, u16)>,
    /// Words of reserved types seen.
    pub reserved_words: u64,
    /// CD events dropped because no EVT_TIME_HIGH came before them.
    pub untimed_events: u64,
    buffer: Vec<u8>,
}

impl Evt2Reader {
    /// Opens a file and reads its header.
    pub fn open(path: &Path) -> Result<Self, EventError> {
        let io = |source| EventError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        let mut reader = BufReader::new(file);
        let mut offset = 0u64;
        let mut geometry = None;
        let mut evt_version = None;
        loop {
            let peek = reader.fill_buf().map_err(io)?;
            if peek.first() != Some(&b'%') {
                break;
            }
            // A header line is short: reading one is bounded whatever the file holds.
            let mut line = Vec::new();
            let n = (&mut reader)
                .take(4097)
                .read_until(b'\n', &mut line)
                .map_err(io)?;
            offset += n as u64;
            if line.len() > 4096 {
                return Err(EventError::Format {
                    path: path.to_path_buf(),
                    offset,
                    what: "a header line longer than 4096 bytes".into(),
                });
            }
            let text = String::from_utf8_lossy(&line);
            let text = text.trim_start_matches('%').trim();
            if text == "end" {
                break;
            }
            if let Some(g) = text.strip_prefix("geometry") {
                geometry = parse_geometry(g.trim());
            }
            if let Some(f) = text.strip_prefix("format") {
                let mut fields = f.trim().split(';');
                evt_version = fields.next().map(|v| v.trim().to_string());
                let mut w = None;
                let mut h = None;
                for kv in fields {
                    if let Some((k, v)) = kv.split_once('=') {
                        match k.trim() {
                            "width" => w = v.trim().parse().ok(),
                            "height" => h = v.trim().parse().ok(),
                            _ => {}
                        }
                    }
                }
                if let (Some(w), Some(h)) = (w, h) {
                    geometry = Some((w, h));
                }
            }
            if let Some(v) = text.strip_prefix("evt") {
                evt_version = Some(format!("EVT{}", v.trim()));
            }
        }
        if let Some(v) = &evt_version
            && !v.replace([' ', '.'], "").eq_ignore_ascii_case("evt20")
            && !v.eq_ignore_ascii_case("evt2")
        {
            return Err(EventError::Format {
                path: path.to_path_buf(),
                offset: 0,
                what: format!("the header says {v}, not EVT 2.0"),
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
            reader,
            offset,
            time_high: None,
            geometry,
            reserved_words: 0,
            untimed_events: 0,
            buffer: vec![0; 4 * CHUNK_WORDS],
        })
    }
}

fn parse_geometry(text: &str) -> Option<(u16, u16)> {
    let (w, h) = text.split_once('x')?;
    Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
}

impl EventSource for Evt2Reader {
    fn geometry(&self) -> Option<(u16, u16)> {
        self.geometry
    }

    fn next_chunk(&mut self, out: &mut Vec<Event>) -> Result<bool, EventError> {
        // Fill the buffer with whole words; a short read at the end is the end.
        let mut filled = 0;
        while filled < self.buffer.len() {
            let n = self
                .reader
                .read(&mut self.buffer[filled..])
                .map_err(|source| EventError::Io {
                    path: self.path.clone(),
                    source,
                })?;
            if n == 0 {
                break;
            }
            filled += n;
        }
        if filled % 4 != 0 {
            return Err(EventError::Format {
                path: self.path.clone(),
                offset: self.offset + (filled - filled % 4) as u64,
                what: format!(
                    "{} trailing bytes: the file ends inside a 32-bit word",
                    filled % 4
                ),
            });
        }
        for word in self.buffer[..filled].chunks_exact(4) {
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
        self.offset += filled as u64;
        Ok(filled == self.buffer.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!(!r.next_chunk(&mut out).unwrap());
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
            e.contains("ends inside a 32-bit word") && e.contains("byte"),
            "{e}"
        );
        let path3 = write(&[], "% evt 3.0\n");
        let e = Evt2Reader::open(&path3).err().unwrap().to_string();
        assert!(e.contains("not EVT 2.0"), "{e}");
        std::fs::remove_file(path).unwrap();
        std::fs::remove_file(path3).unwrap();
    }
}
