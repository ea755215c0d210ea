//! Motion magnification of a recording's region, written out (`oscilens magnify`):
//! the region of every frame through the linear or the phase-based magnifier
//! (`imgproc::magnify`, `imgproc::phase_magnify`), streamed frame by frame, as PNG
//! frames in a folder or as an MJPEG AVI, alone or beside the original region (the
//! original left, the magnified right). The magnified frames show 1 + α times the
//! motion inside the band; a track on them is divided back by 1 + α.

use std::path::Path;

use super::PipelineError;
use crate::frames::FrameSource;
use crate::imgproc::magnify::{LinearMagnifier, MagnifyError, MagnifyOptions};
use crate::imgproc::phase_magnify::PhaseMagnifier;
use crate::imgproc::preprocess::Roi;
use crate::imgproc::{BitDepth, GrayImage, write_png};
use crate::progress::Progress;
use crate::video::avi_writer::{AviCodec, AviWriter};

/// Which magnification.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MagnifyMethod {
    /// Linear Eulerian (intensity band-passed and amplified): fast; its magnified
    /// motion must stay within the edges' blur (about a pixel).
    Linear,
    /// Phase-based (complex steerable pyramid): large magnified motions hold.
    Phase,
}

/// A magnification: the method, α and the temporal band.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Magnification {
    /// Which method.
    pub method: MagnifyMethod,
    /// α: the band's motion comes out 1 + α times larger.
    pub alpha: f64,
    /// The temporal band (Hz).
    pub band_hz: (f64, f64),
}

/// Either magnifier, streaming.
pub(crate) enum Magnifier {
    Linear(LinearMagnifier),
    Phase(PhaseMagnifier),
}

impl Magnifier {
    /// A magnifier for frames at `fps` frames/s (second-order band edges).
    pub(crate) fn new(m: Magnification, fps: f64) -> Result<Self, MagnifyError> {
        let options = MagnifyOptions {
            alpha: m.alpha,
            band_hz: m.band_hz,
            fps,
            order: 2,
            blur_px: 0.0,
        };
        Ok(match m.method {
            MagnifyMethod::Linear => Self::Linear(LinearMagnifier::new(options)?),
            MagnifyMethod::Phase => Self::Phase(PhaseMagnifier::new(options)?),
        })
    }

    /// The next frame magnified.
    pub(crate) fn push(&mut self, frame: &GrayImage) -> Result<GrayImage, MagnifyError> {
        match self {
            Self::Linear(m) => m.push(frame),
            Self::Phase(m) => m.push(frame),
        }
    }
}

/// Where the magnified frames go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MagnifiedOutput {
    /// PNG frames (`frame_NNNNNN.png`) in a folder.
    Folder,
    /// One MJPEG AVI file.
    Avi,
}

/// What was written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagnifiedSummary {
    /// Frames written.
    pub frames: usize,
    /// Their size (px).
    pub size: (usize, usize),
    /// The frame rate (frames/s).
    pub fps: f64,
}

/// Magnifies `roi` of every frame of `source` (at `fps` where it has no rate) and
/// writes it to `out` as `output` says; `beside`: the original region to the left.
pub fn magnify_recording(
    source: &mut dyn FrameSource,
    roi: Roi,
    magnification: Magnification,
    fps: Option<f64>,
    (out, output): (&Path, MagnifiedOutput),
    beside: bool,
    progress: &dyn Progress,
) -> Result<MagnifiedSummary, PipelineError> {
    let invalid = |what: String| PipelineError::Invalid {
        path: out.display().to_string(),
        what,
    };
    let fps = source
        .fps()
        .or(fps)
        .ok_or_else(|| invalid("the recording has no frame rate: give one".into()))?;
    let (w, h) = source.size();
    if roi.width < 8 || roi.height < 8 || roi.x + roi.width > w || roi.y + roi.height > h {
        return Err(invalid(format!(
            "the region {},{} {}×{} px does not fit the {w}×{h} px frames (at least 8×8)",
            roi.x, roi.y, roi.width, roi.height
        )));
    }
    let mut magnifier = Magnifier::new(magnification, fps)
        .map_err(|e| invalid(format!("the magnification: {e}")))?;
    let full = ((1u32 << source.bit_depth()) - 1) as f32;
    let scale = 255.0 / full;
    let size = (roi.width * if beside { 2 } else { 1 }, roi.height);
    let mut avi = match output {
        MagnifiedOutput::Avi => Some(AviWriter::create_with(
            out,
            size,
            fps,
            AviCodec::Mjpeg { quality: 95 },
        )?),
        MagnifiedOutput::Folder => {
            super::files::ensure_dir(out)?;
            None
        }
    };
    let frames = source.frames();
    for f in 0..frames {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled);
        }
        let frame = source.read(f)?;
        let region = GrayImage::from_fn(roi.width, roi.height, |x, y| {
            frame.get(roi.x + x, roi.y + y) * scale
        });
        let magnified = magnifier
            .push(&region)
            .map_err(|e| invalid(format!("frame {f}: {e}")))?;
        let image = GrayImage::from_fn(size.0, size.1, |x, y| {
            let v = if beside && x < roi.width {
                region.get(x, y)
            } else {
                magnified.get(x % roi.width, y)
            };
            v.clamp(0.0, 255.0)
        });
        match &mut avi {
            Some(writer) => writer.write(&image)?,
            None => write_png(
                &out.join(super::frames::frame_file_name(f)),
                &image,
                BitDepth::Eight,
            )?,
        }
        if f.is_multiple_of(8) || f + 1 == frames {
            progress.update("magnifying", (f + 1) as f64 / frames as f64);
        }
    }
    if let Some(writer) = avi {
        writer.finish()?;
    }
    Ok(MagnifiedSummary { frames, size, fps })
}
