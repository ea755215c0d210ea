//! AVI (RIFF) files: the `hdrl` list's main header and the first video stream's
//! `strh` (frame rate = rate / scale) and `strf` (a BITMAPINFOHEADER), then the frames
//! as `##db` (uncompressed) or `##dc` (compressed) chunks of that stream inside every
//! `movi` list — of the first RIFF and of OpenDML's `AVIX` extensions, so files over
//! 1 GiB read too. The chunks are found by walking the lists once at open (headers
//! only; no index needed), and each frame is read when asked. Uncompressed 8-bit
//! (through its palette), 24- and 32-bit BGR (bottom-up unless the height is negative)
//! and MJPEG (each frame a JPEG, decoded by `image`) are converted to grey levels
//! (0.299 R + 0.587 G + 0.114 B); raw YUV (I420, YV12, YUY2) gives its luma expanded
//! from the video range 16–235 to 0–255 (BT.601, as ffmpeg and OpenCV do), and Y800 its
//! grey levels. Other codecs are refused with their four-character code named.

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;
use zune_jpeg::JpegDecoder;

use super::read_at;
use crate::frames::source::{FrameError, FrameSource};
use crate::imgproc::GrayImage;

/// How frames are stored.
#[derive(Debug, Clone, PartialEq)]
enum Codec {
    /// Rows of palette indices, with the palette's grey levels.
    Palette(Vec<f32>),
    /// Rows of BGR or BGRA samples.
    Bgr { bytes_per_pixel: usize },
    /// Each frame a JPEG.
    Mjpeg,
    /// Planar YUV (I420, IYUV, YV12): the luma plane first, limited range (16–235).
    PlanarYuv,
    /// Packed YUV 4:2:2 (YUY2, YUYV): luma in every other byte, limited range.
    PackedYuv,
    /// 8-bit grey (Y800, Y8, GREY), full range, top-down.
    Grey,
}

/// An AVI recording.
pub struct AviReader {
    path: PathBuf,
    file: std::fs::File,
    width: usize,
    height: usize,
    bottom_up: bool,
    codec: Codec,
    fps: Option<f64>,
    /// File offset and length of each frame's data.
    frames: Vec<(u64, u32)>,
}

fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

/// Most chunks walked before giving up (a bound on work for damaged files).
const MAX_CHUNKS: usize = 50_000_000;

