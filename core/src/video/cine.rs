//! Vision Research Phantom `.cine` files: a 44-byte CINEFILEHEADER (`CI`, image
//! counts and the offsets of the bitmap header, the setup block and the image offset
//! table), a BITMAPINFOHEADER (size, bit count, compression), the setup block (frame
//! rate), a table of i64 image offsets, and each image as an annotation block (its
//! first u32 is its length) followed by the pixels. Grey images only: 8 or 16 bits per
//! sample (rows stored bottom-up when the height is positive, as in BMP), packed
//! 10-bit (compression 256: four samples in five bytes, most significant bits first,
//! rows top-down) and packed 12-bit (compression 1024: two samples in three bytes).
//!
//! Packed 10-bit samples are Phantom's companded codes (0–1023). Vision Research maps
//! them to linear 12-bit values with a fixed lookup table that is not reproduced here;
//! the codes grow monotonically with intensity, which is what the trackers need.
//! scripts/cine_pyidi.py checks that these codes, put through that table, give exactly
//! the frames pyIDI reads.

use std::path::{Path, PathBuf};

use super::{read_at, unpack_10, unpack_12};
use crate::frames::source::{FrameError, FrameSource};
use crate::imgproc::GrayImage;

/// How samples are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Packing {
    Eight,
    Sixteen,
    Packed10,
    Packed12,
}

/// A Phantom CINE recording.
pub struct CineReader {
    path: PathBuf,
    file: std::fs::File,
    width: usize,
    height: usize,
    bottom_up: bool,
    packing: Packing,
    image_bytes: usize,
    offsets: Vec<u64>,
    fps: Option<f64>,
    first_image: i64,
    buffer: Vec<u8>,
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

impl CineReader {
    /// Opens a file and reads its headers and image offset table.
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
        let mut head = [0u8; 44];
        read_at(&mut file, path, 0, &mut head, "the CINE file header")?;
        if &head[..2] != b"CI" {
            return Err(format(0, "the CINE signature `CI`".into()));
        }
        let first_image = i64::from(le_u32(&head, 16) as i32);
        let count = le_u32(&head, 20) as usize;
        let off_bitmap = u64::from(le_u32(&head, 24));
        let off_setup = u64::from(le_u32(&head, 28));
        let off_offsets = u64::from(le_u32(&head, 32));
        if off_offsets + 8 * count as u64 > len {
            return Err(format(
                32,
                format!("an image offset table of {count} entries inside the file's {len} bytes"),
            ));
        }
        let mut bmp = [0u8; 40];
        read_at(
            &mut file,
            path,
            off_bitmap,
            &mut bmp,
            "the BITMAPINFOHEADER",
        )?;
        let width = le_u32(&bmp, 4) as i32;
        let height = le_u32(&bmp, 8) as i32;
        let bit_count = le_u16(&bmp, 14);
        let compression = le_u32(&bmp, 16);
        let size_image = le_u32(&bmp, 20) as usize;
        if width <= 0 || height == 0 || width > 1 << 16 || height.unsigned_abs() > 1 << 16 {
            return Err(format(
                off_bitmap + 4,
                format!("an image size, not {width} × {height}"),
            ));
        }
        let (w, h) = (width as usize, height.unsigned_abs() as usize);
        let (packing, row_bytes) = match (bit_count, compression) {
            (8, 0) => (Packing::Eight, w.div_ceil(4) * 4),
            (16, 0) => (Packing::Sixteen, (2 * w).div_ceil(4) * 4),
            (16, 256) if w % 4 == 0 => (Packing::Packed10, w * 10 / 8),
            (16, 1024) if w % 2 == 0 => (Packing::Packed12, w * 12 / 8),
            (24 | 48, _) => {
                return Err(format(
                    off_bitmap + 14,
                    "a grey recording; colour CINE files are not read".into(),
                ));
            }
            _ => {
                return Err(format(
                    off_bitmap + 14,
                    format!(
                        "8 or 16 bits, uncompressed or packed 10/12-bit; found {bit_count} bits with compression {compression}"
                    ),
                ));
            }
        };
        // Packed rows are whole; uncompressed rows are padded to 4 bytes.
        let image_bytes = row_bytes * h;
        if size_image != 0 && size_image < image_bytes {
            return Err(format(
                off_bitmap + 20,
                format!("an image size of at least {image_bytes} bytes, not {size_image}"),
            ));
        }
        if image_bytes as u64 > len {
            return Err(format(
                off_bitmap + 4,
                format!("images of {w} × {h} px that fit in the file's {len} bytes"),
            ));
        }
        let mut table = vec![0u8; 8 * count];
        read_at(
            &mut file,
            path,
            off_offsets,
            &mut table,
            "the image offset table",
        )?;
        let offsets: Vec<u64> = table
            .chunks_exact(8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap()))
            .collect();
        Ok(Self {
            path: path.to_path_buf(),
            fps: read_frame_rate(&mut file, path, off_setup, off_offsets),
            file,
            width: w,
            height: h,
            bottom_up: height > 0 && matches!(packing, Packing::Eight | Packing::Sixteen),
            packing,
            image_bytes,
            offsets,
            first_image,
            buffer: vec![0; row_bytes * h],
        })
    }

    /// The camera's number of the first stored image (relative to the trigger).
    pub fn first_image_number(&self) -> i64 {
        self.first_image
    }
}

