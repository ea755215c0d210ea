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

use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::flatbuf::{self, Table};
use super::{ChunkSummary, Event, EventError, EventSource, InfoAccumulator, StreamSummary};

/// The first line of every AEDAT 4.0 file.
const MAGIC: &[u8; 14] = b"#!AER-DAT4.0\r\n";
/// The largest header accepted (bytes).
const MAX_HEADER: u32 = 16 << 20;
/// The largest packet accepted, compressed or not (bytes).
const MAX_PACKET: usize = 256 << 20;
/// Compressed bytes read per batch before it is decoded in parallel.
const BATCH_BYTES: usize = 4 << 20;
/// Events per packet written.
const WRITE_PACKET_EVENTS: usize = 8192;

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

/// A streaming AEDAT 4.0 reader.
pub struct Aedat4Reader {
    path: PathBuf,
    /// Where the packets come from.
    packets: PacketFile,
    compression: Compression,
    streams: Vec<Aedat4Stream>,
    event_stream: Option<i32>,
    summaries: Vec<StreamSummary>,
    /// Decoded packets not handed out yet, in file order.
    queue: std::collections::VecDeque<(i32, Packet)>,
    /// The compressed bodies of the batch being read, back to back.
    raw: Vec<u8>,
    /// Per packet of the batch: stream id, file offset of the body, range in `raw`.
    spans: Vec<(i32, u64, std::ops::Range<usize>)>,
    /// Per packet of the batch: a reused buffer and the length decompressed into it.
    plain: Vec<(Vec<u8>, usize)>,
    /// The next batch's compressed bodies and spans, read while this one decompressed,
    /// and whether that read succeeded (None: not read yet).
    raw_next: Vec<u8>,
    spans_next: Vec<(i32, u64, std::ops::Range<usize>)>,
    prefetched: Option<Result<(), EventError>>,
}

/// The packet section of an AEDAT 4 file, read in order.
struct PacketFile {
    path: PathBuf,
    file: BufReader<std::fs::File>,
    /// File offset of the next packet header.
    offset: u64,
    /// Where the packets end: the data table, or the end of the file.
    end: u64,
}

impl PacketFile {
    /// Reads packets (up to [`BATCH_BYTES`] compressed) into `raw`, back to back, with
    /// their spans; none at the end of the packets.
    fn read_batch(
        &mut self,
        raw: &mut Vec<u8>,
        spans: &mut Vec<(i32, u64, std::ops::Range<usize>)>,
    ) -> Result<(), EventError> {
        let format = |offset: u64, what: String| EventError::Format {
            path: self.path.clone(),
            offset,
            what,
        };
        let io = |source| EventError::Io {
            path: self.path.clone(),
            source,
        };
        raw.clear();
        spans.clear();
        while raw.len() < BATCH_BYTES && self.offset < self.end {
            if self.end - self.offset < 8 {
                return Err(format(self.offset, "an 8-byte packet header".into()));
            }
            let mut head = [0u8; 8];
            self.file.read_exact(&mut head).map_err(io)?;
            let id = i32::from_le_bytes(head[..4].try_into().unwrap());
            let size = i32::from_le_bytes(head[4..].try_into().unwrap());
            let body_at = self.offset + 8;
            if size < 0 || size as usize > MAX_PACKET || body_at + size as u64 > self.end {
                let remaining = self.end - body_at;
                return Err(format(
                    self.offset + 4,
                    format!(
                        "a packet size within the file's {remaining} remaining bytes, not {size}"
                    ),
                ));
            }
            let start = raw.len();
            raw.resize(start + size as usize, 0);
            self.file.read_exact(&mut raw[start..]).map_err(io)?;
            self.offset = body_at + size as u64;
            spans.push((id, body_at, start..raw.len()));
        }
        Ok(())
    }
}

