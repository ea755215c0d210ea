//! Photron FASTCAM recordings: a `.cih` (text, `Key : Value` lines) or `.cihx` (XML)
//! header beside a `.mraw` of raw frames back to back — 8-bit, 12-bit packed (two
//! samples in three bytes, most significant bits first) or 16-bit little-endian, as
//! pyMRAW reads them. "Save Step" is honoured: a recording at 15,000 fps with save
//! step 100 holds 150 stored frames per second, and frame i was taken at
//! (start frame + i·step) / record rate s. Colour MRAW and TIFF-sequence exports are
//! refused with a message that says so.

use std::path::{Path, PathBuf};

use super::{read_at, unpack_12};
use crate::frames::{FrameError, FrameSource};
use crate::imgproc::GrayImage;

/// A Photron recording.
pub struct PhotronReader {
    mraw: PathBuf,
    file: std::fs::File,
    width: usize,
    height: usize,
    bits: u8,
    frames: usize,
    record_fps: f64,
    save_step: u32,
    start_frame: i64,
    buffer: Vec<u8>,
}

/// The fields of a CIH or CIHX header this reader uses.
#[derive(Debug, Default)]
struct Header {
    width: Option<usize>,
    height: Option<usize>,
    bits: Option<u8>,
    frames: Option<usize>,
    record_fps: Option<f64>,
    save_step: Option<u32>,
    start_frame: Option<i64>,
    file_format: Option<String>,
    color: Option<String>,
}

impl PhotronReader {
    /// Opens a `.cih`, `.cihx` or `.mraw` (whose header has the same name).
    pub fn open(path: &Path) -> Result<Self, FrameError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let (header_path, mraw) = if ext.as_deref() == Some("mraw") {
            let cih = ["cih", "cihx"]
                .iter()
                .map(|e| path.with_extension(e))
                .find(|p| p.is_file())
                .ok_or_else(|| FrameError::Header {
                    path: path.to_path_buf(),
                    what: "no .cih or .cihx header beside this .mraw".into(),
                })?;
            (cih, path.to_path_buf())
        } else {
            (path.to_path_buf(), path.with_extension("mraw"))
        };
        let bytes = std::fs::read(&header_path).map_err(|source| FrameError::Io {
            path: header_path.clone(),
            source,
        })?;
        let text = String::from_utf8_lossy(&bytes);
        let h = if text.contains("<cih>") {
            parse_cihx(&text)
        } else {
            parse_cih(&text)
        };
        let bad = |what: String| FrameError::Header {
            path: header_path.clone(),
            what,
        };
        let need = |v: Option<usize>, name: &str| {
            v.filter(|&v| v > 0)
                .ok_or_else(|| bad(format!("a positive {name}")))
        };
        let width = need(h.width.filter(|&w| w <= 1 << 16), "image width up to 65536")?;
        let height = need(
            h.height.filter(|&h| h <= 1 << 16),
            "image height up to 65536",
        )?;
        let frames = h.frames.ok_or_else(|| bad("a total frame count".into()))?;
        let bits = h.bits.ok_or_else(|| bad("a colour bit depth".into()))?;
        if ![8, 12, 16].contains(&bits) {
            return Err(bad(format!("8, 12 or 16 bits per sample, not {bits}")));
        }
        if let Some(f) = &h.file_format
            && !f.eq_ignore_ascii_case("mraw")
        {
            return Err(bad(format!(
                "the MRaw file format; this header describes {f} (export the recording as MRAW, or open its image files as a folder)"
            )));
        }
        if let Some(c) = &h.color
            && !c.eq_ignore_ascii_case("mono")
        {
            return Err(bad(format!(
                "a Mono recording; colour type {c} is not read"
            )));
        }
        if !(width * bits as usize).is_multiple_of(8) {
            return Err(bad(format!(
                "a whole number of bytes per row, not {width} × {bits} bits"
            )));
        }
        let file = std::fs::File::open(&mraw).map_err(|source| FrameError::Io {
            path: mraw.clone(),
            source,
        })?;
        let frame_bytes = width * height * bits as usize / 8;
        let len = file.metadata().map_or(0, |m| m.len());
        let stored = (len / frame_bytes as u64) as usize;
        if stored < frames {
            return Err(FrameError::Format {
                path: mraw,
                offset: len,
                what: format!(
                    "{frames} frames of {frame_bytes} bytes as the header says; the file holds {stored}"
                ),
            });
        }
        Ok(Self {
            mraw,
            file,
            width,
            height,
            bits,
            frames,
            record_fps: h.record_fps.filter(|f| *f > 0.0).unwrap_or(0.0),
            save_step: h.save_step.unwrap_or(1).max(1),
            start_frame: h.start_frame.unwrap_or(0),
            // The file holds every frame (checked above), so this is at most its size.
            buffer: vec![0; if frames > 0 { frame_bytes } else { 0 }],
        })
    }

    /// The camera's recording rate (frames per second), before the save step.
    pub fn record_fps(&self) -> Option<f64> {
        (self.record_fps > 0.0).then_some(self.record_fps)
    }

    /// Every how many recorded frames one was stored.
    pub fn save_step(&self) -> u32 {
        self.save_step
    }
}

fn parse_cih(text: &str) -> Header {
    let mut h = Header::default();
    for line in text.lines() {
        let Some((key, value)) = line.split_once(':') else {
            continue;
        };
        let value = value.trim();
        match key.trim() {
            "Image Width" => h.width = value.parse().ok(),
            "Image Height" => h.height = value.parse().ok(),
            "Color Bit" => h.bits = value.parse().ok(),
            "Total Frame" => h.frames = value.parse().ok(),
            "Record Rate(fps)" => h.record_fps = value.parse().ok(),
            "Save Step" => h.save_step = value.parse().ok(),
            "Start Frame" => h.start_frame = value.parse().ok(),
            "File Format" => h.file_format = Some(value.to_string()),
            "Color Type" => h.color = Some(value.to_string()),
            _ => {}
        }
    }
    h
}

