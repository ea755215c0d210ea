//! Photron FASTCAM recordings: a `.cih` (text, `Key : Value` lines) or `.cihx` (XML)
//! header beside a `.mraw` of raw frames back to back — 8-bit, 12-bit packed (two
//! samples in three bytes, most significant bits first) or 16-bit little-endian, as
//! pyMRAW reads them. "Save Step" is honoured: a recording at 15,000 fps with save
//! step 100 holds 150 stored frames per second, and frame i was taken at
//! (start frame + i·step) / record rate s. TIFF-sequence exports are refused with a
//! message that says so.
//!
//! Colour types: "Mono" is read as grey levels. "Raw" is the sensor's data as it was
//! read out: from a mono sensor, grey levels; from a colour sensor (a model name with
//! `-C-`, as in "FASTCAM SA-Z type 2100K-C-64GB", or a Bayer pattern in the header),
//! a Bayer mosaic, reduced here to luma by the 3 × 3 binomial filter
//! [1 2 1; 2 4 2; 1 2 1]/16 — at every site of any 2 × 2 Bayer pattern it weighs red,
//! green and blue as (R + 2G + B)/4, centred on the pixel (no half-pixel shift, no
//! need to know the pattern, a slight symmetric blur that leaves a marker's centroid
//! where it was). A mono sensor is assumed when the header does not say (mono models
//! carry `-M-`). "Color" (demosaiced RGB) is refused by its bit depth.

use std::path::{Path, PathBuf};

use super::{read_at, unpack_12};
use crate::frames::source::{FrameError, FrameSource};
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
    sensor: Sensor,
    buffer: Vec<u8>,
}

/// What the stored samples are.
#[derive(Debug, Clone, PartialEq)]
enum Sensor {
    /// Grey levels: colour type Mono, or Raw from a mono sensor (`raw` true).
    Mono { raw: bool },
    /// A colour sensor's raw Bayer mosaic, reduced to luma; the header's pattern
    /// when it gives one.
    Bayer { pattern: Option<String> },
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
    /// The camera model ("Camera Type", `deviceName`).
    model: Option<String>,
    /// A Bayer pattern the header names (e.g. RGGB).
    bayer: Option<String>,
}

impl Header {
    /// What the samples are, from the colour type and the camera model; an error
    /// for a colour type that is not read.
    fn sensor(&self) -> Result<Sensor, String> {
        let Some(kind) = self.color.as_deref() else {
            return Ok(Sensor::Mono { raw: false });
        };
        if kind.eq_ignore_ascii_case("mono") {
            return Ok(Sensor::Mono { raw: false });
        }
        if !kind.eq_ignore_ascii_case("raw") {
            return Err(format!(
                "colour type Mono or Raw; colour type {kind} (demosaiced colour) is not read: \
                 record or export the MRAW as Raw or Mono"
            ));
        }
        let colour_model = self.model.as_deref().is_some_and(|m| {
            let m = m.to_ascii_uppercase();
            m.contains("-C-") || m.ends_with("-C")
        });
        Ok(if colour_model || self.bayer.is_some() {
            Sensor::Bayer {
                pattern: self.bayer.clone(),
            }
        } else {
            Sensor::Mono { raw: true }
        })
    }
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
        let sensor = h.sensor().map_err(bad)?;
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
            sensor,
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
            "Camera Type" => h.model = Some(value.to_string()),
            "Bayer Pattern" | "Color Filter Array" => h.bayer = Some(value.to_string()),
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
        model: tag(xml, Some("deviceInfo"), "deviceName").map(str::to_string),
        bayer: tag(xml, Some("colorInfo"), "bayerPattern")
            .or_else(|| tag(xml, Some("colorInfo"), "colorFilterArray"))
            .map(str::to_string),
    }
}

impl FrameSource for PhotronReader {
    fn reopen(&self) -> Option<Result<Box<dyn FrameSource>, FrameError>> {
        Some(Self::open(&self.mraw).map(|r| Box::new(r) as Box<dyn FrameSource>))
    }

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

    fn colour_note(&self) -> Option<String> {
        match &self.sensor {
            Sensor::Mono { raw: false } => None,
            Sensor::Mono { raw: true } => {
                Some("colour type Raw from a mono sensor: read as grey levels".into())
            }
            Sensor::Bayer { pattern } => Some(format!(
                "colour type Raw from a colour sensor (Bayer pattern {}): reduced to luma \
                 (R + 2G + B)/4 by a 3×3 binomial filter",
                pattern.as_deref().unwrap_or("not given")
            )),
        }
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
        let image = GrayImage::from_vec(self.width, self.height, data).expect("sized above");
        Ok(match self.sensor {
            Sensor::Bayer { .. } => luma_from_bayer(&image),
            Sensor::Mono { .. } => image,
        })
    }
}