impl Aedat4Reader {
    /// Opens a file; its events are those of its first event stream.
    pub fn open(path: &Path) -> Result<Self, EventError> {
        let io = |source| EventError::Io {
            path: path.to_path_buf(),
            source,
        };
        let format = |offset: u64, what: String| EventError::Format {
            path: path.to_path_buf(),
            offset,
            what,
        };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        let mut magic = [0u8; 14];
        if file.read_exact(&mut magic).is_err() || &magic != MAGIC {
            return Err(format(
                0,
                "the AEDAT 4.0 signature `#!AER-DAT4.0\\r\\n`".into(),
            ));
        }
        let mut size = [0u8; 4];
        file.read_exact(&mut size)
            .map_err(|_| format(14, "the header size".into()))?;
        let size = u32::from_le_bytes(size);
        if size > MAX_HEADER || 18 + u64::from(size) > file_len {
            return Err(format(
                14,
                format!("a header size within the file (at most {MAX_HEADER} bytes), not {size}"),
            ));
        }
        let mut blob = vec![0u8; 4 + size as usize];
        blob[..4].copy_from_slice(&size.to_le_bytes());
        file.read_exact(&mut blob[4..]).map_err(io)?;
        let header =
            flatbuf::root(&blob, b"IOHE").map_err(|w| format(18, format!("an IOHeader: {w}")))?;
        let bad_header = || format(18, "a well-formed IOHeader table".into());
        let value = header.i32(0, 0).ok_or_else(bad_header)?;
        let compression = Compression::from_header(value)
            .ok_or_else(|| format(18, format!("a compression code 0 to 4, not {value}")))?;
        let table_at = header.i64(1, -1).ok_or_else(bad_header)?;
        let xml = header.string(2).ok_or_else(bad_header)?;
        let streams = parse_streams(xml);
        let data_start = 18 + u64::from(size);
        let end = if table_at >= data_start as i64 && (table_at as u64) <= file_len {
            table_at as u64
        } else {
            file_len
        };
        let event_stream = streams
            .iter()
            .find(|s| s.type_identifier == "EVTS")
            .map(|s| s.id);
        let summaries = streams
            .iter()
            .map(|s| StreamSummary {
                id: s.id,
                kind: s.type_identifier.clone(),
                name: s.name.clone(),
                packets: 0,
                elements: 0,
                t_first_us: None,
                t_last_us: None,
            })
            .collect();
        Ok(Self {
            path: path.to_path_buf(),
            packets: PacketFile {
                path: path.to_path_buf(),
                file: BufReader::with_capacity(1 << 20, file),
                offset: data_start,
                end,
            },
            compression,
            streams,
            event_stream,
            summaries,
            queue: Default::default(),
            raw: Vec::new(),
            spans: Vec::new(),
            plain: Vec::new(),
            raw_next: Vec::new(),
            spans_next: Vec::new(),
            prefetched: None,
        })
    }

    /// The streams the header describes.
    pub fn streams(&self) -> &[Aedat4Stream] {
        &self.streams
    }

    /// How the packets are compressed.
    pub fn compression(&self) -> Compression {
        self.compression
    }

    /// Chooses the event stream [`EventSource::next_chunk`] reads.
    pub fn select_event_stream(&mut self, id: i32) -> Result<(), EventError> {
        match self.streams.iter().find(|s| s.id == id) {
            Some(s) if s.type_identifier == "EVTS" => {
                self.event_stream = Some(id);
                Ok(())
            }
            _ => Err(EventError::Format {
                path: self.path.clone(),
                offset: 0,
                what: format!("an event (EVTS) stream with id {id}"),
            }),
        }
    }

    /// The next packet of any stream with its stream id; None at the end.
    pub fn next_packet(&mut self) -> Result<Option<(i32, Packet)>, EventError> {
        if self.queue.is_empty() && self.read_batch()? {
            for i in 0..self.spans.len() {
                let (id, at, _) = self.spans[i].clone();
                let (buf, len) = &self.plain[i];
                let packet = decode_packet(&buf[..*len]).map_err(|what| self.format(at, what))?;
                self.summarise(id, packet.elements(), packet.time_range());
                self.queue.push_back((id, packet));
            }
        }
        Ok(self.queue.pop_front())
    }

    fn format(&self, offset: u64, what: String) -> EventError {
        EventError::Format {
            path: self.path.clone(),
            offset,
            what,
        }
    }

    fn summarise(&mut self, id: i32, elements: u64, range: Option<(i64, i64)>) {
        if let Some(s) = self.summaries.iter_mut().find(|s| s.id == id) {
            s.packets += 1;
            s.elements += elements;
            if let Some((a, b)) = range {
                s.t_first_us = Some(s.t_first_us.map_or(a, |t| t.min(a)));
                s.t_last_us = Some(s.t_last_us.map_or(b, |t| t.max(b)));
            }
        }
    }

