//! The reconstruction's answers to bad or awkward input: typed errors, cancellation.

use std::sync::atomic::{AtomicBool, Ordering};

use oscilens_core::pipeline::{PipelineError, ReconstructOptions, reconstruct};
use oscilens_core::progress::{CancelFlag, Progress};
use oscilens_core::synth::{SynthOptions, synthesize};

fn small() -> oscilens_core::synth::SyntheticRecording {
    synthesize(&SynthOptions {
        frames: 50,
        ..SynthOptions::default()
    })
    .unwrap()
}

/// The error a reconstruction of `rec` with default options ends in.
fn failure(
    rec: &oscilens_core::synth::SyntheticRecording,
    progress: &dyn Progress,
) -> PipelineError {
    reconstruct(
        &rec.rig,
        &rec.tracks,
        &ReconstructOptions::default(),
        progress,
    )
    .unwrap_err()
}

#[test]
fn a_camera_that_sees_nothing_is_named_in_the_error() {
    let mut rec = small();
    rec.tracks.observations.retain(|o| o.camera != 2);
    let err = failure(&rec, &oscilens_core::progress::Silent);
    assert!(
        matches!(&err, PipelineError::Resection { camera, observed: 0, .. } if camera == "cam3"),
        "{err}"
    );
}

#[test]
fn collinear_reference_markers_are_a_typed_error() {
    let mut rec = small();
    // Camera 1 sees only the first column of markers in the rest frame: a line.
    rec.tracks
        .observations
        .retain(|o| o.camera != 0 || o.frame != 0 || o.marker % 3 == 0);
    let err = failure(&rec, &oscilens_core::progress::Silent);
    assert!(
        matches!(&err, PipelineError::Resection { camera, .. } if camera == "cam1"),
        "{err}"
    );
}

#[test]
fn empty_tracks_are_an_error() {
    let mut rec = small();
    rec.tracks.observations.clear();
    let err = failure(&rec, &oscilens_core::progress::Silent);
    assert!(matches!(err, PipelineError::NoObservations), "{err}");
}

/// Cancels as soon as the full adjustment reports.
struct CancelAtFullBa(AtomicBool);

impl Progress for CancelAtFullBa {
    fn update(&self, stage: &str, _fraction: f64) {
        if stage.contains("robust") {
            self.0.store(true, Ordering::Relaxed);
        }
    }
    fn cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

#[test]
fn cancelling_stops_the_reconstruction() {
    let rec = small();
    let progress = CancelAtFullBa(AtomicBool::new(false));
    let err = failure(&rec, &progress);
    assert!(
        err.to_string().contains("bundle adjustment") && format!("{:?}", err).contains("Cancelled"),
        "{err:?}"
    );
    let flag = AtomicBool::new(true);
    let err = failure(&rec, &CancelFlag(&flag));
    assert!(format!("{err:?}").contains("Cancelled"), "{err:?}");
}

/// A camera whose tracks do not fit the others' (here: cam4's observations moved
/// 7–40 px each way, as another camera's tracks or a wrong file would be) is named in
/// the error, not quietly left out of the result.
#[test]
fn a_camera_whose_tracks_the_robust_fit_mostly_leaves_out_is_an_error() {
    let mut rec = small();
    for (i, o) in rec.tracks.observations.iter_mut().enumerate() {
        if o.camera == 3 && o.frame > 0 {
            let k = i as f64;
            o.pixel.x += 7.0 + 33.0 * (0.5 + 0.5 * (1.7 * k).sin());
            o.pixel.y -= 7.0 + 33.0 * (0.5 + 0.5 * (2.3 * k).cos());
        }
    }
    let err = failure(&rec, &oscilens_core::progress::Silent).to_string();
    assert!(
        err.contains("cam4: the robust fit left out")
            && err.contains("its tracks do not fit the other cameras'"),
        "{err}"
    );
}
