//! Frame files in and out: PNG and TIFF (uncompressed, LZW, Deflate, PackBits), grey
//! or colour (converted to grey with Rec. 601 weights), 8 or 16 bits per sample; JPEG
//! and BMP (8 bit, through the `image` crate). PNG is written atomically.

use std::io::{BufReader, Cursor};
use std::path::{Path, PathBuf};

use super::GrayImage;
use crate::report::write_atomic;

/// Bits per sample of a frame file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BitDepth {
    /// 0–255.
    Eight,
    /// 0–65535.
    Sixteen,
}

impl BitDepth {
    /// The largest grey level.
    pub fn max_level(self) -> f32 {
        match self {
            BitDepth::Eight => 255.0,
            BitDepth::Sixteen => 65535.0,
        }
    }
}

/// A frame file that cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The file cannot be opened or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// The file is not an image this reader understands.
    #[error("{path}: not a readable {kind}: {what}")]
    Format {
        /// PNG or TIFF.
        kind: &'static str,
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

/// Reads a PNG as grey levels of its own bit depth (palette and < 8-bit images are
/// expanded to 8 bits; colour is converted to grey, alpha ignored).
pub fn read_png(path: &Path) -> Result<(GrayImage, BitDepth), ImageError> {
    let io = |source| ImageError::Io {
        path: path.to_path_buf(),
        source,
    };
    let format = |what: String| ImageError::Format {
        kind: "PNG",
        path: path.to_path_buf(),
        what,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut decoder = png::Decoder::new(BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(|e| format(e.to_string()))?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| format("image too large".into()))?;
    let mut buf = vec![0; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format(e.to_string()))?;
    let (w, h) = (info.width as usize, info.height as usize);
    let channels = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => return Err(format("palette not expanded".into())),
    };
    let depth = match info.bit_depth {
        png::BitDepth::Sixteen => BitDepth::Sixteen,
        png::BitDepth::Eight => BitDepth::Eight,
        other => return Err(format(format!("{other:?}-bit samples after expansion"))),
    };
    let bytes_per_sample = if depth == BitDepth::Sixteen { 2 } else { 1 };
    let sample = |i: usize| -> f32 {
        if bytes_per_sample == 2 {
            u16::from_be_bytes([buf[2 * i], buf[2 * i + 1]]) as f32
        } else {
            buf[i] as f32
        }
    };
    let row = info.line_size / bytes_per_sample;
    // Grey at 8 bits, the common case of frame folders: one pass, no per-pixel match.
    if channels == 1 && bytes_per_sample == 1 {
        let mut data = Vec::with_capacity(w * h);
        for line in buf.chunks_exact(row).take(h) {
            data.extend(line[..w].iter().map(|&b| f32::from(b)));
        }
        let image =
            GrayImage::from_vec(w, h, data).ok_or_else(|| format("short image data".into()))?;
        return Ok((image, depth));
    }
    let image = GrayImage::from_fn(w, h, |x, y| {
        let i = y * row + x * channels;
        match channels {
            1 | 2 => sample(i),
            _ => 0.299 * sample(i) + 0.587 * sample(i + 1) + 0.114 * sample(i + 2),
        }
    });
    Ok((image, depth))
}

/// Reads a frame file by its extension: `.png`, `.tif` / `.tiff`, `.jpg` / `.jpeg` or
/// `.bmp`.
pub fn read_image(path: &Path) -> Result<(GrayImage, BitDepth), ImageError> {
    match extension(path).as_deref() {
        Some("tif" | "tiff") => read_tiff(path),
        Some("jpg" | "jpeg" | "bmp") => read_8bit(path),
        _ => read_png(path),
    }
}

/// File name extensions [`read_image`] reads (lower case).
pub const IMAGE_EXTENSIONS: [&str; 6] = ["png", "tif", "tiff", "jpg", "jpeg", "bmp"];

/// The lower-case extension of a file name.
fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
}

