//! iniVation AEDAT 4.0 (`.aedat4`, written by DV and dv-processing): the line
//! `#!AER-DAT4.0\r\n`, a size-prefixed `IOHeader` FlatBuffer (compression, position of
//! the data table, and an XML description of the streams), then packets — an i32
//! stream id, an i32 byte count and the body, compressed as the header says (none,
//! LZ4 frame, zstd) — and at the end an optional compressed `FileDataTable` indexing
//! them. A decompressed body is a size-prefixed FlatBuffer whose identifier names its
//! type: `EVTS` (16-byte events: i64 µs, i16 x, i16 y, bool), `IMUS`, `TRIG`, `FRME`.
//!
//! The reader walks the packets (it never needs the data table, so an interrupted
//! recording reads too), decompresses a batch of them on all cores, and hands out the
//! events of one event stream; the other streams are decoded into [`Packet`]s on
//! request and counted in the summary. The writer writes one event stream with a data
//! table that dv-processing reads (scripts/aedat4_dv.py checks that).

mod decode;
mod reader;
mod writer;

pub use reader::{Aedat4Reader, read_data_table};
pub use writer::Aedat4Writer;

use super::Event;

/// The first line of every AEDAT 4.0 file.
pub(super) const MAGIC: &[u8; 14] = b"#!AER-DAT4.0\r\n";
/// The largest header accepted (bytes).
pub(super) const MAX_HEADER: u32 = 16 << 20;
/// The largest packet accepted, compressed or not (bytes).
pub(super) const MAX_PACKET: usize = 256 << 20;
/// Compressed bytes read per batch before it is decoded in parallel.
pub(super) const BATCH_BYTES: usize = 4 << 20;
/// Events per packet written.
pub(super) const WRITE_PACKET_EVENTS: usize = 8192;

/// How packet bodies are compressed (the header's enumeration).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// Stored as is.
    None,
    /// LZ4 frame (also "LZ4 high", which decodes the same).
    Lz4,
    /// Zstandard (also "zstd high").
    Zstd,
}

impl Compression {
    fn from_header(value: i32) -> Option<Self> {
        match value {
            0 => Some(Self::None),
            1 | 2 => Some(Self::Lz4),
            3 | 4 => Some(Self::Zstd),
            _ => None,
        }
    }

    fn header_value(self) -> i32 {
        match self {
            Self::None => 0,
            Self::Lz4 => 1,
            Self::Zstd => 3,
        }
    }

    fn xml_name(self) -> &'static str {
        match self {
            Self::None => "NONE",
            Self::Lz4 => "LZ4",
            Self::Zstd => "ZSTD",
        }
    }
}

/// A stream the header describes.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Aedat4Stream {
    /// The id packets carry.
    pub id: i32,
    /// The FlatBuffer identifier of its packets (`EVTS`, `IMUS`, `TRIG`, `FRME`, …).
    pub type_identifier: String,
    /// The output's name (`events`, `imu`, …).
    pub name: String,
    /// Sensor width (px), for event and frame streams.
    pub width: Option<u16>,
    /// Sensor height (px).
    pub height: Option<u16>,
}

/// One inertial sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Timestamp (µs).
    pub t_us: i64,
    /// Temperature (°C).
    pub temperature_c: f32,
    /// Acceleration along the sensor's x, y, z (g = 9.81 m/s²).
    pub accelerometer_g: [f32; 3],
    /// Angular rate about x, y, z (°/s).
    pub gyroscope_deg_s: [f32; 3],
    /// Magnetic flux density along x, y, z (µT).
    pub magnetometer_ut: [f32; 3],
}

/// One trigger or special signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Trigger {
    /// Timestamp (µs).
    pub t_us: i64,
    /// The signal's type code as the file stores it.
    pub kind: i8,
}

/// One intensity frame (APS).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameImage {
    /// Exposure mid-point (µs).
    pub t_us: i64,
    /// OpenCV-style format code: 0 grey, 16 BGR, 24 BGRA.
    pub format: i8,
    /// Width (px).
    pub width: u16,
    /// Height (px).
    pub height: u16,
    /// Pixels, row by row from the top-left, channels interleaved.
    pub pixels: Vec<u8>,
}

/// A decoded packet.
#[derive(Debug, Clone, PartialEq)]
pub enum Packet {
    /// Polarity events.
    Events(Vec<Event>),
    /// Inertial samples.
    Imu(Vec<ImuSample>),
    /// Triggers.
    Triggers(Vec<Trigger>),
    /// An intensity frame.
    Frame(FrameImage),
    /// A stream type this reader does not decode; its identifier.
    Other(String),
}

impl Packet {
    fn elements(&self) -> u64 {
        match self {
            Self::Events(v) => v.len() as u64,
            Self::Imu(v) => v.len() as u64,
            Self::Triggers(v) => v.len() as u64,
            Self::Frame(_) => 1,
            Self::Other(_) => 0,
        }
    }

