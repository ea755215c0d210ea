//! One view of a stereo camera that records both views in one frame (side by side, as a
//! 2560 × 720 MJPEG of two 1280 × 720 views, or top and bottom): a recording path with
//! a view suffix — `stereo.avi#left`, `#right`, `#top`, `#bottom`, optionally with the
//! split's column or row, `#right@1280` — opens as the frames of that view alone, so a
//! view is a camera everywhere a recording is (sessions, the CLI, the flow). A path
//! that exists as it is is never read as a view. Pixels of a view keep their own
//! origin: (0, 0) is the centre of the view's top-left pixel.

use std::path::{Path, PathBuf};

use super::source::{FrameError, FrameSource};
use crate::imgproc::GrayImage;

/// Which view of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// Columns before the split.
    Left,
    /// Columns from the split on.
    Right,
    /// Rows before the split.
    Top,
    /// Rows from the split on.
    Bottom,
}

/// A view and where the frame is split (px; None: at half the width or height).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Split {
    /// The view.
    pub view: View,
    /// The split's column (left/right) or row (top/bottom).
    pub at: Option<usize>,
}

impl Split {
    /// The suffix that names this view of a recording (`#left`, `#right@1280`).
    pub fn suffix(&self) -> String {
        let name = match self.view {
            View::Left => "left",
            View::Right => "right",
            View::Top => "top",
            View::Bottom => "bottom",
        };
        match self.at {
            Some(at) => format!("#{name}@{at}"),
            None => format!("#{name}"),
        }
    }

    /// `path` with this view's suffix.
    pub fn of(&self, path: &Path) -> PathBuf {
        let mut text = path.as_os_str().to_os_string();
        text.push(self.suffix());
        PathBuf::from(text)
    }

    /// The view's rectangle (x, y, width, height) in a `width` × `height` frame.
    fn rect(&self, (width, height): (usize, usize)) -> Option<(usize, usize, usize, usize)> {
        let across = matches!(self.view, View::Left | View::Right);
        let extent = if across { width } else { height };
        let at = self.at.unwrap_or(extent / 2);
        if at == 0 || at >= extent {
            return None;
        }
        Some(match self.view {
            View::Left => (0, 0, at, height),
            View::Right => (at, 0, width - at, height),
            View::Top => (0, 0, width, at),
            View::Bottom => (0, at, width, height - at),
        })
    }
}

/// How a stereo camera's frame holds its two views.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StereoLayout {
    /// Left and right halves (2560 × 720 = two 1280 × 720 views).
    #[default]
    SideBySide,
    /// Top and bottom halves.
    TopBottom,
}

impl StereoLayout {
    /// The two views' paths of `recording` (left then right, or top then bottom),
    /// split at half the frame.
    pub fn views_of(&self, recording: &Path) -> [PathBuf; 2] {
        let views = match self {
            Self::SideBySide => [View::Left, View::Right],
            Self::TopBottom => [View::Top, View::Bottom],
        };
        views.map(|view| Split { view, at: None }.of(recording))
    }

    /// One view's size (px) in a `width` × `height` frame.
    pub fn view_size(&self, (width, height): (usize, usize)) -> (usize, usize) {
        match self {
            Self::SideBySide => (width / 2, height),
            Self::TopBottom => (width, height / 2),
        }
    }
}

/// The recording and the view a path with a view suffix names; None for a path
/// without one, or one that exists as it is.
pub fn parse(path: &Path) -> Option<(PathBuf, Split)> {
    if path.exists() {
        return None;
    }
    let text = path.to_str()?;
    let (base, suffix) = text.rsplit_once('#')?;
    let (name, at) = match suffix.split_once('@') {
        Some((n, a)) => (n, Some(a.parse::<usize>().ok()?)),
        None => (suffix, None),
    };
    let view = match name {
        "left" => View::Left,
        "right" => View::Right,
        "top" => View::Top,
        "bottom" => View::Bottom,
        _ => return None,
    };
    Some((PathBuf::from(base), Split { view, at }))
}

