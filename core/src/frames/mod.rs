//! Frame sources: one interface for every recording the trackers read — image folders
//! here, the video files in [`crate::video`] — with random access to any frame, the
//! bit depth, the frame rate and each frame's time. A source reads one frame at a
//! time; nothing holds a whole recording in memory.

pub mod ahead;
pub mod split;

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
        "{path}: no image frames found; the recordings read are {}",
        readable_recordings()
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
    /// A thread reading frames ahead stopped without its frame (a bug).
    #[error("frame {index}: the thread reading it stopped")]
    ReaderStopped {
        /// The frame.
        index: usize,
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
    /// What the grey levels are when they are not simply a mono sensor's (e.g. a
    /// colour sensor's raw data reduced to luma), in words.
    fn colour_note(&self) -> Option<String> {
        None
    }
    /// Whether the frames are made from events rather than taken through a lens: a
    /// marker's rim in them is not an optical edge, the same all round.
    fn made_from_events(&self) -> bool {
        false
    }
    /// Another reader of the same recording, for reading ahead on other threads
    /// ([`ahead`]); None when the source cannot open one (it is then read in place).
    fn reopen(&self) -> Option<Result<Box<dyn FrameSource>, FrameError>> {
        None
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
    fn colour_note(&self) -> Option<String> {
        (**self).colour_note()
    }
    fn made_from_events(&self) -> bool {
        (**self).made_from_events()
    }
    fn reopen(&self) -> Option<Result<Box<dyn FrameSource>, FrameError>> {
        (**self).reopen()
    }
}

/// Turns `image` over in place: full scale (2^`bit_depth` − 1) minus each value, so
/// that dark markers on a light face are bright markers on a dark one.
pub fn invert(image: &mut GrayImage, bit_depth: u8) {
    let full = ((1u64 << bit_depth.clamp(1, 32)) - 1) as f32;
    image.data_mut().iter_mut().for_each(|v| *v = full - *v);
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
    /// What the grey levels are, when not a mono sensor's (see
    /// [`FrameSource::colour_note`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub colour: Option<String>,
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
        colour: source.colour_note(),
    }
}

/// The kinds of recording [`open`] reads besides image folders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordingKind {
    /// Photron FASTCAM.
    Photron,
    /// Phantom.
    Cine,
    /// RIFF AVI.
    Avi,
    /// MP4 / QuickTime with H.264.
    Mp4,
    /// An event recording, made into frames.
    Events,
}

/// What [`open`] reads, by file extension, with the words the command line's help and
/// the messages use: the one list the reader is chosen from, so that what is said to
/// be read and what is read cannot drift apart. Anything else is a folder of images
/// or one image ([`IMAGE_EXTENSIONS`](crate::imgproc::IMAGE_EXTENSIONS)).
pub const RECORDING_KINDS: [(RecordingKind, &[&str], &str); 5] = [
    (
        RecordingKind::Photron,
        &["cih", "cihx", "mraw"],
        "Photron .cih/.cihx/.mraw (8, 12 or 16 bit; Mono or Raw)",
    ),
    (RecordingKind::Cine, &["cine"], "Phantom .cine"),
    (
        RecordingKind::Avi,
        &["avi"],
        ".avi (uncompressed, raw YUV or MJPEG)",
    ),
    (
        RecordingKind::Mp4,
        &["mp4", "m4v", "mov"],
        ".mp4/.m4v/.mov (H.264)",
    ),
    (
        RecordingKind::Events,
        &["aedat4", "raw", "dat"],
        "event recordings .aedat4/.raw/.dat made into frames",
    ),
];

/// Every kind of recording [`open`] reads, in words (for help texts and messages).
pub fn readable_recordings() -> String {
    let images = crate::imgproc::IMAGE_EXTENSIONS
        .iter()
        .filter(|e| !["tif", "jpg"].contains(e))
        .map(|e| e.to_ascii_uppercase())
        .collect::<Vec<_>>()
        .join(", ");
    let mut kinds = vec![format!(
        "a folder of images or one image ({images}; 8 or 16 bit)"
    )];
    kinds.extend(
        RECORDING_KINDS
            .iter()
            .map(|(_, _, words)| words.to_string()),
    );
    kinds.join(", ")
}

/// The kind of the recording at `path` by its extension, when it is a file of one of
/// [`RECORDING_KINDS`]; None for a folder or an image.
pub fn recording_kind(path: &Path) -> Option<RecordingKind> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    if !path.is_file() {
        return None;
    }
    RECORDING_KINDS
        .iter()
        .find(|(_, extensions, _)| extensions.contains(&ext.as_str()))
        .map(|(kind, _, _)| *kind)
}

/// Opens a recording of frames by its kind ([`readable_recordings`]): a folder of
/// images or one image, Photron `.cih`/`.cihx` (or the `.mraw` beside one), Phantom
/// `.cine`, `.avi`, `.mp4`/`.m4v`/`.mov`; an event recording gives frames made with
/// the default [`EventFrameOptions`] (see [`open_with`] to choose).
pub fn open(path: &Path) -> Result<Box<dyn FrameSource>, FrameError> {
    open_with(path, EventFrameOptions::default())
}

/// [`open`], with the frames of event recordings made as `events` says. A path with a
/// view suffix (`stereo.avi#left`, [`split`]) opens as that view of the recording.
pub fn open_with(
    path: &Path,
    events: EventFrameOptions,
) -> Result<Box<dyn FrameSource>, FrameError> {
    if let Some((base, view)) = split::parse(path) {
        let inner = open_with(&base, events)?;
        return Ok(Box::new(split::SplitSource::new(inner, view, path)?));
    }
    Ok(match recording_kind(path) {
        Some(RecordingKind::Photron) => Box::new(crate::video::photron::PhotronReader::open(path)?),
        Some(RecordingKind::Cine) => Box::new(crate::video::cine::CineReader::open(path)?),
        Some(RecordingKind::Avi) => Box::new(crate::video::avi::AviReader::open(path)?),
        Some(RecordingKind::Mp4) => Box::new(crate::video::mp4::Mp4Reader::open(path)?),
        Some(RecordingKind::Events) => Box::new(EventFrames::open(
            path,
            crate::events::OpenOptions::default(),
            events,
        )?),
        None => Box::new(ImageFolder::open(path)?),
    })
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
