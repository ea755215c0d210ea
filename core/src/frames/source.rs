//! The interface every frame reader implements, and what is said of a source.

use std::path::PathBuf;

use super::kinds::readable_recordings;
use crate::imgproc::{GrayImage, ImageError};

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
    /// ([`super::ahead`]); None when the source cannot open one (it is then read in place).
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
