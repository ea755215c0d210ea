//! Video files from high-speed cameras, read one frame at a time through
//! [`crate::frames::FrameSource`]: Photron CIH/CIHX + MRAW (`photron`), Phantom CINE
//! (`cine`), AVI (`avi`: uncompressed and MJPEG) and MP4 with H.264 (`mp4`, its
//! parameter sets in `h264`). Open any recording with
//! [`crate::frames::open`]. Written: AVI (`avi_writer`: grey or MJPEG) and H.264 MP4
//! (`mp4_writer`, through OpenH264's encoder).

pub mod avi;
pub mod avi_writer;
pub mod cine;
pub mod h264;
pub mod mp4;
pub mod mp4_table;
pub mod mp4_writer;
pub mod photron;

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use crate::frames::source::FrameError;

/// Reads `len` bytes at `offset` of an open file, naming the place when it is short.
pub(crate) fn read_at(
    file: &mut std::fs::File,
    path: &Path,
    offset: u64,
    buf: &mut [u8],
    what: &str,
) -> Result<(), FrameError> {
    file.seek(SeekFrom::Start(offset))
        .and_then(|_| file.read_exact(buf))
        .map_err(|e| FrameError::Format {
            path: path.to_path_buf(),
            offset,
            what: format!("{} bytes of {what} ({e})", buf.len()),
        })
}

/// Grey level (0–255) of an 8-bit luma sample: as stored when `full_range`, else
/// expanded from the video range 16–235 (BT.601, as ffmpeg and OpenCV do).
pub(crate) fn luma_grey(y: u8, full_range: bool) -> f32 {
    let v = f32::from(y);
    if full_range {
        v
    } else {
        ((v - 16.0) * 255.0 / 219.0).clamp(0.0, 255.0)
    }
}

/// Unpacks 12-bit samples stored two in three bytes, most significant bits first.
pub(crate) fn unpack_12(bytes: &[u8], out: &mut [f32]) {
    for (b, px) in bytes.chunks_exact(3).zip(out.chunks_exact_mut(2)) {
        let (b0, b1, b2) = (u16::from(b[0]), u16::from(b[1]), u16::from(b[2]));
        px[0] = f32::from((b0 << 4) | (b1 >> 4));
        px[1] = f32::from(((b1 & 0x0F) << 8) | b2);
    }
}

/// Unpacks 10-bit samples stored four in five bytes, most significant bits first.
pub(crate) fn unpack_10(bytes: &[u8], out: &mut [f32]) {
    for (b, px) in bytes.chunks_exact(5).zip(out.chunks_exact_mut(4)) {
        let word = b.iter().fold(0u64, |w, &x| (w << 8) | u64::from(x));
        for (k, p) in px.iter_mut().enumerate() {
            *p = ((word >> (30 - 10 * k)) & 0x3FF) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_samples_unpack_most_significant_first() {
        let mut out = [0.0; 2];
        unpack_12(&[0xAB, 0xCD, 0xEF], &mut out);
        assert_eq!(out, [f32::from(0xABCu16), f32::from(0xDEFu16)]);
        // 0x001, 0x3FF, 0x200, 0x155 packed big-endian into 40 bits.
        let word: u64 = (0x001 << 30) | (0x3FF << 20) | (0x200 << 10) | 0x155;
        let bytes: Vec<u8> = (0..5).rev().map(|k| (word >> (8 * k)) as u8).collect();
        let mut out = [0.0; 4];
        unpack_10(&bytes, &mut out);
        assert_eq!(out, [1.0, 1023.0, 512.0, 341.0]);
    }
}