    /// The batch's packets of the selected event stream: (index in the batch, file
    /// offset, offset of its event vector, events); the other packets only count
    /// towards their stream's summary.
    fn event_packets(&mut self) -> Result<Vec<(usize, u64, usize, usize)>, EventError> {
        let mut wanted = Vec::new();
        for i in 0..self.spans.len() {
            let (id, at, _) = self.spans[i].clone();
            let (buf, len) = &self.plain[i];
            let buf = &buf[..*len];
            if Some(id) == self.event_stream && buf.get(8..12) == Some(b"EVTS") {
                let (first, n) = event_vector(buf).map_err(|w| self.format(at, w))?;
                wanted.push((i, at, first, n));
            } else {
                let packet = decode_packet(buf).map_err(|what| self.format(at, what))?;
                self.summarise(id, packet.elements(), packet.time_range());
            }
        }
        Ok(wanted)
    }

    /// Reads the packets of the next batch (up to [`BATCH_BYTES`] compressed) and
    /// decompresses them on all cores into `plain`, reading the batch after it from
    /// the file meanwhile; false at the end of the packets.
    fn read_batch(&mut self) -> Result<bool, EventError> {
        match self.prefetched.take() {
            Some(read) => {
                read?;
                std::mem::swap(&mut self.raw, &mut self.raw_next);
                std::mem::swap(&mut self.spans, &mut self.spans_next);
            }
            None => self.packets.read_batch(&mut self.raw, &mut self.spans)?,
        }
        if self.spans.is_empty() {
            return Ok(false);
        }
        if self.plain.len() < self.spans.len() {
            self.plain.resize_with(self.spans.len(), Default::default);
        }
        let compression = self.compression;
        let (raw, spans, plain) = (&self.raw, &self.spans, &mut self.plain);
        let (packets, raw_next, spans_next) =
            (&mut self.packets, &mut self.raw_next, &mut self.spans_next);
        let (failed, next) = rayon::join(
            || {
                spans
                    .par_iter()
                    .zip(plain.par_iter_mut())
                    .map(|((_, at, range), (buf, len))| {
                        *len = decompress_into(compression, &raw[range.clone()], buf)
                            .map_err(|w| (*at, w))?;
                        Ok(())
                    })
                    .find_map_first(|r: Result<(), (u64, String)>| r.err())
            },
            || packets.read_batch(raw_next, spans_next),
        );
        // A failed read of the next batch is this file's error once that batch is due.
        self.prefetched = Some(next);
        if let Some((at, what)) = failed {
            return Err(self.format(at, what));
        }
        Ok(true)
    }
}

impl EventSource for Aedat4Reader {
    fn geometry(&self) -> Option<(u16, u16)> {
        let s = self
            .streams
            .iter()
            .find(|s| Some(s.id) == self.event_stream)?;
        Some((s.width?, s.height?))
    }

    fn next_chunk(&mut self, out: &mut Vec<Event>) -> Result<bool, EventError> {
        // Packets already queued by `next_packet` come first.
        if !self.queue.is_empty() {
            while let Some((id, packet)) = self.queue.pop_front() {
                if let Packet::Events(events) = packet
                    && Some(id) == self.event_stream
                {
                    out.extend_from_slice(&events);
                }
            }
            return Ok(true);
        }
        if !self.read_batch()? {
            return Ok(false);
        }
        // The selected stream's events are decoded in parallel straight into `out`.
        let wanted = self.event_packets()?;
        let total = wanted.iter().map(|w| w.3).sum();
        // Every slot of the reserved tail is written before the length covers it.
        let old = out.len();
        out.reserve(total);
        let mut slices = Vec::with_capacity(wanted.len());
        let mut rest = &mut out.spare_capacity_mut()[..total];
        for &(i, at, first, n) in &wanted {
            let (head, tail) = rest.split_at_mut(n);
            slices.push((i, at, first, head));
            rest = tail;
        }
        let plain = &self.plain;
        let decoded: Vec<Result<TimeRange, (u64, String)>> = slices
            .into_par_iter()
            .map(|(i, at, first, into)| {
                let body = &plain[i].0[4..plain[i].1];
                decode_events(&body[first..first + 16 * into.len()], into).map_err(|w| (at, w))
            })
            .collect();
        // SAFETY: `decode_events` wrote all `n` slots of each packet's slice (its input
        // holds exactly 16·n bytes), and the slices tile the first `total` spare slots.
        unsafe { out.set_len(old + total) };
        let id = self.event_stream.unwrap_or_default();
        for (d, &(_, _, _, n)) in decoded.into_iter().zip(&wanted) {
            let range = d.map_err(|(at, what)| self.format(at, what))?;
            self.summarise(id, n as u64, range);
        }
        Ok(true)
    }

