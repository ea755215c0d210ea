//! The dynamics of 30 markers × 3 axes × 10,000 frames (the synthetic rig's truth,
//! mode 1): every amplitude spectrum and Welch PSD, the excitation frequency, every
//! marker's harmonic and the Z shape's mode fit, per iteration.
//!
//! Run: `cargo bench -p oscilens-core --bench dynamics`.

use oscilens_core::dynamics::shapes::{
    excitation_frequency, fit_cantilever_mode, marker_harmonics, signed_shape,
};
use oscilens_core::dynamics::signal::{Detrend, Window};
use oscilens_core::dynamics::spectrum::{amplitude_spectrum, welch};
use oscilens_core::synth::{SynthOptions, synthesize};

fn main() {
    divan::main();
}

#[divan::bench(sample_count = 10)]
fn spectra_psd_harmonics_and_shapes(bencher: divan::Bencher) {
    let rec = synthesize(&SynthOptions {
        frames: 10_000,
        ..SynthOptions::default()
    })
    .unwrap();
    let traj = &rec.truth;
    let fs = rec.rig.fps;
    let series: Vec<Vec<f64>> = (0..traj.markers)
        .flat_map(|j| (0..3).map(move |axis| (j, axis)))
        .map(|(j, axis)| {
            (0..traj.frames())
                .map(|f| traj.get(f, j).unwrap()[axis])
                .collect()
        })
        .collect();
    let x: Vec<f64> = (0..traj.markers).map(|j| rec.motion.beam_x_mm(j)).collect();
    bencher.bench_local(|| {
        let mut total = 0.0;
        for s in &series {
            total += amplitude_spectrum(s, fs, Window::FlatTop, Detrend::Mean)
                .unwrap()
                .values[1];
            total += welch(s, fs, None).unwrap().values[1];
        }
        let f = excitation_frequency(traj, 1.0, 0.45 * fs).unwrap();
        let h = marker_harmonics(traj, f);
        let shape: Vec<f64> = signed_shape(&h, 2, traj.markers - 2)
            .into_iter()
            .flatten()
            .collect();
        let fit = fit_cantilever_mode(&x, &shape, rec.motion.beam_length_mm(), 3).unwrap();
        total + fit.mac
    });
}