/// The text of the first `<tag>…</tag>` inside `within` (or anywhere).
fn tag<'a>(xml: &'a str, within: Option<&str>, name: &str) -> Option<&'a str> {
    let scope = match within {
        Some(parent) => {
            let start = xml.find(&format!("<{parent}>"))?;
            let end = xml[start..].find(&format!("</{parent}>"))? + start;
            &xml[start..end]
        }
        None => xml,
    };
    let open = format!("<{name}>");
    let start = scope.find(&open)? + open.len();
    let end = scope[start..].find(&format!("</{name}>"))? + start;
    Some(scope[start..end].trim())
}

fn parse_cihx(xml: &str) -> Header {
    let number = |parent, name| tag(xml, parent, name).and_then(|v| v.parse().ok());
    Header {
        width: number(Some("resolution"), "width"),
        height: number(Some("resolution"), "height"),
        bits: tag(xml, Some("colorInfo"), "bit").and_then(|v| v.parse().ok()),
        frames: number(Some("frameInfo"), "totalFrame"),
        record_fps: tag(xml, Some("recordInfo"), "recordRate").and_then(|v| v.parse().ok()),
        save_step: tag(xml, None, "saveStep")
            .or_else(|| tag(xml, None, "skipFrame"))
            .and_then(|v| v.parse().ok()),
        start_frame: tag(xml, Some("frameInfo"), "startFrame").and_then(|v| v.parse().ok()),
        file_format: tag(xml, Some("imageFileInfo"), "fileFormat").map(str::to_string),
        color: tag(xml, Some("colorInfo"), "type").map(str::to_string),
    }
}

impl FrameSource for PhotronReader {
    fn frames(&self) -> usize {
        self.frames
    }

    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn bit_depth(&self) -> u8 {
        self.bits
    }

    fn fps(&self) -> Option<f64> {
        self.record_fps().map(|f| f / f64::from(self.save_step))
    }

    fn frame_time_s(&self, index: usize) -> Option<f64> {
        let rate = self.record_fps()?;
        Some((self.start_frame as f64 + index as f64 * f64::from(self.save_step)) / rate)
    }

    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
        if index >= self.frames {
            return Err(FrameError::Index {
                index,
                frames: self.frames,
            });
        }
        let offset = (index * self.buffer.len()) as u64;
        read_at(
            &mut self.file,
            &self.mraw,
            offset,
            &mut self.buffer,
            &format!("frame {index}"),
        )?;
        let mut data = vec![0.0f32; self.width * self.height];
        match self.bits {
            8 => data
                .iter_mut()
                .zip(&self.buffer)
                .for_each(|(d, &b)| *d = f32::from(b)),
            12 => unpack_12(&self.buffer, &mut data),
            _ => data
                .iter_mut()
                .zip(self.buffer.chunks_exact(2))
                .for_each(|(d, b)| *d = f32::from(u16::from_le_bytes([b[0], b[1]]))),
        }
        Ok(GrayImage::from_vec(self.width, self.height, data).expect("sized above"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn twelve_bit_recordings_with_a_cihx_header_read_and_short_files_are_named() {
        let dir = std::env::temp_dir().join(format!("oscilens-photron-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cihx = dir.join("rec.cihx");
        std::fs::write(
            &cihx,
            "\u{feff}<?xml version=\"1.0\"?><cih><frameInfo><totalFrame>3</totalFrame><startFrame>-10</startFrame></frameInfo>\
             <recordInfo><recordRate>20000</recordRate></recordInfo>\
             <imageDataInfo><resolution><width>4</width><height>2</height></resolution>\
             <colorInfo><type>Mono</type><bit>12</bit></colorInfo></imageDataInfo>\
             <imageFileInfo><fileFormat>MRaw</fileFormat></imageFileInfo><saveStep>4</saveStep></cih>",
        )
        .unwrap();
        // Three 4×2 frames: 8 samples of 12 bits = 12 bytes each; sample k of frame f = 100f + k.
        let mut mraw = Vec::new();
        for f in 0..3u16 {
            for k in (0..8u16).step_by(2) {
                let (a, b) = (100 * f + k, 100 * f + k + 1);
                mraw.extend([(a >> 4) as u8, (((a & 15) << 4) | (b >> 8)) as u8, b as u8]);
            }
        }
        std::fs::write(dir.join("rec.mraw"), &mraw).unwrap();
        let mut r = PhotronReader::open(&dir.join("rec.mraw")).unwrap();
        assert_eq!((r.frames(), r.size(), r.bit_depth()), (3, (4, 2), 12));
        assert_eq!(r.fps(), Some(5000.0));
        assert_eq!(r.frame_time_s(2), Some((-10.0 + 8.0) / 20000.0));
        let img = r.read(2).unwrap();
        assert_eq!((img.get(0, 0), img.get(3, 1)), (200.0, 207.0));
        assert!(matches!(r.read(3), Err(FrameError::Index { .. })));
        std::fs::write(dir.join("rec.mraw"), &mraw[..30]).unwrap();
        let e = PhotronReader::open(&cihx).err().unwrap().to_string();
        assert!(
            e.contains("3 frames of 12 bytes") && e.contains("holds 2"),
            "{e}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}