    fn summarise_next(
        &mut self,
        summary: &mut InfoAccumulator,
        scratch: &mut Vec<Event>,
    ) -> Result<bool, EventError> {
        if !self.queue.is_empty() {
            return super::summarise_by_events(self, summary, scratch);
        }
        if !self.read_batch()? {
            return Ok(false);
        }
        // Each packet summarised on its own core straight from its bytes, then counted
        // in in file order: no events are made.
        let wanted = self.event_packets()?;
        let plain = &self.plain;
        let parts: Vec<Result<Option<ChunkSummary>, (u64, String)>> = wanted
            .par_iter()
            .map(|&(i, at, first, n)| {
                let body = &plain[i].0[4..plain[i].1];
                summarise_events(&body[first..first + 16 * n]).map_err(|w| (at, w))
            })
            .collect();
        let id = self.event_stream.unwrap_or_default();
        for (part, &(_, _, _, n)) in parts.into_iter().zip(&wanted) {
            let part = part.map_err(|(at, what)| self.format(at, what))?;
            self.summarise(id, n as u64, part.map(|p| p.t_range_us));
            if let Some(part) = part {
                summary.add_part(&part);
            }
        }
        Ok(true)
    }

    fn streams(&self) -> Vec<StreamSummary> {
        self.summaries.clone()
    }

    fn fraction_read(&self) -> f64 {
        // What has been handed out: the batch read ahead is not counted.
        let read = self
            .packets
            .offset
            .saturating_sub(self.raw_next.len() as u64);
        if self.packets.end == 0 {
            1.0
        } else {
            (read as f64 / self.packets.end as f64).min(1.0)
        }
    }
}

/// Decompresses one packet body into `buf` (reused between packets); returns the
/// decompressed length, refusing more than [`MAX_PACKET`] bytes.
fn decompress_into(
    compression: Compression,
    body: &[u8],
    buf: &mut Vec<u8>,
) -> Result<usize, String> {
    let too_big = || format!("a packet of at most {MAX_PACKET} bytes once decompressed");
    match compression {
        Compression::None => {
            buf.clear();
            buf.extend_from_slice(body);
            Ok(buf.len())
        }
        Compression::Lz4 => super::lz4_frame::decode(body, buf, MAX_PACKET)
            .map_err(|e| format!("an LZ4 packet body that decompresses: {e}")),
        Compression::Zstd => {
            buf.clear();
            zstd::stream::read::Decoder::with_buffer(body)
                .and_then(|d| d.take(MAX_PACKET as u64 + 1).read_to_end(buf))
                .map_err(|e| format!("a zstd packet body that decompresses: {e}"))?;
            if buf.len() > MAX_PACKET {
                return Err(too_big());
            }
            Ok(buf.len())
        }
    }
}

/// The position (in the buffer after its size prefix) and length of an `EVTS` packet's
/// event vector.
fn event_vector(buf: &[u8]) -> Result<(usize, usize), String> {
    let root = flatbuf::root(buf, b"EVTS")?;
    root.vector(0, 16)
        .ok_or_else(|| "a well-formed EVTS packet (event vector)".to_string())
}

/// The first and last timestamp of a packet (µs), None when it is empty.
type TimeRange = Option<(i64, i64)>;

/// Decodes 16-byte event structs into `into` (as many as it holds); returns their
/// time range.
fn decode_events(
    bytes: &[u8],
    into: &mut [std::mem::MaybeUninit<Event>],
) -> Result<TimeRange, String> {
    assert_eq!(bytes.len(), 16 * into.len(), "one 16-byte struct per slot");
    let (mut lo, mut hi) = (i64::MAX, i64::MIN);
    let mut negative = false;
    for (e, slot) in bytes.chunks_exact(16).zip(into.iter_mut()) {
        let t_us = i64::from_le_bytes(e[..8].try_into().unwrap());
        let x = i16::from_le_bytes([e[8], e[9]]);
        let y = i16::from_le_bytes([e[10], e[11]]);
        negative |= (x | y) < 0;
        lo = lo.min(t_us);
        hi = hi.max(t_us);
        slot.write(Event {
            t_us,
            x: x as u16,
            y: y as u16,
            on: e[12] != 0,
        });
    }
    if negative {
        return Err("non-negative event coordinates".to_string());
    }
    Ok((!into.is_empty()).then_some((lo, hi)))
}