/// The setup block's frame rate: the f64 `dFrameRate` at byte 10,400 when the block
/// (as long as its `Length` field says) reaches it and it is positive, else the u32
/// `FrameRate` at byte 768.
fn read_frame_rate(file: &mut std::fs::File, path: &Path, setup: u64, end: u64) -> Option<f64> {
    // The block's own length (u16 at byte 142) bounds it; older files end early.
    let mut length = [0u8; 2];
    read_at(file, path, setup + 142, &mut length, "the setup length").ok()?;
    let size = match u64::from(u16::from_le_bytes(length)) {
        0 => end.checked_sub(setup)?,
        n => n.min(end.checked_sub(setup)?),
    };
    if size >= 10_408 {
        let mut b = [0u8; 8];
        read_at(file, path, setup + 10_400, &mut b, "dFrameRate").ok()?;
        let rate = f64::from_le_bytes(b);
        if rate.is_finite() && rate > 0.0 {
            return Some(rate);
        }
    }
    if size >= 772 {
        let mut b = [0u8; 4];
        read_at(file, path, setup + 768, &mut b, "FrameRate").ok()?;
        let rate = u32::from_le_bytes(b);
        return (rate > 0).then_some(f64::from(rate));
    }
    None
}

impl FrameSource for CineReader {
    fn reopen(&self) -> Option<Result<Box<dyn FrameSource>, FrameError>> {
        Some(Self::open(&self.path).map(|r| Box::new(r) as Box<dyn FrameSource>))
    }

    fn frames(&self) -> usize {
        self.offsets.len()
    }

    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn bit_depth(&self) -> u8 {
        match self.packing {
            Packing::Eight => 8,
            Packing::Sixteen => 16,
            Packing::Packed10 => 10,
            Packing::Packed12 => 12,
        }
    }