/// Reads a JPEG or BMP as 8-bit grey levels (colour converted with Rec. 601 weights).
fn read_8bit(path: &Path) -> Result<(GrayImage, BitDepth), ImageError> {
    let format = |what: String| ImageError::Format {
        kind: "JPEG/BMP",
        path: path.to_path_buf(),
        what,
    };
    let reader = image::ImageReader::open(path)
        .map_err(|source| ImageError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .with_guessed_format()
        .map_err(|e| format(e.to_string()))?;
    let decoded = reader.decode().map_err(|e| format(e.to_string()))?;
    let (w, h) = (decoded.width() as usize, decoded.height() as usize);
    let image = if decoded.color().has_color() {
        let rgb = decoded.to_rgb8();
        GrayImage::from_fn(w, h, |x, y| {
            let p = rgb.get_pixel(x as u32, y as u32).0;
            0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32
        })
    } else {
        let grey = decoded.to_luma8();
        GrayImage::from_fn(w, h, |x, y| grey.get_pixel(x as u32, y as u32).0[0] as f32)
    };
    Ok((image, BitDepth::Eight))
}

/// Reads the first image of a TIFF as grey levels of its own bit depth: grey or
/// RGB(A), 8 or 16 bits per sample. The decoder's default limits bound every
/// allocation a header can ask for.
pub fn read_tiff(path: &Path) -> Result<(GrayImage, BitDepth), ImageError> {
    use tiff::ColorType;
    use tiff::decoder::{Decoder, DecodingResult};
    let format = |what: String| ImageError::Format {
        kind: "TIFF",
        path: path.to_path_buf(),
        what,
    };
    let file = std::fs::File::open(path).map_err(|source| ImageError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut decoder = Decoder::new(BufReader::new(file)).map_err(|e| format(e.to_string()))?;
    let (w, h) = decoder.dimensions().map_err(|e| format(e.to_string()))?;
    let (w, h) = (w as usize, h as usize);
    let channels = match decoder.colortype().map_err(|e| format(e.to_string()))? {
        ColorType::Gray(8 | 16) => 1,
        ColorType::GrayA(8 | 16) => 2,
        ColorType::RGB(8 | 16) => 3,
        ColorType::RGBA(8 | 16) => 4,
        other => {
            return Err(format(format!(
                "{other:?} samples (grey or RGB at 8 or 16 bits are read)"
            )));
        }
    };
    let (samples, depth): (Vec<f32>, BitDepth) =
        match decoder.read_image().map_err(|e| format(e.to_string()))? {
            DecodingResult::U8(v) => (v.into_iter().map(f32::from).collect(), BitDepth::Eight),
            DecodingResult::U16(v) => (v.into_iter().map(f32::from).collect(), BitDepth::Sixteen),
            _ => {
                return Err(format(
                    "sample type other than 8- or 16-bit unsigned".into(),
                ));
            }
        };
    if samples.len() < w * h * channels {
        return Err(format(format!(
            "{} samples for {w}×{h} px of {channels} channel(s)",
            samples.len()
        )));
    }
    let image = GrayImage::from_fn(w, h, |x, y| {
        let i = (y * w + x) * channels;
        match channels {
            1 | 2 => samples[i],
            _ => 0.299 * samples[i] + 0.587 * samples[i + 1] + 0.114 * samples[i + 2],
        }
    });
    Ok((image, depth))
}

/// Writes grey levels as a grey PNG of `depth`, rounding and clamping to its range.
pub fn write_png(path: &Path, image: &GrayImage, depth: BitDepth) -> Result<(), ImageError> {
    let format = |what: String| ImageError::Format {
        kind: "PNG",
        path: path.to_path_buf(),
        what,
    };
    let max = depth.max_level();
    let mut samples = Vec::with_capacity(image.data().len() * 2);
    for &v in image.data() {
        let level = v.round().clamp(0.0, max);
        match depth {
            BitDepth::Eight => samples.push(level as u8),
            BitDepth::Sixteen => samples.extend((level as u16).to_be_bytes()),
        }
    }
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(
            Cursor::new(&mut bytes),
            image.width() as u32,
            image.height() as u32,
        );
        encoder.set_color(png::ColorType::Grayscale);
        encoder.set_depth(match depth {
            BitDepth::Eight => png::BitDepth::Eight,
            BitDepth::Sixteen => png::BitDepth::Sixteen,
        });
        encoder.set_compression(png::Compression::Fast);
        let mut writer = encoder.write_header().map_err(|e| format(e.to_string()))?;
        writer
            .write_image_data(&samples)
            .map_err(|e| format(e.to_string()))?;
    }
    write_atomic(path, &bytes).map_err(|source| ImageError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_at_8_and_16_bits_and_names_the_file_in_errors() {
        let dir = std::env::temp_dir().join(format!("oscilens-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let img = GrayImage::from_fn(7, 5, |x, y| (x * 30 + y * 7) as f32 + 0.4);
        for (depth, scale) in [(BitDepth::Eight, 1.0), (BitDepth::Sixteen, 250.0)] {
            let scaled = GrayImage::from_fn(7, 5, |x, y| img.get(x, y) * scale);
            let path = dir.join(format!("{depth:?}.png"));
            write_png(&path, &scaled, depth).unwrap();
            let (back, d) = read_png(&path).unwrap();
            assert_eq!(d, depth);
            for (a, b) in back.data().iter().zip(scaled.data()) {
                assert_eq!(*a, b.round().min(depth.max_level()));
            }
        }
        let bad = dir.join("bad.png");
        std::fs::write(&bad, b"not a png").unwrap();
        let e = read_png(&bad).unwrap_err().to_string();
        assert!(
            e.contains("bad.png") && e.contains("not a readable PNG"),
            "{e}"
        );
        let e = read_image(&dir.join("bad.tif")).unwrap_err().to_string();
        assert!(e.contains("bad.tif"), "{e}");
        std::fs::write(dir.join("bad.tif"), b"II*\0garbage").unwrap();
        let e = read_image(&dir.join("bad.tif")).unwrap_err().to_string();
        assert!(
            e.contains("bad.tif") && e.contains("not a readable TIFF"),
            "{e}"
        );
        let e = read_png(&dir.join("missing.png")).unwrap_err().to_string();
        assert!(e.contains("missing.png"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn reads_grey_and_rgb_tiffs_at_8_and_16_bits() {
        use tiff::encoder::{TiffEncoder, colortype};
        let dir = std::env::temp_dir().join(format!("oscilens-tiff-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (w, h) = (6u32, 4u32);
        let level = |i: usize| (i * 37 % 251) as u16;
        let grey8: Vec<u8> = (0..24).map(|i| level(i) as u8).collect();
        let grey16: Vec<u16> = (0..24).map(|i| level(i) * 200).collect();
        let rgb8: Vec<u8> = (0..24).flat_map(|i| [level(i) as u8, 10, 200]).collect();
        let write = |name: &str, f: &dyn Fn(&mut TiffEncoder<std::fs::File>)| {
            let path = dir.join(name);
            let mut e = TiffEncoder::new(std::fs::File::create(&path).unwrap()).unwrap();
            f(&mut e);
            path
        };
        let p8 = write("g8.tif", &|e| {
            e.write_image::<colortype::Gray8>(w, h, &grey8).unwrap()
        });
        let p16 = write("g16.TIFF", &|e| {
            e.write_image::<colortype::Gray16>(w, h, &grey16).unwrap()
        });
        let prgb = write("rgb.tif", &|e| {
            e.write_image::<colortype::RGB8>(w, h, &rgb8).unwrap()
        });
        let (img, d) = read_image(&p8).unwrap();
        assert_eq!((img.width(), img.height(), d), (6, 4, BitDepth::Eight));
        assert_eq!(img.get(5, 3), level(23) as f32);
        let (img, d) = read_image(&p16).unwrap();
        assert_eq!(d, BitDepth::Sixteen);
        assert_eq!(img.get(2, 1), (level(8) * 200) as f32);
        let (img, _) = read_image(&prgb).unwrap();
        let expected = 0.299 * level(7) as f32 + 0.587 * 10.0 + 0.114 * 200.0;
        assert!((img.get(1, 1) - expected).abs() < 1e-3);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
