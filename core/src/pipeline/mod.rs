//! The steps that turn recordings into results, shared by the GUI and the CLI. Each
//! long step takes a [`crate::progress::Progress`] for progress and cancel.

pub mod audio_sync;
pub mod binocular;
pub mod calibration;
pub mod demo;
pub mod dynamics;
pub mod event_tracking;
pub mod files;
pub mod frames;
pub mod magnify;
pub mod plan;
mod reconstruct;
pub mod recordings;
pub mod rig_files;
mod robust;
pub mod scenes;
pub mod session;
pub mod stereo_points;
mod summary;
pub mod tracking;
pub mod triangulate;

pub use reconstruct::{
    ReconstructOptions, Reconstruction, Reference, RobustLoss, full_problem, reconstruct,
};
pub use summary::{CameraSummary, DatumUncertainty, Iterations, MedianSigma, StageRms, Summary};

use crate::bundle::BundleError;
use crate::geometry::GeometryError;
use crate::rig::RigError;
use crate::synth::SynthError;
use crate::tracks::TracksError;

/// Errors of the pipeline steps.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The tracks hold no usable observation.
    #[error("the tracks hold no observation seen by two or more cameras")]
    NoObservations,
    /// The reference choice does not fit the data.
    #[error("reference: {what}")]
    Reference {
        /// Why.
        what: String,
    },
    /// A camera could not be oriented.
    #[error("camera {camera}: resection from {observed} reference markers failed")]
    Resection {
        /// Camera name.
        camera: String,
        /// Markers it saw in the reference.
        observed: usize,
        /// Cause.
        #[source]
        source: GeometryError,
    },
    /// A bundle adjustment failed.
    #[error("bundle adjustment")]
    Bundle(#[from] BundleError),
    /// A rig file is bad.
    #[error(transparent)]
    Rig(#[from] RigError),
    /// A tracks file is bad.
    #[error(transparent)]
    Tracks(#[from] TracksError),
    /// Synthesis options are bad.
    #[error(transparent)]
    Synth(#[from] SynthError),
    /// A frame file cannot be read or written.
    #[error(transparent)]
    Image(#[from] crate::imgproc::ImageError),
    /// A frame source cannot be read.
    #[error(transparent)]
    Frames(#[from] crate::frames::FrameError),
    /// The grid tracker cannot start.
    #[error(transparent)]
    GridTrack(#[from] crate::track::grid::GridTrackError),
    /// The keypoint tracker cannot start.
    #[error(transparent)]
    Keypoint(#[from] crate::track::keypoint::KeypointError),
    /// The subset tracker cannot start.
    #[error(transparent)]
    Subset(#[from] crate::track::subset::SubsetError),
    /// A calibration failed.
    #[error(transparent)]
    Calibration(#[from] crate::calib::calibrate::CalibError),
    /// A camera file cannot be read or written.
    #[error(transparent)]
    CameraFile(#[from] crate::calib::files::CameraFileError),
    /// An OpenCV calibration file cannot be read or written.
    #[error(transparent)]
    OpenCvFile(#[from] crate::calib::opencv_files::OpenCvFileError),
    /// An event recording cannot be read or written.
    #[error(transparent)]
    Events(#[from] crate::events::EventError),
    /// Images for one calibration differ in size.
    #[error("{path}: {found_w}×{found_h} px, but the first image is {w}×{h} px")]
    ImageSize {
        /// The image.
        path: String,
        /// Its size.
        found_w: usize,
        /// Its size.
        found_h: usize,
        /// The first image's size.
        w: usize,
        /// The first image's size.
        h: usize,
    },
    /// A result could not be written.
    #[error("{path}")]
    Io {
        /// File path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// An input file holds something it should not.
    #[error("{path}: {what}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong, and where.
        what: String,
    },
    /// A session file or setting is bad.
    #[error("session: {what}")]
    Session {
        /// What is wrong, with the file and place.
        what: String,
    },
    /// A dynamics report could not be written.
    #[error(transparent)]
    Report(#[from] crate::dynamics::ReportError),
    /// The dynamics cannot run on the result.
    #[error("dynamics")]
    Dynamics(#[from] crate::dynamics::analysis::AnalysisError),
    /// The user cancelled.
    #[error("cancelled")]
    Cancelled,
}

/// An error and its sources, joined by ": " — the whole reason in one line.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

/// `tracks` with the frame cameras' clock offsets applied (µs by camera name: its frame
/// f was exposed at t_f + offset on the reference clock; see `sync::align_tracks`), and
/// the offsets in s by name for the summary. A name not in the rig is an error.
pub fn apply_clock_offsets(
    rig: &crate::rig::Rig,
    tracks: &crate::tracks::Tracks2d,
    offsets_us: &std::collections::BTreeMap<String, f64>,
) -> Result<
    (
        crate::tracks::Tracks2d,
        std::collections::BTreeMap<String, f64>,
    ),
    PipelineError,
> {
    let mut by_index = vec![0.0; rig.cameras.len()];
    let mut applied = std::collections::BTreeMap::new();
    for (name, &us) in offsets_us {
        let k = rig
            .camera_index(name)
            .ok_or_else(|| PipelineError::Session {
                what: format!("clock offset of camera {name:?}: the rig has no such camera"),
            })?;
        if !us.is_finite() {
            return Err(PipelineError::Session {
                what: format!("clock offset of camera {name}: {us} µs is not a number"),
            });
        }
        by_index[k] = us * 1e-6;
        if us != 0.0 {
            applied.insert(name.clone(), us * 1e-6);
        }
    }
    if applied.is_empty() {
        return Ok((tracks.clone(), applied));
    }
    let aligned =
        crate::sync::align_tracks(tracks, &by_index).map_err(|e| PipelineError::Session {
            what: format!("clock offsets: {e}"),
        })?;
    Ok((aligned, applied))
}