impl AviReader {
    /// Opens a file and indexes its frames.
    pub fn open(path: &Path) -> Result<Self, FrameError> {
        let mut file = std::fs::File::open(path).map_err(|source| FrameError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let len = file.metadata().map_or(0, |m| m.len());
        let format = |offset: u64, what: String| FrameError::Format {
            path: path.to_path_buf(),
            offset,
            what,
        };
        let mut head = [0u8; 12];
        read_at(&mut file, path, 0, &mut head, "the RIFF header")?;
        if &head[..4] != b"RIFF" || &head[8..12] != b"AVI " {
            return Err(format(0, "the RIFF AVI signature".into()));
        }
        let mut stream: Option<StreamHeader> = None;
        let mut video_stream: Option<u32> = None;
        let mut frames = Vec::new();
        let mut streams_seen = 0u32;
        // Walk the top-level RIFF chunks (AVI, then any AVIX), descending into lists.
        // Ends of the lists being walked, and whether each is a `movi` list.
        let mut stack: Vec<u64> = Vec::new();
        let mut at = 0u64;
        let mut chunks = 0usize;
        let mut in_movi: Vec<bool> = Vec::new();
        while at + 8 <= len {
            chunks += 1;
            if chunks > MAX_CHUNKS {
                return Err(format(at, format!("at most {MAX_CHUNKS} chunks")));
            }
            while let Some(&end) = stack.last()
                && at >= end
            {
                stack.pop();
                in_movi.pop();
            }
            let mut h = [0u8; 12];
            let n = (len - at).min(12) as usize;
            read_at(&mut file, path, at, &mut h[..n], "a chunk header")?;
            let id = [h[0], h[1], h[2], h[3]];
            let size = u64::from(le_u32(&h, 4));
            let body = at + 8;
            let end = body + size;
            if end > len {
                // A cut recording: keep the frames that are whole.
                if frames.is_empty() {
                    return Err(format(
                        at + 4,
                        format!("a chunk of {size} bytes inside the file's {len}"),
                    ));
                }
                break;
            }
            match &id {
                b"RIFF" | b"LIST" => {
                    let kind = [h[8], h[9], h[10], h[11]];
                    stack.push(end);
                    in_movi.push(&kind == b"movi");
                    at = body + 4;
                    continue;
                }
                b"strh" => {
                    let mut b = vec![0u8; size.min(64) as usize];
                    read_at(&mut file, path, body, &mut b, "a stream header")?;
                    if b.len() >= 32 && &b[..4] == b"vids" && video_stream.is_none() {
                        let scale = le_u32(&b, 20);
                        let rate = le_u32(&b, 24);
                        video_stream = Some(streams_seen);
                        stream = Some(StreamHeader {
                            handler: [b[4], b[5], b[6], b[7]],
                            fps: (scale > 0 && rate > 0)
                                .then(|| f64::from(rate) / f64::from(scale)),
                            format: None,
                        });
                    }
                    streams_seen += 1;
                }
                b"strf" => {
                    if let Some(s) = &mut stream
                        && s.format.is_none()
                        && video_stream == Some(streams_seen - 1)
                    {
                        let mut b = vec![0u8; size.min(40 + 4 * 256) as usize];
                        read_at(&mut file, path, body, &mut b, "a stream format")?;
                        s.format = Some(b);
                    }
                }
                _ if in_movi.last() == Some(&true) => {
                    let stream_no = std::str::from_utf8(&id[..2])
                        .ok()
                        .and_then(|d| d.parse::<u32>().ok());
                    if stream_no.is_some()
                        && stream_no == video_stream
                        && (&id[2..] == b"db" || &id[2..] == b"dc")
                        && size > 0
                    {
                        frames.push((body, size as u32));
                    }
                }
                _ => {}
            }
            at = end + (size & 1);
        }
        let s = stream.ok_or_else(|| format(12, "a video stream header (strh vids)".into()))?;
        let bmp = s
            .format
            .ok_or_else(|| format(12, "the video stream's format (strf)".into()))?;
        if bmp.len() < 40 {
            return Err(format(12, "a 40-byte BITMAPINFOHEADER in strf".into()));
        }
        let width = le_u32(&bmp, 4) as i32;
        let height = le_u32(&bmp, 8) as i32;
        let bits = u16::from_le_bytes([bmp[14], bmp[15]]);
        let compression = [bmp[16], bmp[17], bmp[18], bmp[19]];
        if width <= 0 || height == 0 || width > 1 << 16 || height.unsigned_abs() > 1 << 16 {
            return Err(format(12, format!("a frame size, not {width} × {height}")));
        }
        let codec = match (&compression, bits) {
            ([0, 0, 0, 0], 8) => {
                let colours = match le_u32(&bmp, 32) {
                    0 => 256,
                    n => n.min(256) as usize,
                };
                let palette = (0..colours)
                    .map(|i| {
                        let p = bmp.get(40 + 4 * i..44 + 4 * i).unwrap_or(&[0, 0, 0, 0]);
                        luma(p[2], p[1], p[0])
                    })
                    .collect::<Vec<_>>();
                Codec::Palette(if palette.iter().all(|&v| v == 0.0) {
                    (0..256).map(|i| i as f32).collect()
                } else {
                    palette
                })
            }
            ([0, 0, 0, 0], 24) => Codec::Bgr { bytes_per_pixel: 3 },
            ([0, 0, 0, 0], 32) => Codec::Bgr { bytes_per_pixel: 4 },
            (c, _) if c.eq_ignore_ascii_case(b"MJPG") => Codec::Mjpeg,
            (c, _)
                if [b"I420", b"IYUV", b"YV12"]
                    .iter()
                    .any(|k| c.eq_ignore_ascii_case(*k)) =>
            {
                Codec::PlanarYuv
            }
            (c, _)
                if [b"YUY2", b"YUYV"]
                    .iter()
                    .any(|k| c.eq_ignore_ascii_case(*k)) =>
            {
                Codec::PackedYuv
            }
            (c, _)
                if [b"Y800", b"Y8  ", b"GREY"]
                    .iter()
                    .any(|k| c.eq_ignore_ascii_case(*k)) =>
            {
                Codec::Grey
            }
            (c, _) => {
                return Err(format(
                    12,
                    format!(
                        "uncompressed 8/24/32-bit, grey, YUV (I420, YV12, YUY2) or MJPEG frames; this stream is {} with {bits} bits (handler {})",
                        String::from_utf8_lossy(c),
                        String::from_utf8_lossy(&s.handler)
                    ),
                ));
            }
        };
        Ok(Self {
            path: path.to_path_buf(),
            file,
            width: width as usize,
            height: height.unsigned_abs() as usize,
            bottom_up: height > 0,
            codec,
            fps: s.fps,
            frames,
        })
    }
}

fn luma(r: u8, g: u8, b: u8) -> f32 {
    0.299 * f32::from(r) + 0.587 * f32::from(g) + 0.114 * f32::from(b)
}

/// The first video stream's header and format, as found.
struct StreamHeader {
    handler: [u8; 4],
    fps: Option<f64>,
    format: Option<Vec<u8>>,
}

impl FrameSource for AviReader {
    fn reopen(&self) -> Option<Result<Box<dyn FrameSource>, FrameError>> {
        Some(Self::open(&self.path).map(|r| Box::new(r) as Box<dyn FrameSource>))
    }

