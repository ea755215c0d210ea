//! Motion magnification of a recording's region, written out (`oscilens magnify`):
//! the region of every frame through the linear or the phase-based magnifier
//! (`imgproc::magnify`, `imgproc::phase_magnify`), streamed frame by frame, as PNG
//! frames in a folder, as an MJPEG AVI or as an H.264 MP4, alone or beside the original region (the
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
use crate::video::mp4_writer::Mp4Writer;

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
    /// One H.264 MP4 file.
    Mp4,
}

/// The file being written.
enum Writer {
    Avi(AviWriter),
    Mp4(Box<Mp4Writer>),
    Folder,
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

/// The frame rate of `source` (or `fps` where it has none), with `roi` checked to fit
/// its frames (at least 8 × 8 px); errors name `label`.
fn rate_for(
    source: &dyn FrameSource,
    roi: Roi,
    fps: Option<f64>,
    label: &str,
) -> Result<f64, PipelineError> {
    let invalid = |what: String| PipelineError::Invalid {
        path: label.to_string(),
        what,
    };
    let (w, h) = source.size();
    if roi.width < 8 || roi.height < 8 || roi.x + roi.width > w || roi.y + roi.height > h {
        return Err(invalid(format!(
            "the region {},{} {}×{} px does not fit the {w}×{h} px frames (at least 8×8)",
            roi.x, roi.y, roi.width, roi.height
        )));
    }
    source
        .fps()
        .or(fps)
        .ok_or_else(|| invalid("the recording has no frame rate: give one".into()))
}

/// `roi` of the frames of `source` (at `fps` where it has no rate; the first `limit`
/// frames, or all) through the magnifier, each frame's region (8-bit scale) and its
/// magnified look handed to `each` with the frame's index; errors name `label`.
fn for_each_magnified(
    (source, label): (&mut dyn FrameSource, &str),
    roi: Roi,
    magnification: Magnification,
    (fps, limit): (Option<f64>, Option<usize>),
    progress: &dyn Progress,
    mut each: impl FnMut(usize, &GrayImage, &GrayImage) -> Result<(), PipelineError>,
) -> Result<f64, PipelineError> {
    let invalid = |what: String| PipelineError::Invalid {
        path: label.to_string(),
        what,
    };
    let fps = rate_for(source, roi, fps, label)?;
    let mut magnifier = Magnifier::new(magnification, fps)
        .map_err(|e| invalid(format!("the magnification: {e}")))?;
    let scale = 255.0 / ((1u32 << source.bit_depth()) - 1) as f32;
    let frames = limit.map_or(source.frames(), |l| l.min(source.frames()));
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
        each(f, &region, &magnified)?;
        if f.is_multiple_of(8) || f + 1 == frames {
            progress.update("magnifying", (f + 1) as f64 / frames as f64);
        }
    }
    Ok(fps)
}

