//! Decoding an AEDAT 4.0 packet body: decompression, the event vectors, and the other
//! streams' FlatBuffers (IMU samples, triggers, frames).

use std::io::Read;

use super::{Compression, FrameImage, ImuSample, MAX_PACKET, Packet, Trigger};
use crate::events::flatbuf::{self, Table};
use crate::events::{ChunkSummary, Event};

/// Decompresses one packet body into `buf` (reused between packets); returns the
/// decompressed length, refusing more than [`MAX_PACKET`] bytes.
pub(super) fn decompress_into(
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
        Compression::Lz4 => crate::events::lz4_frame::decode(body, buf, MAX_PACKET)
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
pub(super) fn event_vector(buf: &[u8]) -> Result<(usize, usize), String> {
    let root = flatbuf::root(buf, b"EVTS")?;
    root.vector(0, 16)
        .ok_or_else(|| "a well-formed EVTS packet (event vector)".to_string())
}

/// The first and last timestamp of a packet (µs), None when it is empty.
pub(super) type TimeRange = Option<(i64, i64)>;

/// Decodes 16-byte event structs into `into` (as many as it holds); returns their
/// time range.
pub(super) fn decode_events(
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
pub(super) fn summarise_events(bytes: &[u8]) -> Result<Option<ChunkSummary>, String> {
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
pub(super) fn decode_packet(buf: &[u8]) -> Result<Packet, String> {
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

pub(super) fn decode_frame(root: &Table, buf: &[u8]) -> Result<Packet, &'static str> {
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
