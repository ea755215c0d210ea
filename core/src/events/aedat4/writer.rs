//! The AEDAT 4.0 writer: one event stream in LZ4 or zstd packets, with the data table
//! dv-processing reads.

use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::{Compression, MAGIC, WRITE_PACKET_EVENTS};
use crate::events::{Event, EventError};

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
pub(super) struct TableEntry {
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

pub(super) fn compress(compression: Compression, plain: &[u8]) -> std::io::Result<Vec<u8>> {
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
pub(super) fn pad(buf: &mut Vec<u8>, align: usize) {
    buf.resize(buf.len().div_ceil(align) * align, 0);
}

pub(super) fn put_u32(buf: &mut [u8], at: usize, v: u32) {
    buf[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

/// Starts a size-prefixed buffer whose root table follows a vtable of `fields`
/// (offsets of each field in the table) and an object of `object_bytes`; returns the
/// buffer and the root table's position. The table starts 8-aligned.
pub(super) fn start_buffer(
    identifier: &[u8; 4],
    fields: &[u16],
    object_bytes: u16,
) -> (Vec<u8>, usize) {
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
pub(super) fn finish_buffer(mut buf: Vec<u8>) -> Vec<u8> {
    pad(&mut buf, 8);
    let size = (buf.len() - 4) as u32;
    put_u32(&mut buf, 0, size);
    buf
}

/// The IOHeader buffer and the position of its data-table field.
pub(super) fn io_header(compression: Compression, xml: &str) -> (Vec<u8>, usize) {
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
pub(super) fn event_packet(events: &[Event]) -> Vec<u8> {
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
pub(super) fn data_table(entries: &[TableEntry]) -> Vec<u8> {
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