    fn frames(&self) -> usize {
        self.frames.len()
    }

    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn bit_depth(&self) -> u8 {
        8
    }

    fn fps(&self) -> Option<f64> {
        self.fps
    }

    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
        let &(at, size) = self.frames.get(index).ok_or(FrameError::Index {
            index,
            frames: self.frames.len(),
        })?;
        let mut data = vec![0u8; size as usize];
        self.file
            .seek(SeekFrom::Start(at))
            .and_then(|_| self.file.read_exact(&mut data))
            .map_err(|source| FrameError::Io {
                path: self.path.clone(),
                source,
            })?;
        let (w, h) = (self.width, self.height);
        let bad = |what: String| FrameError::Format {
            path: self.path.clone(),
            offset: at,
            what: format!("frame {index}: {what}"),
        };
        match &self.codec {
            Codec::Mjpeg => {
                // The luma plane alone: no colour conversion, and the decoder skips
                // the chroma's transforms (a colour frame's grey is its Y).
                let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::Luma);
                let mut decoder = JpegDecoder::new_with_options(ZCursor::new(&data[..]), options);
                let pixels = decoder.decode().map_err(|e| bad(format!("a JPEG ({e})")))?;
                let (jw, jh) = decoder
                    .info()
                    .map_or((0, 0), |i| (i.width as usize, i.height as usize));
                if (jw, jh) != (w, h) || pixels.len() != w * h {
                    return Err(bad(format!("a {w}×{h} JPEG, found {jw}×{jh}")));
                }
                Ok(
                    GrayImage::from_vec(w, h, pixels.into_iter().map(f32::from).collect())
                        .expect("the size checked above"),
                )
            }
            Codec::PlanarYuv | Codec::PackedYuv | Codec::Grey => {
                let (step, need) = match &self.codec {
                    Codec::PackedYuv => (2, 2 * w * h),
                    _ => (1, w * h),
                };
                if data.len() < need {
                    return Err(bad(format!("{need} bytes of luma, found {}", data.len())));
                }
                let full = matches!(self.codec, Codec::Grey);
                Ok(GrayImage::from_fn(w, h, |x, y| {
                    super::luma_grey(data[(y * w + x) * step], full)
                }))
            }
            codec => {
                let bpp = match codec {
                    Codec::Palette(_) => 1,
                    Codec::Bgr { bytes_per_pixel } => *bytes_per_pixel,
                    _ => unreachable!("handled above"),
                };
                let stride = (w * bpp).div_ceil(4) * 4;
                if data.len() < stride * h {
                    return Err(bad(format!(
                        "{} bytes of rows, found {}",
                        stride * h,
                        data.len()
                    )));
                }
                Ok(GrayImage::from_fn(w, h, |x, y| {
                    let row = if self.bottom_up { h - 1 - y } else { y };
                    let p = &data[row * stride + x * bpp..];
                    match codec {
                        Codec::Palette(grey) => grey.get(usize::from(p[0])).copied().unwrap_or(0.0),
                        _ => luma(p[2], p[1], p[0]),
                    }
                }))
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn chunk(id: &[u8; 4], body: &[u8]) -> Vec<u8> {
        let mut c = id.to_vec();
        c.extend((body.len() as u32).to_le_bytes());
        c.extend(body);
        if body.len() % 2 == 1 {
            c.push(0);
        }
        c
    }

    fn list(kind: &[u8; 4], items: &[Vec<u8>]) -> Vec<u8> {
        let mut body = kind.to_vec();
        items.iter().for_each(|i| body.extend(i));
        chunk(b"LIST", &body)
    }

    /// An AVI of `frames` given as (chunk id, data), with a BITMAPINFOHEADER of
    /// `width` × `height`, `bits` and `compression`, at 30000/1001 fps.
    pub(crate) fn avi(
        width: i32,
        height: i32,
        bits: u16,
        compression: &[u8; 4],
        frames: &[Vec<u8>],
    ) -> Vec<u8> {
        let mut strh = b"vids".to_vec();
        strh.extend(compression);
        strh.resize(20, 0);
        strh.extend(1001u32.to_le_bytes());
        strh.extend(30000u32.to_le_bytes());
        strh.resize(56, 0);
        let mut strf = 40u32.to_le_bytes().to_vec();
        strf.extend(width.to_le_bytes());
        strf.extend(height.to_le_bytes());
        strf.extend(1u16.to_le_bytes());
        strf.extend(bits.to_le_bytes());
        strf.extend(compression);
        strf.resize(40, 0);
        let hdrl = list(
            b"hdrl",
            &[
                chunk(b"avih", &[0; 56]),
                list(b"strl", &[chunk(b"strh", &strh), chunk(b"strf", &strf)]),
            ],
        );
        let kind = if compression == b"MJPG" {
            b"00dc"
        } else {
            b"00db"
        };
        let mut items: Vec<Vec<u8>> = frames.iter().map(|f| chunk(kind, f)).collect();
        items.insert(0, chunk(b"01wb", &[1, 2, 3]));
        let movi = list(b"movi", &items);
        let mut body = b"AVI ".to_vec();
        body.extend(hdrl);
        body.extend(movi);
        chunk(b"RIFF", &body)
    }

    fn write(name: &str, bytes: &[u8]) -> PathBuf {
        let path =
            std::env::temp_dir().join(format!("oscilens-avi-{}-{name}.avi", std::process::id()));
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn bottom_up_bgr_frames_read_top_down_in_grey() {
        // 3×2 px, 24-bit rows padded to 12 bytes, stored bottom row first.
        let frame = |f: u8| {
            let mut d = Vec::new();
            for stored in 0..2u8 {
                let y = 1 - stored;
                for x in 0..3u8 {
                    let v = 10 * f + 3 * y + x;
                    d.extend([v, v, v]);
                }
                d.extend([0, 0, 0]);
            }
            d
        };
        let path = write(
            "bgr",
            &avi(3, 2, 24, &[0; 4], &[frame(0), frame(1), frame(2)]),
        );
        let mut r = AviReader::open(&path).unwrap();
        assert_eq!((r.frames(), r.size()), (3, (3, 2)));
        assert!((r.fps().unwrap() - 29.970_03).abs() < 1e-4);
        let img = r.read(2).unwrap();
        assert!((img.get(0, 0) - 20.0).abs() < 1e-3 && (img.get(2, 1) - 25.0).abs() < 1e-3);
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn mjpeg_frames_decode_and_other_codecs_are_named() {
        let grey = image::GrayImage::from_fn(16, 8, |x, _| image::Luma([(x * 16) as u8]));
        let mut jpeg = Vec::new();
        image::DynamicImage::ImageLuma8(grey)
            .write_to(
                &mut std::io::Cursor::new(&mut jpeg),
                image::ImageFormat::Jpeg,
            )
            .unwrap();
        let path = write("mjpg", &avi(16, 8, 24, b"MJPG", &[jpeg.clone(), jpeg]));
        let mut r = AviReader::open(&path).unwrap();
        assert_eq!(r.frames(), 2);
        let img = r.read(1).unwrap();
        assert!((img.get(15, 4) - 240.0).abs() < 4.0, "{}", img.get(15, 4));
        let path2 = write("h264", &avi(16, 8, 24, b"H264", &[vec![0; 10]]));
        let e = AviReader::open(&path2).err().unwrap().to_string();
        assert!(e.contains("H264") && e.contains("MJPEG"), "{e}");
        std::fs::write(&path2, b"RIFF\0\0\0\0WAVE").unwrap();
        assert!(
            AviReader::open(&path2)
                .err()
                .unwrap()
                .to_string()
                .contains("signature")
        );
        std::fs::remove_file(path).unwrap();
        std::fs::remove_file(path2).unwrap();
    }
}