/// The summary of 16-byte event structs, as [`decode_events`] would read them.
fn summarise_events(bytes: &[u8]) -> Result<Option<ChunkSummary>, String> {
    let (events, _) = bytes.as_chunks::<16>();
    let part = ChunkSummary::of_fields(events.len(), |i| {
        let e = &events[i];
        (
            i64::from_le_bytes([e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7]]),
            u16::from_le_bytes([e[8], e[9]]),
            u16::from_le_bytes([e[10], e[11]]),
            e[12] != 0,
        )
    });
    // A negative i16 coordinate reads as 32768 or more.
    if part.is_some_and(|p| p.x.1 >= 0x8000 || p.y.1 >= 0x8000) {
        return Err("non-negative event coordinates".to_string());
    }
    Ok(part)
}

/// Decodes a decompressed packet by its FlatBuffer identifier.
fn decode_packet(buf: &[u8]) -> Result<Packet, String> {
    let id = buf.get(8..12).ok_or("a packet of at least 12 bytes")?;
    let id: [u8; 4] = id.try_into().unwrap();
    let root = flatbuf::root(buf, &id)?;
    let bad = |what: &str| {
        format!(
            "a well-formed {} packet ({what})",
            String::from_utf8_lossy(&id)
        )
    };
    match &id {
        b"EVTS" => {
            let (first, n) = root.vector(0, 16).ok_or_else(|| bad("event vector"))?;
            let mut events = Vec::with_capacity(n);
            decode_events(
                &buf[4 + first..4 + first + 16 * n],
                &mut events.spare_capacity_mut()[..n],
            )?;
            // SAFETY: `decode_events` wrote the n slots (its input holds 16·n bytes).
            unsafe { events.set_len(n) };
            Ok(Packet::Events(events))
        }
        b"IMUS" => {
            let (first, n) = root.vector(0, 4).ok_or_else(|| bad("sample vector"))?;
            let mut samples = Vec::with_capacity(n);
            for i in 0..n {
                let t = root
                    .table_in_vector(first, i)
                    .ok_or_else(|| bad("sample"))?;
                let f = |k| t.f32(k, 0.0).ok_or_else(|| bad("sample field"));
                samples.push(ImuSample {
                    t_us: t.i64(0, 0).ok_or_else(|| bad("timestamp"))?,
                    temperature_c: f(1)?,
                    accelerometer_g: [f(2)?, f(3)?, f(4)?],
                    gyroscope_deg_s: [f(5)?, f(6)?, f(7)?],
                    magnetometer_ut: [f(8)?, f(9)?, f(10)?],
                });
            }
            Ok(Packet::Imu(samples))
        }
        b"TRIG" => {
            let (first, n) = root.vector(0, 4).ok_or_else(|| bad("trigger vector"))?;
            let mut triggers = Vec::with_capacity(n);
            for i in 0..n {
                let t = root
                    .table_in_vector(first, i)
                    .ok_or_else(|| bad("trigger"))?;
                triggers.push(Trigger {
                    t_us: t.i64(0, 0).ok_or_else(|| bad("timestamp"))?,
                    kind: t.i8(1, 0).ok_or_else(|| bad("type"))?,
                });
            }
            Ok(Packet::Triggers(triggers))
        }
        b"FRME" => decode_frame(&root, buf).map_err(bad),
        _ => Ok(Packet::Other(String::from_utf8_lossy(&id).into_owned())),
    }
}

fn decode_frame(root: &Table, buf: &[u8]) -> Result<Packet, &'static str> {
    let t_us = root.i64(0, 0).ok_or("timestamp")?;
    let format = root.i8(5, 0).ok_or("format")?;
    let width = root.i16(6, 0).ok_or("width")?;
    let height = root.i16(7, 0).ok_or("height")?;
    let (first, n) = root.vector(10, 1).ok_or("pixels")?;
    let channels = match format {
        0 => 1,
        16 => 3,
        24 => 4,
        _ => return Err("format 0, 16 or 24"),
    };
    if width < 0 || height < 0 || n != width as usize * height as usize * channels {
        return Err("pixels matching width × height × channels");
    }
    Ok(Packet::Frame(FrameImage {
        t_us,
        format,
        width: width as u16,
        height: height as u16,
        pixels: buf[4 + first..4 + first + n].to_vec(),
    }))
}

