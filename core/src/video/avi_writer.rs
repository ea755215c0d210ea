//! Writes 8-bit grey frames as an AVI file (RIFF, one video stream of `Y800` frames,
//! top-down, with an `idx1` index), streamed: each frame is written when given and
//! the header's counts are filled in by [`AviWriter::finish`]. Plain RIFF: up to
//! 1 GiB of frames (no OpenDML extension). Written here because the crates that write
//! AVI encode through ffmpeg or need a codec of their own; `Y800` is read by
//! [`super::avi::AviReader`], ffmpeg and OpenCV.

use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::frames::FrameError;
use crate::imgproc::GrayImage;

/// Largest size of the frames' data written into one file (bytes).
const MAX_DATA: u64 = 1 << 30;

/// An AVI file being written.
pub struct AviWriter {
    path: PathBuf,
    file: BufWriter<std::fs::File>,
    size: (usize, usize),
    fps: f64,
    /// Offset of each frame's chunk from the `movi` list's type field, and its size.
    index: Vec<(u32, u32)>,
    movi_start: u64,
}

fn u32le(v: u32) -> [u8; 4] {
    v.to_le_bytes()
}

impl AviWriter {
    /// Creates `path` for frames of `width` × `height` px at `fps` frames/s.
    pub fn create(
        path: &Path,
        (width, height): (usize, usize),
        fps: f64,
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
        let file = std::fs::File::create(path).map_err(|source| FrameError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut w = Self {
            path: path.to_path_buf(),
            file: BufWriter::new(file),
            size: (width, height),
            fps,
            index: Vec::new(),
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

    fn frame_bytes(&self) -> u32 {
        (self.size.0 * self.size.1) as u32
    }

    /// RIFF header, `hdrl` list (main header, stream header, stream format).
    fn headers(&mut self, frames: u32) -> std::io::Result<()> {
        let (w, h) = (self.size.0 as u32, self.size.1 as u32);
        let rate = (self.fps * 1000.0).round() as u32;
        let f = &mut self.file;
        f.write_all(b"RIFF\0\0\0\0AVI ")?;
        // hdrl = 4 + (8 + 56) + (8 + 4 + (8 + 56) + (8 + 40)) = 192 bytes.
        f.write_all(b"LIST")?;
        f.write_all(&u32le(192))?;
        f.write_all(b"hdrl")?;
        f.write_all(b"avih")?;
        f.write_all(&u32le(56))?;
        f.write_all(&u32le((1e6 / self.fps).round() as u32))?;
        f.write_all(&u32le((self.fps * (w * h) as f64) as u32))?;
        f.write_all(&u32le(0))?;
        f.write_all(&u32le(0x10))?; // AVIF_HASINDEX
        f.write_all(&u32le(frames))?;
        f.write_all(&u32le(0))?;
        f.write_all(&u32le(1))?;
        f.write_all(&u32le(w * h))?;
        f.write_all(&u32le(w))?;
        f.write_all(&u32le(h))?;
        f.write_all(&[0; 16])?;
        f.write_all(b"LIST")?;
        f.write_all(&u32le(116))?;
        f.write_all(b"strl")?;
        f.write_all(b"strh")?;
        f.write_all(&u32le(56))?;
        f.write_all(b"vidsY800")?;
        f.write_all(&[0; 12])?; // flags, priority, language, initial frames
        f.write_all(&u32le(1000))?; // scale
        f.write_all(&u32le(rate))?;
        f.write_all(&u32le(0))?; // start
        f.write_all(&u32le(frames))?;
        f.write_all(&u32le(w * h))?;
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
        f.write_all(&8u16.to_le_bytes())?;
        f.write_all(b"Y800")?;
        f.write_all(&u32le(w * h))?;
        f.write_all(&[0; 16])
    }

    /// Appends a frame (grey levels rounded and clamped to 0–255).
    pub fn write(&mut self, frame: &GrayImage) -> Result<(), FrameError> {
        if (frame.width(), frame.height()) != self.size {
            return Err(FrameError::Format {
                path: self.path.clone(),
                offset: 0,
                what: format!(
                    "a frame of {}×{} px in a {}×{} px video",
                    frame.width(),
                    frame.height(),
                    self.size.0,
                    self.size.1
                ),
            });
        }
        let bytes = self.frame_bytes();
        if (self.index.len() as u64 + 1) * (bytes as u64 + 8) > MAX_DATA {
            return Err(FrameError::Format {
                path: self.path.clone(),
                offset: 0,
                what: "more than 1 GiB of frames: write them as an image folder".into(),
            });
        }
        let offset = 4 + self.index.len() as u32 * (bytes + 8);
        let data: Vec<u8> = frame
            .data()
            .iter()
            .map(|v| v.round().clamp(0.0, 255.0) as u8)
            .collect();
        let mut write = || -> std::io::Result<()> {
            self.file.write_all(b"00db")?;
            self.file.write_all(&u32le(bytes))?;
            self.file.write_all(&data)?;
            if bytes % 2 == 1 {
                self.file.write_all(&[0])?;
            }
            Ok(())
        };
        write().map_err(|e| self.io(e))?;
        self.index.push((offset, bytes));
        Ok(())
    }

    /// Writes the index and the counts; the file is complete.
    pub fn finish(mut self) -> Result<(), FrameError> {
        let frames = self.index.len() as u32;
        let mut finish = || -> std::io::Result<()> {
            let movi_end = self.file.stream_position()?;
            self.file.write_all(b"idx1")?;
            self.file.write_all(&u32le(16 * frames))?;
            for (offset, size) in &self.index {
                self.file.write_all(b"00db")?;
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
}
