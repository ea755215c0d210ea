//! Writes 8-bit frames as an AVI file (RIFF, one video stream with an `idx1` index):
//! grey `Y800` frames (top-down), or MJPEG — each frame a baseline JPEG, as the
//! low-cost USB stereo cameras of the binocular method record (colour, YCbCr 4:2:0).
//! Streamed: each frame is written when given and the header's counts are filled in
//! by [`AviWriter::finish`]. Plain RIFF: up to 1 GiB of frames (no OpenDML
//! extension). Written here because the crates that write AVI encode through ffmpeg
//! or need a codec of their own; both codecs are read by [`super::avi::AviReader`],
//! ffmpeg and OpenCV.

use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::frames::source::FrameError;
use crate::imgproc::GrayImage;

/// Largest size of the frames' data written into one file (bytes).
const MAX_DATA: u64 = 1 << 30;

/// How the frames are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AviCodec {
    /// 8-bit grey, uncompressed.
    Y800,
    /// Each frame a colour JPEG of this quality (1–100).
    Mjpeg {
        /// The JPEG quality (1–100; 90 is a camera's usual).
        quality: u8,
    },
}

/// An AVI file being written.
pub struct AviWriter {
    path: PathBuf,
    file: BufWriter<std::fs::File>,
    size: (usize, usize),
    fps: f64,
    codec: AviCodec,
    /// Offset of each frame's chunk from the `movi` list's type field, and its size.
    index: Vec<(u32, u32)>,
    /// Bytes of chunks written into `movi` so far.
    movi_bytes: u64,
    movi_start: u64,
}

fn u32le(v: u32) -> [u8; 4] {
    v.to_le_bytes()
}

impl AviWriter {
    /// Creates `path` for grey frames of `width` × `height` px at `fps` frames/s.
    pub fn create(path: &Path, size: (usize, usize), fps: f64) -> Result<Self, FrameError> {
        Self::create_with(path, size, fps, AviCodec::Y800)
    }