/// The streams of the header's XML: each `outInfo/<id>/` node with its attributes.
fn parse_streams(xml: &str) -> Vec<Aedat4Stream> {
    let mut streams: Vec<Aedat4Stream> = Vec::new();
    let mut current: Option<i32> = None;
    for piece in xml.split('<').skip(1) {
        if let Some(rest) = piece.strip_prefix("node ") {
            current = attribute(rest, "path").and_then(|p| {
                let after = p.split("outInfo/").nth(1)?;
                after.split('/').next()?.parse().ok()
            });
            if let Some(id) = current
                && !streams.iter().any(|s| s.id == id)
            {
                streams.push(Aedat4Stream {
                    id,
                    type_identifier: String::new(),
                    name: String::new(),
                    width: None,
                    height: None,
                });
            }
        } else if let Some(rest) = piece.strip_prefix("attr ")
            && let Some(id) = current
            && let Some(key) = attribute(rest, "key")
            && let Some((_, value)) = rest.split_once('>')
        {
            let s = streams
                .iter_mut()
                .find(|s| s.id == id)
                .expect("pushed above");
            let value = value.trim();
            match key {
                "typeIdentifier" => s.type_identifier = value.to_string(),
                "originalOutputName" => s.name = value.to_string(),
                "sizeX" => s.width = value.parse().ok(),
                "sizeY" => s.height = value.parse().ok(),
                _ => {}
            }
        }
    }
    streams.sort_by_key(|s| s.id);
    streams
}

fn attribute<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let start = tag.find(&format!("{name}=\""))? + name.len() + 2;
    let len = tag[start..].find('"')?;
    Some(&tag[start..start + len])
}

/// Writes one event stream to an AEDAT 4.0 file that dv-processing reads.
pub struct Aedat4Writer {
    path: PathBuf,
    file: BufWriter<std::fs::File>,
    compression: Compression,
    /// File offset where the header's data-table position is stored.
    table_position_at: u64,
    offset: u64,
    table: Vec<TableEntry>,
    pending: Vec<Event>,
}

/// One packet in the data table.
struct TableEntry {
    /// File offset of the packet's body (after its 8-byte header), as DV writes it.
    offset: i64,
    size: i32,
    elements: i64,
    t_start: i64,
    t_end: i64,
}

impl Aedat4Writer {
    /// Creates a file for events from a sensor of `width` × `height` px.
    pub fn create(
        path: &Path,
        width: u16,
        height: u16,
        compression: Compression,
    ) -> Result<Self, EventError> {
        let io = |source| EventError::Io {
            path: path.to_path_buf(),
            source,
        };
        let xml = format!(
            "<dv version=\"2.0\">\n    <node name=\"outInfo\" path=\"/mainloop/Recorder/outInfo/\">\n        <node name=\"0\" path=\"/mainloop/Recorder/outInfo/0/\">\n            <attr key=\"compression\" type=\"string\">{}</attr>\n            <attr key=\"originalModuleName\" type=\"string\">oscilens</attr>\n            <attr key=\"originalOutputName\" type=\"string\">events</attr>\n            <attr key=\"typeDescription\" type=\"string\">Array of events (polarity ON/OFF).</attr>\n            <attr key=\"typeIdentifier\" type=\"string\">EVTS</attr>\n            <node name=\"info\" path=\"/mainloop/Recorder/outInfo/0/info/\">\n                <attr key=\"sizeX\" type=\"int\">{width}</attr>\n                <attr key=\"sizeY\" type=\"int\">{height}</attr>\n                <attr key=\"source\" type=\"string\">Oscilens</attr>\n                <attr key=\"tsOffset\" type=\"long\">0</attr>\n            </node>\n        </node>\n    </node>\n</dv>\n",
            compression.xml_name()
        );
        let (header, table_field) = io_header(compression, &xml);
        let mut file = BufWriter::new(std::fs::File::create(path).map_err(io)?);
        file.write_all(MAGIC).map_err(io)?;
        file.write_all(&header).map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            compression,
            table_position_at: (MAGIC.len() + table_field) as u64,
            offset: (MAGIC.len() + header.len()) as u64,
            table: Vec::new(),
            pending: Vec::new(),
        })
    }

    /// Queues events; full packets are written as they fill.
    pub fn write(&mut self, events: &[Event]) -> Result<(), EventError> {
        for chunk in events.chunks(WRITE_PACKET_EVENTS) {
            self.pending.extend_from_slice(chunk);
            if self.pending.len() >= WRITE_PACKET_EVENTS {
                let full: Vec<Event> = self.pending.drain(..WRITE_PACKET_EVENTS).collect();
                self.write_packet(&full)?;
            }
        }
        Ok(())
    }

    fn write_packet(&mut self, events: &[Event]) -> Result<(), EventError> {
        if events.is_empty() {
            return Ok(());
        }
        let body =
            compress(self.compression, &event_packet(events)).map_err(|source| EventError::Io {
                path: self.path.clone(),
                source,
            })?;
        let io = |source| EventError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(&0i32.to_le_bytes()).map_err(io)?;
        self.file
            .write_all(&(body.len() as i32).to_le_bytes())
            .map_err(io)?;
        self.file.write_all(&body).map_err(io)?;
        self.table.push(TableEntry {
            offset: self.offset as i64 + 8,
            size: body.len() as i32,
            elements: events.len() as i64,
            t_start: events.iter().map(|e| e.t_us).min().unwrap_or(0),
            t_end: events.iter().map(|e| e.t_us).max().unwrap_or(0),
        });
        self.offset += 8 + body.len() as u64;
        Ok(())
    }

    /// Writes the last packet and the data table; returns the events written.
    pub fn finish(mut self) -> Result<u64, EventError> {
        let rest = std::mem::take(&mut self.pending);
        self.write_packet(&rest)?;
        let io = |source| EventError::Io {
            path: self.path.clone(),
            source,
        };
        let table = compress(self.compression, &data_table(&self.table)).map_err(io)?;
        self.file.write_all(&table).map_err(io)?;
        let table_at = self.offset as i64;
        let mut file = self.file.into_inner().map_err(|e| io(e.into_error()))?;
        file.seek(SeekFrom::Start(self.table_position_at))
            .map_err(io)?;
        file.write_all(&table_at.to_le_bytes()).map_err(io)?;
        file.sync_all().map_err(io)?;
        Ok(self.table.iter().map(|e| e.elements as u64).sum())
    }
}

