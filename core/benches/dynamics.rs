//! The dynamics of 30 markers × 3 axes × 10,000 frames (the synthetic rig's truth,
//! mode 1): every amplitude spectrum and Welch PSD, the excitation frequency, every
//! marker's harmonic and the Z shape's mode fit, per iteration; the whole analysis
//! (`dynamics::analysis::analyse`) and the report's figures of the same series.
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

/// The whole analysis as `oscilens dynamics` runs it on the same 30 × 3 × 10,000
/// series: the above plus the error bars, the signed shapes and every axis's mode fit.
#[divan::bench(sample_count = 10)]
fn whole_analysis(bencher: divan::Bencher) {
    use oscilens_core::dynamics::analysis::{DynamicsSettings, Histories, analyse};
    let rec = synthesize(&SynthOptions {
        frames: 10_000,
        ..SynthOptions::default()
    })
    .unwrap();
    let histories = Histories::trajectories(rec.truth.clone());
    let settings = DynamicsSettings::default();
    bencher.bench_local(|| {
        analyse(&histories, &settings, rec.rig.grid.beam)
            .unwrap()
            .freq_hz
    });
}

/// The report's figures (time history, spectrum, shape; drawn and PNG-encoded) of the
/// 10,000-frame analysis.
#[divan::bench(sample_count = 10)]
fn report_figures(bencher: divan::Bencher) {
    use oscilens_core::dynamics::analysis::{DynamicsSettings, Histories, analyse};
    use oscilens_core::dynamics::figures::draw_figures;
    let rec = synthesize(&SynthOptions {
        frames: 10_000,
        ..SynthOptions::default()
    })
    .unwrap();
    let result = analyse(
        &Histories::trajectories(rec.truth.clone()),
        &DynamicsSettings::default(),
        rec.rig.grid.beam,
    )
    .unwrap();
    bencher.bench_local(|| {
        draw_figures(&result)
            .unwrap()
            .iter()
            .map(|f| f.png().len())
            .sum::<usize>()
    });
}