/// Luma (R + 2G + B)/4 of a Bayer mosaic of any 2 × 2 pattern: the 3 × 3 binomial
/// filter, with the border rows and columns mirrored (which keeps a border pixel's
/// neighbours of the right colours).
fn luma_from_bayer(raw: &GrayImage) -> GrayImage {
    let (w, h) = (raw.width(), raw.height());
    // Mirror without repeating the edge: index −1 → 1, w → w − 2 (same colour as the
    // missing neighbour); a 1-pixel-wide image has no neighbours but itself.
    let mirror = |i: isize, n: usize| -> usize {
        if n == 1 {
            0
        } else if i < 0 {
            1
        } else if i as usize >= n {
            n - 2
        } else {
            i as usize
        }
    };
    GrayImage::from_fn(w, h, |x, y| {
        let mut sum = 0.0;
        for (dy, wy) in [(-1isize, 1.0f32), (0, 2.0), (1, 1.0)] {
            let row = mirror(y as isize + dy, h);
            for (dx, wx) in [(-1isize, 1.0f32), (0, 2.0), (1, 1.0)] {
                sum += wy * wx * raw.get(mirror(x as isize + dx, w), row);
            }
        }
        sum / 16.0
    })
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

    /// A FASTCAM Nova S16 (mono model) CIHX header of colour type Raw, as the camera
    /// writes it, for `frames` 4 × 2 frames of 12 bits.
    fn nova_cihx(model: &str, extra: &str) -> String {
        "\u{feff}".to_string()
            + &format!(
                "<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"yes\"?>\n<cih>\n\
             <fileInfo><date>2026/11/03</date></fileInfo>\n\
             <deviceInfo><deviceName>{model}</deviceName></deviceInfo>\n\
             <recordInfo><recordRate>100000</recordRate><shutterSpeed>1/100000</shutterSpeed></recordInfo>\n\
             <frameInfo><totalFrame>2</totalFrame><recordedFrame>2</recordedFrame><startFrame>0</startFrame></frameInfo>\n\
             <imageDataInfo><resolution><width>4</width><height>2</height></resolution>\n\
             <effectiveBit><depth>12</depth><side>Lower</side></effectiveBit>\n\
             <colorInfo><type>Raw</type><bit>12</bit>{extra}</colorInfo></imageDataInfo>\n\
             <imageFileInfo><fileFormat>MRaw</fileFormat></imageFileInfo>\n</cih>\n"
            )
    }

    /// Two 4 × 2 frames, 12-bit packed; sample k of frame f = 1000f + 37k.
    fn packed_frames() -> (Vec<u8>, Vec<[f32; 8]>) {
        let mut mraw = Vec::new();
        let mut values = Vec::new();
        for f in 0..2u16 {
            let v: [u16; 8] = std::array::from_fn(|k| 1000 * f + 37 * k as u16);
            for pair in v.chunks(2) {
                let (a, b) = (pair[0], pair[1]);
                mraw.extend([(a >> 4) as u8, (((a & 15) << 4) | (b >> 8)) as u8, b as u8]);
            }
            values.push(v.map(f32::from));
        }
        (mraw, values)
    }

    #[test]
    fn raw_recordings_of_a_mono_sensor_read_as_grey_levels_and_of_a_colour_sensor_as_luma() {
        let dir = std::env::temp_dir().join(format!("oscilens-photron-raw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (mraw, values) = packed_frames();
        std::fs::write(dir.join("mono.mraw"), &mraw).unwrap();
        std::fs::write(
            dir.join("mono.cihx"),
            nova_cihx("FASTCAM Nova S16 type 1100K-M-32GB", ""),
        )
        .unwrap();
        let mut mono = PhotronReader::open(&dir.join("mono.cihx")).unwrap();
        assert_eq!(
            (mono.frames(), mono.size(), mono.bit_depth()),
            (2, (4, 2), 12)
        );
        for (f, expected) in values.iter().enumerate() {
            let img = mono.read(f).unwrap();
            assert_eq!(img.data(), expected, "frame {f}");
        }
        assert!(mono.colour_note().unwrap().contains("mono sensor"));
        // The same samples from a colour model: luma by the binomial filter.
        std::fs::write(dir.join("colour.mraw"), &mraw).unwrap();
        std::fs::write(
            dir.join("colour.cihx"),
            nova_cihx(
                "FASTCAM Nova S16 type 1100K-C-32GB",
                "<bayerPattern>GRBG</bayerPattern>",
            ),
        )
        .unwrap();
        let mut colour = PhotronReader::open(&dir.join("colour.cihx")).unwrap();
        let luma = colour.read(1).unwrap();
        let raw = |x: usize, y: usize| values[1][y * 4 + x];
        // Pixel (1, 0): rows −1 → 1 mirrored; columns 0, 1, 2.
        let expected = (raw(0, 1)
            + 2.0 * raw(1, 1)
            + raw(2, 1)
            + 2.0 * (raw(0, 0) + 2.0 * raw(1, 0) + raw(2, 0))
            + raw(0, 1)
            + 2.0 * raw(1, 1)
            + raw(2, 1))
            / 16.0;
        assert!(
            (luma.get(1, 0) - expected).abs() < 1e-3,
            "{} vs {expected}",
            luma.get(1, 0)
        );
        assert!(colour.colour_note().unwrap().contains("GRBG"));
        // A flat mosaic (R, G, B at their own levels) gives the same luma everywhere.
        let mosaic = GrayImage::from_fn(6, 4, |x, y| match (x % 2, y % 2) {
            (0, 0) => 400.0,
            (1, 1) => 100.0,
            _ => 250.0,
        });
        let flat = luma_from_bayer(&mosaic);
        assert!(
            flat.data().iter().all(|v| (v - 250.0).abs() < 1e-3),
            "{:?}",
            flat.data()
        );
        // Demosaiced colour is refused, by its name and what to do instead.
        std::fs::write(
            dir.join("rgb.cihx"),
            nova_cihx("FASTCAM Nova S16 type 1100K-C-32GB", "").replace(">Raw<", ">Color<"),
        )
        .unwrap();
        std::fs::write(dir.join("rgb.mraw"), &mraw).unwrap();
        let e = PhotronReader::open(&dir.join("rgb.cihx"))
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("colour type Color") && e.contains("Raw or Mono"),
            "{e}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}