fn compress(compression: Compression, plain: &[u8]) -> std::io::Result<Vec<u8>> {
    match compression {
        Compression::None => Ok(plain.to_vec()),
        Compression::Lz4 => {
            let mut enc = lz4_flex::frame::FrameEncoder::new(Vec::new());
            enc.write_all(plain)?;
            enc.finish().map_err(std::io::Error::other)
        }
        Compression::Zstd => zstd::bulk::compress(plain, 3),
    }
}

/// Pads `buf` with zeros to a multiple of `align` bytes.
fn pad(buf: &mut Vec<u8>, align: usize) {
    buf.resize(buf.len().div_ceil(align) * align, 0);
}

fn put_u32(buf: &mut [u8], at: usize, v: u32) {
    buf[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

/// Starts a size-prefixed buffer whose root table follows a vtable of `fields`
/// (offsets of each field in the table) and an object of `object_bytes`; returns the
/// buffer and the root table's position. The table starts 8-aligned.
fn start_buffer(identifier: &[u8; 4], fields: &[u16], object_bytes: u16) -> (Vec<u8>, usize) {
    let mut buf = vec![0u8; 8];
    buf.extend_from_slice(identifier);
    let vtable = buf.len();
    buf.extend(((4 + 2 * fields.len()) as u16).to_le_bytes());
    buf.extend(object_bytes.to_le_bytes());
    for f in fields {
        buf.extend(f.to_le_bytes());
    }
    pad(&mut buf, 8);
    let table = buf.len();
    buf.resize(table + object_bytes as usize, 0);
    put_u32(&mut buf, 4, (table - 4) as u32);
    buf[table..table + 4].copy_from_slice(&((table - vtable) as i32).to_le_bytes());
    (buf, table)
}

/// Closes a buffer: pads it and writes its size prefix.
fn finish_buffer(mut buf: Vec<u8>) -> Vec<u8> {
    pad(&mut buf, 8);
    let size = (buf.len() - 4) as u32;
    put_u32(&mut buf, 0, size);
    buf
}

/// The IOHeader buffer and the position of its data-table field.
fn io_header(compression: Compression, xml: &str) -> (Vec<u8>, usize) {
    // Fields: compression (i32) @4, dataTablePosition (i64) @8, infoNode @16.
    let (mut buf, table) = start_buffer(b"IOHE", &[4, 8, 16], 20);
    buf[table + 4..table + 8].copy_from_slice(&compression.header_value().to_le_bytes());
    buf[table + 8..table + 16].copy_from_slice(&(-1i64).to_le_bytes());
    let string = buf.len();
    put_u32(&mut buf, table + 16, (string - (table + 16)) as u32);
    buf.extend((xml.len() as u32).to_le_bytes());
    buf.extend(xml.as_bytes());
    buf.push(0);
    (finish_buffer(buf), table + 8)
}

/// An `EVTS` packet: a table with one vector of 16-byte event structs.
fn event_packet(events: &[Event]) -> Vec<u8> {
    let (mut buf, table) = start_buffer(b"EVTS", &[4], 8);
    // The vector's length sits 4 bytes before its 8-aligned elements.
    let vector = buf.len() + 4;
    buf.resize(vector, 0);
    put_u32(&mut buf, table + 4, (vector - (table + 4)) as u32);
    buf.extend((events.len() as u32).to_le_bytes());
    buf.reserve(16 * events.len());
    for e in events {
        buf.extend(e.t_us.to_le_bytes());
        buf.extend((e.x as i16).to_le_bytes());
        buf.extend((e.y as i16).to_le_bytes());
        buf.extend([u8::from(e.on), 0, 0, 0]);
    }
    finish_buffer(buf)
}

/// The `FTAB` data table: one FileDataDefinition table per packet.
fn data_table(entries: &[TableEntry]) -> Vec<u8> {
    let (mut buf, table) = start_buffer(b"FTAB", &[4], 8);
    let vector = buf.len();
    put_u32(&mut buf, table + 4, (vector - (table + 4)) as u32);
    buf.extend((entries.len() as u32).to_le_bytes());
    let slots = buf.len();
    buf.resize(slots + 4 * entries.len(), 0);
    // One vtable for every definition: ByteOffset @8, PacketInfo @40, NumElements @16,
    // TimestampStart @24, TimestampEnd @32, in a 48-byte table.
    let vtable = buf.len();
    for v in [14u16, 48, 8, 40, 16, 24, 32] {
        buf.extend(v.to_le_bytes());
    }
    for (i, e) in entries.iter().enumerate() {
        pad(&mut buf, 8);
        let t = buf.len();
        buf.resize(t + 48, 0);
        put_u32(&mut buf, slots + 4 * i, (t - (slots + 4 * i)) as u32);
        buf[t..t + 4].copy_from_slice(&((t - vtable) as i32).to_le_bytes());
        buf[t + 8..t + 16].copy_from_slice(&e.offset.to_le_bytes());
        buf[t + 16..t + 24].copy_from_slice(&e.elements.to_le_bytes());
        buf[t + 24..t + 32].copy_from_slice(&e.t_start.to_le_bytes());
        buf[t + 32..t + 40].copy_from_slice(&e.t_end.to_le_bytes());
        buf[t + 40..t + 44].copy_from_slice(&0i32.to_le_bytes());
        buf[t + 44..t + 48].copy_from_slice(&e.size.to_le_bytes());
    }
    finish_buffer(buf)
}

/// Reads a file's data table: (byte offset of the packet's body, stream id, body size,
/// elements, first and last timestamp) per packet; None when the file has none.
pub fn read_data_table(path: &Path) -> Result<Option<Vec<[i64; 6]>>, EventError> {
    let reader = Aedat4Reader::open(path)?;
    let io = |source| EventError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file_len = std::fs::metadata(path).map_err(io)?.len();
    if reader.packets.end == file_len {
        return Ok(None);
    }
    let mut file = reader.packets.file.into_inner();
    file.seek(SeekFrom::Start(reader.packets.end)).map_err(io)?;
    let mut body = Vec::new();
    file.take(MAX_PACKET as u64)
        .read_to_end(&mut body)
        .map_err(io)?;
    let format = |what: String| EventError::Format {
        path: path.to_path_buf(),
        offset: reader.packets.end,
        what,
    };
    let mut plain = Vec::new();
    let len = decompress_into(reader.compression, &body, &mut plain).map_err(format)?;
    plain.truncate(len);
    let root = flatbuf::root(&plain, b"FTAB").map_err(|w| format(format!("a data table: {w}")))?;
    let bad = || format("a well-formed data table".into());
    let (first, n) = root.vector(0, 4).ok_or_else(bad)?;
    let mut rows = Vec::with_capacity(n);
    for i in 0..n {
        let t = root.table_in_vector(first, i).ok_or_else(bad)?;
        let info = t.i64(1, 0).ok_or_else(bad)?;
        rows.push([
            t.i64(0, 0).ok_or_else(bad)?,
            info & 0xFFFF_FFFF,
            info >> 32,
            t.i64(2, 0).ok_or_else(bad)?,
            t.i64(3, 0).ok_or_else(bad)?,
            t.i64(4, 0).ok_or_else(bad)?,
        ]);
    }
    Ok(Some(rows))
}

#[cfg(test)]
mod tests {
    use super::*;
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
