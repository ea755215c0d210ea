//! Writes 8-bit grey frames as an H.264 MP4 file: each frame encoded by OpenH264 (the
//! encoder the `openh264` crate builds from source, the same library the MP4 reader
//! decodes with), luma full range (0–255, said in the stream's VUI, so the grey levels
//! come back as written, not squeezed into 16–235), chroma neutral, a key frame every
//! second; muxed into one video track (`ftyp`, a 64-bit `mdat`, `moov` with the
//! `avcC` parameter sets, one chunk). Streamed: each frame is encoded and written when
//! given, the index by [`Mp4Writer::finish`] — a file not finished has no `moov` and
//! does not open. The muxer is written here: the crates that write MP4 are either
//! players' demuxers or tied to ffmpeg; one track of one codec is ~200 lines of boxes
//! (ISO/IEC 14496-12 and -15). Frames of odd width or height are padded by their last
//! column or row to even (4:2:0).

use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use openh264::OpenH264API;
use openh264::encoder::{
    BitRate, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, QpRange,
    RateControlMode, VuiConfig,
};
use openh264::formats::YUVSlices;

use crate::frames::source::FrameError;
use crate::imgproc::GrayImage;

/// An MP4 file being written.
pub struct Mp4Writer {
    path: PathBuf,
    file: BufWriter<std::fs::File>,
    encoder: Encoder,
    /// The frames' size as given, and as coded (even).
    size: (usize, usize),
    coded: (usize, usize),
    fps: f64,
    sps: Option<Vec<u8>>,
    pps: Option<Vec<u8>>,
    /// Each sample's size (bytes) and whether it is a key frame.
    samples: Vec<(u32, bool)>,
    mdat_start: u64,
    /// Planes of the frame being encoded.
    y: Vec<u8>,
    chroma: Vec<u8>,
}

/// The NAL units of an Annex B stream (start codes 00 00 01 or 00 00 00 01 removed).
fn nal_units(stream: &[u8]) -> Vec<&[u8]> {
    let mut starts = Vec::new();
    let mut i = 0;
    while i + 3 <= stream.len() {
        if stream[i] == 0 && stream[i + 1] == 0 && stream[i + 2] == 1 {
            starts.push(i + 3);
            i += 3;
        } else {
            i += 1;
        }
    }
    starts
        .iter()
        .enumerate()
        .map(|(k, &s)| {
            let mut end = starts.get(k + 1).map_or(stream.len(), |&n| n - 3);
            // A four-byte start code's leading zero belongs to neither unit.
            while end > s && k + 1 < starts.len() && stream[end - 1] == 0 {
                end -= 1;
            }
            &stream[s..end]
        })
        .filter(|n| !n.is_empty())
        .collect()
}

/// A box: its size, its type, then what `body` writes.
fn boxed(kind: &[u8; 4], body: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut b = vec![0, 0, 0, 0];
    b.extend_from_slice(kind);
    body(&mut b);
    let size = b.len() as u32;
    b[..4].copy_from_slice(&size.to_be_bytes());
    b
}

/// A full box: a box whose body starts with its version and flags.
fn full_box(kind: &[u8; 4], version: u8, flags: u32, body: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    boxed(kind, |b| {
        b.extend_from_slice(&((u32::from(version) << 24) | flags).to_be_bytes());
        body(b);
    })
}

fn put32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_be_bytes());
}

fn put16(b: &mut Vec<u8>, v: u16) {
    b.extend_from_slice(&v.to_be_bytes());
}

/// The unity transformation matrix of `mvhd` and `tkhd`.
fn unity_matrix(b: &mut Vec<u8>) {
    for v in [0x0001_0000u32, 0, 0, 0, 0x0001_0000, 0, 0, 0, 0x4000_0000] {
        put32(b, v);
    }
}

