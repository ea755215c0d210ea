//! MP4 / QuickTime files with an H.264 (`avc1`/`avc3`) video track. The boxes are
//! checked here, then `re_mp4` parses the `moov` box (boxes only; the sample table,
//! turned into frames by [`super::mp4_table`], gives each frame's offset, size,
//! key-frame flag and presentation time; `mdat` is never loaded), and frames are decoded
//! by Cisco's OpenH264 (the `openh264` crate, built from its bundled source): 8-bit
//! 4:2:0 Baseline, Main and High profiles. Other codecs (HEVC, AV1, …) and
//! 10-bit or 4:2:2 H.264 are refused with what was found.
//!
//! A frame is decoded with the rest of its group of pictures (from the key frame before
//! it to the next one, as B-frames need); the decoded luma of up to 256 MiB of that
//! group, from the asked frame on, is kept, so reading in order decodes every frame
//! once. Grey levels are the luma, expanded from the video range 16–235 to 0–255 unless
//! the stream says it is full range. Frame times are the presentation times.

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use openh264::decoder::Decoder;
use openh264::formats::YUVSource;
use re_mp4::{MoovBox, ReadBox, StsdBoxContent};

use super::h264::{SequenceParameters, length_prefixed_to_annex_b, parse_sps};
use super::mp4_table::SampleEntry;
use crate::frames::source::{FrameError, FrameSource};
use crate::imgproc::GrayImage;

/// Decoded luma kept at most (bytes).
const CACHE_BYTES: usize = 256 << 20;

/// Decoded frames `first..first + luma.len()` (presentation order), w·h bytes each.
struct Decoded {
    first: usize,
    luma: Vec<Vec<u8>>,
}

/// An MP4 file's H.264 video track.
pub struct Mp4Reader {
    path: PathBuf,
    file: std::fs::File,
    sps: SequenceParameters,
    /// SPS and PPS in start-code form, fed before every group of pictures.
    parameter_sets: Vec<u8>,
    length_size: usize,
    /// Samples in decoding order.
    samples: Vec<SampleEntry>,
    /// Presentation index → decoding index.
    decode_index: Vec<usize>,
    /// Decoding index → presentation index.
    presentation_index: Vec<usize>,
    /// Presentation time of each frame (s), in presentation order.
    times_s: Vec<f64>,
    fps: Option<f64>,
    cache: Option<Decoded>,
}

/// Boxes whose contents are boxes, with the bytes before the first child.
const CONTAINERS: [(&[u8; 4], u64); 16] = [
    (b"moov", 0),
    (b"trak", 0),
    (b"mdia", 0),
    (b"minf", 0),
    (b"stbl", 0),
    (b"dinf", 0),
    (b"edts", 0),
    (b"mvex", 0),
    (b"moof", 0),
    (b"traf", 0),
    (b"udta", 0),
    (b"meta", 4),
    (b"stsd", 8),
    (b"avc1", 78),
    (b"avc3", 78),
    (b"hvc1", 78),
];

/// Walks the box tree in `[start, end)` of the file, checking that every box is at least
/// its header and inside its parent (re_mp4 loops forever on a box shorter than its
/// header), and lists the top-level boxes (kind, offset, size, header length) in `top`;
/// Err(offset, what was expected).
fn check_boxes(
    file: &mut std::fs::File,
    start: u64,
    end: u64,
    depth: usize,
    top: &mut Vec<([u8; 4], u64, u64, u64)>,
) -> Result<(), (u64, String)> {
    if depth > 16 {
        return Err((start, "boxes nested at most 16 deep".into()));
    }
    let mut at = start;
    while end.saturating_sub(at) >= 8 {
        let mut header = [0u8; 16];
        let n = if end - at >= 16 { 16 } else { 8 };
        file.seek(SeekFrom::Start(at))
            .and_then(|_| file.read_exact(&mut header[..n]))
            .map_err(|e| (at, format!("a box header ({e})")))?;
        let kind: [u8; 4] = header[4..8].try_into().expect("4 bytes");
        let (size, header_len) = match u32::from_be_bytes(header[..4].try_into().expect("4 bytes"))
        {
            0 if depth == 0 => (end - at, 8),
            1 if n == 16 => (
                u64::from_be_bytes(header[8..16].try_into().expect("8 bytes")),
                16,
            ),
            s => (u64::from(s), 8),
        };
        let name = String::from_utf8_lossy(&kind).into_owned();
        if size < header_len || size > end - at {
            return Err((
                at,
                format!(
                    "box '{name}' of {size} bytes to hold its {header_len}-byte header and fit in its parent ({} bytes left)",
                    end - at
                ),
            ));
        }
        if depth == 0 {
            top.push((kind, at, size, header_len));
        }
        if let Some((_, skip)) = CONTAINERS.iter().find(|(k, _)| **k == kind) {
            let children = at + header_len + skip;
            if children <= at + size {
                check_boxes(file, children, at + size, depth + 1, top)?;
            }
        }
        at += size;
    }
    Ok(())
}

