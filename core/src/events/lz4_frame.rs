//! LZ4 frame decoding into a reused buffer. The blocks are decoded by `lz4_flex`; the
//! frame around them (magic, flags, block sizes, end mark, skippable frames) is parsed
//! here because `lz4_flex`'s own frame reader copies every block through an internal
//! buffer, which made AEDAT 4 reading 1.6× slower. Checksums are skipped, not verified
//! (a damaged block still fails to decode or gives a packet that does not parse).

/// The magic number of an LZ4 frame.
const MAGIC: u32 = 0x184D_2204;
/// Skippable frames have magics 0x184D2A50..=0x184D2A5F.
const SKIPPABLE: u32 = 0x184D_2A50;
/// The window linked blocks may refer back into (bytes).
const WINDOW: usize = 64 * 1024;

fn u32_at(buf: &[u8], pos: usize) -> Result<u32, String> {
    buf.get(pos..pos + 4)
        .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
        .ok_or_else(|| format!("4 more bytes at {pos} of the LZ4 data"))
}

/// Decodes every frame of `input` into `out` (resized as needed, never shrunk; its
/// contents past the returned length are unspecified); returns the decoded length,
/// refusing more than `limit` bytes.
pub(crate) fn decode(input: &[u8], out: &mut Vec<u8>, limit: usize) -> Result<usize, String> {
    let mut p = 0;
    let mut len = 0;
    while p < input.len() {
        let magic = u32_at(input, p)?;
        if magic & 0xFFFF_FFF0 == SKIPPABLE {
            let size = u32_at(input, p + 4)? as usize;
            p = p
                .checked_add(8 + size)
                .ok_or("a skippable frame inside the data")?;
            continue;
        }
        if magic != MAGIC {
            return Err(format!("the LZ4 frame magic at {p}, found {magic:#010x}"));
        }
        let flags = *input.get(p + 4).ok_or("LZ4 frame flags")?;
        let bd = *input.get(p + 5).ok_or("LZ4 block descriptor")?;
        if flags >> 6 != 1 {
            return Err(format!("LZ4 frame version 01, found {:02b}", flags >> 6));
        }
        let block_checksums = flags & 0x10 != 0;
        let content_checksum = flags & 0x04 != 0;
        let block_max = match (bd >> 4) & 7 {
            4 => 64 << 10,
            5 => 256 << 10,
            6 => 1 << 20,
            7 => 4 << 20,
            other => return Err(format!("an LZ4 block size code 4 to 7, found {other}")),
        };
        p += 6 + if flags & 0x08 != 0 { 8 } else { 0 } + if flags & 0x01 != 0 { 4 } else { 0 } + 1;
        let frame_start = len;
        loop {
            let word = u32_at(input, p)?;
            p += 4;
            if word == 0 {
                break;
            }
            let size = (word & 0x7FFF_FFFF) as usize;
            let block = input
                .get(p..p + size)
                .ok_or_else(|| format!("an LZ4 block of {size} bytes at {p}, past the end"))?;
            p += size + if block_checksums { 4 } else { 0 };
            if len + block_max > limit {
                return Err(format!("at most {limit} bytes of LZ4 output"));
            }
            if out.len() < len + block_max {
                out.resize(len + block_max, 0);
            }
            if word & 0x8000_0000 != 0 {
                out[len..len + size].copy_from_slice(block);
                len += size;
            } else {
                let (before, rest) = out.split_at_mut(len);
                let dict = &before[frame_start.max(len.saturating_sub(WINDOW))..];
                len +=
                    lz4_flex::block::decompress_into_with_dict(block, &mut rest[..block_max], dict)
                        .map_err(|e| format!("an LZ4 block that decodes: {e}"))?;
            }
        }
        if content_checksum {
            p += 4;
        }
    }
    Ok(len)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn frames_from_lz4_flex_decode_and_damage_is_an_error() {
        let plain: Vec<u8> = (0..300_000u32)
            .flat_map(|i| (i / 7).to_le_bytes())
            .collect();
        let mut enc = lz4_flex::frame::FrameEncoder::new(Vec::new());
        enc.write_all(&plain).unwrap();
        let mut frame = enc.finish().unwrap();
        let mut out = Vec::new();
        let n = decode(&frame, &mut out, 1 << 30).unwrap();
        assert!(out[..n] == plain[..]);
        // Two frames back to back decode into one output.
        let twice = [frame.clone(), frame.clone()].concat();
        let n = decode(&twice, &mut out, 1 << 30).unwrap();
        assert!(n == 2 * plain.len() && out[plain.len()..n] == plain[..]);
        assert!(
            decode(&frame, &mut out, 1000)
                .unwrap_err()
                .contains("at most 1000")
        );
        let last = frame.len() - 20;
        frame.truncate(last);
        assert!(decode(&frame, &mut out, 1 << 30).is_err());
        assert!(
            decode(b"\x04\x22\x4d\x19rest", &mut out, 1 << 30)
                .unwrap_err()
                .contains("magic")
        );
    }
}
