//! A frame camera whose frames are exposed 0.4 frame after the others' (a known clock
//! offset): reconstructed with its tracks interpolated onto the reference camera's
//! times, the error against the truth stays within 1.2× the synchronised recording's;
//! without the correction it does not.

use std::collections::BTreeMap;

use oscilens_core::evaluate::displacement_rms;
use oscilens_core::pipeline::{ReconstructOptions, apply_clock_offsets, reconstruct};
use oscilens_core::progress::Silent;
use oscilens_core::synth::{SynthOptions, SyntheticRecording, synthesize};
use oscilens_core::tracks::Tracks2d;

/// Mean over the markers of the displacement RMS error per axis (mm).
fn mean_error(rec: &SyntheticRecording, tracks: &Tracks2d) -> [f64; 3] {
    let recon = reconstruct(&rec.rig, tracks, &ReconstructOptions::default(), &Silent).unwrap();
    let rms = displacement_rms(&recon.trajectories, &rec.truth, None);
    [0, 1, 2].map(|a| rms.iter().map(|e| e[a]).sum::<f64>() / rms.len() as f64)
}

#[test]
fn a_camera_late_by_four_tenths_of_a_frame_is_reconstructed_on_the_reference_clock() {
    let options = SynthOptions {
        frames: 300,
        ..SynthOptions::default()
    };
    let delay_s = 0.4 / 1000.0;
    let synchronised = synthesize(&options).unwrap();
    let late = synthesize(&SynthOptions {
        late_camera: Some((1, delay_s)),
        ..options
    })
    .unwrap();
    let offsets = BTreeMap::from([("cam2".to_string(), delay_s * 1e6)]);
    let (aligned, applied) = apply_clock_offsets(&late.rig, &late.tracks, &offsets).unwrap();
    assert!((applied["cam2"] - delay_s).abs() < 1e-15);
    let reference = mean_error(&synchronised, &synchronised.tracks);
    let corrected = mean_error(&late, &aligned);
    let uncorrected = mean_error(&late, &late.tracks);
    println!(
        "mean displacement RMS (mm) X Y Z: synchronised {reference:.4?}, late camera corrected {corrected:.4?}, uncorrected {uncorrected:.4?}"
    );
    for a in 0..3 {
        assert!(
            corrected[a] <= 1.2 * reference[a],
            "axis {a}: {corrected:?} vs {reference:?}"
        );
    }
    assert!(uncorrected[2] > 1.2 * reference[2], "{uncorrected:?}");
    let bad = BTreeMap::from([("cam9".to_string(), 400.0)]);
    let e = apply_clock_offsets(&late.rig, &late.tracks, &bad).unwrap_err();
    assert!(e.to_string().contains("no such camera"), "{e}");
}