    fn time_range(&self) -> Option<(i64, i64)> {
        let range = |ts: &mut dyn Iterator<Item = i64>| {
            ts.fold(None, |r: Option<(i64, i64)>, t| {
                Some(r.map_or((t, t), |(a, b)| (a.min(t), b.max(t))))
            })
        };
        match self {
            Self::Events(v) => range(&mut v.iter().map(|e| e.t_us)),
            Self::Imu(v) => range(&mut v.iter().map(|e| e.t_us)),
            Self::Triggers(v) => range(&mut v.iter().map(|e| e.t_us)),
            Self::Frame(f) => Some((f.t_us, f.t_us)),
            Self::Other(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::reader::*;
    use super::writer::*;
    use super::*;
    use crate::events::{EventError, EventSource};
    use rand::{Rng, SeedableRng};

    fn random_events(n: usize, seed: u64) -> Vec<Event> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut t = 1_700_000_000_000_000i64;
        (0..n)
            .map(|_| {
                t += rng.random_range(0..5);
                Event {
                    t_us: t,
                    x: rng.random_range(0..640),
                    y: rng.random_range(0..480),
                    on: rng.random(),
                }
            })
            .collect()
    }

    #[test]
    fn every_compression_round_trips_exactly_with_a_consistent_data_table() {
        let events = random_events(3 * WRITE_PACKET_EVENTS + 17, 5);
        for compression in [Compression::None, Compression::Lz4, Compression::Zstd] {
            let path = std::env::temp_dir().join(format!(
                "oscilens-aedat4-{}-{compression:?}.aedat4",
                std::process::id()
            ));
            let mut w = Aedat4Writer::create(&path, 640, 480, compression).unwrap();
            w.write(&events[..100]).unwrap();
            w.write(&events[100..]).unwrap();
            assert_eq!(w.finish().unwrap(), events.len() as u64);
            let mut r = Aedat4Reader::open(&path).unwrap();
            assert_eq!(
                (r.compression(), r.geometry()),
                (compression, Some((640, 480)))
            );
            let mut back = Vec::new();
            while r.next_chunk(&mut back).unwrap() {}
            assert!(back == events, "{compression:?}");
            let table = read_data_table(&path).unwrap().unwrap();
            assert_eq!(table.len(), 4);
            assert_eq!(table.iter().map(|r| r[3]).sum::<i64>(), events.len() as i64);
            assert_eq!(table[0][4], events[0].t_us);
            assert_eq!(table[3][5], events.last().unwrap().t_us);
            // Each row points at its packet's body, 8 bytes after the packet header.
            let bytes = std::fs::read(&path).unwrap();
            for row in &table {
                let at = row[0] as usize - 8;
                let size = i32::from_le_bytes(bytes[at + 4..at + 8].try_into().unwrap());
                assert_eq!(i64::from(size), row[2]);
            }
            std::fs::remove_file(path).unwrap();
        }
    }

    #[test]
    fn damaged_files_name_the_place_and_never_panic() {
        let path =
            std::env::temp_dir().join(format!("oscilens-aedat4-bad-{}.aedat4", std::process::id()));
        let mut w = Aedat4Writer::create(&path, 64, 48, Compression::Lz4).unwrap();
        w.write(&random_events(WRITE_PACKET_EVENTS * 2, 9)).unwrap();
        w.finish().unwrap();
        let good = std::fs::read(&path).unwrap();
        let read = |bytes: &[u8]| -> Result<usize, EventError> {
            std::fs::write(&path, bytes).unwrap();
            let mut r = Aedat4Reader::open(&path)?;
            let mut n = 0;
            let mut chunk = Vec::new();
            while r.next_chunk(&mut chunk)? {
                n += chunk.len();
                chunk.clear();
            }
            Ok(n)
        };
        let e = read(&good[..10]).unwrap_err().to_string();
        assert!(e.contains("at byte 0") && e.contains("signature"), "{e}");
        let mut huge = good.clone();
        huge[14..18].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = read(&huge).unwrap_err().to_string();
        assert!(e.contains("at byte 14") && e.contains("header size"), "{e}");
        // Cut inside the second packet: the first packet's end is where it stops.
        let header_len = 18 + u32::from_le_bytes(good[14..18].try_into().unwrap()) as usize;
        let first =
            i32::from_le_bytes(good[header_len + 4..header_len + 8].try_into().unwrap()) as usize;
        let cut = header_len + 8 + first + 100;
        let e = read(&good[..cut]).unwrap_err().to_string();
        assert!(
            e.contains(&format!("at byte {}", header_len + 8 + first + 4)),
            "{e}"
        );
        // A flipped byte inside a compressed body.
        let mut flipped = good.clone();
        for b in &mut flipped[header_len + 40..header_len + 60] {
            *b ^= 0x5A;
        }
        let e = read(&flipped).unwrap_err().to_string();
        assert!(e.contains(&format!("at byte {}", header_len + 8)), "{e}");
        std::fs::remove_file(path).unwrap();
    }
}