    fn fps(&self) -> Option<f64> {
        self.fps
    }

    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
        let &at = self.offsets.get(index).ok_or(FrameError::Index {
            index,
            frames: self.offsets.len(),
        })?;
        let mut annotation = [0u8; 4];
        read_at(
            &mut self.file,
            &self.path,
            at,
            &mut annotation,
            &format!("image {index}'s annotation"),
        )?;
        let skip = u64::from(u32::from_le_bytes(annotation));
        read_at(
            &mut self.file,
            &self.path,
            at + skip,
            &mut self.buffer[..self.image_bytes],
            &format!("image {index}"),
        )?;
        let (w, h) = (self.width, self.height);
        let row_bytes = self.image_bytes / h;
        let mut data = vec![0.0f32; w * h];
        for (r, row) in data.chunks_exact_mut(w).enumerate() {
            let stored = if self.bottom_up { h - 1 - r } else { r };
            let bytes = &self.buffer[stored * row_bytes..(stored + 1) * row_bytes];
            match self.packing {
                Packing::Eight => row
                    .iter_mut()
                    .zip(bytes)
                    .for_each(|(d, &b)| *d = f32::from(b)),
                Packing::Sixteen => row
                    .iter_mut()
                    .zip(bytes.chunks_exact(2))
                    .for_each(|(d, b)| *d = f32::from(u16::from_le_bytes([b[0], b[1]]))),
                Packing::Packed10 => unpack_10(bytes, row),
                Packing::Packed12 => unpack_12(bytes, row),
            }
        }
        Ok(GrayImage::from_vec(w, h, data).expect("sized above"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A CINE file of `frames` 16-bit 3×2 images stored bottom-up, pixel (x, y) of
    /// frame f = 100f + 10y + x.
    fn write_cine(path: &Path, frames: u32) {
        let (w, h) = (3usize, 2usize);
        let row = (2 * w).div_ceil(4) * 4;
        let mut b = vec![0u8; 44];
        b[..2].copy_from_slice(b"CI");
        b[20..24].copy_from_slice(&frames.to_le_bytes());
        b[24..28].copy_from_slice(&44u32.to_le_bytes());
        let setup = 84u32;
        let table = setup + 800;
        b[28..32].copy_from_slice(&setup.to_le_bytes());
        b[32..36].copy_from_slice(&table.to_le_bytes());
        let mut bmp = [0u8; 40];
        bmp[4..8].copy_from_slice(&(w as i32).to_le_bytes());
        bmp[8..12].copy_from_slice(&(h as i32).to_le_bytes());
        bmp[14..16].copy_from_slice(&16u16.to_le_bytes());
        bmp[20..24].copy_from_slice(&((row * h) as u32).to_le_bytes());
        b.extend(bmp);
        let mut setup_block = vec![0u8; 800];
        setup_block[142..144].copy_from_slice(&800u16.to_le_bytes());
        setup_block[768..772].copy_from_slice(&2500u32.to_le_bytes());
        b.extend(setup_block);
        let first = table as usize + 8 * frames as usize;
        let stride = 8 + row * h;
        for f in 0..frames as usize {
            b.extend(((first + f * stride) as u64).to_le_bytes());
        }
        for f in 0..frames as usize {
            b.extend(8u32.to_le_bytes());
            b.extend([0u8; 4]);
            for stored in 0..h {
                let y = h - 1 - stored;
                let mut bytes: Vec<u8> = (0..w)
                    .flat_map(|x| ((100 * f + 10 * y + x) as u16).to_le_bytes())
                    .collect();
                bytes.resize(row, 0);
                b.extend(bytes);
            }
        }
        std::fs::write(path, b).unwrap();
    }

    #[test]
    fn bottom_up_16_bit_images_come_out_top_down_and_bad_files_say_where() {
        let path = std::env::temp_dir().join(format!("oscilens-cine-{}.cine", std::process::id()));
        write_cine(&path, 3);
        let mut r = CineReader::open(&path).unwrap();
        assert_eq!(
            (r.frames(), r.size(), r.bit_depth(), r.fps()),
            (3, (3, 2), 16, Some(2500.0))
        );
        let img = r.read(2).unwrap();
        assert_eq!((img.get(0, 0), img.get(2, 1)), (200.0, 212.0));
        let mut bytes = std::fs::read(&path).unwrap();
        let cut = bytes.len() - 5;
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let e = CineReader::open(&path)
            .unwrap()
            .read(2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("image 2") && e.contains("at byte"), "{e}");
        bytes[20..24].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let e = CineReader::open(&path).err().unwrap().to_string();
        assert!(e.contains("image offset table"), "{e}");
        bytes[0] = b'X';
        std::fs::write(&path, &bytes).unwrap();
        assert!(
            CineReader::open(&path)
                .err()
                .unwrap()
                .to_string()
                .contains("signature")
        );
        std::fs::remove_file(path).unwrap();
    }
}