/// One recording read by one or more views: each frame decoded once for all of them
/// (the last frame read is kept); with `ahead`, frames read in order come from
/// threads decoding ahead (the next index they give beside them), any other read
/// stops them and reads in place.
struct SharedFrames {
    inner: Box<dyn FrameSource>,
    last: Option<(usize, GrayImage)>,
    ahead: Option<(super::ahead::ReadAhead, usize)>,
}

type Shared = std::sync::Arc<std::sync::Mutex<SharedFrames>>;

fn shared(inner: Box<dyn FrameSource>) -> Shared {
    std::sync::Arc::new(std::sync::Mutex::new(SharedFrames {
        inner,
        last: None,
        ahead: None,
    }))
}

impl SharedFrames {
    /// Frame `index`, decoded once.
    fn frame(&mut self, index: usize) -> Result<&GrayImage, FrameError> {
        if self.last.as_ref().is_none_or(|(k, _)| *k != index) {
            let frame = match &mut self.ahead {
                Some((ahead, next)) if *next == index => {
                    *next += 1;
                    match ahead.next_frame() {
                        Some((_, frame)) => frame?,
                        None => self.inner.read(index)?,
                    }
                }
                _ => {
                    self.ahead = None;
                    self.inner.read(index)?
                }
            };
            self.last = Some((index, frame));
        }
        Ok(&self.last.as_ref().expect("just read").1)
    }
}

/// The frames of one view of a recording.
pub struct SplitSource {
    frames: Shared,
    split: Split,
    rect: (usize, usize, usize, usize),
}

impl SplitSource {
    /// The view `split` of `inner` (from `path`, for messages).
    pub fn new(inner: Box<dyn FrameSource>, split: Split, path: &Path) -> Result<Self, FrameError> {
        Self::of_shared(shared(inner), split, path)
    }

    /// The view `split` of a recording other views may read too.
    fn of_shared(frames: Shared, split: Split, path: &Path) -> Result<Self, FrameError> {
        let size = lock(&frames).inner.size();
        let rect = split.rect(size).ok_or_else(|| FrameError::Header {
            path: path.to_path_buf(),
            what: format!(
                "the view {} does not fit the recording's {}×{} px frames",
                split.suffix(),
                size.0,
                size.1
            ),
        })?;
        Ok(Self {
            frames,
            split,
            rect,
        })
    }

    fn with<T>(&self, f: impl FnOnce(&mut SharedFrames) -> T) -> T {
        f(&mut lock(&self.frames))
    }
}

fn lock(frames: &Shared) -> std::sync::MutexGuard<'_, SharedFrames> {
    frames
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl FrameSource for SplitSource {
    fn frames(&self) -> usize {
        self.with(|s| s.inner.frames())
    }
    fn size(&self) -> (usize, usize) {
        (self.rect.2, self.rect.3)
    }
    fn read(&mut self, index: usize) -> Result<GrayImage, FrameError> {
        let (x0, y0, w, h) = self.rect;
        self.with(|s| {
            let frame = s.frame(index)?;
            Ok(GrayImage::from_fn(w, h, |x, y| frame.get(x0 + x, y0 + y)))
        })
    }
    fn bit_depth(&self) -> u8 {
        self.with(|s| s.inner.bit_depth())
    }
    fn fps(&self) -> Option<f64> {
        self.with(|s| s.inner.fps())
    }
    fn frame_time_s(&self, index: usize) -> Option<f64> {
        self.with(|s| s.inner.frame_time_s(index))
    }
    fn colour_note(&self) -> Option<String> {
        self.with(|s| s.inner.colour_note())
    }
    fn made_from_events(&self) -> bool {
        self.with(|s| s.inner.made_from_events())
    }
    fn reopen(&self) -> Option<Result<Box<dyn FrameSource>, FrameError>> {
        let (split, rect) = (self.split, self.rect);
        let inner = self.with(|s| s.inner.reopen())?;
        Some(inner.map(|inner| {
            Box::new(SplitSource {
                frames: shared(inner),
                split,
                rect,
            }) as Box<dyn FrameSource>
        }))
    }
}