/// The first `frames` frames' `roi` of `source` (at `fps` where it has no rate),
/// original and magnified (8-bit scale), for the workbench to show side by side.
pub fn magnify_clip(
    source: &mut dyn FrameSource,
    roi: Roi,
    magnification: Magnification,
    (fps, frames): (Option<f64>, usize),
    progress: &dyn Progress,
) -> Result<Vec<(GrayImage, GrayImage)>, PipelineError> {
    let mut clip = Vec::new();
    for_each_magnified(
        (source, "the recording"),
        roi,
        magnification,
        (fps, Some(frames)),
        progress,
        |_, region, magnified| {
            let clamped = GrayImage::from_fn(roi.width, roi.height, |x, y| {
                magnified.get(x, y).clamp(0.0, 255.0)
            });
            clip.push((region.clone(), clamped));
            Ok(())
        },
    )?;
    Ok(clip)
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
    let label = out.display().to_string();
    // Checked before the file is made.
    let rate = rate_for(source, roi, fps, &label)?;
    let size = (roi.width * if beside { 2 } else { 1 }, roi.height);
    let mut writer = match output {
        MagnifiedOutput::Avi => Writer::Avi(AviWriter::create_with(
            out,
            size,
            rate,
            AviCodec::Mjpeg { quality: 95 },
        )?),
        MagnifiedOutput::Mp4 => Writer::Mp4(Box::new(Mp4Writer::create(out, size, rate)?)),
        MagnifiedOutput::Folder => {
            super::files::ensure_dir(out)?;
            Writer::Folder
        }
    };
    let mut frames = 0;
    let fps = for_each_magnified(
        (source, &label),
        roi,
        magnification,
        (fps, None),
        progress,
        |f, region, magnified| {
            let image = GrayImage::from_fn(size.0, size.1, |x, y| {
                let v = if beside && x < roi.width {
                    region.get(x, y)
                } else {
                    magnified.get(x % roi.width, y)
                };
                v.clamp(0.0, 255.0)
            });
            frames = f + 1;
            match &mut writer {
                Writer::Avi(w) => w.write(&image)?,
                Writer::Mp4(w) => w.write(&image)?,
                Writer::Folder => write_png(
                    &out.join(super::frames::frame_file_name(f)),
                    &image,
                    BitDepth::Eight,
                )?,
            }
            Ok(())
        },
    )?;
    match writer {
        Writer::Avi(w) => w.finish()?,
        Writer::Mp4(w) => w.finish()?,
        Writer::Folder => {}
    }
    Ok(MagnifiedSummary { frames, size, fps })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imgproc::magnify::test_support::frame;
    use crate::progress::Silent;
    use crate::track::target::{TargetOptions, TargetTracker};

    /// A disc vibrating 0.1 px at 5 Hz in 96 PNG frames (no frame rate: 60 given),
    /// its region magnified ×5 (linear): the clip's originals are the frames' region,
    /// and the magnified look moves 0.5 px once the band-pass has settled.
    #[test]
    fn a_clip_shows_the_region_beside_its_motion_magnified() {
        let dir =
            std::env::temp_dir().join(format!("oscilens-magnify-clip-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let truth = |f: usize| 32.3 + 0.1 * (std::f64::consts::TAU * 5.0 * f as f64 / 60.0).sin();
        for f in 0..96 {
            let image = frame(truth(f));
            write_png(
                &dir.join(crate::pipeline::frames::frame_file_name(f)),
                &image,
                BitDepth::Eight,
            )
            .unwrap();
        }
        let mut source = crate::frames::open(&dir).unwrap();
        let roi = Roi {
            x: 8,
            y: 8,
            width: 48,
            height: 48,
        };
        let m = Magnification {
            method: MagnifyMethod::Linear,
            alpha: 4.0,
            band_hz: (3.0, 8.0),
        };
        let clip = magnify_clip(source.as_mut(), roi, m, (Some(60.0), 90), &Silent).unwrap();
        assert_eq!(clip.len(), 90);
        let first = frame(truth(0));
        assert!((clip[0].0.get(10, 20) - first.get(18, 28).round()).abs() < 0.51);
        let mut tracker = TargetTracker::new(
            &clip[0].1,
            nalgebra::Vector2::new(truth(0) - 8.0, 24.0),
            TargetOptions::default(),
        )
        .unwrap();
        let xs: Vec<f64> = clip[1..]
            .iter()
            .map(|(_, m)| tracker.track(m).pixel.x)
            .collect();
        let tail = &xs[xs.len() - 48..];
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
        let amplitude = std::f64::consts::SQRT_2
            * (tail.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / tail.len() as f64).sqrt();
        assert!(
            (amplitude - 0.5).abs() < 0.05,
            "magnified amplitude {amplitude} px"
        );
        // A region off the frames.
        let off = Roi { x: 40, ..roi };
        assert!(magnify_clip(source.as_mut(), off, m, (Some(60.0), 10), &Silent).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