impl Mp4Reader {
    /// Opens a file and reads its first H.264 video track's sample table.
    pub fn open(path: &Path) -> Result<Self, FrameError> {
        let io = |source| FrameError::Io {
            path: path.to_path_buf(),
            source,
        };
        let bad = |offset: u64, what: String| FrameError::Format {
            path: path.to_path_buf(),
            offset,
            what,
        };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let size = file.metadata().map_err(io)?.len();
        let mut top = Vec::new();
        check_boxes(&mut file, 0, size, 0, &mut top).map_err(|(offset, what)| bad(offset, what))?;
        if top.iter().any(|b| &b.0 == b"moof") {
            return Err(bad(
                0,
                "an MP4 with its samples in moov (fragmented MP4 with moof boxes is not read; remux it, e.g. ffmpeg -i in.mp4 -c copy out.mp4)".into(),
            ));
        }
        let &(_, moov_at, moov_size, header_len) = top
            .iter()
            .find(|b| &b.0 == b"moov")
            .ok_or_else(|| bad(0, "a moov box (the file's index)".into()))?;
        if header_len != 8 {
            return Err(bad(moov_at, "a moov box with a 32-bit size".into()));
        }
        let mut reader = std::io::BufReader::new(&file);
        reader.seek(SeekFrom::Start(moov_at + 8)).map_err(io)?;
        let moov = MoovBox::read_box(&mut reader, moov_size)
            .map_err(|e| bad(moov_at, format!("a readable moov box ({e})")))?;
        let trak = moov
            .traks
            .iter()
            .find(|t| &t.mdia.hdlr.handler_type.value == b"vide")
            .ok_or_else(|| bad(moov_at, "a video track".into()))?;
        let stbl = &trak.mdia.minf.stbl;
        let avc = match &stbl.stsd.contents {
            StsdBoxContent::Avc1(avc) => &avc.avcc.contents,
            other => {
                return Err(bad(
                    moov_at,
                    format!(
                        "an H.264 (avc1) video track, found {} (only H.264 is decoded)",
                        other
                            .codec_string()
                            .unwrap_or_else(|| "an unknown codec".into())
                    ),
                ));
            }
        };
        let sps_nal = avc
            .sequence_parameter_sets
            .first()
            .ok_or_else(|| bad(0, "an H.264 sequence parameter set in avcC".into()))?;
        let sps = parse_sps(&sps_nal.bytes)
            .ok_or_else(|| bad(0, "a complete H.264 sequence parameter set".into()))?;
        if sps.bit_depth != 8 || sps.chroma_format != 1 {
            return Err(bad(
                0,
                format!(
                    "8-bit 4:2:0 H.264 (OpenH264 decodes no other), found {}-bit, chroma format {} (profile {})",
                    sps.bit_depth, sps.chroma_format, sps.profile
                ),
            ));
        }
        let mut parameter_sets = Vec::new();
        for nal in avc
            .sequence_parameter_sets
            .iter()
            .chain(&avc.picture_parameter_sets)
        {
            parameter_sets.extend_from_slice(&[0, 0, 0, 1]);
            parameter_sets.extend_from_slice(&nal.bytes);
        }
        let samples = super::mp4_table::samples(stbl, size)
            .map_err(|what| bad(moov_at, format!("a consistent sample table: {what}")))?;
        if samples.is_empty() {
            return Err(bad(moov_at, "at least one frame in the video track".into()));
        }
        let mut decode_index: Vec<usize> = (0..samples.len()).collect();
        decode_index.sort_by_key(|&d| samples[d].composition_time);
        let mut presentation_index = vec![0; samples.len()];
        for (p, &d) in decode_index.iter().enumerate() {
            presentation_index[d] = p;
        }
        let timescale = f64::from(trak.mdia.mdhd.timescale.max(1));
        let first = samples[decode_index[0]].composition_time;
        let times_s = decode_index
            .iter()
            .map(|&d| (samples[d].composition_time - first) as f64 / timescale)
            .collect();
        let total: u64 = samples.iter().map(|s| s.duration).sum();
        let fps = (total > 0).then(|| samples.len() as f64 * timescale / total as f64);
        Ok(Self {
            path: path.to_path_buf(),
            file,
            sps,
            parameter_sets,
            length_size: usize::from(avc.length_size_minus_one & 3) + 1,
            samples,
            decode_index,
            presentation_index,
            times_s,
            fps,
            cache: None,
        })
    }

    /// The decoded luma samples of frame `index` (presentation order), w·h bytes row by
    /// row, as stored (video or full range, see [`Mp4Reader::full_range`]).
    pub fn read_luma(&mut self, index: usize) -> Result<&[u8], FrameError> {
        if index >= self.samples.len() {
            return Err(FrameError::Index {
                index,
                frames: self.samples.len(),
            });
        }
        let cached = |c: &Decoded| index >= c.first && index < c.first + c.luma.len();
        if !self.cache.as_ref().is_some_and(cached) {
            self.decode_group(index)?;
        }
        let cache = self.cache.as_ref().expect("decode_group fills the cache");
        Ok(&cache.luma[index - cache.first])
    }

