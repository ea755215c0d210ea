//! Prophesee DAT files (`.dat`, the format of the ATIS datasets such as N-CARS): a `%`
//! header (`% Version N`, sometimes `% Width`/`% Height`), then for version 2 and later
//! one byte of event type and one of event size, then fixed-size little-endian records
//! whose first 8 bytes are a u32 timestamp (µs) and a u32 address word. Version 2+
//! addresses: x bits 13..0, y bits 27..14, polarity bit 28; version 1: x 8..0, y 16..9,
//! polarity 17. A timestamp that drops by more than half the u32 range is the counter
//! wrapping and adds 2³² µs.

use std::io::{BufReader, Read};
use std::path::Path;

use super::blocks::WordBlocks;
use super::header::PercentHeader;
use super::{Event, EventError, EventSource};

/// Address bit layout of one DAT version.
#[derive(Debug, Clone, Copy)]
struct Layout {
    x_bits: u32,
    y_shift: u32,
    y_bits: u32,
    p_shift: u32,
}

/// A streaming DAT reader.
pub struct DatReader {
    records: WordBlocks,
    record_bytes: usize,
    layout: Layout,
    geometry: Option<(u16, u16)>,
    epoch: i64,
    last: Option<u32>,
}

impl DatReader {
    /// Opens a file and reads its header.
    pub fn open(path: &Path) -> Result<Self, EventError> {
        let file = std::fs::File::open(path).map_err(|source| EventError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut reader = BufReader::new(file);
        let header = PercentHeader::read(&mut reader, path)?;
        let format = |offset: u64, what: String| EventError::Format {
            path: path.to_path_buf(),
            offset,
            what,
        };
        let version: u32 = match header.value("Version") {
            Some(v) => v
                .parse()
                .map_err(|_| format(0, format!("`% Version {v}`: a whole version number")))?,
            None => 1,
        };
        let mut offset = header.bytes;
        let record_bytes = if version >= 2 {
            let mut kind_and_size = [0u8; 2];
            reader.read_exact(&mut kind_and_size).map_err(|_| {
                format(
                    offset,
                    "the event type and size bytes after the header".into(),
                )
            })?;
            offset += 2;
            usize::from(kind_and_size[1])
        } else {
            8
        };
        if record_bytes < 8 {
            return Err(format(
                offset - 1,
                format!("an event size of at least 8 bytes, not {record_bytes}"),
            ));
        }
        let layout = if version >= 2 {
            Layout {
                x_bits: 14,
                y_shift: 14,
                y_bits: 14,
                p_shift: 28,
            }
        } else {
            Layout {
                x_bits: 9,
                y_shift: 9,
                y_bits: 8,
                p_shift: 17,
            }
        };
        Ok(Self {
            records: WordBlocks::new(path, reader, offset, record_bytes),
            record_bytes,
            layout,
            geometry: header.geometry(),
            epoch: 0,
            last: None,
        })
    }
}

impl EventSource for DatReader {
    fn geometry(&self) -> Option<(u16, u16)> {
        self.geometry
    }

    fn fraction_read(&self) -> f64 {
        self.records.fraction_read()
    }

    fn next_chunk(&mut self, out: &mut Vec<Event>) -> Result<bool, EventError> {
        let (block, _) = self.records.next()?;
        let l = self.layout;
        for r in block.chunks_exact(self.record_bytes) {
            let t = u32::from_le_bytes([r[0], r[1], r[2], r[3]]);
            let a = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
            if self
                .last
                .is_some_and(|last| last > t && last - t > u32::MAX / 2)
            {
                self.epoch += 1 << 32;
            }
            self.last = Some(t);
            out.push(Event {
                t_us: self.epoch + i64::from(t),
                x: (a & ((1 << l.x_bits) - 1)) as u16,
                y: ((a >> l.y_shift) & ((1 << l.y_bits) - 1)) as u16,
                on: (a >> l.p_shift) & 1 == 1,
            });
        }
        Ok(!block.is_empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_decode_for_both_versions_and_a_short_record_is_named() {
        let path = std::env::temp_dir().join(format!("oscilens-dat-{}.dat", std::process::id()));
        let mut bytes = b"% Version 2\n% Width 304\n% Height 240\n".to_vec();
        bytes.extend([0, 8]);
        for (t, x, y, p) in [
            (5u32, 303u32, 239u32, 1u32),
            (u32::MAX, 1, 2, 0),
            (3, 4, 5, 0),
        ] {
            bytes.extend(t.to_le_bytes());
            bytes.extend((x | (y << 14) | (p << 28)).to_le_bytes());
        }
        std::fs::write(&path, &bytes).unwrap();
        let mut r = DatReader::open(&path).unwrap();
        assert_eq!(r.geometry(), Some((304, 240)));
        let mut out = Vec::new();
        while r.next_chunk(&mut out).unwrap() {}
        let ev = |t_us, x, y, on| Event { t_us, x, y, on };
        assert_eq!(
            out,
            vec![
                ev(5, 303, 239, true),
                ev(i64::from(u32::MAX), 1, 2, false),
                ev((1 << 32) + 3, 4, 5, false)
            ]
        );
        let mut v1 = b"% Version 1\n".to_vec();
        v1.extend(7u32.to_le_bytes());
        v1.extend((300u32 | (200 << 9) | (1 << 17)).to_le_bytes());
        std::fs::write(&path, &v1).unwrap();
        let mut out = Vec::new();
        DatReader::open(&path)
            .unwrap()
            .next_chunk(&mut out)
            .unwrap();
        assert_eq!(out, vec![ev(7, 300, 200, true)]);
        bytes.truncate(bytes.len() - 3);
        std::fs::write(&path, &bytes).unwrap();
        let mut r = DatReader::open(&path).unwrap();
        let e = r.next_chunk(&mut Vec::new()).unwrap_err().to_string();
        assert!(
            e.contains("5 trailing bytes") && e.contains("byte 55"),
            "{e}"
        );
        std::fs::remove_file(path).unwrap();
    }
}