/// Opens every path as [`super::open`] does, the views of one recording (the same
/// path before the view suffix) sharing its reader: read in lockstep, each frame is
/// decoded once for all of them. With `readers` above 0, a shared recording read
/// from frame 0 in order is decoded ahead on that many threads
/// ([`super::ahead::ReadAhead`]).
pub fn open_views(
    paths: &[&Path],
    readers: usize,
) -> Result<Vec<Box<dyn FrameSource>>, FrameError> {
    let mut opened: Vec<(PathBuf, Shared)> = Vec::new();
    let mut out: Vec<Box<dyn FrameSource>> = Vec::new();
    for path in paths {
        let Some((base, view)) = parse(path) else {
            out.push(super::open(path)?);
            continue;
        };
        let frames = match opened.iter().find(|(b, _)| *b == base) {
            Some((_, f)) => f.clone(),
            None => {
                let f = shared(super::open(&base)?);
                if readers > 0 {
                    let mut s = lock(&f);
                    let frames = s.inner.frames();
                    s.ahead = super::ahead::ReadAhead::start(s.inner.as_ref(), 0..frames, readers)?
                        .map(|a| (a, 0));
                }
                opened.push((base, f.clone()));
                f
            }
        };
        out.push(Box::new(SplitSource::of_shared(frames, view, path)?));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imgproc::{BitDepth, write_png};

    #[test]
    fn views_opened_together_share_one_reader() {
        let dir = std::env::temp_dir().join(format!("oscilens-split-views-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for f in 0..3 {
            let image = GrayImage::from_fn(8, 3, |x, y| (x + 10 * y + 50 * f) as f32);
            write_png(&dir.join(format!("frame_{f}.png")), &image, BitDepth::Eight).unwrap();
        }
        let left = Split {
            view: View::Left,
            at: None,
        }
        .of(&dir);
        let right = Split {
            view: View::Right,
            at: None,
        }
        .of(&dir);
        // In place, and decoded ahead on two threads (the read back to frame 1
        // stops them and reads in place).
        for readers in [0, 2] {
            let mut views = open_views(&[&left, &right], readers).unwrap();
            for f in [0, 1, 2, 1] {
                let l = views[0].read(f).unwrap();
                let r = views[1].read(f).unwrap();
                assert_eq!(
                    (l.get(0, 0), r.get(0, 0)),
                    ((50 * f) as f32, (4 + 50 * f) as f32)
                );
            }
            assert_eq!((views[1].frames(), views[1].size()), (3, (4, 3)));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_side_by_side_frame_opens_as_its_two_views() {
        let dir = std::env::temp_dir().join(format!("oscilens-split-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Two frames 8 × 3: the left half's values are x + 10·y, the right half's 100 +.
        for f in 0..2 {
            let image = GrayImage::from_fn(8, 3, |x, y| {
                (if x < 4 { 0 } else { 100 } + (x % 4) + 10 * y + 50 * f) as f32
            });
            write_png(&dir.join(format!("frame_{f}.png")), &image, BitDepth::Eight).unwrap();
        }
        let right = Split {
            view: View::Right,
            at: None,
        }
        .of(&dir);
        assert!(right.to_string_lossy().ends_with("#right"));
        let mut r = super::super::open(&right).unwrap();
        assert_eq!((r.size(), r.frames()), ((4, 3), 2));
        let frame = r.read(1).unwrap();
        assert_eq!(frame.get(0, 0), 150.0);
        assert_eq!(frame.get(3, 2), 173.0);
        let mut l = super::super::open(Path::new(&format!("{}#left", dir.display()))).unwrap();
        assert_eq!(l.read(0).unwrap().get(3, 1), 13.0);
        // A split column of one's own, and views that do not fit.
        let mut narrow =
            super::super::open(Path::new(&format!("{}#left@3", dir.display()))).unwrap();
        assert_eq!(narrow.size(), (3, 3));
        assert_eq!(narrow.read(0).unwrap().get(2, 0), 2.0);
        let e = super::super::open(Path::new(&format!("{}#top@3", dir.display())))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("#top@3") && e.contains("8×3 px"), "{e}");
        assert!(parse(Path::new(&format!("{}#middle", dir.display()))).is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
