//! Frame sources: one interface for every recording the trackers read — image folders
//! here, the video files in [`crate::video`] — with random access to any frame, the
//! bit depth, the frame rate and each frame's time. A source reads one frame at a
//! time; nothing holds a whole recording in memory.

use std::path::{Path, PathBuf};

use crate::events::to_frames::{EventFrameOptions, EventFrames};
use crate::imgproc::{GrayImage, IMAGE_EXTENSIONS, ImageError, read_image};

/// A frame source that cannot be opened or read.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The folder cannot be listed.
    #[error("{path}: {source}")]
    Io {
        /// The folder.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// No frame files in the folder.
    #[error(
        "{path}: no .png, .tif, .jpg or .bmp frames found (video files: .cih/.cihx/.mraw, .cine, .avi, .mp4)"
    )]
    Empty {
        /// The folder.
        path: PathBuf,
    },
    /// A frame file is bad.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// A frame differs in size from the first.
    #[error("{path}: {found_w}×{found_h} px, but the first frame is {w}×{h} px")]
    Size {
        /// The frame file.
        path: PathBuf,
        /// Its size.
        found_w: usize,
        /// Its size.
        found_h: usize,
        /// The first frame's size.
        w: usize,
        /// The first frame's size.
        h: usize,
    },
    /// A video file's bytes are not what its format says.
    #[error("{path}: at byte {offset}: expected {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// Where.
        offset: u64,
        /// What was expected.
        what: String,
    },
    /// A header field is missing or out of range.
    #[error("{path}: {what}")]
    Header {
        /// The header file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// An event recording behind the frames cannot be read.
    #[error(transparent)]
    Events(#[from] crate::events::EventError),
    /// A frame index past the end.
    #[error("frame {index} of a recording of {frames} frames")]
    Index {
        /// The index asked for.
        index: usize,
        /// Frames in the source.
        frames: usize,
    },
}

/// Where frames come from.
pub trait FrameSource: Send {
    /// Number of frames.
    fn frames(&self) -> usize;
    /// Width and height (px).
    fn size(&self) -> (usize, usize);
    /// Frame `index` as grey levels (the stored values: 0–255, 0–1023, 0–4095, …).
    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError>;
    /// Bits per stored sample (8, 10, 12, 16).
    fn bit_depth(&self) -> u8;
    /// Stored frames per second, when the recording says.
    fn fps(&self) -> Option<f64> {
        None
    }
    /// Time of frame `index` (s) from the recording's start, when known.
    fn frame_time_s(&self, index: usize) -> Option<f64> {
        self.fps().map(|f| index as f64 / f)
    }
}

impl<T: FrameSource + ?Sized> FrameSource for Box<T> {
    fn frames(&self) -> usize {
        (**self).frames()
    }
    fn size(&self) -> (usize, usize) {
        (**self).size()
    }
    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
        (**self).read(index)
    }
    fn bit_depth(&self) -> u8 {
        (**self).bit_depth()
    }
    fn fps(&self) -> Option<f64> {
        (**self).fps()
    }
    fn frame_time_s(&self, index: usize) -> Option<f64> {
        (**self).frame_time_s(index)
    }
}

/// What `oscilens video info` reports.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct VideoInfo {
    /// Number of frames.
    pub frames: usize,
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// Bits per stored sample.
    pub bit_depth: u8,
    /// Stored frames per second, when known.
    pub fps: Option<f64>,
    /// Frames ÷ frame rate (s), when known.
    pub duration_s: Option<f64>,
}

/// The summary of a frame source.
pub fn info(source: &dyn FrameSource) -> VideoInfo {
    let (width, height) = source.size();
    VideoInfo {
        frames: source.frames(),
        width,
        height,
        bit_depth: source.bit_depth(),
        fps: source.fps(),
        duration_s: source.fps().map(|f| source.frames() as f64 / f),
    }
}