    /// Whether the stream's luma is full range (0–255) rather than video range (16–235).
    pub fn full_range(&self) -> bool {
        self.sps.full_range
    }

    fn format_error(&self, offset: u64, what: String) -> FrameError {
        FrameError::Format {
            path: self.path.clone(),
            offset,
            what,
        }
    }

    /// Decodes the group of pictures holding presentation frame `index` and keeps the
    /// luma of its frames from `index` on.
    fn decode_group(&mut self, index: usize) -> Result<(), FrameError> {
        let d = self.decode_index[index];
        let start = (0..=d).rev().find(|&k| self.samples[k].key).unwrap_or(0);
        let end = (d + 1..self.samples.len())
            .find(|&k| self.samples[k].key)
            .unwrap_or(self.samples.len());
        let mut decoder =
            Decoder::new().map_err(|e| self.format_error(0, format!("an H.264 decoder ({e})")))?;
        let (w, h) = (self.sps.width as usize, self.sps.height as usize);
        let mut outputs: Vec<Vec<u8>> = Vec::new();
        let keep = |yuv: &dyn YUVSource| -> Result<Vec<u8>, String> {
            let (dw, dh) = yuv.dimensions();
            if (dw, dh) != (w, h) {
                return Err(format!("a {w}×{h} picture, decoded {dw}×{dh}"));
            }
            let stride = yuv.strides().0;
            Ok(yuv
                .y()
                .chunks(stride)
                .take(h)
                .flat_map(|row| &row[..w])
                .copied()
                .collect())
        };
        let mut packet = Vec::new();
        let mut data = Vec::new();
        for k in start..end {
            let s = self.samples[k];
            // Inside the file (checked by the sample table), so it fits in memory's range.
            data.resize(s.size as usize, 0);
            let what = format!("frame {}", self.presentation_index[k]);
            super::read_at(&mut self.file, &self.path, s.offset, &mut data, &what)?;
            packet.clear();
            if k == start {
                packet.extend_from_slice(&self.parameter_sets);
            }
            length_prefixed_to_annex_b(&data, self.length_size, &mut packet).map_err(|at| {
                self.format_error(
                    s.offset + at as u64,
                    format!(
                        "frame {}: a NAL unit inside the sample",
                        self.presentation_index[k]
                    ),
                )
            })?;
            let decoded = decoder.decode(&packet).map_err(|e| {
                self.format_error(
                    s.offset,
                    format!(
                        "frame {}: decodable H.264 ({e})",
                        self.presentation_index[k]
                    ),
                )
            })?;
            if let Some(yuv) = decoded {
                outputs.push(keep(&yuv).map_err(|what| self.format_error(s.offset, what))?);
            }
        }
        let rest = decoder
            .flush_remaining()
            .map_err(|e| self.format_error(0, format!("the last H.264 pictures ({e})")))?;
        for yuv in &rest {
            outputs.push(keep(yuv).map_err(|what| self.format_error(0, what))?);
        }
        // OpenH264 returns each picture as its sample is decoded (decoding order).
        let mut group: Vec<usize> = (start..end).map(|k| self.presentation_index[k]).collect();
        let pictures = outputs.len();
        let mut in_order: Vec<(usize, Vec<u8>)> = group.iter().copied().zip(outputs).collect();
        in_order.sort_unstable_by_key(|(p, _)| *p);
        group.sort_unstable();
        if pictures != group.len() || group.windows(2).any(|p| p[1] != p[0] + 1) {
            return Err(self.format_error(
                self.samples[start].offset,
                format!(
                    "a closed group of pictures: frames {}..{} gave {} pictures for {} frames",
                    group[0],
                    group[group.len() - 1] + 1,
                    pictures,
                    group.len()
                ),
            ));
        }
        let budget = (CACHE_BYTES / (w * h).max(1)).max(1);
        let skip = index - group[0];
        self.cache = Some(Decoded {
            first: index,
            luma: in_order
                .into_iter()
                .skip(skip)
                .take(budget)
                .map(|(_, l)| l)
                .collect(),
        });
        Ok(())
    }
}

impl FrameSource for Mp4Reader {
    fn frames(&self) -> usize {
        self.samples.len()
    }

    fn size(&self) -> (usize, usize) {
        (self.sps.width as usize, self.sps.height as usize)
    }

    fn bit_depth(&self) -> u8 {
        8
    }

    fn fps(&self) -> Option<f64> {
        self.fps
    }

    fn frame_time_s(&self, index: usize) -> Option<f64> {
        self.times_s.get(index).copied()
    }

    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
        let (w, h) = self.size();
        let full = self.sps.full_range;
        let luma = self.read_luma(index)?;
        Ok(GrayImage::from_fn(w, h, |x, y| {
            super::luma_grey(luma[y * w + x], full)
        }))
    }
}