impl Mp4Writer {
    /// Creates `path` for grey frames of `width` × `height` px at `fps` frames/s.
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
        if width < 2 || height < 2 || width > 16_384 || height > 16_384 {
            return Err(bad(format!(
                "frames of {width}×{height} px (2 to 16384 a side)"
            )));
        }
        if !(fps > 0.0 && fps.is_finite() && fps <= 1e6) {
            return Err(bad(format!("a frame rate of {fps} frames/s")));
        }
        let coded = (width.next_multiple_of(2), height.next_multiple_of(2));
        // About 1.5 bits per pixel: a measurement's frames, not a stream's.
        let bits = (coded.0 * coded.1) as f64 * fps * 1.5;
        let config = EncoderConfig::new()
            .skip_frames(false)
            .max_frame_rate(FrameRate::from_hz(fps as f32))
            .bitrate(BitRate::from_bps(bits.clamp(1e6, 2e9) as u32))
            .rate_control_mode(RateControlMode::Quality)
            .qp(QpRange::new(0, 20))
            .intra_frame_period(IntraFramePeriod::from_num_frames(
                fps.round().max(1.0) as u32
            ))
            .vui(VuiConfig::bt709_full());
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| bad(format!("the H.264 encoder: {e}")))?;
        let file = std::fs::File::create(path).map_err(|source| FrameError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut w = Self {
            path: path.to_path_buf(),
            file: BufWriter::new(file),
            encoder,
            size: (width, height),
            coded,
            fps,
            sps: None,
            pps: None,
            samples: Vec::new(),
            mdat_start: 0,
            y: vec![0; coded.0 * coded.1],
            chroma: vec![128; (coded.0 / 2) * (coded.1 / 2)],
        };
        let ftyp = boxed(b"ftyp", |b| {
            b.extend_from_slice(b"isom");
            put32(b, 512);
            for brand in [b"isom", b"iso2", b"avc1", b"mp41"] {
                b.extend_from_slice(brand);
            }
        });
        let file = &mut w.file;
        let start = (|| -> std::io::Result<u64> {
            file.write_all(&ftyp)?;
            let at = file.stream_position()?;
            // A 64-bit mdat: its size is filled in by finish.
            file.write_all(&[0, 0, 0, 1])?;
            file.write_all(b"mdat")?;
            file.write_all(&[0; 8])?;
            Ok(at)
        })();
        w.mdat_start = start.map_err(|e| w.io(e))?;
        Ok(w)
    }

    fn io(&self, source: std::io::Error) -> FrameError {
        FrameError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn format(&self, what: String) -> FrameError {
        FrameError::Format {
            path: self.path.clone(),
            offset: 0,
            what,
        }
    }

    /// Encodes and appends a grey frame (levels rounded and clamped to 0–255).
    pub fn write(&mut self, frame: &GrayImage) -> Result<(), FrameError> {
        let (w, h) = self.size;
        if (frame.width(), frame.height()) != (w, h) {
            return Err(self.format(format!(
                "a {}×{} px frame in a file of {w}×{h} px frames",
                frame.width(),
                frame.height()
            )));
        }
        let (cw, ch) = self.coded;
        for y in 0..ch {
            for x in 0..cw {
                let v = frame.get(x.min(w - 1), y.min(h - 1));
                self.y[y * cw + x] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
        let yuv = YUVSlices::new(
            (&self.y, &self.chroma, &self.chroma),
            (cw, ch),
            (cw, cw / 2, cw / 2),
        );
        let frame_no = self.samples.len();
        let encoded = match self.encoder.encode(&yuv) {
            Ok(encoded) => encoded,
            Err(e) => return Err(self.format(format!("frame {frame_no}: the H.264 encoder: {e}"))),
        };
        let key = matches!(encoded.frame_type(), FrameType::IDR | FrameType::I);
        let stream = encoded.to_vec();
        let mut sample = Vec::with_capacity(stream.len() + 16);
        for nal in nal_units(&stream) {
            match nal[0] & 0x1f {
                7 => {
                    self.sps.get_or_insert_with(|| nal.to_vec());
                }
                8 => {
                    self.pps.get_or_insert_with(|| nal.to_vec());
                }
                _ => {
                    sample.extend_from_slice(&(nal.len() as u32).to_be_bytes());
                    sample.extend_from_slice(nal);
                }
            }
        }
        if sample.is_empty() {
            return Err(self.format(format!(
                "frame {}: the H.264 encoder gave no picture",
                self.samples.len()
            )));
        }
        self.file.write_all(&sample).map_err(|e| self.io(e))?;
        self.samples.push((sample.len() as u32, key));
        Ok(())
    }

    /// The `moov` box: one video track of every sample in one chunk after the `mdat`
    /// header.
    fn moov(&self, sps: &[u8], pps: &[u8]) -> Vec<u8> {
        // Whole ticks per frame: 59.94 frames/s is 59940 ticks a second, 1000 a frame.
        let (timescale, delta) = ((self.fps * 1000.0).round() as u32, 1000u32);
        let n = self.samples.len() as u32;
        let duration = n * delta;
        let (cw, ch) = (self.coded.0 as u32, self.coded.1 as u32);
        let mvhd = full_box(b"mvhd", 0, 0, |b| {
            put32(b, 0);
            put32(b, 0);
            put32(b, timescale);
            put32(b, duration);
            put32(b, 0x0001_0000);
            put16(b, 0x0100);
            b.extend_from_slice(&[0; 10]);
            unity_matrix(b);
            b.extend_from_slice(&[0; 24]);
            put32(b, 2);
        });
        let tkhd = full_box(b"tkhd", 0, 3, |b| {
            put32(b, 0);
            put32(b, 0);
            put32(b, 1);
            put32(b, 0);
            put32(b, duration);
            b.extend_from_slice(&[0; 8]);
            put16(b, 0);
            put16(b, 0);
            put16(b, 0);
            put16(b, 0);
            unity_matrix(b);
            put32(b, cw << 16);
            put32(b, ch << 16);
        });
        let mdhd = full_box(b"mdhd", 0, 0, |b| {
            put32(b, 0);
            put32(b, 0);
            put32(b, timescale);
            put32(b, duration);
            put16(b, 0x55c4); // "und"
            put16(b, 0);
        });
        let hdlr = full_box(b"hdlr", 0, 0, |b| {
            put32(b, 0);
            b.extend_from_slice(b"vide");
            b.extend_from_slice(&[0; 12]);
            b.extend_from_slice(b"Oscilens video\0");
        });
        let avcc = boxed(b"avcC", |b| {
            b.extend_from_slice(&[1, sps[1], sps[2], sps[3], 0xff, 0xe1]);
            put16(b, sps.len() as u16);
            b.extend_from_slice(sps);
            b.push(1);
            put16(b, pps.len() as u16);
            b.extend_from_slice(pps);
        });
        let avc1 = boxed(b"avc1", |b| {
            b.extend_from_slice(&[0; 6]);
            put16(b, 1);
            b.extend_from_slice(&[0; 16]);
            put16(b, cw as u16);
            put16(b, ch as u16);
            put32(b, 0x0048_0000);
            put32(b, 0x0048_0000);
            put32(b, 0);
            put16(b, 1);
            let mut name = [0u8; 32];
            name[0] = 8;
            name[1..9].copy_from_slice(b"Oscilens");
            b.extend_from_slice(&name);
            put16(b, 0x0018);
            put16(b, 0xffff);
            b.extend_from_slice(&avcc);
        });
        let stbl = boxed(b"stbl", |b| {
            b.extend_from_slice(&full_box(b"stsd", 0, 0, |b| {
                put32(b, 1);
                b.extend_from_slice(&avc1);
            }));
            b.extend_from_slice(&full_box(b"stts", 0, 0, |b| {
                put32(b, 1);
                put32(b, n);
                put32(b, delta);
            }));
            let keys: Vec<u32> = (1..=n)
                .filter(|&k| self.samples[k as usize - 1].1)
                .collect();
            b.extend_from_slice(&full_box(b"stss", 0, 0, |b| {
                put32(b, keys.len() as u32);
                keys.iter().for_each(|&k| put32(b, k));
            }));
            b.extend_from_slice(&full_box(b"stsc", 0, 0, |b| {
                put32(b, 1);
                put32(b, 1);
                put32(b, n);
                put32(b, 1);
            }));
            b.extend_from_slice(&full_box(b"stsz", 0, 0, |b| {
                put32(b, 0);
                put32(b, n);
                self.samples.iter().for_each(|s| put32(b, s.0));
            }));
            b.extend_from_slice(&full_box(b"co64", 0, 0, |b| {
                put32(b, 1);
                b.extend_from_slice(&(self.mdat_start + 16).to_be_bytes());
            }));
        });
        let minf = boxed(b"minf", |b| {
            b.extend_from_slice(&full_box(b"vmhd", 0, 1, |b| b.extend_from_slice(&[0; 8])));
            b.extend_from_slice(&boxed(b"dinf", |b| {
                b.extend_from_slice(&full_box(b"dref", 0, 0, |b| {
                    put32(b, 1);
                    b.extend_from_slice(&full_box(b"url ", 0, 1, |_| {}));
                }));
            }));
            b.extend_from_slice(&stbl);
        });
        let mdia = boxed(b"mdia", |b| {
            b.extend_from_slice(&mdhd);
            b.extend_from_slice(&hdlr);
            b.extend_from_slice(&minf);
        });
        let trak = boxed(b"trak", |b| {
            b.extend_from_slice(&tkhd);
            b.extend_from_slice(&mdia);
        });
        boxed(b"moov", |b| {
            b.extend_from_slice(&mvhd);
            b.extend_from_slice(&trak);
        })
    }

    /// Writes the index; the file is complete.
    pub fn finish(mut self) -> Result<(), FrameError> {
        let (Some(sps), Some(pps)) = (self.sps.clone(), self.pps.clone()) else {
            return Err(self.format("no frame was written".into()));
        };
        let moov = self.moov(&sps, &pps);
        let mdat_start = self.mdat_start;
        let mut finish = || -> std::io::Result<()> {
            let end = self.file.stream_position()?;
            self.file.write_all(&moov)?;
            self.file.seek(SeekFrom::Start(mdat_start + 8))?;
            self.file.write_all(&(end - mdat_start).to_be_bytes())?;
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
    fn annex_b_splits_into_its_units() {
        let stream = [
            0, 0, 0, 1, 0x67, 1, 2, 0, 0, 1, 0x68, 3, 0, 0, 0, 1, 0x65, 4, 0, 5,
        ];
        let units = nal_units(&stream);
        assert_eq!(units, [&[0x67, 1, 2][..], &[0x68, 3], &[0x65, 4, 0, 5]]);
    }

    /// A textured, moving grey scene (odd width) written and read back through the MP4
    /// reader: the frame count, rate and size, and the levels within a few grey
    /// levels (full range kept).
    #[test]
    fn written_frames_read_back_with_their_rate_and_levels() {
        let path = std::env::temp_dir().join(format!("oscilens-mp4-w-{}.mp4", std::process::id()));
        let (w, h) = (95, 64);
        let frames: Vec<GrayImage> = (0..24)
            .map(|k| {
                GrayImage::from_fn(w, h, |x, y| {
                    let (x, y) = (x as f32 + 0.7 * k as f32, y as f32);
                    128.0 + 100.0 * ((x / 9.0).sin() * (y / 7.0).cos())
                })
            })
            .collect();
        let mut writer = Mp4Writer::create(&path, (w, h), 59.94).unwrap();
        frames.iter().for_each(|f| writer.write(f).unwrap());
        writer.finish().unwrap();
        let mut r = crate::frames::open(&path).unwrap();
        assert_eq!(r.frames(), 24);
        assert_eq!(r.size(), (96, 64));
        let fps = r.fps().unwrap();
        assert!((fps - 59.94).abs() < 0.01, "{fps}");
        let mut worst: f32 = 0.0;
        for (k, f) in frames.iter().enumerate() {
            let back = r.read(k).unwrap();
            let mut sq = 0.0;
            for y in 0..h {
                for x in 0..w {
                    sq += (back.get(x, y) - f.get(x, y).round()).powi(2);
                }
            }
            worst = worst.max((sq / (w * h) as f32).sqrt());
        }
        println!("MP4 round trip: worst frame RMS {worst:.3} grey levels");
        assert!(worst < 2.0, "RMS difference {worst} grey levels");
        // Levels near black and white survive (full range).
        assert!(r.read(0).unwrap().data().iter().any(|&v| v > 225.0));
        assert!(r.read(0).unwrap().data().iter().any(|&v| v < 30.0));
        std::fs::remove_file(&path).unwrap();
        // Nothing written: no file to finish.
        let empty = Mp4Writer::create(&path, (16, 16), 30.0).unwrap();
        assert!(empty.finish().is_err());
        let _ = std::fs::remove_file(&path);
    }
}
