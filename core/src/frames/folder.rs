//! Frames from a folder of images (or one image), in natural order of their names.

use std::path::{Path, PathBuf};

use super::source::{FrameError, FrameSource};
use crate::imgproc::{GrayImage, IMAGE_EXTENSIONS, read_image};

/// A folder of PNG, TIFF (8 or 16 bit), JPEG or BMP frames, in natural order of their names
/// (`frame_2.png` before `frame_10.png`); or one image file as a one-frame source.
#[derive(Debug, Clone)]
pub struct ImageFolder {
    files: Vec<PathBuf>,
    size: (usize, usize),
    bits: u8,
}

impl ImageFolder {
    /// Lists the folder (or takes the one file) and reads the first frame's size.
    pub fn open(dir: &Path) -> Result<Self, FrameError> {
        if dir.is_file() {
            let (first, depth) = read_image(dir)?;
            return Ok(Self {
                size: (first.width(), first.height()),
                bits: depth_bits(depth),
                files: vec![dir.to_path_buf()],
            });
        }
        let io = |source| FrameError::Io {
            path: dir.to_path_buf(),
            source,
        };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(io)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| IMAGE_EXTENSIONS.iter().any(|k| e.eq_ignore_ascii_case(k)))
            })
            .collect();
        if files.is_empty() {
            return Err(FrameError::Empty {
                path: dir.to_path_buf(),
            });
        }
        files.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
        let (first, depth) = read_image(&files[0])?;
        Ok(Self {
            size: (first.width(), first.height()),
            bits: depth_bits(depth),
            files,
        })
    }
}

fn depth_bits(depth: crate::imgproc::BitDepth) -> u8 {
    match depth {
        crate::imgproc::BitDepth::Eight => 8,
        crate::imgproc::BitDepth::Sixteen => 16,
    }
}

impl FrameSource for ImageFolder {
    fn reopen(&self) -> Option<Result<Box<dyn FrameSource>, FrameError>> {
        Some(Ok(Box::new(self.clone())))
    }

    fn bit_depth(&self) -> u8 {
        self.bits
    }

    fn frames(&self) -> usize {
        self.files.len()
    }

    fn size(&self) -> (usize, usize) {
        self.size
    }

    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
        let path = self.files.get(index).ok_or(FrameError::Index {
            index,
            frames: self.files.len(),
        })?;
        let (img, _) = read_image(path)?;
        if (img.width(), img.height()) != self.size {
            return Err(FrameError::Size {
                path: path.clone(),
                found_w: img.width(),
                found_h: img.height(),
                w: self.size.0,
                h: self.size.1,
            });
        }
        Ok(img)
    }
}

/// Compares names with runs of digits compared as numbers.
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return std::cmp::Ordering::Equal,
            (None, _) => return std::cmp::Ordering::Less,
            (_, None) => return std::cmp::Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let run = |s: &[u8]| s.iter().take_while(|c| c.is_ascii_digit()).count();
                let (na, nb) = (run(a), run(b));
                let (da, db) = (&a[..na], &b[..nb]);
                let trim = |d: &[u8]| {
                    let z = d.iter().take_while(|c| **c == b'0').count();
                    d[z.min(d.len().saturating_sub(1))..].to_vec()
                };
                let (ta, tb) = (trim(da), trim(db));
                let order = ta.len().cmp(&tb.len()).then(ta.cmp(&tb));
                if order != std::cmp::Ordering::Equal {
                    return order;
                }
                a = &a[na..];
                b = &b[nb..];
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                a = &a[1..];
                b = &b[1..];
            }
        }
    }
}