    /// Creates `path` for frames of `width` × `height` px at `fps` frames/s, stored
    /// as `codec` says.
    pub fn create_with(
        path: &Path,
        (width, height): (usize, usize),
        fps: f64,
        codec: AviCodec,
    ) -> Result<Self, FrameError> {
        let bad = |what: String| FrameError::Format {
            path: path.to_path_buf(),
            offset: 0,
            what,
        };
        if width == 0 || height == 0 || width > 65_535 || height > 65_535 {
            return Err(bad(format!("frames of {width}×{height} px")));
        }
        if !(fps > 0.0 && fps.is_finite() && fps < 4e6) {
            return Err(bad(format!("a frame rate of {fps} frames/s")));
        }
        if let AviCodec::Mjpeg { quality } = codec
            && !(1..=100).contains(&quality)
        {
            return Err(bad(format!("a JPEG quality of {quality} (1 to 100)")));
        }
        let file = std::fs::File::create(path).map_err(|source| FrameError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut w = Self {
            path: path.to_path_buf(),
            file: BufWriter::new(file),
            size: (width, height),
            fps,
            codec,
            index: Vec::new(),
            movi_bytes: 0,
            movi_start: 0,
        };
        w.headers(0).map_err(|e| w.io(e))?;
        w.movi_start = w.file.stream_position().map_err(|e| w.io(e))?;
        w.file.write_all(b"LIST\0\0\0\0movi").map_err(|e| w.io(e))?;
        Ok(w)
    }

    fn io(&self, source: std::io::Error) -> FrameError {
        FrameError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// The size of one frame's image as the headers state it (bytes).
    fn image_bytes(&self) -> u32 {
        let channels = match self.codec {
            AviCodec::Y800 => 1,
            AviCodec::Mjpeg { .. } => 3,
        };
        (self.size.0 * self.size.1 * channels) as u32
    }

    /// The handler / compression code and bits per pixel.
    fn fourcc(&self) -> (&'static [u8; 4], u16) {
        match self.codec {
            AviCodec::Y800 => (b"Y800", 8),
            AviCodec::Mjpeg { .. } => (b"MJPG", 24),
        }
    }

    /// The chunk id of a frame: uncompressed (`db`) or compressed (`dc`).
    fn chunk_id(&self) -> &'static [u8; 4] {
        match self.codec {
            AviCodec::Y800 => b"00db",
            AviCodec::Mjpeg { .. } => b"00dc",
        }
    }

    /// RIFF header, `hdrl` list (main header, stream header, stream format).
    fn headers(&mut self, frames: u32) -> std::io::Result<()> {
        let (w, h) = (self.size.0 as u32, self.size.1 as u32);
        let rate = (self.fps * 1000.0).round() as u32;
        let image_bytes = self.image_bytes();
        let (fourcc, bits) = self.fourcc();
        let f = &mut self.file;
        f.write_all(b"RIFF\0\0\0\0AVI ")?;
        // hdrl = 4 + (8 + 56) + (8 + 4 + (8 + 56) + (8 + 40)) = 192 bytes.
        f.write_all(b"LIST")?;
        f.write_all(&u32le(192))?;
        f.write_all(b"hdrl")?;
        f.write_all(b"avih")?;
        f.write_all(&u32le(56))?;
        f.write_all(&u32le((1e6 / self.fps).round() as u32))?;
        f.write_all(&u32le(
            (self.fps * image_bytes as f64).min(u32::MAX as f64) as u32
        ))?;
        f.write_all(&u32le(0))?;
        f.write_all(&u32le(0x10))?; // AVIF_HASINDEX
        f.write_all(&u32le(frames))?;
        f.write_all(&u32le(0))?;
        f.write_all(&u32le(1))?;
        f.write_all(&u32le(image_bytes))?;
        f.write_all(&u32le(w))?;
        f.write_all(&u32le(h))?;
        f.write_all(&[0; 16])?;
        f.write_all(b"LIST")?;
        f.write_all(&u32le(116))?;
        f.write_all(b"strl")?;
        f.write_all(b"strh")?;
        f.write_all(&u32le(56))?;
        f.write_all(b"vids")?;
        f.write_all(fourcc)?;
        f.write_all(&[0; 12])?; // flags, priority, language, initial frames
        f.write_all(&u32le(1000))?; // scale
        f.write_all(&u32le(rate))?;
        f.write_all(&u32le(0))?; // start
        f.write_all(&u32le(frames))?;
        f.write_all(&u32le(image_bytes))?;
        f.write_all(&u32le(u32::MAX))?; // quality: default
        f.write_all(&u32le(0))?;
        f.write_all(&[0, 0, 0, 0])?;
        f.write_all(&(w as u16).to_le_bytes())?;
        f.write_all(&(h as u16).to_le_bytes())?;
        f.write_all(b"strf")?;
        f.write_all(&u32le(40))?;
        f.write_all(&u32le(40))?;
        f.write_all(&(w as i32).to_le_bytes())?;
        f.write_all(&(h as i32).to_le_bytes())?;
        f.write_all(&1u16.to_le_bytes())?;
        f.write_all(&bits.to_le_bytes())?;
        f.write_all(fourcc)?;
        f.write_all(&u32le(image_bytes))?;
        f.write_all(&[0; 16])
    }

    /// Appends a grey frame (levels rounded and clamped to 0–255; as a JPEG, the
    /// grey in every colour channel).
    pub fn write(&mut self, frame: &GrayImage) -> Result<(), FrameError> {
        self.check_size(frame.width(), frame.height())?;
        let grey = frame
            .data()
            .iter()
            .map(|v| v.round().clamp(0.0, 255.0) as u8);
        let data = match self.codec {
            AviCodec::Y800 => grey.collect(),
            AviCodec::Mjpeg { quality } => {
                let rgb: Vec<u8> = grey.flat_map(|g| [g, g, g]).collect();
                self.jpeg(&rgb, quality)?
            }
        };
        self.write_chunk(&data)
    }

    /// Appends a colour frame: `rgb` holds 3 bytes per pixel, rows top-down (as a
    /// JPEG; a `Y800` file stores its Rec. 601 luma).
    pub fn write_rgb(&mut self, rgb: &[u8]) -> Result<(), FrameError> {
        let (w, h) = self.size;
        if rgb.len() != w * h * 3 {
            return Err(self.format(format!(
                "{} bytes of colour for a {w}×{h} px frame ({} expected)",
                rgb.len(),
                w * h * 3
            )));
        }
        let data = match self.codec {
            AviCodec::Y800 => rgb
                .chunks_exact(3)
                .map(|p| {
                    (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).round() as u8
                })
                .collect(),
            AviCodec::Mjpeg { quality } => self.jpeg(rgb, quality)?,
        };
        self.write_chunk(&data)
    }

    fn format(&self, what: String) -> FrameError {
        FrameError::Format {
            path: self.path.clone(),
            offset: 0,
            what,
        }
    }

    fn check_size(&self, width: usize, height: usize) -> Result<(), FrameError> {
        if (width, height) != self.size {
            return Err(self.format(format!(
                "a frame of {width}×{height} px in a {}×{} px video",
                self.size.0, self.size.1
            )));
        }
        Ok(())
    }

    fn jpeg(&self, rgb: &[u8], quality: u8) -> Result<Vec<u8>, FrameError> {
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
            .encode(
                rgb,
                self.size.0 as u32,
                self.size.1 as u32,
                image::ExtendedColorType::Rgb8,
            )
            .map_err(|e| self.format(format!("encoding a JPEG: {e}")))?;
        Ok(out)
    }

    /// Appends one frame's chunk (padded to an even size) and indexes it.
    fn write_chunk(&mut self, data: &[u8]) -> Result<(), FrameError> {
        let bytes = data.len() as u64;
        let chunk = 8 + bytes + bytes % 2;
        if self.movi_bytes + chunk > MAX_DATA {
            return Err(
                self.format("more than 1 GiB of frames: write them as an image folder".into())
            );
        }
        let offset = 4 + self.movi_bytes as u32;
        let id = self.chunk_id();
        let mut write = || -> std::io::Result<()> {
            self.file.write_all(id)?;
            self.file.write_all(&u32le(bytes as u32))?;
            self.file.write_all(data)?;
            if bytes % 2 == 1 {
                self.file.write_all(&[0])?;
            }
            Ok(())
        };
        write().map_err(|e| self.io(e))?;
        self.movi_bytes += chunk;
        self.index.push((offset, bytes as u32));
        Ok(())
    }

    /// Writes the index and the counts; the file is complete.
    pub fn finish(mut self) -> Result<(), FrameError> {
        let frames = self.index.len() as u32;
        let id = self.chunk_id();
        let mut finish = || -> std::io::Result<()> {
            let movi_end = self.file.stream_position()?;
            self.file.write_all(b"idx1")?;
            self.file.write_all(&u32le(16 * frames))?;
            for (offset, size) in &self.index {
                self.file.write_all(id)?;
                self.file.write_all(&u32le(0x10))?; // AVIIF_KEYFRAME
                self.file.write_all(&u32le(*offset))?;
                self.file.write_all(&u32le(*size))?;
            }
            let end = self.file.stream_position()?;
            self.file.seek(SeekFrom::Start(0))?;
            self.headers(frames)?;
            self.file.seek(SeekFrom::Start(4))?;
            self.file.write_all(&u32le((end - 8) as u32))?;
            self.file.seek(SeekFrom::Start(self.movi_start + 4))?;
            self.file
                .write_all(&u32le((movi_end - self.movi_start - 8) as u32))?;
            self.file.flush()
        };
        finish().map_err(|e| self.io(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::FrameSource;

    #[test]
    fn written_frames_read_back_with_their_rate() {
        let path = std::env::temp_dir().join(format!("oscilens-avi-w-{}.avi", std::process::id()));
        let mut w = AviWriter::create(&path, (5, 3), 1000.0).unwrap();
        let frames: Vec<GrayImage> = (0..3)
            .map(|k| GrayImage::from_fn(5, 3, |x, y| (x * 40 + y * 7 + k * 3) as f32))
            .collect();
        frames.iter().for_each(|f| w.write(f).unwrap());
        w.finish().unwrap();
        let mut r = crate::video::avi::AviReader::open(&path).unwrap();
        assert_eq!((r.frames(), r.size(), r.fps()), (3, (5, 3), Some(1000.0)));
        for (k, f) in frames.iter().enumerate() {
            assert_eq!(r.read(k).unwrap(), *f, "frame {k}");
        }
        let mut w = AviWriter::create(&path, (5, 3), 30.0).unwrap();
        let e = w.write(&GrayImage::filled(4, 3, 0.0)).unwrap_err();
        assert!(e.to_string().contains("4×3"), "{e}");
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn mjpeg_frames_read_back_within_the_jpeg_error() {
        let path =
            std::env::temp_dir().join(format!("oscilens-avi-mjpg-{}.avi", std::process::id()));
        let (w, h) = (48, 32);
        let frames: Vec<GrayImage> = (0..3)
            .map(|k| {
                GrayImage::from_fn(w, h, |x, y| {
                    (60.0 + 120.0 * (((x + k) as f64 / 7.0).sin() * (y as f64 / 5.0).cos()).abs())
                        as f32
                })
            })
            .collect();
        let mut writer =
            AviWriter::create_with(&path, (w, h), 60.0, AviCodec::Mjpeg { quality: 95 }).unwrap();
        frames.iter().for_each(|f| writer.write(f).unwrap());
        let e = writer.write_rgb(&[0; 9]).unwrap_err();
        assert!(e.to_string().contains("9 bytes"), "{e}");
        writer.finish().unwrap();
        let mut r = crate::video::avi::AviReader::open(&path).unwrap();
        assert_eq!((r.frames(), r.size(), r.fps()), (3, (w, h), Some(60.0)));
        for (k, f) in frames.iter().enumerate() {
            let back = r.read(k).unwrap();
            let worst = back
                .data()
                .iter()
                .zip(f.data())
                .map(|(a, b)| (a - b.round()).abs())
                .fold(0.0f32, f32::max);
            assert!(worst <= 6.0, "frame {k}: {worst} grey levels off");
            assert!(
                worst > 0.0,
                "frame {k}: a JPEG is lossy, yet it read back exactly"
            );
        }
        let e = AviWriter::create_with(&path, (w, h), 60.0, AviCodec::Mjpeg { quality: 0 })
            .err()
            .unwrap();
        assert!(e.to_string().contains("quality of 0"), "{e}");
        std::fs::remove_file(&path).unwrap();
    }
}
