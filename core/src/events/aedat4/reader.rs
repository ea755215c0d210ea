//! The AEDAT 4.0 reader: the header, the packets walked in order and decompressed a
//! batch at a time on all cores, the events of one stream handed out; the data table.

use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::decode::{
    TimeRange, decode_events, decode_packet, decompress_into, event_vector, summarise_events,
};
use super::{Aedat4Stream, BATCH_BYTES, Compression, MAGIC, MAX_HEADER, MAX_PACKET, Packet};
use crate::events::flatbuf;
use crate::events::{ChunkSummary, Event, EventError, EventSource, InfoAccumulator, StreamSummary};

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
pub(super) struct PacketFile {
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
            return crate::events::summarise_by_events(self, summary, scratch);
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

/// The streams of the header's XML: each `outInfo/<id>/` node with its attributes.
pub(super) fn parse_streams(xml: &str) -> Vec<Aedat4Stream> {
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

pub(super) fn attribute<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let start = tag.find(&format!("{name}=\""))? + name.len() + 2;
    let len = tag[start..].find('"')?;
    Some(&tag[start..start + len])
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