/// Opens a recording of frames by its kind: a folder of images or one image, Photron
/// `.cih`/`.cihx` (or the `.mraw` beside one), Phantom `.cine`, `.avi` (uncompressed
/// or MJPEG), `.mp4`/`.m4v`/`.mov` (H.264); an event recording
/// (`.aedat4`, `.raw`, `.dat`) gives frames made with the default
/// [`EventFrameOptions`] (see [`open_with`] to choose).
pub fn open(path: &Path) -> Result<Box<dyn FrameSource>, FrameError> {
    open_with(path, EventFrameOptions::default())
}

/// [`open`], with the frames of event recordings made as `events` says.
pub fn open_with(
    path: &Path,
    events: EventFrameOptions,
) -> Result<Box<dyn FrameSource>, FrameError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("cih" | "cihx" | "mraw") if path.is_file() => {
            Ok(Box::new(crate::video::photron::PhotronReader::open(path)?))
        }
        Some("cine") if path.is_file() => Ok(Box::new(crate::video::cine::CineReader::open(path)?)),
        Some("avi") if path.is_file() => Ok(Box::new(crate::video::avi::AviReader::open(path)?)),
        Some("mp4" | "m4v" | "mov") if path.is_file() => {
            Ok(Box::new(crate::video::mp4::Mp4Reader::open(path)?))
        }
        Some("aedat4" | "raw" | "dat") if path.is_file() => Ok(Box::new(EventFrames::open(
            path,
            crate::events::OpenOptions::default(),
            events,
        )?)),
        _ => Ok(Box::new(ImageFolder::open(path)?)),
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imgproc::{BitDepth, write_png};

    #[test]
    fn natural_order() {
        let mut names = vec!["f10.png", "f2.png", "f1.png", "f02b.png", "g1.png"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            names,
            vec!["f1.png", "f2.png", "f02b.png", "f10.png", "g1.png"]
        );
    }

    #[test]
    fn folder_reads_frames_in_order_and_reports_bad_ones() {
        let dir = std::env::temp_dir().join(format!("oscilens-folder-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        assert!(matches!(
            ImageFolder::open(&dir),
            Err(FrameError::Empty { .. })
        ));
        for i in [1, 10, 2] {
            write_png(
                &dir.join(format!("frame_{i}.png")),
                &GrayImage::filled(4, 3, i as f32),
                BitDepth::Eight,
            )
            .unwrap();
        }
        std::fs::write(dir.join("notes.txt"), "ignored").unwrap();
        let mut folder = ImageFolder::open(&dir).unwrap();
        assert_eq!((folder.frames(), folder.size()), (3, (4, 3)));
        let levels: Vec<f32> = (0..3).map(|i| folder.read(i).unwrap().get(0, 0)).collect();
        assert_eq!(levels, vec![1.0, 2.0, 10.0]);
        assert!(
            folder
                .read(3)
                .unwrap_err()
                .to_string()
                .contains("frame 3 of a recording of 3")
        );
        write_png(
            &dir.join("frame_11.png"),
            &GrayImage::filled(5, 3, 0.0),
            BitDepth::Eight,
        )
        .unwrap();
        let mut folder = ImageFolder::open(&dir).unwrap();
        let e = folder.read(3).unwrap_err().to_string();
        assert!(e.contains("frame_11.png") && e.contains("5×3 px"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn tiff_folders_and_single_files_are_sources() {
        use tiff::encoder::{TiffEncoder, colortype};
        let dir = std::env::temp_dir().join(format!("oscilens-tiffs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for i in [3u16, 20, 7] {
            let file = std::fs::File::create(dir.join(format!("img{i}.tiff"))).unwrap();
            TiffEncoder::new(file)
                .unwrap()
                .write_image::<colortype::Gray16>(3, 2, &[i * 1000; 6])
                .unwrap();
        }
        let mut folder = ImageFolder::open(&dir).unwrap();
        let levels: Vec<f32> = (0..3).map(|i| folder.read(i).unwrap().get(2, 1)).collect();
        assert_eq!(levels, vec![3000.0, 7000.0, 20000.0]);
        let mut one = ImageFolder::open(&dir.join("img7.tiff")).unwrap();
        assert_eq!((one.frames(), one.size()), (1, (3, 2)));
        assert_eq!(one.read(0).unwrap().get(0, 0), 7000.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
